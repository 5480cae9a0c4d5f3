//! The CLI end to end on tiny inputs: synth → magnify → track, probe of a real file, and bad
//! input (one clear line, non-zero exit, nothing left under the output name).

use assert_cmd::Command;
use std::path::Path;

fn pm() -> Command {
    Command::cargo_bin("phasemag").unwrap()
}

fn one_line_failure(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(!out.status.success(), "expected failure");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    err
}

fn synth(dir: &Path) {
    pm().args([
        "synth",
        dir.to_str().unwrap(),
        "--width",
        "96",
        "--height",
        "64",
        "--box",
        "24",
        "--p2p",
        "1",
        "--frames",
        "25",
    ])
    .assert()
    .success();
}

#[test]
fn synth_magnify_track() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let s = tmp.path().join("s");
    synth(&s);
    assert!(s.join("truth.csv").exists() && s.join("meta.json").exists());
    let m = tmp.path().join("m");
    pm().args([
        "magnify",
        s.to_str().unwrap(),
        "-o",
        m.to_str().unwrap(),
        "--alpha",
        "4",
        "--band",
        "4,6",
        "--pyramid",
        "octave",
    ])
    .assert()
    .success();
    let pngs = std::fs::read_dir(&m)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert_eq!(pngs, 25);
    let img = image::open(m.join("frame_000000.png")).unwrap();
    assert!(
        matches!(img, image::DynamicImage::ImageLuma16(_)),
        "16-bit grey output"
    );
    let csv = tmp.path().join("t.csv");
    let out = pm()
        .args([
            "track",
            m.to_str().unwrap(),
            "--method",
            "klt",
            "--roi",
            "20,10,56,44",
            "-o",
            csv.to_str().unwrap(),
            "--json",
            "--mm-per-px",
            "0.15",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let p2p = v["p2p_x_px"].as_f64().unwrap();
    // δ' = 1 px magnified by 1 + α = 5 (less the method's known shortfall).
    assert!(p2p > 2.5 && p2p < 5.5, "p2p {p2p}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("frame,time_s,dx_px,dy_px,dx_mm,dy_mm\n"));
    assert_eq!(text.lines().count(), 26);
}

#[test]
fn magnify_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let s = tmp.path().join("s");
    synth(&s);
    let out = tmp.path().join("out");
    let o = out.to_str().unwrap();
    let e = one_line_failure(pm().args([
        "magnify",
        s.to_str().unwrap(),
        "-o",
        o,
        "--alpha",
        "-1",
        "--band",
        "4,6",
    ]));
    assert!(e.contains("alpha"), "{e}");
    let e = one_line_failure(pm().args([
        "magnify",
        s.to_str().unwrap(),
        "-o",
        o,
        "--alpha",
        "2",
        "--band",
        "4,70",
    ]));
    assert!(e.contains("band"), "{e}");
    // Impossible pyramid, padding and state options: one line naming the option.
    for (args, word) in [
        (vec!["--depth", "deep"], "depth"),
        (vec!["--depth", "+40"], "pad"),
        (vec!["--pad", "mirror"], "pad"),
        (vec!["--state-precision", "f16"], "butterworth"),
        // The Eulerian method's options with the Lagrangian method: refused, not unused.
        (
            vec![
                "--magnification",
                "lagrangian",
                "--attenuate",
                "--sigma",
                "2",
            ],
            "--sigma, --attenuate are the eulerian method's",
        ),
        (
            vec!["--magnification", "lagrangian", "--crops", "symmetric"],
            "--crops is the eulerian method's",
        ),
    ] {
        let e = one_line_failure(
            pm().args([
                "magnify",
                s.to_str().unwrap(),
                "-o",
                o,
                "--alpha",
                "2",
                "--band",
                "4,6",
            ])
            .args(&args),
        );
        assert!(e.to_lowercase().contains(word), "{args:?}: {e}");
    }
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    one_line_failure(pm().args([
        "magnify",
        empty.to_str().unwrap(),
        "-o",
        o,
        "--alpha",
        "2",
        "--band",
        "4,6",
        "--fps",
        "125",
    ]));
    // Mixed frame sizes.
    let mixed = tmp.path().join("mixed");
    std::fs::create_dir(&mixed).unwrap();
    image::GrayImage::new(8, 8)
        .save(mixed.join("a1.png"))
        .unwrap();
    image::GrayImage::new(9, 8)
        .save(mixed.join("a2.png"))
        .unwrap();
    one_line_failure(pm().args([
        "magnify",
        mixed.to_str().unwrap(),
        "-o",
        o,
        "--alpha",
        "2",
        "--band",
        "4,6",
        "--fps",
        "125",
    ]));
    // An unreadable frame.
    let bad = tmp.path().join("bad");
    std::fs::create_dir(&bad).unwrap();
    image::GrayImage::new(8, 8)
        .save(bad.join("a1.png"))
        .unwrap();
    std::fs::write(bad.join("a2.png"), b"not a png").unwrap();
    one_line_failure(pm().args([
        "magnify",
        bad.to_str().unwrap(),
        "-o",
        o,
        "--alpha",
        "2",
        "--band",
        "4,6",
        "--fps",
        "125",
    ]));
    assert!(!out.exists(), "no output may be left behind");
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(
        leftovers
            .iter()
            .all(|n| !n.to_string_lossy().contains("out")),
        "{leftovers:?}"
    );
}

#[test]
fn probe_real_recording() {
    let cih = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/data_showcase.cih"
    ));
    assert!(
        cih.exists(),
        "test data missing: looked for {}",
        cih.display()
    );
    let out = pm()
        .args(["probe", cih.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["width"], 640);
    assert_eq!(v["height"], 40);
    assert_eq!(v["frames"], 75);
    assert_eq!(v["fps"].as_f64().unwrap(), 150.0);
    assert_eq!(v["record_fps"].as_f64().unwrap(), 15000.0);
}

