//! Writers: 16-bit PNG or TIFF sequences and video through ffmpeg (H.264 for viewing, FFV1 for
//! lossless archiving).
//!
//! Every output is staged under `.NAME.partial` in the same directory (no process id, so a rerun
//! finds it) and renamed to its final name only by [`FrameSink::finish`]; nothing half-written
//! ever sits under the final name. A lock file `.NAME.lock` (an advisory lock, released by the
//! kernel when the process dies) keeps two processes from staging the same output. Dropping a
//! sink without finishing removes the staging folder unless the sink was opened to resume
//! ([`SinkOptions::resume`]); a killed process leaves it behind, and the next run without
//! resume removes it. Frames of image sequences are written under a temporary name inside the
//! staging folder and renamed, so every `frame_N` there is complete; `params.json` (the job's
//! parameters, [`SinkOptions::params`]) sits beside them and stays in the finished output, which
//! is how a resumed run knows it continues the same job ([`resume_state`]). Sample values are
//! written as `round(clamp(x, 0, 1) · 65535)`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Stdio};
use std::thread::JoinHandle;

use image::{ImageBuffer, ImageFormat, Luma, Rgb};

use super::ffmpeg::{drain_stderr, first_line, Tools};
use crate::error::{Error, Result};
use crate::frame::Frame;

/// Frame rate written to videos when the source has none, in frames per second.
pub const DEFAULT_FPS: f64 = 30.0;

/// Output formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    /// Directory of 16-bit PNGs `frame_000000.png`, … (grey or RGB).
    PngSequence,
    /// Directory of 16-bit TIFFs `frame_000000.tif`, … (grey or RGB).
    TiffSequence,
    /// H.264 (`libx264`, `yuv420p`, CRF 18) for viewing; lossy, 8-bit; odd widths or heights
    /// are padded with one black column or row (yuv420p needs even sizes).
    H264,
    /// FFV1 (lossless, `gray16le` or planar 16-bit RGB).
    Ffv1,
    /// Animated GIF for sharing: 8-bit, lossy. Grey frames are written as 256 grey levels
    /// (streaming); colour frames through one palette made from the whole clip (ffmpeg's
    /// `palettegen`, which holds the clip in ffmpeg's memory until the end).
    Gif,
}

impl OutputFormat {
    /// A single video file (not a directory of frames).
    pub fn is_video(self) -> bool {
        matches!(
            self,
            OutputFormat::H264 | OutputFormat::Ffv1 | OutputFormat::Gif
        )
    }

    /// Choose by extension: `.mp4`/`.mov`/`.m4v` → H.264; `.mkv`/`.avi` → FFV1; `.gif` → GIF;
    /// `.tif`/`.tiff` → TIFF sequence directory; `.png` or no extension → PNG sequence
    /// directory.
    pub fn from_path(path: &Path) -> Result<Self> {
        match super::extension(path).as_deref() {
            Some("mp4") | Some("mov") | Some("m4v") => Ok(OutputFormat::H264),
            Some("mkv") | Some("avi") => Ok(OutputFormat::Ffv1),
            Some("gif") => Ok(OutputFormat::Gif),
            Some("tif") | Some("tiff") => Ok(OutputFormat::TiffSequence),
            Some("png") | None => Ok(OutputFormat::PngSequence),
            Some(e) => Err(Error::param(
                "output",
                format!(
                    "unknown output extension .{e} for {}; use .mp4 (H.264), .mkv (FFV1), .gif, a directory (PNG) or a .tif directory (TIFF)",
                    path.display()
                ),
            )),
        }
    }
}

/// Options for [`create_sink`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SinkOptions {
    /// Output format; `None` chooses by extension ([`OutputFormat::from_path`]).
    pub format: Option<OutputFormat>,
    /// Frame rate in frames per second: the video rate, or `fps` in a sequence's `meta.json`.
    /// Videos use [`DEFAULT_FPS`] when `None`.
    pub fps: Option<f64>,
    /// Index of the first frame in image-sequence names (`frame_{first_index:06}`), so shards
    /// of one recording name their frames as the whole run would.
    pub first_index: usize,
    /// Image sequences: the job's parameters, written as `params.json` beside the frames.
    pub params: Option<serde_json::Value>,
    /// Image sequences: keep the staging folder if the run fails (so a later
    /// [`create_resumable_sink`] continues it).
    pub resume: bool,
}

