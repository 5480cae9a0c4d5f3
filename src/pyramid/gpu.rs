//! The complex steerable pyramid on the GPU: build (frame → cropped, oriented complex bands)
//! and collapse (bands → frame), for one frame size, with every buffer and pipeline made once.
//!
//! Build: one forward FFT of the frame; per band group (bands of a level with one crop size,
//! or a slice of them, see [`split_groups`]) one batched inverse FFT at the crop size gives
//! the band images: its row transforms load `spectrum · filter` through this stage's load
//! hook ([`GpuPyramid::band_load_hook`]) and skip the crop rows where every filter is zero
//! ([`BandSupport`]). Collapse: the residual `spectrum · lo²` (`+ hi²` with `keep_highpass`)
//! starts the accumulator; per group one batched forward FFT of the processed bands adds
//! `2 · filter · band` of all its bands into it through this stage's reducing store hook
//! ([`GpuPyramid::accumulate_hook`]); one inverse FFT; the real part is the frame. The
//! magnifier composes its own transforms from these hooks and buffers
//! ([`crate::magnify::plan`]); [`GpuPyramid::encode_build`] is the plain build (reference
//! frames, trackers).

use bytemuck::{Pod, Zeroable};

use super::filters::FilterBank;
use super::pad::PadPlan;
use crate::error::Result;
use crate::fft::{
    BoundFft, Direction, FftEngine, Hook, HookCode, HookTraffic, Images, LoadSpec, Skip, StoreSpec,
    Strided, TransformIo, TransformSpec,
};
use crate::gpu::{Access, Batch, BindingDecl, Bindings, Gpu, GpuBuffer, KernelSource, Traffic};
use crate::shaders;

/// Invocations per workgroup of the element-wise pyramid kernels.
pub const WG_X: u32 = 64;

/// Host twin of WGSL `BandParams` (`shaders/pyramid/band_index.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct BandParams {
    /// Frame rows.
    pub full_h: u32,
    /// Frame columns.
    pub full_w: u32,
    /// Crop rows.
    pub hb: u32,
    /// Crop columns.
    pub wb: u32,
    /// Orientations in the group.
    pub k: u32,
    /// Dispatch grid x extent (workgroups).
    pub grid_x: u32,
    /// `1 / hb` in f32 (division-free crop row of a band row).
    pub inv_hb: f32,
    /// Signed full-grid row frequency of the crop's centre ([`crate::pyramid::Crop::offset`]:
    /// 0 for crops symmetric about DC).
    pub off_r: i32,
    /// Signed full-grid column frequency of the crop's centre.
    pub off_c: i32,
    /// Padding.
    pub pad1: u32,
}

/// Host twin of WGSL `FrameParams` (`shaders/pyramid/frame.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct FrameParams {
    /// Elements the dispatch covers (padded grid; frame pixels for the store).
    pub n: u32,
    /// Dispatch grid x extent (workgroups).
    pub grid_x: u32,
    /// Padded grid columns.
    pub full_w: u32,
    /// Frame rows.
    pub inner_h: u32,
    /// Frame columns.
    pub inner_w: u32,
    /// Rows above the frame.
    pub top: u32,
    /// Columns left of the frame.
    pub left: u32,
    /// 0 none, 1 zero, 2 reflect, 3 replicate.
    pub pad_mode: u32,
}

impl FrameParams {
    fn new(n: usize, grid_x: u32, plan: &PadPlan) -> FrameParams {
        let [full_w, inner_h, inner_w, top, left, pad_mode] = plan.gpu_fields();
        FrameParams {
            n: n as u32,
            grid_x,
            full_w,
            inner_h,
            inner_w,
            top,
            left,
            pad_mode,
        }
    }
}

/// Where the build's band load and the collapse's accumulate get each band filter's gain.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum FilterSource {
    /// Read from a buffer of the bank's gains (4 bytes per element; CPU adapters).
    #[default]
    Stored,
    /// Evaluated in the kernel from the level's constants (`shaders/pyramid/band_gain.wgsl`:
    /// per element a log2, up to a sine and a cosine, a square root, three divisions and K - 1
    /// multiplications; no filter read; GPUs).
    Computed,
}

impl FilterSource {
    /// Device bytes a hook reads per gain (and the filter buffers hold per coefficient).
    pub fn bytes_per_gain(self) -> u64 {
        match self {
            FilterSource::Stored => 4,
            FilterSource::Computed => 0,
        }
    }
}

/// Orientations a group's [`GainParams`] holds (the most [`crate::pyramid::PyramidSpec`]
/// allows).
pub const GAIN_MAX_BANDS: usize = 16;

/// Host twin of WGSL `GainParams` (`shaders/pyramid/band_gain.wgsl`): one band group's filter
/// constants for [`FilterSource::Computed`].
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GainParams {
    /// 0: octave-type radial masks; 1: smooth cos⁶ windows.
    pub windowed: u32,
    /// `K - 1`, the angular factor's power.
    pub power: u32,
    /// Signed row frequency forced to zero (smooth banks, even height: `-H/2`), else `i32::MIN`.
    pub edge_y: i32,
    /// Signed column frequency forced to zero (as `edge_y`, for the width).
    pub edge_x: i32,
    /// `H / 2` (the normalised frequency's scale).
    pub half_h: f32,
    /// `W / 2`.
    pub half_w: f32,
    /// `sqrt(c_K)`.
    pub sqrt_c: f32,
    /// log2 of the outer boundary `b_l`.
    pub log2_outer: f32,
    /// log2 of the inner boundary `b_{l+1}`.
    pub log2_inner: f32,
    /// Transition width `t`, octaves.
    pub t: f32,
    /// `π / (2t)`.
    pub half_pi_over_t: f32,
    /// Smooth banks: `ht`.
    pub ht: f32,
    /// Smooth banks: `π/2 + nπ/7`.
    pub rho_scale: f32,
    /// Smooth banks: the window's centre.
    pub shift: f32,
    /// `sqrt(c₆)`.
    pub sqrt_c6: f32,
    /// Padding.
    pub pad0: u32,
    /// `(cos θ, sin θ, conjugate, 0)` of the group's bands in storage order (`conjugate` 1:
    /// the band is held as its conjugate, its gain read at the periodic mirror frequency).
    pub orient: [[f32; 4]; GAIN_MAX_BANDS],
}

