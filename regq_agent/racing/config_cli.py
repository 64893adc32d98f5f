"""The racing config on the command line and in JSON.

Every :class:`~regq_agent.racing.config.RacingConfig` field is a ``--field-name`` option
(:func:`regq_agent.cli.add_dataclass_arguments`) applied on top of a preset
(:mod:`regq_agent.racing.presets`); a run saves its config as JSON (:func:`to_json`).

>>> from regq_agent.racing.presets import DEFAULT_PRESET, PRESETS, STATE_DEFAULTS
>>> cfg = parse_config(["--preset", "smoke", "--alpha", "0.5"])
>>> cfg.preset, cfg.alpha, cfg.image_size == PRESETS["smoke"].image_size
('smoke', 0.5, True)
>>> from_json(to_json(cfg)) == cfg
True
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Collection, Sequence

from regq_agent.cli import Parser, add_dataclass_arguments, dataclass_from_args, invoked_as
from regq_agent.racing.config import RacingConfig, from_dict, to_dict
from regq_agent.racing.presets import DEFAULT_PRESET, PRESETS, STATE_DEFAULTS

__all__ = ["add_config_arguments", "build_parser", "config_from_args", "from_json",
           "parse_config", "to_json"]


def to_json(config: RacingConfig, indent: int = 2) -> str:
    """JSON text of all fields (what a run saves as ``config.json``)."""
    return json.dumps(to_dict(config), indent=indent, sort_keys=False)


def from_json(text: str, cls: type[RacingConfig] = RacingConfig) -> RacingConfig:
    """Config from :func:`to_json` output."""
    data = json.loads(text)
    if not isinstance(data, dict):
        raise ValueError(f"config JSON must be an object, got {type(data).__name__}")
    return from_dict(data, cls)


def add_config_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    cls: type[RacingConfig] = RacingConfig,
    skip: Collection[str] = ("preset",),
    shown: str = DEFAULT_PRESET,
) -> None:
    """Add one ``--field-name`` option per config field (except ``skip``) to ``parser``.

    Options default to "not given", so :func:`config_from_args` applies only what the user
    typed on top of a preset; ``--help`` shows each field's help and the value of preset
    ``shown`` (the command's default preset; see :func:`regq_agent.cli.add_dataclass_arguments`).
    """
    add_dataclass_arguments(parser, cls, shown=PRESETS[shown], skip=skip)


def build_parser(
    parser: argparse.ArgumentParser | None = None,
    cls: type[RacingConfig] = RacingConfig,
) -> argparse.ArgumentParser:
    """``--preset`` plus :func:`add_config_arguments` on a new (or the given) parser."""
    if parser is None:
        parser = Parser(
            prog=f"{invoked_as()} racing", description="Regularised actor-critic on RegQRacing",
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
    parser.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default=DEFAULT_PRESET,
        help=f"starting values: {DEFAULT_PRESET} (the default: the main job on "
             "RegQRacing-v1), cpu and cpu_paper (the v0 results' presets), paper (Table I, "
             "GPU), smoke (a first look, < 3 min), state and state_smoke (the state track: "
             "the env's state vector, small MLPs); see regq_agent.racing.presets",
    )
    group = parser.add_argument_group("config fields (override the preset)")
    add_config_arguments(group, cls)
    return parser


def config_from_args(args: argparse.Namespace, base: RacingConfig | None = None) -> RacingConfig:
    """``base`` (default: the preset named by ``args.preset``) with the given field options.

    The result's ``preset`` field names the preset it started from. ``--obs state`` on a pixel
    base also brings the state track's own defaults (:data:`~regq_agent.racing.presets.
    STATE_DEFAULTS`) for the fields not given. A refused value raises
    :class:`regq_agent.cli.UsageError`.
    """
    if base is None:
        base = PRESETS[getattr(args, "preset", DEFAULT_PRESET)]
    given = vars(args)
    if given.get("obs") == "state" and base.obs != "state":
        base = base.replace(**{k: v for k, v in STATE_DEFAULTS.items() if k not in given})
    return dataclass_from_args(args, base, skip=("preset",))


def parse_config(argv: Sequence[str] | None = None) -> RacingConfig:
    """Parse a command line (``sys.argv[1:]`` if ``None``) into a config."""
    return config_from_args(build_parser().parse_args(argv))