/// What [`create_resumable_sink`] found.
pub enum Resumable {
    /// The output is complete and was made with the same parameters: nothing to do.
    Complete,
    /// A sink that continues after the `done` complete frames already staged (0: none).
    Sink {
        /// The sink; its next frame is number `first_index + done`.
        sink: Box<dyn FrameSink>,
        /// Complete frames already staged.
        done: usize,
    },
}
/// The staging path of `output`: `.NAME.partial` beside it.
pub fn staging_path(output: &Path) -> PathBuf {
    let name = output
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    parent_of(output).join(format!(".{name}.partial"))
}

fn parent_of(p: &Path) -> PathBuf {
    match p.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The top-level keys in which two parameter objects differ.
fn differing_keys(a: &serde_json::Value, b: &serde_json::Value) -> Vec<String> {
    let empty = serde_json::Map::new();
    let (ao, bo) = (
        a.as_object().unwrap_or(&empty),
        b.as_object().unwrap_or(&empty),
    );
    let mut keys: Vec<String> = ao
        .keys()
        .chain(bo.keys())
        .filter(|k| ao.get(*k) != bo.get(*k))
        .cloned()
        .collect();
    keys.sort();
    keys.dedup();
    keys
}

fn read_params(path: &Path) -> Result<Option<serde_json::Value>> {
    match std::fs::read(path) {
        Ok(b) => serde_json::from_slice(&b)
            .map(Some)
            .map_err(|e| Error::input(path, format!("unreadable parameters ({e})"))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(Error::io(path, e)),
    }
}

/// Normalise a parameter object as it reads back from `params.json`.
fn normalised(v: &serde_json::Value) -> serde_json::Value {
    serde_json::from_str(&v.to_string()).unwrap_or(serde_json::Value::Null)
}

/// Open an image-sequence sink for `path` that resumes an interrupted run of the same job
/// (`opts.params`, required): a complete output made with the same parameters is
/// [`Resumable::Complete`]; a staging folder of the same job continues after its complete
/// frames; one without parameters (killed before they were written) is replaced; another job's
/// output or staging folder is refused, naming the parameters that differ, and left as it is.
/// The staging folder is inspected only once this process holds its lock, and kept if the run
/// fails. Videos cannot be resumed.
pub fn create_resumable_sink(path: &Path, opts: &SinkOptions) -> Result<Resumable> {
    let format = match opts.format {
        Some(f) => f,
        None => OutputFormat::from_path(path)?,
    };
    if format.is_video() {
        return Err(Error::param(
            "resume",
            format!(
                "{} is a video; only image-sequence outputs (a directory) can be resumed",
                path.display()
            ),
        ));
    }
    let params =
        normalised(opts.params.as_ref().ok_or_else(|| {
            Error::param("resume", "a resumable output needs the job's parameters")
        })?);
    let refuse = |what: &Path, found: &serde_json::Value, hint: &str| {
        Error::input(
            what,
            format!(
                "was made with other parameters (differing: {}); {hint}",
                differing_keys(found, &params).join(", ")
            ),
        )
    };
    if path.is_dir() && std::fs::read_dir(path).is_ok_and(|mut d| d.next().is_some()) {
        return match read_params(&path.join("params.json"))? {
            Some(found) if found == params => Ok(Resumable::Complete),
            Some(found) => Err(refuse(path, &found, "remove it or choose another output")),
            None => Err(Error::input(
                path,
                "already exists and has no params.json, so it cannot be the output of this job; remove it or choose another output",
            )),
        };
    }
    let (lock, lock_path) = lock_output(path)?;
    let stage = staging_path(path);
    let mut done = 0;
    let mut reuse = false;
    if stage.is_dir() {
        match read_params(&stage.join("params.json"))? {
            // Killed before its parameters were written: nothing worth keeping.
            None => {}
            Some(found) if found != params => {
                return Err(refuse(
                    &stage,
                    &found,
                    "run without --resume to start over (the staging folder is then replaced)",
                ))
            }
            Some(_) => {
                reuse = true;
                while ["png", "tif"].iter().any(|ext| {
                    stage
                        .join(format!("frame_{:06}.{ext}", opts.first_index + done))
                        .is_file()
                }) {
                    done += 1;
                }
            }
        }
    }
    let stage = Staging::with_lock(path, true, reuse, true, lock, lock_path)?;
    let opts = SinkOptions {
        resume: true,
        ..opts.clone()
    };
    let sink = image_sink(stage, format, &opts, done)?;
    Ok(Resumable::Sink { sink, done })
}

/// Somewhere frames can be written, in order.
pub trait FrameSink: Send {
    /// Append one frame; all frames must have the size and channel count of the first.
    fn write_frame(&mut self, frame: &Frame) -> Result<()>;

    /// Complete the output and move it to its final name. Dropping a sink without calling this
    /// removes everything it wrote.
    fn finish(self: Box<Self>) -> Result<()>;
}

/// Open a sink for `path`.
pub fn create_sink(path: &Path, opts: &SinkOptions) -> Result<Box<dyn FrameSink>> {
    let format = match opts.format {
        Some(f) => f,
        None => OutputFormat::from_path(path)?,
    };
    if let Some(f) = opts.fps {
        if !(f.is_finite() && f > 0.0) {
            return Err(Error::param(
                "fps",
                format!("{f} is not a positive frame rate"),
            ));
        }
    }
    Ok(match format {
        OutputFormat::PngSequence | OutputFormat::TiffSequence => {
            let stage = Staging::open(path, true, opts.resume)?;
            image_sink(stage, format, opts, 0)?
        }
        OutputFormat::H264 | OutputFormat::Ffv1 | OutputFormat::Gif => Box::new(VideoSink {
            stage: Staging::open(path, false, false)?,
            format,
            muxer: muxer_for(path, format),
            fps: opts.fps.unwrap_or(DEFAULT_FPS),
            tools: Tools::default(),
            proc: None,
            shape: None,
            buf: Vec::new(),
        }),
    })
}

/// An image-sequence sink over `stage` whose next frame is `first_index + done`; writes
/// `params.json` (atomically) when given and not there yet.
fn image_sink(
    stage: Staging,
    format: OutputFormat,
    opts: &SinkOptions,
    done: usize,
) -> Result<Box<dyn FrameSink>> {
    if let Some(p) = &opts.params {
        let at = stage.path().join("params.json");
        if !at.is_file() {
            let text = serde_json::to_string_pretty(p)
                .map_err(|e| Error::input(&at, format!("cannot serialise parameters: {e}")))?;
            crate::util::write_atomic(&at, (text + "\n").as_bytes())?;
        }
    }
    Ok(Box::new(ImageSeqSink {
        stage,
        tiff: format == OutputFormat::TiffSequence,
        shape: None,
        written: done,
        first: opts.first_index,
        fps: opts.fps,
    }))
}

/// Take the advisory lock `.NAME.lock` beside `final_path`: refused while another process
/// holds it. The lock file is re-checked after locking (same file as the path names) so a
/// process that locked a file another one was removing retries.
fn lock_output(final_path: &Path) -> Result<(std::fs::File, PathBuf)> {
    let name = final_path
        .file_name()
        .ok_or_else(|| {
            Error::param(
                "output",
                format!("{} has no file name", final_path.display()),
            )
        })?
        .to_string_lossy()
        .into_owned();
    let parent = parent_of(final_path);
    std::fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
    let lock_path = parent.join(format!(".{name}.lock"));
    for _ in 0..20 {
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(|e| Error::io(&lock_path, e))?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(Error::input(
                    final_path,
                    "another process is writing this output right now; wait for it to finish or choose another output",
                ))
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(Error::io(&lock_path, e)),
        }
        if same_file(&lock, &lock_path) {
            return Ok((lock, lock_path));
        }
    }
    Err(Error::input(
        final_path,
        "could not take the output's lock (its lock file keeps changing); try again",
    ))
}

#[cfg(unix)]
fn same_file(f: &std::fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (f.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &std::fs::File, path: &Path) -> bool {
    path.exists()
}

fn muxer_for(path: &Path, format: OutputFormat) -> &'static str {
    match (super::extension(path).as_deref(), format) {
        (Some("mov"), _) => "mov",
        (Some("avi"), _) => "avi",
        (_, OutputFormat::H264) => "mp4",
        (_, OutputFormat::Gif) => "gif",
        _ => "matroska",
    }
}

/// An output under construction at `.NAME.partial` next to its final name.
pub(crate) struct Staging {
    final_path: PathBuf,
    tmp: PathBuf,
    dir: bool,
    done: bool,
    /// Keep the staging folder when dropped unfinished (resume).
    keep: bool,
    lock_path: PathBuf,
    _lock: std::fs::File,
}

impl Staging {
    /// Prepare to write `final_path` (a directory when `dir`) from scratch.
    pub(crate) fn new(final_path: &Path, dir: bool) -> Result<Self> {
        Self::open(final_path, dir, false)
    }

    /// Prepare to write `final_path`. Refuses to replace a non-empty directory or to swap a
    /// file for a directory or back (an existing file is replaced on commit), and refuses while
    /// another process stages the same output. A stale staging folder (from a killed run) is
    /// replaced; with `keep` the staging folder is kept if the run fails.
    pub(crate) fn open(final_path: &Path, dir: bool, keep: bool) -> Result<Self> {
        Self::check_final(final_path, dir)?;
        let (lock, lock_path) = lock_output(final_path)?;
        Self::with_lock(final_path, dir, false, keep, lock, lock_path)
    }

    fn check_final(final_path: &Path, dir: bool) -> Result<()> {
        if let Ok(meta) = std::fs::metadata(final_path) {
            let refuse = |why: &str| Err(Error::input(final_path, why.to_string()));
            match (meta.is_dir(), dir) {
                (true, true) => {
                    let empty = std::fs::read_dir(final_path)
                        .map_err(|e| Error::io(final_path, e))?
                        .next()
                        .is_none();
                    if !empty {
                        return refuse(
                            "already exists and is not empty; remove it or choose another output",
                        );
                    }
                }
                (true, false) => {
                    return refuse("is a directory; give a file name for a video output")
                }
                (false, true) => {
                    return refuse(
                        "exists and is a file; give a directory name for an image sequence",
                    )
                }
                (false, false) => {}
            }
        }
        Ok(())
    }

    /// With the output's lock held: reuse the staging folder as it is (`reuse`) or replace it.
    fn with_lock(
        final_path: &Path,
        dir: bool,
        reuse: bool,
        keep: bool,
        lock: std::fs::File,
        lock_path: PathBuf,
    ) -> Result<Self> {
        Self::check_final(final_path, dir)?;
        let tmp = staging_path(final_path);
        if !(reuse && dir && tmp.is_dir()) {
            remove_path(&tmp);
            if dir {
                std::fs::create_dir(&tmp).map_err(|e| Error::io(&tmp, e))?;
            }
        }
        Ok(Staging {
            final_path: final_path.to_path_buf(),
            tmp,
            dir,
            done: false,
            keep,
            lock_path,
            _lock: lock,
        })
    }

    /// Where to write now.
    pub(crate) fn path(&self) -> &Path {
        &self.tmp
    }

    /// Move the staged output to the final name. If that fails the finished output stays in
    /// the staging folder, and the error says where.
    pub(crate) fn commit(mut self) -> Result<PathBuf> {
        // From here on the staged output is complete: never delete it.
        self.keep = true;
        let kept = |e: std::io::Error| {
            Error::input(
                &self.final_path,
                format!(
                    "cannot move the finished output into place ({e}); it is complete in {}",
                    self.tmp.display()
                ),
            )
        };
        if self.dir && self.final_path.is_dir() {
            // Checked empty in `open`; `remove_dir` fails (safely) if something appeared since.
            std::fs::remove_dir(&self.final_path).map_err(kept)?;
        }
        std::fs::rename(&self.tmp, &self.final_path).map_err(kept)?;
        self.done = true;
        Ok(self.final_path.clone())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.done && !self.keep {
            remove_path(&self.tmp);
        }
        // Still locked by us: nobody else can be using it.
        let _ = std::fs::remove_file(&self.lock_path);
    }
}

fn remove_path(p: &Path) {
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => {
            let _ = std::fs::remove_dir_all(p);
        }
        Ok(_) => {
            let _ = std::fs::remove_file(p);
        }
        Err(_) => {}
    }
}

