"""Rerun drawing of the control system's entries (docs/control-keys.md): plan, target, automaton state,
MMAA points and polygons, the current region and the vital layer's behaviour vectors."""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import rerun as rr

from recorder import rerun_style as style
from recorder.rerun_blueprint import MAP

CONTROL_KEYS = frozenset({"deliberative/plan", "functional/target", "functional/state", "functional/mmaa",
                          "functional/region", "functional/plan_request", "vital/behaviours"})


def _xy(value: Any) -> list[float] | None:
    """[x, y] of a finite pair, else None (nil, a wrong shape)."""
    if value is None:
        return None
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return None
    return [float(a[0]), float(a[1])] if a.shape == (2,) and np.isfinite(a).all() else None


def _polyline(value: Any) -> np.ndarray | None:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if a.size == 0:
        return np.zeros((0, 2))
    return a[:, :2] if a.ndim == 2 and a.shape[1] >= 2 and np.isfinite(a).all() else None


class ControlLogger:
    """Draws the control entries into the map of a RerunLogger (`owner`) and their changes into its event log.
    A malformed entry draws nothing."""

    def __init__(self, owner):
        self.owner = owner
        self.rec: rr.RecordingStream = owner.rec
        self.last: dict[str, Any] = {}
        self.polygons: dict[int, np.ndarray] = {}
        self.removed: dict[int, np.ndarray] = {}

    def entry(self, key: str, value: Any) -> None:
        if not isinstance(value, Mapping):
            return
        {"deliberative/plan": self._plan, "functional/target": self._target, "functional/state": self._state,
         "functional/mmaa": self._mmaa, "functional/region": self._region,
         "functional/plan_request": self._plan_request, "vital/behaviours": self._behaviours}[key](value)

    def _plan(self, value: Mapping[str, Any]) -> None:
        status = value.get("status")
        waypoints = _polyline(value.get("waypoints_m"))
        if waypoints is None or not isinstance(status, str):
            return
        if len(waypoints) >= 2:
            self.rec.log(f"{MAP}/plan/path", rr.LineStrips2D([waypoints], colors=[style.PLAN],
                                                            radii=rr.Radius.ui_points(2.0), draw_order=style.ORDER["plan"]))
            self.rec.log(f"{MAP}/plan/waypoints", rr.Points2D(waypoints, colors=[style.PLAN],
                                                             radii=rr.Radius.ui_points(3.0), draw_order=style.ORDER["plan"]))
            self.owner.show_in_legend("plan (waypoints)", style.PLAN)
        else:
            self.rec.log(f"{MAP}/plan", rr.Clear(recursive=True))
        request = value.get("request_id")
        if request != self.last.get("plan"):
            self.last["plan"] = request
            length = value.get("length_m")
            detail = (f"{len(waypoints)} waypoints, {length:.2f} m" if isinstance(length, (int, float)) and status == "ok"
                      else "no path")
            self.owner.event("plan", f"plan {request}: {status}, {detail}", level="INFO" if status == "ok" else "WARN")

    def _plan_request(self, value: Mapping[str, Any]) -> None:
        request = value.get("request_id")
        if request != self.last.get("plan_request"):
            self.last["plan_request"] = request
            goal = _xy(value.get("goal_m"))
            where = f" to ({goal[0]:.2f}, {goal[1]:.2f}) m" if goal else ""
            self.owner.event("plan", f"plan request {request}{where} ({value.get('reason', '?')})")

    def _target(self, value: Mapping[str, Any]) -> None:
        target = _xy(value.get("target_m"))
        if target is None:
            self.rec.log(f"{MAP}/target", rr.Clear(recursive=False))
            return
        label = "final" if value.get("final") else f"waypoint {value.get('waypoint_index', '?')}"
        self.rec.log(f"{MAP}/target", rr.Points2D([target], colors=[style.TARGET], labels=[label],
                                                 radii=rr.Radius.ui_points(6.0), draw_order=style.ORDER["target"]))
        self.owner.show_in_legend("target (MIDA)", style.TARGET)

    def _state(self, value: Mapping[str, Any]) -> None:
        state = value.get("state")
        if not isinstance(state, str):
            return
        goal = _xy(value.get("goal_m"))
        if goal is not None:
            self.rec.log(f"{MAP}/goal", rr.Points2D([goal], colors=[style.GOAL], labels=[f"goal {value.get('goal_index')}"],
                                                   radii=rr.Radius.ui_points(7.0), draw_order=style.ORDER["target"]))
            self.owner.show_in_legend("goal", style.GOAL)
        elif "goal" in self.last:
            self.rec.log(f"{MAP}/goal", rr.Clear(recursive=False))
        self.last["goal"] = goal
        behaviours = value.get("behaviours")
        names = ", ".join(str(b) for b in behaviours) if isinstance(behaviours, (list, tuple)) else "?"
        shown = (state, names)
        if shown != self.last.get("state"):
            self.last["state"] = shown
            self.owner.event("state", f"state {state} ({value.get('reason', '?')}): behaviours {names}")

    def _mmaa(self, value: Mapping[str, Any]) -> None:
        for field, path, color, name in (("live_m", "live", style.MMAA_LIVE, "MMAA points (live)"),
                                         ("definitive_m", "definitive", style.MMAA_DEFINITIVE,
                                          "MMAA points (definitive)")):
            points = _polyline(value.get(field))
            if points is None:
                continue
            self.rec.log(f"{MAP}/mmaa/{path}", rr.Points2D(points, colors=[color], radii=rr.Radius.ui_points(2.5),
                                                          draw_order=style.ORDER["mmaa"]))
            if len(points):
                self.owner.show_in_legend(name, color)
        changed = False
        removed = [i for i in value.get("removed") or () if isinstance(i, int)]
        for item in value.get("inserted") or ():           # both lists may hold every edit so far
            points = _polyline(item.get("points_m")) if isinstance(item, Mapping) else None
            if points is None or len(points) < 3 or not isinstance(item.get("id"), int):
                continue
            if item["id"] not in self.polygons and item["id"] not in self.removed:
                self.owner.event("map", f"MMAA inserted polygon {item['id']} ({len(points)} corners)")
                changed = True
            if item["id"] not in self.removed:
                self.polygons[item["id"]] = points
        for polygon_id in removed:
            if polygon_id not in self.removed:
                self.removed[polygon_id] = self.polygons.pop(polygon_id, np.zeros((0, 2)))
                self.owner.event("map", f"MMAA removed polygon {polygon_id}")
                changed = True
        if changed:
            self._polygons("inserted", self.polygons, style.MMAA_DEFINITIVE, "MMAA inserted polygon")
            self._polygons("removed", {k: v for k, v in self.removed.items() if len(v)}, style.MMAA_REMOVED,
                           "MMAA removed polygon")

    def _polygons(self, path: str, polygons: dict[int, np.ndarray], color, name: str) -> None:
        ids = sorted(polygons)
        strips = [np.vstack([polygons[i], polygons[i][:1]]) for i in ids]
        self.rec.log(f"{MAP}/mmaa/{path}", rr.LineStrips2D(strips, colors=[color], labels=[str(i) for i in ids],
                                                          radii=rr.Radius.ui_points(2.0), draw_order=style.ORDER["mmaa"]))
        if strips:
            self.owner.show_in_legend(name, color)

    def _region(self, value: Mapping[str, Any]) -> None:
        region, name = value.get("region_id"), value.get("name")
        if not isinstance(region, int) or (region, name) == self.last.get("region"):
            return
        self.last["region"] = (region, name)
        outline = self.owner.regions.get(region)
        if outline is not None:
            self.rec.log(f"{MAP}/current_region", rr.LineStrips2D([outline], colors=[style.REGION_ACTIVE],
                                                         radii=rr.Radius.ui_points(3.0), draw_order=style.ORDER["regions"]))
            self.owner.show_in_legend("current region", style.REGION_ACTIVE)
        else:
            self.rec.log(f"{MAP}/current_region", rr.Clear(recursive=False))
        self.owner.event("region", f"region {region} {name}" if region >= 0 else "outside every region")

    def _behaviours(self, value: Mapping[str, Any]) -> None:
        """The behaviours' vectors and the fused one as arrows at the estimated pose (the truth when there is none)."""
        pose = self.owner.estimate or self.owner.truth
        at = pose[:2] if pose is not None else None
        vectors = value.get("vectors")
        if at is None or not isinstance(vectors, Mapping):
            return
        scale_m = 3.0 * self.owner.mark_m
        names, arrows, colors = [], [], []
        for name in sorted(vectors):
            v = _xy(vectors[name])
            if v is not None and math.hypot(*v) > 0:
                names.append(str(name))
                arrows.append([scale_m * v[0], scale_m * v[1]])
                colors.append(style.BEHAVIOURS.get(name, style.OTHER_BEHAVIOUR))
        fused = _xy(value.get("fused"))
        if fused is not None and math.hypot(*fused) > 0:
            names.append("fused")
            arrows.append([scale_m * fused[0], scale_m * fused[1]])
            colors.append(style.FUSED)
        if arrows:
            self.rec.log(f"{MAP}/behaviours", rr.Arrows2D(origins=[list(at)] * len(arrows), vectors=arrows, colors=colors,
                                                         labels=names, radii=rr.Radius.ui_points(2.0),
                                                         draw_order=style.ORDER["behaviours"]))
            self.owner.show_in_legend("behaviour vectors (fused black)", style.FUSED)
        else:
            self.rec.log(f"{MAP}/behaviours", rr.Clear(recursive=False))
