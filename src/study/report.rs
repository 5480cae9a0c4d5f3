//! Writing a sweep's outputs: `sweep.csv`, `fits.csv`, `summary.json`, PNG plots and
//! `report.md`. Every file is written atomically and in that order, so the directory is usable
//! (the numbers are there) even if a later step fails.

use std::fmt::Write as _;
use std::path::Path;

use super::sweep::{SweepResult, SweepRow};
use crate::error::{Error, Result};
use crate::metrics;
use crate::plots::{self, Line, Look, Marker, Series, Style};
use crate::util::write_atomic;

/// The paper's Table 2 (synthetic): (denoise, tracker, ψ, R²).
pub const PAPER_TABLE2: [(&str, &str, f64, f64); 4] = [
    ("none", "centroid", 1.221, 0.9956),
    ("wiener", "centroid", 1.126, 0.9976),
    ("tvd", "centroid", 1.152, 0.9951),
    ("none", "klt", 1.104, 0.9987),
];

fn plot_err(path: &Path, e: String) -> Error {
    Error::io(path, std::io::Error::other(e))
}

/// A tracker's colour, the same in every figure of a report.
pub fn tracker_colour(tracker: &str) -> [u8; 3] {
    plots::palette(match tracker {
        "centroid" => 0,
        "klt" => 1,
        "phase" => 2,
        "centroid-weighted" => 5,
        _ => 3,
    })
}

/// An enhancement's marker and line, the same in every figure of a report.
pub fn enhancement_mark(denoise: &str) -> (Marker, Line) {
    match denoise {
        "none" => (Marker::Circle, Line::Solid),
        "wiener" => (Marker::Square, Line::Dashed),
        "tvd" => (Marker::Triangle, Line::Dotted),
        _ => (Marker::Diamond, Line::Solid),
    }
}

/// The look of a (denoise, tracker) series: colour by tracker, marker and line by enhancement.
pub fn look_of(denoise: &str, tracker: &str) -> Look {
    let (marker, line) = enhancement_mark(denoise);
    Look {
        colour: tracker_colour(tracker),
        marker,
        line,
    }
}

/// Reference curves (the expected motion, "faithful"): black, dashed, no marker.
pub const REFERENCE_LOOK: Look = Look {
    colour: plots::REFERENCE_COLOUR,
    marker: Marker::None,
    line: Line::Dashed,
};

/// The (denoise, tracker) pairs of `rows`, sorted.
fn combos(rows: &[SweepRow]) -> Vec<(String, String)> {
    let mut c: Vec<(String, String)> = rows
        .iter()
        .map(|x| (x.denoise.clone(), x.tracker.clone()))
        .collect();
    c.sort();
    c.dedup();
    c
}

/// The series of a figure against α: one per (denoise, tracker) of `rows` with `f` of each row,
/// after the expected motion (Eq. 21) when `with_theory`. What `p2p_vs_alpha.png`,
/// `error_vs_alpha.png` and `trac_vs_alpha.png` draw.
pub fn alpha_series(
    rows: &[SweepRow],
    f: &dyn Fn(&SweepRow) -> f64,
    with_theory: bool,
) -> Vec<Series> {
    let combos = combos(rows);
    let by = |d: &str, t: &str, f: &dyn Fn(&SweepRow) -> f64| -> (Vec<f64>, Vec<f64>) {
        rows.iter()
            .filter(|x| x.denoise == d && x.tracker == t)
            .map(|x| (x.alpha, f(x)))
            .unzip()
    };
    let mut series = Vec::new();
    if let (true, Some((d, t))) = (with_theory, combos.first()) {
        let (x, y) = by(d, t, &|x| x.expected_px);
        series
            .push(Series::new("expected (Eq. 21)", x, y, Style::Dashed).with_look(REFERENCE_LOOK));
    }
    for (d, t) in &combos {
        let (x, y) = by(d, t, f);
        series
            .push(Series::new(series_key(d, t), x, y, Style::LinePoints).with_look(look_of(d, t)));
    }
    series
}

/// The look of series `k` of a per-variant figure for `tracker`: colour by tracker, marker and
/// line by variant (unique for up to twelve variants).
fn variant_look(k: usize, tracker: &str) -> Look {
    const MARKS: [Marker; 4] = [
        Marker::Circle,
        Marker::Square,
        Marker::Triangle,
        Marker::Diamond,
    ];
    const LINES: [Line; 3] = [Line::Solid, Line::Dashed, Line::Dotted];
    Look {
        colour: tracker_colour(tracker),
        marker: MARKS[k % 4],
        line: LINES[(k / 4) % 3],
    }
}

fn series_key(d: &str, t: &str) -> String {
    format!("{t}, {d}")
}

/// Write everything for `r` into `dir` (created if missing). `extra` is free JSON merged into
/// `summary.json` (parameters, adapter, notes). Returns the list of files written.
/// `sweep.csv` of one or several sweeps (one per magnification method).
pub fn sweep_csv(results: &[SweepResult], mm_per_px: Option<f64>) -> String {
    let mut s =
        String::from("magnification,alpha,denoise,tracker,p2p_px,expected_px,error_pct,trac");
    if mm_per_px.is_some() {
        s.push_str(",p2p_mm,expected_mm");
    }
    s.push('\n');
    for row in results.iter().flat_map(|r| &r.rows) {
        let _ = write!(
            s,
            "{},{},{},{},{},{},{},{}",
            row.magnification,
            row.alpha,
            row.denoise,
            row.tracker,
            row.p2p_px,
            row.expected_px,
            row.error_pct,
            row.trac
        );
        if let Some(c) = mm_per_px {
            let _ = write!(s, ",{},{}", row.p2p_px * c, row.expected_px * c);
        }
        s.push('\n');
    }
    s
}

