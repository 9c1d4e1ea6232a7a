"""The parts of a distributed rig on loopback: host tables, certificates, the doctor's TLS and reach checks,
presence and ping, the pre-flight refusal, the router, status rows and the latency chain."""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import pytest
from rich.console import Console
from support.cli import start_swarmbus, swarmbus

from swarmbus.analysis.latency import latency_chain, percentiles_ms
from swarmbus.cli.status import status_rows
from swarmbus.config.profile import load_profile
from swarmbus.config.zenoh import hub_settings, node_settings
from swarmbus.contract.errors import SwarmbusError
from swarmbus.record.mcap_file import McapRecorder
from swarmbus.rig.doctor import check_connect, check_tls
from swarmbus.runtime.bus import free_port, open_session
from swarmbus.runtime.host import Host
from swarmbus.runtime.presence import AliveEntry, alive, declare_node, ping

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A lab CA with hosts for loopback, a host for another address, and a stranger from another CA."""
    from swarmbus.rig import certs as mc

    out = tmp_path_factory.mktemp("certs")
    ca = mc.make_ca(out)
    mc.make_host_cert(out, ca, "a", ["127.0.0.1"])
    mc.make_host_cert(out, ca, "b", ["127.0.0.1"])
    mc.make_host_cert(out, ca, "far", ["10.9.9.9"])
    other = out / "other"
    mc.make_host_cert(other, mc.make_ca(other), "stranger", ["127.0.0.1"])
    return out


def _tls(certs: Path, me: str, mtls: bool = True, ca: Path | None = None) -> dict:
    pem, key = str(certs / f"{me}.pem"), str(certs / f"{me}.key")
    return {"root_ca_certificate": str(ca or certs / "ca.pem"), "enable_mtls": mtls, "listen_certificate": pem,
            "listen_private_key": key, "connect_certificate": pem, "connect_private_key": key}


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --- profiles --------------------------------------------------------------------------------------------
def test_template_profile_splits_nodes_over_two_hosts() -> None:
    prof = load_profile(ROOT / "profiles" / "rig" / "two-pc.toml")
    assert {n.name for n in prof.nodes_on("microscope")} == {"sim", "detector", "coil"}
    assert {n.name for n in prof.nodes_on("planner")} == {"planner", "selector", "controller"}
    assert prof.data["hosts"]["microscope"]["preflight"] is True
    assert prof.clock["mode"] == "wall"


def test_hosts_table_keys_are_checked(tmp_path: Path) -> None:
    base = 'rig = "r"\n[nodes.p]\nplugin = "fixed_path"\nhost = "a"\n[nodes.p.params]\ncentre_um = [1, 1]\n'
    with pytest.raises(SwarmbusError, match=r"unknown key 'hosts.a.prefligt'.*Did you mean \"preflight\""):
        load_profile(_write(tmp_path / "p.toml", base + "[hosts.a]\nprefligt = true\n"))
    with pytest.raises(SwarmbusError, match=r"'hosts.a.preflight' must be true or false"):
        load_profile(_write(tmp_path / "p.toml", base + '[hosts.a]\npreflight = "yes"\n'))
    with pytest.raises(SwarmbusError, match=r"'hosts.a.preflight_wait_s' must be a positive number"):
        load_profile(_write(tmp_path / "p.toml", base + "[hosts.a]\npreflight_wait_s = 0\n"))
    assert load_profile(_write(tmp_path / "p.toml", base + "[hosts.a]\nrecord = false\n")).nodes["p"].host == "a"


# --- certificates and the doctor's TLS checks ------------------------------------------------------------
def _settings(listen: list[str], connect: list[str], tls: dict) -> dict:
    return {"listen": {"endpoints": listen}, "connect": {"endpoints": connect},
            "transport": {"link": {"tls": tls}}}


def test_certificates_pass_the_doctor(certs: Path) -> None:
    checks = check_tls(_settings(["tls/127.0.0.1:1"], [], _tls(certs, "a")))
    assert [c.status for c in checks] == ["ok"], checks


def test_doctor_names_a_certificate_for_another_address(certs: Path) -> None:
    checks = check_tls(_settings(["tls/127.0.0.1:1"], [], _tls(certs, "far")))
    failed = [c for c in checks if c.failed]
    assert failed and "peers dial 127.0.0.1" in failed[0].detail and "swarmbus certs" in failed[0].fix


def test_doctor_names_a_certificate_of_another_ca_and_a_wrong_key(certs: Path) -> None:
    tls = _tls(certs, "a")
    tls["listen_certificate"] = str(certs / "other" / "stranger.pem")
    details = " ".join(c.detail for c in check_tls(_settings(["tls/127.0.0.1:1"], [], tls)) if c.failed)
    assert "does not verify against the CA" in details and "is not the key of" in details


def test_doctor_names_missing_certificate_files(tmp_path: Path) -> None:
    tls = {"root_ca_certificate": str(tmp_path / "ca.pem")}
    checks = check_tls(_settings(["tls/127.0.0.1:1"], [], tls))
    text = " ".join(c.detail for c in checks if c.failed)
    assert "listen_certificate is not set" in text and f"{tmp_path / 'ca.pem'} does not exist" in text


def test_make_certs_cli_reuses_the_ca(tmp_path: Path) -> None:
    swarmbus("certs", str(tmp_path), "--host", "x=127.0.0.1", check=True)
    ca = (tmp_path / "ca.pem").read_bytes()
    out = swarmbus("certs", str(tmp_path), "--host", "y=127.0.0.1,y.lab", check=True).stdout
    assert "using the CA" in out and (tmp_path / "ca.pem").read_bytes() == ca
    assert (tmp_path / "y.key").stat().st_mode & 0o077 == 0  # private keys are not world-readable


def test_connect_check_says_nothing_listens() -> None:
    port = free_port()
    [check] = check_connect({"connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]}})
    assert check.failed and "connection refused" in check.detail and "swarmbus up" in check.fix


def test_connect_check_verifies_mutual_tls_against_a_real_hub(certs: Path) -> None:
    port = free_port()
    hub = hub_settings({"transport": {"link": {"tls": _tls(certs, "a")}}})
    hub["listen"]["endpoints"] = [f"tcp/127.0.0.1:{free_port()}", f"tls/127.0.0.1:{port}"]
    with open_session(hub):
        ep = [f"tls/127.0.0.1:{port}"]
        [ok] = check_connect(_settings([], ep, _tls(certs, "b")))
        assert ok.status == "ok" and "TLS handshake verified" in ok.detail
        # A client whose certificate the lab CA did not sign is refused by the hub.
        stranger = _tls(certs, "b")
        stranger["connect_certificate"] = str(certs / "other" / "stranger.pem")
        stranger["connect_private_key"] = str(certs / "other" / "stranger.key")
        [refused] = check_connect(_settings([], ep, stranger))
        assert refused.failed and "TLS handshake" in refused.detail
    # A hub whose certificate names another address fails the name check of whoever dials it.
    far = hub_settings({"transport": {"link": {"tls": _tls(certs, "far")}}})
    far["listen"]["endpoints"] = [f"tcp/127.0.0.1:{free_port()}", f"tls/127.0.0.1:{port}"]
    with open_session(far):
        [wrong] = check_connect(_settings([], [f"tls/127.0.0.1:{port}"], _tls(certs, "b")))
        assert wrong.failed and "mismatch" in wrong.detail and "swarmbus certs" in wrong.fix


def test_hubs_link_over_mutual_tls_and_refuse_a_stranger(certs: Path) -> None:
    port = free_port()
    a = hub_settings({"transport": {"link": {"tls": _tls(certs, "a")}}})
    a["listen"]["endpoints"] = [f"tcp/127.0.0.1:{free_port()}", f"tls/127.0.0.1:{port}"]
    with open_session(a) as sa:
        got: list[bytes] = []
        sa.declare_subscriber("t/x", lambda s: got.append(s.payload.to_bytes()))
        for tls, expect in ((_tls(certs, "b"), True), (_tls(certs / "other", "stranger", ca=certs / "ca.pem"), False)):
            b = hub_settings({"transport": {"link": {"tls": tls}}, "connect": {"endpoints": [f"tls/127.0.0.1:{port}"]}})
            b["listen"]["endpoints"] = [f"tcp/127.0.0.1:{free_port()}"]
            got.clear()
            with open_session(b) as sb:
                deadline = time.monotonic() + 3
                while not got and time.monotonic() < deadline:
                    sb.put("t/x", b"hello")
                    time.sleep(0.1)
            assert bool(got) is expect


# --- presence, ping, status --------------------------------------------------------------------------------
def _two_host_profile(tmp_path: Path, pa: int, pb: int, preflight: bool = False, wait_s: float = 20) -> Path:
    return _write(tmp_path / "two.toml", f"""
