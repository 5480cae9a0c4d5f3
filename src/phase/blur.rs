//! The amplitude-weighted Gaussian blur of the filtered phase (`--sigma`), per band image:
//! `φ ← blur(φ·a) / blur(a)` with `a = |c| + 1e-12`, separable with circular borders
//! (`shaders/phase/blur.wgsl`).

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use crate::error::Result;
use crate::gpu::{
    Access, Batch, BindingDecl, Bindings, Gpu, GpuBuffer, Kernel, KernelSource, Traffic,
};
use crate::pyramid::gpu::LevelShape;
use crate::shaders;

/// Host twin of WGSL `BlurParams` (`shaders/phase/blur.wgsl`).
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

/// Largest phase-blur σ, pixels of a band (its weights fit a 16 KiB uniform).
pub const MAX_SIGMA: f64 = 1000.0;

/// Outputs per invocation of the blur kernel (they share their inputs).
pub const BLUR_OUT: usize = 8;

const WG_X: u32 = 64;

/// Radius and normalised one-sided weights of a Gaussian of `sigma` pixels.
pub fn gaussian_weights(sigma: f64) -> (usize, Vec<f32>) {
    let radius = (3.0 * sigma).ceil() as usize;
    let g = |d: usize| (-(d as f64 * d as f64) / (2.0 * sigma * sigma)).exp();
    let total: f64 = (1..=radius).map(|d| 2.0 * g(d)).sum::<f64>() + 1.0;
    (
        radius,
        (0..=radius).map(|d| (g(d) / total) as f32).collect(),
    )
}

/// Bytes one blur pass moves over `n` coefficients: each output reads `2R + OUT` inputs shared
/// by `OUT` outputs.
pub fn blur_traffic(n: usize, radius: usize, horizontal: bool) -> Traffic {
    let reads = (n * (2 * radius + BLUR_OUT)).div_ceil(BLUR_OUT) as u64;
    if horizontal {
        Traffic {
            read: reads * 12,
            written: n as u64 * 8,
        }
    } else {
        Traffic {
            read: reads * 8,
            written: n as u64 * 4,
        }
    }
}

/// The kernel of one blur pass: `radius` taps each side, `wq` vec4 of weights.
pub fn kernel_source(radius: usize, wq: usize, horizontal: bool) -> KernelSource {
    let (bindings, io) = if horizontal {
        (
            vec![
                BindingDecl::new("bl_coef", "array<vec2<f32>>", Access::Read),
                BindingDecl::new("bl_phase_in", "array<f32>", Access::Read),
                BindingDecl::new("bl_tmp", "array<vec2<f32>>", Access::ReadWrite),
            ],
            "fn blur_input(base: u32, line: u32, p: i32) -> vec2<f32> {\n    let idx = base + line * bl_params.wb + u32(p);\n    let a = length(bl_coef[idx]) + 1e-12;\n    return vec2<f32>(bl_phase_in[idx] * a, a);\n}\n\
             fn blur_output(base: u32, line: u32, q: u32, v: vec2<f32>) {\n    bl_tmp[base + line * bl_params.wb + q] = v;\n}\n",
        )
    } else {
        (
            vec![
                BindingDecl::new("bl_tmp_in", "array<vec2<f32>>", Access::Read),
                BindingDecl::new("bl_phase", "array<f32>", Access::ReadWrite),
            ],
            "fn blur_input(base: u32, line: u32, p: i32) -> vec2<f32> {\n    return bl_tmp_in[base + u32(p) * bl_params.wb + line];\n}\n\
             fn blur_output(base: u32, line: u32, q: u32, v: vec2<f32>) {\n    bl_phase[base + q * bl_params.wb + line] = v.x / v.y;\n}\n",
        )
    };
    let mut bindings = bindings;
    bindings.push(BindingDecl::new(
        "bl_weights",
        format!("array<vec4<f32>, {wq}>"),
        Access::Uniform,
    ));
    bindings.push(BindingDecl::new("bl_params", "BlurParams", Access::Uniform));
    let body = format!(
        "const RADIUS: u32 = {radius}u;\nconst OUT: u32 = {BLUR_OUT}u;\nconst WG_X: u32 = {WG_X}u;\nconst HORIZONTAL: bool = {horizontal};\n{}\n{io}\n{}",
        shaders::COMPLEX,
        shaders::BLUR
    );
    KernelSource {
        label: format!("phase blur {}", if horizontal { "rows" } else { "columns" }),
        body,
        bindings,
    }
}

