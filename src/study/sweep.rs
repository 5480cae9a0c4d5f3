//! The α sweep: magnify once per frame for every α, enhance, track, and measure how magnified
//! motion relates to true motion (the study behind the paper's Tables 2-3 and Figs. 11-19).
//!
//! Work is done once: each frame is decomposed and band-passed once; for each α only the
//! amplification and the collapse run again. Every magnified frame is enhanced by each
//! denoise method and tracked by each tracker as it is produced, so memory is bounded by the
//! trackers' reference state, not by the clip length.
//!
//! The fidelity study repeats this for further pyramids ([`SweepParams::variants`]: bank, depth,
//! padding) and reports, per variant, ψ, R², the self-calibrated ψ (δ' from phase-based tracking
//! of the unmagnified recording instead of the truth), measured/expected at every α and the
//! Gabor model (Eq. 7) of each level ([`VariantResult`]).

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::denoise::{Denoise, Denoiser};
use crate::error::{Error, Result};
use crate::fft::FftEngine;
use crate::frame::Frame;
use crate::gpu::{Gpu, GpuBuffer};
use crate::lagrangian::LagrangianMagnifier;
use crate::magnify::{Magnification, Magnifier, MagnifyParams};
use crate::metrics;
use crate::observe::{Observer, Progress};
use crate::pyramid::{Pyramid, PyramidSpec};
use crate::track::klt::KltOptions;
use crate::track::phase::{PhaseMeter, PhaseTracker};
use crate::track::{Roi, Tracker};
use crate::video::FrameSource;

pub use crate::track::TrackerKind;

/// Where the true motion comes from.
#[derive(Clone, Debug)]
pub enum Truth {
    /// A known history (px per frame): the synthetic's truth or a resampled reference sensor.
    Known {
        /// Per-frame displacement along the motion axis, px.
        history: Vec<f64>,
        /// What it is (for the report).
        source: String,
    },
    /// None: δ' comes from phase-based tracking of the unmagnified recording.
    SelfCalibrated,
}

/// Everything that defines a sweep.
#[derive(Clone, Debug)]
pub struct SweepParams {
    /// Magnification factors α.
    pub alphas: Vec<f64>,
    /// Magnification settings (its `alphas` are replaced by [`SweepParams::alphas`]).
    pub magnify: MagnifyParams,
    /// Enhancements applied to every magnified frame (each one separately).
    pub denoise: Vec<Denoise>,
    /// Trackers.
    pub trackers: Vec<TrackerKind>,
    /// Region of interest, px (default: the whole frame).
    pub roi: Option<Roi>,
    /// Motion axis: `true` for x, `false` for y; `None` picks the axis with more motion.
    pub axis_x: Option<bool>,
    /// Restriction factor ε of Eq. 20.
    pub epsilon: f64,
    /// Spatial wavelength λ' of Eq. 19, px (default: the ROI width, as the paper).
    pub wavelength: Option<f64>,
    /// The true motion.
    pub truth: Truth,
    /// Calibration, mm per px.
    pub mm_per_px: Option<f64>,
    /// Further pyramids (bank, depth, padding) for the fidelity study: each is swept like
    /// `magnify.pyramid` (same α, enhancements and trackers) and reported in `fidelity.csv`.
    pub variants: Vec<PyramidSpec>,
    /// The engine's overrides: the FFT's configuration for every transform of the study
    /// (magnifiers, the Lagrangian field, the phase tracker); dataflow, padding, coefficient
    /// cache, filters and band crops for the Eulerian magnifier.
    pub engine: crate::magnify::EngineConfig,
}

/// Name of a pyramid variant in tables: `bank depth[ pad]`.
pub fn variant_label(s: &PyramidSpec) -> String {
    let mut l = format!("{} {}", s.kind.name(), s.depth);
    if s.pad.mode != crate::pyramid::PadMode::None {
        l.push_str(&format!(" pad-{}", s.pad.mode.name()));
        if let Some(m) = s.pad.margin_px {
            l.push_str(&format!("-{m}"));
        }
    }
    l
}

