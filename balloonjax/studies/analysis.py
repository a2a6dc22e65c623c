"""Post-processing of decimated time histories (host NumPy): spectral period, decay peaks."""

from __future__ import annotations

import numpy as np


def peak_amplitudes(x: np.ndarray) -> np.ndarray:
    """Successive local-maximum values of x - mean(x) (positive half-waves)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    i = np.where((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0))[0] + 1
    return x[i]


def spectral_lines(
    t: np.ndarray, x: np.ndarray, count: int, *, max_freq_hz: float = 1.0, min_freq_hz: float = 0.02
) -> list[tuple[float, float]]:
    """The ``count`` strongest spectral lines in [min_freq, max_freq] (Hann window, 16x zero-pad):
    (period [s], amplitude relative to the strongest), strongest first. A line is a local maximum
    of the spectrum."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    dt = float(t[1] - t[0])
    n = 16 * len(x)
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x)), n))
    freq = np.fft.rfftfreq(n, dt)
    band = (freq >= min_freq_hz) & (freq <= max_freq_hz)
    s, f = spec[band], freq[band]
    peaks = np.where((s[1:-1] > s[:-2]) & (s[1:-1] >= s[2:]))[0] + 1
    if len(peaks) == 0:  # monotonic in the band: its strongest end
        peaks = np.array([np.argmax(s)])
    top = peaks[np.argsort(s[peaks])[::-1][:count]]
    return [(float(1.0 / f[i]), float(s[i] / s[top[0]])) for i in top]


def dominant_period_s(t: np.ndarray, x: np.ndarray, *, max_freq_hz: float = 1.0, min_freq_hz: float = 0.02) -> float:
    """Period of the strongest spectral line in [min_freq, max_freq] [s] (:func:`spectral_lines`)."""
    return spectral_lines(t, x, 1, max_freq_hz=max_freq_hz, min_freq_hz=min_freq_hz)[0][0]
