//! Straight-line WGSL for small DFTs: the butterfly of one Stockham pass, generated per radix
//! and direction with every constant folded in.
//!
//! Any radix whose prime factors are 2, 3, 5 and 7 is built by Cooley-Tukey splits down to
//! radix-2/3/4/5/7 butterflies (odd primes with the symmetric `x_m ± x_{p−m}` form), with the
//! inner twiddles as literals and the trivial ones (±1, ±i) free. The code has no loops and no
//! indexed local arrays, so every value lives in registers on every compiler (on llvmpipe,
//! memory operations per element are what a pass costs; a larger radix means fewer passes).

use std::f64::consts::PI;
use std::fmt::Write;

use super::plan::Direction;

/// Largest radix the generator accepts (64 complex values in flight per invocation).
pub const MAX_RADIX: usize = 64;

/// The few operations a DFT is made of, over some value type: WGSL text or host numbers.
trait Ops {
    type V: Clone;
    /// +1 forward (`exp(-i…)`), −1 inverse.
    fn dir(&self) -> f64;
    fn add(&mut self, a: &Self::V, b: &Self::V) -> Self::V;
    fn sub(&mut self, a: &Self::V, b: &Self::V) -> Self::V;
    fn neg(&mut self, a: &Self::V) -> Self::V;
    /// `a · exp(−i·dir·π/2)`.
    fn rot(&mut self, a: &Self::V) -> Self::V;
    /// `a · (c + i s)`.
    fn cmul(&mut self, a: &Self::V, c: f64, s: f64) -> Self::V;
    /// `base + Σ w_i · v_i` (real weights).
    fn lin(&mut self, base: Option<&Self::V>, terms: &[(f64, Self::V)]) -> Self::V;
}

/// Emits `let` bindings into a WGSL function body. With `pair`, every value is a `vec4<f32>`
/// holding the same element of two transforms, `(re, im, re', im')`.
struct Wgsl {
    code: String,
    next: usize,
    dir: f64,
    pair: bool,
}

fn lit(x: f64) -> String {
    if x == 0.0 {
        "0.0".into()
    } else {
        // Abstract-float literal with more than f32 precision.
        format!("{x:.17e}")
    }
}

impl Wgsl {
    fn bind(&mut self, expr: String) -> String {
        let name = format!("g{}", self.next);
        self.next += 1;
        let _ = writeln!(self.code, "    let {name} = {expr};");
        name
    }
}

impl Ops for Wgsl {
    type V = String;
    fn dir(&self) -> f64 {
        self.dir
    }
    fn add(&mut self, a: &String, b: &String) -> String {
        self.bind(format!("{a} + {b}"))
    }
    fn sub(&mut self, a: &String, b: &String) -> String {
        self.bind(format!("{a} - {b}"))
    }
    fn neg(&mut self, a: &String) -> String {
        self.bind(format!("-{a}"))
    }
    fn rot(&mut self, a: &String) -> String {
        match (self.pair, self.dir > 0.0) {
            (false, true) => self.bind(format!("vec2<f32>({a}.y, -{a}.x)")),
            (false, false) => self.bind(format!("vec2<f32>(-{a}.y, {a}.x)")),
            (true, true) => self.bind(format!("vec4<f32>({a}.y, -{a}.x, {a}.w, -{a}.z)")),
            (true, false) => self.bind(format!("vec4<f32>(-{a}.y, {a}.x, -{a}.w, {a}.z)")),
        }
    }
    fn cmul(&mut self, a: &String, c: f64, s: f64) -> String {
        let (c, s) = (lit(c), lit(s));
        if self.pair {
            self.bind(format!(
                "{a} * {c} + {a}.yxwz * ({s} * vec4<f32>(-1.0, 1.0, -1.0, 1.0))"
            ))
        } else {
            self.bind(format!(
                "vec2<f32>({a}.x * {c} - {a}.y * {s}, {a}.x * {s} + {a}.y * {c})"
            ))
        }
    }
    fn lin(&mut self, base: Option<&String>, terms: &[(f64, String)]) -> String {
        let mut e = base.cloned().unwrap_or_default();
        for (w, v) in terms {
            if !e.is_empty() {
                e.push_str(" + ");
            }
            let _ = write!(e, "{} * {v}", lit(*w));
        }
        self.bind(e)
    }
}

/// Evaluates the same recipe on the host in f64 (for tests of the generator itself).
#[cfg(test)]
struct Host {
    dir: f64,
}

