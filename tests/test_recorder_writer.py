"""The run writer: equal calls give equal bytes, files pass the mcap library's CRC checks, bad calls fail.

    synthetic ticks --write_tick/flush--> run.mcap (+ run.json sidecar) --mcap reader / RunReader--> same data
"""
from __future__ import annotations

import json
import socket
import struct
import time
import zlib
from io import BytesIO
from pathlib import Path

import pytest
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, Message, MessageIndex

from bus.codec import decode_value
from bus.errors import ScenarioError
from recorder import synthetic
from recorder.layout import TICKS_PER_CHUNK, pending_path
from recorder.reader import RunReader
from recorder.writer import RunWriter
from scenarios.loader import load_scenario


def record(run_dir: Path, scenario, count: int = 30, close: bool = True) -> Path:
    writer = RunWriter(run_dir / "run.mcap", scenario, "run-a", ["world", "localizer"])
    for item in synthetic.ticks(count):
        writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        if item.tick == 3:
            writer.write_event("swap", 3, item.sim_ns, {"role": "localizer", "impl": "x:Y"})
        writer.flush()
    if close:
        writer.close({"ticks": count, "fingerprint": item.fingerprint}, wall={"wall_s": 1.5})
    return run_dir / "run.mcap"


@pytest.fixture
def scenario(tmp_path):
    return synthetic.write_scenario(tmp_path / "scenario")


def test_equal_calls_give_byte_identical_files(tmp_path, scenario):
    first = record(tmp_path / "a", scenario)
    time.sleep(0.01)
    second = record(tmp_path / "b", load_scenario(scenario.path))
    assert first.read_bytes() == second.read_bytes()
    sidecar = json.loads((tmp_path / "a" / "run.json").read_text())["segments"]["run.mcap"]
    assert sidecar["wall_s"] == 1.5 and sidecar["host"] == socket.gethostname()
    assert sidecar["started_utc"][:19].encode() not in first.read_bytes()


def test_chunks_are_zstd_and_smaller_than_their_records(tmp_path, scenario):
    """Compressed chunks at a fixed level: the file is smaller than its uncompressed records, and two
    recordings of the same calls are the same bytes (test above)."""
    path = record(tmp_path / "a", scenario, count=20)
    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert {index.compression for index in summary.chunk_indexes} == {"zstd"}
    packed = sum(index.compressed_size for index in summary.chunk_indexes)
    plain = sum(index.uncompressed_size for index in summary.chunk_indexes)
    assert packed < 0.95 * plain  # synthetic random floats: about 0.85; a Trinity run: about 0.55


def test_a_different_tick_changes_the_bytes(tmp_path, scenario):
    first = record(tmp_path / "a", scenario, count=30)
    second = record(tmp_path / "b", scenario, count=31)
    assert first.read_bytes() != second.read_bytes()


