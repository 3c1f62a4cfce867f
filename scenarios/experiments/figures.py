"""Figures of the experiments (ours against the thesis's tables), drawn with matplotlib at A4 width.

The API: `FIGURES[name](results) -> matplotlib Figure`, one function per `simrob experiment` name, taking
the experiment's JSON results (the list `--json` prints: `[{"job": {...}, "metrics": {...}, "series"?:
{...}}, ...]`); `write(name, results, path)` saves it as PNG. A new experiment plugs in with

    @figure_of("navigate")
    def navigate(results: list[dict]) -> Figure: ...

using scenarios.plotting (figure(), paired_bars(), save()) for the shared size and style, and
`simrob experiment NAME --png PATH` then writes its figure. Every value drawn comes from `results` (plus
the thesis's tables in scenarios.experiments.thesis), so a figure redrawn from a saved JSON is the same.
"""
from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any, Callable

import numpy as np
from matplotlib.figure import Figure

from scenarios import plotting
from scenarios.experiments import thesis

FIGURES: dict[str, Callable[[list[dict]], Figure]] = {}
THESIS_FIG_7_4_LOCALIZED_CYCLE = 346


def figure_of(name: str):
    """Register `fn(results) -> Figure` as the figure of experiment `name`."""
    def register(fn: Callable[[list[dict]], Figure]) -> Callable[[list[dict]], Figure]:
        FIGURES[name] = fn
        return fn
    return register


def write(name: str, results: list[dict], path: str | Path) -> Path:
    """Draw experiment `name`'s figure from its JSON results and save it as PNG at `path`."""
    if name not in FIGURES:
        raise KeyError(f"no figure for experiment {name!r}; known: {', '.join(sorted(FIGURES))}")
    return plotting.save(FIGURES[name](results), path)


def spread(values: list[Any]) -> tuple[float, float]:
    """(mean, standard deviation) of the values that are not None; NaN, NaN when there are none."""
    vals = [float(v) for v in values if v is not None]
    if not vals:
        return math.nan, math.nan
    return float(np.mean(vals)), float(np.std(vals))


def rows_of(results: list[dict], set_name: Any) -> list[dict]:
    return [r["metrics"] for r in results if r["job"]["set"] == set_name]


def success_percent(rows: list[dict], key: str = "localized") -> float:
    return 100.0 * sum(bool(m[key]) for m in rows) / len(rows) if rows else math.nan


def _sets(results: list[dict], order: tuple) -> list:
    present = {r["job"]["set"] for r in results}
    return [s for s in order if s in present]


def _title(fig: Figure, text: str, results: list[dict]) -> None:
    """The title, and one legend (ours with its implementation and number of runs, the thesis's) under the panels."""
    impl = results[0]["job"].get("impl", "?") if results else "?"
    per_set = max(Counter(str(r["job"]["set"]) for r in results).values()) if results else 0
    fig.suptitle(text)
    handles, _ = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, [f"ours ({'thesis MCL' if impl == 'thesis' else impl.upper()}, {per_set} run{'s' if per_set != 1 else ''} per set)",
                         "thesis (10 runs per set)"],
               loc="outside lower center", ncols=2)


@figure_of("localize-global")
def localize_global(results: list[dict]) -> Figure:
    """Tables 7.1-7.3: success rate, cycles to localize and error after localizing per particle count."""
    sets = _sets(results, (100, 500, 1000))
    fig, (a, b, c) = plotting.figure(1, 3)
    labels = [str(n) for n in sets]
    ours = {n: rows_of(results, n) for n in sets}
    th = {n: [t for t in thesis.GLOBAL[n] if t is not None] for n in sets}
    plotting.paired_bars(a, labels, [success_percent(ours[n]) for n in sets],
                         [100 * thesis.GLOBAL_MEANS[n][6] for n in sets], "localized runs [%]")
    a.set_ylim(0, 105)
    a.set_title("success rate")
    cyc = [spread([m["cycles_to_localize"] for m in ours[n]]) for n in sets]
    tcyc = [spread([t[0] for t in th[n]]) for n in sets]
    plotting.paired_bars(b, labels, [v[0] for v in cyc], [v[0] for v in tcyc], "cycles to localize",
                         [v[1] for v in cyc], [v[1] for v in tcyc])
    b.set_title("cycles to localize")
    err = [spread([m.get("error_mean_cm") for m in ours[n] if m["localized"]]) for n in sets]
    terr = [spread([t[1] for t in th[n]]) for n in sets]
    plotting.paired_bars(c, labels, [v[0] for v in err], [v[0] for v in terr], "real error [cm]",
                         [v[1] for v in err], [v[1] for v in terr])
    c.set_title("error after localizing")
    for ax in (a, b, c):
        ax.set_xlabel("particles")
    _title(fig, "Global localization in Trinity (mean, spread over seeds)", results)
    return fig


