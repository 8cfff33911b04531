"""Unit and property tests of the passivity layer's parts, against independent computation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contract.messages import ObjectFeedback
from passivity import (
    MODES,
    EnergyPacket,
    MasterPassivity,
    PassivityConfig,
    SlavePassivity,
    ledger,
    master_passivity,
    slave_passivity,
)
from passivity.layout import OBSERVER
from passivity.packets import PacketFilter
from passivity.ports import reference_work, zoh_work
from passivity.scaling import affordable_scale
from passivity.tank import EnergyTank
from passivity.tdpa import admittance_pc, impedance_pc

finite = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(a=finite, b=st.floats(0.0, 10.0), budget=st.floats(-1.0, 10.0))
def test_affordable_scale_is_the_largest_affordable(a, b, budget):
    g = affordable_scale(a, b, budget)
    assert 0.0 <= g <= 1.0
    assert g * a + g * g * b <= max(0.0, budget) + 1e-9
    if g < 1.0:  # maximal: a bit more would not be affordable
        g2 = min(1.0, g + 1e-6)
        assert g2 * a + g2 * g2 * b > max(0.0, budget) - 1e-9


def test_reference_work_is_the_spring_energy_change():
    rng = np.random.default_rng(0)
    k = np.diag(rng.uniform(0.5, 3.0, 4))
    e, dq = rng.normal(size=4), rng.normal(size=4)
    v = lambda x: 0.5 * x @ k @ x  # noqa: E731
    assert reference_work(k, e, dq) == pytest.approx(v(e + dq) - v(e))
    assert reference_work(np.diag(k), e, dq) == pytest.approx(v(e + dq) - v(e))


def test_zoh_work():
    f = np.array([[1.0, 2.0, 0.0], [0.0, -1.0, 3.0]])
    p0, p1 = np.zeros((2, 3)), np.array([[0.1, 0.1, 0.0], [0.0, 0.2, -0.1]])
    assert zoh_work(f, p0, p1) == pytest.approx(0.1 + 0.2 - 0.2 - 0.3)


def test_tank_identity_bounds_and_packets():
    t = EnergyTank(0.2, 0.01, 0.5)
    t.exchange_port(0.25)
    t.receive(0.2)  # 0.65 -> bounded to 0.5
    assert t.level_j == 0.5 and t.dissipated_j == pytest.approx(0.15)
    packet = t.send(0.1, 0.1, 1.0)
    assert packet == pytest.approx(0.04)
    assert t.send(0.1, 0.1, 0.001) == 0.001  # capped
    t.exchange_port(-0.3)
    assert t.level_j == pytest.approx(
        t.initial_j + t.port_j + t.received_j - t.sent_j - t.dissipated_j)
    assert t.budget_j() == pytest.approx(t.level_j - 0.01)
    with pytest.raises(ValueError, match="packet"):
        t.receive(-1.0)
    with pytest.raises(ValueError, match="not finite"):
        t.exchange_port(math.nan)


def test_packet_filter_rejects_duplicates_and_replays_accepts_reordered_once():
    f = PacketFilter(window=8)
    assert f.accept(EnergyPacket(0, 0.1)) == 0.1
    assert f.accept(EnergyPacket(0, 0.1)) == 0.0  # held newest message, read again
    assert f.accept(EnergyPacket(2, 0.2)) == 0.2
    assert f.accept(EnergyPacket(1, 0.3)) == 0.3  # reordered: credited late, once
    assert f.accept(EnergyPacket(1, 0.3)) == 0.0  # network duplicate
    assert f.accept(EnergyPacket(0, 0.1)) == 0.0  # replay
    assert f.duplicates == 2
    assert f.accept(EnergyPacket(20, 0.0)) == 0.0 and f.accept(EnergyPacket(5, 9.0)) == 0.0
    assert f.too_old == 1
    assert f.accept(EnergyPacket(21, -1.0)) == 0.0 and f.invalid == 1
    assert f.accept(None) == 0.0
    assert EnergyPacket.of(ObjectFeedback(seq=7, energy_j=0.01)) == EnergyPacket(7, 0.01)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 40), st.floats(0.0, 0.01)), max_size=200))
def test_packet_filter_never_credits_more_than_the_unique_packets(stream):
    sent = {}
    for seq, e in stream:  # a seq always carries the energy it was first sent with
        sent.setdefault(seq, e)
    f = PacketFilter(window=16)
    credited = sum(f.accept(EnergyPacket(seq, sent[seq])) for seq, _ in stream)
    assert credited <= sum(sent.values()) + 1e-12


def test_config_validation_names_the_key():
    with pytest.raises(ValueError, match="passivity.mode"):
        PassivityConfig(mode="wave")
    with pytest.raises(ValueError, match="passivity.beta"):
        PassivityConfig(beta=1.5)
    with pytest.raises(ValueError, match="master_desired_j"):
        PassivityConfig(master_desired_j=0.9)
    with pytest.raises(ValueError, match="tlc_damping_max_ns_per_m"):
        PassivityConfig(tlc_damping_max_ns_per_m=math.inf)


def _master(level_j: float, **kw) -> MasterPassivity:
    m = master_passivity(PassivityConfig(**kw))
    m.tank.level_j = level_j
    return m


def test_master_gamma_scales_force_to_what_the_tank_can_pay():
    dt, mass = 1e-3, PassivityConfig().device_mass_kg
    # no tank-level damping and no soft limit in this test
    m = _master(0.15, master_desired_j=0.01, soft_band_j=0.0)
    p0, v = np.zeros((2, 3)), np.array([[0.1, 0, 0], [-0.1, 0, 0]])
    m.step(np.zeros((2, 3)), p0, v, dt)
    p1 = p0 + v * dt  # moving at 0.1 m/s, forces pushing along the motion: positive work
    f_req = np.array([[10.0, 0, 0], [-10.0, 0, 0]])
    m.tank.level_j = 0.01 + 1e-3  # 1 mJ above H_min
    out = m.step(f_req, p1, v, dt)
    assert 0.0 < out.scale < 1.0
    np.testing.assert_allclose(out.f_Nm, out.scale * f_req)
    # the predicted cost of the applied force is exactly the budget; margin per finger:
    # the change of displacement since the last sample (0.1 mm) + displacement_margin_m
    mu = 0.1 * dt + PassivityConfig().displacement_margin_m
    f = out.f_Nm
    cost = np.sum(f * (v * dt + f * dt * dt / mass)) + 2 * np.linalg.norm(f[0]) * mu
    assert cost == pytest.approx(1e-3, rel=1e-9)
    # a full tank renders the request unchanged
    full = _master(0.15)
    full.step(np.zeros((2, 3)), p0, v, dt)
    assert full.step(f_req, p1, v, dt).scale == 1.0


def test_soft_limit_lowers_gamma_with_the_tank_level():
    """γ <= (H - H_min) / soft_band_j on both sides, also for a request that costs nothing."""
    cfg = PassivityConfig(master_desired_j=0.01)
    m = _master(cfg.tank_min_j + 0.25 * cfg.soft_band_j, master_desired_j=0.01)
    p, f_req = np.zeros((2, 3)), np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    m.step(f_req, p, np.zeros((2, 3)), 1e-3)
    out = m.step(f_req, p, np.zeros((2, 3)), 1e-3)
    assert out.scale == pytest.approx(0.25, rel=1e-9)
    s = slave_passivity(cfg)
    s.tank.level_j = cfg.tank_min_j + 0.5 * cfg.soft_band_j
    k, e = np.array([2.0, 2.0]), np.array([-0.01, 0.0])  # the step relaxes the spring: a credit
    assert s.step(np.array([1e-3, 0.0]), e, np.zeros(2), k).scale == pytest.approx(0.5)


def test_packets_are_credited_by_the_stream_total_once():
    """With totals a message never read (a newer one came in the same cycle) or lost leaves
    its energy to the next one; duplicates, replays and reordered ones credit nothing."""
    f = PacketFilter(window=8)
    assert f.accept(EnergyPacket(0, 0.1, 0.1)) == pytest.approx(0.1)
    assert f.accept(EnergyPacket(3, 0.1, 0.4)) == pytest.approx(0.3)  # 1 and 2 never read
    assert f.remote_sending
    assert f.accept(EnergyPacket(2, 0.1, 0.3)) == 0.0  # reordered: already in seq 3's total
    assert f.accept(EnergyPacket(3, 0.1, 0.4)) == 0.0 and f.accept(EnergyPacket(0, 0.1, 0.1)) == 0.0
    assert f.duplicates == 1
    assert f.accept(EnergyPacket(4, 0.0, 0.4)) == 0.0 and not f.remote_sending  # needs energy
    assert f.credited_j == pytest.approx(0.4)
    msg = ObjectFeedback(seq=7, energy_j=0.01, energy_total_j=0.05)
    assert EnergyPacket.of(msg) == EnergyPacket(7, 0.01, 0.05)


def test_a_side_lends_its_spare_energy_while_the_other_sends_none():
    cfg = PassivityConfig()
    s = slave_passivity(cfg)
    s.tank.level_j = cfg.slave_keep_j  # nothing above its keep level
    s.step(np.zeros(2), np.zeros(2), np.zeros(2), 1.0, packet=EnergyPacket(0, 1e-4, 1e-4))
    returned = s.energy_out_j()  # the master sends: only the excess over the keep level
    assert returned == pytest.approx(cfg.beta * 1e-4)
    s.step(np.zeros(2), np.zeros(2), np.zeros(2), 1.0, packet=EnergyPacket(1, 0.0, 1e-4))
    level = s.tank.level_j
    lent = s.energy_out_j()  # the master sent nothing: it is at or below its keep level
    assert lent == pytest.approx(min(cfg.lend_max_j, cfg.beta * (level - cfg.slave_lend_j)))
    assert s.energy_total_j() == pytest.approx(returned + lent)


def test_master_books_port_energy_and_hard_limits():
    dt = 1e-3
    m = _master(0.15)
    p0, v = np.zeros((2, 3)), np.zeros((2, 3))
    out = m.step(np.array([[20.0, 0, 0], [0, 0, 3.0]]), p0, v, dt)
    assert np.linalg.norm(out.f_Nm[0]) == pytest.approx(12.0)  # Omega.3 limit
    level = m.tank.level_j
    p1 = p0 + np.array([[-1e-4, 0, 0], [0, 0, 2e-4]])
    m.step(np.zeros((2, 3)), p1, v, dt)
    delivered = zoh_work(out.f_Nm, p0, p1)
    assert m.tank.level_j == pytest.approx(level - delivered)
    with pytest.raises(ValueError, match="p_Nm"):
        m.step(np.zeros((2, 3)), np.full((2, 3), np.nan), v, dt)
    with pytest.raises(ValueError, match="same shape"):
        m.step(np.zeros((2, 3)), np.zeros((1, 3)), v, dt)


def test_tank_level_controller_damping():
    kw = {"master_desired_j": 0.1, "tlc_damping_max_ns_per_m": 5.0}
    cfg = PassivityConfig(**kw)
    v = np.array([[0.05, 0, 0], [0, 0.02, 0]])
    for level, expected in [(0.1, 0.0), (0.2, 0.0), (0.055, 2.5), (0.01, 5.0)]:
        m = _master(level, **kw)
        for k in range(3):  # steady motion, so the damping's predicted cost is a credit
            out = m.step(np.zeros((2, 3)), v * k * 1e-3, v, 1e-3)
            m.tank.level_j = level
        # (the level moved by the last sample's port energy, a few µJ, before the decision)
        assert out.damping_ns_per_m == pytest.approx(expected, abs=1e-3)
        np.testing.assert_allclose(out.f_Nm, -out.damping_ns_per_m * v)
        assert out.damping_ns_per_m <= cfg.tlc_damping_max_ns_per_m


def test_tdpa_impedance_pc_dissipates_exactly_the_observed_deficit():
    # (the harvesting damping, which W_m = 0 < W_d would start, is tested on its own)
    cfg = PassivityConfig(mode="tdpa", tdpa_initial_j=0.0, tdpa_harvest_ns_per_m=0.0)
    m = master_passivity(cfg)
    dt, v = 1e-3, np.array([[0.1, 0, 0], [0, -0.1, 0]])
    m.step(np.zeros((2, 3)), np.zeros((2, 3)), v, dt, packet=EnergyPacket(0, 4e-4))
    f_req = np.array([[3.0, 0, 0], [0, -3.0, 0]])  # delivers 3 N * 0.1 m/s * 2 = 0.6 W
    out = m.step(f_req, np.zeros((2, 3)), v, dt)
    deficit = 0.6 * dt - 4e-4
    assert out.damping_ns_per_m == pytest.approx(deficit / (float(np.sum(v * v)) * dt))
    assert m.observer.observer_j == pytest.approx(0.0, abs=1e-15)
    assert m.observer.pc_j == pytest.approx(deficit)
    applied = float(np.sum(out.f_Nm * v)) * dt
    assert applied == pytest.approx(4e-4)  # the device got exactly what the slave put in


def test_tdpa_floor_and_cap():
    assert impedance_pc(1.0, np.full(3, 1e-4), 1e-3, 1e-3, 20.0).alpha_ns_per_m == 0.0
    assert impedance_pc(1.0, np.full(3, 0.1), 1e-3, 1e-3, 20.0).alpha_ns_per_m == 20.0


def test_tdpa_admittance_pc_withholds_exactly_the_deficit():
    cfg = PassivityConfig(mode="tdpa", drift_recovery=0.0, tdpa_initial_j=0.0)
    s = slave_passivity(cfg)
    k = np.array([2.0, 1.0, 3.0])
    q_ref, q = np.array([0.05, -0.02, 0.03]), np.zeros(3)  # a squeezed grasp: e = q_ref - q
    dq = np.array([0.004, 0.0, 0.002])
    full = reference_work(k, q_ref - q, dq)
    s.step(np.zeros(3), q_ref, q, k, packet=EnergyPacket(1, 0.4 * full))
    out = s.step(dq, q_ref, q, k)
    assert 0.0 < out.scale < 1.0
    applied = reference_work(k, q_ref - q, out.dq_ref)
    assert applied == pytest.approx(0.4 * full, rel=1e-9)  # what the master put in, no more
    assert s.observer.observer_j == pytest.approx(0.0, abs=1e-15)
    assert s.observer.pc_j == pytest.approx(full - 0.4 * full, rel=1e-9)  # the deficit
    np.testing.assert_allclose(out.dq_ref, out.scale * dq)  # slowed, never reversed
    pc = admittance_pc(0.0, -1.0, 0.5)  # a step that returns energy needs no correction
    assert pc.scale == 1.0 and pc.dissipation_j == 0.0


def _tdpa(**kw: float) -> tuple[PassivityConfig, MasterPassivity, SlavePassivity]:
    cfg = PassivityConfig(mode="tdpa", **kw)
    return cfg, master_passivity(cfg), slave_passivity(cfg)


def _step(s: SlavePassivity, e: float, dq: float, packet: EnergyPacket | None = None) -> float:
    """One slave update of a unit spring stretched by e, asking for the reference step dq;
    returns the energy the step applied really injected (< 0: the spring gave it back)."""
    out = s.step(np.array([dq]), np.array([e]), np.zeros(1), np.ones(1), packet=packet)
    return reference_work(np.ones(1), np.array([e]), out.dq_ref)


def _spend(s: SlavePassivity, energy_j: float, packet: EnergyPacket | None = None) -> float:
    """A step that injects ``energy_j`` into a relaxed spring (_step)."""
    return _step(s, 0.0, math.sqrt(2.0 * energy_j), packet)


def _sum_j(m: MasterPassivity, s: SlavePassivity, read_by_s: float, read_by_m: float) -> float:
    """W_m + W_s + the energy in flight (each side's G less the newest G the remote has read)
    + what the loans dissipated ((1 - η) L on each side)."""
    return (m.observer.observer_j + s.observer.observer_j
            + (m.observer.given_j - read_by_s) + (s.observer.given_j - read_by_m)
            + m.observer.loan_loss_j + s.observer.loan_loss_j)


def test_tdpa_a_loan_pays_a_request_once_over_the_delay_and_keeps_the_sum():
    """The slave's springs gave the channel 20 mJ (its input: W_m rises above E(0) = W_lend
    once it arrives), then it spent its W: its request Q = G_m received + (W_req - W_s); the
    master lends min(need / η, W - W_lend, cap) per message, need = Q - G_m, so a request
    repeated over a long delay is paid once, the slave receives the share η of it (exactly
    its shortage) and W_m + W_s + in flight + the loans' loss (1 - η) L does not change."""
    cfg, m, s = _tdpa()
    assert _step(s, 0.2, -0.2) == pytest.approx(-0.02)  # relaxed: 20 mJ of input energy
    _spend(s, cfg.tdpa_initial_j - 3e-3)
    assert s.observer.observer_j == pytest.approx(3e-3)
    shortage = cfg.tdpa_request_j - 3e-3
    g_s = s.energy_out_j()  # it lends nothing: G_s = its input energy
    assert g_s == pytest.approx(0.02)
    q = s.energy_total_j()
    assert q == pytest.approx(shortage)
    before = _sum_j(m, s, 0.0, 0.0)
    zero = np.zeros((2, 3))
    totals = []
    for seq in range(100):  # the request in every slave message; no loan has arrived yet
        m.step(zero, zero, zero, 1e-3, packet=EnergyPacket(seq, g_s, q))
        totals.append(m.energy_out_j())
    eta = cfg.tdpa_loan_share
    assert eta < 1.0  # the default loans are lossy
    assert m.observer.lent_j == pytest.approx(shortage / eta)  # once, not once per message
    assert m.observer.loan_loss_j == pytest.approx((1.0 - eta) * shortage / eta)
    assert np.diff([0.0, *totals]).max() <= cfg.tdpa_lend_max_j + 1e-15
    assert m.observer.need_j == pytest.approx(0.0, abs=1e-15)
    assert m.observer.observer_j == pytest.approx(cfg.tdpa_initial_j + g_s - shortage / eta)
    assert _sum_j(m, s, 0.0, g_s) == pytest.approx(before, abs=1e-15)
    # an older request (reordered) or a duplicate is not newer: nothing more is lent
    m.step(zero, zero, zero, 1e-3, packet=EnergyPacket(50, g_s, 10 * q))
    m.step(zero, zero, zero, 1e-3, packet=EnergyPacket(99, g_s, q))
    assert m.energy_out_j() == totals[-1]
    # only the newest master message arrives (the others were lost): all the loans with it
    _step(s, 0.0, 0.0, packet=EnergyPacket(0, totals[-1], m.energy_total_j()))
    assert s.observer.observer_j == pytest.approx(cfg.tdpa_request_j)
    assert _sum_j(m, s, totals[-1], g_s) == pytest.approx(before, abs=1e-15)
    assert s.energy_total_j() == pytest.approx(totals[-1])  # Q = G_m received: no shortage
    # duplicates and replays of old master messages do not credit the loans again
    for seq in (0, 0, 3):
        _step(s, 0.0, 0.0, packet=EnergyPacket(seq, totals[seq], 0.0))
    assert s.observer.observer_j == pytest.approx(cfg.tdpa_request_j)


