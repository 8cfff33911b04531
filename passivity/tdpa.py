"""Time-domain passivity, two-port form for a delayed channel (Ryu, Artigas, Preusche).

Each side splits the energy at its port into input E_in (absorbed from the port, entering the
channel) and output E_out (delivered to the port), transmits its cumulative E_in, and keeps
the observer of the energy the channel may still deliver locally::

    W(k) = E(0) + E_in_remote(k - T) - E_out(k) + E_pc(k) >= 0

(E_in_remote is the newest cumulative value received: it never decreases, so loss, delay,
duplicates and reordering only make W smaller, i.e. safer; E(0) is a small bounded initial
storage, so that a slave whose port needs energy to move at all can start). When W would go
negative the
passivity controller dissipates exactly the deficit -W: impedance type at the master (a
damping force on the device velocity), admittance type at the slave (the commanded
reference step, a flow, is slowed by exactly the energy of the deficit).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mapping.jit import njit
from passivity.ports import EnergyFlow, flow_add
from passivity.scaling import scale_for_one

# layout of TwoPortObserver.s: E(0), the EnergyFlow [E_out, E_in], E_pc, E_in_remote
INITIAL, FLOW, PC, REMOTE_IN = 0, 1, 3, 4
SIZE = 5


@njit(cache=True)
def observer_j(s: np.ndarray) -> float:
    """W = E(0) + E_in_remote - E_out + E_pc, the energy the channel may still deliver, J."""
    return s[INITIAL] + s[REMOTE_IN] - s[FLOW] + s[PC]


@njit(cache=True)
def deficit_j(s: np.ndarray, delivered_j: float) -> float:
    """-W after a sample that delivers ``delivered_j`` before any control (0 when passive)."""
    out_j = s[FLOW] + max(0.0, delivered_j)
    return max(0.0, out_j - s[INITIAL] - s[REMOTE_IN] - s[PC])


@njit(cache=True)
def commit(s: np.ndarray, delivered_j: float, dissipated_j: float) -> None:
    """Book the sample: requested port energy and the energy the PC dissipated."""
    flow_add(s[FLOW:FLOW + 2], delivered_j)
    s[PC] += dissipated_j


class TwoPortObserver:
    """One side's passivity observer W = E(0) + E_in_remote - E_out + E_pc (state ``s``)."""

    def __init__(self, initial_j: float = 0.0, s: np.ndarray | None = None) -> None:
        """``s``: the SIZE floats to keep the state in (a view into a larger array)."""
        self.s = np.zeros(SIZE) if s is None else s
        self.s[:] = 0.0
        self.s[INITIAL] = initial_j  # bounded initial storage (passive with E(0))
        self.flow = EnergyFlow(self.s[FLOW:FLOW + 2])  # of the requested port energy

    @property
    def initial_j(self) -> float:
        return float(self.s[INITIAL])

    @property
    def pc_j(self) -> float:
        """Energy dissipated by this side's passivity controller, J."""
        return float(self.s[PC])

    @property
    def remote_in_j(self) -> float:
        return float(self.s[REMOTE_IN])

    def receive(self, cumulative_in_j: float | None) -> None:
        """Take the remote side's cumulative input energy (the newest value is the largest)."""
        if cumulative_in_j is not None and math.isfinite(cumulative_in_j):
            self.s[REMOTE_IN] = max(self.remote_in_j, float(cumulative_in_j))

    @property
    def observer_j(self) -> float:
        """W, the energy the channel may still deliver on this side, J."""
        return observer_j(self.s)


class ImpedancePc(NamedTuple):
    """Master PC: damping α (N·s/m) on the fingertip velocities, dissipating α |v|² dt."""

    alpha_ns_per_m: float
    dissipation_j: float


@njit(cache=True)
def impedance_alpha(deficit_j: float, v2: float, dt: float, v_floor: float,
                    alpha_max: float) -> float:
    """α = deficit / (|v|² dt), zero below the velocity floor, capped at α_max (two-port PC)."""
    if deficit_j <= 0.0 or v2 < v_floor * v_floor:
        return 0.0
    return min(alpha_max, deficit_j / (v2 * dt))


def impedance_pc(deficit_j: float, v: np.ndarray, dt: float, v_floor: float,
                 alpha_max: float) -> ImpedancePc:
    """The impedance PC for the fingertip velocities v (impedance_alpha), and α |v|² dt."""
    v = np.asarray(v, dtype=float)
    v2 = float(np.sum(v * v))
    alpha = impedance_alpha(float(deficit_j), v2, float(dt), float(v_floor), float(alpha_max))
    return ImpedancePc(alpha, alpha * v2 * dt)


class AdmittancePc(NamedTuple):
    """Slave PC: the commanded reference step scaled by γ, and the energy it withholds."""

    scale: float
    dissipation_j: float


@njit(cache=True)
def admittance_scale(available_j: float, a: float, b: float) -> tuple[float, float]:
    """Largest γ ∈ [0, 1] whose step energy γ a + γ² b fits the observer's W >= 0, and the
    energy withheld, (a + b) - (γ a + γ² b)."""
    gamma = scale_for_one(a, b, available_j)
    return gamma, (a + b) - gamma * (a + gamma * b)


def admittance_pc(available_j: float, a: float, b: float) -> AdmittancePc:
    """Largest γ ∈ [0, 1] whose step energy γ a + γ² b fits the observer's W >= 0.

    The flow (the reference step, a velocity) is slowed, never reversed: the withheld
    energy a + b - (γ a + γ² b) is exactly the deficit the full step would have caused. A
    correction along -τ (the textbook v' = v - F/β) would relax the joint springs that hold
    the grasp and drop the object. It cannot spike (γ ∈ [0, 1]); the withheld motion is
    the position drift, recovered by drift.DriftCompensator.
    """
    return AdmittancePc(*admittance_scale(float(available_j), float(a), float(b)))
