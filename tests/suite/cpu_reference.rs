//! CPU f64 reference of the whole method: round trips and physics (issue 3 §Acceptance).

use crate::common::cpu_ref::*;
use phasemag::pyramid::{Depth, FilterBank, Pyramid, PyramidSpec};
use phasemag::temporal::{ideal_bandpass, ideal_bandpass_kernel, Butterworth};
use rustfft::num_complex::Complex64;
use std::f64::consts::PI;

fn bank(h: usize, w: usize, kind: Pyramid) -> FilterBank {
    FilterBank::new(h, w, &PyramidSpec::new(kind)).unwrap()
}

/// x minus its high-pass residual content: Re IFFT(X·(1 - hi²)).
fn minus_highpass(x: &[f64], b: &FilterBank) -> Vec<f64> {
    let s = spectrum(x, b.height, b.width);
    let t: Vec<Complex64> = s
        .iter()
        .zip(&b.highpass)
        .map(|(v, hi)| v * (1.0 - hi * hi))
        .collect();
    real_inverse(&t, b.height, b.width)
}

/// The exact expectation without crops: Re IFFT(X·(Σ 2F² + lo² [+ hi²])) on the full grid.
fn uncropped(x: &[f64], b: &FilterBank, keep_highpass: bool) -> Vec<f64> {
    let (h, w) = (b.height, b.width);
    let mut g = vec![0.0; h * w];
    for band in &b.bands {
        let c = &band.crop;
        for i in 0..c.height {
            for j in 0..c.width {
                g[c.full_index(i, j, w)] += 2.0 * band.filter[i * c.width + j].powi(2);
            }
        }
    }
    let lo = b.lowpass_full();
    for k in 0..h * w {
        g[k] += lo[k] * lo[k]
            + if keep_highpass {
                b.highpass[k].powi(2)
            } else {
                0.0
            };
    }
    let s = spectrum(x, h, w);
    let t: Vec<Complex64> = s.iter().zip(&g).map(|(v, gg)| v * gg).collect();
    real_inverse(&t, h, w)
}

#[test]
fn octave_round_trip_is_x_minus_highpass() {
    for &(h, w) in &[(64, 64), (97, 131), (500, 1000)] {
        let b = bank(h, w, Pyramid::Octave);
        let x = noise(h * w, (h * w) as u64);
        let s = spectrum(&x, h, w);
        let bands = build_from_spectrum(&s, &b);
        let y = collapse(&bands, &s, &b, false);
        let e = rel_l2(&y, &minus_highpass(&x, &b));
        let yk = collapse(&bands, &s, &b, true);
        let ek = rel_l2(&yk, &x);
        eprintln!("octave {h}x{w}: rel L2 vs x - hp {e:.2e}; keep-highpass vs x {ek:.2e}");
        assert!(e < 1e-9 && ek < 1e-9);
    }
}

#[test]
fn all_banks_round_trip() {
    for kind in [
        Pyramid::HalfOctave,
        Pyramid::QuarterOctave,
        Pyramid::SmoothHalfOctave,
        Pyramid::Octave,
    ] {
        for &(h, w) in &[(64, 64), (97, 131)] {
            let b = bank(h, w, kind);
            let x = noise(h * w, 7 + h as u64);
            let s = spectrum(&x, h, w);
            let bands = build_from_spectrum(&s, &b);
            let y = collapse(&bands, &s, &b, false);
            let yk = collapse(&bands, &s, &b, true);
            let exact = rel_l2(&y, &uncropped(&x, &b, false));
            let exact_k = rel_l2(&yk, &uncropped(&x, &b, true));
            let vs_hp = rel_l2(&y, &minus_highpass(&x, &b));
            let vs_x = rel_l2(&yk, &x);
            eprintln!(
                "{} {h}x{w}: vs uncropped {exact:.1e}/{exact_k:.1e}; vs x-hp {vs_hp:.2e}; keep-hp vs x {vs_x:.2e}",
                kind.name()
            );
            assert!(exact < 1e-9 && exact_k < 1e-9);
            if kind == Pyramid::HalfOctave {
                assert!(vs_x < 5e-3);
            } else {
                assert!(vs_hp < 1e-9 && vs_x < 1e-9);
            }
        }
    }
}

