"""The delay / loss matrix against the real nodes in the lockstep runner.

Cells: round-trip delay {0, 50, 200, 400, 800} ms with ±20 % jitter (uniform, one-way delay
and jitter are half of these), loss {0, 5, 20, 50} %, a 300 ms outage, 1 % duplicated and
1 % reordered messages; scenarios: the held cube (scenarios/hold.toml) and a stiff squeeze
(scenarios/squeeze.toml with a doubled squeeze gain, held closed for the last 2.5 s).

Checked at every master sample: the energy ledger with the energy in flight taken from the
wire (the messages the runner published), each tank within [0, H_max], forces within the
device limit and finite; at the end: no growing oscillation in the sustained squeeze, and the
master's port energy equals the work recomputed here from the devices' own states. With
``mode = "off"`` at least one delayed cell produces energy or oscillates.

Transparency degrades gracefully (``check_graceful``): the rendered-force error against the
no-delay run stays below half of its mean force sum and the tracking RMS below 8 mm.

CI runs a representative subset; ``TELEOP_FULL_MATRIX=1`` runs every cell (about 5 min) and
prints the per-cell table (tracking RMS and rendered-force error against the no-delay run):
``TELEOP_FULL_MATRIX=1 .venv/bin/pytest tests/test_passivity_matrix.py -s -q``.

The nodes are the product's own (teleop_app.system.build_nodes with ``passivity.mode`` set);
``mode = "off"`` runs the layer in its "off" mode (forces only limited, exactly as without a
layer), so that the port energy is still observed.
"""

from __future__ import annotations

import functools
import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pytest

from contract.messages import DeviceState, ObjectCommand, ObjectFeedback
from passivity import PassivityConfig
from teleop_app.expectations import SlaveFrame, master_series, tracking_error
from teleop_app.impairment import NetworkConfig
from teleop_app.lockstep import run_lockstep
from teleop_app.scenario import load_scenario
from teleop_app.system import build_nodes

ROOT = Path(__file__).resolve().parents[1]
FULL = os.environ.get("TELEOP_FULL_MATRIX") == "1"
DELAYS_RT_MS = (0, 50, 200, 400, 800)
LOSSES = (0.0, 0.05, 0.2, 0.5)
SCENARIOS = ("hold", "squeeze")
DURATION_S = 6.0
OUTAGE = (3.0, 3.3)


class Cell(NamedTuple):
    scenario: str
    rt_ms: float
    loss: float
    outage: bool = False
    controller: str = "object_mapping"  # slave.controller


def network(cell: Cell) -> NetworkConfig:
    one_way = cell.rt_ms / 2
    return NetworkConfig(delay_ms=one_way, jitter_ms=0.2 * one_way, loss=cell.loss,
                         duplicate=0.01, reorder=0.01,
                         outages=(OUTAGE,) if cell.outage else ())


def build(cell: Cell, mode: str) -> tuple[list, Any]:
    """The four real nodes of the cell's scenario, as the product builds them."""
    overrides = [f"scenario.duration_s={DURATION_S}", f"passivity.mode={mode}",
                 f"slave.controller={cell.controller}"]
    if cell.scenario == "squeeze":
        gain = load_scenario(ROOT / "scenarios" / "squeeze.toml").configs.slave.k_if
        overrides.append(f"slave.squeeze_gain_n_per_m={2 * gain}")
    scenario = load_scenario(ROOT / "scenarios" / f"{cell.scenario}.toml", overrides)
    return build_nodes(scenario), scenario.configs


# --- one run and its per-sample checks ---------------------------------------------------


class Result(NamedTuple):
    streams: dict
    worst_margin_j: float  # min over samples of budget - tanks - in flight (wire), J
    tank_min_j: float
    tank_max_j: float
    f_max_n: float
    finite: bool
    port_mismatch_j: float  # master port energy vs the devices' own work
    channel_j: float  # net energy delivered to both ports at the end, J
    v_rms_last2s: float
    peak_growth_n: float  # max |f| in the last 1 s minus in the second before
    tracking_rms_m: float
    internal_force_mean_n: float
    observer_min_j: float  # tdpa: min of both sides' W over the run
    slave_observer_min_j: float  # tdpa: min of the slave's W
    identity_error_j: float  # tdpa: max |W_m + W_s + in flight (wire) - (2 E(0) - booked)|
    exact_margin_j: float  # tdpa: min of 2 E(0) - exact port energy - W_m - W_s - in flight


