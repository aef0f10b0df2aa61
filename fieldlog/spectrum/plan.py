"""How a record is cut for the analysis: the segment length, the tones to fit, and why.

1. Segments of ``segment_s`` (2 s) give a first run spectrum and the fundamental (the line with
   the most power under its hump in the band searched, not the tallest peak: a drifting motor
   spreads its line lower than a steady engine order of less power; with a target, the line
   nearest it among those of at least a tenth of that power); they are lengthened to hold 10
   periods of it.
2. The tones are detected in a spectrum of segments holding 60 periods (capped by the record):
   a tone 10 % from the fundamental then lies 6 bins away, resolved by the Blackman-Harris window.
3. A tone within 20 % of the fundamental is kept only when it stands beside the fundamental
   throughout (:func:`~fieldlog.spectrum.tones.side_by_side`, in four windows at least): the hump
   of a drifting motor is one tone, not two.  A peak inside the hump that the record is too short
   to watch so is part of the fundamental; one beside it, a line when a 6 dB valley parts them.
4. The fitted segments are long enough to hold such a neighbour 8 bins away (separate peaks, a
   well-posed joint fit), and short enough that the record holds three of them (the
   stationarity test needs several); where it cannot have both, 2.5 bins and four segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from fieldlog.errors import SignalError
from fieldlog.spectrum.checks import MIN_PERIODS
from fieldlog.spectrum.segmentation import _segment_spectra, _segment_starts
from fieldlog.spectrum.tones import _floor, _run_tones, _RunTones, side_by_side

__all__ = ["Plan", "plan_segments"]

DETECT_PERIODS = 60.0
NEAR_FRACTION = 0.2


@dataclass
class Plan:
    """The segmentation of one axis and the run-level tones, in bins of the fitted segments."""

    L: int
    starts: np.ndarray
    hann: np.ndarray = field(repr=False)
    bh: np.ndarray = field(repr=False)
    run: _RunTones
    f1_Hz: float
    notes: list[str]
    stretches: list[tuple[int, int]]


def _stretches(n: int, breaks: Sequence[int] | None) -> list[tuple[int, int]]:
    cuts = sorted({int(b) for b in (breaks or ()) if 0 < int(b) < n})
    return list(zip([0] + cuts, cuts + [n]))


DETECT_SEGMENTS = 128        # the detection spectrum averages at most this many segments, spread over the record


def _spectra(x, L_req, breaks, detect: bool = False):
    L, starts, notes = _segment_starts(x.size, L_req, breaks)
    if detect and starts.size > DETECT_SEGMENTS:      # a long record: a sample of its segments finds its lines
        starts = starts[np.linspace(0, starts.size - 1, DETECT_SEGMENTS).round().astype(np.int64)]
    hann, bh = _segment_spectra(x, L, starts, hann=not detect)
    return L, starts, hann, bh, notes


def _in_hump(P: np.ndarray, run: _RunTones) -> list[int]:
    """Peaks inside the fundamental's hump, at most 20 dB under it and 3 dB over the valley towards it:
    a second line, or the horn of a drifting line (:func:`side_by_side` tells them apart)."""
    k1 = int(round(run.k1))
    lo, hi = max(1, int(k1 - run.hw1)), min(P.size - 2, int(k1 + run.hw1) + 1)
    kk = np.arange(lo, hi + 1)
    peaks = kk[(P[kk] > P[kk - 1]) & (P[kk] >= P[kk + 1]) & (P[kk] > run.threshold_bh[kk])]
    main = peaks[np.argmax(P[peaks])] if peaks.size else k1
    out = []
    for k in sorted(peaks, key=lambda k: -P[k]):
        if abs(k - main) < 4 or P[k] < 0.01 * P[main]:
            continue
        a, b = sorted((int(k), int(main)))
        if P[k] >= 2.0 * float(P[a:b + 1].min()) and all(abs(k - o) >= 4 for o in out):
            out.append(int(k))
    return out


def _valley_ok(P: np.ndarray, run: _RunTones, k: float, ratio: float) -> bool:
    """Does the peak near bin ``k`` stand ``ratio`` over the valley between it and the fundamental?"""
    kk, k1 = int(round(k)), int(round(run.k1))
    a, b = sorted((kk, k1))
    return bool(P[kk] >= ratio * float(P[a:b + 1].min()))


def plan_segments(x: np.ndarray, fs: float, segment_s: float | None, breaks: Sequence[int] | None, fmin: float,
                  fmax: float, max_harmonics: int, max_other: int, name: str,
                  wide_Hz: tuple[float, float] | None = None, target_Hz: float | None = None) -> Plan:
    """Choose the segments and the tones of one axis (see the module's text).

    ``fmin``-``fmax`` is where the fundamental is sought; ``wide_Hz`` where harmonics and other
    tones are (default the same); ``target_Hz`` (the user's target) names the fundamental's line.

    Raises
    ------
    SignalError
        Fewer than 10 periods of the fundamental in the record, or no tone in the band.
    """
    notes: list[str] = []
    stretches = _stretches(x.size, breaks)
    longest = max(b - a for a, b in stretches)
    L_req = x.size if segment_s is None else max(16, int(round(float(segment_s) * fs)))
    L0 = L_req
    for _attempt in range(3):
        L, starts, hann, bh, seg_notes = _spectra(x, L_req, breaks)
        run = _run_tones(bh, starts.size, L, fs, fmin, fmax, max_harmonics, max_other, name, wide_Hz=wide_Hz,
                         target_Hz=target_Hz)
        f1 = run.k1 * fs / L
        total = f1 * x.size / fs
        if total < MIN_PERIODS:
            raise SignalError(f"only {total:.1f} periods of the {f1:.3g} Hz tone in {x.size / fs:.3g} s: at least "
                              f"{MIN_PERIODS} are needed", where=name)
        if f1 * L / fs < MIN_PERIODS and L < longest:
            L_req = int(math.ceil(MIN_PERIODS * 1.05 * fs / f1))
            continue
        break
    # detection: 60 periods and four first segments a segment (a tone 10 % away, or one in the
    # fundamental's hump, is resolved), at least two segments where the record allows
    L_det = max(L, int(math.ceil(DETECT_PERIODS * fs / f1)), 4 * L0)
    L_det = min(L_det, longest if L_det > longest // 2 and DETECT_PERIODS * fs / f1 > longest // 2 else longest // 2)
    P_det = bh
    if L_det > L:
        Ld, st_d, _, bh_d, _ = _spectra(x, L_det, breaks, detect=True)
        run_d = _run_tones(bh_d, st_d.size, Ld, fs, fmin, fmax, max_harmonics, max_other, name,
                           near_Hz=(f1, (run.hw1 + 2) * fs / L), wide_Hz=wide_Hz)
        if abs(run_d.k1 * fs / Ld - f1) <= (run.hw1 + 2) * fs / L:     # the same line, better resolved
            run, f1, L_run, P_det = run_d, run_d.k1 * fs / Ld, Ld, bh_d
        else:
            L_run = L
    else:
        L_run = L
    # a tone near the fundamental is kept only when it stands beside it throughout
    others_Hz: list[tuple[float, float]] = []
    # a peak within 20 % of the fundamental (the horn of a drifting line, or a second line) is a tone
    # only when it stands beside the fundamental throughout; further away, a peak is a tone
    cands = [(k * fs / L_run, hw * fs / L_run, False) for k, hw in run.others]
    cands += [(k * fs / L_run, 4 * fs / L_run, True) for k in _in_hump(P_det, run)]
    for fo, hwo, inside in cands:
        if len(others_Hz) >= max_other:
            break
        if inside or abs(fo - f1) <= NEAR_FRACTION * f1:
            verdict = side_by_side(x, fs, f1, fo, breaks)
            if verdict is None:               # too short to watch: a clear valley (6 dB) makes a line beside the
                # hump a line; a peak inside the hump stays part of the drifting fundamental
                verdict = False if inside else _valley_ok(P_det, run, fo * L_run / fs, 4.0)
            if not verdict:
                if verdict is False:
                    where = "within 5 %" if abs(fo - f1) <= 0.05 * f1 else f"{100 * abs(fo / f1 - 1):.0f} % from"
                    notes.append(f"the peak at {fo:.2f} Hz ({where} of the fundamental) comes and goes with it: a "
                                 "drifting speed (or a damped resonance) spreads one line, taken as the fundamental")
                continue
        others_Hz.append((fo, hwo))
    # the fitted segments: a near neighbour 8 bins away, three segments in all where possible
    near = [abs(fo - f1) for fo, _ in others_Hz if abs(fo - f1) <= NEAR_FRACTION * f1]
    need = max([L, int(math.ceil(MIN_PERIODS * 1.05 * fs / f1))] + [int(math.ceil(8 * fs / d)) for d in near])
    if sum((b - a) // need for a, b in stretches) < 3:
        need = max(longest // 4, int(math.ceil(MIN_PERIODS * 1.05 * fs / f1)),
                   max([int(math.ceil(2.5 * fs / d)) for d in near], default=0), 16)
    L_fit = min(longest, max(need, 16)) if segment_s is not None else x.size
    if L_fit != L:
        why = []
        if f1 * L0 / fs < MIN_PERIODS:
            why.append(f"to hold {MIN_PERIODS} periods of {f1:.3g} Hz")
        if near:
            why.append(f"to resolve the tone {min(near):.3g} Hz from the fundamental")
        if L_fit < L:
            why.append("to test for a drifting speed with four segments")
        verb = "lengthened" if L_fit > L0 else "shortened"
        notes.append(f"segments {verb} from {L0 / fs:.3g} s to {L_fit / fs:.3g} s " + " and ".join(why or ["(fit)"]))
        L, starts, hann, bh, seg_notes = _spectra(x, L_fit, breaks)
    # the run tones in bins of the fitted segments (the floor of their own spectrum)
    r = L / fs
    floor, thr, _ = _floor(bh, starts.size)
    hw1 = max(4.0, run.hw1 * L / L_run)
    fit_run = _RunTones(k1=f1 * r, hw1=hw1, orders=list(run.orders),
                        others=[(fo * r, max(4.0, hwo * r)) for fo, hwo in others_Hz], floor_bh=floor,
                        threshold_bh=thr, notes=list(run.notes))
    notes.extend(seg_notes)
    return Plan(L=L, starts=starts, hann=hann, bh=bh, run=fit_run, f1_Hz=f1, notes=notes, stretches=stretches)
