"""Matplotlib figures saved to files (Agg backend; imported by nothing in the core)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

# Figure 10 panels: F, theta, omega, X, Y, V_x (top to bottom)
HISTORY_PANELS = (
    ("main_tension_n", "F [kN]", 1e-3),
    ("pitch_rad", "θ [deg]", 180 / np.pi),
    ("rate_rad_s", "ω [deg/s]", 180 / np.pi),
    ("knot_x_downwind_m", "X (downwind) [m]", 1.0),
    ("knot_y_m", "Y [m]", 1.0),
    ("wind_x_m_s", "Vx [m/s]", 1.0),
)


def _save(fig, path: Path) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def time_histories(runs: Sequence[tuple[str, Mapping[str, np.ndarray]]], path: Path, title: str = "") -> Path:
    """Six stacked panels as the paper's Figure 10, one line per (label, history) run."""
    fig, axes = plt.subplots(len(HISTORY_PANELS), 1, figsize=(8, 11), sharex=True)
    for label, h in runs:
        for ax, (key, ylabel, scale) in zip(axes, HISTORY_PANELS, strict=True):
            ax.plot(h["time_s"], np.asarray(h[key]) * scale, lw=1.0, label=label)
            ax.set_ylabel(ylabel)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if len(runs) > 1:
        axes[0].legend(fontsize=7, ncol=min(4, len(runs)))
    if title:
        axes[0].set_title(title)
    return _save(fig, path)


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
) -> Path:
    """2-D map of a metric over two grid axes (values shape (len(y), len(x)))."""
    fig, ax = plt.subplots(figsize=(7, 4.8))
    xs, ys = np.arange(len(x)), np.arange(len(y))
    if categorical is not None:
        palette = ["#1a9850", "#fdd835", "#d73027", "#9e9e9e", "#5e35b1", "#00acc1"]
        cm = matplotlib.colors.ListedColormap(palette[: len(categorical)])
        im = ax.imshow(values, origin="lower", aspect="auto", cmap=cm, vmin=-0.5, vmax=len(categorical) - 0.5)
        cb = fig.colorbar(im, ax=ax, ticks=range(len(categorical)))
        cb.ax.set_yticklabels(categorical)
    else:
        im = ax.imshow(values, origin="lower", aspect="auto", cmap=cmap)
        fig.colorbar(im, ax=ax, label=cbar)
    ax.set_xticks(xs, [f"{v:g}" for v in x], rotation=45 if len(x) > 8 else 0)
    ax.set_yticks(ys, [f"{v:g}" for v in y])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    return _save(fig, path)


def cable_profiles(profiles: Sequence[tuple[str, np.ndarray]], path: Path, title: str = "") -> Path:
    """Steady-state cable shapes ((n, 2) rows of x downwind, height [m]) as the paper's Figures 13 and 15."""
    fig, ax = plt.subplots(figsize=(6, 6))
    for label, pos in profiles:
        ax.plot(pos[:, 0], pos[:, 1], marker=".", ms=3, lw=1.2, label=label)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("x downwind [m]")
    ax.set_ylabel("height [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title)
    return _save(fig, path)


def bars(labels: Sequence[str], values: np.ndarray, path: Path, *, xlabel: str, title: str) -> Path:
    """Horizontal bar chart sorted by |value| (tornado plot)."""
    order = np.argsort(np.abs(values))
    fig, ax = plt.subplots(figsize=(7, max(3, 0.3 * len(labels))))
    ax.barh(
        np.asarray(labels)[order],
        np.asarray(values)[order],
        color=["tab:red" if v > 0 else "tab:blue" for v in np.asarray(values)[order]],
    )
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="x")
    return _save(fig, path)


def curves(
    x: np.ndarray, series: Mapping[str, np.ndarray], path: Path, *, xlabel: str, ylabel: str, title: str
) -> Path:
    """Several labelled lines over one axis."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, y in series.items():
        ax.plot(x, y, marker="o", ms=3, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, path)
