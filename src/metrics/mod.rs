//! The paper's quantification metrics (algorithm.md §3 and §6), all on the host in `f64`.
//!
//! * Displacement histories: [`peak_to_peak`] (range) and [`peak_to_peak_sine`] (2 × amplitude of
//!   a least-squares sinusoid, [`sine_fit`]).
//! * Magnification: the expected magnified motion [`expected_magnified`] (Eq. 21), the
//!   [`percent_error`] (Eq. 22), [`trac`] (Eq. 23), the scaling factor ψ with R² over an α sweep
//!   ([`scaling_factor`], [`line_fit`], [`scaled_magnitudes`]) and the bound on α
//!   ([`magnification_bound`], Eqs. 19-20).
//! * Images: [`psnr`], the spatiotemporal slice and its power spectrum ([`spectrum`]), the Gabor
//!   shift error ([`gabor`], Eq. 7).
//! * Reference histories (LVDT): [`resample_linear`] onto the video's frame times.
//!
//! Units follow the inputs: a history in pixels gives a peak-to-peak in pixels, one in mm gives mm.
//! Frequencies are in Hz, times in seconds.

pub mod gabor;
pub mod spectrum;

pub use gabor::{centred_points, gabor_l1, gabor_sweep, shift_range};
pub use spectrum::{
    delta_e, power_spectrum, power_spectrum_padded, spatiotemporal_slice, Array2, SliceAxis,
};

use crate::error::{Error, Result};
use serde::Serialize;

fn check_finite(name: &str, values: &[f64]) -> Result<()> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::param(
            name,
            format!("sample {i} is {} (all samples must be finite)", values[i]),
        ));
    }
    Ok(())
}

/// Peak-to-peak of a history: `max − min`, in the history's unit (px or mm).
///
/// Errors when the history is empty or holds a non-finite sample.
pub fn peak_to_peak(history: &[f64]) -> Result<f64> {
    if history.is_empty() {
        return Err(Error::param("history", "empty history has no peak-to-peak"));
    }
    check_finite("history", history)?;
    let (lo, hi) = history
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    Ok(hi - lo)
}

/// A least-squares sinusoid `a·sin(2πf t) + b·cos(2πf t) + c` fitted to a history sampled at
/// `t = n / fs` (s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SineFit {
    /// Frequency `f` in Hz.
    pub frequency_hz: f64,
    /// Coefficient of `sin` (history unit).
    pub sin_coef: f64,
    /// Coefficient of `cos` (history unit).
    pub cos_coef: f64,
    /// Constant offset `c` (history unit).
    pub offset: f64,
    /// Amplitude `sqrt(a² + b²)` (history unit); the peak-to-peak is twice this.
    pub amplitude: f64,
    /// Phase φ (rad) such that the sinusoid is `amplitude · sin(2πf t + φ) + c`.
    pub phase_rad: f64,
    /// Root-mean-square residual of the fit (history unit).
    pub rms_residual: f64,
}

/// Least-squares fit of `a·sin + b·cos + c` at a fixed frequency; returns (a, b, c, rss).
fn ls_sine_at(x: &[f64], omega: f64) -> (f64, f64, f64, f64) {
    // Normal equations of the 3-column design [sin, cos, 1].
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for (n, &v) in x.iter().enumerate() {
        let (s, c) = (omega * n as f64).sin_cos();
        let row = [s, c, 1.0];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += row[i] * row[j];
            }
            r[i] += row[i] * v;
        }
    }
    let sol = solve3(m, r).unwrap_or([0.0, 0.0, x.iter().sum::<f64>() / x.len() as f64]);
    let rss = x
        .iter()
        .enumerate()
        .map(|(n, &v)| {
            let (s, c) = (omega * n as f64).sin_cos();
            let e = v - (sol[0] * s + sol[1] * c + sol[2]);
            e * e
        })
        .sum();
    (sol[0], sol[1], sol[2], rss)
}

