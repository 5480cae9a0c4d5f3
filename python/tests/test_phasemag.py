"""The Python package against the CLI on the same inputs, and its errors.

PHASEMAG_BIN names the CLI (make test sets it); ../shared/data holds the real recordings.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import phasemag

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("PHASEMAG_BIN", str(ROOT / "target" / "release" / "phasemag"))
DATA = ROOT.parent / "shared" / "data"


def cli(*args):
    r = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A small Table 1-like clip (64×48, 40 frames at 25 fps, 5 Hz) as 16-bit PNGs."""
    d = tmp_path_factory.mktemp("clip") / "in"
    cli("synth", d, "--width", 64, "--height", 48, "--box", 16, "--p2p", 1, "--frames", 40,
        "--fps", 25, "--freq", 5, "--noise", 0.01)
    return d


def frames_of(path):
    rec = phasemag.open(path)
    return np.stack(list(rec))


def test_info_and_bound():
    i = phasemag.info()
    assert i["adapter"] and i["max_storage_buffer_binding_size"] > 0
    b = phasemag.bound(wavelength=40, p2p=2)
    want = json.loads(cli("bound", "--wavelength", 40, "--p2p", 2, "--json").stdout)
    assert b == want


def test_open_real_photron_recording_reads_exactly():
    rec = phasemag.open(DATA / "data_showcase.cih")
    assert (len(rec), rec.fps, rec.shape, rec.bits) == (75, 150.0, (40, 640), 8)
    raw = np.fromfile(DATA / "data_showcase.mraw", dtype=np.uint8).reshape(75, 40, 640)
    for k in (0, 37, 74, -1):
        np.testing.assert_array_equal(rec[k], raw[k].astype(np.float32) / 255)
    assert rec.info["camera"].startswith("FASTCAM")
    with pytest.raises(IndexError):
        rec[75]


@pytest.mark.parametrize("temporal", ["ideal", "butterworth"])
def test_magnify_equals_the_cli(clip, tmp_path, temporal):
    out = tmp_path / "cli"
    cli("magnify", clip, "-o", out, "--alpha", 8, "--band", "4,6", "--temporal", temporal,
        "--pyramid", "octave")
    want = frames_of(out)
    got = phasemag.magnify(frames_of(clip), alpha=8, band=(4, 6), fps=25, temporal=temporal,
                           pyramid="octave")
    assert got.dtype == np.float32 and got.shape == want.shape == (40, 48, 64)
    assert np.abs(got - want).max() <= 1e-5
    # A recording gives its own frame rate; uint16 input is the same clip.
    got2 = phasemag.magnify(phasemag.open(clip), alpha=8, band=(4, 6), temporal=temporal,
                            pyramid="octave")
    np.testing.assert_array_equal(got, got2)
    u16 = np.round(frames_of(clip) * 65535).astype(np.uint16)
    got3 = phasemag.magnify(u16, alpha=8, band=(4, 6), fps=25, temporal=temporal, pyramid="octave")
    assert np.abs(got3 - got).max() <= 1e-6


def test_crops_equal_the_cli(clip, tmp_path):
    # 64×48 is below the plan's size for one-sided crops: the default is symmetric, and
    # "one-sided" forces them, as the CLI's --crops does.
    frames = frames_of(clip)
    args = dict(alpha=8, band=(4, 6), fps=25, temporal="butterworth", pyramid="octave")
    default = phasemag.magnify(frames, **args)
    symmetric = phasemag.magnify(frames, crops="symmetric", **args)
    np.testing.assert_array_equal(default, symmetric)
    out = tmp_path / "cli"
    cli("magnify", clip, "-o", out, "--alpha", 8, "--band", "4,6", "--temporal", "butterworth",
        "--pyramid", "octave", "--crops", "one-sided")
    one_sided = phasemag.magnify(frames, crops="one-sided", **args)
    assert np.abs(one_sided - frames_of(out)).max() <= 1e-5
    # The method change (what the amplification spreads beyond a band's own support aliases
    # differently on a tight crop): small, but not nothing.
    diff = np.abs(one_sided - symmetric).max()
    assert 0 < diff < 0.02, diff
    with pytest.raises(ValueError, match="crops"):
        phasemag.magnify(frames, crops="tight", **args)
    with pytest.raises(ValueError, match="Eulerian method's"):
        phasemag.magnify(frames, crops="symmetric", magnification="lagrangian", **args)
    # The other Eulerian arguments too, named in one line (the CLI does the same).
    lag = dict(alpha=8, band=(4, 6), fps=25, magnification="lagrangian")
    with pytest.raises(ValueError, match=r"^invalid magnification: sigma=, attenuate= are"):
        phasemag.magnify(frames, sigma=2.0, attenuate=True, **lag)
    with pytest.raises(ValueError, match=r"^invalid magnification: pyramid= is"):
        phasemag.magnify(frames, pyramid="octave", **lag)


