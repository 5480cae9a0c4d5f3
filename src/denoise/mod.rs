//! Image enhancement on the GPU: the 2-D adaptive Wiener filter and total-variation (ROF)
//! denoising (algorithm reference §4; paper Eqs. 8-11).
//!
//! Both run on a real `f32` `height × width` frame that is already on the GPU, on the frame's own
//! [0, 1] intensity scale (see [`crate::Frame`]: samples are normalised by the storage maximum,
//! never rescaled per frame), and write a frame of the same size and scale. A [`Denoiser`] makes
//! its pipelines and scratch buffers once per frame size; [`Denoiser::bind`] ties it to an input
//! and an output buffer (create once, reuse every frame), and [`BoundDenoiser::run`] filters.
//!
//! * [`Denoise::Wiener`]: MATLAB `wiener2`. Local mean μ and variance σ² over an M×N window with
//!   zero padding at the borders, noise power ν² = mean of σ² over the frame (a GPU reduction)
//!   unless given, `out = μ + max(σ² − ν², 0) / max(σ², ν²) · (x − μ)`. Any M, N ≥ 1 is
//!   accepted; even sizes are centred as MATLAB's `filter2(…, 'same')` does: the window covers
//!   rows `r − ⌊(M−1)/2⌋ … r + ⌊M/2⌋` (columns likewise). The CLI accepts odd windows only
//!   ([`WienerParams::parse_window`]). Cost per pixel is independent of the window size.
//! * [`Denoise::Tvd`]: `min_u Σ|∇u| + (λ/2) Σ(u − f)²`, isotropic TV, forward differences,
//!   Neumann borders, solved on the dual (Chambolle's projection, step 1/8) accelerated by fast
//!   gradient projection with adaptive restart, until the relative change of the energy between
//!   checks (every [`TVD_CHECK_EVERY`] iterations, one scalar read back) is below `tol` at
//!   [`TVD_QUIET_CHECKS`] checks in a row, or `max_iter`. The energy is an `f32` sum: a `tol`
//!   below about 1e-7 is under its resolution and runs to `max_iter`.
//!
//! ```no_run
//! use phasemag::denoise::{denoise_image, Denoise};
//! use phasemag::gpu::Gpu;
//!
//! let gpu = Gpu::new()?;
//! let (h, w) = (500, 1000);
//! let frame = vec![0.5f32; h * w];
//! let (smooth, report) = denoise_image(&gpu, &frame, h, w, &"tvd".parse()?)?;
//! println!("{} iterations", report.iterations.unwrap_or(0));
//! # Ok::<(), phasemag::Error>(())
//! ```

mod tvd;
mod wiener;

use std::str::FromStr;
use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use crate::error::{Error, Result};
use crate::gpu::{Access, Batch, Bindings, Gpu, GpuBuffer, Kernel};
use crate::shaders::{self, Const};

pub use tvd::{tvd_source, TvdPass, TVD_CHECK_EVERY, TVD_QUIET_CHECKS};
pub use wiener::{wiener_source, WienerPass};

/// Parameters of the denoising kernels (`shaders/common/denoise_params.wgsl`).
pub const DENOISE_PARAMS: &str = include_str!("../../shaders/common/denoise_params.wgsl");
/// Wiener filter passes: row sums, column sums and local statistics, apply.
pub const WIENER: &str = include_str!("../../shaders/wiener.wgsl");
/// ROF dual passes: init, projected gradient step, momentum, update, energy partial sums.
pub const TVD: &str = include_str!("../../shaders/tvd.wgsl");
/// Two-stage sum reduction (per-workgroup partial sums, then one workgroup).
pub const REDUCE_SUM: &str = include_str!("../../shaders/reduce_sum.wgsl");

/// Invocations per workgroup of every denoising kernel.
pub const WG: u32 = 256;

/// Intensities are offset by this before Wiener window sums (frames are on [0, 1]), so local
/// variances come from well-conditioned sums of values in [−0.5, 0.5].
const WIENER_OFFSET: f32 = 0.5;

/// Largest Wiener window side, pixels (keeps M·N exact in `f32`).
pub const MAX_WINDOW: usize = 4095;
/// Largest TVD iteration limit.
pub const MAX_TVD_ITER: usize = 1_000_000;

