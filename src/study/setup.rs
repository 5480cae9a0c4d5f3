//! Setting up and running a whole study in one call: the input (a recording, or the built-in
//! Table 1 synthetic with its ROI), the truth (the synthetic's, a truth CSV, or a reference
//! sensor resampled to the frame times), the pyramids of the fidelity study, then the sweep and
//! its report ([`run_study`]).

use std::path::{Path, PathBuf};

use super::sweep::{run_sweep, SweepParams, SweepResult, Truth};
use crate::denoise::Denoise;
use crate::error::{Error, Result};
use crate::gpu::Gpu;
use crate::magnify::{Magnification, MagnifyParams};
use crate::metrics;
use crate::observe::Observer;
use crate::pyramid::{Depth, Pyramid, PyramidSpec};
use crate::track::{Roi, TrackerKind};
use crate::video::synth::{self, SynthParams};
use crate::video::{self, FrameSource, Limits};

/// What the study magnifies.
#[derive(Clone, Debug, PartialEq)]
pub enum StudyInput {
    /// The Table 1 synthetic rendered in memory, its geometry scaled by `scale` (1 = 1000×500,
    /// 220 px square, 5.8 px peak-to-peak), `frames` frames.
    Builtin {
        /// Geometry scale, (0.05, 4].
        scale: f64,
        /// Frames (Table 1: 125; 25 is one period of the 5 Hz motion).
        frames: usize,
    },
    /// A recording.
    Recording(PathBuf),
}

/// Where the true motion comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum TruthSpec {
    /// The built-in synthetic's exact truth; for a recording, self-calibrated (phase-based
    /// tracking of the unmagnified recording).
    Auto,
    /// A truth CSV (frame,time_s,dx_px,dy_px): the axis with the larger motion.
    File(PathBuf),
    /// A reference sensor CSV (time_s and displacement_px, or displacement_mm with a
    /// calibration), resampled linearly to the frame times.
    Reference(PathBuf),
}

impl TruthSpec {
    /// From a truth CSV, a reference sensor CSV, or neither (not both).
    pub fn from_files(truth: Option<&Path>, reference: Option<&Path>) -> Result<TruthSpec> {
        match (truth, reference) {
            (Some(_), Some(_)) => Err(Error::param(
                "truth",
                "give --truth or --reference, not both",
            )),
            (Some(t), None) => Ok(TruthSpec::File(t.to_path_buf())),
            (None, Some(r)) => Ok(TruthSpec::Reference(r.to_path_buf())),
            (None, None) => Ok(TruthSpec::Auto),
        }
    }
}

/// Everything a study needs.
#[derive(Clone, Debug)]
pub struct StudyConfig {
    /// The input.
    pub input: StudyInput,
    /// Limits on what a recording may claim.
    pub limits: Limits,
    /// Magnification factors α.
    pub alphas: Vec<f64>,
    /// The magnification (its α, and for a recording its frame rate, are set by the study).
    pub magnify: MagnifyParams,
    /// Frame rate, frames/s (`None`: the input's own).
    pub fps: Option<f64>,
    /// Filter banks of the fidelity study (the first is the main one; empty: `magnify`'s).
    pub banks: Vec<Pyramid>,
    /// Depths of the fidelity study (every bank at every depth; empty: `magnify`'s).
    pub depths: Vec<Depth>,
    /// Magnification methods to compare (empty: `magnify`'s own). With more than one, each
    /// method's report is written into a folder named after it and the top level compares
    /// them ([`super::report::write_comparison`]).
    pub magnifications: Vec<Magnification>,
    /// Enhancements, each applied separately.
    pub denoise: Vec<Denoise>,
    /// Trackers.
    pub trackers: Vec<TrackerKind>,
    /// Region of interest, px (built-in synthetic: around the square's path).
    pub roi: Option<Roi>,
    /// Motion axis: `Some(true)` x, `Some(false)` y, `None` the axis with the larger motion.
    pub axis_x: Option<bool>,
    /// Restriction factor ε of Eq. 20.
    pub epsilon: f64,
    /// Spatial wavelength λ' of Eq. 19, px (default: the ROI width; built-in: the square's
    /// side).
    pub wavelength: Option<f64>,
    /// The truth.
    pub truth: TruthSpec,
    /// Calibration, mm per px.
    pub mm_per_px: Option<f64>,
    /// The engine's overrides: the FFT's configuration for every transform of the study
    /// (magnifiers, the Lagrangian field, the phase tracker); dataflow, padding, coefficient
    /// cache, filters and band crops for the Eulerian magnifier.
    pub engine: crate::magnify::EngineConfig,
}

