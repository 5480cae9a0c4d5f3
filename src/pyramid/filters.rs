//! Filter design for the complex steerable pyramid, pure f64 (algorithm.md §1).
//!
//! Everything here lives on the **centred** (fft-shifted) spectrum of an `H×W` frame: DC sits
//! at row `H/2`, column `W/2` (integer division, 0-based), row-major storage.
//!
//! # Units
//! * Normalised radial frequency `rad`: 1 is the Nyquist frequency (0.5 cycles/px); the grid
//!   uses `x = (c - W/2) / (W/2)` and `y = (r - H/2) / (H/2)` with `W/2`, `H/2` in the divisor
//!   taken as real numbers (so `x = 2·(cycles/px)` exactly, also for odd sizes, as in the
//!   reference code of Wadhwa et al.) and the integer DC index in the numerator.
//! * `angle = atan2(y, x)` in radians, `y` growing with the row index.
//! * Transition widths `t` in octaves; [`BandFilter::centre_frequency`] in cycles/px.
//!
//! # Banks
//! * [`Pyramid::Octave`]: boundaries `b_i = 2^-i`, `t = 1`, K = 4.
//! * [`Pyramid::HalfOctave`]: `b_i = 2^(-i/2)`, `t = 0.75`, K = 8. Does not tile exactly (radial
//!   gain up to ≈1.0045), as the reference code.
//! * [`Pyramid::QuarterOctave`], [`Pyramid::SmoothHalfOctave`]: smooth cos⁶ windows in warped log
//!   radius, 4 resp. 2 windows per octave, K = 8.
//!
//! Filters of a bank, in order: high-pass residual; for each level (fine to coarse) one band per
//! orientation; low-pass residual. Each band is one-sided in angle (analytic sub-band); the
//! angular factor is `sqrt(c_K) cos(a)^(K-1)` (= `A_k / 2` of algorithm.md) so that
//! `hi² + Σ_bands (|F(ω)|² + |F(-ω)|²) + lo² = 1` for a tiling bank.
//!
//! # Conventions beyond algorithm.md (documented decisions)
//! * `hi` is set to exactly 0 where `log2(rad/b) <= -t` (the formula's `|cos(-π/2)|` would give
//!   6e-17 in floating point); band supports are then exact (threshold `> 0`).
//! * **DC belongs to the low-pass residual**: at DC every band and the high-pass are 0 and the
//!   low-pass is 1. At the reference depth this changes nothing (every band is already exactly 0
//!   at DC). For deeper pyramids ([`Depth::Levels`], [`Depth::Max`]) the rule "DC rad = left
//!   neighbour" would otherwise put DC into the coarsest bands (one-sided, with gain ≠ 1 once
//!   folded), so a flat frame would not survive collapse(build(x)).
//! * Smooth banks: the low-pass box half-size is `ceil((centre + 0.5) / 4)` per axis with
//!   `centre = dim/2 + 1` (MATLAB's 1-based centre index `ceil((dim + 0.5)/2)`); the box spans
//!   `DC - half ..= DC + half`. Negative arguments of the residual square roots (rounding) are
//!   clamped to 0.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Where the engine's band crops sit in the spectrum ([`FilterBank::one_sided`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Crops {
    /// Every band on a crop symmetric about DC (the reference method).
    Symmetric,
    /// The largest levels' bands on the bounding boxes of their own supports, in four groups
    /// per level (about 0.7 of their coefficients).
    OneSided,
}

impl std::str::FromStr for Crops {
    type Err = Error;
    /// Crops by their command-line name (`one-sided`, `symmetric`).
    fn from_str(s: &str) -> Result<Self> {
        match s.trim() {
            "one-sided" => Ok(Crops::OneSided),
            "symmetric" => Ok(Crops::Symmetric),
            other => Err(Error::param(
                "crops",
                format!("{other:?}: use one-sided or symmetric"),
            )),
        }
    }
}

/// Which filter bank.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Pyramid {
    /// Octave bandwidth, `t = 1` octave, 4 orientations by default. Tiles exactly.
    Octave,
    /// Half-octave spacing, `t = 0.75` octaves, 8 orientations by default (reference default).
    HalfOctave,
    /// Smooth cos⁶ windows, 4 per octave, 8 orientations by default.
    QuarterOctave,
    /// Smooth cos⁶ windows, 2 per octave, 8 orientations by default.
    SmoothHalfOctave,
}

impl Pyramid {
    /// Default number of orientations K.
    pub fn default_orientations(self) -> usize {
        match self {
            Pyramid::Octave => 4,
            _ => 8,
        }
    }

    /// Name as on the command line (`octave`, `half-octave`, …).
    pub fn name(self) -> &'static str {
        match self {
            Pyramid::Octave => "octave",
            Pyramid::HalfOctave => "half-octave",
            Pyramid::QuarterOctave => "quarter-octave",
            Pyramid::SmoothHalfOctave => "smooth-half-octave",
        }
    }

    /// Number of band levels for a pyramid of height `ht` (octaves):
    /// `ht`, `2·ht`, `4·ht`, `2·ht`.
    pub fn levels_for_height(self, ht: usize) -> usize {
        match self {
            Pyramid::Octave => ht,
            Pyramid::HalfOctave | Pyramid::SmoothHalfOctave => 2 * ht,
            Pyramid::QuarterOctave => 4 * ht,
        }
    }

    fn is_smooth(self) -> bool {
        matches!(self, Pyramid::QuarterOctave | Pyramid::SmoothHalfOctave)
    }

    /// Smooth banks: windows per octave F.
    fn filters_per_octave(self) -> usize {
        match self {
            Pyramid::QuarterOctave => 4,
            Pyramid::SmoothHalfOctave => 2,
            _ => 0,
        }
    }
}

