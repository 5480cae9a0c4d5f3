//! Kernel sources of transform plans: generated WGSL functions around the fixed snippets
//! (`shaders/common/complex.wgsl`, `shaders/common/fft_params.wgsl`), with every binding
//! declared by name ([`KernelSource`]) and the caller's hooks composed in as functions.
//!
//! Hook contract (WGSL functions a [`HookCode`] defines; `e` is the element's index in the
//! transform's buffer layout, `q` the transform, `i` the element within it):
//! * load: `fn hook_load(e: u32, q: u32, i: u32) -> vec2<f32>`; two-element form
//!   `fn hook_load2(e: u32, qa: u32, ia: u32, qb: u32, ib: u32) -> vec4<f32>` for elements `e`
//!   and `e + 1`, which are (qa, ia) and (qb, ib);
//! * store: `fn hook_store(e: u32, q: u32, i: u32, v: vec2<f32>)`; two-element form
//!   `fn hook_store2(e: u32, qa: u32, ia: u32, qb: u32, ib: u32, v: vec4<f32>)`;
//! * reducing store: `fn hook_term(g: u32, e: u32, q: u32, i: u32, v: vec2<f32>) -> vec2<f32>`
//!   per group `g`, summed, then `fn hook_store_sum(q: u32, i: u32, s: vec2<f32>)` (`q` within
//!   the group); two-element forms `hook_term2(g, e, qa, ia, qb, ib, v: vec4) -> vec4` and
//!   `hook_store_sum2(qa, ia, qb, ib, s: vec4)`;
//! * round trip: `fn hook_between(e: u32, q: u32, i: u32, v: vec2<f32>) -> vec2<f32>`.
//!
//! Hooks may use the complex helpers (`cmul`, `carg`, …) and declare their own constants,
//! structs and helpers, but no bindings: those are listed in the hook and declared here, after
//! the FFT's own (`fft_*`).

use std::fmt::Write;

use super::codegen;
use super::plan::{Direction, Stockham};
use super::transform::{BluesteinPlan, ChirpStep, Dst, Pair, PassPlan, Src, WorkgroupPlan, WG_X};
use crate::gpu::{Access, BindingDecl, KernelSource};
use crate::shaders;

/// A caller's WGSL hook: the functions it defines and the bindings they use.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct HookCode {
    /// Short name, for kernel labels.
    pub label: String,
    /// WGSL: constants, structs, helpers and the hook functions (module docs).
    pub functions: String,
    /// The bindings the functions use (declared by the FFT in this order, after its own).
    pub bindings: Vec<BindingDecl>,
}

fn vec_ty(pair: bool) -> &'static str {
    if pair {
        "array<vec4<f32>>"
    } else {
        "array<vec2<f32>>"
    }
}

fn compose(
    label: String,
    consts: &str,
    mut bindings: Vec<BindingDecl>,
    hooks: &[Option<&HookCode>],
    body: &str,
) -> KernelSource {
    let mut s = String::new();
    s.push_str(consts);
    s.push('\n');
    s.push_str(shaders::COMPLEX);
    s.push('\n');
    s.push_str(shaders::FFT_PARAMS);
    for h in hooks.iter().flatten() {
        s.push('\n');
        s.push_str(&h.functions);
        bindings.extend(h.bindings.iter().cloned());
    }
    s.push('\n');
    s.push_str(body);
    KernelSource {
        label,
        body: s,
        bindings,
    }
}

fn live_fn(live_len: u32) -> String {
    if live_len == 0 {
        String::new()
    } else {
        "fn live_at(i: u32) -> u32 {\n    return fft_live[i >> 2u][i & 3u];\n}\n".into()
    }
}

