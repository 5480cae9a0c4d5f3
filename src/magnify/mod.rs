//! The streaming magnifier: frames in, magnified frames out.
//!
//! Per frame on the GPU: pyramid build → phase difference to the reference frame
//! (`arg(c · conj(c_ref))`) → temporal band-pass (streaming Butterworth, or the exact ideal DFT
//! mask) → optional amplitude-weighted blur → amplification by each α → collapse. Only the real
//! output frame comes back to the host.
//!
//! * Butterworth: constant memory in the clip length (per coefficient: 2 state values per
//!   biquad section). Output `t` is ready right after input `t`: [`Magnifier::push`].
//! * Ideal: the exact DFT mask of the whole clip (algorithm.md §2). Pass 1 ([`Magnifier::analyse`])
//!   accumulates, per coefficient, the DFT bins the band keeps; pass 2 ([`Magnifier::push`], the
//!   same frames again) synthesises each frame's band-passed phase from them. Memory grows with
//!   the number of kept bins, `≈ (f_hi − f_lo)·T/fs + 1`, not with `T` frames of phase:
//!   [`Magnifier::memory_estimate`] says how much before anything is allocated.

pub mod colour;
pub mod driver;

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::fft::{AmpBuffers, Amplified, BoundFft, FftEngine, PhaseAmpBuffers};
use crate::gpu::{Access, Batch, Bindings, Gpu, GpuBuffer, Kernel, StageTime};
use crate::pyramid::filters::FilterBank;
use crate::pyramid::gpu::{element_kernel, GpuPyramid, LevelShape, WG_X};
use crate::pyramid::PyramidSpec;
use crate::shaders::{self, Const};
use crate::temporal::{ideal_kept_bins, validate_band, Butterworth};

/// Temporal band-pass of the phase.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Temporal {
    /// Exact DFT mask over the whole clip (needs two passes over the frames).
    Ideal,
    /// Streaming causal Butterworth band-pass of prototype order `order` (`order` biquads).
    Butterworth {
        /// Prototype order N (1..=10).
        order: usize,
    },
}

/// Everything that defines a magnification.
#[derive(Clone, Debug, Serialize)]
pub struct MagnifyParams {
    /// Magnification factors α (≥ 0); one output frame per α per input frame.
    pub alphas: Vec<f64>,
    /// Temporal pass band (f_lo, f_hi), Hz, inside (0, fps/2).
    pub band: (f64, f64),
    /// Frame rate, frames/s.
    pub fps: f64,
    /// Filter bank, orientations and depth.
    pub pyramid: PyramidSpec,
    /// Standard deviation of the amplitude-weighted phase blur, pixels of each band (0 = off).
    pub sigma: f64,
    /// Temporal filter.
    pub temporal: Temporal,
    /// Remove motion outside the band (phase = reference phase + amplified band).
    pub attenuate: bool,
    /// Frame index whose phase is the reference (default 0).
    pub reference: usize,
    /// Add the high-pass residual back unchanged (the reference method drops it).
    pub keep_highpass: bool,
    /// Device memory the ideal filter's state may take, bytes; a clip that needs more is
    /// processed in several passes over band groups, with partial frames summed on the host.
    pub state_budget_bytes: u64,
    /// Storage of the Butterworth state (f16 halves its memory and traffic).
    pub state_precision: StatePrecision,
}

/// How the streaming filter's state is stored on the GPU (arithmetic is always f32).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum StatePrecision {
    /// 32-bit floats.
    #[default]
    F32,
    /// IEEE binary16, two per u32 (`pack2x16float`, core WGSL: every adapter). Butterworth only.
    F16,
}

impl MagnifyParams {
    /// Table 1-like defaults: α = 10, half-octave, ideal.
    pub fn new(alpha: f64, band: (f64, f64), fps: f64) -> MagnifyParams {
        MagnifyParams {
            alphas: vec![alpha],
            band,
            fps,
            pyramid: PyramidSpec::new(crate::pyramid::Pyramid::HalfOctave),
            sigma: 0.0,
            temporal: Temporal::Ideal,
            attenuate: false,
            reference: 0,
            keep_highpass: false,
            state_budget_bytes: 2 << 30,
            state_precision: StatePrecision::F32,
        }
    }

    /// Check every parameter; the error names the option and its valid range.
    pub fn validate(&self) -> Result<()> {
        if self.alphas.is_empty() {
            return Err(Error::param(
                "alpha",
                "give at least one magnification factor",
            ));
        }
        for &a in &self.alphas {
            if !(a.is_finite() && a >= 0.0) {
                return Err(Error::param(
                    "alpha",
                    format!("magnification factor must be a finite number ≥ 0, got {a}"),
                ));
            }
        }
        validate_band(self.fps, self.band.0, self.band.1)?;
        if !(self.sigma.is_finite() && (0.0..=MAX_SIGMA).contains(&self.sigma)) {
            return Err(Error::param(
                "sigma",
                format!(
                    "blur sigma must be 0 to {MAX_SIGMA} pixels, got {}",
                    self.sigma
                ),
            ));
        }
        if let Some(k) = self.pyramid.orientations {
            if !(2..=16).contains(&k) {
                return Err(Error::param(
                    "orientations",
                    format!("must be 2..16, got {k}"),
                ));
            }
        }
        if let Temporal::Butterworth { order } = self.temporal {
            if !(1..=10).contains(&order) {
                return Err(Error::param("order", format!("must be 1..10, got {order}")));
            }
        }
        if self.state_precision == StatePrecision::F16 && self.temporal == Temporal::Ideal {
            return Err(Error::param(
                "state-precision",
                "f16 state is for the streaming Butterworth filter (the ideal filter's DFT \
                 accumulators need f32); use --temporal butterworth or --state-precision f32",
            ));
        }
        Ok(())
    }
}

