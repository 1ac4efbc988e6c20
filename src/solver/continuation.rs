//! The continuation on the design change (Newton's corrector at each stage) and the
//! least-squares iteration that finds the closest configuration when no assembly is found.

use std::time::Instant;

use super::blocks::Method;
use super::workspace::Scratch;
use super::{Failure, SolveOptions};
use crate::kinematics::{Workspace, forward_with, residual, visit_skips};
use crate::model::{Design, Mechanism};
use crate::params::{self, Change};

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

/// One solve under way: the continuation's state over the solver's memory.
pub(super) struct Solver<'a> {
    model: &'a Mechanism,
    ws: &'a mut Workspace,
    changes: &'a [Change],
    opts: &'a SolveOptions,
    sc: &'a mut Scratch,
    /// Whether the start's residual is subtracted (`Phi_0` of the homotopy is not zero); `None`
    /// until a stage short of the new design needs it (the first stage goes all the way, where
    /// `Phi_0` drops out, so a change reached at once never evaluates the start).
    homotopy: Option<bool>,
    pub(super) iterations: usize,
    pub(super) chord_steps: usize,
    started: Option<Instant>,
    timed_out: bool,
    /// Whether `ws.residual` is the residual of the design returned, at the new design.
    pub(super) fresh: bool,
    /// Whether the next evaluation is the first since [`Solver::find_skips`] (see
    /// [`Solver::homotopy_residual`]).
    turn_all: bool,
    /// Evaluations in a row that turned the sines and cosines of the last.
    rotations: usize,
}

enum StageEnd {
    Converged,
    Failed,
    /// Out of iterations or time: stop everything.
    Exhausted,
}

