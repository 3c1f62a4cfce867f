"""`simrob report RUN`: a one-page HTML of a recorded run, checked in a real browser (headless Chromium).

    synthetic ticks --RunWriter--> run.mcap --simrob report--> report/report.html + map.png + series.png
    report.html --chromium --headless --screenshot--> PNG of the page: the right size, drawn, both trails visible
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from recorder import rerun_style as style
from recorder import synthetic
from recorder.reader import RunReader
from recorder.writer import RunWriter
from scenarios.cli import build_parser
from scenarios.loader import SCENARIOS_DIR, load_scenario

WIDTH, HEIGHT = 1000, 1800
TOML = """\
[run]
name = "report"
seed = 5
dt_s = 0.05
ticks = 40

[roles.world]
impl = "bus.participant:Participant"

[roles.localizer]
impl = "bus.participant:Participant"

[maps]
plan = "plan.dxf"
"""


def chromium() -> str:
    """The browser, or a skip (a failure in CI, where .ci/run installs it)."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is missing (Debian package `chromium`; .ci/run installs it)")
        pytest.skip("chromium is not installed")
    return found


def estimate_localized(tick: int) -> dict:
    angle = 0.01 * tick
    return {"localizer/estimate": {"x_m": 1.2 + 0.5 * np.cos(angle) + 0.03, "y_m": 1.2 + 0.5 * np.sin(angle),
                                   "theta_rad": angle, "probability": 0.9, "dispersion_m": 0.02, "grouped": 0.9,
                                   "localized": tick >= 10, "cycles_localized": max(0, tick - 9)},
            "world/truth": {"pose": [1.2 + 0.5 * np.cos(angle), 1.2 + 0.5 * np.sin(angle), angle]},
            "world/collisions": {"count": int(tick >= 20), "events": [{"tick": 20, "object": "box1"}] if tick == 20 else []}}


def report(run: Path) -> int:
    """`simrob report RUN` through the command line's parser."""
    args = build_parser().parse_args(["report", str(run)])
    return args.func(args)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("report")
    shutil.copy(SCENARIOS_DIR / "trinity" / "plan.dxf", folder / "plan.dxf")
    (folder / "scenario.toml").write_text(TOML, encoding="utf-8")
    scenario = load_scenario(folder / "scenario.toml")
    writer = RunWriter(folder / "run" / "run.mcap", scenario, "report-s5", list(scenario.role_names))
    for item in synthetic.ticks(40, particles=20, rays=4, extra=estimate_localized):
        writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        writer.flush()
    writer.write_event("fault", 30, 1_500_000_000, {"role": "localizer", "problem": "restarted"})
    writer.close({"ticks": 40})
    return folder / "run"


def test_the_report_names_the_run_and_lists_its_events(run_dir, capsys):
    assert report(run_dir) == 0
    page = (run_dir / "report" / "report.html").read_text()
    fingerprint = RunReader(run_dir, quiet=True).fingerprint_at(39).hex()
    assert "report-s5" in page and "<td>5</td>" in page and fingerprint in page
    assert "tick 10" in page                                        # localized at
    for text in ("localized", "collision with box1", "restarted"):
        assert text in page
    assert page.index("collision with box1") < page.index("restarted")         # in tick order (20, then 30)
    for name in ("map.png", "series.png"):
        assert Image.open(run_dir / "report" / name).size[0] > 1000


def test_a_folder_without_a_recording_is_bad_input(tmp_path, capsys):
    assert report(tmp_path / "nothing") == 2
    assert "no such file or folder" in capsys.readouterr().err


def test_the_report_renders_in_a_browser(run_dir, tmp_path):
    browser = chromium()
    html = run_dir / "report" / "report.html"
    if not html.exists():
        assert report(run_dir) == 0
    shot = tmp_path / "page.png"
    subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    f"--window-size={WIDTH},{HEIGHT}", f"--screenshot={shot}", html.as_uri()],
                   capture_output=True, timeout=120, check=True)
    image = Image.open(shot).convert("RGB")
    assert image.size == (WIDTH, HEIGHT)
    pixels = np.asarray(image, dtype=np.int32).reshape(-1, 3)
    assert (pixels < 200).any(axis=1).mean() > 0.02                 # text, walls and plots drawn
    for colour in (style.TRUTH, style.ESTIMATE):                    # both trails: the images were loaded
        assert (np.abs(pixels - colour).sum(axis=1) < 40).sum() > 50, colour
