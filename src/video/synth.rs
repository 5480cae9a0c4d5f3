//! The Table 1 synthetic recording: a dark square moving sinusoidally on a bright background.
//!
//! * Background [`BACKGROUND`] = 0.8, square [`FOREGROUND`] = 0.2 (fractions of full scale), so
//!   16-bit levels are exactly 52428 and 13107 and 8-bit levels exactly 204 and 51.
//! * The square (side `box_size` px) is centred in the frame at rest; at time `t = frame / fps`
//!   it is displaced by `δ(t) = (p2p / 2) · sin(2π · freq · t)` px along x (`Direction::X`), y
//!   (`Direction::Y`) or both axes at once (`Direction::XY`: `dx = dy = δ`, so `p2p` is the
//!   peak-to-peak motion per axis). Pixel `(i, j)` covers `[j, j+1] × [i, i+1]`, so the frame
//!   centre is at `(width/2, height/2)`.
//! * Rendering is exact area coverage: a pixel's value is the integral of the scene over the
//!   pixel (background outside the square, object inside). For the flat square that is
//!   `bg + (fg − bg) · ox · oy` with `ox`, `oy` the overlap lengths of the pixel with the square
//!   along each axis. No supersampling.
//! * Texture (`texture: true`): inside the square the object intensity in object coordinates
//!   `(u, v)` (px from the square's top-left corner, so the texture moves with it) is
//!   `T(u, v) = fg + Σ_m a_m cos(2π u / λx_m + φx_m) cos(2π v / λy_m + φy_m)` with the four terms
//!   of [`TEXTURE_TERMS`] (wavelengths 17–53 px, amplitudes summing to 0.15, so `T ∈
//!   [0.05, 0.35]`). Each term is separable, so its integral over pixel ∩ square is the product
//!   of two closed-form 1-D integrals of a cosine: the textured rendering is exact too.
//! * Background texture (`background_texture: true`): the background is static (frame
//!   coordinates `(x, y)`), `B(x, y) = bg + Σ_m b_m cos(2π x / λx_m + φx_m) cos(2π y / λy_m +
//!   φy_m)` with the four terms of [`BACKGROUND_TERMS`] (wavelengths 13–43 px, amplitudes
//!   summing to 0.1, so `B ∈ [0.7, 0.9]`), integrated exactly over each pixel minus its part
//!   under the square.
//! * Quantisation: level `= x · (2^bits − 1) + σ · N(0, 1)`, rounded to the nearest integer and
//!   clamped to `[0, 2^bits − 1]` (noise is added before quantising; `σ` is in grey levels of the
//!   output depth). 8-bit output is `round(255 x)`: edge pixels take one of 154 levels between
//!   51 and 204, so the sub-pixel position is quantised to about 1/153 px of edge coverage.
//! * Noise is seeded: frame `k` draws from a PCG32 stream `(seed, k)` through Box–Muller, so any
//!   frame can be regenerated alone and a run is reproducible.
//! * `alpha: Some(α)` also renders the ideal magnified recording, motion `(1 + α) δ(t)`, without
//!   noise, for PSNR comparisons (written to `magnified/` by [`write_synth`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use image::ImageFormat;
use serde::Serialize;

use super::writer::{save_raw_u16, write_json, Staging};
use super::{index_error, Limits, SourceInfo};
use crate::error::{Error, Result};
use crate::frame::Frame;

/// Background intensity (fraction of full scale).
pub const BACKGROUND: f64 = 0.8;
/// Intensity of the flat square, and the mean of the textured one.
pub const FOREGROUND: f64 = 0.2;
/// Texture terms `(a, λx px, φx rad, λy px, φy rad)`; see the module docs.
pub const TEXTURE_TERMS: [(f64, f64, f64, f64, f64); 4] = [
    (0.05, 37.0, 0.3, 29.0, 1.1),
    (0.04, 23.0, 2.0, 41.0, 0.4),
    (0.03, 53.0, 4.1, 17.0, 2.7),
    (0.03, 19.0, 5.3, 47.0, 3.9),
];

/// Background texture terms `(b, λx px, φx rad, λy px, φy rad)`; see the module docs.
pub const BACKGROUND_TERMS: [(f64, f64, f64, f64, f64); 4] = [
    (0.03, 31.0, 0.7, 43.0, 2.1),
    (0.03, 13.0, 1.9, 27.0, 0.2),
    (0.02, 43.0, 3.3, 19.0, 4.4),
    (0.02, 21.0, 5.0, 15.0, 1.3),
];

/// Direction of the motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Direction {
    /// Horizontal.
    X,
    /// Vertical.
    Y,
    /// Both axes, `dx = dy = δ(t)`.
    #[cfg_attr(feature = "cli", value(name = "xy"))]
    XY,
}

