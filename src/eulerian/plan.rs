//! The plan of a magnification: pure host code, testable without a GPU and for devices that
//! are not here.
//!
//! [`MagnifyPlan::new`] takes a frame size, the [`MagnifyParams`], the device limits and the
//! [`EngineConfig`], and decides everything the [`super::Magnifier`] then allocates and binds:
//! the padded grid (Bluestein lengths are padded to the next 7-smooth size when the model says
//! that is cheaper), the band groups (split into slices of bands so every buffer binding stays
//! within the device's limit), the dataflow of every group ([`Dataflow`]), each transform's
//! execution, radices and fusions ([`TransformPlan`]), the filter state's layout, the ideal
//! filter's passes over band groups, the device memory, and a traffic and dispatch model of one
//! frame ([`TrafficModel`]: bytes read and written per stage, dispatches), which a test checks
//! against what one encoded frame records.

use serde::Serialize;

use super::{MagnifyParams, Temporal};
use crate::error::{Error, Result};
use crate::fft::transform::fits_workgroup;
use crate::fft::{
    Direction, FftConfig, HookTraffic, LoadSpec, Skip, StoreSpec, Strided, TransformPlan,
    TransformSpec,
};
use crate::gpu::{AdapterClass, DeviceLimits, Traffic};
use crate::phase::{self, Filter, PhaseSpec, StateLayout, StatePrecision};
use crate::pyramid::filters::{Crops, Depth, FilterBank};
use crate::pyramid::gpu::{
    accumulate_traffic, band_load_traffic, build_columns_spec, build_rows_spec, collapse_last_spec,
    columns_layout, level_shapes, rows_layout, split_groups, BandSupport, FilterSource, Last,
    LevelShape,
};
use crate::pyramid::{PadMode, PadPlan, PyramidSpec};
use crate::temporal::{ideal_kept_bins, Butterworth};

/// Stage names, as the magnifier records them and the model counts them.
pub const STAGE_FRAME_FFT: &str = "pyramid: frame FFT";
/// The build's band transforms.
pub const STAGE_BANDS: &str = "pyramid: bands";
/// The phase stage (its own kernels, or the round trip that carries it).
pub const STAGE_PHASE: &str = "phase";
/// The collapse's band transforms.
pub const STAGE_COLLAPSE: &str = "collapse: bands";
/// The collapse's inverse frame FFT and store.
pub const STAGE_FRAME_IFFT: &str = "collapse: frame FFT";

/// How a band group's coefficients go from the spectrum back into it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Dataflow {
    /// Three dispatches (GPUs): the row inverse FFT loading `spectrum · filter`; one workgroup
    /// kernel that runs the column inverse FFT, the phase difference, the temporal update and
    /// the amplification, and the column forward FFT without leaving workgroup memory; the row
    /// forward FFT whose store adds `2 · filter · band` into the spectrum.
    RoundTrip,
    /// Rows first (CPU adapters, global passes): the build's rows (band load) and columns into
    /// the coefficients; the collapse's rows load them amplified, with the filter run in that
    /// load; its columns end in the accumulate.
    Fused,
    /// Build into the coefficients, the phase stage's own kernel (and blur) stores the
    /// filtered phase, then per α the collapse loads the coefficients amplified by it (several
    /// α, the phase blur, or forced for comparison).
    Separate,
}

/// The caller's overrides of what the plan chooses (configuration, not environment).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct EngineConfig {
    /// FFT execution and tuning; `None`: by adapter class ([`FftConfig::for_class`]).
    pub fft: Option<FftConfig>,
    /// Dataflow for every group where it can run; `None`: the plan's choice. Several α or a
    /// phase blur run separate whatever is asked; the ideal filter's synthesis from its
    /// coefficient cache runs fused unless separate is asked (which keeps no cache; with
    /// [`EngineConfig::no_coefficient_cache`] round-trip runs there).
    pub dataflow: Option<Dataflow>,
    /// Never pad Bluestein lengths to 7-smooth sizes (the reference method's grid).
    pub no_fast_padding: bool,
    /// Never keep the ideal filter's coefficients between its passes (rebuild them instead).
    pub no_coefficient_cache: bool,
    /// Where the band hooks get the filters' gains; `None`: computed in the kernel on GPUs,
    /// read from memory on CPU adapters.
    pub filters: Option<FilterSource>,
    /// Band crops: symmetric about DC, or one-sided on the largest levels
    /// ([`FilterBank::one_sided`], [`one_sided_levels`]); `None`: one-sided on the levels
    /// large enough to pay for their extra groups ([`ONE_SIDED_MIN_COEFFICIENTS`]),
    /// `Some(OneSided)`: on every level of at least [`ONE_SIDED_MIN_SHARE`] whatever its size.
    /// With a phase blur (`sigma > 0`, whose σ is in the symmetric crops' band pixels) crops
    /// stay symmetric.
    pub crops: Option<Crops>,
}