#[cfg(test)]
impl Ops for Host {
    type V = (f64, f64);
    fn dir(&self) -> f64 {
        self.dir
    }
    fn add(&mut self, a: &Self::V, b: &Self::V) -> Self::V {
        (a.0 + b.0, a.1 + b.1)
    }
    fn sub(&mut self, a: &Self::V, b: &Self::V) -> Self::V {
        (a.0 - b.0, a.1 - b.1)
    }
    fn neg(&mut self, a: &Self::V) -> Self::V {
        (-a.0, -a.1)
    }
    fn rot(&mut self, a: &Self::V) -> Self::V {
        if self.dir > 0.0 {
            (a.1, -a.0)
        } else {
            (-a.1, a.0)
        }
    }
    fn cmul(&mut self, a: &Self::V, c: f64, s: f64) -> Self::V {
        (a.0 * c - a.1 * s, a.0 * s + a.1 * c)
    }
    fn lin(&mut self, base: Option<&Self::V>, terms: &[(f64, Self::V)]) -> Self::V {
        let mut acc = base.copied().unwrap_or((0.0, 0.0));
        for (w, v) in terms {
            acc.0 += w * v.0;
            acc.1 += w * v.1;
        }
        acc
    }
}

/// `x · exp(−i·dir·2π·m/n)` with exact trivial cases (±1, ±i cost no multiply).
fn twiddle<O: Ops>(o: &mut O, x: &O::V, m: usize, n: usize) -> O::V {
    let m = m % n;
    if m == 0 {
        return x.clone();
    }
    if (4 * m).is_multiple_of(n) {
        return match 4 * m / n {
            1 => o.rot(x),
            2 => o.neg(x),
            _ => {
                let r = o.rot(x);
                o.neg(&r)
            }
        };
    }
    let th = -o.dir() * 2.0 * PI * m as f64 / n as f64;
    o.cmul(x, th.cos(), th.sin())
}

/// DFT of `x` (its length is the radix), outputs in order.
fn dft<O: Ops>(o: &mut O, x: &[O::V]) -> Vec<O::V> {
    let n = x.len();
    match n {
        1 => x.to_vec(),
        2 => vec![o.add(&x[0], &x[1]), o.sub(&x[0], &x[1])],
        4 => {
            let t0 = o.add(&x[0], &x[2]);
            let t1 = o.sub(&x[0], &x[2]);
            let t2 = o.add(&x[1], &x[3]);
            let d = o.sub(&x[1], &x[3]);
            let t3 = o.rot(&d);
            vec![
                o.add(&t0, &t2),
                o.add(&t1, &t3),
                o.sub(&t0, &t2),
                o.sub(&t1, &t3),
            ]
        }
        3 | 5 | 7 => odd_prime(o, x),
        _ => {
            let a = split(n);
            composite(o, x, a, n / a)
        }
    }
}

/// Odd prime `p`:
/// `X_k = x_0 + Σ_m cos(2πmk/p)(x_m + x_{p−m}) − i·dir·Σ_m sin(2πmk/p)(x_m − x_{p−m})`.
fn odd_prime<O: Ops>(o: &mut O, x: &[O::V]) -> Vec<O::V> {
    let p = x.len();
    let h = p / 2;
    let t: Vec<O::V> = (1..=h).map(|m| o.add(&x[m], &x[p - m])).collect();
    let u: Vec<O::V> = (1..=h).map(|m| o.sub(&x[m], &x[p - m])).collect();
    let mut out = vec![x[0].clone(); p];
    let ones: Vec<(f64, O::V)> = t.iter().map(|v| (1.0, v.clone())).collect();
    out[0] = o.lin(Some(&x[0]), &ones);
    for k in 1..=h {
        let ang = |m: usize| 2.0 * PI * (m * k % p) as f64 / p as f64;
        let at: Vec<(f64, O::V)> = (1..=h).map(|m| (ang(m).cos(), t[m - 1].clone())).collect();
        let bt: Vec<(f64, O::V)> = (1..=h).map(|m| (ang(m).sin(), u[m - 1].clone())).collect();
        let a = o.lin(Some(&x[0]), &at);
        let b = o.lin(None, &bt);
        // X_k = A − i·dir·B = A + rot(B); X_{p−k} = A − rot(B).
        let rb = o.rot(&b);
        out[k] = o.add(&a, &rb);
        out[p - k] = o.sub(&a, &rb);
    }
    out
}