impl GainParams {
    /// The constants of band group `shape` of `bank`.
    pub fn for_group(bank: &FilterBank, shape: &LevelShape) -> GainParams {
        assert!(
            shape.count() <= GAIN_MAX_BANDS,
            "at most 16 bands per group"
        );
        let rc = bank.radial_constants(shape.level);
        let edge = |n: usize| {
            if rc.smooth && n.is_multiple_of(2) {
                -((n / 2) as i32)
            } else {
                i32::MIN
            }
        };
        let mut orient = [[0.0f32; 4]; GAIN_MAX_BANDS];
        for (o, &b) in orient.iter_mut().zip(&shape.bands) {
            let band = &bank.bands[b];
            let th = band.orientation_angle;
            let conj = if band.conjugate { 1.0 } else { 0.0 };
            *o = [th.cos() as f32, th.sin() as f32, conj, 0.0];
        }
        GainParams {
            windowed: rc.smooth as u32,
            power: (bank.orientations - 1) as u32,
            edge_y: edge(bank.height),
            edge_x: edge(bank.width),
            half_h: (bank.height as f64 / 2.0) as f32,
            half_w: (bank.width as f64 / 2.0) as f32,
            sqrt_c: super::filters::angular_constant(bank.orientations).sqrt() as f32,
            log2_outer: rc.log2_outer as f32,
            log2_inner: rc.log2_inner as f32,
            t: rc.t as f32,
            half_pi_over_t: (std::f64::consts::PI / (2.0 * rc.t)) as f32,
            ht: rc.ht as f32,
            rho_scale: rc.rho_scale as f32,
            shift: rc.shift as f32,
            sqrt_c6: rc.sqrt_c6 as f32,
            pad0: 0,
            orient,
        }
    }
}

/// The functions a band hook reads gains through (`filt_at(e)`, `filt2_at(e)` for elements
/// e and e + 1) and the binding behind them.
fn filter_access(src: FilterSource, pair: bool) -> (String, BindingDecl) {
    match src {
        FilterSource::Stored if pair => (
            "fn filt2_at(e: u32) -> vec2<f32> {\n    return pyr_filt2[e >> 1u];\n}\n".into(),
            BindingDecl::new("pyr_filt2", "array<vec2<f32>>", Access::Read),
        ),
        FilterSource::Stored => (
            "fn filt_at(e: u32) -> f32 {\n    return pyr_filt[e];\n}\n".into(),
            BindingDecl::new("pyr_filt", "array<f32>", Access::Read),
        ),
        FilterSource::Computed => {
            let mut f = String::from(shaders::BAND_GAIN);
            f.push_str(if pair {
                "fn filt2_at(e: u32) -> vec2<f32> {\n    return vec2<f32>(gain_at(pyr_bp, e), gain_at(pyr_bp, e + 1u));\n}\n"
            } else {
                "fn filt_at(e: u32) -> f32 {\n    return gain_at(pyr_bp, e);\n}\n"
            });
            (
                f,
                BindingDecl::new("pyr_gain", "GainParams", Access::Uniform),
            )
        }
    }
}

/// A group of bands stored and transformed together on the GPU: bands of one level on the
/// same crop, size and centre offset (a level on symmetric crops is usually one group, on
/// one-sided crops up to four; a group too large for one storage binding is split into slices
/// of its bands).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct LevelShape {
    /// Level index, 0 = finest.
    pub level: usize,
    /// Band image rows (the crop height).
    pub height: usize,
    /// Band image columns (the crop width).
    pub width: usize,
    /// Signed full-grid frequency (rows, columns) of the shared crop's centre
    /// ([`crate::pyramid::Crop::offset`]; `[0, 0]` for crops symmetric about DC).
    pub offset: [i32; 2],
    /// Indices into [`FilterBank::bands`] of the group's bands, in storage order.
    pub bands: Vec<usize>,
}

impl LevelShape {
    /// Number of band images in the group.
    pub fn count(&self) -> usize {
        self.bands.len()
    }

    /// Complex coefficients of the group (`count · height · width`).
    pub fn coefficients(&self) -> usize {
        self.count() * self.height * self.width
    }
}

/// Which crop rows and columns of a band group's filters hold any non-zero gain.
///
/// The build's row transforms run only over live rows (a dead spectrum row is zero, and so is
/// its transform: they write a buffer whose dead rows stay zero), and the collapse skips what
/// its accumulate multiplies by zero gains. Skipping is exact. Pyramid filters are one-sided
/// wedges, so at 1000×500 half-octave K = 8 19 % of the rows and of the columns are dead
/// (weighted by coefficients; 18-20 % on every large level).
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

    /// The support of a group of `bank`.
    pub fn of_group(bank: &FilterBank, shape: &LevelShape) -> BandSupport {
        BandSupport::from_filters(
            &group_filters(bank, shape),
            shape.count(),
            shape.height,
            shape.width,
        )
    }

    /// Fraction of rows and of columns that are live.
    pub fn live_fractions(&self) -> (f64, f64) {
        let f = |v: &[bool]| v.iter().filter(|&&x| x).count() as f64 / v.len().max(1) as f64;
        (f(&self.rows), f(&self.cols))
    }
}

