"""``python -m solardeploy``: the same as the ``solardeploy`` command."""

import sys

from solardeploy.cli import main

sys.exit(main())
