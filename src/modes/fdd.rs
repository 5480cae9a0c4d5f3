//! Frequency domain decomposition (FDD) and its enhanced form (EFDD).
//!
//! At each frequency line the cross-spectral density matrix of all channels is
//! `G(f) = A(f) A(f)ᴴ` with `A = [X_1 … X_K] · √(c/(fs U K))` the segment spectra of the
//! channels side by side (see [`super::spectrum`]). Its eigenvalues are the squared singular
//! values of `A`, so `G` is never formed: the Hermitian eigenproblem is solved on the smaller of
//! `A Aᴴ` (channels²) and `Aᴴ A` (segments²), and `u₁ = A v₁ / σ₁` in the second case. Cost per
//! line `O(min(C, K)² · max(C, K))`. The first singular value `s₁(f) = σ₁²` (px²/Hz) peaks at
//! the modes; the shape is its singular vector `u₁` at the peak.
//!
//! EFDD: the SDOF bell of a mode is `s₁ − s₂` (the second singular value is the noise floor
//! under a well-separated mode) on the lines around the peak whose `u₁` has a modal
//! assurance criterion (MAC) of at least [`BELL_MAC`] with the peak's, zero elsewhere. Its inverse
//! transform (zero-padded ×4 in time resolution) is the mode's autocorrelation `R(τ)`, divided by
//! the autocorrelation of the Hann window to undo the segments' windowing. The damped frequency
//! comes from a straight-line fit to the zero crossings of `R` (half a period apart), the damping
//! ratio from the logarithmic decrement of its extrema from `|R/R(0)| = 0.95` down to
//! the first below 0.3 (the later lags are more estimation noise than decay)
//! (`ζ = δ/√(4π² + δ²)`), and the natural frequency is `f_d/√(1 − ζ²)`. Beside it, the
//! half-power estimate `ζ ≈ (f₂ − f₁)/(2 f₀)` from the bell's half-power points, which the
//! Hann window widens by about a line (so it over-estimates light damping at coarse
//! resolution).

use nalgebra::{DMatrix, DVector};
use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

/// Lines whose first singular vector has at least this MAC with the peak's form the bell.
pub const BELL_MAC: f64 = 0.8;

/// The largest singular values of one line and the first singular vector.
#[derive(Clone, Debug)]
pub struct LineSvd {
    /// `σ₁²`, the first eigenvalue of the cross-spectral matrix.
    pub s1: f64,
    /// `σ₂²` (0 with one channel or one segment).
    pub s2: f64,
    /// Unit first singular vector (one entry per channel).
    pub u1: Vec<Complex<f64>>,
}

/// The FDD of one line: `a` holds the segment spectra, `a[k · channels + c]`, already scaled
/// (module docs).
pub fn line_svd(a: &[Complex<f64>], channels: usize, segments: usize) -> LineSvd {
    assert_eq!(a.len(), channels * segments);
    let m = DMatrix::from_fn(channels, segments, |c, k| a[k * channels + c]);
    let (vals, vecs, from_gram) = if channels <= segments {
        let g = &m * m.adjoint();
        let e = g.symmetric_eigen();
        (e.eigenvalues, e.eigenvectors, false)
    } else {
        let g = m.adjoint() * &m;
        let e = g.symmetric_eigen();
        (e.eigenvalues, e.eigenvectors, true)
    };
    let mut order: Vec<usize> = (0..vals.len()).collect();
    order.sort_by(|&i, &j| vals[j].total_cmp(&vals[i]));
    let s1 = vals[order[0]].max(0.0);
    let s2 = order.get(1).map(|&i| vals[i].max(0.0)).unwrap_or(0.0);
    let v: DVector<Complex<f64>> = vecs.column(order[0]).into_owned();
    let u: DVector<Complex<f64>> = if from_gram { &m * v } else { v };
    let norm = u.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
    let u1 = if norm > 0.0 {
        u.iter().map(|z| z / norm).collect()
    } else {
        vec![Complex::default(); channels]
    };
    LineSvd { s1, s2, u1 }
}