/// `fits.csv` of one or several sweeps (one per magnification method).
pub fn fits_csv(results: &[SweepResult]) -> String {
    let mut s =
        String::from("magnification,denoise,tracker,psi,r2,slope,intercept,psi_self,role\n");
    for f in results.iter().flat_map(|r| &r.fits) {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{}",
            f.magnification,
            f.denoise,
            f.tracker,
            f.psi,
            f.r2,
            f.slope,
            f.intercept,
            f.psi_self,
            f.role
        );
    }
    s
}

/// A report folder and the names of the files written into it (each written atomically).
struct ReportFiles<'a> {
    dir: &'a Path,
    written: Vec<String>,
}

impl<'a> ReportFiles<'a> {
    fn create(dir: &'a Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        Ok(ReportFiles {
            dir,
            written: Vec::new(),
        })
    }

    fn put(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        write_atomic(&self.dir.join(name), bytes)?;
        self.written.push(name.to_string());
        Ok(())
    }
}

pub fn write_report(
    dir: &Path,
    r: &SweepResult,
    extra: serde_json::Value,
    notes: &[String],
    mm_per_px: Option<f64>,
) -> Result<Vec<String>> {
    let mut files = ReportFiles::create(dir)?;

    files.put(
        "sweep.csv",
        sweep_csv(std::slice::from_ref(r), mm_per_px).as_bytes(),
    )?;
    files.put("fits.csv", fits_csv(std::slice::from_ref(r)).as_bytes())?;

    // fidelity.csv: every pyramid variant × enhancement × tracker; fidelity_alpha.csv per α;
    // gabor_levels.csv: the Gabor model of each variant's levels.
    let mut s = String::from(
        "variant,bank,depth,pad,octaves,levels,grid_h,grid_w,denoise,tracker,psi,r2,psi_self,abs_psi_minus_1,role\n",
    );
    for v in &r.fidelity {
        for f in &v.fits {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                v.label,
                v.pyramid.kind.name(),
                v.pyramid.depth,
                v.pyramid.pad.mode.name(),
                v.octaves,
                v.levels,
                v.grid.0,
                v.grid.1,
                f.denoise,
                f.tracker,
                f.psi,
                f.r2,
                f.psi_self,
                (f.psi - 1.0).abs(),
                f.role
            );
        }
    }
    files.put("fidelity.csv", s.as_bytes())?;
    let mut s = String::from("variant,alpha,denoise,tracker,p2p_px,expected_px,ratio\n");
    for v in &r.fidelity {
        for x in &v.rows {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{}",
                v.label,
                x.alpha,
                x.denoise,
                x.tracker,
                x.p2p_px,
                x.expected_px,
                x.p2p_px / x.expected_px
            );
        }
    }
    files.put("fidelity_alpha.csv", s.as_bytes())?;
    let mut s = String::from("variant,level,omega0_cpp,sigma_px,shift_px,l1_relative\n");
    for v in &r.fidelity {
        for l in &v.gabor {
            for (d, e) in &l.errors {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{}",
                    v.label, l.level, l.omega0_cpp, l.sigma_px, d, e
                );
            }
        }
    }
    files.put("gabor_levels.csv", s.as_bytes())?;

    // summary.json
    let mut summary = serde_json::to_value(r).expect("serialisable");
    if let (Some(obj), serde_json::Value::Object(more)) = (summary.as_object_mut(), extra) {
        for (k, v) in more {
            obj.insert(k, v);
        }
    }
    files.put(
        "summary.json",
        serde_json::to_string_pretty(&summary)
            .expect("serialisable")
            .as_bytes(),
    )?;

    {
        // Measured / expected vs α: one series per variant and tracker (no enhancement, or the
        // first enhancement swept).
        let d0 = r
            .rows
            .first()
            .map(|x| x.denoise.clone())
            .unwrap_or_default();
        let trackers: Vec<String> = {
            let mut t: Vec<String> = r.rows.iter().map(|x| x.tracker.clone()).collect();
            t.sort();
            t.dedup();
            t
        };
        let mut series = vec![Series::new(
            "faithful (1)",
            r.alphas.clone(),
            vec![1.0; r.alphas.len()],
            Style::Dashed,
        )
        .with_look(REFERENCE_LOOK)];
        for (k, v) in r.fidelity.iter().enumerate() {
            for t in &trackers {
                let (x, y): (Vec<f64>, Vec<f64>) = v
                    .rows
                    .iter()
                    .filter(|x| &x.tracker == t && x.denoise == d0 && x.alpha > 0.0)
                    .map(|x| (x.alpha, x.p2p_px / x.expected_px))
                    .unzip();
                if !x.is_empty() {
                    series.push(
                        Series::new(format!("{}, {t}", v.label), x, y, Style::LinePoints)
                            .with_look(variant_look(k, t)),
                    );
                }
            }
        }
        let path = dir.join("fidelity.png");
        plots::line_plot(
            &path,
            &format!("Measured / expected magnified motion ({d0}) per pyramid"),
            "magnification factor α",
            "measured / expected",
            &series,
        )
        .map_err(|e| plot_err(&path, e))?;
        files.written.push("fidelity.png".into());
    }
    // Plots.
    let combos = combos(&r.rows);
    let by = |d: &str, t: &str, f: &dyn Fn(&SweepRow) -> f64| -> (Vec<f64>, Vec<f64>) {
        r.rows
            .iter()
            .filter(|x| x.denoise == d && x.tracker == t)
            .map(|x| (x.alpha, f(x)))
            .unzip()
    };
    let theory = alpha_series(&r.rows, &|x| x.expected_px, true).swap_remove(0);
    let mut plot = |name: &str,
                    title: &str,
                    y: &str,
                    f: &dyn Fn(&SweepRow) -> f64,
                    with_theory: bool|
     -> Result<()> {
        let series = alpha_series(&r.rows, f, with_theory);
        let path = dir.join(name);
        plots::line_plot(&path, title, "magnification factor α", y, &series)
            .map_err(|e| plot_err(&path, e))?;
        files.written.push(name.to_string());
        Ok(())
    };
    plot(
        "p2p_vs_alpha.png",
        "Peak-to-peak of magnified motion (Figs. 11b/15b)",
        "peak-to-peak (px)",
        &|x| x.p2p_px,
        true,
    )?;
    plot(
        "error_vs_alpha.png",
        "Error against Eq. 21 (Eq. 22; Figs. 12/16a)",
        "error (%)",
        &|x| x.error_pct,
        false,
    )?;
    plot(
        "trac_vs_alpha.png",
        "TRAC of tracked vs ideal history (Eq. 23; Fig. 16b)",
        "TRAC",
        &|x| x.trac,
        false,
    )?;
    // Scaled magnitudes and their absolute error (Figs. 13-14 / 18-19).
    let psi_of = |d: &str, t: &str| {
        r.fits
            .iter()
            .find(|f| f.denoise == d && f.tracker == t)
            .map(|f| f.psi)
            .unwrap_or(f64::NAN)
    };
    {
        let mut scaled = vec![theory.clone()];
        let mut abs_err = Vec::new();
        for (d, t) in &combos {
            let psi = psi_of(d, t);
            let (x, yv) = by(d, t, &|x| x.p2p_px);
            let (_, expected) = by(d, t, &|x| x.expected_px);
            let sc = metrics::scaled_magnitudes(psi, &yv);
            let err: Vec<f64> = sc
                .iter()
                .zip(&expected)
                .map(|(v, e)| (v - e).abs())
                .collect();
            scaled.push(
                Series::new(series_key(d, t), x.clone(), sc, Style::LinePoints)
                    .with_look(look_of(d, t)),
            );
            abs_err.push(
                Series::new(series_key(d, t), x, err, Style::LinePoints).with_look(look_of(d, t)),
            );
        }
        let p1 = dir.join("scaled_vs_alpha.png");
        plots::line_plot(
            &p1,
            "Scaled magnitudes ψ·ϕ (Figs. 13/18)",
            "magnification factor α",
            "ψ · peak-to-peak (px)",
            &scaled,
        )
        .map_err(|e| plot_err(&p1, e))?;
        files.written.push("scaled_vs_alpha.png".into());
        let p2 = dir.join("scaled_abs_error.png");
        plots::line_plot(
            &p2,
            "Absolute error of scaled magnitudes (Figs. 14/19)",
            "magnification factor α",
            "|ψ·ϕ − δ'(1+α)| (px)",
            &abs_err,
        )
        .map_err(|e| plot_err(&p2, e))?;
        files.written.push("scaled_abs_error.png".into());
    }
    // α indices for the figure triple: 0, α_max/2, α_max (nearest in the sweep).
    let nearest = |target: f64| {
        r.alphas
            .iter()
            .enumerate()
            .min_by(|a, b| {
                (a.1 - target)
                    .abs()
                    .partial_cmp(&(b.1 - target).abs())
                    .unwrap()
            })
            .map(|(i, _)| i)
            .unwrap_or(0)
    };
    let all_alphas = &r.alphas;
    let mut pick = [
        nearest(0.0),
        nearest(r.alpha_max / 2.0),
        nearest(r.alpha_max),
    ];
    // A sweep far below α_max would show its largest α twice: spread the panels over it.
    if pick[1] == pick[2] || pick[1] == pick[0] {
        let n = all_alphas.len();
        pick = [pick[0], n / 2, n - 1];
    }
    // Time history at α_max/2 (Fig. 17): ideal vs tracked (first tracker, no enhancement).
    {
        let a = pick[1];
        let t: Vec<f64> = (0..r.frames).map(|i| i as f64 / r.fps).collect();
        let mut series = vec![Series::new(
            format!("ideal (1+α)·δ(t), α = {}", all_alphas[a]),
            t.clone(),
            r.truth.iter().map(|v| (1.0 + all_alphas[a]) * v).collect(),
            Style::Dashed,
        )
        .with_look(REFERENCE_LOOK)];
        for (ai, d, tr, h) in &r.histories {
            if *ai == a && d == "none" {
                let look = Look {
                    marker: Marker::None,
                    ..look_of(d, tr)
                };
                series.push(
                    Series::new(tr.to_string(), t.clone(), h.clone(), Style::Line).with_look(look),
                );
            }
        }
        let path = dir.join("history_alpha_half_max.png");
        plots::line_plot(
            &path,
            &format!(
                "Ideal vs tracked motion at α = {} ≈ α_max/2 (Fig. 17)",
                all_alphas[a]
            ),
            "time (s)",
            &format!("displacement along {} (px)", r.axis),
            &series,
        )
        .map_err(|e| plot_err(&path, e))?;
        files.written.push("history_alpha_half_max.png".into());
    }
    // Frames at α = 0, α_max/2, α_max (Figs. 11a/15a).
    if r.peak_frames.iter().all(|f| !f.is_empty()) {
        let panels: Vec<(String, Vec<f32>, usize, usize)> = pick
            .iter()
            .map(|&a| {
                (
                    format!("α = {}", all_alphas[a]),
                    r.peak_frames[a].clone(),
                    r.width,
                    r.height,
                )
            })
            .collect();
        let path = dir.join("frames.png");
        plots::image_row(
            &path,
            "Magnified frames at the largest displacement (Figs. 11a/15a)",
            &panels,
            0.0,
            1.0,
        )
        .map_err(|e| plot_err(&path, e))?;
        files.written.push("frames.png".into());
    }
    // Spatiotemporal slices and their power spectra (Figs. 7-8) with ΔE.
    let mut delta_e = Vec::new();
    {
        let mut sl = Vec::new();
        let mut sp = Vec::new();
        let mut ref_spec = None;
        for &a in &pick {
            let rows = &r.slices[a];
            let data: Vec<f64> = rows.iter().flatten().map(|&v| v as f64).collect();
            let arr = metrics::spectrum::Array2 {
                rows: rows.len(),
                cols: r.width,
                data: data.clone(),
            };
            let ps = metrics::power_spectrum(&arr);
            if ref_spec.is_none() {
                ref_spec = Some(ps.clone());
            }
            let de = metrics::delta_e(&ps, ref_spec.as_ref().expect("reference spectrum"))
                .unwrap_or(f64::NAN);
            delta_e.push((all_alphas[a], de));
            sl.push((format!("α = {}", all_alphas[a]), data, r.width, rows.len()));
            sp.push((
                format!("α = {}, ΔE = {de:.3}", all_alphas[a]),
                ps.data.clone(),
                ps.cols,
                ps.rows,
            ));
        }
        let p1 = dir.join("slices.png");
        plots::heatmap_row_labeled(
            &p1,
            "Spatiotemporal slices through the ROI centre row (Fig. 7)",
            &sl,
            "x (px)",
            "frame",
            false,
            "intensity",
        )
        .map_err(|e| plot_err(&p1, e))?;
        files.written.push("slices.png".into());
        let p2 = dir.join("slice_spectra.png");
        plots::heatmap_row_labeled(
            &p2,
            "Power spectra of the slices (Fig. 8)",
            &sp,
            "spatial frequency bin",
            "temporal frequency bin",
            true,
            "log10 power",
        )
        .map_err(|e| plot_err(&p2, e))?;
        files.written.push("slice_spectra.png".into());
    }

    // report.md
    let md = report_markdown(r, notes, &delta_e);
    files.put("report.md", md.as_bytes())?;
    // The same report as one self-contained page (figures embedded).
    let html = crate::html::markdown_page("phasemag sweep report", &md, dir)?;
    files.put("report.html", html.as_bytes())?;
    Ok(files.written)
}