/// `round(clamp(x, 0, 1) · 65535)`; NaN maps to 0.
pub fn to_u16(x: f32) -> u16 {
    if x.is_nan() {
        0
    } else {
        (x.clamp(0.0, 1.0) * 65535.0).round() as u16
    }
}

/// Check a frame against the first one written; returns its `(w, h, channels)`.
fn check_shape(shape: &mut Option<(usize, usize, usize)>, f: &Frame) -> Result<()> {
    if !(f.channels == 1 || f.channels == 3) || f.data.len() != f.width * f.height * f.channels {
        return Err(Error::param(
            "frame",
            format!(
                "{}×{}×{} frame has {} samples; frames must be grey or RGB with width·height·channels samples",
                f.width,
                f.height,
                f.channels,
                f.data.len()
            ),
        ));
    }
    if f.width == 0 || f.height == 0 || f.width > u32::MAX as usize || f.height > u32::MAX as usize
    {
        return Err(Error::param(
            "frame",
            format!("cannot write a {}×{} frame", f.width, f.height),
        ));
    }
    let s = (f.width, f.height, f.channels);
    match shape {
        None => *shape = Some(s),
        Some(first) if *first != s => {
            return Err(Error::param(
                "frame",
                format!(
                    "{}×{}×{} frame differs from the first frame written ({}×{}×{})",
                    s.0, s.1, s.2, first.0, first.1, first.2
                ),
            ))
        }
        Some(_) => {}
    }
    Ok(())
}

