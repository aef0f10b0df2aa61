"""The steady test zone of a run, and why it was chosen that way.

A field run (docs/campaign.md, ``[plot]``; study section 2.6) crosses a plot: the first metres accelerate the
tractor, the middle is the test zone, the last metres stop it.  Only the test zone is
analysed.  :func:`find_test_zone` tries four methods in a fixed order and keeps the first
that works, together with the reason the earlier ones were refused:

1. ``distance``: the cumulative GNSS path length and the plot geometry of ``campaign.toml``
   (``[plot]`` ``length_m``, ``acceleration_m``, ``stopping_m``) — the study's own definition;
   without usable GNSS, the distance the tractor reports travelling (its ground-based, selected or
   wheel-based speed from ISOBUS, integrated: :func:`zone_by_travel`);
2. ``markers``: the operator's ``zone_start`` / ``zone_end`` markers;
3. ``speed``: the longest plateau of the travel speed (GNSS ``speed_m_s``, a speed channel, or the
   tractor's speed);
4. ``stationarity``: the steady part of the draft itself, found by MSER truncation of the
   transients at both ends (White 1997).

Each method is also a public function (``zone_by_distance`` ...) that raises
:class:`~fieldlog.errors.SignalError` when it cannot decide; :func:`find_test_zone` turns that
refusal into the ``reason`` of the method finally used.

Example
-------
>>> import numpy as np, pandas as pd
>>> t = np.arange(0, 60, 0.001)
>>> draft = np.full_like(t, 3400.0)
>>> markers = pd.DataFrame({"time_s": [12.0, 48.0], "kind": ["zone_start", "zone_end"]})
>>> z = find_test_zone(t, draft, markers=markers)
>>> z.method, z.t0_s, z.t1_s
('markers', 12.0, 48.0)
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import pandas as pd

from fieldlog.errors import SignalError
from fieldlog.geodesy import path_distance_m
from fieldlog.plot_geometry import PlotGeometry
from compare.steady_zone import METHODS, SteadyZone
from compare.zone_stationarity import zone_by_stationarity

__all__ = [
    "SteadyZone",
    "find_test_zone",
    "zone_by_distance",
    "zone_by_travel",
    "travel_distance_m",
    "zone_by_markers",
    "zone_by_speed",
    "zone_by_stationarity",
    "METHODS",
]


# --------------------------------------------------------------------------------------
# zone helpers


def _crossing_time(t: np.ndarray, d: np.ndarray, target: float) -> float:
    """First time the non-decreasing ``d`` reaches ``target``, linearly interpolated."""
    i = int(np.searchsorted(d, target, side="left"))
    if i == 0:
        return float(t[0])
    d0, d1 = d[i - 1], d[i]
    frac = (target - d0) / (d1 - d0) if d1 > d0 else 0.0
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def _clip_to(t0: float, t1: float, span: tuple[float, float], min_duration_s: float,
             what: str) -> tuple[float, float, str]:
    """Intersect a zone with the draft's time span; refuse if too little is left."""
    a, b = max(t0, span[0]), min(t1, span[1])
    if b - a < min_duration_s:
        raise SignalError(
            f"{what} gives {t0:.2f}-{t1:.2f} s, which leaves {max(b - a, 0):.2f} s inside the draft "
            f"record ({span[0]:.2f}-{span[1]:.2f} s), less than {min_duration_s} s"
        )
    note = ""
    if a > t0 or b < t1:
        note = f"clipped from {t0:.2f}-{t1:.2f} s to the draft record"
    return a, b, note


# --------------------------------------------------------------------------------------
# the methods (the fourth, from the draft alone, is compare/zone_stationarity.py)