#[test]
fn bound_and_bad_parameters() {
    let out = pm()
        .args([
            "bound",
            "--wavelength",
            "220",
            "--p2p",
            "5.8",
            "--epsilon",
            "0.5",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["alpha_bound"].as_f64().unwrap() - 220.0 / 11.6).abs() < 1e-9);
    assert!((v["alpha_max"].as_f64().unwrap() - 110.0 / 11.6).abs() < 1e-9);
    one_line_failure(pm().args(["bound", "--wavelength", "0", "--p2p", "5.8"]));
    let tmp = tempfile::tempdir().unwrap();
    let s = tmp.path().join("s");
    synth(&s);
    let o = tmp.path().join("d");
    for args in [
        vec!["--method", "wiener", "--window", "4,7"],
        vec!["--method", "wiener", "--window", "0,3"],
        vec!["--method", "tvd", "--lambda", "-1"],
        vec!["--method", "tvd", "--tol", "0"],
    ] {
        let mut c = pm();
        c.args(["denoise", s.to_str().unwrap(), "-o", o.to_str().unwrap()])
            .args(&args);
        one_line_failure(&mut c);
    }
    assert!(!o.exists());
    // ROI outside the frame.
    let e = one_line_failure(pm().args([
        "track",
        s.to_str().unwrap(),
        "--method",
        "centroid",
        "--roi",
        "90,0,50,10",
        "-o",
        tmp.path().join("t.csv").to_str().unwrap(),
    ]));
    assert!(e.to_lowercase().contains("roi"), "{e}");
}

