//! Random bytes fed to every header parser must give `Ok` or `Err`, never a panic.

use std::path::Path;

use phasemag::video::cine::parse_cine_header;
use phasemag::video::photron::{parse_cih, parse_cihx};
use phasemag::video::Limits;
use proptest::prelude::*;

/// A valid little cine header prefix (CINEFILEHEADER, BITMAPINFOHEADER, SETUP, offset table),
/// so mutations reach the deeper checks.
fn cine_prefix() -> Vec<u8> {
    let mut b = vec![0u8; 84 + 1024 + 16];
    b[0..2].copy_from_slice(b"CI");
    b[2..4].copy_from_slice(&44u16.to_le_bytes());
    b[6..8].copy_from_slice(&1u16.to_le_bytes());
    b[20..24].copy_from_slice(&2u32.to_le_bytes());
    b[24..28].copy_from_slice(&44u32.to_le_bytes());
    b[28..32].copy_from_slice(&84u32.to_le_bytes());
    b[32..36].copy_from_slice(&(84u32 + 1024).to_le_bytes());
    b[48..52].copy_from_slice(&4u32.to_le_bytes());
    b[52..56].copy_from_slice(&2u32.to_le_bytes());
    b[56..58].copy_from_slice(&1u16.to_le_bytes());
    b[58..60].copy_from_slice(&8u16.to_le_bytes());
    b[84 + 140..84 + 142].copy_from_slice(b"ST");
    b[84 + 142..84 + 144].copy_from_slice(&1024u16.to_le_bytes());
    b
}

fn cih_prefix() -> String {
    crate::video_common::cih_text(8, 4, 2, 12, 1000.0, 3)
}

const CIHX: &str = "<cih><imageDataInfo><resolution><width>8</width><height>4</height></resolution><colorInfo><type>Mono</type><bit>16</bit></colorInfo></imageDataInfo><frameInfo><totalFrame>3</totalFrame></frameInfo><recordInfo><recordRate>100</recordRate></recordInfo></cih>";

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn cih_parser_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let _ = parse_cih(Path::new("f.cih"), &bytes);
    }

    #[test]
    fn cih_parser_survives_mutated_headers(pos in 0usize..400, val in any::<u8>(), cut in 0usize..400) {
        let mut b = cih_prefix().into_bytes();
        let n = b.len();
        b[pos % n] = val;
        b.truncate(cut.max(1).min(n));
        let _ = parse_cih(Path::new("f.cih"), &b);
    }

    #[test]
    fn cihx_parser_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let _ = parse_cihx(Path::new("f.cihx"), &bytes);
        let mut wrapped = b"<cih>".to_vec();
        wrapped.extend(&bytes);
        wrapped.extend(b"</cih>");
        let _ = parse_cihx(Path::new("f.cihx"), &wrapped);
    }

    #[test]
    fn cihx_parser_survives_mutated_xml(pos in 0usize..400, val in any::<u8>(), cut in 0usize..400) {
        let mut b = CIHX.as_bytes().to_vec();
        let n = b.len();
        b[pos % n] = val;
        b.truncate(cut.max(1).min(n));
        let _ = parse_cihx(Path::new("f.cihx"), &b);
    }

    #[test]
    fn cine_parser_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let _ = parse_cine_header(Path::new("f.cine"), &bytes, &Limits::default());
        // The same bytes behind a valid magic.
        let mut b = bytes.clone();
        if b.len() >= 2 {
            b[0..2].copy_from_slice(b"CI");
            let _ = parse_cine_header(Path::new("f.cine"), &b, &Limits::default());
        }
    }

    #[test]
    fn cine_parser_survives_mutated_headers(
        edits in proptest::collection::vec((0usize..1200, any::<u8>()), 1..8),
        cut in 0usize..1200,
    ) {
        let mut b = cine_prefix();
        for (pos, val) in edits {
            let n = b.len();
            b[pos % n] = val;
        }
        b.truncate(cut.max(1).min(b.len()));
        let _ = parse_cine_header(Path::new("f.cine"), &b, &Limits::default());
    }
}

/// A complete little 4×2 8-bit cine with two frames.
fn cine_file() -> Vec<u8> {
    let mut b = cine_prefix();
    let table = 84 + 1024;
    for k in 0..2u64 {
        let off = b.len() as u64;
        b[table + 8 * k as usize..table + 8 * k as usize + 8].copy_from_slice(&off.to_le_bytes());
        b.extend(8u32.to_le_bytes());
        b.extend(8u32.to_le_bytes());
        b.extend([k as u8 + 1; 8]);
    }
    b
}

#[test]
fn unmutated_cine_file_reads() {
    use phasemag::video::FrameSource;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ok.cine");
    std::fs::write(&p, cine_file()).unwrap();
    let mut src = phasemag::video::open(&p, &Limits::default()).unwrap();
    assert_eq!(src.read_frame(1).unwrap().data, vec![2.0 / 255.0; 8]);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Whole-file reading (open + every frame) of mutated cine and MRAW files never panics.
    #[test]
    fn readers_survive_mutated_files(
        edits in proptest::collection::vec((0usize..1300, any::<u8>()), 1..6),
        cut in 0usize..1300,
    ) {
        use phasemag::video::FrameSource;
        let dir = tempfile::tempdir().unwrap();
        let mut b = cine_file();
        for (pos, val) in &edits {
            let n = b.len();
            b[pos % n] = *val;
        }
        b.truncate(cut.max(1).min(b.len()));
        let p = dir.path().join("m.cine");
        std::fs::write(&p, &b).unwrap();
        if let Ok(mut src) = phasemag::video::open(&p, &Limits::default()) {
            for k in 0..src.info().frames.min(4) {
                let _ = src.read_frame(k);
            }
        }
        let mut h = cih_prefix().into_bytes();
        for (pos, val) in &edits {
            let n = h.len();
            h[pos % n] = *val;
        }
        std::fs::write(dir.path().join("m.cih"), &h).unwrap();
        std::fs::write(dir.path().join("m.mraw"), vec![7u8; cut % 200]).unwrap();
        if let Ok(mut src) = phasemag::video::open(&dir.path().join("m.cih"), &Limits::default()) {
            for k in 0..src.info().frames.min(4) {
                let _ = src.read_frame(k);
            }
        }
    }
}
