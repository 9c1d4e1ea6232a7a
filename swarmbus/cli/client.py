"""How a command-line tool (status, estop, teleop) joins a rig's bus as a Zenoh client."""

from __future__ import annotations

from typing import Any

import zenoh

from swarmbus.config.profile import Profile
from swarmbus.config.zenoh import host_hub_settings, tool_settings
from swarmbus.contract.errors import SwarmbusError
from swarmbus.runtime.auth import resolve_usrpwd, with_credentials
from swarmbus.runtime.bus import open_session


def tool_session_settings(profile: Profile | None, host: str | None, connect: str | None) -> dict[str, Any]:
    """A client of ``connect``, else of this machine's hub of ``host`` in ``profile`` (its certificates, and the
    rig's user where the rig authenticates sessions), else of the default loopback hub."""
    settings = tool_settings(profile, host, connect)
    if profile is not None:
        _, credentials = resolve_usrpwd(host_hub_settings(profile, host), profile.base_dir, f"{profile.path}: [zenoh]")
        settings = with_credentials(settings, credentials)
    return settings


def open_tool_session(profile: Profile | None, host: str | None, connect: str | None, verb: str,
                      advice: str) -> tuple[zenoh.Session, str]:
    """The tool's client session and the hub endpoint it joined; when no hub answers, one sentence naming the
    endpoint and ``advice`` (what to do instead) for ``swarmbus VERB``."""
    settings = tool_session_settings(profile, host, connect)
    endpoint = settings["connect"]["endpoints"][0]
    try:
        return open_session(settings, where=f"swarmbus {verb}"), endpoint
    except SwarmbusError:
        raise SwarmbusError(f"swarmbus {verb}: no hub answers at {endpoint}; {advice}") from None
