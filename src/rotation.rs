//! Rotations: Euler parameters (the paper's p), skew matrices, the exponential map used for
//! virtual rotations, and the projection of a nearly orthonormal matrix onto SO(3).
//!
//! Orientation unknowns are varied as rotation vectors and applied with `exp`, so that a frame
//! stays exactly a rotation however many Newton steps move it (RBDL's lesson: orientations need an
//! update that keeps them rotations, not an addition to four numbers).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The tilde operator: `skew(a) * b == a.cross(&b)`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Rotation matrix of a rotation vector (axis times angle, radians).
pub fn exp(w: &Vector3<f64>) -> Matrix3<f64> {
    Rotation3::new(*w).into_inner()
}

/// Rotation vector of a rotation matrix (inverse of [`exp`], angle in [0, pi]).
/// Accurate for small angles too (through the quaternion and atan2, not acos of the trace).
pub fn log(r: &Matrix3<f64>) -> Vector3<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let (w, v) = if q.w < 0.0 { (-q.w, -q.imag()) } else { (q.w, q.imag()) };
    let s = v.norm();
    if s < 1e-300 {
        return v * 2.0;
    }
    v * (2.0 * s.atan2(w) / s)
}

/// Rotation about z, y and x (the joint motions `Rz(q)`, `Ry(q)`, `Rx(q)`).
pub fn rot_z(q: f64) -> Matrix3<f64> {
    let (s, c) = q.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}
/// The rotation by `q` about y.
pub fn rot_y(q: f64) -> Matrix3<f64> {
    let (s, c) = q.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}
/// The rotation by `q` about x.
pub fn rot_x(q: f64) -> Matrix3<f64> {
    let (s, c) = q.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// `A = (2 e0^2 - 1) I + 2 (e e^T + e0 e~)` for unit Euler parameters `[e0, e1, e2, e3]`.
pub fn matrix_from_euler(p: &[f64; 4]) -> Matrix3<f64> {
    let e0 = p[0];
    let e = Vector3::new(p[1], p[2], p[3]);
    Matrix3::identity() * (2.0 * e0 * e0 - 1.0) + (e * e.transpose() + skew(&e) * e0) * 2.0
}

/// Euler parameters `[e0, e1, e2, e3]` of a rotation matrix, with the sign chosen so that the
/// first non-zero parameter is positive (p and -p are the same rotation).
pub fn euler_from_matrix(r: &Matrix3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let mut p = [q.w, q.i, q.j, q.k];
    let first = p.iter().copied().find(|v| v.abs() > 1e-12).unwrap_or(1.0);
    if first < 0.0 {
        for v in &mut p {
            *v = -*v;
        }
    }
    p
}

/// How far a matrix may be from SO(3) (Frobenius norm of the difference to the nearest rotation)
/// before it is refused rather than projected. The paper prints C12 to four digits, which puts it
/// about 1e-4 away.
pub const MAX_ROTATION_DISTANCE: f64 = 1e-2;
/// Below this distance a matrix is taken as it is, without a warning.
pub const SILENT_ROTATION_DISTANCE: f64 = 1e-9;
/// How far the norm of four Euler parameters may be from one before they are refused rather than
/// normalised.
pub const MAX_EULER_NORM_ERROR: f64 = 1e-3;

/// Why values are not a rotation.
#[derive(Clone, Debug, PartialEq)]
pub enum RotationError {
    /// An entry is NaN or infinite.
    NotFinite,
    /// A matrix with this determinant (a rotation has +1).
    Determinant(f64),
    /// The SVD of the matrix did not converge.
    NoSvd,
    /// The nearest orthogonal matrix is a reflection.
    Reflection,
    /// Euler parameters of this norm (at most [`MAX_EULER_NORM_ERROR`] from one is normalised).
    EulerNorm(f64),
    /// A matrix this far (Frobenius) from the nearest rotation (at most
    /// [`MAX_ROTATION_DISTANCE`] is projected).
    TooFar(f64),
    /// This many values: a rotation takes 4 Euler parameters or 9 matrix entries.
    Count(usize),
}

impl std::fmt::Display for RotationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            RotationError::NotFinite => write!(f, "a rotation must have finite entries"),
            RotationError::Determinant(d) => write!(f, "matrix has determinant {d:.4} (a rotation has +1)"),
            RotationError::NoSvd => write!(f, "SVD of the matrix failed"),
            RotationError::Reflection => write!(f, "matrix is a reflection, not a rotation"),
            RotationError::EulerNorm(n) => write!(f, "Euler parameters must have unit norm, these have norm {n:.6}"),
            RotationError::TooFar(d) => write!(
                f,
                "matrix is {d:.3e} away from the nearest rotation (at most {MAX_ROTATION_DISTANCE:e} is projected)"
            ),
            RotationError::Count(n) => write!(f, "a rotation takes 4 Euler parameters or 9 matrix entries, not {n}"),
        }
    }
}

