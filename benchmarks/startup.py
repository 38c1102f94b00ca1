"""Start-up times of the package, each in a fresh process (the median of --repeats).

    python benchmarks/startup.py [--repeats 5] [--json]

1. ``import mjx_gait`` (the lazy face: neither JAX nor MuJoCo loads);
2. a refused argument, ``python -m mjx_gait.sa --iterations 0`` (exit status 2, one
   line; answered before JAX and MuJoCo load, which ``tests/test_layout.py`` checks);
3. ``python -m mjx_gait.sa --help``;
4. ``import jax, mujoco`` for comparison: what a refusal would cost if it came after
   the heavy imports.

Wall time of each process, start to exit, in seconds.  Measured figures belong in
docs/performance.md with the commit and the machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

CASES = {
    "import mjx_gait": ([sys.executable, "-c", "import mjx_gait"], 0),
    "refused argument (sa --iterations 0)": (
        [sys.executable, "-m", "mjx_gait.sa", "--iterations", "0"], 2),
    "sa --help": ([sys.executable, "-m", "mjx_gait.sa", "--help"], 0),
    "import jax, mujoco": ([sys.executable, "-c", "import jax, mujoco"], 0),
}  # fmt: skip


def wall(cmd: list, status: int) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    t = time.perf_counter() - t0
    if proc.returncode != status:
        raise SystemExit(f"{' '.join(cmd)}: exit {proc.returncode}, expected {status}: "
                         f"{proc.stderr.strip()[-300:]}")  # fmt: skip
    return t


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="start-up times, fresh processes")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    out = {}
    for name, (cmd, status) in CASES.items():
        times = [wall(cmd, status) for _ in range(max(1, args.repeats))]
        out[name] = {"median_s": statistics.median(times), "min_s": min(times),
                     "max_s": max(times)}  # fmt: skip
    if args.json:
        print(json.dumps({"repeats": args.repeats, "cases": out}, indent=1))
    else:
        for name, r in out.items():
            print(f"{name:40s} median {r['median_s']:.2f} s (min {r['min_s']:.2f}, "
                  f"max {r['max_s']:.2f})")  # fmt: skip
    return 0


if __name__ == "__main__":
    import _entry

    sys.exit(_entry.run(main))
