//! Phase-based tracking (GPU pyramid) on the exactly rendered synthetic square: sub-pixel
//! peak-to-peak within 0.02 px of the truth and RMS error of the history ≤ 0.02 px.

use phasemag::fft::FftEngine;
use phasemag::track::phase::{PhaseOptions, PhaseTracker};
use phasemag::track::{Roi, Tracker};
use phasemag::video::synth::{render_frame, truth, Direction, SynthParams};

fn check(direction: Direction, texture: bool) {
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let fft = FftEngine::new(g);
    let p = SynthParams {
        width: 250,
        height: 126,
        box_size: 55.0,
        p2p: 1.45,
        frames: 25,
        direction,
        texture,
        ..SynthParams::default()
    };
    let frames: Vec<_> = (0..p.frames).map(|t| render_frame(&p, p.time(t))).collect();
    let roi = Roi::new(70, 20, 110, 86);
    let mut tr = PhaseTracker::new(
        g,
        &fft,
        &frames[0],
        PhaseOptions {
            roi: Some(roi),
            ..Default::default()
        },
    )
    .unwrap();
    let tru = truth(&p);
    let (mut sq, mut got, mut want) = (0.0, Vec::new(), Vec::new());
    for (t, f) in frames.iter().enumerate() {
        let d = tr.track(f).unwrap();
        let (m, w) = match direction {
            Direction::Y => (d.dy, tru[t].3),
            _ => (d.dx, tru[t].2),
        };
        sq += (m - w).powi(2);
        got.push(m);
        want.push(w);
    }
    let rms = (sq / p.frames as f64).sqrt();
    let p2p = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    let e = (p2p(&got) - p2p(&want)).abs();
    eprintln!(
        "phase tracker {direction:?} texture={texture}: p2p error {e:.4} px, RMS {rms:.4} px"
    );
    assert!(e <= 0.02 && rms <= 0.02, "p2p error {e}, RMS {rms}");
}

#[test]
fn phase_tracker_horizontal() {
    check(Direction::X, false);
}

#[test]
fn phase_tracker_vertical() {
    check(Direction::Y, false);
}

#[test]
fn phase_tracker_textured() {
    check(Direction::X, true);
}

/// The real beam recording (sub-pixel vertical motion): KLT and phase-based histories of a ROI
/// on the beam's edges agree (TRAC ≥ 0.95).
#[test]
fn real_beam_klt_and_phase_agree() {
    use phasemag::track::klt::{KltOptions, KltTracker};
    use phasemag::video::{open, FrameSource, Limits};
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let path = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/data_showcase.cih"
    ));
    assert!(
        path.exists(),
        "test data missing: looked for {}",
        path.display()
    );
    let mut src = open(path, &Limits::default()).unwrap();
    let frames: Vec<_> = (0..src.info().frames)
        .map(|t| src.read_frame(t).unwrap())
        .collect();
    let roi = Roi::new(300, 4, 200, 24);
    let fft = FftEngine::new(g);
    let mut ph = PhaseTracker::new(
        g,
        &fft,
        &frames[0],
        PhaseOptions {
            roi: Some(roi),
            ..Default::default()
        },
    )
    .unwrap();
    let mut klt = KltTracker::new(
        &frames[0],
        KltOptions {
            roi: Some(roi),
            ..KltOptions::default()
        },
    )
    .unwrap();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for f in &frames {
        a.push(ph.track(f).unwrap().dy);
        b.push(klt.track(f).unwrap().dy);
    }
    let trac = phasemag::metrics::trac(&a, &b).unwrap();
    let p2p = |v: &[f64]| phasemag::metrics::peak_to_peak(v).unwrap();
    eprintln!(
        "data_showcase: phase p2p {:.4} px, KLT p2p {:.4} px, TRAC {trac:.4}",
        p2p(&a),
        p2p(&b)
    );
    assert!(trac >= 0.95, "TRAC {trac}");
}

/// The tracker's GPU kernel against a CPU f64 twin of its sums: from the same coefficients
/// (read back), the local frequency (mean of the one-sided phase differences of both frames),
/// the weight |c_r||c| and the wrapped residual phase at an estimate, summed over the ROI of
/// each band image. Tolerance: 1e-4 of the largest sum's magnitude per group (f32 sums of up
/// to thousands of terms).
#[test]
fn phase_tracker_kernel_matches_cpu() {
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let fft = FftEngine::new(g);
    let p = SynthParams {
        width: 120,
        height: 64,
        box_size: 30.0,
        p2p: 1.0,
        frames: 4,
        texture: true,
        ..SynthParams::default()
    };
    let frames: Vec<_> = (0..p.frames).map(|t| render_frame(&p, p.time(t))).collect();
    let tr = PhaseTracker::new(
        g,
        &fft,
        &frames[0],
        PhaseOptions {
            roi: Some(Roi::new(30, 10, 60, 44)),
            ..Default::default()
        },
    )
    .unwrap();
    let arg = |a: [f64; 2], b: [f64; 2]| {
        // arg(a · conj(b))
        (a[1] * b[0] - a[0] * b[1]).atan2(a[0] * b[0] + a[1] * b[1])
    };
    let wrap = |x: f64| x - 2.0 * std::f64::consts::PI * (x / (2.0 * std::f64::consts::PI)).round();
    let d = (0.3, -0.2);
    let shapes = tr.group_shapes();
    for (k, (sums, cur, re)) in tr
        .normal_equations(&frames[2], d)
        .unwrap()
        .into_iter()
        .enumerate()
    {
        let s = &shapes[k];
        let ([r0, r1, c0, c1], (sx, sy)) = tr.group_roi(k);
        let (hb, wb) = (s.height, s.width);
        let c64 = |v: &[[f32; 2]], i: usize| [v[i][0] as f64, v[i][1] as f64];
        let mut want = [0.0f64; 5];
        for img in 0..s.count() {
            let base = img * hb * wb;
            for i in r0..r1 {
                for j in c0..c1 {
                    let at = |ii: usize, jj: usize| base + ii * wb + jj;
                    let (jp, jm) = (at(i, (j + 1) % wb), at(i, (j + wb - 1) % wb));
                    let (ip, im) = (at((i + 1) % hb, j), at((i + hb - 1) % hb, j));
                    let o = at(i, j);
                    let (cr, c) = (c64(&re, o), c64(&cur, o));
                    let gx = 0.25
                        * sx
                        * (arg(c64(&re, jp), cr)
                            + arg(cr, c64(&re, jm))
                            + arg(c64(&cur, jp), c)
                            + arg(c, c64(&cur, jm)));
                    let gy = 0.25
                        * sy
                        * (arg(c64(&re, ip), cr)
                            + arg(cr, c64(&re, im))
                            + arg(c64(&cur, ip), c)
                            + arg(c, c64(&cur, im)));
                    let w = ((cr[0] * cr[0] + cr[1] * cr[1]) * (c[0] * c[0] + c[1] * c[1])).sqrt();
                    let r = wrap(arg(c, cr) + gx * d.0 + gy * d.1);
                    want[0] += w * gx * gx;
                    want[1] += w * gx * gy;
                    want[2] += w * gy * gy;
                    want[3] += w * gx * r;
                    want[4] += w * gy * r;
                }
            }
        }
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-30);
        for q in 0..5 {
            let e = (sums[q] - want[q]).abs() / scale;
            assert!(
                e <= 1e-4,
                "group {k} sum {q}: GPU {} vs CPU {} ({e:.2e})",
                sums[q],
                want[q]
            );
        }
    }
}
