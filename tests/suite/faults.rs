//! Faults: what must not be lost. SIGKILL mid-run (magnify, convert, denoise, sweep), a full
//! disk, `magnify --resume`, and inputs that turn out truncated while they are read. Small
//! clips; the whole module runs in well under two minutes on lavapipe.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use phasemag::video::{open, FrameSource, Limits};

fn bin() -> PathBuf {
    assert_cmd::cargo::cargo_bin("phasemag")
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(bin()).args(args).output().unwrap()
}

fn ok(args: &[&str]) {
    let o = run(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn v(a: &[String]) -> Vec<&str> {
    a.iter().map(String::as_str).collect()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The staging folder of `out` (`.NAME.partial` beside it).
fn staging(out: &Path) -> PathBuf {
    phasemag::video::writer::staging_path(out)
}

/// Complete frame files in `dir`.
fn frames_in(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().starts_with("frame_"))
                .count()
        })
        .unwrap_or(0)
}

/// Start `args`, wait until `dir` holds at least `k` complete frames, SIGKILL it. Returns the
/// frames seen when it was killed. Panics if it finished first (the clip is too short).
fn kill_after(args: &[&str], dir: &Path, k: usize) -> usize {
    let mut child = Command::new(bin())
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        let n = frames_in(dir);
        if n >= k {
            child.kill().unwrap(); // SIGKILL
            child.wait().unwrap();
            return n;
        }
        if let Some(st) = child.try_wait().unwrap() {
            panic!("{args:?} ended ({st}) before {k} frames were written; make the clip longer");
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{args:?}: no progress"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn frame_u16(dir: &Path, t: usize) -> Vec<u16> {
    match image::open(dir.join(format!("frame_{t:06}.png"))).unwrap() {
        image::DynamicImage::ImageLuma16(b) => b.into_raw(),
        o => panic!("unexpected {:?}", o.color()),
    }
}

fn synth(dir: &Path, w: usize, h: usize, frames: usize, fps: f64, freq: f64) {
    ok(&[
        "synth",
        s(dir),
        "--width",
        &w.to_string(),
        "--height",
        &h.to_string(),
        "--box",
        &(h / 3).to_string(),
        "--p2p",
        "1",
        "--frames",
        &frames.to_string(),
        "--fps",
        &fps.to_string(),
        "--freq",
        &freq.to_string(),
        "--noise",
        "0.01",
    ]);
}

fn one_line(stderr: &[u8]) -> String {
    let e = String::from_utf8_lossy(stderr).trim().to_string();
    let last = e.lines().last().unwrap_or("").to_string();
    assert!(!last.is_empty(), "no error message");
    last
}

/// Butterworth: kill after ≥ 150 of 400 frames, resume: the output equals an uninterrupted run
/// within 1e-4 of full scale (the warm-up is the filter's settling time to 1e-6, shorter than
/// the frames already done, so this exercises a real restart). Then: --resume on the complete
/// output does nothing; other parameters are refused; a plain rerun onto it is refused.
#[test]
fn magnify_killed_then_resumed_matches_one_run() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    synth(&input, 64, 48, 400, 100.0, 25.0);
    let whole = tmp.path().join("whole");
    let out = tmp.path().join("out");
    let args = |o: &Path, alpha: &str| -> Vec<String> {
        [
            "magnify",
            s(&input),
            "-o",
            s(o),
            "--alpha",
            alpha,
            "--band",
            "20,30",
            "--temporal",
            "butterworth",
            "--pyramid",
            "octave",
        ]
        .iter()
        .map(|x| x.to_string())
        .collect()
    };
    ok(&v(&args(&whole, "8")));
    let killed_at = kill_after(&v(&args(&out, "8")), &staging(&out), 150);
    assert!(
        !out.exists(),
        "a killed run left something under the final name"
    );
    assert!(staging(&out).join("params.json").is_file());
    let mut resume = args(&out, "8");
    resume.push("--resume".into());
    let o = run(&v(&resume));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(log.contains("resuming at frame"), "{log}");
    assert!(!staging(&out).exists());
    let mut worst = 0i32;
    for t in 0..400 {
        let (a, b) = (frame_u16(&whole, t), frame_u16(&out, t));
        for (x, y) in a.iter().zip(&b) {
            worst = worst.max((*x as i32 - *y as i32).abs());
        }
    }
    eprintln!("killed with {killed_at} frames staged; worst difference {worst} / 65535");
    assert!(
        worst as f64 <= 1e-4 * 65535.0,
        "resumed output differs by {worst}"
    );
    // Complete with the same parameters: nothing to do.
    let o = run(&v(&resume));
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nothing to do"));
    // Other parameters: refused, naming what differs.
    let mut other = args(&out, "9");
    other.push("--resume".into());
    let o = run(&v(&other));
    assert!(!o.status.success());
    let msg = one_line(&o.stderr);
    assert!(
        msg.contains("other parameters") && msg.contains("alpha"),
        "{msg}"
    );
    // Without --resume the complete output is never overwritten.
    let o = run(&v(&args(&out, "8")));
    assert!(!o.status.success());
    assert!(one_line(&o.stderr).contains("already exists"));
}

