//! GPU Wiener and TVD against CPU f64 oracles: MATLAB `wiener2` with direct window sums, and
//! ROF solved in f64 until its relative duality gap (a certificate: energy − optimum ≤ gap) is
//! ≤ 1e-8, which is stronger than a 1e-8 relative energy change.

use crate::common::{gpu, Rng};
use phasemag::denoise::{denoise_image, Denoise, DenoiseReport, Denoiser, TvdParams, WienerParams};
use phasemag::gpu::Gpu;
use phasemag::Error;

fn uniform_image(h: usize, w: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng::new(seed);
    (0..h * w).map(|_| (rng.next() + 0.5) as f32).collect()
}

/// A dark square (0.2) on a 0.8 background with exact edges.
fn square(h: usize, w: usize) -> Vec<f32> {
    let mut v = vec![0.8f32; h * w];
    for r in h / 4..3 * h / 4 {
        for c in w / 4..3 * w / 4 {
            v[r * w + c] = 0.2;
        }
    }
    v
}

fn add_noise(clean: &[f32], sigma: f64, seed: u64) -> Vec<f32> {
    let mut rng = Rng::new(seed);
    clean
        .iter()
        .map(|&x| (x as f64 + sigma * rng.normal()) as f32)
        .collect()
}

fn max_abs_diff(a: &[f32], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - y).abs())
        .fold(0.0, f64::max)
}

