"""Configuration of the slave: hand, object, control, sensing and mapping (SI units).

``hand`` names the slave hand (``slave_hand.hand_specs``, built by ``slave_hand.registry``):
the DLR-HIT Hand II holding the ``[object]`` (its joint impedance, contact stiffness, grasp
acquisition and contact rays are the fields below), or the soft-finger pinch, whose object is
part of its model and whose controller is :class:`slave_hand.pinch_config.PinchConfig`
(``pinch``). The mapping's rates, scales, caps and squeeze gain serve every hand.

The scenario loader maps the TOML ``[slave]`` table onto :class:`SlaveConfig` and ``[object]``
onto :class:`ObjectConfig`. Every field is a :func:`~contract.params.param` declaring its
unit, range and meaning (a field with a ``key`` is that key of the scenario table);
:meth:`SlaveConfig.validate` raises a ``ValueError`` (``ParamError``) naming the offending field.

Default grasp (chosen so that thumb, index and middle reach it with mid-range joints): the palm
frame {N_s} has gravity along −z (the hand hangs, fingers down, palm facing +x); the 3 cm cube
sits at ``position`` with the orientation ``rotvec`` (axis-angle, rad) in {N_s}; the thumb
presses the cube's +x_B face at its centre, index and middle the −x_B face 9 mm either side
of the centre along y_B (``contact_rays``), so the grasp is symmetric and moment-free.

Master → slave frames: {N_m} has z up, y from the thumb towards the index device, x towards the
operator. On the slave the thumb → index direction is ≈ −x of {N_s} and up is +z, so the
default ``R_Ns_Nm`` is a +90° rotation about z (x_m → y_s, y_m → −x_s, z_m → z_s).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from contract.params import ParamError, check_params, finite_vec3, param
from slave_hand.controllers import CONTROLLERS, hand_rule
from slave_hand.hand_specs import ALL_FINGERS, DLR_FINGERS, HANDS
from slave_hand.ipc_config import IpcConfig
from slave_hand.object_stiffness_config import ObjectStiffnessConfig
from slave_hand.pinch_config import PinchConfig

#: The DLR-HIT Hand II's fingers, in hand order.
FINGERS = DLR_FINGERS
#: Default MuJoCo step and joint impedance rate, Hz.
PHYSICS_RATE_HZ = 1000.0

#: Contact target of each finger as a ray from the object centre in the object frame {B_s};
#: the contact point is where the ray leaves the object surface.
DEFAULT_CONTACT_RAYS: dict[str, tuple[float, float, float]] = {
    "thumb": (1.0, 0.0, 0.0),
    "index": (-1.0, 0.6, 0.0),
    "middle": (-1.0, -0.6, 0.0),
}


def _grasping_fingers(value: tuple[str, ...], cfg: SlaveConfig) -> str | None:
    """Relation of ``SlaveConfig.fingers``: fingers the chosen hand can grasp with
    (``HandSpec.rule``)."""
    spec = HANDS.get(cfg.hand)
    return None if spec is None else spec.rule(tuple(value), cfg)


def _controller_hand(value: str, cfg: SlaveConfig) -> str | None:
    """Relation of ``SlaveConfig.controller``: a controller the chosen hand can run."""
    return hand_rule(value, cfg.hand)


def _rotation(value: tuple[tuple[float, ...], ...]) -> str | None:
    """Rule of ``SlaveConfig.R_Ns_Nm``: a proper 3x3 rotation matrix."""
    R = np.asarray(value, dtype=float)
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or (
        np.linalg.det(R) < 0.0
    ):
        return "must be a 3x3 rotation matrix"
    return None


@dataclass(frozen=True)
class ObjectConfig:
    """The grasped object, added to the hand model at load time."""

    LABEL: ClassVar[str] = "object"

    shape: str = param("box", choices=("box", "sphere"), key=True,
                       help="grasped object: a cube (box) or a sphere")
    size: float = param(0.03, unit="m", range=(0.005, 0.08), key="size_m",
                        help="box edge or sphere diameter (the paper's 3 cm cube)")
    mass: float = param(0.03, unit="kg", range=(0.0, 1.0), open="lo", key="mass_kg",
                        help="object mass (a 3 cm cube of ~1.1 g/cm³ plastic)")
    friction: float = param(1.0, range=(0.0, 3.0), open="lo", key=True, help=(
        "Coulomb friction coefficient of the contacts (wins over the fingertip's: geom "
        "priority)"))
    position: tuple[float, float, float] = param((0.069, -0.022, -0.178), unit="m",
                                                 rule=finite_vec3, help="centre in {N_s}")
    rotvec: tuple[float, float, float] = param((2.765, -0.489, 0.570), unit="rad",
                                               rule=finite_vec3, help="{B_s} in {N_s}")

    def __post_init__(self) -> None:
        # TOML gives lists: store tuples so the config stays hashable (model cache key)
        for name in ("position", "rotvec"):
            value = getattr(self, name)
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))

    def validate(self) -> None:
        check_params(self)


@dataclass(frozen=True)
class SlaveConfig:
    """The slave node: hand simulation, joint impedance, sensing and slave-side mapping."""

    LABEL: ClassVar[str] = "slave"

    hand: str = param("dlr_hit_ii", choices=tuple(HANDS), key=True,
                      help="slave hand: the DLR-HIT Hand II holding [object], or the "
                      "soft-finger pinch (docs/soft_pinch.md)")
    fingers: tuple[str, ...] | None = param(
        None, choices=ALL_FINGERS, relation=_grasping_fingers, key=True,
        help="grasping fingers (kept in hand order; default: the hand's): "
        + "; ".join(spec.fingers_help for spec in HANDS.values()))
    controller: str = param("object_mapping", choices=tuple(CONTROLLERS), key=True,
                            relation=_controller_hand, help=(
                                "slave object-level controller: joint-reference steps "
                                "(object_mapping) or a torque controller on dlr_hit_ii "
                                "(docs/controllers.md)"))
    physics_rate_hz: float = param(PHYSICS_RATE_HZ, unit="Hz", range=(0.0, None), open="lo",
                                   help="MuJoCo step and joint impedance rate")
    mapping_rate_hz: float = param(200.0, unit="Hz", range=(10.0, None), key="rate_hz", help=(
        f"slave mapping rate f_s; must divide the {PHYSICS_RATE_HZ:g} Hz physics rate"))
    # joint impedance (actuated joints: abduction, proximal, medial), per joint
    kq: float = param(2.0, unit="N·m/rad", range=(0.0, None), open="lo", help=(
        "joint stiffness K_q (also the K_q of the mapping's K)"))
    dq: float = param(0.03, unit="N·m·s/rad", range=(0.0, None), open="lo",
                      help="joint damping D_q")
    # slave mapping (telemanipulation eqs. 9-12)
    kc: float = param(2000.0, unit="N/m", range=(0.0, None), open="lo",
                      help="contact stiffness K_c of the equivalent stiffness K")
    k_if: float = param(300.0, unit="N/m", range=(0.0, 5000.0), key="squeeze_gain_n_per_m",
                        help="k_IF of eq. 11: internal-force change per metre of scaled "
                        "opening s_f Δd_m")
    internal_forces: bool = param(True, help=(
        "False: no eq. 11 term (the paper's first experiment)"))
    motion_scale: float = param(1.0, range=(0.0, 10.0), open="lo", key=True,
                                help="master → slave translation scale")
    rotation_scale: float = param(1.0, range=(0.0, 10.0), open="lo", key=True,
                                  help="master → slave rotation scale (soft_pinch: object "
                                  "angle per radian of the thumb–index twist about z_m)")
    max_speed: float = param(0.25, unit="m/s", range=(0.0, None), open="lo",
                             help="cap on the object / opening step per mapping cycle")
    max_angular_speed: float = param(4.0, unit="rad/s", range=(0.0, None), open="lo",
                                     help="cap on the object rotation step per mapping cycle")
    R_Ns_Nm: tuple[tuple[float, ...], ...] = param(
        ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)), rule=_rotation,
        help="master → slave frame rotation")
    dls_sigma_threshold: float = param(5e-3, unit="m/rad", range=(0.0, None), open="lo",
                                       help="J# damping starts below this singular value")
    dls_mu_max: float = param(1e-2, unit="m/rad", range=(0.0, None), open="lo",
                              help="damping at a singular J")
    # grasp acquisition
    grip_force: float = param(2.0, unit="N", range=(0.0, 10.0), open="lo", key="grip_force_n",
                              help="internal force the grasp is closed to before "
                              "teleoperation starts")
    contact_rays: dict[str, tuple[float, float, float]] = param(
        factory=lambda: dict(DEFAULT_CONTACT_RAYS),
        help="contact target of each finger (a ray from the object centre, {B_s})")
    pregrasp_clearance: float = param(0.004, unit="m", range=(0.0, None),
                                      help="fingertip distance from the surface at pregrasp")
    # joint torque sensors
    torque_noise_std: float = param(0.0, unit="N·m", range=(0.0, 1.0), key="torque_noise_nm",
                                    help="white noise (std. dev.) of each joint torque reading")
    torque_bias_std: float = param(0.0, unit="N·m", range=(0.0, None),
                                   help="per-joint constant bias drawn once from N(0, std²)")
    seed: int = param(0, help="seed of the torque noise and bias draws")
    object: ObjectConfig = param(factory=ObjectConfig, help="the grasped object (dlr_hit_ii)")
    pinch: PinchConfig = param(factory=PinchConfig, help="the pinch's controller (soft_pinch)")
    ipc: IpcConfig = param(factory=IpcConfig, key=True, help=(
        "the IPC's springs, damping and ranges (controller = \"ipc\"; a [slave.ipc] table, "
        "--set slave.ipc.xi=1; docs/controllers.md)"))
    object_stiffness: ObjectStiffnessConfig = param(
        factory=ObjectStiffnessConfig, key=True, help=(
            "the object stiffness controller's stiffnesses, grip and joint-limit repulsion "
            "(controller = \"object_stiffness\"; a [slave.object_stiffness] table, --set "
            "slave.object_stiffness.k_translation=500; docs/controllers.md)"))

    def __post_init__(self) -> None:
        # TOML gives lists: store tuples so the config stays hashable (grasp cache key); the
        # fingers default to the hand's, in the hand's order
        spec = HANDS.get(self.hand)
        if spec is not None:
            fingers = spec.default_fingers if self.fingers is None else tuple(self.fingers)
            object.__setattr__(self, "fingers", spec.in_order(fingers))
        elif self.fingers is not None:
            object.__setattr__(self, "fingers", tuple(self.fingers))
        if isinstance(self.R_Ns_Nm, list):
            object.__setattr__(self, "R_Ns_Nm", tuple(tuple(row) for row in self.R_Ns_Nm))

    @property
    def mapping_decimation(self) -> int:
        """Physics steps per mapping cycle."""
        return round(self.physics_rate_hz / self.mapping_rate_hz)

    def key(self) -> tuple:
        """Hashable identity of everything that changes the settled grasp (for caching)."""
        rays = tuple(sorted((k, tuple(v)) for k, v in self.contact_rays.items()))
        return (
            self.hand, self.fingers, self.physics_rate_hz, self.kq, self.dq, self.grip_force, rays,
            self.pregrasp_clearance, self.torque_noise_std, self.torque_bias_std, self.seed,
            self.object,
        )

    def validate(self) -> None:
        check_params(self)
        if not HANDS[self.hand].uses_object:
            default = ObjectConfig()
            for f in dataclasses.fields(ObjectConfig):
                if getattr(self.object, f.name) != getattr(default, f.name):
                    raise ParamError(ObjectConfig, f.name, f"{self.hand} holds the object of "
                                     "its model; [object] is for dlr_hit_ii")
        ratio = self.physics_rate_hz / self.mapping_rate_hz
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
            raise ParamError(self, "mapping_rate_hz", f"{self.mapping_rate_hz:g} Hz does not "
                             f"divide the {self.physics_rate_hz:g} Hz physics rate")
        self.object.validate()
        self.pinch.validate()
        self.object_stiffness.validate()
        self.ipc.validate()
