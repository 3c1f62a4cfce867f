"""Crash safety: a SIGKILLed recorder, a file cut at any byte, and restarted segments read as one run.

    ticks 0..N-1 --flush--> run.mcap  ~~SIGKILL~~  RunReader: ticks 0..N-1, warning "without its footer"
    run.mcap (0..k) + run.001.mcap (k+1..) --RunReader--> one recording, same chain as an uncut run
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from recorder import synthetic
from recorder.errors import RecordingError, RecordingWarning
from recorder.layout import TICKS_PER_CHUNK, pending_path
from recorder.reader import RunReader
from recorder.writer import RunWriter

ROOT = Path(__file__).resolve().parents[1]
CHILD = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from recorder import synthetic
    from recorder.writer import RunWriter
    folder, flushed, keep_going = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == "1"
    scenario = synthetic.write_scenario(folder / "scenario")
    writer = RunWriter(folder / "run" / "run.mcap", scenario, "crash", ["world", "localizer"])
    for item in synthetic.ticks(100000, particles=50):
        writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        writer.flush()
        if item.tick == flushed - 1:
            print("flushed", flush=True)
            if not keep_going:
                time.sleep(60)
""")


def kill_writer(folder: Path, flushed: int, keep_going: bool) -> None:
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(folder), str(flushed), "1" if keep_going else "0"],
                             cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "flushed"
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()


def assert_prefix_of_synthetic(reader: RunReader, particles: int = 50) -> int:
    got = list(reader.ticks())
    expected = synthetic.ticks(len(got), particles=particles)
    for record, item in zip(got, expected):
        assert (record.tick, record.writes, record.fingerprint) == (item.tick, item.writes, item.fingerprint)
    return len(got)


def test_killed_while_waiting_keeps_every_flushed_tick(tmp_path):
    """47 flushed ticks: two chunks of 20 in run.mcap, the last 7 in run.mcap.pending; the reader gives all."""
    kill_writer(tmp_path, flushed=2 * TICKS_PER_CHUNK + 7, keep_going=False)
    assert pending_path(tmp_path / "run" / "run.mcap").is_file()
    with pytest.warns(RecordingWarning, match="without its footer.*read from run.mcap.pending"):
        reader = RunReader(tmp_path / "run")
    assert assert_prefix_of_synthetic(reader) == 2 * TICKS_PER_CHUNK + 7
    assert reader.last_tick == 2 * TICKS_PER_CHUNK + 6 and not reader.complete and reader.summary is None


def test_a_pending_file_repeating_the_last_chunk_counts_once(tmp_path, closed_run):
    """Killed between writing a chunk and removing the pending file: its ticks are in both, read once."""
    _, data = closed_run
    scenario = synthetic.write_scenario(tmp_path / "scenario")
    writer = RunWriter(tmp_path / "pending" / "run.mcap", scenario, "cut", ["world", "localizer"])
    for item in synthetic.ticks(TICKS_PER_CHUNK - 1, particles=50):
        writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        writer.flush()
    folder = tmp_path / "both"
    folder.mkdir()
    (folder / "run.mcap.pending").write_bytes(pending_path(tmp_path / "pending" / "run.mcap").read_bytes())
    (folder / "run.mcap").write_bytes(data[:-3])               # every chunk of the closed run, no footer
    reader = RunReader(folder, quiet=True)
    assert assert_prefix_of_synthetic(reader) == 25 and reader.last_tick == 24


def test_killed_while_writing_keeps_a_consistent_prefix(tmp_path):
    kill_writer(tmp_path, flushed=200, keep_going=True)
    reader = RunReader(tmp_path / "run", quiet=True)
    count = assert_prefix_of_synthetic(reader)
    assert count >= 200 and reader.last_tick == count - 1
    written = list(synthetic.ticks(count + 1, particles=50))   # what the writer made, one tick past the cut
    assert reader.fingerprint == written[count - 1].fingerprint != written[count].fingerprint


