//! Centroid tracking (Eqs. 12-13): threshold the ROI, take the centroid of the object's pixels.
//!
//! * **Binary** (Eq. 13): `B = I < h` for a dark object (`I ≥ h` for a bright one) with h the
//!   Otsu threshold of the ROI in each frame (or a fixed one); the centroid is the mean pixel
//!   position of B. Each edge pixel is either in or out, so every edge is quantised to whole
//!   pixels and the centroid of a rigid object moves in steps of 0.5 px (one edge flips). This
//!   is expected, not a bug (the paper's Fig. 6 discussion): on the Table 1 square the
//!   peak-to-peak stays within 0.5 px of the truth (0.22 px measured) while single samples, which
//!   carry the quantisation of both the frame and the reference frame, are off by up to 1 px
//!   (0.27-0.44 px rms measured). Use `weighted` for sub-pixel work.
//! * **Intensity-weighted**: every pixel gets an object-ness weight that is affine in intensity,
//!   `w = clamp((bg − v) / (bg − fg), 0, 1)` for a dark object (`(v − bg) / (fg − bg)` for a bright
//!   one), where `bg` is the median of the Otsu background class in the ROI and `fg` the most
//!   object-like value in the ROI (its minimum for a dark object, maximum for a bright one), so
//!   the upper clamp never cuts an object pixel. The weighted centroid `Σ w·(x, y) / Σ w` is taken
//!   over the binary object dilated by `weight_margin_px` (default 2 px, clipped to the ROI),
//!   which holds every partly covered edge pixel but keeps far background noise (whose negative
//!   half the clamp removes but whose positive half would bias the result towards the
//!   background's centroid) out. Because an area-rendered edge pixel's value is affine in its
//!   coverage, the weights are the coverages and the centroid is exact to well under 0.01 px on a
//!   rendered square (see tests).
//!
//! Polarity (`Auto`, the default, decided once on the reference frame): the class that covers
//! more of the ROI's one-pixel border is the background. This reads a tight ROI right (an
//! object larger than half its ROI) and an object that crosses the ROI's border, such as a beam
//! running through it. Crossing has a price the tracker cannot remove: the ROI clips the object
//! where it crosses, so motion *along* the crossing direction is invisible to the centroid (the
//! clipped part does not move), and motion across it is measured in full. Draw the ROI across a
//! beam for motion perpendicular to the beam; when the object covers most of the border, give
//! `--polarity` explicitly.
//!
//! Positions are pixel centres at integer coordinates, +x right, +y down (Eq. 13 negates ȳ; we
//! keep image-down, see [`crate::track`]).

use super::{check_size, luma_plane, Displacement, Roi, Tracker};
use crate::error::{Error, Result};
use crate::frame::Frame;
use serde::Serialize;

/// Which intensity class is the object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Polarity {
    /// A dark object on a bright background (Table 1's black square).
    Dark,
    /// A bright object on a dark background.
    Bright,
    /// Decided once on the reference frame from the ROI's border: the class (below / above
    /// the threshold) that covers more of the ROI's one-pixel border is the background, the
    /// other the object (equal cover: the class with fewer ROI pixels is the object).
    Auto,
}

/// How the threshold h of Eq. 12 is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum ThresholdMode {
    /// Otsu's threshold of the ROI, recomputed for each frame.
    Otsu,
    /// A fixed threshold on the frame's [0, 1] intensity scale.
    Fixed(f32),
}

/// Options of the centroid tracker.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CentroidOptions {
    /// Region of interest (px); `None` is the whole frame.
    pub roi: Option<Roi>,
    /// Threshold h (Eq. 12).
    pub threshold: ThresholdMode,
    /// Object polarity.
    pub polarity: Polarity,
    /// Intensity-weighted centroid instead of the binary one (see the module docs).
    pub weighted: bool,
    /// Dilation (px) of the binary object that bounds the weighted centroid's support.
    pub weight_margin_px: usize,
}

