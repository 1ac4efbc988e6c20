//! The node's behaviour without DDS: a request in, a response and what to publish out. The node
//! (`node.rs`) only moves messages between this and the ROS graph, so every behaviour is tested
//! offline by driving this type.

use std::path::PathBuf;
use std::time::Duration;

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

/// A parameter value as ROS carries it (the subset the node's parameters use).
#[derive(Clone, Debug, PartialEq)]
pub enum ParamValue {
    /// `bool`.
    Bool(bool),
    /// `integer`.
    Integer(i64),
    /// `double`.
    Double(f64),
    /// `string`.
    String(String),
    /// `string_array`.
    StringArray(Vec<String>),
    /// Any other type (arrays, bytes, not set): refused by every parameter of the node.
    Other,
}

impl ParamValue {
    fn as_f64(&self) -> Option<f64> {
        match self {
            ParamValue::Double(v) => Some(*v),
            ParamValue::Integer(v) => Some(*v as f64),
            _ => None,
        }
    }
}

/// The node's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// `solver.tolerance`: residual norm counted as assembled.
    pub tolerance: f64,
    /// `solver.max_iterations`.
    pub max_iterations: i64,
    /// `solver.timeout`: wall-clock limit of one solve, seconds.
    pub timeout: f64,
    /// `publish_rate`: joint_states and /tf per second (0: only after changes).
    pub publish_rate: f64,
    /// `frame_prefix`: put before every frame id in /tf and headers.
    pub frame_prefix: String,
    /// `read_only`: refuse every change of the held design (reassemble without dry_run, drive,
    /// reset); dry runs, analyses and reads are served. Fixed at start-up.
    pub read_only: bool,
    /// `publish_tf`: publish /tf (false when robot_state_publisher publishes it from
    /// joint_states, so that no frame has two parents).
    pub publish_tf: bool,
    /// `actuated`: the measured coordinates read from `joint_states_in` (names as on
    /// joint_states); empty: every coordinate an input message names. Fixed at start-up.
    pub actuated: Vec<String>,
    /// `joint_states_in.qos`: `sensor_data` (best effort, depth 5: matches every publisher) or
    /// `reliable` (depth 10). Fixed at start-up.
    pub joint_states_in_qos: String,
}

impl Default for Settings {
    fn default() -> Self {
        let o = SolveOptions::default();
        Settings {
            tolerance: o.tolerance,
            max_iterations: o.max_iterations as i64,
            timeout: 1.0,
            publish_rate: 10.0,
            frame_prefix: String::new(),
            read_only: false,
            publish_tf: true,
            actuated: Vec::new(),
            joint_states_in_qos: QOS_SENSOR_DATA.into(),
        }
    }
}

/// Why a change is refused by a node started with `read_only`.
pub const READ_ONLY_REFUSAL: &str =
    "the node is read-only (parameter read_only): only dry runs, analyses and reads are served";

/// `joint_states_in.qos` values.
pub const QOS_SENSOR_DATA: &str = "sensor_data";
/// `joint_states_in.qos` for reliable delivery.
pub const QOS_RELIABLE: &str = "reliable";

/// A resumed design must close its loops to this residual norm.
pub const RESUME_TOLERANCE: f64 = 1e-6;

/// Highest `publish_rate` accepted, Hz.
pub const MAX_PUBLISH_RATE: f64 = 1000.0;

impl Settings {
    /// The parameters' names, as declared.
    pub const NAMES: [&'static str; 9] = [
        "solver.tolerance",
        "solver.max_iterations",
        "solver.timeout",
        "publish_rate",
        "frame_prefix",
        "read_only",
        "publish_tf",
        "actuated",
        "joint_states_in.qos",
    ];

