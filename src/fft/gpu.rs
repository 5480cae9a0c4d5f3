//! GPU execution of FFT plans: batched 1-D transforms over any strided layout, and 2-D
//! transforms as rows then columns, all on buffers that stay on the device.
//!
//! Recipe per adapter ([`Execution`]): on GPUs a length whose ping-pong pair fits in workgroup
//! memory runs as one dispatch ([`crate::shaders::FFT_WG`]: one global read and write per
//! element). Otherwise — longer lengths, and every length on CPU adapters — one dispatch per
//! Stockham pass through global memory, with the radices regrouped into as few passes as
//! possible (radix ≤ [`PASS_MAX_RADIX`]) and each butterfly generated as straight-line code
//! ([`super::codegen`]): on llvmpipe a pass costs its memory operations, so 1000 points in
//! 2 passes (40·25) beat 4 in-workgroup passes (8·5·5·5) by 3×. Lengths with a prime factor
//! above 7 use Bluestein around such an inner transform. Every dispatch covers the whole
//! batch.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use bytemuck::{Pod, Zeroable};

use super::codegen;
use super::plan::{Direction, Planner, Recipe, Stockham};
use crate::error::{Error, Result};
use crate::gpu::{Access, AdapterClass, Batch, Bindings, Gpu, GpuBuffer, Kernel};
use crate::shaders::{self, Const};

/// Host twin of WGSL `FftLayout` (`shaders/common/fft_params.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct FftLayout {
    /// Number of transforms.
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
    /// Padding to 16 bytes.
    pub pad0: u32,
    /// Padding to 16 bytes.
    pub pad1: u32,
}

/// Where a batch of 1-D transforms lies in a buffer (units: complex elements).
///
/// Transform `q` starts at `offset + (q / bg)·bs1 + (q % bg)·bs0` and its `n` elements are `es`
/// apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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
    /// `count` contiguous rows of length `n` starting at `offset`.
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

    /// The columns (length `height`) of `images` contiguous row-major `height × width` images.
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

    fn layout(&self) -> FftLayout {
        FftLayout {
            batch: self.batch as u32,
            es: self.es as u32,
            bg: self.bg as u32,
            bs0: self.bs0 as u32,
            bs1: self.bs1 as u32,
            offset: self.offset as u32,
            grid_x: 1,
            tw_off: 0,
            scale: 1.0,
            m: 0,
            pad0: 0,
            pad1: 0,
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

const WG_X: u32 = 64;

/// Largest radix of one global pass (fewer passes, each with more registers).
pub const PASS_MAX_RADIX: usize = 64;

struct Step {
    kernel: Arc<Kernel>,
    bindings: Bindings,
    groups: [u32; 3],
    // Keep what the bindings refer to alive.
    _owned: Vec<GpuBuffer>,
}

/// A transform bound to one buffer: kernels, bindings and scratch made once, encoded every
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
    /// Record the transform's dispatches into `batch` (in place on the bound buffer).
    pub fn encode<'a>(&'a self, batch: &mut Batch<'a>) {
        for s in &self.steps {
            batch.dispatch(&s.kernel, &s.bindings, s.groups);
        }
    }

    /// Number of dispatches per transform.
    pub fn dispatches(&self) -> usize {
        self.steps.len()
    }

    /// Append another bound transform (e.g. columns after rows).
    pub fn then(mut self, other: BoundFft) -> BoundFft {
        self.steps.extend(other.steps);
        self.label = format!("{} + {}", self.label, other.label);
        self
    }
}

/// How transforms that fit in workgroup memory are run (longer ones always use global passes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Execution {
    /// The whole transform in workgroup memory, one dispatch (several transforms per
    /// workgroup): one global read and write per element. Best where workgroup memory is real
    /// on-chip memory (GPUs).
    Workgroup,
    /// Global Stockham passes of generated large-radix butterflies (radix ≤
    /// [`PASS_MAX_RADIX`], so 2 passes up to 4096 points). Best on CPU adapters (llvmpipe),
    /// where workgroup memory is ordinary memory and every access costs the same.
    Passes,
}

impl Execution {
    fn from_env(var: &str, default: Execution) -> Execution {
        match std::env::var(var).as_deref() {
            Ok("workgroup") => Execution::Workgroup,
            Ok("passes") => Execution::Passes,
            _ => default,
        }
    }
}