/// Host twin of WGSL `DenoiseParams` (`shaders/common/denoise_params.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct DenoiseParams {
    /// Frame height, pixels.
    pub height: u32,
    /// Frame width, pixels.
    pub width: u32,
    /// Wiener window rows M, pixels.
    pub win_rows: u32,
    /// Wiener window columns N, pixels.
    pub win_cols: u32,
    /// 1: ν² is the mean local variance (reduced on the GPU); 0: ν² = `noise`.
    pub estimate_noise: u32,
    /// Given noise power ν², [0, 1] intensity units squared.
    pub noise: f32,
    /// ROF fidelity weight λ, per [0, 1] intensity unit.
    pub lambda: f32,
    /// Offset subtracted before Wiener window sums, intensity units.
    pub offset: f32,
    /// Reductions and the TVD momentum pass: number of values (partial sums) summed.
    pub count: u32,
    /// Reductions: values per workgroup.
    pub chunk: u32,
    /// Padding to 16 bytes.
    pub pad0: u32,
    /// Padding to 16 bytes.
    pub pad1: u32,
}

/// Wiener filter parameters (MATLAB `wiener2`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WienerParams {
    /// Window M rows × N columns, pixels; each ≥ 1 (paper: 15×15).
    pub window: (usize, usize),
    /// Noise power ν² on [0, 1] intensities (variance, intensity²); `None`: the mean of the
    /// local variances, as `wiener2` estimates it.
    pub noise: Option<f64>,
}

impl Default for WienerParams {
    fn default() -> Self {
        WienerParams {
            window: (15, 15),
            noise: None,
        }
    }
}

impl WienerParams {
    /// Check the window (1 ≤ M, N ≤ [`MAX_WINDOW`]) and the noise power (finite, ≥ 0).
    pub fn validate(&self) -> Result<()> {
        let (m, n) = self.window;
        if m == 0 || n == 0 || m > MAX_WINDOW || n > MAX_WINDOW {
            return Err(Error::param(
                "window",
                format!("must be between 1×1 and {MAX_WINDOW}×{MAX_WINDOW} pixels, got {m}×{n}"),
            ));
        }
        if let Some(nu) = self.noise {
            if !(nu.is_finite() && nu >= 0.0) {
                return Err(Error::param(
                    "noise",
                    format!("must be a finite noise power ≥ 0 (intensity² on [0, 1]), got {nu}"),
                ));
            }
        }
        Ok(())
    }

    /// Parse a CLI window `M,N` (or `M` for M×M): odd sizes ≥ 1 only, so the window has a
    /// centre pixel (the library itself also accepts even sizes, centred like MATLAB).
    pub fn parse_window(s: &str) -> Result<(usize, usize)> {
        let bad = |why: String| Error::param("window", why);
        let parts: Vec<&str> = s.split([',', 'x', '×']).map(str::trim).collect();
        let nums: Vec<usize> = parts
            .iter()
            .map(|p| p.parse::<usize>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| {
                bad(format!(
                    "expected M,N (odd pixel counts, e.g. 15,15), got {s:?}"
                ))
            })?;
        let (m, n) = match nums[..] {
            [m] => (m, m),
            [m, n] => (m, n),
            _ => {
                return Err(bad(format!(
                    "expected M,N (odd pixel counts, e.g. 15,15), got {s:?}"
                )))
            }
        };
        if m == 0 || n == 0 || m % 2 == 0 || n % 2 == 0 {
            return Err(bad(format!(
                "window sides must be odd and ≥ 1 (e.g. 15,15), got {m}×{n}"
            )));
        }
        let w = WienerParams {
            window: (m, n),
            noise: None,
        };
        w.validate()?;
        Ok((m, n))
    }
}

/// Total-variation (ROF) denoising parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TvdParams {
    /// Fidelity weight λ > 0 of `Σ|∇u| + (λ/2)Σ(u − f)²` on [0, 1] intensities; smaller
    /// smooths more (paper: 0.2).
    pub lambda: f64,
    /// Stop when the relative change of the energy between checks (every
    /// [`TVD_CHECK_EVERY`] iterations) is below this (> 0) at [`TVD_QUIET_CHECKS`] checks in a
    /// row.
    pub tol: f64,
    /// Iteration limit (1 ≤ max_iter ≤ [`MAX_TVD_ITER`]).
    pub max_iter: usize,
}

impl Default for TvdParams {
    fn default() -> Self {
        TvdParams {
            lambda: 0.2,
            tol: 1e-4,
            max_iter: 300,
        }
    }
}

