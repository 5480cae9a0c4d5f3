//! Lagrangian magnification: measure the displacement field, band-pass it in time, move the
//! content by α times the band-passed field.
//!
//! Eulerian phase-based magnification ([`crate::magnify`]) amplifies the band-passed phase of
//! every sub-band while the sub-band envelopes stay where they are, which caps α per level
//! (Eq. 19). Here the motion itself is estimated and re-rendered, so the magnified motion is
//! `(1 + α)` times the in-band motion for any α, as long as the field is right:
//!
//! 1. **Field.** The phase-based displacement ([`crate::field::PhaseField`], on the GPU, coarse
//!    to fine) at the nodes of a grid over the whole frame ([`FieldSpec::step_px`], 8 px by
//!    default; each node's window ±[`FieldSpec::radius_px`], 16 px by default), expressed in
//!    the **reference frame's pixels**: `u(x)` is where the content at reference position `x`
//!    has moved in frame `t`. The windows are warped ([`crate::field::FieldOptions::warped`]):
//!    the current band is read at each window moved by the estimate itself (Lanczos
//!    interpolation of the band demodulated by its carrier), so under translation the
//!    first-order phase model no longer biases the fixed point, whatever the displacement (on
//!    the textured Table 1 square, 2.9 px of motion at level 1, unwarped windows measured 5 %
//!    short within 40 px of its edges). Each component's confidence is its information from the
//!    phase (the Schur complement of the normal equations, [`crate::field::confidence`]): local
//!    amplitude squared times the squared local spatial frequency, the inverse variance of that
//!    component under one motion ([`LagrangianMagnifier::information`]). Whether the window
//!    holds one motion the reference cannot say: a static texture within the band's reach of a
//!    strong moving edge carries part of the edge's phase and follows part of its motion (on
//!    the textured Table 1 square, 0.25 px RMS 32-40 px outside its edge). The fit's residual
//!    says it, frame by frame: converted to displacement, the window's motion spread
//!    ([`LagrangianMagnifier::spread`]) is about 0.003-0.02 px under one motion and more beside
//!    the boundary (medians 0.05-0.22 px), and the reported confidence is the information
//!    discounted by it ([`LagrangianMagnifier::confidence`], halved at [`SPREAD_SCALE_PX`]).
//!    It reports where the field is wrong; the estimate and the render are as measured.
//! 2. **Fill.** Nodes without structure are filled by information-weighted multi-scale
//!    normalised convolution ([`fill`]): push-pull rather than one Gaussian kernel because flat
//!    interiors can be far wider than any kernel that would not blur the measured field. The
//!    per-pixel field is the bilinear interpolation of the filled nodes (with `--field-step 1`
//!    every pixel is a node).
//! 3. **Temporal.** Every node's `u` goes through the magnification's own temporal filter
//!    (ideal: the whole clip's history is held, `16 · nodes · frames` bytes, checked against
//!    the state budget; Butterworth: streaming, `2 · order` f64 per node and component).
//! 4. **Render** (GPU, `shaders/lagrangian_warp.wgsl`). Frame `t` itself is moved by `α · b`
//!    (`b` the band-passed field): it keeps frame `t`'s own shading, noise and out-of-band
//!    motion (at α = 0 the output is the input exactly), whereas re-rendering the reference
//!    would freeze everything but the modelled motion. Content at reference `x` sits at
//!    `x + u(x)` in frame `t` and is drawn at `y = x + u(x) + α b(x)`; each output pixel inverts
//!    that map by fixed-point iteration (an inverted field, so motions of tens of pixels stay
//!    attached to the object) and samples frame `t` bicubically (Catmull-Rom) at
//!    `y − α b(x)`. Background revealed behind a moving object comes from the frame's own
//!    neighbourhood (the inverse map stretches the background beside the trailing edge; edge
//!    pixels repeat outside the frame): never black.

