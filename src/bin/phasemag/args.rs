//! The command line's arguments (clap structs) and their conversion into library types.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use phasemag::denoise::{Denoise, TvdParams, WienerParams};
use phasemag::error::Result;
use phasemag::magnify::{Dataflow, EngineConfig, MagnifyParams, StatePrecision, Temporal};
use phasemag::pyramid::{Depth, Pad, PadMode, Pyramid, PyramidSpec};
use phasemag::video::Limits;

/// Quantitative phase-based motion magnification on the GPU.
#[derive(Parser, Debug)]
#[command(name = "phasemag", version, about, long_about = None)]
pub struct Cli {
    /// Do not keep compiled GPU pipelines between runs (default: cached under
    /// $XDG_CACHE_HOME/phasemag or ~/.cache/phasemag, where the adapter supports it).
    #[arg(long, global = true)]
    pub no_pipeline_cache: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Args, Debug, Clone)]
pub struct InputLimits {
    /// Largest frame a header may claim, in pixels (protects against lying headers).
    #[arg(long, default_value_t = 64 * 1024 * 1024, help_heading = "Input")]
    pub max_frame_pixels: usize,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
pub enum TemporalArg {
    /// Exact DFT mask over the whole clip (two passes over the input).
    Ideal,
    /// Streaming causal Butterworth band-pass (constant memory).
    Butterworth,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
pub enum DenoiseArg {
    None,
    Wiener,
    Tvd,
}

#[derive(Copy, Clone, Debug, ValueEnum, PartialEq)]
pub enum AxisArg {
    X,
    Y,
}

/// The filter bank and its geometry (magnify, sweep, bench).
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Pyramid")]
pub struct PyramidArgs {
    /// Filter bank.
    #[arg(long, value_enum, default_value = "half-octave")]
    pub pyramid: Pyramid,
    /// Orientations K (2..16; default 4 for octave, 8 otherwise).
    #[arg(long)]
    pub orientations: Option<usize>,
    /// Pyramid height in octaves: auto (default: the reference rule floor(log2(min(H, W))) − 2
    /// plus 2, capped at the deepest with support; chosen by measurement, see docs/fidelity.md), ref (the
    /// reference rule), max (deepest with support), a number, or +N (N octaves over ref; pad
    /// small frames for room).
    #[arg(long, visible_alias = "levels")]
    pub depth: Option<String>,
    /// Pad frames before the pyramid: reflect (half-sample mirror), zero, or none (the
    /// reference method); cropped back on output.
    #[arg(long, default_value = "none")]
    pub pad: String,
    /// Margin per side in px (default: 16 px, or more so the padded frame's reference depth
    /// holds the requested --depth, then the next FFT-friendly size).
    #[arg(long)]
    pub pad_px: Option<usize>,
}

/// The temporal band and filter (magnify, sweep).
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Magnification")]
pub struct TemporalArgs {
    /// Frame rate in frames/s (default: the input's own, e.g. meta.json or the camera header).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Amplitude-weighted phase blur σ in pixels of each band (0 = off, at most 1000).
    #[arg(long, default_value_t = 0.0)]
    pub sigma: f64,
    /// Temporal filter.
    #[arg(long, value_enum, default_value = "ideal")]
    pub temporal: TemporalArg,
    /// Butterworth prototype order N (1..10).
    #[arg(long, default_value_t = 2)]
    pub order: usize,
}

/// The Lagrangian method's displacement field (magnify, sweep).
#[derive(Args, Debug, Clone)]
#[command(next_help_heading = "Lagrangian field")]
pub struct FieldArgs {
    /// Lagrangian: grid step between displacement-field nodes, px (1 = every pixel; the
    /// field is bilinear between nodes).
    #[arg(long, default_value_t = 8)]
    pub field_step: usize,
    /// Lagrangian: half-width of each node's phase window, px.
    #[arg(long, default_value_t = 16.0)]
    pub field_radius: f64,
}

impl FieldArgs {
    pub fn spec(&self) -> phasemag::lagrangian::FieldSpec {
        phasemag::lagrangian::FieldSpec {
            step_px: self.field_step,
            radius_px: self.field_radius,
        }
    }

