//! Driving a [`Magnifier`] over a whole clip: reference frame, the ideal filter's two passes,
//! colour, progress ([`crate::observe::Observer`]). [`magnify_recording`] does everything in one
//! call: it opens a recording, magnifies it and writes the output.
//!
//! The streaming pass is a pipeline of three threads joined by bounded queues
//! ([`QUEUE_FRAMES`] deep): a reader decodes frames and converts them to luma (YIQ for colour),
//! this thread keeps up to [`super::FRAMES_IN_FLIGHT`] frames on the GPU (each frame's upload
//! queued behind the previous frame's work, its own readback buffers), and a writer converts
//! back to RGB and encodes. Decode, GPU work and encode overlap; memory is bounded by the queue
//! depths, never by the clip length. The first error anywhere stops all three and is returned.

use std::path::{Path, PathBuf};

use super::{EngineConfig, Magnifier, MagnifyParams, FRAMES_IN_FLIGHT};
use crate::colour::{rgb_to_yiq, yiq_to_rgb};
use crate::denoise::Denoise;
use crate::error::{Error, Result};
use crate::fft::FftEngine;
use crate::frame::Frame;
use crate::gpu::Gpu;
use crate::observe::{Observer, Progress};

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

/// A check that frame `t` has the size and channels of `reference` (frame `index`).
fn same_shape(reference: &Frame, index: usize) -> impl Fn(&Frame, usize) -> Result<()> + Sync + '_ {
    move |f: &Frame, t: usize| {
        let (w, h, c) = (reference.width, reference.height, reference.channels);
        if f.width != w || f.height != h || f.channels != c {
            return Err(Error::param(
                "input",
                format!(
                    "frame {t} is {}×{}×{}, frame {index} is {w}×{h}×{c}",
                    f.width, f.height, f.channels
                ),
            ));
        }
        Ok(())
    }
}

/// How to magnify a clip: the magnification, the enhancement, which frames, how the engine runs.
#[derive(Clone, Debug)]
pub struct MagnifyJob {
    /// The magnification (α, band, frame rate, pyramid, temporal filter, …).
    pub params: MagnifyParams,
    /// Enhancement of every magnified frame.
    pub denoise: Denoise,
    /// Magnify only frames `[A, B)` (a shard); output frames keep their global numbers.
    pub range: Option<std::ops::Range<usize>>,
    /// Butterworth: frames before the range run through the filter first (outputs discarded)
    /// so its state settles.
    pub warmup: usize,
    /// The engine's overrides (dataflow, padding, coefficient cache).
    pub engine: EngineConfig,
    /// [`magnify_recording`] into an image sequence: continue an interrupted run of the same
    /// job from its staging folder's last complete frame (see [`crate::video::writer`]); do
    /// nothing when the output is already complete with the same parameters; refuse another
    /// job's output. Without a staging folder the run starts from scratch.
    pub resume: bool,
}

impl MagnifyJob {
    /// The whole clip, no enhancement, the plan's engine choices.
    pub fn new(params: MagnifyParams) -> MagnifyJob {
        MagnifyJob {
            params,
            denoise: Denoise::None,
            range: None,
            warmup: 0,
            engine: EngineConfig::default(),
            resume: false,
        }
    }
}

