//! Tracking accuracy on exactly area-rendered squares with Table 1 motion (p2p 5.8 px, 5 Hz at
//! 125 fps), and bad-input errors. Run with `--nocapture` to see the measured errors.

use crate::synth_frames::{errors, motion, Scene};
use phasemag::frame::Frame;
use phasemag::track::{
    track_all, CentroidOptions, CentroidTracker, KltOptions, KltTracker, Polarity, Roi, Tracker,
};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Axis {
    X,
    Y,
}

/// Renders `n` frames of the scene moving along `axis`; returns frames and the true
/// displacement history relative to frame 0 (px).
fn video(scene: &Scene, axis: Axis, n: usize) -> (Vec<Frame>, Vec<f64>) {
    let phase = 0.3;
    let mut frames = Vec::with_capacity(n);
    let mut truth = Vec::with_capacity(n);
    for i in 0..n {
        let m = motion(i, phase);
        let (dx, dy) = match axis {
            Axis::X => (m, 0.0),
            Axis::Y => (0.0, m),
        };
        frames.push(scene.render(dx, dy, i as u64 + 1));
        truth.push(m - motion(0, phase));
    }
    (frames, truth)
}

/// Tracks and returns (p2p error, rms error, cross-axis rms, min features) in px.
fn measure<T: Tracker>(
    label: &str,
    tracker: &mut T,
    frames: &[Frame],
    truth: &[f64],
    axis: Axis,
) -> (f64, f64, f64, usize) {
    let t0 = std::time::Instant::now();
    let r = track_all(tracker, frames, 0, None).unwrap();
    let ms = t0.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
    let (along, across) = match axis {
        Axis::X => (r.dx(), r.dy()),
        Axis::Y => (r.dy(), r.dx()),
    };
    let (p2p_err, rms) = errors(&along, truth);
    let cross = (across.iter().map(|v| v * v).sum::<f64>() / across.len() as f64).sqrt();
    eprintln!(
        "{label}: p2p error {p2p_err:.4} px, rms {rms:.4} px, cross-axis rms {cross:.4} px, \
         features {}..{}, {ms:.2} ms/frame",
        r.min_features_used(),
        r.features_used.iter().max().unwrap()
    );
    (p2p_err, rms, cross, r.min_features_used())
}

fn klt(scene: &Scene, axis: Axis, n: usize, label: &str) -> (f64, f64, f64, usize) {
    let (frames, truth) = video(scene, axis, n);
    let mut t = KltTracker::new(&frames[0], KltOptions::default()).unwrap();
    measure(label, &mut t, &frames, &truth, axis)
}

fn centroid(
    scene: &Scene,
    axis: Axis,
    n: usize,
    weighted: bool,
    label: &str,
) -> (f64, f64, f64, usize) {
    let (frames, truth) = video(scene, axis, n);
    let opts = CentroidOptions {
        weighted,
        ..Default::default()
    };
    let mut t = CentroidTracker::new(&frames[0], opts).unwrap();
    assert_eq!(t.reference().polarity, Polarity::Dark);
    measure(label, &mut t, &frames, &truth, axis)
}

fn textured() -> Scene {
    Scene {
        textured: true,
        ..Scene::reduced()
    }
}

fn noisy() -> Scene {
    Scene {
        noise: 2.0 / 255.0,
        ..Scene::reduced()
    }
}

const N: usize = 30;

#[test]
fn klt_horizontal_table1_full_size() {
    let (p, r, c, f) = klt(&Scene::table1(), Axis::X, N, "KLT x 1000x500");
    assert!(p <= 0.02 && r <= 0.02 && c <= 0.02, "{p} {r} {c}");
    assert!(f >= 4);
}

#[test]
fn klt_vertical() {
    let (p, r, c, _) = klt(&Scene::reduced(), Axis::Y, N, "KLT y");
    assert!(p <= 0.02 && r <= 0.02 && c <= 0.02, "{p} {r} {c}");
}

