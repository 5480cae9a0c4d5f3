//! From video to vibration modes: the displacement field of a recording, its motion spectrum,
//! suggested bands, output-only modal identification (FDD / EFDD), pictures, an HTML report and
//! Universal File Format export, in one streaming pass over the frames.
//!
//! 1. **Field.** Points on a grid over the ROI (or given); each frame's phase-based
//!    displacement at every point with structure ([`crate::field`]) on the GPU.
//! 2. **Spectra.** As frames arrive, every half-overlapping Hann segment of every channel (a
//!    point and an axis) is transformed ([`spectrum`]); the per-channel Welch densities
//!    accumulate, and the segment spectra of the analysed band are spilled to a file.
//! 3. **Modes.** Per line of the band the singular values of the cross-spectral matrix
//!    ([`fdd`]); modes at the peaks of the first, refined by EFDD; a mode's shape is the
//!    `s₁`-weighted mean of the phase-aligned first singular vectors over its bell.
//! 4. **Outputs** ([`write`]): `points.csv`, `displacements.npy`, `spectrum.csv`, `bands.csv`,
//!    `modes.csv`, `shapes.csv`, `svd.png`, `mode_N.png` and `mode_N.gif`, `report.html`,
//!    `geometry.uff`, `displacements.uff` (58b), `spectra.uff`, `modes.uff`, `summary.json`.
//!    The folder is staged and appears complete or not at all.
//!
//! **Memory.** The host holds one segment of every channel (`segment × channels × 8` bytes),
//! the per-channel densities (`channels × (segment/2 + 1) × 8`) and, after the pass, one line
//! of segment spectra at a time (`segments × channels × 16`) and the first singular vectors of
//! the band (`lines × channels × 16`). Histories are written to `displacements.npy` as they
//! are measured and read back once, in blocks, for the UFF export (at most
//! [`TRANSPOSE_BUDGET`] bytes at a time, [`write::write_time_responses`]); segment spectra go
//! to a scratch file in the staging folder (`segments × lines × channels × 8` bytes on disk,
//! deleted at the end). Nothing grows with the clip length but the files.

pub mod fdd;
pub mod report;
pub mod spectrum;
pub mod uff;
pub mod write;

use std::io::{BufWriter, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use rustfft::num_complex::Complex;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::fft::FftEngine;
use crate::field::{FieldOptions, FieldPoint, PhaseField};
use crate::gpu::Gpu;
use crate::observe::{Observer, Progress};
use crate::track::Roi;
use crate::video::FrameSource;

/// Bytes of histories held at once when `displacements.uff` is written.
pub const TRANSPOSE_BUDGET: usize = 8 << 20;
/// A peak must stand this many times above the median of the band (10 dB).
pub const PEAK_FACTOR: f64 = 10.0;
/// Two peaks of the first singular value whose vectors agree this well (MAC) are one mode.
pub const SAME_MODE_MAC: f64 = 0.8;
/// A component of a point is analysed where its information (the Schur complement of the
/// point's phase least squares) is at least this fraction of the point's stronger component:
/// its noise is then at most √10 ≈ 3.2 times the other's. Along a straight edge the image fixes
/// only the normal component, and the tangential one is noise (px of it on a horizontal beam).
pub const AXIS_INFORMATION: f64 = 0.1;

/// Which displacement components the analysis uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Axis {
    /// Horizontal only.
    X,
    /// Vertical only.
    Y,
    /// Both.
    Both,
}

impl Axis {
    /// The component indices (0 = x, 1 = y).
    pub fn components(self) -> &'static [usize] {
        match self {
            Axis::X => &[0],
            Axis::Y => &[1],
            Axis::Both => &[0, 1],
        }
    }
}

