"""The energy each mode exchanges with the other side through the messages (both sides).

- tanks (two-layer approach, Franken, Stramigioli et al., T-RO 2011): a packet of
  min(β (H - H_keep), cap) leaves the tank with each message, never taking it below H_min
  plus the predicted cost of the output already planned; a received packet is credited once
  per seq (packets.py). ``energy_total_j`` is the energy sent so far, that packet included.
- tdpa (two-port time-domain passivity, tdpa.py): the cumulative G = E_in + L after lending
  the remote what it needs, min(need, W - W_lend, cap); ``energy_total_j`` is the request
  total Q = G_remote + max(0, W_req - W).
- off: nothing.

Each is a mixin of the side classes (master.py, slave.py): it reads the side's ``config``,
``state`` and ``LAYOUT`` and gives ``energy_out_j``, ``energy_total_j`` and ``_credit``,
the energy a packet credits to the side's cycle kernel.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from mapping.jit import warms
from mapping.layout import Layout
from passivity.config import PassivityConfig
from passivity.packets import EnergyPacket, PacketFilter
from passivity.tank import EnergyTank, tank_send
from passivity.tdpa import (
    TwoPortObserver,
    given_j,
    loan_loss_j,
    need_j,
    observer_j,
    observer_lend,
    observer_receive,
    request_total_j,
)


class _Exchange:
    """What the mixins read of the side."""

    LAYOUT: ClassVar[Layout]
    config: PassivityConfig
    state: np.ndarray


class TankExchange(_Exchange):
    """tanks: the side's tank (layout field ``tank``) and the packets of the messages."""

    def _init_exchange(self, keep_j: float, lend_j: float) -> None:
        """keep_j, lend_j: the level this side keeps while the remote sends energy, and
        while it sends none (_keep_level)."""
        c, lay = self.config, self.LAYOUT
        self.keep_j, self.lend_j = keep_j, lend_j
        self.tank = EnergyTank(c.tank_initial_j, c.tank_min_j, c.tank_max_j,
                               self.LAYOUT.view(self.state, "tank"))
        self.packets = PacketFilter(c.seq_window)
        self._duplicates, self._too_old = lay.duplicates, lay.too_old

    def _credit(self, packet: EnergyPacket | None) -> float:
        """The packet's energy for the tank (once per seq, packets.py), J."""
        if packet is None:
            return 0.0
        pk = self.packets
        credit = pk.accept(packet)
        self.state[self._duplicates], self.state[self._too_old] = pk.duplicates, pk.too_old
        return credit

    def _reserved_j(self) -> float:
        """Predicted cost of the output planned but not yet booked, J."""
        return 0.0

    def _keep_level(self) -> tuple[float, float]:
        """The level this side keeps for itself (it sends only its excess) and the packet cap.

        H_keep while the remote side sends energy; while it sends none (it is at or below its
        own keep level: it needs energy) this side lends its energy above H_lend, at most
        lend_max_j per message. A still rendered force needs a small reserve above H_min and
        a still operator refills nothing; a squeezing slave needs the master's energy;
        lending everything at once would only bounce the energy between the tanks over the
        delay.
        """
        c = self.config
        if self.packets.remote_sending:
            return self.keep_j, c.packet_max_j
        return self.lend_j, min(c.packet_max_j, c.lend_max_j)

    def energy_out_j(self) -> float:
        """min(β (H - H_keep), cap), never below H_min plus the cost already planned, J."""
        keep, cap = self._keep_level()
        return self.tank.send(self.config.beta,
                              max(keep, self.tank.min_j + self._reserved_j()), cap)

    def energy_total_j(self) -> float:
        """The energy sent so far, the last packet included (packets.py), J."""
        return self.tank.sent_j


class TdpaExchange(_Exchange):
    """tdpa: the side's two-port observer (layout field ``observer``)."""

    def _init_exchange(self, keep_j: float, lend_j: float) -> None:
        """(keep_j and lend_j are the tanks mode's.)"""
        self.observer = TwoPortObserver(self.config.tdpa_initial_j,
                                        self.LAYOUT.view(self.state, "observer"),
                                        self.config.tdpa_loan_share)

    def _credit(self, packet: EnergyPacket | None) -> float:
        """The observer takes G_remote = (E_in + η L)_remote and its request total Q; the
        kernel is credited nothing."""
        if packet is not None:
            self.observer.receive(packet.energy_j, packet.total_j, packet.seq)
        return 0.0

    def energy_out_j(self) -> float:
        """G = E_in + η L after lending min(need / η, W - W_lend, cap) (tdpa.observer_lend),
        J."""
        return self.observer.lend(self.config.tdpa_lend_j, self.config.tdpa_lend_max_j)

    def energy_total_j(self) -> float:
        """Q = G_remote + max(0, W_req - W) (tdpa.request_total_j), J."""
        return self.observer.request_total_j(self.config.tdpa_request_j)

    def _observer_telemetry(self) -> dict[str, float]:
        """The observer's entries of the telemetry."""
        o = self.observer
        return {"observer_j": o.observer_j, "e_in_j": o.flow.in_j, "e_out_j": o.flow.out_j,
                "e_pc_j": o.pc_j, "remote_in_j": o.remote_in_j, "lent_j": o.lent_j,
                "loan_loss_j": o.loan_loss_j, "need_j": o.need_j}


class NoExchange(_Exchange):
    """off: no energy travels."""

    def _init_exchange(self, keep_j: float, lend_j: float) -> None:
        """(Nothing to set up.)"""

    def _credit(self, packet: EnergyPacket | None) -> float:
        return 0.0

    def energy_out_j(self) -> float:
        return 0.0

    def energy_total_j(self) -> float:
        return 0.0


@warms
def _warm_up() -> None:
    """The tank's and the observer's kernels once, on scratch state."""
    tank_send(EnergyTank(1.0, 0.0, 2.0).s, 0.0, 0.0, 0.0)
    scratch = TwoPortObserver(1.0).s
    for kernel in (observer_j, given_j, loan_loss_j, need_j):
        kernel(scratch)
    observer_receive(scratch, 0.0, 0.0, 0.0)
    observer_lend(scratch, 0.0, 0.0)
    request_total_j(scratch, 0.0)
