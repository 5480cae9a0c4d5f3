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
