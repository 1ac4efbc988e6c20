//! Joint kinds: a closed set, each knowing its coordinates, its relative motion and the
//! equations it imposes when it is cut.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::rotation::{rot_x, rot_y, rot_z};

/// A joint's type: the relative motions it allows, about or along the joint frame's axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    /// No motion: the two bodies are one.
    Fixed,
    /// A turn about z.
    Revolute,
    /// A slide along z.
    Prismatic,
    /// A turn about z and a slide along it.
    Cylindrical,
    /// A turn about z, then about the turned y.
    Universal,
    /// Any rotation (Z-Y-X angles): a ball joint.
    Spherical,
}

/// A unit axis of a joint frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// The joint frame's x axis.
    X = 0,
    /// The joint frame's y axis.
    Y = 1,
    /// The joint frame's z axis.
    Z = 2,
}

/// One scalar equation of a cut joint between parent body a and child body b, with
/// `d = P_b - P_a`, `P = r + A s'`, `u` an axis of the parent-side joint frame `A_a C_ab` and `v`
/// an axis of the child-side joint frame `A_b C_ba`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Equation {
    /// `d[k]` (the spherical constraint of Eq. 1, one component).
    Point(usize),
    /// `u . d`: the child point stays on the line or plane of the parent frame.
    AxisPoint(Axis),
    /// `u . v = 0`: two frame axes stay perpendicular.
    Dot(Axis, Axis),
}

impl JointKind {
    /// Every type.
    pub const ALL: [JointKind; 6] = [
        JointKind::Fixed,
        JointKind::Revolute,
        JointKind::Prismatic,
        JointKind::Cylindrical,
        JointKind::Universal,
        JointKind::Spherical,
    ];

