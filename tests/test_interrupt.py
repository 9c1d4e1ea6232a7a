"""The host's interrupt guard (swarmbus/runtime/interrupt.py) in a real process with real signals: Ctrl-C ends
it within the force time even while its main thread is blocked in a native call, and a second Ctrl-C at once;
its child processes end with it."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from support.cli import alive

#: A host stand-in: one child process, then the main thread blocked in os.read, as in a Zenoh call that
#: never returns (the GIL released, no Python signal handler can run).
STUCK_HOST = textwrap.dedent("""
    import os, subprocess, sys
    from swarmbus.runtime.interrupt import InterruptGuard

    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"], start_new_session=True)
    print(child.pid, flush=True)

    def end_nodes():
        child.terminate()
        child.wait(5)

    read_end, _ = os.pipe()
    with InterruptGuard(lambda: print("asked to stop", flush=True), end_nodes, print, force_after_s={force}):
        print("blocking", flush=True)
        os.read(read_end, 1)
    print("left the guard", flush=True)
""")


def _start(tmp_path: Path, force_after_s: float) -> tuple[subprocess.Popen[str], int]:
    script = tmp_path / "stuck_host.py"
    script.write_text(STUCK_HOST.format(force=force_after_s))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    child = int(proc.stdout.readline())  # type: ignore[union-attr]
    assert proc.stdout.readline().strip() == "blocking"  # type: ignore[union-attr]
    return proc, child


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_ends_a_stuck_host_after_the_force_time_with_its_children(tmp_path: Path, sig: int) -> None:
    proc, child = _start(tmp_path, force_after_s=1.0)
    t0 = time.monotonic()
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=30)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 130, out
    assert 1.0 <= elapsed < 1.0 + 4.0, elapsed  # never before the force time; a loaded machine may add seconds
    assert "asked to stop" in out and "left the guard" not in out
    assert "host ending by force" in out and "os.read(read_end, 1)" in out, out  # where it was stuck
    assert not alive({child})


def test_second_interrupt_ends_a_stuck_host_at_once(tmp_path: Path) -> None:
    proc, child = _start(tmp_path, force_after_s=60.0)
    proc.send_signal(signal.SIGINT)
    assert proc.stdout.readline().strip() == "asked to stop"  # type: ignore[union-attr]
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 130, out
    assert time.monotonic() - t0 < 10.0  # not the 60 s of the force time
    assert "a second interrupt came" in out
    assert not alive({child})


def test_a_host_that_ends_in_time_leaves_the_guard_normally(tmp_path: Path) -> None:
    script = tmp_path / "quick_host.py"
    script.write_text(textwrap.dedent("""
        import signal, threading
        from swarmbus.runtime.interrupt import InterruptGuard

        stop = threading.Event()
        # the handler before (a shell that starts the suite in the background hands SIGINT on ignored)
        before = signal.getsignal(signal.SIGINT)
        with InterruptGuard(stop.set, lambda: print("forced"), print, force_after_s=5.0):
            print("waiting", flush=True)
            stop.wait(60)
        print("stopped", stop.is_set(), signal.getsignal(signal.SIGINT) is before, flush=True)
    """))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "waiting"  # type: ignore[union-attr]
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert out.strip() == "stopped True True"  # the previous handler is back; nothing was forced
