"""The same numbers on 4 host devices, each shard chunked one rollout at a time, as
on this process's 2 unchunked ones, and across two processes joined by
``jax.distributed`` (CPU collectives on loopback).  1 vs 2 devices:
tests/test_evaluator.py::test_one_device_equals_two.

Each child compiles one float64 program (compiling is most of these tests' time):
the 4-device child checks the sharding over 4 and the chunked ``lax.map`` in one
program instead of one program for each."""

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import device_child  # noqa: E402
from conftest import outcome_in_batches  # noqa: E402

SAME_TOL = 1e-6  # as in test_evaluator: the same arithmetic, another sharding


def _env(n_devices: int) -> dict:
    env = dict(os.environ)
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={n_devices}"
    return env


@pytest.fixture(scope="module")
def reference(ev64_short):
    """The 8 designs on this process's 2 devices (float64, 60 steps), 2 a call: the
    B <= 2 program every ev64_short test shares."""
    import jax

    assert ev64_short.n_output_steps == device_child.N_STEPS
    with jax.enable_x64(True):
        return device_child.outcome_json(
            outcome_in_batches(ev64_short, device_child.designs(), [0.1, 0.1], batch=2)
        )


def _assert_same(got: dict, ref: dict, what: str):
    for k, v in ref.items():
        np.testing.assert_allclose(got[k], v, atol=SAME_TOL, err_msg=f"{what}: {k}")


@pytest.mark.slow
def test_four_chunked_devices_give_the_same_numbers_as_two(tmp_path, reference):
    out = tmp_path / "devices.json"
    proc = subprocess.run(
        [sys.executable, os.path.join(HERE, "device_child.py"), "devices", str(out)],
        env=_env(4), capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(out.read_text())
    assert set(got) == {"4-chunk1"}
    for name, outcome in got.items():
        _assert_same(outcome, reference, f"{name} device(s)")
    n_s = np.asarray(reference["n_s"])
    assert (n_s == device_child.N_STEPS).sum() >= 6 and (n_s < device_child.N_STEPS).any()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_with_jax_distributed_give_the_single_process_result(tmp_path, reference):
    out = tmp_path / "distributed.json"
    port = _free_port()
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                os.path.join(HERE, "device_child.py"),
                "distributed",
                str(out),
                str(port),
                str(pid),
            ],
            env=_env(1),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        for pid in (0, 1)
    ]
    errs = []
    for p in procs:
        try:
            _, err = p.communicate(timeout=900)
        except subprocess.TimeoutExpired:
            for q in procs:
                q.kill()
            raise
        errs.append(err)
    assert [p.returncode for p in procs] == [0, 0], "\n".join(e[-3000:] for e in errs)
    got = json.loads(out.read_text())
    assert got["processes"] == 2 and len(got["devices"]) == 2
    _assert_same(got["2-processes"], reference, "2 processes")


_FULL_CHUNK_CODE = """
import json, sys
from mjx_gait import runtime
runtime.configure()
import numpy as np
import mjx_gait as mg
ev = mg.make_evaluator(n_output_steps=15)
rng = np.random.default_rng(0)
d = mg.LOWER + rng.random((2 * ev.n_devices * ev.chunk, 4, 5)) * (mg.UPPER - mg.LOWER)
out = ev(d, [0.1, 0.1])
json.dump({"devices": ev.n_devices, "chunk": ev.chunk, "batch": len(d),
           "finite": bool(np.isfinite(np.asarray(out.y_d)).all())}, open(sys.argv[1], "w"))
"""


@pytest.mark.slow
def test_values_program_at_its_full_chunk_on_two_devices_completes(tmp_path):
    """The values programs run ``CPU_CHUNK`` (32) rows per device, above the 16 at which
    the joint ``jacfwd`` program stalls on 2 devices with every thread idle
    (docs/performance.md "A solver for condim-3 contacts", its paragraph "The jacfwd stall
    at 32 rows per device").  Two full chunks
    per device, 2 devices, in a child process: a stall here fails on the timeout with
    this message instead of wedging the suite."""
    out = tmp_path / "chunk.json"
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _FULL_CHUNK_CODE, str(out)],
            env=_env(2), capture_output=True, text=True, timeout=600,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        pytest.fail("the values program at 32 rows per device on 2 devices stalled (600 s)")
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(out.read_text())
    assert got == {"devices": 2, "chunk": 32, "batch": 128, "finite": True}
