//! Phantom `.cine` recordings (uncompressed mono: 8-bit, 16-bit, packed 12-bit and packed
//! 10-bit).
//!
//! Layout (all little-endian; offsets in bytes):
//!
//! * `CINEFILEHEADER` at 0 (44 bytes): `Type` u16 = `"CI"` @0, `Headersize` u16 @2,
//!   `Compression` u16 @4 (0 = uncompressed), `Version` u16 @6 (1), `ImageCount` u32 @20,
//!   `OffImageHeader` u32 @24, `OffSetup` u32 @28, `OffImageOffsets` u32 @32.
//! * `BITMAPINFOHEADER` at `OffImageHeader` (40 bytes): `biWidth` i32 @4, `biHeight` i32 @8
//!   (its sign gives the row order of unpacked frames only; see "Row order" below), `biPlanes` u16
//!   @12, `biBitCount` u16 @14 (8 or 16), `biCompression` u32 @16 (0 = `BI_RGB`,
//!   256 = `BI_PACKED`: 10-bit packed, 1024 = `BI_PACKED_12L`: 12-bit packed), `biSizeImage`
//!   u32 @20.
//! * `SETUP` at `OffSetup`: `FrameRate16` u16 @0, mark `"ST"` u16 @140, `Length` u16 @142,
//!   `CameraVersion` u32 @792, `FrameRate` u32 @768 (frames per second), `CFA` u32 @808
//!   (colour filter array, named when raw colour frames are refused), `RealBPP` u32 @896
//!   (real bit depth of the sensor data).
//! * At `OffImageOffsets`, `ImageCount` u64 offsets, one per frame. Each frame starts with an
//!   annotation block whose first u32 is the block size `A` (≥ 8) and whose last u32 is the
//!   image size in bytes; the pixels follow at `offset + A`.
//!
//! Packed frames are a big-endian bit stream (the first pixel in the most significant bits of the
//! first byte). Packed 12-bit (`BI_PACKED_12L`; also `BI_PACKED` when `biSizeImage` is
//! 12-bit-sized and `RealBPP` is 12, as older writers made them): three bytes hold two pixels,
//! `p0 = b0 << 4 | b1 >> 4`, `p1 = (b1 & 0xF) << 8 | b2` (as in Photron MRAW). Packed 10-bit
//! (`BI_PACKED`): five bytes hold four 10-bit codes, `c0 = b0 << 2 | b1 >> 6`,
//! `c1 = (b1 & 0x3F) << 4 | b2 >> 4`, `c2 = (b2 & 0xF) << 6 | b3 >> 2`, `c3 = (b3 & 3) << 8 | b4`;
//! each code is the camera's log encoding of a 12-bit sample, restored through Phantom's
//! published 10 → 12-bit table ([`super::phantom_lut`]), so the effective depth is 12 bits.
//! Samples are normalised by the storage maximum: 8-bit `/255`, 16-bit `/65535` (also when
//! `RealBPP` is 12 or 14), packed 12-bit `/4095`, packed 10-bit `table[code] / 4095` (no
//! black/white-level stretch: the table's own range, 2..4095, is kept).
//!
//! **Row order.** Unpacked 8- and 16-bit frames (`BI_RGB`) follow the Windows DIB rule: rows are
//! stored bottom-up when `biHeight` is positive (what Phantom cameras write) and top-down when it
//! is negative. Packed 10- and 12-bit frames (`BI_PACKED`, `BI_PACKED_12L`) are stored top-down
//! whatever `biHeight`'s sign, and are never flipped. Three independent readers agree:
//! pims' `Cine` flips every frame and flips packed ones back, pycine's `create_raw_array` flips
//! unpacked frames only, and `cine-handler` (the reader pyidi uses) never flips packed frames. A
//! real camera file shows it: the packed 10-bit frame of pycine's `testfiles/chart1.cine`
//! (2048×1080, `biHeight` +1080) is a colour checker whose grey row, white to black left to
//! right, comes last in stored order: upright as stored.

use std::path::{Path, PathBuf};

