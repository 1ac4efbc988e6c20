//! The ROS 2 command line (`--ros-args -r __ns:=/x -r __node:=n -p name:=value --params-file F`)
//! and name resolution (`~/x`, relative, absolute, remapped). ros2-client parses none of it.

use std::path::PathBuf;

use super::core::ParamValue;

/// The command line's `--ros-args`: the node's name, namespace, remappings, parameters and log level.
#[derive(Clone, Debug, PartialEq)]
pub struct RosArgs {
    /// Absolute namespace without a trailing slash ("/" for the root).
    pub namespace: String,
    /// The node's name (`__node`, else the default).
    pub node_name: String,
    /// Name remappings `from:=to` (besides __ns and __node).
    pub remaps: Vec<(String, String)>,
    /// `-p` parameters and those of the params files, in order (later ones win).
    pub params: Vec<(String, ParamValue)>,
    /// `--params-file` files, read by [`RosArgs::load_params_files`].
    pub params_files: Vec<PathBuf>,
    /// `--log-level`, if given.
    pub log_level: Option<String>,
}

impl RosArgs {
    /// The defaults: the root namespace, no remappings or parameters.
    pub fn new(node_name: &str) -> RosArgs {
        RosArgs {
            namespace: "/".into(),
            node_name: node_name.into(),
            remaps: Vec::new(),
            params: Vec::new(),
            params_files: Vec::new(),
            log_level: None,
        }
    }

    /// Parses the arguments after `--ros-args` (up to a `--`).
    pub fn parse(default_node: &str, args: &[String]) -> Result<RosArgs, String> {
        let mut r = RosArgs::new(default_node);
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut value = |what: &str| it.next().cloned().ok_or_else(|| format!("--ros-args: {a} needs {what}"));
            match a.as_str() {
                "--" => break,
                "--ros-args" => {}
                "-r" | "--remap" => {
                    let rule = value("FROM:=TO")?;
                    let (from, to) =
                        rule.split_once(":=").ok_or_else(|| format!("--ros-args: remap '{rule}' is not FROM:=TO"))?;
                    match from {
                        "__ns" => r.namespace = normalise_namespace(to)?,
                        "__node" | "__name" => {
                            check_token(to).map_err(|e| format!("--ros-args: node name '{to}': {e}"))?;
                            r.node_name = to.into();
                        }
                        _ => r.remaps.push((from.into(), to.into())),
                    }
                }
                "-p" | "--param" => {
                    let p = value("NAME:=VALUE")?;
                    let (name, v) =
                        p.split_once(":=").ok_or_else(|| format!("--ros-args: parameter '{p}' is not NAME:=VALUE"))?;
                    r.params.push((name.into(), scalar(v)));
                }
                "--params-file" => r.params_files.push(PathBuf::from(value("a file")?)),
                "--log-level" => r.log_level = Some(value("a level")?),
                "-e" | "--enclave" => {
                    value("an enclave")?;
                }
                "--disable-rosout-logs"
                | "--enable-rosout-logs"
                | "--disable-stdout-logs"
                | "--enable-stdout-logs"
                | "--disable-external-lib-logs" => {}
                other => return Err(format!("--ros-args: unknown argument '{other}'")),
            }
        }
        Ok(r)
    }

    /// Reads the params files into `params`, before the `-p` ones (which win).
    pub fn load_params_files(&mut self) -> Result<(), String> {
        let mut from_files = Vec::new();
        for f in &self.params_files {
            let text = crate::model::file::read_bounded(f).map_err(|e| format!("params file {}: {e}", f.display()))?;
            from_files.extend(
                params_from_yaml(&text, &self.fully_qualified_node())
                    .map_err(|e| format!("params file {}: {e}", f.display()))?,
            );
        }
        from_files.append(&mut self.params);
        self.params = from_files;
        Ok(())
    }

    /// The node's fully qualified name (`/ns/node`).
    pub fn fully_qualified_node(&self) -> String {
        join(&self.namespace, &self.node_name)
    }

    /// The fully qualified name of a topic or service name as the node would use it.
    pub fn resolve(&self, name: &str) -> String {
        let expand = |n: &str| -> String {
            if let Some(rest) = n.strip_prefix("~/") {
                join(&self.fully_qualified_node(), rest)
            } else if n.starts_with('/') {
                n.to_string()
            } else {
                join(&self.namespace, n)
            }
        };
        let full = expand(name);
        for (from, to) in &self.remaps {
            if expand(from) == full {
                return expand(to);
            }
        }
        full
    }
}

fn join(ns: &str, name: &str) -> String {
    if ns == "/" { format!("/{name}") } else { format!("{ns}/{name}") }
}

