//! Filter-bank acceptance (issue 3 §Acceptance, issue 9 depth): tiling, angular masks, crops.
use phasemag::pyramid::filters::{
    angular_constant, angular_half, max_height, radial_mask_pair, reference_height,
};
use phasemag::pyramid::{Depth, FilterBank, Pyramid, PyramidSpec};
use std::f64::consts::PI;

const SIZES: &[(usize, usize)] = &[
    (64, 64),
    (97, 131),
    (96, 160),
    (33, 50),
    (50, 33),
    (8, 8),
    (9, 15),
];
const ALL: [Pyramid; 4] = [
    Pyramid::Octave,
    Pyramid::HalfOctave,
    Pyramid::QuarterOctave,
    Pyramid::SmoothHalfOctave,
];

fn spec(kind: Pyramid, k: Option<usize>, depth: Depth) -> PyramidSpec {
    PyramidSpec {
        kind,
        orientations: k,
        depth,
        pad: Default::default(),
    }
}

/// Range of the folded gain over every frequency (no exceptions: for even sizes the first row /
/// column is its own mirror, and every bank puts it wholly in the high-pass there).
fn tiling_range(bank: &FilterBank, keep_highpass: bool) -> (f64, f64) {
    let g = bank.folded_gain(keep_highpass);
    g.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        })
}

#[test]
fn angular_masks_tile() {
    for k in 2..=16 {
        let sc = angular_constant(k).sqrt();
        for i in 0..1000 {
            let th = -PI + 2.0 * PI * i as f64 / 1000.0 + 1e-3;
            let s: f64 = (0..k)
                .map(|o| {
                    angular_half(th, o, k, sc).powi(2) + angular_half(th + PI, o, k, sc).powi(2)
                })
                .sum();
            assert!((s - 1.0).abs() < 1e-9, "K={k} θ={th}: {s}");
        }
    }
}

#[test]
fn octave_bank_tiles_exactly() {
    for &(h, w) in SIZES {
        for k in [None, Some(2), Some(6), Some(16)] {
            let bank = FilterBank::new(h, w, &spec(Pyramid::Octave, k, Depth::Reference)).unwrap();
            let (lo, hi) = tiling_range(&bank, true);
            assert!(
                (lo - 1.0).abs() < 1e-9 && (hi - 1.0).abs() < 1e-9,
                "{h}x{w} K={k:?}: [{lo}, {hi}]"
            );
            // Deeper pyramids tile too (DC belongs to the low-pass).
            let deep = FilterBank::new(h, w, &spec(Pyramid::Octave, k, Depth::Max)).unwrap();
            let (lo, hi) = tiling_range(&deep, true);
            assert!(
                (lo - 1.0).abs() < 1e-9 && (hi - 1.0).abs() < 1e-9,
                "{h}x{w} deep: [{lo}, {hi}]"
            );
        }
    }
}

#[test]
fn half_octave_within_documented_half_percent() {
    for &(h, w) in SIZES {
        let bank =
            FilterBank::new(h, w, &spec(Pyramid::HalfOctave, None, Depth::Reference)).unwrap();
        let (lo, hi) = tiling_range(&bank, true);
        eprintln!("half-octave {h}x{w}: folded gain in [{lo:.6}, {hi:.6}]");
        assert!(
            lo > 1.0 - 1e-9 && hi < 1.0045 + 1e-4,
            "{h}x{w}: [{lo}, {hi}]"
        );
    }
}

#[test]
fn smooth_banks_tile_with_highpass() {
    for kind in [Pyramid::QuarterOctave, Pyramid::SmoothHalfOctave] {
        for &(h, w) in SIZES {
            let bank = FilterBank::new(h, w, &spec(kind, None, Depth::Reference)).unwrap();
            let (lo, hi) = tiling_range(&bank, true);
            eprintln!("{} {h}x{w}: folded gain in [{lo:.6}, {hi:.6}]", kind.name());
            assert!(
                (lo - 1.0).abs() < 1e-9 && (hi - 1.0).abs() < 1e-9,
                "{h}x{w}: [{lo}, {hi}]"
            );
            // Without the high-pass, the low-frequency energy the box misses would show here.
            // The high-pass residual of the smooth banks is whatever the windows and the low-pass
            // box leave: report how much of it sits below half the Nyquist radius.
            let (rad, _) = phasemag::pyramid::filters::polar_grid(h, w);
            let hp_low = rad
                .iter()
                .zip(&bank.highpass)
                .filter(|(r, _)| **r < 0.5)
                .fold(0.0f64, |m, (_, &v)| m.max(v));
            eprintln!("   high-pass residual max below rad 0.5: {hp_low:.2e}");
        }
    }
}