/// The fidelity of one pyramid variant: its fits, measured/expected per α, and the Gabor model
/// of its levels.
#[derive(Clone, Debug, Serialize)]
pub struct VariantResult {
    /// [`variant_label`].
    pub label: String,
    /// The pyramid.
    pub pyramid: PyramidSpec,
    /// Octaves actually built.
    pub octaves: usize,
    /// Band levels.
    pub levels: usize,
    /// Grid the pyramid worked on (rows, columns), px (larger than the frame when padded).
    pub grid: (usize, usize),
    /// Levels (from the finest) whose bands the Eulerian magnifier held on one-sided crops
    /// (0: every crop symmetric about DC, and always for Lagrangian magnification).
    pub one_sided_levels: usize,
    /// ψ and R² per (denoise, tracker).
    pub fits: Vec<FitRow>,
    /// Per-α rows.
    pub rows: Vec<SweepRow>,
    /// Eq. 7 per level at the magnified half amplitudes `(1+α)·δ'/2` of the swept α.
    pub gabor: Vec<crate::metrics::gabor::LevelGabor>,
    /// Trackers that failed.
    pub failures: Vec<String>,
    /// Wall time, s.
    pub seconds: f64,
}

/// One row of `sweep.csv`.
#[derive(Clone, Debug, Serialize)]
pub struct SweepRow {
    /// Magnification method (eulerian, lagrangian).
    pub magnification: String,
    /// α.
    pub alpha: f64,
    /// Denoise method.
    pub denoise: String,
    /// Tracker.
    pub tracker: String,
    /// Measured peak-to-peak along the motion axis, px.
    pub p2p_px: f64,
    /// Expected magnified peak-to-peak: of δ(t) + α·δ_band(t), i.e. `δ'(1+α)` (Eq. 21) when all
    /// motion is in band, px.
    pub expected_px: f64,
    /// Eq. 22 against that expectation, percent.
    pub error_pct: f64,
    /// TRAC (Eq. 23) against `(1+α)·δ(t)`.
    pub trac: f64,
}

/// What a tracker's ψ says about the magnified video: `"independent"` for trackers that measure
/// the picture (centroid, KLT), `"consistency check"` for the phase-based tracker, which
/// decomposes the magnified video with the same kind of pyramid and reads back the phase shift
/// the magnifier applied (ψ ≈ 1 says the magnifier did what it was told, not that the picture
/// moved by (1+α)·δ). Fidelity is judged by independent trackers only.
pub fn tracker_role(tracker: &str) -> &'static str {
    if tracker == "phase" {
        "consistency check"
    } else {
        "independent"
    }
}

/// One row of `fits.csv` (Tables 2-3).
#[derive(Clone, Debug, Serialize)]
pub struct FitRow {
    /// Magnification method (eulerian, lagrangian).
    pub magnification: String,
    /// Denoise method.
    pub denoise: String,
    /// Tracker.
    pub tracker: String,
    /// Scaling factor ψ = δ'_band/slope (δ'/slope when all motion is in band).
    pub psi: f64,
    /// Self-calibrated ψ: the same with δ'_band from phase-based tracking of the unmagnified
    /// recording instead of the truth (what a user without a reference sensor gets).
    pub psi_self: f64,
    /// R² of the line.
    pub r2: f64,
    /// Slope of p2p against α, px.
    pub slope: f64,
    /// Intercept, px.
    pub intercept: f64,
    /// [`tracker_role`] of the tracker.
    pub role: &'static str,
}

