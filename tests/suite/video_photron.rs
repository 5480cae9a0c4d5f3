//! Photron .cih/.cihx + .mraw reading: real files, 12-bit packed round trip, bad input.

use crate::video_common::*;
use phasemag::video::photron::{parse_cih, parse_cihx, PhotronSource};
use phasemag::video::{open, probe, FrameSource, Limits};

#[test]
fn data_showcase_cih_reads_exactly() {
    let cih = data_file("data_showcase.cih");
    let raw = std::fs::read(data_file("data_showcase.mraw")).unwrap();
    let mut src = open(&cih, &Limits::default()).unwrap();
    let info = src.info().clone();
    assert_eq!(info.format, "photron-mraw");
    assert_eq!((info.width, info.height, info.frames), (640, 40, 75));
    assert_eq!(info.record_fps, Some(15000.0));
    assert_eq!(info.save_step, 100);
    assert_eq!(info.fps, Some(150.0));
    assert_eq!(info.storage_bits, 8);
    assert_eq!(
        info.effective_bits, 8,
        "12 effective bits cannot exceed 8-bit storage"
    );
    assert_eq!(info.effective_side.as_deref(), Some("higher"));
    assert_eq!(info.channels, 1);
    assert!(info.camera.as_deref().unwrap().contains("FASTCAM SA-Z"));
    assert_eq!(raw.len(), 640 * 40 * 75);
    let fb = 640 * 40;
    for k in [0usize, 1, 37, 74, 2] {
        let f = src.read_frame(k).unwrap();
        assert_eq!((f.width, f.height, f.channels), (640, 40, 1));
        for (i, (&v, &b)) in f.data.iter().zip(&raw[k * fb..(k + 1) * fb]).enumerate() {
            assert_eq!(v, b as f32 / 255.0, "frame {k} sample {i}");
        }
    }
    // Row-major: pixel (x, y) of frame k is byte k·w·h + y·w + x.
    let f = src.read_frame(10).unwrap();
    assert_eq!(f.at(5, 7), raw[10 * fb + 7 * 640 + 5] as f32 / 255.0);
    assert!(src.read_frame(75).is_err());

    // Opening through the .mraw finds the header.
    let via_mraw = probe(&data_file("data_showcase.mraw"), &Limits::default()).unwrap();
    assert_eq!(via_mraw, info);
}

#[test]
fn beam_cihx_reads_exactly() {
    let cihx = data_file("beam.cihx");
    let raw = std::fs::read(data_file("beam.mraw")).unwrap();
    let mut src = PhotronSource::open(&cihx, &Limits::default()).unwrap();
    let info = src.info().clone();
    assert_eq!((info.width, info.height, info.frames), (1024, 80, 4));
    assert_eq!(info.storage_bits, 16);
    assert_eq!(info.effective_bits, 12);
    assert_eq!(info.effective_side.as_deref(), Some("lower"));
    assert_eq!(info.record_fps, Some(50000.0));
    assert_eq!(info.fps, Some(50000.0));
    assert_eq!(info.save_step, 1);
    assert!(info.camera.as_deref().unwrap().contains("FASTCAM SA-Z"));
    let fb = 1024 * 80 * 2;
    assert_eq!(raw.len(), 4 * fb);
    let mut max = 0u16;
    for k in 0..4 {
        let f = src.read_frame(k).unwrap();
        for (i, (&v, b)) in f
            .data
            .iter()
            .zip(raw[k * fb..(k + 1) * fb].chunks_exact(2))
            .enumerate()
        {
            let u = u16::from_le_bytes([b[0], b[1]]);
            max = max.max(u);
            // 16-bit storage stays v / 65535 even with 12 effective bits.
            assert_eq!(v, u as f32 / 65535.0, "frame {k} sample {i}");
        }
    }
    assert!(
        max < 4096 && max > 255,
        "12 effective bits, lower side: max {max}"
    );
}

