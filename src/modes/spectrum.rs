//! Welch spectra of many channels, streamed segment by segment, and peak picking.
//!
//! Segments of `n` samples overlap by half; each is detrended (its mean removed) and windowed
//! by the periodic Hann window `w[k] = 0.5 − 0.5 cos(2πk/n)`. The one-sided power spectral
//! density of a channel is `S(f_l) = c_l / (fs · U · K) · Σ_k |X_k(f_l)|²`, with `U = Σ w²`,
//! `K` segments, `c_l = 2` except at DC and Nyquist (1); units px²/Hz for displacements in px.
//! Line `l` is at `f_l = l · fs / n`.

use std::sync::Arc;

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

/// The periodic Hann window of length `n`.
pub fn hann(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / n as f64).cos())
        .collect()
}

/// The shortest default segment where the clip holds it, frames: 32 lines, so that a peak can
/// stand out of its Hann main lobe (±2 lines) and the band's median.
pub const MIN_DEFAULT_SEGMENT: usize = 64;

/// The default segment: `min(512, the largest power of two ≤ frames / 4)`, but at least
/// [`MIN_DEFAULT_SEGMENT`] frames when the clip has that many (a clip of 64-255 frames then gets
/// one to six segments: fewer averages, but lines fine enough to find a mode; 75 frames give one
/// segment of 64 instead of eight of 16, whose 7 lines in the band hold no peak).
pub fn default_segment(frames: usize) -> usize {
    let q = (frames / 4).max(1);
    let p = 1usize << (usize::BITS - 1 - q.leading_zeros());
    let p = p.min(512);
    if frames >= MIN_DEFAULT_SEGMENT {
        p.max(MIN_DEFAULT_SEGMENT)
    } else {
        p
    }
}

/// Number of half-overlapping segments of `n` in `frames` samples.
pub fn segment_count(frames: usize, n: usize) -> usize {
    if frames < n || n < 2 {
        0
    } else {
        (frames - n) / (n / 2) + 1
    }
}

/// Windowed segment spectra of many channels (one transform plan, reused).
pub struct SegmentTransform {
    n: usize,
    window: Vec<f64>,
    fft: Arc<dyn Fft<f64>>,
    buf: Vec<Complex<f64>>,
}

impl SegmentTransform {
    /// A transform for segments of `n` samples.
    pub fn new(n: usize) -> Self {
        let fft = FftPlanner::new().plan_fft_forward(n);
        SegmentTransform {
            n,
            window: hann(n),
            fft,
            buf: vec![Complex::default(); n],
        }
    }

    /// Segment length.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the segment is empty (never: `n ≥ 2`).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// `U = Σ w²`.
    pub fn window_power(&self) -> f64 {
        self.window.iter().map(|w| w * w).sum()
    }

    /// Lines `0..=n/2` of the detrended, windowed transform of `x` (length `n`).
    pub fn spectrum(&mut self, x: &[f64]) -> Vec<Complex<f64>> {
        assert_eq!(x.len(), self.n);
        let mean = x.iter().sum::<f64>() / self.n as f64;
        for ((b, &v), &w) in self.buf.iter_mut().zip(x).zip(&self.window) {
            *b = Complex::new((v - mean) * w, 0.0);
        }
        self.fft.process(&mut self.buf);
        self.buf[..=self.n / 2].to_vec()
    }
}

/// One-sided density factor of line `l` of an `n`-point transform at `fs`: `c_l / (fs U)`.
pub fn density_scale(l: usize, n: usize, fs: f64, window_power: f64) -> f64 {
    let c = if l == 0 || (n.is_multiple_of(2) && l == n / 2) {
        1.0
    } else {
        2.0
    };
    c / (fs * window_power)
}

/// A spectral peak and its half-power band.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Peak {
    /// Line of the maximum.
    pub line: usize,
    /// Frequency of the maximum, refined by a parabola through the three lines around it
    /// (log values), Hz.
    pub frequency_hz: f64,
    /// Value at the maximum line.
    pub value: f64,
    /// Lower half-power frequency, Hz (linear interpolation between lines).
    pub low_hz: f64,
    /// Upper half-power frequency, Hz.
    pub high_hz: f64,
}

/// Local maxima of `s` (lines `lo..hi`, spacing `df` Hz) at least `factor` times the median of
/// `s[lo..hi]`, larger than every other line within `guard` lines and above ten times the Hann
/// leakage of every stronger peak ([`hann_leakage`]), strongest first.
pub fn find_peaks(
    s: &[f64],
    lo: usize,
    hi: usize,
    df: f64,
    factor: f64,
    guard: usize,
) -> Vec<Peak> {
    let hi = hi.min(s.len());
    if hi <= lo + 2 {
        return Vec::new();
    }
    let mut band: Vec<f64> = s[lo..hi].to_vec();
    band.sort_by(|a, b| a.total_cmp(b));
    let median = band[band.len() / 2];
    let mut peaks = Vec::new();
    for l in lo..hi {
        let v = s[l];
        if !(v > factor * median && v > 0.0) {
            continue;
        }
        let a = l.saturating_sub(guard).max(lo);
        let b = (l + guard + 1).min(hi);
        if (a..b).any(|k| k != l && (s[k] > v || (s[k] == v && k < l))) {
            continue;
        }
        peaks.push(peak_at(s, l, lo, hi, df));
    }
    peaks.sort_by(|a, b| b.value.total_cmp(&a.value));
    // A peak within ten times a stronger one's Hann leakage is that one's sidelobe.
    let mut kept: Vec<Peak> = Vec::new();
    for p in peaks {
        let sidelobe = kept.iter().any(|k| {
            let d = (p.line as f64 - k.line as f64).abs();
            p.value < 10.0 * k.value * hann_leakage(d)
        });
        if !sidelobe {
            kept.push(p);
        }
    }
    kept
}

/// Envelope of the Hann window's sidelobes `d` lines from a line's centre, relative to its
/// peak: −31.5 dB at 2.5 lines, falling 18 dB per octave (1 inside the main lobe).
pub fn hann_leakage(d: f64) -> f64 {
    if d < 2.5 {
        1.0
    } else {
        10f64.powf(-3.15) * (2.5 / d).powi(3)
    }
}

/// The peak at line `l` of `s` (valid lines `lo..hi`).
pub fn peak_at(s: &[f64], l: usize, lo: usize, hi: usize, df: f64) -> Peak {
    let v = s[l];
    let mut f = l as f64;
    if l > lo && l + 1 < hi && s[l - 1] > 0.0 && s[l + 1] > 0.0 {
        let (a, b, c) = (s[l - 1].ln(), v.ln(), s[l + 1].ln());
        let den = a - 2.0 * b + c;
        if den < 0.0 {
            f += (0.5 * (a - c) / den).clamp(-0.5, 0.5);
        }
    }
    let half = 0.5 * v;
    let mut low = lo as f64;
    for k in (lo..l).rev() {
        if s[k] <= half {
            low = k as f64 + (half - s[k]) / (s[k + 1] - s[k]);
            break;
        }
    }
    let mut high = (hi - 1) as f64;
    for k in l + 1..hi {
        if s[k] <= half {
            high = (k - 1) as f64 + (s[k - 1] - half) / (s[k - 1] - s[k]);
            break;
        }
    }
    Peak {
        line: l,
        frequency_hz: f * df,
        value: v,
        low_hz: low * df,
        high_hz: high * df,
    }
}