    /// The parameters a running node cannot change (they decide what it refuses, or the
    /// endpoints it made at start-up).
    pub const FIXED: [&'static str; 3] = ["read_only", "actuated", "joint_states_in.qos"];

    /// The parameters and their values, for declaring them.
    pub fn values(&self) -> Vec<(&'static str, ParamValue)> {
        vec![
            ("solver.tolerance", ParamValue::Double(self.tolerance)),
            ("solver.max_iterations", ParamValue::Integer(self.max_iterations)),
            ("solver.timeout", ParamValue::Double(self.timeout)),
            ("publish_rate", ParamValue::Double(self.publish_rate)),
            ("frame_prefix", ParamValue::String(self.frame_prefix.clone())),
            ("read_only", ParamValue::Bool(self.read_only)),
            ("publish_tf", ParamValue::Bool(self.publish_tf)),
            ("actuated", ParamValue::StringArray(self.actuated.clone())),
            ("joint_states_in.qos", ParamValue::String(self.joint_states_in_qos.clone())),
        ]
    }

    /// Sets one parameter, or says why not (and changes nothing).
    pub fn set(&mut self, name: &str, value: &ParamValue) -> Result<(), String> {
        let number = |lo: f64, hi: f64, open_lo: bool| -> Result<f64, String> {
            let v = value.as_f64().ok_or_else(|| format!("{name} must be a number"))?;
            let ok = v.is_finite() && (if open_lo { v > lo } else { v >= lo }) && v <= hi;
            if !ok {
                let lo_s = if open_lo { format!("> {lo}") } else { format!(">= {lo}") };
                return Err(format!("{name} must be {lo_s} and <= {hi}, not {v}"));
            }
            Ok(v)
        };
        match name {
            "solver.tolerance" | "solver.timeout" | "solver.max_iterations" => {
                let mut s = self.clone();
                match name {
                    "solver.tolerance" => {
                        s.tolerance = value.as_f64().ok_or_else(|| format!("{name} must be a number"))?
                    }
                    "solver.timeout" => s.timeout = value.as_f64().ok_or_else(|| format!("{name} must be a number"))?,
                    _ => {
                        let ParamValue::Integer(n) = value else { return Err(format!("{name} must be an integer")) };
                        s.max_iterations = *n;
                    }
                }
                s.solve_options().map_err(|e| format!("solver.{e}"))?;
                *self = s;
            }
            "publish_rate" => self.publish_rate = number(0.0, MAX_PUBLISH_RATE, false)?,
            "frame_prefix" => {
                let ParamValue::String(s) = value else { return Err(format!("{name} must be a string")) };
                if s.chars().any(|c| c.is_whitespace() || c.is_control()) {
                    return Err(format!("{name} must not contain white space"));
                }
                self.frame_prefix = s.clone();
            }
            "read_only" => {
                let ParamValue::Bool(b) = value else { return Err(format!("{name} must be a boolean")) };
                self.read_only = *b;
            }
            "publish_tf" => {
                let ParamValue::Bool(b) = value else { return Err(format!("{name} must be a boolean")) };
                self.publish_tf = *b;
            }
            "actuated" => {
                let ParamValue::StringArray(names) = value else {
                    return Err(format!("{name} must be a list of strings"));
                };
                for (k, n) in names.iter().enumerate() {
                    if n.trim().is_empty() {
                        return Err(format!("{name} must not contain an empty name"));
                    }
                    if names[..k].contains(n) {
                        return Err(format!("{name} names '{n}' twice"));
                    }
                }
                self.actuated = names.clone();
            }
            "joint_states_in.qos" => {
                let ParamValue::String(q) = value else { return Err(format!("{name} must be a string")) };
                if q != QOS_SENSOR_DATA && q != QOS_RELIABLE {
                    return Err(format!("{name} must be '{QOS_SENSOR_DATA}' or '{QOS_RELIABLE}', not '{q}'"));
                }
                self.joint_states_in_qos = q.clone();
            }
            _ => return Err(format!("unknown parameter '{name}'")),
        }
        Ok(())
    }

    /// The solver options of these settings, checked as every solve's options are
    /// ([`SolveOptions::validated`]).
    pub fn solve_options(&self) -> Result<SolveOptions, solver::OptionError> {
        let timeout = match Duration::try_from_secs_f64(self.timeout) {
            // A positive timeout below the clock's resolution is its shortest.
            Ok(t) if t.is_zero() && self.timeout > 0.0 => Duration::from_nanos(1),
            // And one above the limit is above it, however little (not rounded onto it).
            Ok(_) if self.timeout > solver::MAX_TIMEOUT.as_secs_f64() => Duration::MAX,
            Ok(t) => t,
            Err(_) if self.timeout > 0.0 => Duration::MAX,
            Err(_) => Duration::ZERO,
        };
        SolveOptions {
            tolerance: self.tolerance,
            max_iterations: usize::try_from(self.max_iterations).unwrap_or(0),
            timeout: Some(timeout),
            ..SolveOptions::default()
        }
        .validated()
        .map_err(|mut e| {
            // The value as set, not as converted.
            e.value = match e.option {
                "timeout" => self.timeout,
                "max_iterations" => self.max_iterations as f64,
                _ => e.value,
            };
            e
        })
    }

    /// Would `set` accept this? (For the parameter server's validator.)
    pub fn validate(&self, name: &str, value: &ParamValue) -> Result<(), String> {
        self.clone().set(name, value)
    }
}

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

