"""The hand model, one MJCF for both engines, with the object generated into it at load time.

:func:`load_hand` reads ``models/dlr_hit_ii.xml`` with ``mujoco.MjSpec``, adds the object (box
or sphere, free joint, configurable mass and friction) and a weld "support" that holds the
object in place until the grasp is acquired, and compiles it; Pinocchio loads the same file
(hand only) for kinematics, Jacobians and gravity. :class:`HandIndex` maps finger and joint
names to indices and holds the coupling matrix C with q_full = C q_act (distal = medial).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from mapping.jit import njit
from slave_hand.config import FINGERS, ObjectConfig

MODEL_PATH = Path(__file__).with_name("models") / "dlr_hit_ii.xml"
JOINTS = ("abd", "proximal", "medial", "distal")
ACTUATED = ("abd", "proximal", "medial")
OBJECT_BODY = "object"
OBJECT_GEOM = "object_geom"
SUPPORT_EQ = "object_support"


@dataclass(frozen=True)
class HandIndex:
    """Indices into MuJoCo and Pinocchio vectors (hand joints are first and in the same order)."""

    nq_hand: int  # 20 hand joints (qpos/qvel addresses 0..19 in MuJoCo, 0..19 in Pinocchio)
    C: np.ndarray  # (20, 15) coupling: q_full = C q_act
    act_joints: np.ndarray  # (15,) entries of q_full that are actuated (q_act = q_full[...])
    tip_site: dict[str, int]  # MuJoCo site ids of <finger>_tip
    tip_frame: dict[str, int]  # Pinocchio frame ids of <finger>_tip
    pad_geom: dict[str, int]  # MuJoCo geom ids of the fingertip hemispheres
    finger_of_pad: np.ndarray  # (ngeom,) FINGERS position of a pad geom's finger, else -1
    distal_joint: dict[str, int]  # Pinocchio joint ids of <finger>_distal
    object_geom: int
    object_qpos: int  # qpos address of the object's free joint (7 numbers)
    object_dof: int  # qvel address of the object's free joint (6 numbers)
    support_eq: int

    def actuated(self, finger: str) -> np.ndarray:
        """Columns of q_act (15) that belong to ``finger``."""
        k = FINGERS.index(finger)
        return np.arange(3 * k, 3 * k + 3)

    def full(self, finger: str) -> np.ndarray:
        """Entries of q_full (20) that belong to ``finger``."""
        k = FINGERS.index(finger)
        return np.arange(4 * k, 4 * k + 4)


@dataclass(frozen=True)
class HandModel:
    """Compiled MuJoCo model (hand + object) and the Pinocchio model of the hand."""

    mj: mujoco.MjModel
    pin: pin.Model
    index: HandIndex
    tau_max: np.ndarray  # (15,) actuator torque limits, N m
    q_min: np.ndarray  # (15,) actuated joint lower limits, rad
    q_max: np.ndarray  # (15,) actuated joint upper limits, rad


@njit(cache=True)
def coupled_torque_kernel(C: np.ndarray, tau_full: np.ndarray, out: np.ndarray) -> None:
    """out = Cᵀ τ_full: torques of the full joints seen by the actuated ones (q_full = C q_act;
    only the first C.shape[0] entries of τ_full are read)."""
    for j in range(C.shape[1]):
        x = 0.0
        for i in range(C.shape[0]):
            x += C[i, j] * tau_full[i]
        out[j] = x


def coupling_matrix() -> np.ndarray:
    """C (20 x 15) with q_full = C q_act: distal = medial 1:1 (reference file, 'Structure')."""
    C = np.zeros((4 * len(FINGERS), 3 * len(FINGERS)))
    for k in range(len(FINGERS)):
        for j in range(3):
            C[4 * k + j, 3 * k + j] = 1.0
        C[4 * k + 3, 3 * k + 2] = 1.0
    return C


def _add_object(spec: mujoco.MjSpec, obj: ObjectConfig) -> None:
    quat = Rotation.from_rotvec(obj.rotvec).as_quat(scalar_first=True)
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=list(obj.position), quat=list(quat))
    body.add_freejoint(name="object_free")
    if obj.shape == "box":
        gtype, size = mujoco.mjtGeom.mjGEOM_BOX, [obj.size / 2] * 3
    else:
        gtype, size = mujoco.mjtGeom.mjGEOM_SPHERE, [obj.size / 2, 0.0, 0.0]
    body.add_geom(
        name=OBJECT_GEOM, type=gtype, size=size, mass=obj.mass, contype=1, conaffinity=1,
        condim=3, priority=1, friction=[obj.friction, 0.005, 0.0001], solref=[0.004, 1.0],
        rgba=[0.85, 0.45, 0.1, 1.0],
    )
    spec.add_equality(
        name=SUPPORT_EQ, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1=OBJECT_BODY, name2="world", active=True,
        # anchor 0, relative pose 0 = "the pose at load" (MuJoCo computes it), torquescale 1
        data=[0.0] * 10 + [1.0] + [0.0] * (mujoco.mjNEQDATA - 11),
    )


def hand_spec(obj: ObjectConfig | None = None) -> mujoco.MjSpec:
    """The hand's MJCF with the object and its support added: the model a run simulates
    (``spec.compile()``; ``spec.to_xml()`` after it writes it out as one file)."""
    obj = obj or ObjectConfig()
    obj.validate()
    spec = mujoco.MjSpec.from_file(str(MODEL_PATH))
    _add_object(spec, obj)
    return spec


def load_hand(obj: ObjectConfig | None = None, timestep: float = 1e-3) -> HandModel:
    """Compile hand + object for MuJoCo and load the hand in Pinocchio from the same MJCF."""
    m = hand_spec(obj).compile()
    m.opt.timestep = timestep
    pm = pin.buildModelFromMJCF(str(MODEL_PATH))
    names = [f"{f}_{j}" for f in FINGERS for j in JOINTS]
    for i, name in enumerate(names):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        if m.jnt_qposadr[jid] != i or pm.idx_qs[pm.getJointId(name)] != i:
            raise RuntimeError(f"joint {name} is not at index {i} in both engines")
    obj_joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
    pads = {f: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{f}_pad") for f in FINGERS}
    finger_of_pad = np.full(m.ngeom, -1)
    finger_of_pad[list(pads.values())] = np.arange(len(FINGERS))
    index = HandIndex(
        nq_hand=len(names),
        C=coupling_matrix(),
        act_joints=np.argmax(coupling_matrix(), axis=0),
        tip_site={f: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{f}_tip") for f in FINGERS},
        tip_frame={f: pm.getFrameId(f"{f}_tip") for f in FINGERS},
        pad_geom=pads,
        finger_of_pad=finger_of_pad,
        distal_joint={f: pm.getJointId(f"{f}_distal") for f in FINGERS},
        object_geom=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, OBJECT_GEOM),
        object_qpos=int(m.jnt_qposadr[obj_joint]),
        object_dof=int(m.jnt_dofadr[obj_joint]),
        support_eq=mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, SUPPORT_EQ),
    )
    act_names = [f"{f}_{j}" for f in FINGERS for j in ACTUATED]
    act_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in act_names]
    if act_ids != list(range(len(act_names))):
        raise RuntimeError("actuators are not ordered finger by finger, base to tip")
    jnt = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in act_names]
    return HandModel(
        mj=m,
        pin=pm,
        index=index,
        tau_max=m.actuator_forcerange[:, 1].copy(),
        q_min=m.jnt_range[jnt, 0].copy(),
        q_max=m.jnt_range[jnt, 1].copy(),
    )


@functools.lru_cache(maxsize=8)
def shared_hand(obj: ObjectConfig, timestep: float) -> HandModel:
    """:func:`load_hand` compiled once per object and timestep (models are read-only when
    stepping, so every ``MjData`` of a process can share them)."""
    return load_hand(obj, timestep)
