// Full-frame steps around the pyramid.
// MODE 0 (load):     spectrum[i] = (real[src(i)], 0) over the padded grid; src maps a padded
//                    pixel into the frame (PAD 0 none, 1 zero outside, 2 half-sample reflect,
//                    3 edge replicate)
// MODE 1 (residual): acc[i] = spectrum[i] * resid[i]   (resid = lo^2, + hi^2 with --keep-highpass)
// MODE 2 (store):    real[j] = acc[pos(j)].x over the frame: the frame's window of the padded
//                    grid (after the inverse FFT)
// MODE 3 (clear):    acc[i] = 0                       (a partial collapse without residual)
// Host-supplied constants: MODE, WG_X.

struct FrameParams {
    n: u32,        // elements this dispatch covers (padded grid; frame pixels for MODE 2)
    grid_x: u32,
    full_w: u32,   // padded grid columns
    inner_h: u32,  // frame rows
    inner_w: u32,  // frame columns
    top: u32,      // rows above the frame
    left: u32,     // columns left of the frame
    pad_mode: u32, // 0 none, 1 zero, 2 reflect, 3 replicate
}

// Half-sample symmetric index into 0..n (period 2n).
fn reflect_index(x: i32, n: i32) -> i32 {
    let p = 2 * n;
    var m = x % p;
    if (m < 0) {
        m = m + p;
    }
    if (m >= n) {
        m = p - 1 - m;
    }
    return m;
}

@group(0) @binding(0) var<storage, read_write> spectrum: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read> resid: array<f32>;
@group(0) @binding(2) var<storage, read_write> acc: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read_write> real: array<f32>;
@group(0) @binding(4) var<uniform> fp: FrameParams;

@compute @workgroup_size(WG_X)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * (fp.grid_x * WG_X);
    if (i >= fp.n) {
        return;
    }
    if (MODE == 0u) {
        let y = i32(i / fp.full_w) - i32(fp.top);
        let x = i32(i % fp.full_w) - i32(fp.left);
        let h = i32(fp.inner_h);
        let w = i32(fp.inner_w);
        var v = 0.0;
        if (fp.pad_mode == 2u) {
            v = real[u32(reflect_index(y, h) * w + reflect_index(x, w))];
        } else if (fp.pad_mode == 3u) {
            v = real[u32(clamp(y, 0, h - 1) * w + clamp(x, 0, w - 1))];
        } else if (y >= 0 && y < h && x >= 0 && x < w) {
            v = real[u32(y * w + x)];
        }
        spectrum[i] = vec2<f32>(v, 0.0);
    } else if (MODE == 1u) {
        acc[i] = spectrum[i] * resid[i];
    } else if (MODE == 2u) {
        let r = i / fp.inner_w + fp.top;
        let c = i % fp.inner_w + fp.left;
        real[i] = acc[r * fp.full_w + c].x;
    } else {
        acc[i] = vec2<f32>(0.0, 0.0);
    }
}
