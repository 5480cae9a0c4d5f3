//! `phasemag modes`: Welch and EFDD against analytic cases, the cantilever synthetic end to end
//! (frequencies, shapes, damping, the files), the real beam, and bad input.

use std::path::Path;

use assert_cmd::Command;
use phasemag::modes::{self, fdd, spectrum, uff, ModesParams};
use phasemag::observe::Quiet;
use phasemag::video::cantilever::{Cantilever, CantileverParams};
use rustfft::num_complex::Complex64;

use crate::common::gpu;

fn pm() -> Command {
    Command::cargo_bin("phasemag").unwrap()
}

#[test]
fn welch_density_integrates_to_the_variance_of_a_sine() {
    // A sine of amplitude A has variance A²/2; ∫ S df over the lines equals it (Parseval for the
    // Hann-windowed, density-scaled periodogram), within the leakage of a line between bins.
    let (n, fs, a, f) = (128, 100.0, 0.7, 17.3);
    let mut rng = crate::common::Rng::new(3);
    let x: Vec<f64> = (0..4096)
        .map(|k| a * (2.0 * std::f64::consts::PI * f * k as f64 / fs).sin() + 1e-3 * rng.normal())
        .collect();
    let mut xf = spectrum::SegmentTransform::new(n);
    let k = spectrum::segment_count(x.len(), n);
    assert_eq!(k, (4096 - 128) / 64 + 1);
    let mut s = vec![0.0; n / 2 + 1];
    for j in 0..k {
        for (acc, z) in s.iter_mut().zip(xf.spectrum(&x[j * 64..j * 64 + n])) {
            *acc += z.norm_sqr();
        }
    }
    let u = xf.window_power();
    let df = fs / n as f64;
    let total: f64 = s
        .iter()
        .enumerate()
        .map(|(l, v)| v * spectrum::density_scale(l, n, fs, u) / k as f64 * df)
        .sum();
    assert!((total / (a * a / 2.0) - 1.0).abs() < 1e-3, "{total}");
    // From line 2, as `modes` analyses by default (line 1 holds the segments' residual trend).
    let pk = spectrum::find_peaks(&s, 2, n / 2 + 1, df, 10.0, 2);
    assert_eq!(pk.len(), 1, "{pk:?}");
    assert!((pk[0].frequency_hz - f).abs() < 0.2 * df, "{:?}", pk[0]);
    assert_eq!(spectrum::default_segment(2000), 256);
    assert_eq!(spectrum::default_segment(75), 64);
    assert_eq!(spectrum::default_segment(300), 64);
    assert_eq!(spectrum::default_segment(600), 128);
    assert_eq!(spectrum::default_segment(40), 8);
    assert_eq!(spectrum::default_segment(100_000), 512);
}

/// The summed power of `q`'s Hann segments of `n` samples at 50 % overlap (Welch, unscaled).
fn welch_power(q: &[f64], n: usize) -> Vec<f64> {
    let mut xf = spectrum::SegmentTransform::new(n);
    let mut s = vec![0.0; n / 2 + 1];
    for j in 0..spectrum::segment_count(q.len(), n) {
        for (acc, z) in s.iter_mut().zip(xf.spectrum(&q[j * n / 2..j * n / 2 + n])) {
            *acc += z.norm_sqr();
        }
    }
    s
}

/// The singular vector of a single channel.
fn one_channel() -> Vec<Complex64> {
    vec![Complex64::new(1.0, 0.0)]
}