/// Host twin of WGSL `PhaseParams` (`shaders/phase.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PhaseParams {
    /// Coefficients.
    pub n: u32,
    /// Dispatch grid x extent.
    pub grid_x: u32,
    /// Padding.
    pub pad0: u32,
    /// Synthesis scale (2/T for the ideal filter).
    pub scale: f32,
}

/// Host twin of WGSL `AmpParams` (`shaders/common/amplify_fn.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct AmpParams {
    /// Coefficients.
    pub n: u32,
    /// Dispatch grid x extent.
    pub grid_x: u32,
    /// Magnification factor α.
    pub alpha: f32,
    /// Padding.
    pub pad0: u32,
}

/// Host twin of WGSL `BlurParams` (`shaders/blur.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct BlurParams {
    /// Band rows.
    pub hb: u32,
    /// Band columns.
    pub wb: u32,
    /// Orientations.
    pub k: u32,
    /// Dispatch grid x extent.
    pub grid_x: u32,
}

/// Device memory a magnification needs, bytes, by purpose.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct MemoryEstimate {
    /// Pyramid: filters, band coefficients, processed bands, the row buffers of builds that
    /// skip dead rows ([`crate::fft::BandSupport`]), full-frame buffers.
    pub pyramid: u64,
    /// Reference coefficients and filtered phase.
    pub phase: u64,
    /// Temporal filter state (Butterworth sections or ideal DFT bins).
    pub temporal_state: u64,
    /// Everything.
    pub total: u64,
}

struct LevelState {
    shape: LevelShape,
    refc: GpuBuffer,
    phase_bind: Bindings,
    phase_groups: [u32; 3],
    amp_binds: Vec<Bindings>,
    blur_binds: Option<(Bindings, Bindings)>,
    /// Dispatch sizes of the horizontal and vertical blur passes.
    blur_groups: [[u32; 3]; 2],
    /// The filtered phase (4 bytes where the phase update is fused and it is never written).
    dphi: GpuBuffer,
    _keep: Vec<GpuBuffer>,
}

/// The streaming magnifier for one frame size.
pub struct Magnifier {
    /// Per α, per band group: the collapse transform that loads the amplified coefficients
    /// itself (`None`: amplify dispatch, then the group's usual collapse).
    collapse_ffts: Vec<Vec<Option<BoundFft>>>,
    /// Per band group: phase and temporal filter run inside the collapse's first pass (no
    /// separate phase dispatch).
    phase_fused: Vec<bool>,
    params: MagnifyParams,
    bank: FilterBank,
    pyr: GpuPyramid,
    levels: Vec<LevelState>,
    k_phase: Arc<Kernel>,
    k_phase_synth: Option<Arc<Kernel>>,
    k_amp: Arc<Kernel>,
    k_blur: Option<(Arc<Kernel>, Arc<Kernel>)>,
    bintw: GpuBuffer,
    /// `bintw` holds one `vec4` per bin (a uniform) rather than one `vec2` (storage).
    bintw_uniform: bool,
    bins: Vec<usize>,
    clip_len: usize,
    has_reference: bool,
    analysed: usize,
    pushed: usize,
    denoise: Option<(crate::denoise::BoundDenoiser, GpuBuffer)>,
    active: Vec<bool>,
    with_residual: bool,
    /// Readback buffers: [slot][α]; one slot per frame in flight.
    downloads: Vec<Vec<crate::gpu::Download>>,
    queue: std::collections::VecDeque<InFlight>,
    next_slot: usize,
}

/// Frames [`Magnifier::submit`] may have on the GPU before [`Magnifier::collect`] must be called.
pub const FRAMES_IN_FLIGHT: usize = 3;

enum InFlight {
    /// Computed synchronously (enhancement reads back between steps).
    Ready(Vec<Vec<f32>>),
    /// On the GPU: readback slot and its submission.
    Slot(usize, crate::gpu::Submission),
}

impl std::fmt::Debug for Magnifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Magnifier")
            .field("params", &self.params)
            .field("pyramid", &self.pyr)
            .finish()
    }
}

/// The biquad sections as the phase kernels' uniform `sos`: section s is (b0, b1, b2, a1) at
/// 2s and (a2, 0, 0, 0) at 2s + 1, then two vec4 of padding (so the ideal filter, with no
/// sections, still binds a non-empty array).
fn sos_uniform(bw: &Butterworth) -> Vec<[f32; 4]> {
    let mut sos = Vec::new();
    for s in &bw.sections {
        sos.push([s.b0, s.b1, s.b2, s.a1].map(|v| v as f32));
        sos.push([s.a2 as f32, 0.0, 0.0, 0.0]);
    }
    sos.extend([[0.0; 4]; 2]);
    sos
}

/// Largest phase-blur σ, pixels of a band (its weights fit a 16 KiB uniform).
pub const MAX_SIGMA: f64 = 1000.0;

/// Outputs per invocation of the blur kernel (they share their inputs).
const BLUR_OUT: usize = 8;

