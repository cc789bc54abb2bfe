"""Ctrl-C and SIGTERM as a request to stop at the next safe point, for every command alike.

`install()` (the CLI's first step, and `run()` for API callers) turns both signals into a flag; long
work calls `check()` at its safe points (between bodies and lattice candidates while meshing, between
render-piece cells, between substep chunks, between fracture nodes, between frames), which raises
KeyboardInterrupt once the flag is up, so the run ends with its video closed and its JSON marked
"interrupted". A second Ctrl-C while the first is pending stops at once. Code inside Taichi's compiler
cannot be interrupted; the flag is honoured as soon as it returns.
"""
from __future__ import annotations

import signal
import threading

_requested = False
_installed = False
_signal = None
_previous = {}


def _handler(signum, frame):
    global _requested, _signal
    if _requested and signum == signal.SIGINT:
        raise KeyboardInterrupt     # asked twice: stop now
    _requested, _signal = True, signum


def install() -> bool:
    """Route SIGINT and SIGTERM to the flag (main thread only). Returns whether this call installed them
    (False when already installed, or off the main thread)."""
    global _installed
    if _installed or threading.current_thread() is not threading.main_thread():
        return False
    for s in (signal.SIGINT, signal.SIGTERM):
        _previous[s] = signal.signal(s, _handler)
    _installed = True
    return True


def uninstall() -> None:
    """Give the signals back to the handlers they had before `install()` and lower the flag."""
    global _installed
    if _installed and threading.current_thread() is threading.main_thread():
        for s, handler in _previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        _previous.clear()
        _installed = False
    clear()


def requested() -> bool:
    return _requested


def clear() -> None:
    global _requested, _signal
    _requested, _signal = False, None


def name() -> str:
    """The signal that asked to stop ("SIGINT", "SIGTERM"), or ""."""
    return signal.Signals(_signal).name if _signal is not None else ""


def check() -> None:
    """Raise KeyboardInterrupt if a stop was asked for."""
    if _requested:
        raise KeyboardInterrupt(name() or "interrupted")