fn psnr(a: &[f32], clean: &[f32]) -> f64 {
    let mse = a
        .iter()
        .zip(clean)
        .map(|(x, y)| (*x as f64 - *y as f64).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (1.0 / mse).log10()
}

// ---------------------------------------------------------------------------------------------
// Wiener oracle: MATLAB wiener2 with direct window sums in f64 (filter2 'same', zero padding;
// the window covers rows r - (M-1)/2 .. r + M/2).

fn cpu_wiener(x: &[f32], h: usize, w: usize, m: usize, n: usize, noise: Option<f64>) -> Vec<f64> {
    let (br, bc) = ((m - 1) / 2, (n - 1) / 2);
    let taps = (m * n) as f64;
    let mut mean = vec![0.0; h * w];
    let mut var = vec![0.0; h * w];
    for r in 0..h {
        for c in 0..w {
            let (mut s1, mut s2) = (0.0, 0.0);
            for dr in 0..m {
                let rr = r as isize + dr as isize - br as isize;
                if rr < 0 || rr >= h as isize {
                    continue;
                }
                let row = &x[rr as usize * w..(rr as usize + 1) * w];
                for dc in 0..n {
                    let cc = c as isize + dc as isize - bc as isize;
                    if cc < 0 || cc >= w as isize {
                        continue;
                    }
                    let v = row[cc as usize] as f64;
                    s1 += v;
                    s2 += v * v;
                }
            }
            let mu = s1 / taps;
            mean[r * w + c] = mu;
            var[r * w + c] = s2 / taps - mu * mu;
        }
    }
    let nu = noise.unwrap_or_else(|| var.iter().sum::<f64>() / (h * w) as f64);
    (0..h * w)
        .map(|i| {
            let (mu, v) = (mean[i], var[i]);
            let den = v.max(nu);
            let gain = if den > 0.0 {
                (v - nu).max(0.0) / den
            } else {
                0.0
            };
            mu + gain * (x[i] as f64 - mu)
        })
        .collect()
}

fn run_wiener(gpu: &Gpu, x: &[f32], h: usize, w: usize, p: WienerParams) -> (Vec<f32>, f64) {
    let (out, rep) = denoise_image(gpu, x, h, w, &Denoise::Wiener(p)).unwrap();
    (out, rep.noise_power.unwrap())
}

#[test]
fn wiener_matches_cpu_wiener2() {
    let Some(gpu) = gpu() else { return };
    let mut worst: f64 = 0.0;
    for (k, &(h, w)) in [(64, 64), (97, 131), (500, 1000)].iter().enumerate() {
        let x = uniform_image(h, w, 11 + k as u64);
        for window in [(3, 3), (15, 15), (4, 7)] {
            let p = WienerParams {
                window,
                noise: None,
            };
            let (out, nu) = run_wiener(gpu, &x, h, w, p);
            let cpu = cpu_wiener(&x, h, w, window.0, window.1, None);
            let d = max_abs_diff(&out, &cpu);
            eprintln!(
                "wiener {h}x{w} window {}x{}: max |gpu - cpu| = {d:.3e} (noise power {nu:.6})",
                window.0, window.1
            );
            worst = worst.max(d);
            assert!(d <= 1e-4, "{h}x{w} {window:?}: {d:e}");
        }
    }
    eprintln!("wiener worst max abs diff {worst:.3e}");
}

#[test]
fn wiener_given_noise_odd_shapes_and_large_windows() {
    let Some(gpu) = gpu() else { return };
    // A structured frame (noisy square) with a given noise power; a 1-pixel window (identity);
    // windows taller / wider than the frame; a single row.
    let (h, w) = (40, 57);
    let x = add_noise(&square(h, w), 0.05, 5);
    for (window, noise) in [
        ((5, 5), Some(0.0025)),
        ((1, 1), None),
        ((2, 2), None),
        ((61, 9), None),
        ((3, 80), Some(0.01)),
    ] {
        let p = WienerParams { window, noise };
        let (out, nu) = run_wiener(gpu, &x, h, w, p);
        let cpu = cpu_wiener(&x, h, w, window.0, window.1, noise);
        let d = max_abs_diff(&out, &cpu);
        eprintln!("wiener {h}x{w} window {window:?} noise {noise:?}: max diff {d:.3e}, nu {nu}");
        assert!(d <= 1e-4, "{window:?}: {d:e}");
        if let Some(n) = noise {
            assert_eq!(nu, n);
        }
    }
    let x = uniform_image(1, 300, 8);
    let (out, _) = run_wiener(
        gpu,
        &x,
        1,
        300,
        WienerParams {
            window: (3, 5),
            noise: None,
        },
    );
    let d = max_abs_diff(&out, &cpu_wiener(&x, 1, 300, 3, 5, None));
    assert!(d <= 1e-4, "single row: {d:e}");
}

// ---------------------------------------------------------------------------------------------
// ROF oracle: min_u sum |grad u| + (lambda/2) sum (u - f)^2, forward differences, Neumann.

fn grad(u: &[f64], h: usize, w: usize, i: usize) -> (f64, f64) {
    let (r, c) = (i / w, i % w);
    let gx = if c + 1 < w { u[i + 1] - u[i] } else { 0.0 };
    let gy = if r + 1 < h { u[i + w] - u[i] } else { 0.0 };
    (gx, gy)
}

fn div(px: &[f64], py: &[f64], h: usize, w: usize) -> Vec<f64> {
    (0..h * w)
        .map(|i| {
            let (r, c) = (i / w, i % w);
            let mut d = 0.0;
            if c + 1 < w {
                d += px[i];
            }
            if c > 0 {
                d -= px[i - 1];
            }
            if r + 1 < h {
                d += py[i];
            }
            if r > 0 {
                d -= py[i - w];
            }
            d
        })
        .collect()
}

fn total_variation(u: &[f64], h: usize, w: usize) -> f64 {
    (0..h * w)
        .map(|i| {
            let (gx, gy) = grad(u, h, w, i);
            (gx * gx + gy * gy).sqrt()
        })
        .sum()
}

fn rof_energy(u: &[f64], f: &[f64], h: usize, w: usize, lambda: f64) -> f64 {
    total_variation(u, h, w)
        + 0.5 * lambda * u.iter().zip(f).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
}

/// ROF in f64 by FISTA on the dual (Beck & Teboulle's fast gradient projection) with adaptive
/// restart, until the relative duality gap is ≤ `gap_tol`. Returns (u, energy, relative gap).
fn cpu_rof(f32in: &[f32], h: usize, w: usize, lambda: f64, gap_tol: f64) -> (Vec<f64>, f64, f64) {
    let f: Vec<f64> = f32in.iter().map(|&v| v as f64).collect();
    let n = h * w;
    let (mut px, mut py) = (vec![0.0; n], vec![0.0; n]);
    let (mut rx, mut ry) = (px.clone(), py.clone());
    let mut t: f64 = 1.0;
    for k in 0..200_000 {
        let d = div(&rx, &ry, h, w);
        let v: Vec<f64> = d.iter().zip(&f).map(|(d, f)| d + lambda * f).collect();
        let (mut qx, mut qy) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            let (gx, gy) = grad(&v, h, w, i);
            let (ax, ay) = (rx[i] + gx / 8.0, ry[i] + gy / 8.0);
            let s = (ax * ax + ay * ay).sqrt().max(1.0);
            qx[i] = ax / s;
            qy[i] = ay / s;
        }
        // Restart the momentum when it points against the projected gradient step.
        let dot: f64 = (0..n)
            .map(|i| (rx[i] - qx[i]) * (qx[i] - px[i]) + (ry[i] - qy[i]) * (qy[i] - py[i]))
            .sum();
        if dot > 0.0 {
            t = 1.0;
        }
        let t2 = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
        let beta = (t - 1.0) / t2;
        for i in 0..n {
            rx[i] = qx[i] + beta * (qx[i] - px[i]);
            ry[i] = qy[i] + beta * (qy[i] - py[i]);
        }
        px = qx;
        py = qy;
        t = t2;
        if k % 50 == 49 {
            let d = div(&px, &py, h, w);
            let u: Vec<f64> = f.iter().zip(&d).map(|(f, d)| f + d / lambda).collect();
            let e = rof_energy(&u, &f, h, w, lambda);
            // Dual objective: -<f, div p> - |div p|^2 / (2 lambda), |p| <= 1.
            let dual: f64 = f
                .iter()
                .zip(&d)
                .map(|(f, d)| -f * d - d * d / (2.0 * lambda))
                .sum();
            let gap = (e - dual) / e.abs();
            if gap <= gap_tol {
                return (u, e, gap);
            }
        }
    }
    panic!("CPU ROF reference did not reach a relative duality gap of {gap_tol}");
}