use super::mapped::{decode_samples, i32_at, reason_of, u16_at, u32_at, u64_at, RecordingFile};
use super::{index_error, Limits, SourceInfo};
use crate::error::{Error, Result};
use crate::frame::Frame;

/// `Type` field of a CINEFILEHEADER: the bytes `"CI"`.
pub const CINE_MAGIC: u16 = u16::from_le_bytes(*b"CI");
/// Mark at SETUP offset 140: the bytes `"ST"`.
pub const SETUP_MARK: u16 = u16::from_le_bytes(*b"ST");
/// `biCompression` of packed 10-bit frames (older writers also used it for packed 12-bit).
pub const BI_PACKED: u32 = 256;
/// `biCompression` of packed 12-bit frames.
pub const BI_PACKED_12L: u32 = 1024;
/// Size of the CINEFILEHEADER in bytes.
pub const CINEFILEHEADER_SIZE: usize = 44;
/// Size of the BITMAPINFOHEADER in bytes.
pub const BITMAPINFOHEADER_SIZE: usize = 40;
/// SETUP offset of the `"ST"` mark.
pub const SETUP_MARK_OFFSET: usize = 140;
/// SETUP offset of `CameraVersion` (u32).
pub const SETUP_CAMERA_VERSION_OFFSET: usize = 792;
/// SETUP offset of `FrameRate` (u32, frames per second).
pub const SETUP_FRAME_RATE_OFFSET: usize = 768;
/// SETUP offset of `CFA` (u32): the sensor's colour filter array (0 grey, 1 VRI, 2 VRIV6,
/// 3 Bayer GB/RG, 4 Bayer flipped RG/GB).
pub const SETUP_CFA_OFFSET: usize = 808;
/// SETUP offset of `RealBPP` (u32, bits).
pub const SETUP_REAL_BPP_OFFSET: usize = 896;
/// Bytes of SETUP this reader needs.
pub const SETUP_MIN_LENGTH: usize = SETUP_REAL_BPP_OFFSET + 4;

/// What the headers of a `.cine` say.
#[derive(Clone, Debug, PartialEq)]
pub struct CineHeader {
    /// Frame width in pixels.
    pub width: usize,
    /// Frame height in pixels.
    pub height: usize,
    /// `true` when rows are stored bottom-up: an unpacked (8- or 16-bit) frame with
    /// `biHeight > 0`. Packed frames are always stored top-down (the module's "Row order").
    pub bottom_up: bool,
    /// Storage bits per sample: 8, 16, or 10 / 12 for packed frames.
    pub storage_bits: u32,
    /// Real bit depth (`RealBPP`, or the storage depth when absent).
    pub real_bits: u32,
    /// Frame rate in frames per second (`FrameRate`, else `FrameRate16`), when non-zero.
    pub fps: Option<f64>,
    /// `CameraVersion` from SETUP (e.g. 640 for a Phantom v640), when non-zero.
    pub camera_version: Option<u32>,
    /// File offset of each frame's annotation block.
    pub frame_offsets: Vec<u64>,
}

impl CineHeader {
    /// Bytes of pixel data in one frame (rows unpadded).
    pub fn frame_bytes(&self) -> Option<usize> {
        super::mapped::frame_bytes(self.width.checked_mul(self.height)?, self.storage_bits)
    }
}

/// Parse the headers and offset table of a whole `.cine` file held in `data`. Every offset is
/// checked against `data.len()`; `limits` bounds the frame size. `path` names the file in errors.
pub fn parse_cine_header(path: &Path, data: &[u8], limits: &Limits) -> Result<CineHeader> {
    parse_cine_header_in(path, data, data.len() as u64, limits)
}

/// Bytes at the start of a `.cine` that hold its headers and offset table, from its
/// CINEFILEHEADER (`head`, at least 44 bytes), capped to `file_len`.
fn header_region(head: &[u8], file_len: u64) -> u64 {
    let r32 = |o| u32_at(head, o).unwrap_or(0) as u64;
    let (off_bih, off_setup, off_offsets, count) = (r32(24), r32(28), r32(32), r32(20));
    let end = (off_bih + BITMAPINFOHEADER_SIZE as u64)
        .max(off_setup + SETUP_MIN_LENGTH as u64)
        .max(off_offsets.saturating_add(count.saturating_mul(8)))
        .max(CINEFILEHEADER_SIZE as u64);
    end.min(file_len)
}