#[test]
fn deep_octave_round_trip() {
    // Issue 9: two levels beyond the reference height still reconstruct (DC in the low-pass).
    let (h, w) = (97, 131);
    let spec = PyramidSpec {
        kind: Pyramid::Octave,
        orientations: None,
        depth: Depth::Levels(6),
        pad: Default::default(),
    };
    let b = FilterBank::new(h, w, &spec).unwrap();
    let x: Vec<f64> = noise(h * w, 3).iter().map(|v| v + 5.0).collect();
    let s = spectrum(&x, h, w);
    let y = collapse(&build_from_spectrum(&s, &b), &s, &b, true);
    let e = rel_l2(&y, &x);
    eprintln!("octave ht 6 on 97x131, keep-highpass: rel L2 vs x {e:.2e}");
    assert!(e < 1e-9);
}

#[test]
fn temporal_oracle_agrees_with_library() {
    let (t, fs, lo, hi) = (48, 24.0, 2.0, 5.5);
    let xs = [noise(t, 1), noise(t, 2)];
    let mut series: Vec<Vec<f64>> = (0..t).map(|i| vec![xs[0][i], xs[1][i]]).collect();
    ideal_filter_time(&mut series, fs, lo, hi);
    let k = ideal_bandpass_kernel(t, fs, lo, hi).unwrap();
    for c in 0..2 {
        let y = ideal_bandpass(&xs[c], fs, lo, hi).unwrap();
        for i in 0..t {
            let ym: f64 = (0..t).map(|s| k[(i + t - s) % t] * xs[c][s]).sum();
            assert!((series[i][c] - y[i]).abs() < 1e-12 && (ym - y[i]).abs() < 1e-12);
        }
    }
}

#[test]
fn alpha_zero_is_round_trip() {
    let (h, w) = (32, 48);
    let b = bank(h, w, Pyramid::HalfOctave);
    let frames: Vec<Vec<f64>> = (0..8).map(|t| noise(h * w, 100 + t)).collect();
    for temporal in [Temporal::Ideal, Temporal::Butterworth { order: 2 }] {
        let mut p = Params::ideal(8.0, 1.0, 3.0, 0.0);
        p.temporal = temporal;
        p.sigma = 1.5;
        let out = magnify_clip(&frames, h, w, &b, &p);
        for (f, o) in frames.iter().zip(&out) {
            let s = spectrum(f, h, w);
            let y = collapse(&build_from_spectrum(&s, &b), &s, &b, false);
            assert!(rel_l2(o, &y) < 1e-12);
        }
    }
}

#[test]
fn blur_properties() {
    let g = gaussian_kernel(1.3);
    assert_eq!(g.len(), 2 * 4 + 1);
    assert!((g.iter().sum::<f64>() - 1.0).abs() < 1e-15);
    let (h, w) = (7, 9);
    let amp: Vec<f64> = noise(h * w, 5).iter().map(|v| v.abs() + 0.1).collect();
    let flat = vec![0.37; h * w];
    for v in amplitude_weighted_blur(&flat, &amp, h, w, 2.0) {
        assert!((v - 0.37).abs() < 1e-14);
    }
    // Circular: blurring an impulse at (0, 0) wraps to the far corner.
    let mut imp = vec![0.0; h * w];
    imp[0] = 1.0;
    let bl = blur_circular(&imp, h, w, 1.0);
    assert!((bl[(h - 1) * w + (w - 1)] - bl[w + 1]).abs() < 1e-15);
    assert!((bl.iter().sum::<f64>() - 1.0).abs() < 1e-12);
}

struct Clip {
    h: usize,
    w: usize,
    fs: f64,
    f: f64,
    amp: f64,
    frames: Vec<Vec<f64>>,
}

/// Band-limited texture translated along x by A·sin(2π f t/fs). The default texture is
/// narrow-band (0.1-0.15 cycles/px, components within ±0.2 rad of the x axis): phase-only
/// magnification does not move the envelopes of a band's coefficients, so the measured motion
/// of a wide-band isotropic texture falls short of (1+α)δ by a first-order, amplitude-independent
/// amount (see `physics_isotropic_texture_shortfall`).
fn clip(h: usize, w: usize, t_len: usize, fs: f64, f: f64, amp: f64) -> Clip {
    clip_with(
        h,
        w,
        t_len,
        fs,
        f,
        amp,
        texture_spectrum_oriented(h, w, 0.1, 0.15, 0.2, 42),
    )
}

