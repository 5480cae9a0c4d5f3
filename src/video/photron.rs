//! Photron recordings: a `.cih` (text, `Key : Value` lines) or `.cihx` (XML after a binary
//! preamble) header next to a headerless `.mraw` of row-major frames.
//!
//! Storage is 8-bit, 12-bit packed (three bytes `b0 b1 b2` hold two pixels,
//! `p0 = b0 << 4 | b1 >> 4`, `p1 = (b1 & 0xF) << 8 | b2`) or 16-bit little-endian. Samples are
//! normalised by the storage maximum (255, 4095, 65535); a 16-bit file with 12 effective bits
//! stays `v / 65535`. "Save Step : n" means every n-th recorded frame was saved, so the time
//! between saved frames is `n / record rate`: [`SourceInfo::record_fps`] is the camera rate and
//! [`SourceInfo::fps`] the rate of the saved frames.
//!
//! The `.mraw` is read (positional reads) and decoded one frame at a time; its size must equal
//! `frames × frame bytes` exactly.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use quick_xml::events::Event;
use quick_xml::Reader;

use super::mapped::{decode_samples, frame_bytes, reason_of, RecordingFile};
use super::{index_error, Limits, SourceInfo};
use crate::error::{Error, Result};
use crate::frame::Frame;

/// Largest header file we read, in bytes (real ones are a few kB).
const MAX_HEADER_BYTES: u64 = 16 << 20;

/// The fields of a Photron header that matter for reading frames.
#[derive(Clone, Debug, PartialEq)]
pub struct PhotronHeader {
    /// Frame width in pixels.
    pub width: usize,
    /// Frame height in pixels.
    pub height: usize,
    /// Frames saved in the `.mraw`.
    pub frames: usize,
    /// Camera record rate in frames per second, if given.
    pub record_fps: Option<f64>,
    /// Every `save_step`-th recorded frame was saved (1 when the header has no step).
    pub save_step: u32,
    /// Storage bits per sample ("Color Bit"): 8, 12 or 16 for mono.
    pub color_bit: u32,
    /// Effective bit depth of the sensor data, if given (may exceed `color_bit` when an 8-bit
    /// file was saved from a 12-bit camera).
    pub effective_bits: Option<u32>,
    /// Side of the storage word the effective bits sit on (`"lower"` / `"higher"`), if given.
    pub effective_side: Option<String>,
    /// `true` for a colour recording: the colour type says colour (`Color`, `RGB`, `Bayer…`)
    /// or a header field names a Bayer pattern. `Mono` and `Raw` (what monochrome FASTCAM
    /// models such as the Nova S16 "-M" write) are monochrome.
    pub colour: bool,
    /// The colour type as the header gives it (`Mono`, `Raw`, `Color`, …), if given.
    pub colour_type: Option<String>,
    /// The Bayer pattern a header field names (`RGGB`, `GRBG`, `GBRG`, `BGGR`), if any.
    pub bayer: Option<String>,
    /// Camera model, if given.
    pub camera: Option<String>,
    /// File format named by the header (`MRaw` expected), if given.
    pub file_format: Option<String>,
}

/// Parse a `.cih` text header (`Key : Value` lines; the first occurrence of a key wins).
/// `path` only names the file in errors.
pub fn parse_cih(path: &Path, bytes: &[u8]) -> Result<PhotronHeader> {
    let text = String::from_utf8_lossy(bytes);
    let mut fields: HashMap<String, String> = HashMap::new();
    for line in text.lines() {
        if let Some((k, v)) = line.split_once(':') {
            fields
                .entry(k.trim().to_ascii_lowercase())
                .or_insert_with(|| v.trim().to_string());
        }
    }
    let get = |k: &str| fields.get(&k.to_ascii_lowercase()).map(String::as_str);
    if get("Image Width").is_none() && get("Total Frame").is_none() && get("Color Bit").is_none() {
        return Err(Error::input(
            path,
            "not a Photron .cih header (no `Image Width`, `Total Frame` or `Color Bit` line)",
        ));
    }
    build_header(path, "cih", |field| {
        let key = match field {
            Field::Width => "Image Width",
            Field::Height => "Image Height",
            Field::Frames => "Total Frame",
            Field::RecordRate => "Record Rate(fps)",
            Field::SaveStep => "Save Step",
            Field::ColorBit => "Color Bit",
            Field::ColorType => "Color Type",
            Field::EffectiveDepth => "EffectiveBit Depth",
            Field::EffectiveSide => "EffectiveBit Side",
            Field::Camera => "Camera Type",
            Field::FileFormat => "File Format",
            Field::Bayer => {
                // Any key naming a Bayer pattern.
                let mut keys: Vec<&String> =
                    fields.keys().filter(|k| k.contains("bayer")).collect();
                keys.sort();
                return keys.first().map(|k| ((*k).clone(), fields[*k].clone()));
            }
        };
        get(key).map(|v| (key.to_string(), v.to_string()))
    })
}

