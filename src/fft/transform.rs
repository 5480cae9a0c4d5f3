//! Plans of batched 1-D transforms: pure host code, testable without a GPU.
//!
//! A [`TransformSpec`] says what to transform (a [`Strided`] batch, a direction) and how its
//! first pass reads and its last pass writes: the data, or a caller's WGSL hook (a load hook
//! returns an element, a store hook takes one, a reducing store sums one output of every group
//! of the layout through `hook_term` and hands the sum to `hook_store_sum`; the round trip runs
//! `hook_between` on every element between the transform and its inverse, inside workgroup
//! memory). [`TransformPlan::new`] turns it into dispatches ([`StepPlan`]) for the execution the
//! [`FftConfig`] names: the whole transform in workgroup memory, or global Stockham passes of
//! generated butterflies, or Bluestein's chirp-z around one of those. The plan says which
//! buffer each dispatch reads and writes, its grid, and the bytes it moves
//! ([`TransformPlan::traffic`]), so a caller can model a whole pipeline without a GPU. Nothing
//! here knows what the hooks compute.

use serde::Serialize;

use super::codegen;
use super::plan::{next_fast_len, Direction, Stockham};
use crate::error::{Error, Result};
use crate::gpu::{AdapterClass, DeviceLimits, Traffic};

/// Invocations per workgroup of global passes and Bluestein steps.
pub const WG_X: u32 = 64;

/// Largest radix of one global pass on CPU adapters (fewer passes, each with more registers:
/// llvmpipe spills to cache-resident stack cheaply).
pub const PASS_MAX_RADIX: usize = 64;

/// Largest radix of one global pass on GPUs: register pressure and occupancy favour the radices
/// of the workgroup kernel.
pub const GPU_PASS_MAX_RADIX: usize = 16;

/// Largest radix of one pass inside workgroup memory.
pub const WG_MAX_RADIX: usize = 16;

/// Where a batch of 1-D transforms lies in a buffer (units: complex elements).
///
/// Transform `q` starts at `offset + (q / bg)·bs1 + (q % bg)·bs0` and its `n` elements are `es`
/// apart. The `batch / bg` runs of `bg` transforms are the layout's groups (a reducing store
/// sums over them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Strided {
    /// Transform length.
    pub n: usize,
    /// Number of transforms.
    pub batch: usize,
    /// Element stride.
    pub es: usize,
    /// Transforms per group.
    pub bg: usize,
    /// Stride between transforms of a group.
    pub bs0: usize,
    /// Stride between groups.
    pub bs1: usize,
    /// First element.
    pub offset: usize,
}

impl Strided {
    /// `count` contiguous rows of length `n` starting at `offset` (one group).
    pub fn rows(n: usize, count: usize, offset: usize) -> Strided {
        Strided {
            n,
            batch: count,
            es: 1,
            bg: count.max(1),
            bs0: n,
            bs1: 0,
            offset,
        }
    }

    /// The rows of `images` contiguous row-major `height × width` images, one group per image.
    pub fn image_rows(height: usize, width: usize, images: usize) -> Strided {
        Strided {
            n: width,
            batch: height * images,
            es: 1,
            bg: height.max(1),
            bs0: width,
            bs1: height * width,
            offset: 0,
        }
    }

    /// The columns (length `height`) of `images` contiguous row-major `height × width` images,
    /// one group per image.
    pub fn columns(height: usize, width: usize, images: usize, offset: usize) -> Strided {
        Strided {
            n: height,
            batch: width * images,
            es: width,
            bg: width,
            bs0: 1,
            bs1: height * width,
            offset,
        }
    }

    /// Number of groups (`batch / bg`).
    pub fn groups(&self) -> usize {
        self.batch / self.bg.max(1)
    }

    /// One past the last element touched.
    pub fn extent(&self) -> usize {
        if self.batch == 0 {
            return self.offset;
        }
        let q = self.batch - 1;
        self.offset
            + (q / self.bg) * self.bs1
            + (q % self.bg) * self.bs0
            + (self.n - 1) * self.es
            + 1
    }

    /// Start of transform `q`.
    pub fn base(&self, q: usize) -> usize {
        self.offset + (q / self.bg) * self.bs1 + (q % self.bg) * self.bs0
    }

    /// The same transforms taken two neighbours at a time, in units of `vec4` pairs of
    /// elements; `None` unless neighbouring transforms are adjacent (`bs0 = 1`), in even
    /// numbers per group, and every stride and the offset are even.
    pub fn paired(&self) -> Option<Strided> {
        let even = |v: usize| v.is_multiple_of(2);
        (self.bs0 == 1
            && even(self.es)
            && even(self.bg)
            && even(self.batch)
            && even(self.bs1)
            && even(self.offset))
        .then_some(Strided {
            n: self.n,
            batch: self.batch / 2,
            es: self.es / 2,
            bg: self.bg / 2,
            bs0: 1,
            bs1: self.bs1 / 2,
            offset: self.offset / 2,
        })
    }
}

