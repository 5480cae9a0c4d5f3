// The phase slopes of one band group's pixels, the part of the displacement field's local
// spatial frequency that each band image contributes (phase_field.wgsl averages the
// reference's and the current image's): per pixel (i, j),
//   out = (arg(c(i, j+1) conj(c)) + arg(c conj(c(i, j-1))),
//          arg(c(i+1, j) conj(c)) + arg(c conj(c(i-1, j)))),  rad per two band pixels,
// neighbours modulo the size (a band is one period of a periodic image). Computed once per
// image and frame instead of once per window that covers the pixel (the windows of
// neighbouring points overlap, and every frame is solved two or three times).
// Host-supplied constant: WG. Bindings (declared by field): src (band group), slopes, fp
// (FieldParams; hb, wb and count are read).

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let e = gid.x + gid.y * nwg.x * WG;
    let area = fp.hb * fp.wb;
    if (e >= fp.count * area) {
        return;
    }
    let b = e / area;
    let a = e - b * area;
    let i = a / fp.wb;
    let j = a - i * fp.wb;
    let base = b * area;
    let c = src[e];
    let jp = src[base + i * fp.wb + (j + 1u) % fp.wb];
    let jm = src[base + i * fp.wb + (j + fp.wb - 1u) % fp.wb];
    let ip = src[base + ((i + 1u) % fp.hb) * fp.wb + j];
    let im = src[base + ((i + fp.hb - 1u) % fp.hb) * fp.wb + j];
    slopes[e] = vec2<f32>(
        carg(cmul(jp, cconj(c))) + carg(cmul(c, cconj(jm))),
        carg(cmul(ip, cconj(c))) + carg(cmul(c, cconj(im))),
    );
}
