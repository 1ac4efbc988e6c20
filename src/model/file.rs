//! The mechanism file (YAML): the schema other tools read and write, and its conversion into a
//! validated [`Mechanism`](super::Mechanism).

use serde::{Deserialize, Serialize};

/// The file as written. Unknown keys are refused so that a misspelt key is not silently ignored.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MechanismFile {
    /// The mechanism's name.
    pub name: String,
    /// The base body; its frame is the global frame.
    pub ground: String,
    /// The body names.
    pub bodies: Vec<String>,
    /// The joints, tree and cut.
    pub joints: Vec<JointFile>,
}

/// A joint as the file gives it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointFile {
    /// Its name (unique).
    pub name: String,
    /// fixed | revolute | prismatic | cylindrical | universal | spherical
    #[serde(rename = "type")]
    pub kind: String,
    /// Body i.
    pub parent: String,
    /// Body j.
    pub child: String,
    /// s'_ij: the joint origin on the parent, in the parent body frame (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub s_parent: Option<Vec<f64>>,
    /// s'_ji: the joint origin on the child, in the child body frame (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub s_child: Option<Vec<f64>>,
    /// C_ij: 3x3 rows or 4 Euler parameters (default identity).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_parent: Option<Frame>,
    /// C_ji: 3x3 rows or 4 Euler parameters (default identity).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_child: Option<Frame>,
    /// Initial estimates of the joint coordinates, radians / lengths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q: Option<Vec<f64>>,
    /// Initial estimates with the angles in degrees (lengths as they are).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_deg: Option<Vec<f64>>,
    /// Cut this joint to open its loop.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub cut: bool,
    /// Names of the coordinates in sensor_msgs/JointState (default: the joint name for one
    /// coordinate, `<joint>_1`, `<joint>_2`, ... for more).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coordinate_names: Option<Vec<String>>,
}

impl JointFile {
    /// A joint with everything else at its default (zero attachments, identity frames, no
    /// estimates, not cut).
    pub fn new(name: impl Into<String>, kind: &str, parent: &str, child: &str) -> JointFile {
        JointFile {
            name: name.into(),
            kind: kind.into(),
            parent: parent.into(),
            child: child.into(),
            s_parent: None,
            s_child: None,
            frame_parent: None,
            frame_child: None,
            q: None,
            q_deg: None,
            cut: false,
            coordinate_names: None,
        }
    }
}

/// A joint frame in the file: a rotation matrix or Euler parameters.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Frame {
    /// Three rows of three entries.
    Matrix(Vec<Vec<f64>>),
    /// Four Euler parameters (e0, e1, e2, e3), e0 the cosine of half the angle.
    Euler(Vec<f64>),
}

impl Frame {
    /// The entries as a flat list: 9 row-major entries or 4 Euler parameters.
    pub(crate) fn values(&self) -> Result<Vec<f64>, String> {
        match self {
            Frame::Euler(v) => Ok(v.clone()),
            Frame::Matrix(rows) => {
                if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
                    return Err("a frame matrix must have 3 rows of 3 entries".into());
                }
                Ok(rows.iter().flatten().copied().collect())
            }
        }
    }
}

/// Largest mechanism file accepted, in bytes.
pub const MAX_FILE_BYTES: usize = 64 << 20;

/// The text of the file at `path`, refused before it is read when it is larger than
/// [`MAX_FILE_BYTES`] (by its size, and for files whose size is not known, such as pipes and
/// devices, by reading at most one byte more than the cap). The error is the I/O error, or the
/// size, without the path (the caller names the file).
pub fn read_bounded(path: &std::path::Path) -> std::io::Result<String> {
    use std::io::Read;
    let file = std::fs::File::open(path)?;
    let too_large =
        || std::io::Error::new(std::io::ErrorKind::InvalidData, format!("file is larger than {MAX_FILE_BYTES} bytes"));
    let known = file.metadata().map(|m| m.is_file().then_some(m.len())).unwrap_or(None);
    if known.is_some_and(|n| n > MAX_FILE_BYTES as u64) {
        return Err(too_large());
    }
    let mut bytes = Vec::with_capacity(known.map_or(0, |n| n as usize));
    file.take(MAX_FILE_BYTES as u64 + 1).read_to_end(&mut bytes)?;
    if bytes.len() > MAX_FILE_BYTES {
        return Err(too_large());
    }
    String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// A mechanism file's text read into the schema.
pub fn parse(text: &str) -> crate::Result<MechanismFile> {
    parse_as(text).map_err(crate::Error::Parse)
}

/// A YAML document of the schema's kind `T` (the mechanism file, a URDF's loop-closure file).
pub(crate) fn parse_as<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, String> {
    if text.len() > MAX_FILE_BYTES {
        return Err(format!("file is larger than {MAX_FILE_BYTES} bytes"));
    }
    // The parser's default budget (250 000 nodes, 1 000 000 events) refuses the 10 000-loop
    // mechanisms `reassembly generate` writes. The size cap above bounds the work instead: no
    // input has more nodes than bytes, nor more events than twice its bytes (every event but a
    // collection's end takes a byte, and no collection ends without having started). The alias
    // and anchor limits, which guard against expansion bombs, stay as they are.
    let mut budget = serde_saphyr::Budget::default();
    budget.max_nodes = budget.max_nodes.max(text.len());
    budget.max_events = budget.max_events.max(2 * text.len());
    let mut options = serde_saphyr::Options::default();
    options.budget = Some(budget);
    serde_saphyr::from_str_with_options(text, options).map_err(|e| one_line(&e.to_string()))
}

/// The YAML text of a mechanism file (what `reassembly export --format yaml` writes).
pub fn to_yaml(file: &MechanismFile) -> crate::Result<String> {
    serde_saphyr::to_string(file).map_err(|e| crate::Error::Request(one_line(&e.to_string())))
}

/// Error messages end up on one stderr line or one ROS string.
pub fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