/// How a transform is run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Execution {
    /// The whole transform in workgroup memory, one dispatch (several transforms per
    /// workgroup): one global read and write per element. Best where workgroup memory is real
    /// on-chip memory (GPUs).
    Workgroup,
    /// Global Stockham passes of generated large-radix butterflies. Best on CPU adapters
    /// (llvmpipe), where workgroup memory is ordinary memory; also every length too long for
    /// workgroup memory.
    Passes,
}

impl std::str::FromStr for Execution {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "workgroup" => Ok(Execution::Workgroup),
            "passes" => Ok(Execution::Passes),
            o => Err(Error::param(
                "fft execution",
                format!("{o:?} is not workgroup or passes"),
            )),
        }
    }
}

/// Tuning of global passes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct PassTuning {
    /// Largest radix of one pass.
    pub max_radix: usize,
    /// Each pass's twiddles in a uniform where they fit, and strided passes take their
    /// butterfly from the workgroup so that all lanes share them (llvmpipe gathers uniforms in
    /// SIMD but loads storage lane by lane; a GPU's constant cache would serialise the divergent
    /// reads of row passes).
    pub uniform_twiddles: bool,
    /// Two columns or two butterflies per invocation as `vec4` where the layout allows
    /// (llvmpipe pays per access, not per byte).
    pub paired: bool,
}

impl PassTuning {
    /// For CPU adapters: radix ≤ 64, uniform twiddles, pairs.
    pub fn cpu() -> PassTuning {
        PassTuning {
            max_radix: PASS_MAX_RADIX,
            uniform_twiddles: true,
            paired: true,
        }
    }

    /// For GPUs: radix ≤ 16, storage twiddles, one element per invocation.
    pub fn gpu() -> PassTuning {
        PassTuning {
            max_radix: GPU_PASS_MAX_RADIX,
            uniform_twiddles: false,
            paired: false,
        }
    }
}

/// Which execution and tuning transforms get (the caller's choice; see
/// [`FftConfig::for_class`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct FftConfig {
    /// Contiguous transforms (`es = 1`).
    pub rows: Execution,
    /// Strided transforms.
    pub columns: Execution,
    /// Global-pass tuning.
    pub tuning: PassTuning,
    /// Honour [`Skip`] lists (exact either way; off only to test that).
    pub skip_dead: bool,
}

impl FftConfig {
    /// Workgroup-memory transforms and GPU tuning on GPUs; global passes and CPU tuning on CPU
    /// adapters.
    pub fn for_class(class: AdapterClass) -> FftConfig {
        match class {
            AdapterClass::Cpu => FftConfig {
                rows: Execution::Passes,
                columns: Execution::Passes,
                tuning: PassTuning::cpu(),
                skip_dead: true,
            },
            AdapterClass::Gpu => FftConfig {
                rows: Execution::Workgroup,
                columns: Execution::Workgroup,
                tuning: PassTuning::gpu(),
                skip_dead: true,
            },
        }
    }

    /// The same execution for rows and columns, tuned as for `class`.
    pub fn with_execution(exec: Execution, class: AdapterClass) -> FftConfig {
        FftConfig {
            rows: exec,
            columns: exec,
            ..FftConfig::for_class(class)
        }
    }
}

/// What the first pass reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum LoadSpec {
    /// The input buffer.
    Data,
    /// The load hook (`hook_load`; with `pair`, also `hook_load2`).
    Hook {
        /// The hook has a two-element form.
        pair: bool,
    },
}

/// What the last pass writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum StoreSpec {
    /// The output buffer.
    Data,
    /// The store hook (`hook_store`; with `pair`, also `hook_store2`).
    Hook {
        /// The hook has a two-element form.
        pair: bool,
    },
    /// The reducing store: one output per (transform of a group, element) is
    /// `hook_store_sum(q, i, Σ_g hook_term(g, e, q, i, y_g))` over the layout's groups.
    Reduce {
        /// The hook has two-element forms.
        pair: bool,
    },
}

/// Transforms the caller lets the plan skip.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub enum Skip {
    /// None.
    None,
    /// Per transform: `false` where its input is all zero, so its output is zero too; such
    /// transforms are not run and the output buffer (which only this transform writes) keeps
    /// their zeros.
    InputZero(Vec<bool>),
    /// Per transform: `false` where its output is not used; a reducing store reads it per
    /// (group, transform): `false` skips that group's term at that transform.
    OutputUnused(Vec<bool>),
}

/// One batched 1-D transform and its I/O.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TransformSpec {
    /// The batch.
    pub layout: Strided,
    /// Direction.
    pub dir: Direction,
    /// Round trip: after the transform, `hook_between` on every element, then the transform in
    /// the other direction, without leaving workgroup memory (workgroup execution only).
    pub round_trip: bool,
    /// First pass input.
    pub load: LoadSpec,
    /// Last pass output.
    pub store: StoreSpec,
    /// Skippable transforms.
    pub skip: Skip,
    /// The output is the input buffer (needs [`LoadSpec::Data`] and [`StoreSpec::Data`]).
    pub in_place: bool,
}