/// Pyramid height (in octaves, the `ht` of algorithm.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Depth {
    /// The reference rule `ht = floor(log2(min(H, W))) - 2`.
    #[default]
    Reference,
    /// Explicit `ht` (octaves); may exceed the reference rule as long as every band keeps at
    /// least one non-zero coefficient (besides DC), else [`FilterBank::new`] fails.
    Levels(usize),
    /// The reference rule plus this many octaves (`+N` on the command line); the frame may need
    /// padding ([`crate::pyramid::pad`]) for the coarsest bands to keep support.
    Extra(usize),
    /// The largest `ht` for which every band keeps support.
    Max,
    /// The default of the command line, chosen by measurement (issue 9, docs/fidelity.md):
    /// the reference rule plus [`AUTO_EXTRA_OCTAVES`] octaves, capped at [`Depth::Max`] of the
    /// grid. On the Table 1 synthetic it brings ψ from 1.07-1.46 (reference depth) to
    /// 0.92-1.20 depending on bank and tracker, and to 1.000 with phase-based tracking.
    Auto,
}

/// Octaves [`Depth::Auto`] adds to the reference rule.
pub const AUTO_EXTRA_OCTAVES: usize = 2;

impl std::str::FromStr for Pyramid {
    type Err = Error;
    /// A bank by its command-line name (`octave`, `half-octave`, …).
    fn from_str(s: &str) -> Result<Self> {
        [
            Pyramid::Octave,
            Pyramid::HalfOctave,
            Pyramid::QuarterOctave,
            Pyramid::SmoothHalfOctave,
        ]
        .into_iter()
        .find(|p| p.name() == s.trim())
        .ok_or_else(|| {
            Error::param(
                "pyramid",
                format!(
                    "unknown bank {s:?}: use octave, half-octave, quarter-octave or \
                     smooth-half-octave"
                ),
            )
        })
    }
}

impl std::str::FromStr for Depth {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let s = s.trim();
        match s {
            "auto" => Ok(Depth::Auto),
            "reference" | "ref" => Ok(Depth::Reference),
            "max" => Ok(Depth::Max),
            _ => {
                let bad = || {
                    Error::param(
                        "depth",
                        format!(
                            "expected auto, ref, max, a number of octaves (6) or extra octaves \
                             over the reference rule (+2), got {s:?}"
                        ),
                    )
                };
                if let Some(extra) = s.strip_prefix('+').or_else(|| s.strip_prefix("ref+")) {
                    extra.parse().map(Depth::Extra).map_err(|_| bad())
                } else {
                    s.parse().map(Depth::Levels).map_err(|_| bad())
                }
            }
        }
    }
}

impl std::fmt::Display for Depth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Depth::Reference => write!(f, "ref"),
            Depth::Levels(n) => write!(f, "{n}"),
            Depth::Extra(n) => write!(f, "ref+{n}"),
            Depth::Max => write!(f, "max"),
            Depth::Auto => write!(f, "auto"),
        }
    }
}

/// How frames are extended before the pyramid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PadMode {
    /// No padding (the reference method: the frame is periodic).
    #[default]
    None,
    /// Zeros outside the frame.
    Zero,
    /// Half-sample symmetric reflection (`dcba|abcd|dcba`).
    Reflect,
    /// The edge pixel repeated (`aaaa|abcd|dddd`).
    Replicate,
}

impl PadMode {
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PadMode::None => "none",
            PadMode::Zero => "zero",
            PadMode::Reflect => "reflect",
            PadMode::Replicate => "replicate",
        }
    }

    pub(super) fn code(self) -> u32 {
        match self {
            PadMode::None => 0,
            PadMode::Zero => 1,
            PadMode::Reflect => 2,
            PadMode::Replicate => 3,
        }
    }
}

impl std::str::FromStr for PadMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim() {
            "none" => Ok(PadMode::None),
            "zero" => Ok(PadMode::Zero),
            "reflect" => Ok(PadMode::Reflect),
            "replicate" | "edge" => Ok(PadMode::Replicate),
            o => Err(Error::param(
                "pad",
                format!("unknown padding {o:?}: use reflect, replicate, zero or none"),
            )),
        }
    }
}

/// Padding request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub struct Pad {
    /// Extension.
    pub mode: PadMode,
    /// Margin per side, px; `None` = the automatic rule (module docs).
    pub margin_px: Option<usize>,
}

/// What to build: bank, orientations, depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PyramidSpec {
    /// Filter bank.
    pub kind: Pyramid,
    /// Orientation count K (2..=16); `None` = the bank's default.
    pub orientations: Option<usize>,
    /// Pyramid height.
    pub depth: Depth,
    /// Padding of the frame before the pyramid (planned by [`super::pad::PadPlan`]).
    #[serde(default)]
    pub pad: Pad,
}

impl PyramidSpec {
    /// `kind` with its default orientations and the reference depth.
    pub fn new(kind: Pyramid) -> Self {
        PyramidSpec {
            kind,
            orientations: None,
            depth: Depth::Reference,
            pad: Default::default(),
        }
    }

    /// Orientation count in effect.
    pub fn orientation_count(&self) -> usize {
        self.orientations
            .unwrap_or_else(|| self.kind.default_orientations())
    }
}

/// A rectangle of the centred `H×W` spectrum. [`FilterBank::new`] makes every crop symmetric
/// about DC (`row0 + height/2 == H/2`, `col0 + width/2 == W/2`), so after an ifftshift at the
/// crop's size DC lands on index (0, 0); [`FilterBank::one_sided`] moves band crops off DC,
/// and the band then comes out demodulated by the frequency of the crop's centre
/// ([`Crop::offset`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Crop {
    /// First row (0-based) in the centred full spectrum.
    pub row0: usize,
    /// First column (0-based) in the centred full spectrum.
    pub col0: usize,
    /// Rows (FFT-friendly unless clamped to `H`).
    pub height: usize,
    /// Columns (FFT-friendly unless clamped to `W`).
    pub width: usize,
}

impl Crop {
    /// `height·width`.
    pub fn len(&self) -> usize {
        self.height * self.width
    }