fn check_token(t: &str) -> Result<(), String> {
    let ok = !t.is_empty()
        && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !t.starts_with(|c: char| c.is_ascii_digit())
        && !t.contains("__");
    if ok { Ok(()) } else { Err("letters, digits and single underscores only, not starting with a digit".into()) }
}

fn normalise_namespace(ns: &str) -> Result<String, String> {
    let trimmed = ns.trim_end_matches('/');
    let abs = if trimmed.starts_with('/') { trimmed.to_string() } else { format!("/{trimmed}") };
    if abs == "/" {
        return Ok(abs);
    }
    for tok in abs[1..].split('/') {
        check_token(tok).map_err(|e| format!("--ros-args: namespace '{ns}': {e}"))?;
    }
    Ok(abs)
}

/// A command-line value as ROS types it: bool, integer, double, a list of strings (`[a, b]`,
/// YAML), else string.
pub fn scalar(v: &str) -> ParamValue {
    let t = v.trim();
    if t.starts_with('[') && t.ends_with(']') {
        return match serde_saphyr::from_str::<serde_json::Value>(t) {
            Ok(serde_json::Value::Array(items)) => string_array(&items),
            _ => ParamValue::Other,
        };
    }
    match t {
        "true" | "True" | "TRUE" => return ParamValue::Bool(true),
        "false" | "False" | "FALSE" => return ParamValue::Bool(false),
        _ => {}
    }
    if let Ok(i) = t.parse::<i64>() {
        return ParamValue::Integer(i);
    }
    if let Ok(f) = t.parse::<f64>() {
        return ParamValue::Double(f);
    }
    let unquoted = t
        .strip_prefix('"')
        .and_then(|s| s.strip_suffix('"'))
        .or_else(|| t.strip_prefix('\'').and_then(|s| s.strip_suffix('\'')));
    ParamValue::String(unquoted.unwrap_or(t).to_string())
}

/// The parameters a ROS 2 params file gives the node `fq_node` (`/**`, `/ns/node` or `node`
/// sections, `ros__parameters` below, nested keys joined with dots).
pub fn params_from_yaml(text: &str, fq_node: &str) -> Result<Vec<(String, ParamValue)>, String> {
    let doc: serde_json::Value =
        serde_saphyr::from_str(text).map_err(|e| crate::model::file::one_line(&e.to_string()))?;
    let serde_json::Value::Object(top) = doc else { return Err("expected a map of node names".into()) };
    let base = fq_node.rsplit('/').next().unwrap_or(fq_node);
    let mut out = Vec::new();
    for (selector, section) in &top {
        let s = selector.as_str();
        let matches = s == "/**"
            || s == "**"
            || s == fq_node
            || s == base
            || s == format!("/**/{base}")
            || s.trim_start_matches('/') == fq_node.trim_start_matches('/');
        if !matches {
            continue;
        }
        let params = section.get("ros__parameters").ok_or_else(|| format!("section '{s}' has no ros__parameters"))?;
        flatten("", params, &mut out)?;
    }
    Ok(out)
}

/// A YAML list whose items are all strings (none: an empty list); any other list is of a type
/// no parameter of the node has.
fn string_array(items: &[serde_json::Value]) -> ParamValue {
    let strings: Option<Vec<String>> = items.iter().map(|v| v.as_str().map(str::to_string)).collect();
    strings.map_or(ParamValue::Other, ParamValue::StringArray)
}

fn flatten(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, ParamValue)>) -> Result<(), String> {
    use serde_json::Value as J;
    match v {
        J::Object(m) => {
            for (k, v) in m {
                let name = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&name, v, out)?;
            }
        }
        J::Bool(b) => out.push((prefix.into(), ParamValue::Bool(*b))),
        J::Number(n) => out.push((
            prefix.into(),
            match n.as_i64() {
                Some(i) => ParamValue::Integer(i),
                None => ParamValue::Double(n.as_f64().unwrap_or(f64::NAN)),
            },
        )),
        J::String(s) => out.push((prefix.into(), ParamValue::String(s.clone()))),
        J::Array(items) => out.push((prefix.into(), string_array(items))),
        J::Null => out.push((prefix.into(), ParamValue::Other)),
    }
    Ok(())
}

/// An environment variable as ROS 2 reads it: trimmed, and unset when empty.
fn set_var(env: &impl Fn(&str) -> Option<String>, k: &str) -> Option<String> {
    env(k).map(|v| v.trim().to_string()).filter(|v| !v.is_empty())
}