impl TransformSpec {
    /// A plain in-place transform.
    pub fn plain(layout: Strided, dir: Direction) -> TransformSpec {
        TransformSpec {
            layout,
            dir,
            round_trip: false,
            load: LoadSpec::Data,
            store: StoreSpec::Data,
            skip: Skip::None,
            in_place: true,
        }
    }
}

/// A buffer a dispatch reads or writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum BufRef {
    /// The transform's input (its data when in place).
    Input,
    /// The transform's output (its data when in place).
    Output,
    /// The engine's shared ping-pong scratch of the data's size.
    Scratch,
    /// A second scratch (a store hook after three or more passes out of place).
    Scratch2,
    /// Bluestein's inner buffer (`batch × m`).
    Chirped,
    /// Scratch of Bluestein's inner transforms.
    ChirpedScratch,
}

/// What a pass or kernel reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Src {
    /// A buffer.
    Buffer(BufRef),
    /// The load hook.
    Hook,
}

/// What a pass or kernel writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Dst {
    /// A buffer.
    Buffer(BufRef),
    /// The store hook.
    Hook,
    /// The reducing store hook.
    Reduce,
}

/// How a global pass takes two elements per invocation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Pair {
    /// One.
    None,
    /// Two neighbouring transforms (strided passes; layout in units of pairs).
    Columns,
    /// Butterflies j and j + 1 of one transform (contiguous passes).
    Butterflies,
}

/// One global Stockham pass.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PassPlan {
    /// Transform length.
    pub n: usize,
    /// Radix of this pass.
    pub radix: usize,
    /// Product of the radices before it.
    pub ns: usize,
    /// Direction.
    pub dir: Direction,
    /// Offset of its twiddles in the transform's table.
    pub tw_offset: usize,
    /// Input.
    pub src: Src,
    /// Output.
    pub dst: Dst,
    /// Contiguous transform (neighbouring invocations take neighbouring butterflies).
    pub jfast: bool,
    /// Two elements per invocation.
    pub pair: Pair,
    /// Strided: the butterfly is the workgroup's y (all lanes share twiddles).
    pub j_group: bool,
    /// Every transform in the layout's first group.
    pub one_group: bool,
    /// Fewer than 2^24 invocations: division-free index split.
    pub fast_div: bool,
    /// The pass's twiddles are a uniform.
    pub uniform_twiddles: bool,
    /// Layout in the pass's units (pairs of columns with [`Pair::Columns`]).
    pub layout: Strided,
    /// Transforms dispatched (the live ones, or the group's for a reducing store).
    pub transforms: usize,
    /// Uniform list: live transforms, or per transform of a group the live group count and
    /// the live groups (a reducing store).
    pub live: Option<Vec<u32>>,
    /// Length of the live list's uniform, `vec4<u32>` (0: none).
    pub live_len: u32,
    /// Factor on every output.
    pub scale: f32,
    /// Dispatch grid.
    pub groups: [u32; 3],
    /// Its x extent for flattening.
    pub grid_x: u32,
}

/// A whole transform in workgroup memory.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WorkgroupPlan {
    /// Transform length.
    pub n: usize,
    /// Transforms per workgroup.
    pub tpw: usize,
    /// Invocations per workgroup.
    pub wg: usize,
    /// Neighbouring invocations load neighbouring transforms (strided layouts).
    pub lane_t: bool,
    /// Direction, and the direction back for a round trip.
    pub dir: Direction,
    /// Round trip: `hook_between`, then the transform in the other direction.
    pub round_trip: bool,
    /// The radices (each ≤ 16, the in-register DFTs of `shaders/common/dft.wgsl`).
    pub radices: Vec<usize>,
    /// Input.
    pub src: Src,
    /// Output.
    pub dst: Dst,
    /// The layout.
    pub layout: Strided,
    /// Transforms dispatched (live ones, or a group's for a reducing store).
    pub transforms: usize,
    /// As [`PassPlan::live`].
    pub live: Option<Vec<u32>>,
    /// As [`PassPlan::live_len`].
    pub live_len: u32,
    /// Factor on every output of the (first) transform.
    pub scale: f32,
    /// Factor on every output of the transform back.
    pub scale_back: f32,
    /// Workgroup memory, bytes.
    pub shared_bytes: usize,
    /// Dispatch grid.
    pub groups: [u32; 3],
    /// Its x extent.
    pub grid_x: u32,
}

/// One element-wise Bluestein step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum ChirpStep {
    /// Multiply the input by the chirp into the inner buffer (zero-padded to `m`).
    Pre,
    /// Multiply the inner spectrum by the kernel.
    Kernel,
    /// Multiply by the chirp into the output.
    Post,
}

/// A Bluestein element step.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BluesteinPlan {
    /// Which step.
    pub step: ChirpStep,
    /// Transform length.
    pub n: usize,
    /// Inner length.
    pub m: usize,
    /// Input (`Pre`).
    pub src: Src,
    /// Output (`Post`).
    pub dst: Dst,
    /// The layout.
    pub layout: Strided,
    /// Factor on the output (`Post`).
    pub scale: f32,
    /// Dispatch grid.
    pub groups: [u32; 3],
    /// Its x extent.
    pub grid_x: u32,
}

