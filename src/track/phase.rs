//! Phase-based displacement from the complex steerable pyramid (on the GPU).
//!
//! For every band coefficient of the reference frame inside the ROI, the local spatial
//! frequency `g` is the phase gradient of the reference band (radians per frame pixel) and the
//! weight is its amplitude². A shift `d` changes the phase by `Δφ ≈ −g·d`, so the displacement is
//! the weighted least-squares solution over all coefficients of all bands and orientations,
//! which combines the orientations into (dx, dy) directly. Levels are visited coarse to fine,
//! each refining the estimate with the residual phase wrapped to (−π, π], so motions of many
//! pixels are followed without phase wrapping errors; frames start from a linear prediction of
//! the previous two estimates. Sub-pixel: this measures the true (unmagnified) motion δ' when a
//! recording has no other sensor.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use super::{Displacement, Roi, Tracker};
use crate::error::{Error, Result};
use crate::fft::FftEngine;
use crate::frame::Frame;
use crate::gpu::{Access, Batch, BindingDecl, Bindings, Gpu, GpuBuffer, Kernel, KernelSource};
use crate::pyramid::filters::FilterBank;
use crate::pyramid::gpu::{GpuPyramid, LevelShape};
use crate::pyramid::{Pyramid, PyramidSpec};
use crate::shaders::{self, Const};

/// Host twin of WGSL `TrackParams` (`shaders/phase_track.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct TrackParams {
    /// Band rows.
    pub hb: u32,
    /// Band columns.
    pub wb: u32,
    /// First ROI row in band pixels.
    pub r0: u32,
    /// One past the last ROI row.
    pub r1: u32,
    /// First ROI column.
    pub c0: u32,
    /// One past the last ROI column.
    pub c1: u32,
    /// Band pixels per frame pixel along x.
    pub sx: f32,
    /// Band pixels per frame pixel along y.
    pub sy: f32,
    /// Current estimate dx, frame px.
    pub dx: f32,
    /// Current estimate dy, frame px.
    pub dy: f32,
    /// Padding.
    pub pad0: u32,
    /// Padding.
    pub pad1: u32,
}

const WG: u32 = 128;

struct Group {
    shape: LevelShape,
    params: GpuBuffer,
    sums: GpuBuffer,
    bind: Bindings,
    tp: TrackParams,
    _refc: GpuBuffer,
}

/// Options of the phase-based tracker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseOptions {
    /// Region of interest (px); `None` is the whole frame.
    pub roi: Option<Roi>,
    /// Pyramid used for the measurement (default: octave, 4 orientations — as accurate as the
    /// half-octave bank on the tests here at about a quarter of the cost).
    pub pyramid: PyramidSpec,
}

impl Default for PhaseOptions {
    fn default() -> Self {
        PhaseOptions {
            roi: None,
            pyramid: PyramidSpec::new(Pyramid::Octave),
        }
    }
}

/// The phase tracker's kernel: the five normal-equation sums per band image of a group inside
/// the ROI (`shaders/phase_track.wgsl`).
pub fn kernel_source() -> KernelSource {
    KernelSource {
        label: "phase track".into(),
        body: shaders::compose(
            &[Const::U32("WG", WG)],
            &[shaders::COMPLEX, shaders::PHASE_TRACK],
        ),
        bindings: vec![
            BindingDecl::new("coef", "array<vec2<f32>>", Access::Read),
            BindingDecl::new("refc", "array<vec2<f32>>", Access::Read),
            BindingDecl::new("sums", "array<f32>", Access::ReadWrite),
            BindingDecl::new("tp", "TrackParams", Access::Uniform),
        ],
    }
}

/// The GPU pyramid and kernel a phase-based tracker measures with; one meter can serve many
/// trackers of the same frame size (each keeps only its reference bands).
pub struct PhaseMeter {
    pyr: GpuPyramid,
    bank: FilterBank,
    kernel: Arc<Kernel>,
}

impl PhaseMeter {
    /// A meter for `height × width` frames with the given pyramid.
    pub fn new(
        gpu: &Gpu,
        fft: &FftEngine,
        height: usize,
        width: usize,
        pyramid: &PyramidSpec,
    ) -> Result<PhaseMeter> {
        let bank = FilterBank::new(height, width, pyramid)?;
        let all: Vec<usize> = (0..bank.levels).collect();
        Self::with_levels(gpu, fft, bank, &all)
    }

