"""Gait functions and the paper's gait-to-servo schedule (docs/model.md).

A *design* is a (4, 5) array in degrees: rows GF_1..GF_4, columns
(a, b, c, d, e) of Eq. 1.  Every function takes a batch of designs, shape
(..., 4, 5), and is jittable and vmappable.  ``key_poses`` runs on numpy arrays
in numpy (no JAX imported: ``mjx_gait.export`` writes key frames without JAX) and
on JAX arrays or tracers in ``jax.numpy``; the other functions use ``jax.numpy``,
imported when first called.

Servo order (the actuator order of ``xml/biped.xml``)::

    0 r_hip_roll   1 r_hip_pitch   2 r_knee   3 r_ankle_pitch   4 r_ankle_roll
    5 l_hip_roll   6 l_hip_pitch   7 l_knee   8 l_ankle_pitch   9 l_ankle_roll

Sign conventions (docs/model.md): positive hip roll sways the pelvis toward the
robot's right (+X) with the feet on the floor, and ankle roll = −hip roll keeps
the soles parallel to the floor; positive hip pitch swings the thigh forward,
positive knee bends the knee, positive ankle pitch lifts the toes, so hip 30° /
knee 60° / ankle 30° lifts the foot with the sole level.
"""

from __future__ import annotations

import sys

import numpy as np

CYCLE_S = 1.2  #: one gait cycle [s] (Eq. 2: ω = 2π / 1.2 s)
OMEGA = 2.0 * np.pi / CYCLE_S  #: [rad/s]
CONTROL_DT_S = 0.3  #: control points every quarter cycle [s]
DURATION_S = 4.8  #: whole run [s] (3 cycles + 1.2 s standing)
N_CONTROL_POINTS = int(round(DURATION_S / CONTROL_DT_S)) + 1  #: t_k = 0.3 k, k = 0..16
RESOLUTION_DEG = 0.1  #: servo command resolution [deg]
LIFT_DEG = (30.0, 60.0, 30.0)  #: hip pitch, knee, ankle pitch of a lifted leg (Eqs. 4–9)
START_LIFT_K = 1  #: t = 0.3 s: left leg lifted (Eqs. 7–9)
STOP_LIFT_K = 11  #: t = 3.3 s: right leg lifted (Eqs. 4–6)
LAST_WALK_K = 11  #: θ = 0 for t > 3.3 s (Eq. 3)

SERVOS = (
    "r_hip_roll",
    "r_hip_pitch",
    "r_knee",
    "r_ankle_pitch",
    "r_ankle_roll",
    "l_hip_roll",
    "l_hip_pitch",
    "l_knee",
    "l_ankle_pitch",
    "l_ankle_roll",
)

# Basis values at t_k = 0.3 k, indexed by q = k mod 4 (quarter cycle):
# cos(ωt), sin(ωt), cos(2ωt); sin(2ωt) = sin(πk) = 0 exactly, so e_i drops out.
_COS1 = np.array([1.0, 0.0, -1.0, 0.0])
_SIN1 = np.array([0.0, 1.0, 0.0, -1.0])
_COS2 = np.array([1.0, -1.0, 1.0, -1.0])

PAPER_INITIAL = np.array(  # Tab. 2
    [
        [0.0, 0.0, 10.0, 0.0, 0.0],
        [4.6, 24.0, -10.2, -0.6, -0.2],
        [24.2, -3.5, -16.9, -17.6, -0.9],
        [-9.4, -3.0, 7.5, 11.4, 0.9],
    ]
)
PAPER_SA483 = np.array(  # Tab. 4
    [
        [0.9, 0.0, 7.4, 0.0, 0.0],
        [2.1, 3.3, -14.1, -0.7, -0.3],
        [4.9, -2.2, -0.5, -9.8, -1.2],
        [-0.4, -1.2, 10.8, 6.3, 0.1],
    ]
)
PAPER_RO738 = np.array(  # Tab. 7
    [
        [2.2, 0.0, 1.0, 0.0, 0.0],
        [3.8, 4.4, -11.4, -0.6, 0.1],
        [1.8, -5.2, -19.5, -24.8, -0.2],
        [-7.9, -3.1, 0.3, 0.2, 1.0],
    ]
)

# The deterministic optimum of ``python -m mjx_gait.sa`` (seed 0, defaults) on the
# bundled robot: Y_d 194.7 mm, X_d 16.9 mm, R_d 4.5 deg, N_s 240 at (0.1, 0.1), found at
# iteration 415.  The paper's own designs fall in this model; this one walks.
MJX_SA0 = np.array(
    [
        [3.362637, 0.0, 6.921435, 0.0, 0.0],
        [2.33052, 11.591763, -8.145595, -0.414813, -0.047227],
        [4.387811, -0.471154, -8.185434, -8.514475, -0.473266],
        [-3.58441, -3.438126, 7.092698, 1.764129, 1.202925],
    ]
)