class _Probe:
    """on_message hook: streams, wire energy, and the ledger at every master telemetry."""

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self.streams: dict[str, list] = defaultdict(list)
        self.wire = {"master": 0.0, "slave": 0.0}
        self.slave_tel: dict[str, float] | None = None
        self.margin = math.inf
        self.observer_min = math.inf
        self.slave_observer_min = math.inf
        self.given = {"master": 0.0, "slave": 0.0}  # tdpa: newest G on the wire
        self.command_t = -math.inf  # time of the newest ObjectCommand
        self.identity_error = math.nan  # (NaN until checked once: the check fails then)
        self.exact_margin = math.inf
        self.tank_lo, self.tank_hi = math.inf, -math.inf
        self.f_max, self.finite = 0.0, True
        # -Σ f·Δp over consecutive device states (energy into the tank), per device and time
        self.work: dict[str, list[tuple[float, float]]] = defaultdict(lambda: [(0.0, 0.0)])
        self.prev: dict[str, DeviceState] = {}
        self.velocity: list[tuple[float, float]] = []  # (t, |v|² of one device)

    def __call__(self, key: str, msg: Any, t: float) -> None:
        if key.endswith("/state") and isinstance(msg, DeviceState):
            prev = self.prev.get(key)
            if prev is not None:
                dw = -float(np.dot(msg.f_Nm, np.subtract(msg.p_Nm, prev.p_Nm)))
                self.work[key].append((t, self.work[key][-1][1] + dw))
            self.prev[key] = msg
            self.velocity.append((t, float(np.dot(msg.v_Nm, msg.v_Nm))))
            return
        self.streams[key].append((t, msg))
        if isinstance(msg, ObjectCommand):
            self.wire["master"] += msg.energy_j
            self.given["master"] = max(self.given["master"], msg.energy_j)
            self.command_t = t
        elif isinstance(msg, ObjectFeedback):
            self.wire["slave"] += msg.energy_j
            self.given["slave"] = max(self.given["slave"], msg.energy_j)
        elif key == "slave/telemetry":
            self.slave_tel = msg.passivity
        elif key == "master/telemetry":
            f = np.array([msg.f_Nm_thumb, msg.f_Nm_index])
            self.finite &= bool(np.all(np.isfinite(f)))
            self.f_max = max(self.f_max, float(np.max(np.linalg.norm(f, axis=1))))
            if self.mode == "tanks" and self.slave_tel and msg.passivity:
                self._ledger(msg.passivity, self.slave_tel)
            if self.mode == "tdpa" and self.slave_tel and msg.passivity:
                self._tdpa_ledger(msg.passivity, self.slave_tel, t == self.command_t)

    def work_read_by_master(self, t_master: float) -> float:
        """The devices' work up to the states the master had read at t_master (it reads the
        state of the previous tick)."""
        return sum(next(w for t, w in reversed(series) if t < t_master - 1e-9)
                   for series in self.work.values())

    def _tdpa_ledger(self, m: dict[str, float], s: dict[str, float], sent_now: bool) -> None:
        """W_m + W_s + in flight + (1 - η) L = 2 E(0) - Σ (E_out - E_pc - E_in) over both
        sides (the loans' loss on the left), the energy in flight taken from the wire (the
        newest G each side published less the newest the other has read, G_remote); and the
        same bound on the exact port energy.
        Checked when the master has just published its G (the ObjectCommand of this cycle:
        the master books port energy at 1 kHz and sends at f_s)."""
        w_m, w_s = m["observer_j"], s["observer_j"]
        self.observer_min = min(self.observer_min, w_m, w_s)
        self.slave_observer_min = min(self.slave_observer_min, w_s)
        if not sent_now:
            return
        in_flight = (self.given["master"] - s["remote_in_j"]
                     + self.given["slave"] - m["remote_in_j"])
        budget = 2 * PassivityConfig().tdpa_initial_j
        booked = sum(x["e_out_j"] - x["e_pc_j"] - x["e_in_j"] for x in (m, s))
        exact = m["port_out_j"] - m["port_in_j"] + s["port_out_j"] - s["port_in_j"]
        lost = m["loan_loss_j"] + s["loan_loss_j"]  # what the loans dissipated, (1 - η) L
        error = abs(w_m + w_s + in_flight + lost - (budget - booked))
        self.identity_error = error if math.isnan(self.identity_error) else max(
            self.identity_error, error)
        self.exact_margin = min(self.exact_margin, budget - exact - w_m - w_s - in_flight)

    def _ledger(self, m: dict[str, float], s: dict[str, float]) -> None:
        in_flight = (self.wire["master"] + self.wire["slave"]
                     - m["received_j"] - s["received_j"])
        budget = m["tank_initial_j"] + s["tank_initial_j"] + m["port_j"] + s["port_j"]
        self.margin = min(self.margin, budget - m["tank_j"] - s["tank_j"] - in_flight)
        self.tank_lo = min(self.tank_lo, m["tank_j"], s["tank_j"])
        self.tank_hi = max(self.tank_hi, m["tank_j"], s["tank_j"])