/// How the main pyramid's bands were cropped in the spectrum, for the report.
fn crops_note(one_sided_levels: usize) -> String {
    match one_sided_levels {
        0 => "symmetric about DC on every level (the reference method's)".into(),
        1 => "one-sided on the largest level (the bounding box of each band's own support), \
              symmetric about DC below; `--crops symmetric` runs the reference method's"
            .into(),
        n => format!(
            "one-sided on the {n} largest levels (the bounding boxes of the bands' own \
             supports), symmetric about DC below; `--crops symmetric` runs the reference \
             method's"
        ),
    }
}

fn report_markdown(r: &SweepResult, notes: &[String], delta_e: &[(f64, f64)]) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "# phasemag α-sweep report\n");
    let _ = writeln!(
        m,
        "{} magnification; {} frames of {}×{} px at {} fps; ROI x={}, y={}, w={}, h={} px; motion axis {}.\n",
        method_title(&r.magnification),
        r.frames, r.width, r.height, r.fps, r.roi.x, r.roi.y, r.roi.w, r.roi.h, r.axis
    );
    for n in notes {
        let _ = writeln!(m, "- {n}");
    }
    let _ = writeln!(
        m,
        "- δ' = {:.4} px, from {}. Phase-based tracking of the unmagnified recording gives δ' = {:.4} px ({:+.2} %).",
        r.delta_p2p_px,
        r.delta_source,
        r.delta_phase_px,
        100.0 * (r.delta_phase_px / r.delta_p2p_px - 1.0)
    );
    let _ = writeln!(
        m,
        "- In-band part of the motion ({}–{} Hz, the part that is magnified): δ'_band = {:.4} px ({:.1} % of δ'). Expected magnified motion = peak-to-peak of δ(t) + α·δ_band(t) (Eq. 21 when all motion is in band); ψ = δ'_band / slope.",
        r.band_hz.0,
        r.band_hz.1,
        r.delta_inband_px,
        100.0 * r.delta_inband_px / r.delta_p2p_px
    );
    let _ = writeln!(
        m,
        "- Bound (Eq. 19) with λ' = {} px: α < {:.2}; α_max (Eq. 20, ε = {}) = {:.2}.",
        r.wavelength_px, r.alpha_bound, r.epsilon, r.alpha_max
    );
    // The Lagrangian field has its own pyramid: crops are the Eulerian magnifier's.
    if let (Some(v), false) = (r.fidelity.first(), r.magnification == "lagrangian") {
        let _ = writeln!(m, "- Band crops: {}.", crops_note(v.one_sided_levels));
    }
    let _ = writeln!(
        m,
        "- Wall time: magnify {:.0} s, denoise {:.0} s, track {:.0} s, total {:.0} s.\n",
        r.seconds.magnify, r.seconds.denoise, r.seconds.track, r.seconds.total
    );
    let _ = writeln!(m, "## Scaling factors (Table 2 layout)\n");
    let _ = writeln!(
        m,
        "| tracking | denoise | ψ (ours) | R² (ours) | ψ (paper) | R² (paper) |"
    );
    let _ = writeln!(m, "|---|---|---|---|---|---|");
    for f in &r.fits {
        let paper = PAPER_TABLE2
            .iter()
            .find(|p| p.0 == f.denoise && p.1 == f.tracker)
            .map(|p| (format!("{:.3}", p.2), format!("{:.4}", p.3)))
            .unwrap_or(("—".into(), "—".into()));
        let role = if super::sweep::tracker_role(&f.tracker) == "independent" {
            ""
        } else {
            " (consistency check)"
        };
        let _ = writeln!(
            m,
            "| {}{role} | {} | {:.3} | {:.4} | {} | {} |",
            f.tracker, f.denoise, f.psi, f.r2, paper.0, paper.1
        );
    }
    let _ = writeln!(
        m,
        "\nThe phase-based tracker is a consistency check, not a measurement of fidelity: it \
         decomposes the magnified video with the same kind of pyramid and reads back the phase \
         shift the magnifier applied. Fidelity is judged by the independent trackers (centroid, \
         KLT); fits.csv says which is which (column `role`)."
    );
    if let Some(f) = r
        .fits
        .iter()
        .filter(|f| f.denoise == "none")
        .min_by(|a, b| (a.psi - 1.0).abs().total_cmp(&(b.psi - 1.0).abs()))
    {
        let _ = writeln!(
            m,
            "\nSelf-calibration: without truth, δ'_band from phase-based tracking of the unmagnified \
             recording ({:.4} px against {:.4} px) gives ψ_self = {:.3} for {} (truth-based ψ = \
             {:.3}, difference {:+.3}); fits.csv lists ψ_self for every combination.",
            r.delta_phase_inband_px,
            r.delta_inband_px,
            f.psi_self,
            f.tracker,
            f.psi,
            f.psi_self - f.psi
        );
    }

    let _ = writeln!(m, "\n## Figures\n");
    for (f, cap) in [
        (
            "p2p_vs_alpha.png",
            "Peak-to-peak vs α with Eq. 21 (Figs. 11b/15b)",
        ),
        ("error_vs_alpha.png", "Error vs α (Figs. 12/16a)"),
        ("scaled_vs_alpha.png", "Scaled magnitudes (Figs. 13/18)"),
        (
            "scaled_abs_error.png",
            "Absolute error of scaled magnitudes (Figs. 14/19)",
        ),
        ("trac_vs_alpha.png", "TRAC vs α (Fig. 16b)"),
        (
            "history_alpha_half_max.png",
            "Ideal vs tracked history at α_max/2 (Fig. 17)",
        ),
        (
            "frames.png",
            "Frames at α = 0, α_max/2, α_max (Figs. 11a/15a)",
        ),
        ("fidelity.png", "Measured / expected vs α per pyramid"),
        ("slices.png", "Spatiotemporal slices (Fig. 7)"),
        ("slice_spectra.png", "Their power spectra (Fig. 8)"),
    ] {
        let _ = writeln!(m, "![{cap}]({f})\n");
    }
    let _ = writeln!(m, "## Findings (generated from the numbers above)\n");
    let _ = writeln!(m, "{}\n", findings(r));
    if !r.fidelity.is_empty() {
        m.push_str(&fidelity_markdown(r));
    }
    if !r.failures.is_empty() {
        let _ = writeln!(m, "Trackers that could not run:\n");
        for f in &r.failures {
            let _ = writeln!(m, "- {f}");
        }
        m.push('\n');
    }
    let _ = writeln!(
        m,
        "\n## Per-α results\n\n<details><summary>{} rows: every α, enhancement and tracker \
         (also in sweep.csv)</summary>\n",
        r.rows.len()
    );
    let _ = writeln!(
        m,
        "| α | denoise | tracker | p2p (px) | expected (px) | error (%) | TRAC |"
    );
    let _ = writeln!(m, "|---|---|---|---|---|---|---|");
    for x in &r.rows {
        let _ = writeln!(
            m,
            "| {} | {} | {} | {:.3} | {:.3} | {:.2} | {:.4} |",
            x.alpha, x.denoise, x.tracker, x.p2p_px, x.expected_px, x.error_pct, x.trac
        );
    }
    let _ = writeln!(m, "\n</details>");
    let _ = writeln!(
        m,
        "\nΔE of the slice power spectra against α = 0 (Fig. 8): {}\n",
        delta_e
            .iter()
            .map(|(a, e)| format!("α = {a}: {e:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    m
}

fn fidelity_markdown(r: &SweepResult) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "\n## Fidelity by pyramid (bank, depth, padding)\n");
    let _ = writeln!(
        m,
        "ψ = 1 means the magnified motion measures exactly (1+α)·δ'. Ratios are measured / \
         expected at each α > 0.\n"
    );
    let alphas: Vec<f64> = r.alphas.iter().cloned().filter(|a| *a > 0.0).collect();
    let _ = write!(
        m,
        "| pyramid | octaves | grid | denoise | tracker | ψ | R² | ψ_self | \\|ψ−1\\| |"
    );
    for a in &alphas {
        let _ = write!(m, " α={a} |");
    }
    m.push('\n');
    let _ = write!(m, "|---|---|---|---|---|---|---|---|---|");
    for _ in &alphas {
        m.push_str("---|");
    }
    m.push('\n');
    for v in &r.fidelity {
        for f in &v.fits {
            let _ = write!(
                m,
                "| {} | {} | {}×{} | {} | {} | {:.3} | {:.4} | {:.3} | {:.3} |",
                v.label,
                v.octaves,
                v.grid.1,
                v.grid.0,
                f.denoise,
                f.tracker,
                f.psi,
                f.r2,
                f.psi_self,
                (f.psi - 1.0).abs()
            );
            for a in &alphas {
                let ratio = v
                    .rows
                    .iter()
                    .find(|x| x.alpha == *a && x.denoise == f.denoise && x.tracker == f.tracker)
                    .map(|x| format!("{:.3}", x.p2p_px / x.expected_px))
                    .unwrap_or_else(|| "—".into());
                let _ = write!(m, " {ratio} |");
            }
            m.push('\n');
        }
    }
    let best = r
        .fidelity
        .iter()
        .flat_map(|v| v.fits.iter().map(move |f| (v, f)))
        .filter(|(_, f)| f.r2.is_finite())
        .filter(|(_, f)| super::sweep::tracker_role(&f.tracker) == "independent")
        .min_by(|a, b| (a.1.psi - 1.0).abs().total_cmp(&(b.1.psi - 1.0).abs()));
    if let Some((v, f)) = best {
        let _ = writeln!(
            m,
            "\nClosest to faithful by an independent tracker: {} with {} / {}: ψ = {:.3} (|ψ−1| = {:.3}), R² = {:.4} \
             (paper, KLT: ψ = 1.104, R² = 0.9987).\n",
            v.label,
            f.denoise,
            f.tracker,
            f.psi,
            (f.psi - 1.0).abs(),
            f.r2
        );
    }
    let _ = writeln!(
        m,
        "Analytic Gabor-shift error (Eq. 7) per level, relative to the envelope's L1 mass, at the \
         magnified half amplitude (1+α)·δ'/2 of the smallest and largest α (gabor_levels.csv \
         has every α):\n"
    );
    let _ = writeln!(
        m,
        "| pyramid | level | ω₀ (cycles/px) | λ (px) | σ (px) | L1 (α min) | L1 (α max) |"
    );
    let _ = writeln!(m, "|---|---|---|---|---|---|---|");
    for v in &r.fidelity {
        for l in &v.gabor {
            let first = l.errors.first().map(|e| e.1).unwrap_or(f64::NAN);
            let last = l.errors.last().map(|e| e.1).unwrap_or(f64::NAN);
            let _ = writeln!(
                m,
                "| {} | {} | {:.4} | {:.1} | {:.2} | {:.3} | {:.3} |",
                v.label,
                l.level,
                l.omega0_cpp,
                1.0 / l.omega0_cpp,
                l.sigma_px,
                first,
                last
            );
        }
    }
    m
}

