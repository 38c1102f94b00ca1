"""``python -m mjx_gait.sensitivity``: global sensitivity and tolerance of a design to an error
model (``mjx_gait.cli.sensitivity``; the library: ``mjx_gait.gsa.analyse``)."""

import sys

from mjx_gait.cli.sensitivity import main

if __name__ == "__main__":
    sys.exit(main())
