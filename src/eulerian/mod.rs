//! The Eulerian engine (the paper's method), streaming: frames in, magnified frames out.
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
//!
//! What runs where is the [`MagnifyPlan`]'s (pure, [`plan`]); the magnifier allocates and binds
//! what the plan says: the pyramid stage ([`GpuPyramid`]) and the phase stage
//! ([`PhaseStage`]) give their hooks, the FFT engine fuses them into the band transforms.

pub mod plan;

use std::sync::{Arc, OnceLock};

use crate::error::{Error, Result};
use crate::fft::{BoundFft, FftEngine, TransformIo, TransformPlan, TransformSpec};
use crate::gpu::{Batch, Bindings, Gpu, GpuBuffer, Kernel, StageTime, StageTraffic, Traffic};
use crate::phase::amplify::Amplify;
use crate::phase::blur::Blur;
use crate::phase::{BoundPhase, PhaseOp, PhaseStage, Source};
use crate::pyramid::gpu::{GpuPyramid, LevelShape};

pub use crate::params::{Magnification, MagnifyParams, Temporal};
pub use crate::phase::blur::MAX_SIGMA;
pub use crate::phase::StatePrecision;
pub use plan::{Dataflow, EngineConfig, MagnifyPlan, MemoryEstimate, TrafficModel};

/// Frames [`Magnifier::submit`] may have on the GPU before [`Magnifier::collect`] must be called.
pub const FRAMES_IN_FLIGHT: usize = 3;

enum InFlight {
    /// Computed synchronously (enhancement reads back between steps).
    Ready(Vec<Vec<f32>>),
    /// On the GPU: readback slot and its submission.
    Slot(usize, crate::gpu::Submission),
}

/// One band group's bound work.
struct GroupExec {
    /// The ideal filter's analysis: the build's columns accumulating into the bins.
    analysis: Option<BoundFft>,
    /// The standalone phase kernel (Separate).
    phase_kernel: Option<BoundPhase>,
    /// The round trip (RoundTrip).
    round_trip: Option<BoundFft>,
    /// Per α: the collapse's first transform (Fused, Separate).
    firsts: Vec<BoundFft>,
    /// The collapse's last transform.
    last: BoundFft,
    /// The accumulate as its own kernel (Bluestein lengths).
    accumulate: Option<(Arc<Kernel>, Bindings, [u32; 3], Traffic)>,
    /// With a coefficient cache, per frame: the analysis (accumulating and keeping the
    /// coefficients) and the collapse's first transform reading them back.
    cached: Vec<(BoundFft, BoundFft)>,
    /// The coefficient cache's slots, one per frame (8 bytes per coefficient each).
    cache: Vec<GpuBuffer>,
}

/// The streaming magnifier for one frame size.
pub struct Magnifier {
    plan: MagnifyPlan,
    params: MagnifyParams,
    pyr: GpuPyramid,
    phase: PhaseStage,
    _amp: Amplify,
    blur: Option<Blur>,
    groups: Vec<Option<GroupExec>>,
    /// Plain collapse transforms (reconstruction), made on first use.
    plain: OnceLock<Vec<BoundFft>>,
    clip_len: usize,
    has_reference: bool,
    /// The ideal filter's reference frame as given (4 bytes per pixel on the host): analysing
    /// the same samples again copies its pyramid instead of building it.
    reference_luma: Vec<f32>,
    analysed: usize,
    pushed: usize,
    denoise: Option<(crate::denoise::BoundDenoiser, GpuBuffer)>,
    with_residual: bool,
    /// Readback buffers: [slot][α]; one slot per frame in flight.
    downloads: Vec<Vec<crate::gpu::Download>>,
    queue: std::collections::VecDeque<InFlight>,
    next_slot: usize,
}

impl std::fmt::Debug for Magnifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Magnifier")
            .field("params", &self.params)
            .field("pyramid", &self.pyr)
            .finish()
    }
}

