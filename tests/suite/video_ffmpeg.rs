//! Video through ffmpeg: the real Tacoma clip checked against ffmpeg's own raw output, random
//! access, writers (FFV1 lossless, H.264), and bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::video_common::*;
use phasemag::error::Error;
use phasemag::frame::Frame;
use phasemag::video::ffmpeg::{ColourMode, FfmpegSource, Tools, VideoOptions};
use phasemag::video::writer::{create_sink, SinkOptions};
use phasemag::video::{convert, open, probe, FrameSource, Limits};

/// All frames of `path` as 16-bit samples, decoded by ffmpeg itself.
fn ffmpeg_raw(path: &Path, pix_fmt: &str) -> Vec<u16> {
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", pix_fmt, "-"])
        .output()
        .expect("ffmpeg must be installed for this test (apt-get install -y ffmpeg)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .collect()
}

fn assert_frame_is(f: &Frame, raw: &[u16], what: &str) {
    assert_eq!(f.data.len(), raw.len(), "{what}");
    for (i, (&v, &r)) in f.data.iter().zip(raw).enumerate() {
        assert_eq!(v, r as f32 / 65535.0, "{what} sample {i}");
    }
}

#[test]
fn tacoma_grey_matches_ffmpeg_gray16le() {
    let path = data_file("tacoma_bridge.mp4");
    let opts = VideoOptions {
        colour: ColourMode::Grey,
        ..Default::default()
    };
    let mut src = FfmpegSource::open_with(&path, &Limits::default(), &opts).unwrap();
    let info = src.info().clone();
    assert_eq!(info.format, "video");
    assert_eq!(
        (info.width, info.height, info.frames, info.channels),
        (334, 250, 248, 1)
    );
    assert_eq!(info.fps, Some(30.0));
    assert_eq!(info.storage_bits, 8);
    let raw = ffmpeg_raw(&path, "gray16le");
    let fs = 334 * 250;
    assert_eq!(raw.len(), 248 * fs, "ffmpeg itself decodes 248 frames");
    // In order, then random access backwards and forwards (decoder restarts and skips).
    for k in [0usize, 1, 2, 3, 100, 101, 247, 5, 6, 200, 150] {
        let f = src.read_frame(k).unwrap();
        assert_frame_is(&f, &raw[k * fs..(k + 1) * fs], &format!("frame {k}"));
    }
    assert!(src.read_frame(248).is_err());
    // Streaming end to end.
    let mut n = 0;
    for (k, f) in src.frames(0..248).enumerate() {
        let f = f.unwrap();
        if k % 50 == 0 {
            assert_frame_is(
                &f,
                &raw[k * fs..(k + 1) * fs],
                &format!("streamed frame {k}"),
            );
        }
        n += 1;
    }
    assert_eq!(n, 248);
}

#[test]
fn tacoma_colour_by_default_matches_ffmpeg_rgb48le() {
    let path = data_file("tacoma_bridge.mp4");
    let mut src = open(&path, &Limits::default()).unwrap();
    assert_eq!(src.info().channels, 3, "a yuv420p source is colour");
    let raw = ffmpeg_raw(&path, "rgb48le");
    let fs = 334 * 250 * 3;
    for k in [0usize, 77] {
        let f = src.read_frame(k).unwrap();
        assert_frame_is(&f, &raw[k * fs..(k + 1) * fs], &format!("rgb frame {k}"));
    }
}

#[test]
fn undecodable_video_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mp4");
    std::fs::write(&p, Rng(3).bytes(50_000)).unwrap();
    let err = open(&p, &Limits::default()).err().unwrap();
    one_line_containing(&err, &["x.mp4", "ffmpeg cannot"]);
    let err = probe(&dir.path().join("missing.mp4"), &Limits::default()).unwrap_err();
    one_line_containing(&err, &["missing.mp4"]);
}

#[test]
fn missing_ffmpeg_names_the_debian_package() {
    let tools = Tools {
        ffmpeg: PathBuf::from("/nonexistent/ffmpeg"),
        ffprobe: PathBuf::from("/nonexistent/ffprobe"),
    };
    let opts = VideoOptions {
        tools,
        colour: ColourMode::Auto,
    };
    let err = FfmpegSource::open_with(&data_file("tacoma_bridge.mp4"), &Limits::default(), &opts)
        .err()
        .unwrap();
    assert!(matches!(err, Error::Tool { .. }), "{err}");
    one_line_containing(
        &err,
        &[
            "ffprobe",
            "not found on PATH",
            "apt-get install -y ffmpeg",
            "Debian package ffmpeg",
        ],
    );
}

