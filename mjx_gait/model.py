"""The bundled robot: where its MJCF lives, its names, and the floor it stands on.

``load_model`` is the one boundary to the MJCF file; ids are looked up once
here (MuJoCo Playground habit) and carried in a small ``RobotInfo``.
"""

from __future__ import annotations

import os
from typing import NamedTuple

from mjx_gait import _gl  # noqa: F401  (before mujoco: it picks the GL backend)

# isort: split
import mujoco
import numpy as np

from mjx_gait import floor as floor_lib
from mjx_gait.data import data_dir, default_xml_path  # noqa: F401  (re-exported)
from mjx_gait.gait import SERVOS

#: Name of the floor geom whose contact parameters carry friction and restitution.
FLOOR_GEOM = "floor"
#: Body whose origin is the robot's centre: midpoint of the hip-roll axes (docs/model.md).
PELVIS_BODY = "pelvis"
#: Geoms allowed to touch the floor.
CONTACT_GEOMS = ("r_sole", "l_sole", "torso")
#: Standing hip height above the soles [mm] (paper Tab. 3).
STANDING_HIP_HEIGHT_MM = 215.9
#: Total mass of the bundled robot [kg], the sum of the masses in xml/biped.xml.
TOTAL_MASS_KG = 1.662


class RobotInfo(NamedTuple):
    """Static ids of the parts the rollout reads (looked up once)."""

    floor_pairs: np.ndarray  # contact pairs whose friction/solref carry the floor
    pelvis_body: int
    actuator_qposadr: np.ndarray  # (10,) qpos address of each servo's joint
    n_substeps: int  # physics steps per 0.02 s output step
    timestep_s: float


def floor_pairs(m: mujoco.MjModel) -> np.ndarray:
    """Indices of the contact pairs that involve the floor geom."""
    fid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    return np.flatnonzero((m.pair_geom1 == fid) | (m.pair_geom2 == fid))


def set_floor(m: mujoco.MjModel, friction: float, restitution: float) -> None:
    """Write friction and restitution into the floor's contact pairs (and geom), in place."""
    floor_lib.check_floor(friction, restitution)
    pairs = floor_pairs(m)
    m.pair_friction[pairs, :2] = friction
    m.pair_solref[pairs] = np.asarray(floor_lib.solref(float(restitution)))
    m.geom_friction[m.geom(FLOOR_GEOM).id, 0] = friction


def _check_robot(m: mujoco.MjModel, path: str) -> None:
    names = [m.actuator(i).name for i in range(m.nu)]
    if tuple(names) != SERVOS:
        raise ValueError(
            f"{path}: actuators must be {', '.join(SERVOS)} in this order; found {names or 'none'}"
        )
    for name in SERVOS:
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) < 0:
            raise ValueError(f"{path}: missing joint {name!r}")
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM) < 0:
        raise ValueError(f"{path}: missing floor geom {FLOOR_GEOM!r}")
    pelvis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PELVIS_BODY)
    if pelvis < 0:
        raise ValueError(f"{path}: missing body {PELVIS_BODY!r}")
    if m.njnt == 0 or m.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or m.jnt_bodyid[0] != pelvis:
        raise ValueError(f"{path}: the first joint must be a free joint of {PELVIS_BODY!r}")
    if floor_pairs(m).size == 0:
        raise ValueError(f"{path}: no contact <pair> with the {FLOOR_GEOM!r} geom")


def load_model(
    friction: float = 0.1,
    restitution: float = 0.1,
    xml_path: str | None = None,
    timestep_s: float | None = None,
) -> mujoco.MjModel:
    """The robot as a ``mujoco.MjModel`` standing on a floor with the given properties.

    Args:
      friction: floor sliding friction coefficient μ_1 (> 0), Eq. 12.
      restitution: floor restitution coefficient μ_2, in (0, 1) within the
        calibrated range (``floor.RESTITUTION_RANGE``), realized by a contact
        damping calibrated in the engine (docs/model.md).
      xml_path: another MJCF with the same joints, actuators and floor geom.
      timestep_s: override the physics timestep [s] (for the timestep study).

    Returns:
      The model; the floor contact pairs' ``friction[0:2]`` is ``friction`` and
      their ``solref`` is the direct (−stiffness, −damping) pair for ``restitution``.
    """
    floor_lib.check_floor(friction, restitution)
    path = xml_path or default_xml_path()
    if not os.path.isfile(path):
        raise ValueError(f"model file not found: {path}")
    try:
        m = mujoco.MjModel.from_xml_path(path)
    except Exception as exc:  # mujoco raises ValueError with a multi-line message
        text = " ".join(str(exc).split()) or type(exc).__name__  # one line
        raise ValueError(f"{path}: cannot load MJCF: {text[:300]}") from None
    _check_robot(m, path)
    if timestep_s is not None:
        m.opt.timestep = timestep_s
    set_floor(m, friction, restitution)
    return m


def robot_info(m: mujoco.MjModel, output_dt_s: float = 0.02) -> RobotInfo:
    """Look up the ids the rollout needs, once."""
    n_sub = int(round(output_dt_s / m.opt.timestep))
    if abs(n_sub * m.opt.timestep - output_dt_s) > 1e-9:
        raise ValueError(f"timestep {m.opt.timestep} s must divide the {output_dt_s} s output step")
    qadr = np.array([m.jnt_qposadr[m.actuator_trnid[i, 0]] for i in range(m.nu)])
    return RobotInfo(
        floor_pairs=floor_pairs(m),
        pelvis_body=m.body(PELVIS_BODY).id,
        actuator_qposadr=qadr,
        n_substeps=n_sub,
        timestep_s=float(m.opt.timestep),
    )
