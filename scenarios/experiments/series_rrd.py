"""A per-cycle series of an experiment (Fig. 7.4) saved as a Rerun recording, to scrub through beside the PNG."""
from __future__ import annotations

from pathlib import Path


def rerun_series(series: dict, path: Path, run_id: str) -> Path:
    """series: lists tick, error_m, p_max, p_min -> an .rrd with plots/error_cm, plots/p_max, plots/p_min on
    the `cycle` timeline (no wall-clock timeline)."""
    import rerun as rr
    rec = rr.RecordingStream("simrob-experiments", recording_id=run_id, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec.save(path)
    for k, tick in enumerate(series["tick"]):
        rec.set_time("cycle", sequence=int(tick))
        rec.log("plots/error_cm", rr.Scalars(100 * float(series["error_m"][k])))
        rec.log("plots/p_max", rr.Scalars(float(series["p_max"][k])))
        rec.log("plots/p_min", rr.Scalars(float(series["p_min"][k])))
    rec.flush()
    return path
