"""``fieldlog redecode``: rebuild a recording's decoded CAN channels from its raw frames with a new DBC.

Raw first (docs/recording-format.md) pays off here: a DBC corrected after the run (a wrong scale, a swapped
axis) is applied to the frames exactly as received.  Everything else is copied untouched: every
message of every other channel (raw CAN frames, serial bytes, markers, GNSS, status, log and the
decoded channels of non-CAN devices) with its payload byte for byte, its log and publish time and
sequence number; every metadata record; the attachments.  The new DBC is attached, and the
``software`` record says what was redecoded, from which file, with which DBC and profile (the
previous ``software`` record is kept inside it as ``previous_software``).

Which channels are rebuilt:

* with a profile (``--profile``, else the profile attached to the recording, else the built-in
  profile the ``software`` record names): every CAN source with a DBC decoder (``dbc``, and
  ``j1939``: every parameter group's device), by the logger's own decoder
  (:class:`fieldlog.decode.pipeline.CanPipeline`, :class:`~fieldlog.decode.pipeline.J1939Pipeline`)
  fed the recorded frame batches in
  the order the logger handled them, with the transport gaps and dropped records it saw (the
  recording's gap markers and log lines): so with the DBC it was recorded with, every value and
  every sample index comes back bit for bit, counter wraps after an unplug included;
* without one (recordings made by ``fieldlog import``): one device per DBC message, as the
  import lays them out (:func:`fieldlog.decode.resolution.message_columns`).

Sample times: when the rebuilt device has the same samples (same device indices) as before, its
original sample clock is kept block for block, so only the values change; otherwise the clock is
fitted again from the arrival times (the software record says which).

Example
-------
>>> from fieldlog.ingest import redecode                                        # doctest: +SKIP
>>> r = redecode("run.mcap", "force_transmitter_fixed.dbc", "run_fixed.mcap")  # doctest: +SKIP
>>> r.devices["force"]["timing"]                                               # doctest: +SKIP
'original sample clock'
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fieldlog.decode.blocks import BLOCK_S, sample_blocks
from fieldlog.decode.canlog import sha256_file
from fieldlog.decode.pipeline import CanPipeline
from fieldlog.decode.resolution import message_columns
from fieldlog.errors import DecodeError, ProfileError, RecordingError
from fieldlog.ingest.replay import Replayer
from fieldlog.sources.clock import DeviceClock
from fieldlog.store import layout as L

__all__ = ["redecode", "RedecodeResult"]


@dataclass
class RedecodeResult:
    """What :func:`redecode` wrote."""

    path: Path
    source: Path
    dbc: Path
    mode: str                                     # "profile" or "dbc"
    profile: str | None
    devices: dict[str, dict[str, Any]] = field(default_factory=dict)
    removed_devices: list[str] = field(default_factory=list)
    copied_messages: int = 0
    copied_topics: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"path": str(self.path), "source": str(self.source), "dbc": str(self.dbc), "mode": self.mode,
                "profile": self.profile, "devices": self.devices, "removed_devices": self.removed_devices,
                "copied_messages": self.copied_messages, "copied_topics": self.copied_topics}


@dataclass
class _Target:
    device: str
    bus: str
    message: str
    names: list[str]
    units: list[str]
    values: np.ndarray                 # (k, channels), or a record block for mixed types
    t_ns: np.ndarray | None            # arrival time of each sample's frame (refits)
    index: np.ndarray | None           # device sample index (counter) or None
    fs_Hz: float | None
    metadata: dict[str, str]
    dtypes: list[str] | None = None
    dropped_frames: int = 0
    arrival_index: np.ndarray | None = None   # device index of each arrival time (refits)
    exact_times: bool = False                 # every sample at its frame's arrival (a J1939 group)



# --------------------------------------------------------------------------- profile resolution
def _load_profile(profile: Any) -> Any:
    from fieldlog.profiles import Profile, load_profile

    return profile if isinstance(profile, Profile) else load_profile(profile)


def _profile_from_recording(rec: Any, into: Path | None = None) -> Any | None:
    """The profile the recording was made with: its attached TOML (with its DBCs), else the built-in one named.

    ``into``: a folder to write the attachments to and leave them in (the profile's DBC paths point
    there); by default they are read from a temporary folder removed on return."""
    from fieldlog.profiles import builtin_profiles, load_profile

    tomls = [n for n in rec.attachments if n.endswith(".toml") and "/" not in n]
    if tomls:
        with tempfile.TemporaryDirectory(prefix="fieldlog-redecode-") as tmp:
            folder = Path(into) if into is not None else Path(tmp)
            for name, data in rec.attachments.items():
                if "/" not in name and "\\" not in name and name not in ("", ".", ".."):
                    (folder / name).write_bytes(data)
            for name in tomls:
                try:
                    return load_profile(folder / name)
                except ProfileError:
                    continue
    name = rec.meta.get("software", {}).get("profile") or rec.run.get("profile")
    if name and name in builtin_profiles():
        try:
            return load_profile(name)
        except ProfileError:
            return None
    return None


def _per_message_device(channel: Any) -> bool:
    """A device written by ``fieldlog import`` (or a redecode without profile): one DBC message each."""
    meta = channel.metadata
    return channel.topic.startswith("/signals/") and "can_message" in meta and \
        meta.get("source") in ("import", "redecode")



def _dbc_targets(rec: Any, decoder: Any, frames: dict[str, Any]) -> list[_Target]:
    """One device per message stream seen, as ``fieldlog import`` lays them out (names kept from before):
    per bus and message, per J1939 sender when a message has several, transport-protocol messages too."""
    from fieldlog.decode.dbc import channel_name
    from fieldlog.decode.streams import decode_streams
    from fieldlog.ingest.importlog import _stream_device

    previous: dict[tuple[Any, ...], tuple[str, dict[str, str]]] = {}
    for c in rec.channels:
        dev = c.topic[len("/signals/"):] if c.topic.startswith("/signals/") else None
        if dev and _per_message_device(c):
            m = c.metadata
            previous[(m.get("can_bus", ""), m["can_message"], m.get("j1939_source_address"),
                      m.get("j1939_transport"))] = (dev, m)
    buses = list(frames)
    cat = {k: np.concatenate([getattr(frames[b], k) for b in buses]) for k in ("t_ns", "id", "flags", "dlc")}
    width = max(f.data.shape[1] for f in frames.values())
    data = np.zeros((cat["t_ns"].size, width), np.uint8)
    pos = 0
    for b in buses:
        n = len(frames[b])
        data[pos:pos + n, :frames[b].data.shape[1]] = frames[b].data
        pos += n
    bus = np.concatenate([np.full(len(frames[b]), i, np.int64) for i, b in enumerate(buses)])
    res = decode_streams(decoder, cat["t_ns"], cat["id"], data, cat["dlc"], cat["flags"], bus, buses)
    count: dict[str, set[str]] = {}
    for st in res.streams:
        count.setdefault(st.message, set()).add(st.bus)
    out = []
    taken: dict[str, str] = {}
    for st in res.streams:
        plan = decoder.plans[st.message]
        sigs = list(plan.signals)
        sa = str(st.source_address) if st.source_address is not None and plan.j1939 else None
        prev = previous.get((st.bus, st.message, sa, st.transport)) or previous.get((st.bus, st.message, None, None))
        old_names: dict[str, str] = {}
        if prev is not None:
            try:
                old_sigs = json.loads(prev[1].get("signals", "[]"))
                old_ch = json.loads(prev[1].get("channel_names", "[]"))
                old_names = dict(zip(old_sigs, old_ch))
            except ValueError:
                old_names = {}
        base = st.message if len(count[st.message]) == 1 else f"{st.message}_{st.bus}"
        device = prev[0] if prev is not None and prev[0] not in taken else _stream_device(st, base, taken)
        taken[device] = st.message
        names = [old_names.get(s, channel_name(s, plan.signals[s].unit)) for s in sigs]
        d = st.decoded
        extra = [(d.source_address, "<u1")] if d.source_address is not None else []
        dtypes, values = message_columns(d, plan, sigs, extra=extra)
        meta = {"source": "redecode", "can_bus": st.bus, "can_message": st.message, "can_id": f"0x{plan.frame_id:X}",
                "can_extended": str(plan.is_extended).lower(), "signals": json.dumps(sigs),
                "dbc": Path(decoder.path).name if decoder.path else ""}
        if plan.j1939:
            meta["j1939_pgn"] = str(plan.pgn)
            if sa is not None:
                meta["j1939_source_address"] = sa
        if st.transport is not None:
            meta["j1939_transport"] = st.transport
        out.append(_Target(device=device, bus=st.bus, message=st.message,
                           names=names + (["source_address"] if extra else []),
                           units=[plan.signals[s].unit for s in sigs] + ([""] if extra else []), values=values,
                           t_ns=st.t_ns, index=None, fs_Hz=None, metadata=meta, dtypes=dtypes))
    return out



def _original_blocks(blocks: list[tuple[int, float, int, int]]) -> tuple[np.ndarray, list[tuple[int, float, int, int]]]:
    """The device index of every sample of the original blocks, and the blocks sorted by index."""
    blocks = sorted(blocks, key=lambda b: b[2])
    if not blocks:
        return np.zeros(0, np.int64), blocks
    idx = np.concatenate([np.arange(first, first + n, dtype=np.int64) for _t0, _p, first, n in blocks])
    return idx, blocks



class _Copier:
    """Copy messages byte for byte into a RecordingWriter (``RecordingWriter.copy_message``)."""

    def __init__(self, writer: Any, scan: Any) -> None:
        self.w = writer
        self.scan = scan
        self.topics: dict[str, int] = {}

    def message(self, cid: int, log_time: int, payload: Any, sequence: int, publish_time: int) -> None:
        ch = self.scan.channels[cid]
        sid = ch["schema_id"]
        name, enc = self.scan.schemas.get(sid, ("", ""))
        self.w.copy_message(ch["topic"], name, enc, self.scan.schema_data.get(sid, b""), ch["encoding"],
                            ch["metadata"], log_time, publish_time, sequence, payload)
        self.topics[ch["topic"]] = self.topics.get(ch["topic"], 0) + 1


# --------------------------------------------------------------------------- profile devices: the logger's decoder
class _Collect:
    """A sink that keeps what a pipeline writes (device declaration and blocks) for redecode."""

    preview_Hz = 20.0

    def __init__(self) -> None:
        self.names: list[str] = []
        self.units: list[str] = []
        self.fs_Hz = 0.0
        self.dtypes: list[str] = []
        self.metadata: dict[str, Any] = {}
        self.blocks: list[tuple[int, np.ndarray]] = []           # (first index, samples)
        self.clocks: list[tuple[int, float]] = []                 # (t0_ns, period_ns) of each block

    def add_device(self, device: str, channel_names: Any, units: Any, nominal_fs_Hz: float, *,
                   dtypes: Any = None, **metadata: Any) -> None:
        self.names, self.units = list(channel_names), list(units)
        self.fs_Hz = float(nominal_fs_Hz)
        self.dtypes = list(dtypes) if dtypes is not None else ["<f4"] * len(self.names)
        self.metadata = dict(metadata)

    def write_signal_block(self, device: str, t0_ns: int, period_ns: float, first_index: int,
                           samples: np.ndarray, preview: bool = True) -> None:
        self.blocks.append((int(first_index), samples))
        self.clocks.append((int(t0_ns), float(period_ns)))

    def write_gnss_fix(self, *a: Any, **k: Any) -> None:
        """CAN and frame pipelines write none."""

    def write_gnss_motion(self, *a: Any, **k: Any) -> None:
        """CAN and frame pipelines write none."""


class _Router(_Collect):
    """The sink of a J1939 source's pipeline: one :class:`_Collect` per device (parameter group)."""

    def __init__(self) -> None:
        super().__init__()
        self.sinks: dict[str, _Collect] = {}

    def add_device(self, device: str, *a: Any, **k: Any) -> None:
        self.sinks.setdefault(device, _Collect()).add_device(device, *a, **k)

    def write_signal_block(self, device: str, *a: Any, **k: Any) -> None:
        self.sinks[device].write_signal_block(device, *a, **k)


