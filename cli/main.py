"""Command line: ``python -m rebar_synth <command>`` (or through Blender, see scripts/blender_entry.py).

User mistakes print one line ``error: <field>: <what is wrong; what is allowed>`` and exit 2; an
outcome that is data, not a mistake (a failed reconstruction, too little steel to register, a tag
seen too rarely) prints ``unusable: <why>`` and exits 3; Ctrl-C cancels cleanly with exit 130 and
leaves no partial output.  Anything else is a bug and keeps its traceback.

The arguments are in cli/parser.py, what each command does in cli/commands.py.
"""

from __future__ import annotations

import signal
import sys

from .commands import COMMANDS, EXIT_UNUSABLE, EXIT_USER_ERROR
from .parser import build_parser
from ..common.errors import Unusable, UserError

EXIT_CANCELLED = 130


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        signal.signal(signal.SIGTERM, _interrupt)  # a terminated worker cleans up like Ctrl-C
        return COMMANDS[args.command](args)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except Unusable as exc:
        print(f"unusable: {exc}", file=sys.stderr)
        return EXIT_UNUSABLE
    except KeyboardInterrupt:
        print("cancelled: nothing was written", file=sys.stderr)
        return EXIT_CANCELLED
