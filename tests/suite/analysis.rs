//! Mobility, sensitivity (against finite differences of full re-solves) and driving.

use reassembly::analysis::{mobility, sensitivity};
use reassembly::params::{Request, group};
use reassembly::solver::{SolveOptions, assemble, solve};
use reassembly::{Mechanism, Param, SolverWorkspace};

use super::common::{Scratch, assembled, bennett, fourbar, independent_violation, two_loop};

#[test]
fn fourbar_mobility_is_one_idle_coordinate_so_it_is_a_structure() {
    let m = fourbar();
    let mut ws = SolverWorkspace::new(&m);
    let a = assemble(&m, &mut ws, &SolveOptions::default());
    let mo = mobility(&m, &mut ws.kinematics, &a.design, &group(&m, "q").unwrap(), 1e-9);
    assert_eq!((mo.rank, mo.dof, mo.redundant), (3, 1, 0));
    assert_eq!(mo.idle, ["U12.q[1]"]);
    assert_eq!(mo.dof_without_idle, 0, "without the idle spin of the coupler, nothing moves");
    assert!(mo.smallest_singular_value > 0.1);
}

#[test]
fn bennett_mobility_is_one_with_three_redundant_equations() {
    let m = Mechanism::from_file(bennett([0.6, 2.0, -0.5])).unwrap();
    let mut ws = SolverWorkspace::new(&m);
    let a = assemble(&m, &mut ws, &SolveOptions::default());
    assert!(a.report.converged);
    let mo = mobility(&m, &mut ws.kinematics, &a.design, &group(&m, "q").unwrap(), 1e-9);
    assert_eq!((mo.rank, mo.dof, mo.redundant, mo.dof_without_idle), (2, 1, 3, 1));
    assert!(mo.idle.is_empty());
    assert_eq!(mo.smallest_singular_value, 0.0, "rank deficient");
}

/// dq/db against central differences of complete re-solves (each a Newton solve from the
/// assembled configuration with the parameter moved by +-h).
fn check_sensitivity(m: &Mechanism, free: &[&str], of: &str) {
    let mut ws = SolverWorkspace::new(m);
    let opts = SolveOptions { tolerance: 1e-13, step_tolerance: 1e-12, ..Default::default() };
    let a = assemble(m, &mut ws, &opts);
    assert!(a.report.converged);
    let free_s: Vec<String> = free.iter().map(|s| s.to_string()).collect();
    let p = Param::parse(m, of).unwrap();
    let fp = reassembly::params::free_params(m, &free_s, &[p]).unwrap();
    let (_, s) = sensitivity(m, &mut ws.kinematics, &a.design, &fp, p, 1e-9);
    let us = reassembly::params::unknowns(m, &fp);
    let h = 1e-6;
    for c in 0..s.ncols() {
        let mut sides = Vec::new();
        for sign in [1.0, -1.0] {
            let mut d = a.design.clone();
            let ub = reassembly::params::unknowns(m, &[p]);
            let mut step = vec![0.0; ub.len()];
            step[c] = sign * h;
            reassembly::params::apply_step(m, &mut d, &ub, &step);
            let change = reassembly::Change { param: p, value: reassembly::params::get(m, &d, p) };
            let o = solve(m, &mut ws, &a.design, &[change], &fp, &opts);
            assert!(o.report.converged);
            let x: Vec<f64> = us
                .iter()
                .map(|u| match u.field {
                    reassembly::params::Field::Q => o.design.q[m.joints[u.joint].q_offset + u.component],
                    reassembly::params::Field::SParent => o.design.joints[u.joint].s_parent[u.component],
                    reassembly::params::Field::SChild => o.design.joints[u.joint].s_child[u.component],
                    _ => panic!("frames as free unknowns are not compared here"),
                })
                .collect();
            sides.push(x);
        }
        for r in 0..s.nrows() {
            let fd = (sides[0][r] - sides[1][r]) / (2.0 * h);
            assert!(
                (fd - s[(r, c)]).abs() <= 1e-5 * (1.0 + fd.abs()),
                "{of}[{c}] row {r}: analytic {} vs re-solves {fd}",
                s[(r, c)]
            );
        }
    }
}

#[test]
fn sensitivity_matches_finite_differences_of_re_solves() {
    let m = fourbar();
    check_sensitivity(&m, &["q"], "U12.s_parent");
    check_sensitivity(&m, &["q"], "R43.frame_parent");
    check_sensitivity(&m, &["q"], "S23.s_child");
    check_sensitivity(&m, &["q", "s"], "S23.s_parent");
    let t = Mechanism::from_file(two_loop()).unwrap();
    check_sensitivity(&t, &["q"], "Sc.s_parent");
    check_sensitivity(&t, &["q"], "Ud.frame_child");
}

