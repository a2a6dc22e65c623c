"""Matplotlib figures saved to files (Agg backend; imported by nothing in the core)."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib.cm
import matplotlib.collections
import matplotlib.colors
import matplotlib.patches
import matplotlib.ticker
import numpy as np
from matplotlib.figure import Figure

from balloonjax.io import files
from balloonjax.studies import seeds

# Figure 10 panels: F, theta, omega, X, Y, and both wind components (top to bottom)
HISTORY_PANELS = (
    ("main_tension_n", "F [kN]", 1e-3),
    ("pitch_deg", "θ [deg]", 1.0),
    ("rate_deg_s", "ω [deg/s]", 1.0),
    ("knot_x_downwind_m", "X downwind [m]", 1.0),
    ("knot_y_m", "Y [m]", 1.0),
    ("wind_x_m_s", "wind Vx\ndownwind [m/s]", 1.0),  # two lines: one is taller than its panel
    ("wind_y_m_s", "wind Vy\nup [m/s]", 1.0),
)
DPI = 110  # the pngs' resolution (layout is checked at it: glyph extents do not scale exactly with dpi)
MAX_ANNOTATED_CELLS = 144  # heatmaps print each cell's value up to this many cells


def _subplots(*grid, figsize, **kw):
    """A figure with a constrained layout and its axes; a bare Figure (no pyplot): nothing is
    shown and nothing has to be closed, and the png is drawn by Agg."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(*grid, **kw)


GLYPH_EM = 0.6  # a generous average glyph width [em] of the default font: lines wrapped at it fit


def _text_in(text: str, fontsize: float) -> float:
    """About how wide [in] the longest line of ``text`` is at ``fontsize`` [pt]."""
    return max((len(line) for line in text.split("\n")), default=0) * GLYPH_EM * fontsize / 72


def _wrap(text: str, width_in: float, fontsize: float) -> str:
    """``text`` broken at spaces into lines of at most about ``width_in`` inches at ``fontsize``."""
    chars = max(12, int(width_in * 72 / (GLYPH_EM * fontsize)))
    return "\n".join(textwrap.fill(line, chars, break_long_words=False) or line for line in text.split("\n"))


def _titled(fig, path: Path, title: str) -> Path:
    """:func:`_save` with ``title`` above the panels (if any), wrapped to the figure's width."""
    if title:
        fig.suptitle(_wrap(title, 0.95 * fig.get_figwidth(), 10), fontsize=10)
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    """The figure as a png, written atomically."""
    path = Path(path)
    with files.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI)  # every figure has a constrained layout: no second "tight" draw
    return path


def _number(v: float) -> str:
    """A cell or limit value: whole numbers from 100 up (14712, not 1.47e+04), else 3 digits."""
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.3g}"


def _plain_ticks(ax) -> None:
    """At least four ticks, no offset or scientific notation (a height of 1000 m reads 1000)."""
    ax.yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(nbins=5, min_n_ticks=4))
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")


LEGEND_PT = 7  # legends' font size


def _few_ticks(axis, n: int = 5) -> None:
    """At most ``n`` + 1 ticks on ``axis``: long labels (0.0125, 0.0150, ...) of a narrow panel stay apart."""
    axis.set_major_locator(matplotlib.ticker.MaxNLocator(nbins=n))


