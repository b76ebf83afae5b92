"""Config dataclasses: building them from JSON fields, checked replacement, and the one preset mechanism.

Every config of the project (training, A2C, networks, sub-goals, Deep SVDD, the MPC expert) is a frozen dataclass.
A preset is a named entry of a plain dict (`tiny`: tests, `default`: a CPU, `paper`: the paper's scale on one GPU);
:func:`preset` looks it up and applies checked overrides, so every command refuses an unknown preset or field the
same way.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")

#: The preset names every config uses.
PRESETS = ("tiny", "default", "paper")


def preset(table: Mapping[str, T], name: str, *, what: str = "preset", **overrides: Any) -> T:
    """``table[name]``, with ``overrides`` applied by :func:`replace_checked` (dataclass entries only).

    Raises ValueError naming the valid presets for an unknown ``name``, and the unknown fields for bad overrides.
    """
    if name not in table:
        raise ValueError(f"unknown {what} {name!r}; valid presets: {', '.join(table)}")
    value = table[name]
    return replace_checked(value, overrides) if overrides else value


def replace_checked(cfg: Any, overrides: Mapping[str, Any], section: str = "") -> Any:
    """``dataclasses.replace(cfg, **overrides)``; unknown field names raise a ValueError that names them."""
    names = {f.name for f in dataclasses.fields(cfg)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        where = f"{section}." if section else ""
        raise ValueError(f"unknown config field(s) {', '.join(where + u for u in unknown)}")
    return dataclasses.replace(cfg, **overrides)


def from_fields(cls: type, values: Mapping[str, Any], **extra: Any) -> Any:
    """``cls(**values, **extra)`` from JSON-decoded ``values``: lists become tuples where the field is a tuple.

    Unknown field names, and a value of the wrong JSON type for its field (null for a float, a list for an int, a
    string for a number), raise a ValueError that names them.
    """
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in values:
            v = values[f.name]
            kwargs[f.name] = tuple(v) if isinstance(v, list) and typing.get_origin(hints[f.name]) is tuple else v
            if not _fits(hints[f.name], kwargs[f.name]):
                raise ValueError(f"{cls.__name__}.{f.name}: expected {_name(hints[f.name])}, got {v!r}")
    unknown = sorted(set(values) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ValueError(f"unknown {cls.__name__} field(s): {', '.join(unknown)}")
    return cls(**kwargs, **extra)


_SCALAR_TYPES = {bool: (bool,), int: (int,), float: (int, float), str: (str,)}


def _fits(hint: Any, value: Any) -> bool:
    """Whether a JSON-decoded `value` can be a field of type `hint` (scalars, tuples of them, optionals, dicts;
    annotations of other kinds are not checked)."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_fits(h, value) for h in typing.get_args(hint))
    if hint is type(None):
        return value is None
    if origin is tuple:
        args = [a for a in typing.get_args(hint) if a is not Ellipsis]
        return isinstance(value, tuple) and all(_fits(args[0] if args else Any, x) for x in value)
    if hint is dict or origin is dict:
        return isinstance(value, dict)
    if hint in _SCALAR_TYPES:
        if isinstance(value, bool) and hint is not bool:
            return False
        return isinstance(value, _SCALAR_TYPES[hint])
    return True


def _name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint)