/// Whether the environment keeps DDS on this host, as ROS 2 reads it: `ROS_AUTOMATIC_DISCOVERY_RANGE`
/// (Iron and later: `LOCALHOST`, `SUBNET`, `SYSTEM_DEFAULT`; `OFF`, static peers only, is refused:
/// the node has no static peers), else the older `ROS_LOCALHOST_ONLY=1`.
pub fn localhost_only(env: impl Fn(&str) -> Option<String>) -> Result<bool, String> {
    let set = |k: &str| set_var(&env, k);
    match set("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref() {
        Some("LOCALHOST") => Ok(true),
        Some("OFF") => {
            Err("ROS_AUTOMATIC_DISCOVERY_RANGE=OFF (static peers only) is not supported: use LOCALHOST".into())
        }
        Some("SUBNET") | Some("SYSTEM_DEFAULT") => Ok(false),
        Some(other) => {
            Err(format!("ROS_AUTOMATIC_DISCOVERY_RANGE '{other}' is not one of LOCALHOST, SUBNET, SYSTEM_DEFAULT"))
        }
        None => Ok(set("ROS_LOCALHOST_ONLY").as_deref() == Some("1")),
    }
}

/// What the node makes of ROS 2's security variables: it has no DDS Security, so with
/// `ROS_SECURITY_ENABLE=true` the strategy decides: `Enforce` refuses to run (the error), and
/// `Permissive` (rcl's default) runs without security (the warning). Nothing otherwise.
pub fn security(env: impl Fn(&str) -> Option<String>) -> Result<Option<String>, String> {
    let set = |k: &str| set_var(&env, k);
    if set("ROS_SECURITY_ENABLE").as_deref() != Some("true") {
        return Ok(None);
    }
    match set("ROS_SECURITY_STRATEGY").as_deref() {
        Some("Enforce") => Err("ROS_SECURITY_ENABLE=true, ROS_SECURITY_STRATEGY=Enforce: this node has no DDS Security, so it does not start".into()),
        None | Some("Permissive") => Ok(Some(
            "ROS_SECURITY_ENABLE=true: this node has no DDS Security and runs without it (ROS_SECURITY_STRATEGY=Permissive; Enforce would stop it)".into(),
        )),
        Some(other) => Err(format!("ROS_SECURITY_STRATEGY '{other}' is not Enforce or Permissive")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn namespace_node_and_names() {
        let r =
            RosArgs::parse("reassembly", &s(&["-r", "__ns:=/robot", "-r", "__node:=asm", "-r", "joint_states:=/js"]))
                .unwrap();
        assert_eq!(r.fully_qualified_node(), "/robot/asm");
        assert_eq!(r.resolve("~/reassemble"), "/robot/asm/reassemble");
        assert_eq!(r.resolve("joint_states"), "/js");
        assert_eq!(r.resolve("/tf"), "/tf");
        let root = RosArgs::parse("reassembly", &[]).unwrap();
        assert_eq!(root.resolve("~/design"), "/reassembly/design");
        assert_eq!(root.resolve("joint_states"), "/joint_states");
        assert!(RosArgs::parse("n", &s(&["-r", "__node:=a b"])).is_err());
        // Namespaces: relative and trailing slashes made absolute, the root kept, each token checked.
        let ns = |v: &str| RosArgs::parse("n", &s(&["-r", &format!("__ns:={v}")])).map(|r| r.fully_qualified_node());
        assert_eq!((ns("robot/"), ns("/"), ns("/a/b")), (Ok("/robot/n".into()), Ok("/n".into()), Ok("/a/b/n".into())));
        for bad in ["/a b", "/robot/2d", "/x__y"] {
            assert!(ns(bad).is_err_and(|e| e.contains(&format!("namespace '{bad}'"))), "{bad}");
        }
        assert!(RosArgs::parse("n", &s(&["--bogus"])).is_err());
        assert!(RosArgs::parse("n", &s(&["-p"])).is_err());
    }

    #[test]
    fn parameters_and_params_files() {
        let r = RosArgs::parse(
            "n",
            &s(&["-p", "publish_rate:=5", "-p", "solver.tolerance:=1e-8", "-p", "frame_prefix:=r1/"]),
        )
        .unwrap();
        assert_eq!(r.params[0], ("publish_rate".into(), ParamValue::Integer(5)));
        assert_eq!(r.params[1], ("solver.tolerance".into(), ParamValue::Double(1e-8)));
        assert_eq!(r.params[2], ("frame_prefix".into(), ParamValue::String("r1/".into())));
        // Booleans as ROS 2 spells them on the command line.
        for (t, b) in
            [("true", true), ("True", true), ("TRUE", true), ("false", false), ("False", false), ("FALSE", false)]
        {
            assert_eq!(scalar(t), ParamValue::Bool(b), "{t}");
        }
        assert_eq!(scalar("yes"), ParamValue::String("yes".into()));
        let yaml = "/**:\n  ros__parameters:\n    publish_rate: 2.5\n    solver:\n      max_iterations: 7\nother:\n  ros__parameters:\n    publish_rate: 99.0\n";
        let p = params_from_yaml(yaml, "/reassembly").unwrap();
        assert_eq!(
            p,
            vec![
                ("publish_rate".into(), ParamValue::Double(2.5)),
                ("solver.max_iterations".into(), ParamValue::Integer(7))
            ]
        );
        assert!(params_from_yaml("[1, 2", "/n").is_err());
    }

    /// `--params-file`s are read in their order, before the `-p` parameters (which the node
    /// applies last, so that they win); a file that cannot be read is named.
    #[test]
    fn params_files_are_loaded_before_the_command_lines_parameters() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.yaml"), dir.path().join("b.yaml"));
        std::fs::write(&a, "/**:\n  ros__parameters:\n    publish_rate: 2.5\n").unwrap();
        std::fs::write(&b, "/reassembly:\n  ros__parameters:\n    solver:\n      max_iterations: 7\n").unwrap();
        let args =
            s(&["--params-file", a.to_str().unwrap(), "-p", "publish_rate:=5", "--params-file", b.to_str().unwrap()]);
        let mut r = RosArgs::parse("reassembly", &args).unwrap();
        r.load_params_files().unwrap();
        let want = vec![
            ("publish_rate".into(), ParamValue::Double(2.5)),
            ("solver.max_iterations".into(), ParamValue::Integer(7)),
            ("publish_rate".into(), ParamValue::Integer(5)),
        ];
        assert_eq!(r.params, want);
        let missing = dir.path().join("missing.yaml");
        let mut r = RosArgs::parse("reassembly", &s(&["--params-file", missing.to_str().unwrap()])).unwrap();
        let e = r.load_params_files().unwrap_err();
        assert!(e.starts_with(&format!("params file {}: ", missing.display())), "{e}");
    }

    /// The node sections a params file may give the node `/robot/asm`: every wildcard and name
    /// form ROS 2 reads, and no other node's.
    #[test]
    fn params_file_sections_select_the_node_by_every_form() {
        let section = |selector: &str| format!("\"{selector}\":\n  ros__parameters:\n    publish_rate: 3\n");
        for selector in ["/**", "**", "/robot/asm", "robot/asm", "asm", "/**/asm"] {
            let p = params_from_yaml(&section(selector), "/robot/asm").unwrap();
            assert_eq!(p, vec![("publish_rate".into(), ParamValue::Integer(3))], "{selector}");
        }
        for selector in ["/robot/other", "other", "/**/other", "/robot"] {
            assert_eq!(params_from_yaml(&section(selector), "/robot/asm").unwrap(), vec![], "{selector}");
        }
    }

    #[test]
    fn string_lists_on_the_command_line_and_in_params_files() {
        let names = |v: &[&str]| ParamValue::StringArray(s(v));
        assert_eq!(scalar("[R1, 'R 3']"), names(&["R1", "R 3"]));
        assert_eq!(scalar(" [] "), names(&[]));
        assert_eq!(scalar("[1, 2]"), ParamValue::Other);
        assert_eq!(scalar("[R1"), ParamValue::String("[R1".into()));
        let yaml = "/**:\n  ros__parameters:\n    actuated: [left, right]\n    gains: [1.0, 2.0]\n";
        let p = params_from_yaml(yaml, "/reassembly").unwrap();
        assert_eq!(p, vec![("actuated".into(), names(&["left", "right"])), ("gains".into(), ParamValue::Other)]);
    }

    #[test]
    fn security_variables() {
        let vars = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        };
        for off in [
            &[][..],
            &[("ROS_SECURITY_ENABLE", "false")],
            &[("ROS_SECURITY_ENABLE", "1"), ("ROS_SECURITY_STRATEGY", "Enforce")],
        ] {
            assert_eq!(security(vars(off)), Ok(None));
        }
        let enforce =
            security(vars(&[("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_STRATEGY", "Enforce")])).unwrap_err();
        assert!(enforce.contains("Enforce: this node has no DDS Security, so it does not start"), "{enforce}");
        for permissive in [
            &[("ROS_SECURITY_ENABLE", " true ")][..],
            &[("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_STRATEGY", "Permissive")],
        ] {
            let warning = security(vars(permissive)).unwrap().expect("a warning");
            assert!(warning.contains("runs without it"), "{warning}");
        }
        let odd = security(vars(&[("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_STRATEGY", "enforce")])).unwrap_err();
        assert!(odd.contains("'enforce' is not Enforce or Permissive"), "{odd}");
    }
}