@figure_of("localize-local-pipca")
def localize_local_pipca(results: list[dict]) -> Figure:
    """§7.1.1: PIPCA from a known start, our means (spread over seeds) beside the thesis's."""
    return _known_start(results, thesis.LOCAL_PIPCA, "PIPCA, known start, 100 particles")


def _known_start(results: list[dict], ref: dict, title: str) -> Figure:
    rows = [r["metrics"] for r in results]
    ok = [m for m in rows if m["localized"]]
    fig, axes = plotting.figure(1, 4)
    panels = (("error_cm", "real error [cm]", [m["error_all_mean_cm"] for m in rows]),
              ("probability", "probability", [m.get("probability") for m in ok]),
              ("dispersion_cm", "dispersion [cm]", [m.get("dispersion_cm") for m in ok]),
              ("grouped", "grouped share", [m.get("grouped") for m in ok]))
    for ax, (key, label, values) in zip(axes, panels):
        mean, std = spread(values)
        plotting.paired_bars(ax, [""], [mean], [ref[key]], label, [std], None)
        ax.set_title(label.split(" [")[0])
        ax.set_xticks([])
    _title(fig, title, results)
    return fig


@figure_of("relocalize")
def relocalize(results: list[dict]) -> Figure:
    """Table 7.4: cycles to relocalize from ten wrong poses, per particle count."""
    sets = _sets(results, (100, 500, 1000))
    fig, (a, b) = plotting.figure(1, 2)
    labels = [str(n) for n in sets]
    ours = {n: rows_of(results, n) for n in sets}
    plotting.paired_bars(a, labels, [success_percent(ours[n], "cycles_to_correct") for n in sets],
                         [100.0] * len(sets), "relocalized runs [%]")
    a.set_ylim(0, 105)
    a.set_title("success rate")
    cyc = [spread([m["cycles_to_correct"] for m in ours[n]]) for n in sets]
    tcyc = [spread(thesis.RELOCALIZE[n]) for n in sets]
    plotting.paired_bars(b, labels, [v[0] for v in cyc], [v[0] for v in tcyc], "cycles to relocalize",
                         [v[1] for v in cyc], [v[1] for v in tcyc])
    b.set_title("cycles to relocalize (mean, spread over poses)")
    for ax in (a, b):
        ax.set_xlabel("particles")
    _title(fig, "Relocalization from a wrong pose believed at 99 %", results)
    return fig


@figure_of("localize-dynamic")
def localize_dynamic(results: list[dict]) -> Figure:
    """Tables 7.5-7.7: success, cycles to localize and relocalizations per dynamic level (500 particles)."""
    levels = _sets(results, (1, 2, 3))
    fig, (a, b, c) = plotting.figure(1, 3)
    labels = [f"level {n}" for n in levels]
    ours = {n: rows_of(results, n) for n in levels}
    th = {n: [t for t in thesis.DYNAMIC[n] if t is not None] for n in levels}
    plotting.paired_bars(a, labels, [success_percent(ours[n]) for n in levels],
                         [100 * thesis.DYNAMIC_MEANS[n][4] for n in levels], "localized runs [%]")
    a.set_ylim(0, 105)
    a.set_title("success rate")
    cyc = [spread([m["cycles_to_localize"] for m in ours[n]]) for n in levels]
    tcyc = [spread([t[0] for t in th[n]]) for n in levels]
    plotting.paired_bars(b, labels, [v[0] for v in cyc], [v[0] for v in tcyc], "cycles to localize",
                         [v[1] for v in cyc], [v[1] for v in tcyc])
    b.set_title("cycles to localize")
    rel = [spread([m.get("relocalizations") for m in ours[n] if m["localized"]]) for n in levels]
    trel = [spread([t[1] for t in th[n]]) for n in levels]
    plotting.paired_bars(c, labels, [v[0] for v in rel], [v[0] for v in trel], "relocalizations per run",
                         [v[1] for v in rel], [v[1] for v in trel])
    c.set_title("relocalizations")
    _title(fig, "Localization among unmapped obstacles, 500 particles", results)
    return fig


