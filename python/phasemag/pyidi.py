"""phasemag's phase-based displacement as a pyidi method.

    from pyidi import VideoReader
    from phasemag.pyidi import PhaseBased

    video = VideoReader("beam.cih")
    pb = PhaseBased(video, roi_size=(11, 11))
    pb.set_points([[12, 320], [12, 400]])        # pyidi's (row, col) points, px
    d = pb.get_displacements(autosave=False)      # (points, frames, 2); [..., 0] along rows

Each point's displacement is the phase-based tracker's (the local phase of the complex
steerable pyramid's oriented bands, on the GPU) over a ``roi_size`` window centred on the point,
against ``reference_image``; it is what ``phasemag track --method phase --roi …`` gives for that
window. Displacements are in px, +rows down, +columns right, as pyidi's ``LucasKanade``.
"""

from __future__ import annotations

import numpy as np

try:
    from pyidi.methods import IDIMethod
except ImportError as e:  # pragma: no cover - pyidi is optional
    raise ImportError("phasemag.pyidi needs pyidi (pip install pyidi)") from e

from . import _phasemag


class PhaseBased(IDIMethod):
    """Phase-based displacement identification (phasemag) for pyidi's ``VideoReader``."""

    def configure(self, roi_size=(11, 11), reference_image=0, show_pbar=False):
        """
        :param roi_size: (h, w) of the window around each point, px (an int for a square);
            the window is clipped to the frame.
        :param reference_image: index of the frame the displacements are measured against.
        :param show_pbar: accepted for pyidi compatibility (phasemag shows no bar here).
        """
        if roi_size is not None:
            if np.isscalar(roi_size):
                roi_size = (int(roi_size), int(roi_size))
            roi_size = (int(roi_size[0]), int(roi_size[1]))
            if roi_size[0] < 3 or roi_size[1] < 3:
                raise ValueError(f"invalid roi_size: {roi_size}; give at least 3 px each way")
            self.roi_size = roi_size
        if reference_image is not None:
            self.reference_image = int(reference_image)
        if show_pbar is not None:
            self.show_pbar = show_pbar

    def _frames(self):
        """The video's frames as an array phasemag reads in place (pyidi keeps Photron and numpy
        recordings as (memory-mapped) arrays), else stacked frame by frame."""
        frames = getattr(self.video, "_frames", None)
        if isinstance(frames, np.ndarray) and frames.ndim == 3:
            arr = frames
        else:
            arr = np.stack([self.video.get_frame(i) for i in range(self.video.N)])
        if arr.dtype not in (np.uint8, np.uint16, np.float32):
            arr = arr.astype(np.float32) / float(np.iinfo(arr.dtype).max if arr.dtype.kind in "ui" else 1.0)
        return np.ascontiguousarray(arr)

    def _rois(self, height, width):
        h, w = self.roi_size
        rois = []
        for row, col in np.asarray(self.points, dtype=float):
            y0 = int(round(row)) - h // 2
            x0 = int(round(col)) - w // 2
            y0 = min(max(y0, 0), max(height - h, 0))
            x0 = min(max(x0, 0), max(width - w, 0))
            rois.append((x0, y0, min(w, width), min(h, height)))
        return rois

    def calculate_displacements(self):
        if not hasattr(self, "points"):
            raise ValueError("Points not set: call set_points() first")
        frames = self._frames()
        height, width = frames.shape[1], frames.shape[2]
        d = _phasemag.track_points(
            frames, self._rois(height, width), "phase", getattr(self, "reference_image", 0)
        )
        # (P, T, 2) of (dx, dy) → pyidi's (P, T, 2) with [..., 0] along rows.
        self.displacements = np.ascontiguousarray(d[:, :, ::-1])
        return self.displacements