    /// The magnification method by name.
    pub fn magnification(&self, name: &str) -> Result<phasemag::magnify::Magnification> {
        use phasemag::magnify::Magnification;
        match name.trim() {
            "eulerian" => Ok(Magnification::Eulerian),
            "lagrangian" => Ok(Magnification::Lagrangian(self.spec())),
            other => Err(phasemag::Error::param(
                "magnification",
                format!("{other:?} is not a method: use eulerian or lagrangian"),
            )),
        }
    }
}

/// How the engine runs (defaults: chosen by the plan for the adapter).
#[derive(Args, Debug, Clone, Default)]
#[command(next_help_heading = "Engine")]
pub struct EngineArgs {
    /// FFT execution for rows and columns (default: workgroup on GPUs, passes on CPU adapters).
    #[arg(long, value_enum)]
    pub fft_execution: Option<phasemag::fft::Execution>,
    /// Dataflow of every band group that can run it (default: round-trip on GPUs, fused on
    /// CPU adapters; separate with several α or a phase blur, so always in `sweep`). The ideal
    /// filter's synthesis from kept coefficients has no build to fuse with and runs fused
    /// whatever is asked, except separate, which keeps none; --no-coefficient-cache lets
    /// round-trip run there.
    #[arg(long, value_enum)]
    pub dataflow: Option<Dataflow>,
    /// Keep frame sizes with prime factors above 7 unpadded (Bluestein transforms; default:
    /// reflect-pad them to the next 7-smooth size when that is cheaper, output cropped back).
    #[arg(long)]
    pub no_fast_padding: bool,
    /// Rebuild the pyramid in the ideal filter's second pass instead of keeping every frame's
    /// coefficients from the first (default: keep them where they fit --max-state-mib).
    #[arg(long)]
    pub no_coefficient_cache: bool,
    /// Where the band load and the collapse's accumulate get the filters' gains: computed in
    /// the kernel (default on GPUs; no filter read, 4 bytes less per element) or stored
    /// (default on CPU adapters, and wherever a Bluestein frame size's collapse needs the
    /// separate accumulate kernel, which reads them; `bench` prints which ran).
    #[arg(long, value_enum)]
    pub filters: Option<phasemag::pyramid::gpu::FilterSource>,
    /// Band crops in the spectrum: one-sided (the bands of the largest levels on the bounding
    /// boxes of their own supports, about 0.7 of their coefficients; by default only levels of
    /// at least 2^19 coefficients, so frames below about 500×250 keep symmetric crops; named,
    /// at any size) or symmetric
    /// about DC (the reference method's; also whenever --sigma > 0, whose σ is in those
    /// crops' band pixels).
    #[arg(long, value_enum)]
    pub crops: Option<phasemag::pyramid::Crops>,
}

#[derive(Args, Debug, Clone)]
pub struct MagnifyArgs {
    /// Magnification factor α (≥ 0).
    #[arg(long, allow_negative_numbers = true, help_heading = "Magnification")]
    pub alpha: f64,
    /// Temporal pass band "FL,FH" in Hz, inside (0, fps/2).
    #[arg(long, value_parser = parse_pair, help_heading = "Magnification")]
    pub band: (f64, f64),
    #[command(flatten)]
    pub temporal: TemporalArgs,
    /// Eulerian (the paper's: amplify the sub-band phase) or lagrangian (measure the
    /// displacement field and move the content by α times its band-passed part).
    #[arg(long, default_value = "eulerian", help_heading = "Magnification")]
    pub magnification: String,
    #[command(flatten)]
    pub field: FieldArgs,
    #[command(flatten)]
    pub pyramid: PyramidArgs,
    /// Keep the high-pass residual (the reference method drops it).
    #[arg(long, help_heading = "Pyramid")]
    pub keep_highpass: bool,
    /// Attenuate other frequencies (remove out-of-band motion).
    #[arg(long, help_heading = "Magnification")]
    pub attenuate: bool,
    /// Reference frame index for the phase difference (`--reference` is the old name,
    /// deprecated).
    #[arg(
        long,
        alias = "reference",
        default_value_t = 0,
        help_heading = "Magnification"
    )]
    pub reference_frame: usize,
    /// Enhance each magnified frame on the GPU: none, wiener (15×15) or tvd (λ = 0.2).
    #[arg(long, value_enum, default_value = "none", help_heading = "Enhancement")]
    pub denoise: DenoiseArg,
    /// Process only frames [A, B) (0-based), e.g. one shard of a long recording; output frames
    /// keep their global numbers.
    #[arg(long, value_parser = parse_range, help_heading = "Sharding")]
    pub frames: Option<std::ops::Range<usize>>,
    /// Butterworth: frames before A run through the filter first (outputs discarded) so its
    /// state settles; at least a few settling times of the filter.
    #[arg(long, default_value_t = 0, help_heading = "Sharding")]
    pub warmup: usize,
    /// Device memory the ideal filter's state may use, MiB; beyond it the clip is processed in
    /// several passes over band groups with partial frames summed on the host.
    #[arg(long, default_value_t = 2048, help_heading = "Magnification")]
    pub max_state_mib: u64,
    /// Storage of the Butterworth filter state on the GPU: f32, or f16 (half the memory and
    /// traffic; docs/performance.md has its measured cost and accuracy).
    #[arg(
        long,
        value_enum,
        default_value = "f32",
        help_heading = "Magnification"
    )]
    pub state_precision: StatePrecision,
    #[command(flatten)]
    pub engine: EngineArgs,
}

