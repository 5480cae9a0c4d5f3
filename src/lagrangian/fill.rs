//! Confidence-weighted filling of a field on a grid: multi-scale normalised convolution
//! (push-pull).
//!
//! Where the image has no structure (a flat interior, a flat background) the phase measures
//! nothing, and those regions can be hundreds of pixels wide, so a normalised convolution with
//! one fixed kernel would either blur the measured field or leave holes. Push-pull is the
//! normalised convolution at every scale at once (Gortler et al. 1996, the Lumigraph's
//! pull-push):
//!
//! * **Push.** Level `k + 1` holds, per node, the mean confidence `C` and the mean
//!   confidence-weighted value `N = mean(c · u)` of its (up to) 2 × 2 children at level `k`,
//!   so `N / C` at level `k` is the normalised convolution of the field with a box of `2^k`
//!   nodes.
//! * **Pull.** From the coarsest level down, a node's value is
//!   `ω · N/C + (1 − ω) · up(U_{k+1})` with `ω = min(1, C / τ)`: a node with enough confidence
//!   of its own keeps its (local) normalised-convolution value; one without takes the bilinear
//!   interpolation of the coarser level's, which comes from the nearest region that has some.
//!
//! Confidence is per component (x and y), the Schur complements of the phase measurement's
//! information matrix: an edge determines only its normal component, so the other is filled
//! from the corners and from the edges across. `τ` is half the median positive confidence of
//! the component. The weights depend on the confidence only, so the fill is one fixed linear
//! operator per clip: it commutes with the temporal band-pass.

/// The fill operator for one grid and one confidence map (fixed over a clip).
#[derive(Clone, Debug)]
pub struct Fill {
    /// Per level: (columns, rows).
    dims: Vec<(usize, usize)>,
    /// Per level, per node: confidence (x, y), mean over the children.
    conf: Vec<Vec<[f64; 2]>>,
    /// Per component: the confidence at which a node keeps its own value.
    tau: [f64; 2],
}

impl Fill {
    /// The operator for a `cols × rows` grid (row-major) with confidence `conf` per node and
    /// component (`0` where nothing was measured). Components without any confidence are
    /// filled with 0.
    pub fn new(cols: usize, rows: usize, conf: &[[f64; 2]]) -> Fill {
        assert_eq!(conf.len(), cols * rows, "one confidence per node");
        let mut tau = [0.0; 2];
        for (c, t) in tau.iter_mut().enumerate() {
            let mut pos: Vec<f64> = conf
                .iter()
                .map(|v| v[c])
                .filter(|v| v.is_finite() && *v > 0.0)
                .collect();
            if !pos.is_empty() {
                let mid = pos.len() / 2;
                pos.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
                *t = 0.5 * pos[mid];
            }
        }
        let clean: Vec<[f64; 2]> = conf
            .iter()
            .map(|v| v.map(|c| if c.is_finite() && c > 0.0 { c } else { 0.0 }))
            .collect();
        let mut dims = vec![(cols, rows)];
        let mut levels = vec![clean];
        while let Some(&(w, h)) = dims.last() {
            if w <= 1 && h <= 1 {
                break;
            }
            let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
            let fine = levels.last().expect("a level");
            let coarse = push(fine, w, h, nw, nh);
            dims.push((nw, nh));
            levels.push(coarse);
        }
        Fill {
            dims,
            conf: levels,
            tau,
        }
    }

    /// Levels of the pyramid (1 for a single node).
    pub fn levels(&self) -> usize {
        self.dims.len()
    }

    /// The filled field: `values` per node and component (ignored where the confidence is 0).
    pub fn apply(&self, values: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let (w0, h0) = self.dims[0];
        assert_eq!(values.len(), w0 * h0, "one value per node");
        // Push: N = mean(c · u) per level.
        let mut num: Vec<Vec<[f64; 2]>> = Vec::with_capacity(self.dims.len());
        num.push(
            values
                .iter()
                .zip(&self.conf[0])
                .map(|(v, c)| [v[0] * c[0], v[1] * c[1]])
                .collect(),
        );
        for k in 1..self.dims.len() {
            let (w, h) = self.dims[k - 1];
            let (nw, nh) = self.dims[k];
            let next = push(&num[k - 1], w, h, nw, nh);
            num.push(next);
        }
        // Pull, coarsest first.
        let top = self.dims.len() - 1;
        let mut up: Vec<[f64; 2]> = num[top]
            .iter()
            .zip(&self.conf[top])
            .map(|(n, c)| [0, 1].map(|i| if c[i] > 0.0 { n[i] / c[i] } else { 0.0 }))
            .collect();
        for k in (0..top).rev() {
            let (w, h) = self.dims[k];
            let (cw, ch) = self.dims[k + 1];
            let mut out = vec![[0.0; 2]; w * h];
            for i in 0..h {
                for j in 0..w {
                    let coarse = bilinear(
                        &up,
                        cw,
                        ch,
                        (j as f64 + 0.5) / 2.0 - 0.5,
                        (i as f64 + 0.5) / 2.0 - 0.5,
                    );
                    let c = self.conf[k][i * w + j];
                    let n = num[k][i * w + j];
                    for q in 0..2 {
                        let own = if c[q] > 0.0 { n[q] / c[q] } else { 0.0 };
                        let omega = if self.tau[q] > 0.0 {
                            (c[q] / self.tau[q]).min(1.0)
                        } else {
                            0.0
                        };
                        out[i * w + j][q] = omega * own + (1.0 - omega) * coarse[q];
                    }
                }
            }
            up = out;
        }
        up
    }
}

/// Mean of the (up to) 2 × 2 children of every coarse node.
fn push(fine: &[[f64; 2]], w: usize, h: usize, nw: usize, nh: usize) -> Vec<[f64; 2]> {
    let mut out = vec![[0.0; 2]; nw * nh];
    for i in 0..nh {
        for j in 0..nw {
            let mut acc = [0.0; 2];
            let mut n = 0.0;
            for di in 0..2 {
                for dj in 0..2 {
                    let (y, x) = (2 * i + di, 2 * j + dj);
                    if y < h && x < w {
                        let v = fine[y * w + x];
                        acc[0] += v[0];
                        acc[1] += v[1];
                        n += 1.0;
                    }
                }
            }
            out[i * nw + j] = [acc[0] / n, acc[1] / n];
        }
    }
    out
}

/// Bilinear sample of a `w × h` grid at node coordinates `(x, y)`, clamped to the grid.
pub fn bilinear(g: &[[f64; 2]], w: usize, h: usize, x: f64, y: f64) -> [f64; 2] {
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (j0, i0) = (x.floor() as usize, y.floor() as usize);
    let (j1, i1) = ((j0 + 1).min(w - 1), (i0 + 1).min(h - 1));
    let (fx, fy) = (x - j0 as f64, y - i0 as f64);
    let at = |i: usize, j: usize| g[i * w + j];
    let mut out = [0.0; 2];
    for (q, o) in out.iter_mut().enumerate() {
        let top = at(i0, j0)[q] * (1.0 - fx) + at(i0, j1)[q] * fx;
        let bot = at(i1, j0)[q] * (1.0 - fx) + at(i1, j1)[q] * fx;
        *o = top * (1.0 - fy) + bot * fy;
    }
    out
}