pub mod fill;

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::fft::FftEngine;
use crate::field::{FieldOptions, PhaseField};
use crate::frame::Frame;
use crate::gpu::{Access, Batch, BindingDecl, Bindings, Gpu, GpuBuffer, Kernel, KernelSource};
pub use crate::params::FieldSpec;
use crate::params::{Magnification, MagnifyParams, Temporal};
use crate::pyramid::{Pyramid, PyramidSpec};
use crate::shaders::{self, Const};
use crate::temporal::{Butterworth, ButterworthState};

pub use fill::Fill;

/// The motion spread (px, [`LagrangianMagnifier::spread`]) at which a node's confidence is
/// halved ([`LagrangianMagnifier::confidence`]): the field's accuracy target. Windows that hold
/// one motion fit to about it on the Table 1 synthetics (medians: static background
/// 0.003-0.011 px, moving 1.7-5.8 px 0.010-0.021 px, where the warped read's interpolation adds
/// to the residual); windows beside a motion boundary spread more (medians 0.05-0.22 px, up to
/// 0.86 px).
pub const SPREAD_SCALE_PX: f64 = 0.02;

/// The motion spread above which a node's window is reported as holding more than one motion
/// ([`SpreadSummary`]): five times [`SPREAD_SCALE_PX`], where the confidence has fallen to a
/// twenty-sixth of the information.
pub const SPREAD_LIMIT_PX: f64 = 5.0 * SPREAD_SCALE_PX;

/// The field's motion spread over a set of nodes ([`LagrangianMagnifier::spread_summary`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SpreadSummary {
    /// Frames the spread is averaged over (a Butterworth shard's: its warm-up and its range).
    pub frames: usize,
    /// Measured nodes counted.
    pub nodes: usize,
    /// Their median motion spread, px.
    pub median_px: f64,
    /// [`SPREAD_LIMIT_PX`], px.
    pub limit_px: f64,
    /// Nodes whose spread exceeds it (windows holding more than one motion: motion
    /// boundaries, occlusions, noise).
    pub over: usize,
}

/// Host twin of WGSL `WarpParams` (`shaders/lagrangian_warp.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct WarpParams {
    /// Frame width, px.
    pub width: u32,
    /// Frame height, px.
    pub height: u32,
    /// Grid columns.
    pub gw: u32,
    /// Grid rows.
    pub gh: u32,
    /// x of node column 0, frame px.
    pub x0: f32,
    /// y of node row 0, frame px.
    pub y0: f32,
    /// 1 / grid step, nodes per px.
    pub inv_step: f32,
    /// Magnification factor.
    pub alpha: f32,
    /// Fixed-point iterations of the inverse map.
    pub iterations: u32,
    /// Image planes (1 grey, 3 RGB).
    pub planes: u32,
    /// Dispatch grid's x extent (workgroups).
    pub grid_x: u32,
    /// Padding.
    pub pad0: u32,
}

const WG: u32 = 64;
/// Fixed-point iterations of the inverse map per output pixel.
pub const ITERATIONS: u32 = 8;

/// The render kernel (`shaders/lagrangian_warp.wgsl`).
pub fn warp_kernel_source() -> KernelSource {
    KernelSource {
        label: "lagrangian warp".into(),
        body: shaders::compose(&[Const::U32("WG", WG)], &[shaders::LAGRANGIAN_WARP]),
        bindings: vec![
            BindingDecl::new("src", "array<f32>", Access::Read),
            BindingDecl::new("field", "array<vec4<f32>>", Access::Read),
            BindingDecl::new("dst", "array<f32>", Access::ReadWrite),
            BindingDecl::new("wp", "WarpParams", Access::Uniform),
        ],
    }
}

/// The field's nodes: `cols × rows`, node `(i, j)` at `(x0 + step·j, y0 + step·i)` frame px,
/// row-major (the order of [`crate::field::grid_points`] over the whole frame).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Grid {
    /// Node columns.
    pub cols: usize,
    /// Node rows.
    pub rows: usize,
    /// x of column 0, frame px.
    pub x0: f64,
    /// y of row 0, frame px.
    pub y0: f64,
    /// Step, frame px.
    pub step: usize,
}