@figure_of("figure-7-4")
def figure_7_4(results: list[dict]) -> Figure:
    """Fig. 7.4: real error [cm] and the particles' max/min probability per cycle, on their own axes; the
    cycle at which we localized and the thesis's (346) marked."""
    result = results[0]
    s, m = result["series"], result["metrics"]
    fig, (top, bottom) = plotting.figure(2, 1, height_in=3.6, sharex=True)
    top.plot(s["tick"], [100 * e for e in s["error_m"]], color=plotting.THIRD, lw=1.0, label="real error")
    top.set_ylabel("real error [cm]")
    top.set_yscale("symlog", linthresh=10)
    bottom.plot(s["tick"], s["p_max"], color=plotting.OURS, lw=1.0, label="max probability")
    bottom.plot(s["tick"], s["p_min"], color="#2a9d4a", lw=1.0, label="min probability")
    bottom.set_ylabel("particle probability")
    bottom.set_ylim(0, 1.02)
    bottom.set_xlabel("cycle (tick)")
    top.set_yticks([0, 5, 10, 100], ["0", "5", "10", "100"])
    first = m.get("cycles_to_localize")
    for ax in (top, bottom):
        if first is not None:
            ax.axvline(s["tick"][first], color="black", ls="-", lw=0.9,
                       label=f"ours localized (cycle {int(s['tick'][first])})")
        ax.axvline(THESIS_FIG_7_4_LOCALIZED_CYCLE, color="#666666", ls="--", lw=0.9,
                   label=f"thesis localized (cycle {THESIS_FIG_7_4_LOCALIZED_CYCLE})")
    handles = {}
    for ax in (top, bottom):
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncols=3)
    impl = result["job"].get("impl", "?")
    fig.suptitle(f"Fig. 7.4: Trinity, 500 particles, {impl}: error and particle probability per cycle", fontsize=9.5)
    return fig


@figure_of("plan-static")
def plan_static(results: list[dict]) -> Figure:
    """Tab. 7.8: path length and planning time per goal, ours beside the thesis's (planning's JSON)."""
    from scenarios.experiments.planning import TAB_7_8
    rows = results[0]["rows"]
    labels = [str(i + 1) for i in range(len(rows))]
    thesis_rows = [TAB_7_8[i] if results[0]["scenario"] == "trinity" and i < len(TAB_7_8) else (None, None)
                   for i in range(len(rows))]
    fig, axes = plotting.figure(1, 2, height_in=2.6)
    plotting.paired_bars(axes[0], labels, [r["length_m"] * 100 for r in rows], [t[1] for t in thesis_rows],
                         "path length (cm)")
    axes[0].set_xlabel("goal")
    axes[0].legend(fontsize=7)
    plotting.paired_bars(axes[1], labels, [r["ms"] / 1000 for r in rows], [t[0] for t in thesis_rows],
                         "planning time (s, log)", names=("ours (CPU)", "thesis (900 MHz Athlon)"))
    axes[1].set_yscale("log")
    axes[1].set_xlabel("goal")
    axes[1].legend(fontsize=7)
    fig.suptitle(f"Tab. 7.8: A* only on {results[0]['scenario']}, from {results[0]['start_pose'][:2]}", fontsize=9.5)
    return fig


