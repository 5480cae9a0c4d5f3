//! Recordings in and out: one reader per format behind [`FrameSource`], writers behind
//! [`writer::FrameSink`], and the Table 1 synthetic generator.
//!
//! Readers stream: a source holds at most one decoded frame (plus, for camera files, one
//! reused buffer of the frame's raw bytes, read with `pread`), so memory does not depend on
//! recording length, and a camera file truncated while it is read is an error naming the file
//! and the frame. No header is trusted: sizes are checked against
//! [`Limits::max_frame_pixels`] before anything is allocated, every offset is checked against
//! the file size, and frame counts are checked against the data actually present.
//!
//! Samples are normalised by the *storage* maximum, as [`Frame`] documents: 8-bit `v → v/255`,
//! 12-bit packed `v → v/4095`, 16-bit `v → v/65535`. A 16-bit container holding 12 effective bits
//! stays `v/65535` (a "Lower"-side 12-bit Photron recording therefore spans `[0, 4095/65535]`);
//! the intensity scale of the recording is kept, never stretched per file.

pub mod cantilever;
pub mod cine;
pub mod ffmpeg;
pub mod imageseq;
mod mapped;
pub mod phantom_lut;
pub mod photron;
pub mod synth;
pub mod writer;

use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::frame::Frame;

/// What a reader knows about a recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SourceInfo {
    /// Format name: `"image-sequence"`, `"photron-mraw"`, `"phantom-cine"`, `"video"` or
    /// `"synthetic"`.
    pub format: String,
    /// The file or directory the frames come from (the `.mraw` for Photron), if any.
    pub path: Option<PathBuf>,
    /// Frame width in pixels.
    pub width: usize,
    /// Frame height in pixels.
    pub height: usize,
    /// Number of frames available to [`FrameSource::read_frame`].
    pub frames: usize,
    /// Camera record rate in frames per second (Hz), when the header gives one. For a recording
    /// saved with a step (Photron "Save Step") this is the rate the camera ran at, not the rate
    /// of the saved frames.
    pub record_fps: Option<f64>,
    /// Effective frame rate of the frames as stored, in frames per second (Hz): the reciprocal
    /// of the time between consecutive frames returned by `read_frame` (`record_fps / save_step`).
    pub fps: Option<f64>,
    /// Every `save_step`-th recorded frame was saved (1 when all were).
    pub save_step: u32,
    /// Bits per sample in the file (8, 10, 12 or 16); frames are normalised by
    /// `2^storage_bits − 1`, except packed 10-bit Phantom frames, which are decoded through the
    /// camera's 10 → 12-bit table and normalised by 4095 (see [`cine`]).
    pub storage_bits: u32,
    /// Bits of real information per sample (≤ `storage_bits`), e.g. 12 in a 16-bit container.
    pub effective_bits: u32,
    /// Where the effective bits sit in the storage word (`"lower"` or `"higher"`), when known.
    pub effective_side: Option<String>,
    /// Channels per pixel: 1 (grey) or 3 (RGB).
    pub channels: usize,
    /// Camera model, when the header names it.
    pub camera: Option<String>,
    /// How samples are packed or encoded when not one per byte or word (`"packed"`, or
    /// `"packed, log-encoded (10 → 12-bit table)"`), when they are.
    pub packing: Option<String>,
}

impl SourceInfo {
    /// A grey source description with `save_step` 1, no rates, no camera and effective bits
    /// equal to storage bits; readers fill in the rest.
    pub fn new(format: &str, width: usize, height: usize, frames: usize, bits: u32) -> Self {
        SourceInfo {
            format: format.to_string(),
            path: None,
            width,
            height,
            frames,
            record_fps: None,
            fps: None,
            save_step: 1,
            storage_bits: bits,
            effective_bits: bits,
            effective_side: None,
            channels: 1,
            camera: None,
            packing: None,
        }
    }