impl Default for CentroidOptions {
    fn default() -> Self {
        CentroidOptions {
            roi: None,
            threshold: ThresholdMode::Otsu,
            polarity: Polarity::Auto,
            weighted: false,
            weight_margin_px: 2,
        }
    }
}

/// One frame's centroid measurement.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Centroid {
    /// Centroid column (px, pixel centres at integers).
    pub x: f64,
    /// Centroid row (px, + down).
    pub y: f64,
    /// Object area: pixel count (binary) or total weight (weighted), in px².
    pub area: f64,
    /// The threshold used, on the [0, 1] scale.
    pub threshold: f32,
    /// The polarity used (never `Auto`).
    pub polarity: Polarity,
}

/// Number of histogram bins of [`otsu_threshold`].
pub const OTSU_BINS: usize = 4096;

/// Otsu's threshold of `f32` samples: the value h maximising the between-class variance of
/// `{v < h}` and `{v ≥ h}`.
///
/// Why our own: image-processing crates (e.g. `imageproc`) implement Otsu on 8-bit images only;
/// our frames are `f32` (often from 12- or 16-bit cameras) and rounding to 256 levels would move
/// the threshold by up to 1/510 of the range. We histogram into [`OTSU_BINS`] bins over the
/// samples' own min..max (resolution (max − min)/4096) and, when several thresholds tie (empty
/// bins between two modes), return the middle of the tied run, so a two-level image is split
/// halfway. Errors when there are no samples, a sample is not finite, or all samples are equal.
pub fn otsu_threshold(values: &[f32]) -> Result<f32> {
    let (lo, hi) = values
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if values.is_empty() {
        return Err(Error::param("threshold", "no pixels to threshold"));
    }
    if !(lo.is_finite() && hi.is_finite()) || values.iter().any(|v| !v.is_finite()) {
        return Err(Error::param("threshold", "the ROI holds non-finite pixels"));
    }
    if hi <= lo {
        return Err(Error::param(
            "roi",
            format!("every pixel in the ROI is {lo}: nothing to threshold; choose a ROI containing the object's edge"),
        ));
    }
    let scale = OTSU_BINS as f64 / (hi as f64 - lo as f64);
    let mut hist = vec![0u64; OTSU_BINS];
    for &v in values {
        let b = (((v - lo) as f64) * scale) as usize;
        hist[b.min(OTSU_BINS - 1)] += 1;
    }
    let total = values.len() as f64;
    let sum_all: f64 = hist
        .iter()
        .enumerate()
        .map(|(i, &c)| i as f64 * c as f64)
        .sum();
    let (mut w0, mut s0) = (0.0f64, 0.0f64);
    let mut best = -1.0f64;
    let (mut first, mut last) = (0usize, 0usize);
    // Threshold after bin k: class 0 = bins 0..=k.
    for (k, &c) in hist.iter().enumerate().take(OTSU_BINS - 1) {
        w0 += c as f64;
        s0 += k as f64 * c as f64;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let m0 = s0 / w0;
        let m1 = (sum_all - s0) / w1;
        let var = w0 * w1 * (m0 - m1) * (m0 - m1);
        if var > best * (1.0 + 1e-12) {
            best = var;
            first = k;
            last = k;
        } else if var >= best * (1.0 - 1e-12) && last + 1 == k {
            last = k;
        }
    }
    // Threshold at the upper edge of the middle bin of the tied run.
    let edge = (first + last) as f64 / 2.0 + 1.0;
    Ok((lo as f64 + edge / scale) as f32)
}

fn roi_values(plane: &[f32], width: usize, roi: &Roi) -> Vec<f32> {
    let mut v = Vec::with_capacity(roi.w * roi.h);
    for y in roi.y..roi.y + roi.h {
        v.extend_from_slice(&plane[y * width + roi.x..y * width + roi.x + roi.w]);
    }
    v
}

