//! The displacement field: phase-based displacement at many points of a recording at once.
//!
//! Points lie on a grid over a region of interest (or are given). For every point the
//! displacement `(dx, dy)` (frame px) of each frame against the reference frame comes from the
//! local phase of the oriented bands of the complex steerable pyramid in a small window around
//! the point: the same weighted least squares as the ROI phase tracker ([`crate::track::phase`],
//! `shaders/phase_track.wgsl`), one window per point, all points in one dispatch per band group
//! (`shaders/phase_field.wgsl`) right after the pyramid is built on the GPU and a dispatch per
//! group has computed every band pixel's phase slopes once (`shaders/phase_grad.wgsl`; the
//! windows overlap and share them). Two levels are used,
//! coarse to fine: the level an octave above the measurement level `L` gives a prior (it follows motions
//! of more than a band pixel), then two solves at level `L` refine it. With warped windows
//! ([`FieldOptions::warped`]) the first two solves read the current band with a two-tap
//! Lanczos kernel ([`PREDICTOR_LOBES`]) and the last with eight taps ([`LANCZOS_LOBES`]).
//!
//! * **Structure and masking.** A point's structure is the RMS local amplitude `A = √(Σ w / n)`
//!   of level `L`'s bands over its window in the reference frame (`w = |c|²`, fraction of full
//!   scale). Points with `A < max(0.1 · A_max, 2·10⁻³)` carry no usable phase (flat interiors,
//!   noise) and are masked: listed, never measured.
//! * **Level.** Unless given, `L` is the level with the most phase information over the points,
//!   `Σ w |g|²` per frame pixel (`g` the local spatial frequency): the scale at which the
//!   structure carries its edges and texture; among the levels whose wavelength `4 · 2^L` px
//!   is at most the window's half-width (level 0 when none is), since a band's filters reach
//!   about two to three wavelengths and a coarser level would report a strong edge's motion at points
//!   beside it. Wavelengths come from the bank ([`level_wavelengths`]); levels finer than
//!   [`MIN_WAVELENGTH_PX`] are not considered. The reference's pyramid is built for the levels
//!   the rule may choose and their priors only, and once `L` is chosen every frame's pyramid
//!   computes the two measuring levels' bands only ([`PhaseMeter::with_levels`]): on the
//!   Table 1 clip (1000×500, octave bank, `L` = 2) the finest two levels, most of the
//!   pyramid's work, are never computed.
//! * **Residual.** Each solve also sums `w r²`, so every point's fit leaves its weighted mean
//!   squared phase residual ([`residual`], [`PhaseField::residual`]): the phase noise and
//!   interpolation error under one motion, more where the window holds two (an object's edge
//!   and the background beside it, the residual growing with their difference).
//! * **Frame.** Displacements are in the reference frame's pixels, x right and y down, as every
//!   tracker reports them.

use std::path::Path;
use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use crate::error::{Error, Result};
use crate::fft::FftEngine;
use crate::frame::Frame;
use crate::gpu::{Access, Batch, BindingDecl, Bindings, Gpu, GpuBuffer, Kernel, KernelSource};
use crate::pyramid::{FilterBank, Pyramid, PyramidSpec};
use crate::shaders::{self, Const};
use crate::track::phase::PhaseMeter;
use crate::track::Roi;

/// Host twin of WGSL `FieldParams` (`shaders/field_params.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct FieldParams {
    /// Band rows.
    pub hb: u32,
    /// Band columns.
    pub wb: u32,
    /// Band images in the group.
    pub count: u32,
    /// Points measured.
    pub npts: u32,
    /// Band pixels per frame pixel along x.
    pub sx: f32,
    /// Band pixels per frame pixel along y.
    pub sy: f32,
    /// Window half-width along x, band px.
    pub rx: f32,
    /// Window half-height along y, band px.
    pub ry: f32,
}

const WG: u32 = 64;
const SUMS: usize = 7;
/// Points whose RMS local amplitude is below this (fraction of full scale) are masked.
pub const AMPLITUDE_FLOOR: f64 = 2e-3;
/// ... or below this fraction of the largest point's.
pub const AMPLITUDE_FRACTION: f64 = 0.1;