/// The kernel of one global pass. `load` / `store` are the hooks the pass calls (its
/// [`PassPlan::src`] / [`PassPlan::dst`] say whether it does), in the form its pairing needs.
pub fn pass_kernel(
    p: &PassPlan,
    load: Option<&HookCode>,
    store: Option<&HookCode>,
) -> KernelSource {
    let n = p.n;
    let radix = p.radix;
    let ns = p.ns;
    let pair = p.pair != Pair::None;
    let pair_rows = p.pair == Pair::Butterflies;
    let pair_cols = p.pair == Pair::Columns;
    let reduce = p.dst == Dst::Reduce;
    let dir = p.dir.sign();
    let mut bindings = Vec::new();
    if let Src::Buffer(_) = p.src {
        bindings.push(BindingDecl::new("fft_src", vec_ty(pair), Access::Read));
    }
    if let Dst::Buffer(_) = p.dst {
        bindings.push(BindingDecl::new("fft_dst", vec_ty(pair), Access::ReadWrite));
    }
    let twiddled = ns > 1 && radix > 1;
    if twiddled {
        if p.uniform_twiddles {
            bindings.push(BindingDecl::new(
                "fft_tw",
                format!("array<vec4<f32>, {}>", (ns * (radix - 1)).max(1)),
                Access::Uniform,
            ));
        } else {
            bindings.push(BindingDecl::new("fft_tw", "array<vec2<f32>>", Access::Read));
        }
    }
    bindings.push(BindingDecl::new("fft_lay", "FftLayout", Access::Uniform));
    let mut tail = Vec::new();
    if p.live_len > 0 {
        tail.push(BindingDecl::new(
            "fft_live",
            format!("array<vec4<u32>, {}>", p.live_len),
            Access::Uniform,
        ));
    }
    let consts = format!(
        "const N: u32 = {n}u;\nconst RADIX: u32 = {radix}u;\nconst NS: u32 = {ns}u;\n\
         const DIR: f32 = {dir:?};\nconst WG_X: u32 = {WG_X}u;\nconst NB: u32 = {}u;\n\
         const NB2: u32 = {}u;\nconst SCALE: f32 = {:?};\n",
        n / radix,
        (n / radix / 2).max(1),
        p.scale
    );
    let mut body = String::new();
    body.push_str(&live_fn(p.live_len));
    // Twiddle access.
    if twiddled {
        if p.uniform_twiddles {
            body.push_str(
                "fn twiddle(i: u32) -> vec2<f32> {\n    let w = fft_tw[i];\n    return vec2<f32>(w.x, DIR * w.y);\n}\n\
                 fn twiddle_base(k: u32) -> u32 {\n    return k * (RADIX - 1u);\n}\n",
            );
        } else {
            body.push_str(
                "fn twiddle(i: u32) -> vec2<f32> {\n    let w = fft_tw[i];\n    return vec2<f32>(w.x, DIR * w.y);\n}\n\
                 fn twiddle_base(k: u32) -> u32 {\n    return fft_lay.tw_off + k * (RADIX - 1u);\n}\n",
            );
        }
    }
    body.push_str(&butterfly_fn(p, twiddled));
    // Entry point: split the invocation into (transform, butterfly), find the transform's
    // start, call the butterfly.
    let split = if p.j_group {
        // Grid (transforms / WG_X, NB): every invocation of a workgroup has the same butterfly
        // j, so j, k and the twiddle indices are the same in every lane.
        "    q = gid.x;\n    j = wid.y;\n"
    } else if p.jfast && pair_rows {
        "    j = 2u * (flat % NB2);\n    q = flat / NB2;\n"
    } else if p.jfast {
        "    j = flat % NB;\n    q = flat / NB;\n"
    } else if p.fast_div {
        "    let d = divmod_small(flat, batch, fft_lay.inv_batch);\n    j = d.x;\n    q = d.y;\n"
    } else {
        "    q = flat % batch;\n    j = flat / batch;\n"
    };
    let transform = if p.live_len > 0 && !reduce {
        "    let t = live_at(q);\n"
    } else {
        "    let t = q;\n"
    };
    let base = if p.one_group || reduce {
        "    let base = fft_lay.offset + t * fft_lay.bs0;\n"
    } else if p.fast_div {
        "    let g = divmod_small(t, fft_lay.bg, fft_lay.inv_bg);\n    let base = fft_lay.offset + g.x * fft_lay.bs1 + g.y * fft_lay.bs0;\n"
    } else {
        "    let base = fft_base(fft_lay, t);\n"
    };
    let _ = write!(
        body,
        "@compute @workgroup_size(WG_X)\nfn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {{\n\
         \x20   let flat = gid.x + gid.y * (fft_lay.grid_x * WG_X);\n\
         \x20   let batch = fft_lay.batch;\n\
         \x20   var j: u32;\n    var q: u32;\n{split}\
         \x20   if (q >= batch || j >= NB) {{\n        return;\n    }}\n{transform}{base}\
         \x20   let k = j % NS;\n    let o = (j / NS) * NS * RADIX + k;\n\
         \x20   butterfly(t, j, base, k, o);\n}}\n"
    );
    let _ = pair_cols;
    bindings.extend(tail);
    let label = format!(
        "fft pass n={n} r={radix} {:?}{}{}{}{}",
        p.dir,
        match p.src {
            Src::Hook => format!(" load:{}", load.map_or("?", |h| h.label.as_str())),
            _ => String::new(),
        },
        match p.dst {
            Dst::Hook | Dst::Reduce =>
                format!(" store:{}", store.map_or("?", |h| h.label.as_str())),
            _ => String::new(),
        },
        match p.pair {
            Pair::None => "",
            Pair::Columns => " paired-columns",
            Pair::Butterflies => " paired",
        },
        if p.live_len > 0 { " live" } else { "" }
    );
    let hooks = [
        if p.src == Src::Hook { load } else { None },
        if matches!(p.dst, Dst::Hook | Dst::Reduce) {
            store
        } else {
            None
        },
    ];
    compose(label, &consts, bindings, &hooks, &body)
}

