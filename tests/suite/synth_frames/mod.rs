//! Synthetic frames rendered with exact area coverage (shared by the tracking tests).
#![allow(dead_code)]

use phasemag::frame::Frame;

/// Length of the overlap of `[a, b]` with pixel `k`'s footprint `[k − 0.5, k + 0.5]` (pixel
/// centres at integers, as the trackers assume).
pub fn overlap(a: f64, b: f64, k: usize) -> f64 {
    let (lo, hi) = (k as f64 - 0.5, k as f64 + 0.5);
    (b.min(hi) - a.max(lo)).max(0.0)
}

/// Adds `value · coverage` of the rectangle `[x0, x0+w] × [y0, y0+h]` (px) to `img`; coverage is
/// the exact area of the pixel inside the rectangle (separable: overlap in x × overlap in y).
pub fn add_rect(img: &mut [f32], width: usize, height: usize, r: [f64; 4], value: f64) {
    let [x0, y0, w, h] = r;
    let cx0 = (x0 - 0.5).floor().max(0.0) as usize;
    let cx1 = ((x0 + w + 0.5).ceil() as usize).min(width - 1);
    let cy0 = (y0 - 0.5).floor().max(0.0) as usize;
    let cy1 = ((y0 + h + 0.5).ceil() as usize).min(height - 1);
    let ox: Vec<f64> = (cx0..=cx1).map(|k| overlap(x0, x0 + w, k)).collect();
    for y in cy0..=cy1 {
        let oy = overlap(y0, y0 + h, y);
        if oy == 0.0 {
            continue;
        }
        for (i, x) in (cx0..=cx1).enumerate() {
            img[y * width + x] += (value * oy * ox[i]) as f32;
        }
    }
}

/// Scene: a dark square of side `size` on a 0.8 background, optionally textured.
#[derive(Clone, Copy, Debug)]
pub struct Scene {
    pub width: usize,
    pub height: usize,
    pub size: f64,
    /// Top-left corner of the square at rest (px, continuous: pixel centres at integers).
    pub x0: f64,
    pub y0: f64,
    pub textured: bool,
    /// Gaussian noise σ on the [0, 1] scale (0: none).
    pub noise: f64,
}

impl Scene {
    /// Table 1-like reduced scene: 500×250 frame, 220 px box near the centre.
    pub fn reduced() -> Self {
        Scene {
            width: 500,
            height: 250,
            size: 220.0,
            x0: 140.3,
            y0: 14.6,
            textured: false,
            noise: 0.0,
        }
    }

    /// The full Table 1 scene: 1000×500 frame, 220 px box.
    pub fn table1() -> Self {
        Scene {
            width: 1000,
            height: 500,
            size: 220.0,
            x0: 390.3,
            y0: 140.6,
            textured: false,
            noise: 0.0,
        }
    }

    /// Renders the square displaced by (dx, dy) px; `seed` picks the noise field.
    pub fn render(&self, dx: f64, dy: f64, seed: u64) -> Frame {
        let (w, h) = (self.width, self.height);
        let mut img = vec![0.8f32; w * h];
        let (x0, y0) = (self.x0 + dx, self.y0 + dy);
        // The square at 0.2.
        add_rect(&mut img, w, h, [x0, y0, self.size, self.size], -0.6);
        if self.textured {
            // 10×10 cells, each brightened by a pseudo-random 0..0.25 (object stays in 0.2..0.45).
            let cell = self.size / 10.0;
            for cy in 0..10 {
                for cx in 0..10 {
                    let hsh = (cx * 7919 + cy * 104729 + 13) % 97;
                    let v = 0.25 * hsh as f64 / 96.0;
                    add_rect(
                        &mut img,
                        w,
                        h,
                        [x0 + cx as f64 * cell, y0 + cy as f64 * cell, cell, cell],
                        v,
                    );
                }
            }
        }
        if self.noise > 0.0 {
            let mut rng = Rng::new(seed);
            for v in img.iter_mut() {
                *v += (self.noise * rng.gauss()) as f32;
            }
        }
        Frame::grey(w, h, img)
    }
}

/// Table 1 motion: p2p 5.8 px, 5 Hz at 125 fps: `2.9 · sin(2π·5·n/125 + phase)` px.
pub fn motion(n: usize, phase: f64) -> f64 {
    2.9 * (std::f64::consts::TAU * 5.0 * n as f64 / 125.0 + phase).sin()
}

/// SplitMix64 + Box-Muller, deterministic.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E3779B97F4A7C15) ^ 0xD1B54A32D192ED03)
    }
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    pub fn gauss(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// Peak-to-peak error and RMS error of a measured history against the truth (px).
pub fn errors(measured: &[f64], truth: &[f64]) -> (f64, f64) {
    let p2p = |v: &[f64]| {
        v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - v.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    let rms = (measured
        .iter()
        .zip(truth)
        .map(|(m, t)| (m - t) * (m - t))
        .sum::<f64>()
        / truth.len() as f64)
        .sqrt();
    ((p2p(measured) - p2p(truth)).abs(), rms)
}
