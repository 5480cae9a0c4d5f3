// Amplitude-weighted Gaussian blur of the filtered phase, per band image (hb × wb, K images):
// dphi <- blur(dphi * w) / blur(w), w = |c| + 1e-12. Separable Gaussian over +-RADIUS with
// circular borders (cropped bands are periodic; Wadhwa et al. use imfilter 'circular').
// MODE 0: horizontal pass, (dphi*|c|, |c|) -> tmp.   MODE 1: vertical pass, tmp -> dphi.
// Each invocation computes OUT consecutive outputs along the pass's direction from the
// 2·RADIUS + OUT inputs they share (on llvmpipe every storage access is a loop over the lanes,
// so loads are the cost). The weights are a uniform, four to a vec4, zero beyond RADIUS
// (every lane reads the same tap; llvmpipe loads a storage buffer lane by lane even then). The
// circular index wraps with a compare where the taps stay within one period
// (RADIUS + OUT ≤ the side), else with an integer `%`.
// Host-supplied constants: MODE, RADIUS, OUT, WQ = ceil((RADIUS + OUT) / 4), WG_X.

struct BlurParams {
    hb: u32,
    wb: u32,
    k: u32,
    grid_x: u32,
}

@group(0) @binding(0) var<storage, read> coef: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read_write> dphi: array<f32>;
@group(0) @binding(2) var<storage, read_write> tmp: array<vec2<f32>>;
@group(0) @binding(3) var<uniform> weights: array<vec4<f32>, WQ>;
@group(0) @binding(4) var<uniform> bl: BlurParams;

fn weight(k: u32) -> f32 {
    return weights[k >> 2u][k & 3u];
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

// Input at position p (already wrapped) along the pass's direction of line `line`.
fn input(base: u32, line: u32, p: i32) -> vec2<f32> {
    if (MODE == 0u) {
        let idx = base + line * bl.wb + u32(p);
        let a = length(coef[idx]) + 1e-12;
        return vec2<f32>(dphi[idx] * a, a);
    }
    return tmp[base + u32(p) * bl.wb + line];
}

@compute @workgroup_size(WG_X)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let flat = gid.x + gid.y * (bl.grid_x * WG_X);
    // Lines run across the pass (rows for MODE 0, columns for MODE 1); each has `blocks`
    // blocks of OUT outputs.
    var len: u32;
    var lines: u32;
    if (MODE == 0u) {
        len = bl.wb;
        lines = bl.hb;
    } else {
        len = bl.hb;
        lines = bl.wb;
    }
    let blocks = (len + OUT - 1u) / OUT;
    let per_image = lines * blocks;
    if (flat >= per_image * bl.k) {
        return;
    }
    let img = flat / per_image;
    let r = flat - img * per_image;
    let line = r / blocks;
    let p0 = i32((r - line * blocks) * OUT);
    let base = img * bl.hb * bl.wb;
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
        let v = input(base, line, p);
        // Output o sits at p0 + o: this input is at offset d - o from it.
        for (var o = 0u; o < OUT; o++) {
            acc[o] += weight(u32(abs(d - i32(o)))) * v;
        }
    }
    for (var o = 0u; o < OUT; o++) {
        let q = u32(p0) + o;
        if (q < len) {
            if (MODE == 0u) {
                tmp[base + line * bl.wb + q] = acc[o];
            } else {
                dphi[base + q * bl.wb + line] = acc[o].x / acc[o].y;
            }
        }
    }
}
