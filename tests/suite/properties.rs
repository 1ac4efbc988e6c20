//! Property tests: random mechanisms and random design changes never panic, and every
//! "converged" result closes every cut joint under the independent evaluation.

use nalgebra::Vector3;
use proptest::prelude::*;
use reassembly::kinematics::{SMALL_TURN, turned};
use reassembly::model::{JointKind, MechanismFile};
use reassembly::params::Request;
use reassembly::solver::{MAX_ROTATIONS, SolveOptions, solve};
use reassembly::{Mechanism, SolverWorkspace};

use super::common::{close_at, euler, independent_violation, joint};

#[derive(Debug, Clone)]
struct Spec {
    /// For each loop: the kinds along its chain and the cut kind; chains start on the ground or
    /// on an earlier body.
    loops: Vec<(Vec<usize>, usize, usize)>,
    numbers: Vec<f64>,
}

fn spec() -> impl Strategy<Value = Spec> {
    let lp = (prop::collection::vec(0usize..6, 1..5), 0usize..6, 0usize..100);
    (prop::collection::vec(lp, 1..4), prop::collection::vec(-1.0f64..1.0, 200))
        .prop_map(|(loops, numbers)| Spec { loops, numbers })
}

fn build(s: &Spec) -> MechanismFile {
    let mut n = s.numbers.iter().cycle().copied();
    let mut next = move || n.next().unwrap();
    let mut bodies = vec!["ground".to_string()];
    let mut joints = Vec::new();
    for (l, (chain, cut, start)) in s.loops.iter().enumerate() {
        let root = bodies[start % bodies.len()].clone();
        let mut prev = root.clone();
        for (k, kind) in chain.iter().enumerate() {
            let b = format!("l{l}b{k}");
            bodies.push(b.clone());
            let mut j = joint(&format!("L{l}J{k}"), JointKind::ALL[*kind].name(), &prev, &b);
            j.s_parent = Some(vec![next(), next(), next()]);
            j.frame_parent = Some(euler(&reassembly::rotation::exp(&(Vector3::new(next(), next(), next()) * 2.0))));
            joints.push(j);
            prev = b;
        }
        let mut c = joint(&format!("L{l}cut"), JointKind::ALL[*cut].name(), &prev, &root);
        c.s_parent = Some(vec![next(), next(), next()]);
        c.frame_parent = Some(euler(&reassembly::rotation::exp(&(Vector3::new(next(), next(), next()) * 2.0))));
        c.cut = true;
        joints.push(c);
    }
    let f = MechanismFile { name: "random".into(), ground: "ground".into(), bodies, joints };
    let nq = Mechanism::from_file(f.clone()).unwrap().nq;
    let q: Vec<f64> = (0..nq).map(|i| s.numbers[(i * 7) % s.numbers.len()] * 2.0).collect();
    close_at(f, &q)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn random_mechanisms_and_changes(s in spec(), which in 0usize..1000, dx in -0.3f64..0.3, free in 0usize..4) {
        let m = Mechanism::from_file(build(&s)).unwrap();
        prop_assert!(independent_violation(&m, &m.nominal) < 1e-9, "built closed");
        let j = which % m.joints.len();
        let mut v: Vec<f64> = m.nominal.joints[j].s_parent.iter().copied().collect();
        v[which % 3] += dx;
        let name = format!("{}.s_parent", m.joints[j].name);
        let free: &[&str] = [&["q"][..], &["s"], &["q", "s"], &["q", "s", "p"]][free];
        let free: Vec<String> = free.iter().map(|s| s.to_string()).collect();
        let r = Request::parse(&m, &[(name, v)], &free).unwrap();
        let mut ws = SolverWorkspace::new(&m);
        let o = solve(&m, &mut ws, &m.nominal, &r.changes, &r.free, &SolveOptions::default());
        prop_assert!(o.report.iterations <= SolveOptions::default().max_iterations);
        if o.report.converged {
            let v = independent_violation(&m, &o.design);
            prop_assert!(v < 1e-9, "converged but the independent check finds {v:e}");
        } else {
            prop_assert!(o.report.residual_norm.is_finite() || o.report.residual_norm.is_nan());
        }
    }

    #[test]
    fn random_bytes_as_yaml_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = Mechanism::from_yaml(&text);
    }

    #[test]
    fn mutated_fourbar_yaml_never_panics(pos in 0usize..2000, ch in prop::sample::select(vec!["[", "]", "-", ":", "nan", "1e400", "{", "\n", " ", "x", "0"])) {
        let base = reassembly::SPATIAL_FOURBAR_YAML;
        let p = pos % base.len();
        let p = (0..=p).rev().find(|i| base.is_char_boundary(*i)).unwrap();
        let text = format!("{}{}{}", &base[..p], ch, &base[p..]);
        if let Ok(m) = Mechanism::from_yaml(&text) {
            let mut ws = SolverWorkspace::new(&m);
            let _ = reassembly::solver::assemble(&m, &mut ws, &SolveOptions::default());
        }
    }
}

