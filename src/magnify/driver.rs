//! Driving a [`Magnifier`] over a whole clip: reference frame, the ideal filter's two passes,
//! colour, progress.
//!
//! The streaming pass is a pipeline of three threads joined by bounded queues
//! ([`QUEUE_FRAMES`] deep): a reader decodes frames and converts them to luma (YIQ for colour),
//! this thread keeps up to [`super::FRAMES_IN_FLIGHT`] frames on the GPU (each frame's upload
//! queued behind the previous frame's work, its own readback buffers), and a writer converts
//! back to RGB and encodes. Decode, GPU work and encode overlap; memory is bounded by the queue
//! depths, never by the clip length. The first error anywhere stops all three and is returned.

use indicatif::{ProgressBar, ProgressStyle};

use super::colour::{rgb_to_yiq, yiq_to_rgb};
use super::{Magnifier, MagnifyParams, FRAMES_IN_FLIGHT};
use crate::error::{Error, Result};
use crate::fft::FftEngine;
use crate::frame::Frame;
use crate::gpu::Gpu;

/// Depth of the reader and writer queues, frames.
pub const QUEUE_FRAMES: usize = 4;

/// Where a magnification's wall time went, seconds.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct MagnifyTimes {
    /// Planning, pipelines, buffers and the reference frame.
    pub setup_s: f64,
    /// Reading and converting input frames (the reader thread, overlapping the GPU).
    pub decode_s: f64,
    /// Submitting frames and waiting for the GPU's results (this thread).
    pub gpu_s: f64,
    /// Converting and writing output frames (the writer thread, overlapping the GPU).
    pub encode_s: f64,
    /// Everything, start to end.
    pub total_s: f64,
    /// Input frames read (the ideal filter reads each twice).
    pub frames_read: usize,
}

/// A clock shared by a thread that adds its busy time.
#[derive(Default)]
struct Busy(std::sync::atomic::AtomicU64);