def zone_by_distance(gnss: pd.DataFrame, plot: PlotGeometry | Mapping[str, Any], *,
                     span_s: tuple[float, float] | None = None, smooth_s: float = 1.0,
                     min_speed_m_s: float = 0.1, min_duration_s: float = 5.0) -> SteadyZone:
    """The test zone from the GNSS path length and the plot geometry.

    The run is taken to start on the plot's start line (the study accelerates from standstill
    over the first ``acceleration_m``); the zone is where the path length lies between
    ``acceleration_m`` and ``length_m - stopping_m``.

    Parameters
    ----------
    gnss : DataFrame
        Index ``time_s``; columns ``latitude``, ``longitude`` (degrees), optionally
        ``speed_m_s`` (standstill gate, see :func:`path_distance_m`).
    plot : PlotGeometry or mapping
        The ``[plot]`` table.
    span_s : (float, float), optional
        Time span of the draft record; the zone is clipped to it.
    smooth_s, min_speed_m_s :
        See :func:`path_distance_m`.
    min_duration_s : float
        Shortest acceptable zone (s).

    Raises
    ------
    SignalError
        No usable positions, or the track is shorter than the end of the test zone.
    """
    geo = plot if isinstance(plot, PlotGeometry) else PlotGeometry.from_mapping(plot)
    if gnss is None or not {"latitude", "longitude"} <= set(gnss.columns):
        raise SignalError("no GNSS positions (latitude/longitude)")
    g = gnss[np.isfinite(gnss["latitude"].to_numpy(float)) & np.isfinite(gnss["longitude"].to_numpy(float))]
    if len(g) < 2:
        raise SignalError(f"only {len(g)} GNSS position fix(es) with finite latitude/longitude")
    t = np.asarray(g.index, dtype=float)
    speed = g["speed_m_s"].to_numpy(float) if "speed_m_s" in g.columns else None
    d = path_distance_m(g["latitude"].to_numpy(float), g["longitude"].to_numpy(float), time_s=t,
                        smooth_s=smooth_s, speed_m_s=speed, min_speed_m_s=min_speed_m_s)
    return _zone_on_path(t, d, geo, span_s, min_duration_s, what="GNSS path",
                         reason=(f"GNSS positions and the plot geometry place the test zone between "
                                 f"{geo.test_start_m:g} m and {geo.test_end_m:g} m of path"),
                         source=f"GNSS latitude/longitude ({len(g)} fixes), [plot] geometry",
                         details={"fixes": int(len(g)), "smooth_s": smooth_s, "standstill_gate": speed is not None})


def _zone_on_path(t: np.ndarray, d: np.ndarray, geo: PlotGeometry, span_s: tuple[float, float] | None,
                  min_duration_s: float, *, what: str, reason: str, source: str, details: dict) -> SteadyZone:
    """The zone where the non-decreasing path length ``d`` (m) at times ``t`` lies inside the plot's test zone."""
    total = float(d[-1])
    if total < geo.test_end_m:
        raise SignalError(
            f"the {what} is only {total:.1f} m long, but the test zone ends at {geo.test_end_m:g} m"
        )
    t0 = _crossing_time(t, d, geo.test_start_m)
    t1 = _crossing_time(t, d, geo.test_end_m)
    note = ""
    if span_s is not None:
        t0, t1, note = _clip_to(t0, t1, span_s, min_duration_s, "the distance method")
    elif t1 - t0 < min_duration_s:
        raise SignalError(f"the distance method gives a zone of {t1 - t0:.2f} s, less than {min_duration_s} s")
    details = {"plot": geo.to_dict(), "path_length_m": total, **details,
               "mean_speed_m_s": geo.test_m / (t1 - t0) if not note else None}
    if note:
        details["note"] = note
    return SteadyZone(t0_s=t0, t1_s=t1, method="distance", reason=reason, source=source, details=details)


