//! The analytic joint-space Jacobian (B, M, N columns through the cut-joint equations) against
//! central finite differences of the residual, for every joint kind in the tree, every cut kind
//! and every kind of unknown.

use nalgebra::Vector3;
use reassembly::kinematics::{jacobian, residual};
use reassembly::params::{Field, Param, apply_step, unknowns};
use reassembly::{Mechanism, Workspace};

use super::common::{euler, joint};
use reassembly::model::MechanismFile;

/// Every joint kind in the tree and every kind as a cut, with arbitrary attachments and frames
/// on both sides (the Jacobian holds anywhere, assembled or not).
fn zoo() -> Mechanism {
    zoo_towards(false)
}

/// [`zoo`], with its tree joints written pointing away from the ground or, `towards`, towards
/// it (each joint's parent the body farther from the ground).
fn zoo_towards(towards: bool) -> Mechanism {
    let kinds_tree = ["spherical", "universal", "cylindrical", "prismatic", "revolute", "fixed", "revolute"];
    let bodies: Vec<String> =
        (0..=kinds_tree.len()).map(|i| if i == 0 { "ground".into() } else { format!("b{i}") }).collect();
    let mut joints = Vec::new();
    let mut seed = 0.37_f64;
    let mut next = || {
        seed = (seed * 7.31 + 0.123).fract();
        2.0 * seed - 1.0
    };
    let random_frame = |next: &mut dyn FnMut() -> f64| {
        let w = Vector3::new(next(), next(), next()) * 1.5;
        euler(&reassembly::rotation::exp(&w))
    };
    for (k, kind) in kinds_tree.iter().enumerate() {
        let (near, far) = (&bodies[k], &bodies[k + 1]);
        let mut j =
            if towards { joint(&format!("T{k}"), kind, far, near) } else { joint(&format!("T{k}"), kind, near, far) };
        j.s_parent = Some(vec![next(), next(), next()]);
        j.s_child = Some(vec![next(), next(), next()]);
        j.frame_parent = Some(random_frame(&mut next));
        j.frame_child = Some(random_frame(&mut next));
        let nq = reassembly::model::JointKind::parse(kind).unwrap().nq();
        j.q = Some((0..nq).map(|_| next()).collect());
        joints.push(j);
    }
    let cuts = [
        ("spherical", 7, 0),
        ("universal", 3, 0),
        ("revolute", 5, 1),
        ("cylindrical", 4, 0),
        ("prismatic", 6, 2),
        ("fixed", 2, 0),
    ];
    for (k, (kind, a, b)) in cuts.iter().enumerate() {
        let mut j = joint(&format!("C{k}"), kind, &bodies[*a], &bodies[*b]);
        j.s_parent = Some(vec![next(), next(), next()]);
        j.s_child = Some(vec![next(), next(), next()]);
        j.frame_parent = Some(random_frame(&mut next));
        j.frame_child = Some(random_frame(&mut next));
        j.cut = true;
        joints.push(j);
    }
    Mechanism::from_file(MechanismFile { name: "zoo".into(), ground: "ground".into(), bodies, joints }).unwrap()
}

fn check_all_columns(model: &Mechanism) {
    let mut params = Vec::new();
    for k in 0..model.joints.len() {
        for field in Field::ALL {
            if field == Field::Q && model.joints[k].nq() == 0 {
                continue;
            }
            params.push(Param { joint: k, field });
        }
    }
    let us = unknowns(model, &params);
    let design = model.nominal.clone();
    let mut ws = Workspace::new(model);
    residual(model, &design, &mut ws);
    jacobian(model, &mut ws, &us);
    let analytic = ws.jacobian.clone();
    let h = 1e-6;
    let mut checked = 0;
    for (col, u) in us.iter().enumerate() {
        let mut step = vec![0.0; us.len()];
        let mut plus = design.clone();
        step[col] = h;
        apply_step(model, &mut plus, &us, &step);
        let mut minus = design.clone();
        step[col] = -h;
        apply_step(model, &mut minus, &us, &step);
        residual(model, &plus, &mut ws);
        let rp = ws.residual.clone();
        residual(model, &minus, &mut ws);
        let fd = (rp - &ws.residual) / (2.0 * h);
        let err = (&fd - analytic.column(col)).amax();
        let scale = 1.0 + fd.amax();
        assert!(
            err <= 1e-6 * scale,
            "column {col} ({}.{} [{}]): analytic {:?} vs finite differences {:?}",
            model.joints[u.joint].name,
            u.field.name(),
            u.component,
            analytic.column(col).as_slice(),
            fd.as_slice()
        );
        checked += 1;
    }
    assert_eq!(checked, analytic.ncols());
}

