//! How a request is solved over the assembly modes: in the start's mode, and when that reaches no
//! assembly of the new design, in the nearest mode that has one; or in mode K of the start.

use super::{ModeOptions, modes};
use crate::model::{Design, Mechanism};
use crate::params::{self, Param};

/// How [`solve_in_any_mode`] reached its outcome.
#[derive(Clone, Debug, PartialEq)]
pub enum Reached {
    /// The solve from the start's configuration (its assembly mode, unless `mode_changed`).
    FromStart,
    /// The solve from the start did not assemble, the changed design has `count` modes, and the
    /// nearest to the start's configuration is returned (whether it is in the start's mode is
    /// for [`changed_loops`](super::changed_loops) to tell: the solve may have run out of iterations in it).
    OtherMode {
        /// How many modes the changed design has.
        count: f64,
    },
    /// The solve did not assemble and no mode of the changed design closes every loop: these
    /// cut joints' loops closed from none of `starts` starts.
    Nowhere {
        /// The cut joints of the loops that closed from no start.
        open: Vec<String>,
        /// Starts made per block.
        starts: usize,
    },
    /// The solve did not assemble and the modes could not be searched (why).
    NotSearched(String),
}

impl Reached {
    /// What to add to the solve's message: why no other mode was returned, if none was.
    pub fn note(&self) -> Option<String> {
        match self {
            Reached::Nowhere { open, starts } => Some(format!(
                "no assembly mode of the new design closes the loop(s) of {} ({starts} starts)",
                open.join(", ")
            )),
            Reached::NotSearched(why) => Some(format!("its other assembly modes were not searched: {why}")),
            Reached::FromStart | Reached::OtherMode { .. } => None,
        }
    }
}

/// [`solve`](crate::solver::solve), and when it finds no assembly within its budget, the modes
/// of the changed design over `free` (joint coordinates): a design is declared impossible only
/// when no mode closes it. The nearest mode to the start's configuration is then the outcome (assembled, in
/// another assembly mode).
pub fn solve_in_any_mode(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    changes: &[params::Change],
    free: &[Param],
    opts: &crate::SolveOptions,
    mode_opts: &ModeOptions,
) -> (crate::Outcome, Reached) {
    let first = crate::solver::solve(model, ws, start, changes, free, opts);
    // Out of time is the caller's budget, not a design without an assembly. Out of iterations
    // is not: the start's mode may reach none, and the others are searched (within the time).
    if first.report.converged || first.report.timed_out {
        return (first, Reached::FromStart);
    }
    let mut changed = start.clone();
    for c in changes {
        params::set(model, &mut changed, c.param, &c.value);
    }
    let found = match modes(model, &mut ws.kinematics, &changed, free, &ModeOptions { limit: 1, ..mode_opts.clone() }) {
        Ok(found) => found,
        Err(e) => return (first, Reached::NotSearched(e.to_string())),
    };
    let Some(nearest) = found.modes.first() else {
        if let Some(l) = found.loops.iter().find(|l| l.timed_out) {
            return (
                first,
                Reached::NotSearched(format!("out of time after {} of {} starts", l.starts, mode_opts.starts.max(1))),
            );
        }
        let open = found.loops.iter().filter(|l| l.modes.is_empty()).flat_map(|l| model.cut_names(&l.cuts)).collect();
        return (first, Reached::Nowhere { open, starts: mode_opts.starts });
    };
    // Newton from the mode to the solver's own tolerances (it is closed already: a step or none).
    let mut out = crate::solver::solve(model, ws, &nearest.design, &[], free, opts);
    if !out.report.converged {
        return (
            first,
            Reached::NotSearched(format!("the nearest mode did not converge again: {}", out.report.message)),
        );
    }
    out.report.iterations += first.report.iterations;
    out.report.message = format!(
        "assembled from the nearest of the new design's {} assembly mode(s) to the start: the solve from the start did \
         not reach the new design ({}) ({} iterations in all, ||Phi|| = {:.3e})",
        found.count, first.report.message, out.report.iterations, out.report.residual_norm
    );
    (out, Reached::OtherMode { count: found.count })
}

/// [`solve`](crate::solver::solve) from assembly mode `k` (1: the nearest, as [`modes`] lists
/// them) of `start` over the joint coordinates `free`: the continuation then carries that mode
/// to the changed design. Returns the outcome and the mode's configuration it started from;
/// `Err` when the modes cannot be counted, there are fewer than `k`, or the deadline cut the
/// search short.
#[allow(clippy::too_many_arguments)]
pub fn solve_in_mode(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    k: usize,
    changes: &[params::Change],
    free: &[Param],
    opts: &crate::SolveOptions,
    mode_opts: &ModeOptions,
) -> crate::Result<(crate::Outcome, Design)> {
    // The modes over the free coordinates: a parameter the changes hold is not free.
    let found = modes(model, &mut ws.kinematics, start, free, &ModeOptions { limit: k.max(1), ..mode_opts.clone() })?;
    // Modes are numbered over a complete search: a cut one may number them otherwise.
    if let Some(l) = found.loops.iter().find(|l| l.timed_out) {
        return Err(crate::Error::ModesOutOfTime { mode: k, starts: l.starts, of: mode_opts.starts.max(1) });
    }
    let Some(mode) = found.modes.get(k.wrapping_sub(1)) else {
        return Err(crate::Error::NoSuchMode { mode: k, count: found.count });
    };
    let from = mode.design.clone();
    Ok((crate::solver::solve(model, ws, &from, changes, free, opts), from))
}