/// Resolves `Auto` polarity from the ROI's border: the class (below / above the threshold) that
/// covers more of the ROI's one-pixel border is the background, the other the object. A tight
/// ROI around an object (object larger than half the ROI) is thus read right, and so is an object
/// that crosses the ROI's border (a beam running through it), as long as the background still
/// covers more of the border than the object does. When both classes cover the border equally
/// the class with fewer pixels in the ROI is the object (ties: dark).
fn resolve_polarity(
    values: &[f32],
    w: usize,
    h: usize,
    threshold: f32,
    polarity: Polarity,
) -> Polarity {
    match polarity {
        Polarity::Auto => {
            let (mut below, mut total) = (0usize, 0usize);
            for y in 0..h {
                let row = &values[y * w..(y + 1) * w];
                if y == 0 || y + 1 == h {
                    below += row.iter().filter(|&&v| v < threshold).count();
                    total += w;
                } else {
                    below += (row[0] < threshold) as usize;
                    total += 1;
                    if w > 1 {
                        below += (row[w - 1] < threshold) as usize;
                        total += 1;
                    }
                }
            }
            let above = total - below;
            if below != above {
                // The border's majority is the background.
                return if below > above {
                    Polarity::Bright
                } else {
                    Polarity::Dark
                };
            }
            let below = values.iter().filter(|&&v| v < threshold).count();
            if below <= values.len() - below {
                Polarity::Dark
            } else {
                Polarity::Bright
            }
        }
        p => p,
    }
}

fn is_object(v: f32, t: f32, p: Polarity) -> bool {
    match p {
        Polarity::Bright => v >= t,
        _ => v < t,
    }
}

/// Dilates a `w × h` mask by a (2m+1)² square (separable running counts).
fn dilate(mask: &[bool], w: usize, h: usize, m: usize) -> Vec<bool> {
    if m == 0 {
        return mask.to_vec();
    }
    let mut tmp = vec![false; w * h];
    for y in 0..h {
        let row = &mask[y * w..(y + 1) * w];
        let mut count = 0usize;
        // Window [x − m, x + m].
        for &b in row.iter().take(m.min(w)) {
            count += b as usize;
        }
        for x in 0..w {
            if x + m < w {
                count += row[x + m] as usize;
            }
            if x > m {
                count -= row[x - m - 1] as usize;
            }
            tmp[y * w + x] = count > 0;
        }
    }
    let mut out = vec![false; w * h];
    for x in 0..w {
        let mut count = 0usize;
        for y in 0..m.min(h) {
            count += tmp[y * w + x] as usize;
        }
        for y in 0..h {
            if y + m < h {
                count += tmp[(y + m) * w + x] as usize;
            }
            if y > m {
                count -= tmp[(y - m - 1) * w + x] as usize;
            }
            out[y * w + x] = count > 0;
        }
    }
    out
}

/// Measures the centroid of the object in `roi` of `frame` (luminance for RGB frames).
///
/// `polarity` `Auto` is resolved on this frame. Errors: ROI outside the frame, a flat ROI (Otsu),
/// or no object pixels.
pub fn measure_centroid(frame: &Frame, opts: &CentroidOptions) -> Result<Centroid> {
    let plane = luma_plane(frame)?;
    let roi = opts.roi.unwrap_or(Roi::full(frame.width, frame.height));
    roi.validate(frame.width, frame.height)?;
    let values = roi_values(&plane, frame.width, &roi);
    let threshold = match opts.threshold {
        ThresholdMode::Otsu => otsu_threshold(&values)?,
        ThresholdMode::Fixed(t) => {
            if !t.is_finite() {
                return Err(Error::param("threshold", format!("{t}: must be finite")));
            }
            t
        }
    };
    let polarity = resolve_polarity(&values, roi.w, roi.h, threshold, opts.polarity);
    let mask: Vec<bool> = values
        .iter()
        .map(|&v| is_object(v, threshold, polarity))
        .collect();
    let (w, h) = (roi.w, roi.h);
    let none = || {
        Error::param(
            "roi",
            format!(
                "no {} object pixels in {roi} at threshold {threshold:.4}; \
                 check --polarity and --threshold",
                match polarity {
                    Polarity::Bright => "bright",
                    _ => "dark",
                }
            ),
        )
    };
    let (mut sx, mut sy, mut area) = (0.0f64, 0.0f64, 0.0f64);
    if !opts.weighted {
        for (i, &b) in mask.iter().enumerate() {
            if b {
                sx += (i % w) as f64;
                sy += (i / w) as f64;
                area += 1.0;
            }
        }
    } else {
        let mut bgv: Vec<f32> = values
            .iter()
            .zip(&mask)
            .filter(|(_, &b)| !b)
            .map(|(&v, _)| v)
            .collect();
        if bgv.is_empty() || bgv.len() == values.len() {
            return Err(none());
        }
        let mid = bgv.len() / 2;
        let bg = *bgv.select_nth_unstable_by(mid, f32::total_cmp).1 as f64;
        let fg = match polarity {
            Polarity::Bright => values.iter().copied().fold(f32::NEG_INFINITY, f32::max),
            _ => values.iter().copied().fold(f32::INFINITY, f32::min),
        } as f64;
        let span = bg - fg;
        if span == 0.0 {
            return Err(none());
        }
        let support = dilate(&mask, w, h, opts.weight_margin_px);
        for (i, (&v, &s)) in values.iter().zip(&support).enumerate() {
            if !s {
                continue;
            }
            let wt = ((bg - v as f64) / span).clamp(0.0, 1.0);
            sx += wt * (i % w) as f64;
            sy += wt * (i / w) as f64;
            area += wt;
        }
    }
    if area <= 0.0 {
        return Err(none());
    }
    Ok(Centroid {
        x: roi.x as f64 + sx / area,
        y: roi.y as f64 + sy / area,
        area,
        threshold,
        polarity,
    })
}