/// Modal assurance criterion `|aᴴb|² / (aᴴa · bᴴb)` (0 when either is zero).
pub fn mac(a: &[Complex<f64>], b: &[Complex<f64>]) -> f64 {
    let ab: Complex<f64> = a.iter().zip(b).map(|(x, y)| x.conj() * y).sum();
    let aa: f64 = a.iter().map(|x| x.norm_sqr()).sum();
    let bb: f64 = b.iter().map(|x| x.norm_sqr()).sum();
    if aa > 0.0 && bb > 0.0 {
        ab.norm_sqr() / (aa * bb)
    } else {
        0.0
    }
}

/// What EFDD and the half-power method say about one mode.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ModeFit {
    /// Natural frequency, Hz (EFDD; the refined peak where EFDD had too few crossings).
    pub frequency_hz: f64,
    /// Damping ratio (EFDD log decrement; `None` where the bell gave too few extrema).
    pub damping_ratio: Option<f64>,
    /// Damping ratio from the half-power bandwidth of the bell.
    pub damping_half_power: Option<f64>,
    /// Lines of the bell, `lo..=hi`.
    pub bell: (usize, usize),
    /// Zero crossings used.
    pub crossings: usize,
}

/// EFDD of the mode at line `peak`: `s1[l]` the first singular value of every line
/// `0..=n/2` (zero outside the analysed band), `floor` a noise floor subtracted from the bell
/// (the second singular value, where there is more than one channel), `u1(l)` its vector (`None` outside the band),
/// `n` the segment length, `fs` the sampling rate (Hz).
pub fn efdd<'a>(
    s1: &[f64],
    floor: Option<&[f64]>,
    u1: &dyn Fn(usize) -> Option<&'a [Complex<f64>]>,
    peak: usize,
    n: usize,
    fs: f64,
) -> ModeFit {
    let lines = n / 2 + 1;
    let df = fs / n as f64;
    let up = u1(peak).expect("peak inside the band");
    let inside = |l: usize| u1(l).is_some_and(|u| mac(u, up) >= BELL_MAC) && s1[l] > 0.0;
    let mut lo = peak;
    while lo > 1 && inside(lo - 1) {
        lo -= 1;
    }
    let mut hi = peak;
    while hi + 1 < lines && inside(hi + 1) {
        hi += 1;
    }
    let refined = super::spectrum::peak_at(s1, peak, lo, hi + 1, df);
    let hp = {
        let (f1, f2) = (refined.low_hz, refined.high_hz);
        let ok = f1 > lo as f64 * df - 1e-12 && f2 < hi as f64 * df + 1e-12 && f2 > f1;
        ok.then(|| (f2 - f1) / (2.0 * refined.frequency_hz))
    };
    // The bell's autocorrelation, 4× finer in lag.
    let up4 = 4;
    let m = n * up4;
    let mut spec = vec![Complex::new(0.0, 0.0); m];
    for l in lo..=hi {
        let v = (s1[l] - floor.map(|f| f[l]).unwrap_or(0.0)).max(0.0);
        spec[l] = Complex::new(v, 0.0);
        if l != 0 {
            spec[m - l] = Complex::new(v, 0.0);
        }
    }
    FftPlanner::new().plan_fft_inverse(m).process(&mut spec);
    // Linear autocorrelation of the window at lag τ (in samples), interpolated at τ = j/4.
    let cw = hann_autocorrelation(n);
    let lag_w = |tau: f64| -> f64 {
        let t0 = tau.floor() as usize;
        let fr = tau - t0 as f64;
        let at = |t: usize| cw.get(t).copied().unwrap_or(0.0);
        at(t0) * (1.0 - fr) + at(t0 + 1) * fr
    };
    let half = m / 2;
    let r: Vec<f64> = (0..half)
        .map(|j| {
            let c = lag_w(j as f64 / up4 as f64);
            if c > 0.05 {
                spec[j].re / c
            } else {
                0.0
            }
        })
        .collect();
    let dt = 1.0 / (fs * up4 as f64);
    let r0 = r[0];
    let mut crossings = Vec::new();
    let mut extrema = Vec::new();
    let mut last = 0usize;
    let limit = r
        .iter()
        .position(|&v| v == 0.0)
        .unwrap_or(r.len())
        .min(r.len());
    for j in 1..limit {
        if (r[j - 1] > 0.0) != (r[j] > 0.0) {
            let t = (j - 1) as f64 + r[j - 1] / (r[j - 1] - r[j]);
            crossings.push(t * dt);
            // The extremum between this crossing and the previous one.
            if last > 0 {
                let v = r[last..j].iter().map(|x| x.abs()).fold(0.0, f64::max);
                extrema.push((crossings.len() - 1, v / r0.abs()));
            }
            last = j;
        }
    }
    // ln|r_k| = −k δ/2 (k half periods after τ = 0), over the first stretch of extrema from
    // 0.95 down to 0.3 of R(0): later lags hold more estimation noise than decay.
    let pts: Vec<(f64, f64)> = extrema
        .iter()
        .skip_while(|(_, v)| *v > 0.95)
        .take_while(|(_, v)| *v >= 0.3)
        .map(|&(k, v)| (k as f64, v.ln()))
        .collect();
    // The crossings up to the last extremum of the fitted stretch (at least 8 when there are).
    let last_k = extrema
        .iter()
        .take_while(|(_, v)| *v >= 0.3)
        .last()
        .map(|e| e.0)
        .unwrap_or(crossings.len());
    let crossings = &crossings[..crossings.len().min(last_k.max(8))];
    let fd = if crossings.len() >= 3 {
        // t_i = t_0 + i / (2 f_d).
        let nn = crossings.len() as f64;
        let mi = (nn - 1.0) / 2.0;
        let mt = crossings.iter().sum::<f64>() / nn;
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for (i, t) in crossings.iter().enumerate() {
            sxy += (i as f64 - mi) * (t - mt);
            sxx += (i as f64 - mi) * (i as f64 - mi);
        }
        let slope = sxy / sxx;
        (slope > 0.0).then(|| 1.0 / (2.0 * slope))
    } else {
        None
    };
    let zeta = if pts.len() >= 2 {
        let nn = pts.len() as f64;
        let mx = pts.iter().map(|p| p.0).sum::<f64>() / nn;
        let my = pts.iter().map(|p| p.1).sum::<f64>() / nn;
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
        let delta = -2.0 * sxy / sxx;
        (delta > 0.0).then(|| delta / (4.0 * std::f64::consts::PI.powi(2) + delta * delta).sqrt())
    } else {
        None
    };
    let frequency_hz = match fd {
        Some(fd) if (fd - refined.frequency_hz).abs() <= df => {
            fd / (1.0 - zeta.unwrap_or(0.0).powi(2)).sqrt()
        }
        _ => refined.frequency_hz,
    };
    ModeFit {
        frequency_hz,
        damping_ratio: zeta,
        damping_half_power: hp,
        bell: (lo, hi),
        crossings: crossings.len(),
    }
}

