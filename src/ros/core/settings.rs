//! The node's parameters: their names, values, ranges and defaults, and the solver options they
//! make.

use std::time::Duration;

use crate::solver::{self, SolveOptions};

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
