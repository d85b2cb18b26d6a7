"""``python -m ftf_mj.suite``."""

import sys

from ftf_mj.suite.cli import main

sys.exit(main())