class _Quiet:
    """Markers and log lines of the replay: the recording has them already (they are copied)."""

    def marker(self, *a: Any, **k: Any) -> None:
        pass

    def log(self, *a: Any, **k: Any) -> None:
        pass


@dataclass
class _Replay:
    """One profile CAN source decoded again from its recorded frames."""

    source: Any
    pipe: CanPipeline
    sink: _Collect
    rejected_before: int = 0
    frames_in: int = 0
    feeder: Any = None                  # what the bus's frames are handed to (a J1939 source's pipeline)
    bus: str = ""
    exact: bool = False                 # a J1939 group: its samples at their frames' arrival times

    def __post_init__(self) -> None:
        self.feeder = self.feeder if self.feeder is not None else self.pipe
        self.bus = self.bus or self.source.name

    def target(self, dbc_name: str) -> _Target:
        """What the pipeline wrote, as a device to write (None if it wrote nothing)."""
        s, sink = self.source, self.sink
        idx_parts = [np.arange(first, first + len(v), dtype=np.int64) for first, v in sink.blocks]
        if not idx_parts:
            values = np.zeros((0, len(sink.names) or len(s.channels)), np.float32)
            index = np.zeros(0, np.int64)
        else:
            index = np.concatenate(idx_parts)
            values = np.concatenate([v for _f, v in sink.blocks])
        arrivals = self.pipe.arrivals or []
        meta = {k: (v if isinstance(v, str) else json.dumps(v)) for k, v in sink.metadata.items()}
        meta.update({"can_message": s.message, "can_bus": self.bus, "dbc": dbc_name})
        empty = np.zeros(0, np.int64)
        if self.exact:                            # one-sample blocks at the frames' arrival times
            t = np.array([t0 for t0, _p in sink.clocks], np.int64)
            arrivals = [(index, t)] if t.size else []
        return _Target(device=s.name, bus=self.bus, message=s.message, names=sink.names or s.channel_names,
                       units=sink.units or s.units, values=values,
                       t_ns=np.concatenate([t for _i, t in arrivals]) if arrivals else empty,
                       index=index, fs_Hz=float(s.fs_Hz), metadata=meta, dtypes=sink.dtypes,
                       dropped_frames=int(self.pipe.rejected),
                       arrival_index=np.concatenate([i for i, _t in arrivals]) if arrivals else empty,
                       exact_times=self.exact)