/// Solves a 3×3 system by Gaussian elimination with partial pivoting; `None` when singular.
#[allow(clippy::needless_range_loop)] // index form mirrors the textbook elimination
fn solve3(mut m: [[f64; 3]; 3], mut r: [f64; 3]) -> Option<[f64; 3]> {
    let scale = m
        .iter()
        .flat_map(|row| row.iter())
        .fold(0.0f64, |a, &b| a.max(b.abs()));
    for col in 0..3 {
        let piv = (col..3).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[piv][col].abs() <= 1e-12 * scale.max(f64::MIN_POSITIVE) {
            return None;
        }
        m.swap(col, piv);
        r.swap(col, piv);
        for row in col + 1..3 {
            let f = m[row][col] / m[col][col];
            for k in col..3 {
                m[row][k] -= f * m[col][k];
            }
            r[row] -= f * r[col];
        }
    }
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        let mut s = r[i];
        for k in i + 1..3 {
            s -= m[i][k] * x[k];
        }
        x[i] = s / m[i][i];
    }
    Some(x)
}

/// Fits the dominant sinusoid of a history sampled at `fs` Hz.
///
/// The dominant frequency is found in three steps: the peak of the DFT magnitude of the
/// mean-removed history zero-padded to ≥ 8× its length (from 0.5 cycles per record up to
/// Nyquist); the smallest least-squares residual on that fine grid within ±2 DFT bins of the
/// peak (short records pull the DFT peak through leakage); a golden-section search of the
/// residual within ±1 grid step.
/// At that frequency `a·sin + b·cos + c` is fitted by least squares.
///
/// Errors: fewer than 4 samples, `fs ≤ 0`, non-finite samples.
pub fn sine_fit(history: &[f64], fs: f64) -> Result<SineFit> {
    if !(fs.is_finite() && fs > 0.0) {
        return Err(Error::param("fs", format!("{fs} Hz: must be > 0")));
    }
    let n = history.len();
    if n < 4 {
        return Err(Error::param(
            "history",
            format!("{n} samples: a sinusoid fit needs at least 4"),
        ));
    }
    check_finite("history", history)?;
    let mean = history.iter().sum::<f64>() / n as f64;
    let centred: Vec<f64> = history.iter().map(|v| v - mean).collect();

    // Coarse scan in cycles per sample: |DFT|² of the mean-removed history zero-padded to
    // m ≥ 8n (grid f = k/m), from 0.5 cycles per record up to Nyquist.
    let m = (8 * n).next_power_of_two();
    let mut buf = vec![spectrum::Cpx::default(); m];
    for (b, &v) in buf.iter_mut().zip(&centred) {
        b.re = v;
    }
    spectrum::fft(&mut buf);
    let k_lo = m.div_ceil(2 * n);
    let k_peak = (k_lo..=m / 2)
        .max_by(|&a, &b| {
            let (pa, pb) = (buf[a], buf[b]);
            (pa.re * pa.re + pa.im * pa.im).total_cmp(&(pb.re * pb.re + pb.im * pb.im))
        })
        .unwrap_or(k_lo);
    let step = 1.0 / m as f64;
    let rss = |f: f64| ls_sine_at(history, std::f64::consts::TAU * f).3;
    // The DFT peak of a short record is pulled by leakage from the mirror frequency: take the
    // best least-squares residual on the grid within ±2 DFT bins of it, then refine.
    let span = 2 * m / n;
    let k_best = (k_peak.saturating_sub(span).max(1)..=(k_peak + span).min(m / 2))
        .min_by(|&a, &b| rss(a as f64 * step).total_cmp(&rss(b as f64 * step)))
        .unwrap_or(k_peak);
    let f0 = k_best as f64 * step;
    let (mut a, mut b) = ((f0 - step).max(0.25 / n as f64), (f0 + step).min(0.5));
    // Golden-section search on the residual (unimodal near the peak).
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (rss(c), rss(d));
    for _ in 0..60 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = rss(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = rss(d);
        }
    }
    let f = 0.5 * (a + b);
    let (sa, cb, off, r) = ls_sine_at(history, std::f64::consts::TAU * f);
    Ok(SineFit {
        frequency_hz: f * fs,
        sin_coef: sa,
        cos_coef: cb,
        offset: off,
        amplitude: sa.hypot(cb),
        phase_rad: cb.atan2(sa),
        rms_residual: (r / n as f64).sqrt(),
    })
}

