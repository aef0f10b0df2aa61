"""The baseband residual of a tracked fundamental: its noise level and the steady lines it holds.

Helpers of :mod:`~fieldlog.spectrum.track`: the noise level is read from the residual's periodogram
away from the fundamental's excursion and the other tones (a misfit of the fundamental stays near it);
a residual line is an engine order only if it is there in every quarter of the span.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def _noise_var(e: np.ndarray, fs_d: float, H2: np.ndarray, busy: np.ndarray) -> tuple[float, int]:
    """Complex noise variance per sample of a flat-passband baseband, and the bins it rests on.

    From the residual's periodogram divided by the filter's power response ``H2`` (the noise
    is flat before the filter), over the bins the filter passes (``H2 >= 0.25``) that hold
    neither the fundamental nor another tone (``busy``): a misfit of the fundamental, which
    stays near it, does not pass for noise.
    """
    R2 = np.abs(np.fft.fft(e)) ** 2 / e.size
    sel = (H2 >= 0.25) & ~busy
    if np.count_nonzero(sel) < 16:
        sel = H2 >= 0.25
    return float(np.mean(R2[sel] / H2[sel])), int(np.count_nonzero(sel))


def _busy(nu: np.ndarray, f_t: np.ndarray, f_c: float, delta: float, offs: Sequence[float], T: float,
          width: float = 1.0, bins: float = 4.0) -> np.ndarray:
    """Baseband bins near the fundamental's excursion (plus ``width`` times the spline's bandwidth and ``bins``
    bins) or another tone."""
    pad = width / delta + bins / T
    busy = (nu >= float(f_t.min()) - f_c - pad) & (nu <= float(f_t.max()) - f_c + pad)
    for d in offs:
        busy |= np.abs(nu - d) <= 4.0 / T
    return busy


def _steady_line(e: np.ndarray, tt: np.ndarray, d0: float, T: float, parts: int = 4) -> float | None:
    """The refined offset of a residual line near ``d0`` (Hz) if it is there in every quarter of the span, else
    None: a line is steady; the misfit of a step or a burst of noise is not (it lives in one or two quarters)."""
    grid = d0 + np.linspace(-0.5, 0.5, 11) / T
    amp = np.abs(np.exp(-2j * math.pi * np.outer(grid, tt)) @ e)
    d = float(grid[int(np.argmax(amp))])
    q = np.array_split(e * np.exp(-2j * math.pi * d * tt), parts)
    a = np.array([abs(v.mean()) for v in q])
    return d if a.min() >= 0.3 * a.max() else None