/// `n = a·b`: `X[k1 + a·k2] = Σ_{n2} W_b^{n2 k2} · W_n^{n2 k1} · (Σ_{n1} x[b·n1 + n2] W_a^{n1 k1})`.
fn composite<O: Ops>(o: &mut O, x: &[O::V], a: usize, b: usize) -> Vec<O::V> {
    let n = a * b;
    let mut y: Vec<Vec<O::V>> = Vec::with_capacity(b);
    for n2 in 0..b {
        let col: Vec<O::V> = (0..a).map(|n1| x[b * n1 + n2].clone()).collect();
        let f = dft(o, &col);
        let tw: Vec<O::V> = f
            .iter()
            .enumerate()
            .map(|(k1, v)| twiddle(o, v, n2 * k1, n))
            .collect();
        y.push(tw);
    }
    let mut out = vec![x[0].clone(); n];
    for k1 in 0..a {
        let row: Vec<O::V> = (0..b).map(|n2| y[n2][k1].clone()).collect();
        for (k2, v) in dft(o, &row).into_iter().enumerate() {
            out[k1 + a * k2] = v;
        }
    }
    out
}

/// The first factor of a composite radix: 4 or 2 while even (4 first), else the smallest odd
/// prime.
fn split(n: usize) -> usize {
    if n.is_multiple_of(4) && n != 4 {
        4
    } else if n.is_multiple_of(2) && n != 2 {
        2
    } else {
        [3, 5, 7]
            .into_iter()
            .find(|p| n.is_multiple_of(*p) && n != *p)
            .expect("radix factors into 2, 3, 5, 7")
    }
}

/// True when `r` can be generated (`2 ≤ r ≤` [`MAX_RADIX`], prime factors 2, 3, 5, 7).
pub fn supported(r: usize) -> bool {
    if !(1..=MAX_RADIX).contains(&r) {
        return false;
    }
    let mut m = r;
    for p in [2, 3, 5, 7] {
        while m.is_multiple_of(p) {
            m /= p;
        }
    }
    m == 1
}

/// WGSL statements computing the `radix`-point DFT of `inputs` (WGSL expressions of type
/// `vec2<f32>`), returning the statements and the output expressions in order.
pub fn dft_code(inputs: &[String], dir: Direction) -> (String, Vec<String>) {
    dft_code_lanes(inputs, dir, false)
}

/// [`dft_code`], or with `pair` the DFTs of two transforms at once on `vec4<f32>` inputs
/// `(re, im, re', im')` (the same recipe applied to both).
pub fn dft_code_lanes(inputs: &[String], dir: Direction, pair: bool) -> (String, Vec<String>) {
    assert!(
        supported(inputs.len()),
        "radix {} not generated",
        inputs.len()
    );
    let mut g = Wgsl {
        code: String::new(),
        next: 0,
        dir: dir.sign() as f64,
        pair,
    };
    let out = dft(&mut g, inputs);
    (g.code, out)
}

/// Split `n` (prime factors 2, 3, 5, 7 only) into as few radices as possible, each at most
/// `max_radix`; among splits with that many passes the one with the smallest largest radix
/// (balanced passes). Largest radix first; `None` for other `n`.
pub fn pass_radices(n: usize, max_radix: usize) -> Option<Vec<usize>> {
    let mut r = fewest_passes(n, max_radix, false)?;
    r.sort_unstable_by(|a, b| b.cmp(a));
    Some(r)
}

/// [`pass_radices`] restricted to even radices, when that costs no extra pass: then every pass
/// of a contiguous transform can take two butterflies per invocation
/// (`fft::gpu::PassShape::pair`). Smallest radix first (the first pass carries the fused I/O).
pub fn pass_radices_even(n: usize, max_radix: usize) -> Option<Vec<usize>> {
    let passes = pass_radices(n, max_radix)?.len();
    let mut r = fewest_passes(n, max_radix, true)?;
    if r.len() != passes {
        return None;
    }
    r.sort_unstable();
    Some(r)
}

