//! The paper's worked example: Table 2 values, Table 3 convergence, the impossible design.

use reassembly::kinematics::residual;
use reassembly::paper::{self, TABLE2, TABLE2_CHANGE, TABLE3, TABLE3_EULER, TABLE3_MATRIX};
use reassembly::params::{self as params, Change};
use reassembly::solver::{SolveOptions, newton_step, solve_in_place};
use reassembly::{SolverWorkspace, Workspace};

use super::common::{assembled, fourbar, independent_violation};

/// The paper stops at residuals of 1e-5 to 1e-4 (Table 2, 3): its tolerances.
fn paper_tolerance() -> SolveOptions {
    SolveOptions { tolerance: 1e-4, step_tolerance: 1e-4, ..Default::default() }
}

#[test]
fn initial_assembly_matches_table2_column3() {
    let (m, _, d) = assembled(&SolveOptions::default());
    let (q, _, _) = paper::variables(&m, &d);
    let expected = paper::INITIAL_ASSEMBLY.q_deg;
    for i in [0, 1, 3] {
        assert!((q[i] - expected[i]).abs() < 0.005, "q{}: {} vs paper {}", i + 1, q[i], expected[i]);
    }
    // q3 does not enter the constraint: it stays at its estimate.
    assert!((q[2] - 227.6).abs() < 1e-9);
    assert!(independent_violation(&m, &d) < 1e-9);
}

#[test]
fn table2_column4_q_only() {
    let (m, mut ws, d) = assembled(&SolveOptions::default());
    let o = paper::run(&m, &mut ws, &d, (TABLE2_CHANGE.0, &TABLE2_CHANGE.1), &TABLE2[0], &SolveOptions::default());
    assert!(o.report.converged, "{}", o.report.message);
    assert!(o.report.residual_norm <= 1e-10);
    let (q, s, _) = paper::variables(&m, &o.design);
    for i in [0, 1, 3] {
        assert!((q[i] - TABLE2[0].q_deg[i]).abs() < 0.005, "q{}: {} vs paper {}", i + 1, q[i], TABLE2[0].q_deg[i]);
    }
    assert!((q[2] - 227.6).abs() < 1e-9, "q3 is idle and must not move");
    assert_eq!(s[3], [0.0, -10.0, 0.0]);
    assert!(independent_violation(&m, &o.design) < 1e-9);
}

/// `newton_step` driven by hand: the residual norms it reports fall quadratically (each at most
/// a constant times the square of the last, once small), and the loop ends at the paper's
/// column 4 and closed under the independent 4x4 evaluation.
#[test]
fn newton_steps_by_hand_reach_table2_column4_quadratically() {
    let opts = SolveOptions::default();
    let (m, mut ws, mut d) = assembled(&opts);
    let (change, _) = Change::parse(&m, TABLE2_CHANGE.0, &TABLE2_CHANGE.1).unwrap();
    params::set(&m, &mut d, change.param, &change.value);
    let free = params::group(&m, "q").unwrap();
    let mut norms = Vec::new();
    for _ in 0..8 {
        let (norm, _) = newton_step(&m, &mut ws, &mut d, &free, &opts);
        norms.push(norm);
    }
    assert!(norms[0] > 0.1, "the change opens the loop: {norms:?}");
    // (Below 1e-13 the rounding of the residual itself is reached.)
    let checked: Vec<&[f64]> = norms.windows(2).filter(|w| w[0] < 0.5 && w[1] > 1e-13).collect();
    assert!(checked.len() >= 2, "{norms:?}");
    for w in checked {
        assert!(w[1] <= 10.0 * w[0] * w[0], "not quadratic: {norms:?}");
    }
    assert!(*norms.last().unwrap() < 1e-12, "{norms:?}");
    let (q, _, _) = paper::variables(&m, &d);
    for i in [0, 1, 3] {
        assert!((q[i] - TABLE2[0].q_deg[i]).abs() < 0.005, "q{}: {} vs paper {}", i + 1, q[i], TABLE2[0].q_deg[i]);
    }
    assert!(independent_violation(&m, &d) < 1e-9);
}