fn gaussian_weights(sigma: f64) -> (usize, Vec<f32>) {
    let radius = (3.0 * sigma).ceil() as usize;
    let g = |d: usize| (-(d as f64 * d as f64) / (2.0 * sigma * sigma)).exp();
    let total: f64 = (1..=radius).map(|d| 2.0 * g(d)).sum::<f64>() + 1.0;
    (
        radius,
        (0..=radius).map(|d| (g(d) / total) as f32).collect(),
    )
}

impl Magnifier {
    /// Device memory needed for frames of `height × width` with `params` and a clip of
    /// `clip_len` frames (used only by the ideal filter).
    pub fn memory_estimate(
        height: usize,
        width: usize,
        params: &MagnifyParams,
        clip_len: usize,
    ) -> Result<MemoryEstimate> {
        let (bank, _) = FilterBank::for_frame(height, width, &params.pyramid)?;
        let coefs = bank.band_coefficients() as u64;
        let full = (bank.height * bank.width) as u64;
        // Per coefficient: coefficients, processed bands, filter gain, and the row buffer of a
        // build that skips dead rows (fused band transforms; counted everywhere: an upper bound).
        let pyramid = coefs * (8 + 8 + 4 + 8) + full * (4 + 4 + 8 + 8 + 4);
        // Reference coefficients and the filtered phase (not allocated where the phase update is
        // fused into the collapse: an upper bound), and the blur's scratch.
        let phase = coefs * (8 + 4) + if params.sigma > 0.0 { coefs * 8 } else { 0 };
        let temporal_state = match params.temporal {
            Temporal::Butterworth { order } => match params.state_precision {
                StatePrecision::F32 => coefs * 8 * order as u64,
                StatePrecision::F16 => coefs * 4 * order as u64,
            },
            Temporal::Ideal => {
                let bins = ideal_kept_bins(clip_len, params.fps, params.band.0, params.band.1)?;
                let positive = bins.iter().filter(|&&j| 2 * j < clip_len).count() as u64;
                coefs * 8 * positive
            }
        };
        Ok(MemoryEstimate {
            pyramid,
            phase,
            temporal_state,
            total: pyramid + phase + temporal_state,
        })
    }

    /// Build a magnifier for `height × width` frames. `clip_len` is the number of frames the
    /// ideal filter will see (ignored by Butterworth).
    pub fn new(
        gpu: &Gpu,
        fft: &FftEngine,
        height: usize,
        width: usize,
        params: &MagnifyParams,
        clip_len: usize,
    ) -> Result<Magnifier> {
        Self::new_part(gpu, fft, height, width, params, clip_len, None, true)
    }

