//! `--pad`: frames padded before the pyramid and cropped back (issue 9 §Acceptance).
//! * α = 0 round trip of a 97×131 clip, reflect padding, two extra octaves, octave bank, high-pass
//!   kept: PSNR ≥ 60 dB against the input, border pixels included.
//! * The GPU's padded magnification against the CPU f64 reference run on host-padded frames:
//!   PSNR ≥ 50 dB.
//! * α > 0 on a non-periodic scene (a window of a larger texture, translated): with reflect
//!   padding the PSNR of an 8-px border band against the ideally translated frame is within 3 dB
//!   of the interior's; without padding the wrap-around seam costs more (shown, so the check
//!   can fail).

use crate::common::cpu_ref::{self, Params, Temporal as CpuTemporal};
use crate::common::gpu;
use phasemag::fft::FftEngine;
use phasemag::magnify::{Magnifier, MagnifyParams, Temporal};
use phasemag::pyramid::{Depth, FilterBank, Pad, PadMode, Pyramid, PyramidSpec};
use std::f64::consts::PI;

fn spec(kind: Pyramid, depth: Depth, mode: PadMode) -> PyramidSpec {
    PyramidSpec {
        depth,
        pad: Pad {
            mode,
            margin_px: None,
        },
        ..PyramidSpec::new(kind)
    }
}

fn psnr(a: &[f32], b: &[f64], peak: f64) -> f64 {
    let mse: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - y).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (peak * peak / mse.max(1e-30)).log10()
}

fn f32s(x: &[f64]) -> Vec<f32> {
    x.iter().map(|&v| v as f32).collect()
}

const H: usize = 97;
const W: usize = 131;

/// `frames` frames of a `H×W` window (offset (o, o)) of a band-limited texture on a larger
/// periodic canvas, translated along x by `dx(t)` px; the window is not periodic.
struct Scene {
    canvas: Vec<rustfft::num_complex::Complex64>,
    ch: usize,
    cw: usize,
    off: usize,
}

impl Scene {
    fn new(seed: u64) -> Scene {
        let (ch, cw) = (2 * H + 6, 2 * W + 10);
        let canvas = cpu_ref::texture_spectrum(ch, cw, 0.015, 0.12, seed);
        Scene {
            canvas,
            ch,
            cw,
            off: 40,
        }
    }

    fn frame(&self, dx: f64) -> Vec<f64> {
        let big = cpu_ref::shifted_frame(&self.canvas, self.ch, self.cw, dx);
        let mut out = Vec::with_capacity(H * W);
        for r in 0..H {
            let row = (r + self.off) * self.cw + self.off;
            out.extend_from_slice(&big[row..row + W]);
        }
        // Scale to about [0, 1].
        out.iter().map(|v| 0.5 + 4.0 * v).collect()
    }
}

#[test]
fn alpha_zero_padded_deep_octave_is_identity() {
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    let mut p = MagnifyParams::new(0.0, (1.0, 3.0), 32.0);
    p.pyramid = spec(Pyramid::Octave, Depth::Extra(2), PadMode::Reflect);
    p.keep_highpass = true;
    p.temporal = Temporal::Butterworth { order: 1 };
    let (bank, plan) = FilterBank::for_frame(H, W, &p.pyramid).unwrap();
    assert_eq!(plan.octaves, 6, "reference 4 octaves + 2");
    assert!(plan.is_padded() && bank.height >= 256 && bank.width >= 256);
    let scene = Scene::new(7);
    let mut mag = Magnifier::new(g, &fft, H, W, &p, 4).unwrap();
    let f0 = scene.frame(0.0);
    mag.set_reference(g, &f32s(&f0)).unwrap();
    for t in 0..4 {
        let x = scene.frame(0.3 * t as f64);
        let out = mag.push(g, t, &f32s(&x)).unwrap().remove(0);
        assert_eq!(out.len(), H * W);
        let all = psnr(&out, &x, 1.0);
        // Border pixels on their own (outermost 2 px).
        let (bo, bx): (Vec<f32>, Vec<f64>) = (0..H * W)
            .filter(|i| {
                let (r, c) = (i / W, i % W);
                r < 2 || c < 2 || r >= H - 2 || c >= W - 2
            })
            .map(|i| (out[i], x[i]))
            .unzip();
        let border = psnr(&bo, &bx, 1.0);
        eprintln!("α=0 padded round trip, frame {t}: PSNR {all:.1} dB, border {border:.1} dB");
        assert!(
            all >= 60.0 && border >= 60.0,
            "PSNR {all} / border {border}"
        );
    }
}

