"""Slave reference drift: what the passivity layer withheld from the commanded reference.

Scaling (tanks) or correcting (TDPA admittance PC) the reference steps makes the slave
reference drift from the integral of what the master commanded: the position-drift problem
of time-domain passivity. The compensator remembers the withheld part and asks for a small
share of it back at every update; the layer lets it through only as far as energy allows,
so the drift is recovered with energy the channel really has.
"""

from __future__ import annotations

import math

import numpy as np

from mapping.jit import njit


@njit(cache=True)
def drift_request(drift: np.ndarray, recovery: float, step_max_rad: float,
                  dq_cmd: np.ndarray, out: np.ndarray) -> None:
    """out = the commanded step plus the recovery share of the drift,
    dq_cmd + clip(ρ · drift, ±step_max) per joint."""
    for i in range(dq_cmd.shape[0]):
        out[i] = dq_cmd[i] + min(max(recovery * drift[i], -step_max_rad), step_max_rad)


@njit(cache=True)
def drift_record(drift: np.ndarray, dq_cmd: np.ndarray, dq_applied: np.ndarray) -> float:
    """Add what this update withheld, drift += commanded - applied; returns |drift|, rad."""
    total = 0.0
    for i in range(drift.shape[0]):
        drift[i] = drift[i] + dq_cmd[i] - dq_applied[i]
        total += drift[i] * drift[i]
    return math.sqrt(total)


class DriftCompensator:
    """drift = Σ (commanded step - applied step); each update requests ρ · drift, capped."""

    def __init__(self, recovery: float, step_max_rad: float) -> None:
        self.recovery = float(recovery)
        self.step_max_rad = float(step_max_rad)
        self.drift: np.ndarray | None = None

    def for_joints(self, n: int) -> np.ndarray:
        """The drift of n joints, updated in place by the kernels (zero for a new shape)."""
        if self.drift is None or self.drift.shape != (n,):
            self.drift = np.zeros(n)
        return self.drift

    @property
    def norm(self) -> float:
        """|drift|, rad."""
        return 0.0 if self.drift is None else math.sqrt(float(self.drift @ self.drift))
