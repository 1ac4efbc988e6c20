//! The node's behaviour without DDS: NodeCore driven directly, as the node adapter does.

use reassembly::Mechanism;
use reassembly::ros::msg::{DesignChange, ReassembleRequest, Time, status};
use reassembly::ros::{NodeCore, ParamValue, Settings};

const T0: Time = Time { sec: 100, nanosec: 5 };
const T1: Time = Time { sec: 101, nanosec: 0 };

fn core() -> NodeCore {
    NodeCore::new(super::common::fourbar(), Settings::default(), T0).unwrap()
}

fn req(changes: &[(&str, &[f64])], free: &[&str]) -> ReassembleRequest {
    ReassembleRequest {
        changes: changes.iter().map(|(p, v)| DesignChange { parameter: p.to_string(), value: v.to_vec() }).collect(),
        free: free.iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    }
}

fn deg(js: &reassembly::ros::msg::JointState, name: &str) -> f64 {
    js.position[js.name.iter().position(|n| n == name).unwrap()].to_degrees()
}

#[test]
fn paper_change_is_applied_and_published() {
    let mut c = core();
    let (resp, out) = c.reassemble(&req(&[("S23.s_parent", &[0.0, -10.0, 0.0])], &["q"]), T1);
    assert!(resp.success, "{}", resp.message);
    assert_eq!(resp.status, status::CONVERGED);
    assert_eq!(resp.joint_state.name, ["R41", "U12_1", "U12_2", "R43"]);
    for (n, want) in [("R41", 28.9745), ("U12_1", 142.6831), ("R43", 175.4225)] {
        assert!((deg(&resp.joint_state, n) - want).abs() < 0.005, "{n}");
    }
    let js = out.joint_state.expect("joint_states after an accepted change");
    assert_eq!(js.header.stamp, T1);
    assert_eq!(js, resp.joint_state);
    let d = out.design.expect("the design after an accepted change");
    assert_eq!(d.header.stamp, T1);
    assert_eq!(d.joints[3].s_parent.y, -10.0);
    assert!(d.residual_norm < 1e-10);
    assert!(out.tf.is_some());
    let g = c.get_design(T1);
    assert_eq!(g.design, d);
    assert!(super::common::independent_violation(c.model(), c.design()) < 1e-9);
}

#[test]
fn dry_run_answers_without_changing_anything() {
    let mut c = core();
    let before = c.design().clone();
    let mut r = req(&[("S23.s_parent", &[0.0, -10.0, 0.0])], &[]);
    r.dry_run = true;
    let (resp, out) = c.reassemble(&r, T1);
    assert!(resp.success);
    assert!(resp.message.contains("dry run"));
    assert!((deg(&resp.joint_state, "R41") - 28.9745).abs() < 0.005, "the answer is the solved one");
    assert_eq!(out, Default::default());
    assert_eq!(c.design(), &before);
    assert_eq!(c.get_design(T1).design.header.stamp, T0);
}

#[test]
fn bad_requests_are_refused_and_change_nothing() {
    let mut c = core();
    let before = c.design().clone();
    let held = c.get_design(T0);
    let nan = f64::NAN;
    let mut cases = vec![
        req(&[("S23.s_parent", &[0.0, nan, 0.0])], &[]),
        req(&[("S23.s_parent", &[0.0, f64::INFINITY, 0.0])], &[]),
        req(&[("S99.s_parent", &[0.0, -10.0, 0.0])], &[]),
        req(&[("S23.bogus", &[0.0, -10.0, 0.0])], &[]),
        req(&[("S23.s_parent", &[0.0, -10.0])], &[]),
        req(&[("S23.q", &[0.0])], &[]),
        req(&[("R43.frame_parent", &[2.0, 0.0, 0.0, 0.0])], &[]),
        req(&[("R43.frame_parent", &[0.0, 0.0, 0.0, 0.0])], &[]),
        req(&[("R43.frame_parent", &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0])], &[]),
        req(&[("S23.s_parent", &[0.0, -10.0, 0.0]), ("S23.s_parent", &[0.0, -9.0, 0.0])], &[]),
        req(&[], &["q", "zz"]),
        req(&[], &["R41.frame"]),
    ];
    for (t, m) in [(nan, 0), (-1.0, 0), (0.0, u32::MAX)] {
        let mut r = req(&[], &[]);
        r.tolerance = t;
        r.max_iterations = m;
        cases.push(r);
    }
    let mut r = req(&[], &[]);
    r.timeout = -1.0;
    cases.push(r);
    for r in &cases {
        let (resp, out) = c.reassemble(r, T1);
        assert!(!resp.success, "{r:?}");
        assert_eq!(resp.status, status::INVALID_REQUEST, "{r:?}: {}", resp.message);
        assert!(resp.message.starts_with("invalid request: "), "{}", resp.message);
        assert!(!resp.message.contains('\n'));
        assert_eq!(out, Default::default());
        assert_eq!(c.design(), &before, "bit-identical after {r:?}");
    }
    assert_eq!(c.get_design(T0), held);
}

