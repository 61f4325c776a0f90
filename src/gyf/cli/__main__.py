"""``python -m gyf.cli``: the gyf command."""

import sys

from gyf.cli import main

sys.exit(main())
