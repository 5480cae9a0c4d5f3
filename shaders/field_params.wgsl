// The displacement field's uniform (host struct: field::FieldParams): band group size, points,
// band px per frame px, window half-extents in band px.
struct FieldParams {
    hb: u32,
    wb: u32,
    count: u32,
    npts: u32,
    sx: f32,
    sy: f32,
    rx: f32,
    ry: f32,
}