#[test]
fn impossible_design_and_timeout_leave_the_design_unchanged() {
    let mut c = core();
    let before = c.design().clone();
    let (resp, out) = c.reassemble(&req(&[("S23.s_parent", &[0.0, -6.0, 0.0])], &["q"]), T1);
    assert!(!resp.success);
    assert_eq!(resp.status, status::NOT_CONVERGED);
    assert!(resp.residual_norm > 1.0);
    assert!(resp.message.contains("unchanged"));
    assert_eq!(out, Default::default());
    assert_eq!(c.design(), &before);
    // Where it fails to close, and what to change: the suggested attachment vectors, sent back
    // with the same change, assemble (checked independently).
    assert_eq!(resp.cut_joints, ["S23"]);
    assert!((resp.cut_residuals[0] - resp.residual_norm).abs() < 1e-12);
    assert!(!resp.nearest_feasible.is_empty() && !resp.mode_changed);
    assert!(
        resp.nearest_feasible.iter().all(|d| d.parameter.ends_with(".s_parent") || d.parameter.ends_with(".s_child"))
    );
    let mut fix: Vec<(&str, &[f64])> = vec![("S23.s_parent", &[0.0, -6.0, 0.0])];
    fix.extend(resp.nearest_feasible.iter().map(|d| (d.parameter.as_str(), d.value.as_slice())));
    let (fixed, _) = c.reassemble(&req(&fix, &["q"]), T1);
    assert!(fixed.success, "{}", fixed.message);
    assert!(super::common::independent_violation(c.model(), c.design()) < 1e-9);
    assert!(fixed.nearest_feasible.is_empty() && fixed.cut_residuals[0] < 1e-9);
    c.reset(T1);

    let mut r = req(&[("R43.frame_parent", &[0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0])], &["q"]);
    r.timeout = 1e-9;
    let (resp, _) = c.reassemble(&r, T1);
    assert_eq!(resp.status, status::TIMED_OUT, "{}", resp.message);
    assert!(resp.nearest_feasible.is_empty(), "out of time is the request's budget, not a design to mend");
    assert_eq!(c.design(), &before);

    let mut r = req(&[("R43.frame_parent", &[0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0])], &["q"]);
    r.max_iterations = 2;
    r.dry_run = true;
    let (resp, _) = c.reassemble(&r, T1);
    // Two iterations do not reach it from the held design; the search of the new design's modes
    // does, and says so.
    assert_eq!(resp.status, status::CONVERGED, "{}", resp.message);
    assert!(
        resp.message.contains("assembled from the nearest") && resp.message.contains("after 2 iterations"),
        "{}",
        resp.message
    );
    assert_eq!(c.design(), &before);
}

#[test]
fn reset_returns_to_the_assembled_file_design() {
    let mut c = core();
    let initial = c.design().clone();
    c.reassemble(&req(&[("S23.s_parent", &[0.0, -10.0, 0.0])], &["q", "s"]), T1);
    assert_ne!(c.design(), &initial);
    let (resp, out) = c.reset(T1);
    assert!(resp.success);
    assert_eq!(c.design(), &initial);
    assert!(out.design.is_some() && out.joint_state.is_some() && out.tf.is_some());
}

