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
    /// `1 / batch` in f32, for the division-free split of a flat invocation index.
    pub inv_batch: f32,
    /// `1 / bg` in f32, for the division-free split of a transform index into its group.
    pub inv_bg: f32,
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

    /// The same transforms taken two neighbours at a time, in units of `vec4` pairs of
    /// elements (see [`PassShape::pair`]); `None` unless neighbouring transforms are adjacent
    /// (`bs0 = 1`), in even numbers, and every stride and the offset are even.
    pub fn paired(&self) -> Option<Strided> {
        let even = |v: usize| v % 2 == 0;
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
            inv_batch: 1.0 / self.batch.max(1) as f32,
            inv_bg: 1.0 / self.bg.max(1) as f32,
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

/// Largest radix of one global pass on CPU adapters (fewer passes, each with more registers:
/// llvmpipe spills to cache-resident stack cheaply).
pub const PASS_MAX_RADIX: usize = 64;

/// Largest radix of one global pass on GPUs (lengths beyond workgroup memory): register
/// pressure and occupancy there favour the radices of the workgroup kernel.
pub const GPU_PASS_MAX_RADIX: usize = 16;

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

/// The pyramid buffers a fused band transform reads or writes besides its own data.
#[derive(Clone, Copy, Debug)]
pub struct BandBuffers<'a> {
    /// The full-frame spectrum (load) or collapse accumulator (accumulate), complex.
    pub full: &'a GpuBuffer,
    /// The group's filters, `count × height × width` real gains in FFT order.
    pub filters: &'a GpuBuffer,
    /// The group's `BandParams` uniform (`shaders/common/band_index.wgsl`).
    pub params: &'a GpuBuffer,
    /// Width of the full-frame spectrum, elements.
    pub full_width: usize,
    /// Where the filters are non-zero; with it the fused transforms skip the rest (see
    /// [`BandSupport`]). `None`: every row and column is transformed.
    pub support: Option<&'a BandSupport>,
}

/// Which crop rows and columns of a band group's filters hold any non-zero gain.
///
/// The build's inverse transform runs its row passes only over live rows (a dead spectrum row
/// is zero, and so is its transform: the row passes write a buffer whose dead rows stay zero),
/// and the collapse's forward transform runs its column passes only over live columns (the
/// accumulate multiplies a dead column by zero gains). Skipping is exact: the outputs equal
/// the full transforms' (up to the sign of zero). Pyramid filters are one-sided wedges, so at
/// 1000×500 half-octave K = 8 19 % of the rows and of the columns are dead (weighted by
/// coefficients; 18-20 % on every large level).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BandSupport {
    /// `count · height`: band b's crop row i (FFT order) at `b·height + i`.
    pub rows: Vec<bool>,
    /// `count · width`: band b's crop column j at `b·width + j`.
    pub cols: Vec<bool>,
}

impl BandSupport {
    /// The support of `count` row-major `height × width` filters stored one after another.
    pub fn from_filters(filters: &[f32], count: usize, height: usize, width: usize) -> BandSupport {
        assert_eq!(filters.len(), count * height * width, "filter storage size");
        let mut rows = vec![false; count * height];
        let mut cols = vec![false; count * width];
        for b in 0..count {
            for i in 0..height {
                let row = &filters[(b * height + i) * width..(b * height + i + 1) * width];
                for (j, &g) in row.iter().enumerate() {
                    if g != 0.0 {
                        rows[b * height + i] = true;
                        cols[b * width + j] = true;
                    }
                }
            }
        }
        BandSupport { rows, cols }
    }

    /// Fraction of rows and of columns that are live.
    pub fn live_fractions(&self) -> (f64, f64) {
        let f = |v: &[bool]| v.iter().filter(|&&x| x).count() as f64 / v.len().max(1) as f64;
        (f(&self.rows), f(&self.cols))
    }
}

/// The buffers an amplifying first pass reads (the magnifier's, for one band group and α).
#[derive(Clone, Copy, Debug)]
pub struct AmpBuffers<'a> {
    /// Band coefficients of the current frame, complex.
    pub coef: &'a GpuBuffer,
    /// Band-passed phase, f32 per coefficient.
    pub dphi: &'a GpuBuffer,
    /// Reference frame's coefficients (read with `attenuate`).
    pub refc: &'a GpuBuffer,
    /// `AmpParams` uniform (α).
    pub params: &'a GpuBuffer,
    /// Attenuate other motion.
    pub attenuate: bool,
}

/// The buffers a first pass with phase, Butterworth update and amplification uses: those of
/// [`AmpBuffers`] (its `dphi` is neither read nor written: the filtered phase stays in
/// registers) plus the filter's.
#[derive(Clone, Copy, Debug)]
pub struct PhaseAmpBuffers<'a> {
    /// Coefficients, reference, `AmpParams` (coefficient count, α); `dphi` unused.
    pub amp: AmpBuffers<'a>,
    /// Butterworth state (layout of `shaders/common/state_f32.wgsl` or `state_f16.wgsl`).
    pub state: &'a GpuBuffer,
    /// Biquad sections as a uniform: (b0, b1, b2, a1), (a2, 0, 0, 0) per section, then two
    /// vec4 of padding (`shaders/common/phase_fn.wgsl`).
    pub sos: &'a GpuBuffer,
    /// Biquad sections.
    pub nsec: u32,
    /// State stored as binary16 pairs.
    pub f16_state: bool,
}

