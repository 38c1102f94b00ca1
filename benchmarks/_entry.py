"""The benchmarks' entry point: bad input ends in one line and exit status 2.

A ``ValueError`` or ``OSError`` out of a benchmark's ``main`` (a missing run folder, an unknown
factor, a sample count of 0: the package's own checks) is printed as ``prog: error: message``
on one line of stderr, as the package's commands print theirs (docs/reliability.md); any other
exception keeps its traceback.
"""

from __future__ import annotations

import os
import sys


def run(main) -> int:
    """``main()``'s exit status (None: 0), or 2 after a one-line error."""
    try:
        return main() or 0
    except (ValueError, OSError) as exc:
        from mjx_gait.cli import fail

        return fail(os.path.basename(sys.argv[0]), exc)