#[test]
fn tf_is_every_body_in_the_ground_frame_with_the_prefix() {
    let mut c = core();
    c.settings.set("frame_prefix", &ParamValue::String("robot/".into())).unwrap();
    let tf = c.tf(T1);
    let frames: Vec<_> = tf.transforms.iter().map(|t| t.child_frame_id.as_str()).collect();
    assert_eq!(frames, ["robot/crank", "robot/coupler", "robot/rocker"]);
    assert!(tf.transforms.iter().all(|t| t.header.frame_id == "robot/ground" && t.header.stamp == T1));
    // The rocker's origin is the R43 joint origin, s'43 = [-4, -8.5, 0] on the ground.
    let r = tf.transforms[2].transform.translation;
    assert_eq!((r.x, r.y, r.z), (-4.0, -8.5, 0.0));
    // Its rotation is C43 Rz(q4): the rotation of the quaternion maps the joint axis z to C43 z.
    let q = tf.transforms[2].transform.rotation;
    let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
    let axis = rot * nalgebra::Vector3::z();
    assert!((axis - nalgebra::Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12, "{axis}");
}

#[test]
fn joint_state_names_can_be_set_in_the_file() {
    let yaml = reassembly::SPATIAL_FOURBAR_YAML
        .replace("q_deg: [180, 227.6]}", "q_deg: [180, 227.6], coordinate_names: [u_a, u_b]}");
    let c = NodeCore::new(Mechanism::from_yaml(&yaml).unwrap(), Settings::default(), T0).unwrap();
    assert_eq!(c.joint_state(T0).name, ["R41", "u_a", "u_b", "R43"]);
}

#[test]
fn a_mechanism_that_does_not_assemble_is_refused_at_start() {
    let yaml = reassembly::SPATIAL_FOURBAR_YAML.replace("s_parent: [0, -12.2, 0]", "s_parent: [0, -2, 0]");
    let m = Mechanism::from_yaml(&yaml).unwrap();
    let e = NodeCore::new(m, Settings::default(), T0).err().expect("refused");
    assert!(e.contains("does not assemble"), "{e}");
}

#[test]
fn parameters_are_validated() {
    let mut s = Settings::default();
    let ok = [
        ("solver.tolerance", ParamValue::Double(1e-8)),
        ("solver.max_iterations", ParamValue::Integer(50)),
        ("solver.timeout", ParamValue::Double(0.5)),
        ("publish_rate", ParamValue::Double(0.0)),
        ("publish_rate", ParamValue::Integer(20)),
        ("frame_prefix", ParamValue::String("a/".into())),
        ("publish_tf", ParamValue::Bool(false)),
        ("actuated", ParamValue::StringArray(vec!["R1".into(), "U12_2".into()])),
        ("joint_states_in.qos", ParamValue::String("reliable".into())),
    ];
    for (n, v) in &ok {
        s.set(n, v).unwrap_or_else(|e| panic!("{n}: {e}"));
    }
    assert_eq!(s.publish_rate, 20.0);
    assert!(!s.publish_tf);
    assert_eq!((s.actuated.join(","), s.joint_states_in_qos.as_str()), ("R1,U12_2".into(), "reliable"));
    assert_eq!(Settings::default().joint_states_in_qos, "sensor_data");
    assert!(Settings::default().publish_tf && Settings::default().actuated.is_empty());
    let bad = [
        ("solver.tolerance", ParamValue::Double(-1.0)),
        ("solver.tolerance", ParamValue::Double(f64::NAN)),
        ("solver.tolerance", ParamValue::String("x".into())),
        ("solver.max_iterations", ParamValue::Integer(0)),
        ("solver.max_iterations", ParamValue::Double(5.0)),
        ("solver.timeout", ParamValue::Double(0.0)),
        ("publish_rate", ParamValue::Double(-2.0)),
        ("publish_rate", ParamValue::Double(1e9)),
        ("frame_prefix", ParamValue::Integer(3)),
        ("frame_prefix", ParamValue::String("a b".into())),
        ("nope", ParamValue::Integer(1)),
        ("publish_tf", ParamValue::Integer(1)),
        ("actuated", ParamValue::String("R1".into())),
        ("actuated", ParamValue::StringArray(vec!["R1".into(), "R1".into()])),
        ("actuated", ParamValue::StringArray(vec![" ".into()])),
        ("joint_states_in.qos", ParamValue::String("best_effort".into())),
        ("joint_states_in.qos", ParamValue::Bool(true)),
    ];
    let before = s.clone();
    for (n, v) in &bad {
        let e = s.validate(n, v).expect_err(n);
        assert!(e.contains(n), "the reason names the parameter: {e}");
        assert!(s.set(n, v).is_err());
        assert_eq!(s, before);
    }
}

#[test]
fn driving_holds_the_inputs_and_solves_the_passive_joints() {
    use reassembly::ros::msg::JointState;
    let m = Mechanism::from_file(super::common::bennett([0.6, 2.0, -0.5])).unwrap();
    let mut c = NodeCore::new(m, Settings::default(), T0).unwrap();
    let q1 = c.design().q[0] + 0.2;
    let input = JointState { name: vec!["R1".into()], position: vec![q1], ..Default::default() };
    let (resp, out) = c.drive(&input, T1);
    assert!(resp.success, "{}", resp.message);
    let js = out.joint_state.expect("published");
    assert_eq!(js.name, ["R1", "R2", "R3"]);
    assert_eq!(js.position[0], q1, "the driven joint is held exactly");
    assert!(super::common::independent_violation(c.model(), c.design()) < 1e-9, "the passive joints close the loop");
    let before = c.design().clone();
    for bad in [
        JointState { name: vec!["nope".into()], position: vec![0.0], ..Default::default() },
        JointState { name: vec!["R1".into()], position: vec![f64::NAN], ..Default::default() },
        JointState { name: vec!["R1".into(), "R2".into()], position: vec![0.0], ..Default::default() },
    ] {
        let (resp, out) = c.drive(&bad, T1);
        assert_eq!(resp.status, status::INVALID_REQUEST, "{}", resp.message);
        assert_eq!(out, Default::default());
        assert_eq!(c.design(), &before);
    }
}

fn analyze(free: &[&str], sensitivity: &[&str]) -> reassembly::ros::msg::AnalyzeRequest {
    reassembly::ros::msg::AnalyzeRequest {
        free: free.iter().map(|s| s.to_string()).collect(),
        sensitivity: sensitivity.iter().map(|s| s.to_string()).collect(),
    }
}

/// ~/analyze: the four-bar's mobility (q3 idle, one freedom that is the idle spin), and a
/// sensitivity that matches central differences of dry-run re-solves through the same core.
#[test]
fn analyze_reports_mobility_and_sensitivity_without_changing_the_design() {
    let mut c = core();
    let before = c.design().clone();
    let a = c.analyze(&analyze(&[], &["S23.s_parent"]));
    assert!(a.success, "{}", a.message);
    assert_eq!((a.equations, a.unknowns, a.rank, a.dof, a.redundant), (3, 4, 3, 1, 0));
    assert_eq!(a.idle, ["U12.q[1]"]);
    assert_eq!(a.dof_without_idle, 0);
    assert!(a.smallest_singular_value > 0.0 && a.largest_singular_value >= a.smallest_singular_value);
    let s = &a.sensitivities[0];
    assert_eq!((s.parameter.as_str(), s.columns, s.unknowns.len()), ("S23.s_parent", 3, 4));
    // Column 1 (the y component) by central differences of full solves.
    let h = 1e-5;
    let y0 = -12.2;
    let solve_at = |c: &mut NodeCore, y: f64| {
        let mut r = req(&[("S23.s_parent", &[0.0, y, 0.0])], &["q"]);
        r.dry_run = true;
        let (resp, _) = c.reassemble(&r, T1);
        assert!(resp.success);
        resp.joint_state.position
    };
    let (p, m) = (solve_at(&mut c, y0 + h), solve_at(&mut c, y0 - h));
    for row in 0..4 {
        let fd = (p[row] - m[row]) / (2.0 * h);
        let analytic = s.values[row * 3 + 1];
        assert!((fd - analytic).abs() < 1e-5 * (1.0 + fd.abs()), "{}: {fd} vs {analytic}", s.unknowns[row]);
    }
    assert!(!a.mode_changed && a.mode_note.is_empty());
    // Refusals say why and change nothing.
    for bad in [analyze(&["X99.q"], &[]), analyze(&[], &["S23.nothing"])] {
        let r = c.analyze(&bad);
        assert!(!r.success && r.message.starts_with("refused"), "{}", r.message);
    }
    assert_eq!(c.design(), &before);
}

/// Markers for RViz after an accepted change: joint spheres at the joint points (computed
/// independently), link lines between them, a label a joint, in the ground frame.
#[test]
fn markers_show_the_held_design() {
    use reassembly::ros::msg::marker;
    let mut c = core();
    let (resp, out) = c.reassemble(&req(&[("S23.s_parent", &[0.0, -10.0, 0.0])], &["q"]), T1);
    assert!(resp.success);
    let m = out.markers.expect("markers after an accepted change");
    let pts = super::common::independent_joint_points(c.model(), c.design());
    let spheres = m.markers.iter().find(|k| k.kind == marker::SPHERE_LIST).unwrap();
    assert_eq!(spheres.points.len(), 4);
    for (s, p) in spheres.points.iter().zip(&pts) {
        assert!((s.x - p.x).abs() + (s.y - p.y).abs() + (s.z - p.z).abs() < 1e-9);
    }
    let lines = m.markers.iter().find(|k| k.kind == marker::LINE_LIST).unwrap();
    // Four bodies with two joints each: four segments, each between two joint points.
    assert_eq!(lines.points.len(), 8);
    for e in &lines.points {
        assert!(pts.iter().any(|p| (e.x - p.x).abs() + (e.y - p.y).abs() + (e.z - p.z).abs() < 1e-9));
    }
    let labels: Vec<&str> =
        m.markers.iter().filter(|k| k.kind == marker::TEXT_VIEW_FACING).map(|k| k.text.as_str()).collect();
    assert_eq!(labels, ["R41", "U12", "R43", "S23"]);
    // RViz keeps one marker per (namespace, id): every marker has its own pair.
    let mut keys: Vec<(&str, i32)> = m.markers.iter().map(|k| (k.ns.as_str(), k.id)).collect();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), m.markers.len(), "{keys:?}");
    assert!(m.markers.iter().all(|k| !k.ns.is_empty()));
    for k in &m.markers {
        assert_eq!((k.header.frame_id.as_str(), k.header.stamp, k.pose.orientation.w), ("ground", T1, 1.0));
        assert!(k.scale.x > 0.0 && k.color.a == 1.0);
    }
}

