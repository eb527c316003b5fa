"""The MCAP file itself, read with the official ``mcap`` package: its metadata and channels
(from the summary section when the file has one, else from a forward scan, as a killed run's
file is read), and its messages as one forward stream in log-time order, in bounded memory.

The stream reads the data section record by record and decompresses only the chunks that
overlap the time range asked for; messages are put back in log-time order through a buffer
that holds :data:`HORIZON_NS` of log time (the writer puts every per-tick message in the file
within a few ticks of its log time). A truncated file is read up to its last readable record,
as ``puma-supervisor`` reads it (the ``mcap`` crate streams the chunk a file is cut in: its
complete records count, and so they do here).

The file's structure is the ``mcap`` package's (its record classes, its decompression of
chunks); the records inside a chunk and the message records are walked with ``struct`` here,
since the package's reader builds every message index and message field by field, which is
most of the time of a pass in Python.
"""

from __future__ import annotations

import heapq
import io
import struct
from dataclasses import dataclass, field
from typing import Dict, Iterable, Iterator, List, Optional, Tuple

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Message,
    Metadata,
    MetadataIndex,
    Statistics,
)
from mcap.data_stream import ReadDataStream
from mcap.stream_reader import MAGIC_SIZE, StreamReader, get_chunk_data_stream

#: How late (in log time) a message may come in the file and still be put in order: 1 s.
HORIZON_NS = 1_000_000_000

#: Bytes of a Footer record with its opcode and length, and the closing magic.
_FOOTER_BYTES = 1 + 8 + 8 + 8 + 4
_MAGIC = b"\x89MCAP0\r\n"


class RecordingError(Exception):
    """A recording that cannot be read (not an MCAP file, not a puma-rt run, or messages too far
    out of order to be streamed)."""


@dataclass
class FileIndex:
    """What a file says of itself besides its messages."""

    #: The file has its summary section (a finished recording).
    complete: bool
    #: Metadata records by name (the first of each name), each a ``dict`` of strings.
    metadata: Dict[str, Dict[str, str]] = field(default_factory=dict)
    #: Channel id -> topic.
    topics: Dict[int, str] = field(default_factory=dict)
    #: Messages per topic (complete files only).
    message_counts: Optional[Dict[str, int]] = None
    #: First and last log time of the file, ns (complete files only).
    time_range_ns: Optional[Tuple[int, int]] = None
    #: Why a forward scan stopped early (a truncated file), if it did.
    read_error: Optional[str] = None


def _footer(f) -> Optional[Footer]:
    """The footer of a finished file, or ``None`` (a truncated file ends elsewhere)."""
    f.seek(0, io.SEEK_END)
    size = f.tell()
    if size < 2 * MAGIC_SIZE + _FOOTER_BYTES:
        return None
    f.seek(size - MAGIC_SIZE - _FOOTER_BYTES)
    tail = f.read(_FOOTER_BYTES + MAGIC_SIZE)
    if tail[-MAGIC_SIZE:] != _MAGIC or tail[0] != Opcode.FOOTER:
        return None
    f.seek(size - MAGIC_SIZE - _FOOTER_BYTES)
    try:
        rec = next(StreamReader(f, skip_magic=True).records)
    except (McapError, StopIteration, ValueError, EOFError):
        return None
    return rec if isinstance(rec, Footer) else None


def _check_magic(f, path: str):
    f.seek(0)
    if f.read(MAGIC_SIZE) != _MAGIC:
        raise RecordingError(f"{path}: no MCAP magic at the start (not an MCAP file)")


def read_index(path: str) -> FileIndex:
    """The metadata and channels of ``path``: from the summary section of a finished file
    (without touching the chunks), else from a forward scan that reads every record but
    decompresses none."""
    with open(path, "rb") as f:
        _check_magic(f, path)
        footer = _footer(f)
        if footer is not None and footer.summary_start != 0:
            return _index_from_summary(f, footer)
        return _index_from_scan(f)


