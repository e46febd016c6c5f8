"""``sensor_msgs/msg/JointState`` in CDR, decoded with numpy: one layout parse per distinct layout,
then every message of that layout is a row of one array.

A JointState's bytes have a fixed layout once its frame id, its joint names and the lengths of its
three arrays are known; on a topic these are usually the same in every message. So:

1. messages are grouped by payload length; the first message of a group is parsed in Python (the
   *layout*: endianness, where the positions, velocities and efforts start, how many, the names);
2. every message of the group whose non-value bytes (everything but the stamp and the three float
   arrays) equal the first's has that layout: its stamp and arrays are strided views of the group's
   rows (``(m, L)`` uint8 -> ``(m, d)`` float64);
3. the rest get a layout of their own, up to ``MAX_LAYOUTS`` per topic; beyond that, and for
   anything the layout parser does not accept (a schema other than the standard one, a string
   that is not UTF-8, bytes that run short), messages are decoded one by one by mcap-ros2-support,
   whose result (or error) is the reference this module is tested against, value for value.

CDR rules followed (as mcap-ros2-support's ``CdrReader``): a 4-byte encapsulation header whose
second byte's low bit says little-endian; each primitive aligned to its size relative to the end of
that header; a string is a ``uint32`` length (with the terminating NUL; 0 or 1 means empty) and its
bytes; an empty float64 array has no padding.
"""

from __future__ import annotations

import functools
import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.records import Schema

from ordirl_batch.constants import CDR_ENCODING, JOINT_STATE_SCHEMA, ROS2_SCHEMA_ENCODING
from ordirl_batch.errors import McapInputError
from ordirl_batch.io.mcap_chunks import MessageBlock, _why

MAX_LAYOUTS = 16  # distinct layouts parsed per topic before falling back message by message
_NS = 1_000_000_000