    /// A meter that builds only the bands of `levels` (the others are never computed), with
    /// the bank `bank` (as [`PhaseMeter::bank`] of a full meter gives it).
    pub fn with_levels(
        gpu: &Gpu,
        fft: &FftEngine,
        bank: FilterBank,
        levels: &[usize],
    ) -> Result<PhaseMeter> {
        let shapes: Vec<LevelShape> = crate::pyramid::gpu::level_shapes(&bank)
            .into_iter()
            .filter(|s| levels.contains(&s.level))
            .collect();
        if shapes.is_empty() {
            return Err(Error::param(
                "level",
                format!("{levels:?}: no such level in the bank"),
            ));
        }
        let pyr = GpuPyramid::with_groups(
            gpu,
            fft,
            &bank,
            false,
            None,
            shapes,
            crate::pyramid::gpu::FilterSource::Stored,
        )?;
        let kernel = gpu.kernel_from(&kernel_source())?;
        Ok(PhaseMeter { pyr, bank, kernel })
    }

    /// The filters the pyramid applies.
    pub fn bank(&self) -> &FilterBank {
        &self.bank
    }

    /// The pyramid the meter builds.
    pub fn pyramid(&self) -> &GpuPyramid {
        &self.pyr
    }

    /// Upload `frame` and build its pyramid.
    pub fn build(&self, gpu: &Gpu, frame: &Frame) {
        gpu.write(self.pyr.frame_in(), 0, &frame.luma());
        let mut b = Batch::new();
        self.pyr.encode_build(&mut b);
        gpu.submit(&b);
    }
}

/// The phase-based tracker (see the module docs).
pub struct PhaseTracker<'g> {
    gpu: &'g Gpu,
    meter: Arc<PhaseMeter>,
    groups: Vec<Group>,
    width: usize,
    height: usize,
    history: Vec<Displacement>,
}

impl<'g> PhaseTracker<'g> {
    /// Build the pyramid of `reference` and keep its bands inside the ROI.
    pub fn new(
        gpu: &'g Gpu,
        fft: &FftEngine,
        reference: &Frame,
        opts: PhaseOptions,
    ) -> Result<PhaseTracker<'g>> {
        let meter = Arc::new(PhaseMeter::new(
            gpu,
            fft,
            reference.height,
            reference.width,
            &opts.pyramid,
        )?);
        Self::with_meter(gpu, meter, reference, opts.roi)
    }

    /// A tracker that measures with a shared `meter` (its frame size must match).
    pub fn with_meter(
        gpu: &'g Gpu,
        meter: Arc<PhaseMeter>,
        reference: &Frame,
        roi: Option<Roi>,
    ) -> Result<PhaseTracker<'g>> {
        let (w, h) = (reference.width, reference.height);
        if (meter.pyr.height(), meter.pyr.width()) != (h, w) {
            return Err(Error::param(
                "frame",
                format!(
                    "{w}×{h} differs from the phase meter's {}×{}",
                    meter.pyr.width(),
                    meter.pyr.height()
                ),
            ));
        }
        let roi = roi.unwrap_or(Roi::full(w, h));
        roi.validate(w, h)?;
        meter.build(gpu, reference);
        let pyr = &meter.pyr;
        let kernel = &meter.kernel;
        let mut groups = Vec::new();
        for (g, shape) in pyr.shapes().into_iter().enumerate() {
            let (hb, wb) = (shape.height, shape.width);
            let sx = wb as f64 / w as f64;
            let sy = hb as f64 / h as f64;
            let r0 = (roi.y as f64 * sy).floor() as usize;
            let r1 = (((roi.y + roi.h) as f64 * sy).ceil() as usize).clamp(r0 + 1, hb);
            let c0 = (roi.x as f64 * sx).floor() as usize;
            let c1 = (((roi.x + roi.w) as f64 * sx).ceil() as usize).clamp(c0 + 1, wb);
            let coef = pyr.coefficients(g);
            let refc = gpu.buffer("phase tracker reference", coef.size())?;
            let mut cb = Batch::new();
            cb.copy(coef, 0, &refc, 0, coef.size());
            gpu.submit(&cb);
            let tp = TrackParams {
                hb: hb as u32,
                wb: wb as u32,
                r0: r0 as u32,
                r1: r1 as u32,
                c0: c0 as u32,
                c1: c1 as u32,
                sx: sx as f32,
                sy: sy as f32,
                ..Default::default()
            };
            let params = gpu.buffer_from("phase track params", &[tp])?;
            let sums = gpu.buffer("phase track sums", (shape.count() * 5 * 4) as u64)?;
            let bind = gpu.bind_named(
                kernel,
                &[
                    ("coef", coef.into()),
                    ("refc", (&refc).into()),
                    ("sums", (&sums).into()),
                    ("tp", (&params).into()),
                ],
            )?;
            groups.push(Group {
                shape,
                params,
                sums,
                bind,
                tp,
                _refc: refc,
            });
        }
        Ok(PhaseTracker {
            gpu,
            meter,
            groups,
            width: w,
            height: h,
            history: Vec::new(),
        })
    }

    /// The band groups the tracker measures with.
    pub fn group_shapes(&self) -> Vec<LevelShape> {
        self.groups.iter().map(|g| g.shape.clone()).collect()
    }

    /// Build `frame`'s pyramid and return, per band group, the five normal-equation sums at
    /// estimate `d` (frame px) — `(Σ w gx², Σ w gx gy, Σ w gy², Σ w gx r, Σ w gy r)` over the
    /// ROI — with the group's current and reference coefficients (the kernel's inputs).
    #[allow(clippy::type_complexity)]
    pub fn normal_equations(
        &self,
        frame: &Frame,
        d: (f64, f64),
    ) -> Result<Vec<([f64; 5], Vec<[f32; 2]>, Vec<[f32; 2]>)>> {
        self.meter.build(self.gpu, frame);
        self.groups
            .iter()
            .enumerate()
            .map(|(k, g)| {
                let n = g.shape.coefficients();
                let cur = self.gpu.read(self.meter.pyr.coefficients(k), 0, n)?;
                let re = self.gpu.read(&g._refc, 0, n)?;
                Ok((self.sums_at(g, d)?, cur, re))
            })
            .collect()
    }

    /// The ROI of group `g` in band pixels: rows `r0..r1`, columns `c0..c1`, and band pixels
    /// per frame pixel (sx, sy).
    pub fn group_roi(&self, g: usize) -> ([usize; 4], (f64, f64)) {
        let tp = &self.groups[g].tp;
        (
            [
                tp.r0 as usize,
                tp.r1 as usize,
                tp.c0 as usize,
                tp.c1 as usize,
            ],
            (tp.sx as f64, tp.sy as f64),
        )
    }

    /// The five normal-equation sums of group `g` at estimate `d` (frame px).
    fn sums_at(&self, g: &Group, d: (f64, f64)) -> Result<[f64; 5]> {
        let mut tp = g.tp;
        tp.dx = d.0 as f32;
        tp.dy = d.1 as f32;
        self.gpu.write(&g.params, 0, &[tp]);
        let mut b = Batch::new();
        b.dispatch(&self.meter.kernel, &g.bind, [g.shape.count() as u32, 1, 1]);
        self.gpu.submit(&b);
        let s: Vec<f32> = self.gpu.read(&g.sums, 0, g.shape.count() * 5)?;
        let mut m = [0.0f64; 5];
        for c in s.chunks_exact(5) {
            for q in 0..5 {
                m[q] += c[q] as f64;
            }
        }
        Ok(m)
    }
}