impl Magnifier {
    /// Device memory needed for frames of `height × width` with `params` and a clip of
    /// `clip_len` frames (used only by the ideal filter), as planned for a CPU adapter (the
    /// buffers are the same on GPUs but for the FFT scratch). [`MagnifyPlan::new`] plans for a
    /// given device.
    pub fn memory_estimate(
        height: usize,
        width: usize,
        params: &MagnifyParams,
        clip_len: usize,
    ) -> Result<MemoryEstimate> {
        Ok(MagnifyPlan::new(
            height,
            width,
            params,
            clip_len,
            &crate::gpu::DeviceLimits::cpu_profile(),
            &EngineConfig::default(),
        )?
        .memory)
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

    /// The plan a magnifier made with `fft` on `gpu` would follow (`config`: the caller's
    /// overrides; the FFT's configuration is `fft`'s).
    pub fn plan(
        gpu: &Gpu,
        fft: &FftEngine,
        height: usize,
        width: usize,
        params: &MagnifyParams,
        clip_len: usize,
        config: &EngineConfig,
    ) -> Result<MagnifyPlan> {
        let config = EngineConfig {
            fft: Some(*fft.config()),
            ..*config
        };
        MagnifyPlan::new(height, width, params, clip_len, &gpu.limits(), &config)
    }

    /// A magnifier that processes only the band groups marked in `active` (all when `None`)
    /// and adds the residual only when `with_residual`: its outputs are partial frames that sum,
    /// over a partition of the groups, to the whole magnified frame. This is how a whole-clip
    /// (ideal) run that does not fit the device is done in several passes
    /// ([`MagnifyPlan::ideal_passes`], [`driver::magnify_clip`]).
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
        let plan = Self::plan(
            gpu,
            fft,
            height,
            width,
            params,
            clip_len,
            &EngineConfig::default(),
        )?;
        Self::from_plan(gpu, fft, plan, active, with_residual)
    }

    /// Allocate and bind what `plan` says (made with [`Magnifier::plan`] for this `gpu` and
    /// `fft`), for the groups in `active` (all when `None`), with the residual or not.
    pub fn from_plan(
        gpu: &Gpu,
        fft: &FftEngine,
        plan: MagnifyPlan,
        active: Option<Vec<bool>>,
        with_residual: bool,
    ) -> Result<Magnifier> {
        // The kernels' pipelines build side by side while the buffers are made.
        gpu.parallel_builds(|| Self::build(gpu, fft, plan, active, with_residual))
    }