/// Parse α values: `"A:B:STEP"` (inclusive range) or a list `"0,2,4"`.
pub fn parse_alphas(s: &str) -> Result<Vec<f64>> {
    let bad = || Error::param("alphas", format!("expected A:B:STEP or a list, got {s:?}"));
    if s.contains(':') {
        let v: Vec<f64> = s
            .split(':')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| bad())?;
        if v.len() != 3 || v[2].is_nan() || v[2] <= 0.0 || v[1] < v[0] {
            return Err(bad());
        }
        let n = ((v[1] - v[0]) / v[2] + 1e-9).floor() as usize;
        Ok((0..=n).map(|i| v[0] + i as f64 * v[2]).collect())
    } else {
        s.split(',')
            .map(|x| x.trim().parse::<f64>().map_err(|_| bad()))
            .collect()
    }
}

/// The built-in synthetic of a study: its parameters, the ROI around the square's path (wide
/// enough for the largest α's magnified motion), and λ' (the square's side).
pub fn builtin_synthetic(
    scale: f64,
    frames: usize,
    alphas: &[f64],
) -> Result<(SynthParams, Roi, f64)> {
    if !(scale.is_finite() && scale > 0.05 && scale <= 4.0) {
        return Err(Error::param(
            "scale",
            format!("must be in (0.05, 4], got {scale}"),
        ));
    }
    let p = SynthParams {
        width: (1000.0 * scale).round() as usize,
        height: (500.0 * scale).round() as usize,
        box_size: (220.0 * scale).round(),
        p2p: 5.8 * scale,
        frames,
        ..SynthParams::default()
    };
    p.validate()?;
    let amax = alphas.iter().cloned().fold(0.0, f64::max);
    let margin = (0.5 * p.p2p * (1.0 + amax) + 0.1 * p.box_size).ceil() as usize;
    let bs = p.box_size as usize;
    let x0 = (p.width / 2).saturating_sub(bs / 2 + margin);
    let y0 = (p.height / 2).saturating_sub(bs / 2 + bs / 10);
    let roi = Roi::new(
        x0,
        y0,
        (bs + 2 * margin).min(p.width - x0),
        (bs + bs / 5).min(p.height - y0),
    );
    let wl = p.box_size;
    Ok((p, roi, wl))
}

/// The truth along the larger-motion axis from a truth CSV (frame,time_s,dx_px,dy_px).
pub fn truth_from_file(path: &Path) -> Result<Truth> {
    let tab = crate::util::Table::read(path)?;
    let dx = tab
        .column("dx_px")
        .ok_or_else(|| Error::input(path, "no dx_px column"))?;
    let dy = tab
        .column("dy_px")
        .ok_or_else(|| Error::input(path, "no dy_px column"))?;
    let p2p = |v: &[f64]| metrics::peak_to_peak(v).unwrap_or(0.0);
    Ok(Truth::Known {
        history: if p2p(&dx) >= p2p(&dy) { dx } else { dy },
        source: format!("truth file {}", path.display()),
    })
}

