"""phasemag.pyidi.PhaseBased inside pyidi: pyidi's VideoReader on the real beam recording,
points along the beam's edges, against `phasemag track --method phase` on the same windows and
against pyidi's own LucasKanade."""

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

pyidi = pytest.importorskip("pyidi")
from phasemag.pyidi import PhaseBased  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("PHASEMAG_BIN", str(ROOT / "target" / "release" / "phasemag"))
CIH = ROOT.parent / "shared" / "data" / "data_showcase.cih"
ROI = (11, 11)
# (row, col): the two horizontal edges of the beam (bright above dark at row 18, dark above
# bright at row 26), along its length.
POINTS = np.array([[r, c] for r in (18, 26) for c in (320, 360, 400, 440, 480)])


@pytest.fixture(scope="module")
def phase_based():
    video = pyidi.VideoReader(str(CIH))
    pb = PhaseBased(video, roi_size=ROI)
    pb.set_points(POINTS)
    d = pb.get_displacements(autosave=False)
    return video, d


def test_displacements_have_pyidis_shape(phase_based):
    video, d = phase_based
    assert d.shape == (len(POINTS), video.N, 2)


def test_equals_the_cli_phase_tracker_on_each_window(phase_based, tmp_path):
    _, d = phase_based
    for k, (row, col) in enumerate(POINTS):
        x0, y0 = col - ROI[1] // 2, row - ROI[0] // 2
        csv = tmp_path / f"p{k}.csv"
        r = subprocess.run([BIN, "track", str(CIH), "--method", "phase", "--roi",
                            f"{x0},{y0},{ROI[1]},{ROI[0]}", "-o", str(csv)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        t = np.genfromtxt(csv, delimiter=",", names=True)
        rms = np.sqrt(np.mean((d[k, :, 0] - t["dy_px"]) ** 2 + (d[k, :, 1] - t["dx_px"]) ** 2))
        assert rms <= 0.01, (k, rms)


def test_agrees_with_pyidis_lucas_kanade(phase_based):
    video, d = phase_based
    lk = pyidi.methods.LucasKanade(video, roi_size=ROI)
    lk.set_points(POINTS)
    dl = lk.get_displacements(autosave=False, show_pbar=False, processes=1, verbose=0)
    # Motion across the beam (along rows), the direction both can see.
    rms = np.sqrt(np.mean((d[:, :, 0] - dl[:, :, 0]) ** 2))
    print(f"PhaseBased vs LucasKanade, rows: RMS {rms:.4f} px; p2p phase "
          f"{np.ptp(d[:, :, 0], axis=1).mean():.3f}, LK {np.ptp(dl[:, :, 0], axis=1).mean():.3f} px")
    assert rms <= 0.05, rms
