//! The L1 error of a Gabor wavelet shifted by δ against the unshifted envelope (Eq. 7, Fig. 4b).

use crate::error::{Error, Result};

/// Eq. 7: `L1(δ) = Σ_j | e^{2πiω₀(x_j−δ)} (e^{−(x_j−δ)²/(2σ²)} − e^{−x_j²/(2σ²)}) |`.
///
/// `sigma` σ is the envelope width in px, `omega0` ω₀ the centre frequency in cycles per px,
/// `points` the sample positions x_j in px, `delta` the shift δ in px. The result is in the
/// envelope's unit (dimensionless, summed over the points).
///
/// The carrier has modulus 1, so the value equals `Σ_j |g(x_j − δ) − g(x_j)|` with the Gaussian
/// envelope g and does not depend on ω₀; the complex product is still formed literally so the
/// code reads as Eq. 7. `L1(0) = 0`.
pub fn gabor_l1(sigma: f64, omega0: f64, points: &[f64], delta: f64) -> f64 {
    let two_s2 = 2.0 * sigma * sigma;
    points
        .iter()
        .map(|&x| {
            let (s, c) = (std::f64::consts::TAU * omega0 * (x - delta)).sin_cos();
            let d = (-(x - delta) * (x - delta) / two_s2).exp() - (-x * x / two_s2).exp();
            (c * d).hypot(s * d)
        })
        .sum()
}

/// `n` sample points centred on 0 with the given spacing (px): `x_j = (j − (n−1)/2) · spacing`.
pub fn centred_points(n: usize, spacing: f64) -> Vec<f64> {
    let c = (n as f64 - 1.0) / 2.0;
    (0..n).map(|j| (j as f64 - c) * spacing).collect()
}

/// Shifts from `start` to `end` inclusive (px) in steps of `step` (px), as `--shifts A:B:STEP`.
/// The end is included when it lies within `step·1e-9` of a grid point. Errors when `step ≤ 0`,
/// `end < start`, a value is not finite, or the sweep would exceed 10⁷ points.
pub fn shift_range(start: f64, end: f64, step: f64) -> Result<Vec<f64>> {
    if !(start.is_finite() && end.is_finite() && step.is_finite()) {
        return Err(Error::param("shifts", "start, end and step must be finite"));
    }
    if step <= 0.0 {
        return Err(Error::param("shifts", format!("step {step}: must be > 0")));
    }
    if end < start {
        return Err(Error::param(
            "shifts",
            format!("end {end} is below start {start}"),
        ));
    }
    let n = ((end - start) / step + 1e-9).floor() as u64 + 1;
    if n > 10_000_000 {
        return Err(Error::param(
            "shifts",
            format!("{n} shifts: use a larger step (at most 10⁷ points)"),
        ));
    }
    Ok((0..n).map(|i| start + i as f64 * step).collect())
}

/// Eq. 7 for each shift: `(δ, L1(δ))` pairs, δ in px (Fig. 4b).
pub fn gabor_sweep(sigma: f64, omega0: f64, points: &[f64], shifts: &[f64]) -> Vec<(f64, f64)> {
    shifts
        .iter()
        .map(|&d| (d, gabor_l1(sigma, omega0, points, d)))
        .collect()
}

/// Gabor model of one pyramid level: centre frequency, envelope width, and the Eq. 7 error of
/// shifting it by given amounts.
#[derive(Clone, Debug, serde::Serialize)]
pub struct LevelGabor {
    /// Level, 0 = finest.
    pub level: usize,
    /// Centre frequency ω₀ of the level's radial response, cycles/px (|F|²-weighted mean along
    /// the orientation-0 axis).
    pub omega0_cpp: f64,
    /// Envelope width σ of the equivalent Gabor wavelet, px: `1 / (2π σ_f)` with σ_f the
    /// frequency spread of the response (`√2 ×` the |F|²-weighted standard deviation, exact for
    /// a Gaussian response).
    pub sigma_px: f64,
    /// `(shift δ in px, L1(δ) / Σ_j g(x_j))`: Eq. 7 relative to the envelope's own L1 mass
    /// (0 = faithful, ≈2 = the shifted envelope no longer overlaps), points `x_j` every px over
    /// ±4σ.
    pub errors: Vec<(f64, f64)>,
}

