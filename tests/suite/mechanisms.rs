//! Mechanisms designed for the tests: several loops, every joint kind, every cut kind, and an
//! overconstrained loop (the Bennett linkage).

use reassembly::model::MechanismFile;
use reassembly::params::Request;
use reassembly::solver::{SolveOptions, assemble, solve};
use reassembly::{Mechanism, SolverWorkspace, kinematics};

use super::common::{assembled, bennett, close_at, independent_violation, joint, two_loop};

fn perturbed(mut f: MechanismFile, by: f64) -> MechanismFile {
    for j in &mut f.joints {
        if let Some(q) = &mut j.q {
            for (k, v) in q.iter_mut().enumerate() {
                *v += by * if k % 2 == 0 { 1.0 } else { -1.0 };
            }
        }
    }
    f
}

fn change(m: &Mechanism, d: &reassembly::Design, sets: &[(&str, Vec<f64>)], free: &[&str]) -> reassembly::Outcome {
    let sets: Vec<(String, Vec<f64>)> = sets.iter().map(|(n, v)| (n.to_string(), v.clone())).collect();
    let free: Vec<String> = free.iter().map(|s| s.to_string()).collect();
    let r = Request::parse(m, &sets, &free).unwrap();
    let mut ws = SolverWorkspace::new(m);
    solve(m, &mut ws, d, &r.changes, &r.free, &SolveOptions::default())
}

#[test]
fn two_loops_with_prismatic_and_cylindrical_joints_universal_and_revolute_cuts() {
    let f = two_loop();
    let exact = Mechanism::from_file(f.clone()).unwrap();
    assert!(independent_violation(&exact, &exact.nominal) < 1e-12, "the fixture closes at its q");
    let m = Mechanism::from_file(perturbed(f, 0.05)).unwrap();
    assert_eq!(m.cuts.len(), 2);
    assert!(independent_violation(&m, &m.nominal) > 1e-3, "the estimates do not close");
    let mut ws = SolverWorkspace::new(&m);
    let a = assemble(&m, &mut ws, &SolveOptions::default());
    assert!(a.report.converged, "{}", a.report.message);
    assert!(independent_violation(&m, &a.design) < 1e-9);

    for free in [&["q"][..], &["q", "s"], &["q", "s", "p"], &["s"]] {
        let o = change(
            &m,
            &a.design,
            &[("Sc.s_parent", vec![0.85, 0.05, 0.4]), ("Pe.s_parent", vec![0.3, 0.45, -0.2])],
            free,
        );
        assert!(o.report.converged, "free {free:?}: {}", o.report.message);
        assert!(independent_violation(&m, &o.design) < 1e-9, "free {free:?}");
        assert_eq!(o.design.joints[2].s_parent, nalgebra::Vector3::new(0.85, 0.05, 0.4));
    }
    // A large rotation of a cut joint's frame.
    let o = change(&m, &a.design, &[("Ud.frame_parent", vec![0.9, 0.3, -0.3, 0.1])], &["q"]);
    if o.report.converged {
        assert!(independent_violation(&m, &o.design) < 1e-9);
    }
}

