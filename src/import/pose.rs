//! Poses as SDFormat and URDF write them: `x y z roll pitch yaw` (radians, `R = Rz(yaw) Ry(pitch)
//! Rx(roll)`), SDFormat 1.9's `degrees="true"` and `rotation_format="quat_xyzw"` (`x y z qx qy qz
//! qw`).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// A rigid transform: a frame's pose in another.
pub type Pose = Isometry3<f64>;

/// Numbers separated by white space, each finite.
pub(crate) fn numbers(text: &str) -> Result<Vec<f64>, String> {
    text.split_whitespace()
        .map(|t| match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(format!("'{t}' is not a finite number")),
            Err(_) => Err(format!("'{t}' is not a number")),
        })
        .collect()
}

/// Three numbers.
pub(crate) fn vector(text: &str) -> Result<Vector3<f64>, String> {
    let v = numbers(text)?;
    if v.len() != 3 {
        return Err(format!("'{}' needs 3 numbers, not {}", text.trim(), v.len()));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

/// `x y z` and `roll pitch yaw` in radians.
pub(crate) fn from_xyz_rpy(xyz: &Vector3<f64>, rpy: &Vector3<f64>) -> Pose {
    Isometry3::from_parts(Translation3::from(*xyz), UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z))
}

/// A `<pose>` element's value: its text (empty: the identity) read with its `rotation_format`
/// and `degrees` attributes.
pub(crate) fn parse(text: &str, rotation_format: Option<&str>, degrees: Option<&str>) -> Result<Pose, String> {
    let v = numbers(text)?;
    if v.is_empty() {
        return Ok(Isometry3::identity());
    }
    let degrees = match degrees {
        None | Some("false" | "0") => false,
        Some("true" | "1") => true,
        Some(d) => return Err(format!("degrees=\"{d}\" is neither true nor false")),
    };
    match rotation_format.unwrap_or("euler_rpy") {
        "euler_rpy" => {
            if v.len() != 6 {
                return Err(format!("a pose needs 6 numbers (x y z roll pitch yaw), not {}", v.len()));
            }
            let k = if degrees { std::f64::consts::PI / 180.0 } else { 1.0 };
            Ok(from_xyz_rpy(&Vector3::new(v[0], v[1], v[2]), &(Vector3::new(v[3], v[4], v[5]) * k)))
        }
        "quat_xyzw" => {
            if v.len() != 7 {
                return Err(format!("a quat_xyzw pose needs 7 numbers (x y z qx qy qz qw), not {}", v.len()));
            }
            let q = Quaternion::new(v[6], v[3], v[4], v[5]);
            let n = q.norm();
            if (n - 1.0).abs() > 1e-3 {
                return Err(format!("the pose's quaternion has norm {n:.6}, not 1"));
            }
            Ok(Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), UnitQuaternion::from_quaternion(q)))
        }
        f => Err(format!("rotation_format \"{f}\" is not euler_rpy or quat_xyzw")),
    }
}

/// `x y z roll pitch yaw` of a pose, each number in the shortest form that reads back to the
/// same bits.
pub(crate) fn format(p: &Pose) -> String {
    let t = p.translation.vector;
    let a = rpy(&p.rotation.to_rotation_matrix().into_inner());
    [t.x, t.y, t.z, a.x, a.y, a.z].iter().map(|v| format_number(*v)).collect::<Vec<_>>().join(" ")
}

/// `(roll, pitch, yaw)` of a rotation `R = Rz(yaw) Ry(pitch) Rx(roll)`, each to the rounding of
/// `R` even near pitch = +-90 degrees (Cassie's links sit at 1.5708): yaw from the first column,
/// then pitch and roll from `Rz(-yaw) R = Ry(pitch) Rx(roll)`, whose entries they are read from
/// are not small there. (An `asin` of the pitch's sine, as nalgebra's `euler_angles` takes,
/// loses half the digits there: 3e-11 in a Cassie round trip.)
pub(crate) fn rpy(r: &nalgebra::Matrix3<f64>) -> Vector3<f64> {
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    let rest = crate::rotation::rot_z(-yaw) * r;
    let pitch = (-rest[(2, 0)]).atan2(rest[(0, 0)]);
    let roll = (-rest[(1, 2)]).atan2(rest[(1, 1)]);
    Vector3::new(roll, pitch, yaw)
}

/// `x y z` of a vector.
pub(crate) fn format_vector(v: &Vector3<f64>) -> String {
    [v.x, v.y, v.z].iter().map(|v| format_number(*v)).collect::<Vec<_>>().join(" ")
}

fn format_number(v: f64) -> String {
    // -0 reads as 0 and looks odd in a robot file.
    if v == 0.0 { "0".into() } else { format!("{v}") }
}
