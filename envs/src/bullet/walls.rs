//! The Circle task's octagon of walls (`Octagon` world: eight boxes centred 12 m from the origin).

/// Apothem of the octagon the agent's centre stays inside (inner face 11.9 m - 0.5 m).
const OCTAGON_APOTHEM: f64 = 11.4;

/// Pushes a planar position back inside the octagon; returns the wall normals it touched so the
/// caller can remove the velocity into them.
pub(crate) fn octagon_contacts(x: &mut f64, y: &mut f64, mut on_contact: impl FnMut(f64, f64)) {
    for k in 0..8 {
        let angle = k as f64 * std::f64::consts::FRAC_PI_4;
        let (nx, ny) = (angle.cos(), angle.sin());
        let depth = *x * nx + *y * ny - OCTAGON_APOTHEM;
        if depth > 0.0 {
            *x -= depth * nx;
            *y -= depth * ny;
            on_contact(nx, ny);
        }
    }
}
