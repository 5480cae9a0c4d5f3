"""phasemag: quantitative phase-based motion magnification on the GPU.

Recordings in (Photron .cih/.cihx, Phantom .cine, image folders, video files), numpy out::

    import phasemag
    rec = phasemag.open("beam.cih")                       # len, fps, shape, bits; rec[i] is a frame
    mag = phasemag.magnify(rec, alpha=10, band=(15, 21))  # float32 (T, H, W) in [0, 1]
    d = phasemag.track(mag, method="klt", roi=(300, 4, 200, 24))  # (T, 2): dx, dy in px

Frames are numpy arrays (T, H, W) or (T, H, W, 3) of uint8, uint16 or float32 (float32 in
[0, 1] of the full scale); C-contiguous arrays, memory-mapped ones included, are read in place
one frame at a time. Results are float32 in [0, 1] of the input's full scale (the CLI's 16-bit
output divided by 65535). Units: α dimensionless, bands in Hz, frame rates in frames/s, ROIs
and displacements in pixels. Errors are Python exceptions with the CLI's one-line messages:
``ValueError`` for parameters, ``OSError`` for files, ``RuntimeError`` for the GPU; Ctrl-C raises
``KeyboardInterrupt`` at the next frame (a set-up in progress, such as compiling the GPU
kernels, finishes first) and leaves nothing half-done.
"""

from __future__ import annotations

import csv
import json
import os
from typing import Any, Dict, Iterator, Optional, Sequence, Tuple

import numpy as np

from . import _phasemag

__all__ = [
    "info",
    "modes",
    "open",
    "Recording",
    "magnify",
    "Magnifier",
    "track",
    "denoise",
    "sweep",
    "bound",
]


def info() -> Dict[str, Any]:
    """The GPU adapter phasemag uses: name, backend, device type, driver and limits (bytes)."""
    return json.loads(_phasemag.info_json())


def bound(wavelength: float, p2p: float, epsilon: float = 1.0) -> Dict[str, Any]:
    """The magnification bound of Eq. 19 (``alpha_bound``) and α_max of Eq. 20.

    wavelength: the structure's spatial wavelength λ' in px; p2p: the motion's peak-to-peak
    δ' in px; epsilon: the tolerance ε of Eq. 20.
    """
    return json.loads(_phasemag.bound_json(wavelength, p2p, epsilon))


class Recording:
    """A recording on disk, read one frame at a time.

    ``len(rec)`` frames; ``rec.fps`` frames/s of the stored frames (None when unknown);
    ``rec.shape`` (H, W) or (H, W, 3); ``rec.bits`` effective bits per sample; ``rec[i]`` frame
    i as float32 in [0, 1] of the file's full scale; iteration yields every frame in order.
    """

    def __init__(self, native: Any, path: str):
        self._native = native
        self.path = path

    def __len__(self) -> int:
        return len(self._native)

    def __getitem__(self, index: int) -> np.ndarray:
        return self._native[index]

    def __iter__(self) -> Iterator[np.ndarray]:
        for i in range(len(self)):
            yield self._native[i]

    @property
    def fps(self) -> Optional[float]:
        return self._native.fps

    @property
    def shape(self) -> Tuple[int, ...]:
        return tuple(self._native.shape)

    @property
    def bits(self) -> int:
        return self._native.bits

    @property
    def info(self) -> Dict[str, Any]:
        """What ``phasemag probe`` says: format, size, rates, storage and effective bits, camera."""
        return json.loads(self._native.info_json())

    def __repr__(self) -> str:
        return f"phasemag.Recording({self.path!r}, {len(self)} frames, shape {self.shape}, fps {self.fps})"


def open(path: "os.PathLike[str] | str") -> Recording:  # noqa: A001 (the CLI's word)
    """Open a recording: an image folder, Photron .cih/.cihx/.mraw, Phantom .cine or a video."""
    return Recording(_phasemag.open(os.fspath(path)), os.fspath(path))


def _frames(frames: Any) -> Any:
    if isinstance(frames, Recording):
        return frames._native
    if isinstance(frames, np.ndarray):
        return frames
    raise ValueError(
        "invalid frames: give a numpy array (T, H, W[, 3]) of uint8, uint16 or float32, or a phasemag.Recording"
    )