/// Centroid tracker: displacement = centroid(frame) − centroid(reference frame), in px.
#[derive(Clone, Debug)]
pub struct CentroidTracker {
    opts: CentroidOptions,
    width: usize,
    height: usize,
    reference: Centroid,
    last: Option<Centroid>,
}

impl CentroidTracker {
    /// Builds the tracker from the reference frame; `Auto` polarity is fixed here for the whole
    /// video (so a frame cannot flip it). Errors as [`measure_centroid`].
    pub fn new(reference: &Frame, opts: CentroidOptions) -> Result<Self> {
        let reference_c = measure_centroid(reference, &opts)?;
        let opts = CentroidOptions {
            polarity: reference_c.polarity,
            ..opts
        };
        Ok(CentroidTracker {
            opts,
            width: reference.width,
            height: reference.height,
            reference: reference_c,
            last: None,
        })
    }

    /// The reference frame's centroid.
    pub fn reference(&self) -> &Centroid {
        &self.reference
    }

    /// The last frame's centroid measurement.
    pub fn last(&self) -> Option<&Centroid> {
        self.last.as_ref()
    }
}

impl Tracker for CentroidTracker {
    fn name(&self) -> &'static str {
        "centroid"
    }

    fn track(&mut self, frame: &Frame) -> Result<Displacement> {
        check_size(frame, self.width, self.height)?;
        let c = measure_centroid(frame, &self.opts)?;
        self.last = Some(c);
        Ok(Displacement {
            dx: c.x - self.reference.x,
            dy: c.y - self.reference.y,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn otsu_two_levels_splits_halfway() {
        let mut v = vec![0.2f32; 300];
        v.extend(vec![0.8f32; 700]);
        let t = otsu_threshold(&v).unwrap();
        assert!((t - 0.5).abs() < 1e-3, "{t}");
        assert!(otsu_threshold(&[0.3; 10]).is_err());
        assert!(otsu_threshold(&[]).is_err());
    }

    #[test]
    fn otsu_three_levels() {
        // 300 × 0.1, 100 × 0.5, 100 × 0.9. Between-class variance w0·w1·(m0 − m1)²: split after
        // 0.1 gives 300·200·0.6² = 21600, after 0.5 gives 400·100·0.7² = 19600, so h ∈ (0.1, 0.5].
        let mut v = vec![0.1f32; 300];
        v.extend(vec![0.5f32; 100]);
        v.extend(vec![0.9f32; 100]);
        let t = otsu_threshold(&v).unwrap();
        assert!(t > 0.1 && t <= 0.5, "{t}");
    }

    #[test]
    fn dilation() {
        let mut m = vec![false; 25];
        m[12] = true;
        let d = dilate(&m, 5, 5, 1);
        let n = d.iter().filter(|&&b| b).count();
        assert_eq!(n, 9);
        assert!(d[6] && d[18] && !d[0]);
    }

    #[test]
    fn auto_polarity_and_square() {
        let mut f = Frame::filled(20, 10, 1, 0.8);
        for y in 2..5 {
            for x in 3..7 {
                f.data[y * 20 + x] = 0.2;
            }
        }
        let c = measure_centroid(&f, &CentroidOptions::default()).unwrap();
        assert_eq!(c.polarity, Polarity::Dark);
        assert!((c.x - 4.5).abs() < 1e-12 && (c.y - 3.0).abs() < 1e-12);
        assert_eq!(c.area, 12.0);
        let flat = Frame::filled(20, 10, 1, 0.5);
        let e = measure_centroid(&flat, &CentroidOptions::default()).unwrap_err();
        assert!(e.to_string().contains("nothing to threshold"), "{e}");
    }

    /// A `w × h` frame, background `bg`, with `value` over rows `y0..y1` and columns `x0..x1`.
    fn block(
        w: usize,
        h: usize,
        bg: f32,
        value: f32,
        (x0, x1): (usize, usize),
        (y0, y1): (usize, usize),
    ) -> Frame {
        let mut f = Frame::filled(w, h, 1, bg);
        for y in y0..y1 {
            for x in x0..x1 {
                f.data[y * w + x] = value;
            }
        }
        f
    }

    /// Issue 17.2: a dark 101 px square in a tight 141 × 141 ROI fills more than half of it;
    /// the class that covers the ROI's border is the background, so both centroids follow the
    /// square (the "fewer pixels" rule tracked the background, with the wrong sign).
    #[test]
    fn auto_polarity_tight_roi_follows_the_object() {
        let roi = Some(Roi {
            x: 30,
            y: 30,
            w: 141,
            h: 141,
        });
        let reference = block(200, 200, 0.9, 0.1, (50, 151), (50, 151));
        let moved = block(200, 200, 0.9, 0.1, (50, 151), (53, 154));
        for weighted in [false, true] {
            let opts = CentroidOptions {
                roi,
                weighted,
                ..Default::default()
            };
            let mut t = CentroidTracker::new(&reference, opts).unwrap();
            assert_eq!(t.reference().polarity, Polarity::Dark);
            let d = t.track(&moved).unwrap();
            assert!(
                (d.dy - 3.0).abs() < 1e-9 && d.dx.abs() < 1e-9,
                "weighted {weighted}: {d:?}"
            );
        }
    }

    /// An object crossing the ROI's border (a bright beam running through the ROI, as in
    /// `make demo-real`): the background still covers most of the border, so the beam is the
    /// object and its vertical motion is measured; along the beam the ROI clips it, so the
    /// centroid cannot see motion in x (documented in the module docs).
    #[test]
    fn auto_polarity_object_crossing_the_roi_border() {
        let roi = Some(Roi {
            x: 10,
            y: 10,
            w: 60,
            h: 40,
        });
        for (thick, shift) in [(10usize, 2usize), (26, 3)] {
            let reference = block(80, 60, 0.2, 0.7, (0, 80), (20, 20 + thick));
            let moved = block(80, 60, 0.2, 0.7, (0, 80), (20 + shift, 20 + thick + shift));
            for weighted in [false, true] {
                let opts = CentroidOptions {
                    roi,
                    weighted,
                    ..Default::default()
                };
                let mut t = CentroidTracker::new(&reference, opts).unwrap();
                assert_eq!(t.reference().polarity, Polarity::Bright, "thick {thick}");
                let d = t.track(&moved).unwrap();
                assert!(
                    (d.dy - shift as f64).abs() < 1e-9 && d.dx.abs() < 1e-9,
                    "thick {thick} weighted {weighted}: {d:?}"
                );
            }
        }
    }
}
