//! Lagrangian magnification: the fill (pure), the render kernel against its f64 twin, the
//! field against the synthetic's truth, and the magnified motion measured by independent
//! trackers (KLT, intensity-weighted centroid) against (1 + α) times the in-band motion.

use phasemag::fft::FftEngine;
use phasemag::frame::Frame;
use phasemag::lagrangian::{warp_reference, FieldSpec, Fill, Grid, LagrangianMagnifier, Warp};
use phasemag::magnify::{Magnification, MagnifyParams, Temporal};
use phasemag::track::{make_tracker, Roi, TrackerKind, TrackerOptions};
use phasemag::video::synth::{SynthParams, SynthSource};
use phasemag::video::FrameSource;

use crate::common::{gpu, Rng};

#[test]
fn fill_keeps_confident_nodes_and_fills_holes_from_them() {
    let (w, h) = (37, 23);
    let mut rng = Rng::new(3);
    // Confidence at a few scattered nodes only; a constant field must come back constant.
    let conf: Vec<[f64; 2]> = (0..w * h)
        .map(|_| {
            if rng.next() > 0.4 {
                [1.0 + rng.next(), 0.0]
            } else {
                [0.0; 2]
            }
        })
        .collect();
    let fill = Fill::new(w, h, &conf);
    assert!(fill.levels() >= 6, "{} levels", fill.levels());
    let vals = vec![[1.5, -7.0]; w * h];
    let out = fill.apply(&vals);
    for v in &out {
        assert!((v[0] - 1.5).abs() < 1e-12, "{v:?}");
        // No confidence at all in y: filled with 0.
        assert_eq!(v[1], 0.0);
    }
    // A varying field: nodes at or above τ (half the median confidence) keep their value
    // exactly; the others lie within the range of the confident ones.
    let mut conf2 = vec![[0.0; 2]; w * h];
    let mut vals2 = vec![[0.0; 2]; w * h];
    for i in 0..h {
        for j in 0..w {
            let k = i * w + j;
            if (i + 2 * j) % 7 == 0 {
                conf2[k] = [2.0, 2.0];
            }
            vals2[k] = [(j as f64 * 0.3).sin(), (i as f64 * 0.2).cos()];
        }
    }
    let out = Fill::new(w, h, &conf2).apply(&vals2);
    for k in 0..w * h {
        for c in 0..2 {
            if conf2[k][c] > 0.0 {
                assert!((out[k][c] - vals2[k][c]).abs() < 1e-12);
            } else {
                assert!(out[k][c].abs() <= 1.0 + 1e-9, "{}", out[k][c]);
            }
        }
    }
}

#[test]
fn warp_kernel_matches_f64_reference() {
    let Some(g) = gpu() else { return };
    let (w, h, planes) = (61, 37, 3);
    let grid = Grid::new(w, h, 4).unwrap();
    let pts = grid.points();
    // A smooth field (|∇(u + α b)| < 1, so the inverse map converges) and a random image.
    let u: Vec<[f64; 2]> = pts
        .iter()
        .map(|&(x, y)| [1.2 * (x / 9.0).sin(), -0.7 * (y / 7.0).cos()])
        .collect();
    let b: Vec<[f64; 2]> = pts
        .iter()
        .map(|&(x, y)| [0.8 * (y / 11.0).cos(), 0.5 * (x / 13.0).sin()])
        .collect();
    let mut rng = Rng::new(11);
    let img: Vec<f64> = (0..w * h * planes).map(|_| rng.next() + 0.5).collect();
    let alphas = [0.0, 1.5, 3.0];
    let warp = Warp::new(g, w, h, planes, &grid, &alphas).unwrap();
    let packed: Vec<[f32; 4]> = u
        .iter()
        .zip(&b)
        .map(|(u, b)| [u[0] as f32, u[1] as f32, b[0] as f32, b[1] as f32])
        .collect();
    let img32: Vec<f32> = img.iter().map(|&v| v as f32).collect();
    let outs = warp.run(g, &img32, &packed).unwrap();
    for (a, out) in alphas.iter().zip(&outs) {
        let want = warp_reference(&img, w, h, planes, &grid, &u, &b, *a);
        let err = out
            .iter()
            .zip(&want)
            .map(|(x, y)| (*x as f64 - y).abs())
            .fold(0.0, f64::max);
        // f32 sampling positions (≈ 1e-5 px) times the image's slope (≤ 1.5 per px) plus f32
        // rounding of the 16-tap sum.
        assert!(err < 2e-4, "α {a}: max |GPU − f64| {err}");
        if *a == 0.0 {
            // α = 0 renders the frame itself.
            let id = out
                .iter()
                .zip(&img32)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            assert!(id < 1e-6, "α = 0 is not the identity: {id}");
        }
    }
    // Wrong sizes are refused, not read out of bounds.
    assert!(warp.run(g, &img32[1..], &packed).is_err());
}

