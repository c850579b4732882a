"""Building frozen slotted dataclasses on hot paths, equal to their own constructor.

A frozen dataclass's generated ``__init__`` stores each field with
``object.__setattr__(self, name, value)`` (its own ``__setattr__`` refuses); for the 20- to
25-field states built for every aircraft at every frame that is most of their cost.
:func:`builder` gives, per class, a function with the constructor's very signature (field
order, defaults) that stores each field through the slot's own descriptor instead: the
object it returns is the one ``cls(...)`` returns (same type, same field values, equal,
same hash), still frozen afterwards.

Only for what that stays true of: a dataclass with ``__slots__``, ``frozen=True``, the
``__init__`` dataclasses generates (none of the class's own), every field in ``__init__``
and positional, no ``default_factory``, no ``__post_init__`` (no check or derived value is
skipped); :func:`builder` raises TypeError for any other class.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["builder"]

_T = TypeVar("_T")
_BUILDERS: dict[type, Callable[..., Any]] = {}


def builder(cls: type[_T]) -> Callable[..., _T]:
    """``cls``'s constructor without the frozen ``__init__``'s per-field ``object.__setattr__``
    (see the module docstring); built once per class."""
    fn = _BUILDERS.get(cls)
    if fn is None:
        fn = _BUILDERS[cls] = _compile(cls)
    return fn


def _slot(cls: type, name: str) -> types.MemberDescriptorType:
    """The slot (member descriptor) that holds field ``name`` (the class's, or a base's)."""
    for klass in cls.__mro__:
        if name in klass.__dict__:
            slot = klass.__dict__[name]
            if isinstance(slot, types.MemberDescriptorType):
                return slot
            break
    raise TypeError(f"{cls.__name__}.{name}: not held in a slot")


def _compile(cls: type) -> Callable[..., Any]:
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in cls.__dict__:
        raise TypeError(f"{cls.__name__}: not a frozen slotted dataclass")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__}: has __post_init__")
    code = getattr(cls.__dict__.get("__init__"), "__code__", None)
    if not params.init or getattr(code, "co_filename", "") != "<string>":  # dataclasses' exec
        raise TypeError(f"{cls.__name__}: its __init__ is not the one dataclasses generates")
    fs = dataclasses.fields(cls)
    names = [f.name for f in fs]
    env: dict[str, Any] = {"_new": object.__new__, "_cls": cls}
    args = []
    for i, f in enumerate(fs):
        if not f.init or f.kw_only or f.default_factory is not dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: not a plain init field")
        env[f"_set{i}"] = _slot(cls, f.name).__set__
        if f.default is dataclasses.MISSING:
            args.append(f.name)
        else:
            env[f"_dflt{i}"] = f.default
            args.append(f"{f.name}=_dflt{i}")
    body = "".join(f"    _set{i}(self, {n})\n" for i, n in enumerate(names))
    src = f"def build({', '.join(args)}):\n    self = _new(_cls)\n{body}    return self\n"
    exec(src, env)  # noqa: S102 - source made of the dataclass's own field names
    fn = env["build"]
    fn.__qualname__ = fn.__name__ = f"build_{cls.__name__}"
    fn.__doc__ = f"A {cls.__name__}, as {cls.__name__}(...) builds it."
    return fn
