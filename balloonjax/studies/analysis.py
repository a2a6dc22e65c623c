"""Post-processing of decimated time histories (host NumPy): spectral period, decay peaks."""

from __future__ import annotations

import numpy as np


def peak_amplitudes(x: np.ndarray) -> np.ndarray:
    """Successive local-maximum values of x - mean(x) (positive half-waves)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    i = np.where((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0))[0] + 1
    return x[i]


def dominant_period_s(t: np.ndarray, x: np.ndarray, *, max_freq_hz: float = 1.0, min_freq_hz: float = 0.02) -> float:
    """Period of the strongest spectral line in [min_freq, max_freq] (Hann window, 16x zero-pad) [s]."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    dt = float(t[1] - t[0])
    n = 16 * len(x)
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x)), n))
    freq = np.fft.rfftfreq(n, dt)
    band = (freq >= min_freq_hz) & (freq <= max_freq_hz)
    return float(1.0 / freq[band][np.argmax(spec[band])])
