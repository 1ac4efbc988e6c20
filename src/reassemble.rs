//! One request from start to answer, the pipeline under both front ends (`reassembly solve` and
//! the node's Reassemble service): the solve in the start's assembly mode (or in mode K of it),
//! the other modes of the new design when the start's reaches none, the judgement whether the
//! answer is in another mode than the start, and for a change that does not assemble the nearest
//! feasible design, checked by solving it the same way before it is offered.

use crate::model::{Design, Mechanism};
use crate::modes::{self, ModeOptions, Reached, Suggestion};
use crate::params::{self, Change, Param, Request};
use crate::solver::{self, Outcome, SolveOptions, SolverWorkspace};

/// Which assembly mode a request is solved in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModeChoice {
    /// The start's own, and when the start's mode reaches no assembly of the new design, the
    /// nearest mode that has one.
    Any,
    /// Mode K of the start (1: the nearest, as [`modes::modes`] lists them), and no other.
    Mode(usize),
}

impl ModeChoice {
    /// `None` or `Some(0)`: [`ModeChoice::Any`]; `Some(k)`: mode k.
    pub fn from_number(k: Option<usize>) -> ModeChoice {
        match k {
            None | Some(0) => ModeChoice::Any,
            Some(k) => ModeChoice::Mode(k),
        }
    }
}

/// What [`reassemble`] found.
#[derive(Clone, Debug)]
pub struct Reassembled {
    /// The solve's outcome: the re-assembled design, or the closest configuration reached, with
    /// the report (its message says what happened, other modes included).
    pub outcome: Outcome,
    /// The configuration the solve started from: the start itself, or its mode K.
    pub from: Design,
    /// Whether the result is in another assembly mode than `from` (`None`: not judged, because
    /// the solve did not converge, or the modes could not be compared).
    pub mode_changed: Option<bool>,
    /// What to tell a user about the mode, when there is something to tell.
    pub mode_note: Option<String>,
    /// For a change that did not assemble: the smallest move of the parameters the request did
    /// not set that makes it assemble, already solved through this pipeline (with those values
    /// added to the request, from the same start and mode choice) and found to converge.
    pub nearest_feasible: Option<Suggestion>,
}

/// Why [`reassemble`] refused a request.
#[derive(Clone, Debug, PartialEq)]
pub enum RequestError {
    /// Mode K of the start could not be found (fewer modes, or the search ran out of time).
    Mode(crate::Error),
}

impl std::fmt::Display for RequestError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RequestError::Mode(e) => write!(f, "mode: {e}"),
        }
    }
}

impl std::error::Error for RequestError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RequestError::Mode(e) => Some(e),
        }
    }
}

/// Most candidate configurations the nearest-feasible search carries to closure besides the
/// solve's own closest one.
const NEAREST_FEASIBLE_TRIES: usize = 8;

/// Solves `request` from `start` (an assembled design: the held one, or the initial assembly)
/// in the assembly mode `mode` chooses, judges the mode of the answer, and for a change that does
/// not assemble, finds the nearest feasible design that does (see [`Reassembled`]).
pub fn reassemble(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    start: &Design,
    request: &Request,
    mode: ModeChoice,
    opts: &SolveOptions,
) -> Result<Reassembled, RequestError> {
    let mut out = solve_and_judge(model, ws, start, &request.changes, &request.free, mode, opts)?;
    let r = &out.outcome.report;
    if !r.converged && !r.timed_out {
        out.nearest_feasible = nearest_feasible(model, ws, start, request, mode, &out.outcome.design, opts);
    }
    Ok(out)
}

/// The solve and the judgement of its mode, without the nearest feasible design.
fn solve_and_judge(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    start: &Design,
    changes: &[Change],
    free: &[Param],
    mode: ModeChoice,
    opts: &SolveOptions,
) -> Result<Reassembled, RequestError> {
    let mode_opts = ModeOptions::for_solve(opts);
    let (mut outcome, reached, from) = match mode {
        ModeChoice::Any => {
            let (o, reached) = modes::solve_in_any_mode(model, ws, start, changes, free, opts, &mode_opts);
            (o, reached, start.clone())
        }
        ModeChoice::Mode(k) => {
            let (o, from) = modes::solve_in_mode(model, ws, start, k, changes, free, opts, &mode_opts)
                .map_err(RequestError::Mode)?;
            (o, Reached::FromStart, from)
        }
    };
    if let Some(note) = reached.note() {
        outcome.report.message = format!("{}; {note}", outcome.report.message);
    }
    let (mode_changed, mode_note) = match &reached {
        // The nearest mode of the new design, found by the search: in the start's mode when the
        // solve from the start only ran out of iterations on its way there.
        Reached::OtherMode { count } => {
            match modes::changed_loops(model, ws, &from, &outcome.design, changes, free, opts) {
                Ok(loops) if loops.is_empty() => (Some(false), None),
                Ok(loops) => (
                    Some(true),
                    Some(format!(
                        "no assembly in the start's mode: the new design has {count} assembly mode(s) and the nearest to the start is returned (the loop(s) closed by {} changed mode)",
                        loops.iter().map(|l| l.join(", ")).collect::<Vec<_>>().join("; ")
                    )),
                ),
                Err(_) => (
                    Some(true),
                    Some(format!(
                        "no assembly in the start's mode: the new design has {count} assembly mode(s) and the nearest to the start is returned"
                    )),
                ),
            }
        }
        Reached::FromStart if outcome.report.converged => {
            let loops = modes::changed_loops(model, ws, &from, &outcome.design, changes, free, opts);
            let why = if opts.continuation {
                "no path of small moves that close the loops leads there from the start (the solve crossed a region where they do not close)"
            } else {
                "the plain Newton iteration jumped; try it with the continuation"
            };
            modes::mode_note(&loops, &format!(": {why}"))
        }
        _ => (None, None),
    };
    Ok(Reassembled { outcome, from, mode_changed, mode_note, nearest_feasible: None })
}

