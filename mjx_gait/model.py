"""The bundled robot: where its MJCF lives, its names, and the floor it stands on.

``load_model`` is the one boundary to the MJCF file; ids are looked up once
here (MuJoCo Playground habit) and carried in a small ``RobotInfo``.

The geometry behind "fall-only" contact pairs is here too: ``min_floor_clearance_m``
bounds how close a geom fixed to the pelvis can come to the floor while the pelvis
is at least some height up and tilted at most some angle (``rollout.fall_only_pairs``
applies it with the fall rules; docs/model.md, "Contacts that only a fall can make").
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
from mjx_gait.outcome import OUTPUT_DT_S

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
#: Name of the MJCF custom text (``<custom><text name=... data="keep"/></custom>``) that
#: says what the MJX rollout does with fall-only floor pairs (``fall_only_mode``).
FALL_ONLY_TEXT = "mjx_gait_fall_only_pairs"
#: Its values: "drop" (the default: MJX runs without them) or "keep" (MJX runs every pair).
FALL_ONLY_MODES = ("drop", "keep")


class RobotInfo(NamedTuple):
    """Static ids of the parts the rollout reads (looked up once)."""

    floor_pairs: np.ndarray  # contact pairs whose friction/solref carry the floor
    pelvis_body: int
    actuator_qposadr: np.ndarray  # (10,) qpos address of each servo's joint
    n_substeps: int  # physics steps per 0.02 s output step
    timestep_s: float
    floor_geom: int = -1  # the floor geom (its friction carries the floor's too)


def floor_pairs(m: mujoco.MjModel) -> np.ndarray:
    """Indices of the contact pairs that involve the floor geom."""
    fid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    return np.flatnonzero((m.pair_geom1 == fid) | (m.pair_geom2 == fid))


def set_friction(m: mujoco.MjModel, friction: float) -> None:
    """Friction μ_1 (Eq. 12) into the floor's contact pairs (both tangential directions)
    and the floor geom, in place: ``params.FRICTION.set_model``."""
    m.pair_friction[floor_pairs(m), :2] = friction
    m.geom_friction[m.geom(FLOOR_GEOM).id, 0] = friction


def set_restitution(m: mujoco.MjModel, restitution: float) -> None:
    """Restitution μ_2 (Eq. 13) into the floor's contact pairs as the calibrated direct
    solref (``floor.solref``), in place: ``params.RESTITUTION.set_model``."""
    m.pair_solref[floor_pairs(m)] = np.asarray(floor_lib.solref(float(restitution)))


def set_floor(m: mujoco.MjModel, friction: float, restitution: float) -> None:
    """Check friction and restitution, then write both into the floor's contact pairs (and
    geom), in place: the setters of ``params.FRICTION`` and ``params.RESTITUTION``."""
    floor_lib.check_floor(friction, restitution)
    set_friction(m, friction)
    set_restitution(m, restitution)


def fall_only_mode(m: mujoco.MjModel) -> str:
    """What the MJX rollout does with the model's fall-only floor pairs: "drop" (default)
    or "keep", from the custom text ``FALL_ONLY_TEXT`` if the model has one
    (``load_model(fall_only_pairs=...)`` writes it).  C MuJoCo always runs every pair."""
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXT, FALL_ONLY_TEXT)
    if i < 0:
        return FALL_ONLY_MODES[0]
    adr, size = int(m.text_adr[i]), int(m.text_size[i])
    mode = bytes(m.text_data[adr : adr + size]).rstrip(b"\0").decode(errors="replace")
    if mode not in FALL_ONLY_MODES:
        raise ValueError(f"custom text {FALL_ONLY_TEXT!r} must be 'drop' or 'keep', got {mode!r}")
    return mode


def pelvis_frame_pose(m: mujoco.MjModel, geom: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Pose of ``geom`` in the pelvis body's frame: (position (3,) [m], rotation (3, 3),
    geom axes as columns), or None if the geom is not welded to the pelvis (it sits on
    a body that a joint below the pelvis moves)."""
    pelvis = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PELVIS_BODY)
    if pelvis < 0 or m.body_weldid[m.geom_bodyid[geom]] != pelvis:
        return None
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # at qpos0; the geom is rigid in the pelvis frame anyway
    rp = d.xmat[pelvis].reshape(3, 3)
    pos = rp.T @ (d.geom_xpos[geom] - d.xpos[pelvis])
    return pos, rp.T @ d.geom_xmat[geom].reshape(3, 3)