@pytest.fixture
def closed_run(tmp_path):
    scenario = synthetic.write_scenario(tmp_path / "scenario")
    writer = RunWriter(tmp_path / "full" / "run.mcap", scenario, "cut", ["world", "localizer"])
    for item in synthetic.ticks(25, particles=50):
        writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        writer.flush()
    writer.close({"ticks": 25})
    return scenario, (tmp_path / "full" / "run.mcap").read_bytes()


def test_a_file_cut_anywhere_reads_to_its_last_complete_chunk(tmp_path, closed_run):
    _, data = closed_run
    offsets = sorted(int(x) for x in np.random.default_rng(5).integers(2000, len(data), 40)) + [len(data) - 3]
    counts = []
    for number, offset in enumerate(offsets):
        folder = tmp_path / f"cut{number}"
        folder.mkdir()
        (folder / "run.mcap").write_bytes(data[:offset])
        reader = RunReader(folder, quiet=True)
        counts.append(assert_prefix_of_synthetic(reader))
        assert any("cut off" in w or "without its footer" in w for w in reader.warnings)
    assert counts == sorted(counts) and counts[0] < counts[-1]
    assert counts[-1] >= 24


def test_a_file_cut_before_its_metadata_is_an_error(tmp_path, closed_run):
    _, data = closed_run
    for offset in (0, 5, 40):
        (tmp_path / "run.mcap").write_bytes(data[:offset])
        with pytest.raises(RecordingError, match="run.mcap"):
            RunReader(tmp_path / "run.mcap", quiet=True)


def test_a_later_segment_cut_before_its_metadata_is_left_out(tmp_path, closed_run):
    _, data = closed_run
    (tmp_path / "run.mcap").write_bytes(data)
    for offset in (0, 5, 40):
        (tmp_path / "run.001.mcap").write_bytes(data[:offset])
        with pytest.warns(RecordingWarning, match="run.001.mcap.*left out"):
            reader = RunReader(tmp_path)
        assert reader.last_tick == 24 and assert_prefix_of_synthetic(reader) == 25


def test_a_new_segment_is_readable_before_its_first_tick(tmp_path, closed_run):
    scenario, _ = closed_run
    RunWriter(tmp_path / "run.mcap", scenario, "cut", ["world"])  # never flushed, never closed
    reader = RunReader(tmp_path, quiet=True)
    assert reader.last_tick is None and reader.metadata["run_id"] == "cut" and "scenario.toml" in reader.attachments


def test_a_resumed_recorder_continues_in_a_new_segment(tmp_path, closed_run):
    scenario, data = closed_run
    items = list(synthetic.ticks(25, particles=50))
    first = RunWriter(tmp_path / "run" / "run.mcap", scenario, "cut", ["world", "localizer"])
    for item in items[:10]:
        first.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        first.flush()
    del first  # the recorder dies: segment 0 is never closed
    second = RunWriter.resume(tmp_path / "run", scenario, "cut", ["world", "localizer"])
    assert second.path.name == "run.001.mcap" and second.last_tick == 9
    for item in items[8:]:  # the restarted runtime re-sends ticks 8 and 9 from an older checkpoint
        second.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        second.flush()
    assert second.last_tick == 24
    second.close({"ticks": 25})
    with pytest.warns(RecordingWarning, match="run.mcap"):
        reader = RunReader(tmp_path / "run" / "run.mcap")
    assert len(reader.segments) == 2 and reader.complete
    assert assert_prefix_of_synthetic(reader) == 25
    assert reader.fingerprint == RunReader(tmp_path / "full").fingerprint
    assert reader.channels()["clock/grant"] == 25


