"""The uncertain model parameters, each one definition for both engines (docs/api.md).

A ``Parameter`` is one entry of the vector ``u`` (the "env") that every rollout takes.  It
carries both setters: ``apply`` writes the value into an MJX model (traced, for
``jax.jacfwd``), ``set_model`` into a C ``mujoco.MjModel`` copy (in place, float64).  The
MJX evaluator (``rollout.make_rollout``) calls ``apply``, the C engine
(``engine_c.CEvaluator``) ``set_model``, and ``model.set_floor`` the floor's own
``set_model``s, so a parameter defined here behaves the same in both engines.

JAX-free: ``jax.numpy`` is imported inside the MJX setters, when they are traced.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import mujoco
import numpy as np

from mjx_gait import floor as floor_lib
from mjx_gait.model import PELVIS_BODY, set_friction, set_restitution


class Parameter(NamedTuple):
    """An uncertain model parameter: one entry of the env vector ``u`` (docs/api.md,
    "Uncertain parameters"; docs/robust.md).

    Fields:
      name: identifier (used in results and error messages).
      unit: unit of the value, for tables ("1" = dimensionless).
      nominal: the paper's / the model's nominal value.
      apply: ``apply(mx, info, value) -> mx``: the MJX model with the value set
        (``value`` is a traced scalar; use ``mx.replace``; ``info`` is the
        ``model.RobotInfo`` of the MJX model, whose ``floor_pairs`` index its pairs).
      check: ``check(values) -> None``, raising ``ValueError`` with a one-line
        message for values the model cannot take (numpy array of any shape).
      set_model: ``set_model(m, value) -> None``: the same change written in place
        into ``m``, a C ``mujoco.MjModel`` copy (``value`` a Python float); None for a
        parameter of the MJX engine only (``engine="c"`` then refuses it in one line).

    Both setters must make the same model: tests/test_engine_c.py checks the package's
    own against each other.  Add your own by writing both and passing
    ``params=FLOOR + (mine,)`` to ``make_evaluator``; FOSM, finite differences and
    Monte Carlo work unchanged.

      control: ``control(c, value) -> Controls``: for a parameter that acts on the servo
        targets instead of the model (a centring offset, a latency): the ``Controls`` ``c``
        with the value added.  One function for both engines (numpy for C, traced
        ``jax.numpy`` for MJX: write it with operators only).  Such a parameter's ``apply``
        and ``set_model`` leave the model unchanged (``model_unchanged``, ``c_unchanged``).

    Further optional fields may be appended later; pass the fields after ``check`` by
    keyword so that such additions keep your definitions valid.
    """

    name: str
    unit: str
    nominal: float
    apply: Callable
    check: Callable | None = None
    set_model: Callable | None = None
    control: Callable | None = None


class Controls(NamedTuple):
    """The control-side errors of one rollout, the sum of its control parameters' values:
    the servo schedule played ``delay_s`` [s] late and ``offset_rad`` (n_servos,) [rad] added
    to every target: target_j(t) = schedule_j(t − delay_s) + offset_j, the start pose held
    for t < delay_s (``gait.joint_targets``; docs/real-robot.md)."""

    delay_s: object
    offset_rad: object


def no_controls(n_servos: int) -> Controls:
    """``Controls`` of the error-free robot (numpy zeros; adding a traced value makes
    them traced)."""
    return Controls(0.0, np.zeros(n_servos))


def controls_of(params, env, n_servos: int):
    """The ``Controls`` of one env row (numpy or traced), or None when no parameter in
    ``params`` is control-side (the schedule is then the plain ``gait.joint_targets``)."""
    if not has_controls(params):
        return None
    c = no_controls(n_servos)
    for i, p in enumerate(params):
        if p.control is not None:
            c = p.control(c, env[i])
    return c


def has_controls(params) -> bool:
    """True when any of ``params`` acts on the servo targets."""
    return any(p.control is not None for p in params)


def model_unchanged(mx, info, value):
    """``Parameter.apply`` of a control-side parameter: the MJX model as it is."""
    return mx


def c_unchanged(m: mujoco.MjModel, value: float) -> None:
    """``Parameter.set_model`` of a control-side parameter: the C model as it is."""


_OWN: dict[tuple, Parameter] = {}  # the package's own parameters, by (name, nominal)


def _own(p: Parameter) -> Parameter:
    """Register ``p`` as one of the package's own parameters (``is_own``) and return the one
    registered under its name and nominal (the same code: factories return one object)."""
    return _OWN.setdefault((p.name, p.nominal), p)


def is_own(p: Parameter) -> bool:
    """True for a parameter this module defines (its code is the package's: the evaluator
    may store its programs on disk under the parameter's name, ``evaluator._key_for_storing``)."""
    return any(q is p for q in _OWN.values())


def check_positive(name: str) -> Callable:
    """A ``Parameter.check`` for values that must be finite and > 0."""

    def check(v):
        v = np.asarray(v, dtype=float)
        bad = ~np.isfinite(v) | (v <= 0)
        if np.any(bad):
            raise ValueError(f"{name} must be finite and > 0, got {v[bad].ravel()[0]:g}")

    return check


def _apply_friction(mx, info, friction):
    """``model.set_friction`` on an MJX model: the floor pairs and the floor geom."""
    import jax.numpy as jnp

    f = jnp.asarray(friction, mx.pair_friction.dtype)
    pairs = np.asarray(info.floor_pairs)
    return mx.replace(
        pair_friction=mx.pair_friction.at[pairs, :2].set(f),
        geom_friction=mx.geom_friction.at[info.floor_geom, 0].set(f.astype(mx.geom_friction.dtype)),
    )


def _apply_restitution(mx, info, restitution):
    """``model.set_restitution`` on an MJX model: the floor pairs' direct solref."""
    import jax.numpy as jnp

    dtype = mx.pair_solref.dtype
    ref = floor_lib.solref(jnp.asarray(restitution, dtype)).astype(dtype)
    return mx.replace(pair_solref=mx.pair_solref.at[np.asarray(info.floor_pairs)].set(ref))


def _check_restitution(v):
    floor_lib.check_floor(1.0, v)


FRICTION = _own(
    Parameter("friction", "1", 0.1, _apply_friction, check_positive("friction"), set_friction)
)
"""μ_1: sliding friction coefficient of the floor contacts (docs/model.md, Eq. 12)."""

RESTITUTION = _own(
    Parameter("restitution", "1", 0.1, _apply_restitution, _check_restitution, set_restitution)
)
"""μ_2: coefficient of restitution of the floor, through the calibrated damping (Eq. 13)."""

FLOOR = (FRICTION, RESTITUTION)
"""The paper's uncertain parameters U = (μ_1, μ_2), the default of every evaluator."""


def _apply_servo_gain(mx, info, s):
    """Every servo's kp scaled by ``s`` (position actuator: gain kp, bias −kp·q)."""
    import jax.numpy as jnp

    s = jnp.asarray(s, mx.actuator_gainprm.dtype)
    return mx.replace(
        actuator_gainprm=mx.actuator_gainprm.at[:, 0].multiply(s),
        actuator_biasprm=mx.actuator_biasprm.at[:, 1].multiply(s),
    )


def _set_servo_gain(m: mujoco.MjModel, s: float) -> None:
    """``_apply_servo_gain`` on a C model, in place."""
    m.actuator_gainprm[:, 0] *= s
    m.actuator_biasprm[:, 1] *= s


SERVO_GAIN = _own(
    Parameter("servo_gain", "1", 1.0, _apply_servo_gain, check_positive("servo_gain"),
              _set_servo_gain)
)  # fmt: skip
"""Example of a further parameter: a factor on every servo's stiffness kp (1 = nominal)."""


def torso_mass(m: mujoco.MjModel) -> Parameter:
    """Example of a further parameter: the mass [kg] of the pelvis body (torso, head
    and arms; nominal from ``m``; its inertia tensor is kept)."""
    body = m.body(PELVIS_BODY).id

    def apply(mx, info, v):
        import jax.numpy as jnp

        return mx.replace(body_mass=mx.body_mass.at[body].set(jnp.asarray(v, mx.body_mass.dtype)))

    def set_model(mc: mujoco.MjModel, v: float) -> None:
        mc.body_mass[body] = v

    nominal = float(m.body_mass[body])
    return Parameter("torso_mass", "kg", nominal, apply, check_positive("torso mass"), set_model)


# ------------------------------------------------------------------ the error model's factors
# One Parameter per column of an error model's model-side factors (mjx_gait.errormodel,
# docs/real-robot.md): each a factor on the nominal value (1 = the error-free robot).


def _servo_index(servo) -> int:
    from mjx_gait.gait import SERVOS

    if isinstance(servo, str):
        if servo not in SERVOS:
            raise ValueError(f"unknown servo {servo!r}: one of {', '.join(SERVOS)}")
        return SERVOS.index(servo)
    i = int(servo)
    if not 0 <= i < len(SERVOS):
        raise ValueError(f"servo index must be in 0..{len(SERVOS) - 1}, got {i}")
    return i


def servo_stiffness(servo) -> Parameter:
    """A factor on one servo's stiffness kp (its position actuator's gain kp and bias −kp·q;
    ``servo`` a name of ``gait.SERVOS`` or its index, the actuator of that index)."""
    from mjx_gait.gait import SERVOS

    i = _servo_index(servo)

    def apply(mx, info, s):
        import jax.numpy as jnp

        s = jnp.asarray(s, mx.actuator_gainprm.dtype)
        return mx.replace(
            actuator_gainprm=mx.actuator_gainprm.at[i, 0].multiply(s),
            actuator_biasprm=mx.actuator_biasprm.at[i, 1].multiply(s),
        )

    def set_model(m: mujoco.MjModel, s: float) -> None:
        m.actuator_gainprm[i, 0] *= s
        m.actuator_biasprm[i, 1] *= s

    name = f"stiffness[{SERVOS[i]}]"
    return _own(Parameter(name, "1", 1.0, apply, check_positive(name), set_model=set_model))


def servo_torque(servo) -> Parameter:
    """A factor on one servo's torque limit (its actuator's ``forcerange``, both ends)."""
    from mjx_gait.gait import SERVOS

    i = _servo_index(servo)

    def apply(mx, info, s):
        import jax.numpy as jnp

        s = jnp.asarray(s, mx.actuator_forcerange.dtype)
        return mx.replace(actuator_forcerange=mx.actuator_forcerange.at[i].multiply(s))

    def set_model(m: mujoco.MjModel, s: float) -> None:
        m.actuator_forcerange[i] *= s

    name = f"torque[{SERVOS[i]}]"
    return _own(Parameter(name, "1", 1.0, apply, check_positive(name), set_model=set_model))


def torso_mass_factor(m: mujoco.MjModel) -> Parameter:
    """A factor on the torso's (pelvis body's) mass and, with it, its inertia tensor (a
    uniformly heavier torso: same shape, same centre of mass)."""
    body = m.body(PELVIS_BODY).id

    def apply(mx, info, s):
        import jax.numpy as jnp

        s = jnp.asarray(s, mx.body_mass.dtype)
        return mx.replace(
            body_mass=mx.body_mass.at[body].multiply(s),
            body_inertia=mx.body_inertia.at[body].multiply(s.astype(mx.body_inertia.dtype)),
        )

    def set_model(mc: mujoco.MjModel, s: float) -> None:
        mc.body_mass[body] *= s
        mc.body_inertia[body] *= s

    # registered per body index (the model's fingerprint is in the program key)
    new = Parameter("torso_mass", "1", 1.0, apply, check_positive("torso_mass"),
                    set_model=set_model)  # fmt: skip
    return _OWN.setdefault(("torso_mass", 1.0, body), new)


def check_finite(name: str) -> Callable:
    """A ``Parameter.check`` for values that must be finite."""

    def check(v):
        v = np.asarray(v, dtype=float)
        bad = ~np.isfinite(v)
        if np.any(bad):
            raise ValueError(f"{name} must be finite, got {v[bad].ravel()[0]:g}")

    return check


def servo_offset(servo) -> Parameter:
    """One servo's centring offset [deg], added to every target of that servo (its zero as
    mounted and trimmed); nominal 0.  Control-side: the model is unchanged."""
    from mjx_gait.gait import SERVOS

    i = _servo_index(servo)
    one = np.zeros(len(SERVOS))
    one[i] = np.pi / 180.0  # rad per deg, at servo i only

    def control(c: Controls, deg) -> Controls:
        return c._replace(offset_rad=c.offset_rad + one * deg)

    name = f"offset[{SERVOS[i]}]"
    return _own(Parameter(name, "deg", 0.0, model_unchanged, check_finite(name),
                          set_model=c_unchanged, control=control))  # fmt: skip


def _check_latency(v):
    v = np.asarray(v, dtype=float)
    bad = ~np.isfinite(v) | (v < 0) | (v > 1000.0)
    if np.any(bad):
        raise ValueError(f"latency must be in 0..1000 ms, got {v[bad].ravel()[0]:g}")


def _latency_control(c: Controls, ms) -> Controls:
    return c._replace(delay_s=c.delay_s + ms * 1e-3)


LATENCY = _own(Parameter("latency", "ms", 0.0, model_unchanged, _check_latency,
                         set_model=c_unchanged, control=_latency_control))  # fmt: skip
"""The command latency [ms]: the whole servo schedule played late by this much, the start
pose held until then; nominal 0.  Control-side: the model is unchanged."""
