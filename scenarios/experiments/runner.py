"""One experiment run: a shipped scenario with a localizer role added, run in-process; per-cycle series
and the run's metrics. The real error uses world/truth, which only the experiment (never the localizer) reads."""
from __future__ import annotations

import math
from dataclasses import replace
from types import MappingProxyType
from typing import Any

import numpy as np

from bus.inproc import run_scenario
from scenarios.loader import DIRECTOR_IMPL, load_scenario
from scenarios.model import Event, RoleSpec

IMPLS = {"thesis": "localizer.participant:Localizer", "amcl": "localizer.participant:AmclLocalizer"}
RELOCALIZED_ERROR_M = 0.05
LOST_ERROR_M = 0.10


def build(job: dict) -> Any:
    """job {scenario, seed, ticks?, impl, params, events?: [(tick, action, fields)]} -> a Scenario; the localizer
    decides 'localized' by the thesis's rule unless params set localized_rule."""
    from localizer.participant import Localizer
    sc = load_scenario(job["scenario"]).with_overrides(seed=job["seed"], ticks=job.get("ticks"))
    params = dict(job["params"])
    params.setdefault("localized_rule", "thesis")           # what the thesis's tables measured
    params.setdefault("particles_period", 1)                # the per-cycle series read every particle set
    params.setdefault("wall_thickness_m", float(sc.section("world").get("wall_thickness_m", 0.0)))
    spec = RoleSpec("localizer", IMPLS[job["impl"]], MappingProxyType(params))
    roles = tuple(r for r in sc.roles if r.name != "localizer") + (spec,)
    extra = tuple(Event(t, a, MappingProxyType(f)) for t, a, f in job.get("events", ()))
    if extra and "director" not in sc.role_names:           # what the loader does for [[events]]
        roles += (RoleSpec("director", DIRECTOR_IMPL),)
    sc = replace(sc, roles=roles, events=tuple(sorted(sc.events + extra, key=lambda e: e.tick)))
    Localizer.check(sc, spec)
    return sc


def run_job(job: dict) -> dict:
    """Run one job; returns {job, metrics, series?} (series: per-cycle arrays as lists)."""
    sc = build(job)
    rows: list[tuple] = []
    truth_prev: list[Any] = [None]

    def observer(tick: int, writes: dict) -> None:
        est = writes.get("localizer/estimate")
        truth = truth_prev[0]
        if est is not None and truth is not None:
            parts = writes.get("localizer/particles")
            prob = parts[:, 3] if parts is not None and len(parts) else np.zeros(1)
            flt = writes.get("localizer/filtered")
            n_filtered = int(len(flt["sensors"])) if flt is not None else 0
            rows.append((tick, math.hypot(est["x_m"] - truth[0], est["y_m"] - truth[1]), est["probability"],
                         est["dispersion_m"], est["grouped"], float(est["localized"]), n_filtered,
                         float(prob.max()), float(prob.min())))
        if "world/truth" in writes:
            truth_prev[0] = writes["world/truth"]["pose"]

    run_scenario(sc, observer)
    a = np.array(rows, dtype=np.float64).reshape(-1, 9)
    out = {"job": job, "metrics": metrics(a, job)}
    if job.get("series"):
        out["series"] = {k: a[:, i].tolist() for i, k in enumerate(
            ("tick", "error_m", "probability", "dispersion_m", "grouped", "localized", "filtered", "p_max", "p_min"))}
    return out


def metrics(a: np.ndarray, job: dict) -> dict:
    """Per-run numbers of the thesis's tables from the per-cycle rows."""
    err, prob, disp, grouped, loc, filtered = a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5] > 0, a[:, 6]
    cycles = int(a.shape[0])
    first = int(np.argmax(loc)) if loc.any() else None
    correct = loc & (err < RELOCALIZED_ERROR_M)
    first_correct = int(np.argmax(correct)) if correct.any() else None
    m: dict[str, Any] = {"cycles": cycles, "localized": first is not None, "cycles_to_localize": first,
                         "cycles_to_correct": first_correct, "cycles_localized": int(loc.sum()),
                         "error_all_mean_cm": float(err.mean() * 100), "error_all_max_cm": float(err.max() * 100)}
    if first is not None:
        after = slice(first, None)
        m.update(error_mean_cm=float(err[after].mean() * 100), error_std_cm=float(err[after].std() * 100),
                 error_max_cm=float(err[after].max() * 100), probability=float(prob[after].mean()),
                 dispersion_cm=float(disp[after].mean() * 100), grouped=float(grouped[after].mean()))
        # a relocalization: the best probability falls under the re-draw threshold after localizing
        low = prob[first:] < job["params"].get("relocalize_below", 0.77)
        m["relocalizations"] = int(np.count_nonzero(low[1:] & ~low[:-1]))
        wrong = err[first:] > LOST_ERROR_M
        m["lost"] = int(np.count_nonzero(wrong[1:] & ~wrong[:-1]))
    with_filter = filtered[filtered > 0]
    m["filtered_mean"] = float(with_filter.mean()) if with_filter.size else 0.0
    m["filtered_max"] = int(filtered.max()) if filtered.size else 0
    return m