    /// True for an empty crop (never produced by [`FilterBank::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Signed frequency indices (rows, columns of the full grid) of the crop's centre element
    /// `(row0 + height/2, col0 + width/2)`, the one an ifftshift at the crop's size puts at
    /// (0, 0): `(0, 0)` for a crop symmetric about DC. A band on this crop is the band of the
    /// full spectrum demodulated by this frequency (`2π·offset/size` rad per frame px).
    pub fn offset(&self, full_height: usize, full_width: usize) -> (i32, i32) {
        (
            (self.row0 + self.height / 2) as i32 - (full_height / 2) as i32,
            (self.col0 + self.width / 2) as i32 - (full_width / 2) as i32,
        )
    }

    /// Index into the full centred `_×full_width` spectrum of crop element (i, j).
    #[inline]
    pub fn full_index(&self, i: usize, j: usize, full_width: usize) -> usize {
        (self.row0 + i) * full_width + self.col0 + j
    }
}

/// One oriented band of the pyramid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BandFilter {
    /// Level, 0 = finest.
    pub level: usize,
    /// Orientation index k (0..K).
    pub orientation: usize,
    /// Where the filter lives in the centred spectrum (and the band's size in pixels).
    pub crop: Crop,
    /// `crop.height × crop.width` real gains over the crop of the centred spectrum, row-major.
    pub filter: Vec<f64>,
    /// Radial centre (peak of the radial profile), cycles/px of the full frame.
    pub centre_frequency: f64,
    /// Orientation of the half-plane's centre, `π k / K` radians (atan2(y, x) convention).
    pub orientation_angle: f64,
    /// The band is held as its conjugate: `filter` is the designed filter at the periodic
    /// mirror frequency, `F(−ω)`, so its support is the half-plane about `orientation_angle + π`
    /// and its coefficients are the conjugates of the designed band's. The magnification of the
    /// conjugate is the conjugate of the magnification, and the collapse's real part is the
    /// same ([`FilterBank::one_sided`]).
    #[serde(default)]
    pub conjugate: bool,
}

/// The constants of one level's radial profile ([`FilterBank::radial_constants`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadialConstants {
    /// Smooth cos⁶ windows (quarter-octave, smooth half-octave) rather than octave-type masks.
    pub smooth: bool,
    /// Octave-type: log2 of the level's outer boundary `b_l` (normalised radius).
    pub log2_outer: f64,
    /// Octave-type: log2 of the inner boundary `b_{l+1}`.
    pub log2_inner: f64,
    /// Octave-type: transition width, octaves.
    pub t: f64,
    /// Smooth: the pyramid height `ht`, octaves.
    pub ht: f64,
    /// Smooth: `π/2 + nπ/7` (n: levels), the warped radius's scale.
    pub rho_scale: f64,
    /// Smooth: the window's centre in the warped radius.
    pub shift: f64,
    /// `sqrt(c₆)`, the smooth windows' constant.
    pub sqrt_c6: f64,
}

/// Low-pass residual filter (gain `lo`), on its own crop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BandLowpass {
    /// Support rectangle (symmetric about DC, FFT-friendly).
    pub crop: Crop,
    /// `crop.height × crop.width` gains, row-major.
    pub filter: Vec<f64>,
}

/// All filters for one frame size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FilterBank {
    /// Frame rows H.
    pub height: usize,
    /// Frame columns W.
    pub width: usize,
    /// Bank.
    pub kind: Pyramid,
    /// Orientation count K.
    pub orientations: usize,
    /// Pyramid height `ht` in octaves (after resolving [`Depth`]).
    pub octaves: usize,
    /// Band levels (`ht`, `2ht`, `4ht` or `2ht`, see [`Pyramid::levels_for_height`]).
    pub levels: usize,
    /// High-pass residual gain `hi`, full `H×W` centred.
    pub highpass: Vec<f64>,
    /// Low-pass residual.
    pub lowpass: BandLowpass,
    /// Bands, level-major, orientation-minor, fine to coarse: index `level·K + k`.
    pub bands: Vec<BandFilter>,
}

/// Largest `ht` the reference rule gives: `floor(log2(min(H, W))) - 2` (0 when below 8 px).
pub fn reference_height(height: usize, width: usize) -> usize {
    let m = height.min(width);
    if m == 0 {
        0
    } else {
        (m.ilog2() as usize).saturating_sub(2)
    }
}

/// Steerable angular constant `c_K = 2^(2n) (n!)² / (K (2n)!)`, `n = K - 1`, computed as
/// `Π_{j=1..n} (4j/(n+j)) / K` (no overflow).
pub fn angular_constant(k: usize) -> f64 {
    let n = k - 1;
    let mut p = 1.0f64;
    for j in 1..=n {
        p *= 4.0 * j as f64 / (n + j) as f64;
    }
    p / k as f64
}