impl FromStr for Direction {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "x" => Ok(Direction::X),
            "y" => Ok(Direction::Y),
            "xy" => Ok(Direction::XY),
            _ => Err(Error::param(
                "direction",
                format!("{s:?} is not one of x, y, xy"),
            )),
        }
    }
}

/// Parameters of the synthetic recording (defaults: Table 1 of the paper).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SynthParams {
    /// Frame width in pixels (1000).
    pub width: usize,
    /// Frame height in pixels (500).
    pub height: usize,
    /// Side of the square in pixels (220).
    pub box_size: f64,
    /// Peak-to-peak displacement in pixels (5.8).
    pub p2p: f64,
    /// Motion frequency in Hz (5).
    pub freq: f64,
    /// Sampling rate in frames per second (125).
    pub fps: f64,
    /// Number of frames (125).
    pub frames: usize,
    /// Direction of motion (x).
    pub direction: Direction,
    /// Output bit depth, 8 or 16 (16).
    pub bit_depth: u32,
    /// Standard deviation of additive Gaussian noise, in grey levels of the output depth (0).
    pub noise: f64,
    /// Noise seed (0).
    pub seed: u64,
    /// Textured object instead of a flat one (false).
    pub texture: bool,
    /// Textured, static background instead of a flat one (false).
    pub background_texture: bool,
    /// Also render the ideal magnified recording with motion `(1 + α) δ(t)` (none).
    pub alpha: Option<f64>,
}

impl Default for SynthParams {
    fn default() -> Self {
        SynthParams {
            width: 1000,
            height: 500,
            box_size: 220.0,
            p2p: 5.8,
            freq: 5.0,
            fps: 125.0,
            frames: 125,
            direction: Direction::X,
            bit_depth: 16,
            noise: 0.0,
            seed: 0,
            texture: false,
            background_texture: false,
            alpha: None,
        }
    }
}

impl SynthParams {
    /// Check every parameter.
    pub fn validate(&self) -> Result<()> {
        let p = |n: &str, r: String| Err(Error::param(n, r));
        let max = Limits::default().max_frame_pixels;
        if self.width == 0
            || self.height == 0
            || self.width.checked_mul(self.height).is_none_or(|p| p > max)
        {
            return p(
                "width/height",
                format!(
                    "{}×{} px must be non-empty and at most {max} px",
                    self.width, self.height
                ),
            );
        }
        if !(self.box_size.is_finite() && self.box_size > 0.0) {
            return p(
                "box",
                format!("{} must be a positive size in pixels", self.box_size),
            );
        }
        if !(self.p2p.is_finite() && self.p2p >= 0.0) {
            return p("p2p", format!("{} must be ≥ 0 pixels", self.p2p));
        }
        if !self.freq.is_finite() {
            return p("freq", format!("{} is not a frequency in Hz", self.freq));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return p("fps", format!("{} must be a positive frame rate", self.fps));
        }
        if self.frames == 0 {
            return p("frames", "must be at least 1".into());
        }
        if !matches!(self.bit_depth, 8 | 16) {
            return p("bit-depth", format!("{} must be 8 or 16", self.bit_depth));
        }
        if !(self.noise.is_finite() && self.noise >= 0.0) {
            return p("noise", format!("{} must be ≥ 0 grey levels", self.noise));
        }
        if let Some(a) = self.alpha {
            if !(a.is_finite() && a >= 0.0) {
                return p("alpha", format!("{a} must be ≥ 0"));
            }
        }
        Ok(())
    }

    /// Time of frame `k` in seconds.
    pub fn time(&self, frame: usize) -> f64 {
        frame as f64 / self.fps
    }

    /// Displacement `(dx, dy)` in pixels at time `t` seconds with the motion scaled by `scale`.
    pub fn displacement(&self, t: f64, scale: f64) -> (f64, f64) {
        let d = scale * 0.5 * self.p2p * (2.0 * std::f64::consts::PI * self.freq * t).sin();
        match self.direction {
            Direction::X => (d, 0.0),
            Direction::Y => (0.0, d),
            Direction::XY => (d, d),
        }
    }

    fn max_level(&self) -> f64 {
        ((1u32 << self.bit_depth) - 1) as f64
    }
}

/// Ground truth: `(frame, time_s, dx_px, dy_px)` for every frame.
pub fn truth(params: &SynthParams) -> Vec<(usize, f64, f64, f64)> {
    truth_scaled(params, 1.0)
}

fn truth_scaled(params: &SynthParams, scale: f64) -> Vec<(usize, f64, f64, f64)> {
    (0..params.frames)
        .map(|k| {
            let t = params.time(k);
            let (dx, dy) = params.displacement(t, scale);
            (k, t, dx, dy)
        })
        .collect()
}