#[derive(Args, Debug, Clone)]
pub struct DenoiseOpts {
    /// Wiener window "M,N" in pixels (odd sides).
    #[arg(long, default_value = "15,15", help_heading = "Enhancement")]
    pub window: String,
    /// Wiener noise power ν² on the [0, 1] intensity scale (default: mean local variance).
    #[arg(long, help_heading = "Enhancement")]
    pub noise: Option<f64>,
    /// TVD regularisation λ (> 0; smaller smooths more).
    #[arg(
        long,
        default_value_t = 0.2,
        allow_negative_numbers = true,
        help_heading = "Enhancement"
    )]
    pub lambda: f64,
    /// TVD stop: relative change of the energy between checks.
    #[arg(
        long,
        default_value_t = 1e-4,
        allow_negative_numbers = true,
        help_heading = "Enhancement"
    )]
    pub tol: f64,
    /// TVD iteration limit.
    #[arg(long, default_value_t = 300, help_heading = "Enhancement")]
    pub max_iter: usize,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Show the GPU adapter phasemag would use and its limits.
    Info {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Magnify the motion in a band of temporal frequencies.
    Magnify(Box<MagnifyCmd>),
    /// Enhance a recording frame by frame: 2-D Wiener filter or total-variation denoising.
    Denoise(Box<DenoiseCmd>),
    /// Print what a reader knows about a recording.
    Probe(ProbeCmd),
    /// Convert between recording formats.
    Convert(ConvertCmd),
    /// Write the synthetic test video of Table 1 (a dark square moving sinusoidally).
    Synth(Box<SynthArgs>),
    /// Track the motion of a region of interest; CSV of frame,time_s,dx_px,dy_px.
    Track(Box<TrackArgs>),
    /// The bound on α (Eq. 19) and α_max with restriction factor ε (Eq. 20).
    Bound(BoundCmd),
    /// L1 error of a shifted Gabor wavelet against a true shift (Eq. 7, Fig. 4b).
    GaborError(GaborCmd),
    /// The α sweep: magnify, enhance, track and report how magnified motion relates to true
    /// motion (tables, plots, report.md). Without INPUT: the Table 1 synthetic, in memory.
    Sweep(Box<SweepArgs>),
    /// Magnification throughput on synthetic frames: frames/s, GPU ms per stage, device memory,
    /// host peak RSS, and the plan's traffic model.
    Bench(Box<BenchArgs>),
    /// Frame ranges for N tasks of a job array (or this task's own range from
    /// SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT), for `magnify --frames A..B --warmup W`.
    Shard(ShardCmd),
    /// Error, TRAC and ψ of a tracked history against a reference history (e.g. an LVDT).
    Compare(CompareCmd),
    /// Vibration modes from video: full-field phase displacement, motion spectrum and bands to
    /// magnify, FDD/EFDD modal identification, pictures, report.html and UFF export.
    Modes(Box<ModesCmd>),
    /// Write the cantilever synthetic for modal analysis (a bright bar on a textured background
    /// vibrating in three bending modes driven by white noise).
    SynthCantilever(SynthCantileverArgs),
}