#[test]
fn packed_12_bit_mraw_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h, n) = (6usize, 5usize, 4usize);
    let mut rng = Rng(7);
    let frames: Vec<Vec<u16>> = (0..n)
        .map(|_| (0..w * h).map(|_| rng.below(4096) as u16).collect())
        .collect();
    let mut mraw = Vec::new();
    for f in &frames {
        mraw.extend(pack12(f));
    }
    assert_eq!(mraw.len(), n * w * h * 3 / 2);
    std::fs::write(
        dir.path().join("rec.cih"),
        cih_text(w, h, n, 12, 20000.0, 4),
    )
    .unwrap();
    std::fs::write(dir.path().join("rec.mraw"), &mraw).unwrap();
    let mut src = open(&dir.path().join("rec.cih"), &Limits::default()).unwrap();
    let info = src.info().clone();
    assert_eq!((info.storage_bits, info.effective_bits), (12, 12));
    assert_eq!((info.record_fps, info.fps), (Some(20000.0), Some(5000.0)));
    for k in (0..n).rev() {
        let f = src.read_frame(k).unwrap();
        let want: Vec<f32> = frames[k].iter().map(|&v| v as f32 / 4095.0).collect();
        assert_eq!(f.data, want, "frame {k}");
    }
}

#[test]
fn sixteen_bit_cih_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h, n) = (3usize, 2usize, 2usize);
    let vals: Vec<u16> = (0..w * h * n)
        .map(|i| (i as u16).wrapping_mul(9973))
        .collect();
    let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(dir.path().join("a.cih"), cih_text(w, h, n, 16, 1000.0, 1)).unwrap();
    std::fs::write(dir.path().join("a.mraw"), bytes).unwrap();
    let mut src = open(&dir.path().join("a.mraw"), &Limits::default()).unwrap();
    let f = src.read_frame(1).unwrap();
    let want: Vec<f32> = vals[w * h..].iter().map(|&v| v as f32 / 65535.0).collect();
    assert_eq!(f.data, want);
}

#[test]
fn truncated_mraw_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("t.cih"), cih_text(8, 4, 10, 8, 1000.0, 1)).unwrap();
    std::fs::write(dir.path().join("t.mraw"), vec![0u8; 8 * 4 * 10 - 5]).unwrap();
    let err = open(&dir.path().join("t.cih"), &Limits::default())
        .err()
        .unwrap();
    one_line_containing(
        &err,
        &[
            "truncated",
            "320 bytes expected",
            "315 bytes actual",
            "t.mraw",
        ],
    );
    // Too long is refused as well (the header does not describe this file).
    std::fs::write(dir.path().join("t.mraw"), vec![0u8; 8 * 4 * 10 + 1]).unwrap();
    let err = open(&dir.path().join("t.cih"), &Limits::default())
        .err()
        .unwrap();
    one_line_containing(
        &err,
        &[
            "larger than its header",
            "320 bytes expected",
            "321 bytes actual",
        ],
    );
}

#[test]
fn cih_without_width_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = cih_text(8, 4, 2, 8, 1000.0, 1).replace("Image Width : 8\r\n", "");
    std::fs::write(dir.path().join("w.cih"), &text).unwrap();
    std::fs::write(dir.path().join("w.mraw"), vec![0u8; 64]).unwrap();
    let err = open(&dir.path().join("w.cih"), &Limits::default())
        .err()
        .unwrap();
    one_line_containing(&err, &["no image width", "w.cih"]);
    let err = parse_cih(std::path::Path::new("w.cih"), text.as_bytes()).unwrap_err();
    one_line_containing(&err, &["width"]);
}

#[test]
fn cihx_with_garbage_xml_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = b"!!! This file can not be edited. !!!\0\0\0\0CIHX\x01\0\0\0".to_vec();
    bytes.extend_from_slice(
        b"<?xml version='1.0'?>\n<cih><imageDataInfo><resolution><width>8</height></resolution>&&<<>></cih>",
    );
    std::fs::write(dir.path().join("g.cihx"), &bytes).unwrap();
    std::fs::write(dir.path().join("g.mraw"), vec![0u8; 64]).unwrap();
    let err = open(&dir.path().join("g.cihx"), &Limits::default())
        .err()
        .unwrap();
    one_line_containing(&err, &["invalid XML", "g.cihx"]);
    // Plain garbage with no <cih> element.
    let err = parse_cihx(std::path::Path::new("x.cihx"), b"\x00\x01garbage").unwrap_err();
    one_line_containing(&err, &["no <cih> element"]);
}

