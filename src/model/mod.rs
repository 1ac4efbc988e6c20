//! The mechanism model: validated once, immutable afterwards. Topology (bodies, joints, spanning
//! tree, cut joints and their loops) lives in [`Mechanism`]; the values a design change may move
//! (joint coordinates, attachment vectors, joint frames) live in a [`Design`], a plain value that
//! is cloned for every transaction.
//!
//! Conventions (body frames `A`, origins `r`, the paper's notation):
//! - a tree joint i->j: `A_j = A_i C_ij A''(q) C_ji^T`,
//!   `r_j = r_i + A_i s'_ij + A_i C_ij d''(q) - A_j s'_ji`; revolute `A'' = Rz(q)`; prismatic
//!   `d'' = (0, 0, q)`; cylindrical both; universal `Rz(q1) Ry(q2)`; spherical
//!   `Rz(q1) Ry(q2) Rx(q3)` (singular at q2 = +-90 degrees); fixed none.
//! - cut joints close loops with `P = r + A s'`: spherical `P_i = P_j`; universal adds
//!   `z_i . y_j = 0`; revolute `x_i . z_j = y_i . z_j = 0`; cylindrical `x_i . d = y_i . d = 0`
//!   with parallel z axes; prismatic adds `x_i . y_j = 0`; fixed is spherical plus the three
//!   orientation equations.
//! - The tree may cross a joint from its child: q is still the child's motion relative to the
//!   parent.

mod build;
pub mod file;
pub mod joint;

pub use build::{MAX_BODIES, MAX_JOINTS, ModelError};
pub use file::{Frame, JointFile, MechanismFile};
pub use joint::{Axis, Equation, JointKind};

use nalgebra::{Matrix3, Vector3};

/// Which side of a cut joint a tree joint moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The cut joint's parent body (i).
    Parent,
    /// The cut joint's child body (j).
    Child,
}

/// A joint between two bodies: in the spanning tree, or cut.
#[derive(Clone, Debug)]
pub struct Joint {
    /// Its name (unique in the mechanism).
    pub name: String,
    /// Its type: which motions it allows.
    pub kind: JointKind,
    /// The parent body (index into [`Mechanism::bodies`]).
    pub parent: usize,
    /// The child body (index into [`Mechanism::bodies`]).
    pub child: usize,
    /// Cut (marked in the file or chosen automatically): closes a loop with constraint equations.
    pub cut: bool,
    /// Cut chosen automatically (not marked in the file).
    pub auto_cut: bool,
    /// A tree joint that the spanning tree crosses from its child to its parent (the child is
    /// the body nearer the ground). Its q keeps its meaning: the child's motion relative to the
    /// parent.
    pub reversed: bool,
    /// Offset of this joint's coordinates in [`Design::q`] (tree joints; cut joints have none).
    pub q_offset: usize,
    /// Names of the coordinates in sensor_msgs/JointState.
    pub coordinate_names: Vec<String>,
}

impl Joint {
    /// Number of coordinates in the design (0 for cut joints).
    pub fn nq(&self) -> usize {
        if self.cut { 0 } else { self.kind.nq() }
    }
}

/// A tree joint as forward kinematics visits it: what it reads of the joint, in one place.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Visit {
    pub joint: usize,
    /// The body the tree reaches the joint from (the joint's parent, or its child when
    /// `reversed`), `None` for the ground (whose pose is the identity).
    pub parent: Option<usize>,
    /// The body the joint places (its child, or its parent when `reversed`).
    pub child: usize,
    /// [`Joint::reversed`].
    pub reversed: bool,
    /// [`Joint::q_offset`].
    pub q: usize,
    pub kind: JointKind,
}

/// A cut joint and its loop (Fig. 3 of the paper).
#[derive(Clone, Debug)]
pub struct Cut {
    /// The cut joint (index into [`Mechanism::joints`]).
    pub joint: usize,
    /// First row of this cut's equations in the residual.
    pub row: usize,
    /// Its constraint equations, one a row.
    pub equations: &'static [Equation],
    /// Whether the cut joint is spherical: its equations are the three point equations, which
    /// the residual and the Jacobian take in one product.
    pub spherical: bool,
    /// The junction body: the last body common to the chains to the two cut bodies.
    pub junction: usize,
    /// Tree joints from the junction to the cut joint's parent body.
    pub parent_chain: Vec<usize>,
    /// Tree joints from the junction to the cut joint's child body.
    pub child_chain: Vec<usize>,
}