    /// Duration of the stored frames in seconds (`frames / fps`), when the rate is known.
    pub fn duration_s(&self) -> Option<f64> {
        self.fps.map(|f| self.frames as f64 / f)
    }
}

/// Limits that no header may make us exceed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Largest frame we will allocate, in pixels (`width · height`); default 64 Mpx
    /// (64 · 2^20 = 67 108 864 pixels).
    pub max_frame_pixels: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_frame_pixels: 64 << 20,
        }
    }
}

impl Limits {
    /// Check a claimed frame size; returns `width · height · channels` (samples per frame).
    ///
    /// Fails (naming `path`) when a dimension is zero or the frame exceeds
    /// [`Limits::max_frame_pixels`].
    pub fn check(
        &self,
        path: &Path,
        width: usize,
        height: usize,
        channels: usize,
    ) -> Result<usize> {
        if width == 0 || height == 0 {
            return Err(Error::input(
                path,
                format!("header gives an empty frame ({width}×{height} px); the file is damaged or not a recording"),
            ));
        }
        let pixels = width
            .checked_mul(height)
            .filter(|&p| p <= self.max_frame_pixels)
            .ok_or_else(|| {
                Error::input(
                    path,
                    format!(
                        "frame of {width}×{height} px exceeds the limit of {} px; raise --max-frame-pixels if the header is right",
                        self.max_frame_pixels
                    ),
                )
            })?;
        pixels.checked_mul(channels).ok_or_else(|| {
            Error::input(
                path,
                format!("frame of {width}×{height}×{channels} is too large"),
            )
        })
    }
}

/// A recording that frames can be read from, one at a time, in any order.
pub trait FrameSource: Send {
    /// What is known about the recording.
    fn info(&self) -> &SourceInfo;

    /// Decode frame `index` (0-based, `< info().frames`).
    fn read_frame(&mut self, index: usize) -> Result<Frame>;

    /// Iterate frames `range`, decoding one frame per step. The range is not clamped: an index
    /// past the last frame yields an error. Works on `Box<dyn FrameSource>` and
    /// `&mut dyn FrameSource` too, through their `FrameSource` impls.
    fn frames(&mut self, range: Range<usize>) -> Frames<'_, Self>
    where
        Self: Sized,
    {
        Frames { src: self, range }
    }
}

impl<S: FrameSource + ?Sized> FrameSource for Box<S> {
    fn info(&self) -> &SourceInfo {
        (**self).info()
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        (**self).read_frame(index)
    }
}

impl<S: FrameSource + ?Sized> FrameSource for &mut S {
    fn info(&self) -> &SourceInfo {
        (**self).info()
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        (**self).read_frame(index)
    }
}

/// Iterator over a range of frames of a [`FrameSource`], yielding `Result<Frame>`.
pub struct Frames<'a, S: FrameSource + ?Sized> {
    src: &'a mut S,
    range: Range<usize>,
}

impl<S: FrameSource + ?Sized> Iterator for Frames<'_, S> {
    type Item = Result<Frame>;

    fn next(&mut self) -> Option<Self::Item> {
        let i = self.range.next()?;
        Some(self.src.read_frame(i))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        self.range.size_hint()
    }
}

/// Error for a frame index past the end of a source.
pub(crate) fn index_error(info: &SourceInfo, index: usize) -> Error {
    Error::param(
        "frame index",
        format!(
            "frame {index} requested but the recording has {} frames (0..{})",
            info.frames, info.frames
        ),
    )
}

/// Video file extensions handled through ffmpeg.
/// (Other files are offered to ffprobe too; these skip the guess.)
pub const VIDEO_EXTENSIONS: &[&str] = &["mp4", "avi", "mov", "mkv", "m4v", "webm", "gif"];

/// Lower-case extension of `path`, if any.
pub(crate) fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
}