#[test]
fn every_column_of_every_joint_and_cut_kind_matches_finite_differences() {
    let m = zoo();
    assert_eq!(m.cuts.len(), 6);
    assert_eq!(m.nrows, 3 + 4 + 5 + 4 + 5 + 6);
    check_all_columns(&m);
}

#[test]
fn every_column_of_joints_written_towards_the_ground_matches_finite_differences() {
    let m = zoo_towards(true);
    assert!(m.tree.iter().all(|&k| m.joints[k].reversed), "the tree crosses every joint from its child");
    assert_eq!(m.cuts.len(), 6);
    check_all_columns(&m);
}

#[test]
fn fourbar_jacobian_matches_finite_differences() {
    check_all_columns(&super::common::fourbar());
}

/// Eq. 48-51 of the paper for the four-bar: the q1 column is Phi_z2 B_1 with
/// B_1 = [r~_1 h41; h41], Phi_z2 = [-I, r~_2 + s~_23].
#[test]
fn fourbar_q1_column_is_the_papers_b1_product() {
    let m = super::common::fourbar();
    let d = m.nominal.clone();
    let mut ws = Workspace::new(&m);
    residual(&m, &d, &mut ws);
    let us = unknowns(&m, &[Param::parse(&m, "R41.q").unwrap()]);
    jacobian(&m, &mut ws, &us);
    let crank = m.bodies.iter().position(|b| b == "crank").unwrap();
    let coupler = m.bodies.iter().position(|b| b == "coupler").unwrap();
    let r1 = ws.body_pos[crank];
    let h41 = m.nominal.joints[0].frame_parent * Vector3::z(); // A_4 = I
    let p2 = ws.body_pos[coupler] + ws.body_rot[coupler] * m.nominal.joints[3].s_parent;
    let (v, w) = (r1.cross(&h41), h41);
    // Phi_z2 [v; w] = -v + (r2 + s23) x w
    let expected = -v + p2.cross(&w);
    assert!((ws.jacobian.column(0) - expected).norm() < 1e-12);
}

/// `Places::copy` takes back a step (the solver's rejected chord step): copied from the design
/// before the step into another design, then back after the step, it gives the design before
/// the step to the bit, for free lists of coordinates only and of every kind of unknown; and
/// `Places::apply` returns the largest change of an unknown.
#[test]
fn places_copy_takes_a_step_back() {
    let model = zoo();
    for free in [vec!["q"], vec!["s"], vec!["q", "s", "p"]] {
        let params: Vec<Param> = free.iter().flat_map(|g| reassembly::params::group(&model, g).unwrap()).collect();
        let us = unknowns(&model, &params);
        let places = reassembly::params::Places::new(&model, &us);
        let before = model.nominal.clone();
        let mut other = model.nominal.clone();
        other.q.iter_mut().for_each(|v| *v += 1.0);
        other.joints.iter_mut().for_each(|p| p.s_parent.x -= 2.0);
        places.copy(&before, &mut other);
        let mut x = before.clone();
        // Entries of both signs, the largest in magnitude a negative one somewhere inside.
        let n = us.len() as f64;
        let mut step: Vec<f64> =
            (0..us.len()).map(|i| if i % 2 == 0 { 0.1 + 0.5 * i as f64 / n } else { -0.05 }).collect();
        let k = us.len() / 2;
        step[k] = -0.9;
        assert_eq!(places.apply(&mut x, &step), 0.9, "{free:?}: the largest change of an unknown");
        assert_ne!(x, before, "{free:?}: the step moves the design");
        places.copy(&other, &mut x);
        assert_eq!(x, before, "{free:?}");
    }
}
