//! Self-contained PNG plotting helpers for the study report.
//!
//! Everything here takes plain slices / `Vec`s and writes one PNG file; no
//! project type is involved and every error is reported as a `String`.
//!
//! Rendering uses [`plotters`] with its bitmap backend drawing into an RGB
//! buffer, which is then encoded as PNG with the `image` crate. Text is drawn
//! with the pure-Rust `ab_glyph` rasteriser from an embedded copy of DejaVu
//! Sans (`assets/DejaVuSans.ttf`, licence in `assets/DejaVuSans-LICENSE.txt`),
//! so no system font, fontconfig or freetype is needed at run time.
//!
//! Provided plots:
//! * [`line_plot`] / [`line_plot_sized`]: x–y series (lines, points, dashed);
//! * [`grey_image`]: one greyscale image (e.g. a video frame) with pixel axes;
//! * [`image_row`]: several greyscale images side by side (Fig. 11a style);
//! * [`heatmap`] / [`heatmap_extent`]: a 2-D array as a viridis colour map with
//!   a colour bar (spatiotemporal slices and their spectra, Figs. 7-8);
//! * [`heatmap_row`] / [`heatmap_row_labeled`]: several heatmaps side by side
//!   sharing one colour scale.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{register_font, FontStyle};

/// The embedded font (DejaVu Sans, Bitstream Vera licence).
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
/// Family name under which the embedded font is registered.
pub(crate) const FONT: &str = "sans-serif";

/// Default canvas size of [`line_plot`], in pixels.
pub const DEFAULT_SIZE: (u32, u32) = (900, 600);
/// Canvas size of [`heatmap`] / [`heatmap_extent`], in pixels.
pub const HEATMAP_SIZE: (u32, u32) = (900, 600);

const TITLE_PX: u32 = 26;
const PANEL_TITLE_PX: u32 = 19;
const DESC_PX: u32 = 19;
const TICK_PX: u32 = 15;
const LEGEND_PX: u32 = 16;

/// Largest displayed width of a single greyscale image, in pixels.
const IMG_MAX_W: usize = 900;
/// Largest displayed height of a single greyscale image, in pixels.
const IMG_MAX_H: usize = 700;
/// Largest displayed side of one panel of [`image_row`], in pixels.
const ROW_PANEL_MAX: usize = 420;
/// Width of one panel of [`heatmap_row`], in pixels.
const HEAT_PANEL_W: u32 = 440;
/// Height of [`heatmap_row`] canvases, in pixels.
const HEAT_ROW_H: u32 = 560;
/// Width of the colour-bar column, in pixels.
const COLORBAR_W: u32 = 140;

/// Colour shown for NaN / infinite cells in images and heatmaps.
const NAN_RGB: [u8; 3] = [255, 0, 255];

/// Okabe–Ito colour-blind-safe palette (yellow left out: too pale on white).
const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(0, 0, 0),       // black
];

/// Viridis control points at 0, 1/8, ..., 1 (matplotlib values, rounded).
const VIRIDIS: [[f64; 3]; 9] = [
    [68.0, 1.0, 84.0],
    [71.0, 44.0, 122.0],
    [59.0, 81.0, 139.0],
    [44.0, 113.0, 142.0],
    [33.0, 144.0, 141.0],
    [39.0, 173.0, 129.0],
    [92.0, 200.0, 99.0],
    [170.0, 220.0, 50.0],
    [253.0, 231.0, 37.0],
];

/// How a [`Series`] is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Solid line through the points.
    Line,
    /// Filled circle markers only.
    Points,
    /// Solid line plus circle markers.
    LinePoints,
    /// Dashed line (e.g. a theoretical / reference curve).
    Dashed,
}

/// A marker drawn at each point of a [`Series`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Marker {
    /// No marker.
    None,
    /// A filled circle.
    Circle,
    /// A filled square.
    Square,
    /// A filled triangle, point up.
    Triangle,
    /// A filled diamond.
    Diamond,
}

/// The line through the points of a [`Series`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Line {
    /// No line (markers only).
    None,
    /// A solid line.
    Solid,
    /// Long dashes.
    Dashed,
    /// Short dots.
    Dotted,
}

/// How one series is drawn: colour, marker and line. Within one figure every series' look is
/// different ([`looks`]), so each can be told apart in the legend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Look {
    /// sRGB colour.
    pub colour: [u8; 3],
    /// The marker at each point.
    pub marker: Marker,
    /// The line through the points.
    pub line: Line,
}

/// The palette's colours in order ([`PALETTE`]), for callers that colour by category.
pub fn palette(i: usize) -> [u8; 3] {
    let c = PALETTE[i % PALETTE.len()];
    [c.0, c.1, c.2]
}

/// Black, for reference curves (the expected motion, "faithful").
pub const REFERENCE_COLOUR: [u8; 3] = [0, 0, 0];

/// One data series of a [`line_plot`]. Unless it is given a [`Look`], its colour is picked from
/// a colour-blind-friendly palette by its index in the slice passed to the plot, and its
/// marker and line from its [`Style`].
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend entry (the legend is shown when there is more than one series).
    pub name: String,
    /// Abscissae; must have the same length as `y`.
    pub x: Vec<f64>,
    /// Ordinates; NaN / infinite values (in `x` or `y`) are skipped and break
    /// the line.
    pub y: Vec<f64>,
    /// How to draw the series when `look` is not given.
    pub style: Style,
    /// Colour, marker and line chosen by the caller (e.g. colour by tracker, marker by
    /// enhancement); `None` takes the defaults above.
    pub look: Option<Look>,
}