rig = "lo{pa}"
[clock]
mode = "wall"
[hosts.a]
preflight = {str(preflight).lower()}
preflight_wait_s = {wait_s}
record = false
zenoh.listen.endpoints = ["tcp/127.0.0.1:{pa}"]
[hosts.b]
preflight = {str(preflight).lower()}
preflight_wait_s = {wait_s}
record = false
zenoh.listen.endpoints = ["tcp/127.0.0.1:{pb}"]
zenoh.connect.endpoints = ["tcp/127.0.0.1:{pa}"]
[nodes.path]
plugin = "fixed_path"
host = "a"
[nodes.path.params]
centre_um = [500.0, 500.0]
[nodes.controller]
plugin = "sm"
host = "b"
""")


def test_presence_tokens_ping_and_lost_host_log(tmp_path: Path) -> None:
    pa, pb = free_port(), free_port()
    prof = load_profile(_two_host_profile(tmp_path, pa, pb))
    out_a, out_b = io.StringIO(), io.StringIO()
    host_a = Host(prof, host="a", console=Console(file=out_a, width=300), record=None)
    host_b = Host(prof, host="b", console=Console(file=out_b, width=300), record=None)
    with open_session(host_a.settings) as sa:
        pres_a = host_a.presence_on(sa)
        with open_session(host_b.settings) as sb:
            pres_b = host_b.presence_on(sb)
            with open_session(node_settings(f"tcp/127.0.0.1:{pb}")) as node:
                token = declare_node(node, prof.rig, "b", "controller")
                deadline = time.monotonic() + 5
                while time.monotonic() < deadline and len(alive(sa, prof.rig)) < 3:
                    time.sleep(0.1)
                assert alive(sa, prof.rig) == [AliveEntry(prof.rig, "a", None), AliveEntry(prof.rig, "b", None),
                                               AliveEntry(prof.rig, "b", "controller")]
                answers = ping(sa, prof.rig, "*", tries=3)
                assert set(answers) == {"a", "b"}
                b = answers["b"]
                assert b.info["plugins"]["sm"].startswith("swarmbus ") and b.info["expected"] == ["controller"]
                assert abs(b.offset_s) < 0.05 and 0 < b.rtt_s < 1.0
                token.undeclare()
            pres_b.close()
        deadline = time.monotonic() + 5
        while "host 'b' lost" not in out_a.getvalue() and time.monotonic() < deadline:
            time.sleep(0.1)
        pres_a.close()
    assert "host 'b' joined" in out_a.getvalue() and "host 'b' lost" in out_a.getvalue()


def test_status_rows_name_missing_and_starting_nodes() -> None:
    prof_path = ROOT / "profiles" / "rig" / "two-pc.toml"
    prof = load_profile(prof_path)
    entries = [AliveEntry("lab", "microscope", None), AliveEntry("lab", "microscope", "sim")]
    from swarmbus.runtime.presence import PingResult

    pings = {("lab", "microscope"): PingResult("microscope", {"nodes": {"sim": {"plugin": "simulator", "state": "running"},
                                                                        "coil": {"plugin": "coil", "state": "starting"}}},
                                               0.001, 0.0)}
    rows = {r.node: r for r in status_rows(entries, pings, {}, 1.0, prof, time.time_ns())}
    assert rows["sim"].state == "running" and rows["coil"].state == "starting"
    assert rows["controller"].state == "MISSING" and rows["controller"].host == "planner"


# --- pre-flight and router ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_preflight_refuses_to_start_while_the_other_host_is_away(tmp_path: Path) -> None:
    prof = _two_host_profile(tmp_path, free_port(), free_port(), preflight=True, wait_s=2)
    done = swarmbus("up", str(prof), "--host", "a", "--duration", "5", timeout=60, cwd=tmp_path,
                    env={"COLUMNS": "300", "PATH": "/usr/bin:/bin"})
    assert done.returncode == 1, done.stderr
    assert "pre-flight check failed on host 'a'" in done.stderr and "[host b] no answer" in done.stderr
    assert not list(tmp_path.glob("**/path.log")), "a node was started although the pre-flight failed"


@pytest.mark.slow
def test_router_routes_between_clients() -> None:
    port = free_port()
    proc = start_swarmbus("router", "--listen", f"tcp/127.0.0.1:{port}", "--duration", "20")
    try:
        assert "router" in proc.stderr.readline()  # type: ignore[union-attr]
        got: list[bytes] = []
        with open_session(node_settings(f"tcp/127.0.0.1:{port}")) as a, \
                open_session(node_settings(f"tcp/127.0.0.1:{port}")) as b:
            a.declare_subscriber("r/x", lambda s: got.append(s.payload.to_bytes()))
            deadline = time.monotonic() + 3
            while not got and time.monotonic() < deadline:
                b.put("r/x", b"via router")
                time.sleep(0.05)
        assert got and got[0] == b"via router"
    finally:
        proc.terminate()
        proc.wait(10)
    assert proc.returncode == 130  # interrupted (docs/cli.md)


# --- latency chain -----------------------------------------------------------------------------------------
#: The fields each topic's type requires besides the header, so the reader keeps the messages.
REQUIRED: dict[str, dict[str, object]] = {
    "frame": {"timestamp": {"sec": 0, "nsec": 0}}, "command": {"alpha_d_rad": 0.0, "gamma_v_rad": 0.0},
    "path": {"target_id": 0, "points_um": [], "length_um": 0.0},
    "coil": {"field_mT": [0.0, 0.0, 0.0], "currents_A": [0.0, 0.0, 0.0]}}


def _msg(topic: str, source: str, seq: int, wall_ms: float, parents: list[str] = (), **extra: object) -> bytes:  # type: ignore[assignment]
    return json.dumps({"stamp_ns": 0, "source": source, "seq": seq, "parents": list(parents),
                       "wall_ns": int(wall_ms * 1e6), **REQUIRED.get(topic, {}), **extra}).encode()


def test_latency_chain_follows_parents_and_excludes_planning(tmp_path: Path) -> None:
    rec = McapRecorder(tmp_path / "r.mcap")
    rec.write("frame", _msg("frame", "sim", 1, 1000.0), int(1000.2e6))
    rec.write("swarm", _msg("swarm", "det", 1, 1003.0, ["sim/1"]), int(1003.1e6))
    rec.write("candidates", _msg("candidates", "plan", 1, 1250.0, ["det/1"], paths=[{"target_id": 0, "points_um": [], "length_um": 0.0, "plan_time_s": 0.2}, {"target_id": 1, "points_um": [], "length_um": 0.0, "plan_time_s": 0.04}]),
              int(1250.1e6))
    rec.write("path", _msg("path", "sel", 1, 1251.0, ["plan/1"]), int(1251.1e6))
    # Command 1 acts on the fresh swarm: 4 ms after the frame. Command 2 has only the planner's branch.
    rec.write("command", _msg("command", "ctl", 1, 1004.0, ["det/1"]), int(1004.5e6))
    rec.write("command", _msg("command", "ctl", 2, 1252.0, ["sel/1"]), int(1252.5e6))
    rec.write("coil", _msg("coil", "coil", 1, 1006.0, ["ctl/1"]), int(1006.1e6))
    rec.write("frame", _msg("frame", "sim", 2, 0.0), 0)  # a sim-clock message: no wall time, never a chain start
    rec.finish()
    one, two = latency_chain(tmp_path / "r.mcap")
    assert one.chain == ("sim/1", "det/1", "ctl/1") and one.planning_s == 0.0
    assert one.to_command_s == pytest.approx(0.004) and one.to_receipt_s == pytest.approx(0.0045)
    assert one.to_coil_s == pytest.approx(0.006)
    assert two.chain == ("sim/1", "det/1", "plan/1", "sel/1", "ctl/2") and two.planning_s == pytest.approx(0.24)
    assert two.to_command_s == pytest.approx(0.252 - 0.24) and two.to_coil_s is None
    assert percentiles_ms([one, two])["n"] == 2 and percentiles_ms([one, two])["max_ms"] == pytest.approx(12.0)