/// What the sweep measured, plus what the report needs to draw.
#[derive(Clone, Debug, Serialize)]
pub struct SweepResult {
    /// Magnification method (eulerian, lagrangian).
    pub magnification: String,
    /// Frames, width, height, fps.
    pub frames: usize,
    /// Frame width, px.
    pub width: usize,
    /// Frame height, px.
    pub height: usize,
    /// Frame rate, frames/s.
    pub fps: f64,
    /// Temporal pass band, Hz.
    pub band_hz: (f64, f64),
    /// ROI used, px.
    pub roi: Roi,
    /// Motion axis, "x" or "y".
    pub axis: String,
    /// δ', px.
    pub delta_p2p_px: f64,
    /// Where δ' came from.
    pub delta_source: String,
    /// Peak-to-peak of the part of the true motion inside the temporal band (the part that is
    /// magnified), px; equals δ' when all motion is in band. ψ is δ'_band / slope, and the
    /// expected magnified motion is the peak-to-peak of δ(t) + α·δ_band(t) (Eq. 21 when
    /// δ_band = δ).
    pub delta_inband_px: f64,
    /// δ' from phase-based tracking of the unmagnified recording, px (always measured).
    pub delta_phase_px: f64,
    /// Its in-band part, px (the self-calibrated ψ divides by it).
    pub delta_phase_inband_px: f64,
    /// λ', px.
    pub wavelength_px: f64,
    /// ε.
    pub epsilon: f64,
    /// Eq. 19 bound.
    pub alpha_bound: f64,
    /// Eq. 20 α_max.
    pub alpha_max: f64,
    /// The α values in sweep order (slices and frames are indexed by it).
    pub alphas: Vec<f64>,
    /// Rows of sweep.csv.
    pub rows: Vec<SweepRow>,
    /// Rows of fits.csv.
    pub fits: Vec<FitRow>,
    /// The fidelity study: the main pyramid first, then each of [`SweepParams::variants`].
    pub fidelity: Vec<VariantResult>,
    /// Trackers that failed, with why.
    pub failures: Vec<String>,
    /// Lagrangian: the displacement field's motion spread over the nodes inside the ROI
    /// (where its windows hold more than one motion, the field and so the magnified motion
    /// are least to be trusted); `None` for Eulerian.
    pub field_spread: Option<crate::lagrangian::SpreadSummary>,
    /// True history δ(t), px.
    #[serde(skip)]
    pub truth: Vec<f64>,
    /// Tracked histories per (alpha index, denoise, tracker), px along the axis.
    #[serde(skip)]
    pub histories: Vec<(usize, String, String, Vec<f64>)>,
    /// One row (through the ROI centre) of every raw magnified frame, per α: `[α][t][x]`.
    #[serde(skip)]
    pub slices: Vec<Vec<Vec<f32>>>,
    /// The raw magnified frame at the largest true displacement, per α.
    #[serde(skip)]
    pub peak_frames: Vec<Vec<f32>>,
    /// Wall time per part, s.
    pub seconds: Timings,
}

/// Wall time of each part of the sweep, s.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timings {
    /// Pyramid, band-pass, amplification and collapse for every α.
    pub magnify: f64,
    /// Enhancement of every magnified frame.
    pub denoise: f64,
    /// Tracking.
    pub track: f64,
    /// Everything.
    pub total: f64,
}

/// The study's tracker options: magnified edges carry ringing that changes frame to frame, so
/// KLT accepts a looser forward-backward error (1 px) than its default; a feature that drifts
/// further is still dropped.
fn study_tracker_options(roi: Roi) -> crate::track::TrackerOptions {
    crate::track::TrackerOptions {
        roi: Some(roi),
        klt: KltOptions {
            fb_threshold_px: Some(1.0),
            ..KltOptions::default()
        },
        ..Default::default()
    }
}