def simulate(cell: Cell, mode: str, seed: int = 3) -> Result:
    nodes, cfg = build(cell, mode)
    probe = _Probe(mode)
    run_lockstep(nodes, DURATION_S, network(cell), seed, on_message=probe)
    streams = dict(probe.streams)
    m = master_series(streams)
    tv = np.array(probe.velocity)
    v2_hold = tv[tv[:, 0] >= tv[-1, 0] - 2.0, 1]  # the devices' velocity estimates
    f = np.maximum(np.linalg.norm(m.f_thumb, axis=1), np.linalg.norm(m.f_index, axis=1))
    last1, prev1 = m.t >= m.t[-1] - 1.0, (m.t >= m.t[-1] - 2.0) & (m.t < m.t[-1] - 1.0)
    tr = tracking_error(streams, SlaveFrame(cfg.slave.R_Ns_Nm, cfg.slave.motion_scale))
    mt = streams["master/telemetry"][-1][1].passivity
    st = streams["slave/telemetry"][-1][1]
    channel = (mt["port_out_j"] - mt["port_in_j"] + st.passivity["port_out_j"]
               - st.passivity["port_in_j"])
    return Result(
        streams, probe.margin, probe.tank_lo, probe.tank_hi, probe.f_max, probe.finite,
        abs(mt["port_in_j"] - mt["port_out_j"]
            - probe.work_read_by_master(streams["master/telemetry"][-1][0])), channel,
        float(np.sqrt(np.mean(v2_hold))),
        float(f[last1].max() - f[prev1].max()),
        tr.rms_m if tr is not None else math.nan,
        float(np.mean([msg.internal_force for _, msg in streams["slave/telemetry"][-200:]])),
        probe.observer_min, probe.slave_observer_min, probe.identity_error,
        probe.exact_margin,
    )


def check_passive(r: Result, cell: Cell) -> None:
    cfg = PassivityConfig()
    assert r.worst_margin_j >= -1e-6, f"{cell}: ledger broken by {-r.worst_margin_j:.3g} J"
    assert r.tank_min_j >= 0.0 and r.tank_max_j <= cfg.tank_max_j + 1e-12, cell
    assert r.finite and r.f_max_n <= 12.0 + 1e-9, cell
    assert r.port_mismatch_j < 1e-6, f"{cell}: master books {r.port_mismatch_j:.3g} J off"
    if cell.scenario == "squeeze":
        assert r.v_rms_last2s < 0.01, f"{cell}: fingertip velocity RMS {r.v_rms_last2s:.4f}"
        assert r.peak_growth_n < 0.05, f"{cell}: force peaks grow by {r.peak_growth_n:.3f} N"


CI_CELLS = [
    Cell("squeeze", 0, 0.0),
    Cell("squeeze", 200, 0.2, outage=True),
    Cell("squeeze", 800, 0.05),
    Cell("hold", 400, 0.5, outage=True),
]


#: Graceful degradation ("does not collapse"): in every cell the RMS of the
#: rendered force sum minus the no-delay run's stays below this share of the no-delay mean
#: force sum, and the virtual-object tracking RMS below TRACKING_MAX_M.
FORCE_ERROR_MAX_SHARE = 0.5
TRACKING_MAX_M = 0.008


@functools.cache
def reference(scenario: str, controller: str = "object_mapping") -> np.ndarray:
    """Rendered force sum of the no-delay, lossless run (tanks), per master sample."""
    return _force(simulate(Cell(scenario, 0, 0.0, controller=controller), "tanks"))


def force_error(r: Result, f_ref: np.ndarray) -> float:
    f = _force(r)
    n = min(f.size, f_ref.size)
    return float(np.sqrt(np.mean((f[:n] - f_ref[:n]) ** 2)))


def check_graceful(r: Result, cell: Cell) -> None:
    f_ref = reference(cell.scenario, cell.controller)
    err, limit = force_error(r, f_ref), FORCE_ERROR_MAX_SHARE * float(np.mean(f_ref))
    assert err < limit, f"{cell}: rendered-force error {err:.2f} N RMS (limit {limit:.2f} N)"
    assert r.tracking_rms_m < TRACKING_MAX_M, f"{cell}: tracking RMS {r.tracking_rms_m:.4f} m"