/// Reorder a centred crop (row-major, DC at (h/2, w/2)) to FFT order (DC at (0, 0)).
pub fn ifftshift_crop(centred: &[f64], h: usize, w: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; h * w];
    for i in 0..h {
        let ci = (i + h / 2) % h;
        for j in 0..w {
            let cj = (j + w / 2) % w;
            out[i * w + j] = centred[ci * w + cj] as f32;
        }
    }
    out
}

/// The filters of a group in FFT order, band after band.
pub fn group_filters(bank: &FilterBank, shape: &LevelShape) -> Vec<f32> {
    let (hb, wb) = (shape.height, shape.width);
    let mut filt = Vec::with_capacity(shape.coefficients());
    for &b in &shape.bands {
        filt.extend(ifftshift_crop(&bank.bands[b].filter, hb, wb));
    }
    filt
}

/// Group the bank's bands by level and crop (size and centre offset: bands on one-sided
/// crops share a group only on the same box); each group is batched in one dispatch.
pub fn level_shapes(bank: &FilterBank) -> Vec<LevelShape> {
    let mut groups: Vec<LevelShape> = Vec::new();
    for level in 0..bank.levels {
        let start = groups.len();
        for (i, b) in bank
            .bands
            .iter()
            .enumerate()
            .filter(|(_, b)| b.level == level)
        {
            let (h, w) = (b.crop.height, b.crop.width);
            let (r, c) = b.crop.offset(bank.height, bank.width);
            let offset = [r, c];
            match groups[start..]
                .iter_mut()
                .find(|g| g.height == h && g.width == w && g.offset == offset)
            {
                Some(g) => g.bands.push(i),
                None => groups.push(LevelShape {
                    level,
                    height: h,
                    width: w,
                    offset,
                    bands: vec![i],
                }),
            }
        }
    }
    groups
}

/// Split groups whose bands hold more than `max_bands_area(height, width)` bands into slices
/// of about equal size (the collapse of slices of one level sums like that of the whole).
pub fn split_groups(
    groups: Vec<LevelShape>,
    max_bands: impl Fn(&LevelShape) -> usize,
) -> Vec<LevelShape> {
    let mut out = Vec::new();
    for g in groups {
        let per = max_bands(&g).max(1);
        if g.count() <= per {
            out.push(g);
            continue;
        }
        let slices = g.count().div_ceil(per);
        let size = g.count().div_ceil(slices);
        for chunk in g.bands.chunks(size) {
            out.push(LevelShape {
                bands: chunk.to_vec(),
                ..g.clone()
            });
        }
    }
    out
}

/// The last transform of a collapse: rows or columns (where the accumulate store runs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Last {
    /// Rows (columns first; the GPU dataflow).
    Rows,
    /// Columns (rows first; the CPU dataflow).
    Columns,
}

/// The band rows of a group as a layout: one layout group per band (so a reducing store over
/// rows sums the bands).
pub fn rows_layout(shape: &LevelShape) -> Strided {
    Strided::image_rows(shape.height, shape.width, shape.count())
}

/// The band columns of a group.
pub fn columns_layout(shape: &LevelShape) -> Strided {
    Strided::columns(shape.height, shape.width, shape.count(), 0)
}

/// Whether the load and accumulate hooks have two-element forms for a grid of `full_width`
/// columns (their vec4 views of the spectrum need it even).
pub fn pair_hooks(full_width: usize) -> bool {
    full_width.is_multiple_of(2)
}

/// The build's row transforms: inverse, loading `spectrum · filter`, skipping dead rows,
/// into a buffer only they write.
pub fn build_rows_spec(
    shape: &LevelShape,
    support: &BandSupport,
    full_width: usize,
) -> TransformSpec {
    TransformSpec {
        layout: rows_layout(shape),
        dir: Direction::Inverse,
        round_trip: false,
        load: LoadSpec::Hook {
            pair: pair_hooks(full_width),
        },
        store: StoreSpec::Data,
        skip: Skip::InputZero(support.rows.clone()),
        in_place: false,
    }
}

/// The build's column transforms: inverse, from the row buffer into `store`'s target.
pub fn build_columns_spec(shape: &LevelShape, store: StoreSpec) -> TransformSpec {
    TransformSpec {
        layout: columns_layout(shape),
        dir: Direction::Inverse,
        round_trip: false,
        load: LoadSpec::Data,
        store,
        skip: Skip::None,
        in_place: false,
    }
}

/// The reducing-store half of a collapse (forward, the transform that runs last): skipping
/// what the filters zero.
pub fn collapse_last_spec(
    shape: &LevelShape,
    support: &BandSupport,
    last: Last,
    full_width: usize,
) -> TransformSpec {
    let (layout, skip) = match last {
        Last::Columns => (columns_layout(shape), support.cols.clone()),
        Last::Rows => (rows_layout(shape), support.rows.clone()),
    };
    TransformSpec {
        layout,
        dir: Direction::Forward,
        round_trip: false,
        load: LoadSpec::Data,
        store: StoreSpec::Reduce {
            pair: last == Last::Columns && pair_hooks(full_width),
        },
        skip: Skip::OutputUnused(skip),
        in_place: false,
    }
}

