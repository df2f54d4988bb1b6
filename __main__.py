"""``python -m rebar_synth``: the command line."""

import sys

from .cli import main

sys.exit(main())
