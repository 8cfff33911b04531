"""One reference update of the slave's passivity layer: a compiled kernel per mode (slave.py).

Port: the joint impedance τ = K (q_ref - q) - D q̇. Its damper took at least
Σ_i D_i (q_i(k) - q_i(k-1))² / T from the hand over the mapping period T (Cauchy–Schwarz,
∫ q̇² dt ≥ (∫ q̇ dt)² / T), booked as port input first (Ferraguti et al., ICRA 2013); a
reference step Δ injects ΔV = (q_ref - q)ᵀ K Δ + ½ Δᵀ K Δ into the spring (ports.py). The
request (plus the drift recovery, drift.py) is clipped to the joint range first, so the step
applied is the one paid for. Then per mode (``slave_tanks``, ``slave_tdpa``, ``slave_off``):

- tanks: the largest γ with γ τᵀΔ + ½ γ² ΔᵀKΔ <= H - H_min, and γ <= (H - H_min) / soft band
  (two-layer approach, Franken, Stramigioli et al., T-RO 2011);
- tdpa: admittance-type PC on the port's net energy over the sample (the spring step less
  the damper's take, so a sample whose damper took what its step injects delivers nothing),
  the step slowed so the channel never delivers more than W (tdpa.admittance_scale);
- off: the step within the joint range (no drift recovery).
"""

from __future__ import annotations

import math

import numpy as np

from mapping.jit import njit
from passivity.drift import drift_record, drift_request
from passivity.layout import FLOW, OBSERVER, SLAVE, SLAVE_TANKS, SLAVE_TDPA, TANK
from passivity.ports import flow_add, spring_terms
from passivity.rows import all_finite
from passivity.scaling import scale_for_one
from passivity.status import Status
from passivity.tank import tank_budget, tank_exchange, tank_receive
from passivity.tdpa import admittance_scale, commit, deficit_j, observer_j

S, ST, SD = SLAVE, SLAVE_TANKS, SLAVE_TDPA
FLOW_SIZE, TANK_SIZE, OBSERVER_SIZE = FLOW.SIZE, TANK.SIZE, OBSERVER.SIZE

_VEC = "float64[::1]"
#: the signature of the three cycle kernels (dq_req, q_ref, q, k_q, q_min, q_max, d_q, dt,
#: credit, state, drift, q_prev, dq)
SIGNATURE = (f"int64({_VEC}, {_VEC}, {_VEC}, {_VEC}, {_VEC}, {_VEC}, {_VEC}, float64, "
             f"float64, {_VEC}, {_VEC}, {_VEC}, {_VEC})")


@njit(f"int64({_VEC}, {_VEC}, {_VEC}, {_VEC}, {_VEC}, {_VEC}, {_VEC}, {_VEC})", cache=True)
def slave_inputs(dq_req: np.ndarray, q_ref: np.ndarray, q: np.ndarray, k_q: np.ndarray,
                 q_min: np.ndarray, q_max: np.ndarray, d_q: np.ndarray,
                 state: np.ndarray) -> int:
    """OK when the inputs describe the same n joints (k_q: n or n·n values; q_min, q_max:
    n or none; d_q: n or none, or anything before q_prev is known) and the first four are
    finite; else SHAPE or NOT_FINITE. The explicit signature takes C-contiguous float64
    vectors only (other arguments raise TypeError: the layer converts them)."""
    n = dq_req.shape[0]
    if (q_ref.shape[0] != n or q.shape[0] != n
            or (k_q.shape[0] != n and k_q.shape[0] != n * n)
            or (q_min.shape[0] != n and q_min.shape[0] != 0)
            or (q_max.shape[0] != n and q_max.shape[0] != 0)
            or (state[S.has_prev] > 0.0 and d_q.shape[0] != n and d_q.shape[0] != 0)):
        return Status.SHAPE
    return Status.OK if all_finite(dq_req, q_ref, q, k_q) else Status.NOT_FINITE


