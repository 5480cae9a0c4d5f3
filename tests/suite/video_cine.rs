//! Phantom .cine: files written here in the documented layout read back exactly (annotations,
//! bottom-up rows of unpacked frames, top-down packed frames, 8/16-bit and packed 10/12-bit), and
//! bad files are refused.

use std::path::Path;

use crate::video_common::*;
use phasemag::video::cine::{CineSource, BI_PACKED, BI_PACKED_12L};
use phasemag::video::{open, FrameSource, Limits};

/// How to lay out a test cine.
struct CineSpec<'a> {
    width: usize,
    height: usize,
    /// Top row first, `width · height` samples per frame.
    frames: &'a [Vec<u16>],
    /// 8, 16, 12 (packed, `BI_PACKED_12L`) or 10 (packed codes, `BI_PACKED`).
    bits: u32,
    real_bpp: u32,
    /// `biHeight > 0`: unpacked (8/16-bit) rows are then stored bottom-up; packed (10/12-bit)
    /// rows are stored top-down whatever the sign (the reader's "Row order").
    bottom_up: bool,
    annotations: &'a [Vec<u8>],
    fps: u32,
}

/// SETUP length written (ffmpeg's demuxer insists on at least 0x163C bytes).
const SETUP_LEN: usize = 0x163C;

/// Test-only writer: CINEFILEHEADER @0, BITMAPINFOHEADER @44, SETUP @84 (SETUP_LEN bytes), offset
/// table, then each frame as [u32 annotation size][annotation][u32 image size][pixels].
fn write_cine(path: &Path, s: &CineSpec) -> Vec<u64> {
    let n = s.frames.len();
    let (off_bih, off_setup) = (44usize, 84usize);
    let setup_len = SETUP_LEN;
    let off_table = off_setup + setup_len;
    let mut out = vec![0u8; off_table + 8 * n];
    let put16 = |b: &mut Vec<u8>, o: usize, v: u16| b[o..o + 2].copy_from_slice(&v.to_le_bytes());
    let put32 = |b: &mut Vec<u8>, o: usize, v: u32| b[o..o + 4].copy_from_slice(&v.to_le_bytes());
    out[0..2].copy_from_slice(b"CI");
    put16(&mut out, 2, 44);
    put16(&mut out, 4, 0);
    put16(&mut out, 6, 1);
    put32(&mut out, 20, n as u32);
    put32(&mut out, 24, off_bih as u32);
    put32(&mut out, 28, off_setup as u32);
    put32(&mut out, 32, off_table as u32);
    put32(&mut out, off_bih, 40);
    put32(&mut out, off_bih + 4, s.width as u32);
    let h = s.height as i32;
    put32(
        &mut out,
        off_bih + 8,
        if s.bottom_up { h } else { -h } as u32,
    );
    put16(&mut out, off_bih + 12, 1);
    put16(&mut out, off_bih + 14, if s.bits == 8 { 8 } else { 16 });
    put32(
        &mut out,
        off_bih + 16,
        match s.bits {
            12 => BI_PACKED_12L,
            10 => BI_PACKED,
            _ => 0,
        },
    );
    let frame_bytes = match s.bits {
        8 => s.width * s.height,
        12 => s.width * s.height * 3 / 2,
        10 => (s.width * s.height * 10).div_ceil(8),
        _ => s.width * s.height * 2,
    };
    put32(&mut out, off_bih + 20, frame_bytes as u32);
    put16(&mut out, off_setup, (s.fps & 0xFFFF) as u16);
    out[off_setup + 140..off_setup + 142].copy_from_slice(b"ST");
    put16(&mut out, off_setup + 142, setup_len as u16);
    put32(&mut out, off_setup + 768, s.fps);
    put32(&mut out, off_setup + 792, 2640);
    put32(&mut out, off_setup + 896, s.real_bpp);
    let mut offsets = Vec::new();
    for (k, f) in s.frames.iter().enumerate() {
        let off = out.len() as u64;
        offsets.push(off);
        out[off_table + 8 * k..off_table + 8 * k + 8].copy_from_slice(&off.to_le_bytes());
        let ann = &s.annotations[k];
        out.extend(((ann.len() + 8) as u32).to_le_bytes());
        out.extend(ann);
        out.extend((frame_bytes as u32).to_le_bytes());
        let rows: Vec<&[u16]> = if s.bottom_up && matches!(s.bits, 8 | 16) {
            f.chunks(s.width).rev().collect()
        } else {
            f.chunks(s.width).collect()
        };
        let stored: Vec<u16> = rows.concat();
        match s.bits {
            8 => out.extend(stored.iter().map(|&v| v as u8)),
            12 => out.extend(pack12(&stored)),
            10 => out.extend(pack10(&stored)),
            _ => out.extend(stored.iter().flat_map(|v| v.to_le_bytes())),
        }
    }
    std::fs::write(path, out).unwrap();
    offsets
}