#[test]
fn driving_the_bennett_linkage_solves_the_passive_joints() {
    let m = Mechanism::from_file(bennett([0.6, 2.0, -0.5])).unwrap();
    let dir = Scratch::new();
    let path = dir.file("bennett.yaml", &reassembly::model::file::to_yaml(&m.source).unwrap());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_reassembly"))
        .args([
            "sweep",
            "--config",
            path.to_str().unwrap(),
            "--drive",
            "R1",
            "--from",
            "0.2",
            "--to",
            "1.2",
            "--steps",
            "10",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "step,drive:R1,converged,iterations,residual_norm,R1,R2,R3");
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    assert_eq!(rows.len(), 11);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[2], "true", "row {i}");
        let q: Vec<f64> = r[5..].iter().map(|v| v.parse().unwrap()).collect();
        assert!((q[0] - (0.2 + 0.1 * i as f64)).abs() < 1e-12);
        let mut d = m.nominal.clone();
        d.q.copy_from_slice(&q);
        assert!(independent_violation(&m, &d) < 1e-9, "row {i}");
    }
    // The four-bar is a structure: its crank cannot be driven.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_reassembly"))
        .args(["sweep", "--drive", "R41", "--from", "0", "--to", "0.2", "--steps", "2"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let _ = Request::parse(&m, &[], &[]);
}

/// The four-bar `m` (with whatever hangs off it) assembled, then link 2 shortened to 6 with the
/// joint coordinates free, which no configuration closes: the workspace, the failed outcome
/// (the closest configuration) and the parameter set.
fn shortened_to_impossible(m: &Mechanism, opts: &SolveOptions) -> (SolverWorkspace, reassembly::Outcome, Vec<Param>) {
    let mut ws = SolverWorkspace::new(m);
    let a = assemble(m, &mut ws, opts);
    let r = Request::parse(m, &[("S23.s_parent".into(), vec![0.0, -6.0, 0.0])], &["q".into()]).unwrap();
    let o = solve(m, &mut ws, &a.design, &r.changes, &r.free, opts);
    assert!(!o.report.converged);
    let held = r.changes.iter().map(|c| c.param).collect();
    (ws, o, held)
}

#[test]
fn nearest_feasible_design_for_the_impossible_change() {
    let m = fourbar();
    let opts = SolveOptions::default();
    let (mut ws, o, held) = shortened_to_impossible(&m, &opts);
    let s = reassembly::params::free_params(&m, &["s".into()], &held).unwrap();
    let nf = reassembly::modes::nearest_feasible(&m, &mut ws, &o.design, &s, &opts);
    assert!(nf.report.converged, "{}", nf.report.message);
    assert!(independent_violation(&m, &nf.design) < 1e-9, "the suggested design assembles");
    assert_eq!(nf.design.joints[3].s_parent, o.design.joints[3].s_parent, "the set parameter is kept");
    assert_eq!(nf.design.q, o.design.q, "only design parameters move");
    // Smallest: moving one attachment by the gap alone would close it, so the change is at most
    // the gap ||Phi|| of the closest configuration.
    let change: f64 = (0..m.joints.len())
        .map(|k| {
            (nf.design.joints[k].s_parent - o.design.joints[k].s_parent).norm_squared()
                + (nf.design.joints[k].s_child - o.design.joints[k].s_child).norm_squared()
        })
        .sum::<f64>()
        .sqrt();
    assert!(change <= o.report.residual_norm + 1e-9, "change {change} vs gap {}", o.report.residual_norm);
}

/// The nearest feasible design's list of moved parameters is every free attachment vector and
/// frame that the suggestion changes (by more than 1e-12, compared field by field on the two
/// designs) and none it keeps: a body hanging off the rocker, whose joint's vector and frame are
/// free but move no cut joint, is not in it; the set parameter is kept and not in it either.
#[test]
fn the_nearest_feasible_design_lists_the_parameters_it_moves_and_only_those() {
    use reassembly::params::Field;
    let mut f = fourbar().source.clone();
    f.bodies.push("tip".into());
    let mut tip = super::common::joint("tip_joint", "revolute", "rocker", "tip");
    tip.s_parent = Some(vec![0.3, -0.2, 0.1]);
    f.joints.push(tip);
    let m = Mechanism::from_file(f).unwrap();
    let opts = SolveOptions::default();
    let (mut ws, o, held) = shortened_to_impossible(&m, &opts);
    let (nf, moved) =
        reassembly::modes::nearest_feasible_in(&m, &mut ws, &o.design, &["s", "p"], &held, &opts).unwrap();
    assert!(nf.report.converged, "{}", nf.report.message);
    assert!(independent_violation(&m, &nf.design) < 1e-9);
    let listed = |joint: usize, field: Field| moved.iter().any(|(p, _)| p.joint == joint && p.field == field);
    let mut changed = 0;
    for (k, (before, after)) in o.design.joints.iter().zip(&nf.design.joints).enumerate() {
        for (field, apart) in [
            (Field::SParent, (after.s_parent - before.s_parent).norm()),
            (Field::SChild, (after.s_child - before.s_child).norm()),
            (Field::FrameParent, (after.frame_parent - before.frame_parent).norm()),
            (Field::FrameChild, (after.frame_child - before.frame_child).norm()),
        ] {
            assert_eq!(listed(k, field), apart > 1e-12, "{}, {field:?}: moved {apart:e}", m.joints[k].name);
            changed += usize::from(apart > 1e-12);
        }
    }
    assert!(changed >= 4 && moved.len() == changed, "{changed} changed, {} listed", moved.len());
    let t = m.joint_index("tip_joint").unwrap();
    assert_eq!(nf.design.joints[t], o.design.joints[t]);
    assert!(!listed(m.joint_index("S23").unwrap(), Field::SParent));
}

/// The free-list groups of the four-bar, from its file: `q` the joints with coordinates (the
/// spherical cut joint S23 has none), `s` every joint's `s_parent` and the cut joint's
/// `s_child`, `p` the same for the frames.
#[test]
fn the_groups_are_the_joints_with_coordinates_and_every_attachment() {
    let m = fourbar();
    let names = |g: &str| -> Vec<Param> { g.split(' ').map(|n| Param::parse(&m, n).unwrap()).collect() };
    assert_eq!(group(&m, "q").unwrap(), names("R41.q U12.q R43.q"));
    assert_eq!(group(&m, "s").unwrap(), names("R41.s_parent U12.s_parent R43.s_parent S23.s_parent S23.s_child"));
    assert_eq!(
        group(&m, "p").unwrap(),
        names("R41.frame_parent U12.frame_parent R43.frame_parent S23.frame_parent S23.frame_child")
    );
    assert_eq!(group(&m, "x"), None);
}

/// The names of the unknowns that the JSON sensitivities and the node's Analyze response carry:
/// `J.q` for a joint with one coordinate, `J.q[i]` for several, `J.field[i]` for every vector.
#[test]
fn unknowns_are_named_by_joint_field_and_component() {
    let m = fourbar();
    let mut ws = SolverWorkspace::new(&m);
    let a = assemble(&m, &mut ws, &SolveOptions::default());
    let free = [
        Param::parse(&m, "R41.q").unwrap(),
        Param::parse(&m, "U12.q").unwrap(),
        Param::parse(&m, "R43.s_parent").unwrap(),
    ];
    let (names, _) =
        sensitivity(&m, &mut ws.kinematics, &a.design, &free, Param::parse(&m, "S23.s_parent").unwrap(), 1e-9);
    assert_eq!(names, ["R41.q", "U12.q[0]", "U12.q[1]", "R43.s_parent[0]", "R43.s_parent[1]", "R43.s_parent[2]"]);
}

/// The singular values of the Jacobian of `free` at `design` taken by central differences
/// of the residual (not the analytic Jacobian), largest first.
fn central_difference_singular_values(
    m: &Mechanism,
    ws: &mut SolverWorkspace,
    design: &reassembly::Design,
    free: &[Param],
) -> nalgebra::DVector<f64> {
    use reassembly::kinematics::residual;
    use reassembly::params::{apply_step, unknowns};
    let us = unknowns(m, free);
    let h = 1e-6;
    residual(m, design, &mut ws.kinematics);
    let mut j = nalgebra::DMatrix::zeros(ws.kinematics.residual.len(), us.len());
    for c in 0..us.len() {
        let mut e = vec![0.0; us.len()];
        let mut side = |sign: f64| {
            let mut d = design.clone();
            e[c] = sign * h;
            apply_step(m, &mut d, &us, &e);
            residual(m, &d, &mut ws.kinematics);
            ws.kinematics.residual.clone()
        };
        let (plus, minus) = (side(1.0), side(-1.0));
        j.set_column(c, &((plus - minus) / (2.0 * h)));
    }
    let mut sv: Vec<f64> = j.svd(false, false).singular_values.iter().copied().collect();
    sv.sort_by(|a, b| b.total_cmp(a));
    nalgebra::DVector::from_vec(sv)
}

/// The rank cut is relative to the largest singular value: a rank tolerance between the
/// four-bar's two smallest singular values (relative to its largest; all three from a
/// central-difference Jacobian) counts one direction out: rank 2, two degrees of freedom, one
/// redundant equation, a smallest singular value of 0 and a smallest nonzero one of the middle
/// value. Without loops there is nothing to count: rank 0, every coordinate a degree of freedom,
/// a smallest singular value of 0.
#[test]
fn the_rank_cut_is_relative_to_the_largest_singular_value() {
    let (m, mut ws, design) = assembled(&SolveOptions::default());
    let q = group(&m, "q").unwrap();
    let sv = central_difference_singular_values(&m, &mut ws, &design, &q);
    assert_eq!(sv.len(), 3);
    assert!(sv[0] > 2.0 * sv[1] && sv[1] > 2.0 * sv[2], "{sv}");
    let tolerance = (sv[1] * sv[2]).sqrt() / sv[0];
    let mo = mobility(&m, &mut ws.kinematics, &design, &q, tolerance);
    assert_eq!((mo.rank, mo.dof, mo.redundant), (2, 2, 1));
    assert_eq!(mo.smallest_singular_value, 0.0);
    assert!((mo.largest_singular_value - sv[0]).abs() < 1e-6 * sv[0], "{} {}", mo.largest_singular_value, sv[0]);
    assert!(
        (mo.smallest_nonzero_singular_value - sv[1]).abs() < 1e-6 * sv[0],
        "{} {}",
        mo.smallest_nonzero_singular_value,
        sv[1]
    );

    let mut tree = m.source.clone();
    tree.joints.retain(|j| !j.cut);
    let tree = Mechanism::from_file(tree).unwrap();
    let mo = mobility(&tree, &mut reassembly::Workspace::new(&tree), &tree.nominal, &group(&tree, "q").unwrap(), 1e-9);
    assert_eq!((mo.rank, mo.equations, mo.unknowns, mo.dof, mo.redundant), (0, 0, 4, 4, 0));
    assert_eq!((mo.smallest_singular_value, mo.largest_singular_value), (0.0, 0.0));
}

/// The Bennett linkage's Jacobian is rank-deficient by construction (three redundant
/// equations), so its smallest singular value is 0; the smallest one above the rank cut is the
/// informative distance to a singularity. Checked against the SVD of a Jacobian taken by
/// central differences of the residual (not the analytic one).
#[test]
fn mobility_reports_the_smallest_nonzero_singular_value() {
    for (m, free) in [(Mechanism::from_file(bennett([0.6, 2.0, -0.5])).unwrap(), "q"), (fourbar(), "q")] {
        let mut ws = SolverWorkspace::new(&m);
        let a = assemble(&m, &mut ws, &SolveOptions::default());
        let fp = group(&m, free).unwrap();
        let mo = mobility(&m, &mut ws.kinematics, &a.design, &fp, 1e-9);
        let sv = central_difference_singular_values(&m, &mut ws, &a.design, &fp);
        let smax = sv.max();
        let nonzero = sv.iter().copied().filter(|s| *s > 1e-6 * smax).fold(f64::INFINITY, f64::min);
        assert!(
            (mo.smallest_nonzero_singular_value - nonzero).abs() < 1e-6 * smax,
            "{} {nonzero}",
            mo.smallest_nonzero_singular_value
        );
        assert!(mo.smallest_nonzero_singular_value > 0.1, "{}", mo.smallest_nonzero_singular_value);
        if mo.rank == mo.equations.min(mo.unknowns) {
            assert_eq!(mo.smallest_nonzero_singular_value, mo.smallest_singular_value, "full rank: the same");
        } else {
            assert_eq!(mo.smallest_singular_value, 0.0);
        }
    }
}

/// A solve with nothing free says so, with the changed design and its residual, after no
/// iteration; with nothing to change it is assembled.
#[test]
fn a_solve_with_nothing_free_says_so() {
    let m = fourbar();
    let mut ws = SolverWorkspace::new(&m);
    let a = assemble(&m, &mut ws, &SolveOptions::default());
    let r = Request::parse(&m, &[("S23.s_parent".into(), vec![0.0, -10.0, 0.0])], &[]).unwrap();
    let o = solve(&m, &mut ws, &a.design, &r.changes, &[], &SolveOptions::default());
    assert!(!o.report.converged);
    assert_eq!(o.report.iterations, 0);
    assert!(o.report.message.starts_with("not assembled: nothing is free to move (the request sets every unknown of the free list); the changed design has ||Phi|| = "), "{}", o.report.message);
    assert!(
        !o.report.message.contains("iterations")
            && o.report.message.ends_with(&format!("largest at cut joint S23 ({:.3e})", o.report.residual_norm)),
        "{}",
        o.report.message
    );
    assert_eq!(o.design.joints[3].s_parent, nalgebra::Vector3::new(0.0, -10.0, 0.0), "the change is applied");
    let violation = independent_violation(&m, &o.design);
    assert!(
        (o.report.residual_norm - violation).abs() < 1e-12 && violation > 1.0,
        "{} {violation}",
        o.report.residual_norm
    );
    let o = solve(&m, &mut ws, &a.design, &[], &[], &SolveOptions::default());
    assert!(o.report.converged && o.report.iterations == 0, "{}", o.report.message);
}
