//! The streaming engine: frames in flight on the GPU come back in order and equal the
//! one-at-a-time results; reader and writer threads stop cleanly on the first error.

use crate::common::gpu;
use phasemag::error::Error;
use phasemag::fft::FftEngine;
use phasemag::frame::Frame;
use phasemag::magnify::driver::magnify_clip;
use phasemag::magnify::{Magnifier, MagnifyParams, Temporal, FRAMES_IN_FLIGHT};
use phasemag::pyramid::{Pyramid, PyramidSpec};

fn clip(n: usize, h: usize, w: usize) -> Vec<Vec<f32>> {
    (0..n)
        .map(|t| {
            let dx = 0.4 * (2.0 * std::f32::consts::PI * 3.0 * t as f32 / 30.0).sin();
            (0..h * w)
                .map(|i| {
                    let (y, x) = ((i / w) as f32, (i % w) as f32);
                    0.5 + 0.3 * ((x - dx) * 0.31).sin() * (y * 0.17).cos()
                })
                .collect()
        })
        .collect()
}

fn params() -> MagnifyParams {
    let mut p = MagnifyParams::new(5.0, (2.0, 4.0), 30.0);
    p.alphas = vec![2.0, 5.0];
    p.pyramid = PyramidSpec::new(Pyramid::Octave);
    p.temporal = Temporal::Butterworth { order: 2 };
    p
}

#[test]
fn frames_in_flight_match_one_at_a_time() {
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    let (h, w, n) = (48, 64, 12);
    let frames = clip(n, h, w);
    let p = params();
    let mut a = Magnifier::new(g, &fft, h, w, &p, n).unwrap();
    a.set_reference(g, &frames[0]).unwrap();
    let one: Vec<Vec<Vec<f32>>> = (0..n).map(|t| a.push(g, t, &frames[t]).unwrap()).collect();
    let mut b = Magnifier::new(g, &fft, h, w, &p, n).unwrap();
    b.set_reference(g, &frames[0]).unwrap();
    let mut many = Vec::new();
    for (t, frame) in frames.iter().enumerate() {
        if b.in_flight() == FRAMES_IN_FLIGHT {
            // A further frame is refused until one is collected.
            assert!(b.submit(g, t, frame).is_err());
            many.push(b.collect(g).unwrap());
        }
        b.submit(g, t, frame).unwrap();
    }
    assert_eq!(b.in_flight(), FRAMES_IN_FLIGHT);
    while let Some(o) = b.flush(g).unwrap() {
        many.push(o);
    }
    assert_eq!(many.len(), n);
    for t in 0..n {
        assert_eq!(one[t], many[t], "frame {t}");
    }
}

#[test]
fn pipeline_output_in_order_and_errors_stop_it() {
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    let (h, w, n) = (48, 64, 10);
    let frames = clip(n, h, w);
    let p = params();
    let mut got = Vec::new();
    magnify_clip(
        g,
        &fft,
        &p,
        &phasemag::denoise::Denoise::None,
        n,
        |t| Ok(Frame::grey(w, h, frames[t].clone())),
        |t, a, f| {
            got.push((t, a, f.data));
            Ok(())
        },
    )
    .unwrap();
    let order: Vec<(usize, usize)> = got.iter().map(|(t, a, _)| (*t, *a)).collect();
    let want: Vec<(usize, usize)> = (0..n).flat_map(|t| [(t, 0), (t, 1)]).collect();
    assert_eq!(order, want);
    let mut m = Magnifier::new(g, &fft, h, w, &p, n).unwrap();
    m.set_reference(g, &frames[0]).unwrap();
    for (t, frame) in frames.iter().enumerate() {
        let o = m.push(g, t, frame).unwrap();
        assert_eq!(o[1], got[2 * t + 1].2, "frame {t}");
    }

    // A reader error at frame 6 is returned as is.
    let e = magnify_clip(
        g,
        &fft,
        &p,
        &phasemag::denoise::Denoise::None,
        n,
        |t| {
            if t == 6 {
                Err(Error::param("input", "frame 6 is damaged"))
            } else {
                Ok(Frame::grey(w, h, frames[t].clone()))
            }
        },
        |_, _, _| Ok(()),
    )
    .unwrap_err();
    assert!(e.to_string().contains("frame 6 is damaged"), "{e}");

    // A writer error stops reading and GPU work (bounded queues: only the frames already
    // queued or in flight are read); its own message comes back.
    let long = clip(60, h, w);
    let mut reads = 0;
    let e = magnify_clip(
        g,
        &fft,
        &p,
        &phasemag::denoise::Denoise::None,
        long.len(),
        |t| {
            reads += 1;
            Ok(Frame::grey(w, h, long[t].clone()))
        },
        |t, _, _| {
            if t == 2 {
                Err(Error::param("output", "disk full"))
            } else {
                Ok(())
            }
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("disk full"), "{e}");
    assert!(
        reads < 30,
        "{reads} of 60 frames read after the writer failed at frame 2"
    );
}
