//! Tracking a region of interest through a video (algorithm.md §5): centroid (Eqs. 12-13) and
//! KLT edge features (Eqs. 14-18) on the host; the phase-based tracker (GPU pyramid) reuses the
//! common types here ([`Roi`], [`Displacement`], [`TrackResult`], [`Tracker`]).
//!
//! **Coordinates.** Pixel (column x, row y) of a frame, x to the right and y **down** (image
//! coordinates, row 0 at the top). Displacements are in px with +dx to the right and +dy
//! **down**. Eq. 13 negates ȳ so that up is positive; we keep image-down everywhere so that all
//! trackers, CSV files and the GPU agree, and a caller wanting the paper's convention negates dy.
//!
//! **Reference frame.** A tracker is built from the reference frame (frame 0 by default; the
//! caller picks `--reference-frame N` and hands that frame to the constructor) and then measures
//! every frame's displacement relative to it, so errors never accumulate.

pub mod centroid;
pub mod klt;
pub mod phase;

pub use centroid::{CentroidOptions, CentroidTracker, Polarity, ThresholdMode};
pub use klt::{KltOptions, KltTracker};

use crate::error::{Error, Result};
use crate::frame::Frame;
use serde::Serialize;

/// A rectangular region of interest in px: columns `x .. x+w`, rows `y .. y+h`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Roi {
    /// Left column (px).
    pub x: usize,
    /// Top row (px).
    pub y: usize,
    /// Width (px, ≥ 1).
    pub w: usize,
    /// Height (px, ≥ 1).
    pub h: usize,
}

impl Roi {
    /// A ROI from its corner and size (not yet validated against a frame).
    pub fn new(x: usize, y: usize, w: usize, h: usize) -> Self {
        Roi { x, y, w, h }
    }

    /// The whole `width × height` frame.
    pub fn full(width: usize, height: usize) -> Self {
        Roi {
            x: 0,
            y: 0,
            w: width,
            h: height,
        }
    }

    /// Parses `x,y,w,h` (px, as `--roi`).
    pub fn parse(s: &str) -> Result<Self> {
        let bad = || {
            Error::param(
                "roi",
                format!("'{s}': expected x,y,w,h in whole pixels, e.g. 100,50,220,220"),
            )
        };
        let v: Vec<usize> = s
            .split(',')
            .map(|p| p.trim().parse::<usize>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| bad())?;
        match v[..] {
            [x, y, w, h] => Ok(Roi { x, y, w, h }),
            _ => Err(bad()),
        }
    }

    /// Checks that the ROI is non-empty and lies inside a `width × height` frame; the error names
    /// the frame size.
    pub fn validate(&self, width: usize, height: usize) -> Result<()> {
        if self.w == 0 || self.h == 0 {
            return Err(Error::param(
                "roi",
                format!("{self} is empty (width and height must be ≥ 1 px)"),
            ));
        }
        let inside = self.x.checked_add(self.w).is_some_and(|r| r <= width)
            && self.y.checked_add(self.h).is_some_and(|b| b <= height);
        if !inside {
            return Err(Error::param(
                "roi",
                format!(
                    "{self} reaches outside the {width}×{height} frame \
                     (need x+w ≤ {width} and y+h ≤ {height})"
                ),
            ));
        }
        Ok(())
    }

    /// The ROI's centre in px (continuous coordinates where pixel centres are integers).
    pub fn centre(&self) -> (f64, f64) {
        (
            self.x as f64 + (self.w as f64 - 1.0) / 2.0,
            self.y as f64 + (self.h as f64 - 1.0) / 2.0,
        )
    }
}

impl std::fmt::Display for Roi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ROI {},{},{},{}", self.x, self.y, self.w, self.h)
    }
}

/// A displacement relative to the reference frame, in px: +dx right, +dy **down** (image
/// coordinates; see the module docs for the sign of Eq. 13).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Displacement {
    /// Horizontal displacement (px, + to the right).
    pub dx: f64,
    /// Vertical displacement (px, + downwards).
    pub dy: f64,
}

/// The displacement history of one ROI over a video.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TrackResult {
    /// Tracker name (`centroid`, `klt`, `phase`).
    pub method: String,
    /// Index of the reference frame in the video.
    pub reference_frame: usize,
    /// The ROI tracked (px).
    pub roi: Option<Roi>,
    /// Displacement of each frame, in video order (px).
    pub displacements: Vec<Displacement>,
    /// Features that contributed to each frame's displacement (1 for a centroid, the number of
    /// features passing the checks for KLT).
    pub features_used: Vec<usize>,
}

