//! `phasemag info`: JSON keys on a real adapter; a clear one-line error for an unmatched name.

use assert_cmd::Command;

#[test]
fn info_json_has_keys() {
    if crate::common::gpu().is_none() {
        return;
    }
    let out = Command::cargo_bin("phasemag")
        .unwrap()
        .args(["info", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in [
        "adapter",
        "backend",
        "device_type",
        "driver",
        "max_buffer_size",
        "max_storage_buffer_binding_size",
        "max_compute_workgroup_storage_size",
    ] {
        assert!(v.get(k).is_some(), "missing key {k} in {v}");
    }
    assert!(v["max_storage_buffer_binding_size"].as_u64().unwrap() > 0);
}

#[test]
fn unmatched_adapter_name_is_one_clear_line() {
    let out = Command::cargo_bin("phasemag")
        .unwrap()
        .args(["info", "--json"])
        .env("WGPU_ADAPTER_NAME", "nonexistent")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("nonexistent"), "{err}");
    assert!(out.stdout.is_empty());
}

/// `phasemag bench --json`: the model's keys beside the measurement's, and the plan's choices
/// for either adapter class (`--plan gpu|cpu --model-only` runs no frames, needs no adapter's
/// kernels).
#[test]
fn bench_json_keys_and_models() {
    let json = |args: &[&str]| -> serde_json::Value {
        let out = Command::cargo_bin("phasemag")
            .unwrap()
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    if crate::common::gpu().is_none() {
        return;
    }
    let size = [
        "--width",
        "1024",
        "--height",
        "1024",
        "--json",
        "--model-only",
    ];
    let gpu = json(&[&["bench", "--plan", "gpu"][..], &size[..]].concat());
    let cpu = json(&[&["bench", "--plan", "cpu"][..], &size[..]].concat());
    for (v, filters, dataflow) in [(&gpu, "computed", "round-trip"), (&cpu, "stored", "fused")] {
        let m = &v["model"];
        for k in [
            "model_bytes_per_frame",
            "model_dispatches_per_frame",
            "model_stages",
            "model_device_bytes",
        ] {
            assert!(m.get(k).is_some(), "missing {k} in {m}");
        }
        assert_eq!(m["filters"], filters, "{m}");
        assert!(
            m["dataflows"]
                .as_array()
                .unwrap()
                .iter()
                .all(|d| d == dataflow),
            "{m}"
        );
    }
    // The GPU plan at 1024², half-octave K = 8, Butterworth-2: the targets.
    let m = &gpu["model"];
    assert!(m["model_bytes_per_frame"].as_u64().unwrap() <= 1_800_000_000);
    assert!(m["model_dispatches_per_frame"].as_u64().unwrap() <= 100);
    // A short measured run keeps its keys.
    let v = json(&[
        "bench", "--width", "96", "--height", "64", "--frames", "2", "--json",
    ]);
    for k in [
        "frames_per_s",
        "ms_per_frame",
        "device_bytes",
        "gpu_ms_per_stage",
        "model_bytes_per_frame",
        "model_dispatches_per_frame",
        "model_stages",
    ] {
        assert!(v.get(k).is_some(), "missing {k} in {v}");
    }
    assert!(v["frames_per_s"].as_f64().unwrap() > 0.0);
}