    /// A magnifier that processes only the band groups marked in `active` (all when `None`)
    /// and adds the residual only when `with_residual`: its outputs are partial frames that sum,
    /// over a partition of the groups, to the whole magnified frame. This is how a whole-clip
    /// (ideal) run that does not fit the device is done in several passes
    /// ([`plan_group_passes`], [`driver::magnify_clip`]).
    #[allow(clippy::too_many_arguments)]
    pub fn new_part(
        gpu: &Gpu,
        fft: &FftEngine,
        height: usize,
        width: usize,
        params: &MagnifyParams,
        clip_len: usize,
        active: Option<Vec<bool>>,
        with_residual: bool,
    ) -> Result<Magnifier> {
        params.validate()?;
        let (bank, plan) = FilterBank::for_frame(height, width, &params.pyramid)?;
        let n_groups = crate::pyramid::gpu::level_shapes(&bank).len();
        let active = active.unwrap_or_else(|| vec![true; n_groups]);
        if active.len() != n_groups {
            return Err(Error::param(
                "band groups",
                format!("{} flags for {n_groups} band groups", active.len()),
            ));
        }
        // Plan device memory before allocating: the largest single buffer is the temporal
        // state of the finest band group, and it must fit one storage binding.
        if let Temporal::Ideal = params.temporal {
            let bins = ideal_kept_bins(clip_len, params.fps, params.band.0, params.band.1)?
                .into_iter()
                .filter(|&j| 2 * j < clip_len)
                .count() as u64;
            let largest = crate::pyramid::gpu::level_shapes(&bank)
                .iter()
                .zip(&active)
                .filter(|(_, &a)| a)
                .map(|(s, _)| s.coefficients() as u64)
                .max()
                .unwrap_or(0)
                * 8
                * bins;
            if largest > gpu.max_binding() {
                let est = Self::memory_estimate(height, width, params, clip_len)?;
                return Err(Error::param(
                    "temporal",
                    format!(
                        "the ideal filter over {clip_len} frames keeps {bins} DFT bins per coefficient:                          {:.0} MiB of state in all, {:.0} MiB in one buffer, over the adapter's                          {:.0} MiB storage binding; use --temporal butterworth (constant memory)                          or a shorter clip",
                        est.temporal_state as f64 / 1048576.0,
                        largest as f64 / 1048576.0,
                        gpu.max_binding() as f64 / 1048576.0
                    ),
                ));
            }
        }
        let pyr = GpuPyramid::new(gpu, fft, &bank, params.keep_highpass, Some(&plan))?;
        let (nsec, sos, bins) = match params.temporal {
            Temporal::Butterworth { order } => {
                let bw = Butterworth::bandpass(order, params.fps, params.band.0, params.band.1)?;
                (bw.sections.len(), sos_uniform(&bw), Vec::new())
            }
            Temporal::Ideal => {
                let all = ideal_kept_bins(clip_len, params.fps, params.band.0, params.band.1)?;
                // The mask is symmetric; keep the positive bins (0 < j < T/2) and synthesise
                // with 2·Re. The band excludes DC and Nyquist by validation.
                let bins: Vec<usize> = all.into_iter().filter(|&j| 2 * j < clip_len).collect();
                (0, vec![[0.0f32; 4]; 2], bins)
            }
        };
        let nbins = bins.len().max(1);
        // The bin twiddles as a uniform (one vec4 per bin) where they fit.
        let bintw_uniform = (nbins * 16) as u64 <= gpu.max_uniform_binding();
        let phase_consts = |mode: u32| {
            vec![
                Const::U32("MODE", mode),
                Const::U32("NSEC", nsec as u32),
                Const::U32("NBINS", bins.len() as u32),
                Const::U32("NBINS_U", nbins as u32),
                Const::U32("WG_X", WG_X),
            ]
        };
        let phase_acc = [
            Access::Read,
            Access::Read,
            Access::ReadWrite,
            Access::ReadWrite,
            Access::Uniform,
            if bintw_uniform {
                Access::Uniform
            } else {
                Access::Read
            },
            Access::Uniform,
        ];
        // validate() keeps f16 state to Butterworth.
        let f16_state = params.state_precision == StatePrecision::F16;
        let state_src = if f16_state {
            shaders::STATE_F16
        } else {
            shaders::STATE_F32
        };
        let bintw_src = if bintw_uniform {
            shaders::BINTW_UNIFORM
        } else {
            shaders::BINTW_STORAGE
        };
        let body = format!(
            "{state_src}\n{bintw_src}\n{}\n{}",
            shaders::PHASE_FN,
            shaders::PHASE
        );
        let (k_phase, k_phase_synth) = match params.temporal {
            Temporal::Butterworth { .. } => (
                element_kernel(
                    gpu,
                    "phase butterworth",
                    &phase_consts(0),
                    &body,
                    &phase_acc,
                )?,
                None,
            ),
            Temporal::Ideal => (
                element_kernel(
                    gpu,
                    "phase ideal accumulate",
                    &phase_consts(1),
                    &body,
                    &phase_acc,
                )?,
                Some(element_kernel(
                    gpu,
                    "phase ideal synthesis",
                    &phase_consts(2),
                    &body,
                    &phase_acc,
                )?),
            ),
        };
        let k_amp = element_kernel(
            gpu,
            "amplify",
            &[
                Const::Bool("ATTENUATE", params.attenuate),
                Const::U32("WG_X", WG_X),
            ],
            &format!("{}\n{}", shaders::AMPLIFY_FN, shaders::AMPLIFY),
            &[
                Access::Read,
                Access::Read,
                Access::Read,
                Access::ReadWrite,
                Access::Uniform,
            ],
        )?;
        let blur_setup = if params.sigma > 0.0 {
            let (radius, w) = gaussian_weights(params.sigma);
            // Four weights to a vec4 (a uniform array's stride is 16 bytes), zeros up to
            // RADIUS + BLUR_OUT - 1 (the blocked kernel reads that far).
            let wq = (radius + BLUR_OUT).div_ceil(4);
            let mut packed = vec![[0.0f32; 4]; wq];
            for (k, &v) in w.iter().enumerate() {
                packed[k / 4][k % 4] = v;
            }
            let acc = [
                Access::Read,
                Access::ReadWrite,
                Access::ReadWrite,
                Access::Uniform,
                Access::Uniform,
            ];
            let mk = |mode: u32| {
                element_kernel(
                    gpu,
                    "phase blur",
                    &[
                        Const::U32("MODE", mode),
                        Const::U32("RADIUS", radius as u32),
                        Const::U32("WQ", wq as u32),
                        Const::U32("OUT", BLUR_OUT as u32),
                        Const::U32("WG_X", WG_X),
                    ],
                    shaders::BLUR,
                    &acc,
                )
            };
            Some(((mk(0)?, mk(1)?), gpu.buffer_from("blur weights", &packed)?))
        } else {
            None
        };
        let sos_buf = gpu.buffer_from("biquad sections", &sos)?;
        let bintw_stride = if bintw_uniform { 16 } else { 8 };
        let bintw = gpu.buffer("ideal bin twiddles", (nbins * bintw_stride) as u64)?;
        let scale = if bins.is_empty() {
            1.0
        } else {
            2.0 / clip_len as f32
        };
        let mut levels = Vec::new();
        // [group][α] while building; stored as [α][group].
        let mut collapse_ffts: Vec<Vec<Option<BoundFft>>> = Vec::new();
        // One α, streaming filter, no blur: phase difference, Butterworth update and
        // amplification all ride in the collapse's first band FFT pass where it is fusable.
        let streaming_fusion = matches!(params.temporal, Temporal::Butterworth { .. })
            && params.alphas.len() == 1
            && params.sigma == 0.0;
        let mut phase_fused = Vec::new();
        for (l, shape) in pyr.shapes().into_iter().enumerate() {
            let n = shape.coefficients();
            let refc = gpu.buffer("reference coefficients", (n * 8) as u64)?;
            // The fused collapse pass keeps the filtered phase in registers: the buffer is for
            // the separate phase and amplify kernels, allocated in full only where they run.
            let dphi_bytes = (n * 4) as u64;
            let mut dphi = gpu.buffer(
                "filtered phase",
                if streaming_fusion { 4 } else { dphi_bytes },
            )?;
            let state_len = match (active[l], params.temporal) {
                (false, _) => 0,
                // f16: one u32 holds a section's (z1, z2).
                (true, Temporal::Butterworth { .. }) if f16_state => nsec * n,
                (true, Temporal::Butterworth { .. }) => 2 * nsec * n,
                (true, Temporal::Ideal) => 2 * bins.len() * n,
            };
            let state = gpu.buffer("temporal state", (state_len.max(2) * 4) as u64)?;
            let (phase_groups, gx) = gpu.grid((n as u64).div_ceil(WG_X as u64))?;
            let pp = gpu.buffer_from(
                "phase params",
                &[PhaseParams {
                    n: n as u32,
                    grid_x: gx,
                    pad0: 0,
                    scale,
                }],
            )?;
            let coef = pyr.coefficients(l);
            let mut keep = Vec::new();
            let mut amp_params = Vec::new();
            let mut amp_ffts = Vec::new();
            for &alpha in &params.alphas {
                let ap = gpu.buffer_from(
                    "amplify params",
                    &[AmpParams {
                        n: n as u32,
                        grid_x: gx,
                        alpha: alpha as f32,
                        pad0: 0,
                    }],
                )?;
                let amp = AmpBuffers {
                    coef,
                    dphi: &dphi,
                    refc: &refc,
                    params: &ap,
                    attenuate: params.attenuate,
                };
                let amplified = if streaming_fusion {
                    Amplified::Streaming(PhaseAmpBuffers {
                        amp,
                        state: &state,
                        sos: &sos_buf,
                        nsec: nsec as u32,
                        f16_state,
                    })
                } else {
                    Amplified::Filtered(amp)
                };
                amp_ffts.push(pyr.bind_amplified_collapse(gpu, fft, l, amplified)?);
                amp_params.push(ap);
            }
            let fused = streaming_fusion && amp_ffts.iter().all(Option::is_some);
            phase_fused.push(fused);
            if dphi.size() < dphi_bytes && !fused {
                dphi = gpu.buffer("filtered phase", dphi_bytes)?;
            }
            let phase_bind = gpu.bind(
                &k_phase,
                [
                    coef.into(),
                    (&refc).into(),
                    (&state).into(),
                    (&dphi).into(),
                    (&sos_buf).into(),
                    (&bintw).into(),
                    (&pp).into(),
                ],
            )?;
            let mut amp_binds = Vec::new();
            for ap in amp_params {
                amp_binds.push(gpu.bind(
                    &k_amp,
                    [
                        coef.into(),
                        (&refc).into(),
                        (&dphi).into(),
                        pyr.processed(l).into(),
                        (&ap).into(),
                    ],
                )?);
                keep.push(ap);
            }
            let mut blur_groups = [[0u32; 3]; 2];
            let blur_binds = match &blur_setup {
                Some(((k0, k1), weights)) => {
                    let tmp = gpu.buffer("blur scratch", (n * 8) as u64)?;
                    let (hb, wb, kk) = (shape.height, shape.width, shape.count());
                    // Horizontal: hb lines of wb; vertical: wb lines of hb; BLUR_OUT per
                    // invocation along the line.
                    let mut bind = |mode: usize, k: &Kernel| -> Result<Bindings> {
                        let len = if mode == 0 { wb } else { hb };
                        let lines = if mode == 0 { hb } else { wb };
                        let inv = (kk * lines * len.div_ceil(BLUR_OUT)) as u64;
                        let (groups, gx) = gpu.grid(inv.div_ceil(WG_X as u64))?;
                        blur_groups[mode] = groups;
                        let bp = gpu.buffer_from(
                            "blur params",
                            &[BlurParams {
                                hb: hb as u32,
                                wb: wb as u32,
                                k: kk as u32,
                                grid_x: gx,
                            }],
                        )?;
                        let b = gpu.bind(
                            k,
                            [
                                coef.into(),
                                (&dphi).into(),
                                (&tmp).into(),
                                weights.into(),
                                (&bp).into(),
                            ],
                        )?;
                        keep.push(bp);
                        Ok(b)
                    };
                    let (b0, b1) = (bind(0, k0)?, bind(1, k1)?);
                    keep.push(tmp);
                    Some((b0, b1))
                }
                None => None,
            };
            collapse_ffts.push(amp_ffts);
            keep.push(state);
            keep.push(pp);
            levels.push(LevelState {
                shape,
                dphi,
                refc,
                phase_bind,
                phase_groups,
                amp_binds,
                blur_binds,
                blur_groups,
                _keep: keep,
            });
        }
        let mut by_alpha: Vec<Vec<Option<BoundFft>>> =
            (0..params.alphas.len()).map(|_| Vec::new()).collect();
        for per_group in collapse_ffts {
            for (a, f) in per_group.into_iter().enumerate() {
                by_alpha[a].push(f);
            }
        }
        Ok(Magnifier {
            collapse_ffts: by_alpha,
            phase_fused,
            params: params.clone(),
            bank,
            pyr,
            levels,
            k_phase,
            k_phase_synth,
            k_amp,
            k_blur: blur_setup.map(|(k, _)| k),
            bintw,
            bintw_uniform,
            bins,
            clip_len,
            has_reference: false,
            analysed: 0,
            pushed: 0,
            denoise: None,
            downloads: (0..FRAMES_IN_FLIGHT)
                .map(|_| {
                    (0..params.alphas.len())
                        .map(|_| {
                            gpu.download_buffer("magnified frame", (height * width * 4) as u64)
                        })
                        .collect()
                })
                .collect(),
            active,
            with_residual,
            queue: Default::default(),
            next_slot: 0,
        })
    }

