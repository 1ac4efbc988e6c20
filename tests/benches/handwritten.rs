//! A yardstick for the benches, not part of the library: the paper's four-bar reassembled with
//! its joint coordinates free, written by hand for exactly that mechanism. The tree is R41 (ground to crank), U12 (crank to
//! coupler) and R43 (ground to rocker), the cut the spherical S23 (coupler to rocker), its loop's
//! junction the ground; the geometry (attachment vectors and joint frames) is read from a design
//! of the model, so only the topology is written here. Same iteration as the solver's first
//! stage: the minimum-norm Newton step `dq = -J^T (J J^T)^-1 Phi` until `||Phi|| <= tolerance`
//! with a last step `<= step tolerance`; every step a new Jacobian, no continuation, no chord
//! steps, no design variables, no blocks, no checks. Timed beside the general solver in the
//! same run, it turns a time on a machine whose speed varies into a ratio that varies less: the
//! cost of generality.

use nalgebra::{Matrix3, Vector3, Vector4};
use reassembly::{Design, Mechanism};

/// What the Jacobian needs of an evaluation: the residual, the two cut points, U12's origin
/// and its two axes.
struct Geometry {
    phi: Vector3<f64>,
    pi: Vector3<f64>,
    pj: Vector3<f64>,
    o2: Vector3<f64>,
    a2: Vector3<f64>,
    a3: Vector3<f64>,
}

/// The constants of the four-bar's kinematics, from a design.
pub struct FourBar {
    c41: Matrix3<f64>,
    c12: Matrix3<f64>,
    c43: Matrix3<f64>,
    s12: Vector3<f64>,
    s43: Vector3<f64>,
    s23: Vector3<f64>,
    s32: Vector3<f64>,
    /// Where R41's, U12's two and R43's coordinates are in `Design::q`.
    places: [usize; 4],
}

impl FourBar {
    /// The constants of `design`, or `None` when the model is not the paper's layout (other
    /// joints, other cut, or the attachment vectors and child-side frames this code takes as zero
    /// and the identity not so).
    pub fn new(model: &Mechanism, design: &Design) -> Option<FourBar> {
        let index = |name: &str| model.joint_index(name);
        let (r41, u12, r43, s23) = (index("R41")?, index("U12")?, index("R43")?, index("S23")?);
        let j = &model.joints;
        let layout = [(r41, 0, 1), (u12, 1, 2), (r43, 0, 3), (s23, 2, 3)]
            .iter()
            .all(|&(k, parent, child)| j[k].parent == parent && j[k].child == child)
            && !j[r41].cut
            && !j[u12].cut
            && !j[r43].cut
            && j[s23].cut
            && model.ground == 0;
        let p = &design.joints;
        let simple = p[r41].s_parent == Vector3::zeros()
            && [r41, u12, r43]
                .iter()
                .all(|&k| p[k].s_child == Vector3::zeros() && p[k].frame_child == Matrix3::identity());
        (layout && simple).then(|| FourBar {
            c41: p[r41].frame_parent,
            c12: p[u12].frame_parent,
            c43: p[r43].frame_parent,
            s12: p[u12].s_parent,
            s43: p[r43].s_parent,
            s23: p[s23].s_parent,
            s32: p[s23].s_child,
            places: [j[r41].q_offset, j[u12].q_offset, j[u12].q_offset + 1, j[r43].q_offset],
        })
    }

    /// The four coordinates of `design`, in the order [`FourBar::solve`] takes them.
    pub fn q(&self, design: &Design) -> Vector4<f64> {
        Vector4::from_fn(|k, _| design.q[self.places[k]])
    }

    /// The kinematics at `q` (R41, U12's two angles, R43): the frames turned column by column
    /// (a rotation about a frame's own z or y mixes two of its columns).
    #[inline]
    fn geometry(&self, q: &Vector4<f64>) -> Geometry {
        let turn = |m: &Matrix3<f64>, a: usize, b: usize, angle: f64| {
            let (s, c) = libm::sincos(angle);
            let (x, y) = (m.column(a).into_owned(), m.column(b).into_owned());
            let mut t = *m;
            t.set_column(a, &(x * c + y * s));
            t.set_column(b, &(y * c - x * s));
            t
        };
        let crank = turn(&self.c41, 0, 1, q[0]);
        let o2 = crank * self.s12;
        let f = crank * self.c12;
        let f2 = turn(&f, 0, 1, q[1]);
        let coupler = turn(&f2, 2, 0, q[2]);
        let rocker = turn(&self.c43, 0, 1, q[3]);
        let pi = o2 + coupler * self.s23;
        let pj = self.s43 + rocker * self.s32;
        Geometry { phi: pj - pi, pi, pj, o2, a2: f.column(2).into_owned(), a3: f2.column(1).into_owned() }
    }

    /// `d Phi / d q` at `g`, a column a coordinate: its rotation axis crossed with the lever to
    /// the point it moves (the coupler's for R41 and U12, minus; the rocker's for R43).
    #[inline]
    fn jacobian(&self, g: &Geometry) -> [Vector3<f64>; 4] {
        let lever = g.pi - g.o2;
        [
            -self.c41.column(2).cross(&g.pi),
            -g.a2.cross(&lever),
            -g.a3.cross(&lever),
            self.c43.column(2).cross(&(g.pj - self.s43)),
        ]
    }

    /// Newton from `q` to an assembly; returns the steps taken, or `None` after `max_steps`.
    /// Never inlined, so that tests/benches/instructions.sh finds it as a function to count (the
    /// release profile's LTO would otherwise fold it into criterion's loop).
    #[inline(never)]
    pub fn solve(&self, q: &mut Vector4<f64>, tolerance: f64, step_tolerance: f64, max_steps: usize) -> Option<usize> {
        let mut g = self.geometry(q);
        let mut last_step = 0.0;
        for steps in 0..=max_steps {
            if g.phi.norm() <= tolerance && last_step <= step_tolerance {
                return Some(steps);
            }
            let j = self.jacobian(&g);
            let jjt = j.iter().fold(Matrix3::zeros(), |a, c| a + c * c.transpose());
            let y = jjt.cholesky()?.solve(&g.phi);
            let dq = Vector4::from_fn(|k, _| -j[k].dot(&y));
            *q += dq;
            last_step = dq.amax();
            g = self.geometry(q);
        }
        None
    }
}
