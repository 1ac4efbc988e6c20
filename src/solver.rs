//! Re-assembly: Newton's method with the Moore-Penrose minimum-norm step (Eqs. 46-47), with a
//! continuation on the design change for changes too large for the plain iteration.
//!
//! The iteration solves `H(x, t) = Phi(x; d(t)) - (1 - t) Phi_0 = 0` for the free unknowns `x`,
//! where `d(t)` moves the parameters the request sets from their old values (t = 0) to their new
//! ones (t = 1) and `Phi_0` is the residual at the start (zero when the start is assembled; the
//! initial assembly from estimates uses it). Each stage `t` is solved from the solution of the
//! last; a stage whose Newton iteration stops contracting is retried with half the increment.
//! A small change is reached in the first stage, with the plain Newton iteration of the paper.

use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use crate::kinematics::{forward_with, jacobian_into, residual, stage_skips, Columns, Workspace};
use crate::model::{Design, Mechanism};
use crate::params::{self, Change, Field, Param, Places, Snapshot, Unknown};

/// Solver settings. Lengths in the model's unit.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveOptions {
    /// epsilon_e: the residual norm `||Phi||` at which the mechanism counts as assembled.
    pub tolerance: f64,
    /// epsilon_s: the largest change of an unknown in the last step for convergence.
    pub step_tolerance: f64,
    /// Newton steps allowed in all, continuation stages included.
    pub max_iterations: usize,
    /// Singular values below this fraction of the largest are treated as zero in the
    /// pseudo-inverse (redundant constraints).
    pub rank_tolerance: f64,
    /// Reach large changes by continuation (otherwise: the plain Newton iteration only).
    pub continuation: bool,
    /// Wall-clock limit of one solve.
    pub timeout: Option<Duration>,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            tolerance: 1e-10,
            step_tolerance: 1e-6,
            max_iterations: 100,
            rank_tolerance: 1e-9,
            continuation: true,
            timeout: None,
        }
    }
}

/// Largest iteration cap a caller may ask for.
pub const MAX_ITERATIONS: usize = 100_000;
/// Longest wall-clock limit a caller may ask for.
pub const MAX_TIMEOUT: Duration = Duration::from_secs(3600);

/// A solver option outside the range [`SolveOptions::validated`] accepts.
#[derive(Clone, Debug, PartialEq)]
pub struct OptionError {
    /// The option as [`SolveOptions`] names it (`tolerance`, `step_tolerance`,
    /// `max_iterations`, `rank_tolerance`, `timeout`).
    pub option: &'static str,
    pub value: f64,
    /// The range it must be in, for people: `(0, 1]`.
    pub range: String,
}

impl std::fmt::Display for OptionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.value;
        if v != 0.0 && (v.abs() < 1e-4 || v.abs() >= 1e9) {
            write!(f, "{} must be in {}, not {v:e}", self.option, self.range)
        } else {
            write!(f, "{} must be in {}, not {v}", self.option, self.range)
        }
    }
}

impl std::error::Error for OptionError {}

impl SolveOptions {
    /// The options, if each is in its range: `tolerance` and `step_tolerance` in (0, 1],
    /// `max_iterations` from 1 to [`MAX_ITERATIONS`], `rank_tolerance` in (0, 1), `timeout` (if
    /// any) in (0, [`MAX_TIMEOUT`]] seconds. Every entrance (the command line, a request to the
    /// node, the node's parameters) checks its options here.
    pub fn validated(self) -> Result<SolveOptions, OptionError> {
        let bad = |option, value, range: &str| Err(OptionError { option, value, range: range.into() });
        let unit = |x: f64| x > 0.0 && x <= 1.0;
        if !unit(self.tolerance) {
            return bad("tolerance", self.tolerance, "(0, 1]");
        }
        if !unit(self.step_tolerance) {
            return bad("step_tolerance", self.step_tolerance, "(0, 1]");
        }
        if !(1..=MAX_ITERATIONS).contains(&self.max_iterations) {
            return bad("max_iterations", self.max_iterations as f64, &format!("[1, {MAX_ITERATIONS}]"));
        }
        if !(self.rank_tolerance > 0.0 && self.rank_tolerance < 1.0) {
            return bad("rank_tolerance", self.rank_tolerance, "(0, 1)");
        }
        if let Some(t) = self.timeout {
            if t.is_zero() || t > MAX_TIMEOUT {
                return bad("timeout", t.as_secs_f64(), &format!("(0, {}] seconds", MAX_TIMEOUT.as_secs()));
            }
        }
        Ok(self)
    }
}

/// Newton steps one continuation stage may take before it counts as failed.
const STAGE_ITERATIONS: usize = 8;
/// A Newton step that divides `||H||` by at least 1 / this is deep in the quadratic regime, where
/// the Jacobian hardly changes over the steps left: the next step then uses the last Jacobian
/// and its factor again (a chord step: a residual and two triangular solves instead of a
/// Jacobian and a factorisation), and so on while steps keep contracting that much. A chord step
/// that does not reduce `||H||` is taken back and replaced by a Newton step. The design reached
/// differs from the all-Newton one only by the rounding of the last steps (about 1e-15 of the
/// coordinates on the paper's changes).
pub const REUSE_CONTRACTION: f64 = 1e-3;
/// Evaluations of a solve in a row that may take the sines and cosines of its free angles by
/// turning those of the evaluation before (`kinematics::turned`) instead of `sincos`.
pub const MAX_ROTATIONS: usize = 8;
/// The smallest continuation increment tried before giving up.
const MIN_STAGE: f64 = 1.0 / 1024.0;

#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    pub converged: bool,
    /// Every Newton step taken, continuation stages included.
    pub iterations: usize,
    /// `||Phi||` at the returned design.
    pub residual_norm: f64,
    /// `||Phi||` of each cut joint's equations, in the order of `Mechanism::cuts`.
    pub cut_residuals: Vec<f64>,
    /// Continuation stages accepted (1 when the change was reached directly).
    pub stages: usize,
    pub timed_out: bool,
    /// What happened, for people.
    pub message: String,
}

#[derive(Clone, Debug)]
pub struct Outcome {
    /// The design reached: assembled if `report.converged`, else the closest configuration found.
    pub design: Design,
    pub report: Report,
}

/// Why a solve did not assemble the mechanism.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failure {
    TimedOut,
    IterationLimit,
    /// The plain Newton iteration (no continuation) stopped reducing the residual.
    NotContracting,
    /// The continuation found no assembly on its way to the new design.
    NoAssemblyOnPath,
    /// There is no free unknown: the changed design is what it is.
    NothingFree,
}

impl Failure {
    pub fn describe(self) -> &'static str {
        match self {
            Failure::TimedOut => "timed out",
            Failure::IterationLimit => "iteration limit reached",
            Failure::NotContracting => "the Newton iteration stopped contracting",
            Failure::NoAssemblyOnPath => "the continuation could not reach the new design",
            Failure::NothingFree => "nothing is free to move (the free list has no unknown the request does not set)",
        }
    }
}

