"""Joint torque "sensors": what the strain gauges of the DLR-HIT Hand II would read.

The gauge sits at the joint output, after the gear, so it sees the torque the drive passes to
the link: the actuator torque minus the gear's viscous loss (MuJoCo's joint damping is
modelled on the motor side), i.e. ``qfrc_actuator + qfrc_passive`` of the simulation. The
medial drive also carries the distal link through the 1:1 coupling wire, so the actuated
reading is Cᵀ of the full-joint torques (the coupling constraint force is internal to the
finger: Cᵀ J_eqᵀ = 0). Joint-limit stops act on the link side and are not seen.

``raw`` is that torque plus an optional constant bias (drawn once per joint) and white noise;
``external`` subtracts the controller's gravity model, leaving τ ≈ Jᵀ λ for the backward
mapping (telemanipulation eqs. 4 and 12) at quasi-static equilibrium.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from mapping.jit import njit
from slave_hand.model import coupled_torque_kernel


@njit(cache=True)
def gauge_kernel(
    C: np.ndarray, qfrc_actuator: np.ndarray, qfrc_passive: np.ndarray, bias: np.ndarray,
    noise: np.ndarray, tau_gravity: np.ndarray, cols: np.ndarray, raw: np.ndarray,
    external: np.ndarray,
) -> None:
    """raw = Cᵀ (qfrc_actuator + qfrc_passive) + bias + noise over the first C.shape[0]
    joints; external = (raw − τ_g) at the actuated joints ``cols``."""
    coupled_torque_kernel(C, qfrc_actuator[: C.shape[0]] + qfrc_passive[: C.shape[0]], raw)
    for j in range(C.shape[1]):
        raw[j] = raw[j] + bias[j] + noise[j]
    for k in range(cols.size):
        external[k] = raw[cols[k]] - tau_gravity[cols[k]]


class TorqueReading(NamedTuple):
    raw: np.ndarray  # (15,) gauge torque of the actuated joints, N m
    external: np.ndarray  # (15,) raw − Cᵀ g(q): the contact-load part, N m


class TorqueSensors:
    """Reads the 15 actuated-joint torques from MuJoCo with optional bias and noise."""

    def __init__(
        self, C: np.ndarray, noise_std: float = 0.0, bias_std: float = 0.0, seed: int = 0
    ) -> None:
        self.C = np.ascontiguousarray(C, dtype=float)
        self.noise_std = float(noise_std)
        self.bias_std = float(bias_std)
        self.seed = seed
        n = self.C.shape[1]
        self._all, self._no_noise, self._raw = np.arange(n), np.zeros(n), np.empty(n)
        self.reset()

    def reset(self) -> None:
        """Restart the noise sequence and redraw the bias from the seed (deterministic runs)."""
        self.rng = np.random.default_rng(self.seed)
        n = self.C.shape[1]
        self.bias = self.rng.normal(0.0, self.bias_std, n) if self.bias_std > 0 else np.zeros(n)

    def read(self, d: mujoco.MjData, tau_gravity: np.ndarray) -> TorqueReading:
        n = self.C.shape[1]
        raw, external = np.empty(n), np.empty(n)
        self._sample(d, tau_gravity, self._all, raw, external)
        return TorqueReading(raw=raw, external=external)

    def external(self, d: mujoco.MjData, tau_gravity: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """``read(d, tau_gravity).external[cols]`` (cols int64), one noise draw as ``read``."""
        external = np.empty(cols.size)
        self._sample(d, tau_gravity, cols, self._raw, external)
        return external

    def _sample(self, d, tau_gravity, cols, raw, external) -> None:
        noise = (self.rng.normal(0.0, self.noise_std, raw.shape) if self.noise_std > 0.0
                 else self._no_noise)
        gauge_kernel(self.C, d.qfrc_actuator, d.qfrc_passive, self.bias, noise, tau_gravity,
                     cols, raw, external)
