//! Pictures and the self-contained HTML report of `phasemag modes`.
//!
//! * `svd.png`: the first two singular values of the cross-spectral matrix and the averaged
//!   density over the band (log scale), modes marked.
//! * `mode_N.png`: the deflection shape over the reference frame: an arrow per measured point
//!   along the in-phase part of its complex shape (the 98th percentile of the magnitudes drawn
//!   0.9 grid steps long), coloured by
//!   the phase of its larger component (hue wheel: red 0°, green 120°, blue 240°).
//! * `mode_N.gif`: the shape animated over one cycle (16 frames): each point drawn where the
//!   mode moves it, `p + A · Re(φ e^{iθ})` with `A` one grid step at the 98th percentile magnitude.

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;
use rustfft::num_complex::Complex;

use super::{ModesParams, ModesResult};
use crate::error::{Error, Result};
use crate::frame::Frame;
use crate::html::{data_uri, escape as esc};
use crate::observe::Observer;
use crate::plots::{self, Series, Style};

fn perr(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::input(path, format!("cannot draw: {e}"))
}

/// Display scale: frames are magnified to at least 480 px on their longer side (at most ×4).
fn display_scale(w: usize, h: usize) -> usize {
    (480usize.div_ceil(w.max(h))).clamp(1, 4)
}

fn grey_rgb(frame: &Frame, sc: usize) -> (Vec<u8>, u32, u32) {
    let (w, h) = (frame.width, frame.height);
    let luma = frame.luma();
    let (lo, hi) = luma
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let span = (hi - lo).max(1e-6);
    let (ow, oh) = (w * sc, h * sc);
    let mut buf = vec![0u8; ow * oh * 3];
    for y in 0..oh {
        for x in 0..ow {
            let v = luma[(y / sc) * w + x / sc];
            // Dimmed so the arrows stand out.
            let g = (40.0 + 150.0 * (v - lo) / span) as u8;
            buf[(y * ow + x) * 3..][..3].copy_from_slice(&[g, g, g]);
        }
    }
    (buf, ow as u32, oh as u32)
}

fn hue(phase: f64) -> RGBColor {
    let h = (phase.to_degrees().rem_euclid(360.0)) / 60.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    RGBColor((255.0 * r) as u8, (255.0 * g) as u8, (255.0 * b) as u8)
}