# The robust optimum of ``python -m mjx_gait.robust`` (seed 0, defaults), robust SA from
# MJX_SA0: μ_Yd 232.1 mm (σ 4.8), μ_Xd 7.9 mm (3σ 6.2), μ_Rd 1.3° (3σ 3.0) by FOSM; it stands
# on all 256 Monte Carlo floors of the validation and meets every constraint on 59 % of them.
MJX_RO0 = np.array(
    [
        [0.129934, 0.0, 5.556439, 0.0, 0.0],
        [2.653589, 10.269862, -14.724684, -0.689376, -0.07767],
        [0.435472, -1.690634, -4.492741, -5.768225, -0.374646],
        [-1.685805, -3.800533, 8.094394, 2.324798, 1.243175],
    ]
)

#: Named designs (4, 5) [deg], read-only; ``PRESETS[name][None]`` is a batch of one.
PRESETS: dict[str, np.ndarray] = {
    "paper-initial": PAPER_INITIAL,
    "paper-sa483": PAPER_SA483,
    "paper-ro738": PAPER_RO738,
    "mjx-sa0": MJX_SA0,
    "mjx-ro0": MJX_RO0,
}
for _v in PRESETS.values():
    _v.setflags(write=False)


def _bounds() -> tuple[np.ndarray, np.ndarray]:
    """Eqs. 23–26 around Tab. 2."""
    x = PAPER_INITIAL
    lower = np.where(x > 0, 0.0, 1.5 * x)
    upper = np.where(x > 0, 1.5 * x, 0.0)
    lower[0, 0], upper[0, 0] = -5.0, 5.0  # Eq. 23: a_1
    lower[0, 2], upper[0, 2] = 5.0, 10.0  # Eq. 24: c_1
    rows, cols = zip(*FIXED_ZERO, strict=True)
    lower[rows, cols] = upper[rows, cols] = 0.0  # Eq. 22: b_1 = d_1 = e_1 = 0
    return lower, upper


COEFFS = "abcde"  #: the coefficient letters of a design's columns (Eq. 1)
#: (row, column) of b_1, d_1, e_1: fixed at 0 by Eq. 22 (GF_1 = a_1 + c_1 sin(ωt))
FIXED_ZERO = ((0, 1), (0, 3), (0, 4))


def fixed_zero_error(design, where: str) -> str | None:
    """The message for the first of b_1, d_1, e_1 that is not 0 (Eq. 22), or None.

    ``design`` is one (4, 5) design [deg]; ``where`` names it in the message."""
    for i, j in FIXED_ZERO:
        v = float(design[i, j])
        if abs(v) > 1e-9:
            return (
                f"{where} GF_{i + 1} {COEFFS[j]}_{i + 1} = {v:g} deg must be 0 "
                "(Eq. 22: GF_1 = a_1 + c_1 sin(wt))"
            )
    return None


LOWER, UPPER = _bounds()  #: (4, 5) bounds [deg], Eqs. 23–26
FREE = LOWER < UPPER  #: (4, 5) bool, the 17 free coefficients
for _v in (LOWER, UPPER, FREE):
    _v.setflags(write=False)
assert int(FREE.sum()) == 17


def gait_function(design, t_s):
    """GF_i(t) of Eq. 1 (Eq. 22 for GF_1 through b_1 = d_1 = e_1 = 0), in degrees.

    Args:
      design: (..., 4, 5) coefficients [deg].
      t_s: times [s], any shape T (broadcast against nothing in ``design``).

    Returns:
      (..., T..., 4) values of GF_1..GF_4 [deg].
    """
    import jax.numpy as jnp

    design = jnp.asarray(design)
    wt = OMEGA * jnp.asarray(t_s)[..., None]
    basis = jnp.stack(
        [jnp.ones_like(wt), jnp.cos(wt), jnp.sin(wt), jnp.cos(2 * wt), jnp.sin(2 * wt)], -1
    )  # (T..., 1, 5)
    nb = basis.ndim - 2
    d = design.reshape(design.shape[:-2] + (1,) * nb + design.shape[-2:])
    return (d * basis).sum(-1)


def array_namespace(x):
    """``jax.numpy`` for a JAX array or tracer, else ``numpy`` (JAX is never imported for
    numpy input: it is looked up in ``sys.modules``)."""
    jax = sys.modules.get("jax")
    if jax is not None and isinstance(x, jax.Array):
        import jax.numpy as jnp

        return jnp
    return np