impl Series {
    /// Convenience constructor.
    pub fn new(name: impl Into<String>, x: Vec<f64>, y: Vec<f64>, style: Style) -> Self {
        Self {
            name: name.into(),
            x,
            y,
            style,
            look: None,
        }
    }

    /// The same series drawn with `look`.
    pub fn with_look(self, look: Look) -> Self {
        Self {
            look: Some(look),
            ..self
        }
    }
}

/// The look each of `series` is drawn with, in order: its own [`Look`], or the palette colour of
/// its index with its [`Style`]'s marker and line (past the palette's length the marker changes,
/// so defaults never repeat). A figure whose looks repeat is refused by [`line_plot`].
pub fn looks(series: &[Series]) -> Vec<Look> {
    series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            s.look.unwrap_or_else(|| {
                let (mut marker, line) = match s.style {
                    Style::Line => (Marker::None, Line::Solid),
                    Style::Points => (Marker::Circle, Line::None),
                    Style::LinePoints => (Marker::Circle, Line::Solid),
                    Style::Dashed => (Marker::None, Line::Dashed),
                };
                let round = i / PALETTE.len();
                if round > 0 {
                    marker = [Marker::Square, Marker::Triangle, Marker::Diamond][(round - 1) % 3];
                }
                Look {
                    colour: palette(i),
                    marker,
                    line,
                }
            })
        })
        .collect()
}

/// The outline of `marker` about (0, 0), in pixels (empty for [`Marker::None`]).
fn marker_shape(marker: Marker) -> Vec<(i32, i32)> {
    match marker {
        Marker::None => vec![],
        Marker::Circle => (0..12)
            .map(|k| {
                let t = k as f64 * std::f64::consts::TAU / 12.0;
                (
                    (4.5 * t.cos()).round() as i32,
                    (4.5 * t.sin()).round() as i32,
                )
            })
            .collect(),
        Marker::Square => vec![(-4, -4), (4, -4), (4, 4), (-4, 4)],
        Marker::Triangle => vec![(0, -6), (5, 4), (-5, 4)],
        Marker::Diamond => vec![(0, -6), (5, 0), (0, 6), (-5, 0)],
    }
}

// ---------------------------------------------------------------------------
// Shared plumbing
// ---------------------------------------------------------------------------

pub(crate) fn ensure_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            register_font(FONT, FontStyle::Normal, FONT_BYTES)
                .map_err(|_| "plots: the embedded DejaVu Sans font is invalid".to_string())
        })
        .clone()
}

fn perr<E: std::fmt::Debug>(e: E) -> String {
    format!("plots: drawing failed: {e:?}")
}

fn font(px: u32) -> TextStyle<'static> {
    (FONT, px).into_font().color(&BLACK)
}

/// An RGB canvas that plotters draws into and that is then saved as PNG.
struct Canvas {
    w: u32,
    h: u32,
    buf: Vec<u8>,
}

/// Pixel rectangle `(x0, y0, width, height)` of a plotting area.
type PixRect = (i32, i32, usize, usize);

impl Canvas {
    fn new(w: u32, h: u32) -> Result<Self, String> {
        if w < 50 || h < 50 || w > 20_000 || h > 20_000 {
            return Err(format!("plots: unreasonable canvas size {w}x{h}"));
        }
        Ok(Self {
            w,
            h,
            buf: vec![255; w as usize * h as usize * 3],
        })
    }

    /// Copies `rgb` (row-major, `rect.2 * rect.3` pixels) into `rect`.
    fn blit(&mut self, rect: PixRect, rgb: &[[u8; 3]]) {
        let (x0, y0, w, h) = rect;
        for r in 0..h {
            let y = y0 + r as i32;
            if y < 0 || y >= self.h as i32 {
                continue;
            }
            for c in 0..w {
                let x = x0 + c as i32;
                if x < 0 || x >= self.w as i32 {
                    continue;
                }
                let o = (y as usize * self.w as usize + x as usize) * 3;
                self.buf[o..o + 3].copy_from_slice(&rgb[r * w + c]);
            }
        }
    }

    fn save(&self, path: &Path) -> Result<(), String> {
        if let Some(dir) = path.parent() {
            if !dir.as_os_str().is_empty() {
                std::fs::create_dir_all(dir)
                    .map_err(|e| format!("plots: cannot create {}: {e}", dir.display()))?;
            }
        }
        image::save_buffer_with_format(
            path,
            &self.buf,
            self.w,
            self.h,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| format!("plots: cannot write {}: {e}", path.display()))
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Chart2d<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws `text` centred at the top of `area` and returns the area below it.
fn titled<'a>(area: &Area<'a>, text: &str, px: u32) -> Result<Area<'a>, String> {
    let h = (px as f64 * 1.6).round() as u32 + 6;
    let (top, rest) = area.split_vertically(h);
    if !text.is_empty() {
        let (w, _) = top.dim_in_pixel();
        let style = font(px).pos(Pos::new(HPos::Center, VPos::Center));
        top.draw_text(text, &style, (w as i32 / 2, h as i32 / 2 + 2))
            .map_err(perr)?;
    }
    Ok(rest)
}

