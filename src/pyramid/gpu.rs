//! The complex steerable pyramid on the GPU: build (frame → cropped, oriented complex bands)
//! and collapse (bands → frame), for one frame size, with every buffer and pipeline made once.
//!
//! Build: one forward FFT of the frame; per band group (the bands of a level with one crop
//! size) the spectrum is cropped and multiplied by all K filters and one batched inverse FFT at
//! the crop size gives the K band images. Collapse: the residual `spectrum · lo²` (`+ hi²` with
//! `keep_highpass`) starts the accumulator; per group one batched forward FFT of the processed
//! bands adds `2 · filter · band` into it; one inverse FFT; the real part is the frame.
//!
//! Where the band transforms run as global passes (CPU adapters) the crop-and-multiply is the
//! inverse FFT's first pass and the accumulation the forward FFT's last pass
//! ([`FftEngine::bind_2d_band_load`], [`FftEngine::bind_2d_band_accumulate`]); the magnifier
//! can also move amplification into the forward FFT's first pass
//! ([`GpuPyramid::bind_amplified_collapse`]). Otherwise they are separate dispatches.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use super::filters::FilterBank;
use super::pad::PadPlan;
use crate::error::Result;
use crate::fft::{Amplified, BandBuffers, BandSupport, BoundFft, Direction, FftEngine, Images};
use crate::gpu::{Access, Batch, Bindings, Gpu, GpuBuffer, Kernel};
use crate::shaders::{self, Const};

/// Invocations per workgroup of the element-wise pyramid kernels.
pub const WG_X: u32 = 64;

/// Host twin of WGSL `BandParams` (`shaders/common/band_index.wgsl`).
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
    /// Orientations in the level.
    pub k: u32,
    /// Dispatch grid x extent (workgroups).
    pub grid_x: u32,
    /// `1 / hb` in f32 (division-free row split in the fused band load).
    pub inv_hb: f32,
    /// Padding.
    pub pad1: u32,
}

/// Host twin of WGSL `FrameParams` (`shaders/frame.wgsl`).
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
    /// 0 none, 1 zero, 2 reflect.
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

/// A group of bands stored and transformed together on the GPU: the bands of one level whose
/// crops have the same size (most levels are one group; oriented crops can differ in shape).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LevelShape {
    /// Level index, 0 = finest.
    pub level: usize,
    /// Band image rows (the crop height).
    pub height: usize,
    /// Band image columns (the crop width).
    pub width: usize,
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

struct Level {
    shape: LevelShape,
    coef: GpuBuffer,
    out: GpuBuffer,
    /// Crop-and-multiply dispatch before the band inverse FFT (`None`: fused into its first
    /// pass).
    extract: Option<(Bindings, [u32; 3])>,
    /// Accumulate dispatch after the band forward FFT (`None`: fused into its last pass).
    accumulate: Option<(Bindings, [u32; 3])>,
    band_inverse: BoundFft,
    band_forward: BoundFft,
    filt: GpuBuffer,
    accumulate_params: GpuBuffer,
    /// Where the group's filters are non-zero (the fused transforms skip the rest).
    support: BandSupport,
    _keep: Vec<GpuBuffer>,
}

/// Compile (or fetch) a kernel made from constants and parts.
pub(crate) fn element_kernel(
    gpu: &Gpu,
    label: &str,
    consts: &[Const],
    body: &str,
    accesses: &[Access],
) -> Result<Arc<Kernel>> {
    let src = shaders::compose(consts, &[shaders::COMPLEX, body]);
    Ok(Arc::new(gpu.kernel(label, &src, accesses)?))
}

/// The pyramid of one frame size on the GPU.
pub struct GpuPyramid {
    height: usize,
    width: usize,
    plan: PadPlan,
    levels: Vec<Level>,
    frame_in: GpuBuffer,
    frame_out: GpuBuffer,
    spectrum: GpuBuffer,
    acc: GpuBuffer,
    k_band_build: Arc<Kernel>,
    k_band_collapse: Arc<Kernel>,
    k_load: Arc<Kernel>,
    k_resid: Arc<Kernel>,
    k_store: Arc<Kernel>,
    k_clear: Arc<Kernel>,
    frame_in_bind: Bindings,
    frame_out_bind: Bindings,
    store_bind: Bindings,
    frame_groups: [u32; 3],
    store_groups: [u32; 3],
    forward: BoundFft,
    inverse: BoundFft,
    _keep: Vec<GpuBuffer>,
}