def _cell_id(c: Cell) -> str:
    controller = "" if c.controller == "object_mapping" else f"-{c.controller}"
    return f"{c.scenario}-{c.rt_ms:g}ms-{c.loss:g}{'-outage' if c.outage else ''}{controller}"


@pytest.mark.parametrize("cell", [pytest.param(c, id=_cell_id(c)) for c in CI_CELLS])
def test_tanks_keep_every_sample_passive_and_degrade_gracefully(cell):
    r = simulate(cell, "tanks")
    check_passive(r, cell)
    check_graceful(r, cell)


def test_off_is_unstable_and_produces_energy_in_a_delayed_cell():
    """Without the layer the stiff squeeze at 50 ms round trip oscillates and its channel
    delivers several times the net energy of the no-delay run; with tanks the same cell
    passes every check. (The 800 ms cell no longer shows it: the master's low-pass of the
    rendered wrench, docs/architecture.md, keeps even that unprotected loop nearly still.)"""
    cell = Cell("squeeze", 50, 0.05)
    still, delayed = simulate(Cell("squeeze", 0, 0.0), "off"), simulate(cell, "off")
    assert still.v_rms_last2s < 0.01
    assert delayed.v_rms_last2s >= 0.01, delayed.v_rms_last2s
    assert delayed.channel_j > 2.0 * still.channel_j, (delayed.channel_j, still.channel_j)
    protected = simulate(cell, "tanks")
    check_passive(protected, cell)
    check_graceful(protected, cell)


#: The master's observer books the power of the velocity estimate (docs/passivity.md, known
#: limits); the exact port energy of the devices differs from it by at most this (1.8 mJ
#: seen, in the no-delay squeeze).
TDPA_EXACT_SLACK_J = 0.005


def check_tdpa(r: Result, cell: Cell) -> None:
    """TDPA's ledger and bounds: the observer identity with the energy in flight from the
    wire; the slave's W never below 0, the master's never below its documented floor; the
    exact energy the channel delivered to both ports within 2 E(0) less what both W still
    hold and what is in flight (plus the slack above); stable, the grasp kept, graceful."""
    assert r.identity_error_j < 1e-9, f"{cell}: TDPA ledger off by {r.identity_error_j:.3g} J"
    assert r.slave_observer_min_j >= -1e-9, cell
    # a residual deficit is what the master PC's velocity floor and damping cap left: small
    assert r.observer_min_j > -0.02, cell
    assert r.exact_margin_j >= -TDPA_EXACT_SLACK_J, f"{cell}: {r.exact_margin_j:.3g} J"
    assert r.finite and r.f_max_n <= 12.0 + 1e-9, cell
    if cell.scenario == "squeeze":
        assert r.v_rms_last2s < 0.01, f"{cell}: fingertip velocity RMS {r.v_rms_last2s:.4f}"
        assert r.peak_growth_n < 0.05, f"{cell}: force peaks grow by {r.peak_growth_n:.3f} N"
    assert r.internal_force_mean_n > 1.0, cell  # the grasp is kept (the PC never relaxes it)
    check_graceful(r, cell)


@pytest.mark.parametrize("cell", [pytest.param(c, id=_cell_id(c))
                                  for c in (*CI_CELLS, Cell("squeeze", 50, 0.05))])
def test_tdpa_keeps_every_sample_passive_and_degrades_gracefully(cell):
    """The CI cells and the 50 ms one in which the loop without a layer oscillates."""
    check_tdpa(simulate(cell, "tdpa"), cell)


@pytest.mark.parametrize("seed", [1, 3])
def test_tdpa_does_not_ring_on_loans_at_half_loss(seed):
    """The stiff squeeze at 50 ms round trip with half the messages lost, over network seeds
    (seed 3 rang at 5 Hz with lossless loans: 0.0104 m/s RMS at the end, docs/passivity.md)."""
    cell = Cell("squeeze", 50, 0.5)
    check_tdpa(simulate(cell, "tdpa", seed=seed), cell)


#: The torque controllers behind the same passivity seam (docs/controllers.md): the slave port
#: is the controller's object spring; the ledger closes and the layer stays passive.
CONTROLLER_CELLS = [Cell("squeeze", 200, 0.2, outage=True, controller=c)
                    for c in ("ipc", "object_stiffness")]
_CONTROLLER_IDS = [_cell_id(c) for c in CONTROLLER_CELLS]


