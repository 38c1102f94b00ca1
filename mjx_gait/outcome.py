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

from typing import Any, NamedTuple

from mjx_gait.gait import DURATION_S

OUTPUT_DT_S = 0.02  #: the paper's output step [s]
N_OUTPUT_STEPS = int(round(DURATION_S / OUTPUT_DT_S))  #: 240 (4.8 s)
FALL_HEIGHT_M = 0.12  #: pelvis below 120 mm (standing: 215.9 mm) = fallen
FALL_TILT_DEG = 50.0  #: torso tilted more than 50° from vertical = fallen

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