impl EngineConfig {
    /// The FFT configuration a run follows on an adapter of `class`: [`EngineConfig::fft`]
    /// where the caller gave one, otherwise the class's ([`FftConfig::for_class`]).
    pub fn fft_config(&self, class: AdapterClass) -> FftConfig {
        self.fft.unwrap_or_else(|| FftConfig::for_class(class))
    }
}

/// A level whose bands hold less than this share of the bank's coefficients keeps its
/// symmetric crops: one-sided crops would save under 2.5 % of the band traffic there, for three
/// more band groups (their dispatches) per level.
pub const ONE_SIDED_MIN_SHARE: f64 = 1.0 / 12.0;

/// Nor does a level of fewer coefficients than this: its four groups' kernels and dispatches
/// cost more than the traffic they save (lavapipe, `bench`, Butterworth-2, symmetric /
/// one-sided on every level of at least 1/12 of the bank: 300×150 92 / 112 ms per frame,
/// 500×250 248 / 205, 640×360 488 / 390, 1000×500 1068 / 880).
pub const ONE_SIDED_MIN_COEFFICIENTS: usize = 1 << 19;

/// How many of `bank`'s levels (from the finest, the largest) get one-sided crops: those
/// holding at least [`ONE_SIDED_MIN_SHARE`] of its band coefficients and at least
/// `min_coefficients` (the plan's default [`ONE_SIDED_MIN_COEFFICIENTS`], so frames below
/// about 500×250 keep symmetric crops; 0 where the caller asks for one-sided crops).
pub fn one_sided_levels(bank: &FilterBank, min_coefficients: usize) -> usize {
    let total = bank.band_coefficients() as f64;
    (0..bank.levels)
        .take_while(|&l| {
            let n = bank.level_coefficients(l);
            n as f64 >= ONE_SIDED_MIN_SHARE * total && n >= min_coefficients
        })
        .count()
}

/// Bytes and dispatches one stage of a frame moves.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct StageModel {
    /// Stage name.
    pub stage: String,
    /// Bytes read and written.
    pub traffic: Traffic,
    /// Dispatches.
    pub dispatches: usize,
}

/// The traffic and dispatch model of one frame (all α).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct TrafficModel {
    /// Per stage, in order.
    pub stages: Vec<StageModel>,
    /// All stages' bytes.
    pub bytes_per_frame: u64,
    /// All stages' dispatches.
    pub dispatches_per_frame: usize,
}

impl TrafficModel {
    fn add(&mut self, stage: &str, t: Traffic, dispatches: usize) {
        if dispatches == 0 && t.total() == 0 {
            return;
        }
        match self.stages.iter_mut().find(|s| s.stage == stage) {
            Some(s) => {
                s.traffic += t;
                s.dispatches += dispatches;
            }
            None => self.stages.push(StageModel {
                stage: stage.to_string(),
                traffic: t,
                dispatches,
            }),
        }
        self.bytes_per_frame += t.total();
        self.dispatches_per_frame += dispatches;
    }

    fn add_plan(
        &mut self,
        stage: &str,
        plan: &TransformPlan,
        load: HookTraffic,
        store: HookTraffic,
        between: HookTraffic,
    ) {
        let t = plan
            .traffic(load, store, between)
            .into_iter()
            .fold(Traffic::default(), |a, b| a + b);
        self.add(stage, t, plan.dispatches());
    }
}

/// Device memory a magnification needs, bytes, by purpose.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct MemoryEstimate {
    /// Pyramid: filters, band coefficients, row and working buffers, full-frame buffers.
    pub pyramid: u64,
    /// Reference coefficients, filtered phase, blur scratch.
    pub phase: u64,
    /// Temporal filter state (Butterworth sections or ideal DFT bins).
    pub temporal_state: u64,
    /// FFT scratch shared between transforms.
    pub fft_scratch: u64,
    /// Everything.
    pub total: u64,
}