/// The finest wavelength the level rule considers, frame px (the octave bank's level 0).
pub const MIN_WAVELENGTH_PX: f64 = 4.0;

/// Lobes of the warped read's Lanczos kernel (taps per axis: twice as many). On the full-size
/// flat Table 1 square the field's RMS error was 0.0221 px with 3 lobes, 0.0159 px with 4 and
/// 0.0157 px with 6 (docs/performance.md). Only a frame's last solve reads this way.
pub const LANCZOS_LOBES: u32 = 4;

/// Lobes of the warped read in the solves before the last (coarse prior, first refinement):
/// they only bring the estimate near the solution, which the last solve's residual, read with
/// [`LANCZOS_LOBES`] at the estimate, then fixes to second order in what is left. A fourth of
/// the taps per axis.
pub const PREDICTOR_LOBES: u32 = 1;

/// The field kernel (`shaders/phase_field.wgsl`); `warped` reads the current band at the
/// window moved by the estimate ([`FieldOptions::warped`]) with a Lanczos kernel of `lobes`
/// lobes (ignored when not warped).
pub fn kernel_source(warped: bool, lobes: u32) -> KernelSource {
    let lobes = lobes.max(1);
    KernelSource {
        label: if warped {
            format!("phase field (warped, Lanczos-{lobes})")
        } else {
            "phase field".into()
        },
        body: shaders::compose(
            &[
                Const::U32("WG", WG),
                Const::Bool("WARPED", warped),
                Const::U32("HALF", lobes),
                Const::U32("TAPS", 2 * lobes),
            ],
            &[
                shaders::COMPLEX,
                shaders::FIELD_PARAMS,
                shaders::PHASE_FIELD,
            ],
        ),
        bindings: vec![
            BindingDecl::new("coef", "array<vec2<f32>>", Access::Read),
            BindingDecl::new("refc", "array<vec2<f32>>", Access::Read),
            BindingDecl::new("slopes", "array<vec2<f32>>", Access::Read),
            BindingDecl::new("ref_slopes", "array<vec2<f32>>", Access::Read),
            BindingDecl::new("pts", "array<vec4<f32>>", Access::Read),
            BindingDecl::new("carriers", "array<vec2<f32>>", Access::Read),
            BindingDecl::new("sums", "array<f32>", Access::ReadWrite),
            BindingDecl::new("fp", "FieldParams", Access::Uniform),
        ],
    }
}

/// The phase-slope kernel (`shaders/phase_grad.wgsl`): per pixel of a band group (`src`),
/// the phase differences to its neighbours (`slopes`), which [`kernel_source`] reads for the
/// reference and the current frame instead of recomputing them in every window.
pub fn slopes_kernel_source() -> KernelSource {
    KernelSource {
        label: "phase slopes".into(),
        body: shaders::compose(
            &[Const::U32("WG", WG)],
            &[shaders::COMPLEX, shaders::FIELD_PARAMS, shaders::PHASE_GRAD],
        ),
        bindings: vec![
            BindingDecl::new("src", "array<vec2<f32>>", Access::Read),
            BindingDecl::new("slopes", "array<vec2<f32>>", Access::ReadWrite),
            BindingDecl::new("fp", "FieldParams", Access::Uniform),
        ],
    }
}

/// How the field is sampled and measured.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldOptions {
    /// Window half-width around each point, frame px (default: the grid step, 8).
    pub radius: f64,
    /// Measurement level (0 = finest); `None` chooses it (module docs).
    pub level: Option<usize>,
    /// Pyramid (octave, 4 orientations).
    pub pyramid: PyramidSpec,
    /// Read the current band at each window moved by the estimate (fractional band px, by
    /// Lanczos interpolation of the band demodulated by its carrier, [`band_carrier`]), so the
    /// residual is measured at the estimate and the first-order phase model enters the fixed
    /// point only through the weights `g` (none under translation, where every residual is
    /// zero at the truth; false: read at the window itself, the model spanning the whole
    /// displacement).
    /// Lagrangian magnification sets it: magnified motion is tens of pixels and the field's
    /// bias at a few pixels of motion shows. `modes` keeps it off: its motions are small, and
    /// on noise the moved windows follow their own error.
    pub warped: bool,
}