def _index_from_summary(f, footer: Footer) -> FileIndex:
    index = FileIndex(complete=True)
    metadata_at: List[int] = []
    f.seek(footer.summary_start)
    # One record at a time (the chunk indexes are read and dropped: flat memory).
    for rec in StreamReader(f, skip_magic=True, emit_chunks=True).records:
        if isinstance(rec, Channel):
            index.topics[rec.id] = rec.topic
        elif isinstance(rec, MetadataIndex):
            metadata_at.append(rec.offset)
        elif isinstance(rec, Statistics):
            index.message_counts = dict(rec.channel_message_counts)
            if rec.message_count:
                index.time_range_ns = (rec.message_start_time, rec.message_end_time)
        elif isinstance(rec, Footer):
            break
    if index.message_counts is not None:
        index.message_counts = {
            index.topics.get(cid, str(cid)): n for cid, n in index.message_counts.items()
        }
    for offset in metadata_at:
        f.seek(offset)
        rec = next(StreamReader(f, skip_magic=True, emit_chunks=True).records)
        if isinstance(rec, Metadata):
            index.metadata.setdefault(rec.name, dict(rec.metadata))
    return index


def _chunk_channels(chunk) -> List[Channel]:
    """The channel records inside a chunk (decompressed for them; a cut chunk's prefix)."""
    try:
        return [r for r in _chunk_records(chunk) if isinstance(r, Channel)]
    except Exception:  # a chunk that does not decompress: nothing read from it
        return []


def _index_from_scan(f) -> FileIndex:
    """A file without a summary section (a killed run's): every record read in order, the
    chunks not decompressed, except those whose message indexes (the records right after a
    chunk) name a channel not met yet (the writer puts each channel record in the chunk where
    it is first used: normally only the first chunk is opened), that have no message index,
    or that the file ends in."""
    index = FileIndex(complete=False)
    f.seek(MAGIC_SIZE)
    pending = None  # the last chunk, until its message indexes are read
    indexed = False  # it had at least one message index

    def settle():
        nonlocal pending
        if pending is not None and not indexed:
            for ch in _chunk_channels(pending):
                index.topics[ch.id] = ch.topic
        pending = None

    try:
        for rec in _data_section(f):
            if isinstance(rec, _Index):
                if pending is not None:
                    indexed = True
                    if rec.channel_id not in index.topics:
                        for ch in _chunk_channels(pending):
                            index.topics[ch.id] = ch.topic
                        pending = None
                continue
            settle()
            if isinstance(rec, Channel):
                index.topics[rec.id] = rec.topic
            elif isinstance(rec, (Chunk, _CutChunk)):
                pending, indexed = rec, False
            elif isinstance(rec, Metadata):
                index.metadata.setdefault(rec.name, dict(rec.metadata))
            elif isinstance(rec, (DataEnd, Footer)):
                break
    except Exception as e:  # the truncated end of a killed run's file
        index.read_error = f"{type(e).__name__}: {e}"
    settle()
    return index


#: One message of the stream: (topic, log_time ns, publish_time ns, JSON bytes).
Msg = Tuple[str, int, int, bytes]


class _Index:
    """A message index record, by its channel only (the rest is not needed, and not read)."""

    __slots__ = ("channel_id",)

    def __init__(self, channel_id: int):
        self.channel_id = channel_id


_HEAD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")