impl TrackResult {
    /// An empty history for `method`.
    pub fn new(method: impl Into<String>, reference_frame: usize, roi: Option<Roi>) -> Self {
        TrackResult {
            method: method.into(),
            reference_frame,
            roi,
            ..Default::default()
        }
    }

    /// Appends one frame's displacement.
    pub fn push(&mut self, d: Displacement, features_used: usize) {
        self.displacements.push(d);
        self.features_used.push(features_used);
    }

    /// Horizontal history (px).
    pub fn dx(&self) -> Vec<f64> {
        self.displacements.iter().map(|d| d.dx).collect()
    }

    /// Vertical history (px, + down).
    pub fn dy(&self) -> Vec<f64> {
        self.displacements.iter().map(|d| d.dy).collect()
    }

    /// Peak-to-peak (max − min) of dx and dy in px; `(0, 0)` when empty.
    pub fn peak_to_peak(&self) -> (f64, f64) {
        let p = |v: Vec<f64>| crate::metrics::peak_to_peak(&v).unwrap_or(0.0);
        (p(self.dx()), p(self.dy()))
    }

    /// The smallest number of features used in any frame (0 when empty).
    pub fn min_features_used(&self) -> usize {
        self.features_used.iter().copied().min().unwrap_or(0)
    }
}

/// Something that measures a frame's displacement relative to the reference frame it was built
/// from.
pub trait Tracker {
    /// Short name for reports (`centroid`, `klt`, `phase`).
    fn name(&self) -> &'static str;

    /// Displacement of `frame` relative to the reference frame (px, +x right, +y down). Frames
    /// should be given in video order: trackers may use the previous estimate as a start.
    fn track(&mut self, frame: &Frame) -> Result<Displacement>;

    /// How many features contributed to the last [`Tracker::track`] result.
    fn features_used(&self) -> usize {
        1
    }
}

/// Tracks every frame of `frames` (in order) with `tracker` into a [`TrackResult`].
pub fn track_all<'a, T: Tracker + ?Sized>(
    tracker: &mut T,
    frames: impl IntoIterator<Item = &'a Frame>,
    reference_frame: usize,
    roi: Option<Roi>,
) -> Result<TrackResult> {
    let mut out = TrackResult::new(tracker.name(), reference_frame, roi);
    for f in frames {
        let d = tracker.track(f)?;
        out.push(d, tracker.features_used());
    }
    Ok(out)
}

/// Checks a frame's channel count and sample count without copying it.
pub(crate) fn check_frame(frame: &Frame) -> Result<()> {
    if frame.channels != 1 && frame.channels != 3 {
        return Err(Error::param(
            "frame",
            format!("{} channels: expected 1 or 3", frame.channels),
        ));
    }
    if frame.data.len() != frame.pixels() * frame.channels {
        return Err(Error::param(
            "frame",
            format!(
                "{}×{}×{} frame holds {} samples",
                frame.width,
                frame.height,
                frame.channels,
                frame.data.len()
            ),
        ));
    }
    Ok(())
}

/// The luminance of a frame as one `f32` plane (copies grey frames).
pub(crate) fn luma_plane(frame: &Frame) -> Result<Vec<f32>> {
    check_frame(frame)?;
    Ok(frame.luma())
}

