//! The `phasemag` command line: parse, call the library, print errors with their causes.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use phasemag::denoise::{Denoise, TvdParams, WienerParams};
use phasemag::error::{Error, Result};
use phasemag::fft::FftEngine;
use phasemag::gpu::Gpu;
use phasemag::magnify::driver::magnify_range;
use phasemag::magnify::{MagnifyParams, Temporal};
use phasemag::metrics;
use phasemag::pyramid::{Depth, Pad, PadMode, Pyramid, PyramidSpec};
use phasemag::track::centroid::{CentroidOptions, CentroidTracker, Polarity, ThresholdMode};
use phasemag::track::klt::{KltOptions, KltTracker};
use phasemag::track::phase::{PhaseOptions, PhaseTracker};
use phasemag::track::{Roi, TrackResult, Tracker};
use phasemag::video::synth::{self, SynthParams};
use phasemag::video::writer::{create_sink, SinkOptions};
use phasemag::video::{self, FrameSource, Limits};

/// Quantitative phase-based motion magnification on the GPU.
#[derive(Parser, Debug)]
#[command(name = "phasemag", version, about, long_about = None)]
struct Cli {
    /// Do not keep compiled GPU pipelines between runs (default: cached under
    /// $XDG_CACHE_HOME/phasemag or ~/.cache/phasemag, where the adapter supports it).
    #[arg(long, global = true)]
    no_pipeline_cache: bool,
    #[command(subcommand)]
    command: Command,
}

/// Whether `open_gpu` keeps a pipeline cache (set once from the command line).
static PIPELINE_CACHE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();

fn cache_dir() -> Option<PathBuf> {
    std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .map(|d| d.join("phasemag"))
}

/// The GPU with the command line's options: a pipeline cache file named for the adapter
/// (compiled kernels are reused by the next run; see `Gpu::save_pipeline_cache`).
fn open_gpu(mut options: phasemag::gpu::GpuOptions) -> Result<Gpu> {
    if *PIPELINE_CACHE.get().unwrap_or(&false) {
        // The adapter's key names the file; a first probe finds it.
        let probe = Gpu::with_options(options.clone())?;
        if let (Some(key), Some(dir)) = (probe.pipeline_cache_key(), cache_dir()) {
            options.pipeline_cache = Some(dir.join(key));
        } else {
            return Ok(probe);
        }
        drop(probe);
    }
    Gpu::with_options(options)
}

/// Keep the compiled pipelines for the next run (a failure only costs that run the compile).
fn save_pipelines(gpu: &Gpu) {
    if let Err(e) = gpu.save_pipeline_cache() {
        eprintln!("phasemag: could not save the pipeline cache: {e}");
    }
}

#[derive(Args, Debug, Clone)]
struct InputLimits {
    /// Largest frame a header may claim, in pixels (protects against lying headers).
    #[arg(long, default_value_t = 64 * 1024 * 1024, help_heading = "Input")]
    max_frame_pixels: usize,
}

impl InputLimits {
    fn limits(&self) -> Limits {
        Limits {
            max_frame_pixels: self.max_frame_pixels,
        }
    }
}

#[derive(Copy, Clone, Debug, ValueEnum)]
enum PyramidArg {
    Octave,
    HalfOctave,
    QuarterOctave,
    SmoothHalfOctave,
}

impl From<PyramidArg> for Pyramid {
    fn from(p: PyramidArg) -> Pyramid {
        match p {
            PyramidArg::Octave => Pyramid::Octave,
            PyramidArg::HalfOctave => Pyramid::HalfOctave,
            PyramidArg::QuarterOctave => Pyramid::QuarterOctave,
            PyramidArg::SmoothHalfOctave => Pyramid::SmoothHalfOctave,
        }
    }
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
enum TemporalArg {
    /// Exact DFT mask over the whole clip (two passes over the input).
    Ideal,
    /// Streaming causal Butterworth band-pass (constant memory).
    Butterworth,
}

#[derive(Args, Debug, Clone)]
struct MagnifyArgs {
    /// Magnification factor α (≥ 0).
    #[arg(long, allow_negative_numbers = true, help_heading = "Magnification")]
    alpha: f64,
    /// Temporal pass band "FL,FH" in Hz, inside (0, fps/2).
    #[arg(long, value_parser = parse_pair, help_heading = "Magnification")]
    band: (f64, f64),
    /// Frame rate in frames/s (default: the input's own, e.g. meta.json or the camera header).
    #[arg(long, help_heading = "Magnification")]
    fps: Option<f64>,
    /// Filter bank.
    #[arg(
        long,
        value_enum,
        default_value = "half-octave",
        help_heading = "Pyramid"
    )]
    pyramid: PyramidArg,
    /// Orientations K (2..16; default 4 for octave, 8 otherwise).
    #[arg(long, help_heading = "Pyramid")]
    orientations: Option<usize>,
    /// Pyramid height in octaves: auto (default: the reference rule floor(log2(min(H, W))) − 2
    /// plus 2, capped at the deepest with support; chosen by measurement, see README), ref (the
    /// reference rule), max (deepest with support), a number, or +N (N octaves over ref; pad
    /// small frames for room).
    #[arg(long, visible_alias = "levels", help_heading = "Pyramid")]
    depth: Option<String>,
    /// Keep the high-pass residual (the reference method drops it).
    #[arg(long, help_heading = "Pyramid")]
    keep_highpass: bool,
    #[command(flatten)]
    pad: PadArgs,
    /// Amplitude-weighted phase blur σ in pixels of each band (0 = off, at most 1000).
    #[arg(long, default_value_t = 0.0, help_heading = "Magnification")]
    sigma: f64,
    /// Temporal filter.
    #[arg(
        long,
        value_enum,
        default_value = "ideal",
        help_heading = "Magnification"
    )]
    temporal: TemporalArg,
    /// Butterworth prototype order N (1..10).
    #[arg(long, default_value_t = 2, help_heading = "Magnification")]
    order: usize,
    /// Attenuate other frequencies (remove out-of-band motion).
    #[arg(long, help_heading = "Magnification")]
    attenuate: bool,
    /// Reference frame index for the phase difference.
    #[arg(long, default_value_t = 0, help_heading = "Magnification")]
    reference: usize,
    /// Enhance each magnified frame on the GPU: none, wiener (15×15) or tvd (λ = 0.2).
    #[arg(long, value_enum, default_value = "none", help_heading = "Enhancement")]
    denoise: DenoiseArg,
    /// Process only frames [A, B) (0-based), e.g. one shard of a long recording; output frames
    /// keep their global numbers.
    #[arg(long, value_parser = parse_range, help_heading = "Sharding")]
    frames: Option<std::ops::Range<usize>>,
    /// Butterworth: frames before A run through the filter first (outputs discarded) so its
    /// state settles; at least a few settling times of the filter.
    #[arg(long, default_value_t = 0, help_heading = "Sharding")]
    warmup: usize,
    /// Device memory the ideal filter's state may use, MiB; beyond it the clip is processed in
    /// several passes over band groups with partial frames summed on the host.
    #[arg(long, default_value_t = 2048, help_heading = "Magnification")]
    max_state_mib: u64,
    /// Storage of the Butterworth filter state on the GPU: f32, or f16 (half the memory and
    /// traffic; see README for its measured accuracy cost).
    #[arg(
        long,
        value_enum,
        default_value = "f32",
        help_heading = "Magnification"
    )]
    state_precision: PrecisionArg,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
enum PrecisionArg {
    F32,
    F16,
}

impl From<PrecisionArg> for phasemag::magnify::StatePrecision {
    fn from(p: PrecisionArg) -> Self {
        match p {
            PrecisionArg::F32 => phasemag::magnify::StatePrecision::F32,
            PrecisionArg::F16 => phasemag::magnify::StatePrecision::F16,
        }
    }
}

