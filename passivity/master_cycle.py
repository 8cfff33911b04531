"""One master cycle of the passivity layer: a compiled kernel per mode (master.py).

Port: the energy the devices exchanged with the operator over the last sample, from the
forces really rendered and the measured displacement (ports.zoh_work_into). Then per mode
(``master_tanks``, ``master_tdpa``, ``master_off``):

- tanks: γ f_req + f_TLC with predicted cost <= H - H_min (two-layer approach, Franken,
  Stramigioli et al., T-RO 2011): the cost of a force f_i held over the next sample on a
  device of mass >= m is c_i = f_iᵀ(Δp_i + (f_i - f_held,i) dt²/m) + |f_i| μ_i, predicted
  from the last displacement Δp = p(k) - p(k-1), the change of the force's own acceleration
  of the device, and the margin μ = |Δp(k) - Δp(k-1)| + displacement_margin_m for the rest.
  With f = γ g + h (g the request, h the tank-level damping) c_i is bounded by
  c0_i + γ a_i + γ² b_i and Σ max(0, c_i) <= budget is solved for the largest γ
  (scaling.scale_for). The budget is H - H_min less the planned costs of the last
  ``latency_samples`` forces, which may still be on their way to the devices.
- tdpa: impedance-type PC, f = f_req - α v dissipating the observed deficit (two-port PC,
  tdpa.py). α = deficit / (|v|² dt), zero below the velocity floor and capped, so it cannot
  spike; a deficit it could not dissipate stays in W and is dissipated later. Then the
  harvesting damping, the tanks' tank-level controller in two-port form: h_i = -b v_i on
  every fingertip faster than the velocity floor, b ramped at b_max / rise toward
  b* = b_max max(clip((W_d - W) / (W_d - W_req), 0, 1),
  [need > 0] clip((W_lend + band - W) / band, 0, 1)): in proportion to W below W_d, and
  fully while the slave needs energy not yet on its way (tdpa.need_j) that the master has
  no W above W_lend to lend. The operator's work against it, b |v_i|² dt per sample, is
  port energy: the master's input E_in, transmitted to the slave in G, while the slave needs
  it; else the layer's dissipation at the port, booked in E_pc like the PC's (W rises).
- off: the request, each row within the hard limit.
"""

from __future__ import annotations

import math

import numpy as np

from mapping.jit import njit
from passivity.layout import FLOW, MASTER, MASTER_TANKS, MASTER_TDPA, OBSERVER, TANK
from passivity.ports import flow_add, zoh_work_into
from passivity.rows import all_finite, clip_row, row_norm
from passivity.scaling import scale_for
from passivity.status import Status
from passivity.tank import tank_budget, tank_exchange, tank_receive
from passivity.tdpa import commit, deficit_j, impedance_alpha, need_j, observer_j

M, MT, MD = MASTER, MASTER_TANKS, MASTER_TDPA
O, T = OBSERVER, TANK
FLOW_SIZE, TANK_SIZE, OBSERVER_SIZE = FLOW.SIZE, TANK.SIZE, OBSERVER.SIZE

# layout of the memory (5, ports, components): previous p, previous Δp, previous output,
# this Δp, this tank-level damping force
P_PREV, DP_PREV, F_PREV, DP, H = range(5)

_ROWS = "float64[:, ::1]"
#: the signature of the three cycle kernels (f_req, p, v, f_held, dt, credit, mem, state, f)
SIGNATURE = (f"int64({_ROWS}, {_ROWS}, {_ROWS}, {_ROWS}, float64, float64, "
             f"float64[:, :, ::1], float64[::1], {_ROWS})")


@njit(f"int64({_ROWS}, {_ROWS}, {_ROWS}, {_ROWS})", cache=True)
def master_inputs(f_req: np.ndarray, p: np.ndarray, v: np.ndarray, f_held: np.ndarray) -> int:
    """OK when the inputs are rows of one shape, finite; else SHAPE or NOT_FINITE. The
    explicit signature takes C-contiguous float64 rows only (other arguments raise
    TypeError: the layer converts them)."""
    if f_req.shape != p.shape or v.shape != p.shape or f_held.shape != p.shape:
        return Status.SHAPE
    return Status.OK if all_finite(f_req, p, v, f_held) else Status.NOT_FINITE


@njit(cache=True)
def _book_port(f_req: np.ndarray, p: np.ndarray, v: np.ndarray, f_held: np.ndarray,
               mem: np.ndarray, state: np.ndarray, f: np.ndarray) -> tuple[int, float]:
    """Check the inputs, then Δp = p(k) - p(k-1) into mem[DP] and the held forces' work
    ΔE = Σ_i f_held,iᵀ Δp_i booked in the port monitor (layout.MASTER). Returns (status, ΔE);
    nothing is booked unless the status is OK."""
    checked = master_inputs(f_req, p, v, f_held)
    if checked != Status.OK:
        return checked, 0.0
    if mem.shape[1:] != p.shape or f.shape != p.shape:
        return Status.SHAPE, 0.0
    delivered = zoh_work_into(f_held, mem[P_PREV], p, mem[DP])
    if not math.isfinite(delivered):
        return Status.PORT_NOT_FINITE, delivered
    flow_add(state[M.monitor:M.monitor + FLOW_SIZE], delivered)
    return Status.OK, delivered


