//! A directory of PNG, TIFF or BMP frames (8 or 16 bits, grey or RGB; alpha is dropped).
//!
//! Files are ordered by natural sort (`frame2` before `frame10`); hidden files and other
//! extensions are ignored. An optional `meta.json` with `{"fps": <frames per second>}` gives the
//! frame rate. Every frame must have the size, channel count and bit depth of the first.

use std::cmp::Ordering;
use std::path::{Path, PathBuf};

use image::{ColorType, DynamicImage, ImageDecoder, ImageReader};

use super::{index_error, Limits, SourceInfo};
use crate::error::{Error, Result};
use crate::frame::Frame;

/// Extensions recognised as frames (compared case-insensitively).
pub const IMAGE_EXTENSIONS: &[&str] = &["png", "tif", "tiff", "bmp"];

/// Largest `meta.json` we read, in bytes.
const MAX_META_BYTES: u64 = 1 << 20;

/// A sequence of image files read one frame at a time.
pub struct ImageSequence {
    info: SourceInfo,
    files: Vec<PathBuf>,
    colour: ColorType,
    limits: Limits,
}

impl ImageSequence {
    /// List and check `dir`; reads the header of the first frame and `meta.json` if present.
    pub fn open(dir: &Path, limits: &Limits) -> Result<Self> {
        let files = list_frames(dir)?;
        let first = &files[0];
        let (w, h, colour) = header(first, limits)?;
        let (channels, bits) = layout(first, colour)?;
        let mut info = SourceInfo::new("image-sequence", w as usize, h as usize, files.len(), bits);
        info.channels = channels;
        info.path = Some(dir.to_path_buf());
        info.fps = read_meta_fps(dir)?;
        info.record_fps = info.fps;
        limits.check(first, info.width, info.height, channels)?;
        Ok(ImageSequence {
            info,
            files,
            colour,
            limits: *limits,
        })
    }

    /// The frame files, in frame order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }
}

impl super::FrameSource for ImageSequence {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        let path = self
            .files
            .get(index)
            .ok_or_else(|| index_error(&self.info, index))?;
        let (w, h, colour) = header(path, &self.limits)?;
        if (w as usize, h as usize) != (self.info.width, self.info.height) || colour != self.colour
        {
            return Err(Error::input(
                path,
                format!(
                    "is {w}×{h} {colour:?} but the first frame ({}) is {}×{} {:?}; all frames of a sequence must match",
                    self.files[0].display(),
                    self.info.width,
                    self.info.height,
                    self.colour
                ),
            ));
        }
        let img = decoder(path, &self.limits)
            .and_then(|d| DynamicImage::from_decoder(d).map_err(|e| corrupt(path, &e)))
            .map_err(|e| match e {
                // Name the frame as well as the file.
                Error::Input { path, reason } => {
                    Error::input(path, format!("frame {index}: {reason}"))
                }
                other => other,
            })?;
        Ok(to_frame(img, self.info.channels))
    }
}

/// Convert a decoded image to a normalised frame with `channels` channels.
fn to_frame(img: DynamicImage, channels: usize) -> Frame {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let data: Vec<f32> = match (img, channels) {
        (DynamicImage::ImageLuma8(b), _) => {
            b.into_raw().iter().map(|&v| v as f32 / 255.0).collect()
        }
        (DynamicImage::ImageLumaA8(b), _) => b
            .into_raw()
            .chunks_exact(2)
            .map(|p| p[0] as f32 / 255.0)
            .collect(),
        (DynamicImage::ImageLuma16(b), _) => {
            b.into_raw().iter().map(|&v| v as f32 / 65535.0).collect()
        }
        (DynamicImage::ImageLumaA16(b), _) => b
            .into_raw()
            .chunks_exact(2)
            .map(|p| p[0] as f32 / 65535.0)
            .collect(),
        (DynamicImage::ImageRgb8(b), _) => b.into_raw().iter().map(|&v| v as f32 / 255.0).collect(),
        (DynamicImage::ImageRgba8(b), _) => b
            .into_raw()
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .map(|v| v as f32 / 255.0)
            .collect(),
        (DynamicImage::ImageRgb16(b), _) => {
            b.into_raw().iter().map(|&v| v as f32 / 65535.0).collect()
        }
        (DynamicImage::ImageRgba16(b), _) => b
            .into_raw()
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .map(|v| v as f32 / 65535.0)
            .collect(),
        (other, 1) => other
            .to_luma32f()
            .into_raw()
            .iter()
            .map(|v| v.clamp(0.0, 1.0))
            .collect(),
        (other, _) => other
            .to_rgb32f()
            .into_raw()
            .iter()
            .map(|v| v.clamp(0.0, 1.0))
            .collect(),
    };
    Frame {
        width: w,
        height: h,
        channels,
        data,
    }
}

