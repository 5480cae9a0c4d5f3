// butterworth_step (butterworth.wgsl) for coefficients e and e + 1 at once (e even; x: their
// phase differences), with the pair state accessors load_z_pair / store_z_pair (the state of a
// section for both as one vec4 (z1, z2, z1', z2')).
fn butterworth_step2(x0: vec2<f32>, e: u32) -> vec2<f32> {
    var x = x0;
    for (var s = 0u; s < NSEC; s++) {
        let p = ph_sos[2u * s];
        let a2 = ph_sos[2u * s + 1u].x;
        let z = load_z_pair(s, e);
        let y = p.x * x + z.xz;
        let z1 = p.y * x - p.w * y + z.yw;
        let z2 = p.z * x - a2 * y;
        store_z_pair(s, e, vec4<f32>(z1.x, z2.x, z1.y, z2.y));
        x = y;
    }
    return x;
}