/// Plans, compiles and binds FFTs; caches plans, kernels and scratch buffers.
pub struct FftEngine {
    planner: Planner,
    kernels: Mutex<HashMap<String, Arc<Kernel>>>,
    scratch: Mutex<HashMap<(u64, u32), GpuBuffer>>,
    rows: Execution,
    columns: Execution,
}

impl std::fmt::Debug for FftEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FftEngine")
            .field("plans", &self.planner.len())
            .finish()
    }
}

/// The WGSL source of one Stockham pass kernel (any radix the generator supports, see
/// [`codegen::supported`]).
pub fn pass_source(n: usize, radix: usize, ns: usize, dir: Direction, jfast: bool) -> String {
    let mut body = String::new();
    let mut xs = Vec::with_capacity(radix);
    for r in 0..radix {
        body.push_str(&format!(
            "    let x{r} = src[base + (j + {r}u * NB) * lay.es];\n"
        ));
        if ns > 1 && r > 0 {
            body.push_str(&format!(
                "    let w{r} = tw[tb + {}u];\n    let xt{r} = cmul(x{r}, vec2<f32>(w{r}.x, DIR * w{r}.y));\n",
                r - 1
            ));
            xs.push(format!("xt{r}"));
        } else {
            xs.push(format!("x{r}"));
        }
    }
    let (code, out) = codegen::dft_code(&xs, dir);
    body.push_str(&code);
    for (r, y) in out.iter().enumerate() {
        body.push_str(&format!(
            "    dst[base + (o + {r}u * NS) * lay.es] = {y} * lay.scale;\n"
        ));
    }
    let kernel = shaders::FFT_PASS.replace("    //@BUTTERFLY\n", &body);
    shaders::compose(
        &[
            Const::U32("N", n as u32),
            Const::U32("RADIX", radix as u32),
            Const::U32("NS", ns as u32),
            Const::F32("DIR", dir.sign()),
            Const::U32("WG_X", WG_X),
            Const::Bool("JFAST", jfast),
        ],
        &[shaders::COMPLEX, shaders::FFT_PARAMS, &kernel],
    )
}

/// The WGSL source of a whole-transform workgroup kernel.
pub fn wg_source(plan: &Stockham, tpw: usize, wg: usize, dir: Direction, lane_t: bool) -> String {
    let n = plan.len();
    let mut passes = String::new();
    for p in &plan.passes {
        passes.push_str(&format!(
            "    wg_pass({}u, {}u, {}u, cur, lid);\n    cur = LEN - cur;\n    workgroupBarrier();\n",
            p.radix, p.ns, p.tw_offset
        ));
    }
    let body = shaders::FFT_WG.replace("    //@PASSES\n", &passes);
    shaders::compose(
        &[
            Const::U32("N", n as u32),
            Const::U32("TPW", tpw as u32),
            Const::U32("WG", wg as u32),
            Const::F32("DIR", dir.sign()),
            Const::Bool("LANE_T", lane_t),
        ],
        &[shaders::COMPLEX, shaders::FFT_PARAMS, shaders::DFT, &body],
    )
}

/// The WGSL source of a Bluestein step (`mode` 0 pre-chirp, 1 kernel multiply, 2 post-chirp).
pub fn bluestein_source(n: usize, mode: u32) -> String {
    shaders::compose(
        &[
            Const::U32("N", n as u32),
            Const::U32("MODE", mode),
            Const::U32("WG_X", WG_X),
        ],
        &[
            shaders::COMPLEX,
            shaders::FFT_PARAMS,
            shaders::FFT_BLUESTEIN,
        ],
    )
}

impl FftEngine {
    /// An engine for `gpu`: workgroup-memory transforms on GPUs, global passes on CPU
    /// adapters, unless `PHASEMAG_FFT_ROWS` / `PHASEMAG_FFT_COLUMNS` = `workgroup|passes` say
    /// otherwise (rows: contiguous transforms; columns: strided ones).
    pub fn new(gpu: &Gpu) -> FftEngine {
        let default = match gpu.class() {
            AdapterClass::Cpu => Execution::Passes,
            AdapterClass::Gpu => Execution::Workgroup,
        };
        FftEngine::with_execution(
            Execution::from_env("PHASEMAG_FFT_ROWS", default),
            Execution::from_env("PHASEMAG_FFT_COLUMNS", default),
        )
    }

