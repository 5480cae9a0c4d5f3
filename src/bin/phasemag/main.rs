//! The `phasemag` command line: parse, call the library, print results and errors with their
//! causes. Everything the commands do is a library call; this file only turns flags into the
//! library's types and its results into text or JSON.

mod args;

use std::process::ExitCode;

use args::*;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use phasemag::error::Result;
use phasemag::gpu::{Gpu, GpuOptions};
use phasemag::observe::Observer;
use phasemag::{bench, metrics, study, track, video};

/// Progress bars on stderr (hidden when stderr is not a terminal) and messages.
#[derive(Default)]
struct Bars(std::sync::Mutex<Option<(String, ProgressBar)>>);

impl Observer for Bars {
    fn progress(&self, task: &str, done: u64, total: u64) {
        let mut b = self.0.lock().expect("progress bar");
        if b.as_ref().is_none_or(|(t, _)| t != task) {
            let style = "{msg:12} [{bar:40}] {pos}/{len} frames, {per_sec}, ETA {eta}";
            let pb = ProgressBar::new(total).with_message(task.to_string());
            pb.set_style(
                ProgressStyle::with_template(style)
                    .expect("template")
                    .progress_chars("=> "),
            );
            *b = Some((task.to_string(), pb));
        }
        let (_, pb) = b.as_ref().expect("set above");
        pb.set_position(done);
        if done >= total {
            pb.finish_and_clear();
        }
    }

    fn message(&self, line: &str) {
        eprintln!("phasemag: {line}");
    }
}

/// Whether `open_gpu` keeps a pipeline cache (set once from the command line).
static PIPELINE_CACHE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();

/// The GPU, with compiled pipelines cached in the user's cache directory (unless
/// `--no-pipeline-cache`).
fn open_gpu(mut options: GpuOptions) -> Result<Gpu> {
    if *PIPELINE_CACHE.get().unwrap_or(&false) {
        options.pipeline_cache = GpuOptions::user_cache_dir();
    }
    Gpu::with_options(options)
}

/// Keep the compiled pipelines for the next run (a failure only costs that run the compile).
fn save_pipelines(gpu: &Gpu) {
    if let Err(e) = gpu.save_pipeline_cache() {
        eprintln!("phasemag: could not save the pipeline cache: {e}");
    }
}

fn print_json<T: serde::Serialize>(v: &T) {
    use std::io::Write;
    // A closed pipe (`| head`) is not an error worth a panic.
    let _ = writeln!(
        std::io::stdout(),
        "{}",
        serde_json::to_string_pretty(v).expect("serialisable")
    );
}

/// JSON or the human-readable text.
fn show<T: serde::Serialize + std::fmt::Display>(v: &T, json: bool) {
    if json {
        print_json(v);
    } else {
        println!("{v}");
    }
}

fn magnify(c: &MagnifyCmd) -> Result<()> {
    let (a, d) = (&c.args, &c.denoise);
    if std::env::args().any(|x| x == "--reference") {
        eprintln!("phasemag: --reference is deprecated for magnify; use --reference-frame");
    }
    let mut job = phasemag::magnify::driver::MagnifyJob::new(a.params()?);
    job.denoise = d.method(a.denoise)?;
    job.range = a.frames.clone();
    job.warmup = a.warmup;
    job.resume = c.resume;
    let gpu = open_gpu(Default::default())?;
    job.engine = a.engine.config(gpu.class());
    let fps = a.temporal.fps;
    let lim = c.limits.limits();
    let r = phasemag::magnify::driver::magnify_recording(
        &gpu,
        &c.input,
        &c.output,
        fps,
        &job,
        &lim,
        &Bars::default(),
    )?;
    save_pipelines(&gpu);
    eprintln!("phasemag: {r}");
    Ok(())
}

fn track_cmd(a: &TrackArgs) -> Result<()> {
    use phasemag::track::centroid::{CentroidOptions, ThresholdMode};
    let kind = a.method;
    let job = track::TrackJob {
        kind,
        options: track::TrackerOptions {
            roi: a.roi.as_deref().map(track::Roi::parse).transpose()?,
            centroid: CentroidOptions {
                threshold: a
                    .threshold
                    .map(ThresholdMode::Fixed)
                    .unwrap_or(ThresholdMode::Otsu),
                polarity: a.polarity,
                weighted: a.weighted,
                ..CentroidOptions::default()
            },
            klt: Default::default(),
        },
        reference_frame: a.reference_frame,
        fps: a.fps,
        mm_per_px: a.mm_per_px,
    };
    let gpu = if kind.needs_gpu() {
        Some(open_gpu(Default::default())?)
    } else {
        None
    };
    let s = track::track_recording(
        &a.input,
        &a.output,
        &job,
        &a.limits.limits(),
        gpu.as_ref(),
        &Bars::default(),
    )?;
    if let Some(g) = &gpu {
        save_pipelines(g);
    }
    show(&s, a.json);
    Ok(())
}

