//! Joints written in either direction: a tree joint whose parent is the body farther from the
//! ground keeps its meaning (q is the child's motion relative to the parent).

use reassembly::model::{Frame, file};
use reassembly::paper::{TABLE2, TABLE2_CHANGE};
use reassembly::params::Request;
use reassembly::solver::{SolveOptions, assemble, solve};
use reassembly::{Mechanism, SolverWorkspace};

use super::common::independent_violation;

/// The paper's four-bar with R43 written from the rocker to the ground: parent and child, their
/// attachments and frames swapped, its estimate negated. Nothing else reaches the rocker (S23
/// is cut), so the tree must cross R43 from its child.
fn fourbar_with_r43_towards_the_ground() -> Mechanism {
    let mut f = file::parse(reassembly::SPATIAL_FOURBAR_YAML).unwrap();
    let r43 = f.joints.iter_mut().find(|j| j.name == "R43").unwrap();
    std::mem::swap(&mut r43.parent, &mut r43.child);
    std::mem::swap(&mut r43.s_parent, &mut r43.s_child);
    std::mem::swap(&mut r43.frame_parent, &mut r43.frame_child);
    r43.q_deg = r43.q_deg.as_ref().map(|q| q.iter().map(|v| -v).collect());
    assert!(matches!(r43.frame_child, Some(Frame::Matrix(_))));
    Mechanism::from_file(f).unwrap()
}

fn degrees_apart(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

#[test]
fn a_joint_written_towards_the_ground_gives_the_papers_table2_with_its_q_negated() {
    let m = fourbar_with_r43_towards_the_ground();
    let r43 = m.joint_index("R43").unwrap();
    assert!(m.joints[r43].reversed && !m.joints[r43].cut);
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&m);
    let start = assemble(&m, &mut ws, &opts);
    assert!(start.report.converged, "{}", start.report.message);
    let (name, value) = TABLE2_CHANGE;
    let r = Request::parse(&m, &[(name.to_string(), value.to_vec())], &["q".to_string()]).unwrap();
    let o = solve(&m, &mut ws, &start.design, &r.changes, &r.free, &opts);
    assert!(o.report.converged, "{}", o.report.message);
    let q = |j: &str| m.q_of(&o.design, m.joint_index(j).unwrap()).iter().map(|v| v.to_degrees()).collect::<Vec<_>>();
    let paper = TABLE2[0].q_deg;
    assert!(degrees_apart(q("R41")[0], paper[0]) < 0.005, "{:?}", q("R41"));
    assert!(degrees_apart(q("U12")[0], paper[1]) < 0.005, "{:?}", q("U12"));
    assert!(degrees_apart(-q("R43")[0], paper[3]) < 0.005, "{:?} vs the paper's {}", q("R43"), paper[3]);
    assert!(independent_violation(&m, &o.design) < 1e-9);
}

#[test]
fn a_body_reached_by_no_joint_is_refused() {
    let mut f = file::parse(reassembly::SPATIAL_FOURBAR_YAML).unwrap();
    f.bodies.push("loose".into());
    let e = Mechanism::from_file(f).unwrap_err().to_string();
    assert!(e.contains("'loose' is not connected to the ground"), "{e}");
}

/// A tree with no loop (a serial arm, a URDF without loop closures): nothing to close, and a
/// change is the design at once.
#[test]
fn a_mechanism_without_loops_takes_its_changes() {
    let mut f = file::parse(reassembly::SPATIAL_FOURBAR_YAML).unwrap();
    f.joints.retain(|j| j.name != "S23");
    let m = Mechanism::from_file(f).unwrap();
    assert_eq!(m.nrows, 0);
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&m);
    let start = assemble(&m, &mut ws, &opts).design;
    let sets = [("U12.s_parent".to_string(), vec![2.5, 0.0, 0.0]), ("R41.q".to_string(), vec![0.3])];
    let r = Request::parse(&m, &sets, &["q".to_string()]).unwrap();
    let o = solve(&m, &mut ws, &start, &r.changes, &r.free, &opts);
    assert!(o.report.converged);
    let u12 = m.joint_index("U12").unwrap();
    assert_eq!(o.design.joints[u12].s_parent, nalgebra::Vector3::new(2.5, 0.0, 0.0));
    assert_eq!(m.q_of(&o.design, m.joint_index("R41").unwrap()), [0.3]);
}