/// Overlap lengths of `[a, b]` with each pixel `[j, j+1]`, `j = 0..n`.
fn overlaps(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|j| {
            let j = j as f64;
            (b.min(j + 1.0) - a.max(j)).max(0.0)
        })
        .collect()
}

/// `∫ cos(2π (x − origin) / λ + φ) dx` over `[a, b] ∩ [j, j+1]` for each pixel `j`.
fn cos_integrals(a: f64, b: f64, n: usize, origin: f64, lambda: f64, phi: f64) -> Vec<f64> {
    let k = 2.0 * std::f64::consts::PI / lambda;
    (0..n)
        .map(|j| {
            let (lo, hi) = (a.max(j as f64), b.min(j as f64 + 1.0));
            if hi <= lo {
                0.0
            } else {
                ((k * (hi - origin) + phi).sin() - (k * (lo - origin) + phi).sin()) / k
            }
        })
        .collect()
}

/// The exact (unquantised, noise-free) frame at time `t` seconds: values in `[0, 1]`.
pub fn render_frame(params: &SynthParams, t: f64) -> Frame {
    render_scaled(params, t, 1.0)
}

/// Like [`render_frame`] with the motion scaled by `scale` (`1 + α` for the ideal magnified
/// recording).
pub fn render_scaled(params: &SynthParams, t: f64, scale: f64) -> Frame {
    let (w, h) = (params.width, params.height);
    let (dx, dy) = params.displacement(t, scale);
    let half = params.box_size / 2.0;
    let (x0, x1) = (w as f64 / 2.0 + dx - half, w as f64 / 2.0 + dx + half);
    let (y0, y1) = (h as f64 / 2.0 + dy - half, h as f64 / 2.0 + dy + half);
    let ox = overlaps(x0, x1, w);
    let oy = overlaps(y0, y1, h);
    let terms: Vec<(f64, Vec<f64>, Vec<f64>)> = if params.texture {
        TEXTURE_TERMS
            .iter()
            .map(|&(a, lx, px, ly, py)| {
                (
                    a,
                    cos_integrals(x0, x1, w, x0, lx, px),
                    cos_integrals(y0, y1, h, y0, ly, py),
                )
            })
            .collect()
    } else {
        Vec::new()
    };
    // Background terms: (b, over each whole pixel x, y, over pixel ∩ square x, y).
    type Bg = (f64, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);
    let bg: Vec<Bg> = if params.background_texture {
        BACKGROUND_TERMS
            .iter()
            .map(|&(b, lx, px, ly, py)| {
                (
                    b,
                    cos_integrals(0.0, w as f64, w, 0.0, lx, px),
                    cos_integrals(0.0, h as f64, h, 0.0, ly, py),
                    cos_integrals(x0, x1, w, 0.0, lx, px),
                    cos_integrals(y0, y1, h, 0.0, ly, py),
                )
            })
            .collect()
    } else {
        Vec::new()
    };
    let mut data = Vec::with_capacity(w * h);
    for i in 0..h {
        for j in 0..w {
            let cov = ox[j] * oy[i];
            let mut v = BACKGROUND + (FOREGROUND - BACKGROUND) * cov;
            if cov > 0.0 {
                for (a, cx, cy) in &terms {
                    v += a * cx[j] * cy[i];
                }
            }
            for (b, fx, fy, sx, sy) in &bg {
                v += b * (fx[j] * fy[i] - sx[j] * sy[i]);
            }
            data.push(v as f32);
        }
    }
    Frame::grey(w, h, data)
}

/// Integer levels (`0 ..= 2^bits − 1`) of frame `index` with noise from stream `(seed, index)`
/// when `noisy`.
fn levels(params: &SynthParams, index: usize, scale: f64, noisy: bool) -> Vec<u16> {
    let exact = render_scaled(params, params.time(index), scale);
    let max = params.max_level();
    let mut rng = Pcg32::new(params.seed, index as u64);
    let sigma = if noisy { params.noise } else { 0.0 };
    exact
        .data
        .iter()
        .map(|&x| {
            let mut l = x as f64 * max;
            if sigma > 0.0 {
                l += sigma * rng.gaussian();
            }
            l.round().clamp(0.0, max) as u16
        })
        .collect()
}

/// A synthetic recording generated in memory, frame by frame (quantised and noisy exactly as
/// [`write_synth`] writes it).
pub struct SynthSource {
    params: SynthParams,
    info: SourceInfo,
    scale: f64,
    noisy: bool,
}

impl SynthSource {
    /// The recording described by `params`.
    pub fn new(params: &SynthParams) -> Result<Self> {
        Self::with_scale(params, 1.0, true)
    }