/// What the collapse's first pass loads instead of already amplified bands.
#[derive(Clone, Copy, Debug)]
pub enum Amplified<'a> {
    /// Amplify filtered phase computed by an earlier dispatch.
    Filtered(AmpBuffers<'a>),
    /// Compute phase, filter and amplify in the pass (streaming Butterworth, one α).
    Streaming(PhaseAmpBuffers<'a>),
}

/// Where a chain of global passes starts and ends and which transforms it runs.
#[derive(Clone, Copy, Default)]
struct Chain<'a> {
    /// First pass reads this instead of the data (unfused passes only).
    input: Option<&'a GpuBuffer>,
    /// Last pass writes this instead of the data (not with an accumulate).
    output: Option<&'a GpuBuffer>,
    /// Per transform of the layout (unpaired units): carries data. Passes run over the live
    /// ones only ([`BandSupport`]).
    live: Option<&'a [bool]>,
}

#[derive(Clone, Copy)]
enum Fuse<'a> {
    None,
    Load(BandBuffers<'a>),
    Accumulate(BandBuffers<'a>),
    Amplify(Amplified<'a>),
}

/// Plans, compiles and binds FFTs; caches plans, kernels and scratch buffers.
pub struct FftEngine {
    planner: Planner,
    kernels: Mutex<HashMap<String, Arc<Kernel>>>,
    scratch: Mutex<HashMap<(u64, u32), GpuBuffer>>,
    rows: Execution,
    columns: Execution,
    max_radix: usize,
    /// Global passes read their twiddles from a uniform where it fits, and strided ones take
    /// the butterfly from the workgroup (CPU adapters: llvmpipe gathers uniforms in SIMD; a
    /// GPU's constant cache would serialise the divergent reads of row passes).
    uniform_twiddles: bool,
    /// Global passes take two columns or two butterflies per invocation
    /// ([`PassShape::pair`]) where the layout allows (CPU adapters).
    paired_passes: bool,
    /// Fused band transforms skip the rows and columns outside the filters' support
    /// ([`BandSupport`]).
    skip_dead: bool,
}

impl std::fmt::Debug for FftEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FftEngine")
            .field("plans", &self.planner.len())
            .finish()
    }
}

/// What the first or last pass of a transform reads or writes besides the plain ping-pong.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PassIo {
    /// Read `src`, write `dst`.
    Plain,
    /// Read `src` as the full-frame spectrum and load `spectrum · filter` for every band
    /// element (the pyramid build's crop and filter multiply).
    BandLoad,
    /// Add `2 · filter · output` of all the level's bands into `dst` as the full-frame
    /// accumulator (the pyramid collapse); the pass runs over one band's transforms and loops
    /// over the bands.
    BandAccumulate,
    /// Read `src` as band coefficients and load them amplified, `c·exp(iα·Δφ)` (with
    /// `attenuate`, the reference phase instead of c's own; `shaders/common/amplify_fn.wgsl`).
    AmplifyLoad {
        /// Attenuate other motion.
        attenuate: bool,
    },
    /// Read `src` as band coefficients, compute the phase difference to the reference, run
    /// the Butterworth update (state written back) and load the amplified
    /// coefficient (`shaders/fft_phase_io.wgsl`).
    PhaseAmplifyLoad {
        /// Attenuate other motion.
        attenuate: bool,
        /// Biquad sections.
        nsec: u32,
        /// State stored as binary16 pairs.
        f16_state: bool,
    },
}

/// The WGSL source of one Stockham pass kernel (any radix the generator supports, see
/// [`codegen::supported`]).
pub fn pass_source(n: usize, radix: usize, ns: usize, dir: Direction, jfast: bool) -> String {
    pass_source_io(
        n,
        radix,
        ns,
        dir,
        jfast,
        PassIo::Plain,
        PassShape::default(),
    )
}

/// Layout facts a pass kernel is specialised on (so it can skip integer divisions).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PassShape {
    /// Every transform is in the layout's first group (`batch ≤ bg`): start = offset + q·bs0.
    pub one_group: bool,
    /// The dispatch has fewer than 2^24 invocations: the flat index is split with an f32
    /// reciprocal instead of an integer division.
    pub fast_div: bool,
    /// The pass's own twiddles (`NS·(RADIX−1)` of them, from index 0) are a uniform
    /// `array<vec4<f32>>` (cos, sin, 0, 0) instead of a storage slice at `lay.tw_off`: llvmpipe
    /// gathers uniforms in SIMD but loads storage lane by lane (≈ 3 ns per load there).
    pub uniform_twiddles: bool,
    /// Two of everything per invocation as `vec4<f32>` (re, im, re', im'); llvmpipe pays per
    /// load and store, not per byte (16 bytes cost ≈ 1.3× 8). Strided passes: two
    /// neighbouring transforms, the layout given in units of such pairs (plain I/O or the
    /// band accumulate). Contiguous (`jfast`) passes: butterflies j and j + 1 of one
    /// transform, which needs `N / RADIX` even, `NS` even (or `NS = 1` and an even radix) and
    /// an even start (layout in elements, as unpaired); any I/O but the accumulate.
    pub pair: bool,
    /// Strided passes: dispatched as a (transforms / WG_X) × (N / RADIX) grid whose y is the
    /// butterfly, so each workgroup's invocations share j and read the same twiddles.
    pub j_group: bool,
    /// Length in `vec4<u32>` of a uniform list at binding [`PassShape::live_binding`] (0: none).
    /// The pass runs over `lay.batch` live transforms and takes transform `live[q]`; the
    /// accumulate instead reads, per crop column q, a count at `q·(K+1)` and that many band
    /// indices after it, and sums only those bands ([`BandSupport`]).
    pub live_len: u32,
    /// Binding of the live list (the first after the I/O hook's).
    pub live_binding: u32,
}

