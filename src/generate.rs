//! Large mechanisms for the scale benchmarks and for users: N copies of the paper's spatial
//! four-bar, either independent (N loops on one ground) or in a chain (each loop hangs from the
//! rocker of the one before, so consecutive loops share a body).
//!
//! The design change the benchmarks apply is the paper's Table 2 change in every loop:
//! `S23_k.s_parent = [0, -10, 0]` for k = 1..N, free q ([`design_change`]).

use crate::model::{Frame, JointFile, MechanismFile};

/// How the generated four-bars hang together.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Each loop hangs from the previous loop's rocker: one block of loops.
    Chain,
    /// Every loop on the ground: independent blocks.
    Independent,
}

/// Distance between the copies of the independent kind, along the global z axis.
const SPACING: f64 = 30.0;

fn rows(r: [[f64; 3]; 3]) -> Option<Frame> {
    Some(Frame::Matrix(r.iter().map(|row| row.to_vec()).collect()))
}

/// The mechanism file of `loops` four-bars of the given kind.
pub fn fourbars(loops: usize, kind: Kind) -> MechanismFile {
    let mut bodies = vec!["ground".to_string()];
    let mut joints = Vec::new();
    // The paper's C12, printed to four digits, projected once to the nearest rotation and written
    // as exact Euler parameters (so that loading does not warn for every loop).
    let (c12, _) =
        crate::rotation::rotation_from_values(&[0.9293, 0.3693, 0.0, -0.2768, 0.6967, 0.6618, 0.2444, -0.6150, 0.7497])
            .expect("the paper's C12 is near a rotation");
    let c12 = Frame::Euler(crate::rotation::euler_from_matrix(&c12).to_vec());
    for k in 1..=loops {
        let (crank, coupler, rocker) = (format!("crank_{k}"), format!("coupler_{k}"), format!("rocker_{k}"));
        let base = match kind {
            Kind::Chain if k > 1 => format!("rocker_{}", k - 1),
            _ => "ground".to_string(),
        };
        let z = if kind == Kind::Independent { SPACING * (k - 1) as f64 } else { 0.0 };
        // In the chain, loop k stands on rocker k-1 as the paper's loop stands on the ground: the
        // same geometry in that body's frame, so every loop assembles like the paper's.
        let mut r41 = JointFile::new(format!("R41_{k}"), "revolute", &base, &crank);
        r41.s_parent = Some(vec![0.0, 0.0, z]);
        r41.frame_parent = rows([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]);
        r41.q_deg = Some(vec![0.0]);
        let mut u12 = JointFile::new(format!("U12_{k}"), "universal", &crank, &coupler);
        u12.s_parent = Some(vec![2.0, 0.0, 0.0]);
        u12.frame_parent = Some(c12.clone());
        u12.q_deg = Some(vec![180.0, 227.6]);
        let mut r43 = JointFile::new(format!("R43_{k}"), "revolute", &base, &rocker);
        r43.s_parent = Some(vec![-4.0, -8.5, z]);
        r43.frame_parent = rows([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]);
        r43.q_deg = Some(vec![208.3]);
        let mut s23 = JointFile::new(format!("S23_{k}"), "spherical", &coupler, &rocker);
        s23.s_parent = Some(vec![0.0, -12.2, 0.0]);
        s23.s_child = Some(vec![0.0, -7.4, 0.0]);
        s23.cut = true;
        joints.extend([r41, u12, r43, s23]);
        bodies.extend([crank, coupler, rocker]);
    }
    let name = match kind {
        Kind::Chain => format!("fourbar_chain_{loops}"),
        Kind::Independent => format!("fourbar_independent_{loops}"),
    };
    MechanismFile { name, ground: "ground".into(), bodies, joints }
}

/// The benchmarks' design change: the paper's Table 2 change in every loop.
pub fn design_change(loops: usize) -> Vec<(String, Vec<f64>)> {
    (1..=loops).map(|k| (format!("S23_{k}.s_parent"), vec![0.0, -10.0, 0.0])).collect()
}
