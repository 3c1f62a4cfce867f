"""The Rerun layout of a run: a large top-down map, a smaller 3D view, the event log and grouped plots on sim time.

Entity paths (the logger writes only these roots; every one is shown by some view):

* `map/**`      the top-down 2D map (y flipped to point up by a Transform3D at `map`);
* `world/**`    the 3D scene (mesh, walls on the floor, robot, particles);
* `plots/<group>/<series>`  one time-series view per group, named with its unit;
* `entries/<role>/<entry>/<field>`  every other numeric field of an entry;
* `log/<kind>`  the text log of events (state changes, relocalizations, swaps, faults, collisions, operator).
"""
from __future__ import annotations

from dataclasses import dataclass

import rerun.blueprint as rrb
from rerun.blueprint.encodings import TextLogColumn, TimelineColumn

MAP, WORLD, PLOTS, ENTRIES, LOG = "map", "world", "plots", "entries", "log"
TIMELINE = "sim"

#: (group, view title with unit) of the grouped plots, in screen order.
PLOT_GROUPS = (("error", "Pose error [cm]"), ("confidence", "Probability, grouped share [0-1]"),
               ("dispersion", "Dispersion [cm]"), ("command", "Commands [m/s, rad]"),
               ("collisions", "Collisions [count]"))


@dataclass(frozen=True)
class MapBounds:
    """The map's extent in metres (x right, y up)."""

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float

    def padded(self, margin_m: float) -> "MapBounds":
        return MapBounds(self.x_min_m - margin_m, self.y_min_m - margin_m, self.x_max_m + margin_m,
                         self.y_max_m + margin_m)

    @property
    def diagonal_m(self) -> float:
        return ((self.x_max_m - self.x_min_m) ** 2 + (self.y_max_m - self.y_min_m) ** 2) ** 0.5


def map_view(bounds: MapBounds | None) -> rrb.Spatial2DView:
    """The top-down map; its bounds are the map's plus room for the legend on the right (y is flipped)."""
    visual = None
    if bounds is not None:
        b = bounds.padded(0.04 * bounds.diagonal_m)
        legend_m = 0.55 * (b.x_max_m - b.x_min_m)
        visual = rrb.VisualBounds2D(x_range=[b.x_min_m, b.x_max_m + legend_m], y_range=[-b.y_max_m, -b.y_min_m])
    return rrb.Spatial2DView(origin="/", contents=f"+ /{MAP}/**", name="Map (top-down, metres)",
                             background=[250, 250, 248], visual_bounds=visual)


def world_view(bounds: MapBounds | None) -> rrb.Spatial3DView:
    """The 3D scene seen from a corner above, with a 10 cm grid on the floor."""
    eye = None
    if bounds is not None:
        cx, cy = (bounds.x_min_m + bounds.x_max_m) / 2, (bounds.y_min_m + bounds.y_max_m) / 2
        d = bounds.diagonal_m
        eye = rrb.EyeControls3D(position=[cx - 0.55 * d, cy - 0.75 * d, 0.8 * d], look_target=[cx, cy, 0.0],
                                eye_up=[0.0, 0.0, 1.0])
    spacing = 0.1 if bounds is None or bounds.diagonal_m < 10 else 1.0
    return rrb.Spatial3DView(origin=f"/{WORLD}", name="3D", background=[235, 235, 235],
                             line_grid=rrb.LineGrid3D(visible=True, spacing=spacing, color=[150, 150, 150, 120]),
                             eye_controls=eye)


def plot_views() -> list[rrb.TimeSeriesView]:
    return [rrb.TimeSeriesView(origin=f"/{PLOTS}/{group}", name=title,
                               plot_legend=rrb.PlotLegend(corner="LeftTop", visible=True))
            for group, title in PLOT_GROUPS]


def event_log() -> rrb.TextLogView:
    """The events with their simulated time and tick first, then level, text and kind (log/<kind>)."""
    columns = rrb.TextLogColumns(timeline_columns=[TimelineColumn(visible=True, timeline=TIMELINE),
                                                   TimelineColumn(visible=True, timeline="tick")],
                                 text_log_columns=[TextLogColumn(visible=True, kind="LogLevel"),
                                                   TextLogColumn(visible=True, kind="Body"),
                                                   TextLogColumn(visible=True, kind="EntityPath")])
    return rrb.TextLogView(origin=f"/{LOG}", name="Events", columns=columns)


def blueprint(bounds: MapBounds | None = None) -> rrb.Blueprint:
    """The whole layout: map (large) | 3D over the event log; below, the grouped plots (a second tab holds
    every other numeric field); the time panel opens on simulated seconds."""
    top = rrb.Horizontal(map_view(bounds),
                         rrb.Vertical(world_view(bounds),
                                      event_log(), row_shares=[3, 2]),
                         column_shares=[3, 2])
    plots = rrb.Tabs(rrb.Horizontal(*plot_views(), name="Plots"),
                     rrb.TimeSeriesView(origin=f"/{ENTRIES}", name="Every other numeric field"),
                     active_tab=0)
    return rrb.Blueprint(rrb.Vertical(top, plots, row_shares=[5, 2]),
                         rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
                         rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         auto_layout=False, auto_views=False)
