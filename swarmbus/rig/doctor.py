"""The pre-flight check of a distributed rig: endpoints, certificates, the other hosts, clocks and versions.

``swarmbus doctor rig.toml --host NAME`` runs every check and prints what failed and how to fix it; a host
whose ``[hosts.NAME]`` table sets ``preflight = true`` runs the same checks before it starts any node (the
actuator included) and refuses to start while one fails, retrying for ``preflight_wait_s`` so the hosts of
a rig can be started in any order. Silent discovery failure is the most reported problem of robot
middleware; here every failure names the endpoint, key or host, and the fix.
"""

from __future__ import annotations

import contextlib
import errno
import socket
import ssl
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from swarmbus import __version__
from swarmbus.config.profile import Profile
from swarmbus.config.registry import registry
from swarmbus.config.zenoh import TLS_FILE_KEYS, client_settings, host_hub_settings, local_endpoint, tls_table
from swarmbus.contract.errors import SwarmbusError
from swarmbus.rig.tls import (
    endpoint_parts,
    is_loopback,
    key_matches,
    read_cert,
    verify_signed_by,
)
from swarmbus.runtime.auth import resolve_usrpwd, with_credentials
from swarmbus.runtime.bus import open_session
from swarmbus.runtime.presence import PingResult, ping

DEFAULT_WAIT_S = 5.0
DEFAULT_PREFLIGHT_WAIT_S = 30.0
DEFAULT_MAX_OFFSET_MS = 50.0
WARN_OFFSET_MS = 5.0
WARN_RTT_MS = 20.0
CONNECT_TIMEOUT_S = 2.0


@dataclass
class Check:
    """One finding: ``status`` is ``ok``, ``warn`` or ``fail``; ``fix`` says what to do about it."""

    name: str
    status: str
    detail: str
    fix: str = ""

    @property
    def failed(self) -> bool:
        return self.status == "fail"


def other_hosts(profile: Profile, host: str | None) -> list[str]:
    """The hosts of the profile, other than ``host``, that run at least one node."""
    return sorted({n.host for n in profile.nodes.values()} - {host or "local", "local"})


# --- checks that need no bus -------------------------------------------------------------------------------
def check_profile(profile: Profile, host: str | None) -> list[Check]:
    """The host is defined, runs nodes, and the clock suits a rig spread over hosts."""
    hosts = profile.hosts
    out: list[Check] = []
    if host is not None and host not in hosts:
        defined = ", ".join(sorted(hosts)) or "none"
        return [Check("host", "fail", f"--host {host!r} has no [hosts.{host}] table in {profile.path} "
                      f"(defined: {defined})", f"add [hosts.{host}] with its zenoh endpoints, or pick a defined host")]
    mine = profile.nodes_on(host)
    out.append(Check("host", "ok" if mine else "fail",
                     f"{host or 'local'} runs {', '.join(n.name for n in mine) or 'no node'}",
                     "" if mine else f'set host = "{host}" in the [nodes.NAME] tables this machine runs'))
    if other_hosts(profile, host) and profile.clock["mode"] != "wall":
        out.append(Check("clock", "fail", f"[clock] mode = {profile.clock['mode']!r} with nodes on several hosts",
                         "a rig spread over machines runs on the wall clock: set [clock] mode = \"wall\" (the sim "
                         "clock steps the nodes of one host)"))
    return out