#[test]
fn crops_symmetric_friendly_and_hold_support() {
    let friendly = |n: usize| {
        let mut r = n;
        for p in [2, 3, 5, 7] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        r == 1
    };
    for kind in ALL {
        for &(h, w) in SIZES {
            let bank = FilterBank::new(h, w, &spec(kind, None, Depth::Reference)).unwrap();
            let mut crops: Vec<_> = bank.bands.iter().map(|b| b.crop).collect();
            crops.push(bank.lowpass.crop);
            for c in crops {
                assert_eq!(c.row0 + c.height / 2, h / 2, "{h}x{w} {c:?}");
                assert_eq!(c.col0 + c.width / 2, w / 2, "{h}x{w} {c:?}");
                assert!(c.row0 + c.height <= h && c.col0 + c.width <= w);
                assert!(friendly(c.height) || c.height == h, "{c:?}");
                assert!(friendly(c.width) || c.width == w, "{c:?}");
            }
            assert_eq!(bank.bands.len(), bank.levels * bank.orientations);
            for (i, b) in bank.bands.iter().enumerate() {
                assert_eq!(
                    (b.level, b.orientation),
                    (i / bank.orientations, i % bank.orientations)
                );
                assert_eq!(b.filter.len(), b.crop.len());
                assert!(b.filter.iter().any(|&v| v > 0.0));
            }
        }
    }
}

