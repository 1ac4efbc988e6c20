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

use nalgebra::{DMatrix, DVector};

use crate::kinematics::{jacobian_into, residual, Workspace};
use crate::model::{Design, Mechanism};
use crate::params::{self, Change, Param, Unknown, Value};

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

/// Newton steps one continuation stage may take before it counts as failed.
const STAGE_ITERATIONS: usize = 8;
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
    let unknowns = params::unknowns(model, free);
    let free_set: std::collections::HashSet<Param> = free.iter().copied().collect();
    let mut x = start.clone();
    let mut path = Vec::new();
    for c in changes {
        if free_set.contains(&c.param) {
            params::set(model, &mut x, c.param, &c.value);
        } else {
            path.push((c.param, params::get(model, start, c.param), c.value.clone()));
        }
    }
    residual(model, &x, ws);
    let phi0 = ws.residual.clone();
    let blocks = Blocks::new(model, &unknowns);
    let mut s = Solver {
        model,
        ws,
        unknowns: &unknowns,
        blocks: &blocks,
        opts,
        path: &path,
        phi0: (phi0.norm() > opts.tolerance).then_some(phi0),
        iterations: 0,
        started: Instant::now(),
        timed_out: false,
    };
    let (converged, stages, why) = s.run(&mut x);
    let iterations = s.iterations;
    let timed_out = s.timed_out;
    residual(model, &x, ws);
    let cut_residuals: Vec<f64> = model
        .cuts
        .iter()
        .map(|c| ws.residual.rows(c.row, c.equations.len()).norm())
        .collect();
    let residual_norm = ws.residual.norm();
    let message = if converged {
        format!("assembled in {iterations} iterations (||Phi|| = {residual_norm:.3e})")
    } else {
        let worst = cut_residuals
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(c, r)| format!(", largest at cut joint {} ({r:.3e})", model.joints[model.cuts[c].joint].name))
            .unwrap_or_default();
        format!("not assembled: {why} after {iterations} iterations; smallest ||Phi|| reached {residual_norm:.3e}{worst}")
    };
    Outcome {
        design: x,
        report: Report { converged, iterations, residual_norm, cut_residuals, stages, timed_out, message },
    }
}

struct Solver<'a> {
    model: &'a Mechanism,
    ws: &'a mut Workspace,
    unknowns: &'a [Unknown],
    blocks: &'a Blocks,
    opts: &'a SolveOptions,
    path: &'a [(Param, Value, Value)],
    phi0: Option<DVector<f64>>,
    iterations: usize,
    started: Instant,
    timed_out: bool,
}

enum Stage {
    Converged,
    Failed,
    /// Out of iterations or time: stop everything.
    Exhausted,
}

