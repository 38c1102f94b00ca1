"""Measure the floor back in the engine: drop tests (restitution) and slide tests
(friction), in C MuJoCo and in MJX, on the robot's own floor settings.

Used by ``python -m mjx_gait.calibrate`` and by the physics tests; useful to
check any edited MJCF.
"""

from __future__ import annotations

import math

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_gait import floor as floor_lib
from mjx_gait._mjx import mjx
from mjx_gait.data import default_xml_path
from mjx_gait.model import FLOOR_GEOM, RobotInfo, floor_pairs
from mjx_gait.params import FRICTION, RESTITUTION
from mjx_gait.rollout import cast_floats, put_model

DROP_DURATION_S = 0.35  #: long enough for the first rebound apex at e ≤ 0.8 from 50 mm
SETTLE_DURATION_S = 0.5  #: time to come to rest on the floor
GRAVITY = 9.81  #: [m/s²], MuJoCo's default |g|


def _robot(robot):
    if robot is None:
        robot = mujoco.MjModel.from_xml_path(default_xml_path())
    return robot


DROP_TEST_TEMPLATE = """
<mujoco model="drop_test">
  <option timestep="{timestep}" integrator="Euler" cone="{cone}" solver="Newton"
          iterations="{iterations}" ls_iterations="{ls_iterations}" tolerance="{tolerance}"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" contype="0" conaffinity="0"/>
    <body name="box" pos="0 0 {z0}">
      <freejoint/>
      <geom name="box" type="box" size="{hx} {hy} {hz}" mass="{mass}" contype="0"
            conaffinity="0"/>
    </body>
  </worldbody>
  <contact>
    <pair geom1="floor" geom2="box" condim="{condim}"
          friction="{friction} {friction} {rest_friction}" solref="{solref0} {solref1}"
          solreffriction="{solreffriction}" solimp="{solimp}"/>
  </contact>
</mujoco>
"""


def drop_test_xml(
    restitution: float,
    friction: float = 0.1,
    height_m: float = floor_lib.DROP_HEIGHT_M,
    robot=None,
    solref_override=None,
    mass_kg: float = floor_lib.DROP_BOX_MASS_KG,
) -> str:
    """MJCF of the drop/slide-test box over the robot's floor.

    The solver options and the floor contact (first floor pair: condim,
    solimp, solreffriction, torsional/rolling friction) are copied from
    ``robot`` (an ``MjModel`` of the biped; the bundled one if None), so the
    test floor is the robot's floor.
    """
    robot = _robot(robot)
    ip = floor_pairs(robot)[0]
    ref = solref_override if solref_override is not None else floor_lib.solref(restitution)
    hx, hy, hz = floor_lib.DROP_BOX_HALF_M
    fmt = lambda v: " ".join(f"{x:.17g}" for x in np.ravel(v))  # noqa: E731
    return DROP_TEST_TEMPLATE.format(
        timestep=robot.opt.timestep,
        cone="elliptic" if robot.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC else "pyramidal",
        iterations=robot.opt.iterations,
        ls_iterations=robot.opt.ls_iterations,
        tolerance=robot.opt.tolerance,
        condim=int(robot.pair_dim[ip]),
        friction=friction,
        rest_friction=fmt(robot.pair_friction[ip, 2:]),
        solref0=float(ref[0]),
        solref1=float(ref[1]),
        solreffriction=fmt(robot.pair_solreffriction[ip]),
        solimp=fmt(robot.pair_solimp[ip]),
        z0=height_m + hz,
        hx=hx,
        hy=hy,
        hz=hz,
        mass=mass_kg,
    )


# ----------------------------------------------------------------- C MuJoCo


def _bottom_trace_c(xml: str, duration_s: float, z0_override: float | None = None) -> np.ndarray:
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    if z0_override is not None:
        d.qpos[2] = z0_override
    n = int(round(duration_s / m.opt.timestep))
    hz = floor_lib.DROP_BOX_HALF_M[2]
    z = np.empty(n)
    for i in range(n):
        mujoco.mj_step(m, d)
        z[i] = d.qpos[2] - hz
    return z


