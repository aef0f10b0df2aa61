"""Positions on a field plot: a local tangent plane, and the distance travelled along a GNSS track.

Plain functions on arrays (degrees in, metres out), the one model of the Earth in the project,
for everyone who turns GNSS fixes into distances along a plot: the logger's live zone markers
(:class:`fieldlog.decode.gnss_pipeline.DistanceZone`), the viewer's local track
(:mod:`fieldlog.view.send`), the test zone by distance (:func:`compare.zones.zone_by_distance`),
the run's figures and zone in metres (:mod:`compare.run`), the probes' positions
(:mod:`compare.probe_runs`); and back (metres to degrees) for the emulated rig's GNSS receiver
(:mod:`fieldlog.rig.physics`).

Example
-------
>>> x, y = local_plane_m([45.0, 45.001], [9.0, 9.0])
>>> round(float(y[1]), 2)                   # 0.001 degree of latitude at 45 degrees N
111.13
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["local_plane_m", "plane_to_latlon", "distance_from_m", "path_distance_m"]

# WGS84 ellipsoid (NIMA TR8350.2)
_WGS84_A_M = 6378137.0
_WGS84_F = 1.0 / 298.257223563
_WGS84_E2 = _WGS84_F * (2.0 - _WGS84_F)


def local_plane_m(latitude_deg: np.ndarray, longitude_deg: np.ndarray,
                  lat0_deg: float | None = None, lon0_deg: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """East/north coordinates (m) of positions in a local tangent plane.

    An equirectangular projection about ``(lat0, lon0)`` (default: the first position) with
    the WGS84 radii of curvature at ``lat0``: ``x = N cos(lat0) dlon``, ``y = M dlat``.  Over a
    50 m plot its distortion is of order ``(d / R)`` tan(lat) ~ 1e-5 relative (sub-millimetre),
    far below GNSS noise; using the ellipsoid's radii instead of a mean sphere avoids an error
    of up to 0.7 %.

    Parameters
    ----------
    latitude_deg, longitude_deg : array_like
        Positions (degrees, WGS84).
    lat0_deg, lon0_deg : float, optional
        Origin of the plane.

    Returns
    -------
    x_m, y_m : ndarray
        East and north offsets from the origin (m).

    References
    ----------
    .. [1] J. P. Snyder, "Map Projections — A Working Manual", USGS Prof. Paper 1395, 1987,
       p. 90 (equidistant cylindrical) and p. 24-25 (radii of curvature).

    Example
    -------
    >>> x, y = local_plane_m([45.0, 45.001], [9.0, 9.0])
    >>> round(float(y[1]), 2)   # 1/1000 of a degree of latitude at 45 deg
    111.13
    """
    lat = np.asarray(latitude_deg, dtype=float)
    lon = np.asarray(longitude_deg, dtype=float)
    phi0 = math.radians(lat[0] if lat0_deg is None else lat0_deg)
    lam0 = math.radians(lon[0] if lon0_deg is None else lon0_deg)
    n_m, m_m = _radii_m(phi0)                       # prime-vertical and meridional radii
    dlam = np.radians(lon) - lam0
    dlam = (dlam + np.pi) % (2 * np.pi) - np.pi     # across the antimeridian
    return n_m * math.cos(phi0) * dlam, m_m * (np.radians(lat) - phi0)


def _radii_m(phi0: float) -> tuple[float, float]:
    """(prime-vertical N, meridional M) radii of curvature (m) of the WGS84 ellipsoid at latitude ``phi0`` (rad)."""
    w = math.sqrt(1.0 - _WGS84_E2 * math.sin(phi0) ** 2)
    return _WGS84_A_M / w, _WGS84_A_M * (1.0 - _WGS84_E2) / w ** 3


def plane_to_latlon(east_m: np.ndarray, north_m: np.ndarray, lat0_deg: float,
                    lon0_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions (degrees) of east/north offsets (m) in the local plane about ``(lat0, lon0)``.

    The inverse of :func:`local_plane_m` (the same origin, the same radii): what a GNSS receiver
    reports for a point that many metres from the origin.

    Example
    -------
    >>> lat, lon = plane_to_latlon([0.0, 3.0], [0.0, 4.0], 45.0, 9.0)
    >>> x, y = local_plane_m(lat, lon)
    >>> round(float(x[1]), 6), round(float(y[1]), 6)
    (3.0, 4.0)
    """
    phi0 = math.radians(lat0_deg)
    n_m, m_m = _radii_m(phi0)
    lat = lat0_deg + np.degrees(np.asarray(north_m, dtype=float) / m_m)
    lon = lon0_deg + np.degrees(np.asarray(east_m, dtype=float) / (n_m * math.cos(phi0)))
    return lat, lon