def test_tdpa_a_loan_never_takes_the_lender_below_its_lend_level():
    cfg, m, s = _tdpa(tdpa_initial_j=0.03, tdpa_request_j=0.02, tdpa_lend_j=0.02,
                      tdpa_lend_max_j=1.0)
    _spend(s, 0.03)  # W_s = 0: the slave asks for 20 mJ, the master has 10 mJ to spare
    q = s.energy_total_j()
    assert q == pytest.approx(0.02)
    zero = np.zeros((2, 3))
    for seq in range(5):
        m.step(zero, zero, zero, 1e-3, packet=EnergyPacket(seq, 0.0, q))
        m.energy_out_j()
        assert m.observer.observer_j >= cfg.tdpa_lend_j - 1e-15
    assert m.observer.lent_j == pytest.approx(0.01)
    with pytest.raises(ValueError, match="tdpa_request_j"):
        PassivityConfig(tdpa_request_j=0.03, tdpa_lend_j=0.02)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(("spend", "relax", "master", "slave", "deliver_m",
                                           "deliver_s", "port")),
                          st.floats(0.0, 0.02), st.integers(0, 50)),
                min_size=1, max_size=120))
def test_tdpa_the_ledger_closes_over_a_lossy_reordering_channel(actions):
    """Random updates and messages, delivered late, out of order, twice or never: at every
    step W_m + W_s + in flight = 2 E(0) - the net energy the two ports received (computed
    here, not read from the layer), W_s never below 0 and no loan below the lend level."""
    cfg, m, s = _tdpa()
    zero, dt = np.zeros((2, 3)), 1e-3
    to_s: list[EnergyPacket] = []  # everything sent, in order
    to_m: list[EnergyPacket] = []
    read_by_s = read_by_m = 0.0
    delivered = 0.0  # net energy into both ports (the slave's springs, the operator)
    for kind, x, k in actions:
        if kind == "spend":
            delivered += _spend(s, x)
        elif kind == "relax":  # the spring gives energy back: input energy of the slave
            delivered += _step(s, 0.2, -10.0 * x)
        elif kind == "port":  # the operator moves the devices against a held force: E_in
            v = np.array([[x, 0.0, 0.0], [0.0, 0.0, 0.0]])
            out = m.step(np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), zero, v, dt)
            delivered += float(np.sum(out.f_Nm * v)) * dt  # as the master books it
        elif kind == "master":
            w = m.observer.observer_j
            to_s.append(EnergyPacket(len(to_s), m.energy_out_j(), m.energy_total_j()))
            assert m.observer.observer_j >= min(w, cfg.tdpa_lend_j) - 1e-15
        elif kind == "slave":
            w = s.observer.observer_j
            to_m.append(EnergyPacket(len(to_m), s.energy_out_j(), s.energy_total_j()))
            assert s.observer.observer_j >= min(w, cfg.tdpa_lend_j) - 1e-15
        elif kind == "deliver_s" and to_s:
            p = to_s[k % len(to_s)]
            delivered += _spend(s, 0.0, packet=p)
            read_by_s = max(read_by_s, p.energy_j)
        elif kind == "deliver_m" and to_m:
            p = to_m[k % len(to_m)]
            m.step(zero, zero, zero, dt, packet=p)
            read_by_m = max(read_by_m, p.energy_j)
        assert s.observer.observer_j >= -1e-12
        assert _sum_j(m, s, read_by_s, read_by_m) == pytest.approx(
            2 * cfg.tdpa_initial_j - delivered, abs=1e-12)