def measure_restitution_c(
    restitution: float | None = None,
    solref=None,
    height_m: float = floor_lib.DROP_HEIGHT_M,
    robot: mujoco.MjModel | None = None,
) -> float:
    """Restitution measured by the drop test in C MuJoCo.

    Give either the requested ``restitution`` (through the calibrated map) or a
    raw direct ``solref`` pair (−k, −b).
    """
    xml = drop_test_xml(
        restitution if restitution is not None else 0.5,
        height_m=height_m,
        robot=_robot(robot),
        solref_override=solref,
    )
    hz = floor_lib.DROP_BOX_HALF_M[2]
    rest = _bottom_trace_c(xml, SETTLE_DURATION_S, z0_override=hz)[-1]
    z = _bottom_trace_c(xml, DROP_DURATION_S)
    return floor_lib.restitution_from_trace(z, rest, height_m)


def slide_c(friction: float, push_ratio: float, restitution: float = 0.1, robot=None):
    """Push the test box sideways with ``push_ratio``·μ m g for 1 s after it settles.

    Returns:
      (final speed [m/s], mean acceleration over the last 0.5 s [m/s²],
      expected sliding acceleration (F − μ m g)/m [m/s²]).
    """
    xml = drop_test_xml(restitution, friction=friction, height_m=0.0, robot=_robot(robot))
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    n_settle = int(round(0.3 / m.opt.timestep))
    n_push = int(round(1.0 / m.opt.timestep))
    for _ in range(n_settle):
        mujoco.mj_step(m, d)
    mass = floor_lib.DROP_BOX_MASS_KG
    force = push_ratio * friction * mass * GRAVITY
    d.xfrc_applied[1, 0] = force
    v = np.empty(n_push)
    for i in range(n_push):
        mujoco.mj_step(m, d)
        v[i] = d.qvel[0]
    acc = (v[-1] - v[n_push // 2 - 1]) / (0.5)
    return float(v[-1]), float(acc), (force - friction * mass * GRAVITY) / mass


# ---------------------------------------------------------------------- MJX


def _mjx_box(restitution0: float, friction: float, height_m: float, dtype, robot):
    """The drop-test box as (MjModel, MJX model, the ``RobotInfo`` that the floor
    parameters' ``apply`` takes: the box's one floor pair and the floor geom)."""
    xml = drop_test_xml(restitution0, friction=friction, height_m=height_m, robot=robot)
    m = mujoco.MjModel.from_xml_string(xml)
    mx = put_model(m, dtype)
    info = RobotInfo(
        floor_pairs=floor_pairs(m), pelvis_body=-1, actuator_qposadr=np.zeros(0, int),
        n_substeps=1, timestep_s=float(m.opt.timestep), floor_geom=m.geom(FLOOR_GEOM).id,
    )  # fmt: skip
    return m, mx, info


def measure_restitution_mjx(
    restitutions, height_m: float = floor_lib.DROP_HEIGHT_M, dtype=jnp.float32, robot=None
) -> np.ndarray:
    """Restitution measured by the drop test in MJX, one drop per requested e (vmapped).

    The floor's solref is set from each traced e by ``params.RESTITUTION.apply``, the
    evaluator's own setter.
    """
    robot = _robot(robot)
    m, mx, info = _mjx_box(0.5, 0.1, height_m, dtype, robot)
    hz = floor_lib.DROP_BOX_HALF_M[2]
    n_drop = int(round(DROP_DURATION_S / m.opt.timestep))
    n_settle = int(round(SETTLE_DURATION_S / m.opt.timestep))

    def trace(e, z0, n):
        mxe = RESTITUTION.apply(mx, info, e)
        d = cast_floats(mjx.make_data(mxe, impl="jax"), dtype)
        d = d.replace(qpos=d.qpos.at[2].set(z0))

        def step(d, _):
            d = cast_floats(mjx.step(mxe, d), dtype)
            return d, d.qpos[2] - hz

        return jax.lax.scan(step, d, None, length=n)[1]

    e = jnp.asarray(np.asarray(restitutions, float), dtype)
    k = len(e)
    # the settling runs (from resting height) and the drops in one program: one scan
    # length for both, each read at its own
    z0 = jnp.concatenate([jnp.full(k, hz, dtype), jnp.full(k, height_m + hz, dtype)])
    both = jax.jit(jax.vmap(lambda e, z0: trace(e, z0, max(n_settle, n_drop))))
    traces = np.asarray(both(jnp.concatenate([e, e]), z0), float)
    rest, z = traces[:k, n_settle - 1], traces[k:, :n_drop]
    return np.array(
        [floor_lib.restitution_from_trace(z[i], rest[i], height_m) for i in range(len(e))]
    )


def slide_mjx(frictions, push_ratios, restitution: float = 0.1, dtype=jnp.float32, robot=None):
    """MJX version of ``slide_c``, vmapped over (friction, push_ratio) pairs; the friction
    set by ``params.FRICTION.apply``, the evaluator's own setter.

    Returns:
      (final speeds, accelerations, expected accelerations), arrays like the inputs.
    """
    robot = _robot(robot)
    m, mx, info = _mjx_box(restitution, 0.1, 0.0, dtype, robot)
    n_settle = int(round(0.3 / m.opt.timestep))
    n_push = int(round(1.0 / m.opt.timestep))
    mass = floor_lib.DROP_BOX_MASS_KG

    def run(mu, ratio):
        mxf = FRICTION.apply(mx, info, mu)
        d = cast_floats(mjx.make_data(mxf, impl="jax"), dtype)

        def step(d, _):
            d = cast_floats(mjx.step(mxf, d), dtype)
            return d, d.qvel[0]

        d, _ = jax.lax.scan(step, d, None, length=n_settle)
        force = ratio * mu * mass * GRAVITY
        d = d.replace(xfrc_applied=d.xfrc_applied.at[1, 0].set(force))
        _, v = jax.lax.scan(step, d, None, length=n_push)
        return v

    mu = jnp.asarray(np.asarray(frictions, float), dtype)
    ratio = jnp.asarray(np.asarray(push_ratios, float), dtype)
    v = np.asarray(jax.jit(jax.vmap(run))(mu, ratio), float)
    acc = (v[:, -1] - v[:, n_push // 2 - 1]) / 0.5
    mu_np, r_np = np.asarray(frictions, float), np.asarray(push_ratios, float)
    expected = (r_np * mu_np * mass * GRAVITY - mu_np * mass * GRAVITY) / mass
    return v[:, -1], acc, expected


# ----------------------------------------------------------------- calibration

TARGETS = (0.02, 0.04, 0.06, 0.08, 0.1, 0.125, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.6, 0.7, 0.8)


def calibrate(targets=TARGETS, robot: mujoco.MjModel | None = None, iters: int = 40) -> dict:
    """The restitution → damping table (docs/model.md): for each target e, bisect
    ln b of the direct solref (−k, −b) until the C MuJoCo drop test of
    ``drop_test_xml`` on ``robot``'s floor (the bundled robot if None) measures e back.
    ``python -m mjx_gait.calibrate`` writes it to ``xml/restitution_calibration.json``."""
    k = floor_lib.FLOOR_STIFFNESS
    damping = []
    for e in targets:
        lo, hi = math.log(1.0), math.log(5000.0)  # e(b) decreases with b
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            if measure_restitution_c(solref=(-k, -math.exp(mid)), robot=robot) > e:
                lo = mid
            else:
                hi = mid
        damping.append(math.exp(0.5 * (lo + hi)))
    return {
        "description": (
            "Floor contact damping b [1/s] (direct solref = (-k, -b)) that gives restitution e "
            "in the drop test of mjx_gait.floorcheck.drop_test_xml; regenerate with "
            "python -m mjx_gait.calibrate"
        ),
        "stiffness": k,
        "drop_height_m": floor_lib.DROP_HEIGHT_M,
        "timestep_s": float(_robot(robot).opt.timestep),
        "mujoco_version": mujoco.__version__,
        "restitution": list(targets),
        "damping": [round(b, 6) for b in damping],
    }
