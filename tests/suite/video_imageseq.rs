//! Image-sequence reading, sequence writers and `convert`.

use std::path::Path;

use crate::video_common::*;
use image::{ImageBuffer, Luma, Rgb, Rgba};
use phasemag::frame::Frame;
use phasemag::video::imageseq::natural_cmp;
use phasemag::video::writer::{create_sink, OutputFormat, SinkOptions};
use phasemag::video::{convert, open, FrameSource, Limits};

fn grey8(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> u8) {
    ImageBuffer::<Luma<u8>, _>::from_fn(w, h, |x, y| Luma([f(x, y)]))
        .save(path)
        .unwrap();
}

fn no_partial_left(dir: &Path) {
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "temporary outputs left behind: {left:?}");
}

#[test]
fn natural_sort_order() {
    let mut v = vec![
        "frame10.png",
        "frame2.png",
        "frame1.png",
        "frame002.png",
        "a.png",
        "frame20b.png",
        "frame20a.png",
    ];
    v.sort_by(|a, b| natural_cmp(a, b));
    assert_eq!(
        v,
        [
            "a.png",
            "frame1.png",
            "frame002.png",
            "frame2.png",
            "frame10.png",
            "frame20a.png",
            "frame20b.png"
        ]
    );
    // Very long digit runs do not overflow.
    assert_eq!(
        natural_cmp(
            "f99999999999999999999999999.png",
            "f100000000000000000000000000.png"
        ),
        std::cmp::Ordering::Less
    );
}

#[test]
fn grey_8_bit_sequence_in_natural_order_with_fps() {
    let dir = tempfile::tempdir().unwrap();
    for k in [1u32, 2, 10] {
        grey8(&dir.path().join(format!("frame{k}.png")), 5, 3, |x, y| {
            (k * 20 + x + 5 * y) as u8
        });
    }
    std::fs::write(dir.path().join("notes.txt"), "ignored").unwrap();
    std::fs::write(
        dir.path().join("meta.json"),
        r#"{"fps": 240.5, "other": 1}"#,
    )
    .unwrap();
    let mut src = open(dir.path(), &Limits::default()).unwrap();
    let info = src.info().clone();
    assert_eq!(
        (info.width, info.height, info.frames, info.channels),
        (5, 3, 3, 1)
    );
    assert_eq!((info.storage_bits, info.fps), (8, Some(240.5)));
    for (i, k) in [1u32, 2, 10].iter().enumerate() {
        let f = src.read_frame(i).unwrap();
        assert_eq!(f.at(2, 1), (k * 20 + 2 + 5) as f32 / 255.0);
    }
}

#[test]
fn rgb_16_bit_tiff_and_rgba_png_sequences() {
    let dir = tempfile::tempdir().unwrap();
    ImageBuffer::<Rgb<u16>, _>::from_fn(4, 2, |x, y| {
        Rgb([x as u16 * 1000, y as u16 * 30000, 65535])
    })
    .save(dir.path().join("f0.tif"))
    .unwrap();
    let mut src = open(dir.path(), &Limits::default()).unwrap();
    let info = src.info().clone();
    assert_eq!((info.channels, info.storage_bits), (3, 16));
    let f = src.read_frame(0).unwrap();
    assert_eq!(
        &f.data[(4 + 3) * 3..(4 + 3) * 3 + 3],
        &[3000.0 / 65535.0, 30000.0 / 65535.0, 1.0]
    );

    let dir = tempfile::tempdir().unwrap();
    ImageBuffer::<Rgba<u8>, _>::from_fn(2, 2, |x, _| Rgba([x as u8 * 100, 7, 9, 0]))
        .save(dir.path().join("a.png"))
        .unwrap();
    let mut src = open(dir.path(), &Limits::default()).unwrap();
    assert_eq!(src.info().channels, 3);
    let f = src.read_frame(0).unwrap();
    assert_eq!(f.data.len(), 12);
    assert_eq!(&f.data[3..6], &[100.0 / 255.0, 7.0 / 255.0, 9.0 / 255.0]);
}

#[test]
fn bmp_sequence_reads() {
    let dir = tempfile::tempdir().unwrap();
    ImageBuffer::<Rgb<u8>, _>::from_fn(3, 2, |x, y| Rgb([x as u8, y as u8, 200]))
        .save(dir.path().join("b1.bmp"))
        .unwrap();
    let mut src = open(dir.path(), &Limits::default()).unwrap();
    let f = src.read_frame(0).unwrap();
    assert_eq!((f.width, f.height, f.channels), (3, 2, 3));
    assert_eq!(
        &f.data[(3 + 2) * 3..(3 + 2) * 3 + 3],
        &[2.0 / 255.0, 1.0 / 255.0, 200.0 / 255.0]
    );
}

#[test]
fn size_mismatch_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    grey8(&dir.path().join("f1.png"), 4, 4, |_, _| 1);
    grey8(&dir.path().join("f2.png"), 5, 4, |_, _| 1);
    let mut src = open(dir.path(), &Limits::default()).unwrap();
    src.read_frame(0).unwrap();
    let err = src.read_frame(1).unwrap_err();
    one_line_containing(&err, &["f2.png", "5×4", "must match"]);
}

#[test]
fn empty_directory_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let err = open(dir.path(), &Limits::default()).err().unwrap();
    one_line_containing(&err, &["no PNG, TIFF or BMP frames"]);
}

#[test]
fn bad_meta_json_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    grey8(&dir.path().join("f1.png"), 4, 4, |_, _| 1);
    std::fs::write(dir.path().join("meta.json"), r#"{"fps": -3}"#).unwrap();
    let err = open(dir.path(), &Limits::default()).err().unwrap();
    one_line_containing(&err, &["meta.json", "positive"]);
}