/// Parse a `.cihx` header: XML between the first `<cih>` and the last `</cih>`, after a binary
/// preamble. `path` only names the file in errors.
pub fn parse_cihx(path: &Path, bytes: &[u8]) -> Result<PhotronHeader> {
    let start = find(bytes, b"<cih>")
        .ok_or_else(|| Error::input(path, "not a Photron .cihx header (no <cih> element found)"))?;
    let end = rfind(bytes, b"</cih>")
        .filter(|&e| e > start)
        .ok_or_else(|| Error::input(path, "damaged .cihx header: <cih> is never closed"))?;
    let xml = String::from_utf8_lossy(&bytes[start..end + b"</cih>".len()]);
    let fields = xml_leaves(&xml).map_err(|e| {
        Error::input(
            path,
            format!(
                "invalid XML in .cihx header ({e}); the header is damaged, re-export it from PFV"
            ),
        )
    })?;
    build_header(path, "cihx", |field| {
        let keys: &[&str] = match field {
            Field::Width => &[
                "cih/imageDataInfo/resolution/width",
                "cih/imageFileInfo/resolution/width",
            ],
            Field::Height => &[
                "cih/imageDataInfo/resolution/height",
                "cih/imageFileInfo/resolution/height",
            ],
            Field::Frames => &["cih/frameInfo/totalFrame"],
            Field::RecordRate => &["cih/recordInfo/recordRate"],
            Field::SaveStep => &["cih/frameInfo/saveStep", "cih/recordInfo/saveStep"],
            Field::ColorBit => &["cih/imageDataInfo/colorInfo/bit"],
            Field::ColorType => &["cih/imageDataInfo/colorInfo/type"],
            Field::EffectiveDepth => &["cih/imageDataInfo/effectiveBit/depth"],
            Field::EffectiveSide => &["cih/imageDataInfo/effectiveBit/side"],
            Field::Camera => &["cih/deviceInfo/deviceName", "cih/basicInfo/cameraName"],
            Field::FileFormat => &["cih/imageFileInfo/fileFormat"],
            Field::Bayer => {
                // Any element naming a Bayer pattern (e.g. under <colorInfo>).
                let mut keys: Vec<&String> = fields
                    .keys()
                    .filter(|k| k.to_ascii_lowercase().contains("bayer"))
                    .collect();
                keys.sort();
                return keys.first().map(|k| {
                    (
                        format!("<{}>", k.rsplit('/').next().unwrap_or(k)),
                        fields[*k].clone(),
                    )
                });
            }
        };
        keys.iter().find_map(|k| {
            fields.get(*k).map(|v| {
                (
                    format!("<{}>", k.rsplit('/').next().unwrap_or(k)),
                    v.clone(),
                )
            })
        })
    })
}

/// Leaf element texts of an XML document, keyed by their `/`-joined element path (first
/// occurrence wins).
fn xml_leaves(xml: &str) -> std::result::Result<HashMap<String, String>, String> {
    let mut reader = Reader::from_str(xml);
    reader.config_mut().trim_text(true);
    let mut stack: Vec<String> = Vec::new();
    let mut out = HashMap::new();
    loop {
        match reader.read_event() {
            Ok(Event::Start(e)) => {
                stack.push(String::from_utf8_lossy(e.name().as_ref()).into_owned());
            }
            Ok(Event::End(_)) => {
                stack.pop();
            }
            Ok(Event::Text(t)) => {
                if !stack.is_empty() {
                    let text = t.decode().map_err(|e| e.to_string())?;
                    out.entry(stack.join("/"))
                        .or_insert_with(|| text.trim().to_string());
                }
            }
            Ok(Event::Eof) => break,
            Ok(_) => {}
            Err(e) => return Err(format!("at byte {}: {e}", reader.error_position())),
        }
    }
    if let Some(open) = stack.last() {
        return Err(format!("document ends inside <{open}>"));
    }
    Ok(out)
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn rfind(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).rposition(|w| w == needle)
}

/// The header fields we use, looked up per header flavour.
#[derive(Clone, Copy)]
enum Field {
    Width,
    Height,
    Frames,
    RecordRate,
    SaveStep,
    ColorBit,
    ColorType,
    EffectiveDepth,
    EffectiveSide,
    Camera,
    FileFormat,
    Bayer,
}

