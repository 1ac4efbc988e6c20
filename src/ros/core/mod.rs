//! The node's behaviour without DDS: a request in, a response and what to publish out. The node
//! (`node.rs`) only moves messages between this and the ROS graph, so every behaviour is tested
//! offline by driving this type.

use std::path::PathBuf;

use crate::model::{Design, Mechanism};
use crate::params::Request;
use crate::rotation::euler_from_matrix;
use crate::solver::{self, SolveOptions, SolverWorkspace};

use super::msg::{
    AnalyzeRequest, AnalyzeResponse, ColorRgba, DesignChange, DiagnosticArray, DiagnosticStatus, GetDesignResponse,
    Header, JointDesign, JointState, KeyValue, Marker, MarkerArray, MechanismDesign, Point, Pose, Quaternion,
    ReassembleRequest, ReassembleResponse, Sensitivity, StringMsg, TfMessage, Time, Transform, TransformStamped,
    TriggerResponse, Vector3, level, marker, status,
};
use crate::import::Source;
use crate::import::export::{Placement, export};

mod completion;
mod publish;
mod settings;

pub use settings::{
    MAX_PUBLISH_RATE, ParamValue, QOS_RELIABLE, QOS_SENSOR_DATA, READ_ONLY_REFUSAL, RESUME_TOLERANCE, Settings,
};

/// What the node publishes after a request.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Outputs {
    /// The joint state to publish on `joint_states`.
    pub joint_state: Option<JointState>,
    /// The design to publish on `design` (latched).
    pub design: Option<MechanismDesign>,
    /// The frames to publish on `tf`.
    pub tf: Option<TfMessage>,
    /// The held design for RViz: links as lines, joints as spheres, joint names.
    pub markers: Option<MarkerArray>,
    /// The held design in the robot description's own format (SDFormat or URDF), for
    /// `robot_description`: a model read from YAML has none.
    pub robot_description: Option<StringMsg>,
}

/// What the completions of `joint_states_in` have done, for /diagnostics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Completions {
    /// Input messages completed, and those that were not (refused or not converged).
    pub completed: u64,
    /// Inputs that were not completed (refused or not converged).
    pub failed: u64,
    /// `||Phi||` of the last solve, and its cut joint of largest residual with that residual.
    pub last_residual: Option<f64>,
    /// The cut joint of largest residual at the last solve, with that residual.
    pub worst_cut: Option<(String, f64)>,
    /// Why the last failed input failed.
    pub last_failure: Option<String>,
    /// The counts at the last diagnostics, for the rates since.
    reported: (u64, u64),
}

/// The mechanism the node holds and the design it has accepted.
pub struct NodeCore {
    model: Mechanism,
    /// The file's design as assembled at start-up: what `reset` returns to, and its residual.
    assembled: Design,
    assembled_residual: f64,
    design: Design,
    residual_norm: f64,
    accepted_at: Time,
    /// The node's parameters, as set.
    pub settings: Settings,
    ws: SolverWorkspace,
    /// Where every accepted design is written (atomically) before it is applied.
    state_file: Option<PathBuf>,
    /// The robot description the model was read from (SDFormat, URDF), written anew for every
    /// accepted design.
    source: Option<Source>,
    /// The configuration joint_states reports: the held design's, then the last one completed
    /// from `joint_states_in` (always with the held design's parameters).
    tracked: Design,
    /// The counts of `joint_states_in`'s completions.
    pub completions: Completions,
    /// The held design's mobility in its joint coordinates (degrees of freedom, redundant
    /// equations), found at the first diagnostics after the design changes; `None` inside when
    /// the mechanism is too large for the dense analysis.
    held_mobility: Option<Option<(usize, usize)>>,
}

impl NodeCore {
    /// Assembles the file's design; refuses a mechanism that does not assemble.
    pub fn new(model: Mechanism, settings: Settings, stamp: Time) -> Result<NodeCore, String> {
        NodeCore::open(model, settings, stamp, None)
    }

