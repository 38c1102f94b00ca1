"""One 4.8 s walk of one design on one floor, in MJX (docs/model.md).

``make_rollout`` returns a pure function ``rollout(design, env) -> Outcome``
that the evaluator vmaps, shards and (later) differentiates with
``jax.jacfwd``.  The floor's friction and restitution enter the MJX model as
traced values (the floor contact pairs' ``pair_friction`` and ``pair_solref``, set by
the ``apply`` of ``params.FRICTION`` and ``params.RESTITUTION``; further
``params.Parameter``s work the same way).

The fall rules, heading and output step are those of ``mjx_gait.outcome``
(``standing``, ``heading``, ``heading_increment``), shared with the C engines: the state is
frozen at the last good step, so the outputs are those of the moment before the fall and
NaN never leaves the rollout.

Contacts that only a fall can make (docs/model.md): a floor pair whose other geom is
fixed to the pelvis and stays at least ``FALL_ONLY_CLEARANCE_M`` above the floor in
every state the fall rules pass (the bundled robot's torso box: ≥ 78.5 mm) is left out
of the MJX model (``fall_only_pairs``, ``mjx_model``), so the contact solver does not
carry its rows in every physics step.  C MuJoCo (``reference.simulate_reference``)
and the model as loaded keep it.  A torso that touches the floor inside a 0.02 s step
either leaves that step in a failing state (the fall is noticed at that step, in both
engines, and the state is frozen before it) or it would have to sink by the
clearance and rise by it again within 0.02 s: a torso point moving at ≥ 100 ×
clearance per second (≥ 3 m/s; ≥ 7.8 m/s for the bundled torso).
"""

from __future__ import annotations

import dataclasses

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_gait._mjx import implicit_solver_tangents, mjx
from mjx_gait.gait import joint_targets
from mjx_gait.model import (
    FLOOR_GEOM,
    RobotInfo,
    fall_only_mode,
    floor_pairs,
    min_floor_clearance_m,
)
from mjx_gait.outcome import (  # noqa: F401  (Outcome, the constants and rules re-exported)
    FALL_HEIGHT_M,
    FALL_TILT_DEG,
    N_OUTPUT_STEPS,
    OUTPUT_DT_S,
    Outcome,
    heading,
    heading_increment,
    standing,
    up_z,
)
from mjx_gait.params import (  # noqa: F401  (re-exported: the parameters live in params)
    FLOOR,
    FRICTION,
    RESTITUTION,
    SERVO_GAIN,
    Parameter,
    controls_of,
    torso_mass,
)

SOLVER_TANGENTS = ("implicit", "unrolled")  #: ``make_rollout(solver_tangents=)``
#: Distance [m] from the floor that a geom must keep in every state the fall rules pass
#: (beyond its pair's margin) for its floor pair to be fall-only (``fall_only_pairs``).
FALL_ONLY_CLEARANCE_M = 0.03


def put_model(m: mujoco.MjModel, dtype=jnp.float32, drop_pairs=()) -> mjx.Model:
    """``mjx.put_model`` with the JAX backend (autodiff) and floats cast to ``dtype``.

    ``drop_pairs``: indices of contact pairs of ``m`` to leave out of the MJX model
    (every ``pair_*`` array loses those rows; the other pairs keep their order), the
    same MJX model as one put from a copy of ``m`` without those ``<pair>``s."""
    mx = mjx.put_model(m, impl="jax", device=_local_device())
    drop = np.unique(np.asarray(drop_pairs, dtype=int))
    if drop.size:
        if drop[0] < 0 or drop[-1] >= m.npair:
            raise ValueError(f"drop_pairs must be pair indices in 0..{m.npair - 1}, got {drop}")
        keep = np.setdiff1d(np.arange(m.npair), drop)
        rows = {
            f.name: getattr(mx, f.name)[keep]
            for f in dataclasses.fields(mx)
            if f.name.startswith("pair_")
        }
        mx = mx.replace(npair=int(keep.size), name_pairadr=mx.name_pairadr[keep], **rows)
    return cast_floats(mx, dtype)


