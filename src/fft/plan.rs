//! FFT planning: pure host code, testable without a GPU.
//!
//! A [`Plan1d`] is the recipe for one transform length and direction: either a list of
//! Stockham radix passes (radices 16, 8, 4, 2, 7, 5, 3) with their twiddles, or Bluestein's
//! chirp-z algorithm (for lengths with a prime factor above 7) around a power-friendly inner
//! length `M ≥ 2N − 1`. Twiddles and chirps are computed in f64 and rounded once to f32.
//!
//! Normalisation: the forward transform is unnormalised, `X_k = Σ_n x_n e^{-2πi kn/N}`; the
//! inverse is scaled by `1/N`, `x_n = (1/N) Σ_k X_k e^{+2πi kn/N}`, so
//! `inverse(forward(x)) = x` (the same convention as NumPy and MATLAB).

use std::collections::HashMap;
use std::f64::consts::PI;
use std::sync::{Arc, Mutex};

/// Radices with an in-register kernel, tried largest first.
pub const RADICES: [usize; 7] = [16, 8, 4, 2, 7, 5, 3];

/// Transform direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// `X_k = Σ x_n e^{-2πi kn/N}` (unnormalised).
    Forward,
    /// `x_n = (1/N) Σ X_k e^{+2πi kn/N}`.
    Inverse,
}

impl Direction {
    /// +1 forward, −1 inverse: the sign applied to the imaginary part of forward twiddles.
    pub fn sign(self) -> f32 {
        match self {
            Direction::Forward => 1.0,
            Direction::Inverse => -1.0,
        }
    }
}

/// Smallest `m ≥ n` whose prime factors are all 2, 3, 5 or 7 (an FFT-friendly size).
pub fn next_fast_len(n: usize) -> usize {
    let mut m = n.max(1);
    loop {
        let mut r = m;
        for p in [2, 3, 5, 7] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        if r == 1 {
            return m;
        }
        m += 1;
    }
}

/// Split `n` into the radices of [`RADICES`] (largest first, then 7, 5, 3), or `None` when `n`
/// has a prime factor above 7. `n = 1` gives an empty list.
pub fn factorize(n: usize) -> Option<Vec<usize>> {
    let mut r = n;
    let mut out = Vec::new();
    for p in [7, 5, 3] {
        while r.is_multiple_of(p) {
            out.push(p);
            r /= p;
        }
    }
    // Now r is a power of two (or has a large prime factor).
    if r & (r - 1) != 0 {
        return None;
    }
    let mut twos = r.trailing_zeros();
    let mut pow2 = Vec::new();
    while twos >= 4 {
        pow2.push(16);
        twos -= 4;
    }
    match twos {
        3 => pow2.push(8),
        2 => pow2.push(4),
        1 => pow2.push(2),
        _ => {}
    }
    pow2.extend(out);
    Some(pow2)
}

/// One Stockham pass: radix, product of the radices before it, and where its twiddles start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pass {
    /// Radix of this pass.
    pub radix: usize,
    /// Product of the radices of the passes before this one.
    pub ns: usize,
    /// Offset of this pass's twiddles in the plan's table (complex elements).
    pub tw_offset: usize,
}

/// Stockham passes and their twiddle table (forward sign, `exp(-2πi k r/(ns·R))` at
/// `tw_offset + k·(R−1) + r − 1`).
#[derive(Clone, Debug, PartialEq)]
pub struct Stockham {
    /// The passes, in execution order.
    pub passes: Vec<Pass>,
    /// Twiddles, `[re, im]` in f32, computed in f64.
    pub twiddles: Vec<[f32; 2]>,
}

impl Stockham {
    /// Passes and twiddles for the given radices (their product is the length).
    pub fn new(radices: &[usize]) -> Stockham {
        let mut passes = Vec::new();
        let mut twiddles = Vec::new();
        let mut ns = 1;
        for &radix in radices {
            let tw_offset = twiddles.len();
            if ns > 1 {
                for k in 0..ns {
                    for r in 1..radix {
                        let theta = -2.0 * PI * (k * r) as f64 / (ns * radix) as f64;
                        twiddles.push([theta.cos() as f32, theta.sin() as f32]);
                    }
                }
            }
            passes.push(Pass {
                radix,
                ns,
                tw_offset,
            });
            ns *= radix;
        }
        if twiddles.is_empty() {
            twiddles.push([1.0, 0.0]);
        }
        Stockham { passes, twiddles }
    }