/// Draw `svd.png`, and per mode its PNG and GIF.
pub fn pictures(
    dir: &Path,
    r: &ModesResult,
    reference: &Frame,
    p: &ModesParams,
    observer: &dyn Observer,
) -> Result<()> {
    let (lo, hi) = (
        (r.band_hz.0 / r.resolution_hz).round() as usize,
        (r.band_hz.1 / r.resolution_hz).round() as usize,
    );
    let f: Vec<f64> = r.frequencies_hz[lo..=hi].to_vec();
    let lg = |v: &[f64]| {
        v[lo..=hi]
            .iter()
            .map(|x| if *x > 0.0 { x.log10() } else { f64::NAN })
            .collect::<Vec<_>>()
    };
    let mut series = vec![
        Series::new(
            "s₁ (first singular value)",
            f.clone(),
            lg(&r.s1),
            Style::Line,
        ),
        Series::new("s₂", f.clone(), lg(&r.s2), Style::Dashed),
        Series::new(
            "averaged density",
            f.clone(),
            lg(&r.average_density),
            Style::Line,
        ),
    ];
    if !r.modes.is_empty() {
        series.push(Series::new(
            "modes",
            r.modes.iter().map(|m| m.peak_hz).collect(),
            r.modes.iter().map(|m| m.s1.log10()).collect(),
            Style::Points,
        ));
    }
    let svd = dir.join("svd.png");
    plots::line_plot_headroom(
        &svd,
        plots::DEFAULT_SIZE,
        "Singular values of the cross-spectral matrix",
        "frequency (Hz)",
        "log10 density (px²/Hz)",
        &series,
        0.45,
    )
    .map_err(|e| perr(&svd, e))?;
    plots::ensure_font().map_err(|e| perr(&svd, e))?;
    let sc = display_scale(reference.width, reference.height);
    let (base, ow, oh) = grey_rgb(reference, sc);
    let step = (p.grid as f64).max(2.0) * sc as f64;
    for m in &r.modes {
        // Arrows scaled so the 98th percentile of the point magnitudes is 0.9 grid steps (one
        // noisy point does not shrink the rest to dots).
        let mut mags: Vec<f64> = m
            .shape
            .iter()
            .map(|c| (c[0].norm_sqr() + c[1].norm_sqr()).sqrt())
            .collect();
        mags.sort_by(|a, b| a.total_cmp(b));
        let p98 = mags
            .get(mags.len() * 98 / 100)
            .or(mags.last())
            .copied()
            .unwrap_or(1.0)
            .max(1e-12);
        let step = step / p98;
        let png = dir.join(format!("mode_{}.png", m.mode));
        let mut buf = base.clone();
        {
            let root = BitMapBackend::with_buffer(&mut buf, (ow, oh)).into_drawing_area();
            for (q, &pi) in r.measured.iter().enumerate() {
                let pt = &r.points[pi];
                let c = m.shape[q];
                let (x0, y0) = (pt.x * sc as f64, pt.y * sc as f64);
                let (x1, y1) = (x0 + 0.9 * step * c[0].re, y0 + 0.9 * step * c[1].re);
                let ph = if c[0].norm() >= c[1].norm() {
                    c[0].arg()
                } else {
                    c[1].arg()
                };
                let col = hue(ph);
                let s = ShapeStyle::from(&col).stroke_width(2);
                root.draw(&PathElement::new(
                    vec![(x0 as i32, y0 as i32), (x1 as i32, y1 as i32)],
                    s,
                ))
                .map_err(|e| perr(&png, e))?;
                root.draw(&Circle::new((x1 as i32, y1 as i32), 2, col.filled()))
                    .map_err(|e| perr(&png, e))?;
            }
            let title = format!(
                "mode {}: {:.3} Hz, ζ {}",
                m.mode,
                m.frequency_hz,
                super::percent(m.damping_ratio)
            );
            root.draw(&Text::new(
                title,
                (6, 4),
                (plots::FONT, 16).into_font().color(&WHITE),
            ))
            .map_err(|e| perr(&png, e))?;
            root.present().map_err(|e| perr(&png, e))?;
        }
        image::save_buffer_with_format(
            &png,
            &buf,
            ow,
            oh,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| perr(&png, e))?;
        if p.gifs {
            write_gif(dir, r, m, &base, ow, oh, sc, step)?;
        }
    }
    observer.message(&format!("drew {} mode shapes", r.modes.len()));
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn write_gif(
    dir: &Path,
    r: &ModesResult,
    m: &super::Mode,
    base: &[u8],
    ow: u32,
    oh: u32,
    sc: usize,
    step: f64,
) -> Result<()> {
    use image::codecs::gif::{GifEncoder, Repeat};
    let path = dir.join(format!("mode_{}.gif", m.mode));
    let file = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
    let mut enc = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
    enc.set_repeat(Repeat::Infinite)
        .map_err(|e| perr(&path, e))?;
    let phases = 16;
    for k in 0..phases {
        let rot = Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * k as f64 / phases as f64);
        let mut buf = base.to_vec();
        {
            let root = BitMapBackend::with_buffer(&mut buf, (ow, oh)).into_drawing_area();
            for (q, &pi) in r.measured.iter().enumerate() {
                let pt = &r.points[pi];
                let c = m.shape[q];
                let x = pt.x * sc as f64 + step * (c[0] * rot).re;
                let y = pt.y * sc as f64 + step * (c[1] * rot).re;
                root.draw(&Circle::new(
                    (x as i32, y as i32),
                    2,
                    RGBColor(255, 200, 0).filled(),
                ))
                .map_err(|e| perr(&path, e))?;
            }
            root.present().map_err(|e| perr(&path, e))?;
        }
        let rgba: Vec<u8> = buf
            .chunks_exact(3)
            .flat_map(|c| [c[0], c[1], c[2], 255])
            .collect();
        let img =
            image::RgbaImage::from_raw(ow, oh, rgba).ok_or_else(|| perr(&path, "frame size"))?;
        let frame = image::Frame::from_parts(img, 0, 0, image::Delay::from_numer_denom_ms(60, 1));
        enc.encode_frame(frame).map_err(|e| perr(&path, e))?;
    }
    Ok(())
}

