"""Turbulence on a mean wind (docs/model.md §15): the Dryden and von Kármán spectra, MIL-HDBK-1797's
altitude rules for their scales, coherence over height, and the spectral synthesis of one scenario's
field at the heights of the points that sample it (the cable's segments and the hull; the Veers method
TurbSim uses), sampled C1 in time by the RHS.

Taylor's frozen turbulence turns the spatial spectra into time spectra at the mean speed U at the
reference height. A field is drawn from an explicit PRNG key (the scenario's seed): the same seed
gives the same series, on any device and in any batch.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from balloonjax.model import kernels
from balloonjax.model.tree import pytree

SPECTRA = ("dryden", "von-karman")
COHERENCES = ("frozen", "davenport", "iec")
VON_KARMAN_A = 1.339  # von Kármán's constant a (MIL-HDBK-1797)
MIN_TAYLOR_SPEED_M_S = 0.5  # ASSUMPTION (§15): the convection speed of the frozen field never below this
FT_M = 0.3048


def psd(spectrum: str, component: str, f_hz, sigma_m_s, length_m, speed_m_s):
    """One-sided PSD S(f) [(m/s)^2/Hz] of the longitudinal ("u") or vertical ("w") component, with
    int_0^inf S df = sigma^2 (MIL-HDBK-1797's spatial forms at Omega = 2 pi f / U, times 2 pi / U)."""
    x = 2.0 * jnp.pi * f_hz * length_m / speed_m_s
    scale = sigma_m_s**2 * 2.0 * length_m / speed_m_s
    if spectrum == "dryden":
        if component == "u":
            return 2.0 * scale / (1.0 + x**2)
        return scale * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2
    a = VON_KARMAN_A
    if component == "u":
        return 2.0 * scale / (1.0 + (a * x) ** 2) ** (5.0 / 6.0)
    # the w form is written with 2 L_w (MIL-HDBK-1797: L_w = h / 2 at low altitude)
    return 2.0 * scale * (1.0 + 8.0 / 3.0 * (2.0 * a * x) ** 2) / (1.0 + (2.0 * a * x) ** 2) ** (11.0 / 6.0)


def dryden_cdf(component: str, f_hz, length_m, speed_m_s):
    """Fraction of the Dryden variance below f (closed form): for the resolved-band checks."""
    x = 2.0 * jnp.pi * f_hz * length_m / speed_m_s
    if component == "u":
        return 2.0 / jnp.pi * jnp.arctan(x)
    return (2.0 * jnp.arctan(x) - x / (1.0 + x**2)) / jnp.pi  # int (1 + 3x^2)/(1 + x^2)^2 = 2 atan x - x/(1 + x^2)


def mil_hdbk_1797(height_m: float, spectrum: str = "dryden") -> tuple[float, float, float]:
    """MIL-HDBK-1797's altitude rules at height h: (L_u [m], L_w [m], sigma_w / sigma_u).

    Below 1000 ft: L_u = h / (0.177 + 0.000823 h)^1.2, L_w = h (Dryden) or h / 2 (von Kármán),
    sigma_w / sigma_u = (0.177 + 0.000823 h)^0.4 (h in ft, at least 10 ft). From 2000 ft: isotropic,
    L_u = L_w = 1750 ft (Dryden) or L_u = 2 L_w = 2500 ft (von Kármán). Linear in h between.
    """
    if spectrum not in SPECTRA:
        raise ValueError(f"spectrum {spectrum!r}: must be one of {SPECTRA}")

    def low(h_ft):
        k = 0.177 + 0.000823 * h_ft
        lw = h_ft if spectrum == "dryden" else h_ft / 2.0
        return h_ft / k**1.2, lw, k**0.4

    high = (1750.0, 1750.0, 1.0) if spectrum == "dryden" else (2500.0, 1250.0, 1.0)
    h_ft = max(height_m / FT_M, 10.0)
    if h_ft <= 1000.0:
        lu, lw, ratio = low(h_ft)
    elif h_ft >= 2000.0:
        lu, lw, ratio = high
    else:
        s = (h_ft - 1000.0) / 1000.0
        lu, lw, ratio = ((1 - s) * a + s * b for a, b in zip(low(1000.0), high, strict=True))
    return lu * FT_M, lw * FT_M, ratio


def coherence(kind: str, f_hz, dz_m, speed_m_s, decay, length_m):
    """Coherence (magnitude of the coherency) between heights dz apart: "davenport" exp(-a f dz / U),
    "iec" (IEC 61400-1) exp(-a sqrt((f dz / U)^2 + (0.12 dz / L_c)^2)), "frozen" 1."""
    if kind == "frozen":
        return jnp.ones_like(f_hz * dz_m)
    if kind == "davenport":
        return jnp.exp(-decay * f_hz * dz_m / speed_m_s)
    return jnp.exp(-decay * jnp.sqrt((f_hz * dz_m / speed_m_s) ** 2 + (0.12 * dz_m / length_m) ** 2))


@pytree(meta=("dt_s", "n_heights"))
class Field:
    """One scenario's turbulence: values (n_t, 2, n_c) of (u' downwind, w' up) [m/s] at times
    (k - 1) dt_s, k = 0..n_t-1, one column per point that samples it (n_heights of them, at the heights
    :func:`synthesize` drew them for; n_heights = 1: the same series everywhere). Columns are padded
    to n_c = :func:`columns` by repeating the last one (kernels.ROW_MULTIPLE: the time cubic then
    vectorises over them)."""

    values: jax.Array
    dt_s: float
    n_heights: int


def columns(n_heights: int) -> int:
    """A field's stored columns: its n_heights series padded to a multiple of kernels.ROW_MULTIPLE (1 stays 1)."""
    return 1 if n_heights == 1 else kernels.padded_length(n_heights)


def _stored(series, n_heights: int):
    """(n_t, 2, n_heights) series padded to the stored columns by repeating the last point's."""
    pad = columns(n_heights) - n_heights
    return jnp.concatenate([series, jnp.repeat(series[:, :, -1:], pad, axis=2)], axis=2)


def grid_times(duration_s: float, dt_s: float) -> int:
    """Samples of a field covering [0, duration_s] with one sample before and two after (the cubic's
    stencil), rounded up to a multiple a b of a = 2^floor(log2(needed) / 2) (the inverse DFT's two
    factors, :func:`_real_synthesis`; less than 1 / b longer than needed, where a power of two
    could be 2x; the series is periodic beyond it)."""
    needed = math.ceil(duration_s / dt_s) + 4
    a = 2 ** (int(math.log2(needed)) // 2)
    return a * -(-needed // a)


def _factors(n: int) -> tuple[int, int]:
    """n = a b with a the largest power of two that divides n and is at most sqrt(n)."""
    a = 1
    while n % (2 * a) == 0 and (2 * a) ** 2 <= n:
        a *= 2
    return a, n // a


def drawn_heights(w, n_points: int) -> int:
    """Series a field of ``n_points`` points draws: one each, or one for all when frozen."""
    return 1 if w.coherence == "frozen" else n_points


def field_bytes(w, duration_s: float, n_points: int) -> int:
    """Memory of one scenario's field for ``n_points`` points [bytes] (for the chunk-size budget; 0
    without turbulence)."""
    if w.turbulence == "none":
        return 0
    return 8 * 2 * grid_times(duration_s, w.turbulence_dt_s) * columns(drawn_heights(w, n_points))


def _normal(key, shape):
    """Standard normals from ``key`` by JAX's threefry. Its non-partitionable form: batched over
    scenarios (vmap) the partitionable one compiles in ~13 s instead of 0.6 s (2 cores, JAX 0.10);
    the bits of a key are the same in any batch either way, and fixed by this choice."""
    with jax.threefry_partitionable(False):
        return jax.random.normal(key, shape)


def _cis(angle_rad):
    """e^(i angle) as complex128."""
    return jax.lax.complex(jnp.cos(angle_rad), jnp.sin(angle_rad))


def _real_synthesis(coef, n: int):
    """x_k = Re sum_j coef_j e^(2 pi i j k / n), k < n, for coef (n/2 + 1, m), n even: an inverse DFT
    by the four-step method (n = a b, :func:`_factors`; two small DFT matrix products and a twiddle).
    Not jnp.fft: XLA's CPU FFT hands its work to the thread pool it runs on and waits for it, which
    deadlocks when every worker runs one (a sweep split over CPU devices does)."""
    a, b = _factors(n)
    rows = -(-coef.shape[0] // a)  # the rows j2 of c that hold coefficients (the rest are zero): ~b/2
    full = jnp.concatenate([coef, jnp.zeros((rows * a - coef.shape[0], coef.shape[1]), coef.dtype)])
    c = full.reshape(rows, a, -1)  # c[j2, j1] = coef[j1 + a j2]

    def angle(size, p, q):  # 2 pi p q / size, p x q
        return 2 * jnp.pi * jnp.outer(jnp.arange(p, dtype=jnp.float64), jnp.arange(q, dtype=jnp.float64)) / size

    y = jnp.einsum("qp,pjm->qjm", _cis(angle(b, b, rows)), c)  # y[n2, j1] = sum_j2 e^(2 pi i j2 n2 / b) c[j2, j1]
    y = y * _cis(angle(n, b, a))[:, :, None]  # twiddle e^(2 pi i j1 n2 / n)
    # z[n1, n2] = Re sum_j1 e^(2 pi i j1 n1 / a) y[n2, j1], k = b n1 + n2: only the real part is needed
    w = angle(a, a, a)
    z = jnp.einsum("rj,qjm->rqm", jnp.cos(w), y.real) - jnp.einsum("rj,qjm->rqm", jnp.sin(w), y.imag)
    return z.reshape(n, -1)


def _markov_in_height(q, xi):
    """C xi for C the lower Cholesky factor of the coherence matrix prod_{i < l <= k} q_l (i <= k) of
    heights in ascending order (along the last axis of xi (n_f, n_h); q (n_f, n_h - 1) in [0, 1), the
    coherence across each gap): the AR(1) recursion x_0 = xi_0, x_i = q_i x_{i-1} + sqrt(1 - q_i^2) xi_i,
    O(n_h) per frequency instead of a factorisation's O(n_h^3) and a product's O(n_h^2). Elementwise: no LAPACK call
    (batched, its kernel splits the batch over the thread pool it runs on and waits, which
    deadlocks when every worker runs one, as a sweep split over CPU devices does)."""
    gain = jnp.sqrt(1.0 - q * q)
    rows = [xi[:, 0]]
    for i in range(1, xi.shape[1]):
        rows.append(q[:, i - 1] * rows[-1] + gain[:, i - 1] * xi[:, i])
    return jnp.stack(rows, axis=-1)


def sigmas_m_s(w):
    """(sigma_u, sigma_w) [m/s] of wind ``w``: turbulence_intensity U and (vertical_intensity +
    vertical_ratio turbulence_intensity) U, U the mean speed at the reference height."""
    sig_u = w.turbulence_intensity * w.speed_m_s
    return sig_u, w.vertical_intensity * w.speed_m_s + w.vertical_ratio * sig_u


def synthesize(w, duration_s: float, heights_m) -> Field:
    """The field of wind ``w`` (a WindParams with ``turbulence`` on) for a run of ``duration_s``, one
    series per point at ``heights_m`` (n_p,) [m], in any order (frozen: one for all).

    For each frequency f_j = j / (n_t dt) the Fourier coefficients of the points are
    sqrt(S(f_j) df) C_j xi, with C_j the Cholesky factor of the coherence matrix and xi complex
    standard normal (independent for u and w): each point has the target PSD, each pair the target
    coherence (Veers 1988). Both coherence forms are exp(-c dz) with c independent of dz, so the
    coherence of two points is the product of those across the gaps between them, and C_j xi is a
    recursion over the points sorted by height (:func:`_markov_in_height`). Traceable (heights too);
    the key is ``jax.random.key(turbulence_seed)``.
    """
    heights = jnp.asarray(heights_m, dtype=jnp.float64)
    order = jnp.argsort(heights)  # the recursion runs up the sorted heights; columns keep the points' order
    heights = heights[order]
    n_t, n_h, dt = grid_times(duration_s, w.turbulence_dt_s), drawn_heights(w, heights.shape[0]), w.turbulence_dt_s
    f = jnp.arange(n_t // 2 + 1, dtype=jnp.float64) / (n_t * dt)
    df = 1.0 / (n_t * dt)
    speed = jnp.maximum(w.speed_m_s, MIN_TAYLOR_SPEED_M_S)
    sig_u, sig_w = sigmas_m_s(w)
    resolved = (f > 0) & (jnp.arange(f.shape[0]) < n_t // 2)  # no mean, no Nyquist term
    gaps_m = jnp.diff(heights)[None, :] if n_h > 1 else jnp.zeros((1, 0))
    q = coherence(w.coherence, f[:, None], gaps_m, speed, w.coherence_decay, w.coherence_length_m)
    q = jnp.where(resolved[:, None], q, 0.0)  # no coefficient there; f = 0 would give q = 1 (davenport)
    key = jax.random.key(jnp.asarray(w.turbulence_seed).astype(jnp.uint32))
    series = []
    for component, sigma, length, k in (("u", sig_u, w.length_u_m, 0), ("w", sig_w, w.length_w_m, 1)):
        s = jnp.where(resolved, psd(w.turbulence, component, f, sigma, length, speed), 0.0)
        xi = _normal(jax.random.fold_in(key, k), (2, f.shape[0], n_h))
        re, im = (_markov_in_height(q, x) for x in xi)  # C xi, real and imaginary parts (C is real)
        amp = jnp.sqrt(s * df)[:, None]
        coef = jax.lax.complex(amp * re, amp * im)
        series.append(_real_synthesis(coef, n_t))
    values = jnp.stack(series, axis=1)
    if n_h > 1:
        values = values[:, :, jnp.argsort(order)]  # back to the points' order
    return Field(values=_stored(values, n_h), dt_s=dt, n_heights=n_h)


def tabulated(series_m_s, dt_s: float, lead: int = 0) -> Field:
    """A frozen field (the same at every height) from samples (n, 2) of (u' downwind, w' up) [m/s] at
    times (lead + k) dt_s, k = 0..n-1 (a measured record's departures from its mean wind): the grid's
    samples before the first and the two after the last repeat the end values (the cubic's stencil)."""
    x = jnp.asarray(series_m_s, dtype=jnp.float64)
    padded = jnp.concatenate([jnp.repeat(x[:1], lead + 1, axis=0), x, x[-1:], x[-1:]])
    return Field(values=padded[:, :, None], dt_s=float(dt_s), n_heights=1)


@pytree(meta=("n_heights",))
class Column:
    """A field at one time: (u', w') and their time derivatives at each point, (2, n_c) each (the
    field's stored columns, padding included)."""

    value: jax.Array
    rate: jax.Array
    n_heights: int


def catmull_rom_weights(s) -> tuple[tuple, tuple]:
    """Weights of samples k-1, k, k+1, k+2 for the Catmull-Rom cubic Hermite at s in [0, 1] between
    samples k and k+1 (slopes (p_{k+1} - p_{k-1}) / 2 per sample), and of its derivative d/ds."""
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s

    def on_samples(b00, b10, b01, b11):  # b00 p_k + b10 m_k + b01 p_{k+1} + b11 m_{k+1}
        return -0.5 * b10, b00 - 0.5 * b11, b01 + 0.5 * b10, 0.5 * b11

    return on_samples(h00, h10, h01, h11), on_samples(d00, d10, d01, d11)


def at_time(field: Field, t_s) -> Column:
    """The field at time t by a Catmull-Rom cubic Hermite in time (C1: value and slope continuous at
    the grid times; its derivative is the exact rate of the interpolant). The weights depend on t
    only (scalars, shared by a batch); each height's value is four multiply-adds of its samples."""
    dt = field.dt_s
    n_t = field.values.shape[0]
    pos = t_s / dt + 1.0  # sample k is at time (k - 1) dt
    k = jnp.clip(jnp.floor(pos).astype(jnp.int32), 1, n_t - 3)
    w_value, w_slope = catmull_rom_weights(pos - k.astype(jnp.float64))
    p = [jax.lax.dynamic_index_in_dim(field.values, k + i, keepdims=False) for i in (-1, 0, 1, 2)]
    value = sum(w * q for w, q in zip(w_value, p, strict=True))
    rate = sum(w * q for w, q in zip(w_slope, p, strict=True)) / dt
    value, rate = kernels.materialize(value, rate)  # computed once, not fused into each height's use
    return Column(value=value, rate=rate, n_heights=field.n_heights)


def at_points(col: Column, count: int, rate: bool = False) -> tuple:
    """(u', w') [m/s] (or their rates [m/s^2]) of the first ``count`` points, (count,) each: their
    own columns (padding columns past the field's points, for the cable's ghost rows), or the one
    series of a frozen field."""
    a = col.rate if rate else col.value
    if col.n_heights == 1:
        return tuple(jnp.broadcast_to(a[c, 0], (count,)) for c in (0, 1))
    return a[0, :count], a[1, :count]


def at_point(col: Column, k: int, rate: bool = False) -> tuple:
    """(u', w') [m/s] (or their rates) of point ``k``: its column, or a frozen field's one series."""
    a = col.rate if rate else col.value
    k = 0 if col.n_heights == 1 else k
    return a[0, k], a[1, k]


def column(field: Field | None, t_s) -> Column | None:
    """:func:`at_time`, or None without a field."""
    return None if field is None else at_time(field, t_s)


def realize(w, duration_s: float, heights_m) -> Field | None:
    """The field a run of ``duration_s`` with wind ``w`` needs at points ``heights_m``: None without
    turbulence."""
    return None if w.turbulence == "none" else synthesize(w, duration_s, heights_m)


def step_problem(w, dt_s: float, min_steps: int = 2) -> str | None:
    """Why steps of dt_s would lose their order on the field's grid (a "must be ..." phrase about
    turbulence_dt_s), or None: the grid step must be a whole number, at least ``min_steps``, of steps
    (every step then lies within one cubic of the C1 interpolant, smooth inside: RK4 needs 2 for its
    half steps, the implicit step 1, simulate.MIN_STEPS_PER_PIECE)."""
    if w.turbulence == "none":
        return None
    return grid_step_problem(w.turbulence_dt_s, dt_s, min_steps)


def grid_step_problem(grid_dt_s: float, dt_s: float, min_steps: int = 2) -> str | None:
    """Why steps of dt_s would lose their order on a C1 cubic sampled every grid_dt_s (a "must be
    ..." phrase), or None (the rule of :func:`step_problem`, for any tabulated series)."""
    k = grid_dt_s / dt_s
    if k < min_steps - 1e-9 or abs(k - round(k)) > 1e-6 * k:
        return (
            f"must be a whole multiple (>= {min_steps}) of dt_s = {dt_s:g} s: each step must lie within one piece "
            "of the field's cubic interpolant to keep its order"
        )
    return None
