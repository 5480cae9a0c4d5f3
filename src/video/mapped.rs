//! Positional reads of recording files (`.mraw`, `.cine`).
//!
//! Frames are read with `pread` into one reused buffer, not through a memory map: a file that
//! another process truncates while we read it is then an error naming the file and the frame
//! (a memory map would fault with SIGBUS and kill the process), and reading a long recording
//! end to end does not grow resident memory (the kernel's page cache is not ours).

use std::fs::File;
use std::path::{Path, PathBuf};

use super::phantom_lut::LIN_LUT_10_TO_12;
use crate::error::{Error, Result};

/// A recording file opened for positional reads.
pub(crate) struct RecordingFile {
    path: PathBuf,
    file: File,
    len: u64,
    buf: Vec<u8>,
}

impl RecordingFile {
    /// Open `path` and note its length.
    pub(crate) fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        Ok(RecordingFile {
            path: path.to_path_buf(),
            file,
            len,
            buf: Vec::new(),
        })
    }

    /// File length in bytes when opened.
    pub(crate) fn len(&self) -> u64 {
        self.len
    }

    /// Bytes `offset .. offset + len` (into the reused buffer). A file that is shorter now than
    /// when it was opened is an error that says so.
    pub(crate) fn read(&mut self, offset: u64, len: u64) -> Result<&[u8]> {
        let n = usize::try_from(len)
            .map_err(|_| Error::input(&self.path, format!("a read of {len} bytes is too large")))?;
        if offset.checked_add(len).is_none_or(|e| e > self.len) {
            return Err(Error::input(
                &self.path,
                format!(
                    "needs bytes {offset}..{} but the file has only {} bytes; it is truncated or its header is wrong",
                    offset.saturating_add(len),
                    self.len
                ),
            ));
        }
        self.buf.resize(n, 0);
        read_exact_at(&self.file, &mut self.buf, offset).map_err(|e| {
            let now = std::fs::metadata(&self.path).map(|m| m.len()).ok();
            match now {
                Some(now) if now < offset.saturating_add(len) => Error::input(
                    &self.path,
                    format!(
                        "needs bytes {offset}..{} but the file now has only {now} bytes (it had {} when opened); it was truncated while being read",
                        offset.saturating_add(len),
                        self.len
                    ),
                ),
                _ => Error::io(&self.path, e),
            }
        })?;
        Ok(&self.buf)
    }

    /// A little-endian `u32` at `offset`.
    pub(crate) fn u32_at(&mut self, offset: u64) -> Result<u32> {
        let b = self.read(offset, 4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// The first `len` bytes (fewer if the file is shorter), as an owned buffer.
    pub(crate) fn head(&mut self, len: u64) -> Result<Vec<u8>> {
        let len = len.min(self.len);
        Ok(self.read(0, len)?.to_vec())
    }
}

/// The reason of an input error without its path (to prefix a frame number), else the message.
pub(crate) fn reason_of(e: &Error) -> String {
    match e {
        Error::Input { reason, .. } => reason.clone(),
        other => other.to_string(),
    }
}

#[cfg(unix)]
fn read_exact_at(f: &File, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(f, buf, offset)
}

#[cfg(windows)]
fn read_exact_at(f: &File, mut buf: &mut [u8], mut offset: u64) -> std::io::Result<()> {
    use std::os::windows::fs::FileExt;
    while !buf.is_empty() {
        match f.seek_read(buf, offset) {
            Ok(0) => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            Ok(n) => {
                buf = &mut buf[n..];
                offset += n as u64;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Little-endian readers over a byte slice that never panic.
pub(crate) fn u16_at(data: &[u8], off: usize) -> Option<u16> {
    let b = data.get(off..off.checked_add(2)?)?;
    Some(u16::from_le_bytes([b[0], b[1]]))
}

/// Little-endian `u32` at `off`, if in bounds.
pub(crate) fn u32_at(data: &[u8], off: usize) -> Option<u32> {
    let b = data.get(off..off.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Little-endian `i32` at `off`, if in bounds.
pub(crate) fn i32_at(data: &[u8], off: usize) -> Option<i32> {
    u32_at(data, off).map(|v| v as i32)
}

/// Little-endian `u64` at `off`, if in bounds.
pub(crate) fn u64_at(data: &[u8], off: usize) -> Option<u64> {
    let b = data.get(off..off.checked_add(8)?)?;
    let mut a = [0u8; 8];
    a.copy_from_slice(b);
    Some(u64::from_le_bytes(a))
}

/// Decode raw samples into normalised `f32`s: `bits` is 8, 10 (Phantom packed: 5 bytes hold four
/// codes, big-endian bit order, each through [`LIN_LUT_10_TO_12`] and `/ 4095`), 12 (packed: 3
/// bytes hold two samples, `p0 = b0 << 4 | b1 >> 4`, `p1 = (b1 & 0xF) << 8 | b2`) or 16
/// (little-endian). `out` must hold exactly the number of samples in `raw`.
pub(crate) fn decode_samples(raw: &[u8], bits: u32, out: &mut [f32]) {
    match bits {
        8 => {
            for (o, &b) in out.iter_mut().zip(raw) {
                *o = b as f32 / 255.0;
            }
        }
        10 => {
            let lut = |c: u16| LIN_LUT_10_TO_12[c as usize] as f32 / 4095.0;
            for (o, b) in out.chunks_mut(4).zip(raw.chunks(5)) {
                let byte = |i: usize| b.get(i).copied().unwrap_or(0) as u16;
                let codes = [
                    (byte(0) << 2) | (byte(1) >> 6),
                    ((byte(1) & 0x3F) << 4) | (byte(2) >> 4),
                    ((byte(2) & 0x0F) << 6) | (byte(3) >> 2),
                    ((byte(3) & 0x03) << 8) | byte(4),
                ];
                for (o, &c) in o.iter_mut().zip(&codes) {
                    *o = lut(c);
                }
            }
        }
        12 => {
            for (o, b) in out.chunks_mut(2).zip(raw.chunks_exact(3)) {
                let p0 = ((b[0] as u16) << 4) | ((b[1] as u16) >> 4);
                let p1 = (((b[1] & 0x0F) as u16) << 8) | b[2] as u16;
                o[0] = p0 as f32 / 4095.0;
                if let Some(o1) = o.get_mut(1) {
                    *o1 = p1 as f32 / 4095.0;
                }
            }
        }
        _ => {
            for (o, b) in out.iter_mut().zip(raw.chunks_exact(2)) {
                *o = u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0;
            }
        }
    }
}

/// Bytes needed for `samples` samples at `bits` per sample (12-bit packs two samples in three
/// bytes and needs an even count; 10-bit packs four in five, the last byte padded), or `None`
/// on overflow / odd 12-bit count.
pub(crate) fn frame_bytes(samples: usize, bits: u32) -> Option<usize> {
    match bits {
        8 => Some(samples),
        10 => samples.checked_mul(10).map(|b| b.div_ceil(8)),
        12 if samples.is_multiple_of(2) => (samples / 2).checked_mul(3),
        16 => samples.checked_mul(2),
        _ => None,
    }
}