/// `fn butterfly(q, j, base, k, o)`: load RADIX elements, twiddle, DFT, store (or reduce).
fn butterfly_fn(p: &PassPlan, twiddled: bool) -> String {
    let radix = p.radix;
    let ns = p.ns;
    let pair_rows = p.pair == Pair::Butterflies;
    let pair_cols = p.pair == Pair::Columns;
    let pair = pair_rows || pair_cols;
    let reduce = p.dst == Dst::Reduce;
    let ind = if reduce { "        " } else { "    " };
    let mut b = String::new();
    if twiddled {
        b.push_str(&format!("{ind}let tb = twiddle_base(k);\n"));
    }
    let mut xs = Vec::with_capacity(radix);
    for r in 0..radix {
        let i = format!("(j + {r}u * NB)");
        let load = match (p.src, pair_rows, pair_cols) {
            (Src::Buffer(_), true, _) => format!("fft_src[(base + j + {r}u * NB) >> 1u]"),
            (Src::Buffer(_), false, _) => format!("fft_src[base + {i} * fft_lay.es]"),
            (Src::Hook, true, _) => {
                format!(
                    "hook_load2(base + j + {r}u * NB, tq, j + {r}u * NB, tq, j + {r}u * NB + 1u)"
                )
            }
            (Src::Hook, false, true) => format!(
                "hook_load2(2u * (base + {i} * fft_lay.es), 2u * tq, {i}, 2u * tq + 1u, {i})"
            ),
            (Src::Hook, false, false) => format!("hook_load(base + {i} * fft_lay.es, tq, {i})"),
        };
        let _ = writeln!(b, "{ind}let x{r} = {load};");
        if ns > 1 && r > 0 && pair_rows {
            // Butterfly j + 1 has k + 1: its twiddles follow k's.
            let _ = writeln!(
                b,
                "{ind}let xt{r} = cmul_pair2(x{r}, twiddle(tb + {}u), twiddle(tb + {}u));",
                r - 1,
                radix - 1 + r - 1
            );
            xs.push(format!("xt{r}"));
        } else if ns > 1 && r > 0 {
            let f = if pair { "cmul_pair" } else { "cmul" };
            let _ = writeln!(b, "{ind}let xt{r} = {f}(x{r}, twiddle(tb + {}u));", r - 1);
            xs.push(format!("xt{r}"));
        } else {
            xs.push(format!("x{r}"));
        }
    }
    let (code, out) = codegen::dft_code_lanes(&xs, p.dir, pair);
    for line in code.lines() {
        if reduce {
            b.push_str("    ");
        }
        b.push_str(line);
        b.push('\n');
    }
    let mut f = String::new();
    if reduce {
        // One invocation per butterfly of one group's transform q; the groups are `bs1` apart.
        // Their outputs go through hook_term, are summed in registers and handed to
        // hook_store_sum once.
        let zero = if pair {
            "vec4<f32>(0.0, 0.0, 0.0, 0.0)"
        } else {
            "vec2<f32>(0.0, 0.0)"
        };
        let mut pre = String::new();
        let mut post = String::new();
        for (r, y) in out.iter().enumerate() {
            let _ = writeln!(pre, "    var s{r} = {zero};");
            let i = format!("(o + {r}u * NS)");
            let term = if pair_cols {
                format!("hook_term2(g, 2u * (base + {i} * fft_lay.es), 2u * q, {i}, 2u * q + 1u, {i}, {y} * SCALE)")
            } else {
                format!("hook_term(g, base + {i} * fft_lay.es, q, {i}, {y} * SCALE)")
            };
            let _ = writeln!(b, "        s{r} += {term};");
            let _ = writeln!(
                post,
                "{}",
                if pair_cols {
                    format!("    hook_store_sum2(2u * q, {i}, 2u * q + 1u, {i}, s{r});")
                } else {
                    format!("    hook_store_sum(q, {i}, s{r});")
                }
            );
        }
        let lo = if p.live_len > 0 {
            format!(
                "    let lrow = q * {}u;\n    let lc = live_at(lrow);\n    for (var c = 0u; c < lc; c++) {{\n        let g = live_at(lrow + 1u + c);\n",
                p.layout.groups() + 1
            )
        } else {
            format!("    for (var g = 0u; g < {}u; g++) {{\n", p.layout.groups())
        };
        let tq = "        let tq = g * fft_lay.bg + q;
";
        let _ = write!(
            f,
            "fn butterfly(q: u32, j: u32, base0: u32, k: u32, o: u32) {{\n{pre}{lo}\
             \x20       let base = base0 + g * fft_lay.bs1;\n{tq}{b}    }}\n{post}}}\n"
        );
        return f;
    }
    for (r, y) in out.iter().enumerate() {
        let i = format!("(o + {r}u * NS)");
        match (p.dst, pair_rows, pair_cols) {
            (Dst::Buffer(_), true, _) if ns == 1 => {
                // Butterfly j writes o + r, butterfly j + 1 writes o + RADIX + r: outputs r
                // and r + 1 of each are neighbours (o = j·RADIX even).
                if r % 2 == 1 {
                    let y0 = &out[r - 1];
                    let _ = writeln!(
                        b,
                        "    fft_dst[(base + o + {a}u) >> 1u] = vec4<f32>({y0}.xy, {y}.xy) * SCALE;\n    fft_dst[(base + o + RADIX + {a}u) >> 1u] = vec4<f32>({y0}.zw, {y}.zw) * SCALE;",
                        a = r - 1
                    );
                }
            }
            (Dst::Buffer(_), true, _) => {
                // Outputs o and o + 1 (NS even keeps k and k + 1 in one group; o even).
                let _ = writeln!(
                    b,
                    "    fft_dst[(base + o + {r}u * NS) >> 1u] = {y} * SCALE;"
                );
            }
            (Dst::Buffer(_), false, _) => {
                let _ = writeln!(b, "    fft_dst[base + {i} * fft_lay.es] = {y} * SCALE;");
            }
            (Dst::Hook, true, _) if ns == 1 => {
                if r % 2 == 1 {
                    let y0 = &out[r - 1];
                    let a = r - 1;
                    let _ = writeln!(
                        b,
                        "    hook_store2(base + o + {a}u, tq, o + {a}u, tq, o + {a}u + 1u, vec4<f32>({y0}.xy, {y}.xy) * SCALE);\n    hook_store2(base + o + RADIX + {a}u, tq, o + RADIX + {a}u, tq, o + RADIX + {a}u + 1u, vec4<f32>({y0}.zw, {y}.zw) * SCALE);"
                    );
                }
            }
            (Dst::Hook, true, _) => {
                let _ = writeln!(
                    b,
                    "    hook_store2(base + o + {r}u * NS, tq, o + {r}u * NS, tq, o + {r}u * NS + 1u, {y} * SCALE);"
                );
            }
            (Dst::Hook, false, true) => {
                let _ = writeln!(
                    b,
                    "    hook_store2(2u * (base + {i} * fft_lay.es), 2u * tq, {i}, 2u * tq + 1u, {i}, {y} * SCALE);"
                );
            }
            (Dst::Hook, false, false) => {
                let _ = writeln!(
                    b,
                    "    hook_store(base + {i} * fft_lay.es, tq, {i}, {y} * SCALE);"
                );
            }
            (Dst::Reduce, ..) => unreachable!("handled above"),
        }
    }
    let _ = write!(
        f,
        "fn butterfly(tq: u32, j: u32, base: u32, k: u32, o: u32) {{\n{b}}}\n"
    );
    f
}