/// Noise-robust peak-to-peak: twice the amplitude of the dominant least-squares sinusoid
/// ([`sine_fit`]), in the history's unit. `fs` is the sampling rate in Hz (only the frequency
/// search depends on it; the amplitude does not).
pub fn peak_to_peak_sine(history: &[f64], fs: f64) -> Result<f64> {
    Ok(2.0 * sine_fit(history, fs)?.amplitude)
}

/// Expected magnified peak-to-peak motion (Eq. 21): `δ'(1 + α)`, in δ's unit (px or mm).
pub fn expected_magnified(delta_p2p: f64, alpha: f64) -> f64 {
    delta_p2p * (1.0 + alpha)
}

/// Percent error (Eq. 22): `|ϕ − δ'(1+α)| / (δ'(1+α)) · 100` (%), with ϕ the measured
/// peak-to-peak and δ' the true unmagnified one (same unit).
///
/// Errors when `δ'(1+α) ≤ 0` or an input is not finite.
pub fn percent_error(measured_p2p: f64, delta_p2p: f64, alpha: f64) -> Result<f64> {
    check_finite("percent_error inputs", &[measured_p2p, delta_p2p, alpha])?;
    let expected = expected_magnified(delta_p2p, alpha);
    if expected <= 0.0 {
        return Err(Error::param(
            "delta",
            format!("expected motion δ'(1+α) = {expected} must be > 0 (δ' > 0, α > −1)"),
        ));
    }
    Ok((measured_p2p - expected).abs() / expected * 100.0)
}

/// Time-response assurance criterion (Eq. 23) between an expected history φ (e.g. `(1+α)·δ(t)`)
/// and a tracked one φ̂, both mean-removed first: `(φᵀφ̂)² / ((φᵀφ)(φ̂ᵀφ̂))`, in [0, 1].
///
/// Scale-blind: 1 for any positive or negative multiple. Errors on length mismatch, fewer than 2
/// samples or a constant history.
pub fn trac(expected: &[f64], measured: &[f64]) -> Result<f64> {
    if expected.len() != measured.len() {
        return Err(Error::param(
            "trac",
            format!(
                "histories differ in length ({} vs {} samples)",
                expected.len(),
                measured.len()
            ),
        ));
    }
    if expected.len() < 2 {
        return Err(Error::param("trac", "needs at least 2 samples"));
    }
    check_finite("expected", expected)?;
    check_finite("measured", measured)?;
    let n = expected.len() as f64;
    let me = expected.iter().sum::<f64>() / n;
    let mm = measured.iter().sum::<f64>() / n;
    let (mut pp, mut ph, mut hh) = (0.0, 0.0, 0.0);
    for (&e, &m) in expected.iter().zip(measured) {
        let (e, m) = (e - me, m - mm);
        pp += e * e;
        ph += e * m;
        hh += m * m;
    }
    if pp == 0.0 || hh == 0.0 {
        return Err(Error::param(
            "trac",
            "a history is constant after removing its mean; TRAC is undefined",
        ));
    }
    Ok(ph * ph / (pp * hh))
}

/// Least-squares line `y = intercept + slope · x` with its coefficient of determination.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LineFit {
    /// `a`, in y's unit.
    pub intercept: f64,
    /// `b`, in y's unit per x's unit.
    pub slope: f64,
    /// `R² = 1 − SS_res / SS_tot` (1 when y is exactly on the line, including constant y).
    pub r2: f64,
}