fn hostile_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -20.0f64..20.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
        1 => Just(0.0),
    ]
}

fn hostile_change() -> impl Strategy<Value = reassembly::ros::msg::DesignChange> {
    let joint = prop::sample::select(vec!["R41", "U12", "R43", "S23", "S99", "", "R41.x", "ü"]);
    let field = prop::sample::select(vec!["q", "s_parent", "s_child", "frame_parent", "frame_child", "bogus", ""]);
    (joint, field, prop::collection::vec(hostile_value(), 0..11))
        .prop_map(|(j, f, value)| reassembly::ros::msg::DesignChange { parameter: format!("{j}.{f}"), value })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Random and hostile requests to the node core: never a panic; a refused or failed
    /// request leaves the held design bit-identical; an accepted one closes every cut joint.
    #[test]
    fn node_core_survives_hostile_requests(
        changes in prop::collection::vec(hostile_change(), 0..4),
        free in prop::collection::vec(prop::sample::select(vec!["q", "s", "p", "R41.q", "S23.s_child", "zz", ""]), 0..3),
        tolerance in prop_oneof![Just(0.0), Just(-1.0), Just(f64::NAN), 1e-12f64..1e-3],
        max_iterations in prop_oneof![Just(0u32), 1u32..200, Just(u32::MAX)],
        dry_run in any::<bool>(),
        mode in prop_oneof![Just(0u32), 1u32..6, Just(u32::MAX)],
    ) {
        use reassembly::ros::{NodeCore, Settings};
        use reassembly::ros::msg::{ReassembleRequest, Time};
        let mut core = NodeCore::new(super::common::fourbar(), Settings::default(), Time::default()).unwrap();
        let before = core.design().clone();
        let req = ReassembleRequest {
            changes,
            free: free.iter().map(|s| s.to_string()).collect(),
            tolerance,
            max_iterations,
            dry_run,
            timeout: 0.0,
            mode,
        };
        let (resp, out) = core.reassemble(&req, Time::default());
        if resp.success && !dry_run {
            let v = independent_violation(core.model(), core.design());
            prop_assert!(v < 1e-9, "accepted but the independent check finds {v:e}");
            prop_assert!(out.design.is_some());
        } else {
            prop_assert_eq!(core.design(), &before);
            prop_assert!(out.design.is_none() && out.joint_state.is_none());
        }
        prop_assert!(!resp.message.is_empty() && !resp.message.contains('\n'));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2048, ..ProptestConfig::default() })]

    /// A sine and cosine turned `MAX_ROTATIONS` times in a row by steps up to `SMALL_TURN`
    /// (what a solve's evaluations do between two `sincos`) against the standard library's
    /// `sin_cos` (the platform's libm, not the `libm` crate the solver uses) of the angle reached:
    /// within 6.7e-16 (three units in the last place of 1) in absolute value, which the poses see as
    /// rounding (the largest seen was under two).
    #[test]
    fn turned_sines_and_cosines_stay_those_of_the_angle(start in -20.0f64..20.0, steps in prop::collection::vec((-1.0f64..1.0, 0..13i32), MAX_ROTATIONS)) {
        let mut at = start;
        let mut t = at.sin_cos();
        // Steps of every size a Newton iteration takes, down to 2.5e-13 (both of `turned`'s
        // polynomials).
        for (u, k) in steps {
            let a = at + u * SMALL_TURN * 10f64.powi(-k);
            t = turned(t, a - at);
            at = a;
            let (s, c) = at.sin_cos();
            prop_assert!((t.0 - s).abs() <= 6.7e-16 && (t.1 - c).abs() <= 6.7e-16, "at {at}: {t:?} against {:?}", (s, c));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// A held change part of the way (a continuation stage's target): `a + t (b - a)` for
    /// coordinates and vectors; for frames the rotation by `t` of the angle between them about
    /// their fixed axis (nalgebra's axis-angle rotation, not the solver's exponential map).
    #[test]
    fn a_change_part_of_the_way_is_linear_and_along_the_geodesic(
        t in 0.0f64..1.0,
        q in prop::array::uniform4(-4.0f64..4.0),
        v in prop::array::uniform6(-10.0f64..10.0),
        axis in prop::array::uniform3(-1.0f64..1.0),
        angle in 0.0f64..3.0,
    ) {
        use nalgebra::{Rotation3, Unit};
        use reassembly::params::{set_between, Coordinates, Param, Value};
        let m = super::common::fourbar();
        let mut d = m.nominal.clone();
        let p = |name: &str| Param::parse(&m, name).unwrap();
        let k = m.joint_index("U12").unwrap();
        set_between(&m, &mut d, p("U12.q"), &Value::Q(Coordinates::new(&q[..2])), &Value::Q(Coordinates::new(&q[2..])), t);
        let off = m.joints[k].q_offset;
        prop_assert_eq!(&d.q[off..off + 2], &[q[0] + t * (q[2] - q[0]), q[1] + t * (q[3] - q[1])][..]);
        let (a, b) = (Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5]));
        set_between(&m, &mut d, p("U12.s_parent"), &Value::Vector(a), &Value::Vector(b), t);
        set_between(&m, &mut d, p("U12.s_child"), &Value::Vector(b), &Value::Vector(a), t);
        let bound = 1e-14 * (1.0 + a.norm() + b.norm());
        prop_assert!((d.joints[k].s_parent - (a + t * (b - a))).norm() <= bound);
        prop_assert!((d.joints[k].s_child - (b + t * (a - b))).norm() <= bound);
        let axis = Vector3::from(axis);
        prop_assume!(axis.norm() > 1e-3);
        let axis = Unit::new_normalize(axis);
        let from = m.nominal.joints[k].frame_parent;
        let to = Rotation3::from_axis_angle(&axis, angle).matrix() * from;
        set_between(&m, &mut d, p("U12.frame_parent"), &Value::Frame(from), &Value::Frame(to), t);
        set_between(&m, &mut d, p("U12.frame_child"), &Value::Frame(to), &Value::Frame(from), t);
        let expected = Rotation3::from_axis_angle(&axis, t * angle).matrix() * from;
        prop_assert!((d.joints[k].frame_parent - expected).norm() < 1e-12, "{} against {}", d.joints[k].frame_parent, expected);
        let back = Rotation3::from_axis_angle(&axis, (1.0 - t) * angle).matrix() * from;
        prop_assert!((d.joints[k].frame_child - back).norm() < 1e-12, "{} against {}", d.joints[k].frame_child, back);
    }
}