/// The passes of a workgroup transform as generated functions `wg_pass_{dir}_{i}` and a
/// runner `fn wg_run_{dir}(lid: u32, cur0: u32) -> u32` returning the half of `sm` that holds
/// the result.
fn wg_passes(n: usize, radices: &[usize], dir: Direction, name: &str) -> String {
    let stock = Stockham::new(radices);
    let mut s = String::new();
    for (pi, p) in stock.passes.iter().enumerate() {
        let (r, ns) = (p.radix, p.ns);
        let mut b = String::new();
        let mut xs = Vec::new();
        for m in 0..r {
            let _ = writeln!(
                b,
                "        let x{m} = sm[s0 + j + {m}u * {nb}u];",
                nb = n / r
            );
            if ns > 1 && m > 0 {
                let _ = writeln!(
                    b,
                    "        let w{m} = fft_tw[{off}u + k * {rm1}u + {}u];\n        let xt{m} = cmul(x{m}, vec2<f32>(w{m}.x, {d:?} * w{m}.y));",
                    m - 1,
                    off = p.tw_offset,
                    rm1 = r - 1,
                    d = dir.sign()
                );
                xs.push(format!("xt{m}"));
            } else {
                xs.push(format!("x{m}"));
            }
        }
        let (code, out) = codegen::dft_code_lanes(&xs, dir, false);
        for line in code.lines() {
            b.push_str("    ");
            b.push_str(line);
            b.push('\n');
        }
        for (m, y) in out.iter().enumerate() {
            let _ = writeln!(b, "        sm[d0 + o + {m}u * {ns}u] = {y};");
        }
        let nb = n / r;
        let _ = write!(
            s,
            "fn wg_pass_{name}_{pi}(cur: u32, lid: u32) {{\n    let other = LEN - cur;\n\
             \x20   for (var bi = lid; bi < {nb}u * TPW; bi += WG) {{\n\
             \x20       let t = bi / {nb}u;\n        let j = bi % {nb}u;\n\
             \x20       let s0 = cur + t * N;\n        let d0 = other + t * N;\n\
             \x20       let k = j % {ns}u;\n        let o = (j / {ns}u) * {ns}u * {r}u + k;\n{b}    }}\n}}\n"
        );
    }
    let _ = write!(
        s,
        "fn wg_run_{name}(lid: u32, cur0: u32) -> u32 {{\n    var cur = cur0;\n"
    );
    for pi in 0..stock.passes.len() {
        let _ = write!(
            s,
            "    wg_pass_{name}_{pi}(cur, lid);\n    cur = LEN - cur;\n    workgroupBarrier();\n"
        );
    }
    s.push_str("    return cur;\n}\n");
    s
}

