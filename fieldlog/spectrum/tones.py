"""The tones of a run: the fundamental, its harmonics and the other (engine-order) tones in the run spectrum."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from fieldlog.errors import SignalError
from fieldlog.spectrum._stats import gamma_mean_ppf
from fieldlog.spectrum.checks import ANTI_ALIAS_FRACTION
from fieldlog.spectrum.segmentation import _segment_spectra, _segment_starts

_PFA = 1e-3                       # false-alarm probability of the fundamental / a harmonic, per spectrum
_PFA_OTHER = 1e-6                 # ... of an "other tone": naming a noise peak an engine order is worse
MIN_WINDOWS = 4                   # side_by_side decides only from this many windows
TARGET_POWER_FRACTION = 0.1       # a line the target can name: at least this share of the band's strongest


@dataclass
class _RunTones:
    k1: float                       # fundamental, in bins (run spectrum)
    hw1: float                      # half-width of its hump, bins
    orders: list[int]               # harmonic orders fitted (1 first)
    others: list[tuple[float, float]]   # (bin, half-width) of the other tones, strongest first
    floor_bh: np.ndarray
    threshold_bh: np.ndarray
    notes: list[str]


def _running_median(v: np.ndarray, w: int) -> np.ndarray:
    """Running median of odd width ``w`` (ends reflected), at every ``w // 8``-th bin and interpolated between:
    the floor it estimates is smooth, and a full running median of a long spectrum costs seconds."""
    F = v.size
    h = w // 2
    pad = np.concatenate([v[h:0:-1], v, v[-2:-h - 2:-1]]) if F > h + 1 else np.pad(v, h, mode="edge")
    step = max(1, w // 8)
    at = np.unique(np.concatenate([np.arange(0, F, step), [F - 1]]))
    win = np.lib.stride_tricks.sliding_window_view(pad, w)[at]
    return np.interp(np.arange(F), at, np.median(win, axis=1))


def _find_peaks(P: np.ndarray, height: np.ndarray, distance: int = 4) -> np.ndarray:
    """Local maxima above ``height``, at least ``distance`` bins apart (the higher kept), in increasing order."""
    k = np.flatnonzero((P[1:-1] > P[:-2]) & (P[1:-1] >= P[2:]) & (P[1:-1] > height[1:-1])) + 1
    if k.size < 2:
        return k
    keep: list[int] = []
    for j in k[np.argsort(-P[k], kind="stable")]:
        if all(abs(j - i) >= distance for i in keep):
            keep.append(int(j))
    return np.sort(np.asarray(keep, dtype=np.int64))


def _floor(P: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local mean noise floor and the detection thresholds for tones and for other tones.

    The floor is a running median corrected to a mean by the median of the Gamma(K, 1/K)
    distribution of a K-segment average; the thresholds make a false alarm in the whole
    spectrum as likely as ``_PFA`` / ``_PFA_OTHER``.
    """
    F = P.size
    w = int(np.clip(2 * (F // 25) + 1, 41, 401))
    # the detrend empties the lowest bins: keep them (and the Nyquist end) out of the median
    k0, k1 = min(5, F // 4), max(F - 5, F - F // 4)
    med = np.empty(F)
    med[k0:k1] = _running_median(P[k0:k1].astype(np.float64), min(w, 2 * ((k1 - k0) // 2) - 1))
    med[:k0] = med[k0]
    med[k1:] = med[k1 - 1]
    floor = med / gamma_mean_ppf(0.5, K)
    T = gamma_mean_ppf(1.0 - _PFA / max(F, 1), K)
    T_other = gamma_mean_ppf(1.0 - _PFA_OTHER / max(F, 1), K)
    return floor, floor * T, floor * T_other


def _hump(P: np.ndarray, thr: np.ndarray, k: int, cap: int) -> tuple[int, int]:
    """The first and last bin of the hump around the peak ``k``: where the run spectrum stays above the
    threshold and within 20 dB of the peak, at most ``cap`` bins either side."""
    level = np.maximum(thr, 0.01 * P[k])
    lo = k
    while lo > 0 and k - lo < cap and P[lo - 1] > level[lo - 1]:
        lo -= 1
    hi = k
    while hi < P.size - 1 and hi - k < cap and P[hi + 1] > level[hi + 1]:
        hi += 1
    return lo, hi


def _hump_halfwidth(P: np.ndarray, thr: np.ndarray, k: int, cap: int) -> float:
    """Bins from the peak ``k`` to where the run spectrum falls below the threshold or 20 dB under
    the peak (at least 4: the Blackman-Harris main lobe).  A drift widens it; a neighbouring line
    more than 20 dB down, or beyond a valley, does not."""
    lo, hi = _hump(P, thr, k, cap)
    return float(max(4, k - lo, hi - k))


def _strongest_line(P: np.ndarray, floor: np.ndarray, thr: np.ndarray, peaks: np.ndarray,
                    target_k: float | None = None) -> int:
    """The peak of the fundamental's line: the line with the most power (the power over the noise floor
    under each peak's hump: its bins above the threshold and within 20 dB of it, at least the window's
    main lobe), then the tallest peak of that hump.  With a target (bin ``target_k``: the frequency the
    user tunes to), the line nearest it among those with at least ``TARGET_POWER_FRACTION`` of the
    strongest's power: the target names the vibrator's line, and a stronger engine order beside it in
    the band is not the vibrator.

    A motor whose speed drifts spreads its line's power over a hump whose peak is lower than a steady
    line of less power (Parseval: the power is the sum over the bins, not the tallest bin): a 3 %
    drift at 480 Hz spreads it over about 60 bins of 0.5 Hz, and an engine order of a tenth of its
    power then stands higher."""
    lines = []
    for k in peaks:
        k = int(k)
        lo, hi = _hump(P, thr, k, cap=max(8, int(0.1 * k)))
        lo, hi = max(min(lo, k - 2), 0), max(hi, k + 2)
        lines.append((float(np.sum(P[lo:hi + 1] - floor[lo:hi + 1])), lo, hi))
    top = max(pw for pw, _, _ in lines)
    if target_k is None:
        _, lo, hi = max(lines)
    else:
        def dist(line):
            return max(line[1] - target_k, target_k - line[2], 0.0)
        _, lo, hi = min((ln for ln in lines if ln[0] >= TARGET_POWER_FRACTION * top), key=lambda ln: (dist(ln), -ln[0]))
    inside = peaks[(peaks >= lo) & (peaks <= hi)]
    return int(inside[np.argmax(P[inside])]) if inside.size else int(peaks[np.argmax(P[peaks])])


def side_by_side(x: np.ndarray, fs: float, f1_Hz: float, fo_Hz: float, breaks, n_windows: int = 16) -> bool | None:
    """Does a second line at ``fo_Hz`` stand beside the fundamental throughout the record?

    A motor whose speed drifts spreads its line over a hump (with horns at the extremes of a slow
    sinusoidal drift, edges for a ramp) that a long spectrum shows as several peaks; in shorter
    windows it is one line that moves.  A second source is a line that stays beside it.  In up to
    ``n_windows`` windows that resolve the two (4 bins apart), count those that hold *two* peaks:
    one at ``fo`` (+-1 bin) and another at least 3 bins from it on the fundamental's side, each
    above the Hann window's sidelobes (-26 dB under the window's largest) and 3 dB over the valley
    between them.  A line is there when at least half of the windows show the pair.  Returns None
    when fewer than four windows fit in the record (undecided: one or two windows cannot show a
    pair *throughout*, and the horn of a slow sinusoidal drift, where the speed lingers, shows a
    ripple beside its peak in the one window that holds it).
    """
    sep = abs(fo_Hz - f1_Hz)
    if not sep > 0:
        return False
    Lw = int(math.ceil(max(4.0 / sep, 10.0 / f1_Hz) * fs))
    Lw, starts, _ = _segment_starts(x.size, Lw, breaks)
    if starts.size < MIN_WINDOWS or Lw > x.size:
        return None
    if starts.size > n_windows:
        starts = starts[np.linspace(0, starts.size - 1, n_windows).round().astype(int)]
    hann, _ = _segment_spectra(x, Lw, starts)
    r = Lw / fs
    k1, ko = f1_Hz * r, fo_Hz * r
    side = 1 if k1 > ko else -1
    lo = max(1, int(min(k1, ko) - 1.5 * sep * r))
    hi = min(hann.shape[1] - 2, int(max(k1, ko) + 1.5 * sep * r) + 1)
    kk = np.arange(lo, hi + 1)
    pair = 0
    for P in hann.astype(np.float64):
        top = float(P[kk].max())
        pk = kk[(P[kk] > P[kk - 1]) & (P[kk] >= P[kk + 1]) & (P[kk] >= 2.5e-3 * top)]
        at = pk[np.abs(pk - ko) <= 1]
        other = pk[(side * (pk - ko) >= 3)]
        if at.size == 0 or other.size == 0:
            continue
        a_ = int(at[np.argmax(P[at])])
        b_ = int(other[np.argmax(P[other])])
        lo_, hi_ = sorted((a_, b_))
        valley = float(P[lo_:hi_ + 1].min())
        if min(P[a_], P[b_]) >= 2.0 * valley:
            pair += 1
    return pair >= 0.5 * hann.shape[0]


def _run_tones(P: np.ndarray, K: int, L: int, fs: float, fmin: float, fmax: float, max_harmonics: int,
               max_other: int, name: str, near_Hz: tuple[float, float] | None = None,
               wide_Hz: tuple[float, float] | None = None, target_Hz: float | None = None) -> _RunTones:
    """The run-level tones of the averaged spectrum ``P`` (see the module's text).

    The fundamental is sought in ``fmin``-``fmax``; harmonics and other tones in ``wide_Hz`` (default
    the same band): a narrow band around a target chooses the fundamental, not what else is fitted.
    ``near_Hz = (f, tol)``: the fundamental is the strongest peak within ``tol`` of ``f`` (a finer
    spectrum of the same line); ``target_Hz``: the line the user's target names
    (:func:`_strongest_line`)."""
    notes: list[str] = []
    df = fs / L
    floor, thr, thr_other = _floor(P, K)
    kmin = max(2, int(math.ceil(fmin / df)))
    kmax = min(P.size - 3, int(math.floor(fmax / df)))
    if kmax <= kmin + 4:
        raise SignalError(f"the band {fmin:g}-{fmax:g} Hz holds too few DFT bins at this segment length "
                          f"({L / fs:.3g} s): the record is too short", where=name)
    peaks = _find_peaks(P, thr, distance=4)
    inband = peaks[(peaks >= kmin) & (peaks <= kmax)]
    above = peaks[(peaks > kmax) & (peaks < P.size - 1)]
    wmin, wmax = wide_Hz if wide_Hz is not None else (fmin, fmax)
    kmin_w = max(2, int(math.ceil(min(wmin, fmin) / df)))
    kmax_w = min(P.size - 3, int(math.floor(max(wmax, fmax) / df)))
    if inband.size == 0:
        msg = (f"no tone stands out above the noise between {fmin:g} and {fmax:g} Hz (the band searched; "
               "--fmin and --fmax widen it)")
        if above.size:
            ka = above[np.argmax(P[above])]
            msg += (f"; the strongest tone lies at {ka * df:.1f} Hz, above {fmax:g} Hz (near the anti-alias edge "
                    f"at {ANTI_ALIAS_FRACTION:g} fs, where the DAQ's filter distorts amplitudes): sample faster")
        raise SignalError(msg, where=name)
    kp = _strongest_line(P, floor, thr, inband, None if target_Hz is None else target_Hz / df)
    if near_Hz is not None:
        close = inband[np.abs(inband * df - near_Hz[0]) <= near_Hz[1]]
        if close.size:
            kp = int(close[np.argmax(P[close])])
    if above.size and P[above].max() > P[kp]:
        ka = above[np.argmax(P[above])]
        notes.append(f"a stronger tone at {ka * df:.1f} Hz lies above {fmax:g} Hz (near the anti-alias edge, "
                     f"> {ANTI_ALIAS_FRACTION:g} fs) and was not analysed")
    # the strongest peak may be a harmonic of a weaker fundamental (a strongly distorted vibration)
    for _ in range(0 if near_Hz is not None or target_Hz is not None else 3):
        moved = False
        for d in (3, 2):
            target = kp / d
            if target < kmin:
                continue
            near = inband[np.abs(inband - target) <= max(2.0, 0.02 * target)]
            if near.size and P[near].max() >= 0.01 * P[kp]:
                kp = int(near[np.argmax(P[near])])
                moved = True
                break
        if not moved:
            break
    hw1 = _hump_halfwidth(P, thr, kp, cap=max(8, int(0.1 * kp)))
    # refine the fundamental's bin by a parabola on log power (only for the search windows)
    k1 = float(kp) + _parabola(P, kp)
    orders = [1]
    used = []
    for h in range(2, max_harmonics + 1):
        kh = h * k1
        if kh > kmax_w:
            break
        near = peaks[np.abs(peaks - kh) <= 2.0 + h * (hw1 - 4 + 0.1)]
        if near.size:
            orders.append(h)
            used.extend(near.tolist())
    # the other tones: significant peaks away from every multiple of the fundamental
    others: list[tuple[float, float]] = []
    wide = peaks[(peaks >= kmin_w) & (peaks <= kmax_w)]
    cand = [k for k in wide if k != kp and k not in used and P[k] > thr_other[k]]
    cand.sort(key=lambda k: -P[k])
    for k in cand:
        h = max(1, int(round(k / k1)))
        if abs(k - h * k1) <= 6.0 + h * (hw1 - 4 + 0.1):
            continue                      # a harmonic (perhaps a weak, unfitted one) or the hump
        if any(abs(k - ko) < 4 for ko, _ in others):
            continue
        if len(others) >= max_other:
            break
        hw = _hump_halfwidth(P, thr, int(k), cap=max(8, int(0.1 * k)))
        others.append((float(k) + _parabola(P, int(k)), hw))
    return _RunTones(k1, hw1, orders, others, floor, thr, notes)


def _parabola(P: np.ndarray, k: int) -> float:
    if k <= 0 or k >= P.size - 1:
        return 0.0
    a, b, c = np.log(np.maximum(P[k - 1:k + 2].astype(np.float64), 1e-300))
    den = a - 2 * b + c
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) if den < 0 else 0.0


def _engine_orders(freqs: Sequence[float], tol: float) -> list[tuple[str, float]]:
    """Name the other tones: orders 1..12 of the lowest tone that most others are multiples of.

    A lone other tone is "engine order 1"; among several, a tone with no multiple and no base
    is "tone" (unrelated).
    """
    f = list(freqs)
    if not f:
        return []
    if len(f) == 1:
        return [("engine order", 1.0)]

    def order(g: float, b: float) -> int:
        if g == b:
            return 1
        k = int(round(g / b))
        return k if 2 <= k <= 12 and abs(g - k * b) <= max(tol, 0.002 * g) else 0

    best_base, best_n = None, 1
    for b in sorted(f):
        nmult = sum(1 for g in f if order(g, b))
        if nmult > best_n:
            best_base, best_n = b, nmult
    if best_base is None:
        return [("tone", float("nan"))] * len(f)
    out = []
    for g in f:
        k = order(g, best_base)
        out.append(("engine order", float(k)) if k else ("tone", float("nan")))
    return out


