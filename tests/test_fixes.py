"""Review fixes: design files, Eq. 22 checks, atomic writes, program keys, redraws, warnings.

Each test failed before its fix.  Most need no JAX computation (nothing is compiled).
"""

import ast
import importlib.metadata
import json
import os
import shutil
import stat
import subprocess
import sys

import numpy as np
import pytest

from mjx_gait import gait
from mjx_gait import results as res

ROBUST_DET = gait.MJX_SA0
ROBUST_ROB = gait.MJX_RO0


def _robust_doc(robust_feasible):
    """A robust results document; ``robust_feasible`` None = robust stage skipped."""
    rob = None
    if robust_feasible is not None:
        rob = {"best": {"design": res.design_list(ROBUST_ROB), "feasible": robust_feasible}}
    return {
        "schema_version": res.SCHEMA_VERSION,
        "kind": "robust",
        "config": {},
        "seed": 0,
        "versions": {},
        "deterministic": {"best": {"design": res.design_list(ROBUST_DET), "feasible": True}},
        "robust": rob,
        "validation": {},
    }


# ------------------------------------------------------------------ 1: reading designs


@pytest.mark.parametrize(
    "robust_feasible, expected, what",
    [
        (True, ROBUST_ROB, "robust best (feasible)"),
        (False, ROBUST_DET, "deterministic best (the robust best is not feasible)"),
        (None, ROBUST_DET, "deterministic best (no robust stage)"),
    ],
)
def test_read_design_from_robust_results_takes_feasible_robust_best(
    tmp_path, robust_feasible, expected, what
):
    path = tmp_path / "results.json"
    path.write_text(json.dumps(_robust_doc(robust_feasible)))
    design, source = res.read_design_from(str(path))
    np.testing.assert_allclose(design, expected, atol=1e-9)
    assert source == f"{path}: {what}"
    np.testing.assert_array_equal(res.read_design(str(path)), design)


def test_read_design_from_preset_names_it():
    design, source = res.read_design_from("mjx-ro0")
    np.testing.assert_array_equal(design, gait.MJX_RO0)
    assert source == "preset mjx-ro0"


def test_read_design_from_exported_keyframes_json(tmp_path):
    from mjx_gait import export

    path = tmp_path / "frames.json"
    export.write_keyframes(str(path), gait.MJX_RO0, source="mjx-ro0")
    assert res.KEYFRAMES_FORMAT == export.FORMAT
    design, source = res.read_design_from(str(path))
    np.testing.assert_allclose(design, gait.MJX_RO0, atol=1e-9)
    assert source == f"{path}: key frames"
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps({"meta": {"format": "mjx_gait.keyframes"}, "frames": []}))
    with pytest.raises(ValueError, match="key-frame file without meta.design_deg"):
        res.read_design(str(bare))


def test_results_imports_neither_jax_mujoco_export_nor_the_package_face(monkeypatch):
    tree = ast.parse(open(res.__file__).read())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module)
    assert not imported & {"jax", "mujoco", "mjx_gait", "mjx_gait.export"}, imported
    for name in ("jax", "mujoco", "mjx_gait"):  # an import of any of these now fails
        monkeypatch.setitem(sys.modules, name, None)
    v = res.versions()
    assert v == {k: importlib.metadata.version(k) for k in ("mjx_gait", "mujoco", "jax")}


# ------------------------------------------------------------------ 2: program keys


def test_source_fingerprint_hashes_the_data_folder(tmp_path, monkeypatch):
    from mjx_gait import data as data_lib
    from mjx_gait import floor, programs

    data = tmp_path / "xml"
    shutil.copytree(data_lib.data_dir(), data)
    monkeypatch.setattr(data_lib, "data_dir", lambda: data)

    def fingerprint():
        programs.source_fingerprint.cache_clear()
        return programs.source_fingerprint()

    try:
        before = fingerprint()
        assert fingerprint() == before
        table = data / floor.CALIBRATION_FILE
        raw = bytearray(table.read_bytes())
        raw[-2] = ord(" ") if raw[-2] != ord(" ") else ord("\t")  # one byte of whitespace
        table.write_bytes(bytes(raw))
        after_table = fingerprint()
        assert after_table != before
        with open(data / "biped.xml", "a") as f:
            f.write("\n")
        assert fingerprint() not in (before, after_table)
    finally:
        monkeypatch.undo()
        programs.source_fingerprint.cache_clear()


# ------------------------------------------------------------------ 3: Eq. 22


@pytest.mark.parametrize("j, name", [(1, "b_1"), (3, "d_1"), (4, "e_1")])
def test_check_designs_rejects_nonzero_fixed_coefficients(j, name):
    from mjx_gait.evaluator import check_designs

    designs = np.stack(list(gait.PRESETS.values()))
    check_designs(designs)  # every preset has b_1 = d_1 = e_1 = 0
    designs[3, 0, j] = 0.5
    msg = f"designs[3] GF_1 {name} = 0.5 deg must be 0 (Eq. 22: GF_1 = a_1 + c_1 sin(wt))"
    with pytest.raises(ValueError) as exc:
        check_designs(designs)
    assert str(exc.value) == msg
    check_designs(designs, fixed_zero=False)  # rollouts of other gaits (from_rollout)


