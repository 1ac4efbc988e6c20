//! The state file: the held design, written atomically after every accepted change so that a
//! node (or `reassembly solve --state-file`) resumes from it. JSON, with the mechanism's topology
//! and a checksum, so that a file of another mechanism or a damaged one is refused, never
//! silently replaced.
//!
//! A write is a temporary file in the same folder, fsync, rename over the old file, fsync of the
//! folder: a crash at any moment leaves the old file or the new one, never a mix.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::model::{Design, Mechanism};
use crate::{Error, Result};

const FORMAT: &str = "reassembly-state/1";

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateFile {
    format: String,
    mechanism: String,
    /// One line per joint: name, type, parent, child, cut.
    topology: Vec<String>,
    joints: Vec<JointState>,
    /// FNV-1a of the canonical JSON of `topology` and `joints`.
    checksum: String,
}

#[derive(Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct JointState {
    name: String,
    q: Vec<f64>,
    s_parent: [f64; 3],
    s_child: [f64; 3],
    /// Row-major rotation matrices: exact, unlike a round trip through Euler parameters.
    frame_parent: [f64; 9],
    frame_child: [f64; 9],
}

fn topology(model: &Mechanism) -> Vec<String> {
    model
        .joints
        .iter()
        .map(|j| {
            format!(
                "{} {} {} {} {}",
                j.name,
                j.kind.name(),
                model.bodies[j.parent],
                model.bodies[j.child],
                if j.cut { "cut" } else { "tree" }
            )
        })
        .collect()
}

fn checksum(topology: &[String], joints: &[JointState]) -> String {
    let text = serde_json::to_string(&(topology, joints)).unwrap_or_default();
    let mut h: u64 = 0xcbf29ce484222325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

fn rows(m: &Matrix3<f64>) -> [f64; 9] {
    let mut out = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            out[3 * r + c] = m[(r, c)];
        }
    }
    out
}

/// The state file's text for a design.
pub fn to_text(model: &Mechanism, design: &Design) -> String {
    let joints: Vec<JointState> = model
        .joints
        .iter()
        .enumerate()
        .map(|(k, j)| {
            let p = &design.joints[k];
            JointState {
                name: j.name.clone(),
                q: model.q_of(design, k).to_vec(),
                s_parent: p.s_parent.into(),
                s_child: p.s_child.into(),
                frame_parent: rows(&p.frame_parent),
                frame_child: rows(&p.frame_child),
            }
        })
        .collect();
    let topology = topology(model);
    let checksum = checksum(&topology, &joints);
    let f = StateFile { format: FORMAT.into(), mechanism: model.name.clone(), topology, joints, checksum };
    serde_json::to_string_pretty(&f).expect("a design serialises") + "\n"
}

/// Reads a design of `model` from a state file's text.
pub fn from_text(model: &Mechanism, text: &str) -> Result<Design> {
    let bad = |m: String| Error::Io(format!("state file: {m}"));
    let f: StateFile = serde_json::from_str(text).map_err(|e| bad(format!("corrupt ({e})")))?;
    if f.format != FORMAT {
        return Err(bad(format!("format '{}' is not {FORMAT}", f.format)));
    }
    if f.checksum != checksum(&f.topology, &f.joints) {
        return Err(bad("corrupt (checksum does not match)".into()));
    }
    if f.mechanism != model.name || f.topology != topology(model) {
        return Err(bad(format!(
            "it belongs to another mechanism ('{}', {} joints) than '{}' ({} joints)",
            f.mechanism,
            f.topology.len(),
            model.name,
            model.joints.len()
        )));
    }
    let mut design = model.nominal.clone();
    for (k, (j, js)) in model.joints.iter().zip(&f.joints).enumerate() {
        if js.q.len() != j.nq() {
            return Err(bad(format!("joint {}: {} coordinates, the mechanism has {}", j.name, js.q.len(), j.nq())));
        }
        let values = js.q.iter().chain(&js.s_parent).chain(&js.s_child).chain(&js.frame_parent).chain(&js.frame_child);
        if values.into_iter().any(|v| !v.is_finite()) {
            return Err(bad(format!("joint {}: a value is not finite", j.name)));
        }
        design.q[j.q_offset..j.q_offset + j.nq()].copy_from_slice(&js.q);
        let p = &mut design.joints[k];
        p.s_parent = Vector3::from(js.s_parent);
        p.s_child = Vector3::from(js.s_child);
        for (m, v) in [(&mut p.frame_parent, &js.frame_parent), (&mut p.frame_child, &js.frame_child)] {
            let r = Matrix3::from_row_slice(v);
            let (_, d) = crate::rotation::nearest_rotation(&r).map_err(|e| bad(format!("joint {}: {e}", j.name)))?;
            if d > 1e-9 {
                return Err(bad(format!("joint {}: a frame is not a rotation", j.name)));
            }
            *m = r;
        }
    }
    Ok(design)
}