/// The solver's last steps reuse the Jacobian (chord steps) once Newton's steps contract by
/// 1 / REUSE_CONTRACTION: the design it reaches is the one Newton's steps reach, to the rounding
/// of the last steps, in as many iterations (a chord step taken back would add one).
#[test]
fn chord_steps_end_where_newton_steps_end() {
    let opts = SolveOptions::default();
    let (m, mut ws, start) = assembled(&opts);
    let (change, _) = Change::parse(&m, TABLE2_CHANGE.0, &TABLE2_CHANGE.1).unwrap();
    for group in ["q", "s", "q,s"] {
        let list: Vec<String> = group.split(',').map(String::from).collect();
        let free = params::free_params(&m, &list, &[]).unwrap();
        let mut newton = start.clone();
        params::set(&m, &mut newton, change.param, &change.value);
        // Newton's steps until the solver's test holds: `||Phi||` within tolerance after a
        // step no larger than the step tolerance.
        let (mut steps, mut last) = (0, f64::INFINITY);
        loop {
            let before = newton.clone();
            let (norm, largest) = newton_step(&m, &mut ws, &mut newton, &free, &opts);
            if norm <= opts.tolerance && last <= opts.step_tolerance {
                newton = before;
                break;
            }
            (steps, last) = (steps + 1, largest);
            assert!(steps < 20, "{group}: Newton does not converge");
        }
        let mut design = start.clone();
        let s = solve_in_place(&m, &mut ws, &mut design, std::slice::from_ref(&change), &free, &opts);
        assert!(s.converged, "{group}: {s:?}");
        assert!(s.chord_steps >= 1 && s.chord_steps < s.iterations, "{group}: {s:?}");
        assert_eq!(s.iterations, steps, "{group}: {s:?}");
        for (a, b) in design.q.iter().zip(&newton.q) {
            assert!((a - b).abs() < 1e-12, "{group}: q {a} vs Newton {b}");
        }
        let (_, sa, _) = paper::variables(&m, &design);
        let (_, sb, _) = paper::variables(&m, &newton);
        for (a, b) in sa.iter().flatten().zip(sb.iter().flatten()) {
            assert!((a - b).abs() < 1e-12, "{group}: s {a} vs Newton {b}");
        }
        assert!(independent_violation(&m, &design) < 1e-9);
    }
}

#[test]
fn table2_column5_s_only_to_four_decimals_in_two_iterations() {
    for opts in [SolveOptions::default(), paper_tolerance()] {
        let (m, mut ws, d) = assembled(&opts);
        let o = paper::run(&m, &mut ws, &d, (TABLE2_CHANGE.0, &TABLE2_CHANGE.1), &TABLE2[1], &opts);
        assert!(o.report.converged, "{}", o.report.message);
        assert_eq!(o.report.iterations, 2);
        let (q, s, _) = paper::variables(&m, &o.design);
        let (q0, _, _) = paper::variables(&m, &d);
        assert_eq!(q, q0, "q is not free");
        for (got, want) in s.iter().zip(TABLE2[1].s.unwrap()) {
            for k in 0..3 {
                assert!((got[k] - want[k]).abs() <= 0.5e-4 + 1e-9, "{got:?} vs paper {want:?}");
            }
        }
        assert!(independent_violation(&m, &o.design) < 1e-9);
    }
}

#[test]
fn table2_iteration_counts_at_the_papers_tolerance() {
    let opts = paper_tolerance();
    let (m, mut ws, d) = assembled(&opts);
    for c in &TABLE2 {
        let o = paper::run(&m, &mut ws, &d, (TABLE2_CHANGE.0, &TABLE2_CHANGE.1), c, &opts);
        assert!(o.report.converged);
        assert!(
            o.report.iterations <= c.iterations,
            "free {}: {} iterations, paper {}",
            c.title,
            o.report.iterations,
            c.iterations
        );
    }
}

