"""Decoded signals a crash left behind, rebuilt from the raw data (part of ``fieldlog recover``).

The logger writes raw frames and bytes first; their decoded samples follow a little later (a
device clock needs a second of arrivals before it places the first block, and the last block of a
device is still filling).  After a crash, the raw data older than the flush interval are in the
file, their decoded samples not always.  :func:`rebuild_decoded` decodes the recording's raw data
again with the profile and DBC attached to it, by the one decoder
(:mod:`fieldlog.decode.pipeline`, replayed by :class:`fieldlog.ingest.replay.Replayer` as
``fieldlog redecode`` does), and adds every decoded sample whose device index the recording lacks;
the samples it has are kept block for block, byte for byte.  Every other message is copied byte
for byte.

Example
-------
>>> from fieldlog.ingest.rebuild import rebuild_decoded                      # doctest: +SKIP
>>> rebuild_decoded("run.mcap.recovering", "run.mcap")                       # doctest: +SKIP
{'accel': {'samples_added': 6144, 'source': 'accel'}}
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from fieldlog.decode.pipeline import pipeline_for
from fieldlog.ingest.redecode import _Collect, _Copier, _profile_from_recording, _Quiet
from fieldlog.ingest.replay import Replayer
from fieldlog.store import layout as L

__all__ = ["rebuild_decoded"]


def _runs(index: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) positions of the runs of consecutive values in ``index``."""
    if index.size == 0:
        return []
    cut = np.flatnonzero(np.diff(index) != 1) + 1
    return list(zip(np.concatenate(([0], cut)).tolist(), np.concatenate((cut, [index.size])).tolist()))


def _missing_blocks(sink: _Collect, have: np.ndarray) -> list[tuple[int, float, int, np.ndarray]]:
    """The replayed blocks cut to the samples whose index ``have`` lacks: (t0_ns, period_ns, first, samples)."""
    out = []
    for (first, v), (t0, period) in zip(sink.blocks, sink.clocks):
        idx = first + np.arange(len(v), dtype=np.int64)
        keep = np.flatnonzero(~np.isin(idx, have))
        for a, b in _runs(keep):
            k0 = int(keep[a])
            out.append((t0 + int(round(k0 * period)), period, first + k0, v[keep[a]:keep[b - 1] + 1]))
    return out


def rebuild_decoded(path: str | os.PathLike[str], out: str | os.PathLike[str]) -> dict[str, dict[str, Any]] | None:
    """Write ``out``: the recording ``path`` with the decoded samples it lacks rebuilt from its raw data.

    Parameters
    ----------
    path : path-like
        A valid (recovered, indexed) recording.
    out : path-like
        Where to write the result (``NAME.mcap``; written as ``NAME.mcap.part`` and renamed).

    Returns
    -------
    dict or None
        ``{device: {"samples_added", "source"}}`` when ``out`` was written; None when nothing was
        missing (or the recording has no profile to decode with): ``out`` is then not written.

    Raises
    ------
    RecordingError, DiskFullError
        ``out`` cannot be written (nothing of it is left behind).
    """
    import fieldlog
    from fieldlog.store.payload import decode_payload
    from fieldlog.store.schemas.fieldlog_pb2 import SignalBlock
    from fieldlog.store.walk import Scan, walk
    from fieldlog.store.writer import RecordingWriter

    src = Path(path)
    rec = fieldlog.open(src)
    if not rec.is_fieldlog:
        return None
    with tempfile.TemporaryDirectory(prefix="fieldlog-rebuild-") as folder:
        prof = _profile_from_recording(rec, into=Path(folder))
        if prof is None:
            return None
        raw = {s.name: s for s in prof.sources if s.decoder in ("dbc", "frames")
               and rec.has(L.can_topic(s.name) if s.transport == "can" else L.serial_topic(s.name))}
        if not raw:
            return None
        sinks = {name: _Collect() for name in raw}
        player = Replayer({name: pipeline_for(s, sinks[name], _Quiet()) for name, s in raw.items()})
        scan = Scan()
        walk(src, lambda cid, t, payload, *_: player.message(scan.channels[cid]["topic"], payload), scan=scan,
             count=False)
        player.finish()
    added: dict[str, list[tuple[int, float, int, np.ndarray]]] = {}
    for name in raw:
        have = rec.arrays(name).index.astype(np.int64) if name in rec.devices else np.zeros(0, np.int64)
        blocks = _missing_blocks(sinks[name], have)
        if blocks:
            added[name] = blocks
    if not added:
        return None
    report = {d: {"samples_added": int(sum(len(b[3]) for b in blocks)), "source": d} for d, blocks in added.items()}

    software = dict(rec.meta.get(L.META_SOFTWARE, {}))
    software["recover_rebuilt_decoded"] = json.dumps(report, sort_keys=True)
    w = RecordingWriter(out, software=software)
    try:
        _write(w, src, rec, added, sinks, decode_payload, SignalBlock, walk, Scan)
    except BaseException:
        w.abandon().unlink(missing_ok=True)
        raise
    w.close()
    return report


