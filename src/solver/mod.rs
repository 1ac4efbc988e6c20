//! Re-assembly: Newton's method with the Moore-Penrose minimum-norm step (Eqs. 46-47), with a
//! continuation on the design change for changes too large for the plain iteration.
//!
//! The iteration solves `H(x, t) = Phi(x; d(t)) - (1 - t) Phi_0 = 0` for the free unknowns `x`,
//! where `d(t)` moves the parameters the request sets from their old values (t = 0) to their new
//! ones (t = 1) and `Phi_0` is the residual at the start (zero when the start is assembled; the
//! initial assembly from estimates uses it). Each stage `t` is solved from the solution of the
//! last; a stage whose Newton iteration stops contracting is retried with half the increment.
//! A small change is reached in the first stage, with the plain Newton iteration of the paper.

mod blocks;
mod continuation;
mod linalg;
mod options;
mod workspace;

pub use blocks::Blocks;
pub use continuation::{MAX_ROTATIONS, REUSE_CONTRACTION};
pub use linalg::{min_norm_solve, min_norm_step};
pub use options::{MAX_ITERATIONS, MAX_TIMEOUT, OptionError, SolveOptions};
pub use workspace::SolverWorkspace;

use blocks::Method;
use continuation::Solver;

use crate::kinematics::{Workspace, residual};
use crate::model::{Design, Mechanism};
use crate::params::{self, Change, Param};

/// How a solve ended.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// Whether `||Phi|| <= tolerance` and the last step `<= step_tolerance`.
    pub converged: bool,
    /// Every Newton step taken, continuation stages included.
    pub iterations: usize,
    /// `||Phi||` at the returned design.
    pub residual_norm: f64,
    /// `||Phi||` of each cut joint's equations, in the order of `Mechanism::cuts`.
    pub cut_residuals: Vec<f64>,
    /// Continuation stages accepted (1 when the change was reached directly).
    pub stages: usize,
    /// Whether the time limit ended the solve.
    pub timed_out: bool,
    /// What happened, for people.
    pub message: String,
}

/// A solve's result: the design reached and its report.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The design reached: assembled if `report.converged`, else the closest configuration found.
    pub design: Design,
    /// How it ended.
    pub report: Report,
}

/// Why a solve did not assemble the mechanism.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failure {
    /// The time limit ran out.
    TimedOut,
    /// The iteration limit was reached.
    IterationLimit,
    /// The plain Newton iteration (no continuation) stopped reducing the residual.
    NotContracting,
    /// The continuation found no assembly on its way to the new design.
    NoAssemblyOnPath,
    /// There is no free unknown: the changed design is what it is.
    NothingFree,
}

impl Failure {
    /// The failure for people.
    pub fn describe(self) -> &'static str {
        match self {
            Failure::TimedOut => "timed out",
            Failure::IterationLimit => "iteration limit reached",
            Failure::NotContracting => "the Newton iteration stopped contracting",
            Failure::NoAssemblyOnPath => "the continuation could not reach the new design",
            Failure::NothingFree => "nothing is free to move (the request sets every unknown of the free list)",
        }
    }
}

/// What [`solve_in_place`] found: a [`Report`] without the parts that need memory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Whether it converged.
    pub converged: bool,
    /// Newton iterations made.
    pub iterations: usize,
    /// Of the iterations, the chord steps: those that used the last Jacobian again (see
    /// [`REUSE_CONTRACTION`]).
    pub chord_steps: usize,
    /// `||Phi||` at the end.
    pub residual_norm: f64,
    /// Continuation stages made.
    pub stages: usize,
    /// Why it stopped, if it did not converge.
    pub failure: Option<Failure>,
}

/// Applies `changes` to `start` and re-assembles the mechanism by moving the `free` parameters.
/// Parameters that are both changed and free start at their new value; the others are held at
/// it. Never fails: a design that cannot be assembled comes back with `converged: false`, the
/// smallest residual reached and the design where it was reached.
pub fn solve(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    start: &Design,
    changes: &[Change],
    free: &[Param],
    opts: &SolveOptions,
) -> Outcome {
    let mut design = start.clone();
    let summary = solve_in_place(model, ws, &mut design, changes, free, opts);
    Outcome { design, report: report(model, &ws.kinematics, &summary) }
}