    fn build(
        gpu: &Gpu,
        fft: &FftEngine,
        plan: MagnifyPlan,
        active: Option<Vec<bool>>,
        with_residual: bool,
    ) -> Result<Magnifier> {
        let params = plan.params.clone();
        let n_groups = plan.groups.len();
        let active = active.unwrap_or_else(|| vec![true; n_groups]);
        if active.len() != n_groups {
            return Err(Error::param(
                "band groups",
                format!("{} flags for {n_groups} band groups", active.len()),
            ));
        }
        if plan.fft != *fft.config() {
            return Err(Error::gpu(
                "the plan was made for another FFT configuration than this engine's",
            ));
        }
        let shapes: Vec<LevelShape> = plan.groups.iter().map(|g| g.shape.clone()).collect();
        let pyr = GpuPyramid::with_groups(
            gpu,
            fft,
            plan.bank(),
            params.keep_highpass,
            Some(&plan.pad),
            shapes.clone(),
            plan.filters,
        )?;
        let layouts: Vec<_> = plan.groups.iter().map(|g| g.state_layout).collect();
        let phase = PhaseStage::new(
            gpu,
            plan.phase.clone(),
            &plan.coefficient_counts(),
            &layouts,
            &active,
        )?;
        let amp = Amplify::new(gpu, &params.alphas, params.attenuate)?;
        let blur = if params.sigma > 0.0 {
            let bufs: Vec<Option<(&GpuBuffer, &GpuBuffer)>> = (0..n_groups)
                .map(|g| {
                    (active[g] && plan.groups[g].dataflow == Dataflow::Separate)
                        .then(|| (pyr.coefficients(g), phase.filtered_phase(g)))
                })
                .collect();
            Some(Blur::new(gpu, params.sigma, &shapes, &bufs)?)
        } else {
            None
        };
        let bind = |p: &TransformPlan, io: TransformIo<'_>| fft.bind_plan(gpu, p, &io);
        let mut groups = Vec::with_capacity(n_groups);
        for (g, gp) in plan.groups.iter().enumerate() {
            if !active[g] {
                groups.push(None);
                continue;
            }
            let analysis = match &gp.analysis_columns {
                // With the cache every frame has its own analysis (below).
                Some(_) if plan.coefficient_cache => None,
                Some(p) => {
                    let hook = phase.accumulate_store(g, None)?;
                    Some(bind(
                        p,
                        TransformIo {
                            input: Some(pyr.rows(g)),
                            store: Some(&hook),
                            ..Default::default()
                        },
                    )?)
                }
                None => None,
            };
            let acc_hook = pyr.accumulate_hook(g, gp.last);
            let last = if gp.accumulate_kernel {
                bind(
                    &gp.collapse_last,
                    TransformIo {
                        input: Some(pyr.work(g)),
                        output: Some(pyr.work(g)),
                        ..Default::default()
                    },
                )?
            } else {
                bind(
                    &gp.collapse_last,
                    TransformIo {
                        input: Some(pyr.work(g)),
                        store: Some(&acc_hook),
                        ..Default::default()
                    },
                )?
            };
            let accumulate = if gp.accumulate_kernel {
                Some(pyr.accumulate_step(gpu, g)?)
            } else {
                None
            };
            let (round_trip, phase_kernel, firsts) = match gp.dataflow {
                Dataflow::RoundTrip => {
                    let hook = phase.fused_between(g, &amp, 0);
                    let rt = bind(
                        gp.round_trip.as_ref().expect("planned"),
                        TransformIo {
                            input: Some(pyr.rows(g)),
                            output: Some(pyr.work(g)),
                            between: Some(&hook),
                            ..Default::default()
                        },
                    )?;
                    (Some(rt), None, Vec::new())
                }
                Dataflow::Fused | Dataflow::Separate => {
                    let (source, kernel) = if gp.dataflow == Dataflow::Fused {
                        (Source::Filter, None)
                    } else {
                        (
                            Source::Stored,
                            Some(phase.bind(gpu, g, pyr.coefficients(g), PhaseOp::Filter)?),
                        )
                    };
                    let mut firsts = Vec::new();
                    for a in 0..params.alphas.len() {
                        let hook = phase.fused_load(g, source, &amp, a, pyr.coefficients(g));
                        firsts.push(bind(
                            gp.collapse_first.as_ref().expect("planned"),
                            TransformIo {
                                output: Some(pyr.work(g)),
                                load: Some(&hook),
                                ..Default::default()
                            },
                        )?);
                    }
                    (None, kernel, firsts)
                }
            };
            let mut cached = Vec::new();
            let mut cache = Vec::new();
            if plan.coefficient_cache {
                let n = gp.shape.coefficients();
                for _ in 0..plan.clip_len {
                    cache.push(gpu.buffer("coefficient cache", (n * 8) as u64)?);
                }
                for slot in &cache {
                    let keep = phase.accumulate_store(g, Some(slot))?;
                    let analysis = bind(
                        gp.analysis_columns.as_ref().expect("ideal"),
                        TransformIo {
                            input: Some(pyr.rows(g)),
                            store: Some(&keep),
                            ..Default::default()
                        },
                    )?;
                    let hook = phase.fused_load(g, Source::Filter, &amp, 0, slot);
                    let first = bind(
                        gp.collapse_first.as_ref().expect("planned"),
                        TransformIo {
                            output: Some(pyr.work(g)),
                            load: Some(&hook),
                            ..Default::default()
                        },
                    )?;
                    cached.push((analysis, first));
                }
            }
            groups.push(Some(GroupExec {
                analysis,
                phase_kernel,
                round_trip,
                firsts,
                last,
                accumulate,
                cached,
                cache,
            }));
        }
        let (height, width) = (plan.height, plan.width);
        let clip_len = plan.clip_len;
        Ok(Magnifier {
            downloads: (0..FRAMES_IN_FLIGHT)
                .map(|_| {
                    (0..params.alphas.len())
                        .map(|_| {
                            gpu.download_buffer("magnified frame", (height * width * 4) as u64)
                        })
                        .collect()
                })
                .collect(),
            plan,
            params,
            pyr,
            phase,
            _amp: amp,
            blur,
            groups,
            plain: OnceLock::new(),
            clip_len,
            has_reference: false,
            reference_luma: Vec::new(),
            analysed: 0,
            pushed: 0,
            denoise: None,
            with_residual,
            queue: Default::default(),
            next_slot: 0,
        })
    }