fn pixel_rect<'a, 'b>(chart: &Chart2d<'a, 'b>) -> PixRect {
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    (
        xr.start,
        yr.start,
        (xr.end - xr.start).max(1) as usize,
        (yr.end - yr.start).max(1) as usize,
    )
}

/// Tick-label formatter suited to a value range.
fn tick_formatter(lo: f64, hi: f64) -> impl Fn(&f64) -> String {
    let span = (hi - lo).abs();
    let mag = lo.abs().max(hi.abs());
    let sci = mag >= 1e5 || (mag > 0.0 && mag < 1e-3) || (span > 0.0 && span < 1e-4 * mag);
    // Roughly 10 ticks over the span.
    let step = if span > 0.0 { span / 10.0 } else { 1.0 };
    let decimals = (-step.log10().floor()).clamp(0.0, 8.0) as usize;
    move |v: &f64| {
        let v = *v;
        if v == 0.0 || v.abs() < span * 1e-9 {
            "0".to_string()
        } else if sci {
            let s = format!("{v:.2e}");
            // "1.50e-4" -> keep, but trim "1.00e3" -> "1e3".
            s.replace(".00e", "e")
        } else {
            let s = format!("{v:.decimals$}");
            // Avoid "-0.0" for tiny negative round-off.
            if s.parse::<f64>() == Ok(0.0) {
                "0".to_string()
            } else {
                s
            }
        }
    }
}

/// Approximate rendered width of `text` at `px` (DejaVu Sans averages ~0.6 em).
fn text_width(text: &str, px: u32) -> u32 {
    (text.chars().count() as f64 * px as f64 * 0.62).ceil() as u32
}

/// Width of a y label area able to hold the tick labels of `lo..hi` and the
/// rotated axis description.
fn y_area_width(lo: f64, hi: f64) -> u32 {
    let f = tick_formatter(lo, hi);
    let mut widest = 0;
    for i in 0..=10 {
        let v = lo + (hi - lo) * i as f64 / 10.0;
        widest = widest.max(text_width(&f(&v), TICK_PX));
    }
    widest + DESC_PX + 30
}

/// Expands a degenerate or empty range and adds a relative margin.
fn padded_range(lo: f64, hi: f64, margin: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (lo, hi);
    if hi <= lo {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.05 };
        lo -= d;
        hi += d;
    }
    let m = (hi - lo) * margin;
    (lo - m, hi + m)
}

// ---------------------------------------------------------------------------
// Resampling and colour maps
// ---------------------------------------------------------------------------

/// 1-D box-filter resampling of `n_in` samples (stride `stride`, start `off`)
/// onto `n_out` samples: each output sample is the coverage-weighted mean of
/// the input samples its footprint overlaps. NaNs are ignored (an output whose
/// footprint holds only NaNs is NaN).
fn resample_1d(src: &[f64], off: usize, stride: usize, n_in: usize, n_out: usize, out: &mut [f64]) {
    let scale = n_in as f64 / n_out as f64;
    for (i, o) in out.iter_mut().enumerate().take(n_out) {
        let a = i as f64 * scale;
        let b = ((i + 1) as f64 * scale).min(n_in as f64);
        let j0 = a.floor() as usize;
        let j1 = (b.ceil() as usize).min(n_in).max(j0 + 1);
        let (mut s, mut ws) = (0.0, 0.0);
        for j in j0..j1 {
            let w = (b.min((j + 1) as f64) - a.max(j as f64)).max(0.0);
            let v = src[off + j * stride];
            if w > 0.0 && v.is_finite() {
                s += w * v;
                ws += w;
            }
        }
        *o = if ws > 0.0 { s / ws } else { f64::NAN };
    }
}

/// Area-averaging resample of a row-major `w x h` array to `ow x oh`.
fn resample(data: &[f64], w: usize, h: usize, ow: usize, oh: usize) -> Vec<f64> {
    if w == ow && h == oh {
        return data.to_vec();
    }
    // Along x for every row.
    let mut tmp = vec![0.0; ow * h];
    for r in 0..h {
        resample_1d(data, r * w, 1, w, ow, &mut tmp[r * ow..(r + 1) * ow]);
    }
    // Along y for every column.
    let mut out = vec![0.0; ow * oh];
    let mut col = vec![0.0; oh];
    for c in 0..ow {
        resample_1d(&tmp, c, ow, h, oh, &mut col);
        for (r, v) in col.iter().enumerate() {
            out[r * ow + c] = *v;
        }
    }
    out
}

/// Viridis-like colour for `t` in `0..=1` (clamped); NaN gives [`NAN_RGB`].
fn viridis(t: f64) -> [u8; 3] {
    if !t.is_finite() {
        return NAN_RGB;
    }
    let t = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let i = (t.floor() as usize).min(VIRIDIS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * f).round().clamp(0.0, 255.0) as u8)
}

fn grey(t: f64) -> [u8; 3] {
    if !t.is_finite() {
        return NAN_RGB;
    }
    let g = (t.clamp(0.0, 1.0) * 255.0).round() as u8;
    [g, g, g]
}

fn normalise(v: f64, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        (v - lo) / (hi - lo)
    } else {
        0.5
    }
}