/// Write one 16-bit grey or RGB image file.
pub(crate) fn save_u16(path: &Path, f: &Frame, format: ImageFormat) -> Result<()> {
    let px: Vec<u16> = f.data.iter().map(|&x| to_u16(x)).collect();
    save_raw_u16(path, f.width, f.height, f.channels, px, format)
}

/// Write 16-bit samples (`w · h · channels`, channels 1 or 3) to an image file.
pub(crate) fn save_raw_u16(
    path: &Path,
    w: usize,
    h: usize,
    channels: usize,
    px: Vec<u16>,
    format: ImageFormat,
) -> Result<()> {
    let (w, h) = (w as u32, h as u32);
    let bad = || Error::param("frame", "sample count does not match the frame size");
    // Encoded in memory and written in one call, so every write error (a full disk included)
    // is reported rather than lost in a buffered writer's flush on drop.
    let mut bytes = std::io::Cursor::new(Vec::new());
    let res = if channels == 1 {
        ImageBuffer::<Luma<u16>, _>::from_raw(w, h, px)
            .ok_or_else(bad)?
            .write_to(&mut bytes, format)
    } else {
        ImageBuffer::<Rgb<u16>, _>::from_raw(w, h, px)
            .ok_or_else(bad)?
            .write_to(&mut bytes, format)
    };
    res.map_err(|e| match e {
        image::ImageError::IoError(io) => Error::io(path, io),
        other => Error::input(path, format!("cannot encode image: {other}")),
    })?;
    std::fs::write(path, bytes.into_inner()).map_err(|e| Error::io(path, e))
}

