//! Test support: mechanisms built for the tests, and an evaluation of the cut-joint
//! constraints written independently of the library (4x4 transforms, geometric conditions),
//! so that "converged" can be checked against something the solver did not compute.

use std::collections::HashMap;

use nalgebra::{Matrix3, Matrix4, Rotation3, Unit, Vector3};
use reassembly::model::{Frame, JointFile, MechanismFile};
use reassembly::{Design, Mechanism, Workspace, kinematics};

/// A folder of one test's own for the files it writes, removed with them when dropped: at the
/// test's end, or as its panic unwinds. Tests run in parallel, so no two share a folder. (The
/// tests that write files run the binary: they are the `cli` feature's.)
#[cfg(feature = "cli")]
pub struct Scratch(tempfile::TempDir);

#[cfg(feature = "cli")]
impl Scratch {
    pub fn new() -> Scratch {
        Scratch(tempfile::Builder::new().prefix("reassembly-test-").tempdir().expect("a temporary folder"))
    }

    pub fn path(&self) -> &std::path::Path {
        self.0.path()
    }

    /// The path of `name` in the folder (not written).
    pub fn join(&self, name: impl AsRef<std::path::Path>) -> std::path::PathBuf {
        self.0.path().join(name)
    }

    /// `name` in the folder, written with `text`.
    pub fn file(&self, name: &str, text: &str) -> std::path::PathBuf {
        let p = self.join(name);
        std::fs::write(&p, text).expect("a file written in the test's folder");
        p
    }
}

pub fn fourbar() -> Mechanism {
    Mechanism::from_yaml(reassembly::SPATIAL_FOURBAR_YAML).expect("default mechanism loads")
}

/// The paper's four-bar, a workspace for it and its first assembly (from the file's estimates)
/// under `opts`.
pub fn assembled(opts: &reassembly::solver::SolveOptions) -> (Mechanism, reassembly::SolverWorkspace, Design) {
    let m = fourbar();
    let mut ws = reassembly::SolverWorkspace::new(&m);
    let a = reassembly::solver::assemble(&m, &mut ws, opts);
    assert!(a.report.converged, "{}", a.report.message);
    (m, ws, a.design)
}

fn pose(rot: Matrix3<f64>, pos: Vector3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&pos);
    m
}

fn axis_angle(axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle).into_inner()
}

/// The joint's relative transform, written from the joint definitions (not the library's).
fn joint_motion(kind: &str, q: &[f64]) -> Matrix4<f64> {
    let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
    match kind {
        "fixed" => Matrix4::identity(),
        "revolute" => pose(axis_angle(z, q[0]), Vector3::zeros()),
        "prismatic" => pose(Matrix3::identity(), z * q[0]),
        "cylindrical" => pose(axis_angle(z, q[0]), z * q[1]),
        "universal" => pose(axis_angle(z, q[0]) * axis_angle(y, q[1]), Vector3::zeros()),
        "spherical" => pose(axis_angle(z, q[0]) * axis_angle(y, q[1]) * axis_angle(x, q[2]), Vector3::zeros()),
        other => panic!("unknown kind {other}"),
    }
}

/// The largest violation of any cut joint's geometric condition, for a design of `model`.
/// Uses the model only for its file (names, kinds, cut flags) and the design's plain values.
/// Every body's pose (4x4, body to global) by propagating 4x4 transforms over the tree joints,
/// written from the file and the joint definitions, not the library's kinematics.
pub fn independent_world(model: &Mechanism, design: &Design) -> Vec<Option<Matrix4<f64>>> {
    let file = &model.source;
    let body: HashMap<&str, usize> = file.bodies.iter().enumerate().map(|(i, b)| (b.as_str(), i)).collect();
    let mut world: Vec<Option<Matrix4<f64>>> = vec![None; file.bodies.len()];
    world[body[file.ground.as_str()]] = Some(Matrix4::identity());
    let cut: Vec<bool> = model.joints.iter().map(|j| j.cut).collect();
    let mut q_of = Vec::new();
    let mut off = 0;
    for (jf, &c) in file.joints.iter().zip(&cut) {
        let n = if c { 0 } else { reassembly::model::JointKind::parse(&jf.kind).unwrap().nq() };
        q_of.push(design.q[off..off + n].to_vec());
        off += n;
    }
    // Propagate poses over the tree joints until nothing changes.
    loop {
        let mut progress = false;
        for (k, jf) in file.joints.iter().enumerate() {
            if cut[k] {
                continue;
            }
            let (i, j) = (body[jf.parent.as_str()], body[jf.child.as_str()]);
            let (pp, pc) = placement(design, k);
            let motion = joint_motion(&jf.kind, &q_of[k]);
            match (world[i], world[j]) {
                (Some(wi), None) => world[j] = Some(wi * pp * motion * pc.try_inverse().unwrap()),
                // A joint written towards the ground: its child is placed first.
                (None, Some(wj)) => {
                    world[i] = Some(wj * pc * motion.try_inverse().unwrap() * pp.try_inverse().unwrap())
                }
                _ => continue,
            }
            progress = true;
        }
        if !progress {
            break;
        }
    }
    world
}