    /// Enhance every magnified frame on the GPU before it is read back (2-D Wiener or TVD, on
    /// the frame's own [0, 1] scale); `Denoise::None` turns it off.
    pub fn set_denoise(&mut self, gpu: &Gpu, method: &crate::denoise::Denoise) -> Result<()> {
        method.validate()?;
        if matches!(method, crate::denoise::Denoise::None) {
            self.denoise = None;
            return Ok(());
        }
        let (h, w) = (self.pyr.height(), self.pyr.width());
        let d = crate::denoise::Denoiser::new(gpu, h, w, method)?;
        let out = gpu.buffer("denoised frame", (h * w * 4) as u64)?;
        let bound = d.bind(gpu, self.pyr.frame_out(), &out)?;
        self.denoise = Some((bound, out));
        Ok(())
    }

    /// The parameters in force.
    pub fn params(&self) -> &MagnifyParams {
        &self.params
    }

    /// The filter bank in use.
    pub fn bank(&self) -> &FilterBank {
        &self.bank
    }

    /// The GPU pyramid (for trackers that reuse it).
    pub fn pyramid(&self) -> &GpuPyramid {
        &self.pyr
    }

    /// True when the temporal filter needs a first pass over the clip ([`Magnifier::analyse`]).
    pub fn needs_analysis(&self) -> bool {
        self.params.temporal == Temporal::Ideal
    }