/// Open any supported recording: a directory (image sequence), `.cih`/`.cihx`/`.mraw`
/// (Photron), `.cine` (Phantom), or anything else that ffprobe recognises as video (`mp4`, `avi`,
/// `mov`, `mkv`, `webm`, animated `gif`, …), decoded through ffmpeg.
pub fn open(path: &Path, limits: &Limits) -> Result<Box<dyn FrameSource>> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        return Ok(Box::new(imageseq::ImageSequence::open(path, limits)?));
    }
    match extension(path).as_deref() {
        Some("cih") | Some("cihx") | Some("mraw") => {
            Ok(Box::new(photron::PhotronSource::open(path, limits)?))
        }
        Some("cine") => Ok(Box::new(cine::CineSource::open(path, limits)?)),
        Some(e) if VIDEO_EXTENSIONS.contains(&e) => {
            Ok(Box::new(ffmpeg::FfmpegSource::open(path, limits)?))
        }
        // Anything else: whatever ffprobe recognises as video.
        _ => ffmpeg::FfmpegSource::open(path, limits)
            .map(|s| Box::new(s) as Box<dyn FrameSource>)
            .map_err(|e| match e {
                Error::Input { reason, .. } => Error::input(
                    path,
                    format!(
                        "unrecognised recording format ({reason}); give a directory of PNG/TIFF/BMP frames, a Photron .cih/.cihx/.mraw, a Phantom .cine or a video file ffmpeg reads (mp4, mkv, avi, mov, gif, …)"
                    ),
                ),
                other => other,
            }),
    }
}

impl std::fmt::Display for SourceInfo {
    /// What `phasemag probe` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let opt = |v: Option<f64>| {
            v.map(|x| format!("{x}"))
                .unwrap_or_else(|| "unknown".into())
        };
        writeln!(f, "format:         {}", self.format)?;
        writeln!(
            f,
            "size:           {}×{} px, {} channel(s)",
            self.width, self.height, self.channels
        )?;
        writeln!(f, "frames:         {}", self.frames)?;
        writeln!(f, "record rate:    {} fps", opt(self.record_fps))?;
        writeln!(
            f,
            "effective rate: {} fps (save step {})",
            opt(self.fps),
            self.save_step
        )?;
        let side = self
            .effective_side
            .as_ref()
            .map(|s| format!(" ({s})"))
            .unwrap_or_default();
        let packing = self
            .packing
            .as_ref()
            .map(|p| format!(" ({p})"))
            .unwrap_or_default();
        write!(
            f,
            "bits:           {} stored{packing}, {} effective{side}",
            self.storage_bits, self.effective_bits
        )?;
        if let Some(c) = &self.camera {
            write!(f, "\ncamera:         {c}")?;
        }
        Ok(())
    }
}

/// Describe a recording without decoding any frame (for `phasemag probe`).
pub fn probe(path: &Path, limits: &Limits) -> Result<SourceInfo> {
    Ok(open(path, limits)?.info().clone())
}

/// Convert frames `frames` (all when `None`) of `input` to `output`, whose format is chosen by
/// [`writer::OutputFormat::from_path`]. The output appears under its final name only when every
/// frame was written. Returns the number of frames written.
pub fn convert(
    input: &Path,
    output: &Path,
    frames: Option<Range<usize>>,
    limits: &Limits,
) -> Result<usize> {
    let mut src = open(input, limits)?;
    let info = src.info().clone();
    let range = frames.unwrap_or(0..info.frames);
    if range.start >= range.end || range.end > info.frames {
        return Err(Error::param(
            "frames",
            format!(
                "range {}..{} is empty or past the end of {} ({} frames)",
                range.start,
                range.end,
                input.display(),
                info.frames
            ),
        ));
    }
    let opts = writer::SinkOptions {
        format: None,
        fps: info.fps,
        ..Default::default()
    };
    let mut sink = writer::create_sink(output, &opts)?;
    let mut n = 0;
    for frame in src.frames(range) {
        sink.write_frame(&frame?)?;
        n += 1;
    }
    sink.finish()?;
    Ok(n)
}
