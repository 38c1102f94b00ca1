"""Gait export: key-frame files, their interpolation rule, and a file replayed in C MuJoCo."""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest
from conftest import ROOT, WALKER, blend

import mjx_gait as mg
from mjx_gait import export as ex
from mjx_gait import gait
from mjx_gait.cli import export as export_cli
from mjx_gait.model import robot_info

PROG = "python -m mjx_gait.export: error: "
RO0 = mg.PRESETS["mjx-ro0"]

# Walkers on which MJX (float64) and C MuJoCo agree to < 0.05 mm over 4.8 s (the measured
# gaps: docs/cli.md, "`python -m mjx_gait.export`: a gait for the real robot").  Eight, the
# batch test_evaluator compiles, so a suite run compiles this float64 program once.  mjx-sa0
# (ΔX_d 0.40 mm) is left out: it sits on a knife edge (docs/robust.md, "The FOSM run of
# 66ba118"), so the two engines drift apart more there.
REPLAY = {
    "mjx-ro0": RO0,
    "walker": WALKER,
    "walker-0.75": blend(WALKER, 0.75),
    "walker-0.5": blend(WALKER, 0.5),
    "ro0-0.75": blend(RO0, 0.75),
    "ro0-0.5": blend(RO0, 0.5),
    "ro0-0.25": blend(RO0, 0.25),
    "walker-0.25": blend(WALKER, 0.25),
}
REPLAY_TOL_MM = 1.0


def _designs(n=40, seed=0):
    rng = np.random.default_rng(seed)
    box = gait.LOWER + rng.random((n, 4, 5)) * (gait.UPPER - gait.LOWER)
    return [*mg.PRESETS.values(), WALKER, *box]


def _main(capsys, *args):
    try:
        rc = export_cli.main([str(a) for a in args])
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


# --------------------------------------------------------------- the table and the rule


def test_keyframes_are_the_rounded_key_poses():
    times, poses = ex.keyframes(RO0)
    assert times.shape == (17,) and poses.shape == (17, 10)
    np.testing.assert_array_equal(times, [round(0.3 * k, 1) for k in range(17)])
    ref = np.asarray(gait.key_poses(RO0))
    np.testing.assert_array_equal(poses, np.round(ref, 1))
    assert np.abs(poses - ref).max() < 1e-12
    assert not np.any(np.signbit(poses) & (poses == 0))  # no "-0.0" in the files


@pytest.mark.x64  # the rule's claim: equal to joint_targets in float64, bit for bit
@pytest.mark.parametrize("timestep_s,duration_s", [(0.001, 4.8), (0.002, 4.8), (0.0005, 1.2)])
def test_keyframe_ctrl_equals_joint_targets(timestep_s, duration_s):
    for d in _designs(20, seed=1):
        times, poses = ex.keyframes(d)
        ctrl = ex.keyframe_ctrl(times, poses, timestep_s, duration_s)
        ref = np.asarray(gait.joint_targets(d, timestep_s, duration_s))
        np.testing.assert_array_equal(ctrl, ref)  # bit for bit
        raw = ex.keyframe_ctrl(times, poses, timestep_s, duration_s, resolution_deg=None)
        assert np.abs(raw - ref).max() < 1e-12


def test_keyframe_ctrl_holds_outside_and_interpolates_uneven_frames():
    times = np.array([0.5, 0.7, 1.5, 2.0])
    poses = np.array([[10.0, -3.0], [20.0, 0.0], [0.0, 4.5], [5.0, 5.0]])
    ctrl = ex.keyframe_ctrl(times, poses, 0.001, 2.5, resolution_deg=None)
    t = np.arange(2500) * 0.001
    ref = np.stack([np.interp(t, times, poses[:, j]) for j in range(2)], -1)
    np.testing.assert_allclose(ctrl, np.deg2rad(ref), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ctrl[:500], np.deg2rad(poses[0])[None].repeat(500, 0))
    np.testing.assert_array_equal(ctrl[2000:], np.deg2rad(poses[-1])[None].repeat(500, 0))
    shifted = ex.keyframe_ctrl(times[[0, 3]], poses[[0, 3]], 0.001, 2.5)  # even, t0 != 0
    ref2 = np.stack([np.interp(t, times[[0, 3]], poses[[0, 3], j]) for j in range(2)], -1)
    np.testing.assert_allclose(shifted, np.deg2rad(ref2), rtol=0, atol=1e-12)


# --------------------------------------------------------------- files


