//! The `reassembly solve` contract: JSON shape, exit codes, one error line.

use std::process::Command;

use super::common::Scratch;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_reassembly")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// The JSON of a run that exits 0.
fn json(args: &[&str]) -> serde_json::Value {
    let (code, out, err) = run(args);
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).unwrap()
}

#[test]
fn solve_json_contract_and_values() {
    let (code, out, _) = run(&["solve", "--set", "S23.s_parent=0,-10,0", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for section in ["initial_assembly", "result"] {
        let s = &v[section];
        assert_eq!(s["converged"], true);
        assert!(s["iterations"].as_u64().unwrap() > 0);
        assert!(s["residual_norm"].as_f64().unwrap() < 1e-10);
        for j in ["R41", "U12", "R43", "S23"] {
            let jj = &s["joints"][j];
            assert_eq!(jj["s_parent"].as_array().unwrap().len(), 3);
            assert_eq!(jj["s_child"].as_array().unwrap().len(), 3);
            assert_eq!(jj["frame_parent"].as_array().unwrap().len(), 4);
            assert_eq!(jj["frame_child"].as_array().unwrap().len(), 4);
        }
    }
    let q1 = v["result"]["joints"]["R41"]["q"][0].as_f64().unwrap();
    assert!((q1.to_degrees() - 28.9745).abs() < 0.005, "radians in the JSON: {q1}");
    assert_eq!(v["result"]["joints"]["U12"]["type"], "universal");
    // Only a change that fails gets a nearest feasible design; the request asked for no mode.
    assert!(v["result"].get("nearest_feasible").is_none() && v["result"].get("mode").is_none(), "{}", v["result"]);
    assert_eq!(v["loops"][0]["cut"], "S23");
}

#[test]
fn exit_codes() {
    let (code, out, err) = run(&["solve", "--set", "S23.s_parent=0,-6,0", "--json"]);
    assert_eq!(code, 1, "no assembly exists");
    // Nor is a mode compared (or a comparison attempted and warned about) for a failed change,
    // in any mode or in the mode asked for.
    assert!(!err.contains("assembly mode"), "{err}");
    for args in [
        &["--mode", "1", "--set", "S23.s_parent=0,-6,0"][..],
        &["--mode", "1", "--max-iterations", "3", "--set", "S23.s_parent=0,-10,0"],
    ] {
        let (code, out, err) = run(&[&["solve", "--json"][..], args].concat());
        assert_eq!(code, 1, "{args:?}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert!(
            v["result"].get("mode_changed").is_none() && !err.contains("assembly mode"),
            "{args:?}: {err} {}",
            v["result"]
        );
    }
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["result"]["converged"], false);
    assert!(v["result"]["residual_norm"].as_f64().unwrap() > 1.0);
    // Nothing closes, so there is no assembly mode to compare with the start's.
    assert!(v["result"].get("mode_changed").is_none() && v["result"].get("mode_note").is_none(), "{}", v["result"]);

    for bad in [
        &["solve", "--set", "S99.s_parent=0,0,0"][..],
        &["solve", "--set", "S23.s_parent=0,nan,0"],
        &["solve", "--set", "S23.s_parent=0,0"],
        &["solve", "--set", "R43.frame_parent=1,0,0,0,2,0,0,0,1"],
        &["solve", "--free", "q,zz"],
        &["solve", "--free", "S23.q"],
        &["solve", "--tolerance", "-1"],
        &["solve", "--config", "/nonexistent/file.yaml"],
        &["solve", "--bogus"],
    ] {
        let (code, out, err) = run(bad);
        assert_eq!(code, 2, "{bad:?}");
        assert!(out.is_empty(), "{bad:?}: no JSON on stdout");
        assert!(err.lines().any(|l| l.starts_with("error")), "{bad:?}: {err}");
        assert!(!err.contains("panicked"), "{bad:?}: {err}");
    }
}

#[test]
fn broken_yaml_file_is_one_error_line() {
    let dir = Scratch::new();
    let p = dir.file("broken.yaml", "name: x\nbodies: [a, b\n");
    let (code, out, err) = run(&["solve", "--config", p.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(out.is_empty());
    assert_eq!(err.lines().filter(|l| l.starts_with("error:")).count(), 1, "{err}");
}

#[test]
fn paper_command_prints_both_tables() {
    let (code, out, _) = run(&["paper"]);
    assert_eq!(code, 0);
    assert!(out.contains("Table 2") && out.contains("Table 3"));
}

/// The solver options have one range at every entrance (SolveOptions::validated): the command
/// line, a request to the node and the node's parameters refuse the same values with the same
/// words, and accept the bounds.
#[test]
fn solver_options_have_one_range_at_every_entrance() {
    use reassembly::ros::msg::{ReassembleRequest, Time};
    use reassembly::ros::{NodeCore, ParamValue, Settings};
    let (code, _, err) = run(&["solve", "--tolerance", "1.5"]);
    assert_eq!((code, err.trim()), (2, "error: --tolerance must be in (0, 1], not 1.5"));
    let (code, _, err) = run(&["solve", "--step-tolerance", "0"]);
    assert_eq!((code, err.trim()), (2, "error: --step-tolerance must be in (0, 1], not 0"));
    assert_eq!(run(&["solve", "--tolerance", "1", "--max-iterations", "100000"]).0, 0);

    let mut core = NodeCore::new(super::common::fourbar(), Settings::default(), Time::default()).unwrap();
    let ask = |core: &mut NodeCore, tolerance: f64, timeout: f64| {
        core.reassemble(&ReassembleRequest { tolerance, timeout, dry_run: true, ..Default::default() }, Time::default())
            .0
    };
    let r = ask(&mut core, 1.5, 0.0);
    assert_eq!(r.message, "invalid request: tolerance must be in (0, 1], not 1.5 (0: the node's setting)");
    let r = ask(&mut core, 0.0, 3601.0);
    assert_eq!(r.message, "invalid request: timeout must be in (0, 3600] seconds, not 3601 (0: the node's setting)");
    assert!(ask(&mut core, 1.0, 3600.0).success);

    let e = Settings::default().set("solver.tolerance", &ParamValue::Double(1.5)).unwrap_err();
    assert_eq!(e, "solver.tolerance must be in (0, 1], not 1.5");
    let e = Settings::default().set("solver.timeout", &ParamValue::Double(3601.0)).unwrap_err();
    assert_eq!(e, "solver.timeout must be in (0, 3600] seconds, not 3601");
    let e = Settings::default().set("solver.max_iterations", &ParamValue::Integer(-5)).unwrap_err();
    assert_eq!(e, "solver.max_iterations must be in [1, 100000], not -5");
}

/// `--max-iterations` caps the Newton steps (the Table 2 change takes 5), and
/// `--no-continuation` runs the plain iteration only: on a change it cannot reach, no
/// continuation stage, where the default tries several.
#[test]
fn max_iterations_and_no_continuation_reach_the_solver() {
    let result = |args: &[&str]| {
        let (code, out, err) = run(args);
        assert!(code == 0 || code == 1, "{args:?}: {err}");
        serde_json::from_str::<serde_json::Value>(&out).unwrap()["result"].clone()
    };
    let r = result(&["solve", "--set", "S23.s_parent=0,-10,0", "--max-iterations", "2", "--mode", "1", "--json"]);
    assert_eq!((r["converged"].as_bool(), r["iterations"].as_u64()), (Some(false), Some(2)));
    let r = result(&["solve", "--set", "S23.s_parent=0,-10,0", "--max-iterations", "5", "--json"]);
    assert_eq!((r["converged"].as_bool(), r["iterations"].as_u64()), (Some(true), Some(5)));
    let plain = result(&["solve", "--set", "S23.s_parent=0,-6,0", "--no-continuation", "--json"]);
    let staged = result(&["solve", "--set", "S23.s_parent=0,-6,0", "--json"]);
    assert_eq!(plain["stages"].as_u64(), Some(0), "{plain}");
    assert!(staged["stages"].as_u64().unwrap() > 1, "{staged}");
}

/// ROS 2's security variables: the node has no DDS Security, so `Enforce` stops it before it
/// joins any DDS domain, with one line, and `Permissive` would run it (not started here).
#[test]
fn enforced_security_stops_the_node() {
    let out = Command::new(env!("CARGO_BIN_EXE_reassembly"))
        .args(["node"])
        .env("ROS_SECURITY_ENABLE", "true")
        .env("ROS_SECURITY_STRATEGY", "Enforce")
        .env("ROS_DOMAIN_ID", "231")
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.contains("DDS Security")).collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    assert!(
        errors[0].contains("ROS_SECURITY_STRATEGY=Enforce: this node has no DDS Security, so it does not start"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn a_file_that_does_not_assemble_exits_1_before_any_change() {
    // The paper's four-bar with link 2 too short in the file itself (no assembly exists, as for
    // the change to -6 above): the initial assembly fails and no change is tried on it.
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/spatial_fourbar.yaml")).unwrap();
    let short = text.replace(
        "s_parent: [0, -12.2, 0], s_child: [0, -7.4, 0], cut: true",
        "s_parent: [0, -6, 0], s_child: [0, -7.4, 0], cut: true",
    );
    assert_ne!(short, text);
    let dir = Scratch::new();
    let path = dir.file("short.yaml", &short);
    let (code, out, _) = run(&["solve", "--config", path.to_str().unwrap(), "--set", "R41.q=0.5", "--json"]);
    assert_eq!(code, 1);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["initial_assembly"]["converged"], false);
    assert_eq!(v["result"]["converged"], false);
    let message = v["result"]["message"].as_str().unwrap();
    assert!(message.starts_with("initial assembly failed: "), "{message}");
    // The result is the failed assembly itself, with no design suggested and no mode compared.
    assert_eq!(v["result"]["residual_norm"], v["initial_assembly"]["residual_norm"]);
    for absent in ["nearest_feasible", "mode_changed", "mode_note"] {
        assert!(v["result"].get(absent).is_none(), "{absent}: {}", v["result"]);
    }
}

#[test]
fn sensitivity_in_the_json_is_the_derivative_of_the_solved_coordinates() {
    let s = [0.0, -10.0, 0.0];
    let v = json(&["solve", "--set", "S23.s_parent=0,-10,0", "--sensitivity", "S23.s_parent", "--json"]);
    let sens = &v["result"]["sensitivity"]["S23.s_parent"];
    let unknowns: Vec<&str> = sens["unknowns"].as_array().unwrap().iter().map(|u| u.as_str().unwrap()).collect();
    assert_eq!(unknowns, ["R41.q", "U12.q[0]", "U12.q[1]", "R43.q"]);
    // The same coordinates, read from the joints of a solve of the design moved by h.
    let coordinates = |v: &serde_json::Value| -> Vec<f64> {
        let joint = |j: &str, k: usize| v["result"]["joints"][j]["q"][k].as_f64().unwrap();
        vec![joint("R41", 0), joint("U12", 0), joint("U12", 1), joint("R43", 0)]
    };
    let h = 1e-5;
    for axis in 0..3 {
        let at = |d: f64| {
            let mut p = s;
            p[axis] += d;
            let set = format!("S23.s_parent={},{},{}", p[0], p[1], p[2]);
            coordinates(&json(&["solve", "--set", &set, "--json"]))
        };
        let (plus, minus) = (at(h), at(-h));
        for (r, (a, b)) in plus.iter().zip(&minus).enumerate() {
            let x = sens["matrix"][r][axis].as_f64().unwrap();
            if unknowns[r] == "U12.q[1]" {
                // The idle spin (s'23 on U12's second axis): no design fixes it, so the solves
                // leave it where their paths did, and the minimum-norm sensitivity is zero.
                assert!(x.abs() < 1e-12, "{x}");
                continue;
            }
            let fd = (a - b) / (2.0 * h);
            assert!((x - fd).abs() < 1e-6, "d {}/d s_parent[{axis}]: {x} against {fd} by differences", unknowns[r]);
        }
    }
}

/// Without `--json`, a table for people: both assemblies, a row per joint with its type (a cut
/// joint says so), q in degrees and the attachments. Table 2's change: R41 at 28.9745 degrees
/// in the paper (within the 0.0031 its four-digit C12 puts it off), the JSON's radians.
#[test]
fn the_table_gives_every_joint_in_degrees() {
    let (code, out, _) = run(&["solve", "--set", "S23.s_parent=0,-10,0"]);
    assert_eq!(code, 0);
    let (initial, result) = out.split_once("result: ").expect("a result section");
    assert!(initial.starts_with("initial assembly: "), "{out}");
    let row = |section: &str, joint: &str| -> Vec<String> {
        let line = section
            .lines()
            .find(|l| l.split_whitespace().next() == Some(joint))
            .unwrap_or_else(|| panic!("no row {joint}: {section}"));
        line.split_whitespace().map(str::to_string).collect()
    };
    for joint in ["R41", "U12", "R43", "S23"] {
        row(initial, joint);
    }
    let r41 = row(result, "R41");
    assert_eq!(r41[1], "revolute");
    let q: f64 = r41[2].trim_matches(|c| c == '[' || c == ']').parse().unwrap();
    assert!((q - 28.9745).abs() < 0.005, "degrees: {q}");
    let v = json(&["solve", "--set", "S23.s_parent=0,-10,0", "--json"]);
    let radians = v["result"]["joints"]["R41"]["q"][0].as_f64().unwrap();
    assert_eq!(r41[2], format!("[{:.4}]", radians.to_degrees()), "the JSON's radians, in degrees to four places");
    let s23 = row(result, "S23");
    assert_eq!(&s23[1..6], ["spherical", "(cut)", "[]", "[0.0000", "-10.0000"]);
}

/// The JSON's mobility over every joint coordinate: the four-bar's three spherical cut
/// equations over its four coordinates (R41, U12's two, R43), one freedom, U12's spin about the
/// coupler idle. A dense SVD: given for up to 400 coordinates, `null` beyond (chains of 400 and
/// 401 revolute joints).
#[test]
fn the_json_gives_the_mobility_up_to_its_size_limit() {
    let v = json(&["solve", "--set", "S23.s_parent=0,-10,0", "--json"]);
    let m = &v["result"]["mobility"];
    let fields: Vec<&serde_json::Value> =
        ["rank", "equations", "coordinates", "dof", "redundant", "dof_without_idle"].iter().map(|k| &m[*k]).collect();
    assert_eq!(fields, [3, 3, 4, 1, 0, 0].map(serde_json::Value::from).iter().collect::<Vec<_>>(), "{m}");
    assert_eq!(m["idle"], serde_json::json!(["U12.q[1]"]));
    assert!(m["smallest_singular_value"].as_f64().unwrap() > 0.1);
    let dir = Scratch::new();
    for (n, given) in [(400, true), (401, false)] {
        let bodies: Vec<String> = (0..=n).map(|k| format!("b{k}")).collect();
        let joints: Vec<String> = (1..=n)
            .map(|k| {
                format!("  - {{name: R{k}, type: revolute, parent: b{}, child: b{k}, s_parent: [1, 0, 0]}}", k - 1)
            })
            .collect();
        let text =
            format!("name: chain\nground: b0\nbodies: [{}]\njoints:\n{}\n", bodies.join(", "), joints.join("\n"));
        let path = dir.file(&format!("chain{n}.yaml"), &text);
        let v = json(&["solve", "--config", path.to_str().unwrap(), "--json"]);
        let m = &v["result"]["mobility"];
        assert_eq!(!m.is_null(), given, "{n} coordinates: {m}");
        if given {
            assert_eq!(
                (m["coordinates"].as_u64(), m["equations"].as_u64(), m["dof"].as_u64()),
                (Some(400), Some(0), Some(400))
            );
        }
    }
}

/// An impossible change gets the nearest feasible design in the JSON: the attachments it moves
/// (their move from the design's values is its size), which, sent back with `--set` beside the
/// change, assemble.
#[test]
fn the_nearest_feasible_design_in_the_json_assembles_when_sent_back() {
    let (code, out, err) = run(&["solve", "--set", "S23.s_parent=0,-6,0", "--json"]);
    assert_eq!(code, 1, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let nf = &v["result"]["nearest_feasible"];
    assert_eq!((&nf["converged"], &nf["free"]), (&serde_json::json!(true), &serde_json::json!("s")), "{nf}");
    let mut squares = 0.0;
    let mut sets = Vec::new();
    for (name, value) in nf["set"].as_object().unwrap() {
        let (joint, field) = name.split_once('.').unwrap();
        let was = &v["initial_assembly"]["joints"][joint][field];
        let value: Vec<f64> = value.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        squares += (0..3).map(|k| (value[k] - was[k].as_f64().unwrap()).powi(2)).sum::<f64>();
        sets.push(format!("{name}={}", value.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(",")));
    }
    assert!(!sets.is_empty() && (nf["size"].as_f64().unwrap() - squares.sqrt()).abs() < 1e-12, "{nf}");
    let mut args = vec!["solve", "--set", "S23.s_parent=0,-6,0", "--json"];
    for s in &sets {
        args.extend(["--set", s.as_str()]);
    }
    let again = json(&args);
    assert_eq!(again["result"]["converged"], true);
}

/// The command line and the node are two front ends of one pipeline: the same request gives the
/// same outcome (convergence, iterations, residual, every coordinate to the bit), the same mode
/// judgement and note, and the same nearest feasible design: a change in the start's mode, one
/// in mode 2, one the start's mode does not reach (another mode), and one that does not assemble.
#[test]
fn the_command_line_and_the_node_answer_a_request_alike() {
    use reassembly::ros::msg::{DesignChange, ReassembleRequest, Time};
    use reassembly::ros::{NodeCore, Settings};
    let dir = Scratch::new();
    let other = reassembly::SPATIAL_FOURBAR_YAML
        .replace("q_deg: [0]", "q_deg: [-128.73]")
        .replace("q_deg: [180, 227.6]", "q_deg: [-62.37, 227.6]")
        .replace("q_deg: [208.3]", "q_deg: [139.17]");
    let other = dir.file("other-mode.yaml", &other);
    let cases: [(Option<&std::path::Path>, &[f64], u32); 4] = [
        (None, &[0.0, -10.0, 0.0], 0),
        (None, &[0.0, -11.9, 0.0], 2),
        (Some(&other), &[0.0, -10.0, 0.0], 0),
        (None, &[0.0, -6.0, 0.0], 0),
    ];
    let mut seen = (false, false);
    for (config, s, mode) in cases {
        let text = config.map_or(reassembly::SPATIAL_FOURBAR_YAML.to_string(), |p| std::fs::read_to_string(p).unwrap());
        let set = format!("S23.s_parent={},{},{}", s[0], s[1], s[2]);
        let mut args = vec!["solve".to_string(), "--set".into(), set.clone(), "--json".into()];
        if let Some(p) = config {
            args.extend(["--config".into(), p.to_str().unwrap().into()]);
        }
        if mode > 0 {
            args.extend(["--mode".into(), mode.to_string()]);
        }
        let (_, out, err) = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {err}"));
        let r = &v["result"];
        let mut core =
            NodeCore::new(reassembly::Mechanism::from_yaml(&text).unwrap(), Settings::default(), Time::default())
                .unwrap();
        let request = ReassembleRequest {
            changes: vec![DesignChange { parameter: "S23.s_parent".into(), value: s.to_vec() }],
            free: vec!["q".into()],
            mode,
            ..Default::default()
        };
        let (resp, _) = core.reassemble(&request, Time::default());
        let case = format!("{set} mode {mode} {config:?}");
        assert_eq!(r["converged"], resp.success, "{case}");
        assert_eq!(r["iterations"].as_u64().unwrap(), u64::from(resp.iterations), "{case}");
        assert_eq!(r["residual_norm"].as_f64().unwrap(), resp.residual_norm, "{case}");
        assert!(
            resp.message.starts_with(r["message"].as_str().unwrap()),
            "{case}: {} against {}",
            resp.message,
            r["message"]
        );
        for (name, q) in resp.joint_state.name.iter().zip(&resp.joint_state.position) {
            let (joint, k) = match name.rsplit_once('_') {
                Some((j, k)) if r["joints"].get(j).is_some() => (j, k.parse::<usize>().unwrap() - 1),
                _ => (name.as_str(), 0),
            };
            assert_eq!(r["joints"][joint]["q"][k].as_f64().unwrap(), *q, "{case}: {name}");
        }
        assert_eq!(r.get("mode_changed").and_then(|b| b.as_bool()).unwrap_or(false), resp.mode_changed, "{case}");
        assert_eq!(r.get("mode_note").and_then(|b| b.as_str()).unwrap_or(""), resp.mode_note, "{case}");
        let suggested: serde_json::Map<String, serde_json::Value> =
            resp.nearest_feasible.iter().map(|d| (d.parameter.clone(), serde_json::json!(d.value))).collect();
        match r.get("nearest_feasible") {
            Some(nf) => assert_eq!(nf["set"], serde_json::Value::Object(suggested.clone()), "{case}"),
            None => assert!(suggested.is_empty(), "{case}"),
        }
        seen.0 |= resp.mode_changed;
        seen.1 |= !suggested.is_empty();
    }
    assert_eq!(seen, (true, true), "the cases include another mode and a suggestion");
}

/// An arm whose file pose stretches it straight away from the point its tip must reach: q = 0
/// is a stationary point of the residual (the minimum-norm Newton step there is zero), and the
/// only closed configuration is the half turn (closed form: the tip at (cos q, sin q, 0) on
/// (-1, 0, 0)). The initial assembly searches, finds it, and says so; from a start given with
/// `--initial` it closes by Newton alone.
#[test]
fn an_initial_assembly_stuck_at_a_stationary_point_searches() {
    let dir = Scratch::new();
    let file = dir.file(
        "stretched.yaml",
        "name: stretched\nground: ground\nbodies: [ground, arm]\njoints:\n\
         - {name: R, type: revolute, parent: ground, child: arm, q: [0]}\n\
         - {name: S, type: spherical, parent: arm, child: ground, s_parent: [1, 0, 0], s_child: [-1, 0, 0], cut: true}\n",
    );
    let path = file.to_str().unwrap();
    let v = json(&["solve", "--config", path, "--json"]);
    let init = &v["initial_assembly"];
    assert_eq!(init["converged"], true, "{}", init["message"]);
    let q = init["joints"]["R"]["q"][0].as_f64().unwrap();
    assert!((q.abs() - std::f64::consts::PI).abs() < 1e-9, "{q}");
    assert!(init["message"].as_str().unwrap().contains("a search from 64 starts found"), "{}", init["message"]);
    let v = json(&["solve", "--config", path, "--initial", "R.q=2.5", "--json"]);
    let init = &v["initial_assembly"];
    assert_eq!(init["converged"], true);
    assert!((init["joints"]["R"]["q"][0].as_f64().unwrap() - std::f64::consts::PI).abs() < 1e-9);
    assert!(!init["message"].as_str().unwrap().contains("search"), "{}", init["message"]);
    // No closed configuration at all (the point out of reach): the closest one found, with its
    // residual, and exit 1.
    let far = dir.file(
        "far.yaml",
        &std::fs::read_to_string(&file).unwrap().replace("s_child: [-1, 0, 0]", "s_child: [-3, 0, 0]"),
    );
    let (code, out, _) = run(&["solve", "--config", far.to_str().unwrap(), "--json"]);
    assert_eq!(code, 1);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let init = &v["initial_assembly"];
    assert_eq!(init["converged"], false);
    // The closest configuration: the arm pointing at the point, 2 away from it.
    assert!((init["residual_norm"].as_f64().unwrap() - 2.0).abs() < 1e-6, "{}", init["residual_norm"]);
    assert!(
        init["message"].as_str().unwrap().contains("found no closed configuration: the closest has ||Phi|| = 2.000e0"),
        "{}",
        init["message"]
    );
}

/// A reader that closes the pipe (`| head -2`) ends the command quietly with success, as for
/// every command-line tool of the kind: no panic, no error line. Every command that prints, its
/// standard output a pipe whose reading end is closed before it writes (so the first write
/// fails, however little it prints), and one reader that goes away after a line of a long sweep.
#[test]
fn a_closed_output_ends_the_command_quietly() {
    use std::io::{BufRead, BufReader};
    for args in [
        &[
            "sweep",
            "--config",
            "config/bennett.yaml",
            "--drive",
            "R1",
            "--from",
            "0.2",
            "--to",
            "1.2",
            "--steps",
            "100",
        ][..],
        &["generate", "--loops", "50", "--kind", "chain"],
        &["paper"],
        &["solve", "--set", "S23.s_parent=0,-10,0"],
        &["solve", "--json", "--set", "S23.s_parent=0,-10,0", "--sensitivity", "S23.s_parent"],
        &["modes"],
        &["modes", "--json"],
        &["render", "--modes"],
        &["render"],
        &["export", "--format", "yaml"],
    ] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = Command::new(env!("CARGO_BIN_EXE_reassembly"))
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(writer)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
        assert!(!err.contains("panicked") && !err.contains("error"), "{args:?}: {err}");
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_reassembly"))
        .args([
            "sweep",
            "--config",
            "config/bennett.yaml",
            "--drive",
            "R1",
            "--from",
            "0.2",
            "--to",
            "1.2",
            "--steps",
            "100000",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut header = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut header).unwrap();
    assert!(header.starts_with("step,drive:R1,converged"), "{header}");
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
}

/// A file over the size cap is refused in one line before it is read: by its size (a sparse
/// file of 1 GiB, which no reader holds in memory here), and for a file of no known size
/// (`/dev/zero`, endless) after one byte more than the cap; for the mechanism, the loop-closure
/// and the state file alike.
#[test]
fn files_over_the_size_cap_are_refused_before_they_are_read() {
    let dir = Scratch::new();
    let big = dir.join("big.yaml");
    std::fs::File::create(&big).unwrap().set_len(1 << 30).unwrap();
    let big = big.to_str().unwrap();
    let cases: [&[&str]; 4] = [
        &["solve", "--config", big],
        &["solve", "--config", "/dev/zero"],
        &["solve", "--state-file", big],
        &["solve", "--config", "config/bennett.yaml", "--loops", "/dev/zero"],
    ];
    for args in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_reassembly"))
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        let last = err.lines().last().unwrap_or("");
        assert!(last.starts_with("error: ") && last.contains("file is larger than 67108864 bytes"), "{args:?}: {err}");
    }
}

/// `generate` writes what `solve` reads and nothing else: a chain of four-bars has three bodies
/// a loop besides the ground, so 66 666 loops (199 999 bodies) are the most the model's limit of
/// 200 000 bodies takes; one loop more is refused in one line, before anything is written.
#[test]
fn generate_accepts_what_solve_accepts() {
    let (code, out, err) = run(&["generate", "--loops", "66667"]);
    assert_eq!((code, out.as_str(), err.lines().count()), (2, "", 1), "{err}");
    assert!(err.starts_with("error: --loops 66667: mechanism: 200002 bodies"), "{err}");
    let (code, out, err) = run(&["generate", "--loops", "66666"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.len() <= reassembly::model::file::MAX_FILE_BYTES, "{}", out.len());
    // Its bodies, counted in the text: the ground and three a loop.
    let bodies = out.split("\njoints:").next().unwrap().lines().filter(|l| l.starts_with("- ")).count();
    assert_eq!(bodies, 199_999);
}
