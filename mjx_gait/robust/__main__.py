"""``python -m mjx_gait.robust``: the package's main job; see ``mjx_gait.cli.robust``."""

import sys

from mjx_gait.cli.robust import main

sys.exit(main())