/// Write `{"fps": …}` (and anything else in `value`) as `meta.json` in `dir`.
pub(crate) fn write_json(path: &Path, value: &serde_json::Value) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| Error::input(path, format!("cannot serialise metadata: {e}")))?;
    std::fs::write(path, text + "\n").map_err(|e| Error::io(path, e))
}

struct ImageSeqSink {
    stage: Staging,
    tiff: bool,
    shape: Option<(usize, usize, usize)>,
    written: usize,
    first: usize,
    fps: Option<f64>,
}

impl FrameSink for ImageSeqSink {
    fn write_frame(&mut self, frame: &Frame) -> Result<()> {
        check_shape(&mut self.shape, frame)?;
        let (ext, fmt) = if self.tiff {
            ("tif", ImageFormat::Tiff)
        } else {
            ("png", ImageFormat::Png)
        };
        let name = format!("frame_{:06}.{ext}", self.first + self.written);
        let part = self.stage.path().join(format!(".{name}.part"));
        save_u16(&part, frame, fmt)?;
        let p = self.stage.path().join(name);
        std::fs::rename(&part, &p).map_err(|e| Error::io(&p, e))?;
        self.written += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<()> {
        if self.written == 0 {
            return Err(Error::param(
                "frames",
                "no frames were written; nothing to save",
            ));
        }
        if let Some(fps) = self.fps {
            write_json(
                &self.stage.path().join("meta.json"),
                &serde_json::json!({ "fps": fps, "frames": self.written }),
            )?;
        }
        self.stage.commit()?;
        Ok(())
    }
}

struct EncoderProc {
    child: Child,
    stdin: Option<ChildStdin>,
    stderr: Option<JoinHandle<String>>,
}

impl EncoderProc {
    /// Close stdin, wait, and return ffmpeg's verdict.
    fn finish(mut self) -> Result<()> {
        drop(self.stdin.take());
        let status = self
            .child
            .wait()
            .map_err(|e| Error::tool("ffmpeg", format!("could not be waited for: {e}")))?;
        let msg = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        if status.success() {
            Ok(())
        } else {
            Err(Error::tool(
                "ffmpeg",
                format!("encoding failed: {}", first_line(&msg)),
            ))
        }
    }