    /// An engine with the given execution for rows (contiguous transforms) and columns
    /// (strided transforms).
    pub fn with_execution(rows: Execution, columns: Execution) -> FftEngine {
        FftEngine {
            planner: Planner::new(),
            kernels: Mutex::new(HashMap::new()),
            scratch: Mutex::new(HashMap::new()),
            rows,
            columns,
        }
    }

    /// The plan cache.
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    fn kernel(&self, gpu: &Gpu, label: &str, src: String, acc: &[Access]) -> Result<Arc<Kernel>> {
        let mut k = self.kernels.lock().expect("kernel cache");
        if let Some(x) = k.get(&src) {
            return Ok(x.clone());
        }
        let kern = Arc::new(gpu.kernel(label, &src, acc)?);
        k.insert(src, kern.clone());
        Ok(kern)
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

    /// Bind a batched 1-D transform over `layout` of `data`, in place.
    pub fn bind(
        &self,
        gpu: &Gpu,
        data: &GpuBuffer,
        layout: Strided,
        dir: Direction,
    ) -> Result<BoundFft> {
        let bytes_needed = layout.extent() as u64 * 8;
        if bytes_needed > data.size() {
            return Err(Error::gpu(format!(
                "FFT layout reaches element {} but the buffer holds {}",
                layout.extent(),
                data.size() / 8
            )));
        }
        let mut steps = Vec::new();
        if layout.n > 1 && layout.batch > 0 {
            let plan = self.planner.plan(layout.n, dir);
            let scale = match dir {
                Direction::Forward => 1.0,
                Direction::Inverse => 1.0 / layout.n as f32,
            };
            match &plan.recipe {
                Recipe::Stockham(s) => {
                    self.stockham_steps(gpu, data, layout, s, dir, scale, 0, &mut steps)?
                }
                Recipe::Bluestein(b) => {
                    let m = b.m;
                    let a = self.scratch(gpu, (layout.batch * m) as u64 * 8, 1)?;
                    let chirp = gpu.buffer_from("bluestein chirp", &b.chirp)?;
                    let kern = gpu.buffer_from("bluestein kernel", &b.kernel)?;
                    let acc = [
                        Access::ReadWrite,
                        Access::ReadWrite,
                        Access::Read,
                        Access::Read,
                        Access::Uniform,
                    ];
                    for mode in 0..3u32 {
                        let k = self.kernel(
                            gpu,
                            &format!("bluestein n={} mode={mode}", layout.n),
                            bluestein_source(layout.n, mode),
                            &acc,
                        )?;
                        let threads = if mode == 2 {
                            (layout.batch * layout.n) as u64
                        } else {
                            (layout.batch * m) as u64
                        };
                        let (groups, gx) = gpu.grid(threads.div_ceil(WG_X as u64))?;
                        let mut l = layout.layout();
                        l.grid_x = gx;
                        l.m = m as u32;
                        l.scale = if mode == 2 { scale } else { 1.0 };
                        let ub = gpu.buffer_from("bluestein layout", &[l])?;
                        let bindings = gpu.bind(
                            &k,
                            [
                                data.into(),
                                (&a).into(),
                                (&chirp).into(),
                                (&kern).into(),
                                (&ub).into(),
                            ],
                        )?;
                        steps.push(Step {
                            kernel: k,
                            bindings,
                            groups,
                            _owned: vec![ub, chirp.clone(), kern.clone(), a.clone()],
                        });
                        if mode == 0 {
                            let rows = Strided::rows(m, layout.batch, 0);
                            self.stockham_steps(
                                gpu,
                                &a,
                                rows,
                                &b.inner,
                                Direction::Forward,
                                1.0,
                                2,
                                &mut steps,
                            )?;
                        } else if mode == 1 {
                            let rows = Strided::rows(m, layout.batch, 0);
                            self.stockham_steps(
                                gpu,
                                &a,
                                rows,
                                &b.inner,
                                Direction::Inverse,
                                1.0,
                                2,
                                &mut steps,
                            )?;
                        }
                    }
                }
            }
        }
        Ok(BoundFft {
            steps,
            label: format!("fft n={} batch={}", layout.n, layout.batch),
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn stockham_steps(
        &self,
        gpu: &Gpu,
        data: &GpuBuffer,
        layout: Strided,
        plan: &Stockham,
        dir: Direction,
        scale: f32,
        scratch_slot: u32,
        steps: &mut Vec<Step>,
    ) -> Result<()> {
        let n = layout.n;
        let strided = layout.es != 1;
        let wg_bytes = gpu.workgroup_storage() as usize;
        let fits = 2 * n * 8 <= wg_bytes;
        let exec = if strided { self.columns } else { self.rows };
        let use_wg = fits && exec == Execution::Workgroup;
        if use_wg {
            let tw = gpu.buffer_from("fft twiddles", &plan.twiddles)?;
            // Transforms per workgroup: up to 2048 elements in flight, at least 1.
            let max_tpw = (wg_bytes / (16 * n)).max(1);
            let want = if strided { 16 } else { (1024 / n).max(1) };
            let tpw = want.min(max_tpw).min(layout.batch).max(1);
            let len = n * tpw;
            let max_r = plan.passes.iter().map(|p| p.radix).max().unwrap_or(2);
            let wg = (len / max_r)
                .next_power_of_two()
                .clamp(32, 256)
                .min(gpu.max_invocations() as usize);
            let src = wg_source(plan, tpw, wg, dir, strided);
            let k = self.kernel(
                gpu,
                &format!("fft wg n={n} tpw={tpw}"),
                src,
                &[Access::ReadWrite, Access::Read, Access::Uniform],
            )?;
            let (groups, gx) = gpu.grid(layout.batch.div_ceil(tpw) as u64)?;
            let mut l = layout.layout();
            l.grid_x = gx;
            l.scale = scale;
            let ub = gpu.buffer_from("fft layout", &[l])?;
            let bindings = gpu.bind(&k, [data.into(), (&tw).into(), (&ub).into()])?;
            steps.push(Step {
                kernel: k,
                bindings,
                groups,
                _owned: vec![ub, tw],
            });
            return Ok(());
        }
        // Global passes, ping-pong with a scratch of the data's size; an odd count gets a
        // radix-1 copy pass so the result lands back in `data`.
        let scratch = self.scratch(gpu, data.size(), scratch_slot)?;
        let regrouped = codegen::pass_radices(n, PASS_MAX_RADIX).map(|r| Stockham::new(&r));
        let plan = regrouped.as_ref().unwrap_or(plan);
        let tw = gpu.buffer_from("fft twiddles", &plan.twiddles)?;
        let mut passes = plan.passes.clone();
        if passes.len() % 2 == 1 {
            passes.push(super::plan::Pass {
                radix: 1,
                ns: n,
                tw_offset: 0,
            });
        }
        let npass = passes.len();
        for (i, p) in passes.iter().enumerate() {
            let jfast = !strided;
            let k = self.kernel(
                gpu,
                &format!("fft pass n={n} r={}", p.radix),
                pass_source(n, p.radix, p.ns, dir, jfast),
                &[
                    Access::Read,
                    Access::ReadWrite,
                    Access::Read,
                    Access::Uniform,
                ],
            )?;
            let threads = (layout.batch * (n / p.radix)) as u64;
            let (groups, gx) = gpu.grid(threads.div_ceil(WG_X as u64))?;
            let mut l = layout.layout();
            l.grid_x = gx;
            l.tw_off = p.tw_offset as u32;
            l.scale = if i + 1 == npass { scale } else { 1.0 };
            let ub = gpu.buffer_from("fft layout", &[l])?;
            let (src, dst) = if i % 2 == 0 {
                (data, &scratch)
            } else {
                (&scratch, data)
            };
            let bindings = gpu.bind(&k, [src.into(), dst.into(), (&tw).into(), (&ub).into()])?;
            steps.push(Step {
                kernel: k,
                bindings,
                groups,
                _owned: vec![ub, tw.clone(), scratch.clone()],
            });
        }
        Ok(())
    }

    /// Bind a 2-D transform of the images described by `grid`: rows, then columns.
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