/// Bytes per call of the band load hook: spectrum (8) and filter (4, where stored).
pub fn band_load_traffic(src: FilterSource) -> HookTraffic {
    HookTraffic {
        per_element: Traffic {
            read: 8 + src.bytes_per_gain(),
            written: 0,
        },
        ..Default::default()
    }
}

/// Bytes of the accumulate hook: filter per term (4, where stored), accumulator read and
/// written per sum (8 each).
pub fn accumulate_traffic(src: FilterSource) -> HookTraffic {
    HookTraffic {
        per_term: Traffic {
            read: src.bytes_per_gain(),
            written: 0,
        },
        per_sum: Traffic {
            read: 8,
            written: 8,
        },
        ..Default::default()
    }
}

/// The band load hook's code (one- or two-element form) with gains from `src`.
pub fn band_load_code(pair: bool, src: FilterSource) -> HookCode {
    let mut functions = String::from(shaders::BAND_INDEX);
    let (access, filt_binding) = filter_access(src, pair);
    functions.push_str(&access);
    let mut bindings = if pair {
        functions.push_str(
            "
// Elements e and e + 1 (e even) of the band storage: crop columns ia and ib = ia + 1 of band
// row qa. Where both filters are zero the spectrum is not read; the spectrum is read as one
// vec4 where the two columns are neighbours in it, else (the pair that straddles the wrap from
// positive to negative frequencies) as two vec2.
fn hook_load2(e: u32, qa: u32, ia: u32, qb: u32, ib: u32) -> vec4<f32> {
    let row_off = band_row(pyr_bp, divmod_small(qa, pyr_bp.hb, pyr_bp.inv_hb).y) * pyr_bp.full_w;
    let f = filt2_at(e);
    var v = vec4<f32>(0.0, 0.0, 0.0, 0.0);
    if (any(f != vec2<f32>(0.0, 0.0))) {
        let ca = row_off + band_col(pyr_bp, ia);
        let cb = row_off + band_col(pyr_bp, ib);
        var s: vec4<f32>;
        if (cb == ca + 1u) {
            s = pyr_spectrum4[ca >> 1u];
        } else {
            s = vec4<f32>(pyr_spectrum[ca], pyr_spectrum[cb]);
        }
        v = s * vec4<f32>(f.x, f.x, f.y, f.y);
    }
    return v;
}
",
        );
        vec![
            BindingDecl::new("pyr_bp", "BandParams", Access::Uniform),
            BindingDecl::new("pyr_spectrum4", "array<vec4<f32>>", Access::Read),
            BindingDecl::new("pyr_spectrum", "array<vec2<f32>>", Access::Read),
        ]
    } else {
        functions.push_str(
            "
// Element e of the band storage, crop column i of band row q (q % hb is the crop row). Where
// the filter is zero (half the crop: bands are one-sided) the spectrum is not read.
fn hook_load(e: u32, q: u32, i: u32) -> vec2<f32> {
    let row_off = band_row(pyr_bp, divmod_small(q, pyr_bp.hb, pyr_bp.inv_hb).y) * pyr_bp.full_w;
    let f = filt_at(e);
    var v = vec2<f32>(0.0, 0.0);
    if (f != 0.0) {
        v = pyr_spectrum[row_off + band_col(pyr_bp, i)] * f;
    }
    return v;
}
",
        );
        vec![
            BindingDecl::new("pyr_bp", "BandParams", Access::Uniform),
            BindingDecl::new("pyr_spectrum", "array<vec2<f32>>", Access::Read),
        ]
    };
    bindings.insert(0, filt_binding);
    HookCode {
        label: hook_label("band-load", src),
        functions,
        bindings,
    }
}

/// The accumulate hook's code: `2 · filter · band` of every band of the group summed into the
/// spectrum at the crop element's place; the last transform runs over `last`.
pub fn accumulate_code(last: Last, pair: bool, src: FilterSource) -> HookCode {
    let mut functions = String::from(shaders::BAND_INDEX);
    let (access, filt_binding) = filter_access(src, pair);
    functions.push_str(&access);
    let pos = match last {
        // q: crop column, i: crop row.
        Last::Columns => "band_row(pyr_bp, i) * pyr_bp.full_w + band_col(pyr_bp, q)",
        // q: crop row, i: crop column.
        Last::Rows => "band_row(pyr_bp, q) * pyr_bp.full_w + band_col(pyr_bp, i)",
    };
    let mut bindings = if pair {
        assert_eq!(
            last,
            Last::Columns,
            "paired accumulate runs over column pairs"
        );
        functions.push_str(
            "
fn hook_term2(g: u32, e: u32, qa: u32, ia: u32, qb: u32, ib: u32, v: vec4<f32>) -> vec4<f32> {
    return (2.0 * filt2_at(e).xxyy) * v;
}

// Add v to the complex at spectrum element f (one half of a vec4).
fn acc_half(f: u32, v: vec2<f32>) {
    if (any(v != vec2<f32>(0.0, 0.0))) {
        let a = pyr_acc4[f >> 1u];
        pyr_acc4[f >> 1u] = select(vec4<f32>(a.xy, a.zw + v), vec4<f32>(a.xy + v, a.zw), (f & 1u) == 0u);
    }
}

// Crop row ia of crop columns qa and qb = qa + 1. Outside every band's support the sums are
// exactly zero and the accumulator is left alone.
fn hook_store_sum2(qa: u32, ia: u32, qb: u32, ib: u32, s: vec4<f32>) {
    if (any(s != vec4<f32>(0.0, 0.0, 0.0, 0.0))) {
        let row = band_row(pyr_bp, ia) * pyr_bp.full_w;
        let ca = row + band_col(pyr_bp, qa);
        let cb = row + band_col(pyr_bp, qb);
        if (cb == ca + 1u) {
            pyr_acc4[ca >> 1u] = pyr_acc4[ca >> 1u] + s;
        } else {
            acc_half(ca, s.xy);
            acc_half(cb, s.zw);
        }
    }
}
",
        );
        vec![
            BindingDecl::new("pyr_bp", "BandParams", Access::Uniform),
            BindingDecl::new("pyr_acc4", "array<vec4<f32>>", Access::ReadWrite),
        ]
    } else {
        functions.push_str(&format!(
            "
fn hook_term(g: u32, e: u32, q: u32, i: u32, v: vec2<f32>) -> vec2<f32> {{
    return (2.0 * filt_at(e)) * v;
}}

// Outside every band's support the sum is exactly zero and the accumulator is left alone.
fn hook_store_sum(q: u32, i: u32, s: vec2<f32>) {{
    if (any(s != vec2<f32>(0.0, 0.0))) {{
        let f = {pos};
        pyr_acc[f] = pyr_acc[f] + s;
    }}
}}
"
        ));
        vec![
            BindingDecl::new("pyr_bp", "BandParams", Access::Uniform),
            BindingDecl::new("pyr_acc", "array<vec2<f32>>", Access::ReadWrite),
        ]
    };
    bindings.insert(0, filt_binding);
    HookCode {
        label: hook_label(&format!("accumulate-{last:?}").to_lowercase(), src),
        functions,
        bindings,
    }
}