    /// Transform length.
    pub fn len(&self) -> usize {
        self.passes.iter().map(|p| p.radix).product()
    }

    /// True for the length-1 transform.
    pub fn is_empty(&self) -> bool {
        self.passes.is_empty()
    }
}

/// Bluestein's chirp-z recipe for a length `n` around an inner length `m ≥ 2n − 1`.
#[derive(Clone, Debug, PartialEq)]
pub struct Bluestein {
    /// Inner (FFT-friendly) length.
    pub m: usize,
    /// `w_k = exp(-i·s·π k²/n)` for `k < n`, `s` = +1 forward, −1 inverse.
    pub chirp: Vec<[f32; 2]>,
    /// `FFT_m(b)`, `b_k = conj(w_k)` for `|k| < n` (wrapped), scaled by `1/m` so the inner
    /// inverse transform can be unnormalised.
    pub kernel: Vec<[f32; 2]>,
    /// The inner transform's passes.
    pub inner: Stockham,
}

/// How one length is transformed.
#[derive(Clone, Debug, PartialEq)]
pub enum Recipe {
    /// Mixed-radix Stockham passes.
    Stockham(Stockham),
    /// Chirp-z around an inner Stockham transform.
    Bluestein(Bluestein),
}

/// The plan for one (length, direction).
#[derive(Clone, Debug, PartialEq)]
pub struct Plan1d {
    /// Transform length.
    pub n: usize,
    /// Direction.
    pub direction: Direction,
    /// The recipe.
    pub recipe: Recipe,
}

impl Plan1d {
    /// Plan a transform of length `n ≥ 1`.
    pub fn new(n: usize, direction: Direction) -> Plan1d {
        assert!(n >= 1, "FFT length must be at least 1");
        let recipe = match factorize(n) {
            Some(radices) => Recipe::Stockham(Stockham::new(&radices)),
            None => Recipe::Bluestein(bluestein(n, direction)),
        };
        Plan1d {
            n,
            direction,
            recipe,
        }
    }
}

fn bluestein(n: usize, direction: Direction) -> Bluestein {
    let m = next_fast_len(2 * n - 1);
    let s = match direction {
        Direction::Forward => 1.0,
        Direction::Inverse => -1.0,
    };
    // k² mod 2n keeps the angle small and exact for large k.
    let w = |k: usize| {
        let k2 = ((k as u128 * k as u128) % (2 * n as u128)) as f64;
        let theta = -s * PI * k2 / n as f64;
        (theta.cos(), theta.sin())
    };
    let chirp: Vec<[f32; 2]> = (0..n)
        .map(|k| {
            let (c, si) = w(k);
            [c as f32, si as f32]
        })
        .collect();
    let mut b = vec![(0.0f64, 0.0f64); m];
    for k in 0..n {
        let (c, si) = w(k);
        b[k] = (c, -si);
        if k > 0 {
            b[m - k] = (c, -si);
        }
    }
    host_fft(&mut b, false);
    let kernel = b
        .iter()
        .map(|&(re, im)| [(re / m as f64) as f32, (im / m as f64) as f32])
        .collect();
    let inner = Stockham::new(&factorize(m).expect("fast length factorises"));
    Bluestein {
        m,
        chirp,
        kernel,
        inner,
    }
}

/// Host f64 FFT in place (recursive mixed radix; naive DFT for prime factors). Unnormalised in
/// both directions. Used for plan-time constants such as Bluestein kernels, and by tests.
pub fn host_fft(x: &mut [(f64, f64)], inverse: bool) {
    let n = x.len();
    if n <= 1 {
        return;
    }
    let p = (2..=n)
        .find(|p| n.is_multiple_of(*p))
        .expect("n > 1 has a factor");
    let m = n / p;
    let sign = if inverse { 1.0 } else { -1.0 };
    // Split into p decimated subsequences, transform each.
    let mut subs: Vec<Vec<(f64, f64)>> = (0..p)
        .map(|r| (0..m).map(|k| x[k * p + r]).collect())
        .collect();
    for s in subs.iter_mut() {
        host_fft(s, inverse);
    }
    for k in 0..n {
        let mut acc = (0.0, 0.0);
        for (r, s) in subs.iter().enumerate() {
            let v = s[k % m];
            let theta = sign * 2.0 * PI * ((r * k) % n) as f64 / n as f64;
            let (c, si) = (theta.cos(), theta.sin());
            acc.0 += v.0 * c - v.1 * si;
            acc.1 += v.0 * si + v.1 * c;
        }
        x[k] = acc;
    }
}