/// [`parse_cine_header`] of a file of `file_len` bytes whose first bytes (all of its headers
/// and its offset table, or the whole file if shorter) are `data`.
fn parse_cine_header_in(
    path: &Path,
    data: &[u8],
    file_len: u64,
    limits: &Limits,
) -> Result<CineHeader> {
    let bad = |what: String| Error::input(path, what);
    let short = |what: &str| {
        bad(format!(
            "the file ends inside the {what} ({} bytes); it is truncated or not a .cine",
            data.len()
        ))
    };
    if data.len() < CINEFILEHEADER_SIZE {
        return Err(short("CINEFILEHEADER"));
    }
    let r16 = |o| u16_at(data, o).unwrap_or(0);
    let r32 = |o| u32_at(data, o).unwrap_or(0);
    if r16(0) != CINE_MAGIC {
        return Err(bad(
            "not a Phantom .cine file (it does not start with \"CI\")".into(),
        ));
    }
    let compression = r16(4);
    if compression == 2 {
        // Uninterpolated colour-filter-array frames: name the pattern (SETUP `CFA`).
        let cfa = (r32(28) as usize)
            .checked_add(SETUP_CFA_OFFSET)
            .and_then(|o| u32_at(data, o))
            .unwrap_or(0);
        let pattern = match cfa & 0x00FF_FFFF {
            1 => "Bayer GBRG/RGGB (VRI)",
            2 => "Bayer BGGR/GRBG (VRIV6)",
            3 => "Bayer GBRG",
            4 => "Bayer RGGB",
            _ => "colour filter array",
        };
        return Err(bad(format!(
            "raw colour ({pattern}) cine frames are not read (no demosaicing); export the cine from PCC as mono or as a TIFF sequence"
        )));
    }
    if compression != 0 {
        return Err(bad(format!(
            "compression {compression} (JPEG) is not supported; export the cine as uncompressed mono"
        )));
    }
    let image_count = r32(20) as usize;
    let off_bih = r32(24) as usize;
    let off_setup = r32(28) as usize;
    let off_offsets = r32(32) as usize;
    if image_count == 0 {
        return Err(bad("header says the recording has 0 frames".into()));
    }

    // BITMAPINFOHEADER
    if off_bih
        .checked_add(BITMAPINFOHEADER_SIZE)
        .is_none_or(|e| e > data.len())
    {
        return Err(bad(format!(
            "BITMAPINFOHEADER offset {off_bih} is past the end of the file ({} bytes)",
            data.len()
        )));
    }
    let bi_width = i32_at(data, off_bih + 4).unwrap_or(0);
    let bi_height = i32_at(data, off_bih + 8).unwrap_or(0);
    let bi_bit_count = r16(off_bih + 14);
    let bi_compression = r32(off_bih + 16);
    let bi_size_image = r32(off_bih + 20);
    if bi_width <= 0 || bi_height == 0 {
        return Err(bad(format!(
            "BITMAPINFOHEADER gives an impossible frame size {bi_width}×{bi_height}"
        )));
    }
    let width = bi_width as usize;
    let height = bi_height.unsigned_abs() as usize;

    // SETUP
    if off_setup
        .checked_add(SETUP_MIN_LENGTH)
        .is_none_or(|e| e > data.len())
    {
        return Err(bad(format!(
            "SETUP offset {off_setup} leaves fewer than {SETUP_MIN_LENGTH} bytes before the end of the file ({} bytes)",
            data.len()
        )));
    }
    if r16(off_setup + SETUP_MARK_OFFSET) != SETUP_MARK {
        return Err(bad(
            "SETUP block has no \"ST\" mark (a pre-2003 cine version, not supported)".into(),
        ));
    }
    let setup_len = r16(off_setup + SETUP_MARK_OFFSET + 2) as usize;
    if setup_len < SETUP_MIN_LENGTH {
        return Err(bad(format!(
            "SETUP block is {setup_len} bytes, shorter than the {SETUP_MIN_LENGTH} this reader needs"
        )));
    }
    let rate32 = r32(off_setup + SETUP_FRAME_RATE_OFFSET);
    let rate16 = r16(off_setup) as u32;
    let rate = if rate32 != 0 { rate32 } else { rate16 };
    let fps = (rate != 0).then_some(rate as f64);
    let camera_version = Some(r32(off_setup + SETUP_CAMERA_VERSION_OFFSET)).filter(|&v| v != 0);
    let real_bpp = r32(off_setup + SETUP_REAL_BPP_OFFSET);

    let (storage_bits, real_bits) = match (bi_compression, bi_bit_count) {
        (0, 8) => (8, if real_bpp == 0 { 8 } else { real_bpp.min(8) }),
        (0, 16) => (16, if real_bpp == 0 { 16 } else { real_bpp.min(16) }),
        (0, 24) | (0, 48) => {
            return Err(bad(format!(
                "{bi_bit_count}-bit colour cine frames are not supported; export as mono"
            )))
        }
        (BI_PACKED_12L, _) => (12, 12),
        (BI_PACKED, _) => {
            // 10-bit packed, unless the frame size and RealBPP say 12-bit (older writers).
            let pixels = (width as u64).saturating_mul(height as u64);
            let size_12 = pixels.saturating_mul(3) / 2;
            if u64::from(bi_size_image) == size_12 && real_bpp == 12 {
                (12, 12)
            } else {
                (10, 12)
            }
        }
        (0, b) => {
            return Err(bad(format!(
            "unsupported bit depth {b}: mono cine frames must be 8 or 16 bits (or packed 10 or 12)"
        )))
        }
        (c, _) => {
            return Err(bad(format!(
                "unsupported bitmap compression {c}; export the cine as uncompressed"
            )))
        }
    };
    // Only unpacked frames follow biHeight's sign (the module's "Row order").
    let bottom_up = bi_height > 0 && bi_compression == 0;
    let samples = limits.check(path, width, height, 1)?;
    let frame_bytes = super::mapped::frame_bytes(samples, storage_bits).ok_or_else(|| {
        bad(format!(
            "packed 12-bit frames need an even pixel count, but {width}×{height} is odd"
        ))
    })?;

    // Offset table.
    let table_len = image_count.checked_mul(8);
    if table_len
        .and_then(|l| l.checked_add(off_offsets))
        .is_none_or(|e| e > data.len())
    {
        return Err(bad(format!(
            "the image offset table ({image_count} frames at offset {off_offsets}) runs past the end of the file ({} bytes)",
            data.len()
        )));
    }
    let min_frame = (frame_bytes as u64).saturating_add(8);
    let mut frame_offsets = Vec::with_capacity(image_count);
    for i in 0..image_count {
        let off = u64_at(data, off_offsets + 8 * i).unwrap_or(u64::MAX);
        if off.checked_add(min_frame).is_none_or(|e| e > file_len) {
            return Err(bad(format!(
                "frame {i} offset {off} is past the end of the file ({file_len} bytes, a frame needs {min_frame}); the file is truncated or damaged"
            )));
        }
        frame_offsets.push(off);
    }
    Ok(CineHeader {
        width,
        height,
        bottom_up,
        storage_bits,
        real_bits,
        fps,
        camera_version,
        frame_offsets,
    })
}

