//! Rust mirrors of the ROS 2 messages the node speaks: its own interface package (msg/, named
//! `reassembly_interfaces`) and the standard ones it uses. Field for field and in order, as CDR
//! needs; a test parses msg/*.msg and msg/srv/*.srv and compares them with these types.
//! No DDS here: the core and its tests use these types without a ROS graph.
//!
//! The fields are documented where they are defined, in msg/ and in the standard messages'
//! definitions: each type here is that definition written in Rust, name for name.
#![allow(missing_docs)]

use serde::{Deserialize, Serialize};

/// builtin_interfaces/Time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_nanos(n: i64) -> Time {
        Time { sec: n.div_euclid(1_000_000_000) as i32, nanosec: n.rem_euclid(1_000_000_000) as u32 }
    }
}

/// std_msgs/Header.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// geometry_msgs/Vector3.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// geometry_msgs/Quaternion (x, y, z, w: ROS order; Euler parameters are [w, x, y, z]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

/// geometry_msgs/Transform.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// geometry_msgs/TransformStamped.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

/// tf2_msgs/TFMessage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

/// sensor_msgs/JointState.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// reassembly_interfaces/DesignChange.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DesignChange {
    pub parameter: String,
    pub value: Vec<f64>,
}

/// reassembly_interfaces/JointDesign.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointDesign {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    pub q: Vec<f64>,
    pub s_parent: Vector3,
    pub s_child: Vector3,
    pub frame_parent: Quaternion,
    pub frame_child: Quaternion,
    pub cut: bool,
}

/// reassembly_interfaces/MechanismDesign.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MechanismDesign {
    pub header: Header,
    pub joints: Vec<JointDesign>,
    pub residual_norm: f64,
    pub mechanism: String,
}

/// reassembly_interfaces/srv/Reassemble request, and reassembly_interfaces/DesignRequest
/// (the same fields).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReassembleRequest {
    pub changes: Vec<DesignChange>,
    pub free: Vec<String>,
    pub tolerance: f64,
    pub max_iterations: u32,
    pub dry_run: bool,
    pub timeout: f64,
    /// 0: the held design's assembly mode; K: mode K of the held design, kept.
    pub mode: u32,
}

/// The `status` constants of the Reassemble response.
pub mod status {
    pub const CONVERGED: u8 = 0;
    pub const NOT_CONVERGED: u8 = 1;
    pub const INVALID_REQUEST: u8 = 2;
    pub const TIMED_OUT: u8 = 3;
    pub const STORAGE_ERROR: u8 = 4;
}

/// reassembly_interfaces/srv/Reassemble response, and reassembly_interfaces/ReassembleResult
/// (the same fields).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReassembleResponse {
    pub success: bool,
    pub status: u8,
    pub message: String,
    pub iterations: u32,
    pub residual_norm: f64,
    pub joint_state: JointState,
    pub design: Vec<JointDesign>,
    pub cut_joints: Vec<String>,
    pub cut_residuals: Vec<f64>,
    pub mode_changed: bool,
    pub mode_note: String,
    pub nearest_feasible: Vec<DesignChange>,
}

/// std_msgs/String (`robot_description`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    pub data: String,
}

/// A request with no fields (GetDesign, std_srvs/Trigger): the C generators add this member,
/// so it is on the wire.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Empty {
    pub structure_needs_at_least_one_member: u8,
}

/// reassembly_interfaces/srv/GetDesign response.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GetDesignResponse {
    pub design: MechanismDesign,
    pub joint_state: JointState,
}

/// std_srvs/srv/Trigger response.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerResponse {
    pub success: bool,
    pub message: String,
}

/// reassembly_interfaces/Sensitivity.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Sensitivity {
    pub parameter: String,
    pub unknowns: Vec<String>,
    pub columns: u32,
    pub values: Vec<f64>,
}

/// reassembly_interfaces/srv/Analyze request.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AnalyzeRequest {
    pub free: Vec<String>,
    pub sensitivity: Vec<String>,
}

/// reassembly_interfaces/srv/Analyze response.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AnalyzeResponse {
    pub success: bool,
    pub message: String,
    pub equations: u32,
    pub unknowns: u32,
    pub rank: u32,
    pub dof: u32,
    pub redundant: u32,
    pub idle: Vec<String>,
    pub dof_without_idle: u32,
    pub smallest_singular_value: f64,
    pub largest_singular_value: f64,
    pub smallest_nonzero_singular_value: f64,
    pub mode_changed: bool,
    pub mode_note: String,
    pub sensitivities: Vec<Sensitivity>,
}

/// geometry_msgs/Point.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// geometry_msgs/Pose.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// std_msgs/ColorRGBA.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRgba {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

/// builtin_interfaces/Duration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DurationMsg {
    pub sec: i32,
    pub nanosec: u32,
}

/// sensor_msgs/CompressedImage (a Marker's texture; unused here, but on the wire).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// visualization_msgs/UVCoordinate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UvCoordinate {
    pub u: f32,
    pub v: f32,
}

/// visualization_msgs/MeshFile.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// visualization_msgs/Marker (Jazzy).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub kind: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRgba,
    pub lifetime: DurationMsg,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRgba>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UvCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

/// The `type` and `action` constants of visualization_msgs/Marker this node uses.
pub mod marker {
    pub const SPHERE_LIST: i32 = 7;
    pub const LINE_LIST: i32 = 5;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const ADD: i32 = 0;
}

/// visualization_msgs/MarkerArray.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

/// diagnostic_msgs/KeyValue.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

/// The `level` constants of diagnostic_msgs/DiagnosticStatus.
pub mod level {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
}

/// diagnostic_msgs/DiagnosticStatus.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

/// diagnostic_msgs/DiagnosticArray (`/diagnostics`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

/// rosgraph_msgs/Clock (`/clock`, read with `use_sim_time`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}
