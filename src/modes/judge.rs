//! Whether an answer is in the start's assembly mode: a path of small moves that keep the loops
//! closed, from the start to the answer, and the way back to the start's design.

use std::collections::BTreeSet;

use super::{Block, difference, extent};
use crate::kinematics::{Workspace, residual};
use crate::model::{Design, Mechanism};
use crate::params::{self, Field, Param, Unknown};
use crate::solver::Blocks;

/// The loops whose assembly mode `result` changed from `start`'s, block by block (the cut
/// joints of each block in another mode; empty: the same mode everywhere).
///
/// A mode is a connected set of closed configurations, so a block is in the start's mode when
/// a path of small moves, each closing its loops, leads from `start` to `result`. The path is
/// made in two parts: the design moves from `start`'s to `result`'s (the `changes`
/// not in `free`, in steps, each solved by plain Newton from the last configuration, a step
/// accepted only when that solve closes near its guess), then at the new design each block's
/// coordinates step towards `result`'s (a step of at most [`WALK_STEP`], closed again the same
/// way). A block whose walk reaches `result` is in its mode: also near a singular configuration,
/// and also for a loop that moves with its coordinates free (where `result` is one of many
/// closed configurations). A block whose walk stops short (its distance to `result` stops
/// shrinking: another mode, across a region where the loops do not close) is judged again by
/// carrying `result` back to the start's design, and is called changed only
/// when that too ends in another closure than `start`'s: the walk assumes that the distance to
/// `result` shrinks along the start's mode near `result`, which holds for the small moves of a
/// re-assembly and may not for a long way round a mobile loop.
///
/// `Err` says why neither way could compare (the way back did not close).
pub fn changed_loops(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    result: &Design,
    changes: &[params::Change],
    free: &[Param],
    opts: &crate::SolveOptions,
) -> crate::Result<Vec<Vec<String>>> {
    let unknowns = params::unknowns(model, free);
    let blocks: Vec<Vec<usize>> = Blocks::new(model, &unknowns).iter().map(|(cuts, _)| cuts).collect();
    let reached = if free.iter().all(|p| p.field == Field::Q) {
        walk(model, ws, start, result, changes, free, &unknowns, opts)
    } else {
        None
    };
    let open: Vec<usize> = match &reached {
        Some(reached) => (0..blocks.len()).filter(|&b| !reached.contains(&b)).collect(),
        None => (0..blocks.len()).collect(),
    };
    if open.is_empty() {
        return Ok(Vec::new());
    }
    let back = carried_back(model, ws, start, result, changes, free, opts)?;
    Ok(open.into_iter().filter(|&b| back.contains(&b)).map(|b| model.cut_names(&blocks[b])).collect())
}

/// Largest move of a step of the walk of [`changed_loops`]: radians for angles, the mechanism's extent for lengths.
pub const WALK_STEP: f64 = 0.05;

/// The blocks (indices into [`Blocks::new`]'s of `free`) that a path of small closing moves
/// leads from `start` to `result` (see [`changed_loops`]); `None` when the start's closure
/// could not be carried to the new design (the path ends, a fold of the start's mode).
#[allow(clippy::too_many_arguments)]
fn walk(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    result: &Design,
    changes: &[params::Change],
    free: &[Param],
    unknowns: &[Unknown],
    opts: &crate::SolveOptions,
) -> Option<Vec<usize>> {
    let plain = crate::SolveOptions { continuation: false, max_iterations: 30, ..opts.clone() };
    let extent = extent(start);
    let scale = |q: usize| if model.angles[q] { 1.0 } else { extent };
    let blocks: Vec<Vec<usize>> = Blocks::new(model, unknowns)
        .iter()
        .map(|(_, u)| u.iter().map(|&k| params::coordinate_index(model, &unknowns[k])).collect())
        .collect();
    // The largest move of one block's coordinates between two configurations (scaled).
    let apart = |a: &Design, b: &Design, qs: &[usize]| {
        qs.iter().map(|&q| (difference(model, q, a.q[q], b.q[q]) / scale(q)).powi(2)).sum::<f64>().sqrt()
    };
    let held: Vec<&params::Change> = changes.iter().filter(|c| !free.contains(&c.param)).collect();
    let from: Vec<params::Value> = held.iter().map(|c| params::get(model, start, c.param)).collect();
    // The design from `start`'s to `result`'s.
    let mut x = start.clone();
    let (mut t, mut dt) = (0.0, 0.125);
    while t < 1.0 {
        let next = if t + dt >= 1.0 { 1.0 } else { t + dt };
        let mut guess = x.clone();
        for (c, a) in held.iter().zip(&from) {
            if next == 1.0 {
                params::set(model, &mut guess, c.param, &c.value);
            } else {
                params::set_between(model, &mut guess, c.param, a, &c.value, next);
            }
        }
        let o = crate::solver::solve(model, ws, &guess, &[], free, &plain);
        if o.report.converged && blocks.iter().all(|qs| apart(&o.design, &guess, qs) <= 2.0 * WALK_STEP) {
            (x, t) = (o.design, next);
            dt = (2.0 * dt).min(0.125);
        } else if dt > 1.0 / 4096.0 {
            dt /= 2.0;
        } else {
            return None;
        }
    }
    // At the new design, each block's coordinates towards `result`'s; the coordinates of no
    // block move no loop, and go there at once.
    let in_block: BTreeSet<usize> = blocks.iter().flatten().copied().collect();
    for u in unknowns {
        let q = params::coordinate_index(model, u);
        if !in_block.contains(&q) {
            x.q[q] = result.q[q];
        }
    }
    let mut best: Vec<f64> = blocks.iter().map(|qs| apart(&x, result, qs)).collect();
    let mut stale = vec![0usize; blocks.len()];
    let mut h = WALK_STEP;
    for _ in 0..10_000 {
        let active: Vec<usize> = (0..blocks.len()).filter(|&b| best[b] > 1e-12 && stale[b] < 20).collect();
        if active.is_empty() {
            break;
        }
        let mut guess = x.clone();
        for &b in &active {
            let f = if best[b] <= h { 1.0 } else { h / best[b] };
            for &q in &blocks[b] {
                guess.q[q] += f * difference(model, q, result.q[q], x.q[q]);
            }
        }
        let o = crate::solver::solve(model, ws, &guess, &[], free, &plain);
        if !(o.report.converged && blocks.iter().all(|qs| apart(&o.design, &guess, qs) <= 2.0 * h)) {
            h /= 2.0;
            if h < 1e-6 {
                break;
            }
            continue;
        }
        x = o.design;
        h = (2.0 * h).min(WALK_STEP);
        for &b in &active {
            let d = apart(&x, result, &blocks[b]);
            if d < best[b] * (1.0 - 1e-3) {
                (best[b], stale[b]) = (d, 0);
            } else {
                stale[b] += 1;
            }
        }
    }
    // Reached: the same closure as `result`'s (idle spins apart), as the modes tell them.
    let cuts = Blocks::new(model, unknowns).iter().map(|(cuts, _)| cuts).collect::<Vec<_>>();
    Some(
        (0..cuts.len())
            .filter(|&b| !closes_otherwise(model, &mut ws.kinematics, &cuts[b], &x, result, extent))
            .collect(),
    )
}

