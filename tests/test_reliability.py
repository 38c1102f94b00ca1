"""Runs that survive interruption, bad input and numerical failure, and lose no result."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest
from conftest import ROBUST_TINY, run_module

import mjx_gait as mg
from mjx_gait import checkpoint as ckpt
from mjx_gait import objective, search
from mjx_gait import results as res
from mjx_gait.evaluator import CPU_CHUNK
from mjx_gait.rollout import FLOOR, Parameter

# the paper's start finds no walker in 12 iterations: no extension rounds here (a resume
# inside one is tests/test_search_methods.py's)
SA_ARGS = ["--method", "sa", "--iterations", "12", "--seed", "4", "--checkpoint-every", "2",
           "--extra-rounds", "0"]  # fmt: skip


def _start(module, *args):
    return subprocess.Popen(
        [sys.executable, "-m", module, "--no-progress", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _wait_for_checkpoint(folder, proc, stage=None, min_iteration=1, timeout=600):
    path = os.path.join(folder, ckpt.FILENAME)
    t0 = time.time()
    while time.time() - t0 < timeout:
        assert proc.poll() is None, "the run ended before it could be interrupted"
        if os.path.exists(path):
            try:
                meta, _ = ckpt.load(path)
            except ValueError:
                meta = None
            if (
                meta is not None
                and (stage is None or meta.get("stage") == stage)
                and meta["snapshot"]["iteration"] >= min_iteration
            ):
                return meta
        time.sleep(0.1)
    raise AssertionError("no checkpoint appeared")


def _kill_after_checkpoint(folder):
    proc = _start("mjx_gait.sa", *SA_ARGS, "--out", str(folder))
    meta = _wait_for_checkpoint(folder, proc, min_iteration=4)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (folder / "results.json").exists()
    assert meta["snapshot"]["iteration"] < 12
    return meta


@pytest.mark.slow
def test_sigkill_then_resume_gives_the_uninterrupted_result_byte_for_byte(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    straight = run_module("mjx_gait.sa", *SA_ARGS, "--out", str(a))
    assert straight.returncode == 0, straight.stderr
    _kill_after_checkpoint(b)
    shutil.copytree(b, c)  # one killed run, resumed twice: the long form and the short form
    # a different option is refused, naming the difference (given explicitly or not)
    other = run_module("mjx_gait.sa", *SA_ARGS, "--seed", "5", "--resume", str(b))
    assert other.returncode == 2 and "seed: 4 -> 5" in other.stderr, other.stderr
    other = run_module("mjx_gait.sa", "--iterations", "13", "--resume", str(b))
    assert other.returncode == 2 and "iterations: 12 -> 13" in other.stderr, other.stderr
    # the long form: every option again, the same
    resumed = run_module("mjx_gait.sa", *SA_ARGS, "--resume", str(b))
    assert resumed.returncode == 0, resumed.stderr
    # the short form: the folder alone; the options come from the checkpoint
    resumed_short = run_module("mjx_gait.sa", "--resume", str(c))
    assert resumed_short.returncode == 0, resumed_short.stderr
    # determinism: the straight run and both resumptions of the killed one write the same bytes
    for folder in (b, c):
        assert (a / "results.json").read_bytes() == (folder / "results.json").read_bytes()
        assert not (folder / ckpt.FILENAME).exists()
        run = json.loads((folder / "run.json").read_text())
        assert run["resumed_from_iteration"] >= 4
        assert (run["devices"], run["chunk"]) == (2, CPU_CHUNK)
    # a finished run has nothing to resume, and says so
    done = run_module("mjx_gait.sa", "--resume", str(c))
    assert done.returncode == 2 and "this run finished" in done.stderr, done.stderr


@pytest.mark.slow
def test_ctrl_c_in_the_robust_stage_checkpoints_and_resumes_exactly(tmp_path, robust_tiny_run):
    ref_dir, ref = robust_tiny_run
    assert ref.returncode == 0, ref.stderr
    proc = _start("mjx_gait.robust", *ROBUST_TINY, "--out", str(tmp_path))
    _wait_for_checkpoint(tmp_path, proc, stage="robust", min_iteration=1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last.endswith(f"Continue with: python -m mjx_gait.robust --resume {tmp_path}"), err
    assert "Traceback" not in err
    meta, _ = ckpt.load(str(tmp_path / ckpt.FILENAME))
    assert meta["stage"] == "robust" and meta["deterministic"]["best"]["feasible"]
    resumed = run_module("mjx_gait.robust", *ROBUST_TINY, "--resume", str(tmp_path))
    assert resumed.returncode == 0, resumed.stderr
    assert (ref_dir / "results.json").read_bytes() == (tmp_path / "results.json").read_bytes()
    for name in ("tab3.csv", "tab5.csv", "tab6.csv", "validation.csv"):
        assert (ref_dir / name).read_bytes() == (tmp_path / name).read_bytes()


def test_resume_without_checkpoint_is_refused(tmp_path):
    proc = run_module("mjx_gait.sa", "--resume", str(tmp_path))
    assert proc.returncode == 2 and "no checkpoint to resume" in proc.stderr


# ---------------------------------------------------------------- bad input

MINIMAL_XML = """<mujoco><worldbody><geom name="floor" type="plane" size="1 1 .1"/>
<body><freejoint/><geom type="sphere" size=".05"/></body></worldbody></mujoco>"""


def _bad_inputs(tmp):
    (tmp / "nan.json").write_text('{"design": [[0, 0, NaN, 0, 0], [0,0,0,0,0], [0,0,0,0,0], '
                                  '[0,0,0,0,0]]}')  # fmt: skip
    (tmp / "shape.json").write_text("[[1, 2, 3]]")
    (tmp / "broken.json").write_text("{not json")
    bounds = mg.PRESETS["paper-initial"].tolist()
    bounds[2][3] = 5.0  # d_3 bounds are [-26.4, 0]
    (tmp / "bounds.json").write_text(json.dumps(bounds))
    (tmp / "old.json").write_text(json.dumps({"schema_version": 0, "kind": "sa", "best": {}}))
    (tmp / "robot.xml").write_text(MINIMAL_XML)
    (tmp / "bad.xml").write_text("<mujoco><worldbody><body></mujoco>")
    blocker = tmp / "file"
    blocker.write_text("x")
    return [
        ("sa", ["--start", "paper-nope"], "unknown preset or missing file"),
        ("sa", ["--start", str(tmp / "broken.json")], "cannot read a design"),
        ("sa", ["--start", str(tmp / "shape.json")], "must be 4 x 5"),
        ("sa", ["--start", str(tmp / "nan.json")], "GF_1 c_1 is not finite"),
        ("sa", ["--start", str(tmp / "bounds.json")], "GF_3 d_3 = 5 outside its bounds"),
        ("sa", ["--start", str(tmp / "old.json")], "results schema version 0"),
        ("sa", ["--friction", "0"], "friction must be finite and > 0"),
        ("sa", ["--friction", "-0.1"], "friction must be finite and > 0"),
        ("sa", ["--restitution", "1.5"], "restitution must be finite and in (0, 1)"),
        ("sa", ["--restitution", "0"], "restitution must be finite and in (0, 1)"),
        ("sa", ["--iterations", "0"], "must be > 0"),
        ("sa", ["--iterations", "ten"], "expected a whole number"),
        ("sa", ["--method", "pt", "--replicas", "1"], "--replicas must be >= 2"),
        ("sa", ["--replicas", "0"], "must be > 0"),
        ("sa", ["--checkpoint-every", "0"], "must be > 0"),
        ("sa", ["--xml", str(tmp / "missing.xml")], "model file not found"),
        ("sa", ["--xml", str(tmp / "bad.xml")], "cannot load MJCF"),
        ("sa", ["--xml", str(tmp / "robot.xml")], "actuators must be"),
        ("sa", ["--out", str(blocker / "sub")], "cannot write to output folder"),
        ("sa", ["--method", "ga"], "invalid choice"),
        ("robust", ["--mc-samples", "0"], "must be > 0"),
        ("robust", ["--robust-iterations", "-3"], "must be > 0"),
        ("robust", ["--sigma", "0.01"], "expected two numbers"),
        ("robust", ["--weights", "paper"], "invalid choice"),
        ("robust", ["--start", "nope"], "unknown preset"),
        ("robust", ["--sigma=-0.01,0.01"], "argument --sigma: must be >= 0"),
        ("robust", ["--restitution", "1"], "restitution must be finite and in (0, 1)"),
        ("robust", ["--sigma", "-0.01,0.01"], "argument --sigma: must be >= 0"),
        ("robust", ["--sigma", "0.01,nan"], "argument --sigma: must be finite"),
        ("sa", ["--friction", "nan"], "argument --friction: must be finite"),
        ("sa", ["--seed", "-3", "--iterations", "-1"], "argument --seed: must be >= 0, got -3"),
        ("robust", ["--seed", "-1"], "argument --seed: must be >= 0, got -1"),
        ("sa", ["--iterations", "-1"], "argument --iterations: must be > 0"),
    ]


def _main_in_process(module, args, capsys, monkeypatch):
    """``module.main(args)`` here (no new process, no JAX import: milliseconds);
    a bad input must stop before the run configures JAX."""
    from mjx_gait import runtime
    from mjx_gait.cli import robust, sa

    def past_validation(*a, **k):
        raise AssertionError(f"{module} {args}: got past input validation")

    monkeypatch.setattr(runtime, "configure", past_validation)
    mod = {"sa": sa, "robust": robust}[module]
    try:
        rc = mod.main(["--no-progress", "--no-figures", *args])
    except SystemExit as exc:  # argparse
        rc = exc.code
    return rc, capsys.readouterr().err


def test_every_bad_input_gets_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    table = []
    for module, args, message in _bad_inputs(tmp_path):
        if "--out" not in args:
            args = [*args, "--out", str(tmp_path / "o")]
        rc, err = _main_in_process(module, args, capsys, monkeypatch)
        lines = err.strip().splitlines()
        table.append((module, " ".join(args), rc, lines[-1] if lines else ""))
        assert rc == 2, (args, err)
        assert len(lines) == 1 and message in lines[0], (args, err)
    assert not (tmp_path / "o" / "results.json").exists()
    print("\n".join(f"{m} {a!r}: exit {rc}: {msg}" for m, a, rc, msg in table))


@pytest.mark.parametrize("case", [11, 16, 24])  # an argparse error, a bad MJCF, a bad preset
def test_bad_input_as_a_process_gets_one_line_and_exit_2(tmp_path, case):
    module, args, message = _bad_inputs(tmp_path)[case]
    proc = run_module(f"mjx_gait.{module}", *args, "--out", str(tmp_path / "o"))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and message in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


# ---------------------------------------------------------------- numerical failure


# a parameter that makes the simulation diverge: joint damping times a large negative factor
DAMPING = Parameter("damping_scale", "1", 1.0, lambda mx, info, v: mx.replace(
    dof_damping=mx.dof_damping * v))  # fmt: skip


def test_a_diverging_rollout_ends_where_the_state_turns_nonfinite():
    ev = mg.make_evaluator(n_output_steps=10, params=FLOOR + (DAMPING,))
    designs = np.stack([mg.PRESETS["mjx-sa0"]] * 2)
    env = np.array([[0.1, 0.1, 1.0], [0.1, 0.1, -1e8]])
    # the raw physics (no fall rules) blows up within the first 0.02 s step: C MuJoCo flags a
    # non-finite or huge qacc there (and resets its state, which MJX does not: a plain
    # MJX rollout carries the non-finite state on; checked in C, so no MJX step program
    # is compiled for this alone)
    m = mg.load_model()
    m.dof_damping[:] *= -1e8
    d = mujoco.MjData(m)
    for _ in range(int(round(0.02 / m.opt.timestep))):
        mujoco.mj_step(m, d)
    assert d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
    out = ev(designs, env)
    n_s = np.asarray(out.n_s)
    assert n_s[0] == 10 and n_s[1] < 10
    for k in ("y_d", "x_d", "r_d", "z_h"):
        assert np.all(np.isfinite(np.asarray(getattr(out, k))))
    f = np.asarray(objective.objective(out, n_steps=10))
    assert f[1] > f[0]  # the diverged rollout cannot win


def _nan_objective(designs):
    d = np.asarray(designs)
    value = np.where(d[:, 1, 0] > 3.0, np.nan, -d[:, 1, 0])  # NaN beyond a_2 = 3
    return search.Evaluation(value, np.ones(len(d), bool), {
        "y_d": np.where(np.isnan(value), np.nan, -value), "x_d": np.zeros(len(d)),
        "r_d": np.zeros(len(d)), "z_h": np.full(len(d), 215.0), "n_s": np.full(len(d), 240),
    })  # fmt: skip


@pytest.mark.parametrize("method", ["sa", "pt"])
def test_nan_never_reaches_optimizer_state_or_results(method, tmp_path):
    start = mg.PRESETS["paper-sa483"]
    seen = []

    def keep(snap):
        seen.append(snap)

    out = search.run(_nan_objective, start, method=method, iterations=30, seed=0, progress=False,
                 checkpoint=keep, checkpoint_every=1, config={"replicas": 4})  # fmt: skip
    for snap in seen:
        for v in snap["state"].values():
            assert not np.any(np.isnan(v))
    assert out["best"]["design"][1][0] <= 3.0
    res.write_json_atomic(str(tmp_path / "r.json"), out)
    assert "NaN" not in (tmp_path / "r.json").read_text()


def test_fosm_of_nan_free_but_infinite_sigma_is_written_as_null(tmp_path):
    res.write_json_atomic(str(tmp_path / "x.json"), {"sigma": float("inf"), "m": float("nan")})
    assert json.loads((tmp_path / "x.json").read_text()) == {"sigma": None, "m": None}


# ---------------------------------------------------------------- results integrity


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "results.json"
    res.write_json_atomic(str(path), {"old": 1})

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", disk_full)
    with pytest.raises(OSError):
        res.write_json_atomic(str(path), {"new": 2})
    with pytest.raises(OSError):
        ckpt.save(str(tmp_path / ckpt.FILENAME), {"config": {}}, {"x": np.zeros(3)})
    assert json.loads(path.read_text()) == {"old": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


def test_checkpoint_round_trip_is_exact(tmp_path):
    x = np.random.default_rng(0).standard_normal((4, 5)).astype(np.float32)
    ckpt.save(str(tmp_path / "c.npz"), {"config": {"a": [1, 2]}, "snapshot": {"i": 3}}, {"x": x})
    meta, arrays = ckpt.load(str(tmp_path / "c.npz"))
    assert meta["snapshot"] == {"i": 3} and arrays["x"].dtype == np.float32
    np.testing.assert_array_equal(arrays["x"], x)
    assert ckpt.config_differences({"a": [1, 2], "b": 1}, {"a": (1, 2), "b": 2}) == ["b: 1 -> 2"]


def test_results_are_validated_on_load(tmp_path):
    good = {"schema_version": res.SCHEMA_VERSION, "kind": "sa", "config": {}, "seed": 0,
            "versions": res.versions(), "history": [],
            "best": {"design": mg.PRESETS["paper-sa483"].tolist()}}  # fmt: skip
    (tmp_path / "g.json").write_text(json.dumps(good))
    assert res.load_results(str(tmp_path / "g.json"))["kind"] == "sa"
    for broken, msg in [
        (dict(good, schema_version=99), "schema version 99"),
        (dict(good, kind="ga"), "unknown results kind"),
        ({k: v for k, v in good.items() if k != "history"}, "missing history"),
    ]:
        (tmp_path / "b.json").write_text(json.dumps(broken))
        with pytest.raises(ValueError, match=msg):
            res.load_results(str(tmp_path / "b.json"))
    assert set(res.versions()) == {"mjx_gait", "mujoco", "jax"}


def _smooth_objective(designs):
    d = np.asarray(designs)
    value = np.sum((d - 1.0) ** 2, axis=(1, 2))
    return search.Evaluation(value, value < 400.0, {
        "y_d": -value, "x_d": np.zeros(len(d)), "r_d": np.zeros(len(d)),
        "z_h": np.full(len(d), 215.0), "n_s": np.full(len(d), 240),
    })  # fmt: skip


@pytest.mark.parametrize("method", ["sa", "pt"])
def test_resuming_a_snapshot_equals_the_uninterrupted_run(method):
    kw = dict(method=method, iterations=40, seed=2, progress=False, config={"replicas": 4})
    snaps = {}
    straight = search.run(_smooth_objective, mg.PRESETS["paper-initial"], **kw,
                      checkpoint=lambda s: snaps.setdefault(s["iteration"], s),
                      checkpoint_every=10)  # fmt: skip
    assert sorted(snaps) == [10, 20, 30, 40]
    resumed = search.run(_smooth_objective, mg.PRESETS["paper-initial"], **kw, resume=snaps[20])
    assert json.dumps(resumed) == json.dumps(straight)
    assert straight["history"], "the toy run finds feasible designs"


def test_a_resume_on_another_evaluator_layout_is_refused():
    """float32 outputs depend on the compiled layout (device count, chunk): a resumed
    run must keep the layout its checkpoint was written with."""
    from types import SimpleNamespace

    from mjx_gait import cli

    now = SimpleNamespace(n_devices=2, chunk=16)
    assert cli.check_layout(None, now) == {"devices": 2, "chunk": 16}  # a new run
    assert cli.check_layout({"layout": {"devices": 2, "chunk": 16}}, now) == {
        "devices": 2, "chunk": 16,
    }  # fmt: skip
    with pytest.raises(ValueError, match=r"devices: 4 -> 2"):
        cli.check_layout({"layout": {"devices": 4, "chunk": 16}}, now)
    with pytest.raises(ValueError, match=r"chunk: None -> 16"):
        cli.check_layout({"layout": {"devices": 2, "chunk": None}}, now)