def _legend_below(fig, ax, n: int) -> None:
    """The lines' legend under the figure's panels: two columns where two fit the figure's width, and
    the figure grown by the legend's height, so that the panels keep theirs (constrained layout puts
    it below them)."""
    handles, names = ax.get_legend_handles_labels()
    entry_in = max((_text_in(name, LEGEND_PT) for name in names), default=0.0) + 0.7  # + the line sample
    ncol = max(1, min(2, n, int(0.95 * fig.get_figwidth() // entry_in)))
    lines = [name.count("\n") + 1 for name in names]
    column_lines = max(sum(lines[k::ncol]) for k in range(ncol)) if lines else 0
    fig.set_figheight(fig.get_figheight() + (column_lines * 1.25 + len(lines) / ncol * 0.5) * LEGEND_PT / 72)
    fig.legend(handles, names, loc="outside lower center", fontsize=LEGEND_PT, ncol=ncol, frameon=False)


def time_histories(
    runs: Sequence[tuple[str, Mapping[str, np.ndarray]]],
    path: Path,
    title: str = "",
    limits: Mapping[str, float] | None = None,
) -> Path:
    """Stacked panels as the paper's Figure 10 (plus the vertical wind), one line per (label, history)
    run; ``limits`` {history key: value in the panel's unit} drawn as dashed red lines; the legend
    below the last panel."""
    fig, axes = _subplots(len(HISTORY_PANELS), 1, figsize=(8, 12), sharex=True)
    for label, h in runs:
        for ax, (key, ylabel, scale) in zip(axes, HISTORY_PANELS, strict=True):
            ax.plot(h["time_s"], np.asarray(h[key]) * scale, lw=1.0, label=label)
            ax.set_ylabel(ylabel)
    for ax, (key, _, _) in zip(axes, HISTORY_PANELS, strict=True):
        for value in np.atleast_1d((limits or {}).get(key, [])):
            ax.axhline(value, color="tab:red", ls="--", lw=1.0)
        ax.grid(alpha=0.3)
        _plain_ticks(ax)
    axes[-1].set_xlabel("time [s]")
    fig.align_ylabels(axes)
    if len(runs) > 1 or limits:
        if limits:
            axes[-1].plot([], [], color="tab:red", ls="--", lw=1.0, label="limit")
        _legend_below(fig, axes[-1], len(runs) + bool(limits))
    return _titled(fig, path, title)


def record_fit(
    time_s: np.ndarray,
    wind_m_s: np.ndarray,
    measured: np.ndarray,
    model: Mapping[str, np.ndarray],
    path: Path,
    *,
    ylabel: str,
    title: str = "",
) -> Path:
    """A measured record against the model's histories ({label: values}, e.g. before / after a fit),
    with the record's wind (n, 2: downwind, up) in the panel below."""
    fig, (top, bottom) = _subplots(2, 1, figsize=(8, 6), sharex=True, height_ratios=(2, 1))
    top.plot(time_s, measured, ".", ms=3, color="0.3", label="measured")
    for label, values in model.items():
        top.plot(time_s, values, lw=1.2, label=label)
    top.set_ylabel(ylabel)
    bottom.plot(time_s, wind_m_s[:, 0], lw=1.0, label="downwind")
    bottom.plot(time_s, wind_m_s[:, 1], lw=1.0, label="up")
    bottom.set_ylabel("wind [m/s]")
    bottom.set_xlabel("time [s]")
    bottom.legend(fontsize=8, loc="best")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        _plain_ticks(ax)
    _legend_below(fig, top, 1 + len(model))
    return _titled(fig, path, title)


MAX_TICKS = 12  # a map's axis labels at most this many of its values (every k-th): none overlap


def _tick_stride(n: int) -> int:
    return max(1, math.ceil(n / MAX_TICKS))


def heatmap(
    values: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    *,
    xlabel: str,
    ylabel: str,
    title: str,
    cbar: str,
    path: Path,
    cmap: str = "viridis",
    categorical: Sequence[str] | None = None,
    limit: float | None = None,
) -> Path:
    """2-D map of a metric over two grid axes (values shape (len(y), len(x))). Small grids print each
    cell's value (or class); ``limit`` is marked on the colour bar (or named, when outside the colour
    range) and cells at or beyond it are outlined in red (on a grid of more than MAX_ANNOTATED_CELLS
    cells, the boundary of that region as one red line)."""
    fig, ax = _subplots(figsize=(7, 4.8))
    xs, ys = np.arange(len(x)), np.arange(len(y))
    if categorical is not None:
        palette = ["#1a9850", "#fdd835", "#d73027", "#9e9e9e", "#5e35b1", "#00acc1"]
        cm = matplotlib.colors.ListedColormap(palette[: len(categorical)])
        im = ax.imshow(values, origin="lower", aspect="auto", cmap=cm, vmin=-0.5, vmax=len(categorical) - 0.5)
        cb = fig.colorbar(im, ax=ax, ticks=range(len(categorical)))
        cb.ax.set_yticklabels(categorical)
    else:
        im = ax.imshow(values, origin="lower", aspect="auto", cmap=cmap)
        cb = fig.colorbar(im, ax=ax, label=cbar)
        if limit is not None:
            lo, hi = im.get_clim()
            if lo <= limit <= hi:
                cb.ax.axhline(limit, color="tab:red", lw=2.0)
                cb.set_label(f"{cbar} (red: limit {_number(limit)})")
            else:
                cb.set_label(
                    f"{cbar} (limit {_number(limit)}: {'every cell below' if limit > hi else 'every cell beyond'})"
                )
            at_limit = np.asarray(values) >= limit
            if np.size(values) > MAX_ANNOTATED_CELLS and min(np.shape(values)) > 1:  # big: one boundary line
                ax.contour(at_limit.astype(float), levels=[0.5], colors="tab:red", linewidths=1.2)
            else:  # each cell at or beyond the limit outlined, one artist for all
                iys, ixs = np.nonzero(at_limit)
                cells = [matplotlib.patches.Rectangle((i - 0.5, j - 0.5), 1, 1) for j, i in zip(iys, ixs, strict=True)]
                edges = matplotlib.collections.PatchCollection(cells, facecolor="none", edgecolor="tab:red", lw=2.0)
                ax.add_collection(edges)
    if np.size(values) <= MAX_ANNOTATED_CELLS:
        for iy, ix in np.ndindex(np.shape(values)):
            v = np.asarray(values)[iy, ix]
            text = categorical[int(v)] if categorical is not None else _number(v)
            r, g, b, _ = im.cmap(im.norm(v))
            ink = "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"  # readable on its cell
            ax.text(ix, iy, text, ha="center", va="center", fontsize=7, color=ink)
    kx, ky = _tick_stride(len(x)), _tick_stride(len(y))
    ax.set_xticks(xs[::kx], [f"{v:g}" for v in x[::kx]], rotation=45 if len(xs[::kx]) > 8 else 0)
    ax.set_yticks(ys[::ky], [f"{v:g}" for v in y[::ky]])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    return _titled(fig, path, title)


def cable_profiles(profiles: Sequence[tuple[str, np.ndarray]], path: Path, title: str = "") -> Path:
    """Final cable shapes ((n, 2) rows of x downwind, height [m]) as the paper's Figures 13 and 15; the x
    axis spans the shapes (not equal scales: a 1 km cable leans by tens of metres), the legend below."""
    fig, ax = _subplots(figsize=(8, 6))
    for label, pos in profiles:
        ax.plot(pos[:, 0], pos[:, 1], marker=".", ms=3, lw=1.2, label=label)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("x downwind of the winch [m]")
    ax.set_ylabel("height [m]")
    ax.grid(alpha=0.3)
    _plain_ticks(ax)
    _legend_below(fig, ax, len(profiles))
    return _titled(fig, path, title)


TORNADO_COLUMNS = 3  # at most this many panels a row of a tornado plot (four: two rows of two)
BAR_IN = 0.22  # a bar's height [in]: its 10 pt name clear of its neighbours'


def tornado(
    panels: Mapping[str, Mapping[str, float]], path: Path, *, xlabel: str, title: str, zero: float = 1e-12
) -> Path:
    """One bar chart per output ({output: {parameter: value}}), bars sorted by |value|, coloured by sign
    with a legend; values with |v| <= ``zero`` are dropped from the bars and named in a note. At most
    TORNADO_COLUMNS panels a row; the rows as tall as their most bars need."""
    kept = {o: {k: v for k, v in values.items() if abs(v) > zero} for o, values in panels.items()}
    dropped = set().union(*(set(values) - set(kept[o]) for o, values in panels.items()))
    cols = len(panels) if len(panels) <= TORNADO_COLUMNS else min(TORNADO_COLUMNS, math.ceil(math.sqrt(len(panels))))
    rows = math.ceil(len(panels) / cols)
    bars = max((len(k) for k in kept.values()), default=1)
    fig, axes = _subplots(rows, cols, figsize=(4.2 * cols, rows * max(4.0, 1.4 + BAR_IN * bars)), squeeze=False)
    colours = {True: "tab:red", False: "tab:blue"}
    for ax, (output, values) in zip(axes.ravel(), kept.items(), strict=False):
        names = sorted(values, key=lambda k: abs(values[k]))
        ax.barh(names, [values[k] for k in names], color=[colours[values[k] > 0] for k in names])
        ax.axvline(0, color="k", lw=0.8)
        ax.set_title(_wrap(output, 3.0, 9), fontsize=9)
        ax.set_xlabel(_wrap(xlabel, 2.2, 10))
        _few_ticks(ax.xaxis, 4)
        ax.grid(alpha=0.3, axis="x")
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    handles = [
        matplotlib.patches.Patch(color=colours[up], label=text)
        for up, text in ((True, "raises it"), (False, "lowers it"))
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=2, frameon=False)
    note = f"zero for every output here (not shown): {', '.join(sorted(dropped))}" if dropped else ""
    return _titled(fig, path, title + (f"\n{note}" if note else ""))


def curves(
    x: np.ndarray, series: Mapping[str, np.ndarray], path: Path, *, xlabel: str, ylabel: str, title: str
) -> Path:
    """Several labelled lines over one axis."""
    fig, ax = _subplots(figsize=(8, 4.5))
    for label, y in series.items():
        ax.plot(x, y, marker="o", ms=3, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=LEGEND_PT, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    return _titled(fig, path, title)


MAX_LEGEND_LINES = 12  # more conditions than this: lines without a legend (the title says so)


def exceedance(
    panels: Sequence[tuple[str, Sequence[tuple[str, np.ndarray]], float | None]],
    path: Path,
    *,
    title: str,
    shade: tuple[str, Sequence[float]] | None = None,
) -> Path:
    """Exceedance curves side by side: per panel (xlabel, [(condition label, per-seed values)], limit),
    the empirical probability that a seed's value exceeds x (rank / (n + 1), log scale), one line per
    condition, the limit as a dashed red line. Beyond MAX_LEGEND_LINES conditions the lines have no
    legend; ``shade`` (label, one value per condition) then colours them by that value with a colour bar."""
    fig, axes = _subplots(1, len(panels), figsize=(5.5 * len(panels), 4.8), squeeze=False)
    n_lines = max(len(c) for _, c, _ in panels)
    shaded = shade is not None and n_lines > MAX_LEGEND_LINES
    if shaded:
        norm = matplotlib.colors.Normalize(min(shade[1]), max(shade[1]))
        cmap = matplotlib.colormaps["viridis"]
    for ax, (xlabel, conditions, limit) in zip(axes[0], panels, strict=True):
        for i, (label, values) in enumerate(conditions):
            v, p = seeds.exceedance_points(values)
            colour = {"color": cmap(norm(shade[1][i]))} if shaded else {}
            ax.step(v, p, where="post", lw=1.0, label=label, **colour)
        if limit is not None:
            ax.axvline(limit, color="tab:red", ls="--", lw=1.0, label="limit")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("P(a seed exceeds x)")
        ax.grid(alpha=0.3, which="both")
    if n_lines <= MAX_LEGEND_LINES:
        _legend_below(fig, axes[0][0], n_lines + 1)
    elif shaded:
        fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes[0].tolist(), label=shade[0])
        title += f" ({n_lines} conditions, coloured by {shade[0]})"
    else:
        title += f" ({n_lines} conditions, no legend)"
    return _titled(fig, path, title)


def modes_vs_wind(
    speed: np.ndarray,
    modes: Sequence[tuple[str, np.ndarray, np.ndarray]],
    path: Path,
    *,
    zeta_min: float,
    title: str,
) -> Path:
    """Frequency [Hz] and damping ratio against wind speed, one line per tracked mode (label, f, zeta);
    zeta_min as a dashed line and zeta = 0 (the stability boundary) as a solid one."""
    fig, (top, bottom) = _subplots(2, 1, figsize=(8, 7), sharex=True)
    for label, f, z in modes:
        top.plot(speed, f, marker="o", ms=3, label=label)
        bottom.plot(speed, z, marker="o", ms=3)
    top.set_ylabel("frequency [Hz]")
    top.set_yscale("log")
    bottom.axhline(zeta_min, color="tab:red", ls="--", lw=1.0, label=f"ζ_min = {zeta_min:g}")
    bottom.axhline(0.0, color="k", lw=0.8)
    bottom.set_ylabel("damping ratio ζ")
    bottom.set_yscale("symlog", linthresh=1e-3)  # growing (< 0) and lightly damped modes stay visible
    bottom.set_xlabel("wind speed [m/s]")
    bottom.legend(fontsize=LEGEND_PT, frameon=False)
    for ax in (top, bottom):
        ax.grid(alpha=0.3, which="both")
    top.legend(fontsize=LEGEND_PT, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    return _titled(fig, path, title)


def root_locus(speed: np.ndarray, eigenvalues: np.ndarray, path: Path, *, zeta_min: float, title: str) -> Path:
    """Eigenvalues (speeds, modes) in the complex plane coloured by wind speed, upper half plane, the
    zeta = zeta_min ray dashed. Both panels: all modes (symlog real axis) and the low ones (linear)."""
    fig, axes = _subplots(1, 2, figsize=(11, 4.8), squeeze=False)
    norm = matplotlib.colors.Normalize(float(np.min(speed)), float(np.max(speed)))
    cmap = matplotlib.colormaps["viridis"]
    lam = np.asarray(eigenvalues)
    colours = np.broadcast_to(np.asarray(speed)[:, None], lam.shape)
    ok = np.isfinite(lam)
    low = ok & (np.abs(lam) <= np.nanpercentile(np.abs(lam[ok]), 40) if ok.any() else ok)
    for ax, keep, name in ((axes[0][0], ok, "all modes"), (axes[0][1], low, "the slowest 40 %")):
        ax.scatter(lam.real[keep], lam.imag[keep], c=colours[keep], cmap=cmap, norm=norm, s=9)
        top = float(np.max(lam.imag[keep])) if keep.any() else 1.0
        slope = math.sqrt(1 - zeta_min**2) / zeta_min if zeta_min > 0 else np.inf
        ax.plot([0, -top / slope], [0, top], color="tab:red", ls="--", lw=1.0, label=f"ζ = {zeta_min:g}")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("Re λ [1/s]")
        ax.set_ylabel("Im λ [rad/s]")
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_xscale("symlog", linthresh=1e-2)
    # a label every few decades: the rates span up to 6 of them (2 c / l_u of a short cable's segments)
    axes[0][0].xaxis.set_major_locator(matplotlib.ticker.SymmetricalLogLocator(base=10, linthresh=1e-2))
    axes[0][0].xaxis.get_major_locator().set_params(numticks=5)
    _legend_below(fig, axes[0][0], 1)  # the ray is the same in both panels; below them, off the points
    fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes[0].tolist(), label="wind speed [m/s]")
    return _titled(fig, path, title)


def scatter_panels(
    panels: Sequence[tuple[str, Sequence[tuple[str, np.ndarray, np.ndarray]]]],
    path: Path,
    *,
    ylabel: str,
    levels: Sequence[tuple[float, str]],
    title: str,
) -> Path:
    """Points side by side: per panel (xlabel, [(series label, x, y)]), one marker colour per series, the
    ``levels`` (value, label) as dashed horizontal lines; at most MAX_LEGEND_LINES series get a legend."""
    cols = min(3, len(panels))
    rows = math.ceil(len(panels) / cols)
    fig, axes = _subplots(rows, cols, figsize=(4.6 * cols, 3.6 * rows), squeeze=False)
    n_series = max(len(s) for _, s in panels)
    for ax, (xlabel, series) in zip(axes.ravel(), panels, strict=False):
        for label, x, y in series:
            ax.plot(x, y, "o", ms=4, alpha=0.8, label=label)
        for value, name in levels:
            ax.axhline(value, color="tab:red" if value >= 1.0 else "tab:orange", ls="--", lw=1.0, label=name)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        _few_ticks(ax.xaxis)
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    if n_series <= MAX_LEGEND_LINES:
        _legend_below(fig, axes[0][0], n_series + len(levels))
    else:
        title += f" ({n_series} conditions, no legend)"
    return _titled(fig, path, title)


def return_levels(
    panels: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]], path: Path, *, title: str
) -> Path:
    """Return level against return period side by side: per panel (ylabel, years, level, band low, band
    high, the empirical level), log years."""
    fig, axes = _subplots(1, len(panels), figsize=(5.5 * len(panels), 4.4), squeeze=False)
    for ax, (ylabel, years, level, lo, hi, emp) in zip(axes[0], panels, strict=True):
        ax.fill_between(years, lo, hi, color="tab:blue", alpha=0.2, label="5-95 % (bootstrap over seeds)")
        ax.plot(years, level, color="tab:blue", label="Gumbel fits, long-term")
        ax.plot(years, emp, "k.", ms=4, label="per-seed maxima (empirical)")
        ax.set_xscale("log")
        ax.set_xlabel("return period [years]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
    _legend_below(fig, axes[0][0], 3)
    return _titled(fig, path, title)


def operability(
    speeds: np.ndarray,
    series: Sequence[tuple[str, np.ndarray]],
    climate_speeds: np.ndarray,
    climate_mass: np.ndarray,
    path: Path,
    *,
    title: str,
) -> Path:
    """The share of seeds within every limit against mean speed (one line per intensity) above the
    climate's speed distribution (its probability per quadrature speed)."""
    fig, (top, bottom) = _subplots(2, 1, figsize=(7.5, 6.0), sharex=True, height_ratios=(2, 1))
    for label, y in series:
        top.plot(speeds, y, marker="o", ms=3, label=label)
    top.set_ylabel("P(period within limits)")
    top.set_ylim(-0.02, 1.02)
    top.grid(alpha=0.3)
    width = np.min(np.diff(climate_speeds)) if climate_speeds.size > 1 else 1.0
    density = climate_mass / width
    bottom.bar(climate_speeds, density, width=width, color="tab:gray")
    bottom.axvspan(speeds.min(), speeds.max(), color="tab:green", alpha=0.1, label="swept speeds")
    shown = climate_speeds[np.cumsum(climate_mass) <= 1.0 - 1e-4]  # the climate's tail past 1e-4 is not drawn
    top.set_xlim(0.0, max(float(speeds.max()), float(shown.max()) if shown.size else 0.0) + 1.0)
    bottom.set_xlabel("mean wind speed [m/s]")
    bottom.set_ylabel("climate [1/(m/s)]")
    bottom.grid(alpha=0.3)
    _legend_below(fig, top, len(series))
    return _titled(fig, path, title)


def contour(
    contour_speed: np.ndarray,
    contour_intensity: np.ndarray,
    speeds: np.ndarray,
    intensities: np.ndarray,
    path: Path,
    *,
    title: str,
    design: Sequence[tuple[str, float, float]] = (),
) -> Path:
    """An environmental contour (speed, intensity) with the sweep's conditions as points and the design
    conditions ``design`` ((label, speed, intensity) each) as stars."""
    fig, ax = _subplots(figsize=(7, 4.8))
    ax.plot(contour_speed, contour_intensity, color="tab:red", label="environmental contour")
    s, i = np.meshgrid(speeds, intensities, indexing="ij")
    ax.plot(s.ravel(), i.ravel(), "ko", ms=4, label="swept conditions")
    for k, (label, u, ti) in enumerate(design):
        if np.isfinite(u):
            ax.plot([u], [ti], marker="*", ms=14 - 3 * k, ls="", label=label)
    ax.set_xlabel("mean wind speed [m/s]")
    ax.set_ylabel("turbulence intensity")
    ax.grid(alpha=0.3)
    _legend_below(fig, ax, 2 + len(design))
    return _titled(fig, path, title)
