//! CPU f64 reference of the whole phase-based magnification method (algorithm.md §1-2): the
//! test oracle for the GPU pipeline. Straightforward, slow, exact; uses rustfft.
//!
//! # Conventions (the GPU must match these)
//! * FFTs: forward unnormalised, inverse scaled by `1/N` (`N` = the transform's own size),
//!   2-D as rows then columns. "Centred" = fftshift'ed: DC at (H/2, W/2).
//! * **build**: `X = fftshift(FFT2(frame))`; band `b` = `IFFT2_{h×w}(ifftshift(F_b · X[crop_b]))`
//!   at the crop's size `h×w` (with `1/(h·w)`). Because of the crop-size normalisation a band's
//!   coefficients are `H·W/(h·w)` times those of an uncropped band; phases are unaffected and
//!   the amplitude weighting of the blur is scale-free.
//! * **collapse**: full centred accumulator `Y = 0`; per band `Y[crop] += 2 · F_b ·
//!   fftshift(FFT2_{h×w}(band))`; `Y += X · lo²` (the frame's **own** spectrum: the low-pass
//!   residual passes unchanged, never magnified); with `keep_highpass`, `Y += X · hi²`;
//!   output = `Re(IFFT2(ifftshift(Y)))` (with `1/(H·W)`).
//!   Hence `collapse(build(x)) = Re IFFT(X · (Σ_b 2F_b² + lo²))`, which for a tiling bank is
//!   `x - IFFT(X · hi²)` (x minus its high-pass residual content) and `x` with `keep_highpass`.
//! * **phase**: `Δφ_t = arg(c_t · conj(c_ref))` per coefficient (wrapped, (-π, π]).
//! * **temporal**: ideal = DFT along time over the whole clip, keep bins with
//!   `f_lo <= |f_j| <= f_hi`, `f_j = j·fs/T` (`j > T/2` → `(j - T)·fs/T`), inverse DFT, real
//!   part. Butterworth = the library's `Butterworth::bandpass(order, fs, f_lo, f_hi)` run
//!   causally from zero state at frame 0, one state per coefficient.
//! * **blur** (σ > 0, band pixels): `blur(Δφ · w) / blur(w)` with `w = |c_t| + BLUR_EPS`;
//!   separable Gaussian `g[i] ∝ exp(-i²/(2σ²))`, `|i| <= ceil(3σ)`, normalised to sum 1;
//!   **circular (periodic) borders** — a cropped band is one period of a periodic signal (it
//!   is an inverse DFT), and the reference MATLAB code uses `imfilter(..., 'circular')` too
//!   (with an `fspecial` kernel of size `ceil(4σ)`; we use the symmetric ±ceil(3σ) kernel
//!   instead). Rows first, then columns.
//! * **amplify**: `c_out = c_t · exp(iαΔφ_bp)`; with `attenuate`,
//!   `c_out = |c_t| · (c_ref/|c_ref|) · exp(iαΔφ_bp)` (`c_ref/|c_ref| := 1` where `c_ref = 0`).
#![allow(dead_code, clippy::needless_range_loop)]

use phasemag::pyramid::FilterBank;
use phasemag::temporal::{Butterworth, ButterworthState};
use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;
use std::f64::consts::PI;

/// Added to the blur weights `|c|`.
pub const BLUR_EPS: f64 = 1e-12;

thread_local! {
    static PLANNER: std::cell::RefCell<FftPlanner<f64>> = std::cell::RefCell::new(FftPlanner::new());
}

/// In-place 2-D FFT of an `h×w` row-major array (forward unnormalised; inverse with `1/(h·w)`).
pub fn fft2(data: &mut [Complex64], h: usize, w: usize, inverse: bool) {
    assert_eq!(data.len(), h * w);
    let (fr, fc) = PLANNER.with(|p| {
        let mut planner = p.borrow_mut();
        if inverse {
            (planner.plan_fft_inverse(w), planner.plan_fft_inverse(h))
        } else {
            (planner.plan_fft_forward(w), planner.plan_fft_forward(h))
        }
    });
    for row in data.chunks_exact_mut(w) {
        fr.process(row);
    }
    let mut col = vec![Complex64::new(0.0, 0.0); h];
    for c in 0..w {
        for r in 0..h {
            col[r] = data[r * w + c];
        }
        fc.process(&mut col);
        for r in 0..h {
            data[r * w + c] = col[r];
        }
    }
    if inverse {
        let s = 1.0 / (h * w) as f64;
        data.iter_mut().for_each(|v| *v *= s);
    }
}