@njit(cache=True)
def _limited(f_req: np.ndarray, f_max: float, f: np.ndarray) -> None:
    """f = the request, each row within the hard limit."""
    for i in range(f.shape[0]):
        f[i] = f_req[i]
        clip_row(f, i, f_max)


@njit(cache=True)
def _remember(p: np.ndarray, f: np.ndarray, mem: np.ndarray) -> None:
    """This sample's p, Δp and output become the previous ones."""
    mem[P_PREV] = p
    mem[DP_PREV] = mem[DP]
    mem[F_PREV] = f


@njit(cache=True)
def _tank_force(f_req: np.ndarray, dp: np.ndarray, dp_prev: np.ndarray, v: np.ndarray,
                dt: float, f_held: np.ndarray, h: np.ndarray, state: np.ndarray,
                tank: np.ndarray, f: np.ndarray) -> tuple[float, float]:
    """f = γ g + h within the budget (module docstring); returns (damping, γ). The plans
    (layout.MASTER_TANKS) hold the costs of the last outputs, oldest first (zero before
    there were any): the oldest has been booked by now and leaves."""
    desired, h_min = state[MT.desired], tank[T.min]
    span = max(desired - h_min, 1e-12)
    damping = state[MT.tlc_max] * min(1.0, max(0.0, (desired - tank[T.level]) / span))
    f_max, mu0, w = state[M.f_max], state[MT.margin], dt * dt / state[MT.mass]
    n, d = f_req.shape
    terms = np.empty((5, n))
    lin, quad, a, b, c0 = terms[0], terms[1], terms[2], terms[3], terms[4]
    for i in range(n):
        for j in range(d):
            h[i, j] = -damping * v[i, j]
        h_norm = clip_row(h, i, f_max)
        f[i] = f_req[i]  # g, the request within what the damping leaves of the limit
        g_norm = clip_row(f, i, max(0.0, f_max - h_norm))
        m2 = 0.0
        for j in range(d):
            ddp = dp[i, j] - dp_prev[i, j]
            m2 += ddp * ddp
        mu = math.sqrt(m2) + mu0
        h_drift = h_h = g_toward = g_g = 0.0
        for j in range(d):
            drift = dp[i, j] - w * f_held[i, j]
            h_drift += h[i, j] * drift
            h_h += h[i, j] * h[i, j]
            g_toward += f[i, j] * (drift + 2.0 * w * h[i, j])
            g_g += f[i, j] * f[i, j]
        lin[i] = h_drift + h_norm * mu
        quad[i] = w * h_h
        a[i] = g_toward + g_norm * mu
        b[i] = w * g_g
        c0[i] = lin[i] + quad[i]
    plans = state[MT.plans:]
    last = plans.shape[0] - 1
    planned = 0.0
    for k in range(last):
        plans[k] = plans[k + 1]
        planned += plans[k]
    budget = max(0.0, tank_budget(tank) - planned)
    c0_pos = 0.0
    for i in range(n):
        c0_pos += max(0.0, c0[i])
    cost = 0.0
    if c0_pos > budget:  # damping alone is too dear
        c0[:] = 0.0
        shrink = scale_for(lin, quad, c0, budget)
        for i in range(n):
            for j in range(d):
                f[i, j] = shrink * h[i, j]
            cost += max(0.0, shrink * (lin[i] + shrink * quad[i]))
        damping, scale = shrink * damping, 0.0
    else:
        scale = scale_for(a, b, c0, budget)
        band = state[MT.soft_band]
        if band > 0.0:
            scale = min(scale, min(1.0, tank_budget(tank) / band))
        for i in range(n):
            for j in range(d):
                f[i, j] = scale * f[i, j] + h[i, j]
            cost += max(0.0, c0[i] + scale * (a[i] + scale * b[i]))
    plans[last] = cost
    planned = 0.0
    for k in range(last + 1):
        planned += plans[k]
    state[MT.reserved] = planned
    return damping, scale


@njit(SIGNATURE, cache=True)
def master_tanks(f_req: np.ndarray, p: np.ndarray, v: np.ndarray, f_held: np.ndarray,
                 dt: float, credit_j: float, mem: np.ndarray, state: np.ndarray,
                 f: np.ndarray) -> int:
    """tanks: book the last sample's port energy in the tank, credit ``credit_j`` and write
    γ f_req + f_TLC into ``f``; updates mem and state (layout.MASTER_TANKS) in place.
    Returns a status (nothing changed unless OK or BELOW_ZERO)."""
    status, delivered = _book_port(f_req, p, v, f_held, mem, state, f)
    if status != Status.OK:
        return status
    tank = state[MT.tank:MT.tank + TANK_SIZE]
    if tank_exchange(tank, -delivered):
        status = Status.BELOW_ZERO
    tank_receive(tank, credit_j)
    damping, scale = _tank_force(f_req, mem[DP], mem[DP_PREV], v, dt, f_held, mem[H], state,
                                 tank, f)
    _remember(p, f, mem)
    state[MT.scale] = scale
    state[MT.damping] = damping
    return status


