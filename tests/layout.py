"""The layout of a drawn matplotlib figure, checked as a reader would see the png: no legend cut off
by the canvas or lying over plotted data, no tick labels over one another, no label or title over
another text or another panel, no panel too small to read, no text off the canvas.

``problems(fig)`` lists what is wrong (empty: the layout is fine); ``check(fig, name)`` asserts that
it is empty. Geometry is compared in display pixels after ``fig.draw_without_rendering()`` (the
layout savefig draws); ``TOL_PX`` of slack absorbs sub-pixel rounding of text extents, nothing
a reader could see."""

from __future__ import annotations

import math

import matplotlib.collections
import matplotlib.image
import matplotlib.legend
import matplotlib.lines
import matplotlib.patches
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.transforms import Bbox

MIN_PANEL_IN = 1.2  # a panel narrower or lower than this (inches) cannot be read at the report's size
TOL_PX = 1.0  # overlaps and excursions up to one pixel are rounding, not layout


def _shrunk(b: Bbox, px: float = TOL_PX) -> Bbox:
    return Bbox.from_extents(b.x0 + px, b.y0 + px, b.x1 - px, b.y1 - px)


def _overlap(a: Bbox, b: Bbox) -> bool:
    """True when a and b share more than TOL_PX in both directions."""
    (ax0, ay0), (ax1, ay1) = a.get_points()
    (bx0, by0), (bx1, by1) = b.get_points()
    return min(ax1, bx1) - max(ax0, bx0) > TOL_PX and min(ay1, by1) - max(ay0, by0) > TOL_PX


def _inside(inner: Bbox, outer: Bbox) -> bool:
    return (
        inner.x0 >= outer.x0 - TOL_PX
        and inner.y0 >= outer.y0 - TOL_PX
        and inner.x1 <= outer.x1 + TOL_PX
        and inner.y1 <= outer.y1 + TOL_PX
    )


def _any_in(box: Bbox, pts: np.ndarray) -> bool:
    """Does any finite point (n, 2) lie in box?"""
    pts = pts[np.isfinite(pts).all(axis=1)]
    return bool(np.any((pts[:, 0] >= box.x0) & (pts[:, 0] <= box.x1) & (pts[:, 1] >= box.y0) & (pts[:, 1] <= box.y1)))


def _is_colorbar(ax) -> bool:
    return getattr(ax, "_colorbar", None) is not None


def _panels(fig):
    return [ax for ax in fig.axes if ax.get_visible()]


def _shown(text) -> bool:
    return text.get_visible() and bool(text.get_text().strip())


def _tick_labels(axis):
    """The drawn tick labels of one axis: major and minor ticks in the view (what Axis.draw draws),
    either side (a colour bar labels its right side), visible and not empty."""
    return [t for tick in axis._update_ticks() for t in (tick.label1, tick.label2) if _shown(t)]


def _titles(ax):
    return [t for t in (ax.title, ax._left_title, ax._right_title) if _shown(t)]


def _axis_texts(ax):
    """(kind, text) of the axes' own layout texts: axis labels, titles, offset texts."""
    out = [("title", t) for t in _titles(ax)]
    for axis, name in ((ax.xaxis, "xlabel"), (ax.yaxis, "ylabel")):
        if _shown(axis.label):
            out.append((name, axis.label))
        if _shown(axis.offsetText):
            out.append((f"{name[0]} offset", axis.offsetText))
    return out


def _legends(fig):
    return [a.get_legend() for a in fig.axes if a.get_legend() is not None] + list(fig.legends)


def _rotated_box(text, renderer):
    """(centre (2,), unrotated width, height, angle [rad], drawn box) of a text's drawn rectangle."""
    box = text.get_window_extent(renderer)
    angle = text.get_rotation()
    centre = np.array([box.x0 + box.x1, box.y0 + box.y1]) / 2
    if angle % 180 == 0:
        return centre, box.width, box.height, math.radians(angle), box
    text.set_rotation(0)
    flat = text.get_window_extent(renderer)
    text.set_rotation(angle)
    return centre, flat.width, flat.height, math.radians(angle), box


def _labels_overlap(a, b) -> bool:
    """Do two tick labels' rectangles (:func:`_rotated_box`) overlap? Rotated labels (a map's 45 deg
    speeds) are compared in their own frame: their axis-aligned boxes overlap long before the letters do."""
    (ca, wa, ha, ta, box_a), (cb, wb, hb, tb, box_b) = a, b
    if not math.isclose(ta, tb):
        return _overlap(box_a, box_b)
    d = cb - ca
    along = abs(d[0] * math.cos(ta) + d[1] * math.sin(ta))
    across = abs(-d[0] * math.sin(ta) + d[1] * math.cos(ta))
    return along < (wa + wb) / 2 - TOL_PX and across < (ha + hb) / 2 - TOL_PX