/// Wrap into [-π, π) as `mod(π + x, 2π) - π`.
#[inline]
fn wrap_angle(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

/// Radial high mask `hi(rad)` at boundary `b` (normalised radius) with transition `t` octaves:
/// 1 above `b`, 0 at and below `b·2^-t`, `|cos(l π / (2t))|` between (`l = log2(rad/b)`).
#[inline]
pub fn radial_hi(rad: f64, b: f64, t: f64) -> f64 {
    let l = rad.log2() - b.log2();
    if l >= 0.0 {
        1.0
    } else if l <= -t {
        0.0
    } else {
        (l * PI / (2.0 * t)).cos().abs()
    }
}

/// Radial mask pair `(hi, lo)` with `lo = sqrt(1 - hi²)`.
#[inline]
pub fn radial_mask_pair(rad: f64, b: f64, t: f64) -> (f64, f64) {
    let hi = radial_hi(rad, b, t);
    (hi, (1.0 - hi * hi).max(0.0).sqrt())
}

/// Angular factor of orientation `k` of `kk`: `sqrt(c_K) cos(a)^(K-1)` where
/// `a = wrap(angle - π k/K)`, `|a| < π/2`, else 0. This is `A_k / 2` of algorithm.md.
#[inline]
pub fn angular_half(angle: f64, k: usize, kk: usize, sqrt_c: f64) -> f64 {
    let a = wrap_angle(angle - PI * k as f64 / kk as f64);
    if a.abs() < PI / 2.0 {
        sqrt_c * a.cos().powi(kk as i32 - 1)
    } else {
        0.0
    }
}

/// Polar grid of the centred spectrum: `(rad, angle)` per pixel, row-major.
/// DC's `rad` is its left neighbour's (so `log2(rad)` is finite).
pub fn polar_grid(height: usize, width: usize) -> (Vec<f64>, Vec<f64>) {
    let (h2, w2) = (height / 2, width / 2);
    let (hh, wh) = (height as f64 / 2.0, width as f64 / 2.0);
    let mut rad = Vec::with_capacity(height * width);
    let mut ang = Vec::with_capacity(height * width);
    for r in 0..height {
        let y = (r as f64 - h2 as f64) / hh;
        for c in 0..width {
            let x = (c as f64 - w2 as f64) / wh;
            rad.push((x * x + y * y).sqrt());
            ang.push(y.atan2(x));
        }
    }
    if width >= 2 {
        rad[h2 * width + w2] = rad[h2 * width + w2 - 1];
    }
    (rad, ang)
}

/// Constant of the smooth cos⁶ windows, `c₆ = 2¹² (6!)² / (7 · 12!)`.
fn c6() -> f64 {
    angular_constant(7)
}

/// Radial design shared by build and depth search.
#[derive(Debug, Clone)]
struct Radial {
    kind: Pyramid,
    ht: usize,
    levels: usize,
}

impl Radial {
    fn new(kind: Pyramid, ht: usize) -> Self {
        Radial {
            kind,
            ht,
            levels: kind.levels_for_height(ht),
        }
    }

    /// Octave-type banks: (step in octaves between boundaries, transition width t).
    fn step_t(&self) -> (f64, f64) {
        match self.kind {
            Pyramid::Octave => (1.0, 1.0),
            _ => (0.5, 0.75),
        }
    }

    fn boundary(&self, i: usize) -> f64 {
        (-(i as f64) * self.step_t().0).exp2()
    }

    /// Smooth banks: warped radius ρ.
    fn rho(&self, rad: f64) -> f64 {
        let n = self.levels as f64;
        let ht = self.ht as f64;
        (ht + rad.log2()) / ht * (PI / 2.0 + n * PI / 7.0)
    }

    /// Smooth banks: centre shift of the window of level `level` (0 = finest, window k = n - level).
    fn shift(&self, level: usize) -> f64 {
        let k = (self.levels - level) as f64;
        k * PI / 7.0 + 2.0 * PI / 7.0
    }

    fn smooth_window(&self, rho: f64, level: usize) -> f64 {
        let d = rho - self.shift(level);
        if d.abs() < PI / 2.0 {
            c6().sqrt() * d.cos().powi(6)
        } else {
            0.0
        }
    }

    /// Radial gain of band level `level` (0 = finest) at normalised radius `rad`.
    fn band(&self, rad: f64, level: usize) -> f64 {
        if self.kind.is_smooth() {
            self.smooth_window(self.rho(rad), level)
        } else {
            let (_, t) = self.step_t();
            let hi = radial_hi(rad, self.boundary(level + 1), t);
            let (_, lo_prev) = radial_mask_pair(rad, self.boundary(level), t);
            hi * lo_prev
        }
    }

    /// Normalised radius up to which band `level` can be non-zero (strictly below).
    fn band_outer_radius(&self, level: usize) -> f64 {
        if self.kind.is_smooth() {
            // ρ < shift + π/2  ⇔  log2 rad < (shift + π/2)·ht/(π/2 + nπ/7) - ht
            let n = self.levels as f64;
            let ht = self.ht as f64;
            ((self.shift(level) + PI / 2.0) * ht / (PI / 2.0 + n * PI / 7.0) - ht).exp2()
        } else {
            self.boundary(level)
        }
    }

    /// Sum of squared smooth windows S at radius `rad`.
    fn smooth_sum(&self, rad: f64) -> f64 {
        let rho = self.rho(rad);
        (0..self.levels)
            .map(|l| self.smooth_window(rho, l).powi(2))
            .sum()
    }

    /// Peak of the radial profile of `level`, normalised radius.
    fn peak_radius(&self, level: usize) -> f64 {
        if self.kind.is_smooth() {
            let n = self.levels as f64;
            let ht = self.ht as f64;
            (self.shift(level) * ht / (PI / 2.0 + n * PI / 7.0) - ht).exp2()
        } else {
            // Unimodal in log radius between the inner and outer edge: golden-section search.
            let (step, t) = self.step_t();
            let outer = self.boundary(level).log2();
            let inner = self.boundary(level + 1).log2() - t;
            debug_assert!(outer - inner > step);
            let f = |l: f64| self.band(l.exp2(), level);
            let g = (5f64.sqrt() - 1.0) / 2.0;
            let (mut a, mut b) = (inner, outer);
            let mut c = b - g * (b - a);
            let mut d = a + g * (b - a);
            for _ in 0..200 {
                if f(c) > f(d) {
                    b = d;
                } else {
                    a = c;
                }
                c = b - g * (b - a);
                d = a + g * (b - a);
                if (b - a).abs() < 1e-13 {
                    break;
                }
            }
            ((a + b) / 2.0).exp2()
        }
    }
}

/// The polar grid of one frame size ([`polar_grid`]), computed once and shared by every
/// [`Design`] on it (the depth search tries one design per height).
struct Grid {
    height: usize,
    width: usize,
    rad: Vec<f64>,
    angle: Vec<f64>,
}

impl Grid {
    fn new(height: usize, width: usize) -> Self {
        let (rad, angle) = polar_grid(height, width);
        Grid {
            height,
            width,
            rad,
            angle,
        }
    }
}

/// Per-pixel evaluation of every filter of a bank (before cropping).
struct Design<'g> {
    height: usize,
    width: usize,
    kk: usize,
    sqrt_c: f64,
    radial: Radial,
    rad: &'g [f64],
    angle: &'g [f64],
}

