"""One energy tank of the two-layer approach (Franken, Stramigioli et al., T-RO 2011, §IV).

The tank H (J) pays for every joule its side delivers to the local port and is credited with
every joule the port absorbs; packets move energy between the two tanks. Its own ledger is an
identity at every sample::

    H = H(0) + port_j + received_j - sent_j - dissipated_j

with ``dissipated_j`` the energy cut by the upper bound H_max. The state is one float array
(``EnergyTank.s``, layout.TANK, a view into the side's state) that the compiled kernels of
the layers update in place.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from mapping.jit import njit
from passivity.layout import TANK

_log = logging.getLogger(__name__)
T = TANK


@njit(cache=True)
def _bound(s: np.ndarray) -> None:
    """H <= H_max, the excess dissipated."""
    if s[T.level] > s[T.max]:
        s[T.dissipated] += s[T.level] - s[T.max]
        s[T.level] = s[T.max]


@njit(cache=True)
def tank_budget(s: np.ndarray) -> float:
    """max(0, H - H_min): the energy the side may plan to spend this sample, J."""
    return max(0.0, s[T.level] - s[T.min])


@njit(cache=True)
def tank_exchange(s: np.ndarray, absorbed_j: float) -> bool:
    """H += absorbed (port energy, > 0 credited, < 0 paid), bounded; True if H fell below 0."""
    s[T.level] += absorbed_j
    s[T.port] += absorbed_j
    below_zero = s[T.level] < 0.0
    _bound(s)
    return below_zero


@njit(cache=True)
def tank_receive(s: np.ndarray, energy_j: float) -> None:
    """H += an accepted packet (finite, >= 0), bounded."""
    s[T.level] += energy_j
    s[T.received] += energy_j
    _bound(s)


@njit(cache=True)
def tank_send(s: np.ndarray, beta: float, keep_j: float, max_j: float) -> float:
    """Remove and return the packet min(β · max(0, H - keep_j), max_j)."""
    packet = min(beta * max(0.0, s[T.level] - keep_j), max_j)
    s[T.level] -= packet
    s[T.sent] += packet
    return packet


def warn_below_zero(level_j: float) -> None:
    """Log a tank that a booked port energy took below zero (a cost prediction failed)."""
    _log.warning("energy tank below zero (%.3g J): a cost prediction failed", level_j)


class EnergyTank:
    """Energy storage H with a planning reserve H_min and an upper bound H_max."""

    def __init__(self, initial_j: float, min_j: float, max_j: float,
                 s: np.ndarray | None = None) -> None:
        """``s``: the TANK.SIZE floats to keep the state in (a view into a larger array)."""
        if not 0.0 <= min_j <= initial_j <= max_j:
            raise ValueError(f"tank needs 0 <= H_min <= H(0) <= H_max, got {min_j}, "
                             f"{initial_j}, {max_j}")
        self.s = TANK.new() if s is None else s
        self.s[:] = 0.0
        self.s[[T.level, T.initial, T.min, T.max]] = initial_j, initial_j, min_j, max_j

    @property
    def level_j(self) -> float:
        return float(self.s[T.level])

    @level_j.setter
    def level_j(self, value: float) -> None:
        self.s[T.level] = value

    @property
    def initial_j(self) -> float:
        return float(self.s[T.initial])

    @property
    def min_j(self) -> float:
        return float(self.s[T.min])

    @property
    def max_j(self) -> float:
        return float(self.s[T.max])

    @property
    def port_j(self) -> float:
        """Net energy absorbed from the local port (negative: paid), J."""
        return float(self.s[T.port])

    @property
    def received_j(self) -> float:
        return float(self.s[T.received])

    @property
    def sent_j(self) -> float:
        return float(self.s[T.sent])

    @property
    def dissipated_j(self) -> float:
        return float(self.s[T.dissipated])

    def budget_j(self) -> float:
        """Energy the side may plan to spend this sample: max(0, H - H_min)."""
        return tank_budget(self.s)

    def exchange_port(self, absorbed_j: float) -> None:
        """Credit (absorbed_j > 0) or debit (< 0) the energy exchanged with the local port."""
        if not math.isfinite(absorbed_j):
            raise ValueError(f"port energy {absorbed_j!r} is not finite")
        if tank_exchange(self.s, float(absorbed_j)):
            warn_below_zero(self.level_j)

    def receive(self, energy_j: float) -> None:
        """Add an accepted energy packet (the caller has rejected duplicates already)."""
        if not (math.isfinite(energy_j) and energy_j >= 0.0):
            raise ValueError(f"energy packet {energy_j!r} is not a finite non-negative number")
        tank_receive(self.s, float(energy_j))

    def send(self, beta: float, keep_j: float, max_j: float) -> float:
        """Remove and return the packet min(β · max(0, H - keep_j), max_j)."""
        return tank_send(self.s, float(beta), float(keep_j), float(max_j))