fn sweep(a: &SweepArgs) -> Result<()> {
    let alphas = study::setup::parse_alphas(&a.alphas)?;
    let mut magnify =
        a.temporal
            .params(alphas.first().copied().unwrap_or(0.0), a.band, &a.pyramid)?;
    magnify.fps = a.temporal.fps.unwrap_or(f64::NAN);
    use phasemag::util::parse_list as list;
    let truth = study::TruthSpec::from_files(a.truth.as_deref(), a.reference.as_deref())?;
    let config = study::StudyConfig {
        input: match &a.input {
            Some(p) => study::StudyInput::Recording(p.clone()),
            None => study::StudyInput::Builtin {
                scale: a.scale,
                frames: a.frames,
            },
        },
        limits: a.limits.limits(),
        alphas,
        magnify,
        fps: a.temporal.fps,
        banks: list(a.pyramids.as_deref())?,
        depths: list(a.depths.as_deref())?,
        magnifications: a
            .magnifications
            .split(',')
            .map(|m| a.field.magnification(m))
            .collect::<Result<_>>()?,
        denoise: a.denoise_opts.methods(&a.denoise)?,
        trackers: list(Some(&a.trackers))?,
        roi: a.roi.as_deref().map(track::Roi::parse).transpose()?,
        axis_x: a.axis.map(|x| x == AxisArg::X),
        epsilon: a.epsilon,
        wavelength: a.wavelength,
        truth,
        mm_per_px: a.mm_per_px,
        engine: Default::default(),
    };
    let gpu = open_gpu(Default::default())?;
    let config = study::StudyConfig {
        engine: a.engine.config(gpu.class()),
        ..config
    };
    let out = study::run_study(&gpu, &config, &a.output, &Bars::default())?;
    save_pipelines(&gpu);
    eprintln!(
        "phasemag: report in {} ({} files, {:.0} s)",
        out.report.display(),
        out.files.len(),
        out.result.seconds.total
    );
    Ok(())
}

fn bench_cmd(a: &BenchArgs) -> Result<()> {
    let mut c = bench::BenchConfig::new(a.width, a.height, a.frames);
    c.params.pyramid = a.pyramid.spec()?;
    c.params.temporal = temporal(a.temporal, a.order);
    c.params.state_precision = a.state_precision;
    let gpu = open_gpu(GpuOptions {
        time_dispatches: a.time_dispatches,
        ..Default::default()
    })?;
    let limits = a
        .plan
        .map(phasemag::gpu::DeviceLimits::profile)
        .unwrap_or(gpu.limits());
    c.engine = a.engine.config(limits.class);
    c.fft = Some(c.engine.fft_config(limits.class));
    if a.plan.is_some() || a.model_only {
        let plan = bench::model_bench(&c, &limits)?;
        if a.json {
            let m = bench::ModelReport::of(&plan);
            print_json(
                &serde_json::json!({"width": a.width, "height": a.height, "limits": limits, "model": m}),
            );
        } else {
            println!(
                "{}×{} planned for {:?} limits\n{}",
                a.width,
                a.height,
                limits.class,
                bench::ModelText(&plan)
            );
        }
        return Ok(());
    }
    let r = bench::run_bench(&gpu, &c, &Bars::default())?;
    save_pipelines(&gpu);
    show(&r, a.json);
    if !a.json {
        println!("{}", bench::ModelText(&bench::plan_bench(&gpu, &c)?));
    }
    Ok(())
}

fn shard(c: &ShardCmd) -> Result<()> {
    let (tasks, task, json) = (c.tasks, c.task, c.json);
    let env = |k: &str| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.trim().parse::<usize>().ok())
    };
    let frames = video::probe(&c.input, &c.limits.limits())?.frames;
    let given = task.or(env("SLURM_ARRAY_TASK_ID")).is_some();
    let ranges = phasemag::util::shard_task(
        frames,
        tasks,
        task,
        env("SLURM_ARRAY_TASK_COUNT"),
        env("SLURM_ARRAY_TASK_ID"),
    )?;
    let rows: Vec<_> = ranges
        .iter()
        .map(|(k, r)| serde_json::json!({"task": k, "start": r.start, "end": r.end}))
        .collect();
    match (json, given) {
        (true, true) => print_json(&rows[0]),
        (true, false) => print_json(&rows),
        (false, _) => ranges
            .iter()
            .for_each(|(_, r)| println!("{}..{}", r.start, r.end)),
    }
    Ok(())
}

