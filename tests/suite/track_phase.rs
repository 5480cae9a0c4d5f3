//! Phase-based tracking (GPU pyramid) on the exactly rendered synthetic square: sub-pixel
//! peak-to-peak within 0.02 px of the truth and RMS error of the history ≤ 0.02 px.

use phasemag::fft::FftEngine;
use phasemag::track::phase::{PhaseOptions, PhaseTracker};
use phasemag::track::{Roi, Tracker};
use phasemag::video::synth::{render_frame, truth, Direction, SynthParams};

fn check(direction: Direction, texture: bool) {
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let fft = FftEngine::new(g);
    let p = SynthParams {
        width: 250,
        height: 126,
        box_size: 55.0,
        p2p: 1.45,
        frames: 25,
        direction,
        texture,
        ..SynthParams::default()
    };
    let frames: Vec<_> = (0..p.frames).map(|t| render_frame(&p, p.time(t))).collect();
    let roi = Roi::new(70, 20, 110, 86);
    let mut tr = PhaseTracker::new(
        g,
        &fft,
        &frames[0],
        PhaseOptions {
            roi: Some(roi),
            ..Default::default()
        },
    )
    .unwrap();
    let tru = truth(&p);
    let (mut sq, mut got, mut want) = (0.0, Vec::new(), Vec::new());
    for (t, f) in frames.iter().enumerate() {
        let d = tr.track(f).unwrap();
        let (m, w) = match direction {
            Direction::Y => (d.dy, tru[t].3),
            _ => (d.dx, tru[t].2),
        };
        sq += (m - w).powi(2);
        got.push(m);
        want.push(w);
    }
    let rms = (sq / p.frames as f64).sqrt();
    let p2p = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    let e = (p2p(&got) - p2p(&want)).abs();
    eprintln!(
        "phase tracker {direction:?} texture={texture}: p2p error {e:.4} px, RMS {rms:.4} px"
    );
    assert!(e <= 0.02 && rms <= 0.02, "p2p error {e}, RMS {rms}");
}

#[test]
fn phase_tracker_horizontal() {
    check(Direction::X, false);
}

#[test]
fn phase_tracker_vertical() {
    check(Direction::Y, false);
}

#[test]
fn phase_tracker_textured() {
    check(Direction::X, true);
}

/// The real beam recording (sub-pixel vertical motion): KLT and phase-based histories of a ROI
/// on the beam's edges agree (TRAC ≥ 0.95).
#[test]
fn real_beam_klt_and_phase_agree() {
    use phasemag::track::klt::{KltOptions, KltTracker};
    use phasemag::video::{open, FrameSource, Limits};
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let path = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/data_showcase.cih"
    ));
    assert!(
        path.exists(),
        "test data missing: looked for {}",
        path.display()
    );
    let mut src = open(path, &Limits::default()).unwrap();
    let frames: Vec<_> = (0..src.info().frames)
        .map(|t| src.read_frame(t).unwrap())
        .collect();
    let roi = Roi::new(300, 4, 200, 24);
    let fft = FftEngine::new(g);
    let mut ph = PhaseTracker::new(
        g,
        &fft,
        &frames[0],
        PhaseOptions {
            roi: Some(roi),
            ..Default::default()
        },
    )
    .unwrap();
    let mut klt = KltTracker::new(
        &frames[0],
        KltOptions {
            roi: Some(roi),
            ..KltOptions::default()
        },
    )
    .unwrap();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for f in &frames {
        a.push(ph.track(f).unwrap().dy);
        b.push(klt.track(f).unwrap().dy);
    }
    let trac = phasemag::metrics::trac(&a, &b).unwrap();
    let p2p = |v: &[f64]| phasemag::metrics::peak_to_peak(v).unwrap();
    eprintln!(
        "data_showcase: phase p2p {:.4} px, KLT p2p {:.4} px, TRAC {trac:.4}",
        p2p(&a),
        p2p(&b)
    );
    assert!(trac >= 0.95, "TRAC {trac}");
}

