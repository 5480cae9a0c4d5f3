//! GPU execution of transform plans ([`super::transform`]): kernels from [`super::wgsl`],
//! buffers bound by name, the engine's shared scratch, and the caller's hooks.
//!
//! The engine knows transforms, layouts and hooks; what a hook computes is the caller's
//! (pyramid build and collapse, phase and amplification stages).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use bytemuck::{Pod, Zeroable};

use super::plan::Direction;
use super::transform::{
    BufRef, Dst, FftConfig, HookTraffic, LoadSpec, Skip, Src, StepPlan, StoreSpec, Strided,
    TransformPlan, TransformSpec,
};
use super::wgsl::{self, HookCode};
use crate::error::{Error, Result};
use crate::gpu::{Batch, Bindings, Gpu, GpuBuffer, Kernel, Slice, Traffic};

/// Host twin of WGSL `FftLayout` (`shaders/common/fft_params.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct FftLayout {
    /// Number of transforms this dispatch covers.
    pub batch: u32,
    /// Element stride (complex elements).
    pub es: u32,
    /// Transforms per group for the two-level batch stride.
    pub bg: u32,
    /// Stride between transforms within a group.
    pub bs0: u32,
    /// Stride between groups.
    pub bs1: u32,
    /// First element.
    pub offset: u32,
    /// Workgroups along x of the dispatch grid.
    pub grid_x: u32,
    /// Offset of this pass's twiddles.
    pub tw_off: u32,
    /// Factor applied to every output element.
    pub scale: f32,
    /// Bluestein inner length.
    pub m: u32,
    /// `1 / batch` in f32, for the division-free split of a flat invocation index.
    pub inv_batch: f32,
    /// `1 / bg` in f32, for the division-free split of a transform index into its group.
    pub inv_bg: f32,
}

impl FftLayout {
    fn of(l: &Strided, batch: usize, grid_x: u32) -> FftLayout {
        FftLayout {
            batch: batch as u32,
            es: l.es as u32,
            bg: l.bg as u32,
            bs0: l.bs0 as u32,
            bs1: l.bs1 as u32,
            offset: l.offset as u32,
            grid_x,
            tw_off: 0,
            scale: 1.0,
            m: 0,
            inv_batch: 1.0 / batch.max(1) as f32,
            inv_bg: 1.0 / l.bg.max(1) as f32,
        }
    }
}

/// `count` contiguous row-major `height × width` complex images starting at element `offset`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Images {
    /// First element.
    pub offset: usize,
    /// Rows per image.
    pub height: usize,
    /// Columns per image.
    pub width: usize,
    /// Number of images.
    pub count: usize,
}

impl Images {
    /// One image at the start of the buffer.
    pub fn one(height: usize, width: usize) -> Images {
        Images {
            offset: 0,
            height,
            width,
            count: 1,
        }
    }
}

/// A caller's hook with its buffers: the one-element form, optionally a two-element form
/// (used by passes that take two elements per invocation), the buffers both use by binding
/// name, and the bytes each call moves (for the traffic model).
pub struct Hook<'a> {
    /// One element per call.
    pub single: HookCode,
    /// Two elements per call (`hook_load2`, `hook_store2`, `hook_term2`, `hook_store_sum2`).
    pub pair: Option<HookCode>,
    /// Buffers by binding name (a superset of both forms' bindings).
    pub buffers: Vec<(String, Slice<'a>)>,
    /// Bytes per call.
    pub traffic: HookTraffic,
}

impl<'a> Hook<'a> {
    fn code(&self, pair: bool) -> Result<&HookCode> {
        if pair {
            self.pair.as_ref().ok_or_else(|| {
                Error::gpu(format!(
                    "hook {} has no two-element form",
                    self.single.label
                ))
            })
        } else {
            Ok(&self.single)
        }
    }

    fn slices(&self, code: &HookCode) -> Result<Vec<(String, Slice<'a>)>> {
        code.bindings
            .iter()
            .map(|b| {
                self.buffers
                    .iter()
                    .find(|(n, _)| *n == b.name)
                    .map(|(n, s)| (n.clone(), *s))
                    .ok_or_else(|| {
                        Error::gpu(format!(
                            "hook {}: no buffer for binding {}",
                            code.label, b.name
                        ))
                    })
            })
            .collect()
    }
}