/// What `phasemag modes` does.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModesParams {
    /// Region of interest, px (the whole frame without one).
    pub roi: Option<Roi>,
    /// Grid step, px (8); also the window half-width of each point.
    pub grid: usize,
    /// Points given instead of a grid, px.
    pub points: Option<Vec<(f64, f64)>>,
    /// Components analysed (both).
    pub axis: Axis,
    /// Pyramid level of the measurement (`None`: chosen from the structure's scale).
    pub level: Option<usize>,
    /// Band analysed, Hz (`None`: two lines above 0 to Nyquist).
    pub band: Option<(f64, f64)>,
    /// Most modes reported (10).
    pub max_modes: usize,
    /// Welch segment, frames (`None`: `min(512, largest power of two ≤ T/4)`).
    pub segment: Option<usize>,
    /// Calibration, mm per px (UFF geometry and displacements in mm).
    pub mm_per_px: Option<f64>,
    /// Frame rate, frames/s (`None`: the recording's).
    pub fps: Option<f64>,
    /// Reference frame (0).
    pub reference_frame: usize,
    /// Animated GIF per mode (true).
    pub gifs: bool,
    /// Also magnify the recording once per mode (`magnified_mode_N/`, 16-bit PNG frames):
    /// Butterworth band ±max(one line, 2ζf) around the mode, α from the Eq. 20 bound with
    /// ε = 0.5 (false).
    pub magnify_modes: bool,
}

impl Default for ModesParams {
    fn default() -> Self {
        ModesParams {
            roi: None,
            grid: 8,
            points: None,
            axis: Axis::Both,
            level: None,
            band: None,
            max_modes: 10,
            segment: None,
            mm_per_px: None,
            fps: None,
            reference_frame: 0,
            gifs: true,
            magnify_modes: false,
        }
    }
}

/// A damping ratio as a percentage ("–" when there is none).
pub(crate) fn percent(v: Option<f64>) -> String {
    v.map(|z| format!("{:.2} %", 100.0 * z))
        .unwrap_or_else(|| "–".into())
}

/// Above this least relative spread a damping ratio is reported as not measurable.
pub const DAMPING_SPREAD_LIMIT: f64 = 0.5;

/// The least spread of a damping ratio in words: "spread ≥ ±15 %", or that the record is too
/// short (above [`DAMPING_SPREAD_LIMIT`]).
pub(crate) fn spread(s: f64) -> String {
    if s > DAMPING_SPREAD_LIMIT {
        format!(
            "spread ≥ ±{:.0} %: too short a record to measure damping",
            100.0 * s
        )
    } else {
        format!("spread ≥ ±{:.0} %", 100.0 * s)
    }
}

/// One identified mode.
#[derive(Clone, Debug, Serialize)]
pub struct Mode {
    /// 1-based.
    pub mode: usize,
    /// Natural frequency, Hz (EFDD).
    pub frequency_hz: f64,
    /// Damping ratio: the SDOF bell's frequency-domain fit ([`fdd::sdof_fit`]), else (where
    /// the fit fails) EFDD's log decrement; `None` when neither has enough of the bell.
    pub damping_ratio: Option<f64>,
    /// Damping ratio from the half-power bandwidth.
    pub damping_half_power: Option<f64>,
    /// Largest MAC with another mode.
    pub mac_max_other: f64,
    /// Damping ratio from EFDD's log decrement of the bell's autocorrelation.
    pub damping_log_decrement: Option<f64>,
    /// The least relative standard deviation of `damping_ratio` that any estimator has at this
    /// record length, `1/√(ζ ω T)` ([`fdd::damping_spread_bound`]): 0.16 means ±16 % of ζ at
    /// best.
    pub damping_rel_sd_bound: Option<f64>,
    /// Frequency of the first singular value's peak line, Hz.
    pub peak_hz: f64,
    /// `s₁` at the peak, px²/Hz.
    pub s1: f64,
    /// Shape per measured point: complex (dx, dy), largest component magnitude 1.
    #[serde(skip)]
    pub shape: Vec<[Complex<f64>; 2]>,
}

/// A suggested band for `magnify`.
#[derive(Clone, Debug, Serialize)]
pub struct Band {
    /// Peak of the averaged spectrum, Hz.
    pub frequency_hz: f64,
    /// Suggested band, Hz.
    pub low_hz: f64,
    /// Upper edge, Hz.
    pub high_hz: f64,
    /// The averaged density at the peak, px²/Hz.
    pub density: f64,
}

