//! `cargo bench --bench solve`: the paper's design changes, one Newton iteration, the initial
//! assembly, building a workspace, the scale mechanisms of `reassembly generate`, Cassie
//! (example-robot-data's cassie_simple.sdf: `bash tests/robots/setup.sh` installs it; the
//! folder it prints may be given as REASSEMBLY_ROBOTS), and the search for every assembly mode.
//! (Kept under tests/ so that the top level stays Cargo.toml, src, msg, config, tests, README.md.)

mod handwritten;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use reassembly::generate::{Kind, design_change, fourbars};
use reassembly::kinematics::{Columns, jacobian_into};
use reassembly::params::Request;
use reassembly::solver::{SolveOptions, assemble, newton_step, solve, solve_in_place};
use reassembly::{Mechanism, SolverWorkspace};

fn request(m: &Mechanism, sets: &[(String, Vec<f64>)], free: &[&str]) -> Request {
    let free: Vec<String> = free.iter().map(|s| s.to_string()).collect();
    Request::parse(m, sets, &free).expect("valid request")
}

/// The allocation-free solve of request `r` from `start`, timed from the same start every time
/// (checked first to converge).
fn bench_change(
    c: &mut Criterion,
    name: &str,
    m: &Mechanism,
    ws: &mut SolverWorkspace,
    start: &reassembly::Design,
    r: &Request,
    opts: &SolveOptions,
) {
    assert!(solve(m, ws, start, &r.changes, &r.free, opts).report.converged, "{name}");
    let mut design = start.clone();
    c.bench_function(name, |b| {
        b.iter(|| {
            design.clone_from(start);
            solve_in_place(m, ws, &mut design, &r.changes, &r.free, opts)
        })
    });
}

fn paper(c: &mut Criterion) {
    let m = Mechanism::from_yaml(reassembly::SPATIAL_FOURBAR_YAML).unwrap();
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&m);
    let start = assemble(&m, &mut ws, &opts).design;
    let t2 = vec![("S23.s_parent".to_string(), vec![0.0, -10.0, 0.0])];
    let t3 = vec![("R43.frame_parent".to_string(), vec![0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0])];
    for (name, sets, free) in [
        ("table2/q", &t2, &["q"][..]),
        ("table2/s", &t2, &["s"]),
        ("table2/q,s", &t2, &["q", "s"]),
        ("table3/q", &t3, &["q"]),
        ("table3/q,s", &t3, &["q", "s"]),
        ("table3/q,s,p", &t3, &["q", "s", "p"]),
    ] {
        bench_change(c, name, &m, &mut ws, &start, &request(&m, sets, free), &opts);
    }
    let r = request(&m, &t2, &["q"]);
    // The yardstick (see handwritten.rs): the same change written by hand for this four-bar,
    // from the same start to the same coordinates (tests/suite/paper.rs checks that).
    let mut moved = start.clone();
    reassembly::params::set(&m, &mut moved, r.changes[0].param, &r.changes[0].value);
    let four = handwritten::FourBar::new(&m, &moved).expect("the paper's layout");
    let q0 = four.q(&start);
    c.bench_function("table2/q hand-written for the four-bar", |b| {
        b.iter(|| {
            let mut q = q0;
            four.solve(&mut q, opts.tolerance, opts.step_tolerance, 20).map(|_| q)
        })
    });
    // The same through `solve`, which also copies the design and writes the report's message.
    c.bench_function("table2/q with report", |b| b.iter(|| solve(&m, &mut ws, &start, &r.changes, &r.free, &opts)));
    // One Newton iteration (`newton_step`: residual, Jacobian, step, applied) at the changed
    // design, reset to it each time (the reset, a copy into the same memory, is included).
    let mut design = moved.clone();
    c.bench_function("one_iteration/table2 q", |b| {
        b.iter(|| {
            design.clone_from(&moved);
            newton_step(&m, &mut ws, &mut design, &r.free, &opts)
        })
    });
    // The two primitives of a Newton step (the Jacobian's columns prepared once, as the solver
    // prepares them for a free list).
    let q = reassembly::params::unknowns(&m, &r.free);
    c.bench_function("residual/four-bar", |b| {
        b.iter(|| reassembly::kinematics::residual(&m, &start, &mut ws.kinematics))
    });
    let columns = Columns::new(&m, &q, |cut| Some(m.cuts[cut].row));
    let mut j = nalgebra::DMatrix::zeros(m.nrows, q.len());
    c.bench_function("jacobian/four-bar q", |b| {
        b.iter(|| {
            jacobian_into(&m, &ws.kinematics, &columns, |r, c, v| j.view_mut((r, c), (v.len(), 1)).copy_from_slice(v))
        })
    });
    c.bench_function("initial_assembly", |b| b.iter(|| assemble(&m, &mut ws, &opts)));
    c.bench_function("workspace_new", |b| b.iter(|| SolverWorkspace::new(&m)));
}