def check_listen(settings: dict[str, Any], hub_running: bool) -> list[Check]:
    """Each listen endpoint is an address of this machine, free (unless our hub holds it), and encrypted off loopback."""
    out = []
    endpoints = settings.get("listen", {}).get("endpoints", [])
    tls = tls_table(settings)
    for ep in endpoints:
        proto, addr, port = endpoint_parts(ep)
        name = f"listen {ep}"
        if port is None:
            out.append(Check(name, "fail", "no port in the endpoint", "write it as proto/address:port"))
            continue
        if not hub_running:
            problem = _bind_problem(proto, addr, port)
            if problem == "in use":
                out.append(Check(name, "warn", f"port {port} is in use: a swarmbus host or router already runs here "
                                 "(the doctor asks through it)",
                                 "if that is not this rig's hub, stop it or choose another port"))
                continue
            if problem:
                out.append(Check(name, "fail", problem,
                                 f"listen on an address of this machine (`ip -brief addr`), or 0.0.0.0; "
                                 f"{addr} belongs to another machine"))
                continue
        if is_loopback(addr):
            out.append(Check(name, "ok", "loopback: reachable from this machine only"))
        elif proto == "tls":
            missing = [k for k in ("listen_certificate", "listen_private_key") if not tls.get(k)]
            if missing:
                out.append(Check(name, "fail", f"a tls endpoint without transport.link.tls.{' and .'.join(missing)}",
                                 "make a host certificate with `swarmbus certs` and name it in "
                                 "[hosts.NAME.zenoh.transport.link.tls] (docs/distributed.md)"))
            elif not tls.get("enable_mtls"):
                out.append(Check(name, "warn", "TLS without client certificates: any machine that trusts the CA "
                                 "may connect and command the coils",
                                 "set transport.link.tls.enable_mtls = true and give each host a connect certificate"))
            else:
                out.append(Check(name, "ok", "mutual TLS: only hosts with a certificate of the lab CA connect"))
        else:
            out.append(Check(name, "warn", f"{proto} off loopback is unencrypted and unauthenticated: anyone on that "
                             "network can read the rig and publish commands",
                             "use a tls/ endpoint with mutual TLS (docs/distributed.md), or keep the rig on an "
                             "isolated network"))
    return out