/// What [`solve_in_place`] found: a [`Report`] without the parts that need memory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    pub converged: bool,
    pub iterations: usize,
    /// Of the iterations, the chord steps: those that used the last Jacobian again (see
    /// [`REUSE_CONTRACTION`]).
    pub chord_steps: usize,
    pub residual_norm: f64,
    pub stages: usize,
    pub failure: Option<Failure>,
}

/// Applies `changes` to `start` and re-assembles the mechanism by moving the `free` parameters.
/// Parameters that are both changed and free start at their new value; the others are held at
/// it. Never fails: a design that cannot be assembled comes back with `converged: false`, the
/// smallest residual reached and the design where it was reached.
pub fn solve(
    model: &Mechanism,
    ws: &mut Workspace,
    start: &Design,
    changes: &[Change],
    free: &[Param],
    opts: &SolveOptions,
) -> Outcome {
    let mut design = start.clone();
    let summary = solve_in_place(model, ws, &mut design, changes, free, opts);
    Outcome { design, report: report(model, ws, &summary) }
}

/// The report of a solve, from its summary and the residual it left in the workspace.
fn report(model: &Mechanism, ws: &Workspace, s: &Summary) -> Report {
    let cut_residuals: Vec<f64> = model
        .cuts
        .iter()
        .map(|c| ws.residual.rows(c.row, c.equations.len()).norm())
        .collect();
    let (iterations, residual_norm) = (s.iterations, s.residual_norm);
    let message = match s.failure {
        None => format!("assembled in {iterations} iterations (||Phi|| = {residual_norm:.3e})"),
        Some(why) => {
            let worst = cut_residuals
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .map(|(c, r)| format!(", largest at cut joint {} ({r:.3e})", model.joints[model.cuts[c].joint].name))
                .unwrap_or_default();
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
    ws: &mut Workspace,
    design: &mut Design,
    changes: &[Change],
    free: &[Param],
    opts: &SolveOptions,
) -> Summary {
    let mut sc = take_scratch(ws);
    sc.prepare(model, free);
    sc.path.clear();
    for (i, c) in changes.iter().enumerate() {
        if sc.plan.is_free(c.param) {
            params::set(model, design, c.param, &c.value);
        } else {
            sc.path.push(Leg { param: c.param, from: params::snapshot(model, design, c.param), change: i });
        }
    }
    if sc.plan.unknowns.is_empty() {
        // Nothing to solve for: the design with the changes applied is the answer.
        for leg in &sc.path {
            params::set(model, design, leg.param, &changes[leg.change].value);
        }
        ws.solver = Some(sc);
        residual(model, design, ws);
        let residual_norm = ws.residual.norm();
        let converged = residual_norm <= opts.tolerance;
        let failure = (!converged).then_some(Failure::NothingFree);
        return Summary { converged, iterations: 0, chord_steps: 0, residual_norm, stages: 0, failure };
    }
    let mut s = Solver {
        model,
        ws,
        changes,
        opts,
        sc,
        homotopy: None,
        iterations: 0,
        chord_steps: 0,
        started: opts.timeout.map(|_| Instant::now()),
        timed_out: false,
        fresh: false,
        turn_all: true,
        rotations: 0,
    };
    let (converged, stages, failure) = s.run(design);
    let (iterations, chord_steps) = (s.iterations, s.chord_steps);
    let fresh = s.fresh;
    let (ws, sc) = (s.ws, s.sc);
    ws.solver = Some(sc);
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
pub fn newton_step(model: &Mechanism, ws: &mut Workspace, design: &mut Design, free: &[Param], opts: &SolveOptions) -> (f64, f64) {
    let mut sc = take_scratch(ws);
    sc.prepare(model, free);
    residual(model, design, ws);
    let norm = ws.residual.norm();
    let largest = sc.step(model, ws, design, Method::MinimumNorm(opts.rank_tolerance));
    ws.solver = Some(sc);
    (norm, largest)
}

/// The solver's memory, out of the workspace while a solve uses both (a pointer moved, not the
/// memory; a workspace is never without it between solves).
fn take_scratch(ws: &mut Workspace) -> Box<Scratch> {
    ws.solver.take().unwrap_or_default()
}

/// A changed parameter the solve holds: it moves from `from` to the value of `changes[change]`.
#[derive(Clone, Copy, Debug)]
struct Leg {
    param: Param,
    from: Snapshot,
    change: usize,
}

/// The unknowns and blocks of one free list, kept while the free list stays the same.
#[derive(Clone, Debug, Default)]
struct Plan {
    free: Vec<Param>,
    unknowns: Vec<Unknown>,
    /// Where the unknowns are in a design.
    places: Places,
    /// Per joint, a bit per free [`Field`].
    free_fields: Vec<u8>,
    /// Per joint coordinate, whether it is a free angle: the angles whose sines and cosines
    /// change within an iteration.
    turning: Vec<bool>,
    blocks: Blocks,
}

impl Plan {
    fn is_free(&self, p: Param) -> bool {
        self.varies(p.joint, p.field)
    }

    fn varies(&self, joint: usize, field: Field) -> bool {
        self.free_fields[joint] & (1 << field as u8) != 0
    }
}

/// The solver's memory in a [`Workspace`].
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    plan: Plan,
    planned: bool,
    trial: Design,
    base: Design,
    phi0: DVector<f64>,
    path: Vec<Leg>,
    dx: Vec<f64>,
    /// What forward kinematics skips at the design of the iteration under way (see
    /// `kinematics::stage_skips`): the parameters it holds do not change within it.
    skips: Vec<u8>,
}

impl Scratch {
    /// Ready for solves that move the joint coordinates (the default free list).
    pub(crate) fn for_joint_coordinates(model: &Mechanism) -> Scratch {
        let mut s = Scratch::default();
        s.prepare(model, &params::group(model, "q").unwrap_or_default());
        s.trial = model.nominal.clone();
        // A request sets each parameter once at most: five fields a joint.
        s.path.reserve(5 * model.joints.len());
        s
    }

    /// One step of the prepared free list from the residual in `ws`, applied to `x`. Returns
    /// the largest change of an unknown.
    fn step(&mut self, model: &Mechanism, ws: &Workspace, x: &mut Design, method: Method) -> f64 {
        let Scratch { plan, dx, .. } = self;
        if plan.blocks.coordinates {
            return plan.blocks.solve(model, ws, method, Coordinates(&mut x.q));
        }
        plan.blocks.solve(model, ws, method, Step(dx));
        plan.places.apply(x, dx)
    }

    /// A chord step ([`Blocks::chord`]) applied to `x`, or `None` (and `x` as it was) when a
    /// block has no factor. Returns the largest change of an unknown.
    fn chord_step(&mut self, model: &Mechanism, ws: &Workspace, x: &mut Design) -> Option<f64> {
        let Scratch { plan, dx, .. } = self;
        if plan.blocks.coordinates {
            return plan.blocks.chord(model, ws, Coordinates(&mut x.q));
        }
        plan.blocks.chord(model, ws, Step(dx))?;
        Some(plan.places.apply(x, dx))
    }

    fn prepare(&mut self, model: &Mechanism, free: &[Param]) {
        if self.phi0.len() != model.nrows {
            self.phi0 = DVector::zeros(model.nrows);
        }
        self.skips.resize(model.stages.len(), 0);
        for d in [&mut self.base, &mut self.trial] {
            if d.q.len() != model.nq || d.joints.len() != model.joints.len() {
                // `Places::copy` into it needs a design of this mechanism.
                *d = model.nominal.clone();
            }
        }
        if self.planned && self.plan.free == free {
            return;
        }
        let unknowns = params::unknowns(model, free);
        let mut free_fields = vec![0u8; model.joints.len()];
        for p in free {
            free_fields[p.joint] |= 1 << p.field as u8;
        }
        self.dx = vec![0.0; unknowns.len()];
        let mut plan = Plan {
            free: free.to_vec(),
            blocks: Blocks::new(model, &unknowns),
            places: Places::new(model, &unknowns),
            unknowns,
            free_fields,
            turning: vec![false; model.nq],
        };
        // The angles among the coordinates of the tree joints (the stages) that are free.
        for st in &model.stages {
            if plan.varies(st.joint, Field::Q) {
                let at = st.q..st.q + st.kind.nq();
                plan.turning[at.clone()].copy_from_slice(&model.angles[at]);
            }
        }
        self.plan = plan;
        self.planned = true;
    }
}

struct Solver<'a> {
    model: &'a Mechanism,
    ws: &'a mut Workspace,
    changes: &'a [Change],
    opts: &'a SolveOptions,
    sc: Box<Scratch>,
    /// Whether the start's residual is subtracted (`Phi_0` of the homotopy is not zero); `None`
    /// until a stage short of the new design needs it (the first stage goes all the way, where
    /// `Phi_0` drops out, so a change reached at once never evaluates the start).
    homotopy: Option<bool>,
    iterations: usize,
    chord_steps: usize,
    started: Option<Instant>,
    timed_out: bool,
    /// Whether `ws.residual` is the residual of the design returned, at the new design.
    fresh: bool,
    /// Whether the next evaluation is the first since [`Solver::find_skips`] (see
    /// [`Solver::homotopy_residual`]).
    turn_all: bool,
    /// Evaluations in a row that turned the sines and cosines of the last.
    rotations: usize,
}

enum Stage {
    Converged,
    Failed,
    /// Out of iterations or time: stop everything.
    Exhausted,
}

impl Solver<'_> {
    /// The continuation loop; it may use three fifths of the iterations, the rest are kept for
    /// the least-squares iteration when no assembly is found. Returns (converged, stages
    /// accepted, reason of a failure).
    fn run(&mut self, x: &mut Design) -> (bool, usize, Option<Failure>) {
        if self.model.nrows == 0 {
            // No loop: nothing to close, the changes are the design.
            self.move_design(x, 1.0);
            return (true, 0, None);
        }
        let (mut t, mut dt, mut stages) = (0.0_f64, 1.0_f64, 0);
        // A stage runs on `x` itself; where it started is kept in `start`: the unknowns alone
        // (`Places::copy`), as the changed parameters it holds are put back by `move_design`.
        let mut start = std::mem::take(&mut self.sc.trial);
        let mut result = None;
        while t < 1.0 {
            let target = if self.opts.continuation { (t + dt).min(1.0) } else { 1.0 };
            if target < 1.0 && self.homotopy.is_none() {
                // Only failed stages came before (they all aim at t = 1), so `x` is the start.
                residual(self.model, x, self.ws);
                self.sc.phi0.copy_from(&self.ws.residual);
                self.homotopy = Some(self.sc.phi0.norm() > self.opts.tolerance);
            }
            self.sc.plan.places.copy(x, &mut start);
            self.move_design(x, target);
            match self.corrector(x, target) {
                Stage::Converged => {
                    t = target;
                    stages += 1;
                    dt = (dt * 2.0).min(1.0);
                    self.fresh = t >= 1.0;
                }
                Stage::Exhausted => {
                    let why = if self.timed_out { Failure::TimedOut } else { Failure::IterationLimit };
                    result = Some(why);
                    break;
                }
                Stage::Failed if !self.opts.continuation => {
                    result = Some(Failure::NotContracting);
                    break;
                }
                Stage::Failed => {
                    // Back to the stage's start.
                    self.sc.plan.places.copy(&start, x);
                    self.move_design(x, t);
                    dt /= 2.0;
                    if dt < MIN_STAGE || self.iterations * 5 >= self.opts.max_iterations * 3 {
                        break;
                    }
                }
            }
        }
        self.sc.trial = start;
        if let Some(why) = result {
            // Where the failed stage got to, with the changed parameters at their new values
            // (what the caller asked for), as the closest configuration.
            self.move_design(x, 1.0);
            return (false, stages, Some(why));
        }
        if t >= 1.0 {
            return (true, stages, None);
        }
        // No assembly on the way: finish at the new design with the least-squares iteration
        // and return the closest configuration it finds.
        self.move_design(x, 1.0);
        self.least_squares(x);
        // The path had no assembly but the new design may have one, and the least-squares
        // iteration may have found it: finish with Newton there (to the step tolerance too).
        if !self.timed_out && self.ws.residual.norm() <= self.opts.tolerance.max(1e-6) {
            let mut trial = std::mem::take(&mut self.sc.trial);
            trial.clone_from(x);
            let stage = self.corrector(&mut trial, 1.0);
            if matches!(stage, Stage::Converged) {
                std::mem::swap(x, &mut trial);
                self.sc.trial = trial;
                self.fresh = true;
                return (true, stages + 1, None);
            }
            self.sc.trial = trial;
            self.homotopy_residual(x, 1.0);
        }
        let why = if self.timed_out {
            Failure::TimedOut
        } else if self.iterations >= self.opts.max_iterations {
            Failure::IterationLimit
        } else {
            Failure::NoAssemblyOnPath
        };
        (false, stages, Some(why))
    }

    /// Puts the changed (held) parameters at fraction `t` of their way (at `t = 0`: where they
    /// were).
    fn move_design(&self, x: &mut Design, t: f64) {
        for leg in &self.sc.path {
            let to = &self.changes[leg.change].value;
            if t >= 1.0 {
                params::set(self.model, x, leg.param, to);
            } else if t <= 0.0 {
                params::restore(self.model, x, leg.param, &leg.from);
            } else {
                params::set_between(self.model, x, leg.param, &leg.from, to, t);
            }
        }
    }

    /// `H(x, t)` into `ws.residual`; returns its norm.
    fn homotopy_residual(&mut self, x: &Design, t: f64) -> f64 {
        // The first evaluation since `find_skips` takes every angle's sine and cosine, the later
        // ones those of the free angles only.
        let all = std::mem::take(&mut self.turn_all);
        let turning = if all { &self.model.angles } else { &self.sc.plan.turning };
        // The later ones turn the sines and cosines they had (see `kinematics::turned`), up to
        // `MAX_ROTATIONS` in a row, so that the rounding added stays a few units of 1e-16.
        let rotate = !all && self.rotations < MAX_ROTATIONS;
        self.rotations = if rotate { self.rotations + 1 } else { 0 };
        forward_with(self.model, x, self.ws, &self.sc.skips, turning, rotate);
        if self.homotopy == Some(true) && t < 1.0 {
            self.ws.residual.axpy(-(1.0 - t), &self.sc.phi0, 1.0);
        }
        self.ws.residual.norm()
    }

    /// The skips of forward kinematics for an iteration from `x` (which moves only the free
    /// parameters), for [`Solver::homotopy_residual`].
    fn find_skips(&mut self, x: &Design) {
        let Scratch { plan, skips, .. } = &mut *self.sc;
        stage_skips(self.model, x, |joint, field| plan.varies(joint, field), skips);
        self.turn_all = true;
    }

    fn out_of_budget(&mut self) -> bool {
        if let (Some(limit), Some(started)) = (self.opts.timeout, self.started) {
            if started.elapsed() > limit {
                self.timed_out = true;
            }
        }
        self.timed_out || self.iterations >= self.opts.max_iterations
    }

    /// One step from the residual in the workspace, applied to `x`: `dx = -J+ H` (or the damped
    /// step). Returns the largest change of an unknown.
    fn step(&mut self, x: &mut Design, method: Method) -> f64 {
        self.sc.step(self.model, self.ws, x, method)
    }

    /// Newton's iteration at stage `t`. Intermediate stages stop at a looser tolerance; the
    /// last needs `||Phi|| <= epsilon_e` and a last step `<= epsilon_s`.
    fn corrector(&mut self, x: &mut Design, t: f64) -> Stage {
        self.find_skips(x);
        let last = t >= 1.0;
        let tol = if last { self.opts.tolerance } else { self.opts.tolerance.max(1e-6) };
        let mut norm = self.homotopy_residual(x, t);
        // No step taken yet: a start that already satisfies the tolerance is converged.
        let mut last_step = 0.0;
        let mut taken = 0;
        // Whether the next step may use the last Jacobian again (see [`REUSE_CONTRACTION`]).
        let mut reuse = false;
        loop {
            if !norm.is_finite() {
                return Stage::Failed;
            }
            if norm <= tol && (!last || last_step <= self.opts.step_tolerance) {
                return Stage::Converged;
            }
            if self.sc.plan.unknowns.is_empty() {
                return Stage::Failed;
            }
            if self.out_of_budget() {
                return Stage::Exhausted;
            }
            if taken >= STAGE_ITERATIONS && self.opts.continuation {
                return Stage::Failed;
            }
            let chord = if reuse {
                self.sc.plan.places.copy(x, &mut self.sc.base);
                self.sc.chord_step(self.model, self.ws, x)
            } else {
                None
            };
            last_step = match chord {
                Some(step) => {
                    self.chord_steps += 1;
                    step
                }
                None => self.step(x, Method::MinimumNorm(self.opts.rank_tolerance)),
            };
            self.iterations += 1;
            taken += 1;
            let new = self.homotopy_residual(x, t);
            if !(new < norm || new <= tol) {
                if chord.is_some() {
                    // The kept Jacobian no longer carries the iteration: back to where this step
                    // started (its residual into the workspace again), for a Newton step.
                    self.sc.plan.places.copy(&self.sc.base, x);
                    self.homotopy_residual(x, t);
                    reuse = false;
                    continue;
                }
                return Stage::Failed;
            }
            reuse = new <= REUSE_CONTRACTION * norm;
            norm = new;
        }
    }

    /// Levenberg-Marquardt at the new design towards the least-squares residual: the closest
    /// configuration is usually a singular one (a stretched chain), where the undamped
    /// pseudo-inverse step blows up. One Jacobian (with its retries of the damping) counts as
    /// one iteration.
    fn least_squares(&mut self, x: &mut Design) {
        self.find_skips(x);
        let mut norm = self.homotopy_residual(x, 1.0);
        let mut mu = 1e-3;
        let mut trial = std::mem::take(&mut self.sc.trial);
        let mut base = std::mem::take(&mut self.sc.base);
        while !self.sc.plan.unknowns.is_empty() && !self.out_of_budget() && norm.is_finite() {
            self.iterations += 1;
            base.clone_from(x);
            let mut accepted = None;
            for _ in 0..30 {
                self.homotopy_residual(&base, 1.0);
                trial.clone_from(&base);
                let step = self.step(&mut trial, Method::Damped(mu));
                let n = self.homotopy_residual(&trial, 1.0);
                if n < norm {
                    accepted = Some((n, step));
                    mu /= 3.0;
                    break;
                }
                mu *= 4.0;
            }
            let Some((n, step)) = accepted else { break };
            std::mem::swap(x, &mut trial);
            let gain = norm - n;
            norm = n;
            if step <= self.opts.step_tolerance || gain <= 1e-14 * norm {
                break;
            }
        }
        self.sc.trial = trial;
        self.sc.base = base;
        self.homotopy_residual(x, 1.0);
        self.fresh = true;
    }
}