fn placement(design: &Design, k: usize) -> (Matrix4<f64>, Matrix4<f64>) {
    let p = &design.joints[k];
    (pose(p.frame_parent, p.s_parent), pose(p.frame_child, p.s_child))
}

/// Every joint's origin on its parent body, global, by [`independent_world`].
pub fn independent_joint_points(model: &Mechanism, design: &Design) -> Vec<Vector3<f64>> {
    let world = independent_world(model, design);
    let body: HashMap<&str, usize> = model.source.bodies.iter().enumerate().map(|(i, b)| (b.as_str(), i)).collect();
    model
        .source
        .joints
        .iter()
        .enumerate()
        .map(|(k, jf)| {
            let m = world[body[jf.parent.as_str()]].unwrap() * placement(design, k).0;
            Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)])
        })
        .collect()
}

/// The largest violation of any cut joint's geometric condition, for a design of `model`.
pub fn independent_violation(model: &Mechanism, design: &Design) -> f64 {
    let file = &model.source;
    let body: HashMap<&str, usize> = file.bodies.iter().enumerate().map(|(i, b)| (b.as_str(), i)).collect();
    let world = independent_world(model, design);
    let cut: Vec<bool> = model.joints.iter().map(|j| j.cut).collect();
    let placement = |k: usize| placement(design, k);
    let mut worst: f64 = 0.0;
    for (k, jf) in file.joints.iter().enumerate() {
        if !cut[k] {
            continue;
        }
        let (pp, pc) = placement(k);
        let fa = world[body[jf.parent.as_str()]].unwrap() * pp;
        let fb = world[body[jf.child.as_str()]].unwrap() * pc;
        let col = |m: &Matrix4<f64>, c: usize| Vector3::new(m[(0, c)], m[(1, c)], m[(2, c)]);
        let d = col(&fb, 3) - col(&fa, 3);
        let (xa, za) = (col(&fa, 0), col(&fa, 2));
        let (yb, zb) = (col(&fb, 1), col(&fb, 2));
        let v = match jf.kind.as_str() {
            "spherical" => d.norm(),
            "universal" => d.norm().max(za.dot(&yb).abs()),
            "revolute" => d.norm().max(za.cross(&zb).norm()),
            "cylindrical" => za.cross(&zb).norm().max(d.cross(&za).norm()),
            "prismatic" => za.cross(&zb).norm().max(d.cross(&za).norm()).max(xa.dot(&yb).abs()),
            "fixed" => d.norm().max(za.cross(&zb).norm()).max(xa.dot(&yb).abs()),
            other => panic!("unknown kind {other}"),
        };
        worst = worst.max(v);
    }
    worst
}

pub fn joint(name: &str, kind: &str, parent: &str, child: &str) -> JointFile {
    JointFile::new(name, kind, parent, child)
}

pub fn euler(m: &Matrix3<f64>) -> Frame {
    Frame::Euler(reassembly::rotation::euler_from_matrix(m).to_vec())
}

/// Makes every cut joint of `file` hold at the tree coordinates `q` (in the file's joint order):
/// the child-side attachment and frame are put where the parent-side joint frame is. Returns the
/// file with `q` as its estimates.
pub fn close_at(mut file: MechanismFile, q: &[f64]) -> MechanismFile {
    let model = Mechanism::from_file(file.clone()).expect("valid test mechanism");
    let mut design = model.nominal.clone();
    design.q.copy_from_slice(q);
    let mut ws = Workspace::new(&model);
    kinematics::residual(&model, &design, &mut ws);
    for c in &model.cuts {
        let j = &model.joints[c.joint];
        let (ab, rb) = (ws.body_rot[j.child], ws.body_pos[j.child]);
        let s_child = ab.transpose() * (ws.origin_parent[c.joint] - rb);
        let frame_parent = ws.body_rot[j.parent] * design.joints[c.joint].frame_parent;
        let frame_child = ab.transpose() * frame_parent;
        let jf = &mut file.joints[c.joint];
        jf.s_child = Some(s_child.iter().copied().collect());
        jf.frame_child = Some(euler(&frame_child));
        jf.cut = true;
    }
    for (jf, j) in file.joints.iter_mut().zip(&model.joints) {
        if !j.cut {
            jf.q = Some(q[j.q_offset..j.q_offset + j.kind.nq()].to_vec());
        }
    }
    file
}