/// Phantom's 10-bit packing, written from its description: a big-endian bit stream of 10-bit
/// codes (the first code in the top bits of the first byte), the last byte zero-padded.
fn pack10(codes: &[u16]) -> Vec<u8> {
    let mut bits: Vec<bool> = Vec::new();
    for &c in codes {
        assert!(c < 1024);
        bits.extend((0..10).rev().map(|b| (c >> b) & 1 == 1));
    }
    bits.chunks(8)
        .map(|byte| {
            byte.iter()
                .enumerate()
                .fold(0u8, |acc, (i, &b)| acc | ((b as u8) << (7 - i)))
        })
        .collect()
}

fn random_frames(rng: &mut Rng, n: usize, len: usize, max: u64) -> Vec<Vec<u16>> {
    (0..n)
        .map(|_| (0..len).map(|_| rng.below(max + 1) as u16).collect())
        .collect()
}

fn check_round_trip(bits: u32, real_bpp: u32, bottom_up: bool) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.cine");
    let (w, h, n) = (6usize, 4usize, 3usize);
    let mut rng = Rng(bits as u64 * 31 + bottom_up as u64);
    let max = match bits {
        8 => 255,
        12 => 4095,
        _ => (1u64 << real_bpp) - 1,
    };
    let frames = random_frames(&mut rng, n, w * h, max);
    let annotations: Vec<Vec<u8>> = (0..n).map(|k| rng.bytes(4 * k + 5)).collect();
    write_cine(
        &path,
        &CineSpec {
            width: w,
            height: h,
            frames: &frames,
            bits,
            real_bpp,
            bottom_up,
            annotations: &annotations,
            fps: 7000,
        },
    );
    let mut src = CineSource::open(&path, &Limits::default()).unwrap();
    let info = src.info().clone();
    assert_eq!(info.format, "phantom-cine");
    assert_eq!((info.width, info.height, info.frames), (w, h, n));
    assert_eq!((info.storage_bits, info.effective_bits), (bits, real_bpp));
    assert_eq!(info.fps, Some(7000.0));
    assert_eq!(info.camera.as_deref(), Some("Phantom v2640"));
    assert_eq!(
        src.header().bottom_up,
        bottom_up && matches!(bits, 8 | 16),
        "only unpacked rows are stored bottom-up"
    );
    let scale = match bits {
        8 => 255.0,
        12 => 4095.0,
        _ => 65535.0,
    };
    for k in [2usize, 0, 1] {
        let f = src.read_frame(k).unwrap();
        let want: Vec<f32> = frames[k].iter().map(|&v| v as f32 / scale).collect();
        assert_eq!(
            f.data, want,
            "frame {k} ({bits}-bit, bottom_up {bottom_up})"
        );
        assert_eq!(src.annotation(k).unwrap(), annotations[k]);
    }
    // Top row first: (0, 0) is the first sample of the top row we wrote.
    assert_eq!(
        src.read_frame(0).unwrap().at(0, 0),
        frames[0][0] as f32 / scale
    );
    assert!(src.read_frame(n).is_err());
}