def magnify(
    frames: Any,
    alpha: float,
    band: Tuple[float, float],
    fps: Optional[float] = None,
    pyramid: str = "half-octave",
    orientations: Optional[int] = None,
    depth: str = "auto",
    temporal: str = "ideal",
    order: int = 2,
    sigma: float = 0.0,
    attenuate: bool = False,
    reference_frame: int = 0,
    keep_highpass: bool = False,
    denoise: Optional[str] = None,
    window: Tuple[int, int] = (15, 15),
    noise: Optional[float] = None,
    lambda_: float = 0.2,
    tol: float = 1e-4,
    max_iter: int = 300,
    magnification: str = "eulerian",
    field_step: int = 8,
    field_radius: float = 16.0,
    crops: Optional[str] = None,
) -> np.ndarray:
    """Phase-based magnification of a whole clip, as ``phasemag magnify``.

    frames: array (T, H, W[, 3]) or a Recording; alpha: magnification α ≥ 0; band: (f_lo, f_hi)
    in Hz inside (0, fps/2); fps: frames/s (a Recording gives its own); pyramid: octave,
    half-octave, quarter-octave or smooth-half-octave; depth: auto, ref, max, N or +N;
    temporal: ideal (exact, whole clip) or butterworth (streaming, ``order``); sigma: phase blur
    in px; denoise: None, "wiener" (window, noise) or "tvd" (lambda_, tol, max_iter);
    magnification: "eulerian" (the paper's, sub-band phase) or "lagrangian" (the phase
    displacement field on a grid every ``field_step`` px, windows of ``field_radius`` px,
    band-passed, the content moved by α times it); crops: band crops in the spectrum, None
    (the plan's choice: one-sided on the largest levels of frames from about 500×250 up),
    "one-sided" (at any size) or "symmetric" (the reference method's). Returns float32 frames
    in [0, 1], the input's shape.
    """
    return _phasemag.magnify(
        _frames(frames), float(alpha), (float(band[0]), float(band[1])), fps, pyramid,
        orientations, depth, temporal, order, sigma, attenuate, reference_frame, keep_highpass,
        denoise, tuple(window), noise, lambda_, tol, max_iter, magnification, int(field_step),
        float(field_radius), crops,
    )


class Magnifier:
    """Streaming magnification (Butterworth) for clips that do not fit memory.

    ``push(frame)`` takes one (H, W) or (H, W, 3) frame and returns the magnified frames that are
    ready (possibly none: up to three frames are in flight on the GPU); ``flush()`` returns the
    rest. The first frame is the reference. The ideal filter needs the whole clip and is refused
    here (``ValueError``); ``phasemag.magnify`` runs it.
    """

    def __init__(
        self,
        alpha: float,
        band: Tuple[float, float],
        fps: float,
        pyramid: str = "half-octave",
        orientations: Optional[int] = None,
        depth: str = "auto",
        temporal: str = "butterworth",
        order: int = 2,
        sigma: float = 0.0,
        attenuate: bool = False,
        keep_highpass: bool = False,
    ):
        self._native = _phasemag.Magnifier(
            float(alpha), (float(band[0]), float(band[1])), float(fps), pyramid, orientations,
            depth, temporal, order, sigma, attenuate, keep_highpass,
        )

    def push(self, frame: np.ndarray) -> list:
        return self._native.push(frame)

    def flush(self) -> list:
        return self._native.flush()


def track(
    frames: Any,
    method: str = "phase",
    roi: Optional[Tuple[int, int, int, int]] = None,
    reference_frame: int = 0,
) -> np.ndarray:
    """Displacement of every frame against ``reference_frame``: (T, 2) float32 of (dx, dy) px.

    method: centroid, centroid-weighted, klt or phase; roi: (x, y, w, h) in px.
    """
    return _phasemag.track(_frames(frames), method, roi, reference_frame)


def denoise(
    frames: Any,
    method: str = "wiener",
    window: Tuple[int, int] = (15, 15),
    noise: Optional[float] = None,
    lambda_: float = 0.2,
    tol: float = 1e-4,
    max_iter: int = 300,
) -> np.ndarray:
    """Wiener (``wiener2`` semantics; window in px, noise variance) or TVD (ROF: λ, tolerance,
    iteration limit) enhancement of every frame; colour frames on Y of YIQ."""
    return _phasemag.denoise(_frames(frames), method, tuple(window), noise, lambda_, tol, max_iter)