/// Ordinary least-squares line fit of `y` on `x`. Errors on length mismatch, fewer than 2 points,
/// all x equal, or non-finite values.
pub fn line_fit(x: &[f64], y: &[f64]) -> Result<LineFit> {
    if x.len() != y.len() {
        return Err(Error::param(
            "line_fit",
            format!("x and y differ in length ({} vs {})", x.len(), y.len()),
        ));
    }
    if x.len() < 2 {
        return Err(Error::param("line_fit", "needs at least 2 points"));
    }
    check_finite("x", x)?;
    check_finite("y", y)?;
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (&a, &b) in x.iter().zip(y) {
        sxx += (a - mx) * (a - mx);
        sxy += (a - mx) * (b - my);
        syy += (b - my) * (b - my);
    }
    if sxx == 0.0 {
        return Err(Error::param(
            "line_fit",
            "all x values are equal; the slope is undefined",
        ));
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let ss_res: f64 = x
        .iter()
        .zip(y)
        .map(|(&a, &b)| {
            let e = b - (intercept + slope * a);
            e * e
        })
        .sum();
    let r2 = if syy == 0.0 { 1.0 } else { 1.0 - ss_res / syy };
    Ok(LineFit {
        intercept,
        slope,
        r2,
    })
}

/// Scaling factor of an α sweep (Tables 2-3): the line `ϕ(α) = a + bα` and `ψ = δ'/b`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ScalingFit {
    /// The least-squares line of measured peak-to-peak ϕ (px or mm) against α.
    pub line: LineFit,
    /// `ψ = δ' / b` (dimensionless). The ideal (Eq. 21) slope is δ', so ψ = 1 is perfect.
    pub psi: f64,
}

/// Fits `ϕ_measured(α) = a + bα` over an α sweep and returns ψ = δ'/b with R² (algorithm.md §6).
/// `delta_p2p` is the true unmagnified peak-to-peak δ', in the unit of `measured_p2p`.
///
/// Errors: `δ' ≤ 0`, a zero slope, or the errors of [`line_fit`].
pub fn scaling_factor(delta_p2p: f64, alphas: &[f64], measured_p2p: &[f64]) -> Result<ScalingFit> {
    if !(delta_p2p.is_finite() && delta_p2p > 0.0) {
        return Err(Error::param(
            "delta",
            format!("δ' = {delta_p2p}: must be > 0"),
        ));
    }
    let line = line_fit(alphas, measured_p2p)?;
    if line.slope == 0.0 {
        return Err(Error::param(
            "measured",
            "peak-to-peak does not change with α (slope 0); ψ is undefined",
        ));
    }
    Ok(ScalingFit {
        line,
        psi: delta_p2p / line.slope,
    })
}

/// Scaled magnitudes `ψ · ϕ_measured` (Fig. 13), in ϕ's unit.
pub fn scaled_magnitudes(psi: f64, measured_p2p: &[f64]) -> Vec<f64> {
    measured_p2p.iter().map(|v| psi * v).collect()
}

/// The bound on magnification (Eqs. 19-20) for a spatial wavelength λ' and a peak-to-peak δ'.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MagnificationBound {
    /// λ', spatial wavelength in px (the paper uses the region-of-interest width).
    pub wavelength_px: f64,
    /// δ', peak-to-peak original displacement in px.
    pub p2p_px: f64,
    /// ε, the restriction factor (dimensionless, > 0; 1 gives the plain bound).
    pub epsilon: f64,
    /// Eq. 19: α must stay below `λ' / (2δ')`.
    pub alpha_bound: f64,
    /// Eq. 20: `α_max = ε λ' / (2δ')`.
    pub alpha_max: f64,
}