/// Reads the state file at `path`, if there is one.
pub fn load(model: &Mechanism, path: &Path) -> Result<Option<Design>> {
    match crate::model::file::read_bounded(path) {
        Ok(text) => from_text(model, &text).map(Some),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(Error::Io(format!("state file {}: {e}", path.display()))),
    }
}

/// Removes temporary files that an interrupted [`save`] left beside `path` (they are never a
/// valid state: the rename had not happened).
pub fn remove_stale_temporaries(path: &Path) {
    let Some((dir, prefix)) = temporaries(path) else { return };
    if let Ok(entries) = fs::read_dir(dir) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = fs::remove_file(e.path());
            }
        }
    }
}

/// The folder of `path` and the temporary file a [`save`] writes there before the rename: in the
/// state file's own folder, so that the rename is atomic (same file system) and the folder's
/// fsync is the one that makes it durable.
fn temporary_beside(path: &Path) -> Result<(PathBuf, PathBuf)> {
    let (dir, prefix) =
        temporaries(path).ok_or_else(|| Error::Io(format!("state file {}: not a file name", path.display())))?;
    let tmp = dir.join(format!("{prefix}{}", std::process::id()));
    Ok((dir, tmp))
}

/// The folder of `path` and the name prefix of its temporary files (`.NAME.tmp`, a process id
/// after it): one place for [`save`] and [`remove_stale_temporaries`] to agree on. `None` when
/// `path` names no file.
fn temporaries(path: &Path) -> Option<(PathBuf, String)> {
    let name = path.file_name()?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Some((dir, format!(".{}.tmp", name.to_string_lossy())))
}

/// Writes the design atomically: temporary file, fsync, rename, fsync of the folder.
pub fn save(model: &Mechanism, design: &Design, path: &Path) -> Result<()> {
    let io = |what: &str, e: std::io::Error| Error::Io(format!("state file {}: {what}: {e}", path.display()));
    let (dir, tmp) = temporary_beside(path)?;
    let text = to_text(model, design);
    let mut f = fs::File::create(&tmp).map_err(|e| io("create", e))?;
    f.write_all(text.as_bytes()).map_err(|e| io("write", e))?;
    f.sync_all().map_err(|e| io("fsync", e))?;
    drop(f);
    fs::rename(&tmp, path).map_err(|e| {
        let _ = fs::remove_file(&tmp);
        io("rename", e)
    })?;
    fs::File::open(&dir).and_then(|d| d.sync_all()).map_err(|e| io("fsync of the folder", e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_temporary_file_is_in_the_state_files_own_folder() {
        let pid = std::process::id();
        let abs = std::env::temp_dir().join("a").join("design.json");
        let (dir, tmp) = temporary_beside(&abs).unwrap();
        assert_eq!(dir, std::env::temp_dir().join("a"));
        assert_eq!(tmp, std::env::temp_dir().join("a").join(format!(".design.json.tmp{pid}")));
        let (dir, tmp) = temporary_beside(Path::new("sub/design.json")).unwrap();
        assert_eq!((dir.as_path(), tmp), (Path::new("sub"), PathBuf::from(format!("sub/.design.json.tmp{pid}"))));
        let (dir, tmp) = temporary_beside(Path::new("design.json")).unwrap();
        assert_eq!((dir.as_path(), tmp), (Path::new("."), PathBuf::from(format!("./.design.json.tmp{pid}"))));
        assert!(temporary_beside(Path::new("/")).is_err(), "a folder is not a state file");
    }
}