    /// Everything to publish for the held design.
    pub fn outputs(&mut self, stamp: Time) -> Outputs {
        Outputs {
            joint_state: Some(self.joint_state_of(&self.design, stamp)),
            design: Some(self.design_msg()),
            tf: self.settings.publish_tf.then(|| self.tf(stamp)),
            markers: Some(self.markers(stamp)),
            robot_description: self.description(&self.design).and_then(Result::ok),
        }
    }

    /// visualization_msgs/MarkerArray of the held design, in the ground body's frame: one
    /// LINE_LIST (every body drawn as lines between the joint points on it), one SPHERE_LIST (the
    /// joints) and a TEXT_VIEW_FACING label a joint. Sizes follow the mechanism's extent.
    pub fn markers(&mut self, stamp: Time) -> MarkerArray {
        let layer = crate::render::layer(&self.model, &mut self.ws.kinematics, &self.design, "");
        let point = |p: &nalgebra::Vector3<f64>| Point { x: p.x, y: p.y, z: p.z };
        // The held design is assembled: both ends of every joint coincide.
        let extent = layer.bounds().map_or(0.0, |(lo, hi)| (hi - lo).max());
        let extent = if extent > 0.0 { extent } else { 1.0 };
        let header = Header { stamp, frame_id: self.frame(self.model.ground) };
        let identity = Pose { position: Point::default(), orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } };
        let base = |ns: &str, id: i32, kind: i32, size: f64, color: ColorRgba| Marker {
            header: header.clone(),
            ns: ns.to_string(),
            id,
            kind,
            action: marker::ADD,
            pose: identity,
            scale: Vector3 { x: size, y: size, z: size },
            color,
            ..Default::default()
        };
        let mut lines =
            base("links", 0, marker::LINE_LIST, extent / 120.0, ColorRgba { r: 0.75, g: 0.22, b: 0.17, a: 1.0 });
        for outline in layer.outlines() {
            for segment in outline.windows(2) {
                lines.points.extend([point(segment[0]), point(segment[1])]);
            }
        }
        let mut spheres =
            base("joints", 0, marker::SPHERE_LIST, extent / 25.0, ColorRgba { r: 0.14, g: 0.44, b: 0.64, a: 1.0 });
        spheres.points = layer.joints.iter().map(|(_, p, _)| point(p)).collect();
        let mut markers = vec![lines, spheres];
        for (k, (name, p, _)) in layer.joints.iter().enumerate() {
            let mut label = base(
                "labels",
                k as i32,
                marker::TEXT_VIEW_FACING,
                extent / 20.0,
                ColorRgba { r: 0.1, g: 0.1, b: 0.1, a: 1.0 },
            );
            label.pose.position = point(p);
            label.text = name.clone();
            markers.push(label);
        }
        MarkerArray { markers }
    }

    /// joint_states for the periodic publication: the held design's configuration, or the last
    /// one completed from `joint_states_in`.
    pub fn joint_state(&self, stamp: Time) -> JointState {
        self.joint_state_of(&self.tracked, stamp)
    }

    /// `joint_states_in`: completes a measured joint state with every passive coordinate, by a
    /// solve from the last completed configuration (so in its assembly mode) with the measured
    /// coordinates held at the input's positions. With velocities in the input, the passive
    /// velocities are `-J_p+ J_a qdot_a` (the solver's constraint Jacobian at the completed
    /// configuration). The output has every joint coordinate and the input's stamp. A joint
    /// measured in part keeps its other coordinates (velocity 0). The held design never changes
    /// here; an input that is refused or does not assemble gives an error, counted in
    /// [`NodeCore::completions`].
    pub fn complete(&mut self, input: &JointState) -> Result<JointState, String> {
        let result = self.try_complete(input);
        let c = &mut self.completions;
        match &result {
            Ok(_) => c.completed += 1,
            Err(e) => {
                c.failed += 1;
                c.last_failure = Some(e.clone());
            }
        }
        result
    }

    fn try_complete(&mut self, input: &JointState) -> Result<JointState, String> {
        let n = input.name.len();
        if input.position.len() != n {
            return Err(format!("{n} names but {} positions", input.position.len()));
        }
        if !input.velocity.is_empty() && input.velocity.len() != n {
            return Err(format!("{n} names but {} velocities", input.velocity.len()));
        }
        // (index in the input, joint, component) of each measured coordinate.
        let mut measured: Vec<(usize, usize, usize)> = Vec::new();
        if self.settings.actuated.is_empty() {
            for (i, name) in input.name.iter().enumerate() {
                let (k, c) = coordinate(&self.model, name).ok_or_else(|| format!("unknown coordinate '{name}'"))?;
                measured.push((i, k, c));
            }
        } else {
            for name in &self.settings.actuated {
                let i = input
                    .name
                    .iter()
                    .position(|x| x == name)
                    .ok_or_else(|| format!("the input has no actuated coordinate '{name}'"))?;
                let (k, c) = coordinate(&self.model, name).ok_or_else(|| format!("unknown coordinate '{name}'"))?;
                measured.push((i, k, c));
            }
        }
        for &(i, k, c) in &measured {
            if measured.iter().filter(|m| (m.1, m.2) == (k, c)).count() > 1 {
                return Err(format!("coordinate '{}' given twice", input.name[i]));
            }
            let finite = input.position[i].is_finite() && input.velocity.get(i).is_none_or(|v| v.is_finite());
            if !finite {
                return Err(format!("coordinate '{}': not a finite value", input.name[i]));
            }
        }
        let changes = crate::reassemble::hold_coordinates(
            &self.model,
            &self.tracked,
            measured.iter().map(|&(i, k, c)| (k, c, input.position[i])),
        );
        let held: Vec<crate::params::Param> = changes.iter().map(|c| c.param).collect();
        let free = crate::params::free_params(&self.model, &[], &held).map_err(|e| e.to_string())?;
        let opts = options(&self.settings);
        let o = solver::solve(&self.model, &mut self.ws, &self.tracked, &changes, &free, &opts);
        let r = &o.report;
        self.completions.last_residual = Some(r.residual_norm);
        self.completions.worst_cut = r
            .cut_residuals
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(c, v)| (self.model.joints[self.model.cuts[c].joint].name.clone(), *v));
        if !r.converged {
            return Err(r.message.clone());
        }
        self.tracked = o.design;
        let mut out = self.joint_state_of(&self.tracked, input.header.stamp);
        if !input.velocity.is_empty() {
            out.velocity = self.velocities(&measured, &input.velocity, &free, &opts);
        }
        Ok(out)
    }

    /// Every coordinate's velocity at the tracked configuration (joint_states order): the
    /// measured ones from `qdot`, the `free` ones `-J_p+ J_a qdot_a`, the others 0.
    fn velocities(
        &mut self,
        measured: &[(usize, usize, usize)],
        qdot: &[f64],
        free: &[crate::params::Param],
        opts: &SolveOptions,
    ) -> Vec<f64> {
        use crate::params::{Field, Unknown};
        let actuated: Vec<Unknown> =
            measured.iter().map(|&(_, joint, component)| Unknown { joint, field: Field::Q, component }).collect();
        let passive = crate::params::unknowns(&self.model, free);
        crate::kinematics::residual(&self.model, &self.tracked, &mut self.ws.kinematics);
        crate::kinematics::jacobian(&self.model, &mut self.ws.kinematics, &actuated);
        let qa = nalgebra::DVector::from_iterator(measured.len(), measured.iter().map(|m| qdot[m.0]));
        let rhs = &self.ws.kinematics.jacobian * qa;
        crate::kinematics::jacobian(&self.model, &mut self.ws.kinematics, &passive);
        let qp = solver::min_norm_solve(&self.ws.kinematics.jacobian, &rhs, opts.rank_tolerance);
        let mut v = vec![0.0; self.model.nq];
        for (&(i, k, c), _) in measured.iter().zip(0..) {
            v[self.model.joints[k].q_offset + c] = qdot[i];
        }
        for (u, x) in passive.iter().zip(qp.iter()) {
            v[self.model.joints[u.joint].q_offset + u.component] = *x;
        }
        self.model
            .joints
            .iter()
            .filter(|j| !j.cut)
            .flat_map(|j| (0..j.nq()).map(move |c| j.q_offset + c))
            .map(|at| v[at])
            .collect()
    }

    /// /diagnostics: the completions since the last call (`period` seconds ago) and the held
    /// design's residual and mobility.
    pub fn diagnostics(&mut self, stamp: Time, period: f64) -> DiagnosticArray {
        if self.held_mobility.is_none() {
            let free = crate::params::group(&self.model, "q").unwrap_or_default();
            let m = (self.model.nq <= crate::analysis::MOBILITY_MAX_UNKNOWNS).then(|| {
                let m = crate::analysis::mobility(
                    &self.model,
                    &mut self.ws.kinematics,
                    &self.design,
                    &free,
                    SolveOptions::default().rank_tolerance,
                );
                (m.dof, m.redundant)
            });
            self.held_mobility = Some(m);
        }
        let c = &mut self.completions;
        let (done, failed) = (c.completed - c.reported.0, c.failed - c.reported.1);
        c.reported = (c.completed, c.failed);
        let rate = |n: u64| if period > 0.0 { n as f64 / period } else { 0.0 };
        let (level, message) = match (done, failed) {
            (0, 0) => (level::OK, "no joint_states_in input".to_string()),
            (_, 0) => (level::OK, format!("{:.1} joint states completed per second", rate(done))),
            _ => (level::WARN, format!("{failed} of {} inputs not completed", done + failed)),
        };
        let kv = |key: &str, value: String| KeyValue { key: key.into(), value };
        let mut values = vec![
            kv("completed per second", format!("{:.1}", rate(done))),
            kv("failed per second", format!("{:.1}", rate(failed))),
            kv("completed", c.completed.to_string()),
            kv("failed", c.failed.to_string()),
            kv("last residual", c.last_residual.map_or_else(String::new, |r| format!("{r:.3e}"))),
            kv("worst cut joint", c.worst_cut.as_ref().map_or_else(String::new, |w| w.0.clone())),
            kv("worst cut residual", c.worst_cut.as_ref().map_or_else(String::new, |w| format!("{:.3e}", w.1))),
            kv("last failure", c.last_failure.clone().unwrap_or_default()),
            kv("held design residual", format!("{:.3e}", self.residual_norm)),
        ];
        let (dof, redundant) = match self.held_mobility.flatten() {
            Some((d, r)) => (d.to_string(), r.to_string()),
            None => (String::new(), String::new()),
        };
        values.push(kv("degrees of freedom", dof));
        values.push(kv("redundant equations", redundant));
        let status = DiagnosticStatus {
            level,
            name: format!("reassembly: {}", self.model.name),
            message,
            hardware_id: self.model.name.clone(),
            values,
        };
        DiagnosticArray { header: Header { stamp, frame_id: String::new() }, status: vec![status] }
    }

    fn frame(&self, body: usize) -> String {
        format!("{}{}", self.settings.frame_prefix, self.model.bodies[body])
    }

    /// Every tree joint coordinate: the joint name for one coordinate, `<joint>_1`, ... for more
    /// (or the file's coordinate_names).
    pub fn joint_state_of(&self, design: &Design, stamp: Time) -> JointState {
        let mut js =
            JointState { header: Header { stamp, frame_id: self.frame(self.model.ground) }, ..Default::default() };
        for (k, j) in self.model.joints.iter().enumerate() {
            if j.cut {
                continue;
            }
            js.name.extend(j.coordinate_names.iter().cloned());
            js.position.extend_from_slice(self.model.q_of(design, k));
        }
        js
    }

    /// Each joint's design as the `design` topic carries it (attachment vectors, frames as quaternions).
    pub fn joint_designs(&self, design: &Design) -> Vec<JointDesign> {
        let quat = |m: &nalgebra::Matrix3<f64>| {
            let e = euler_from_matrix(m);
            Quaternion { x: e[1], y: e[2], z: e[3], w: e[0] }
        };
        let v3 = |v: &nalgebra::Vector3<f64>| Vector3 { x: v.x, y: v.y, z: v.z };
        self.model
            .joints
            .iter()
            .zip(&design.joints)
            .enumerate()
            .map(|(k, (j, p))| JointDesign {
                name: j.name.clone(),
                kind: j.kind.name().into(),
                q: self.model.q_of(design, k).to_vec(),
                s_parent: v3(&p.s_parent),
                s_child: v3(&p.s_child),
                frame_parent: quat(&p.frame_parent),
                frame_child: quat(&p.frame_child),
                cut: j.cut,
            })
            .collect()
    }

    /// The held design, stamped when it was accepted.
    pub fn design_msg(&self) -> MechanismDesign {
        MechanismDesign {
            header: Header { stamp: self.accepted_at, frame_id: self.frame(self.model.ground) },
            joints: self.joint_designs(&self.design),
            residual_norm: self.residual_norm,
            mechanism: self.model.name.clone(),
        }
    }

    /// Every body's pose in the ground body's frame, at the configuration joint_states reports.
    pub fn tf(&mut self, stamp: Time) -> TfMessage {
        crate::kinematics::residual(&self.model, &self.tracked, &mut self.ws.kinematics);
        let parent = self.frame(self.model.ground);
        let transforms = (0..self.model.bodies.len())
            .filter(|&b| b != self.model.ground)
            .map(|b| {
                let (r, a) = (self.ws.kinematics.body_pos[b], self.ws.kinematics.body_rot[b]);
                let e = euler_from_matrix(&a);
                TransformStamped {
                    header: Header { stamp, frame_id: parent.clone() },
                    child_frame_id: self.frame(b),
                    transform: Transform {
                        translation: Vector3 { x: r.x, y: r.y, z: r.z },
                        rotation: Quaternion { x: e[1], y: e[2], z: e[3], w: e[0] },
                    },
                }
            })
            .collect();
        TfMessage { transforms }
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