def test_lagrangian_magnify_equals_the_cli(clip, tmp_path):
    out = tmp_path / "cli"
    cli("magnify", clip, "-o", out, "--alpha", 8, "--band", "4,6", "--magnification",
        "lagrangian", "--field-step", 2)
    want = frames_of(out)
    got = phasemag.magnify(frames_of(clip), alpha=8, band=(4, 6), fps=25,
                           magnification="lagrangian", field_step=2)
    assert got.shape == want.shape == (40, 48, 64)
    assert np.abs(got - want).max() <= 1e-5
    with pytest.raises(ValueError, match="magnification"):
        phasemag.magnify(frames_of(clip), alpha=8, band=(4, 6), fps=25, magnification="x")


def test_magnifier_streams_what_magnify_computes(clip):
    frames = frames_of(clip)
    whole = phasemag.magnify(frames, alpha=8, band=(4, 6), fps=25, temporal="butterworth")
    m = phasemag.Magnifier(alpha=8, band=(4, 6), fps=25)
    out = []
    ready_counts = []
    for f in frames:
        r = m.push(f)
        ready_counts.append(len(r))
        out.extend(r)
    out.extend(m.flush())
    assert 0 in ready_counts  # frames are in flight
    assert np.abs(np.stack(out) - whole).max() <= 1e-6
    with pytest.raises(ValueError, match="ideal filter needs the whole clip"):
        phasemag.Magnifier(alpha=8, band=(4, 6), fps=25, temporal="ideal")


def test_colour_frames(clip):
    grey = frames_of(clip)
    rgb = np.ascontiguousarray(np.stack([grey, grey * 0.5, grey * 0.25], axis=-1))
    out = phasemag.magnify(rgb, alpha=5, band=(4, 6), fps=25)
    assert out.shape == rgb.shape


@pytest.mark.parametrize("method", ["phase", "klt", "centroid"])
def test_track_equals_the_cli(clip, tmp_path, method):
    csv = tmp_path / "t.csv"
    cli("track", clip, "--method", method, "--roi", "8,8,48,32", "-o", csv)
    want = np.genfromtxt(csv, delimiter=",", names=True)
    got = phasemag.track(frames_of(clip), method=method, roi=(8, 8, 48, 32))
    assert got.shape == (40, 2)
    assert np.abs(got[:, 0] - want["dx_px"]).max() <= 1e-6
    assert np.abs(got[:, 1] - want["dy_px"]).max() <= 1e-6


def test_denoise_equals_the_cli(clip, tmp_path):
    out = tmp_path / "d"
    cli("denoise", clip, "-o", out, "--method", "wiener", "--window", "5,5")
    want = frames_of(out)
    got = np.clip(phasemag.denoise(frames_of(clip), method="wiener", window=(5, 5)), 0, 1)
    assert np.abs(got - want).max() <= 1e-5


def test_sweep_returns_its_tables(tmp_path):
    r = phasemag.sweep(tmp_path / "rep", scale=0.2, frames=25, alphas="0,3", denoise="none",
                       trackers="centroid,phase", pyramid="octave",
                       magnifications="eulerian,lagrangian")
    assert Path(r["report"], "report.md").is_file()
    assert Path(r["report"], "lagrangian", "report.html").is_file()
    # The crops are the Eulerian magnifier's; the Lagrangian field has its own pyramid.
    eulerian = Path(r["report"], "eulerian", "report.md").read_text()
    lagrangian = Path(r["report"], "lagrangian", "report.md").read_text()
    assert "Band crops: symmetric about DC" in eulerian and "Band crops" not in lagrangian
    assert sorted(r["sweep"]["alpha"]) == [0, 0, 0, 0, 3, 3, 3, 3]
    assert set(r["sweep"]["magnification"]) == {"eulerian", "lagrangian"}
    assert set(r["fits"]["role"]) == {"independent", "consistency check"}
    # The Lagrangian report says where its displacement field holds more than one motion.
    report = Path(r["report"], "report.md").read_text()
    assert "- Lagrangian: the displacement field over the ROI has a median motion spread" in report
    # Every Markdown table is a table in the page (issue 38.4): as many <table>s as delimiter
    # rows, and no paragraph of table text.
    page = Path(r["report"], "report.html").read_text()
    assert page.count("<table>") == sum(l.startswith("|---") for l in report.splitlines())
    assert "<p>|" not in page.replace("<p>\n", "<p>")
    # The methods' fidelity figure, embedded.
    assert 'src="fidelity_methods.png"' not in page and 'src="data:image/png;base64,' in page
    spread = json.loads(Path(r["report"], "lagrangian", "summary.json").read_text())["field_spread"]
    # Over the whole clip, and the flat square's nodes each see one motion.
    assert spread["frames"] == 25 and spread["nodes"] > 0 and spread["over"] == 0
    assert 0 < spread["median_px"] < spread["limit_px"]
    assert json.loads(Path(r["report"], "eulerian", "summary.json").read_text())["field_spread"] is None


