"""The floor–torso pair is out of MJX's contact solver (it only matters after a fall);
C MuJoCo keeps it.  The geometry says the fall rules catch every torso contact, and
MJX without the pair agrees with C with it (docs/model.md, "Contacts that only a fall
can make")."""

import math

import jax
import mujoco
import numpy as np
import pytest
from conftest import STAND_SWAY, WALKER, blend, outcome_in_batches
from mujoco import rollout as c_rollout

import mjx_gait as mg
from mjx_gait import floor as floor_lib
from mjx_gait import model as model_lib
from mjx_gait._mjx import mjx
from mjx_gait.outcome import FALL_HEIGHT_M, FALL_TILT_DEG, up_z
from mjx_gait.params import FRICTION, RESTITUTION
from mjx_gait.rollout import FALL_ONLY_CLEARANCE_M, fall_only_pairs, mjx_model, put_model


def _quat(axis, angle_rad):
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float), angle_rad)
    return q


def _torso_box_lowest_z(m, d):
    """World z [m] of the torso box's lowest corner, from MuJoCo's own kinematics."""
    g = m.geom("torso").id
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * m.geom_size[g]
    return float(np.min(d.geom_xpos[g, 2] + corners @ d.geom_xmat[g].reshape(3, 3)[2]))


def test_torso_cannot_touch_the_floor_while_the_fall_rules_pass():
    """Pelvis at 120 mm, tilts 0..50° towards every direction, several headings, any
    joint angles: the torso box's lowest corner stays ≥ 77 mm above the floor, and MuJoCo
    finds no torso contact.  So a torso contact needs a state the rules call a fall."""
    m = mg.load_model()
    d = mujoco.MjData(m)
    torso = m.geom("torso").id
    ip = m.pair("floor_torso").id
    rng = np.random.default_rng(0)
    lowest = np.inf
    cos_tilt = math.cos(math.radians(FALL_TILT_DEG))
    for tilt in np.linspace(0.0, FALL_TILT_DEG, 26):
        for direction in np.deg2rad(np.arange(0, 360, 5)):
            for heading in np.deg2rad([0.0, 90.0, 217.0]):
                axis = [-math.sin(direction), math.cos(direction), 0.0]  # tilt towards direction
                q = np.zeros(4)
                mujoco.mju_mulQuat(q, _quat([0, 0, 1], heading), _quat(axis, math.radians(tilt)))
                assert up_z(q) >= cos_tilt - 1e-12  # a state the tilt rule passes
                d.qpos[:] = m.qpos0
                d.qpos[7:] = rng.uniform(-1.0, 1.0, m.nq - 7)  # joints do not move the torso
                d.qpos[:3] = 0.0, 0.0, FALL_HEIGHT_M
                d.qpos[3:7] = q
                mujoco.mj_kinematics(m, d)
                mujoco.mj_collision(m, d)
                lowest = min(lowest, _torso_box_lowest_z(m, d))
                assert torso not in d.contact.geom[: d.ncon].ravel()
    # the closed form for this box (half sizes a, b, c at height p above the pelvis origin,
    # tilted 50° towards its worst direction): 120 + (p - c) cos 50° - √(a² + b²) sin 50°
    (a, b, c), p = m.geom_size[torso], m.geom_pos[torso][2]
    t = math.radians(FALL_TILT_DEG)
    exact = FALL_HEIGHT_M + (p - c) * math.cos(t) - math.hypot(a, b) * math.sin(t)
    assert exact == pytest.approx(0.0785, abs=0.0005)
    assert lowest == pytest.approx(exact, abs=2e-5)  # the grid's worst pose is near the exact
    bound = model_lib.min_floor_clearance_m(m, torso, FALL_HEIGHT_M, FALL_TILT_DEG)
    assert exact - 0.002 < bound <= exact  # a lower bound, and a tight one
    assert bound - m.pair_margin[ip] > FALL_ONLY_CLEARANCE_M + 0.04  # 77 mm vs 30 mm needed


def test_lowest_point_matches_mujoco_for_every_shape():
    """``model.lowest_point_m`` against MuJoCo's own geometry (mj_geomDistance to a plane
    under random tilts) for a box, sphere, capsule, cylinder and ellipsoid on the pelvis."""
    spec = mujoco.MjSpec.from_file(model_lib.default_xml_path())
    pelvis = spec.body("pelvis")
    shapes = {
        "box": (mujoco.mjtGeom.mjGEOM_BOX, [0.03, 0.02, 0.05]),
        "sphere": (mujoco.mjtGeom.mjGEOM_SPHERE, [0.03, 0, 0]),
        "capsule": (mujoco.mjtGeom.mjGEOM_CAPSULE, [0.02, 0.04, 0]),
        "cylinder": (mujoco.mjtGeom.mjGEOM_CYLINDER, [0.02, 0.04, 0]),
        "ellipsoid": (mujoco.mjtGeom.mjGEOM_ELLIPSOID, [0.03, 0.02, 0.05]),
    }
    for name, (kind, size) in shapes.items():
        pelvis.add_geom(name=name, type=kind, size=size, pos=[0.01, -0.02, 0.1],
                        quat=[0.9, 0.2, -0.3, 0.1], contype=0, conaffinity=0)  # fmt: skip
    m = spec.compile()
    d = mujoco.MjData(m)
    floor = m.geom("floor").id
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        d.qpos[:3] = 0.0, 0.0, 0.3
        d.qpos[3:7] = q
        mujoco.mj_kinematics(m, d)
        up = d.xmat[m.body("pelvis").id].reshape(3, 3)[2]  # world z in the pelvis frame
        for name in shapes:
            g = m.geom(name).id
            dist = mujoco.mj_geomDistance(m, d, floor, g, 1.0, None)
            want = 0.3 + model_lib.lowest_point_m(m, g, up)
            assert dist == pytest.approx(want, abs=2e-6), name


