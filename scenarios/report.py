"""`simrob report RUN`: a one-page HTML summary of a recorded run (scenario, seed, fingerprint, the map with
the true and estimated trails, error and probability over time, the events), with its PNGs beside it."""
from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from recorder import rerun_style as style

PAGE_WIDTH_PX = 960


@dataclass
class RunSeries:
    """Per tick of a recording: truth (x, y), estimate (x, y), error against the truth of the tick before [m],
    probability, localized; and the events (tick, sim_s, kind, text)."""

    truth: list[tuple[int, float, float]] = field(default_factory=list)
    estimate: list[tuple[int, float, float, float, float, bool]] = field(default_factory=list)
    events: list[tuple[int, float, str, str]] = field(default_factory=list)


def _hex(colour: tuple[int, int, int]) -> str:
    return "#%02x%02x%02x" % colour


def read_series(reader) -> RunSeries:
    """Truth, estimate and events of a RunReader's recording."""
    out = RunSeries()
    truth_before: tuple[float, float] | None = None
    truth: tuple[float, float] | None = None
    localized = ever = None
    state = None
    for record in reader.ticks():
        values = record.values()
        sim_s = record.sim_ns * 1e-9
        truth_before = truth
        t = values.get("world/truth")
        if isinstance(t, dict) and "pose" in t:
            truth = (float(t["pose"][0]), float(t["pose"][1]))
            out.truth.append((record.tick, *truth))
        e = values.get("localizer/estimate")
        if isinstance(e, dict) and "x_m" in e:
            ref = truth_before or truth
            error = math.hypot(e["x_m"] - ref[0], e["y_m"] - ref[1]) if ref else math.nan
            out.estimate.append((record.tick, float(e["x_m"]), float(e["y_m"]), error, float(e.get("probability", math.nan)),
                                 bool(e.get("localized", False))))
            if bool(e.get("localized", False)) != localized:
                if e.get("localized"):
                    out.events.append((record.tick, sim_s, "localizer", "relocalized" if ever else "localized"))
                    ever = True
                elif localized:
                    out.events.append((record.tick, sim_s, "localizer", "lost the pose"))
                localized = bool(e.get("localized", False))
        c = values.get("world/collisions")
        for item in (c.get("events") or ()) if isinstance(c, dict) else ():
            out.events.append((record.tick, sim_s, "collision", f"collision with {item.get('object', '?')}"))
        s = values.get("functional/state")
        if isinstance(s, dict) and s.get("state") != state:
            state = s.get("state")
            out.events.append((record.tick, sim_s, "state", f"{state} ({s.get('reason', '?')})"))
        for item in values.get("director/events") or () if isinstance(values.get("director/events"), list) else ():
            if isinstance(item, dict):
                fields = ", ".join(f"{k} {item[k]}" for k in sorted(item) if k != "action")
                out.events.append((record.tick, sim_s, "operator", f"{item.get('action')}: {fields}"))
    for event in reader.events():
        payload = ", ".join(f"{k} {v}" for k, v in sorted(event.payload.items())) if isinstance(event.payload, dict) else ""
        out.events.append((event.tick, event.sim_ns * 1e-9, event.kind, payload))
    out.events.sort(key=lambda e: (e[0], e[2]))
    return out


def _map_figure(series: RunSeries, walls: list[np.ndarray], path: Path) -> Path:
    from scenarios import plotting  # matplotlib: imported only when a report is drawn
    fig, (ax,) = plotting.figure(1, 1, height_in=4.2)
    for wall in walls:
        ax.plot(wall[:, 0], wall[:, 1], color=_hex(style.WALL), lw=1.4)
    if series.truth:
        t = np.array([row[1:] for row in series.truth])
        ax.plot(t[:, 0], t[:, 1], color=_hex(style.TRUTH), lw=1.6, label="true path")
        ax.plot(*t[0], "o", color=_hex(style.TRUTH), ms=5, label="start")
    localized = [row for row in series.estimate if row[5]]
    if localized:
        e = np.array([row[1:3] for row in localized])
        ax.plot(e[:, 0], e[:, 1], ".", color=_hex(style.ESTIMATE), ms=1.6, label="estimate while localized")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if ax.get_legend_handles_labels()[0]:
        fig.legend(loc="outside right upper")
    return plotting.save(fig, path)


def _series_figure(series: RunSeries, dt_s: float, path: Path) -> Path:
    from scenarios import plotting
    fig, (top, bottom) = plotting.figure(2, 1, height_in=3.4, sharex=True)
    if series.estimate:
        e = np.array([row[:5] for row in series.estimate], dtype=np.float64)
        top.plot(e[:, 0] * dt_s, 100 * e[:, 3], color=_hex(style.ESTIMATE), lw=1.0)
        bottom.plot(e[:, 0] * dt_s, e[:, 4], color=_hex(style.PLAN), lw=1.0)
    top.set_ylabel("pose error [cm]")
    top.set_yscale("symlog", linthresh=10)
    top.set_yticks([0, 5, 10, 100], ["0", "5", "10", "100"])
    bottom.set_ylabel("probability")
    bottom.set_ylim(0, 1.02)
    bottom.set_xlabel("simulated time [s]")
    return plotting.save(fig, path)