#[test]
fn table2_column6_q_and_s_assembles_near_the_papers_values() {
    // The paper's column 6 is itself an assembly (checked below); the minimum-norm path here
    // ends about half a degree from it.
    let (m, mut ws, d) = assembled(&SolveOptions::default());
    let o = paper::run(&m, &mut ws, &d, (TABLE2_CHANGE.0, &TABLE2_CHANGE.1), &TABLE2[2], &SolveOptions::default());
    assert!(o.report.converged);
    assert!(o.report.iterations <= 5);
    let (q, _, _) = paper::variables(&m, &o.design);
    for i in [0, 1, 3] {
        assert!((q[i] - TABLE2[2].q_deg[i]).abs() < 1.0);
    }
    assert!(independent_violation(&m, &o.design) < 1e-9);
}

#[test]
fn table3_converges_within_the_papers_iterations_for_both_readings_of_p3() {
    let opts = SolveOptions::default();
    let (m, mut ws, d) = assembled(&opts);
    // The iterations README gives for each (the continuation's stages included), within the
    // paper's.
    for (values, readme) in [(&TABLE3_MATRIX[..], [24, 6, 6]), (&TABLE3_EULER[..], [11, 7, 6])] {
        for (c, readme) in TABLE3.iter().zip(readme) {
            let o = paper::run(&m, &mut ws, &d, ("R43.frame_parent", values), c, &opts);
            assert!(o.report.converged, "{values:?} free {}: {}", c.title, o.report.message);
            assert!(
                o.report.iterations <= readme && readme <= c.iterations,
                "{values:?} free {}: {} iterations, README {readme}, paper {}",
                c.title,
                o.report.iterations,
                c.iterations
            );
            assert!(independent_violation(&m, &o.design) < 1e-9);
            let (ch, _) = reassembly::Change::parse(&m, "R43.frame_parent", values).unwrap();
            assert_eq!(reassembly::params::get(&m, &o.design, ch.param), ch.value, "the set frame is held");
        }
    }
}

/// The paper's four-bar assembled from estimates far from any assembly: the continuation takes
/// stages of the Newton homotopy `H(x, t) = Phi(x) - (1 - t) Phi(x0)`, whose start closes at
/// t = 0 (stages over the design alone, which does not change here, would be the same problem
/// each time). From all-zero estimates in at most 28 iterations (74 without the offset), from
/// (120, -40, 10, 300) deg in at most 33 and five stages or more.
#[test]
fn assembly_from_far_estimates_goes_by_the_newton_homotopy() {
    let opts = SolveOptions::default();
    for (q_deg, most, stages) in [([0.0, 0.0, 0.0, 0.0], 28, 1), ([120.0, -40.0, 10.0, 300.0], 33, 5)] {
        let m = fourbar();
        let mut start = m.nominal.clone();
        for (q, d) in start.q.iter_mut().zip(q_deg) {
            *q = f64::to_radians(d);
        }
        let mut ws = SolverWorkspace::new(&m);
        let o =
            reassembly::solver::solve(&m, &mut ws, &start, &[], &reassembly::params::group(&m, "q").unwrap(), &opts);
        assert!(o.report.converged, "{q_deg:?}: {}", o.report.message);
        assert!(independent_violation(&m, &o.design) < 1e-9, "{q_deg:?}");
        assert!(
            o.report.iterations <= most && o.report.stages >= stages,
            "{q_deg:?}: {} iterations, {} stages",
            o.report.iterations,
            o.report.stages
        );
    }
}

/// Table 3's q-only case by the plain Newton iteration: it rises before it converges, and is
/// followed through the rise (it beats its smallest residual within 8 steps), reaching an
/// assembly within the paper's 34 iterations.
#[test]
fn table3_plain_newton_reaches_the_q_only_case_through_a_rise() {
    let opts = SolveOptions { continuation: false, ..Default::default() };
    let (m, mut ws, d) = assembled(&opts);
    let o = paper::run(&m, &mut ws, &d, ("R43.frame_parent", &TABLE3_MATRIX), &TABLE3[0], &opts);
    assert!(
        o.report.converged && o.report.iterations <= 19 && 19 <= TABLE3[0].iterations,
        "{} iterations (README 19): {}",
        o.report.iterations,
        o.report.message
    );
    assert!(independent_violation(&m, &o.design) < 1e-9);
}