/// A Phantom `.cine` recording.
pub struct CineSource {
    info: SourceInfo,
    header: CineHeader,
    file: RecordingFile,
    path: PathBuf,
}

impl CineSource {
    /// Open and validate a `.cine` file (its headers and offset table are read; frames are
    /// read and decoded on demand).
    pub fn open(path: &Path, limits: &Limits) -> Result<Self> {
        let mut file = RecordingFile::open(path)?;
        let head = file.head(CINEFILEHEADER_SIZE as u64)?;
        let region = header_region(&head, file.len());
        if region > 1 << 30 {
            return Err(Error::input(
                path,
                format!("the headers and offset table claim {region} bytes; the header is damaged"),
            ));
        }
        let data = file.head(region)?;
        let header = parse_cine_header_in(path, &data, file.len(), limits)?;
        let mut info = SourceInfo::new(
            "phantom-cine",
            header.width,
            header.height,
            header.frame_offsets.len(),
            header.storage_bits,
        );
        info.path = Some(path.to_path_buf());
        info.effective_bits = header.real_bits;
        info.packing = match header.storage_bits {
            10 => Some("packed, log-encoded (10 → 12-bit table)".into()),
            12 => Some("packed".into()),
            _ => None,
        };
        info.record_fps = header.fps;
        info.fps = header.fps;
        info.camera = header.camera_version.map(|v| format!("Phantom v{v}"));
        Ok(CineSource {
            info,
            header,
            file,
            path: path.to_path_buf(),
        })
    }