def _profile_replays(decoder: Any, prof: Any, buses: list[str], dbc_path: Path) -> dict[str, _Replay]:
    """A logger pipeline for every CAN source of the profile recorded here (checked against the DBC)."""
    from fieldlog.decode.pipeline import J1939Pipeline, j1939_parts

    out = {}
    sources = [s for s in prof.sources if s.transport == "can" and s.decoder in ("dbc", "j1939")]
    if not sources:
        raise ProfileError("the profile has no CAN source with a DBC decoder", path=prof.path)
    for s in sources:
        if s.name not in buses:
            continue                                   # this run did not record that bus
        if s.decoder == "j1939":
            for part in j1939_parts(s, decoder.db):
                _check_signals(decoder, part)
            router = _Router()
            feeder = J1939Pipeline(s, router, _Quiet(), dbc=dbc_path)
            for pipe in feeder.parts:
                out[pipe.src.name] = _Replay(pipe.src, pipe, router.sinks[pipe.src.name], feeder=feeder, bus=s.name,
                                             exact=True)
            continue
        _check_signals(decoder, s)
        sink = _Collect()
        pipe = CanPipeline(s, sink, _Quiet(), dbc=dbc_path)
        pipe.arrivals = []
        out[s.name] = _Replay(s, pipe, sink)
    return out


