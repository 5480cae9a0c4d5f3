//! Streaming: a 20 000-frame MRAW read end to end with bounded resident memory.
//! (Alone in its own test binary so no other test disturbs the RSS figures.)

use crate::video_common::*;
use phasemag::video::{open, FrameSource, Limits};

#[test]
fn long_mraw_streams_with_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h, n) = (32usize, 32usize, 20_000usize);
    std::fs::write(
        dir.path().join("long.cih"),
        cih_text(w, h, n, 8, 10000.0, 1),
    )
    .unwrap();
    // Frame k holds (k mod 251) + pixel index, so every frame is checkable.
    let mut data = Vec::with_capacity(w * h * n);
    for k in 0..n {
        data.extend((0..w * h).map(|i| ((k % 251) + i) as u8));
    }
    std::fs::write(dir.path().join("long.mraw"), &data).unwrap();
    drop(data);

    let mut src = open(&dir.path().join("long.cih"), &Limits::default()).unwrap();
    assert_eq!(src.info().frames, n);
    let (mut rss_at_1000, mut peak) = (0u64, 0u64);
    for (k, f) in src.frames(0..n).enumerate() {
        let f = f.unwrap();
        assert_eq!(f.data[3], ((k % 251 + 3) as u8) as f32 / 255.0, "frame {k}");
        if (k + 1) % 1000 == 0 {
            let rss = rss_kb().expect("VmRSS in /proc/self/status");
            if k + 1 == 1000 {
                rss_at_1000 = rss;
            }
            peak = peak.max(rss);
        }
    }
    let rss_at_end = rss_kb().unwrap();
    println!(
        "VmRSS after frame 1000: {rss_at_1000} kB; after frame 20000: {rss_at_end} kB (growth {} kB; peak sampled every 1000 frames {peak} kB; file {} kB)",
        rss_at_end as i64 - rss_at_1000 as i64,
        w * h * n / 1024
    );
    // The file is 20 000 kB; reading it must not leave it resident. The kernel may map up to
    // one 2 MiB page-cache folio ahead at a time, hence the transient allowance.
    assert!(
        rss_at_end <= rss_at_1000 + 1024,
        "resident memory grew from {rss_at_1000} kB to {rss_at_end} kB"
    );
    assert!(peak <= rss_at_1000 + 4096, "peak resident memory {peak} kB");
}
