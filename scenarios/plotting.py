"""Matplotlib set up for figures printed at A4 width (Agg backend, no display): sizes, fonts, colours, saving."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after choosing the backend
from matplotlib.figure import Figure  # noqa: E402

#: A4 text width (160 mm) in inches; figures are drawn at this width so 9 pt type prints at 9 pt.
A4_TEXT_WIDTH_IN = 6.3
DPI = 200
OURS, THESIS, THIRD = "#1f5fbf", "#b0b0b0", "#e07020"
STYLE = {"font.size": 9, "axes.titlesize": 9.5, "axes.labelsize": 9, "legend.fontsize": 8, "xtick.labelsize": 8,
         "ytick.labelsize": 8, "axes.grid": True, "grid.color": "#dddddd", "grid.linewidth": 0.6,
         "axes.spines.top": False, "axes.axisbelow": True, "axes.spines.right": False, "savefig.dpi": DPI, "figure.dpi": DPI}


matplotlib.rcParams.update(STYLE)     # every artist, also those added after figure(), gets the A4 sizes


def figure(rows: int = 1, cols: int = 1, height_in: float = 2.6, **kwargs) -> tuple[Figure, list]:
    """A figure A4_TEXT_WIDTH_IN wide and its axes as a flat list."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(rows, cols, figsize=(A4_TEXT_WIDTH_IN, height_in), squeeze=False,
                                 layout="constrained", **kwargs)
    return fig, [ax for row in axes for ax in row]


def save(fig: Figure, path: str | Path) -> Path:
    """Write the figure as PNG (parents created) and close it; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with plt.rc_context(STYLE):
        fig.savefig(path, format="png", dpi=DPI)
    plt.close(fig)
    return path


def _finite(v) -> float:
    return float(v) if v is not None and math.isfinite(float(v)) else math.nan


def paired_bars(ax, labels: Sequence[str], ours: Sequence, thesis: Sequence, ylabel: str,
                ours_err: Sequence | None = None, thesis_err: Sequence | None = None,
                names: tuple[str, str] = ("ours", "thesis")) -> None:
    """Ours beside the thesis's per category (None = not measured: no bar); error bars = spread over seeds."""
    x = range(len(labels))
    w = 0.38
    for offset, values, err, color, name in ((-w / 2, ours, ours_err, OURS, names[0]),
                                             (w / 2, thesis, thesis_err, THESIS, names[1])):
        heights = [_finite(v) for v in values]
        yerr = None
        if err is not None:            # the spread, cut at zero below (counts and errors are not negative)
            spread = [_finite(e) for e in err]
            yerr = [[min(e, h) if h >= 0 else e for e, h in zip(spread, heights)], spread]
        ax.bar([i + offset for i in x], heights, w, yerr=yerr, color=color, label=name, capsize=2,
               error_kw={"elinewidth": 0.8})
    ax.set_xticks(list(x), labels)
    ax.set_ylabel(ylabel)
    ax.grid(axis="x", visible=False)


def ratio_bars(ax, labels: Sequence[str], values: Sequence[float], ylabel: str, baseline: int = 0,
               log: bool = False, colors: Sequence[str] | None = None) -> None:
    """Bars labelled with their ratio to values[baseline] (the same run's baseline)."""
    colors = colors or [THESIS if i == baseline else OURS for i in range(len(values))]
    bars = ax.bar(range(len(values)), values, color=colors)
    base = values[baseline]
    for bar, v in zip(bars, values):
        ax.annotate(f"{v / base:.2f}x" if v / base < 10 else f"{v / base:.0f}x", (bar.get_x() + bar.get_width() / 2, v),
                    ha="center", va="bottom", fontsize=8, xytext=(0, 2), textcoords="offset points")
    ax.set_xticks(range(len(labels)), labels)
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")
    ax.margins(y=0.15)
    ax.grid(axis="x", visible=False)