/// `arg(a · conj(b))`.
fn arg(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[1] * b[0] - a[0] * b[1]).atan2(a[0] * b[0] + a[1] * b[1])
}

/// A phase wrapped into [−π, π].
fn wrap(x: f64) -> f64 {
    x - 2.0 * std::f64::consts::PI * (x / (2.0 * std::f64::consts::PI)).round()
}

/// Coefficient `i` of `v` in f64.
fn c64(v: &[[f32; 2]], i: usize) -> [f64; 2] {
    [v[i][0] as f64, v[i][1] as f64]
}

/// The two one-sided phase differences of `v` across pixel `o` (neighbours `plus` and
/// `minus` along one axis), summed: twice the band's local phase slope there, rad per band px.
fn slopes(v: &[[f32; 2]], o: usize, plus: usize, minus: usize) -> f64 {
    let c = c64(v, o);
    arg(c64(v, plus), c) + arg(c, c64(v, minus))
}

/// The normal equations' weight `|c_r| |c|`.
fn weight(cr: [f64; 2], c: [f64; 2]) -> f64 {
    ((cr[0] * cr[0] + cr[1] * cr[1]) * (c[0] * c[0] + c[1] * c[1])).sqrt()
}

/// The Lanczos kernel of `a` lobes at offset `x` (taps), not normalised.
fn lanczos(x: f64, a: f64) -> f64 {
    if x.abs() < 1e-12 {
        1.0
    } else if x.abs() < a {
        let px = std::f64::consts::PI * x;
        a * px.sin() * (px / a).sin() / (px * px)
    } else {
        0.0
    }
}

/// Add one pixel's terms to the five sums `(Σ w gx², Σ w gx gy, Σ w gy², Σ w gx r, Σ w gy r)`.
fn add_sums(acc: &mut [f64], w: f64, gx: f64, gy: f64, r: f64) {
    acc[0] += w * gx * gx;
    acc[1] += w * gx * gy;
    acc[2] += w * gy * gy;
    acc[3] += w * gx * r;
    acc[4] += w * gy * r;
}

/// The tracker's GPU kernel against a CPU f64 twin of its sums: from the same coefficients
/// (read back), the local frequency (mean of the one-sided phase differences of both frames),
/// the weight |c_r||c| and the wrapped residual phase at an estimate, summed over the ROI of
/// each band image. Tolerance: 1e-4 of the largest sum's magnitude per group (f32 sums of up
/// to thousands of terms).
#[test]
fn phase_tracker_kernel_matches_cpu() {
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let fft = FftEngine::new(g);
    let p = SynthParams {
        width: 120,
        height: 64,
        box_size: 30.0,
        p2p: 1.0,
        frames: 4,
        texture: true,
        ..SynthParams::default()
    };
    let frames: Vec<_> = (0..p.frames).map(|t| render_frame(&p, p.time(t))).collect();
    let tr = PhaseTracker::new(
        g,
        &fft,
        &frames[0],
        PhaseOptions {
            roi: Some(Roi::new(30, 10, 60, 44)),
            ..Default::default()
        },
    )
    .unwrap();
    let d = (0.3, -0.2);
    let shapes = tr.group_shapes();
    for (k, (sums, cur, re)) in tr
        .normal_equations(&frames[2], d)
        .unwrap()
        .into_iter()
        .enumerate()
    {
        let s = &shapes[k];
        let ([r0, r1, c0, c1], (sx, sy)) = tr.group_roi(k);
        let (hb, wb) = (s.height, s.width);
        let mut want = [0.0f64; 5];
        for img in 0..s.count() {
            let base = img * hb * wb;
            for i in r0..r1 {
                for j in c0..c1 {
                    let at = |ii: usize, jj: usize| base + ii * wb + jj;
                    let (jp, jm) = (at(i, (j + 1) % wb), at(i, (j + wb - 1) % wb));
                    let (ip, im) = (at((i + 1) % hb, j), at((i + hb - 1) % hb, j));
                    let o = at(i, j);
                    let (cr, c) = (c64(&re, o), c64(&cur, o));
                    let gx = 0.25 * sx * (slopes(&re, o, jp, jm) + slopes(&cur, o, jp, jm));
                    let gy = 0.25 * sy * (slopes(&re, o, ip, im) + slopes(&cur, o, ip, im));
                    let w = weight(cr, c);
                    let r = wrap(arg(c, cr) + gx * d.0 + gy * d.1);
                    add_sums(&mut want, w, gx, gy, r);
                }
            }
        }
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-30);
        for q in 0..5 {
            let e = (sums[q] - want[q]).abs() / scale;
            assert!(
                e <= 1e-4,
                "group {k} sum {q}: GPU {} vs CPU {} ({e:.2e})",
                sums[q],
                want[q]
            );
        }
    }
}