fn run_tvd(gpu: &Gpu, x: &[f32], h: usize, w: usize, p: TvdParams) -> (Vec<f32>, DenoiseReport) {
    denoise_image(gpu, x, h, w, &Denoise::Tvd(p)).unwrap()
}

fn to_f64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

#[test]
fn tvd_matches_cpu_rof() {
    let Some(gpu) = gpu() else { return };
    let cases = [
        (64, 64, add_noise(&square(64, 64), 0.05, 1), 0.2),
        (97, 131, uniform_image(97, 131, 2), 0.2),
        (64, 64, add_noise(&square(64, 64), 0.05, 3), 2.0),
        (97, 131, add_noise(&square(97, 131), 0.1, 4), 10.0),
    ];
    for (h, w, f, lambda) in cases {
        let (uref, eref, gap) = cpu_rof(&f, h, w, lambda, 1e-8);
        let p = TvdParams {
            lambda,
            tol: 1e-6,
            max_iter: 20_000,
        };
        let (u, rep) = run_tvd(gpu, &f, h, w, p);
        let e = rof_energy(&to_f64(&u), &to_f64(&f), h, w, lambda);
        let rel_gap = (e - eref) / eref;
        let num: f64 = u
            .iter()
            .zip(&uref)
            .map(|(a, b)| (*a as f64 - b).powi(2))
            .sum();
        let den: f64 = uref.iter().map(|b| b * b).sum();
        let rel_l2 = (num / den).sqrt();
        eprintln!(
            "tvd {h}x{w} lambda {lambda}: {} iterations, GPU energy {e:.6} (reported {:.6}), \
             CPU {eref:.6} (duality gap {gap:.1e}), energy gap {rel_gap:.2e}, rel L2 {rel_l2:.2e}",
            rep.iterations.unwrap(),
            rep.energy.unwrap()
        );
        assert!(rel_gap.abs() <= 1e-3, "energy gap {rel_gap:e}");
        assert!(rel_l2 <= 1e-3, "rel L2 {rel_l2:e}");
    }
}