impl std::fmt::Debug for GpuPyramid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuPyramid")
            .field("height", &self.height)
            .field("width", &self.width)
            .field("levels", &self.levels.len())
            .finish()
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

/// Group the bank's bands by level and crop size (each group is batched in one dispatch).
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
            match groups[start..]
                .iter_mut()
                .find(|g| g.height == h && g.width == w)
            {
                Some(g) => g.bands.push(i),
                None => groups.push(LevelShape {
                    level,
                    height: h,
                    width: w,
                    bands: vec![i],
                }),
            }
        }
    }
    groups
}

impl GpuPyramid {
    /// Upload the bank's filters and make every buffer, kernel and binding for this frame size.
    /// `plan` places the frame in the bank's (padded) grid: `frame_in` and `frame_out` are
    /// frame-sized, the spectra grid-sized (`None` = no padding).
    pub fn new(
        gpu: &Gpu,
        fft: &FftEngine,
        bank: &FilterBank,
        keep_highpass: bool,
        plan: Option<&PadPlan>,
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

        let frame_acc = [
            Access::ReadWrite,
            Access::Read,
            Access::ReadWrite,
            Access::ReadWrite,
            Access::Uniform,
        ];
        let fk = |mode: u32, label: &str| {
            element_kernel(
                gpu,
                label,
                &[Const::U32("MODE", mode), Const::U32("WG_X", WG_X)],
                shaders::FRAME,
                &frame_acc,
            )
        };
        let k_load = fk(0, "frame load")?;
        let k_resid = fk(1, "collapse residual")?;
        let k_store = fk(2, "frame store")?;
        let k_clear = fk(3, "collapse clear")?;
        let (frame_groups, gx) = gpu.grid((n as u64).div_ceil(WG_X as u64))?;
        let fp = gpu.buffer_from("frame params", &[FrameParams::new(n, gx, &plan)])?;
        let (store_groups, gx_s) = gpu.grid((inner as u64).div_ceil(WG_X as u64))?;
        let fps = gpu.buffer_from("store params", &[FrameParams::new(inner, gx_s, &plan)])?;
        let frame_in_bind = gpu.bind(
            &k_load,
            [
                (&spectrum).into(),
                (&resid).into(),
                (&acc).into(),
                (&frame_in).into(),
                (&fp).into(),
            ],
        )?;
        let frame_out_bind = gpu.bind(
            &k_store,
            [
                (&spectrum).into(),
                (&resid).into(),
                (&acc).into(),
                (&frame_out).into(),
                (&fp).into(),
            ],
        )?;
        let store_bind = gpu.bind(
            &k_store,
            [
                (&spectrum).into(),
                (&resid).into(),
                (&acc).into(),
                (&frame_out).into(),
                (&fps).into(),
            ],
        )?;
        let band_acc = [
            Access::ReadWrite,
            Access::Read,
            Access::ReadWrite,
            Access::Uniform,
        ];
        let bk = |mode: u32, label: &str| {
            element_kernel(
                gpu,
                label,
                &[Const::U32("MODE", mode), Const::U32("WG_X", WG_X)],
                &format!("{}\n{}", shaders::BAND_INDEX, shaders::BAND),
                &band_acc,
            )
        };
        let k_band_build = bk(0, "band build")?;
        let k_band_collapse = bk(1, "band collapse")?;
        let forward = fft.bind_2d(gpu, &spectrum, Images::one(h, w), Direction::Forward)?;
        let inverse = fft.bind_2d(gpu, &acc, Images::one(h, w), Direction::Inverse)?;

        let mut levels = Vec::new();
        for shape in level_shapes(bank) {
            let (hb, wb, k) = (shape.height, shape.width, shape.count());
            let area = hb * wb;
            let mut filt = Vec::with_capacity(k * area);
            for &b in &shape.bands {
                filt.extend(ifftshift_crop(&bank.bands[b].filter, hb, wb));
            }
            let support = BandSupport::from_filters(&filt, k, hb, wb);
            let filt = gpu.buffer_from("band filters", &filt)?;
            let coef = gpu.buffer("band coefficients", (k * area * 8) as u64)?;
            let out = gpu.buffer("processed bands", (k * area * 8) as u64)?;
            let (extract_groups, gx_e) = gpu.grid(((k * area) as u64).div_ceil(WG_X as u64))?;
            let (accumulate_groups, gx_a) = gpu.grid((area as u64).div_ceil(WG_X as u64))?;
            let params = |gx: u32| BandParams {
                full_h: h as u32,
                full_w: w as u32,
                hb: hb as u32,
                wb: wb as u32,
                k: k as u32,
                grid_x: gx,
                inv_hb: 1.0 / hb as f32,
                ..Default::default()
            };
            let pe = gpu.buffer_from("band params", &[params(gx_e)])?;
            let pa = gpu.buffer_from("band params", &[params(gx_a)])?;
            let imgs = Images {
                offset: 0,
                height: hb,
                width: wb,
                count: k,
            };
            let fused_in = fft.bind_2d_band_load(
                gpu,
                &coef,
                imgs,
                BandBuffers {
                    full: &spectrum,
                    filters: &filt,
                    params: &pe,
                    full_width: w,
                    support: Some(&support),
                },
            )?;
            let fused_out = fft.bind_2d_band_accumulate(
                gpu,
                &out,
                imgs,
                BandBuffers {
                    full: &acc,
                    filters: &filt,
                    params: &pa,
                    full_width: w,
                    support: Some(&support),
                },
            )?;
            let (band_inverse, extract) = match fused_in {
                Some(f) => (f, None),
                None => {
                    let b = gpu.bind(
                        &k_band_build,
                        [
                            (&spectrum).into(),
                            (&filt).into(),
                            (&coef).into(),
                            (&pe).into(),
                        ],
                    )?;
                    (
                        fft.bind_2d(gpu, &coef, imgs, Direction::Inverse)?,
                        Some((b, extract_groups)),
                    )
                }
            };
            let (band_forward, accumulate) = match fused_out {
                Some(f) => (f, None),
                None => {
                    let b = gpu.bind(
                        &k_band_collapse,
                        [(&acc).into(), (&filt).into(), (&out).into(), (&pa).into()],
                    )?;
                    (
                        fft.bind_2d(gpu, &out, imgs, Direction::Forward)?,
                        Some((b, accumulate_groups)),
                    )
                }
            };
            levels.push(Level {
                shape: shape.clone(),
                coef,
                out,
                extract,
                accumulate,
                band_inverse,
                band_forward,
                filt,
                accumulate_params: pa,
                support,
                _keep: vec![pe],
            });
        }
        Ok(GpuPyramid {
            height: plan.height,
            width: plan.width,
            plan,
            levels,
            frame_in,
            frame_out,
            spectrum,
            acc,
            k_band_build,
            k_band_collapse,
            k_load,
            k_resid,
            k_store,
            k_clear,
            frame_in_bind,
            frame_out_bind,
            store_bind,
            frame_groups,
            store_groups,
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
        self.levels.iter().map(|l| l.shape.clone()).collect()
    }

    /// Band coefficients of level `l` after [`GpuPyramid::encode_build`] (K images, complex).
    pub fn coefficients(&self, l: usize) -> &GpuBuffer {
        &self.levels[l].coef
    }

    /// Processed bands of level `l` that [`GpuPyramid::encode_collapse`] reads.
    pub fn processed(&self, l: usize) -> &GpuBuffer {
        &self.levels[l].out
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

    /// Device memory held by this pyramid, bytes (filters, bands, full-frame buffers).
    pub fn device_bytes(&self) -> u64 {
        let lv: u64 = self
            .levels
            .iter()
            .map(|l| l.coef.size() + l.out.size() + l.shape.coefficients() as u64 * 4)
            .sum();
        lv + self.frame_in.size()
            + self.frame_out.size()
            + self.spectrum.size()
            + self.acc.size()
            + (self.plan.padded_height * self.plan.padded_width * 4) as u64
    }

    /// Record the build: frame_in → spectrum → every level's coefficients.
    pub fn encode_build<'a>(&'a self, batch: &mut Batch<'a>) {
        batch.stage("pyramid: frame FFT");
        batch.dispatch(&self.k_load, &self.frame_in_bind, self.frame_groups);
        self.forward.encode(batch);
        batch.stage("pyramid: bands");
        for l in &self.levels {
            if let Some((b, g)) = &l.extract {
                batch.dispatch(&self.k_band_build, b, *g);
            }
            l.band_inverse.encode(batch);
        }
    }

    /// Record the collapse: processed bands + residual of the current spectrum → frame_out.
    pub fn encode_collapse<'a>(&'a self, batch: &mut Batch<'a>) {
        self.encode_collapse_part(batch, None, true, None);
    }

    /// The collapse's forward transform of band group `l` with the amplification fused into
    /// its first pass (reading `amp` instead of the processed bands), where the group's
    /// collapse runs as fused global passes; `None` otherwise (amplify into
    /// [`GpuPyramid::processed`] and collapse as usual).
    pub fn bind_amplified_collapse(
        &self,
        gpu: &Gpu,
        fft: &FftEngine,
        l: usize,
        amp: Amplified<'_>,
    ) -> Result<Option<BoundFft>> {
        let lv = &self.levels[l];
        if lv.accumulate.is_some() {
            return Ok(None);
        }
        let imgs = Images {
            offset: 0,
            height: lv.shape.height,
            width: lv.shape.width,
            count: lv.shape.count(),
        };
        fft.bind_2d_band_amplify_accumulate(
            gpu,
            &lv.out,
            imgs,
            amp,
            BandBuffers {
                full: &self.acc,
                filters: &lv.filt,
                params: &lv.accumulate_params,
                full_width: self.plan.padded_width,
                support: Some(&lv.support),
            },
        )
    }

    /// Record a partial collapse: only the band groups marked in `active` (all when `None`),
    /// plus the residual when `with_residual`. Collapse is linear in the bands, so partial
    /// collapses of disjoint group sets sum to the whole one.
    ///
    /// `amplified[g]`, where given, replaces group g's forward transform of the processed bands
    /// (a transform from [`GpuPyramid::bind_amplified_collapse`]).
    pub fn encode_collapse_part<'a>(
        &'a self,
        batch: &mut Batch<'a>,
        active: Option<&[bool]>,
        with_residual: bool,
        amplified: Option<&'a [Option<BoundFft>]>,
    ) {
        batch.stage("collapse: bands");
        let k0 = if with_residual {
            &self.k_resid
        } else {
            &self.k_clear
        };
        batch.dispatch(k0, &self.frame_out_bind, self.frame_groups);
        for (g, l) in self.levels.iter().enumerate() {
            if active.is_some_and(|a| !a[g]) {
                continue;
            }
            match amplified.and_then(|a| a[g].as_ref()) {
                Some(f) => f.encode(batch),
                None => l.band_forward.encode(batch),
            }
            if let Some((b, g)) = &l.accumulate {
                batch.dispatch(&self.k_band_collapse, b, *g);
            }
        }
        batch.stage("collapse: frame FFT");
        self.inverse.encode(batch);
        batch.dispatch(&self.k_store, &self.store_bind, self.store_groups);
    }

    /// Record copies of every level's coefficients into its processed-band buffer (no phase
    /// change), so a collapse reconstructs the frame.
    pub fn encode_passthrough<'a>(&'a self, batch: &mut Batch<'a>) {
        for l in &self.levels {
            batch.copy(&l.coef, 0, &l.out, 0, l.coef.size());
        }
    }
}