/// One dispatch of a transform.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum StepPlan {
    /// A global pass.
    Pass(PassPlan),
    /// A workgroup-memory transform.
    Workgroup(WorkgroupPlan),
    /// A Bluestein element step.
    Bluestein(BluesteinPlan),
}

/// Per-element bytes a hook declares (for the traffic model; the FFT moves its own data).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct HookTraffic {
    /// Per `hook_load`, `hook_store` or `hook_between` call (per element).
    pub per_element: Traffic,
    /// Per `hook_term` (per element of each live group).
    pub per_term: Traffic,
    /// Per `hook_store_sum` (per element of a group's transform).
    pub per_sum: Traffic,
}

/// Bluestein's chirp and kernel tables, `[re, im]`.
pub type ChirpTables = (Vec<[f32; 2]>, Vec<[f32; 2]>);

/// The dispatches of one transform.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TransformPlan {
    /// What was asked.
    pub spec: TransformSpec,
    /// The dispatches, in order.
    pub steps: Vec<StepPlan>,
    /// Twiddle table of the regrouped passes (forward sign), `[re, im]`.
    #[serde(skip)]
    pub twiddles: Vec<[f32; 2]>,
    /// Bluestein: chirp and kernel tables.
    #[serde(skip)]
    pub chirp: Option<ChirpTables>,
    /// Bytes of the ping-pong scratch (0: none).
    pub scratch_bytes: u64,
    /// Bytes of the second scratch (0: none).
    pub scratch2_bytes: u64,
    /// Bytes of Bluestein's inner buffer and its scratch (0: none).
    pub chirped_bytes: u64,
}

/// Whether a transform of length `n` in `exec` runs in workgroup memory on `limits`, needing
/// `extra` more complex values of workgroup memory per transform (a reducing store's sums).
pub fn fits_workgroup(n: usize, extra: usize, limits: &DeviceLimits) -> bool {
    let radices_ok = n >= 1 && codegen::pass_radices(n, WG_MAX_RADIX).is_some();
    radices_ok && (2 * n + extra) * 8 <= limits.workgroup_storage as usize
}

fn live_uniform_len(entries: usize) -> u32 {
    entries.div_ceil(4).next_power_of_two().max(16) as u32
}

impl TransformPlan {
    /// Plan `spec` for `config` on `limits`. Errors: a round trip or reducing store that the
    /// execution cannot do (round trips need workgroup memory; Bluestein lengths take neither),
    /// a skip list of the wrong length, an in-place transform with hooks.
    pub fn new(
        spec: TransformSpec,
        config: &FftConfig,
        limits: &DeviceLimits,
    ) -> Result<TransformPlan> {
        let l = spec.layout;
        if spec.in_place && (spec.load != LoadSpec::Data || spec.store != StoreSpec::Data) {
            return Err(Error::gpu(
                "an in-place transform reads and writes its data",
            ));
        }
        match &spec.skip {
            Skip::InputZero(v) | Skip::OutputUnused(v) if v.len() != l.batch => {
                return Err(Error::gpu(format!(
                    "skip list of {} for {} transforms",
                    v.len(),
                    l.batch
                )))
            }
            Skip::InputZero(_) if spec.in_place => {
                return Err(Error::gpu("input-zero skipping needs a separate output"))
            }
            _ => {}
        }
        let strided = l.es != 1;
        let exec = if strided { config.columns } else { config.rows };
        let reduce = matches!(spec.store, StoreSpec::Reduce { .. });
        let extra = if reduce { l.n } else { 0 };
        let fits = fits_workgroup(l.n, extra, limits);
        let mut plan = TransformPlan {
            spec: spec.clone(),
            steps: Vec::new(),
            twiddles: vec![[1.0, 0.0]],
            chirp: None,
            scratch_bytes: 0,
            scratch2_bytes: 0,
            chirped_bytes: 0,
        };
        if l.batch == 0 {
            return Ok(plan);
        }
        let scale = |dir: Direction| match dir {
            Direction::Forward => 1.0,
            Direction::Inverse => 1.0 / l.n as f32,
        };
        if spec.round_trip {
            if !fits {
                return Err(Error::gpu(format!(
                    "a round trip of length {} does not fit workgroup memory",
                    l.n
                )));
            }
            plan.workgroup(config, limits)?;
            return Ok(plan);
        }
        if l.n == 1 && spec.in_place {
            return Ok(plan);
        }
        if fits && exec == Execution::Workgroup {
            plan.workgroup(config, limits)?;
            return Ok(plan);
        }
        if codegen::pass_radices(l.n, config.tuning.max_radix).is_some() || l.n == 1 {
            let (src, dst) = (first_src(&spec), last_dst(&spec));
            plan.global_passes(config, limits, l, spec.dir, scale(spec.dir), src, dst)?;
            return Ok(plan);
        }
        if reduce {
            return Err(Error::gpu(format!(
                "a reducing store on a Bluestein length ({}) is not planned",
                l.n
            )));
        }
        plan.bluestein(config, limits, scale(spec.dir))?;
        Ok(plan)
    }