def test_fall_only_pairs_are_decided_by_geometry():
    m = mg.load_model()
    np.testing.assert_array_equal(fall_only_pairs(m), [m.pair("floor_torso").id])
    for sole in ("r_sole", "l_sole"):  # moved by the leg joints: never fall-only
        g = m.geom(sole).id
        assert model_lib.min_floor_clearance_m(m, g, FALL_HEIGHT_M, FALL_TILT_DEG) == -np.inf
    low = mg.load_model()  # a torso 100 mm lower comes within 13 mm while "upright": kept
    low.geom_pos[low.geom("torso").id, 2] -= 0.1
    assert fall_only_pairs(low).size == 0
    wide = mg.load_model()  # a contact margin eating the clearance: kept
    wide.pair_margin[wide.pair("floor_torso").id] = 0.06
    assert fall_only_pairs(wide).size == 0


def _contacts_and_rows(mx) -> tuple[int, int]:
    """(contacts, constraint rows) that MJX carries in every physics step."""
    d = mjx.make_data(mx, impl="jax")
    assert d._impl.efc_J.shape == (d._impl.nefc, mx.nv)
    return int(d._impl.ncon), int(d._impl.nefc)


def test_mjx_model_drops_the_torso_pair_and_keeps_the_floor_parameters():
    m = mg.load_model()
    info = model_lib.robot_info(m)
    mx, info_mx = mjx_model(m, info)
    assert m.npair == 3 and mx.npair == 2  # C keeps it, MJX runs without it
    torso = m.pair("floor_torso").id  # MuJoCo orders pairs by geom: this one is first
    np.testing.assert_array_equal(info.floor_pairs, [0, 1, 2])
    np.testing.assert_array_equal(info_mx.floor_pairs, [0, 1])  # indices of mx's pairs
    np.testing.assert_array_equal(mx.pair_geom2, np.delete(m.pair_geom2, torso))
    # the same MJX model as one put from a copy of the MjModel without that <pair>
    spec = mujoco.MjSpec.from_file(model_lib.default_xml_path())
    spec.delete(spec.pair("floor_torso"))
    m2 = spec.compile()
    model_lib.set_floor(m2, 0.1, 0.1)
    mx2 = put_model(m2)
    for f in ("npair", "pair_dim", "pair_geom1", "pair_geom2", "pair_signature", "pair_solref",
              "pair_solreffriction", "pair_solimp", "pair_margin", "pair_gap", "pair_friction",
              "geom_size", "body_mass", "actuator_gainprm"):  # fmt: skip
        np.testing.assert_array_equal(np.asarray(getattr(mx, f)), np.asarray(getattr(mx2, f)), f)
    # the floor parameters still land on every remaining floor pair
    mx3 = RESTITUTION.apply(FRICTION.apply(mx, info_mx, 0.3), info_mx, 0.4)
    np.testing.assert_allclose(np.asarray(mx3.pair_friction[:, :2]), 0.3)
    want = np.asarray(floor_lib.solref(0.4), dtype=np.float32)
    np.testing.assert_allclose(np.asarray(mx3.pair_solref), np.tile(want, (2, 1)), rtol=1e-6)
    # the old way, on request: the model says "keep"
    mk = mg.load_model(fall_only_pairs="keep")
    assert model_lib.fall_only_mode(mk) == "keep" and model_lib.fall_only_mode(m) == "drop"
    mxk, info_k = mjx_model(mk, model_lib.robot_info(mk))
    assert mxk.npair == 3
    np.testing.assert_array_equal(info_k.floor_pairs, [0, 1, 2])
    # per physics step, box–plane gives 4 contacts of condim 3 (3 rows each) per pair
    assert _contacts_and_rows(mx) == (8, 24)
    assert _contacts_and_rows(mxk) == (12, 36)


def test_fall_only_switch_is_checked():
    with pytest.raises(ValueError, match="fall_only_pairs must be"):
        mg.load_model(fall_only_pairs="off")
    spec = mujoco.MjSpec.from_file(model_lib.default_xml_path())
    spec.add_text(name=model_lib.FALL_ONLY_TEXT, data="sometimes")
    with pytest.raises(ValueError, match="must be 'drop' or 'keep'"):
        model_lib.fall_only_mode(spec.compile())
    with pytest.raises(ValueError, match="drop_pairs must be pair indices"):
        put_model(mg.load_model(), drop_pairs=[3])


