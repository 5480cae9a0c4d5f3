//! `--state-precision f16`: the Butterworth state stored as binary16 pairs. Its accuracy cost is
//! measured against f32 state on a translating texture (PSNR of the magnified frames and the
//! magnified motion), and the ideal filter refuses it.

use crate::common::cpu_ref;
use crate::common::gpu;
use phasemag::fft::FftEngine;
use phasemag::magnify::{Magnifier, MagnifyParams, StatePrecision, Temporal};
use phasemag::pyramid::{Pyramid, PyramidSpec};
use std::f64::consts::PI;

#[test]
fn f16_state_costs_little_accuracy() {
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    let (h, w, n) = (64usize, 96usize, 90usize);
    let (fs, f, amp, alpha) = (30.0, 3.0, 0.2, 8.0);
    let spec_c = cpu_ref::texture_spectrum(h, w, 0.02, 0.2, 21);
    let frames: Vec<Vec<f64>> = (0..n)
        .map(|t| {
            let d = amp * (2.0 * PI * f * t as f64 / fs).sin();
            cpu_ref::shifted_frame(&spec_c, h, w, d)
                .iter()
                .map(|v| 0.5 + 3.0 * v)
                .collect()
        })
        .collect();
    let run = |prec: StatePrecision| -> Vec<Vec<f64>> {
        let mut p = MagnifyParams::new(alpha, (2.0, 4.0), fs);
        p.pyramid = PyramidSpec::new(Pyramid::HalfOctave);
        p.temporal = Temporal::Butterworth { order: 2 };
        p.state_precision = prec;
        let mut m = Magnifier::new(g, &fft, h, w, &p, n).unwrap();
        let f32s = |x: &[f64]| x.iter().map(|&v| v as f32).collect::<Vec<f32>>();
        m.set_reference(g, &f32s(&frames[0])).unwrap();
        (0..n)
            .map(|t| {
                m.push(g, t, &f32s(&frames[t])).unwrap()[0]
                    .iter()
                    .map(|&v| v as f64)
                    .collect()
            })
            .collect()
    };
    let full = run(StatePrecision::F32);
    let half = run(StatePrecision::F16);
    let mut worst = f64::INFINITY;
    for t in 30..n {
        let mse: f64 = full[t]
            .iter()
            .zip(&half[t])
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / (h * w) as f64;
        worst = worst.min(10.0 * (1.0 / mse.max(1e-30)).log10());
    }
    // Magnified motion after settling (frames 30..): amplitude of the fitted sinusoid.
    let motion = |out: &[Vec<f64>]| -> f64 {
        let d: Vec<f64> = out
            .iter()
            .map(|o| cpu_ref::measure_shift_x(&out[0], o, h, w, 0.1))
            .collect();
        let (a, b) = cpu_ref::sine_amplitude(&d, f, fs, 30..n);
        a.hypot(b)
    };
    let (m32, m16) = (motion(&full), motion(&half));
    eprintln!(
        "f16 state vs f32: worst PSNR {worst:.1} dB (frames 30-89), magnified amplitude {m16:.4} \
         vs {m32:.4} px ({:+.3} %)",
        100.0 * (m16 / m32 - 1.0)
    );
    assert!(worst >= 40.0, "PSNR {worst}");
    assert!(
        worst < 150.0,
        "f16 output identical to f32: is the f16 path in use?"
    );
    assert!((m16 / m32 - 1.0).abs() < 0.01, "{m16} vs {m32}");

    let mut p = MagnifyParams::new(alpha, (2.0, 4.0), fs);
    p.state_precision = StatePrecision::F16;
    p.temporal = Temporal::Ideal;
    let e = p.validate().unwrap_err().to_string();
    assert!(e.contains("butterworth"), "{e}");
}