// ---------------------------------------------------------------------------
// Line plots
// ---------------------------------------------------------------------------

/// Splits a series into runs of consecutive finite points.
fn finite_runs(s: &Series) -> Vec<Vec<(f64, f64)>> {
    let mut runs = vec![];
    let mut cur = vec![];
    for (&x, &y) in s.x.iter().zip(&s.y) {
        if x.is_finite() && y.is_finite() {
            cur.push((x, y));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Picks the legend corner that covers the fewest data points / line samples.
fn legend_corner(
    runs: &[Vec<Vec<(f64, f64)>>],
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    (fw, fh): (f64, f64),
) -> SeriesLabelPosition {
    let mut samples = vec![];
    for series in runs {
        for run in series {
            for (k, &(x, y)) in run.iter().enumerate() {
                let (u, v) = ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0));
                samples.push((u, v));
                if let Some(&(xn, yn)) = run.get(k + 1) {
                    let (un, vn) = ((xn - x0) / (x1 - x0), (yn - y0) / (y1 - y0));
                    for t in 1..16 {
                        let t = t as f64 / 16.0;
                        samples.push((u + (un - u) * t, v + (vn - v) * t));
                    }
                }
            }
        }
    }
    let corners = [
        (SeriesLabelPosition::UpperRight, 1.0 - fw, 1.0 - fh),
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0 - fh),
        (SeriesLabelPosition::LowerRight, 1.0 - fw, 0.0),
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
    ];
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, u0, v0) in corners {
        let n = samples
            .iter()
            .filter(|&&(u, v)| u >= u0 && u <= u0 + fw && v >= v0 && v <= v0 + fh)
            .count();
        if n < best.0 {
            best = (n, pos);
        }
    }
    best.1
}

/// [`line_plot`] on a [`DEFAULT_SIZE`] (900×600) canvas.
///
/// Ranges are automatic with a 5 % margin; NaN / infinite points are skipped
/// (lines are broken there). Errors on an empty series list, mismatched
/// `x`/`y` lengths, or when no series holds a finite point.
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), String> {
    line_plot_sized(path, DEFAULT_SIZE, title, x_label, y_label, series)
}

/// Like [`line_plot`] with an explicit canvas `size` (width, height) in pixels.
pub fn line_plot_sized(
    path: &Path,
    size: (u32, u32),
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), String> {
    line_plot_headroom(path, size, title, x_label, y_label, series, 0.0)
}