/// fftshift: element at `(i, j)` moves to `((i + h/2) mod h, (j + w/2) mod w)` (DC → (h/2, w/2)).
pub fn fftshift2<T: Copy>(a: &[T], h: usize, w: usize) -> Vec<T> {
    let mut out = a.to_vec();
    for i in 0..h {
        for j in 0..w {
            out[((i + h / 2) % h) * w + (j + w / 2) % w] = a[i * w + j];
        }
    }
    out
}

/// Inverse of [`fftshift2`] (DC at (h/2, w/2) → (0, 0)).
pub fn ifftshift2<T: Copy>(a: &[T], h: usize, w: usize) -> Vec<T> {
    let mut out = a.to_vec();
    for i in 0..h {
        for j in 0..w {
            out[i * w + j] = a[((i + h / 2) % h) * w + (j + w / 2) % w];
        }
    }
    out
}

/// Centred spectrum `fftshift(FFT2(frame))` of a real `h×w` frame.
pub fn spectrum(frame: &[f64], h: usize, w: usize) -> Vec<Complex64> {
    let mut d: Vec<Complex64> = frame.iter().map(|&v| Complex64::new(v, 0.0)).collect();
    fft2(&mut d, h, w, false);
    fftshift2(&d, h, w)
}

/// `Re(IFFT2(ifftshift(spec_c)))`.
pub fn real_inverse(spec_c: &[Complex64], h: usize, w: usize) -> Vec<f64> {
    let mut d = ifftshift2(spec_c, h, w);
    fft2(&mut d, h, w, true);
    d.iter().map(|v| v.re).collect()
}

/// One band from the centred full spectrum.
pub fn build_band(spec_c: &[Complex64], bank: &FilterBank, band: usize) -> Vec<Complex64> {
    let b = &bank.bands[band];
    let c = &b.crop;
    let mut a = vec![Complex64::new(0.0, 0.0); c.len()];
    for i in 0..c.height {
        for j in 0..c.width {
            a[i * c.width + j] = spec_c[c.full_index(i, j, bank.width)] * b.filter[i * c.width + j];
        }
    }
    let mut a = ifftshift2(&a, c.height, c.width);
    fft2(&mut a, c.height, c.width, true);
    a
}

/// All bands (bank order) from a centred spectrum.
pub fn build_from_spectrum(spec_c: &[Complex64], bank: &FilterBank) -> Vec<Vec<Complex64>> {
    (0..bank.bands.len())
        .map(|b| build_band(spec_c, bank, b))
        .collect()
}

/// All bands of a real `H×W` frame.
pub fn build(frame: &[f64], bank: &FilterBank) -> Vec<Vec<Complex64>> {
    build_from_spectrum(&spectrum(frame, bank.height, bank.width), bank)
}

/// Add band `band`'s (possibly modified) coefficients into the centred accumulator:
/// `acc[crop] += 2 · F · fftshift(FFT2(coeffs))`.
pub fn accumulate_band(
    acc: &mut [Complex64],
    coeffs: &[Complex64],
    bank: &FilterBank,
    band: usize,
) {
    let b = &bank.bands[band];
    let c = &b.crop;
    let mut a = coeffs.to_vec();
    fft2(&mut a, c.height, c.width, false);
    let a = fftshift2(&a, c.height, c.width);
    for i in 0..c.height {
        for j in 0..c.width {
            acc[c.full_index(i, j, bank.width)] +=
                a[i * c.width + j] * (2.0 * b.filter[i * c.width + j]);
        }
    }
}

/// Add the residuals of the frame's own centred spectrum: `X·lo²` (+ `X·hi²`).
pub fn accumulate_residuals(
    acc: &mut [Complex64],
    spec_c: &[Complex64],
    bank: &FilterBank,
    keep_highpass: bool,
) {
    let c = &bank.lowpass.crop;
    for i in 0..c.height {
        for j in 0..c.width {
            let k = c.full_index(i, j, bank.width);
            let lo = bank.lowpass.filter[i * c.width + j];
            acc[k] += spec_c[k] * (lo * lo);
        }
    }
    if keep_highpass {
        for (k, &hi) in bank.highpass.iter().enumerate() {
            acc[k] += spec_c[k] * (hi * hi);
        }
    }
}