/// Everything the analysis found (and wrote).
#[derive(Clone, Debug, Serialize)]
pub struct ModesResult {
    /// Frames analysed.
    pub frames: usize,
    /// Frame rate, frames/s.
    pub fps: f64,
    /// Welch segment, frames.
    pub segment: usize,
    /// Segments averaged.
    pub segments: usize,
    /// Line spacing, Hz.
    pub resolution_hz: f64,
    /// Band analysed, Hz.
    pub band_hz: (f64, f64),
    /// Pyramid level measured.
    pub level: usize,
    /// All points (masked ones included).
    pub points: Vec<FieldPoint>,
    /// Indices of the measured points.
    pub measured: Vec<usize>,
    /// Channels analysed (components of measured points).
    pub channels: usize,
    /// Per channel: the measured point (index into [`Self::measured`]) and the component
    /// (0 = x, 1 = y). A component is left out where the image fixes only the other one
    /// (see [`AXIS_INFORMATION`]).
    pub channel_map: Vec<(usize, usize)>,
    /// Suggested bands (strongest first).
    pub bands: Vec<Band>,
    /// Modes (by frequency).
    pub modes: Vec<Mode>,
    /// Frequencies of the lines, Hz.
    pub frequencies_hz: Vec<f64>,
    /// Amplitude-weighted average density per line, px²/Hz.
    pub average_density: Vec<f64>,
    /// First and second singular values per line (0 outside the band).
    pub s1: Vec<f64>,
    /// Second singular value.
    pub s2: Vec<f64>,
    /// Per channel Welch density (`channels × lines`).
    #[serde(skip)]
    pub densities: Vec<Vec<f64>>,
    /// The output folder.
    pub output: PathBuf,
    /// The `magnify` command suggested per band.
    pub commands: Vec<String>,
    /// Seconds spent.
    pub seconds: f64,
}

impl std::fmt::Display for ModesResult {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} of {} points measured (level {}), {} frames at {} frames/s, segment {} ({} segments, {:.4} Hz lines)",
            self.measured.len(),
            self.points.len(),
            self.level,
            self.frames,
            self.fps,
            self.segment,
            self.segments,
            self.resolution_hz
        )?;
        for m in &self.modes {
            writeln!(
                f,
                "mode {}: {:.4} Hz, damping {} ({}log decrement {}, half-power {}), max MAC with another mode {:.3}",
                m.mode,
                m.frequency_hz,
                percent(m.damping_ratio),
                m.damping_rel_sd_bound
                    .map(|s| format!("{}; ", spread(s)))
                    .unwrap_or_default(),
                percent(m.damping_log_decrement),
                percent(m.damping_half_power),
                m.mac_max_other
            )?;
        }
        for c in &self.commands {
            writeln!(f, "magnify: {c}")?;
        }
        write!(f, "wrote {}", self.output.display())
    }
}

/// Analyse `input` (any recording [`crate::video::open`] reads) into the folder `output`.
pub fn modes_recording(
    gpu: &Gpu,
    input: &Path,
    output: &Path,
    p: &ModesParams,
    limits: &crate::video::Limits,
    observer: &dyn Observer,
) -> Result<ModesResult> {
    let mut src = crate::video::open(input, limits)?;
    run_modes(
        gpu,
        &mut *src,
        &input.display().to_string(),
        output,
        p,
        observer,
    )
}

