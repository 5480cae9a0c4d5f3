//! Metrics against independent oracles (rustfft) and properties (proptest).

use phasemag::frame::Frame;
use phasemag::metrics::{
    delta_e, gabor_l1, line_fit, peak_to_peak, peak_to_peak_sine, power_spectrum,
    power_spectrum_padded, spatiotemporal_slice, trac, Array2, SliceAxis,
};
use proptest::prelude::*;
use rustfft::{num_complex::Complex64, FftPlanner};

/// |FFT2|², fft-shifted, by rustfft.
fn oracle(slice: &Array2, rows: usize, cols: usize) -> Array2 {
    let mut planner = FftPlanner::<f64>::new();
    let mut buf = vec![Complex64::new(0.0, 0.0); rows * cols];
    for r in 0..slice.rows {
        for c in 0..slice.cols {
            buf[r * cols + c].re = slice.at(r, c);
        }
    }
    let fr = planner.plan_fft_forward(cols);
    for row in buf.chunks_exact_mut(cols) {
        fr.process(row);
    }
    let fc = planner.plan_fft_forward(rows);
    let mut col = vec![Complex64::new(0.0, 0.0); rows];
    for c in 0..cols {
        for r in 0..rows {
            col[r] = buf[r * cols + c];
        }
        fc.process(&mut col);
        for r in 0..rows {
            buf[r * cols + c] = col[r];
        }
    }
    let mut out = Array2::zeros(rows, cols);
    for r in 0..rows {
        for c in 0..cols {
            out.data[((r + rows / 2) % rows) * cols + (c + cols / 2) % cols] =
                buf[r * cols + c].norm_sqr();
        }
    }
    out
}

/// Frames whose row 3 is `cos(2π (kx x / W + kt t / T))` (a travelling wave): the slice's
/// spectrum has its single peak at (T/2 + kt, W/2 + kx).
fn wave_frames(w: usize, h: usize, t: usize, kx: i64, kt: i64) -> Vec<Frame> {
    (0..t)
        .map(|ti| {
            let mut f = Frame::filled(w, h, 1, 0.5);
            for x in 0..w {
                let ph = std::f64::consts::TAU
                    * (kx as f64 * x as f64 / w as f64 + kt as f64 * ti as f64 / t as f64);
                f.data[3 * w + x] = (0.5 + 0.25 * ph.cos()) as f32;
            }
            f
        })
        .collect()
}

#[test]
fn pure_sinusoid_slice_peaks_at_the_right_bin() {
    for (w, t, kx, kt) in [
        (64usize, 32usize, 5i64, 3i64),
        (50, 25, 7, -4),
        (45, 30, -11, 2),
    ] {
        let frames = wave_frames(w, 6, t, kx, kt);
        let slice = spatiotemporal_slice(&frames, SliceAxis::Row(3)).unwrap();
        assert_eq!((slice.rows, slice.cols), (t, w));
        let mut p = power_spectrum(&slice);
        // Remove DC (the 0.5 mean) and find the peak; the conjugate peak has equal power, so
        // accept either.
        let dc = (t / 2) * w + w / 2;
        p.data[dc] = 0.0;
        let (r, c) = p.argmax().unwrap();
        let want = ((t as i64 / 2 + kt) as usize, (w as i64 / 2 + kx) as usize);
        let conj = ((t as i64 / 2 - kt) as usize, (w as i64 / 2 - kx) as usize);
        assert!(
            (r, c) == want || (r, c) == conj,
            "{w}×{t}: peak at {:?}",
            (r, c)
        );
        // Amplitude 0.25 over T·W samples: each of the two peaks holds (0.25/2 · T·W)².
        let expect = (0.125 * (t * w) as f64).powi(2);
        assert!((p.at(want.0, want.1) - expect).abs() < 1e-6 * expect);
    }
}

#[test]
fn power_spectrum_matches_rustfft() {
    let mut s = Array2::zeros(27, 40);
    for (i, v) in s.data.iter_mut().enumerate() {
        *v = ((i * 2654435761) % 1000) as f64 / 1000.0;
    }
    for (rows, cols) in [(27usize, 40usize), (32, 64), (30, 45)] {
        let mine = if (rows, cols) == (27, 40) {
            power_spectrum(&s)
        } else {
            power_spectrum_padded(&s, rows, cols).unwrap()
        };
        let theirs = oracle(&s, rows, cols);
        let scale = theirs.data.iter().cloned().fold(0.0, f64::max);
        for (a, b) in mine.data.iter().zip(&theirs.data) {
            assert!((a - b).abs() <= 1e-9 * scale, "{rows}×{cols}: {a} vs {b}");
        }
    }
    assert!(power_spectrum_padded(&s, 10, 40).is_err());
}