    /// As [`NodeCore::new`], with a state file: resumes from it if it exists (refusing one that
    /// is corrupt, of another mechanism, or whose loops do not close), else writes the start-up
    /// design to it.
    pub fn open(
        model: Mechanism,
        settings: Settings,
        stamp: Time,
        state_file: Option<PathBuf>,
    ) -> Result<NodeCore, String> {
        let mut ws = SolverWorkspace::new(&model);
        let opts = settings.solve_options().map_err(|e| format!("parameter solver.{e}"))?;
        let a = crate::reassemble::initial_assembly(&model, &mut ws, &model.nominal, &opts);
        if !a.report.converged {
            return Err(format!("the mechanism does not assemble: {}", a.report.message));
        }
        let resumed = match &state_file {
            Some(p) => {
                crate::state::remove_stale_temporaries(p);
                crate::state::load(&model, p).map_err(|e| e.to_string())?
            }
            None => None,
        };
        let (design, residual_norm) = match resumed {
            Some(d) => {
                crate::kinematics::residual(&model, &d, &mut ws.kinematics);
                let r = ws.kinematics.residual.norm();
                if !(r <= RESUME_TOLERANCE) {
                    return Err(format!("state file: its design does not close the loops (||Phi|| = {r:.3e})"));
                }
                log::info!("resumed the design from the state file");
                (d, r)
            }
            None => {
                if let Some(p) = &state_file {
                    crate::state::save(&model, &a.design, p).map_err(|e| e.to_string())?;
                }
                (a.design.clone(), a.report.residual_norm)
            }
        };
        for name in &settings.actuated {
            if coordinate(&model, name).is_none() {
                return Err(format!(
                    "parameter actuated: '{name}' is not a joint coordinate of {} (names as on joint_states)",
                    model.name
                ));
            }
        }
        Ok(NodeCore {
            tracked: design.clone(),
            completions: Completions::default(),
            held_mobility: None,
            assembled_residual: a.report.residual_norm,
            assembled: a.design,
            design,
            residual_norm,
            accepted_at: stamp,
            settings,
            model,
            ws,
            state_file,
            source: None,
        })
    }

    /// Publishes the held design as a robot description in the format `source` was read in
    /// (none for YAML), and accepts only designs that format can state.
    pub fn describe_as(&mut self, source: Source) {
        self.source = match source {
            Source::Yaml => None,
            s => Some(s),
        };
    }

    /// The held design as a robot description (joint coordinates at zero: the joint state
    /// places the links).
    fn description(&self, design: &Design) -> Option<crate::Result<StringMsg>> {
        let s = self.source.as_ref()?;
        Some(export(&self.model, s, design, s.format(), Placement::Reference).map(|e| StringMsg { data: e.text }))
    }

    /// Persists a design about to be accepted (nothing to do without a state file).
    fn persist(&self, design: &Design) -> Result<(), String> {
        match &self.state_file {
            Some(p) => crate::state::save(&self.model, design, p).map_err(|e| e.to_string()),
            None => Ok(()),
        }
    }

    /// Holds `design` from now on.
    fn set_design(&mut self, design: Design) {
        self.tracked = design.clone();
        self.design = design;
        self.held_mobility = None;
    }

    /// The mechanism it holds.
    pub fn model(&self) -> &Mechanism {
        &self.model
    }

    /// The design it has accepted.
    pub fn design(&self) -> &Design {
        &self.design
    }

    /// The Reassemble service (and the ~/design_change topic): solve on a copy; apply only a
    /// converged, non-dry-run result, all at once.
    pub fn reassemble(&mut self, req: &ReassembleRequest, stamp: Time) -> (ReassembleResponse, Outputs) {
        let parsed = match self.validate(req) {
            Ok(p) => p,
            Err(e) => return (self.refusal(&e, stamp), Outputs::default()),
        };
        let (request, opts) = parsed;
        self.answer(
            &request,
            &opts,
            crate::reassemble::ModeChoice::from_number(Some(req.mode as usize)),
            req.dry_run,
            stamp,
        )
    }

