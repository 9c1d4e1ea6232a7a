"""Zeroing the coil when its process ends other than through ``close()``.

The runtime calls ``close()`` on every normal stop and after a crash of another node. For the rest, the
driver registers :class:`Failsafe`: an ``atexit`` hook (an uncaught exception, ``sys.exit``, the end of the
interpreter) and a SIGTERM handler that zeroes and then hands the signal on to whatever handler was there
before (the default one ends the process as before). The runtime stops nodes with SIGTERM and starts them
with ``PR_SET_PDEATHSIG`` so that a node gets SIGTERM when its host process dies, which reaches this handler
too. SIGKILL or a power cut cannot be caught by any software: a rig should also use its amplifier's enable
line or the card's hardware watchdog for those.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import threading
from collections.abc import Callable
from typing import Any


class Failsafe:
    """Calls ``zero`` at most once on interpreter exit or SIGTERM, until :meth:`disarm`."""

    def __init__(self, zero: Callable[[], None]) -> None:
        self._zero = zero
        self._armed = True
        self._previous: Any = None
        self._installed_signal = False
        atexit.register(self._fire)
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._on_sigterm)
            self._installed_signal = True

    def _fire(self) -> None:
        if self._armed:
            self._armed = False
            with contextlib.suppress(Exception):
                self._zero()

    def _on_sigterm(self, signum: int, frame: Any) -> None:
        self._fire()
        prev = self._previous
        if callable(prev):
            prev(signum, frame)
        elif prev != signal.SIG_IGN:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)

    def disarm(self) -> None:
        """The coil was zeroed and released normally: remove the hooks."""
        self._armed = False
        atexit.unregister(self._fire)
        if self._installed_signal and threading.current_thread() is threading.main_thread():
            if signal.getsignal(signal.SIGTERM) == self._on_sigterm:
                signal.signal(signal.SIGTERM, self._previous if self._previous is not None else signal.SIG_DFL)
            self._installed_signal = False
