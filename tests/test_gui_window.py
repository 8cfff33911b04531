"""The dashboard window (offscreen Qt): curves hold the fed data, replay, screenshot, health."""

import numpy as np
import pytest
from PySide6 import QtGui

from gui import synthetic
from gui.model import DataModel
from gui.plots import (
    BLUE,
    RED,
    ForceSumsPanel,
    MasterForcesPanel,
    OpeningPanel,
    SlaveForcesPanel,
    TrajectoryPanel,
)
from gui.report import model_of
from gui.window import DashboardWindow
from teleop_app import features
from teleop_app.cli import main as teleop_main
from teleop_app.recording import McapRecorder


def _panel(window, cls, **attrs):
    return next(p for p in window.grid.panels
                if isinstance(p, cls) and all(getattr(p, k) == v for k, v in attrs.items()))


@pytest.fixture
def run_samples():
    return list(synthetic.synthetic_run(duration_s=4.0, rate_hz=100.0))


@pytest.fixture
def recording(tmp_path, run_samples):
    path = tmp_path / "run.mcap"
    with McapRecorder(path) as rec:
        for key, msg, t in run_samples:
            rec.write(f"teleop/test/{key}", msg, t)
    return path


def _window(qtbot, model, **kw):
    window = DashboardWindow(model, span_s=kw.pop("span_s", 100.0), **kw)
    qtbot.addWidget(window)
    window.resize(1500, 950)
    window.show()
    return window


def test_curves_contain_the_fed_messages(qtbot, run_samples):
    model = DataModel(max_rate_hz=None)
    window = _window(qtbot, model)
    master = [(m, t) for k, m, t in run_samples if k == "master/telemetry"]
    for key, msg, t in run_samples:  # exactly what a lockstep run's on_message passes
        model.feed(key, msg, t)
    window.tick()

    d_m = _panel(window, OpeningPanel).curves["d_m"]
    np.testing.assert_allclose(d_m.xData, [t for _, t in master])
    np.testing.assert_allclose(d_m.yData, [m.d_m for m, _ in master])

    thumb = _panel(window, MasterForcesPanel).curves["|f| thumb"]
    np.testing.assert_allclose(thumb.yData, [np.linalg.norm(m.f_Nm_thumb) for m, _ in master])

    traj = _panel(window, TrajectoryPanel, i=0, j=2).curves["virtual object"]
    o_m = np.array([m.o_m for m, _ in master])
    np.testing.assert_allclose(traj.xData, o_m[:, 0] - o_m[0, 0], atol=1e-12)
    np.testing.assert_allclose(traj.yData, o_m[:, 2] - o_m[0, 2], atol=1e-12)

    slave = [m for k, m, _ in run_samples if k == "slave/telemetry"]
    est = _panel(window, SlaveForcesPanel).curves["middle est"]
    np.testing.assert_allclose(
        est.yData, [np.linalg.norm(m.contact_force_est["middle"]) for m in slave])
    assert {"thumb", "index", "master", "slave"} == {
        n for n, s in window.health.states.items() if s == "ok"}


def test_time_window_pause_and_hidden_streams(qtbot, run_samples):
    model = DataModel(max_rate_hz=None)
    window = _window(qtbot, model, span_s=1.0)
    half = len(run_samples) // 2
    model.feed_many(run_samples[:half])
    window.tick()
    d_m = _panel(window, OpeningPanel).curves["d_m"]
    assert d_m.xData.min() >= model.now - 1.0 - 1e-9 and d_m.xData.max() == model.now

    window.pause.setChecked(True)  # frozen, with the whole history loaded for scrolling
    frozen_end = d_m.xData.max()
    assert d_m.xData.min() == 0.0
    model.feed_many(run_samples[half:])
    window.tick()
    assert d_m.xData.max() == frozen_end
    window.pause.setChecked(False)
    window.tick()
    assert d_m.xData.max() == pytest.approx(4.0)

    window.set_hidden({"slave/telemetry"})
    assert not _panel(window, SlaveForcesPanel).curves["thumb true"].isVisible()
    assert _panel(window, OpeningPanel).curves["d_m"].isVisible()
    assert window.streams.count() == len(model.streams)


def test_replay_with_the_time_slider(qtbot, recording):
    window = _window(qtbot, model_of(recording), replay=True)
    window.seek(2.0)
    window.tick()
    d_m = _panel(window, OpeningPanel).curves["d_m"]
    assert d_m.xData.max() == pytest.approx(2.0)
    assert window.slider.value() == 500  # 2 s of a 4 s recording
    fit = next(p for p in window.grid.panels if hasattr(p, "fit")).fit
    assert fit.slope == pytest.approx(-2 * synthetic.K_SQUEEZE, rel=1e-6)  # Fig. 6

    window.slider.setValue(250)
    window.tick()
    assert d_m.xData.max() == pytest.approx(1.0, abs=0.01)
    window.play.setChecked(True)  # plays on from the cursor
    qtbot.waitUntil(lambda: window.cursor > 1.05, timeout=3000)


def _colour_pixels(path, colour, tol=12):
    image = QtGui.QImage(str(path)).convertToFormat(QtGui.QImage.Format.Format_RGB888)
    w, h = image.width(), image.height()
    a = np.frombuffer(image.constBits(), np.uint8).reshape(h, image.bytesPerLine())
    rgb = a[:, : 3 * w].reshape(h, w, 3).astype(int)
    return int((np.abs(rgb - colour).max(axis=2) <= tol).sum()), (w, h)