#[test]
fn tvd_large_lambda_returns_input() {
    let Some(gpu) = gpu() else { return };
    let (h, w) = (64, 80);
    let f = add_noise(&square(h, w), 0.05, 9);
    let p = TvdParams {
        lambda: 1e4,
        ..TvdParams::default()
    };
    let (u, rep) = run_tvd(gpu, &f, h, w, p);
    let d = max_abs_diff(&u, &to_f64(&f));
    eprintln!(
        "tvd lambda 1e4: max |u - f| = {d:.2e} after {} iterations",
        rep.iterations.unwrap()
    );
    assert!(d <= 1e-3, "{d:e}");
}

#[test]
fn tvd_smaller_lambda_lowers_total_variation() {
    let Some(gpu) = gpu() else { return };
    let (h, w) = (64, 64);
    let f = add_noise(&square(h, w), 0.05, 10);
    let mut last = total_variation(&to_f64(&f), h, w);
    eprintln!("tvd input TV {last:.4}");
    for lambda in [1.0, 0.5, 0.2, 0.1] {
        let p = TvdParams {
            lambda,
            tol: 1e-6,
            max_iter: 20_000,
        };
        let (u, rep) = run_tvd(gpu, &f, h, w, p);
        let tv = total_variation(&to_f64(&u), h, w);
        eprintln!(
            "tvd lambda {lambda}: TV {tv:.4} after {} iterations",
            rep.iterations.unwrap()
        );
        assert!(tv < last, "TV {tv} at lambda {lambda} is not below {last}");
        last = tv;
    }
}

#[test]
fn tvd_stops_at_max_iter_and_reports_energy() {
    let Some(gpu) = gpu() else { return };
    let (h, w) = (33, 47);
    let f = add_noise(&square(h, w), 0.05, 12);
    for max_iter in [1, 7, 23] {
        let p = TvdParams {
            lambda: 0.2,
            tol: 1e-12,
            max_iter,
        };
        let (u, rep) = run_tvd(gpu, &f, h, w, p);
        assert_eq!(rep.iterations, Some(max_iter));
        let e = rof_energy(&to_f64(&u), &to_f64(&f), h, w, 0.2);
        let reported = rep.energy.unwrap();
        assert!((reported - e).abs() <= 1e-5 * e, "{reported} vs {e}");
    }
}

#[test]
fn denoising_raises_psnr_on_a_noisy_square() {
    let Some(gpu) = gpu() else { return };
    let (h, w) = (256, 256);
    let clean = square(h, w);
    let noisy = add_noise(&clean, 0.05, 42);
    let before = psnr(&noisy, &clean);
    // Paper window 15x15; lambda = 10 suits sigma = 0.05 on [0, 1] (the paper's 0.2 washes the
    // 128-pixel square out at this size).
    for method in [
        Denoise::Wiener(WienerParams::default()),
        Denoise::Tvd(TvdParams {
            lambda: 10.0,
            ..TvdParams::default()
        }),
    ] {
        let (out, rep) = denoise_image(gpu, &noisy, h, w, &method).unwrap();
        let after = psnr(&out, &clean);
        eprintln!("{method}: PSNR {before:.2} dB -> {after:.2} dB ({rep:?})");
        assert!(after > before + 3.0, "{method}: {before} -> {after}");
    }
}

