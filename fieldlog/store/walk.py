"""Walk an MCAP file record by record, verifying what it holds as it goes.

:func:`walk` is the one pass over a file's bytes that the reader, ``recover`` and ``redecode``
share.  It never trusts a length it has not checked against the file, and it says what does not
verify instead of handing it on (:class:`Damage` in :attr:`Scan.damage`):

* every chunk's CRC-32 of its decompressed records (the ``uncompressed_crc`` mcap's writer
  stores), its compression and sizes, and the number of messages it holds against the message
  index records that follow it: a chunk that fails is **not read** (its messages are not handed
  on), and the message index names the channels and the messages lost with it;
* every attachment's CRC-32;
* the structure: a record of an opcode MCAP does not define (or, in a fieldlog recording, one our
  writer never writes where it stands) is skipped and reported, and the message index records
  after it say what it held (a chunk whose opcode byte was changed);
* a record whose length runs past the end of the file ends the walk (what follows cannot be
  found): :attr:`Scan.stopped_at` says where.

MCAP specification: https://mcap.dev/spec (records, opcodes, CRCs).

Example
-------
>>> from fieldlog.store.walk import walk                   # doctest: +SKIP
>>> scan = walk("run.mcap.part")                            # doctest: +SKIP
>>> scan.chunks, [d.reason for d in scan.damage]            # doctest: +SKIP
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_ATTACHMENT, _OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
_U8_U64 = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<HIQQ")          # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQII")       # start, end, uncompressed size, uncompressed crc, compression length

#: a chunk claiming to decompress to more than this is damaged (ours close at 1 MiB)
MAX_CHUNK_BYTES = 1 << 30

# where each record may stand in a fieldlog recording (mcap's writer, chunked and indexed)
_DATA_SECTION = {_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_ATTACHMENT, _OP_METADATA, _OP_DATA_END}
_SUMMARY_SECTION = {_OP_SCHEMA, _OP_CHANNEL, _OP_CHUNK_INDEX, _OP_ATTACHMENT_INDEX, _OP_STATISTICS,
                    _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_FOOTER}


@dataclass
class Damage:
    """A part of a file that does not verify.

    Attributes
    ----------
    offset : int
        Byte offset of the record concerned.
    what : {"chunk", "record", "attachment", "index"}
        ``chunk``: a chunk's records (its messages are not read); ``record``: a record of an
        unexpected opcode or malformed (skipped); ``attachment``: an attachment (not kept);
        ``index``: a message index or summary that disagrees with the data (no data lost).
    reason : str
    start_ns, end_ns : int or None
        The log times the lost messages span (from the message index, else the chunk header).
    lost : dict
        Channel id -> messages lost, as the message index records after the damaged one list them.
    """

    offset: int
    what: str
    reason: str
    start_ns: int | None = None
    end_ns: int | None = None
    lost: dict[int, int] = field(default_factory=dict)

    @property
    def loses_data(self) -> bool:
        """Whether data are missing because of it (an index that disagrees loses none)."""
        return self.what != "index"

    @property
    def messages_lost(self) -> int:
        """Messages lost as far as the message index tells (0 when it does not)."""
        return sum(self.lost.values())

    def _cover(self, cid: int, n: int, t0: int | None, t1: int | None) -> None:
        self.lost[cid] = self.lost.get(cid, 0) + n
        if t0 is not None:
            self.start_ns = t0 if self.start_ns is None else min(self.start_ns, t0)
        if t1 is not None:
            self.end_ns = t1 if self.end_ns is None else max(self.end_ns, t1)


@dataclass
class Scan:
    """What one walk through a file found."""

    schemas: dict[int, tuple[str, str]] = field(default_factory=dict)     # id -> (name, encoding)
    schema_data: dict[int, bytes] = field(default_factory=dict)
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    first: dict[int, int] = field(default_factory=dict)
    last: dict[int, int] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    attachment_info: dict[str, tuple[str, int, int]] = field(default_factory=dict)   # name -> (media type, log, create time)
    chunks: int = 0                     # chunks read and verified
    chunk_offsets: list[int] = field(default_factory=list)   # their byte offsets
    damage: list[Damage] = field(default_factory=list)
    profile: str = ""
    complete: bool = False
    stopped_at: int | None = None       # byte offset of the first record that could not be read
    file_size: int = 0
    error: str | None = None

    @property
    def lost_data(self) -> bool:
        """Whether anything the file should hold was not read (damage or a lost tail)."""
        return self.stopped_at is not None or any(d.loses_data for d in self.damage)


class _CallbackFailed(Exception):
    """A caller's callback raised: its exception is the caller's, not damage of the file."""


def _read_str(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    if pos + 4 + n > len(buf):
        raise ValueError(f"a string of {n} bytes runs past its record")
    return bytes(buf[pos + 4:pos + 4 + n]).decode("utf-8", "replace"), pos + 4 + n


def _read_map(buf: bytes | memoryview, pos: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise ValueError(f"a map of {n} bytes runs past its record")
    pos += 4
    out: dict[str, str] = {}
    while pos < end:
        k, pos = _read_str(buf, pos)
        v, pos = _read_str(buf, pos)
        out[k] = v
    return out, end


def _decompress(compression: str, data: memoryview, size: int) -> bytes:
    """A chunk's records; every size is checked before anything is allocated."""
    if size > MAX_CHUNK_BYTES:
        raise ValueError(f"claims {size} bytes decompressed (more than {MAX_CHUNK_BYTES})")
    if compression == "":
        if len(data) != size:
            raise ValueError(f"holds {len(data)} bytes, its header says {size}")
        return bytes(data)
    if compression == "zstd":
        import zstandard

        declared = zstandard.frame_content_size(bytes(data[:18]))
        if declared >= 0 and declared != size:
            raise ValueError(f"its zstd frame holds {declared} bytes, the chunk header says {size}")
        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        declared = int(lz4.frame.get_frame_info(bytes(data[:32])).get("content_size") or 0)
        if declared and declared != size:
            raise ValueError(f"its lz4 frame holds {declared} bytes, the chunk header says {size}")
        return lz4.frame.decompress(bytes(data))
    raise ValueError(f"unsupported chunk compression {compression[:40]!r}")