#[derive(Args, Debug)]
pub struct ModesCmd {
    /// Input recording: image directory, .cih/.cihx, .cine or a video file.
    pub input: PathBuf,
    /// Output directory (created; appears complete or not at all).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Region of interest "x,y,w,h" in px, covered by the grid (default: the whole frame; not
    /// with --points).
    #[arg(long)]
    pub roi: Option<String>,
    /// Grid step in px; also each point's window half-width.
    #[arg(long, default_value_t = 8, conflicts_with = "points")]
    pub grid: usize,
    /// Points to measure instead of a grid: a CSV with columns x_px,y_px (px), as the
    /// points.csv this command writes.
    #[arg(long)]
    pub points: Option<PathBuf>,
    /// Displacement components analysed.
    #[arg(long, value_enum, default_value = "both")]
    pub axis: phasemag::modes::Axis,
    /// Pyramid level of the measurement, 0 = finest (default: from the structure's scale).
    #[arg(long)]
    pub level: Option<usize>,
    /// Band analysed "FL,FH" in Hz (default: two lines above 0 up to Nyquist).
    #[arg(long)]
    pub band: Option<String>,
    /// Most modes reported.
    #[arg(long, default_value_t = 10)]
    pub max_modes: usize,
    /// Welch segment in frames (default: min(512, the largest power of two ≤ frames/4)).
    #[arg(long)]
    pub segment: Option<usize>,
    /// Calibration in mm per px (UFF geometry and displacements in mm).
    #[arg(long)]
    pub mm_per_px: Option<f64>,
    /// Frame rate in frames/s (default: the input's own).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Reference frame index.
    #[arg(long, default_value_t = 0)]
    pub reference_frame: usize,
    /// Skip the animated GIF per mode.
    #[arg(long)]
    pub no_gifs: bool,
    /// Also magnify the recording once per mode (magnified_mode_N/, 16-bit PNG frames; band
    /// around the mode, α from the Eq. 20 bound with ε = 0.5).
    #[arg(long)]
    pub magnify_modes: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub limits: InputLimits,
}

