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

:class:`Template` makes instances of such a frozen data class (the window
QP, its structure) from the field values they share and the few that change
per instance, without one ``object.__setattr__`` per field.
"""

from __future__ import annotations

import dataclasses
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


def built_state(obj: Any) -> dict[str, Any]:
    """``obj.__dict__`` with every :class:`Deferred` value replaced by a fresh build of it.

    The ``__getstate__`` of a class with :class:`DenseField` fields: a pickle
    or a deep copy carries arrays, each instance its own (one
    :class:`Deferred` may be shared by many instances, and a pickle memoizes
    by object: pickled as itself it would come back as one array shared by
    all of them), and the instance's own field stays unbuilt.
    """
    state = obj.__dict__
    if any(isinstance(v, Deferred) for v in state.values()):
        state = {k: v() if isinstance(v, Deferred) else v for k, v in state.items()}
    return state


_new = object.__new__
_set = object.__setattr__


class Template:
    """Instances of a frozen data class that share most of their field values.

    A frozen data class's ``__init__`` sets each field through
    ``object.__setattr__`` (about 0.1-0.2 us a field); a window builder makes
    one :class:`walkqp.mpc.qp.WindowQP` (15 fields) per control period, of
    which six (P, A, the layout, ...) are the same for every window of a
    frame.  A template holds those ``shared`` values, checked once against
    the class's fields, and :meth:`new` makes the instance from the others:
    the instance's ``__dict__`` is the given dict plus the shared values, which
    is exactly what ``cls(**shared, **values)`` stores (a
    :class:`DenseField` keeps its value, array or :class:`Deferred`, in
    ``__dict__`` under its name as well).  The instance is a plain instance of
    ``cls``: frozen, comparable, picklable, ``dataclasses.replace`` works.

    Parameters
    ----------
    cls : a data class without ``__post_init__``, ``__slots__``, init-only
        variables, default factories, or data descriptors on its fields other
        than :class:`DenseField` (all of which ``__init__`` runs and
        :meth:`new` would skip).
    shared : field name -> value common to every instance of this template.
    varying : the names :meth:`new` is given; with ``shared`` and the fields
        that keep their defaults, exactly the class's fields.
    """

    __slots__ = ("cls", "shared", "varying")

    def __init__(self, cls: type, shared: dict[str, Any], varying: tuple[str, ...]) -> None:
        fields = {f.name: f for f in dataclasses.fields(cls)}
        if hasattr(cls, "__post_init__") or "__slots__" in cls.__dict__:
            raise TypeError(f"{cls.__name__}: __post_init__ or __slots__ would be skipped")
        if any(not f.init for f in fields.values()):
            raise TypeError(f"{cls.__name__}: a field outside __init__")
        given = set(shared) | set(varying)
        if set(shared) & set(varying) or not given <= set(fields):
            raise TypeError(f"{cls.__name__}: shared {sorted(shared)}, varying {list(varying)}")
        full = dict(shared)
        for name, f in fields.items():
            desc = cls.__dict__.get(name)
            if hasattr(desc, "__set__") and not isinstance(desc, DenseField):
                raise TypeError(f"{cls.__name__}.{name}: a data descriptor would be skipped")
            if f.default_factory is not dataclasses.MISSING:
                raise TypeError(f"{cls.__name__}.{name}: a default factory would be skipped")
            if name not in given:
                if f.default is dataclasses.MISSING:
                    raise TypeError(f"{cls.__name__}.{name}: no value and no default")
                full[name] = f.default
        self.cls = cls
        self.shared = full
        self.varying = tuple(varying)

    def new(self, values: dict[str, Any]) -> Any:
        """The instance ``cls(**shared, **values)``; ``values`` (exactly :attr:`varying`) becomes its ``__dict__``."""
        values.update(self.shared)
        obj = _new(self.cls)
        _set(obj, "__dict__", values)
        return obj
