"""Pytest setup: biped5 is imported before any test module imports numpy, so the suite runs
on the numeric kernels the ``biped5`` command pins (``biped5.numerics``, choice C35)."""

import importlib

importlib.import_module("biped5")