/// The linear autocorrelation of the `n`-sample Hann window at lags `0..n`, normalised by its
/// energy (1 at lag 0): what Welch's segments multiply a correlation function by.
fn hann_autocorrelation(n: usize) -> Vec<f64> {
    let window = super::spectrum::hann(n);
    let u: f64 = window.iter().map(|w| w * w).sum();
    (0..n)
        .map(|t| (0..n - t).map(|k| window[k] * window[k + t]).sum::<f64>() / u)
        .collect()
}

/// The SDOF bell fitted in the frequency domain: natural frequency and damping ratio.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SdofFit {
    /// Natural frequency, Hz.
    pub frequency_hz: f64,
    /// Damping ratio.
    pub damping_ratio: f64,
}

/// Lines on each side of the peak that the frequency-domain fit uses at least, and at most.
pub const FIT_LINES: (usize, usize) = (4, 8);

/// The expected Welch density of a single-degree-of-freedom displacement driven by white noise,
/// up to scale, at lines `lines` of segments of `n` samples (Hann) at `fs` Hz: the
/// transform of its autocorrelation `R(τ) = e^{−ζω|τ|} (cos ω_d τ + ζ/√(1−ζ²) sin ω_d|τ|)`
/// times the Hann window's own autocorrelation (the leakage that widens a lightly damped
/// bell by about a line at coarse resolution). `cos_table[l][τ] = cos(2π l τ / n)`.
fn sdof_density(fn_hz: f64, zeta: f64, fs: f64, cw: &[f64], cos_table: &[Vec<f64>]) -> Vec<f64> {
    let wn = 2.0 * std::f64::consts::PI * fn_hz;
    let q = (1.0 - zeta * zeta).sqrt();
    let wd = wn * q;
    let x: Vec<f64> = cw
        .iter()
        .enumerate()
        .map(|(tau, c)| {
            let t = tau as f64 / fs;
            let r = (-zeta * wn * t).exp() * ((wd * t).cos() + zeta / q * (wd * t).sin());
            if tau == 0 {
                r * c
            } else {
                2.0 * r * c
            }
        })
        .collect();
    cos_table
        .iter()
        .map(|row| row.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>())
        .collect()
}