/// A small Table 1-like clip: 300×150, a 110 px square, `p2p` px at 5 Hz, 125 fps, 50 frames.
fn clip(p2p: f64, texture: bool) -> SynthParams {
    SynthParams {
        width: 300,
        height: 150,
        box_size: 110.0,
        p2p,
        frames: 50,
        texture,
        background_texture: texture,
        ..SynthParams::default()
    }
}

struct Measured {
    /// Per α: (KLT p2p, weighted-centroid p2p), px along x.
    p2p: Vec<(f64, f64)>,
    /// RMS field error at the top-half-confidence nodes whose window sees one motion, px
    /// (confidence over the whole clip, [`LagrangianMagnifier::confidence`]).
    field_rms: f64,
    /// The share of those judged nodes inside the square that are in the top half.
    square_share: f64,
    /// The same RMS and share with the nodes ranked by the reference's information alone
    /// ([`LagrangianMagnifier::information`], the confidence before the fit residual).
    information_rms: f64,
    information_share: f64,
    /// Median motion spread ([`LagrangianMagnifier::spread`]), px: deep inside the square
    /// (over 32 px from its edge) and in the background within 48 px outside it.
    spread_inside: f64,
    spread_boundary: f64,
    /// [`LagrangianMagnifier::spread_summary`] over the whole frame and over the trackers' ROI.
    summary_frame: phasemag::lagrangian::SpreadSummary,
    summary_roi: phasemag::lagrangian::SpreadSummary,
    /// The same beyond the band's spatial reach of the motion boundary (the window and three
    /// wavelengths, `radius + 3 · 4 · 2^L` px), px; equal to `field_rms` on a flat background.
    far_rms: f64,
    /// RMS error of the filled field at masked nodes inside the square, px.
    filled_rms: f64,
    /// RMS error at every top-half-confidence node, the boundary's included, against its own
    /// pixel's motion, px; and the same with the nodes ranked by information alone.
    all_rms: f64,
    information_all_rms: f64,
}