def _chunk_parts(body: bytes) -> tuple[int, int, int, int, str, memoryview]:
    """A chunk record's fields (start, end, uncompressed size and CRC, compression, data), checked."""
    start, end, usize, crc, clen = _CHUNK_HEAD.unpack_from(body, 0)
    pos = _CHUNK_HEAD.size
    if pos + clen + 8 > len(body):
        raise ValueError("the chunk's compression name runs past the record")
    compression = bytes(body[pos:pos + clen]).decode("utf-8", "replace")
    pos += clen
    (dlen,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    if pos + dlen > len(body):
        raise ValueError(f"the chunk's data ({dlen} bytes) run past the record")
    return start, end, usize, crc, compression, memoryview(body)[pos:pos + dlen]


def _message_index(body: bytes) -> tuple[int, int, int | None, int | None]:
    """A message index record: (channel id, entries, first and last log time); ValueError if malformed."""
    if len(body) < 6:
        raise ValueError("a message index shorter than its header")
    cid, nbytes = struct.unpack_from("<HI", body, 0)
    if len(body) != 6 + nbytes or nbytes % 16:
        raise ValueError("a message index whose length does not match its entries")
    n = nbytes // 16
    if n == 0:
        return cid, 0, None, None
    times = np.frombuffer(body, dtype="<u8", count=2 * n, offset=6)[0::2]
    return cid, n, int(times.min()), int(times.max())


def _attachment(body: bytes) -> tuple[str, bytes, str, int, int]:
    """An attachment record (name, data, media type, log time, create time); ValueError if its CRC fails."""
    log_time, create_time = struct.unpack_from("<QQ", body, 0)
    name, pos = _read_str(body, 16)
    media, pos = _read_str(body, pos)
    (n,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    if pos + n + 4 > len(body):
        raise ValueError(f"attachment data ({n} bytes) run past the record")
    data = bytes(body[pos:pos + n])
    (crc,) = struct.unpack_from("<I", body, pos + n)
    if crc and zlib.crc32(memoryview(body)[:pos + n]) != crc:
        raise ValueError(f"attachment {name[:60]!r}: CRC-32 mismatch")
    return name, data, media, log_time, create_time


class _Group:
    """A chunk (or a skipped record) and the message index records after it."""

    def __init__(self, offset: int, damage: Damage | None, walked: int, t0: int, t1: int) -> None:
        self.offset = offset
        self.damage = damage
        self.walked = walked           # messages read from the chunk (when it verified)
        self.indexed = 0               # entries of the message index records after it
        self.has_index = False
        self.t0, self.t1 = t0, t1

    def index(self, cid: int, n: int, t0: int | None, t1: int | None) -> None:
        self.has_index = True
        self.indexed += n
        if self.damage is not None:
            self.damage._cover(cid, n, t0, t1)

    def close(self, scan: Scan) -> None:
        d = self.damage
        if d is not None:
            if d.start_ns is None and self.t0 is not None:
                d.start_ns, d.end_ns = self.t0, self.t1
            return
        if self.has_index and self.indexed != self.walked:
            scan.damage.append(Damage(self.offset, "index", f"the chunk holds {self.walked} messages, the message "
                                      f"index after it lists {self.indexed}", self.t0, self.t1))


def _read_record(f: Any, start: int, file_size: int) -> tuple[int, bytes, bytes] | None:
    """The next record at ``start``: (opcode, 9-byte head, body), None at the end of the file.

    Raises EOFError when the file ends inside it; its length is checked against the bytes left
    before anything is allocated for it.
    """
    head = f.read(9)
    if not head:
        return None
    if len(head) < 9:
        raise EOFError("the file ends inside a record header")
    op, length = _U8_U64.unpack(head)
    if length > file_size - start - 9:
        raise EOFError(f"a record (opcode 0x{op:02x}) claims {length} bytes, more than the "
                       f"{file_size - start - 9} left in the file")
    body = f.read(length)
    if len(body) < length:
        raise EOFError(f"the file ends inside a record (opcode 0x{op:02x}, {len(body)} of {length} bytes)")
    return op, head, body


def walk(path: str | os.PathLike[str], on_message: Callable[..., None] | None = None,
         want: set[int] | None = None, scan: Scan | None = None, count: bool = True,
         on_metadata: Callable[[str, dict[str, str]], None] | None = None,
         on_attachment: Callable[[str, bytes, str, int], None] | None = None,
         strict: bool | None = None) -> Scan:
    """Walk every record of an MCAP file in file order, chunks decompressed and verified.

    ``on_message(channel_id, log_time_ns, payload, sequence, publish_time_ns)`` is called for
    messages of the channels in ``want`` (all when None), of verified chunks only.  ``scan``
    (optional) is filled as the walk goes, so callbacks can look up the schemas and channels seen
    so far (recover uses it).  ``count`` gathers per-channel message counts and time ranges of
    what was read.  ``on_metadata(name, values)`` and ``on_attachment(name, data, media_type,
    log_time_ns)`` are called for each metadata record and verified attachment, in file order.
    ``strict`` (default: when the header's profile is ``fieldlog``) also refuses records our
    writer never writes where they stand.

    Returns what was found, what did not verify (:attr:`Scan.damage`) and where the walk stopped;
    never raises on damage of the file.  An exception of a callback is raised as it is.
    """
    scan = Scan() if scan is None else scan
    p = Path(path)
    scan.file_size = p.stat().st_size
    group: _Group | None = None
    with open(p, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            scan.stopped_at, scan.error = 0, "the MCAP magic is missing"
            return scan
        last_good = len(MAGIC)
        in_summary = False
        try:
            while True:
                start = f.tell()
                rec = _read_record(f, start, scan.file_size)
                if rec is None:
                    break                      # clean end of data without a footer: unfinished file
                op, head, body = rec
                if op != _OP_MESSAGE_INDEX and group is not None:
                    group.close(scan)
                    group = None
                if start == len(MAGIC):
                    if op == _OP_HEADER:
                        scan.profile = _read_str(body, 0)[0]
                        if strict is None:
                            strict = scan.profile == "fieldlog"
                    else:
                        d = Damage(start, "record", f"the file does not begin with a header record (opcode 0x{op:02x})")
                        scan.damage.append(d)
                        group = _Group(start, d, 0, None, None)
                elif op == _OP_HEADER or op == 0 or (strict and op not in (
                        _SUMMARY_SECTION if in_summary else _DATA_SECTION)):
                    d = Damage(start, "record", f"a record of opcode 0x{op:02x} where a recording has none")
                    scan.damage.append(d)
                    group = _Group(start, d, 0, None, None)      # the message index after it tells what it held
                elif op == _OP_CHUNK:
                    group = _chunk(body, start, scan, on_message, want, count)
                elif op == _OP_MESSAGE_INDEX:
                    try:
                        cid, n, t0, t1 = _message_index(body)
                    except ValueError as exc:
                        d = Damage(start, "record", str(exc))
                        scan.damage.append(d)
                        group = _Group(start, d, 0, None, None)
                    else:
                        if group is None:
                            if strict:
                                d = Damage(start, "chunk", "a message index with no chunk before it: a chunk was lost")
                                scan.damage.append(d)
                                group = _Group(start, d, 0, None, None)
                        if group is not None:
                            group.index(cid, n, t0, t1)
                elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_METADATA, _OP_ATTACHMENT):
                    group = _top_level(op, head, body, start, scan, on_message, want, count, on_metadata,
                                       on_attachment)
                elif op == _OP_DATA_END:
                    in_summary = True
                last_good = f.tell()
                if op == _OP_FOOTER:
                    scan.complete = f.read(len(MAGIC)) == MAGIC
                    if not scan.complete:
                        scan.error = "the closing magic after the footer is missing"
                    break
        except _CallbackFailed as exc:
            raise exc.__cause__ from None      # type: ignore[misc]
        except Exception as exc:  # damaged bytes fail in many ways (struct, EOF, unicode, values)
            scan.stopped_at = last_good
            scan.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    if group is not None:
        group.close(scan)
    if not scan.complete and scan.stopped_at is None and last_good < scan.file_size:
        scan.stopped_at = last_good
    return scan


def _top_level(op: int, head: bytes, body: bytes, start: int, scan: Scan, on_message: Callable[..., None] | None,
               want: set[int] | None, count: bool, on_metadata: Callable[..., None] | None,
               on_attachment: Callable[..., None] | None) -> _Group | None:
    """A schema, channel, message, metadata or attachment record outside chunks.  One that does not
    parse is skipped as damage (its length is sound: the walk goes on); the message index records
    after it then say what it held (a chunk whose opcode byte was changed)."""
    try:
        if op == _OP_METADATA:
            name, q = _read_str(body, 0)
            meta, _ = _read_map(body, q)
            scan.metadata[name] = meta
            if on_metadata is not None:
                _call(on_metadata, name, dict(meta))
        elif op == _OP_ATTACHMENT:
            name, data, media, log_time, create_time = _attachment(body)
            scan.attachments[name] = data
            scan.attachment_info[name] = (media, log_time, create_time)
            if on_attachment is not None:
                _call(on_attachment, name, data, media, log_time)
        else:
            _walk_records(memoryview(head + body), scan, on_message, want, count)
        return None
    except (ValueError, struct.error) as exc:
        what = "attachment" if op == _OP_ATTACHMENT else "record"
        d = Damage(start, what, f"a record of opcode 0x{op:02x} does not parse ({exc}): not kept")
        scan.damage.append(d)
        return _Group(start, d, 0, None, None)


def _call(fn: Callable[..., None], *args: Any) -> None:
    try:
        fn(*args)
    except BaseException as exc:
        raise _CallbackFailed() from exc


def _chunk(body: bytes, start: int, scan: Scan, on_message: Callable[..., None] | None, want: set[int] | None,
           count: bool) -> _Group:
    """Verify one chunk and walk its records if it verifies; the group its message index joins."""
    try:
        t0, t1, usize, crc, compression, data = _chunk_parts(body)
    except (ValueError, struct.error) as exc:
        d = Damage(start, "chunk", f"the chunk record is malformed ({exc})")
        scan.damage.append(d)
        return _Group(start, d, 0, None, None)
    try:
        buf = _decompress(compression, data, usize)
        if len(buf) != usize:
            raise ValueError(f"decompresses to {len(buf)} bytes, its header says {usize}")
    except Exception as exc:  # zstd/lz4 raise their own types on damaged frames
        d = Damage(start, "chunk", f"the chunk cannot be decompressed ({type(exc).__name__}: {exc})")
        scan.damage.append(d)
        return _Group(start, d, 0, t0, t1)
    if crc:
        got = zlib.crc32(buf)
        if got != crc:
            d = Damage(start, "chunk", f"CRC-32 mismatch (stored 0x{crc:08x}, computed 0x{got:08x})")
            scan.damage.append(d)
            return _Group(start, d, 0, t0, t1)
    view = memoryview(buf)
    if not crc:
        # an unverifiable chunk (a writer without CRCs): hand on nothing unless its records parse
        try:
            _walk_records(view, Scan(), None, set(), False)
        except (ValueError, struct.error) as exc:
            d = Damage(start, "chunk", f"the chunk's records are malformed ({exc})")
            scan.damage.append(d)
            return _Group(start, d, 0, t0, t1)
    try:
        walked = _walk_records(view, scan, on_message, want, count)
    except (ValueError, struct.error) as exc:
        # verified bytes that do not parse: what the writer wrote is malformed
        d = Damage(start, "chunk", f"the chunk's records are malformed ({exc})")
        scan.damage.append(d)
        return _Group(start, d, 0, t0, t1)
    scan.chunks += 1
    scan.chunk_offsets.append(start)
    return _Group(start, None, walked, t0, t1)


def _walk_records(buf: memoryview, scan: Scan, on_message: Callable[..., None] | None,
                  want: set[int] | None, count: bool = True) -> int:
    """Walk the records of a chunk (or one top-level record); returns the messages in it."""
    pos, end = 0, len(buf)
    counts, first, last = scan.counts, scan.first, scan.last
    messages = 0
    while pos < end:
        op, length = _U8_U64.unpack_from(buf, pos)
        body = pos + 9
        nxt = body + length
        if nxt > end:
            raise ValueError("a record runs past the end of its chunk")
        if op == _OP_MESSAGE:
            if length < _MSG_HEAD.size:
                raise ValueError("a message shorter than its header")
            cid, seq, t, pub = _MSG_HEAD.unpack_from(buf, body)
            messages += 1
            if count:
                counts[cid] = counts.get(cid, 0) + 1
                if cid not in first or t < first[cid]:
                    first[cid] = t
                if cid not in last or t > last[cid]:
                    last[cid] = t
            if on_message is not None and (want is None or cid in want):
                try:
                    on_message(cid, t, buf[body + 22:nxt], seq, pub)
                except BaseException as exc:
                    raise _CallbackFailed() from exc
        elif op == _OP_SCHEMA:
            rec = buf[body:nxt]
            (sid,) = struct.unpack_from("<H", rec, 0)
            name, q = _read_str(rec, 2)
            enc, q = _read_str(rec, q)
            (n,) = struct.unpack_from("<I", rec, q)
            if q + 4 + n > len(rec):
                raise ValueError("a schema's data run past its record")
            scan.schemas[sid] = (name, enc)
            scan.schema_data[sid] = bytes(rec[q + 4:q + 4 + n])
        elif op == _OP_CHANNEL:
            rec = buf[body:nxt]
            cid, sid = struct.unpack_from("<HH", rec, 0)
            topic, q = _read_str(rec, 4)
            enc, q = _read_str(rec, q)
            meta, q = _read_map(rec, q)
            scan.channels.setdefault(cid, {"topic": topic, "schema_id": sid, "encoding": enc, "metadata": meta})
        pos = nxt
    return messages