/// The Gabor model of every level of `bank` (orientation 0) and the relative Eq. 7 error at each
/// shift in `shifts` (px).
pub fn level_gabor(bank: &crate::pyramid::FilterBank, shifts: &[f64]) -> Vec<LevelGabor> {
    let (h, w) = (bank.height, bank.width);
    let mut out = Vec::new();
    for level in 0..bank.levels {
        let Some(b) = bank
            .bands
            .iter()
            .find(|b| b.level == level && b.orientation == 0)
        else {
            continue;
        };
        let c = &b.crop;
        let i = (h / 2).saturating_sub(c.row0).min(c.height - 1);
        let (mut s0, mut s1, mut s2) = (0.0, 0.0, 0.0);
        for j in 0..c.width {
            let f = (c.col0 as f64 + j as f64 - (w / 2) as f64) / w as f64;
            if f <= 0.0 {
                continue;
            }
            let p = b.filter[i * c.width + j].powi(2);
            s0 += p;
            s1 += p * f;
            s2 += p * f * f;
        }
        if s0 <= 0.0 {
            continue;
        }
        let mean = s1 / s0;
        // At least the spread of one frequency bin (a level resolved by one or two samples).
        let sd = (s2 / s0 - mean * mean)
            .max(0.0)
            .sqrt()
            .max(1.0 / (w as f64 * 12f64.sqrt()));
        let sigma_f = std::f64::consts::SQRT_2 * sd;
        let sigma = if sigma_f > 0.0 {
            1.0 / (std::f64::consts::TAU * sigma_f)
        } else {
            f64::INFINITY
        };
        let n = (8.0 * sigma.min(1e4)).ceil() as usize + 1;
        let pts = centred_points(n, 1.0);
        let mass: f64 = pts
            .iter()
            .map(|x| (-x * x / (2.0 * sigma * sigma)).exp())
            .sum();
        out.push(LevelGabor {
            level,
            omega0_cpp: mean,
            sigma_px: sigma,
            errors: shifts
                .iter()
                .map(|&d| (d, gabor_l1(sigma, mean, &pts, d) / mass.max(1e-300)))
                .collect(),
        });
    }
    out
}