/// Checks that `frame` has the reference's size.
pub(crate) fn check_size(frame: &Frame, width: usize, height: usize) -> Result<()> {
    if (frame.width, frame.height) != (width, height) {
        return Err(Error::param(
            "frame",
            format!(
                "{}×{} frame, but the reference frame is {width}×{height}",
                frame.width, frame.height
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roi_validation() {
        assert!(Roi::new(0, 0, 10, 10).validate(10, 10).is_ok());
        let e = Roi::new(5, 0, 10, 10).validate(10, 10).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("10×10 frame"), "{m}");
        assert!(Roi::new(0, 0, 0, 3).validate(10, 10).is_err());
        assert!(Roi::new(usize::MAX, 0, 2, 3).validate(10, 10).is_err());
    }

    #[test]
    fn roi_parse() {
        assert_eq!(Roi::parse("1, 2,3,4").unwrap(), Roi::new(1, 2, 3, 4));
        assert!(Roi::parse("1,2,3").is_err());
        assert!(Roi::parse("1,2,3,-4").is_err());
        assert!(Roi::parse("a,b,c,d").is_err());
    }
}

/// Write a track as CSV: `frame,time_s,dx_px,dy_px` (plus `dx_mm,dy_mm` with a calibration in
/// mm per pixel), atomically.
pub fn write_csv(
    path: &std::path::Path,
    result: &TrackResult,
    times_s: &[f64],
    mm_per_px: Option<f64>,
) -> Result<()> {
    let mut s = String::from("frame,time_s,dx_px,dy_px");
    if mm_per_px.is_some() {
        s.push_str(",dx_mm,dy_mm");
    }
    s.push('\n');
    for (i, d) in result.displacements.iter().enumerate() {
        s.push_str(&format!("{i},{},{},{}", times_s[i], d.dx, d.dy));
        if let Some(c) = mm_per_px {
            s.push_str(&format!(",{},{}", d.dx * c, d.dy * c));
        }
        s.push('\n');
    }
    crate::util::write_atomic(path, s.as_bytes())
}

/// Result of comparing a tracked history with a reference history.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// Axis compared (`x` or `y`: the one with the larger tracked motion).
    pub axis: String,
    /// Samples compared (track samples inside the reference's time range).
    pub samples: usize,
    /// Peak-to-peak of the reference, px.
    pub reference_p2p_px: f64,
    /// Peak-to-peak of the track, px.
    pub measured_p2p_px: f64,
    /// Expected peak-to-peak `(1+α)·δ'` (Eq. 21), px.
    pub expected_p2p_px: f64,
    /// Percent error (Eq. 22).
    pub error_pct: f64,
    /// TRAC between `(1+α)·reference` and the track (Eq. 23).
    pub trac: f64,
    /// Scale that maps the measured peak-to-peak onto the expected one.
    pub psi: f64,
}

/// Compare a track CSV (from `phasemag track`) with a reference CSV holding `time_s` and
/// `displacement_px` (or `displacement_mm`, converted with `mm_per_px`), resampled linearly to
/// the track's times.
pub fn compare(
    track_csv: &std::path::Path,
    reference_csv: &std::path::Path,
    alpha: f64,
    mm_per_px: Option<f64>,
) -> Result<Comparison> {
    use crate::util::Table;
    if !(alpha.is_finite() && alpha >= 0.0) {
        return Err(Error::param("alpha", format!("must be ≥ 0, got {alpha}")));
    }
    let t = Table::read(track_csv)?;
    let r = Table::read(reference_csv)?;
    let missing = |p: &std::path::Path, c: &str| {
        Error::input(
            p,
            format!("no column {c:?} (columns: {})", t.columns.join(",")),
        )
    };
    let tt = t
        .column("time_s")
        .ok_or_else(|| missing(track_csv, "time_s"))?;
    let dx = t
        .column("dx_px")
        .ok_or_else(|| missing(track_csv, "dx_px"))?;
    let dy = t
        .column("dy_px")
        .ok_or_else(|| missing(track_csv, "dy_px"))?;
    let rt = r
        .column("time_s")
        .ok_or_else(|| Error::input(reference_csv, "no column \"time_s\""))?;
    let rv = match (r.column("displacement_px"), r.column("displacement_mm")) {
        (Some(v), _) => v,
        (None, Some(v)) => {
            let c = mm_per_px.ok_or_else(|| {
                Error::param(
                    "mm-per-px",
                    "the reference is in mm (displacement_mm): give --mm-per-px",
                )
            })?;
            v.iter().map(|x| x / c).collect()
        }
        _ => {
            return Err(Error::input(
                reference_csv,
                "expected a displacement_px or displacement_mm column",
            ))
        }
    };
    let (axis, m) = if crate::metrics::peak_to_peak(&dx)? >= crate::metrics::peak_to_peak(&dy)? {
        ("x", dx)
    } else {
        ("y", dy)
    };
    let res = crate::metrics::resample_linear(&rt, &rv, &tt)?;
    let m = &m[res.start..res.start + res.values.len()];
    if m.len() < 3 {
        return Err(Error::input(
            reference_csv,
            "fewer than 3 track samples fall inside the reference's time range",
        ));
    }
    let delta = crate::metrics::peak_to_peak(&res.values)?;
    let measured = crate::metrics::peak_to_peak(m)?;
    let expected: Vec<f64> = res.values.iter().map(|v| (1.0 + alpha) * v).collect();
    let exp_p2p = crate::metrics::expected_magnified(delta, alpha);
    Ok(Comparison {
        axis: axis.into(),
        samples: m.len(),
        reference_p2p_px: delta,
        measured_p2p_px: measured,
        expected_p2p_px: exp_p2p,
        error_pct: crate::metrics::percent_error(measured, delta, alpha)?,
        trac: crate::metrics::trac(&expected, m)?,
        psi: if measured > 0.0 {
            exp_p2p / measured
        } else {
            f64::NAN
        },
    })
}

/// A tracker by name (the CLI's `--method`, the study's `--trackers`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum TrackerKind {
    /// Binary centroid of the Otsu-thresholded ROI (Eqs. 12-13).
    Centroid,
    /// Intensity-weighted centroid of the object's support in the ROI.
    CentroidWeighted,
    /// KLT edge features (Eqs. 14-18).
    Klt,
    /// Phase-based displacement from the steerable pyramid (GPU).
    Phase,
}

impl TrackerKind {
    /// Name in tables and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TrackerKind::Centroid => "centroid",
            TrackerKind::CentroidWeighted => "centroid-weighted",
            TrackerKind::Klt => "klt",
            TrackerKind::Phase => "phase",
        }
    }

    /// Whether it needs a GPU.
    pub fn needs_gpu(self) -> bool {
        self == TrackerKind::Phase
    }
}

