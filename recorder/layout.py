"""Constants of the recording format and the file names of a run's segments."""
from __future__ import annotations

import re
from pathlib import Path

FORMAT = "simrob-recording/1"
PROFILE = "simrob"
LIBRARY = "simrob-recorder/1"
ENCODING = "msgpack"
RUN_METADATA = "simrob.run"
SEGMENT_METADATA = "simrob.segment"
SUMMARY_METADATA = "simrob.summary"
GRANT_TOPIC = "clock/grant"
FINGERPRINT_TOPIC = "clock/fingerprint"
EVENT_TOPICS = {"swap": "events/swap", "fault": "events/fault", "operator": "events/operator"}
FIXED_TOPICS = (GRANT_TOPIC, FINGERPRINT_TOPIC, *EVENT_TOPICS.values())
SIDECAR = "run.json"
TICKS_PER_CHUNK = 20                        # ticks per chunk of a segment (the last chunk may hold fewer)
PENDING_SUFFIX = ".pending"                 # run.mcap.pending: flushed ticks not yet in a chunk of run.mcap
_SEGMENT = re.compile(r"^run(?:\.(\d{3,}))?\.mcap$")


def segment_path(run_dir: Path, index: int) -> Path:
    """Segment 0 is `run.mcap`, segment n is `run.00n.mcap`."""
    return run_dir / ("run.mcap" if index == 0 else f"run.{index:03d}.mcap")


def pending_path(segment: Path) -> Path:
    """The pending file of a segment: its flushed ticks that are not yet in one of its chunks."""
    return segment.with_name(segment.name + PENDING_SUFFIX)


def segment_index(path: Path) -> int | None:
    """The segment number of a file named like a segment, None for any other name."""
    match = _SEGMENT.match(path.name)
    if match is None:
        return None
    return int(match.group(1)) if match.group(1) else 0


def segment_paths(run_dir: Path) -> list[Path]:
    """The run's segment files in order (run.mcap, run.001.mcap, ...)."""
    found = [(segment_index(p), p) for p in run_dir.glob("run*.mcap")]
    return [p for i, p in sorted((i, p) for i, p in found if i is not None)]
