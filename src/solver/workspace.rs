//! The solver's memory: the unknowns and blocks of a free list, the designs a solve works on,
//! and the workspace that holds them beside the kinematics'.

use nalgebra::DVector;

use super::blocks::{Blocks, Coordinates, Method, Step};
use crate::kinematics::Workspace;
use crate::model::{Design, Mechanism};
use crate::params::{self, Change, Field, Param, Places, Unknown, Value};

/// A changed parameter the solve holds: it moves from `from` to the value of `changes[change]`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Leg {
    pub(super) param: Param,
    pub(super) from: Value,
    pub(super) change: usize,
}

/// The unknowns and blocks of one free list, kept while the free list stays the same.
#[derive(Clone, Debug, Default)]
pub(super) struct Plan {
    free: Vec<Param>,
    pub(super) unknowns: Vec<Unknown>,
    /// Where the unknowns are in a design.
    pub(super) places: Places,
    /// Per joint, a bit per free [`Field`].
    free_fields: Vec<u8>,
    /// Per joint coordinate, whether it is a free angle: the angles whose sines and cosines
    /// change within an iteration.
    pub(super) turning: Vec<bool>,
    blocks: Blocks,
}

impl Plan {
    pub(super) fn is_free(&self, p: Param) -> bool {
        self.varies(p.joint, p.field)
    }

    pub(super) fn varies(&self, joint: usize, field: Field) -> bool {
        self.free_fields[joint] & (1 << field as u8) != 0
    }
}

/// Everything a solve writes: the kinematics' [`Workspace`] (poses, residual, Jacobian) that
/// its evaluations use, and the solver's own memory. Kept between solves, so that a solve
/// allocates nothing once the workspace has solved for the same free parameters (a new one has,
/// for the joint coordinates).
#[derive(Clone, Debug)]
pub struct SolverWorkspace {
    /// The evaluations' memory: after a solve, the residual and poses of the design it returned.
    pub kinematics: Workspace,
    pub(super) scratch: Scratch,
}

impl SolverWorkspace {
    /// The workspace for `model`: every buffer sized once.
    pub fn new(model: &Mechanism) -> SolverWorkspace {
        SolverWorkspace { kinematics: Workspace::new(model), scratch: Scratch::for_joint_coordinates(model) }
    }
}

/// The solver's memory in a [`SolverWorkspace`]: the plan of the last free list and the
/// designs and vectors an iteration works in.
#[derive(Clone, Debug, Default)]
pub(super) struct Scratch {
    pub(super) plan: Plan,
    planned: bool,
    pub(super) trial: Design,
    pub(super) base: Design,
    /// The plain Newton iteration's (no continuation) design of smallest residual so far.
    pub(super) best: Design,
    pub(super) phi0: DVector<f64>,
    pub(super) path: Vec<Leg>,
    dx: Vec<f64>,
    /// What forward kinematics skips at the design of the iteration under way (see
    /// `kinematics::visit_skips`): the parameters it holds do not change within it.
    pub(super) skips: Vec<u8>,
}

impl Scratch {
    /// Ready for solves that move the joint coordinates (the default free list).
    fn for_joint_coordinates(model: &Mechanism) -> Scratch {
        let mut s = Scratch::default();
        s.prepare(model, &params::group(model, "q").unwrap_or_default());
        s.trial = model.nominal.clone();
        // A request sets each parameter once at most: five fields a joint.
        s.path.reserve(5 * model.joints.len());
        s
    }

    /// One step of the prepared free list from the residual in `ws`, applied to `x`. Returns
    /// the largest change of an unknown.
    pub(super) fn step(&mut self, model: &Mechanism, ws: &Workspace, x: &mut Design, method: Method) -> f64 {
        let Scratch { plan, dx, .. } = self;
        if plan.blocks.coordinates {
            return plan.blocks.solve(model, ws, method, Coordinates(&mut x.q));
        }
        plan.blocks.solve(model, ws, method, Step(dx));
        plan.places.apply(x, dx)
    }

    /// A chord step ([`Blocks::chord`]) applied to `x`, or `None` (and `x` as it was) when a
    /// block has no factor. Returns the largest change of an unknown.
    pub(super) fn chord_step(&mut self, model: &Mechanism, ws: &Workspace, x: &mut Design) -> Option<f64> {
        let Scratch { plan, dx, .. } = self;
        if plan.blocks.coordinates {
            return plan.blocks.chord(model, ws, Coordinates(&mut x.q));
        }
        plan.blocks.chord(model, ws, Step(dx))?;
        Some(plan.places.apply(x, dx))
    }

    /// [`Scratch::prepare`] for `free`, and the continuation's path of `changes` from `design`:
    /// a change of a free parameter is applied to `design` at once (it is only a start for the
    /// solve), a held one becomes a leg from its value in `design`.
    pub(super) fn plan_path(&mut self, model: &Mechanism, design: &mut Design, changes: &[Change], free: &[Param]) {
        self.prepare(model, free);
        self.path.clear();
        for (i, c) in changes.iter().enumerate() {
            if self.plan.is_free(c.param) {
                params::set(model, design, c.param, &c.value);
            } else {
                self.path.push(Leg { param: c.param, from: params::get(model, design, c.param), change: i });
            }
        }
    }

    pub(super) fn prepare(&mut self, model: &Mechanism, free: &[Param]) {
        if self.phi0.len() != model.nrows {
            self.phi0 = DVector::zeros(model.nrows);
        }
        self.skips.resize(model.visits.len(), 0);
        for d in [&mut self.base, &mut self.trial, &mut self.best] {
            if d.q.len() != model.nq {
                // `Places::copy` into it writes the coordinates by index when they are all it
                // copies (otherwise it clones the whole design).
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
        // The angles among the coordinates of the tree joints (the visits) that are free.
        for st in &model.visits {
            if plan.varies(st.joint, Field::Q) {
                let at = st.q..st.q + st.kind.nq();
                plan.turning[at.clone()].copy_from_slice(&model.angles[at]);
            }
        }
        self.plan = plan;
        self.planned = true;
    }
}
