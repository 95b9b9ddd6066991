"""Push-recovery envelope and robustness studies (issue 6)."""

from __future__ import annotations


def add_subcommand(sub) -> None:
    """Register ``biped5 sweep`` on the CLI's subparsers (not implemented yet)."""