@figure_of("topology-gain")
def topology_gain(results: list[dict]) -> Figure:
    """§7.2.4: the pre-plan's gain in expanded cells per pair and floor, the thesis's mean and maximum marked."""
    from scenarios.experiments.planning import GAIN_MAX_PCT, GAIN_MEAN_PCT
    fig, axes = plotting.figure(1, len(results), height_in=2.6)
    for ax, result in zip(axes, results):
        gains = [r["astar"]["gain_cells_pct"] for r in result["rows"]]
        ax.bar(range(1, len(gains) + 1), gains, color=plotting.OURS, label="ours: A* cells")
        ax.axhline(GAIN_MEAN_PCT, color=plotting.THIRD, linestyle="--", linewidth=1, label="thesis mean")
        ax.axhline(GAIN_MAX_PCT, color=plotting.THIRD, linestyle=":", linewidth=1, label="thesis max")
        ax.set_xticks(range(1, len(gains) + 1))
        ax.set_xlabel("pair")
        ax.set_ylabel("gain of the pre-plan (%)")
        ax.set_title(f"{result['scenario']}: mean {result['summary']['astar_cells_mean_pct']:.1f} %")
        ax.legend(fontsize=7)
    fig.suptitle("§7.2.4: cells A* expands, with the region pre-plan against without", fontsize=9.5)
    return fig


@figure_of("navigate-static")
def navigate_static(results: list[dict]) -> Figure:
    """Tab. 7.8 driven: plan length per goal beside the thesis's, and the real error on the way."""
    from scenarios.experiments.navigation import THESIS_LENGTH_CM
    goals = sorted({tuple(r["goal"]) for r in results}, key=[tuple(r["goal"]) for r in results].index)
    labels = [str(i + 1) for i in range(len(goals))]
    per_goal = [[r for r in results if tuple(r["goal"]) == g] for g in goals]
    lengths = [spread([r["plan_length_m"] and r["plan_length_m"] * 100 for r in rows]) for rows in per_goal]
    errors = [spread([r["mean_error_m"] and r["mean_error_m"] * 100 for r in rows]) for rows in per_goal]
    fig, axes = plotting.figure(1, 2, height_in=2.6)
    plotting.paired_bars(axes[0], labels, [m for m, _ in lengths], THESIS_LENGTH_CM[:len(goals)],
                         "plan length (cm)", ours_err=[s for _, s in lengths])
    axes[0].set_xlabel("goal")
    axes[0].legend(fontsize=7)
    reached = sum(bool(r["reached"]) for r in results)
    axes[1].bar(range(len(goals)), [m for m, _ in errors], yerr=[s for _, s in errors], color=plotting.OURS, capsize=2)
    axes[1].set_xticks(range(len(goals)), labels)
    axes[1].set_xlabel("goal")
    axes[1].set_ylabel("mean real error on the way (cm)")
    axes[1].set_title(f"reached, no collision: {reached}/{len(results)} (thesis 10/10)")
    fig.suptitle("Tab. 7.8: navigation in the static arena from the known start", fontsize=9.5)
    return fig


def _navigate_tour(results: list[dict], title: str) -> Figure:
    seeds = [str(r["seed"]) for r in results]
    fig, axes = plotting.figure(1, 2, height_in=2.6)
    axes[0].bar(range(len(results)), [r["goals_reached"] for r in results], color=plotting.OURS, label="goals reached")
    axes[0].bar(range(len(results)), [r["collisions"] for r in results], color=plotting.THIRD, label="collisions")
    axes[0].axhline(5, color=plotting.THESIS, linestyle="--", linewidth=1, label="goals given (the thesis: all)")
    axes[0].set_xticks(range(len(results)), seeds)
    axes[0].set_xlabel("seed")
    axes[0].set_ylabel("count")
    axes[0].legend(fontsize=7)
    axes[1].bar(range(len(results)), [(r["mean_error_m"] or math.nan) * 100 for r in results], color=plotting.OURS)
    axes[1].set_xticks(range(len(results)), seeds)
    axes[1].set_xlabel("seed")
    axes[1].set_ylabel("mean real error (cm)")
    fig.suptitle(title, fontsize=9.5)
    return fig


@figure_of("navigate-unmapped")
def navigate_unmapped(results: list[dict]) -> Figure:
    return _navigate_tour(results, "§7.2.2: five goals among furniture the map lacks (the thesis: all reached, 2.16 cm)")


@figure_of("navigate-moving")
def navigate_moving(results: list[dict]) -> Figure:
    return _navigate_tour(results, "§7.2.3: five goals among seven moving people")


