// Amplitude-weighted Gaussian blur of the filtered phase, per band image (hb × wb, K images):
// dphi <- blur(dphi * w) / blur(w), w = |c| + 1e-12. Separable Gaussian over +-RADIUS with
// circular borders (cropped bands are periodic; Wadhwa et al. use imfilter 'circular').
// MODE 0: horizontal pass, (dphi*|c|, |c|) -> tmp.   MODE 1: vertical pass, tmp -> dphi.
// Host-supplied constants: MODE, RADIUS, WG_X, WQ = ceil((RADIUS + 1) / 4). The weights are a
// uniform, four to a vec4 (every lane reads the same tap; llvmpipe loads a storage buffer lane
// by lane even then), and the circular index wraps with a compare (an integer `%` per tap is a
// scalar division per lane on a CPU adapter); the `%` runs only where a tap leaves the band
// twice over (RADIUS ≥ the band's side).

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

// (x + d) mod len for x in [0, len) and |d| < len: one compare each way, no division.
fn wrap_near(x: i32, d: i32, len: i32) -> u32 {
    var y = x + d;
    y = select(y, y + len, y < 0);
    y = select(y, y - len, y >= len);
    return u32(y);
}

// (x + d) mod len for any d.
fn wrap_far(x: i32, d: i32, len: i32) -> u32 {
    return u32(((x + d) % len + len) % len);
}

fn tap_near(d: i32, base: u32, i: i32, j: i32) -> vec2<f32> {
    if (MODE == 0u) {
        let idx = base + u32(i) * bl.wb + wrap_near(j, d, i32(bl.wb));
        let a = length(coef[idx]) + 1e-12;
        return vec2<f32>(dphi[idx] * a, a);
    }
    return tmp[base + wrap_near(i, d, i32(bl.hb)) * bl.wb + u32(j)];
}

fn tap_far(d: i32, base: u32, i: i32, j: i32) -> vec2<f32> {
    if (MODE == 0u) {
        let idx = base + u32(i) * bl.wb + wrap_far(j, d, i32(bl.wb));
        let a = length(coef[idx]) + 1e-12;
        return vec2<f32>(dphi[idx] * a, a);
    }
    return tmp[base + wrap_far(i, d, i32(bl.hb)) * bl.wb + u32(j)];
}

@compute @workgroup_size(WG_X)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let flat = gid.x + gid.y * (bl.grid_x * WG_X);
    let area = bl.hb * bl.wb;
    if (flat >= area * bl.k) {
        return;
    }
    let base = (flat / area) * area;
    let e = flat % area;
    let i = i32(e / bl.wb);
    let j = i32(e % bl.wb);
    // The side the taps run along: wrapping without a division needs RADIUS < side.
    var acc = tap_near(0, base, i, j) * weights[0].x;
    if (RADIUS < select(bl.hb, bl.wb, MODE == 0u)) {
        for (var k = 1u; k <= RADIUS; k++) {
            let w = weights[k >> 2u][k & 3u];
            acc += w * (tap_near(i32(k), base, i, j) + tap_near(-i32(k), base, i, j));
        }
    } else {
        for (var k = 1u; k <= RADIUS; k++) {
            let w = weights[k >> 2u][k & 3u];
            acc += w * (tap_far(i32(k), base, i, j) + tap_far(-i32(k), base, i, j));
        }
    }
    if (MODE == 0u) {
        tmp[flat] = acc;
    } else {
        dphi[flat] = acc.x / acc.y;
    }
}