    /// The ideal magnified recording, motion `(1 + alpha) δ(t)`, without noise.
    pub fn magnified(params: &SynthParams, alpha: f64) -> Result<Self> {
        if !(alpha.is_finite() && alpha >= 0.0) {
            return Err(Error::param("alpha", format!("{alpha} must be ≥ 0")));
        }
        Self::with_scale(params, 1.0 + alpha, false)
    }

    fn with_scale(params: &SynthParams, scale: f64, noisy: bool) -> Result<Self> {
        params.validate()?;
        let mut info = SourceInfo::new(
            "synthetic",
            params.width,
            params.height,
            params.frames,
            params.bit_depth,
        );
        info.fps = Some(params.fps);
        info.record_fps = Some(params.fps);
        Ok(SynthSource {
            params: params.clone(),
            info,
            scale,
            noisy,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &SynthParams {
        &self.params
    }
}

impl super::FrameSource for SynthSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        if index >= self.params.frames {
            return Err(index_error(&self.info, index));
        }
        let max = self.params.max_level() as f32;
        let data = levels(&self.params, index, self.scale, self.noisy)
            .into_iter()
            .map(|l| l as f32 / max)
            .collect();
        Ok(Frame::grey(self.params.width, self.params.height, data))
    }
}

/// Write the recording to `dir`: `frame_000000.png`, … (8 or 16-bit grey), `truth.csv`
/// (`frame,time_s,dx_px,dy_px`), `meta.json` (`fps` and every parameter) and, with `alpha`, the
/// ideal magnified recording in `dir/magnified/` (same layout). `dir` appears only when complete.
pub fn write_synth(dir: &Path, params: &SynthParams) -> Result<PathBuf> {
    params.validate()?;
    let stage = Staging::new(dir, true)?;
    write_set(stage.path(), params, 1.0, true)?;
    if let Some(alpha) = params.alpha {
        let sub = stage.path().join("magnified");
        std::fs::create_dir(&sub).map_err(|e| Error::io(&sub, e))?;
        write_set(&sub, params, 1.0 + alpha, false)?;
    }
    stage.commit()
}

fn write_set(dir: &Path, params: &SynthParams, scale: f64, noisy: bool) -> Result<()> {
    for k in 0..params.frames {
        let lv = levels(params, k, scale, noisy);
        let path = dir.join(format!("frame_{k:06}.png"));
        if params.bit_depth == 8 {
            let px: Vec<u8> = lv.iter().map(|&l| l as u8).collect();
            image::ImageBuffer::<image::Luma<u8>, _>::from_raw(
                params.width as u32,
                params.height as u32,
                px,
            )
            .ok_or_else(|| Error::param("width/height", "frame buffer size mismatch"))?
            .save_with_format(&path, ImageFormat::Png)
            .map_err(|e| Error::input(&path, format!("cannot encode image: {e}")))?;
        } else {
            save_raw_u16(&path, params.width, params.height, 1, lv, ImageFormat::Png)?;
        }
    }
    let mut csv = String::from("frame,time_s,dx_px,dy_px\n");
    for (k, t, dx, dy) in truth_scaled(params, scale) {
        let _ = writeln!(csv, "{k},{t},{dx},{dy}");
    }
    let csv_path = dir.join("truth.csv");
    std::fs::write(&csv_path, csv).map_err(|e| Error::io(&csv_path, e))?;
    let mut meta = serde_json::to_value(params)
        .map_err(|e| Error::param("synth", format!("cannot serialise parameters: {e}")))?;
    if let Some(m) = meta.as_object_mut() {
        m.insert("generator".into(), "phasemag synth".into());
        m.insert("foreground".into(), FOREGROUND.into());
        m.insert("background".into(), BACKGROUND.into());
        m.insert("motion_scale".into(), scale.into());
        m.insert("noisy".into(), (noisy && params.noise > 0.0).into());
    }
    write_json(&dir.join("meta.json"), &meta)
}

/// PCG32 (XSH RR) random generator with a Box–Muller Gaussian.
pub struct Pcg32 {
    state: u64,
    inc: u64,
    spare: Option<f64>,
}

impl Pcg32 {
    const MUL: u64 = 6364136223846793005;

    /// Generator for `seed` on stream `stream` (streams are independent sequences).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut r = Pcg32 {
            state: 0,
            inc: (stream << 1) | 1,
            spare: None,
        };
        r.next_u32();
        r.state = r.state.wrapping_add(seed);
        r.next_u32();
        r
    }

    /// Next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(Self::MUL).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        let hi = (self.next_u32() >> 5) as u64; // 27 bits
        let lo = (self.next_u32() >> 6) as u64; // 26 bits
        ((hi << 26) | lo) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal sample (Box–Muller; the second value of each pair is kept for the next
    /// call).
    pub fn gaussian(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let a = 2.0 * std::f64::consts::PI * u2;
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}