def fall_only_pairs(m: mujoco.MjModel) -> np.ndarray:
    """Indices of the floor pairs that cannot touch while the fall rules pass.

    A floor pair is fall-only when its other geom is welded to the pelvis and
    ``model.min_floor_clearance_m`` (pelvis ≥ ``FALL_HEIGHT_M``, tilt ≤ ``FALL_TILT_DEG``,
    any heading and joint angles) minus the pair's margin is at least
    ``FALL_ONLY_CLEARANCE_M``.  Geoms on the legs, or of other types than
    ``model.LOWEST_POINT_TYPES``, never are.  The bundled robot: the floor–torso pair."""
    fid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    out = []
    for ip in floor_pairs(m):
        other = int(m.pair_geom2[ip] if m.pair_geom1[ip] == fid else m.pair_geom1[ip])
        clearance = min_floor_clearance_m(m, other, FALL_HEIGHT_M, FALL_TILT_DEG)
        if clearance - float(m.pair_margin[ip]) >= FALL_ONLY_CLEARANCE_M:
            out.append(int(ip))
    return np.array(out, dtype=int)


def mjx_model(m: mujoco.MjModel, info: RobotInfo, dtype=jnp.float32):
    """The MJX model a rollout of ``m`` runs, and ``info`` for it: ``(mx, info)``.

    Without the ``fall_only_pairs`` unless the model says "keep"
    (``model.fall_only_mode``; ``load_model(fall_only_pairs="keep")``).  The returned
    info's ``floor_pairs`` are indices of ``mx``'s pairs, which is what every
    ``Parameter.apply`` receives."""
    drop = fall_only_pairs(m) if fall_only_mode(m) == "drop" else np.zeros(0, int)
    mx = put_model(m, dtype, drop_pairs=drop)
    keep = np.setdiff1d(np.arange(m.npair), drop)
    return mx, info._replace(floor_pairs=np.flatnonzero(np.isin(keep, info.floor_pairs)))


def _local_device():
    """None (JAX's default device) in one process; this process's first device under
    ``jax.distributed``, where the default would be another process's device."""
    return None if jax.process_count() == 1 else jax.local_devices()[0]


def cast_floats(tree, dtype):
    """Every floating-point array leaf of ``tree`` as ``dtype`` (MJX model or data)."""

    def f(x):
        if isinstance(x, jax.Array | np.ndarray) and jnp.issubdtype(x.dtype, jnp.floating):
            return jnp.asarray(x, dtype)
        return x

    return jax.tree_util.tree_map(f, tree)


def _batched_like(tree, ref):
    """``tree`` unchanged, bit for bit, but batched wherever ``ref`` is (under
    ``jax.vmap``).  A scan whose initial carry is unbatched makes ``vmap`` trace
    its body again for each carry leaf that turns batched (a fixpoint, nested
    through MJX's solver loops); starting batched, the body is batched once."""
    on = (ref.reshape(-1)[0] == ref.reshape(-1)[0]) | True  # always True, batched like ref
    return jax.tree_util.tree_map(lambda x: jnp.where(on, x, x), tree)