def _read_table(path: str) -> Dict[str, np.ndarray]:
    with builtins_open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out: Dict[str, np.ndarray] = {}
    for key in (rows[0].keys() if rows else []):
        col = [r[key] for r in rows]
        try:
            out[key] = np.array([float(v) for v in col])
        except ValueError:
            out[key] = np.array(col)
    return out


def sweep(output: "os.PathLike[str] | str", input: "Optional[os.PathLike[str] | str]" = None, **options: Any) -> Dict[str, Any]:
    """The α-sweep study, as ``phasemag sweep``: writes the report folder ``output`` and returns
    ``{"report": path, "sweep": {...}, "fits": {...}}`` with the tables of ``sweep.csv`` and
    ``fits.csv`` as dicts of numpy columns.

    options (the CLI's names with ``_``): alphas ("0:12:1"), band (Hz), fps, pyramid, pyramids,
    depths, denoise ("none,wiener,tvd"), trackers ("centroid,centroid-weighted,klt,phase"), roi (x, y, w, h px),
    axis ("x"/"y"), epsilon, wavelength (px), truth / reference (CSV paths), mm_per_px, scale and
    frames (the built-in synthetic), max_iter (TVD), magnifications ("eulerian",
    "lagrangian" or both: each method's report in a folder named after it, the tables of
    every method in the top-level CSVs' ``magnification`` column), field_step and field_radius
    (px, the Lagrangian field), crops (None, "one-sided" or "symmetric": the Eulerian
    magnifier's band crops, as ``magnify``). ``input`` None: the Table 1 synthetic.
    """
    out = _phasemag.sweep(
        os.fspath(output), None if input is None else os.fspath(input), **options
    )
    out = os.fspath(out)
    return {
        "report": out,
        "sweep": _read_table(os.path.join(out, "sweep.csv")),
        "fits": _read_table(os.path.join(out, "fits.csv")),
    }


def modes(frames: Any, output: "os.PathLike[str] | str", **options: Any) -> Dict[str, Any]:
    """Vibration modes from video, as ``phasemag modes``: full-field phase displacement,
    Welch spectra, bands to magnify, FDD/EFDD modes, pictures, ``report.html`` and UFF export,
    written to the folder ``output``.

    ``frames``: a path (any recording ``open`` reads), a ``Recording`` or a numpy array
    (T, H, W[, 3]) of uint8/uint16/float32 (then give ``fps``). options (the CLI's names with
    ``_``): fps (frames/s), roi (x, y, w, h px) and grid (px, 8), or points (a list of (x, y)
    px) instead of both,
    axis ("x", "y", "both"), level, band ((lo, hi) Hz), max_modes (10), segment (frames),
    mm_per_px, reference_frame (0), gifs (True), magnify_modes (False: a magnified clip
    per mode in ``output/magnified_mode_N``).

    Returns ``{"output": path, "summary": {...}, "modes": {...}, "shapes": {...},
    "bands": {...}, "points": {...}, "displacements": array}``: the tables of ``modes.csv``
    (frequency_hz, damping_ratio, damping_half_power, mac_max_other, damping_log_decrement,
    damping_rel_sd_bound), ``shapes.csv``,
    ``bands.csv`` and ``points.csv`` as dicts of numpy columns, and ``displacements.npy``
    memory-mapped: float32 (frames, measured points, 2), ``[..., 0]`` = dx, ``[..., 1]`` = dy,
    px. Raises ``ValueError`` for parameters, ``OSError`` for files, ``RuntimeError`` for the
    GPU, ``KeyboardInterrupt`` on Ctrl-C (nothing is left under ``output``).
    """
    if isinstance(frames, (str, os.PathLike)):
        frames = open(frames)
    out = os.fspath(output)
    summary = json.loads(_phasemag.modes(_frames(frames), out, **options))
    return {
        "output": out,
        "summary": summary,
        "modes": _read_table(os.path.join(out, "modes.csv")),
        "shapes": _read_table(os.path.join(out, "shapes.csv")),
        "bands": _read_table(os.path.join(out, "bands.csv")),
        "points": _read_table(os.path.join(out, "points.csv")),
        "displacements": np.load(os.path.join(out, "displacements.npy"), mmap_mode="r"),
    }


import builtins as _builtins  # noqa: E402

builtins_open = _builtins.open