/// The plan of one band group.
#[derive(Clone, Debug, Serialize)]
pub struct GroupPlan {
    /// The bands.
    pub shape: LevelShape,
    /// Its dataflow.
    pub dataflow: Dataflow,
    /// Where its filter state lives.
    pub state_layout: StateLayout,
    /// Fractions of live rows and columns (support skipping).
    pub live_rows: f64,
    /// See `live_rows`.
    pub live_cols: f64,
    /// The build's row transforms (band load).
    pub build_rows: TransformPlan,
    /// The build's column transforms into the coefficients.
    pub build_columns: TransformPlan,
    /// The ideal filter's analysis: the build's column transforms with the accumulation.
    pub analysis_columns: Option<TransformPlan>,
    /// The round trip (RoundTrip).
    pub round_trip: Option<TransformPlan>,
    /// The collapse's first transform (Fused, Separate).
    pub collapse_first: Option<TransformPlan>,
    /// The collapse's last transform (its store accumulates, unless `accumulate_kernel`).
    pub collapse_last: TransformPlan,
    /// The accumulate runs as its own kernel after a plain last transform (Bluestein lengths).
    pub accumulate_kernel: bool,
    /// Which transform runs last in the collapse.
    pub last: Last,
}

/// The whole plan.
#[derive(Clone, Debug, Serialize)]
pub struct MagnifyPlan {
    /// What is magnified.
    pub params: MagnifyParams,
    /// Frames the ideal filter sees (1 for Butterworth).
    pub clip_len: usize,
    /// Frame rows, px.
    pub height: usize,
    /// Frame columns, px.
    pub width: usize,
    /// Where the frame sits in the pyramid's grid.
    pub pad: PadPlan,
    /// Whether the grid was padded to 7-smooth sizes for speed (not asked for).
    pub fast_padding: bool,
    /// The limits planned against.
    pub limits: DeviceLimits,
    /// FFT configuration.
    pub fft: FftConfig,
    /// The phase stage.
    pub phase: PhaseSpec,
    /// Band groups.
    pub groups: Vec<GroupPlan>,
    /// The frame FFTs (forward, inverse), rows then columns.
    pub frame_ffts: [TransformPlan; 4],
    /// The ideal filter's passes over band groups (one pass: all groups).
    pub ideal_passes: Vec<Vec<bool>>,
    /// The ideal filter's analysis keeps every frame's coefficients on the device and its
    /// synthesis collapses them without building the pyramid again.
    pub coefficient_cache: bool,
    /// Levels (from the finest) whose bands are on one-sided crops ([`FilterBank::one_sided`];
    /// 0: every crop symmetric about DC).
    pub one_sided_levels: usize,
    /// Where the build's band load and the collapse's accumulate get the filters' gains
    /// (stored wherever a Bluestein collapse's accumulate kernel reads them).
    pub filters: FilterSource,
    /// Device memory.
    pub memory: MemoryEstimate,
    /// One frame of the streaming pass (the ideal filter's synthesis pass), all α.
    pub model: TrafficModel,
    /// One frame of the ideal filter's analysis pass (empty for Butterworth).
    pub analysis_model: TrafficModel,
    #[serde(skip)]
    pub(crate) bank: FilterBank,
}

fn butterworth_of(params: &MagnifyParams) -> Result<Option<Butterworth>> {
    match params.temporal {
        Temporal::Butterworth { order } => Ok(Some(Butterworth::bandpass(
            order,
            params.fps,
            params.band.0,
            params.band.1,
        )?)),
        Temporal::Ideal => Ok(None),
    }
}

/// The bank and padding for a frame: the caller's, or (Bluestein lengths, no padding asked for)
/// reflect-padded to the next 7-smooth size when the model of the frame-sized transforms says
/// that is cheaper.
fn grid(
    height: usize,
    width: usize,
    spec: &PyramidSpec,
    config: &EngineConfig,
    fft: &FftConfig,
    limits: &DeviceLimits,
) -> Result<(FilterBank, PadPlan, bool)> {
    let smooth = |n: usize| crate::fft::next_fast_len(n) == n;
    let asked = spec.pad.mode != PadMode::None || spec.pad.margin_px.is_some();
    if asked || config.no_fast_padding || (smooth(height) && smooth(width)) {
        let (bank, pad) = FilterBank::for_frame(height, width, spec)?;
        return Ok((bank, pad, false));
    }
    let (ph, pw) = (
        crate::fft::next_fast_len(height),
        crate::fft::next_fast_len(width),
    );
    let cost = |h: usize, w: usize| -> Result<u64> {
        let mut b = 0;
        for (layout, dir) in [
            (Strided::rows(w, h, 0), Direction::Forward),
            (Strided::columns(h, w, 1, 0), Direction::Forward),
        ] {
            let p = TransformPlan::new(TransformSpec::plain(layout, dir), fft, limits)?;
            b += p
                .traffic(
                    HookTraffic::default(),
                    HookTraffic::default(),
                    HookTraffic::default(),
                )
                .iter()
                .map(|t| t.total())
                .sum::<u64>();
        }
        Ok(b)
    };
    if cost(ph, pw)? >= cost(height, width)? {
        let (bank, pad) = FilterBank::for_frame(height, width, spec)?;
        return Ok((bank, pad, false));
    }
    // The depth as the frame itself resolves it (so auto and ref mean the same as unpadded).
    let own = crate::pyramid::pad::PadPlan::new(height, width, spec)?;
    let octaves = own.octaves.max(1);
    let inner = PyramidSpec {
        depth: Depth::Levels(octaves),
        ..*spec
    };
    let bank = FilterBank::new(ph, pw, &inner)?;
    let pad = PadPlan {
        mode: PadMode::Reflect,
        height,
        width,
        padded_height: ph,
        padded_width: pw,
        top: (ph - height) / 2,
        left: (pw - width) / 2,
        octaves: bank.octaves,
    };
    Ok((bank, pad, true))
}