impl Grid {
    /// The grid [`crate::field::grid_points`] lays over a `width × height` frame.
    pub fn new(width: usize, height: usize, step: usize) -> Result<Grid> {
        let pts = crate::field::grid_points(width, height, None, step)?;
        let (x0, y0) = pts[0];
        let cols = pts.iter().take_while(|p| p.1 == y0).count();
        let rows = pts.len() / cols;
        Ok(Grid {
            cols,
            rows,
            x0,
            y0,
            step,
        })
    }

    /// Nodes.
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    /// Whether the grid has no node (never, for a valid frame).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Node positions, frame px, row-major.
    pub fn points(&self) -> Vec<(f64, f64)> {
        let mut v = Vec::with_capacity(self.len());
        for i in 0..self.rows {
            for j in 0..self.cols {
                v.push((
                    self.x0 + (self.step * j) as f64,
                    self.y0 + (self.step * i) as f64,
                ));
            }
        }
        v
    }

    /// The filled field `g` (one value per node) at frame position `(x, y)`, bilinear.
    pub fn sample(&self, g: &[[f64; 2]], x: f64, y: f64) -> [f64; 2] {
        let s = self.step as f64;
        fill::bilinear(
            g,
            self.cols,
            self.rows,
            (x - self.x0) / s,
            (y - self.y0) / s,
        )
    }
}

/// The render on the GPU: pipeline and buffers made once, one output per α.
pub struct Warp {
    kernel: Arc<Kernel>,
    src: GpuBuffer,
    field: GpuBuffer,
    outs: Vec<(GpuBuffer, GpuBuffer, Bindings)>,
    groups: [u32; 3],
    len: usize,
    nodes: usize,
}

impl Warp {
    /// A render of `width × height × planes` frames with the field on `grid`, for each α.
    pub fn new(
        gpu: &Gpu,
        width: usize,
        height: usize,
        planes: usize,
        grid: &Grid,
        alphas: &[f64],
    ) -> Result<Warp> {
        let kernel = gpu.kernel_from(&warp_kernel_source())?;
        let px = width * height;
        let src = gpu.buffer("lagrangian frame", (px * planes * 4) as u64)?;
        let field = gpu.buffer("lagrangian field", (grid.len() * 16) as u64)?;
        let (groups, grid_x) = gpu.grid(px.div_ceil(WG as usize) as u64)?;
        let mut outs = Vec::new();
        for &alpha in alphas {
            let wp = WarpParams {
                width: width as u32,
                height: height as u32,
                gw: grid.cols as u32,
                gh: grid.rows as u32,
                x0: grid.x0 as f32,
                y0: grid.y0 as f32,
                inv_step: 1.0 / grid.step as f32,
                alpha: alpha as f32,
                iterations: ITERATIONS,
                planes: planes as u32,
                grid_x,
                pad0: 0,
            };
            let ub = gpu.buffer_from("lagrangian params", &[wp])?;
            let dst = gpu.buffer("lagrangian out", (px * planes * 4) as u64)?;
            let bind = gpu.bind_named(
                &kernel,
                &[
                    ("src", (&src).into()),
                    ("field", (&field).into()),
                    ("dst", (&dst).into()),
                    ("wp", (&ub).into()),
                ],
            )?;
            outs.push((dst, ub, bind));
        }
        Ok(Warp {
            kernel,
            src,
            field,
            outs,
            groups,
            len: px * planes,
            nodes: grid.len(),
        })
    }