def _data_geometry(ax):
    """(what, test) per plotted artist of ``ax``: test(box) says whether the artist draws inside the
    display-space Bbox ``box`` (lines by their segments, markers and scatter points by their centres,
    patches and filled areas by their outlines, images by their extent)."""
    out = []
    for line in ax.lines:
        if not line.get_visible() or len(line.get_xydata()) == 0:
            continue
        path = line.get_transform().transform_path(line.get_path())
        pts = path.vertices
        drawn_line = line.get_linestyle() not in ("None", "none", "", " ") and len(pts) > 1
        marker = line.get_marker() not in (None, "None", "none", "", " ")

        def hit(box, path=path, pts=pts, drawn_line=drawn_line, marker=marker):
            if marker and _any_in(box, pts):
                return True
            return drawn_line and path.intersects_bbox(box, filled=False)

        out.append((f"line {line.get_label()!r}", hit))
    for coll in ax.collections:
        if not coll.get_visible():
            continue
        offsets = coll.get_offsets()
        if isinstance(coll, matplotlib.collections.PathCollection) and len(offsets):  # scatter
            pts = coll.get_offset_transform().transform(offsets)
            out.append(("scatter", lambda box, pts=pts: _any_in(box, pts)))
            continue
        paths = [coll.get_transform().transform_path(p) for p in coll.get_paths()]
        filled = len(coll.get_facecolor()) > 0 and np.any(np.asarray(coll.get_facecolor())[:, 3] > 0)
        out.append(
            (
                type(coll).__name__,
                lambda box, paths=paths, filled=filled: any(p.intersects_bbox(box, filled=filled) for p in paths),
            )
        )
    for patch in ax.patches:
        if patch.get_visible():
            out.append((type(patch).__name__, lambda box, patch=patch: _overlap(patch.get_window_extent(), box)))
    for image in ax.images:
        if image.get_visible():
            out.append(("image", lambda box, image=image: _overlap(image.get_window_extent(), box)))
    return out


def _legend_problems(fig, renderer):
    canvas = fig.bbox
    out = []
    for legend in _legends(fig):
        box = legend.get_window_extent(renderer)
        if not _inside(box, canvas):
            out.append(f"legend {_legend_names(legend)} cut off by the canvas ({_fmt(box)} in {_fmt(canvas)})")
        for ax in _panels(fig):
            on_panel = Bbox.intersection(_shrunk(box), ax.get_window_extent(renderer))
            if on_panel is None:
                continue
            for what, hit in _data_geometry(ax):
                if hit(on_panel):
                    out.append(f"legend {_legend_names(legend)} covers {what} in panel {_ax_name(ax)}")
    return out


def _tick_problems(fig, renderer):
    out = []
    for ax in _panels(fig):
        for axis, name in ((ax.xaxis, "x"), (ax.yaxis, "y")):
            labels = _tick_labels(axis)
            boxes = [_rotated_box(t, renderer) for t in labels]
            for i, a in enumerate(boxes):
                for j in range(i + 1, len(boxes)):
                    if _labels_overlap(a, boxes[j]):
                        out.append(
                            f"{name} tick labels {labels[i].get_text()!r} and {labels[j].get_text()!r} overlap"
                            f" in panel {_ax_name(ax)}"
                        )
    return out


def _layout_texts(fig):
    """(owner, kind, text) of every layout text: tick labels, axis labels, titles, the suptitle and
    the figure's own texts."""
    out = []
    for ax in _panels(fig):
        out += [(ax, "x tick label", t) for t in _tick_labels(ax.xaxis)]
        out += [(ax, "y tick label", t) for t in _tick_labels(ax.yaxis)]
        out += [(ax, kind, t) for kind, t in _axis_texts(ax)]
    if fig._suptitle is not None and _shown(fig._suptitle):
        out.append((None, "suptitle", fig._suptitle))
    out += [(None, "figure text", t) for t in fig.texts if _shown(t) and t is not fig._suptitle]
    return out