@pytest.mark.parametrize("bounds", [False, True])
@pytest.mark.parametrize("j, name", [(1, "b_1"), (3, "d_1"), (4, "e_1")])
def test_check_design_rejects_nonzero_fixed_coefficients(bounds, j, name):
    for name_, preset in gait.PRESETS.items():
        if bounds and name_ == "paper-ro738":  # the paper's Tab. 7 has c_1 = 1 < 5 (Eq. 24)
            continue
        np.testing.assert_array_equal(res.check_design(preset, bounds=bounds), preset)
    d = np.array(gait.MJX_SA0)
    d[0, j] = -0.5
    with pytest.raises(ValueError) as exc:
        res.check_design(d, where="x.json", bounds=bounds)
    assert str(exc.value) == (
        f"x.json: GF_1 {name} = -0.5 deg must be 0 (Eq. 22: GF_1 = a_1 + c_1 sin(wt))"
    )
    d[0, j] = 1e-12  # rounding noise is accepted and set to 0
    assert res.check_design(d, bounds=bounds)[0, j] == 0.0


def test_evaluators_check_eq22_for_the_bundled_robot_only():
    import jax.numpy as jnp

    import mjx_gait as mg
    from mjx_gait.rollout import FLOOR

    bad = np.array(gait.MJX_SA0)[None].copy()
    bad[0, 0, 1] = 0.5
    ev = mg.make_evaluator(n_output_steps=1)
    with pytest.raises(ValueError, match=r"designs\[0\] GF_1 b_1 = 0.5 deg must be 0"):
        ev.flatten(bad, [0.1, 0.1])
    toy = mg.Evaluator.from_rollout(lambda d, e: jnp.sum(d), params=FLOOR, n_output_steps=1)
    toy.flatten(bad, [0.1, 0.1])  # an arbitrary rollout: any coefficients


# ------------------------------------------------------------------ 4: atomic writes


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_write_atomic_mode_follows_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        res.write_json_atomic(str(tmp_path / "r.json"), {"a": 1})
        res.write_text_atomic(str(tmp_path / "r.json"), "again\n")  # over an existing file
        res.write_atomic(str(tmp_path / "b.bin"), lambda f: f.write(b"x"), binary=True)
    finally:
        os.umask(old)
    for name in ("r.json", "b.bin"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == mode, name
    assert (tmp_path / "r.json").read_text() == "again\n"


def test_write_atomic_fsyncs_the_folder_after_the_rename(tmp_path, monkeypatch):
    synced = []
    real = os.fsync

    def fsync(fd):
        is_dir = stat.S_ISDIR(os.fstat(fd).st_mode)
        synced.append((is_dir, os.path.exists(tmp_path / "r.json")))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    res.write_json_atomic(str(tmp_path / "r.json"), {"a": 1})
    assert synced == [(False, False), (True, True)]  # the file, then the folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]

    def no_dir_fsync(fd):
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(22, "Invalid argument")
        real(fd)

    monkeypatch.setattr(os, "fsync", no_dir_fsync)  # platforms that cannot: ignored
    res.write_json_atomic(str(tmp_path / "r.json"), {"a": 2})
    assert json.loads((tmp_path / "r.json").read_text()) == {"a": 2}


# ------------------------------------------------------------------ 5: redraws


def _positive(v):
    v = np.asarray(v, dtype=float)
    if np.any(v <= 0):
        raise ValueError("x must be > 0")


class _ScriptedRng:
    """``standard_normal`` gives -1 for the first ``n_bad`` calls, then +1."""

    def __init__(self, n_bad):
        self.n_bad, self.calls = n_bad, 0

    def standard_normal(self, shape):
        self.calls += 1
        return np.full(shape, -1.0 if self.calls <= self.n_bad else 1.0)


def test_sample_parameters_checks_the_last_redraw(monkeypatch):
    from mjx_gait import uncertainty as unc
    from mjx_gait.rollout import Parameter

    p = Parameter("x", "1", 0.5, apply=None, check=_positive)
    rng = _ScriptedRng(n_bad=unc.MAX_REDRAWS)  # the first draw and 99 redraws are invalid
    monkeypatch.setattr(np.random, "default_rng", lambda seed: rng)
    u = unc.sample_parameters(3, [0.5], [1.0], params=(p,))
    assert rng.calls == 1 + unc.MAX_REDRAWS
    np.testing.assert_array_equal(u, np.full((3, 1), 1.5))


def test_sample_parameters_that_never_fit_raise_one_line():
    from mjx_gait import uncertainty as unc
    from mjx_gait.rollout import Parameter

    p = Parameter("x", "1", -5.0, apply=None, check=_positive)
    with pytest.raises(ValueError) as exc:
        unc.sample_parameters(4, [-5.0], [1e-3], params=(p,))
    msg = str(exc.value)
    assert "\n" not in msg
    n = unc.MAX_REDRAWS
    assert msg.startswith(f"4 of 4 samples still outside the valid range of (x) after {n} redraws")


# ------------------------------------------------------------------ 6: float64 warning


def test_float64_warning_is_one_line_at_the_callers_line():
    lines = [
        "import warnings",  # 1
        "import jax",
        "import jax.numpy as jnp",
        "import mjx_gait as mg",
        "from mjx_gait.rollout import FLOOR",  # 5
        "warnings.simplefilter('always')",
        "jax.config.update('jax_enable_x64', False)",
        "mg.make_evaluator(dtype=jnp.float64, n_output_steps=1)",  # 8
        "jax.config.update('jax_enable_x64', False)",
        "mg.Evaluator.from_rollout(lambda d, e: d, params=FLOOR, dtype=jnp.float64)",  # 10
    ]
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    proc = subprocess.run(
        [sys.executable, "-c", "\n".join(lines)],
        capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    err = proc.stderr.splitlines()
    text = "UserWarning: float64 requested: enabling jax_enable_x64 for this process"
    hits = [i for i, line in enumerate(err) if text in line]
    assert [err[i] for i in hits] == [f"<string>:8: {text}", f"<string>:10: {text}"], proc.stderr
    for i in hits:  # no source line of the package under it
        assert i + 1 == len(err) or not err[i + 1].startswith(" "), proc.stderr
    assert "mjx_gait" + os.sep not in proc.stderr, proc.stderr
