// ideal_accumulate.wgsl for coefficients e and e + 1 at once (e even), with acc_get_pair /
// acc_set_pair.
fn ideal_accumulate2(x: vec2<f32>, e: u32) {
    for (var b = 0u; b < NBINS; b++) {
        let w = bin_tw(b);
        acc_set_pair(b, e, acc_get_pair(b, e) + vec4<f32>(x.x * w, x.y * w));
    }
}