/// Ideal filter: the resumed output is 16-bit identical; a staging folder of another job is
/// refused with --resume (a run without it replaces a stale one: see the convert/denoise test);
/// video outputs refuse --resume.
#[test]
fn magnify_ideal_resume_is_exact_and_refuses_other_jobs() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    synth(&input, 64, 48, 100, 25.0, 5.0);
    let whole = tmp.path().join("whole");
    let out = tmp.path().join("out");
    let base = |o: &Path, band: &str| -> Vec<String> {
        [
            "magnify",
            s(&input),
            "-o",
            s(o),
            "--alpha",
            "6",
            "--band",
            band,
            "--pyramid",
            "octave",
        ]
        .iter()
        .map(|x| x.to_string())
        .collect()
    };
    ok(&v(&base(&whole, "4,6")));
    kill_after(&v(&base(&out, "4,6")), &staging(&out), 20);
    assert!(!out.exists());
    // Another job's staging folder: --resume refuses it.
    let mut other = base(&out, "3,6");
    other.push("--resume".into());
    let o = run(&v(&other));
    assert!(!o.status.success());
    let msg = one_line(&o.stderr);
    assert!(
        msg.contains("other parameters") && msg.contains("band"),
        "{msg}"
    );
    assert!(
        staging(&out).is_dir(),
        "a refused resume must not remove the staging folder"
    );
    let mut same = base(&out, "4,6");
    same.push("--resume".into());
    ok(&v(&same));
    for t in 0..100 {
        assert_eq!(frame_u16(&whole, t), frame_u16(&out, t), "frame {t}");
    }
    // Videos cannot be resumed.
    let mut video = base(&tmp.path().join("v.mkv"), "4,6");
    video.push("--resume".into());
    let o = run(&v(&video));
    assert!(!o.status.success());
    assert!(one_line(&o.stderr).contains("only image-sequence outputs"));
}

/// convert, denoise and sweep killed mid-run: nothing under the final name (or the previous
/// output untouched), and a rerun succeeds.
#[test]
fn convert_denoise_sweep_killed_leave_nothing_and_rerun() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    synth(&input, 320, 240, 200, 25.0, 5.0);
    for (cmd, extra) in [("convert", vec![]), ("denoise", vec!["--method", "wiener"])] {
        let out = tmp.path().join(format!("{cmd}-out"));
        let mut args = vec![cmd, s(&input), "-o", s(&out)];
        args.extend(&extra);
        for k in [1usize, 30] {
            kill_after(&args, &staging(&out), k);
            assert!(!out.exists(), "{cmd} killed after {k} frames left output");
        }
        ok(&args);
        assert_eq!(frames_in(&out), 200, "{cmd}");
        assert!(!staging(&out).exists());
        // A previous complete output is left untouched by a killed rerun onto another name.
        let before = std::fs::read(out.join("frame_000100.png")).unwrap();
        let out_b = tmp.path().join(format!("{cmd}-b"));
        let mut args_b = vec![cmd, s(&input), "-o", s(&out_b)];
        args_b.extend(&extra);
        kill_after(&args_b, &staging(&out_b), 5);
        assert_eq!(std::fs::read(out.join("frame_000100.png")).unwrap(), before);
    }
    // sweep writes its report only at the end: a kill during the study leaves no report, and
    // a kill does not touch a previous report in the same folder.
    let report = tmp.path().join("report");
    let sweep = [
        "sweep",
        "-o",
        s(&report),
        "--scale",
        "0.2",
        "--frames",
        "25",
        "--alphas",
        "0,3",
        "--denoise",
        "none",
        "--trackers",
        "centroid",
        "--pyramid",
        "octave",
    ];
    let mut child = Command::new(bin())
        .args(sweep)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(400));
    if child.try_wait().unwrap().is_none() {
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(
            !report.join("report.md").exists(),
            "a killed sweep left a report"
        );
    }
    ok(&sweep);
    assert!(report.join("report.md").is_file() && report.join("fits.csv").is_file());
}