fn run_lagrangian(sp: &SynthParams, alphas: &[f64], temporal: Temporal) -> Measured {
    let g = gpu().expect("gpu");
    let fft = FftEngine::new(g);
    let mut src = SynthSource::new(sp).unwrap();
    let mut mp = MagnifyParams::new(0.0, (4.0, 6.0), sp.fps);
    mp.alphas = alphas.to_vec();
    mp.temporal = temporal;
    let spec = FieldSpec::default();
    mp.magnification = Magnification::Lagrangian(spec);
    let reference = src.read_frame(0).unwrap();
    let mut lag = LagrangianMagnifier::new(g, &fft, &reference, &mp, sp.frames).unwrap();
    if lag.needs_analysis() {
        for t in 0..sp.frames {
            lag.analyse(t, &src.read_frame(t).unwrap()).unwrap();
        }
    }
    let half = sp.box_size / 2.0;
    let (cx, cy) = (sp.width as f64 / 2.0, sp.height as f64 / 2.0);
    let reach = (1.0 + alphas.iter().cloned().fold(0.0, f64::max)) * sp.p2p / 2.0;
    // Flat: around the square's path (the trackers see its edges). Textured: inside the
    // square at all times (KLT follows its texture, not the static background's).
    let roi = if sp.background_texture {
        Roi {
            x: (cx - half + reach + 4.0) as usize,
            y: (cy - half + 4.0) as usize,
            w: (sp.box_size - 2.0 * reach - 8.0) as usize,
            h: (sp.box_size - 8.0) as usize,
        }
    } else {
        crate::common::square_path_roi(sp, reach)
    };
    let opts = TrackerOptions {
        roi: Some(roi),
        ..Default::default()
    };
    let grid = lag.plan().grid;
    let conf = lag.information().to_vec();
    let radius = spec.radius_px;
    let mut trackers: Vec<Vec<Box<dyn phasemag::track::Tracker>>> = Vec::new();
    let mut hist = vec![(Vec::new(), Vec::new()); alphas.len()];
    let nodes = grid.points();
    // Per node: squared error summed over frames, and whether it is judged (one motion).
    let mut err = vec![0.0f64; nodes.len()];
    // Every node against the motion of its own pixel in the reference frame (the square's or
    // none), the boundary's nodes included.
    let mut err_all = vec![0.0f64; nodes.len()];
    let mut judged = vec![false; nodes.len()];
    let mut far = vec![false; nodes.len()];
    let (mut f2, mut m2) = (0.0f64, 0.0f64);
    for t in 0..sp.frames {
        let f = src.read_frame(t).unwrap();
        let outs = lag.push(t, &f).unwrap();
        if t == 0 {
            for o in &outs {
                trackers.push(
                    [TrackerKind::Klt, TrackerKind::CentroidWeighted]
                        .iter()
                        .map(|&k| make_tracker(k, o, &opts, None).unwrap())
                        .collect(),
                );
            }
        }
        for (a, o) in outs.iter().enumerate() {
            hist[a].0.push(trackers[a][0].track(o).unwrap().dx);
            hist[a].1.push(trackers[a][1].track(o).unwrap().dx);
        }
        let (d, _) = sp.displacement(sp.time(t), 1.0);
        let u = &lag.last_field().unwrap().u;
        for (k, &(x, y)) in nodes.iter().enumerate() {
            // Signed distance to the square's boundary at rest (> 0 inside).
            let inside = (half - (x - cx).abs()).min(half - (y - cy).abs());
            // Flat background: every node with structure sees the square's edges. Textured
            // background: a node sees one motion when its window and the band's reach (one
            // wavelength, 4·2^L px) lie on one side of the boundary.
            let reach = radius + lag.wavelength();
            let truth = if !sp.background_texture || inside > reach {
                Some(d)
            } else if inside < -reach {
                Some(0.0)
            } else {
                None
            };
            err_all[k] += (u[k][0] - if inside > 0.0 { d } else { 0.0 }).powi(2);
            if let Some(truth) = truth {
                err[k] += (u[k][0] - truth).powi(2);
                judged[k] = true;
                far[k] = !sp.background_texture || inside.abs() > radius + 3.0 * lag.wavelength();
            }
            if conf[k] == [0.0; 2] && inside > radius {
                f2 += (u[k][0] - d).powi(2);
                m2 += 1.0;
            }
        }
    }
    let frames = sp.frames as f64;
    // Confidence over the whole clip (every frame measured, in either temporal filter).
    let confidence: Vec<f64> = lag.confidence().iter().map(|c| c[0]).collect();
    let information: Vec<f64> = conf.iter().map(|c| c[0]).collect();
    let spread = lag.spread();
    // RMS error at the judged nodes in the top half of `score` (all of them, and those beyond
    // the band's reach), the share of the judged nodes inside the square that are there, and
    // the RMS error at every node in the top half (`err_all`).
    let top_half = |score: &[f64]| -> (f64, f64, f64, f64) {
        let mut s: Vec<f64> = score.iter().cloned().filter(|c| *c > 0.0).collect();
        s.sort_by(|a, b| a.total_cmp(b));
        let median = s[s.len() / 2];
        let (mut e2, mut n2, mut x2, mut nx) = (0.0, 0.0, 0.0, 0.0);
        let (mut sq, mut sq_top) = (0.0, 0.0);
        let (mut a2, mut na) = (0.0, 0.0);
        for (k, &(x, y)) in nodes.iter().enumerate() {
            if score[k] > 0.0 && score[k] >= median {
                a2 += err_all[k];
                na += frames;
            }
            if !judged[k] || score[k] <= 0.0 {
                continue;
            }
            let top = score[k] >= median;
            if (half - (x - cx).abs()).min(half - (y - cy).abs()) > 0.0 {
                sq += 1.0;
                sq_top += top as u8 as f64;
            }
            if top {
                e2 += err[k];
                n2 += frames;
                if far[k] {
                    x2 += err[k];
                    nx += frames;
                }
            }
        }
        (
            (e2 / f64::max(n2, 1.0)).sqrt(),
            (x2 / f64::max(nx, 1.0)).sqrt(),
            sq_top / f64::max(sq, 1.0),
            (a2 / f64::max(na, 1.0)).sqrt(),
        )
    };
    let (field_rms, far_rms, square_share, all_rms) = top_half(&confidence);
    let (information_rms, _, information_share, information_all_rms) = top_half(&information);
    // Median motion spread deep inside the square (one motion) and in the background within
    // 48 px outside its edge (beside the motion boundary).
    let median_spread = |keep: &dyn Fn(f64) -> bool| -> f64 {
        let mut v: Vec<f64> = nodes
            .iter()
            .enumerate()
            .filter(|(k, &(x, y))| {
                conf[*k][0] > 0.0 && keep((half - (x - cx).abs()).min(half - (y - cy).abs()))
            })
            .map(|(k, _)| spread[k])
            .collect();
        v.sort_by(|a, b| a.total_cmp(b));
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let spread_inside = median_spread(&|d| d > 32.0);
    let spread_boundary = median_spread(&|d| (-48.0..0.0).contains(&d));
    let p2p = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    Measured {
        p2p: hist.iter().map(|(k, c)| (p2p(k), p2p(c))).collect(),
        field_rms,
        far_rms,
        square_share,
        information_rms,
        information_share,
        spread_inside,
        spread_boundary,
        summary_frame: lag.spread_summary(None).expect("measured nodes"),
        summary_roi: lag.spread_summary(Some(roi)).expect("nodes in the ROI"),
        filled_rms: (f2 / m2.max(1.0)).sqrt(),
        all_rms,
        information_all_rms,
    }
}

/// The in-band peak-to-peak of the synthetic's truth (ideal band-pass, 4-6 Hz).
fn inband(sp: &SynthParams) -> f64 {
    let truth: Vec<f64> = phasemag::video::synth::truth(sp)
        .iter()
        .map(|r| r.2)
        .collect();
    let b = phasemag::temporal::ideal_bandpass(&truth, sp.fps, 4.0, 6.0).unwrap();
    b.iter().cloned().fold(f64::MIN, f64::max) - b.iter().cloned().fold(f64::MAX, f64::min)
}

#[test]
fn lagrangian_magnifies_a_rigid_square_faithfully() {
    if gpu().is_none() {
        return;
    }
    let sp = clip(1.74, false);
    let alphas = [0.0, 10.0, 30.0];
    let m = run_lagrangian(&sp, &alphas, Temporal::Ideal);
    let band = inband(&sp);
    eprintln!(
        "flat: field RMS {:.4} px at top-half confidence, {:.4} px by information alone, filled {:.4} px, p2p {:?}",
        m.field_rms, m.information_rms, m.filled_rms, m.p2p
    );
    // Measured 0.0134 px (0.017 when the current band was read at whole band pixels), and
    // 0.0135 px for the filled interior.
    assert!(m.field_rms < 0.02, "field RMS error {} px", m.field_rms);
    assert!(
        m.filled_rms < 0.03,
        "filled interior RMS error {} px",
        m.filled_rms
    );
    for (a, (klt, cw)) in alphas.iter().zip(&m.p2p) {
        let want = sp.p2p + a * band;
        // α = 30 is beyond the Eq. 19 bound for this square (λ' = 110 px, δ' = 1.74 px: α < 30.6,
        // so α_max < 30 with ε = 1).
        assert!(
            (klt / want - 1.0).abs() < 0.03,
            "α {a}: KLT {klt} vs {want}"
        );
        assert!(
            (cw / want - 1.0).abs() < 0.05,
            "α {a}: centroid {cw} vs {want}"
        );
    }
}

#[test]
fn lagrangian_on_textured_background_streams_with_butterworth() {
    if gpu().is_none() {
        return;
    }
    let sp = clip(1.74, true);
    let alphas = [0.0, 10.0];
    let ideal = run_lagrangian(&sp, &alphas, Temporal::Ideal);
    eprintln!(
        "textured: field RMS {:.4} px at top-half confidence ({:.0} % of the square's judged nodes there), {:.4} px ranked by information alone ({:.0} %), beyond the band's reach {:.4} px; every top-half node, the boundary's included, {:.4} px ({:.4} by information); motion spread inside {:.4} px, beside the boundary {:.4} px; p2p {:?}",
        ideal.field_rms,
        100.0 * ideal.square_share,
        ideal.information_rms,
        100.0 * ideal.information_share,
        ideal.far_rms,
        ideal.all_rms,
        ideal.information_all_rms,
        ideal.spread_inside,
        ideal.spread_boundary,
        ideal.p2p
    );
    // Every top-half node, those beside the boundary included, against its own pixel's
    // motion: 0.264 px (0.344 by information). The background nodes 3-15 px outside the edge
    // follow the edge's whole motion (error ≈ 0.61 px RMS, the motion's own), and at this
    // clip's 1.74 px their motion spread (0.06-0.08 px) discounts them too little to leave
    // the top half; at full size (5.8 px, spread ≈ 0.2 px) they leave it (0.0028 px there).
    // Measured 0.0030 px (83 % of the square's judged nodes in the top half). Ranked by the
    // reference's information alone 0.0238 px (31 %): background windows within about three
    // wavelengths of the square's strong edge follow a part of its motion (the band's filters
    // reach that far), and only their fit residual tells them from windows of one motion
    // (median spread 0.011 px deep in the square, 0.07 px beside its edge). Beyond the
    // band's reach 0.0025 px.
    assert!(
        ideal.field_rms < 0.02,
        "field RMS error {} px",
        ideal.field_rms
    );
    assert!(
        ideal.square_share > 0.5,
        "the moving square left the top half of confidence: {}",
        ideal.square_share
    );
    assert!(
        ideal.spread_boundary > 3.0 * ideal.spread_inside,
        "motion spread beside the boundary {} px vs inside {} px",
        ideal.spread_boundary,
        ideal.spread_inside
    );
    // The summary magnify and the sweep report: nodes beside the boundary spread over the
    // limit, none inside the square where the trackers look.
    let (fr, ro) = (ideal.summary_frame, ideal.summary_roi);
    eprintln!("spread summary: frame {fr:?}, ROI {ro:?}");
    assert!(fr.over > 0 && fr.over < fr.nodes / 2, "{fr:?}");
    assert!(ro.nodes > 0 && ro.over == 0, "{ro:?}");
    assert_eq!((fr.frames, ro.frames), (sp.frames, sp.frames));
    assert!(
        ideal.information_rms < 0.08,
        "field RMS error ranked by information {} px",
        ideal.information_rms
    );
    assert!(
        ideal.far_rms < 0.02,
        "field RMS error beyond the band's reach {} px",
        ideal.far_rms
    );
    let want = sp.p2p + 10.0 * inband(&sp);
    // Inside a textured object on a textured background only KLT applies (a centroid needs
    // the object segmented from its background).
    let klt = ideal.p2p[1].0;
    assert!((klt / want - 1.0).abs() < 0.03, "KLT {klt} vs {want}");
    // Butterworth streams (one pass): the expected motion is the truth plus α times the truth
    // through the same causal filter (its transient included).
    let bw = run_lagrangian(&sp, &alphas, Temporal::Butterworth { order: 2 });
    let truth: Vec<f64> = phasemag::video::synth::truth(&sp)
        .iter()
        .map(|r| r.2)
        .collect();
    let filt = phasemag::temporal::Butterworth::bandpass(2, sp.fps, 4.0, 6.0)
        .unwrap()
        .filter(&truth);
    let expected: Vec<f64> = truth.iter().zip(&filt).map(|(t, f)| t + 10.0 * f).collect();
    let want_bw = expected.iter().cloned().fold(f64::MIN, f64::max)
        - expected.iter().cloned().fold(f64::MAX, f64::min);
    let (klt_bw, _) = bw.p2p[1];
    assert!(
        (klt_bw / want_bw - 1.0).abs() < 0.03,
        "Butterworth KLT {klt_bw} vs {want_bw}"
    );
    // α = 0 leaves the motion as it is.
    assert!((bw.p2p[0].0 / sp.p2p - 1.0).abs() < 0.02, "{:?}", bw.p2p[0]);
    // Streaming, the confidence gathers the fit residual frame by frame; over the whole
    // stream it is the ideal run's (the field does not depend on the temporal filter).
    assert!(
        (bw.field_rms - ideal.field_rms).abs() < 1e-6,
        "Butterworth field RMS {} px vs ideal {} px",
        bw.field_rms,
        ideal.field_rms
    );
}

#[test]
fn lagrangian_refuses_bad_input_clearly() {
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    let mut mp = MagnifyParams::new(5.0, (4.0, 6.0), 125.0);
    mp.magnification = Magnification::Lagrangian(FieldSpec {
        step_px: 0,
        radius_px: 8.0,
    });
    let e = mp.validate().unwrap_err().to_string();
    assert!(e.contains("field-step"), "{e}");
    mp.magnification = Magnification::Lagrangian(FieldSpec::default());
    // A flat frame has no structure to measure.
    let flat = Frame::grey(64, 48, vec![0.5; 64 * 48]);
    let e = LagrangianMagnifier::new(g, &fft, &flat, &mp, 10)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("structure"), "{e}");
    // The ideal filter's history over the budget: a clear error naming the way out.
    mp.state_budget_bytes = 1000;
    let e = phasemag::lagrangian::LagrangianPlan::new(64, 48, 1, &mp, &FieldSpec::default(), 10)
        .unwrap_err()
        .to_string();
    assert!(e.contains("butterworth") && e.contains("field-step"), "{e}");
}

