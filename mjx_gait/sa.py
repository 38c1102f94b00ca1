"""``python -m mjx_gait.sa``: the deterministic search command (``mjx_gait.cli.sa``).

The library behind it: ``mjx_gait.search.run`` (the host loop),
``mjx_gait.objective.deterministic_objective`` and ``mjx_gait.anneal`` (kernels).
"""

import sys

from mjx_gait.cli.sa import main

if __name__ == "__main__":
    sys.exit(main())
