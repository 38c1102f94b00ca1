"""``python -m mjx_gait.export``: see ``mjx_gait.cli.export``."""

import sys

from mjx_gait.cli.export import main

sys.exit(main())