@figure_of("navigate-global")
def navigate_global(results: list[dict]) -> Figure:
    """Unknown start (and the kidnap): goals reached and collisions per run; true distance at each goal."""
    labels = [f"{r['job']['seed']}{'k' if 'kidnap' in r else ''}" for r in results]
    fig, axes = plotting.figure(1, 2, height_in=2.6)
    x = np.arange(len(results))
    axes[0].bar(x - 0.2, [r["goals_reached"] for r in results], 0.4, color=plotting.OURS, label="goals reached")
    axes[0].bar(x + 0.2, [r["collisions"] for r in results], 0.4, color=plotting.THIRD, label="collisions")
    axes[0].set_xticks(x, labels)
    axes[0].set_xlabel("seed (k: kidnapped)")
    axes[0].set_ylabel("count")
    axes[0].legend(fontsize=7)
    for r, label in zip(results, labels):
        goals = r["goals"]
        axes[1].plot([g["goal_index"] + 1 for g in goals], [100 * g["true_distance_m"] for g in goals], "o-",
                     markersize=3, linewidth=0.8, label=label)
    axes[1].set_xlabel("goal")
    axes[1].set_ylabel("true distance at the goal (cm)")
    localized = [r["cycles_to_localize"] for r in results if r["cycles_to_localize"] is not None]
    axes[1].set_title(f"localized after {min(localized, default='-')}-{max(localized, default='-')} cycles",
                      fontsize=8)
    axes[1].legend(fontsize=6)
    fig.suptitle("Ten goals of Tab. 7.8 from an unknown start, one run each", fontsize=9.5)
    return fig


@figure_of("map-update")
def map_update(results: list[dict]) -> Figure:
    """MMAA: per object of each run, the Hausdorff distance and the farthest vertex of its inserted polygon
    from the true outline (cm) and their area overlap (IoU, %); per mapped wall the world lacks, the
    share of it the map still holds (%)."""
    fig, axes = plotting.figure(1, 3, height_in=2.8, width_ratios=[3, 2, 1])
    labels, hausdorff, farthest, iou = [], [], [], []
    for r in results:
        for o in r["objects"]:
            labels.append(f"{o['name']}\n{r['job']['world']} {r['job']['seed']}")
            missing = o["inserted"] is None
            hausdorff.append(math.nan if missing else 100 * o["hausdorff_m"])
            farthest.append(math.nan if missing else 100 * o["distance_m"])
            iou.append(math.nan if missing else 100 * o["iou"])
    x = np.arange(len(labels))
    axes[0].bar(x - 0.2, hausdorff, 0.4, color=plotting.OURS, label="Hausdorff")
    axes[0].bar(x + 0.2, farthest, 0.4, color=plotting.OURS, alpha=0.5, label="farthest vertex")
    axes[0].axhline(3.0, color=plotting.THESIS, linestyle="--", linewidth=1, label="3 cm")
    axes[0].set_xticks(x, labels, fontsize=6)
    axes[0].set_ylabel("inserted polygon to true outline (cm)")
    movers = sum(len(r["movers_inserted"]) for r in results)
    stray = sum(len(r["stray"]) for r in results)
    axes[0].set_title(f"movers ever inserted: {movers}; stray polygons: {stray}; not inserted: "
                      f"{sum(math.isnan(v) for v in hausdorff)}", fontsize=8)
    axes[0].legend(fontsize=6)
    axes[1].bar(x, iou, color=plotting.OURS)
    axes[1].set_xticks(x, [label.split("\n")[0] for label in labels], fontsize=6)
    axes[1].set_ylim(0, 100)
    axes[1].set_ylabel("area overlap, IoU (%)")
    walls = [(f"{w['id']}\n{r['job']['world']} {r['job']['seed']}", 100 * w["held_m"] / w["length_m"])
             for r in results for w in r.get("removed_walls", [])]
    axes[2].bar(range(len(walls)), [v for _, v in walls], color=plotting.OURS)
    axes[2].set_xticks(range(len(walls)), [n for n, _ in walls], fontsize=6)
    axes[2].set_ylim(0, 100)
    axes[2].set_ylabel("removed wall still in the map (%)")
    fig.suptitle("Map update (MMAA): unmapped furniture inserted, missing walls removed, movers kept out", fontsize=9.5)
    return fig