#[test]
fn corrupt_png_is_refused_and_convert_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    std::fs::create_dir(&seq).unwrap();
    for k in 0..4 {
        grey8(&seq.join(format!("f{k}.png")), 8, 8, |x, y| {
            (x * y + k) as u8
        });
    }
    // Frame 2: a valid header followed by garbage.
    let mut bytes = std::fs::read(seq.join("f2.png")).unwrap();
    let n = bytes.len();
    for b in &mut bytes[40..n - 12] {
        *b ^= 0x5A;
    }
    std::fs::write(seq.join("f2.png"), &bytes).unwrap();
    let mut src = open(&seq, &Limits::default()).unwrap();
    let results: Vec<_> = src.frames(0..4).collect();
    assert!(results[0].is_ok() && results[1].is_ok() && results[3].is_ok());
    let err = results[2].as_ref().unwrap_err();
    one_line_containing(err, &["f2.png", "corrupt"]);

    let out = dir.path().join("out");
    let err = convert(&seq, &out, None, &Limits::default()).unwrap_err();
    one_line_containing(&err, &["f2.png"]);
    assert!(
        !out.exists(),
        "a failed convert must leave nothing under the final name"
    );
    no_partial_left(dir.path());

    // A file that is not an image at all.
    std::fs::write(seq.join("f2.png"), b"this is not a png").unwrap();
    let mut src = open(&seq, &Limits::default()).unwrap();
    one_line_containing(&src.read_frame(2).unwrap_err(), &["f2.png"]);
}

fn test_frames(channels: usize) -> Vec<Frame> {
    let mut rng = Rng(5);
    (0..3)
        .map(|_| Frame {
            width: 7,
            height: 5,
            channels,
            data: (0..7 * 5 * channels)
                .map(|_| rng.below(65536) as f32 / 65535.0)
                .collect(),
        })
        .collect()
}

#[test]
fn png_and_tiff_writers_round_trip_16_bit() {
    for (name, fmt) in [
        ("png_out", None),
        ("tif_out.tif", None),
        ("forced", Some(OutputFormat::TiffSequence)),
    ] {
        for channels in [1, 3] {
            let dir = tempfile::tempdir().unwrap();
            let out = dir.path().join(name);
            let frames = test_frames(channels);
            let mut sink = create_sink(
                &out,
                &SinkOptions {
                    format: fmt,
                    fps: Some(60.0),
                    ..Default::default()
                },
            )
            .unwrap();
            for f in &frames {
                sink.write_frame(f).unwrap();
            }
            assert!(!out.exists(), "nothing under the final name before finish");
            sink.finish().unwrap();
            let ext = if name == "png_out" { "png" } else { "tif" };
            assert!(out.join(format!("frame_000000.{ext}")).is_file());
            let mut src = open(&out, &Limits::default()).unwrap();
            assert_eq!(src.info().fps, Some(60.0));
            assert_eq!(src.info().channels, channels);
            for (k, f) in frames.iter().enumerate() {
                assert_eq!(
                    &src.read_frame(k).unwrap(),
                    f,
                    "{name} channels {channels} frame {k}"
                );
            }
            no_partial_left(dir.path());
        }
    }
}

#[test]
fn writer_clamps_and_rounds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let mut sink = create_sink(&out, &SinkOptions::default()).unwrap();
    sink.write_frame(&Frame::grey(4, 1, vec![-0.5, 1.5, 0.5, f32::NAN]))
        .unwrap();
    sink.finish().unwrap();
    let img = image::open(out.join("frame_000000.png"))
        .unwrap()
        .into_luma16();
    assert_eq!(img.into_raw(), vec![0, 65535, 32768, 0]);
}

#[test]
fn dropped_or_failed_sink_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dropped");
    let mut sink = create_sink(&out, &SinkOptions::default()).unwrap();
    sink.write_frame(&Frame::filled(3, 3, 1, 0.5)).unwrap();
    drop(sink);
    assert!(!out.exists());
    no_partial_left(dir.path());

    // A frame of a different size is an error; the output never appears.
    let mut sink = create_sink(&out, &SinkOptions::default()).unwrap();
    sink.write_frame(&Frame::filled(3, 3, 1, 0.5)).unwrap();
    let err = sink.write_frame(&Frame::filled(4, 3, 1, 0.5)).unwrap_err();
    one_line_containing(&err, &["differs from the first frame"]);
    drop(sink);
    assert!(!out.exists());
    no_partial_left(dir.path());

    // A non-empty existing directory is not replaced.
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "x").unwrap();
    let err = create_sink(&out, &SinkOptions::default()).err().unwrap();
    one_line_containing(&err, &["not empty"]);
    assert!(out.join("keep.txt").exists());
}

#[test]
fn convert_photron_to_png_sequence_and_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("showcase");
    let cih = data_file("data_showcase.cih");
    let n = convert(&cih, &out, Some(10..20), &Limits::default()).unwrap();
    assert_eq!(n, 10);
    let mut a = open(&cih, &Limits::default()).unwrap();
    let mut b = open(&out, &Limits::default()).unwrap();
    assert_eq!(b.info().frames, 10);
    assert_eq!(b.info().fps, Some(150.0));
    for k in 0..10 {
        // 8-bit v is written as 257 v and read back as 257 v / 65535 = v / 255.
        let fa = a.read_frame(10 + k).unwrap();
        let fb = b.read_frame(k).unwrap();
        for (x, y) in fa.data.iter().zip(&fb.data) {
            assert!((x - y).abs() < 1e-6);
        }
    }
    let err = convert(
        &cih,
        &dir.path().join("bad"),
        Some(70..80),
        &Limits::default(),
    )
    .unwrap_err();
    one_line_containing(&err, &["70..80"]);
    assert!(!dir.path().join("bad").exists());
}