/// The displacement field's kernels (`shaders/phase_grad.wgsl`, the two images' phase slopes,
/// then `shaders/phase_field.wgsl`) against a CPU f64 twin of the seven sums per (point, band
/// image; the last, `Σ w r²`, gives the fit residual), on seeded random coefficients, plain and warped (the current band read at the
/// window moved by the estimate, by Lanczos interpolation of the band demodulated by its
/// carrier, modulo the size). Points lie near the
/// borders too (the window is clamped), estimates span several band pixels. Tolerance: 1e-4
/// of the largest magnitude of each sum over the items (f32 sums of ≤ 64 terms).
#[test]
fn field_kernel_matches_cpu() {
    use phasemag::field::{
        kernel_source, slopes_kernel_source, FieldParams, LANCZOS_LOBES, PREDICTOR_LOBES,
    };
    use phasemag::gpu::Batch;
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let (hb, wb, count) = (24usize, 32usize, 2usize);
    let mut rng = crate::common::Rng::new(5);
    let mut random = |n: usize| -> Vec<[f32; 2]> {
        (0..n)
            .map(|_| {
                let (a, p) = (
                    0.2 + rng.next() + 0.5,
                    2.0 * std::f64::consts::PI * rng.next(),
                );
                [(a * p.cos()) as f32, (a * p.sin()) as f32]
            })
            .collect()
    };
    let coef = random(hb * wb * count);
    let refc = random(hb * wb * count);
    // Frame px; band px = frame px · (sx, sy) = / 2.
    let pts: Vec<[f32; 4]> = vec![
        [30.0, 20.0, 0.3, -0.2],
        [1.0, 2.0, 2.6, 1.4],
        [62.5, 46.0, -3.1, 4.2],
        [17.2, 40.7, -0.9, -2.6],
        [45.0, 9.0, 5.5, 0.1],
        // Whole band pixels (f = 0: the read is the pixel itself).
        [20.0, 30.0, 2.0, -4.0],
        [33.0, 14.0, 0.0, 0.0],
    ];
    // One carrier per band image, rad per band px.
    let carriers: Vec<[f32; 2]> = vec![[1.3, -0.4], [-0.2, 2.1]];
    let fp = FieldParams {
        hb: hb as u32,
        wb: wb as u32,
        count: count as u32,
        npts: pts.len() as u32,
        sx: 0.5,
        sy: 0.5,
        rx: 3.0,
        ry: 2.5,
    };
    for (warped, lobes) in [
        (false, LANCZOS_LOBES),
        (true, LANCZOS_LOBES),
        (true, PREDICTOR_LOBES),
    ] {
        let kernel = g.kernel_from(&kernel_source(warped, lobes)).unwrap();
        let bc = g.buffer_from("coef", &coef).unwrap();
        let br = g.buffer_from("refc", &refc).unwrap();
        let bp = g.buffer_from("pts", &pts).unwrap();
        let bk = g.buffer_from("carriers", &carriers).unwrap();
        let bs = g
            .buffer("sums", (pts.len() * count * 7 * 4) as u64)
            .unwrap();
        let bf = g.buffer_from("fp", &[fp]).unwrap();
        let slope_kernel = g.kernel_from(&slopes_kernel_source()).unwrap();
        let sc = g.buffer("slopes", (coef.len() * 8) as u64).unwrap();
        let sr = g.buffer("ref slopes", (refc.len() * 8) as u64).unwrap();
        let bind = g
            .bind_named(
                &kernel,
                &[
                    ("coef", (&bc).into()),
                    ("refc", (&br).into()),
                    ("slopes", (&sc).into()),
                    ("ref_slopes", (&sr).into()),
                    ("pts", (&bp).into()),
                    ("carriers", (&bk).into()),
                    ("sums", (&bs).into()),
                    ("fp", (&bf).into()),
                ],
            )
            .unwrap();
        let (grid, _) = g.grid((pts.len() * count).div_ceil(64) as u64).unwrap();
        let (sgrid, _) = g.grid(coef.len().div_ceil(64) as u64).unwrap();
        let slope_binds: Vec<_> = [(&bc, &sc), (&br, &sr)]
            .into_iter()
            .map(|(src, dst)| {
                g.bind_named(
                    &slope_kernel,
                    &[
                        ("src", src.into()),
                        ("slopes", dst.into()),
                        ("fp", (&bf).into()),
                    ],
                )
                .unwrap()
            })
            .collect();
        let mut b = Batch::new();
        for sb in &slope_binds {
            b.dispatch(&slope_kernel, sb, sgrid);
        }
        b.dispatch(&kernel, &bind, grid);
        g.submit(&b);
        let got: Vec<f32> = g.read(&bs, 0, pts.len() * count * 7).unwrap();
        let (sx, sy) = (fp.sx as f64, fp.sy as f64);
        let (rx, ry) = (fp.rx as f64, fp.ry as f64);
        let mut want = vec![[0.0f64; 7]; pts.len() * count];
        for (p, pt) in pts.iter().enumerate() {
            let (cx, cy) = (pt[0] as f64 * sx, pt[1] as f64 * sy);
            let clampi = |lo: f64, hi: f64, n: usize| -> (usize, usize) {
                let a = lo.floor().clamp(0.0, (n - 1) as f64) as usize;
                let b = hi.ceil().clamp((a + 1) as f64, n as f64) as usize;
                (a, b)
            };
            let (i0, i1) = clampi(cy - ry, cy + ry, hb);
            let (j0, j1) = clampi(cx - rx, cx + rx, wb);
            let db = (pt[2] as f64 * sx, pt[3] as f64 * sy);
            for img in 0..count {
                let base = img * hb * wb;
                let at = |i: i64, j: i64| {
                    base + i.rem_euclid(hb as i64) as usize * wb + j.rem_euclid(wb as i64) as usize
                };
                let acc = &mut want[p * count + img];
                for i in i0 as i64..i1 as i64 {
                    for j in j0 as i64..j1 as i64 {
                        let o = at(i, j);
                        let cr = c64(&refc, o);
                        // The current image's pixel nearest to where it is read.
                        let (ci, cj) = if warped {
                            (
                                (i as f64 + db.1).round() as i64,
                                (j as f64 + db.0).round() as i64,
                            )
                        } else {
                            (i, j)
                        };
                        let oc = at(ci, cj);
                        let (cgx, cgy) = (
                            slopes(&coef, oc, at(ci, cj + 1), at(ci, cj - 1)),
                            slopes(&coef, oc, at(ci + 1, cj), at(ci - 1, cj)),
                        );
                        let gx = 0.25 * sx * (slopes(&refc, o, at(i, j + 1), at(i, j - 1)) + cgx);
                        let gy = 0.25 * sy * (slopes(&refc, o, at(i + 1, j), at(i - 1, j)) + cgy);
                        let (c, r) = if warped {
                            // The current band at (j, i) + d: Lanczos taps of the band
                            // demodulated by its carrier.
                            let (qx, qy) = (j as f64 + db.0, i as f64 + db.1);
                            let (x0, y0) = (qx.floor(), qy.floor());
                            let (fx, fy) = (qx - x0, qy - y0);
                            let k = carriers[img];
                            let offsets = 1 - lobes as i64..=lobes as i64;
                            let l = |x: f64| lanczos(x, lobes as f64);
                            let nx: f64 = offsets.clone().map(|a| l(fx - a as f64)).sum();
                            let ny: f64 = offsets.clone().map(|b| l(fy - b as f64)).sum();
                            let mut sum = [0.0f64; 2];
                            for b in offsets.clone() {
                                for a in offsets.clone() {
                                    let tap = c64(&coef, at(y0 as i64 + b, x0 as i64 + a));
                                    let (ex, ey) = (fx - a as f64, fy - b as f64);
                                    let ph = k[0] as f64 * ex + k[1] as f64 * ey;
                                    let w = l(ex) * l(ey) / (nx * ny);
                                    let (s, co) = ph.sin_cos();
                                    sum[0] += w * (tap[0] * co - tap[1] * s);
                                    sum[1] += w * (tap[0] * s + tap[1] * co);
                                }
                            }
                            (sum, wrap(arg(sum, cr)))
                        } else {
                            let c = c64(&coef, o);
                            (c, wrap(arg(c, cr) + gx * pt[2] as f64 + gy * pt[3] as f64))
                        };
                        let w = weight(cr, c);
                        add_sums(acc, w, gx, gy, r);
                        acc[5] += w;
                        acc[6] += w * r * r;
                    }
                }
            }
        }
        for q in 0..7 {
            let scale = want
                .iter()
                .fold(0.0f64, |m, v| m.max(v[q].abs()))
                .max(1e-30);
            for (k, w) in want.iter().enumerate() {
                let e = (got[k * 7 + q] as f64 - w[q]).abs() / scale;
                assert!(
                    e <= 1e-4,
                    "warped {warped} ({lobes} lobes), item {k} sum {q}: GPU {} vs CPU {} ({e:.2e})",
                    got[k * 7 + q],
                    w[q]
                );
            }
        }
    }
}