def test_errors_are_python_exceptions(clip):
    f = frames_of(clip)
    with pytest.raises(ValueError, match="invalid frames"):
        phasemag.magnify(f.astype(np.int64), alpha=2, band=(4, 6), fps=25)
    with pytest.raises(ValueError, match="invalid frames"):
        phasemag.magnify(f[0], alpha=2, band=(4, 6), fps=25)
    with pytest.raises(ValueError, match="band"):
        phasemag.magnify(f, alpha=2, band=(4, 20), fps=25)
    with pytest.raises(ValueError, match="fps"):
        phasemag.magnify(f, alpha=2, band=(4, 6))
    with pytest.raises(OSError, match="no-such"):
        phasemag.open("/no-such/recording.cih")
    with pytest.raises(ValueError, match="temporal"):
        phasemag.magnify(f, alpha=2, band=(4, 6), fps=25, temporal="median")
    # A recording stays usable after a call on it failed.
    rec = phasemag.open(clip)
    with pytest.raises(ValueError, match="band"):
        phasemag.magnify(rec, alpha=2, band=(4, 20))
    assert rec[3].shape == (48, 64)


def test_memmap_streams_through_the_magnifier(tmp_path):
    """A memory-mapped 2,000-frame clip read through Magnifier: anonymous memory stays flat
    (RssAnon at the last frame within 1.15× of frame 500)."""
    n, h, w = 2000, 48, 48
    mm = np.lib.format.open_memmap(tmp_path / "clip.npy", mode="w+", dtype=np.uint8, shape=(n, h, w))
    yy, xx = np.mgrid[0:h, 0:w]
    for t in range(n):
        mm[t] = np.where((np.abs(xx - 24 - np.sin(t / 5)) < 8) & (np.abs(yy - 24) < 8), 40, 200)
    mm.flush()
    clip = np.load(tmp_path / "clip.npy", mmap_mode="r")

    def rss_anon():
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("RssAnon:"):
                return int(line.split()[1])
        return 0

    m = phasemag.Magnifier(alpha=5, band=(4, 6), fps=50)
    at = {}
    for t in range(n):
        m.push(clip[t])
        if t in (500, n - 1):
            at[t] = rss_anon()
    m.flush()
    assert at[n - 1] <= 1.15 * at[500], at


# A child started with SIGINT ignored (a job put in the background by a non-interactive
# shell, `nohup … &`) gets no KeyboardInterrupt from Python at all: the children below install
# Python's default handler first, so these tests look at phasemag's handling, not at how the
# test run was started.
RESTORE_SIGINT = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)\n"


def run_until_sigint(code, timeout):
    """Start `code`, wait for its 'started' line, sleep 4 s, send SIGINT; (returncode, stdout,
    seconds from the signal to the exit). The child is killed if it outlives `timeout`."""
    p = subprocess.Popen([sys.executable, "-c", RESTORE_SIGINT + code], stdout=subprocess.PIPE,
                         text=True)
    try:
        assert p.stdout.readline().strip() == "started"
        time.sleep(4.0)  # past the set-up (pipeline creation is not interruptible)
        sent = time.monotonic()
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=timeout)
        return p.returncode, out, time.monotonic() - sent
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_sigint_during_magnify_raises_keyboard_interrupt(tmp_path):
    code = (
        "import numpy as np, phasemag, sys\n"
        "f = np.random.default_rng(0).random((1000, 128, 128), dtype=np.float32)\n"
        # The software driver compiles a kernel at its first dispatch, which no signal
        # interrupts: a short run first, so a cold shader cache is warm before the long one.
        "phasemag.magnify(f[:20], alpha=5, band=(4, 6), fps=25, temporal='butterworth')\n"
        "print('started', flush=True)\n"
        # Over and over, so that a fast adapter cannot finish before the signal comes (one
        # run takes longer than the sleep below on the software driver).
        "try:\n"
        "    while True:\n"
        "        phasemag.magnify(f, alpha=5, band=(4, 6), fps=25, temporal='butterworth')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True); sys.exit(3)\n"
    )
    rc, out, waited = run_until_sigint(code, timeout=30)
    assert rc == 3 and "interrupted" in out, (rc, out)
    assert waited <= 2.0, waited


def test_sigint_during_sweep_raises_keyboard_interrupt(tmp_path):
    code = (
        "import phasemag, sys\n"
        "print('started', flush=True)\n"
        "try:\n"
        f"    phasemag.sweep({str(tmp_path / 'rep')!r}, scale=0.3, frames=50, alphas='0:12:1', denoise='none,wiener')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True); sys.exit(3)\n"
        "print('finished', flush=True)\n"
    )
    rc, out, waited = run_until_sigint(code, timeout=120)
    assert rc == 3 and "interrupted" in out, (rc, out)
    # The study checks between frames; a signal during its set-up (the magnifier's kernels
    # compile for seconds on the software driver) waits for the set-up to end.
    print(f"sweep interrupted {waited:.2f} s after SIGINT")
    assert waited <= 15.0, waited
    assert not (tmp_path / "rep" / "report.md").exists()