/// Non-rigid motion: the cantilever synthetic (three bending modes) magnified in mode 1's band.
/// The intensity-weighted centroid of two parts of the bar (near the tip and mid-span): the
/// in-band part of the tracked motion within 5 % of (1 + α) times the true in-band deflection
/// there, Lagrangian.
#[test]
fn lagrangian_magnifies_each_part_of_a_bending_bar() {
    use phasemag::video::cantilever::{Cantilever, CantileverParams};
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    let cp = CantileverParams {
        frames: 128,
        ..CantileverParams::default()
    };
    let mut src = Cantilever::new(cp.clone()).unwrap();
    let (x0, len) = src.span();
    let (h, frames) = (cp.height, cp.frames);
    let alpha = 4.0;
    let band = (13.5, 17.5);
    let frames_in: Vec<Frame> = (0..frames).map(|t| src.read_frame(t).unwrap()).collect();
    let parts = [("tip", 0.8, 0.95), ("mid-span", 0.4, 0.55)];
    let bp = |v: &[f64]| phasemag::temporal::ideal_bandpass(v, cp.fps, band.0, band.1).unwrap();
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    // Eulerian magnification of the same clip measured 0.70 at both parts (run once, not
    // here: it takes most of a minute on lavapipe).
    for method in [Magnification::Lagrangian(FieldSpec::default())] {
        let mut mp = MagnifyParams::new(alpha, band, cp.fps);
        mp.magnification = method;
        let mut out: Vec<Frame> = Vec::with_capacity(frames);
        phasemag::magnify::driver::magnify_clip(
            g,
            &fft,
            &mp,
            &phasemag::denoise::Denoise::None,
            frames,
            |t| Ok(frames_in[t].clone()),
            |_, _, f| {
                out.push(f);
                Ok(())
            },
        )
        .unwrap();
        for (name, a, b) in parts {
            let (xa, xb) = (x0 + a * len, x0 + b * len);
            // The bright bar and the dark background around it over those columns: the
            // intensity-weighted centroid follows the bar's mean deflection there.
            let roi = Roi {
                x: xa as usize,
                y: h / 2 - 28,
                w: (xb - xa) as usize,
                h: 56,
            };
            let opts = TrackerOptions {
                roi: Some(roi),
                ..Default::default()
            };
            let mut tracker =
                make_tracker(TrackerKind::CentroidWeighted, &out[0], &opts, None).unwrap();
            let measured: Vec<f64> = out.iter().map(|f| tracker.track(f).unwrap().dy).collect();
            let truth: Vec<f64> = (0..frames)
                .map(|k| {
                    (roi.x..roi.x + roi.w)
                        .map(|j| src.deflection(j as f64 + 0.5, k))
                        .sum::<f64>()
                        / roi.w as f64
                })
                .collect();
            let ratio = rms(&bp(&measured)) / ((1.0 + alpha) * rms(&bp(&truth)));
            eprintln!(
                "{} {name}: in-band measured / (1+α)·true = {ratio:.4}",
                method.name()
            );
            assert!((ratio - 1.0).abs() < 0.05, "{name}: {ratio}");
        }
    }
}

