//! `reassembly paper`: the paper's Tables 2 and 3 beside this solver's values, and the residual
//! the paper's own printed columns have under this model. The paper's numbers live here and in
//! the tests only; the solver knows nothing of them.

#![allow(clippy::approx_constant)] // 0.7071 is what the paper prints.

use std::fmt::Write;

use crate::model::{Design, Mechanism};
use crate::params::{self, Change, Param, Request, Value};
use crate::rotation::euler_from_matrix;
use crate::solver::{self, Outcome, SolveOptions};
use crate::{SolverWorkspace, Workspace, kinematics};

/// The paper's variables and the parameters of config/spatial_fourbar.yaml they are.
pub const Q_NAMES: [(&str, &str, usize); 4] = [("q1", "R41", 0), ("q2", "U12", 0), ("q3", "U12", 1), ("q4", "R43", 0)];
/// The paper's attachment vectors and the parameters they are.
pub const S_NAMES: [(&str, &str); 5] = [
    ("s'41", "R41.s_parent"),
    ("s'43", "R43.s_parent"),
    ("s'12", "U12.s_parent"),
    ("s'23", "S23.s_parent"),
    ("s'32", "S23.s_child"),
];
/// The paper's joint frames P1-P3 and the parameters they are.
pub const P_NAMES: [(&str, &str); 3] =
    [("P1", "R41.frame_parent"), ("P2", "U12.frame_parent"), ("P3", "R43.frame_parent")];

/// One printed column of Table 2 or 3.
pub struct Column {
    /// The column's heading.
    pub title: &'static str,
    /// The free unknowns of its solve (`q`, `s`, `p` groups).
    pub free: &'static [&'static str],
    /// q1-q4 in degrees as printed.
    pub q_deg: [f64; 4],
    /// s'41, s'43, s'12, s'23, s'32 where the paper prints them.
    pub s: Option<[[f64; 3]; 5]>,
    /// P1, P2 where the paper prints them (P3 is the change).
    pub p: Option<[[f64; 4]; 2]>,
    /// The residual norm the paper gives.
    pub residual: f64,
    /// The paper's iteration count.
    pub iterations: usize,
}

/// Table 2's estimates of q1-q4 for the initial assembly, degrees.
pub const INITIAL_ESTIMATES_DEG: [f64; 4] = [0.0, 180.0, 227.6, 208.3];
/// Table 2, column 3: the initial assembly.
pub const INITIAL_ASSEMBLY: Column = Column {
    title: "initial assembly",
    free: &["q"],
    q_deg: [0.0764, 179.8572, 227.6018, 208.1882],
    s: None,
    p: None,
    residual: 1.2547e-05,
    iterations: 1,
};

/// Table 2: s'23 from [0, -12.2, 0] to [0, -10, 0].
pub const TABLE2_CHANGE: (&str, [f64; 3]) = ("S23.s_parent", [0.0, -10.0, 0.0]);
/// Table 2, columns 4-6: the change of s'23 solved with q, with s', with both free.
pub const TABLE2: [Column; 3] = [
    Column {
        title: "q",
        free: &["q"],
        q_deg: [28.9745, 142.6831, 227.4333, 175.4225],
        s: None,
        p: None,
        residual: 7.3779e-05,
        iterations: 4,
    },
    Column {
        title: "s'",
        free: &["s"],
        q_deg: [0.0764, 179.8572, 227.6018, 208.1882],
        s: Some([
            [-0.3379, -0.3831, 0.2039],
            [-3.6621, -8.1169, -0.2039],
            [2.2044, 0.3828, -0.3379],
            [0.0, -10.0, 0.0],
            [-0.2015, -7.0607, -0.3831],
        ]),
        p: None,
        residual: 2.1756e-15,
        iterations: 2,
    },
    Column {
        title: "q, s'",
        free: &["q", "s"],
        q_deg: [15.3243, 160.2042, 227.5725, 190.5807],
        s: Some([
            [-0.1102, -0.1948, 0.1181],
            [-3.8898, -8.3052, -0.1181],
            [2.1175, 0.1947, -0.1102],
            [0.0, -10.0, 0.0],
            [-0.0416, -7.2443, -0.1948],
        ]),
        p: None,
        residual: 6.1485e-07,
        iterations: 4,
    },
];