impl std::fmt::Display for MagnificationBound {
    /// What `phasemag bound` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "α bound (Eq. 19): α < λ'/(2δ') = {:.4}\nα_max (Eq. 20, ε = {}): {:.4}",
            self.alpha_bound, self.epsilon, self.alpha_max
        )
    }
}

/// The bound α < λ'/(2δ') (Eq. 19) and the restricted α_max = ελ'/(2δ') (Eq. 20).
///
/// `wavelength_px` λ' > 0 (px), `p2p_px` δ' > 0 (px, the same unit as λ'), `epsilon` ε > 0.
/// Table 1: λ' = 220 px (the box width), δ' = 5.8 px → α < 18.97.
pub fn magnification_bound(
    wavelength_px: f64,
    p2p_px: f64,
    epsilon: f64,
) -> Result<MagnificationBound> {
    let positive = |name: &str, what: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(Error::param(name, format!("{what} = {v}: must be > 0")))
        }
    };
    positive("wavelength", "λ' (px)", wavelength_px)?;
    positive("p2p", "δ' (px)", p2p_px)?;
    positive("epsilon", "ε", epsilon)?;
    let alpha_bound = wavelength_px / (2.0 * p2p_px);
    Ok(MagnificationBound {
        wavelength_px,
        p2p_px,
        epsilon,
        alpha_bound,
        alpha_max: epsilon * alpha_bound,
    })
}

/// Peak signal-to-noise ratio in dB: `10 log10(peak² / MSE)` between two images of equal length
/// (samples in any consistent unit, `peak` in the same unit: 1.0 for [`crate::frame::Frame`]
/// data). Identical images give `+∞`.
pub fn psnr(a: &[f32], b: &[f32], peak: f64) -> Result<f64> {
    if a.len() != b.len() {
        return Err(Error::param(
            "psnr",
            format!("images differ in size ({} vs {} samples)", a.len(), b.len()),
        ));
    }
    if a.is_empty() {
        return Err(Error::param("psnr", "empty images"));
    }
    if !(peak.is_finite() && peak > 0.0) {
        return Err(Error::param("peak", format!("{peak}: must be > 0")));
    }
    let mse = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| {
            let d = x as f64 - y as f64;
            d * d
        })
        .sum::<f64>()
        / a.len() as f64;
    if !mse.is_finite() {
        return Err(Error::param("psnr", "images hold non-finite samples"));
    }
    Ok(if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (peak * peak / mse).log10()
    })
}

/// PSNR (dB) of two frames of the same size and channel count, over all samples; `peak` is 1.0
/// for normalised frames.
pub fn psnr_frames(a: &crate::frame::Frame, b: &crate::frame::Frame, peak: f64) -> Result<f64> {
    if (a.width, a.height, a.channels) != (b.width, b.height, b.channels) {
        return Err(Error::param(
            "psnr",
            format!(
                "frames differ: {}×{}×{} vs {}×{}×{}",
                a.width, a.height, a.channels, b.width, b.height, b.channels
            ),
        ));
    }
    psnr(&a.data, &b.data, peak)
}

/// Frame times in seconds, `i / fps` for `i = 0..n`.
pub fn frame_times(n: usize, fps: f64) -> Vec<f64> {
    (0..n).map(|i| i as f64 / fps).collect()
}

/// A reference history resampled onto the video's times.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Resampled {
    /// Index of the first video time covered by the reference.
    pub start: usize,
    /// Interpolated reference values for video times `start .. start + values.len()`.
    pub values: Vec<f64>,
}