/// How a block's step is computed from its Jacobian and residual.
#[derive(Clone, Copy, Debug)]
enum Method {
    /// Newton: the Moore-Penrose minimum-norm step, singular values below this fraction of the
    /// largest treated as zero.
    MinimumNorm(f64),
    /// Levenberg-Marquardt with this damping.
    Damped(f64),
}

/// The Levenberg-Marquardt step `dx = -(J^T J + mu s^2 I)^-1 J^T r`, `s` the largest singular
/// value, through the SVD.
fn damped_step(j: &DMatrix<f64>, r: &DVector<f64>, mu: f64) -> DVector<f64> {
    let n = j.ncols();
    if n == 0 || j.nrows() == 0 {
        return DVector::zeros(n);
    }
    let svd = j.clone().svd(true, true);
    let (Some(u), Some(vt)) = (&svd.u, &svd.v_t) else { return DVector::zeros(n) };
    let smax = svd.singular_values.max();
    if !(smax > 0.0) || !smax.is_finite() {
        return DVector::zeros(n);
    }
    let damping = mu * smax * smax;
    let utr = u.transpose() * r;
    let scaled = DVector::from_iterator(utr.len(), utr.iter().zip(svd.singular_values.iter()).map(|(c, s)| -c * s / (s * s + damping)));
    vt.transpose() * scaled
}

