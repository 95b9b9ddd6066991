"""The ``biped5`` command's entry point: imports the command line (and with it Pinocchio,
slow to load) inside the Ctrl-C handler, so an interrupt during start-up is one line and exit
130 like one during a run (``cli.main``), never a traceback; a reader that closes standard
output early (``biped5 walk | head -1``) ends the command quietly too, exit 141, with every
file the command wrote kept."""

import os
import sys

from .errors import EXIT_BROKEN_PIPE, EXIT_INTERRUPTED


def main(argv: list[str] | None = None) -> int:
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        print("biped5: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    try:
        return cli_main(argv)
    except BrokenPipeError:
        # what is left to print has no reader; point stdout at nowhere so that the
        # interpreter's own flush at exit does not raise the same error again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