    fn upload(&self, gpu: &Gpu, luma: &[f32]) -> Result<()> {
        let n = self.pyr.height() * self.pyr.width();
        if luma.len() != n {
            return Err(Error::param(
                "frame",
                format!(
                    "expected {}×{} = {n} samples, got {}",
                    self.pyr.width(),
                    self.pyr.height(),
                    luma.len()
                ),
            ));
        }
        gpu.write(self.pyr.frame_in(), 0, luma);
        Ok(())
    }

    /// Set the reference frame (its pyramid phase is what every frame is compared with).
    pub fn set_reference(&mut self, gpu: &Gpu, luma: &[f32]) -> Result<()> {
        self.upload(gpu, luma)?;
        let mut b = Batch::new();
        self.pyr.encode_build(&mut b);
        for (l, s) in self.levels.iter().enumerate() {
            let c = self.pyr.coefficients(l);
            b.copy(c, 0, &s.refc, 0, c.size());
        }
        gpu.submit(&b);
        self.has_reference = true;
        Ok(())
    }

    fn write_bintw(&self, gpu: &Gpu, t: usize, sign: f64) {
        let tw: Vec<[f32; 2]> = self
            .bins
            .iter()
            .map(|&j| {
                let m = (j * t) % self.clip_len;
                let th = sign * 2.0 * std::f64::consts::PI * m as f64 / self.clip_len as f64;
                [th.cos() as f32, th.sin() as f32]
            })
            .collect();
        if self.bintw_uniform {
            let padded: Vec<[f32; 4]> = tw.iter().map(|w| [w[0], w[1], 0.0, 0.0]).collect();
            gpu.write(&self.bintw, 0, &padded);
        } else {
            gpu.write(&self.bintw, 0, &tw);
        }
    }

    /// Ideal filter, pass 1: accumulate frame `t` (0-based, all `clip_len` frames in any order).
    pub fn analyse(&mut self, gpu: &Gpu, t: usize, luma: &[f32]) -> Result<()> {
        if !self.needs_analysis() {
            return Ok(());
        }
        if !self.has_reference {
            return Err(Error::param("reference", "set the reference frame first"));
        }
        if t >= self.clip_len {
            return Err(Error::param(
                "frame",
                format!("frame {t} is outside the {}-frame clip", self.clip_len),
            ));
        }
        self.upload(gpu, luma)?;
        self.write_bintw(gpu, t, -1.0);
        let mut b = Batch::new();
        self.pyr.encode_build(&mut b);
        b.stage("phase: ideal accumulate");
        for (_, s) in self.active_groups() {
            b.dispatch(&self.k_phase, &s.phase_bind, s.phase_groups);
        }
        gpu.submit(&b);
        self.analysed += 1;
        Ok(())
    }

    /// The band groups this magnifier processes, with their indices.
    fn active_groups(&self) -> impl Iterator<Item = (usize, &LevelState)> {
        self.levels
            .iter()
            .enumerate()
            .filter(|(g, _)| self.active[*g])
    }

