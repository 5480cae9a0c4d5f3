//! One-sided band crops ([`FilterBank::one_sided`], the engine's default on its largest
//! levels; the GPU-first issue's third lever), measured with the CPU f64 reference against
//! the reference method's symmetric crops. A band's filter is one-sided, so about half of a
//! crop symmetric about DC holds zero gains. A one-sided crop is the bounding box of the
//! supports of a group of bands (grown to a 7-smooth size): the bands come out demodulated by
//! the box's centre frequency, a fixed spatial carrier that the temporal phase difference and
//! the amplification do not see. What it changes is the band's sampling: whatever the
//! amplification `c · exp(iαΔφ)` spreads beyond the support aliases back into it instead of
//! falling on zero gains. This test measures that on the Table 1 square.

use phasemag::frame::Frame;
use phasemag::magnify::plan::one_sided_levels;
use phasemag::magnify::MagnifyParams;
use phasemag::pyramid::{Depth, FilterBank, PyramidSpec};
use phasemag::track::{make_tracker, TrackerKind, TrackerOptions};
use phasemag::video::synth::{render_frame, SynthParams};

use crate::common::cpu_ref::{magnify_clip, rel_l2, Params};

/// Peak-to-peak x motion (px) of the square in `frames`, by KLT over a ROI around its path
/// (the sweep's tracker; Eulerian magnification moves the square's edges, not its low-pass
/// mass, so a centroid would see mostly the unmagnified residual).
fn klt_p2p(frames: &[Vec<f64>], sp: &SynthParams, reach: f64) -> f64 {
    let (h, w) = (sp.height, sp.width);
    let opts = TrackerOptions {
        roi: Some(crate::common::square_path_roi(sp, reach)),
        ..Default::default()
    };
    let frame = |f: &Vec<f64>| Frame {
        width: w,
        height: h,
        channels: 1,
        data: f.iter().map(|&v| v as f32).collect(),
    };
    let mut tr = make_tracker(TrackerKind::Klt, &frame(&frames[0]), &opts, None).unwrap();
    let xs: Vec<f64> = frames
        .iter()
        .map(|f| tr.track(&frame(f)).unwrap().dx)
        .collect();
    p2p(&xs)
}

fn p2p(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
}

/// Table 1's square at 300×150 (110 px, 1.74 px peak to peak at 5 Hz, 50 frames at 125 fps:
/// two whole cycles, so the ideal 4-6 Hz band passes the motion whole), magnified by the CPU
/// f64 reference with the CLI's default bank (half-octave, K = 8, depth auto) on symmetric
/// crops, on the engine's one-sided crops (its largest levels) and with every level
/// one-sided, α = 0 to 12 (beyond it KLT loses the square at this size). Prints coefficient
/// counts, KLT's measured / expected peak to peak, and the outputs' difference from the
/// symmetric bank's.
#[test]
#[ignore = "≈ 30 s of CPU f64: make test-long"]
fn one_sided_crops_against_symmetric_on_the_square() {
    let sp = SynthParams {
        width: 300,
        height: 150,
        box_size: 110.0,
        p2p: 1.74,
        frames: 50,
        ..SynthParams::default()
    };
    let (h, w) = (sp.height, sp.width);
    let frames: Vec<Vec<f64>> = (0..sp.frames)
        .map(|t| {
            render_frame(&sp, sp.time(t))
                .data
                .iter()
                .map(|&v| v as f64)
                .collect()
        })
        .collect();
    // The CLI's default bank: half-octave, K = 8, depth auto (the library's default depth is
    // the reference rule; auto goes up to two octaves deeper, where crops are smallest).
    let spec = PyramidSpec {
        depth: Depth::Auto,
        ..MagnifyParams::new(0.0, (4.0, 6.0), sp.fps).pyramid
    };
    let sym = FilterBank::new(h, w, &spec).unwrap();
    // The engine's levels where one-sided crops are asked for (at this size its default keeps
    // them symmetric: the extra groups cost more than they save).
    let engine = sym.one_sided(one_sided_levels(&sym, 0));
    let one = sym.one_sided(sym.levels);
    let ns = sym.band_coefficients();
    for (name, b) in [("the engine's", &engine), ("every level", &one)] {
        let n = b.band_coefficients();
        eprintln!(
            "band coefficients: symmetric {ns}, one-sided ({name}) {n} ({:.3})",
            n as f64 / ns as f64
        );
    }
    for l in 0..sym.levels {
        let (s, o) = (sym.level_coefficients(l), one.level_coefficients(l));
        eprintln!("  level {l}: {s} → {o} ({:.3})", o as f64 / s as f64);
    }
    let truth = sp.p2p;
    for alpha in [0.0, 4.0, 8.0, 12.0] {
        let p = Params::ideal(sp.fps, 4.0, 6.0, alpha);
        let a = magnify_clip(&frames, h, w, &sym, &p);
        let reach = (1.0 + alpha) * truth / 2.0;
        let ra = klt_p2p(&a, &sp, reach) / ((1.0 + alpha) * truth);
        for (name, bank) in [("engine's", &engine), ("all levels", &one)] {
            let b = magnify_clip(&frames, h, w, bank, &p);
            let rb = klt_p2p(&b, &sp, reach) / ((1.0 + alpha) * truth);
            let diff = a
                .iter()
                .zip(&b)
                .map(|(x, y)| rel_l2(y, x))
                .fold(0.0, f64::max);
            eprintln!(
                "α = {alpha:>4}: measured/expected symmetric {ra:.4}, one-sided ({name}) \
                 {rb:.4}; worst-frame rel L2 between them {diff:.2e}"
            );
            // The bound on Table 1's ψ, here per α.
            assert!(
                (ra - rb).abs() < 0.005,
                "α = {alpha} {name}: {ra} against {rb}"
            );
            if alpha == 0.0 {
                // Without amplification the method is linear: the crops hold the same gains
                // (conjugate bands their mirror), so the two agree to rounding.
                assert!(diff < 1e-12, "α = 0 {name}: {diff}");
            }
        }
    }
}