/// A two-loop mechanism with prismatic and cylindrical joints in the tree, a universal cut and a
/// revolute cut, the loops sharing the body `link2`.
pub fn two_loop() -> MechanismFile {
    use nalgebra::Vector3 as V;
    let r = |axis: V<f64>, a: f64| euler(&axis_angle(axis, a));
    let mut j = vec![
        joint("Ra", "revolute", "ground", "link1"),
        joint("Cb", "cylindrical", "link1", "link2"),
        joint("Sc", "spherical", "link2", "link3"),
        joint("Ud", "universal", "ground", "link3"),
        joint("Pe", "prismatic", "link2", "slider"),
        joint("Sf", "spherical", "slider", "link4"),
        joint("Rg", "revolute", "ground", "link4"),
    ];
    j[0].frame_parent = Some(r(V::x(), 0.3));
    j[1].s_parent = Some(vec![1.0, 0.2, 0.0]);
    j[1].frame_parent = Some(r(V::y(), 0.5));
    j[2].s_parent = Some(vec![0.8, 0.0, 0.4]);
    j[3].s_parent = Some(vec![2.0, -1.0, 0.5]);
    j[3].frame_parent = Some(r(V::new(1.0, 1.0, 0.0), 0.7));
    j[3].s_child = Some(vec![0.1, 0.1, 0.1]);
    j[4].s_parent = Some(vec![0.3, 0.5, -0.2]);
    j[4].frame_parent = Some(r(V::z(), -0.4));
    j[5].s_parent = Some(vec![0.0, 0.2, 0.6]);
    j[6].s_parent = Some(vec![-1.5, 1.0, 0.3]);
    j[6].frame_parent = Some(r(V::x(), 1.2));
    j[3].cut = true;
    j[6].cut = true;
    let file = MechanismFile {
        name: "two_loop".into(),
        ground: "ground".into(),
        bodies: ["ground", "link1", "link2", "link3", "slider", "link4"].map(String::from).to_vec(),
        joints: j,
    };
    // q of the tree joints in file order: Ra(1) Cb(2) Sc(3) Pe(1) Sf(3).
    close_at(file, &[0.4, -0.3, 0.25, 0.2, 0.1, -0.5, 0.35, 0.6, -0.2, 0.3])
}

/// The Bennett linkage: four revolute joints, opposite links equal (a, alpha) and (b, beta) with
/// a / sin(alpha) = b / sin(beta). Overconstrained: 5 cut equations, 3 coordinates, 1 degree of
/// freedom.
pub fn bennett(q_estimates: [f64; 3]) -> MechanismFile {
    let (a, alpha) = (1.0_f64, 30f64.to_radians());
    let beta = 60f64.to_radians();
    let b = a * beta.sin() / alpha.sin();
    let rx = |t: f64| euler(&axis_angle(Vector3::x(), t));
    let mut j = vec![
        joint("R1", "revolute", "ground", "l1"),
        joint("R2", "revolute", "l1", "l2"),
        joint("R3", "revolute", "l2", "l3"),
        joint("R4", "revolute", "l3", "ground"),
    ];
    j[1].s_parent = Some(vec![a, 0.0, 0.0]);
    j[1].frame_parent = Some(rx(alpha));
    j[2].s_parent = Some(vec![b, 0.0, 0.0]);
    j[2].frame_parent = Some(rx(beta));
    j[3].s_parent = Some(vec![a, 0.0, 0.0]);
    j[3].frame_parent = Some(rx(alpha));
    j[3].s_child = Some(vec![-b, 0.0, 0.0]);
    j[3].frame_child = Some(rx(-beta));
    j[3].cut = true;
    for (k, q) in q_estimates.iter().enumerate() {
        j[k].q = Some(vec![*q]);
    }
    MechanismFile {
        name: "bennett".into(),
        ground: "ground".into(),
        bodies: ["ground", "l1", "l2", "l3"].map(String::from).to_vec(),
        joints: j,
    }
}