#[derive(Args, Debug)]
pub struct SynthCantileverArgs {
    /// Output directory (16-bit PNG frames, truth.csv, meta.json).
    pub out_dir: PathBuf,
    /// Number of frames.
    #[arg(long, default_value_t = 2000)]
    pub frames: usize,
    /// Camera noise σ in grey levels of 16 bits.
    #[arg(long, default_value_t = 60.0)]
    pub noise: f64,
    /// Seed of the modal forces and the noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

#[derive(Args, Debug)]
pub struct MagnifyCmd {
    /// Input recording: image directory, .cih/.cihx, .cine or a video file.
    pub input: PathBuf,
    /// Output: a directory (16-bit PNG frames), .mp4 (H.264), .mkv (FFV1) or .gif.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Continue an interrupted run of this same command from its staging folder
    /// (.NAME.partial) at the last complete frame; image-sequence outputs only.
    #[arg(long)]
    pub resume: bool,
    #[command(flatten)]
    pub args: MagnifyArgs,
    #[command(flatten)]
    pub denoise: DenoiseOpts,
    #[command(flatten)]
    pub limits: InputLimits,
}

#[derive(Args, Debug)]
pub struct DenoiseCmd {
    /// Input recording.
    pub input: PathBuf,
    /// Output (directory of 16-bit PNG frames, .mp4 or .mkv).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Method.
    #[arg(long, value_enum)]
    pub method: DenoiseArg,
    #[command(flatten)]
    pub opts: DenoiseOpts,
    #[command(flatten)]
    pub limits: InputLimits,
}

#[derive(Args, Debug)]
pub struct ProbeCmd {
    /// Input recording.
    pub input: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub limits: InputLimits,
}

#[derive(Args, Debug)]
pub struct ConvertCmd {
    /// Input recording.
    pub input: PathBuf,
    /// Output: directory (PNG), directory ending in .tif (TIFF), .mp4 or .mkv.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Frames [A, B) to convert (0-based).
    #[arg(long, value_parser = parse_range)]
    pub frames: Option<std::ops::Range<usize>>,
    #[command(flatten)]
    pub limits: InputLimits,
}

#[derive(Args, Debug)]
pub struct BoundCmd {
    /// Spatial wavelength λ', px (the paper uses the ROI width).
    #[arg(long)]
    pub wavelength: f64,
    /// Peak-to-peak original displacement δ', px.
    #[arg(long)]
    pub p2p: f64,
    /// Restriction factor ε.
    #[arg(long, default_value_t = 1.0)]
    pub epsilon: f64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct GaborCmd {
    /// Gaussian width σ, px.
    #[arg(long)]
    pub sigma: f64,
    /// Centre frequency ω₀, cycles/px.
    #[arg(long)]
    pub omega0: f64,
    /// Sample points.
    #[arg(long, default_value_t = 201)]
    pub points: usize,
    /// Shifts "A:B:STEP", px.
    #[arg(long, default_value = "0:3.14159:0.05")]
    pub shifts: String,
    /// Output CSV (a PNG plot is written beside it).
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Args, Debug)]
pub struct ShardCmd {
    /// Input recording.
    pub input: PathBuf,
    /// Number of tasks (default: SLURM_ARRAY_TASK_COUNT).
    #[arg(long)]
    pub tasks: Option<usize>,
    /// Print only this task's range (default: SLURM_ARRAY_TASK_ID when set).
    #[arg(long)]
    pub task: Option<usize>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub limits: InputLimits,
}

#[derive(Args, Debug)]
pub struct CompareCmd {
    /// Track CSV written by `phasemag track`.
    pub track: PathBuf,
    /// Reference CSV with time_s and displacement_px (or displacement_mm with --mm-per-px).
    #[arg(long)]
    pub reference: PathBuf,
    /// Magnification factor of the tracked video (expected = (1+α)·reference).
    #[arg(long, default_value_t = 0.0)]
    pub alpha: f64,
    /// Calibration, mm per pixel (needed for a reference in mm).
    #[arg(long)]
    pub mm_per_px: Option<f64>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Output directory (PNG frames, truth.csv, meta.json).
    pub out_dir: PathBuf,
    /// Frame width, px.
    #[arg(long, default_value_t = 1000)]
    pub width: usize,
    /// Frame height, px.
    #[arg(long, default_value_t = 500)]
    pub height: usize,
    /// Side of the square, px.
    #[arg(long = "box", default_value_t = 220.0)]
    pub box_size: f64,
    /// Peak-to-peak displacement, px.
    #[arg(long, default_value_t = 5.8)]
    pub p2p: f64,
    /// Motion frequency, Hz.
    #[arg(long, default_value_t = 5.0)]
    pub freq: f64,
    /// Sampling rate, frames/s.
    #[arg(long, default_value_t = 125.0)]
    pub fps: f64,
    /// Number of frames.
    #[arg(long, default_value_t = 125)]
    pub frames: usize,
    /// Direction of motion.
    #[arg(long, value_enum, default_value = "x")]
    pub direction: phasemag::video::synth::Direction,
    /// Output bit depth (8 or 16).
    #[arg(long, default_value_t = 16)]
    pub bit_depth: u32,
    /// Gaussian noise σ in grey levels of the output bit depth.
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Noise seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A textured object instead of a flat one.
    #[arg(long)]
    pub texture: bool,
    /// A textured, static background instead of a flat one.
    #[arg(long)]
    pub background_texture: bool,
    /// Also render the ideal magnified video, motion (1+α)·δ(t).
    #[arg(long)]
    pub alpha: Option<f64>,
}

#[derive(Args, Debug)]
pub struct TrackArgs {
    /// Input recording.
    pub input: PathBuf,
    /// Tracker.
    #[arg(long, value_enum, default_value = "klt")]
    pub method: phasemag::track::TrackerKind,
    /// Region of interest "x,y,w,h" in pixels (default: the whole frame).
    #[arg(long)]
    pub roi: Option<String>,
    /// Reference frame index.
    #[arg(long, default_value_t = 0)]
    pub reference_frame: usize,
    /// Frame rate, frames/s (default: the input's own).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Calibration, mm per pixel (adds dx_mm, dy_mm).
    #[arg(long)]
    pub mm_per_px: Option<f64>,
    /// Centroid: fixed threshold on the [0, 1] intensity scale (default Otsu per frame).
    #[arg(long)]
    pub threshold: Option<f32>,
    /// Centroid: object polarity.
    #[arg(long, value_enum, default_value = "auto")]
    pub polarity: phasemag::track::centroid::Polarity,
    /// Centroid: intensity-weighted instead of binary.
    #[arg(long)]
    pub weighted: bool,
    /// Output CSV.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub limits: InputLimits,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Frame width, px.
    #[arg(long, default_value_t = 1000)]
    pub width: usize,
    /// Frame height, px.
    #[arg(long, default_value_t = 500)]
    pub height: usize,
    /// Frames to process (timed).
    #[arg(long, default_value_t = 8)]
    pub frames: usize,
    #[command(flatten)]
    pub pyramid: PyramidArgs,
    /// Temporal filter.
    #[arg(long, value_enum, default_value = "butterworth")]
    pub temporal: TemporalArg,
    /// Butterworth order.
    #[arg(long, default_value_t = 2)]
    pub order: usize,
    /// Storage of the Butterworth state: f32 or f16.
    #[arg(long, value_enum, default_value = "f32")]
    pub state_precision: StatePrecision,
    /// Model this adapter class (the plan's traffic and dispatch model) instead of the adapter
    /// here; with it no frames run.
    #[arg(long, value_enum)]
    pub plan: Option<phasemag::gpu::AdapterClass>,
    /// Print the plan's model only; run no frames.
    #[arg(long)]
    pub model_only: bool,
    /// Time every dispatch on its own (GPU ms per kernel; costs time itself).
    #[arg(long)]
    pub time_dispatches: bool,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Input recording (default: the built-in Table 1 synthetic).
    pub input: Option<PathBuf>,
    /// Report directory.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Magnification factors: "A:B:STEP" or a list "0,2,4".
    #[arg(long, default_value = "0:12:1", help_heading = "Sweep")]
    pub alphas: String,
    /// Temporal pass band "FL,FH", Hz.
    #[arg(long, value_parser = parse_pair, default_value = "4,6", help_heading = "Sweep")]
    pub band: (f64, f64),
    #[command(flatten)]
    pub temporal: TemporalArgs,
    /// Magnification methods to compare, a list of eulerian, lagrangian (every table and
    /// figure by method).
    #[arg(long, default_value = "eulerian", help_heading = "Sweep")]
    pub magnifications: String,
    #[command(flatten)]
    pub field: FieldArgs,
    #[command(flatten)]
    pub pyramid: PyramidArgs,
    /// Fidelity study: filter banks to compare, e.g. "octave,half-octave" (the first is the
    /// main one the figures show; default: --pyramid).
    #[arg(long, help_heading = "Fidelity study")]
    pub pyramids: Option<String>,
    /// Fidelity study: depths to compare, e.g. "auto,+1,+2,max" (every bank at every depth).
    #[arg(long, help_heading = "Fidelity study")]
    pub depths: Option<String>,
    /// Enhancements, a list of none, wiener, tvd (each applied separately).
    #[arg(long, default_value = "none,wiener,tvd", help_heading = "Sweep")]
    pub denoise: String,
    /// Trackers, a list of centroid, centroid-weighted, klt, phase.
    #[arg(
        long,
        default_value = "centroid,centroid-weighted,klt,phase",
        help_heading = "Sweep"
    )]
    pub trackers: String,
    /// Region of interest "x,y,w,h", px (built-in synthetic: around the square's path).
    #[arg(long, help_heading = "Sweep")]
    pub roi: Option<String>,
    /// Motion axis to measure (default: the axis with the larger motion).
    #[arg(long, value_enum, help_heading = "Sweep")]
    pub axis: Option<AxisArg>,
    /// Restriction factor ε (Eq. 20).
    #[arg(long, default_value_t = 1.0, help_heading = "Sweep")]
    pub epsilon: f64,
    /// Spatial wavelength λ', px (default: the ROI width; built-in synthetic: the square's side).
    #[arg(long, help_heading = "Sweep")]
    pub wavelength: Option<f64>,
    /// Synthetic truth CSV (frame,time_s,dx_px,dy_px); automatic for the built-in case.
    #[arg(long, help_heading = "Truth")]
    pub truth: Option<PathBuf>,
    /// Reference sensor CSV (time_s + displacement_px or displacement_mm), e.g. an LVDT.
    #[arg(long, help_heading = "Truth")]
    pub reference: Option<PathBuf>,
    /// Calibration, mm per px.
    #[arg(long, help_heading = "Truth")]
    pub mm_per_px: Option<f64>,
    /// Built-in synthetic: geometry scale of Table 1 (1 = 1000×500, 220 px square, 5.8 px).
    #[arg(long, default_value_t = 1.0, help_heading = "Built-in synthetic")]
    pub scale: f64,
    /// Built-in synthetic: frames (Table 1: 125; 25 is one period of the 5 Hz motion).
    #[arg(long, default_value_t = 125, help_heading = "Built-in synthetic")]
    pub frames: usize,
    #[command(flatten)]
    pub denoise_opts: DenoiseOpts,
    #[command(flatten)]
    pub engine: EngineArgs,
    #[command(flatten)]
    pub limits: InputLimits,
}