def _write(w: Any, src: Path, rec: Any, added: dict[str, list[tuple[int, float, int, np.ndarray]]],
           sinks: dict[str, _Collect], decode_payload: Any, SignalBlock: Any, walk: Any, Scan: Any) -> None:
    """Copy ``src`` into ``w`` with the devices of ``added`` written again: their recorded blocks and
    the rebuilt ones, in index order (previews follow from the blocks)."""
    redo = {L.signals_topic(d) for d in added} | {L.preview_topic(d) for d in added}
    recorded: dict[str, list[tuple[int, float, int, np.ndarray]]] = {d: [] for d in added}
    types = {}
    for d in added:
        ch = rec.channel(L.signals_topic(d)) if rec.has(L.signals_topic(d)) else None
        names = json.loads(ch.metadata["channel_names"]) if ch else sinks[d].names
        dtypes = json.loads(ch.metadata.get("sample_dtypes", "null") or "null") if ch else sinks[d].dtypes
        types[d] = L.block_dtype(dtypes, len(names))
    scan = Scan()
    copier = _Copier(w, scan)

    def on_message(cid: int, t: int, payload: Any, seq: int, pub: int) -> None:
        topic = scan.channels[cid]["topic"]
        if topic not in redo:
            copier.message(cid, t, payload, seq, pub)
            return
        dev = L.device_of_topic(topic)
        if dev is not None:
            b = decode_payload(SignalBlock, payload)
            v = np.frombuffer(b.samples, dtype=types[dev])
            v = v if types[dev].names is not None else v.reshape(int(b.n_samples), -1)
            recorded[dev].append((int(b.t0_ns), float(b.period_ns), int(b.first_index), v))

    def on_metadata(name: str, values: dict[str, str]) -> None:
        if name != L.META_SOFTWARE:
            w.add_metadata(name, values)

    def on_attachment(name: str, data: bytes, media_type: str, log_time: int) -> None:
        w.attach(name, data, media_type, t_ns=log_time)

    walk(src, on_message, scan=scan, on_metadata=on_metadata, on_attachment=on_attachment, count=False)
    for d, blocks in added.items():
        sink = sinks[d]
        if rec.has(L.signals_topic(d)):
            ch = rec.channel(L.signals_topic(d))
            meta = dict(ch.metadata)
            names, units = json.loads(meta.pop("channel_names")), json.loads(meta.pop("units"))
            fs = float(meta.pop("nominal_fs_Hz"))
            dtypes = json.loads(meta.pop("sample_dtypes", "null") or "null")
            meta.pop("device", None)
        else:
            names, units, fs, dtypes = sink.names, sink.units, sink.fs_Hz, sink.dtypes
            meta = {k: (v if isinstance(v, str) else json.dumps(v)) for k, v in sink.metadata.items()}
        meta["rebuilt_from_raw"] = f"{sum(len(b[3]) for b in blocks)} samples decoded again from the raw data by recover"
        w.add_device(d, names, units, fs, dtypes=dtypes, **meta)
        for t0, period, first, v in sorted(recorded[d] + blocks, key=lambda b: b[2]):
            w.write_signal_block(d, t0, period, first, v)



def recover_run(path: str | os.PathLike[str], output: str | os.PathLike[str] | None = None,
                overwrite: bool = False) -> Any:
    """Recover a damaged or unfinished recording with its decoded signals complete.

    :func:`fieldlog.store.recover.recover` copies everything that verifies; this passes it
    :func:`rebuild_decoded`, so the decoded samples a crash left behind are decoded again from the
    raw frames and bytes with the recording's own profile and DBC. ``fieldlog recover`` calls this.

    Parameters
    ----------
    path, output, overwrite
        As :func:`fieldlog.store.recover.recover`.

    Returns
    -------
    fieldlog.store.recover.RecoverResult
        ``decoded_rebuilt`` says per device what was added.

    See Also
    --------
    fieldlog.store.recover.recover : the copy alone (raw and decoded records as they verify).
    """
    from fieldlog.store.recover import recover

    return recover(path, output, overwrite=overwrite, rebuild=rebuild_decoded)