fn hook_label(name: &str, src: FilterSource) -> String {
    match src {
        FilterSource::Stored => name.into(),
        FilterSource::Computed => format!("{name}-computed"),
    }
}

/// One band group's buffers on the GPU.
struct Group {
    shape: LevelShape,
    filt: GpuBuffer,
    gain: GpuBuffer,
    params: GpuBuffer,
    support: BandSupport,
    /// Band coefficients of the last plain build.
    coef: GpuBuffer,
    /// The build's row transforms' output (dead rows stay zero).
    rows: GpuBuffer,
    /// The collapse's working buffer (processed bands).
    work: GpuBuffer,
    build_rows: BoundFft,
    build_columns: BoundFft,
}

/// One element-wise frame kernel and its binding.
struct FrameStep {
    kernel: std::sync::Arc<crate::gpu::Kernel>,
    bind: Bindings,
    groups: [u32; 3],
    traffic: Traffic,
}

/// The pyramid of one frame size on the GPU.
pub struct GpuPyramid {
    height: usize,
    width: usize,
    filters: FilterSource,
    plan: PadPlan,
    groups: Vec<Group>,
    frame_in: GpuBuffer,
    frame_out: GpuBuffer,
    spectrum: GpuBuffer,
    acc: GpuBuffer,
    load: FrameStep,
    residual: FrameStep,
    clear: FrameStep,
    store: FrameStep,
    forward: BoundFft,
    inverse: BoundFft,
    _keep: Vec<GpuBuffer>,
}

impl std::fmt::Debug for GpuPyramid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuPyramid")
            .field("height", &self.height)
            .field("width", &self.width)
            .field("groups", &self.groups.len())
            .finish()
    }
}

/// Bytes the frame-level steps move for a `grid` of padded elements and `inner` frame pixels:
/// load, residual (or clear), store.
pub fn frame_traffic(grid: usize, inner: usize, with_residual: bool) -> [Traffic; 3] {
    let (g, i) = (grid as u64, inner as u64);
    [
        Traffic {
            read: 4 * i,
            written: 8 * g,
        },
        if with_residual {
            Traffic {
                read: 12 * g,
                written: 8 * g,
            }
        } else {
            Traffic {
                read: 0,
                written: 8 * g,
            }
        },
        Traffic {
            read: 8 * i,
            written: 4 * i,
        },
    ]
}

/// The kernel of a frame-level step: `load`, `residual`, `clear` or `store`.
pub fn frame_kernel_source(step: &str) -> KernelSource {
    let (bindings, stmt): (Vec<BindingDecl>, &str) = match step {
        "load" => (
            vec![
                BindingDecl::new("pyr_frame", "array<f32>", Access::Read),
                BindingDecl::new("pyr_spectrum", "array<vec2<f32>>", Access::ReadWrite),
                BindingDecl::new("pyr_fp", "FrameParams", Access::Uniform),
            ],
            "let s = frame_source(pyr_fp, i);\n    var v = 0.0;\n    if (s >= 0) {\n        v = pyr_frame[u32(s)];\n    }\n    pyr_spectrum[i] = vec2<f32>(v, 0.0);",
        ),
        "residual" => (
            vec![
                BindingDecl::new("pyr_spectrum", "array<vec2<f32>>", Access::Read),
                BindingDecl::new("pyr_resid", "array<f32>", Access::Read),
                BindingDecl::new("pyr_acc", "array<vec2<f32>>", Access::ReadWrite),
                BindingDecl::new("pyr_fp", "FrameParams", Access::Uniform),
            ],
            "pyr_acc[i] = pyr_spectrum[i] * pyr_resid[i];",
        ),
        "clear" => (
            vec![
                BindingDecl::new("pyr_acc", "array<vec2<f32>>", Access::ReadWrite),
                BindingDecl::new("pyr_fp", "FrameParams", Access::Uniform),
            ],
            "pyr_acc[i] = vec2<f32>(0.0, 0.0);",
        ),
        _ => (
            vec![
                BindingDecl::new("pyr_acc", "array<vec2<f32>>", Access::Read),
                BindingDecl::new("pyr_frame_out", "array<f32>", Access::ReadWrite),
                BindingDecl::new("pyr_fp", "FrameParams", Access::Uniform),
            ],
            "pyr_frame_out[i] = pyr_acc[frame_position(pyr_fp, i)].x;",
        ),
    };
    let body = format!(
        "{}\n{}\n@compute @workgroup_size({WG_X})\nfn main(@builtin(global_invocation_id) gid: vec3<u32>) {{\n    let i = gid.x + gid.y * (pyr_fp.grid_x * {WG_X}u);\n    if (i >= pyr_fp.n) {{\n        return;\n    }}\n    {stmt}\n}}\n",
        shaders::COMPLEX,
        shaders::FRAME
    );
    KernelSource {
        label: format!("frame {step}"),
        body,
        bindings,
    }
}