impl TvdParams {
    /// Check λ > 0, tol > 0 (both finite) and 1 ≤ max_iter ≤ [`MAX_TVD_ITER`].
    pub fn validate(&self) -> Result<()> {
        if !(self.lambda.is_finite() && self.lambda > 0.0) {
            return Err(Error::param(
                "lambda",
                format!(
                    "must be a finite fidelity weight > 0 (paper: 0.2), got {}",
                    self.lambda
                ),
            ));
        }
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(Error::param(
                "tol",
                format!(
                    "must be a finite relative energy change > 0 (default 1e-4), got {}",
                    self.tol
                ),
            ));
        }
        if self.max_iter == 0 || self.max_iter > MAX_TVD_ITER {
            return Err(Error::param(
                "max-iter",
                format!(
                    "must be between 1 and {MAX_TVD_ITER} iterations, got {}",
                    self.max_iter
                ),
            ));
        }
        Ok(())
    }
}

/// Which enhancement to apply to each frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Denoise {
    /// Copy the frame unchanged.
    #[default]
    None,
    /// MATLAB `wiener2` adaptive Wiener filter.
    Wiener(WienerParams),
    /// Total-variation (ROF) denoising.
    Tvd(TvdParams),
}

impl Denoise {
    /// `none`, `wiener` or `tvd`.
    pub fn name(&self) -> &'static str {
        match self {
            Denoise::None => "none",
            Denoise::Wiener(_) => "wiener",
            Denoise::Tvd(_) => "tvd",
        }
    }

    /// Check the method's parameters.
    pub fn validate(&self) -> Result<()> {
        match self {
            Denoise::None => Ok(()),
            Denoise::Wiener(p) => p.validate(),
            Denoise::Tvd(p) => p.validate(),
        }
    }
}

impl FromStr for Denoise {
    type Err = Error;

    /// `none`, `wiener` (15×15, estimated noise) or `tvd` (λ = 0.2, tol 1e-4, 300 iterations).
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "none" => Ok(Denoise::None),
            "wiener" => Ok(Denoise::Wiener(WienerParams::default())),
            "tvd" => Ok(Denoise::Tvd(TvdParams::default())),
            _ => Err(Error::param(
                "denoise",
                format!("expected none, wiener or tvd, got {s:?}"),
            )),
        }
    }
}

impl std::fmt::Display for Denoise {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a denoising run did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DenoiseReport {
    /// TVD: iterations run.
    pub iterations: Option<usize>,
    /// TVD: ROF energy `Σ|∇u| + (λ/2)Σ(u − f)²` of the output ([0, 1] intensity units).
    pub energy: Option<f64>,
    /// Wiener: noise power ν² used (given or estimated), intensity² on [0, 1].
    pub noise_power: Option<f64>,
}

/// Denoising pipelines and scratch buffers for one frame size and method.
pub struct Denoiser {
    height: usize,
    width: usize,
    method: Denoise,
    engine: Engine,
}

impl std::fmt::Debug for Denoiser {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Denoiser")
            .field("height", &self.height)
            .field("width", &self.width)
            .field("method", &self.method)
            .finish()
    }
}

enum Engine {
    None,
    Wiener(wiener::WienerEngine),
    Tvd(tvd::TvdEngine),
}

/// A [`Denoiser`] bound to one input and one output buffer; reuse it for every frame written
/// into the input.
pub struct BoundDenoiser {
    bytes: u64,
    bound: Bound,
}

impl std::fmt::Debug for BoundDenoiser {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoundDenoiser")
            .field("bytes", &self.bytes)
            .finish()
    }
}

enum Bound {
    None { input: GpuBuffer, output: GpuBuffer },
    Wiener(wiener::BoundWiener),
    Tvd(tvd::BoundTvd),
}

impl Denoiser {
    /// Pipelines and scratch for `height × width` frames (pixels) with `method` (validated).
    pub fn new(gpu: &Gpu, height: usize, width: usize, method: &Denoise) -> Result<Denoiser> {
        method.validate()?;
        if height == 0 || width == 0 {
            return Err(Error::param(
                "frame size",
                format!("must be at least 1×1 pixels, got {height}×{width}"),
            ));
        }
        if height
            .checked_mul(width)
            .is_none_or(|n| n > (u32::MAX / 8) as usize)
        {
            return Err(Error::param(
                "frame size",
                format!("{height}×{width} pixels is too large to denoise on the GPU"),
            ));
        }
        let engine = match method {
            Denoise::None => Engine::None,
            Denoise::Wiener(p) => Engine::Wiener(wiener::WienerEngine::new(gpu, height, width, p)?),
            Denoise::Tvd(p) => Engine::Tvd(tvd::TvdEngine::new(gpu, height, width, p)?),
        };
        Ok(Denoiser {
            height,
            width,
            method: *method,
            engine,
        })
    }

    /// Frame height, pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Frame width, pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The method and its parameters.
    pub fn method(&self) -> &Denoise {
        &self.method
    }