/// The factored path of the minimum-norm step is taken when `trace(J J^T) trace((J J^T)^-1)`,
/// which bounds the condition number of `J J^T` from above (and exceeds it at most by the
/// square of the block's rows), is below this: `J` is then conditioned better than about 1e5,
/// and the step through the normal equations is accurate to about 1e-6 of itself, which keeps
/// Newton's convergence. Worse-conditioned or rank-deficient blocks take the SVD.
const FACTOR_CONDITION: f64 = 1e10;

/// One independent block of the Jacobian and the memory its step is computed in.
#[derive(Clone, Debug)]
struct Block {
    /// Its cuts, each with its first row in the block.
    cuts: Vec<(usize, usize)>,
    rows: usize,
    /// Its unknowns: indices into the solve's unknowns, and the block's Jacobian columns.
    cols: Vec<usize>,
    /// When the unknowns are all joint coordinates ([`Blocks::coordinates`]): where each
    /// column's is in `Design::q`.
    q_at: Vec<usize>,
    columns: Columns,
    /// `J` of the block (equations x unknowns, column-major: a column's rows are contiguous, as
    /// the Jacobian writes them and the factorisation and `J^T y` read them), `J J^T` (or its
    /// factor `L D L^T`, `L` below the diagonal and `D^-1` on it: [`ldl`]), the residual, two
    /// row vectors and the step.
    j: DMatrix<f64>,
    jjt: DMatrix<f64>,
    /// Whether every column moves every cut of the block, so that the Jacobian writes every
    /// entry of `j` (no zeroing before it).
    dense: bool,
    /// Whether `jjt` holds the factor of the `J J^T` of `j` (the last step of this block went
    /// through the normal equations), which a chord step can use again.
    factored: bool,
    r: DVector<f64>,
    y: DVector<f64>,
    z: DVector<f64>,
    step: DVector<f64>,
}