/// The other assembly mode of the same design (reached from other estimates of U12 and R43, as
/// in the analysis tests) is reported by ~/reassemble and ~/analyze as a branch change, naming
/// the loop; a later change is compared with the branch of the design then held (the node keeps
/// the held design's branch between requests and must drop it when the design changes).
#[test]
fn analyze_reports_another_assembly_mode() {
    let mut c = core();
    let small = || {
        let mut r = req(&[("S23.s_parent", &[0.0, -12.0, 0.0])], &["q"]);
        r.dry_run = true;
        r
    };
    // A small change stays on the held design's branch (and the node now knows that branch).
    let (first, _) = c.reassemble(&small(), T1);
    assert!(first.success && !first.mode_changed, "{}", first.mode_note);
    let q = c.model().nominal.q.clone();
    let u12 = [300f64.to_radians(), q[2]];
    let r43 = [250f64.to_radians()];
    let (resp, _) =
        c.reassemble(&req(&[("R41.q", &q[..1]), ("U12.q", &u12), ("R43.q", &r43)], &["R41.q", "U12.q", "R43.q"]), T1);
    assert!(resp.success, "{}", resp.message);
    assert!(resp.mode_changed && resp.mode_note.contains("S23"), "{}", resp.mode_note);
    // Against the design now held, the same small change stays on its (new) branch.
    let (again, _) = c.reassemble(&small(), T1);
    assert!(again.success && !again.mode_changed, "{}", again.mode_note);
    assert!(super::common::independent_violation(c.model(), c.design()) < 1e-9);
    let a = c.analyze(&analyze(&[], &[]));
    assert!(a.success && a.mode_changed, "{a:?}");
    assert!(a.mode_note.contains("S23") && a.mode_note.contains("another assembly mode"), "{}", a.mode_note);
}

/// A node on a robot description publishes it anew after an accepted change, in its own format,
/// with the change in it: read back, the published text is the held design.
#[test]
fn robot_description_carries_each_accepted_design() {
    let sdf = r#"<sdf version="1.6"><model name="pendulum">
  <link name="base"/>
  <link name="arm"><pose>0 0 1 0 0 0</pose><visual name="v"><geometry><box><size>1 1 1</size></box></geometry></visual></link>
  <link name="tip"><pose>1 0 1 0 0 0</pose></link>
  <joint name="hinge" type="revolute"><parent>base</parent><child>arm</child><axis><xyz>0 1 0</xyz></axis></joint>
  <joint name="wrist" type="revolute"><parent>arm</parent><child>tip</child><axis><xyz>0 1 0</xyz></axis></joint>
</model></sdf>"#;
    let imported = reassembly::import::import(Some(std::path::Path::new("pendulum.sdf")), sdf, None).unwrap();
    let mut c = NodeCore::new(Mechanism::from_file(imported.file).unwrap(), Settings::default(), T0).unwrap();
    c.describe_as(imported.source);
    let first = c.outputs(T0).robot_description.expect("a description at start-up");
    assert!(first.data.contains("<visual name=\"v\">"), "the file's other elements kept");
    // The wrist moved 0.5 along the arm and the hinge turned: the description states the new
    // attachment, its links at the joints' zero (the joint state places them).
    let (resp, out) = c.reassemble(&req(&[("wrist.s_parent", &[1.5, 0.0, 0.0]), ("hinge.q", &[0.4])], &["q"]), T1);
    assert!(resp.success, "{}", resp.message);
    let text = out.robot_description.expect("published after an accepted change").data;
    let back = reassembly::import::import(Some(std::path::Path::new("p.sdf")), &text, None).unwrap();
    let wrist = back.file.joints.iter().find(|j| j.name == "wrist").unwrap();
    let s = wrist.s_parent.as_ref().unwrap();
    assert!((s[0] - 1.5).abs() < 1e-12 && s[1].abs() < 1e-12 && s[2].abs() < 1e-12, "{s:?}");
    assert!(text.contains("<pose>1.5 0 1 0 0 0</pose>"), "the tip at the hinge's zero: {text}");
    // A model from YAML has no description.
    assert!(core().outputs(T0).robot_description.is_none());
}

/// A URDF's child link frame is its joint frame: a change it cannot state is refused, dry run
/// or not, and the held design stays.
#[test]
fn a_change_a_urdf_cannot_state_is_refused() {
    let urdf = r#"<robot name="arm"><link name="base"/><link name="arm"/>
<joint name="hinge" type="revolute"><origin xyz="0 0 1"/><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/></joint></robot>"#;
    let imported = reassembly::import::import(Some(std::path::Path::new("arm.urdf")), urdf, None).unwrap();
    let mut c = NodeCore::new(Mechanism::from_file(imported.file).unwrap(), Settings::default(), T0).unwrap();
    c.describe_as(imported.source);
    let before = c.design().clone();
    // The child-side attachment moved, or the child-side frame turned (0.1 rad about x).
    let turned = [(0.05_f64).cos(), (0.05_f64).sin(), 0.0, 0.0];
    for (dry_run, change) in [
        (false, ("hinge.s_child", &[0.1, 0.0, 0.0][..])),
        (true, ("hinge.s_child", &[0.1, 0.0, 0.0])),
        (false, ("hinge.frame_child", &turned)),
    ] {
        let mut r = req(&[change], &["q"]);
        r.dry_run = dry_run;
        let (resp, out) = c.reassemble(&r, T1);
        assert!(!resp.success, "{change:?}");
        assert_eq!(resp.status, status::INVALID_REQUEST);
        assert!(resp.message.contains("hinge") && resp.message.contains("s_child"), "{}", resp.message);
        assert!(resp.message.ends_with("the held design is unchanged"), "{}", resp.message);
        assert_eq!(out, Default::default());
        assert_eq!(c.design(), &before);
    }
    let (resp, out) = c.reassemble(&req(&[("hinge.s_parent", &[0.0, 0.0, 1.2])], &["q"]), T1);
    assert!(resp.success, "{}", resp.message);
    assert!(out.robot_description.unwrap().data.contains("<origin xyz=\"0 0 1.2\" rpy=\"0 0 0\"/>"));
}

