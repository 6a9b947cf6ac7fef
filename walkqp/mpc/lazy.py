"""A dense matrix field of a frozen data class that may be built on first access.

:class:`DenseField` is a data descriptor used as the default of a dataclass
field (``G: np.ndarray = DenseField()``).  The value given to ``__init__`` is
either an array, stored as is, or a :class:`Deferred` (a callable with no
arguments), called on the first read of the attribute and replaced by its
result.  The field keeps no default (class access raises AttributeError, so
``dataclasses`` treats it as required), and since the value lives in the
instance ``__dict__`` under the field's name, pickling, ``copy`` and
``dataclasses.replace`` see the built array: a :class:`Deferred` pickles as
the array it builds.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


class Deferred:
    """An array to be built on demand: ``Deferred(fn)()`` is ``fn()``."""

    __slots__ = ("fn",)

    def __init__(self, fn: Callable[[], np.ndarray]) -> None:
        self.fn = fn

    def __call__(self) -> np.ndarray:
        return self.fn()

    def __reduce__(self) -> tuple[Any, ...]:
        # a deferred value crosses a pipe (or a pickle file) as the array itself
        return (np.asarray, (self.fn(),))


class DenseField:
    """Data descriptor: an array field whose value may be a :class:`Deferred`."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, objtype: type | None = None) -> Any:
        if obj is None:
            raise AttributeError(self.name)  # no class-level default
        value = obj.__dict__[self.name]
        if isinstance(value, Deferred):
            value = value()
            obj.__dict__[self.name] = value
        return value

    def __set__(self, obj: Any, value: Any) -> None:
        # reached from the dataclass __init__ (object.__setattr__); a frozen
        # class's own __setattr__ still refuses assignment after construction
        obj.__dict__[self.name] = value


def is_built(obj: Any, name: str) -> bool:
    """Has the field ``name`` of ``obj`` been built (or was it given as an array)?"""
    return not isinstance(obj.__dict__.get(name), Deferred)