impl std::str::FromStr for TrackerKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim() {
            "centroid" => Ok(TrackerKind::Centroid),
            "centroid-weighted" => Ok(TrackerKind::CentroidWeighted),
            "klt" => Ok(TrackerKind::Klt),
            "phase" => Ok(TrackerKind::Phase),
            o => Err(Error::param(
                "trackers",
                format!("unknown tracker {o:?}: use centroid, centroid-weighted, klt or phase"),
            )),
        }
    }
}

/// Options of every tracker kind (each uses its own; the ROI is common).
#[derive(Clone, Copy, Debug, Default)]
pub struct TrackerOptions {
    /// Region of interest, px (`None`: the whole frame).
    pub roi: Option<Roi>,
    /// Centroid options (its `roi` and `weighted` are set from the above and the kind).
    pub centroid: centroid::CentroidOptions,
    /// KLT options (its `roi` is set from the above).
    pub klt: klt::KltOptions,
}

/// The one tracker factory: a tracker of `kind` on `reference`. The phase tracker measures
/// with `meter` (a GPU pyramid shared by every phase tracker of that frame size); the others
/// need none.
pub fn make_tracker<'g>(
    kind: TrackerKind,
    reference: &Frame,
    opts: &TrackerOptions,
    meter: Option<(&'g crate::gpu::Gpu, &std::sync::Arc<phase::PhaseMeter>)>,
) -> Result<Box<dyn Tracker + 'g>> {
    Ok(match kind {
        TrackerKind::Centroid | TrackerKind::CentroidWeighted => {
            Box::new(centroid::CentroidTracker::new(
                reference,
                centroid::CentroidOptions {
                    roi: opts.roi,
                    weighted: kind == TrackerKind::CentroidWeighted || opts.centroid.weighted,
                    ..opts.centroid
                },
            )?)
        }
        TrackerKind::Klt => Box::new(klt::KltTracker::new(
            reference,
            klt::KltOptions {
                roi: opts.roi,
                ..opts.klt
            },
        )?),
        TrackerKind::Phase => {
            let (gpu, meter) = meter.ok_or_else(|| {
                Error::param("tracker", "the phase tracker needs a GPU (phase meter)")
            })?;
            Box::new(phase::PhaseTracker::with_meter(
                gpu,
                meter.clone(),
                reference,
                opts.roi,
            )?)
        }
    })
}

/// What to track in a recording.
#[derive(Clone, Debug)]
pub struct TrackJob {
    /// Tracker.
    pub kind: TrackerKind,
    /// Its options (and the ROI).
    pub options: TrackerOptions,
    /// Reference frame index.
    pub reference_frame: usize,
    /// Frame rate, frames/s (`None`: the recording's own).
    pub fps: Option<f64>,
    /// Calibration, mm per pixel (adds dx_mm, dy_mm to the CSV).
    pub mm_per_px: Option<f64>,
}

/// What [`track_recording`] measured.
#[derive(Clone, Debug, Serialize)]
pub struct TrackSummary {
    /// Tracker name.
    pub method: String,
    /// Frames tracked.
    pub frames: usize,
    /// Frame rate, frames/s.
    pub fps: f64,
    /// ROI, px.
    pub roi: Option<Roi>,
    /// Reference frame.
    pub reference_frame: usize,
    /// Peak-to-peak along x, px.
    pub p2p_x_px: f64,
    /// Peak-to-peak along y, px.
    pub p2p_y_px: f64,
    /// In mm, with a calibration.
    pub p2p_x_mm: Option<f64>,
    /// In mm, with a calibration.
    pub p2p_y_mm: Option<f64>,
    /// Fewest features used in any frame.
    pub features_used_min: usize,
    /// The CSV written.
    pub csv: std::path::PathBuf,
}

