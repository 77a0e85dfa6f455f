//! Rigid (and scaled, or general affine) transforms: the one home of the
//! row-major 4×4 ([`Mat4`]), the form the config, the logs and the CLI
//! carry placements, registrations and corrections in. Messages write it
//! flat, 16 numbers row by row ([`flat`]); the tracker's maths work on
//! nalgebra's [`Matrix4`] ([`to_matrix`], [`from_matrix`]).

use nalgebra::{Matrix4, Vector3};

/// Row-major 4×4 homogeneous transform: `m[row][column]`.
pub type Mat4 = [[f64; 4]; 4];

pub const IDENTITY: Mat4 =
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];

/// From the flat form, 16 numbers row by row.
pub fn from_flat(m: &[f64; 16]) -> Mat4 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[i * 4 + j]))
}

/// To the flat form, 16 numbers row by row.
pub fn to_flat(m: &Mat4) -> [f64; 16] {
    std::array::from_fn(|k| m[k / 4][k % 4])
}

/// `m` applied to an absolute point, each coordinate summed left to right
/// (`m[i][0]·x + m[i][1]·y + m[i][2]·z + m[i][3]`).
pub fn apply(m: &Mat4, p: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2] + m[i][3])
}

/// The inverse of a 4×4 transform (rigid, scaled or general affine), `None`
/// when it is singular: the caller decides what a singular placement means,
/// rather than this quietly answering identity.
pub fn inverse(m: &Mat4) -> Option<Mat4> {
    let inv = to_matrix(m).try_inverse()?;
    Some(from_matrix(&inv))
}

/// The nalgebra form, for the tracker's maths.
pub fn to_matrix(m: &Mat4) -> Matrix4<f64> {
    Matrix4::from_fn(|i, j| m[i][j])
}

/// Back from the nalgebra form.
pub fn from_matrix(m: &Matrix4<f64>) -> Mat4 {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

/// [`apply`] on the nalgebra form, as nalgebra multiplies: what the
/// tracker's residuals are computed with. Kept apart from [`apply`] so
/// each keeps the arithmetic its figures were made with.
pub fn apply_matrix(m: &Matrix4<f64>, p: &Vector3<f64>) -> Vector3<f64> {
    (m * p.push(1.0)).xyz()
}

/// The inverse of a transform the caller knows to be regular (a placement
/// the config validated or the tracker anchored, a correction it
/// accepted), identity should it not be: the tracker's maths then go on
/// with no correction rather than stop. Where a singular transform means
/// something, use [`inverse`].
pub fn inverse_or_identity(m: &Matrix4<f64>) -> Matrix4<f64> {
    m.try_inverse().unwrap_or_else(Matrix4::identity)
}

/// Serde for a [`Mat4`] in its flat form (`#[serde(with = "crate::transform::flat")]`):
/// written as 16 numbers row by row, read from exactly 16 numbers.
pub mod flat {
    use super::{Mat4, from_flat, to_flat};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(m: &Mat4, s: S) -> Result<S::Ok, S::Error> {
        to_flat(m).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Mat4, D::Error> {
        <[f64; 16]>::deserialize(d).map(|m| from_flat(&m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undoes_a_scaled_rotation_with_translation_and_refuses_a_singular_one() {
        let (s, c) = 0.3f64.sin_cos();
        let k = 1.02;
        let m = [
            [k * c, -k * s, 0.0, 450_000.0],
            [k * s, k * c, 0.0, 3_960_000.0],
            [0.0, 0.0, k, -30.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let inv = inverse(&m).unwrap();
        for (i, j) in (0..4).flat_map(|i| (0..4).map(move |j| (i, j))) {
            let p: f64 = (0..4).map(|l| inv[i][l] * m[l][j]).sum();
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((p - want).abs() < 1e-9, "({i}, {j}) {p}");
        }
        let mut flat = m;
        flat[2][2] = 0.0;
        assert_eq!(inverse(&flat), None);
    }
}
