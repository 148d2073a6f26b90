"""Interactive scrubbing over rendered dance frames in notebooks (ipywidgets).

Each widget is a thin shell around a *pure* figure function: ``frame_figure`` for one dance,
``comparison_figure`` for several side by side. A notebook first shows the static figure (a
checked cell, what lecturers see without running anything), then the widget that redraws the very
same figure as the slider moves, so the two can never disagree.

Shapes: frames (N, H, W, 3) uint8 from ``mrdlib.render``; ``t`` a frame index.
"""
from __future__ import annotations

import io

import numpy as np

from ..errors import DataError


def _check_frames(frames, name: str = "frames") -> np.ndarray:
    f = np.asarray(frames)
    if f.ndim != 4 or f.shape[-1] != 3 or len(f) == 0:
        raise DataError(f"{name}: expected (N, H, W, 3) images with N >= 1, found shape {f.shape}")
    return f


def _check_t(t: int, n: int) -> int:
    if not (0 <= int(t) < n):
        raise DataError(f"frame index t: expected 0 <= t < {n}, found {t}")
    return int(t)


def frame_figure(frames, t: int = 0, *, fps: float = 30.0, title: str | None = None,
                 scale: float = 1.0):
    """A matplotlib Figure showing frame ``t`` of ``frames``, titled with the time in seconds."""
    from matplotlib.figure import Figure

    f = _check_frames(frames)
    t = _check_t(t, len(f))
    h, w = f.shape[1:3]
    fig = Figure(figsize=(scale * w / 80, scale * h / 80 + 0.35), dpi=80)
    ax = fig.add_axes((0, 0, 1, h / (h + 0.35 * 80)))
    ax.imshow(f[t])
    ax.set_axis_off()
    label = f"frame {t} / {len(f) - 1}   t = {t / fps:.2f} s"
    fig.suptitle(f"{title}: {label}" if title else label, fontsize=10, y=0.98)
    return fig


def comparison_figure(frame_sets, t: int = 0, *, titles=None, fps: float = 30.0,
                      scale: float = 1.0):
    """A Figure with frame ``t`` of several dances side by side (shorter ones hold their last
    frame), each panel titled (e.g. "ground truth", "stage 1", "stage 2")."""
    from matplotlib.figure import Figure

    sets = [_check_frames(f, f"frame_sets[{k}]") for k, f in enumerate(frame_sets)]
    if not sets:
        raise DataError("frame_sets: expected at least one (N, H, W, 3) array, found none")
    titles = list(titles) if titles is not None else [f"motion {k}" for k in range(len(sets))]
    if len(titles) != len(sets):
        raise DataError(f"titles: expected {len(sets)} titles, found {len(titles)}")
    n = max(len(f) for f in sets)
    t = _check_t(t, n)
    h, w = sets[0].shape[1:3]
    fig = Figure(figsize=(scale * len(sets) * w / 80, scale * h / 80 + 0.6), dpi=80)
    axes = fig.subplots(1, len(sets), squeeze=False)[0]
    for ax, f, name in zip(axes, sets, titles):
        ax.imshow(f[min(t, len(f) - 1)])
        ax.set_title(name, fontsize=10)
        ax.set_axis_off()
    fig.suptitle(f"frame {t} / {n - 1}   t = {t / fps:.2f} s", fontsize=10)
    return fig


def figure_png(fig) -> bytes:
    """PNG bytes of a Figure (drawn with Agg, then closed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _scrubber(n: int, fps: float, draw, description: str):
    """Play + IntSlider over frames 0..n-1 showing ``draw(t) -> Figure`` in an Image widget."""
    import ipywidgets as w

    cache: dict = {}

    def png(t: int) -> bytes:
        if t not in cache:
            cache[t] = figure_png(draw(t))
        return cache[t]

    image = w.Image(value=png(0), format="png")
    play = w.Play(value=0, min=0, max=n - 1, step=1, interval=int(round(1000 / fps)),
                  description="play")
    slider = w.IntSlider(value=0, min=0, max=n - 1, step=1, description=description,
                         continuous_update=True)
    w.jslink((play, "value"), (slider, "value"))

    def on_change(change):
        image.value = png(int(change["new"]))

    slider.observe(on_change, names="value")
    box = w.VBox([w.HBox([play, slider]), image])
    box.slider, box.play, box.image = slider, play, image     # handles for tests and callers
    return box


def frame_scrubber(frames, *, fps: float = 30.0, title: str | None = None, step: int = 1,
                   scale: float = 1.0):
    """An ipywidgets box (Play + slider + image) over ``frames[::step]``, drawing
    ``frame_figure``."""
    f = _check_frames(frames)[::step]
    return _scrubber(len(f), fps / step, lambda t: frame_figure(f, t, fps=fps / step, title=title,
                                                               scale=scale), "frame")


def comparison_scrubber(motions_or_frames, *, titles=None, fps: float | None = None, step: int = 1,
                        width: int = 240, height: int = 180, view="front", scale: float = 1.0):
    """Scrub several dances in step. Accepts rendered frame arrays (N, H, W, 3) uint8, or Motions /
    (N, 24, 3) joints, which are rendered first with ``mrdlib.render.render_frames``."""
    sets = []
    for m in motions_or_frames:
        a = None if hasattr(m, "joints") else np.asarray(m)
        if a is not None and a.ndim == 4 and a.dtype == np.uint8:
            sets.append(a)
        else:
            from .frames import render_frames
            sets.append(render_frames(m, width, height, view=view, fps=fps))
    rate = fps or float(getattr(next(iter(motions_or_frames)), "fps", 30.0))
    sets = [s[::step] for s in sets]
    n = max(len(s) for s in sets)
    return _scrubber(n, rate / step, lambda t: comparison_figure(sets, t, titles=titles,
                                                                 fps=rate / step, scale=scale),
                     "frame")