/// Caches plans by (length, direction).
#[derive(Debug, Default)]
pub struct Planner {
    cache: Mutex<HashMap<(usize, Direction), Arc<Plan1d>>>,
}

impl Planner {
    /// An empty planner.
    pub fn new() -> Self {
        Self::default()
    }

    /// The plan for (n, direction), made on first use.
    pub fn plan(&self, n: usize, direction: Direction) -> Arc<Plan1d> {
        let mut c = self.cache.lock().expect("planner lock");
        c.entry((n, direction))
            .or_insert_with(|| Arc::new(Plan1d::new(n, direction)))
            .clone()
    }

    /// Number of cached plans.
    pub fn len(&self) -> usize {
        self.cache.lock().expect("planner lock").len()
    }

    /// True when nothing is cached.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_len() {
        assert_eq!(next_fast_len(1), 1);
        assert_eq!(next_fast_len(11), 12);
        assert_eq!(next_fast_len(97), 98);
        assert_eq!(next_fast_len(193), 196);
        assert_eq!(next_fast_len(1024), 1024);
        assert_eq!(next_fast_len(1993), 2000);
    }

    #[test]
    fn factorizes() {
        assert_eq!(factorize(1), Some(vec![]));
        assert_eq!(factorize(1024), Some(vec![16, 16, 4]));
        assert_eq!(factorize(1000), Some(vec![8, 5, 5, 5]));
        assert_eq!(factorize(360), Some(vec![8, 5, 3, 3]));
        assert_eq!(factorize(97), None);
        assert_eq!(factorize(2 * 11), None);
        for n in 1..5000 {
            if let Some(f) = factorize(n) {
                assert_eq!(f.iter().product::<usize>(), n);
            }
        }
    }

    fn naive(x: &[(f64, f64)], inverse: bool) -> Vec<(f64, f64)> {
        let n = x.len();
        let s = if inverse { 1.0 } else { -1.0 };
        (0..n)
            .map(|k| {
                x.iter().enumerate().fold((0.0, 0.0), |acc, (j, v)| {
                    let t = s * 2.0 * PI * ((j * k) % n) as f64 / n as f64;
                    (
                        acc.0 + v.0 * t.cos() - v.1 * t.sin(),
                        acc.1 + v.0 * t.sin() + v.1 * t.cos(),
                    )
                })
            })
            .collect()
    }

    #[test]
    fn host_fft_matches_naive_dft() {
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for n in [1, 2, 3, 7, 12, 97, 100, 121] {
            let x: Vec<(f64, f64)> = (0..n).map(|_| (rnd(), rnd())).collect();
            for inv in [false, true] {
                let mut y = x.clone();
                host_fft(&mut y, inv);
                let z = naive(&x, inv);
                for (a, b) in y.iter().zip(&z) {
                    assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn planner_caches() {
        let p = Planner::new();
        let a = p.plan(97, Direction::Forward);
        let b = p.plan(97, Direction::Forward);
        assert!(Arc::ptr_eq(&a, &b));
        assert!(matches!(a.recipe, Recipe::Bluestein(_)));
        assert!(matches!(
            p.plan(1000, Direction::Inverse).recipe,
            Recipe::Stockham(_)
        ));
        assert_eq!(p.len(), 2);
    }

    #[test]
    fn twiddle_layout() {
        let s = Stockham::new(&[4, 8]);
        assert_eq!(s.passes[1].ns, 4);
        assert_eq!(s.twiddles.len(), 4 * 7);
        // k = 1, r = 2 of the second pass: exp(-2πi·2/32)
        let t = s.twiddles[s.passes[1].tw_offset + 7 + 1];
        let th = -2.0 * PI * 2.0 / 32.0;
        assert!((t[0] as f64 - th.cos()).abs() < 1e-7 && (t[1] as f64 - th.sin()).abs() < 1e-7);
    }
}