/// Table 3: P3 changed. The paper prints the new C43 as this matrix ...
pub const TABLE3_MATRIX: [f64; 9] = [0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0];
/// ... and as these Euler parameters, which are another rotation.
pub const TABLE3_EULER: [f64; 4] = [0.0, 0.7071, 0.7071, 0.0];
/// Table 3: the change of C43 solved with q, with q and s', with q, s' and P free.
pub const TABLE3: [Column; 3] = [
    Column {
        title: "q",
        free: &["q"],
        q_deg: [247.9598, -44.4288, -224.4808, 190.7124],
        s: None,
        p: None,
        residual: 1.1235e-4,
        iterations: 34,
    },
    Column {
        title: "q, s'",
        free: &["q", "s"],
        q_deg: [-64.4176, 281.3515, 55.9736, 120.2919],
        s: Some([
            [-0.0670, 0.3966, 0.4846],
            [-3.9331, -8.8966, -0.4846],
            [2.9719, -0.2223, -0.0670],
            [0.3487, -7.2995, 0.0077],
            [-0.2023, -5.9993, 0.4846],
        ]),
        p: None,
        residual: 4.8947e-07,
        iterations: 12,
    },
    Column {
        title: "q, s', p",
        free: &["q", "s", "p"],
        q_deg: [4.7796, 190.5383, 224.9965, 200.8773],
        s: Some([
            [-0.1429, -0.2572, -0.0608],
            [-3.8571, -8.2428, 0.0608],
            [1.7320, -0.0752, -0.0214],
            [-0.2337, -11.976, -0.0508],
            [-0.0153, -7.3014, -0.0608],
        ]),
        p: Some([[-0.1111, 0.4933, 0.5690, 0.6485], [0.8759, -0.4289, 0.1490, 0.1631]]),
        residual: 2.7985e-06,
        iterations: 8,
    },
];

fn param(model: &Mechanism, name: &str) -> Param {
    Param::parse(model, name).expect("the paper's mechanism has this parameter")
}

/// The paper's variables of a design: q in degrees, s', P.
pub fn variables(model: &Mechanism, d: &Design) -> ([f64; 4], [[f64; 3]; 5], [[f64; 4]; 3]) {
    let q = Q_NAMES.map(|(_, j, k)| model.q_of(d, model.joint_index(j).expect("joint"))[k].to_degrees());
    let s = S_NAMES.map(|(_, n)| match params::get(model, d, param(model, n)) {
        Value::Vector(v) => [v.x, v.y, v.z],
        _ => unreachable!(),
    });
    let p = P_NAMES.map(|(_, n)| match params::get(model, d, param(model, n)) {
        Value::Frame(m) => euler_from_matrix(&m),
        _ => unreachable!(),
    });
    (q, s, p)
}

/// A design with the paper's printed values of a column put in (q, and s' and P where printed).
pub fn design_of(model: &Mechanism, base: &Design, c: &Column) -> Design {
    let mut d = base.clone();
    for ((_, j, k), v) in Q_NAMES.iter().zip(c.q_deg) {
        let off = model.joints[model.joint_index(j).expect("joint")].q_offset;
        d.q[off + k] = v.to_radians();
    }
    if let Some(s) = c.s {
        for ((_, n), v) in S_NAMES.iter().zip(s) {
            params::set(model, &mut d, param(model, n), &Value::Vector(v.into()));
        }
    }
    if let Some(p) = c.p {
        for ((_, n), v) in P_NAMES.iter().zip(p) {
            let (ch, _) = Change::parse(model, n, &v).expect("near-unit Euler parameters");
            params::set(model, &mut d, ch.param, &ch.value);
        }
    }
    d
}

/// Runs one column: the change from the assembled design with the column's free groups.
pub fn run(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    start: &Design,
    change: (&str, &[f64]),
    c: &Column,
    opts: &SolveOptions,
) -> Outcome {
    let free: Vec<String> = c.free.iter().map(|s| s.to_string()).collect();
    let req = Request::parse(model, &[(change.0.to_string(), change.1.to_vec())], &free).expect("valid request");
    solver::solve(model, ws, start, &req.changes, &req.free, opts)
}