/// ", largest at cut joint NAME (r)" for the cut with the largest residual, if any.
fn worst_cut(model: &Mechanism, cut_residuals: &[f64]) -> String {
    cut_residuals
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(c, r)| format!(", largest at cut joint {} ({r:.3e})", model.joints[model.cuts[c].joint].name))
        .unwrap_or_default()
}

/// The report of a solve, from its summary and the residual it left in the workspace.
fn report(model: &Mechanism, ws: &Workspace, s: &Summary) -> Report {
    let cut_residuals: Vec<f64> =
        model.cuts.iter().map(|c| ws.residual.rows(c.row, c.equations.len()).norm()).collect();
    let (iterations, residual_norm) = (s.iterations, s.residual_norm);
    let message = match s.failure {
        None => format!("assembled in {iterations} iterations (||Phi|| = {residual_norm:.3e})"),
        Some(Failure::NothingFree) => {
            let worst = worst_cut(model, &cut_residuals);
            format!(
                "not assembled: {}; the changed design has ||Phi|| = {residual_norm:.3e}{worst}",
                Failure::NothingFree.describe()
            )
        }
        Some(why) => {
            let worst = worst_cut(model, &cut_residuals);
            format!(
                "not assembled: {} after {iterations} iterations; smallest ||Phi|| reached {residual_norm:.3e}{worst}",
                why.describe()
            )
        }
    };
    Report {
        converged: s.converged,
        iterations,
        residual_norm,
        cut_residuals,
        stages: s.stages,
        timed_out: s.failure == Some(Failure::TimedOut),
        message,
    }
}

/// [`solve`] on `design` itself: it starts there and ends at the design reached. Leaves the
/// residual of that design in `ws.residual`. Once the workspace has solved for the same free
/// parameters (a new workspace has, for the joint coordinates), a solve allocates no memory
/// unless a block of its Jacobian is rank-deficient or ill-conditioned (then the SVD is used) or
/// no assembly is found (the least-squares iteration).
pub fn solve_in_place(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    design: &mut Design,
    changes: &[Change],
    free: &[Param],
    opts: &SolveOptions,
) -> Summary {
    let SolverWorkspace { kinematics: ws, scratch: sc } = ws;
    sc.plan_path(model, design, changes, free);
    if sc.plan.unknowns.is_empty() {
        // Nothing to solve for: the design with the changes applied is the answer.
        for leg in &sc.path {
            params::set(model, design, leg.param, &changes[leg.change].value);
        }
        residual(model, design, ws);
        let residual_norm = ws.residual.norm();
        let converged = residual_norm <= opts.tolerance;
        let failure = (!converged).then_some(Failure::NothingFree);
        return Summary { converged, iterations: 0, chord_steps: 0, residual_norm, stages: 0, failure };
    }
    let mut s = Solver::new(model, ws, sc, changes, opts);
    let (converged, stages, failure) = s.run(design);
    let (iterations, chord_steps, fresh) = (s.iterations, s.chord_steps, s.fresh);
    if !fresh {
        residual(model, design, ws);
    }
    Summary { converged, iterations, chord_steps, residual_norm: ws.residual.norm(), stages, failure }
}

/// One Newton iteration of the `free` parameters at `design`, for a caller that runs its own
/// loop (one step per control cycle, say): the residual there, the minimum-norm step (Eqs. 46-47,
/// block by block, as [`solve`] takes it) and the step applied to `design`. Returns `||Phi||` at
/// `design` before the step and the largest change of an unknown; no continuation, no
/// convergence test. Allocates nothing once the workspace has solved or stepped for `free`
/// (with the exceptions of [`solve_in_place`]).
pub fn newton_step(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    design: &mut Design,
    free: &[Param],
    opts: &SolveOptions,
) -> (f64, f64) {
    let SolverWorkspace { kinematics: ws, scratch: sc } = ws;
    sc.prepare(model, free);
    residual(model, design, ws);
    let norm = ws.residual.norm();
    let largest = sc.step(model, ws, design, Method::MinimumNorm(opts.rank_tolerance));
    (norm, largest)
}

/// The initial assembly: the file's estimates, all joint coordinates free.
pub fn assemble(model: &Mechanism, ws: &mut SolverWorkspace, opts: &SolveOptions) -> Outcome {
    let free = params::group(model, "q").unwrap_or_default();
    solve(model, ws, &model.nominal, &[], &free, opts)
}