/// The buffers and hooks a transform runs with.
#[derive(Default)]
pub struct TransformIo<'a> {
    /// Input buffer (with [`LoadSpec::Data`]; in place, the same as `output`).
    pub input: Option<&'a GpuBuffer>,
    /// Output buffer (with [`StoreSpec::Data`]).
    pub output: Option<&'a GpuBuffer>,
    /// The load hook.
    pub load: Option<&'a Hook<'a>>,
    /// The round trip's hook.
    pub between: Option<&'a Hook<'a>>,
    /// The store hook (plain or reducing).
    pub store: Option<&'a Hook<'a>>,
}

struct Step {
    kernel: Arc<Kernel>,
    bindings: Bindings,
    groups: [u32; 3],
    traffic: Traffic,
    // Keep what the bindings refer to alive.
    _owned: Vec<GpuBuffer>,
}

/// A transform bound to its buffers: kernels, bindings and scratch made once, encoded every
/// time with [`BoundFft::encode`].
pub struct BoundFft {
    steps: Vec<Step>,
    label: String,
}

impl std::fmt::Debug for BoundFft {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoundFft")
            .field("label", &self.label)
            .field("dispatches", &self.steps.len())
            .finish()
    }
}

impl BoundFft {
    /// Record the transform's dispatches into `batch`, each with its traffic.
    pub fn encode<'a>(&'a self, batch: &mut Batch<'a>) {
        for s in &self.steps {
            batch.dispatch_traffic(&s.kernel, &s.bindings, s.groups, s.traffic);
        }
    }

    /// Number of dispatches per transform.
    pub fn dispatches(&self) -> usize {
        self.steps.len()
    }

    /// Bytes one run moves, as its dispatches declare.
    pub fn traffic(&self) -> Traffic {
        self.steps
            .iter()
            .fold(Traffic::default(), |a, s| a + s.traffic)
    }

    /// Append another bound transform (e.g. columns after rows).
    pub fn then(mut self, other: BoundFft) -> BoundFft {
        self.steps.extend(other.steps);
        self.label = format!("{} + {}", self.label, other.label);
        self
    }
}

/// Binds transform plans; shares scratch buffers between transforms.
pub struct FftEngine {
    config: FftConfig,
    scratch: Mutex<HashMap<(u64, u32), GpuBuffer>>,
}

impl std::fmt::Debug for FftEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FftEngine")
            .field("config", &self.config)
            .finish()
    }
}

impl FftEngine {
    /// An engine configured for `gpu`'s adapter class ([`FftConfig::for_class`]).
    pub fn new(gpu: &Gpu) -> FftEngine {
        FftEngine::with_config(FftConfig::for_class(gpu.class()))
    }

    /// An engine with the caller's configuration.
    pub fn with_config(config: FftConfig) -> FftEngine {
        FftEngine {
            config,
            scratch: Mutex::new(HashMap::new()),
        }
    }

    /// The configuration in force.
    pub fn config(&self) -> &FftConfig {
        &self.config
    }

    /// Plan a transform for this engine's configuration on `gpu`'s limits.
    pub fn plan(&self, gpu: &Gpu, spec: TransformSpec) -> Result<TransformPlan> {
        TransformPlan::new(spec, &self.config, &gpu.limits())
    }

    /// A scratch buffer of at least `bytes`, shared by every transform that asks for the same
    /// size and slot (transforms run in submission order, so sharing is safe).
    fn scratch(&self, gpu: &Gpu, bytes: u64, slot: u32) -> Result<GpuBuffer> {
        let mut s = self.scratch.lock().expect("scratch cache");
        if let Some(b) = s.get(&(bytes, slot)) {
            return Ok(b.clone());
        }
        let b = gpu.buffer("fft scratch", bytes)?;
        s.insert((bytes, slot), b.clone());
        Ok(b)
    }

    /// Bytes of device memory held in shared scratch buffers.
    pub fn scratch_bytes(&self) -> u64 {
        self.scratch
            .lock()
            .expect("scratch cache")
            .values()
            .map(|b| b.size())
            .sum()
    }