    fn workgroup(&mut self, config: &FftConfig, limits: &DeviceLimits) -> Result<()> {
        let spec = &self.spec;
        let l = spec.layout;
        let n = l.n;
        let strided = l.es != 1;
        let reduce = matches!(spec.store, StoreSpec::Reduce { .. });
        let stock = Stockham::new(
            &codegen::pass_radices(n, WG_MAX_RADIX).expect("fits implies factorisable"),
        );
        let wg_bytes = limits.workgroup_storage as usize;
        let (tpw, shared) = if reduce {
            (1, 3 * n * 8)
        } else {
            // Up to 2048 elements in flight, at least one transform.
            let max_tpw = (wg_bytes / (16 * n)).max(1);
            let want = if strided { 16 } else { (1024 / n).max(1) };
            let tpw = want.min(max_tpw).min(l.batch).max(1);
            (tpw, 2 * n * tpw * 8)
        };
        let len = n * tpw;
        let max_r = stock.passes.iter().map(|p| p.radix).max().unwrap_or(2);
        let wg = (len / max_r)
            .next_power_of_two()
            .clamp(32, 256)
            .min(limits.max_invocations as usize)
            .min(limits.max_workgroup_x as usize);
        let (transforms, live) = live_list(spec, config, l, None);
        let live_len = live.as_ref().map_or(0, |v| live_uniform_len(v.len()));
        if live_len as u64 * 16 > limits.max_uniform_binding {
            // Too long a list for a uniform: run everything (exact either way).
            return self.workgroup_all(config, limits);
        }
        let (groups, grid_x) = limits.grid(transforms.div_ceil(tpw) as u64)?;
        let dir = spec.dir;
        let sc = |d: Direction| match d {
            Direction::Forward => 1.0,
            Direction::Inverse => 1.0 / n as f32,
        };
        let back = match dir {
            Direction::Forward => Direction::Inverse,
            Direction::Inverse => Direction::Forward,
        };
        self.twiddles = stock.twiddles.clone();
        self.steps.push(StepPlan::Workgroup(WorkgroupPlan {
            n,
            tpw,
            wg,
            lane_t: strided,
            dir,
            round_trip: spec.round_trip,
            radices: stock.passes.iter().map(|p| p.radix).collect(),
            src: first_src(spec),
            dst: last_dst(spec),
            layout: l,
            transforms,
            live,
            live_len,
            scale: sc(dir),
            scale_back: sc(back),
            shared_bytes: shared,
            groups,
            grid_x,
        }));
        Ok(())
    }

    fn workgroup_all(&mut self, config: &FftConfig, limits: &DeviceLimits) -> Result<()> {
        let mut c = *config;
        c.skip_dead = false;
        self.workgroup(&c, limits)
    }