#: Geom types whose lowest point ``lowest_point_m`` knows in closed form.
LOWEST_POINT_TYPES = tuple(
    int(t)
    for t in (
        mujoco.mjtGeom.mjGEOM_BOX,
        mujoco.mjtGeom.mjGEOM_SPHERE,
        mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    )
)


def lowest_point_m(m: mujoco.MjModel, geom: int, up) -> np.ndarray:
    """Height [m] of the lowest point of ``geom`` (welded to the pelvis) relative to the
    pelvis origin, for each world-up direction ``up`` (..., 3) written in the pelvis frame
    (a unit vector; its z is the cosine of the torso tilt, ``outcome.up_z``).

    Exact for boxes, spheres, capsules, cylinders and ellipsoids (``LOWEST_POINT_TYPES``):
    the centre's height minus the geom's support depth along ``up``."""
    pose = pelvis_frame_pose(m, geom)
    if pose is None:
        raise ValueError(f"geom {m.geom(geom).name!r} is not welded to the {PELVIS_BODY!r} body")
    pos, rot = pose
    up = np.asarray(up, dtype=float)
    u = up @ rot  # ``up`` in the geom's frame
    s = m.geom_size[geom]
    t = int(m.geom_type[geom])
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        depth = np.abs(u) @ s
    elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
        depth = np.full(u.shape[:-1], s[0])
    elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        depth = s[0] + s[1] * np.abs(u[..., 2])
    elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        depth = s[1] * np.abs(u[..., 2]) + s[0] * np.hypot(u[..., 0], u[..., 1])
    elif t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        depth = np.sqrt(np.sum((u * s) ** 2, axis=-1))
    else:
        name = mujoco.mjtGeom(t).name
        raise ValueError(f"geom {m.geom(geom).name!r}: no lowest point for type {name}")
    return up @ pos - depth


def tilt_grid(max_tilt_deg: float, n_tilt: int = 101, n_dir: int = 720) -> np.ndarray:
    """World-up directions in a body frame for tilts 0..``max_tilt_deg`` (``n_tilt``
    values) towards ``n_dir`` directions: (n_tilt, n_dir, 3) unit vectors.  Heading (a
    turn about the world's z) does not move the world's up in the body frame."""
    th = np.deg2rad(np.linspace(0.0, max_tilt_deg, n_tilt))[:, None]
    ph = np.linspace(0.0, 2 * np.pi, n_dir, endpoint=False)[None, :]
    return np.stack(np.broadcast_arrays(np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph),
                                        np.cos(th)), axis=-1)  # fmt: skip