impl Block {
    /// The step of this block's unknowns into `self.step`, from `j` and `r`. Inlined in both
    /// of [`Blocks::solve`]'s versions (a call per block and solve costs more than the code it
    /// saves).
    #[inline(always)]
    fn step(&mut self, method: Method) {
        self.factored = false;
        if self.rows == 0 || self.cols.is_empty() {
            self.step.fill(0.0);
            return;
        }
        let step = match method {
            Method::MinimumNorm(tol) => {
                let (j, l) = (self.j.as_slice(), self.jjt.as_mut_slice());
                let done = match self.rows {
                    1 => small_factor::<1>(j, l),
                    2 => small_factor::<2>(j, l),
                    3 => small_factor::<3>(j, l),
                    4 => small_factor::<4>(j, l),
                    5 => small_factor::<5>(j, l),
                    6 => small_factor::<6>(j, l),
                    _ => self.factor(),
                };
                if done {
                    self.factored = true;
                    self.factored_step();
                    return;
                }
                min_norm_step(&self.j, &self.r, tol)
            }
            Method::Damped(mu) => damped_step(&self.j, &self.r, mu),
        };
        self.step.copy_from(&step);
    }

    /// Whether the block has a chord step: its last step was factored (or it has no rows or
    /// no unknowns, and its step is zero).
    fn has_chord(&self) -> bool {
        self.rows == 0 || self.cols.is_empty() || self.factored
    }

    /// The chord step, for a block that [`Block::has_chord`]: the minimum-norm step of the last
    /// factored `J` for the residual now in `r`.
    fn chord_step(&mut self) {
        debug_assert!(self.has_chord(), "a chord step needs the last factor");
        if self.rows == 0 || self.cols.is_empty() {
            self.step.fill(0.0);
            return;
        }
        self.factored_step();
    }

    /// `step = -J^T (L D L^T)^-1 r` with the factor in `jjt`.
    fn factored_step(&mut self) {
        let (l, j, r, step) = (self.jjt.as_slice(), self.j.as_slice(), self.r.as_slice(), self.step.as_mut_slice());
        match self.rows {
            1 => small_factored_step::<1>(l, j, r, step),
            2 => small_factored_step::<2>(l, j, r, step),
            3 => small_factored_step::<3>(l, j, r, step),
            4 => small_factored_step::<4>(l, j, r, step),
            5 => small_factored_step::<5>(l, j, r, step),
            6 => small_factored_step::<6>(l, j, r, step),
            m => {
                let y = self.y.as_mut_slice();
                normal_solve(l, m, r, y);
                transpose_times(j, y, step);
            }
        }
    }

    /// The factor `L D L^T = J J^T` into `jjt` ([`ldl`]), when the block is well enough
    /// conditioned for the minimum-norm step through it (see [`FACTOR_CONDITION`]); allocates
    /// nothing, not even when it fails. Written out on the block's own column-major memory
    /// (nalgebra's dynamic `Cholesky` takes the matrix by value and keeps it on failure). Blocks
    /// of up to six rows take [`small_factor`] instead.
    fn factor(&mut self) -> bool {
        let m = self.rows;
        let j = self.j.as_slice();
        let l = self.jjt.as_mut_slice();
        let z = self.z.as_mut_slice();
        // A = sum over the unknowns of J[:, c] J[:, c]^T, lower triangle.
        l.fill(0.0);
        for col in j.chunks_exact(m) {
            for b in 0..m {
                for a in b..m {
                    l[a + b * m] += col[a] * col[b];
                }
            }
        }
        let trace = (0..m).map(|b| l[b + b * m]).sum::<f64>();
        ldl(l, m, z) && trace * inverse_trace(l, m, z) < FACTOR_CONDITION
    }
}

/// [`Block::factor`] for a block of `M` equations (one cut joint has at most six), on the
/// stack with nalgebra's fixed-size types, whose loops the compiler unrolls: `j` is `J`
/// (column-major, `M` rows); `l` (column-major, `M` x `M`) gets the factor.
fn small_factor<const M: usize>(j: &[f64], l: &mut [f64]) -> bool {
    let mut a = SMatrix::<f64, M, M>::zeros();
    // A = sum over the unknowns c of J[:, c] J[:, c]^T (`syger` writes the lower triangle).
    for col in j.chunks_exact(M) {
        let v = SVector::<f64, M>::from_column_slice(col);
        a.syger(1.0, &v, &v, 1.0);
    }
    let trace = a.trace();
    if !ldl(a.as_mut_slice(), M, &mut [0.0; M]) {
        return false;
    }
    l.copy_from_slice(a.as_slice());
    trace * inverse_trace(l, M, &mut [0.0; M]) < FACTOR_CONDITION
}

/// `A = L D L^T` in place, the square-root-free Cholesky factorisation: `l`'s first `m` x `m`
/// (column-major) holds `A`'s lower triangle and gets the unit lower-triangular `L` below the
/// diagonal and `D^-1` on it, the form in which a block keeps its factor. Row by row: row `b`'s
/// `v_k = L[b, k] D[k]` by a forward substitution through the rows above, then `L[b, k] = v_k
/// D[k]^-1` and `D[b] = A[b, b] - sum v_k L[b, k]`. The factorisation's chain of dependent
/// operations is then one division a row, where the factor `L L^T` has a square root and a
/// division, and the triangular solves multiply where they would divide. `v` is scratch (`m`
/// long); false, with `l` part written, when a pivot `D[b]` is not positive (`A` is not
/// positive definite to rounding). Inlined, so that a constant `m` unrolls its loops.
#[inline(always)]
fn ldl(l: &mut [f64], m: usize, v: &mut [f64]) -> bool {
    for b in 0..m {
        for k in 0..b {
            let mut c = l[b + k * m];
            for i in 0..k {
                c -= v[i] * l[k + i * m];
            }
            v[k] = c;
        }
        let mut d = l[b + b * m];
        for k in 0..b {
            let lbk = v[k] * l[k + k * m];
            l[b + k * m] = lbk;
            d -= v[k] * lbk;
        }
        if !(d > 0.0) {
            return false;
        }
        l[b + b * m] = 1.0 / d;
    }
    true
}

/// [`Block::factored_step`] for a block of `M` equations, on arrays whose loops the compiler
/// unrolls (nalgebra's fixed-size triangular solves go through views of run-time size, about
/// twice the instructions): `l` the factor (column-major), `j` `J`
/// (column-major, `M` rows), `r` the residual.
fn small_factored_step<const M: usize>(l: &[f64], j: &[f64], r: &[f64], step: &mut [f64]) {
    let mut y = [0.0; M];
    normal_solve(&l[..M * M], M, &r[..M], &mut y);
    transpose_times(j, &y, step);
}