impl<'g> Design<'g> {
    fn new(grid: &'g Grid, kind: Pyramid, kk: usize, ht: usize) -> Self {
        Design {
            height: grid.height,
            width: grid.width,
            kk,
            sqrt_c: angular_constant(kk).sqrt(),
            radial: Radial::new(kind, ht),
            rad: &grid.rad,
            angle: &grid.angle,
        }
    }

    fn dc(&self) -> usize {
        (self.height / 2) * self.width + self.width / 2
    }

    /// Smooth banks on even sizes: first row / column forced to the high-pass.
    fn in_even_edge(&self, r: usize, c: usize) -> bool {
        self.radial.kind.is_smooth()
            && ((self.height.is_multiple_of(2) && r == 0)
                || (self.width.is_multiple_of(2) && c == 0))
    }

    /// Symmetric bounding half-extents (dr, dc) of the pixels with `rad < outer`.
    fn radial_box(&self, outer: f64) -> (usize, usize) {
        let (h2, w2) = (self.height / 2, self.width / 2);
        let (mut dr, mut dc) = (0usize, 0usize);
        for r in 0..self.height {
            for c in 0..self.width {
                if self.rad[r * self.width + c] < outer {
                    dr = dr.max(r.abs_diff(h2));
                    dc = dc.max(c.abs_diff(w2));
                }
            }
        }
        (dr, dc)
    }

    /// Box crop (not yet FFT-grown) with half-extents (dr, dc).
    fn raw_box(&self, dr: usize, dc: usize) -> Crop {
        let (h2, w2) = (self.height / 2, self.width / 2);
        let r0 = h2.saturating_sub(dr);
        let c0 = w2.saturating_sub(dc);
        let r1 = (h2 + dr).min(self.height - 1);
        let c1 = (w2 + dc).min(self.width - 1);
        Crop {
            row0: r0,
            col0: c0,
            height: r1 - r0 + 1,
            width: c1 - c0 + 1,
        }
    }

    /// The value of band (level, k) at pixel (i, j) of crop `b` whose radial profile value is
    /// `rv` (`radial[i * b.width + j]` of [`Design::radial_on`]).
    #[inline]
    fn band_value(&self, k: usize, b: &Crop, i: usize, j: usize, rv: f64) -> f64 {
        let idx = b.full_index(i, j, self.width);
        if rv == 0.0 || idx == self.dc() || self.in_even_edge(b.row0 + i, b.col0 + j) {
            return 0.0;
        }
        rv * angular_half(self.angle[idx], k, self.kk, self.sqrt_c)
    }

    /// Band values of (level, k) over crop `b` of the full grid.
    fn band_on(&self, k: usize, b: &Crop, radial: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; b.len()];
        for i in 0..b.height {
            for j in 0..b.width {
                out[i * b.width + j] = self.band_value(k, b, i, j, radial[i * b.width + j]);
            }
        }
        out
    }

    fn radial_on(&self, level: usize, b: &Crop) -> Vec<f64> {
        let mut out = vec![0.0; b.len()];
        for i in 0..b.height {
            for j in 0..b.width {
                out[i * b.width + j] = self
                    .radial
                    .band(self.rad[b.full_index(i, j, self.width)], level);
            }
        }
        out
    }

    /// Whether every orientation of `level` has a non-zero coefficient.
    fn level_supported(&self, level: usize) -> bool {
        let (dr, dc) = self.radial_box(self.radial.band_outer_radius(level));
        let b = self.raw_box(dr, dc);
        let radial = self.radial_on(level, &b);
        // Each orientation stops at its first non-zero value (the values band_on gives).
        (0..self.kk).all(|k| {
            (0..b.height).any(|i| {
                (0..b.width).any(|j| self.band_value(k, &b, i, j, radial[i * b.width + j]) > 0.0)
            })
        })
    }
}

/// Smallest crop symmetric about DC containing every `(r, c)` with `|r - H/2| <= dr`,
/// `|c - W/2| <= dc`, grown with `next_fast_len` and clamped to the full size.
pub fn symmetric_crop(height: usize, width: usize, dr: usize, dc: usize) -> Crop {
    let grow = |d: usize, n: usize| -> (usize, usize) {
        let m = crate::fft::next_fast_len(2 * d + 1);
        if m >= n {
            (0, n)
        } else {
            (n / 2 - m / 2, m)
        }
    };
    let (row0, h) = grow(dr, height);
    let (col0, w) = grow(dc, width);
    Crop {
        row0,
        col0,
        height: h,
        width: w,
    }
}

/// Tight symmetric half-extents of the support (`> 0`) of `vals` laid on `b`.
fn support_extent(vals: &[f64], b: &Crop, height: usize, width: usize) -> Option<(usize, usize)> {
    let (h2, w2) = (height / 2, width / 2);
    let mut any = false;
    let (mut dr, mut dc) = (0, 0);
    for i in 0..b.height {
        for j in 0..b.width {
            if vals[i * b.width + j] > 0.0 {
                any = true;
                dr = dr.max((b.row0 + i).abs_diff(h2));
                dc = dc.max((b.col0 + j).abs_diff(w2));
            }
        }
    }
    any.then_some((dr, dc))
}

