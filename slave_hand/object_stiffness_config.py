"""Configuration of the object stiffness controller (``slave.controller = "object_stiffness"``).

The R2 paper's controller (mapping/object_stiffness.py, slave_hand/object_stiffness_controller.py)
in SI units. The paper's Table II is in mm, rad and tension-sensor units of the R2 hand, so its
numbers do not carry over; the defaults are chosen for the DLR-HIT Hand II holding the 3 cm cube
(docs/controllers.md says how they were chosen and what they give).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from contract.params import ParamError, check_params, param


@dataclass(frozen=True)
class ObjectStiffnessConfig:
    """Object stiffness K_obj, fingertip stiffness K_x, minimum grip, joint-limit repulsion."""

    LABEL: ClassVar[str] = "slave.object_stiffness"

    k_translation: float = param(300.0, unit="N/m", range=(0.0, None), open="lo",
                                 help="translational object stiffness (K_obj, R2 paper eq. 9)")
    k_rotation: float = param(0.3, unit="N·m/rad", range=(0.0, None), open="lo",
                              help="rotational object stiffness (K_obj, R2 paper eq. 9)")
    k_fingertip: float = param(1000.0, unit="N/m", range=(0.0, None), open="lo",
                               help="fingertip Cartesian stiffness K_x (R2 paper eqs. 4, 14)")
    damping: float = param(3.0, unit="N·s/m", range=(0.0, None),
                           help="fingertip Cartesian damping D_x of the low level")
    f_grip_min: float = param(0.4, unit="N", range=(0.0, 10.0),
                              help="minimum normal force of every fingertip (R2 paper eq. 13)")
    grip_margin: float = param(0.3, unit="N", range=(0.0, 5.0), help=(
        "the designed normal forces stay f_grip_min + grip_margin or more: eq. 13 is "
        "quasi-static, the margin covers the dips of the measured grip in transients"))
    k_limit: float = param(10.0, unit="N·m/rad", range=(0.0, None),
                           help="joint-limit repelling stiffness k_i (R2 paper eq. 8)")
    limit_zone: float = param(0.1, unit="rad", range=(0.0, 0.3),
                              help="safe distance δ_i from a joint limit (R2 paper eq. 8)")
    idle_kq: float = param(2.0, unit="N·m/rad", range=(0.0, None), open="lo",
                           help="joint stiffness holding the fingers that do not grasp")
    idle_dq: float = param(0.03, unit="N·m·s/rad", range=(0.0, None),
                           help="joint damping of the fingers that do not grasp")
    compensate_weight: bool = param(True, help=(
        "add the object's weight (mass from the model) to the object wrench"))

    def validate(self) -> None:
        check_params(self)
        if self.k_translation >= 2.0 * self.k_fingertip:
            raise ParamError(self, "k_translation", f"{self.k_translation:g} N/m must stay "
                             f"below 2 k_fingertip ({2.0 * self.k_fingertip:g} N/m): the "
                             "object-level loop (R2 paper eq. 14) diverges beyond")