#[test]
fn padded_gpu_matches_cpu_reference() {
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    let (fs, f, amp, alpha) = (32.0, 2.0, 0.3, 4.0);
    let n = 16;
    let scene = Scene::new(11);
    let frames: Vec<Vec<f64>> = (0..n)
        .map(|t| scene.frame(amp * (2.0 * PI * f * t as f64 / fs).sin()))
        .collect();
    for mode in [PadMode::Reflect, PadMode::Zero] {
        let mut p = MagnifyParams::new(alpha, (1.0, 3.0), fs);
        p.pyramid = spec(Pyramid::HalfOctave, Depth::Extra(1), mode);
        p.pyramid.pad.margin_px = Some(12);
        let (_, plan) = FilterBank::for_frame(H, W, &p.pyramid).unwrap();
        let mut mag = Magnifier::new(g, &fft, H, W, &p, n).unwrap();
        // The engine's own bank (one-sided crops on its largest levels) on the padded grid.
        let bank = mag.bank().clone();
        assert_eq!(
            (bank.height, bank.width),
            (plan.padded_height, plan.padded_width)
        );
        let padded: Vec<Vec<f64>> = frames
            .iter()
            .map(|x| plan.pad_host(&f32s(x)).iter().map(|&v| v as f64).collect())
            .collect();
        let cpu = cpu_ref::magnify_clip(
            &padded,
            bank.height,
            bank.width,
            &bank,
            &Params {
                alpha,
                fs,
                f_lo: 1.0,
                f_hi: 3.0,
                temporal: CpuTemporal::Ideal,
                sigma: 0.0,
                attenuate: false,
                reference_frame: 0,
                keep_highpass: false,
            },
        );
        mag.set_reference(g, &f32s(&frames[0])).unwrap();
        for (t, x) in frames.iter().enumerate() {
            mag.analyse(g, t, &f32s(x)).unwrap();
        }
        let mut worst = f64::INFINITY;
        for (t, x) in frames.iter().enumerate() {
            let out = mag.push(g, t, &f32s(x)).unwrap().remove(0);
            let want: Vec<f64> = (0..H * W)
                .map(|i| {
                    let (r, c) = (i / W + plan.top, i % W + plan.left);
                    cpu[t][r * bank.width + c]
                })
                .collect();
            worst = worst.min(psnr(&out, &want, 1.0));
        }
        eprintln!("{mode:?}: padded GPU vs CPU f64, worst PSNR {worst:.1} dB");
        // Measured 134.9 (reflect) and 136.3 dB (zero) on lavapipe.
        assert!(worst >= 120.0, "{mode:?}: {worst} dB");
    }
}

/// A smooth-edged bright box (40×30 px, logistic edges of 1 px scale) centred in the frame and
/// shifted by `dx` px along x, added to a static window of a larger texture (not periodic).
fn box_scene(background: &[f64], cy: f64, dx: f64) -> Vec<f64> {
    let sig = |x: f64| 1.0 / (1.0 + (-x).exp());
    let (cx, hw, hh) = (W as f64 / 2.0 + dx, 20.0, 15.0);
    (0..H * W)
        .map(|i| {
            let (y, x) = ((i / W) as f64, (i % W) as f64);
            let bx = sig(x - (cx - hw)) - sig(x - (cx + hw));
            let by = sig(y - (cy - hh)) - sig(y - (cy + hh));
            background[i] + 0.4 * bx * by
        })
        .collect()
}

/// PSNR of the border band and the interior against the ideally translated frames.
struct Seam {
    border: f64,
    interior: f64,
    left_right: f64,
    top_bottom: f64,
}

/// Magnify (α = 3, octave, two extra octaves) `scene(dx)` translated by 0.25 px · sin at 2 Hz.
fn seam(g: &phasemag::gpu::Gpu, mode: PadMode, scene: &dyn Fn(f64) -> Vec<f64>) -> Seam {
    seam_with(g, mode, scene, true)
}