/// `report.html`: one self-contained page (figures embedded), tables and the commands; a
/// line of script marks `<body data-images="N images, B broken">` once the page has loaded
/// (what the browser test reads).
pub fn html(dir: &Path, r: &ModesResult, p: &ModesParams, input: &str) -> Result<()> {
    let mut h = String::new();
    let _ = writeln!(h, "<h1>Vibration modes of {}</h1>", esc(input));
    let _ = writeln!(
        h,
        "<p>{} frames at {} frames/s; {} of {} points measured at pyramid level {} ({} channels); Welch segments of {} frames ({} averaged, {:.4} Hz lines); band {:.3}–{:.3} Hz. The analysis took {:.1} s before the pictures.</p>",
        r.frames, r.fps, r.measured.len(), r.points.len(), r.level, r.channels, r.segment, r.segments, r.resolution_hz, r.band_hz.0, r.band_hz.1, r.seconds
    );
    let _ = writeln!(
        h,
        "<h2>Spectrum</h2><img alt=\"singular values\" src=\"{}\">",
        data_uri(&dir.join("svd.png"))?
    );
    h.push_str("<h2>Modes</h2>\n<table><tr><th>mode</th><th>frequency (Hz)</th><th>damping ratio (bell fit)</th><th>least spread of it at this length</th><th>damping ratio (EFDD log decrement)</th><th>damping ratio (half-power)</th><th>max MAC with another mode</th></tr>\n");
    for m in &r.modes {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{:.4}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.3}</td></tr>",
            m.mode,
            m.frequency_hz,
            super::percent(m.damping_ratio),
            m.damping_rel_sd_bound
                .map(super::spread)
                .unwrap_or_else(|| "–".into()),
            super::percent(m.damping_log_decrement),
            super::percent(m.damping_half_power),
            m.mac_max_other
        );
    }
    h.push_str("</table>\n");
    h.push_str("<p>Damping: the SDOF bell of the first singular value fitted in the frequency domain (Whittle likelihood, the Hann window's leakage included); EFDD's log decrement and the half-power width beside it. The spread column is the least relative standard deviation any estimator can have from this record, 1/√(ζ·2πf·T): a damping ratio whose spread is comparable to itself is not a measurement.</p>\n");
    if r.modes.is_empty() {
        h.push_str("<p>No peak of the first singular value stands 10 dB above the band's median: no mode identified.</p>\n");
    }
    for m in &r.modes {
        let _ = write!(
            h,
            "<figure><img alt=\"mode {0} shape\" src=\"{1}\"><figcaption>mode {0}: shape (arrows: in-phase part; colour: phase)</figcaption></figure>",
            m.mode,
            data_uri(&dir.join(format!("mode_{}.png", m.mode)))?
        );
        if p.gifs {
            let _ = write!(
                h,
                "<figure><img alt=\"mode {0} animation\" src=\"{1}\"><figcaption>mode {0}: one cycle</figcaption></figure>",
                m.mode,
                data_uri(&dir.join(format!("mode_{}.gif", m.mode)))?
            );
        }
        h.push('\n');
    }
    h.push_str("<h2>Bands to magnify</h2>\n<table><tr><th>peak (Hz)</th><th>band (Hz)</th><th>density (px²/Hz)</th></tr>\n");
    for b in &r.bands {
        let _ = writeln!(
            h,
            "<tr><td>{:.3}</td><td>{:.3}–{:.3}</td><td>{:.3e}</td></tr>",
            b.frequency_hz, b.low_hz, b.high_hz, b.density
        );
    }
    h.push_str("</table>\n<h2>Reproduce</h2>\n<pre>");
    let mut cmd = format!("phasemag modes {} -o {}", input, r.output.display());
    if let Some(roi) = p.roi {
        let _ = write!(cmd, " --roi {},{},{},{}", roi.x, roi.y, roi.w, roi.h);
    }
    let _ = write!(
        cmd,
        " --grid {} --axis {}",
        p.grid,
        ["x", "y", "both"][p.axis as usize]
    );
    if let Some(l) = p.level {
        let _ = write!(cmd, " --level {l}");
    }
    if let Some((a, b)) = p.band {
        let _ = write!(cmd, " --band {a},{b}");
    }
    if let Some(s) = p.segment {
        let _ = write!(cmd, " --segment {s}");
    }
    h.push_str(&esc(&cmd));
    h.push('\n');
    for c in &r.commands {
        h.push_str(&esc(c));
        h.push('\n');
    }
    h.push_str("</pre>\n");
    h.push_str("<p>Files: points.csv, displacements.npy, spectrum.csv, bands.csv, modes.csv, shapes.csv, geometry.uff, displacements.uff, spectra.uff, modes.uff, summary.json.</p>\n");
    let page = crate::html::page(&format!("phasemag modes: {input}"), &h);
    let path = dir.join("report.html");
    std::fs::write(&path, page).map_err(|e| Error::io(&path, e))
}
