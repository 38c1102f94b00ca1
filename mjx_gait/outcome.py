"""What a rollout returns and the rules that decide it, for every engine (docs/model.md).

JAX-free: the MJX rollout (``rollout``), the C reference (``reference``) and the C engine
(``engine_c``) all take the outputs, their units, the output step and the fall rules from
here, so importing the C side imports no JAX.

Fall rules (they define N_s, the number of completed 0.02 s steps): a run fails at the
first output step whose end state has a non-finite position or velocity, a pelvis
(hip-centre) height below ``FALL_HEIGHT_M``, or a torso tilt (angle between the torso's up
axis and the world's z) beyond ``FALL_TILT_DEG``.  The state is then frozen at the last
good step, so the outputs are those of the moment before the fall.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from mjx_gait.gait import DURATION_S, array_namespace

OUTPUT_DT_S = 0.02  #: the paper's output step [s]
N_OUTPUT_STEPS = int(round(DURATION_S / OUTPUT_DT_S))  #: 240 (4.8 s)
FALL_HEIGHT_M = 0.12  #: pelvis below 120 mm (standing: 215.9 mm) = fallen
FALL_TILT_DEG = 50.0  #: torso tilted more than 50° from vertical = fallen
COS_FALL_TILT = math.cos(math.radians(FALL_TILT_DEG))  #: ``up_z`` below this = fallen

OUTPUTS = ("y_d", "x_d", "r_d", "z_h")  #: the continuous outputs, in this order everywhere
UNITS = {"y_d": "mm", "x_d": "mm", "r_d": "deg", "z_h": "mm"}  #: unit of each output
LABELS = {"y_d": "Y_d", "x_d": "X_d", "r_d": "R_d", "z_h": "Z_h"}  #: the paper's symbols


class Outcome(NamedTuple):
    """Outputs of a rollout (docs/model.md).  Leaves are shaped like the batch: JAX arrays
    from the MJX evaluator, numpy arrays from the C engine and the reference.

    Fields:
      y_d: forward displacement of the hip centre [mm] (+Y, the walking distance).
      x_d: sideways displacement of the hip centre [mm] (+X, the robot's right).
      r_d: change of heading [deg], positive = turned left (counter-clockwise from above).
      z_h: hip height above the floor at the end [mm].
      n_s: completed 0.02 s steps before a fall (240 = success), int32.
      com: centre-of-mass trajectory [mm], (..., 240, 3), or None if not requested.
    """

    y_d: Any
    x_d: Any
    r_d: Any
    z_h: Any
    n_s: Any
    com: Any = None


def up_z(quat):
    """z component of a body's up (+Z) axis, R[2, 2], for quaternions (..., 4) (w, x, y, z):
    the cosine of its tilt from the world's z."""
    x, y = quat[..., 1], quat[..., 2]
    return 1 - 2 * (x * x + y * y)


def heading(quat, atan2=None):
    """Heading [rad] of a body with orientation ``quat`` (..., 4) (w, x, y, z): the angle of
    its forward (+Y) axis projected on the floor, counter-clockwise from +Y.

    ``atan2``: the arctangent to use (default: the array namespace's, ``jnp.arctan2`` for
    JAX input); the C engines pass libm's, element by element, so that their values stay
    those of ``math.atan2``."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    fwd_x = 2 * (x * y - w * z)  # first two entries of R[:, 1]
    fwd_y = 1 - 2 * (x * x + z * z)
    if atan2 is None:
        atan2 = array_namespace(quat).arctan2
    return atan2(-fwd_x, fwd_y)


def heading_increment(yaw, yaw_prev):
    """The change of heading [rad] from ``yaw_prev`` to ``yaw``, wrapped into [−π, π): the
    turn of one 0.02 s output step (R_d sums them)."""
    return (yaw - yaw_prev + math.pi) % (2 * math.pi) - math.pi


def standing(qpos, qvel):
    """Whether states (..., nq), (..., nv) pass the fall rules (module docstring): finite
    positions and velocities, pelvis height ≥ ``FALL_HEIGHT_M`` and ``up_z`` of the free
    joint's quaternion ≥ ``COS_FALL_TILT``.  A bool array over the leading axes (numpy
    for numpy input, JAX for JAX input); a non-finite state is never standing."""
    xp = array_namespace(qpos)
    finite = xp.all(xp.isfinite(qpos), axis=-1) & xp.all(xp.isfinite(qvel), axis=-1)
    upright = (qpos[..., 2] >= FALL_HEIGHT_M) & (up_z(qpos[..., 3:7]) >= COS_FALL_TILT)
    return finite & upright
