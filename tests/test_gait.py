"""The gait-to-servo schedule (docs/model.md, Eqs. 1–11), written out point by point."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mjx_gait as mg
from mjx_gait import gait

ATOL_DEG = 1e-4  # float32 slack on values that are multiples of 0.1°
OMEGA = 2 * math.pi / 1.2


def gf(design, i, t):
    """Eq. 1 evaluated directly with cos/sin (i = 1..4)."""
    a, b, c, d, e = design[i - 1]
    w = OMEGA * t
    return a + b * math.cos(w) + c * math.sin(w) + d * math.cos(2 * w) + e * math.sin(2 * w)


def schedule_by_hand(design):
    """Eqs. 3–11 and docs/model.md for the 17 control points, one branch per case."""
    rows = []
    for k in range(17):
        t = 0.3 * k
        if t <= 0 or t > 3.3 + 1e-9:
            th = [0.0] * 7
        else:
            th = [gf(design, 1, t)]
            th += [gf(design, i, t) for i in (2, 3, 4)]  # right leg θ_2..θ_4
            th += [gf(design, i, t + 0.6) for i in (2, 3, 4)]  # left leg θ_5..θ_7
            if abs(t - 0.3) < 1e-9:  # Eqs. 7–9: start, left leg lifted
                th[4:7] = [30.0, 60.0, 30.0]
            if abs(t - 3.3) < 1e-9:  # Eqs. 4–6: stop, right leg lifted
                th[1:4] = [30.0, 60.0, 30.0]
        th[2] = max(th[2], 0.0)  # Eq. 10
        th[5] = max(th[5], 0.0)  # Eq. 11
        servo = [th[0], th[1], th[2], th[3], -th[0], th[0], th[4], th[5], th[6], -th[0]]
        rows.append([round(v * 10) / 10 for v in servo])  # 0.1° resolution
    return np.array(rows)


DESIGNS = [mg.PRESETS[k] for k in ("paper-initial", "paper-sa483", "paper-ro738")]


@pytest.mark.parametrize("design", DESIGNS, ids=["initial", "sa483", "ro738"])
def test_key_poses_match_spec(design):
    got = np.asarray(gait.key_poses(design))
    want = schedule_by_hand(design)
    assert got.shape == (17, 10)
    np.testing.assert_allclose(got, want, atol=ATOL_DEG)


def test_lifts_standing_and_shift():
    poses = np.asarray(gait.key_poses(mg.PRESETS["paper-sa483"]))
    np.testing.assert_allclose(poses[1, 6:9], [30, 60, 30], atol=ATOL_DEG)  # left lifted at 0.3 s
    np.testing.assert_allclose(poses[11, 1:4], [30, 60, 30], atol=ATOL_DEG)  # right at 3.3 s
    np.testing.assert_allclose(poses[0], 0, atol=ATOL_DEG)
    np.testing.assert_allclose(poses[12:], 0, atol=ATOL_DEG)  # t = 3.6 .. 4.8 s standing
    # left hip pitch = GF_2 half a cycle (+0.6 s) later (not clamped, not lifted for k = 2..10)
    d = mg.PRESETS["paper-sa483"]
    for k in range(2, 11):
        assert poses[k, 6] == pytest.approx(round(gf(d, 2, 0.3 * k + 0.6) * 10) / 10, abs=ATOL_DEG)
    # ankle roll = −hip roll on both legs
    np.testing.assert_allclose(poses[:, 4], -poses[:, 0], atol=ATOL_DEG)
    np.testing.assert_allclose(poses[:, 9], -poses[:, 5], atol=ATOL_DEG)


def test_knee_clamp():
    d = np.array(mg.PRESETS["paper-initial"])
    d[2] = [-20.0, 0.0, 0.0, 0.0, 0.0]  # GF_3 < 0 everywhere → both knees clamped at 0
    poses = np.asarray(gait.key_poses(d))
    walking = [2, 3, 4, 5, 6, 7, 8, 9, 10]
    np.testing.assert_allclose(poses[walking][:, [2, 7]], 0.0, atol=ATOL_DEG)
    assert poses[1, 7] == pytest.approx(60.0)  # the lift is not clamped away


def test_rounding_to_tenth_degree():
    d = np.array(mg.PRESETS["paper-sa483"]) + 0.0123
    poses = np.asarray(gait.key_poses(d), dtype=float)
    np.testing.assert_allclose(poses * 10, np.round(poses * 10), atol=1e-3)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-30, 30), min_size=4, max_size=4))
def test_e_changes_nothing(e_values):
    d = np.array(mg.PRESETS["paper-initial"])
    d2 = d.copy()
    d2[1:, 4] = e_values[1:]
    d2[0, 4] = 0.0
    np.testing.assert_array_equal(np.asarray(gait.key_poses(d)), np.asarray(gait.key_poses(d2)))
    np.testing.assert_array_equal(
        np.asarray(gait.joint_targets(d)), np.asarray(gait.joint_targets(d2))
    )


def test_joint_targets_constant_velocity_between_control_points():
    d = mg.PRESETS["paper-ro738"]
    poses = np.deg2rad(np.asarray(gait.key_poses(d), dtype=float))
    ctrl = np.asarray(gait.joint_targets(d[None]), dtype=float)[0]
    assert ctrl.shape == (4800, 10)
    per = 300  # physics steps per 0.3 s interval at 1 ms
    for k in range(16):
        seg = ctrl[k * per : (k + 1) * per]
        np.testing.assert_allclose(seg[0], poses[k], atol=1e-6)
        slope = (poses[k + 1] - poses[k]) / per
        np.testing.assert_allclose(
            np.diff(seg, axis=0), np.broadcast_to(slope, (per - 1, 10)), atol=1e-6
        )


def test_gait_function_eq1():
    d = mg.PRESETS["paper-sa483"]
    t = np.linspace(0, 1.2, 7)
    got = np.asarray(gait.gait_function(d, t))
    want = np.array([[gf(d, i, tt) for i in range(1, 5)] for tt in t])
    np.testing.assert_allclose(got, want, atol=1e-4)


def test_bounds_eqs_23_26():
    assert mg.FREE.sum() == 17
    assert not mg.FREE[0, 1] and not mg.FREE[0, 3] and not mg.FREE[0, 4]
    assert (mg.LOWER[0, 0], mg.UPPER[0, 0]) == (-5.0, 5.0)
    assert (mg.LOWER[0, 2], mg.UPPER[0, 2]) == (5.0, 10.0)
    init = mg.PRESETS["paper-initial"]
    # GF_2 a = 4.6 > 0 → [0, 6.9];  GF_2 c = −10.2 → [−15.3, 0]
    assert mg.LOWER[1, 0] == 0.0 and mg.UPPER[1, 0] == pytest.approx(1.5 * init[1, 0])
    assert mg.LOWER[1, 2] == pytest.approx(1.5 * init[1, 2]) and mg.UPPER[1, 2] == 0.0
    assert gait.in_bounds(init)


def test_presets_are_the_papers_tables():
    assert mg.PRESETS["paper-sa483"][1, 2] == -14.1  # Tab. 4
    assert mg.PRESETS["paper-ro738"][2, 3] == -24.8  # Tab. 7
    assert mg.PRESETS["paper-initial"][3, 3] == 11.4  # Tab. 2
    with pytest.raises(ValueError):
        mg.PRESETS["paper-sa483"][0, 0] = 1.0  # read-only