    /// The type's name in a mechanism file.
    pub fn name(self) -> &'static str {
        match self {
            JointKind::Fixed => "fixed",
            JointKind::Revolute => "revolute",
            JointKind::Prismatic => "prismatic",
            JointKind::Cylindrical => "cylindrical",
            JointKind::Universal => "universal",
            JointKind::Spherical => "spherical",
        }
    }

    /// The type of that name.
    pub fn parse(s: &str) -> Option<JointKind> {
        JointKind::ALL.into_iter().find(|k| k.name() == s)
    }

    /// Number of relative coordinates when the joint is in the tree.
    #[inline]
    pub fn nq(self) -> usize {
        match self {
            JointKind::Fixed => 0,
            JointKind::Revolute | JointKind::Prismatic => 1,
            JointKind::Cylindrical | JointKind::Universal => 2,
            JointKind::Spherical => 3,
        }
    }

    /// Whether coordinate `k` is an angle (radians) rather than a length.
    #[inline]
    pub fn is_angle(self, k: usize) -> bool {
        !matches!((self, k), (JointKind::Prismatic, 0) | (JointKind::Cylindrical, 1))
    }

    /// How much the automatic cut choice prefers cutting this kind (higher: cut first). Cutting
    /// a joint with many coordinates leaves few cut equations (the paper's reason for cutting
    /// the spherical joint).
    pub fn cut_preference(self) -> u8 {
        match self {
            JointKind::Spherical => 5,
            JointKind::Universal => 4,
            JointKind::Revolute => 3,
            JointKind::Cylindrical => 2,
            JointKind::Prismatic => 1,
            JointKind::Fixed => 0,
        }
    }

    /// Relative rotation `A''(q)` and translation `d''(q)` in the parent-side joint frame.
    pub fn relative_pose(self, q: &[f64]) -> (Matrix3<f64>, Vector3<f64>) {
        match self {
            JointKind::Fixed => (Matrix3::identity(), Vector3::zeros()),
            JointKind::Revolute => (rot_z(q[0]), Vector3::zeros()),
            JointKind::Prismatic => (Matrix3::identity(), Vector3::new(0.0, 0.0, q[0])),
            JointKind::Cylindrical => (rot_z(q[0]), Vector3::new(0.0, 0.0, q[1])),
            JointKind::Universal => (rot_z(q[0]) * rot_y(q[1]), Vector3::zeros()),
            JointKind::Spherical => (rot_z(q[0]) * rot_y(q[1]) * rot_x(q[2]), Vector3::zeros()),
        }
    }

    /// `(F A''(q), F d''(q))` for a frame `F`: the relative pose seen from `F`, computed by
    /// turning `F`'s columns (cheaper than building `A''` and multiplying). The joint's
    /// coordinates are `q[at..]` (`at` its [`Joint::q_offset`](crate::model::Joint::q_offset)
    /// when `q` is a design's: the slices are the whole arrays, so that forward kinematics cuts
    /// none of them: each cut would be a bounds and an overflow test on the hot path). `axes[at + k]` gets the motion of coordinate `k` in `F`'s terms (a column of
    /// `F H_j`, Eqs. 27 and 35): the unit axis of a rotation (through the child-side joint
    /// origin) or of a translation. Each is a column of the frame as turned by the coordinates
    /// before it: z, then the turned y, then the twice turned x. `turns[at + k]` is the sine and
    /// cosine of coordinate `k` when it is an angle (the caller's: forward kinematics takes them
    /// first, from the `libm` crate, see Cargo.toml).
    #[inline]
    pub fn pose_in(
        self,
        f: &Matrix3<f64>,
        q: &[f64],
        turns: &[(f64, f64)],
        axes: &mut [Vector3<f64>],
        at: usize,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let mut m = *f;
        let mut d = Vector3::zeros();
        // Turning by Rz, Ry, Rx on the right: two columns mix.
        let turn = |m: &mut Matrix3<f64>, a: usize, b: usize, k: usize| {
            let (s, c) = turns[at + k];
            let (x, y) = (m.column(a).into_owned(), m.column(b).into_owned());
            m.set_column(a, &(x * c + y * s));
            m.set_column(b, &(y * c - x * s));
        };
        let z = f.column(2).into_owned();
        match self {
            JointKind::Fixed => {}
            JointKind::Revolute => {
                axes[at] = z;
                turn(&mut m, 0, 1, 0);
            }
            JointKind::Prismatic => {
                axes[at] = z;
                d = z * q[at];
            }
            JointKind::Cylindrical => {
                (axes[at], axes[at + 1]) = (z, z);
                turn(&mut m, 0, 1, 0);
                d = z * q[at + 1];
            }
            JointKind::Universal => {
                axes[at] = z;
                turn(&mut m, 0, 1, 0);
                axes[at + 1] = m.column(1).into_owned();
                turn(&mut m, 2, 0, 1);
            }
            JointKind::Spherical => {
                axes[at] = z;
                turn(&mut m, 0, 1, 0);
                axes[at + 1] = m.column(1).into_owned();
                turn(&mut m, 2, 0, 1);
                axes[at + 2] = m.column(0).into_owned();
                turn(&mut m, 1, 2, 2);
            }
        }
        (m, d)
    }

    /// The equations this joint imposes when it is cut.
    pub fn cut_equations(self) -> &'static [Equation] {
        use Axis::*;
        use Equation::*;
        match self {
            JointKind::Spherical => &[Point(0), Point(1), Point(2)],
            JointKind::Universal => &[Point(0), Point(1), Point(2), Dot(Z, Y)],
            JointKind::Revolute => &[Point(0), Point(1), Point(2), Dot(X, Z), Dot(Y, Z)],
            JointKind::Cylindrical => &[AxisPoint(X), AxisPoint(Y), Dot(X, Z), Dot(Y, Z)],
            JointKind::Prismatic => &[AxisPoint(X), AxisPoint(Y), Dot(X, Z), Dot(Y, Z), Dot(X, Y)],
            JointKind::Fixed => &[Point(0), Point(1), Point(2), Dot(X, Z), Dot(Y, Z), Dot(X, Y)],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The motion axes of `pose_in` are the derivatives of the relative pose, and its pose is
    /// `F` times the relative pose: checked by finite differences.
    #[test]
    fn motions_are_derivatives_of_relative_pose() {
        let q = [0.4, -0.7, 1.1];
        let h = 1e-7;
        for kind in JointKind::ALL {
            let n = kind.nq();
            let (a0, d0) = kind.relative_pose(&q[..n]);
            let f = crate::rotation::exp(&Vector3::new(0.3, -0.5, 0.8));
            let mut axes = [Vector3::zeros(); 3];
            let turns: Vec<(f64, f64)> = q[..n].iter().map(|&a| libm::sincos(a)).collect();
            let (fa, fd) = kind.pose_in(&f, &q[..n], &turns, &mut axes[..n], 0);
            assert!((fa - f * a0).norm() < 1e-14 && (fd - f * d0).norm() < 1e-14, "{kind:?}");
            for k in 0..n {
                let mut qp = q;
                qp[k] += h;
                let (a1, d1) = kind.relative_pose(&qp[..n]);
                let w = f * crate::rotation::log(&(a1 * a0.transpose())) / h;
                let dd = f * (d1 - d0) / h;
                if kind.is_angle(k) {
                    assert!((w - axes[k]).norm() < 1e-6, "{kind:?} q{k}");
                    assert!(dd.norm() < 1e-6);
                } else {
                    assert!(w.norm() < 1e-6);
                    assert!((dd - axes[k]).norm() < 1e-6, "{kind:?} q{k}");
                }
            }
        }
    }
}
