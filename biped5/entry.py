"""The ``biped5`` command's entry point: imports the command line (and with it Pinocchio,
slow to load) inside the Ctrl-C handler, so an interrupt during start-up is one line and exit
130 like one during a run (``cli.main``), never a traceback."""

import sys

from .errors import EXIT_INTERRUPTED


def main(argv: list[str] | None = None) -> int:
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        print("biped5: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return cli_main(argv)
