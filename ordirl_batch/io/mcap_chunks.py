"""Read an MCAP file's data section in one bounded pass: schemas, channels, metadata, and the
messages of the channels asked for, as arrays (no Python object per message).

Why not mcap's own readers: they trust a chunk's declared uncompressed size (a 131 KB file can
declare, and inflate to, 4 GiB), and they build one ``Message`` object per message. Here:

- a chunk whose declared uncompressed size is over ``max_chunk_bytes`` is refused before anything
  is decompressed, and decompression is streamed and stops one byte past the declared size, so a
  chunk that lies about its size costs at most the limit (zstd via ``zstandard``'s stream reader,
  lz4 via ``lz4.frame`` with ``max_length``);
- a file of up to ``WHOLE_FILE_BYTES`` is read in one call (one system call instead of two per
  record; its bytes also feed the caller's hash, so the file is read once); a larger one record by
  record (never the whole file). A record is never read past the end of the file: peak memory is
  the file (small) or one chunk (large) plus the kept messages, whatever a file claims;
- messages inside a chunk are located with numpy when consecutive records have one length (the
  usual case: one topic of fixed layout), else record by record;
- chunk CRCs are checked (a mismatch is a corrupt chunk), with ISA-L's CRC-32 (``isal``: the
  same CRC as zlib's, about 25 times faster with carry-less multiplication);
- a file that ends inside a record (truncated) stops the pass: what came before is kept and
  ``complete`` is False. Reaching the DataEnd record means the data section is whole.

Schemas and channels are taken from the data section (the MCAP spec puts them before the first
message that uses them), so the summary is never needed.
"""

from __future__ import annotations

import functools
import io
import os
import struct
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import lz4.frame
import numpy as np
import zstandard
from isal.isal_zlib import crc32
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema

from ordirl_batch.errors import McapInputError

MCAP_MAGIC = b"\x89MCAP0\r\n"
DEFAULT_MAX_CHUNK_BYTES = 256 * 2**20  # 256 MiB: rosbag2 writes chunks of a few MiB
WHOLE_FILE_BYTES = 16 * 2**20  # files up to this size are read in one call
_REC = struct.Struct("<BQ")  # opcode, record length
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MSG_HEAD = _MSG.size  # 22 bytes before a message's payload
_CHUNK_HEAD = struct.Struct("<QQQI")  # start time, end time, uncompressed size, uncompressed crc

KeepFn = Callable[[Channel, Schema | None], bool]


def _why(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}" if str(e) else type(e).__name__


@dataclass(frozen=True)
class MessageBlock:
    """The messages of one channel, in file order.

    Attributes:
        channel, schema: the channel's records (schema None when the channel has none).
        log_time: log times in ns, shape ``(n,)`` int64.
        data: the payloads back to back, shape ``(total,)`` uint8.
        offsets, lengths: where message ``k``'s payload is in ``data``, shapes ``(n,)`` int64.
    """

    channel: Channel
    schema: Schema | None
    log_time: np.ndarray
    data: np.ndarray
    offsets: np.ndarray
    lengths: np.ndarray

    def __len__(self) -> int:
        return int(self.log_time.shape[0])

    @property
    def topic(self) -> str:
        return self.channel.topic

    def payload(self, k: int) -> bytes:
        """Message ``k``'s payload."""
        a = int(self.offsets[k])
        return self.data[a:a + int(self.lengths[k])].tobytes()

    def messages(self) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """``(schema, channel, Message)`` per message, as mcap's readers yield them (for the
        decoders that work message by message)."""
        for k in range(len(self)):
            t = int(self.log_time[k])
            yield self.schema, self.channel, Message(channel_id=self.channel.id, sequence=k,
                                                     log_time=t, publish_time=t,
                                                     data=self.payload(k))


@dataclass
class McapScan:
    """What one pass over a file's data section found.

    Attributes:
        schemas, channels: by id.
        metadata: metadata records, name -> string map.
        blocks: channel id -> its kept messages (only channels that ``keep`` accepted and that
            have at least one message).
        counts: channel id -> number of messages seen (kept or not).
        complete: the DataEnd record was reached (False: the file is truncated).
        n_chunks: chunks decompressed.
    """

    path: Path
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    blocks: dict[int, MessageBlock] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    complete: bool = False
    n_chunks: int = 0

    def schema_of(self, channel: Channel) -> Schema | None:
        return self.schemas.get(channel.schema_id)

    def block(self, topic: str) -> MessageBlock | None:
        """The kept messages of ``topic`` (None when none were kept)."""
        for b in self.blocks.values():
            if b.channel.topic == topic:
                return b
        return None