    /// Render: `planes` (channel planes, `planes × height × width`), the filled field per node
    /// `(ux, uy, bx, by)`, frame px. One output per α, planar like the input.
    pub fn run(&self, gpu: &Gpu, planes: &[f32], field: &[[f32; 4]]) -> Result<Vec<Vec<f32>>> {
        if planes.len() != self.len || field.len() != self.nodes {
            return Err(Error::param(
                "frame",
                format!(
                    "the render takes {} samples and {} nodes, got {} and {}",
                    self.len,
                    self.nodes,
                    planes.len(),
                    field.len()
                ),
            ));
        }
        gpu.write(&self.field, 0, field);
        gpu.write(&self.src, 0, planes);
        let mut batch = Batch::new();
        for (_, _, bind) in &self.outs {
            batch.dispatch(&self.kernel, bind, self.groups);
        }
        gpu.submit(&batch);
        self.outs
            .iter()
            .map(|(dst, _, _)| gpu.read(dst, 0, self.len))
            .collect()
    }
}

/// What a Lagrangian magnification needs, computed without a GPU.
#[derive(Clone, Debug, Serialize)]
pub struct LagrangianPlan {
    /// Frame width, px.
    pub width: usize,
    /// Frame height, px.
    pub height: usize,
    /// The field's nodes.
    pub grid: Grid,
    /// Host memory for the ideal filter's field histories (u and band), bytes (0 for
    /// Butterworth).
    pub history_bytes: u64,
    /// Device memory for the render (frame in, field, one output per α), bytes.
    pub render_bytes: u64,
}

impl LagrangianPlan {
    /// Plan a `width × height × planes` clip of `frames` frames.
    pub fn new(
        width: usize,
        height: usize,
        planes: usize,
        params: &MagnifyParams,
        spec: &FieldSpec,
        frames: usize,
    ) -> Result<LagrangianPlan> {
        spec.validate()?;
        let grid = Grid::new(width, height, spec.step_px)?;
        let history_bytes = match params.temporal {
            Temporal::Ideal => 16 * grid.len() as u64 * frames as u64,
            Temporal::Butterworth { .. } => 0,
        };
        if history_bytes > params.state_budget_bytes {
            return Err(Error::param(
                "max-state-mib",
                format!(
                    "the Lagrangian ideal filter holds the field of every frame: {:.0} MiB for {} nodes × {frames} frames, over the {:.0} MiB budget; use --temporal butterworth (it streams) or a coarser --field-step",
                    history_bytes as f64 / 1048576.0,
                    grid.len(),
                    params.state_budget_bytes as f64 / 1048576.0
                ),
            ));
        }
        let plane = (width * height * planes * 4) as u64;
        let render_bytes = plane * (1 + params.alphas.len() as u64) + 16 * grid.len() as u64;
        Ok(LagrangianPlan {
            width,
            height,
            grid,
            history_bytes,
            render_bytes,
        })
    }
}

/// The filled field of one frame, per node (frame px).
#[derive(Clone, Debug)]
pub struct NodeField {
    /// Displacement of the reference's content.
    pub u: Vec<[f64; 2]>,
    /// Its band-passed part.
    pub band: Vec<[f64; 2]>,
}

enum History {
    /// Per frame, per node: u (measured nodes, zero elsewhere); the band once analysed.
    Ideal {
        u: Vec<[f32; 2]>,
        band: Option<Vec<[f32; 2]>>,
        frames: usize,
    },
    Butterworth(ButterworthState),
}

/// Streaming Lagrangian magnifier for one frame size (the counterpart of
/// [`crate::magnify::Magnifier`]): [`Self::analyse`] every frame first when
/// [`Self::needs_analysis`] (ideal filter), then [`Self::push`] frames in order.
pub struct LagrangianMagnifier<'g> {
    gpu: &'g Gpu,
    params: MagnifyParams,
    plan: LagrangianPlan,
    field: PhaseField<'g>,
    fill: Fill,
    conf: Vec<[f64; 2]>,
    width: usize,
    height: usize,
    planes: usize,
    history: History,
    warp: Warp,
    last: Option<NodeField>,
    next_measure: usize,
    /// Per node: the sum of the field's fit residual over the frames measured, rad².
    residual_sum: Vec<f64>,
    measured: usize,
}