#[test]
fn column_slice_and_errors() {
    let mut f = Frame::filled(4, 3, 1, 0.0);
    for y in 0..3 {
        f.data[y * 4 + 2] = y as f32;
    }
    let s = spatiotemporal_slice([&f, &f], SliceAxis::Column(2)).unwrap();
    assert_eq!((s.rows, s.cols), (2, 3));
    assert_eq!(s.data, vec![0.0, 1.0, 2.0, 0.0, 1.0, 2.0]);
    assert!(spatiotemporal_slice([&f], SliceAxis::Column(4)).is_err());
    assert!(spatiotemporal_slice([&f], SliceAxis::Row(3)).is_err());
    let g = Frame::filled(5, 3, 1, 0.0);
    assert!(spatiotemporal_slice([&f, &g], SliceAxis::Row(0)).is_err());
    assert!(spatiotemporal_slice(std::iter::empty::<&Frame>(), SliceAxis::Row(0)).is_err());
}

#[test]
fn delta_e_grows_with_distortion() {
    let base = wave_frames(64, 6, 32, 5, 3);
    let p0 = power_spectrum(&spatiotemporal_slice(&base, SliceAxis::Row(3)).unwrap());
    let mut last = 0.0;
    for amp in [0.01f32, 0.05, 0.1] {
        let distorted: Vec<Frame> = base
            .iter()
            .enumerate()
            .map(|(t, f)| {
                let mut g = f.clone();
                for x in 0..64 {
                    g.data[3 * 64 + x] += amp * (((x * 7 + t * 3) % 5) as f32 - 2.0);
                }
                g
            })
            .collect();
        let p = power_spectrum(&spatiotemporal_slice(&distorted, SliceAxis::Row(3)).unwrap());
        let d = delta_e(&p, &p0).unwrap();
        assert!(d > last, "{amp}: {d} after {last}");
        last = d;
    }
}

#[test]
fn gabor_fig4_shape() {
    // Fig. 4(b)-like: σ = 1 px, ω₀ = 1/4 cycle/px, 201 points over ±10 px.
    let pts = phasemag::metrics::centred_points(201, 0.1);
    assert_eq!(gabor_l1(1.0, 0.25, &pts, 0.0), 0.0);
    let a = gabor_l1(1.0, 0.25, &pts, 0.5);
    let b = gabor_l1(1.0, 0.25, &pts, std::f64::consts::FRAC_PI_2);
    assert!(b > a && a > 0.0);
}

proptest! {
    #[test]
    fn trac_bounded_and_scale_blind(
        v in prop::collection::vec(-100.0f64..100.0, 3..40),
        k in 0.1f64..50.0,
        off in -10.0f64..10.0,
    ) {
        let w: Vec<f64> = v.iter().map(|x| k * x + off).collect();
        prop_assume!(peak_to_peak(&v).unwrap() > 1e-6);
        let t = trac(&v, &w).unwrap();
        prop_assert!((t - 1.0).abs() < 1e-9);
        let rev: Vec<f64> = v.iter().rev().cloned().collect();
        let t2 = trac(&v, &rev).unwrap();
        prop_assert!((-1e-12..=1.0 + 1e-12).contains(&t2));
    }

    #[test]
    fn line_fit_recovers_lines(a in -50.0f64..50.0, b in -5.0f64..5.0, n in 2usize..30) {
        let x: Vec<f64> = (0..n).map(|i| i as f64 * 0.7 - 3.0).collect();
        let y: Vec<f64> = x.iter().map(|x| a + b * x).collect();
        let f = line_fit(&x, &y).unwrap();
        prop_assert!((f.slope - b).abs() < 1e-9 * (1.0 + b.abs()));
        prop_assert!((f.intercept - a).abs() < 1e-8 * (1.0 + a.abs()));
        prop_assert!((f.r2 - 1.0).abs() < 1e-9);
    }

    #[test]
    fn sine_p2p_of_clean_sinusoids(amp in 0.1f64..10.0, f in 1.0f64..20.0, ph in 0.0f64..6.0) {
        // 125 fps, 100 samples: at least 0.8 cycles.
        let x: Vec<f64> = (0..100)
            .map(|n| amp * (std::f64::consts::TAU * f * n as f64 / 125.0 + ph).sin())
            .collect();
        let p = peak_to_peak_sine(&x, 125.0).unwrap();
        prop_assert!((p - 2.0 * amp).abs() < 1e-6 * amp, "{} vs {}", p, 2.0 * amp);
    }
}
