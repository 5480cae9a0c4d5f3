//! One-sided band crops, measured with the CPU f64 reference before any engine adopts them
//! (the GPU-first issue's third lever). Today every band's crop is symmetric about DC; its
//! filter is one-sided, so about half of each crop holds zero gains. A one-sided crop is the
//! bounding box of the filter's own support (grown to a 7-smooth size): the band comes out
//! demodulated by the box's centre frequency, a fixed spatial carrier that the temporal phase
//! difference and the amplification do not see. What it changes is the band's sampling: the
//! symmetric crop samples the band twice as densely across its orientation as its support
//! needs, the one-sided crop at its support's width, so whatever the amplification
//! `c · exp(iαΔφ)` spreads beyond the support aliases back into it instead of falling on zero
//! gains. These tests measure both effects on the Table 1 square.

use phasemag::fft::next_fast_len;
use phasemag::frame::Frame;
use phasemag::magnify::MagnifyParams;
use phasemag::pyramid::{Crop, Depth, FilterBank, PyramidSpec};
use phasemag::track::{make_tracker, TrackerKind, TrackerOptions};
use phasemag::video::synth::{render_frame, SynthParams};

use crate::common::cpu_ref::{magnify_clip, rel_l2, Params};

/// The bank with every band's crop shrunk to the bounding box of its non-zero gains, grown to
/// the next 7-smooth size about it and kept inside the spectrum (no band's support wraps: each
/// is a half-plane wedge of the centred grid).
fn one_sided(bank: &FilterBank) -> FilterBank {
    let mut out = bank.clone();
    for band in &mut out.bands {
        let c = band.crop;
        let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
        for i in 0..c.height {
            for j in 0..c.width {
                if band.filter[i * c.width + j] != 0.0 {
                    r0 = r0.min(c.row0 + i);
                    r1 = r1.max(c.row0 + i);
                    c0 = c0.min(c.col0 + j);
                    c1 = c1.max(c.col0 + j);
                }
            }
        }
        let place = |lo: usize, hi: usize, n: usize| -> (usize, usize) {
            let m = next_fast_len(hi - lo + 1).min(n);
            let start = lo.saturating_sub((m - (hi - lo + 1)) / 2).min(n - m);
            (start, m)
        };
        let (row0, height) = place(r0, r1, bank.height);
        let (col0, width) = place(c0, c1, bank.width);
        let crop = Crop {
            row0,
            col0,
            height,
            width,
        };
        let mut filter = vec![0.0; crop.len()];
        for i in 0..height {
            for j in 0..width {
                let (r, col) = (row0 + i, col0 + j);
                if r >= c.row0 && r < c.row0 + c.height && col >= c.col0 && col < c.col0 + c.width {
                    filter[i * width + j] = band.filter[(r - c.row0) * c.width + col - c.col0];
                }
            }
        }
        // The box holds every non-zero gain.
        let kept: f64 = filter.iter().map(|g| g * g).sum();
        let all: f64 = band.filter.iter().map(|g| g * g).sum();
        assert_eq!(kept, all, "band {} {}", band.level, band.orientation);
        band.crop = crop;
        band.filter = filter;
    }
    out
}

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
/// f64 reference with the CLI's default bank (half-octave, K = 8, depth auto) and with
/// its one-sided crops, α = 0 to 12 (beyond it KLT loses the square at this size). Prints
/// coefficient counts, KLT's measured / expected peak to peak for both, and their outputs'
/// difference.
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
    let one = one_sided(&sym);
    let (ns, no) = (sym.band_coefficients(), one.band_coefficients());
    eprintln!(
        "band coefficients: symmetric {ns}, one-sided {no} ({:.3})",
        no as f64 / ns as f64
    );
    for l in 0..sym.levels {
        let count = |b: &FilterBank| -> usize {
            b.bands
                .iter()
                .filter(|x| x.level == l)
                .map(|x| x.crop.len())
                .sum()
        };
        eprintln!(
            "  level {l}: {} → {} ({:.3})",
            count(&sym),
            count(&one),
            count(&one) as f64 / count(&sym) as f64
        );
    }
    let truth = sp.p2p;
    for alpha in [0.0, 4.0, 8.0, 12.0] {
        let p = Params::ideal(sp.fps, 4.0, 6.0, alpha);
        let a = magnify_clip(&frames, h, w, &sym, &p);
        let b = magnify_clip(&frames, h, w, &one, &p);
        let reach = (1.0 + alpha) * truth / 2.0;
        let ra = klt_p2p(&a, &sp, reach) / ((1.0 + alpha) * truth);
        let rb = klt_p2p(&b, &sp, reach) / ((1.0 + alpha) * truth);
        let diff = a
            .iter()
            .zip(&b)
            .map(|(x, y)| rel_l2(y, x))
            .fold(0.0, f64::max);
        eprintln!(
            "α = {alpha:>4}: measured/expected symmetric {ra:.4}, one-sided {rb:.4}; \
             worst-frame rel L2 between them {diff:.2e}"
        );
        // The bound on Table 1's ψ, here per α.
        assert!((ra - rb).abs() < 0.005, "α = {alpha}: {ra} against {rb}");
        if alpha == 0.0 {
            // Without amplification the method is linear: the crops hold the same gains, so
            // the two agree to rounding.
            assert!(diff < 1e-12, "α = 0: {diff}");
        }
    }
}