def _check_signals(decoder: Any, s: Any) -> None:
    """The source's message, channel signals, counter and status are in the new DBC."""
    plan = decoder.plans.get(s.message)
    if plan is None:
        raise DecodeError(f"message {s.message!r} of source {s.name!r} is not in the new DBC", path=decoder.path)
    missing = [c.signal for c in s.channels if c.signal not in plan.signals]
    for extra in (s.counter, s.status):
        if extra is not None and extra not in plan.signals:
            missing.append(extra)
    if missing:
        raise DecodeError(f"signals {', '.join(missing)} of {s.message} (source {s.name!r}) are not in the "
                          f"new DBC", path=decoder.path)


# --------------------------------------------------------------------------- writing a device
def _write_target(writer: Any, tg: _Target, original: list[tuple[int, float, int, int]] | None) -> str:
    """Declare the device and write its samples; returns how the sample clock was obtained."""
    k = len(tg.values)
    v = tg.values
    meta = dict(tg.metadata)
    if original:
        old_idx, blocks = _original_blocks(original)
        same = old_idx.size == k and (tg.index is None or np.array_equal(old_idx, tg.index))
        if same:
            fs = tg.fs_Hz or (1e9 / float(np.median([b[1] for b in blocks])))
            writer.add_device(tg.device, tg.names, tg.units, fs, dtypes=tg.dtypes, **meta)
            pos = 0
            for t0, period, first, n in blocks:
                writer.write_signal_block(tg.device, t0, period, first, v[pos:pos + n])
                pos += n
            return "original sample clock"
    if tg.exact_times:                       # a J1939 group: every sample at its frame's arrival time
        writer.add_device(tg.device, tg.names, tg.units, tg.fs_Hz, dtypes=tg.dtypes, **meta)
        period = 1e9 / tg.fs_Hz
        for j in range(k):
            writer.write_signal_block(tg.device, int(tg.t_ns[j]), period, int(tg.index[j]), v[j:j + 1])
        return "each sample at its frame's arrival time"
    if tg.index is not None and tg.fs_Hz:
        # the logger's clock: counter x nominal period, lower envelope of every arrival at once
        t = tg.t_ns if tg.t_ns is not None else np.zeros(0, np.int64)
        span_s = (int(t[-1]) - int(t[0])) / 1e9 if t.size else 0.0
        clock = DeviceClock(tg.fs_Hz, window_s=max(60.0, 2 * span_s + 1.0))
        if t.size:
            clock.observe(tg.arrival_index, t)
        writer.add_device(tg.device, tg.names, tg.units, tg.fs_Hz, dtypes=tg.dtypes, **meta)
        if k:
            max_n = max(1, int(tg.fs_Hz * BLOCK_S))
            cut = np.flatnonzero(np.diff(tg.index) != 1) + 1
            period = float(clock.period_ns)
            for a, b in zip(np.concatenate(([0], cut)).tolist(), np.concatenate((cut, [k])).tolist()):
                for s in range(a, b, max_n):
                    e = min(b, s + max_n)
                    first = int(tg.index[s])
                    writer.write_signal_block(tg.device, int(clock.time_of(first)), period, first, v[s:e])
        return "refitted: counter x nominal period, lower envelope of arrival times"
    plan = sample_blocks(tg.t_ns, 1e9 / tg.fs_Hz if tg.fs_Hz else None)
    writer.add_device(tg.device, tg.names, tg.units, tg.fs_Hz or plan.fs_Hz, dtypes=tg.dtypes, **meta)
    for a, b, first, t0, per in zip(plan.starts.tolist(), plan.stops.tolist(), plan.first_index.tolist(),
                                    plan.t0_ns.tolist(), plan.period_ns.tolist()):
        writer.write_signal_block(tg.device, int(t0), float(per), int(first), v[a:b])
    return "refitted from arrival times"


