// Complex arithmetic on vec2<f32> = (re, im).

fn cmul(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

fn cconj(a: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(a.x, -a.y);
}

fn cabs2(a: vec2<f32>) -> f32 {
    return a.x * a.x + a.y * a.y;
}

// exp(i theta)
fn cexpi(theta: f32) -> vec2<f32> {
    return vec2<f32>(cos(theta), sin(theta));
}

// arg(a) = atan2(a.y, a.x) in [-pi, pi] (0 for a = 0), branch-free: llvmpipe runs the built-in
// atan2 about 8 ns per element, this in well under 1 ns; error <= 2.9e-7 rad (the f32 rounding
// of the result near pi dominates; measured against f64 over 2e6 random arguments). Octant
// reduction to |t| <= tan(pi/8), then atan(t) = t * P(t^2) with a least-squares-minimax fit.
fn carg(a: vec2<f32>) -> f32 {
    let ax = abs(a.x);
    let ay = abs(a.y);
    let mx = max(ax, ay);
    let mn = min(ax, ay);
    let q = select(mn / mx, 0.0, mx == 0.0);
    let big = q > 0.41421356;
    let t = select(q, (q - 1.0) / (q + 1.0), big);
    let s = t * t;
    var p = -0.05837518;
    p = p * s + 0.10480423;
    p = p * s - 0.14224122;
    p = p * s + 0.19997019;
    p = p * s - 0.33333272;
    p = p * s + 1.0;
    var r = p * t + select(0.0, 0.78539816, big);
    r = select(r, 1.57079633 - r, ay > ax);
    r = select(r, 3.14159265 - r, a.x < 0.0);
    return select(r, -r, a.y < 0.0);
}

// Two complex numbers (re, im, re', im') times the same b.
fn cmul_pair(a: vec4<f32>, b: vec2<f32>) -> vec4<f32> {
    return a * b.x + a.yxwz * (b.y * vec4<f32>(-1.0, 1.0, -1.0, 1.0));
}

// Two complex numbers (re, im, re', im') times b and b' respectively.
fn cmul_pair2(a: vec4<f32>, b: vec2<f32>, b2: vec2<f32>) -> vec4<f32> {
    return vec4<f32>(cmul(a.xy, b), cmul(a.zw, b2));
}