/// Track `job.kind` through the recording at `input` and write `output` (CSV of
/// frame,time_s,dx_px,dy_px[,dx_mm,dy_mm], written whole or not at all). `gpu` is needed by
/// the phase tracker only.
pub fn track_recording(
    input: &std::path::Path,
    output: &std::path::Path,
    job: &TrackJob,
    limits: &crate::video::Limits,
    gpu: Option<&crate::gpu::Gpu>,
    observer: &dyn crate::observe::Observer,
) -> Result<TrackSummary> {
    let mut src = crate::video::open(input, limits)?;
    let info = src.info().clone();
    let reference = job.reference_frame;
    if reference >= info.frames {
        return Err(Error::param(
            "reference-frame",
            format!("{reference} is outside the {}-frame recording", info.frames),
        ));
    }
    if let Some(c) = job.mm_per_px {
        if !(c.is_finite() && c > 0.0) {
            return Err(Error::param("mm-per-px", format!("must be > 0, got {c}")));
        }
    }
    let fps = job.fps.or(info.fps).ok_or_else(|| {
        Error::param(
            "fps",
            "the input carries no frame rate; give --fps (frames/s)",
        )
    })?;
    if let Some(r) = job.options.roi {
        r.validate(info.width, info.height)?;
    }
    let ref_frame = src.read_frame(reference)?;
    let meter = match (job.kind.needs_gpu(), gpu) {
        (false, _) => None,
        (true, None) => {
            return Err(Error::param("method", "the phase tracker needs a GPU"));
        }
        (true, Some(g)) => {
            let fft = crate::fft::FftEngine::new(g);
            Some((
                g,
                std::sync::Arc::new(phase::PhaseMeter::new(
                    g,
                    &fft,
                    info.height,
                    info.width,
                    &phase::PhaseOptions::default().pyramid,
                )?),
            ))
        }
    };
    let mut tracker = make_tracker(
        job.kind,
        &ref_frame,
        &job.options,
        meter.as_ref().map(|(g, m)| (*g, m)),
    )?;
    let roi = job.options.roi;
    let mut result = TrackResult::new(tracker.name(), reference, roi);
    let pb = crate::observe::Progress::new(observer, "tracking", info.frames as u64);
    for t in 0..info.frames {
        let f = src.read_frame(t)?;
        let d = tracker.track(&f)?;
        result.push(d, tracker.features_used());
        pb.inc();
    }
    let times = crate::metrics::frame_times(info.frames, fps);
    write_csv(output, &result, &times, job.mm_per_px)?;
    let (px, py) = result.peak_to_peak();
    Ok(TrackSummary {
        method: result.method.clone(),
        frames: info.frames,
        fps,
        roi,
        reference_frame: reference,
        p2p_x_px: px,
        p2p_y_px: py,
        p2p_x_mm: job.mm_per_px.map(|c| c * px),
        p2p_y_mm: job.mm_per_px.map(|c| c * py),
        features_used_min: result.min_features_used(),
        csv: output.to_path_buf(),
    })
}

impl std::fmt::Display for TrackSummary {
    /// What `phasemag track` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mm = match (self.p2p_x_mm, self.p2p_y_mm) {
            (Some(x), Some(y)) => format!(" ({x:.4} mm, {y:.4} mm)"),
            _ => String::new(),
        };
        writeln!(
            f,
            "{} over {} frames: peak-to-peak x {:.4} px, y {:.4} px{mm}",
            self.method, self.frames, self.p2p_x_px, self.p2p_y_px
        )?;
        writeln!(
            f,
            "features used (min over frames): {}",
            self.features_used_min
        )?;
        write!(f, "wrote {}", self.csv.display())
    }
}

impl std::fmt::Display for Comparison {
    /// What `phasemag compare` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "axis {}: measured p2p {:.4} px, expected (1+α)δ' {:.4} px (δ' {:.4} px)\nerror {:.2} %, TRAC {:.4}, ψ {:.4} over {} samples",
            self.axis, self.measured_p2p_px, self.expected_p2p_px, self.reference_p2p_px, self.error_pct, self.trac, self.psi, self.samples
        )
    }
}