#[test]
fn colour_input_magnifies_luma_and_keeps_chroma() {
    if crate::common::gpu().is_none() {
        return;
    }
    use phasemag::magnify::colour::rgb_to_yiq;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rgb");
    std::fs::create_dir(&dir).unwrap();
    let (w, h) = (48u32, 32u32);
    let mut inputs = Vec::new();
    for t in 0..16 {
        let shift = 0.5 * (2.0 * std::f64::consts::PI * 4.0 * t as f64 / 32.0).sin();
        let img = image::ImageBuffer::from_fn(w, h, |x, y| {
            let v = 0.5 + 0.3 * (2.0 * std::f64::consts::PI * (x as f64 - shift) / 12.0).cos();
            let px = [v, 0.6 * v + 0.2 * (y as f64 / h as f64), 0.3 + 0.2 * v];
            image::Rgb(px.map(|c| (c * 65535.0).round() as u16))
        });
        img.save(dir.join(format!("f{t}.png"))).unwrap();
        inputs.push(img);
    }
    std::fs::write(dir.join("meta.json"), r#"{"fps": 32}"#).unwrap();
    let out = tmp.path().join("out");
    pm().args([
        "magnify",
        dir.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--alpha",
        "3",
        "--band",
        "3,5",
        "--pyramid",
        "octave",
    ])
    .assert()
    .success();
    for (t, inp) in inputs.iter().enumerate() {
        let o = image::open(out.join(format!("frame_{t:06}.png"))).unwrap();
        let o = match o {
            image::DynamicImage::ImageRgb16(b) => b,
            other => panic!("expected 16-bit RGB, got {:?}", other.color()),
        };
        let f = |b: &image::ImageBuffer<image::Rgb<u16>, Vec<u16>>| -> Vec<f32> {
            b.as_raw().iter().map(|&v| v as f32 / 65535.0).collect()
        };
        let [_, ii, qi] = rgb_to_yiq(&f(inp));
        let [_, io, qo] = rgb_to_yiq(&f(&o));
        let d = ii
            .iter()
            .zip(&io)
            .chain(qi.iter().zip(&qo))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        // Clipping to [0, 1] is the only thing that may touch chroma.
        assert!(d < 2e-3, "frame {t}: chroma changed by {d}");
    }
}

/// Issue 38.2: an error's cause is printed once. The exact lines for a missing file, a folder
/// given where a file is expected, and (not as root, who reads anything) an unreadable file.
#[test]
fn error_lines_print_each_cause_once() {
    let stderr = |args: &[&str]| {
        let out = pm().args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?} should fail");
        String::from_utf8_lossy(&out.stderr).trim_end().to_string()
    };
    assert_eq!(
        stderr(&[
            "magnify",
            "/nonexistent.mraw",
            "-o",
            "x",
            "--alpha",
            "5",
            "--band",
            "1,2"
        ]),
        "error: /nonexistent.mraw: No such file or directory (os error 2)"
    );
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_str().unwrap();
    let csv = tmp.path().join("t.csv");
    assert_eq!(
        stderr(&["compare", dir, "--reference", csv.to_str().unwrap()]),
        format!("error: {dir}: Is a directory (os error 21)")
    );
    let locked = tmp.path().join("locked.cine");
    std::fs::write(&locked, b"CI").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o000)).unwrap();
    if std::fs::read(&locked).is_ok() {
        eprintln!("SKIPPED: the permission case: this user reads a mode-000 file (root)");
        return;
    }
    assert_eq!(
        stderr(&["probe", locked.to_str().unwrap()]),
        format!(
            "error: {}: Permission denied (os error 13)",
            locked.display()
        )
    );
}

#[test]
fn chain_line_drops_a_cause_its_parent_already_ends_with() {
    let e = phasemag::Error::io("/a", std::io::Error::from_raw_os_error(2));
    assert_eq!(e.line(), "/a: No such file or directory (os error 2)");
    #[derive(Debug)]
    struct Outer(std::io::Error);
    impl std::fmt::Display for Outer {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("reading the header")
        }
    }
    impl std::error::Error for Outer {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.0)
        }
    }
    let o = Outer(std::io::Error::other("short read"));
    assert_eq!(
        phasemag::error::chain_line(&o),
        "reading the header: short read"
    );
}