def test_a_tick_recorded_in_two_segments_counts_once_and_must_agree(tmp_path, closed_run):
    scenario, _ = closed_run
    items = list(synthetic.ticks(12, particles=50))
    run = tmp_path / "run"
    first = RunWriter(run / "run.mcap", scenario, "cut", ["world"])
    for item in items[:8]:
        first.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
    first.flush()
    second = RunWriter(run / "run.001.mcap", scenario, "cut", ["world"], segment=1, resumed_after_tick=5)
    for item in items[6:]:
        second.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
    second.close({})
    reader = RunReader(run, quiet=True)
    assert [t.tick for t in reader.ticks()] == list(range(12))
    assert reader.channels()["world/truth"] == 12
    third = RunWriter(run / "run.002.mcap", scenario, "cut", ["world"], segment=2, resumed_after_tick=10)
    third.write_tick(11, items[11].sim_ns, items[11].grant, items[11].writes, bytes(32))
    third.close({})
    with pytest.raises(RecordingError, match="another fingerprint"):
        RunReader(run, quiet=True)


def test_foreign_and_corrupt_files_are_errors(tmp_path, closed_run):
    from mcap.writer import Writer

    text = tmp_path / "notes.mcap"
    text.write_text("just some text, long enough to pass the magic check")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        RunReader(text)
    for profile, match in (("ros2", "profile 'ros2'"), ("simrob", "without simrob run metadata")):
        foreign = tmp_path / f"{profile}.mcap"
        with open(foreign, "wb") as handle:
            writer = Writer(handle)
            writer.start(profile=profile, library="other")
            writer.finish()
        with pytest.raises(RecordingError, match=match):
            RunReader(foreign)
    _, data = closed_run
    middle = bytearray(data)
    middle[len(data) // 2] ^= 0xFF
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "run.mcap").write_bytes(bytes(middle))
    with pytest.raises(RecordingError, match="corrupt|CRC|malformed"):
        RunReader(tmp_path / "bad", quiet=True)
    with pytest.raises(RecordingError, match="no such file"):
        RunReader(tmp_path / "missing")
    with pytest.raises(RecordingError, match="holds no run.mcap"):
        RunReader(tmp_path / "scenario")


def test_a_segment_of_another_run_is_refused(tmp_path, closed_run):
    scenario, data = closed_run
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.mcap").write_bytes(data)
    other = RunWriter(run / "run.001.mcap", scenario, "other-run", ["world"], segment=1)
    other.close({})
    with pytest.raises(RecordingError, match="belongs to run 'other-run'"):
        RunReader(run)


def test_a_recorder_process_killed_mid_run_over_zenoh_leaves_every_tick(tmp_path):
    """counters over a local Zenoh router; the recorder process is SIGKILLed when tick 80 closes and
    started again: the run pauses, the new recorder continues in run.001.mcap, nothing is missing."""
    from bus import launcher
    from bus.conductor import RECORDER
    from bus.inproc import run_scenario
    from bus.process import run_conductor
    from recorder.replay import replay
    from scenarios.loader import load_scenario

    scenario = load_scenario("counters")
    stack = launcher.LocalStack(scenario, tmp_path, "counters-crash", True)
    killed = []

    def on_tick(tick, _grant):
        if tick == 80 and not killed:
            process = stack.processes[RECORDER]
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
            killed.append(tick)
            stack.start_role(RECORDER)

    try:
        stack.start_router()
        stack.start_roles()
        summary = run_conductor(scenario, stack.endpoint, "counters-crash", stack.secrets, True, 60.0,
                                on_tick=on_tick)
    finally:
        stack.stop()
    assert killed == [80] and summary.error is None
    with pytest.warns(RecordingWarning, match="run.mcap: ends at byte"):
        reader = RunReader(tmp_path)
    assert [p.name for p in reader.segments] == ["run.mcap", "run.001.mcap"] and reader.complete
    assert [t.tick for t in reader.ticks()] == list(range(scenario.ticks))
    expected = run_scenario(scenario).fingerprint
    assert reader.fingerprint.hex() == summary.fingerprint == expected
    assert replay(tmp_path, live=["gamma"]).equal