/// [`pass_source`] with band I/O fused into the loads or stores.
pub fn pass_source_io(
    n: usize,
    radix: usize,
    ns: usize,
    dir: Direction,
    jfast: bool,
    io: PassIo,
    shape: PassShape,
) -> String {
    let ind = if io == PassIo::BandAccumulate {
        "        "
    } else {
        "    "
    };
    let mut body = String::new();
    if io == PassIo::BandLoad {
        // Rows of the K band images: row q is crop row q % hb of its band.
        body.push_str(if shape.fast_div {
            "    let row_off = band_row(bp, divmod_small(q, bp.hb, bp.inv_hb).y) * bp.full_w;\n"
        } else {
            "    let row_off = band_row(bp, q % bp.hb) * bp.full_w;\n"
        });
    }
    let pair_rows = shape.pair && jfast;
    assert!(
        !shape.pair
            || io == PassIo::Plain
            || (pair_rows && io != PassIo::BandAccumulate)
            || (!jfast && io == PassIo::BandAccumulate),
        "paired columns have plain I/O or accumulate; paired butterflies have no accumulate"
    );
    assert!(
        !pair_rows || ((n / radix) % 2 == 0 && (ns % 2 == 0 || (ns == 1 && radix % 2 == 0))),
        "paired butterflies need N / RADIX even and NS even (or NS = 1 and RADIX even)"
    );
    let cmul_tw = if shape.pair { "cmul_pair" } else { "cmul" };
    let mut xs = Vec::with_capacity(radix);
    for r in 0..radix {
        // Paired: elements j and j + 1 (j even, start even) as one vec4, from the even one.
        let e = if pair_rows {
            format!("base + j + {r}u * NB")
        } else {
            format!("base + (j + {r}u * NB) * lay.es")
        };
        let p = if pair_rows { "2" } else { "" };
        let load = match io {
            PassIo::BandLoad => format!("band_load{p}({e}, row_off, j + {r}u * NB)"),
            PassIo::AmplifyLoad { .. } => format!("amplify_load{p}({e})"),
            PassIo::PhaseAmplifyLoad { .. } => format!("phase_amplify_load{p}({e})"),
            _ if pair_rows => format!("src[({e}) >> 1u]"),
            _ => format!("src[{e}]"),
        };
        body.push_str(&format!("{ind}let x{r} = {load};\n"));
        if ns > 1 && r > 0 && pair_rows {
            // Butterfly j + 1 has k + 1: its twiddles follow k's.
            body.push_str(&format!(
                "{ind}let w{r} = tw[tb + {m}u];\n{ind}let v{r} = tw[tb + {}u];\n{ind}let xt{r} = cmul_pair2(x{r}, vec2<f32>(w{r}.x, DIR * w{r}.y), vec2<f32>(v{r}.x, DIR * v{r}.y));\n",
                radix - 1 + r - 1,
                m = r - 1
            ));
            xs.push(format!("xt{r}"));
        } else if ns > 1 && r > 0 {
            body.push_str(&format!(
                "{ind}let w{r} = tw[tb + {}u];\n{ind}let xt{r} = {cmul_tw}(x{r}, vec2<f32>(w{r}.x, DIR * w{r}.y));\n",
                r - 1
            ));
            xs.push(format!("xt{r}"));
        } else {
            xs.push(format!("x{r}"));
        }
    }
    let (code, out) = codegen::dft_code_lanes(&xs, dir, shape.pair);
    if io == PassIo::BandAccumulate {
        for line in code.lines() {
            body.push_str("    ");
            body.push_str(line);
            body.push('\n');
        }
    } else {
        body.push_str(&code);
    }
    let mut kernel = if io == PassIo::BandAccumulate {
        // One invocation per butterfly of one band's transform; the K bands of the level are
        // `lay.bg` transforms apart; their outputs are summed with the filter weights in
        // registers and added to the spectrum once.
        // Paired: q is a pair of neighbouring columns, sums and outputs vec4, filters vec2.
        let mut pre = String::new();
        let mut post = String::new();
        for r in 0..radix {
            pre.push_str(&if shape.pair {
                format!("    var s{r} = vec4<f32>(0.0, 0.0, 0.0, 0.0);\n")
            } else {
                format!("    var s{r} = vec2<f32>(0.0, 0.0);\n")
            });
        }
        for (r, y) in out.iter().enumerate() {
            let f = if shape.pair {
                format!("filt[e{r}].xxyy")
            } else {
                format!("filt[e{r}]")
            };
            body.push_str(&format!(
                "        let e{r} = base + (o + {r}u * NS) * lay.es;\n        s{r} += (2.0 * {f}) * {y};\n"
            ));
            post.push_str(&if shape.pair {
                format!("    band_accumulate2(o + {r}u * NS, q, s{r} * lay.scale);\n")
            } else {
                format!("    band_accumulate(o + {r}u * NS, col, s{r} * lay.scale);\n")
            });
        }
        // Columns of one band: q < bg is the crop column; band b's column starts at
        // offset + b·bs1 + q·bs0.
        let col = if shape.pair {
            ""
        } else {
            "    let col = band_col(bp, q);\n"
        };
        let lo = if shape.live_len > 0 {
            "    let lrow = q * (bp.k + 1u);\n    let lc = live_at(lrow);\n    for (var t = 0u; t < lc; t++) {\n        let band = live_at(lrow + 1u + t);\n"
        } else {
            "    for (var band = 0u; band < bp.k; band++) {\n"
        };
        let main = format!(
            "{pre}{lo}        let base = lay.offset + band * lay.bs1 + q * lay.bs0;\n{body}    }}\n{col}{post}"
        );
        shaders::FFT_PASS.replace("    //@BUTTERFLY\n", &main)
    } else {
        for (r, y) in out.iter().enumerate() {
            if pair_rows && ns == 1 {
                // Butterfly j writes o + r, butterfly j + 1 writes o + RADIX + r: outputs r and
                // r + 1 of each are neighbours (o = j·RADIX even).
                if r % 2 == 1 {
                    let y0 = &out[r - 1];
                    body.push_str(&format!(
                        "    dst[(base + o + {}u) >> 1u] = vec4<f32>({y0}.xy, {y}.xy) * lay.scale;\n    dst[(base + o + RADIX + {}u) >> 1u] = vec4<f32>({y0}.zw, {y}.zw) * lay.scale;\n",
                        r - 1,
                        r - 1
                    ));
                }
            } else if pair_rows {
                // Outputs o and o + 1 (NS even keeps k and k + 1 in one group; o even).
                body.push_str(&format!(
                    "    dst[(base + o + {r}u * NS) >> 1u] = {y} * lay.scale;\n"
                ));
            } else {
                body.push_str(&format!(
                    "    dst[base + (o + {r}u * NS) * lay.es] = {y} * lay.scale;\n"
                ));
            }
        }
        shaders::FFT_PASS.replace("    //@BUTTERFLY\n", &body)
    };
    // Transforms the dispatch covers: all of them, or one band's worth when accumulating.
    let batch = if io == PassIo::BandAccumulate {
        "lay.bg"
    } else {
        "lay.batch"
    };
    kernel = kernel.replace("PASS_BATCH", batch);
    if shape.live_len > 0 {
        if io != PassIo::BandAccumulate {
            kernel = kernel.replace("    //@LIVE\n", "    q = live_at(q);\n");
        }
        kernel.push_str(&format!(
            "\n@group(0) @binding({}) var<uniform> live: array<vec4<u32>, {}>;\n\nfn live_at(i: u32) -> u32 {{\n    return live[i >> 2u][i & 3u];\n}}\n",
            shape.live_binding, shape.live_len
        ));
    }
    if pair_rows {
        // One invocation per pair of butterflies (j even).
        let split = "        j = flat % NB;\n        q = flat / NB;\n";
        debug_assert!(kernel.contains(split));
        kernel = kernel.replace(
            split,
            "        j = 2u * (flat % (NB / 2u));\n        q = flat / (NB / 2u);\n",
        );
    }
    if shape.pair {
        // (The accumulate's dst is the full spectrum, declared vec4 likewise.)
        kernel = kernel
            .replace(
                "var<storage, read> src: array<vec2<f32>>;",
                "var<storage, read> src: array<vec4<f32>>;",
            )
            .replace(
                "var<storage, read_write> dst: array<vec2<f32>>;",
                "var<storage, read_write> dst: array<vec4<f32>>;",
            );
    }
    if shape.uniform_twiddles {
        kernel = kernel
            .replace(
                "var<storage, read> tw: array<vec2<f32>>;",
                &format!(
                    "var<uniform> tw: array<vec4<f32>, {}>;",
                    (ns * (radix - 1)).max(1)
                ),
            )
            .replace("let tb = lay.tw_off + k", "let tb = k");
    }
    let mut parts = vec![shaders::COMPLEX, shaders::FFT_PARAMS];
    let mut consts = vec![
        Const::U32("N", n as u32),
        Const::U32("RADIX", radix as u32),
        Const::U32("NS", ns as u32),
        Const::F32("DIR", dir.sign()),
        Const::U32("WG_X", WG_X),
        Const::Bool("JFAST", jfast),
        Const::Bool("ONE_GROUP", shape.one_group),
        Const::Bool("J_GROUP", shape.j_group),
        Const::Bool("FAST_DIV", shape.fast_div),
    ];
    match io {
        PassIo::Plain => parts.push(&kernel),
        PassIo::BandLoad | PassIo::BandAccumulate => {
            let hook = match (shape.pair, io) {
                (false, _) => shaders::FFT_BAND_IO,
                (true, PassIo::BandLoad) => shaders::FFT_BAND_IO_PAIR,
                (true, _) => shaders::FFT_BAND_ACC_PAIR,
            };
            parts.extend([shaders::BAND_INDEX, &kernel, hook]);
        }
        PassIo::AmplifyLoad { attenuate } => {
            consts.push(Const::Bool("ATTENUATE", attenuate));
            let hook = if pair_rows {
                shaders::FFT_AMPLIFY_IO_PAIR
            } else {
                shaders::FFT_AMPLIFY_IO
            };
            parts.extend([shaders::AMPLIFY_FN, &kernel, hook]);
        }
        PassIo::PhaseAmplifyLoad {
            attenuate,
            nsec,
            f16_state,
        } => {
            consts.push(Const::Bool("ATTENUATE", attenuate));
            consts.push(Const::U32("NSEC", nsec));
            let state = match (f16_state, pair_rows) {
                (true, false) => shaders::STATE_F16,
                (false, false) => shaders::STATE_F32,
                (true, true) => shaders::STATE_PAIR_F16,
                (false, true) => shaders::STATE_PAIR_F32,
            };
            let state = shaders::state_at_binding(state, 7);
            let (phase_fn, hook) = if pair_rows {
                ("", shaders::FFT_PHASE_IO_PAIR)
            } else {
                (shaders::PHASE_FN, shaders::FFT_PHASE_IO)
            };
            return shaders::compose(
                &consts,
                &[
                    shaders::COMPLEX,
                    shaders::FFT_PARAMS,
                    shaders::AMPLIFY_FN,
                    &state,
                    phase_fn,
                    &kernel,
                    hook,
                ],
            );
        }
    }
    shaders::compose(&consts, &parts)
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
        let mut e = FftEngine::with_execution(
            Execution::from_env("PHASEMAG_FFT_ROWS", default),
            Execution::from_env("PHASEMAG_FFT_COLUMNS", default),
        );
        match gpu.class() {
            AdapterClass::Gpu => e.max_radix = GPU_PASS_MAX_RADIX,
            AdapterClass::Cpu => {
                e.uniform_twiddles = true;
                e.paired_passes = true;
            }
        }
        e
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
            max_radix: PASS_MAX_RADIX,
            uniform_twiddles: false,
            paired_passes: false,
            skip_dead: true,
        }
    }

    /// The same engine with global-pass twiddles in uniforms (`true`, the CPU-adapter default
    /// of [`FftEngine::new`]) or in a storage buffer (`false`). With uniforms, strided passes
    /// also take their butterfly from the workgroup ([`PassShape::j_group`]) so that all lanes
    /// read the same twiddles.
    pub fn with_uniform_twiddles(mut self, on: bool) -> FftEngine {
        self.uniform_twiddles = on;
        self
    }

    /// The same engine with global passes taking two columns or two butterflies per invocation
    /// where the layout allows ([`PassShape::pair`]; `true`, the CPU-adapter default of
    /// [`FftEngine::new`]; contiguous transforms then prefer all-even radices) or one (`false`).
    pub fn with_paired_passes(mut self, on: bool) -> FftEngine {
        self.paired_passes = on;
        self
    }

    /// Let fused band transforms skip the rows (build) and columns (collapse) outside their
    /// filters' support when the pyramid gives it ([`BandBuffers::support`]; on by default:
    /// exact).
    pub fn with_dead_skipping(mut self, on: bool) -> FftEngine {
        self.skip_dead = on;
        self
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
        self.global_passes(
            gpu,
            data,
            layout,
            plan,
            dir,
            scale,
            scratch_slot,
            Fuse::None,
            Chain::default(),
            steps,
        )
    }

    /// Global Stockham passes (radices regrouped into as few passes as possible), ping-pong
    /// with a scratch of the data's size. Unfused, an odd count gets a radix-1 copy pass so the
    /// result lands back in `data`; with band I/O the first pass reads the spectrum (load) or
    /// the last writes the accumulator, and the chain is arranged to need no copy.
    #[allow(clippy::too_many_arguments)]
    fn global_passes(
        &self,
        gpu: &Gpu,
        data: &GpuBuffer,
        layout: Strided,
        plan: &Stockham,
        dir: Direction,
        scale: f32,
        scratch_slot: u32,
        fuse: Fuse<'_>,
        chain: Chain<'_>,
        steps: &mut Vec<Step>,
    ) -> Result<()> {
        let n = layout.n;
        let strided = layout.es != 1;
        let scratch = self.scratch(gpu, data.size(), scratch_slot)?;
        let fin = chain.output.unwrap_or(data);
        let radices = if self.paired_passes && !strided {
            // Even radices let every contiguous pass pair its butterflies; otherwise an even
            // radix first makes NS even in the later passes.
            codegen::pass_radices_even(n, self.max_radix).or_else(|| {
                codegen::pass_radices(n, self.max_radix).map(|mut r| {
                    r.sort_by_key(|x| x % 2);
                    r
                })
            })
        } else {
            codegen::pass_radices(n, self.max_radix)
        };
        let regrouped = radices.map(|r| Stockham::new(&r));
        let plan = regrouped.as_ref().unwrap_or(plan);
        let tw = gpu.buffer_from("fft twiddles", &plan.twiddles)?;
        // Twiddles of one pass as a uniform (cos, sin, 0, 0) array, where it fits.
        let uniform_tw = |p: &super::plan::Pass| -> Result<Option<GpuBuffer>> {
            let len = p.ns * p.radix.saturating_sub(1);
            if !self.uniform_twiddles || p.ns <= 1 || (len * 16) as u64 > gpu.max_uniform_binding()
            {
                return Ok(None);
            }
            let v: Vec<[f32; 4]> = plan.twiddles[p.tw_offset..p.tw_offset + len]
                .iter()
                .map(|w| [w[0], w[1], 0.0, 0.0])
                .collect();
            Ok(Some(gpu.buffer_from("fft pass twiddles", &v)?))
        };
        let mut passes = plan.passes.clone();
        let in_place = chain.input.is_none_or(|b| std::ptr::eq(b, fin));
        if matches!(fuse, Fuse::None) && in_place && passes.len() % 2 == 1 {
            passes.push(super::plan::Pass {
                radix: 1,
                ns: n,
                tw_offset: 0,
            });
        }
        let npass = passes.len();
        let mut input: &GpuBuffer = match fuse {
            Fuse::Load(b) => b.full,
            Fuse::Amplify(Amplified::Filtered(a)) => a.coef,
            Fuse::Amplify(Amplified::Streaming(a)) => a.amp.coef,
            _ => chain.input.unwrap_or(data),
        };
        // Ends on `fin`: pass i writes it when an even number of passes follow.
        let ping = |i: usize| -> &GpuBuffer {
            if (npass - 1 - i) % 2 == 0 {
                fin
            } else {
                &scratch
            }
        };
        for (i, p) in passes.iter().enumerate() {
            let last = i + 1 == npass;
            let (io, output): (PassIo, &GpuBuffer) = match fuse {
                Fuse::None => (PassIo::Plain, ping(i)),
                Fuse::Load(_) | Fuse::Amplify(_) => (
                    match (i, fuse) {
                        (0, Fuse::Load(_)) => PassIo::BandLoad,
                        (0, Fuse::Amplify(Amplified::Filtered(a))) => PassIo::AmplifyLoad {
                            attenuate: a.attenuate,
                        },
                        (0, Fuse::Amplify(Amplified::Streaming(a))) => PassIo::PhaseAmplifyLoad {
                            attenuate: a.amp.attenuate,
                            nsec: a.nsec,
                            f16_state: a.f16_state,
                        },
                        _ => PassIo::Plain,
                    },
                    ping(i),
                ),
                Fuse::Accumulate(b) => {
                    if last {
                        (PassIo::BandAccumulate, b.full)
                    } else {
                        (PassIo::Plain, if i % 2 == 0 { &scratch } else { data })
                    }
                }
            };
            let jfast = !strided;
            let even = |v: usize| v % 2 == 0;
            let (paired, pair_rows) = if !self.paired_passes {
                (None, false)
            } else if strided {
                let p = match (io, fuse) {
                    (PassIo::Plain, _) => layout.paired(),
                    (PassIo::BandAccumulate, Fuse::Accumulate(b)) if even(b.full_width) => {
                        layout.paired()
                    }
                    _ => None,
                };
                (p, false)
            } else {
                // Two butterflies per invocation: N / RADIX even, an even start, and NS even
                // (or NS = 1 with an even radix, whose outputs pair within a butterfly). The
                // fused band load also needs an even full-spectrum width.
                let io_ok = match (io, fuse) {
                    (PassIo::BandAccumulate, _) => false,
                    (PassIo::BandLoad, Fuse::Load(b)) => even(b.full_width),
                    _ => true,
                };
                let ok = io_ok
                    && even(n / p.radix)
                    && (even(p.ns) || (p.ns == 1 && even(p.radix)))
                    && even(layout.offset)
                    && even(layout.bs0)
                    && even(layout.bs1);
                (None, ok)
            };
            // Bindings 0-3 (src, dst, twiddles, layout) and the I/O hook's own from 4 on.
            let mut extra: Vec<(&GpuBuffer, Access)> = match (io, fuse) {
                (PassIo::Plain, _) | (_, Fuse::None) => Vec::new(),
                (_, Fuse::Amplify(Amplified::Streaming(a))) => vec![
                    (a.sos, Access::Uniform),
                    (a.amp.refc, Access::Read),
                    (a.amp.params, Access::Uniform),
                    (a.state, Access::ReadWrite),
                ],
                (_, Fuse::Amplify(Amplified::Filtered(a))) => vec![
                    (a.dphi, Access::Read),
                    (a.refc, Access::Read),
                    (a.params, Access::Uniform),
                ],
                (_, Fuse::Load(b) | Fuse::Accumulate(b)) => {
                    vec![(b.filters, Access::Read), (b.params, Access::Uniform)]
                }
            };
            if let (true, PassIo::BandLoad, Fuse::Load(b)) = (pair_rows, io, fuse) {
                // The spectrum again, as vec2, for column pairs that straddle the wrap.
                extra.push((b.full, Access::Read));
            }
            let mut acc = vec![
                Access::Read,
                Access::ReadWrite,
                Access::Read,
                Access::Uniform,
            ];
            acc.extend(extra.iter().map(|(_, a)| *a));
            let pass_layout = paired.unwrap_or(layout);
            // The live transforms in this pass's units (a pair is live if either half is),
            // or for the accumulate, per crop column unit: the count, then the live bands.
            let per = if paired.is_some() { 2 } else { 1 };
            let live_list: Option<Vec<u32>> = chain.live.map(|lv| {
                if io == PassIo::BandAccumulate {
                    let k = layout.batch / layout.bg.max(1);
                    let mut v = Vec::with_capacity(pass_layout.bg * (k + 1));
                    for q in 0..pass_layout.bg {
                        let at = v.len();
                        v.push(0);
                        for b in 0..k {
                            if (0..per).any(|c| lv[b * layout.bg + q * per + c]) {
                                v.push(b as u32);
                            }
                        }
                        v[at] = (v.len() - at - 1) as u32;
                        v.resize(at + k + 1, 0);
                    }
                    v
                } else {
                    (0..pass_layout.batch)
                        .filter(|&q| (0..per).any(|c| lv[q * per + c]))
                        .map(|q| q as u32)
                        .collect()
                }
            });
            let transforms = match (&live_list, io) {
                (_, PassIo::BandAccumulate) => pass_layout.bg,
                (Some(v), _) => v.len(),
                (None, _) => pass_layout.batch,
            };
            if transforms == 0 {
                // Nothing live: nothing later reads what this pass would write.
                input = output;
                continue;
            }
            let invocations_per = if pair_rows {
                n / p.radix / 2
            } else {
                n / p.radix
            };
            let threads = (transforms * invocations_per) as u64;
            let pass_tw = uniform_tw(p)?;
            let shape = PassShape {
                one_group: pass_layout.batch <= pass_layout.bg,
                fast_div: threads < (1 << 24),
                uniform_twiddles: pass_tw.is_some(),
                pair: paired.is_some() || pair_rows,
                j_group: strided
                    && self.uniform_twiddles
                    && (n / p.radix) as u64 <= gpu.max_groups_per_dim() as u64
                    && (transforms as u64).div_ceil(WG_X as u64) <= gpu.max_groups_per_dim() as u64,
                // Rounded up to a power of two so that groups share kernels.
                live_len: live_list.as_ref().map_or(0, |v| {
                    v.len().div_ceil(4).next_power_of_two().max(16) as u32
                }),
                live_binding: acc.len() as u32,
            };
            let live_buf = match &live_list {
                Some(v) => {
                    let mut packed = vec![[0u32; 4]; shape.live_len as usize];
                    for (i, &x) in v.iter().enumerate() {
                        packed[i / 4][i % 4] = x;
                    }
                    acc.push(Access::Uniform);
                    Some(gpu.buffer_from("fft live transforms", &packed)?)
                }
                None => None,
            };
            if shape.uniform_twiddles {
                acc[2] = Access::Uniform;
            }
            let k = self.kernel(
                gpu,
                &format!(
                    "fft pass n={n} r={} {io:?}{}{}{}",
                    p.radix,
                    if shape.pair { " paired" } else { "" },
                    if strided { " strided" } else { "" },
                    if shape.live_len > 0 { " live" } else { "" }
                ),
                pass_source_io(n, p.radix, p.ns, dir, jfast, io, shape),
                &acc,
            )?;
            let (groups, gx) = if shape.j_group {
                let gx = transforms.div_ceil(WG_X as usize) as u32;
                ([gx, (n / p.radix) as u32, 1], gx)
            } else {
                gpu.grid(threads.div_ceil(WG_X as u64))?
            };
            let mut l = pass_layout.layout();
            l.grid_x = gx;
            l.tw_off = p.tw_offset as u32;
            l.scale = if last { scale } else { 1.0 };
            l.inv_batch = 1.0 / transforms.max(1) as f32;
            if io != PassIo::BandAccumulate {
                l.batch = transforms as u32;
            }
            let ub = gpu.buffer_from("fft layout", &[l])?;
            let tw_bound = pass_tw.as_ref().unwrap_or(&tw);
            let mut slices: Vec<crate::gpu::Slice<'_>> =
                vec![input.into(), output.into(), tw_bound.into(), (&ub).into()];
            slices.extend(extra.iter().map(|(b, _)| crate::gpu::Slice::from(*b)));
            slices.extend(live_buf.iter().map(crate::gpu::Slice::from));
            let bindings = gpu.bind(&k, slices)?;
            let mut owned = vec![ub, tw.clone(), scratch.clone()];
            owned.extend(pass_tw);
            owned.extend(live_buf);
            steps.push(Step {
                kernel: k,
                bindings,
                groups,
                _owned: owned,
            });
            input = output;
        }
        Ok(())
    }

    /// True when a transform of `layout` runs as global passes with no Bluestein step, so band
    /// I/O can be fused into its first or last pass.
    fn fusable(&self, gpu: &Gpu, layout: &Strided) -> bool {
        let strided = layout.es != 1;
        let exec = if strided { self.columns } else { self.rows };
        let fits = 2 * layout.n * 8 <= gpu.workgroup_storage() as usize;
        layout.n > 1
            && layout.batch > 0
            && !(fits && exec == Execution::Workgroup)
            && codegen::pass_radices(layout.n, self.max_radix).is_some()
    }

    /// The pyramid build of one band group fused into its inverse 2-D transform: the first
    /// row pass loads `spectrum · filter` (layout of `band.params`) instead of reading `data`;
    /// the bands land in `data`. `None` where the transform is not made of global passes (a
    /// workgroup-memory transform on a GPU, or a Bluestein length): then crop and multiply run
    /// as their own dispatch.
    pub fn bind_2d_band_load(
        &self,
        gpu: &Gpu,
        data: &GpuBuffer,
        grid: Images,
        band: BandBuffers<'_>,
    ) -> Result<Option<BoundFft>> {
        self.bind_2d_fused(
            gpu,
            data,
            grid,
            Direction::Inverse,
            Fuse::Load(band),
            Fuse::None,
        )
    }

    /// The pyramid collapse of one band group fused into its forward 2-D transform: the last
    /// column pass adds `2 · filter · band` of all `grid.count` bands into `band.full`; `data`
    /// is left with intermediate values. `None` as for [`FftEngine::bind_2d_band_load`].
    pub fn bind_2d_band_accumulate(
        &self,
        gpu: &Gpu,
        data: &GpuBuffer,
        grid: Images,
        band: BandBuffers<'_>,
    ) -> Result<Option<BoundFft>> {
        self.bind_2d_fused(
            gpu,
            data,
            grid,
            Direction::Forward,
            Fuse::None,
            Fuse::Accumulate(band),
        )
    }

    /// The amplification and collapse of one band group and one α fused into its forward 2-D
    /// transform: the first row pass loads the amplified coefficients of `amp` (so no
    /// amplified copy is written), the last column pass accumulates as in
    /// [`FftEngine::bind_2d_band_accumulate`]. `data` (band-sized) holds intermediate values.
    pub fn bind_2d_band_amplify_accumulate(
        &self,
        gpu: &Gpu,
        data: &GpuBuffer,
        grid: Images,
        amp: Amplified<'_>,
        band: BandBuffers<'_>,
    ) -> Result<Option<BoundFft>> {
        self.bind_2d_fused(
            gpu,
            data,
            grid,
            Direction::Forward,
            Fuse::Amplify(amp),
            Fuse::Accumulate(band),
        )
    }

    fn bind_2d_fused(
        &self,
        gpu: &Gpu,
        data: &GpuBuffer,
        grid: Images,
        dir: Direction,
        fr: Fuse<'_>,
        fc: Fuse<'_>,
    ) -> Result<Option<BoundFft>> {
        let rows = Strided::rows(grid.width, grid.height * grid.count, grid.offset);
        let cols = Strided::columns(grid.height, grid.width, grid.count, grid.offset);
        if !self.fusable(gpu, &rows) || !self.fusable(gpu, &cols) {
            return Ok(None);
        }
        if grid.offset != 0 {
            // The fused loads index filters and per-coefficient state from element 0.
            return Err(Error::gpu("fused band FFTs need their images at element 0"));
        }
        if rows.extent() as u64 * 8 > data.size() {
            return Err(Error::gpu("fused band FFT layout exceeds its buffer"));
        }
        let scale = |n: usize| match dir {
            Direction::Forward => 1.0,
            Direction::Inverse => 1.0 / n as f32,
        };
        let mut steps = Vec::new();
        let plan_r = self.planner.plan(rows.n, dir);
        let plan_c = self.planner.plan(cols.n, dir);
        let (Recipe::Stockham(sr), Recipe::Stockham(sc)) = (&plan_r.recipe, &plan_c.recipe) else {
            return Ok(None);
        };
        // Skip the dead rows of the build's row passes and the dead columns of the collapse's
        // column passes, where the live lists fit in a uniform.
        let support = match (fr, fc) {
            (Fuse::Load(b), _) | (_, Fuse::Accumulate(b)) if self.skip_dead => b.support,
            _ => None,
        };
        let fits = |entries: usize| {
            (entries.div_ceil(4).next_power_of_two().max(16) * 16) as u64
                <= gpu.max_uniform_binding()
        };
        let skip_rows = matches!(fr, Fuse::Load(_))
            && support.is_some_and(|s| s.rows.len() == rows.batch && s.rows.contains(&false))
            && fits(rows.batch);
        let skip_cols = matches!(fc, Fuse::Accumulate(_))
            && support.is_some_and(|s| s.cols.len() == cols.batch && s.cols.contains(&false))
            && fits(cols.batch)
            && fits(cols.bg * (grid.count + 1));
        // The row passes of a skipping build end in a buffer only they write, so its dead rows
        // stay zero (as allocated) for the column passes.
        let zero_rows = if skip_rows {
            Some(gpu.buffer("band rows (dead rows zero)", data.size())?)
        } else {
            None
        };
        let mut push = |layout: Strided, plan: &Stockham, f: Fuse<'_>, chain: Chain<'_>| match f {
            Fuse::None if chain.input.is_none() => {
                self.stockham_steps(gpu, data, layout, plan, dir, scale(layout.n), 0, &mut steps)
            }
            _ => self.global_passes(
                gpu,
                data,
                layout,
                plan,
                dir,
                scale(layout.n),
                0,
                f,
                chain,
                &mut steps,
            ),
        };
        let live_rows = support.filter(|_| skip_rows).map(|s| s.rows.as_slice());
        let live_cols = support.filter(|_| skip_cols).map(|s| s.cols.as_slice());
        push(
            rows,
            sr,
            fr,
            Chain {
                input: None,
                output: zero_rows.as_ref(),
                live: live_rows,
            },
        )?;
        push(
            cols,
            sc,
            fc,
            Chain {
                input: zero_rows.as_ref(),
                output: None,
                live: live_cols,
            },
        )?;
        if let (Some(z), Some(first)) = (zero_rows, steps.first_mut()) {
            first._owned.push(z);
        }
        Ok(Some(BoundFft {
            steps,
            label: format!(
                "fused band fft {}x{}x{}",
                grid.height, grid.width, grid.count
            ),
        }))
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