/// Run the sweep over `source` (every frame, twice for the ideal filter).
pub fn run_sweep(
    gpu: &Gpu,
    source: &mut dyn FrameSource,
    p: &SweepParams,
    observer: &dyn Observer,
) -> Result<SweepResult> {
    let t_all = Instant::now();
    let info = source.info().clone();
    let (w, h, frames) = (info.width, info.height, info.frames);
    if frames < 3 {
        return Err(Error::param("input", "a sweep needs at least 3 frames"));
    }
    if p.alphas.len() < 2 {
        return Err(Error::param(
            "alphas",
            "a sweep needs at least two values of α",
        ));
    }
    if p.trackers.is_empty() || p.denoise.is_empty() {
        return Err(Error::param(
            "trackers",
            "give at least one tracker and one denoise method",
        ));
    }
    for d in &p.denoise {
        d.validate()?;
    }
    let roi = p.roi.unwrap_or(Roi::full(w, h));
    roi.validate(w, h)?;
    let mut mp = p.magnify.clone();
    mp.alphas = p.alphas.clone();
    mp.validate()?;
    let fft = FftEngine::with_config(p.engine.fft_config(gpu.class()));
    let meter = Arc::new(PhaseMeter::new(
        gpu,
        &fft,
        h,
        w,
        &PyramidSpec::new(Pyramid::Octave),
    )?);

    // Phase-based δ' of the unmagnified recording (self-calibration, always reported).
    let first = source.read_frame(0)?;
    let mut raw_phase = PhaseTracker::with_meter(gpu, meter.clone(), &first, Some(roi))?;
    let (mut rx, mut ry) = (Vec::new(), Vec::new());
    let pb = Progress::new(observer, "δ' (phase)", frames as u64);
    for t in 0..frames {
        if observer.cancelled() {
            return Err(crate::Error::Cancelled);
        }
        let d = raw_phase.track(&source.read_frame(t)?)?;
        rx.push(d.dx);
        ry.push(d.dy);
        pb.inc();
    }
    drop(raw_phase);
    let p2p = |v: &[f64]| metrics::peak_to_peak(v).unwrap_or(0.0);
    let (truth, source_text) = match &p.truth {
        Truth::Known { history, source } => {
            if history.len() != frames {
                return Err(Error::param(
                    "truth",
                    format!("{} truth samples for {frames} frames", history.len()),
                ));
            }
            (history.clone(), source.clone())
        }
        Truth::SelfCalibrated => {
            let x = p.axis_x.unwrap_or(p2p(&rx) >= p2p(&ry));
            (
                if x { rx.clone() } else { ry.clone() },
                "phase-based tracking of the unmagnified recording (no truth or reference \
                 given: self-calibrated)"
                    .to_string(),
            )
        }
    };
    let axis_x = p.axis_x.unwrap_or(p2p(&rx) >= p2p(&ry));
    let delta = p2p(&truth);
    let delta_phase = if axis_x { p2p(&rx) } else { p2p(&ry) };
    // The magnified part of the motion: the truth band-passed exactly as the ideal filter does.
    let truth_band = crate::temporal::ideal_bandpass(&truth, mp.fps, mp.band.0, mp.band.1)?;
    let delta_band = p2p(&truth_band);
    let wavelength = p.wavelength.unwrap_or(roi.w as f64);
    let bound = metrics::magnification_bound(wavelength, delta.max(1e-12), p.epsilon)?;

    let truth_phase = if axis_x { &rx } else { &ry };
    let phase_band = crate::temporal::ideal_bandpass(truth_phase, mp.fps, mp.band.0, mp.band.1)?;
    let delta_phase_band = p2p(&phase_band);
    let ctx = Ctx {
        p,
        roi,
        axis_x,
        truth: &truth,
        truth_band: &truth_band,
        delta_band,
        delta_phase_band,
        delta,
    };
    let mut timings = Timings::default();
    let main = run_variant(
        gpu,
        &fft,
        &meter,
        source,
        &ctx,
        &mp,
        true,
        &mut timings,
        observer,
    )?;
    let mut fidelity = vec![main.result.clone()];
    // The pyramid variants are the Eulerian method's; the Lagrangian field has its own pyramid.
    let variants: &[PyramidSpec] = match mp.magnification {
        Magnification::Eulerian => &p.variants,
        Magnification::Lagrangian(_) => &[],
    };
    for (vi, spec) in variants.iter().enumerate() {
        let mut vp = mp.clone();
        vp.pyramid = *spec;
        observer.message(&format!(
            "fidelity variant {}/{}: {}",
            vi + 1,
            variants.len(),
            variant_label(spec)
        ));
        let v = run_variant(
            gpu,
            &fft,
            &meter,
            source,
            &ctx,
            &vp,
            false,
            &mut timings,
            observer,
        )?;
        fidelity.push(v.result);
    }
    timings.total = t_all.elapsed().as_secs_f64();
    Ok(SweepResult {
        magnification: mp.magnification.name().to_string(),
        frames,
        width: w,
        height: h,
        fps: mp.fps,
        band_hz: mp.band,
        roi,
        axis: if axis_x { "x" } else { "y" }.to_string(),
        delta_p2p_px: delta,
        delta_source: source_text,
        delta_inband_px: delta_band,
        delta_phase_px: delta_phase,
        delta_phase_inband_px: delta_phase_band,
        wavelength_px: wavelength,
        epsilon: p.epsilon,
        alpha_bound: bound.alpha_bound,
        alpha_max: bound.alpha_max,
        alphas: p.alphas.clone(),
        rows: main.result.rows,
        fits: main.result.fits,
        fidelity,
        failures: main.result.failures,
        field_spread: main.field_spread,
        truth,
        histories: main.histories,
        slices: main.slices,
        peak_frames: main.peak_frames,
        seconds: timings,
    })
}

