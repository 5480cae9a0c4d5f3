"""`phasemag modes` output read back by independent readers: the UFF files with pyuff (a
test-only oracle), displacements.npy with numpy, the Welch spectra recomputed with numpy."""

import csv
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

pyuff = pytest.importorskip("pyuff")

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("PHASEMAG_BIN", str(ROOT / "target" / "release" / "phasemag"))


def cli(*args):
    r = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def modes_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("modes")
    clip = d / "cantilever"
    cli("synth-cantilever", clip, "--frames", 400)
    out = d / "out"
    cli("modes", clip, "-o", out, "--fps", 100, "--no-gifs")
    return out


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def sets(path, kind):
    s = pyuff.UFF(str(path)).read_sets()
    s = s if isinstance(s, list) else [s]
    assert all(x["type"] == kind for x in s)
    return s


def test_geometry_and_time_responses(modes_dir):
    pts = [p for p in rows(modes_dir / "points.csv") if p["masked"] == "0"]
    disp = np.load(modes_dir / "displacements.npy")
    assert disp.dtype == np.float32 and disp.shape == (400, len(pts), 2)
    (g,) = sets(modes_dir / "geometry.uff", 2411)
    assert list(g["node_nums"]) == [int(p["point"]) + 1 for p in pts]
    assert np.allclose(g["x"], [float(p["x_px"]) for p in pts])
    assert np.allclose(g["y"], [float(p["y_px"]) for p in pts])
    ts = sets(modes_dir / "displacements.uff", 58)
    assert len(ts) == 2 * len(pts)
    for k, s in enumerate(ts):
        q, c = divmod(k, 2)
        assert s["rsp_node"] == int(pts[q]["point"]) + 1 and s["rsp_dir"] == c + 1
        assert s["func_type"] == 1 and s["binary"] == 1
        assert np.array_equal(s["data"].astype(np.float32), disp[:, q, c])
        assert np.allclose(s["x"], np.arange(400) / 100.0)


def test_spectra_are_welch_densities(modes_dir):
    disp = np.load(modes_dir / "displacements.npy").astype(np.float64)
    n, fs = 64, 100.0  # default segment of 400 frames: min(512, 2^floor(log2(100)))
    w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    starts = range(0, disp.shape[0] - n + 1, n // 2)
    sp = sets(modes_dir / "spectra.uff", 58)
    # One density per analysed component: `axes` in points.csv (x is left out where the
    # image fixes only y).
    pts = [p for p in rows(modes_dir / "points.csv") if p["masked"] == "0"]
    channels = [(q, "xy".index(a)) for q, p in enumerate(pts) for a in p["axes"]]
    assert len(sp) == len(channels) and 0 < len(channels) <= 2 * disp.shape[1]
    for k in (0, len(sp) // 2, len(sp) - 1):
        q, c = channels[k]
        assert sp[k]["rsp_node"] == int(pts[q]["point"]) + 1 and sp[k]["rsp_dir"] == c + 1
        x = disp[:, q, c]
        acc = np.zeros(n // 2 + 1)
        for s0 in starts:
            seg = x[s0:s0 + n]
            acc += np.abs(np.fft.rfft((seg - seg.mean()) * w)) ** 2
        scale = np.full(n // 2 + 1, 2.0)
        scale[0] = scale[-1] = 1.0
        psd = acc * scale / (fs * (w * w).sum() * len(starts))
        s = sp[k]
        assert s["func_type"] == 2
        assert np.allclose(s["x"], np.arange(n // 2 + 1) * fs / n)
        assert np.allclose(s["data"], psd, rtol=1e-6, atol=1e-12 * psd.max())


def test_mode_shapes_match_shapes_csv(modes_dir):
    modes = rows(modes_dir / "modes.csv")
    shapes = rows(modes_dir / "shapes.csv")
    assert modes, "the 400-frame cantilever shows at least its first mode"
    ms = sets(modes_dir / "modes.uff", 55)
    assert len(ms) == len(modes)
    for m, s in zip(modes, ms):
        f = float(m["frequency_hz"])
        z = float(m["damping_ratio"] or m["damping_half_power"] or 0)
        w = 2 * np.pi * f
        assert np.isclose(s["eig"].imag, w * np.sqrt(1 - z * z), rtol=1e-4)
        assert np.isclose(s["eig"].real, -z * w, rtol=1e-4, atol=1e-4)
        mine = [r for r in shapes if r["mode"] == m["mode"]]
        assert list(s["node_nums"]) == [int(r["point"]) + 1 for r in mine]
        dx = np.array([float(r["dx_re"]) + 1j * float(r["dx_im"]) for r in mine])
        dy = np.array([float(r["dy_re"]) + 1j * float(r["dy_im"]) for r in mine])
        assert np.allclose(s["r1"], dx, atol=1e-5) and np.allclose(s["r2"], dy, atol=1e-5)


def test_python_modes_equals_the_cli(modes_dir, tmp_path):
    """phasemag.modes on the same clip gives the CLI's modes, shapes and displacements."""
    phasemag = pytest.importorskip("phasemag")
    clip = modes_dir.parent / "cantilever"
    r = phasemag.modes(clip, tmp_path / "py", fps=100, gifs=False, magnify_modes=True)
    cli_modes = rows(modes_dir / "modes.csv")
    assert len(r["modes"]["frequency_hz"]) == len(cli_modes) >= 1
    assert np.allclose(r["modes"]["frequency_hz"], [float(m["frequency_hz"]) for m in cli_modes])
    cli_disp = np.load(modes_dir / "displacements.npy")
    assert np.array_equal(np.asarray(r["displacements"]), cli_disp)
    assert r["summary"]["segment"] == 64 and r["summary"]["frames"] == 400
    # One magnified clip per mode, every frame, readable.
    mag = phasemag.open(tmp_path / "py" / "magnified_mode_1")
    assert len(mag) == 400 and tuple(mag.shape)[:2] == (96, 256)
    # A numpy array in (the first 128 frames as float32, fps given): the same field.
    rec = phasemag.open(clip)
    stack = np.stack([rec[i] for i in range(128)]).astype(np.float32)
    a = phasemag.modes(stack, tmp_path / "arr", fps=100, segment=32, gifs=False)
    assert np.array_equal(np.asarray(a["displacements"]), cli_disp[:128])
    with pytest.raises(ValueError, match="Nyquist"):
        phasemag.modes(stack, tmp_path / "bad", fps=100, band=(60.0, 70.0))
    assert not (tmp_path / "bad").exists()