/// Check `p` against a recording of `frames` frames at `fps` and return the segment and the
/// band's lines `lo..=hi`.
pub fn plan(p: &ModesParams, frames: usize, fps: f64) -> Result<(usize, usize, usize)> {
    if p.max_modes == 0 {
        return Err(Error::param("max-modes", "must be at least 1"));
    }
    if let Some(c) = p.mm_per_px {
        if !(c.is_finite() && c > 0.0) {
            return Err(Error::param("mm-per-px", format!("must be > 0, got {c}")));
        }
    }
    let seg = p
        .segment
        .unwrap_or_else(|| spectrum::default_segment(frames));
    if seg < 8 {
        return Err(Error::param(
            "segment",
            format!("{frames} frames give a segment of {seg}: modal analysis needs at least 32 frames (segments of 8)"),
        ));
    }
    if frames < seg {
        return Err(Error::param(
            "segment",
            format!("the recording has {frames} frames, fewer than one segment of {seg}: give a shorter --segment or a longer recording"),
        ));
    }
    let nyq = fps / 2.0;
    let df = fps / seg as f64;
    let (lo, hi) = match p.band {
        None => (2, seg / 2),
        Some((a, b)) => {
            if !(a.is_finite() && b.is_finite() && a >= 0.0 && b > a) {
                return Err(Error::param(
                    "band",
                    format!("{a},{b} Hz: give FL,FH with 0 ≤ FL < FH"),
                ));
            }
            if a >= nyq {
                return Err(Error::param(
                    "band",
                    format!(
                        "{a}-{b} Hz lies above the Nyquist frequency {nyq} Hz of {fps} frames/s"
                    ),
                ));
            }
            let lo = ((a / df).ceil() as usize).max(1);
            let hi = ((b.min(nyq) / df).floor() as usize).min(seg / 2);
            (lo, hi)
        }
    };
    if hi < lo + 2 {
        return Err(Error::param(
            "band",
            format!(
                "the band holds {} lines of {df:.4} Hz: widen it or use a longer --segment",
                (hi + 1).saturating_sub(lo)
            ),
        ));
    }
    Ok((seg, lo, hi))
}

