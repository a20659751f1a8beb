"""Command-line flags from a benchmark's ``@dataclass Args``: one flag per field, its docstring as the --help text.

The docstring is the string literal written right under a field (CleanRL's habit), read from the class source, so
the text lives in one place.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import textwrap
from dataclasses import MISSING, fields
from typing import Any, Callable, TypeVar

T = TypeVar("T")


def field_docs(cls: type) -> dict[str, str]:
    """``{field name: the string literal under it}`` for a dataclass defined in a source file."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def parse_dataclass_args(
    cls: Callable[..., T], description: str, argv: list[str] | None = None,
    choices: dict[str, list[Any]] | None = None, positive: tuple[str, ...] = (),
) -> tuple[T, argparse.ArgumentParser]:
    """Parse ``argv`` into ``cls`` (flags ``--field-name``; booleans get ``--x/--no-x``). The fields named in
    ``positive`` must be >= 1 (a usage error otherwise). Returns the parsed instance and the parser (for
    ``parser.error`` on values the caller validates)."""
    p = argparse.ArgumentParser(description=description)
    docs = field_docs(cls)  # type: ignore[arg-type]
    for f in fields(cls):  # type: ignore[arg-type]
        if f.default is MISSING:
            raise TypeError(f"{cls.__name__}.{f.name} needs a default to become a flag")  # type: ignore[attr-defined]
        flag = f"--{f.name.replace('_', '-')}"
        help_text = docs.get(f.name, "")
        if isinstance(f.default, bool):
            p.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=f.default, help=help_text)
        else:
            p.add_argument(flag, dest=f.name, type=type(f.default), default=f.default, help=help_text,
                           choices=(choices or {}).get(f.name))
    args = p.parse_args(argv)
    for name in positive:
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    return cls(**vars(args)), p