def test_tdpa_master_harvests_operator_work_for_a_slave_in_need():
    """No loans: while the slave needs energy the master damps the fingertips with b ramping
    to b_max; the operator's work against it is booked as master input E_in, b |v|² dt per
    sample, and reaches the slave in G; once G covers the request the damping goes."""
    cfg, m, _ = _tdpa(tdpa_lend_max_j=0.0)
    dt, zero = 1e-3, np.zeros((2, 3))
    v = np.array([[0.02, 0.0, 0.0], [0.0, 0.01, 0.0]])  # 2 and 1 cm/s
    b_max = cfg.tdpa_harvest_ns_per_m
    rate = b_max * dt / cfg.tdpa_harvest_rise_s
    need = 2e-3
    p = np.zeros((2, 3))
    w0 = m.observer.observer_j
    out = m.step(zero, p, v, dt, packet=EnergyPacket(0, 0.0, need))
    k = 1
    while m.observer.given_j < need:
        e_in = m.observer.flow.in_j
        assert out.telemetry["harvest_ns_per_m"] == pytest.approx(min(b_max, k * rate))
        p = p + v * dt
        out = m.step(zero, p, v, dt)
        k += 1
        b = out.telemetry["harvest_ns_per_m"]
        np.testing.assert_allclose(out.f_Nm, -b * v, rtol=1e-12)
        assert m.observer.flow.in_j - e_in == pytest.approx(b * float(np.sum(v * v)) * dt)
    # the drag the operator felt at b_max: 0.2 N at 2 cm/s, 0.1 N at 1 cm/s
    np.testing.assert_allclose(np.linalg.norm(out.f_Nm, axis=1), [0.2, 0.1], rtol=1e-12)
    assert m.observer.observer_j == pytest.approx(w0)  # the energy is the slave's, not W_m
    assert m.observer.flow.out_j == 0.0 and m.observer.pc_j == 0.0
    assert m.energy_out_j() == pytest.approx(m.observer.flow.in_j)  # transmitted in G
    for _ in range(int(round(b_max / rate)) + 1):  # the need is covered: b ramps down
        p = p + v * dt
        out = m.step(zero, p, v, dt)
    assert out.telemetry["harvest_ns_per_m"] == 0.0
    np.testing.assert_array_equal(out.f_Nm, zero)
    # below the velocity floor a fingertip feels nothing
    m.step(zero, p, v, dt, packet=EnergyPacket(1, 0.0, 1.0))
    slow = np.array([[0.02, 0.0, 0.0], [0.0, 0.5 * cfg.tdpa_velocity_floor_m_per_s, 0.0]])
    for _ in range(200):
        out = m.step(zero, p, slow, dt)
    assert out.f_Nm[0, 0] < 0.0 and np.all(out.f_Nm[1] == 0.0)