fn synth(s: &SynthArgs) -> Result<()> {
    let p = video::synth::SynthParams {
        width: s.width,
        height: s.height,
        box_size: s.box_size,
        p2p: s.p2p,
        freq: s.freq,
        fps: s.fps,
        frames: s.frames,
        direction: s.direction,
        bit_depth: s.bit_depth,
        noise: s.noise,
        seed: s.seed,
        texture: s.texture,
        background_texture: s.background_texture,
        alpha: s.alpha,
    };
    let d = video::synth::write_synth(&s.out_dir, &p)?;
    eprintln!("phasemag: wrote {}", d.display());
    Ok(())
}

fn modes_cmd(c: &ModesCmd) -> Result<()> {
    let lim = c.limits.limits();
    let mut p = phasemag::modes::ModesParams {
        roi: c.roi.as_deref().map(track::Roi::parse).transpose()?,
        grid: c.grid,
        axis: c.axis,
        level: c.level,
        band: c.band.as_deref().map(parse_band).transpose()?,
        max_modes: c.max_modes,
        segment: c.segment,
        mm_per_px: c.mm_per_px,
        fps: c.fps,
        reference_frame: c.reference_frame,
        gifs: !c.no_gifs,
        magnify_modes: c.magnify_modes,
        ..Default::default()
    };
    if let Some(path) = &c.points {
        let info = video::probe(&c.input, &lim)?;
        p.points = Some(phasemag::field::read_points(path, info.width, info.height)?);
    }
    let gpu = open_gpu(Default::default())?;
    let r =
        phasemag::modes::modes_recording(&gpu, &c.input, &c.output, &p, &lim, &Bars::default())?;
    save_pipelines(&gpu);
    show(&r, c.json);
    Ok(())
}

fn parse_band(s: &str) -> Result<(f64, f64)> {
    let bad = || phasemag::Error::param("band", format!("{s:?}: give FL,FH in Hz"));
    let (a, b) = s.split_once(',').ok_or_else(bad)?;
    Ok((
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    ))
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Info { json } => show(open_gpu(Default::default())?.summary(), json),
        Command::Magnify(c) => magnify(&c)?,
        Command::Denoise(c) => {
            let m = c.opts.method(c.method)?;
            let gpu = open_gpu(Default::default())?;
            let lim = c.limits.limits();
            let s = phasemag::denoise::denoise_recording(
                &gpu,
                &c.input,
                &c.output,
                &m,
                &lim,
                &Bars::default(),
            )?;
            save_pipelines(&gpu);
            eprintln!("phasemag: {}", s.to_string().replace('\n', "\nphasemag: "));
        }
        Command::Probe(c) => show(&video::probe(&c.input, &c.limits.limits())?, c.json),
        Command::Convert(c) => {
            let n = video::convert(&c.input, &c.output, c.frames, &c.limits.limits())?;
            eprintln!("phasemag: converted {n} frames to {}", c.output.display());
        }
        Command::Synth(s) => synth(&s)?,
        Command::Track(a) => track_cmd(&a)?,
        Command::Bound(b) => show(
            &metrics::magnification_bound(b.wavelength, b.p2p, b.epsilon)?,
            b.json,
        ),
        Command::GaborError(g) => {
            let png = metrics::gabor::write_gabor_error(
                g.sigma, g.omega0, g.points, &g.shifts, &g.output,
            )?;
            eprintln!(
                "phasemag: wrote {} and {}",
                g.output.display(),
                png.display()
            );
        }
        Command::Sweep(a) => sweep(&a)?,
        Command::Bench(a) => bench_cmd(&a)?,
        Command::Shard(c) => shard(&c)?,
        Command::Modes(c) => modes_cmd(&c)?,
        Command::SynthCantilever(a) => {
            let p = video::cantilever::CantileverParams {
                frames: a.frames,
                noise: a.noise,
                seed: a.seed,
                ..Default::default()
            };
            video::cantilever::write_cantilever(&a.out_dir, &p)?;
            eprintln!("phasemag: wrote {}", a.out_dir.display());
        }
        Command::Compare(c) => show(
            &track::compare(&c.track, &c.reference, c.alpha, c.mm_per_px)?,
            c.json,
        ),
    }
    Ok(())
}

fn main() -> ExitCode {
    // The Vulkan loader's window-system probing prints a warning to stderr when
    // XDG_RUNTIME_DIR is unset; we are headless, so point it at the temp dir. Done before any
    // thread exists.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    // llvmpipe (lavapipe) spreads each dispatch's workgroups over LP_NUM_THREADS threads, one
    // per core by default; with twice as many the end of each dispatch balances better when the
    // host takes a core away for a while. Only llvmpipe reads it; a value the user set wins.
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        std::env::set_var("LP_NUM_THREADS", (2 * cores).to_string());
    }
    let cli = Cli::parse();
    let _ = PIPELINE_CACHE.set(!cli.no_pipeline_cache);
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.line());
            ExitCode::FAILURE
        }
    }
}