impl<'g> LagrangianMagnifier<'g> {
    /// Build the field on `reference` (frame `params.reference`), plan and allocate.
    pub fn new(
        gpu: &'g Gpu,
        fft: &FftEngine,
        reference: &Frame,
        params: &MagnifyParams,
        frames: usize,
    ) -> Result<LagrangianMagnifier<'g>> {
        params.validate()?;
        let spec = match params.magnification {
            Magnification::Lagrangian(s) => s,
            Magnification::Eulerian => FieldSpec::default(),
        };
        let (w, h, planes) = (reference.width, reference.height, reference.channels);
        let plan = LagrangianPlan::new(w, h, planes, params, &spec, frames)?;
        let opts = FieldOptions {
            radius: spec.radius_px,
            level: None,
            pyramid: PyramidSpec::new(Pyramid::Octave),
            warped: true,
        };
        let luma_ref = grey(reference);
        let mut field = PhaseField::new(gpu, fft, &luma_ref, &plan.grid.points(), &opts)?;
        let n = plan.grid.len();
        let (_, info) = field.measure_with_information(&luma_ref)?;
        field.reset_history();
        let mut conf = vec![[0.0; 2]; n];
        for (&p, m) in field.active().iter().zip(&info) {
            conf[p] = crate::field::confidence(*m);
        }
        let fill = Fill::new(plan.grid.cols, plan.grid.rows, &conf);
        let history = match params.temporal {
            Temporal::Ideal => History::Ideal {
                u: Vec::new(),
                band: None,
                frames,
            },
            Temporal::Butterworth { order } => {
                let b = Butterworth::bandpass(order, params.fps, params.band.0, params.band.1)?;
                History::Butterworth(ButterworthState::new(&b, 2 * n))
            }
        };
        let warp = Warp::new(gpu, w, h, planes, &plan.grid, &params.alphas)?;
        Ok(LagrangianMagnifier {
            gpu,
            params: params.clone(),
            plan,
            field,
            fill,
            conf,
            width: w,
            height: h,
            planes,
            history,
            warp,
            last: None,
            next_measure: 0,
            residual_sum: vec![0.0; n],
            measured: 0,
        })
    }

    /// The plan (grid, memory).
    pub fn plan(&self) -> &LagrangianPlan {
        &self.plan
    }

    /// Per node: the reference frame's information (x, y; [`crate::field::confidence`], 0
    /// where masked), the confidence before any frame is measured.
    pub fn information(&self) -> &[[f64; 2]] {
        &self.conf
    }

    /// Per node: confidence (x, y), the reference's information discounted by how well the
    /// node's window fits one motion over the frames measured so far:
    /// `information / (1 + (s / s₀)²)`, `s` the node's motion spread ([`Self::spread`]) and
    /// `s₀` = [`SPREAD_SCALE_PX`]. A window that holds one motion fits it to within the
    /// interpolation and the noise (on the Table 1 synthetics about 0.003-0.02 px) and keeps
    /// most of its information; one that holds two (an object's strong edge and the static
    /// texture beside it, each a part of the weight) shows their difference in its spread
    /// (medians 0.05-0.22 px within three wavelengths outside the textured square) and its
    /// confidence falls accordingly. 0 where masked; before any frame is measured, the
    /// information itself. The fill keeps the reference's information ([`Self::information`]):
    /// weighting it by this confidence made the dragged nodes worse (they are filled from a
    /// neighbourhood that holds the edge), and a Butterworth stream must fix it before its
    /// first frame.
    pub fn confidence(&self) -> Vec<[f64; 2]> {
        self.conf
            .iter()
            .zip(self.spread())
            .map(|(c, s)| {
                let k = if s.is_finite() {
                    1.0 / (1.0 + (s / SPREAD_SCALE_PX).powi(2))
                } else {
                    0.0
                };
                c.map(|v| v * k)
            })
            .collect()
    }

    /// Per node: the motion spread of its window, px: the RMS over the frames measured of the
    /// fit's residual phase converted to displacement at the measurement level's wavelength
    /// `λ`, `λ √χ / 2π` (`χ` = [`Self::residual`]). Under one motion it is the fit's noise and
    /// interpolation error; where a fraction `f` of the window's weight moves by `Δ` against
    /// the rest it is about `√(f (1 − f)) |Δ|` (RMS over the frames) for slopes along `Δ`, less
    /// for bands of other orientations. 0 where masked; infinite where a window read
    /// non-finite values.
    pub fn spread(&self) -> Vec<f64> {
        let l = self.field.wavelength() / (2.0 * std::f64::consts::PI);
        self.residual().into_iter().map(|r| l * r.sqrt()).collect()
    }

    /// The motion spread over the measured nodes inside `roi` (every measured node without
    /// one): where the field is least to be trusted. `None` before any frame is measured or
    /// when no measured node lies there.
    pub fn spread_summary(&self, roi: Option<crate::track::Roi>) -> Option<SpreadSummary> {
        if self.measured == 0 {
            return None;
        }
        let inside = |x: f64, y: f64| match roi {
            None => true,
            Some(r) => {
                x >= r.x as f64
                    && x < (r.x + r.w) as f64
                    && y >= r.y as f64
                    && y < (r.y + r.h) as f64
            }
        };
        let mut s: Vec<f64> = self
            .spread()
            .into_iter()
            .zip(&self.conf)
            .zip(self.plan.grid.points())
            .filter(|((_, c), (x, y))| **c != [0.0; 2] && inside(*x, *y))
            .map(|((s, _), _)| s)
            .collect();
        if s.is_empty() {
            return None;
        }
        s.sort_by(|a, b| a.total_cmp(b));
        let limit_px = SPREAD_LIMIT_PX;
        Some(SpreadSummary {
            frames: self.measured,
            nodes: s.len(),
            median_px: s[s.len() / 2],
            limit_px,
            over: s.iter().filter(|v| **v > limit_px).count(),
        })
    }

    /// Per node: the field's fit residual, the weighted mean squared phase residual at the
    /// solution averaged over the frames measured so far, rad² (0 where masked or before the
    /// first frame; [`crate::field::residual`]).
    pub fn residual(&self) -> Vec<f64> {
        let n = self.measured.max(1) as f64;
        self.residual_sum.iter().map(|r| r / n).collect()
    }

    /// The field's measurement level (0 = finest).
    pub fn level(&self) -> usize {
        self.field.level()
    }

    /// Wavelength of the field's measurement level at its radial peak, frame px.
    pub fn wavelength(&self) -> f64 {
        self.field.wavelength()
    }

    /// Butterworth: start the stream at frame `t` (a shard's warm-up start, or where a resumed
    /// run picks up) instead of frame 0. The field's temporal prior and its fit residual
    /// ([`Self::residual`]) start afresh there.
    pub fn start_at(&mut self, t: usize) {
        self.next_measure = t;
        self.field.reset_history();
        self.residual_sum.iter_mut().for_each(|r| *r = 0.0);
        self.measured = 0;
    }

    /// The ideal filter needs every frame's field before the first output.
    pub fn needs_analysis(&self) -> bool {
        matches!(self.history, History::Ideal { .. })
    }

    fn measure(&mut self, t: usize, frame: &Frame) -> Result<Vec<[f64; 2]>> {
        if t != self.next_measure {
            return Err(Error::param(
                "frames",
                format!(
                    "the displacement field is measured frame by frame in order: expected frame {}, got frame {t}",
                    self.next_measure
                ),
            ));
        }
        let d = self.field.measure(&grey(frame))?;
        self.next_measure += 1;
        let mut u = vec![[0.0; 2]; self.plan.grid.len()];
        for ((&p, d), r) in self.field.active().iter().zip(d).zip(self.field.residual()) {
            u[p] = d;
            self.residual_sum[p] += r;
        }
        self.measured += 1;
        Ok(u)
    }

    /// Ideal filter, first pass: measure frame `t`'s field (frames 0, 1, … in order).
    pub fn analyse(&mut self, t: usize, frame: &Frame) -> Result<()> {
        let u = self.measure(t, frame)?;
        match &mut self.history {
            History::Ideal { u: hist, .. } => {
                hist.extend(u.iter().map(|v| [v[0] as f32, v[1] as f32]));
                Ok(())
            }
            History::Butterworth(_) => Err(Error::param(
                "temporal",
                "the Butterworth filter streams: push frames without analysing",
            )),
        }
    }

    fn band_pass_history(&mut self) -> Result<()> {
        let (fps, band) = (self.params.fps, self.params.band);
        let n = self.plan.grid.len();
        if let History::Ideal { u, band: b, frames } = &mut self.history {
            if b.is_some() {
                return Ok(());
            }
            if u.len() != n * *frames {
                return Err(Error::param(
                    "frames",
                    format!(
                        "the ideal filter needs every frame analysed first: {} of {frames}",
                        u.len() / n
                    ),
                ));
            }
            let mut out = vec![[0.0f32; 2]; u.len()];
            for p in 0..n {
                if self.conf[p] == [0.0; 2] {
                    continue;
                }
                for c in 0..2 {
                    let series: Vec<f64> = (0..*frames).map(|t| u[t * n + p][c] as f64).collect();
                    let f = crate::temporal::ideal_bandpass(&series, fps, band.0, band.1)?;
                    for (t, v) in f.into_iter().enumerate() {
                        out[t * n + p][c] = v as f32;
                    }
                }
            }
            *b = Some(out);
        }
        Ok(())
    }

    /// The filled fields `(u, band)` per node of the last frame pushed.
    pub fn last_field(&self) -> Option<&NodeField> {
        self.last.as_ref()
    }

    /// Magnify frame `t` (same size and channels as the reference): one frame per α.
    pub fn push(&mut self, t: usize, frame: &Frame) -> Result<Vec<Frame>> {
        if frame.width != self.width || frame.height != self.height || frame.channels != self.planes
        {
            return Err(Error::param(
                "frame",
                format!(
                    "frame {t} is {}×{}×{}, the reference is {}×{}×{}",
                    frame.width, frame.height, frame.channels, self.width, self.height, self.planes
                ),
            ));
        }
        let n = self.plan.grid.len();
        let (u, b) = match self.history {
            History::Ideal { .. } => {
                self.band_pass_history()?;
                let History::Ideal { u, band, frames } = &self.history else {
                    unreachable!("ideal history")
                };
                if t >= *frames {
                    return Err(Error::param(
                        "frames",
                        format!("frame {t} is outside the {frames}-frame clip"),
                    ));
                }
                let band = band.as_ref().expect("band-passed");
                let conv = |v: &[[f32; 2]]| -> Vec<[f64; 2]> {
                    v.iter().map(|x| [x[0] as f64, x[1] as f64]).collect()
                };
                (
                    conv(&u[t * n..(t + 1) * n]),
                    conv(&band[t * n..(t + 1) * n]),
                )
            }
            History::Butterworth(_) => {
                let u = self.measure(t, frame)?;
                let History::Butterworth(state) = &mut self.history else {
                    unreachable!("butterworth history")
                };
                let mut x: Vec<f64> = u.iter().flat_map(|v| [v[0], v[1]]).collect();
                state.process(&mut x);
                let b = x.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
                (u, b)
            }
        };
        let uf = self.fill.apply(&u);
        let bf = self.fill.apply(&b);
        let packed: Vec<[f32; 4]> = uf
            .iter()
            .zip(&bf)
            .map(|(u, b)| [u[0] as f32, u[1] as f32, b[0] as f32, b[1] as f32])
            .collect();
        let outs = self.warp.run(self.gpu, &planar(frame), &packed)?;
        self.last = Some(NodeField { u: uf, band: bf });
        Ok(outs
            .into_iter()
            .map(|d| interleaved(self.width, self.height, self.planes, d))
            .collect())
    }
}