    /// A validated request through the library's pipeline ([`crate::reassemble::reassemble`]),
    /// its answer applied unless it is a dry run or did not converge.
    fn answer(
        &mut self,
        request: &Request,
        opts: &SolveOptions,
        choice: crate::reassemble::ModeChoice,
        dry_run: bool,
        stamp: Time,
    ) -> (ReassembleResponse, Outputs) {
        if self.settings.read_only && !dry_run {
            return (self.refusal(READ_ONLY_REFUSAL, stamp), Outputs::default());
        }
        let answer = match crate::reassemble::reassemble(&self.model, &mut self.ws, &self.design, request, choice, opts)
        {
            Ok(a) => a,
            Err(e) => return (self.refusal(&e.to_string(), stamp), Outputs::default()),
        };
        let o = &answer.outcome;
        let mode_changed = answer.mode_changed == Some(true);
        let mode_note = answer.mode_note.clone().unwrap_or_default();
        let nearest_feasible = match &answer.nearest_feasible {
            Some(s) => s
                .moved
                .iter()
                .map(|(p, v)| DesignChange { parameter: p.display(&self.model).to_string(), value: v.numbers() })
                .collect(),
            None => Vec::new(),
        };
        let r = &o.report;
        let (mut success, mut code) = match (r.converged, r.timed_out) {
            (true, _) => (true, status::CONVERGED),
            (false, true) => (false, status::TIMED_OUT),
            (false, false) => (false, status::NOT_CONVERGED),
        };
        let mut message = r.message.clone();
        let mut outputs = Outputs::default();
        if success {
            // A design the robot description cannot state (a URDF child link's frame moved) is
            // refused, dry run or not.
            if let Some(Err(e)) = self.description(&o.design) {
                success = false;
                code = status::INVALID_REQUEST;
                message = format!("{message}; not applied: {e}");
            }
        }
        if success
            && !dry_run
            && let Err(e) = self.persist(&o.design)
        {
            success = false;
            code = status::STORAGE_ERROR;
            message = format!("{message}; not applied: {e}");
        }
        if code == status::STORAGE_ERROR {
            // Refused above: the held design stays.
        } else if success && dry_run {
            message.push_str("; dry run: not applied");
        } else if success {
            self.set_design(o.design.clone());
            self.residual_norm = r.residual_norm;
            self.accepted_at = stamp;
            outputs = self.outputs(stamp);
        } else {
            message.push_str("; the held design is unchanged");
        }
        let resp = ReassembleResponse {
            success,
            status: code,
            message,
            iterations: r.iterations.min(u32::MAX as usize) as u32,
            residual_norm: r.residual_norm,
            joint_state: self.joint_state_of(&o.design, stamp),
            design: self.joint_designs(&o.design),
            cut_joints: self.cut_names(),
            cut_residuals: r.cut_residuals.clone(),
            mode_changed,
            mode_note,
            nearest_feasible,
        };
        (resp, outputs)
    }

    fn cut_names(&self) -> Vec<String> {
        self.model.cuts.iter().map(|c| self.model.joints[c.joint].name.clone()).collect()
    }

    /// The answer to an invalid request: the held design, unchanged.
    fn refusal(&self, why: &str, stamp: Time) -> ReassembleResponse {
        ReassembleResponse {
            success: false,
            status: status::INVALID_REQUEST,
            message: format!("invalid request: {why}"),
            iterations: 0,
            residual_norm: self.residual_norm,
            joint_state: self.joint_state_of(&self.design, stamp),
            design: self.joint_designs(&self.design),
            ..Default::default()
        }
    }

