"""repro.config: a config field's docstring read from the source (each module parsed once), for every kind of
class a config can be."""

import dataclasses

from repro.config import field_docs


@dataclasses.dataclass
class Outer:
    a: int = 1
    """The outer a."""

    @dataclasses.dataclass
    class Inner:
        b: int = 2
        """The   inner
        b."""


@dataclasses.dataclass
class Child(Outer):
    a: int = 3
    """The child's a."""
    c: str = ""


def test_a_nested_class_and_a_subclass_read_their_own_docstrings():
    assert field_docs(Outer) == {"a": "The outer a."}
    assert field_docs(Outer.Inner) == {"b": "The inner b."}
    assert field_docs(Child) == {"a": "The child's a."}  # redeclared: the subclass's; c has none


def test_a_class_made_in_a_function():
    @dataclasses.dataclass
    class Local:
        d: float = 0.5
        """The local d."""

    assert field_docs(Local) == {"d": "The local d."}