    fn encode_phase<'a>(&'a self, b: &mut Batch<'a>) {
        b.stage("phase: temporal filter");
        let k = self.k_phase_synth.as_ref().unwrap_or(&self.k_phase);
        for (g, s) in self.active_groups() {
            if !self.phase_fused[g] {
                b.dispatch(k, &s.phase_bind, s.phase_groups);
            }
        }
        if let (Some((k0, k1)), true) = (&self.k_blur, self.params.sigma > 0.0) {
            b.stage("phase: blur");
            for (_, s) in self.active_groups() {
                let (b0, b1) = s.blur_binds.as_ref().expect("blur bindings");
                b.dispatch(k0, b0, s.blur_groups[0]);
                b.dispatch(k1, b1, s.blur_groups[1]);
            }
        }
    }

    /// Amplify into the processed bands, for the groups whose collapse does not load the
    /// amplified coefficients itself (see [`GpuPyramid::bind_amplified_collapse`]).
    fn encode_amplify<'a>(&'a self, b: &mut Batch<'a>, a: usize) {
        b.stage("amplify");
        for (g, s) in self.active_groups() {
            if self.collapse_ffts[a][g].is_none() {
                b.dispatch(&self.k_amp, &s.amp_binds[a], s.phase_groups);
            }
        }
    }

    fn encode_collapse<'a>(&'a self, b: &mut Batch<'a>, a: usize) {
        self.pyr.encode_collapse_part(
            b,
            Some(&self.active),
            self.with_residual,
            Some(&self.collapse_ffts[a]),
        );
    }

    /// Process frame `t` and return one magnified luma frame per α (same scale as the input).
    /// Butterworth: frames must come in order 0, 1, 2, …; ideal: after every frame was analysed.
    pub fn push(&mut self, gpu: &Gpu, t: usize, luma: &[f32]) -> Result<Vec<Vec<f32>>> {
        self.push_timed(gpu, t, luma, false).map(|(f, _)| f)
    }

    /// [`Magnifier::push`], optionally returning the GPU time of every stage.
    pub fn push_timed(
        &mut self,
        gpu: &Gpu,
        t: usize,
        luma: &[f32],
        timed: bool,
    ) -> Result<(Vec<Vec<f32>>, Vec<StageTime>)> {
        if !self.queue.is_empty() {
            return Err(Error::param("frame", "collect the submitted frames first"));
        }
        if self.denoise.is_none() && !timed {
            self.prepare(gpu, t, luma)?;
            self.submit_batched(gpu);
            return Ok((self.collect(gpu)?, Vec::new()));
        }
        self.run_sync(gpu, t, luma, timed)
    }

    /// One frame, every α, waiting for each (enhancement and timing need this).
    fn run_sync(
        &mut self,
        gpu: &Gpu,
        t: usize,
        luma: &[f32],
        timed: bool,
    ) -> Result<(Vec<Vec<f32>>, Vec<StageTime>)> {
        self.prepare(gpu, t, luma)?;
        let n = self.pyr.height() * self.pyr.width();
        let mut outs = Vec::with_capacity(self.params.alphas.len());
        let mut times = Vec::new();
        for a in 0..self.params.alphas.len() {
            let mut b = Batch::new();
            if a == 0 {
                self.pyr.encode_build(&mut b);
                self.encode_phase(&mut b);
            }
            self.encode_amplify(&mut b, a);
            self.encode_collapse(&mut b, a);
            if timed {
                times.extend(gpu.submit_timed(&b)?);
            } else {
                gpu.submit(&b);
            }
            match &self.denoise {
                Some((bound, out)) => {
                    bound.run(gpu)?;
                    outs.push(gpu.read::<f32>(out, 0, n)?);
                }
                None => outs.push(gpu.read::<f32>(self.pyr.frame_out(), 0, n)?),
            }
        }
        self.pushed += 1;
        Ok((outs, times))
    }

    /// Checks, the ideal filter's per-frame twiddles, and the upload of frame `t`.
    fn prepare(&mut self, gpu: &Gpu, t: usize, luma: &[f32]) -> Result<()> {
        if !self.has_reference {
            return Err(Error::param("reference", "set the reference frame first"));
        }
        if self.needs_analysis() {
            if self.analysed < self.clip_len {
                return Err(Error::param(
                    "ideal filter",
                    format!(
                        "pass 1 saw {} of {} frames; analyse every frame first",
                        self.analysed, self.clip_len
                    ),
                ));
            }
            self.write_bintw(gpu, t, 1.0);
        }
        self.upload(gpu, luma)
    }

    fn submit_batched(&mut self, gpu: &Gpu) {
        // Every α in one submission; the results come back with a single wait.
        let slot = self.next_slot;
        self.next_slot = (slot + 1) % FRAMES_IN_FLIGHT;
        let mut b = Batch::new();
        self.pyr.encode_build(&mut b);
        self.encode_phase(&mut b);
        for (a, dl) in self.downloads[slot].iter().enumerate() {
            self.encode_amplify(&mut b, a);
            self.encode_collapse(&mut b, a);
            b.download(self.pyr.frame_out(), dl);
        }
        let sub = gpu.submit(&b);
        self.queue.push_back(InFlight::Slot(slot, sub));
    }

    /// Start frame `t` on the GPU and return at once; [`Magnifier::collect`] gives the outputs
    /// in submission order. Up to [`FRAMES_IN_FLIGHT`] frames may be on the GPU at once (each
    /// has its own readback buffers; the next frame's upload is queued behind the previous
    /// frame's work), so decoding, GPU work and readback overlap.
    pub fn submit(&mut self, gpu: &Gpu, t: usize, luma: &[f32]) -> Result<()> {
        if self.queue.len() >= FRAMES_IN_FLIGHT {
            return Err(Error::param(
                "frame",
                format!("{FRAMES_IN_FLIGHT} frames are in flight; collect one first"),
            ));
        }
        if self.denoise.is_some() {
            // Enhancement reads back between steps (TVD checks its energy): run it now.
            let (outs, _) = self.run_sync(gpu, t, luma, false)?;
            self.queue.push_back(InFlight::Ready(outs));
            return Ok(());
        }
        self.prepare(gpu, t, luma)?;
        self.submit_batched(gpu);
        Ok(())
    }

    /// Frames submitted and not yet collected.
    pub fn in_flight(&self) -> usize {
        self.queue.len()
    }

    /// Wait for the oldest frame started by [`Magnifier::submit`]: one luma frame per α.
    pub fn collect(&mut self, gpu: &Gpu) -> Result<Vec<Vec<f32>>> {
        let n = self.pyr.height() * self.pyr.width();
        let outs = match self.queue.pop_front() {
            None => return Err(Error::param("frame", "no frame was submitted")),
            Some(InFlight::Ready(o)) => return Ok(o),
            Some(InFlight::Slot(slot, sub)) => {
                let dls: Vec<&crate::gpu::Download> = self.downloads[slot].iter().collect();
                let mut outs: Vec<Vec<f32>> = gpu.read_downloads_of(&dls, Some(&sub))?;
                for o in outs.iter_mut() {
                    o.truncate(n);
                }
                outs
            }
        };
        self.pushed += 1;
        Ok(outs)
    }

    /// Drain the pipeline: the output of the oldest frame submitted but not yet collected, if
    /// any (call until `None`). Butterworth output is ready as soon as its input has run and
    /// the ideal filter holds nothing back once pass 1 is done, so nothing else is buffered.
    pub fn flush(&mut self, gpu: &Gpu) -> Result<Option<Vec<Vec<f32>>>> {
        if self.queue.is_empty() {
            return Ok(None);
        }
        self.collect(gpu).map(Some)
    }

    /// Reconstruct frame `luma` with no phase change (α = 0 path without the temporal filter):
    /// the frame minus its high-pass residual content (plus it, with `keep_highpass`).
    pub fn reconstruct(&self, gpu: &Gpu, luma: &[f32]) -> Result<Vec<f32>> {
        self.upload(gpu, luma)?;
        let mut b = Batch::new();
        self.pyr.encode_build(&mut b);
        self.pyr.encode_passthrough(&mut b);
        self.pyr.encode_collapse(&mut b);
        gpu.submit(&b);
        gpu.read::<f32>(self.pyr.frame_out(), 0, luma.len())
    }

    /// Read back level `l`'s band coefficients of the last built frame (K images, complex).
    pub fn read_coefficients(&self, gpu: &Gpu, l: usize) -> Result<Vec<[f32; 2]>> {
        let n = self.levels[l].shape.coefficients();
        gpu.read(self.pyr.coefficients(l), 0, n)
    }

    /// The filtered phase of every coefficient of level `l` after the last frame: band-passed
    /// phase difference to the reference, radians, blurred when `sigma > 0` (layout of
    /// [`Magnifier::read_coefficients`]). `None` where the phase update runs inside the
    /// collapse's first pass and is never stored.
    pub fn read_filtered_phase(&self, gpu: &Gpu, l: usize) -> Result<Option<Vec<f32>>> {
        if self.phase_fused[l] {
            return Ok(None);
        }
        let n = self.levels[l].shape.coefficients();
        gpu.read(&self.levels[l].dphi, 0, n).map(Some)
    }

    /// Frames pushed so far.
    pub fn frames_pushed(&self) -> usize {
        self.pushed
    }
}

