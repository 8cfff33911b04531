"""A study's heatmap: one metric of ``results.csv`` over two grid keys, as a PNG.

Each cell of the figure is the mean of the metric over the rows with those two values (the
other keys' cells and the repeats); its value is written on it, an empty cell (no finite
value) is grey. Rendered off screen with pyqtgraph, like the report figures.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pyqtgraph as pg
from PySide6 import QtGui

from contract.errors import InputError
from gui.report import qt_app, render_grid

SIZE = (720, 540)


class Heatmap(NamedTuple):
    """``values[i, j]``: the mean metric at ``y_values[i]``, ``x_values[j]`` (NaN: none)."""

    x_values: list[str]
    y_values: list[str]
    values: np.ndarray


def heatmap_of(rows: Sequence[dict[str, Any]], x: str, y: str, metric: str) -> Heatmap:
    """Average ``metric`` over ``rows`` (results.csv rows) per (``y``, ``x``) value pair."""
    for key in (x, y, metric):
        if rows and key not in rows[0]:
            raise InputError(f"--plot: {key!r} is not a column of the study's results "
                             f"({', '.join(rows[0])})")
    xs = list(dict.fromkeys(r[x] for r in rows))
    ys = list(dict.fromkeys(r[y] for r in rows))
    sums, counts = np.zeros((len(ys), len(xs))), np.zeros((len(ys), len(xs)))
    for r in rows:
        value = _number(r[metric])
        if value is not None:
            i, j = ys.index(r[y]), xs.index(r[x])
            sums[i, j] += value
            counts[i, j] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return Heatmap(xs, ys, np.where(counts > 0, sums / np.maximum(counts, 1), np.nan))


def _number(text: Any) -> float | None:
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if np.isfinite(value) else None


def render_heatmap(heat: Heatmap, x: str, y: str, metric: str, path: Path) -> Path:
    """Draw ``heat`` (cells coloured by value, each value written on it) to ``path``."""
    qt_app()
    widget = pg.GraphicsLayoutWidget()
    widget.setBackground("w")
    plot = widget.addPlot(title=f"<span style='color:#222'>{metric}</span>")
    finite = heat.values[np.isfinite(heat.values)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    cmap = pg.colormap.get("viridis")
    for i in range(len(heat.y_values)):
        for j in range(len(heat.x_values)):
            value = heat.values[i, j]
            level = 0.5 if hi == lo else (value - lo) / (hi - lo)
            color = (QtGui.QColor(200, 200, 200) if not np.isfinite(value)
                     else cmap.map(float(level), mode="qcolor"))
            rect = pg.QtWidgets.QGraphicsRectItem(j, i, 1, 1)
            rect.setBrush(color)
            rect.setPen(pg.mkPen("w"))
            plot.addItem(rect)
            text = pg.TextItem("—" if not np.isfinite(value) else f"{value:.4g}",
                               color="w" if np.isfinite(value) and level < 0.6 else "k",
                               anchor=(0.5, 0.5))
            text.setPos(j + 0.5, i + 0.5)
            plot.addItem(text)
    for axis, name, values in (("bottom", x, heat.x_values), ("left", y, heat.y_values)):
        ax = plot.getAxis(axis)
        ax.setTicks([[(k + 0.5, v) for k, v in enumerate(values)]])
        ax.setLabel(name, color="#222")
        ax.setTextPen("#222")
    plot.setXRange(0, len(heat.x_values), padding=0.02)
    plot.setYRange(0, len(heat.y_values), padding=0.02)
    plot.setMouseEnabled(False, False)
    return render_grid(widget, SIZE, path)