/// The magnifier of one variant: Eulerian or Lagrangian, driven alike.
enum Engine<'g> {
    Eulerian(Box<Magnifier>),
    Lagrangian(Box<LagrangianMagnifier<'g>>),
}

impl Engine<'_> {
    fn needs_analysis(&self) -> bool {
        match self {
            Engine::Eulerian(m) => m.needs_analysis(),
            Engine::Lagrangian(m) => m.needs_analysis(),
        }
    }

    fn analyse(&mut self, gpu: &Gpu, t: usize, luma: Vec<f32>) -> Result<()> {
        match self {
            Engine::Eulerian(m) => m.analyse(gpu, t, &luma),
            Engine::Lagrangian(m) => {
                let (w, h) = (m.plan().width, m.plan().height);
                m.analyse(t, &Frame::grey(w, h, luma))
            }
        }
    }

    fn push(&mut self, gpu: &Gpu, t: usize, luma: Vec<f32>) -> Result<Vec<Vec<f32>>> {
        match self {
            Engine::Eulerian(m) => m.push(gpu, t, &luma),
            Engine::Lagrangian(m) => {
                let (w, h) = (m.plan().width, m.plan().height);
                Ok(m.push(t, &Frame::grey(w, h, luma))?
                    .into_iter()
                    .map(|f| f.data)
                    .collect())
            }
        }
    }
}

/// What every variant of one sweep shares.
struct Ctx<'a> {
    p: &'a SweepParams,
    roi: Roi,
    axis_x: bool,
    truth: &'a [f64],
    truth_band: &'a [f64],
    delta_band: f64,
    delta_phase_band: f64,
    delta: f64,
}

struct VariantOut {
    result: VariantResult,
    histories: Vec<(usize, String, String, Vec<f64>)>,
    slices: Vec<Vec<Vec<f32>>>,
    peak_frames: Vec<Vec<f32>>,
    field_spread: Option<crate::lagrangian::SpreadSummary>,
}