/// Collapse bands plus the residuals of `spec_c` (the frame's centred spectrum) to a real frame.
pub fn collapse(
    bands: &[Vec<Complex64>],
    spec_c: &[Complex64],
    bank: &FilterBank,
    keep_highpass: bool,
) -> Vec<f64> {
    let mut acc = vec![Complex64::new(0.0, 0.0); bank.height * bank.width];
    for (i, b) in bands.iter().enumerate() {
        accumulate_band(&mut acc, b, bank, i);
    }
    accumulate_residuals(&mut acc, spec_c, bank, keep_highpass);
    real_inverse(&acc, bank.height, bank.width)
}

/// Temporal filter of the phase series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Temporal {
    /// Exact DFT mask over the whole clip.
    Ideal,
    /// Causal Butterworth band-pass of prototype order `order`.
    Butterworth {
        /// Low-pass prototype order N.
        order: usize,
    },
}

/// Parameters of [`magnify_clip`].
#[derive(Debug, Clone, Copy)]
pub struct Params {
    /// Frame rate, frames/s.
    pub fs: f64,
    /// Band low edge, Hz.
    pub f_lo: f64,
    /// Band high edge, Hz.
    pub f_hi: f64,
    /// Magnification α (≥ 0).
    pub alpha: f64,
    /// Temporal filter.
    pub temporal: Temporal,
    /// Blur σ in band pixels (0 = off).
    pub sigma: f64,
    /// Attenuate other frequencies.
    pub attenuate: bool,
    /// Reference frame index.
    pub reference_frame: usize,
    /// Add the high-pass residual back.
    pub keep_highpass: bool,
}

impl Params {
    /// Ideal filter, no blur, no attenuation, reference frame 0, high-pass dropped.
    pub fn ideal(fs: f64, f_lo: f64, f_hi: f64, alpha: f64) -> Self {
        Params {
            fs,
            f_lo,
            f_hi,
            alpha,
            temporal: Temporal::Ideal,
            sigma: 0.0,
            attenuate: false,
            reference_frame: 0,
            keep_highpass: false,
        }
    }
}

/// Ideal band-pass along time of `series[t][i]` (T series of `n` values), in place, by rustfft.
pub fn ideal_filter_time(series: &mut [Vec<f64>], fs: f64, f_lo: f64, f_hi: f64) {
    let t_len = series.len();
    let n = series[0].len();
    let keep: Vec<bool> = (0..t_len)
        .map(|j| {
            let jj = if j <= t_len / 2 {
                j as f64
            } else {
                j as f64 - t_len as f64
            };
            let f = (jj * fs / t_len as f64).abs();
            f_lo <= f && f <= f_hi
        })
        .collect();
    let mut planner = FftPlanner::<f64>::new();
    let fwd = planner.plan_fft_forward(t_len);
    let inv = planner.plan_fft_inverse(t_len);
    let mut buf = vec![Complex64::new(0.0, 0.0); t_len];
    for i in 0..n {
        for t in 0..t_len {
            buf[t] = Complex64::new(series[t][i], 0.0);
        }
        fwd.process(&mut buf);
        for (j, v) in buf.iter_mut().enumerate() {
            if !keep[j] {
                *v = Complex64::new(0.0, 0.0);
            }
        }
        inv.process(&mut buf);
        for t in 0..t_len {
            series[t][i] = buf[t].re / t_len as f64;
        }
    }
}

/// Normalised Gaussian kernel, `|i| <= ceil(3σ)`.
pub fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as i64;
    let g: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = g.iter().sum();
    g.into_iter().map(|v| v / s).collect()
}