    /// Global passes of `layout` from `src` to `dst`, ping-pong through the scratch buffers.
    #[allow(clippy::too_many_arguments)]
    fn global_passes(
        &mut self,
        config: &FftConfig,
        limits: &DeviceLimits,
        layout: Strided,
        dir: Direction,
        scale: f32,
        src: Src,
        dst: Dst,
    ) -> Result<()> {
        let n = layout.n;
        let strided = layout.es != 1;
        let t = config.tuning;
        let radices = if n == 1 {
            Some(vec![1])
        } else if t.paired && !strided {
            // Even radices let every contiguous pass pair its butterflies; otherwise an even
            // radix first makes NS even in the later passes.
            codegen::pass_radices_even(n, t.max_radix).or_else(|| {
                codegen::pass_radices(n, t.max_radix).map(|mut r| {
                    r.sort_by_key(|x| x % 2);
                    r
                })
            })
        } else {
            codegen::pass_radices(n, t.max_radix)
        };
        let radices = radices.ok_or_else(|| Error::gpu(format!("length {n} has no pass plan")))?;
        let stock = Stockham::new(&radices);
        let mut passes = stock.passes.clone();
        // In place, an odd pass count would end in the scratch: a radix-1 copy pass brings the
        // result back.
        if self.spec.in_place && passes.len() % 2 == 1 {
            passes.push(super::plan::Pass {
                radix: 1,
                ns: n,
                tw_offset: 0,
            });
        }
        let npass = passes.len();
        // What pass i writes, from the last backwards: the output (or the hook), then the
        // scratch and the output (out of place: never the input, which may be read again or
        // must keep its zeros) or the two scratches (a hook takes the result).
        let writes: Vec<Dst> = (0..npass)
            .map(|i| {
                let from_end = npass - 1 - i;
                match dst {
                    Dst::Buffer(out) if from_end.is_multiple_of(2) => Dst::Buffer(out),
                    Dst::Buffer(_) => Dst::Buffer(BufRef::Scratch),
                    d if from_end == 0 => d,
                    _ if from_end % 2 == 1 => Dst::Buffer(BufRef::Scratch),
                    _ => Dst::Buffer(BufRef::Scratch2),
                }
            })
            .collect();
        let reduce_pair_ok = matches!(self.spec.store, StoreSpec::Reduce { pair: true });
        let mut prev: Src = src;
        for (i, p) in passes.iter().enumerate() {
            let last = i + 1 == npass;
            let p_src = prev;
            let p_dst = writes[i];
            let even = |v: usize| v.is_multiple_of(2);
            let load_pair = match p_src {
                Src::Hook => matches!(self.spec.load, LoadSpec::Hook { pair: true }),
                Src::Buffer(_) => true,
            };
            let store_pair = match p_dst {
                Dst::Hook => matches!(self.spec.store, StoreSpec::Hook { pair: true }),
                Dst::Reduce => reduce_pair_ok,
                Dst::Buffer(_) => true,
            };
            let pair = if !t.paired || !load_pair || !store_pair {
                Pair::None
            } else if strided {
                if layout.paired().is_some() {
                    Pair::Columns
                } else {
                    Pair::None
                }
            } else {
                let ok = p_dst != Dst::Reduce
                    && even(n / p.radix)
                    && (even(p.ns) || (p.ns == 1 && even(p.radix)))
                    && even(layout.offset)
                    && even(layout.bs0)
                    && even(layout.bs1);
                if ok {
                    Pair::Butterflies
                } else {
                    Pair::None
                }
            };
            let pass_layout = if pair == Pair::Columns {
                layout.paired().expect("checked")
            } else {
                layout
            };
            let reduce = p_dst == Dst::Reduce;
            let (transforms, live) = live_list(
                &self.spec,
                config,
                layout,
                Some((pair == Pair::Columns, reduce, pass_layout)),
            );
            let live_len = live.as_ref().map_or(0, |v| live_uniform_len(v.len()));
            let (live, live_len, transforms) = if live_len as u64 * 16 > limits.max_uniform_binding
            {
                let all = if reduce {
                    pass_layout.bg
                } else {
                    pass_layout.batch
                };
                (None, 0, all)
            } else {
                (live, live_len, transforms)
            };
            if transforms == 0 {
                // Nothing live: nothing later reads what this pass would write.
                prev = match p_dst {
                    Dst::Buffer(b) => Src::Buffer(b),
                    _ => prev,
                };
                continue;
            }
            let per = if pair == Pair::Butterflies {
                n / p.radix / 2
            } else {
                n / p.radix
            };
            let threads = (transforms * per) as u64;
            let uniform_twiddles = t.uniform_twiddles
                && p.ns > 1
                && (p.ns * (p.radix - 1) * 16) as u64 <= limits.max_uniform_binding;
            let j_group = strided
                && t.uniform_twiddles
                && (n / p.radix) as u64 <= limits.max_groups_per_dim as u64
                && (transforms as u64).div_ceil(WG_X as u64) <= limits.max_groups_per_dim as u64;
            let (groups, grid_x) = if j_group {
                let gx = transforms.div_ceil(WG_X as usize) as u32;
                ([gx, (n / p.radix) as u32, 1], gx)
            } else {
                limits.grid(threads.div_ceil(WG_X as u64))?
            };
            self.steps.push(StepPlan::Pass(PassPlan {
                n,
                radix: p.radix,
                ns: p.ns,
                dir,
                tw_offset: p.tw_offset,
                src: p_src,
                dst: p_dst,
                jfast: !strided,
                pair,
                j_group,
                one_group: pass_layout.batch <= pass_layout.bg,
                fast_div: threads < (1 << 24),
                uniform_twiddles,
                layout: pass_layout,
                transforms,
                live,
                live_len,
                scale: if last { scale } else { 1.0 },
                groups,
                grid_x,
            }));
            prev = match p_dst {
                Dst::Buffer(b) => Src::Buffer(b),
                _ => prev,
            };
        }
        self.twiddles = stock.twiddles;
        let bytes = layout.extent() as u64 * 8;
        if self.steps.iter().any(|s| uses(s, BufRef::Scratch)) {
            self.scratch_bytes = bytes;
        }
        if self.steps.iter().any(|s| uses(s, BufRef::Scratch2)) {
            self.scratch2_bytes = bytes;
        }
        Ok(())
    }