/// The Whittle negative log-likelihood of the bell `p` under `A·g + B` (`g` the model's shape,
/// `A > 0` its scale and `B ≥ 0` a white floor, both profiled out by Fisher scoring).
fn whittle(p: &[f64], g: &[f64]) -> f64 {
    let gmax = g.iter().cloned().fold(0.0, f64::max);
    if gmax.is_nan() || gmax <= 0.0 {
        return f64::INFINITY;
    }
    let g: Vec<f64> = g.iter().map(|v| v.max(1e-9 * gmax)).collect();
    let mut a = p.iter().zip(&g).map(|(p, g)| p / g).sum::<f64>() / p.len() as f64;
    let mut b = 0.0;
    for _ in 0..30 {
        let (mut m00, mut m01, mut m11, mut v0, mut v1) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (p, g) in p.iter().zip(&g) {
            let s = a * g + b;
            let w = 1.0 / (s * s);
            m00 += w * g * g;
            m01 += w * g;
            m11 += w;
            v0 += w * g * p;
            v1 += w * p;
        }
        let det = m00 * m11 - m01 * m01;
        if det.is_nan() || det <= 0.0 {
            break;
        }
        let (na, nb) = ((m11 * v0 - m01 * v1) / det, (m00 * v1 - m01 * v0) / det);
        let (na, nb) = if nb < 0.0 { (v0 / m00, 0.0) } else { (na, nb) };
        if na.is_nan() || na <= 0.0 {
            break;
        }
        let done = (na - a).abs() <= 1e-9 * a && (nb - b).abs() <= 1e-9 * (a * gmax);
        a = na;
        b = nb;
        if done {
            break;
        }
    }
    p.iter()
        .zip(&g)
        .map(|(p, g)| {
            let s = a * g + b;
            s.ln() + p / s
        })
        .sum()
}