/// Validate and convert header fields; `lookup` returns `(key as the user sees it, value)`.
fn build_header(
    path: &Path,
    kind: &str,
    lookup: impl Fn(Field) -> Option<(String, String)>,
) -> Result<PhotronHeader> {
    let required = |f: Field, name: &str| -> Result<(String, String)> {
        lookup(f).ok_or_else(|| {
            Error::input(
                path,
                format!("the .{kind} header has no {name}; the header is incomplete or damaged"),
            )
        })
    };
    let int = |(key, v): (String, String)| -> Result<u64> {
        v.trim().parse::<u64>().map_err(|_| {
            Error::input(
                path,
                format!("header field {key} = {v:?} is not a whole number"),
            )
        })
    };
    let width = int(required(Field::Width, "image width")?)?;
    let height = int(required(Field::Height, "image height")?)?;
    let frames = int(required(Field::Frames, "total frame count")?)?;
    let color_bit = int(required(Field::ColorBit, "colour bit depth")?)?;
    let record_fps = match lookup(Field::RecordRate) {
        None => None,
        Some((key, v)) => {
            let r: f64 = v.trim().parse().map_err(|_| {
                Error::input(path, format!("header field {key} = {v:?} is not a number"))
            })?;
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::input(
                    path,
                    format!("header field {key} = {v:?} is not a positive frame rate"),
                ));
            }
            Some(r)
        }
    };
    let save_step = match lookup(Field::SaveStep) {
        None => 1,
        Some(kv) => {
            let key = kv.0.clone();
            let s = int(kv)?;
            if s == 0 || s > u32::MAX as u64 {
                return Err(Error::input(
                    path,
                    format!("header field {key} = {s} is not a valid save step (≥ 1)"),
                ));
            }
            s as u32
        }
    };
    let effective_bits = match lookup(Field::EffectiveDepth) {
        None => None,
        Some(kv) => Some(int(kv)?.min(64) as u32),
    };
    let effective_side = lookup(Field::EffectiveSide).map(|(_, v)| v.trim().to_ascii_lowercase());
    let colour_type = lookup(Field::ColorType).map(|(_, v)| v.trim().to_string());
    // A Bayer field counts when it names a pattern (some headers carry the field with an empty
    // or "none" value on monochrome cameras).
    let bayer = lookup(Field::Bayer)
        .map(|(_, v)| v.trim().to_ascii_uppercase())
        .filter(|v| {
            ["RGGB", "GRBG", "GBRG", "BGGR"]
                .iter()
                .any(|p| v.contains(p))
        });
    let says_colour = colour_type.as_deref().is_some_and(|t| {
        let t = t.to_ascii_lowercase();
        ["color", "colour", "rgb", "bayer"]
            .iter()
            .any(|c| t.contains(c))
    });
    let colour = says_colour || bayer.is_some();
    let camera = lookup(Field::Camera)
        .map(|(_, v)| v.trim().to_string())
        .filter(|v| !v.is_empty());
    let file_format = lookup(Field::FileFormat).map(|(_, v)| v.trim().to_string());
    let too_big = |what: &str, v: u64| {
        Error::input(path, format!("header {what} {v} is too large to be real"))
    };
    Ok(PhotronHeader {
        width: usize::try_from(width).map_err(|_| too_big("width", width))?,
        height: usize::try_from(height).map_err(|_| too_big("height", height))?,
        frames: usize::try_from(frames).map_err(|_| too_big("frame count", frames))?,
        record_fps,
        save_step,
        color_bit: u32::try_from(color_bit).map_err(|_| too_big("bit depth", color_bit))?,
        effective_bits,
        effective_side,
        colour,
        colour_type,
        bayer,
        camera,
        file_format,
    })
}

/// A Photron `.mraw` recording read through its header.
pub struct PhotronSource {
    info: SourceInfo,
    map: RecordingFile,
    frame_bytes: usize,
    samples: usize,
}

impl PhotronSource {
    /// Open from the `.cih`, `.cihx` or `.mraw` path (the other file must share its stem).
    pub fn open(path: &Path, limits: &Limits) -> Result<Self> {
        let (header_path, mraw_path) = companion_paths(path)?;
        let header_bytes = read_header(&header_path)?;
        let header = match super::extension(&header_path).as_deref() {
            Some("cihx") => parse_cihx(&header_path, &header_bytes)?,
            _ => parse_cih(&header_path, &header_bytes)?,
        };
        Self::from_header(&header_path, &mraw_path, &header, limits)
    }

