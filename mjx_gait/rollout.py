"""One 4.8 s walk of one design on one floor, in MJX (docs/model.md).

``make_rollout`` returns a pure function ``rollout(design, env) -> Outcome``
that the evaluator vmaps, shards and (later) differentiates with
``jax.jacfwd``.  The floor's friction and restitution enter the MJX model as
traced values (the floor contact pairs' ``pair_friction`` and ``pair_solref``, set by
the ``FRICTION`` and ``RESTITUTION`` parameters; further ``Parameter``s work the same way).

Fall rules (they define N_s, the number of completed 0.02 s steps):
a run fails at the first output step whose end state has a non-finite
position or velocity, a pelvis (hip-centre) height below ``FALL_HEIGHT_M``,
or a torso tilt (angle between the torso's up axis and the world's z) beyond
``FALL_TILT_DEG``.  The state is then frozen at the last good step, so the
outputs are those of the moment before the fall and NaN never leaves the
rollout.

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
import math
from collections.abc import Callable
from typing import NamedTuple

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_gait import floor as floor_lib
from mjx_gait._mjx import implicit_solver_tangents, mjx
from mjx_gait.gait import joint_targets
from mjx_gait.model import (
    FLOOR_GEOM,
    RobotInfo,
    fall_only_mode,
    floor_pairs,
    min_floor_clearance_m,
)
from mjx_gait.outcome import (  # noqa: F401  (Outcome and the constants re-exported)
    FALL_HEIGHT_M,
    FALL_TILT_DEG,
    N_OUTPUT_STEPS,
    OUTPUT_DT_S,
    Outcome,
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


def _set_friction(mx, floor_pairs, friction):
    f = jnp.asarray(friction, mx.pair_friction.dtype)
    return mx.replace(pair_friction=mx.pair_friction.at[np.asarray(floor_pairs), :2].set(f))


def _set_restitution(mx, floor_pairs, restitution):
    dtype = mx.pair_solref.dtype
    ref = floor_lib.solref(jnp.asarray(restitution, dtype)).astype(dtype)
    return mx.replace(pair_solref=mx.pair_solref.at[np.asarray(floor_pairs)].set(ref))


class Parameter(NamedTuple):
    """An uncertain model parameter: one entry of the vector ``u`` (the "env") that
    every rollout takes and that ``jax.jacfwd`` differentiates (docs/model.md, docs/robust.md).

    Fields:
      name: identifier (used in results and error messages).
      unit: unit of the value, for tables ("1" = dimensionless).
      nominal: the paper's / the model's nominal value.
      apply: ``apply(mx, info, value) -> mx``: the MJX model with the value set
        (``value`` is a traced scalar; use ``mx.replace``).
      check: ``check(values) -> None``, raising ``ValueError`` with a one-line
        message for values the model cannot take (numpy array of any shape).

    Add your own (torso mass, a servo gain, ...) by writing an ``apply`` and
    passing ``params=FLOOR + (mine,)`` to ``make_evaluator``; FOSM, finite
    differences and Monte Carlo work unchanged (docs/robust.md "Uncertain parameters beyond the floor").
    """

    name: str
    unit: str
    nominal: float
    apply: Callable
    check: Callable | None = None


def _check_positive(name):
    def check(v):
        v = np.asarray(v, dtype=float)
        bad = ~np.isfinite(v) | (v <= 0)
        if np.any(bad):
            raise ValueError(f"{name} must be finite and > 0, got {v[bad].ravel()[0]:g}")

    return check


def _check_restitution(v):
    floor_lib.check_floor(1.0, v)


FRICTION = Parameter(
    "friction", "1", 0.1, lambda mx, info, v: _set_friction(mx, info.floor_pairs, v),
    _check_positive("friction"),
)  # fmt: skip
"""μ_1: sliding friction coefficient of the floor contacts (docs/model.md)."""

RESTITUTION = Parameter(
    "restitution", "1", 0.1, lambda mx, info, v: _set_restitution(mx, info.floor_pairs, v),
    _check_restitution,
)  # fmt: skip
"""μ_2: coefficient of restitution of the floor, through the calibrated damping."""

FLOOR = (FRICTION, RESTITUTION)
"""The paper's uncertain parameters U = (μ_1, μ_2), the default of every evaluator."""


