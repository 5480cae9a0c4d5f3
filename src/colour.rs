//! RGB ↔ YIQ (NTSC). Magnification runs on Y; I and Q of each frame are kept.

/// RGB → YIQ matrix (rows Y, I, Q).
pub const RGB_TO_YIQ: [[f64; 3]; 3] = [
    [0.299, 0.587, 0.114],
    [0.595716, -0.274453, -0.321263],
    [0.211456, -0.522591, 0.311135],
];

fn inverse(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            let (a, b) = ((j + 1) % 3, (j + 2) % 3);
            let (c, d) = ((i + 1) % 3, (i + 2) % 3);
            *v = (m[a][c] * m[b][d] - m[a][d] * m[b][c]) / det;
        }
    }
    inv
}

/// Split interleaved RGB into Y, I, Q planes.
pub fn rgb_to_yiq(rgb: &[f32]) -> [Vec<f32>; 3] {
    let n = rgb.len() / 3;
    let mut out = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    for (p, px) in rgb.chunks_exact(3).enumerate() {
        for (c, row) in RGB_TO_YIQ.iter().enumerate() {
            out[c][p] =
                (row[0] * px[0] as f64 + row[1] * px[1] as f64 + row[2] * px[2] as f64) as f32;
        }
    }
    out
}

/// Recombine Y, I, Q planes into interleaved RGB (exact inverse of [`rgb_to_yiq`]).
pub fn yiq_to_rgb(y: &[f32], i: &[f32], q: &[f32]) -> Vec<f32> {
    let m = inverse(RGB_TO_YIQ);
    let mut out = Vec::with_capacity(y.len() * 3);
    for p in 0..y.len() {
        let v = [y[p] as f64, i[p] as f64, q[p] as f64];
        for row in &m {
            out.push((row[0] * v[0] + row[1] * v[1] + row[2] * v[2]) as f32);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let rgb = [0.1f32, 0.5, 0.9, 1.0, 0.0, 0.3];
        let [y, i, q] = rgb_to_yiq(&rgb);
        let back = yiq_to_rgb(&y, &i, &q);
        for (a, b) in rgb.iter().zip(&back) {
            assert!((a - b).abs() < 1e-6);
        }
        // grey stays grey: I = Q = 0
        let [_, i, q] = rgb_to_yiq(&[0.4, 0.4, 0.4]);
        assert!(i[0].abs() < 1e-6 && q[0].abs() < 1e-6);
    }
}