/// Analyse frames from `source` (see the module docs); `input` names it in the suggested
/// commands.
pub fn run_modes(
    gpu: &Gpu,
    source: &mut dyn FrameSource,
    input: &str,
    output: &Path,
    p: &ModesParams,
    observer: &dyn Observer,
) -> Result<ModesResult> {
    let t0 = std::time::Instant::now();
    let info = source.info().clone();
    let frames = info.frames;
    let fps = p.fps.or(info.fps).ok_or_else(|| {
        Error::param(
            "fps",
            "the input carries no frame rate; give --fps (frames/s)",
        )
    })?;
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::param(
            "fps",
            format!("{fps} must be a positive frame rate"),
        ));
    }
    let (seg, lo, hi) = plan(p, frames, fps)?;
    if p.reference_frame >= frames {
        return Err(Error::param(
            "reference-frame",
            format!(
                "{} is outside the {frames}-frame recording",
                p.reference_frame
            ),
        ));
    }
    let pts = match (&p.points, p.roi) {
        (Some(_), Some(_)) => {
            return Err(Error::param(
                "roi",
                "a region and a list of points both choose the points: give a region (a grid \
                 over it) or the points, not both",
            ))
        }
        (Some(v), None) => v.clone(),
        (None, roi) => crate::field::grid_points(info.width, info.height, roi, p.grid)?,
    };
    let staging = crate::video::writer::Staging::new(output, true)?;
    let dir = staging.path().to_path_buf();
    let reference = source.read_frame(p.reference_frame)?;
    let fft = FftEngine::new(gpu);
    let fopts = FieldOptions {
        radius: p.grid as f64,
        level: p.level,
        ..Default::default()
    };
    let mut field = PhaseField::new(gpu, &fft, &reference, &pts, &fopts)?;
    let level = field.level();
    observer.message(&format!(
        "{} of {} points have structure; measuring at pyramid level {level}",
        field.active().len(),
        pts.len()
    ));
    let measured: Vec<usize> = field.active().to_vec();
    let np = measured.len();
    // Which components each point determines: the reference measured against itself gives
    // every point's information matrix (then the field starts afresh).
    let (_, info) = field.measure_with_information(&reference)?;
    field.reset_history();
    let channel_map = channels_of(&info, p.axis.components());
    if channel_map.is_empty() {
        return Err(Error::param(
            "roi",
            "no point fixes the chosen --axis (the image's edges there run only along it): choose another --axis or a ROI across edges",
        ));
    }
    let dropped = np * p.axis.components().len() - channel_map.len();
    if dropped > 0 {
        observer.message(&format!(
            "{dropped} point components left out of the analysis: there the image fixes only the other axis (information below {AXIS_INFORMATION} of the point's stronger axis)"
        ));
    }
    let nch = channel_map.len();
    let lines = seg / 2 + 1;
    let nl = hi - lo + 1;
    let hop = seg / 2;
    let segments = spectrum::segment_count(frames, seg);

    // Streaming pass.
    let npy_path = dir.join("displacements.npy");
    let file = std::fs::File::create(&npy_path).map_err(|e| Error::io(&npy_path, e))?;
    let mut npy = BufWriter::new(file);
    npy.write_all(&uff::npy_header(&[frames, np, 2]))
        .map_err(|e| Error::io(&npy_path, e))?;
    let spill_path = dir.join(".segment-spectra");
    let spill_file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(&spill_path)
        .map_err(|e| Error::io(&spill_path, e))?;
    let mut spill = BufWriter::new(&spill_file);
    let mut ring: Vec<Vec<f64>> = vec![vec![0.0; seg]; nch];
    let mut psd = vec![vec![0.0f64; lines]; nch];
    let mut xf = spectrum::SegmentTransform::new(seg);
    let mut done_segments = 0usize;
    let pb = Progress::new(observer, "measuring", frames as u64);
    let mut row = Vec::with_capacity(np * 8);
    let mut block: Vec<u8> = Vec::with_capacity(nl * nch * 8);
    for t in 0..frames {
        if observer.cancelled() {
            return Err(Error::Cancelled);
        }
        let frame = source.read_frame(t)?;
        let d = field.measure(&frame)?;
        row.clear();
        for v in &d {
            row.extend_from_slice(&(v[0] as f32).to_le_bytes());
            row.extend_from_slice(&(v[1] as f32).to_le_bytes());
        }
        npy.write_all(&row).map_err(|e| Error::io(&npy_path, e))?;
        for (r, &(q, c)) in ring.iter_mut().zip(&channel_map) {
            r[t % seg] = d[q][c];
        }
        if t + 1 >= seg && (t + 1 - seg) % hop == 0 && done_segments < segments {
            let start = t + 1 - seg;
            block.clear();
            let mut spectra = Vec::with_capacity(nch);
            let mut x = vec![0.0; seg];
            for (c, r) in ring.iter().enumerate() {
                for (k, xv) in x.iter_mut().enumerate() {
                    *xv = r[(start + k) % seg];
                }
                let s = xf.spectrum(&x);
                for (acc, z) in psd[c].iter_mut().zip(&s) {
                    *acc += z.norm_sqr();
                }
                spectra.push(s);
            }
            for l in lo..=hi {
                for s in &spectra {
                    block.extend_from_slice(&(s[l].re as f32).to_le_bytes());
                    block.extend_from_slice(&(s[l].im as f32).to_le_bytes());
                }
            }
            spill
                .write_all(&block)
                .map_err(|e| Error::io(&spill_path, e))?;
            done_segments += 1;
        }
        pb.inc();
    }
    npy.flush().map_err(|e| Error::io(&npy_path, e))?;
    drop(npy);
    spill.flush().map_err(|e| Error::io(&spill_path, e))?;
    drop(spill);
    let k = done_segments;
    let u = xf.window_power();
    let df = fps / seg as f64;
    for ch in psd.iter_mut() {
        for (l, v) in ch.iter_mut().enumerate() {
            *v *= spectrum::density_scale(l, seg, fps, u) / k as f64;
        }
    }
    // Amplitude-weighted average (weights: each channel's RMS over the band).
    let weights: Vec<f64> = psd
        .iter()
        .map(|ch| (ch[lo..=hi].iter().sum::<f64>() * df).sqrt())
        .collect();
    let wsum: f64 = weights.iter().sum::<f64>().max(f64::MIN_POSITIVE);
    let average: Vec<f64> = (0..lines)
        .map(|l| {
            psd.iter()
                .zip(&weights)
                .map(|(ch, w)| ch[l] * w)
                .sum::<f64>()
                / wsum
        })
        .collect();

    // FDD, line by line from the spill.
    let mut s1 = vec![0.0; lines];
    let mut s2 = vec![0.0; lines];
    let mut u1: Vec<Vec<Complex<f64>>> = vec![Vec::new(); lines];
    let pb = Progress::new(observer, "FDD", nl as u64);
    let mut buf = vec![0u8; nch * 8];
    let mut a = vec![Complex::new(0.0, 0.0); nch * k];
    for l in lo..=hi {
        if observer.cancelled() {
            return Err(Error::Cancelled);
        }
        let scale = (spectrum::density_scale(l, seg, fps, u) / k as f64).sqrt();
        for seg_k in 0..k {
            let off = ((seg_k * nl + (l - lo)) * nch * 8) as u64;
            spill_file
                .read_exact_at(&mut buf, off)
                .map_err(|e| Error::io(&spill_path, e))?;
            for c in 0..nch {
                let re = f32::from_le_bytes(buf[c * 8..c * 8 + 4].try_into().expect("4"));
                let im = f32::from_le_bytes(buf[c * 8 + 4..c * 8 + 8].try_into().expect("4"));
                a[seg_k * nch + c] = Complex::new(re as f64, im as f64) * scale;
            }
        }
        let r = fdd::line_svd(&a, nch, k);
        s1[l] = r.s1;
        s2[l] = r.s2;
        u1[l] = r.u1;
        pb.inc();
    }
    drop(spill_file);
    let _ = std::fs::remove_file(&spill_path);

    // Modes at the peaks of s1.
    let candidates = spectrum::find_peaks(&s1, lo, hi + 1, df, PEAK_FACTOR, 2);
    let mut picked: Vec<spectrum::Peak> = Vec::new();
    for c in candidates {
        if picked.len() >= p.max_modes {
            break;
        }
        if picked
            .iter()
            .any(|q| fdd::mac(&u1[q.line], &u1[c.line]) >= SAME_MODE_MAC)
        {
            continue;
        }
        picked.push(c);
    }
    picked.sort_by_key(|p| p.line);
    let u1_at = |l: usize| -> Option<&[Complex<f64>]> {
        if (lo..=hi).contains(&l) {
            Some(u1[l].as_slice())
        } else {
            None
        }
    };
    let mut modes: Vec<Mode> = picked
        .iter()
        .enumerate()
        .map(|(i, pk)| {
            let fit = fdd::efdd(&s1, Some(&s2), &u1_at, pk.line, seg, fps);
            // The frequency-domain fit, inside the band and half-way to the next modes.
            let left = if i > 0 {
                (picked[i - 1].line + pk.line).div_ceil(2)
            } else {
                lo
            };
            let right = picked
                .get(i + 1)
                .map(|q| (pk.line + q.line) / 2)
                .unwrap_or(hi);
            let sdof = fdd::sdof_fit(&s1, pk.line, fit.bell, (left, right), seg, fps);
            let damping_ratio = sdof.map(|f| f.damping_ratio).or(fit.damping_ratio);
            // The shape: the bell's singular vectors, phase-aligned to the peak's and weighted
            // by s1 (less noise than the peak line alone).
            let up = &u1[pk.line];
            let mut acc = vec![Complex::new(0.0, 0.0); up.len()];
            for l in fit.bell.0..=fit.bell.1 {
                if !(lo..=hi).contains(&l) || fdd::mac(up, &u1[l]) < fdd::BELL_MAC {
                    continue;
                }
                let c: Complex<f64> = up.iter().zip(&u1[l]).map(|(a, b)| a.conj() * b).sum();
                let rot = if c.norm() > 0.0 {
                    c.conj() / c.norm()
                } else {
                    Complex::new(1.0, 0.0)
                };
                for (a, b) in acc.iter_mut().zip(&u1[l]) {
                    *a += b * rot * s1[l];
                }
            }
            let shape = normalised_shape(&acc, np, &channel_map);
            Mode {
                mode: i + 1,
                frequency_hz: fit.frequency_hz,
                damping_ratio,
                damping_half_power: fit.damping_half_power,
                mac_max_other: 0.0,
                damping_log_decrement: fit.damping_ratio,
                damping_rel_sd_bound: damping_ratio
                    .map(|z| fdd::damping_spread_bound(z, fit.frequency_hz, frames as f64 / fps)),
                peak_hz: pk.line as f64 * df,
                s1: pk.value,
                shape,
            }
        })
        .collect();
    for i in 0..modes.len() {
        let mut best: f64 = 0.0;
        for j in 0..modes.len() {
            if i != j {
                best = best.max(fdd::mac(&u1[picked[i].line], &u1[picked[j].line]));
            }
        }
        modes[i].mac_max_other = best;
    }

    // Bands from the averaged spectrum.
    let nyq = fps / 2.0;
    let bands: Vec<Band> = spectrum::find_peaks(&average, lo, hi + 1, df, PEAK_FACTOR, 2)
        .into_iter()
        .take(p.max_modes)
        .map(|pk| Band {
            frequency_hz: pk.frequency_hz,
            low_hz: pk
                .low_hz
                .min(pk.frequency_hz - df)
                .max(df.min(pk.frequency_hz * 0.5)),
            high_hz: pk.high_hz.max(pk.frequency_hz + df).min(nyq * 0.999),
            density: pk.value,
        })
        .collect();
    // α per band from the Eq. 20 bound with ε = 0.5 (see `bound_alpha`).
    let commands = bands
        .iter()
        .map(|b| {
            let a = ((b.low_hz / df).ceil() as usize).max(lo);
            let z = ((b.high_hz / df).floor() as usize).min(hi);
            let alpha = bound_alpha(&psd, a, z, df, level);
            let reference = match p.reference_frame {
                0 => String::new(),
                r => format!(" --reference-frame {r}"),
            };
            format!(
                "phasemag magnify {input} -o magnified-{:.1}hz --alpha {alpha} --band {:.3},{:.3} --fps {fps}{reference}",
                b.frequency_hz, b.low_hz, b.high_hz
            )
        })
        .collect();
    let mut result = ModesResult {
        frames,
        fps,
        segment: seg,
        segments: k,
        resolution_hz: df,
        band_hz: (lo as f64 * df, hi as f64 * df),
        level,
        points: field.points().to_vec(),
        measured,
        channels: nch,
        channel_map,
        bands,
        modes,
        frequencies_hz: (0..lines).map(|l| l as f64 * df).collect(),
        average_density: average,
        s1,
        s2,
        densities: psd,
        output: output.to_path_buf(),
        commands,
        seconds: 0.0,
    };
    drop(field);
    if p.magnify_modes {
        magnify_modes(
            gpu,
            &fft,
            source,
            &dir,
            &result,
            p.reference_frame,
            observer,
        )?;
    }
    result.seconds = t0.elapsed().as_secs_f64();
    write::write_all(&dir, &result, &reference, p, input, observer)?;
    write::write_summary(&dir, &result)?;
    staging.commit()?;
    Ok(result)
}