/// The nearest feasible design of a request that did not assemble (`closest`: where its solve
/// ended): the smallest of [`modes::feasible_designs`] for which the request with the suggested
/// values added assembles through [`solve_and_judge`] from the same start (its outcome is then
/// that solve's); `None` when none does.
fn nearest_feasible(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    start: &Design,
    request: &Request,
    mode: ModeChoice,
    closest: &Design,
    opts: &SolveOptions,
) -> Option<Suggestion> {
    let held: Vec<Param> = request.changes.iter().map(|c| c.param).collect();
    let mode_opts = ModeOptions::for_solve(opts);
    let found =
        modes::feasible_designs(model, ws, closest, &request.free, &held, opts, &mode_opts, NEAREST_FEASIBLE_TRIES);
    for mut suggestion in found {
        let mut changes = request.changes.clone();
        changes.extend(suggestion.moved.iter().map(|(param, value)| Change { param: *param, value: *value }));
        let free: Vec<Param> =
            request.free.iter().copied().filter(|p| !suggestion.moved.iter().any(|(m, _)| m == p)).collect();
        let Ok(taken) = solve_and_judge(model, ws, start, &changes, &free, mode, opts) else { continue };
        if taken.outcome.report.converged {
            suggestion.outcome = taken.outcome;
            return Some(suggestion);
        }
        if taken.outcome.report.timed_out {
            break;
        }
    }
    None
}

/// The changes that hold the coordinates `held` (joint, coordinate of the joint, value) and
/// keep the other coordinates of each joint named as they are in `design`: one change a joint,
/// in the order the joints first appear.
pub fn hold_coordinates(
    model: &Mechanism,
    design: &Design,
    held: impl IntoIterator<Item = (usize, usize, f64)>,
) -> Vec<Change> {
    let mut changes: Vec<Change> = Vec::new();
    for (joint, component, value) in held {
        let param = Param { joint, field: params::Field::Q };
        let at = match changes.iter().position(|c| c.param == param) {
            Some(at) => at,
            None => {
                changes.push(Change {
                    param,
                    value: params::Value::Q(params::Coordinates::new(model.q_of(design, joint))),
                });
                changes.len() - 1
            }
        };
        if let params::Value::Q(q) = &mut changes[at].value {
            q[component] = value;
        }
    }
    changes
}

/// Most of the search's closest configurations [`initial_assembly`] carries to closure.
const INITIAL_TRIES: usize = 8;

/// The initial assembly from `estimates` (the mechanism file's design, with any starting values
/// given beside it), every joint coordinate free. When the solve from the estimates does not
/// close (a stationary point of the residual, such as arms stretched straight out; estimates too
/// far), the multi-start search of [`modes::closest_configurations`] looks for closed
/// configurations within the time limit, and the one nearest the estimates that closes is
/// returned, its message saying so; when none closes, the closest configuration found, with its
/// residual.
pub fn initial_assembly(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    estimates: &Design,
    opts: &SolveOptions,
) -> Outcome {
    let free = params::group(model, "q").unwrap_or_default();
    let first = solver::solve(model, ws, estimates, &[], &free, opts);
    if first.report.converged || first.report.timed_out {
        return first;
    }
    let mode_opts = ModeOptions::for_solve(opts);
    let found = modes::closest_configurations(model, &mut ws.kinematics, estimates, &free, &mode_opts);
    let mut closed: Vec<Outcome> = Vec::new();
    let mut closest = first.clone();
    for (design, _) in found.iter().take(INITIAL_TRIES) {
        let o = solver::solve(model, ws, design, &[], &free, opts);
        if o.report.converged {
            closed.push(o);
        } else if o.report.residual_norm < closest.report.residual_norm {
            closest = o;
        }
    }
    let distance =
        |d: &Design| (0..d.q.len()).map(|q| modes::difference(model, q, d.q[q], estimates.q[q]).powi(2)).sum::<f64>();
    closed.sort_by(|a, b| distance(&a.design).total_cmp(&distance(&b.design)));
    let count = closed.len();
    match closed.into_iter().next() {
        Some(mut o) => {
            o.report.iterations += first.report.iterations;
            o.report.message = format!(
                "{} from the nearest to the estimates of the {count} closed configuration(s) a search from {} starts found \
                 (Newton steps of the solves, the search's apart): the solve from the estimates did not assemble ({})",
                o.report.message,
                mode_opts.starts.max(1),
                first.report.message
            );
            o
        }
        None => {
            closest.report.message = format!(
                "{}; a search from {} starts found no closed configuration: the closest has ||Phi|| = {:.3e}",
                first.report.message,
                mode_opts.starts.max(1),
                closest.report.residual_norm
            );
            closest
        }
    }
}

/// The design checked at the start: a `resumed` design (a state file's) as it is, 0 iterations
/// when it closes its loops, or the initial assembly from `estimates` ([`initial_assembly`]).
pub fn start(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    resumed: Option<&Design>,
    estimates: &Design,
    opts: &SolveOptions,
) -> Outcome {
    match resumed {
        Some(d) => solver::solve(model, ws, d, &[], &[], opts),
        None => initial_assembly(model, ws, estimates, opts),
    }
}