def _data_section(f) -> Iterator[object]:
    """The records of the data section after the magic, one at a time: the mcap package's
    record objects (``Chunk``, ``Channel``, ``Metadata``, ``DataEnd``, ``Footer``), a
    :class:`_Index` for a message index and ``(channel_id, log_time, publish_time, data)`` for
    a message outside chunks; other records are skipped unread. Stops at the end of the data
    section; raises ``EOFError`` where the file is cut short (a killed run's)."""
    read = f.read
    while True:
        head = read(9)
        if len(head) < 9:
            raise EOFError("the file ends inside a record")
        op, length = _HEAD.unpack(head)
        if op == Opcode.MESSAGE_INDEX:
            body = read(min(length, 2))
            if len(body) < 2:
                raise EOFError("the file ends inside a record")
            f.seek(length - 2, io.SEEK_CUR)
            yield _Index(struct.unpack("<H", body)[0])
            continue
        if op not in _PARSED:
            f.seek(length, io.SEEK_CUR)
            continue
        body = read(length)
        if len(body) < length:
            if op == Opcode.CHUNK:
                cut = _cut_chunk(body)
                if cut is not None:
                    yield cut
            raise EOFError("the file ends inside a record")
        if op == Opcode.MESSAGE:
            cid, _seq, t, pt = _MESSAGE.unpack_from(body)
            yield cid, t, pt, body[_MESSAGE.size :]
            continue
        rec = _PARSED[op](ReadDataStream(io.BytesIO(body)))
        yield rec
        if op in (Opcode.DATA_END, Opcode.FOOTER):
            return


_PARSED = {
    Opcode.MESSAGE: None,
    Opcode.CHUNK: Chunk.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.METADATA: Metadata.read,
    Opcode.DATA_END: DataEnd.read,
    Opcode.FOOTER: Footer.read,
}


class _CutChunk:
    """The start of a chunk a killed writer's file ends in: its header and the compressed
    bytes that made it to the file."""

    def __init__(self, start: int, end: int, compression: str, data: bytes):
        self.message_start_time = start
        self.message_end_time = end
        self.compression = compression
        self.data = data


_CHUNK_HEAD = struct.Struct("<QQQII")


def _cut_chunk(body: bytes) -> Optional[_CutChunk]:
    """The :class:`_CutChunk` of the bytes of a chunk record cut short (``None`` if even its
    header is incomplete)."""
    if len(body) < _CHUNK_HEAD.size:
        return None
    start, end, _size, _crc, clen = _CHUNK_HEAD.unpack_from(body)
    at = _CHUNK_HEAD.size + clen + 8
    if len(body) < at:
        return None
    compression = body[_CHUNK_HEAD.size : _CHUNK_HEAD.size + clen].decode("utf-8", "replace")
    return _CutChunk(start, end, compression, body[at:])


def _decompress_prefix(chunk: _CutChunk) -> bytes:
    """As much of a cut chunk's records as its bytes decompress to, with a streaming
    decompressor: the Rust reader (``mcap`` crate) reads a killed writer's last chunk so, up to
    its last complete record."""
    if chunk.compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompressobj().decompress(chunk.data)
    if chunk.compression == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor().decompress(chunk.data)
    if chunk.compression == "":
        return chunk.data
    return b""


def _chunk_records(chunk) -> Iterator[object]:
    """The records of a chunk, decompressed by the mcap package: ``Channel`` objects and
    ``(channel_id, log_time, publish_time, data)`` for the messages (read with ``struct``: the
    mcap package's reader builds an object field by field for each). A :class:`_CutChunk`
    gives its complete records."""
    if isinstance(chunk, _CutChunk):
        try:
            data = _decompress_prefix(chunk)
        except Exception:
            return
        yield from _records_in(data, cut=True)
        return
    stream_, n = get_chunk_data_stream(chunk)
    data = stream_.read(n) if n else b""
    yield from _records_in(data, cut=False)


def _records_in(data: bytes, cut: bool) -> Iterator[object]:
    """The records of a chunk's decompressed bytes (``cut``: they may end inside a record,
    which is then left out)."""
    at, end = 0, len(data)
    unpack_head, unpack_msg = _HEAD.unpack_from, _MESSAGE.unpack_from
    while at + 9 <= end:
        op, length = unpack_head(data, at)
        body = at + 9
        at = body + length
        if at > end:
            if cut:
                return
            raise EOFError("a chunk record runs past the end of its chunk")
        if op == Opcode.MESSAGE:
            cid, _seq, t, pt = unpack_msg(data, body)
            yield cid, t, pt, data[body + _MESSAGE.size : at]
        elif op == Opcode.CHANNEL:
            yield Channel.read(ReadDataStream(io.BytesIO(data[body:at])))


