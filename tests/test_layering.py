"""The package's import layering, read from the source with ``ast``: every import of every module of
repro/, at module level and inside functions alike.

The layers, lowest first (a module may import its own layer and the layers below it, never one above):

    scenario / paths / errors / runs / stats / task  ->  sim  ->  safety  ->  envs  ->  algos  ->  experiments
    ->  figures  ->  cli

(``repro/runs.py`` is the run contract every layer that writes or reads a run directory uses; ``repro/task.py``
what a run trains and tests on; ``repro/stats.py`` (with its compiled kernel ``repro/bootstrap_kernel.py``) the
statistics every layer uses;
``repro/envs.py`` puts an env and its supervisor together; ``repro/algorithms.py``, the algorithm table, is
read by the algos' configs, ``repro/protocol.py`` (the evaluation protocol's seeds and streams) beside it;
``repro/interop/``, an algorithm of another library (BenchMARL), is in the algos' layer; ``repro/config.py``
turns config dataclasses into the CLI's options.)  And no
modules import each other in a circle, within a layer too.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "repro"

# module name prefix -> layer; a module is in the layer of its longest matching prefix
LAYERS = {
    "repro": 0, "repro.scenario": 0, "repro.paths": 0, "repro.errors": 0, "repro.runs": 0, "repro.task": 0,
    "repro.stats": 0, "repro.bootstrap_kernel": 0, "repro.metrics": 0,
    "repro.sim": 1,
    "repro.safety": 2,
    # the supervisor's benchmark runs envs with it (repro.envs.make_env): a tool above the envs, kept at the path
    # `repro bench supervisor` and notebook 02 import; nothing in repro.safety imports it
    "repro.safety.bench": 3,
    "repro.envs": 3,
    "repro.algos": 4, "repro.algorithms": 4, "repro.protocol": 4, "repro.interop": 4,
    "repro.experiments": 5,
    "repro.figures": 6,
    "repro.cli": 7, "repro.config": 7,
}
# Known import cycles (none left); an entry that is no longer a cycle fails the test so that it is not forgotten.
KNOWN_CYCLES: list[set[str]] = []


def modules() -> dict[str, tuple[Path, bool]]:
    """{dotted module name: (file, is a package's __init__)} of every module of repro/."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return out


def imports(mods: dict) -> dict[str, set[str]]:
    """{module: the repro modules it imports}.  ``from a.b import c`` imports the module a.b.c if there is
    one, else a.b (the package whose name it reads); an unknown name resolves to its longest known prefix."""

    def known(name: str) -> str:
        while name not in mods:
            name = name.rpartition(".")[0]
        return name

    graph = {}
    for name, (path, is_pkg) in mods.items():
        out = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                out |= {known(a.name) for a in node.names if a.name.split(".")[0] == "repro"}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the module's package
                    pkg = name if is_pkg else name.rpartition(".")[0]
                    for _ in range(node.level - 1):
                        pkg = pkg.rpartition(".")[0]
                    base = f"{pkg}.{base}" if base else pkg
                if base.split(".")[0] != "repro":
                    continue
                for a in node.names:
                    out.add(f"{base}.{a.name}" if f"{base}.{a.name}" in mods else known(base))
        out.discard(name)
        graph[name] = out
    return graph


def layer(module: str) -> int:
    prefix = module
    while prefix not in LAYERS:
        prefix = prefix.rpartition(".")[0]
    return LAYERS[prefix]


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(comp)
    return out


def test_every_module_has_a_layer():
    top = {name.split(".")[1] for name in modules() if name != "repro"}
    assert {t for t in top if f"repro.{t}" not in LAYERS} == set(), "place the new module in LAYERS"


def test_no_upward_import():
    """E.g. sim never imports safety: the supervisor is handed to an env through the interface sim declares
    (repro.sim.env.Supervisor), and composed with it in repro/envs.py."""
    graph = imports(modules())
    upward = sorted(f"{m} (layer {layer(m)}) imports {t} (layer {layer(t)})"
                    for m, targets in graph.items() for t in targets if layer(t) > layer(m))
    assert upward == []


def test_no_import_cycle():
    found = cycles(imports(modules()))
    assert [c for c in found if c not in KNOWN_CYCLES] == []
    assert [c for c in KNOWN_CYCLES if c not in found] == [], "a known cycle is gone: remove its KNOWN_CYCLES entry"


def test_the_reader_sees_function_local_and_relative_imports(tmp_path, monkeypatch):
    """The checks above read what they claim: imports inside functions and relative ones are edges."""
    pkg = tmp_path / "repro"
    (pkg / "sim").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sim" / "__init__.py").write_text("from .env import X\n")
    (pkg / "sim" / "env.py").write_text("def f():\n    from repro.safety import supervise\n")
    (pkg / "safety.py").write_text("from repro.sim import env\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    graph = imports(modules())
    assert graph == {"repro": set(), "repro.sim": {"repro.sim.env"}, "repro.sim.env": {"repro.safety"},
                     "repro.safety": {"repro.sim.env"}}
    assert cycles(graph) == [{"repro.sim.env", "repro.safety"}]