/// Independent evaluation of the octave-type band formula on the full grid: nothing outside the
/// crop, identical values inside.
#[test]
fn octave_type_bands_match_formula_on_full_grid() {
    for (kind, step, t) in [
        (Pyramid::Octave, 1.0, 1.0),
        (Pyramid::HalfOctave, 0.5, 0.75),
    ] {
        for &(h, w) in &[(64usize, 64usize), (97, 131), (96, 160)] {
            let bank = FilterBank::new(h, w, &spec(kind, None, Depth::Reference)).unwrap();
            let kk = bank.orientations;
            let sc = angular_constant(kk).sqrt();
            for b in &bank.bands {
                let bi = |i: usize| (-(i as f64) * step).exp2();
                for r in 0..h {
                    for c in 0..w {
                        let x = (c as f64 - (w / 2) as f64) / (w as f64 / 2.0);
                        let y = (r as f64 - (h / 2) as f64) / (h as f64 / 2.0);
                        let rad = if r == h / 2 && c == w / 2 {
                            1.0 / (w as f64 / 2.0)
                        } else {
                            x.hypot(y)
                        };
                        let mut v = radial_mask_pair(rad, bi(b.level + 1), t).0
                            * radial_mask_pair(rad, bi(b.level), t).1
                            * angular_half(y.atan2(x), b.orientation, kk, sc);
                        if r == h / 2 && c == w / 2 {
                            v = 0.0;
                        }
                        let cr = &b.crop;
                        let inside = r >= cr.row0
                            && r < cr.row0 + cr.height
                            && c >= cr.col0
                            && c < cr.col0 + cr.width;
                        if inside {
                            let got = b.filter[(r - cr.row0) * cr.width + c - cr.col0];
                            assert!(
                                (got - v).abs() < 1e-13,
                                "{h}x{w} band {} {}: {got} vs {v}",
                                b.level,
                                b.orientation
                            );
                        } else {
                            assert_eq!(v, 0.0, "support outside crop at ({r},{c})");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn centre_frequencies() {
    let bank = FilterBank::new(96, 160, &spec(Pyramid::Octave, None, Depth::Reference)).unwrap();
    for b in &bank.bands {
        let want = (-(b.level as f64) - 1.0).exp2() / 2.0;
        assert!(
            (b.centre_frequency - want).abs() < 1e-9,
            "{} vs {want}",
            b.centre_frequency
        );
        assert!((b.orientation_angle - PI * b.orientation as f64 / 4.0).abs() < 1e-15);
    }
    for kind in [
        Pyramid::HalfOctave,
        Pyramid::QuarterOctave,
        Pyramid::SmoothHalfOctave,
    ] {
        let bank = FilterBank::new(96, 160, &spec(kind, None, Depth::Reference)).unwrap();
        // Octaves between neighbouring levels: 0.5 for half-octave; for the smooth banks the
        // windows sit π/7 apart in the warped radius, i.e. ht/(3.5 + n) octaves (n = F·ht),
        // a little less than 1/F.
        let (ht, n) = (bank.octaves as f64, bank.levels as f64);
        let spacing = if kind == Pyramid::HalfOctave {
            0.5
        } else {
            ht / (3.5 + n)
        };
        for l in 1..bank.levels {
            let r = bank.band(l - 1, 0).centre_frequency / bank.band(l, 0).centre_frequency;
            assert!(
                (r.log2() - spacing).abs() < 1e-6,
                "{}: level {l} ratio {r}",
                kind.name()
            );
        }
        assert!(bank.band(0, 0).centre_frequency < 0.5);
    }
}

#[test]
fn depth_rules() {
    assert_eq!(reference_height(500, 1000), 6);
    assert_eq!(reference_height(97, 131), 4);
    for kind in ALL {
        for &(h, w) in &[(97usize, 131usize), (96, 160), (64, 64)] {
            let r = FilterBank::new(h, w, &spec(kind, None, Depth::Reference)).unwrap();
            assert_eq!(r.octaves, reference_height(h, w));
            assert_eq!(r.levels, kind.levels_for_height(r.octaves));
            let m = max_height(h, w, kind, kind.default_orientations()).unwrap();
            eprintln!(
                "{} {h}x{w}: reference ht {}, max ht {m}",
                kind.name(),
                r.octaves
            );
            assert!(m >= r.octaves);
            let mx = FilterBank::new(h, w, &spec(kind, None, Depth::Max)).unwrap();
            assert_eq!(mx.octaves, m);
            let plus2 = FilterBank::new(h, w, &spec(kind, None, Depth::Levels(r.octaves + 2)));
            if m >= r.octaves + 2 {
                assert_eq!(plus2.unwrap().octaves, r.octaves + 2);
            }
            let e = FilterBank::new(h, w, &spec(kind, None, Depth::Levels(m + 1))).unwrap_err();
            assert!(e.to_string().contains("without support"), "{e}");
        }
    }
    assert!(FilterBank::new(7, 100, &spec(Pyramid::Octave, None, Depth::Reference)).is_err());
    assert!(FilterBank::new(7, 100, &spec(Pyramid::Octave, None, Depth::Levels(1))).is_ok());
    assert!(FilterBank::new(64, 64, &spec(Pyramid::Octave, None, Depth::Levels(0))).is_err());
    assert!(FilterBank::new(64, 64, &spec(Pyramid::Octave, Some(1), Depth::Reference)).is_err());
    assert!(FilterBank::new(64, 64, &spec(Pyramid::Octave, Some(17), Depth::Reference)).is_err());
}

#[test]
fn dc_belongs_to_lowpass() {
    for kind in ALL {
        let bank = FilterBank::new(96, 160, &spec(kind, None, Depth::Max)).unwrap();
        let g = bank.folded_gain(true);
        let dc = 48 * 160 + 80;
        assert!((g[dc] - 1.0).abs() < 1e-12, "{}: {}", kind.name(), g[dc]);
        assert_eq!(bank.lowpass_full()[dc], 1.0);
        for b in &bank.bands {
            let c = &b.crop;
            assert_eq!(b.filter[(c.height / 2) * c.width + c.width / 2], 0.0);
        }
    }
}

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// Crop invariant and exact octave tiling on arbitrary sizes, odd and even.
        #[test]
        fn octave_any_size(h in 8usize..90, w in 8usize..90, k in 2usize..=8) {
            let bank = FilterBank::new(h, w, &spec(Pyramid::Octave, Some(k), Depth::Reference)).unwrap();
            for b in &bank.bands {
                prop_assert_eq!(b.crop.row0 + b.crop.height / 2, h / 2);
                prop_assert_eq!(b.crop.col0 + b.crop.width / 2, w / 2);
            }
            let (lo, hi) = tiling_range(&bank, true);
            prop_assert!((lo - 1.0).abs() < 1e-9 && (hi - 1.0).abs() < 1e-9);
        }
    }
}

/// The GPU's computed filters (`FilterSource::Computed`, shaders/pyramid/band_gain.wgsl: the
/// gain evaluated in the kernel from the level's constants) against the f64 design of every
/// band of every bank, sizes odd and even (the smooth banks' even edge), orientations the
/// bank's default (4 octave, 8 otherwise), 2 and 5. The gain is at most ≈ 1.3. On CPU adapters
/// (lavapipe: libm-accurate sin, cos and log2) the f32 evaluation stays within 1e-5 of it, and
/// where the f64 design is zero it is zero or below 1e-5. Elsewhere WGSL promises sin and cos
/// only to 2⁻¹¹ absolute on [-π, π], so the bound there is 1e-3 (a wrong formula is off by far
/// more).
#[test]
fn computed_gains_match_the_f64_bank() {
    use phasemag::gpu::{Access, Batch};
    use phasemag::pyramid::gpu::{level_shapes, BandParams, GainParams};
    use phasemag::shaders::{self, compose};
    let Some(gpu) = crate::common::gpu() else {
        return;
    };
    let src = compose(
        &[],
        &[
            shaders::BAND_INDEX,
            shaders::BAND_GAIN,
            "@group(0) @binding(0) var<uniform> pyr_gain: GainParams;
             @group(0) @binding(1) var<uniform> pyr_bp: BandParams;
             @group(0) @binding(2) var<storage, read_write> out: array<f32>;
             @compute @workgroup_size(64)
             fn main(@builtin(global_invocation_id) g: vec3<u32>) {
                 let e = g.x + g.y * 64u * 1024u;
                 if (e < arrayLength(&out)) { out[e] = gain_at(pyr_bp, e); }
             }",
        ],
    );
    let k = gpu
        .kernel(
            "band gain test",
            &src,
            &[Access::Uniform, Access::Uniform, Access::ReadWrite],
        )
        .unwrap();
    let tol = match gpu.class() {
        phasemag::gpu::AdapterClass::Cpu => 1e-5,
        phasemag::gpu::AdapterClass::Gpu => 1e-3,
    };
    let mut worst = 0.0f64;
    let mut checked = 0usize;
    for &(h, w) in &[(64usize, 64usize), (97, 131), (96, 160), (500, 1000)] {
        for kind in ALL {
            for (kk, depth) in [
                (None, Depth::Reference),
                (Some(2), Depth::Max),
                (Some(5), Depth::Auto),
            ] {
                // The Table 1 size with the defaults only (its f64 designs take seconds).
                if h == 500 && kk.is_some() {
                    continue;
                }
                let Ok(symmetric) = FilterBank::new(h, w, &spec(kind, kk, depth)) else {
                    continue;
                };
                // And every level on one-sided crops (offsets, conjugate bands).
                let one_sided = symmetric.one_sided(symmetric.levels);
                for (bank, shape) in level_shapes(&symmetric)
                    .into_iter()
                    .map(|s| (&symmetric, s))
                    .chain(
                        level_shapes(&one_sided)
                            .into_iter()
                            .map(|s| (&one_sided, s)),
                    )
                {
                    let (hb, wb) = (shape.height, shape.width);
                    let n = shape.coefficients();
                    let gp = gpu
                        .buffer_from("gain", &[GainParams::for_group(bank, &shape)])
                        .unwrap();
                    let bp = gpu
                        .buffer_from(
                            "bp",
                            &[BandParams {
                                full_h: h as u32,
                                full_w: w as u32,
                                hb: hb as u32,
                                wb: wb as u32,
                                k: shape.count() as u32,
                                off_r: shape.offset[0],
                                off_c: shape.offset[1],
                                ..Default::default()
                            }],
                        )
                        .unwrap();
                    let ob = gpu.buffer("out", (n * 4) as u64).unwrap();
                    let b = gpu
                        .bind(&k, [(&gp).into(), (&bp).into(), (&ob).into()])
                        .unwrap();
                    let groups = (n as u32).div_ceil(64);
                    let mut batch = Batch::new();
                    batch.dispatch(&k, &b, [1024, groups.div_ceil(1024), 1]);
                    gpu.submit(&batch);
                    let got: Vec<f32> = gpu.read(&ob, 0, n).unwrap();
                    // The f64 design, in the band storage's (FFT) order.
                    for (s, &bi) in shape.bands.iter().enumerate() {
                        let band = &bank.bands[bi];
                        let c = &band.crop;
                        for i in 0..hb {
                            for j in 0..wb {
                                // Crop element (i, j) in FFT order is centred element
                                // ((i + hb/2) mod hb, (j + wb/2) mod wb).
                                let ci = (i + hb / 2) % hb;
                                let cj = (j + wb / 2) % wb;
                                let want = band.filter[ci * c.width + cj];
                                let g = got[s * hb * wb + i * wb + j] as f64;
                                let d = (g - want).abs();
                                assert!(
                                    d <= tol,
                                    "{h}×{w} {kind:?} K={:?} level {} k {}: ({i}, {j}) \
                                     computed {g} against {want}",
                                    kk,
                                    band.level,
                                    band.orientation
                                );
                                worst = worst.max(d);
                                checked += 1;
                            }
                        }
                    }
                }
            }
        }
    }
    eprintln!("computed gains: {checked} elements, worst |error| {worst:.2e}");
}

/// One-sided crops ([`FilterBank::one_sided`]) keep every band's gains (each conjugate band
/// holds the mirror of the designed filter) and so the bank's folded gain, lie inside the
/// spectrum, share one crop per group (at most four groups a level) and hold fewer
/// coefficients than the symmetric crops.
#[test]
fn one_sided_crops_keep_the_bank() {
    use phasemag::pyramid::gpu::level_shapes;
    for &(h, w) in &[(64usize, 64usize), (97, 131), (96, 160), (150, 300)] {
        for kind in ALL {
            for (kk, depth) in [
                (None, Depth::Reference),
                (Some(4), Depth::Max),
                (Some(5), Depth::Auto),
                (Some(12), Depth::Reference),
            ] {
                let Ok(sym) = FilterBank::new(h, w, &spec(kind, kk, depth)) else {
                    continue;
                };
                let one = sym.one_sided(sym.levels);
                let label = format!("{h}×{w} {kind:?} K={kk:?} {depth:?}");
                let (a, b) = (sym.folded_gain(true), one.folded_gain(true));
                let worst = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max);
                assert!(worst < 1e-12, "{label}: folded gain moved by {worst:e}");
                let kk = sym.orientations;
                for (s, o) in sym.bands.iter().zip(&one.bands) {
                    let e = |b: &phasemag::pyramid::BandFilter| {
                        b.filter.iter().map(|g| g * g).sum::<f64>()
                    };
                    assert!((e(s) - e(o)).abs() <= 1e-12 * e(s), "{label}: band energy");
                    assert_eq!(o.conjugate, 4 * o.orientation > 3 * kk, "{label}");
                    let c = o.crop;
                    assert!(c.row0 + c.height <= h && c.col0 + c.width <= w, "{label}");
                    // Even column offsets: even crop columns at even spectrum columns.
                    let (_, oc) = c.offset(h, w);
                    assert!(oc % 2 == 0, "{label}: column offset {oc}");
                    // Every non-zero gain of the (mirrored) design is inside the crop.
                    let full = |b: &phasemag::pyramid::BandFilter, r: usize, col: usize| {
                        let c = b.crop;
                        if r < c.row0 || r >= c.row0 + c.height || col < c.col0 {
                            return 0.0;
                        }
                        if col >= c.col0 + c.width {
                            return 0.0;
                        }
                        b.filter[(r - c.row0) * c.width + col - c.col0]
                    };
                    let m = |r: usize, n: usize| (2 * (n / 2) + n - r) % n;
                    for r in 0..h {
                        for col in 0..w {
                            let want = if o.conjugate {
                                full(s, m(r, h), m(col, w))
                            } else {
                                full(s, r, col)
                            };
                            assert_eq!(full(o, r, col), want, "{label} ({r}, {col})");
                        }
                    }
                }
                let shapes = level_shapes(&one);
                for level in 0..one.levels {
                    let groups = shapes.iter().filter(|g| g.level == level).count();
                    assert!(groups <= 4, "{label}: level {level} in {groups} groups");
                }
                assert!(
                    one.band_coefficients() < sym.band_coefficients(),
                    "{label}: {} against {}",
                    one.band_coefficients(),
                    sym.band_coefficients()
                );
            }
        }
    }
    // The fractions at the sizes the acceptance models (half-octave, K = 8, depth auto).
    for &(h, w) in &[(500usize, 1000usize), (1024, 1024)] {
        let sym = FilterBank::new(h, w, &spec(Pyramid::HalfOctave, None, Depth::Auto)).unwrap();
        let one = sym.one_sided(sym.levels);
        let per_level: Vec<String> = (0..sym.levels.min(6))
            .map(|l| {
                let r = one.level_coefficients(l) as f64 / sym.level_coefficients(l) as f64;
                format!("{r:.3}")
            })
            .collect();
        let frac = one.band_coefficients() as f64 / sym.band_coefficients() as f64;
        eprintln!("one-sided {w}×{h}: {frac:.3} of the coefficients; levels 0-5: {per_level:?}");
        assert!(frac < 0.75, "{w}×{h}: {frac}");
    }
}

/// The displacement field's band carriers (`field::band_carrier`, what its warped read
/// demodulates by) sit inside their bands: at the crop element nearest the carrier the gain is
/// at least half the band's peak, for every band of the octave bank the field uses at
/// 1000×500 and 640×40 (the real beam's size), and the carrier's radius is within a factor 1.5
/// of the band's radial centre (rad per band px).
#[test]
fn field_carriers_lie_inside_their_bands() {
    for (h, w) in [(500usize, 1000usize), (40, 640)] {
        let bank = FilterBank::new(h, w, &PyramidSpec::new(Pyramid::Octave)).unwrap();
        for b in &bank.bands {
            let c = phasemag::field::band_carrier(b);
            let (ch, cw) = (b.crop.height, b.crop.width);
            let j = (c[0] * cw as f64 / (2.0 * PI)).round() as i64 + (cw / 2) as i64;
            let i = (c[1] * ch as f64 / (2.0 * PI)).round() as i64 + (ch / 2) as i64;
            assert!(
                (0..ch as i64).contains(&i) && (0..cw as i64).contains(&j),
                "{h}×{w} level {} orientation {}: carrier {c:?} outside the crop",
                b.level,
                b.orientation
            );
            let peak = b.filter.iter().cloned().fold(0.0, f64::max);
            let at = b.filter[i as usize * cw + j as usize];
            assert!(
                at >= 0.5 * peak,
                "{h}×{w} level {} orientation {}: gain {at} at the carrier, peak {peak}",
                b.level,
                b.orientation
            );
            // The radial centre in rad per band px along the carrier's direction.
            let (ux, uy) = (c[0] / c[0].hypot(c[1]), c[1] / c[0].hypot(c[1]));
            let centre = 2.0
                * PI
                * b.centre_frequency
                * (ux * ux * (w as f64 / cw as f64).powi(2)
                    + uy * uy * (h as f64 / ch as f64).powi(2))
                .sqrt();
            let r = c[0].hypot(c[1]);
            assert!(
                r > centre / 1.5 && r < centre * 1.5,
                "{h}×{w} level {} orientation {}: carrier radius {r}, centre {centre}",
                b.level,
                b.orientation
            );
        }
    }
}