/// Per-coefficient state bytes and the phase spec for `params`.
fn phase_spec(params: &MagnifyParams, clip_len: usize, limits: &DeviceLimits) -> Result<PhaseSpec> {
    let filter = match butterworth_of(params)? {
        Some(bw) => Filter::Butterworth {
            sections: bw
                .sections
                .iter()
                .map(|s| [s.b0, s.b1, s.b2, s.a1, s.a2])
                .collect(),
        },
        None => {
            let all = ideal_kept_bins(clip_len, params.fps, params.band.0, params.band.1)?;
            // The mask is symmetric; keep the positive bins (0 < j < T/2) and synthesise with
            // 2·Re. The band excludes DC and Nyquist by validation.
            Filter::Ideal {
                bins: all.into_iter().filter(|&j| 2 * j < clip_len).collect(),
                clip_len,
            }
        }
    };
    let nbins = match &filter {
        Filter::Ideal { bins, .. } => bins.len().max(1),
        _ => 1,
    };
    Ok(PhaseSpec {
        filter,
        precision: params.state_precision,
        layout: StateLayout::Interleaved,
        bintw_uniform: (nbins * 16) as u64 <= limits.max_uniform_binding,
    })
}

impl MagnifyPlan {
    /// Plan the magnification of `height × width` frames of a `clip_len`-frame clip (the
    /// ideal filter's length; ignored by Butterworth) on a device with `limits`.
    pub fn new(
        height: usize,
        width: usize,
        params: &MagnifyParams,
        clip_len: usize,
        limits: &DeviceLimits,
        config: &EngineConfig,
    ) -> Result<MagnifyPlan> {
        params.validate()?;
        let fft = config.fft.unwrap_or(FftConfig::for_class(limits.class));
        let (bank, pad, fast_padding) = grid(height, width, &params.pyramid, config, &fft, limits)?;
        // The phase blur's σ is in band pixels of the reference method's (symmetric) crops; a
        // one-sided crop samples its band more coarsely across the orientation, so a blur
        // keeps symmetric crops.
        let one_sided = match config.crops {
            _ if params.sigma > 0.0 => 0,
            None => one_sided_levels(&bank, ONE_SIDED_MIN_COEFFICIENTS),
            Some(Crops::OneSided) => one_sided_levels(&bank, 0),
            Some(Crops::Symmetric) => 0,
        };
        let bank = if one_sided > 0 {
            bank.one_sided(one_sided)
        } else {
            bank
        };
        let (gh, gw) = (bank.height, bank.width);
        if (gh * gw * 8) as u64 > limits.max_storage_binding {
            return Err(Error::param(
                "frame size",
                format!(
                    "a {gw}×{gh} px grid's spectrum needs {} MiB, over the adapter's {} MiB storage \
                     binding; crop or downscale the recording",
                    (gh * gw * 8) >> 20,
                    limits.max_storage_binding >> 20
                ),
            ));
        }
        let mut phase = phase_spec(params, clip_len, limits)?;
        let state_per = phase.state_bytes_per_coefficient();
        let ideal = matches!(phase.filter, Filter::Ideal { .. });
        // Slices: every band-sized buffer (8 bytes per coefficient) and, for the ideal
        // filter, the bins (interleaved in one binding) within one storage binding.
        let max_bind = limits.max_storage_binding;
        let per_coef_binding = if ideal { state_per.max(8) } else { 8 };
        let groups = split_groups(level_shapes(&bank), |s| {
            (max_bind / (s.height * s.width) as u64 / per_coef_binding) as usize
        });
        for s in &groups {
            let one = (s.height * s.width) as u64 * per_coef_binding;
            if one > max_bind {
                return Err(Error::param(
                    "temporal",
                    format!(
                        "the ideal filter over {clip_len} frames keeps {} DFT bins per coefficient: \
                         one band alone needs {:.0} MiB, over the adapter's {:.0} MiB storage \
                         binding; use --temporal butterworth (constant memory) or a shorter clip",
                        phase.filter.depth(),
                        one as f64 / 1048576.0,
                        max_bind as f64 / 1048576.0
                    ),
                ));
            }
        }
        let one_alpha = params.alphas.len() == 1;
        let fusable = one_alpha && params.sigma == 0.0;
        // The ideal filter's analysis pass can keep every frame's coefficients for the
        // synthesis pass (which then skips the build) where they fit the state budget beside
        // the bins: a trade of device memory (8 bytes per coefficient per frame) for the build's
        // traffic and time.
        let coefs: u64 = groups.iter().map(|g| g.coefficients() as u64).sum();
        let coefficient_cache = ideal
            && fusable
            && !config.no_coefficient_cache
            && config.dataflow != Some(Dataflow::Separate)
            && coefs
                .saturating_mul(8)
                .saturating_mul(clip_len as u64)
                .saturating_add(coefs * state_per)
                <= params.state_budget_bytes;
        let want = config.dataflow.unwrap_or(match (limits.class, fusable) {
            (_, false) => Dataflow::Separate,
            (AdapterClass::Gpu, true) => Dataflow::RoundTrip,
            (AdapterClass::Cpu, true) => Dataflow::Fused,
        });
        let want = if !fusable {
            Dataflow::Separate
        } else if coefficient_cache {
            // The synthesis collapses cached coefficients: no build to fuse with.
            Dataflow::Fused
        } else {
            want
        };
        let w = gw;
        let mut plans = Vec::new();
        let mut any_per_section = false;
        for shape in groups {
            let support = BandSupport::of_group(&bank, &shape);
            let (lr, lc) = support.live_fractions();
            let build_rows =
                TransformPlan::new(build_rows_spec(&shape, &support, w), &fft, limits)?;
            let build_columns =
                TransformPlan::new(build_columns_spec(&shape, StoreSpec::Data), &fft, limits)?;
            let analysis_columns = if ideal {
                Some(TransformPlan::new(
                    build_columns_spec(&shape, StoreSpec::Hook { pair: true }),
                    &fft,
                    limits,
                )?)
            } else {
                None
            };
            let state_layout = if !ideal && shape.coefficients() as u64 * state_per > max_bind {
                any_per_section = true;
                StateLayout::PerSection
            } else {
                StateLayout::Interleaved
            };
            let group = plan_group(
                shape,
                support,
                want,
                &fft,
                limits,
                w,
                state_layout,
                (lr, lc),
                build_rows,
                build_columns,
                analysis_columns,
            )?;
            plans.push(group);
        }
        if any_per_section {
            // One layout for the stage: groups that fit keep theirs through the spec's
            // per-group layout below.
            phase.layout = StateLayout::Interleaved;
        }
        let frame_ffts = [
            TransformPlan::new(
                TransformSpec::plain(Strided::rows(gw, gh, 0), Direction::Forward),
                &fft,
                limits,
            )?,
            TransformPlan::new(
                TransformSpec::plain(Strided::columns(gh, gw, 1, 0), Direction::Forward),
                &fft,
                limits,
            )?,
            TransformPlan::new(
                TransformSpec::plain(Strided::rows(gw, gh, 0), Direction::Inverse),
                &fft,
                limits,
            )?,
            TransformPlan::new(
                TransformSpec::plain(Strided::columns(gh, gw, 1, 0), Direction::Inverse),
                &fft,
                limits,
            )?,
        ];
        let ideal_passes = ideal_group_passes(
            &plans,
            &phase,
            params.state_budget_bytes,
            max_bind,
            clip_len,
        )?;
        // The accumulate kernel of Bluestein collapses reads the stored filters.
        let needs_stored = plans.iter().any(|g| g.accumulate_kernel);
        let mut plan = MagnifyPlan {
            params: params.clone(),
            clip_len,
            height,
            width,
            pad,
            fast_padding,
            limits: *limits,
            fft,
            phase,
            groups: plans,
            frame_ffts,
            coefficient_cache: coefficient_cache && ideal_passes.len() == 1,
            one_sided_levels: one_sided,
            ideal_passes,
            filters: match config.filters {
                _ if needs_stored => FilterSource::Stored,
                Some(f) => f,
                None => match limits.class {
                    AdapterClass::Gpu => FilterSource::Computed,
                    AdapterClass::Cpu => FilterSource::Stored,
                },
            },
            memory: MemoryEstimate::default(),
            model: TrafficModel::default(),
            analysis_model: TrafficModel::default(),
            bank,
        };
        plan.memory = plan.memory_estimate(params);
        plan.model = plan.frame_model(params, None, true);
        if ideal {
            plan.analysis_model = plan.analysis(None);
        }
        Ok(plan)
    }

