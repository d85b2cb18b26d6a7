"""``python -m ftf_mj.campaign CAMPAIGN.toml``: the same as ``python -m ftf_mj.run sweep``."""

import sys

from ftf_mj.campaign.cli import main

sys.exit(main())
