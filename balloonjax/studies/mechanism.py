"""The mechanism behind each verdict (docs/model.md §20): for every caution or unsafe scenario, the
response that drives its class, matched to the linear modes of the stability module at its steady wind.

The driving limit's quantity (tension: the main-node tension; clearance: the knot height; offset: the
knot's offset; pitch: the pitch; slack: the winch tension) is read from the decimated history in a
window of ``2 window_s`` around its extreme. Its linear trend removed, the strongest spectral line
(Hann window, zero-padded FFT) with at least two cycles in the window and below 0.8 x the history's
Nyquist frequency gives the response's period and amplitude. The verdict is

- ``slack_snap`` when the tether went slack and the driver is slack, or a snap load followed (any driver);
- ``quasi_static`` when no line stands out (the spectrum falls from the window's lowest frequency) or
  the line's amplitude is below ``quasi_static_fraction`` of the extreme's excursion from the windless
  value (at least EXCURSION_FLOOR of the extreme itself: a limit met at the windless value is static):
  the system follows its load;
- ``resonance`` when the line is within ``match_tolerance`` (relative, in frequency) of a linear mode
  at the scenario's steady wind (its kind, period and damping ratio are reported);
- ``forced`` otherwise (the nearest mode is still reported).

Safe scenarios and runs that are not ok get ``none``. Host NumPy on the sweep's Dataset, vectorised
over scenarios; the modes are computed once per steady point (wind speed, vertical wind, design
axes), not per gust, ramp, intensity or seed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import xarray as xr

from balloonjax.errors import ParameterError
from balloonjax.model.params import Params, WindParams
from balloonjax.studies import risk, sensitivity, stability, sweep
from balloonjax.studies.risk import flags

MECHANISMS = ("none", "quasi_static", "resonance", "forced", "slack_snap")
NONE, QUASI_STATIC, RESONANCE, FORCED, SLACK_SNAP = range(len(MECHANISMS))
# a mode's kind: its largest energy share (stability.SHARES), the hull's translation split by the knot's
# motion along the tether at the knot (bounce: the hull on the tether's spring) or across it (pendulum)
KINDS = ("pendulum", "bounce", "pitch", "cable_transverse", "cable_axial")
# the history of each limit's quantity and which extreme drives it: +1 largest, -1 smallest, 0 largest
# distance from the windless value
DRIVERS = {
    "tension": ("main_tension_n", 1),
    "clearance": ("knot_y_m", -1),
    "offset": ("knot_x_downwind_m", 0),
    "pitch": ("pitch_deg", 0),
    "slack": ("anchor_tension_n", -1),
}
BAND_FRACTION = 0.8  # lines are sought below this fraction of the history's Nyquist frequency
MIN_CYCLES = 2.0  # ... and with at least this many cycles in the window
EXCURSION_FLOOR = 0.05  # an excursion is measured as at least this fraction of the extreme's own value
PAD = 8  # zero-padding factor of the FFT (interpolates the peak's frequency)
FFT_POINTS_PER_BATCH = 2**22  # scenarios x FFT points held at once


@dataclasses.dataclass(frozen=True)
class MechanismConfig:
    """[mechanism]: how a verdict's mechanism is found (docs/model.md §20; each default an ASSUMPTION)."""

    enabled: bool = True
    window_s: float = 120.0  # half-width of the window around the extreme [s]: 1.5 pendulum periods
    match_tolerance: float = 0.2  # |f / f_mode - 1| up to which a line is that mode's resonance
    quasi_static_fraction: float = 0.2  # line amplitude / excursion below which the response is quasi-static

    def __post_init__(self):
        n = "[mechanism]"
        if not isinstance(self.enabled, bool):
            raise ParameterError(f"{n} enabled = {self.enabled!r}: must be true or false")
        for name, lo, hi in (
            ("window_s", 0.0, math.inf),
            ("match_tolerance", 0.0, 1.0),
            ("quasi_static_fraction", 0.0, 1.0),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo < v <= hi and math.isfinite(v)):
                raise ParameterError(f"{n} {name} = {v!r}: must be a finite number in ({lo:g}, {hi:g}]")


# ---- the response: spectral line around the extreme ------------------------------------------------


