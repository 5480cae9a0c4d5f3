//! Magnify a recording with the library: `cargo run --release --example magnify -- INPUT OUTPUT
//! [ALPHA] [FL,FH]`. Without arguments it magnifies a small synthetic clip it writes first.

use phasemag::magnify::driver::{magnify_recording, MagnifyJob};
use phasemag::magnify::{MagnifyParams, Temporal};
use phasemag::observe::Observer;

/// Prints progress every tenth of a task, and messages.
struct Print;

impl Observer for Print {
    fn progress(&self, task: &str, done: u64, total: u64) {
        if total > 0 && (done * 10 / total) != ((done.max(1) - 1) * 10 / total) {
            eprintln!("{task}: {done}/{total}");
        }
    }
    fn message(&self, line: &str) {
        eprintln!("{line}");
    }
}

fn main() -> phasemag::error::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (input, output) = match (args.first(), args.get(1)) {
        (Some(i), Some(o)) => (i.into(), o.into()),
        _ => {
            let dir = std::env::temp_dir().join("phasemag-example");
            let small = phasemag::video::synth::SynthParams {
                width: 128,
                height: 96,
                box_size: 40.0,
                frames: 25,
                ..Default::default()
            };
            // A fresh folder each run (the writers never overwrite a non-empty folder).
            let _ = std::fs::remove_dir_all(&dir);
            let clip = phasemag::video::synth::write_synth(&dir.join("clip"), &small)?;
            (clip, dir.join("magnified"))
        }
    };
    let alpha: f64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(10.0);
    let band = args
        .get(3)
        .and_then(|b| b.split_once(','))
        .and_then(|(l, h)| Some((l.parse().ok()?, h.parse().ok()?)))
        .unwrap_or((4.0, 6.0));
    let gpu = phasemag::gpu::Gpu::new()?;
    // α, band in Hz; the frame rate comes from the recording.
    let mut params = MagnifyParams::for_recording(alpha, band);
    params.temporal = Temporal::Butterworth { order: 2 };
    let job = MagnifyJob::new(params);
    let limits = phasemag::video::Limits::default();
    let report = magnify_recording(&gpu, &input, &output, None, &job, &limits, &Print)?;
    println!("{report}");
    Ok(())
}