    /// The filter bank on the plan's grid.
    pub fn bank(&self) -> &FilterBank {
        &self.bank
    }

    /// The phase spec of group `g` (its own state layout).
    pub fn group_phase(&self, g: usize) -> PhaseSpec {
        PhaseSpec {
            layout: self.groups[g].state_layout,
            ..self.phase.clone()
        }
    }

    /// Bytes per coefficient the phase hooks of a group declare.
    fn phase_hooks(
        &self,
        g: usize,
        attenuate: bool,
    ) -> (HookTraffic, HookTraffic, HookTraffic, HookTraffic) {
        let spec = self.group_phase(g);
        (
            phase::fused_load_traffic(&spec, phase::Source::Filter, attenuate),
            phase::fused_load_traffic(&spec, phase::Source::Stored, attenuate),
            phase::fused_between_traffic(&spec, attenuate),
            phase::accumulate_store_traffic(&spec),
        )
    }

    /// The model of one frame of the streaming pass over the groups in `active` (all when
    /// `None`), with the residual or not.
    pub fn frame_model(
        &self,
        params: &MagnifyParams,
        active: Option<&[bool]>,
        with_residual: bool,
    ) -> TrafficModel {
        let mut m = TrafficModel::default();
        let none = HookTraffic::default();
        let (grid, inner) = (self.bank.height * self.bank.width, self.height * self.width);
        let [t_load, t_resid, t_store] =
            crate::pyramid::gpu::frame_traffic(grid, inner, with_residual);
        m.add(STAGE_FRAME_FFT, t_load, 1);
        for p in &self.frame_ffts[..2] {
            m.add_plan(STAGE_FRAME_FFT, p, none, none, none);
        }
        let on = |g: usize| active.is_none_or(|a| a[g]);
        for (g, gp) in self.groups.iter().enumerate().filter(|(g, _)| on(*g)) {
            if !self.coefficient_cache {
                m.add_plan(
                    STAGE_BANDS,
                    &gp.build_rows,
                    band_load_traffic(self.filters),
                    none,
                    none,
                );
            }
            if gp.dataflow != Dataflow::RoundTrip && !self.coefficient_cache {
                m.add_plan(STAGE_BANDS, &gp.build_columns, none, none, none);
            }
            let n = gp.shape.coefficients();
            let spec = self.group_phase(g);
            match gp.dataflow {
                Dataflow::RoundTrip => {
                    let (_, _, between, _) = self.phase_hooks(g, params.attenuate);
                    m.add_plan(
                        STAGE_PHASE,
                        gp.round_trip.as_ref().expect("planned"),
                        none,
                        none,
                        between,
                    );
                }
                Dataflow::Separate => {
                    m.add(
                        STAGE_PHASE,
                        phase::kernel_traffic(&spec, n, phase::PhaseOp::Filter),
                        1,
                    );
                    if params.sigma > 0.0 {
                        let (radius, _) = phase::blur::gaussian_weights(params.sigma);
                        m.add(STAGE_PHASE, phase::blur::blur_traffic(n, radius, true), 1);
                        m.add(STAGE_PHASE, phase::blur::blur_traffic(n, radius, false), 1);
                    }
                }
                Dataflow::Fused => {}
            }
        }
        for _ in &params.alphas {
            m.add(STAGE_COLLAPSE, t_resid, 1);
            for (g, gp) in self.groups.iter().enumerate().filter(|(g, _)| on(*g)) {
                let (filter_load, stored_load, _, _) = self.phase_hooks(g, params.attenuate);
                if let Some(first) = &gp.collapse_first {
                    let load = if gp.dataflow == Dataflow::Fused {
                        filter_load
                    } else {
                        stored_load
                    };
                    m.add_plan(STAGE_COLLAPSE, first, load, none, none);
                }
                let store = if gp.accumulate_kernel {
                    none
                } else {
                    accumulate_traffic(self.filters)
                };
                m.add_plan(STAGE_COLLAPSE, &gp.collapse_last, none, store, none);
                if gp.accumulate_kernel {
                    let area = (gp.shape.height * gp.shape.width) as u64;
                    let k = gp.shape.count() as u64;
                    m.add(
                        STAGE_COLLAPSE,
                        Traffic {
                            read: area * (12 * k + 8),
                            written: area * 8,
                        },
                        1,
                    );
                }
            }
            for p in &self.frame_ffts[2..] {
                m.add_plan(STAGE_FRAME_IFFT, p, none, none, none);
            }
            m.add(STAGE_FRAME_IFFT, t_store, 1);
        }
        m
    }

