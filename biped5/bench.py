"""Benchmarks: NMPC speed against SLSQP and against real time (issue 5)."""

from __future__ import annotations


def add_subcommand(sub) -> None:
    """Register ``biped5 bench`` on the CLI's subparsers (not implemented yet)."""
