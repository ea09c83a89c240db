"""A figure's independent pieces of work overlapped on the machine's second core: one call in a forked child.

``wait = in_child(fn, *args)`` forks; the child runs ``fn(*args)`` and sends its result back pickled through a
pipe while the parent goes on with other work; ``wait()`` returns that result, or raises the child's exception
(of its own class, with its message and attributes: a ``ReproUsageError`` stays one, so the CLI still prints one
line and exits 2).  fork: the child inherits every imported module and the parent's objects (a drawn figure), and
must run only code that starts no threads of ours.  With one core (or no fork) ``wait()`` runs ``fn(*args)``
itself: the same result, in turn.
"""

from __future__ import annotations

import contextlib
import gc
import os
import pickle
import signal
import sys
import traceback
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def in_child(fn: Callable[..., T], *args) -> Callable[[], T]:
    """Start ``fn(*args)`` in a forked child; the returned function waits for it and gives its result."""
    if cores() < 2 or not hasattr(os, "fork"):
        return lambda: fn(*args)
    read_end, write_end = os.pipe()
    gc.freeze()  # the child's collector leaves the inherited objects alone: no copy-on-write of every page they are on
    try:
        pid = os.fork()
    except OSError:  # no process to spare: in turn
        pid = None
    if pid == 0:
        _child(fn, args, read_end, write_end)
    gc.unfreeze()
    if pid is None:
        os.close(read_end)
        os.close(write_end)
        return lambda: fn(*args)
    os.close(write_end)

    def wait() -> T:
        try:
            with os.fdopen(read_end, "rb") as pipe:
                payload = pipe.read()
        except BaseException:
            os.kill(pid, signal.SIGTERM)  # the parent was interrupted: end the child it started
            raise
        finally:
            _, status = os.waitpid(pid, 0)
        if not payload:
            raise RuntimeError(f"the forked child of {fn!r} ended without a result (wait status {status})")
        ok, value = pickle.loads(payload)
        if not ok:
            raise _rebuilt(*value)
        return value

    return wait


def _child(fn, args, read_end: int, write_end: int):
    """The child's whole life: ``fn(*args)``, its result or exception pickled into the pipe, then ``os._exit`` (no
    atexit handlers, no buffered output of the parent written twice); never returns into the parent's code."""
    code = 1
    try:
        os.close(read_end)
        try:
            payload = pickle.dumps((True, fn(*args)))
        except KeyboardInterrupt:
            os._exit(130)  # Ctrl-C reached the whole process group: the parent reports it
        except BaseException as e:  # noqa: BLE001 - every failure goes back to the parent
            payload = _failure(e)
        with os.fdopen(write_end, "wb") as pipe:
            pipe.write(payload)
        code = 0
    finally:
        for stream in (sys.stdout, sys.stderr):  # what the child printed itself (os._exit flushes nothing)
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)


def _failure(e: BaseException) -> bytes:
    """The child's exception as (class, args, attributes, traceback text), pickled: rebuilt without calling its
    ``__init__``, whose parameters need not be its ``args`` (``UnwritableError(path, error)``); a RuntimeError with
    its message when it does not pickle."""
    text = "".join(traceback.format_exception(e))
    try:
        return pickle.dumps((False, (type(e), e.args, vars(e), text)))
    except Exception:  # noqa: BLE001 - an attribute or class that does not pickle
        return pickle.dumps((False, (RuntimeError, (f"{type(e).__name__}: {e}",), {}, text)))


def _rebuilt(cls: type[BaseException], args: tuple, attrs: dict, text: str) -> BaseException:
    e = cls.__new__(cls, *args)
    e.args = args
    e.__dict__.update(attrs)
    e.add_note(f"raised in the forked child:\n{text}")  # in a traceback (REPRO_DEBUG=1), not in the one-line error
    return e