/// [`seam`]; `periodic`: `PadMode::None` keeps the frame as is (no padding to a 7-smooth size).
fn seam_with(
    g: &phasemag::gpu::Gpu,
    mode: PadMode,
    scene: &dyn Fn(f64) -> Vec<f64>,
    periodic: bool,
) -> Seam {
    let fft = FftEngine::new(g);
    let (fs, f, amp, alpha) = (32.0, 2.0, 0.25, 3.0);
    let n = 32;
    let dx = |t: usize| amp * (2.0 * PI * f * t as f64 / fs).sin();
    let mut p = MagnifyParams::new(alpha, (1.0, 3.0), fs);
    p.pyramid = spec(Pyramid::Octave, Depth::Extra(2), mode);
    p.keep_highpass = true;
    // `PadMode::None` is the periodic frame itself (no padding to a 7-smooth size either).
    let config = phasemag::magnify::EngineConfig {
        no_fast_padding: periodic,
        ..Default::default()
    };
    let plan = Magnifier::plan(g, &fft, H, W, &p, n, &config).unwrap();
    let mut mag = Magnifier::from_plan(g, &fft, plan, None, true).unwrap();
    mag.set_reference(g, &f32s(&scene(dx(0)))).unwrap();
    let frames: Vec<Vec<f64>> = (0..n).map(|t| scene(dx(t))).collect();
    for (t, x) in frames.iter().enumerate() {
        mag.analyse(g, t, &f32s(x)).unwrap();
    }
    let band = 8;
    let (mut se_b, mut nb, mut se_i, mut ni) = (0.0, 0usize, 0.0, 0usize);
    let (mut se_lr, mut se_tb, mut nlr, mut ntb) = (0.0, 0.0, 0usize, 0usize);
    for (t, x) in frames.iter().enumerate() {
        let out = mag.push(g, t, &f32s(x)).unwrap().remove(0);
        let want = scene((1.0 + alpha) * dx(t));
        for i in 0..H * W {
            let (r, c) = (i / W, i % W);
            let e = (out[i] as f64 - want[i]).powi(2);
            if c < band || c >= W - band {
                se_lr += e;
                nlr += 1;
            } else if r < band || r >= H - band {
                se_tb += e;
                ntb += 1;
            }
            if r < band || c < band || r >= H - band || c >= W - band {
                se_b += e;
                nb += 1;
            } else {
                se_i += e;
                ni += 1;
            }
        }
    }
    let db = |se: f64, n: usize| 10.0 * (1.0 / (se / n as f64)).log10();
    Seam {
        border: db(se_b, nb),
        interior: db(se_i, ni),
        left_right: db(se_lr, nlr),
        top_bottom: db(se_tb, ntb),
    }
}

#[test]
fn reflect_padding_leaves_no_seam() {
    let Some(g) = gpu() else { return };
    // A moving object on a static background that does not wrap around: in the middle, and
    // 7 px from the top border.
    let bg = Scene::new(5).frame(0.0);
    let bg: Vec<f64> = bg.iter().map(|v| 0.3 + 0.5 * (v - 0.5)).collect();
    for cy in [H as f64 / 2.0, 22.0] {
        let scene = |dx: f64| box_scene(&bg, cy, dx);
        let r = seam(g, PadMode::Reflect, &scene);
        eprintln!(
            "box at y = {cy} px, α = 3, reflect: border band {:.1} dB, interior {:.1} dB",
            r.border, r.interior
        );
        assert!(
            r.border >= r.interior - 3.0,
            "reflect: border {:.1} dB vs interior {:.1} dB",
            r.border,
            r.interior
        );
    }
}

/// Texture moving through the whole frame (x motion). Along the top and bottom borders (motion
/// parallel to the border) reflection is seamless while the unpadded (periodic) frame shows its
/// wrap-around seam. Across the left and right borders a mirror reverses the motion, so there
/// every padding falls short (printed, see the closing note).
#[test]
fn moving_texture_parallel_borders_are_clean() {
    let Some(g) = gpu() else { return };
    let sc = Scene::new(3);
    let scene = |dx: f64| sc.frame(dx);
    let mut tb = Vec::new();
    for mode in [
        PadMode::Reflect,
        PadMode::Replicate,
        PadMode::Zero,
        PadMode::None,
    ] {
        let s = seam(g, mode, &scene);
        eprintln!(
            "moving texture, {mode:?}: interior {:.1} dB, top/bottom band {:.1} dB, \
             left/right band {:.1} dB",
            s.interior, s.top_bottom, s.left_right
        );
        tb.push((s.top_bottom, s.interior));
    }
    let (reflect, none) = (tb[0], tb[3]);
    assert!(reflect.0 >= reflect.1 - 3.0, "reflect {reflect:?}");
    assert!(
        none.0 < reflect.0 - 2.0,
        "no padding {none:?} vs reflect {reflect:?}"
    );
}

/// 97×131 has prime factors above 7 (97, 131): by default the plan pads it by reflection to
/// 98×132 (the next 7-smooth sizes) instead of running Bluestein transforms, and crops back.
/// The effect on the result, against the ideally translated frames of a moving texture: the
/// interior within 0.5 dB of the periodic (unpadded) run's, the top and bottom bands no worse.
#[test]
fn fast_padding_changes_the_interior_little() {
    let Some(g) = gpu() else { return };
    let sc = Scene::new(3);
    let scene = |dx: f64| sc.frame(dx);
    let periodic = seam_with(g, PadMode::None, &scene, true);
    let padded = seam_with(g, PadMode::None, &scene, false);
    eprintln!(
        "97×131 periodic: interior {:.2} dB, top/bottom {:.2} dB, left/right {:.2} dB; \
         padded to 98×132: interior {:.2} dB, top/bottom {:.2} dB, left/right {:.2} dB",
        periodic.interior,
        periodic.top_bottom,
        periodic.left_right,
        padded.interior,
        padded.top_bottom,
        padded.left_right
    );
    assert!((padded.interior - periodic.interior).abs() <= 0.5);
    assert!(padded.top_bottom >= periodic.top_bottom - 0.5);
}