#[test]
fn cine_8_bit_bottom_up_with_annotations() {
    check_round_trip(8, 8, true);
}

#[test]
fn cine_8_bit_top_down() {
    check_round_trip(8, 8, false);
}

#[test]
fn cine_16_bit_with_12_real_bits_bottom_up() {
    check_round_trip(16, 12, true);
}

#[test]
fn cine_16_bit_top_down() {
    check_round_trip(16, 16, false);
}

#[test]
fn cine_packed_12_bit_bottom_up() {
    check_round_trip(12, 12, true);
}

#[test]
fn cine_packed_12_bit_top_down() {
    check_round_trip(12, 12, false);
}

/// The row order of each layout from bytes laid out by hand (not by `write_cine`): a 2×2 frame
/// whose stored rows are [a, b] then [c, d]. Unpacked frames with `biHeight` +2 are bottom-up
/// (the top row is the second stored), with −2 top-down; packed 10- and 12-bit frames are
/// top-down for either sign, as pims, pycine and cine-handler read them.
#[test]
fn cine_row_order_of_each_layout_from_hand_laid_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("o.cine");
    // (bits, stored samples a b c d, their bytes).
    let layouts: [(u32, [u16; 4], Vec<u8>); 4] = [
        (8, [10, 20, 30, 40], vec![10, 20, 30, 40]),
        (
            16,
            [1000, 2000, 3000, 4000],
            [1000u16, 2000, 3000, 4000]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect(),
        ),
        // 0x123 0x456 | 0x789 0xABC: two pixels in three bytes, big-endian bit stream.
        (
            12,
            [0x123, 0x456, 0x789, 0xABC],
            vec![0x12, 0x34, 0x56, 0x78, 0x9A, 0xBC],
        ),
        // Codes 1, 2, 3, 4 in five bytes: 0000000001 0000000010 0000000011 0000000100.
        (10, [1, 2, 3, 4], vec![0x00, 0x40, 0x20, 0x0C, 0x04]),
    ];
    for (bits, stored, bytes) in &layouts {
        for bottom_up in [true, false] {
            // Lay the frame out with a zero frame, then put the hand-made bytes in its place.
            let zeros = vec![vec![0u16; 4]];
            let offs = write_cine(
                &path,
                &CineSpec {
                    width: 2,
                    height: 2,
                    frames: &zeros,
                    bits: *bits,
                    real_bpp: if *bits == 10 { 10 } else { *bits },
                    bottom_up,
                    annotations: &[vec![]],
                    fps: 100,
                },
            );
            let mut file = std::fs::read(&path).unwrap();
            let pix = offs[0] as usize + 8;
            file[pix..pix + bytes.len()].copy_from_slice(bytes);
            std::fs::write(&path, &file).unwrap();
            let f = open(&path, &Limits::default())
                .unwrap()
                .read_frame(0)
                .unwrap();
            let value = |v: u16| match bits {
                8 => v as f32 / 255.0,
                16 => v as f32 / 65535.0,
                12 => v as f32 / 4095.0,
                _ => phasemag::video::phantom_lut::LIN_LUT_10_TO_12[v as usize] as f32 / 4095.0,
            };
            let [a, b, c, d] = stored.map(value);
            let flipped = bottom_up && matches!(bits, 8 | 16);
            let want = if flipped {
                vec![c, d, a, b]
            } else {
                vec![a, b, c, d]
            };
            assert_eq!(f.data, want, "{bits}-bit, biHeight positive: {bottom_up}");
        }
    }
}