def _walls(scenario) -> list[np.ndarray]:
    if scenario is None or not scenario.section("maps"):
        return []
    from maps.scenario import load_maps
    plan = load_maps(scenario).plan
    return [np.vstack([w.points_m, w.points_m[:1]]) if w.closed else np.asarray(w.points_m) for w in plan.walls]


def write_report(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Write `report.html`, `map.png` and `series.png` into `out` (default RUN/report/); returns the HTML's path."""
    from bus.errors import ScenarioError
    from recorder.reader import RunReader

    reader = RunReader(run_dir, quiet=True)
    meta = reader.metadata
    folder = Path(out) if out is not None else reader.segments[0].parent / "report"
    folder.mkdir(parents=True, exist_ok=True)
    try:
        scenario = reader.scenario()
    except ScenarioError:
        scenario = None
    series = read_series(reader)
    ticks = [r[0] for r in series.truth] or [0]
    fingerprint = reader.fingerprint_at(max(ticks))
    _map_figure(series, _walls(scenario), folder / "map.png")
    _series_figure(series, float(meta.get("dt_s", 0.05)), folder / "series.png")
    localized = [r for r in series.estimate if r[5]]
    after = [r[3] for r in series.estimate if localized and r[0] >= localized[0][0]]
    facts = [("scenario", f"{meta.get('scenario')} ({meta.get('scenario_file', '')})"), ("seed", meta.get("seed")),
             ("run id", meta.get("run_id")), ("ticks", f"{len(ticks)} of {meta.get('dt_s')} s "
                                                       f"({len(ticks) * float(meta.get('dt_s', 0)):.1f} s simulated)"),
             ("roles", ", ".join(meta.get("roles", []))),
             ("fingerprint", fingerprint.hex() if fingerprint else "-"),
             ("localized at", f"tick {localized[0][0]}" if localized else "never"),
             ("mean error after", f"{100 * float(np.mean(after)):.1f} cm" if after else "-"),
             ("events", str(len(series.events)))]
    rows = "\n".join(f"<tr><td>{t}</td><td>{s:.2f}</td><td>{html.escape(k)}</td><td>{html.escape(x)}</td></tr>"
                     for t, s, k, x in series.events[:200]) or "<tr><td colspan=4>no events</td></tr>"
    more = f"<p>… and {len(series.events) - 200} more</p>" if len(series.events) > 200 else ""
    mono = ' class="fingerprint"'
    facts_rows = "".join(f"<tr><td>{k}</td><td{mono if k == 'fingerprint' else ''}>{html.escape(str(v))}</td></tr>"
                         for k, v in facts)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>simrob run {html.escape(str(meta.get('run_id')))}</title>
<style>
body {{ font-family: sans-serif; width: {PAGE_WIDTH_PX}px; margin: 16px auto; color: #222; font-size: 14px; }}
h1 {{ font-size: 20px; margin: 0 0 8px; }} h2 {{ font-size: 16px; margin: 18px 0 6px; }}
table {{ border-collapse: collapse; }} td, th {{ padding: 2px 10px 2px 0; text-align: left; vertical-align: top; }}
.facts td:first-child {{ color: #666; }} .fingerprint {{ font-family: monospace; font-size: 12px; }}
.events td, .events th {{ border-bottom: 1px solid #e5e5e5; font-size: 13px; }}
img {{ width: 100%; }}
</style></head><body>
<h1>Run {html.escape(str(meta.get('run_id')))}</h1>
<table class="facts">{facts_rows}</table>
<h2>Map, true path and estimate</h2><img src="map.png" alt="map with the true and estimated trails">
<h2>Pose error and probability over time</h2><img src="series.png" alt="error and probability over time">
<h2>Events</h2><table class="events"><tr><th>tick</th><th>sim s</th><th>kind</th><th>what</th></tr>
{rows}</table>{more}
</body></html>
"""
    target = folder / "report.html"
    target.write_text(page, encoding="utf-8")
    return target


def main_report(args) -> int:
    """`simrob report RUN [--out DIR]`; a folder that holds no recording is bad input (exit 2)."""
    import sys

    from bus.errors import ERROR_PREFIX, EXIT_BAD_INPUT
    from recorder.errors import RecordingError
    try:
        path = write_report(args.run, args.out)
    except RecordingError as exc:
        print(f"{ERROR_PREFIX}{exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"report: {path}")
    return 0


def add_arguments(parser) -> Any:
    parser.add_argument("run", help="a run folder (runs/<run_id>) or its run.mcap")
    parser.add_argument("--out", help="folder for report.html and its PNGs (default: RUN/report)")
    parser.set_defaults(func=main_report)
    return parser
