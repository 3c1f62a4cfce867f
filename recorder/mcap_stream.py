"""A lean MCAP writer for the recorder: one zstd-compressed chunk per flush, packed in a few calls (the
run writer flushes it every TICKS_PER_CHUNK ticks, recorder.layout).

Rare records (header, metadata, attachments, channels, the summary) are written with the `mcap`
library's record classes; the per-tick path (messages, their chunk and message indexes) is packed
here with one struct call per message, which makes a per-tick flush cheap. Output follows the MCAP
spec (chunk CRCs, data section CRC, summary with chunk/attachment/metadata indexes, statistics and
summary offsets) and is a function of the calls only: chunks are compressed by zstd at the fixed
CHUNK_ZSTD_LEVEL, one single-threaded frame each (the zstandard version is pinned in constraints.txt).
The chunk indexes of the summary are kept as their record bytes in a spool file (in memory up to
SPOOL_IN_MEMORY bytes, then on disk), so a long recording does not grow the writer's memory.
"""
from __future__ import annotations

import struct
import tempfile
import zlib
from typing import BinaryIO

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Statistics, SummaryOffset)

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_MESSAGE = struct.Struct("<BQHIQQ")          # opcode, length, channel id, sequence, log time, publish time
_CHUNK = struct.Struct("<BQQQQI")             # opcode, length, start, end, uncompressed size, crc
CHUNK_COMPRESSION = "zstd"
CHUNK_ZSTD_LEVEL = 1  # fixed, so the same calls give the same bytes (higher levels gain < 3 % on Trinity)
_COMPRESSION_FIELD = struct.pack("<I", len(CHUNK_COMPRESSION)) + CHUNK_COMPRESSION.encode()
_NO_COMPRESSION_FIELD = struct.pack("<I", 0)  # compression "": the records as they are
_RECORDS_LENGTH = struct.Struct("<Q")
_INDEX_HEAD = struct.Struct("<BQHI")          # opcode, length, channel id, byte length of the entries
SPOOL_IN_MEMORY = 1 << 20                     # chunk-index bytes kept in memory before the spool moves to disk