/// Magnify the recording at `input` into `output` (a directory of 16-bit PNG frames, `.mp4` or
/// `.mkv`; written under a staging name and moved into place when complete). The frame rate
/// is `fps` or, without it, the recording's own. Returns the plan's facts and where the time
/// went.
pub fn magnify_recording(
    gpu: &Gpu,
    input: &Path,
    output: &Path,
    fps: Option<f64>,
    job: &MagnifyJob,
    limits: &crate::video::Limits,
    observer: &dyn Observer,
) -> Result<MagnifyReport> {
    let mut src = crate::video::open(input, limits)?;
    let info = src.info().clone();
    if info.frames == 0 {
        return Err(Error::input(input, "the recording has no frames"));
    }
    let mut job = job.clone();
    job.params.fps = fps.or(info.fps).ok_or_else(|| {
        Error::param(
            "fps",
            "the input carries no frame rate; give the frame rate (--fps, frames/s)",
        )
    })?;
    job.params.validate()?;
    let fft = FftEngine::with_config(job.engine.fft_config(gpu.class()));
    let mut one_sided_levels = 0;
    let mut planned = None;
    let device_bytes = match job.params.magnification {
        super::Magnification::Eulerian => {
            let plan = Magnifier::plan(
                gpu,
                &fft,
                info.height,
                info.width,
                &job.params,
                info.frames,
                &job.engine,
            )?;
            observer.message(&format!(
                "{}×{}, {} frames at {} fps on {}; device memory {:.0} MiB (temporal state {:.0} MiB)",
                info.width,
                info.height,
                info.frames,
                job.params.fps,
                gpu.summary().adapter,
                plan.memory.total as f64 / 1048576.0,
                plan.memory.temporal_state as f64 / 1048576.0
            ));
            one_sided_levels = plan.one_sided_levels;
            let total = plan.memory.total;
            planned = Some(plan);
            total
        }
        super::Magnification::Lagrangian(spec) => {
            let plan = crate::lagrangian::LagrangianPlan::new(
                info.width,
                info.height,
                info.channels,
                &job.params,
                &spec,
                info.frames,
            )?;
            observer.message(&format!(
                "{}×{}, {} frames at {} fps on {}; Lagrangian render memory {:.0} MiB",
                info.width,
                info.height,
                info.frames,
                job.params.fps,
                gpu.summary().adapter,
                plan.render_bytes as f64 / 1048576.0
            ));
            plan.render_bytes
        }
    };
    let range = job.range.clone().unwrap_or(0..info.frames);
    let params = job_params(input, &info, &job, &range)?;
    let video = crate::video::writer::OutputFormat::from_path(output)?.is_video();
    let sink_opts = crate::video::writer::SinkOptions {
        format: None,
        fps: Some(job.params.fps),
        first_index: range.start,
        params: (!video).then(|| params.clone()),
        resume: job.resume,
    };
    let (mut sink, done) = if job.resume {
        use crate::video::writer::{create_resumable_sink, Resumable};
        match create_resumable_sink(output, &sink_opts)? {
            Resumable::Complete => {
                observer.message(&format!(
                    "{} is already complete with these parameters; nothing to do",
                    output.display()
                ));
                return Ok(MagnifyReport {
                    output: output.to_path_buf(),
                    width: info.width,
                    height: info.height,
                    frames: 0,
                    fps: job.params.fps,
                    device_bytes,
                    fft: *fft.config(),
                    one_sided_levels,
                    times: MagnifyTimes::default(),
                });
            }
            Resumable::Sink { sink, done } => (sink, done),
        }
    } else {
        (crate::video::writer::create_sink(output, &sink_opts)?, 0)
    };
    let start = range.start + done;
    let mut times = MagnifyTimes::default();
    if start < range.end {
        if done > 0 {
            // Continue where the staged frames end. Butterworth: restart its state a settling
            // time (to 1e-6 of the impulse response's peak) before that frame, or where the
            // interrupted run started its filter when that is nearer (frame 0, or a shard's
            // warm-up start); the ideal filter's shards are exact.
            let warmup = match &job.params.temporal {
                crate::magnify::Temporal::Butterworth { order } => {
                    let b = crate::temporal::butterworth::Butterworth::bandpass(
                        *order,
                        job.params.fps,
                        job.params.band.0,
                        job.params.band.1,
                    )?;
                    let settle = (b.settling_time(1e-6) * job.params.fps).ceil() as usize;
                    let first = range.start - job.warmup.min(range.start);
                    start - first.max(start.saturating_sub(settle))
                }
                crate::magnify::Temporal::Ideal => 0,
            };
            observer.message(&format!(
                "resuming at frame {start} ({done} frames already staged; warm-up {warmup} frames)"
            ));
            job.range = Some(start..range.end);
            job.warmup = warmup;
        }
        times = magnify_frames_planned(
            gpu,
            &fft,
            &job,
            info.frames,
            planned,
            |t| src.read_frame(t),
            |_, _, f| sink.write_frame(&f),
            observer,
        )?;
    }
    sink.finish()?;
    Ok(MagnifyReport {
        output: output.to_path_buf(),
        width: info.width,
        height: info.height,
        frames: range.end - start,
        fps: job.params.fps,
        device_bytes,
        fft: *fft.config(),
        one_sided_levels,
        times,
    })
}

