//! A synthetic cantilever for modal analysis: a bright bar on a textured background whose
//! deflection is the sum of analytic bending modes driven by white noise, plus camera noise.
//!
//! * **Geometry.** The bar is clamped at `x₀ = 0.1 W` and free at `x₀ + L`, `L = 0.8 W`; at rest
//!   its centre line is at `y = H/2` and its thickness is `b = max(8, H/4)` px.
//! * **Deflection.** `v(x, t) = Σ_m a_m q_m(t) φ_m(ξ)`, `ξ = (x − x₀)/L ∈ [0, 1]`, vertical (down
//!   positive), with the clamped-free Euler–Bernoulli shapes
//!   `φ_m(ξ) = [cosh βξ − cos βξ − σ (sinh βξ − sin βξ)] / 2`, `β = β_m` (1.8751, 4.6941, 7.8548),
//!   `σ = (cosh β + cos β)/(sinh β + sin β)`, so `|φ_m(1)| = 1`: `a_m` is mode m's RMS tip
//!   deflection in px.
//! * **Modal coordinates.** `q_m` is the response of a single-degree-of-freedom oscillator
//!   (natural frequency `f_m`, damping ratio `ζ_m`) to Gaussian white noise, by the exact
//!   impulse-invariant recursion `q[k] = 2 e^{−ζωΔ} cos(ω_dΔ) q[k−1] − e^{−2ζωΔ} q[k−2] + e[k−1]`,
//!   `Δ = 1/fps`, `ω_d = ω√(1−ζ²)`, started 4 decay times early so it is stationary, and scaled
//!   to unit RMS over the clip. The frequencies are chosen by the user (defaults between Welch
//!   lines of the default segment), not tied to the beam's `β_m²` ratios ("cantilever-like").
//! * **Rendering.** Column `j` takes `v` at its centre; a pixel's value is the exact vertical
//!   area coverage of the bar, `I = (1 − c) B(x, y) + c T(x, y − v)`, with the static background
//!   `B = 0.3 + Σ 0.04 cos(2πx/λx + φx) cos(2πy/λy + φy)` (four terms) and the bar's own texture
//!   `T = 0.85 + 0.05 cos(2π x / 23) cos(2π (y − v) / 11)` moving with it. Gaussian camera noise
//!   `σ` (grey levels of 16 bits) is added per frame from a seeded PCG32 stream; 16-bit levels.
//! * Frames are rendered on demand (a [`FrameSource`]) or written as 16-bit PNGs with
//!   `truth.csv` (the modal coordinates) and `modes.json` (frequencies, damping, shapes).

use std::f64::consts::PI;
use std::path::Path;

use serde::Serialize;

use super::synth::Pcg32;
use super::{index_error, FrameSource, SourceInfo};
use crate::error::{Error, Result};
use crate::frame::Frame;

/// `β_m L` of the first three clamped-free bending modes.
pub const BETA: [f64; 3] = [
    1.875_104_068_711_961,
    4.694_091_132_974_175,
    7.854_757_438_237_613,
];

/// One mode of the synthetic.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SynthMode {
    /// Natural frequency, Hz.
    pub frequency_hz: f64,
    /// Damping ratio.
    pub damping: f64,
    /// RMS tip deflection, px.
    pub rms_tip_px: f64,
}

/// Parameters of the cantilever synthetic.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CantileverParams {
    /// Frame width, px (256).
    pub width: usize,
    /// Frame height, px (96).
    pub height: usize,
    /// Frames (2000).
    pub frames: usize,
    /// Frame rate, frames/s (100).
    pub fps: f64,
    /// Modes (15.3, 27.5 and 41.1 Hz at 2 % damping, RMS tips 0.5, 0.35, 0.25 px).
    pub modes: Vec<SynthMode>,
    /// Camera noise, grey levels of 16 bits (60).
    pub noise: f64,
    /// Seed (0).
    pub seed: u64,
}

impl Default for CantileverParams {
    fn default() -> Self {
        let m = |f, a| SynthMode {
            frequency_hz: f,
            damping: 0.02,
            rms_tip_px: a,
        };
        CantileverParams {
            width: 256,
            height: 96,
            frames: 2000,
            fps: 100.0,
            modes: vec![m(15.3, 0.5), m(27.5, 0.35), m(41.1, 0.25)],
            noise: 60.0,
            seed: 0,
        }
    }
}

