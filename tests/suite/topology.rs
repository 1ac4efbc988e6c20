//! Graph building and the validation of mechanism files.

use reassembly::model::MechanismFile;
use reassembly::{Error, Mechanism};

use super::common::joint;

fn file(joints: Vec<reassembly::model::JointFile>, bodies: &[&str]) -> MechanismFile {
    MechanismFile {
        name: "t".into(),
        ground: "ground".into(),
        bodies: bodies.iter().map(|s| s.to_string()).collect(),
        joints,
    }
}

fn model_error(f: MechanismFile) -> String {
    match Mechanism::from_file(f) {
        Err(Error::Model(m)) => m.to_string(),
        other => panic!("expected a model error, got {other:?}"),
    }
}

#[test]
fn fourbar_topology() {
    let m = super::common::fourbar();
    assert_eq!(m.cuts.len(), 1);
    let c = &m.cuts[0];
    assert_eq!(m.joints[c.joint].name, "S23");
    assert_eq!(m.bodies[c.junction], "ground");
    let names = |v: &[usize]| v.iter().map(|&k| m.joints[k].name.as_str()).collect::<Vec<_>>();
    assert_eq!(names(&c.parent_chain), ["R41", "U12"]);
    assert_eq!(names(&c.child_chain), ["R43"]);
    assert_eq!(m.nq, 4);
    assert_eq!(m.nrows, 3);
}

#[test]
fn unmarked_loop_gets_a_cut_preferring_spherical_then_universal_then_revolute() {
    let bodies = ["ground", "a", "b", "c"];
    let base = || {
        vec![
            joint("R1", "revolute", "ground", "a"),
            joint("U", "universal", "a", "b"),
            joint("R2", "revolute", "ground", "c"),
        ]
    };
    let mut j = base();
    j.push(joint("S", "spherical", "b", "c"));
    let m = Mechanism::from_file(file(j, &bodies)).unwrap();
    assert_eq!(m.joints[m.cuts[0].joint].name, "S");
    assert!(m.joints[m.cuts[0].joint].auto_cut);
    assert!(m.warnings.iter().any(|w| w.contains("S cut automatically")));

    // Tree joints point away from the ground, so of U (a->b) and R3 (c->b) one is cut.
    let mut j = base();
    j.push(joint("R3", "revolute", "c", "b"));
    let m = Mechanism::from_file(file(j, &bodies)).unwrap();
    assert_eq!(m.joints[m.cuts[0].joint].name, "U", "universal before revolute");
    let mut j = vec![joint("Ua", "universal", "ground", "a"), joint("Ub", "universal", "ground", "b")];
    j.push(joint("Rab", "revolute", "a", "b"));
    let m = Mechanism::from_file(file(j, &["ground", "a", "b"])).unwrap();
    assert_eq!(m.joints[m.cuts[0].joint].name, "Ub", "universal before revolute");

    // Two loops sharing a body, nothing marked: both get cut.
    let mut j = base();
    j.push(joint("S", "spherical", "b", "c"));
    j.push(joint("S2", "spherical", "ground", "b"));
    let m = Mechanism::from_file(file(j, &bodies)).unwrap();
    let mut cut: Vec<_> = m.cuts.iter().map(|c| m.joints[c.joint].name.as_str()).collect();
    cut.sort();
    assert_eq!(cut, ["S", "S2"]);
}