    /// The model of one frame of the ideal filter's analysis pass over `active` groups.
    pub fn analysis(&self, active: Option<&[bool]>) -> TrafficModel {
        let mut m = TrafficModel::default();
        let none = HookTraffic::default();
        let (grid, inner) = (self.bank.height * self.bank.width, self.height * self.width);
        m.add(
            STAGE_FRAME_FFT,
            crate::pyramid::gpu::frame_traffic(grid, inner, true)[0],
            1,
        );
        for p in &self.frame_ffts[..2] {
            m.add_plan(STAGE_FRAME_FFT, p, none, none, none);
        }
        for (g, gp) in self.groups.iter().enumerate() {
            if active.is_some_and(|a| !a[g]) {
                continue;
            }
            let (_, _, _, mut acc) = self.phase_hooks(g, false);
            if self.coefficient_cache {
                // The hook also writes the coefficient into the frame's cache slot.
                acc.per_element.written += 8;
            }
            m.add_plan(
                STAGE_BANDS,
                &gp.build_rows,
                band_load_traffic(self.filters),
                none,
                none,
            );
            if let Some(a) = &gp.analysis_columns {
                m.add_plan(STAGE_BANDS, a, none, acc, none);
            }
        }
        m
    }

    fn memory_estimate(&self, params: &MagnifyParams) -> MemoryEstimate {
        let coefs: u64 = self
            .groups
            .iter()
            .map(|g| g.shape.coefficients() as u64)
            .sum();
        let grid = (self.bank.height * self.bank.width) as u64;
        let inner = (self.height * self.width) as u64;
        // Per coefficient: coefficients, row buffer, working buffer, filter gain (where
        // stored); per grid element: spectrum, accumulator, residual gain; per pixel: frame in
        // and out.
        let gain = self.filters.bytes_per_gain();
        let pyramid = coefs * (8 + 8 + 8 + gain) + grid * (8 + 8 + 4) + inner * 8;
        let blur = if params.sigma > 0.0 { coefs * 8 } else { 0 };
        let phase = coefs * (8 + 4) + blur;
        let temporal_state = coefs * self.phase.state_bytes_per_coefficient();
        // Scratch is shared by size and slot: the distinct sizes of every transform.
        let mut sizes: Vec<(u64, u32)> = Vec::new();
        let mut note = |p: &TransformPlan| {
            for (b, slot) in [
                (p.scratch_bytes, 0u32),
                (p.scratch2_bytes, 1),
                (p.chirped_bytes, 2),
                (p.chirped_bytes, 3),
            ] {
                if b > 0 && !sizes.contains(&(b, slot)) {
                    sizes.push((b, slot));
                }
            }
        };
        for p in &self.frame_ffts {
            note(p);
        }
        for g in &self.groups {
            note(&g.build_rows);
            note(&g.build_columns);
            for p in [&g.analysis_columns, &g.round_trip, &g.collapse_first]
                .into_iter()
                .flatten()
            {
                note(p);
            }
            note(&g.collapse_last);
        }
        let fft_scratch = sizes.iter().map(|s| s.0).sum();
        let cache = if self.coefficient_cache {
            coefs * 8 * self.clip_len as u64
        } else {
            0
        };
        let temporal_state = temporal_state + cache;
        let downloads = super::FRAMES_IN_FLIGHT as u64 * params.alphas.len() as u64 * inner * 4;
        MemoryEstimate {
            pyramid: pyramid + downloads,
            phase,
            temporal_state,
            fft_scratch,
            total: pyramid + downloads + phase + temporal_state + fft_scratch,
        }
    }

