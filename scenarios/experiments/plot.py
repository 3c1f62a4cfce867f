"""A PNG like the thesis's Fig. 7.4 (real error normalised to [0, 1], max and min particle probability per
cycle), drawn with pillow."""
from __future__ import annotations

from pathlib import Path

from PIL import Image, ImageDraw

WIDTH, HEIGHT, MARGIN = 900, 420, 50
COLOURS = {"error": (200, 30, 30), "p_max": (30, 90, 200), "p_min": (30, 160, 60)}


def figure_7_4(series: dict, error_scale_m: float, path: Path, title: str) -> Path:
    """series: lists tick, error_m, p_max, p_min; the error is divided by error_scale_m (the map's diagonal)."""
    img = Image.new("RGB", (WIDTH, HEIGHT), "white")
    d = ImageDraw.Draw(img)
    x0, y0, x1, y1 = MARGIN, MARGIN // 2, WIDTH - MARGIN // 2, HEIGHT - MARGIN
    d.rectangle([x0, y0, x1, y1], outline="black")
    ticks = series["tick"]
    n = max(1, len(ticks) - 1)
    for frac in (0.0, 0.25, 0.5, 0.75, 1.0):
        y = y1 - frac * (y1 - y0)
        d.line([x0, y, x1, y], fill=(225, 225, 225))
        d.text((8, y - 6), f"{frac:.2f}", fill="black")
    for k in range(0, len(ticks), max(1, len(ticks) // 10)):
        x = x0 + k / n * (x1 - x0)
        d.text((x - 8, y1 + 6), str(int(ticks[k])), fill="black")
    curves = {"error": [min(1.0, e / error_scale_m) for e in series["error_m"]],
              "p_max": series["p_max"], "p_min": series["p_min"]}
    for name, values in curves.items():
        pts = [(x0 + k / n * (x1 - x0), y1 - max(0.0, min(1.0, v)) * (y1 - y0)) for k, v in enumerate(values)]
        if len(pts) > 1:
            d.line(pts, fill=COLOURS[name], width=2)
    labels = {"error": "real error (normalised)", "p_max": "prob. max", "p_min": "prob. min"}
    for i, (name, label) in enumerate(labels.items()):
        lx = x0 + 10 + i * 200
        d.line([lx, y0 + 12, lx + 25, y0 + 12], fill=COLOURS[name], width=3)
        d.text((lx + 30, y0 + 6), label, fill="black")
    d.text((x0, 4), title, fill="black")
    d.text(((x0 + x1) // 2 - 20, HEIGHT - 18), "cycle", fill="black")
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
    return path


def rerun_series(series: dict, error_scale_m: float, path: Path, run_id: str) -> Path:
    """The same series as figure_7_4 saved as a Rerun recording (.rrd): metrics/error_normalised,
    metrics/p_max, metrics/p_min on the `cycle` timeline."""
    import rerun as rr
    rec = rr.RecordingStream("simrob-experiments", recording_id=run_id, send_properties=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec.save(path)
    for k, tick in enumerate(series["tick"]):
        rec.set_time("cycle", sequence=int(tick))
        rec.log("metrics/error_normalised", rr.Scalars(min(1.0, series["error_m"][k] / error_scale_m)))
        rec.log("metrics/p_max", rr.Scalars(float(series["p_max"][k])))
        rec.log("metrics/p_min", rr.Scalars(float(series["p_min"][k])))
    rec.flush()
    return path