/// Magnify for every α with `mp`, enhance, track, and fit. `visuals` keeps the slices and peak
/// frames the report draws (main pyramid only).
#[allow(clippy::too_many_arguments)]
fn run_variant(
    gpu: &Gpu,
    fft: &FftEngine,
    meter: &Arc<PhaseMeter>,
    source: &mut dyn FrameSource,
    ctx: &Ctx,
    mp: &MagnifyParams,
    visuals: bool,
    timings: &mut Timings,
    observer: &dyn Observer,
) -> Result<VariantOut> {
    let t_start = Instant::now();
    let p = ctx.p;
    let info = source.info().clone();
    let (w, h, frames) = (info.width, info.height, info.frames);
    let (roi, axis_x, truth) = (ctx.roi, ctx.axis_x, ctx.truth);
    let p2p = |v: &[f64]| metrics::peak_to_peak(v).unwrap_or(0.0);
    // Magnifier for all α at once; denoisers; one tracker per (α, denoise, tracker).
    let reference = Frame::grey(w, h, source.read_frame(mp.reference)?.luma());
    let mut one_sided_levels = 0;
    let mut mag = match mp.magnification {
        Magnification::Eulerian => {
            let plan = Magnifier::plan(gpu, fft, h, w, mp, frames, &p.engine)?;
            one_sided_levels = plan.one_sided_levels;
            let mut m = Magnifier::from_plan(gpu, fft, plan, None, true)?;
            m.set_reference(gpu, &reference.data)?;
            Engine::Eulerian(Box::new(m))
        }
        Magnification::Lagrangian(_) => Engine::Lagrangian(Box::new(LagrangianMagnifier::new(
            gpu, fft, &reference, mp, frames,
        )?)),
    };
    let (bank, plan) = crate::pyramid::FilterBank::for_frame(h, w, &mp.pyramid)?;
    let half_amps: Vec<f64> = p
        .alphas
        .iter()
        .map(|a| 0.5 * (1.0 + a) * ctx.delta)
        .collect();
    let gabor = metrics::gabor::level_gabor(&bank, &half_amps);
    let t0 = Instant::now();
    if mag.needs_analysis() {
        let pb = Progress::new(observer, "analysing", frames as u64);
        for t in 0..frames {
            if observer.cancelled() {
                return Err(crate::Error::Cancelled);
            }
            mag.analyse(gpu, t, source.read_frame(t)?.luma())?;
            pb.inc();
        }
    }
    timings.magnify += t0.elapsed().as_secs_f64();
    let n = w * h;
    let denoisers: Vec<Option<(Denoiser, GpuBuffer, GpuBuffer)>> = p
        .denoise
        .iter()
        .map(|d| -> Result<_> {
            Ok(match d {
                Denoise::None => None,
                m => Some((
                    Denoiser::new(gpu, h, w, m)?,
                    gpu.buffer("sweep denoise in", (n * 4) as u64)?,
                    gpu.buffer("sweep denoise out", (n * 4) as u64)?,
                )),
            })
        })
        .collect::<Result<_>>()?;
    let bound_denoisers = denoisers
        .iter()
        .map(|d| match d {
            Some((dn, i, o)) => dn.bind(gpu, i, o).map(|b| Some((b, i, o))),
            None => Ok(None),
        })
        .collect::<Result<Vec<_>>>()?;
    let na = p.alphas.len();
    let nd = p.denoise.len();
    let nt = p.trackers.len();
    let mut trackers: Vec<Option<Box<dyn Tracker>>> = (0..na * nd * nt).map(|_| None).collect();
    let mut failed: Vec<Option<String>> = vec![None; na * nd * nt];
    let mut hist: Vec<Vec<f64>> = vec![Vec::with_capacity(frames); na * nd * nt];
    let slice_row = (roi.y + roi.h / 2).min(h - 1);
    let mut slices = vec![Vec::with_capacity(if visuals { frames } else { 0 }); na];
    let t_peak = truth
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.partial_cmp(b.1).unwrap_or(std::cmp::Ordering::Equal))
        .map(|(i, _)| i)
        .unwrap_or(0);
    let mut peak_frames = vec![Vec::new(); na];
    let pb = Progress::new(observer, "sweeping", frames as u64);
    for t in 0..frames {
        if observer.cancelled() {
            return Err(crate::Error::Cancelled);
        }
        let f = source.read_frame(t)?;
        let t1 = Instant::now();
        let outs = mag.push(gpu, t, f.luma())?;
        timings.magnify += t1.elapsed().as_secs_f64();
        for (a, out) in outs.into_iter().enumerate() {
            if visuals {
                slices[a].push(out[slice_row * w..(slice_row + 1) * w].to_vec());
            }
            if visuals && t == t_peak {
                peak_frames[a] = out.clone();
            }
            let raw = Frame::grey(w, h, out);
            for (di, bd) in bound_denoisers.iter().enumerate() {
                // Enhancement and tracking of every α take most of a frame's time.
                if observer.cancelled() {
                    return Err(crate::Error::Cancelled);
                }
                let t2 = Instant::now();
                let frame = match bd {
                    None => raw.clone(),
                    Some((b, i, o)) => {
                        gpu.write(i, 0, &raw.data);
                        b.run(gpu)?;
                        Frame::grey(w, h, gpu.read(o, 0, n)?)
                    }
                };
                timings.denoise += t2.elapsed().as_secs_f64();
                let t3 = Instant::now();
                for (ti, &kind) in p.trackers.iter().enumerate() {
                    let k = (a * nd + di) * nt + ti;
                    if failed[k].is_some() {
                        continue;
                    }
                    if trackers[k].is_none() {
                        match crate::track::make_tracker(
                            kind,
                            &frame,
                            &study_tracker_options(roi),
                            Some((gpu, meter)),
                        ) {
                            Ok(tr) => trackers[k] = Some(tr),
                            Err(e) => {
                                failed[k] = Some(format!(
                                    "α={} {} {}: {e}",
                                    p.alphas[a],
                                    p.denoise[di].name(),
                                    kind.name()
                                ));
                                continue;
                            }
                        }
                    }
                    let tr = trackers[k].as_mut().expect("tracker");
                    match tr.track(&frame) {
                        Ok(d) => hist[k].push(if axis_x { d.dx } else { d.dy }),
                        Err(e) => {
                            failed[k] = Some(format!(
                                "α={} {} {} frame {t}: {e}",
                                p.alphas[a],
                                p.denoise[di].name(),
                                kind.name()
                            ));
                            trackers[k] = None;
                        }
                    }
                }
                timings.track += t3.elapsed().as_secs_f64();
            }
        }
        pb.inc();
    }
    drop(trackers);

    // Metrics.
    let mut rows = Vec::new();
    let mut histories = Vec::new();
    let mut fits = Vec::new();
    for (di, d) in p.denoise.iter().enumerate() {
        for (ti, kind) in p.trackers.iter().enumerate() {
            let mut ps = Vec::new();
            let mut als = Vec::new();
            for (a, &alpha) in p.alphas.iter().enumerate() {
                let k = (a * nd + di) * nt + ti;
                if failed[k].is_some() || hist[k].len() != frames {
                    continue;
                }
                let m = &hist[k];
                let expected: Vec<f64> = truth
                    .iter()
                    .zip(ctx.truth_band)
                    .map(|(v, b)| v + alpha * b)
                    .collect();
                let pp = p2p(m);
                let exp_p2p = p2p(&expected);
                rows.push(SweepRow {
                    magnification: mp.magnification.name().to_string(),
                    alpha,
                    denoise: d.name().to_string(),
                    tracker: kind.name().to_string(),
                    p2p_px: pp,
                    expected_px: exp_p2p,
                    error_pct: 100.0 * (pp - exp_p2p).abs() / exp_p2p.max(1e-12),
                    trac: metrics::trac(&expected, m).unwrap_or(f64::NAN),
                });
                histories.push((a, d.name().to_string(), kind.name().to_string(), m.clone()));
                ps.push(pp);
                als.push(alpha);
            }
            if als.len() >= 2 {
                if let Ok(f) = metrics::scaling_factor(ctx.delta_band.max(1e-12), &als, &ps) {
                    fits.push(FitRow {
                        magnification: mp.magnification.name().to_string(),
                        denoise: d.name().to_string(),
                        tracker: kind.name().to_string(),
                        psi: f.psi,
                        psi_self: ctx.delta_phase_band / f.line.slope,
                        r2: f.line.r2,
                        slope: f.line.slope,
                        intercept: f.line.intercept,
                        role: tracker_role(kind.name()),
                    });
                }
            }
        }
    }
    Ok(VariantOut {
        result: VariantResult {
            label: variant_label(&mp.pyramid),
            pyramid: mp.pyramid,
            octaves: bank.octaves,
            levels: bank.levels,
            grid: (plan.padded_height, plan.padded_width),
            one_sided_levels,
            fits,
            rows,
            gabor,
            failures: failed.into_iter().flatten().collect(),
            seconds: t_start.elapsed().as_secs_f64(),
        },
        histories,
        slices,
        peak_frames,
        field_spread: match &mag {
            Engine::Lagrangian(m) => m.spread_summary(Some(roi)),
            Engine::Eulerian(_) => None,
        },
    })
}
