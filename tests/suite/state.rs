//! The state file: exact round trip, refusal of damaged or foreign files, the node core writing
//! it before applying a change, and the CLI reading and writing the same file.

use reassembly::ros::msg::{DesignChange, ReassembleRequest, Time, status};
use reassembly::ros::{NodeCore, Settings};
use reassembly::{Error, state};

use super::common::{Scratch, fourbar};

fn change(y: f64) -> ReassembleRequest {
    ReassembleRequest {
        changes: vec![DesignChange { parameter: "S23.s_parent".into(), value: vec![0.0, y, 0.0] }],
        ..Default::default()
    }
}

#[test]
fn round_trip_is_exact() {
    let m = fourbar();
    let mut c = NodeCore::new(m.clone(), Settings::default(), Time::default()).unwrap();
    c.reassemble(&change(-10.0), Time::default());
    let text = state::to_text(&m, c.design());
    assert_eq!(&state::from_text(&m, &text).unwrap(), c.design(), "bit for bit");
}

#[test]
fn damaged_or_foreign_files_are_refused() {
    let m = fourbar();
    let text = state::to_text(&m, &m.nominal);
    let io = |r: reassembly::Result<_>| match r {
        Err(Error::Io(e)) => e,
        other => panic!("expected a refusal, got {other:?}"),
    };
    assert!(io(state::from_text(&m, &text[..text.len() / 2])).contains("corrupt"));
    assert!(io(state::from_text(&m, "")).contains("corrupt"));
    let tampered = text.replacen("-12.2", "-12.3", 1);
    assert_ne!(tampered, text);
    assert!(io(state::from_text(&m, &tampered)).contains("checksum"));
    let other = reassembly::Mechanism::from_file(super::common::two_loop()).unwrap();
    assert!(io(state::from_text(&other, &text)).contains("another mechanism"));
    let renamed =
        reassembly::Mechanism::from_yaml(&reassembly::SPATIAL_FOURBAR_YAML.replace("name: U12", "name: U99")).unwrap();
    assert!(io(state::from_text(&renamed, &text)).contains("another mechanism"));
    // Written with a frame that is no rotation (the checksum matches): refused, however close.
    for scale in [1.01, 1.0 + 1e-6] {
        let mut d = m.nominal.clone();
        d.joints[0].frame_parent *= scale;
        let e = io(state::from_text(&m, &state::to_text(&m, &d)));
        assert_eq!(e, "state file: joint R41: a frame is not a rotation");
    }
}

#[test]
fn a_missing_file_is_no_state_and_an_unreadable_one_an_error() {
    let dir = Scratch::new();
    let m = fourbar();
    assert_eq!(state::load(&m, &dir.join("none.json")).unwrap(), None);
    // A folder where the file should be: the error says which and why.
    match state::load(&m, dir.path()) {
        Err(Error::Io(e)) => assert!(e.starts_with(&format!("state file {}: ", dir.path().display())), "{e}"),
        other => panic!("expected an error, got {other:?}"),
    }
}

#[test]
fn the_core_writes_before_it_applies_and_resumes() {
    let dir = Scratch::new();
    let path = dir.join("design.json");
    let m = fourbar();
    let mut c = NodeCore::open(m.clone(), Settings::default(), Time::default(), Some(path.clone())).unwrap();
    let initial = std::fs::read_to_string(&path).expect("the start-up design is written");
    let (r, _) = c.reassemble(&change(-10.0), Time::default());
    assert!(r.success);
    let after = std::fs::read_to_string(&path).unwrap();
    assert_ne!(after, initial);
    assert_eq!(&state::from_text(&m, &after).unwrap(), c.design());
    // Refused, failed and dry-run requests do not touch the file.
    let mut dry = change(-11.0);
    dry.dry_run = true;
    for req in [change(f64::NAN), change(-6.0), dry] {
        c.reassemble(&req, Time::default());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), after);
    }
    // A restart resumes the accepted design.
    let held = c.design().clone();
    drop(c);
    let c2 = NodeCore::open(m.clone(), Settings::default(), Time::default(), Some(path.clone())).unwrap();
    assert_eq!(c2.design(), &held);
    // A corrupt file stops the start, and is left as it is.
    std::fs::write(&path, "{\"format\": ").unwrap();
    let e = NodeCore::open(m, Settings::default(), Time::default(), Some(path.clone())).err().unwrap();
    assert!(e.contains("corrupt"), "{e}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"format\": ");
}

#[test]
fn a_failed_write_refuses_the_change() {
    let dir = Scratch::new();
    let path = dir.join("sub").join("design.json");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let m = fourbar();
    let mut c = NodeCore::open(m, Settings::default(), Time::default(), Some(path.clone())).unwrap();
    let before = c.design().clone();
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    let (r, out) = c.reassemble(&change(-10.0), Time::default());
    assert!(!r.success);
    assert_eq!(r.status, status::STORAGE_ERROR, "{}", r.message);
    assert_eq!(c.design(), &before);
    assert_eq!(out, Default::default());
}

#[test]
fn cli_reads_and_writes_the_node_format() {
    let dir = Scratch::new();
    let path = dir.join("d.json");
    let p = path.to_str().unwrap();
    let bin = env!("CARGO_BIN_EXE_reassembly");
    let run = |args: &[&str]| std::process::Command::new(bin).args(args).output().unwrap();
    let o = run(&["solve", "--set", "S23.s_parent=0,-10,0", "--state-file", p, "--json"]);
    assert!(o.status.success());
    let m = fourbar();
    let d = state::load(&m, &path).unwrap().expect("written");
    assert_eq!(d.joints[3].s_parent.y, -10.0);
    // A bad argument refuses the whole command before anything is solved or written: the file
    // keeps the design above although the change alone would have been saved.
    let before = std::fs::read(&path).unwrap();
    let o =
        run(&["solve", "--set", "S23.s_parent=0,-11,0", "--state-file", p, "--sensitivity", "S23.nothing", "--json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nothing"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&path).unwrap(), before);
    // Resumed: the stored design needs no iteration.
    let o = run(&["solve", "--state-file", p, "--json"]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["initial_assembly"]["iterations"], 0);
    assert_eq!(v["initial_assembly"]["joints"]["S23"]["s_parent"][1], -10.0);
    // The node resumes from what the CLI wrote.
    let c = NodeCore::open(m, Settings::default(), Time::default(), Some(path.clone())).unwrap();
    assert_eq!(c.design(), &d);
    std::fs::write(&path, "garbage").unwrap();
    let o = run(&["solve", "--state-file", p]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("corrupt"));
}

#[test]
fn a_save_leaves_only_the_state_file_and_stale_temporaries_are_removed() {
    let dir = Scratch::new();
    let path = dir.join("design.json");
    let m = fourbar();
    state::save(&m, &m.nominal, &path).unwrap();
    let names = |d: &std::path::Path| {
        let mut v: Vec<String> =
            std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    };
    assert_eq!(names(dir.path()), ["design.json"], "the temporary file was renamed over the state file");
    // What an interrupted save leaves (any process id), beside an unrelated file.
    std::fs::write(dir.join(".design.json.tmp4242"), "partial").unwrap();
    std::fs::write(dir.join("other.json"), "kept").unwrap();
    state::remove_stale_temporaries(&path);
    assert_eq!(names(dir.path()), ["design.json", "other.json"]);
    assert_eq!(state::load(&m, &path).unwrap().as_ref(), Some(&m.nominal));
}