/// Both ends of every parameter's range as README states them: the last value inside is
/// accepted, the first outside refused.
#[test]
fn parameter_ranges_are_closed_or_open_as_documented() {
    let tiny = f64::MIN_POSITIVE;
    let above = |x: f64| x * (1.0 + f64::EPSILON);
    let cases = [
        ("solver.tolerance", ParamValue::Double(tiny), true),
        ("solver.tolerance", ParamValue::Double(1.0), true),
        ("solver.tolerance", ParamValue::Double(0.0), false),
        ("solver.tolerance", ParamValue::Double(above(1.0)), false),
        ("solver.max_iterations", ParamValue::Integer(1), true),
        ("solver.max_iterations", ParamValue::Integer(100_000), true),
        ("solver.max_iterations", ParamValue::Integer(0), false),
        ("solver.max_iterations", ParamValue::Integer(100_001), false),
        ("solver.timeout", ParamValue::Double(tiny), true),
        ("solver.timeout", ParamValue::Double(3600.0), true),
        ("solver.timeout", ParamValue::Double(0.0), false),
        ("solver.timeout", ParamValue::Double(above(3600.0)), false),
        ("publish_rate", ParamValue::Double(0.0), true),
        ("publish_rate", ParamValue::Double(1000.0), true),
        ("publish_rate", ParamValue::Double(-tiny), false),
        ("publish_rate", ParamValue::Double(above(1000.0)), false),
    ];
    for (name, value, accepted) in &cases {
        let mut s = Settings::default();
        let before = s.clone();
        let r = s.set(name, value);
        assert_eq!(r.is_ok(), *accepted, "{name} = {value:?}: {r:?}");
        if *accepted {
            let mut applied = Settings::default();
            let v = match value {
                ParamValue::Double(v) => *v,
                ParamValue::Integer(n) => *n as f64,
                other => panic!("not a number: {other:?}"),
            };
            match *name {
                "solver.tolerance" => applied.tolerance = v,
                "solver.max_iterations" => applied.max_iterations = v as i64,
                "solver.timeout" => applied.timeout = v,
                _ => applied.publish_rate = v,
            }
            assert_eq!(s, applied, "{name} = {value:?} is held");
        } else {
            assert_eq!(s, before, "{name} = {value:?} changes nothing");
        }
    }
}

/// `read_only`: every change refused (reassemble, drive, reset), the held design untouched;
/// dry runs, analyses and reads served.
#[test]
fn a_read_only_node_refuses_changes_and_serves_reads() {
    use reassembly::ros::msg::{AnalyzeRequest, DesignChange, JointState, ReassembleRequest, status};
    let mut s = Settings::default();
    s.set("read_only", &ParamValue::Bool(true)).unwrap();
    assert!(s.set("read_only", &ParamValue::Integer(1)).is_err(), "a boolean");
    let mut c = NodeCore::new(super::common::fourbar(), s, T0).unwrap();
    let held = c.design().clone();
    let change = ReassembleRequest {
        changes: vec![DesignChange { parameter: "S23.s_parent".into(), value: vec![0.0, -10.0, 0.0] }],
        free: vec!["q".into()],
        ..Default::default()
    };
    let (r, out) = c.reassemble(&change, T1);
    assert!(!r.success && r.status == status::INVALID_REQUEST, "{}", r.message);
    assert!(r.message.contains("read-only"), "{}", r.message);
    assert_eq!(out, Default::default(), "nothing published");
    let (r, _) = c.reassemble(&ReassembleRequest { dry_run: true, ..change.clone() }, T1);
    assert!(r.success, "a dry run is served: {}", r.message);
    // Table 2, column 4: R41 = 28.9745 degrees.
    let r41 = r.joint_state.position[0].to_degrees();
    assert!((r41 - 28.9745).abs() < 5e-3, "{r41}");
    let (r, _) = c.drive(&JointState { name: vec!["R41".into()], position: vec![0.5], ..Default::default() }, T1);
    assert!(!r.success && r.message.contains("read-only"), "{}", r.message);
    let (t, _) = c.reset(T1);
    assert!(!t.success && t.message.contains("read-only"), "{}", t.message);
    assert!(c.analyze(&AnalyzeRequest::default()).success);
    assert_eq!(c.design(), &held, "the held design is unchanged");
    assert_eq!(c.get_design(T1).design.joints[3].s_parent.y, -12.2);
}

#[test]
fn the_discovery_range_is_read_as_ros_2_reads_it() {
    use reassembly::ros::args::localhost_only;
    let env = |pairs: &'static [(&'static str, &'static str)]| {
        move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
    };
    assert_eq!(localhost_only(env(&[])), Ok(false));
    assert_eq!(localhost_only(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")])), Ok(true));
    assert_eq!(
        localhost_only(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"), ("ROS_LOCALHOST_ONLY", "1")])),
        Ok(false),
        "the newer variable wins"
    );
    assert_eq!(localhost_only(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "SYSTEM_DEFAULT")])), Ok(false));
    assert_eq!(
        localhost_only(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", ""), ("ROS_LOCALHOST_ONLY", "1")])),
        Ok(true),
        "empty is unset"
    );
    assert_eq!(localhost_only(env(&[("ROS_LOCALHOST_ONLY", "1")])), Ok(true));
    assert_eq!(localhost_only(env(&[("ROS_LOCALHOST_ONLY", "0")])), Ok(false));
    assert!(localhost_only(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")])).unwrap_err().contains("OFF"));
    assert!(localhost_only(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "lan")])).unwrap_err().contains("'lan'"));
}