/// The normal equations' ridge, as a fraction of their trace: it keeps a direction without
/// phase structure (a 1-D pattern) at its prior.
const RIDGE: f64 = 1e-6;

/// The normal matrix `[m0 m1; m1 m2]` with the ridge on its diagonal, as `(a, b, c)`.
pub(crate) fn ridged(m0: f64, m1: f64, m2: f64) -> (f64, f64, f64) {
    let ridge = RIDGE * (m0 + m2);
    (m0 + ridge, m1, m2 + ridge)
}

/// Solve `[m0 m1; m1 m2] dd = −[m3; m4]` and add `dd` to `d`; `None` when ill-conditioned.
pub(crate) fn solve(m: [f64; 5], d: (f64, f64)) -> Option<(f64, f64)> {
    let (a, b, c) = ridged(m[0], m[1], m[2]);
    let det = a * c - b * b;
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let ddx = -(c * m[3] - b * m[4]) / det;
    let ddy = -(a * m[4] - b * m[3]) / det;
    Some((d.0 + ddx, d.1 + ddy))
}

impl Tracker for PhaseTracker<'_> {
    fn name(&self) -> &'static str {
        "phase"
    }

    fn track(&mut self, frame: &Frame) -> Result<Displacement> {
        if frame.width != self.width || frame.height != self.height {
            return Err(Error::param(
                "frame",
                format!(
                    "{}×{} differs from the reference's {}×{}",
                    frame.width, frame.height, self.width, self.height
                ),
            ));
        }
        self.meter.build(self.gpu, frame);
        let n = self.history.len();
        let mut d = match n {
            0 => (0.0, 0.0),
            1 => (self.history[0].dx, self.history[0].dy),
            _ => (
                2.0 * self.history[n - 1].dx - self.history[n - 2].dx,
                2.0 * self.history[n - 1].dy - self.history[n - 2].dy,
            ),
        };
        // Coarse to fine, each level refining the estimate; then two joint solves over every
        // band of every level at the current estimate.
        for g in self.groups.iter().rev() {
            if let Some(nd) = solve(self.sums_at(g, d)?, d) {
                d = nd;
            }
        }
        for _ in 0..2 {
            let mut total = [0.0f64; 5];
            for g in &self.groups {
                let m = self.sums_at(g, d)?;
                for q in 0..5 {
                    total[q] += m[q];
                }
            }
            if let Some(nd) = solve(total, d) {
                d = nd;
            }
        }
        let out = Displacement { dx: d.0, dy: d.1 };
        self.history.push(out);
        Ok(out)
    }
}
