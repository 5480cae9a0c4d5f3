//! Magnification throughput on synthetic frames (`phasemag bench`): frames/s with frames in
//! flight as `magnify` keeps them, GPU ms per stage, device memory (measured and planned), host
//! peak RSS, and the plan's traffic and dispatch model beside it ([`run_bench`]); or the model
//! alone for a device that is not here ([`model_bench`]).

use serde::Serialize;

use crate::error::{Error, Result};
use crate::fft::{FftConfig, FftEngine};
use crate::gpu::{DeviceLimits, Gpu, StageTime};
use crate::magnify::{EngineConfig, Magnifier, MagnifyParams, MagnifyPlan, FRAMES_IN_FLIGHT};
use crate::observe::{Observer, Progress};
use crate::video::synth::{self, SynthParams};

/// What to measure.
#[derive(Clone, Debug)]
pub struct BenchConfig {
    /// Frame width, px.
    pub width: usize,
    /// Frame height, px.
    pub height: usize,
    /// Frames timed (after one warm-up frame).
    pub frames: usize,
    /// The magnification (its band and rate are Table 1's: 4-6 Hz at 125 frames/s, α 10).
    pub params: MagnifyParams,
    /// Engine overrides.
    pub engine: EngineConfig,
    /// FFT configuration (`None`: by adapter class).
    pub fft: Option<FftConfig>,
}

impl BenchConfig {
    /// Table 1-like frames of `width × height`, Butterworth order 2, half-octave.
    pub fn new(width: usize, height: usize, frames: usize) -> BenchConfig {
        let mut params = MagnifyParams::new(10.0, (4.0, 6.0), 125.0);
        params.temporal = crate::magnify::Temporal::Butterworth { order: 2 };
        params.pyramid.depth = crate::pyramid::Depth::Auto;
        BenchConfig {
            width,
            height,
            frames,
            params,
            engine: EngineConfig::default(),
            fft: None,
        }
    }

    /// Frames the ideal filter sees: warm-up, timed, and three stage-timing frames.
    fn clip(&self) -> usize {
        (self.frames + 4).max(25)
    }
}

/// The plan's model, as the bench reports it.
#[derive(Clone, Debug, Serialize)]
pub struct ModelReport {
    /// Bytes read and written per frame.
    pub model_bytes_per_frame: u64,
    /// Dispatches per frame.
    pub model_dispatches_per_frame: usize,
    /// Per stage.
    pub model_stages: Vec<ModelStage>,
    /// Device memory planned, bytes.
    pub model_device_bytes: u64,
    /// Dataflow of each band group.
    pub dataflows: Vec<crate::magnify::Dataflow>,
    /// The grid the pyramid works on, (columns, rows), px.
    pub padded_grid: [usize; 2],
    /// The ideal filter keeps its coefficients between passes.
    pub coefficient_cache: bool,
    /// Where the band hooks get the filters' gains (computed in the kernel or stored).
    pub filters: crate::pyramid::gpu::FilterSource,
    /// Levels whose bands are on one-sided crops (0: all symmetric about DC).
    pub one_sided_levels: usize,
    /// Complex band coefficients per frame (all groups).
    pub band_coefficients: usize,
}

/// One stage of [`ModelReport`].
#[derive(Clone, Debug, Serialize)]
pub struct ModelStage {
    /// Stage name.
    pub stage: String,
    /// Bytes read and written.
    pub bytes: u64,
    /// Bytes read.
    pub bytes_read: u64,
    /// Bytes written.
    pub bytes_written: u64,
    /// Dispatches.
    pub dispatches: usize,
}

impl ModelReport {
    /// The model of `plan`.
    pub fn of(plan: &MagnifyPlan) -> ModelReport {
        ModelReport {
            model_bytes_per_frame: plan.model.bytes_per_frame,
            model_dispatches_per_frame: plan.model.dispatches_per_frame,
            model_stages: plan
                .model
                .stages
                .iter()
                .map(|s| ModelStage {
                    stage: s.stage.clone(),
                    bytes: s.traffic.total(),
                    bytes_read: s.traffic.read,
                    bytes_written: s.traffic.written,
                    dispatches: s.dispatches,
                })
                .collect(),
            model_device_bytes: plan.memory.total,
            dataflows: plan.groups.iter().map(|g| g.dataflow).collect(),
            padded_grid: [plan.pad.padded_width, plan.pad.padded_height],
            coefficient_cache: plan.coefficient_cache,
            filters: plan.filters,
            one_sided_levels: plan.one_sided_levels,
            band_coefficients: plan.bank().band_coefficients(),
        }
    }
}