/// α from the Eq. 20 bound with ε = 0.5 for motion in lines `a..=z`: λ' the measurement
/// level's wavelength (4 · 2^L px), δ' the largest channel's peak-to-peak in the band (2√2 × its
/// RMS), clamped to 1..=100.
fn bound_alpha(psd: &[Vec<f64>], a: usize, z: usize, df: f64, level: usize) -> f64 {
    let wavelength = 4.0 * (1u64 << level) as f64;
    let rms = psd
        .iter()
        .map(|ch| (ch[a..=z.max(a)].iter().sum::<f64>() * df).sqrt())
        .fold(0.0, f64::max);
    let p2p = 2.0 * std::f64::consts::SQRT_2 * rms;
    if p2p > 0.0 {
        (0.5 * wavelength / (2.0 * p2p)).floor().clamp(1.0, 100.0)
    } else {
        100.0
    }
}

/// One magnified clip per mode into `dir/magnified_mode_N/` (see [`ModesParams::magnify_modes`]).
fn magnify_modes(
    gpu: &Gpu,
    fft: &FftEngine,
    source: &mut dyn FrameSource,
    dir: &Path,
    r: &ModesResult,
    reference_frame: usize,
    observer: &dyn Observer,
) -> Result<()> {
    use crate::magnify::{MagnifyParams, Temporal};
    let df = r.resolution_hz;
    let nyq = r.fps / 2.0;
    let lines = r.frequencies_hz.len();
    for m in &r.modes {
        let zeta = m.damping_ratio.or(m.damping_half_power).unwrap_or(0.02);
        let half = df.max(2.0 * zeta * m.frequency_hz);
        let band = (
            (m.frequency_hz - half).max(0.25 * df),
            (m.frequency_hz + half).min(0.98 * nyq),
        );
        let a = ((band.0 / df).ceil() as usize).min(lines - 1);
        let z = ((band.1 / df).floor() as usize).min(lines - 1);
        let alpha = bound_alpha(&r.densities, a, z, df, r.level);
        let mut params = MagnifyParams::new(alpha, band, r.fps);
        params.temporal = Temporal::Butterworth { order: 2 };
        // The phase difference against the frame the field was measured against.
        params.reference = reference_frame;
        let job = crate::magnify::driver::MagnifyJob::new(params);
        let out = dir.join(format!("magnified_mode_{}", m.mode));
        let opts = crate::video::writer::SinkOptions {
            fps: Some(r.fps),
            ..Default::default()
        };
        let mut sink = crate::video::writer::create_sink(&out, &opts)?;
        observer.message(&format!(
            "magnifying mode {} ({:.3} Hz): α {alpha}, band {:.3}-{:.3} Hz",
            m.mode, m.frequency_hz, band.0, band.1
        ));
        crate::magnify::driver::magnify_frames(
            gpu,
            fft,
            &job,
            r.frames,
            |t| source.read_frame(t),
            |_, _, f| sink.write_frame(&f),
            observer,
        )?;
        sink.finish()?;
    }
    Ok(())
}