/// Fewest passes (then smallest largest radix) splitting `n`, radices ≤ `max_radix` and
/// generated, even ones only with `even`; unordered.
fn fewest_passes(n: usize, max_radix: usize, even: bool) -> Option<Vec<usize>> {
    fn best(
        n: usize,
        max_radix: usize,
        even: bool,
        memo: &mut std::collections::HashMap<usize, Option<Vec<usize>>>,
    ) -> Option<Vec<usize>> {
        if n == 1 {
            return Some(vec![]);
        }
        if let Some(r) = memo.get(&n) {
            return r.clone();
        }
        let mut found: Option<Vec<usize>> = None;
        for d in (2..=max_radix.min(n))
            .filter(|&d| n.is_multiple_of(d) && supported(d) && (!even || d % 2 == 0))
        {
            if let Some(mut rest) = best(n / d, max_radix, even, memo) {
                rest.push(d);
                let key = |v: &Vec<usize>| (v.len(), v.iter().copied().max().unwrap_or(0));
                if found.as_ref().is_none_or(|f| key(&rest) < key(f)) {
                    found = Some(rest);
                }
            }
        }
        memo.insert(n, found.clone());
        found
    }
    if !supported_factors(n) {
        return None;
    }
    best(
        n,
        max_radix.min(MAX_RADIX),
        even,
        &mut std::collections::HashMap::new(),
    )
}

fn supported_factors(n: usize) -> bool {
    let mut m = n.max(1);
    for p in [2, 3, 5, 7] {
        while m.is_multiple_of(p) {
            m /= p;
        }
    }
    m == 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_recipe_is_the_dft() {
        let mut seed = 99u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for r in (1..=MAX_RADIX).filter(|&r| supported(r)) {
            let x: Vec<(f64, f64)> = (0..r).map(|_| (rnd(), rnd())).collect();
            for dir in [1.0, -1.0] {
                let got = dft(&mut Host { dir }, &x);
                // The host f64 FFT (itself checked against a naive DFT in plan.rs).
                let mut want = x.clone();
                crate::fft::plan::host_fft(&mut want, dir < 0.0);
                for (g, w) in got.iter().zip(&want) {
                    assert!(
                        (g.0 - w.0).abs() < 1e-12 && (g.1 - w.1).abs() < 1e-12,
                        "radix {r} dir {dir}"
                    );
                }
            }
        }
    }

    #[test]
    fn radices_cover_n_in_few_passes() {
        for n in [2usize, 7, 8, 64, 98, 360, 500, 1000, 1024, 1920, 2048, 4096] {
            for cap in [16, 32, 64] {
                let r = pass_radices(n, cap).unwrap();
                assert_eq!(r.iter().product::<usize>(), n, "{n}");
                assert!(r.iter().all(|&x| x <= cap && supported(x)), "{n}: {r:?}");
            }
        }
        assert_eq!(pass_radices(1024, 64).unwrap(), vec![32, 32]);
        assert_eq!(pass_radices(1000, 64).unwrap(), vec![40, 25]);
        assert_eq!(pass_radices(500, 64).unwrap(), vec![25, 20]);
        // 1000 has no two factors ≤ 32.
        assert_eq!(pass_radices(1000, 32).unwrap().len(), 3);
        // 4K UHD and other widths that first-fit packing missed: two passes.
        assert_eq!(pass_radices(3840, 64).unwrap(), vec![64, 60]);
        assert_eq!(pass_radices(3456, 64).unwrap(), vec![64, 54]);
        assert_eq!(pass_radices(1920, 64).unwrap(), vec![48, 40]);
        for n in (1..=4096).filter(|&n| supported_factors(n)) {
            let r = pass_radices(n, 64).unwrap();
            assert_eq!(r.iter().product::<usize>(), n);
            // Two passes whenever n has a divisor pair ≤ 64.
            let two =
                (2..=64).any(|d| n % d == 0 && n / d <= 64 && supported(d) && supported(n / d));
            if n > 64 && two {
                assert_eq!(r.len(), 2, "{n}: {r:?}");
            }
        }
        assert_eq!(pass_radices(4096, 64).unwrap(), vec![64, 64]);
        assert_eq!(pass_radices(97, 32), None);
        assert_eq!(pass_radices(1, 32), Some(vec![]));
    }

    #[test]
    fn trivial_twiddles_cost_nothing() {
        let x: Vec<String> = (0..16).map(|i| format!("x{i}")).collect();
        let (code, out) = dft_code(&x, Direction::Forward);
        assert_eq!(out.len(), 16);
        // 16 = 4·4: inner twiddles W16^{1,2,3,2,4,6,3,6,9}; W16^4 = -i is free, so 8
        // general complex multiplies (4 real multiplies each).
        let cmuls = code.lines().filter(|l| l.contains(".x * ")).count();
        assert_eq!(cmuls, 8, "{code}");
    }
}
