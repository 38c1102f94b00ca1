"""Child process for tests/test_devices.py (not a test module itself).

    python tests/device_child.py devices OUT.json
        XLA_FLAGS must give 4 host devices: evaluates ``designs()`` on all 4 with
        each shard chunked one rollout at a time (one compile: against the test
        process's 2 unchunked devices that checks the sharding and the chunking at
        once; 1 and 2 devices are compared in the test process itself:
        tests/test_evaluator.py).
    python tests/device_child.py distributed OUT.json PORT PROCESS_ID
        one of two processes (one host device each) joined by jax.distributed on
        127.0.0.1:PORT with CPU collectives; process 0 writes the sharded result.

Outputs are float64 over 60 output steps (1.2 s), like the ``ev64_short`` fixture.
"""

import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
N_STEPS = 60


def designs() -> np.ndarray:
    """8 designs: standing sway, the MJX optima and gentler versions of them, and
    two of the paper's designs, which fall in this model (falls must agree too)."""
    from mjx_gait.gait import PRESETS

    sway = np.zeros((4, 5))
    sway[0, 2] = 7.5
    picks = [sway]
    for name in ("mjx-sa0", "mjx-ro0"):
        for s in (0.5, 0.75, 1.0):
            picks.append(sway + s * (PRESETS[name] - sway))
    picks.append(PRESETS["paper-sa483"])
    return np.stack(picks)


def outcome_json(out) -> dict:
    return {k: np.asarray(getattr(out, k)).tolist() for k in ("y_d", "x_d", "r_d", "z_h", "n_s")}


def main(argv) -> int:
    mode, path = argv[0], argv[1]
    from mjx_gait import runtime

    if mode == "distributed":
        port, pid = int(argv[2]), int(argv[3])
        runtime.configure(cache_dir=os.environ.get(runtime.CACHE_ENV, ""))
        import jax

        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(f"127.0.0.1:{port}", num_processes=2, process_id=pid)
    else:
        runtime.configure(cache_dir=os.environ.get(runtime.CACHE_ENV, ""))
        import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import mjx_gait as mg

    d = designs()
    env = [0.1, 0.1]
    if mode == "devices":
        devs = jax.local_devices()
        assert len(devs) == 4, devs
        ev = mg.make_evaluator(dtype=jnp.float64, n_output_steps=N_STEPS, devices=devs, chunk=1)
        assert ev.n_devices == 4 and ev.chunk == 1, (ev.n_devices, ev.chunk)
        result = {"4-chunk1": outcome_json(ev(d, env))}
    else:
        ev = mg.make_evaluator(dtype=jnp.float64, n_output_steps=N_STEPS)
        assert ev.n_devices == 2 and ev.multi_process, ev.devices
        result = {
            "processes": jax.process_count(),
            "devices": [str(x) for x in ev.devices],
            "2-processes": outcome_json(ev(d, env)),
        }
        if jax.process_index() != 0:
            jax.distributed.shutdown()
            return 0
        jax.distributed.shutdown()
    with open(path, "w") as f:
        json.dump(result, f)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
