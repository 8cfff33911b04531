"""Named layouts of the float64 state arrays that the compiled kernels update in place.

Each side keeps all its floats in one float64 array: one kernel call updates them all, and
the tank, the two-port observer and the port monitor are views into it (tank.py, tdpa.py,
ports.py). Every layout is declared once below as fields (name, number of floats) in order;
the offsets follow from the order, so no two fields overlap (tests/test_passivity_units.py
checks each layout). A kernel indexes with ``LAYOUT.at.<field>``: ``at`` is a NamedTuple of
the offsets, which numba freezes into constants (the machine code of integer literals). Python
reads fields by name (``view``, ``index``, ``run``). A layout extending a side's head keeps
the head's fields at their offsets, so a kernel shared by the modes of a side reads any of them.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Mapping
from typing import Any

import numpy as np


class Layout:
    """Fields of a flat float64 array, each a run of floats (or another layout), in order."""

    def __init__(self, name: str, /, *, tail: str | None = None, **fields: int | Layout) -> None:
        """``tail``: a last field of any length, after ``size`` (the array is made longer)."""
        self.name = name
        self.tail = tail
        self.declared = dict(fields)
        self.fields: dict[str, tuple[int, int]] = {}  # name -> (offset, size)
        self.parts: dict[str, Layout] = {}
        offset = 0
        for field, kind in fields.items():
            size = kind.size if isinstance(kind, Layout) else int(kind)
            if size < 1:
                raise ValueError(f"{name}.{field}: a field holds at least one float")
            if isinstance(kind, Layout):
                self.parts[field] = kind
            self.fields[field] = (offset, size)
            offset += size
        self.size = offset
        names = [*self.fields, *([tail] if tail else [])]
        offsets = [o for o, _ in self.fields.values()] + ([offset] if tail else [])
        self.at: Any = namedtuple(name, names)(*offsets)

    def extend(self, name: str, /, *, tail: str | None = None,
               **fields: int | Layout) -> Layout:
        """This layout's fields at their offsets, then ``fields``."""
        if self.tail:
            raise ValueError(f"{self.name} ends in {self.tail}, of any length")
        return Layout(name, tail=tail, **self.declared, **fields)

    def span(self, path: str) -> tuple[int, int]:
        """(offset, size) of a field, or of a field of a part: "tank.level"."""
        field, _, rest = path.partition(".")
        if field == self.tail and not rest:
            return self.size, 0
        offset, size = self.fields[field]
        if not rest:
            return offset, size
        sub, size = self.parts[field].span(rest)
        return offset + sub, size

    def index(self, path: str) -> int:
        """Offset of a field, or of a field of a part: "tank.level"."""
        return self.span(path)[0]

    def view(self, state: np.ndarray, path: str) -> np.ndarray:
        """The floats of one field (a view into ``state``)."""
        offset, size = self.span(path)
        return state[offset:offset + size]

    def new(self, tail_size: int = 0, values: Mapping[str, float] | None = None) -> np.ndarray:
        """A zero state of this layout, with ``tail_size`` floats of the tail and ``values``
        (field path -> value, e.g. "tank.level") set."""
        state = np.zeros(self.size + tail_size)
        for path, value in (values or {}).items():
            state[self.index(path)] = value
        return state

    def run(self, state: np.ndarray, *paths: str) -> np.ndarray:
        """The view of ``state`` over the floats ``paths`` name, which must be consecutive
        single floats in this order (a telemetry reads them with one ``tolist``)."""
        start = self.index(paths[0])
        if [self.span(path) for path in paths] != [(start + i, 1) for i in range(len(paths))]:
            raise ValueError(f"{self.name}: {', '.join(paths)} are not consecutive floats")
        return state[start:start + len(paths)]


#: EnergyFlow.s: the energy delivered to the port, and the energy absorbed from it
FLOW = Layout("Flow", out_j=1, in_j=1)
#: EnergyTank.s: H, H(0), net port energy, packets sent and received, cut by H_max, H_min, H_max
TANK = Layout("Tank", level=1, initial=1, port=1, sent=1, received=1, dissipated=1, min=1,
              max=1)
#: TwoPortObserver.s: E(0), [E_out, E_in], E_pc, G_remote (the newest E_in + η L received),
#: L (lent so far), the remote's newest request total Q and its seq, the loan share η
OBSERVER = Layout("Observer", initial=1, flow=FLOW, pc=1, remote_in=1, lent=1, remote_q=1,
                  remote_seq=1, loan_share=1)

#: every master mode (all of the off mode's): the port's energy flow, the hard force limit
#: per fingertip
MASTER = Layout("Master", monitor=FLOW, f_max=1)
#: tanks: γ, the tank, the packet filter's counts, the tank-level damping, the predicted cost
#: of the outputs planned but not yet booked, the configuration, then the plans (oldest first)
MASTER_TANKS = MASTER.extend(
    "MasterTanks", scale=1, tank=TANK, duplicates=1, too_old=1, damping=1, reserved=1, mass=1,
    margin=1, tlc_max=1, desired=1, soft_band=1, tail="plans")
#: tdpa: the PC's damping α, the harvesting damping b, the observer, the configuration
MASTER_TDPA = MASTER.extend(
    "MasterTdpa", damping=1, harvest=1, observer=OBSERVER, v_floor=1, alpha_max=1,
    harvest_max=1, harvest_rise=1, lend_level=1, harvest_desired=1, request_level=1,
    soft_band=1)

#: every slave mode (all of the off mode's): the port's energy flow, the impedance damper's
#: energy credited so far, 1 once the previous q is known
SLAVE = Layout("Slave", monitor=FLOW, damper=1, has_prev=1)
#: tanks: γ, the tank, the packet filter's counts, |drift|, the configuration
SLAVE_TANKS = SLAVE.extend("SlaveTanks", scale=1, tank=TANK, duplicates=1, too_old=1,
                           drift_rad=1, soft_band=1, recovery=1, step_max=1)
#: tdpa: γ, |drift|, the observer, the configuration
SLAVE_TDPA = SLAVE.extend("SlaveTdpa", scale=1, drift_rad=1, observer=OBSERVER, recovery=1,
                          step_max=1)

LAYOUTS = (FLOW, TANK, OBSERVER, MASTER, MASTER_TANKS, MASTER_TDPA, SLAVE, SLAVE_TANKS,
           SLAVE_TDPA)