/// A Butterworth shard (frames 110..120 after a 90-frame warm-up) streams from its warm-up
/// start and gives the whole run's frames once the filter has settled.
#[test]
fn lagrangian_butterworth_shard_matches_the_whole_run() {
    use phasemag::magnify::driver::{magnify_frames, MagnifyJob};
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    let sp = SynthParams {
        frames: 120,
        ..clip(1.74, false)
    };
    let mut src = SynthSource::new(&sp).unwrap();
    let frames: Vec<Frame> = (0..sp.frames).map(|t| src.read_frame(t).unwrap()).collect();
    let mut mp = MagnifyParams::new(10.0, (4.0, 6.0), sp.fps);
    mp.temporal = Temporal::Butterworth { order: 2 };
    mp.magnification = Magnification::Lagrangian(FieldSpec::default());
    let run = |job: &MagnifyJob| {
        let mut out = std::collections::BTreeMap::new();
        magnify_frames(
            g,
            &fft,
            job,
            sp.frames,
            |t| Ok(frames[t].clone()),
            |t, _, f| {
                out.insert(t, f);
                Ok(())
            },
            &phasemag::observe::Quiet,
        )
        .unwrap();
        out
    };
    let whole = run(&MagnifyJob::new(mp.clone()));
    let shard = run(&MagnifyJob {
        range: Some(110..120),
        warmup: 90,
        ..MagnifyJob::new(mp)
    });
    assert_eq!(
        shard.keys().copied().collect::<Vec<_>>(),
        (110..120).collect::<Vec<_>>()
    );
    for (t, f) in &shard {
        let diff = f
            .data
            .iter()
            .zip(&whole[t].data)
            .map(|(a, b)| (a - b).abs() as f64)
            .sum::<f64>()
            / f.data.len() as f64;
        // Measured at most 6.8e-4 (the filter state still settling).
        assert!(diff < 2e-3, "frame {t}: mean |shard − whole| {diff}");
    }
}