    /// Open `mraw_path` described by an already parsed `header` (read from `header_path`).
    pub fn from_header(
        header_path: &Path,
        mraw_path: &Path,
        header: &PhotronHeader,
        limits: &Limits,
    ) -> Result<Self> {
        if let Some(f) = &header.file_format {
            if !f.eq_ignore_ascii_case("mraw") {
                return Err(Error::input(
                    header_path,
                    format!("file format {f:?} is not supported; save the recording as MRaw"),
                ));
            }
        }
        if header.colour {
            let what = match (&header.bayer, &header.colour_type) {
                (Some(p), _) => format!("colour (Bayer {p})"),
                (None, Some(t)) => format!("colour (type {t:?})"),
                (None, None) => "colour".to_string(),
            };
            return Err(Error::input(
                header_path,
                format!("{what} MRAW recordings are not read (no demosaicing); save the recording from PFV as mono MRaw or as a TIFF sequence"),
            ));
        }
        let bits = header.color_bit;
        if !matches!(bits, 8 | 12 | 16) {
            return Err(Error::input(
                header_path,
                format!("unsupported bit depth {bits}: mono MRAW storage must be 8, 12 or 16 bits"),
            ));
        }
        if header.frames == 0 {
            return Err(Error::input(
                header_path,
                "header says the recording has 0 frames",
            ));
        }
        let samples = limits.check(header_path, header.width, header.height, 1)?;
        let frame_bytes = frame_bytes(samples, bits).ok_or_else(|| {
            Error::input(
                header_path,
                format!(
                    "12-bit packed frames need an even pixel count, but {}×{} is odd",
                    header.width, header.height
                ),
            )
        })?;
        let map = RecordingFile::open(mraw_path)?;
        let expected = (frame_bytes as u64).checked_mul(header.frames as u64);
        if expected != Some(map.len()) {
            let exp = expected.map_or("more than 2^64".to_string(), |e| e.to_string());
            let what = if expected.is_some_and(|e| e < map.len()) {
                "is larger than its header describes"
            } else {
                "is truncated"
            };
            return Err(Error::input(
                mraw_path,
                format!(
                    "{what}: {exp} bytes expected ({} frames of {}×{} px at {bits} bits), {} bytes actual; check that it belongs to {}",
                    header.frames,
                    header.width,
                    header.height,
                    map.len(),
                    header_path.display()
                ),
            ));
        }
        let mut info = SourceInfo::new(
            "photron-mraw",
            header.width,
            header.height,
            header.frames,
            bits,
        );
        info.path = Some(mraw_path.to_path_buf());
        info.record_fps = header.record_fps;
        info.save_step = header.save_step;
        info.fps = header.record_fps.map(|r| r / header.save_step as f64);
        info.effective_bits = header.effective_bits.unwrap_or(bits).clamp(1, bits);
        info.effective_side = header.effective_side.clone();
        if bits == 12 {
            info.packing = Some("packed".into());
        }
        info.camera = header.camera.clone();
        Ok(PhotronSource {
            info,
            map,
            frame_bytes,
            samples,
        })
    }
}

impl super::FrameSource for PhotronSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        if index >= self.info.frames {
            return Err(index_error(&self.info, index));
        }
        let offset = index as u64 * self.frame_bytes as u64;
        let raw = self
            .map
            .read(offset, self.frame_bytes as u64)
            .map_err(|e| {
                Error::input(
                    self.info.path.clone().unwrap_or_default(),
                    format!("frame {index}: {}", reason_of(&e)),
                )
            })?;
        let mut data = vec![0f32; self.samples];
        decode_samples(raw, self.info.storage_bits, &mut data);
        Ok(Frame::grey(self.info.width, self.info.height, data))
    }
}

/// Read a header file, refusing absurdly large ones.
fn read_header(path: &Path) -> Result<Vec<u8>> {
    let len = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    if len > MAX_HEADER_BYTES {
        return Err(Error::input(
            path,
            format!("{len} bytes is far too large for a Photron header; is this the right file?"),
        ));
    }
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// `(header, mraw)` for a path to either of them.
fn companion_paths(path: &Path) -> Result<(PathBuf, PathBuf)> {
    let first_existing = |exts: &[&str]| -> Option<PathBuf> {
        exts.iter()
            .map(|e| path.with_extension(e))
            .find(|p| p.is_file())
    };
    match super::extension(path).as_deref() {
        Some("mraw") => {
            let header = first_existing(&["cihx", "cih", "CIHX", "CIH"]).ok_or_else(|| {
                Error::input(
                    path,
                    format!(
                        "no header found next to it (looked for {} and {})",
                        path.with_extension("cihx").display(),
                        path.with_extension("cih").display()
                    ),
                )
            })?;
            Ok((header, path.to_path_buf()))
        }
        _ => {
            let mraw = first_existing(&["mraw", "MRAW"]).ok_or_else(|| {
                Error::input(
                    path,
                    format!(
                        "no image data found next to the header (looked for {})",
                        path.with_extension("mraw").display()
                    ),
                )
            })?;
            Ok((path.to_path_buf(), mraw))
        }
    }
}
