//! Results as JSON (the `reassembly solve --json` contract) and as a table for people.

use serde_json::{Map, Value, json};

use std::fmt::Write;

use crate::analysis::MOBILITY_MAX_UNKNOWNS;
use crate::model::{Design, Mechanism};
use crate::modes::Modes;
use crate::rotation::euler_from_matrix;
use crate::solver::Report;

/// Every joint's values: `{"R41": {"type": .., "q": [rad], "s_parent": [3], "s_child": [3],
/// "frame_parent": [e0,e1,e2,e3], "frame_child": [e0,e1,e2,e3], "cut": bool}, ..}`.
pub fn joints_json(model: &Mechanism, design: &Design) -> Value {
    let mut joints = Map::new();
    for (k, j) in model.joints.iter().enumerate() {
        let p = &design.joints[k];
        joints.insert(
            j.name.clone(),
            json!({
                "type": j.kind.name(),
                "cut": j.cut,
                "q": model.q_of(design, k),
                "s_parent": p.s_parent.as_slice(),
                "s_child": p.s_child.as_slice(),
                "frame_parent": euler_from_matrix(&p.frame_parent),
                "frame_child": euler_from_matrix(&p.frame_child),
            }),
        );
    }
    Value::Object(joints)
}

/// One SECTION of the solve output.
pub fn section_json(model: &Mechanism, design: &Design, report: &Report) -> Value {
    let cut_residuals: Map<String, Value> = model
        .cuts
        .iter()
        .zip(&report.cut_residuals)
        .map(|(c, r)| (model.joints[c.joint].name.clone(), json!(r)))
        .collect();
    json!({
        "converged": report.converged,
        "iterations": report.iterations,
        "residual_norm": report.residual_norm,
        "cut_residuals": cut_residuals,
        "stages": report.stages,
        "message": report.message,
        "joints": joints_json(model, design),
    })
}

/// The topology: cut joints (and whether they were chosen automatically) and their loops.
pub fn topology_json(model: &Mechanism) -> Value {
    let names = |chain: &[usize]| chain.iter().map(|&k| model.joints[k].name.clone()).collect::<Vec<_>>();
    let loops: Vec<Value> = model
        .cuts
        .iter()
        .map(|c| {
            json!({
                "cut": model.joints[c.joint].name,
                "automatic": model.joints[c.joint].auto_cut,
                "junction": model.bodies[c.junction],
                "parent_chain": names(&c.parent_chain),
                "child_chain": names(&c.child_chain),
            })
        })
        .collect();
    json!({ "mechanism": model.name, "loops": loops })
}

/// A table for people: angles in degrees, lengths in the model's unit.
pub fn table(model: &Mechanism, design: &Design, report: &Report) -> String {
    let mut out = format!("{}\n", report.message);
    out.push_str(&format!(
        "{:<12} {:<12} {:<28} {:<30} {:<30} {}\n",
        "joint", "type", "q (deg / length)", "s_parent", "s_child", "frame_parent [e0 e1 e2 e3]"
    ));
    let v3 = |v: &nalgebra::Vector3<f64>| format!("[{:.4} {:.4} {:.4}]", v.x, v.y, v.z);
    for (k, j) in model.joints.iter().enumerate() {
        let p = &design.joints[k];
        let q: Vec<String> = model
            .q_of(design, k)
            .iter()
            .enumerate()
            .map(|(i, v)| if j.kind.is_angle(i) { format!("{:.4}", v.to_degrees()) } else { format!("{v:.4}") })
            .collect();
        let e = euler_from_matrix(&p.frame_parent);
        let kind = if j.cut { format!("{} (cut)", j.kind.name()) } else { j.kind.name().to_string() };
        out.push_str(&format!(
            "{:<12} {:<12} {:<28} {:<30} {:<30} [{:.4} {:.4} {:.4} {:.4}]\n",
            j.name,
            kind,
            format!("[{}]", q.join(" ")),
            v3(&p.s_parent),
            v3(&p.s_child),
            e[0],
            e[1],
            e[2],
            e[3]
        ));
    }
    out
}

/// The mobility with respect to all joint coordinates.
/// Only for mechanisms of at most [`MOBILITY_MAX_UNKNOWNS`] coordinates (a dense SVD); `null`
/// for larger ones.
pub fn mobility_json(model: &Mechanism, ws: &mut crate::Workspace, design: &Design, rank_tolerance: f64) -> Value {
    if model.nq > MOBILITY_MAX_UNKNOWNS {
        return Value::Null;
    }
    let q = crate::params::group(model, "q").unwrap_or_default();
    let m = crate::analysis::mobility(model, ws, design, &q, rank_tolerance);
    json!({
        "rank": m.rank,
        "equations": m.equations,
        "coordinates": m.unknowns,
        "dof": m.dof,
        "redundant": m.redundant,
        "idle": m.idle,
        "dof_without_idle": m.dof_without_idle,
        "smallest_singular_value": m.smallest_singular_value,
        "smallest_nonzero_singular_value": m.smallest_nonzero_singular_value,
    })
}

fn coordinate_names(model: &Mechanism, qs: &[usize]) -> Vec<String> {
    qs.iter().map(|&q| model.coordinate_name(q).to_string()).collect()
}

