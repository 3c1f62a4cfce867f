"""Figures of the benchmarks, drawn with matplotlib at A4 width from the JSON each bench prints.

`FIGURES[name](result) -> Figure` per `simrob bench` name; `write(name, result, path)` saves the PNG
(`simrob bench NAME --png PATH`). Every number drawn is a field of `result`; speeds are shown against the
baseline measured in the same run (the ratio over each bar), since absolute numbers vary with the machine.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from matplotlib.figure import Figure
from matplotlib.ticker import NullLocator

from scenarios import plotting

FIGURES: dict[str, Callable[[dict], Figure]] = {}


def figure_of(name: str):
    def register(fn: Callable[[dict], Figure]) -> Callable[[dict], Figure]:
        FIGURES[name] = fn
        return fn
    return register


def write(name: str, result: dict, path: str | Path) -> Path:
    """Draw bench `name`'s figure from its JSON result and save it as PNG at `path`."""
    return plotting.save(FIGURES[name](result), path)


@figure_of("clock")
def clock(result: dict) -> Figure:
    growth = result.get("inproc_ticks_per_s_by_participants") or {}
    sweep = result.get("sweep") or []
    fig, axes = plotting.figure(1, 1 + bool(growth) + bool(sweep), height_in=2.6)
    plotting.ratio_bars(axes[0], ["bare Zenoh\nbarrier", "framework\nover Zenoh", "framework\nin-process"],
                        [result["bare_barrier_ticks_per_s"], result["zenoh_ticks_per_s"], result["inproc_ticks_per_s"]],
                        "ticks per second")
    axes[0].set_title(f"{result['participants']} participants (ratio to the bare barrier)")
    if growth:
        n = [int(k) for k in growth]
        axes[1].plot(n, list(growth.values()), "o-", color=plotting.OURS, label="framework in-process")
        axes[1].set_xscale("log")
        axes[1].set_yscale("log")
        axes[1].set_xticks(n, [str(v) for v in n])
        axes[1].xaxis.set_minor_locator(NullLocator())
        axes[1].set_xlabel("participants")
        axes[1].set_ylabel("ticks per second")
        axes[1].set_title("cost as the participants grow")
    if sweep:
        ax = axes[-1]
        n = [row["participants"] for row in sweep]
        ax.plot(n, [row["bare_barrier_ticks_per_s"] for row in sweep], "o--", color=plotting.THESIS,
                label="bare Zenoh barrier")
        ax.plot(n, [row["zenoh_ticks_per_s"] for row in sweep], "o-", color=plotting.OURS, label="lockstep over Zenoh")
        ax.set_xscale("log", base=2)
        ax.set_xticks(n, [str(v) for v in n])
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_ylim(bottom=0)
        ax.set_xlabel("participants")
        ax.set_ylabel("ticks per second")
        ax.set_title("over Zenoh, beside a bare barrier")
        ax.legend(fontsize=7)
    fig.suptitle(f"Lockstep clock, participants doing no work, {result['ticks']} ticks", fontsize=9.5)
    return fig


@figure_of("world")
def world(result: dict) -> Figure:
    rows = result["results"]
    fig, axes = plotting.figure(1, len(rows) + 1, height_in=2.7)
    for ax, r in zip(axes, rows):
        plotting.ratio_bars(ax, ["pure-\nPython", "batched\n(ours)", "Embree\nalone"],
                            [r["baseline_rays_per_s"], r["batched_rays_per_s"], r["embree_only_rays_per_s"]],
                            "rays per second", log=True)
        ax.set_title(f"{r['world']}: {r['triangles']} triangles")
    growth = axes[-1]
    for r, marker, color in zip(rows, "os^v", (plotting.OURS, plotting.THIRD, "#2a9d4a", "#666666")):
        batches = r.get("batched_rays_per_s_by_batch") or {}
        growth.plot([int(k) for k in batches], list(batches.values()), marker + "-", color=color, label=r["world"])
    growth.set_xscale("log")
    growth.set_yscale("log")
    growth.set_xlabel("rays per call")
    growth.set_ylabel("rays per second")
    growth.set_title("as the batch grows")
    growth.legend(loc="lower right")
    fig.suptitle("Range-sensor ray casting (ratio to the pure-Python ray_triangle caster)", fontsize=9.5)
    return fig


@figure_of("localizer")
def localizer(result: dict) -> Figure:
    rows = result["rows"]
    n = [r["particles"] for r in rows]
    fig, (a, b) = plotting.figure(1, 2, height_in=2.7)
    a.plot(n, [r["table_beams_per_s"] for r in rows], "o-", color=plotting.OURS, label="range table")
    a.plot(n, [r["exact_beams_per_s"] for r in rows], "s--", color=plotting.THESIS, label="exact ray cast")
    a.set_ylabel("simulated beams per second")
    a.set_title("beams/s (table / exact: " + ", ".join(f"{r['speedup']:.0f}x" for r in rows) + ")")
    for key, style, color, label in (("thesis_updates_per_s", "o-", plotting.OURS, "thesis MCL, table"),
                                     ("thesis_exact_updates_per_s", "s--", plotting.THESIS, "thesis MCL, exact"),
                                     ("amcl_updates_per_s", "^-", plotting.THIRD, "AMCL, table")):
        b.plot(n, [r[key] for r in rows], style, color=color, label=label)
    b.set_ylabel("filter updates per second")
    b.set_title("cost as the particles grow")
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(n, [str(v) for v in n], minor=False)
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xlabel("particles")
        ax.legend()
    fig.suptitle(f"Localizer on the {result['map']} plan ({result['segments']} segments, "
                 f"{result['rays_per_particle']} beams per particle)", fontsize=9.5)
    return fig


@figure_of("recorder")
def recorder(result: dict) -> Figure:
    w, r = result["writer"], result.get("run", {})
    fig, (a, b) = plotting.figure(1, 2, height_in=2.5)
    plotting.ratio_bars(a, ["flush every\n100 ticks", "flush every\ntick"],
                        [w["ticks_per_s"] * w["flush_per_tick_vs_every_100"], w["ticks_per_s"]], "ticks written per second")
    a.set_title(f"MCAP writer: {w['messages_per_s']:.0f} messages/s, {w['mb_per_s']:.1f} MB/s")
    if "without_s" in r:
        plotting.ratio_bars(b, ["run without\nrecorder", "run with\nrecorder"], [r["without_s"], r["with_s"]],
                            "CPU seconds")
        b.set_title(f"{r['scenario']}, {r['ticks']} ticks: slow-down x{r['slowdown']:.3f}")
    else:
        b.set_axis_off()
        b.text(0.5, 0.5, f"run slow-down not measured:\n{r.get('error', '?')}", ha="center", va="center", wrap=True)
    return fig


@figure_of("r250")
def r250(result: dict) -> Figure:
    fig, (a, b) = plotting.figure(1, 2, height_in=2.6)
    plotting.ratio_bars(a, ["scalar ring", "R250.next_word", "vectorised"],
                        [result["scalar_words_per_s"], result["api_next_word_per_s"], result["words_per_s"]],
                        "words per second", log=True)
    a.set_title("uniform words")
    plotting.ratio_bars(b, ["scalar polar", "R250.normal", "vectorised"],
                        [result["scalar_normals_per_s"], result["api_normal_per_s"], result["normals_per_s"]],
                        "normals per second", log=True)
    b.set_title("Gaussian normals")
    fig.suptitle("R250 generator (ratio to the scalar baseline)", fontsize=9.5)
    return fig