    /// The parsed headers.
    pub fn header(&self) -> &CineHeader {
        &self.header
    }

    /// Locate frame `index`: `(annotation block offset, annotation size, pixel offset, pixel
    /// bytes available)`, all checked against the file.
    fn locate(&mut self, index: usize) -> Result<(u64, u64, u64, u64)> {
        let off = *self
            .header
            .frame_offsets
            .get(index)
            .ok_or_else(|| index_error(&self.info, index))?;
        let frame_error =
            |path: &Path, e: Error| Error::input(path, format!("frame {index}: {}", reason_of(&e)));
        let ann = self
            .file
            .u32_at(off)
            .map_err(|e| frame_error(&self.path, e))? as u64;
        if ann < 8 {
            return Err(Error::input(
                &self.path,
                format!(
                    "frame {index}: annotation block size {ann} is below the minimum of 8 bytes"
                ),
            ));
        }
        let size_at = off
            .checked_add(ann - 4)
            .filter(|&s| s.saturating_add(4) <= self.file.len())
            .ok_or_else(|| {
                Error::input(
                    &self.path,
                    format!(
                        "frame {index}: annotation block of {ann} bytes at offset {off} runs past the end of the file ({} bytes)",
                        self.file.len()
                    ),
                )
            })?;
        let image_size = self
            .file
            .u32_at(size_at)
            .map_err(|e| frame_error(&self.path, e))? as u64;
        Ok((off, ann, off + ann, image_size))
    }

    /// The annotation bytes of frame `index` (the block without its leading size word and
    /// trailing image-size word).
    pub fn annotation(&mut self, index: usize) -> Result<Vec<u8>> {
        let (off, ann, _, _) = self.locate(index)?;
        Ok(self.file.read(off + 4, ann - 8)?.to_vec())
    }
}

impl super::FrameSource for CineSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> Result<Frame> {
        let (_, _, pix, image_size) = self.locate(index)?;
        let (w, h) = (self.header.width, self.header.height);
        let bits = self.header.storage_bits;
        let need = self.header.frame_bytes().unwrap_or(usize::MAX) as u64;
        if image_size < need {
            return Err(Error::input(
                &self.path,
                format!(
                    "frame {index}: image size {image_size} bytes is less than the {need} a {w}×{h} {bits}-bit frame needs"
                ),
            ));
        }
        let len = self.file.len();
        let path = self.path.clone();
        let raw = self.file.read(pix, need).map_err(|e| {
            if pix.saturating_add(need) > len {
                Error::input(
                    &path,
                    format!(
                        "frame {index}: pixels {pix}..{} run past the end of the file ({len} bytes)",
                        pix.saturating_add(need),
                    ),
                )
            } else {
                Error::input(&path, format!("frame {index}: {}", reason_of(&e)))
            }
        })?;
        let mut data = vec![0f32; w * h];
        if bits == 10 || bits == 12 {
            // Packed frames are stored top-down (`bottom_up` is never set for them).
            decode_samples(raw, bits, &mut data);
        } else {
            let row = w * (bits as usize / 8);
            for (y, src) in raw.chunks_exact(row).enumerate().take(h) {
                let dst_y = if self.header.bottom_up { h - 1 - y } else { y };
                decode_samples(src, bits, &mut data[dst_y * w..(dst_y + 1) * w]);
            }
        }
        Ok(Frame::grey(w, h, data))
    }
}
