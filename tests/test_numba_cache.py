"""The numba cache key (repro/__init__.py): the files compiled code can depend on, and only those."""

from pathlib import Path

import repro

ROOT = Path(repro.__file__).resolve().parent


def _names(paths, root):
    return {p.relative_to(root).as_posix() for p in paths}


def test_the_kernels_and_what_they_import_are_keyed():
    keyed = _names(repro.numba_sources(ROOT), ROOT)
    assert {"sim/rules.py", "sim/dynamics.py", "sim/road.py", "sim/fast.py", "safety/kernel.py", "safety/prediction.py",
            "safety/legacy.py", "scenario.py", "algos/nets.py"} <= keyed
    for path in ROOT.rglob("*.py"):
        if any(line.startswith(("from numba", "import numba")) for line in path.read_text().splitlines()):
            assert path.relative_to(ROOT).as_posix() in keyed
    # code no kernel imports: editing it keeps the compiled kernels
    assert not {"cli.py", "figures/scenes.py", "experiments/replay.py", "sim/highway.py"} & keyed


def test_module_level_imports_are_followed_transitively(tmp_path):
    pkg = tmp_path / "repro"
    (pkg / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "",
        "kernel.py": "import numpy\nfrom numba import njit\nfrom repro.sub import (\n    consts,  # the constants\n"
                     "    helper as h,\n)\nimport repro.other\n",
        "sub/__init__.py": "",
        "sub/consts.py": "from repro import deep\n",
        "sub/helper.py": "X = 1\n",
        "other.py": "",
        "deep.py": "",
        "unrelated.py": "from repro import kernel\n",  # imports a kernel, but no kernel imports it
        "local.py": "def f():\n    from repro import unrelated\n",
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    assert _names(repro.numba_sources(pkg), pkg) == {"kernel.py", "__init__.py", "sub/__init__.py", "sub/consts.py",
                                                      "sub/helper.py", "other.py", "deep.py"}


def test_an_empty_cache_is_announced_once_to_a_terminal(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("REPRO_COMPILE_NOTED", raising=False)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    repro.note_numba_compile()
    repro.note_numba_compile()
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("compiling the simulator (numba, once") and str(tmp_path) in lines[0]
    monkeypatch.delenv("REPRO_COMPILE_NOTED")
    (tmp_path / "k.nbi").write_bytes(b"")  # a cache with kernels in it: nothing to say
    repro.note_numba_compile()
    assert capsys.readouterr().err == ""