#[test]
fn efdd_of_a_single_oscillator_recovers_frequency_and_damping() {
    // One channel: the modal coordinate of the synthetic alone (an exact SDOF response to
    // white noise), 16,000 samples, segments of 512.
    let mut p = CantileverParams {
        frames: 16_000,
        ..Default::default()
    };
    p.modes.truncate(1);
    p.modes[0].frequency_hz = 21.3;
    let src = Cantilever::new(p.clone()).unwrap();
    let q: Vec<f64> = (0..p.frames).map(|k| src.coordinate(0, k)).collect();
    let n = 512;
    let s = welch_power(&q, n);
    let one = one_channel();
    let u = |_: usize| -> Option<&[Complex64]> { Some(&one) };
    let pk = spectrum::find_peaks(&s, 2, n / 2 + 1, p.fps / n as f64, 10.0, 2);
    let fit = fdd::efdd(&s, None, &u, pk[0].line, n, p.fps);
    let z = fit.damping_ratio.unwrap();
    assert!((fit.frequency_hz / 21.3 - 1.0).abs() < 0.003, "{fit:?}");
    assert!((z / 0.02 - 1.0).abs() < 0.25, "{fit:?}");
    // The frequency-domain fit of the same bell: 160 s hold ζωT = 428 decay constants, so its
    // least spread is 4.8 % (`damping_spread_bound`); allow three of them.
    let bound = fdd::damping_spread_bound(0.02, 21.3, p.frames as f64 / p.fps);
    assert!((bound - 0.048).abs() < 0.001, "{bound}");
    let sdof = fdd::sdof_fit(&s, pk[0].line, fit.bell, (1, n / 2), n, p.fps).unwrap();
    eprintln!("single oscillator: EFDD {fit:?}, fit {sdof:?}");
    assert!((sdof.frequency_hz / 21.3 - 1.0).abs() < 0.003, "{sdof:?}");
    assert!(
        (sdof.damping_ratio / 0.02 - 1.0).abs() < 3.0 * bound,
        "{sdof:?}"
    );
}