    /// The error after a failed write: ffmpeg's own message when it has exited.
    fn failure(mut self, e: std::io::Error) -> Error {
        drop(self.stdin.take());
        let _ = self.child.kill();
        let _ = self.child.wait();
        let msg = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        if msg.trim().is_empty() {
            Error::tool("ffmpeg", format!("stopped reading frames: {e}"))
        } else {
            Error::tool("ffmpeg", format!("encoding failed: {}", first_line(&msg)))
        }
    }
}

impl Drop for EncoderProc {
    fn drop(&mut self) {
        if self.stdin.is_some() {
            drop(self.stdin.take());
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

struct VideoSink {
    stage: Staging,
    format: OutputFormat,
    muxer: &'static str,
    fps: f64,
    tools: Tools,
    proc: Option<EncoderProc>,
    shape: Option<(usize, usize, usize)>,
    buf: Vec<u8>,
}

impl VideoSink {
    fn spawn(&self, w: usize, h: usize, channels: usize) -> Result<EncoderProc> {
        let input_fmt = if channels == 1 { "gray16le" } else { "rgb48le" };
        let mut cmd = self.tools.ffmpeg_cmd();
        cmd.args([
            "-v", "error", "-nostdin", "-y", "-f", "rawvideo", "-pix_fmt", input_fmt,
        ])
        .arg("-s")
        .arg(format!("{w}x{h}"))
        .arg("-framerate")
        .arg(format!("{}", self.fps))
        .args(["-i", "-"]);
        if self.format == OutputFormat::Gif {
            if channels == 1 {
                cmd.args(["-pix_fmt", "gray"]);
            } else {
                cmd.args([
                    "-filter_complex",
                    "split[a][b];[a]palettegen=stats_mode=full[p];[b][p]paletteuse=dither=bayer",
                ]);
            }
            cmd.args(["-c:v", "gif", "-loop", "0"]);
        } else if self.format == OutputFormat::H264 {
            cmd.args([
                "-vf",
                "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                "-c:v",
                "libx264",
                "-pix_fmt",
                "yuv420p",
                "-crf",
                "18",
            ]);
        } else {
            let out_fmt = if channels == 1 {
                "gray16le"
            } else {
                "gbrp16le"
            };
            cmd.args(["-c:v", "ffv1", "-level", "3", "-pix_fmt", out_fmt]);
        }
        cmd.arg("-metadata")
            .arg(format!("{}={}", super::ffmpeg::FPS_TAG, self.fps));
        if matches!(self.muxer, "mp4" | "mov") {
            cmd.args(["-movflags", "+use_metadata_tags"]);
        }
        cmd.args(["-f", self.muxer])
            .arg(self.stage.path())
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = Tools::spawn("ffmpeg", &mut cmd)?;
        let stderr = drain_stderr(&mut child);
        let stdin = child.stdin.take();
        Ok(EncoderProc {
            child,
            stdin,
            stderr,
        })
    }
}

impl FrameSink for VideoSink {
    fn write_frame(&mut self, frame: &Frame) -> Result<()> {
        check_shape(&mut self.shape, frame)?;
        if self.proc.is_none() {
            self.proc = Some(self.spawn(frame.width, frame.height, frame.channels)?);
        }
        self.buf.clear();
        self.buf
            .extend(frame.data.iter().flat_map(|&x| to_u16(x).to_le_bytes()));
        let proc = self.proc.as_mut().expect("encoder started");
        let res = match proc.stdin.as_mut() {
            Some(stdin) => stdin.write_all(&self.buf),
            None => Err(std::io::ErrorKind::BrokenPipe.into()),
        };
        if let Err(e) = res {
            let proc = self.proc.take().expect("encoder started");
            return Err(proc.failure(e));
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        let proc = self
            .proc
            .take()
            .ok_or_else(|| Error::param("frames", "no frames were written; nothing to save"))?;
        proc.finish()?;
        self.stage.commit()?;
        Ok(())
    }
}