fn small_valid(dir: &Path) -> (std::path::PathBuf, Vec<u64>) {
    let path = dir.join("v.cine");
    let frames = vec![vec![1u16; 8], vec![2u16; 8]];
    let ann = vec![vec![9u8; 3], vec![]];
    let offs = write_cine(
        &path,
        &CineSpec {
            width: 4,
            height: 2,
            frames: &frames,
            bits: 8,
            real_bpp: 8,
            bottom_up: true,
            annotations: &ann,
            fps: 100,
        },
    );
    (path, offs)
}

#[test]
fn cine_offset_past_end_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = small_valid(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    let table = 84 + SETUP_LEN + 8; // second entry
    let past = bytes.len() as u64 + 100;
    bytes[table..table + 8].copy_from_slice(&past.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = open(&path, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["frame 1 offset", "past the end", "v.cine"]);

    // An offset table past the end.
    let (path, _) = small_valid(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    let past = bytes.len() as u32;
    bytes[32..36].copy_from_slice(&past.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = open(&path, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["offset table", "past the end"]);

    // An annotation size running past the end is caught when the frame is read.
    let (path, offs) = small_valid(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    let o = offs[1] as usize;
    bytes[o..o + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let mut src = open(&path, &Limits::default()).unwrap();
    assert!(src.read_frame(0).is_ok());
    let err = src.read_frame(1).unwrap_err();
    one_line_containing(&err, &["annotation block", "past the end"]);

    // A truncated file.
    let (path, _) = small_valid(dir.path());
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
    let err = open(&path, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["past the end"]);
}

#[test]
fn cine_unsupported_bit_depth_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = small_valid(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[44 + 14..44 + 16].copy_from_slice(&12u16.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = open(&path, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["unsupported bit depth 12"]);
}

/// Raw colour (Bayer) cines are refused naming the pattern from SETUP's `CFA`.
#[test]
fn cine_raw_bayer_is_refused_naming_the_pattern() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = small_valid(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[4..6].copy_from_slice(&2u16.to_le_bytes()); // uninterpolated CFA frames
    bytes[84 + 808..84 + 812].copy_from_slice(&4u32.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = open(&path, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["Bayer RGGB", "mono"]);
}

/// Issue 17.4: packed 10-bit frames read through Phantom's published 10 → 12-bit table. The
/// expected values are entries of that table typed here from the Cine File Format document
/// (not read from the reader's table), and the bytes are packed by `pack10` above.
#[test]
fn cine_packed_10_bit_reads_through_the_published_table() {
    let table: [(u16, u16); 12] = [
        (0, 2),
        (1, 5),
        (14, 17),
        (64, 64),
        (128, 125),
        (256, 290),
        (512, 998),
        (768, 2267),
        (1000, 3947),
        (1014, 4064),
        (1015, 4095),
        (1023, 4095),
    ];
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p10.cine");
    // 6 × 2 = 12 pixels: three whole 5-byte groups; odd sizes below.
    let codes: Vec<u16> = table.iter().map(|&(c, _)| c).collect();
    let frames = vec![codes.clone(), codes.iter().rev().copied().collect()];
    for bottom_up in [false, true] {
        write_cine(
            &path,
            &CineSpec {
                width: 6,
                height: 2,
                frames: &frames,
                bits: 10,
                real_bpp: 10,
                bottom_up,
                annotations: &[vec![], vec![1, 2, 3]],
                fps: 1000,
            },
        );
        let mut src = CineSource::open(&path, &Limits::default()).unwrap();
        let info = src.info().clone();
        assert_eq!((info.storage_bits, info.effective_bits), (10, 12));
        assert!(
            info.to_string().contains("10 stored (packed, log-encoded"),
            "{info}"
        );
        let f = src.read_frame(0).unwrap();
        let want: Vec<f32> = table.iter().map(|&(_, v)| v as f32 / 4095.0).collect();
        assert_eq!(f.data, want, "bottom_up {bottom_up}");
        let f = src.read_frame(1).unwrap();
        let rev: Vec<f32> = want.iter().rev().copied().collect();
        assert_eq!(f.data, rev);
    }
    // A pixel count that is not a multiple of four: the last byte is padded.
    let odd: Vec<u16> = (0..15).map(|i| (i * 67) as u16).collect();
    write_cine(
        &path,
        &CineSpec {
            width: 5,
            height: 3,
            frames: std::slice::from_ref(&odd),
            bits: 10,
            real_bpp: 10,
            bottom_up: false,
            annotations: &[vec![]],
            fps: 1000,
        },
    );
    let f = CineSource::open(&path, &Limits::default())
        .unwrap()
        .read_frame(0)
        .unwrap();
    // Codes 0, 67, 134, … 938: check the endpoints against the table typed above.
    assert_eq!(f.data[0], 2.0 / 4095.0);
    assert_eq!(f.data.len(), 15);
    assert!(
        f.data.windows(2).all(|w| w[1] > w[0]),
        "the table is increasing"
    );
}

/// Older writers used `BI_PACKED` (256) for packed 12-bit: with a 12-bit-sized image and
/// `RealBPP` 12 it still reads as 12-bit.
#[test]
fn cine_legacy_bi_packed_12_bit_still_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("l.cine");
    let frames = vec![(0..8u16).map(|v| v * 500).collect::<Vec<_>>()];
    write_cine(
        &path,
        &CineSpec {
            width: 4,
            height: 2,
            frames: &frames,
            bits: 12,
            real_bpp: 12,
            bottom_up: false,
            annotations: &[vec![]],
            fps: 10,
        },
    );
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[44 + 16..44 + 20].copy_from_slice(&BI_PACKED.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let mut src = CineSource::open(&path, &Limits::default()).unwrap();
    assert_eq!(src.info().storage_bits, 12);
    let want: Vec<f32> = frames[0].iter().map(|&v| v as f32 / 4095.0).collect();
    assert_eq!(src.read_frame(0).unwrap().data, want);
}

#[test]
fn cine_not_a_cine_and_huge_frames_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.cine");
    std::fs::write(
        &p,
        b"RIFF this is not a cine file at all, just some bytes....",
    )
    .unwrap();
    let err = open(&p, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["not a Phantom .cine"]);

    let (path, _) = small_valid(dir.path());
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[48..52].copy_from_slice(&100_000u32.to_le_bytes());
    bytes[52..56].copy_from_slice(&100_000u32.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = open(&path, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["exceeds the limit"]);
}

/// Independent check of the layout: ffmpeg's own cine demuxer reads the file we wrote the same
/// way (frame rate from SETUP, annotation skipping, bottom-up rows).
#[test]
fn cine_written_here_matches_ffmpeg_demuxer() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ff.cine");
    let (w, h, n) = (8usize, 6usize, 3usize);
    let mut rng = Rng(99);
    let frames = random_frames(&mut rng, n, w * h, 255);
    let annotations: Vec<Vec<u8>> = (0..n).map(|k| rng.bytes(8 * k + 4)).collect();
    write_cine(
        &path,
        &CineSpec {
            width: w,
            height: h,
            frames: &frames,
            bits: 8,
            real_bpp: 8,
            bottom_up: true,
            annotations: &annotations,
            fps: 250,
        },
    );
    let out = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&path)
        .args(["-f", "rawvideo", "-pix_fmt", "gray", "-"])
        .output()
        .expect("ffmpeg must be installed for this test (apt-get install -y ffmpeg)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(out.stdout.len(), n * w * h);
    let mut src = open(&path, &Limits::default()).unwrap();
    for k in 0..n {
        let f = src.read_frame(k).unwrap();
        let ff: Vec<f32> = out.stdout[k * w * h..(k + 1) * w * h]
            .iter()
            .map(|&b| b as f32 / 255.0)
            .collect();
        assert_eq!(f.data, ff, "frame {k}");
    }
    let probe = std::process::Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-show_entries",
            "stream=time_base",
            "-of",
            "csv=p=0",
        ])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&probe.stdout).trim(), "1/250");
}
