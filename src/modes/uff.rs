//! Universal File Format (UFF) writers for modal tools, and a `.npy` writer.
//!
//! Datasets follow the I-DEAS/SDRC layout that pyuff, MEscope and most modal software read:
//! 2411 (nodes, double precision), 58 (function at a nodal DOF: ASCII, or 58b with the
//! ordinates in binary, little-endian IEEE 754, for long records), 55 (data at nodes: complex
//! mode shapes, analysis type 3 with the eigenvalue `λ = −ζω + iω√(1−ζ²)`, rad/s). Nodes are the
//! measured points numbered from 1 (`point + 1`); direction 1 is +x (right), 2 is +y (down in
//! the image).

use std::fmt::Write as _;

use rustfft::num_complex::Complex;

/// A node of the geometry.
#[derive(Clone, Copy, Debug)]
pub struct Node {
    /// Node label (≥ 1).
    pub id: usize,
    /// Coordinates (px, or mm with a calibration).
    pub x: f64,
    /// Second coordinate.
    pub y: f64,
}

/// Dataset 2411 for `nodes`.
pub fn dataset_2411(nodes: &[Node]) -> String {
    let mut s = format!("{:6}\n{:6}{:74}\n", -1, 2411, "");
    for n in nodes {
        let _ = writeln!(s, "{:10}{:10}{:10}{:10}", n.id, 1, 1, 11);
        let _ = writeln!(
            s,
            "{:25}{:25}{:25}",
            e(n.x, 16, 25),
            e(n.y, 16, 25),
            e(0.0, 16, 25)
        );
    }
    s.push_str("    -1\n");
    s
}

/// Fortran-style `E` formatting with `digits` after the point, right-aligned in `width`.
fn e(v: f64, digits: usize, width: usize) -> String {
    let s = format!("{v:.digits$e}");
    // Rust writes `1.5e-3`; Fortran `1.5E-03`.
    let (m, x) = s.split_once('e').unwrap_or((&s, "0"));
    let exp: i32 = x.parse().unwrap_or(0);
    let t = format!("{m}E{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs());
    format!("{t:>width$}")
}

/// What a dataset 58 record describes.
#[derive(Clone, Debug)]
pub struct Function<'a> {
    /// 1 time response, 2 auto spectrum.
    pub func_type: u32,
    /// Response node and direction (1 = x, 2 = y).
    pub node: usize,
    /// Direction.
    pub dir: u32,
    /// First abscissa value (s or Hz) and its increment.
    pub x0: f64,
    /// Increment.
    pub dx: f64,
    /// Abscissa: 17 time, 18 frequency.
    pub abscissa_type: u32,
    /// Abscissa label and unit.
    pub abscissa: (&'a str, &'a str),
    /// Ordinate: 8 displacement (1 unknown).
    pub ordinate_type: u32,
    /// Ordinate label and unit.
    pub ordinate: (&'a str, &'a str),
    /// Ordinates.
    pub data: &'a [f64],
    /// Description (record 1).
    pub id1: &'a str,
}

fn header_58(f: &Function, n: usize, binary: Option<usize>, ord_type: u32) -> String {
    let mut s = format!("{:6}\n", -1);
    match binary {
        Some(bytes) => {
            let _ = writeln!(
                s,
                "{:6}b{:6}{:6}{:12}{:12}{:6}{:6}{:12}{:12}",
                58, 1, 2, 11, bytes, 0, 0, 0, 0
            );
        }
        None => {
            let _ = writeln!(s, "{:6}{:74}", 58, "");
        }
    }
    let _ = writeln!(s, "{:<80}", f.id1);
    for id in ["NONE", "NONE", "NONE", "NONE"] {
        let _ = writeln!(s, "{id:<80}");
    }
    let _ = writeln!(
        s,
        "{:5}{:10}{:5}{:10} {:<10}{:10}{:4} {:<10}{:10}{:4}",
        f.func_type, 0, 0, 0, "NONE", f.node, f.dir, "NONE", 0, 0
    );
    let _ = writeln!(
        s,
        "{:10}{:10}{:10}{}{}{}",
        ord_type,
        n,
        1,
        e(f.x0, 5, 13),
        e(f.dx, 5, 13),
        e(0.0, 5, 13)
    );
    let len_exp = |t: u32| if t == 8 { 1 } else { 0 };
    let _ = writeln!(
        s,
        "{:10}{:5}{:5}{:5} {:<20} {:<20}",
        f.abscissa_type, 0, 0, 0, f.abscissa.0, f.abscissa.1
    );
    let _ = writeln!(
        s,
        "{:10}{:5}{:5}{:5} {:<20} {:<20}",
        f.ordinate_type,
        len_exp(f.ordinate_type),
        0,
        0,
        f.ordinate.0,
        f.ordinate.1
    );
    for _ in 0..2 {
        let _ = writeln!(
            s,
            "{:10}{:5}{:5}{:5} {:<20} {:<20}",
            0, 0, 0, 0, "NONE", "NONE"
        );
    }
    s
}