    /// Bind to `input` (a row-major `f32` `height × width` frame on [0, 1]) and `output` (same
    /// size, a different buffer). Bindings are made here, once.
    pub fn bind(&self, gpu: &Gpu, input: &GpuBuffer, output: &GpuBuffer) -> Result<BoundDenoiser> {
        let bytes = (self.height * self.width * 4) as u64;
        for (name, b) in [("input", input), ("output", output)] {
            if b.size() < bytes {
                return Err(Error::param(
                    name,
                    format!(
                        "buffer of {} bytes is smaller than one {}×{} f32 frame ({bytes} bytes)",
                        b.size(),
                        self.height,
                        self.width
                    ),
                ));
            }
        }
        let bound = match &self.engine {
            Engine::None => Bound::None {
                input: input.clone(),
                output: output.clone(),
            },
            Engine::Wiener(e) => Bound::Wiener(e.bind(gpu, input, output)?),
            Engine::Tvd(e) => Bound::Tvd(e.bind(gpu, input, output)?),
        };
        Ok(BoundDenoiser { bytes, bound })
    }

    /// Denoise `input` into `output` (binds each call; prefer [`Denoiser::bind`] once and
    /// [`BoundDenoiser::run`] per frame).
    pub fn run(&self, gpu: &Gpu, input: &GpuBuffer, output: &GpuBuffer) -> Result<DenoiseReport> {
        self.bind(gpu, input, output)?.run(gpu)
    }
}

impl BoundDenoiser {
    /// Record the whole filter into `batch` with no host round trip (`none` and `wiener`).
    /// TVD iterates to a tolerance and reads its energy back, so it has no fixed encoding:
    /// it returns [`Error::Unsupported`]; use [`BoundDenoiser::run`].
    pub fn encode<'a>(&'a self, batch: &mut Batch<'a>) -> Result<()> {
        match &self.bound {
            Bound::None { input, output } => {
                batch.copy(input, 0, output, 0, self.bytes);
                Ok(())
            }
            Bound::Wiener(w) => {
                w.encode(batch);
                Ok(())
            }
            Bound::Tvd(_) => Err(Error::Unsupported(
                "TVD iterates to a tolerance with energy read-backs and cannot be recorded into \
                 one batch; call run"
                    .into(),
            )),
        }
    }

    /// Filter the bound input into the bound output and wait for it.
    pub fn run(&self, gpu: &Gpu) -> Result<DenoiseReport> {
        match &self.bound {
            Bound::None { .. } => {
                let mut batch = Batch::new();
                self.encode(&mut batch)?;
                gpu.submit(&batch);
                gpu.wait()?;
                Ok(DenoiseReport::default())
            }
            Bound::Wiener(w) => w.run(gpu),
            Bound::Tvd(t) => t.run(gpu),
        }
    }
}

/// Denoise a host frame (row-major `f32`, `height × width`, [0, 1] scale): upload, filter, read
/// back.
pub fn denoise_image(
    gpu: &Gpu,
    image: &[f32],
    height: usize,
    width: usize,
    method: &Denoise,
) -> Result<(Vec<f32>, DenoiseReport)> {
    if image.len() != height * width {
        return Err(Error::param(
            "image",
            format!(
                "has {} samples, expected {height}×{width} = {}",
                image.len(),
                height * width
            ),
        ));
    }
    let denoiser = Denoiser::new(gpu, height, width, method)?;
    let input = gpu.buffer_from("denoise input", image)?;
    let output = gpu.buffer("denoise output", (image.len() * 4) as u64)?;
    let report = denoiser.run(gpu, &input, &output)?;
    Ok((gpu.read(&output, 0, image.len())?, report))
}

/// One kernel, its bindings and its grid.
struct Step {
    kernel: Arc<Kernel>,
    bindings: Bindings,
    groups: [u32; 3],
}

impl Step {
    fn encode<'a>(&'a self, batch: &mut Batch<'a>) {
        batch.dispatch(&self.kernel, &self.bindings, self.groups);
    }
}

/// Workgroups of [`WG`] invocations covering `threads` invocations, as a 1-D grid or a 2-D one
/// when the adapter's per-dimension limit is exceeded (kernels use `flat_index`).
fn grid(gpu: &Gpu, threads: usize) -> Result<[u32; 3]> {
    let groups = threads.div_ceil(WG as usize).max(1);
    let max = gpu.max_groups_per_dim().max(1) as usize;
    if groups <= max {
        return Ok([groups as u32, 1, 1]);
    }
    let gy = groups.div_ceil(max);
    if gy > max {
        return Err(Error::gpu(format!(
            "{threads} invocations need more than {max}×{max} workgroups"
        )));
    }
    Ok([max as u32, gy as u32, 1])
}

