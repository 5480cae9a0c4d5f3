//! Video files (mp4, avi, mov, mkv, …) through the `ffmpeg` and `ffprobe` executables.
//!
//! `ffprobe` gives size, frame count (stream `nb_frames`, else a packet count) and rate;
//! `ffmpeg` decodes the first video stream to `gray16le` (grey sources) or `rgb48le` (colour
//! sources) on a pipe, one frame at a time. Reading frames in order streams from one decoder
//! process; a backwards or far jump restarts the decoder at the wanted frame (decoding, but not
//! transferring, the frames before it). 16-bit samples are normalised by 65535, so an 8-bit
//! source value `v` arrives as `257 v / 65535 = v / 255`.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::thread::JoinHandle;

use super::{index_error, Limits, SourceInfo};
use crate::error::{Error, Result};
use crate::frame::Frame;

/// Container tag in which our writers store the exact frame rate (frames per second).
pub const FPS_TAG: &str = "phasemag_fps";

/// Message for a missing executable.
fn missing(tool: &str) -> Error {
    Error::tool(
        tool,
        "not found on PATH; install it with `apt-get install -y ffmpeg` (Debian package ffmpeg)",
    )
}

/// Where the `ffmpeg` and `ffprobe` executables are.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Tools {
    /// The `ffmpeg` executable.
    pub ffmpeg: PathBuf,
    /// The `ffprobe` executable.
    pub ffprobe: PathBuf,
}

impl Default for Tools {
    /// `ffmpeg` and `ffprobe` on `PATH` (give other paths explicitly).
    fn default() -> Self {
        Tools {
            ffmpeg: "ffmpeg".into(),
            ffprobe: "ffprobe".into(),
        }
    }
}

impl Tools {
    /// A command for `ffmpeg`.
    pub(crate) fn ffmpeg_cmd(&self) -> Command {
        Command::new(&self.ffmpeg)
    }

    /// Spawn `cmd` (an invocation of `tool`), mapping "not found" to the install hint.
    pub(crate) fn spawn(tool: &str, cmd: &mut Command) -> Result<Child> {
        cmd.spawn().map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                missing(tool)
            } else {
                Error::tool(tool, format!("could not be started: {e}"))
            }
        })
    }
}

/// How to decode colour.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ColourMode {
    /// Grey (`gray16le`) for grey pixel formats, RGB (`rgb48le`) for everything else.
    #[default]
    Auto,
    /// Always decode to grey (`gray16le`, the luma of colour sources).
    Grey,
    /// Always decode to RGB (`rgb48le`).
    Rgb,
}

/// Options for opening a video.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct VideoOptions {
    /// Executables to use.
    pub tools: Tools,
    /// Grey or colour decoding.
    pub colour: ColourMode,
}

/// A video file decoded by ffmpeg.
pub struct FfmpegSource {
    info: SourceInfo,
    path: PathBuf,
    tools: Tools,
    frame_bytes: usize,
    decoder: Option<Decoder>,
}

/// A running `ffmpeg` that writes raw frames, starting at `next`, to its stdout.
struct Decoder {
    child: Child,
    stdout: ChildStdout,
    stderr: Option<JoinHandle<String>>,
    next: usize,
    buf: Vec<u8>,
}

impl Drop for Decoder {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Frames ahead of the current position that are read and discarded instead of restarting.
const SKIP_AHEAD: usize = 64;

/// Bytes of stderr kept from a child (the first line is what we report).
const STDERR_KEEP: usize = 16 << 10;

/// Collect up to `STDERR_KEEP` bytes of a child's stderr on a thread (so it can never block).
pub(crate) fn drain_stderr(child: &mut Child) -> Option<JoinHandle<String>> {
    let mut err = child.stderr.take()?;
    Some(std::thread::spawn(move || {
        let mut kept = Vec::new();
        let mut chunk = [0u8; 4096];
        while let Ok(n) = err.read(&mut chunk) {
            if n == 0 {
                break;
            }
            if kept.len() < STDERR_KEEP {
                kept.extend_from_slice(&chunk[..n.min(STDERR_KEEP - kept.len())]);
            }
        }
        String::from_utf8_lossy(&kept).into_owned()
    }))
}

/// The first non-empty line of a tool's stderr, or a fallback.
pub(crate) fn first_line(text: &str) -> String {
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("no message")
        .to_string()
}

impl FfmpegSource {
    /// Probe `path` with default [`VideoOptions`].
    pub fn open(path: &Path, limits: &Limits) -> Result<Self> {
        Self::open_with(path, limits, &VideoOptions::default())
    }