class _Truncated(Exception):
    """The file ends inside a record."""


@dataclass
class _Piece:
    """Messages of one channel from one record or one run of a chunk: payload ``k`` is
    ``data[offsets[k]:offsets[k] + lengths[k]]``. A run of equal-length records inside a chunk
    is a strided view of the chunk (``stride`` set, no copy) until it has to be compacted."""

    data: np.ndarray
    offsets: np.ndarray
    lengths: np.ndarray
    log_time: np.ndarray
    stride: int | None = None

    def compact(self) -> _Piece:
        if self.stride is None:
            return self
        m, L = len(self.lengths), int(self.lengths[0]) if len(self.lengths) else 0
        rows = np.ndarray((m, L), np.uint8, self.data, int(self.offsets[0]) if m else 0,
                          (self.stride, 1))
        return _Piece(rows.reshape(-1), np.arange(m, dtype=np.int64) * L, self.lengths,
                      self.log_time)


class _Collector:
    """Accumulates kept messages per channel. A channel's first piece may stay a view of its
    chunk (the usual one-chunk, one-topic file is never copied); a view holding less than half
    of its chunk, and every piece once a channel has several, are copied, so a kept channel
    never holds more than its own bytes plus one chunk."""

    def __init__(self) -> None:
        self.pieces: dict[int, list[_Piece]] = {}

    def add(self, ch_id: int, piece: _Piece, chunk_size: int) -> None:
        have = self.pieces.setdefault(ch_id, [])
        if have:  # every piece but a channel's first is compact already
            have[0] = have[0].compact()
            piece = piece.compact()
        elif piece.stride is not None and 2 * int(piece.lengths.sum()) < chunk_size:
            piece = piece.compact()
        have.append(piece)

    def blocks(self, scan: McapScan) -> dict[int, MessageBlock]:
        out = {}
        for ch_id, pieces in self.pieces.items():
            ch = scan.channels[ch_id]
            if len(pieces) == 1:
                p = pieces[0]
                out[ch_id] = MessageBlock(ch, scan.schema_of(ch), p.log_time, p.data,
                                          p.offsets, p.lengths)
                continue
            data = np.concatenate([p.data for p in pieces])
            lengths = np.concatenate([p.lengths for p in pieces])
            log_time = np.concatenate([p.log_time for p in pieces])
            offsets = np.zeros_like(lengths)
            np.cumsum(lengths[:-1], out=offsets[1:])
            out[ch_id] = MessageBlock(ch, scan.schema_of(ch), log_time, data, offsets, lengths)
        return out


def scan_file(path: str | Path, keep: KeepFn | None = None, *,
              max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES, hasher=None) -> McapScan:
    """One bounded pass over an MCAP file (see the module docstring).

    Args:
        path: the file.
        keep: which channels' messages to keep (all when None).
        max_chunk_bytes: largest uncompressed chunk (and largest record) accepted.
        hasher: a ``hashlib`` object to feed every byte of the file (from the bytes read, for a
            file of up to ``WHOLE_FILE_BYTES``; a larger one is read a second time for it).

    Raises :class:`McapInputError` (naming the file) for an unreadable, empty or non-MCAP file, a
    chunk over the limit, a corrupt chunk (CRC, compression, records inside it), an unknown
    compression.
    """
    path = Path(path)
    scan = McapScan(path)
    try:
        f = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as e:
        raise McapInputError(f"cannot read file ({e.strerror})", path) from None
    with f:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise McapInputError("empty file (0 bytes)", path)
        whole = size <= WHOLE_FILE_BYTES
        if whole:
            data = f.read(size)
            size = len(data)  # what there is, should the file shrink meanwhile
            if hasher is not None:
                hasher.update(data)
            f = io.BytesIO(data)  # noqa: SIM115 - a buffer: nothing to close
        elif hasher is not None:
            _hash_file(hasher, f)
            f.seek(0)
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise McapInputError("not an MCAP file (bad magic bytes)", path)
        reader = _FileReader(f, size, path, scan, keep, max_chunk_bytes)
        try:
            reader.run()
        except _Truncated:
            pass
        reader.flush_loose()
        scan.blocks = reader.collector.blocks(scan)
    return scan