/// The field against the truth on the full-size textured Table 1 clip (1000×500, 220 px square
/// on a textured background, 5.8 px at 5 Hz, 125 frames), where the motion spans band pixels at
/// the measurement level and the warped windows matter; at the top-half-confidence nodes whose
/// window and one wavelength see one motion, as in the small test. Measured 0.0008 px, with
/// 56 % of the square's judged nodes in the top half. Ranked by the reference's information
/// alone 0.040 px (75 %): the error sits at the motion boundary, background nodes 32-40 px
/// outside the square follow 0.25 px RMS of its motion, 40-48 px 0.062, 48-56 px 0.033,
/// 56-64 px 0.013 (the band's filters reach about three wavelengths, 48 px at level 2, beyond
/// the window's 16); inside the square 0.004 px at every distance. Those windows hold two
/// motions, and their fit residual says so: median motion spread 0.013 px deep in the square,
/// 0.22 px 0-32 px outside it, 0.05 px at 32-48 px, which the confidence discounts. Beyond
/// the window and three wavelengths of the boundary the RMS is 0.0025 px by information.
/// ≈ 2.5 minutes on lavapipe: `make test-long`.
#[test]
#[ignore = "the full-size clip takes ≈ 2 minutes on lavapipe: make test-long"]
fn lagrangian_field_on_the_full_size_textured_clip() {
    if gpu().is_none() {
        return;
    }
    let sp = SynthParams {
        texture: true,
        background_texture: true,
        ..SynthParams::default()
    };
    let m = run_lagrangian(&sp, &[0.0], Temporal::Ideal);
    eprintln!(
        "full-size textured: field RMS {:.4} px at top-half confidence ({:.0} % of the square's judged nodes), {:.4} px by information alone ({:.0} %), beyond the band's reach {:.4} px; every top-half node, the boundary's included, {:.4} px ({:.4} by information); motion spread inside {:.4} px, beside the boundary {:.4} px",
        m.field_rms,
        100.0 * m.square_share,
        m.information_rms,
        100.0 * m.information_share,
        m.far_rms,
        m.all_rms,
        m.information_all_rms,
        m.spread_inside,
        m.spread_boundary
    );
    assert!(m.field_rms < 0.02, "field RMS error {} px", m.field_rms);
    assert!(m.square_share > 0.5, "square share {}", m.square_share);
    // Every top-half node, the boundary's included, against its own pixel's motion: measured
    // 0.0028 px (0.463 ranked by information alone).
    assert!(
        m.all_rms < 0.02,
        "field RMS error at every top-half node {} px",
        m.all_rms
    );
    assert!(
        m.information_rms < 0.05,
        "field RMS error by information {} px",
        m.information_rms
    );
    assert!(
        m.far_rms < 0.02,
        "field RMS error beyond the band's reach {} px",
        m.far_rms
    );
}