impl Default for FieldOptions {
    fn default() -> Self {
        FieldOptions {
            radius: 8.0,
            level: None,
            pyramid: PyramidSpec::new(Pyramid::Octave),
            warped: false,
        }
    }
}

/// One point of the field.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FieldPoint {
    /// Position, frame px (x right).
    pub x: f64,
    /// Position, frame px (y down).
    pub y: f64,
    /// No usable structure: not measured.
    pub masked: bool,
    /// RMS local amplitude at the measurement level (fraction of full scale).
    pub amplitude: f64,
}

/// Grid points every `step` px over `roi` (the whole frame without one), at pixel centres
/// `roi.x + step/2 + k·step`, rows likewise.
pub fn grid_points(
    width: usize,
    height: usize,
    roi: Option<Roi>,
    step: usize,
) -> Result<Vec<(f64, f64)>> {
    if step == 0 {
        return Err(Error::param("grid", "the grid step must be at least 1 px"));
    }
    let roi = roi.unwrap_or(Roi::full(width, height));
    roi.validate(width, height)?;
    let mut pts = Vec::new();
    let half = (step / 2) as f64;
    let mut y = roi.y as f64 + half;
    while y < (roi.y + roi.h) as f64 {
        let mut x = roi.x as f64 + half;
        while x < (roi.x + roi.w) as f64 {
            pts.push((x + 0.5 * (step % 2) as f64, y + 0.5 * (step % 2) as f64));
            x += step as f64;
        }
        y += step as f64;
    }
    if pts.is_empty() {
        return Err(Error::param(
            "grid",
            format!("a step of {step} px leaves no point in the ROI"),
        ));
    }
    Ok(pts)
}

/// Read points in the format `phasemag modes` writes (`points.csv`: columns `x_px` and `y_px`
/// are read; `masked` and `axes` are recomputed). Every point must lie inside the
/// `width × height` frame.
pub fn read_points(path: &Path, width: usize, height: usize) -> Result<Vec<(f64, f64)>> {
    let t = crate::util::Table::read(path)?;
    let (xs, ys) = match (t.column("x_px"), t.column("y_px")) {
        (Some(x), Some(y)) => (x, y),
        _ => {
            return Err(Error::input(
                path,
                "needs columns x_px and y_px (the points.csv that `phasemag modes` writes)",
            ))
        }
    };
    if xs.is_empty() {
        return Err(Error::input(path, "lists no points"));
    }
    let mut pts = Vec::with_capacity(xs.len());
    for (k, (&x, &y)) in xs.iter().zip(&ys).enumerate() {
        if !(x.is_finite()
            && y.is_finite()
            && x >= 0.0
            && y >= 0.0
            && x < width as f64
            && y < height as f64)
        {
            return Err(Error::input(
                path,
                format!("point {k} at ({x}, {y}) px is outside the {width}×{height} frame"),
            ));
        }
        pts.push((x, y));
    }
    Ok(pts)
}

struct FieldGroup {
    level: usize,
    count: usize,
    params: GpuBuffer,
    sums: GpuBuffer,
    bind: Bindings,
    /// The same buffers bound to the predictor kernel (warped fields).
    pred_bind: Option<Bindings>,
    /// The group's index in the pyramid.
    index: usize,
    /// The current frame's phase slopes from its coefficients (once per frame; made for the
    /// measuring levels only, once the level is chosen).
    slopes_bind: Option<Bindings>,
    slopes_grid: [u32; 3],
    fp: FieldParams,
    grid: [u32; 3],
    refc: GpuBuffer,
    ref_slopes: GpuBuffer,
    carriers: GpuBuffer,
    _slopes: Option<GpuBuffer>,
}

/// A band's carrier: the centroid of its squared gains over its crop, `(x, y)` rad per band px
/// (the crop's own sampling; its IFFT puts centred column `j` at `2π (j − W/2) / W`).
pub fn band_carrier(band: &crate::pyramid::BandFilter) -> [f64; 2] {
    let (h, w) = (band.crop.height, band.crop.width);
    let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
    for i in 0..h {
        for j in 0..w {
            let g2 = band.filter[i * w + j].powi(2);
            sx += g2 * 2.0 * std::f64::consts::PI * (j as f64 - (w / 2) as f64) / w as f64;
            sy += g2 * 2.0 * std::f64::consts::PI * (i as f64 - (h / 2) as f64) / h as f64;
            s += g2;
        }
    }
    if s > 0.0 {
        [sx / s, sy / s]
    } else {
        [0.0; 2]
    }
}