@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_round_trip(tmp_path, fmt):
    path = tmp_path / f"gait.{fmt}"
    ex.write_keyframes(str(path), RO0, source="mjx-ro0")
    times, poses, meta = ex.read_keyframes(str(path))
    t0, p0 = ex.keyframes(RO0)
    np.testing.assert_array_equal(times, t0)
    np.testing.assert_array_equal(poses, p0)
    assert meta["format_file"] == fmt and meta["format"] == ex.FORMAT
    assert meta["source"] == "mjx-ro0"
    assert meta["mjx_gait_version"] == mg.__version__
    np.testing.assert_array_equal(np.asarray(meta["design_deg"], float), np.round(RO0, 6))
    assert set(meta["sign_conventions"]) == set(gait.SERVOS)


def test_csv_header_names_joints_signs_units_and_rule(tmp_path):
    path = tmp_path / "gait.csv"
    ex.write_keyframes(str(path), RO0, source="mjx-ro0")
    lines = path.read_text().splitlines()
    comments = [line for line in lines if line.startswith("#")]
    rows = [line for line in lines if not line.startswith("#")]
    head = "\n".join(comments)
    for name in gait.SERVOS:
        assert f"#   {name}: {ex.SIGN_CONVENTIONS[name]}" in comments
    for text in ("forward", "bends the knee", "lifts the toes", "robot's right", "sole level"):
        assert text in head
    assert "units: time s, angles deg" in head and "resolution_deg: 0.1" in head
    assert "constant velocity" in head and "linear interpolation" in head and "holds" in head
    assert f"mjx_gait_version: {mg.__version__}" in head and "source: mjx-ro0" in head
    assert rows[0] == ",".join(["t_s", *(f"{s}_deg" for s in gait.SERVOS)])
    assert len(rows) == 18 and rows[1] == "0.0" + ",0.0" * 10
    assert rows[-1].startswith("4.8,")
    ex.write_keyframes(str(tmp_path / "g.json"), RO0)
    doc = json.loads((tmp_path / "g.json").read_text())
    assert doc["joints"] == list(gait.SERVOS)
    assert doc["meta"]["units"] == {"time": "s", "angle": "deg"}
    assert doc["meta"]["interpolation"] == ex.INTERPOLATION


def _bad(tmp_path, text, name="k.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_read_keyframes_refuses_malformed_files(tmp_path):
    good = tmp_path / "g.csv"
    ex.write_keyframes(str(good), RO0)
    lines = good.read_text().splitlines()
    i = next(n for n, line in enumerate(lines) if line.startswith("t_s"))
    header = lines[i].split(",")
    swapped = ",".join([header[0], header[2], header[1], *header[3:]])
    cases = {
        "header must be": lines[:i] + [swapped] + lines[i + 1 :],
        "is not finite": lines[: i + 3] + ["0.6" + ",nan" * 10] + lines[i + 4 :],
        "increase strictly": lines[: i + 3] + [lines[i + 2]] + lines[i + 4 :],
        "has 10 values": lines[: i + 2] + [lines[i + 2].rsplit(",", 1)[0]] + lines[i + 3 :],
        "not a number": lines[: i + 2] + [lines[i + 2].replace("0.3,", "x,", 1)] + lines[i + 3 :],
        "at least 2": lines[: i + 2],
    }
    for match, text in cases.items():
        with pytest.raises(ValueError, match=match):
            ex.read_keyframes(_bad(tmp_path, "\n".join(text) + "\n"))
    doc = {"joints": list(reversed(gait.SERVOS)), "frames": [[0.0] * 11, [1.0] * 11]}
    with pytest.raises(ValueError, match="in this order"):
        ex.read_keyframes(_bad(tmp_path, json.dumps(doc), "k.json"))
    doc = {"joints": list(gait.SERVOS), "frames": [[0.0] * 11, [1.0] * 10]}
    with pytest.raises(ValueError, match="has 10 values"):
        ex.read_keyframes(_bad(tmp_path, json.dumps(doc), "k.json"))
    with pytest.raises(ValueError, match="cannot read"):
        ex.read_keyframes(str(tmp_path / "missing.csv"))


# --------------------------------------------------------------- CLI


def test_cli_writes_by_suffix_or_format(tmp_path, capsys):
    rc, out, err = _main(capsys, "--design", "mjx-ro0", "--out", tmp_path / "a.json")
    assert rc == 0 and err == "" and "17 key frames" in out
    assert json.loads((tmp_path / "a.json").read_text())["meta"]["source"] == "mjx-ro0"
    rc, _, _ = _main(capsys, "--design", "mjx-ro0", "--out", tmp_path / "b.txt", "--format", "csv")
    assert rc == 0 and (tmp_path / "b.txt").read_text().startswith("# mjx_gait key frames")
    design_file = tmp_path / "walker.json"
    design_file.write_text(json.dumps({"design": WALKER.tolist()}))
    rc, _, _ = _main(capsys, "--design", design_file, "--out", tmp_path / "w.csv")
    times, poses, meta = ex.read_keyframes(str(tmp_path / "w.csv"))
    assert rc == 0 and meta["source"] == str(design_file)
    np.testing.assert_array_equal(poses, ex.keyframes(WALKER)[1])


def test_cli_bad_input_one_line_exit_2(tmp_path, capsys):
    nan_design = tmp_path / "nan.json"
    nan_design.write_text(json.dumps({"design": [[float("nan")] * 5] * 4}))
    fixed = mg.PRESETS["mjx-ro0"].tolist()
    fixed[0][1] = 0.5  # b_1 must be 0 (Eq. 22), also where bounds are not checked
    (tmp_path / "b1.json").write_text(json.dumps(fixed))
    out = tmp_path / "k.csv"
    cases = [
        (["--design", "no-such-preset", "--out", out], "unknown preset or missing file"),
        (["--design", tmp_path / "missing.json", "--out", out], "missing file"),
        (["--design", nan_design, "--out", out], "not finite"),
        (["--design", "mjx-ro0", "--out", out, "--format", "xml"], "invalid choice"),
        (["--design", "mjx-ro0", "--out", tmp_path / "k.txt"], "cannot tell the format"),
        (["--design", "mjx-ro0", "--out", tmp_path / "nope" / "k.csv"], "does not exist"),
        (["--design", "mjx-ro0", "--out", tmp_path], "cannot tell the format"),
        (["--design", "mjx-ro0", "--out", tmp_path, "--format", "csv"], "it is a folder"),
        (["--out", out], "required"),
        (["--design", "mjx-ro0", "--out", nan_design / "k.csv"], "is a file, not a folder"),
        (["--design", tmp_path / "b1.json", "--out", out], "b_1 = 0.5 deg must be 0 (Eq. 22"),
    ]
    for args, match in cases:
        rc, stdout, err = _main(capsys, *args)
        assert rc == 2 and stdout == "", (args, err)
        assert err.startswith(PROG) and match in err, (args, err)
        assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".tmp-*"))


