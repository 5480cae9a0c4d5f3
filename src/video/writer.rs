//! Writers: 16-bit PNG or TIFF sequences and video through ffmpeg (H.264 for viewing, FFV1 for
//! lossless archiving).
//!
//! Every output is written under a temporary name in the same directory
//! (`.NAME.partial-<pid>-<n>`) and renamed to its final name only by [`FrameSink::finish`];
//! dropping a sink without finishing removes the temporary, so nothing half-written ever sits
//! under the final name. Sample values are written as `round(clamp(x, 0, 1) · 65535)`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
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
}

impl OutputFormat {
    /// Choose by extension: `.mp4`/`.mov`/`.m4v` → H.264; `.mkv`/`.avi` → FFV1;
    /// `.tif`/`.tiff` → TIFF sequence directory; `.png` or no extension → PNG sequence
    /// directory.
    pub fn from_path(path: &Path) -> Result<Self> {
        match super::extension(path).as_deref() {
            Some("mp4") | Some("mov") | Some("m4v") => Ok(OutputFormat::H264),
            Some("mkv") | Some("avi") => Ok(OutputFormat::Ffv1),
            Some("tif") | Some("tiff") => Ok(OutputFormat::TiffSequence),
            Some("png") | None => Ok(OutputFormat::PngSequence),
            Some(e) => Err(Error::param(
                "output",
                format!(
                    "unknown output extension .{e} for {}; use .mp4 (H.264), .mkv (FFV1), a directory (PNG) or a .tif directory (TIFF)",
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
        OutputFormat::PngSequence | OutputFormat::TiffSequence => Box::new(ImageSeqSink {
            stage: Staging::new(path, true)?,
            tiff: format == OutputFormat::TiffSequence,
            shape: None,
            written: 0,
            first: opts.first_index,
            fps: opts.fps,
        }),
        OutputFormat::H264 | OutputFormat::Ffv1 => Box::new(VideoSink {
            stage: Staging::new(path, false)?,
            h264: format == OutputFormat::H264,
            muxer: muxer_for(path, format),
            fps: opts.fps.unwrap_or(DEFAULT_FPS),
            tools: Tools::default(),
            proc: None,
            shape: None,
            buf: Vec::new(),
        }),
    })
}

fn muxer_for(path: &Path, format: OutputFormat) -> &'static str {
    match (super::extension(path).as_deref(), format) {
        (Some("mov"), _) => "mov",
        (Some("avi"), _) => "avi",
        (_, OutputFormat::H264) => "mp4",
        _ => "matroska",
    }
}

static STAGE_COUNTER: AtomicUsize = AtomicUsize::new(0);

/// An output under construction at a temporary path next to its final one.
pub(crate) struct Staging {
    final_path: PathBuf,
    tmp: PathBuf,
    dir: bool,
    done: bool,
}

impl Staging {
    /// Prepare to write `final_path` (a directory when `dir`). Refuses to replace a non-empty
    /// directory or to swap a file for a directory or back; an existing file is replaced on
    /// commit.
    pub(crate) fn new(final_path: &Path, dir: bool) -> Result<Self> {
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
        let parent = match final_path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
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
        std::fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
        let n = STAGE_COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = parent.join(format!(".{name}.partial-{}-{n}", std::process::id()));
        remove_path(&tmp);
        if dir {
            std::fs::create_dir(&tmp).map_err(|e| Error::io(&tmp, e))?;
        }
        Ok(Staging {
            final_path: final_path.to_path_buf(),
            tmp,
            dir,
            done: false,
        })
    }

    /// Where to write now.
    pub(crate) fn path(&self) -> &Path {
        &self.tmp
    }

    /// Move the temporary to the final name.
    pub(crate) fn commit(mut self) -> Result<PathBuf> {
        if self.dir && self.final_path.is_dir() {
            // Checked empty in `new`; `remove_dir` fails (safely) if something appeared since.
            std::fs::remove_dir(&self.final_path).map_err(|e| Error::io(&self.final_path, e))?;
        }
        std::fs::rename(&self.tmp, &self.final_path).map_err(|e| Error::io(&self.final_path, e))?;
        self.done = true;
        Ok(self.final_path.clone())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.done {
            remove_path(&self.tmp);
        }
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
    let res = if channels == 1 {
        ImageBuffer::<Luma<u16>, _>::from_raw(w, h, px)
            .ok_or_else(bad)?
            .save_with_format(path, format)
    } else {
        ImageBuffer::<Rgb<u16>, _>::from_raw(w, h, px)
            .ok_or_else(bad)?
            .save_with_format(path, format)
    };
    res.map_err(|e| match e {
        image::ImageError::IoError(io) => Error::io(path, io),
        other => Error::input(path, format!("cannot encode image: {other}")),
    })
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
        let p = self
            .stage
            .path()
            .join(format!("frame_{:06}.{ext}", self.first + self.written));
        save_u16(&p, frame, fmt)?;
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
    h264: bool,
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
        if self.h264 {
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