/// What [`run_bench`] measured.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// Adapter name.
    pub adapter: String,
    /// Frame width, px.
    pub width: usize,
    /// Frame height, px.
    pub height: usize,
    /// Frames timed.
    pub frames: usize,
    /// Filter bank.
    pub pyramid: String,
    /// Temporal filter.
    pub temporal: String,
    /// Pyramid depth.
    pub depth: String,
    /// State precision.
    pub state_precision: crate::magnify::StatePrecision,
    /// Throughput, frames/s.
    pub frames_per_s: f64,
    /// Its inverse, ms.
    pub ms_per_frame: f64,
    /// Building the magnifier (plan, pipelines, buffers), s.
    pub setup_s: f64,
    /// GPU time per stage, ms (median of three frames).
    pub gpu_ms_per_stage: Vec<StageTime>,
    /// Device buffers held at the peak, bytes (measured).
    pub device_bytes: u64,
    /// The plan's device memory, bytes.
    pub device_bytes_planned: u64,
    /// Host peak resident memory, KiB (Linux).
    pub host_peak_rss_kib: Option<u64>,
    /// Kernels built.
    pub kernels: usize,
    /// Time building them, s.
    pub pipeline_setup_s: f64,
    /// The plan's model.
    #[serde(flatten)]
    pub model: ModelReport,
}

/// The process's peak resident memory, KiB (`VmHWM`; Linux only).
pub fn peak_rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
}

/// Per-stage median over several timed frames (stages matched by position).
pub fn median_stages(runs: &[Vec<StageTime>]) -> Vec<StageTime> {
    let Some(first) = runs.first() else {
        return Vec::new();
    };
    first
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let mut v: Vec<f64> = runs.iter().filter_map(|r| r.get(k).map(|x| x.ms)).collect();
            v.sort_by(f64::total_cmp);
            StageTime {
                stage: s.stage.clone(),
                ms: v[v.len() / 2],
            }
        })
        .collect()
}

/// The plan of `c` for a device with `limits` (no GPU needed).
pub fn model_bench(c: &BenchConfig, limits: &DeviceLimits) -> Result<MagnifyPlan> {
    let config = EngineConfig {
        fft: Some(c.fft.unwrap_or(FftConfig::for_class(limits.class))),
        ..c.engine
    };
    MagnifyPlan::new(c.height, c.width, &c.params, c.clip(), limits, &config)
}

/// The plan of `c` on `gpu`.
pub fn plan_bench(gpu: &Gpu, c: &BenchConfig) -> Result<MagnifyPlan> {
    let fft = FftEngine::with_config(c.fft.unwrap_or(FftConfig::for_class(gpu.class())));
    Magnifier::plan(gpu, &fft, c.height, c.width, &c.params, c.clip(), &c.engine)
}

