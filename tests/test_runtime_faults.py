"""Faults of a run over real processes: malformed messages under the sim clock, restarts under both clocks,
a coil that crashes with current flowing, a recorder killed mid-run; and readers of damaged or foreign files."""

from __future__ import annotations

import os
import signal
import subprocess
import textwrap
import time
from pathlib import Path

from conftest import SWARMBUS, run_cli

from swarmbus.contract.messages import Swarm, encode
from swarmbus.record.mcap_file import McapRecorder, read_recording

WALKERS = """
rig = "faults"
seed = 3
[clock]
mode = "{mode}"
node_timeout_s = 10.0
[policy]
on_crash = "{policy}"
max_restarts = 1
backoff_s = 0.2
[nodes.walk]
plugin = "walker"
[nodes.walk.params]
{walk}
[nodes.home]
plugin = "homing"
[nodes.home.params]
{home}
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "p.toml"
    p.write_text(textwrap.dedent(text))
    return p


def up(tmp_path: Path, text: str, port: int, duration: str = "3", timeout: float = 90) -> subprocess.CompletedProcess[str]:
    return run_cli("up", str(write(tmp_path, text)), "--duration", duration, "--record", str(tmp_path / "run.mcap"),
                   "--port", str(port), timeout=timeout)


def test_malformed_messages_under_the_sim_clock_are_dropped_counted_and_nothing_hangs(walker_dist, tmp_path, port):
    out = up(tmp_path, WALKERS.format(mode="sim", policy="stop", walk="bad_every = 4", home=""), port)
    err = " ".join(out.stderr.split())
    assert out.returncode == 0, err
    # 30 walker ticks in 3 s, every 4th with x_um = null: 7 dropped by homing and set aside by the recorder.
    assert "home: 7 dropped on 'swarm' from walk" in err and "recorder: 7 dropped on 'swarm' from walk" in err
    rec = read_recording(tmp_path / "run.mcap")
    assert len(rec.topic("swarm")) == 23 and len(rec.topic("command")) == 23 and len(rec.topic("dropped")) == 7
    assert all(m.data["sender"].startswith("walk:") for m in rec.topic("dropped"))
    assert "from walk:" in (tmp_path / "run.logs" / "home.log").read_text()


def test_a_node_restarted_under_the_sim_clock_rejoins_at_the_current_step(walker_dist, tmp_path, port):
    marker = tmp_path / "crashed"
    text = WALKERS.format(mode="sim", policy="restart", walk="", home=f'crash_once_file = "{marker}"')
    t0 = time.monotonic()
    out = up(tmp_path, text, port, duration="4")
    err = " ".join(out.stderr.split())
    assert out.returncode == 0, err
    assert time.monotonic() - t0 < 60  # far less than node_timeout_s per tick
    assert marker.exists() and "restarting 'home'" in err and "home rejoined the sim clock" in err
    rec = read_recording(tmp_path / "run.mcap")
    stamps = [m.stamp_ns for m in rec.topic("command")]
    # The clock waited for the restart: one command per walker tick but the one that crashed the node.
    assert stamps[0] == 0 and stamps[-1] == 3_900_000_000 and len(stamps) == 39
    assert stamps == sorted(stamps)


def test_a_coil_that_crashes_with_current_flowing_leaves_it_at_zero(walker_dist, tmp_path, port):
    csv = tmp_path / "coil.csv"
    text = WALKERS.format(mode="wall", policy="stop", walk="step_um = 1.0", home="") + textwrap.dedent(f"""
    [nodes.coil]
    plugin = "faulty_coil"
    rate_hz = 100.0
    [nodes.coil.params]
    dry_run_log = "{csv}"
    """)
    out = up(tmp_path, text, port, duration="10")
    err = " ".join(out.stderr.split())
    assert out.returncode == 1 and "coil driver failed on purpose with current flowing" in err
    rows = [tuple(float(v) for v in r.split(",")) for r in csv.read_text().splitlines()]
    assert any(any(v) for v in rows) and rows[-1] == (0.0, 0.0, 0.0)
    assert max(abs(v) for r in rows for v in r) <= 8.0


def _pid_of(name: str, parent: int) -> int | None:
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
                if int(stat.rsplit(")", 1)[1].split()[1]) == parent and (entry / "comm").read_text().strip() == name:
                    return int(entry.name)
            except (OSError, ValueError, IndexError):
                pass
    return None


def test_a_restarted_recorder_continues_the_same_recording(walker_dist, tmp_path, port):
    text = WALKERS.format(mode="wall", policy="restart", walk="step_um = 1.0", home="")
    host = subprocess.Popen([SWARMBUS, "up", str(write(tmp_path, text)), "--duration", "6", "--record",
                             str(tmp_path / "run.mcap"), "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while (pid := _pid_of("sb:recorder", host.pid)) is None or not (tmp_path / "run.mcap").exists() \
            or (tmp_path / "run.mcap").stat().st_size < 3000:
        assert time.monotonic() < deadline and host.poll() is None
        time.sleep(0.1)
    time.sleep(1.0)
    os.kill(pid, signal.SIGKILL)  # the worst case: no chance to finish the file
    _, err = host.communicate(timeout=60)
    err = " ".join(err.split())
    assert "restarting 'recorder'" in err
    rec = read_recording(tmp_path / "run.mcap")
    assert not rec.truncated and "profile" in rec.metadata
    stamps = sorted(m.data["wall_ns"] for m in rec.topic("swarm"))
    span_s = (stamps[-1] - stamps[0]) * 1e-9
    gaps = [(b - a) * 1e-9 for a, b in zip(stamps, stamps[1:], strict=False)]
    # Messages from before the kill and after the restart in one file; the hole is the chunk in flight
    # (at most 1 s, chunk_seconds) plus the restart (backoff 0.2 s and the start of a process).
    assert span_s > 4.0 and max(gaps) < 4.0
    assert not (tmp_path / "run.mcap.before-restart").exists()
    assert "continued the recording" in (tmp_path / "run.logs" / "recorder.log").read_text()


def _recording(path: Path, n: int = 3000) -> Path:
    rec = McapRecorder(path, {"run": {"seed": "1"}}, chunk_size=4096)
    for i in range(n):
        rec.write("swarm", encode(Swarm(stamp_ns=i * 10_000_000, x_um=float(i), y_um=1.0)), i * 10_000_000)
    rec.finish()
    return path


def test_recover_refuses_to_overwrite_its_input(tmp_path):
    src = _recording(tmp_path / "run.mcap")
    size = src.stat().st_size
    for target in (str(src), str(tmp_path / "." / "run.mcap")):
        out = run_cli("record", "recover", str(src), "-o", target)
        assert out.returncode == 2 and "refusing to recover a recording onto itself" in " ".join(out.stderr.split())
    assert src.stat().st_size == size and len(read_recording(src).messages) == 3000


def test_recover_salvages_around_a_corrupt_chunk_and_says_what_was_lost(tmp_path):
    src = _recording(tmp_path / "run.mcap")
    data = bytearray(src.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = os.urandom(64)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    out = run_cli("record", "recover", str(bad), "-o", str(tmp_path / "fixed.mcap"))
    msg = " ".join(out.stderr.split())
    assert out.returncode == 0, msg
    rec = read_recording(tmp_path / "fixed.mcap")
    lost = 3000 - len(rec.messages)
    assert 0 < lost < 200  # one or two 4 KB chunks, not everything
    assert f"{len(rec.messages)} messages written" in msg and f"{lost} message(s) over" in msg
    xs = [m.data["x_um"] for m in rec.messages]
    assert xs[0] == 0.0 and xs[-1] == 2999.0  # both sides of the damage
    info = run_cli("record", "info", str(bad))
    assert info.returncode == 0 and "damaged chunk(s) skipped" in " ".join(info.stdout.split())
    report = run_cli("report", str(bad), "--no-figures")
    assert report.returncode == 0 and "damaged recording" in report.stdout


def test_readers_of_something_that_is_not_mcap_exit_non_zero_with_one_sentence(tmp_path):
    files = {"random.mcap": os.urandom(4096), "empty.mcap": b"", "README.md": b"# swarmbus\n\nA readme.\n"}
    for name, content in files.items():
        path = tmp_path / name
        path.write_bytes(content)
        for verb in (["report", "--out", str(tmp_path / "figs")], ["record", "info"], ["logs"],
                     ["record", "recover"]):
            out = run_cli(*verb[:1 + (verb[0] == "record")], str(path), *verb[1 + (verb[0] == "record"):])
            err = " ".join(out.stderr.split())
            assert out.returncode == 2, (verb, name, out.stdout, err)
            assert f"{path}: not an MCAP recording" in err and "Traceback" not in err
    assert not (tmp_path / "figs").exists() and not list(tmp_path.glob("*.recovered.mcap"))


def test_the_recorder_keeps_messages_whose_stamps_do_not_fit_mcap_times(tmp_path):
    """A sender's stamp_ns outside MCAP's unsigned 64-bit times (negative, too large, not a number) is recorded
    at its receipt time instead of crashing the recorder, under both clocks (found by the safety bus fuzz)."""
    from mcap.reader import make_reader

    payloads = [b'{"stamp_ns":-5,"x_um":1.0}', b'{"stamp_ns":18446744073709551616,"x_um":2.0}',
                b'{"stamp_ns":1e999,"x_um":3.0}', b'{"stamp_ns":[1],"x_um":4.0}', b'{"stamp_ns":7,"x_um":5.0}']
    for sim_epoch in (None, 2 ** 63):
        path = tmp_path / f"stamps-{sim_epoch}.mcap"
        rec = McapRecorder(path, sim_epoch_ns=sim_epoch)
        for i, data in enumerate(payloads):
            rec.write("swarm", data, 1_000 + i)
        rec.finish()
        with path.open("rb") as fh:
            got = [(m.data, m.log_time) for _, _, m in make_reader(fh).iter_messages()]
        assert sorted(d for d, _ in got) == sorted(payloads)
        assert all(0 <= t < 2 ** 64 for _, t in got)