def test_cli_as_module_subprocess(tmp_path):
    env = dict(os.environ, PYTHONPATH=ROOT)
    run = subprocess.run(
        [sys.executable, "-m", "mjx_gait.export", "--design", "mjx-ro0", "--out",
         str(tmp_path / "ro0.csv")],
        capture_output=True, text=True, timeout=120, cwd=str(tmp_path), env=env,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    np.testing.assert_array_equal(
        ex.read_keyframes(str(tmp_path / "ro0.csv"))[1], ex.keyframes(RO0)[1]
    )


# --------------------------------------------------------------- the file is the gait


@pytest.fixture(scope="module")
def mjx_replay(ev64):
    with jax.enable_x64(True):
        out = ev64(np.stack(list(REPLAY.values())), [0.1, 0.1])
        return jax.tree_util.tree_map(np.asarray, out)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(REPLAY))
def test_exported_file_replayed_in_c_walks_like_the_evaluator(name, mjx_replay, tmp_path, capsys):
    """Export -> file -> read -> keyframe_ctrl -> C MuJoCo (float64) == the MJX evaluator."""
    i = list(REPLAY).index(name)
    fmt = ("csv", "json")[i % 2]
    path = tmp_path / f"{name}.{fmt}"
    if name in mg.PRESETS:
        rc, _, err = _main(capsys, "--design", name, "--out", path)
        assert rc == 0, err
    else:
        ex.write_keyframes(str(path), REPLAY[name], source=name)
    times, poses, _ = ex.read_keyframes(str(path))
    model = mg.load_model()
    info = robot_info(model)
    ctrl = ex.keyframe_ctrl(times, poses, info.timestep_s, gait.DURATION_S)
    replay = mg.simulate_reference(None, model=model, ctrl=ctrl)
    direct = mg.simulate_reference(REPLAY[name], model=model)
    for k in ("y_d", "x_d", "r_d", "z_h", "n_s"):
        assert getattr(replay, k) == getattr(direct, k), k  # the same schedule, exactly
    assert int(mjx_replay.n_s[i]) == int(replay.n_s) == 240
    assert abs(mjx_replay.y_d[i] - replay.y_d) < REPLAY_TOL_MM
    assert abs(mjx_replay.x_d[i] - replay.x_d) < REPLAY_TOL_MM
    if name == "mjx-ro0":
        assert replay.y_d > 200.0  # a real walker: 232 mm
