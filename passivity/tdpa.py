"""Time-domain passivity, two-port form for a delayed channel (Ryu, Artigas, Preusche).

Each side splits the energy at its port into input E_in (absorbed from the port, entering the
channel) and output E_out (delivered to the port), transmits G = E_in + L, everything it has
given the channel (L: what it has lent, below), and keeps the observer of the energy the
channel may still deliver locally::

    W(k) = E(0) + G_remote(k - T) - E_out(k) - L(k) + E_pc(k) >= 0

(G_remote is the newest cumulative value received: it never decreases, so loss, delay,
duplicates and reordering only make W smaller, i.e. safer; E(0) is a small bounded initial
storage, so that a slave whose port needs energy to move at all can start). When W would go
negative the passivity controller dissipates exactly the deficit -W: impedance type at the
master (a damping force on the device velocity), admittance type at the slave (the commanded
reference step, a flow, is slowed by exactly the energy of the deficit).

**Lending between the observers.** The two-port is passive when what it delivered at both
ports together never exceeds what entered at both plus 2 E(0); W_m >= 0 and W_s >= 0 are a
sufficient split of that condition (Ryu, Artigas, Preusche), and their sum is what matters:

    W_m + W_s + (G_m - G_m,received) + (G_s - G_s,received) + Σ_x (1 - η) L_x
        = 2 E(0) - Σ_x (E_out - E_pc - E_in)_x

(the energy in flight is what was given but not yet received). Energy the slave's port gave
the channel (its damper's take, relaxed springs) collects in W_m while the operator only
moves freely, and the slave, whose steps cost energy, starves at W_s = 0. So a side moves
part of its W to the other one when that one asks: L += x lowers its own W by x and raises
the remote's by η x once a message arrives (G = E_in + η L); the rest, (1 - η) x, the layer
dissipates, so the sum, hence the bound, only drops. The loss is what damps a loop that
lives on loans: energy the slave's port returns to the master and borrows back loses the
share 1 - η on every round, where a lossless loan (η = 1) let the stiff squeeze at 50 %
loss ring on it (the observers never reached zero, so no PC acted).

The request is closed-loop over the delay. With every message a side sends its request
total Q = G_remote,received + max(0, W_req - W): what it has received so far plus what it
lacks below its request level W_req. The lender's need = Q - G (the newest Q by seq, G its
own total now) is the shortage less everything given since the remote composed Q, i.e. the
energy already on its way (loans, and the master's port input E_in, the operator's work);
it lends x = min(need / η, W - W_lend, cap) per message, so a long delay does not make it pay a
shortage twice (a fixed rate while "short" overpaid the squeeze at 400 ms one way by two
round trips of loans, and it kept moving). A loan never takes the lender below W_lend
(>= W_req: the two sides never lend back and forth; by default E(0), so the master lends
what the slave's port gave it, never its own initial storage), and a lost message's loan
arrives with the next one.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mapping.jit import njit
from passivity.layout import FLOW, OBSERVER
from passivity.ports import EnergyFlow, flow_add
from passivity.scaling import scale_for_one

O = OBSERVER
E_OUT, E_IN = OBSERVER.flow_out_j, OBSERVER.flow_in_j  # requested port energy
FLOW_SIZE = FLOW.SIZE


@njit(cache=True)
def observer_j(s: np.ndarray) -> float:
    """W = E(0) + G_remote - E_out - L + E_pc, the energy the channel may still deliver on
    this side, J."""
    return s[O.initial] + s[O.remote_in] - s[E_OUT] - s[O.lent] + s[O.pc]


@njit(cache=True)
def given_j(s: np.ndarray) -> float:
    """G = E_in + η L: everything this side has given the channel (the value it transmits;
    of what it lent, the share η reaches the remote), J."""
    return s[E_IN] + s[O.loan_share] * s[O.lent]


@njit(cache=True)
def loan_loss_j(s: np.ndarray) -> float:
    """(1 − η) L: the energy this side's loans dissipated, J."""
    return (1.0 - s[O.loan_share]) * s[O.lent]


@njit(cache=True)
def request_total_j(s: np.ndarray, request_level_j: float) -> float:
    """Q = G_remote + max(0, W_req - W): received so far plus the shortage below W_req, J."""
    return s[O.remote_in] + max(0.0, request_level_j - observer_j(s))


@njit(cache=True)
def need_j(s: np.ndarray) -> float:
    """Q_remote - G: the remote's shortage not yet covered by what is on its way, J (<= 0:
    nothing to give)."""
    return s[O.remote_q] - given_j(s)


