"""``python -m rebar_synth``: the command line."""

import sys

from .cli.main import main

sys.exit(main())