/// Every nearest feasible design a request gets assembles when it is taken: random changes of
/// the four-bar's coupler attachment and of a mobile two-loop mechanism's attachments (one
/// degree of freedom with its coordinates free) that leave no assembly get a suggestion; its
/// values, sent back as a user would (their numbers, beside the change, through the same
/// pipeline), assemble, checked by the independent closure check, with the change kept.
#[test]
fn every_nearest_feasible_design_assembles_when_taken() {
    use reassembly::reassemble::{ModeChoice, reassemble};
    let mechanisms: [(Mechanism, &str); 2] = [
        (super::common::fourbar(), "S23.s_parent"),
        (Mechanism::from_file(super::common::two_loop()).unwrap(), "Sf.s_parent"),
    ];
    let opts = SolveOptions::default();
    let mut random = proptest::test_runner::TestRng::deterministic_rng(proptest::test_runner::RngAlgorithm::ChaCha);
    for (model, parameter) in &mechanisms {
        let mut ws = SolverWorkspace::new(model);
        let start = reassembly::solver::assemble(model, &mut ws, &opts);
        assert!(start.report.converged);
        let param = reassembly::Param::parse(model, parameter).unwrap();
        let was = reassembly::params::get(model, &start.design, param).numbers();
        let mut checked = 0;
        for _ in 0..12 {
            // A move of the attachment of 1 to 8 times its length, in a random direction.
            let scale = Vector3::from_column_slice(&was).norm().max(1.0) * random.random_range(1.0..8.0);
            let dir = Vector3::new(
                random.random_range(-1.0..1.0),
                random.random_range(-1.0..1.0),
                random.random_range(-1.0..1.0),
            )
            .normalize();
            let value: Vec<f64> = (0..3).map(|k| was[k] + scale * dir[k]).collect();
            let request = Request::parse(model, &[(parameter.to_string(), value.clone())], &["q".into()]).unwrap();
            let answer = reassemble(model, &mut ws, &start.design, &request, ModeChoice::Any, &opts).unwrap();
            if answer.outcome.report.converged {
                continue;
            }
            let Some(s) = answer.nearest_feasible else { continue };
            let mut sets = vec![(parameter.to_string(), value.clone())];
            sets.extend(s.moved.iter().map(|(p, v)| (p.display(model).to_string(), v.numbers())));
            let again = Request::parse(model, &sets, &["q".into()]).unwrap();
            let taken = reassemble(model, &mut ws, &start.design, &again, ModeChoice::Any, &opts).unwrap();
            assert!(
                taken.outcome.report.converged,
                "{parameter}={value:?} with {sets:?}: {}",
                taken.outcome.report.message
            );
            assert!(independent_violation(model, &taken.outcome.design) < 1e-9, "{parameter}={value:?}");
            assert_eq!(reassembly::params::get(model, &taken.outcome.design, param).numbers(), value);
            checked += 1;
        }
        assert!(checked >= 3, "{parameter}: only {checked} impossible changes got a suggestion");
    }
}