#[test]
fn real_cihx_parses_to_the_documented_fields() {
    let bytes = std::fs::read(data_file("beam.cihx")).unwrap();
    let h = parse_cihx(std::path::Path::new("beam.cihx"), &bytes).unwrap();
    assert_eq!(
        (h.width, h.height, h.frames, h.color_bit),
        (1024, 80, 4, 16)
    );
    assert_eq!(h.effective_bits, Some(12));
    assert_eq!(h.record_fps, Some(50000.0));
    assert!(!h.colour);
}

#[test]
fn unsupported_bit_depth_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("b.cih"), cih_text(8, 4, 2, 10, 1000.0, 1)).unwrap();
    std::fs::write(dir.path().join("b.mraw"), vec![0u8; 80]).unwrap();
    let err = open(&dir.path().join("b.cih"), &Limits::default())
        .err()
        .unwrap();
    one_line_containing(&err, &["unsupported bit depth 10", "8, 12 or 16"]);
}

#[test]
fn oversized_header_frame_is_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("h.cih"),
        cih_text(100_000, 100_000, 1, 8, 1000.0, 1),
    )
    .unwrap();
    std::fs::write(dir.path().join("h.mraw"), vec![0u8; 10]).unwrap();
    let err = open(&dir.path().join("h.cih"), &Limits::default())
        .err()
        .unwrap();
    one_line_containing(&err, &["exceeds the limit", "max-frame-pixels"]);
    // Frame count × frame size overflowing u64 is reported, not wrapped.
    let text = cih_text(60_000, 1000, 1, 16, 1.0, 1)
        .replace("Total Frame : 1", "Total Frame : 18446744073709551615");
    std::fs::write(dir.path().join("h.cih"), text).unwrap();
    let err = open(&dir.path().join("h.cih"), &Limits::default())
        .err()
        .unwrap();
    one_line_containing(&err, &["truncated"]);
}

#[test]
fn missing_mraw_says_where_it_looked() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("m.cih"), cih_text(8, 4, 2, 8, 1000.0, 1)).unwrap();
    let err = open(&dir.path().join("m.cih"), &Limits::default())
        .err()
        .unwrap();
    one_line_containing(&err, &["looked for", "m.mraw"]);
}

/// Issue 17.3: monochrome FASTCAM models (e.g. Nova S16 "-M") write
/// `<colorInfo><type>Raw</type>`; that is mono. Only a colour type or a named Bayer pattern is
/// colour, and colour is refused with the pattern in the message.
#[test]
fn cihx_colour_type_raw_is_mono_and_bayer_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let header = std::fs::read(data_file("beam.cihx")).unwrap();
    let mraw = data_file("beam.mraw");
    let original = {
        let mut s = PhotronSource::open(&data_file("beam.cihx"), &Limits::default()).unwrap();
        s.read_frame(2).unwrap()
    };
    let with = |name: &str, from: &[u8], to: &[u8]| {
        let p = dir.path().join(format!("{name}.cihx"));
        let at = header.windows(from.len()).position(|w| w == from).unwrap();
        let mut b = header[..at].to_vec();
        b.extend_from_slice(to);
        b.extend_from_slice(&header[at + from.len()..]);
        std::fs::write(&p, b).unwrap();
        std::fs::copy(&mraw, dir.path().join(format!("{name}.mraw"))).unwrap();
        p
    };
    let raw = with("raw", b"<type>Mono</type>", b"<type>Raw</type>");
    let h = parse_cihx(&raw, &std::fs::read(&raw).unwrap()).unwrap();
    assert!(!h.colour, "{h:?}");
    assert_eq!(h.colour_type.as_deref(), Some("Raw"));
    let mut src = open(&raw, &Limits::default()).unwrap();
    assert_eq!(src.info().channels, 1);
    assert_eq!(src.read_frame(2).unwrap().data, original.data);

    let bayer = with(
        "bayer",
        b"<type>Mono</type>",
        b"<type>Raw</type><bayerPattern>RGGB</bayerPattern>",
    );
    let err = open(&bayer, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["Bayer RGGB", "mono"]);
    let colour = with("colour", b"<type>Mono</type>", b"<type>Color</type>");
    let err = open(&colour, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["colour", "\"Color\""]);
}
