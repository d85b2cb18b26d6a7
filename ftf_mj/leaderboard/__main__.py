"""``python -m ftf_mj.leaderboard``."""

import sys

from ftf_mj.leaderboard.cli import main

sys.exit(main())