/// The mode shape `φ_m(ξ)` (unit tip magnitude), `m` 0-based.
pub fn shape(m: usize, xi: f64) -> f64 {
    let b = BETA[m];
    let s = (b.cosh() + b.cos()) / (b.sinh() + b.sin());
    let x = b * xi;
    0.5 * ((x.cosh() - x.cos()) - s * (x.sinh() - x.sin()))
}

/// The synthetic as a frame source.
pub struct Cantilever {
    p: CantileverParams,
    info: SourceInfo,
    /// Modal coordinates, `q[m][k]`, unit RMS.
    q: Vec<Vec<f64>>,
    background: Vec<f64>,
}

impl Cantilever {
    /// Check the parameters and simulate the modal coordinates.
    pub fn new(p: CantileverParams) -> Result<Self> {
        if p.width < 32 || p.height < 24 || p.width * p.height > 1 << 24 {
            return Err(Error::param(
                "width/height",
                format!(
                    "{}×{} px: give at least 32×24 and at most 16 Mpx",
                    p.width, p.height
                ),
            ));
        }
        if p.frames < 8 || !(p.fps.is_finite() && p.fps > 0.0) {
            return Err(Error::param(
                "frames/fps",
                "give at least 8 frames and a positive frame rate",
            ));
        }
        if p.modes.is_empty() || p.modes.len() > BETA.len() {
            return Err(Error::param(
                "modes",
                format!("give 1 to {} modes", BETA.len()),
            ));
        }
        for m in &p.modes {
            if !(m.frequency_hz > 0.0
                && m.frequency_hz < 0.5 * p.fps
                && m.damping > 0.0
                && m.damping < 0.5
                && m.rms_tip_px >= 0.0)
            {
                return Err(Error::param("modes", format!("{m:?}: frequency must lie in (0, fps/2), damping in (0, 0.5), amplitude ≥ 0")));
            }
        }
        if !(p.noise.is_finite() && p.noise >= 0.0) {
            return Err(Error::param("noise", "must be ≥ 0 grey levels"));
        }
        let dt = 1.0 / p.fps;
        let q = p
            .modes
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let w = 2.0 * PI * m.frequency_hz;
                let wd = w * (1.0 - m.damping * m.damping).sqrt();
                let r = (-m.damping * w * dt).exp();
                let (a1, a2) = (2.0 * r * (wd * dt).cos(), -r * r);
                let warm = (4.0 / (m.damping * w * dt)).ceil() as usize;
                let mut rng = Pcg32::new(p.seed, 1000 + i as u64);
                let (mut y1, mut y2, mut e1) = (0.0, 0.0, 0.0);
                let mut out = Vec::with_capacity(p.frames);
                for k in 0..warm + p.frames {
                    let y = a1 * y1 + a2 * y2 + e1;
                    e1 = rng.gaussian();
                    y2 = y1;
                    y1 = y;
                    if k >= warm {
                        out.push(y);
                    }
                }
                let rms = (out.iter().map(|v| v * v).sum::<f64>() / out.len() as f64).sqrt();
                out.iter().map(|v| v / rms).collect()
            })
            .collect();
        let (w, h) = (p.width, p.height);
        const BG: [(f64, f64, f64, f64); 4] = [
            (13.0, 0.4, 9.0, 1.3),
            (7.0, 2.1, 17.0, 0.2),
            (29.0, 4.4, 5.0, 2.9),
            (5.0, 1.0, 31.0, 5.1),
        ];
        let background = (0..h)
            .flat_map(|i| {
                (0..w).map(move |j| {
                    let (x, y) = (j as f64 + 0.5, i as f64 + 0.5);
                    0.3 + BG
                        .iter()
                        .map(|&(lx, px, ly, py)| {
                            0.04 * (2.0 * PI * x / lx + px).cos() * (2.0 * PI * y / ly + py).cos()
                        })
                        .sum::<f64>()
                })
            })
            .collect();
        let mut info = SourceInfo::new("synthetic", w, h, p.frames, 16);
        info.fps = Some(p.fps);
        info.record_fps = Some(p.fps);
        Ok(Cantilever {
            p,
            info,
            q,
            background,
        })
    }

    /// Clamp position and length of the bar, px.
    pub fn span(&self) -> (f64, f64) {
        (0.1 * self.p.width as f64, 0.8 * self.p.width as f64)
    }

    /// Bar thickness, px.
    pub fn thickness(&self) -> f64 {
        (self.p.height as f64 / 4.0).max(8.0)
    }

    /// The parameters.
    pub fn params(&self) -> &CantileverParams {
        &self.p
    }

    /// Modal coordinate `m` (unit RMS) at frame `k`.
    pub fn coordinate(&self, m: usize, k: usize) -> f64 {
        self.q[m][k]
    }

    /// The true vertical shape of mode `m` at `x` px (RMS tip amplitude × φ; 0 off the bar).
    pub fn true_shape(&self, m: usize, x: f64) -> f64 {
        let (x0, l) = self.span();
        let xi = (x - x0) / l;
        if (0.0..=1.0).contains(&xi) {
            self.p.modes[m].rms_tip_px * shape(m, xi)
        } else {
            0.0
        }
    }

    /// Deflection at `x` px in frame `k`, px (down positive).
    pub fn deflection(&self, x: f64, k: usize) -> f64 {
        (0..self.p.modes.len())
            .map(|m| self.true_shape(m, x) * self.q[m][k])
            .sum()
    }
}