/// The paper prints the new C43 twice, as a matrix and as Euler parameters, and they differ.
/// Its own solutions satisfy the constraints (to the four printed digits) only with the Euler
/// parameters.
#[test]
fn table3_papers_columns_close_only_with_its_euler_parameters() {
    let (m, mut ws, d) = assembled(&SolveOptions::default());
    for c in &TABLE3 {
        let mut with = |values: &[f64]| {
            let mut pd = paper::design_of(&m, &d, c);
            let (ch, _) = reassembly::Change::parse(&m, "R43.frame_parent", values).unwrap();
            reassembly::params::set(&m, &mut pd, ch.param, &ch.value);
            paper::residual_norm(&m, &mut ws.kinematics, &pd)
        };
        assert!(with(&TABLE3_EULER) < 2e-3, "free {}", c.title);
        assert!(with(&TABLE3_MATRIX) > 1.0, "free {}", c.title);
    }
}

/// Link 2 shortened to 6 with q only: no assembly. The solver says so, with the smallest
/// residual, which must be no larger than what a brute-force search over q finds.
#[test]
fn impossible_design_is_reported_with_the_smallest_residual() {
    let opts = SolveOptions::default();
    let (m, mut ws, d) = assembled(&opts);
    let o = paper::run(&m, &mut ws, &d, ("S23.s_parent", &[0.0, -6.0, 0.0]), &TABLE2[0], &opts);
    assert!(!o.report.converged);
    assert!(o.report.message.contains("S23"), "{}", o.report.message);
    assert!(o.report.iterations <= opts.max_iterations);
    // Brute force over q1, q2, q4 (q3 is idle) on a 5-degree grid.
    let mut best = f64::INFINITY;
    let mut probe = o.design.clone();
    let step = 5f64.to_radians();
    for i in 0..72 {
        for j in 0..72 {
            for k in 0..72 {
                probe.q[0] = i as f64 * step;
                probe.q[1] = j as f64 * step;
                probe.q[3] = k as f64 * step;
                best = best.min(paper::residual_norm(&m, &mut ws.kinematics, &probe));
            }
        }
    }
    assert!(best > 1.0, "the grid finds no assembly either ({best})");
    assert!(o.report.residual_norm <= best + 1e-6, "solver {} vs grid {best}", o.report.residual_norm);
}

#[path = "../benches/handwritten.rs"]
mod handwritten;

/// The benches' hand-written four-bar (tests/benches/handwritten.rs, a yardstick timed beside
/// the solver) solves the same problem: from the assembled start with the Table 2 change, the
/// same number of Newton steps to the same coordinates as the solver, with free q.
#[test]
fn handwritten_fourbar_of_the_benches_reaches_the_solvers_table2_column4() {
    let opts = SolveOptions::default();
    let (m, mut ws, start) = assembled(&opts);
    let (change, _) = Change::parse(&m, TABLE2_CHANGE.0, &TABLE2_CHANGE.1).unwrap();
    let mut moved = start.clone();
    params::set(&m, &mut moved, change.param, &change.value);
    let four = handwritten::FourBar::new(&m, &moved).expect("the paper's layout");
    let mut q = four.q(&start);
    let steps = four.solve(&mut q, opts.tolerance, opts.step_tolerance, 20).expect("converges");
    let mut d = start.clone();
    let free = params::group(&m, "q").unwrap();
    let s = solve_in_place(&m, &mut ws, &mut d, &[change], &free, &opts);
    assert!(s.converged);
    assert_eq!(steps, s.iterations, "Newton steps");
    let solver = four.q(&d);
    assert!((q - solver).amax() < 1e-12, "hand-written {q:?}, solver {solver:?}");
    // And it is not trivially the start: the change moves the coordinates.
    assert!((q - four.q(&start)).amax() > 0.1);
}