/// A refused request answers with the held design as it is: its residual, joint state and
/// joint designs, and no iteration.
#[test]
fn a_refusal_carries_the_held_design() {
    use reassembly::ros::msg::{DesignChange, ReassembleRequest, status};
    let mut c = core();
    let held = c.get_design(T1);
    let bad = ReassembleRequest {
        changes: vec![DesignChange { parameter: "S99.s_parent".into(), value: vec![0.0, -10.0, 0.0] }],
        ..Default::default()
    };
    let (r, _) = c.reassemble(&bad, T1);
    assert!(!r.success && r.status == status::INVALID_REQUEST, "{}", r.message);
    assert_eq!(r.iterations, 0);
    assert_eq!(r.residual_norm, held.design.residual_norm);
    assert!(r.residual_norm > 0.0 && r.residual_norm < 1e-9, "the assembled design's residual: {}", r.residual_norm);
    assert_eq!(r.joint_state.position, held.joint_state.position);
    assert_eq!(r.joint_state.name, ["R41", "U12_1", "U12_2", "R43"]);
    assert_eq!(r.design, held.design.joints);
}

fn bennett_core(settings: Settings) -> NodeCore {
    NodeCore::new(Mechanism::from_file(super::common::bennett([0.6, 2.0, -0.5])).unwrap(), settings, T0).unwrap()
}

fn measured(names: &[&str], position: &[f64], velocity: &[f64], stamp: Time) -> reassembly::ros::msg::JointState {
    reassembly::ros::msg::JointState {
        header: reassembly::ros::msg::Header { stamp, frame_id: String::new() },
        name: names.iter().map(|n| n.to_string()).collect(),
        position: position.to_vec(),
        velocity: velocity.to_vec(),
        effort: Vec::new(),
    }
}

/// The held design with the joint coordinates of a completed joint state (names in tree order).
fn configuration(c: &NodeCore, js: &reassembly::ros::msg::JointState) -> reassembly::Design {
    let mut d = c.design().clone();
    let names: Vec<&String> = c.model().joints.iter().filter(|j| !j.cut).flat_map(|j| &j.coordinate_names).collect();
    assert_eq!(js.name.iter().collect::<Vec<_>>(), names, "every coordinate, in joint_states order");
    d.q.copy_from_slice(&js.position);
    d
}

/// `joint_states_in`: the measured joint held exactly, the passive ones closing the loop (an
/// independent check), the passive velocities those of finite differences of completions, the
/// input's stamp, /tf at the completed configuration, and the held design untouched.
#[test]
fn completing_joint_states_closes_the_loops_and_keeps_the_held_design() {
    let mut c = bennett_core(Settings::default());
    let (held, design_msg) = (c.design().clone(), c.design_msg());
    let q1 = held.q[0] + 0.2;
    let stamp = Time { sec: 7, nanosec: 11 };
    let js = c.complete(&measured(&["R1"], &[q1], &[0.5], stamp)).unwrap();
    assert_eq!(js.header.stamp, stamp);
    assert_eq!(js.position[0], q1, "the measured joint is held exactly");
    let d = configuration(&c, &js);
    assert!(super::common::independent_violation(c.model(), &d) < 1e-9, "the passive joints close the loop");
    assert!((js.position[1] - held.q[1]).abs() > 1e-3, "the passive joints moved");
    assert_eq!(c.design(), &held, "the held design never changes from this path");
    assert_eq!(c.design_msg(), design_msg);
    assert_eq!(c.joint_state(T1).position, js.position, "the periodic joint_states reports the completion");
    let world = super::common::independent_world(c.model(), &d);
    let tf = c.tf(T1);
    for t in &tf.transforms {
        let b = c.model().bodies.iter().position(|n| *n == t.child_frame_id).unwrap();
        let w = world[b].unwrap();
        let v = t.transform.translation;
        let err =
            (nalgebra::Vector3::new(v.x, v.y, v.z) - nalgebra::Vector3::new(w[(0, 3)], w[(1, 3)], w[(2, 3)])).norm();
        assert!(err < 1e-9, "{}: /tf at the completed configuration ({err:e})", t.child_frame_id);
    }
    // Velocities: the measured one as given, the passive ones by central differences.
    assert_eq!(js.velocity.len(), 3);
    assert_eq!(js.velocity[0], 0.5);
    let h = 1e-6;
    let plus = c.complete(&measured(&["R1"], &[q1 + h], &[], stamp)).unwrap();
    assert!(plus.velocity.is_empty(), "no velocities without input velocities");
    let minus = c.complete(&measured(&["R1"], &[q1 - h], &[], stamp)).unwrap();
    for k in 1..3 {
        let fd = 0.5 * (plus.position[k] - minus.position[k]) / (2.0 * h);
        assert!((js.velocity[k] - fd).abs() < 1e-6 * (1.0 + fd.abs()), "joint {k}: {} against {fd}", js.velocity[k]);
        assert!(fd.abs() > 1e-3, "joint {k} moves with R1");
    }
    assert_eq!(c.completions.completed, 3);
    assert_eq!(c.completions.failed, 0);
}

/// Inputs that cannot be completed publish nothing, are counted with the reason, and leave the
/// held design and the tracked configuration; the next good input completes.
#[test]
fn an_input_that_cannot_be_completed_is_counted_and_changes_nothing() {
    let mut c = bennett_core(Settings::default());
    let held = c.design().clone();
    let good = c.complete(&measured(&["R1"], &[held.q[0] + 0.1], &[], T1)).unwrap();
    #[allow(clippy::type_complexity)]
    let cases: [(&[&str], &[f64], &[f64], &str); 6] = [
        (&["nope"], &[0.0], &[], "unknown coordinate 'nope'"),
        (&["R1"], &[f64::NAN], &[], "not a finite value"),
        (&["R1"], &[0.1], &[f64::INFINITY], "not a finite value"),
        (&["R1", "R2"], &[0.1], &[], "2 names but 1 positions"),
        (&["R1"], &[0.1], &[1.0, 2.0], "1 names but 2 velocities"),
        (&["R1", "R1"], &[0.1, 0.2], &[], "given twice"),
    ];
    for (k, (names, p, v, why)) in cases.iter().enumerate() {
        let e = c.complete(&measured(names, p, v, T1)).expect_err(why);
        assert!(e.contains(why), "{e}");
        assert_eq!(c.completions.failed, k as u64 + 1);
        assert_eq!(c.completions.last_failure.as_deref(), Some(e.as_str()));
    }
    // Two coordinates of a one-degree-of-freedom loop set at will: no assembly.
    let e = c.complete(&measured(&["R1", "R2"], &[0.3, 0.3], &[], T1)).expect_err("over-determined");
    assert!(e.contains("not assembled") && e.contains("smallest ||Phi|| reached"), "{e}");
    assert!(c.completions.last_residual.unwrap() > 1e-3);
    assert_eq!(c.completions.worst_cut.as_ref().map(|w| w.0.as_str()), Some("R4"));
    assert_eq!(c.design(), &held);
    assert_eq!(c.joint_state(T1).position, good.position, "the tracked configuration stays");
    assert!(c.complete(&measured(&["R1"], &[held.q[0] + 0.15], &[], T1)).is_ok());
    assert_eq!((c.completions.completed, c.completions.failed), (2, 7));
}