#[test]
fn klt_textured() {
    let (p, r, c, f) = klt(&textured(), Axis::X, N, "KLT x textured");
    assert!(p <= 0.02 && r <= 0.02 && c <= 0.02, "{p} {r} {c}");
    assert!(f >= 20, "{f} features");
}

#[test]
fn klt_noise() {
    let (p, r, c, _) = klt(&noisy(), Axis::X, N, "KLT x noise σ=2/255");
    assert!(p <= 0.05 && r <= 0.05 && c <= 0.05, "{p} {r} {c}");
}

#[test]
fn weighted_centroid_horizontal_vertical() {
    let (p, r, c, _) = centroid(&Scene::reduced(), Axis::X, N, true, "weighted centroid x");
    assert!(p <= 0.02 && r <= 0.02 && c <= 0.02, "{p} {r} {c}");
    let (p, r, c, _) = centroid(&Scene::reduced(), Axis::Y, N, true, "weighted centroid y");
    assert!(p <= 0.02 && r <= 0.02 && c <= 0.02, "{p} {r} {c}");
}

#[test]
fn weighted_centroid_textured_and_noise() {
    let (p, r, c, _) = centroid(
        &textured(),
        Axis::X,
        N,
        true,
        "weighted centroid x textured",
    );
    assert!(p <= 0.02 && r <= 0.02 && c <= 0.02, "{p} {r} {c}");
    let (p, r, c, _) = centroid(&noisy(), Axis::X, N, true, "weighted centroid x noise");
    assert!(p <= 0.05 && r <= 0.05 && c <= 0.05, "{p} {r} {c}");
}

#[test]
fn binary_centroid_within_half_pixel() {
    for (scene, axis, label) in [
        (Scene::reduced(), Axis::X, "binary centroid x"),
        (Scene::reduced(), Axis::Y, "binary centroid y"),
        (textured(), Axis::X, "binary centroid x textured"),
        (noisy(), Axis::X, "binary centroid x noise"),
    ] {
        let (p, r, c, _) = centroid(&scene, axis, N, false, label);
        assert!(p <= 0.5 && r <= 0.5 && c <= 0.5, "{label}: {p} {r} {c}");
    }
}

#[test]
fn roi_outside_frame_is_a_clear_error() {
    let f = Scene::reduced().render(0.0, 0.0, 0);
    let opts = KltOptions {
        roi: Some(Roi::new(400, 0, 200, 100)),
        ..Default::default()
    };
    let e = KltTracker::new(&f, opts).unwrap_err().to_string();
    assert!(e.contains("500×250"), "{e}");
    let opts = CentroidOptions {
        roi: Some(Roi::new(0, 200, 10, 100)),
        ..Default::default()
    };
    let e = CentroidTracker::new(&f, opts).unwrap_err().to_string();
    assert!(e.contains("500×250"), "{e}");
}

#[test]
fn flat_roi_has_no_features() {
    let f = Scene::reduced().render(0.0, 0.0, 0);
    // Background only: left of the square.
    let opts = KltOptions {
        roi: Some(Roi::new(0, 0, 100, 100)),
        ..Default::default()
    };
    let e = KltTracker::new(&f, opts).unwrap_err().to_string();
    assert!(e.contains("no trackable features"), "{e}");
    assert!(e.contains("lower --quality"), "{e}");
    let opts = CentroidOptions {
        roi: Some(Roi::new(0, 0, 100, 100)),
        ..Default::default()
    };
    let e = CentroidTracker::new(&f, opts).unwrap_err().to_string();
    assert!(e.contains("nothing to threshold"), "{e}");
}

#[test]
fn frame_size_mismatch() {
    let f = Scene::reduced().render(0.0, 0.0, 0);
    let mut t = KltTracker::new(&f, KltOptions::default()).unwrap();
    let other = Frame::filled(10, 10, 1, 0.5);
    let e = t.track(&other).unwrap_err().to_string();
    assert!(e.contains("reference frame is 500×250"), "{e}");
}