@njit(cache=True)
def _inputs(dq_req: np.ndarray, q_ref: np.ndarray, q: np.ndarray, k_q: np.ndarray,
            q_min: np.ndarray, q_max: np.ndarray, d_q: np.ndarray, state: np.ndarray,
            q_prev: np.ndarray, dq: np.ndarray) -> int:
    """slave_inputs, and SHAPE unless q_prev and dq hold n joints too."""
    checked = slave_inputs(dq_req, q_ref, q, k_q, q_min, q_max, d_q, state)
    n = dq_req.shape[0]
    if checked == Status.OK and (q_prev.shape[0] != n or dq.shape[0] != n):
        return Status.SHAPE
    return checked


@njit(cache=True)
def _book_damper(q: np.ndarray, d_q: np.ndarray, dt: float, state: np.ndarray,
                 q_prev: np.ndarray) -> tuple[int, bool, float]:
    """Credit the lower bound Σ D_i Δq_i² / dt of the impedance damper's energy (once a
    previous q is known and D is given) to the port monitor and the damper's total
    (layout.SLAVE); q_prev = q. Returns (status, whether it was booked, the energy booked):
    tanks take it now, tdpa nets it with this sample's spring energy (one port, one sample)."""
    has_prev = state[S.has_prev] > 0.0
    state[S.has_prev] = 1.0
    booked = has_prev and d_q.shape[0] > 0
    status, step_energy = Status.OK, 0.0
    if booked:
        for i in range(q.shape[0]):
            if not math.isfinite(d_q[i]):
                status = Status.DAMPING_NOT_FINITE
        for i in range(q.shape[0]):
            if status == Status.OK and not d_q[i] >= 0.0:
                status = Status.DAMPING_INVALID
        if status == Status.OK and not dt > 0.0:
            status = Status.DAMPING_INVALID
        for i in range(q.shape[0]):
            step = q[i] - q_prev[i]
            step_energy += d_q[i] * step * step
    q_prev[:] = q
    if status != Status.OK or not booked:
        return status, False, 0.0
    absorbed = step_energy / dt
    state[S.damper] += absorbed
    flow_add(state[S.monitor:S.monitor + FLOW_SIZE], -absorbed)
    return status, True, absorbed


@njit(cache=True)
def _within_range(q_ref: np.ndarray, q_min: np.ndarray, q_max: np.ndarray,
                  request: np.ndarray) -> None:
    """The part of the step inside the joint range (q_min, q_max: empty when not given)."""
    if q_min.shape[0] > 0 or q_max.shape[0] > 0:
        for i in range(request.shape[0]):
            x = q_ref[i] + request[i]
            if q_min.shape[0] > 0 and x < q_min[i]:
                x = q_min[i]
            if q_max.shape[0] > 0 and x > q_max[i]:
                x = q_max[i]
            request[i] = x - q_ref[i]


@njit(cache=True)
def _request(dq_req: np.ndarray, drift: np.ndarray, recovery: float, step_max: float,
             q_ref: np.ndarray, q_min: np.ndarray, q_max: np.ndarray) -> np.ndarray:
    """The requested step plus the drift recovery, inside the joint range."""
    request = np.empty(dq_req.shape[0])
    drift_request(drift, recovery, step_max, dq_req, request)
    _within_range(q_ref, q_min, q_max, request)
    return request


@njit(SIGNATURE, cache=True)
def slave_tanks(dq_req: np.ndarray, q_ref: np.ndarray, q: np.ndarray, k_q: np.ndarray,
                q_min: np.ndarray, q_max: np.ndarray, d_q: np.ndarray, dt: float,
                credit_j: float, state: np.ndarray, drift: np.ndarray, q_prev: np.ndarray,
                dq: np.ndarray) -> int:
    """tanks: credit ``credit_j`` and the damper to the tank, plan γ times the step into
    ``dq`` and pay it; updates state (layout.SLAVE_TANKS), drift and q_prev in place. k_q
    flat (ports.spring_terms); q_min, q_max, d_q empty when not given. Returns a status
    (nothing changed if it is SHAPE or NOT_FINITE)."""
    status = _inputs(dq_req, q_ref, q, k_q, q_min, q_max, d_q, state, q_prev, dq)
    if status == Status.OK and drift.shape[0] != dq.shape[0]:
        status = Status.SHAPE
    if status != Status.OK:
        return status
    tank = state[ST.tank:ST.tank + TANK_SIZE]
    e = q_ref - q
    tank_receive(tank, credit_j)
    status, booked, absorbed = _book_damper(q_ref - e, d_q, dt, state, q_prev)
    if status != Status.OK:
        return status
    if booked and tank_exchange(tank, absorbed):
        status = Status.BELOW_ZERO
    request = _request(dq_req, drift, state[ST.recovery], state[ST.step_max], q_ref, q_min,
                       q_max)
    tau_dq, quad = spring_terms(k_q, e, request)
    scale = scale_for_one(tau_dq, quad, tank_budget(tank))
    band = state[ST.soft_band]
    if band > 0.0:
        scale = min(scale, min(1.0, tank_budget(tank) / band))
    delivered = scale * (tau_dq + scale * quad)
    for i in range(dq.shape[0]):
        dq[i] = scale * request[i]
    state[ST.drift_rad] = drift_record(drift, dq_req, dq)
    flow_add(state[S.monitor:S.monitor + FLOW_SIZE], delivered)
    if tank_exchange(tank, -delivered):
        status = Status.BELOW_ZERO
    state[ST.scale] = scale
    return status