def travel_distance_m(time_s: np.ndarray, speed_m_s: np.ndarray, min_speed_m_s: float = 0.1) -> np.ndarray:
    """The distance travelled (m) at each time: the speed integrated (trapezoids), standstill gated.

    Speeds below ``min_speed_m_s`` count as standing still (a radar's noise at rest adds no
    distance), as :func:`fieldlog.geodesy.path_distance_m` gates GNSS jitter.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    v = np.where(np.abs(v) < min_speed_m_s, 0.0, np.abs(v))
    return np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))


def zone_by_travel(time_s: np.ndarray, speed_m_s: np.ndarray, plot: PlotGeometry | Mapping[str, Any], *,
                   span_s: tuple[float, float] | None = None, min_speed_m_s: float = 0.1,
                   min_duration_s: float = 5.0, source: str = "tractor speed", slip: bool = False) -> SteadyZone:
    """The test zone from the distance the tractor travelled (its speed integrated) and the plot geometry.

    The distance method without GNSS: the run starts on the plot's start line and the zone is
    where the travelled distance lies between ``acceleration_m`` and ``length_m - stopping_m``.
    A ground-based speed (radar, ISOBUS GBSD) measures travel over the ground; a wheel-based one
    (WBSD) includes the wheel slip -- 10 % and more when the tractor pulls a tillage tool -- and
    overstates the distance by it, placing the zone early (``slip=True`` says so in the result).

    Parameters
    ----------
    time_s, speed_m_s : array_like
        The speed samples (s from the run start, m/s); samples that are not finite are dropped.
    plot : PlotGeometry or mapping
    span_s : (float, float), optional
        Time span of the draft record; the zone is clipped to it.
    min_speed_m_s : float
        Standstill gate (m/s).
    min_duration_s : float
    source : str
        What the speed is (kept in the result).
    slip : bool
        The speed is wheel-based (see above).

    Raises
    ------
    SignalError
        Too few samples, or the travelled distance does not reach the end of the test zone.
    """
    geo = plot if isinstance(plot, PlotGeometry) else PlotGeometry.from_mapping(plot)
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    ok = np.isfinite(t) & np.isfinite(v)
    t, v = t[ok], v[ok]
    if t.size < 3:
        raise SignalError(f"only {t.size} finite speed sample(s)", where=source)
    d = travel_distance_m(t, v, min_speed_m_s)
    reason = (f"the distance travelled ({source}, integrated) and the plot geometry place the test zone "
              f"between {geo.test_start_m:g} m and {geo.test_end_m:g} m")
    if slip:
        reason += "; wheel-based: the distance includes the wheel slip"
    return _zone_on_path(t, d, geo, span_s, min_duration_s, what=f"distance travelled ({source})", reason=reason,
                         source=f"{source} ({t.size} samples, integrated), [plot] geometry",
                         details={"speed_samples": int(t.size), "wheel_slip_included": bool(slip)})


def zone_by_markers(markers: pd.DataFrame, *, span_s: tuple[float, float] | None = None,
                    min_duration_s: float = 1.0) -> SteadyZone:
    """The test zone between the operator's ``zone_start`` and ``zone_end`` markers.

    Each ``zone_end`` closes the latest ``zone_start`` before it (after the previous end); when
    the operator marked several zones the longest is used.  A ``zone_start`` that carries its
    own ``end_s`` (a span marker) counts as a pair on its own.

    Parameters
    ----------
    markers : DataFrame
        Columns ``time_s``, ``kind`` and optionally ``end_s`` (as ``Recording.markers``).
    span_s : (float, float), optional
        Time span of the draft record; the zone is clipped to it.
    min_duration_s : float
        Shortest acceptable zone (s).

    Raises
    ------
    SignalError
        No complete start/end pair.
    """
    if markers is None or len(markers) == 0 or not {"time_s", "kind"} <= set(markers.columns):
        raise SignalError("no zone markers")
    m = markers.sort_values("time_s")
    pairs: list[tuple[float, float]] = []
    start: float | None = None
    for row in m.itertuples(index=False):
        kind, t_s = str(row.kind), float(row.time_s)
        end_s = getattr(row, "end_s", None)
        if kind == "zone_start":
            if end_s is not None and np.isfinite(float(end_s)) and float(end_s) > t_s:
                pairs.append((t_s, float(end_s)))
            else:
                start = t_s
        elif kind == "zone_end" and start is not None:
            if t_s > start:
                pairs.append((start, t_s))
            start = None
    if not pairs:
        n_s = int((m["kind"] == "zone_start").sum())
        n_e = int((m["kind"] == "zone_end").sum())
        raise SignalError(f"no complete zone_start/zone_end pair ({n_s} start, {n_e} end markers)")
    t0, t1 = max(pairs, key=lambda p: p[1] - p[0])
    note = ""
    if span_s is not None:
        t0, t1, note = _clip_to(t0, t1, span_s, min_duration_s, "the markers")
    details: dict[str, Any] = {"pairs": len(pairs)}
    if len(pairs) > 1:
        details["note"] = f"{len(pairs)} marked zones; the longest is used"
    if note:
        details["clipped"] = note
    return SteadyZone(
        t0_s=t0, t1_s=t1, method="markers",
        reason="the operator marked the zone (zone_start/zone_end)",
        source=f"markers ({len(pairs)} zone pair(s))",
        details=details,
    )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [i, j) of the True runs of a boolean array."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def zone_by_speed(time_s: np.ndarray, speed_m_s: np.ndarray, *, tolerance: float = 0.10,
                  smooth_s: float = 1.0, min_speed_m_s: float = 0.1, min_duration_s: float = 5.0,
                  span_s: tuple[float, float] | None = None, source: str = "speed") -> SteadyZone:
    """The test zone as the longest plateau of the travel speed.

    The speed is smoothed with a running median over ``smooth_s`` (removing GNSS spikes); the
    plateau level is the median of the smoothed speed while moving at more than half its 95th
    percentile; the zone is the longest stretch where the smoothed speed stays within
    ``tolerance`` (relative) of that level, and the level is then re-estimated inside it.

    Parameters
    ----------
    time_s, speed_m_s : array_like
        Speed samples (s, m/s).
    tolerance : float
        Relative half-width of the band around the plateau level (0.10 = ±10 %).
    smooth_s : float
        Running-median window (s).
    min_speed_m_s : float
        Below this level the vehicle is taken as not moving (m/s).
    min_duration_s : float
        Shortest acceptable plateau (s).
    span_s : (float, float), optional
        Time span of the draft record; the zone is clipped to it.
    source : str
        Name of the speed signal, kept in the result.

    Raises
    ------
    SignalError
        Vehicle not moving, or no plateau of ``min_duration_s``.
    """
    from scipy.ndimage import median_filter

    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    if t.shape != v.shape:
        raise SignalError(f"speed time and values differ in length ({t.size} vs {v.size})", where=source)
    ok = np.isfinite(t) & np.isfinite(v)
    t, v = t[ok], v[ok]
    if t.size < 3:
        raise SignalError(f"only {t.size} finite speed sample(s)", where=source)
    dt = float(np.median(np.diff(t)))
    win = max(1, int(round(smooth_s / dt))) | 1 if dt > 0 else 1
    vs = median_filter(v, size=win, mode="nearest") if win > 1 else v
    p95 = float(np.percentile(vs, 95))
    if p95 < min_speed_m_s:
        raise SignalError(f"the vehicle hardly moves (95th percentile of speed {p95:.3f} m/s)", where=source)
    level = float(np.median(vs[vs > 0.5 * p95]))
    best: tuple[int, int] | None = None
    for _ in range(2):   # re-estimate the level inside the plateau once
        runs = _runs(np.abs(vs - level) <= tolerance * level)
        if not runs:
            break
        best = max(runs, key=lambda r: t[r[1] - 1] - t[r[0]])
        level = float(np.median(vs[best[0]:best[1]]))
    if best is None:
        raise SignalError(f"the speed never stays within ±{tolerance:.0%} of {level:.2f} m/s", where=source)
    t0, t1 = float(t[best[0]]), float(t[best[1] - 1])
    if t1 - t0 < min_duration_s:
        raise SignalError(
            f"the longest speed plateau (±{tolerance:.0%} of {level:.2f} m/s) lasts {t1 - t0:.2f} s, "
            f"less than {min_duration_s} s", where=source)
    note = ""
    if span_s is not None:
        t0, t1, note = _clip_to(t0, t1, span_s, min_duration_s, "the speed plateau")
    details = {"level_m_s": level, "tolerance": tolerance, "smooth_s": smooth_s, "samples": int(t.size)}
    if note:
        details["note"] = note
    return SteadyZone(
        t0_s=t0, t1_s=t1, method="speed",
        reason=f"the longest plateau of {source} within ±{tolerance:.0%} of {level:.2f} m/s",
        source=f"{source} ({t.size} samples)", details=details,
    )


# --------------------------------------------------------------------------------------


def find_test_zone(time_s: np.ndarray, draft_N: np.ndarray, *, gnss: pd.DataFrame | None = None,
                   markers: pd.DataFrame | None = None,
                   plot: PlotGeometry | Mapping[str, Any] | None = None,
                   speed: tuple[np.ndarray, np.ndarray] | None = None,
                   travel: tuple[np.ndarray, np.ndarray, str] | None = None,
                   min_duration_s: float = 5.0, speed_tolerance: float = 0.10,
                   gnss_smooth_s: float = 1.0, min_speed_m_s: float = 0.1,
                   stationarity_batch_s: float = 0.5) -> SteadyZone:
    # Not split: 134 lines, 48 of them the docstring (the four methods' options; the code tries the methods in
    # order, GNSS then the tractor's speed within a method, and keeps the refusals).
    """The steady test zone of a run: by distance, else markers, else speed, else stationarity.

    Parameters
    ----------
    time_s, draft_N : array_like
        The draft record (s from run start, N).  The zone is clipped to its time span.
    gnss : DataFrame, optional
        Index ``time_s``; ``latitude``, ``longitude`` (degrees), ``speed_m_s`` (as
        ``Recording.gnss``).  Positions serve the distance method, speed the speed method.
    markers : DataFrame, optional
        ``time_s``, ``kind`` (as ``Recording.markers``).
    plot : PlotGeometry or mapping, optional
        The ``[plot]`` geometry (``length_m``, ``acceleration_m``, ``stopping_m``); without it
        the distance method is skipped.
    speed : (time_s, speed_m_s), optional
        A speed channel, used by the speed method when GNSS gives no speed.
    travel : (time_s, speed_m_s, label), optional
        The tractor's own travel speed (ISOBUS ground-based, selected or wheel-based speed; a label
        containing "wheel" marks it wheel-based): without usable GNSS positions the distance
        method integrates it (:func:`zone_by_travel`), and the speed method uses it last.
    min_duration_s : float
        Shortest acceptable zone (s).
    speed_tolerance : float
        Relative band of the speed plateau.
    gnss_smooth_s, min_speed_m_s :
        See :func:`path_distance_m`.
    stationarity_batch_s : float
        See :func:`zone_by_stationarity`.

    Returns
    -------
    SteadyZone
        With ``method``, ``reason`` (including why earlier methods were refused), ``t0_s``,
        ``t1_s``, ``source`` and ``refusals``.

    Raises
    ------
    SignalError
        Bad draft arrays, or no method could decide (the message lists each refusal).

    Example
    -------
    >>> t = np.arange(0, 60, 0.01)
    >>> draft = 3400 * np.clip(t / 5, 0, 1) * np.clip((60 - t) / 5, 0, 1)
    >>> z = find_test_zone(t, draft)
    >>> z.method
    'stationarity'
    """
    t = np.asarray(time_s, dtype=float)
    x = np.asarray(draft_N, dtype=float)
    if t.ndim != 1 or t.shape != x.shape:
        raise SignalError(f"time and draft differ in shape ({t.shape} vs {x.shape})", where="draft_N")
    if t.size < 2 or not np.all(np.isfinite(t)):
        raise SignalError("the draft's time axis is empty or not finite", where="draft_N")
    span = (float(t[0]), float(t[-1]))
    refusals: dict[str, str] = {}

    def attempt(method: str, fn) -> SteadyZone | None:
        try:
            return fn()
        except SignalError as exc:
            refusals[method] = exc.message
            return None

    def by_distance() -> SteadyZone:
        if plot is None:
            raise SignalError("no plot geometry given")
        why = "no GNSS data"
        if gnss is not None:
            try:
                return zone_by_distance(gnss, plot, span_s=span, smooth_s=gnss_smooth_s,
                                        min_speed_m_s=min_speed_m_s, min_duration_s=min_duration_s)
            except SignalError as exc:
                if travel is None:
                    raise
                why = f"GNSS: {exc.message}"
        if travel is None:
            raise SignalError(why)
        try:
            return zone_by_travel(travel[0], travel[1], plot, span_s=span, min_speed_m_s=min_speed_m_s,
                                  min_duration_s=min_duration_s, source=travel[2], slip="wheel" in travel[2].lower())
        except SignalError as exc:
            raise SignalError(f"{why}; {travel[2]}: {exc.message}") from None

    def by_markers() -> SteadyZone:
        return zone_by_markers(markers, span_s=span, min_duration_s=min_duration_s)

    def by_speed() -> SteadyZone:
        why = []
        if gnss is not None and "speed_m_s" in gnss.columns and np.isfinite(gnss["speed_m_s"].to_numpy(float)).sum() >= 3:
            try:
                return zone_by_speed(np.asarray(gnss.index, float), gnss["speed_m_s"].to_numpy(float),
                                     tolerance=speed_tolerance, min_speed_m_s=min_speed_m_s,
                                     min_duration_s=min_duration_s, span_s=span, source="GNSS speed_m_s")
            except SignalError as exc:
                why.append(f"GNSS speed: {exc.message}")
        if speed is not None:
            try:
                return zone_by_speed(speed[0], speed[1], tolerance=speed_tolerance,
                                     min_speed_m_s=min_speed_m_s, min_duration_s=min_duration_s,
                                     span_s=span, source="speed channel")
            except SignalError as exc:
                why.append(f"speed channel: {exc.message}")
        if travel is not None:
            try:
                return zone_by_speed(travel[0], travel[1], tolerance=speed_tolerance, min_speed_m_s=min_speed_m_s,
                                     min_duration_s=min_duration_s, span_s=span, source=travel[2])
            except SignalError as exc:
                why.append(f"{travel[2]}: {exc.message}")
        raise SignalError("; ".join(why) if why else "no speed (GNSS, channel or tractor)")

    def by_stationarity() -> SteadyZone:
        return zone_by_stationarity(t, x, batch_s=stationarity_batch_s, min_duration_s=min_duration_s)

    for method, fn in zip(METHODS, (by_distance, by_markers, by_speed, by_stationarity)):
        zone = attempt(method, fn)
        if zone is not None:
            reason = zone.reason
            if refusals:
                reason += "; not " + "; not ".join(f"by {m} ({why})" for m, why in refusals.items())
            return SteadyZone(t0_s=zone.t0_s, t1_s=zone.t1_s, method=zone.method, reason=reason,
                              source=zone.source, details=zone.details, refusals=dict(refusals))
    raise SignalError("no test zone could be found: " + "; ".join(f"{m}: {w}" for m, w in refusals.items()),
                      where="zone")