/// The same on the full-size flat Table 1 clip (the square on a flat background, 5.8 px of
/// motion against the small clip's 1.74): every node with structure sees the square's edges.
/// Measured 0.0145 px at the top-half-confidence nodes (0.0143 ranked by information alone;
/// the small clip: 0.0134 either way), the filled interior 0.0041 px. Reading the current band at whole band pixels, as before, gave 0.031 and
/// 0.020 px; Catmull-Rom demodulated by the local frequency 0.0265, Lanczos-3 demodulated by
/// the band's carrier 0.0221, Lanczos-4 in every solve 0.0159, Lanczos-6 0.0157 (what is left
/// sits 16-32 px from the edges, 0.018-0.027 px, and a Gaussian pre-blur of σ = 1 px does not
/// remove it, so it is not the rendering's aliasing; docs/performance.md). ≈ 1.5 minutes on
/// lavapipe: `make test-long`.
#[test]
#[ignore = "the full-size clip takes ≈ 2 minutes on lavapipe: make test-long"]
fn lagrangian_field_on_the_full_size_flat_clip() {
    if gpu().is_none() {
        return;
    }
    let m = run_lagrangian(&SynthParams::default(), &[0.0], Temporal::Ideal);
    eprintln!(
        "full-size flat: field RMS {:.4} px at top-half confidence, {:.4} px by information alone, filled {:.4} px",
        m.field_rms, m.information_rms, m.filled_rms
    );
    assert!(m.field_rms < 0.02, "field RMS error {} px", m.field_rms);
    assert!(m.filled_rms < 0.01, "filled RMS error {} px", m.filled_rms);
}
