"""Pytest setup: biped5 is imported before any test module imports numpy, so the suite runs
on the numeric kernels the ``biped5`` command pins (``biped5.numerics``, choice C35)."""

import importlib
import signal

import pytest

importlib.import_module("biped5")


@pytest.fixture
def terminal_sigint():
    """A ``preexec_fn`` that gives a subprocess SIGINT's default disposition, as under a
    terminal: a job started in the background of a non-interactive shell inherits it
    ignored, so Python raises no KeyboardInterrupt and a signal before a handler is set is lost."""
    return lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)