@functools.cache
def simulate_cached(cell: Cell, mode: str) -> Result:
    return simulate(cell, mode)


@pytest.mark.parametrize("cell", CONTROLLER_CELLS, ids=_CONTROLLER_IDS)
def test_each_torque_controller_behind_tdpa(cell):
    check_tdpa(simulate_cached(cell, "tdpa"), cell)


@pytest.mark.parametrize("cell", CONTROLLER_CELLS, ids=_CONTROLLER_IDS)
def test_each_torque_controller_behind_the_tanks_keeps_the_ledger(cell):
    r = simulate_cached(cell, "tanks")
    assert r.worst_margin_j >= -1e-6, f"{cell}: ledger broken by {-r.worst_margin_j:.3g} J"
    assert r.tank_min_j >= 0.0 and r.tank_max_j <= PassivityConfig().tank_max_j + 1e-12, cell
    assert r.finite and r.f_max_n <= 12.0 + 1e-9, cell
    assert r.port_mismatch_j < 1e-6, f"{cell}: master books {r.port_mismatch_j:.3g} J off"
    assert r.internal_force_mean_n > 1.0, cell
    check_graceful(r, cell)


@pytest.mark.xfail(strict=True, reason=(
    "the tanks bound the energy but do not stop a limit cycle of the stiff squeeze (twice the "
    "shipped squeeze gain) through a torque controller at 200 ms round trip: the masters keep "
    "moving at 0.015 (IPC) and 0.04 m/s (object stiffness) RMS; TDPA and the shipped gain "
    "do not ring (docs/controllers.md)"))
@pytest.mark.parametrize("cell", CONTROLLER_CELLS, ids=_CONTROLLER_IDS)
def test_each_torque_controller_behind_the_tanks_comes_to_rest(cell):
    r = simulate_cached(cell, "tanks")
    assert r.v_rms_last2s < 0.01, f"{cell}: fingertip velocity RMS {r.v_rms_last2s:.4f}"


def run_full_matrix(mode: str, checks, columns: str, extra) -> None:
    """Every cell in ``mode``, each run through ``checks``; prints the per-cell table: the
    tracking RMS, the force error against the no-delay run, the two mode-specific columns
    ``extra(r)`` (named in ``columns``), the late velocity and the force-peak growth."""
    rows, failures = [], []
    for scenario in SCENARIOS:
        f_ref = reference(scenario)
        for rt in DELAYS_RT_MS:
            for loss in LOSSES:
                for outage in (False, True):
                    cell = Cell(scenario, rt, loss, outage)
                    r = simulate(cell, mode)
                    for check in checks:
                        try:
                            check(r, cell)
                        except AssertionError as exc:
                            failures.append(str(exc))
                    f_err = force_error(r, f_ref)
                    rows.append((cell, r.tracking_rms_m, f_err, f_err / float(np.mean(f_ref)),
                                 *extra(r), r.v_rms_last2s, r.peak_growth_n))
    print(f"\ncell                         tracking_rms_mm  force_err_N (share)  {columns}  "
          "v_rms_last2s  peak_growth_N")
    for cell, tr, fe, sh, e1, e2, vr, pg in rows:
        print(f"{cell.scenario:8s} {cell.rt_ms:4g} ms loss {cell.loss:4.2f} "
              f"{'outage' if cell.outage else '      '}   {1e3 * tr:7.3f}   {fe:6.3f} "
              f"({100 * sh:3.0f} %)   {e1:10.2e}   {e2:10.4g}   {vr:.4f}   {pg:+.3f}")
    assert not failures, failures


@pytest.mark.skipif(not FULL, reason="whole matrix: set TELEOP_FULL_MATRIX=1 (about 5 min)")
@pytest.mark.slow
def test_full_matrix():
    run_full_matrix("tanks", (check_passive, check_graceful), "ledger_margin_J  tank_min_J",
                    lambda r: (r.worst_margin_j, r.tank_min_j))


@pytest.mark.skipif(not FULL, reason="whole matrix: set TELEOP_FULL_MATRIX=1 (about 5 min)")
@pytest.mark.slow
def test_full_matrix_tdpa():
    """Every cell in TDPA mode (check_tdpa), with its per-cell table."""
    run_full_matrix("tdpa", (check_tdpa,), "W_min_J  exact_margin_J",
                    lambda r: (r.observer_min_j, r.exact_margin_j))


def _force(r: Result) -> np.ndarray:
    m = master_series(r.streams)
    return np.linalg.norm(m.f_thumb, axis=1) + np.linalg.norm(m.f_index, axis=1)