/// A solve that holds the joint coordinates takes their sines and cosines once, at its start:
/// on a workspace that has just solved elsewhere (other coordinates, other free list), the Table
/// 2 change with s free gives the bits a new workspace gives, from either start.
#[test]
fn held_angles_are_taken_at_each_solves_start() {
    let opts = SolveOptions::default();
    let (m, mut ws, start) = assembled(&opts);
    let (change, _) = Change::parse(&m, TABLE2_CHANGE.0, &TABLE2_CHANGE.1).unwrap();
    let changes = std::slice::from_ref(&change);
    let free = |g: &str| params::free_params(&m, &[g.to_string()], &[]).unwrap();
    let mut other = start.clone();
    assert!(solve_in_place(&m, &mut ws, &mut other, changes, &free("q"), &opts).converged);
    assert!(other.q != start.q);
    for from in [&start, &other, &start] {
        let mut used = from.clone();
        let a = solve_in_place(&m, &mut ws, &mut used, changes, &free("s"), &opts);
        let mut fresh = from.clone();
        let b = solve_in_place(&m, &mut SolverWorkspace::new(&m), &mut fresh, changes, &free("s"), &opts);
        assert!(a.converged && b.converged, "{a:?} {b:?}");
        assert_eq!(used, fresh);
        assert_eq!(a.residual_norm.to_bits(), b.residual_norm.to_bits());
    }
}

/// The residual a solve leaves (from sines and cosines turned step by step, see
/// `kinematics::turned`) against the residual of the design it returns evaluated anew (every
/// sine and cosine from `sincos`): equal to the rounding of the positions (the four-bar's
/// lengths are about 10, whose unit in the last place is 1.8e-15), for the paper's two changes and
/// each kind of unknown.
#[test]
fn a_solves_residual_is_that_of_its_design() {
    let opts = SolveOptions::default();
    let (m, mut ws, start) = assembled(&opts);
    let table2 = Change::parse(&m, TABLE2_CHANGE.0, &TABLE2_CHANGE.1).unwrap().0;
    let table3 = Change::parse(&m, "R43.frame_parent", &TABLE3_MATRIX).unwrap().0;
    for (change, groups) in [(&table2, &["q", "s", "q,s"][..]), (&table3, &["q", "q,s", "q,s,p"])] {
        for g in groups {
            let names: Vec<String> = g.split(',').map(str::to_string).collect();
            let free = params::free_params(&m, &names, &[]).unwrap();
            let mut design = start.clone();
            let s = solve_in_place(&m, &mut ws, &mut design, std::slice::from_ref(change), &free, &opts);
            assert!(s.converged, "free {g}: {s:?}");
            let mut anew = Workspace::new(&m);
            residual(&m, &design, &mut anew);
            let gap = (&ws.kinematics.residual - &anew.residual).amax();
            assert!(gap <= 1e-14, "free {g}: {gap:e} between {} and {}", ws.kinematics.residual, anew.residual);
        }
    }
}

/// An evaluation after a solve (whose last evaluations turned the sines and cosines step by
/// step) takes every angle's from `sincos` again, even at the very angles the solve ended at:
/// the same bits as in a new workspace.
#[test]
fn an_evaluation_after_a_solve_takes_the_sines_again() {
    let opts = SolveOptions::default();
    let (m, mut ws, start) = assembled(&opts);
    let (change, _) = Change::parse(&m, TABLE2_CHANGE.0, &TABLE2_CHANGE.1).unwrap();
    let free = params::free_params(&m, &["q".to_string()], &[]).unwrap();
    let mut design = start.clone();
    assert!(solve_in_place(&m, &mut ws, &mut design, std::slice::from_ref(&change), &free, &opts).converged);
    residual(&m, &design, &mut ws.kinematics);
    let mut anew = Workspace::new(&m);
    residual(&m, &design, &mut anew);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(ws.kinematics.residual.as_slice()), bits(anew.residual.as_slice()));
    for (a, b) in ws.kinematics.body_rot.iter().zip(&anew.body_rot) {
        assert_eq!(bits(a.as_slice()), bits(b.as_slice()));
    }
}