/// `||Phi||` of a design under the model.
pub fn residual_norm(model: &Mechanism, ws: &mut Workspace, d: &Design) -> f64 {
    kinematics::residual(model, d, ws);
    ws.residual.norm()
}

fn print_column(
    out: &mut String,
    model: &Mechanism,
    ws: &mut Workspace,
    title: &str,
    paper: &Column,
    ours: &Outcome,
    paper_design: &Design,
) -> std::fmt::Result {
    let (q, s, _p) = variables(model, &ours.design);
    writeln!(out, "  {title}")?;
    writeln!(out, "    {:<6} {:>30} {:>30}", "", "paper", "here")?;
    for (i, (n, _, _)) in Q_NAMES.iter().enumerate() {
        writeln!(out, "    {n:<6} {:>30.4} {:>30.4}", paper.q_deg[i], q[i])?;
    }
    if let Some(ps) = paper.s {
        for (i, (n, _)) in S_NAMES.iter().enumerate() {
            let f = |v: [f64; 3]| format!("[{:.4} {:.4} {:.4}]", v[0], v[1], v[2]);
            writeln!(out, "    {n:<6} {:>30} {:>30}", f(ps[i]), f(s[i]))?;
        }
    }
    writeln!(out, "    {:<6} {:>30.4e} {:>30.4e}", "||Phi||", paper.residual, ours.report.residual_norm)?;
    writeln!(out, "    {:<6} {:>30} {:>30}", "iter.", paper.iterations, ours.report.iterations)?;
    writeln!(out, "    the paper's printed values give ||Phi|| = {:.4e} here", residual_norm(model, ws, paper_design))?;
    Ok(())
}

/// Both tables as text (angles in degrees: a table for people).
pub fn tables() -> Result<String, String> {
    let model = Mechanism::from_yaml(crate::SPATIAL_FOURBAR_YAML).map_err(|e| e.to_string())?;
    let mut out = String::new();
    write_tables(&mut out, &model).map_err(|e| e.to_string())?;
    Ok(out)
}

fn write_tables(out: &mut String, model: &Mechanism) -> std::fmt::Result {
    let mut ws = SolverWorkspace::new(model);
    let opts = SolveOptions::default();
    writeln!(
        out,
        "Solver: tolerance ||Phi|| <= {:e}, last step <= {:e}; q3 is the universal joint's second angle.",
        opts.tolerance, opts.step_tolerance
    )?;
    let init = solver::assemble(model, &mut ws, &opts);
    writeln!(out, "\nInitial assembly from q = {INITIAL_ESTIMATES_DEG:?} deg")?;
    let pd = design_of(model, &model.nominal, &INITIAL_ASSEMBLY);
    print_column(out, model, &mut ws.kinematics, "column 3", &INITIAL_ASSEMBLY, &init, &pd)?;

    writeln!(out, "\nTable 2: {} = {:?}", TABLE2_CHANGE.0, TABLE2_CHANGE.1)?;
    for (i, c) in TABLE2.iter().enumerate() {
        let o = run(model, &mut ws, &init.design, (TABLE2_CHANGE.0, &TABLE2_CHANGE.1), c, &opts);
        let mut pd = design_of(model, &init.design, c);
        let (ch, _) = Change::parse(model, TABLE2_CHANGE.0, &TABLE2_CHANGE.1).expect("valid");
        params::set(model, &mut pd, ch.param, &ch.value);
        print_column(out, model, &mut ws.kinematics, &format!("column {} (free {})", i + 4, c.title), c, &o, &pd)?;
    }
    for (reading, values) in
        [("as the printed matrix", &TABLE3_MATRIX[..]), ("as the printed Euler parameters", &TABLE3_EULER[..])]
    {
        writeln!(out, "\nTable 3: R43.frame_parent = {values:?} ({reading})")?;
        for (i, c) in TABLE3.iter().enumerate() {
            let o = run(model, &mut ws, &init.design, ("R43.frame_parent", values), c, &opts);
            let mut pd = design_of(model, &init.design, c);
            let (ch, _) = Change::parse(model, "R43.frame_parent", values).expect("valid");
            params::set(model, &mut pd, ch.param, &ch.value);
            print_column(out, model, &mut ws.kinematics, &format!("column {} (free {})", i + 4, c.title), c, &o, &pd)?;
        }
    }
    Ok(())
}
