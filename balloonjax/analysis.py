"""Post-processing of decimated time histories (host NumPy): periods, decay, settling."""

from __future__ import annotations

import numpy as np


def smooth(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over ``window`` samples (edges use the available samples)."""
    if window <= 1:
        return np.asarray(x, dtype=float)
    kernel = np.ones(window)
    num = np.convolve(x, kernel, mode="same")
    den = np.convolve(np.ones_like(x, dtype=float), kernel, mode="same")
    return num / den


def upward_crossings_s(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Times where x - mean(x) crosses zero upward, linearly interpolated [s]."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    i = np.where((x[:-1] < 0) & (x[1:] >= 0))[0]
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])


def oscillation_period_s(t: np.ndarray, x: np.ndarray, *, lowpass_s: float = 0.0) -> float:
    """Mean period from upward zero crossings (after an optional moving-average low-pass) [s].

    NaN when fewer than two crossings are found.
    """
    dt = float(t[1] - t[0])
    xs = smooth(x, max(1, round(lowpass_s / dt)))
    c = upward_crossings_s(t, xs)
    return float(np.mean(np.diff(c))) if len(c) >= 2 else float("nan")


def peak_amplitudes(x: np.ndarray) -> np.ndarray:
    """Successive local-maximum values of x - mean(x) (positive half-waves)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    i = np.where((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0))[0] + 1
    return x[i]


def settling_time_s(t: np.ndarray, x: np.ndarray, steady: float, band: float = 0.02) -> float:
    """Last time |x - steady| > band |steady| (0 when always inside) [s]."""
    outside = np.abs(np.asarray(x) - steady) > band * abs(steady)
    return float(t[np.where(outside)[0][-1]]) if np.any(outside) else 0.0


def dominant_period_s(t: np.ndarray, x: np.ndarray, *, max_freq_hz: float = 1.0, min_freq_hz: float = 0.02) -> float:
    """Period of the strongest spectral line in [min_freq, max_freq] (Hann window, 16x zero-pad) [s]."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    dt = float(t[1] - t[0])
    n = 16 * len(x)
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x)), n))
    freq = np.fft.rfftfreq(n, dt)
    band = (freq >= min_freq_hz) & (freq <= max_freq_hz)
    return float(1.0 / freq[band][np.argmax(spec[band])])
