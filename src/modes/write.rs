//! The files `phasemag modes` writes (see [`super`]).

use std::fmt::Write as _;
use std::os::unix::fs::FileExt;
use std::path::Path;

use super::uff::{self, Function, ModeShape, Node};
use super::{ModesParams, ModesResult, TRANSPOSE_BUDGET};
use crate::error::{Error, Result};
use crate::frame::Frame;
use crate::observe::Observer;

fn save(path: &Path, s: &str) -> Result<()> {
    std::fs::write(path, s).map_err(|e| Error::io(path, e))
}

fn opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.6}")).unwrap_or_default()
}

/// `points.csv`: `point,x_px,y_px,masked,amplitude,axes` (`axes`: the components analysed,
/// `x`, `y`, `xy` or empty), whole or not at all.
fn write_points(path: &Path, r: &ModesResult) -> Result<()> {
    let mut axes = vec![String::new(); r.points.len()];
    for &(q, c) in &r.channel_map {
        axes[r.measured[q]].push(['x', 'y'][c]);
    }
    let mut s = String::from("point,x_px,y_px,masked,amplitude,axes\n");
    for (k, (p, a)) in r.points.iter().zip(&axes).enumerate() {
        let _ = writeln!(
            s,
            "{k},{},{},{},{:.6e},{a}",
            p.x, p.y, p.masked as u8, p.amplitude
        );
    }
    crate::util::write_atomic(path, s.as_bytes())
}

/// Everything but `summary.json`.
pub fn write_all(
    dir: &Path,
    r: &ModesResult,
    reference: &Frame,
    p: &ModesParams,
    input: &str,
    observer: &dyn Observer,
) -> Result<()> {
    write_points(&dir.join("points.csv"), r)?;
    let mut s =
        String::from("frequency_hz,average_density_px2_per_hz,s1_px2_per_hz,s2_px2_per_hz\n");
    for l in 0..r.frequencies_hz.len() {
        let _ = writeln!(
            s,
            "{},{:.6e},{:.6e},{:.6e}",
            r.frequencies_hz[l], r.average_density[l], r.s1[l], r.s2[l]
        );
    }
    save(&dir.join("spectrum.csv"), &s)?;
    let mut s = String::from("band,frequency_hz,low_hz,high_hz,density_px2_per_hz,magnify\n");
    for (i, (b, c)) in r.bands.iter().zip(&r.commands).enumerate() {
        let _ = writeln!(
            s,
            "{},{:.6},{:.6},{:.6},{:.6e},\"{c}\"",
            i + 1,
            b.frequency_hz,
            b.low_hz,
            b.high_hz,
            b.density
        );
    }
    save(&dir.join("bands.csv"), &s)?;
    let mut s = String::from(
        "mode,frequency_hz,damping_ratio,damping_half_power,mac_max_other,damping_log_decrement,damping_rel_sd_bound\n",
    );
    for m in &r.modes {
        let _ = writeln!(
            s,
            "{},{:.6},{},{},{:.6},{},{}",
            m.mode,
            m.frequency_hz,
            opt(m.damping_ratio),
            opt(m.damping_half_power),
            m.mac_max_other,
            opt(m.damping_log_decrement),
            opt(m.damping_rel_sd_bound)
        );
    }
    save(&dir.join("modes.csv"), &s)?;
    let mut s = String::from("mode,point,x_px,y_px,dx_re,dx_im,dy_re,dy_im\n");
    for m in &r.modes {
        for (q, &pi) in r.measured.iter().enumerate() {
            let pt = &r.points[pi];
            let c = m.shape[q];
            let _ = writeln!(
                s,
                "{},{pi},{},{},{:.6},{:.6},{:.6},{:.6}",
                m.mode, pt.x, pt.y, c[0].re, c[0].im, c[1].re, c[1].im
            );
        }
    }
    save(&dir.join("shapes.csv"), &s)?;
    write_uff(dir, r, p)?;
    super::report::pictures(dir, r, reference, p, observer)?;
    super::report::html(dir, r, p, input)?;
    Ok(())
}

fn write_uff(dir: &Path, r: &ModesResult, p: &ModesParams) -> Result<()> {
    let scale = p.mm_per_px.unwrap_or(1.0);
    let unit = if p.mm_per_px.is_some() { "mm" } else { "px" };
    let nodes: Vec<Node> = r
        .measured
        .iter()
        .map(|&pi| Node {
            id: pi + 1,
            x: r.points[pi].x * scale,
            y: r.points[pi].y * scale,
        })
        .collect();
    save(&dir.join("geometry.uff"), &uff::dataset_2411(&nodes))?;
    let ids: Vec<usize> = r.measured.iter().map(|&pi| pi + 1).collect();
    let mut s = String::new();
    for m in &r.modes {
        s.push_str(&uff::dataset_55(&ModeShape {
            mode: m.mode,
            frequency_hz: m.frequency_hz,
            damping: m.damping_ratio.or(m.damping_half_power).unwrap_or(0.0),
            nodes: &ids,
            shape: &m.shape,
        }));
    }
    save(&dir.join("modes.uff"), &s)?;
    let df = r.resolution_hz;
    let mut s = String::new();
    let label = format!("{unit}^2/Hz");
    for (density, &(q, c)) in r.densities.iter().zip(&r.channel_map) {
        let pi = r.measured[q];
        let data: Vec<f64> = density.iter().map(|v| v * scale * scale).collect();
        s.push_str(&uff::dataset_58(&Function {
            func_type: 2,
            node: pi + 1,
            dir: c as u32 + 1,
            x0: 0.0,
            dx: df,
            abscissa_type: 18,
            abscissa: ("Frequency", "Hz"),
            ordinate_type: 8,
            ordinate: ("Displacement PSD", &label),
            data: &data,
            id1: &format!("phasemag Welch density, point {pi}, {}", ["x", "y"][c]),
        }));
    }
    save(&dir.join("spectra.uff"), &s)?;
    let records = TimeResponses {
        frames: r.frames,
        measured: &r.measured,
        fps: r.fps,
        unit,
        scale,
    };
    write_time_responses(
        &dir.join("displacements.npy"),
        &dir.join("displacements.uff"),
        &records,
        TRANSPOSE_BUDGET,
    )
}

