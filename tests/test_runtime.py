"""Entry-point set-up: host devices from the core count unless XLA_FLAGS is set; the cache."""

import os
import subprocess
import sys

import pytest

from mjx_gait import results as res

CODE = (
    "import os; from mjx_gait import runtime; runtime.configure(cache_dir=os.environ['C']); "
    "import jax; print(len(jax.devices()), jax.config.jax_compilation_cache_dir)"
)


def _run(env):
    base = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run([sys.executable, "-c", CODE], env={**base, **env}, capture_output=True,
                         text=True, check=True)  # fmt: skip
    return out.stdout.split()


def test_host_devices_follow_core_count(tmp_path):
    n, cache = _run({"C": str(tmp_path)})
    assert int(n) == len(os.sched_getaffinity(0))
    assert cache == str(tmp_path)


def test_user_xla_flags_win(tmp_path):
    n, _ = _run({"C": str(tmp_path), "XLA_FLAGS": "--xla_force_host_platform_device_count=3"})
    assert n == "3"


def test_import_starts_no_backend():
    code = "import mjx_gait; from jax._src import xla_bridge as xb; print(bool(xb._backends))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_atomic_json_that_cannot_be_written_keeps_old_file(tmp_path):
    path = tmp_path / "r.json"
    res.write_json_atomic(str(path), {"a": 1})
    with pytest.raises(TypeError):
        res.write_json_atomic(str(path), {"a": object()})  # not JSON: fails before any write
    res.write_json_atomic(str(tmp_path / "n.json"), {"a": float("nan")})
    assert (tmp_path / "n.json").read_text().strip() == '{\n "a": null\n}'  # NaN never lands
    assert path.read_text().strip() == '{\n "a": 1\n}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["n.json", "r.json"]  # no temporary