def _record(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def stream_start(profile: str, library: str) -> bytes:
    """The bytes an MCAP stream starts with: the magic and the header record."""
    return MAGIC + _record(Header(profile=profile, library=library))


class McapStream:
    """Writes one MCAP file to `handle`: start, then metadata/attachments/channels/messages, flush per
    chunk, finish. Channel ids count from 1 in registration order; there are no schemas."""

    def __init__(self, handle: BinaryIO, profile: str, library: str):
        self._handle = handle
        self._offset = 0
        self._crc = 0
        self._channels: dict[int, Channel] = {}
        self._counts: dict[int, int] = {}
        self._chunk_index_spool = tempfile.SpooledTemporaryFile(max_size=SPOOL_IN_MEMORY)
        self._chunk_index_bytes = 0
        self._chunk_count = 0
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._messages = 0
        self._start_ns = 0
        self._end_ns = 0
        self._compressor = zstandard.ZstdCompressor(level=CHUNK_ZSTD_LEVEL, threads=0)
        self._channel_records: list[bytes] = []
        self._reset_chunk()
        self._write(stream_start(profile, library))

    def _reset_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._size = 0
        self._index: dict[int, list[int]] = {}
        self._chunk_start_ns: int | None = None
        self._chunk_end_ns = 0
        self._channels_before_chunk = len(self._channel_records)   # channel records in earlier chunks

    def _write(self, data: bytes) -> None:
        self._handle.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._offset += len(data)

    def metadata(self, name: str, values: dict[str, str]) -> None:
        """A metadata record (outside chunks), indexed in the summary."""
        data = _record(Metadata(name=name, metadata=values))
        self._metadata_indexes.append(MetadataIndex(offset=self._offset, length=len(data), name=name))
        self._write(data)

    def attachment(self, name: str, media_type: str, data: bytes, time_ns: int = 0) -> None:
        """An attachment record (outside chunks, with its CRC), log and create time `time_ns`."""
        record = _record(Attachment(create_time=time_ns, log_time=time_ns, name=name, media_type=media_type,
                                    data=data))
        self._attachment_indexes.append(AttachmentIndex(offset=self._offset, length=len(record), log_time=time_ns,
                                                        create_time=time_ns, data_size=len(data), name=name,
                                                        media_type=media_type))
        self._write(record)

    def channel(self, topic: str, message_encoding: str, metadata: dict[str, str]) -> int:
        """Register a schemaless channel; its record goes into the chunk in progress. Returns its id."""
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          metadata=metadata, schema_id=0)
        self._channels[channel.id] = channel
        self._counts[channel.id] = 0
        data = _record(channel)
        self._channel_records.append(data)
        self._parts.append(data)
        self._size += len(data)
        return channel.id

    def message(self, channel_id: int, sequence: int, time_ns: int, data: bytes) -> None:
        """A message in the chunk in progress; log time = publish time = time_ns."""
        self._index.setdefault(channel_id, []).extend((time_ns, self._size))
        self._parts.append(_MESSAGE.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, time_ns, time_ns))
        self._parts.append(data)
        self._size += 31 + len(data)
        if self._chunk_start_ns is None or time_ns < self._chunk_start_ns:
            self._chunk_start_ns = time_ns
        self._chunk_end_ns = max(self._chunk_end_ns, time_ns)
        if self._messages == 0 or time_ns < self._start_ns:
            self._start_ns = time_ns
        self._end_ns = max(self._end_ns, time_ns)
        self._messages += 1
        self._counts[channel_id] += 1

    @property
    def parts(self) -> int:
        """How many records the chunk in progress holds so far."""
        return len(self._parts)

    def partial_chunk(self, parts_from: int, start_ns: int, end_ns: int) -> bytes:
        """The chunk in progress's records from `parts_from` on as a Chunk record of their own (log times
        start_ns to end_ns), uncompressed (it is short-lived), for a stream that holds the ones before: from 0, the channel records of the
        earlier chunks come first, so that it is a stream of its own. The chunk in progress is unchanged."""
        records = b"".join(self._parts[parts_from:])
        if parts_from == 0:
            records = b"".join(self._channel_records[:self._channels_before_chunk]) + records
        head = (_CHUNK.pack(Opcode.CHUNK, 8 * 3 + 4 + len(_NO_COMPRESSION_FIELD) + 8 + len(records), start_ns,
                            end_ns, len(records), zlib.crc32(records))
                + _NO_COMPRESSION_FIELD + _RECORDS_LENGTH.pack(len(records)))
        return head + records

    def flush(self) -> None:
        """Close the chunk in progress (if it holds a message), write it with its message indexes, and
        hand the bytes to the OS."""
        if self._index:
            records = b"".join(self._parts)
            compressed = self._compressor.compress(records)
            start_ns, end_ns = self._chunk_start_ns, self._chunk_end_ns
            head = (_CHUNK.pack(Opcode.CHUNK, 8 * 3 + 4 + len(_COMPRESSION_FIELD) + 8 + len(compressed), start_ns,
                                end_ns, len(records), zlib.crc32(records))
                    + _COMPRESSION_FIELD + _RECORDS_LENGTH.pack(len(compressed)))
            chunk_offset = self._offset
            chunk_length = len(head) + len(compressed)
            indexes, offsets, position = [], {}, chunk_offset + chunk_length
            for channel_id, flat in self._index.items():
                entries = struct.pack(f"<{len(flat)}Q", *flat)
                offsets[channel_id] = position
                record = _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(entries), channel_id, len(entries)) + entries
                indexes.append(record)
                position += len(record)
            index_bytes = b"".join(indexes)
            self._write(head + compressed + index_bytes)
            chunk_index = _record(ChunkIndex(
                message_start_time=start_ns, message_end_time=end_ns, chunk_start_offset=chunk_offset,
                chunk_length=chunk_length, message_index_offsets=offsets, message_index_length=len(index_bytes),
                compression=CHUNK_COMPRESSION, compressed_size=len(compressed), uncompressed_size=len(records)))
            self._chunk_index_spool.write(chunk_index)
            self._chunk_index_bytes += len(chunk_index)
            self._chunk_count += 1
            self._reset_chunk()
        self._handle.flush()

    def finish(self) -> None:
        """Flush, then write the data end, the summary section (the chunk indexes copied from their spool),
        the footer and the closing magic."""
        self.flush()
        self._write(_record(DataEnd(data_section_crc=self._crc)))
        summary_start = self._offset
        statistics = Statistics(
            message_count=self._messages, schema_count=0, channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes), metadata_count=len(self._metadata_indexes),
            chunk_count=self._chunk_count, message_start_time=self._start_ns,
            message_end_time=self._end_ns, channel_message_counts=dict(self._counts))
        groups: list[tuple[int, bytes | None]] = [
            (Opcode.CHANNEL, b"".join(_record(r) for r in self._channels.values())),
            (Opcode.STATISTICS, _record(statistics)),
            (Opcode.CHUNK_INDEX, None),  # the spool, self._chunk_index_bytes long
            (Opcode.ATTACHMENT_INDEX, b"".join(_record(r) for r in self._attachment_indexes)),
            (Opcode.METADATA_INDEX, b"".join(_record(r) for r in self._metadata_indexes)),
        ]
        offsets, position, crc = [], summary_start, 0
        for opcode, data in groups:
            length = self._chunk_index_bytes if data is None else len(data)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=position, group_length=length))
            position += length
            if data is None:
                crc = self._copy_spool(crc)
            else:
                self._handle.write(data)
                crc = zlib.crc32(data, crc)
        summary_offset_start = position
        tail = b"".join(_record(o) for o in offsets)
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        summary_crc = zlib.crc32(footer_head, zlib.crc32(tail, crc))
        footer = _record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                summary_crc=summary_crc))
        self._handle.write(tail + footer + MAGIC)
        self._handle.flush()
        self._chunk_index_spool.close()

    def _copy_spool(self, crc: int, block: int = 1 << 20) -> int:
        """Write the spooled chunk-index records to the file; returns the CRC continued over them."""
        self._chunk_index_spool.seek(0)
        while True:
            data = self._chunk_index_spool.read(block)
            if not data:
                return crc
            self._handle.write(data)
            crc = zlib.crc32(data, crc)