/// The damping estimators over 40 seeds of the synthetic's exact modal coordinates (2,000
/// samples at 100 Hz, segments of 256, 2 % at 15.3 / 27.5 / 41.1 Hz). Measured: the bell fit
/// 1.94 ± 0.38, 2.01 ± 0.44, 1.86 ± 0.34 % (within 25 % in 31, 31, 34 of 40), EFDD's log
/// decrement 1.99 ± 0.69, 2.07 ± 0.52, 2.01 ± 0.34 % (19, 25, 35 of 40); the least spread
/// `1/√(ζωT)` is ± 0.32, 0.24, 0.20 %. So the fit is the better estimate where the bell spans
/// a line or two (the lower modes) and no worse above, and within twice the bound.
#[test]
fn damping_fit_spread_over_seeds() {
    let n = 256;
    let seeds = 40;
    let base = CantileverParams::default();
    let mut fits = vec![Vec::new(); base.modes.len()];
    let mut decs = vec![Vec::new(); base.modes.len()];
    for seed in 0..seeds {
        let p = CantileverParams {
            seed,
            ..base.clone()
        };
        let src = Cantilever::new(p.clone()).unwrap();
        let df = p.fps / n as f64;
        for (m, mode) in p.modes.iter().enumerate() {
            let q: Vec<f64> = (0..p.frames).map(|k| src.coordinate(m, k)).collect();
            let s = welch_power(&q, n);
            let one = one_channel();
            let u = |_: usize| -> Option<&[Complex64]> { Some(&one) };
            let l0 = (mode.frequency_hz / df).round() as usize;
            let peak = (l0 - 2..=l0 + 2)
                .max_by(|&a, &b| s[a].total_cmp(&s[b]))
                .unwrap();
            let e = fdd::efdd(&s, None, &u, peak, n, p.fps);
            let f = fdd::sdof_fit(&s, peak, e.bell, (1, n / 2), n, p.fps).unwrap();
            fits[m].push(f.damping_ratio);
            decs[m].push(e.damping_ratio.unwrap_or(f64::NAN));
        }
    }
    let stats = |v: &[f64]| {
        let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
        let within = v.iter().filter(|x| (*x / 0.02 - 1.0).abs() <= 0.25).count();
        (mean, sd, within)
    };
    let mut total = (0.0, 0.0);
    for (m, mode) in base.modes.iter().enumerate() {
        let (fm, fs, fw) = stats(&fits[m]);
        let (dm, ds, dw) = stats(&decs[m]);
        let bound =
            fdd::damping_spread_bound(0.02, mode.frequency_hz, base.frames as f64 / base.fps);
        eprintln!(
            "{} Hz: fit {:.3} ± {:.3} % ({fw}/{seeds} within 25 %), log decrement {:.3} ± {:.3} % ({dw}/{seeds}), least spread ± {:.3} %",
            mode.frequency_hz,
            100.0 * fm,
            100.0 * fs,
            100.0 * dm,
            100.0 * ds,
            100.0 * 0.02 * bound
        );
        let rms = |v: &[f64]| {
            let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            (v.iter().map(|x| (x - 0.02).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
        };
        let (fr, dr) = (rms(&fits[m]), rms(&decs[m]));
        total.0 += fr * fr;
        total.1 += dr * dr;
        assert!((fm / 0.02 - 1.0).abs() < 0.1, "fit mean {fm}");
        assert!(
            fr < 1.1 * dr,
            "fit RMS error {fr} against the log decrement's {dr}"
        );
        assert!(
            fs < 2.0 * 0.02 * bound,
            "fit spread {fs} against the bound {}",
            0.02 * bound
        );
        eprintln!(
            "  RMS error: fit {:.3} %, log decrement {:.3} %",
            100.0 * fr,
            100.0 * dr
        );
    }
    // Over the three modes the fit's squared error is well below the log decrement's.
    assert!(total.0 < 0.7 * total.1, "{total:?}");
}

/// The bell fit on the expected Welch density of an oscillator computed another way: the
/// continuous displacement density `1/((ω_n² − ω²)² + (2ζω_nω)²)` integrated against the Hann
/// window's spectral power `|W(f − ν)|²` on a fine grid (the fit itself goes through the
/// autocorrelation), plus a white floor. Noise-free, so the fit recovers ζ and f_n to within
/// the integration's error; at 2 %, 1 % and 5 % damping (half-widths of 0.8, 0.4 and 2 lines).
#[test]
fn sdof_fit_recovers_an_exact_leaky_bell() {
    let (n, fs) = (256usize, 100.0);
    let df = fs / n as f64;
    let w = spectrum::hann(n);
    let power = |f: f64| -> f64 {
        // |Σ w_k e^{−2πi f k / fs}|².
        let (mut re, mut im) = (0.0, 0.0);
        for (k, wk) in w.iter().enumerate() {
            let a = -2.0 * std::f64::consts::PI * f * k as f64 / fs;
            re += wk * a.cos();
            im += wk * a.sin();
        }
        re * re + im * im
    };
    // |W|² on ±24 lines, 200 points per line.
    let kernel: Vec<f64> = (0..=48 * 200)
        .map(|j| power((j as f64 - 4800.0) / 200.0 * df))
        .collect();
    for (f0, z0) in [(15.3, 0.02), (27.5, 0.01), (41.1, 0.05)] {
        let wn = 2.0 * std::f64::consts::PI * f0;
        let density = |f: f64| {
            let w = 2.0 * std::f64::consts::PI * f;
            1.0 / ((wn * wn - w * w).powi(2) + (2.0 * z0 * wn * w).powi(2))
        };
        let lines = n / 2 + 1;
        let mut s = vec![0.0; lines];
        for (l, v) in s.iter_mut().enumerate().skip(1) {
            // The sampled motion's density is the continuous one's periodic sum (aliases).
            let fl = l as f64 * df;
            let mut acc = 0.0;
            for (j, k) in kernel.iter().enumerate() {
                let nu = fl - (j as f64 - 4800.0) / 200.0 * df;
                acc += k * (-3..=3).map(|a| density(nu + a as f64 * fs)).sum::<f64>();
            }
            *v = acc;
        }
        let peak_val = s.iter().cloned().fold(0.0, f64::max);
        for v in s.iter_mut().skip(1) {
            *v += 0.01 * peak_val;
        }
        let peak = (1..lines).max_by(|&a, &b| s[a].total_cmp(&s[b])).unwrap();
        let fit = fdd::sdof_fit(&s, peak, (peak, peak), (1, lines - 1), n, fs).unwrap();
        eprintln!(
            "exact bell {f0} Hz, ζ {z0}: {:e} Hz off, ζ {:.9}",
            fit.frequency_hz - f0,
            fit.damping_ratio
        );
        assert!((fit.frequency_hz / f0 - 1.0).abs() < 1e-3, "{fit:?}");
        // Measured ≤ 0.06 %.
        assert!((fit.damping_ratio / z0 - 1.0).abs() < 0.005, "{fit:?}");
    }
}

/// Every file the analysis writes, checked for shape and content.
fn check_outputs(dir: &Path, r: &modes::ModesResult) {
    for f in [
        "points.csv",
        "displacements.npy",
        "spectrum.csv",
        "bands.csv",
        "modes.csv",
        "shapes.csv",
        "svd.png",
        "report.html",
        "geometry.uff",
        "displacements.uff",
        "spectra.uff",
        "modes.uff",
        "summary.json",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let npy = std::fs::read(dir.join("displacements.npy")).unwrap();
    let header = uff::npy_header(&[r.frames, r.measured.len(), 2]);
    assert_eq!(&npy[..header.len()], &header[..]);
    assert_eq!(
        npy.len(),
        header.len() + r.frames * r.measured.len() * 2 * 4
    );
    assert_eq!(header.len() % 64, 0);
    let shapes = std::fs::read_to_string(dir.join("shapes.csv")).unwrap();
    assert!(shapes.starts_with("mode,point,x_px,y_px,dx_re,dx_im,dy_re,dy_im\n"));
    assert_eq!(shapes.lines().count(), 1 + r.modes.len() * r.measured.len());
    let modes_csv = std::fs::read_to_string(dir.join("modes.csv")).unwrap();
    assert!(
        modes_csv.starts_with(
            "mode,frequency_hz,damping_ratio,damping_half_power,mac_max_other,damping_log_decrement,damping_rel_sd_bound\n"
        )
    );
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(
        !html.contains("src=\"mode_") && html.contains("data:image/png;base64,"),
        "report.html must embed its figures"
    );
    for m in &r.modes {
        assert!(dir.join(format!("mode_{}.png", m.mode)).is_file());
        let gif = std::fs::read(dir.join(format!("mode_{}.gif", m.mode))).unwrap();
        assert_eq!(&gif[..6], b"GIF89a");
        image::load_from_memory(&std::fs::read(dir.join(format!("mode_{}.png", m.mode))).unwrap())
            .unwrap();
    }
    let uff58 = std::fs::read(dir.join("displacements.uff")).unwrap();
    assert_eq!(&uff58[..14], b"    -1\n    58b");
    // Each 58b record: 13 header lines, then frames × 4 bytes, then "    -1\n".
    let records = r.measured.len() * 2;
    let header_len = {
        let mut n = 0;
        let mut lines = 0;
        while lines < 13 {
            if uff58[n] == b'\n' {
                lines += 1;
            }
            n += 1;
        }
        n
    };
    assert_eq!(uff58.len(), records * (header_len + r.frames * 4 + 7));
}

#[test]
fn cantilever_modes_match_the_truth() {
    let Some(gpu) = gpu() else { return };
    let p = CantileverParams::default();
    let mut src = Cantilever::new(p.clone()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("modes");
    let t = std::time::Instant::now();
    let r = modes::run_modes(
        gpu,
        &mut src,
        "cantilever",
        &out,
        &ModesParams::default(),
        &Quiet,
    )
    .unwrap();
    eprintln!("{r}\n({:.1} s)", t.elapsed().as_secs_f64());
    assert_eq!(r.segment, 256);
    assert_eq!(
        r.modes.len(),
        p.modes.len(),
        "no more and no fewer modes than the clip has: {r}"
    );
    check_outputs(&out, &r);
    browser_check(&out.join("report.html"), &dir.path().join("report.png"));
    let (yc, half) = (p.height as f64 / 2.0, src.thickness() / 2.0);
    let (x0, len) = src.span();
    for (m, truth) in r.modes.iter().zip(&p.modes) {
        let ef = (m.frequency_hz - truth.frequency_hz).abs() / truth.frequency_hz;
        let z = m.damping_ratio.unwrap_or(f64::NAN);
        // On the bar (points whose window lies on it): the y part is φ, the x part 0.
        let mut est = Vec::new();
        let mut tru = Vec::new();
        for (q, s) in m.shape.iter().enumerate() {
            let pt = &r.points[r.measured[q]];
            if (pt.y - yc).abs() < half && pt.x >= x0 + 8.0 && pt.x <= x0 + len - 8.0 {
                est.push(Complex64::new(s[1].re, s[1].im));
                tru.push(Complex64::new(src.true_shape(m.mode - 1, pt.x), 0.0));
                est.push(Complex64::new(s[0].re, s[0].im));
                tru.push(Complex64::new(0.0, 0.0));
            }
        }
        assert!(tru.len() >= 40, "{} points on the bar", tru.len() / 2);
        // The bar moves vertically: MAC of the vertical part against φ (the number);
        // with the horizontal part (truth 0, measured: noise) beside it.
        let mac_xy = fdd::mac(&est, &tru);
        let ey: Vec<Complex64> = est.iter().step_by(2).copied().collect();
        let ty: Vec<Complex64> = tru.iter().step_by(2).copied().collect();
        let mac = fdd::mac(&ey, &ty);
        eprintln!(
            "mode {}: f {:.4} vs {:.4} ({:.3} %), ζ {:.4} vs {:.4}, MAC {:.4} (both axes {:.4})",
            m.mode,
            m.frequency_hz,
            truth.frequency_hz,
            100.0 * ef,
            z,
            truth.damping,
            mac,
            mac_xy
        );
        assert!(
            ef <= 0.005,
            "mode {} frequency off by {:.3} %",
            m.mode,
            100.0 * ef
        );
        assert!(mac >= 0.98, "mode {} MAC {mac}", m.mode);
        // The 25 %. The bell fit gives 2.19 / 2.29 / 2.27 % (EFDD's log decrement 2.81 /
        // 2.46 / 2.44 %); the least spread at 20 s is 15 / 11 / 9 % (`damping_rel_sd_bound`),
        // so another seed can miss: on the exact modal coordinates the fit met 25 % in 31 / 31
        // / 34 of 40 seeds (`damping_fit_spread_over_seeds`).
        eprintln!(
            "mode {}: damping fit {z:.4}, log decrement {:?}, least spread {:?}",
            m.mode, m.damping_log_decrement, m.damping_rel_sd_bound
        );
        assert!(
            (z - truth.damping).abs() <= 0.25 * truth.damping,
            "mode {} damping {z}",
            m.mode
        );
        let bound = m.damping_rel_sd_bound.unwrap();
        assert!(
            (0.05..0.2).contains(&bound),
            "mode {} spread {bound}",
            m.mode
        );
    }
}

/// Open `report.html` in headless Chromium (Debian `chromium`; `make test` installs it):
/// every image decodes (the page's own load check) and the console shows no error. Skips,
/// saying so, where Chromium is missing. A screenshot goes to `shot` (and to
/// `$PHASEMAG_REPORT_SHOT` when set, to look at).
pub fn browser_check(report: &Path, shot: &Path) {
    let Some(chromium) = ["chromium", "chromium-browser"].into_iter().find(|c| {
        std::process::Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    }) else {
        eprintln!("SKIPPED browser check: no chromium (apt-get install chromium)");
        return;
    };
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}", report.canonicalize().unwrap().display());
    let run = |extra: &[String]| {
        let o = std::process::Command::new(chromium)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--enable-logging=stderr",
                "--v=0",
                "--virtual-time-budget=5000",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .args(extra)
            .arg(&url)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (
            String::from_utf8_lossy(&o.stdout).to_string(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let (dom, log) = run(&["--dump-dom".into()]);
    let n_img = dom.matches("<img").count();
    assert!(n_img >= 2, "{n_img} images in the page");
    assert!(
        dom.contains(&format!("data-images=\"{n_img} images, 0 broken\"")),
        "images did not all decode: {}",
        dom.lines().find(|l| l.contains("<body")).unwrap_or("")
    );
    let errors: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("CONSOLE") && (l.contains("ERROR") || l.contains("Uncaught")))
        .collect();
    assert!(errors.is_empty(), "console errors: {errors:?}");
    run(&[
        format!("--screenshot={}", shot.display()),
        "--window-size=1200,2600".into(),
    ]);
    assert!(shot.is_file());
    if let Ok(keep) = std::env::var("PHASEMAG_REPORT_SHOT") {
        std::fs::copy(shot, keep).unwrap();
    }
}

/// Peak of a zero-padded, Hann-windowed DFT of `y` (Hz), searched on a 0.01 Hz grid.
fn dft_peak(y: &[f64], fs: f64, lo: f64, hi: f64) -> f64 {
    let m = y.iter().sum::<f64>() / y.len() as f64;
    let n = y.len() as f64;
    let mut best = (0.0, lo);
    let mut f = lo;
    while f <= hi {
        let mut z = Complex64::new(0.0, 0.0);
        for (k, v) in y.iter().enumerate() {
            let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / n).cos();
            z +=
                Complex64::from_polar((v - m) * w, -2.0 * std::f64::consts::PI * f * k as f64 / fs);
        }
        if z.norm() > best.0 {
            best = (z.norm(), f);
        }
        f += 0.01;
    }
    best.1
}

#[test]
fn real_beam_dominant_mode_matches_the_tracker() {
    if gpu().is_none() {
        return;
    }
    let cih = crate::video_common::data_file("data_showcase.cih");
    let dir = tempfile::tempdir().unwrap();
    let track = dir.path().join("track.csv");
    pm().arg("track")
        .arg(&cih)
        .args(["--method", "phase", "--roi", "300,4,200,24", "-o"])
        .arg(&track)
        .assert()
        .success();
    let t = phasemag::util::Table::read(&track).unwrap();
    let peak = dft_peak(&t.column("dy_px").unwrap(), 150.0, 5.0, 70.0);
    // Default flags. 75 frames: T/4 would give segments of 16 frames (9.4 Hz lines, 7 in the
    // band), the default raises it to one segment of 64 (2.34 Hz lines). Along the beam's
    // edges the image fixes only y: x is left out there.
    let out = dir.path().join("modes");
    let o = pm()
        .arg("modes")
        .arg(&cih)
        .args(["--json", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["segment"].as_u64(), Some(64));
    assert_eq!(v["modes"].as_array().unwrap().len(), 1, "{}", v["modes"]);
    let f = v["modes"][0]["frequency_hz"].as_f64().unwrap();
    eprintln!("beam: modes {f:.3} Hz, phase tracker's spectral peak {peak:.3} Hz");
    assert!((f - peak).abs() <= 1.0, "{f} vs {peak}");
    // Half a second of an 18 Hz mode cannot fix its damping (≈ 1 decay constant at 2 %): the
    // least spread says so (measured ±137 %) rather than let 0.9 % pass for a measurement.
    let spread = v["modes"][0]["damping_rel_sd_bound"].as_f64().unwrap();
    assert!(spread > modes::DAMPING_SPREAD_LIMIT, "spread {spread}");
    assert!(out.join("mode_1.png").is_file());
    // The beam fills the 640×40 frame: every column of points moves vertically in the mode.
    let shapes = phasemag::util::Table::read(&out.join("shapes.csv")).unwrap();
    let (xs, re, im) = (
        shapes.column("x_px").unwrap(),
        shapes.column("dy_re").unwrap(),
        shapes.column("dy_im").unwrap(),
    );
    let mut by_column = std::collections::BTreeMap::<i64, f64>::new();
    for ((x, a), b) in xs.iter().zip(&re).zip(&im) {
        let m = by_column.entry(*x as i64).or_default();
        *m = m.max(a.hypot(*b));
    }
    assert!(by_column.len() >= 70, "{} columns", by_column.len());
    let weakest = by_column.values().copied().fold(f64::INFINITY, f64::min);
    assert!(
        weakest > 0.5,
        "the shape is drawn along the beam: {by_column:?}"
    );
}

fn one_line_failure(cmd: &mut Command, out: &Path) -> String {
    let o = cmd.output().unwrap();
    assert!(!o.status.success(), "expected failure");
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!out.exists(), "{} left behind", out.display());
    let parent = out.parent().unwrap();
    let partial = std::fs::read_dir(parent)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".partial"))
        .count();
    assert_eq!(partial, 0, "a staging folder was left");
    err
}

#[test]
fn modes_bad_input_is_one_clear_line() {
    if gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("clip");
    // The Table 1 square: flat background and flat object.
    pm().arg("synth")
        .arg(&clip)
        .args([
            "--width", "160", "--height", "96", "--box", "24", "--frames", "40", "--fps", "100",
        ])
        .assert()
        .success();
    let out = dir.path().join("out");
    let run = |args: &[&str]| {
        let mut c = pm();
        c.arg("modes").arg(&clip).arg("-o").arg(&out).args(args);
        c
    };
    let e = one_line_failure(&mut run(&["--roi", "0,0,24,24"]), &out);
    assert!(e.contains("no point has image structure"), "{e}");
    let e = one_line_failure(&mut run(&["--band", "60,70"]), &out);
    assert!(e.contains("above the Nyquist frequency 50 Hz"), "{e}");
    let e = one_line_failure(&mut run(&["--segment", "64"]), &out);
    assert!(e.contains("fewer than one segment of 64"), "{e}");
    let pts = dir.path().join("points.csv");
    std::fs::write(&pts, "point,x_px,y_px,masked\n0,10,10,0\n1,170,10,0\n").unwrap();
    let e = one_line_failure(&mut run(&["--points", pts.to_str().unwrap()]), &out);
    assert!(
        e.contains("point 1 at (170, 10) px is outside the 160×96 frame"),
        "{e}"
    );
    // A region and a points file both choose the points (the region used to be dropped).
    std::fs::write(&pts, "point,x_px,y_px,masked\n0,68,36,0\n1,92,60,0\n").unwrap();
    let e = one_line_failure(
        &mut run(&["--points", pts.to_str().unwrap(), "--roi", "40,20,80,56"]),
        &out,
    );
    assert!(
        e.contains("give a region (a grid over it) or the points"),
        "{e}"
    );
}

#[test]
fn streamed_time_responses_equal_one_record_at_a_time() {
    // 37 frames × 5 points; a budget of a few frames, so the histories arrive in many blocks.
    let (frames, measured) = (37usize, [0usize, 3, 4, 9, 11]);
    let np = measured.len();
    let dir = tempfile::tempdir().unwrap();
    let npy = dir.path().join("d.npy");
    let mut bytes = uff::npy_header(&[frames, np, 2]);
    let value = |t: usize, q: usize, c: usize| ((t * 7 + q * 3 + c) as f32 * 0.37).sin() * 1.5;
    for t in 0..frames {
        for q in 0..np {
            for c in 0..2 {
                bytes.extend_from_slice(&value(t, q, c).to_le_bytes());
            }
        }
    }
    std::fs::write(&npy, &bytes).unwrap();
    let (fps, scale) = (250.0, 0.25);
    let mut want = Vec::new();
    for (q, &pi) in measured.iter().enumerate() {
        for c in 0..2 {
            let data: Vec<f64> = (0..frames).map(|t| value(t, q, c) as f64 * scale).collect();
            uff::dataset_58b(
                &mut want,
                &uff::Function {
                    func_type: 1,
                    node: pi + 1,
                    dir: c as u32 + 1,
                    x0: 0.0,
                    dx: 1.0 / fps,
                    abscissa_type: 17,
                    abscissa: ("Time", "s"),
                    ordinate_type: 8,
                    ordinate: ("Displacement", "mm"),
                    data: &data,
                    id1: &format!("phasemag displacement, point {pi}, {}", ["x", "y"][c]),
                },
            )
            .unwrap();
        }
    }
    for budget in [1, 3 * np * 8 * 2, 1 << 20] {
        let out = dir.path().join(format!("d{budget}.uff"));
        let records = modes::write::TimeResponses {
            frames,
            measured: &measured,
            fps,
            unit: "mm",
            scale,
        };
        modes::write::write_time_responses(&npy, &out, &records, budget).unwrap();
        assert!(std::fs::read(&out).unwrap() == want, "budget {budget}");
    }
}