/// Separable circular Gaussian blur of an `h×w` array (rows first, then columns).
pub fn blur_circular(a: &[f64], h: usize, w: usize, sigma: f64) -> Vec<f64> {
    let g = gaussian_kernel(sigma);
    let r = (g.len() / 2) as i64;
    let mut tmp = vec![0.0; h * w];
    for i in 0..h {
        for j in 0..w {
            tmp[i * w + j] = g
                .iter()
                .enumerate()
                .map(|(q, &gv)| {
                    gv * a[i * w + (j as i64 + q as i64 - r).rem_euclid(w as i64) as usize]
                })
                .sum();
        }
    }
    let mut out = vec![0.0; h * w];
    for i in 0..h {
        for j in 0..w {
            out[i * w + j] = g
                .iter()
                .enumerate()
                .map(|(q, &gv)| {
                    gv * tmp[(i as i64 + q as i64 - r).rem_euclid(h as i64) as usize * w + j]
                })
                .sum();
        }
    }
    out
}

/// `blur(phase · w) / blur(w)`, `w = amp + BLUR_EPS` (σ in band pixels, circular borders).
pub fn amplitude_weighted_blur(
    phase: &[f64],
    amp: &[f64],
    h: usize,
    w: usize,
    sigma: f64,
) -> Vec<f64> {
    let wts: Vec<f64> = amp.iter().map(|a| a + BLUR_EPS).collect();
    let num: Vec<f64> = phase.iter().zip(&wts).map(|(p, w)| p * w).collect();
    let num = blur_circular(&num, h, w, sigma);
    let den = blur_circular(&wts, h, w, sigma);
    num.iter().zip(&den).map(|(n, d)| n / d).collect()
}

/// Magnify a clip of real `h×w` frames (row-major f64) with the whole reference method.
pub fn magnify_clip(
    frames: &[Vec<f64>],
    h: usize,
    w: usize,
    bank: &FilterBank,
    p: &Params,
) -> Vec<Vec<f64>> {
    assert!(!frames.is_empty() && p.reference_frame < frames.len() && p.alpha >= 0.0);
    assert_eq!((bank.height, bank.width), (h, w));
    let t_len = frames.len();
    let spectra: Vec<Vec<Complex64>> = frames.iter().map(|f| spectrum(f, h, w)).collect();
    let mut acc = vec![vec![Complex64::new(0.0, 0.0); h * w]; t_len];
    let bw = match p.temporal {
        Temporal::Butterworth { order } => {
            Some(Butterworth::bandpass(order, p.fs, p.f_lo, p.f_hi).expect("band"))
        }
        Temporal::Ideal => None,
    };
    for band in 0..bank.bands.len() {
        let crop = bank.bands[band].crop;
        let coeffs: Vec<Vec<Complex64>> =
            spectra.iter().map(|s| build_band(s, bank, band)).collect();
        let cref = coeffs[p.reference_frame].clone();
        let mut dphi: Vec<Vec<f64>> = coeffs
            .iter()
            .map(|c| {
                c.iter()
                    .zip(&cref)
                    .map(|(a, r)| (a * r.conj()).arg())
                    .collect()
            })
            .collect();
        match &bw {
            None => ideal_filter_time(&mut dphi, p.fs, p.f_lo, p.f_hi),
            Some(f) => {
                let mut st = ButterworthState::new(f, crop.len());
                for d in dphi.iter_mut() {
                    st.process(d);
                }
            }
        }
        for t in 0..t_len {
            let ph = if p.sigma > 0.0 {
                let amp: Vec<f64> = coeffs[t].iter().map(|c| c.norm()).collect();
                amplitude_weighted_blur(&dphi[t], &amp, crop.height, crop.width, p.sigma)
            } else {
                dphi[t].clone()
            };
            let out: Vec<Complex64> = coeffs[t]
                .iter()
                .zip(&cref)
                .zip(&ph)
                .map(|((c, r), &d)| {
                    let rot = Complex64::from_polar(1.0, p.alpha * d);
                    if p.attenuate {
                        let unit = if r.norm() > 0.0 {
                            r / r.norm()
                        } else {
                            Complex64::new(1.0, 0.0)
                        };
                        unit * c.norm() * rot
                    } else {
                        c * rot
                    }
                })
                .collect();
            accumulate_band(&mut acc[t], &out, bank, band);
        }
    }
    acc.into_iter()
        .zip(&spectra)
        .map(|(mut a, s)| {
            accumulate_residuals(&mut a, s, bank, p.keep_highpass);
            real_inverse(&a, h, w)
        })
        .collect()
}

