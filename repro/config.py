"""Config dataclasses as CLI options: a field's docstring (the string literal under it) is its help.

CleanRL keeps an algorithm's hyperparameters in one dataclass; this module turns such a dataclass into
Typer options so the CLI help and the code never drift apart.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
import typing
from functools import cache

import typer


@cache
def field_docs(cls) -> dict[str, str]:
    """{field name: docstring} from the class source (string expressions right after a field)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:] + [None], strict=True):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr) \
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def dataclass_options(cls, aliases: dict[str, list[str]] | None = None, skip: tuple[str, ...] = ()):
    """Decorator: give a function ``f(cfg: cls, **extra)`` the dataclass fields as Typer options."""
    aliases = aliases or {}
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)

    def wrap(func):
        extra = [p for name, p in inspect.signature(func).parameters.items() if name != "cfg"]
        params = []
        for f in dataclasses.fields(cls):
            if f.name in skip:
                continue
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            names = aliases.get(f.name, ["--" + f.name.replace("_", "-")])
            params.append(inspect.Parameter(
                f.name, inspect.Parameter.KEYWORD_ONLY, annotation=hints[f.name],
                default=typer.Option(default, *names, help=docs.get(f.name, ""), show_default=True)))

        def command(**kwargs):
            values = {f.name: kwargs.pop(f.name) for f in dataclasses.fields(cls) if f.name in kwargs}
            return func(cls(**values), **kwargs)

        command.__signature__ = inspect.Signature(extra + params)
        command.__doc__ = func.__doc__
        command.__name__ = func.__name__
        return command

    return wrap
