//! Renders every kind of plot and checks the PNGs decode, have the expected
//! size and are not blank. Set `PLOTS_SAMPLE_DIR` to keep the images.

use std::collections::HashSet;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use phasemag::study::plots::*;

fn out_dir() -> (Option<tempfile::TempDir>, PathBuf) {
    match std::env::var_os("PLOTS_SAMPLE_DIR") {
        Some(d) => {
            let p = PathBuf::from(d);
            std::fs::create_dir_all(&p).unwrap();
            (None, p)
        }
        None => {
            let t = tempfile::tempdir().unwrap();
            let p = t.path().to_path_buf();
            (Some(t), p)
        }
    }
}

fn load(path: &Path) -> image::RgbImage {
    assert!(path.exists(), "{} missing", path.display());
    image::open(path).expect("decodes").to_rgb8()
}

fn distinct_colours(img: &image::RgbImage) -> usize {
    img.pixels().map(|p| p.0).collect::<HashSet<_>>().len()
}

/// A synthetic frame: a bright square on a gradient with a dark disc.
fn frame(w: usize, h: usize, shift: f64) -> Vec<f32> {
    let mut v = vec![0.0f32; w * h];
    for r in 0..h {
        for c in 0..w {
            let x = c as f64 - shift;
            let mut g = 0.2 + 0.3 * c as f64 / w as f64;
            if (x - w as f64 * 0.5).abs() < w as f64 * 0.2
                && (r as f64 - h as f64 * 0.5).abs() < h as f64 * 0.2
            {
                g = 0.95;
            }
            let (dx, dy) = (x - w as f64 * 0.5, r as f64 - h as f64 * 0.5);
            if (dx * dx + dy * dy).sqrt() < w as f64 * 0.08 {
                g = 0.05;
            }
            v[r * w + c] = g as f32;
        }
    }
    v
}

/// A spatiotemporal slice: an edge oscillating sinusoidally (rows = time).
fn slice(w: usize, t: usize, amp: f64) -> Vec<f64> {
    let mut v = vec![0.0; w * t];
    for r in 0..t {
        let pos = w as f64 * 0.5 + amp * (2.0 * PI * r as f64 / 40.0).sin();
        for c in 0..w {
            v[r * w + c] = 1.0 / (1.0 + (-(c as f64 - pos) / 2.0).exp());
        }
    }
    v
}

/// A fake power spectrum with a central peak and side lobes, zeros included.
fn spectrum(w: usize, h: usize, lobe: f64) -> Vec<f64> {
    let mut v = vec![0.0; w * h];
    for r in 0..h {
        for c in 0..w {
            let (x, y) = (c as f64 - w as f64 / 2.0, r as f64 - h as f64 / 2.0);
            let main = 1e6 * (-(x * x + y * y) / 20.0).exp();
            let side = lobe * (-((x.abs() - 20.0).powi(2) + y * y) / 8.0).exp();
            v[r * w + c] = main + side + 1.0 / (1.0 + x * x);
        }
    }
    v[0] = 0.0;
    v
}