/// Split the band groups into passes whose temporal state fits `budget_bytes` of device memory
/// (each group's own state must fit one storage binding of `max_binding` bytes). Butterworth
/// state does not grow with the clip and always takes one pass.
pub fn plan_group_passes(
    bank: &FilterBank,
    params: &MagnifyParams,
    clip_len: usize,
    budget_bytes: u64,
    max_binding: u64,
) -> Result<Vec<Vec<bool>>> {
    let shapes = crate::pyramid::gpu::level_shapes(bank);
    if params.temporal != Temporal::Ideal {
        return Ok(vec![vec![true; shapes.len()]]);
    }
    let bins = ideal_kept_bins(clip_len, params.fps, params.band.0, params.band.1)?
        .into_iter()
        .filter(|&j| 2 * j < clip_len)
        .count() as u64;
    let mut passes: Vec<Vec<bool>> = Vec::new();
    let mut used = 0u64;
    for (g, s) in shapes.iter().enumerate() {
        let bytes = s.coefficients() as u64 * 8 * bins;
        if bytes > max_binding || bytes > budget_bytes {
            return Err(Error::param(
                "temporal",
                format!(
                    "the ideal filter over {clip_len} frames keeps {bins} DFT bins per coefficient: \
                     one band group alone needs {:.0} MiB, over the {:.0} MiB allowed; use \
                     --temporal butterworth (constant memory) or a shorter clip",
                    bytes as f64 / 1048576.0,
                    (max_binding.min(budget_bytes)) as f64 / 1048576.0
                ),
            ));
        }
        if passes.is_empty() || used.saturating_add(bytes) > budget_bytes {
            passes.push(vec![false; shapes.len()]);
            used = 0;
        }
        passes.last_mut().expect("a pass")[g] = true;
        used += bytes;
    }
    Ok(passes)
}
