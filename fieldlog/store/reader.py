"""Read a recording: ``fieldlog.open(path) -> Recording``.

A :class:`Recording` reads indexed files through their summary, and unindexed or truncated
files (a ``.part`` left by a crash) by walking their records up to the first damaged one:
it returns what is complete and says what was not (:attr:`Recording.complete`,
:attr:`Recording.problems`); it never returns silently empty.  Foreign MCAP files (ROS 2,
other writers) open far enough to list their channels and message counts.

Decoding is vectorised: chunks are decompressed whole, and each signal block's samples come
out with one ``np.frombuffer`` into a preallocated array (a Python loop runs per block, never
per sample).

Example
-------
>>> import fieldlog                                           # doctest: +SKIP
>>> rec = fieldlog.open("recordings/demo/runs/y_vibration-1.mcap")   # doctest: +SKIP
>>> rec.signals("force")["draft_N"].mean()                    # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
import struct
from functools import cached_property
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from fieldlog.errors import RecordingError, clip
from fieldlog.store import layout as L
from fieldlog.store.arrays import CanFrameArrays, ChannelInfo, SignalArrays
from fieldlog.store.integrity import IndexInfo, describe, missing_chunks, read_index, summary_crc_ok
from fieldlog.store.payload import can_columns, log_level
from fieldlog.store.walk import MAGIC, Damage, Scan, walk  # noqa: F401  (walk: the one pass over a file)


# ---------------------------------------------------------------------------- low-level walking
def _sample_times(t0s: np.ndarray, periods: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Times (int64 ns) of every sample of blocks starting at ``t0s`` with their periods and counts."""
    total = int(counts.sum())
    if counts.size and np.all(counts == counts[0]) and np.all(periods == periods[0]):
        # the usual case: equal blocks on one clock -> one broadcast add
        local = np.rint(np.arange(counts[0]) * periods[0]).astype(np.int64)
        return (t0s[:, None] + local[None, :]).reshape(-1)
    out = np.empty(total, dtype=np.int64)
    pos = 0
    for t0, period, n in zip(t0s.tolist(), periods.tolist(), counts.tolist()):
        out[pos:pos + n] = np.rint(np.arange(n) * period).astype(np.int64) + t0
        pos += n
    return out