    /// Probe `path` with ffprobe and prepare to decode it.
    pub fn open_with(path: &Path, limits: &Limits, opts: &VideoOptions) -> Result<Self> {
        if !path.is_file() {
            return Err(Error::input(path, "no such file"));
        }
        let probed = ffprobe(&opts.tools, path, false)?;
        let stream = first_stream(path, &probed)?;
        let int = |k: &str| -> Option<u64> {
            let v = stream.get(k)?;
            v.as_u64().or_else(|| v.as_str()?.trim().parse().ok())
        };
        let (w, h) = match (int("width"), int("height")) {
            (Some(w), Some(h)) => (w as usize, h as usize),
            _ => {
                return Err(Error::input(
                    path,
                    "ffprobe reports no frame size; the file is damaged or not a video",
                ))
            }
        };
        let frames = match int("nb_frames").filter(|&n| n > 0) {
            Some(n) => n,
            None => {
                let counted = ffprobe(&opts.tools, path, true)?;
                first_stream(path, &counted)?
                    .get("nb_read_packets")
                    .and_then(|v| v.as_u64().or_else(|| v.as_str()?.parse().ok()))
                    .unwrap_or(0)
            }
        };
        if frames == 0 {
            return Err(Error::input(path, "the video has no frames"));
        }
        let pix_fmt = stream
            .get("pix_fmt")
            .and_then(|v| v.as_str())
            .unwrap_or("")
            .to_string();
        let grey_source = pix_fmt.starts_with("gray")
            || pix_fmt.starts_with("ya")
            || pix_fmt == "monob"
            || pix_fmt == "monow";
        let channels = match opts.colour {
            ColourMode::Grey => 1,
            ColourMode::Rgb => 3,
            ColourMode::Auto if grey_source => 1,
            ColourMode::Auto => 3,
        };
        let samples = limits.check(path, w, h, channels)?;
        let bits = int("bits_per_raw_sample")
            .map(|b| b as u32)
            .filter(|b| (1..=16).contains(b))
            .unwrap_or_else(|| pix_fmt_bits(&pix_fmt));
        // Our own writers store the exact rate as a `phasemag_fps` tag (containers such as
        // Matroska keep only millisecond timestamps, from which ffprobe guesses 120 for 125).
        let tagged = probed
            .get("format")
            .and_then(|f| f.get("tags"))
            .and_then(|t| t.as_object())
            .and_then(|t| {
                t.iter()
                    .find(|(k, _)| k.eq_ignore_ascii_case(FPS_TAG))
                    .and_then(|(_, v)| parse_rate(v.as_str()?))
            });
        let fps = tagged.or_else(|| {
            ["r_frame_rate", "avg_frame_rate"]
                .iter()
                .find_map(|k| parse_rate(stream.get(*k)?.as_str()?))
        });
        let mut info = SourceInfo::new("video", w, h, frames as usize, bits);
        info.channels = channels;
        info.path = Some(path.to_path_buf());
        info.fps = fps;
        info.record_fps = fps;
        Ok(FfmpegSource {
            info,
            path: path.to_path_buf(),
            tools: opts.tools.clone(),
            frame_bytes: samples * 2,
            decoder: None,
        })
    }