fn clip_with(
    h: usize,
    w: usize,
    t_len: usize,
    fs: f64,
    f: f64,
    amp: f64,
    tex: Vec<Complex64>,
) -> Clip {
    let frames = (0..t_len)
        .map(|t| shifted_frame(&tex, h, w, amp * (2.0 * PI * f * t as f64 / fs).sin()))
        .collect();
    Clip {
        h,
        w,
        fs,
        f,
        amp,
        frames,
    }
}

/// Measured x-motion of every output frame against frame 0 of the input (δ(0) = 0).
fn motion(c: &Clip, out: &[Vec<f64>]) -> Vec<f64> {
    out.iter()
        .map(|o| measure_shift_x(&c.frames[0], o, c.h, c.w, 0.2))
        .collect()
}

#[test]
fn physics_ideal_gives_one_plus_alpha() {
    // 32 frames at 32 fps, 4 Hz motion (an exact DFT bin), band 3-5 Hz; A = 0.1 px.
    let c = clip(64, 64, 32, 32.0, 4.0, 0.1);
    let b = bank(c.h, c.w, Pyramid::Octave);
    // The texture avoids both residuals, so the input motion is measured exactly.
    let m0 = motion(&c, &c.frames);
    let (a0, _) = sine_amplitude(&m0, c.f, c.fs, 0..32);
    assert!((a0 / c.amp - 1.0).abs() < 1e-6, "input amplitude {a0}");
    for alpha in [2.0, 5.0] {
        let out = magnify_clip(
            &c.frames,
            c.h,
            c.w,
            &b,
            &Params::ideal(c.fs, 3.0, 5.0, alpha),
        );
        let (a, q) = sine_amplitude(&motion(&c, &out), c.f, c.fs, 0..32);
        let ratio = a / (c.amp * (1.0 + alpha));
        eprintln!("ideal, octave, α={alpha}: measured/(1+α)δ = {ratio:.5} (quadrature {q:.1e} px)");
        assert!((ratio - 1.0).abs() < 0.02 && q.abs() < 0.02 * a);
    }
    // Attenuate: the band's motion becomes α·δ.
    let alpha = 5.0;
    let mut p = Params::ideal(c.fs, 3.0, 5.0, alpha);
    p.attenuate = true;
    let out = magnify_clip(&c.frames, c.h, c.w, &b, &p);
    let (a, _) = sine_amplitude(&motion(&c, &out), c.f, c.fs, 0..32);
    let ratio = a / (c.amp * alpha);
    eprintln!("ideal, attenuate, α={alpha}: measured/(αδ) = {ratio:.5}");
    assert!((ratio - 1.0).abs() < 0.02);
    // Half-octave bank with blur σ = 1 band px.
    let b8 = bank(c.h, c.w, Pyramid::HalfOctave);
    let mut p = Params::ideal(c.fs, 3.0, 5.0, 3.0);
    p.sigma = 1.0;
    let out = magnify_clip(&c.frames, c.h, c.w, &b8, &p);
    let (a, _) = sine_amplitude(&motion(&c, &out), c.f, c.fs, 0..32);
    let ratio = a / (c.amp * 4.0);
    eprintln!("ideal, half-octave, σ=1, α=3: measured/(1+α)δ = {ratio:.5}");
    assert!((ratio - 1.0).abs() < 0.02);
}

