//! Small rotations: the sub-step's exponential map, PyBullet's roll and pitch.

use nalgebra::{UnitQuaternion, Vector3};

/// `1 / (2k)!`, k = 0..6.
const COS_SERIES: [f64; 7] =
    [1.0, 0.5, 1.0 / 24.0, 1.0 / 720.0, 1.0 / 40_320.0, 1.0 / 3_628_800.0, 1.0 / 479_001_600.0];
/// `1 / (2 (2k+1)!)`, k = 0..6.
const SINC_SERIES: [f64; 7] = [
    0.5,
    1.0 / 12.0,
    1.0 / 240.0,
    1.0 / 10_080.0,
    1.0 / 725_760.0,
    1.0 / 79_833_600.0,
    1.0 / 12_454_041_600.0,
];

/// The rotation by the scaled axis `a` (angle `|a|`), `UnitQuaternion::from_scaled_axis` without
/// its square root and `sin_cos`: for the angles of one sub-step (below 0.5 rad) the half-angle
/// cosine and `sin(|a|/2) / |a|` are their Taylor series in `|a|^2`, to the term below 1e-19.
pub(super) fn rotation_by(a: &Vector3<f64>) -> UnitQuaternion<f64> {
    let t = a.norm_squared() / 4.0;
    if t > 0.0625 {
        return UnitQuaternion::from_scaled_axis(*a);
    }
    // cos x = sum (-t)^k / (2k)!, sin x / (2x) = sum (-t)^k / (2 (2k+1)!) for x^2 = t, k <= 6,
    // each by Estrin's scheme (pairs of terms, then powers u^2, u^4): a short chain of dependent
    // products, which is what a sub-step waits on.
    let (u, u2) = (-t, t * t);
    let u4 = u2 * u2;
    let series = |c: &[f64; 7]| {
        let (p01, p23, p45) = (c[0] + c[1] * u, c[2] + c[3] * u, c[4] + c[5] * u);
        (p01 + u2 * p23) + u4 * (p45 + u2 * c[6])
    };
    let (cos, sinc) = (series(&COS_SERIES), series(&SINC_SERIES));
    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(cos, a.x * sinc, a.y * sinc, a.z * sinc))
}

/// A vector with each component uniform in [-1, 1), for the tests' random rotations.
#[cfg(test)]
pub(super) fn random_unit_box_vector(rng: &mut impl rand::Rng) -> Vector3<f64> {
    Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
}

/// Roll and pitch as PyBullet's `getEulerFromQuaternion` gives them.
pub(crate) fn roll_pitch(q: &UnitQuaternion<f64>) -> (f64, f64) {
    let (x, y, z, w) = (q.i, q.j, q.k, q.w);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    (roll, pitch)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sub_step_rotation_is_the_exponential_map() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        for _ in 0..5000 {
            let dir = random_unit_box_vector(&mut rng);
            // Both branches: the series below 0.5 rad, nalgebra's above.
            let a = dir * rng.random_range(0.0..1.0);
            let (ours, exact) = (rotation_by(&a), UnitQuaternion::from_scaled_axis(a));
            assert!((ours.coords - exact.coords).amax() < 1e-15, "{a:?}: {ours:?} vs {exact:?}");
        }
        assert_eq!(rotation_by(&Vector3::zeros()), UnitQuaternion::identity());
    }
}