@njit(cache=True)
def deficit_j(s: np.ndarray, delivered_j: float) -> float:
    """-W after a sample that delivers ``delivered_j`` before any control (0 when passive)."""
    out_j = s[E_OUT] + s[O.lent] + max(0.0, delivered_j)
    return max(0.0, out_j - s[O.initial] - s[O.remote_in] - s[O.pc])


@njit(cache=True)
def commit(s: np.ndarray, delivered_j: float, dissipated_j: float) -> None:
    """Book the sample: requested port energy and the energy the PC dissipated."""
    flow_add(s[O.flow:O.flow + FLOW_SIZE], delivered_j)
    s[O.pc] += dissipated_j


@njit(cache=True)
def observer_lend(s: np.ndarray, lend_level_j: float, cap_j: float) -> float:
    """Lend x = min(need / η, W - W_lend, cap) when positive (L += x: W drops by x, the
    remote's rises by η x); returns G, the cumulative value to transmit, J."""
    x = min(need_j(s) / s[O.loan_share], observer_j(s) - lend_level_j, cap_j)
    if x > 0.0:
        s[O.lent] += x
    return given_j(s)


@njit(cache=True)
def observer_receive(s: np.ndarray, given: float, request: float, seq: float) -> None:
    """Take the remote's cumulative G (the largest value seen counts) and, from a message
    newer than any seen (seq), its request total Q. Non-finite values are ignored."""
    if math.isfinite(given) and given > s[O.remote_in]:
        s[O.remote_in] = given
    if math.isfinite(request) and math.isfinite(seq) and seq > s[O.remote_seq]:
        s[O.remote_seq] = seq
        s[O.remote_q] = request


class TwoPortObserver:
    """One side's passivity observer W = E(0) + G_remote - E_out - L + E_pc (state ``s``)."""

    def __init__(self, initial_j: float = 0.0, s: np.ndarray | None = None,
                 loan_share: float = 1.0) -> None:
        """``s``: the OBSERVER.SIZE floats to keep the state in (a view into a larger array);
        ``loan_share``: η ∈ (0, 1], the share of a loan the remote receives."""
        if not 0.0 < loan_share <= 1.0:
            raise ValueError(f"loan_share {loan_share} is outside (0, 1]")
        self.s = OBSERVER.new() if s is None else s
        self.s[:] = 0.0
        self.s[O.initial] = initial_j  # bounded initial storage (passive with E(0))
        self.s[O.loan_share] = loan_share
        self.s[O.remote_seq] = -math.inf  # no request seen
        self.flow = EnergyFlow(OBSERVER.view(self.s, "flow"))  # of the requested port energy

    @property
    def initial_j(self) -> float:
        return float(self.s[O.initial])

    @property
    def pc_j(self) -> float:
        """Energy dissipated by this side's passivity controller, J."""
        return float(self.s[O.pc])

    @property
    def remote_in_j(self) -> float:
        """G_remote, the newest cumulative E_in + L received from the remote, J."""
        return float(self.s[O.remote_in])

    @property
    def lent_j(self) -> float:
        """L, the energy this side has lent to the remote so far, J."""
        return float(self.s[O.lent])

    @property
    def given_j(self) -> float:
        """G = E_in + η L, the cumulative value this side transmits, J."""
        return given_j(self.s)

    @property
    def loan_loss_j(self) -> float:
        """(1 − η) L, the energy this side's loans dissipated, J."""
        return loan_loss_j(self.s)

    @property
    def need_j(self) -> float:
        """The remote's shortage not yet covered by what is on its way, J (need_j)."""
        return need_j(self.s)

    def request_total_j(self, request_level_j: float) -> float:
        """Q for the message this side sends now (request_total_j), J."""
        return request_total_j(self.s, float(request_level_j))

    def receive(self, given_j: float | None, request_j: float = math.nan,
                seq: int | None = None) -> None:
        """Take the remote side's cumulative G (the newest value is the largest) and, with
        the message's seq, its request total Q."""
        if given_j is None:
            return
        observer_receive(self.s, float(given_j), float(request_j),
                         math.nan if seq is None else float(seq))

    def lend(self, lend_level_j: float, cap_j: float) -> float:
        """observer_lend: lend what the remote needs; the cumulative G to transmit, J."""
        return observer_lend(self.s, float(lend_level_j), float(cap_j))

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