/// The parameters that define a magnification's output, as `params.json` stores them: the
/// input (path, size, frames), the frame range and every magnification parameter.
fn job_params(
    input: &Path,
    info: &crate::video::SourceInfo,
    job: &MagnifyJob,
    range: &std::ops::Range<usize>,
) -> Result<serde_json::Value> {
    let mut map = match serde_json::to_value(&job.params) {
        Ok(serde_json::Value::Object(m)) => m,
        _ => serde_json::Map::new(),
    };
    let input = std::fs::canonicalize(input).unwrap_or_else(|_| input.to_path_buf());
    let extra = serde_json::json!({
        "command": "magnify",
        "input": input.display().to_string(),
        "input_size": [info.width, info.height, info.channels],
        "input_frames": info.frames,
        "frames": [range.start, range.end],
        "warmup": job.warmup,
        "denoise": format!("{:?}", job.denoise),
        "engine": format!("{:?}", job.engine),
    });
    if let serde_json::Value::Object(e) = extra {
        map.extend(e);
    }
    Ok(serde_json::Value::Object(map))
}

/// What [`magnify_recording`] did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MagnifyReport {
    /// Where the output is.
    pub output: PathBuf,
    /// Frame width, px.
    pub width: usize,
    /// Frame height, px.
    pub height: usize,
    /// Frames written (per α).
    pub frames: usize,
    /// Frame rate used, frames/s.
    pub fps: f64,
    /// Device memory planned, bytes.
    pub device_bytes: u64,
    /// The FFT configuration that ran (executions of rows and columns, tuning).
    pub fft: crate::fft::FftConfig,
    /// Pyramid levels (from the finest) on one-sided band crops (0: every crop symmetric
    /// about DC, as always for Lagrangian magnification, whose field keeps symmetric crops).
    pub one_sided_levels: usize,
    /// Where the time went.
    pub times: MagnifyTimes,
}

impl std::fmt::Display for MagnifyReport {
    /// The line `phasemag magnify` ends with.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let t = &self.times;
        write!(
            f,
            "wrote {} in {:.1} s (set-up {:.1} s; decode {:.1} s, GPU {:.1} s, encode {:.1} s, overlapping)",
            self.output.display(),
            t.total_s,
            t.setup_s,
            t.decode_s,
            t.gpu_s,
            t.encode_s
        )
    }
}

/// Magnify `frames` frames of `width × height` read by `read(t)`; `write(t, a, frame)` gets the
/// frame magnified by `params.alphas[a]` (and enhanced by `denoise`), same channels and
/// intensity scale as the input. The whole clip, quietly (see [`magnify_frames`]).
pub fn magnify_clip(
    gpu: &Gpu,
    fft: &FftEngine,
    params: &MagnifyParams,
    denoise: &Denoise,
    frames: usize,
    read: impl FnMut(usize) -> Result<Frame> + Send,
    write: impl FnMut(usize, usize, Frame) -> Result<()> + Send,
) -> Result<MagnifyTimes> {
    let job = MagnifyJob {
        denoise: *denoise,
        ..MagnifyJob::new(params.clone())
    };
    magnify_frames(gpu, fft, &job, frames, read, write, &crate::observe::Quiet)
}

/// Magnify a `frames`-frame clip read by `read(t)` as `job` says; `write(t, a, frame)` gets
/// frame `t` (global index) magnified by α number `a`. With `job.range` only those frames are
/// written (a shard of a long recording). Butterworth: the filter first runs over the
/// `job.warmup` frames before the range (outputs discarded) so its state settles, and the shards
/// of a recording then concatenate into one run's output within the settling error. Ideal: pass
/// 1 still sees the whole clip (the filter is defined over it), so shards are exact.
pub fn magnify_frames(
    gpu: &Gpu,
    fft: &FftEngine,
    job: &MagnifyJob,
    frames: usize,
    read: impl FnMut(usize) -> Result<Frame> + Send,
    write: impl FnMut(usize, usize, Frame) -> Result<()> + Send,
    observer: &dyn Observer,
) -> Result<MagnifyTimes> {
    magnify_frames_planned(gpu, fft, job, frames, None, read, write, observer)
}