/// Per-component confidence from a point's information matrix `[Σw gx², Σw gx gy, Σw gy²]`:
/// the Schur complements (what each component keeps once the other is free), with the phase
/// solver's ridge.
pub fn confidence(m: [f64; 3]) -> [f64; 2] {
    let (a, b, c) = crate::track::phase::ridged(m[0], m[1], m[2]);
    if !(a > 0.0 && c > 0.0) {
        return [0.0; 2];
    }
    [(a - b * b / c).max(0.0), (c - b * b / a).max(0.0)]
}

/// The weighted mean squared phase residual (rad²) left at the solution of one point's normal
/// equations, from its sums `[Σw gx², Σw gx gy, Σw gy², Σw gx r, Σw gy r, Σw, Σw r²]` at the
/// estimate: `(Σ w r² − bᵀ M⁻¹ b) / Σ w` (`M` with the solver's ridge, `b = (Σw gx r, Σw gy r)`;
/// to first order in the update, the residual at the updated estimate). Under one motion in
/// the window it is the phase noise; where the window holds two motions (an object's edge
/// and the background beside it, each a part of its weight) it grows with their difference.
/// 0 for a window without weight; infinite when a sum is not finite.
pub fn residual(m: [f64; 7]) -> f64 {
    if m.iter().any(|v| !v.is_finite()) {
        // A window that read non-finite values fits nothing.
        return f64::INFINITY;
    }
    if m[5] <= 0.0 {
        return 0.0;
    }
    // bᵀ M⁻¹ b = −δ · b with the solver's update δ = −M⁻¹ b.
    let explained = crate::track::phase::solve([m[0], m[1], m[2], m[3], m[4]], (0.0, 0.0))
        .map_or(0.0, |(dx, dy)| -(dx * m[3] + dy * m[4]));
    ((m[6] - explained) / m[5]).max(0.0)
}

/// One frame's measurement: displacements `(dx, dy)` (frame px) and information matrices
/// `[Σ w gx², Σ w gx gy, Σ w gy²]` of the measured points.
pub type Measurement = (Vec<[f64; 2]>, Vec<[f64; 3]>);

/// Measures the displacement of many points per frame (module docs).
pub struct PhaseField<'g> {
    gpu: &'g Gpu,
    meter: PhaseMeter,
    kernel: Arc<Kernel>,
    /// The warped solves before the last ([`PREDICTOR_LOBES`]); `None` when not warped.
    predictor: Option<Arc<Kernel>>,
    slopes_kernel: Arc<Kernel>,
    groups: Vec<FieldGroup>,
    pts: GpuBuffer,
    points: Vec<FieldPoint>,
    active: Vec<usize>,
    level: usize,
    /// The coarse prior's level (an octave above `level`; `level` itself when none is).
    prior: usize,
    /// Wavelength of the measurement level at its radial peak, frame px.
    wavelength: f64,
    width: usize,
    height: usize,
    prev: Vec<[f64; 2]>,
    prev2: Vec<[f64; 2]>,
    /// Per measured point, the last solve's residual ([`residual`]).
    residual: Vec<f64>,
    frames: usize,
}

