"""The one config idiom of every regq command: dataclass fields -> argparse flags.

Each config is a dataclass whose fields carry a one-line help text
(``field(metadata={"help": ...})``, written with :func:`option`). :func:`add_dataclass_arguments`
turns every field into ``--field-name``: booleans as ``--flag/--no-flag``, tuples as one or more
values, ``X | None`` fields accepting ``none``. Options default to "not given", so
:func:`dataclass_from_args` applies only what the user typed on top of a base instance (a preset).

Errors a user makes on the command line end in one line, ``regq: error: ...``, and exit status
2: :class:`Parser` does it for argparse's own errors and :func:`run_command` for a bad value the
config or the command refuses (``ValueError``, a missing file, a corrupt checkpoint).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import types
import typing
from collections.abc import Callable, Collection, Sequence
from dataclasses import field
from pathlib import Path
from typing import Any, NoReturn, TypeVar

__all__ = [
    "Parser",
    "UsageError",
    "add_dataclass_arguments",
    "dataclass_from_args",
    "invoked_as",
    "option",
    "run_command",
]

T = TypeVar("T")


def option(default: Any, help: str) -> Any:
    """A dataclass field with a default and its one-line ``--help`` text."""
    return field(default=default, metadata={"help": help})


def invoked_as(argv0: str | None = None) -> str:
    """How the user called regq: ``"regq"`` through the console script (``argv0``, default
    ``sys.argv[0]``, is a file named ``regq``), else ``"python -m regq_agent.run"``.

    >>> invoked_as("/usr/local/bin/regq"), invoked_as("/src/regq_agent/run.py")
    ('regq', 'python -m regq_agent.run')
    """
    name = Path(sys.argv[0] if argv0 is None else argv0).name
    return "regq" if name == "regq" else "python -m regq_agent.run"


class UsageError(ValueError):
    """A value the command cannot use (printed by :func:`run_command` as one line, exit 2)."""


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line, ``regq: error: ...``, exit 2."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"regq: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)


def _none_or(kind: type) -> Callable[[str], Any]:
    def convert(text: str) -> Any:
        return None if text.lower() in ("none", "") else kind(text)

    convert.__name__ = kind.__name__
    return convert


def add_dataclass_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type,
    shown: Any = None, skip: Collection[str] = (),
) -> None:
    """Add one ``--field-name`` option per field of dataclass ``cls`` (except ``skip``).

    Args:
        parser: where to add them.
        cls: the config dataclass.
        shown: an instance whose values ``--help`` shows as the defaults (default: ``cls()``).
        skip: field names left out.
    """
    hints = typing.get_type_hints(cls)
    shown = cls() if shown is None else shown
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        flag = "--" + f.name.replace("_", "-")
        hint = hints[f.name]
        help_text = f"{f.metadata.get('help', '')} [default: {getattr(shown, f.name)}]"
        kwargs: dict[str, Any] = {"dest": f.name, "default": argparse.SUPPRESS, "help": help_text}
        origin = typing.get_origin(hint)
        if hint is bool:
            kwargs.update(action=argparse.BooleanOptionalAction)
        elif origin is tuple:
            kwargs.update(type=typing.get_args(hint)[0], nargs="+", metavar="N")
        elif origin in (typing.Union, types.UnionType):
            inner = next(a for a in typing.get_args(hint) if a is not type(None))
            kwargs.update(type=_none_or(inner), metavar=inner.__name__.upper())
        else:
            kwargs.update(type=hint, metavar=hint.__name__.upper())
        parser.add_argument(flag, **kwargs)


def dataclass_from_args(args: argparse.Namespace, base: T, skip: Collection[str] = ()) -> T:
    """``base`` with the fields the user gave in ``args`` (``dataclasses.replace``: the config
    validates itself again; a ``ValueError`` it raises becomes a :class:`UsageError`)."""
    names = {f.name for f in dataclasses.fields(base)} - set(skip)  # type: ignore[arg-type]
    changes = {k: v for k, v in vars(args).items() if k in names}
    for name, value in changes.items():
        if isinstance(value, list):
            changes[name] = tuple(value)
    try:
        return dataclasses.replace(base, **changes)  # type: ignore[type-var]
    except ValueError as exc:
        raise UsageError(str(exc)) from exc


def run_command(main: Callable[[Sequence[str] | None], int],
                argv: Sequence[str] | None = None) -> int:
    """Run a command's ``main``; a user error becomes one ``regq: error:`` line and status 2.

    User errors: :class:`UsageError` (e.g. a config refusing a value, a run folder made with
    another config), ``FileNotFoundError``, ``FileExistsError`` and
    :class:`~regq_agent.checkpoint.CheckpointError`. Anything else is a bug and keeps its
    traceback.
    """
    from regq_agent.checkpoint import CheckpointError

    try:
        return main(argv)
    except (UsageError, FileNotFoundError, FileExistsError, CheckpointError) as exc:
        sys.stderr.write(f"regq: error: {exc}\n")
        return 2