/// `actuated`: only the named coordinates are read (others in the input are ignored), an input
/// without one is refused, and a name the model does not have is refused at start-up.
#[test]
fn the_actuated_parameter_chooses_the_measured_coordinates() {
    let mut s = Settings::default();
    s.set("actuated", &ParamValue::StringArray(vec!["R1".into()])).unwrap();
    let mut c = bennett_core(s.clone());
    let q1 = c.design().q[0] - 0.25;
    let js = c.complete(&measured(&["R2", "R1"], &[9.0, q1], &[], T1)).unwrap();
    assert_eq!(js.position[0], q1);
    assert_ne!(js.position[1], 9.0, "R2 is not actuated: solved, not read");
    assert!(super::common::independent_violation(c.model(), &configuration(&c, &js)) < 1e-9);
    let e = c.complete(&measured(&["R2"], &[0.1], &[], T1)).unwrap_err();
    assert!(e.contains("no actuated coordinate 'R1'"), "{e}");
    s.set("actuated", &ParamValue::StringArray(vec!["R4".into()])).unwrap();
    let m = Mechanism::from_file(super::common::bennett([0.6, 2.0, -0.5])).unwrap();
    let e = NodeCore::new(m, s, T0).err().expect("R4 is the cut joint: no coordinate");
    assert!(e.contains("actuated") && e.contains("'R4'"), "{e}");
}

/// /diagnostics: rates over the period since the last report, totals, the last residual and
/// worst cut, the held design's mobility (Bennett: 1 degree of freedom, 3 redundant equations
/// of 5), a warning while inputs fail.
#[test]
fn diagnostics_report_completions_and_the_held_mobility() {
    use reassembly::ros::msg::level;
    let mut c = bennett_core(Settings::default());
    let value = |d: &reassembly::ros::msg::DiagnosticArray, key: &str| {
        d.status[0].values.iter().find(|kv| kv.key == key).unwrap_or_else(|| panic!("{key}")).value.clone()
    };
    let d = c.diagnostics(T1, 1.0);
    assert_eq!(d.header.stamp, T1);
    assert_eq!((d.status[0].level, d.status[0].message.as_str()), (level::OK, "no joint_states_in input"));
    assert_eq!((value(&d, "degrees of freedom").as_str(), value(&d, "redundant equations").as_str()), ("1", "3"));
    assert_eq!(d.status[0].hardware_id, "bennett");
    let q0 = c.design().q[0];
    for k in 0..3 {
        c.complete(&measured(&["R1"], &[q0 + 0.01 * k as f64], &[], T1)).unwrap();
    }
    let d = c.diagnostics(T1, 2.0);
    assert_eq!(d.status[0].level, level::OK);
    assert_eq!(value(&d, "completed per second"), "1.5");
    assert_eq!(value(&d, "worst cut joint"), "R4");
    assert!(value(&d, "last residual").parse::<f64>().unwrap() <= 1e-10);
    c.complete(&measured(&["R1", "R2"], &[0.3, 0.3], &[], T1)).unwrap_err();
    let d = c.diagnostics(T1, 0.5);
    assert_eq!(d.status[0].level, level::WARN);
    assert_eq!(d.status[0].message, "1 of 1 inputs not completed");
    assert_eq!(
        (value(&d, "failed per second").as_str(), value(&d, "completed").as_str(), value(&d, "failed").as_str()),
        ("2.0", "3", "1")
    );
    assert!(value(&d, "last failure").contains("not assembled"));
    let d = c.diagnostics(T1, 1.0);
    assert_eq!((d.status[0].level, value(&d, "completed per second").as_str()), (level::OK, "0.0"));
    // No time since the last report: no rate (not an infinite one).
    c.complete(&measured(&["R1"], &[q0], &[], T1)).unwrap();
    let d = c.diagnostics(T1, 0.0);
    assert_eq!((value(&d, "completed per second").as_str(), value(&d, "completed").as_str()), ("0.0", "4"));
}

/// `publish_tf` false: nothing for /tf after a change (robot_state_publisher publishes it).
#[test]
fn publish_tf_false_leaves_tf_to_robot_state_publisher() {
    let mut s = Settings::default();
    s.set("publish_tf", &ParamValue::Bool(false)).unwrap();
    let mut c = NodeCore::new(super::common::fourbar(), s, T0).unwrap();
    let (resp, out) = c.reassemble(&req(&[("S23.s_parent", &[0.0, -10.0, 0.0])], &["q"]), T1);
    assert!(resp.success);
    assert!(out.tf.is_none() && out.joint_state.is_some() && out.design.is_some());
    c.settings.publish_tf = true;
    assert!(c.outputs(T1).tf.is_some());
}