/// What `displacements.uff` holds: `frames` samples at `fps` frames/s of every point of
/// `measured` (point indices) in x and y, the `.npy`'s px × `scale` in `unit`.
#[derive(Clone, Copy, Debug)]
pub struct TimeResponses<'a> {
    /// Frames (samples per record).
    pub frames: usize,
    /// Point index per measured point (the `.npy`'s second axis).
    pub measured: &'a [usize],
    /// Sampling rate, frames/s.
    pub fps: f64,
    /// Ordinate unit (`px` or `mm`).
    pub unit: &'a str,
    /// Ordinate per px.
    pub scale: f64,
}

/// `displacements.uff` from `displacements.npy` (`frames × measured × 2` f32): one dataset 58b
/// record per point and direction (see [`TimeResponses`]). The records are laid out first (a
/// header depends on the record's length, not its data), then the histories are read once, a
/// block of frames of at most `budget / 2` bytes at a time, and each record's part of the block
/// is written at its place: memory does not grow with the clip.
pub fn write_time_responses(
    npy_path: &Path,
    out_path: &Path,
    r: &TimeResponses,
    budget: usize,
) -> Result<()> {
    let TimeResponses {
        frames,
        measured,
        fps,
        unit,
        scale,
    } = *r;
    let npy = std::fs::File::open(npy_path).map_err(|e| Error::io(npy_path, e))?;
    let np = measured.len();
    let header = uff::npy_header(&[frames, np, 2]).len() as u64;
    let f = std::fs::File::create(out_path).map_err(|e| Error::io(out_path, e))?;
    let io = |e| Error::io(out_path, e);
    // Layout: per record its data offset; headers and ends written now.
    let mut data_at = Vec::with_capacity(np * 2);
    let mut at = 0u64;
    for &pi in measured {
        for c in 0..2 {
            let id1 = format!("phasemag displacement, point {pi}, {}", ["x", "y"][c]);
            let h = uff::header_58b(
                &Function {
                    func_type: 1,
                    node: pi + 1,
                    dir: c as u32 + 1,
                    x0: 0.0,
                    dx: 1.0 / fps,
                    abscissa_type: 17,
                    abscissa: ("Time", "s"),
                    ordinate_type: 8,
                    ordinate: ("Displacement", unit),
                    data: &[],
                    id1: &id1,
                },
                frames,
            );
            f.write_all_at(h.as_bytes(), at).map_err(io)?;
            at += h.len() as u64;
            data_at.push(at);
            at += frames as u64 * 4;
            f.write_all_at(uff::END_58B, at).map_err(io)?;
            at += uff::END_58B.len() as u64;
        }
    }
    let row = np * 2 * 4;
    let block_frames = (budget / 2 / row.max(1)).clamp(1, frames.max(1));
    let mut buf = vec![0u8; block_frames * row];
    let mut part = vec![0u8; block_frames * 4];
    let mut t = 0;
    while t < frames {
        let n = block_frames.min(frames - t);
        npy.read_exact_at(&mut buf[..n * row], header + (t * row) as u64)
            .map_err(|e| Error::io(npy_path, e))?;
        for (ch, &off) in data_at.iter().enumerate() {
            for k in 0..n {
                let o = k * row + ch * 4;
                let v = f32::from_le_bytes(buf[o..o + 4].try_into().expect("4"));
                part[k * 4..k * 4 + 4].copy_from_slice(&((v as f64 * scale) as f32).to_le_bytes());
            }
            f.write_all_at(&part[..n * 4], off + t as u64 * 4)
                .map_err(io)?;
        }
        t += n;
    }
    Ok(())
}

/// `summary.json`: the result without the per-line arrays.
pub fn write_summary(dir: &Path, r: &ModesResult) -> Result<()> {
    let mut v = serde_json::to_value(r).map_err(|e| Error::param("summary", e.to_string()))?;
    if let Some(o) = v.as_object_mut() {
        for k in [
            "channel_map",
            "frequencies_hz",
            "average_density",
            "s1",
            "s2",
            "points",
            "measured",
        ] {
            o.remove(k);
        }
        o.insert("points".into(), r.points.len().into());
        o.insert("measured_points".into(), r.measured.len().into());
    }
    crate::video::writer::write_json(&dir.join("summary.json"), &v)
}
