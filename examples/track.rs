//! Track an ROI through a recording with the library: `cargo run --release --example track --
//! INPUT [x,y,w,h] [klt|centroid|centroid-weighted|phase]`. Without arguments it tracks the
//! square of a small synthetic clip it writes first, and compares with the synthetic's truth.

use phasemag::track::{track_recording, Roi, TrackJob, TrackerKind, TrackerOptions};

fn main() -> phasemag::error::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = std::env::temp_dir().join("phasemag-example-track");
    let (input, roi) = match args.first() {
        Some(i) => (i.into(), args.get(1).map(|r| Roi::parse(r)).transpose()?),
        None => {
            let small = phasemag::video::synth::SynthParams {
                width: 128,
                height: 96,
                box_size: 40.0,
                p2p: 2.0,
                frames: 25,
                ..Default::default()
            };
            let _ = std::fs::remove_dir_all(&dir); // a fresh clip each run
            let clip = phasemag::video::synth::write_synth(&dir.join("clip"), &small)?;
            (clip, Some(Roi::new(34, 18, 60, 60)))
        }
    };
    let kind: TrackerKind = args
        .get(2)
        .map(|k| k.parse())
        .transpose()?
        .unwrap_or(TrackerKind::Klt);
    let job = TrackJob {
        kind,
        options: TrackerOptions {
            roi,
            ..Default::default()
        },
        reference_frame: 0,
        fps: None,
        mm_per_px: None,
    };
    let gpu = if kind.needs_gpu() {
        Some(phasemag::gpu::Gpu::new()?)
    } else {
        None
    };
    std::fs::create_dir_all(&dir).map_err(|e| phasemag::Error::io(&dir, e))?;
    let csv = dir.join("track.csv");
    let limits = phasemag::video::Limits::default();
    let summary = track_recording(
        &input,
        &csv,
        &job,
        &limits,
        gpu.as_ref(),
        &phasemag::observe::Quiet,
    )?;
    println!("{summary}");
    Ok(())
}
