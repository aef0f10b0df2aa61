"""The GNSS receiver's decoder: NMEA sentences -> fixes on the run clock, and zone markers by distance.

See :mod:`fieldlog.decode.pipeline` (the other sources' pipelines and :func:`~fieldlog.decode.pipeline.pipeline_for`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fieldlog.decode.source_pipeline import Notes, SourcePipeline
from fieldlog.geodesy import distance_from_m
from fieldlog.records import SerialRecord, SignalSink
from fieldlog.sources.clock import DeviceClock

__all__ = ["NmeaPipeline", "DistanceZone", "NMEA_WARMUP_S"]

NMEA_WARMUP_S = 1.0                    # receiver seconds of fixes held before the first is placed
_DAY_NS = 86_400_000_000_000


class DistanceZone:
    """Zone boundaries from GNSS: where the straight-line distance from the first fix crosses start/end."""

    def __init__(self, start_m: float, end_m: float) -> None:
        self.start_m, self.end_m = float(start_m), float(end_m)
        self.origin: tuple[float, float] | None = None
        self.prev: tuple[int, float] | None = None
        self.state = 0

    def distance_m(self, lat: float, lon: float) -> float:
        return distance_from_m(lat, lon, *self.origin)  # type: ignore[misc]

    def update(self, t_ns: int, lat: float, lon: float) -> list[tuple[str, int, str]]:
        if self.origin is None:
            self.origin = (lat, lon)
            self.prev = (t_ns, 0.0)
            return []
        d = self.distance_m(lat, lon)
        out = []
        for state, target, kind in ((0, self.start_m, "zone_start"), (1, self.end_m, "zone_end")):
            if self.state == state and d >= target:
                t0, d0 = self.prev  # type: ignore[misc]
                frac = (target - d0) / (d - d0) if d > d0 else 1.0
                t = int(t0 + min(max(frac, 0.0), 1.0) * (t_ns - t0))
                out.append((kind, t, f"{target:g} m from the first fix (GNSS distance)"))
                self.state = state + 1
        self.prev = (t_ns, d)
        return out


class NmeaPipeline(SourcePipeline):
    """NMEA sentences -> GNSS fixes and motion (RMC/VTG/GGA) on the receiver's clock; zone markers.

    The first :data:`NMEA_WARMUP_S` of receiver time are held until the fit of the receiver's
    clock has seen their arrivals: placed on the first arrival alone, they would carry all the
    latency of a reader that was slow to start.
    """

    kind = "nmea"

    def __init__(self, src: Any, sink: SignalSink, notes: Notes, zone_m: tuple[float, float] | None = None) -> None:
        super().__init__(src, sink, notes)
        from fieldlog.decode.nmea import NmeaDecoder

        self.dec = NmeaDecoder()
        # GNSS time is the receiver's: fit its offset to arrivals (1 "sample" = 1 ns of fix time)
        self.gclock = DeviceClock(1e9, min_span_s=10.0, max_skew_ppm=200.0)
        self.zone = DistanceZone(*zone_m) if zone_m else None
        self.seen_gga = False
        self.seen_rmc = False
        self._mapped: dict[int, int] = {}
        self._last_tod: int | None = None
        self._days = 0
        self._last_ft: int | None = None
        self._last_t = 0
        self.fixes = 0
        self._held: list[tuple[int, int, str, bool, float, float, float, float, float]] | None = []
        self._first_ft: int | None = None

    def on_gap(self) -> None:
        super().on_gap()
        self.dec.reset()

    def _index(self, tod: int) -> int:
        """Receiver time of day -> a monotonic ns count (midnight unwrapped); the date plays no part,
        so a receiver whose date disagrees with the host's still maps by one offset."""
        if self._last_tod is not None and tod < self._last_tod - _DAY_NS // 2:
            self._days += 1
        self._last_tod = tod
        return self._days * _DAY_NS + tod

    def _map(self, ft: int) -> int:
        """Receiver time -> host time by the fit, keeping the fixes in order."""
        t_fit = int(self.gclock.time_of(ft))
        if self._last_ft is None or ft <= self._last_ft:
            t = t_fit
        else:
            # fixes are sparse (10 Hz): follow the fit at once, but never closer to the previous
            # fix than half their spacing, so that they stay in order
            t = max(t_fit, self._last_t + (ft - self._last_ft) // 2)
        if self._last_ft is None or ft > self._last_ft:
            self._last_ft, self._last_t = ft, t
        return t

    def handle(self, rec: SerialRecord) -> None:
        b = self.dec.feed(rec.data, rec.offset)
        st = self.dec.stats
        self.crc_errors, self.rejected, self.frames = st.crc_errors, st.rejected, st.sentences
        if len(b) == 0:
            return
        gi = np.array([self._index(int(x)) if x >= 0 else -1 for x in b.time_of_day_ns], np.int64)
        timed = gi >= 0
        if timed.any():
            self.gclock.observe(gi[timed], np.full(int(timed.sum()), rec.t_ns, np.int64))
            if self._first_ft is None:
                self._first_ft = int(gi[timed][0])
        for i in range(len(b)):
            item = (int(gi[i]), int(rec.t_ns), str(b.kind[i]), bool(b.valid[i]), float(b.latitude[i]),
                    float(b.longitude[i]), float(b.altitude_m[i]), float(b.speed_m_s[i]), float(b.course_deg[i]))
            if self._held is not None:
                self._held.append(item)
            else:
                self._write(*item)
        if self._held is not None and timed.any() and int(gi[timed][-1]) - self._first_ft >= NMEA_WARMUP_S * 1e9:
            self._release()

    def flush(self, final: bool = False) -> None:
        if final:
            self._release()

    def _release(self) -> None:
        """Place and write the fixes held at the start, now that the clock fit has seen them arrive."""
        held, self._held = self._held, None
        for item in held or ():
            self._write(*item)

    def _write(self, ft: int, t_arrival: int, kind: str, valid: bool, lat: float, lon: float, alt_m: float,
               spd: float, crs: float) -> None:
        """One sentence's fix or motion at its time: the receiver's time through the fit, else its arrival."""
        if ft >= 0:
            t = self._mapped.get(ft)
            if t is None:
                t = self._map(ft)
                self._mapped[ft] = t
                if len(self._mapped) > 16:
                    self._mapped.pop(next(iter(self._mapped)))
        else:
            t = t_arrival
        if not valid:
            return
        if kind == "GGA" or (kind == "RMC" and not self.seen_gga):
            if kind == "GGA":
                self.seen_gga = True
            if np.isfinite(lat) and np.isfinite(lon):
                self.w.write_gnss_fix(t, lat, lon, alt_m if np.isfinite(alt_m) else 0.0, frame_id=self.name)
                self.fixes += 1
                if self.zone is not None:
                    for mk, mt, label in self.zone.update(t, lat, lon):
                        self.log.marker(mt, mk, label, self.name)
        if kind == "RMC" or (kind == "VTG" and not self.seen_rmc):
            if kind == "RMC":
                self.seen_rmc = True
            if np.isfinite(spd):
                self.w.write_gnss_motion(t, spd, crs if np.isfinite(crs) else float("nan"))