def _file_order(
    path: str,
    topics: Optional[Iterable[str]],
    start_ns: Optional[int],
    end_ns: Optional[int],
    channels: Optional[Dict[int, str]] = None,
) -> Iterator[Msg]:
    """The messages of ``topics`` (all if ``None``) in ``[start_ns, end_ns)``, in file order,
    up to the end of the data section or the first unreadable record (a truncated file: its
    last complete chunk was the end, as ``puma-supervisor`` reads it). ``channels``: the
    channels known beforehand (:func:`read_index`; those of the chunks skipped are needed).
    Only the chunks that overlap the time range are decompressed."""
    wanted = None if topics is None else set(topics)
    channels = dict(channels or {})
    keep: Dict[int, Optional[str]] = {}

    def topic_of(cid: int) -> Optional[str]:
        try:
            return keep[cid]
        except KeyError:
            topic = channels.get(cid)
            if topic is None:
                raise RecordingError(f"{path}: a message on unknown channel {cid}") from None
            keep[cid] = topic if wanted is None or topic in wanted else None
            return keep[cid]

    def messages(records) -> Iterator[Msg]:
        for r in records:
            if type(r) is tuple:
                topic = topic_of(r[0])
                if topic is None:
                    continue
                t = r[1]
                if (start_ns is not None and t < start_ns) or (end_ns is not None and t >= end_ns):
                    continue
                yield topic, t, r[2], r[3]
            elif isinstance(r, Channel):
                channels[r.id] = r.topic
                keep.pop(r.id, None)

    with open(path, "rb") as f:
        if f.read(MAGIC_SIZE) != _MAGIC:
            raise RecordingError(f"{path}: no MCAP magic at the start (not an MCAP file)")
        records = _data_section(f)
        while True:
            try:
                rec = next(records)
            except StopIteration:
                return
            except Exception:  # a truncated file: its last complete record was the end
                return
            if isinstance(rec, (Chunk, _CutChunk)):
                if start_ns is not None and rec.message_end_time < start_ns:
                    continue
                if end_ns is not None and rec.message_start_time >= end_ns:
                    if rec.message_start_time >= end_ns + HORIZON_NS:
                        return  # the chunks come in time order: nothing later is wanted
                    continue
                try:
                    inner = list(_chunk_records(rec))
                except Exception:  # a chunk that does not decompress: the end, as in Rust
                    return
                yield from messages(inner)
            elif type(rec) is tuple or isinstance(rec, Channel):
                yield from messages([rec])
            elif isinstance(rec, (DataEnd, Footer)):
                return


def stream(
    path: str,
    topics: Optional[Iterable[str]] = None,
    start_ns: Optional[int] = None,
    end_ns: Optional[int] = None,
    channels: Optional[Dict[int, str]] = None,
) -> Iterator[Msg]:
    """The messages of ``topics`` in ``[start_ns, end_ns)`` in log-time order (equal log times
    in file order). A message written more than :data:`HORIZON_NS` after later ones (in log
    time) comes when it is read, out of order: a ``/log`` line about an earlier tick can."""
    heap: List[Tuple[int, int, Msg]] = []
    n = 0
    newest = None
    for m in _file_order(path, topics, start_ns, end_ns, channels):
        t = m[1]
        newest = t if newest is None or t > newest else newest
        heapq.heappush(heap, (t, n, m))
        n += 1
        while heap and heap[0][0] + HORIZON_NS <= newest:
            yield heapq.heappop(heap)[2]
    while heap:
        yield heapq.heappop(heap)[2]