/// The channels `(point, component)` analysed: of `comps`, each component whose confidence
/// (Schur complement of the point's information matrix `info`, [`crate::field::confidence`])
/// is at least [`AXIS_INFORMATION`] of the point's stronger component.
pub fn channels_of(info: &[[f64; 3]], comps: &[usize]) -> Vec<(usize, usize)> {
    let mut out = Vec::with_capacity(info.len() * comps.len());
    for (q, m) in info.iter().enumerate() {
        let c = crate::field::confidence(*m);
        let big = c[0].max(c[1]);
        for &k in comps {
            if big > 0.0 && c[k] >= AXIS_INFORMATION * big {
                out.push((q, k));
            }
        }
    }
    out
}

/// Shape per point from a first singular vector over the channels `map`: unit largest
/// component magnitude, that component real and positive; components not analysed are 0.
fn normalised_shape(
    u: &[Complex<f64>],
    np: usize,
    map: &[(usize, usize)],
) -> Vec<[Complex<f64>; 2]> {
    let mut out = vec![[Complex::new(0.0, 0.0); 2]; np];
    for (&(q, c), v) in map.iter().zip(u) {
        out[q][c] = *v;
    }
    let big = out
        .iter()
        .flat_map(|o| o.iter())
        .max_by(|a, b| a.norm().total_cmp(&b.norm()))
        .copied()
        .unwrap_or(Complex::new(1.0, 0.0));
    if big.norm() > 0.0 {
        let r = big.conj() / (big.norm() * big.norm());
        for o in out.iter_mut() {
            o[0] *= r;
            o[1] *= r;
        }
    }
    out
}