/// Tolerance 1e-10 * sqrt(N): 1e-10 per loop (root mean square). A global 1e-10 is below the
/// rounding of 10 000 loops whose points lie up to 1e5 length units from the origin.
fn scale(c: &mut Criterion) {
    for kind in [Kind::Chain, Kind::Independent] {
        let mut g = c.benchmark_group(match kind {
            Kind::Chain => "scale/chain",
            Kind::Independent => "scale/independent",
        });
        g.sample_size(10);
        for n in [1usize, 10, 100, 1000, 10000] {
            let opts = SolveOptions { tolerance: 1e-10 * (n as f64).sqrt(), ..Default::default() };
            let m = Mechanism::from_file(fourbars(n, kind)).unwrap();
            let mut ws = SolverWorkspace::new(&m);
            let start = assemble(&m, &mut ws, &opts);
            assert!(start.report.converged);
            let r = request(&m, &design_change(n), &["q"]);
            assert!(solve(&m, &mut ws, &start.design, &r.changes, &r.free, &opts).report.converged);
            let mut design = start.design.clone();
            g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
                b.iter(|| {
                    design.clone_from(&start.design);
                    solve_in_place(&m, &mut ws, &mut design, &r.changes, &r.free, &opts)
                })
            });
        }
        g.finish();
    }
}

/// Cassie's model (example-robot-data's cassie_simple.sdf).
fn cassie_model() -> Mechanism {
    let dir = std::env::var_os("REASSEMBLY_ROBOTS").map(std::path::PathBuf::from).unwrap_or_else(|| {
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("target/robots/example-robot-data-6.0.0/cmeel.prefix/share/example-robot-data/robots")
    });
    let path = dir.join("cassie_description/robots/cassie_simple.sdf");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run bash tests/robots/setup.sh)", path.display()));
    Mechanism::from_file(reassembly::import::import(Some(&path), &text, None).unwrap().file).unwrap()
}

/// Every assembly mode (`reassembly::modes::modes`, 64 starts a block): the paper's four-bar
/// with q free (4 modes), and two loops of Cassie's left leg with three of their coordinates
/// free, the others held (the foot's: foot, crank and plantar rod, 4 modes; the knee's: ankle,
/// heel spring and achilles rod, 2 modes). The throughput is in modes found: its inverse is
/// the time per mode.
fn modes(c: &mut Criterion) {
    use reassembly::modes::{ModeOptions, modes};
    let fourbar = Mechanism::from_yaml(reassembly::SPATIAL_FOURBAR_YAML).unwrap();
    let cassie = cassie_model();
    let foot = ["left-foot-op.q", "left-crank-rod-joint.q", "left-tarsus-crank-joint.q"];
    let knee = ["left-shin-tarsus-joint.q", "left-achilles-spring-joint.q", "left-tarsus-spring-joint.q"];
    let mut group = c.benchmark_group("modes");
    group.sample_size(20);
    for (name, m, free) in [
        ("four-bar, q", &fourbar, &["q"][..]),
        ("cassie foot loop", &cassie, &foot),
        ("cassie knee loop", &cassie, &knee),
    ] {
        let mut ws = SolverWorkspace::new(m);
        let start = assemble(m, &mut ws, &SolveOptions::default()).design;
        let r = request(m, &[], free);
        let opts = ModeOptions::default();
        let count = modes(m, &mut ws.kinematics, &start, &r.free, &opts).expect("isolated modes").modes.len();
        group.throughput(criterion::Throughput::Elements(count as u64));
        group.bench_function(format!("{name} ({count} modes)"), |b| {
            b.iter(|| modes(m, &mut ws.kinematics, &start, &r.free, &opts))
        });
    }
    group.finish();
}

/// Cassie from the file's pose: the left achilles rod 1 cm longer, and the left knee driven by
/// 0.3 rad, free q (the passive joints of both loops of the leg, and every other coordinate).
fn cassie(c: &mut Criterion) {
    let m = cassie_model();
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&m);
    let start = assemble(&m, &mut ws, &opts).design;
    let spring = m.joint_index("left-achilles-spring-joint").unwrap();
    let s = start.joints[spring].s_child + nalgebra::Vector3::new(0.01, 0.0, 0.0);
    let rod = vec![("left-achilles-spring-joint.s_child".to_string(), vec![s.x, s.y, s.z])];
    let knee = vec![("left-knee-op.q".to_string(), vec![0.3])];
    for (name, sets) in [("cassie/achilles rod +1 cm, q", &rod), ("cassie/knee 0.3 rad, q", &knee)] {
        bench_change(c, name, &m, &mut ws, &start, &request(&m, sets, &["q"]), &opts);
    }
}

criterion_group!(benches, paper, scale, cassie, modes);
criterion_main!(benches);