/// A small change of each design parameter of each joint of the two-loop mechanism, one at a
/// time: attachment vectors moved by (0.01, -0.01, 0.005), frames turned by 0.01 rad about a
/// skew axis. Most tree joints' child-side vectors start at zero and their frames at the
/// identity, products forward kinematics leaves out while they do not vary. Each change closes
/// every cut under the independent evaluation and is held, with the joint coordinates free and
/// with every other parameter free too.
#[test]
fn a_change_of_any_parameter_of_any_joint_closes_the_loops() {
    let m = Mechanism::from_file(two_loop()).unwrap();
    let turn = reassembly::rotation::exp(&nalgebra::Vector3::new(0.003, -0.005, 0.008));
    let mut checked = 0;
    for (k, j) in m.joints.iter().enumerate() {
        let p = &m.nominal.joints[k];
        let vector = |v: &nalgebra::Vector3<f64>| {
            (v + nalgebra::Vector3::new(0.01, -0.01, 0.005)).iter().copied().collect::<Vec<f64>>()
        };
        let frame = |c: &nalgebra::Matrix3<f64>| {
            let t = turn * c;
            (0..9).map(|i| t[(i / 3, i % 3)]).collect::<Vec<f64>>()
        };
        let changes = [
            ("s_parent", vector(&p.s_parent)),
            ("s_child", vector(&p.s_child)),
            ("frame_parent", frame(&p.frame_parent)),
            ("frame_child", frame(&p.frame_child)),
        ];
        // Every other joint's child-side vector and frame free too (groups `s` and `p` have
        // the cut joints' only).
        let others: Vec<String> = m
            .joints
            .iter()
            .filter(|o| o.name != j.name)
            .flat_map(|o| [format!("{}.s_child", o.name), format!("{}.frame_child", o.name)])
            .collect();
        let wide: Vec<&str> = ["q", "s", "p"].into_iter().chain(others.iter().map(String::as_str)).collect();
        for (field, value) in &changes {
            let name = format!("{}.{field}", j.name);
            for free in [&["q"][..], &wide] {
                let o = change(&m, &m.nominal, &[(name.as_str(), value.clone())], free);
                assert!(o.report.converged, "{name}, free {free:?}: {}", o.report.message);
                // Newton's convergence from this close (quadratic once the loops' Jacobian is
                // right): a few iterations, not a continuation's many.
                assert!(o.report.iterations <= 5, "{name}, free {free:?}: {} iterations", o.report.iterations);
                assert!(independent_violation(&m, &o.design) < 1e-9, "{name}, free {free:?}");
                let (set, _) = reassembly::Change::parse(&m, &name, value).unwrap();
                assert_eq!(reassembly::params::get(&m, &o.design, set.param), set.value, "{name} held");
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 7 * 4 * 2);
}

/// A solve that fails reports the residual of the design it returns (not of a trial point or
/// of a stage of the continuation it stopped in), cut by cut: out of iterations with and
/// without continuation, and for the impossible design (link 2 too short).
#[test]
fn a_failed_solve_reports_the_residual_of_the_design_it_returns() {
    let (m, mut ws, start) = assembled(&SolveOptions::default());
    let mut failures = 0;
    // Table 2's change, link 2 too short, Table 3's (a frame turned a quarter turn, which the
    // continuation takes in stages).
    let table3 = ("R43.frame_parent".to_string(), reassembly::paper::TABLE3_MATRIX.to_vec());
    for (change, limits) in [
        (("S23.s_parent".to_string(), vec![0.0, -10.0, 0.0]), 1..13),
        (("S23.s_parent".to_string(), vec![0.0, -6.0, 0.0]), 100..101),
        (table3, 1..30),
    ] {
        let label = format!("{change:?}");
        let r = Request::parse(&m, &[change], &["q".to_string()]).unwrap();
        for max_iterations in limits {
            for continuation in [true, false] {
                let opts = SolveOptions { max_iterations, continuation, ..SolveOptions::default() };
                let o = solve(&m, &mut ws, &start, &r.changes, &r.free, &opts);
                if o.report.converged {
                    continue;
                }
                failures += 1;
                let mut fresh = reassembly::Workspace::new(&m);
                kinematics::residual(&m, &o.design, &mut fresh);
                let what = format!("{label}, {max_iterations} iterations, continuation {continuation}");
                // To rounding (poses of size 10, to a few 1e-15): the solver's evaluations turn
                // the sines and cosines they had (`kinematics::turned`), a fresh one takes them.
                let norm = fresh.residual.norm();
                assert!((o.report.residual_norm - norm).abs() <= 1e-12, "{what}: {} {norm}", o.report.residual_norm);
                assert!(
                    (o.report.cut_residuals[0] - norm).abs() <= 1e-12 && o.report.cut_residuals.len() == 1,
                    "{what}: {:?} {norm}",
                    o.report.cut_residuals
                );
                let said = format!("smallest ||Phi|| reached {:.3e}", o.report.residual_norm);
                assert!(
                    o.report.message.starts_with("not assembled: ") && o.report.message.contains(&said),
                    "{what}: {}",
                    o.report.message
                );
            }
        }
    }
    assert!(failures >= 10, "{failures} failed solves checked");
}

/// Parameters that move no cut joint (those of a body hanging off a loop) are free but have
/// nothing to close: a solve leaves them as they were, to the bit, however many steps it takes.
#[test]
fn free_parameters_that_move_no_cut_keep_their_values() {
    let mut f = two_loop();
    f.bodies.push("tip".into());
    let mut tip = joint("tip_joint", "revolute", "link4", "tip");
    tip.s_parent = Some(vec![0.3, -0.2, 0.1]);
    tip.q = Some(vec![0.7]);
    f.joints.push(tip);
    let m = Mechanism::from_file(f).unwrap();
    let k = m.joint_index("tip_joint").unwrap();
    for free in [&["q"][..], &["q", "s"], &["q", "s", "p", "tip_joint.s_child", "tip_joint.frame_child"]] {
        let o = change(&m, &m.nominal, &[("Sc.s_parent", vec![0.85, 0.05, 0.4])], free);
        assert!(o.report.converged && o.report.iterations >= 2, "free {free:?}: {}", o.report.message);
        assert!(independent_violation(&m, &o.design) < 1e-9, "free {free:?}");
        assert_eq!(o.design.joints[k], m.nominal.joints[k], "free {free:?}");
        assert_eq!(m.q_of(&o.design, k), [0.7], "free {free:?}");
    }
}

/// Two independent four-bars, the second with nothing free (its loop a block without
/// unknowns): Table 2's change of the first takes the same chord steps and iterations as the
/// four-bar alone, and the second stays as it was.
#[test]
fn a_loop_with_nothing_free_leaves_the_others_their_chord_steps() {
    use reassembly::generate::{Kind, fourbars};
    use reassembly::params::{Change, free_params};
    let opts = SolveOptions::default();
    let solved = |m: &Mechanism, change: &str, free: &[String]| {
        let mut ws = SolverWorkspace::new(m);
        let mut design = assemble(m, &mut ws, &opts).design;
        let before = design.clone();
        let (c, _) = Change::parse(m, change, &[0.0, -10.0, 0.0]).unwrap();
        let free = free_params(m, free, &[]).unwrap();
        let s = reassembly::solver::solve_in_place(m, &mut ws, &mut design, &[c], &free, &opts);
        (s, before, design)
    };
    let one = super::common::fourbar();
    let (alone, _, _) = solved(&one, "S23.s_parent", &["q".to_string()]);
    let two = Mechanism::from_file(fourbars(2, Kind::Independent)).unwrap();
    let first: Vec<String> = ["R41_1.q", "U12_1.q", "R43_1.q"].map(String::from).to_vec();
    let (s, before, after) = solved(&two, "S23_1.s_parent", &first);
    assert!(s.converged && alone.converged && alone.chord_steps >= 1, "{s:?} {alone:?}");
    assert_eq!((s.iterations, s.chord_steps), (alone.iterations, alone.chord_steps), "{s:?} {alone:?}");
    for j in ["R41_2", "U12_2", "R43_2"] {
        let k = two.joint_index(j).unwrap();
        assert_eq!(two.q_of(&after, k), two.q_of(&before, k), "{j}");
    }
    assert!(independent_violation(&two, &after) < 1e-9);
}

/// The iteration budget bounds every part of a solve, the least-squares finish included: the
/// impossible design (link 2 too short) with 20, 40 or 60 iterations allowed stops at exactly
/// that many, out of iterations (the continuation may take three fifths, the least squares the
/// rest).
#[test]
fn the_iteration_budget_bounds_the_least_squares_too() {
    let (m, mut ws, start) = assembled(&SolveOptions::default());
    let r = Request::parse(&m, &[("S23.s_parent".to_string(), vec![0.0, -6.0, 0.0])], &["q".to_string()]).unwrap();
    for n in [20, 40, 60] {
        let opts = SolveOptions { max_iterations: n, ..SolveOptions::default() };
        let o = solve(&m, &mut ws, &start, &r.changes, &r.free, &opts);
        assert!(!o.report.converged);
        assert_eq!(o.report.iterations, n, "{}", o.report.message);
        assert!(
            o.report.message.starts_with(&format!("not assembled: iteration limit reached after {n} iterations")),
            "{}",
            o.report.message
        );
    }
    // The plain iteration (no continuation) stops when it has not beaten its smallest residual
    // for 8 steps, well within the budget.
    let opts = SolveOptions { continuation: false, ..SolveOptions::default() };
    let o = solve(&m, &mut ws, &start, &r.changes, &r.free, &opts);
    assert!(o.report.iterations > 8 && o.report.iterations < 20, "{}", o.report.message);
    assert!(
        o.report.message.starts_with(&format!(
            "not assembled: the Newton iteration stopped contracting after {} iterations",
            o.report.iterations
        )),
        "{}",
        o.report.message
    );
}

#[test]
fn every_cut_kind_closes_after_a_design_change() {
    let mut j = vec![
        joint("S1", "spherical", "ground", "a1"),
        joint("U1", "universal", "a1", "a2"),
        joint("R1", "revolute", "a2", "a3"),
        joint("Cyl", "cylindrical", "a3", "ground"),
        joint("S2", "spherical", "ground", "b1"),
        joint("P2", "prismatic", "b1", "b2"),
        joint("S3", "spherical", "b2", "b3"),
        joint("Pri", "prismatic", "b3", "a2"),
        joint("S4", "spherical", "ground", "c1"),
        joint("C4", "cylindrical", "c1", "c2"),
        joint("S5", "spherical", "c2", "c3"),
        joint("Fix", "fixed", "c3", "ground"),
    ];
    let mut seed = 0.1_f64;
    for jf in &mut j {
        seed = (seed * 3.7 + 0.31).fract();
        jf.s_parent = Some(vec![seed, 1.0 - seed, 0.5 * seed]);
        jf.frame_parent =
            Some(super::common::euler(&reassembly::rotation::exp(&nalgebra::Vector3::new(seed, -seed, 0.3))));
    }
    let f = MechanismFile {
        name: "cuts".into(),
        ground: "ground".into(),
        bodies: ["ground", "a1", "a2", "a3", "b1", "b2", "b3", "c1", "c2", "c3"].map(String::from).to_vec(),
        joints: j,
    };
    let q: Vec<f64> = (0..Mechanism::from_file(f.clone()).unwrap().nq).map(|i| 0.2 + 0.07 * i as f64).collect();
    let f = close_at(f, &q);
    let m = Mechanism::from_file(perturbed(f, 0.02)).unwrap();
    let kinds: Vec<_> = m.cuts.iter().map(|c| m.joints[c.joint].kind.name()).collect();
    assert_eq!(kinds, ["cylindrical", "prismatic", "fixed"]);
    let mut ws = SolverWorkspace::new(&m);
    let a = assemble(&m, &mut ws, &SolveOptions::default());
    assert!(a.report.converged, "{}", a.report.message);
    assert!(independent_violation(&m, &a.design) < 1e-9);
    let o =
        change(&m, &a.design, &[("S3.s_parent", vec![0.1, 0.2, 0.3]), ("S5.s_parent", vec![0.3, 0.2, 0.1])], &["q"]);
    assert!(o.report.converged, "{}", o.report.message);
    assert!(independent_violation(&m, &o.design) < 1e-9);
}

fn rank(m: &Mechanism, d: &reassembly::Design) -> usize {
    let mut ws = SolverWorkspace::new(m);
    let us = reassembly::params::unknowns(m, &reassembly::params::group(m, "q").unwrap());
    kinematics::residual(m, d, &mut ws.kinematics);
    kinematics::jacobian(m, &mut ws.kinematics, &us);
    let sv = ws.kinematics.jacobian.clone().svd(false, false).singular_values;
    sv.iter().filter(|s| **s > 1e-8 * sv.max()).count()
}

#[test]
fn bennett_linkage_is_overconstrained_and_mobile() {
    let m = Mechanism::from_file(bennett([0.6, 2.0, -0.5])).unwrap();
    assert_eq!(m.nrows, 5);
    assert_eq!(m.nq, 3);
    let mut ws = SolverWorkspace::new(&m);
    let a = assemble(&m, &mut ws, &SolveOptions::default());
    assert!(a.report.converged, "{}", a.report.message);
    assert!(independent_violation(&m, &a.design) < 1e-9);
    // 5 equations of rank 2: one degree of freedom with three redundant equations.
    assert_eq!(rank(&m, &a.design), 2);
    // It moves: drive R1 through a range and re-assemble R2, R3 each time.
    let mut d = a.design.clone();
    for step in 1..=6 {
        let q1 = a.design.q[0] + 0.1 * step as f64;
        let o = change(&m, &d, &[("R1.q", vec![q1])], &["R2.q", "R3.q"]);
        assert!(o.report.converged, "q1 = {q1}: {}", o.report.message);
        assert!(independent_violation(&m, &o.design) < 1e-9);
        assert!((o.design.q[0] - q1).abs() < 1e-15);
        d = o.design;
    }
}

#[test]
fn a_generic_four_revolute_loop_does_not_move() {
    // Break Bennett's condition: the same driving must fail.
    let mut f = bennett([0.6, 2.0, -0.5]);
    f.joints[2].s_parent = Some(vec![1.2, 0.0, 0.0]);
    let m = Mechanism::from_file(f).unwrap();
    let mut ws = SolverWorkspace::new(&m);
    let a = assemble(&m, &mut ws, &SolveOptions::default());
    assert!(!a.report.converged, "a generic 4R loop with these estimates cannot close");
}

#[test]
fn generated_chains_and_independent_loops_reassemble_as_independent_blocks() {
    use reassembly::generate::{Kind, design_change, fourbars};
    for kind in [Kind::Chain, Kind::Independent] {
        let n = 12;
        let m = Mechanism::from_file(fourbars(n, kind)).unwrap();
        assert!(m.warnings.is_empty(), "{:?}", m.warnings);
        let q = reassembly::params::unknowns(&m, &reassembly::params::group(&m, "q").unwrap());
        // Point equations in the junction frame: no loop's rows depend on another loop's joints.
        let blocks = reassembly::solver::Blocks::new(&m, &q);
        assert_eq!((blocks.len(), blocks.is_empty()), (n, false), "{kind:?}");
        // Each loop a block of its own four coordinates (R41, U12, R43), none of another's.
        let mut seen: Vec<usize> = blocks
            .iter()
            .flat_map(|(cuts, cols)| {
                assert_eq!((cuts.len(), cols.len()), (1, 4), "{kind:?}");
                cols.to_vec()
            })
            .collect();
        seen.sort();
        assert_eq!(seen, (0..q.len()).collect::<Vec<_>>(), "{kind:?}");
        // No cut joint, no block.
        let open = Mechanism::from_file(fourbars(1, kind)).unwrap();
        let mut tree = open.source.clone();
        tree.joints.retain(|j| !j.cut);
        let tree = Mechanism::from_file(tree).unwrap();
        let none = reassembly::solver::Blocks::new(
            &tree,
            &reassembly::params::unknowns(&tree, &reassembly::params::group(&tree, "q").unwrap()),
        );
        assert_eq!((none.len(), none.is_empty()), (0, true), "{kind:?}");
        let mut ws = SolverWorkspace::new(&m);
        let a = assemble(&m, &mut ws, &SolveOptions::default());
        assert!(a.report.converged, "{kind:?}: {}", a.report.message);
        let free = ["q".to_string()];
        let r = Request::parse(&m, &design_change(n), &free).unwrap();
        let o = solve(&m, &mut ws, &a.design, &r.changes, &r.free, &SolveOptions::default());
        assert!(o.report.converged, "{kind:?}: {}", o.report.message);
        assert!(independent_violation(&m, &o.design) < 1e-9);
        // Every loop reaches the paper's Table 2 column 4: the loops are copies.
        let r41: Vec<f64> = (1..=n)
            .map(|k| o.design.q[m.joints[m.joint_index(&format!("R41_{k}")).unwrap()].q_offset].to_degrees())
            .collect();
        for v in r41 {
            assert!((v - 28.9745).abs() < 0.005, "{kind:?}: {v}");
        }
    }
}

/// The largest scale mechanism `reassembly generate` writes (10 000 loops, about 9 MB of YAML)
/// loads from its text: the YAML parser's default budget of 250 000 nodes refused it.
#[test]
fn generated_ten_thousand_loops_load_from_their_yaml() {
    use reassembly::generate::{Kind, fourbars};
    let n = 10_000;
    let text = reassembly::model::file::to_yaml(&fourbars(n, Kind::Chain)).unwrap();
    let m = Mechanism::from_yaml(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((m.cuts.len(), m.joints.len(), m.bodies.len()), (n, 4 * n, 3 * n + 1));
}

#[test]
fn shipped_bennett_config_is_the_test_fixture() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/bennett.yaml")).unwrap();
    let shipped = Mechanism::from_yaml(&text).unwrap();
    let fixture = Mechanism::from_file(bennett([0.6, 2.0, -0.5])).unwrap();
    assert_eq!(shipped.nominal, fixture.nominal);
}

/// A solve sets the ground's pose itself (its later evaluations leave it as the first wrote it):
/// in a workspace whose ground pose was overwritten, the two-loop mechanism (both cut joints
/// hang on the ground, whose frame their equations read) assembles to the very design it does
/// in a new workspace.
#[test]
fn a_solve_writes_the_grounds_pose() {
    let m = Mechanism::from_file(perturbed(two_loop(), 0.05)).unwrap();
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&m);
    ws.kinematics.body_rot[m.ground] = reassembly::rotation::exp(&nalgebra::Vector3::new(0.3, -0.2, 0.1));
    ws.kinematics.body_pos[m.ground] = nalgebra::Vector3::new(1.0, 2.0, 3.0);
    let a = assemble(&m, &mut ws, &opts);
    let b = assemble(&m, &mut SolverWorkspace::new(&m), &opts);
    assert!(a.report.converged && b.report.converged, "{} / {}", a.report.message, b.report.message);
    assert_eq!(a.design, b.design);
    assert!(independent_violation(&m, &a.design) < 1e-9);
}

/// A change of a parameter the solve may move is only where that parameter starts: solving it
/// is solving the design with that value written in and no change, to the bit (iterations,
/// stages and design; the same free list, whose order is the unknowns' order), also where the
/// continuation takes stages. Here the four-bar's link 2 shortened to 6 (no configuration
/// closes that with q alone) with the attachment vectors free, and U12's angles moved far (six
/// stages); each named in the free list (a changed parameter is held unless named).
#[test]
fn a_change_of_a_free_parameter_is_a_start() {
    let opts = SolveOptions::default();
    let (m, mut ws, d) = assembled(&opts);
    for (set, free) in [
        (("S23.s_parent", vec![0.0, -6.0, 0.0]), &["q", "s", "S23.s_parent"][..]),
        (("U12.q", vec![2.0, -1.0]), &["q", "U12.q"][..]),
    ] {
        let free: Vec<String> = free.iter().map(|s| s.to_string()).collect();
        let r = Request::parse(&m, &[(set.0.to_string(), set.1.clone())], &free).unwrap();
        assert!(r.free.contains(&r.changes[0].param), "{}", set.0);
        let changed = solve(&m, &mut ws, &d, &r.changes, &r.free, &opts);
        let mut written = d.clone();
        reassembly::params::set(&m, &mut written, r.changes[0].param, &r.changes[0].value);
        let started = solve(&m, &mut ws, &written, &[], &r.free, &opts);
        assert!(changed.report.converged, "{}: {}", set.0, changed.report.message);
        assert_eq!(
            (changed.report.iterations, changed.report.stages),
            (started.report.iterations, started.report.stages),
            "{}",
            set.0
        );
        assert_eq!(changed.design, started.design, "{}", set.0);
    }
}

/// A structure without a single joint coordinate (two fixed joints, one of them a cut whose
/// attachment leaves a gap of 0.5 along x) is closed by its attachment vectors alone, with and
/// without continuation; the closing attachments are checked by the independent evaluation.
#[test]
fn a_structure_without_coordinates_is_closed_by_its_attachments() {
    let mut base = joint("Fa", "fixed", "ground", "beam");
    base.s_parent = Some(vec![1.0, 0.0, 0.0]);
    let mut cut = joint("Fb", "fixed", "beam", "ground");
    cut.s_parent = Some(vec![0.5, 0.0, 0.0]);
    cut.s_child = Some(vec![2.0, 0.0, 0.0]);
    cut.cut = true;
    let file = MechanismFile {
        name: "beam".into(),
        ground: "ground".into(),
        bodies: vec!["ground".into(), "beam".into()],
        joints: vec![base, cut],
    };
    let m = Mechanism::from_file(file).unwrap();
    assert_eq!(m.nq, 0);
    assert!((independent_violation(&m, &m.nominal) - 0.5).abs() < 1e-12, "the gap");
    for continuation in [true, false] {
        let opts = SolveOptions { continuation, ..SolveOptions::default() };
        let r = Request::parse(&m, &[], &["s".into()]).unwrap();
        let o = solve(&m, &mut SolverWorkspace::new(&m), &m.nominal, &r.changes, &r.free, &opts);
        assert!(o.report.converged, "continuation {continuation}: {}", o.report.message);
        assert!(independent_violation(&m, &o.design) < 1e-12, "continuation {continuation}");
    }
}