    /// Bind a planned transform to its buffers and hooks.
    pub fn bind_plan(
        &self,
        gpu: &Gpu,
        plan: &TransformPlan,
        io: &TransformIo<'_>,
    ) -> Result<BoundFft> {
        let spec = &plan.spec;
        let need = |ok: bool, what: &str| -> Result<()> {
            if ok {
                Ok(())
            } else {
                Err(Error::gpu(format!("transform {:?}: {what}", spec.layout)))
            }
        };
        need(
            (spec.load == LoadSpec::Data) == io.input.is_some(),
            "an input buffer exactly when the load reads data",
        )?;
        need(
            (spec.store == StoreSpec::Data) == io.output.is_some(),
            "an output buffer exactly when the store writes data",
        )?;
        need(
            matches!(spec.load, LoadSpec::Hook { .. }) == io.load.is_some(),
            "a load hook exactly when the load is a hook",
        )?;
        need(
            matches!(
                spec.store,
                StoreSpec::Hook { .. } | StoreSpec::Reduce { .. }
            ) == io.store.is_some(),
            "a store hook exactly when the store is one",
        )?;
        need(
            spec.round_trip == io.between.is_some(),
            "a between hook exactly for a round trip",
        )?;
        if spec.in_place {
            need(
                matches!((io.input, io.output), (Some(a), Some(b)) if std::ptr::eq(a, b)),
                "in place: input and output are one buffer",
            )?;
        }
        let extent = spec.layout.extent() as u64 * 8;
        for b in [io.input, io.output].into_iter().flatten() {
            need(b.size() >= extent, "its layout fits its buffers")?;
        }
        let scratch = if plan.scratch_bytes > 0 {
            Some(self.scratch(gpu, plan.scratch_bytes, 0)?)
        } else {
            None
        };
        let scratch2 = if plan.scratch2_bytes > 0 {
            Some(self.scratch(gpu, plan.scratch2_bytes, 1)?)
        } else {
            None
        };
        let (chirped, chirped_scratch, chirp, kern) = match &plan.chirp {
            Some((c, k)) => (
                Some(self.scratch(gpu, plan.chirped_bytes, 2)?),
                Some(self.scratch(gpu, plan.chirped_bytes, 3)?),
                Some(gpu.buffer_from("bluestein chirp", c)?),
                Some(gpu.buffer_from("bluestein kernel", k)?),
            ),
            None => (None, None, None, None),
        };
        let tw = gpu.buffer_from("fft twiddles", &plan.twiddles)?;
        let resolve = |b: BufRef| -> Result<&GpuBuffer> {
            let r = match b {
                BufRef::Input => io.input.or(io.output),
                BufRef::Output => io.output,
                BufRef::Scratch => scratch.as_ref(),
                BufRef::Scratch2 => scratch2.as_ref(),
                BufRef::Chirped => chirped.as_ref(),
                BufRef::ChirpedScratch => chirped_scratch.as_ref(),
            };
            r.ok_or_else(|| Error::gpu(format!("transform plan reads or writes {b:?}, not given")))
        };
        let none = HookTraffic::default();
        let traffic = plan.traffic(
            io.load.map_or(none, |h| h.traffic),
            io.store.map_or(none, |h| h.traffic),
            io.between.map_or(none, |h| h.traffic),
        );
        let pack = |v: &[u32], len: u32| -> Vec<[u32; 4]> {
            let mut packed = vec![[0u32; 4]; len as usize];
            for (i, &x) in v.iter().enumerate() {
                packed[i / 4][i % 4] = x;
            }
            packed
        };
        let mut steps = Vec::with_capacity(plan.steps.len());
        for (s, &t) in plan.steps.iter().zip(&traffic) {
            // This step's own small buffers: layout uniform, twiddles, live list.
            let lay_buf: Option<GpuBuffer>;
            let mut tw_buf: Option<GpuBuffer> = None;
            let mut live_buf: Option<GpuBuffer> = None;
            let mut named: Vec<(String, Slice<'_>)> = Vec::new();
            let mut hooks: Vec<(&Hook<'_>, &HookCode)> = Vec::new();
            let src = match s {
                StepPlan::Pass(p) => {
                    let pair = p.pair != super::transform::Pair::None;
                    let load = match p.src {
                        Src::Hook => {
                            let h = io.load.expect("checked");
                            Some((h, h.code(pair)?))
                        }
                        _ => None,
                    };
                    let store = match p.dst {
                        Dst::Hook | Dst::Reduce => {
                            let h = io.store.expect("checked");
                            Some((h, h.code(pair)?))
                        }
                        _ => None,
                    };
                    let src = wgsl::pass_kernel(p, load.map(|x| x.1), store.map(|x| x.1));
                    hooks.extend(load);
                    hooks.extend(store);
                    let mut lay = FftLayout::of(&p.layout, p.transforms, p.grid_x);
                    lay.tw_off = p.tw_offset as u32;
                    lay.scale = p.scale;
                    lay_buf = Some(gpu.buffer_from("fft layout", &[lay])?);
                    if let Src::Buffer(b) = p.src {
                        named.push(("fft_src".into(), resolve(b)?.into()));
                    }
                    if let Dst::Buffer(b) = p.dst {
                        named.push(("fft_dst".into(), resolve(b)?.into()));
                    }
                    if p.ns > 1 && p.radix > 1 {
                        tw_buf = Some(if p.uniform_twiddles {
                            let len = p.ns * (p.radix - 1);
                            let v: Vec<[f32; 4]> = plan.twiddles[p.tw_offset..p.tw_offset + len]
                                .iter()
                                .map(|w| [w[0], w[1], 0.0, 0.0])
                                .collect();
                            gpu.buffer_from("fft pass twiddles", &v)?
                        } else {
                            tw.clone()
                        });
                    }
                    if let Some(v) = &p.live {
                        live_buf =
                            Some(gpu.buffer_from("fft live transforms", &pack(v, p.live_len))?);
                    }
                    src
                }
                StepPlan::Workgroup(w) => {
                    let load = match w.src {
                        Src::Hook => {
                            let h = io.load.expect("checked");
                            Some((h, h.code(false)?))
                        }
                        _ => None,
                    };
                    let between = if w.round_trip {
                        let h = io.between.expect("checked");
                        Some((h, h.code(false)?))
                    } else {
                        None
                    };
                    let store = match w.dst {
                        Dst::Hook | Dst::Reduce => {
                            let h = io.store.expect("checked");
                            Some((h, h.code(false)?))
                        }
                        _ => None,
                    };
                    let src = wgsl::workgroup_kernel(
                        w,
                        load.map(|x| x.1),
                        between.map(|x| x.1),
                        store.map(|x| x.1),
                    );
                    hooks.extend(load);
                    hooks.extend(between);
                    hooks.extend(store);
                    let lay = FftLayout::of(&w.layout, w.transforms, w.grid_x);
                    lay_buf = Some(gpu.buffer_from("fft layout", &[lay])?);
                    tw_buf = Some(tw.clone());
                    match (w.src, w.dst) {
                        (Src::Buffer(a), Dst::Buffer(b)) if a == b => {
                            named.push(("fft_data".into(), resolve(a)?.into()));
                        }
                        (a, b) => {
                            if let Src::Buffer(x) = a {
                                named.push(("fft_src".into(), resolve(x)?.into()));
                            }
                            if let Dst::Buffer(x) = b {
                                named.push(("fft_dst".into(), resolve(x)?.into()));
                            }
                        }
                    }
                    if let Some(v) = &w.live {
                        live_buf =
                            Some(gpu.buffer_from("fft live transforms", &pack(v, w.live_len))?);
                    }
                    src
                }
                StepPlan::Bluestein(c) => {
                    let load = match c.src {
                        Src::Hook => {
                            let h = io.load.expect("checked");
                            Some((h, h.code(false)?))
                        }
                        _ => None,
                    };
                    let store = match c.dst {
                        Dst::Hook => {
                            let h = io.store.expect("checked");
                            Some((h, h.code(false)?))
                        }
                        _ => None,
                    };
                    let src = wgsl::bluestein_kernel(c, load.map(|x| x.1), store.map(|x| x.1));
                    hooks.extend(load);
                    hooks.extend(store);
                    let mut lay = FftLayout::of(&c.layout, c.layout.batch, c.grid_x);
                    lay.m = c.m as u32;
                    lay.scale = c.scale;
                    lay_buf = Some(gpu.buffer_from("bluestein layout", &[lay])?);
                    if let Src::Buffer(b) = c.src {
                        if b != BufRef::Chirped {
                            named.push(("fft_src".into(), resolve(b)?.into()));
                        }
                    }
                    if let Dst::Buffer(b) = c.dst {
                        if b != BufRef::Chirped {
                            named.push(("fft_dst".into(), resolve(b)?.into()));
                        }
                    }
                    src
                }
            };
            for (h, code) in hooks {
                named.extend(h.slices(code)?);
            }
            let kernel = gpu.kernel_from(&src)?;
            let own: [(&str, Option<&GpuBuffer>); 6] = [
                ("fft_lay", lay_buf.as_ref()),
                ("fft_tw", tw_buf.as_ref()),
                ("fft_live", live_buf.as_ref()),
                ("fft_chirped", chirped.as_ref()),
                ("fft_chirp", chirp.as_ref()),
                ("fft_kernel", kern.as_ref()),
            ];
            for b in &src.bindings {
                if let Some((_, Some(buf))) = own.iter().find(|(n, _)| *n == b.name) {
                    named.push((b.name.clone(), (*buf).into()));
                }
            }
            let refs: Vec<(&str, Slice<'_>)> =
                named.iter().map(|(n, s)| (n.as_str(), *s)).collect();
            let bindings = gpu.bind_named(&kernel, &refs)?;
            let mut owned: Vec<GpuBuffer> = Vec::new();
            owned.extend(lay_buf);
            owned.extend(tw_buf);
            owned.extend(live_buf);
            for b in [
                &scratch,
                &scratch2,
                &chirped,
                &chirped_scratch,
                &chirp,
                &kern,
            ]
            .into_iter()
            .flatten()
            {
                owned.push(b.clone());
            }
            steps.push(Step {
                kernel,
                bindings,
                groups: step_groups(s),
                traffic: t,
                _owned: owned,
            });
        }
        Ok(BoundFft {
            steps,
            label: format!("fft n={} batch={}", spec.layout.n, spec.layout.batch),
        })
    }

    /// Bind a plain batched 1-D transform over `layout` of `data`, in place.
    pub fn bind(
        &self,
        gpu: &Gpu,
        data: &GpuBuffer,
        layout: Strided,
        dir: Direction,
    ) -> Result<BoundFft> {
        let plan = self.plan(gpu, TransformSpec::plain(layout, dir))?;
        self.bind_plan(
            gpu,
            &plan,
            &TransformIo {
                input: Some(data),
                output: Some(data),
                ..Default::default()
            },
        )
    }

    /// Bind a plain 2-D transform of the images described by `grid`: rows, then columns.
    pub fn bind_2d(
        &self,
        gpu: &Gpu,
        data: &GpuBuffer,
        grid: Images,
        dir: Direction,
    ) -> Result<BoundFft> {
        let Images {
            offset,
            height,
            width,
            count,
        } = grid;
        let rows = self.bind(gpu, data, Strided::rows(width, height * count, offset), dir)?;
        let cols = self.bind(
            gpu,
            data,
            Strided::columns(height, width, count, offset),
            dir,
        )?;
        Ok(rows.then(cols))
    }
}

fn step_groups(s: &StepPlan) -> [u32; 3] {
    match s {
        StepPlan::Pass(p) => p.groups,
        StepPlan::Workgroup(w) => w.groups,
        StepPlan::Bluestein(c) => c.groups,
    }
}

/// The skip list a spec carries, if any (for callers that build specs).
pub fn skip_of(spec: &TransformSpec) -> Option<&[bool]> {
    match &spec.skip {
        Skip::None => None,
        Skip::InputZero(v) | Skip::OutputUnused(v) => Some(v),
    }
}