/// Like [`line_plot_sized`], with `headroom` (a fraction of the data's y span) added above the
/// data so the legend does not cover peaks that reach every corner.
pub fn line_plot_headroom(
    path: &Path,
    size: (u32, u32),
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    headroom: f64,
) -> Result<(), String> {
    ensure_font()?;
    if series.is_empty() {
        return Err("plots: line_plot needs at least one series".into());
    }
    for s in series {
        if s.x.len() != s.y.len() {
            return Err(format!(
                "plots: series '{}' has {} x values but {} y values",
                s.name,
                s.x.len(),
                s.y.len()
            ));
        }
    }
    let all_looks = looks(series);
    for (i, a) in all_looks.iter().enumerate() {
        if let Some(j) = all_looks[..i].iter().position(|b| b == a) {
            return Err(format!(
                "plots: series '{}' and '{}' would be drawn alike ({a:?})",
                series[j].name, series[i].name
            ));
        }
    }
    let runs: Vec<_> = series.iter().map(finite_runs).collect();
    let pts = || runs.iter().flatten().flatten();
    if pts().next().is_none() {
        return Err("plots: line_plot has no finite data point".into());
    }
    let fold = |f: fn(&(f64, f64)) -> f64| {
        pts()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let (x0, x1) = {
        let (a, b) = fold(|p| p.0);
        padded_range(a, b, 0.05)
    };
    let (y0, y1) = {
        let (a, b) = fold(|p| p.1);
        padded_range(a, b + headroom.max(0.0) * (b - a), 0.05)
    };

    let mut canvas = Canvas::new(size.0, size.1)?;
    {
        let root = BitMapBackend::with_buffer(&mut canvas.buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let body = titled(&root, title, TITLE_PX)?;
        let xfmt = tick_formatter(x0, x1);
        let yfmt = tick_formatter(y0, y1);
        let mut chart = ChartBuilder::on(&body)
            .margin_left(10)
            .margin_right(25)
            .margin_top(8)
            .margin_bottom(10)
            .x_label_area_size(TICK_PX + DESC_PX + 32)
            .y_label_area_size(y_area_width(y0, y1))
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(perr)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .axis_desc_style(font(DESC_PX))
            .label_style(font(TICK_PX))
            .set_all_tick_mark_size(5)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .x_labels(10)
            .y_labels(10)
            .max_light_lines(4)
            .bold_line_style(RGBColor(215, 215, 215))
            .light_line_style(RGBColor(240, 240, 240))
            .axis_style(BLACK.stroke_width(1))
            .draw()
            .map_err(perr)?;

        let with_legend = series.len() > 1;
        for ((s, sruns), look) in series.iter().zip(&runs).zip(&all_looks) {
            let [r, g, b] = look.colour;
            let color = RGBColor(r, g, b);
            let line = color.stroke_width(2);
            let shape = marker_shape(look.marker);
            let mut labelled = !with_legend;
            for run in sruns {
                let pts = run.iter().copied();
                let drawn = match look.line {
                    Line::None => None,
                    Line::Solid => Some(
                        chart
                            .draw_series(LineSeries::new(pts.clone(), line))
                            .map_err(perr)?,
                    ),
                    Line::Dashed => Some(
                        chart
                            .draw_series(DashedLineSeries::new(pts.clone(), 12, 8, line))
                            .map_err(perr)?,
                    ),
                    Line::Dotted => Some(
                        chart
                            .draw_series(DashedLineSeries::new(pts.clone(), 3, 5, line))
                            .map_err(perr)?,
                    ),
                };
                let anno = if shape.is_empty() {
                    drawn
                } else {
                    let marks = pts
                        .map(|p| EmptyElement::at(p) + Polygon::new(shape.clone(), color.filled()));
                    Some(chart.draw_series(marks).map_err(perr)?)
                };
                let Some(anno) = anno else { continue };
                if labelled {
                    continue;
                }
                labelled = true;
                let (kind, shape) = (look.line, shape.clone());
                anno.label(s.name.clone()).legend(move |(x, y)| {
                    // Up to four dashes of the line's pattern, unused ones empty.
                    let dashes: &[(i32, i32)] = match kind {
                        Line::None => &[],
                        Line::Solid => &[(0, 28)],
                        Line::Dashed => &[(0, 10), (16, 28)],
                        Line::Dotted => &[(0, 3), (8, 11), (16, 19), (24, 27)],
                    };
                    let dash = |k: usize| {
                        let pts = dashes.get(k).map_or(vec![], |&(a, b)| vec![(a, 0), (b, 0)]);
                        PathElement::new(pts, line)
                    };
                    let mark: Vec<(i32, i32)> =
                        shape.iter().map(|&(dx, dy)| (dx + 14, dy)).collect();
                    EmptyElement::at((x, y))
                        + Polygon::new(mark, color.filled())
                        + dash(0)
                        + dash(1)
                        + dash(2)
                        + dash(3)
                });
            }
        }

        if with_legend {
            let (_, _, pw, ph) = pixel_rect(&chart);
            let widest = series
                .iter()
                .map(|s| text_width(&s.name, LEGEND_PX))
                .max()
                .unwrap_or(0);
            let fw = (widest as f64 + 70.0) / pw as f64;
            let fh = (series.len() as f64 * (LEGEND_PX as f64 * 1.5) + 20.0) / ph as f64;
            let pos = legend_corner(&runs, (x0, x1), (y0, y1), (fw.min(1.0), fh.min(1.0)));
            chart
                .configure_series_labels()
                .position(pos)
                .margin(12)
                .legend_area_size(34)
                .label_font(font(LEGEND_PX))
                .background_style(WHITE.mix(0.9))
                .border_style(RGBColor(120, 120, 120))
                .draw()
                .map_err(perr)?;
        }
        root.present().map_err(perr)?;
    }
    canvas.save(path)
}

// ---------------------------------------------------------------------------
// Greyscale images
// ---------------------------------------------------------------------------

fn check_image(data_len: usize, w: usize, h: usize, what: &str) -> Result<(), String> {
    if w == 0 || h == 0 {
        return Err(format!("plots: {what}: empty image {w}x{h}"));
    }
    if data_len != w * h {
        return Err(format!(
            "plots: {what}: {data_len} values for a {w}x{h} image (expected {})",
            w * h
        ));
    }
    Ok(())
}

/// Displayed size of a `w x h` image fitted into `max_w x max_h`: area
/// averaging when larger, integer pixel replication when much smaller.
fn display_size(w: usize, h: usize, max_w: usize, max_h: usize) -> (usize, usize) {
    let s = (max_w as f64 / w as f64).min(max_h as f64 / h as f64);
    let s = if s >= 1.0 { s.floor() } else { s };
    (
        ((w as f64 * s).round() as usize).max(1),
        ((h as f64 * s).round() as usize).max(1),
    )
}

/// Layout constants of image panels.
const IMG_MARGIN: u32 = 10;
const IMG_X_AREA: u32 = TICK_PX + DESC_PX + 30;

fn img_y_area(h: usize) -> u32 {
    y_area_width(0.0, h as f64)
}

/// Canvas size for one image panel of displayed size `(dw, dh)`.
fn image_panel_size(dw: usize, dh: usize, h: usize, caption: bool) -> (u32, u32) {
    let cap = if caption {
        (PANEL_TITLE_PX as f64 * 1.6).round() as u32 + 6
    } else {
        0
    };
    (
        dw as u32 + img_y_area(h) + 3 * IMG_MARGIN,
        dh as u32 + IMG_X_AREA + 2 * IMG_MARGIN + cap,
    )
}

/// Draws pixel axes for a `w x h` image on `area`; returns its pixel rectangle.
fn image_axes(area: &Area<'_>, caption: &str, w: usize, h: usize) -> Result<PixRect, String> {
    let area = if caption.is_empty() {
        area.clone()
    } else {
        titled(area, caption, PANEL_TITLE_PX)?
    };
    let fmt = |v: &f64| format!("{}", v.round() as i64);
    let mut chart = ChartBuilder::on(&area)
        .margin(IMG_MARGIN)
        .margin_right(2 * IMG_MARGIN)
        .x_label_area_size(IMG_X_AREA)
        .y_label_area_size(img_y_area(h))
        .build_cartesian_2d(0.0..w as f64, h as f64..0.0)
        .map_err(perr)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x [px]")
        .y_desc("y [px]")
        .axis_desc_style(font(DESC_PX))
        .label_style(font(TICK_PX))
        .set_all_tick_mark_size(5)
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .x_labels(6)
        .y_labels(6)
        .draw()
        .map_err(perr)?;
    Ok(pixel_rect(&chart))
}

fn grey_pixels(data: &[f32], w: usize, h: usize, rect: PixRect, lo: f32, hi: f32) -> Vec<[u8; 3]> {
    let d: Vec<f64> = data.iter().map(|&v| v as f64).collect();
    resample(&d, w, h, rect.2, rect.3)
        .into_iter()
        .map(|v| grey(normalise(v, lo as f64, hi as f64)))
        .collect()
}

/// Renders a greyscale image (row-major `data`, `width x height`, e.g. a video
/// frame) with a title and pixel axes (origin top-left). Values map linearly
/// `lo..hi` → black..white (clamped; NaN / inf shown magenta). Large images
/// are downscaled by area averaging to fit 900×700 px; small ones are enlarged
/// by an integer factor.
pub fn grey_image(
    path: &Path,
    title: &str,
    data: &[f32],
    width: usize,
    height: usize,
    lo: f32,
    hi: f32,
) -> Result<(), String> {
    ensure_font()?;
    check_image(data.len(), width, height, "grey_image")?;
    let (dw, dh) = display_size(width, height, IMG_MAX_W, IMG_MAX_H);
    let (pw, ph) = image_panel_size(dw, dh, height, false);
    let title_h = (TITLE_PX as f64 * 1.6).round() as u32 + 6;
    let cw = pw.max(text_width(title, TITLE_PX) + 40).max(300);
    let size = (cw, ph + title_h);
    let mut canvas = Canvas::new(size.0, size.1)?;
    let rect;
    {
        let root = BitMapBackend::with_buffer(&mut canvas.buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let body = titled(&root, title, TITLE_PX)?;
        // Centre the panel horizontally when the title forced a wider canvas.
        let pad = (cw - pw) / 2;
        let body = body.margin(0, 0, pad, cw - pw - pad);
        rect = image_axes(&body, "", width, height)?;
        root.present().map_err(perr)?;
    }
    let px = grey_pixels(data, width, height, rect, lo, hi);
    canvas.blit(rect, &px);
    canvas.save(path)
}

/// Renders several greyscale images side by side, each with its own caption
/// and pixel axes, all mapped with the same `lo..hi` → black..white scale
/// (Fig. 11a: frames at α = 0, α_max/2, α_max). Each panel is
/// `(caption, row-major data, width, height)` and is fitted into 420×420 px.
pub fn image_row(
    path: &Path,
    title: &str,
    panels: &[(String, Vec<f32>, usize, usize)],
    lo: f32,
    hi: f32,
) -> Result<(), String> {
    ensure_font()?;
    if panels.is_empty() {
        return Err("plots: image_row needs at least one panel".into());
    }
    let mut sizes = vec![];
    for (cap, d, w, h) in panels {
        check_image(d.len(), *w, *h, &format!("image_row panel '{cap}'"))?;
        let (dw, dh) = display_size(*w, *h, ROW_PANEL_MAX, ROW_PANEL_MAX);
        let (pw, ph) = image_panel_size(dw, dh, *h, true);
        let pw = pw.max(text_width(cap, PANEL_TITLE_PX) + 20);
        sizes.push((pw, ph));
    }
    let title_h = (TITLE_PX as f64 * 1.6).round() as u32 + 6;
    let sum_w: u32 = sizes.iter().map(|s| s.0).sum();
    let cw = sum_w.max(text_width(title, TITLE_PX) + 40);
    let ch = sizes.iter().map(|s| s.1).max().unwrap_or(0) + title_h;
    let mut canvas = Canvas::new(cw, ch)?;
    let mut rects = vec![];
    {
        let root = BitMapBackend::with_buffer(&mut canvas.buf, (cw, ch)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let body = titled(&root, title, TITLE_PX)?;
        let lead = (cw - sum_w) / 2;
        let mut rest = body.margin(0, 0, lead, 0);
        for ((cap, _, w, h), (pw, ph)) in panels.iter().zip(&sizes) {
            let (panel, right) = rest.split_horizontally(*pw);
            // Align panels of different heights at the top.
            let (_, full_h) = panel.dim_in_pixel();
            let panel = panel.margin(0, full_h.saturating_sub(*ph), 0, 0);
            rects.push(image_axes(&panel, cap, *w, *h)?);
            rest = right;
        }
        root.present().map_err(perr)?;
    }
    for ((_, d, w, h), rect) in panels.iter().zip(rects) {
        let px = grey_pixels(d, *w, *h, rect, lo, hi);
        canvas.blit(rect, &px);
    }
    canvas.save(path)
}

// ---------------------------------------------------------------------------
// Heatmaps
// ---------------------------------------------------------------------------

/// One heatmap panel for the shared implementation.
struct HeatPanel<'d> {
    caption: &'d str,
    data: &'d [f64],
    w: usize,
    h: usize,
}

/// Values as plotted: `log10(max(v, tiny))` in log mode, where `tiny` is
/// 1e-12 × the largest finite value over all panels (so exact zeros do not
/// swamp the scale); non-finite values stay NaN.
fn transform_values(
    panels: &[HeatPanel<'_>],
    log_scale: bool,
) -> Result<(Vec<Vec<f64>>, f64, f64), String> {
    let tiny = if log_scale {
        let max = panels
            .iter()
            .flat_map(|p| p.data.iter())
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, |a, &v| a.max(v));
        if max > 0.0 {
            (max * 1e-12).max(f64::MIN_POSITIVE)
        } else {
            f64::MIN_POSITIVE
        }
    } else {
        0.0
    };
    let vals: Vec<Vec<f64>> = panels
        .iter()
        .map(|p| {
            p.data
                .iter()
                .map(|&v| {
                    if !v.is_finite() {
                        f64::NAN
                    } else if log_scale {
                        v.max(tiny).log10()
                    } else {
                        v
                    }
                })
                .collect()
        })
        .collect();
    let (lo, hi) = vals
        .iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return Err("plots: heatmap has no finite value".into());
    }
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        padded_range(lo, hi, 0.0)
    };
    Ok((vals, lo, hi))
}

#[allow(clippy::too_many_arguments)]
fn heatmap_impl(
    path: &Path,
    size: (u32, u32),
    title: &str,
    x_label: &str,
    y_label: &str,
    panels: &[HeatPanel<'_>],
    extent: Option<[f64; 4]>,
    log_scale: bool,
    colorbar_label: &str,
) -> Result<(), String> {
    ensure_font()?;
    if panels.is_empty() {
        return Err("plots: heatmap needs at least one panel".into());
    }
    for p in panels {
        check_image(p.data.len(), p.w, p.h, &format!("heatmap '{}'", p.caption))?;
    }
    if let Some(e) = extent {
        if !e.iter().all(|v| v.is_finite()) || e[0] == e[1] || e[2] == e[3] {
            return Err(format!("plots: heatmap: bad extent {e:?}"));
        }
    }
    let (vals, lo, hi) = transform_values(panels, log_scale)?;

    let mut canvas = Canvas::new(size.0, size.1)?;
    let mut rects = vec![];
    {
        let root = BitMapBackend::with_buffer(&mut canvas.buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let body = titled(&root, title, TITLE_PX)?;
        let (bw, _) = body.dim_in_pixel();
        let (main, bar) = body.split_horizontally(bw.saturating_sub(COLORBAR_W));
        let (mw, _) = main.dim_in_pixel();
        let n = panels.len() as u32;
        let mut rest = main;
        for (k, p) in panels.iter().enumerate() {
            let pw = if k as u32 + 1 == n {
                rest.dim_in_pixel().0
            } else {
                mw / n
            };
            let (area, right) = rest.split_horizontally(pw);
            rest = right;
            let area = if p.caption.is_empty() {
                area
            } else {
                titled(&area, p.caption, PANEL_TITLE_PX)?
            };
            let [x0, x1, y0, y1] = extent.unwrap_or([0.0, p.w as f64, 0.0, p.h as f64]);
            let xfmt = tick_formatter(x0, x1);
            let yfmt = tick_formatter(y0, y1);
            let mut chart = ChartBuilder::on(&area)
                .margin(10)
                .margin_right(16)
                .x_label_area_size(TICK_PX + DESC_PX + 30)
                .y_label_area_size(y_area_width(y0.min(y1), y0.max(y1)))
                // First row at the top: y runs from y0 (top) to y1 (bottom).
                .build_cartesian_2d(x0..x1, y1..y0)
                .map_err(perr)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .axis_desc_style(font(DESC_PX))
                .label_style(font(TICK_PX))
                .set_all_tick_mark_size(5)
                .x_label_formatter(&xfmt)
                .y_label_formatter(&yfmt)
                .x_labels(if n > 1 { 5 } else { 8 })
                .y_labels(8)
                .draw()
                .map_err(perr)?;
            rects.push(pixel_rect(&chart));
        }

        // Colour bar: same vertical extent as the first panel's plotting area.
        let (_, by0, _, bh) = rects[0];
        let (_, bar_top) = bar.get_base_pixel();
        let top = (by0 - bar_top).max(0) as u32;
        let (_, bar_h) = bar.dim_in_pixel();
        let bar = bar.margin(top, bar_h.saturating_sub(top + bh as u32), 0, 0);
        let bfmt = tick_formatter(lo, hi);
        // A ~28 px wide bar, then its labels; whatever is left stays blank.
        let cb_area = y_area_width(lo, hi).min(COLORBAR_W - 36);
        let mut cb = ChartBuilder::on(&bar)
            .margin_left(8)
            .margin_right(COLORBAR_W.saturating_sub(8 + 28 + cb_area))
            .right_y_label_area_size(cb_area)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(perr)?;
        // The gradient is drawn before the axis so the tick labels stay on top.
        const LEVELS: usize = 256;
        cb.draw_series((0..LEVELS).map(|i| {
            let (a, b) = (i as f64 / LEVELS as f64, (i + 1) as f64 / LEVELS as f64);
            let [r, g, bl] = viridis((a + b) / 2.0);
            Rectangle::new(
                [(0.0, lo + (hi - lo) * a), (1.0, lo + (hi - lo) * b)],
                RGBColor(r, g, bl).filled(),
            )
        }))
        .map_err(perr)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(colorbar_label)
            .axis_desc_style(font(DESC_PX))
            .label_style(font(TICK_PX))
            .set_all_tick_mark_size(5)
            .y_label_formatter(&bfmt)
            .y_labels(8)
            .draw()
            .map_err(perr)?;
        root.present().map_err(perr)?;
    }
    for ((p, v), rect) in panels.iter().zip(&vals).zip(&rects) {
        let px: Vec<[u8; 3]> = resample(v, p.w, p.h, rect.2, rect.3)
            .into_iter()
            .map(|v| viridis(normalise(v, lo, hi)))
            .collect();
        canvas.blit(*rect, &px);
    }
    canvas.save(path)
}

/// Renders a row-major 2-D array (`height` rows of `width` values; row 0 at
/// the top, e.g. rows = time for a spatiotemporal slice) as a viridis colour
/// map with a colour bar, on a 900×600 canvas. Axes are cell indices
/// (`0..width`, `0..height`). With `log_scale`, `log10(max(v, tiny))` is shown,
/// `tiny` being 1e-12 × the largest value. NaN / inf cells are magenta.
#[allow(clippy::too_many_arguments)]
pub fn heatmap(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    data: &[f64],
    width: usize,
    height: usize,
    log_scale: bool,
    colorbar_label: &str,
) -> Result<(), String> {
    let p = HeatPanel {
        caption: "",
        data,
        w: width,
        h: height,
    };
    heatmap_impl(
        path,
        HEATMAP_SIZE,
        title,
        x_label,
        y_label,
        &[p],
        None,
        log_scale,
        colorbar_label,
    )
}

/// Like [`heatmap`] but with physical axes: `extent = [x_left, x_right,
/// y_top, y_bottom]` are the coordinates of the outer edges of the first /
/// last column and the first (top) / last (bottom) row (e.g. frequency axes of
/// a shifted power spectrum).
#[allow(clippy::too_many_arguments)]
pub fn heatmap_extent(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    data: &[f64],
    width: usize,
    height: usize,
    extent: [f64; 4],
    log_scale: bool,
    colorbar_label: &str,
) -> Result<(), String> {
    let p = HeatPanel {
        caption: "",
        data,
        w: width,
        h: height,
    };
    heatmap_impl(
        path,
        HEATMAP_SIZE,
        title,
        x_label,
        y_label,
        &[p],
        Some(extent),
        log_scale,
        colorbar_label,
    )
}

/// Several heatmaps side by side sharing one colour scale and one colour bar
/// (Figs. 7-8: slices / spectra for increasing α). Each panel is
/// `(caption, row-major data, width, height)`; axes are cell indices. The
/// colour bar is labelled "log10(value)" or "value"; see
/// [`heatmap_row_labeled`] to choose the label.
pub fn heatmap_row(
    path: &Path,
    title: &str,
    panels: &[(String, Vec<f64>, usize, usize)],
    x_label: &str,
    y_label: &str,
    log_scale: bool,
) -> Result<(), String> {
    let label = if log_scale { "log10(value)" } else { "value" };
    heatmap_row_labeled(path, title, panels, x_label, y_label, log_scale, label)
}

/// [`heatmap_row`] with an explicit colour-bar label (include units).
pub fn heatmap_row_labeled(
    path: &Path,
    title: &str,
    panels: &[(String, Vec<f64>, usize, usize)],
    x_label: &str,
    y_label: &str,
    log_scale: bool,
    colorbar_label: &str,
) -> Result<(), String> {
    let hp: Vec<HeatPanel<'_>> = panels
        .iter()
        .map(|(c, d, w, h)| HeatPanel {
            caption: c,
            data: d,
            w: *w,
            h: *h,
        })
        .collect();
    let n = hp.len().max(1) as u32;
    let size = (n * HEAT_PANEL_W + COLORBAR_W, HEAT_ROW_H);
    heatmap_impl(
        path,
        size,
        title,
        x_label,
        y_label,
        &hp,
        None,
        log_scale,
        colorbar_label,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_endpoints() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(f64::NAN), NAN_RGB);
    }

    #[test]
    fn resample_averages_areas() {
        // 4x2 -> 2x1: each output averages a 2x2 block.
        let d = [0.0, 2.0, 4.0, 6.0, 2.0, 4.0, 6.0, 8.0];
        let r = resample(&d, 4, 2, 2, 1);
        assert_eq!(r, vec![2.0, 6.0]);
        // Fractional footprint: 3 -> 2 samples.
        let r = resample(&[0.0, 3.0, 6.0], 3, 1, 2, 1);
        assert!((r[0] - 1.0).abs() < 1e-12 && (r[1] - 5.0).abs() < 1e-12);
        // NaN ignored.
        let r = resample(&[f64::NAN, 4.0], 2, 1, 1, 1);
        assert_eq!(r, vec![4.0]);
    }

    #[test]
    fn tick_formatting() {
        let f = tick_formatter(0.0, 1.0);
        assert_eq!(f(&0.5), "0.5");
        let f = tick_formatter(0.0, 1e6);
        assert_eq!(f(&2e5), "2e5");
        let f = tick_formatter(-10.0, 10.0);
        assert_eq!(f(&-5.0), "-5");
    }
}
