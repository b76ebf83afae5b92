"""The one parser of a config field's value from text, by the field's annotation (every command line uses it).

bool (true/false, yes/no, on/off, 1/0), int, float (finite: nan and inf are refused), str, a tuple of one of those
(comma-separated), or an optional one (``none`` for None); annotations of other types have no parser. A bad value
raises `argparse.ArgumentTypeError` or `ValueError` (argparse reports either as a usage error naming the flag).
"""

from __future__ import annotations

import argparse
import math
import types
import typing
from collections.abc import Callable
from typing import Any

__all__ = ["finite_float", "value_parser"]


def _parse_bool(text: str) -> bool:
    low = text.strip().lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected a boolean (true/false), got {text!r}")


def finite_float(text: str) -> float:
    """A float from text, refusing nan and inf (argparse.ArgumentTypeError): every float flag's parser."""
    value = float(text)
    if not math.isfinite(value):  # no config field means anything by nan or inf
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


_SCALARS: dict[Any, Callable[[str], Any]] = {bool: _parse_bool, int: int, float: finite_float, str: str}


def _tuple_parser(item: Callable[[str], Any]) -> Callable[[str], tuple]:
    def parse(text: str) -> tuple:
        return tuple(item(p) for p in text.replace(" ", "").split(",") if p)

    return parse


def _optional_parser(inner: Callable[[str], Any]) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        return None if text.strip().lower() == "none" else inner(text)

    return parse


def value_parser(tp: Any) -> tuple[Callable[[str], Any], str] | None:
    """A parser of one value for annotation `tp` and its metavar (`INT`, `FLOAT,...`, `STR|none`), or None for an
    annotation of another type."""
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if not args or args[0] not in _SCALARS or any(a not in (args[0], Ellipsis) for a in args):
            return None
        name = args[0].__name__.upper()
        metavar = f"{name},..." if args[-1] is Ellipsis else ",".join([name] * len(args))
        return _tuple_parser(_SCALARS[args[0]]), metavar
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        inner = value_parser(args[0]) if len(args) == 1 else None
        return None if inner is None else (_optional_parser(inner[0]), f"{inner[1]}|none")
    if tp in _SCALARS:
        return _SCALARS[tp], tp.__name__.upper()
    return None