/// The rows (or columns) `[start, start + m)` of a one-sided crop holding centred indices
/// `lo..=hi` of an `n`-point axis: `m` FFT-friendly, the box about the support and inside the
/// axis; with `even_offset` (columns) the crop's centre offset (`start + m/2 - n/2`) even, so
/// that on an even grid with an even crop width an even crop column sits at an even spectrum
/// column, as with symmetric crops (the band hooks' two-element forms, which run only then,
/// read the spectrum as `vec4` pairs; rows are addressed as `row · W` and need no parity).
fn place_one_sided(lo: usize, hi: usize, n: usize, even_offset: bool) -> (usize, usize) {
    let len = hi - lo + 1;
    let mut m = crate::fft::next_fast_len(len).min(n);
    loop {
        if m >= n {
            return (0, n);
        }
        let start = lo.saturating_sub((m - len) / 2).min(n - m);
        // Starts that keep lo..=hi inside, nearest the centred one first.
        for cand in [start, start.wrapping_sub(1), start + 1] {
            if cand > lo || cand + m <= hi || cand + m > n {
                continue;
            }
            if !even_offset || (cand + m / 2).abs_diff(n / 2).is_multiple_of(2) {
                return (cand, m);
            }
        }
        m = crate::fft::next_fast_len(m + 1);
    }
}

/// Copy `vals` (laid on `from`) onto crop `to` (zero where `from` does not reach).
fn recrop(vals: &[f64], from: &Crop, to: &Crop) -> Vec<f64> {
    let mut out = vec![0.0; to.len()];
    for i in 0..to.height {
        let r = to.row0 + i;
        if r < from.row0 || r >= from.row0 + from.height {
            continue;
        }
        for j in 0..to.width {
            let c = to.col0 + j;
            if c < from.col0 || c >= from.col0 + from.width {
                continue;
            }
            out[i * to.width + j] = vals[(r - from.row0) * from.width + (c - from.col0)];
        }
    }
    out
}

impl FilterBank {
    /// Design every filter for an `height×width` frame.
    ///
    /// Errors ([`Error::Param`]): orientations outside 2..=16; a frame too small for a pyramid
    /// (min side < 8 px at the reference depth); `Depth::Levels(0)`; a depth at which some band
    /// would have no non-zero coefficient.
    pub fn new(height: usize, width: usize, spec: &PyramidSpec) -> Result<FilterBank> {
        let grid = Grid::new(height, width);
        let ht = Self::resolve_height(&grid, spec)?;
        Self::build(&grid, spec.kind, spec.orientation_count(), ht)
    }

    /// The pyramid height (octaves) `spec.depth` gives on an `height×width` frame, without
    /// designing the bank (errors as [`FilterBank::new`]'s, less those of the design itself).
    pub fn octaves_for(height: usize, width: usize, spec: &PyramidSpec) -> Result<usize> {
        Self::resolve_height(&Grid::new(height, width), spec)
    }

    fn resolve_height(grid: &Grid, spec: &PyramidSpec) -> Result<usize> {
        let (height, width) = (grid.height, grid.width);
        let kk = spec.orientation_count();
        if !(2..=16).contains(&kk) {
            return Err(Error::param(
                "orientations",
                format!("{kk} is outside 2..16"),
            ));
        }
        if height < 2 || width < 2 {
            return Err(Error::param(
                "frame size",
                format!("{height}×{width} px is too small for a pyramid"),
            ));
        }
        let ht = match spec.depth {
            Depth::Reference => {
                let ht = reference_height(height, width);
                if ht == 0 {
                    return Err(Error::param(
                        "frame size",
                        format!(
                            "{height}×{width} px is too small for the reference depth \
                             (need min side ≥ 8 px); pad the frame or give an explicit depth"
                        ),
                    ));
                }
                ht
            }
            Depth::Levels(0) => {
                return Err(Error::param(
                    "levels",
                    "pyramid height must be at least 1 octave",
                ))
            }
            Depth::Levels(n) => n,
            Depth::Extra(n) => reference_height(height, width) + n,
            Depth::Auto => {
                let want = reference_height(height, width) + AUTO_EXTRA_OCTAVES;
                match max_height_on(grid, spec.kind, kk) {
                    Some(m) => want.min(m),
                    None => want,
                }
                .max(1)
            }
            Depth::Max => max_height_on(grid, spec.kind, kk).ok_or_else(|| {
                Error::param(
                    "depth",
                    format!(
                        "{height}×{width} px cannot hold even a 1-octave {} pyramid",
                        spec.kind.name()
                    ),
                )
            })?,
        };
        Ok(ht)
    }