fn random_frames(channels: usize, n: usize, w: usize, h: usize) -> Vec<Frame> {
    let mut rng = Rng(11 + channels as u64);
    (0..n)
        .map(|_| Frame {
            width: w,
            height: h,
            channels,
            data: (0..w * h * channels)
                .map(|_| rng.below(65536) as f32 / 65535.0)
                .collect(),
        })
        .collect()
}

fn no_partial_left(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!n.contains("partial"), "temporary output {n} left behind");
    }
}

#[test]
fn ffv1_mkv_is_lossless_16_bit_grey_and_rgb() {
    for channels in [1, 3] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("lossless.mkv");
        let frames = random_frames(channels, 5, 9, 7);
        let mut sink = create_sink(
            &out,
            &SinkOptions {
                format: None,
                fps: Some(125.0),
                ..Default::default()
            },
        )
        .unwrap();
        for f in &frames {
            sink.write_frame(f).unwrap();
        }
        assert!(!out.exists());
        sink.finish().unwrap();
        no_partial_left(dir.path());
        let mut src = open(&out, &Limits::default()).unwrap();
        let info = src.info().clone();
        assert_eq!(
            (info.width, info.height, info.frames, info.channels),
            (9, 7, 5, channels)
        );
        assert_eq!(info.fps, Some(125.0));
        assert_eq!(info.storage_bits, 16);
        for (k, f) in frames.iter().enumerate() {
            assert_eq!(
                &src.read_frame(k).unwrap(),
                f,
                "channels {channels} frame {k}"
            );
        }
    }
}

#[test]
fn h264_mp4_is_written_and_readable() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("view.mp4");
    // Odd size: padded to even for yuv420p.
    let frames: Vec<Frame> = (0..10)
        .map(|k| Frame::filled(33, 21, 1, k as f32 / 10.0))
        .collect();
    let mut sink = create_sink(
        &out,
        &SinkOptions {
            format: None,
            fps: Some(25.0),
            ..Default::default()
        },
    )
    .unwrap();
    for f in &frames {
        sink.write_frame(f).unwrap();
    }
    sink.finish().unwrap();
    no_partial_left(dir.path());
    let info = probe(&out, &Limits::default()).unwrap();
    assert_eq!(
        (info.width, info.height, info.frames, info.fps),
        (34, 22, 10, Some(25.0))
    );
    let mut src = open(&out, &Limits::default()).unwrap();
    let f = src.read_frame(5).unwrap();
    // Interior pixels (the padding column and row are black); yuv420p is 8-bit limited range.
    for (x, y) in [(0, 0), (16, 10), (32, 20)] {
        assert!(
            (f.at(x, y) - 0.5).abs() < 0.01,
            "pixel ({x}, {y}) = {}",
            f.at(x, y)
        );
    }
}

#[test]
fn dropped_video_sink_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("partial.mkv");
    let mut sink = create_sink(&out, &SinkOptions::default()).unwrap();
    sink.write_frame(&Frame::filled(8, 8, 1, 0.25)).unwrap();
    drop(sink);
    assert!(!out.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "nothing left at all"
    );
}

#[test]
fn convert_video_to_ffv1_and_png() {
    let dir = tempfile::tempdir().unwrap();
    let src_path = data_file("tacoma_bridge.mp4");
    let mkv = dir.path().join("t.mkv");
    assert_eq!(
        convert(&src_path, &mkv, Some(0..12), &Limits::default()).unwrap(),
        12
    );
    let mut a = open(&src_path, &Limits::default()).unwrap();
    let mut b = open(&mkv, &Limits::default()).unwrap();
    assert_eq!(b.info().frames, 12);
    assert_eq!(b.info().fps, Some(30.0));
    for k in [0, 11] {
        assert_eq!(
            a.read_frame(k).unwrap(),
            b.read_frame(k).unwrap(),
            "frame {k}"
        );
    }
}