/// Run the bench on `gpu`.
pub fn run_bench(gpu: &Gpu, c: &BenchConfig, observer: &dyn Observer) -> Result<BenchReport> {
    if c.frames == 0 {
        return Err(Error::param("frames", "bench at least one frame"));
    }
    let (width, height, frames) = (c.width, c.height, c.frames);
    let sp = SynthParams {
        width,
        height,
        box_size: (height.min(width) as f64 * 0.44).round().max(2.0),
        ..SynthParams::default()
    };
    sp.validate()?;
    let distinct: Vec<Vec<f32>> = (0..25)
        .map(|t| synth::render_frame(&sp, sp.time(t)).data)
        .collect();
    let clip = c.clip();
    let fft = FftEngine::with_config(c.fft.unwrap_or(FftConfig::for_class(gpu.class())));
    let plan = Magnifier::plan(gpu, &fft, height, width, &c.params, clip, &c.engine)?;
    let t0 = std::time::Instant::now();
    let mut mag = Magnifier::from_plan(gpu, &fft, plan.clone(), None, true)?;
    let setup_s = t0.elapsed().as_secs_f64();
    mag.set_reference(gpu, &distinct[0])?;
    if mag.needs_analysis() {
        let pb = Progress::new(observer, "analysing", clip as u64);
        for t in 0..clip {
            mag.analyse(gpu, t, &distinct[t % distinct.len()])?;
            pb.inc();
        }
    }
    // Warm-up frame (first use of every pipeline), then the timed stream with frames in flight
    // as `magnify` keeps them (so upload and readback overlap GPU work), then the per-stage GPU
    // times as the median of three more frames.
    mag.push(gpu, 0, &distinct[0])?;
    let pb = Progress::new(observer, "timing", frames as u64);
    let t1 = std::time::Instant::now();
    for t in 1..=frames {
        if mag.in_flight() >= FRAMES_IN_FLIGHT {
            mag.collect(gpu)?;
            pb.inc();
        }
        mag.submit(gpu, t, &distinct[t % distinct.len()])?;
    }
    while mag.in_flight() > 0 {
        mag.collect(gpu)?;
        pb.inc();
    }
    let secs = t1.elapsed().as_secs_f64();
    let mut runs = Vec::new();
    for t in frames + 1..=frames + 3 {
        runs.push(
            mag.push_timed(gpu, t, &distinct[t % distinct.len()], true)?
                .1,
        );
    }
    let (kernels, pipeline_setup_s) = gpu.pipeline_setup();
    Ok(BenchReport {
        adapter: gpu.summary().adapter.clone(),
        width,
        height,
        frames,
        pyramid: format!("{:?}", c.params.pyramid.kind),
        temporal: match c.params.temporal {
            crate::magnify::Temporal::Ideal => "Ideal",
            crate::magnify::Temporal::Butterworth { .. } => "Butterworth",
        }
        .to_string(),
        depth: c.params.pyramid.depth.to_string(),
        state_precision: c.params.state_precision,
        frames_per_s: frames as f64 / secs,
        ms_per_frame: 1e3 * secs / frames as f64,
        setup_s,
        gpu_ms_per_stage: median_stages(&runs),
        device_bytes: gpu.buffer_bytes().peak,
        device_bytes_planned: plan.memory.total,
        host_peak_rss_kib: peak_rss_kib(),
        kernels,
        pipeline_setup_s,
        model: ModelReport::of(&plan),
    })
}

/// The plan's model as `phasemag bench` prints it.
pub struct ModelText<'a>(pub &'a MagnifyPlan);

impl std::fmt::Display for ModelText<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let plan = self.0;
        let pad = if plan.fast_padding {
            format!(
                " (padded to {}×{})",
                plan.pad.padded_width, plan.pad.padded_height
            )
        } else {
            String::new()
        };
        write!(
            f,
            "model: {:.3} GB per frame, {} dispatches, {:.1} MiB of device memory{pad}, filters {}, \
             one-sided crops on {} levels",
            plan.model.bytes_per_frame as f64 / 1e9,
            plan.model.dispatches_per_frame,
            plan.memory.total as f64 / 1048576.0,
            match plan.filters {
                crate::pyramid::gpu::FilterSource::Stored => "stored",
                crate::pyramid::gpu::FilterSource::Computed => "computed in the kernel",
            },
            plan.one_sided_levels
        )?;
        for s in &plan.model.stages {
            write!(
                f,
                "\n  {:28} {:9.3} GB {:5} dispatches",
                s.stage,
                s.traffic.total() as f64 / 1e9,
                s.dispatches
            )?;
        }
        Ok(())
    }
}

impl std::fmt::Display for BenchReport {
    /// What `phasemag bench` prints (the model with [`ModelText`]).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}×{} {} {} on {}: {:.3} frames/s ({:.1} ms/frame), setup {:.2} s",
            self.width,
            self.height,
            self.pyramid,
            self.temporal,
            self.adapter,
            self.frames_per_s,
            self.ms_per_frame,
            self.setup_s
        )?;
        for s in &self.gpu_ms_per_stage {
            writeln!(f, "  {:28} {:9.2} ms", s.stage, s.ms)?;
        }
        write!(
            f,
            "device memory {:.1} MiB (planned {:.1} MiB), host peak RSS {} KiB; {} kernels built in {:.2} s",
            self.device_bytes as f64 / 1048576.0,
            self.device_bytes_planned as f64 / 1048576.0,
            self.host_peak_rss_kib
                .map(|v| v.to_string())
                .unwrap_or_else(|| "?".into()),
            self.kernels,
            self.pipeline_setup_s
        )
    }
}