pub fn parse_pair(s: &str) -> std::result::Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected two numbers \"A,B\", got {s:?}"))?;
    let num = |x: &str| x.trim().parse::<f64>().map_err(|e| format!("{s:?}: {e}"));
    Ok((num(a)?, num(b)?))
}

pub fn parse_range(s: &str) -> std::result::Result<std::ops::Range<usize>, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("expected A..B, got {s:?}"))?;
    let num = |x: &str| x.trim().parse::<usize>().map_err(|e| format!("{s:?}: {e}"));
    let (a, b) = (num(a)?, num(b)?);
    if b <= a {
        return Err(format!("empty frame range {s:?}"));
    }
    Ok(a..b)
}

impl InputLimits {
    pub fn limits(&self) -> Limits {
        Limits {
            max_frame_pixels: self.max_frame_pixels,
        }
    }
}

impl PyramidArgs {
    pub fn spec(&self) -> Result<PyramidSpec> {
        Ok(PyramidSpec {
            kind: self.pyramid,
            orientations: self.orientations,
            depth: self
                .depth
                .as_deref()
                .map(str::parse)
                .unwrap_or(Ok(Depth::Auto))?,
            pad: Pad {
                mode: self.pad.parse::<PadMode>()?,
                margin_px: self.pad_px,
            },
        })
    }
}