/// The field's band carriers (`field::band_carrier`, from the filters' crops) against what the
/// GPU pyramid puts out: on a plane wave, every band that responds has its phase increasing
/// along its carrier (the mean phase step between neighbouring band pixels, rad per band px,
/// within 60° of the carrier's direction). A carrier of the wrong sign or axis would demodulate
/// the warped read to twice the band's frequency.
#[test]
fn field_carriers_follow_the_pyramids_phase() {
    use phasemag::frame::Frame;
    use phasemag::pyramid::{Pyramid, PyramidSpec};
    use phasemag::track::phase::PhaseMeter;
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let fft = FftEngine::new(g);
    let (h, w) = (96usize, 128usize);
    let meter = PhaseMeter::new(g, &fft, h, w, &PyramidSpec::new(Pyramid::Octave)).unwrap();
    // Two waves, periodic in the frame: near level 1 (π/4, π/8 rad per px) and level 2.
    let waves = [(16.0, 6.0), (-4.0, 6.0)];
    let pi2 = 2.0 * std::f64::consts::PI;
    let data: Vec<f32> = (0..h * w)
        .map(|k| {
            let (y, x) = ((k / w) as f64, (k % w) as f64);
            let v: f64 = waves
                .iter()
                .map(|&(kx, ky)| (pi2 * (kx * x / w as f64 + ky * y / h as f64)).cos())
                .sum();
            (0.5 + 0.2 * v) as f32
        })
        .collect();
    meter.build(g, &Frame::grey(w, h, data));
    let pyr = meter.pyramid();
    let mut checked = 0;
    for (k, shape) in pyr.shapes().into_iter().enumerate() {
        let (hb, wb) = (shape.height, shape.width);
        let c: Vec<[f32; 2]> = g
            .read(pyr.coefficients(k), 0, shape.coefficients())
            .unwrap();
        let energy: Vec<f64> = (0..shape.count())
            .map(|b| {
                c[b * hb * wb..(b + 1) * hb * wb]
                    .iter()
                    .map(|v| (v[0] as f64).powi(2) + (v[1] as f64).powi(2))
                    .sum::<f64>()
            })
            .collect();
        let top = energy.iter().cloned().fold(0.0, f64::max);
        for (b, &band) in shape.bands.iter().enumerate() {
            if top == 0.0 || energy[b] < 0.2 * top || energy[b] < 1e-6 * (hb * wb) as f64 {
                continue;
            }
            // Σ c(i, j+1) conj c(i, j) and the same down the rows: their arguments are the
            // amplitude-weighted mean phase steps.
            let (mut sx, mut sy) = ([0.0f64; 2], [0.0f64; 2]);
            let at = |i: usize, j: usize| {
                let v = c[b * hb * wb + (i % hb) * wb + (j % wb)];
                [v[0] as f64, v[1] as f64]
            };
            for i in 0..hb {
                for j in 0..wb {
                    let (o, r, d) = (at(i, j), at(i, j + 1), at(i + 1, j));
                    sx[0] += r[0] * o[0] + r[1] * o[1];
                    sx[1] += r[1] * o[0] - r[0] * o[1];
                    sy[0] += d[0] * o[0] + d[1] * o[1];
                    sy[1] += d[1] * o[0] - d[0] * o[1];
                }
            }
            let step = [sx[1].atan2(sx[0]), sy[1].atan2(sy[0])];
            let carrier = phasemag::field::band_carrier(&meter.bank().bands[band]);
            let cos = (step[0] * carrier[0] + step[1] * carrier[1])
                / (step[0].hypot(step[1]) * carrier[0].hypot(carrier[1]));
            assert!(
                cos > 0.5,
                "group {k} band {band}: phase step {step:?} rad per band px, carrier {carrier:?}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 4, "only {checked} bands responded");
}

/// The field's level rule reads each level's wavelength from the bank: the octave bank's are
/// `4 · 2^L` px (the rule's old constant) to 1 %, and every bank's grow from level to level.
#[test]
fn level_wavelengths_are_the_banks() {
    use phasemag::pyramid::{FilterBank, Pyramid, PyramidSpec};
    let bank = FilterBank::new(500, 1000, &PyramidSpec::new(Pyramid::Octave)).unwrap();
    let wl = phasemag::field::level_wavelengths(&bank);
    assert_eq!(wl.len(), bank.levels);
    for (l, &v) in wl.iter().enumerate() {
        let want = 4.0 * (1u64 << l) as f64;
        assert!(
            (v / want - 1.0).abs() < 0.01,
            "level {l}: {v} px against {want}"
        );
    }
    for kind in [Pyramid::HalfOctave, Pyramid::SmoothHalfOctave] {
        let bank = FilterBank::new(150, 300, &PyramidSpec::new(kind)).unwrap();
        let wl = phasemag::field::level_wavelengths(&bank);
        assert!(wl.windows(2).all(|p| p[1] > p[0]), "{kind:?}: {wl:?}");
    }
}

/// A meter that builds only some levels (`PhaseMeter::with_levels`, what the field measures
/// with once it has chosen its level) gives those levels' coefficients exactly as the full
/// meter does, and refuses a level the bank does not have.
#[test]
fn a_meter_of_some_levels_equals_the_full_one_there() {
    use phasemag::frame::Frame;
    use phasemag::pyramid::{Pyramid, PyramidSpec};
    use phasemag::track::phase::PhaseMeter;
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let fft = FftEngine::new(g);
    let (h, w) = (96usize, 128usize);
    let spec = PyramidSpec::new(Pyramid::Octave);
    let full = PhaseMeter::new(g, &fft, h, w, &spec).unwrap();
    let keep = [1usize, 2];
    let some = PhaseMeter::with_levels(g, &fft, full.bank().clone(), &keep).unwrap();
    let mut rng = crate::common::Rng::new(17);
    let frame = Frame::grey(w, h, (0..h * w).map(|_| rng.next() as f32).collect());
    full.build(g, &frame);
    some.build(g, &frame);
    let shapes = some.pyramid().shapes();
    assert!(shapes.iter().all(|s| keep.contains(&s.level)));
    assert_eq!(
        shapes.len(),
        full.pyramid()
            .shapes()
            .iter()
            .filter(|s| keep.contains(&s.level))
            .count()
    );
    for (i, s) in shapes.iter().enumerate() {
        let j = full
            .pyramid()
            .shapes()
            .iter()
            .position(|f| f.level == s.level && f.bands == s.bands)
            .expect("the same group in the full meter");
        let a: Vec<[f32; 2]> = g
            .read(some.pyramid().coefficients(i), 0, s.coefficients())
            .unwrap();
        let b: Vec<[f32; 2]> = g
            .read(full.pyramid().coefficients(j), 0, s.coefficients())
            .unwrap();
        assert_eq!(a, b, "level {}", s.level);
    }
    assert!(PhaseMeter::with_levels(g, &fft, full.bank().clone(), &[99]).is_err());
}

/// `field::residual` against the residual evaluated pixel by pixel: seeded pixels with weights
/// `w`, slopes `g` and residual phases `r`; the solution `δ = −M⁻¹ b` of the normal equations
/// leaves `Σ w (r + g·δ)² / Σ w`, which the closed form must equal (1e-9 relative). And the
/// physics: a window whose weight is a fraction `f` at a motion `Δ` px from the rest's, slopes
/// along x only, leaves `f (1 − f) (g Δ)²`; one motion (f = 0 or 1) leaves 0. A window without
/// weight leaves 0, one with a non-finite sum an infinite residual.
#[test]
fn field_residual_is_the_fits() {
    use phasemag::field::residual;
    let mut rng = crate::common::Rng::new(11);
    for _ in 0..20 {
        let px: Vec<[f64; 4]> = (0..40)
            .map(|_| {
                // Rng::next is uniform on [−0.5, 0.5).
                [
                    0.6 + rng.next(),
                    2.0 * rng.next(),
                    2.0 * rng.next(),
                    1.2 * rng.next(),
                ]
            })
            .collect();
        let mut m = [0.0f64; 7];
        for &[w, gx, gy, r] in &px {
            let mut acc = [0.0f64; 5];
            add_sums(&mut acc, w, gx, gy, r);
            for q in 0..5 {
                m[q] += acc[q];
            }
            m[5] += w;
            m[6] += w * r * r;
        }
        let ridge = 1e-6 * (m[0] + m[2]);
        let (a, b, c) = (m[0] + ridge, m[1], m[2] + ridge);
        let det = a * c - b * b;
        let dx = -(c * m[3] - b * m[4]) / det;
        let dy = -(a * m[4] - b * m[3]) / det;
        let direct: f64 = px
            .iter()
            .map(|&[w, gx, gy, r]| w * (r + gx * dx + gy * dy).powi(2))
            .sum::<f64>()
            / m[5];
        // The ridge's own term, ridge·|δ|², is what the closed form leaves out.
        let direct = direct + ridge * (dx * dx + dy * dy) / m[5];
        let got = residual(m);
        assert!(
            (got - direct).abs() <= 1e-9 * direct.max(1e-12),
            "closed form {got} vs direct {direct}"
        );
    }
    // Two motions: fraction f of the weight moved by Δ against the rest, at the estimate 0.
    let (g, delta) = (0.4, 1.5);
    // f = 1 moves every pixel: one motion again, which the fit explains whole.
    for f in [0.0, 0.1, 0.25, 0.5, 0.9, 1.0] {
        let mut m = [0.0f64; 7];
        for (w, d) in [(f, delta), (1.0 - f, 0.0)] {
            // r = g · d: the phase the window's pixels moved by d show at the estimate 0.
            let r = g * d;
            m[0] += w * g * g;
            m[3] += w * g * r;
            m[5] += w;
            m[6] += w * r * r;
            // A weak y structure keeps the system well-posed.
            m[2] += 1e-3 * w;
        }
        let want = f * (1.0 - f) * (g * delta).powi(2);
        let got = residual(m);
        assert!((got - want).abs() < 1e-6, "f {f}: residual {got} vs {want}");
    }
    assert_eq!(residual([0.0; 7]), 0.0);
    let mut bad = [1.0, 0.0, 1.0, 0.1, 0.1, 1.0, 0.5];
    bad[3] = f64::NAN;
    assert_eq!(residual(bad), f64::INFINITY);
}