def test_tdpa_harvest_follows_the_master_observer_below_its_desired_level():
    """Below W_d the master damps with b* = b_max (W_d - W) / (W_d - W_req), like the tanks'
    tank-level controller, and books what it takes as its own PC energy (W_m rises); while
    the slave needs energy and the master has none above W_lend to lend, b* = b_max and the
    energy is the slave's (E_in, in G)."""
    cfg, m, _ = _tdpa()
    dt, zero = 1e-3, np.zeros((2, 3))
    v = np.array([[0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    for _ in range(300):  # W_m = E(0) = W_d and no request: no drag
        out = m.step(zero, zero, v, dt, packet=EnergyPacket(0, 0.0, 0.0))
    assert out.telemetry["harvest_ns_per_m"] == 0.0
    m.observer.s[OBSERVER.lent] += 0.015  # W_m 15 mJ below W_d
    pc0, taken = m.observer.pc_j, 0.0
    for _ in range(300):
        out = m.step(zero, zero, v, dt)
        taken += out.telemetry["harvest_ns_per_m"] * float(np.sum(v * v)) * dt
    w = m.observer.observer_j
    expected = cfg.tdpa_harvest_ns_per_m * (cfg.tdpa_desired_j - w) / (
        cfg.tdpa_desired_j - cfg.tdpa_request_j)
    assert out.telemetry["harvest_ns_per_m"] == pytest.approx(expected, rel=1e-3)
    np.testing.assert_allclose(out.f_Nm, -out.telemetry["harvest_ns_per_m"] * v)
    assert m.observer.pc_j - pc0 == pytest.approx(taken)  # W_m's own: it rose by that
    assert m.observer.flow.in_j == 0.0
    m.step(zero, zero, v, dt, packet=EnergyPacket(1, 0.0, 0.02))  # the slave asks (Q > G_m)
    for _ in range(200):
        out = m.step(zero, zero, v, dt)
    assert out.telemetry["harvest_ns_per_m"] == pytest.approx(cfg.tdpa_harvest_ns_per_m)
    assert m.observer.flow.in_j > 0.0


def test_every_mode_has_a_class_on_each_side():
    for mode in MODES:
        cfg = PassivityConfig(mode=mode)
        assert type(master_passivity(cfg).LAYOUT).__name__.startswith("Master")
        assert type(slave_passivity(cfg).LAYOUT).__name__.startswith("Slave")


def test_slave_tank_pays_exactly_and_drift_is_recovered():
    """The joint-level drift recovery (off by default: the slave's absolute object target
    recovers what the layer withheld) still re-requests the withheld step when enabled."""
    cfg = PassivityConfig(soft_band_j=0.0, drift_recovery=0.05)
    s = slave_passivity(cfg)
    k, q, q_ref = np.array([1.0, 1.0]), np.zeros(2), np.array([0.1, 0.0])
    s.tank.level_j = cfg.tank_min_j + 1e-4
    dq = np.array([0.01, 0.0])  # costs 0.1*0.01 + 0.5*1e-4 = 1.05 mJ > 0.1 mJ
    out = s.step(dq, q_ref, q, k)
    assert 0.0 < out.scale < 1.0
    assert s.tank.level_j == pytest.approx(cfg.tank_min_j, abs=1e-15)
    assert out.telemetry["drift_rad"] == pytest.approx(0.01 * (1 - out.scale))
    s.tank.level_j = 0.15  # energy arrives: the drift is requested back, a share per update
    drift0 = s.drift.norm
    for _ in range(50):
        s.step(np.zeros(2), q_ref, q, k)
    assert s.drift.norm < 0.2 * drift0


@pytest.mark.parametrize("mode", ["tanks", "tdpa", "off"])
def test_slave_damper_credit_is_the_cauchy_schwarz_bound_booked_as_port_input(mode):
    """Σ D_i Δq_i² / T from the measured joints, credited before the step is planned: a
    slave tank at H_min can pay a step once its fingers moved under the damper."""
    cfg = PassivityConfig(mode=mode, soft_band_j=0.0)
    s = slave_passivity(cfg)
    d, k, dt = np.array([0.03, 0.05]), np.array([2.0, 2.0]), 5e-3
    q0, q1 = np.zeros(2), np.array([0.004, -0.002])
    if mode == "tanks":  # (the other modes have no tank)
        s.tank.level_j = cfg.tank_min_j
    s.step(np.zeros(2), q0, q0, k, d_q=d, dt=dt)  # first call: nothing to credit yet
    assert s.damper_j == 0.0
    out = s.step(np.array([1e-4, 0.0]), q1, q1, k, d_q=d, dt=dt)
    credit = (0.03 * 0.004**2 + 0.05 * 0.002**2) / dt
    assert s.damper_j == pytest.approx(credit, rel=1e-12)
    assert out.telemetry["damper_j"] == s.damper_j
    assert out.telemetry["port_in_j"] == pytest.approx(credit, rel=1e-12)
    if mode == "tanks":  # the step (1e-8 J) is paid from the credit
        assert out.scale == 1.0
        assert s.tank.port_j == pytest.approx(credit - 0.5 * 2.0 * 1e-8, rel=1e-9)
    if mode == "tdpa":  # the sample's net input (damper less step), transmitted to the master
        assert s.energy_out_j() == pytest.approx(credit - 0.5 * 2.0 * 1e-8, rel=1e-12)
    with pytest.raises(ValueError, match="d_q"):
        s.step(np.zeros(2), q0, q0, k, d_q=-d, dt=dt)


def test_off_passes_through_with_limits_only():
    m = master_passivity(PassivityConfig(mode="off"))
    f = np.array([[1.0, 2.0, 3.0], [0, 0, 30.0]])
    out = m.step(f, np.zeros((2, 3)), np.ones((2, 3)), 1e-3)
    np.testing.assert_allclose(out.f_Nm[0], f[0])
    assert np.linalg.norm(out.f_Nm[1]) == pytest.approx(12.0)
    assert m.energy_out_j() == 0.0
    s = slave_passivity(PassivityConfig(mode="off"))
    dq = np.array([0.1, -0.2])
    np.testing.assert_array_equal(s.step(dq, dq, np.zeros(2), np.ones(2)).dq_ref, dq)


def test_ledger_from_telemetry():
    cfg = PassivityConfig(master_keep_j=0.02)
    m, s = master_passivity(cfg), slave_passivity(cfg)
    m.step(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), 1e-3)
    packet = EnergyPacket(1, m.energy_out_j())
    assert packet.energy_j == pytest.approx(cfg.packet_max_j)
    os_ = s.step(np.zeros(2), np.zeros(2), np.zeros(2), 1.0, packet=packet)
    s.step(np.zeros(2), np.zeros(2), np.zeros(2), 1.0, packet=EnergyPacket(1, 0.05))  # replay
    s.energy_out_j()
    led = ledger(m.telemetry(), s.telemetry())
    assert led.margin_j == pytest.approx(0.0, abs=1e-12)
    assert led.tanks_j + led.in_flight_or_lost_j <= led.budget_j + 1e-12
    assert os_.scale == 1.0
    with pytest.raises(ValueError, match="tanks"):
        ledger({}, {})