def _bind_problem(proto: str, addr: str, port: int) -> str:
    family = socket.AF_INET6 if ":" in addr else socket.AF_INET
    kind = socket.SOCK_DGRAM if proto in ("udp", "quic") else socket.SOCK_STREAM
    with socket.socket(family, kind) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((addr if addr != "localhost" else "127.0.0.1", port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return "in use"
            if exc.errno == errno.EADDRNOTAVAIL:
                return f"{addr} is not an address of this machine"
            return f"cannot listen: {exc.strerror}"
    return ""


def check_tls(settings: dict[str, Any]) -> list[Check]:
    """Every certificate and key named exists, parses, is current, chains to the CA and matches its key."""
    endpoints = [*settings.get("listen", {}).get("endpoints", []), *settings.get("connect", {}).get("endpoints", [])]
    tls = tls_table(settings)
    if not any(ep.startswith("tls/") for ep in endpoints):
        return []
    out: list[Check] = []
    fix_files = "run `swarmbus certs` and copy ca.pem and this host's NAME.pem/NAME.key here"
    if not tls.get("root_ca_certificate"):
        out.append(Check("tls ca", "fail", "transport.link.tls.root_ca_certificate is not set", fix_files))
    listens = any(ep.startswith("tls/") for ep in settings.get("listen", {}).get("endpoints", []))
    connects = any(ep.startswith("tls/") for ep in settings.get("connect", {}).get("endpoints", []))
    needed = []
    if listens:
        needed += ["listen_certificate", "listen_private_key"]
    if connects and tls.get("enable_mtls"):
        needed += ["connect_certificate", "connect_private_key"]
    for key in needed:
        if not tls.get(key):
            why = "this host listens on tls" if key.startswith("listen") else "mutual TLS is on and this host connects"
            out.append(Check(f"tls {key}", "fail", f"transport.link.tls.{key} is not set but {why}", fix_files))
    for key in TLS_FILE_KEYS:
        value = tls.get(key)
        if not value:
            continue
        path = Path(value)
        if not path.is_file():
            out.append(Check(f"tls {key}", "fail", f"{path} does not exist", fix_files))
            continue
        try:
            path.read_bytes()
        except OSError as exc:
            out.append(Check(f"tls {key}", "fail", f"{path}: {exc.strerror}", "make it readable by the swarmbus user"))
    if any(c.failed for c in out):
        return out
    try:
        import cryptography  # noqa: F401
    except ImportError:
        return [*out, Check("tls files", "warn", "certificates exist but were not inspected (no cryptography package)",
                            "pip install 'swarmbus[tls]' to have the doctor check expiry, names and keys")]
    ca = Path(tls["root_ca_certificate"]) if tls.get("root_ca_certificate") else None
    now = time.time()
    for side in ("listen", "connect"):
        cert_v, key_v = tls.get(f"{side}_certificate"), tls.get(f"{side}_private_key")
        if not cert_v:
            continue
        cert_path = Path(cert_v)
        try:
            info = read_cert(cert_path)
        except ValueError as exc:
            out.append(Check(f"tls {side} certificate", "fail", f"{cert_path} is not a PEM certificate ({exc})", fix_files))
            continue
        left_days = (info.not_after.timestamp() - now) / 86400
        if left_days < 0:
            out.append(Check(f"tls {side} certificate", "fail", f"{cert_path} expired on {info.not_after:%Y-%m-%d}",
                             "make a new one with `swarmbus certs` (the CA is reused)"))
        elif left_days < 30:
            out.append(Check(f"tls {side} certificate", "warn", f"{cert_path} expires in {left_days:.0f} days",
                             "make a new one soon with `swarmbus certs`"))
        if ca is not None and (why := verify_signed_by(cert_path, ca)):
            out.append(Check(f"tls {side} certificate", "fail", f"{cert_path}: {why}",
                             "the hosts of a rig need certificates of one CA: remake this one with `swarmbus certs` "
                             "against the rig's ca.pem"))
        if key_v and Path(key_v).is_file():
            try:
                matches = key_matches(cert_path, Path(key_v))
            except (ValueError, TypeError) as exc:
                out.append(Check(f"tls {side} key", "fail", f"{key_v} is not an unencrypted PEM private key ({exc})",
                                 fix_files))
                continue
            if not matches:
                out.append(Check(f"tls {side} key", "fail", f"{key_v} is not the key of {cert_path}",
                                 "copy the NAME.key made together with NAME.pem"))
        if side == "listen":
            for ep in settings.get("listen", {}).get("endpoints", []):
                proto, addr, _ = endpoint_parts(ep)
                if proto == "tls" and addr not in ("0.0.0.0", "::") and addr not in info.names:
                    out.append(Check(f"tls {side} certificate", "fail",
                                     f"{cert_path} is for {', '.join(info.names) or 'no name'}, but peers dial {addr}",
                                     f"remake it with `swarmbus certs DIR --host NAME={addr}`: a peer verifies the "
                                     f"name it dials"))
    if not any(c.status != "ok" for c in out):
        out.append(Check("tls files", "ok", "certificates and keys exist, are current, match and chain to the CA"))
    return out


def check_connect(settings: dict[str, Any]) -> list[Check]:
    """Each connect endpoint answers on TCP, and a tls one completes the handshake with our certificates."""
    out = []
    tls = tls_table(settings)
    for ep in settings.get("connect", {}).get("endpoints", []):
        proto, addr, port = endpoint_parts(ep)
        name = f"connect {ep}"
        if port is None or proto not in ("tcp", "tls"):
            out.append(Check(name, "warn", f"{proto} endpoints are not checked by the doctor"))
            continue
        try:
            sock = socket.create_connection((addr, port), timeout=CONNECT_TIMEOUT_S)
        except ConnectionRefusedError:
            out.append(Check(name, "fail", f"nothing listens on {addr}:{port} (connection refused)",
                             "start `swarmbus up PROFILE --host OTHER` (or `swarmbus router`) on that machine, and "
                             "check that its listen endpoints include this one"))
            continue
        except TimeoutError:
            out.append(Check(name, "fail", f"no answer from {addr}:{port} within {CONNECT_TIMEOUT_S:g} s",
                             f"check the address, the cable and that the firewall of {addr} lets tcp port {port} in "
                             f"(e.g. `sudo ufw allow from LAB_NET to any port {port} proto tcp`)"))
            continue
        except OSError as exc:
            out.append(Check(name, "fail", f"cannot reach {addr}:{port}: {exc.strerror or exc}",
                             "check the address and this machine's route to it (`ip route get ADDRESS`)"))
            continue
        with sock:
            if proto != "tls":
                out.append(Check(name, "ok", "reachable"))
                continue
            problem = _tls_handshake(sock, addr, tls)
        if problem:
            out.append(Check(name, "fail", f"TLS handshake with {addr}:{port} failed: {problem}",
                             "both hosts need certificates of the same lab CA, and the other host's certificate must "
                             f"name {addr} (`swarmbus certs DIR --host OTHER={addr}`)"))
        else:
            out.append(Check(name, "ok", "reachable; TLS handshake verified"))
    return out


def _tls_handshake(sock: socket.socket, addr: str, tls: dict[str, Any]) -> str:
    ca = tls.get("root_ca_certificate")
    if not ca or not Path(ca).is_file():
        return "no root_ca_certificate to verify the other host with"
    ctx = ssl.create_default_context(cafile=ca)
    ctx.check_hostname = bool(tls.get("verify_name_on_connect", True))
    cert, key = tls.get("connect_certificate"), tls.get("connect_private_key")
    if cert and key and Path(cert).is_file() and Path(key).is_file():
        ctx.load_cert_chain(cert, key)
    try:
        with ctx.wrap_socket(sock, server_hostname=addr) as tls_sock:
            tls_sock.settimeout(CONNECT_TIMEOUT_S)
            if tls.get("enable_mtls"):
                # Under TLS 1.3 a refused client certificate shows only on the first read.
                with contextlib.suppress(TimeoutError, ssl.SSLWantReadError):
                    tls_sock.recv(1)
    except ssl.SSLCertVerificationError as exc:
        return exc.verify_message or str(exc)
    except (ssl.SSLError, OSError) as exc:
        return getattr(exc, "reason", None) or str(exc)
    return ""


# --- checks over the bus -----------------------------------------------------------------------------------
def check_hosts(session: zenoh.Session, profile: Profile, host: str | None, wait_s: float,
                max_offset_ms: float = DEFAULT_MAX_OFFSET_MS,
                should_stop: Callable[[], bool] | None = None) -> list[Check]:
    """Every other host answers the ping within ``wait_s``; its clock, round trip and versions are in bounds.

    ``should_stop`` ends the wait early (Ctrl-C during a host's pre-flight)."""
    expected = other_hosts(profile, host)
    if not expected:
        return []
    answers: dict[str, PingResult] = {}
    deadline = time.monotonic() + wait_s
    while True:
        answers.update(ping(session, profile.rig, "*", timeout_s=min(1.0, max(0.2, wait_s)), tries=1))
        if all(h in answers for h in expected) or time.monotonic() >= deadline or (should_stop and should_stop()):
            break
        time.sleep(0.2)
    for name in expected:  # refine clock figures with the shortest of a few round trips
        if name in answers:
            answers.update(ping(session, profile.rig, name, timeout_s=1.0, tries=5))
    out: list[Check] = []
    local = registry().plugin_versions()
    for name in expected:
        result = answers.get(name)
        if result is None:
            out.append(Check(f"host {name}", "fail",
                             f"no answer to swarmbus/{profile.rig}/@sys/ping/{name} within {wait_s:g} s",
                             f"start `swarmbus up {profile.path.name} --host {name}` on that machine; if it runs, the "
                             f"hubs are not linked: one must connect to an endpoint the other listens on "
                             f"([hosts.*.zenoh] connect/listen), see the connect checks above"))
            continue
        info = result.info
        rtt_ms, off_ms = result.rtt_s * 1e3, result.offset_s * 1e3
        out.append(Check(f"host {name}", "ok", f"answers from {info.get('hostname', '?')} (pid {info.get('pid', '?')})"))
        if rtt_ms > WARN_RTT_MS:
            out.append(Check(f"rtt {name}", "warn", f"round trip {rtt_ms:.1f} ms",
                             "a closed loop wants a few ms: use a wired link, not Wi-Fi, between rig machines"))
        else:
            out.append(Check(f"rtt {name}", "ok", f"round trip {rtt_ms:.2f} ms"))
        status = "fail" if abs(off_ms) > max_offset_ms else "warn" if abs(off_ms) > WARN_OFFSET_MS else "ok"
        out.append(Check(f"clock {name}", status,
                         f"its wall clock is {off_ms:+.2f} ms from ours (+- {rtt_ms / 2:.2f} ms)",
                         "" if status == "ok" else "synchronise the clocks (chrony or PTP against one lab server); "
                         f"latency figures across hosts rely on them (limit: max_clock_offset_ms = {max_offset_ms:g})"))
        out.extend(_check_versions(profile, host, name, info, local))
    return out


def _check_versions(profile: Profile, host: str | None, other: str, info: dict[str, Any],
                    local: dict[str, str]) -> list[Check]:
    out = []
    if info.get("swarmbus") != __version__:
        out.append(Check(f"versions {other}", "fail", f"swarmbus {__version__} here, {info.get('swarmbus')} on {other}",
                         "install the same swarmbus release on every machine of the rig"))
    if info.get("clock") != profile.clock["mode"]:
        out.append(Check(f"versions {other}", "fail", f"{other} runs the {info.get('clock')} clock, this profile the "
                         f"{profile.clock['mode']} clock", "run the same profile file on every host"))
    remote = info.get("plugins", {})
    used = sorted({n.plugin for n in profile.nodes.values() if n.host in (host or "local", other)})
    for plugin in used:
        here, there = local.get(plugin), remote.get(plugin)
        if here != there:
            out.append(Check(f"versions {other}", "fail",
                             f"plugin {plugin!r}: {here or 'not installed'} here, {there or 'not installed'} on {other}",
                             f"install the same version on both machines (pip install the distribution of {plugin!r})"))
    if not out:
        out.append(Check(f"versions {other}", "ok", f"swarmbus {__version__} and the {len(used)} plugins used match"))
    return out


# --- running the checks ------------------------------------------------------------------------------------
def run_doctor(profile: Profile, host: str | None, wait_s: float = DEFAULT_WAIT_S) -> list[Check]:
    """Every check, as ``swarmbus doctor`` runs it, with a session of its own."""
    checks = check_profile(profile, host)
    if any(c.failed for c in checks):
        return checks
    settings = host_hub_settings(profile, host)
    listen = check_listen(settings, hub_running=False)
    checks += listen + check_tls(settings)
    hub_up = any("in use" in c.detail for c in listen)
    if any(c.failed for c in checks):
        return checks  # dialling other hosts with a broken configuration would only add noise
    checks += check_connect(settings)
    if any(c.failed for c in checks):
        return checks
    table = profile.host_table(host)
    max_offset = float(table.get("max_clock_offset_ms", DEFAULT_MAX_OFFSET_MS))
    # Without a running hub the doctor stands in for it, so that hosts that connect to this one can reach it;
    # either way it authenticates as the rig's hub does, where the rig authenticates sessions.
    hub_settings, credentials = resolve_usrpwd(settings, profile.base_dir, f"{profile.path}: [zenoh]")
    session_settings = (with_credentials(client_settings(local_endpoint(settings)), credentials) if hub_up
                        else hub_settings)
    try:
        session = open_session(session_settings, where=f"{profile.path}: doctor session")
    except SwarmbusError as exc:
        return [*checks, Check("session", "fail", str(exc), "fix the [zenoh] settings it names")]
    with session:
        checks += check_hosts(session, profile, host, wait_s, max_offset)
    return checks


def preflight(profile: Profile, host: str | None, settings: dict[str, Any], session: zenoh.Session,
              say: Callable[[str], Any], should_stop: Callable[[], bool]) -> None:
    """With ``preflight = true`` in ``[hosts.NAME]``: run the checks before any node starts; raise while one fails.

    ``settings`` and ``session`` are the running hub's; the checks are retried for ``preflight_wait_s`` so the
    hosts of a rig can be started in any order, unless ``should_stop`` says the run is over.
    """
    table = profile.host_table(host)
    if not table.get("preflight", False):
        return
    wait_s = float(table.get("preflight_wait_s", DEFAULT_PREFLIGHT_WAIT_S))
    max_offset = float(table.get("max_clock_offset_ms", DEFAULT_MAX_OFFSET_MS))
    say(f"pre-flight: checking the rig (waiting up to {wait_s:g} s for the other hosts)...")
    deadline = time.monotonic() + wait_s
    while True:
        checks = check_profile(profile, host) + check_listen(settings, hub_running=True) + check_tls(settings)
        if not any(c.failed for c in checks):
            checks += check_connect(settings)
        if not any(c.failed for c in checks):
            left = max(0.5, deadline - time.monotonic())
            checks += check_hosts(session, profile, host, left, max_offset, should_stop)
        failed = [c for c in checks if c.failed]
        if not failed:
            for c in checks:
                if c.status == "warn":
                    say(f"[yellow]pre-flight warning[/yellow]: {c.name}: {c.detail}. {c.fix}")
            say(f"[green]pre-flight passed[/green] ({len(checks)} checks).")
            return
        if time.monotonic() >= deadline or should_stop():
            raise SwarmbusError(f"pre-flight check failed on host {host!r}, so no node starts (the actuator "
                                f"included): " + " ".join(f"[{c.name}] {c.detail}; fix: {c.fix}." for c in failed)
                                + f" Run `swarmbus doctor {profile.path} --host {host}` for the full report.")
        time.sleep(0.5)
