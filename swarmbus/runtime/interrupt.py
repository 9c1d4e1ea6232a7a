"""Ctrl-C and SIGTERM that end the host even while its main thread is stuck in a call that does not return.

Python runs a signal handler only once the main thread is back in Python code, and a call into Zenoh (a put
waiting on a congested link, an undeclare waiting for a callback) can hold it longer than anyone at a rig
will wait. The C-level handler also writes each signal's number to a wakeup pipe, so a thread here sees a
Ctrl-C at once: it asks the host to stop, and if the host has not ended ``force_after_s`` later, or on a
second Ctrl-C, it says where the main thread was, ends the nodes and exits with 130.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from types import TracebackType
from typing import Any

#: Seconds from the first Ctrl-C to the forced end; an orderly stop takes under 2 s.
FORCE_AFTER_S = 5.0
INTERRUPTED_EXIT_CODE = 130
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class InterruptGuard:
    """While entered (in the main thread), Ctrl-C and SIGTERM call ``on_interrupt`` from a watcher thread.

    ``end_nodes`` must end every child process without waiting on the main thread; ``say`` prints a line.
    """

    def __init__(self, on_interrupt: Callable[[], None], end_nodes: Callable[[], None], say: Callable[[str], Any],
                 force_after_s: float = FORCE_AFTER_S) -> None:
        self.on_interrupt = on_interrupt
        self.end_nodes = end_nodes
        self.say = say
        self.force_after_s = force_after_s
        self._done = threading.Event()

    def __enter__(self) -> InterruptGuard:
        self._read_fd, self._write_fd = os.pipe()
        os.set_blocking(self._write_fd, False)
        self._previous_fd = signal.set_wakeup_fd(self._write_fd, warn_on_full_buffer=False)
        # The watcher thread acts; this handler only replaces the default, which would raise in the main thread.
        self._previous = {s: signal.signal(s, lambda *_: None) for s in _STOP_SIGNALS}
        self._thread = threading.Thread(target=self._watch, name="interrupt-watch", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._done.set()
        os.write(self._write_fd, b"\0")  # wake the watcher
        self._thread.join(timeout=1.0)
        signal.set_wakeup_fd(self._previous_fd)
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        os.close(self._read_fd)
        os.close(self._write_fd)

    def _watch(self) -> None:
        interrupts = 0
        deadline: float | None = None
        while not self._done.is_set():
            timeout = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self._read_fd], [], [], timeout)
            if self._done.is_set():
                return
            if not ready:
                self._force(f"it had not ended {self.force_after_s:g} s after the interrupt")
                return
            interrupts += sum(b in _STOP_SIGNALS for b in os.read(self._read_fd, 64))
            if interrupts and deadline is None:
                deadline = time.monotonic() + self.force_after_s
                self.on_interrupt()
            if interrupts >= 2:
                self._force("a second interrupt came")
                return

    def _force(self, why: str) -> None:
        frame = sys._current_frames().get(threading.main_thread().ident or -1)
        where = "".join(traceback.format_stack(frame)[-3:]).rstrip() if frame is not None else "  (unknown)"
        self.say(f"host ending by force: {why}. Its nodes get SIGTERM now (a recorder still closes its file). "
                 f"The host was stuck in:\n{where}")
        self.end_nodes()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(INTERRUPTED_EXIT_CODE)