    fn bluestein(&mut self, config: &FftConfig, limits: &DeviceLimits, scale: f32) -> Result<()> {
        let spec = self.spec.clone();
        let l = spec.layout;
        let n = l.n;
        let b = super::plan::Plan1d::new(n, spec.dir);
        let super::plan::Recipe::Bluestein(bl) = b.recipe else {
            return Err(Error::gpu(format!("length {n} is not a Bluestein length")));
        };
        let m = bl.m;
        debug_assert_eq!(m, next_fast_len(2 * n - 1));
        let step = |step: ChirpStep, threads: u64| -> Result<StepPlan> {
            let (groups, grid_x) = limits.grid(threads.div_ceil(WG_X as u64))?;
            Ok(StepPlan::Bluestein(BluesteinPlan {
                step,
                n,
                m,
                src: if step == ChirpStep::Pre {
                    first_src(&spec)
                } else {
                    Src::Buffer(BufRef::Chirped)
                },
                dst: if step == ChirpStep::Post {
                    last_dst(&spec)
                } else {
                    Dst::Buffer(BufRef::Chirped)
                },
                layout: l,
                scale: if step == ChirpStep::Post { scale } else { 1.0 },
                groups,
                grid_x,
            }))
        };
        let inner = Strided::rows(m, l.batch, 0);
        let inner_cfg = FftConfig {
            skip_dead: false,
            ..*config
        };
        self.steps.push(step(ChirpStep::Pre, (l.batch * m) as u64)?);
        let mut sub = TransformPlan::new(
            TransformSpec::plain(inner, Direction::Forward),
            &inner_cfg,
            limits,
        )?;
        let fwd_tw = std::mem::take(&mut sub.twiddles);
        let fwd = std::mem::take(&mut sub.steps);
        self.steps.extend(fwd.into_iter().map(rebase_chirped));
        self.steps
            .push(step(ChirpStep::Kernel, (l.batch * m) as u64)?);
        let mut sub = TransformPlan::new(
            TransformSpec::plain(inner, Direction::Inverse),
            &inner_cfg,
            limits,
        )?;
        // Unnormalised inner inverse: the kernel carries 1/m.
        for s in sub.steps.iter_mut() {
            match s {
                StepPlan::Pass(p) if p.scale != 1.0 => p.scale = 1.0,
                StepPlan::Workgroup(w) => w.scale = 1.0,
                _ => {}
            }
        }
        self.steps.extend(sub.steps.into_iter().map(rebase_chirped));
        self.steps
            .push(step(ChirpStep::Post, (l.batch * n) as u64)?);
        debug_assert_eq!(fwd_tw.len(), sub.twiddles.len());
        self.twiddles = fwd_tw;
        self.chirp = Some((bl.chirp, bl.kernel));
        self.chirped_bytes = (l.batch * m) as u64 * 8;
        Ok(())
    }

    /// Bytes each dispatch moves: the FFT's own reads and writes of its buffers (8 bytes per
    /// complex element; twiddles and live lists are small uniforms and not counted) plus what
    /// the hooks declare per call. Live-list skipping is counted (only dispatched transforms);
    /// data-dependent skips inside hooks are not (the declared bytes are an upper bound).
    pub fn traffic(
        &self,
        load: HookTraffic,
        store: HookTraffic,
        between: HookTraffic,
    ) -> Vec<Traffic> {
        self.steps
            .iter()
            .map(|s| step_traffic(s, &self.spec, load, store, between))
            .collect()
    }

    /// Number of dispatches.
    pub fn dispatches(&self) -> usize {
        self.steps.len()
    }
}

fn uses(s: &StepPlan, b: BufRef) -> bool {
    let (src, dst) = match s {
        StepPlan::Pass(p) => (p.src, p.dst),
        StepPlan::Workgroup(w) => (w.src, w.dst),
        StepPlan::Bluestein(c) => (c.src, c.dst),
    };
    src == Src::Buffer(b) || dst == Dst::Buffer(b)
}

/// Bluestein's inner transforms run on the chirped buffer with its own scratch.
fn rebase_chirped(s: StepPlan) -> StepPlan {
    let map_s = |x: Src| match x {
        Src::Buffer(BufRef::Input | BufRef::Output) => Src::Buffer(BufRef::Chirped),
        Src::Buffer(BufRef::Scratch | BufRef::Scratch2) => Src::Buffer(BufRef::ChirpedScratch),
        o => o,
    };
    let map_d = |x: Dst| match x {
        Dst::Buffer(BufRef::Input | BufRef::Output) => Dst::Buffer(BufRef::Chirped),
        Dst::Buffer(BufRef::Scratch | BufRef::Scratch2) => Dst::Buffer(BufRef::ChirpedScratch),
        o => o,
    };
    match s {
        StepPlan::Pass(mut p) => {
            p.src = map_s(p.src);
            p.dst = map_d(p.dst);
            StepPlan::Pass(p)
        }
        StepPlan::Workgroup(mut w) => {
            w.src = map_s(w.src);
            w.dst = map_d(w.dst);
            StepPlan::Workgroup(w)
        }
        o => o,
    }
}

fn first_src(spec: &TransformSpec) -> Src {
    match spec.load {
        // In place the input is the output buffer (one binding, not two of one buffer).
        LoadSpec::Data if spec.in_place => Src::Buffer(BufRef::Output),
        LoadSpec::Data => Src::Buffer(BufRef::Input),
        LoadSpec::Hook { .. } => Src::Hook,
    }
}