/// The frame itself when grey, else its luma (no copy of a grey frame).
fn grey(f: &Frame) -> std::borrow::Cow<'_, Frame> {
    if f.channels == 1 {
        std::borrow::Cow::Borrowed(f)
    } else {
        std::borrow::Cow::Owned(Frame::grey(f.width, f.height, f.luma()))
    }
}

/// Channel planes of an interleaved frame (a grey frame is its own plane).
fn planar(f: &Frame) -> std::borrow::Cow<'_, [f32]> {
    if f.channels == 1 {
        return std::borrow::Cow::Borrowed(&f.data);
    }
    let n = f.width * f.height;
    let mut out = vec![0.0f32; n * f.channels];
    for (i, px) in f.data.chunks_exact(f.channels).enumerate() {
        for (c, v) in px.iter().enumerate() {
            out[c * n + i] = *v;
        }
    }
    out.into()
}

fn interleaved(w: usize, h: usize, planes: usize, data: Vec<f32>) -> Frame {
    let n = w * h;
    if planes == 1 {
        return Frame::grey(w, h, data);
    }
    let mut out = vec![0.0f32; n * planes];
    for i in 0..n {
        for c in 0..planes {
            out[i * planes + c] = data[c * n + i];
        }
    }
    Frame {
        width: w,
        height: h,
        channels: planes,
        data: out,
    }
}