@functools.lru_cache(maxsize=256)
def _parsed(op: int, body: bytes) -> Schema | Channel:
    """A Schema or Channel record parsed by mcap's record classes, once per distinct record
    (recordings of one recorder repeat the same few: parsed once per process, not per file;
    the records are shared, never changed)."""
    stream = ReadDataStream(io.BytesIO(body))
    return Schema.read(stream) if op == Opcode.SCHEMA else Channel.read(stream)


def _hash_file(h, f) -> None:
    """Feed ``h`` the bytes of the open file ``f`` in blocks of 1 MiB."""
    for block in iter(lambda: f.read(1 << 20), b""):
        h.update(block)


class _FileReader:
    def __init__(self, f, size: int, path: Path, scan: McapScan, keep: KeepFn | None,
                 limit: int) -> None:
        self.f, self.size, self.path, self.scan = f, size, path, scan
        self.keep_fn, self.limit = keep, limit
        self.kept: dict[int, bool] = {}
        self.collector = _Collector()
        self.loose: dict[int, tuple[list[bytes], list[int]]] = {}

    def flush_loose(self) -> None:
        """Hand over the messages read outside chunks (before a chunk, and at the end, so
        that a channel's messages stay in file order)."""
        for ch_id, (payloads, times) in self.loose.items():
            lengths = np.array([len(p) for p in payloads], np.int64)
            offsets = np.zeros_like(lengths)
            np.cumsum(lengths[:-1], out=offsets[1:])
            self._message(ch_id, _Piece(np.frombuffer(b"".join(payloads), np.uint8), offsets,
                                        lengths, np.array(times, np.int64)), 0)
        self.loose = {}

    # --- records of the data section ---------------------------------------------------
    def _read(self, n: int) -> bytes:
        if n > self.size - self.f.tell():
            raise _Truncated()
        return self.f.read(n)

    def run(self) -> None:
        while True:
            head = self.f.read(_REC.size)
            if len(head) < _REC.size:
                raise _Truncated()
            op, length = _REC.unpack(head)
            start = self.f.tell() - _REC.size
            if op in (Opcode.CHUNK, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE,
                      Opcode.METADATA):
                if length > self.size - self.f.tell():
                    raise _Truncated()
                if length > self.limit + (1 << 20):
                    raise McapInputError(f"record at byte {start} is {length} bytes long, over "
                                         f"the limit of {self.limit} (--max-chunk-mb)", self.path)
                body = self._read(length)
                if op == Opcode.CHUNK:
                    self.flush_loose()
                    self._chunk(body, start)
                else:
                    self._record(op, body, start)
            elif op == Opcode.DATA_END:
                self.scan.complete = True
                return
            elif op == Opcode.FOOTER:  # no DataEnd (not written by mcap's writers): whole
                self.scan.complete = True
                return
            else:  # header, indexes, attachments, statistics: not needed
                if length > self.size - self.f.tell():
                    raise _Truncated()
                self.f.seek(length, io.SEEK_CUR)

    def _record(self, op: int, body: bytes, where: int) -> None:
        """A Schema, Channel, Message or Metadata record (outside or inside a chunk)."""
        try:
            if op == Opcode.MESSAGE:  # outside chunks: gathered, one piece per channel
                ch_id, _, log_time, _ = _MSG.unpack_from(body, 0)
                payloads, times = self.loose.setdefault(ch_id, ([], []))
                payloads.append(body[_MSG_HEAD:])
                times.append(log_time)
                return
            if op == Opcode.SCHEMA:
                s = _parsed(op, bytes(body))
                self.scan.schemas[s.id] = s
            elif op == Opcode.CHANNEL:
                c = _parsed(op, bytes(body))
                self.scan.channels[c.id] = c
            elif op == Opcode.METADATA:
                stream = ReadDataStream(io.BytesIO(body))
                m = Metadata.read(stream)
                self.scan.metadata[m.name] = dict(m.metadata)
        except McapInputError:
            raise
        except Exception as e:  # noqa: BLE001 - struct.error, UnicodeDecodeError...
            raise McapInputError(f"malformed record at byte {where} ({_why(e)})",
                                 self.path) from None

    def _message(self, ch_id: int, piece: _Piece, chunk_size: int) -> None:
        self.scan.counts[ch_id] = self.scan.counts.get(ch_id, 0) + len(piece.lengths)
        keep = self.kept.get(ch_id)
        if keep is None:
            ch = self.scan.channels.get(ch_id)
            if ch is None:
                return  # a message before its channel: nothing can decode it
            keep = self.keep_fn is None or bool(self.keep_fn(ch, self.scan.schema_of(ch)))
            self.kept[ch_id] = keep
        if keep:
            self.collector.add(ch_id, piece, chunk_size)

    # --- chunks ----------------------------------------------------------------------
    def _chunk(self, body: bytes, where: int) -> None:
        try:
            _, _, declared, crc = _CHUNK_HEAD.unpack_from(body, 0)
            (n_comp,) = struct.unpack_from("<I", body, _CHUNK_HEAD.size)
            pos = _CHUNK_HEAD.size + 4
            compression = body[pos:pos + n_comp].decode()
            pos += n_comp
            (n_data,) = struct.unpack_from("<Q", body, pos)
            pos += 8
        except (struct.error, UnicodeDecodeError) as e:
            raise McapInputError(f"corrupt chunk at byte {where} ({_why(e)})", self.path) from None
        if declared > self.limit:
            raise McapInputError(f"chunk at byte {where} declares {declared} bytes uncompressed, "
                                 f"over the limit of {self.limit} (--max-chunk-mb)", self.path)
        data = memoryview(body)[pos:pos + n_data]
        if len(data) < n_data:
            raise McapInputError(f"corrupt chunk at byte {where} (its data runs past the record)",
                                 self.path)
        raw = decompress_chunk(data, compression, declared, self.path, where)
        if crc != 0 and crc32(raw) != crc:
            raise McapInputError(f"corrupt chunk at byte {where} (CRC mismatch: expected {crc}, "
                                 f"computed {crc32(raw)})", self.path)
        self.scan.n_chunks += 1
        self._chunk_records(raw, where)

    def _chunk_records(self, raw: bytes, where: int) -> None:
        """Walk the records of a decompressed chunk (runs of equal-length messages located in
        numpy), then hand each channel's messages of this chunk over as one piece."""
        n, pos = len(raw), 0
        runs: dict[int, list[tuple[np.ndarray, int, np.ndarray, int]]] = {}  # starts, L, t, stride
        singles: dict[int, tuple[list[int], list[int], list[int]]] = {}  # starts, lengths, times
        while pos < n:
            if pos + _REC.size > n:
                raise McapInputError(f"corrupt chunk at byte {where} (a record header runs past "
                                     "the chunk)", self.path)
            op, length = _REC.unpack_from(raw, pos)
            end = pos + _REC.size + length
            if end > n:
                raise McapInputError(f"corrupt chunk at byte {where} (a record runs past the "
                                     "chunk)", self.path)
            if op != Opcode.MESSAGE or length < _MSG_HEAD:
                if op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA):
                    self._record(op, raw[pos + _REC.size:end], where)
                elif op == Opcode.MESSAGE:
                    raise McapInputError(f"corrupt chunk at byte {where} (a message record of "
                                         f"{length} bytes)", self.path)
                pos = end
                continue
            body = pos + _REC.size
            if not (end + _REC.size <= n
                    and _REC.unpack_from(raw, end) == (Opcode.MESSAGE, length)):
                ch_id, _, log_time, _ = _MSG.unpack_from(raw, body)
                s_, l_, t_ = singles.setdefault(ch_id, ([], [], []))
                s_.append(body + _MSG_HEAD)
                l_.append(length - _MSG_HEAD)
                t_.append(log_time)
                pos = end
                continue
            stride = _REC.size + length
            k = (n - pos) // stride  # how many records of this length could follow
            ops = np.ndarray((k,), np.uint8, raw, pos, (stride,))
            lens = np.ndarray((k,), "<u8", raw, pos + 1, (stride,))
            ok = (ops == Opcode.MESSAGE) & (lens == length)
            m = k if ok.all() else int(np.argmin(ok))
            starts = body + _MSG_HEAD + stride * np.arange(m, dtype=np.int64)
            ch = np.ndarray((m,), "<u2", raw, body, (stride,))
            log_time = np.ndarray((m,), "<u8", raw, body + 6, (stride,)).astype(np.int64)
            for c in ([int(ch[0])] if (ch == ch[0]).all() else np.unique(ch).tolist()):
                sel = slice(None) if (ch == c).all() else ch == c
                runs.setdefault(c, []).append((starts[sel], length - _MSG_HEAD, log_time[sel],
                                               stride if isinstance(sel, slice) else 0))
            pos += stride * m
        data = np.frombuffer(raw, np.uint8)
        for c in sorted(set(runs) | set(singles)):
            parts = runs.get(c, [])
            if len(parts) == 1 and c not in singles and parts[0][3]:
                starts, L, log_time, stride = parts[0]  # one run: a strided view of the chunk
                self._message(c, _Piece(data, starts, np.full(len(starts), L, np.int64),
                                        log_time, stride), n)
                continue
            starts = [p[0] for p in parts]
            lengths = [np.full(len(p[0]), p[1], np.int64) for p in parts]
            times = [p[2] for p in parts]
            if c in singles:
                s_, l_, t_ = singles[c]
                starts.append(np.array(s_, np.int64))
                lengths.append(np.array(l_, np.int64))
                times.append(np.array(t_, np.int64))
            starts, lengths, times = (np.concatenate(x) for x in (starts, lengths, times))
            order = np.argsort(starts, kind="stable")  # file order
            starts, lengths, times = starts[order], lengths[order], times[order]
            offsets = np.zeros_like(lengths)
            np.cumsum(lengths[:-1], out=offsets[1:])
            index = np.repeat(starts - offsets, lengths) + np.arange(int(lengths.sum()))
            self._message(c, _Piece(data[index], offsets, lengths, times), n)


