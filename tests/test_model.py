"""The bundled robot: dimensions, mass, names, and what loading refuses."""

import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import mjx_gait as mg
from mjx_gait import model as model_lib

HIP_HEIGHT_TOL_MM = 0.5  # standing pose, kinematics
REST_HEIGHT_TOL_MM = 1.0  # at rest on the floor (the floor compresses a little)
MASS_TOL_KG = 1e-9


def _sole_bottom_z(m, d, name):
    g = m.geom(name).id
    return d.geom_xpos[g, 2] - m.geom_size[g, 2]


def test_standing_hip_height_kinematic():
    m = mg.load_model()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    pelvis = d.xpos[m.body("pelvis").id, 2]
    for sole in ("r_sole", "l_sole"):
        h = (pelvis - _sole_bottom_z(m, d, sole)) * 1000
        assert h == pytest.approx(model_lib.STANDING_HIP_HEIGHT_MM, abs=HIP_HEIGHT_TOL_MM)


def test_hip_height_at_rest_on_floor():
    m = mg.load_model()
    d = mujoco.MjData(m)
    for _ in range(1000):  # 1 s, servos holding 0
        mujoco.mj_step(m, d)
    z = d.qpos[2] * 1000
    assert z == pytest.approx(model_lib.STANDING_HIP_HEIGHT_MM, abs=REST_HEIGHT_TOL_MM)
    assert np.linalg.norm(d.qvel) < 1e-3


def test_total_mass_as_documented():
    m = mg.load_model()
    assert m.body_subtreemass[m.body("pelvis").id] == pytest.approx(
        model_lib.TOTAL_MASS_KG, abs=MASS_TOL_KG
    )


def test_actuators_servos_and_limits():
    m = mg.load_model()
    assert tuple(m.actuator(i).name for i in range(m.nu)) == mg.SERVOS
    for i in range(m.nu):
        assert m.actuator_forcerange[i].tolist() == [-0.98, 0.98]  # KRS-788HV stall torque
        joint = m.jnt(m.actuator_trnid[i, 0]).name
        assert joint == mg.SERVOS[i]


def test_only_feet_and_torso_touch_the_floor():
    m = mg.load_model()
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    names = sorted(m.geom(int(g)).name for g in m.pair_geom2)
    assert names == ["l_sole", "r_sole", "torso"]


def test_sign_conventions_lift_pose_keeps_sole_level():
    """hip 30° / knee 60° / ankle 30° lifts the foot with the sole level (docs/model.md)."""
    m = mg.load_model()
    d = mujoco.MjData(m)
    for name, deg in (("l_hip_pitch", 30), ("l_knee", 60), ("l_ankle_pitch", 30)):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = np.deg2rad(deg)
    mujoco.mj_kinematics(m, d)
    foot = d.xmat[m.body("l_foot").id].reshape(3, 3)
    np.testing.assert_allclose(foot, np.eye(3), atol=1e-9)
    assert _sole_bottom_z(m, d, "l_sole") > 0.01  # lifted clear (15.2 mm with these links)
    # positive hip pitch swings the thigh forward (+Y)
    knee = d.xpos[m.body("l_shank").id]
    assert knee[1] > d.xpos[m.body("l_thigh").id][1]


def test_positive_hip_roll_sways_pelvis_right():
    m = mg.load_model()
    d = mujoco.MjData(m)
    for name in ("r_hip_roll", "l_hip_roll"):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = np.deg2rad(10)
    mujoco.mj_kinematics(m, d)
    # with the pelvis fixed, the feet move to −X: the pelvis is right (+X) of the feet
    assert d.xpos[m.body("r_foot").id][0] < 0.02228 - 0.01


def test_load_model_refuses_bad_input(tmp_path):
    with pytest.raises(ValueError, match="friction"):
        mg.load_model(friction=0.0)
    with pytest.raises(ValueError, match="restitution"):
        mg.load_model(restitution=1.0)
    with pytest.raises(ValueError, match="not found"):
        mg.load_model(xml_path=str(tmp_path / "missing.xml"))
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint/><geom size='.1'/></body></worldbody></mujoco>")
    with pytest.raises(ValueError, match="actuators"):
        mg.load_model(xml_path=str(bad))
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody>")
    with pytest.raises(ValueError, match="cannot load"):
        mg.load_model(xml_path=str(broken))


def test_model_found_when_installed_from_a_wheel(tmp_path):
    """A non-editable install carries the MJCF and the calibration."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(
        pip + ["wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels), root],
        check=True,
        capture_output=True,
    )
    (whl,) = wheels.glob("mjx_gait-*.whl")
    subprocess.run(
        pip + ["install", "--no-deps", "--no-index", "--target", str(site), str(whl)],
        check=True,
        capture_output=True,
    )
    code = (
        "import mjx_gait as mg, mjx_gait.model as mm; "
        "m = mg.load_model(0.2, 0.3); print(mm.default_xml_path()); print(m.nu)"
    )
    env = dict(os.environ, PYTHONPATH=str(site))
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    path, nu = out.stdout.split()
    assert path.startswith(str(site)) and nu == "10"


TIMESTEP_TOL = (2.0, 2.0, 0.5)  # Y_d, X_d [mm], R_d [deg] when the timestep is halved


@pytest.mark.slow
def test_timestep_converged_on_reference_designs():
    """Halving the 1 ms timestep barely moves the outputs (benchmarks/timestep_study.py)."""
    from conftest import STAND_SWAY, WALKER, blend

    designs = [mg.PRESETS[k] for k in ("paper-initial", "paper-sa483", "paper-ro738")]
    designs += [STAND_SWAY, blend(WALKER, 0.5), WALKER]
    for design in designs:
        runs = []
        for dt in (0.001, 0.0005):
            m = mg.load_model(timestep_s=dt)
            runs.append(mg.simulate_reference(design, model=m))
        a, b = runs
        assert a.n_s == b.n_s
        assert abs(a.y_d - b.y_d) < TIMESTEP_TOL[0]
        assert abs(a.x_d - b.x_d) < TIMESTEP_TOL[1]
        assert abs(a.r_d - b.r_d) < TIMESTEP_TOL[2]