/// `y = -(L D L^T)^-1 r` for the factor in the first `m` x `m` of column-major `l` ([`ldl`]:
/// `L` unit lower-triangular below the diagonal, `D^-1` on it; inlined, so that a constant `m`
/// unrolls its loops).
#[inline(always)]
fn normal_solve(l: &[f64], m: usize, r: &[f64], y: &mut [f64]) {
    for a in 0..m {
        let mut v = -r[a];
        for k in 0..a {
            v -= l[a + k * m] * y[k];
        }
        y[a] = v;
    }
    for a in (0..m).rev() {
        let mut v = y[a] * l[a + a * m];
        for k in a + 1..m {
            v -= l[k + a * m] * y[k];
        }
        y[a] = v;
    }
}

/// `step = J^T y` from `j` (`J`, column-major, `y.len()` rows): a dot product a column.
#[inline]
fn transpose_times(j: &[f64], y: &[f64], step: &mut [f64]) {
    for (s, col) in step.iter_mut().zip(j.chunks_exact(y.len())) {
        *s = dot(col, y);
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `trace((L D L^T)^-1) = sum_i (L^-1 e_i)^T D^-1 (L^-1 e_i)` for the factor in the first
/// `m` x `m` of column-major `l` ([`ldl`]), a column of `L^-1` at a time in `z` (`m` long;
/// inlined, so that a constant `m` unrolls its loops).
#[inline(always)]
fn inverse_trace(l: &[f64], m: usize, z: &mut [f64]) -> f64 {
    let mut sum = 0.0;
    for i in 0..m {
        z.fill(0.0);
        z[i] = 1.0;
        unit_forward_substitute(l, m, z, i);
        sum += (i..m).map(|k| z[k] * z[k] * l[k + k * m]).sum::<f64>();
    }
    sum
}

/// Solves `L x = b` in place (`b` into `x`) for the unit lower-triangular `L` below the diagonal
/// of the first `m` x `m` of column-major `l` (its diagonal is not read), given that `b` is zero
/// above row `from` (inlined, so that a constant `m` unrolls its loops).
#[inline(always)]
fn unit_forward_substitute(l: &[f64], m: usize, x: &mut [f64], from: usize) {
    for b in from..m {
        let v = x[b];
        for a in b + 1..m {
            x[a] -= l[a + b * m] * v;
        }
    }
}

/// The independent blocks of the Jacobian: groups of cut joints that share no unknown, with the
/// unknowns that move them. The pseudo-inverse of a block-diagonal matrix is block-diagonal, so
/// each block is solved alone: a mechanism of many loops costs in proportion to its loops.
#[derive(Clone, Debug, Default)]
pub struct Blocks {
    blocks: Vec<Block>,
    /// Whether every unknown belongs to a block (moves a cut), so that the blocks' steps write
    /// every entry of the step (no zeroing before them).
    complete: bool,
    /// Whether the unknowns are all joint coordinates (the common free list), whose steps the
    /// blocks add to the design themselves ([`Coordinates`]).
    coordinates: bool,
}

/// Where [`Blocks::solve`] puts the blocks' steps (each a type of its own, so that the solve
/// is compiled for each: the common one, [`Coordinates`], without a test per block).
trait StepInto {
    /// Before the blocks put theirs.
    fn start(&mut self, complete: bool);
    /// The step of `blk`; returns the largest change it makes (0 when [`Places::apply`] finds
    /// it).
    fn put(&mut self, blk: &Block) -> f64;
}

/// Into the solve's step, an entry per unknown, for [`Places::apply`].
struct Step<'a>(&'a mut [f64]);

/// Added to these joint coordinates (`Design::q`) at once, when they are all the unknowns
/// ([`Blocks::coordinates`]): no step vector written and read again.
struct Coordinates<'a>(&'a mut [f64]);

impl StepInto for Step<'_> {
    fn start(&mut self, complete: bool) {
        // Not every unknown's block writes its entry.
        if !complete {
            self.0.fill(0.0);
        }
    }

    fn put(&mut self, blk: &Block) -> f64 {
        for (k, &i) in blk.cols.iter().enumerate() {
            self.0[i] = blk.step[k];
        }
        0.0
    }
}

impl StepInto for Coordinates<'_> {
    fn start(&mut self, _complete: bool) {}

    fn put(&mut self, blk: &Block) -> f64 {
        let mut largest = 0.0;
        for (&at, &v) in blk.q_at.iter().zip(blk.step.as_slice()) {
            self.0[at] += v;
            largest = params::larger(largest, v);
        }
        largest
    }
}

impl Blocks {
    pub fn new(model: &Mechanism, unknowns: &[Unknown]) -> Blocks {
        let nc = model.cuts.len();
        let mut root: Vec<usize> = (0..nc).collect();
        fn find(root: &mut [usize], mut c: usize) -> usize {
            while root[c] != c {
                root[c] = root[root[c]];
                c = root[c];
            }
            c
        }
        let cuts_of = |u: &Unknown| -> Vec<usize> {
            if model.joints[u.joint].cut {
                vec![model.cut_index(u.joint)]
            } else {
                model.effects[u.joint].iter().map(|(c, _)| *c).collect()
            }
        };
        for u in unknowns {
            let cs = cuts_of(u);
            for w in cs.windows(2) {
                let (a, b) = (find(&mut root, w[0]), find(&mut root, w[1]));
                root[a.max(b)] = a.min(b);
            }
        }
        let mut block_of_root = vec![usize::MAX; nc];
        let mut groups: Vec<(Vec<(usize, usize)>, usize, Vec<usize>)> = Vec::new();
        // For each cut: its block and its first row there.
        let mut place = vec![(0, 0); nc];
        for c in 0..nc {
            let r = find(&mut root, c);
            if block_of_root[r] == usize::MAX {
                block_of_root[r] = groups.len();
                groups.push((Vec::new(), 0, Vec::new()));
            }
            let b = block_of_root[r];
            let rows = groups[b].1;
            groups[b].0.push((c, rows));
            groups[b].1 += model.cuts[c].equations.len();
            place[c] = (b, rows);
        }
        let mut complete = true;
        for (i, u) in unknowns.iter().enumerate() {
            match cuts_of(u).first() {
                Some(&c) => groups[place[c].0].2.push(i),
                None => complete = false,
            }
        }
        let coordinates = unknowns.iter().all(|u| u.field == Field::Q);
        let blocks = groups
            .into_iter()
            .enumerate()
            .map(|(b, (cuts, rows, cols))| {
                let n = cols.len();
                let own: Vec<Unknown> = cols.iter().map(|&i| unknowns[i]).collect();
                let first_row = |c: usize| (place[c].0 == b).then_some(place[c].1);
                let columns = Columns::new(model, &own, first_row);
                let dense = columns.cuts_per_column().all(|n| n == cuts.len());
                let q_at = if coordinates { own.iter().map(|u| params::coordinate_index(model, u)).collect() } else { Vec::new() };
                Block {
                    dense,
                    cuts,
                    rows,
                    columns,
                    cols,
                    q_at,
                    j: DMatrix::zeros(rows, n),
                    jjt: DMatrix::zeros(rows, rows),
                    factored: false,
                    r: DVector::zeros(rows),
                    y: DVector::zeros(rows),
                    z: DVector::zeros(rows),
                    step: DVector::zeros(n),
                }
            })
            .collect();
        Blocks { blocks, complete, coordinates }
    }

    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// Each block's cuts and unknowns (indices into the unknowns it was built from).
    pub fn iter(&self) -> impl Iterator<Item = (Vec<usize>, &[usize])> + '_ {
        self.blocks.iter().map(|b| (b.cuts.iter().map(|(c, _)| *c).collect(), b.cols.as_slice()))
    }

    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// The step of every block into `into`, at the design whose residual is in the workspace.
    /// Returns the largest change of a coordinate for [`Coordinates`] (0 otherwise:
    /// [`Places::apply`] finds it).
    fn solve(&mut self, model: &Mechanism, ws: &Workspace, method: Method, mut into: impl StepInto) -> f64 {
        into.start(self.complete);
        let mut largest = 0.0;
        for blk in self.blocks.iter_mut() {
            if blk.cols.is_empty() {
                continue;
            }
            if !blk.dense {
                blk.j.as_mut_slice().fill(0.0);
            }
            let m = blk.rows;
            let j = blk.j.as_mut_slice();
            jacobian_into(model, ws, &blk.columns, |r, c, v| j[r + c * m..r + c * m + v.len()].copy_from_slice(v));
            blk.load_residual(model, ws);
            blk.step(method);
            largest = params::larger(largest, into.put(blk));
        }
        largest
    }

    /// The chord step of every block into `into`: each block's last factored Jacobian with the
    /// residual in the workspace. Returns what [`Blocks::solve`] does, or `None` (and nothing
    /// put) when a block has no factor (its last step took the SVD).
    fn chord(&mut self, model: &Mechanism, ws: &Workspace, mut into: impl StepInto) -> Option<f64> {
        if !self.blocks.iter().all(Block::has_chord) {
            return None;
        }
        into.start(self.complete);
        let mut largest = 0.0;
        for blk in self.blocks.iter_mut() {
            if blk.cols.is_empty() {
                continue;
            }
            blk.load_residual(model, ws);
            blk.chord_step();
            largest = params::larger(largest, into.put(blk));
        }
        Some(largest)
    }
}

