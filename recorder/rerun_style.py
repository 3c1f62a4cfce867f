"""Colours, line widths and draw orders shared by the Rerun views and the figures of a run."""
from __future__ import annotations

import numpy as np

TRUTH = (20, 140, 60)
ESTIMATE = (235, 110, 20)
WALL = (60, 60, 60)
REGION = (140, 180, 140)
REGION_ACTIVE = (60, 150, 60)
RAY_HIT = (220, 50, 50)
RAY_MAX = (185, 185, 185)
FILTERED = (200, 0, 200)
FILTERED_LONGER = (0, 150, 200)
PLAN = (40, 90, 220)
TARGET = (40, 90, 220)
GOAL = (130, 40, 170)
MMAA_LIVE = (250, 170, 80)
MMAA_DEFINITIVE = (150, 80, 20)
MMAA_REMOVED = (170, 170, 170)
FUSED = (20, 20, 20)
BEHAVIOURS = {"stop": (200, 0, 0), "wander": (0, 150, 150), "avoid": (220, 120, 0), "goto": (40, 90, 220),
              "reverse": (140, 60, 160)}
OTHER_BEHAVIOUR = (100, 100, 100)

#: Draw orders in the 2D map (higher on top).
ORDER = {"regions": 1.0, "walls": 2.0, "mmaa": 3.0, "rays": 4.0, "plan": 5.0, "estimate_trail": 5.5, "truth_trail": 6.0, "particles": 7.0,
         "filtered": 8.0, "behaviours": 9.0, "estimate": 10.0, "truth": 11.0, "target": 12.0, "legend": 20.0}

#: Viridis at 9 stops (low weight dark purple, high weight yellow): readable on white and in grey print.
_VIRIDIS = np.array([[68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
                     [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], dtype=np.float64)


def weight_colors(weights: np.ndarray) -> np.ndarray:
    """(n,) particle weights -> (n, 3) uint8 viridis colours of weight / max weight (all best when all equal)."""
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    top = float(w.max()) if w.size else 0.0
    t = np.clip(w / top, 0.0, 1.0) if top > 0 else np.ones_like(w)
    x = t * (len(_VIRIDIS) - 1)
    lo = np.minimum(np.floor(x).astype(int), len(_VIRIDIS) - 2)
    f = (x - lo)[:, None]
    return np.rint(_VIRIDIS[lo] * (1 - f) + _VIRIDIS[lo + 1] * f).astype(np.uint8)