@njit(SIGNATURE, cache=True)
def slave_tdpa(dq_req: np.ndarray, q_ref: np.ndarray, q: np.ndarray, k_q: np.ndarray,
               q_min: np.ndarray, q_max: np.ndarray, d_q: np.ndarray, dt: float,
               credit_j: float, state: np.ndarray, drift: np.ndarray, q_prev: np.ndarray,
               dq: np.ndarray) -> int:
    """tdpa: book the damper, plan the step slowed by the admittance PC into ``dq``
    (``credit_j`` is not used: the observer takes G_remote from the packet); updates state
    (layout.SLAVE_TDPA), drift and q_prev in place. Arguments and status as slave_tanks."""
    status = _inputs(dq_req, q_ref, q, k_q, q_min, q_max, d_q, state, q_prev, dq)
    if status == Status.OK and drift.shape[0] != dq.shape[0]:
        status = Status.SHAPE
    if status != Status.OK:
        return status
    observer = state[SD.observer:SD.observer + OBSERVER_SIZE]
    e = q_ref - q
    status, _, absorbed = _book_damper(q_ref - e, d_q, dt, state, q_prev)
    if status != Status.OK:
        return status
    request = _request(dq_req, drift, state[SD.recovery], state[SD.step_max], q_ref, q_min,
                       q_max)
    tau_dq, quad = spring_terms(k_q, e, request)
    net = tau_dq + quad - absorbed  # the port's net energy over the sample
    scale = 1.0
    if deficit_j(observer, net) <= 0.0:
        commit(observer, net, 0.0)
    else:
        scale, withheld = admittance_scale(max(0.0, observer_j(observer)) + absorbed,
                                           tau_dq, quad)
        commit(observer, net, withheld)
    for i in range(dq.shape[0]):
        dq[i] = scale * request[i]
    state[SD.drift_rad] = drift_record(drift, dq_req, dq)
    lin, quad = spring_terms(k_q, e, dq)
    flow_add(state[S.monitor:S.monitor + FLOW_SIZE], lin + quad)
    state[SD.scale] = scale
    return status


@njit(SIGNATURE, cache=True)
def slave_off(dq_req: np.ndarray, q_ref: np.ndarray, q: np.ndarray, k_q: np.ndarray,
              q_min: np.ndarray, q_max: np.ndarray, d_q: np.ndarray, dt: float,
              credit_j: float, state: np.ndarray, drift: np.ndarray, q_prev: np.ndarray,
              dq: np.ndarray) -> int:
    """off: book the damper and the step (observed only), the request inside the joint range
    into ``dq``; updates state (layout.SLAVE) and q_prev in place (``credit_j`` and
    ``drift`` are not used). Status as slave_tanks."""
    status = _inputs(dq_req, q_ref, q, k_q, q_min, q_max, d_q, state, q_prev, dq)
    if status != Status.OK:
        return status
    e = q_ref - q
    status, _, _ = _book_damper(q_ref - e, d_q, dt, state, q_prev)
    if status != Status.OK:
        return status
    dq[:] = dq_req
    _within_range(q_ref, q_min, q_max, dq)
    lin, quad = spring_terms(k_q, e, dq)
    flow_add(state[S.monitor:S.monitor + FLOW_SIZE], lin + quad)
    return status