    /// The groups' coefficient counts.
    pub fn coefficient_counts(&self) -> Vec<usize> {
        self.groups.iter().map(|g| g.shape.coefficients()).collect()
    }

    /// The largest storage binding any buffer of the plan needs, bytes.
    pub fn largest_binding(&self) -> u64 {
        let grid = (self.bank.height * self.bank.width) as u64 * 8;
        let state = self.phase.state_bytes_per_coefficient();
        self.groups
            .iter()
            .map(|g| {
                let n = g.shape.coefficients() as u64;
                let s = match g.state_layout {
                    StateLayout::Interleaved => n * state,
                    StateLayout::PerSection => n * state / self.phase.filter.depth().max(1) as u64,
                };
                (n * 8).max(s)
            })
            .max()
            .unwrap_or(0)
            .max(grid)
    }
}

#[allow(clippy::too_many_arguments)]
fn plan_group(
    shape: LevelShape,
    support: BandSupport,
    want: Dataflow,
    fft: &FftConfig,
    limits: &DeviceLimits,
    w: usize,
    state_layout: StateLayout,
    (live_rows, live_cols): (f64, f64),
    build_rows: TransformPlan,
    build_columns: TransformPlan,
    analysis_columns: Option<TransformPlan>,
) -> Result<GroupPlan> {
    let mk =
        |dataflow, round_trip, collapse_first, collapse_last, accumulate_kernel, last| GroupPlan {
            shape: shape.clone(),
            dataflow,
            state_layout,
            live_rows,
            live_cols,
            build_rows: build_rows.clone(),
            build_columns: build_columns.clone(),
            analysis_columns: analysis_columns.clone(),
            round_trip,
            collapse_first,
            collapse_last,
            accumulate_kernel,
            last,
        };
    // Round trip: the columns fit workgroup memory and the rows take the hooks (7-smooth).
    if want == Dataflow::RoundTrip && fits_workgroup(shape.height, 0, limits) {
        let rt = TransformPlan::new(
            TransformSpec {
                layout: columns_layout(&shape),
                dir: Direction::Inverse,
                round_trip: true,
                load: LoadSpec::Data,
                store: StoreSpec::Data,
                skip: Skip::None,
                in_place: false,
            },
            fft,
            limits,
        );
        let last = TransformPlan::new(
            collapse_last_spec(&shape, &support, Last::Rows, w),
            fft,
            limits,
        );
        if let (Ok(rt), Ok(last)) = (rt, last) {
            return Ok(mk(
                Dataflow::RoundTrip,
                Some(rt),
                None,
                last,
                false,
                Last::Rows,
            ));
        }
    }
    // Rows first on CPU adapters (global passes, the rows carry the load), columns first on
    // GPUs (the workgroup column transform carries it, the row transform the accumulate).
    let flow = if want == Dataflow::RoundTrip {
        Dataflow::Fused
    } else {
        want
    };
    let last = match fft.columns {
        crate::fft::Execution::Passes => Last::Columns,
        crate::fft::Execution::Workgroup => Last::Rows,
    };
    let first_layout = match last {
        Last::Columns => rows_layout(&shape),
        Last::Rows => columns_layout(&shape),
    };
    let first = TransformPlan::new(
        TransformSpec {
            layout: first_layout,
            dir: Direction::Forward,
            round_trip: false,
            load: LoadSpec::Hook { pair: true },
            store: StoreSpec::Data,
            skip: Skip::None,
            in_place: false,
        },
        fft,
        limits,
    )?;
    match TransformPlan::new(collapse_last_spec(&shape, &support, last, w), fft, limits) {
        Ok(l) => Ok(mk(flow, None, Some(first), l, false, last)),
        Err(_) => {
            // A reducing store cannot run on this length (Bluestein): transform in place, then
            // the accumulate as its own kernel.
            let layout = match last {
                Last::Columns => columns_layout(&shape),
                Last::Rows => rows_layout(&shape),
            };
            let l = TransformPlan::new(
                TransformSpec::plain(layout, Direction::Forward),
                fft,
                limits,
            )?;
            Ok(mk(flow, None, Some(first), l, true, last))
        }
    }
}