#[test]
fn validation_errors() {
    let ok = || vec![joint("R1", "revolute", "ground", "a")];
    let cases: Vec<(MechanismFile, &str)> = vec![
        (file(ok(), &["ground", "a", "a"]), "duplicate body"),
        (
            file(
                vec![joint("R1", "revolute", "ground", "a"), joint("R1", "revolute", "a", "b")],
                &["ground", "a", "b"],
            ),
            "duplicate joint",
        ),
        (file(vec![joint("R1", "revolute", "ground", "zz")], &["ground", "a"]), "unknown body"),
        (file(vec![joint("R1", "hinge", "ground", "a")], &["ground", "a"]), "unknown type"),
        (file(ok(), &["ground", "a", "lonely"]), "not connected"),
        (file(vec![joint("R1", "revolute", "ground", "ground")], &["ground"]), "same body"),
        (file(vec![], &[]), "ground"),
    ];
    for (f, want) in cases {
        let e = model_error(f);
        assert!(e.contains(want), "'{e}' should mention '{want}'");
    }
    // A joint's name is what `--set JOINT.FIELD=V,..` and `--free` lists are split at.
    for name in ["", "  ", "R.1", "R,1", "R=1"] {
        let e = model_error(file(vec![joint(name, "revolute", "ground", "a")], &["ground", "a"]));
        assert_eq!(e, format!("joint name '{name}' must be non-empty without '.', ',' or '='"));
    }
    assert!(Mechanism::from_file(file(vec![joint("R-1_b", "revolute", "ground", "a")], &["ground", "a"])).is_ok());
    let mut bad = vec![joint("U1", "universal", "ground", "a")];
    bad[0].coordinate_names = Some(vec!["only_one".into()]);
    assert_eq!(model_error(file(bad.clone(), &["ground", "a"])), "joint U1: coordinate_names needs 2 names, not 1");
    bad[0].coordinate_names = Some(vec!["yaw".into(), "pitch".into()]);
    let m = Mechanism::from_file(file(bad, &["ground", "a"])).unwrap();
    assert_eq!(m.joints[0].coordinate_names, ["yaw", "pitch"]);
    let mut bad = ok();
    bad[0].s_parent = Some(vec![1.0, 2.0]);
    assert!(model_error(file(bad.clone(), &["ground", "a"])).contains("3 values"));
    // What a caller acts on is in the variant: the joint, the field, the counts.
    use reassembly::model::ModelError;
    let values = ModelError::Values { joint: "R1".into(), field: "s_parent", given: 2 };
    assert_eq!(Mechanism::from_file(file(bad, &["ground", "a"])).unwrap_err(), Error::Model(values));
    let mut bad = vec![joint("U1", "universal", "ground", "a")];
    bad[0].q = Some(vec![0.0]);
    let coordinates =
        ModelError::Coordinates { joint: "U1".into(), kind: reassembly::model::JointKind::Universal, given: 1 };
    assert_eq!(Mechanism::from_file(file(bad, &["ground", "a"])).unwrap_err(), Error::Model(coordinates));
    let mut bad = ok();
    bad[0].frame_child =
        Some(reassembly::model::Frame::Matrix(vec![vec![1.0, 0.0, 0.0], vec![0.0, 1.0, 0.0], vec![0.0, 0.0, -1.0]]));
    match Mechanism::from_file(file(bad, &["ground", "a"])).unwrap_err() {
        Error::Model(ModelError::Rotation { joint, field: "frame_child", error }) => {
            assert_eq!((joint.as_str(), error.to_string().contains("determinant")), ("R1", true))
        }
        other => panic!("{other:?}"),
    }
    let mut bad = ok();
    bad[0].s_parent = Some(vec![1.0, f64::NAN, 0.0]);
    assert!(model_error(file(bad, &["ground", "a"])).contains("non-finite"));
    let mut bad = ok();
    bad[0].q = Some(vec![0.0, 1.0]);
    assert!(model_error(file(bad, &["ground", "a"])).contains("1 coordinates"));
    let mut bad = ok();
    bad[0].frame_parent =
        Some(reassembly::model::Frame::Matrix(vec![vec![1.0, 0.0, 0.0], vec![0.0, 2.0, 0.0], vec![0.0, 0.0, 1.0]]));
    assert!(model_error(file(bad, &["ground", "a"])).contains("nearest rotation"));
    let mut bad = ok();
    bad[0].frame_parent = Some(reassembly::model::Frame::Euler(vec![0.5, 0.0, 0.0, 0.0]));
    assert!(model_error(file(bad, &["ground", "a"])).contains("unit norm"));
}

#[test]
fn yaml_errors_are_one_line_and_unknown_keys_are_refused() {
    for text in ["bodies: [", "name: x\n", "{}", "- 1\n- 2", "name: x\nground: g\nbodies: [g]\njoints: []\nextra: 1\n"]
    {
        match Mechanism::from_yaml(text) {
            Err(Error::Parse(m)) => assert!(!m.contains('\n'), "{m}"),
            other => panic!("{text:?}: {other:?}"),
        }
    }
    let typo = reassembly::SPATIAL_FOURBAR_YAML.replace("s_parent: [2, 0, 0]", "s_parnet: [2, 0, 0]");
    assert!(matches!(Mechanism::from_yaml(&typo), Err(Error::Parse(m)) if m.contains("s_parnet")));
}