/// Fit the SDOF bell of the mode at line `peak` to the first singular value `s1` (lines
/// `0..=n/2`, zero outside the analysed band) in the frequency domain: the Whittle
/// (maximum-likelihood) fit of [`sdof_density`] (leakage included) plus a white floor over the
/// lines `bell` widened to at least [`FIT_LINES`]`.0` and at most `.1` on each side of the peak,
/// kept inside `allowed` (the analysed band, and half-way to the neighbouring modes). The
/// search covers the natural frequency within 1.5 lines of the peak and the damping ratio from
/// 0.1 % to 30 % on a grid, refined three times. `None` where fewer than 5 lines are usable or the
/// best damping lies on the search's edge.
///
/// Why beside EFDD: the log decrement of the bell's autocorrelation uses a few extrema of a
/// noisy estimate. On 2 %-damped oscillators of 2,000 samples (the cantilever synthetic's
/// modal coordinates, 40 seeds, segments of 256) this fit's RMS error was 0.38 / 0.43 / 0.36 %
/// at 15 / 28 / 41 Hz against the log decrement's 0.68 / 0.52 / 0.33 % (within 25 % of the
/// truth in 31 / 31 / 34 of 40 seeds against 19 / 25 / 35).
pub fn sdof_fit(
    s1: &[f64],
    peak: usize,
    bell: (usize, usize),
    allowed: (usize, usize),
    n: usize,
    fs: f64,
) -> Option<SdofFit> {
    let lines = n / 2 + 1;
    let lo = bell
        .0
        .min(peak.saturating_sub(FIT_LINES.0))
        .max(peak.saturating_sub(FIT_LINES.1))
        .max(allowed.0)
        .max(1);
    let hi = bell
        .1
        .max(peak + FIT_LINES.0)
        .min(peak + FIT_LINES.1)
        .min(allowed.1)
        .min(lines - 1);
    let used: Vec<usize> = (lo..=hi).filter(|&l| s1[l] > 0.0).collect();
    if used.len() < 5 {
        return None;
    }
    let p: Vec<f64> = used.iter().map(|&l| s1[l]).collect();
    let cw = hann_autocorrelation(n);
    let cos_table: Vec<Vec<f64>> = used
        .iter()
        .map(|&l| {
            (0..n)
                .map(|t| (2.0 * std::f64::consts::PI * (l * t % n) as f64 / n as f64).cos())
                .collect()
        })
        .collect();
    let df = fs / n as f64;
    let cost = |f: f64, lz: f64| whittle(&p, &sdof_density(f, lz.exp(), fs, &cw, &cos_table));
    // Each round searches fc ± fspan and zc ± zspan (ln ζ, kept inside the bounds), then
    // centres on its best and narrows both spans to two of its steps.
    let (zlo, zhi) = (1e-3f64.ln(), 0.3f64.ln());
    let (mut fc, mut zc) = (peak as f64 * df, 0.5 * (zlo + zhi));
    let (mut fspan, mut zspan) = (1.5 * df, 0.5 * (zhi - zlo));
    let mut best = f64::INFINITY;
    for (nf, nz) in [(31usize, 41usize), (21, 21), (21, 21), (21, 21)] {
        let f0 = fc - fspan;
        let (z0, z1) = ((zc - zspan).max(zlo), (zc + zspan).min(zhi));
        let (mut bf, mut bz) = (fc, zc);
        for i in 0..nf {
            let f = f0 + 2.0 * fspan * i as f64 / (nf - 1) as f64;
            if !(f > 0.0 && f < fs / 2.0) {
                continue;
            }
            for j in 0..nz {
                let lz = z0 + (z1 - z0) * j as f64 / (nz - 1) as f64;
                let c = cost(f, lz);
                if c < best {
                    best = c;
                    bf = f;
                    bz = lz;
                }
            }
        }
        fc = bf;
        zc = bz;
        fspan = 2.0 * (2.0 * fspan / (nf - 1) as f64);
        zspan = 2.0 * (2.0 * zspan / (nz - 1) as f64);
    }
    let edge = 0.02;
    if !best.is_finite() || zc <= zlo + edge || zc >= zhi - edge {
        return None;
    }
    Some(SdofFit {
        frequency_hz: fc,
        damping_ratio: zc.exp(),
    })
}

/// The least relative standard deviation any estimator of a damping ratio `zeta` at
/// `frequency_hz` can have from a record of `seconds` of a white-noise-driven response:
/// `1/√(ζ ω T)` (the Whittle information of a resonance's half-width, amplitude profiled out).
/// 2 % at 15 Hz from 20 s: 16 %; from the beam's 0.5 s at 18 Hz: 94 %.
pub fn damping_spread_bound(zeta: f64, frequency_hz: f64, seconds: f64) -> f64 {
    1.0 / (zeta * 2.0 * std::f64::consts::PI * frequency_hz * seconds).sqrt()
}