impl Block {
    /// The block's rows of the residual in the workspace into `r`.
    fn load_residual(&mut self, model: &Mechanism, ws: &Workspace) {
        for &(c, row) in &self.cuts {
            let (from, n) = (model.cuts[c].row, model.cuts[c].equations.len());
            let (to, from) = (&mut self.r.as_mut_slice()[row..row + n], &ws.residual.as_slice()[from..from + n]);
            // A spherical cut's three rows (the common cut) copied in place, not by a call of
            // `memcpy`.
            match (<&mut [f64; 3]>::try_from(&mut *to), <&[f64; 3]>::try_from(from)) {
                (Ok(to), Ok(from)) => *to = *from,
                _ => to.copy_from_slice(from),
            }
        }
    }
}

/// The Moore-Penrose minimum-norm step `dx = -J+ r`, through the SVD so that redundant
/// constraints (a rank-deficient J) are handled: singular values below
/// `rank_tolerance * sigma_max` are treated as zero.
pub fn min_norm_step(j: &DMatrix<f64>, r: &DVector<f64>, rank_tolerance: f64) -> DVector<f64> {
    let n = j.ncols();
    if n == 0 || j.nrows() == 0 {
        return DVector::zeros(n);
    }
    let svd = j.clone().svd(true, true);
    let smax = svd.singular_values.max();
    if !(smax > 0.0) || !smax.is_finite() {
        return DVector::zeros(n);
    }
    match svd.solve(r, rank_tolerance * smax) {
        Ok(x) => -x,
        Err(_) => DVector::zeros(n),
    }
}

/// [`min_norm_step`] for a one-off right-hand side: where `J J^T` is well conditioned
/// (`trace(A) trace(A^-1)` below 1e10, the bound the solver's blocks use), the
/// same step as `-J^T (J J^T)^-1 r` by a Cholesky factor, which costs a fraction of the SVD;
/// otherwise (redundant equations, a singular configuration) the SVD's.
pub fn min_norm_solve(j: &DMatrix<f64>, r: &DVector<f64>, rank_tolerance: f64) -> DVector<f64> {
    let a = j * j.transpose();
    if let Some(c) = a.clone().cholesky() {
        let inverse = c.inverse();
        if a.trace() * inverse.trace() < FACTOR_CONDITION {
            return -(j.transpose() * (inverse * r));
        }
    }
    min_norm_step(j, r, rank_tolerance)
}

