"""``python -m usdbody``."""

import sys

from .cli import main

sys.exit(main())