#[test]
fn line_plot_renders_with_legend_and_nan() {
    let (_t, dir) = out_dir();
    let alpha: Vec<f64> = (0..=20).map(|i| i as f64 * 2.5).collect();
    let theory: Vec<f64> = alpha.iter().map(|a| 0.5 * (1.0 + a)).collect();
    let mut klt: Vec<f64> = alpha
        .iter()
        .map(|a| 0.5 * (1.0 + a) * (1.0 - a / 120.0))
        .collect();
    klt[7] = f64::NAN;
    let centroid: Vec<f64> = alpha.iter().map(|a| 0.5 * (1.0 + 0.8 * a)).collect();
    let mut ncc: Vec<f64> = alpha
        .iter()
        .map(|a| 0.5 * (1.0 + 0.9 * a) + 0.3 * (a * 0.7).sin())
        .collect();
    ncc[3] = f64::INFINITY;
    let series = vec![
        Series::new(
            "theoretical, Eq. (21)",
            alpha.clone(),
            theory,
            Style::Dashed,
        ),
        Series::new("KLT", alpha.clone(), klt, Style::LinePoints),
        Series::new("centroid", alpha.clone(), centroid, Style::Line),
        Series::new("NCC template", alpha, ncc, Style::Points),
    ];
    let p = dir.join("line_plot.png");
    line_plot(
        &p,
        "Peak-to-peak displacement vs magnification (synthetic)",
        "magnification factor α [-]",
        "peak-to-peak displacement [px]",
        &series,
    )
    .unwrap();
    let img = load(&p);
    assert_eq!(img.dimensions(), DEFAULT_SIZE);
    assert!(distinct_colours(&img) > 3);
    // Non-white pixels inside the plot area (centre region).
    let inner = (300..600)
        .flat_map(|x| (200..400).map(move |y| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0 != [255, 255, 255])
        .count();
    assert!(
        inner > 100,
        "plot area looks blank ({inner} non-white pixels)"
    );
    // Series colours present (blue of series 0, vermillion of series 1).
    assert!(img.pixels().any(|p| p.0 == [0, 114, 178]));
    assert!(img.pixels().any(|p| p.0 == [213, 94, 0]));
}

#[test]
fn line_plot_single_series_and_sized() {
    let (_t, dir) = out_dir();
    let t: Vec<f64> = (0..500).map(|i| i as f64 / 100.0).collect();
    let y: Vec<f64> = t
        .iter()
        .map(|t| 1.2e-4 * (2.0 * PI * 2.0 * t).sin())
        .collect();
    let p = dir.join("line_single.png");
    line_plot_sized(
        &p,
        (700, 450),
        "LVDT displacement",
        "time [s]",
        "displacement [m]",
        &[Series::new("LVDT", t, y, Style::Line)],
    )
    .unwrap();
    let img = load(&p);
    assert_eq!(img.dimensions(), (700, 450));
    assert!(distinct_colours(&img) > 3);
}

#[test]
fn line_plot_errors() {
    let (_t, dir) = out_dir();
    let p = dir.join("never.png");
    assert!(line_plot(&p, "t", "x", "y", &[]).is_err());
    let bad = Series::new("a", vec![1.0, 2.0], vec![1.0], Style::Line);
    assert!(line_plot(&p, "t", "x", "y", &[bad]).is_err());
    let nan = Series::new("a", vec![f64::NAN], vec![1.0], Style::Line);
    assert!(line_plot(&p, "t", "x", "y", &[nan]).is_err());
    // A single finite point (degenerate ranges) still works.
    let one = Series::new("a", vec![3.0], vec![3.0], Style::Points);
    line_plot(&dir.join("one_point.png"), "t", "x", "y", &[one]).unwrap();
    assert!(!p.exists());
}

#[test]
fn grey_image_renders_and_downscales() {
    let (_t, dir) = out_dir();
    // Large frame: downscaled to fit.
    let (w, h) = (1920, 1080);
    let p = dir.join("grey_large.png");
    grey_image(&p, "Frame 0 (1920×1080)", &frame(w, h, 0.0), w, h, 0.0, 1.0).unwrap();
    let img = load(&p);
    assert!(
        img.width() <= 1100 && img.height() <= 900,
        "{:?}",
        img.dimensions()
    );
    assert!(distinct_colours(&img) > 3);
    // Small frame: enlarged by an integer factor.
    let (w, h) = (64, 48);
    let p = dir.join("grey_small.png");
    grey_image(&p, "Synthetic ROI", &frame(w, h, 0.0), w, h, 0.0, 1.0).unwrap();
    let img = load(&p);
    assert!(img.width() >= 600, "{:?}", img.dimensions());
    // Pure white and pure black appear (square / disc mapped through lo..hi).
    let cols: HashSet<_> = img.pixels().map(|p| p.0).collect();
    assert!(cols.len() > 3);
    assert!(cols.contains(&[13, 13, 13]) || cols.contains(&[12, 12, 12]));
    assert!(grey_image(&p, "bad", &[0.0; 5], 2, 2, 0.0, 1.0).is_err());
}

#[test]
fn image_row_renders() {
    let (_t, dir) = out_dir();
    let (w, h) = (400, 400);
    let panels = vec![
        ("α = 0".to_string(), frame(w, h, 0.0), w, h),
        ("α = α_max/2 = 12.5".to_string(), frame(w, h, 6.0), w, h),
        ("α = α_max = 25".to_string(), frame(w, h, 12.0), w, h),
    ];
    let p = dir.join("image_row.png");
    image_row(&p, "Magnified frames (synthetic ROI)", &panels, 0.0, 1.0).unwrap();
    let img = load(&p);
    assert!(
        img.width() > 3 * 400 && img.height() > 400,
        "{:?}",
        img.dimensions()
    );
    assert!(distinct_colours(&img) > 3);
    assert!(image_row(&p, "t", &[], 0.0, 1.0).is_err());
}

#[test]
fn heatmap_renders() {
    let (_t, dir) = out_dir();
    let (w, t) = (200, 300);
    let p = dir.join("heatmap.png");
    heatmap(
        &p,
        "Spatiotemporal slice, α = 10",
        "x [px]",
        "frame [-]",
        &slice(w, t, 8.0),
        w,
        t,
        false,
        "intensity [-]",
    )
    .unwrap();
    let img = load(&p);
    assert_eq!(img.dimensions(), HEATMAP_SIZE);
    assert!(distinct_colours(&img) > 20);
    // Viridis extremes present (dark purple and yellow).
    let cols: HashSet<_> = img.pixels().map(|p| p.0).collect();
    assert!(cols.contains(&[68, 1, 84]) && cols.contains(&[253, 231, 37]));

    let (w, h) = (128, 96);
    let p = dir.join("heatmap_log_extent.png");
    heatmap_extent(
        &p,
        "Power spectrum of slice",
        "spatial frequency [cycles/px]",
        "temporal frequency [Hz]",
        &spectrum(w, h, 1e3),
        w,
        h,
        [-0.5, 0.5, 15.0, -15.0],
        true,
        "log10 power [-]",
    )
    .unwrap();
    let img = load(&p);
    assert_eq!(img.dimensions(), HEATMAP_SIZE);
    assert!(distinct_colours(&img) > 20);
    assert!(heatmap(&p, "t", "x", "y", &[1.0; 3], 2, 2, false, "v").is_err());
    assert!(heatmap(&p, "t", "x", "y", &[f64::NAN; 4], 2, 2, false, "v").is_err());
}

#[test]
fn heatmap_row_renders() {
    let (_t, dir) = out_dir();
    let (w, h) = (128, 96);
    let panels: Vec<(String, Vec<f64>, usize, usize)> = [(0.0, 1e4), (12.5, 1e3), (25.0, 1e2)]
        .iter()
        .map(|&(a, lobe)| (format!("α = {a}"), spectrum(w, h, lobe), w, h))
        .collect();
    let p = dir.join("heatmap_row.png");
    heatmap_row(
        &p,
        "FFT of spatiotemporal slices",
        &panels,
        "k_x [bin]",
        "ω [bin]",
        true,
    )
    .unwrap();
    let img = load(&p);
    assert!(img.width() >= 3 * 400, "{:?}", img.dimensions());
    assert!(distinct_colours(&img) > 20);

    let slices: Vec<(String, Vec<f64>, usize, usize)> = [0.0, 5.0, 10.0]
        .iter()
        .map(|&a| (format!("α = {a}"), slice(160, 240, 1.0 + a), 160, 240))
        .collect();
    let p = dir.join("heatmap_row_slices.png");
    heatmap_row_labeled(
        &p,
        "Spatiotemporal slices",
        &slices,
        "x [px]",
        "frame [-]",
        false,
        "intensity [-]",
    )
    .unwrap();
    assert!(distinct_colours(&load(&p)) > 20);
}

/// Issue 38.3: the sweep's α figures colour the tracker and mark the enhancement: every
/// series' (colour, marker, line) differs, "expected" is black and dashed, and a tracker keeps
/// its colour (an enhancement its marker and line) across series. Read from the code that
/// builds the figure's series (`alpha_series`) and the looks `line_plot` draws them with.
#[test]
fn sweep_figures_give_every_series_its_own_look() {
    use phasemag::study::report::{alpha_series, REFERENCE_LOOK};
    use phasemag::study::sweep::SweepRow;
    let mut rows = Vec::new();
    for denoise in ["none", "wiener", "tvd"] {
        for tracker in ["centroid", "centroid-weighted", "klt", "phase"] {
            for alpha in [0.0, 4.0, 8.0] {
                rows.push(SweepRow {
                    magnification: "eulerian".into(),
                    alpha,
                    denoise: denoise.into(),
                    tracker: tracker.into(),
                    p2p_px: 1.0 + alpha,
                    expected_px: 1.0 + alpha,
                    error_pct: 0.0,
                    trac: 1.0,
                });
            }
        }
    }
    let series = alpha_series(&rows, &|x| x.p2p_px, true);
    assert_eq!(series.len(), 13);
    let drawn = looks(&series);
    let unique: HashSet<_> = drawn.iter().collect();
    assert_eq!(unique.len(), drawn.len(), "{drawn:?}");
    assert_eq!(series[0].name, "expected (Eq. 21)");
    assert_eq!(drawn[0], REFERENCE_LOOK);
    assert_eq!((drawn[0].colour, drawn[0].line), ([0, 0, 0], Line::Dashed));
    assert!(drawn[1..].iter().all(|l| l.colour != [0, 0, 0]));
    for (s, l) in series.iter().zip(&drawn).skip(1) {
        let (tracker, denoise) = s.name.split_once(", ").unwrap();
        for (s2, l2) in series.iter().zip(&drawn).skip(1) {
            let (t2, d2) = s2.name.split_once(", ").unwrap();
            assert_eq!(
                tracker == t2,
                l.colour == l2.colour,
                "{} / {}",
                s.name,
                s2.name
            );
            assert_eq!(
                denoise == d2,
                (l.marker, l.line) == (l2.marker, l2.line),
                "{} / {}",
                s.name,
                s2.name
            );
        }
    }
    // The figure draws (nine series of the beam's report and more) and a repeated look is
    // refused rather than drawn.
    let (_keep, dir) = out_dir();
    let path = dir.join("p2p_looks.png");
    line_plot(&path, "p2p", "α", "px", &series).unwrap();
    assert!(distinct_colours(&load(&path)) > 5);
    let twice = [series[1].clone(), series[1].clone()];
    let err = line_plot(&dir.join("twice.png"), "t", "x", "y", &twice).unwrap_err();
    assert!(err.contains("drawn alike"), "{err}");
    // Defaults never repeat either, past the palette's length.
    let many: Vec<Series> = (0..20)
        .map(|i| {
            Series::new(
                format!("s{i}"),
                vec![0.0, 1.0],
                vec![i as f64; 2],
                Style::Line,
            )
        })
        .collect();
    let l = looks(&many);
    assert_eq!(l.iter().collect::<HashSet<_>>().len(), 20);
}