def key_poses(design):
    """Servo commands at the 17 control points t_k = 0.3 k s (Eqs. 3–11).

    Includes the start (0.3 s, Eqs. 7–9) and stop (3.3 s, Eqs. 4–6) leg lifts,
    standing (0) for t ≤ 0 and t > 3.3 s (Eq. 3), the knee clamp (Eqs. 10–11),
    the left leg shifted by +0.6 s, θ_1 on both hip rolls and −θ_1 on both ankle
    rolls, and rounding to the servo's 0.1° resolution.  e_i has no effect
    (sin(2ω·0.3k) = 0).

    The same operations run in numpy for numpy input (or lists) and in
    ``jax.numpy`` for JAX arrays and tracers; in float64 the two agree bit for bit.

    Args:
      design: (..., 4, 5) gait coefficients [deg].

    Returns:
      (..., 17, 10) servo targets [deg] in ``SERVOS`` order (numpy for numpy input).
    """
    xp = array_namespace(design)
    design = xp.asarray(design) if xp is not np else np.asarray(design, dtype=float)
    a, b, c, d = (design[..., j][..., None, :] for j in range(4))  # (..., 1, 4)
    k = np.arange(N_CONTROL_POINTS)

    def at(q):  # GF_1..4 at quarter-cycle indices q (17,) -> (..., 17, 4)
        q = q % 4
        return a + b * _COS1[q][:, None] + c * _SIN1[q][:, None] + d * _COS2[q][:, None]

    right = at(k)  # θ_1..θ_4 at t_k
    left = at(k + 2)  # GF_2..4(t + 0.6 s): θ_5..θ_7 (column 0 unused)
    lift = np.asarray(LIFT_DEG)
    r = xp.where((k == STOP_LIFT_K)[:, None], lift, right[..., 1:])  # Eqs. 4–6
    l_ = xp.where((k == START_LIFT_K)[:, None], lift, left[..., 1:])  # Eqs. 7–9
    walking = (k > 0) & (k <= LAST_WALK_K)  # Eq. 3
    theta1 = xp.where(walking, right[..., 0], 0.0)[..., None]
    r = xp.where(walking[:, None], r, 0.0)
    l_ = xp.where(walking[:, None], l_, 0.0)

    def knee_clamped(leg):  # Eqs. 10–11: knees never bend backwards
        return xp.concatenate([leg[..., :1], xp.maximum(leg[..., 1:2], 0.0), leg[..., 2:]], -1)

    poses = xp.concatenate(
        [theta1, knee_clamped(r), -theta1, theta1, knee_clamped(l_), -theta1], -1
    )
    return xp.round(poses / RESOLUTION_DEG) * RESOLUTION_DEG


def joint_targets(designs, timestep_s: float = 0.001, duration_s: float = DURATION_S, delay_s=None):
    """Actuator targets at every physics step, in radians.

    The servo moves at constant velocity between control points (linear
    interpolation of ``key_poses``).  The target applied during physics step i
    is the command at that step's start time t = i·dt.  Like ``key_poses`` it
    runs in numpy (float64) for numpy input — the C MuJoCo reference uses that —
    and in ``jax.numpy`` for JAX arrays and tracers (the MJX rollout).

    Args:
      designs: (B, 4, 5) (or (4, 5)) gait coefficients [deg].
      timestep_s: physics timestep [s]; the bundled model's is 0.001 s.
      duration_s: length of the run [s].
      delay_s: a command latency [s] (a scalar, traced or not; ``params.LATENCY``): the
        schedule played that much late, t → max(t − delay_s, 0), so the start pose is held
        for t < delay_s and the last delay_s of the schedule (standing) is cut.  None: no
        latency (the same numbers as 0, by the plain, untraced code).

    Returns:
      (B, n_physics_steps, 10) targets [rad] (or (n_physics_steps, 10)).
    """
    xp = array_namespace(designs)
    n = int(round(duration_s / timestep_s))
    poses = xp.deg2rad(key_poses(designs))  # (..., 17, 10)
    u = np.arange(n) * (timestep_s / CONTROL_DT_S)  # position in control intervals
    up = np  # the namespace of u: numpy unless the delay is traced
    if delay_s is not None:  # at delay 0 the same numbers as without
        up = array_namespace(delay_s)
        xp = up if xp is np else xp
        u = up.maximum(u - delay_s / CONTROL_DT_S, 0.0)
    k0 = up.clip(up.floor(u).astype(np.int32), 0, N_CONTROL_POINTS - 2)
    frac = xp.asarray((u - k0)[:, None]).astype(poses.dtype)
    p0 = xp.take(poses, k0, axis=-2)
    p1 = xp.take(poses, k0 + 1, axis=-2)
    return p0 + frac * (p1 - p0)


def in_bounds(design) -> np.ndarray:
    """True where a design lies inside Eqs. 23–26 (fixed entries exactly 0)."""
    x = np.asarray(design, dtype=float)
    return np.all((x >= LOWER) & (x <= UPPER), axis=(-2, -1))