#[test]
fn klt_roi_on_one_corner_and_large_motion() {
    // A ROI around the top-left corner only, and a 40 px step motion: the pyramid must reach.
    let s = Scene::reduced();
    let f0 = s.render(0.0, 0.0, 0);
    let opts = KltOptions {
        roi: Some(Roi::new(130, 5, 30, 30)),
        ..Default::default()
    };
    let mut t = KltTracker::new(&f0, opts).unwrap();
    assert!(!t.features().is_empty());
    for (dx, dy) in [(10.3, -3.2), (40.7, 5.1), (-30.25, 2.0)] {
        let d = t.track(&s.render(dx, dy, 0)).unwrap();
        assert!(
            (d.dx - dx).abs() < 0.02 && (d.dy - dy).abs() < 0.02,
            "({dx}, {dy}) measured {d:?}"
        );
    }
}

#[test]
fn rgb_frames_use_luma() {
    let s = Scene::reduced();
    let grey = |f: Frame| {
        let data = f.data.iter().flat_map(|&v| [v, v, v]).collect();
        Frame {
            channels: 3,
            data,
            ..f
        }
    };
    let f0 = grey(s.render(0.0, 0.0, 0));
    let f1 = grey(s.render(1.25, 0.0, 0));
    let mut t = CentroidTracker::new(
        &f0,
        CentroidOptions {
            weighted: true,
            ..Default::default()
        },
    )
    .unwrap();
    let d = t.track(&f1).unwrap();
    assert!((d.dx - 1.25).abs() < 0.01, "{d:?}");
}

/// Timing of KLT on the full Table 1 frame with ~50 features (textured square). Ignored by
/// default; run with `cargo test --release -- --ignored --nocapture klt_timing`.
#[test]
#[ignore]
fn klt_timing_50_features_1000x500() {
    let scene = Scene {
        textured: true,
        ..Scene::table1()
    };
    let (frames, _) = video(&scene, Axis::X, 40);
    let t0 = std::time::Instant::now();
    let mut t = KltTracker::new(&frames[0], KltOptions::default()).unwrap();
    let setup = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = std::time::Instant::now();
    let r = track_all(&mut t, &frames, 0, None).unwrap();
    let per = t1.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
    let no_fb = KltOptions {
        fb_threshold_px: None,
        ..Default::default()
    };
    let mut t = KltTracker::new(&frames[0], no_fb).unwrap();
    let t2 = std::time::Instant::now();
    track_all(&mut t, &frames, 0, None).unwrap();
    let per_no_fb = t2.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
    eprintln!(
        "KLT 1000x500, {} features: setup {setup:.1} ms, {per:.2} ms/frame with FB check, \
         {per_no_fb:.2} ms/frame without",
        r.min_features_used()
    );
}

#[test]
fn klt_occluded_corner_is_outvoted() {
    // The top-left corner is covered by background-coloured paint in the moving frames: its
    // feature goes wrong, the FB check or the median must keep the ROI displacement right.
    let s = Scene::reduced();
    let f0 = s.render(0.0, 0.0, 0);
    let mut t = KltTracker::new(&f0, KltOptions::default()).unwrap();
    let n0 = t.features().len();
    for dx in [0.4, 1.7, 2.9] {
        let mut f = s.render(dx, 0.0, 0);
        for y in 0..40 {
            for x in 120..175 {
                f.data[y * f.width + x] = 0.8;
            }
        }
        let d = t.track(&f).unwrap();
        eprintln!(
            "occluded corner, dx {dx}: measured {:.4}, {} of {n0} features used",
            d.dx,
            t.features_used()
        );
        assert!((d.dx - dx).abs() < 0.02 && d.dy.abs() < 0.02, "{dx}: {d:?}");
    }
}