/// A reference sensor's history (time_s with displacement_px, or displacement_mm and
/// `mm_per_px`) resampled linearly to the times of `frames` frames at `fps`; it must cover
/// every frame's time.
pub fn truth_from_reference(
    path: &Path,
    mm_per_px: Option<f64>,
    frames: usize,
    fps: f64,
) -> Result<Truth> {
    let tab = crate::util::Table::read(path)?;
    let rt = tab
        .column("time_s")
        .ok_or_else(|| Error::input(path, "no time_s column"))?;
    let rv = match (tab.column("displacement_px"), tab.column("displacement_mm")) {
        (Some(v), _) => v,
        (None, Some(v)) => {
            let c = mm_per_px.ok_or_else(|| {
                Error::param("mm-per-px", "the reference is in mm: give --mm-per-px")
            })?;
            v.iter().map(|x| x / c).collect()
        }
        _ => {
            return Err(Error::input(
                path,
                "expected displacement_px or displacement_mm",
            ))
        }
    };
    let times = metrics::frame_times(frames, fps);
    let res = metrics::resample_linear(&rt, &rv, &times)?;
    if res.start != 0 || res.values.len() != frames {
        return Err(Error::input(
            path,
            "the reference does not cover every frame's time; trim the recording (convert --frames) to the reference's span",
        ));
    }
    Ok(Truth::Known {
        history: res.values,
        source: format!("reference sensor {}", path.display()),
    })
}

/// What [`run_study`] produced.
#[derive(Debug)]
pub struct StudyOutcome {
    /// The measurements (of the first method).
    pub result: SweepResult,
    /// Every method's measurements, in the order asked.
    pub methods: Vec<SweepResult>,
    /// Files written into the report directory.
    pub files: Vec<String>,
    /// The report's Markdown page.
    pub report: PathBuf,
    /// Notes the report carries.
    pub notes: Vec<String>,
}