/// Relative L2 error `‖a - b‖ / ‖b‖`.
pub fn rel_l2(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

/// Deterministic pseudo-random numbers in [-1, 1) (xorshift64*).
pub fn noise(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s >> 12;
            s ^= s << 25;
            s ^= s >> 27;
            let v = s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
            v as f64 / (1u64 << 52) as f64 - 1.0
        })
        .collect()
}

/// Centred-spectrum frequency (cycles/px) of index `i` on an axis of `n`.
pub fn freq(i: usize, n: usize) -> f64 {
    (i as f64 - (n / 2) as f64) / n as f64
}

/// Band-limited random texture: white noise kept at radial frequencies in `[f0, f1]` cycles/px.
/// Returned as a centred spectrum (Hermitian, so its inverse is real).
pub fn texture_spectrum(h: usize, w: usize, f0: f64, f1: f64, seed: u64) -> Vec<Complex64> {
    texture_spectrum_oriented(h, w, f0, f1, PI, seed)
}

/// As [`texture_spectrum`], keeping only components within `max_angle` radians of the x axis
/// (`fy = 0` row always kept): `max_angle = 0` gives a 1-D texture (vertical stripes).
pub fn texture_spectrum_oriented(
    h: usize,
    w: usize,
    f0: f64,
    f1: f64,
    max_angle: f64,
    seed: u64,
) -> Vec<Complex64> {
    let mut s = spectrum(&noise(h * w, seed), h, w);
    for r in 0..h {
        for c in 0..w {
            let (fy, fx) = (freq(r, h), freq(c, w));
            let f = fy.hypot(fx);
            let ang = fy.abs().atan2(fx.abs());
            // Drop self-conjugate Nyquist rows/cols of even sizes too (a shift there is not real).
            let nyq = (h.is_multiple_of(2) && r == 0) || (w.is_multiple_of(2) && c == 0);
            if f < f0 || f > f1 || nyq || (fy != 0.0 && ang > max_angle) {
                s[r * w + c] = Complex64::new(0.0, 0.0);
            }
        }
    }
    s
}

/// Frame of `spec_c` translated by `dx` px along x (columns) by the Fourier shift theorem.
pub fn shifted_frame(spec_c: &[Complex64], h: usize, w: usize, dx: f64) -> Vec<f64> {
    let mut s = spec_c.to_vec();
    for r in 0..h {
        for c in 0..w {
            let ph = -2.0 * PI * freq(c, w) * dx;
            s[r * w + c] *= Complex64::from_polar(1.0, ph);
        }
    }
    real_inverse(&s, h, w)
}

/// Global x-shift of `b` relative to `a` (px) from the phase of the cross-spectrum:
/// weighted least-squares slope of `-arg(B·conj(A)) / (2π f_x)` over frequencies with
/// `|f_x| <= fmax` cycles/px (keep `2π fmax |shift| < π`).
pub fn measure_shift_x(a: &[f64], b: &[f64], h: usize, w: usize, fmax: f64) -> f64 {
    let sa = spectrum(a, h, w);
    let sb = spectrum(b, h, w);
    let (mut num, mut den) = (0.0, 0.0);
    for r in 0..h {
        for c in 0..w {
            let fx = freq(c, w);
            if fx == 0.0 || fx.abs() > fmax {
                continue;
            }
            let x = sb[r * w + c] * sa[r * w + c].conj();
            let wt = x.norm();
            if wt == 0.0 {
                continue;
            }
            let k = 2.0 * PI * fx;
            // phase = -k·s  ⇒ weighted LS: s = -Σ wt k φ / Σ wt k²
            num += wt * k * x.arg();
            den += wt * k * k;
        }
    }
    -num / den
}

/// Least-squares amplitude of `y` against `sin(2π f t / fs)` over `t in range`.
pub fn sine_amplitude(y: &[f64], f: f64, fs: f64, range: std::ops::Range<usize>) -> (f64, f64) {
    // Fit a·sin + b·cos; return (a, b).
    let (mut ss, mut cc, mut sc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for t in range {
        let ph = 2.0 * PI * f * t as f64 / fs;
        let (s, c) = ph.sin_cos();
        ss += s * s;
        cc += c * c;
        sc += s * c;
        ys += y[t] * s;
        yc += y[t] * c;
    }
    let det = ss * cc - sc * sc;
    ((ys * cc - yc * sc) / det, (yc * ss - ys * sc) / det)
}