fn last_dst(spec: &TransformSpec) -> Dst {
    match spec.store {
        StoreSpec::Data => Dst::Buffer(BufRef::Output),
        StoreSpec::Hook { .. } => Dst::Hook,
        StoreSpec::Reduce { .. } => Dst::Reduce,
    }
}

/// The transforms a dispatch covers and its live list. `pass`: (paired columns, reducing
/// store, the pass's layout) for global passes; `None` for a workgroup kernel.
fn live_list(
    spec: &TransformSpec,
    config: &FftConfig,
    layout: Strided,
    pass: Option<(bool, bool, Strided)>,
) -> (usize, Option<Vec<u32>>) {
    let (paired, reduce, pl) = pass.unwrap_or((
        false,
        matches!(spec.store, StoreSpec::Reduce { .. }),
        layout,
    ));
    let per = if paired { 2 } else { 1 };
    let mask = match (&spec.skip, config.skip_dead) {
        (Skip::InputZero(v) | Skip::OutputUnused(v), true) if v.contains(&false) => Some(v),
        _ => None,
    };
    let Some(lv) = mask else {
        return (if reduce { pl.bg } else { pl.batch }, None);
    };
    if reduce {
        let k = layout.groups();
        let mut v = Vec::with_capacity(pl.bg * (k + 1));
        for q in 0..pl.bg {
            let at = v.len();
            v.push(0);
            for g in 0..k {
                if (0..per).any(|c| lv[g * layout.bg + q * per + c]) {
                    v.push(g as u32);
                }
            }
            v[at] = (v.len() - at - 1) as u32;
            v.resize(at + k + 1, 0);
        }
        (pl.bg, Some(v))
    } else {
        let v: Vec<u32> = (0..pl.batch)
            .filter(|&q| (0..per).any(|c| lv[q * per + c]))
            .map(|q| q as u32)
            .collect();
        (v.len(), Some(v))
    }
}

fn step_traffic(
    s: &StepPlan,
    spec: &TransformSpec,
    load: HookTraffic,
    store: HookTraffic,
    between: HookTraffic,
) -> Traffic {
    let mul = |t: Traffic, k: u64| Traffic {
        read: t.read * k,
        written: t.written * k,
    };
    let groups = spec.layout.groups().max(1);
    let live_terms = |live: &Option<Vec<u32>>, transforms: usize, per: usize| -> u64 {
        match live {
            Some(v) => {
                let k = groups;
                (0..transforms).map(|q| v[q * (k + 1)] as u64).sum::<u64>() * per as u64
            }
            None => (transforms * groups * per) as u64,
        }
    };
    match s {
        StepPlan::Pass(p) => {
            let per = if p.pair == Pair::Columns { 2 } else { 1 };
            let elems = (p.transforms * per * p.n) as u64;
            let mut t = Traffic::default();
            match p.src {
                Src::Buffer(_) if p.dst == Dst::Reduce => {}
                Src::Buffer(_) => t.read += elems * 8,
                Src::Hook => t += mul(load.per_element, elems),
            }
            match p.dst {
                Dst::Buffer(_) => t.written += elems * 8,
                Dst::Hook => t += mul(store.per_element, elems),
                Dst::Reduce => {
                    let terms = live_terms(&p.live, p.transforms, per) * p.n as u64;
                    if let Src::Buffer(_) = p.src {
                        t.read += terms * 8;
                    }
                    t += mul(store.per_term, terms);
                    t += mul(store.per_sum, elems);
                }
            }
            t
        }
        StepPlan::Workgroup(w) => {
            let elems = (w.transforms * w.n) as u64;
            let mut t = Traffic::default();
            let loaded = if w.dst == Dst::Reduce {
                live_terms(&w.live, w.transforms, 1) * w.n as u64
            } else {
                elems
            };
            match w.src {
                Src::Buffer(_) => t.read += loaded * 8,
                Src::Hook => t += mul(load.per_element, loaded),
            }
            if w.round_trip {
                t += mul(between.per_element, elems);
            }
            match w.dst {
                Dst::Buffer(_) => t.written += elems * 8,
                Dst::Hook => t += mul(store.per_element, elems),
                Dst::Reduce => {
                    t += mul(store.per_term, loaded);
                    t += mul(store.per_sum, elems);
                }
            }
            t
        }
        StepPlan::Bluestein(c) => {
            let b = c.layout.batch as u64;
            let (n, m) = (c.n as u64, c.m as u64);
            match c.step {
                ChirpStep::Pre => {
                    let mut t = Traffic {
                        read: 0,
                        written: b * m * 8,
                    };
                    match c.src {
                        Src::Hook => t += mul(load.per_element, b * n),
                        _ => t.read += b * n * 8,
                    }
                    t
                }
                ChirpStep::Kernel => Traffic {
                    read: b * m * 16,
                    written: b * m * 8,
                },
                ChirpStep::Post => {
                    let mut t = Traffic {
                        read: b * n * 8,
                        written: 0,
                    };
                    match c.dst {
                        Dst::Hook => t += mul(store.per_element, b * n),
                        _ => t.written += b * n * 8,
                    }
                    t
                }
            }
        }
    }
}