impl Busy {
    fn time<T>(&self, f: impl FnOnce() -> T) -> T {
        let t0 = std::time::Instant::now();
        let r = f();
        self.0.fetch_add(
            t0.elapsed().as_nanos() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
        r
    }

    fn secs(&self) -> f64 {
        self.0.load(std::sync::atomic::Ordering::Relaxed) as f64 * 1e-9
    }
}

/// The I and Q planes of a colour frame (YIQ), kept beside its luma while it is magnified.
type Chroma = Option<(Vec<f32>, Vec<f32>)>;

/// A decoded frame ready for the GPU: index, luma, chroma.
type Decoded = (usize, Vec<f32>, Chroma);

fn split_luma(f: Frame) -> (Vec<f32>, Chroma) {
    if f.channels == 3 {
        let [y, i, q] = rgb_to_yiq(&f.data);
        (y, Some((i, q)))
    } else {
        let luma = if f.channels == 1 { f.data } else { f.luma() };
        (luma, None)
    }
}

/// A magnified luma frame back in the input's channels (RGB from YIQ with the frame's chroma).
fn output_frame(w: usize, h: usize, luma: Vec<f32>, chroma: &Chroma) -> Frame {
    match chroma {
        Some((i, q)) => Frame {
            width: w,
            height: h,
            channels: 3,
            data: yiq_to_rgb(&luma, i, q),
        },
        None => Frame::grey(w, h, luma),
    }
}

/// Decode `range` on a reader thread and give each frame to `each` on this thread, in order.
fn with_reader<R>(
    range: std::ops::Range<usize>,
    read: &mut R,
    check: &(dyn Fn(&Frame, usize) -> Result<()> + Sync),
    decode: &Busy,
    mut each: impl FnMut(Decoded) -> Result<()>,
) -> Result<()>
where
    R: FnMut(usize) -> Result<Frame> + Send,
{
    std::thread::scope(|s| {
        let (tx, rx) = crossbeam_channel::bounded::<Result<Decoded>>(QUEUE_FRAMES);
        let reader = s.spawn(move || {
            for t in range {
                let r = decode.time(|| {
                    read(t).and_then(|f| {
                        check(&f, t)?;
                        let (y, iq) = split_luma(f);
                        Ok((t, y, iq))
                    })
                });
                let stop = r.is_err();
                if tx.send(r).is_err() || stop {
                    break;
                }
            }
        });
        let mut result = Ok(());
        for msg in rx.iter() {
            if let Err(e) = msg.and_then(&mut each) {
                result = Err(e);
                break;
            }
        }
        drop(rx);
        reader
            .join()
            .map_err(|_| Error::param("input", "the reader thread panicked"))?;
        result
    })
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(
            "{msg:12} [{bar:40}] {pos}/{len} frames, {per_sec}, ETA {eta}",
        )
        .expect("progress template")
        .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// Magnify `frames` frames of `width × height` read by `read(t)`; `write(t, a, frame)` gets the
/// frame magnified by `params.alphas[a]` (and enhanced by `denoise`), same channels and
/// intensity scale as the input.
pub fn magnify_clip(
    gpu: &Gpu,
    fft: &FftEngine,
    params: &MagnifyParams,
    denoise: &crate::denoise::Denoise,
    frames: usize,
    read: impl FnMut(usize) -> Result<Frame> + Send,
    write: impl FnMut(usize, usize, Frame) -> Result<()> + Send,
) -> Result<MagnifyTimes> {
    magnify_range(gpu, fft, params, denoise, frames, 0..frames, 0, read, write)
}

/// Magnify only frames `range` of a `frames`-frame clip (a shard of a long recording);
/// `write` gets global frame indices. Butterworth: the filter first runs over the `warmup`
/// frames before `range.start` (outputs discarded) so its state settles, and the shards of a
/// recording then concatenate into one run's output within the settling error. Ideal: pass 1
/// still sees the whole clip (the filter is defined over it), so shards are exact.
#[allow(clippy::too_many_arguments)]
pub fn magnify_range(
    gpu: &Gpu,
    fft: &FftEngine,
    params: &MagnifyParams,
    denoise: &crate::denoise::Denoise,
    frames: usize,
    range: std::ops::Range<usize>,
    warmup: usize,
    mut read: impl FnMut(usize) -> Result<Frame> + Send,
    mut write: impl FnMut(usize, usize, Frame) -> Result<()> + Send,
) -> Result<MagnifyTimes> {
    let start = std::time::Instant::now();
    params.validate()?;
    if range.start >= range.end || range.end > frames {
        return Err(Error::param(
            "frames",
            format!(
                "range {}..{} is empty or outside the {frames}-frame clip",
                range.start, range.end
            ),
        ));
    }
    if frames == 0 {
        return Err(Error::param("input", "the clip has no frames"));
    }
    if params.reference >= frames {
        return Err(Error::param(
            "reference",
            format!(
                "reference frame {} is outside the {frames}-frame clip",
                params.reference
            ),
        ));
    }
    let reference = read(params.reference)?;
    let (w, h) = (reference.width, reference.height);
    let plan = Magnifier::plan(
        gpu,
        fft,
        h,
        w,
        params,
        frames,
        &super::EngineConfig::default(),
    )?;
    if plan.ideal_passes.len() > 1 {
        let passes = plan.ideal_passes.len();
        magnify_in_passes(
            gpu,
            fft,
            plan,
            denoise,
            frames,
            range.clone(),
            &reference,
            read,
            write,
        )?;
        return Ok(MagnifyTimes {
            total_s: start.elapsed().as_secs_f64(),
            frames_read: passes * (frames + range.len()) + range.len(),
            ..Default::default()
        });
    }
    let mut mag = Magnifier::from_plan(gpu, fft, plan, None, true)?;
    mag.set_denoise(gpu, denoise)?;
    mag.set_reference(gpu, &reference.luma())?;
    gpu.wait()?;
    let setup_s = start.elapsed().as_secs_f64();
    let (decode, encode, on_gpu) = (Busy::default(), Busy::default(), Busy::default());
    let mut frames_read = 0;
    let check = |f: &Frame, t: usize| -> Result<()> {
        if f.width != w || f.height != h || f.channels != reference.channels {
            return Err(Error::param(
                "input",
                format!(
                    "frame {t} is {}×{}×{}, frame {} is {w}×{h}×{}",
                    f.width, f.height, f.channels, params.reference, reference.channels
                ),
            ));
        }
        Ok(())
    };
    if mag.needs_analysis() {
        let pb = progress(frames as u64, "analysing");
        with_reader(0..frames, &mut read, &check, &decode, |(t, y, _)| {
            on_gpu.time(|| mag.analyse(gpu, t, &y))?;
            pb.inc(1);
            Ok(())
        })?;
        frames_read += frames;
        pb.finish_and_clear();
    }
    let first = if mag.needs_analysis() {
        range.start
    } else {
        range.start - warmup.min(range.start)
    };
    let pb = progress((range.end - first) as u64, "magnifying");
    let kept = range.start;
    let result = std::thread::scope(|s| -> Result<()> {
        type Done = (usize, Vec<Vec<f32>>, Chroma);
        let (wtx, wrx) = crossbeam_channel::bounded::<Done>(QUEUE_FRAMES);
        let pbw = pb.clone();
        let write = &mut write;
        let encode = &encode;
        let writer = s.spawn(move || -> Result<()> {
            for (t, outs, iq) in wrx {
                if t >= kept {
                    for (a, out) in outs.into_iter().enumerate() {
                        encode.time(|| write(t, a, output_frame(w, h, out, &iq)))?;
                    }
                }
                pbw.inc(1);
            }
            Ok(())
        });
        let mut waiting: std::collections::VecDeque<(usize, Chroma)> = Default::default();
        let on_gpu = &on_gpu;
        let hand_over =
            |mag: &mut Magnifier, waiting: &mut std::collections::VecDeque<_>| -> Result<()> {
                let outs = on_gpu.time(|| mag.collect(gpu))?;
                let (t, iq) = waiting.pop_front().expect("a frame in flight");
                // A closed queue means the writer stopped on an error (returned below).
                wtx.send((t, outs, iq))
                    .map_err(|_| Error::param("output", "the writer stopped"))
            };
        let gpu_result = with_reader(
            first..range.end,
            &mut read,
            &check,
            &decode,
            |(t, y, iq)| {
                if mag.in_flight() >= FRAMES_IN_FLIGHT {
                    hand_over(&mut mag, &mut waiting)?;
                }
                on_gpu.time(|| mag.submit(gpu, t, &y))?;
                waiting.push_back((t, iq));
                Ok(())
            },
        )
        .and_then(|()| {
            while !waiting.is_empty() {
                hand_over(&mut mag, &mut waiting)?;
            }
            Ok(())
        });
        drop(wtx);
        let write_result = writer
            .join()
            .map_err(|_| Error::param("output", "the writer thread panicked"))?;
        // The writer's own error explains a stop better than the closed queue it caused.
        write_result?;
        gpu_result
    });
    pb.finish_and_clear();
    result?;
    frames_read += range.end - first;
    Ok(MagnifyTimes {
        setup_s,
        decode_s: decode.secs(),
        gpu_s: on_gpu.secs(),
        encode_s: encode.secs(),
        total_s: start.elapsed().as_secs_f64(),
        frames_read,
    })
}

/// The ideal filter over band-group passes (see [`super::MagnifyPlan::ideal_passes`]): each
/// pass runs both phases over the clip for its groups; the partial frames are summed on the
/// host, then enhanced and written.
#[allow(clippy::too_many_arguments)]
fn magnify_in_passes(
    gpu: &Gpu,
    fft: &FftEngine,
    plan: super::MagnifyPlan,
    denoise: &crate::denoise::Denoise,
    frames: usize,
    range: std::ops::Range<usize>,
    reference: &Frame,
    mut read: impl FnMut(usize) -> Result<Frame>,
    mut write: impl FnMut(usize, usize, Frame) -> Result<()>,
) -> Result<()> {
    let params = &plan.params.clone();
    let passes = plan.ideal_passes.clone();
    let (w, h) = (reference.width, reference.height);
    let na = params.alphas.len();
    let n = w * h;
    let host = ((range.end - range.start) * na * n * 4) as f64 / 1048576.0;
    eprintln!(
        "phasemag: the ideal filter's state exceeds the {:.0} MiB budget: {} passes over band \
         groups, {host:.0} MiB of partial frames held on the host",
        params.state_budget_bytes as f64 / 1048576.0,
        passes.len()
    );
    let kept = range.end - range.start;
    let mut acc = vec![vec![0.0f32; n]; kept * na];
    for (pi, active) in passes.iter().enumerate() {
        let mut mag = Magnifier::from_plan(gpu, fft, plan.clone(), Some(active.clone()), pi == 0)?;
        mag.set_reference(gpu, &reference.luma())?;
        let pb = progress(
            frames as u64,
            &format!("pass {}/{} a", pi + 1, passes.len()),
        );
        for t in 0..frames {
            mag.analyse(gpu, t, &read(t)?.luma())?;
            pb.inc(1);
        }
        pb.finish_and_clear();
        // Pass b synthesises each frame from the bins of pass a alone: only the shard's frames
        // are needed, and the accumulator is indexed from the shard's first frame.
        let pb = progress(kept as u64, &format!("pass {}/{} b", pi + 1, passes.len()));
        for t in range.clone() {
            let outs = mag.push(gpu, t, &read(t)?.luma())?;
            for (a, o) in outs.into_iter().enumerate() {
                for (x, y) in acc[(t - range.start) * na + a].iter_mut().zip(o) {
                    *x += y;
                }
            }
            pb.inc(1);
        }
        pb.finish_and_clear();
    }
    let den = match denoise {
        crate::denoise::Denoise::None => None,
        m => {
            let d = crate::denoise::Denoiser::new(gpu, h, w, m)?;
            let i = gpu.buffer("denoise in", (n * 4) as u64)?;
            let o = gpu.buffer("denoise out", (n * 4) as u64)?;
            let b = d.bind(gpu, &i, &o)?;
            Some((b, i, o))
        }
    };
    for t in range.clone() {
        let (_, iq) = split_luma(read(t)?);
        for a in 0..na {
            let mut y = std::mem::take(&mut acc[(t - range.start) * na + a]);
            if let Some((b, i, o)) = &den {
                gpu.write(i, 0, &y);
                b.run(gpu)?;
                y = gpu.read(o, 0, n)?;
            }
            write(t, a, output_frame(w, h, y, &iq))?;
        }
    }
    Ok(())
}