# --------------------------------------------------------------------------- redecode
def redecode(run_path: str | os.PathLike[str], dbc: str | os.PathLike[str], out_path: str | os.PathLike[str], *,
             profile: Any = None, overwrite: bool = False) -> RedecodeResult:
    """Rebuild a recording's decoded CAN channels from its raw frames with a new DBC.

    Parameters
    ----------
    run_path : path-like
        The recording (a fieldlog MCAP with raw ``/can/<bus>/frames`` channels).
    dbc : path-like
        The new database.
    out_path : path-like
        The new recording (``NAME.mcap``); the source is never modified.
    profile : str, path or Profile, optional
        The device profile that maps DBC signals to vehicle channels.  Default: the profile
        attached to the recording, else the built-in one its ``software`` record names, else none
        (one device per message, as ``fieldlog import`` writes them).
    overwrite : bool
        Replace an existing ``out_path``.

    Returns
    -------
    RedecodeResult

    Raises
    ------
    RecordingError
        The source is not a fieldlog recording, has no raw CAN frames, or is the output itself.
    ParseError
        The DBC cannot be read.
    DecodeError, ProfileError
        The profile's message or signals are not in the new DBC, or the profile is invalid.
    """
    import fieldlog
    from fieldlog.decode.dbc import DbcDecoder
    from fieldlog.store.writer import RecordingWriter, software_metadata

    src, out, dbc_path = Path(run_path), Path(out_path), Path(dbc)
    if src.exists() and out.exists() and os.path.samefile(src, out) or src.resolve() == out.resolve():
        raise RecordingError("redecode writes a new recording; choose another output name", path=out)
    rec = fieldlog.open(src)
    if not rec.is_fieldlog:
        raise RecordingError("not a fieldlog recording (no fieldlog channels)", path=src)
    buses = rec.can_buses
    if not buses:
        raise RecordingError("the recording holds no raw CAN frames (/can/<bus>/frames) to redecode", path=src)
    decoder = DbcDecoder(dbc_path)

    prof = _load_profile(profile) if profile is not None else None
    imported = any(_per_message_device(c) for c in rec.channels)
    if prof is None and not imported:
        prof = _profile_from_recording(rec)
    replays: dict[str, _Replay] = {}
    targets: list[_Target] = []
    if prof is not None:
        replays = _profile_replays(decoder, prof, buses, dbc_path)
        mode = "profile"
        if not replays:
            raise RecordingError(f"none of the CAN sources of profile {prof.name!r} "
                                 f"({', '.join(s.name for s in prof.sources if s.transport == 'can')}) "
                                 f"has raw frames here (buses: {', '.join(buses)})", path=src)
        rebuilt = set(replays)
    else:
        targets = _dbc_targets(rec, decoder, {b: rec.can_frames(b) for b in buses})
        mode = "dbc"
        rebuilt = {t.device for t in targets}
    removed = sorted(d for d in rec.devices if d not in rebuilt and _per_message_device(rec.channel(f"/signals/{d}")))
    drop_devices = rebuilt | set(removed)
    drop_topics = {L.signals_topic(d) for d in drop_devices} | {L.preview_topic(d) for d in drop_devices}

    previous_sw = dict(rec.meta.get("software", {}))
    software = dict(previous_sw)
    software.update(software_metadata())
    software.update({
        "command": "fieldlog redecode", "redecoded_from": src.name, "redecoded_from_sha256": sha256_file(src),
        "redecode_dbc": dbc_path.name, "redecode_dbc_sha256": sha256_file(dbc_path), "redecode_mode": mode,
        "redecoded_devices": json.dumps(sorted(rebuilt)), "removed_devices": json.dumps(removed),
        "previous_software": json.dumps(previous_sw, sort_keys=True),
    })
    if prof is not None:
        software.update({"redecode_profile": prof.name, "redecode_profile_sha256": prof.sha256,
                         "profile": prof.name, "profile_sha256": prof.sha256})

    result = RedecodeResult(path=out, source=src, dbc=dbc_path, mode=mode, profile=prof.name if prof else None,
                            removed_devices=removed)
    new_attachments = {dbc_path.name: dbc_path.read_bytes()}
    if prof is not None and profile is not None:
        new_attachments[prof.path.name] = prof.path.read_bytes()
    w = RecordingWriter(out, software=software, overwrite=overwrite)
    try:
        original = _copy_and_replay(w, src, rec, drop_topics, rebuilt, replays, new_attachments, result)
        for name, data in new_attachments.items():
            media = "application/toml" if name.endswith(".toml") else "text/x-dbc"
            w.attach(name, data, media, t_ns=int(rec.start_ns))
        for rp in replays.values():
            rp.feeder.flush(final=True)
            targets.append(rp.target(dbc_path.name))
        for tg in targets:
            timing = _write_target(w, tg, original.get(tg.device))
            result.devices[tg.device] = {"message": tg.message, "bus": tg.bus, "samples": int(len(tg.values)),
                                         "channels": tg.names, "timing": timing,
                                         "dropped_frames": tg.dropped_frames}
        w.add_metadata("redecode", {dev: json.dumps(info) for dev, info in result.devices.items()})
    except BaseException:
        part = w.abandon()
        part.unlink(missing_ok=True)
        raise
    w.close()
    return result


