"""camcal._dataclass.dataclass behaves as the standard library's decorator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from camcal._dataclass import dataclass


def _pair(**options):
    """The same class body decorated by the standard library and by camcal."""
    out = []
    for deco in (dataclasses.dataclass, dataclass):
        @deco(**options)
        class Point:
            """A point."""

            x: float
            y: float = 2.0
            tags: list = dataclasses.field(default_factory=list)
            hidden: int = dataclasses.field(default=0, repr=False, compare=False)

        out.append(Point)
    return out


@pytest.mark.parametrize("options", [{}, {"frozen": True}, {"eq": False},
                                     {"frozen": True, "eq": False}, {"repr": False}])
def test_same_behaviour_as_the_standard_dataclass(options):
    std, ours = _pair(**options)
    a, b = std(1.0, tags=["t"], hidden=3), ours(1.0, tags=["t"], hidden=3)
    if options.get("repr", True):
        assert repr(b) == repr(a).replace(std.__qualname__, ours.__qualname__)
        assert repr(b) == "_pair.<locals>.Point(x=1.0, y=2.0, tags=['t'])"
    else:
        assert repr(b).startswith("<")  # object's own
    same = ours(1.0, tags=["t"], hidden=99)  # hidden is not compared
    other = ours(1.5, tags=["t"])
    if options.get("eq", True):
        assert (b == same) is True and (b == other) is False
        assert (std(1.0, tags=["t"]) == std(1.0, tags=["t"], hidden=9)) is True
        assert b.__eq__(std(1.0, tags=["t"])) is NotImplemented  # another class
    else:
        assert (b == same) is False and b == b
    eq, frozen = options.get("eq", True), options.get("frozen", False)
    if eq and frozen:
        t1, t2 = ours(1.0, tags=()), ours(1.0, tags=(), hidden=5)
        assert hash(t1) == hash(t2) == hash(std(1.0, tags=()))  # the fields' tuple
    elif eq:
        assert ours.__hash__ is None and std.__hash__ is None
        with pytest.raises(TypeError):
            hash(b)
    else:
        assert hash(b) == object.__hash__(b)
    if frozen:
        with pytest.raises(dataclasses.FrozenInstanceError):
            b.x = 2.0
        with pytest.raises(dataclasses.FrozenInstanceError):
            del b.x
    else:
        b.x = 2.0
        assert b.x == 2.0
    assert [f.name for f in dataclasses.fields(b)] == ["x", "y", "tags", "hidden"]
    c = dataclasses.replace(ours(1.0), y=5.0)
    assert (c.x, c.y) == (1.0, 5.0)


def test_own_methods_and_subclasses_are_kept():
    @dataclass(frozen=True)
    class Base:
        """Base."""

        a: int

        def __repr__(self) -> str:
            return "own"

    @dataclass(frozen=True)
    class Child(Base):
        """Child."""

        b: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))

    assert repr(Base(1)) == "own"
    assert repr(Child(1)) == "test_own_methods_and_subclasses_are_kept.<locals>.Child(a=1, " \
        "b=array([0., 0.]))"
    with pytest.raises(ValueError):  # arrays compare element-wise, as with the standard one
        Child(1) == Child(1)  # noqa: B015
    assert Base(1) == Base(1) and Base(1) != Base(2)


def test_a_recursive_value_is_shown_as_the_standard_one_shows_it():
    @dataclass
    class Node:
        """Node."""

        nxt: object = None

    n = Node()
    n.nxt = n
    assert repr(n) == "test_a_recursive_value_is_shown_as_the_standard_one_shows_it.<locals>." \
        "Node(nxt=...)"