fn frame_kernel(gpu: &Gpu, step: &str) -> Result<std::sync::Arc<crate::gpu::Kernel>> {
    gpu.kernel_from(&frame_kernel_source(step))
}

/// The standalone accumulate kernel ([`GpuPyramid::accumulate_step`]).
pub fn accumulate_kernel_source() -> KernelSource {
    KernelSource {
        label: "band accumulate".into(),
        body: format!(
            "{}\n{}\n{}",
            shaders::COMPLEX,
            shaders::BAND_INDEX,
            shaders::BAND_ACCUMULATE
        ),
        bindings: vec![
            BindingDecl::new("pyr_acc", "array<vec2<f32>>", Access::ReadWrite),
            BindingDecl::new("pyr_filt", "array<f32>", Access::Read),
            BindingDecl::new("pyr_bands", "array<vec2<f32>>", Access::Read),
            BindingDecl::new("pyr_bp", "BandParams", Access::Uniform),
        ],
    }
}

impl GpuPyramid {
    /// Upload the bank's filters and make every buffer, kernel and binding for this frame size,
    /// one group per level and crop size. `plan` places the frame in the bank's (padded) grid:
    /// `frame_in` and `frame_out` are frame-sized, the spectra grid-sized (`None` = no
    /// padding).
    pub fn new(
        gpu: &Gpu,
        fft: &FftEngine,
        bank: &FilterBank,
        keep_highpass: bool,
        plan: Option<&PadPlan>,
    ) -> Result<GpuPyramid> {
        Self::with_groups(
            gpu,
            fft,
            bank,
            keep_highpass,
            plan,
            level_shapes(bank),
            FilterSource::Stored,
        )
    }