def _copy_and_replay(w: Any, src: Path, rec: Any, drop_topics: set[str], rebuilt: set[str],
                     replays: dict[str, _Replay], new_attachments: dict[str, bytes],
                     result: RedecodeResult) -> dict[str, list[tuple[int, float, int, int]]]:
    """One walk through the recording in file order: copy what stays, feed the profile pipelines
    the frames, gaps and drops exactly as the logger met them; returns the rebuilt devices'
    original block clocks."""
    from fieldlog.store.payload import parse_block_clock
    from fieldlog.store.walk import Scan, walk

    scan = Scan()
    copier = _Copier(w, scan)
    original: dict[str, list[tuple[int, float, int, int]]] = {d: [] for d in rebuilt}
    player = Replayer({rp.bus: rp.feeder for rp in replays.values()}) if replays else None

    def on_message(cid: int, t: int, payload: Any, seq: int, pub: int) -> None:
        topic = scan.channels[cid]["topic"]
        if topic in drop_topics:
            dev = L.device_of_topic(topic)
            if dev in original:
                original[dev].append(parse_block_clock(payload))
            return
        copier.message(cid, t, payload, seq, pub)
        if player is not None:
            player.message(topic, payload)

    def on_metadata(name: str, values: dict[str, str]) -> None:
        if name != L.META_SOFTWARE:
            w.add_metadata(name, values)

    def on_attachment(name: str, data: bytes, media_type: str, log_time: int) -> None:
        if name in new_attachments:
            if data == new_attachments[name]:
                return                                 # the same file: attached once by the caller
            name = f"superseded/{name}"                # keep what the run was decoded with
        w.attach(name, data, media_type, t_ns=log_time)

    scan = walk(src, on_message, scan=scan, on_metadata=on_metadata, on_attachment=on_attachment)
    if scan.error and rec.complete:
        raise RecordingError(f"the recording could not be read to its end: {scan.error}", path=src)
    lost = [d for d in scan.damage if d.loses_data]
    if lost:       # a redecode would drop what does not verify without a word: recover it first
        raise RecordingError(f"{len(lost)} parts of the recording do not verify (first: {lost[0].reason} at byte "
                             f"{lost[0].offset}); run 'fieldlog recover' on it first", path=src)
    result.copied_messages = sum(copier.topics.values())
    result.copied_topics = sorted(copier.topics)
    return original