#[test]
fn physics_butterworth_after_settling() {
    // Motion at the filter's centre frequency f_c (unit gain, zero phase there).
    let (fs, order, f_lo) = (32.0, 1, 2.5);
    let fc_target: f64 = 4.0;
    // Choose f_hi so that the pre-warped geometric centre is exactly 4 Hz.
    let t = |f: f64| (PI * f / fs).tan();
    let f_hi = fs / PI * (t(fc_target).powi(2) / t(f_lo)).atan();
    let bw = Butterworth::bandpass(order, fs, f_lo, f_hi).unwrap();
    assert!((bw.centre_frequency() - fc_target).abs() < 1e-12);
    let settle = bw.settling_time(0.01);
    let t_len = 96;
    let start = ((settle * fs).ceil() as usize).min(t_len / 2);
    eprintln!(
        "butterworth N={order} {f_lo}-{f_hi:.4} Hz @ {fs} fps: f_c {:.4} Hz, group delay at f_c {:.4} s, settling(1%) {settle:.3} s",
        bw.centre_frequency(),
        bw.group_delay_at(fc_target)
    );
    let c = clip(48, 48, t_len, fs, fc_target, 0.1);
    let b = bank(c.h, c.w, Pyramid::Octave);
    let alpha = 4.0;
    let mut p = Params::ideal(fs, f_lo, f_hi, alpha);
    p.temporal = Temporal::Butterworth { order };
    let out = magnify_clip(&c.frames, c.h, c.w, &b, &p);
    let m = motion(&c, &out);
    let (a, q) = sine_amplitude(&m, c.f, fs, start..t_len);
    let ratio = a / (c.amp * (1.0 + alpha));
    eprintln!("butterworth at f_c, α={alpha}: measured/(1+α)δ = {ratio:.5} after frame {start} (quadrature {q:.1e})");
    assert!((ratio - 1.0).abs() < 0.02 && q.abs() < 0.02 * a);

    // Off-centre motion: expected δ + α·|H|·δ shifted by the documented phase.
    let f_off = 3.0;
    let c = clip(48, 48, t_len, fs, f_off, 0.1);
    let out = magnify_clip(&c.frames, c.h, c.w, &b, &p);
    let m = motion(&c, &out);
    let (a, q) = sine_amplitude(&m, f_off, fs, start..t_len);
    let (hr, hi) = bw.response(f_off);
    // A sin(ωt) + α A Im(H e^{iωt}) = A(1 + α Re H) sin + A α Im H cos.
    let (ea, eq) = (c.amp * (1.0 + alpha * hr), c.amp * alpha * hi);
    eprintln!(
        "butterworth off-centre {f_off} Hz: |H| {:.4}, phase {:+.4} rad; measured (sin, cos) = ({a:.5}, {q:.5}), expected ({ea:.5}, {eq:.5})",
        bw.magnitude_at(f_off),
        bw.phase_at(f_off)
    );
    assert!((a - ea).abs() < 0.02 * ea.hypot(eq) && (q - eq).abs() < 0.02 * ea.hypot(eq));
}

/// Not (1+α)δ: the method's systematic shortfall on a wide-band isotropic texture
/// (0.04-0.2 cycles/px, all orientations), measured and pinned here so a change shows. To first
/// order the magnified motion is (1 + α(1 - s))δ, s = the share of |∂ₓc|² that is envelope
/// (amplitude) change, independent of A; a single grating (s = 0) is exact.
#[test]
fn physics_isotropic_texture_shortfall() {
    let (h, w, fs, f) = (64, 64, 32.0, 4.0);
    // Exact for a single grating (8/64 cycles/px along x, an exact bin).
    let mut grating = vec![Complex64::new(0.0, 0.0); h * w];
    grating[32 * w + 40] = Complex64::new(1000.0, 300.0);
    grating[32 * w + 24] = Complex64::new(1000.0, -300.0);
    let c = clip_with(h, w, 32, fs, f, 0.1, grating);
    let b = bank(h, w, Pyramid::Octave);
    let out = magnify_clip(&c.frames, h, w, &b, &Params::ideal(fs, 3.0, 5.0, 5.0));
    let (a, _) = sine_amplitude(&motion(&c, &out), f, fs, 0..32);
    eprintln!(
        "grating, octave, α=5: measured/(1+α)δ = {:.6}",
        a / (0.1 * 6.0)
    );
    assert!((a / 0.6 - 1.0).abs() < 1e-3);

    let c = clip_with(h, w, 32, fs, f, 0.1, texture_spectrum(h, w, 0.04, 0.2, 42));
    for (kind, alpha, lo, hi) in [
        (Pyramid::Octave, 2.0, 0.93, 0.96),
        (Pyramid::Octave, 5.0, 0.92, 0.95),
        (Pyramid::HalfOctave, 2.0, 0.96, 0.99),
        (Pyramid::HalfOctave, 5.0, 0.955, 0.98),
    ] {
        let b = bank(h, w, kind);
        let out = magnify_clip(&c.frames, h, w, &b, &Params::ideal(fs, 3.0, 5.0, alpha));
        let (a, _) = sine_amplitude(&motion(&c, &out), f, fs, 0..32);
        let ratio = a / (0.1 * (1.0 + alpha));
        let s = (1.0 - ratio) * (1.0 + alpha) / alpha;
        eprintln!(
            "isotropic texture, {}, α={alpha}: measured/(1+α)δ = {ratio:.4} (s = {s:.3})",
            kind.name()
        );
        assert!(ratio > lo && ratio < hi);
    }
}