/// The kernel of a workgroup-memory transform (with its round trip or reducing store).
pub fn workgroup_kernel(
    w: &WorkgroupPlan,
    load: Option<&HookCode>,
    between: Option<&HookCode>,
    store: Option<&HookCode>,
) -> KernelSource {
    let n = w.n;
    let reduce = w.dst == Dst::Reduce;
    let mut bindings = Vec::new();
    let same = matches!((w.src, w.dst), (Src::Buffer(a), Dst::Buffer(b)) if a == b);
    if same {
        bindings.push(BindingDecl::new(
            "fft_data",
            "array<vec2<f32>>",
            Access::ReadWrite,
        ));
    } else {
        if let Src::Buffer(_) = w.src {
            bindings.push(BindingDecl::new(
                "fft_src",
                "array<vec2<f32>>",
                Access::Read,
            ));
        }
        if let Dst::Buffer(_) = w.dst {
            bindings.push(BindingDecl::new(
                "fft_dst",
                "array<vec2<f32>>",
                Access::ReadWrite,
            ));
        }
    }
    let twiddled = Stockham::new(&w.radices).passes.iter().any(|p| p.ns > 1);
    if twiddled {
        bindings.push(BindingDecl::new("fft_tw", "array<vec2<f32>>", Access::Read));
    }
    bindings.push(BindingDecl::new("fft_lay", "FftLayout", Access::Uniform));
    let mut tail = Vec::new();
    if w.live_len > 0 {
        tail.push(BindingDecl::new(
            "fft_live",
            format!("array<vec4<u32>, {}>", w.live_len),
            Access::Uniform,
        ));
    }
    let len = n * w.tpw;
    let sm = if reduce { 3 * n } else { 2 * len };
    let consts = format!(
        "const N: u32 = {n}u;\nconst TPW: u32 = {}u;\nconst WG: u32 = {}u;\nconst LEN: u32 = {len}u;\nconst SCALE_A: f32 = {:?};\n",
        w.tpw, w.wg, w.scale
    );
    let mut body = format!("var<workgroup> sm: array<vec2<f32>, {sm}>;\n");
    body.push_str(&live_fn(w.live_len));
    let back = match w.dir {
        Direction::Forward => Direction::Inverse,
        Direction::Inverse => Direction::Forward,
    };
    body.push_str(&wg_passes(n, &w.radices, w.dir, "a"));
    if w.round_trip {
        body.push_str(&wg_passes(n, &w.radices, back, "b"));
    }
    let src_name = if same { "fft_data" } else { "fft_src" };
    let dst_name = if same { "fft_data" } else { "fft_dst" };
    let load_expr = |a: &str, q: &str, i: &str| match w.src {
        Src::Buffer(_) => format!("{src_name}[{a}]"),
        Src::Hook => format!("hook_load({a}, {q}, {i})"),
    };
    let pos = if w.lane_t {
        "        let t = e % TPW;\n        let i = e / TPW;\n"
    } else {
        "        let i = e % N;\n        let t = e / N;\n"
    };
    let transform = if w.live_len > 0 { "live_at(q)" } else { "q" };
    if reduce {
        let groups = w.layout.groups();
        let (count, group) = if w.live_len > 0 {
            (
                format!("live_at(q * {}u)", groups + 1),
                format!("live_at(q * {}u + 1u + c)", groups + 1),
            )
        } else {
            (format!("{groups}u"), "c".to_string())
        };
        let _ = write!(
            body,
            "@compute @workgroup_size(WG)\nfn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>) {{\n\
             \x20   let q = wid.x + wid.y * fft_lay.grid_x;\n\
             \x20   if (q >= fft_lay.batch) {{\n        return;\n    }}\n\
             \x20   for (var e = lid; e < N; e += WG) {{\n        sm[2u * N + e] = vec2<f32>(0.0, 0.0);\n    }}\n\
             \x20   let count = {count};\n\
             \x20   for (var c = 0u; c < count; c++) {{\n\
             \x20       let g = {group};\n\
             \x20       let tq = g * fft_lay.bg + q;\n\
             \x20       let base = fft_lay.offset + g * fft_lay.bs1 + q * fft_lay.bs0;\n\
             \x20       workgroupBarrier();\n\
             \x20       for (var e = lid; e < N; e += WG) {{\n            sm[e] = {};\n        }}\n\
             \x20       workgroupBarrier();\n\
             \x20       let cur = wg_run_a(lid, 0u);\n\
             \x20       for (var e = lid; e < N; e += WG) {{\n\
             \x20           sm[2u * N + e] += hook_term(g, base + e * fft_lay.es, q, e, sm[cur + e] * SCALE_A);\n        }}\n\
             \x20   }}\n\
             \x20   for (var e = lid; e < N; e += WG) {{\n        hook_store_sum(q, e, sm[2u * N + e]);\n    }}\n}}\n",
            load_expr("base + e * fft_lay.es", "tq", "e")
        );
    } else {
        let store_stmt = |a: &str, v: &str| match w.dst {
            Dst::Buffer(_) => format!("{dst_name}[{a}] = {v};"),
            _ => format!("hook_store({a}, tt, i, {v});"),
        };
        let mut main = String::new();
        let _ = write!(
            main,
            "@compute @workgroup_size(WG)\nfn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>) {{\n\
             \x20   let q0 = (wid.x + wid.y * fft_lay.grid_x) * TPW;\n\
             \x20   for (var e = lid; e < LEN; e += WG) {{\n{pos}\
             \x20       let q = q0 + t;\n\
             \x20       if (q < fft_lay.batch) {{\n\
             \x20           let tt = {transform};\n\
             \x20           sm[t * N + i] = {};\n        }}\n    }}\n\
             \x20   workgroupBarrier();\n\
             \x20   var cur = wg_run_a(lid, 0u);\n",
            load_expr("fft_base(fft_lay, tt) + i * fft_lay.es", "tt", "i")
        );
        let scale_a = format!("{:?}", w.scale);
        let final_scale = if w.round_trip {
            let _ = write!(
                main,
                "    for (var e = lid; e < LEN; e += WG) {{\n{pos}\
                 \x20       let q = q0 + t;\n\
                 \x20       if (q < fft_lay.batch) {{\n\
                 \x20           let tt = {transform};\n\
                 \x20           let s = cur + t * N + i;\n\
                 \x20           sm[s] = hook_between(fft_base(fft_lay, tt) + i * fft_lay.es, tt, i, sm[s] * {scale_a});\n        }}\n    }}\n\
                 \x20   workgroupBarrier();\n\
                 \x20   cur = wg_run_b(lid, cur);\n"
            );
            format!("{:?}", w.scale_back)
        } else {
            scale_a
        };
        let _ = write!(
            main,
            "    for (var e = lid; e < LEN; e += WG) {{\n{pos}\
             \x20       let q = q0 + t;\n\
             \x20       if (q < fft_lay.batch) {{\n\
             \x20           let tt = {transform};\n\
             \x20           {}\n        }}\n    }}\n}}\n",
            store_stmt(
                "fft_base(fft_lay, tt) + i * fft_lay.es",
                &format!("sm[cur + t * N + i] * {final_scale}")
            )
        );
        body.push_str(&main);
    }
    bindings.extend(tail);
    let label = format!(
        "fft wg n={n} tpw={} {:?}{}{}{}{}",
        w.tpw,
        w.dir,
        if w.round_trip {
            format!(" round-trip:{}", between.map_or("?", |h| h.label.as_str()))
        } else {
            String::new()
        },
        if w.src == Src::Hook {
            format!(" load:{}", load.map_or("?", |h| h.label.as_str()))
        } else {
            String::new()
        },
        if matches!(w.dst, Dst::Hook | Dst::Reduce) {
            format!(" store:{}", store.map_or("?", |h| h.label.as_str()))
        } else {
            String::new()
        },
        if w.live_len > 0 { " live" } else { "" }
    );
    let hooks = [
        if w.src == Src::Hook { load } else { None },
        if w.round_trip { between } else { None },
        if matches!(w.dst, Dst::Hook | Dst::Reduce) {
            store
        } else {
            None
        },
    ];
    compose(label, &consts, bindings, &hooks, &body)
}