    fn build(grid: &Grid, kind: Pyramid, kk: usize, ht: usize) -> Result<FilterBank> {
        let (height, width) = (grid.height, grid.width);
        let d = Design::new(grid, kind, kk, ht);
        let radial = &d.radial;
        let levels = radial.levels;
        let n = height * width;
        let dc = d.dc();

        // Residuals on the full grid.
        let mut highpass = vec![0.0; n];
        let mut lowpass_full = vec![0.0; n];
        if kind.is_smooth() {
            let centre_r = height / 2 + 1;
            let centre_c = width / 2 + 1;
            let half_r = (centre_r as f64 + 0.5) / 4.0;
            let half_c = (centre_c as f64 + 0.5) / 4.0;
            let (half_r, half_c) = (half_r.ceil() as usize, half_c.ceil() as usize);
            for r in 0..height {
                for c in 0..width {
                    let idx = r * width + c;
                    let s = radial.smooth_sum(d.rad[idx]);
                    let in_box =
                        r.abs_diff(height / 2) <= half_r && c.abs_diff(width / 2) <= half_c;
                    let lo = if in_box {
                        (1.0 - s).max(0.0).sqrt()
                    } else {
                        0.0
                    };
                    lowpass_full[idx] = lo;
                    highpass[idx] = (1.0 - s - lo * lo).max(0.0).sqrt();
                    if d.in_even_edge(r, c) {
                        highpass[idx] = 1.0;
                        lowpass_full[idx] = 0.0;
                    }
                }
            }
        } else {
            let (_, t) = radial.step_t();
            let b_last = radial.boundary(levels);
            for idx in 0..n {
                highpass[idx] = radial_hi(d.rad[idx], 1.0, t);
                lowpass_full[idx] = radial_mask_pair(d.rad[idx], b_last, t).1;
            }
        }
        highpass[dc] = 0.0;
        lowpass_full[dc] = 1.0;

        let full = Crop {
            row0: 0,
            col0: 0,
            height,
            width,
        };
        let (ldr, ldc) = support_extent(&lowpass_full, &full, height, width).unwrap_or((0, 0));
        let lcrop = symmetric_crop(height, width, ldr, ldc);
        let lowpass = BandLowpass {
            crop: lcrop,
            filter: recrop(&lowpass_full, &full, &lcrop),
        };

        // Each level's radial profile on its box, then every band (level, k) on it: both
        // computed side by side (each value as the serial design computes it).
        let radials = crate::util::par_map(levels, |level| {
            let (dr, dcol) = d.radial_box(radial.band_outer_radius(level));
            let rb = d.raw_box(dr, dcol);
            let rvals = d.radial_on(level, &rb);
            (rb, rvals)
        });
        let designed = crate::util::par_map(levels * kk, |i| {
            let (rb, rvals) = &radials[i / kk];
            let vals = d.band_on(i % kk, rb, rvals);
            let support = support_extent(&vals, rb, height, width);
            support.map(|(sr, sc)| {
                let crop = symmetric_crop(height, width, sr, sc);
                (crop, recrop(&vals, rb, &crop))
            })
        });
        let mut designed = designed.into_iter();
        let mut bands = Vec::with_capacity(levels * kk);
        for level in 0..levels {
            let centre_frequency = radial.peak_radius(level) / 2.0;
            for k in 0..kk {
                let Some((crop, filter)) = designed.next().expect("one design per band") else {
                    return Err(Error::param(
                        "depth",
                        format!(
                            "a {ht}-octave {} pyramid on {height}×{width} px leaves band \
                             (level {level}, orientation {k}) without support; the largest \
                             usable height is {} (or pad the frame: --pad reflect)",
                            kind.name(),
                            max_height_on(grid, kind, kk).unwrap_or(0)
                        ),
                    ));
                };
                bands.push(BandFilter {
                    level,
                    orientation: k,
                    crop,
                    filter,
                    centre_frequency,
                    orientation_angle: PI * k as f64 / kk as f64,
                    conjugate: false,
                });
            }
        }

        Ok(FilterBank {
            height,
            width,
            kind,
            orientations: kk,
            octaves: ht,
            levels,
            highpass,
            lowpass,
            bands,
        })
    }

    /// The constants of level `level`'s radial profile, for evaluating it where it is used
    /// (the GPU's computed filters, `shaders/pyramid/band_gain.wgsl`).
    pub fn radial_constants(&self, level: usize) -> RadialConstants {
        let r = Radial::new(self.kind, self.octaves);
        let (_, t) = r.step_t();
        RadialConstants {
            smooth: self.kind.is_smooth(),
            log2_outer: r.boundary(level).log2(),
            log2_inner: r.boundary(level + 1).log2(),
            t,
            ht: self.octaves as f64,
            rho_scale: PI / 2.0 + r.levels as f64 * PI / 7.0,
            shift: if self.kind.is_smooth() {
                r.shift(level)
            } else {
                0.0
            },
            sqrt_c6: c6().sqrt(),
        }
    }

    /// Band of (level, orientation).
    pub fn band(&self, level: usize, orientation: usize) -> &BandFilter {
        &self.bands[level * self.orientations + orientation]
    }