/// The initial assembly: the file's estimates, all joint coordinates free.
pub fn assemble(model: &Mechanism, ws: &mut Workspace, opts: &SolveOptions) -> Outcome {
    let free = params::group(model, "q").unwrap_or_default();
    solve(model, ws, &model.nominal, &[], &free, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block with a given `J` (m x n) and residual, as `Blocks::new` would lay it out.
    fn block(j: &DMatrix<f64>, r: &DVector<f64>) -> Block {
        let (m, n) = j.shape();
        Block {
            cuts: Vec::new(),
            rows: m,
            cols: (0..n).collect(),
            q_at: Vec::new(),
            columns: Columns::default(),
            j: j.clone(),
            jjt: DMatrix::zeros(m, m),
            dense: false,
            factored: false,
            r: r.clone(),
            y: DVector::zeros(m),
            z: DVector::zeros(m),
            step: DVector::zeros(n),
        }
    }

    /// Pseudo-random numbers uniform in [-1, 1) (xorshift64), the same on every run.
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    /// The factor `L D L^T` that a block keeps, against `A` itself, and the condition bound's
    /// `trace(A^-1)` against nalgebra's inverse, on pseudo-random positive definite `A = J J^T`
    /// of every size the blocks take (1 to 9 rows).
    #[test]
    fn ldl_factors_and_inverse_trace() {
        let mut next = uniform(0x9e37_79b9_7f4a_7c15);
        for m in 1..=9 {
            let j = DMatrix::from_fn(m, m + 2, |_, _| next());
            let a = &j * j.transpose();
            let mut l = a.clone();
            assert!(ldl(l.as_mut_slice(), m, &mut vec![0.0; m]), "m {m}");
            let unit = DMatrix::from_fn(m, m, |r, c| match r.cmp(&c) {
                std::cmp::Ordering::Greater => l[(r, c)],
                std::cmp::Ordering::Equal => 1.0,
                std::cmp::Ordering::Less => 0.0,
            });
            let d = DMatrix::from_diagonal(&DVector::from_fn(m, |r, _| 1.0 / l[(r, r)]));
            let back = &unit * d * unit.transpose();
            assert!((&back - &a).norm() < 1e-13 * a.norm(), "L D L^T, m {m}");
            let expected = a.clone().try_inverse().expect("invertible").trace();
            let got = inverse_trace(l.as_slice(), m, &mut vec![0.0; m]);
            assert!((got - expected).abs() < 1e-10 * expected, "trace, m {m}: {got} against {expected}");
        }
        // Not positive definite: refused.
        let mut l = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(!ldl(l.as_mut_slice(), 2, &mut [0.0; 2]));
    }

    /// The factored steps (the fixed-size one up to six rows, the general one at every size)
    /// against the SVD's minimum-norm step, on pseudo-random full-rank blocks; and both refuse a
    /// rank-deficient block (which then takes the SVD).
    #[test]
    fn factored_steps_are_the_svd_minimum_norm_step() {
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        for m in 1..=9 {
            for extra in [0, 1, 4] {
                let n = m + extra;
                let j = DMatrix::from_fn(m, n, |_, _| next());
                let r = DVector::from_fn(m, |_, _| next());
                let expected = min_norm_step(&j, &r, 1e-12);
                let scale = expected.norm().max(1.0);
                let mut general = block(&j, &r);
                assert!(general.factor(), "m {m}, n {n}");
                general.factored_step();
                assert!((&general.step - &expected).norm() < 1e-9 * scale, "general, m {m}, n {n}");
                let mut any = block(&j, &r);
                any.step(Method::MinimumNorm(1e-12));
                assert!((&any.step - &expected).norm() < 1e-9 * scale, "m {m}, n {n}");
                // The chord step: the same J, another residual.
                let r2 = DVector::from_fn(m, |_, _| next());
                any.r.copy_from(&r2);
                assert!(any.has_chord(), "m {m}, n {n}");
                any.chord_step();
                let expected2 = min_norm_step(&j, &r2, 1e-12);
                assert!((&any.step - &expected2).norm() < 1e-9 * expected2.norm().max(1.0), "chord, m {m}, n {n}");
                // Two equal rows: rank m - 1.
                if m >= 2 {
                    let mut jd = j.clone();
                    let row = jd.row(0).into_owned();
                    jd.set_row(1, &row);
                    let mut b = block(&jd, &r);
                    assert!(!b.factor(), "rank-deficient, m {m}");
                    let mut fixed = block(&jd, &r);
                    let done = match m {
                        2 => small_factor::<2>(fixed.j.as_slice(), fixed.jjt.as_mut_slice()),
                        6 => small_factor::<6>(fixed.j.as_slice(), fixed.jjt.as_mut_slice()),
                        _ => false,
                    };
                    assert!(!done, "rank-deficient, fixed size, m {m}");
                    // The SVD's step leaves no factor for a chord step.
                    fixed.step(Method::MinimumNorm(1e-12));
                    assert!(!fixed.has_chord(), "rank-deficient chord, m {m}");
                }
            }
        }
    }

    /// `min_norm_solve` is `min_norm_step`: through the factor where `J J^T` is well
    /// conditioned (pseudo-random full row rank `J`), through the SVD where it is singular
    /// (a repeated row), and `J x = -r` holds in the first case.
    #[test]
    fn min_norm_solve_is_the_pseudo_inverse_step() {
        let mut next = uniform(0x2545_f491_4f6c_dd1d);
        for (m, n) in [(1, 1), (3, 5), (6, 7), (12, 19)] {
            let j = DMatrix::from_fn(m, n, |_, _| next());
            let r = DVector::from_fn(m, |_, _| next());
            let (fast, svd) = (min_norm_solve(&j, &r, 1e-9), min_norm_step(&j, &r, 1e-9));
            assert!((&fast - &svd).norm() < 1e-10 * svd.norm(), "{m} x {n}");
            assert!((&j * &fast + &r).norm() < 1e-10 * r.norm(), "{m} x {n}: J x = -r");
        }
        let row = DMatrix::from_fn(1, 3, |_, _| next());
        let j = DMatrix::from_fn(2, 3, |_, c| row[c]);
        let r = DVector::from_vec(vec![1.0, 1.0]);
        let (fast, svd) = (min_norm_solve(&j, &r, 1e-9), min_norm_step(&j, &r, 1e-9));
        assert!(fast.iter().all(|x| x.is_finite()) && (&fast - &svd).norm() < 1e-12, "{fast} {svd}");
    }

    /// Both bounds of every option `validated` checks, and the message naming the option.
    #[test]
    fn options_are_validated_at_both_bounds() {
        let o = SolveOptions::default;
        let above = |x: f64| x * (1.0 + f64::EPSILON);
        let ok = [
            SolveOptions { tolerance: f64::MIN_POSITIVE, ..o() },
            SolveOptions { tolerance: 1.0, ..o() },
            SolveOptions { step_tolerance: 1.0, ..o() },
            SolveOptions { max_iterations: 1, ..o() },
            SolveOptions { max_iterations: MAX_ITERATIONS, ..o() },
            SolveOptions { rank_tolerance: f64::MIN_POSITIVE, ..o() },
            SolveOptions { rank_tolerance: 1.0 - f64::EPSILON, ..o() },
            SolveOptions { timeout: Some(Duration::from_nanos(1)), ..o() },
            SolveOptions { timeout: Some(MAX_TIMEOUT), ..o() },
            SolveOptions { timeout: None, ..o() },
        ];
        for opts in ok {
            assert_eq!(opts.clone().validated(), Ok(opts));
        }
        let bad = [
            (SolveOptions { tolerance: 0.0, ..o() }, "tolerance", "(0, 1]"),
            (SolveOptions { tolerance: above(1.0), ..o() }, "tolerance", "(0, 1]"),
            (SolveOptions { tolerance: f64::NAN, ..o() }, "tolerance", "(0, 1]"),
            (SolveOptions { step_tolerance: 0.0, ..o() }, "step_tolerance", "(0, 1]"),
            (SolveOptions { step_tolerance: above(1.0), ..o() }, "step_tolerance", "(0, 1]"),
            (SolveOptions { max_iterations: 0, ..o() }, "max_iterations", "[1, 100000]"),
            (SolveOptions { max_iterations: MAX_ITERATIONS + 1, ..o() }, "max_iterations", "[1, 100000]"),
            (SolveOptions { rank_tolerance: 0.0, ..o() }, "rank_tolerance", "(0, 1)"),
            (SolveOptions { rank_tolerance: 1.0, ..o() }, "rank_tolerance", "(0, 1)"),
            (SolveOptions { timeout: Some(Duration::ZERO), ..o() }, "timeout", "(0, 3600] seconds"),
            (SolveOptions { timeout: Some(MAX_TIMEOUT + Duration::from_nanos(1)), ..o() }, "timeout", "(0, 3600] seconds"),
        ];
        for (opts, option, range) in bad {
            let e = opts.validated().expect_err(option);
            assert_eq!((e.option, e.range.as_str()), (option, range));
        }
        let e = SolveOptions { tolerance: 2.5, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not 2.5");
        let e = SolveOptions { tolerance: -3e-9, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not -3e-9");
        // Plain digits from 1e-4 up to below 1e9, exponents outside.
        let e = SolveOptions { tolerance: -1e-4, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not -0.0001");
        let e = SolveOptions { tolerance: 1e9, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not 1e9");
        let e = SolveOptions { tolerance: 999_999_999.0, ..o() }.validated().unwrap_err();
        assert_eq!(e.to_string(), "tolerance must be in (0, 1], not 999999999");
    }
}