/// The kernel of one Bluestein element step.
pub fn bluestein_kernel(
    c: &BluesteinPlan,
    load: Option<&HookCode>,
    store: Option<&HookCode>,
) -> KernelSource {
    let mut bindings = Vec::new();
    let n = c.n;
    let consts = format!(
        "const N: u32 = {n}u;\nconst M: u32 = {}u;\nconst WG_X: u32 = {WG_X}u;\n",
        c.m
    );
    let head = "@compute @workgroup_size(WG_X)\nfn main(@builtin(global_invocation_id) gid: vec3<u32>) {\n    let flat = gid.x + gid.y * (fft_lay.grid_x * WG_X);\n";
    let body = match c.step {
        ChirpStep::Pre => {
            let load_expr = match c.src {
                Src::Hook => "hook_load(fft_base(fft_lay, q) + m * fft_lay.es, q, m)".to_string(),
                _ => {
                    bindings.push(BindingDecl::new(
                        "fft_src",
                        "array<vec2<f32>>",
                        Access::Read,
                    ));
                    "fft_src[fft_base(fft_lay, q) + m * fft_lay.es]".to_string()
                }
            };
            bindings.push(BindingDecl::new(
                "fft_chirped",
                "array<vec2<f32>>",
                Access::ReadWrite,
            ));
            bindings.push(BindingDecl::new(
                "fft_chirp",
                "array<vec2<f32>>",
                Access::Read,
            ));
            format!(
                "{head}    let q = flat / M;\n    let m = flat % M;\n    if (q >= fft_lay.batch) {{\n        return;\n    }}\n\
                 \x20   var v = vec2<f32>(0.0, 0.0);\n    if (m < N) {{\n        v = cmul({load_expr}, fft_chirp[m]);\n    }}\n\
                 \x20   fft_chirped[q * M + m] = v;\n}}\n"
            )
        }
        ChirpStep::Kernel => {
            bindings.push(BindingDecl::new(
                "fft_chirped",
                "array<vec2<f32>>",
                Access::ReadWrite,
            ));
            bindings.push(BindingDecl::new(
                "fft_kernel",
                "array<vec2<f32>>",
                Access::Read,
            ));
            format!(
                "{head}    let q = flat / M;\n    let m = flat % M;\n    if (q >= fft_lay.batch) {{\n        return;\n    }}\n\
                 \x20   fft_chirped[q * M + m] = cmul(fft_chirped[q * M + m], fft_kernel[m]);\n}}\n"
            )
        }
        ChirpStep::Post => {
            bindings.push(BindingDecl::new(
                "fft_chirped",
                "array<vec2<f32>>",
                Access::Read,
            ));
            bindings.push(BindingDecl::new(
                "fft_chirp",
                "array<vec2<f32>>",
                Access::Read,
            ));
            let st = match c.dst {
                Dst::Hook => "hook_store(a, q, k, v);".to_string(),
                _ => {
                    bindings.push(BindingDecl::new(
                        "fft_dst",
                        "array<vec2<f32>>",
                        Access::ReadWrite,
                    ));
                    "fft_dst[a] = v;".to_string()
                }
            };
            // Neighbouring invocations take neighbouring transforms (strided elements).
            format!(
                "{head}    let q = flat % fft_lay.batch;\n    let k = flat / fft_lay.batch;\n    if (k >= N) {{\n        return;\n    }}\n\
                 \x20   let a = fft_base(fft_lay, q) + k * fft_lay.es;\n\
                 \x20   let v = cmul(fft_chirped[q * M + k], fft_chirp[k]) * fft_lay.scale;\n    {st}\n}}\n"
            )
        }
    };
    bindings.push(BindingDecl::new("fft_lay", "FftLayout", Access::Uniform));
    let label = format!("fft bluestein n={n} {:?}", c.step);
    let hooks = [
        if c.step == ChirpStep::Pre && c.src == Src::Hook {
            load
        } else {
            None
        },
        if c.step == ChirpStep::Post && c.dst == Dst::Hook {
            store
        } else {
            None
        },
    ];
    compose(label, &consts, bindings, &hooks, &body)
}
