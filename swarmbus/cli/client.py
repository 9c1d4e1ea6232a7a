"""How a command-line tool (status, estop, teleop) joins a rig's bus as a Zenoh client."""

from __future__ import annotations

from typing import Any

from swarmbus.config.profile import Profile
from swarmbus.config.zenoh import host_hub_settings, tool_settings
from swarmbus.runtime.auth import resolve_usrpwd, with_credentials


def tool_session_settings(profile: Profile | None, host: str | None, connect: str | None) -> dict[str, Any]:
    """A client of ``connect``, else of this machine's hub of ``host`` in ``profile`` (its certificates, and the
    rig's user where the rig authenticates sessions), else of the default loopback hub."""
    settings = tool_settings(profile, host, connect)
    if profile is not None:
        _, credentials = resolve_usrpwd(host_hub_settings(profile, host), profile.base_dir, f"{profile.path}: [zenoh]")
        settings = with_credentials(settings, credentials)
    return settings
