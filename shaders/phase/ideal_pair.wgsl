// ideal.wgsl for coefficients e and e + 1 at once (e even), with the pair accessors
// acc_get_pair / acc_set_pair (both accumulators of a bin as one vec4).
fn ideal_synth2(e: u32) -> vec2<f32> {
    var y = vec2<f32>(0.0, 0.0);
    for (var b = 0u; b < NBINS; b++) {
        let w = bin_tw(b);
        let a = acc_get_pair(b, e);
        y += vec2<f32>(a.x * w.x - a.y * w.y, a.z * w.x - a.w * w.y);
    }
    return ph_params.scale * y;
}