pub fn temporal(t: TemporalArg, order: usize) -> Temporal {
    match t {
        TemporalArg::Ideal => Temporal::Ideal,
        TemporalArg::Butterworth => Temporal::Butterworth { order },
    }
}

impl TemporalArgs {
    /// Magnification parameters with this band and filter (frame rate set later when the
    /// input gives it).
    pub fn params(
        &self,
        alpha: f64,
        band: (f64, f64),
        pyramid: &PyramidArgs,
    ) -> Result<MagnifyParams> {
        let mut p = MagnifyParams::new(alpha, band, self.fps.unwrap_or(f64::NAN));
        p.pyramid = pyramid.spec()?;
        p.sigma = self.sigma;
        p.temporal = temporal(self.temporal, self.order);
        Ok(p)
    }
}

impl EngineArgs {
    pub fn fft_config(&self, class: phasemag::gpu::AdapterClass) -> phasemag::fft::FftConfig {
        use phasemag::fft::FftConfig;
        let mut c = FftConfig::for_class(class);
        if let Some(e) = self.fft_execution {
            c.rows = e;
            c.columns = e;
        }
        c
    }

    /// The engine's overrides on an adapter of `class` (the FFT's configuration only where
    /// --fft-execution names one).
    pub fn config(&self, class: phasemag::gpu::AdapterClass) -> EngineConfig {
        EngineConfig {
            fft: self.fft_execution.map(|_| self.fft_config(class)),
            dataflow: self.dataflow,
            no_fast_padding: self.no_fast_padding,
            no_coefficient_cache: self.no_coefficient_cache,
            filters: self.filters,
            crops: self.crops,
        }
    }
}