#[test]
fn none_copies_and_bound_denoiser_is_reusable() {
    let Some(gpu) = gpu() else { return };
    let (h, w) = (20, 30);
    let x = uniform_image(h, w, 3);
    let (out, rep) = denoise_image(gpu, &x, h, w, &Denoise::None).unwrap();
    assert_eq!(out, x);
    assert_eq!(rep, DenoiseReport::default());

    // Bind once, run on two frames written into the same input.
    let method = Denoise::Wiener(WienerParams {
        window: (5, 3),
        noise: None,
    });
    let dn = Denoiser::new(gpu, h, w, &method).unwrap();
    let input = gpu.buffer("in", (h * w * 4) as u64).unwrap();
    let output = gpu.buffer("out", (h * w * 4) as u64).unwrap();
    let bound = dn.bind(gpu, &input, &output).unwrap();
    for seed in [4, 5] {
        let x = uniform_image(h, w, seed);
        gpu.write(&input, 0, &x);
        bound.run(gpu).unwrap();
        let out: Vec<f32> = gpu.read(&output, 0, h * w).unwrap();
        assert!(max_abs_diff(&out, &cpu_wiener(&x, h, w, 5, 3, None)) <= 1e-4);
    }
    // A too-small buffer is a parameter error.
    let small = gpu.buffer("small", 16).unwrap();
    assert!(matches!(
        dn.bind(gpu, &small, &output),
        Err(Error::Param { .. })
    ));
}

// ---------------------------------------------------------------------------------------------
// Bad parameters: one clear line naming the parameter.

fn param_error(r: Result<(), Error>, name: &str) -> String {
    match r {
        Err(e @ Error::Param { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains(name), "{msg}");
            assert!(!msg.contains('\n'), "{msg}");
            eprintln!("{msg}");
            msg
        }
        other => panic!("expected a parameter error for {name}, got {other:?}"),
    }
}

#[test]
fn bad_parameters_are_rejected_clearly() {
    let w = |window| {
        Denoise::Wiener(WienerParams {
            window,
            noise: None,
        })
    };
    param_error(w((0, 5)).validate(), "window");
    param_error(w((5, 0)).validate(), "window");
    param_error(
        Denoise::Wiener(WienerParams {
            window: (3, 3),
            noise: Some(-1.0),
        })
        .validate(),
        "noise",
    );
    let t = |lambda, tol, max_iter| {
        Denoise::Tvd(TvdParams {
            lambda,
            tol,
            max_iter,
        })
        .validate()
    };
    param_error(t(0.0, 1e-4, 300), "lambda");
    param_error(t(-0.2, 1e-4, 300), "lambda");
    param_error(t(f64::NAN, 1e-4, 300), "lambda");
    param_error(t(0.2, 0.0, 300), "tol");
    param_error(t(0.2, -1e-4, 300), "tol");
    param_error(t(0.2, 1e-4, 0), "max-iter");
    // The CLI window parser accepts odd sizes only.
    assert_eq!(WienerParams::parse_window("15,15").unwrap(), (15, 15));
    assert_eq!(WienerParams::parse_window("7").unwrap(), (7, 7));
    assert_eq!(WienerParams::parse_window("3x5").unwrap(), (3, 5));
    for bad in ["4,7", "0", "0,3", "15,", "a,b", "1,2,3", "16"] {
        param_error(WienerParams::parse_window(bad).map(|_| ()), "window");
    }
    param_error("median".parse::<Denoise>().map(|_| ()), "denoise");
    assert_eq!("TVD".parse::<Denoise>().unwrap().name(), "tvd");
    assert_eq!("none".parse::<Denoise>().unwrap(), Denoise::None);
    // Denoiser::new validates before touching the GPU.
    if let Some(gpu) = gpu() {
        param_error(Denoiser::new(gpu, 8, 8, &w((0, 3))).map(|_| ()), "window");
        param_error(
            Denoiser::new(gpu, 0, 8, &Denoise::None).map(|_| ()),
            "frame size",
        );
        param_error(
            denoise_image(gpu, &[0.0; 5], 2, 3, &Denoise::None).map(|_| ()),
            "image",
        );
    }
}
