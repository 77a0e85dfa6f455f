//! 4×4 row-major homogeneous transforms, the form the config, the logs and
//! the CLI carry placements and registrations in.

/// The inverse of a 4×4 transform (rigid, scaled or general affine), `None`
/// when it is singular: the caller decides what a singular placement means,
/// rather than this quietly answering identity.
pub fn inverse(m: &[[f64; 4]; 4]) -> Option<[[f64; 4]; 4]> {
    let inv = nalgebra::Matrix4::from_fn(|i, j| m[i][j]).try_inverse()?;
    Some(std::array::from_fn(|i| std::array::from_fn(|j| inv[(i, j)])))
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