/// A tmpfs that unmounts itself.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// Mount a `size`-byte tmpfs at `dir` (root only); `None` when that is not possible here.
    fn mount(dir: &Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(dir).unwrap();
        let st = Command::new("mount")
            .args([
                "-t",
                "tmpfs",
                "-o",
                &format!("size={size}"),
                "tmpfs",
                s(dir),
            ])
            .stderr(Stdio::null())
            .status()
            .ok()?;
        st.success().then(|| Tmpfs(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// A disk that fills mid-run: one line "no space left on …", non-zero exit, nothing under the
/// final name, the staging folder removed (kept with --resume, and the resume then finishes
/// once there is room).
#[test]
fn full_disk_is_one_clear_line_and_loses_nothing() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    synth(&input, 96, 64, 60, 25.0, 5.0);
    let mnt = tmp.path().join("small");
    let Some(fs) = Tmpfs::mount(&mnt, "96k") else {
        eprintln!(
            "SKIPPED full_disk_is_one_clear_line_and_loses_nothing: mounting a tmpfs needs root"
        );
        return;
    };
    let out = mnt.join("out");
    let args = |resume: bool| {
        let mut a = vec![
            "magnify".to_string(),
            s(&input).into(),
            "-o".into(),
            s(&out).into(),
            "--alpha".into(),
            "5".into(),
            "--band".into(),
            "4,6".into(),
            "--pyramid".into(),
            "octave".into(),
        ];
        if resume {
            a.push("--resume".into());
        }
        a
    };
    let o = run(&v(&args(false)));
    assert!(!o.status.success());
    let msg = one_line(&o.stderr);
    assert!(msg.contains("no space left on"), "{msg}");
    assert!(
        !out.exists() && !staging(&out).exists(),
        "left files behind"
    );
    // With --resume the staged frames are kept…
    let o = run(&v(&args(true)));
    assert!(!o.status.success());
    let kept = frames_in(&staging(&out));
    assert!(kept > 0, "the staging folder was not kept with --resume");
    // …and the run finishes once there is room.
    drop(fs);
    let Some(_big) = Tmpfs::mount(&mnt, "64m") else {
        return;
    };
    // (A fresh mount is empty: resume from scratch into it still works.)
    ok(&v(&args(true)));
    assert_eq!(frames_in(&out), 60);
}

/// `--resume` onto a staging folder with no parameters (another command's, or a run killed
/// before it wrote them) starts from scratch: nothing of the old folder reaches the output.
#[test]
fn resume_replaces_a_staging_folder_without_parameters() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    synth(&input, 64, 48, 20, 25.0, 5.0);
    let out = tmp.path().join("out");
    std::fs::create_dir_all(staging(&out)).unwrap();
    std::fs::write(staging(&out).join("frame_000003.png"), b"not a frame").unwrap();
    std::fs::write(staging(&out).join("frame_009999.png"), b"not a frame").unwrap();
    ok(&[
        "magnify",
        s(&input),
        "-o",
        s(&out),
        "--alpha",
        "5",
        "--band",
        "4,6",
        "--temporal",
        "butterworth",
        "--resume",
    ]);
    assert_eq!(frames_in(&out), 20);
    assert!(!out.join("frame_009999.png").exists());
    assert!(image::open(out.join("frame_000003.png")).is_ok());
}

/// A frame file that turns out truncated: the error names the file and the frame, nothing is
/// left under the final name, and no staging folder without --resume.
#[test]
fn truncated_frame_file_names_file_and_frame() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    synth(&input, 64, 48, 20, 25.0, 5.0);
    let victim = input.join("frame_000012.png");
    let bytes = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    let out = tmp.path().join("out");
    let o = run(&[
        "magnify",
        s(&input),
        "-o",
        s(&out),
        "--alpha",
        "5",
        "--band",
        "4,6",
        "--temporal",
        "butterworth",
    ]);
    assert!(!o.status.success());
    let msg = one_line(&o.stderr);
    assert!(
        msg.contains("frame_000012.png") && msg.contains("frame 12"),
        "{msg}"
    );
    assert!(!out.exists() && !staging(&out).exists());
}