/// config/reassembly.params.yaml states every parameter of the node with its default value.
#[test]
fn the_params_file_lists_every_parameter_with_its_default() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/reassembly.params.yaml");
    let text = std::fs::read_to_string(path).unwrap();
    let params = reassembly::ros::args::params_from_yaml(&text, "/reassembly").unwrap();
    let mut names: Vec<&str> = params.iter().map(|(n, _)| n.as_str()).collect();
    names.sort();
    let mut want: Vec<&str> = Settings::NAMES.iter().copied().chain(["state_file", "use_sim_time"]).collect();
    want.sort();
    assert_eq!(names, want);
    let mut s = Settings::default();
    for (n, v) in &params {
        match n.as_str() {
            "state_file" => assert_eq!(v, &ParamValue::String(String::new())),
            "use_sim_time" => assert_eq!(v, &ParamValue::Bool(false)),
            _ => s.set(n, v).unwrap_or_else(|e| panic!("{n}: {e}")),
        }
    }
    assert_eq!(s, Settings::default(), "the file's values are the defaults");
    // What the node declares to ROS: every parameter, with its value.
    let mut changed = Settings::default();
    changed.set("actuated", &ParamValue::StringArray(vec!["R1".into()])).unwrap();
    changed.set("publish_rate", &ParamValue::Double(3.0)).unwrap();
    let declared = changed.values();
    assert_eq!(declared.iter().map(|(n, _)| *n).collect::<Vec<_>>(), Settings::NAMES);
    let mut again = Settings::default();
    for (n, v) in &declared {
        again.set(n, v).unwrap_or_else(|e| panic!("{n}: {e}"));
    }
    assert_eq!(again, changed, "the declared values are the settings");
}

/// A spatial RSSR with its first sphere in the tree (three coordinates) and the second cut.
fn rssr() -> Mechanism {
    use super::common::{close_at, euler, joint};
    let mut j = vec![
        joint("R1", "revolute", "ground", "crank"),
        joint("S2", "spherical", "crank", "coupler"),
        joint("R4", "revolute", "ground", "rocker"),
        joint("S3", "spherical", "coupler", "rocker"),
    ];
    j[1].s_parent = Some(vec![1.0, 0.0, 0.0]);
    j[2].s_parent = Some(vec![3.0, 0.5, 0.2]);
    j[2].frame_parent =
        Some(euler(&nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), 0.4).into_inner()));
    j[3].s_parent = Some(vec![2.5, 0.3, 0.1]);
    j[3].cut = true;
    let file = reassembly::model::MechanismFile {
        name: "rssr".into(),
        ground: "ground".into(),
        bodies: ["ground", "crank", "coupler", "rocker"].map(String::from).to_vec(),
        joints: j,
    };
    Mechanism::from_file(close_at(file, &[0.3, 0.2, -0.1, 0.4, 0.5])).unwrap()
}

/// Velocities on joints of several coordinates: every velocity lands at its own coordinate (as
/// joint_states orders them), so that the completed velocity keeps the loop closed to first
/// order (the independent check's violation at `q + h qdot` is of order h^2), and a joint
/// measured in part (the sphere's second angle) keeps its other coordinates still.
#[test]
fn velocities_of_joints_of_several_coordinates_keep_the_loop_closed() {
    let mut c = NodeCore::new(rssr(), Settings::default(), T0).unwrap();
    let (model, held) = (c.model().clone(), c.design().clone());
    let moved = |js: &reassembly::ros::msg::JointState, h: f64| {
        let mut d = held.clone();
        for (q, v) in d.q.iter_mut().zip(&js.velocity) {
            *q += h * v;
        }
        super::common::independent_violation(&model, &d)
    };
    // The crank measured where it is, turning at 0.7 rad/s.
    let js = c.complete(&measured(&["R1"], &[held.q[0]], &[0.7], T1)).unwrap();
    assert_eq!(js.name, ["R1", "S2_1", "S2_2", "S2_3", "R4"]);
    assert_eq!(js.velocity[0], 0.7);
    assert!(
        js.velocity[1..].iter().filter(|v| v.abs() > 1e-3).count() >= 3,
        "the passive joints move: {:?}",
        js.velocity
    );
    let h = 1e-5;
    assert!(moved(&js, h) < 1e-8, "first-order closure: {:e}", moved(&js, h));
    let mut wrong = js.clone();
    wrong.velocity.swap(2, 3);
    assert!(moved(&wrong, h) > 1e-7, "the check sees a velocity in another coordinate's place");
    // The sphere's second angle measured alone: the others of that joint are held (the loop
    // then has more equations than free coordinates, and the velocity is the least-squares one).
    let js = c.complete(&measured(&["S2_2"], &[held.q[2]], &[0.4], T1)).unwrap();
    assert_eq!((js.velocity[1], js.velocity[2], js.velocity[3]), (0.0, 0.4, 0.0));
}

/// A request's `mode`: K starts from mode K of the held design (as `reassembly modes` numbers
/// them) and stays there; a mode the held design does not have is refused, changing nothing.
#[test]
fn a_request_can_ask_for_an_assembly_mode() {
    let mut c = core();
    let before = c.design().clone();
    let mut results = Vec::new();
    for k in 1..=4u32 {
        let mut r = req(&[("S23.s_parent", &[0.0, -11.9, 0.0])], &["q"]);
        (r.mode, r.dry_run) = (k, true);
        let (resp, _) = c.reassemble(&r, T1);
        assert!(resp.success && !resp.mode_changed, "mode {k}: {} {}", resp.message, resp.mode_note);
        results.push(deg(&resp.joint_state, "R41"));
    }
    assert!(results.iter().enumerate().all(|(i, a)| results[..i].iter().all(|b| (a - b).abs() > 1.0)), "{results:?}");
    // Mode 1 is the held design's own: the same as no mode asked for.
    let (plain, _) = c.reassemble(
        &{
            let mut r = req(&[("S23.s_parent", &[0.0, -11.9, 0.0])], &["q"]);
            r.dry_run = true;
            r
        },
        T1,
    );
    assert!(
        (deg(&plain.joint_state, "R41") - results[0]).abs() < 1e-6,
        "{} {}",
        deg(&plain.joint_state, "R41"),
        results[0]
    );
    let mut r = req(&[("S23.s_parent", &[0.0, -11.9, 0.0])], &["q"]);
    r.mode = 5;
    let (resp, out) = c.reassemble(&r, T1);
    assert_eq!((resp.success, resp.status), (false, status::INVALID_REQUEST));
    assert!(resp.message.contains("mode 5: the start has 4 assembly mode(s)"), "{}", resp.message);
    assert_eq!(out, Default::default());
    assert_eq!(c.design(), &before);
}