impl<'a> Solver<'a> {
    pub(super) fn new(
        model: &'a Mechanism,
        ws: &'a mut Workspace,
        sc: &'a mut Scratch,
        changes: &'a [Change],
        opts: &'a SolveOptions,
    ) -> Solver<'a> {
        Solver {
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
        }
    }

    /// The continuation loop, then, if it found no assembly on the way, the least-squares
    /// iteration at the new design. Returns (converged, stages accepted, reason of a failure).
    pub(super) fn run(&mut self, x: &mut Design) -> (bool, usize, Option<Failure>) {
        if self.model.nrows == 0 {
            // No loop: nothing to close, the changes are the design.
            self.move_design(x, 1.0);
            return (true, 0, None);
        }
        let (t, stages, result) = self.stages(x);
        if let Some(why) = result {
            // Where the failed stage got to, with the changed parameters at their new values
            // (what the caller asked for), as the closest configuration.
            self.move_design(x, 1.0);
            return (false, stages, Some(why));
        }
        if t >= 1.0 {
            return (true, stages, None);
        }
        self.off_the_path(x, stages)
    }

    /// The continuation's stages from t = 0 towards 1, halved when one fails and doubled after
    /// one closes; it may use three fifths of the iterations, the rest are kept for the
    /// least-squares iteration when no assembly is found. Returns (the t reached, stages
    /// accepted, the failure that ended it if the iterations or the time ran out or the plain
    /// iteration stopped contracting).
    fn stages(&mut self, x: &mut Design) -> (f64, usize, Option<Failure>) {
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
                StageEnd::Converged => {
                    t = target;
                    stages += 1;
                    dt = (dt * 2.0).min(1.0);
                    self.fresh = t >= 1.0;
                }
                StageEnd::Exhausted => {
                    let why = if self.timed_out { Failure::TimedOut } else { Failure::IterationLimit };
                    result = Some(why);
                    break;
                }
                StageEnd::Failed if !self.opts.continuation => {
                    result = Some(Failure::NotContracting);
                    break;
                }
                StageEnd::Failed => {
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
        (t, stages, result)
    }

    /// No assembly on the way: finishes at the new design with the least-squares iteration,
    /// which returns the closest configuration it finds, and from there with Newton if that
    /// closes the loops (the path had no assembly but the new design may have one).
    fn off_the_path(&mut self, x: &mut Design, stages: usize) -> (bool, usize, Option<Failure>) {
        self.move_design(x, 1.0);
        self.least_squares(x);
        // Newton to the step tolerance too, on a copy: kept only if it converges.
        if !self.timed_out && self.ws.residual.norm() <= self.opts.tolerance.max(1e-6) {
            let mut trial = std::mem::take(&mut self.sc.trial);
            trial.clone_from(x);
            let stage = self.corrector(&mut trial, 1.0);
            if matches!(stage, StageEnd::Converged) {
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
                params::set(self.model, x, leg.param, &leg.from);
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
        visit_skips(self.model, x, |joint, field| plan.varies(joint, field), skips);
        self.turn_all = true;
    }

    fn out_of_budget(&mut self) -> bool {
        if let (Some(limit), Some(started)) = (self.opts.timeout, self.started)
            && started.elapsed() > limit
        {
            self.timed_out = true;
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
    fn corrector(&mut self, x: &mut Design, t: f64) -> StageEnd {
        self.find_skips(x);
        let last = t >= 1.0;
        let tol = if last { self.opts.tolerance } else { self.opts.tolerance.max(1e-6) };
        let mut norm = self.homotopy_residual(x, t);
        // No step taken yet: a start that already satisfies the tolerance is converged.
        let mut last_step = 0.0;
        let mut taken = 0;
        // Whether the next step may use the last Jacobian again (see [`REUSE_CONTRACTION`]).
        let mut reuse = false;
        // The plain iteration (no continuation) is not monotone at its start: it goes on while it
        // beats its smallest residual within STAGE_ITERATIONS steps, and ends at that smallest.
        let watch = !self.opts.continuation;
        let (mut best, mut since_best) = (norm, 0);
        if watch {
            self.sc.plan.places.copy(x, &mut self.sc.best);
        }
        loop {
            if !norm.is_finite() {
                self.back_to_best(watch, x, t);
                return StageEnd::Failed;
            }
            if norm <= tol && (!last || last_step <= self.opts.step_tolerance) {
                return StageEnd::Converged;
            }
            if self.sc.plan.unknowns.is_empty() {
                return StageEnd::Failed;
            }
            if self.out_of_budget() {
                self.back_to_best(watch, x, t);
                return StageEnd::Exhausted;
            }
            if taken >= STAGE_ITERATIONS && self.opts.continuation {
                return StageEnd::Failed;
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
                if !watch {
                    return StageEnd::Failed;
                }
            }
            reuse = new <= REUSE_CONTRACTION * norm;
            norm = new;
            if watch {
                if new < best {
                    (best, since_best) = (new, 0);
                    self.sc.plan.places.copy(x, &mut self.sc.best);
                } else {
                    since_best += 1;
                    if since_best >= STAGE_ITERATIONS || !new.is_finite() {
                        self.back_to_best(true, x, t);
                        return StageEnd::Failed;
                    }
                }
            }
        }
    }

    /// For the plain iteration (`watch`): `x` back to the smallest residual it reached, that
    /// residual into the workspace.
    fn back_to_best(&mut self, watch: bool, x: &mut Design, t: f64) {
        if watch {
            self.sc.plan.places.copy(&self.sc.best, x);
            self.homotopy_residual(x, t);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::{SolverWorkspace, assemble};

    fn fourbar() -> Mechanism {
        Mechanism::from_yaml(crate::SPATIAL_FOURBAR_YAML).expect("the four-bar")
    }

    /// The four-bar assembled, with Table 2's link 2 shortened to `length` as the change, and
    /// the free joint coordinates: what a solver of that change starts from.
    fn shortened(length: f64) -> (Mechanism, SolverWorkspace, Design, [Change; 1]) {
        let model = fourbar();
        let mut sws = SolverWorkspace::new(&model);
        let mut x = assemble(&model, &mut sws, &SolveOptions::default()).design;
        let (change, _) = Change::parse(&model, "S23.s_parent", &[0.0, -length, 0.0]).expect("a change");
        let changes = [change];
        let free = params::group(&model, "q").expect("q");
        sws.scratch.plan_path(&model, &mut x, &changes, &free);
        (model, sws, x, changes)
    }

    /// The least-squares iteration alone from `x0` with the change at the new design: where it
    /// ended, its iterations and the residual there.
    fn least_squares_from(
        model: &Mechanism,
        sws: &mut SolverWorkspace,
        x0: &Design,
        changes: &[Change],
        opts: &SolveOptions,
    ) -> (Design, usize, f64) {
        let SolverWorkspace { kinematics: ws, scratch: sc } = sws;
        let mut s = Solver::new(model, ws, sc, changes, opts);
        let mut x = x0.clone();
        s.move_design(&mut x, 1.0);
        s.least_squares(&mut x);
        let (iterations, norm) = (s.iterations, s.ws.residual.norm());
        (x, iterations, norm)
    }

    /// Off the path, from a closest configuration far from closing (link 2 at 6, which no
    /// configuration closes), no Newton step is tried: the iterations are the least squares'
    /// alone, and the design is where it ended.
    #[test]
    fn no_newton_from_a_closest_configuration_far_from_closing() {
        let opts = SolveOptions::default();
        let (model, mut sws, mut x, changes) = shortened(6.0);
        let (alone, iterations, norm) = least_squares_from(&model, &mut sws, &x, &changes, &opts);
        assert!(norm > 1.0, "{norm}");
        let SolverWorkspace { kinematics: ws, scratch: sc } = &mut sws;
        let mut s = Solver::new(&model, ws, sc, &changes, &opts);
        let (converged, stages, why) = s.off_the_path(&mut x, 0);
        assert!(!converged && stages == 0 && why == Some(Failure::NoAssemblyOnPath), "{why:?}");
        assert_eq!(s.iterations, iterations);
        assert_eq!(x.q, alone.q);
        assert_eq!(s.ws.residual.norm(), norm);
    }

    /// The least squares ends at the first step that lowers `||Phi||` by no more than 1e-14 of
    /// itself (or that no damping makes lower), also where its steps stay above the step
    /// tolerance (0 here): the same iteration cut short by the budget after `k` steps gives the
    /// residuals `n_k`, and the whole iteration takes the first `k` with `n_(k-1) - n_k <=
    /// 1e-14 n_k`.
    #[test]
    fn the_least_squares_ends_when_a_step_gains_nothing() {
        let (model, mut sws, x0, changes) = shortened(6.0);
        let mut run = |max_iterations| {
            let opts = SolveOptions { step_tolerance: 0.0, max_iterations, ..SolveOptions::default() };
            let (_, iterations, norm) = least_squares_from(&model, &mut sws, &x0, &changes, &opts);
            (iterations, norm)
        };
        let (whole, norm) = run(1000);
        assert!(whole < 1000 && norm > 1.0, "{whole} iterations, {norm}");
        let norms: Vec<f64> = (0..=whole).map(|k| run(k).1).collect();
        assert_eq!(norms[whole], norm);
        let first = (1..=whole).find(|&k| norms[k - 1] - norms[k] <= 1e-14 * norms[k]);
        assert_eq!(first, Some(whole), "{norms:?}");
    }

    /// The Newton homotopy's offset `Phi(x0)` is the residual of the solve's start, whatever
    /// stages follow: the four-bar from (120, -40, 10, 300) deg and no change (the path is the
    /// homotopy's alone) ends its stages with the offset it took at the start, to the bit.
    #[test]
    fn the_homotopy_offsets_by_the_residual_of_the_start() {
        let opts = SolveOptions::default();
        let model = fourbar();
        let mut sws = SolverWorkspace::new(&model);
        let mut x = model.nominal.clone();
        for (q, deg) in x.q.iter_mut().zip([120.0_f64, -40.0, 10.0, 300.0]) {
            *q = deg.to_radians();
        }
        let free = params::group(&model, "q").expect("q");
        sws.scratch.plan_path(&model, &mut x, &[], &free);
        let SolverWorkspace { kinematics: ws, scratch: sc } = &mut sws;
        residual(&model, &x, ws);
        let phi0 = ws.residual.clone();
        let mut s = Solver::new(&model, ws, sc, &[], &opts);
        let (t, stages, why) = s.stages(&mut x);
        assert!(t >= 1.0 && stages >= 5 && why.is_none(), "t {t}, {stages} stages, {why:?}");
        assert_eq!(s.homotopy, Some(true));
        assert_eq!(s.sc.phi0, phi0);
    }

    /// A stage that still contracts after [`STAGE_ITERATIONS`] Newton steps counts as failed
    /// (`stages` then halves it): the four-bar's link 2 from 12.2 to 7.7, near the shortest
    /// that assembles (about 7.58), where the first stage (straight to the new design) lowers
    /// `||Phi||` at every step without closing in eight. Taken up again where it stopped, the
    /// same iteration closes the loop, so it was the cap that ended it.
    #[test]
    fn a_stage_fails_after_its_newton_steps() {
        let opts = SolveOptions::default();
        let (model, mut sws, mut x, changes) = shortened(7.7);
        let SolverWorkspace { kinematics: ws, scratch: sc } = &mut sws;
        let mut s = Solver::new(&model, ws, sc, &changes, &opts);
        s.move_design(&mut x, 1.0);
        let start = s.homotopy_residual(&x, 1.0);
        assert!(matches!(s.corrector(&mut x, 1.0), StageEnd::Failed));
        assert_eq!(s.iterations, STAGE_ITERATIONS);
        let reached = s.homotopy_residual(&x, 1.0);
        assert!(reached < 1e-2 * start, "{reached} from {start}");
        assert!(matches!(s.corrector(&mut x, 1.0), StageEnd::Converged));
        assert!(s.iterations < 2 * STAGE_ITERATIONS, "{}", s.iterations);
    }
}