impl<'g> PhaseField<'g> {
    /// Build the reference pyramid, choose the level, mask points without structure.
    pub fn new(
        gpu: &'g Gpu,
        fft: &FftEngine,
        reference: &Frame,
        points: &[(f64, f64)],
        opts: &FieldOptions,
    ) -> Result<PhaseField<'g>> {
        let (w, h) = (reference.width, reference.height);
        if points.is_empty() {
            return Err(Error::param("points", "no point to measure"));
        }
        if !(opts.radius.is_finite() && opts.radius >= 1.0) {
            return Err(Error::param(
                "radius",
                format!("{} must be ≥ 1 px", opts.radius),
            ));
        }
        for &(x, y) in points {
            if !(x >= 0.0 && y >= 0.0 && x < w as f64 && y < h as f64) {
                return Err(Error::param(
                    "points",
                    format!("({x}, {y}) px is outside the {w}×{h} frame"),
                ));
            }
        }
        // The levels to survey on the reference: those the level rule may choose (below), or
        // the one given, and the priors of those; the other levels' bands are never computed.
        let bank = FilterBank::new(h, w, &opts.pyramid)?;
        let levels = bank.levels;
        // Levels whose wavelength (at the radial profile's peak; 4 · 2^l px for the octave
        // bank) fits the window's half-width, so a point's displacement is its own window's and
        // not a strong edge's nearby (the filters reach about two to three wavelengths).
        let wavelengths = level_wavelengths(&bank);
        let candidates: Vec<usize> = match opts.level {
            Some(l) if l >= levels => {
                return Err(Error::param(
                    "level",
                    format!("{l} is beyond the pyramid's {levels} levels (0 = finest)"),
                ))
            }
            Some(l) => vec![l],
            None => {
                // No band finer than the octave bank's finest (4 px): finer ones sit in the
                // spectrum's Nyquist corners, cut by the grid, where noise and aliasing lead.
                let fine_enough = |l: usize| wavelengths[l] >= MIN_WAVELENGTH_PX * (1.0 - 1e-6);
                let c: Vec<usize> = (0..levels)
                    .filter(|&l| fine_enough(l) && wavelengths[l] <= opts.radius * (1.0 + 1e-9))
                    .collect();
                if c.is_empty() {
                    vec![(0..levels).find(|&l| fine_enough(l)).unwrap_or(0)]
                } else {
                    c
                }
            }
        };
        // The prior's level: an octave coarser (L + 1 in the octave bank, L + 2 in a
        // half-octave one), the coarsest there is when none is.
        let prior_of = |l: usize| {
            (l + 1..levels)
                .find(|&c| wavelengths[c] >= 2.0 * wavelengths[l] * (1.0 - 1e-6))
                .unwrap_or(levels - 1)
                .max(l)
        };
        let mut survey: Vec<usize> = candidates.iter().flat_map(|&l| [l, prior_of(l)]).collect();
        survey.sort_unstable();
        survey.dedup();
        let meter = PhaseMeter::with_levels(gpu, fft, bank, &survey)?;
        let kernel = gpu.kernel_from(&kernel_source(opts.warped, LANCZOS_LOBES))?;
        // The reference against itself (structure and level): at zero displacement a warped
        // read is the plain one, so the plain kernel serves (the interpolation's taps would
        // be spent on every level and point).
        let survey = if opts.warped {
            gpu.kernel_from(&kernel_source(false, 1))?
        } else {
            kernel.clone()
        };
        let predictor = if opts.warped {
            Some(gpu.kernel_from(&kernel_source(true, PREDICTOR_LOBES))?)
        } else {
            None
        };
        let slopes_kernel = gpu.kernel_from(&slopes_kernel_source())?;
        meter.build(gpu, reference);
        let n = points.len();
        let pts = gpu.buffer("field points", (n * 16) as u64)?;
        let host: Vec<[f32; 4]> = points
            .iter()
            .map(|&(x, y)| [x as f32, y as f32, 0.0, 0.0])
            .collect();
        gpu.write(&pts, 0, &host);
        let pyr = meter.pyramid();
        let mut groups = Vec::new();
        for (g, shape) in pyr.shapes().into_iter().enumerate() {
            let (hb, wb) = (shape.height, shape.width);
            let sx = wb as f64 / w as f64;
            let sy = hb as f64 / h as f64;
            let coef = pyr.coefficients(g);
            let refc = gpu.buffer("field reference", coef.size())?;
            let mut cb = Batch::new();
            cb.copy(coef, 0, &refc, 0, coef.size());
            gpu.submit(&cb);
            let fp = FieldParams {
                hb: hb as u32,
                wb: wb as u32,
                count: shape.count() as u32,
                npts: n as u32,
                sx: sx as f32,
                sy: sy as f32,
                rx: (opts.radius * sx).max(1.0) as f32,
                ry: (opts.radius * sy).max(1.0) as f32,
            };
            let params = gpu.buffer_from("field params", &[fp])?;
            let carriers: Vec<[f32; 2]> = shape
                .bands
                .iter()
                .map(|&k| {
                    let c = band_carrier(&meter.bank().bands[k]);
                    [c[0] as f32, c[1] as f32]
                })
                .collect();
            let carriers = gpu.buffer_from("field carriers", &carriers)?;
            let sums = gpu.buffer("field sums", (n * shape.count() * SUMS * 4) as u64)?;
            // The reference's slopes, once. The pass below measures the reference against
            // itself, so they are the current image's slopes too.
            let ref_slopes = gpu.buffer("field reference slopes", coef.size())?;
            let ref_bind = gpu.bind_named(
                &slopes_kernel,
                &[
                    ("src", coef.into()),
                    ("slopes", (&ref_slopes).into()),
                    ("fp", (&params).into()),
                ],
            )?;
            let (slopes_grid, _) = gpu.grid(shape.coefficients().div_ceil(WG as usize) as u64)?;
            let mut sb = Batch::new();
            sb.dispatch(&slopes_kernel, &ref_bind, slopes_grid);
            gpu.submit(&sb);
            let bind = gpu.bind_named(
                &survey,
                &[
                    ("coef", coef.into()),
                    ("refc", (&refc).into()),
                    ("slopes", (&ref_slopes).into()),
                    ("ref_slopes", (&ref_slopes).into()),
                    ("pts", (&pts).into()),
                    ("carriers", (&carriers).into()),
                    ("sums", (&sums).into()),
                    ("fp", (&params).into()),
                ],
            )?;
            let (grid, _) = gpu.grid((n * shape.count()).div_ceil(WG as usize) as u64)?;
            groups.push(FieldGroup {
                level: shape.level,
                count: shape.count(),
                params,
                sums,
                bind,
                pred_bind: None,
                index: g,
                slopes_bind: None,
                slopes_grid,
                fp,
                grid,
                refc,
                ref_slopes,
                carriers,
                _slopes: None,
            });
        }
        // Reference against itself: structure per point and level.
        let mut info = vec![0.0f64; levels];
        let mut amp2 = vec![vec![0.0f64; n]; levels];
        let mut npx = vec![vec![0.0f64; n]; levels];
        let mut b = Batch::new();
        for g in &groups {
            b.dispatch(&survey, &g.bind, g.grid);
        }
        gpu.submit(&b);
        for g in &groups {
            let s: Vec<f32> = gpu.read(&g.sums, 0, n * g.count * SUMS)?;
            let (win_x, win_y) = window_px(&g.fp);
            for p in 0..n {
                for k in 0..g.count {
                    let q = &s[(p * g.count + k) * SUMS..][..SUMS];
                    info[g.level] += (q[0] + q[2]) as f64 / (g.fp.sx * g.fp.sy) as f64;
                    amp2[g.level][p] += q[5] as f64;
                    npx[g.level][p] += win_x * win_y;
                }
            }
        }
        let level = candidates
            .iter()
            .copied()
            .max_by(|&a, &b| info[a].total_cmp(&info[b]))
            .expect("at least one candidate");
        let amplitude: Vec<f64> = (0..n)
            .map(|p| (amp2[level][p] / npx[level][p].max(1.0)).sqrt())
            .collect();
        let amax = amplitude.iter().cloned().fold(0.0, f64::max);
        let threshold = (AMPLITUDE_FRACTION * amax).max(AMPLITUDE_FLOOR);
        let points: Vec<FieldPoint> = points
            .iter()
            .zip(&amplitude)
            .map(|(&(x, y), &a)| FieldPoint {
                x,
                y,
                masked: a.is_nan() || a < threshold,
                amplitude: a,
            })
            .collect();
        let active: Vec<usize> = (0..n).filter(|&p| !points[p].masked).collect();
        if active.is_empty() {
            return Err(Error::param(
                "roi",
                format!(
                    "no point has image structure (largest local amplitude {amax:.2e} of full scale, below {AMPLITUDE_FLOOR:.0e}): choose a region over edges or texture of the structure"
                ),
            ));
        }
        let prior = prior_of(level);
        // Keep the measuring levels, L and the prior's; only the active points are measured,
        // and from here on the pyramid computes those two levels' bands only.
        groups.retain(|g| g.level == level || (g.level == prior && prior != level));
        let meter = if groups.len() < pyr.shapes().len() {
            let keep = if prior == level {
                vec![level]
            } else {
                vec![level, prior]
            };
            let reduced = PhaseMeter::with_levels(gpu, fft, meter.bank().clone(), &keep)?;
            // Same groups, in the same order, at new indices.
            for (i, g) in groups.iter_mut().enumerate() {
                debug_assert_eq!(reduced.pyramid().shapes()[i].level, g.level);
                g.index = i;
            }
            reduced
        } else {
            meter
        };
        let pyr = meter.pyramid();
        let na = active.len();
        for g in &mut groups {
            g.fp.npts = na as u32;
            gpu.write(&g.params, 0, &[g.fp]);
            g.grid = gpu.grid((na * g.count).div_ceil(WG as usize) as u64)?.0;
            // The current frame's slopes, in their own buffer from here on.
            let coef = pyr.coefficients(g.index);
            let slopes = gpu.buffer("field slopes", coef.size())?;
            g.slopes_bind = Some(gpu.bind_named(
                &slopes_kernel,
                &[
                    ("src", coef.into()),
                    ("slopes", (&slopes).into()),
                    ("fp", (&g.params).into()),
                ],
            )?);
            let entries = [
                ("coef", coef.into()),
                ("refc", (&g.refc).into()),
                ("slopes", (&slopes).into()),
                ("ref_slopes", (&g.ref_slopes).into()),
                ("pts", (&pts).into()),
                ("carriers", (&g.carriers).into()),
                ("sums", (&g.sums).into()),
                ("fp", (&g.params).into()),
            ];
            g.bind = gpu.bind_named(&kernel, &entries)?;
            g.pred_bind = match &predictor {
                Some(k) => Some(gpu.bind_named(k, &entries)?),
                None => None,
            };
            g._slopes = Some(slopes);
        }
        Ok(PhaseField {
            gpu,
            meter,
            kernel,
            predictor,
            slopes_kernel,
            groups,
            pts,
            points,
            active,
            level,
            prior,
            wavelength: wavelengths[level],
            width: w,
            height: h,
            prev: vec![[0.0; 2]; na],
            prev2: vec![[0.0; 2]; na],
            residual: vec![0.0; na],
            frames: 0,
        })
    }

    /// Every point, masked ones included, in the order given.
    pub fn points(&self) -> &[FieldPoint] {
        &self.points
    }

    /// Indices (into [`Self::points`]) of the measured points, in the order of
    /// [`Self::measure`]'s output.
    pub fn active(&self) -> &[usize] {
        &self.active
    }

    /// The measurement level (0 = finest).
    pub fn level(&self) -> usize {
        self.level
    }

    /// Wavelength of the measurement level's bands at their radial peak, frame px (`4 · 2^L`
    /// for the octave bank): the band's filters reach about three of them.
    pub fn wavelength(&self) -> f64 {
        self.wavelength
    }

    /// Per measured point (the order of [`Self::active`]), the last measured frame's fit
    /// residual: the weighted mean squared phase residual at the solution, rad² ([`residual`]).
    pub fn residual(&self) -> &[f64] {
        &self.residual
    }

    /// Forget the previous frames' estimates (the next frame starts from zero, as the first
    /// does).
    pub fn reset_history(&mut self) {
        self.prev.iter_mut().for_each(|v| *v = [0.0; 2]);
        self.prev2.iter_mut().for_each(|v| *v = [0.0; 2]);
        self.frames = 0;
    }

    /// One solve's sums over `groups` at the estimates `est`; `last` reads with the final
    /// kernel, otherwise with the predictor where there is one.
    fn sums(
        &self,
        groups: &[&FieldGroup],
        est: &[[f64; 2]],
        last: bool,
    ) -> Result<Vec<[f64; SUMS]>> {
        let host: Vec<[f32; 4]> = self
            .active
            .iter()
            .zip(est)
            .map(|(&p, d)| {
                let q = &self.points[p];
                [q.x as f32, q.y as f32, d[0] as f32, d[1] as f32]
            })
            .collect();
        self.gpu.write(&self.pts, 0, &host);
        let mut b = Batch::new();
        for g in groups {
            match (&self.predictor, &g.pred_bind, last) {
                (Some(k), Some(bind), false) => b.dispatch(k, bind, g.grid),
                _ => b.dispatch(&self.kernel, &g.bind, g.grid),
            };
        }
        self.gpu.submit(&b);
        let na = self.active.len();
        let mut out = vec![[0.0f64; SUMS]; na];
        for g in groups {
            let s: Vec<f32> = self.gpu.read(&g.sums, 0, na * g.count * SUMS)?;
            for (p, o) in out.iter_mut().enumerate() {
                for k in 0..g.count {
                    let q = &s[(p * g.count + k) * SUMS..][..SUMS];
                    for (a, v) in o.iter_mut().zip(q) {
                        *a += *v as f64;
                    }
                }
            }
        }
        Ok(out)
    }

    /// Displacements `(dx, dy)` (frame px) of the measured points in `frame` against the
    /// reference (see [`Self::active`] for the order).
    pub fn measure(&mut self, frame: &Frame) -> Result<Vec<[f64; 2]>> {
        Ok(self.measure_with_information(frame)?.0)
    }

    /// [`Self::measure`] and, per measured point, the information matrix of its last solve,
    /// `[Σ w gx², Σ w gx gy, Σ w gy²]` (`w = |c_r| |c|` in squared fractions of full scale, `g`
    /// rad per frame px): the inverse covariance of `(dx, dy)` up to the phase noise variance,
    /// so its Schur complements say how well each component is determined (an edge fixes only
    /// its normal component).
    pub fn measure_with_information(&mut self, frame: &Frame) -> Result<Measurement> {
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
        let mut sb = Batch::new();
        for g in &self.groups {
            let bind = g.slopes_bind.as_ref().expect("made with the group");
            sb.dispatch(&self.slopes_kernel, bind, g.slopes_grid);
        }
        self.gpu.submit(&sb);
        let mut est: Vec<[f64; 2]> = match self.frames {
            0 => vec![[0.0; 2]; self.active.len()],
            1 => self.prev.clone(),
            _ => self
                .prev
                .iter()
                .zip(&self.prev2)
                .map(|(a, b)| [2.0 * a[0] - b[0], 2.0 * a[1] - b[1]])
                .collect(),
        };
        let coarse: Vec<&FieldGroup> = self
            .groups
            .iter()
            .filter(|g| g.level == self.prior && self.prior != self.level)
            .collect();
        let fine: Vec<&FieldGroup> = self
            .groups
            .iter()
            .filter(|g| g.level == self.level)
            .collect();
        let mut info = vec![[0.0f64; 3]; est.len()];
        // Coarse prior and a first refinement with the predictor, then the last solve.
        for (k, stage) in [&coarse, &fine, &fine].into_iter().enumerate() {
            if stage.is_empty() {
                continue;
            }
            let m = self.sums(stage, &est, k == 2)?;
            for (((e, m), i), r) in est
                .iter_mut()
                .zip(m)
                .zip(info.iter_mut())
                .zip(self.residual.iter_mut())
            {
                *i = [m[0], m[1], m[2]];
                *r = residual(m);
                let m5 = [m[0], m[1], m[2], m[3], m[4]];
                if let Some(d) = crate::track::phase::solve(m5, (e[0], e[1])) {
                    *e = [d.0, d.1];
                }
            }
        }
        self.prev2 = std::mem::replace(&mut self.prev, est.clone());
        self.frames += 1;
        Ok((est, info))
    }
}

/// Per level of `bank` (0 = finest), the wavelength of its bands at the radial profile's peak,
/// frame px (`1 / centre_frequency`; `4 · 2^L` for the octave bank). The level rule (module
/// docs) compares it with the window's half-width.
pub fn level_wavelengths(bank: &FilterBank) -> Vec<f64> {
    (0..bank.levels)
        .map(|l| {
            bank.bands
                .iter()
                .find(|b| b.level == l)
                .map(|b| 1.0 / b.centre_frequency)
                .unwrap_or(f64::INFINITY)
        })
        .collect()
}

/// Window extent in band px (columns, rows) of a group, as the kernel clamps it (interior).
fn window_px(fp: &FieldParams) -> (f64, f64) {
    let wx = (2.0 * fp.rx as f64).ceil().max(1.0);
    let wy = (2.0 * fp.ry as f64).ceil().max(1.0);
    (wx.min(fp.wb as f64), wy.min(fp.hb as f64))
}