/// The Gabor-shift L1 error (Eq. 7, Fig. 4b) of a Gaussian of width `sigma` px and centre
/// frequency `omega0` cycles/px over `points` samples, for the shifts `"A:B:STEP"` px: written
/// as a CSV (`shift_px,l1_error`) at `output` and a PNG plot beside it (each whole or not at
/// all). Returns the PNG's path.
pub fn write_gabor_error(
    sigma: f64,
    omega0: f64,
    points: usize,
    shifts: &str,
    output: &std::path::Path,
) -> crate::error::Result<std::path::PathBuf> {
    use crate::error::Error;
    if !(sigma.is_finite() && sigma > 0.0) {
        return Err(Error::param(
            "sigma",
            format!("must be > 0 px, got {sigma}"),
        ));
    }
    if !(omega0.is_finite() && omega0 > 0.0) {
        return Err(Error::param(
            "omega0",
            format!("must be > 0 cycles/px, got {omega0}"),
        ));
    }
    if points < 2 {
        return Err(Error::param("points", "need at least 2 sample points"));
    }
    let parts: Vec<f64> = shifts
        .split(':')
        .map(|s| s.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::param("shifts", format!("expected A:B:STEP, got {shifts:?}")))?;
    if parts.len() != 3 {
        return Err(Error::param(
            "shifts",
            format!("expected A:B:STEP, got {shifts:?}"),
        ));
    }
    let shifts = shift_range(parts[0], parts[1], parts[2])?;
    let pts = centred_points(points, 1.0);
    let rows = gabor_sweep(sigma, omega0, &pts, &shifts);
    let mut csv = String::from("shift_px,l1_error\n");
    for (d, e) in &rows {
        csv.push_str(&format!("{d},{e}\n"));
    }
    crate::util::write_atomic(output, csv.as_bytes())?;
    let png = output.with_extension("png");
    let tmp = png.with_extension("partial.png");
    use crate::plots::{line_plot, Series, Style};
    line_plot(
        &tmp,
        &format!("Gabor-shift L1 error (Eq. 7), σ = {sigma} px, ω₀ = {omega0} cycles/px"),
        "shift δ (px)",
        "L1 error",
        &[Series::new(
            "L1(δ)",
            rows.iter().map(|r| r.0).collect(),
            rows.iter().map(|r| r.1).collect(),
            Style::Line,
        )],
    )
    .map_err(|e| Error::io(&png, std::io::Error::other(e)))?;
    std::fs::rename(&tmp, &png).map_err(|e| Error::io(&png, e))?;
    Ok(png)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_at_zero_and_monotone_to_quarter_cycle() {
        let pts = centred_points(101, 0.1);
        for sigma in [1.0, 2.0, 5.0] {
            assert_eq!(gabor_l1(sigma, 0.25, &pts, 0.0), 0.0);
            let shifts = shift_range(0.0, std::f64::consts::FRAC_PI_2, 0.01).unwrap();
            let sweep = gabor_sweep(sigma, 0.25, &pts, &shifts);
            for w in sweep.windows(2) {
                assert!(w[1].1 > w[0].1, "σ={sigma}: {:?} then {:?}", w[0], w[1]);
            }
        }
    }

    #[test]
    fn hand_computed_single_point() {
        // One point at x = 0, σ = 1, δ = 1: |e^{-1/2} − 1| = 0.393469…
        let v = gabor_l1(1.0, 0.3, &[0.0], 1.0);
        assert!((v - (1.0 - (-0.5f64).exp())).abs() < 1e-12);
        // Independent of ω₀.
        assert!((gabor_l1(1.0, 0.0, &[0.0], 1.0) - v).abs() < 1e-12);
    }

    #[test]
    fn level_model_is_an_octave_apart() {
        use crate::pyramid::{FilterBank, Pyramid, PyramidSpec};
        let bank = FilterBank::new(128, 128, &PyramidSpec::new(Pyramid::Octave)).unwrap();
        let lv = level_gabor(&bank, &[0.0, 1.0, 4.0]);
        assert_eq!(lv.len(), bank.levels);
        for w in lv.windows(2) {
            let r = w[0].omega0_cpp / w[1].omega0_cpp;
            assert!((1.8..2.2).contains(&r), "octave ratio {r}");
            assert!(w[1].sigma_px > 1.6 * w[0].sigma_px);
        }
        for l in &lv {
            assert_eq!(l.errors[0].1, 0.0);
            assert!(l.errors[2].1 > l.errors[1].1 && l.errors[2].1 <= 2.0);
        }
        // Coarser levels (wider envelopes) suffer less from the same shift.
        assert!(lv[0].errors[1].1 > lv[lv.len() - 1].errors[1].1);
    }

    #[test]
    fn ranges() {
        assert_eq!(centred_points(3, 2.0), vec![-2.0, 0.0, 2.0]);
        let r = shift_range(0.0, 1.0, 0.25).unwrap();
        assert_eq!(r, vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(shift_range(0.0, 0.3, 0.1).unwrap().len(), 4);
        assert!(shift_range(0.0, 1.0, 0.0).is_err());
        assert!(shift_range(1.0, 0.0, 0.1).is_err());
    }
}