    /// The low-pass gain expanded to the full `H×W` centred grid.
    pub fn lowpass_full(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.height * self.width];
        let c = &self.lowpass.crop;
        for i in 0..c.height {
            for j in 0..c.width {
                out[c.full_index(i, j, self.width)] = self.lowpass.filter[i * c.width + j];
            }
        }
        out
    }

    /// Total coefficient count of all bands (sum of crop areas).
    pub fn band_coefficients(&self) -> usize {
        self.bands.iter().map(|b| b.crop.len()).sum()
    }

    /// Coefficient count of the bands of `level` (sum of their crop areas).
    pub fn level_coefficients(&self, level: usize) -> usize {
        self.bands
            .iter()
            .filter(|b| b.level == level)
            .map(|b| b.crop.len())
            .sum()
    }

    /// The bank with the bands of its first `levels` levels (the largest) on **one-sided
    /// crops**, the bounding boxes of their own supports instead of boxes symmetric about DC.
    ///
    /// A band's filter is one-sided (a half-plane wedge), so its symmetric crop holds zero
    /// gains on about half its area. The engine transforms a level's bands in groups that share
    /// one crop (the collapse adds all of a group's bands at one spectrum element from one
    /// invocation), so the bands of a level are grouped by direction:
    /// * near-horizontal orientations (`θ < π/4` or `θ > 3π/4`), those above `π/2` held as
    ///   their conjugates ([`BandFilter::conjugate`]: support about `θ + π`, so the group's
    ///   supports all lie towards `+x`);
    /// * near-vertical orientations (`π/4 < θ < 3π/4`, towards `+y`);
    /// * `θ = π/4` and `θ = 3π/4` (K a multiple of 4) alone.
    ///
    /// Each group's crop is the bounding box of its bands' non-zero gains grown to the next
    /// FFT-friendly size about it and kept inside the spectrum; its bands come out demodulated
    /// by the box's centre frequency ([`Crop::offset`]), which the phase difference and the
    /// amplification do not see. What changes is the band's sampling: what the amplification
    /// spreads beyond a band's support aliases back into it rather than falling on zero gains
    /// (measured on the Table 1 square against the symmetric bank: docs/performance.md).
    /// At half-octave, K = 8 a converted level keeps about 0.7 of its coefficients in four
    /// groups instead of one. [`Self::folded_gain`] is unchanged: a conjugate band contributes
    /// `F(−ω)² + F(ω)²`.
    ///
    /// `self` must be a bank of [`FilterBank::new`] (symmetric crops, no conjugate bands).
    pub fn one_sided(&self, levels: usize) -> FilterBank {
        let (h, w, kk) = (self.height, self.width, self.orientations);
        debug_assert!(
            self.bands
                .iter()
                .all(|b| !b.conjugate && b.crop.offset(h, w) == (0, 0)),
            "one_sided takes a bank of symmetric crops"
        );
        let mirror = |r: usize, n: usize| (2 * (n / 2) + n - r) % n;
        let mut out = self.clone();
        for level in 0..levels.min(self.levels) {
            // Class 0 near-horizontal, 1 near-vertical, 2 θ = π/4, 3 θ = 3π/4.
            let mut classes: [Vec<usize>; 4] = Default::default();
            for (i, b) in self.bands.iter().enumerate() {
                if b.level != level {
                    continue;
                }
                let k4 = 4 * b.orientation;
                let class = if k4 == kk {
                    2
                } else if k4 == 3 * kk {
                    3
                } else if k4 < kk || k4 > 3 * kk {
                    0
                } else {
                    1
                };
                classes[class].push(i);
            }
            for members in classes.iter().filter(|m| !m.is_empty()) {
                // Each band's gains on its own (symmetric) crop, conjugated where it is held so.
                let mut flipped = Vec::with_capacity(members.len());
                let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
                for &i in members {
                    let b = &self.bands[i];
                    let c = b.crop;
                    let conj = 4 * b.orientation > 3 * kk;
                    let mut f = vec![0.0; c.len()];
                    for ci in 0..c.height {
                        for cj in 0..c.width {
                            let v = if conj {
                                let (r, col) = (mirror(c.row0 + ci, h), mirror(c.col0 + cj, w));
                                let inside = r >= c.row0
                                    && r < c.row0 + c.height
                                    && col >= c.col0
                                    && col < c.col0 + c.width;
                                if inside {
                                    b.filter[(r - c.row0) * c.width + col - c.col0]
                                } else {
                                    0.0
                                }
                            } else {
                                b.filter[ci * c.width + cj]
                            };
                            if v != 0.0 {
                                r0 = r0.min(c.row0 + ci);
                                r1 = r1.max(c.row0 + ci);
                                c0 = c0.min(c.col0 + cj);
                                c1 = c1.max(c.col0 + cj);
                            }
                            f[ci * c.width + cj] = v;
                        }
                    }
                    flipped.push((i, conj, f));
                }
                if r0 > r1 {
                    continue;
                }
                let (row0, height) = place_one_sided(r0, r1, h, false);
                let (col0, width) = place_one_sided(c0, c1, w, true);
                let crop = Crop {
                    row0,
                    col0,
                    height,
                    width,
                };
                for (i, conj, f) in flipped {
                    let from = self.bands[i].crop;
                    let band = &mut out.bands[i];
                    band.filter = recrop(&f, &from, &crop);
                    band.crop = crop;
                    band.conjugate = conj;
                }
            }
        }
        out
    }

    /// Squared gain of the whole bank at every centred frequency, as collapse(build(x)) sees it:
    /// `hi² (if keep_highpass) + Σ_bands (F(ω)² + F(-ω)²) + lo²`, where `-ω` of row `r` is row
    /// `(2·(H/2) - r) mod H` (same for columns). 1 everywhere for a tiling bank.
    pub fn folded_gain(&self, keep_highpass: bool) -> Vec<f64> {
        let (h, w) = (self.height, self.width);
        let mut g = vec![0.0; h * w];
        for b in &self.bands {
            let c = &b.crop;
            for i in 0..c.height {
                for j in 0..c.width {
                    let v = b.filter[i * c.width + j];
                    if v == 0.0 {
                        continue;
                    }
                    let (r, col) = (c.row0 + i, c.col0 + j);
                    let mr = (2 * (h / 2) + h - r) % h;
                    let mc = (2 * (w / 2) + w - col) % w;
                    g[r * w + col] += v * v;
                    g[mr * w + mc] += v * v;
                }
            }
        }
        let lo = self.lowpass_full();
        for i in 0..h * w {
            g[i] += lo[i] * lo[i];
            if keep_highpass {
                g[i] += self.highpass[i] * self.highpass[i];
            }
        }
        g
    }
}

/// Largest `ht` for which every band of `kind` with `kk` orientations keeps support on an
/// `height×width` frame (`None` when not even `ht = 1` does).
pub fn max_height(height: usize, width: usize, kind: Pyramid, kk: usize) -> Option<usize> {
    max_height_on(&Grid::new(height, width), kind, kk)
}

fn max_height_on(grid: &Grid, kind: Pyramid, kk: usize) -> Option<usize> {
    // The coarsest level is the first to lose support; it loses it for good once it does.
    let mut best = None;
    let cap = 2 * (grid.height.max(grid.width).ilog2() as usize + 2);
    for ht in 1..=cap {
        let d = Design::new(grid, kind, kk, ht);
        let ok = (0..d.radial.levels)
            .rev()
            .take(kind.filters_per_octave().max(2))
            .all(|l| d.level_supported(l));
        if ok {
            best = Some(ht);
        } else if best.is_some() {
            break;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants() {
        // K = 4: 2^6 (3!)^2 / (4·6!) = 0.8
        assert!((angular_constant(4) - 0.8).abs() < 1e-15);
        // c6 = 2^12 (6!)^2 / (7·12!)
        let f = |n: u64| (1..=n).product::<u64>() as f64;
        let c6x = 4096.0 * f(6) * f(6) / (7.0 * f(12));
        assert!((c6() - c6x).abs() < 1e-14 * c6x);
        for k in 2..=16 {
            assert!(angular_constant(k).is_finite() && angular_constant(k) > 0.0);
        }
    }

    #[test]
    fn wrap() {
        assert!((wrap_angle(PI) + PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-0.3) + 0.3).abs() < 1e-15);
    }
}