def _text_problems(fig, renderer):
    """Texts off the canvas; texts over each other (tick labels of one axis are _tick_problems'); texts
    over another panel; legends over a text."""
    out = []
    canvas = fig.bbox
    texts = [(owner, kind, t, t.get_window_extent(renderer)) for owner, kind, t in _layout_texts(fig)]
    for ax in _panels(fig):
        texts += [(ax, "annotation", t, t.get_window_extent(renderer)) for t in ax.texts if _shown(t)]
    for legend in _legends(fig):
        texts += [(legend, "legend text", t, t.get_window_extent(renderer)) for t in legend.get_texts() if _shown(t)]
    for _, kind, t, box in texts:
        if not _inside(box, canvas):
            out.append(f"{kind} {t.get_text()!r} off the canvas ({_fmt(box)} in {_fmt(canvas)})")
    layout = [x for x in texts if x[1] not in ("annotation", "legend text")]
    for i, (oa, ka, ta, ba) in enumerate(layout):
        for ob, kb, tb, bb in layout[i + 1 :]:
            same_axis = oa is ob and ka == kb and ka.endswith("tick label")
            if not same_axis and _overlap(ba, bb):
                out.append(f"{ka} {ta.get_text()!r} overlaps {kb} {tb.get_text()!r}")
        for ax in _panels(fig):
            if ax is not oa and _overlap(ba, ax.get_window_extent(renderer)):
                out.append(f"{ka} {ta.get_text()!r} lies over panel {_ax_name(ax)}")
        for legend in _legends(fig):
            if _overlap(ba, legend.get_window_extent(renderer)):
                out.append(f"legend {_legend_names(legend)} covers {ka} {ta.get_text()!r}")
    return out


def _size_problems(fig, renderer):
    out = []
    for ax in _panels(fig):
        if _is_colorbar(ax):
            continue
        box = ax.get_window_extent(renderer)
        w, h = box.width / fig.dpi, box.height / fig.dpi
        if min(w, h) < MIN_PANEL_IN:
            out.append(f"panel {_ax_name(ax)} is {w:.2f} x {h:.2f} in (at least {MIN_PANEL_IN} in each way)")
        if not _inside(box, fig.bbox):
            out.append(f"panel {_ax_name(ax)} off the canvas")
    return out


def _ax_name(ax) -> str:
    kind = "colour bar" if _is_colorbar(ax) else "axes"
    label = ax.get_title() or ax.get_ylabel() or ax.get_xlabel() or ""
    return f"{kind} {ax.figure.axes.index(ax)} {label!r}"


def _legend_names(legend) -> str:
    names = [t.get_text() for t in legend.get_texts()]
    return repr(names[:2] + (["..."] if len(names) > 2 else []))


def _fmt(b: Bbox) -> str:
    return f"[{b.x0:.0f}, {b.y0:.0f}, {b.x1:.0f}, {b.y1:.0f}] px"


def problems(fig) -> list[str]:
    """Every layout problem of ``fig`` (drawn here as savefig draws it), each a sentence."""
    from balloonjax.io import plots

    FigureCanvasAgg(fig)  # the png's canvas and resolution: text measured by Agg, as savefig measures it
    fig.set_dpi(plots.DPI)  # (glyph extents do not scale exactly with dpi: a legend fits at 100, not at 110)
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    return (
        _legend_problems(fig, renderer)
        + _tick_problems(fig, renderer)
        + _text_problems(fig, renderer)
        + _size_problems(fig, renderer)
    )


def check(fig, name: str) -> None:
    """Assert that ``fig`` (written as ``name``) has no layout problem."""
    found = problems(fig)
    assert not found, f"{name}: " + "; ".join(dict.fromkeys(found))


def assert_legends_off_panels(fig, name: str) -> None:
    """Stricter than :func:`check` for a figure whose legend belongs beside its panels: it has a legend,
    and none lies on any visible panel (not only off its data)."""
    legends = _legends(fig)
    assert legends, f"{name}: no legend"
    for legend in legends:
        box = legend.get_window_extent()
        for ax in _panels(fig):
            assert not box.overlaps(ax.get_window_extent()), (name, "legend covers a panel")


def check_all(figures: dict) -> None:
    """:func:`check` each of {file name: Figure} (what :func:`capture` kept)."""
    assert figures, "no figure was drawn"
    for name, fig in figures.items():
        check(fig, name)


def capture(monkeypatch, write: bool = False) -> dict:
    """{file name: Figure} of every figure the package saves from now on; written as well only when
    ``write`` (a test that reads the pngs)."""
    from pathlib import Path

    from balloonjax.io import plots

    figures = {}
    save = plots._save

    def keep(fig, path):
        figures[Path(path).name] = fig
        return save(fig, path) if write else Path(path)

    monkeypatch.setattr(plots, "_save", keep)
    return figures