/// How far magnified motion measures from (1+α)·δ' for a scaling factor ψ (slope = δ'/ψ): "short"
/// for ψ > 1, "long" for ψ < 1, "within 0.5 %" when it rounds to zero (never "-0 %").
fn shortfall(psi: f64) -> String {
    let pct = 100.0 * (1.0 - 1.0 / psi);
    if !pct.is_finite() {
        "how far magnified motion is from (1+α)·δ' is not defined here".to_string()
    } else if pct.abs() < 0.5 {
        "magnified motion measures within 0.5 % of (1+α)·δ' on average over the sweep".to_string()
    } else {
        format!(
            "magnified motion measures {:.0} % {} (1+α)·δ' on average over the sweep",
            pct.abs(),
            if pct > 0.0 { "short of" } else { "beyond" }
        )
    }
}

fn fit<'a>(r: &'a SweepResult, d: &str, t: &str) -> Option<&'a super::sweep::FitRow> {
    r.fits.iter().find(|f| f.denoise == d && f.tracker == t)
}

/// One paragraph on whether the paper's findings hold, from the numbers.
pub fn findings(r: &SweepResult) -> String {
    let mut out = Vec::new();
    let dev = |f: &super::sweep::FitRow| (f.psi - 1.0).abs();
    if let Some(raw) = fit(r, "none", "centroid") {
        for d in ["wiener", "tvd"] {
            if let Some(e) = fit(r, d, "centroid") {
                out.push(if dev(e) < dev(raw) {
                    format!(
                        "{d} enhancement helps centroid tracking here (|ψ−1| {:.3} vs {:.3} raw), as the paper found",
                        dev(e),
                        dev(raw)
                    )
                } else {
                    format!(
                        "{d} enhancement does not help centroid tracking here (|ψ−1| {:.3} vs {:.3} raw), unlike the paper",
                        dev(e),
                        dev(raw)
                    )
                });
            }
        }
        if let Some(k) = fit(r, "none", "klt") {
            out.push(if dev(k) < dev(raw) {
                format!(
                    "KLT beats the raw centroid (ψ {:.3}, R² {:.4} vs ψ {:.3}, R² {:.4}), as in the paper",
                    k.psi, k.r2, raw.psi, raw.r2
                )
            } else {
                format!(
                    "KLT does not beat the raw centroid here (ψ {:.3} vs {:.3}), unlike the paper",
                    k.psi, raw.psi
                )
            });
        }
    }
    if let Some(ph) = fit(r, "none", "phase") {
        out.push(format!(
            "phase-based tracking of the magnified video gives ψ {:.3}, R² {:.4} (a consistency \
             check of the magnifier, not a fidelity measurement: it reads back the phase shift \
             the magnifier applied)",
            ph.psi, ph.r2
        ));
    }
    // Error growth toward α_max, per combination: compare the error at the smallest and the
    // largest α > 0.
    let mut grows = 0;
    let mut total = 0;
    for f in &r.fits {
        let rows: Vec<_> = r
            .rows
            .iter()
            .filter(|x| x.denoise == f.denoise && x.tracker == f.tracker && x.alpha > 0.0)
            .collect();
        if rows.len() >= 2 {
            total += 1;
            if rows.last().map(|x| x.error_pct) > rows.first().map(|x| x.error_pct) {
                grows += 1;
            }
        }
    }
    if total > 0 {
        out.push(format!(
            "the error grows from the smallest to the largest α in {grows} of {total} tracker/denoise combinations{}",
            if 2 * grows > total { ", as the paper found" } else { ", which does not support the paper's finding" }
        ));
    }
    let best = r
        .fits
        .iter()
        .filter(|f| super::sweep::tracker_role(&f.tracker) == "independent" && f.psi.is_finite())
        .min_by(|a, b| {
            dev(a)
                .partial_cmp(&dev(b))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
    if let Some(b) = best {
        out.push(format!(
            "by independent trackers the combination closest to faithful magnification is {} with {} (ψ {:.3}, R² {:.4}); {}",
            b.tracker,
            b.denoise,
            b.psi,
            b.r2,
            shortfall(b.psi)
        ));
    }
    if let Some(f) = &r.field_spread {
        out.push(field_spread_text(f));
    }
    let mut s = out.join("; ");
    if let Some(c) = s.get_mut(0..1) {
        c.make_ascii_uppercase();
    }
    s.push('.');
    s
}

/// What the Lagrangian field's motion spread over the ROI says (a clause of the findings).
fn field_spread_text(f: &crate::lagrangian::SpreadSummary) -> String {
    format!(
        "the displacement field over the ROI has a median motion spread of {:.3} px over {} frames, and {} of its {} measured nodes spread over {:.2} px (their windows hold more than one motion, at a motion boundary or an occlusion, or noise: the field there is least to be trusted)",
        f.median_px, f.frames, f.over, f.nodes, f.limit_px
    )
}

fn method_title(m: &str) -> &'static str {
    match m {
        "lagrangian" => "Lagrangian (displacement field, content moved by α·u_band)",
        _ => "Eulerian (sub-band phase, the paper's)",
    }
}

/// Measured / expected peak-to-peak of a row (NaN when nothing was expected).
fn ratio(x: &super::sweep::SweepRow) -> f64 {
    if x.expected_px > 0.0 {
        x.p2p_px / x.expected_px
    } else {
        f64::NAN
    }
}

/// The comparison of several magnification methods over the same sweep: `sweep.csv` and
/// `fits.csv` with every method's rows, `summary.json`, and `report.md` / `report.html` that
/// put the methods side by side (tables, the peak frames and the spatiotemporal slices) and say
/// which is faithful by the independent trackers and where each breaks. Each method's full
/// report is in the folder named after it.
pub fn write_comparison(
    dir: &Path,
    results: &[SweepResult],
    extra: serde_json::Value,
    notes: &[String],
    mm_per_px: Option<f64>,
) -> Result<Vec<String>> {
    let mut files = ReportFiles::create(dir)?;
    files.put("sweep.csv", sweep_csv(results, mm_per_px).as_bytes())?;
    files.put("fits.csv", fits_csv(results).as_bytes())?;
    let summary = serde_json::json!({
        "methods": results.iter().map(|r| serde_json::json!({
            "magnification": r.magnification,
            "fits": r.fits,
            "rows": r.rows,
            "failures": r.failures,
            "seconds": r.seconds,
        })).collect::<Vec<_>>(),
        "delta_p2p_px": results[0].delta_p2p_px,
        "delta_inband_px": results[0].delta_inband_px,
        "alpha_bound": results[0].alpha_bound,
        "alpha_max": results[0].alpha_max,
        "alphas": results[0].alphas,
        "extra": extra,
    });
    files.put(
        "summary.json",
        serde_json::to_string_pretty(&summary)
            .unwrap_or_default()
            .as_bytes(),
    )?;
    // Measured / expected against α for every method and tracker in one figure.
    {
        let alphas = &results[0].alphas;
        let mut series = vec![Series::new(
            "faithful (1)",
            alphas.clone(),
            vec![1.0; alphas.len()],
            Style::Dashed,
        )
        .with_look(REFERENCE_LOOK)];
        for (k, r) in results.iter().enumerate() {
            for t in r
                .fits
                .iter()
                .filter(|f| f.denoise == "none")
                .map(|f| &f.tracker)
            {
                let (x, y): (Vec<f64>, Vec<f64>) = r
                    .rows
                    .iter()
                    .filter(|x| &x.tracker == t && x.denoise == "none" && x.alpha > 0.0)
                    .map(|x| (x.alpha, ratio(x)))
                    .unzip();
                series.push(
                    Series::new(format!("{}, {t}", r.magnification), x, y, Style::LinePoints)
                        .with_look(variant_look(k, t)),
                );
            }
        }
        let path = dir.join("fidelity_methods.png");
        plots::line_plot(
            &path,
            "Measured / expected magnified motion per method (no enhancement)",
            "magnification factor α",
            "measured / expected",
            &series,
        )
        .map_err(|e| plot_err(&path, e))?;
        files.written.push("fidelity_methods.png".into());
    }
    let md = comparison_markdown(results, notes);
    files.put("report.md", md.as_bytes())?;
    let names: Vec<&str> = results.iter().map(|r| r.magnification.as_str()).collect();
    let html = crate::html::markdown_page(
        &format!("phasemag sweep: {}", names.join(" and ")),
        &md,
        dir,
    )?;
    files.put("report.html", html.as_bytes())?;
    Ok(files.written)
}

fn comparison_markdown(results: &[SweepResult], notes: &[String]) -> String {
    let r0 = &results[0];
    let mut m = String::new();
    let _ = writeln!(m, "# phasemag α-sweep: magnification methods compared\n");
    let _ = writeln!(
        m,
        "{} frames of {}×{} px at {} fps; ROI x={}, y={}, w={}, h={} px; motion axis {}; band {}–{} Hz.\n",
        r0.frames, r0.width, r0.height, r0.fps, r0.roi.x, r0.roi.y, r0.roi.w, r0.roi.h, r0.axis,
        r0.band_hz.0, r0.band_hz.1
    );
    for n in notes {
        let _ = writeln!(m, "- {n}");
    }
    let _ = writeln!(
        m,
        "- δ' = {:.4} px ({}), in band δ'_band = {:.4} px; expected magnified motion = peak-to-peak of δ(t) + α·δ_band(t); ψ = δ'_band / slope (1 = faithful).",
        r0.delta_p2p_px, r0.delta_source, r0.delta_inband_px
    );
    let _ = writeln!(
        m,
        "- Eq. 19 bound for the Eulerian method (λ' = {} px): α < {:.2}; α_max (Eq. 20) = {:.2}.",
        r0.wavelength_px, r0.alpha_bound, r0.alpha_max
    );
    for r in results {
        let _ = writeln!(
            m,
            "- {}: full report in [{}/report.html]({}/report.html); wall time {:.0} s.",
            method_title(&r.magnification),
            r.magnification,
            r.magnification,
            r.seconds.total
        );
    }
    let _ = writeln!(m, "\n## Findings\n\n{}\n", comparison_findings(results));
    let _ = writeln!(
        m,
        "![Measured / expected magnified motion against α, per method and tracker](fidelity_methods.png)\n"
    );
    let _ = writeln!(m, "## Scaling factors by method\n");
    let _ = writeln!(m, "| method | tracking | denoise | ψ | R² | role |");
    let _ = writeln!(m, "|---|---|---|---|---|---|");
    for r in results {
        for f in &r.fits {
            let _ = writeln!(
                m,
                "| {} | {} | {} | {:.3} | {:.4} | {} |",
                r.magnification, f.tracker, f.denoise, f.psi, f.r2, f.role
            );
        }
    }
    let _ = writeln!(m, "\n## Measured / expected at each α (no enhancement)\n");
    let mut cols: Vec<(String, String)> = Vec::new();
    for r in results {
        for f in r.fits.iter().filter(|f| f.denoise == "none") {
            cols.push((r.magnification.clone(), f.tracker.clone()));
        }
    }
    let _ = write!(m, "| α |");
    for (meth, t) in &cols {
        let _ = write!(m, " {meth} {t} |");
    }
    let _ = writeln!(m);
    let _ = writeln!(m, "|---|{}", "---|".repeat(cols.len()));
    for &a in &r0.alphas {
        if a == 0.0 {
            continue;
        }
        let _ = write!(m, "| {a} |");
        for (meth, t) in &cols {
            let v = results
                .iter()
                .filter(|r| &r.magnification == meth)
                .flat_map(|r| &r.rows)
                .find(|x| x.alpha == a && x.denoise == "none" && &x.tracker == t)
                .map(ratio);
            match v {
                Some(v) => {
                    let _ = write!(m, " {v:.3} |");
                }
                None => {
                    let _ = write!(m, " – |");
                }
            }
        }
        let _ = writeln!(m);
    }
    if results.len() >= 2 {
        let _ = writeln!(
            m,
            "\n## Agreement between the methods\n\nTRAC (Eq. 23) between the tracked histories of {} and {} at each α (no enhancement): 1 = the same motion, shape and phase.\n\n<details><summary>Per α and tracker</summary>\n",
            results[0].magnification, results[1].magnification
        );
        let _ = writeln!(m, "| α | tracker | TRAC |\n|---|---|---|");
        for (a, d, t, h0) in &results[0].histories {
            if d != "none" || results[0].alphas[*a] == 0.0 {
                continue;
            }
            if let Some((_, _, _, h1)) = results[1]
                .histories
                .iter()
                .find(|x| x.0 == *a && &x.1 == d && &x.2 == t)
            {
                if let Ok(v) = crate::metrics::trac(h0, h1) {
                    let _ = writeln!(m, "| {} | {t} | {v:.4} |", results[0].alphas[*a]);
                }
            }
        }
        let _ = writeln!(m, "\n</details>");
    }
    let _ = writeln!(m, "\n## Side by side\n");
    let _ = writeln!(
        m,
        "Magnified frames at the truth's peak (Fig. 9 layout) and spatiotemporal slices through the ROI's middle row (Fig. 7), per method.\n"
    );
    let _ = write!(m, "|");
    for r in results {
        let _ = write!(m, " {} |", r.magnification);
    }
    let _ = writeln!(m, "\n|{}", "---|".repeat(results.len()));
    for fig in ["frames.png", "slices.png"] {
        let _ = write!(m, "|");
        for r in results {
            let _ = write!(
                m,
                " ![{} {fig}]({}/{fig}) |",
                r.magnification, r.magnification
            );
        }
        let _ = writeln!(m);
    }
    m
}

/// Which method is faithful by the independent trackers, and where each breaks.
fn comparison_findings(results: &[SweepResult]) -> String {
    let mut out = Vec::new();
    let dev = |f: &super::sweep::FitRow| (f.psi - 1.0).abs();
    let mut best: Vec<(String, f64, String)> = Vec::new();
    for r in results {
        let ind: Vec<_> = r
            .fits
            .iter()
            .filter(|f| f.role == "independent" && f.denoise == "none" && f.psi.is_finite())
            .collect();
        if let Some(f) = &r.field_spread {
            out.push(format!("{}: {}", r.magnification, field_spread_text(f)));
        }
        if ind.is_empty() {
            continue;
        }
        let worst = ind.iter().map(|f| dev(f)).fold(0.0, f64::max);
        let list: Vec<String> = ind
            .iter()
            .map(|f| format!("{} ψ {:.3} (R² {:.4})", f.tracker, f.psi, f.r2))
            .collect();
        out.push(format!(
            "{}: by independent trackers {}",
            r.magnification,
            list.join(", ")
        ));
        // Where it breaks: the α at which measured / expected leaves ±5 %.
        let mut broken: Vec<String> = Vec::new();
        for f in &ind {
            if let Some(x) = r
                .rows
                .iter()
                .filter(|x| x.denoise == "none" && x.tracker == f.tracker && x.alpha > 0.0)
                .find(|x| ratio(x).is_finite() && (ratio(x) - 1.0).abs() > 0.05)
            {
                broken.push(format!(
                    "{} from α = {} (measured / expected {:.3})",
                    f.tracker,
                    x.alpha,
                    ratio(x)
                ));
            }
        }
        let why = if r.magnification == "lagrangian" {
            "where the displacement field is wrong"
        } else {
            "beyond the Eq. 19 bound, as the sub-band envelopes stay put"
        };
        out.push(if broken.is_empty() {
            format!(
                "{} stays within 5 % of (1+α)·δ'_band at every α of the sweep (it would break {why})",
                r.magnification
            )
        } else {
            format!(
                "{} leaves 5 % of (1+α)·δ'_band {} ({why}; Eq. 19 bound α < {:.2})",
                r.magnification,
                broken.join(", "),
                r.alpha_bound
            )
        });
        best.push((r.magnification.clone(), worst, list.join(", ")));
    }
    if let Some(b) = best
        .iter()
        .min_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal))
    {
        out.push(format!(
            "the faithful method here by independent trackers is {} (largest |ψ − 1| {:.3} over its trackers{})",
            b.0,
            b.1,
            best.iter()
                .filter(|x| x.0 != b.0)
                .map(|x| format!("; {} {:.3}", x.0, x.1))
                .collect::<String>()
        ));
    }
    // One bullet per finding, each a sentence.
    out.iter()
        .map(|f| {
            let mut f = f.clone();
            if let Some(c) = f.get_mut(0..1) {
                c.make_ascii_uppercase();
            }
            format!("- {f}.")
        })
        .collect::<Vec<_>>()
        .join("\n")
}