/// A mechanism: bodies, joints, the spanning tree and its cut joints. Built once from a file and never changed; a [`Design`] holds the values a change moves.
#[derive(Clone, Debug)]
pub struct Mechanism {
    /// Its name.
    pub name: String,
    /// The body names.
    pub bodies: Vec<String>,
    /// The ground body (index into `bodies`).
    pub ground: usize,
    /// Every joint, tree and cut.
    pub joints: Vec<Joint>,
    /// Tree joints in an order in which every joint comes after the joint of its parent body.
    pub tree: Vec<usize>,
    /// The tree joints in the order of [`Mechanism::tree`], as forward kinematics visits them.
    pub(crate) visits: Vec<Visit>,
    /// Whether each joint coordinate (at [`Joint::q_offset`]) is an angle, whose sine and cosine
    /// forward kinematics takes first.
    pub(crate) angles: Vec<bool>,
    /// For each body, the tree joint that places it (none for the ground).
    pub body_joint: Vec<Option<usize>>,
    /// The cut joints, each with its loop.
    pub cuts: Vec<Cut>,
    /// Joint indices by name.
    pub joint_by_name: std::collections::HashMap<String, usize>,
    /// For each joint, its index in `cuts` if it is cut.
    pub cut_of_joint: Vec<Option<usize>>,
    /// For each tree joint, the cuts whose bodies it moves on one side only, and which side.
    pub effects: Vec<Vec<(usize, Side)>>,
    /// Number of joint coordinates.
    pub nq: usize,
    /// Number of constraint equations.
    pub nrows: usize,
    /// The design as the file gives it (estimates, not yet assembled).
    pub nominal: Design,
    /// Things the user should know about the file (projected matrices, automatic cuts).
    pub warnings: Vec<String>,
    /// The file it was built from, for writing designs back in the same schema.
    pub source: MechanismFile,
}

/// The values a design change may move.
#[derive(Debug, Default, PartialEq)]
pub struct Design {
    /// Joint coordinates of the tree joints (radians, lengths), at [`Joint::q_offset`].
    pub q: Vec<f64>,
    /// Each joint's attachment vectors and frames, in the order of [`Mechanism::joints`].
    pub joints: Vec<JointParams>,
}

// By hand for `clone_from`, which reuses the vectors' memory: the solver copies designs between
// its scratch designs without allocating.
impl Clone for Design {
    fn clone(&self) -> Self {
        Design { q: self.q.clone(), joints: self.joints.clone() }
    }

    fn clone_from(&mut self, source: &Self) {
        self.q.clone_from(&source.q);
        self.joints.clone_from(&source.joints);
    }
}

/// A joint's attachment vectors and frames on both sides.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointParams {
    /// s'_ij in the parent body frame.
    pub s_parent: Vector3<f64>,
    /// s'_ji in the child body frame.
    pub s_child: Vector3<f64>,
    /// C_ij: parent-side joint frame in the parent body frame.
    pub frame_parent: Matrix3<f64>,
    /// C_ji: child-side joint frame in the child body frame.
    pub frame_child: Matrix3<f64>,
}

impl Mechanism {
    /// A mechanism from the text of a YAML mechanism file.
    pub fn from_yaml(text: &str) -> crate::Result<Mechanism> {
        let file = file::parse(text)?;
        Mechanism::from_file(file)
    }

    /// A mechanism from a file read into the schema (from any format by `reassembly::import`).
    pub fn from_file(file: MechanismFile) -> crate::Result<Mechanism> {
        build::build(file).map_err(crate::Error::Model)
    }

    /// The index of the joint named `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joint_by_name.get(name).copied()
    }

    /// Index in `cuts` of a cut joint. Panics if the joint is not cut.
    pub fn cut_index(&self, joint: usize) -> usize {
        self.cut_of_joint[joint].expect("joint is cut")
    }

    /// The names of the cut joints `cuts` (indices into [`Mechanism::cuts`]).
    pub fn cut_names(&self, cuts: &[usize]) -> Vec<String> {
        cuts.iter().map(|&c| self.joints[self.cuts[c].joint].name.clone()).collect()
    }

    /// The coordinates of joint `joint` in `design` (none for a cut or fixed joint).
    pub fn q_of<'a>(&self, design: &'a Design, joint: usize) -> &'a [f64] {
        let j = &self.joints[joint];
        &design.q[j.q_offset..j.q_offset + j.nq()]
    }

    /// The name of joint coordinate `q` (an index into [`Design::q`]), as on joint_states.
    /// Panics if no tree joint has it.
    pub fn coordinate_name(&self, q: usize) -> &str {
        let j = self
            .joints
            .iter()
            .find(|j| !j.cut && (j.q_offset..j.q_offset + j.nq()).contains(&q))
            .expect("a tree joint's coordinate");
        &j.coordinate_names[q - j.q_offset]
    }

    /// The design written back in the file's schema (q in radians, frames as Euler parameters).
    pub fn to_file(&self, design: &Design) -> MechanismFile {
        let mut f = self.source.clone();
        for (jf, (j, p)) in f.joints.iter_mut().zip(self.joints.iter().zip(&design.joints)) {
            jf.s_parent = Some(p.s_parent.iter().copied().collect());
            jf.s_child = Some(p.s_child.iter().copied().collect());
            jf.frame_parent = Some(Frame::Euler(crate::rotation::euler_from_matrix(&p.frame_parent).to_vec()));
            jf.frame_child = Some(Frame::Euler(crate::rotation::euler_from_matrix(&p.frame_child).to_vec()));
            jf.q_deg = None;
            jf.q = (!j.cut).then(|| design.q[j.q_offset..j.q_offset + j.nq()].to_vec());
            jf.cut = j.cut;
        }
        f
    }
}