impl MagnifyArgs {
    pub fn params(&self) -> Result<MagnifyParams> {
        let mut p = self.temporal.params(self.alpha, self.band, &self.pyramid)?;
        p.attenuate = self.attenuate;
        p.reference = self.reference_frame;
        p.keep_highpass = self.keep_highpass;
        p.state_precision = self.state_precision;
        p.state_budget_bytes = self.max_state_mib.saturating_mul(1 << 20);
        p.magnification = self.field.magnification(&self.magnification)?;
        p.magnification
            .refuse_eulerian_options(&self.eulerian_only(), "--magnification lagrangian")?;
        Ok(p)
    }

    /// The Eulerian method's options that were given (those with a default value: changed
    /// from it); Lagrangian magnification does not use them.
    fn eulerian_only(&self) -> Vec<&'static str> {
        let (y, e) = (&self.pyramid, &self.engine);
        [
            (y.pyramid != Pyramid::HalfOctave, "--pyramid"),
            (y.orientations.is_some(), "--orientations"),
            (y.depth.is_some(), "--depth"),
            (y.pad != "none" || y.pad_px.is_some(), "--pad"),
            (self.temporal.sigma != 0.0, "--sigma"),
            (self.keep_highpass, "--keep-highpass"),
            (self.attenuate, "--attenuate"),
            (
                self.state_precision != StatePrecision::F32,
                "--state-precision",
            ),
            (e.dataflow.is_some(), "--dataflow"),
            (e.no_fast_padding, "--no-fast-padding"),
            (e.no_coefficient_cache, "--no-coefficient-cache"),
            (e.filters.is_some(), "--filters"),
            (e.crops.is_some(), "--crops"),
        ]
        .into_iter()
        .filter_map(|(given, name)| given.then_some(name))
        .collect()
    }
}

impl DenoiseOpts {
    /// One method.
    pub fn method(&self, kind: DenoiseArg) -> Result<Denoise> {
        Ok(self.methods(&format!("{kind:?}").to_lowercase())?.remove(0))
    }

    /// A list of methods by name ("none,wiener,tvd").
    pub fn methods(&self, list: &str) -> Result<Vec<Denoise>> {
        let w = WienerParams {
            window: WienerParams::parse_window(&self.window)?,
            noise: self.noise,
        };
        let t = TvdParams {
            lambda: self.lambda,
            tol: self.tol,
            max_iter: self.max_iter,
        };
        Denoise::parse_list(list, w, t)
    }
}
