"""Command-line pieces shared by the ``biped5`` command (``biped5.cli``) and the studies'
subcommands (``biped5.studies.cli``): a config error told in the options' names, the
``--contact`` / ``--config`` pair every study takes, and the argparse types of a positive
number and of a terrain. Both command lines import them from here, so the studies import nothing from
``biped5.cli`` (which imports only their ``add_subcommands``).
"""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

from .contact import CONTACT_MODES
from .errors import ConfigError


def option_names(message: str, fields_to_flags: dict[str, str]) -> str:
    """The message with each config field name replaced by the option that set it
    (``n_p must be ...`` -> ``--horizon must be ...``)."""
    for field, flag in fields_to_flags.items():
        message = re.sub(rf"(?<![\w.]){re.escape(field)}(?!\w)", flag, message)
    return message


def build_from_options(build, fields_to_flags: dict[str, str]):
    """``build()`` (a config constructor), its ConfigError told in the options' names."""
    try:
        return build()
    except ConfigError as error:
        raise ConfigError(option_names(str(error), fields_to_flags)) from None


def add_study_settings_options(parser: argparse.ArgumentParser) -> None:
    """A study's ``--contact``, ``--balance`` and ``--config`` (read back by ``study_base``)."""
    from .nmpc import BALANCE_MODES

    parser.add_argument("--contact", choices=CONTACT_MODES,
                        help="plant contact model (docs/contact.md) (default: physical, or the config file's)")
    parser.add_argument("--balance", choices=BALANCE_MODES,
                        help="the controller's balance: static (the paper's) or dynamic (the capture point; physical "
                             "contact) (default: static, or the config file's)")
    parser.add_argument("--config", type=Path, metavar="FILE.toml",
                        help="TOML file of settings every run starts from (as biped5 walk --config: WalkConfig "
                             "keys, [nmpc] [sqp] [plant] tables); the study sets each run's mode, duration and "
                             "push over it (default: none)")


def study_base(args):
    """A study's ``--config``, ``--balance`` and ``--contact``: (the config file's WalkConfig
    (with ``--balance``'s mode) or None, the contact model its runs use, that config as a
    JSON-able dict for the report or None)."""
    import dataclasses

    from .config_io import load_config
    from .scenario import WalkConfig, config_dict

    base = load_config(args.config) if args.config is not None else None
    if getattr(args, "balance", None) is not None:
        base = base or WalkConfig()
        base = dataclasses.replace(base, nmpc=dataclasses.replace(base.nmpc, balance=args.balance))
    contact = args.contact or (base.plant.contact if base is not None else "physical")
    return base, contact, config_dict(base) if base is not None else None


def terrain_spec(text: str):
    """argparse type: a ``biped5.terrain`` spec (e.g. "stairs:0.05,0.30,5@1.0")."""
    from .terrain import Terrain

    try:
        return Terrain(text)
    except ConfigError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def finite_positive(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {value}")
    return value