def test_file_passes_mcap_reader_with_crc_validation(tmp_path, scenario):
    path = record(tmp_path / "a", scenario, count=20)
    expected = list(synthetic.ticks(20))
    with open(path, "rb") as handle:
        reader = make_reader(handle, validate_crcs=True)
        assert reader.get_header().profile == "simrob"
        messages = list(reader.iter_messages(log_time_order=False))
        summary = reader.get_summary()
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert summary.statistics.chunk_count == -(-20 // TICKS_PER_CHUNK)  # TICKS_PER_CHUNK ticks per chunk
    assert all(c.message_encoding == "msgpack" for c in summary.channels.values())
    topics = [c.topic for c in summary.channels.values()]
    assert topics[:5] == ["clock/grant", "clock/fingerprint", "events/swap", "events/fault", "events/operator"]
    assert set(topics[5:]) == {"world/truth", "world/ranges", "localizer/estimate", "localizer/particles"}
    assert all(m.log_time == m.publish_time == expected[m.sequence].sim_ns for _, _, m in messages)
    grants = [m for _, c, m in messages if c.topic == "clock/grant"]
    assert [m.data for m in grants] == [t.grant for t in expected]
    truth = [m.data for _, c, m in messages if c.topic == "world/truth"]
    assert truth == [dict(t.writes)["world/truth"] for t in expected]
    assert attachments["scenario.toml"] == scenario.path.read_bytes()
    assert attachments["plans/plan.txt"] == (scenario.directory / "plans" / "plan.txt").read_bytes()
    assert json.loads(metadata["simrob.run"]["seed"]) == 7
    assert json.loads(metadata["simrob.summary"]["ticks"]) == 20
    assert summary.statistics.message_count == len(messages)
    assert sum(summary.statistics.channel_message_counts.values()) == len(messages)
    data = path.read_bytes()
    for index in summary.chunk_indexes:  # every message index points at its messages inside the chunk
        chunk = Chunk.read(ReadDataStream(BytesIO(data[index.chunk_start_offset + 9:])))
        assert chunk.compression == index.compression == "zstd" and len(chunk.data) == index.compressed_size
        records = zstandard.ZstdDecompressor().decompress(chunk.data)
        assert len(records) == chunk.uncompressed_size == index.uncompressed_size
        assert zlib.crc32(records) == chunk.uncompressed_crc
        for channel_id, offset in index.message_index_offsets.items():
            assert data[offset] == Opcode.MESSAGE_INDEX
            entries = MessageIndex.read(ReadDataStream(BytesIO(data[offset + 9:]))).records
            for log_time, position in entries:
                message = Message.read(ReadDataStream(BytesIO(records[position + 9:])),
                                       struct.unpack("<Q", records[position + 1:position + 9])[0])
                assert (message.channel_id, message.log_time) == (channel_id, log_time)
    with open(path, "rb") as handle:  # the streaming reader also checks the data section CRC
        assert sum(1 for _ in NonSeekingReader(handle, validate_crcs=True).iter_messages()) == len(messages)


def test_chunk_indexes_spooled_to_disk_give_the_same_file(tmp_path, scenario, monkeypatch):
    """The summary's chunk indexes wait in a spool: kept in memory or moved to disk after a few of them,
    the file is the same bytes and its summary (CRC-checked) lists every chunk."""
    in_memory = record(tmp_path / "a", scenario, count=10 * TICKS_PER_CHUNK).read_bytes()
    from recorder import mcap_stream
    monkeypatch.setattr(mcap_stream, "SPOOL_IN_MEMORY", 512)       # a few chunk indexes, then disk
    on_disk = record(tmp_path / "b", scenario, count=10 * TICKS_PER_CHUNK)
    assert on_disk.read_bytes() == in_memory
    with open(on_disk, "rb") as handle:
        summary = make_reader(handle, validate_crcs=True).get_summary()
    assert len(summary.chunk_indexes) == summary.statistics.chunk_count == 10


def test_the_writers_memory_stays_flat_over_a_long_recording(tmp_path, scenario, monkeypatch):
    """400 chunks of 20 ticks for 8,000 ticks: past the spool's in-memory part (4 kB here, ~30 chunk
    indexes) the Python memory the writer holds does not grow with the number of chunks (it grew by
    ~0.75 kB a chunk when the chunk indexes were kept as objects)."""
    import tracemalloc
    from recorder import mcap_stream
    monkeypatch.setattr(mcap_stream, "SPOOL_IN_MEMORY", 4 * 1024)
    writer = RunWriter(tmp_path / "run.mcap", scenario, "long", ["world", "localizer"])
    held = {}
    tracemalloc.start()
    try:
        for item in synthetic.ticks(8000, particles=4, rays=4):
            writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
            writer.flush()
            if item.tick + 1 in (4000, 8000):
                held[item.tick + 1] = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    writer.close({"ticks": 8000})
    assert held[8000] - held[4000] < 40_000, held       # 200 more chunks: < 200 bytes each
    with open(tmp_path / "run.mcap", "rb") as handle:
        assert make_reader(handle, validate_crcs=True).get_summary().statistics.chunk_count == 8000 // TICKS_PER_CHUNK


def test_reader_gives_back_what_was_written(tmp_path, scenario):
    record(tmp_path / "a", scenario, count=12)
    reader = RunReader(tmp_path / "a")
    expected = list(synthetic.ticks(12))
    got = list(reader.ticks())
    assert [(t.tick, t.sim_ns, t.grant, t.writes, t.fingerprint) for t in got] == \
        [(t.tick, t.sim_ns, t.grant, t.writes, t.fingerprint) for t in expected]
    assert reader.fingerprint == expected[-1].fingerprint and reader.complete and reader.warnings == []
    assert reader.metadata["scenario"] == "synthetic" and reader.metadata["roles"] == ["world", "localizer"]
    assert reader.summary == {"ticks": 12, "fingerprint": expected[-1].fingerprint.hex()}
    assert [(e.kind, e.tick, e.payload) for e in reader.events()] == [("swap", 3, {"impl": "x:Y", "role": "localizer"})]
    assert reader.channels()["localizer/particles"] == 6 and reader.channels()["clock/grant"] == 12
    assert got[2].values()["world/ranges"]["ranges_m"].shape == (16,)
    estimates = list(reader.series("localizer/estimate"))
    assert [t for t, _, _ in estimates] == list(range(0, 12, 2))
    assert estimates[1][1] == expected[2].sim_ns and estimates[1][2]["probability"] == 0.5
    rebuilt = reader.scenario()
    assert rebuilt.path.read_bytes() == scenario.path.read_bytes()
    assert rebuilt.resolve(rebuilt.section("maps")["plan"]).read_text() == "wall 0 0 10 0\n"
    assert decode_value(got[0].grant)["tick"] == 0


def test_files_outside_the_scenario_folder_are_carried(tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "mesh.obj").write_text("v 0 0 0\n")
    folder = tmp_path / "deep" / "scenario"
    folder.mkdir(parents=True)
    (folder / "scenario.toml").write_text(
        '[run]\nname = "far"\nseed = 1\ndt_s = 0.1\nticks = 2\n'
        '[roles.world]\nimpl = "bus.participant:Participant"\n[world]\nmesh = "../../shared/mesh.obj"\n')
    scenario = load_scenario(folder / "scenario.toml")
    record(tmp_path / "run", scenario, count=2)
    rebuilt = RunReader(tmp_path / "run").scenario()
    assert rebuilt.resolve(rebuilt.section("world")["mesh"]).read_text() == "v 0 0 0\n"


def test_absolute_file_paths_in_a_scenario_are_refused(tmp_path):
    mesh = tmp_path / "mesh.obj"
    mesh.write_text("v 0 0 0\n")
    (tmp_path / "scenario.toml").write_text(
        '[run]\nname = "abs"\nseed = 1\ndt_s = 0.1\nticks = 2\n'
        f'[roles.world]\nimpl = "bus.participant:Participant"\n[world]\nmesh = "{mesh}"\n')
    with pytest.raises(ScenarioError, match="world.mesh"):
        RunWriter(tmp_path / "run" / "run.mcap", load_scenario(tmp_path / "scenario.toml"), "r", ["world"])


def test_bad_calls_are_refused(tmp_path, scenario):
    writer = RunWriter(tmp_path / "run.mcap", scenario, "r", ["world"])
    item = next(synthetic.ticks(1))
    with pytest.raises(ValueError, match="sorted"):
        writer.write_tick(0, 0, item.grant, list(reversed(item.writes)), item.fingerprint)
    with pytest.raises(ValueError, match="32"):
        writer.write_tick(0, 0, item.grant, item.writes, b"short")
    writer.write_tick(0, 0, item.grant, item.writes, item.fingerprint)
    with pytest.raises(ValueError, match="increase"):
        writer.write_tick(0, 0, item.grant, item.writes, item.fingerprint)
    with pytest.raises(ValueError, match="kind"):
        writer.write_event("reboot", 0, 0, {})
    with pytest.raises(ValueError, match="wall"):
        writer.close({"wall_s": 3.0})


def test_a_closed_segment_leaves_no_pending_file(tmp_path, scenario):
    """Flushed ticks that do not fill a chunk wait in run.mcap.pending; closing writes them to the segment
    and removes it."""
    writer = RunWriter(tmp_path / "run.mcap", scenario, "pending", ["world", "localizer"])
    for item in synthetic.ticks(TICKS_PER_CHUNK + 3):
        writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        writer.flush()
    assert pending_path(tmp_path / "run.mcap").is_file()
    writer.close({"ticks": TICKS_PER_CHUNK + 3})
    assert not pending_path(tmp_path / "run.mcap").exists()
    assert [t.tick for t in RunReader(tmp_path).ticks()] == list(range(TICKS_PER_CHUNK + 3))