/// The blocks (indices into [`Blocks::new`]'s of `free`) in which `result`, carried back to
/// `start`'s design by the continuation (the changes not in `free` moved back, the free
/// parameters solved), closes otherwise than `start` does, compared by the configuration itself
/// ([`LoopModes`]'s identity: joint points and axes, idle spins apart). `Err` says why the way
/// back did not close.
fn carried_back(
    model: &Mechanism,
    ws: &mut crate::SolverWorkspace,
    start: &Design,
    result: &Design,
    changes: &[params::Change],
    free: &[Param],
    opts: &crate::SolveOptions,
) -> crate::Result<Vec<usize>> {
    let back: Vec<params::Change> = changes
        .iter()
        .filter(|c| !free.contains(&c.param))
        .map(|c| params::Change { param: c.param, value: params::get(model, start, c.param) })
        .collect();
    let home = crate::solver::solve(model, ws, result, &back, free, opts);
    if !home.report.converged {
        let r = home.report;
        return Err(crate::Error::NotCarriedBack {
            iterations: r.iterations,
            residual_norm: r.residual_norm,
            message: r.message,
        });
    }
    let unknowns = params::unknowns(model, free);
    let extent = extent(start);
    let cuts = Blocks::new(model, &unknowns).iter().map(|(cuts, _)| cuts).collect::<Vec<_>>();
    Ok((0..cuts.len())
        .filter(|&b| closes_otherwise(model, &mut ws.kinematics, &cuts[b], start, &home.design, extent))
        .collect())
}

/// Whether the loops of `cuts` close otherwise in `a` than in `b`: their signatures
/// ([`LoopModes`]'s identity: joint points over `extent` and axes, idle spins apart) differ by
/// more than 1e-6.
fn closes_otherwise(
    model: &Mechanism,
    ws: &mut Workspace,
    cuts: &[usize],
    a: &Design,
    b: &Design,
    extent: f64,
) -> bool {
    let block = Block::of_loops(model, cuts, Vec::new());
    residual(model, a, ws);
    let x = block.identity(ws, extent);
    residual(model, b, ws);
    let y = block.identity(ws, extent);
    x.iter().zip(&y).any(|(x, y)| (x - y).abs() > 1e-6)
}

/// What [`changed_loops`] found, for people: whether a loop is in another mode (`None`: the
/// modes could not be compared) and a note naming those loops, `after` ending its sentence
/// (" than the held design", or ": why").
pub fn mode_note(loops: &crate::Result<Vec<Vec<String>>>, after: &str) -> (Option<bool>, Option<String>) {
    match loops {
        Ok(loops) if loops.is_empty() => (Some(false), None),
        Ok(loops) => {
            let names: Vec<String> = loops.iter().map(|l| l.join(", ")).collect();
            (
                Some(true),
                Some(format!("the loop(s) closed by {} are in another assembly mode{after}", names.join("; "))),
            )
        }
        Err(why) => (None, Some(format!("the assembly mode could not be compared: {why}"))),
    }
}

/// The design changes (attachment vectors and joint frames, not coordinates) that make `from`
/// into `to`: what [`changed_loops`] carries back when two designs are compared.
pub fn design_changes(model: &Mechanism, from: &Design, to: &Design) -> Vec<params::Change> {
    let fields = [Field::SParent, Field::SChild, Field::FrameParent, Field::FrameChild];
    (0..model.joints.len())
        .flat_map(|joint| fields.iter().map(move |&field| Param { joint, field }))
        .filter(|&p| params::get(model, from, p) != params::get(model, to, p))
        .map(|p| params::Change { param: p, value: params::get(model, to, p) })
        .collect()
}
