"""Supplementary Movies 1-3: animations of the array's waveforms, as GIF and MP4.

Frames are drawn with the Agg canvas of a :class:`matplotlib.figure.Figure` (no pyplot); the
GIF is written by pillow, the MP4 (H.264) by the ffmpeg binary that ``imageio-ffmpeg`` ships
(:func:`imageio_ffmpeg.get_ffmpeg_exe`).
"""

from __future__ import annotations

from pathlib import Path

import imageio_ffmpeg
import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray
from PIL import Image

from metachron.io import atomic_path
from metachron.plotting.array import DEFAULT_SPACING


def render_frames(ds: xr.Dataset, *, max_frames: int = 150, spacing: float = DEFAULT_SPACING,
                  title: str = "", dpi: int = 80) -> list[NDArray[np.uint8]]:
    """RGB frames of the waveforms ``nu = j d + h_j(xi, t)`` of a run-file dataset."""
    times = np.asarray(ds["time"].values, dtype=float)
    picks = np.unique(np.linspace(0, times.size - 1, min(max_frames, times.size)).round()
                      .astype(int))
    xi = np.concatenate([[0.0], np.asarray(ds["xi"].values, dtype=float)])
    labels = np.asarray(ds["flagellum"].values)
    h_all = np.asarray(ds["h"].values, dtype=float)
    scale = float(np.max(np.abs(h_all[picks[-1]]))) or 1.0
    fig = Figure(figsize=(8.0, 3.6), dpi=dpi, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    lines = [ax.plot(j * spacing + np.zeros_like(xi), xi, color="tab:blue", lw=0.9)[0]
             for j in labels]
    ax.set_xlim(labels[0] * spacing - 2 * scale, labels[-1] * spacing + 2 * scale)
    ax.set_ylim(0.0, xi[-1])
    ax.set_xlabel(r"$\nu = j\,d + h_j(\xi, t)$")
    ax.set_ylabel(r"$\xi$")
    stamp = ax.set_title("")
    frames: list[NDArray[np.uint8]] = []
    for i in picks:
        h = np.concatenate([np.zeros((labels.size, 1)), h_all[i]], axis=1)
        for j, (line, hj) in enumerate(zip(lines, h, strict=True)):
            line.set_xdata(labels[j] * spacing + hj)
        stamp.set_text(f"{title}  t = {times[i]:.1f}".strip())
        canvas.draw()
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return frames


def write_gif(frames: list[NDArray[np.uint8]], path: str | Path, fps: int = 15) -> Path:
    """Write frames as an animated GIF (pillow), atomically."""
    images = [Image.fromarray(f) for f in frames]
    with atomic_path(path) as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0)
    return Path(path)


def write_mp4(frames: list[NDArray[np.uint8]], path: str | Path, fps: int = 15) -> Path:
    """Write frames as an H.264 MP4 with imageio-ffmpeg's ffmpeg, atomically."""
    height, width = frames[0].shape[:2]
    pad_w, pad_h = width + width % 2, height + height % 2  # yuv420p needs even sizes
    with atomic_path(path) as tmp:
        writer = imageio_ffmpeg.write_frames(
            str(tmp), (pad_w, pad_h), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
            output_params=["-f", "mp4"], macro_block_size=1,
        )
        writer.send(None)
        for f in frames:
            padded = np.zeros((pad_h, pad_w, 3), dtype=np.uint8)
            padded[:height, :width] = f
            writer.send(np.ascontiguousarray(padded))
        writer.close()
    return Path(path)


def write_movie(ds: xr.Dataset, stem: str | Path, *, title: str = "",
                max_frames: int = 150, fps: int = 15) -> list[Path]:
    """Write ``STEM.gif`` and ``STEM.mp4`` of a run-file dataset."""
    frames = render_frames(ds, max_frames=max_frames, title=title)
    stem = Path(stem)
    return [write_gif(frames, stem.with_suffix(".gif"), fps),
            write_mp4(frames, stem.with_suffix(".mp4"), fps)]
