"""repro.figures.overlap: a call in a forked child gives its result or its exception (its own class, message and
attributes), a child that dies is an error, and one core does the call in turn."""

import os
from pathlib import Path

import pytest

from repro.errors import UnwritableError
from repro.figures import overlap


def _pid_and(x):
    return os.getpid(), x * 2


def _unwritable(path):
    raise UnwritableError(path, OSError(30, "Read-only file system"))


def _dies():
    os._exit(3)


def test_the_result_comes_from_another_process():
    pid, value = overlap.in_child(_pid_and, 21)()
    assert value == 42
    assert pid != os.getpid() or overlap.cores() < 2


def test_the_childs_exception_keeps_its_class_message_and_attributes():
    wait = overlap.in_child(_unwritable, "/ro/fig.pdf")
    with pytest.raises(UnwritableError, match="cannot write /ro/fig.pdf: Read-only file system") as e:
        wait()
    assert e.value.path == Path("/ro/fig.pdf")


@pytest.mark.skipif(overlap.cores() < 2, reason="one core: no child")
def test_a_child_that_dies_is_an_error():
    with pytest.raises(RuntimeError, match="ended without a result"):
        overlap.in_child(_dies)()


def test_one_core_does_it_in_turn(monkeypatch):
    monkeypatch.setattr(overlap, "cores", lambda: 1)
    assert overlap.in_child(_pid_and, 1)() == (os.getpid(), 2)



@pytest.mark.skipif(overlap.cores() < 2, reason="one core: no child")
def test_what_the_child_prints_is_not_lost():
    """stdout to a pipe is block-buffered: the child flushes before its os._exit."""
    import subprocess
    import sys

    code = "from repro.figures.overlap import in_child; in_child(print, 'from the child')()"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    assert out == "from the child\n"