def min_floor_clearance_m(
    m: mujoco.MjModel,
    geom: int,
    min_pelvis_height_m: float,
    max_tilt_deg: float,
    n_tilt: int = 101,
    n_dir: int = 720,
) -> float:
    """A lower bound [m] on the distance between ``geom`` and the floor plane over every
    pose with the pelvis origin at least ``min_pelvis_height_m`` above z = 0, its up axis
    at most ``max_tilt_deg`` from the world's z, any heading and any joint angles.

    It is the minimum of ``lowest_point_m`` over ``tilt_grid`` minus the grid's error
    bound (the lowest point moves by at most r·|Δup|, r = the geom's farthest point from
    the pelvis origin, and every direction of the cap lies within half a tilt step plus
    half a direction step of the grid), minus the floor's height.  ``-inf`` (no bound)
    when the geom is not welded to the pelvis, is of another type than
    ``LOWEST_POINT_TYPES``, or the floor geom is not a horizontal plane facing up."""
    fid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    pose = pelvis_frame_pose(m, geom)
    if fid < 0 or pose is None or int(m.geom_type[geom]) not in LOWEST_POINT_TYPES:
        return -np.inf
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    floor_normal = d.geom_xmat[fid].reshape(3, 3)[:, 2]
    if (
        int(m.geom_type[fid]) != mujoco.mjtGeom.mjGEOM_PLANE
        or m.body_weldid[m.geom_bodyid[fid]] != 0
        or not np.allclose(floor_normal, [0.0, 0.0, 1.0], rtol=0.0, atol=1e-12)
    ):
        return -np.inf
    low = float(np.min(lowest_point_m(m, geom, tilt_grid(max_tilt_deg, n_tilt, n_dir))))
    reach = float(np.linalg.norm(pose[0]) + m.geom_rbound[geom])
    step = np.deg2rad(max_tilt_deg) / max(n_tilt - 1, 1) / 2 + np.pi / n_dir
    return min_pelvis_height_m + low - reach * step - float(d.geom_xpos[fid, 2])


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
    fall_only_pairs: str | None = None,
) -> mujoco.MjModel:
    """The robot as a ``mujoco.MjModel`` standing on a floor with the given properties.

    Args:
      friction: floor sliding friction coefficient μ_1 (> 0), Eq. 12.
      restitution: floor restitution coefficient μ_2, in (0, 1) within the
        calibrated range (``floor.RESTITUTION_RANGE``), realized by a contact
        damping calibrated in the engine (docs/model.md).
      xml_path: another MJCF with the same joints, actuators and floor geom.
      timestep_s: override the physics timestep [s] (for the timestep study).
      fall_only_pairs: what the MJX rollout does with the floor pairs that only a fall
        can make touch (``rollout.fall_only_pairs``): "drop" or "keep" them, written
        into the model as the custom text ``FALL_ONLY_TEXT``; None (default): what the
        MJCF says, "drop" if it says nothing.  C MuJoCo runs every pair either way.

    Returns:
      The model; the floor contact pairs' ``friction[0:2]`` is ``friction`` and
      their ``solref`` is the direct (−stiffness, −damping) pair for ``restitution``.
    """
    floor_lib.check_floor(friction, restitution)
    if fall_only_pairs is not None and fall_only_pairs not in FALL_ONLY_MODES:
        raise ValueError(f"fall_only_pairs must be 'drop', 'keep' or None, got {fall_only_pairs!r}")
    path = xml_path or default_xml_path()
    if not os.path.isfile(path):
        raise ValueError(f"model file not found: {path}")
    try:
        if fall_only_pairs is None:
            m = mujoco.MjModel.from_xml_path(path)
        else:
            m = _compile_with_text(path, FALL_ONLY_TEXT, fall_only_pairs)
    except Exception as exc:  # mujoco raises ValueError with a multi-line message
        text = " ".join(str(exc).split()) or type(exc).__name__  # one line
        raise ValueError(f"{path}: cannot load MJCF: {text[:300]}") from None
    _check_robot(m, path)
    if timestep_s is not None:
        m.opt.timestep = timestep_s
    set_floor(m, friction, restitution)
    return m


def _compile_with_text(path: str, name: str, data: str) -> mujoco.MjModel:
    """The MJCF at ``path`` compiled with the custom text ``name`` set to ``data``."""
    spec = mujoco.MjSpec.from_file(path)
    text = spec.text(name)
    if text is None:
        spec.add_text(name=name, data=data)
    else:
        text.data = data
    return spec.compile()


def robot_info(m: mujoco.MjModel, output_dt_s: float = OUTPUT_DT_S) -> RobotInfo:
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
        floor_geom=m.geom(FLOOR_GEOM).id,
    )