/// FFT execution override.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum ExecArg {
    /// The whole transform in workgroup memory (GPUs).
    Workgroup,
    /// Global passes (CPU adapters, and lengths too long for workgroup memory).
    Passes,
}

/// Dataflow override.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum DataflowArg {
    /// Three dispatches per band group, phase in a workgroup round trip (GPUs).
    RoundTrip,
    /// Phase and amplification inside the collapse's first pass (CPU adapters).
    Fused,
    /// The phase stage as its own kernels.
    Separate,
}

/// How the engine runs (defaults: chosen by the plan for the adapter).
#[derive(Args, Debug, Clone, Default)]
#[command(next_help_heading = "Engine")]
struct EngineArgs {
    /// FFT execution for rows and columns (default: workgroup on GPUs, passes on CPU adapters).
    #[arg(long, value_enum)]
    fft_execution: Option<ExecArg>,
    /// Dataflow of every band group that can run it (default: round-trip on GPUs, fused on
    /// CPU adapters; separate with several α or a phase blur).
    #[arg(long, value_enum)]
    dataflow: Option<DataflowArg>,
    /// Keep frame sizes with prime factors above 7 unpadded (Bluestein transforms; default:
    /// reflect-pad them to the next 7-smooth size when that is cheaper, output cropped back).
    #[arg(long)]
    no_fast_padding: bool,
    /// Rebuild the pyramid in the ideal filter's second pass instead of keeping every frame's
    /// coefficients from the first (default: keep them where they fit --max-state-mib).
    #[arg(long)]
    no_coefficient_cache: bool,
}

impl EngineArgs {
    fn fft_config(&self, class: phasemag::gpu::AdapterClass) -> phasemag::fft::FftConfig {
        use phasemag::fft::{Execution, FftConfig};
        let mut c = FftConfig::for_class(class);
        if let Some(e) = self.fft_execution {
            let e = match e {
                ExecArg::Workgroup => Execution::Workgroup,
                ExecArg::Passes => Execution::Passes,
            };
            c.rows = e;
            c.columns = e;
        }
        c
    }

    fn config(&self) -> phasemag::magnify::EngineConfig {
        use phasemag::magnify::Dataflow;
        phasemag::magnify::EngineConfig {
            fft: None,
            dataflow: self.dataflow.map(|d| match d {
                DataflowArg::RoundTrip => Dataflow::RoundTrip,
                DataflowArg::Fused => Dataflow::Fused,
                DataflowArg::Separate => Dataflow::Separate,
            }),
            no_fast_padding: self.no_fast_padding,
            no_coefficient_cache: self.no_coefficient_cache,
        }
    }
}

/// Which adapter class `bench --plan` models.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum PlanArg {
    /// A GPU with the fixed profile of `DeviceLimits::gpu_profile` (48 KiB workgroup memory,
    /// 1,024 invocations, 2 GiB storage bindings).
    Gpu,
    /// A CPU adapter with lavapipe's limits.
    Cpu,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
enum DenoiseArg {
    None,
    Wiener,
    Tvd,
}

#[derive(Args, Debug, Clone)]
struct DenoiseOpts {
    /// Wiener window "M,N" in pixels (odd sides).
    #[arg(long, default_value = "15,15", help_heading = "Enhancement")]
    window: String,
    /// Wiener noise power ν² on the [0, 1] intensity scale (default: mean local variance).
    #[arg(long, help_heading = "Enhancement")]
    noise: Option<f64>,
    /// TVD regularisation λ (> 0; smaller smooths more).
    #[arg(
        long,
        default_value_t = 0.2,
        allow_negative_numbers = true,
        help_heading = "Enhancement"
    )]
    lambda: f64,
    /// TVD stop: relative change of the energy between checks.
    #[arg(
        long,
        default_value_t = 1e-4,
        allow_negative_numbers = true,
        help_heading = "Enhancement"
    )]
    tol: f64,
    /// TVD iteration limit.
    #[arg(long, default_value_t = 300, help_heading = "Enhancement")]
    max_iter: usize,
}

impl DenoiseOpts {
    fn method(&self, kind: DenoiseArg) -> Result<Denoise> {
        let m = match kind {
            DenoiseArg::None => Denoise::None,
            DenoiseArg::Wiener => Denoise::Wiener(WienerParams {
                window: WienerParams::parse_window(&self.window)?,
                noise: self.noise,
            }),
            DenoiseArg::Tvd => Denoise::Tvd(TvdParams {
                lambda: self.lambda,
                tol: self.tol,
                max_iter: self.max_iter,
            }),
        };
        m.validate()?;
        Ok(m)
    }
}

fn parse_pair(s: &str) -> std::result::Result<(f64, f64), String> {
    let v: Vec<&str> = s.split(',').collect();
    if v.len() != 2 {
        return Err(format!("expected two numbers \"A,B\", got {s:?}"));
    }
    let a = v[0]
        .trim()
        .parse::<f64>()
        .map_err(|e| format!("{s:?}: {e}"))?;
    let b = v[1]
        .trim()
        .parse::<f64>()
        .map_err(|e| format!("{s:?}: {e}"))?;
    Ok((a, b))
}

fn parse_range(s: &str) -> std::result::Result<std::ops::Range<usize>, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("expected A..B, got {s:?}"))?;
    let a = a
        .trim()
        .parse::<usize>()
        .map_err(|e| format!("{s:?}: {e}"))?;
    let b = b
        .trim()
        .parse::<usize>()
        .map_err(|e| format!("{s:?}: {e}"))?;
    if b <= a {
        return Err(format!("empty frame range {s:?}"));
    }
    Ok(a..b)
}

fn parse_depth(s: Option<&str>) -> Result<Depth> {
    s.map(str::parse).unwrap_or(Ok(Depth::Auto))
}

#[derive(Args, Debug, Clone)]
struct PadArgs {
    /// Pad frames before the pyramid: reflect (half-sample mirror), zero, or none (the
    /// reference method); cropped back on output.
    #[arg(long, default_value = "none", help_heading = "Pyramid")]
    pad: String,
    /// Margin per side in px (default: 16 px, or more so the padded frame's reference depth
    /// holds the requested --depth, then the next FFT-friendly size).
    #[arg(long, help_heading = "Pyramid")]
    pad_px: Option<usize>,
}

impl PadArgs {
    fn pad(&self) -> Result<Pad> {
        Ok(Pad {
            mode: self.pad.parse::<PadMode>()?,
            margin_px: self.pad_px,
        })
    }
}

/// Magnification parameters shared by `magnify` and `sweep`.
#[allow(clippy::too_many_arguments)]
fn base_params(
    alpha: f64,
    band: (f64, f64),
    fps: f64,
    pyramid: PyramidArg,
    orientations: Option<usize>,
    depth: Option<&str>,
    sigma: f64,
    temporal: TemporalArg,
    order: usize,
) -> Result<MagnifyParams> {
    let mut p = MagnifyParams::new(alpha, band, fps);
    p.pyramid = PyramidSpec {
        kind: pyramid.into(),
        orientations,
        depth: parse_depth(depth)?,
        pad: Pad::default(),
    };
    p.sigma = sigma;
    p.temporal = match temporal {
        TemporalArg::Ideal => Temporal::Ideal,
        TemporalArg::Butterworth => Temporal::Butterworth { order },
    };
    Ok(p)
}

