"""Zenoh settings of a host's hub and of its nodes, from a profile: the one place they are computed.

The hub gets safe defaults (router mode, loopback only, multicast scouting off, a short link lease and
endless reconnects), then the profile's ``[zenoh]`` table, then ``[hosts.NAME.zenoh]``, so every Zenoh
setting is reachable. Certificate paths in ``transport.link.tls`` are relative to the profile's folder and
made absolute here, because Zenoh would read them relative to the working directory.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarmbus.contract.errors import SwarmbusError

if TYPE_CHECKING:
    from swarmbus.config.profile import Profile

DEFAULT_HUB_PORT = 7447
#: How long a hub waits for a silent link before declaring the other side gone (ms).
LINK_LEASE_MS = 3000
#: The certificate and key files a ``transport.link.tls`` table may name.
TLS_FILE_KEYS = ("root_ca_certificate", "listen_certificate", "listen_private_key", "connect_certificate",
                 "connect_private_key")


def hub_settings(profile_zenoh: dict[str, Any], host_zenoh: dict[str, Any] | None = None,
                 port: int = DEFAULT_HUB_PORT) -> dict[str, Any]:
    """The hub session's settings: safe defaults, then the profile's ``[zenoh]``, then the host's own."""
    from swarmbus.config.profile import deep_merge

    defaults = {
        "mode": "router",
        "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "scouting": {"multicast": {"enabled": False}},
        # A lost link (cable, switch, a host down) is noticed within the lease, and a connect endpoint is
        # retried every 0.25 s to 2 s for ever, so a returning host rejoins without restarting anything.
        "connect": {"retry": {"period_init_ms": 250, "period_max_ms": 2000, "period_increase_factor": 2}},
        "transport": {"link": {"tx": {"lease": LINK_LEASE_MS, "keep_alive": 4}}},
    }
    return deep_merge(deep_merge(defaults, profile_zenoh), host_zenoh or {})


def host_hub_settings(profile: Profile, host: str | None, port: int | None = None) -> dict[str, Any]:
    """The settings of the hub that ``swarmbus up PROFILE --host HOST [--port PORT]`` opens, TLS paths resolved.

    ``port`` replaces the loopback listen endpoint (other endpoints stay), so tests and studies can run hosts
    side by side.
    """
    settings = resolve_tls_paths(hub_settings(profile.zenoh, profile.host_table(host).get("zenoh")),
                                 profile.base_dir)
    if port is not None:
        eps = [e for e in settings["listen"]["endpoints"] if not e.startswith("tcp/127.0.0.1:")]
        settings["listen"]["endpoints"] = [f"tcp/127.0.0.1:{port}", *eps]
    return settings


def tool_settings(profile: Profile | None, host: str | None, connect: str | None) -> dict[str, Any]:
    """A command-line tool's client session (status, estop): to ``connect``, else to this machine's hub of
    ``host`` in ``profile`` (with its certificates), else to the default loopback hub."""
    hub = host_hub_settings(profile, host) if profile is not None else {}
    endpoint = connect or (local_endpoint(hub) if hub else f"tcp/127.0.0.1:{DEFAULT_HUB_PORT}")
    return client_settings(endpoint, hub)


def tls_table(settings: dict[str, Any]) -> dict[str, Any]:
    """The ``transport.link.tls`` table of hub settings (empty when there is none)."""
    return settings.get("transport", {}).get("link", {}).get("tls", {}) or {}


def resolve_tls_paths(settings: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    """``settings`` with every relative certificate or key path made absolute against ``base_dir``."""
    tls = tls_table(settings)
    if not any(isinstance(tls.get(k), str) for k in TLS_FILE_KEYS):
        return settings
    fixed = {k: str((base_dir / v).resolve()) if k in TLS_FILE_KEYS and isinstance(v, str) and v
             and not Path(v).is_absolute() else v for k, v in tls.items()}
    link = {**settings["transport"]["link"], "tls": fixed}
    return {**settings, "transport": {**settings["transport"], "link": link}}


def local_endpoint(settings: dict[str, Any]) -> str:
    """The loopback TCP endpoint of the hub that the host's own nodes connect to."""
    for ep in settings.get("listen", {}).get("endpoints", []):
        if ep.startswith("tcp/127.0.0.1:") or ep.startswith("tcp/localhost:"):
            return ep.replace("localhost", "127.0.0.1")
    raise SwarmbusError("the hub listens on no tcp/127.0.0.1 endpoint, so this host's nodes cannot reach it; "
                        "add one to [zenoh] listen.endpoints (or [hosts.NAME.zenoh]).")


def node_settings(hub_endpoint: str) -> dict[str, Any]:
    """A node's session: a Zenoh client of its host's hub over loopback; it listens nowhere and scouts nothing.

    Every message of a node passes through its hub, which keeps the per-link order that the sim clock relies
    on and means a node never opens a port of its own.
    """
    return client_settings(hub_endpoint)


def client_settings(endpoint: str, hub: dict[str, Any] | None = None) -> dict[str, Any]:
    """A client session of a tool (status, doctor, a node) that connects to one hub and scouts nothing.

    With ``hub`` settings, their TLS table comes along, so the client can reach a remote hub over ``tls/``.
    """
    settings: dict[str, Any] = {"mode": "client", "connect": {"endpoints": [endpoint]},
                                "scouting": {"multicast": {"enabled": False}}}
    if hub and tls_table(hub):
        settings["transport"] = {"link": {"tls": tls_table(hub)}}
    return settings
