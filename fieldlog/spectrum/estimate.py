"""The vibration of one axis (and of several): the stationary estimate, or the tracked one when the speed drifts.

Per axis: the record is cut into segments (:mod:`~fieldlog.spectrum.plan`) and each is fitted
(:mod:`~fieldlog.spectrum.segfit`).  Their phases, linked across segments
(:mod:`~fieldlog.spectrum.combine`), give the *stationary* estimate, efficient over the analysed
span, and test it: when the phases or the amplitudes scatter more than the fits' noise allows
(p < 1e-3), or a segment cannot be fitted with one steady tone, the motor's speed drifts and the
fundamental is *tracked* in time (:mod:`~fieldlog.spectrum.track`).  The result says which model
it used and why, and what the speed did (``drift``).

Uncertainty: the frequency's u95 holds the statistical part and, for the tracked model, its
estimated bias; the amplitudes' also hold the accelerometer's sensitivity tolerance, taken as a
rectangular distribution (GUM, JCGM 100:2008, 4.3.7) and added in quadrature.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Mapping, Sequence

import numpy as np

from fieldlog.errors import SignalError, SignalWarning
from fieldlog.spectrum.checks import ANTI_ALIAS_FRACTION, check_expected, check_signal
from fieldlog.spectrum.combine import Linked, link_segments, merge
from fieldlog.spectrum.kernels import prefer_numba
from fieldlog.spectrum.plan import Plan, plan_segments
from fieldlog.spectrum.results import AxisResult, SpectrumResult, Tone
from fieldlog.spectrum.segfit import fit_segments, peak_to_peak_m
from fieldlog.spectrum.segmentation import _BH
from fieldlog.spectrum.tones import _engine_orders

__all__ = ["estimate_vibration", "analyse", "default_band", "MODELS", "DEFAULT_SENSITIVITY_TOLERANCE_PERCENT"]

MODELS = ("auto", "stationary", "tracked")
STATIONARY_LEVEL = 1e-3          # p-value below which the stationary model is rejected
DEFAULT_FMIN_HZ = 1.0
DEFAULT_SENSITIVITY_TOLERANCE_PERCENT = 2.0
SENSITIVITY_TOLERANCE_SOURCE = (
    "default 2 %: the expanded uncertainty a comparison calibration (ISO 16063-21) typically gives an "
    "accelerometer's sensitivity at its reference frequency; a sensor used at its datasheet's nominal "
    "sensitivity is known only to 5-10 %: give the device profile's sensitivity_tolerance_percent or "
    "--sensitivity-tolerance")
_Z95 = 1.959963984540054


def default_band(fs_Hz: float, expected_Hz: float | None = None, fmin_Hz: float | None = None,
                 fmax_Hz: float | None = None) -> tuple[float, float]:
    """The band searched for the fundamental: 1 Hz to 0.45 fs, or within a factor 1.5 of the expected frequency.

    Examples
    --------
    >>> default_band(5120.0)
    (1.0, 2304.0)
    >>> default_band(5120.0, expected_Hz=45.05)
    (30.033333333333335, 67.575)
    """
    edge = ANTI_ALIAS_FRACTION * fs_Hz
    if expected_Hz is not None:
        lo, hi = max(DEFAULT_FMIN_HZ, expected_Hz / 1.5), min(edge, 1.5 * expected_Hz)
    else:
        lo, hi = DEFAULT_FMIN_HZ, edge
    return (float(fmin_Hz) if fmin_Hz is not None else lo), (float(fmax_Hz) if fmax_Hz is not None else hi)


# --------------------------------------------------------------------------- one axis
def estimate_vibration(acceleration_m_s2: np.ndarray, fs_Hz: float, *, segment_s: float | None = 2.0,
                       fmin_Hz: float | None = None, fmax_Hz: float | None = None, max_harmonics: int = 8,
                       max_other_tones: int = 4, breaks: Sequence[int] | None = None,
                       expected_Hz: float | None = None, name: str = "signal", axis: str | None = None,
                       solver: str = "gauss-newton", model: str = "auto",
                       sensitivity_tolerance_percent: float | None = None) -> AxisResult:
    """The vibration of one axis: frequency, displacement amplitude, harmonics, other tones, drift.

    Parameters
    ----------
    acceleration_m_s2 : ndarray
        Acceleration samples, m/s² (1-D, uniformly sampled).
    fs_Hz : float
        Sample rate, Hz.
    segment_s : float or None
        Segment length, s (default 2; adapted, see :mod:`~fieldlog.spectrum.plan`).  ``None``:
        the whole record is one segment.
    fmin_Hz, fmax_Hz : float, optional
        Band searched for the fundamental (:func:`default_band`: 1 Hz to 0.45 fs, or around
        ``expected_Hz``).
    max_harmonics : int
        Highest harmonic order fitted (those seen in the run spectrum below ``fmax_Hz``).
    max_other_tones : int
        Strongest non-harmonic tones fitted jointly (and reported).
    breaks : sequence of int, optional
        Sample indices where continuity breaks (recording gaps): no segment spans one.
    expected_Hz : float, optional
        The frequency the user expects (the tuning target): it centres the default band; above
        the Nyquist frequency or the anti-alias edge it cannot be measured and
        :class:`SignalError` is raised.
    name, axis : str
        Channel name and vehicle axis, for messages and the result.
    solver : {"gauss-newton", "scipy"}
        See :func:`~fieldlog.spectrum.fit.fit_tones`.
    model : {"auto", "stationary", "tracked"}
        ``"auto"`` (default): stationary unless the data reject it; the others force a model.
    sensitivity_tolerance_percent : float, optional
        The accelerometer's sensitivity tolerance, % (default
        :data:`DEFAULT_SENSITIVITY_TOLERANCE_PERCENT`): it enters the amplitudes' u95.

    Returns
    -------
    AxisResult

    Raises
    ------
    SignalError
        NaN, constant, clipped, too short (< 10 periods), no tone above the noise in the band
        (the message gives the band and the options that widen it), a tone only near the
        anti-alias edge, an expected tone above Nyquist.

    Examples
    --------
    >>> import numpy as np
    >>> fs = 2000.0; t = np.arange(40000) / fs
    >>> a = 100 * np.sin(2 * np.pi * 60 * t) + 30 * np.sin(2 * np.pi * 120 * t)
    >>> a += np.random.default_rng(0).normal(0, 5, t.size)
    >>> r = estimate_vibration(a, fs)
    >>> [h.order for h in r.harmonics], round(r.frequency_Hz, 3), r.model
    ([2.0], 60.0, 'stationary')
    """
    x = np.asarray(acceleration_m_s2, dtype=np.float64)
    check_signal(x, fs_Hz, name)
    fs = float(fs_Hz)
    prefer_numba(x.size)
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    if expected_Hz is not None:
        check_expected(float(expected_Hz), fs, name)
    fmin, fmax = default_band(fs, expected_Hz, fmin_Hz, fmax_Hz)
    notes = _band_notes(fs, fmin, fmax, name)
    if segment_s is not None and not (float(segment_s) > 0):
        raise SignalError(f"the segment length must be positive, got {segment_s!r} s", where=name)
    tol = DEFAULT_SENSITIVITY_TOLERANCE_PERCENT if sensitivity_tolerance_percent is None \
        else float(sensitivity_tolerance_percent)
    if not (0 <= tol < 100):
        raise SignalError(f"the sensitivity tolerance must be in [0, 100) %, got {tol:g}", where=name)
    tol_source = SENSITIVITY_TOLERANCE_SOURCE if sensitivity_tolerance_percent is None else "given"
    wide = default_band(fs, None, fmin_Hz, fmax_Hz)            # harmonics and other tones: the whole band
    plan = plan_segments(x, fs, segment_s, breaks, fmin, fmax, max_harmonics, max_other_tones, name,
                         wide_Hz=(min(wide[0], fmin), max(wide[1], fmax)), target_Hz=expected_Hz)
    notes.extend(plan.notes)
    notes.extend(plan.run.notes)
    if plan.f1_Hz > ANTI_ALIAS_FRACTION * fs:
        notes.append(f"the fundamental {plan.f1_Hz:.1f} Hz lies above {ANTI_ALIAS_FRACTION:g} fs: near the "
                     "anti-alias edge its amplitude may be attenuated")
    res = fit_segments(x, fs, plan.L, plan.starts, plan.hann, plan.run, name, solver)
    est = _estimate(x, fs, plan, res, model, name, notes)
    return _assemble(est, res, plan, fs, name, axis, notes, tol, tol_source)


def _band_notes(fs: float, fmin: float, fmax: float, name: str) -> list[str]:
    nyq = fs / 2
    if fmax > nyq:
        raise SignalError(f"fmax {fmax:g} Hz is above the Nyquist frequency {nyq:g} Hz", where=name)
    if not (0 <= fmin < fmax):
        raise SignalError(f"empty band {fmin:g}-{fmax:g} Hz", where=name)
    if fmax > ANTI_ALIAS_FRACTION * fs * (1 + 1e-9):
        return [f"the band reaches {fmax:g} Hz, above the anti-alias edge ({ANTI_ALIAS_FRACTION:g} fs = "
                f"{ANTI_ALIAS_FRACTION * fs:g} Hz): amplitudes there may be attenuated by the DAQ's filter"]
    return []


# --------------------------------------------------------------------------- the estimate
class _Est:
    """The headline numbers of either model, before assembly."""

    def __init__(self, model: str, reason: str, f: float, var_f: float, bias_f: float, A: float, var_A: float,
                 X: float, var_X: float, bias_X: float, spans: list[tuple[float, float]]) -> None:
        self.model, self.reason = model, reason
        self.f, self.var_f, self.bias_f = f, var_f, bias_f
        self.A, self.var_A = A, var_A
        self.X, self.var_X, self.bias_X = X, var_X, bias_X
        self.spans = spans
        self.harm_A: np.ndarray | None = None          # per order (fundamental first), tracked model
        self.harm_cs: tuple[np.ndarray, np.ndarray] | None = None
        self.snr_dB: float | None = None
        self.tracks: list[tuple[int, Any]] = []


def _valid(res: dict[str, np.ndarray]) -> np.ndarray:
    return (np.isfinite(res["f"]) & (res["uf"] > 0) & np.isfinite(res["uph"][:, 0]) & (res["uph"][:, 0] > 0)
            & (res["uA"] > 0) & np.isin(res["reason"], ["", "fit did not converge"]))


def _noise_ratio(plan: Plan, res: dict[str, np.ndarray], ok: np.ndarray) -> float:
    """Noise near the fundamental (the run spectrum's floor) over the fits' broadband residual variance.

    Coloured noise (soil, the engine's broadband) makes the two differ; within 25 % they are taken
    as equal (the floor's own scatter)."""
    k = int(round(plan.run.k1))
    if not (0 <= k < plan.run.floor_bh.size) or not ok.any():
        return 1.0
    norm = plan.L * (_BH[0] ** 2 + (_BH[1] ** 2 + _BH[2] ** 2 + _BH[3] ** 2) / 2)
    local = float(plan.run.floor_bh[k]) / norm
    r = local / float(np.mean(res["s2"][ok]))
    return r if (r > 1.25 or r < 0.8) and np.isfinite(r) and r > 0 else 1.0


def _linked(res, plan: Plan, fs: float, ok: np.ndarray, ratio: float) -> tuple[Linked | None, bool, int]:
    """The phase-linked stationary estimate over every stretch, whether it could be tested, and the
    number of segments whose fit failed or did not converge."""
    t_mid = (plan.starts + plan.L / 2) / fs
    orders = np.asarray(plan.run.orders, dtype=np.float64)
    parts = []
    testable = False
    for a, b in plan.stretches:
        sel = np.flatnonzero(ok & (plan.starts >= a) & (plan.starts + plan.L <= b))
        if sel.size == 0:
            continue
        A = res["harm_A"][sel]
        vA = (np.array([res["uA"][sel]]).T ** 2) * np.ones_like(A) * ratio
        # harmonics' amplitude variance: the fundamental's (same noise, same segment)
        parts.append(link_segments(t_mid[sel], res["f"][sel], res["uf"][sel] ** 2 * ratio, res["ph"][sel],
                                   res["uph"][sel] ** 2 * ratio, A, vA, orders))
        testable |= sel.size >= 3
    fitted = np.isin(res["reason"], ["", "fit did not converge"]) & np.isfinite(res["f"])
    bad = int(np.count_nonzero((res["reason"] == "fit did not converge")
                               | (res["reason"] == "the fit wandered off the peak")
                               | (~fitted & (res["reason"] != "fundamental not above the noise"))))
    return (merge(parts) if parts else None), testable, bad


def _estimate(x: np.ndarray, fs: float, plan: Plan, res: dict[str, np.ndarray], model: str, name: str,
              notes: list[str]) -> _Est:
    ok = _valid(res)
    ratio = _noise_ratio(plan, res, ok)
    if ratio != 1.0:
        notes.append(f"the noise near the fundamental is {math.sqrt(ratio):.2g}x the record's broadband noise "
                     "(coloured noise): the uncertainties use the local level")
    link, testable, bad = _linked(res, plan, fs, ok, ratio)
    why = ""
    drifting = False
    if link is not None and testable:
        p_ph, p_A = link.p_phase, link.p_amp
        if p_ph < STATIONARY_LEVEL or p_A < STATIONARY_LEVEL:
            drifting = True
            why = (f"the segments' phases and frequencies (p = {p_ph:.2g}) or amplitudes (p = {p_A:.2g}) do not "
                   "follow one steady tone")
        elif bad:
            drifting = True
            why = f"{bad} segment(s) cannot be fitted with one steady tone"
        else:
            why = f"one steady tone fits every segment (p = {p_ph:.2g} for the phases, {p_A:.2g} for the amplitudes)"
    elif link is None:
        drifting = True
        why = "no segment can be fitted with one steady tone"
    elif plan.starts.size >= 3:
        drifting = True
        why = (f"only {int(np.count_nonzero(ok))} of {plan.starts.size} segments hold the fundamental as one steady "
               "tone")
    else:
        why = "too few segments to test for a drifting speed: one steady tone assumed"
    use_track = model == "tracked" or (model == "auto" and drifting)
    if use_track:
        est = _tracked(x, fs, plan, res, ok, name, notes, why if model == "auto" else "requested")
        # the segments' fits can check the track only where every one of them holds the fundamental and
        # they find it steady (within 0.1 %: a real drift or step moves them more)
        steady = ok.all() and float(np.ptp(res["f"][ok])) < 1e-3 * float(np.median(res["f"][ok]))
        slip = _slipped(est, res, plan, fs, ok) if est is not None and model == "auto" and steady else None
        if slip:
            notes.append(slip)
            est = None
        if est is not None:
            return est
        if link is None:
            raise SignalError("the fundamental can neither be fitted as a steady tone in any segment nor followed "
                              "in time (the stretches are too short)", where=name)
        if not slip:
            notes.append("the speed drifts but the record is too short to follow it in time: the mean of the "
                         "segments, with the uncertainty of their scatter")
        return _segment_mean(res, plan, fs, ok, link, why)
    return _stationary(link, plan, fs, ok, why if model == "auto" else "requested")


def _segment_mean(res, plan: Plan, fs: float, ok: np.ndarray, link: Linked, why: str) -> _Est:
    """When neither one steady tone nor the track holds: the mean of the segments' own values, with a
    Student-t interval from their scatter (a drift moves them; it does not bias their mean)."""
    est = _stationary(link, plan, fs, ok, why + "; the mean of the segments, the uncertainty from their scatter")
    K = int(np.count_nonzero(ok))
    if K < 2:
        return est
    f, A = res["f"][ok], res["A"][ok]
    X = res["X"][ok]
    # the t factor of K - 1 degrees of freedom, as a multiple of the normal 1.96 (u95 = 1.96 u below)
    t = (_t975(K - 1) if K > 2 else 12.706) / _Z95
    est.f, est.var_f = float(f.mean()), max(float(f.var(ddof=1)) / K, link.var_f) * t * t
    est.A, est.var_A = float(A.mean()), max(float(A.var(ddof=1)) / K, float(link.var_A[0])) * t * t
    est.X, est.var_X = float(X.mean()), max(float(X.var(ddof=1)) / K, est.var_X) * t * t
    est.model = "segments"
    return est


def _t975(dof: int) -> float:
    """Student's t 97.5 % quantile (Cornish-Fisher expansion about the normal; 0.1 % from 3 degrees of freedom)."""
    z = _Z95
    g1 = (z ** 3 + z) / 4
    g2 = (5 * z ** 5 + 16 * z ** 3 + 3 * z) / 96
    g3 = (3 * z ** 7 + 19 * z ** 5 + 17 * z ** 3 - 15 * z) / 384
    return z + g1 / dof + g2 / dof ** 2 + g3 / dof ** 3


def _slipped(est: _Est, res, plan: Plan, fs: float, ok: np.ndarray) -> str | None:
    """Does the tracked frequency disagree with the segments' own fits?

    Other lines of comparable strength near the fundamental, not quite steady themselves, can pull
    the tracked phase.  A steady-tone fit of a segment measures the frequency averaged with the
    weights ``T^2/4 - tau^2`` (the least-squares slope of the phase); the track's frequency averaged
    so must agree with it within the fit's noise.  Where the mean squared disagreement exceeds 25
    times that noise, the track's segment means range over more than twice the fits' (a real drift
    moves both) and most segments disagree by over 5 times their noise (a short step moves the
    track in one or two), the track is rejected."""
    q, n = 0.0, 0
    pr, fi, uu = [], [], []
    for a, tr in est.tracks:
        for s in np.flatnonzero(ok):
            lo, hi = (plan.starts[s] - a) / fs, (plan.starts[s] + plan.L - a) / fs
            m = (tr.t_s >= lo) & (tr.t_s <= hi)
            if lo >= tr.span_s[0] and hi <= tr.span_s[1] and np.count_nonzero(m) >= 3:
                tau = tr.t_s[m] - 0.5 * (lo + hi)
                w = np.maximum(0.25 * (hi - lo) ** 2 - tau ** 2, 0.0)
                pred = float(np.sum(w * tr.frequency_Hz[m]) / np.sum(w))
                q += ((pred - float(res["f"][s])) / float(res["uf"][s])) ** 2
                n += 1
                pr.append(pred)
                fi.append(float(res["f"][s]))
                uu.append(float(res["uf"][s]))
    if n < 3 or q / n <= 25.0:
        return None
    # a speed that really drifts or steps moves the fits as much as the track; a slipping track wanders
    # where the fits stay put, in most segments (a short step moves the track in one or two)
    z = np.abs(np.asarray(pr) - np.asarray(fi)) / np.asarray(uu)
    if np.ptp(pr) <= 2.0 * np.ptp(fi) + 4.0 * float(np.median(uu)) or float(np.median(z)) <= 5.0:
        return None
    return (f"the frequency followed in time disagrees with the segments' own fits ({math.sqrt(q / n):.3g} times their "
            "noise): other lines near the fundamental pull its tracked phase; the steady-tone estimate is kept, its "
            "uncertainty widened to the scatter between segments")


def _stationary(link: Linked, plan: Plan, fs: float, ok: np.ndarray, why: str) -> _Est:
    f, A = link.f_Hz, float(link.A[0])
    w2 = (2 * math.pi * f) ** 2
    X = A / w2
    var_X = link.var_A[0] / w2 ** 2 + 4 * X ** 2 * link.var_f / f ** 2
    spans = []
    for a, b in plan.stretches:
        sel = plan.starts[(plan.starts >= a) & (plan.starts + plan.L <= b) & ok]
        if sel.size:
            spans.append((float(sel.min()) / fs, float(sel.max() + plan.L) / fs))
    est = _Est("stationary", why, f, link.var_f, 0.0, A, float(link.var_A[0]), X, var_X, 0.0, spans)
    est.harm_A = np.asarray(link.A, dtype=np.float64)
    return est


def _tracked(x: np.ndarray, fs: float, plan: Plan, res: dict[str, np.ndarray], ok: np.ndarray, name: str,
             notes: list[str], why: str) -> _Est | None:
    from fieldlog.spectrum.track import track_fundamental

    f_c = float(np.median(res["f"][ok])) if ok.any() else plan.f1_Hz
    # the other tones the plan found in the run spectrum (a line near the fundamental is one only when it
    # stood beside it throughout): the segments' fitted frequency where most of them saw it, else the run's
    others = []
    for g, (k, _hw) in enumerate(plan.run.others):
        v = res["oth_f"][ok, g] if ok.any() else np.array([])
        seen = ok.any() and np.isfinite(v).any() and res["seen"][ok, g + 1].mean() >= 0.5
        others.append(float(np.nanmedian(v)) if seen else float(k * fs / plan.L))
    # lines beside the fundamental that the run spectrum missed (an engine order taken for the edge of a drifting
    # line, or one the caller chose not to fit) are sought in the track's residual; where the segments find the
    # fundamental steady (within 0.1 %), only beyond 5 % of it: nearer lines are the run spectrum's to judge
    # (side by side), and a record of several close lines is not re-read by the track
    steady = ok.any() and float(np.ptp(res["f"][ok])) < 1e-3 * f_c
    beyond = 0.05 * f_c if steady else 0.0
    tracks = []
    for a, b in plan.stretches:
        try:
            tracks.append((a, track_fundamental(x[a:b], fs, f_c, others, name=name, lines_beyond_Hz=beyond)))
        except SignalError as exc:
            notes.append(f"samples {a}-{b}: {exc.message}")
    if not tracks:
        return None
    found = sorted({round(v, 2) for _, tr in tracks for v in tr.found_Hz})
    if found:
        notes.append("a steady line beside the fundamental at " + ", ".join(f"{v:.2f}" for v in found)
                     + " Hz (found in the residual of the track, not in the run spectrum) is fitted with it")
    T = np.array([tr.span_s[1] - tr.span_s[0] for _, tr in tracks])
    w = T / T.sum()

    def comb(attr: str) -> float:
        return float(np.sum(w * np.array([getattr(tr, attr) for _, tr in tracks])))

    def comb_var(attr: str) -> float:
        return float(np.sum(w ** 2 * np.array([getattr(tr, attr) ** 2 for _, tr in tracks])))

    spans = [(a / fs + tr.span_s[0], a / fs + tr.span_s[1]) for a, tr in tracks]
    knots = ", ".join(f"{tr.knot_spacing_s:.3g}" for _, tr in tracks)
    est = _Est("tracked", f"{why}: the instantaneous frequency is followed in time (knots every {knots} s)",
               comb("mean_frequency_Hz"), comb_var("mean_frequency_std_Hz"), comb("mean_frequency_bias_Hz"),
               comb("mean_acceleration_m_s2"), comb_var("mean_acceleration_std_m_s2"),
               comb("mean_displacement_m"), comb_var("mean_displacement_std_m"), comb("mean_displacement_bias_m"),
               spans)
    est.tracks = tracks
    _harmonics_along(x, fs, est, plan)
    snr = [(tr.mean_acceleration_m_s2 ** 2 / 2) / tr.noise_var_real for _, tr in tracks if tr.noise_var_real > 0]
    est.snr_dB = 10 * math.log10(float(np.mean(snr))) if snr else None
    return est


def _harmonics_along(x: np.ndarray, fs: float, est: _Est, plan: Plan) -> None:
    """Harmonic amplitudes (and phases relative to the fundamental) by projecting the record on the tracked
    phase: ``2 mean(x exp(-j h phi(t)))`` over the analysed span (order tracking)."""
    orders = np.asarray(plan.run.orders, dtype=np.float64)
    acc = np.zeros(orders.size, complex)
    n = 0
    for a, tr in est.tracks:
        i0, i1 = int(math.ceil(tr.span_s[0] * fs)), int(math.floor(tr.span_s[1] * fs)) + 1
        t = np.arange(i0, i1) / fs
        phi = tr.phase_at(t)
        seg = x[a + i0:a + i1] - x[a + i0:a + i1].mean()
        for j, h in enumerate(orders):
            acc[j] += 2 * np.sum(seg * np.exp(-1j * h * phi))
        n += t.size
    c = acc / max(n, 1)
    est.harm_A = np.abs(c)
    est.harm_cs = (c.real, -c.imag)        # x ~ a cos(h phi) + b sin(h phi): a = Re c, b = -Im c


# --------------------------------------------------------------------------- the result
def _assemble(est: _Est, res: dict[str, np.ndarray], plan: Plan, fs: float, name: str, axis: str | None,
              notes: list[str], tol: float, tol_source: str) -> AxisResult:
    ok = _valid(res)
    L, starts = plan.L, plan.starts
    K = starts.size
    t_mid = (starts + L / 2) / fs
    seg_f = res["f"].copy()
    seg_X = res["X"].copy()
    accepted = ok.copy()
    if est.model == "tracked":
        accepted[:] = False
        for a, tr in est.tracks:
            for s in range(K):
                lo, hi = (starts[s] - a) / fs, (starts[s] + L - a) / fs
                covered = min(hi, tr.span_s[1]) - max(lo, tr.span_s[0])
                if covered >= 0.5 * (hi - lo):          # the track's mean over the part it covers
                    m = (tr.t_s >= lo) & (tr.t_s <= hi)
                    if m.any():
                        seg_f[s] = float(tr.frequency_Hz[m].mean())
                        seg_X[s] = float(tr.displacement_m[m].mean())
                        accepted[s] = True
    if not accepted.any():
        accepted = ok.copy() if ok.any() else np.isfinite(seg_f)
    reason = res["reason"].copy()
    n_bad = int(K - np.count_nonzero(accepted))
    if n_bad and est.model == "stationary":
        why: dict[str, int] = {}
        for r in reason[~accepted]:
            why[str(r) or "outside the analysed span"] = why.get(str(r) or "outside the analysed span", 0) + 1
        notes.append(f"{n_bad} of {K} segments left out: " + "; ".join(f"{v} {k}" for k, v in why.items()))
    f_acc, X_acc = seg_f[accepted], seg_X[accepted]
    orders = np.asarray(plan.run.orders, dtype=np.float64)
    f = est.f
    # harmonics and the peak-to-peak displacement of the waveform
    harmonics = []
    if est.model == "tracked" and est.harm_A is not None and est.harm_cs is not None:
        cs = est.harm_cs
        p2p = peak_to_peak_m(cs[0][None, :], cs[1][None, :], orders, np.array([f]))
        hA = est.harm_A
    else:
        fitted = ok & np.isfinite(res["harm_cos"][:, 0])
        p2p = peak_to_peak_m(res["harm_cos"][fitted], res["harm_sin"][fitted], orders, res["f"][fitted]) \
            if fitted.any() else np.array([np.nan])
        hA = est.harm_A if est.harm_A is not None else np.nanmean(res["harm_A"][ok], axis=0)
    for j, h in enumerate(orders[1:], start=1):
        Ah = float(hA[j])
        harmonics.append(Tone("harmonic", float(h), float(h * f), Ah, 1e3 * Ah / (2 * np.pi * h * f) ** 2))
    others = _other_tones(res, plan, ok, fs, f, notes)
    # uncertainties: statistical (with the method's bias) and calibration, in quadrature
    u_f = math.sqrt(est.var_f + est.bias_f ** 2)
    u_A = math.sqrt(est.var_A)
    u_X = math.sqrt(est.var_X + est.bias_X ** 2)
    c = tol / 100.0 / math.sqrt(3.0)
    uc_A, uc_X = c * est.A, c * est.X
    if est.model == "tracked":
        notes.append(f"{est.reason}; run means over the analysed span")
    if est.snr_dB is not None:
        snr = est.snr_dB
    else:
        snr = 10 * math.log10(float(np.mean(res["A"][ok] ** 2 / 2)) / float(np.mean(res["s2"][ok]))) \
            if ok.any() else float("nan")
    segments = {"t_mid_s": t_mid, "frequency_Hz": seg_f, "frequency_std_Hz": res["uf"],
                "acceleration_amplitude_m_s2": res["A"], "displacement_mm": 1e3 * seg_X,
                "displacement_std_mm": 1e3 * res["uX"], "accepted": accepted, "reason": reason}
    f_axis = np.arange(plan.bh.size) * fs / L
    amp = 2.0 * np.sqrt(plan.bh) / (_BH[0] * L)          # Blackman-Harris amplitude spectrum, m/s² (0-peak)
    for msg in notes:
        warnings.warn(f"{name}: {msg}", SignalWarning, stacklevel=3)
    analysed = float(sum(b - a for a, b in est.spans))
    return AxisResult(
        name=name, axis=axis, fs_Hz=fs, segment_s=L / fs, analysed_s=analysed,
        frequency_Hz=f, frequency_u95_Hz=_Z95 * u_f,
        acceleration_amplitude_m_s2=est.A, acceleration_amplitude_u95_m_s2=_Z95 * math.hypot(u_A, uc_A),
        displacement_amplitude_mm=1e3 * est.X, displacement_u95_mm=1e3 * _Z95 * math.hypot(u_X, uc_X),
        displacement_peak_to_peak_mm=1e3 * float(np.nanmean(p2p)), snr_dB=snr,
        harmonics=harmonics, other_tones=others, segments=segments, segments_n=int(np.count_nonzero(accepted)),
        frequency_Hz_median=float(np.median(f_acc)) if f_acc.size else float("nan"),
        frequency_Hz_spread=_robust_spread(f_acc),
        displacement_mm_median=1e3 * float(np.median(X_acc)) if X_acc.size else float("nan"),
        displacement_mm_spread=1e3 * _robust_spread(X_acc),
        spectrum_f_Hz=f_axis.astype(np.float32), spectrum_amplitude_m_s2=amp.astype(np.float32),
        warnings=list(notes), model=est.model, model_reason=est.reason,
        drift=_drift(est, t_mid[accepted], f_acc, res["uf"][accepted]), spans_s=list(est.spans),
        frequency_bias_Hz=est.bias_f,
        acceleration_amplitude_u95_statistical_m_s2=_Z95 * u_A, acceleration_amplitude_u95_calibration_m_s2=_Z95 * uc_A,
        displacement_u95_statistical_mm=1e3 * _Z95 * u_X, displacement_u95_calibration_mm=1e3 * _Z95 * uc_X,
        displacement_bias_mm=1e3 * est.bias_X, sensitivity_tolerance_percent=tol,
        sensitivity_tolerance_source=tol_source)


def _other_tones(res, plan: Plan, ok: np.ndarray, fs: float, f: float, notes: list[str]) -> list[Tone]:
    """The other tones present in at least half of the fitted segments, named as engine orders where they can be."""
    run = plan.run
    others: list[Tone] = []
    if not run.others or not ok.any():
        return others
    present = res["seen"][ok, 1:].mean(axis=0) >= 0.5
    of = np.nanmean(res["oth_f"][ok], axis=0)[present]
    oA = np.nanmean(res["oth_A"][ok], axis=0)[present]
    names = _engine_orders(list(of), tol=fs / plan.L)
    for (kind, order), fo, Ao in zip(names, of, oA):
        others.append(Tone(kind, order, float(fo), float(Ao), 1e3 * float(Ao) / (2 * np.pi * fo) ** 2))
    lost = ~res["seen"][:, 0]
    if lost.any():
        there = [g for g in range(1, res["seen"].shape[1]) if res["seen"][lost, g].mean() >= 0.5
                 and not present[g - 1]]
        if there:
            notes.append(f"where the fundamental is missing ({int(lost.sum())} segments) the record holds "
                         + ", ".join(f"{run.others[g - 1][0] * fs / plan.L:.2f}" for g in there)
                         + " Hz instead: did the vibration change during the record?")
    near = [k * fs / plan.L for k, _ in run.others if abs(k * fs / plan.L - f) <= 0.05 * f]
    if near:
        notes.append("peaks at " + ", ".join(f"{v:.2f}" for v in near) + " Hz lie within 5 % of the "
                     "fundamental (modulation, a second source or a resonance rather than one pure tone): they are "
                     "fitted jointly, but read the result with care")
    return others


def _drift(est: _Est, t: np.ndarray, f: np.ndarray, uf: np.ndarray) -> dict[str, Any]:
    """What the speed did: the segments' frequency range, the linear rate (with its u95) and the largest rate
    between neighbouring segments."""
    d: dict[str, Any] = {"model": est.model, "segments": int(f.size)}
    if f.size == 0:
        return d
    d["frequency_range_Hz"] = [float(f.min()), float(f.max())]
    d["range_percent"] = float(100 * (f.max() - f.min()) / est.f)
    if f.size >= 3:
        w = 1.0 / np.maximum(uf, 1e-300) ** 2 if est.model == "stationary" else np.ones(f.size)
        tb = float(np.sum(w * t) / np.sum(w))
        sxx = float(np.sum(w * (t - tb) ** 2))
        slope = float(np.sum(w * (t - tb) * (f - np.sum(w * f) / np.sum(w))) / sxx)
        if est.model == "stationary":
            u = _Z95 / math.sqrt(sxx)
        else:
            r = f - (np.sum(w * f) / np.sum(w) + slope * (t - tb))
            u = _Z95 * math.sqrt(float(np.sum(r ** 2)) / max(f.size - 2, 1) / sxx)
        d["rate_Hz_per_s"] = slope
        d["rate_u95_Hz_per_s"] = u
        d["max_rate_Hz_per_s"] = float(np.max(np.abs(np.diff(f) / np.diff(t))))
    return d


def _robust_spread(v: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(v - np.median(v)))) if v.size else float("nan")


# --------------------------------------------------------------------------- several axes
def analyse(channels: Mapping[str, np.ndarray] | np.ndarray, fs_Hz: float | Mapping[str, float], *,
            axes: Mapping[str, str | None] | None = None, breaks: Mapping[str, Sequence[int]] | None = None,
            on_error: str = "raise", **options: Any) -> SpectrumResult:
    """Analyse several axes (channels) of acceleration; see :func:`estimate_vibration`.

    Parameters
    ----------
    channels : mapping of key -> ndarray, or a 1-D array
        Acceleration per axis (m/s²); the key is the result's axis key (``"y"`` or a name).
    fs_Hz : float or mapping of key -> float
        Sample rate(s), Hz.
    axes : mapping key -> vehicle axis, optional
    breaks : mapping key -> sample indices, optional
        Where each channel's continuity breaks.
    on_error : {"raise", "collect"}
        ``"collect"``: an axis that cannot be analysed (no tone, clipped ...) goes to
        ``result.errors`` and the others are still analysed; if none can be, the first error is
        raised.
    **options
        Passed to :func:`estimate_vibration` (``segment_s``, ``fmin_Hz``, ``fmax_Hz``, ...);
        ``sensitivity_tolerance_percent`` may be a mapping key -> value (per sensor).

    Returns
    -------
    SpectrumResult

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(20000) / 1000.0
    >>> r = analyse({"x": 50 * np.cos(2 * np.pi * 94 * t) + np.random.default_rng(0).normal(0, 1, t.size)}, 1000.0)
    >>> round(r.axes["x"].frequency_Hz, 2)
    94.0
    """
    if isinstance(channels, np.ndarray):
        channels = {"signal": channels}
    if on_error not in ("raise", "collect"):
        raise ValueError(f"on_error must be 'raise' or 'collect', got {on_error!r}")
    out: dict[str, AxisResult] = {}
    errors: dict[str, SignalError] = {}
    tol = options.pop("sensitivity_tolerance_percent", None)
    for key, values in channels.items():
        fs = fs_Hz[key] if isinstance(fs_Hz, Mapping) else fs_Hz
        ax = (axes or {}).get(key, key if key in ("x", "y", "z") else None)
        t_k = tol.get(key) if isinstance(tol, Mapping) else tol
        try:
            out[key] = estimate_vibration(values, fs, name=key, axis=ax, breaks=(breaks or {}).get(key),
                                          sensitivity_tolerance_percent=t_k, **options)
        except SignalError as exc:
            if on_error == "raise":
                raise
            errors[key] = exc
    if errors and not out:
        raise next(iter(errors.values()))
    return SpectrumResult(axes=out, errors=errors)