/// The render's CPU twin in f64 (tests): frame planes `src` (`planes × h × w`), filled nodes
/// `u` and `b` on `grid`, factor `alpha`; the same inverse map and Catmull-Rom sampling as the
/// kernel.
#[allow(clippy::too_many_arguments)]
pub fn warp_reference(
    src: &[f64],
    width: usize,
    height: usize,
    planes: usize,
    grid: &Grid,
    u: &[[f64; 2]],
    b: &[[f64; 2]],
    alpha: f64,
) -> Vec<f64> {
    let n = width * height;
    let g = |x: [f64; 2]| -> ([f64; 2], [f64; 2]) {
        (grid.sample(u, x[0], x[1]), grid.sample(b, x[0], x[1]))
    };
    let cubic = |t: f64| -> [f64; 4] {
        let (t2, t3) = (t * t, t * t * t);
        [
            0.5 * (-t3 + 2.0 * t2 - t),
            0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
            0.5 * (-3.0 * t3 + 4.0 * t2 + t),
            0.5 * (t3 - t2),
        ]
    };
    let mut out = vec![0.0; n * planes];
    for idx in 0..n {
        let y = [(idx % width) as f64, (idx / width) as f64];
        let mut x = y;
        let mut best = y;
        let mut best_r = f64::INFINITY;
        let resid = |x: [f64; 2]| {
            let (uu, bb) = g(x);
            let r = [
                y[0] - x[0] - uu[0] - alpha * bb[0],
                y[1] - x[1] - uu[1] - alpha * bb[1],
            ];
            (
                r[0] * r[0] + r[1] * r[1],
                [y[0] - uu[0] - alpha * bb[0], y[1] - uu[1] - alpha * bb[1]],
            )
        };
        for _ in 0..ITERATIONS {
            let (r2, next) = resid(x);
            if r2 < best_r {
                best_r = r2;
                best = x;
            }
            x = next;
        }
        if resid(x).0 < best_r {
            best = x;
        }
        let bb = g(best).1;
        let s = [y[0] - alpha * bb[0], y[1] - alpha * bb[1]];
        let (fx, fy) = (s[0].floor(), s[1].floor());
        let (wx, wy) = (cubic(s[0] - fx), cubic(s[1] - fy));
        for p in 0..planes {
            let mut acc = 0.0;
            for (a, wya) in wy.iter().enumerate() {
                let i = (fy as i64 + a as i64 - 1).clamp(0, height as i64 - 1) as usize;
                for (c, wxc) in wx.iter().enumerate() {
                    let j = (fx as i64 + c as i64 - 1).clamp(0, width as i64 - 1) as usize;
                    acc += wya * wxc * src[p * n + i * width + j];
                }
            }
            out[p * n + idx] = acc;
        }
    }
    out
}
