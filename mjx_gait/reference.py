"""The same rollout in C MuJoCo: cross-check and performance baseline.

``simulate_reference`` runs exactly what the MJX rollout runs — same MJCF,
same floor parameters, same ``joint_targets`` at every physics step, same
substeps, same fall rules — with ``mujoco.mj_step`` in float64.
"""

from __future__ import annotations

import math

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import mujoco
import numpy as np

from mjx_gait import floor as floor_lib
from mjx_gait import outcome  # the fall rules and heading of every engine
from mjx_gait.gait import joint_targets
from mjx_gait.model import load_model, robot_info, set_floor
from mjx_gait.outcome import N_OUTPUT_STEPS, OUTPUT_DT_S, Outcome


def _heading(quat: np.ndarray) -> float:
    """``outcome.heading`` of one quaternion with libm's ``math.atan2``."""
    return outcome.heading(quat, atan2=math.atan2)


def simulate_reference(
    design,
    friction: float = 0.1,
    restitution: float = 0.1,
    *,
    model: mujoco.MjModel | None = None,
    ctrl: np.ndarray | None = None,
    trajectory: bool = False,
    n_output_steps: int = N_OUTPUT_STEPS,
    on_step=None,
) -> Outcome:
    """Simulate one design on one floor in C MuJoCo.

    Args:
      design: (4, 5) gait coefficients [deg] (ignored when ``ctrl`` is given).
      friction, restitution: floor parameters (Eqs. 12–13).
      model: an already loaded model (``load_model``); its floor is set from
        ``friction`` and ``restitution``.
      ctrl: (n_physics_steps, 10) actuator targets [rad] to play instead of
        the design's schedule (e.g. a key-frame file replayed).
      trajectory: also return the centre-of-mass trajectory [mm], (240, 3).
      n_output_steps: 0.02 s steps to simulate.
      on_step: ``on_step(n, model, data)`` is called at the start (n = 0) and after
        every completed 0.02 s step (n = 1..N_s), e.g. to render a frame
        (``mjx_gait.video``); it must not change ``data``'s state.

    Returns:
      ``Outcome`` of numpy scalars (float64).
    """
    floor_lib.check_floor(friction, restitution)
    if model is None:
        m = load_model(friction, restitution)
    else:
        m = model
        set_floor(m, friction, restitution)
    info = robot_info(m)
    n_sub = info.n_substeps
    if ctrl is None:
        duration = n_output_steps * OUTPUT_DT_S
        ctrl = joint_targets(np.asarray(design, float), info.timestep_s, duration)  # float64
    ctrl = np.asarray(ctrl, dtype=float)
    if ctrl.shape != (n_output_steps * n_sub, m.nu):
        raise ValueError(f"ctrl must be ({n_output_steps * n_sub}, {m.nu}), got {ctrl.shape}")
    d = mujoco.MjData(m)
    start = d.qpos[:3].copy()
    yaw_prev = _heading(d.qpos[3:7])
    yaw_acc = 0.0
    n_s = 0
    good = (d.qpos.copy(), d.qvel.copy())
    com = np.zeros((n_output_steps, 3)) if trajectory else None
    # MuJoCo warns and resets the state on a bad qacc, qpos or qvel; a reset clears the
    # earlier counts but not its own, so every one of the three is checked
    bad = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                            mujoco.mjtWarning.mjWARN_BADQVEL)]  # fmt: skip
    if on_step is not None:
        on_step(0, m, d)
    for j in range(n_output_steps):
        for i in range(n_sub):
            d.ctrl[:] = ctrl[j * n_sub + i]
            mujoco.mj_step(m, d)
        q = d.qpos
        warned = any(d.warning[w].number for w in bad)
        if warned or not outcome.standing(q, d.qvel):
            d.qpos[:], d.qvel[:] = good
            if trajectory:
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                com[j:] = d.subtree_com[info.pelvis_body] * 1000.0
            break
        n_s += 1
        good = (q.copy(), d.qvel.copy())
        yaw = _heading(q[3:7])
        yaw_acc += outcome.heading_increment(yaw, yaw_prev)
        yaw_prev = yaw
        if trajectory:
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            com[j] = d.subtree_com[info.pelvis_body] * 1000.0
        if on_step is not None:
            on_step(n_s, m, d)
    end = d.qpos[:3]
    return Outcome(
        y_d=np.float64((end[1] - start[1]) * 1000.0),
        x_d=np.float64((end[0] - start[0]) * 1000.0),
        r_d=np.float64(math.degrees(yaw_acc)),
        z_h=np.float64(end[2] * 1000.0),
        n_s=np.int32(n_s),
        com=com,
    )
