"""The Python API's requests and options checked field by field against their annotations, when they
are made: a wrong type is a TypeError, NaN or an infinite number a ValueError, each naming the
class, the field, the value and what is allowed. A path field takes a str or any PathLike (made a
Path), a tuple of names a list too (made a tuple), as the standard library does."""

from __future__ import annotations

import dataclasses
import math
import os
import types
import typing
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Any


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _describe(kind: Any) -> str:
    if kind is Path:
        return "a path (str or PathLike)"
    if kind is float:
        return "a finite number"
    if kind is int:
        return "an integer"
    if kind is bool:
        return "True or False"
    if kind is str:
        return "a string"
    origin = typing.get_origin(kind)
    if origin in (tuple, Sequence):
        return "a tuple or list of strings"
    if origin is Callable or kind is Callable:
        return "a callable"
    return f"a {getattr(kind, '__name__', str(kind))}"


def _converted(kind: Any, value: Any) -> tuple[bool, Any]:
    """(whether ``value`` is of ``kind``, the value as the field keeps it)."""
    origin = typing.get_origin(kind)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(kind)
        if value is None:
            return type(None) in options, None
        for option in options:
            if option is not type(None):
                ok, kept = _converted(option, value)
                if ok:
                    return True, kept
        return False, value
    if kind is Path:
        return (True, Path(value)) if isinstance(value, str | os.PathLike) else (False, value)
    if kind is bool:
        return isinstance(value, bool), value
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool), value
    if kind is float:
        return isinstance(value, int | float) and not isinstance(value, bool), value
    if kind is str:
        return isinstance(value, str), value
    if origin in (tuple, Sequence):
        ok = isinstance(value, tuple | list) and all(isinstance(v, str) for v in value)
        return ok, tuple(value) if ok else value
    if origin is Callable or kind is Callable:
        return callable(value), value
    if isinstance(kind, type):
        return isinstance(value, kind), value
    return True, value


def check_fields(obj: Any) -> None:
    """Check (and convert) every field of the frozen dataclass ``obj`` against its annotation."""
    cls = type(obj)
    hints = _hints(cls)
    for f in dataclasses.fields(obj):
        kind, value = hints[f.name], getattr(obj, f.name)
        ok, kept = _converted(kind, value)
        if not ok:
            raise TypeError(f"{cls.__name__}({f.name} = {value!r:.80}): must be {_describe(kind)}")
        if isinstance(kept, float) and not math.isfinite(kept):
            raise ValueError(f"{cls.__name__}({f.name} = {kept!r}): must be a finite number")
        if kept is not value:
            object.__setattr__(obj, f.name, kept)
