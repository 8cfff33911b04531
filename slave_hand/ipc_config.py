"""Configuration of the Intrinsically Passive Controller (``slave.controller = "ipc"``).

The defaults are the IPC paper's Table II (object spring K_t, K_r, coupling springs K_c,
virtual object m_v, I_v), but for the damping coefficient ξ (docs/controllers.md); the grip
range bounds what the operator's squeeze can ask, the travel the object goal around its start
(the passivity port's range).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from contract.params import check_params, param


def _grip_range(value: tuple[float, float]) -> str | None:
    lo, hi = value
    return None if 0.0 < lo < hi else f"[{lo:g}, {hi:g}] needs 0 < min < max"


@dataclass(frozen=True)
class IpcConfig:
    """The IPC's springs, virtual object, damping and goal ranges (slave_hand/ipc_controller)."""

    LABEL: ClassVar[str] = "slave.ipc"

    k_t: float = param(1000.0, unit="N/m", range=(0.0, None), open="lo",
                       help="translational object spring K_t (IPC paper Table II)")
    k_r: float = param(20.0, unit="N·m/rad", range=(0.0, None), open="lo",
                       help="rotational object spring K_r (IPC paper Table II)")
    k_c: float = param(600.0, unit="N/m", range=(0.0, None), open="lo",
                       help="isotropic coupling spring K_c per fingertip (IPC paper Table II)")
    m_v: float = param(0.1, unit="kg", range=(0.0, None), open="lo",
                       help="virtual object mass m_v (IPC paper Table II)")
    i_v: float = param(0.003, unit="kg·m²", range=(0.0, None), open="lo",
                       help="virtual object inertia I_v = i_v I₃ (IPC paper Table II)")
    xi: float = param(0.7, range=(0.0, 5.0), help=(
        "damping coefficient ξ of the double-diagonalization design (the IPC paper's Table "
        "II has 1; 0.7 settles a 10 mm step in < 300 ms on this hand, docs/controllers.md)"))
    grip_range: tuple[float, float] = param((0.2, 3.0), unit="N", rule=_grip_range, help=(
        "range of the grip (RMS internal force per fingertip) under the operator's squeeze"))
    travel: float = param(0.03, unit="m", range=(0.0, 0.1), open="lo",
                          help="the object goal stays within this distance of its start, per "
                          "axis")
    tilt: float = param(1.0, unit="rad", range=(0.0, 3.0), open="lo",
                        help="the goal's rotation vector from the start, per axis")
    object_weight: bool = param(True, help=(
        "the fingertips also carry the object's weight (feed-forward, min-norm over G_r)"))

    design_period_s: float = param(0.02, unit="s", range=(0.0, 1.0), help=(
        "the damping design and K_eff are recomputed this often (0: every mapping cycle)"))
    track_contacts: bool = param(False, help=(
        "the coupling springs' fingertip ends follow the measured contact points once per "
        "mapping cycle (False: fixed to the distal links at the start, the paper's "
        "assumption 3)"))

    def __post_init__(self) -> None:
        if isinstance(self.grip_range, list):
            object.__setattr__(self, "grip_range", tuple(self.grip_range))

    def validate(self) -> None:
        check_params(self)
