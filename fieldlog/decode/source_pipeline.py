"""What every source's decoder does: count, check ranges, mark gaps, declare its device (:mod:`fieldlog.decode.pipeline`).

:class:`SourcePipeline` is the base of the CAN, J1939, DAQ-frame and NMEA pipelines; ``Notes`` is what
it needs from the recording for markers and log lines.
"""

from __future__ import annotations

import json
from typing import Any, Protocol

import numpy as np

from fieldlog.decode.blocks import SignalBuffer
from fieldlog.records import SignalSink
from fieldlog.sources.clock import DeviceClock

__all__ = ["SourcePipeline", "Notes", "GAP_MARKER_S", "COUNTER_GAP_LABEL"]

GAP_MARKER_S = 0.05                    # counter jumps of at least this much get a gap marker
COUNTER_GAP_LABEL = "samples missing (counter jump)"   # ends the label of such a marker


class Notes(Protocol):
    """Where a pipeline's markers and log lines go (the logger keeps and writes them)."""

    def marker(self, t_ns: int, kind: str, label: str = "", source: str = "", end_ns: int = 0) -> None: ...

    def log(self, level: str, message: str, t_ns: int | None = None) -> None: ...


class SourcePipeline:
    """Records of one profile source -> decoded samples on its device clock, written to a sink.

    Subclasses: :class:`CanPipeline` (``decoder = "dbc"``), :class:`J1939Pipeline`
    (``"j1939"``), :class:`FramesPipeline` (``"frames"``), :class:`NmeaPipeline` (``"nmea"``);
    :func:`pipeline_for` picks one.  The
    caller writes the raw record itself (raw first) and then hands it to :meth:`handle`; a
    transport gap or dropped records are announced with :meth:`on_gap` (after :meth:`flush`).

    Parameters
    ----------
    src : fieldlog.profiles.Source
    sink : SignalSink
        Where devices are declared and blocks, fixes and motion go.
    notes : Notes
        Where markers (counter gaps, zone boundaries) and log lines go.
    """

    kind = ""

    def __init__(self, src: Any, sink: SignalSink, notes: Notes) -> None:
        self.src = src
        self.name = src.name
        self.log = notes
        self.w = sink
        self.frames = 0               # decoded frames / sentences
        self.crc_errors = 0
        self.rejected = 0
        self.sequence_gaps = 0
        self.samples_missing = 0
        self.after_gap = False        # the next data follow a transport gap or dropped records
        self.out_of_range: dict[str, int] = {}   # channel -> decoded samples beyond the profile's sensor range
        self.buffer: SignalBuffer | None = None
        self.clock: DeviceClock | None = None

    def handle(self, rec: Any) -> None:
        """Decode one record of this source (its raw data already written by the caller)."""
        raise NotImplementedError

    def dtypes(self) -> list[str]:
        """The storage type of each channel (see :mod:`fieldlog.decode.resolution`)."""
        return ["<f4"] * len(self.src.channels)

    def on_gap(self) -> None:
        self.after_gap = True

    def flush(self, final: bool = False) -> None:
        if self.buffer is not None:
            self.buffer.flush(final)

    def counters(self) -> dict[str, int]:
        return {"crc_errors": self.crc_errors, "rejected": self.rejected, "sequence_gaps": self.sequence_gaps,
                "out_of_range": sum(self.out_of_range.values())}

    def _check_range(self, index: np.ndarray, cols: list[np.ndarray]) -> None:
        """Count decoded values beyond a channel's sensor range (``range`` in the profile) and say so
        once per channel: they are written as decoded (the raw data are kept), and flagged."""
        for ch, col in zip(self.src.channels, cols):
            if ch.range is None:
                continue
            bad = ch.out_of_range(col)
            n = int(np.count_nonzero(bad))
            if not n:
                continue
            if ch.name not in self.out_of_range:
                j = int(np.flatnonzero(bad)[0])
                lo, hi = ch.range
                self.log.log("warning", f"{self.name}: {ch.name} = {float(col[j]):.6g} {ch.unit} at device sample "
                             f"{int(index[j])} is beyond the sensor's range [{lo:g}, {hi:g}] {ch.unit} (profile): "
                             "a decoding, wiring or calibration fault? such samples are counted as out of range")
            self.out_of_range[ch.name] = self.out_of_range.get(ch.name, 0) + n

    def _gap_marker(self, first_missing: int, missing: int) -> None:
        if self.clock is None or missing < GAP_MARKER_S * self.src.fs_Hz or not self.clock.ready:
            return
        t0 = int(self.clock.time_of(first_missing))
        t1 = int(self.clock.time_of(first_missing + missing))
        self.log.marker(t0, "gap", f"{missing} {COUNTER_GAP_LABEL}", self.name, t1)

    def device_metadata(self) -> dict[str, str]:
        """The channel metadata of the decoded device (how it was decoded)."""
        s = self.src
        mapping = [{"signal": c.signal, "name": c.name, "unit": c.unit, "sign": c.sign, "scale": c.scale,
                    "offset": c.offset, **({"range": list(c.range)} if c.range is not None else {})}
                   for c in s.channels]
        meta = {"source": s.name, "transport": s.transport, "decoder": s.decoder, "mapping": json.dumps(mapping),
                "clock": "counter x nominal period, lower-envelope fit of arrival times"}
        ranges = {c.name: list(c.range) for c in s.channels if c.range is not None}
        if ranges:
            meta["ranges"] = json.dumps(ranges)          # the sensor's range per channel: readers check against it
        return meta

    def _declare(self) -> None:
        s = self.src
        self._dtypes = self.dtypes()
        self.w.add_device(s.name, s.channel_names, s.units, s.fs_Hz, dtypes=self._dtypes, **self.device_metadata())
        self.clock = DeviceClock(s.fs_Hz)
        self.buffer = SignalBuffer(self.w, s.name, s.fs_Hz, self.clock, len(s.channels))
        self._skew_warned = False

    def _check_skew(self) -> None:
        c = self.clock
        if c is None or self._skew_warned or c.span_samples < 10 * c.fs_Hz:
            return
        skew = c.skew
        if skew is not None and abs(skew) > 0.1:       # tens of percent: not a crystal, not a lagging reader
            self._skew_warned = True
            self.log.log("warning", f"{self.name}: the device delivers {1 / (1 + skew):.3f} x its nominal rate "
                         f"({c.fs_Hz:g} Hz) on the run clock; is the profile's fs_Hz (or --speedup) right?")
