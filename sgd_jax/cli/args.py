"""The one generator of flags from the frozen config dataclasses: one `--PREFIXFIELD` flag per field.

Every command whose options are a config dataclass builds them here (train: TrainConfig, `--a2c.`, `--network.`,
the task's `--env.`; subgoals: SubgoalConfig, `--svdd.`; experts mpc: MPCConfig). A flag takes dashes or
underscores (`--n-goals`, `--n_goals`); its help is the field's docstring (the string under the field, or the
class docstring's ``Attributes:`` entry). A field's type picks the parser of its value: bool (true/false, yes/no,
on/off, 1/0), int, float, str, a tuple of those (comma-separated), or an optional one (``none`` for None); fields
of other types get no flag. Flags not given are absent from the namespace (the preset's value stands); read the
given ones with :func:`given_fields`.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import re
import textwrap
import typing
from collections.abc import Mapping
from typing import Any

from sgd_jax.core.keys import check_seed
from sgd_jax.core.values import value_parser

__all__ = ["add_dataclass_args", "field_docs", "given_fields", "seed"]


def seed(text: str) -> int:
    """argparse type of a `--seed` flag: a whole number in [0, 2**32 - 1] (`sgd_jax.core.keys.check_seed`)."""
    try:
        return check_seed(int(text))
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"expected a whole number in [0, 2**32 - 1], got {text!r}") from err


def _docstring_attributes(doc: str | None) -> dict[str, str]:
    """The ``Attributes:`` entries of a Google-style class docstring: name -> its text, joined to one line."""
    if not doc:
        return {}
    lines = inspect.cleandoc(doc).splitlines()
    docs: dict[str, str] = {}
    inside, name = False, None
    for line in lines:
        if line.strip() == "Attributes:":
            inside = True
            continue
        if not inside:
            continue
        if line and not line.startswith(" "):  # the section ended
            break
        entry = re.match(r"^\s{1,4}(\w+):\s*(.*)$", line)
        if entry:
            name = entry.group(1)
            docs[name] = entry.group(2)
        elif name is not None and line.strip():
            docs[name] += " " + line.strip()
    return {k: " ".join(v.split()) for k, v in docs.items()}


def field_docs(cls: type) -> dict[str, str]:
    """The docs of a dataclass's fields (and its bases'): the string literal under each field, else its entry in
    the class docstring's ``Attributes:`` section."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        docs.update(_docstring_attributes(klass.__doc__))
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, nxt in zip(body, body[1:], strict=False):
            is_doc = isinstance(nxt, ast.Expr) and isinstance(getattr(nxt.value, "value", None), str)
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and is_doc:
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def add_dataclass_args(
    parser: argparse.ArgumentParser,
    cls: type,
    prefix: str,
    *,
    skip: tuple[str, ...] = (),
    title: str | None = None,
    defaults: Mapping[str, Any] | None = None,
) -> None:
    """One `--{prefix}FIELD` flag per field of `cls` (underscores or dashes), help from its docstring.

    A flag not given is absent from the parsed namespace, unless `defaults` (field -> value) gives it a value.
    """
    group = parser.add_argument_group(title or cls.__name__)
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    defaults = dict(defaults or {})
    for f in dataclasses.fields(cls):
        parsed = None if f.name in skip else value_parser(hints[f.name])
        if parsed is None:
            continue
        parse, metavar = parsed
        default = defaults.get(f.name, f.default if f.default is not dataclasses.MISSING else None)
        flags = dict.fromkeys([f"--{prefix}{f.name.replace('_', '-')}", f"--{prefix}{f.name}"])
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        group.add_argument(
            *flags,
            dest=f"{prefix}{f.name}",
            type=parse,
            default=defaults[f.name] if f.name in defaults else argparse.SUPPRESS,
            metavar=metavar,
            help=f"{docs.get(f.name, '')} (default {shown})".replace("%", "%%"),
        )


def given_fields(args: argparse.Namespace | Mapping[str, Any], cls: type, prefix: str = "") -> dict[str, Any]:
    """The fields of `cls` given as `--{prefix}FIELD` flags (or defaulted by `add_dataclass_args`'s `defaults`)."""
    values = vars(args) if isinstance(args, argparse.Namespace) else args
    return {f.name: values[prefix + f.name] for f in dataclasses.fields(cls) if prefix + f.name in values}