@dataclass(frozen=True)
class JointStateRun:
    """Consecutive messages with the same names and array lengths.

    Attributes:
        names: the ``name`` field (``()`` when the array is empty).
        start, stop: message indices ``[start, stop)`` on the topic, in file order.
        log_ns: log times, shape ``(n,)`` int64.
        stamp_ns: header stamps ``sec * 1e9 + nanosec``, as recorded (zeros kept), ``(n,)`` int64.
        position, velocity, effort: shapes ``(n, len)`` float64 (``len`` may be 0).
    """

    names: tuple[str, ...]
    start: int
    stop: int
    log_ns: np.ndarray
    stamp_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    @property
    def n(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class JointStates:
    """A topic's JointState messages as runs (one run when nothing changes mid-topic).

    Attributes:
        runs: in message order, covering every message.
        n_fast: messages decoded from a parsed layout; n_fallback: by mcap-ros2-support.
    """

    runs: tuple[JointStateRun, ...]
    n_fast: int
    n_fallback: int

    @property
    def n(self) -> int:
        return self.n_fast + self.n_fallback


# --- the schema --------------------------------------------------------------------------
_STANDARD = {
    "": ["header:header", "string[]:name", "float64[]:position", "float64[]:velocity",
         "float64[]:effort"],
    "header": ["builtin_interfaces/time:stamp", "string:frame_id"],
    "time": ["int32:sec", "uint32:nanosec"],
}
_HEADER_TYPES = {"header", "std_msgs/header", "std_msgs/msg/header"}


def is_standard_schema(schema: Schema | None) -> bool:
    """True for a ``ros2msg`` JointState schema with the standard fields (comments, constants'
    absence and spacing aside): the layout this module knows."""
    if (schema is None or schema.name != JOINT_STATE_SCHEMA
            or schema.encoding != ROS2_SCHEMA_ENCODING):
        return False
    return _is_standard_text(bytes(schema.data))


@functools.lru_cache(maxsize=64)
def _is_standard_text(data: bytes) -> bool:
    try:
        text = data.decode()
    except UnicodeDecodeError:
        return False
    sections: dict[str, list[str]] = {"": []}
    current = ""
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if re.fullmatch(r"=+", line):
            continue
        if line.startswith("MSG:"):
            current = line[4:].strip().lower().rsplit("/", 1)[-1]
            sections[current] = []
            continue
        parts = line.split()
        if len(parts) != 2 or "=" in line:
            return False  # a default value or a constant: not the layout we know
        typ, name = parts[0].lower(), parts[1]
        if typ in _HEADER_TYPES:
            typ = "header"
        if typ in ("builtin_interfaces/msg/time", "time"):
            typ = "builtin_interfaces/time"
        sections[current].append(f"{typ}:{name}")
    return all(sections.get(k) == v for k, v in _STANDARD.items())


# --- one message's layout --------------------------------------------------------------------
@dataclass(frozen=True)
class _Layout:
    little: bool
    names: tuple[str, ...]
    arrays: tuple[tuple[int, int], ...]  # (byte offset, count) of position, velocity, effort
    end: int  # bytes used

    @property
    def key(self) -> tuple:
        return (self.names, *(n for _, n in self.arrays))

    def fixed_ranges(self) -> list[tuple[int, int]]:
        """Byte ranges ``[a, b)`` that are not values (equal across messages of one layout):
        all but the stamp and the three float arrays; trailing bytes are ignored, as by
        mcap-ros2-support."""
        out, at = [(0, 4)], 12  # encapsulation header; the stamp is 4:12
        for off, n in self.arrays:
            out.append((at, off))
            at = off + 8 * n
        return [(a, b) for a, b in out if b > a]


def _parse_layout(p: bytes) -> _Layout | None:
    """Parse one JointState payload the way mcap-ros2-support's CdrReader reads it; None for
    anything unusual (the message then goes to mcap-ros2-support)."""
    L = len(p)
    if L < 16:
        return None
    little = p[1] & 1 == 1
    u32 = struct.Struct("<I" if little else ">I").unpack_from
    off = 12  # encapsulation header (4), sec (4), nanosec (4)

    def align(o: int, size: int) -> int:
        r = (o - 4) % size
        return o + (size - r if r else 0)

    def string(o: int) -> tuple[str, int] | None:
        o = align(o, 4)
        if o + 4 > L:
            return None
        (n,) = u32(p, o)
        o += 4
        if o + n > L:
            return None
        if n <= 1:
            return "", o + n
        try:
            return p[o:o + n - 1].decode("utf-8"), o + n
        except UnicodeDecodeError:
            return None

    got = string(off)  # frame_id
    if got is None:
        return None
    off = align(got[1], 4)
    if off + 4 > L:
        return None
    (n_names,) = u32(p, off)
    off += 4
    if 4 * n_names > L - off:
        return None
    names = []
    for _ in range(n_names):
        got = string(off)
        if got is None:
            return None
        names.append(got[0])
        off = got[1]
    arrays = []
    for _ in range(3):
        off = align(off, 4)
        if off + 4 > L:
            return None
        (n,) = u32(p, off)
        off += 4
        if n:
            off = align(off, 8)
        if 8 * n > L - off:
            return None
        arrays.append((off, n))
        off += 8 * n
    return _Layout(little, tuple(names), tuple(arrays), off)


# --- a topic ---------------------------------------------------------------------------------
def decode_joint_states(block: MessageBlock, path: str | Path) -> JointStates:
    """Decode every message of a JointState topic (fast path, mcap-ros2-support otherwise).

    Raises McapInputError naming the file, the message index and the topic when mcap-ros2-support
    cannot decode a message (or the schema).
    """
    n = len(block)
    fast = is_standard_schema(block.schema) and block.channel.message_encoding == CDR_ENCODING
    one = _one_layout(block) if fast and n else None
    if one is not None:  # the usual topic: one layout, every message a row of one view
        lay, rows = one
        stamp, arrs = _values(lay, rows)
        return JointStates((JointStateRun(lay.names, 0, n, block.log_time, stamp, *arrs),),
                           n_fast=n, n_fallback=0)
    # per message: its layout key id, and (when fast) which group/row holds its values
    kind = np.full(n, -1, dtype=np.int64)
    keys: list[tuple] = []
    key_id: dict[tuple, int] = {}
    stamps = np.zeros(n, dtype=np.int64)
    groups: list[tuple[np.ndarray, _Layout, np.ndarray]] = []  # (messages, layout, rows)
    todo = np.zeros(n, dtype=bool)
    if fast:
        _fast_groups(block, groups, todo)
    else:
        todo[:] = True
    # Values of the fast groups, then the fallback messages, by layout key.
    per_key: dict[int, list] = {}
    for idx, lay, rows in groups:
        k = key_id.setdefault(lay.key, len(keys))
        if k == len(keys):
            keys.append(lay.key)
        kind[idx] = k
        stamps[idx], arrs = _values(lay, rows)
        per_key.setdefault(k, []).append((idx, arrs))
    fallback = np.flatnonzero(todo)
    if fallback.size:
        decoder = _ros2_decoder(block, path)
        for i in fallback.tolist():
            try:
                msg = decoder(block.payload(i))
                names = tuple(msg.name)
                arrs = [np.asarray(a, dtype=np.float64).reshape(1, -1)
                        for a in (msg.position, msg.velocity, msg.effort)]
                stamp = int(msg.header.stamp.sec) * _NS + int(msg.header.stamp.nanosec)
            except Exception as e:  # noqa: BLE001 - CDR that does not match the schema
                raise McapInputError(f"message {i} on {block.topic!r} is not valid CDR "
                                     f"({_why(e)})", path) from None
            key = (names, *(a.shape[1] for a in arrs))
            k = key_id.setdefault(key, len(keys))
            if k == len(keys):
                keys.append(key)
            kind[i] = k
            stamps[i] = stamp
            per_key.setdefault(k, []).append((np.array([i]), arrs))
    return JointStates(_runs(kind, keys, per_key, stamps, block.log_time),
                       n_fast=n - int(fallback.size), n_fallback=int(fallback.size))


def _values(lay: _Layout, rows: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Stamps ``(m,)`` int64 and the position, velocity and effort arrays ``(m, len)`` float64
    of the messages ``rows (m, L)`` of layout ``lay``. Positions are a copy of their own;
    velocities and efforts (which ingest does not use) stay read-only views of the payloads
    when their byte order is the machine's."""
    e = "<" if lay.little else ">"
    sec = rows[:, 4:8].view(e + "i4")[:, 0].astype(np.int64)
    nsec = rows[:, 8:12].view(e + "u4")[:, 0].astype(np.int64)
    arrs = [rows[:, off:off + 8 * c].view(e + "f8").astype(np.float64, copy=j == 0) if c else
            np.zeros((rows.shape[0], 0)) for j, (off, c) in enumerate(lay.arrays)]
    return sec * _NS + nsec, arrs


def _one_layout(block: MessageBlock) -> tuple[_Layout, np.ndarray] | None:
    """``(layout, rows (n, L))`` when every message has the first one's length and layout and
    the payloads lie at one stride (a view, no copy); None otherwise (the general path)."""
    lengths, offsets = block.lengths, block.offsets
    L = int(lengths[0])
    n = lengths.shape[0]
    step = int(offsets[1] - offsets[0]) if n > 1 else L
    if step < L or (n > 1 and not ((lengths == L).all() and (np.diff(offsets) == step).all())):
        return None
    rows = np.ndarray((n, L), np.uint8, block.data, int(offsets[0]), (step, 1))
    lay = _parse_layout(rows[0].tobytes())
    if lay is None:
        return None
    for a, b in lay.fixed_ranges():
        if not _equal_bytes(rows, rows[0], a, b).all():
            return None
    return lay, rows


def _fast_groups(block: MessageBlock, groups: list, todo: np.ndarray) -> None:
    """Fill ``groups`` with (message indices, layout, rows (m, L) uint8); mark the rest todo."""
    lengths, offsets, data = block.lengths, block.offsets, block.data
    n_layouts = 0
    for L in np.unique(lengths).tolist():
        idx = np.flatnonzero(lengths == L)
        starts = offsets[idx]
        step = int(starts[1] - starts[0]) if idx.size > 1 else L
        if step >= L and (idx.size < 3 or (np.diff(starts) == step).all()):  # a view, no copy
            rows = np.ndarray((idx.size, L), np.uint8, data, int(starts[0]), (step, 1))
        else:
            rows = data[starts[:, None] + np.arange(L)]
        left = np.ones(idx.size, dtype=bool)
        while left.any():
            r0 = int(np.argmax(left))
            lay = _parse_layout(rows[r0].tobytes()) if n_layouts < MAX_LAYOUTS else None
            if lay is None:
                todo[idx[left]] = True
                break
            n_layouts += 1
            cand = np.flatnonzero(left)
            sub = rows if cand.size == idx.size else rows[cand]
            same = np.ones(cand.size, dtype=bool)
            for a, b in lay.fixed_ranges():
                same &= _equal_bytes(sub, rows[r0], a, b)
            hit = cand[same]
            left[hit] = False
            groups.append((idx[hit], lay, rows[hit] if hit.size < idx.size else rows))


def _equal_bytes(rows: np.ndarray, row: np.ndarray, a: int, b: int) -> np.ndarray:
    """``(rows[:, a:b] == row[a:b]).all(axis=1)`` for uint8 ``rows (m, L)``, compared in words
    of 8, 4, 2 and 1 bytes (a byte-wise comparison costs several times more)."""
    same = np.ones(rows.shape[0], dtype=bool)
    n8 = (b - a) // 8
    if n8 > 1:
        eq = rows[:, a:a + 8 * n8].view("<u8") == row[a:a + 8 * n8].view("<u8")
        if not eq.all():  # the usual case (all equal) costs one flat reduction
            same &= eq.all(axis=1)
        a += 8 * n8
    for size, dtype in ((8, "<u8"), (4, "<u4"), (2, "<u2"), (1, "u1")):
        while b - a >= size:
            same &= rows[:, a:a + size].view(dtype)[:, 0] == row[a:a + size].view(dtype)[0]
            a += size
    return same


def _ros2_decoder(block: MessageBlock, path: str | Path):
    from mcap_ros2.decoder import DecoderFactory  # here: only the fallback needs it

    try:
        decoder = (DecoderFactory().decoder_for(block.channel.message_encoding, block.schema)
                   if block.schema is not None else None)
    except Exception as e:  # noqa: BLE001 - a schema text the ROS 2 parser rejects
        raise McapInputError(f"cannot parse the {JOINT_STATE_SCHEMA} schema ({_why(e)})",
                             path) from None
    if decoder is None:
        raise McapInputError(f"topic {block.topic!r}: schema encoding is not ros2msg", path)
    return decoder


def _runs(kind: np.ndarray, keys: list[tuple], per_key: dict[int, list], stamps: np.ndarray,
          log_time: np.ndarray) -> tuple[JointStateRun, ...]:
    """Split the messages into runs of one key; each run's arrays gathered from its groups."""
    n = kind.shape[0]
    if n == 0:
        return ()
    # Each key's values in message order: stack its pieces, sort by message index.
    stacked = {}
    for k, pieces in per_key.items():
        if len(pieces) == 1:  # one layout group: already in message order
            stacked[k] = pieces[0]
            continue
        idx = np.concatenate([p[0] for p in pieces])
        order = np.argsort(idx, kind="stable")
        arrs = [np.concatenate([p[1][j] for p in pieces])[order] for j in range(3)]
        stacked[k] = (idx[order], arrs)
    cuts = np.flatnonzero(kind[1:] != kind[:-1]) + 1
    bounds = [0, *cuts.tolist(), n]
    runs = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        k = int(kind[a])
        idx, arrs = stacked[k]
        i0 = int(np.searchsorted(idx, a))
        i1 = i0 + (b - a)
        whole = b - a == n
        runs.append(JointStateRun(keys[k][0], a, b, log_time if whole else log_time[a:b].copy(),
                                  stamps if whole else stamps[a:b].copy(),
                                  *(x if i1 - i0 == x.shape[0] else x[i0:i1] for x in arrs)))
    return tuple(runs)