def _agreement_designs() -> dict:
    """32 gaits: walkers, their gentler blends and small perturbations, and fallers."""
    rng = np.random.default_rng(14)
    walkers = {"mjx-sa0": mg.PRESETS["mjx-sa0"], "mjx-ro0": mg.PRESETS["mjx-ro0"],
               "walker": WALKER}  # fmt: skip
    out = {"stand-sway": STAND_SWAY}
    for name, w in walkers.items():
        out[name] = w
        for s in (0.25, 0.5, 0.75):
            out[f"{name}-{s}"] = blend(w, s)
        for k in range(4):  # up to ±0.5° on the free entries, inside the bounds
            step = np.where(mg.FREE, rng.uniform(-0.5, 0.5, (4, 5)), 0.0)
            out[f"{name}+noise{k}"] = np.clip(w + step, mg.LOWER, mg.UPPER)
    for name in ("paper-initial", "paper-sa483", "paper-ro738"):
        out[name] = mg.PRESETS[name]
    for k in range(32 - len(out)):
        out[f"box{k}"] = mg.LOWER + rng.random((4, 5)) * (mg.UPPER - mg.LOWER)
    return out


def _c_torso_clearance_mm(m, designs, n_s) -> np.ndarray:
    """Per design, the torso box's lowest corner [mm] over every physics step of the
    completed 0.02 s steps (C MuJoCo, the torso pair in the model)."""
    ctrl = np.asarray(mg.joint_targets(designs, m.opt.timestep), dtype=np.float64)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    datas = [mujoco.MjData(m) for _ in range(2)]
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, datas[0], state0, spec)
    state, _ = c_rollout.rollout(m, datas, np.tile(state0, (len(designs), 1)), ctrl)
    qpos = state[..., 1 : 1 + m.nq]  # after the time
    w, x, y, z = np.moveaxis(qpos[..., 3:7], -1, 0)
    up = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)
    low = qpos[..., 2] + model_lib.lowest_point_m(m, m.geom("torso").id, up)
    alive = np.arange(ctrl.shape[1])[None, :] < 20 * np.asarray(n_s)[:, None]
    return np.min(np.where(alive, low, np.inf), axis=1) * 1000.0


@pytest.fixture(scope="module")
def agreement(ev64):
    """The 32 gaits in C MuJoCo (with the torso pair) and in MJX float64 without it
    (``ev64``, 4 calls of 8 designs), full 4.8 s."""
    m = mg.load_model()
    assert ev64.model.npair == 3  # the evaluator's C model keeps the pair
    gaits = _agreement_designs()
    designs = np.stack(list(gaits.values()))
    with jax.enable_x64(True):
        drop = outcome_in_batches(ev64, designs, [0.1, 0.1])
    assert drop.y_d.shape == (32,)
    refs = [mg.simulate_reference(g, 0.1, 0.1, model=m) for g in designs]
    c = mg.Outcome(*(np.array([getattr(r, f) for r in refs]) for f in ("y_d", "x_d", "r_d",
                                                                        "z_h", "n_s")))  # fmt: skip
    return list(gaits), designs, drop, c


def _max_delta(a, b, rows=slice(None)) -> dict:
    """max |a - b| of Y_d, X_d [mm] and R_d [deg] over ``rows``."""
    fields = ("y_d", "x_d", "r_d")
    return {f: float(np.max(np.abs(getattr(a, f) - getattr(b, f))[rows])) for f in fields}


@pytest.mark.slow
@pytest.mark.x64
def test_mjx_without_torso_pair_agrees_with_c_with_it(agreement):
    """Against C MuJoCo with the pair: the same N_s for all 32 gaits (every fall is noticed
    at the same step), the walkers' outputs within tests/test_evaluator.py's tolerances,
    and in C the torso stays clear of the floor in every physics step before a fall."""
    names, designs, drop, c = agreement
    assert len(names) == 32
    np.testing.assert_array_equal(drop.n_s, c.n_s)
    assert 3 <= np.sum(c.n_s < 240) <= 29  # fallers and walkers both
    up = c.n_s == 240
    print(
        f"MJX without the pair vs C, max |Δ| over 32 gaits: {_max_delta(drop, c)}; "
        f"over the {up.sum()} that stay up: {_max_delta(drop, c, up)}"
    )
    delta = _max_delta(drop, c, up)
    assert delta["y_d"] < 2.0 and delta["x_d"] < 2.0 and delta["r_d"] < 0.5
    clear = _c_torso_clearance_mm(mg.load_model(), designs, c.n_s)
    print(f"C: torso lowest corner before any fall >= {clear.min():.1f} mm")
    assert clear.min() > 1000 * FALL_ONLY_CLEARANCE_M