    /// Start a decoder whose first output frame is `start`.
    fn start(&self, start: usize) -> Result<Decoder> {
        let mut cmd = self.tools.ffmpeg_cmd();
        cmd.args(["-v", "error", "-nostdin", "-i"])
            .arg(&self.path)
            .args(["-map", "0:v:0", "-an", "-sn"]);
        if start > 0 {
            cmd.arg("-vf").arg(format!("select=gte(n\\,{start})"));
        }
        let pix = if self.info.channels == 1 {
            "gray16le"
        } else {
            "rgb48le"
        };
        cmd.args([
            "-fps_mode",
            "passthrough",
            "-f",
            "rawvideo",
            "-pix_fmt",
            pix,
            "-",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
        let mut child = Tools::spawn("ffmpeg", &mut cmd)?;
        let stderr = drain_stderr(&mut child);
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| Error::tool("ffmpeg", "gave no output pipe"))?;
        Ok(Decoder {
            child,
            stdout,
            stderr,
            next: start,
            buf: vec![0u8; self.frame_bytes],
        })
    }

    /// Read the decoder's next frame into its buffer.
    fn pull(&mut self) -> Result<()> {
        let dec = self.decoder.as_mut().expect("decoder started");
        match dec.stdout.read_exact(&mut dec.buf) {
            Ok(()) => {
                dec.next += 1;
                Ok(())
            }
            Err(e) => {
                let got = dec.next;
                let mut dec = self.decoder.take().expect("decoder started");
                let status = dec.child.wait().ok();
                let msg = dec
                    .stderr
                    .take()
                    .and_then(|h| h.join().ok())
                    .unwrap_or_default();
                let why = if msg.trim().is_empty() {
                    format!("{e}")
                } else {
                    first_line(&msg)
                };
                let failed = status.is_some_and(|s| !s.success());
                Err(Error::input(
                    &self.path,
                    if failed || !msg.trim().is_empty() {
                        format!("ffmpeg cannot decode frame {got}: {why}")
                    } else {
                        format!(
                            "the video ended after {got} frames but ffprobe reported {}; the file is truncated",
                            self.info.frames
                        )
                    },
                ))
            }
        }
    }
}

impl super::FrameSource for FfmpegSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        if index >= self.info.frames {
            return Err(index_error(&self.info, index));
        }
        let restart = match &self.decoder {
            Some(d) => index < d.next || index - d.next > SKIP_AHEAD,
            None => true,
        };
        if restart {
            self.decoder = None;
            self.decoder = Some(self.start(index)?);
        }
        while self.decoder.as_ref().is_some_and(|d| d.next <= index) {
            self.pull()?;
        }
        let dec = self.decoder.as_ref().expect("decoder started");
        let data = dec
            .buf
            .chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0)
            .collect();
        Ok(Frame {
            width: self.info.width,
            height: self.info.height,
            channels: self.info.channels,
            data,
        })
    }
}

/// Run ffprobe on the first video stream; returns its JSON. With `count`, packets are counted
/// (`nb_read_packets`).
fn ffprobe(tools: &Tools, path: &Path, count: bool) -> Result<serde_json::Value> {
    let mut cmd = Command::new(&tools.ffprobe);
    cmd.args(["-v", "error", "-select_streams", "v:0"]);
    if count {
        cmd.args(["-count_packets", "-show_entries", "stream=nb_read_packets"]);
    } else {
        cmd.args([
            "-show_entries",
            "stream=width,height,nb_frames,avg_frame_rate,r_frame_rate,pix_fmt,bits_per_raw_sample,codec_name:format_tags",
        ]);
    }
    cmd.args(["-of", "json"]).arg(path).stdin(Stdio::null());
    let out = cmd.output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            missing("ffprobe")
        } else {
            Error::tool("ffprobe", format!("could not be started: {e}"))
        }
    })?;
    if !out.status.success() {
        return Err(Error::input(
            path,
            format!(
                "ffmpeg cannot read this file ({}); it is damaged or not a video",
                first_line(&String::from_utf8_lossy(&out.stderr))
            ),
        ));
    }
    serde_json::from_slice(&out.stdout)
        .map_err(|e| Error::tool("ffprobe", format!("printed unreadable JSON: {e}")))
}

/// The first stream of an ffprobe answer.
fn first_stream(path: &Path, v: &serde_json::Value) -> Result<serde_json::Value> {
    v.get("streams")
        .and_then(|s| s.get(0))
        .cloned()
        .ok_or_else(|| Error::input(path, "has no video stream that ffmpeg can read"))
}

/// `"30000/1001"` or `"30"` → frames per second; `None` for `0/0` and nonsense.
fn parse_rate(s: &str) -> Option<f64> {
    let r = match s.split_once('/') {
        Some((n, d)) => n.trim().parse::<f64>().ok()? / d.trim().parse::<f64>().ok()?,
        None => s.trim().parse().ok()?,
    };
    (r.is_finite() && r > 0.0).then_some(r)
}

/// Bits per sample implied by an ffmpeg pixel-format name (`yuv420p10le` → 10), default 8.
fn pix_fmt_bits(pix: &str) -> u32 {
    let digits: String = pix
        .trim_end_matches("le")
        .trim_end_matches("be")
        .chars()
        .rev()
        .take_while(char::is_ascii_digit)
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    match digits.parse::<u32>() {
        Ok(b @ 9..=16) => b,
        Ok(48) | Ok(64) => 16,
        _ => 8,
    }
}