/// `.mraw` and `.cine` truncated while they are read (by another process, after opening): an
/// error naming the file and the frame, not a SIGBUS.
#[test]
fn recordings_truncated_while_read_are_errors() {
    let tmp = tempfile::tempdir().unwrap();
    // Photron: a copy of the real recording.
    let cih = tmp.path().join("d.cih");
    let mraw = tmp.path().join("d.mraw");
    std::fs::copy(crate::video_common::data_file("data_showcase.cih"), &cih).unwrap();
    std::fs::copy(crate::video_common::data_file("data_showcase.mraw"), &mraw).unwrap();
    let mut src = open(&cih, &Limits::default()).unwrap();
    src.read_frame(0).unwrap();
    let f = std::fs::OpenOptions::new().write(true).open(&mraw).unwrap();
    f.set_len(640 * 40 * 30).unwrap();
    src.read_frame(10).unwrap();
    let err = src.read_frame(60).unwrap_err().to_string();
    assert!(
        err.contains("d.mraw")
            && err.contains("frame 60")
            && err.contains("truncated while being read"),
        "{err}"
    );
    // Phantom: an 8-bit cine written by `convert`… we have no cine writer, so a minimal one.
    let cine = tmp.path().join("c.cine");
    write_min_cine(&cine, 16, 8, 20);
    let mut src = open(&cine, &Limits::default()).unwrap();
    src.read_frame(19).unwrap();
    let len = std::fs::metadata(&cine).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&cine).unwrap();
    f.set_len(len - 5 * (16 * 8 + 8)).unwrap();
    let err = src.read_frame(19).unwrap_err().to_string();
    assert!(err.contains("c.cine") && err.contains("frame 19"), "{err}");
    assert!(err.contains("truncated"), "{err}");
}

/// An 8-bit top-down cine of `n` `w × h` frames (empty annotations).
fn write_min_cine(path: &Path, w: usize, h: usize, n: usize) {
    let (off_bih, off_setup) = (44usize, 84usize);
    let setup_len = 0x163C;
    let off_table = off_setup + setup_len;
    let mut out = vec![0u8; off_table + 8 * n];
    let put16 = |b: &mut Vec<u8>, o: usize, v: u16| b[o..o + 2].copy_from_slice(&v.to_le_bytes());
    let put32 = |b: &mut Vec<u8>, o: usize, v: u32| b[o..o + 4].copy_from_slice(&v.to_le_bytes());
    out[0..2].copy_from_slice(b"CI");
    put16(&mut out, 2, 44);
    put16(&mut out, 6, 1);
    put32(&mut out, 20, n as u32);
    put32(&mut out, 24, off_bih as u32);
    put32(&mut out, 28, off_setup as u32);
    put32(&mut out, 32, off_table as u32);
    put32(&mut out, off_bih, 40);
    put32(&mut out, off_bih + 4, w as u32);
    put32(&mut out, off_bih + 8, (-(h as i32)) as u32);
    put16(&mut out, off_bih + 12, 1);
    put16(&mut out, off_bih + 14, 8);
    put32(&mut out, off_bih + 20, (w * h) as u32);
    out[off_setup + 140..off_setup + 142].copy_from_slice(b"ST");
    put16(&mut out, off_setup + 142, setup_len as u16);
    put32(&mut out, off_setup + 768, 100);
    put32(&mut out, off_setup + 896, 8);
    for k in 0..n {
        let off = out.len() as u64;
        out[off_table + 8 * k..off_table + 8 * k + 8].copy_from_slice(&off.to_le_bytes());
        out.extend(8u32.to_le_bytes());
        out.extend(((w * h) as u32).to_le_bytes());
        out.extend((0..w * h).map(|i| (i + k) as u8));
    }
    std::fs::write(path, out).unwrap();
}