#[test]
fn file_round_trip_keeps_the_design() {
    let m = super::common::fourbar();
    let yaml = reassembly::model::file::to_yaml(&m.to_file(&m.nominal)).unwrap();
    let m2 = Mechanism::from_yaml(&yaml).unwrap();
    assert_eq!(m2.nominal.q.len(), m.nominal.q.len());
    for (a, b) in m.nominal.q.iter().zip(&m2.nominal.q) {
        assert!((a - b).abs() < 1e-14);
    }
    for (a, b) in m.nominal.joints.iter().zip(&m2.nominal.joints) {
        assert!((a.frame_parent - b.frame_parent).norm() < 1e-14);
        assert!((a.s_parent - b.s_parent).norm() == 0.0);
    }
}

/// The size limits: a file of `MAX_BODIES` bodies or `MAX_JOINTS` joints is read (and refused
/// for what else it is: bodies no joint connects, joints on no body), one more of either is
/// refused as too large before anything else is read.
#[test]
fn files_beyond_the_size_limits_are_refused_at_one_past_each() {
    use reassembly::model::{MAX_BODIES, MAX_JOINTS, ModelError};
    let build = |bodies: usize, joints: usize| {
        let bodies: Vec<String> = (0..bodies).map(|k| format!("b{k}")).collect();
        let joints = (0..joints).map(|k| joint(&format!("j{k}"), "revolute", "nowhere", "b1")).collect();
        Mechanism::from_file(MechanismFile { name: "large".into(), ground: "b0".into(), bodies, joints }).unwrap_err()
    };
    let too_large = |bodies, joints| Error::Model(ModelError::TooLarge { bodies, joints });
    assert_eq!(build(MAX_BODIES + 1, 1), too_large(MAX_BODIES + 1, 1));
    assert_eq!(build(2, MAX_JOINTS + 1), too_large(2, MAX_JOINTS + 1));
    for (bodies, joints) in [(MAX_BODIES, 1), (2, MAX_JOINTS)] {
        let e = build(bodies, joints);
        assert!(!matches!(e, Error::Model(ModelError::TooLarge { .. })) && e.to_string().contains("nowhere"), "{e}");
    }
}

/// A frame matrix is three rows of three entries: ragged rows are refused even when they hold
/// nine entries in all (the identity's, here), and so are two rows.
#[test]
fn a_frame_matrix_of_ragged_rows_is_refused() {
    use reassembly::model::Frame;
    for rows in [
        vec![vec![1.0, 0.0, 0.0, 0.0], vec![1.0, 0.0], vec![0.0, 0.0, 1.0]],
        vec![vec![1.0, 0.0, 0.0], vec![0.0, 1.0, 0.0]],
    ] {
        let mut j = joint("R1", "revolute", "ground", "a");
        j.frame_parent = Some(Frame::Matrix(rows.clone()));
        let e = model_error(file(vec![j], &["ground", "a"]));
        assert!(e.contains("3 rows of 3 entries"), "{rows:?}: {e}");
    }
}

/// The size cap of a mechanism file's text: the four-bar's file padded with a comment to
/// exactly `MAX_FILE_BYTES` is read; one byte more is refused before it is parsed.
#[test]
fn a_mechanism_text_of_the_size_cap_is_read_and_one_byte_more_refused() {
    let limit = reassembly::model::file::MAX_FILE_BYTES;
    let text = reassembly::SPATIAL_FOURBAR_YAML;
    let padded = |n: usize| format!("{text}\n#{}", "x".repeat(n - text.len() - 2));
    let at_cap = padded(limit);
    assert_eq!(at_cap.len(), limit);
    assert!(Mechanism::from_yaml(&at_cap).is_ok());
    let e = Mechanism::from_yaml(&padded(limit + 1)).unwrap_err().to_string();
    assert!(e.contains(&format!("larger than {limit} bytes")), "{e}");
}