/// [`magnify_frames`] with the Eulerian plan already made (by [`magnify_recording`], for its
/// memory message: planning designs the filter bank, ≈ 0.55-0.6 s at 1000×500). It is used
/// only where it was made for the reference frame's size and the clip's length.
#[allow(clippy::too_many_arguments)]
fn magnify_frames_planned(
    gpu: &Gpu,
    fft: &FftEngine,
    job: &MagnifyJob,
    frames: usize,
    planned: Option<super::MagnifyPlan>,
    mut read: impl FnMut(usize) -> Result<Frame> + Send,
    mut write: impl FnMut(usize, usize, Frame) -> Result<()> + Send,
    observer: &dyn Observer,
) -> Result<MagnifyTimes> {
    let start = std::time::Instant::now();
    let params = &job.params;
    let denoise = &job.denoise;
    let range = job.range.clone().unwrap_or(0..frames);
    let warmup = job.warmup;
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
    if let super::Magnification::Lagrangian(_) = params.magnification {
        return magnify_lagrangian(
            gpu, fft, job, frames, &reference, read, write, observer, start,
        );
    }
    let plan = match planned {
        Some(p) if (p.height, p.width) == (h, w) && p.clip_len == frames => p,
        _ => Magnifier::plan(gpu, fft, h, w, params, frames, &job.engine)?,
    };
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
            observer,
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
    let check = same_shape(&reference, params.reference);
    if mag.needs_analysis() {
        let pb = Progress::new(observer, "analysing", frames as u64);
        with_reader(0..frames, &mut read, &check, &decode, |(t, y, _)| {
            on_gpu.time(|| mag.analyse(gpu, t, &y))?;
            pb.inc();
            Ok(())
        })?;
        frames_read += frames;
    }
    let first = if mag.needs_analysis() {
        range.start
    } else {
        range.start - warmup.min(range.start)
    };
    let pb = Progress::new(observer, "magnifying", (range.end - first) as u64);
    let kept = range.start;
    let result = std::thread::scope(|s| -> Result<()> {
        type Done = (usize, Vec<Vec<f32>>, Chroma);
        let (wtx, wrx) = crossbeam_channel::bounded::<Done>(QUEUE_FRAMES);
        let pbw = &pb;
        let write = &mut write;
        let encode = &encode;
        let writer = s.spawn(move || -> Result<()> {
            for (t, outs, iq) in wrx {
                if t >= kept {
                    for (a, out) in outs.into_iter().enumerate() {
                        encode.time(|| write(t, a, output_frame(w, h, out, &iq)))?;
                    }
                }
                pbw.inc();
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

/// [`magnify_frames`] for Lagrangian magnification ([`crate::lagrangian`]): the ideal filter
/// measures the field of every frame first, then renders the range; Butterworth measures,
/// filters and renders each frame once (from the warm-up's start).
#[allow(clippy::too_many_arguments)]
fn magnify_lagrangian(
    gpu: &Gpu,
    fft: &FftEngine,
    job: &MagnifyJob,
    frames: usize,
    reference: &Frame,
    mut read: impl FnMut(usize) -> Result<Frame>,
    mut write: impl FnMut(usize, usize, Frame) -> Result<()>,
    observer: &dyn Observer,
    start: std::time::Instant,
) -> Result<MagnifyTimes> {
    let params = &job.params;
    let range = job.range.clone().unwrap_or(0..frames);
    let (w, h) = (reference.width, reference.height);
    let den = match &job.denoise {
        Denoise::None => None,
        _ if reference.channels != 1 => {
            return Err(Error::param(
                "denoise",
                "Lagrangian magnification enhances grey recordings only; drop --denoise or convert to grey",
            ))
        }
        m => {
            let d = crate::denoise::Denoiser::new(gpu, h, w, m)?;
            let i = gpu.buffer("denoise in", (w * h * 4) as u64)?;
            let o = gpu.buffer("denoise out", (w * h * 4) as u64)?;
            let b = d.bind(gpu, &i, &o)?;
            Some((b, i, o))
        }
    };
    let mut lag = crate::lagrangian::LagrangianMagnifier::new(gpu, fft, reference, params, frames)?;
    observer.message(&format!(
        "Lagrangian: {}×{} field nodes every {} px at level {}, {} measured; host history {:.0} MiB",
        lag.plan().grid.cols,
        lag.plan().grid.rows,
        lag.plan().grid.step,
        lag.level(),
        lag.information().iter().filter(|c| **c != [0.0; 2]).count(),
        lag.plan().history_bytes as f64 / 1048576.0
    ));
    let setup_s = start.elapsed().as_secs_f64();
    let (mut decode_s, mut gpu_s, mut encode_s, mut frames_read) = (0.0, 0.0, 0.0, 0);
    let check = same_shape(reference, params.reference);
    let first = if lag.needs_analysis() {
        let pb = Progress::new(observer, "measuring the field", frames as u64);
        for t in 0..frames {
            if observer.cancelled() {
                return Err(Error::Cancelled);
            }
            let t0 = std::time::Instant::now();
            let f = read(t)?;
            check(&f, t)?;
            let t1 = std::time::Instant::now();
            lag.analyse(t, &f)?;
            decode_s += (t1 - t0).as_secs_f64();
            gpu_s += t1.elapsed().as_secs_f64();
            frames_read += 1;
            pb.inc();
        }
        range.start
    } else {
        let first = range.start - job.warmup.min(range.start);
        lag.start_at(first);
        first
    };
    let pb = Progress::new(observer, "magnifying", (range.end - first) as u64);
    for t in first..range.end {
        if observer.cancelled() {
            return Err(Error::Cancelled);
        }
        let t0 = std::time::Instant::now();
        let f = read(t)?;
        check(&f, t)?;
        let t1 = std::time::Instant::now();
        let outs = lag.push(t, &f)?;
        let t2 = std::time::Instant::now();
        decode_s += (t1 - t0).as_secs_f64();
        gpu_s += (t2 - t1).as_secs_f64();
        frames_read += 1;
        if t >= range.start {
            for (a, mut out) in outs.into_iter().enumerate() {
                if let Some((b, i, o)) = &den {
                    gpu.write(i, 0, &out.data);
                    b.run(gpu)?;
                    out.data = gpu.read(o, 0, w * h)?;
                }
                write(t, a, out)?;
            }
        }
        encode_s += t2.elapsed().as_secs_f64();
        pb.inc();
    }
    // Where the field is least to be trusted: windows whose pixels disagree about the motion.
    if let Some(s) = lag.spread_summary(None) {
        observer.message(&format!(
            "Lagrangian field over {} frames: median motion spread {:.3} px; {} of {} measured nodes spread over {:.2} px (windows holding more than one motion: motion boundaries, occlusions, noise; the field there is least to be trusted)",
            s.frames, s.median_px, s.over, s.nodes, s.limit_px
        ));
    }
    Ok(MagnifyTimes {
        setup_s,
        decode_s,
        gpu_s,
        encode_s,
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
    observer: &dyn Observer,
) -> Result<()> {
    let params = &plan.params.clone();
    let passes = plan.ideal_passes.clone();
    let (w, h) = (reference.width, reference.height);
    let na = params.alphas.len();
    let n = w * h;
    let host = ((range.end - range.start) * na * n * 4) as f64 / 1048576.0;
    observer.message(&format!(
        "the ideal filter's state exceeds the {:.0} MiB budget: {} passes over band groups, \
         {host:.0} MiB of partial frames held on the host",
        params.state_budget_bytes as f64 / 1048576.0,
        passes.len()
    ));
    let kept = range.end - range.start;
    let mut acc = vec![vec![0.0f32; n]; kept * na];
    for (pi, active) in passes.iter().enumerate() {
        let mut mag = Magnifier::from_plan(gpu, fft, plan.clone(), Some(active.clone()), pi == 0)?;
        mag.set_reference(gpu, &reference.luma())?;
        let pb = Progress::new(
            observer,
            format!("pass {}/{} a", pi + 1, passes.len()),
            frames as u64,
        );
        for t in 0..frames {
            mag.analyse(gpu, t, &read(t)?.luma())?;
            pb.inc();
        }
        // Pass b synthesises each frame from the bins of pass a alone: only the shard's frames
        // are needed, and the accumulator is indexed from the shard's first frame.
        let pb = Progress::new(
            observer,
            format!("pass {}/{} b", pi + 1, passes.len()),
            kept as u64,
        );
        for t in range.clone() {
            let outs = mag.push(gpu, t, &read(t)?.luma())?;
            for (a, o) in outs.into_iter().enumerate() {
                for (x, y) in acc[(t - range.start) * na + a].iter_mut().zip(o) {
                    *x += y;
                }
            }
            pb.inc();
        }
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