impl std::error::Error for RotationError {}

/// The nearest rotation to `m` (polar decomposition through the SVD) and the Frobenius distance
/// to it. Errors if `m` is a reflection, degenerate, or not finite.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Result<(Matrix3<f64>, f64), RotationError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(RotationError::NotFinite);
    }
    if m.determinant() <= 0.0 {
        return Err(RotationError::Determinant(m.determinant()));
    }
    let svd = m.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Err(RotationError::NoSvd);
    };
    let r = u * vt;
    if r.determinant() <= 0.0 {
        return Err(RotationError::Reflection);
    }
    Ok((r, (m - r).norm()))
}

/// A rotation from user input: 4 Euler parameters or 9 row-major matrix entries. Near-unit Euler
/// parameters are normalised and near-orthonormal matrices projected; the returned string, if
/// any, is a warning to show the user.
pub fn rotation_from_values(values: &[f64]) -> Result<(Matrix3<f64>, Option<String>), RotationError> {
    if values.iter().any(|v| !v.is_finite()) {
        return Err(RotationError::NotFinite);
    }
    match values.len() {
        4 => {
            let n = values.iter().map(|v| v * v).sum::<f64>().sqrt();
            if (n - 1.0).abs() > MAX_EULER_NORM_ERROR {
                return Err(RotationError::EulerNorm(n));
            }
            let p = [values[0] / n, values[1] / n, values[2] / n, values[3] / n];
            let warning = ((n - 1.0).abs() > 1e-12).then(|| format!("Euler parameters of norm {n:.8} normalised"));
            Ok((matrix_from_euler(&p), warning))
        }
        9 => {
            let m = Matrix3::from_row_slice(values);
            let (r, d) = nearest_rotation(&m)?;
            if d > MAX_ROTATION_DISTANCE {
                return Err(RotationError::TooFar(d));
            }
            let warning = (d > SILENT_ROTATION_DISTANCE)
                .then(|| format!("matrix projected to the nearest rotation (distance {d:.2e})"));
            Ok((r, warning))
        }
        n => Err(RotationError::Count(n)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_matrix_round_trip_and_paper_c43() {
        // C43 of the paper (Eq. 53) has Euler parameters [0.7071, 0.7071, 0, 0] (Table 2, P3).
        let c43 = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        let p = euler_from_matrix(&c43);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for (a, b) in p.iter().zip([h, h, 0.0, 0.0]) {
            assert!((a - b).abs() < 1e-12, "{p:?}");
        }
        assert!((matrix_from_euler(&p) - c43).norm() < 1e-12);
    }

    #[test]
    fn exp_log_and_skew_agree() {
        let w = Vector3::new(0.3, -0.2, 0.9);
        let r = exp(&w);
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
        assert!((log(&r) - w).norm() < 1e-14);
        let b = Vector3::new(1.0, 2.0, -3.0);
        assert!((skew(&w) * b - w.cross(&b)).norm() < 1e-15);
        // d/dt exp(t w) at 0 is skew(w)
        let h = 1e-7;
        let d = (exp(&(w * h)) - Matrix3::identity()) / h;
        assert!((d - skew(&w)).norm() < 1e-6);
    }

    /// Down to the smallest angles (the last below the branch that skips the division by the
    /// sine), `log` of a turn about z by `a` is `a` on z, to the rounding.
    #[test]
    fn log_of_small_turns_is_their_angle() {
        for a in [0.5, 1e-5, 1e-150, 1e-299, 2e-301] {
            let w = log(&rot_z(a));
            assert!(w.x == 0.0 && w.y == 0.0 && (w.z - a).abs() <= 4.0 * f64::EPSILON * a, "{a:e}: {w:?}");
        }
    }

    /// The sign rule of `euler_from_matrix`: the first parameter that is not zero is positive,
    /// whichever sign nalgebra's quaternion comes with. Half turns (e0 = 0) about axes whose
    /// first non-zero component is e1, e2 or e3, written as `2 e e^T - I` (Eq. 4 with e0 = 0),
    /// and turns by -3 rad (e0 > 0, e1 < 0 after the rule) about x, y and z.
    #[test]
    fn euler_parameters_have_their_first_non_zero_positive() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for e in [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, h, -h], [0.0, -h, h], [0.0, 0.0, -1.0], [-0.6, 0.0, 0.8]] {
            let e = Vector3::from(e);
            let r = e * e.transpose() * 2.0 - Matrix3::identity();
            let p = euler_from_matrix(&r);
            let sign = e.iter().copied().find(|v| *v != 0.0).unwrap().signum();
            let want = [0.0, sign * e.x, sign * e.y, sign * e.z];
            for (a, b) in p.iter().zip(want) {
                assert!((a - b).abs() < 1e-15, "{e:?}: {p:?}");
            }
        }
        for (k, r) in [rot_x(-3.0), rot_y(-3.0), rot_z(-3.0)].iter().enumerate() {
            let p = euler_from_matrix(r);
            let mut want = [1.5f64.cos(), 0.0, 0.0, 0.0];
            want[k + 1] = -(1.5f64.sin());
            for (a, b) in p.iter().zip(want) {
                assert!((a - b).abs() < 1e-15, "axis {k}: {p:?}");
            }
        }
    }

    /// Four Euler parameters off unit norm by less than the limit are divided by their norm, each
    /// of them (the rotation is the one of the unit parameters, orthonormal), with a warning; unit
    /// ones give none.
    #[test]
    fn near_unit_euler_parameters_are_normalised_with_a_warning() {
        let unit = [0.5, -0.5, 0.5, 0.5];
        for scale in [1.0005, 0.9995] {
            let values: Vec<f64> = unit.iter().map(|v| v * scale).collect();
            let (r, warning) = rotation_from_values(&values).unwrap();
            assert!((r - matrix_from_euler(&unit)).norm() < 1e-15, "{scale}: {r}");
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-15);
            assert!(warning.is_some_and(|w| w.contains("normalised")), "{scale}");
        }
        let (r, warning) = rotation_from_values(&unit).unwrap();
        assert_eq!((r, warning), (matrix_from_euler(&unit), None));
    }

    #[test]
    fn refuses_far_matrices_and_projects_near_ones() {
        assert!(rotation_from_values(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0]).is_err());
        assert!(rotation_from_values(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0]).is_err());
        assert!(rotation_from_values(&[2.0, 0.0, 0.0, 0.0]).is_err());
        assert!(rotation_from_values(&[0.0; 4]).is_err());
        assert!(rotation_from_values(&[f64::NAN, 0.0, 0.0, 0.0]).is_err());
        let c12 = [0.9293, 0.3693, 0.0, -0.2768, 0.6967, 0.6618, 0.2444, -0.6150, 0.7497];
        let (r, warn) = rotation_from_values(&c12).unwrap();
        assert!(warn.is_some());
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14);
        assert!((r - Matrix3::from_row_slice(&c12)).norm() < 1e-3);
    }
}
