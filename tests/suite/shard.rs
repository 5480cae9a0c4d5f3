//! Sharding: `phasemag shard` ranges, and magnify over `--frames A..B --warmup W` shards that
//! concatenate into the single run (Butterworth after settling within 1e-3 of full scale; the
//! ideal filter exactly, since every shard's pass 1 sees the whole clip).

use assert_cmd::Command;
use phasemag::temporal::Butterworth;
use std::path::Path;

fn pm() -> Command {
    Command::cargo_bin("phasemag").unwrap()
}

fn frame(dir: &Path, t: usize) -> Vec<u16> {
    match image::open(dir.join(format!("frame_{t:06}.png"))).unwrap() {
        image::DynamicImage::ImageLuma16(b) => b.into_raw(),
        o => panic!("unexpected {:?}", o.color()),
    }
}

#[test]
fn shards_concatenate_into_one_run() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let s = tmp.path().join("s");
    let frames = 120;
    pm().args([
        "synth",
        s.to_str().unwrap(),
        "--width",
        "96",
        "--height",
        "64",
        "--box",
        "24",
        "--p2p",
        "1",
        "--frames",
        &frames.to_string(),
    ])
    .assert()
    .success();
    let out = pm()
        .args(["shard", s.to_str().unwrap(), "--tasks", "3"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let ranges: Vec<String> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(ranges, vec!["0..40", "40..80", "80..120"]);
    let own = pm()
        .args(["shard", s.to_str().unwrap()])
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .output()
        .unwrap();
    assert_eq!(String::from_utf8(own.stdout).unwrap().trim(), "40..80");

    let bw = Butterworth::bandpass(1, 125.0, 3.0, 10.0).unwrap();
    let warmup = (bw.settling_time(1e-4) * 125.0).ceil() as usize;
    // The last shard's warm-up starts after frame 0, so it really starts from rest.
    assert!(warmup < 80, "test clip too short for warm-up {warmup}");
    for (temporal, tol) in [("butterworth", 1e-3), ("ideal", 2e-5)] {
        let base = [
            "--alpha",
            "5",
            "--band",
            "3,10",
            "--pyramid",
            "octave",
            "--temporal",
            temporal,
            "--order",
            "1",
        ];
        let single = tmp.path().join(format!("single_{temporal}"));
        pm().arg("magnify")
            .arg(&s)
            .arg("-o")
            .arg(&single)
            .args(base)
            .assert()
            .success();
        let mut worst = 0.0f64;
        for (k, r) in ranges.iter().enumerate() {
            let part = tmp.path().join(format!("part{k}_{temporal}"));
            pm().arg("magnify")
                .arg(&s)
                .arg("-o")
                .arg(&part)
                .args(base)
                .args(["--frames", r, "--warmup", &warmup.to_string()])
                .assert()
                .success();
            let (a, b) = r.split_once("..").unwrap();
            for t in a.parse::<usize>().unwrap()..b.parse::<usize>().unwrap() {
                let x = frame(&single, t);
                let y = frame(&part, t);
                for (p, q) in x.iter().zip(&y) {
                    worst = worst.max((*p as f64 - *q as f64).abs() / 65535.0);
                }
            }
        }
        eprintln!("{temporal}: shards vs single run, worst difference {worst:.2e} of full scale (warm-up {warmup} frames)");
        assert!(worst <= tol, "{temporal}: {worst}");
    }
}

/// Run by `make test-slurm` (tests/slurm/local-cluster.sh) after a live one-node Slurm cluster
/// ran docs/phasemag-array.sbatch as a 3-task job array: the stitched frames equal a single
/// run's within 1e-3 of full scale (Butterworth after the script's warm-up).
#[test]
#[ignore = "needs the Slurm job array of tests/slurm/local-cluster.sh (make test-slurm)"]
fn slurm_job_array_equals_single_run() {
    let spec = std::env::var("PHASEMAG_SLURM_COMPARE")
        .expect("PHASEMAG_SLURM_COMPARE=stitched_dir:single_dir (set by make test-slurm)");
    let (a, b) = spec.split_once(':').expect("two directories");
    let (a, b) = (Path::new(a), Path::new(b));
    let count = |d: &Path| {
        std::fs::read_dir(d)
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .starts_with("frame_")
            })
            .count()
    };
    let n = count(b);
    assert!(n > 0);
    assert_eq!(count(a), n, "stitched frame count");
    let mut worst = 0.0f64;
    for t in 0..n {
        for (p, q) in frame(a, t).iter().zip(&frame(b, t)) {
            worst = worst.max((*p as f64 - *q as f64).abs() / 65535.0);
        }
    }
    eprintln!(
        "Slurm job array vs single run: {n} frames, worst difference {worst:.2e} of full scale"
    );
    assert!(worst <= 1e-3, "{worst}");
}

/// An ideal-filter shard whose state needs several passes over band groups (a small
/// `--max-state-mib`) gives the same 16-bit frames as those frames of the whole run.
#[test]
fn ideal_shard_in_several_passes_equals_whole_run() {
    if crate::common::gpu().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let s = tmp.path().join("in");
    pm().args(["synth", s.to_str().unwrap()])
        .args(["--width", "128", "--height", "96", "--box", "40"])
        .args(["--frames", "40", "--fps", "25", "--freq", "5", "--p2p", "2"])
        .assert()
        .success();
    let base = [
        "--alpha",
        "5",
        "--band",
        "4,6",
        "--temporal",
        "ideal",
        "--max-state-mib",
        "3",
    ];
    let whole = tmp.path().join("whole");
    let out = pm()
        .arg("magnify")
        .arg(&s)
        .arg("-o")
        .arg(&whole)
        .args(base)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("passes over band groups"),
        "the state budget must force several passes: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let part = tmp.path().join("part");
    let out = pm()
        .arg("magnify")
        .arg(&s)
        .arg("-o")
        .arg(&part)
        .args(base)
        .args(["--frames", "10..20"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for t in 10..20 {
        assert_eq!(frame(&whole, t), frame(&part, t), "frame {t}");
    }
    assert!(!part.join("frame_000009.png").exists());
    assert!(!part.join("frame_000020.png").exists());
}
