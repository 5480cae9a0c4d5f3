// Lagrangian rendering: frame t with its content moved by alpha times the band-passed field.
// The field (per grid node: u = (ux, uy), the displacement of the reference's content in frame
// t, and b = (bx, by), u through the temporal band-pass; frame px, in the reference frame's
// pixels) is bilinear between nodes at (x0 + step j, y0 + step i). Content at reference
// position x is at x + u(x) in frame t and must appear at y = x + u(x) + alpha b(x). Per output
// pixel y the inverse is found by fixed-point iteration x <- y - u(x) - alpha b(x) (the iterate
// with the smallest residual is kept where it does not converge: folds at leading edges), and
// the output is frame t at y - alpha b(x), bicubic (Catmull-Rom), edge pixels repeated
// outside the frame, so revealed background is the frame's own neighbourhood, never black.
// Pixel (i, j) is at (x, y) = (j, i), the field's convention.
// Host-supplied constants: WG (host struct: lagrangian::WarpParams).

struct WarpParams {
    width: u32,
    height: u32,
    gw: u32,
    gh: u32,
    x0: f32,
    y0: f32,
    inv_step: f32,
    alpha: f32,
    iterations: u32,
    planes: u32,
    grid_x: u32,
    pad0: u32,
}

// Bindings (declared by lagrangian): src (planes x height x width), field (gh x gw nodes),
// dst (planes x height x width), wp.

fn node(i: u32, j: u32) -> vec4<f32> {
    return field[i * wp.gw + j];
}

fn sample_field(p: vec2<f32>) -> vec4<f32> {
    let g = vec2<f32>((p.x - wp.x0) * wp.inv_step, (p.y - wp.y0) * wp.inv_step);
    let gx = clamp(g.x, 0.0, f32(wp.gw - 1u));
    let gy = clamp(g.y, 0.0, f32(wp.gh - 1u));
    let j0 = u32(floor(gx));
    let i0 = u32(floor(gy));
    let j1 = min(j0 + 1u, wp.gw - 1u);
    let i1 = min(i0 + 1u, wp.gh - 1u);
    let fx = gx - f32(j0);
    let fy = gy - f32(i0);
    let top = mix(node(i0, j0), node(i0, j1), fx);
    let bot = mix(node(i1, j0), node(i1, j1), fx);
    return mix(top, bot, fy);
}

// Catmull-Rom weights for taps at -1, 0, 1, 2 around a fraction t.
fn cubic(t: f32) -> vec4<f32> {
    let t2 = t * t;
    let t3 = t2 * t;
    return vec4<f32>(
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    );
}

fn pixel(base: u32, i: i32, j: i32) -> f32 {
    let ii = u32(clamp(i, 0, i32(wp.height) - 1));
    let jj = u32(clamp(j, 0, i32(wp.width) - 1));
    return src[base + ii * wp.width + jj];
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let idx = gid.x + gid.y * wp.grid_x * WG;
    let n = wp.width * wp.height;
    if (idx >= n) {
        return;
    }
    let y = vec2<f32>(f32(idx % wp.width), f32(idx / wp.width));
    var x = y;
    var best = y;
    var best_r = 3.0e38;
    for (var k = 0u; k < wp.iterations; k++) {
        let f = sample_field(x);
        let r = y - x - f.xy - wp.alpha * f.zw;
        let r2 = dot(r, r);
        if (r2 < best_r) {
            best_r = r2;
            best = x;
        }
        x = y - f.xy - wp.alpha * f.zw;
    }
    let f = sample_field(x);
    let r = y - x - f.xy - wp.alpha * f.zw;
    if (dot(r, r) < best_r) {
        best = x;
    }
    let s = y - wp.alpha * sample_field(best).zw;
    let fl = floor(s);
    let wx = cubic(s.x - fl.x);
    let wy = cubic(s.y - fl.y);
    let j = i32(fl.x);
    let i = i32(fl.y);
    for (var p = 0u; p < wp.planes; p++) {
        let base = p * n;
        var acc = 0.0;
        for (var a = 0; a < 4; a++) {
            let row = wx[0] * pixel(base, i + a - 1, j - 1) + wx[1] * pixel(base, i + a - 1, j)
                + wx[2] * pixel(base, i + a - 1, j + 1) + wx[3] * pixel(base, i + a - 1, j + 2);
            acc += wy[a] * row;
        }
        dst[base + idx] = acc;
    }
}
