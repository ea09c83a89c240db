"""Config dataclasses as CLI options: a field's docstring (the string literal under it) is its help.

CleanRL keeps an algorithm's hyperparameters in one dataclass; this module turns such a dataclass into
Typer options so the CLI help and the code never drift apart.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import sys
import textwrap
import typing
from functools import cache

import typer


@cache
def _class_bodies(module_name: str) -> dict[str, list[ast.stmt]]:
    """{class qualname: its body} of a module's source, parsed once: ``inspect.getsource`` of a class parses its
    whole module again for every class (about 0.15 s of every command's start for the configs' MROs)."""
    tree = ast.parse(inspect.getsource(sys.modules[module_name]))
    bodies = {}

    def visit(body, prefix):
        for node in body:
            if isinstance(node, ast.ClassDef):
                bodies[prefix + node.name] = node.body
                visit(node.body, f"{prefix}{node.name}.")

    visit(tree.body, "")
    return bodies


@cache
def field_docs(cls) -> dict[str, str]:
    """{field name: docstring} from the class sources (string expressions right after a field); a field
    redeclared in a subclass takes the subclass's docstring."""
    docs = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        body = _class_bodies(klass.__module__).get(klass.__qualname__)
        if body is None:  # a class made in a function: its own source
            body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body
        for node, nxt in zip(body, body[1:] + [None], strict=True):
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr) \
                    and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def union_options(configs: dict, aliases: dict[str, list[str]] | None = None, helps: dict[str, str] | None = None,
                  key_help: str = ""):
    """Decorator: give ``f(cfg, **extra)`` the union of the fields of several config dataclasses as Typer
    options, plus ``--algo`` choosing the class (``configs``: algo -> class); ``f`` gets that class's config.

    A field all classes share with one default keeps it; one whose default differs between them, or that
    only some have, defaults to None (= the chosen class's own default), and setting one the chosen class
    lacks is a ValueError.  ``helps`` overrides a field's docstring where it reads differently per class.
    """
    aliases, helps = aliases or {}, helps or {}
    fields: dict[str, dict] = {}
    for algo, cls in configs.items():
        docs, hints = field_docs(cls), typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            entry = fields.setdefault(f.name, {"doc": docs.get(f.name, ""), "hint": hints[f.name], "defaults": {}})
            entry["defaults"][algo] = f.default
    first = next(iter(configs))
    shared = {name for name, e in fields.items()
              if len(e["defaults"]) == len(configs) and len({repr(v) for v in e["defaults"].values()}) == 1}
    params = []
    for name, e in fields.items():
        names = aliases.get(name, ["--" + name.replace("_", "-")])
        if name == "algo":
            option, hint = typer.Option(first, *names, help=key_help, show_default=True), str
        elif name in shared:
            option = typer.Option(e["defaults"][first], *names, help=helps.get(name, e["doc"]), show_default=True)
            hint = e["hint"]
        else:
            by_value: dict[str, list[str]] = {}
            for algo, v in e["defaults"].items():
                by_value.setdefault(repr(v), []).append(algo)
            per_algo = "; ".join(f"{'/'.join(algos)} {v}" for v, algos in by_value.items())
            option = typer.Option(None, *names, help=f"{helps.get(name, e['doc'])} [default: {per_algo}]",
                                  show_default=False)
            hint = e["hint"] if type(None) in typing.get_args(e["hint"]) else typing.Optional[e["hint"]]  # noqa: UP045
        params.append(inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=hint, default=option))

    def wrap(func):
        extra = [p for name, p in inspect.signature(func).parameters.items() if name != "cfg"]

        def command(**kwargs):
            algo = kwargs.pop("algo")
            if algo not in configs:
                raise ValueError(f"unknown algo {algo!r}; choose one of {', '.join(configs)}")
            cls = configs[algo]
            own = {f.name for f in dataclasses.fields(cls)}
            values = {}
            for name in fields:
                if name == "algo":
                    continue
                value = kwargs.pop(name)
                if name in shared or value is not None:
                    if name not in own:
                        raise ValueError(f"--{name.replace('_', '-')} does not apply to --algo {algo}")
                    values[name] = value
            return func(cls(algo=algo, **values), **kwargs)

        command.__signature__ = inspect.Signature(extra + params)
        command.__doc__ = func.__doc__
        command.__name__ = func.__name__
        return command

    return wrap
