// Amplitude-weighted Gaussian blur of the filtered phase, per band image (hb × wb, K images):
// dphi <- blur(dphi * w) / blur(w), w = |c| + 1e-12. Separable Gaussian over +-RADIUS with
// circular borders (cropped bands are periodic; Wadhwa et al. use imfilter 'circular').
// The horizontal pass reads (dphi * |c|, |c|) and writes them blurred along rows to bl_tmp;
// the vertical pass blurs bl_tmp along columns and writes the ratio to the phase. Each
// invocation computes OUT consecutive outputs along the pass's direction from the
// 2·RADIUS + OUT inputs they share (on llvmpipe every storage access is a loop over the lanes,
// so loads are the cost). The weights are a uniform, four to a vec4, zero beyond RADIUS. The
// circular index wraps with a compare where the taps stay within one period
// (RADIUS + OUT ≤ the side), else with an integer `%`.
// The composing module (phase::blur) declares the bindings, the constants RADIUS, OUT, WQ,
// WG_X and HORIZONTAL, and the functions blur_input(base, line, p) -> vec2<f32> and
// blur_output(base, line, q, v).

// Host struct: phase::blur::BlurParams.
struct BlurParams {
    hb: u32,
    wb: u32,
    k: u32,
    grid_x: u32,
}

fn weight(k: u32) -> f32 {
    return bl_weights[k >> 2u][k & 3u];
}

// (x + d) mod len for x in [0, len) and |d| < len: one compare each way, no division.
fn wrap_near(x: i32, d: i32, len: i32) -> i32 {
    var y = x + d;
    y = select(y, y + len, y < 0);
    y = select(y, y - len, y >= len);
    return y;
}

// (x + d) mod len for any d.
fn wrap_far(x: i32, d: i32, len: i32) -> i32 {
    return ((x + d) % len + len) % len;
}

@compute @workgroup_size(WG_X)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let flat = gid.x + gid.y * (bl_params.grid_x * WG_X);
    // Lines run across the pass (rows horizontally, columns vertically); each has `blocks`
    // blocks of OUT outputs.
    var len: u32;
    var lines: u32;
    if (HORIZONTAL) {
        len = bl_params.wb;
        lines = bl_params.hb;
    } else {
        len = bl_params.hb;
        lines = bl_params.wb;
    }
    let blocks = (len + OUT - 1u) / OUT;
    let per_image = lines * blocks;
    if (flat >= per_image * bl_params.k) {
        return;
    }
    let img = flat / per_image;
    let r = flat - img * per_image;
    let line = r / blocks;
    let p0 = i32((r - line * blocks) * OUT);
    let base = img * bl_params.hb * bl_params.wb;
    var acc: array<vec2<f32>, OUT>;
    for (var o = 0u; o < OUT; o++) {
        acc[o] = vec2<f32>(0.0, 0.0);
    }
    let near = RADIUS + OUT <= len;
    for (var t = 0u; t < 2u * RADIUS + OUT; t++) {
        let d = i32(t) - i32(RADIUS);
        var p: i32;
        if (near) {
            p = wrap_near(p0, d, i32(len));
        } else {
            p = wrap_far(p0, d, i32(len));
        }
        let v = blur_input(base, line, p);
        // Output o sits at p0 + o: this input is at offset d - o from it.
        for (var o = 0u; o < OUT; o++) {
            acc[o] += weight(u32(abs(d - i32(o)))) * v;
        }
    }
    for (var o = 0u; o < OUT; o++) {
        let q = u32(p0) + o;
        if (q < len) {
            blur_output(base, line, q, acc[o]);
        }
    }
}