/// Linear interpolation of a reference history (`ref_time_s` in s, strictly increasing, with
/// `ref_value` in its own unit) at the video's times `video_time_s` (s, non-decreasing).
///
/// Only video times inside the reference's time range are covered (no extrapolation); they are
/// contiguous, so the result is a start index and a run of values. Errors: mismatched lengths,
/// fewer than 2 reference samples, reference times not strictly increasing, video times
/// decreasing, or time ranges that do not overlap (the message gives both ranges).
pub fn resample_linear(
    ref_time_s: &[f64],
    ref_value: &[f64],
    video_time_s: &[f64],
) -> Result<Resampled> {
    if ref_time_s.len() != ref_value.len() {
        return Err(Error::param(
            "reference",
            format!("{} times but {} values", ref_time_s.len(), ref_value.len()),
        ));
    }
    if ref_time_s.len() < 2 {
        return Err(Error::param(
            "reference",
            "needs at least 2 samples to interpolate",
        ));
    }
    check_finite("reference time_s", ref_time_s)?;
    check_finite("reference values", ref_value)?;
    check_finite("video time_s", video_time_s)?;
    if let Some(i) = ref_time_s.windows(2).position(|w| w[1] <= w[0]) {
        return Err(Error::param(
            "reference",
            format!(
                "time_s must increase strictly; row {} ({} s) follows {} s",
                i + 1,
                ref_time_s[i + 1],
                ref_time_s[i]
            ),
        ));
    }
    if let Some(i) = video_time_s.windows(2).position(|w| w[1] < w[0]) {
        return Err(Error::param(
            "video times",
            format!("decrease at frame {}", i + 1),
        ));
    }
    let (t0, t1) = (ref_time_s[0], ref_time_s[ref_time_s.len() - 1]);
    // Tolerate rounding in times written to CSV with few digits.
    let tol = 1e-9 * (t1 - t0).abs().max(1.0);
    let start = video_time_s.partition_point(|&t| t < t0 - tol);
    let end = video_time_s.partition_point(|&t| t <= t1 + tol);
    if start >= end {
        let (v0, v1) = match (video_time_s.first(), video_time_s.last()) {
            (Some(a), Some(b)) => (*a, *b),
            _ => (f64::NAN, f64::NAN),
        };
        return Err(Error::param(
            "reference",
            format!(
                "its time range {t0}..{t1} s does not overlap the video's {v0}..{v1} s; \
                 check the reference's time_s column and --fps"
            ),
        ));
    }
    let mut values = Vec::with_capacity(end - start);
    let mut k = 0usize;
    for &t in &video_time_s[start..end] {
        let t = t.clamp(t0, t1);
        while k + 2 < ref_time_s.len() && ref_time_s[k + 1] < t {
            k += 1;
        }
        let (ta, tb) = (ref_time_s[k], ref_time_s[k + 1]);
        let w = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
        values.push(ref_value[k] + w * (ref_value[k + 1] - ref_value[k]));
    }
    Ok(Resampled { start, values })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn p2p_range() {
        assert_eq!(peak_to_peak(&[1.0, -2.0, 3.5, 0.0]).unwrap(), 5.5);
        assert!(peak_to_peak(&[]).is_err());
        assert!(peak_to_peak(&[1.0, f64::NAN]).is_err());
    }

    #[test]
    fn sine_fit_noisy() {
        // 5 Hz at 125 fps, p2p 5.8, offset 1.3, deterministic pseudo-noise of rms ~0.1.
        let fs = 125.0;
        let mut seed = 12345u64;
        let mut noise = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.35
        };
        let x: Vec<f64> = (0..200)
            .map(|n| {
                let t = n as f64 / fs;
                2.9 * (std::f64::consts::TAU * 5.0 * t + 0.4).sin() + 1.3 + noise()
            })
            .collect();
        let fit = sine_fit(&x, fs).unwrap();
        assert!(close(fit.frequency_hz, 5.0, 0.01), "{fit:?}");
        assert!(close(2.0 * fit.amplitude, 5.8, 0.03), "{fit:?}");
        assert!(close(fit.offset, 1.3, 0.02), "{fit:?}");
        assert!(close(fit.phase_rad, 0.4, 0.02), "{fit:?}");
        // The range is inflated by the noise; the fit is not.
        assert!(peak_to_peak(&x).unwrap() > 5.9);
        assert!(close(peak_to_peak_sine(&x, fs).unwrap(), 5.8, 0.03));
    }

    #[test]
    fn sine_fit_exact_non_integer_cycles() {
        let x: Vec<f64> = (0..37)
            .map(|n| 0.7 * (std::f64::consts::TAU * 0.0731 * n as f64).cos())
            .collect();
        let fit = sine_fit(&x, 1.0).unwrap();
        assert!(close(fit.frequency_hz, 0.0731, 1e-6), "{fit:?}");
        assert!(close(fit.amplitude, 0.7, 1e-6), "{fit:?}");
        assert!(fit.rms_residual < 1e-6);
        assert!(sine_fit(&x[..3], 1.0).is_err());
        assert!(sine_fit(&x, 0.0).is_err());
    }

    #[test]
    fn eq21_eq22() {
        assert!(close(expected_magnified(5.8, 4.0), 29.0, 1e-12));
        // measured 30 against expected 29: 3.448 %.
        assert!(close(
            percent_error(30.0, 5.8, 4.0).unwrap(),
            100.0 / 29.0,
            1e-12
        ));
        assert_eq!(percent_error(5.8, 5.8, 0.0).unwrap(), 0.0);
        assert!(percent_error(1.0, 0.0, 1.0).is_err());
        assert!(percent_error(1.0, 1.0, -1.0).is_err());
    }

    #[test]
    fn trac_known_vectors() {
        // Mean-removed: a = [-1, 0, 1], b = [1 2 4] - 7/3 = [-4/3, -1/3, 5/3].
        // a·b = 3, a·a = 2, b·b = (16 + 1 + 25)/9 = 42/9. TRAC = 9 / (2 · 42/9) = 81/84.
        let t = trac(&[1.0, 2.0, 3.0], &[1.0, 2.0, 4.0]).unwrap();
        assert!(close(t, 81.0 / 84.0, 1e-12), "{t}");
        // Scale- and sign-blind, and offset-blind.
        assert!(close(
            trac(&[1.0, 2.0, 3.0], &[-10.0, -20.0, -30.0]).unwrap(),
            1.0,
            1e-12
        ));
        // Orthogonal after mean removal: [1,-1,1,-1] vs [1,1,-1,-1].
        assert!(close(
            trac(&[1.0, -1.0, 1.0, -1.0], &[1.0, 1.0, -1.0, -1.0]).unwrap(),
            0.0,
            1e-12
        ));
        assert!(trac(&[1.0, 2.0], &[1.0]).is_err());
        assert!(trac(&[1.0, 1.0], &[1.0, 2.0]).is_err());
    }

    #[test]
    fn line_and_psi_exact() {
        let alphas = [0.0, 2.0, 4.0, 6.0, 8.0];
        // ϕ = 0.3 + 5.0 α  → ψ = 5.8 / 5 = 1.16, R² = 1.
        let phi: Vec<f64> = alphas.iter().map(|a| 0.3 + 5.0 * a).collect();
        let s = scaling_factor(5.8, &alphas, &phi).unwrap();
        assert!(close(s.line.slope, 5.0, 1e-12));
        assert!(close(s.line.intercept, 0.3, 1e-12));
        assert!(close(s.line.r2, 1.0, 1e-12));
        assert!(close(s.psi, 1.16, 1e-12));
        let scaled = scaled_magnitudes(s.psi, &phi);
        assert!(close(scaled[4], 1.16 * 40.3, 1e-12));
    }

    #[test]
    fn line_with_noise_hand_computed() {
        // y = 1 + 2x + e with e = [+0.1, -0.1, -0.1, +0.1] at x = 0..3.
        // Σe·(x−1.5) = 0.1·(−1.5) − 0.1·(−0.5) − 0.1·0.5 + 0.1·1.5 = 0 → slope 2 exactly,
        // intercept 1; SS_res = 0.04; SS_tot = Σ(2(x−1.5) + e)² = 20 + 0.04 + 2·Σ2(x−1.5)e = 20.04.
        let x = [0.0, 1.0, 2.0, 3.0];
        let y = [1.1, 2.9, 4.9, 7.1];
        let f = line_fit(&x, &y).unwrap();
        assert!(close(f.slope, 2.0, 1e-12), "{f:?}");
        assert!(close(f.intercept, 1.0, 1e-12), "{f:?}");
        assert!(close(f.r2, 1.0 - 0.04 / 20.04, 1e-12), "{f:?}");
        assert!(line_fit(&[1.0, 1.0], &[1.0, 2.0]).is_err());
        assert!(line_fit(&[1.0], &[1.0]).is_err());
        assert!(scaling_factor(5.8, &[0.0, 1.0], &[2.0, 2.0]).is_err());
        assert!(scaling_factor(0.0, &[0.0, 1.0], &[2.0, 3.0]).is_err());
    }

    #[test]
    fn bound_table1() {
        // λ' = 220 px (box width of Table 1), δ' = 5.8 px: α < 220 / 11.6 = 18.9655…
        let b = magnification_bound(220.0, 5.8, 1.0).unwrap();
        assert!(close(b.alpha_bound, 18.965517241379, 1e-9));
        assert_eq!(format!("{:.2}", b.alpha_bound), "18.97");
        assert_eq!(b.alpha_max, b.alpha_bound);
        let h = magnification_bound(220.0, 5.8, 0.5).unwrap();
        assert!(close(h.alpha_max, 9.482758620689, 1e-9));
        for (l, d, e) in [(0.0, 5.8, 1.0), (220.0, -1.0, 1.0), (220.0, 5.8, 0.0)] {
            let err = magnification_bound(l, d, e).unwrap_err();
            assert!(matches!(err, Error::Param { .. }), "{err}");
        }
        assert!(magnification_bound(f64::NAN, 5.8, 1.0).is_err());
    }

    #[test]
    fn psnr_known() {
        // MSE = (0.1² + 0)/2 = 0.005 → PSNR = 10 log10(1/0.005) = 23.0103 dB.
        let p = psnr(&[0.5, 0.2], &[0.6, 0.2], 1.0).unwrap();
        assert!(close(p, 10.0 * 200f64.log10(), 1e-5), "{p}");
        assert_eq!(psnr(&[0.5], &[0.5], 1.0).unwrap(), f64::INFINITY);
        // 8-bit style: every sample off by 1 with peak 255 → 20 log10(255) = 48.13 dB.
        let a = vec![10.0f32; 16];
        let b = vec![11.0f32; 16];
        assert!(close(
            psnr(&a, &b, 255.0).unwrap(),
            20.0 * 255f64.log10(),
            1e-9
        ));
        assert!(psnr(&[0.0], &[0.0, 1.0], 1.0).is_err());
    }

    #[test]
    fn resample() {
        let rt = [0.0, 1.0, 2.0];
        let rv = [0.0, 10.0, 0.0];
        let r = resample_linear(&rt, &rv, &[-0.5, 0.0, 0.25, 1.5, 2.0, 2.5]).unwrap();
        assert_eq!(r.start, 1);
        assert_eq!(r.values, vec![0.0, 2.5, 5.0, 0.0]);
        let e = resample_linear(&rt, &rv, &[3.0, 4.0]).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("does not overlap"), "{msg}");
        assert!(msg.contains("0..2 s") && msg.contains("3..4 s"), "{msg}");
        assert!(resample_linear(&[0.0, 0.0], &[1.0, 2.0], &[0.0]).is_err());
        assert!(resample_linear(&[0.0, 1.0], &[1.0], &[0.0]).is_err());
        assert!(resample_linear(&[0.0, 1.0], &[1.0, 2.0], &[0.5, 0.1]).is_err());
    }
}