/// Dataset 58 in ASCII (real double precision, even abscissa, `4E20.12`).
pub fn dataset_58(f: &Function) -> String {
    let mut s = header_58(f, f.data.len(), None, 4);
    for chunk in f.data.chunks(4) {
        for v in chunk {
            s.push_str(&e(*v, 11, 20));
        }
        s.push('\n');
    }
    s.push_str("    -1\n");
    s
}

/// Dataset 58b: the header in ASCII, the ordinates as little-endian `f32` (real single
/// precision), for long time records.
pub fn dataset_58b(out: &mut impl std::io::Write, f: &Function) -> std::io::Result<()> {
    out.write_all(header_58b(f, f.data.len()).as_bytes())?;
    let mut buf = Vec::with_capacity(f.data.len() * 4);
    for v in f.data {
        buf.extend_from_slice(&(*v as f32).to_le_bytes());
    }
    out.write_all(&buf)?;
    out.write_all(END_58B)
}

/// The ASCII header of a dataset 58b record of `n` ordinates (`f.data` is not read): what
/// precedes the `4 n` bytes of data, so that records can be laid out before their data exist.
pub fn header_58b(f: &Function, n: usize) -> String {
    header_58(f, n, Some(n * 4), 2)
}

/// What follows a dataset 58b record's data.
pub const END_58B: &[u8] = b"    -1\n";

/// A mode for dataset 55.
#[derive(Clone, Debug)]
pub struct ModeShape<'a> {
    /// Mode number (1-based).
    pub mode: usize,
    /// Natural frequency, Hz.
    pub frequency_hz: f64,
    /// Damping ratio.
    pub damping: f64,
    /// Node labels.
    pub nodes: &'a [usize],
    /// Complex x and y components per node.
    pub shape: &'a [[Complex<f64>; 2]],
}

/// Dataset 55: a complex mode shape (analysis type 3, displacement, 3 DOF per node).
pub fn dataset_55(m: &ModeShape) -> String {
    let mut s = format!("{:6}\n{:6}{:74}\n", -1, 55, "");
    let _ = writeln!(s, "{:<80}", format!("phasemag mode {}", m.mode));
    let _ = writeln!(
        s,
        "{:<80}",
        format!("{:.6} Hz, damping {:.6}", m.frequency_hz, m.damping)
    );
    for id in ["NONE", "NONE", "NONE"] {
        let _ = writeln!(s, "{id:<80}");
    }
    let _ = writeln!(s, "{:10}{:10}{:10}{:10}{:10}{:10}", 1, 3, 2, 8, 5, 3);
    let _ = writeln!(s, "{:10}{:10}{:10}{:10}", 2, 6, 1, m.mode);
    let w = 2.0 * std::f64::consts::PI * m.frequency_hz;
    let z = m.damping.clamp(0.0, 0.999_999);
    let eig = Complex::new(-z * w, w * (1.0 - z * z).sqrt());
    let _ = writeln!(
        s,
        "{}{}{}{}{}{}",
        e(eig.re, 5, 13),
        e(eig.im, 5, 13),
        e(0.0, 5, 13),
        e(0.0, 5, 13),
        e(0.0, 5, 13),
        e(0.0, 5, 13)
    );
    for (id, c) in m.nodes.iter().zip(m.shape) {
        let _ = writeln!(s, "{id:10}");
        let _ = writeln!(
            s,
            "{}{}{}{}{}{}",
            e(c[0].re, 5, 13),
            e(c[0].im, 5, 13),
            e(c[1].re, 5, 13),
            e(c[1].im, 5, 13),
            e(0.0, 5, 13),
            e(0.0, 5, 13)
        );
    }
    s.push_str("    -1\n");
    s
}

/// The header of a version 1.0 `.npy` file holding little-endian `f32` of `shape`, C order,
/// padded so the data starts at a multiple of 64 bytes.
pub fn npy_header(shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let tuple = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {tuple}, }}");
    let total = 10 + dict.len() + 1;
    let pad = (64 - total % 64) % 64;
    dict.push_str(&" ".repeat(pad));
    dict.push('\n');
    let mut h = Vec::with_capacity(10 + dict.len());
    h.extend_from_slice(b"\x93NUMPY\x01\x00");
    h.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    h
}
