"""Figures of every experiment and bench: `--png` writes an A4-width PNG with content, drawn from the very
numbers the command prints as JSON.

    simrob experiment NAME --json --png P   /   simrob bench NAME --json --png P
    P == FIGURES[NAME](json) rendered again;  the figure's bars and lines hold the JSON's numbers
"""
from __future__ import annotations

import importlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.container import BarContainer
from PIL import Image

import bench.figures
from scenarios import plotting
from scenarios.experiments import figures, main as experiment_main, thesis

A4_WIDTH_PX = round(plotting.A4_TEXT_WIDTH_IN * plotting.DPI)


def check_png(path: Path) -> Image.Image:
    """A4 text width, a sensible height, and drawn on: many non-white pixels of several colours."""
    image = Image.open(path).convert("RGB")
    assert image.size[0] == A4_WIDTH_PX and 300 <= image.size[1] <= 1000
    pixels = np.asarray(image, dtype=np.int32).reshape(-1, 3)
    inked = (pixels < 235).any(axis=1).mean()
    assert 0.02 < inked < 0.6
    assert len(np.unique(pixels // 32, axis=0)) >= 6
    return image


def same_rendering(path: Path, fig, tmp_path: Path) -> None:
    again = plotting.save(fig, tmp_path / "again.png")
    assert np.array_equal(np.asarray(Image.open(path)), np.asarray(Image.open(again)))


def bar_groups(ax) -> list[list[float]]:
    """The heights of each group of bars of an axes, in drawing order."""
    return [[p.get_height() for p in c] for c in ax.containers if isinstance(c, BarContainer)]


def ours(ax) -> list[float]:
    """Heights of the first bar group (ours) of a paired-bar axes."""
    return bar_groups(ax)[0]


def theirs(ax) -> list[float]:
    return bar_groups(ax)[-1]


def nan_list(values) -> list[float]:
    return [math.nan if v is None else float(v) for v in values]


def close(a, b) -> None:
    np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_nan=True, rtol=1e-12)


#: Few particles and a coarse range table keep each run short (the sets keep their names: 100, 500, ...).
SMALL = ["--param", "particles=20", "--param", "table_cell_m=0.2", "--param", "table_n_theta=24"]


def run_experiment(name: str, tmp_path: Path, capsys, *args: str) -> tuple[list[dict], Path]:
    png = tmp_path / f"{name}.png"
    assert experiment_main([name, "--seeds", "1", "--json", "--png", str(png), *SMALL, *args]) == 0
    return json.loads(capsys.readouterr().out), png


def by_set(results: list[dict], key: str, order) -> list:
    return [next(r["metrics"][key] for r in results if r["job"]["set"] == s) for s in order]


def test_localize_global_figure(tmp_path, capsys):
    results, png = run_experiment("localize-global", tmp_path, capsys, "--ticks", "6")
    check_png(png)
    fig = figures.FIGURES["localize-global"](results)
    success, cycles, error = fig.axes[:3]
    close(ours(success), [100.0 * bool(v) for v in by_set(results, "localized", (100, 500, 1000))])
    close(theirs(success), [80.0, 100.0, 100.0])
    close(ours(cycles), nan_list(by_set(results, "cycles_to_localize", (100, 500, 1000))))
    close(theirs(cycles), [np.mean([t[0] for t in thesis.GLOBAL[n] if t]) for n in (100, 500, 1000)])
    close(theirs(error), [np.mean([t[1] for t in thesis.GLOBAL[n] if t]) for n in (100, 500, 1000)])
    same_rendering(png, fig, tmp_path)


def test_pipca_figure(tmp_path, capsys):
    results, png = run_experiment("localize-local-pipca", tmp_path, capsys, "--ticks", "6")
    check_png(png)
    fig = figures.FIGURES["localize-local-pipca"](results)
    close(ours(fig.axes[0]), [results[0]["metrics"]["error_all_mean_cm"]])
    close(theirs(fig.axes[0]), [thesis.LOCAL_PIPCA["error_cm"]])
    close(theirs(fig.axes[2]), [thesis.LOCAL_PIPCA["dispersion_cm"]])
    same_rendering(png, fig, tmp_path)


def test_relocalize_figure(tmp_path, capsys):
    results, png = run_experiment("relocalize", tmp_path, capsys, "--ticks", "6")
    check_png(png)
    fig = figures.FIGURES["relocalize"](results)
    correct = by_set(results, "cycles_to_correct", (100, 500, 1000))
    close(ours(fig.axes[0]), [100.0 * (c is not None) for c in correct])
    close(ours(fig.axes[1]), nan_list(correct))
    close(theirs(fig.axes[1]), [np.mean(thesis.RELOCALIZE[n]) for n in (100, 500, 1000)])
    same_rendering(png, fig, tmp_path)


def test_localize_dynamic_figure(tmp_path, capsys):
    results, png = run_experiment("localize-dynamic", tmp_path, capsys, "--ticks", "6")
    check_png(png)
    fig = figures.FIGURES["localize-dynamic"](results)
    close(ours(fig.axes[0]), [100.0 * bool(v) for v in by_set(results, "localized", (1, 2, 3))])
    close(theirs(fig.axes[0]), [100.0, 80.0, 30.0])
    same_rendering(png, fig, tmp_path)


def test_figure_7_4_has_error_in_cm_and_probabilities_on_their_own_axes(tmp_path, capsys):
    results, png = run_experiment("figure-7-4", tmp_path, capsys, "--ticks", "40")
    check_png(png)
    fig = figures.FIGURES["figure-7-4"](results)
    error_ax, probability_ax = fig.axes[:2]
    s = results[0]["series"]
    assert error_ax.get_ylabel() == "real error [cm]" and probability_ax.get_ylabel() == "particle probability"
    (error_line,) = [line for line in error_ax.lines if line.get_label() == "real error"]
    close(error_line.get_xdata(), s["tick"])
    close(error_line.get_ydata(), [100 * e for e in s["error_m"]])
    lines = {line.get_label(): line for line in probability_ax.lines}
    close(lines["max probability"].get_ydata(), s["p_max"])
    close(lines["min probability"].get_ydata(), s["p_min"])
    assert lines["thesis localized (cycle 346)"].get_xdata()[0] == 346
    same_rendering(png, fig, tmp_path)
    assert png.with_suffix(".rrd").stat().st_size > 0


def test_an_experiment_without_a_figure_says_so_before_running(tmp_path, monkeypatch, capsys):
    monkeypatch.delitem(figures.FIGURES, "relocalize")
    with pytest.raises(SystemExit):
        experiment_main(["relocalize", "--png", str(tmp_path / "x.png")])
    assert "has no figure" in capsys.readouterr().err


BENCHES = {
    "r250": (["--words", "20000", "--normals", "20000"],
             lambda r, f: close(ours(f.axes[0]), [r["scalar_words_per_s"], r["api_next_word_per_s"], r["words_per_s"]])),
    "localizer": (["--particles", "20", "40"],
                  lambda r, f: close(f.axes[1].lines[0].get_ydata(), [row["thesis_updates_per_s"] for row in r["rows"]])),
    "world": (["--rays", "500", "--baseline-rays", "10"],
              lambda r, f: (close(ours(f.axes[0]), [r["results"][0][k] for k in
                                                    ("baseline_rays_per_s", "batched_rays_per_s", "embree_only_rays_per_s")]),
                            close(f.axes[2].lines[1].get_ydata(),
                                  list(r["results"][1]["batched_rays_per_s_by_batch"].values())))),
    "recorder": (["--ticks", "30", "--run-ticks", "20", "--repeats", "1", "--particles", "50", "--scenario", "counters"],
                 lambda r, f: close(ours(f.axes[1]), [r["run"]["without_s"], r["run"]["with_s"]])),
    "clock": (["--ticks", "20", "--participants", "1", "4"],
              lambda r, f: (close(ours(f.axes[0]), [r["bare_barrier_ticks_per_s"], r["zenoh_ticks_per_s"],
                                                    r["inproc_ticks_per_s"]]),
                            close(f.axes[1].lines[0].get_ydata(), [r["inproc_ticks_per_s_by_participants"][k]
                                                                   for k in ("1", "4")]))),
}


@pytest.mark.parametrize("name", sorted(BENCHES))
def test_bench_figure(name, tmp_path, capsys):
    args, check_values = BENCHES[name]
    png = tmp_path / f"{name}.png"
    assert importlib.import_module(f"bench.{name}").main([*args, "--json", "--png", str(png)]) == 0
    out = capsys.readouterr().out
    result = json.loads(out if name == "localizer" else out.strip().splitlines()[-1])
    check_png(png)
    fig = bench.figures.FIGURES[name](result)
    check_values(result, fig)
    same_rendering(png, fig, tmp_path)


@pytest.mark.parametrize("name, args", [("plan-static", ["--limit", "3"]),
                                        ("topology-gain", ["--limit", "2", "--scenario", "trinity", "pipca",
                                                           "--cell-m", "0.1"])])
def test_planning_experiment_figures_draw_their_json(name, args, tmp_path, capsys):
    png = tmp_path / f"{name}.png"
    assert experiment_main([name, *args, "--json", "--png", str(png)]) == 0
    results = json.loads(capsys.readouterr().out)
    check_png(png)
    fig = figures.FIGURES[name](results)
    bars = [p.get_height() for p in fig.axes[0].patches]
    if name == "plan-static":
        assert np.allclose(bars[:3], [r["length_m"] * 100 for r in results[0]["rows"]])
    else:
        assert np.allclose(bars, [r["astar"]["gain_cells_pct"] for r in results[0]["rows"]])


def test_navigation_figures_draw_their_json(tmp_path):
    """From JSON shaped as `simrob experiment navigate-* --json` prints it (the runs themselves are the
    navigation tests' business): the bars are the results' numbers."""
    static = [{"goal": [0.2, 0.2], "seed": s, "reached": True, "plan_length_m": 1.8 + 0.1 * s, "mean_error_m": 0.01 * s}
              for s in (1, 2)] + [{"goal": [0.3, 2.2], "seed": 1, "reached": False, "plan_length_m": None,
                                   "mean_error_m": None}]
    check_png(figures.write("navigate-static", static, tmp_path / "static.png"))
    fig = figures.FIGURES["navigate-static"](static)
    assert fig.axes[0].patches[0].get_height() == pytest.approx(195.0)          # the mean of 190 and 200 cm
    assert "2/3" in fig.axes[1].get_title()
    tour = [{"world": "trinity_movers", "seed": s, "goals_reached": 6 - s, "collisions": s - 1, "mean_error_m": 0.008}
            for s in (1, 2)]
    check_png(figures.write("navigate-moving", tour, tmp_path / "moving.png"))
    heights = [p.get_height() for p in figures.FIGURES["navigate-moving"](tour).axes[0].patches]
    assert heights == [5, 4, 0, 1]


def test_navigate_global_figure_draws_its_json(tmp_path):
    """Shaped as `simrob experiment navigate-global --json` prints it: the bars and points are its numbers."""
    goals = [{"goal_index": i, "tick": 500 + 300 * i, "true_distance_m": 0.01 * (i + 1), "error_m": 0.01}
             for i in range(3)]
    runs = [{"job": {"seed": 1, "kidnap_tick": None}, "cycles_to_localize": 420, "goals_reached": 3, "goals": goals,
             "collisions": 0, "relocalizations": 0},
            {"job": {"seed": 1, "kidnap_tick": 900}, "cycles_to_localize": 420, "goals_reached": 2,
             "goals": goals[:2], "collisions": 1, "relocalizations": 1, "kidnap": {"tick": 900}}]
    check_png(figures.write("navigate-global", runs, tmp_path / "global.png"))
    fig = figures.FIGURES["navigate-global"](runs)
    assert [p.get_height() for p in fig.axes[0].patches] == [3, 2, 0, 1]
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["1", "1k"]
    assert fig.axes[1].lines[0].get_ydata().tolist() == pytest.approx([1.0, 2.0, 3.0])


def test_map_update_figure_draws_its_json(tmp_path):
    """Shaped as `simrob experiment map-update --json` prints it: per object its Hausdorff distance and
    farthest vertex in cm, its IoU in %; per removed wall the share still in the map."""
    runs = [{"job": {"world": "trinity_furniture", "seed": 1},
             "objects": [{"name": "table", "inserted": "mmaa_0", "distance_m": 0.025, "hausdorff_m": 0.04,
                          "iou": 0.55, "on_object": 0.6},
                         {"name": "sofa", "inserted": None}], "stray": ["mmaa_3"], "movers_inserted": {},
             "removed_walls": []},
            {"job": {"world": "trinity_dynamic1", "seed": 1}, "objects": [], "stray": [], "movers_inserted": {},
             "removed_walls": [{"id": "wall_4", "length_m": 0.92, "held_m": 0.23}]}]
    check_png(figures.write("map-update", runs, tmp_path / "map.png"))
    fig = figures.FIGURES["map-update"](runs)
    heights = [p.get_height() for p in fig.axes[0].patches]
    assert heights[0] == pytest.approx(4.0) and math.isnan(heights[1])              # Hausdorff
    assert heights[2] == pytest.approx(2.5) and math.isnan(heights[3])              # farthest vertex
    assert "stray polygons: 1" in fig.axes[0].get_title() and "not inserted: 1" in fig.axes[0].get_title()
    assert fig.axes[1].patches[0].get_height() == pytest.approx(55.0)
    assert [p.get_height() for p in fig.axes[2].patches] == [pytest.approx(25.0)]