/// The assembly modes: `{"count": n, "modes": [{"joints": {..as joints_json..}, "residual_norm",
/// "distance", "loops": [mode of each block]}, ..], "loops": [{"cuts", "coordinates", "idle",
/// "count", "starts", "converged_starts", "last_new_at", "modes": [{"q", "distance",
/// "residual_norm"}, ..]}, ..]}` (`reassembly modes --json`).
pub fn modes_json(model: &Mechanism, found: &Modes) -> Value {
    let loops: Vec<Value> = found
        .loops
        .iter()
        .map(|l| {
            json!({
                "cuts": model.cut_names(&l.cuts),
                "coordinates": coordinate_names(model, &l.coordinates),
                "idle": coordinate_names(model, &l.idle),
                "count": l.modes.len(),
                "starts": l.starts,
                "converged_starts": l.converged_starts,
                "last_new_at": l.last_new_at,
                "modes": l.modes.iter().zip(&l.distances).zip(&l.residuals)
                    .map(|((q, d), r)| json!({"q": q, "distance": d, "residual_norm": r})).collect::<Vec<_>>(),
            })
        })
        .collect();
    let listed: Vec<Value> = found
        .modes
        .iter()
        .map(|m| json!({"joints": joints_json(model, &m.design), "residual_norm": m.residual_norm, "distance": m.distance, "loops": m.of_loop}))
        .collect();
    json!({"count": found.count, "modes": listed, "loops": loops})
}

/// The assembly modes as a table for people: per block its search and a row a mode (angles in
/// degrees), then the count of the whole mechanism.
pub fn modes_table(model: &Mechanism, found: &Modes) -> String {
    let mut s = String::new();
    for l in &found.loops {
        let idle = coordinate_names(model, &l.idle);
        let _ = writeln!(
            s,
            "loop(s) closed by {}: {} mode(s) ({} starts, {} converged, the last new one at start {}){}",
            model.cut_names(&l.cuts).join(", "),
            l.modes.len(),
            l.starts,
            l.converged_starts,
            l.last_new_at,
            if idle.is_empty() { String::new() } else { format!("; idle: {}", idle.join(", ")) }
        );
        if l.coordinates.is_empty() || l.modes.is_empty() {
            continue;
        }
        let names = coordinate_names(model, &l.coordinates);
        let widths: Vec<usize> = names.iter().map(|n| n.len().max(12)).collect();
        let header: String = names.iter().zip(&widths).map(|(n, w)| format!(" {n:>w$}")).collect();
        let _ = writeln!(s, "  {:>4} {:>10} {:>10} {header}", "mode", "distance", "||Phi||");
        for (k, q) in l.modes.iter().enumerate() {
            // Degrees for angles in a table for people.
            let values: String =
                l.coordinates
                    .iter()
                    .zip(q)
                    .zip(&widths)
                    .map(|((&i, v), w)| {
                        if model.angles[i] {
                            format!(" {:>1$.4}d", v.to_degrees(), w - 1)
                        } else {
                            format!(" {v:>w$.6}")
                        }
                    })
                    .collect();
            let _ = writeln!(s, "  {:>4} {:>10.4} {:>10.2e} {values}", k + 1, l.distances[k], l.residuals[k]);
        }
    }
    let _ = writeln!(
        s,
        "{} assembly mode(s) of the whole mechanism{}",
        found.count,
        if found.modes.len() < found.count as usize {
            format!(", the nearest {} listed by --json", found.modes.len())
        } else {
            String::new()
        }
    );
    s
}

/// A nearest feasible design: `{"free": "s" | "s,p", "converged": true, "residual_norm", "size",
/// "set": {"JOINT.FIELD": [values as for --set], ..}}`, or `{"free": "s,p", "converged": false,
/// "set": {}}` when none was found.
pub fn suggestion_json(model: &Mechanism, found: Option<&crate::modes::Suggestion>) -> Value {
    match found {
        Some(s) => {
            let set: Map<String, Value> =
                s.moved.iter().map(|(p, v)| (p.display(model).to_string(), json!(v.numbers()))).collect();
            json!({"free": s.groups, "converged": true, "residual_norm": s.outcome.report.residual_norm, "size": s.size, "set": set})
        }
        None => json!({"free": "s,p", "converged": false, "set": {}}),
    }
}

/// The nearest feasible design for people: its size and the `--set` arguments that take it.
pub fn suggestion_text(model: &Mechanism, s: &crate::modes::Suggestion) -> String {
    let sets: Vec<String> = s
        .moved
        .iter()
        .map(|(p, v)| {
            format!(
                "--set {}={}",
                p.display(model),
                v.numbers().iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",")
            )
        })
        .collect();
    format!("nearest feasible design (a move of {:.6} of {}): {}\n", s.size, s.groups, sets.join(" "))
}

/// A sensitivity dx/db: `{"unknowns": [names of the rows], "matrix": [[row], ..]}`.
pub fn sensitivity_json(rows: &[String], m: &nalgebra::DMatrix<f64>) -> Value {
    let matrix: Vec<Vec<f64>> = (0..m.nrows()).map(|r| m.row(r).iter().copied().collect()).collect();
    json!({"unknowns": rows, "matrix": matrix})
}
