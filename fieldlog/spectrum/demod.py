"""Complex demodulation of a record around a tone: a Kaiser-window lowpass FIR, the shift, the decimation.

The front end of the tracker (:mod:`~fieldlog.spectrum.track`, whose text gives the references):
the record shifted by the tone's frequency, lowpass filtered (a Kaiser-window FIR, Kaiser 1974) and
decimated, so that only the tone's neighbourhood is fitted (complex demodulation, Bingham, Godfrey and
Tukey 1967).
"""

from __future__ import annotations

import math

import numpy as np

from fieldlog.errors import SignalError

__all__ = ["design_lowpass", "demodulate", "ATTEN_DB"]

ATTEN_DB = 100.0


def design_lowpass(fs_Hz: float, pass_Hz: float, stop_Hz: float, atten_dB: float = ATTEN_DB) -> np.ndarray:
    """Kaiser-window lowpass FIR (odd length, unit DC gain) with the given passband and stopband edges (Kaiser 1974).

    Examples
    --------
    >>> h = design_lowpass(1000.0, 10.0, 90.0)
    >>> h.size % 2, round(float(h.sum()), 12)
    (1, 1.0)
    """
    beta = 0.1102 * (atten_dB - 8.7) if atten_dB > 50 else 0.5842 * (atten_dB - 21) ** 0.4 + 0.07886 * (atten_dB - 21)
    width = 2 * math.pi * (stop_Hz - pass_Hz) / fs_Hz
    n = int(math.ceil((atten_dB - 7.95) / (2.285 * width))) + 1
    n += 1 - n % 2
    cut = 0.5 * (pass_Hz + stop_Hz) / fs_Hz
    k = np.arange(n) - (n - 1) / 2
    h = 2 * cut * np.sinc(2 * cut * k) * np.kaiser(n, beta)
    return h / h.sum()


def demodulate(x: np.ndarray, fs_Hz: float, f_c_Hz: float, h: np.ndarray, D: int) -> tuple[np.ndarray, np.ndarray]:
    """Baseband ``z`` of ``x`` around ``f_c`` (filtered by ``h``, every ``D``-th sample) and its times (s).

    ``z[m] = exp(-j w m D) sum_k h[k] exp(-j w k) x[m D + k]`` (``w = 2 pi f_c / fs``): the record
    shifted by ``-f_c``, filtered and decimated in one product of strided windows with the taps
    (numpy; in chunks for long records).  Only outputs whose filter window lies wholly inside
    ``x`` are returned, trimmed alike at both ends.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    N = h.size
    M = (x.size - N) // D + 1
    if M < 8:
        raise SignalError(f"{x.size / fs_Hz:.3g} s hold too few periods of {f_c_Hz:.4g} Hz to follow its "
                          "frequency in time", where="track")
    o0 = ((x.size - N) - (M - 1) * D) // 2          # trim both ends alike: the span is centred on the record
    w = 2 * math.pi * f_c_Hz / fs_Hz
    hc = h * np.exp(-1j * w * np.arange(N))
    win = np.lib.stride_tricks.sliding_window_view(x[o0:], N)[::D][:M]
    z = np.empty(M, complex)
    step = max(1, int(4_000_000 // N))               # ~32 MB of windows at a time
    for a in range(0, M, step):
        z[a:a + step] = np.einsum("ij,j->i", win[a:a + step], hc)
    m = np.arange(M)
    z *= np.exp(-1j * w * (o0 + m * D))
    t = (o0 + m * D + (N - 1) / 2) / fs_Hz
    return z, t



def _response(h: np.ndarray, fs: float, n: int = 8192) -> tuple[np.ndarray, np.ndarray]:
    """Power response of the symmetric FIR ``h`` on a grid 0 .. fs/2 (for long filters)."""
    H = np.fft.rfft(h, max(n, 4 * h.size))
    f = np.fft.rfftfreq(max(n, 4 * h.size), 1.0 / fs)
    return f, np.abs(H) ** 2