_local = threading.local()


def _zstd() -> zstandard.ZstdDecompressor:
    """This thread's zstd context (one per thread: a context is not thread-safe, and making one
    costs about as much as a small chunk's decompression)."""
    d = getattr(_local, "zstd", None)
    if d is None:
        d = _local.zstd = zstandard.ZstdDecompressor()
    return d


def decompress_chunk(data: bytes | memoryview, compression: str, declared: int,
                     path: Path | str, where: int = 0) -> bytes:
    """A chunk's records, decompressed without ever holding more than ``declared + 1`` bytes.

    A zstd chunk that is one frame stating ``declared`` as its content size (what MCAP writers
    produce) is decompressed in one call into a buffer of that size (zstd refuses a frame whose
    content differs from its stated size, and bytes after the frame); anything else (several
    frames, no stated size) is streamed, stopping one byte past ``declared``. Raises
    McapInputError when the data does not decompress to exactly ``declared`` bytes.
    """
    try:
        raw = None
        if compression == "":
            raw = bytes(data)
        elif compression == "zstd":
            if _zstd_content_size(data) == declared:
                try:
                    raw = _zstd().decompress(data, allow_extra_data=False)
                except zstandard.ZstdError:
                    raw = None  # several frames, or corrupt: the stream below decides
            if raw is None:
                raw = _zstd_stream(data, declared)
        elif compression == "lz4":
            d = lz4.frame.LZ4FrameDecompressor()
            raw = d.decompress(data, max_length=declared + 1)
        else:
            raise McapInputError(f"chunk at byte {where} uses unsupported compression "
                                 f"{compression!r}", path)
    except McapInputError:
        raise
    except Exception as e:  # noqa: BLE001 - ZstdError, RuntimeError of lz4
        raise McapInputError(f"corrupt chunk at byte {where} ({_why(e)})", path) from None
    if len(raw) != declared:
        more = "more" if len(raw) > declared else "fewer"
        raise McapInputError(f"corrupt chunk at byte {where} (decompresses to {more} than the "
                             f"{declared} bytes it declares)", path)
    return raw


def _zstd_content_size(data: bytes | memoryview) -> int:
    """The content size stated by the first zstd frame's header (-1: none, or not zstd)."""
    try:
        return zstandard.frame_content_size(data)
    except zstandard.ZstdError:
        return -1


def _zstd_stream(data: bytes | memoryview, declared: int) -> bytes:
    """Stream-decompress (across frames), stopping one byte past ``declared``."""
    reader = _zstd().stream_reader(data, read_across_frames=True)
    parts, got = [], 0
    while got <= declared:  # read() may return less than asked: loop, bounded
        part = reader.read(declared + 1 - got)
        if not part:
            break
        parts.append(part)
        got += len(part)
    return parts[0] if len(parts) == 1 else b"".join(parts)