    /// [`GpuPyramid::new`] with the caller's band groups (slices of [`level_shapes`]), the
    /// band hooks taking their gains from `filters`.
    pub fn with_groups(
        gpu: &Gpu,
        fft: &FftEngine,
        bank: &FilterBank,
        keep_highpass: bool,
        plan: Option<&PadPlan>,
        shapes: Vec<LevelShape>,
        filters: FilterSource,
    ) -> Result<GpuPyramid> {
        let (h, w) = (bank.height, bank.width);
        let plan = plan
            .copied()
            .unwrap_or_else(|| PadPlan::none(h, w, bank.octaves));
        if (plan.padded_height, plan.padded_width) != (h, w) {
            return Err(crate::error::Error::param(
                "pad",
                format!(
                    "padding plan for a {}×{} grid given with a {h}×{w} bank",
                    plan.padded_height, plan.padded_width
                ),
            ));
        }
        let n = h * w;
        let inner = plan.height * plan.width;
        let frame_in = gpu.buffer("frame in", (inner * 4) as u64)?;
        let frame_out = gpu.buffer("frame out", (inner * 4) as u64)?;
        let spectrum = gpu.buffer("spectrum", (n * 8) as u64)?;
        let acc = gpu.buffer("collapse accumulator", (n * 8) as u64)?;
        // Residual gain in FFT order: lo² (+ hi²).
        let lo = bank.lowpass_full();
        let mut resid_c = vec![0.0f64; n];
        for i in 0..n {
            resid_c[i] = lo[i] * lo[i];
            if keep_highpass {
                resid_c[i] += bank.highpass[i] * bank.highpass[i];
            }
        }
        let resid = gpu.buffer_from("residual gain", &ifftshift_crop(&resid_c, h, w))?;
        let (frame_groups, gx) = gpu.grid((n as u64).div_ceil(WG_X as u64))?;
        let fp = gpu.buffer_from("frame params", &[FrameParams::new(n, gx, &plan)])?;
        let (store_groups, gx_s) = gpu.grid((inner as u64).div_ceil(WG_X as u64))?;
        let fps = gpu.buffer_from("store params", &[FrameParams::new(inner, gx_s, &plan)])?;
        let [t_load, t_resid, t_store] = frame_traffic(n, inner, true);
        let t_clear = frame_traffic(n, inner, false)[1];
        let step = |name: &str,
                    named: &[(&str, &GpuBuffer)],
                    groups: [u32; 3],
                    traffic: Traffic|
         -> Result<FrameStep> {
            let kernel = frame_kernel(gpu, name)?;
            let refs: Vec<(&str, crate::gpu::Slice<'_>)> =
                named.iter().map(|(n, b)| (*n, (*b).into())).collect();
            let bind = gpu.bind_named(&kernel, &refs)?;
            Ok(FrameStep {
                kernel,
                bind,
                groups,
                traffic,
            })
        };
        let load = step(
            "load",
            &[
                ("pyr_frame", &frame_in),
                ("pyr_spectrum", &spectrum),
                ("pyr_fp", &fp),
            ],
            frame_groups,
            t_load,
        )?;
        let residual = step(
            "residual",
            &[
                ("pyr_spectrum", &spectrum),
                ("pyr_resid", &resid),
                ("pyr_acc", &acc),
                ("pyr_fp", &fp),
            ],
            frame_groups,
            t_resid,
        )?;
        let clear = step(
            "clear",
            &[("pyr_acc", &acc), ("pyr_fp", &fp)],
            frame_groups,
            t_clear,
        )?;
        let store = step(
            "store",
            &[
                ("pyr_acc", &acc),
                ("pyr_frame_out", &frame_out),
                ("pyr_fp", &fps),
            ],
            store_groups,
            t_store,
        )?;
        let forward = fft.bind_2d(gpu, &spectrum, Images::one(h, w), Direction::Forward)?;
        let inverse = fft.bind_2d(gpu, &acc, Images::one(h, w), Direction::Inverse)?;

        let mut groups = Vec::new();
        for shape in shapes {
            let (hb, wb, k) = (shape.height, shape.width, shape.count());
            let area = hb * wb;
            let filt = group_filters(bank, &shape);
            let support = BandSupport::from_filters(&filt, k, hb, wb);
            // Computed gains need no filter buffer (a 4-byte stand-in keeps the binding).
            let filt = match filters {
                FilterSource::Stored => gpu.buffer_from("band filters", &filt)?,
                FilterSource::Computed => gpu.buffer_from("band filters (computed)", &[0.0f32])?,
            };
            let gain = gpu.buffer_from(
                "band gain constants",
                &[GainParams::for_group(bank, &shape)],
            )?;
            let coef = gpu.buffer("band coefficients", (k * area * 8) as u64)?;
            let rows = gpu.buffer("band rows (dead rows zero)", (k * area * 8) as u64)?;
            let work = gpu.buffer("processed bands", (k * area * 8) as u64)?;
            let (_, gx_a) = gpu.grid((area as u64).div_ceil(WG_X as u64))?;
            let params = gpu.buffer_from(
                "band params",
                &[BandParams {
                    full_h: h as u32,
                    full_w: w as u32,
                    hb: hb as u32,
                    wb: wb as u32,
                    k: k as u32,
                    grid_x: gx_a,
                    inv_hb: 1.0 / hb as f32,
                    off_r: shape.offset[0],
                    off_c: shape.offset[1],
                    ..Default::default()
                }],
            )?;
            let load_hook = band_load_hook_for(&filt, &gain, &params, &spectrum, filters);
            let rows_plan = fft.plan(gpu, build_rows_spec(&shape, &support, w))?;
            let build_rows = fft.bind_plan(
                gpu,
                &rows_plan,
                &TransformIo {
                    output: Some(&rows),
                    load: Some(&load_hook),
                    ..Default::default()
                },
            )?;
            let cols_plan = fft.plan(gpu, build_columns_spec(&shape, StoreSpec::Data))?;
            let build_columns = fft.bind_plan(
                gpu,
                &cols_plan,
                &TransformIo {
                    input: Some(&rows),
                    output: Some(&coef),
                    ..Default::default()
                },
            )?;
            groups.push(Group {
                shape,
                filt,
                gain,
                params,
                support,
                coef,
                rows,
                work,
                build_rows,
                build_columns,
            });
        }
        Ok(GpuPyramid {
            height: plan.height,
            width: plan.width,
            filters,
            plan,
            groups,
            frame_in,
            frame_out,
            spectrum,
            acc,
            load,
            residual,
            clear,
            store,
            forward,
            inverse,
            _keep: vec![resid, fp, fps],
        })
    }

    /// Frame rows (the frame, not the padded grid).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Where the frame sits in the padded grid.
    pub fn pad_plan(&self) -> &PadPlan {
        &self.plan
    }

    /// Frame columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The band groups, finest level first.
    pub fn shapes(&self) -> Vec<LevelShape> {
        self.groups.iter().map(|l| l.shape.clone()).collect()
    }

    /// Where group `g`'s filters are non-zero.
    pub fn support(&self, g: usize) -> &BandSupport {
        &self.groups[g].support
    }

    /// Band coefficients of group `g` after [`GpuPyramid::encode_build`] (K images, complex).
    pub fn coefficients(&self, g: usize) -> &GpuBuffer {
        &self.groups[g].coef
    }

    /// Group `g`'s row buffer: the build's row transforms write it (dead rows stay zero).
    pub fn rows(&self, g: usize) -> &GpuBuffer {
        &self.groups[g].rows
    }

    /// Group `g`'s working buffer for the collapse's transforms.
    pub fn work(&self, g: usize) -> &GpuBuffer {
        &self.groups[g].work
    }

    /// The real input frame buffer (`f32`, row-major H×W of the frame, unpadded).
    pub fn frame_in(&self) -> &GpuBuffer {
        &self.frame_in
    }

    /// The real output frame buffer (`f32`, row-major H×W of the frame, unpadded) written by the
    /// collapse.
    pub fn frame_out(&self) -> &GpuBuffer {
        &self.frame_out
    }

    /// The build's row transforms of group `g` (spectrum → row buffer).
    pub fn build_rows(&self, g: usize) -> &BoundFft {
        &self.groups[g].build_rows
    }

    /// The build's column transforms of group `g` (row buffer → coefficients).
    pub fn build_columns(&self, g: usize) -> &BoundFft {
        &self.groups[g].build_columns
    }

    /// The band load hook of group `g`: `spectrum · filter` at each crop element of the rows
    /// (module docs).
    pub fn band_load_hook(&self, g: usize) -> Hook<'_> {
        let gr = &self.groups[g];
        band_load_hook_for(&gr.filt, &gr.gain, &gr.params, &self.spectrum, self.filters)
    }