impl FrameSource for Cantilever {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        if index >= self.p.frames {
            return Err(index_error(&self.info, index));
        }
        let (w, h) = (self.p.width, self.p.height);
        let (x0, l) = self.span();
        let b = self.thickness();
        let yc = h as f64 / 2.0;
        let mut rng = Pcg32::new(self.p.seed, index as u64);
        let sigma = self.p.noise / 65535.0;
        let mut data = vec![0.0f32; w * h];
        for j in 0..w {
            let x = j as f64 + 0.5;
            let on = x >= x0 && x <= x0 + l;
            let v = if on { self.deflection(x, index) } else { 0.0 };
            let (top, bot) = (yc - b / 2.0 + v, yc + b / 2.0 + v);
            for i in 0..h {
                let bg = self.background[i * w + j];
                let c = if on {
                    ((bot.min(i as f64 + 1.0)) - top.max(i as f64)).max(0.0)
                } else {
                    0.0
                };
                let y = i as f64 + 0.5;
                let t =
                    0.85 + 0.05 * (2.0 * PI * x / 23.0).cos() * (2.0 * PI * (y - v) / 11.0).cos();
                let mut val = (1.0 - c) * bg + c * t;
                if sigma > 0.0 {
                    val += sigma * rng.gaussian();
                }
                let lv = (val * 65535.0).round().clamp(0.0, 65535.0);
                data[i * w + j] = (lv / 65535.0) as f32;
            }
        }
        Ok(Frame::grey(w, h, data))
    }
}

/// Write the synthetic to `dir` as 16-bit PNGs `frame_000000.png …` with `truth.csv`
/// (`frame,time_s,q1,…`: unit-RMS modal coordinates) and `meta.json` (the parameters and the
/// geometry); the folder appears complete or not at all.
pub fn write_cantilever(dir: &Path, p: &CantileverParams) -> Result<()> {
    use std::fmt::Write as _;
    let mut src = Cantilever::new(p.clone())?;
    let staging = super::writer::Staging::new(dir, true)?;
    let out = staging.path().to_path_buf();
    let digits = 6;
    for k in 0..p.frames {
        let f = src.read_frame(k)?;
        let lv: Vec<u16> = f
            .data
            .iter()
            .map(|v| (v * 65535.0).round() as u16)
            .collect();
        super::writer::save_raw_u16(
            &out.join(format!("frame_{k:0digits$}.png")),
            p.width,
            p.height,
            1,
            lv,
            image::ImageFormat::Png,
        )?;
    }
    let mut csv = String::from("frame,time_s");
    for m in 0..p.modes.len() {
        let _ = write!(csv, ",q{}", m + 1);
    }
    csv.push('\n');
    for k in 0..p.frames {
        let _ = write!(csv, "{k},{}", k as f64 / p.fps);
        for m in 0..p.modes.len() {
            let _ = write!(csv, ",{}", src.coordinate(m, k));
        }
        csv.push('\n');
    }
    crate::util::write_atomic(&out.join("truth.csv"), csv.as_bytes())?;
    let (x0, l) = src.span();
    let meta = serde_json::json!({
        "generator": "phasemag synth-cantilever",
        "fps": p.fps,
        "params": p,
        "clamp_x_px": x0,
        "length_px": l,
        "thickness_px": src.thickness(),
        "centre_y_px": p.height as f64 / 2.0,
        "beta": BETA,
    });
    super::writer::write_json(&out.join("meta.json"), &meta)?;
    staging.commit()?;
    Ok(())
}