def test_screenshot_shows_the_curves(tmp_path, recording, qapp):
    out = tmp_path / "shot.png"
    assert teleop_main(["dashboard", "--replay", str(recording), "--screenshot", str(out),
                        "--at", "3", "--size", "1400x900"]) == 0
    blue, size = _colour_pixels(out, BLUE)
    red, _ = _colour_pixels(out, RED)
    assert size == (1400, 900)
    # the master (blue) and slave (red) curves of several panels draw ~1300 pixels each
    assert blue > 800 and red > 800

    empty = tmp_path / "empty.mcap"
    with McapRecorder(empty) as rec:  # only loop stats: no master/slave curves at all
        rec.write("master/loop_stats", synthetic.LoopStats(node="master"), 0.0)
    out2 = tmp_path / "empty.png"
    assert dashboard_main_args(["--replay", str(empty), "--screenshot", str(out2)]) == 0
    assert _colour_pixels(out2, RED)[0] < 50  # legend swatches at most


def dashboard_main_args(argv):
    return teleop_main(["dashboard", *argv])


def test_a_node_that_disappears_is_shown_stale(qtbot):
    model = DataModel(max_rate_hz=None, stale_after_s=0.5)
    window = _window(qtbot, model, span_s=5.0)
    model.feed_many(synthetic.synthetic_run(duration_s=3.0, rate_hz=100.0, stop={"thumb": 1.0}))
    window.tick()
    assert window.health.states["thumb"] == "stale"
    assert "stale 2.0 s" in window.health.labels["thumb"].text()
    assert window.health.states["master"] == "ok"
    model.set_alive("slave", False)
    window.tick()
    assert window.health.states["slave"] == "gone"
    assert "gone" in window.health.labels["slave"].text()
    # the window keeps plotting the nodes that are still there
    assert _panel(window, OpeningPanel).curves["d_m"].xData.max() == pytest.approx(3.0)


def test_a_node_that_refused_payloads_says_so_per_stream_and_reason(qtbot):
    model = DataModel(max_rate_hz=None)
    window = _window(qtbot, model, span_s=5.0)
    model.feed_many(synthetic.synthetic_run(duration_s=1.0, rate_hz=100.0))
    model.feed("slave/loop_stats", synthetic.LoopStats(
        node="slave", seq=1, stamp=1.0,
        rejected={"master/object_cmd: not the stream's type": 2,
                  "master/object_cmd: object_cmd.o_m: wrong type or size": 1}), 1.0)
    window.tick()
    label = window.health.labels["slave"]
    assert "rejected 3 input payloads" in label.text()
    assert "rejected 2× master/object_cmd: not the stream's type" in label.toolTip()
    assert "rejected" not in window.health.labels["master"].text()


def test_export_png_and_bad_cli_input(tmp_path, qtbot, recording):
    window = _window(qtbot, model_of(recording), replay=True)
    window.tick()
    path = window.export_png(tmp_path / "view.png")
    assert QtGui.QImage(str(path)).width() == window.grid.width()
    assert dashboard_main_args(["--session", "s", "--screenshot", "x.png"]) == 2
    assert dashboard_main_args(["--replay", str(tmp_path / "missing.mcap")]) == 2
    assert dashboard_main_args(["--replay", str(recording), "--size", "huge"]) == 2
    assert dashboard_main_args(["--session", "a/b"]) == 2


def test_force_sum_panel_matches_fig5b_definition(qtbot, run_samples):
    model = DataModel(max_rate_hz=None)
    model.feed_many(run_samples)
    window = _window(qtbot, model)
    window.tick()
    slave = [m for k, m, _ in run_samples if k == "slave/telemetry"]
    curve = _panel(window, ForceSumsPanel).curves["slave est"]
    expected = [sum(np.linalg.norm(f) for f in m.contact_force_est.values()) for m in slave]
    np.testing.assert_allclose(curve.yData, expected)
    per_axis = features.abs_sum_per_axis(
        [np.array([m.contact_force_est[f] for m in slave]) for f in synthetic.FINGERS])
    assert per_axis.shape == (len(slave), 3)


def test_a_lockstep_run_feeds_the_window_through_on_message(qtbot):
    from teleop_app.lockstep import run_lockstep
    from teleop_app.scenario import load_scenario
    from teleop_app.system import build_nodes

    scenario = load_scenario("scenarios/squeeze.toml", ["scenario.duration_s=1.0"])
    model = DataModel(max_rate_hz=None)
    seen = []

    def on_message(key, msg, t):
        seen.append((key, msg, t))
        model.feed(key, msg, t)

    run_lockstep(build_nodes(scenario), 1.0, on_message=on_message)
    window = _window(qtbot, model)
    window.tick()
    master = [(m, t) for k, m, t in seen if k == "master/telemetry"]
    slave = [m for k, m, _ in seen if k == "slave/telemetry"]
    assert len(master) >= 900 and len(slave) >= 150
    d_m = _panel(window, OpeningPanel).curves["d_m"]
    np.testing.assert_allclose(d_m.yData, [m.d_m for m, _ in master])
    finger = next(iter(slave[-1].contact_force_true))
    true = _panel(window, SlaveForcesPanel).curves[f"{finger} true"]
    np.testing.assert_allclose(
        true.yData, [np.linalg.norm(m.contact_force_true.get(finger, [np.nan] * 3))
                     for m in slave])
    cube = _panel(window, TrajectoryPanel, i=0, j=1).curves["cube"]
    p = np.array([m.palm_T_object[:3] for m in slave])
    step = int(np.ceil(len(p) / 2000))
    np.testing.assert_allclose(cube.xData, (p[:, 0] - p[0, 0])[::step], atol=1e-12)
    assert all(s == "ok" for s in window.health.states.values())