def windows(x: np.ndarray, sense: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of ``x`` (scenarios, time) cut to ``2 half + 1`` samples around each row's extreme (shifted
    to stay inside the run; the whole row when it is shorter): (windows, extreme index, excursion
    max(|x[k] - x[0]|, EXCURSION_FLOOR |x[k]|)). ``sense``: +1 largest, -1 smallest, 0 farthest from x[0]."""
    x = np.asarray(x, dtype=float)
    n_t = x.shape[1]
    dev = x - x[:, :1]
    score = np.where(sense[:, None] > 0, x, np.where(sense[:, None] < 0, -x, np.abs(dev)))
    k = np.argmax(np.where(np.isfinite(score), score, -np.inf), axis=1)
    length = min(n_t, 2 * half + 1)
    start = np.clip(k - length // 2, 0, n_t - length)
    idx = start[:, None] + np.arange(length)[None, :]
    rows = np.arange(len(x))
    excursion = np.maximum(np.abs(dev[rows, k]), EXCURSION_FLOOR * np.abs(x[rows, k]))
    return np.take_along_axis(x, idx, axis=1), k, excursion


def spectral_peak(w: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Strongest local spectral maximum of each row of ``w`` (linear trend removed, Hann window) with at
    least MIN_CYCLES cycles in the row and below BAND_FRACTION x Nyquist: (period [s], amplitude of
    the sinusoid it stands for, found). ``found`` False: no local maximum in the band (the spectrum
    falls from its lowest frequency): period and amplitude are NaN."""
    m, length = w.shape
    t = np.arange(length) - 0.5 * (length - 1)
    slope = (w @ t) / (t @ t)
    r = w - w.mean(axis=1, keepdims=True) - slope[:, None] * t[None, :]
    hann = np.hanning(length)
    n_fft = PAD * length
    freq = np.fft.rfftfreq(n_fft, dt_s)
    band = (freq >= MIN_CYCLES / (length * dt_s)) & (freq <= BAND_FRACTION * 0.5 / dt_s)
    period, amplitude = np.full(m, np.nan), np.full(m, np.nan)
    rows = max(1, FFT_POINTS_PER_BATCH // n_fft)
    for lo in range(0, m, rows):
        amp = 2.0 * np.abs(np.fft.rfft(r[lo : lo + rows] * hann, n_fft, axis=1)) / hann.sum()
        interior = np.zeros_like(amp, dtype=bool)
        interior[:, 1:-1] = (amp[:, 1:-1] > amp[:, :-2]) & (amp[:, 1:-1] >= amp[:, 2:]) & band[None, 1:-1]
        masked = np.where(interior, amp, -np.inf)
        j = np.argmax(masked, axis=1)
        ok = np.isfinite(masked[np.arange(len(j)), j])
        period[lo : lo + rows] = np.where(ok, 1.0 / np.where(ok, freq[j], 1.0), np.nan)
        amplitude[lo : lo + rows] = np.where(ok, amp[np.arange(len(j)), j], np.nan)
    return period, amplitude, np.isfinite(period)


# ---- the modes at each steady point -----------------------------------------------------------------


MODE_IRRELEVANT_PREFIXES = ("wind.gust_", "wind.turbulence_", "wind.vertical_intensity", "wind.vertical_ratio")


def mode_axes(spec: sweep.SweepSpec) -> tuple[int, ...]:
    """Indices of the axes that change the steady state and its linear model (not the ramp's timing,
    a gust, the turbulence or its seed)."""
    return tuple(
        i
        for i, a in enumerate(spec.axes)
        if a.path not in sensitivity.STEADY_IRRELEVANT and not a.path.startswith(MODE_IRRELEVANT_PREFIXES)
    )


def steady_wind(p: Params) -> Params:
    """``p`` with its mean wind only (no gust, no turbulence): what the linear modes are taken about."""
    w = p.wind
    keep = ("speed_m_s", "vertical_m_s", "start_s", "ramp_s", "shear_exponent", "ref_height_m", "roughness_m", "shear")
    return p.replace(wind=WindParams(**{k: getattr(w, k) for k in keep}))


def kind_of(lin: dict, modes: dict) -> np.ndarray:
    """KINDS index of each eigenvector of ``modes`` (:func:`stability.modes_of`)."""
    share = modes["share"]
    top = np.argmax(share, axis=1)
    tangent = np.asarray(lin["tangent"])[:, -1]  # the tether's direction below the knot
    knot = modes["eta"][:2]
    along = np.abs(tangent[0] * knot[0] + tangent[1] * knot[1])
    across = np.abs(-tangent[1] * knot[0] + tangent[0] * knot[1])
    translation = np.where(along > across, KINDS.index("bounce"), KINDS.index("pendulum"))
    return np.where(top == 0, translation, top + 1)


def point_modes(spec: sweep.SweepSpec, on_start: Callable[[int], None] | None = None) -> tuple[list[dict], np.ndarray]:
    """Each kind's longest-period oscillating, resolved mode at each steady point of the grid (the
    :func:`mode_axes`), and the point of each scenario (C order). A mode dict: period_s, damping_ratio,
    kind (arrays over modes) and converged."""
    keep = mode_axes(spec)
    axes = [spec.axes[i] for i in keep]
    sub = dataclasses.replace(spec, axes=tuple(axes))
    rows = sweep.grid(sub) if axes else np.zeros((1, 0))
    params = [steady_wind(sweep.scenario_params(sub, r)) for r in rows]
    if on_start is not None:
        on_start(len(params))
    out = []
    for lin, m in stability.modes_at(params):
        lam = m["lam"]
        osc = (np.imag(lam) > 0) & ~m["under_resolved"]
        period, zeta, kind = 2 * np.pi / np.imag(lam[osc]), stability.zeta(lam[osc]), kind_of(lin, m)[osc]
        # the candidates: each kind's longest-period mode (the cable's overtones are dense enough that any
        # line would sit within the match tolerance of one)
        pick = [
            int(np.flatnonzero(kind == k)[np.argmax(period[kind == k])]) for k in range(len(KINDS)) if np.any(kind == k)
        ]
        out.append(
            {
                "period_s": period[pick],
                "damping_ratio": zeta[pick],
                "kind": kind[pick],
                "converged": bool(lin["converged"]),
            }
        )
    index = np.indices(spec.shape).reshape(len(spec.shape), -1)[list(keep)]
    point = np.ravel_multi_index(index, sub.shape) if axes else np.zeros(spec.n_scenarios, dtype=int)
    return out, point


# ---- the verdicts ----------------------------------------------------------------------------------


def mode_table(modes: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points' modes padded to one (points, most modes) table: period_s, damping_ratio, kind (NaN,
    NaN, -1 past a point's own modes, and everywhere at a point whose steady state did not converge)."""
    width = max(1, max(len(m["period_s"]) for m in modes))
    period = np.full((len(modes), width), np.nan)
    zeta = np.full((len(modes), width), np.nan)
    kind = np.full((len(modes), width), -1, dtype=np.int8)
    for i, m in enumerate(modes):
        if m["converged"]:
            k = len(m["period_s"])
            period[i, :k], zeta[i, :k], kind[i, :k] = m["period_s"], m["damping_ratio"], m["kind"]
    return period, zeta, kind


def verdicts(
    period_s: np.ndarray,
    ratio: np.ndarray,
    mode_periods_s: np.ndarray,
    longest_s: float,
    cfg: MechanismConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """(mechanism, matched mode column or -1: none, or quasi-static) of each scenario from its line's
    period and amplitude ratio (NaN: no line) and the mode periods at its steady point (scenarios,
    modes; NaN: none). The candidates are the modes the window can show (period <= ``longest_s``); the nearest in log
    frequency is matched, a resonance when |f / f_mode - 1| <= match_tolerance."""
    ok = np.isfinite(mode_periods_s) & (mode_periods_s <= longest_s)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.where(ok, np.abs(np.log(mode_periods_s / period_s[:, None])), np.inf)
    col = np.argmin(d, axis=1)
    has = np.isfinite(d[np.arange(len(col)), col])
    col = np.where(has, col, -1)
    matched = np.where(has, mode_periods_s[np.arange(len(col)), np.maximum(col, 0)], np.nan)
    with np.errstate(invalid="ignore"):
        close = np.abs(matched / period_s - 1.0) <= cfg.match_tolerance
        static = ~(ratio >= cfg.quasi_static_fraction)  # no line (NaN) or a small one
    mech = np.where(static, QUASI_STATIC, np.where(close, RESONANCE, FORCED)).astype(np.int8)
    return mech, np.where(static, -1, col)  # a quasi-static response is matched to no mode


SCENARIOS_PER_BATCH = 4096  # histories read (and transformed) at once


def attribute(
    ds: xr.Dataset,
    spec: sweep.SweepSpec,
    cfg: MechanismConfig = MechanismConfig(),
    on_start: Callable[[int], None] | None = None,
) -> xr.Dataset:
    """``ds`` (classified, :func:`risk.classify`) with each scenario's mechanism, response period and
    amplitude ratio, and the matched mode's kind, period and damping ratio (none / NaN / -1 where the
    scenario is safe or unknown), and the fundamental mode of each kind at each steady point
    (``linear_mode_*``). Nothing is added when ``cfg.enabled`` is false. ``on_start(n_points)`` is called
    before the modes of the steady points are computed (a compilation the first time for a system)."""
    if not cfg.enabled:
        return ds
    dims = list(ds["risk_class"].dims)
    shape = tuple(ds.sizes[d] for d in dims)
    n = int(np.prod(shape))

    def flat(name):
        return np.asarray(ds[name].transpose(*dims).values).ravel()

    cls, driver = flat("risk_class"), flat("driving_limit")
    judged = np.flatnonzero((cls == risk.CAUTION) | (cls == risk.UNSAFE))
    mech = np.full(n, NONE, dtype=np.int8)
    period, ratio = np.full(n, np.nan), np.full(n, np.nan)
    kind = np.full(n, -1, dtype=np.int8)
    mode_period, mode_zeta = np.full(n, np.nan), np.full(n, np.nan)
    out = ds.copy()
    if judged.size:
        t = np.asarray(ds["time_s"].values, dtype=float)
        dt = float(t[1] - t[0])
        half = int(round(cfg.window_s / dt))
        longest = min(len(t), 2 * half + 1) * dt / MIN_CYCLES  # the longest period a window can show
        slack_snap = (flat("any_slack")[judged] > 0) & (
            (driver[judged] == risk.LIMITS.index("slack")) | (flat("snap_events")[judged] > 0)
        )
        mech[judged[slack_snap]] = SLACK_SNAP
        modes, point = point_modes(spec, on_start)
        table = mode_table(modes)
        for li, limit in enumerate(risk.LIMITS):
            rows = judged[(driver[judged] == li) & ~slack_snap]
            name, sense = DRIVERS[limit]
            hist = ds[f"history_{name}"].transpose(*dims, "time_s").data
            for lo in range(0, rows.size, SCENARIOS_PER_BATCH):
                sel = rows[lo : lo + SCENARIOS_PER_BATCH]
                w, _, excursion = windows(_rows(hist, shape, sel), np.full(sel.size, sense), half)
                per, amp, _ = spectral_peak(w, dt)
                with np.errstate(invalid="ignore", divide="ignore"):
                    r = amp / np.where(excursion > 0, excursion, np.nan)
                m, col = verdicts(per, r, table[0][point[sel]], longest, cfg)
                has = col >= 0
                at = (point[sel][has], col[has])
                period[sel], ratio[sel], mech[sel] = per, r, m
                kind[sel[has]], mode_period[sel[has]], mode_zeta[sel[has]] = table[2][at], table[0][at], table[1][at]
        out = _with_linear_modes(out, spec, table)

    def put(name, values, attrs):
        out[name] = (dims, values.reshape(shape), attrs)

    put("mechanism", mech, {"units": "1", **flags(MECHANISMS), "description": "what drives the class (§20)"})
    put(
        "response_period_s",
        period,
        {"units": "s", "description": "period of the driving quantity's strongest line around its extreme"},
    )
    put(
        "response_amplitude_ratio",
        ratio,
        {"units": "1", "description": "that line's amplitude / the extreme's excursion from the windless value"},
    )
    put("mode_kind", kind, {"units": "1", **_kind_flags(), "description": "the matched linear mode's kind"})
    put("mode_period_s", mode_period, {"units": "s", "description": "the matched linear mode's damped period"})
    put("mode_damping_ratio", mode_zeta, {"units": "1", "description": "the matched linear mode's damping ratio"})
    out.attrs.update(
        mechanism_window_s=cfg.window_s,
        mechanism_match_tolerance=cfg.match_tolerance,
        mechanism_quasi_static_fraction=cfg.quasi_static_fraction,
    )
    return out


def _rows(data, shape: tuple[int, ...], sel: np.ndarray) -> np.ndarray:
    """The histories (len(sel), time) of the scenarios at flat indices ``sel`` of a (grid..., time) array,
    NumPy or Dask (its ``vindex``), without copying the rest."""
    idx = np.unravel_index(sel, shape)
    return np.asarray(data.vindex[idx] if hasattr(data, "vindex") else data[idx])


def _with_linear_modes(ds: xr.Dataset, spec: sweep.SweepSpec, table) -> xr.Dataset:
    """``linear_mode_period_s`` / ``linear_mode_damping_ratio`` over the steady axes and ``mode_kind_name``:
    the longest-period mode of each kind at each steady point (NaN: none)."""
    period, zeta, kind = table
    best_p = np.full((len(period), len(KINDS)), np.nan)
    best_z = np.full_like(best_p, np.nan)
    for k in range(len(KINDS)):
        p = np.where(kind == k, period, -np.inf)
        j = np.argmax(p, axis=1)
        has = np.isfinite(p[np.arange(len(j)), j])
        best_p[has, k] = period[has, j[has]]
        best_z[has, k] = zeta[has, j[has]]
    axes = [spec.axes[i] for i in mode_axes(spec)]
    dims = [a.dim for a in axes] + ["mode_kind_name"]
    shape = tuple(len(a.values) for a in axes) + (len(KINDS),)
    out = ds.assign_coords(mode_kind_name=("mode_kind_name", np.array(KINDS)))
    out["linear_mode_period_s"] = (
        dims,
        best_p.reshape(shape),
        {"units": "s", "description": "damped period of each kind's longest-period mode at the steady wind"},
    )
    out["linear_mode_damping_ratio"] = (dims, best_z.reshape(shape), {"units": "1", "description": "its damping ratio"})
    return out


def _kind_flags() -> dict:
    return {"flag_values": np.arange(-1, len(KINDS), dtype=np.int8), "flag_meanings": " ".join(("none", *KINDS))}


def describe(limit: str, mechanism: int, period_s: float, kind: int, mode_period_s: float, zeta: float) -> str:
    """One line: "tension: bounce-mode resonance, 4.4 s (mode 4.46 s, zeta 0.017)"."""
    m = MECHANISMS[mechanism]
    if m == "none":
        return ""
    if m == "slack_snap":
        return f"{limit}: slack and snap sequence"
    if m == "quasi_static":
        return f"{limit}: quasi-static (follows the load)"
    mode = f"{KINDS[kind].replace('_', ' ')} mode {mode_period_s:.3g} s, zeta {zeta:.2g}" if kind >= 0 else "no mode"
    if m == "resonance":
        return f"{limit}: {KINDS[kind].replace('_', ' ')}-mode resonance, {period_s:.3g} s ({mode})"
    return f"{limit}: forced at {period_s:.3g} s (nearest: {mode})"


def describe_at(ds: xr.Dataset, sel: dict) -> str:
    """:func:`describe` of one scenario of an attributed Dataset."""
    s = ds.sel(sel)
    return describe(
        risk.LIMITS[int(s["driving_limit"])],
        int(s["mechanism"]),
        float(s["response_period_s"]),
        int(s["mode_kind"]),
        float(s["mode_period_s"]),
        float(s["mode_damping_ratio"]),
    )


def label(mech: int, kind: int) -> str:
    """Short name of a (mechanism, mode kind) pair: "bounce resonance", "quasi-static", "forced"."""
    m = MECHANISMS[mech]
    if m == "resonance" and kind >= 0:
        return f"{KINDS[kind].replace('_', ' ')} resonance"
    return m.replace("_", "-") if m != "slack_snap" else "slack/snap"


def most_common(ds: xr.Dataset, dim: str) -> tuple[xr.DataArray, xr.DataArray, xr.DataArray]:
    """Over ``dim`` (the seeds): the most common mechanism among the scenarios that have one (not none),
    then the most common mode kind among those, and how many have that mechanism: (mechanism, kind,
    count) per condition (none, -1, 0 where no scenario has one)."""
    mech = ds["mechanism"].astype(int)
    counts = xr.concat([(mech == m).sum(dim) for m in range(1, len(MECHANISMS))], dim="_m")
    count = counts.max("_m")
    best = xr.where(count > 0, counts.argmax("_m") + 1, NONE)
    kinds = xr.concat([((mech == best) & (ds["mode_kind"] == k)).sum(dim) for k in range(len(KINDS))], dim="_k")
    kind = xr.where(kinds.max("_k") > 0, kinds.argmax("_k"), -1)
    return best, kind, count