/// Number of workgroups in a grid.
fn grid_len(g: [u32; 3]) -> usize {
    g[0] as usize * g[1] as usize * g[2] as usize
}

/// WGSL of the reduction kernel.
pub fn reduce_source() -> String {
    shaders::compose(&[Const::U32("WG", WG)], &[DENOISE_PARAMS, REDUCE_SUM])
}

fn reduce_kernel(gpu: &Gpu) -> Result<Arc<Kernel>> {
    Ok(Arc::new(gpu.kernel(
        "denoise reduce",
        &reduce_source(),
        &[Access::Read, Access::ReadWrite, Access::Uniform],
    )?))
}

/// Values each workgroup of the first reduction stage sums.
const REDUCE_CHUNK: u32 = WG * 8;

impl Denoise {
    /// Methods by name from a list ("none,wiener,tvd"), with these Wiener and TVD parameters.
    pub fn parse_list(list: &str, wiener: WienerParams, tvd: TvdParams) -> Result<Vec<Denoise>> {
        list.split(',')
            .map(|d| {
                let m = match d.trim() {
                    "none" => Denoise::None,
                    "wiener" => Denoise::Wiener(wiener),
                    "tvd" => Denoise::Tvd(tvd),
                    o => {
                        return Err(Error::param(
                            "denoise",
                            format!("unknown method {o:?}: use none, wiener or tvd"),
                        ))
                    }
                };
                m.validate()?;
                Ok(m)
            })
            .collect()
    }
}

/// What [`denoise_recording`] did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DenoiseSummary {
    /// Frames written.
    pub frames: usize,
    /// TVD: fewest and most iterations over the frames.
    pub tvd_iterations: Option<(usize, usize)>,
    /// The output.
    pub output: std::path::PathBuf,
}

/// Enhance every frame of the recording at `input` with `method` and write `output` (colour
/// frames through their luma, chroma kept: YIQ). Written under a staging name and moved into
/// place when complete.
pub fn denoise_recording(
    gpu: &Gpu,
    input: &std::path::Path,
    output: &std::path::Path,
    method: &Denoise,
    limits: &crate::video::Limits,
    observer: &dyn crate::observe::Observer,
) -> Result<DenoiseSummary> {
    method.validate()?;
    let mut src = crate::video::open(input, limits)?;
    let info = src.info().clone();
    let d = Denoiser::new(gpu, info.height, info.width, method)?;
    let n = info.width * info.height;
    let inp = gpu.buffer("denoise input", (n * 4) as u64)?;
    let out = gpu.buffer("denoise output", (n * 4) as u64)?;
    let bound = d.bind(gpu, &inp, &out)?;
    let mut sink = crate::video::writer::create_sink(
        output,
        &crate::video::writer::SinkOptions {
            format: None,
            fps: info.fps,
            ..Default::default()
        },
    )?;
    let pb = crate::observe::Progress::new(observer, "denoising", info.frames as u64);
    let mut iters = Vec::new();
    for t in 0..info.frames {
        let f = src.read_frame(t)?;
        let (y, iq) = if f.channels == 3 {
            let [y, i, q] = crate::colour::rgb_to_yiq(&f.data);
            (y, Some((i, q)))
        } else {
            (f.luma(), None)
        };
        gpu.write(&inp, 0, &y);
        let rep = bound.run(gpu)?;
        if let Some(i) = rep.iterations {
            iters.push(i);
        }
        let y2: Vec<f32> = gpu.read(&out, 0, n)?;
        let frame = match iq {
            Some((i, q)) => crate::Frame {
                width: f.width,
                height: f.height,
                channels: 3,
                data: crate::colour::yiq_to_rgb(&y2, &i, &q),
            },
            None => crate::Frame::grey(f.width, f.height, y2),
        };
        sink.write_frame(&frame)?;
        pb.inc();
    }
    sink.finish()?;
    Ok(DenoiseSummary {
        frames: info.frames,
        tvd_iterations: (!iters.is_empty()).then(|| {
            (
                *iters.iter().min().unwrap_or(&0),
                *iters.iter().max().unwrap_or(&0),
            )
        }),
        output: output.to_path_buf(),
    })
}

impl std::fmt::Display for DenoiseSummary {
    /// What `phasemag denoise` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some((lo, hi)) = self.tvd_iterations {
            writeln!(f, "TVD iterations per frame: min {lo}, max {hi}")?;
        }
        write!(f, "wrote {}", self.output.display())
    }
}