/// Run the study `c` on `gpu` and write its report into `output` (tables, plots, report.md).
pub fn run_study(
    gpu: &Gpu,
    c: &StudyConfig,
    output: &Path,
    observer: &dyn Observer,
) -> Result<StudyOutcome> {
    if c.alphas.is_empty() {
        return Err(Error::param("alphas", "give at least two values of α"));
    }
    let mut notes = Vec::new();
    let builtin = matches!(c.input, StudyInput::Builtin { .. });
    let (mut src, auto_truth, default_roi, default_wl): (
        Box<dyn FrameSource>,
        Truth,
        Option<Roi>,
        Option<f64>,
    ) = match &c.input {
        StudyInput::Recording(path) => (
            video::open(path, &c.limits)?,
            Truth::SelfCalibrated,
            None,
            None,
        ),
        StudyInput::Builtin { scale, frames } => {
            let (p, roi, wl) = builtin_synthetic(*scale, *frames, &c.alphas)?;
            let hist: Vec<f64> = synth::truth(&p).iter().map(|r| r.2).collect();
            notes.push(format!(
                    "Input: the built-in Table 1 synthetic at scale {} ({}×{} px, {} px square, δ' = {:.2} px peak-to-peak at {} Hz, {} fps), {} frames{}.",
                    scale, p.width, p.height, p.box_size, p.p2p, p.freq, p.fps, p.frames,
                    if p.frames < 125 { " (fewer than Table 1's 125 so the sweep fits its time budget on this adapter)" } else { "" }
                ));
            (
                Box::new(synth::SynthSource::new(&p)?),
                Truth::Known {
                    history: hist,
                    source: "the synthetic's exact truth".into(),
                },
                Some(roi),
                Some(wl),
            )
        }
    };
    let info = src.info().clone();
    let fps = c.fps.or(info.fps).ok_or_else(|| {
        Error::param(
            "fps",
            "the input carries no frame rate; give --fps (frames/s)",
        )
    })?;
    let truth = match &c.truth {
        TruthSpec::Auto => auto_truth,
        TruthSpec::File(t) => truth_from_file(t)?,
        TruthSpec::Reference(r) => truth_from_reference(r, c.mm_per_px, info.frames, fps)?,
    };
    let mut mp = c.magnify.clone();
    mp.fps = fps;
    mp.alphas = vec![c.alphas[0]];
    let banks = if c.banks.is_empty() {
        vec![mp.pyramid.kind]
    } else {
        c.banks.clone()
    };
    let depths = if c.depths.is_empty() {
        vec![mp.pyramid.depth]
    } else {
        c.depths.clone()
    };
    let mut combos = Vec::new();
    for &kind in &banks {
        for &depth in &depths {
            let spec = PyramidSpec {
                kind,
                depth,
                ..mp.pyramid
            };
            if !combos.contains(&spec) {
                combos.push(spec);
            }
        }
    }
    mp.pyramid = combos[0];
    for spec in &combos {
        // Refuse an impossible combination before hours of sweeping.
        crate::pyramid::FilterBank::for_frame(info.height, info.width, spec)?;
    }
    let params = SweepParams {
        alphas: c.alphas.clone(),
        magnify: mp,
        denoise: c.denoise.clone(),
        trackers: c.trackers.clone(),
        roi: c.roi.or(default_roi),
        axis_x: c.axis_x,
        epsilon: c.epsilon,
        wavelength: c.wavelength.or(default_wl),
        truth,
        mm_per_px: c.mm_per_px,
        variants: combos[1..].to_vec(),
        engine: c.engine,
    };
    observer.message(&format!(
        "sweep of {} α × {} enhancements × {} trackers × {} pyramids over {} frames of {}×{} on {}",
        c.alphas.len(),
        params.denoise.len(),
        params.trackers.len(),
        combos.len(),
        info.frames,
        info.width,
        info.height,
        gpu.summary().adapter
    ));
    let mut methods: Vec<Magnification> = Vec::new();
    for m in &c.magnifications {
        // One report folder per method: a method named twice runs once.
        if !methods.iter().any(|x| x.name() == m.name()) {
            methods.push(*m);
        }
    }
    if methods.is_empty() {
        methods.push(params.magnify.magnification);
    }
    let mut results = Vec::new();
    for (i, &method) in methods.iter().enumerate() {
        if methods.len() > 1 {
            observer.message(&format!(
                "magnification {}/{}: {}",
                i + 1,
                methods.len(),
                method.name()
            ));
        }
        let mut pm = params.clone();
        pm.magnify.magnification = method;
        results.push(run_sweep(gpu, src.as_mut(), &pm, observer)?);
    }
    if builtin && params.wavelength.is_some() && c.wavelength.is_none() {
        notes.push("λ' defaults to the square's side for the built-in synthetic (the object the paper tracks).".into());
    }
    for d in &params.denoise {
        if let Denoise::Tvd(t) = d {
            notes.push(format!(
                "TVD: λ = {}, tol = {}, at most {} iterations per frame.",
                t.lambda, t.tol, t.max_iter
            ));
        }
    }
    let m = &params.magnify;
    let extra = serde_json::json!({
        "adapter": gpu.summary(),
        "parameters": {
            "alphas": c.alphas,
            "band_hz": [m.band.0, m.band.1],
            "pyramid": format!("{:?}", m.pyramid.kind),
            "orientations": m.pyramid.orientations,
            "depth": m.pyramid.depth.to_string(),
            "pad": combos[0].pad,
            "variants": combos.iter().map(super::sweep::variant_label).collect::<Vec<_>>(),
            "sigma": m.sigma,
            "temporal": m.temporal,
            "magnifications": methods.iter().map(|x| x.name()).collect::<Vec<_>>(),
            "lagrangian_field": methods.iter().find_map(|x| match x { Magnification::Lagrangian(f) => Some(*f), _ => None }),
            "denoise": params.denoise.iter().map(|d| d.name()).collect::<Vec<_>>(),
            "trackers": params.trackers.iter().map(|t| t.name()).collect::<Vec<_>>(),
            "input": match &c.input { StudyInput::Recording(p) => Some(p.clone()), _ => None },
            "scale": match &c.input { StudyInput::Builtin { scale, .. } => Some(*scale), _ => None },
            "engine": c.engine,
        },
        "notes": notes,
    });
    let files = if results.len() == 1 {
        super::report::write_report(output, &results[0], extra, &notes, c.mm_per_px)?
    } else {
        for r in &results {
            super::report::write_report(
                &output.join(&r.magnification),
                r,
                extra.clone(),
                &notes,
                c.mm_per_px,
            )?;
        }
        super::report::write_comparison(output, &results, extra, &notes, c.mm_per_px)?
    };
    Ok(StudyOutcome {
        result: results[0].clone(),
        methods: results,
        files,
        report: output.join("report.md"),
        notes,
    })
}