    /// Where the band hooks get their gains.
    pub fn filter_source(&self) -> FilterSource {
        self.filters
    }

    /// The accumulate hook of group `g` for a collapse whose last transform runs over `last`.
    pub fn accumulate_hook(&self, g: usize, last: Last) -> Hook<'_> {
        let gr = &self.groups[g];
        let pair = last == Last::Columns && pair_hooks(self.plan.padded_width);
        Hook {
            single: accumulate_code(last, false, self.filters),
            pair: pair.then(|| accumulate_code(last, true, self.filters)),
            buffers: vec![
                ("pyr_filt".into(), (&gr.filt).into()),
                ("pyr_filt2".into(), (&gr.filt).into()),
                ("pyr_gain".into(), (&gr.gain).into()),
                ("pyr_bp".into(), (&gr.params).into()),
                ("pyr_acc".into(), (&self.acc).into()),
                ("pyr_acc4".into(), (&self.acc).into()),
            ],
            traffic: accumulate_traffic(self.filters),
        }
    }

    /// The accumulate as its own dispatch over group `g`'s processed bands in
    /// [`GpuPyramid::work`] (for transforms that cannot take the hook).
    pub fn accumulate_step(
        &self,
        gpu: &Gpu,
        g: usize,
    ) -> Result<(
        std::sync::Arc<crate::gpu::Kernel>,
        Bindings,
        [u32; 3],
        Traffic,
    )> {
        let gr = &self.groups[g];
        if self.filters == FilterSource::Computed {
            return Err(crate::error::Error::gpu(
                "the accumulate kernel reads stored filters: build the pyramid with FilterSource::Stored",
            ));
        }
        let kernel = gpu.kernel_from(&accumulate_kernel_source())?;
        let bind = gpu.bind_named(
            &kernel,
            &[
                ("pyr_acc", (&self.acc).into()),
                ("pyr_filt", (&gr.filt).into()),
                ("pyr_bands", (&gr.work).into()),
                ("pyr_bp", (&gr.params).into()),
            ],
        )?;
        let area = gr.shape.height * gr.shape.width;
        let (groups, _) = gpu.grid((area as u64).div_ceil(WG_X as u64))?;
        let k = gr.shape.count() as u64;
        let traffic = Traffic {
            read: area as u64 * (12 * k + 8),
            written: area as u64 * 8,
        };
        Ok((kernel, bind, groups, traffic))
    }

    /// Device memory held by this pyramid, bytes (filters, band buffers, full-frame buffers).
    pub fn device_bytes(&self) -> u64 {
        let lv: u64 = self
            .groups
            .iter()
            .map(|l| l.coef.size() + l.rows.size() + l.work.size() + l.filt.size())
            .sum();
        lv + self.frame_in.size()
            + self.frame_out.size()
            + self.spectrum.size()
            + self.acc.size()
            + (self.plan.padded_height * self.plan.padded_width * 4) as u64
    }

    /// Record the frame's load and forward FFT (stage "pyramid: frame FFT").
    pub fn encode_frame_fft<'a>(&'a self, batch: &mut Batch<'a>) {
        batch.stage("pyramid: frame FFT");
        let s = &self.load;
        batch.dispatch_traffic(&s.kernel, &s.bind, s.groups, s.traffic);
        self.forward.encode(batch);
    }

    /// Record the plain build: frame_in → spectrum → every group's coefficients.
    pub fn encode_build<'a>(&'a self, batch: &mut Batch<'a>) {
        self.encode_frame_fft(batch);
        batch.stage("pyramid: bands");
        for g in &self.groups {
            g.build_rows.encode(batch);
            g.build_columns.encode(batch);
        }
    }

    /// Record the start of a collapse: the residual into the accumulator (or zeros).
    pub fn encode_collapse_start<'a>(&'a self, batch: &mut Batch<'a>, with_residual: bool) {
        batch.stage("collapse: bands");
        let s = if with_residual {
            &self.residual
        } else {
            &self.clear
        };
        batch.dispatch_traffic(&s.kernel, &s.bind, s.groups, s.traffic);
    }

    /// Record the end of a collapse: inverse FFT of the accumulator and the frame's store.
    pub fn encode_collapse_finish<'a>(&'a self, batch: &mut Batch<'a>) {
        batch.stage("collapse: frame FFT");
        self.inverse.encode(batch);
        let s = &self.store;
        batch.dispatch_traffic(&s.kernel, &s.bind, s.groups, s.traffic);
    }

    /// Bytes and dispatches of the frame FFTs (forward, inverse), as bound.
    pub fn frame_fft_traffic(&self) -> (Traffic, usize, Traffic, usize) {
        (
            self.forward.traffic(),
            self.forward.dispatches(),
            self.inverse.traffic(),
            self.inverse.dispatches(),
        )
    }
}

fn band_load_hook_for<'a>(
    filt: &'a GpuBuffer,
    gain: &'a GpuBuffer,
    params: &'a GpuBuffer,
    spectrum: &'a GpuBuffer,
    src: FilterSource,
) -> Hook<'a> {
    Hook {
        single: band_load_code(false, src),
        pair: Some(band_load_code(true, src)),
        buffers: vec![
            ("pyr_filt".into(), filt.into()),
            ("pyr_filt2".into(), filt.into()),
            ("pyr_gain".into(), gain.into()),
            ("pyr_bp".into(), params.into()),
            ("pyr_spectrum".into(), spectrum.into()),
            ("pyr_spectrum4".into(), spectrum.into()),
        ],
        traffic: band_load_traffic(src),
    }
}
