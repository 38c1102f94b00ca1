"""``python -m mjx_gait.calibrate``: regenerate the restitution calibration table.

The command lives in ``mjx_gait.cli.calibrate``; the calibration itself is
``mjx_gait.floorcheck.calibrate``.
"""

import sys

from mjx_gait.cli.calibrate import main

if __name__ == "__main__":
    sys.exit(main())
