"""The dashboard main window: the panel grid, node health, controls, replay slider.

A QTimer at the screen rate (30 fps) drains the source into the model and redraws; nothing
here blocks the sources. Without a source the window shows whatever is fed into its model
(a lockstep run's ``on_message``, a loaded recording).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Iterable
from pathlib import Path

from PySide6 import QtCore, QtWidgets

from gui.model import DataModel, NodeHealth
from gui.plots import PanelGrid, View, dashboard_layout
from gui.sources import Liveliness, ZenohSource

HEALTH_COLORS = {"ok": "#2ca02c", "stale": "#ff7f0e", "gone": "#d62728", "missing": "#7f7f7f"}
SLIDER_STEPS = 1000


class HealthPanel(QtWidgets.QGroupBox):
    """One coloured line per node: ok, stale (with its silence), gone, missing."""

    def __init__(self) -> None:
        super().__init__("Nodes")
        self._layout = QtWidgets.QVBoxLayout(self)
        self.labels: dict[str, QtWidgets.QLabel] = {}
        self.states: dict[str, str] = {}

    def show_health(
        self, health: dict[str, NodeHealth], faults: dict[str, dict[str, str]],
        rejected: dict[str, dict[str, int]] | None = None,
    ) -> None:
        """``faults``: per node, the stale inputs its latest LoopStats reports; ``rejected``:
        the payloads it refused on arrival, ``"<stream>: <reason>"`` -> count."""
        rejected = rejected or {}
        for node, h in health.items():
            label = self.labels.get(node)
            if label is None:
                label = self.labels[node] = QtWidgets.QLabel()
                label.setWordWrap(True)
                self._layout.addWidget(label)
            text = h.state if h.state != "stale" else f"stale {h.age_s:.1f} s"
            color = HEALTH_COLORS[h.state]
            node_faults = faults.get(node, {})
            fault = "".join(f"<br>&nbsp;&nbsp;fault: {k} {v.split(':', 1)[0]}"
                            for k, v in node_faults.items())
            refused = rejected.get(node, {})
            if refused:
                fault += f"<br>&nbsp;&nbsp;rejected {sum(refused.values())} input payloads"
            label.setToolTip("\n".join([*(f"{k}: {v}" for k, v in node_faults.items()),
                                        *(f"rejected {n}× {k}" for k, n in refused.items())]))
            label.setText(f"<span style='color:{color}'>●</span> <b>{node}</b>: "
                          f"<span style='color:{color}'>{text}</span>"
                          f"<span style='color:{HEALTH_COLORS['gone']}'>{fault}</span>")
            self.states[node] = h.state


class DashboardWindow(QtWidgets.QMainWindow):
    """Live (``source``), replay (``replay=True``: a time slider over the model) or fed."""

    def __init__(
        self,
        model: DataModel,
        source: ZenohSource | None = None,
        replay: bool = False,
        span_s: float = 10.0,
        fps: float = 30.0,
    ) -> None:
        super().__init__()
        self.setWindowTitle("teleop dashboard")
        self.model, self.source, self.replay = model, source, replay
        self.grid = PanelGrid(dashboard_layout())
        self.health = HealthPanel()
        self.frame_ms: deque[float] = deque(maxlen=300)
        self.cursor: float | None = None  # replay time shown; None = newest data
        self.view = View()  # the part of the data drawn last
        self._build(span_s)
        self._timer = QtCore.QTimer(self)
        self._timer.timeout.connect(self.tick)
        self._timer.start(max(1, round(1000 / fps)))
        self._last_tick = time.perf_counter()

    # --- layout -------------------------------------------------------------------------

    def _build(self, span_s: float) -> None:
        side = QtWidgets.QWidget()
        col = QtWidgets.QVBoxLayout(side)
        col.addWidget(self.health)
        self.pause = QtWidgets.QPushButton("Pause")
        self.pause.setCheckable(True)
        self.pause.toggled.connect(self._paused)
        self.span = QtWidgets.QDoubleSpinBox(minimum=0.5, maximum=3600.0, value=span_s,
                                             suffix=" s", singleStep=1.0)
        reset = QtWidgets.QPushButton("Reset view")
        reset.clicked.connect(self.reset_view)
        export = QtWidgets.QPushButton("Export PNG…")
        export.clicked.connect(self._export_dialog)
        self.streams = QtWidgets.QListWidget()
        self.streams.itemChanged.connect(self._streams_changed)
        self.status = QtWidgets.QLabel()
        self.status.setWordWrap(True)
        form = QtWidgets.QFormLayout()
        form.addRow("time span", self.span)
        for w in (self.pause, reset, export):
            col.addWidget(w)
        col.addLayout(form)
        col.addWidget(QtWidgets.QLabel("Streams"))
        col.addWidget(self.streams, 1)
        col.addWidget(self.status)
        side.setFixedWidth(230)

        main = QtWidgets.QWidget()
        rows = QtWidgets.QVBoxLayout(main)
        rows.setContentsMargins(0, 0, 0, 0)
        rows.addWidget(self.grid, 1)
        if self.replay:
            bar = QtWidgets.QHBoxLayout()
            self.play = QtWidgets.QPushButton("Play")
            self.play.setCheckable(True)
            self.play.toggled.connect(self._play)
            self.slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
            self.slider.setRange(0, SLIDER_STEPS)
            self.slider.setValue(SLIDER_STEPS)
            self.slider.valueChanged.connect(self._slider_moved)
            self.time_label = QtWidgets.QLabel()
            for w in (self.play, self.slider, self.time_label):
                bar.addWidget(w)
            rows.addLayout(bar)
        split = QtWidgets.QHBoxLayout()
        central = QtWidgets.QWidget()
        central.setLayout(split)
        split.addWidget(side)
        split.addWidget(main, 1)
        self.setCentralWidget(central)

    # --- the frame ----------------------------------------------------------------------

    def now(self) -> float:
        """The time the view is at: the live clock, the replay cursor, or the newest data."""
        if self.source is not None:
            return self.source.now()
        if self.cursor is not None:
            return self.cursor
        return self.model.now

    def tick(self) -> None:
        """One screen frame: drain the source, redraw what changed, update health."""
        start = time.perf_counter()
        dt, self._last_tick = start - self._last_tick, start
        if self.source is not None:
            for item in self.source.drain():
                if isinstance(item, Liveliness):
                    self.model.set_alive(item.node, item.alive)
                else:
                    self.model.feed(*item)
        if self.replay and self.play.isChecked():
            self.seek(min(self.model.now, self.now() + dt))
        now = self.now()
        if not self.pause.isChecked() and not math.isnan(now):
            span = self.span.value()
            self.view = View(self.cursor, now - span)
            self.grid.redraw(self.model, self.view)
            self.grid.follow(now, span, self.model.t_first)
        self._sync_streams()
        stats = {key.split("/", 1)[0]: h.latest for key, h in self.model.of_type("loop_stats")}
        self.health.show_health(
            self.model.health(now),
            {node: s.faults for node, s in stats.items() if getattr(s, "faults", None)},
            {node: s.rejected for node, s in stats.items() if getattr(s, "rejected", None)})
        self.frame_ms.append(1e3 * (time.perf_counter() - start))
        self.status.setText(
            f"t = {now:.2f} s · frame {self.frame_ms[-1]:.1f} ms · "
            f"decimated {self.model.dropped} samples")

    def seek(self, t: float) -> None:
        """Replay: show the recording up to time ``t`` (s)."""
        t0, t1 = self.model.t_first, self.model.now
        self.cursor = min(max(t, t0), t1)
        if self.replay:
            frac = 0.0 if t1 <= t0 else (self.cursor - t0) / (t1 - t0)
            self.slider.blockSignals(True)
            self.slider.setValue(round(frac * SLIDER_STEPS))
            self.slider.blockSignals(False)
            self.time_label.setText(f"{self.cursor:.2f} / {t1:.2f} s")

    def _paused(self, paused: bool) -> None:
        """Paused: freeze the view and load the whole history so it can be scrolled back."""
        if paused:
            self.view = View(self.cursor)
            self.grid.redraw(self.model, self.view)

    def _play(self, playing: bool) -> None:
        if playing and (self.cursor is None or self.cursor >= self.model.now):
            self.seek(self.model.t_first)

    def _slider_moved(self, value: int) -> None:
        t0, t1 = self.model.t_first, self.model.now
        self.seek(t0 + (t1 - t0) * value / SLIDER_STEPS)

    def _sync_streams(self) -> None:
        known = {self.streams.item(i).text() for i in range(self.streams.count())}
        for key in sorted(set(self.model.streams) - known):
            item = QtWidgets.QListWidgetItem(key)
            item.setFlags(item.flags() | QtCore.Qt.ItemFlag.ItemIsUserCheckable)
            item.setCheckState(QtCore.Qt.CheckState.Checked)
            self.streams.addItem(item)

    def _streams_changed(self, _item: QtWidgets.QListWidgetItem) -> None:
        self.set_hidden(
            self.streams.item(i).text() for i in range(self.streams.count())
            if self.streams.item(i).checkState() != QtCore.Qt.CheckState.Checked)

    def set_hidden(self, keys: Iterable[str]) -> None:
        """Hide the curves of these streams (``<node>/<stream>``)."""
        self.grid.hidden = frozenset(keys)
        self.grid.redraw(self.model, self.view)

    def reset_view(self) -> None:
        self.pause.setChecked(False)
        self.grid.reset_view()

    # --- images -------------------------------------------------------------------------

    def export_png(self, path: str | Path, whole_window: bool = False) -> Path:
        """Save the current plots (or the whole window) as a PNG."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        image = (self if whole_window else self.grid).grab()
        if image.isNull() or not image.save(str(path), "PNG"):
            raise OSError(f"could not write the image {path}")
        return path

    def _export_dialog(self) -> None:
        name, _ = QtWidgets.QFileDialog.getSaveFileName(self, "Export PNG", "dashboard.png",
                                                        "PNG images (*.png)")
        if name:
            self.export_png(name)

    def closeEvent(self, event) -> None:  # noqa: N802 (Qt's name)
        self._timer.stop()
        if self.source is not None:
            self.source.close()
        super().closeEvent(event)
