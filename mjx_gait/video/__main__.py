"""``python -m mjx_gait.video``: see ``mjx_gait.cli.video``."""

import sys

from mjx_gait.cli.video import main

sys.exit(main())
