//! Shared test support: the GPU (once per test binary), seeded random data, error measures.
#![allow(dead_code)]

use std::sync::OnceLock;

use phasemag::gpu::Gpu;

/// The GPU for this test binary, or `None` (reported) when there is no adapter. With
/// `PHASEMAG_REQUIRE_GPU=1` a missing adapter fails the test instead of skipping it.
pub fn gpu() -> Option<&'static Gpu> {
    static GPU: OnceLock<Option<Gpu>> = OnceLock::new();
    GPU.get_or_init(|| match Gpu::new() {
        Ok(g) => Some(g),
        Err(e) => {
            if std::env::var("PHASEMAG_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("PHASEMAG_REQUIRE_GPU=1 but no GPU adapter: {e}");
            }
            eprintln!("SKIPPED (no GPU adapter): {e}");
            None
        }
    })
    .as_ref()
}

/// A small seeded generator (PCG-like LCG) giving uniform values in [-0.5, 0.5).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E3779B97F4A7C15) ^ 0xD1B54A32D192ED03)
    }
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
    /// Standard normal sample (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.next() + 0.5;
        let u2 = self.next() + 0.5;
        (-2.0 * (1.0 - u1).ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// Relative L2 error ‖a − b‖ / ‖b‖ of complex vectors.
pub fn rel_l2(a: &[[f32; 2]], b: &[rustfft::num_complex::Complex64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let mut num = 0.0;
    let mut den = 0.0;
    for (x, y) in a.iter().zip(b) {
        let dr = x[0] as f64 - y.re;
        let di = x[1] as f64 - y.im;
        num += dr * dr + di * di;
        den += y.re * y.re + y.im * y.im;
    }
    (num / den.max(1e-300)).sqrt()
}

/// CPU f64 reference of the whole magnification method (the GPU test oracle).
pub mod cpu_ref;

/// The ROI around the synthetic square's path: the square at rest grown by `reach` px along x
/// (half the largest peak-to-peak motion to be tracked) and 8 px on every side, so a tracker
/// sees its edges at every frame.
pub fn square_path_roi(
    sp: &phasemag::video::synth::SynthParams,
    reach: f64,
) -> phasemag::track::Roi {
    let half = sp.box_size / 2.0;
    let (cx, cy) = (sp.width as f64 / 2.0, sp.height as f64 / 2.0);
    phasemag::track::Roi {
        x: (cx - half - reach - 8.0) as usize,
        y: (cy - half - 8.0) as usize,
        w: (sp.box_size + 2.0 * reach + 16.0) as usize,
        h: (sp.box_size + 16.0) as usize,
    }
}
