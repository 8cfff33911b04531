"""Named layouts of the float64 state arrays that the compiled kernels update in place.

Each side keeps all its floats in one float64 array: one kernel call updates them all, and
the tank, the two-port observer and the port monitor are views into it (tank.py, tdpa.py,
ports.py). Every layout is declared once below with ``mapping.layout.layout`` as fields
(name, number of floats) in order; the offsets follow from the order, so no two fields
overlap (tests/test_layout.py checks every layout). A kernel indexes with ``LAYOUT.<field>``:
a layout is a NamedTuple of the offsets, which numba freezes into constants (the machine
code of integer literals). A nested layout's fields are flattened (``tank_level``); Python
reads fields by name (``view``, ``offset``, ``run``). A layout extending a side's head keeps
the head's fields at their offsets, so a kernel shared by the modes of a side reads any of
them. The master's plans are a tail: an empty last field at SIZE, of any length.
"""

from __future__ import annotations

from mapping.layout import layout

#: EnergyFlow.s: the energy delivered to the port, and the energy absorbed from it
FLOW = layout("Flow", out_j=1, in_j=1)
#: EnergyTank.s: H, H(0), net port energy, packets sent and received, cut by H_max, H_min, H_max
TANK = layout("Tank", level=1, initial=1, port=1, sent=1, received=1, dissipated=1, min=1,
              max=1)
#: TwoPortObserver.s: E(0), [E_out, E_in], E_pc, G_remote (the newest E_in + η L received),
#: L (lent so far), the remote's newest request total Q and its seq, the loan share η
OBSERVER = layout("Observer", initial=1, flow=FLOW, pc=1, remote_in=1, lent=1, remote_q=1,
                  remote_seq=1, loan_share=1)

#: every master mode (all of the off mode's): the port's energy flow, the hard force limit
#: per fingertip
MASTER = layout("Master", monitor=FLOW, f_max=1)
#: tanks: γ, the tank, the packet filter's counts, the tank-level damping, the predicted cost
#: of the outputs planned but not yet booked, the configuration, then the plans (oldest
#: first, the tail)
MASTER_TANKS = MASTER.extend(
    "MasterTanks", scale=1, tank=TANK, duplicates=1, too_old=1, damping=1, reserved=1, mass=1,
    margin=1, tlc_max=1, desired=1, soft_band=1, plans=0)
#: tdpa: the PC's damping α, the harvesting damping b, the observer, the configuration
MASTER_TDPA = MASTER.extend(
    "MasterTdpa", damping=1, harvest=1, observer=OBSERVER, v_floor=1, alpha_max=1,
    harvest_max=1, harvest_rise=1, lend_level=1, harvest_desired=1, request_level=1,
    soft_band=1)

#: every slave mode (all of the off mode's): the port's energy flow, the impedance damper's
#: energy credited so far, 1 once the previous q is known
SLAVE = layout("Slave", monitor=FLOW, damper=1, has_prev=1)
#: tanks: γ, the tank, the packet filter's counts, |drift|, the configuration
SLAVE_TANKS = SLAVE.extend("SlaveTanks", scale=1, tank=TANK, duplicates=1, too_old=1,
                           drift_rad=1, soft_band=1, recovery=1, step_max=1)
#: tdpa: γ, |drift|, the observer, the configuration
SLAVE_TDPA = SLAVE.extend("SlaveTdpa", scale=1, drift_rad=1, observer=OBSERVER, recovery=1,
                          step_max=1)