def make_rollout(
    m: mujoco.MjModel,
    info: RobotInfo,
    dtype=jnp.float32,
    trajectory: bool = False,
    n_output_steps: int = N_OUTPUT_STEPS,
    params: tuple = FLOOR,
    solver_tangents: str = "implicit",
):
    """Build ``rollout(design, env) -> Outcome`` for one design and one floor.

    Args:
      m: the robot model (``load_model``); its floor values are replaced by ``env``.
        MJX runs it without its fall-only floor pairs unless it says "keep"
        (``mjx_model``); ``Parameter.apply`` gets the info of that MJX model.
      info: ``robot_info(m)``.
      dtype: float type of the simulation.
      trajectory: also return the centre-of-mass trajectory (a separate compile).
      n_output_steps: 0.02 s steps to simulate (240 = the paper's 4.8 s; fewer
        for tests about logic).
      params: the uncertain parameters that ``env`` holds, in order
        (default ``FLOOR`` = (friction, restitution)).
      solver_tangents: how forward-mode derivatives (``jax.jacfwd``) pass MJX's
        constraint solver at each physics step: ``"implicit"`` (default) from the
        implicit function theorem at the solver's solution (``_mjx.implicit_solve``),
        ``"unrolled"`` through every Newton and line-search iteration, as MJX does.
        Values are the same either way; the two derivatives agree to the solver's
        residual.

    Returns:
      A pure, jittable function of ``design`` (4, 5) [deg] and ``env``
      (len(params),), by default (friction, restitution).  Its attribute ``targets``
      (same arguments) gives the servo targets [rad] (n_physics_steps, nu) it runs: the
      schedule of ``gait.joint_targets`` with the control-side parameters (offset,
      latency; ``params.Parameter.control``) applied.
    """
    params = tuple(params)
    if solver_tangents not in SOLVER_TANGENTS:
        raise ValueError(
            f"solver_tangents must be one of {SOLVER_TANGENTS}, got {solver_tangents!r}"
        )
    implicit = solver_tangents == "implicit"
    mx0, info = mjx_model(m, info, dtype)
    d0 = cast_floats(mjx.make_data(mx0, impl="jax", device=_local_device()), dtype)
    n_sub = info.n_substeps
    duration = n_output_steps * OUTPUT_DT_S
    pelvis = info.pelvis_body

    def targets(design, env):
        """The servo targets [rad] (n_physics_steps, nu) of one rollout: ``joint_targets``
        with the control-side parameters of ``env`` (``params.controls_of``)."""
        design = jnp.asarray(design, dtype)
        env = jnp.asarray(env, dtype)
        c = controls_of(params, env, mx0.nu)  # None: no parameter acts on the targets
        if c is None:
            ctrl = joint_targets(design, info.timestep_s, duration)
        else:
            ctrl = joint_targets(design, info.timestep_s, duration, c.delay_s) + c.offset_rad
        return ctrl.astype(dtype)

    def rollout(design, env) -> Outcome:
        design = jnp.asarray(design, dtype)
        env = jnp.asarray(env, dtype)
        mx = mx0
        for i, p in enumerate(params):
            mx = p.apply(mx, info, env[i])
        ctrl = targets(design, env)
        ctrl = ctrl.reshape(n_output_steps, n_sub, -1)

        def substep(d, u):
            # the cast keeps a float32 rollout float32 when jax_enable_x64 is on
            return cast_floats(mjx.step(mx, d.replace(ctrl=u)), dtype), None

        def output_step(carry, u_block):
            d, alive, n_s, yaw_prev, yaw_acc = carry
            d_new, _ = jax.lax.scan(substep, d, u_block)
            ok = standing(d_new.qpos, d_new.qvel) & alive
            d = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), d_new, d)
            yaw = heading(d.qpos[3:7])
            dyaw = heading_increment(yaw, yaw_prev)
            carry = (d, ok, n_s + ok.astype(jnp.int32), yaw, yaw_acc + dyaw)
            com = None
            if trajectory:  # kinematics of the new state (after mjx.step xpos lags by a substep)
                com = mjx.com_pos(mx, mjx.kinematics(mx, d)).subtree_com[pelvis] * 1000.0
            return carry, com

        start = d0.qpos[:3]
        yaw0 = heading(d0.qpos[3:7])
        carry0 = (d0, jnp.array(True), jnp.array(0, jnp.int32), yaw0, jnp.zeros((), dtype))
        carry0 = _batched_like(carry0, design)
        with implicit_solver_tangents(implicit):  # swaps the solver while this is traced
            (d, _, n_s, _, yaw_acc), com = jax.lax.scan(output_step, carry0, ctrl)
        end = d.qpos[:3]
        return Outcome(
            y_d=(end[1] - start[1]) * 1000.0,
            x_d=(end[0] - start[0]) * 1000.0,
            r_d=jnp.rad2deg(yaw_acc),
            z_h=end[2] * 1000.0,
            n_s=n_s,
            com=com,
        )

    rollout.targets = targets  # for tests and studies: what the rollout feeds the servos
    return rollout