/// Split the band groups into passes whose ideal-filter state fits `budget_bytes` (each
/// group's own within one binding). Butterworth state does not grow with the clip: one pass.
fn ideal_group_passes(
    groups: &[GroupPlan],
    phase: &PhaseSpec,
    budget_bytes: u64,
    max_binding: u64,
    clip_len: usize,
) -> Result<Vec<Vec<bool>>> {
    if !matches!(phase.filter, Filter::Ideal { .. }) {
        return Ok(vec![vec![true; groups.len()]]);
    }
    let per = phase.state_bytes_per_coefficient();
    let mut passes: Vec<Vec<bool>> = Vec::new();
    let mut used = 0u64;
    for (g, s) in groups.iter().enumerate() {
        let bytes = s.shape.coefficients() as u64 * per;
        if bytes > max_binding || bytes > budget_bytes {
            return Err(Error::param(
                "temporal",
                format!(
                    "the ideal filter over {clip_len} frames keeps {} DFT bins per coefficient: \
                     one band group alone needs {:.0} MiB, over the {:.0} MiB allowed; use \
                     --temporal butterworth (constant memory) or a shorter clip",
                    phase.filter.depth(),
                    bytes as f64 / 1048576.0,
                    (max_binding.min(budget_bytes)) as f64 / 1048576.0
                ),
            ));
        }
        if passes.is_empty() || used.saturating_add(bytes) > budget_bytes {
            passes.push(vec![false; groups.len()]);
            used = 0;
        }
        passes.last_mut().expect("a pass")[g] = true;
        used += bytes;
    }
    Ok(passes)
}

/// The state precision for `params` (re-exported for callers of the old name).
pub fn precision(params: &MagnifyParams) -> StatePrecision {
    params.state_precision
}
