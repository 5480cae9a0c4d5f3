//! The Table 1 synthetic generator: exact area coverage checked by centroids, 8-bit
//! quantisation, texture, noise, the magnified reference, and the in-memory source.

use std::path::Path;

use crate::video_common::*;
use phasemag::video::synth::{
    render_frame, truth, write_synth, Direction, SynthParams, SynthSource, BACKGROUND, FOREGROUND,
    TEXTURE_TERMS,
};
use phasemag::video::{open, FrameSource, Limits};

/// Area-weighted centroid of the dark square, relative to the frame centre, from pixel values:
/// weight = (bg − v) / (bg − fg), pixel (i, j) centred at (j + ½, i + ½).
fn centroid(v: &[f32], w: usize, h: usize) -> (f64, f64) {
    let (mut sw, mut sx, mut sy) = (0f64, 0f64, 0f64);
    for i in 0..h {
        for j in 0..w {
            let wt = (BACKGROUND - v[i * w + j] as f64) / (BACKGROUND - FOREGROUND);
            sw += wt;
            sx += wt * (j as f64 + 0.5);
            sy += wt * (i as f64 + 0.5);
        }
    }
    (sx / sw - w as f64 / 2.0, sy / sw - h as f64 / 2.0)
}

fn read_truth(path: &Path) -> Vec<(usize, f64, f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("frame,time_s,dx_px,dy_px"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn table1_defaults_written_and_centroids_match_truth() {
    let p = SynthParams::default();
    assert_eq!(
        (p.width, p.height, p.box_size, p.p2p, p.freq, p.fps, p.frames),
        (1000, 500, 220.0, 5.8, 5.0, 125.0, 125)
    );
    assert_eq!((p.direction, p.bit_depth), (Direction::X, 16));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("synth");
    write_synth(&out, &p).unwrap();
    let t = read_truth(&out.join("truth.csv"));
    assert_eq!(t.len(), 125);
    assert_eq!(t, truth(&p));
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta.json")).unwrap()).unwrap();
    for key in [
        "fps",
        "width",
        "height",
        "box_size",
        "p2p",
        "freq",
        "frames",
        "direction",
        "bit_depth",
        "noise",
        "seed",
        "texture",
        "alpha",
    ] {
        assert!(meta.get(key).is_some(), "meta.json lacks {key}");
    }
    assert_eq!(meta["fps"], 125.0);
    assert_eq!(meta["direction"], "x");

    let mut src = open(&out, &Limits::default()).unwrap();
    let info = src.info().clone();
    assert_eq!(
        (
            info.width,
            info.height,
            info.frames,
            info.storage_bits,
            info.fps
        ),
        (1000, 500, 125, 16, Some(125.0))
    );
    let mut worst = 0f64;
    for (k, time, dx, dy) in &t {
        assert!((time - *k as f64 / 125.0).abs() < 1e-12);
        assert!((dx - 2.9 * (2.0 * std::f64::consts::PI * 5.0 * time).sin()).abs() < 1e-12);
        assert_eq!(*dy, 0.0);
        let f = src.read_frame(*k).unwrap();
        let (cx, cy) = centroid(&f.data, 1000, 500);
        worst = worst.max((cx - dx).abs()).max((cy - dy).abs());
    }
    println!("16-bit Table 1: worst centroid error {worst:.2e} px");
    assert!(worst < 1e-3, "worst centroid error {worst} px");
    // Flat areas are exact 16-bit levels.
    let f = src.read_frame(0).unwrap();
    assert_eq!(f.at(0, 0), 52428.0 / 65535.0);
    assert_eq!(f.at(500, 250), 13107.0 / 65535.0);
}

#[test]
fn exact_rendering_in_all_directions() {
    for dir in [Direction::X, Direction::Y, Direction::XY] {
        let p = SynthParams {
            width: 120,
            height: 90,
            box_size: 40.0,
            p2p: 7.3,
            frames: 30,
            direction: dir,
            ..Default::default()
        };
        for (k, t, dx, dy) in truth(&p) {
            let f = render_frame(&p, t);
            let (cx, cy) = centroid(&f.data, p.width, p.height);
            assert!(
                (cx - dx).abs() < 1e-4 && (cy - dy).abs() < 1e-4,
                "{dir:?} frame {k}: ({cx}, {cy}) vs ({dx}, {dy})"
            );
            // Total darkness is exactly the square's area.
            let area: f64 = f
                .data
                .iter()
                .map(|&v| (BACKGROUND - v as f64) / (BACKGROUND - FOREGROUND))
                .sum();
            assert!((area - 1600.0).abs() < 1e-2, "area {area}");
        }
    }
}

#[test]
fn eight_bit_quantises_as_documented() {
    let p = SynthParams {
        width: 200,
        height: 120,
        box_size: 60.0,
        frames: 20,
        bit_depth: 8,
        ..Default::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s8");
    write_synth(&out, &p).unwrap();
    let mut worst = 0f64;
    for (k, _, dx, _) in truth(&p) {
        let img = image::open(out.join(format!("frame_{k:06}.png"))).unwrap();
        assert!(
            matches!(img, image::DynamicImage::ImageLuma8(_)),
            "8-bit grey PNG"
        );
        let px = img.into_luma8().into_raw();
        // Independent exact coverage, then round(255 x).
        let x0 = 100.0 + dx - 30.0;
        for i in 0..p.height {
            let oy =
                ((60.0 + 30.0f64).min(i as f64 + 1.0) - (60.0 - 30.0f64).max(i as f64)).max(0.0);
            for j in 0..p.width {
                let ox = ((x0 + 60.0).min(j as f64 + 1.0) - x0.max(j as f64)).max(0.0);
                let x = BACKGROUND + (FOREGROUND - BACKGROUND) * ox * oy;
                let level = (x * 255.0).round();
                let got = px[i * p.width + j] as f64;
                assert!(
                    (got - level).abs() <= 1.0 && (got - x * 255.0).abs() <= 0.5 + 1e-4,
                    "frame {k} ({j},{i}): {got} vs {}",
                    x * 255.0
                );
            }
        }
        assert_eq!(px[0], 204);
        assert_eq!(px[60 * 200 + 100], 51);
        let v: Vec<f32> = px.iter().map(|&b| b as f32 / 255.0).collect();
        let (cx, _) = centroid(&v, p.width, p.height);
        worst = worst.max((cx - dx).abs());
    }
    println!("8-bit: worst centroid error {worst:.2e} px");
    // Each edge pixel is off by at most half a level (1/306 of coverage), over 60-px edges.
    assert!(worst < 0.01, "8-bit centroid error {worst}");
}

#[test]
fn texture_is_exact_and_moves_with_the_object() {
    // δ(1) = 1 px exactly: p2p 2, freq = fps / 4.
    let p = SynthParams {
        width: 160,
        height: 100,
        box_size: 64.0,
        p2p: 2.0,
        freq: 25.0,
        fps: 100.0,
        frames: 2,
        texture: true,
        ..Default::default()
    };
    let a = render_frame(&p, 0.0);
    let b = render_frame(&p, 0.01);
    for i in 0..p.height {
        for j in 0..p.width - 1 {
            assert!(
                (a.data[i * 160 + j] - b.data[i * 160 + j + 1]).abs() < 1e-6,
                "({j},{i})"
            );
        }
    }
    // Sum over the frame equals the analytic integral of the scene.
    let bsz = 64.0f64;
    let tex: f64 = TEXTURE_TERMS
        .iter()
        .map(|&(amp, lx, px, ly, py)| {
            let ix = ((2.0 * std::f64::consts::PI * bsz / lx + px).sin() - px.sin()) * lx
                / (2.0 * std::f64::consts::PI);
            let iy = ((2.0 * std::f64::consts::PI * bsz / ly + py).sin() - py.sin()) * ly
                / (2.0 * std::f64::consts::PI);
            amp * ix * iy
        })
        .sum();
    let want = BACKGROUND * (160.0 * 100.0 - bsz * bsz) + FOREGROUND * bsz * bsz + tex;
    let got: f64 = a.data.iter().map(|&v| v as f64).sum();
    assert!((got - want).abs() < 1e-2, "{got} vs {want}");
    assert!(a.data.iter().all(|&v| (0.0..=1.0).contains(&v)));
    // The texture is not flat.
    let inside: Vec<f32> = (40..60).map(|j| a.data[50 * 160 + j]).collect();
    assert!(
        inside.iter().cloned().fold(0f32, f32::max) - inside.iter().cloned().fold(1f32, f32::min)
            > 0.05
    );
}

#[test]
fn noise_is_seeded_and_has_the_requested_sigma() {
    let p = SynthParams {
        width: 200,
        height: 100,
        box_size: 20.0,
        frames: 3,
        noise: 40.0,
        seed: 42,
        ..Default::default()
    };
    let mut s1 = SynthSource::new(&p).unwrap();
    let mut s2 = SynthSource::new(&p).unwrap();
    let f1 = s1.read_frame(2).unwrap();
    assert_eq!(f1, s2.read_frame(2).unwrap());
    assert_ne!(f1, s1.read_frame(1).unwrap());
    let other = SynthSource::new(&SynthParams {
        seed: 43,
        ..p.clone()
    })
    .unwrap()
    .read_frame(2)
    .unwrap();
    assert_ne!(f1, other);
    // Background region (first 20 rows): mean 52428, sd 40 levels.
    let lv: Vec<f64> = f1.data[..200 * 20]
        .iter()
        .map(|&v| v as f64 * 65535.0)
        .collect();
    let mean = lv.iter().sum::<f64>() / lv.len() as f64;
    let sd = (lv.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / lv.len() as f64).sqrt();
    assert!((mean - 52428.0).abs() < 3.0, "mean {mean}");
    assert!((sd - 40.0).abs() < 2.0, "sd {sd}");
}

#[test]
fn magnified_reference_and_source_match_written_files() {
    let p = SynthParams {
        width: 100,
        height: 60,
        box_size: 20.0,
        frames: 8,
        noise: 3.0,
        seed: 9,
        alpha: Some(4.0),
        ..Default::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mag");
    write_synth(&out, &p).unwrap();
    let base = read_truth(&out.join("truth.csv"));
    let mag = read_truth(&out.join("magnified/truth.csv"));
    for (a, b) in base.iter().zip(&mag) {
        assert!((b.2 - 5.0 * a.2).abs() < 1e-12);
    }
    // The in-memory source produces exactly what was written.
    let mut mem = SynthSource::new(&p).unwrap();
    let mut disk = open(&out, &Limits::default()).unwrap();
    let mut mem_mag = SynthSource::magnified(&p, 4.0).unwrap();
    let mut disk_mag = open(&out.join("magnified"), &Limits::default()).unwrap();
    for (k, truth_k) in mag.iter().enumerate() {
        assert_eq!(mem.read_frame(k).unwrap(), disk.read_frame(k).unwrap());
        let m = mem_mag.read_frame(k).unwrap();
        assert_eq!(m, disk_mag.read_frame(k).unwrap());
        let (cx, _) = centroid(&m.data, 100, 60);
        assert!(
            (cx - truth_k.2).abs() < 1e-3,
            "magnified is noise-free and exact"
        );
    }
    assert_eq!(mem.info().fps, Some(125.0));
    assert!(mem.read_frame(8).is_err());
}

#[test]
fn bad_parameters_are_refused_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bad");
    for p in [
        SynthParams {
            bit_depth: 12,
            ..Default::default()
        },
        SynthParams {
            fps: 0.0,
            ..Default::default()
        },
        SynthParams {
            frames: 0,
            ..Default::default()
        },
        SynthParams {
            noise: -1.0,
            ..Default::default()
        },
        SynthParams {
            width: 0,
            ..Default::default()
        },
        SynthParams {
            alpha: Some(f64::NAN),
            ..Default::default()
        },
    ] {
        let err = write_synth(&out, &p).unwrap_err();
        one_line_containing(&err, &["invalid"]);
        assert!(!out.exists());
    }
    assert_eq!("XY".parse::<Direction>().unwrap(), Direction::XY);
    assert!("z".parse::<Direction>().is_err());
}