@njit(cache=True)
def _harvest_damping(observer: np.ndarray, dt: float, state: np.ndarray) -> float:
    """b, ramped at most b_max dt / rise per cycle (a damping that appears and vanishes
    smoothly) toward b* = b_max max(clip((W_d - W) / (W_d - W_req), 0, 1),
    [need > 0] clip((W_lend + band - W) / band, 0, 1)) (band: the soft band; none, a step at
    W_lend): a master that keeps W_d and can still lend what the slave asks adds no drag,
    N·s/m."""
    b_max, rise = state[MD.harvest_max], state[MD.harvest_rise]
    w = observer_j(observer)
    span = state[MD.harvest_desired] - state[MD.request_level]
    target = 0.0
    if span > 0.0:
        target = b_max * min(1.0, max(0.0, (state[MD.harvest_desired] - w) / span))
    if need_j(observer) > 0.0:
        room = state[MD.lend_level] - w
        band = state[MD.soft_band]
        if band > 0.0:
            target = max(target, b_max * min(1.0, max(0.0, (room + band) / band)))
        elif room >= 0.0:
            target = b_max
    b = state[MD.harvest]
    rate = b_max * dt / rise if rise > 0.0 else b_max
    b += min(rate, max(-rate, target - b))
    b = min(b_max, max(0.0, b))
    state[MD.harvest] = b
    return b


@njit(cache=True)
def _tdpa_force(f: np.ndarray, v: np.ndarray, dt: float, observer: np.ndarray,
                state: np.ndarray) -> float:
    """f (the limited request) -> f - α v, limited again; books the observer; then the
    harvesting damping -b v on every row faster than the velocity floor (and within the
    force limit), its b |v_i|² dt booked as input energy E_in while the slave needs it, as
    E_pc otherwise; returns α."""
    f_max, v_floor, alpha_max = state[M.f_max], state[MD.v_floor], state[MD.alpha_max]
    n, d = f.shape
    fv = v2 = 0.0
    for i in range(n):
        for j in range(d):
            fv += f[i, j] * v[i, j]
            v2 += v[i, j] * v[i, j]
    delivered = fv * dt
    alpha = impedance_alpha(deficit_j(observer, delivered), v2, dt, v_floor, alpha_max)
    dissipated = 0.0
    row = np.empty((1, d))
    for i in range(n):
        for j in range(d):
            row[0, j] = f[i, j] - alpha * v[i, j]
        clip_row(row, 0, f_max)
        for j in range(d):
            dissipated -= (row[0, j] - f[i, j]) * v[i, j]
            f[i, j] = row[0, j]
    commit(observer, delivered, dissipated * dt)
    b = _harvest_damping(observer, dt, state)
    harvested = 0.0
    if b > 0.0:
        for i in range(n):
            vi2 = 0.0
            for j in range(d):
                vi2 += v[i, j] * v[i, j]
                row[0, j] = f[i, j] - b * v[i, j]
            if vi2 >= v_floor * v_floor and row_norm(row, 0) <= f_max:
                for j in range(d):
                    f[i, j] = row[0, j]
                harvested += b * vi2 * dt
    if harvested > 0.0:
        if need_j(observer) > 0.0:  # the slave's: input energy, transmitted in G
            flow_add(observer[O.flow:O.flow + FLOW_SIZE], -harvested)
        else:  # the master's own reserve: dissipation by the layer, like the PC's
            observer[O.pc] += harvested
    return alpha


@njit(SIGNATURE, cache=True)
def master_tdpa(f_req: np.ndarray, p: np.ndarray, v: np.ndarray, f_held: np.ndarray,
                dt: float, credit_j: float, mem: np.ndarray, state: np.ndarray,
                f: np.ndarray) -> int:
    """tdpa: book the last sample's port energy and write the limited request with the
    impedance PC and the harvesting damping into ``f`` (``credit_j`` is not used: the
    observer takes G_remote from the packet); updates mem and state (layout.MASTER_TDPA) in
    place. Returns a status (nothing changed unless OK)."""
    status, _ = _book_port(f_req, p, v, f_held, mem, state, f)
    if status != Status.OK:
        return status
    _limited(f_req, state[M.f_max], f)
    observer = state[MD.observer:MD.observer + OBSERVER_SIZE]
    state[MD.damping] = _tdpa_force(f, v, dt, observer, state)
    _remember(p, f, mem)
    return status


@njit(SIGNATURE, cache=True)
def master_off(f_req: np.ndarray, p: np.ndarray, v: np.ndarray, f_held: np.ndarray,
               dt: float, credit_j: float, mem: np.ndarray, state: np.ndarray,
               f: np.ndarray) -> int:
    """off: book the last sample's port energy (observed only) and write the request, each
    row within the hard limit, into ``f``; updates mem and state (layout.MASTER) in place.
    Returns a status (nothing changed unless OK)."""
    status, _ = _book_port(f_req, p, v, f_held, mem, state, f)
    if status == Status.OK:
        _limited(f_req, state[M.f_max], f)
        _remember(p, f, mem)
    return status