impl MagnifyArgs {
    fn params(&self, input_fps: Option<f64>) -> Result<MagnifyParams> {
        let fps = self.fps.or(input_fps).ok_or_else(|| {
            Error::param(
                "fps",
                "the input carries no frame rate; give --fps (frames/s)",
            )
        })?;
        let mut p = base_params(
            self.alpha,
            self.band,
            fps,
            self.pyramid,
            self.orientations,
            self.depth.as_deref(),
            self.sigma,
            self.temporal,
            self.order,
        )?;
        p.attenuate = self.attenuate;
        p.reference = self.reference;
        p.keep_highpass = self.keep_highpass;
        p.pyramid.pad = self.pad.pad()?;
        p.state_precision = self.state_precision.into();
        p.state_budget_bytes = self.max_state_mib.saturating_mul(1 << 20);
        p.validate()?;
        Ok(p)
    }
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
enum TrackMethod {
    Centroid,
    Klt,
    Phase,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
enum PolarityArg {
    Dark,
    Bright,
    Auto,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
enum AxisArg {
    X,
    Y,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
enum DirectionArg {
    X,
    Y,
    Xy,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Show the GPU adapter phasemag would use and its limits.
    Info {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Magnify the motion in a band of temporal frequencies.
    Magnify {
        /// Input recording: image directory, .cih/.cihx, .cine or a video file.
        input: PathBuf,
        /// Output: a directory (16-bit PNG frames), .mp4 (H.264) or .mkv (FFV1).
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        args: MagnifyArgs,
        #[command(flatten)]
        denoise: DenoiseOpts,
        #[command(flatten)]
        limits: InputLimits,
    },
    /// Enhance a recording frame by frame: 2-D Wiener filter or total-variation denoising.
    Denoise {
        /// Input recording.
        input: PathBuf,
        /// Output (directory of 16-bit PNG frames, .mp4 or .mkv).
        #[arg(short, long)]
        output: PathBuf,
        /// Method.
        #[arg(long, value_enum)]
        method: DenoiseArg,
        #[command(flatten)]
        opts: DenoiseOpts,
        #[command(flatten)]
        limits: InputLimits,
    },
    /// Print what a reader knows about a recording.
    Probe {
        /// Input recording.
        input: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        limits: InputLimits,
    },
    /// Convert between recording formats.
    Convert {
        /// Input recording.
        input: PathBuf,
        /// Output: directory (PNG), directory ending in .tif (TIFF), .mp4 or .mkv.
        #[arg(short, long)]
        output: PathBuf,
        /// Frames [A, B) to convert (0-based).
        #[arg(long, value_parser = parse_range)]
        frames: Option<std::ops::Range<usize>>,
        #[command(flatten)]
        limits: InputLimits,
    },
    /// Write the synthetic test video of Table 1 (a dark square moving sinusoidally).
    Synth {
        /// Output directory (PNG frames, truth.csv, meta.json).
        out_dir: PathBuf,
        /// Frame width, px.
        #[arg(long, default_value_t = 1000)]
        width: usize,
        /// Frame height, px.
        #[arg(long, default_value_t = 500)]
        height: usize,
        /// Side of the square, px.
        #[arg(long = "box", default_value_t = 220.0)]
        box_size: f64,
        /// Peak-to-peak displacement, px.
        #[arg(long, default_value_t = 5.8)]
        p2p: f64,
        /// Motion frequency, Hz.
        #[arg(long, default_value_t = 5.0)]
        freq: f64,
        /// Sampling rate, frames/s.
        #[arg(long, default_value_t = 125.0)]
        fps: f64,
        /// Number of frames.
        #[arg(long, default_value_t = 125)]
        frames: usize,
        /// Direction of motion.
        #[arg(long, value_enum, default_value = "x")]
        direction: DirectionArg,
        /// Output bit depth (8 or 16).
        #[arg(long, default_value_t = 16)]
        bit_depth: u32,
        /// Gaussian noise σ in grey levels of the output bit depth.
        #[arg(long, default_value_t = 0.0)]
        noise: f64,
        /// Noise seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// A textured object instead of a flat one.
        #[arg(long)]
        texture: bool,
        /// Also render the ideal magnified video, motion (1+α)·δ(t).
        #[arg(long)]
        alpha: Option<f64>,
    },
    /// Track the motion of a region of interest; CSV of frame,time_s,dx_px,dy_px.
    Track {
        /// Input recording.
        input: PathBuf,
        /// Tracker.
        #[arg(long, value_enum, default_value = "klt")]
        method: TrackMethod,
        /// Region of interest "x,y,w,h" in pixels (default: the whole frame).
        #[arg(long)]
        roi: Option<String>,
        /// Reference frame index.
        #[arg(long, default_value_t = 0)]
        reference_frame: usize,
        /// Frame rate, frames/s (default: the input's own).
        #[arg(long)]
        fps: Option<f64>,
        /// Calibration, mm per pixel (adds dx_mm, dy_mm).
        #[arg(long)]
        mm_per_px: Option<f64>,
        /// Centroid: fixed threshold on the [0, 1] intensity scale (default Otsu per frame).
        #[arg(long)]
        threshold: Option<f32>,
        /// Centroid: object polarity.
        #[arg(long, value_enum, default_value = "auto")]
        polarity: PolarityArg,
        /// Centroid: intensity-weighted instead of binary.
        #[arg(long)]
        weighted: bool,
        /// Output CSV.
        #[arg(short, long)]
        output: PathBuf,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        limits: InputLimits,
    },
    /// The bound on α (Eq. 19) and α_max with restriction factor ε (Eq. 20).
    Bound {
        /// Spatial wavelength λ', px (the paper uses the ROI width).
        #[arg(long)]
        wavelength: f64,
        /// Peak-to-peak original displacement δ', px.
        #[arg(long)]
        p2p: f64,
        /// Restriction factor ε.
        #[arg(long, default_value_t = 1.0)]
        epsilon: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// L1 error of a shifted Gabor wavelet against a true shift (Eq. 7, Fig. 4b).
    GaborError {
        /// Gaussian width σ, px.
        #[arg(long)]
        sigma: f64,
        /// Centre frequency ω₀, cycles/px.
        #[arg(long)]
        omega0: f64,
        /// Sample points.
        #[arg(long, default_value_t = 201)]
        points: usize,
        /// Shifts "A:B:STEP", px.
        #[arg(long, default_value = "0:3.14159:0.05")]
        shifts: String,
        /// Output CSV (a PNG plot is written beside it).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// The α sweep: magnify, enhance, track and report how magnified motion relates to true
    /// motion (tables, plots, report.md). Without INPUT: the Table 1 synthetic, in memory.
    Sweep(Box<SweepArgs>),
    /// Magnification throughput on synthetic frames: frames/s, GPU ms per stage, device memory,
    /// host peak RSS.
    Bench {
        /// Frame width, px.
        #[arg(long, default_value_t = 1000)]
        width: usize,
        /// Frame height, px.
        #[arg(long, default_value_t = 500)]
        height: usize,
        /// Frames to process (timed).
        #[arg(long, default_value_t = 8)]
        frames: usize,
        /// Filter bank.
        #[arg(long, value_enum, default_value = "half-octave")]
        pyramid: PyramidArg,
        /// Orientations K.
        #[arg(long)]
        orientations: Option<usize>,
        /// Temporal filter.
        #[arg(long, value_enum, default_value = "butterworth")]
        temporal: TemporalArg,
        /// Butterworth order.
        #[arg(long, default_value_t = 2)]
        order: usize,
        /// Pyramid height (as magnify --depth).
        #[arg(long)]
        depth: Option<String>,
        /// Storage of the Butterworth state: f32 or f16.
        #[arg(long, value_enum, default_value = "f32")]
        state_precision: PrecisionArg,
        /// Model this adapter class (the plan's traffic and dispatch model) instead of the
        /// adapter here; with it no frames run.
        #[arg(long, value_enum)]
        plan: Option<PlanArg>,
        /// Print the plan's model only; run no frames.
        #[arg(long)]
        model_only: bool,
        /// Time every dispatch on its own (GPU ms per kernel; costs time itself).
        #[arg(long)]
        time_dispatches: bool,
        #[command(flatten)]
        engine: EngineArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Frame ranges for N tasks of a job array (or this task's own range from
    /// SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT), for `magnify --frames A..B --warmup W`.
    Shard {
        /// Input recording.
        input: PathBuf,
        /// Number of tasks (default: SLURM_ARRAY_TASK_COUNT).
        #[arg(long)]
        tasks: Option<usize>,
        /// Print only this task's range (default: SLURM_ARRAY_TASK_ID when set).
        #[arg(long)]
        task: Option<usize>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        limits: InputLimits,
    },
    /// Error, TRAC and ψ of a tracked history against a reference history (e.g. an LVDT).
    Compare {
        /// Track CSV written by `phasemag track`.
        track: PathBuf,
        /// Reference CSV with time_s and displacement_px (or displacement_mm with --mm-per-px).
        #[arg(long)]
        reference: PathBuf,
        /// Magnification factor of the tracked video (expected = (1+α)·reference).
        #[arg(long, default_value_t = 0.0)]
        alpha: f64,
        /// Calibration, mm per pixel (needed for a reference in mm).
        #[arg(long)]
        mm_per_px: Option<f64>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args, Debug)]
struct SweepArgs {
    /// Input recording (default: the built-in Table 1 synthetic).
    input: Option<PathBuf>,
    /// Report directory.
    #[arg(short, long)]
    output: PathBuf,
    /// Magnification factors: "A:B:STEP" or a list "0,2,4".
    #[arg(long, default_value = "0:12:1", help_heading = "Sweep")]
    alphas: String,
    /// Temporal pass band "FL,FH", Hz.
    #[arg(long, value_parser = parse_pair, default_value = "4,6", help_heading = "Sweep")]
    band: (f64, f64),
    /// Frame rate, frames/s (default: the input's own).
    #[arg(long, help_heading = "Sweep")]
    fps: Option<f64>,
    /// Filter bank.
    #[arg(
        long,
        value_enum,
        default_value = "half-octave",
        help_heading = "Sweep"
    )]
    pyramid: PyramidArg,
    /// Orientations K.
    #[arg(long, help_heading = "Sweep")]
    orientations: Option<usize>,
    /// Pyramid height: auto (ref+2 capped at max; default), ref, max, a number of octaves, or
    /// +N (N octaves over ref).
    #[arg(long, visible_alias = "levels", help_heading = "Sweep")]
    depth: Option<String>,
    #[command(flatten)]
    pad: PadArgs,
    /// Fidelity study: filter banks to compare, e.g. "octave,half-octave" (the first is the
    /// main one the figures show; default: --pyramid).
    #[arg(long, help_heading = "Fidelity study")]
    pyramids: Option<String>,
    /// Fidelity study: depths to compare, e.g. "auto,+1,+2,max" (every bank at every depth).
    #[arg(long, help_heading = "Fidelity study")]
    depths: Option<String>,
    /// Phase blur σ, band pixels.
    #[arg(long, default_value_t = 0.0, help_heading = "Sweep")]
    sigma: f64,
    /// Temporal filter.
    #[arg(long, value_enum, default_value = "ideal", help_heading = "Sweep")]
    temporal: TemporalArg,
    /// Butterworth order.
    #[arg(long, default_value_t = 2, help_heading = "Sweep")]
    order: usize,
    /// Enhancements, a list of none, wiener, tvd (each applied separately).
    #[arg(long, default_value = "none,wiener,tvd", help_heading = "Sweep")]
    denoise: String,
    /// Trackers, a list of centroid, klt, phase.
    #[arg(long, default_value = "centroid,klt,phase", help_heading = "Sweep")]
    trackers: String,
    /// Region of interest "x,y,w,h", px (built-in synthetic: around the square's path).
    #[arg(long, help_heading = "Sweep")]
    roi: Option<String>,
    /// Motion axis to measure (default: the axis with the larger motion).
    #[arg(long, value_enum, help_heading = "Sweep")]
    axis: Option<AxisArg>,
    /// Restriction factor ε (Eq. 20).
    #[arg(long, default_value_t = 1.0, help_heading = "Sweep")]
    epsilon: f64,
    /// Spatial wavelength λ', px (default: the ROI width; built-in synthetic: the square's side).
    #[arg(long, help_heading = "Sweep")]
    wavelength: Option<f64>,
    /// Synthetic truth CSV (frame,time_s,dx_px,dy_px); automatic for the built-in case.
    #[arg(long, help_heading = "Truth")]
    truth: Option<PathBuf>,
    /// Reference sensor CSV (time_s + displacement_px or displacement_mm), e.g. an LVDT.
    #[arg(long, help_heading = "Truth")]
    reference: Option<PathBuf>,
    /// Calibration, mm per px.
    #[arg(long, help_heading = "Truth")]
    mm_per_px: Option<f64>,
    /// Built-in synthetic: geometry scale of Table 1 (1 = 1000×500, 220 px square, 5.8 px).
    #[arg(long, default_value_t = 1.0, help_heading = "Built-in synthetic")]
    scale: f64,
    /// Built-in synthetic: frames (Table 1: 125; 25 is one period of the 5 Hz motion).
    #[arg(long, default_value_t = 125, help_heading = "Built-in synthetic")]
    frames: usize,
    #[command(flatten)]
    denoise_opts: DenoiseOpts,
    #[command(flatten)]
    limits: InputLimits,
}

fn parse_alphas(s: &str) -> Result<Vec<f64>> {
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

fn sweep(a: &SweepArgs) -> Result<()> {
    use phasemag::study::sweep::{run_sweep, SweepParams, TrackerKind, Truth};
    let alphas = parse_alphas(&a.alphas)?;
    let trackers: Vec<TrackerKind> = a
        .trackers
        .split(',')
        .map(str::parse)
        .collect::<Result<_>>()?;
    let denoise: Vec<Denoise> = a
        .denoise
        .split(',')
        .map(|d| match d.trim() {
            "none" => a.denoise_opts.method(DenoiseArg::None),
            "wiener" => a.denoise_opts.method(DenoiseArg::Wiener),
            "tvd" => a.denoise_opts.method(DenoiseArg::Tvd),
            o => Err(Error::param(
                "denoise",
                format!("unknown method {o:?}: use none, wiener or tvd"),
            )),
        })
        .collect::<Result<_>>()?;
    let mut notes = Vec::new();
    let builtin = a.input.is_none();
    let (mut src, truth, default_roi, default_wl): (
        Box<dyn FrameSource>,
        Truth,
        Option<Roi>,
        Option<f64>,
    ) = match &a.input {
        Some(path) => {
            let src = video::open(path, &a.limits.limits())?;
            (src, Truth::SelfCalibrated, None, None)
        }
        None => {
            if !(a.scale.is_finite() && a.scale > 0.05 && a.scale <= 4.0) {
                return Err(Error::param(
                    "scale",
                    format!("must be in (0.05, 4], got {}", a.scale),
                ));
            }
            let p = SynthParams {
                width: (1000.0 * a.scale).round() as usize,
                height: (500.0 * a.scale).round() as usize,
                box_size: (220.0 * a.scale).round(),
                p2p: 5.8 * a.scale,
                frames: a.frames,
                ..SynthParams::default()
            };
            p.validate()?;
            let hist: Vec<f64> = synth::truth(&p).iter().map(|r| r.2).collect();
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
            notes.push(format!(
                    "Input: the built-in Table 1 synthetic at scale {} ({}×{} px, {} px square, δ' = {:.2} px peak-to-peak at {} Hz, {} fps), {} frames{}.",
                    a.scale, p.width, p.height, p.box_size, p.p2p, p.freq, p.fps, p.frames,
                    if p.frames < 125 { " (fewer than Table 1's 125 so the sweep fits its time budget on this adapter)" } else { "" }
                ));
            (
                Box::new(synth::SynthSource::new(&p)?),
                Truth::Known {
                    history: hist,
                    source: "the synthetic's exact truth".into(),
                },
                Some(roi),
                Some(p.box_size),
            )
        }
    };
    let info = src.info().clone();
    let fps = a.fps.or(info.fps).ok_or_else(|| {
        Error::param(
            "fps",
            "the input carries no frame rate; give --fps (frames/s)",
        )
    })?;
    let truth = match (&a.truth, &a.reference) {
        (Some(_), Some(_)) => {
            return Err(Error::param(
                "truth",
                "give --truth or --reference, not both",
            ))
        }
        (Some(t), None) => {
            let tab = phasemag::util::Table::read(t)?;
            let dx = tab
                .column("dx_px")
                .ok_or_else(|| Error::input(t, "no dx_px column"))?;
            let dy = tab
                .column("dy_px")
                .ok_or_else(|| Error::input(t, "no dy_px column"))?;
            let p2p = |v: &[f64]| metrics::peak_to_peak(v).unwrap_or(0.0);
            Truth::Known {
                history: if p2p(&dx) >= p2p(&dy) { dx } else { dy },
                source: format!("truth file {}", t.display()),
            }
        }
        (None, Some(r)) => {
            let tab = phasemag::util::Table::read(r)?;
            let rt = tab
                .column("time_s")
                .ok_or_else(|| Error::input(r, "no time_s column"))?;
            let rv = match (tab.column("displacement_px"), tab.column("displacement_mm")) {
                (Some(v), _) => v,
                (None, Some(v)) => {
                    let c = a.mm_per_px.ok_or_else(|| {
                        Error::param("mm-per-px", "the reference is in mm: give --mm-per-px")
                    })?;
                    v.iter().map(|x| x / c).collect()
                }
                _ => {
                    return Err(Error::input(
                        r,
                        "expected displacement_px or displacement_mm",
                    ))
                }
            };
            let times = metrics::frame_times(info.frames, fps);
            let res = metrics::resample_linear(&rt, &rv, &times)?;
            if res.start != 0 || res.values.len() != info.frames {
                return Err(Error::input(
                    r,
                    "the reference does not cover every frame's time; trim the recording (convert --frames) to the reference's span",
                ));
            }
            Truth::Known {
                history: res.values,
                source: format!("reference sensor {}", r.display()),
            }
        }
        (None, None) => truth,
    };
    let mut mp = base_params(
        alphas[0],
        a.band,
        fps,
        a.pyramid,
        a.orientations,
        a.depth.as_deref(),
        a.sigma,
        a.temporal,
        a.order,
    )?;
    mp.pyramid.pad = a.pad.pad()?;
    let banks: Vec<Pyramid> = match &a.pyramids {
        None => vec![mp.pyramid.kind],
        Some(list) => list
            .split(',')
            .map(|x| {
                PyramidArg::from_str(x.trim(), true)
                    .map(Pyramid::from)
                    .map_err(|_| {
                        Error::param(
                            "pyramids",
                            format!(
                                "unknown bank {x:?}: use octave, half-octave, quarter-octave \
                                 or smooth-half-octave"
                            ),
                        )
                    })
            })
            .collect::<Result<_>>()?,
    };
    let depths: Vec<Depth> = match &a.depths {
        None => vec![mp.pyramid.depth],
        Some(list) => list.split(',').map(str::parse).collect::<Result<_>>()?,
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
    for c in &combos {
        // Refuse an impossible combination before hours of sweeping.
        phasemag::pyramid::FilterBank::for_frame(info.height, info.width, c)?;
    }
    let roi = a
        .roi
        .as_deref()
        .map(Roi::parse)
        .transpose()?
        .or(default_roi);
    let params = SweepParams {
        alphas: alphas.clone(),
        magnify: mp,
        denoise,
        trackers,
        roi,
        axis_x: a.axis.map(|x| x == AxisArg::X),
        epsilon: a.epsilon,
        wavelength: a.wavelength.or(default_wl),
        truth,
        mm_per_px: a.mm_per_px,
        variants: combos[1..].to_vec(),
    };
    let gpu = open_gpu(Default::default())?;
    eprintln!(
        "phasemag: sweep of {} α × {} enhancements × {} trackers × {} pyramids over {} frames of {}×{} on {}",
        alphas.len(),
        params.denoise.len(),
        params.trackers.len(),
        combos.len(),
        info.frames,
        info.width,
        info.height,
        gpu.summary().adapter
    );
    let result = run_sweep(&gpu, src.as_mut(), &params)?;
    if builtin && params.wavelength.is_some() && a.wavelength.is_none() {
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
    let extra = serde_json::json!({
        "adapter": gpu.summary(),
        "parameters": {
            "alphas": alphas,
            "band_hz": [a.band.0, a.band.1],
            "pyramid": format!("{:?}", a.pyramid),
            "orientations": a.orientations,
            "depth": a.depth,
            "pad": combos[0].pad,
            "variants": combos.iter().map(phasemag::study::sweep::variant_label).collect::<Vec<_>>(),
            "sigma": a.sigma,
            "temporal": format!("{:?}", a.temporal),
            "denoise": a.denoise,
            "trackers": a.trackers,
            "input": a.input,
            "scale": if builtin { Some(a.scale) } else { None },
        },
        "notes": notes,
    });
    let files =
        phasemag::study::report::write_report(&a.output, &result, extra, &notes, a.mm_per_px)?;
    eprintln!(
        "phasemag: report in {} ({} files, {:.0} s)",
        a.output.join("report.md").display(),
        files.len(),
        result.seconds.total
    );
    Ok(())
}

fn peak_rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
}

/// Per-stage median over several timed frames (stages matched by position).
fn median_stages(runs: &[Vec<phasemag::gpu::StageTime>]) -> Vec<phasemag::gpu::StageTime> {
    let Some(first) = runs.first() else {
        return Vec::new();
    };
    first
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let mut v: Vec<f64> = runs.iter().filter_map(|r| r.get(k).map(|x| x.ms)).collect();
            v.sort_by(f64::total_cmp);
            phasemag::gpu::StageTime {
                stage: s.stage.clone(),
                ms: v[v.len() / 2],
            }
        })
        .collect()
}

/// How `bench` runs.
struct BenchMode {
    plan: Option<PlanArg>,
    model_only: bool,
    time_dispatches: bool,
    engine: EngineArgs,
}

fn model_json(plan: &phasemag::magnify::MagnifyPlan) -> serde_json::Value {
    serde_json::json!({
        "model_bytes_per_frame": plan.model.bytes_per_frame,
        "model_dispatches_per_frame": plan.model.dispatches_per_frame,
        "model_stages": plan.model.stages.iter().map(|s| serde_json::json!({
            "stage": s.stage,
            "bytes": s.traffic.total(),
            "bytes_read": s.traffic.read,
            "bytes_written": s.traffic.written,
            "dispatches": s.dispatches,
        })).collect::<Vec<_>>(),
        "model_device_bytes": plan.memory.total,
        "dataflows": plan.groups.iter().map(|g| g.dataflow).collect::<Vec<_>>(),
        "padded_grid": [plan.pad.padded_width, plan.pad.padded_height],
    })
}

fn print_model(plan: &phasemag::magnify::MagnifyPlan) {
    println!(
        "model: {:.3} GB per frame, {} dispatches, {:.1} MiB of device memory{}",
        plan.model.bytes_per_frame as f64 / 1e9,
        plan.model.dispatches_per_frame,
        plan.memory.total as f64 / 1048576.0,
        if plan.fast_padding {
            format!(
                " (padded to {}×{})",
                plan.pad.padded_width, plan.pad.padded_height
            )
        } else {
            String::new()
        }
    );
    for s in &plan.model.stages {
        println!(
            "  {:28} {:9.3} GB {:5} dispatches",
            s.stage,
            s.traffic.total() as f64 / 1e9,
            s.dispatches
        );
    }
}

#[allow(clippy::too_many_arguments)]
fn bench(
    width: usize,
    height: usize,
    frames: usize,
    pyramid: PyramidArg,
    orientations: Option<usize>,
    temporal: TemporalArg,
    order: usize,
    depth: Option<&str>,
    state_precision: PrecisionArg,
    mode: BenchMode,
    json: bool,
) -> Result<()> {
    use phasemag::magnify::Magnifier;
    if frames == 0 {
        return Err(Error::param("frames", "bench at least one frame"));
    }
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
    let mut p = MagnifyParams::new(10.0, (4.0, 6.0), 125.0);
    p.pyramid = PyramidSpec {
        kind: pyramid.into(),
        orientations,
        depth: parse_depth(depth)?,
        pad: Pad::default(),
    };
    p.state_precision = state_precision.into();
    p.temporal = match temporal {
        TemporalArg::Ideal => Temporal::Ideal,
        TemporalArg::Butterworth => Temporal::Butterworth { order },
    };
    // Warm-up + timed + 3 stage-timing frames (the ideal filter needs the clip length).
    let clip = (frames + 4).max(25);
    if let Some(class) = mode.plan {
        let limits = match class {
            PlanArg::Gpu => phasemag::gpu::DeviceLimits::gpu_profile(),
            PlanArg::Cpu => phasemag::gpu::DeviceLimits::cpu_profile(),
        };
        let mut config = mode.engine.config();
        config.fft = Some(mode.engine.fft_config(limits.class));
        let plan = phasemag::magnify::MagnifyPlan::new(height, width, &p, clip, &limits, &config)?;
        if json {
            let mut v = model_json(&plan);
            v["width"] = serde_json::json!(width);
            v["height"] = serde_json::json!(height);
            v["limits"] = serde_json::to_value(limits).expect("serialisable");
            print_json(&v);
        } else {
            println!("{width}×{height} {pyramid:?} {temporal:?}, planned for {class:?} limits");
            print_model(&plan);
        }
        return Ok(());
    }
    let gpu = open_gpu(phasemag::gpu::GpuOptions {
        time_dispatches: mode.time_dispatches,
        ..Default::default()
    })?;
    let fft = FftEngine::with_config(mode.engine.fft_config(gpu.class()));
    let plan = Magnifier::plan(&gpu, &fft, height, width, &p, clip, &mode.engine.config())?;
    if mode.model_only {
        if json {
            print_json(&model_json(&plan));
        } else {
            println!(
                "{width}×{height} {pyramid:?} {temporal:?} on {}",
                gpu.summary().adapter
            );
            print_model(&plan);
        }
        return Ok(());
    }
    let t0 = std::time::Instant::now();
    let mut mag = Magnifier::from_plan(&gpu, &fft, plan.clone(), None, true)?;
    let setup_s = t0.elapsed().as_secs_f64();
    save_pipelines(&gpu);
    mag.set_reference(&gpu, &distinct[0])?;
    if mag.needs_analysis() {
        for t in 0..clip {
            mag.analyse(&gpu, t, &distinct[t % distinct.len()])?;
        }
    }
    // Warm-up frame (first use of every pipeline), then the timed stream with frames in flight
    // as `magnify` keeps them (FRAMES_IN_FLIGHT, so upload and readback overlap GPU work),
    // then the per-stage GPU times as the median of three more frames (one frame's timestamps
    // can be disturbed by first use or by the host).
    mag.push(&gpu, 0, &distinct[0])?;
    let t1 = std::time::Instant::now();
    for t in 1..=frames {
        if mag.in_flight() >= phasemag::magnify::FRAMES_IN_FLIGHT {
            mag.collect(&gpu)?;
        }
        mag.submit(&gpu, t, &distinct[t % distinct.len()])?;
    }
    while mag.in_flight() > 0 {
        mag.collect(&gpu)?;
    }
    let secs = t1.elapsed().as_secs_f64();
    let mut runs = Vec::new();
    for t in frames + 1..=frames + 3 {
        runs.push(
            mag.push_timed(&gpu, t, &distinct[t % distinct.len()], true)?
                .1,
        );
    }
    let stages = median_stages(&runs);
    // Measured: every buffer created through `gpu` (magnifier, FFT scratch, staging); beside
    // it the plan's.
    let device = gpu.buffer_bytes().peak;
    let planned = plan.memory.total;
    let (kernels, pipeline_s) = gpu.pipeline_setup();
    let mut report = serde_json::json!({
        "adapter": gpu.summary().adapter,
        "width": width,
        "height": height,
        "frames": frames,
        "pyramid": format!("{pyramid:?}"),
        "temporal": format!("{temporal:?}"),
        "depth": p.pyramid.depth.to_string(),
        "state_precision": p.state_precision,
        "frames_per_s": frames as f64 / secs,
        "ms_per_frame": 1e3 * secs / frames as f64,
        "setup_s": setup_s,
        "gpu_ms_per_stage": stages,
        "device_bytes": device,
        "device_bytes_planned": planned,
        "host_peak_rss_kib": peak_rss_kib(),
        "kernels": kernels,
        "pipeline_setup_s": pipeline_s,
    });
    if let (Some(o), serde_json::Value::Object(m)) = (report.as_object_mut(), model_json(&plan)) {
        o.extend(m);
    }
    if json {
        print_json(&report);
    } else {
        println!(
            "{}×{} {:?} {:?} on {}: {:.3} frames/s ({:.1} ms/frame), setup {:.2} s",
            width,
            height,
            pyramid,
            temporal,
            gpu.summary().adapter,
            frames as f64 / secs,
            1e3 * secs / frames as f64,
            setup_s
        );
        for s in &stages {
            println!("  {:28} {:9.2} ms", s.stage, s.ms);
        }
        println!(
            "device memory {:.1} MiB (planned {:.1} MiB), host peak RSS {} KiB; {kernels} kernels built in {pipeline_s:.2} s",
            device as f64 / 1048576.0,
            planned as f64 / 1048576.0,
            peak_rss_kib()
                .map(|v| v.to_string())
                .unwrap_or_else(|| "?".into())
        );
        print_model(&plan);
    }
    Ok(())
}

fn shard(
    input: &Path,
    tasks: Option<usize>,
    task: Option<usize>,
    json: bool,
    limits: &Limits,
) -> Result<()> {
    let env = |k: &str| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.trim().parse::<usize>().ok())
    };
    let tasks = tasks
        .or_else(|| env("SLURM_ARRAY_TASK_COUNT"))
        .ok_or_else(|| Error::param("tasks", "give --tasks N (or run inside a Slurm job array)"))?;
    let task = task.or_else(|| env("SLURM_ARRAY_TASK_ID"));
    let frames = video::probe(input, limits)?.frames;
    let ranges = phasemag::util::shard_ranges(frames, tasks)?;
    match task {
        Some(k) => {
            let r = ranges
                .get(k)
                .ok_or_else(|| Error::param("task", format!("task {k} is outside 0..{tasks}")))?;
            if json {
                print_json(&serde_json::json!({"task": k, "start": r.start, "end": r.end}));
            } else {
                println!("{}..{}", r.start, r.end);
            }
        }
        None => {
            if json {
                let v: Vec<_> = ranges
                    .iter()
                    .enumerate()
                    .map(|(k, r)| serde_json::json!({"task": k, "start": r.start, "end": r.end}))
                    .collect();
                print_json(&v);
            } else {
                for r in &ranges {
                    println!("{}..{}", r.start, r.end);
                }
            }
        }
    }
    Ok(())
}

fn print_json<T: serde::Serialize>(v: &T) {
    use std::io::Write;
    // A closed pipe (`| head`) is not an error worth a panic.
    let _ = writeln!(
        std::io::stdout(),
        "{}",
        serde_json::to_string_pretty(v).expect("serialisable")
    );
}

fn info(json: bool) -> Result<()> {
    let gpu = open_gpu(Default::default())?;
    let s = gpu.summary();
    if json {
        print_json(s);
    } else {
        println!("adapter:      {}", s.adapter);
        println!("backend:      {}", s.backend);
        println!("device type:  {}", s.device_type);
        println!("driver:       {}", s.driver);
        println!("max buffer:   {} bytes", s.max_buffer_size);
        println!(
            "max storage binding: {} bytes",
            s.max_storage_buffer_binding_size
        );
        println!(
            "workgroup memory:    {} bytes",
            s.max_compute_workgroup_storage_size
        );
        println!(
            "workgroup invocations: {}",
            s.max_compute_invocations_per_workgroup
        );
        println!("timestamps:   {}", s.timestamps);
        println!("shader f16:   {}", s.shader_f16);
        println!("pipeline cache: {}", s.pipeline_cache);
    }
    Ok(())
}

fn magnify(
    input: &Path,
    output: &Path,
    args: &MagnifyArgs,
    denoise: &DenoiseOpts,
    limits: &Limits,
) -> Result<()> {
    let method = denoise.method(args.denoise)?;
    let mut src = video::open(input, limits)?;
    let info = src.info().clone();
    let params = args.params(info.fps)?;
    if info.frames == 0 {
        return Err(Error::input(input, "the recording has no frames"));
    }
    let gpu = open_gpu(Default::default())?;
    let est = phasemag::magnify::Magnifier::memory_estimate(
        info.height,
        info.width,
        &params,
        info.frames,
    )?;
    eprintln!(
        "phasemag: {}×{}, {} frames at {} fps on {}; device memory {:.0} MiB (temporal state {:.0} MiB)",
        info.width,
        info.height,
        info.frames,
        params.fps,
        gpu.summary().adapter,
        est.total as f64 / 1048576.0,
        est.temporal_state as f64 / 1048576.0
    );
    let fft = FftEngine::new(&gpu);
    let range = args.frames.clone().unwrap_or(0..info.frames);
    let mut sink = create_sink(
        output,
        &SinkOptions {
            format: None,
            fps: Some(params.fps),
            first_index: range.start,
        },
    )?;
    let times = magnify_range(
        &gpu,
        &fft,
        &params,
        &method,
        info.frames,
        range,
        args.warmup,
        |t| src.read_frame(t),
        |_, _, f| sink.write_frame(&f),
    )?;
    sink.finish()?;
    save_pipelines(&gpu);
    eprintln!(
        "phasemag: wrote {} in {:.1} s (set-up {:.1} s; decode {:.1} s, GPU {:.1} s, encode {:.1} s, overlapping)",
        output.display(),
        times.total_s,
        times.setup_s,
        times.decode_s,
        times.gpu_s,
        times.encode_s
    );
    Ok(())
}

fn denoise_cmd(
    input: &Path,
    output: &Path,
    kind: DenoiseArg,
    opts: &DenoiseOpts,
    limits: &Limits,
) -> Result<()> {
    let method = opts.method(kind)?;
    let mut src = video::open(input, limits)?;
    let info = src.info().clone();
    let gpu = open_gpu(Default::default())?;
    let d = phasemag::denoise::Denoiser::new(&gpu, info.height, info.width, &method)?;
    let n = info.width * info.height;
    let inp = gpu.buffer("denoise input", (n * 4) as u64)?;
    let out = gpu.buffer("denoise output", (n * 4) as u64)?;
    let bound = d.bind(&gpu, &inp, &out)?;
    let mut sink = create_sink(
        output,
        &SinkOptions {
            format: None,
            fps: info.fps,
            ..Default::default()
        },
    )?;
    let pb = phasemag::magnify::driver::progress(info.frames as u64, "denoising");
    let mut iters = Vec::new();
    for t in 0..info.frames {
        let f = src.read_frame(t)?;
        let (y, iq) = if f.channels == 3 {
            let [y, i, q] = phasemag::magnify::colour::rgb_to_yiq(&f.data);
            (y, Some((i, q)))
        } else {
            (f.data.clone(), None)
        };
        gpu.write(&inp, 0, &y);
        let rep = bound.run(&gpu)?;
        if let Some(i) = rep.iterations {
            iters.push(i);
        }
        let y2: Vec<f32> = gpu.read(&out, 0, n)?;
        let frame = match iq {
            Some((i, q)) => phasemag::Frame {
                width: f.width,
                height: f.height,
                channels: 3,
                data: phasemag::magnify::colour::yiq_to_rgb(&y2, &i, &q),
            },
            None => phasemag::Frame::grey(f.width, f.height, y2),
        };
        sink.write_frame(&frame)?;
        pb.inc(1);
    }
    pb.finish_and_clear();
    sink.finish()?;
    if !iters.is_empty() {
        eprintln!(
            "phasemag: TVD iterations per frame: min {}, max {}",
            iters.iter().min().unwrap_or(&0),
            iters.iter().max().unwrap_or(&0)
        );
    }
    eprintln!("phasemag: wrote {}", output.display());
    Ok(())
}

fn probe(input: &Path, json: bool, limits: &Limits) -> Result<()> {
    let i = video::probe(input, limits)?;
    if json {
        print_json(&i);
        return Ok(());
    }
    let opt = |v: Option<f64>| {
        v.map(|x| format!("{x}"))
            .unwrap_or_else(|| "unknown".into())
    };
    println!("format:         {}", i.format);
    println!(
        "size:           {}×{} px, {} channel(s)",
        i.width, i.height, i.channels
    );
    println!("frames:         {}", i.frames);
    println!("record rate:    {} fps", opt(i.record_fps));
    println!(
        "effective rate: {} fps (save step {})",
        opt(i.fps),
        i.save_step
    );
    println!(
        "bits:           {} stored, {} effective{}",
        i.storage_bits,
        i.effective_bits,
        i.effective_side
            .as_ref()
            .map(|s| format!(" ({s})"))
            .unwrap_or_default()
    );
    if let Some(c) = &i.camera {
        println!("camera:         {c}");
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn track(
    input: &Path,
    method: TrackMethod,
    roi: Option<&str>,
    reference: usize,
    fps: Option<f64>,
    mm_per_px: Option<f64>,
    centroid: CentroidOptions,
    output: &Path,
    json: bool,
    limits: &Limits,
) -> Result<()> {
    let mut src = video::open(input, limits)?;
    let info = src.info().clone();
    if reference >= info.frames {
        return Err(Error::param(
            "reference-frame",
            format!("{reference} is outside the {}-frame recording", info.frames),
        ));
    }
    if let Some(c) = mm_per_px {
        if !(c.is_finite() && c > 0.0) {
            return Err(Error::param("mm-per-px", format!("must be > 0, got {c}")));
        }
    }
    let fps = fps.or(info.fps).ok_or_else(|| {
        Error::param(
            "fps",
            "the input carries no frame rate; give --fps (frames/s)",
        )
    })?;
    let roi = roi.map(Roi::parse).transpose()?;
    if let Some(r) = roi {
        r.validate(info.width, info.height)?;
    }
    let ref_frame = src.read_frame(reference)?;
    let gpu_holder;
    let fft_holder;
    let mut tracker: Box<dyn Tracker + '_> = match method {
        TrackMethod::Centroid => Box::new(CentroidTracker::new(
            &ref_frame,
            CentroidOptions { roi, ..centroid },
        )?),
        TrackMethod::Klt => Box::new(KltTracker::new(
            &ref_frame,
            KltOptions {
                roi,
                ..KltOptions::default()
            },
        )?),
        TrackMethod::Phase => {
            gpu_holder = open_gpu(Default::default())?;
            fft_holder = FftEngine::new(&gpu_holder);
            Box::new(PhaseTracker::new(
                &gpu_holder,
                &fft_holder,
                &ref_frame,
                PhaseOptions {
                    roi,
                    ..PhaseOptions::default()
                },
            )?)
        }
    };
    let mut result = TrackResult::new(tracker.name(), reference, roi);
    let pb = phasemag::magnify::driver::progress(info.frames as u64, "tracking");
    for t in 0..info.frames {
        let f = src.read_frame(t)?;
        let d = tracker.track(&f)?;
        result.push(d, tracker.features_used());
        pb.inc(1);
    }
    pb.finish_and_clear();
    let times = metrics::frame_times(info.frames, fps);
    phasemag::track::write_csv(output, &result, &times, mm_per_px)?;
    let (px, py) = result.peak_to_peak();
    let summary = serde_json::json!({
        "method": result.method,
        "frames": info.frames,
        "fps": fps,
        "roi": roi,
        "reference_frame": reference,
        "p2p_x_px": px,
        "p2p_y_px": py,
        "p2p_x_mm": mm_per_px.map(|c| c * px),
        "p2p_y_mm": mm_per_px.map(|c| c * py),
        "features_used_min": result.min_features_used(),
        "csv": output,
    });
    if json {
        print_json(&summary);
    } else {
        println!(
            "{} over {} frames: peak-to-peak x {px:.4} px, y {py:.4} px{}",
            result.method,
            info.frames,
            mm_per_px
                .map(|c| format!(" ({:.4} mm, {:.4} mm)", c * px, c * py))
                .unwrap_or_default()
        );
        println!(
            "features used (min over frames): {}",
            result.min_features_used()
        );
        println!("wrote {}", output.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    // The Vulkan loader's window-system probing prints a warning to stderr when
    // XDG_RUNTIME_DIR is unset; we are headless, so point it at the temp dir. Done before any
    // thread exists.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    // llvmpipe (lavapipe) spreads each dispatch's workgroups over LP_NUM_THREADS threads, one
    // per core by default; with twice as many the end of each dispatch balances better when the
    // host takes a core away for a while (1000×500 bench on this shared 2-core VM: 1.40-1.61
    // → 1.50-1.86 frames/s). Only llvmpipe reads it; a value the user set wins.
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        std::env::set_var("LP_NUM_THREADS", (2 * cores).to_string());
    }
    let cli = Cli::parse();
    let _ = PIPELINE_CACHE.set(!cli.no_pipeline_cache);
    let r = match cli.command {
        Command::Info { json } => info(json),
        Command::Magnify {
            input,
            output,
            args,
            denoise,
            limits,
        } => magnify(&input, &output, &args, &denoise, &limits.limits()),
        Command::Denoise {
            input,
            output,
            method,
            opts,
            limits,
        } => denoise_cmd(&input, &output, method, &opts, &limits.limits()),
        Command::Probe {
            input,
            json,
            limits,
        } => probe(&input, json, &limits.limits()),
        Command::Convert {
            input,
            output,
            frames,
            limits,
        } => video::convert(&input, &output, frames, &limits.limits()).map(|n| {
            eprintln!("phasemag: converted {n} frames to {}", output.display());
        }),
        Command::Synth {
            out_dir,
            width,
            height,
            box_size,
            p2p,
            freq,
            fps,
            frames,
            direction,
            bit_depth,
            noise,
            seed,
            texture,
            alpha,
        } => {
            let p = SynthParams {
                width,
                height,
                box_size,
                p2p,
                freq,
                fps,
                frames,
                direction: match direction {
                    DirectionArg::X => synth::Direction::X,
                    DirectionArg::Y => synth::Direction::Y,
                    DirectionArg::Xy => synth::Direction::XY,
                },
                bit_depth,
                noise,
                seed,
                texture,
                alpha,
            };
            synth::write_synth(&out_dir, &p).map(|d| {
                eprintln!("phasemag: wrote {}", d.display());
            })
        }
        Command::Track {
            input,
            method,
            roi,
            reference_frame,
            fps,
            mm_per_px,
            threshold,
            polarity,
            weighted,
            output,
            json,
            limits,
        } => {
            let centroid = CentroidOptions {
                threshold: threshold.map(ThresholdMode::Fixed).unwrap_or(ThresholdMode::Otsu),
                polarity: match polarity {
                    PolarityArg::Dark => Polarity::Dark,
                    PolarityArg::Bright => Polarity::Bright,
                    PolarityArg::Auto => Polarity::Auto,
                },
                weighted,
                ..CentroidOptions::default()
            };
            track(
                &input,
                method,
                roi.as_deref(),
                reference_frame,
                fps,
                mm_per_px,
                centroid,
                &output,
                json,
                &limits.limits(),
            )
        }
        Command::Bound {
            wavelength,
            p2p,
            epsilon,
            json,
        } => metrics::magnification_bound(wavelength, p2p, epsilon).map(|b| {
            if json {
                print_json(&b);
            } else {
                println!(
                    "α bound (Eq. 19): α < λ'/(2δ') = {:.4}\nα_max (Eq. 20, ε = {}): {:.4}",
                    b.alpha_bound, b.epsilon, b.alpha_max
                );
            }
        }),
        Command::GaborError {
            sigma,
            omega0,
            points,
            shifts,
            output,
        } => gabor_error(sigma, omega0, points, &shifts, &output),
        Command::Sweep(a) => sweep(&a),
        Command::Bench {
            width,
            height,
            frames,
            pyramid,
            orientations,
            temporal,
            order,
            depth,
            state_precision,
            plan,
            model_only,
            time_dispatches,
            engine,
            json,
        } => bench(
            width,
            height,
            frames,
            pyramid,
            orientations,
            temporal,
            order,
            depth.as_deref(),
            state_precision,
            BenchMode {
                plan,
                model_only,
                time_dispatches,
                engine,
            },
            json,
        ),
        Command::Shard {
            input,
            tasks,
            task,
            json,
            limits,
        } => shard(&input, tasks, task, json, &limits.limits()),
        Command::Compare {
            track,
            reference,
            alpha,
            mm_per_px,
            json,
        } => phasemag::track::compare(&track, &reference, alpha, mm_per_px).map(|c| {
            if json {
                print_json(&c);
            } else {
                println!(
                    "axis {}: measured p2p {:.4} px, expected (1+α)δ' {:.4} px (δ' {:.4} px)\nerror {:.2} %, TRAC {:.4}, ψ {:.4} over {} samples",
                    c.axis, c.measured_p2p_px, c.expected_p2p_px, c.reference_p2p_px, c.error_pct, c.trac, c.psi, c.samples
                );
            }
        }),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            print_error(&e);
            ExitCode::FAILURE
        }
    }
}

fn gabor_error(sigma: f64, omega0: f64, points: usize, shifts: &str, output: &Path) -> Result<()> {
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
    let shifts = metrics::gabor::shift_range(parts[0], parts[1], parts[2])?;
    let pts = metrics::gabor::centred_points(points, 1.0);
    let rows = metrics::gabor::gabor_sweep(sigma, omega0, &pts, &shifts);
    let mut csv = String::from("shift_px,l1_error\n");
    for (d, e) in &rows {
        csv.push_str(&format!("{d},{e}\n"));
    }
    phasemag::util::write_atomic(output, csv.as_bytes())?;
    let png = output.with_extension("png");
    let tmp = png.with_extension("partial.png");
    use phasemag::study::plots::{line_plot, Series, Style};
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
    eprintln!("phasemag: wrote {} and {}", output.display(), png.display());
    Ok(())
}

fn print_error(e: &dyn std::error::Error) {
    let mut msg = format!("error: {e}");
    let mut src = e.source();
    while let Some(s) = src {
        msg.push_str(&format!(": {s}"));
        src = s.source();
    }
    eprintln!("{msg}");
}