def distance_from_m(latitude_deg: np.ndarray | float, longitude_deg: np.ndarray | float, lat0_deg: float,
                    lon0_deg: float) -> np.ndarray | float:
    """Straight-line distance (m) in the local plane from ``(lat0, lon0)`` (see :func:`local_plane_m`).

    A float for a single position (what a logger asks of each fix as it comes), else an array.

    Example
    -------
    >>> round(distance_from_m(45.0 + 1e-4, 9.0, 45.0, 9.0), 3)
    11.113
    """
    x, y = local_plane_m(np.atleast_1d(latitude_deg), np.atleast_1d(longitude_deg), lat0_deg, lon0_deg)
    d = np.hypot(x, y)
    return float(d[0]) if np.ndim(latitude_deg) == 0 and np.ndim(longitude_deg) == 0 else d


def path_distance_m(latitude_deg: np.ndarray, longitude_deg: np.ndarray, *,
                    time_s: np.ndarray | None = None, smooth_s: float = 1.0,
                    speed_m_s: np.ndarray | None = None, min_speed_m_s: float = 0.1) -> np.ndarray:
    """Cumulative path length (m) of a GNSS track, from its first fix.

    Positions are put in a local tangent plane (:func:`local_plane_m`), optionally smoothed
    with a centred first-order Savitzky-Golay filter over ``smooth_s`` (a moving average
    inside, a straight-line fit at the ends, so uniform motion is not shortened), and the
    lengths of successive steps are summed.  Position noise inflates a path length (each
    step's noise adds in quadrature) and accumulates while standing: smoothing reduces the
    first, and steps where ``speed_m_s`` is below ``min_speed_m_s`` count as zero.

    Parameters
    ----------
    latitude_deg, longitude_deg : array_like
        Fix positions (degrees), time-ordered.
    time_s : array_like, optional
        Fix times (s); needed for ``smooth_s > 0``.
    smooth_s : float
        Smoothing window (s); 0 disables.
    speed_m_s : array_like, optional
        Ground speed at each fix (m/s) for the standstill gate.
    min_speed_m_s : float
        Steps slower than this are standstill (m/s).

    Returns
    -------
    ndarray
        Distance travelled at each fix (m), starting at 0.

    Example
    -------
    >>> lat = 45.0 + np.arange(11) * 1e-5          # due north, ~1.11 m per fix
    >>> round(float(path_distance_m(lat, np.full(11, 9.0), smooth_s=0)[-1]), 3)
    11.113
    """
    from scipy.signal import savgol_filter

    x, y = local_plane_m(latitude_deg, longitude_deg)
    n = x.size
    if n < 2:
        return np.zeros(n)
    if smooth_s > 0 and time_s is not None:
        dt = float(np.median(np.diff(np.asarray(time_s, dtype=float))))
        win = int(round(smooth_s / dt)) if dt > 0 else 0
        win = min(win | 1, n if n % 2 else n - 1)    # odd, at most n
        if win >= 3:
            x = savgol_filter(x, win, 1, mode="interp")
            y = savgol_filter(y, win, 1, mode="interp")
    step = np.hypot(np.diff(x), np.diff(y))
    if speed_m_s is not None:
        v = np.asarray(speed_m_s, dtype=float)
        moving = 0.5 * (v[1:] + v[:-1]) >= min_speed_m_s
        step = np.where(moving | ~np.isfinite(v[1:] + v[:-1]), step, 0.0)
    return np.concatenate([[0.0], np.cumsum(step)])