    /// The plan this magnifier follows.
    pub fn magnify_plan(&self) -> &MagnifyPlan {
        &self.plan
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
    pub fn bank(&self) -> &crate::pyramid::FilterBank {
        self.plan.bank()
    }

    /// The GPU pyramid (its groups and buffers). Its bands follow [`Self::bank`]: on one-sided
    /// crops a band is demodulated by its crop's centre frequency and may be held as its
    /// conjugate ([`crate::pyramid::BandFilter::conjugate`]), so its phase is not the
    /// symmetric bank's; trackers and the displacement field build their own pyramids.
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
        for g in 0..self.groups.len() {
            let c = self.pyr.coefficients(g);
            b.copy(c, 0, self.phase.reference(g), 0, c.size());
        }
        gpu.submit(&b);
        self.has_reference = true;
        if self.needs_analysis() {
            self.reference_luma.clear();
            self.reference_luma.extend_from_slice(luma);
        }
        Ok(())
    }

    /// The band groups this magnifier processes, with their indices.
    fn active_groups(&self) -> impl Iterator<Item = (usize, &GroupExec)> {
        self.groups
            .iter()
            .enumerate()
            .filter_map(|(g, e)| e.as_ref().map(|e| (g, e)))
    }

    /// Ideal filter, pass 1: accumulate frame `t` (0-based, all `clip_len` frames in any order).
    /// The reference frame (samples equal, bit for bit, to those given to
    /// [`Magnifier::set_reference`]) is not built again: it adds nothing to the bins, and its
    /// coefficients are the reference's.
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
        let mut b = Batch::new();
        let bytes = bytemuck::cast_slice::<f32, u8>;
        if bytes(luma) == bytes(&self.reference_luma) {
            // The reference frame itself (the same samples): its phase difference is zero, so
            // it adds nothing to the bins, and its pyramid is the reference's, copied into the
            // frame's cache slot instead of built again.
            for (g, e) in self.active_groups() {
                if let Some(slot) = e.cache.get(t) {
                    let r = self.phase.reference(g);
                    b.copy(r, 0, slot, 0, r.size());
                }
            }
        } else {
            self.upload(gpu, luma)?;
            self.phase.write_bin_twiddles(gpu, t, -1.0);
            self.encode_analysis(&mut b, t);
        }
        gpu.submit(&b);
        self.analysed += 1;
        Ok(())
    }

    /// One analysis frame of the ideal filter, timed per stage on the GPU (as
    /// [`Gpu::submit_timed`]; for profiling).
    pub fn time_analysis(&mut self, gpu: &Gpu, t: usize, luma: &[f32]) -> Result<Vec<StageTime>> {
        self.upload(gpu, luma)?;
        self.phase.write_bin_twiddles(gpu, t, -1.0);
        let mut b = Batch::new();
        self.encode_analysis(&mut b, t);
        gpu.submit_timed(&b)
    }

    fn encode_analysis<'a>(&'a self, b: &mut Batch<'a>, t: usize) {
        self.pyr.encode_frame_fft(b);
        b.stage(plan::STAGE_BANDS);
        for (g, e) in self.active_groups() {
            self.pyr.build_rows(g).encode(b);
            match e.cached.get(t) {
                Some((a, _)) => a.encode(b),
                None => {
                    if let Some(a) = &e.analysis {
                        a.encode(b);
                    }
                }
            }
        }
    }

    /// The build and the phase stage of frame `t`.
    fn encode_front<'a>(&'a self, b: &mut Batch<'a>) {
        self.pyr.encode_frame_fft(b);
        if self.plan.coefficient_cache {
            // The synthesis collapses the coefficients the analysis kept.
            return;
        }
        b.stage(plan::STAGE_BANDS);
        for (g, _) in self.active_groups() {
            self.pyr.build_rows(g).encode(b);
            if self.plan.groups[g].dataflow != Dataflow::RoundTrip {
                self.pyr.build_columns(g).encode(b);
            }
        }
        let phase_work = self
            .active_groups()
            .any(|(_, e)| e.round_trip.is_some() || e.phase_kernel.is_some());
        if phase_work {
            b.stage(plan::STAGE_PHASE);
            for (g, e) in self.active_groups() {
                if let Some(rt) = &e.round_trip {
                    rt.encode(b);
                }
                if let Some(k) = &e.phase_kernel {
                    k.encode(b);
                }
                if let Some(bl) = &self.blur {
                    bl.encode(b, g);
                }
            }
        }
    }

    /// The collapse of α number `a` of frame `t`.
    fn encode_collapse<'a>(&'a self, b: &mut Batch<'a>, a: usize, t: usize) {
        self.pyr.encode_collapse_start(b, self.with_residual);
        for (_, e) in self.active_groups() {
            match e.cached.get(t) {
                Some((_, f)) => f.encode(b),
                None => {
                    if let Some(f) = e.firsts.get(a) {
                        f.encode(b);
                    }
                }
            }
            e.last.encode(b);
            if let Some((k, bind, groups, t)) = &e.accumulate {
                b.dispatch_traffic(k, bind, *groups, *t);
            }
        }
        self.pyr.encode_collapse_finish(b);
    }

    /// What one streaming frame records, per stage (dispatches and declared traffic), without
    /// running it: what the plan's [`TrafficModel`] must equal.
    pub fn encoded_traffic(&self) -> Vec<StageTraffic> {
        let mut b = Batch::new();
        self.encode_front(&mut b);
        for a in 0..self.params.alphas.len() {
            self.encode_collapse(&mut b, a, 0);
        }
        b.traffic()
    }

    /// What one analysis frame of the ideal filter records.
    pub fn encoded_analysis_traffic(&self) -> Vec<StageTraffic> {
        let mut b = Batch::new();
        self.encode_analysis(&mut b, 0);
        b.traffic()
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
            self.submit_batched(gpu, t);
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
                self.encode_front(&mut b);
            }
            self.encode_collapse(&mut b, a, t);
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
            if t >= self.clip_len {
                return Err(Error::param(
                    "frame",
                    format!("frame {t} is outside the {}-frame clip", self.clip_len),
                ));
            }
            if self.analysed < self.clip_len {
                return Err(Error::param(
                    "ideal filter",
                    format!(
                        "pass 1 saw {} of {} frames; analyse every frame first",
                        self.analysed, self.clip_len
                    ),
                ));
            }
            self.phase.write_bin_twiddles(gpu, t, 1.0);
        }
        self.upload(gpu, luma)
    }

    fn submit_batched(&mut self, gpu: &Gpu, t: usize) {
        // Every α in one submission; the results come back with a single wait.
        let slot = self.next_slot;
        self.next_slot = (slot + 1) % FRAMES_IN_FLIGHT;
        let mut b = Batch::new();
        self.encode_front(&mut b);
        for (a, dl) in self.downloads[slot].iter().enumerate() {
            self.encode_collapse(&mut b, a, t);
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
        self.submit_batched(gpu, t);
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

    /// Reconstruct frame `luma` with no phase change: the frame minus its high-pass residual
    /// content (plus it, with `keep_highpass`).
    pub fn reconstruct(&self, gpu: &Gpu, luma: &[f32]) -> Result<Vec<f32>> {
        self.upload(gpu, luma)?;
        if self.plain.get().is_none() {
            let fft = FftEngine::with_config(self.plan.fft);
            let mut v = Vec::new();
            for (g, gp) in self.plan.groups.iter().enumerate() {
                let layout = match gp.last {
                    crate::pyramid::gpu::Last::Columns => {
                        crate::pyramid::gpu::rows_layout(&gp.shape)
                    }
                    crate::pyramid::gpu::Last::Rows => {
                        crate::pyramid::gpu::columns_layout(&gp.shape)
                    }
                };
                let spec = TransformSpec {
                    in_place: false,
                    ..TransformSpec::plain(layout, crate::fft::Direction::Forward)
                };
                let p = fft.plan(gpu, spec)?;
                v.push(fft.bind_plan(
                    gpu,
                    &p,
                    &TransformIo {
                        input: Some(self.pyr.coefficients(g)),
                        output: Some(self.pyr.work(g)),
                        ..Default::default()
                    },
                )?);
            }
            let _ = self.plain.set(v);
        }
        let plain = self.plain.get().expect("set");
        let mut b = Batch::new();
        self.pyr.encode_build(&mut b);
        self.pyr.encode_collapse_start(&mut b, true);
        for (g, first) in plain.iter().enumerate() {
            first.encode(&mut b);
            match &self.groups[g] {
                Some(e) => {
                    e.last.encode(&mut b);
                    if let Some((k, bind, groups, t)) = &e.accumulate {
                        b.dispatch_traffic(k, bind, *groups, *t);
                    }
                }
                None => {
                    return Err(Error::param(
                        "band groups",
                        "reconstruction needs a magnifier of every band group",
                    ))
                }
            }
        }
        self.pyr.encode_collapse_finish(&mut b);
        gpu.submit(&b);
        gpu.read::<f32>(self.pyr.frame_out(), 0, luma.len())
    }

    /// Band coefficients of group `g` of the frame last uploaded (its pyramid is built again;
    /// the group's band images, complex, as [`Self::bank`] crops and holds them).
    pub fn read_coefficients(&self, gpu: &Gpu, g: usize) -> Result<Vec<[f32; 2]>> {
        let mut b = Batch::new();
        self.pyr.encode_build(&mut b);
        gpu.submit(&b);
        let n = self.plan.groups[g].shape.coefficients();
        gpu.read(self.pyr.coefficients(g), 0, n)
    }

    /// The filtered phase of every coefficient of group `g` after the last frame: band-passed
    /// phase difference to the reference, radians, blurred when `sigma > 0` (layout of
    /// [`Magnifier::read_coefficients`]). `None` where the dataflow computes it inside a band
    /// transform and never stores it.
    pub fn read_filtered_phase(&self, gpu: &Gpu, g: usize) -> Result<Option<Vec<f32>>> {
        if self.plan.groups[g].dataflow != Dataflow::Separate {
            return Ok(None);
        }
        let n = self.plan.groups[g].shape.coefficients();
        gpu.read(self.phase.filtered_phase(g), 0, n).map(Some)
    }

    /// Frames pushed so far.
    pub fn frames_pushed(&self) -> usize {
        self.pushed
    }
}