def _scale_servo_gain(mx, info, s):
    """Every servo's kp scaled by ``s`` (position actuator: gain kp, bias −kp·q)."""
    dtype = mx.actuator_gainprm.dtype
    s = jnp.asarray(s, dtype)
    return mx.replace(
        actuator_gainprm=mx.actuator_gainprm.at[:, 0].multiply(s),
        actuator_biasprm=mx.actuator_biasprm.at[:, 1].multiply(s),
    )


SERVO_GAIN = Parameter("servo_gain", "1", 1.0, _scale_servo_gain, _check_positive("servo_gain"))
"""Example of a further parameter: a factor on every servo's stiffness kp (1 = nominal)."""


def torso_mass(m: mujoco.MjModel) -> Parameter:
    """Example of a further parameter: the mass [kg] of the pelvis body (torso, head
    and arms; nominal from ``m``; its inertia tensor is kept)."""
    body = m.body("pelvis").id

    def apply(mx, info, v):
        return mx.replace(body_mass=mx.body_mass.at[body].set(jnp.asarray(v, mx.body_mass.dtype)))

    nominal = float(m.body_mass[body])
    return Parameter("torso_mass", "kg", nominal, apply, _check_positive("torso mass"))


def _batched_like(tree, ref):
    """``tree`` unchanged, bit for bit, but batched wherever ``ref`` is (under
    ``jax.vmap``).  A scan whose initial carry is unbatched makes ``vmap`` trace
    its body again for each carry leaf that turns batched (a fixpoint, nested
    through MJX's solver loops); starting batched, the body is batched once."""
    on = (ref.reshape(-1)[0] == ref.reshape(-1)[0]) | True  # always True, batched like ref
    return jax.tree_util.tree_map(lambda x: jnp.where(on, x, x), tree)


def heading(quat):
    """Heading [rad] of a body with orientation ``quat`` (w, x, y, z): the angle of
    its forward (+Y) axis projected on the floor, counter-clockwise from +Y."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    fwd_x = 2 * (x * y - w * z)  # first two entries of R[:, 1]
    fwd_y = 1 - 2 * (x * x + z * z)
    return jnp.arctan2(-fwd_x, fwd_y)


def up_z(quat):
    """z component of a body's up (+Z) axis, R[2, 2]: cos of its tilt."""
    x, y = quat[..., 1], quat[..., 2]
    return 1 - 2 * (x * x + y * y)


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
      (len(params),), by default (friction, restitution).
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
    cos_tilt = math.cos(math.radians(FALL_TILT_DEG))
    pelvis = info.pelvis_body

    def rollout(design, env) -> Outcome:
        design = jnp.asarray(design, dtype)
        env = jnp.asarray(env, dtype)
        mx = mx0
        for i, p in enumerate(params):
            mx = p.apply(mx, info, env[i])
        ctrl = joint_targets(design, info.timestep_s, duration).astype(dtype)
        ctrl = ctrl.reshape(n_output_steps, n_sub, -1)

        def substep(d, u):
            # the cast keeps a float32 rollout float32 when jax_enable_x64 is on
            return cast_floats(mjx.step(mx, d.replace(ctrl=u)), dtype), None

        def output_step(carry, u_block):
            d, alive, n_s, yaw_prev, yaw_acc = carry
            d_new, _ = jax.lax.scan(substep, d, u_block)
            finite = jnp.all(jnp.isfinite(d_new.qpos)) & jnp.all(jnp.isfinite(d_new.qvel))
            q = d_new.qpos
            ok = finite & (q[2] >= FALL_HEIGHT_M) & (up_z(q[3:7]) >= cos_tilt)
            ok = ok & alive
            d = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), d_new, d)
            yaw = heading(d.qpos[3:7])
            dyaw = jnp.mod(yaw - yaw_prev + jnp.pi, 2 * jnp.pi) - jnp.pi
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

    return rollout