# ---------------------------------------------------------------------------- the Recording
class Recording:
    """One run, read from an MCAP file (see :func:`open_recording`)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise RecordingError("no such recording", path=self.path)
        if self.path.is_dir():
            raise RecordingError("is a folder, not a recording", path=self.path)
        with open(self.path, "rb") as f:
            head = f.read(len(MAGIC))
        if head != MAGIC:
            what = "empty file" if not head else "not an MCAP file (the MCAP magic is missing)"
            raise RecordingError(what, path=self.path)
        self.problems: list[str] = []
        #: what did not verify (chunks, records, attachments, the index), as walks and checks find it
        self.damage: list[Damage] = []
        self._cache: dict[str, Any] = {}
        self._index: IndexInfo | None = None
        self._verified = False
        if not self._open_summary():
            self._open_scan()
        self.devices: list[str] = [d for c in self.channels if (d := L.device_of_topic(c.topic)) is not None
                                   and c.schema == "fieldlog.SignalBlock"]

    # -- opening ---------------------------------------------------------------------------------
    def _open_summary(self) -> bool:
        """Indexed, complete file: everything from the summary section, checked against its indexes."""
        from mcap.reader import make_reader

        size = self.path.stat().st_size
        try:
            crc_problem = summary_crc_ok(self.path, size)
        except (OSError, struct.error, ValueError):
            return False                      # no footer: an unfinished or cut file
        if crc_problem is not None:
            self.problems.append(f"{crc_problem}: the summary is not used, the file was read by a full scan")
            return False
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f)
                summary = reader.get_summary()
                if summary is None or summary.statistics is None:
                    return False
                meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
                atts = {a.name: a.data for a in reader.iter_attachments()}
                header = reader.get_header()
        except Exception:  # a summary that does not parse: read the file by a scan
            return False
        stats = summary.statistics
        self.complete = True
        self.profile = header.profile
        self.meta = meta
        self.attachments = atts
        self.chunks = len(summary.chunk_indexes)
        self._index = read_index(self.path, size, summary.chunk_indexes, stats)
        first, last = self._index.first, self._index.last
        self.channels = [
            ChannelInfo(id=c.id, topic=c.topic,
                        schema=summary.schemas[c.schema_id].name if c.schema_id in summary.schemas else "",
                        encoding=c.message_encoding, messages=int(stats.channel_message_counts.get(c.id, 0)),
                        metadata=dict(c.metadata), first_ns=first.get(c.id), last_ns=last.get(c.id))
            for c in summary.channels.values()]
        self._t_range = (stats.message_start_time, stats.message_end_time) if stats.message_count else (0, 0)
        self._note(self._index.damage)
        return True

    def _open_scan(self) -> None:
        """Unindexed or damaged file: one walk through it."""
        scan = walk(self.path)
        self.complete = scan.complete
        self.profile = scan.profile
        self.meta = scan.metadata
        self.attachments = scan.attachments
        self.chunks = scan.chunks
        self.channels = [
            ChannelInfo(id=cid, topic=c["topic"], schema=scan.schemas.get(c["schema_id"], ("", ""))[0],
                        encoding=c["encoding"], messages=scan.counts.get(cid, 0), metadata=c["metadata"],
                        first_ns=scan.first.get(cid), last_ns=scan.last.get(cid))
            for cid, c in sorted(scan.channels.items())]
        times = [t for t in scan.first.values()] + [t for t in scan.last.values()]
        self._t_range = (min(times), max(times)) if times else (0, 0)
        self._verified = True
        if not scan.complete:
            if scan.stopped_at is not None:
                lost = scan.file_size - scan.stopped_at
                self.problems.append(
                    f"the file is damaged or was cut at byte {scan.stopped_at} of {scan.file_size} "
                    f"({lost} bytes unreadable: {scan.error}); read {scan.chunks} complete chunks. "
                    f"Run 'fieldlog recover {self.path}' for an indexed copy")
            else:
                self.problems.append("the file has no summary and no footer (not closed): it was not finished")
        else:
            self.problems.append("the file has no summary section (unindexed); it was read by a full scan")
        self._note(scan.damage)
        if not self.channels:
            raise RecordingError(f"nothing readable in the recording ({'; '.join(self.problems)})", path=self.path)

    def _note(self, damage: list[Damage]) -> None:
        """Add what did not verify to :attr:`damage` and :attr:`problems` (once each); the file is then
        not complete."""
        known = {(d.offset, d.what, d.reason) for d in self.damage}
        topics = {c.id: c.topic for c in self.channels} if hasattr(self, "channels") else {}
        for d in damage:
            if (d.offset, d.what, d.reason) in known:
                continue
            known.add((d.offset, d.what, d.reason))
            self.damage.append(d)
            self.complete = False
            self.problems.append(describe(d, topics, int(self._t_range[0]) if hasattr(self, "_t_range") else 0))

    def verify(self) -> dict[str, Any]:
        """Read every chunk (CRC-32, sizes, counts against the message index and the summary) and say
        what does not verify.

        Returns the document of ``fieldlog info --verify``: ``{"ok", "chunks_verified",
        "chunks_damaged", "messages_verified", "messages_lost", "channels": [{"topic", "summary",
        "verified"}], "problems"}``; :attr:`complete` and :attr:`problems` are updated.
        """
        scan = self._walk(None, set(), count=True)
        stated = {c.id: c.messages for c in self.channels}
        channels = [{"topic": c.topic, "summary": c.messages, "verified": int(scan.counts.get(c.id, 0))}
                    for c in self.channels]
        if self._index is not None and not self.damage and any(scan.counts.get(k, 0) != v for k, v in stated.items()):
            self._note([Damage(0, "index", "the messages read disagree with the summary's counts")])
        return {"ok": not self.damage and scan.stopped_at is None and self.complete,
                "chunks_verified": scan.chunks, "chunks_damaged": sum(d.what == "chunk" for d in self.damage),
                "messages_verified": sum(scan.counts.values()),
                "messages_lost": sum(d.messages_lost for d in self.damage), "channels": channels,
                "problems": list(self.problems)}

    # -- overview ----------------------------------------------------------------------------------
    @property
    def run(self) -> dict[str, str]:
        """The ``run`` metadata record (treatment, replicate, ...); empty if the file has none."""
        return self.meta.get(L.META_RUN, {})

    @property
    def start_ns(self) -> int:
        """The run start: ``run.start_ns`` metadata if present, else the first message's log time."""
        v = self.run.get("start_ns")
        if v is not None:
            try:
                return int(v)
            except ValueError:
                pass
        return int(self._t_range[0])

    @property
    def end_ns(self) -> int:
        return int(self._t_range[1])

    @property
    def duration_s(self) -> float:
        return max(0.0, (self.end_ns - self.start_ns) / 1e9)

    @property
    def is_fieldlog(self) -> bool:
        """True for recordings in fieldlog's layout (not foreign MCAP files)."""
        return self.profile == L.PROFILE or any(c.schema.startswith("fieldlog.") for c in self.channels)

    def channel(self, topic: str) -> ChannelInfo:
        for c in self.channels:
            if c.topic == topic:
                return c
        raise RecordingError(f"no channel {topic!r} (channels: {', '.join(c.topic for c in self.channels)})",
                             path=self.path)

    def has(self, topic: str) -> bool:
        return any(c.topic == topic for c in self.channels)

    def __repr__(self) -> str:
        state = "complete" if self.complete else "INCOMPLETE"
        return f"<Recording {self.path.name}: {len(self.channels)} channels, {self.duration_s:.1f} s, {state}>"

    # -- message access ------------------------------------------------------------------------------
    def _walk(self, take: Callable[..., None] | None, want: set[int], count: bool = False) -> Scan:
        """One walk through the file: every chunk is verified on the way (a damaged one is not read);
        what does not verify, and chunks the summary lists that the walk did not meet, become
        problems."""
        scan = walk(self.path, take, want, count=count)
        found = list(scan.damage)
        if self._index is not None:
            found += missing_chunks(self._index, scan.chunk_offsets, scan.damage)
        if scan.stopped_at is not None and self._index is not None:
            found.append(Damage(scan.stopped_at, "record", f"reading stopped early ({scan.error}); the rest of "
                                "the file is not read"))
        self._note(found)
        self._verified = True
        return scan

    def _walk_data(self, take: Callable[..., None], want: set[int]) -> None:
        """Walk the file for the messages of ``want`` (see :meth:`_walk`)."""
        self._walk(take, want)

    def _undecodable(self, channel: int | str, t_ns: int, exc: BaseException) -> None:
        """A message that does not decode: skipped, counted per channel, and a problem."""
        topic = channel if isinstance(channel, str) else next((c.topic for c in self.channels if c.id == channel),
                                                              f"#{channel}")
        bad = self._cache.setdefault("undecodable", {})
        first = topic not in bad
        bad[topic] = bad.get(topic, 0) + 1
        if first:
            self.complete = False
            self.problems.append(f"a message on {topic} at t {(t_ns - self.start_ns) / 1e9:.3f} s does not decode "
                                 f"({type(exc).__name__}: {clip(str(exc))}): skipped (and any others on it)")

    def _decoded(self, cls: Any, channel: int | str, payloads: list[tuple[int, bytes]]) -> list[Any]:
        """The messages of ``payloads`` that decode as ``cls``; the others are skipped (see :meth:`_undecodable`)."""
        from google.protobuf.message import DecodeError

        out = []
        for t, d in payloads:
            try:
                out.append(cls.FromString(d))
            except (DecodeError, ValueError) as exc:
                self._undecodable(channel, t, exc)
        return out

    def _meta_json(self, ch: ChannelInfo, key: str, default: Any) -> Any:
        """A JSON entry of a channel's metadata (``channel_names``, ``units``, ``sample_dtypes``)."""
        raw = ch.metadata.get(key)
        if raw is None:
            return default
        try:
            return json.loads(raw)
        except ValueError:
            raise RecordingError(f"channel {ch.topic}: metadata {key} is not JSON ({clip(raw)!r})",
                                 path=self.path) from None

    def _payloads(self, topics: list[str]) -> dict[int, list[tuple[int, bytes]]]:
        """(log_time, payload) of every message on the given topics, in file order."""
        ids = {c.id: c.topic for c in self.channels if c.topic in topics}
        out: dict[int, list[tuple[int, bytes]]] = {cid: [] for cid in ids}
        if ids:
            self._walk_data(lambda cid, t, payload, *_: out[cid].append((t, bytes(payload))), set(ids))
        return out

    def _light(self) -> dict[str, list[tuple[int, bytes]]]:
        """Markers, GNSS, status and log payloads, read together once."""
        if "light" not in self._cache:
            self.load([], light=True)
        return self._cache.get("light", {})

    LIGHT_TOPICS = (L.TOPIC_MARKERS, L.TOPIC_GNSS_FIX, L.TOPIC_GNSS_MOTION, L.TOPIC_STATUS, L.TOPIC_LOG)

    def load(self, devices: list[str] | None = None, light: bool = True) -> "Recording":
        """Read the samples of ``devices`` (default: all) and, with ``light``, the markers, GNSS,
        status and log, in **one** walk through the file (instead of one per device); returns self.

        Consumers that need most of a run (compare, view) call this first.
        """
        from fieldlog.store.schemas.fieldlog_pb2 import SignalBlock

        devices = [d for d in (self.devices if devices is None else devices) if f"arrays:{d}" not in self._cache]
        channels = {self._device_channel(d).id: d for d in devices}
        blocks: dict[int, list[Any]] = {cid: [] for cid in channels}
        want = set(channels)
        light_ids: dict[int, str] = {}
        if light and "light" not in self._cache:
            light_ids = {c.id: c.topic for c in self.channels if c.topic in self.LIGHT_TOPICS}
            want |= set(light_ids)
        light_payloads: dict[str, list[tuple[int, bytes]]] = {t: [] for t in light_ids.values()}
        if not want:
            return self
        parse = SignalBlock.FromString
        from google.protobuf.message import DecodeError

        def take(cid: int, t: int, payload: memoryview, *_: int) -> None:
            if cid in blocks:
                # parse straight from the decompressed chunk: one copy of the samples, no intermediate bytes
                try:
                    blocks[cid].append(parse(payload))
                except (DecodeError, ValueError) as exc:
                    self._undecodable(cid, t, exc)
            else:
                light_payloads[light_ids[cid]].append((t, bytes(payload)))

        self._walk_data(take, want)
        for cid, dev in channels.items():
            self._cache[f"arrays:{dev}"] = self._assemble(dev, blocks.pop(cid))
        if light_ids:
            self._cache["light"] = light_payloads
        return self

    def arrays(self, device: str) -> SignalArrays:
        """Decoded samples of ``device`` as numpy arrays (see :class:`SignalArrays`)."""
        key = f"arrays:{device}"
        if key not in self._cache:
            self.load([device], light=False)
        return self._cache[key]

    def _assemble(self, device: str, blocks: list[Any]) -> SignalArrays:
        """One device's parsed SignalBlocks -> SignalArrays (one frombuffer per block, no loop per sample)."""
        ch = self._device_channel(device)
        names = self._meta_json(ch, "channel_names", [])
        units = self._meta_json(ch, "units", [])
        try:
            fs = float(ch.metadata.get("nominal_fs_Hz", "nan"))
        except ValueError:
            raise RecordingError(f"device {device!r}: nominal_fs_Hz {clip(ch.metadata['nominal_fs_Hz'])!r} is not a "
                                 "number", path=self.path) from None
        n_ch = len(names) if names else (blocks[0].n_channels if blocks else 0)
        nb = len(blocks)
        counts = np.fromiter((b.n_samples for b in blocks), dtype=np.int64, count=nb)
        t0s = np.fromiter((b.t0_ns for b in blocks), dtype=np.int64, count=nb)
        periods = np.fromiter((b.period_ns for b in blocks), dtype=np.float64, count=nb)
        firsts = np.fromiter((b.first_index for b in blocks), dtype=np.uint64, count=nb)
        types = self._meta_json(ch, "sample_dtypes", None) or [L.DT_SAMPLE.str] * n_ch
        try:
            dt = L.block_dtype(types, n_ch)
        except (ValueError, TypeError) as exc:
            raise RecordingError(f"device {device!r}: {clip(str(exc))}", path=self.path) from None
        mixed = dt.names is not None
        per = dt.itemsize if mixed else dt.itemsize * n_ch          # bytes of one sample
        sizes = np.fromiter((len(b.samples) for b in blocks), dtype=np.int64, count=nb)
        chans = np.fromiter((b.n_channels for b in blocks), dtype=np.int64, count=nb)
        bad = np.flatnonzero((sizes != per * counts) | (chans != n_ch) | (counts < 0) | ~np.isfinite(periods)
                             | (periods <= 0))
        if bad.size:                              # checked before anything is allocated for them
            k = int(bad[0])
            b = blocks[k]
            raise RecordingError(f"signal block {k} of {device!r} is malformed ({b.n_samples} samples x "
                                 f"{b.n_channels} channels in {len(b.samples)} bytes, period {b.period_ns} ns)",
                                 path=self.path, frame=k)
        total = int(counts.sum())
        store = np.empty(total, dtype=dt) if mixed else np.empty((total, n_ch), dtype=dt)
        flat = store if mixed else store.reshape(-1)
        pos = 0
        for k, b in enumerate(blocks):
            n_k = int(counts[k])
            m = n_k if mixed else n_k * n_ch
            flat[pos:pos + m] = np.frombuffer(b.samples, dtype=dt)
            blocks[k] = None  # free as we go: keeps peak memory low
            pos += m
        t_ns = _sample_times(t0s, periods, counts)
        if not names:
            names = [f"ch{i}" for i in range(n_ch)]
            units = [""] * n_ch
        if mixed:
            common = np.result_type(*[dt[f] for f in dt.names])
            values = np.empty((total, n_ch), dtype=common)
            for j, f in enumerate(dt.names):
                values[:, j] = store[f]
            return SignalArrays(device, t_ns, values, names, units, fs, self.start_ns, firsts, counts, types, store)
        return SignalArrays(device, t_ns, store, names, units, fs, self.start_ns, firsts, counts, types)

    def _device_channel(self, device: str) -> ChannelInfo:
        if self.has(L.signals_topic(device)):
            return self.channel(L.signals_topic(device))
        raise RecordingError(f"no device {device!r} in the recording (devices: {', '.join(self.devices) or 'none'})",
                             path=self.path)

    def signals(self, device: str) -> pd.DataFrame:
        """Decoded samples of ``device`` as a DataFrame: index ``time_s`` (s from the run start), one column per channel.

        ``df.attrs`` holds ``fs_Hz``, ``units`` (column -> unit) and ``device``.
        """
        a = self.arrays(device)
        index = pd.Index(a.t_s, name="time_s")
        if a.records is not None:                # each channel in its own type
            df = pd.DataFrame({n: a.column(n) for n in a.names}, index=index, copy=False)
        else:
            df = pd.DataFrame(a.values, columns=a.names, index=index, copy=False)
        df.attrs.update({"fs_Hz": a.fs_Hz, "units": dict(zip(a.names, a.units)), "device": device})
        return df

    def can_frames(self, bus: str) -> CanFrameArrays:
        """Raw CAN frames of ``bus`` (topic ``/can/<bus>/frames``) as arrays."""
        from fieldlog.store.schemas.fieldlog_pb2 import CanFrames

        ch = self.channel(L.can_topic(bus))
        msgs = self._decoded(CanFrames, ch.id, self._payloads([ch.topic])[ch.id])
        columns = [can_columns(m, f"CAN batch {k} of bus {bus!r}") for k, m in enumerate(msgs)]
        n = sum(m.count for m in msgs)
        t = np.empty(n, np.int64)
        ids = np.empty(n, np.uint32)
        flags = np.empty(n, np.uint8)
        dlc = np.empty(n, np.uint8)
        data = np.zeros((n, 64), np.uint8)
        pos = 0
        for k, m in enumerate(msgs):
            c = m.count
            t[pos:pos + c], ids[pos:pos + c], flags[pos:pos + c], dlc[pos:pos + c] = columns[k]
            # a remote frame's dlc is the requested length: it carries no payload
            d = np.where(flags[pos:pos + c] & L.FLAG_REMOTE, 0, dlc[pos:pos + c]).astype(np.int64)
            raw = np.frombuffer(m.data, L.DT_U8)
            if raw.size != int(d.sum(dtype=np.int64)):
                raise RecordingError(f"CAN batch {k} of bus {bus!r}: payload size does not match the lengths",
                                     path=self.path, frame=k)
            if c:
                # scatter the concatenated payloads into the padded matrix without a per-frame loop
                starts = np.concatenate(([0], np.cumsum(d[:-1])))
                rows = np.repeat(np.arange(c), d)
                cols = np.arange(raw.size) - np.repeat(starts, d)
                data[pos + rows, cols] = raw
            pos += c
        return CanFrameArrays(bus, t, ids, flags, dlc, data)

    @property
    def can_buses(self) -> list[str]:
        return [c.topic[len(L.CAN_PREFIX):-len("/frames")] for c in self.channels
                if c.topic.startswith(L.CAN_PREFIX) and c.topic.endswith("/frames")]

    @property
    def serial_ports(self) -> list[str]:
        return [c.topic[len(L.SERIAL_PREFIX):-len("/bytes")] for c in self.channels
                if c.topic.startswith(L.SERIAL_PREFIX) and c.topic.endswith("/bytes")]

    def serial_bytes(self, port: str) -> tuple[np.ndarray, np.ndarray, bytes]:
        """Raw serial chunks of ``port``: (host times ns, stream offsets, all bytes concatenated)."""
        from fieldlog.store.schemas.fieldlog_pb2 import SerialChunk

        ch = self.channel(L.serial_topic(port))
        msgs = self._decoded(SerialChunk, ch.id, self._payloads([ch.topic])[ch.id])
        t = np.fromiter((m.t_ns for m in msgs), np.int64, len(msgs))
        off = np.fromiter((m.offset for m in msgs), np.int64, len(msgs))
        return t, off, b"".join(m.data for m in msgs)

    # -- light channels ------------------------------------------------------------------------------
    @cached_property
    def markers(self) -> pd.DataFrame:
        """Markers: time_s (s from the run start), t_ns, kind, label, source, end_s (NaN for instants), sorted by time."""
        from fieldlog.store.schemas.fieldlog_pb2 import Marker

        rows = []
        for m in self._decoded(Marker, L.TOPIC_MARKERS, self._light().get(L.TOPIC_MARKERS, [])):
            rows.append({"time_s": (m.t_ns - self.start_ns) / 1e9, "t_ns": m.t_ns, "kind": m.kind, "label": m.label,
                         "source": m.source, "end_s": (m.end_ns - self.start_ns) / 1e9 if m.end_ns else np.nan})
        df = pd.DataFrame(rows, columns=["time_s", "t_ns", "kind", "label", "source", "end_s"])
        return df.sort_values("t_ns", kind="stable").reset_index(drop=True)

    def test_zone(self) -> tuple[float, float] | None:
        """The test zone (t0_s, t1_s) from the first zone_start and the following zone_end marker, if any."""
        m = self.markers
        starts = m[m.kind == "zone_start"]
        if starts.empty:
            return None
        t0 = float(starts.time_s.iloc[0])
        ends = m[(m.kind == "zone_end") & (m.time_s > t0)]
        if ends.empty:
            return None
        return t0, float(ends.time_s.iloc[0])

    @cached_property
    def gnss(self) -> pd.DataFrame:
        """GNSS fixes and motion: index time_s; latitude, longitude, altitude, speed_m_s, course_deg."""
        from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix

        from fieldlog.store.schemas.fieldlog_pb2 import GnssMotion

        light = self._light()
        fixes = self._decoded(LocationFix, L.TOPIC_GNSS_FIX, light.get(L.TOPIC_GNSS_FIX, []))
        motion = self._decoded(GnssMotion, L.TOPIC_GNSS_MOTION, light.get(L.TOPIC_GNSS_MOTION, []))
        cols = ["t_ns", "latitude", "longitude", "altitude", "speed_m_s", "course_deg"]
        if not fixes and not motion:
            return pd.DataFrame(columns=cols, index=pd.Index([], name="time_s", dtype=float))
        f = pd.DataFrame({"t_ns": [m.timestamp.ToNanoseconds() for m in fixes],
                          "latitude": [m.latitude for m in fixes], "longitude": [m.longitude for m in fixes],
                          "altitude": [m.altitude for m in fixes]})
        v = pd.DataFrame({"t_ns": [m.t_ns for m in motion], "speed_m_s": [m.speed_m_s for m in motion],
                          "course_deg": [m.course_deg for m in motion]})
        df = f.merge(v, on="t_ns", how="outer").sort_values("t_ns").reset_index(drop=True)
        df.index = pd.Index((df.t_ns.to_numpy() - self.start_ns) / 1e9, name="time_s")
        return df[cols]

    @cached_property
    def status(self) -> pd.DataFrame:
        """Logger status: one row per status message and source (time_s, source, counters, queue, disk)."""
        from fieldlog.store.schemas.fieldlog_pb2 import LoggerStatus, SourceStatus

        fields = [f.name for f in SourceStatus.DESCRIPTOR.fields]

        rows = []
        for s in self._decoded(LoggerStatus, L.TOPIC_STATUS, self._light().get(L.TOPIC_STATUS, [])):
            base = {"time_s": (s.t_ns - self.start_ns) / 1e9, "writer_bytes": s.writer_bytes,
                    "disk_free_bytes": s.disk_free_bytes, "queue_depth_total": s.queue_depth, "dropped": s.dropped}
            for src in s.sources:
                row = dict(base)
                row.update({("source" if f == "name" else f): getattr(src, f) for f in fields})
                rows.append(row)
            if not s.sources:
                rows.append(base)
        return pd.DataFrame(rows)

    @cached_property
    def log(self) -> pd.DataFrame:
        """What the logger told the operator: time_s, level, name, message."""
        from foxglove_schemas_protobuf.Log_pb2 import Log

        rows = []
        for m in self._decoded(Log, L.TOPIC_LOG, self._light().get(L.TOPIC_LOG, [])):
            rows.append({"time_s": (m.timestamp.ToNanoseconds() - self.start_ns) / 1e9,
                         "level": log_level(m), "name": m.name, "message": m.message})
        return pd.DataFrame(rows, columns=["time_s", "level", "name", "message"])

    def gaps(self) -> list[dict[str, Any]]:
        """Gaps: counter jumps of every device and gap markers."""
        out: list[dict[str, Any]] = []
        for dev in self.devices:
            for t0, t1, missing in self.arrays(dev).gaps:
                out.append({"device": dev, "start_s": t0, "end_s": t1, "missing_samples": missing, "from": "counter"})
        if self.has(L.TOPIC_MARKERS):
            m = self.markers
            for _, r in m[m.kind == "gap"].iterrows():
                out.append({"device": r.source, "start_s": float(r.time_s),
                            "end_s": None if np.isnan(r.end_s) else float(r.end_s),
                            "missing_samples": None, "from": "marker", "label": r.label})
        return out


def open_recording(path: str | os.PathLike[str]) -> Recording:
    """Open a recording (MCAP file, complete or not) for reading.

    Parameters
    ----------
    path : path-like
        ``NAME.mcap``, or a ``NAME.mcap.part`` left by a crash, or any MCAP file.

    Returns
    -------
    Recording
        With :attr:`~Recording.complete` False and :attr:`~Recording.problems` saying what was
        lost when the file is damaged or unfinished.

    Raises
    ------
    RecordingError
        If the file is missing, not MCAP, or holds nothing readable.
    """
    return Recording(path)
