//! Memory stays flat while a long clip streams through the pipelined magnifier (Butterworth,
//! 128×128, half-octave): host RSS (which on lavapipe includes device memory) at the checkpoint
//! and at the end differ by less than 16 MiB, the device buffers held (measured by the `Gpu`'s
//! ledger) are the same at the checkpoint and at the last frame, and the device-memory plan does
//! not depend on the clip length. The suite runs 1,000 frames (checkpoint at 250);
//! `make test-long` runs the 5,000 (checkpoint at 1,000), and the modes peak-memory
//! check at the end of the file.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::common::gpu;
use phasemag::fft::FftEngine;
use phasemag::frame::Frame;
use phasemag::magnify::driver::magnify_clip;
use phasemag::magnify::{Magnifier, MagnifyParams, Temporal};
use phasemag::video::synth::{render_frame, SynthParams};

fn rss_kib() -> u64 {
    crate::video_common::rss_kb().expect("VmRSS in /proc/self/status")
}

fn stream(frames: usize, checkpoint: usize) {
    if gpu().is_none() {
        return;
    }
    // A device of its own: its buffer ledger then counts only this stream (tests of this file
    // may run at once).
    let g = &phasemag::gpu::Gpu::new().expect("a second device on the adapter");
    let fft = FftEngine::new(g);
    let sp = SynthParams {
        width: 128,
        height: 128,
        box_size: 56.0,
        p2p: 1.0,
        ..SynthParams::default()
    };
    let distinct: Vec<Vec<f32>> = (0..25)
        .map(|t| render_frame(&sp, sp.time(t)).data)
        .collect();
    let mut p = MagnifyParams::new(10.0, (4.0, 6.0), 125.0);
    p.temporal = Temporal::Butterworth { order: 2 };
    let plan_short = Magnifier::memory_estimate(128, 128, &p, 100).unwrap().total;
    let plan_long = Magnifier::memory_estimate(128, 128, &p, frames)
        .unwrap()
        .total;
    assert_eq!(
        plan_short, plan_long,
        "device memory must not depend on the clip length"
    );
    let at_checkpoint = AtomicU64::new(0);
    let device_at = [AtomicU64::new(0), AtomicU64::new(0)];
    let mut sum = 0.0f64;
    let mut written = 0usize;
    let t0 = std::time::Instant::now();
    magnify_clip(
        g,
        &fft,
        &p,
        &phasemag::denoise::Denoise::None,
        frames,
        |t| {
            if t == checkpoint {
                at_checkpoint.store(rss_kib(), Ordering::Relaxed);
                device_at[0].store(g.buffer_bytes().live, Ordering::Relaxed);
            }
            if t + 1 == frames {
                device_at[1].store(g.buffer_bytes().live, Ordering::Relaxed);
            }
            Ok(Frame::grey(128, 128, distinct[t % 25].clone()))
        },
        |_, _, f| {
            sum += f.data[128 * 64 + 64] as f64;
            written += 1;
            Ok(())
        },
    )
    .unwrap();
    let end = rss_kib();
    let mid = at_checkpoint.load(Ordering::Relaxed);
    let secs = t0.elapsed().as_secs_f64();
    eprintln!(
        "{frames} frames of 128×128 (Butterworth, half-octave): host RSS {mid} KiB at frame \
         {checkpoint}, {end} KiB at frame {frames} ({:+} KiB); device buffers {} B at frame \
         {checkpoint}, {} B at frame {frames}; device plan {:.1} MiB for any length; {:.1} \
         frames/s",
        end as i64 - mid as i64,
        device_at[0].load(Ordering::Relaxed),
        device_at[1].load(Ordering::Relaxed),
        plan_long as f64 / 1048576.0,
        frames as f64 / secs
    );
    assert_eq!(written, frames);
    assert!(sum.is_finite());
    assert!(mid > 0);
    assert!(end < mid + 16 * 1024, "RSS grew from {mid} to {end} KiB");
    let (dev_mid, dev_end) = (
        device_at[0].load(Ordering::Relaxed),
        device_at[1].load(Ordering::Relaxed),
    );
    assert!(dev_mid > 0);
    assert_eq!(
        dev_mid, dev_end,
        "device buffers changed from {dev_mid} to {dev_end} bytes"
    );
}

#[test]
fn thousand_frames_stream_in_flat_memory() {
    stream(1000, 250);
}

#[test]
#[ignore = "5,000 frames take 2-7 minutes on lavapipe: make test-long"]
fn five_thousand_frames_stream_in_flat_memory() {
    stream(5000, 1000);
}

/// Peak RSS of this process since the last reset, KiB.
fn peak_rss_kib() -> u64 {
    crate::video_common::peak_rss_kb().expect("VmHWM in /proc/self/status")
}

/// `phasemag modes` on the cantilever synthetic (256×96, 384 points, both axes): peak RSS of
/// 4,000 frames within 1.15× of 1,000 frames' (the bound). Each run starts from a reset
/// peak (`/proc/self/clear_refs`); the shorter runs first, from a fresh process, and the longer
/// one after it also carries what the allocator kept, so the ratio errs high. 4,000 frames take
/// ≈ 2.5 minutes on lavapipe: `make test-long`.
#[test]
#[ignore = "4,000 frames of modes take ≈ 2.5 minutes on lavapipe: make test-long"]
fn modes_memory_is_flat_in_the_clip_length() {
    use phasemag::modes::{run_modes, ModesParams};
    use phasemag::video::cantilever::{Cantilever, CantileverParams};
    let Some(g) = gpu() else { return };
    let mut peaks = Vec::new();
    for frames in [1000, 4000] {
        let mut src = Cantilever::new(CantileverParams {
            frames,
            ..Default::default()
        })
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        std::fs::write("/proc/self/clear_refs", "5").expect("reset the peak RSS");
        let before = peak_rss_kib();
        let r = run_modes(
            g,
            &mut src,
            "cantilever",
            &dir.path().join("modes"),
            &ModesParams::default(),
            &phasemag::observe::Quiet,
        )
        .unwrap();
        let peak = peak_rss_kib();
        eprintln!(
            "modes, {frames} frames (segment {}): peak RSS {peak} KiB ({before} KiB at the start)",
            r.segment
        );
        peaks.push(peak);
    }
    let ratio = peaks[1] as f64 / peaks[0] as f64;
    eprintln!("4,000 against 1,000 frames: {ratio:.3}×");
    assert!(ratio <= 1.15, "peak RSS {ratio:.3}× for 4× the frames");
}