    fn validate(&self, req: &ReassembleRequest) -> Result<(Request, SolveOptions), String> {
        let changes: Vec<(String, Vec<f64>)> =
            req.changes.iter().map(|DesignChange { parameter, value }| (parameter.clone(), value.clone())).collect();
        let request = Request::parse(&self.model, &changes, &req.free).map_err(|e| e.to_string())?;
        // A request's 0 stands for the node's setting; the others are checked as every solve's
        // options are, and a request may shorten the node's timeout, not lengthen it.
        let mut asked = self.settings.clone();
        if req.tolerance != 0.0 {
            asked.tolerance = req.tolerance;
        }
        if req.max_iterations != 0 {
            asked.max_iterations = i64::from(req.max_iterations);
        }
        if req.timeout != 0.0 {
            asked.timeout = req.timeout;
        }
        let mut opts = asked.solve_options().map_err(|e| format!("{e} (0: the node's setting)"))?;
        opts.timeout = opts.timeout.min(options(&self.settings).timeout);
        Ok((request, opts))
    }

    /// The ~/drive topic: hold the coordinates named in `input` (sensor_msgs/JointState names, as
    /// published on joint_states) at its positions and solve the passive ones, as a Reassemble
    /// request with free q. A joint given only in part keeps its other coordinates as they are.
    pub fn drive(&mut self, input: &JointState, stamp: Time) -> (ReassembleResponse, Outputs) {
        match self.drive_request(input) {
            Ok(request) => {
                self.answer(&request, &options(&self.settings), crate::reassemble::ModeChoice::Any, false, stamp)
            }
            Err(e) => (self.refusal(&format!("drive: {e}"), stamp), Outputs::default()),
        }
    }

    /// The request of a ~/drive input: its coordinates held, every other joint coordinate free.
    fn drive_request(&self, input: &JointState) -> Result<Request, String> {
        if input.name.len() != input.position.len() {
            return Err(format!("{} names but {} positions", input.name.len(), input.position.len()));
        }
        let mut held = Vec::with_capacity(input.name.len());
        for (name, &value) in input.name.iter().zip(&input.position) {
            let (k, i) = coordinate(&self.model, name).ok_or_else(|| format!("unknown coordinate '{name}'"))?;
            if !value.is_finite() {
                return Err(
                    crate::Error::NotFinite { parameter: format!("{}.q", self.model.joints[k].name) }.to_string()
                );
            }
            held.push((k, i, value));
        }
        let changes = crate::reassemble::hold_coordinates(&self.model, &self.design, held);
        let params: Vec<crate::params::Param> = changes.iter().map(|c| c.param).collect();
        let free = crate::params::free_params(&self.model, &["q".to_string()], &params).map_err(|e| e.to_string())?;
        Ok(Request { changes, free, warnings: Vec::new() })
    }