fn kernel(gpu: &Gpu, radius: usize, wq: usize, horizontal: bool) -> Result<Arc<Kernel>> {
    gpu.kernel_from(&kernel_source(radius, wq, horizontal))
}

struct Pass {
    bind: Bindings,
    groups: [u32; 3],
    traffic: Traffic,
}

/// The blur of every band group of a magnifier.
pub struct Blur {
    kernels: (Arc<Kernel>, Arc<Kernel>),
    passes: Vec<Option<(Pass, Pass)>>,
    _keep: Vec<GpuBuffer>,
}

impl Blur {
    /// The blur of σ pixels over the groups: `coef[g]` and `phase[g]` are each group's
    /// coefficients and filtered phase (blurred in place); `None` skips a group.
    pub fn new(
        gpu: &Gpu,
        sigma: f64,
        shapes: &[LevelShape],
        buffers: &[Option<(&GpuBuffer, &GpuBuffer)>],
    ) -> Result<Blur> {
        let (radius, w) = gaussian_weights(sigma);
        // Four weights to a vec4 (a uniform array's stride is 16 bytes), zeros up to
        // RADIUS + BLUR_OUT - 1 (the blocked kernel reads that far).
        let wq = (radius + BLUR_OUT).div_ceil(4);
        let mut packed = vec![[0.0f32; 4]; wq];
        for (k, &v) in w.iter().enumerate() {
            packed[k / 4][k % 4] = v;
        }
        let weights = gpu.buffer_from("blur weights", &packed)?;
        let kh = kernel(gpu, radius, wq, true)?;
        let kv = kernel(gpu, radius, wq, false)?;
        let mut keep = vec![weights.clone()];
        let mut passes = Vec::new();
        for (shape, b) in shapes.iter().zip(buffers) {
            let Some((coef, phase)) = b else {
                passes.push(None);
                continue;
            };
            let (hb, wb, kk) = (shape.height, shape.width, shape.count());
            let n = shape.coefficients();
            let tmp = gpu.buffer("blur scratch", (n * 8) as u64)?;
            let mut make = |horizontal: bool| -> Result<Pass> {
                let (len, lines) = if horizontal { (wb, hb) } else { (hb, wb) };
                let inv = (kk * lines * len.div_ceil(BLUR_OUT)) as u64;
                let (groups, gx) = gpu.grid(inv.div_ceil(WG_X as u64))?;
                let bp = gpu.buffer_from(
                    "blur params",
                    &[BlurParams {
                        hb: hb as u32,
                        wb: wb as u32,
                        k: kk as u32,
                        grid_x: gx,
                    }],
                )?;
                let bind = if horizontal {
                    gpu.bind_named(
                        &kh,
                        &[
                            ("bl_coef", (*coef).into()),
                            ("bl_phase_in", (*phase).into()),
                            ("bl_tmp", (&tmp).into()),
                            ("bl_weights", (&weights).into()),
                            ("bl_params", (&bp).into()),
                        ],
                    )?
                } else {
                    gpu.bind_named(
                        &kv,
                        &[
                            ("bl_tmp_in", (&tmp).into()),
                            ("bl_phase", (*phase).into()),
                            ("bl_weights", (&weights).into()),
                            ("bl_params", (&bp).into()),
                        ],
                    )?
                };
                keep.push(bp);
                Ok(Pass {
                    bind,
                    groups,
                    traffic: blur_traffic(n, radius, horizontal),
                })
            };
            let p = (make(true)?, make(false)?);
            keep.push(tmp);
            passes.push(Some(p));
        }
        Ok(Blur {
            kernels: (kh, kv),
            passes,
            _keep: keep,
        })
    }

    /// Record both passes of group `g`.
    pub fn encode<'a>(&'a self, batch: &mut Batch<'a>, g: usize) {
        if let Some((h, v)) = &self.passes[g] {
            batch.dispatch_traffic(&self.kernels.0, &h.bind, h.groups, h.traffic);
            batch.dispatch_traffic(&self.kernels.1, &v.bind, v.groups, v.traffic);
        }
    }
}