impl Solver<'_> {
    /// The continuation loop; it may use three fifths of the iterations, the rest are kept for
    /// the least-squares iteration when no assembly is found. Returns (converged, stages accepted, reason of a failure).
    fn run(&mut self, x: &mut Design) -> (bool, usize, &'static str) {
        if self.model.nrows == 0 {
            return (true, 0, "");
        }
        let (mut t, mut dt, mut stages) = (0.0_f64, 1.0_f64, 0);
        let mut why = "the continuation could not reach the new design";
        while t < 1.0 {
            let target = if self.opts.continuation { (t + dt).min(1.0) } else { 1.0 };
            let mut trial = x.clone();
            self.move_design(&mut trial, target);
            match self.corrector(&mut trial, target) {
                Stage::Converged => {
                    *x = trial;
                    t = target;
                    stages += 1;
                    dt = (dt * 2.0).min(1.0);
                }
                Stage::Exhausted => {
                    why = if self.timed_out { "timed out" } else { "iteration limit reached" };
                    *x = self.at_new_design(trial);
                    return (false, stages, why);
                }
                Stage::Failed if !self.opts.continuation => {
                    why = "the Newton iteration stopped contracting";
                    *x = self.at_new_design(trial);
                    return (false, stages, why);
                }
                Stage::Failed => {
                    dt /= 2.0;
                    if dt < MIN_STAGE || self.iterations * 5 >= self.opts.max_iterations * 3 {
                        break;
                    }
                }
            }
        }
        if t >= 1.0 {
            return (true, stages, "");
        }
        // No assembly on the way: finish at the new design with the least-squares iteration
        // and return the closest configuration it finds.
        let mut trial = x.clone();
        self.move_design(&mut trial, 1.0);
        self.least_squares(&mut trial);
        *x = trial;
        if self.timed_out {
            why = "timed out";
        } else if self.iterations >= self.opts.max_iterations {
            why = "iteration limit reached";
        }
        (false, stages, why)
    }

    /// Where a failed stage got to, with the changed parameters at their new values (what the
    /// caller asked for), to return as the closest configuration.
    fn at_new_design(&self, mut trial: Design) -> Design {
        self.move_design(&mut trial, 1.0);
        trial
    }

    /// Puts the changed (held) parameters at fraction `t` of their way.
    fn move_design(&self, x: &mut Design, t: f64) {
        for (p, from, to) in self.path {
            let v = if t >= 1.0 { to.clone() } else { params::interpolate(from, to, t) };
            params::set(self.model, x, *p, &v);
        }
    }

    /// `H(x, t)` into `ws.residual`; returns its norm.
    fn homotopy_residual(&mut self, x: &Design, t: f64) -> f64 {
        residual(self.model, x, self.ws);
        if let Some(phi0) = &self.phi0 {
            self.ws.residual.axpy(-(1.0 - t), phi0, 1.0);
        }
        self.ws.residual.norm()
    }

    fn out_of_budget(&mut self) -> bool {
        if let Some(limit) = self.opts.timeout {
            if self.started.elapsed() > limit {
                self.timed_out = true;
            }
        }
        self.timed_out || self.iterations >= self.opts.max_iterations
    }

    /// One Newton step from the residual in the workspace: `dx = -J+ H`, applied to `x`.
    /// Returns the largest change of an unknown.
    fn step(&mut self, x: &mut Design) -> f64 {
        let tol = self.opts.rank_tolerance;
        let dx = self.blocks.solve(self.model, x, self.ws, self.unknowns, |j, r| min_norm_step(j, r, tol));
        params::apply_step(self.model, x, self.unknowns, &dx);
        self.iterations += 1;
        dx.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// Newton's iteration at stage `t`. Intermediate stages stop at a looser tolerance; the
    /// last needs `||Phi|| <= epsilon_e` and a last step `<= epsilon_s`.
    fn corrector(&mut self, x: &mut Design, t: f64) -> Stage {
        let last = t >= 1.0;
        let tol = if last { self.opts.tolerance } else { self.opts.tolerance.max(1e-6) };
        let mut norm = self.homotopy_residual(x, t);
        // No step taken yet: a start that already satisfies the tolerance is converged.
        let mut last_step = 0.0;
        let mut taken = 0;
        loop {
            if !norm.is_finite() {
                return Stage::Failed;
            }
            if norm <= tol && (!last || last_step <= self.opts.step_tolerance) {
                return Stage::Converged;
            }
            if self.unknowns.is_empty() {
                return Stage::Failed;
            }
            if self.out_of_budget() {
                return Stage::Exhausted;
            }
            if taken >= STAGE_ITERATIONS && self.opts.continuation {
                return Stage::Failed;
            }
            last_step = self.step(x);
            taken += 1;
            let new = self.homotopy_residual(x, t);
            if !(new < norm || new <= tol) {
                return Stage::Failed;
            }
            norm = new;
        }
    }

    /// Levenberg-Marquardt at the new design towards the least-squares residual: the closest
    /// configuration is usually a singular one (a stretched chain), where the undamped
    /// pseudo-inverse step blows up. One Jacobian (with its retries of the damping) counts as
    /// one iteration.
    fn least_squares(&mut self, x: &mut Design) {
        let mut norm = self.homotopy_residual(x, 1.0);
        let mut mu = 1e-3;
        while !self.unknowns.is_empty() && !self.out_of_budget() && norm.is_finite() {
            self.iterations += 1;
            let base = x.clone();
            let mut accepted = None;
            for _ in 0..30 {
                self.homotopy_residual(&base, 1.0);
                let m = mu;
                let dx = self.blocks.solve(self.model, &base, self.ws, self.unknowns, |j, r| damped_step(j, r, m));
                let mut trial = base.clone();
                params::apply_step(self.model, &mut trial, self.unknowns, &dx);
                let n = self.homotopy_residual(&trial, 1.0);
                if n < norm {
                    accepted = Some((trial, n, dx.iter().fold(0.0, |a: f64, v| a.max(v.abs()))));
                    mu /= 3.0;
                    break;
                }
                mu *= 4.0;
            }
            let Some((trial, n, step)) = accepted else { break };
            *x = trial;
            let gain = norm - n;
            norm = n;
            if step <= self.opts.step_tolerance || gain <= 1e-14 * norm {
                break;
            }
        }
        self.homotopy_residual(x, 1.0);
    }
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

/// The independent blocks of the Jacobian: groups of cut joints that share no unknown, with the
/// unknowns that move them. The pseudo-inverse of a block-diagonal matrix is block-diagonal, so
/// each block is solved alone: a mechanism of many loops costs in proportion to its loops.
pub struct Blocks {
    /// For each block: its cuts (each with its first row in the block) and its unknowns
    /// (indices into the solve's unknowns).
    blocks: Vec<(Vec<(usize, usize)>, usize, Vec<usize>)>,
    /// For each cut: its block and its first row there.
    place: Vec<(usize, usize)>,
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
        let mut blocks: Vec<(Vec<(usize, usize)>, usize, Vec<usize>)> = Vec::new();
        let mut place = vec![(0, 0); nc];
        for c in 0..nc {
            let r = find(&mut root, c);
            if block_of_root[r] == usize::MAX {
                block_of_root[r] = blocks.len();
                blocks.push((Vec::new(), 0, Vec::new()));
            }
            let b = block_of_root[r];
            let rows = blocks[b].1;
            blocks[b].0.push((c, rows));
            blocks[b].1 += model.cuts[c].equations.len();
            place[c] = (b, rows);
        }
        for (i, u) in unknowns.iter().enumerate() {
            if let Some(&c) = cuts_of(u).first() {
                blocks[place[c].0].2.push(i);
            }
        }
        Blocks { blocks, place }
    }

    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// Each block's cuts and unknowns (indices into the unknowns it was built from).
    pub fn iter(&self) -> impl Iterator<Item = (Vec<usize>, &[usize])> + '_ {
        self.blocks.iter().map(|(cuts, _, cols)| (cuts.iter().map(|(c, _)| *c).collect(), cols.as_slice()))
    }

    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// Applies `f` (a step from a block's Jacobian and residual) to every block and puts the
    /// pieces together. Expects the residual of `x` in the workspace.
    fn solve(
        &self,
        model: &Mechanism,
        x: &Design,
        ws: &Workspace,
        unknowns: &[Unknown],
        f: impl Fn(&DMatrix<f64>, &DVector<f64>) -> DVector<f64>,
    ) -> Vec<f64> {
        let mut dx = vec![0.0; unknowns.len()];
        for (b, (cuts, rows, cols)) in self.blocks.iter().enumerate() {
            if cols.is_empty() {
                continue;
            }
            let ub: Vec<Unknown> = cols.iter().map(|&i| unknowns[i]).collect();
            let mut j = DMatrix::zeros(*rows, ub.len());
            let first_row = |c: usize| (self.place[c].0 == b).then_some(self.place[c].1);
            jacobian_into(model, x, ws, &ub, &first_row, &mut j);
            let mut r = DVector::zeros(*rows);
            for &(c, row) in cuts {
                let cut = &model.cuts[c];
                r.rows_mut(row, cut.equations.len()).copy_from(&ws.residual.rows(cut.row, cut.equations.len()));
            }
            let step = f(&j, &r);
            for (k, &i) in cols.iter().enumerate() {
                dx[i] = step[k];
            }
        }
        dx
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

/// The initial assembly: the file's estimates, all joint coordinates free.
pub fn assemble(model: &Mechanism, ws: &mut Workspace, opts: &SolveOptions) -> Outcome {
    let free = params::group(model, "q").unwrap_or_default();
    solve(model, ws, &model.nominal, &[], &free, opts)
}