    /// The ~/analyze service: mobility and sensitivities at the held design. Changes nothing.
    pub fn analyze(&mut self, req: &AnalyzeRequest) -> AnalyzeResponse {
        let refuse = |message: String| AnalyzeResponse { success: false, message, ..Default::default() };
        let free = match Request::parse(&self.model, &[], &req.free) {
            Ok(r) => r.free,
            Err(e) => return refuse(format!("refused: {e}")),
        };
        let mut of = Vec::with_capacity(req.sensitivity.len());
        for name in &req.sensitivity {
            match crate::params::Param::parse(&self.model, name.trim()) {
                Ok(p) => of.push((name.trim().to_string(), p)),
                Err(e) => return refuse(format!("refused: sensitivity: {e}")),
            }
        }
        let n: usize = free.iter().map(|p| p.dim(&self.model)).sum();
        if n > crate::analysis::MOBILITY_MAX_UNKNOWNS || req.sensitivity.len() > crate::analysis::MOBILITY_MAX_UNKNOWNS
        {
            return refuse(format!(
                "refused: the analysis is dense, for at most {} unknowns and parameters ({n} unknowns asked)",
                crate::analysis::MOBILITY_MAX_UNKNOWNS
            ));
        }
        let tol = SolveOptions::default().rank_tolerance;
        let m = crate::analysis::mobility(&self.model, &mut self.ws.kinematics, &self.design, &free, tol);
        let sensitivities = of
            .iter()
            .map(|(name, p)| {
                let (rows, d) =
                    crate::analysis::sensitivity(&self.model, &mut self.ws.kinematics, &self.design, &free, *p, tol);
                Sensitivity {
                    parameter: name.clone(),
                    columns: d.ncols() as u32,
                    values: (0..d.nrows()).flat_map(|r| (0..d.ncols()).map(move |c| (r, c))).map(|rc| d[rc]).collect(),
                    unknowns: rows,
                }
            })
            .collect();
        // The held design's mode against the start-up design's: a path of small closing moves
        // between them, or none.
        let q = crate::params::group(&self.model, "q").unwrap_or_default();
        let back = crate::modes::design_changes(&self.model, &self.assembled, &self.design);
        let loops = crate::modes::changed_loops(
            &self.model,
            &mut self.ws,
            &self.assembled,
            &self.design,
            &back,
            &q,
            &SolveOptions::default(),
        );
        let (mode_changed, mode_note) = start_up_mode(loops);
        AnalyzeResponse {
            mode_changed,
            mode_note,
            success: true,
            message: format!("rank {} of {} equations, {} degrees of freedom", m.rank, m.equations, m.dof),
            equations: m.equations as u32,
            unknowns: m.unknowns as u32,
            rank: m.rank as u32,
            dof: m.dof as u32,
            redundant: m.redundant as u32,
            idle: m.idle,
            dof_without_idle: m.dof_without_idle as u32,
            smallest_singular_value: m.smallest_singular_value,
            largest_singular_value: m.largest_singular_value,
            smallest_nonzero_singular_value: m.smallest_nonzero_singular_value,
            sensitivities,
        }
    }

    /// The GetDesign service.
    pub fn get_design(&mut self, stamp: Time) -> GetDesignResponse {
        GetDesignResponse { design: self.design_msg(), joint_state: self.joint_state_of(&self.design, stamp) }
    }

    /// The ~/reset service (std_srvs/Trigger): back to the file's design as assembled at start.
    pub fn reset(&mut self, stamp: Time) -> (TriggerResponse, Outputs) {
        if self.settings.read_only {
            return (
                TriggerResponse { success: false, message: format!("not reset: {READ_ONLY_REFUSAL}") },
                Outputs::default(),
            );
        }
        if let Err(e) = self.persist(&self.assembled) {
            return (TriggerResponse { success: false, message: format!("not reset: {e}") }, Outputs::default());
        }
        self.set_design(self.assembled.clone());
        self.residual_norm = self.assembled_residual;
        self.accepted_at = stamp;
        (TriggerResponse { success: true, message: "design reset to the mechanism file's".into() }, self.outputs(stamp))
    }
}

/// The tree joint and component of a coordinate named as on joint_states.
fn coordinate(model: &Mechanism, name: &str) -> Option<(usize, usize)> {
    model.joints.iter().enumerate().find_map(|(k, j)| {
        (!j.cut).then(|| j.coordinate_names.iter().position(|n| n == name).map(|i| (k, i))).flatten()
    })
}

/// The solver options of settings that reached the core through [`Settings::set`] (or were
/// checked by [`NodeCore::open`]), so valid.
fn options(s: &Settings) -> SolveOptions {
    s.solve_options().unwrap_or_default()
}

/// Analyze's `mode_changed` and `mode_note` from [`crate::modes::changed_loops`]: which loops of
/// the held design are in another assembly mode than the design assembled at start-up.
fn start_up_mode(loops: crate::Result<Vec<Vec<String>>>) -> (bool, String) {
    let (changed, note) = crate::modes::mode_note(&loops, " than at start-up");
    (changed.unwrap_or(false), note.unwrap_or_default())
}