/// `(channels, storage bits)` of a colour type, or an error naming `path`.
fn layout(path: &Path, colour: ColorType) -> Result<(usize, u32)> {
    match colour {
        ColorType::L8 | ColorType::La8 => Ok((1, 8)),
        ColorType::L16 | ColorType::La16 => Ok((1, 16)),
        ColorType::Rgb8 | ColorType::Rgba8 => Ok((3, 8)),
        ColorType::Rgb16 | ColorType::Rgba16 => Ok((3, 16)),
        other => Err(Error::input(
            path,
            format!("unsupported pixel format {other:?}: frames must be 8 or 16-bit grey or RGB"),
        )),
    }
}

fn corrupt(path: &Path, e: &image::ImageError) -> Error {
    match e {
        image::ImageError::Limits(_) => Error::input(
            path,
            format!("{e}; raise --max-frame-pixels if the image is right"),
        ),
        _ => Error::input(
            path,
            format!("cannot decode frame ({e}); the file is corrupt"),
        ),
    }
}

/// An image decoder for `path` with allocation limits from `limits`.
fn decoder(path: &Path, limits: &Limits) -> Result<impl ImageDecoder> {
    let mut reader = ImageReader::open(path)
        .map_err(|e| Error::io(path, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    let mut lim = image::Limits::default();
    // RGBA at 16 bits is the widest layout we accept: 8 bytes per pixel, plus decoder slack.
    lim.max_alloc = Some((limits.max_frame_pixels as u64).saturating_mul(16));
    reader.limits(lim);
    reader.into_decoder().map_err(|e| corrupt(path, &e))
}

/// Width, height and colour type from the header of `path`, checked against `limits`.
fn header(path: &Path, limits: &Limits) -> Result<(u32, u32, ColorType)> {
    let d = decoder(path, limits)?;
    let (w, h) = d.dimensions();
    limits.check(path, w as usize, h as usize, 1)?;
    Ok((w, h, d.color_type()))
}

/// The frame files of `dir` in natural order; an error if there are none.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if name.starts_with('.') {
            continue;
        }
        let p = entry.path();
        let is_image = super::extension(&p).is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.as_str()));
        if is_image && p.is_file() {
            files.push(p);
        }
    }
    if files.is_empty() {
        return Err(Error::input(
            dir,
            "contains no PNG, TIFF or BMP frames; give a directory of numbered images",
        ));
    }
    files.sort_by(|a, b| {
        let an = a.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let bn = b.file_name().and_then(|n| n.to_str()).unwrap_or("");
        natural_cmp(an, bn)
    });
    Ok(files)
}

/// Natural order: digit runs compare as numbers (`frame2 < frame10`), other text compares
/// byte-wise; ties break on the plain string.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut x, mut y) = (a.as_bytes(), b.as_bytes());
    loop {
        match (x.first(), y.first()) {
            (None, None) => return a.cmp(b),
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(c), Some(d)) if c.is_ascii_digit() && d.is_ascii_digit() => {
                let nx = x.iter().take_while(|c| c.is_ascii_digit()).count();
                let ny = y.iter().take_while(|c| c.is_ascii_digit()).count();
                let (dx, dy) = (&x[..nx], &y[..ny]);
                let tx = trim_zeros(dx);
                let ty = trim_zeros(dy);
                let ord = tx.len().cmp(&ty.len()).then_with(|| tx.cmp(ty));
                if ord != Ordering::Equal {
                    return ord;
                }
                x = &x[nx..];
                y = &y[ny..];
            }
            (Some(c), Some(d)) => {
                if c != d {
                    return c.cmp(d);
                }
                x = &x[1..];
                y = &y[1..];
            }
        }
    }
}

fn trim_zeros(d: &[u8]) -> &[u8] {
    let n = d.iter().take_while(|&&c| c == b'0').count();
    &d[n..]
}

/// `fps` from `dir/meta.json`, if the file exists.
fn read_meta_fps(dir: &Path) -> Result<Option<f64>> {
    let path = dir.join("meta.json");
    let Ok(meta) = std::fs::metadata(&path) else {
        return Ok(None);
    };
    if meta.len() > MAX_META_BYTES {
        return Err(Error::input(
            &path,
            "is too large to be a frame-rate description",
        ));
    }
    let text = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    let v: serde_json::Value = serde_json::from_slice(&text)
        .map_err(|e| Error::input(&path, format!("is not valid JSON ({e}); fix or remove it")))?;
    match v.get("fps") {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(f) => match f.as_f64() {
            Some(f) if f.is_finite() && f > 0.0 => Ok(Some(f)),
            _ => Err(Error::input(
                &path,
                format!("\"fps\" must be a positive number of frames per second, not {f}"),
            )),
        },
    }
}
