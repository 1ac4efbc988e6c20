//! The `reassembly` command: `solve` (offline, JSON out), `paper` (the paper's tables), `node`
//! (the ROS 2 node). Errors print once, as one `error: ...` line, with exit status 2.

use std::process::ExitCode;

use clap::Parser;

use reassembly::params::Request;

mod args;

#[cfg(feature = "ros")]
use args::NodeArgs;
use args::{Cli, Command, ExportArgs, GenerateArgs, ModelArgs, ModesArgs, RenderArgs, SolveArgs, SweepArgs};
use reassembly::{Mechanism, SolveOptions, SolverWorkspace, report, solver};

/// The request of `--set` arguments and a `--free` list, checked against `model`: the one
/// reading of both for every subcommand.
fn request(model: &Mechanism, sets: &[String], free: &str) -> Result<Request, String> {
    let sets = sets.iter().map(|s| parse_set(s)).collect::<Result<Vec<_>, _>>()?;
    Request::parse(model, &sets, &free_list(free)).map_err(|e| e.to_string())
}

/// A `--free` list's entries.
fn free_list(free: &str) -> Vec<String> {
    free.split(',').map(|s| s.trim().to_string()).collect()
}

pub fn main() -> ExitCode {
    let default_level =
        if std::env::args().nth(1).as_deref() == Some("node") { "warn,reassembly=info" } else { "warn" };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(default_level))
        .format_timestamp(None)
        .init();
    // ROS arguments follow --ros-args (up to a lone --), as for every ROS 2 executable.
    let mut args: Vec<String> = std::env::args().collect();
    let ros_args = match args.iter().position(|a| a == "--ros-args") {
        Some(i) => args.split_off(i),
        None => Vec::new(),
    };
    let cli = match Cli::try_parse_from(&args) {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    #[cfg(not(feature = "ros"))]
    let _ = ros_args;
    let result = match cli.command {
        Command::Solve(args) => solve(args),
        Command::Paper => {
            reassembly::paper::tables().map_err(Stop::Error).and_then(|t| emit(format_args!("{t}"))).map(|()| 0)
        }
        #[cfg(feature = "ros")]
        Command::Node(a) => node(a, &ros_args),
        Command::Sweep(a) => sweep(a),
        Command::Render(a) => render(a),
        Command::Generate(a) => generate(a),
        Command::Export(a) => export(a),
        Command::Modes(a) => modes(a),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        // A reader that went away (`| head`) has what it wanted: quietly, with success.
        Err(Stop::ClosedOutput) => ExitCode::SUCCESS,
        Err(Stop::Error(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// Why a command stopped early: an error (its one line), or standard output closed by its
/// reader.
enum Stop {
    Error(String),
    ClosedOutput,
}

impl From<&str> for Stop {
    fn from(e: &str) -> Stop {
        Stop::Error(e.to_string())
    }
}

impl From<String> for Stop {
    fn from(e: String) -> Stop {
        Stop::Error(e)
    }
}

/// Writes to standard output; a closed pipe is [`Stop::ClosedOutput`], not a panic.
fn emit(text: std::fmt::Arguments) -> Result<(), Stop> {
    use std::io::Write;
    match std::io::stdout().lock().write_fmt(text) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(Stop::ClosedOutput),
        Err(e) => Err(Stop::Error(format!("cannot write to standard output: {e}"))),
    }
}

/// `print!` through [`emit`], returning from the command when the output is closed.
macro_rules! out {
    ($($t:tt)*) => {
        emit(format_args!($($t)*))?
    };
}

/// `println!` through [`emit`].
macro_rules! outln {
    ($($t:tt)*) => {
        emit(format_args!("{}\n", format_args!($($t)*)))?
    };
}

fn load(args: &ModelArgs) -> Result<Mechanism, String> {
    load_with_source(args).map(|(m, _)| m)
}

/// The mechanism of `--config` (any format) and where it came from, for export.
fn load_with_source(args: &ModelArgs) -> Result<(Mechanism, reassembly::import::Source), String> {
    let (config, loops) = (args.config.as_deref(), args.loops.as_deref());
    let read = |p: &std::path::Path| {
        reassembly::model::file::read_bounded(p).map_err(|e| format!("cannot read {}: {e}", p.display()))
    };
    let text = match config {
        None => reassembly::SPATIAL_FOURBAR_YAML.to_string(),
        Some(p) => read(p)?,
    };
    let loops = loops.map(read).transpose()?;
    let mut initial = Vec::with_capacity(args.initial.len());
    for a in &args.initial {
        let (name, values) = parse_set(a).map_err(|e| e.replacen("--set", "--initial", 1))?;
        let joint = name
            .strip_suffix(".q")
            .ok_or_else(|| format!("--initial {a}: starting values are a joint's coordinates, JOINT.q=v1,..."))?;
        initial.push((joint.to_string(), values));
    }
    let imported = reassembly::import::import(config, &text, loops.as_deref())
        .and_then(|i| i.with_initial(&initial))
        .map_err(|e| e.to_string())?;
    let model = Mechanism::from_file(imported.file).map_err(|e| e.to_string())?;
    for w in &model.warnings {
        log::warn!("{w}");
    }
    Ok((model, imported.source))
}

fn parse_set(s: &str) -> Result<(String, Vec<f64>), String> {
    let (name, values) = s.split_once('=').ok_or_else(|| format!("--set {s}: expected JOINT.FIELD=v1,v2,..."))?;
    let values = values
        .split(',')
        .map(|v| v.trim().parse::<f64>().map_err(|_| format!("--set {s}: '{v}' is not a number")))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((name.trim().to_string(), values))
}

fn options(args: &SolveArgs) -> Result<SolveOptions, String> {
    let d = SolveOptions::default();
    SolveOptions {
        tolerance: args.tolerance.unwrap_or(d.tolerance),
        step_tolerance: args.step_tolerance.unwrap_or(d.step_tolerance),
        max_iterations: args.max_iterations.unwrap_or(d.max_iterations),
        continuation: !args.no_continuation,
        ..d
    }
    .validated()
    .map_err(|e| format!("--{}", e.to_string().replace('_', "-")))
}

/// What a solve found: the first assembly (from the state file or the file's estimates) and the
/// request's answer from it.
struct Solved {
    initial: solver::Outcome,
    answer: Option<reassembly::reassemble::Reassembled>,
}

impl Solved {
    /// The request's outcome, or the failed initial assembly's.
    fn result(&self) -> solver::Outcome {
        match &self.answer {
            Some(a) => a.outcome.clone(),
            None => {
                let mut r = self.initial.clone();
                r.report.message = format!("initial assembly failed: {}", self.initial.report.message);
                r
            }
        }
    }
}

fn solve(args: SolveArgs) -> Result<u8, Stop> {
    let opts = options(&args)?;
    let model = load(&args.model)?;
    let request = request(&model, &args.set, &args.free)?;
    for w in &request.warnings {
        log::warn!("{w}");
    }
    for j in model.joints.iter().filter(|j| j.auto_cut) {
        log::info!("joint {} was cut automatically", j.name);
    }
    // Every argument is read before the solve, so that a bad one leaves the state file as it is.
    let sensitivities = sensitivity_params(&model, args.sensitivity.as_deref())?;
    let mut ws = SolverWorkspace::new(&model);
    let resumed = match &args.state_file {
        Some(p) => reassembly::state::load(&model, p).map_err(|e| e.to_string())?,
        None => None,
    };
    let solved = solve_request(&model, &mut ws, resumed.as_ref(), &request, args.mode, &opts)?;
    let result = solved.result();
    if let (Some(p), true) = (&args.state_file, result.report.converged) {
        reassembly::state::save(&model, &result.design, p).map_err(|e| e.to_string())?;
    }
    if let Some(note) = solved.answer.as_ref().and_then(|a| a.mode_note.as_ref()) {
        log::warn!("{note}");
    }
    if args.json {
        let out = solve_json(&model, &mut ws, &request, &solved, &result, &sensitivities, &args, &opts)?;
        outln!("{out}");
    } else {
        out!("initial assembly: {}", report::table(&model, &solved.initial.design, &solved.initial.report));
        out!("result: {}", report::table(&model, &result.design, &result.report));
        if let Some(s) = solved.answer.as_ref().and_then(|a| a.nearest_feasible.as_ref()) {
            out!("{}", report::suggestion_text(&model, s));
        }
    }
    Ok(if result.report.converged { 0 } else { 1 })
}

/// The parameters of `--sensitivity`, each with its name as given.
fn sensitivity_params(model: &Mechanism, list: Option<&str>) -> Result<Vec<(String, reassembly::Param)>, String> {
    let Some(list) = list else { return Ok(Vec::new()) };
    list.split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|n| reassembly::Param::parse(model, n.trim()).map(|p| (n.trim().to_string(), p)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())
}

/// Assembles the start (or checks the resumed design), then answers the request from it through
/// the library's one pipeline, [`reassembly::reassemble::reassemble`].
fn solve_request(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    resumed: Option<&reassembly::Design>,
    request: &Request,
    mode: Option<usize>,
    opts: &SolveOptions,
) -> Result<Solved, String> {
    use reassembly::reassemble::{self, ModeChoice};
    let initial = reassemble::start(model, ws, resumed, &model.nominal, opts);
    let answer = if initial.report.converged {
        let choice = ModeChoice::from_number(mode);
        Some(reassemble::reassemble(model, ws, &initial.design, request, choice, opts).map_err(|e| format!("--{e}"))?)
    } else {
        None
    };
    Ok(Solved { initial, answer })
}

/// The JSON `solve --json` prints: the topology, both sections with their mobility, the mode and
/// its judgement, the nearest feasible design of a failed change, the sensitivities and the timing.
#[allow(clippy::too_many_arguments)]
fn solve_json(
    model: &Mechanism,
    ws: &mut SolverWorkspace,
    request: &Request,
    solved: &Solved,
    result: &solver::Outcome,
    sensitivities: &[(String, reassembly::Param)],
    args: &SolveArgs,
    opts: &SolveOptions,
) -> Result<serde_json::Value, String> {
    let initial = &solved.initial;
    let mut out = report::topology_json(model);
    out["free"] = request.free.iter().map(|p| p.display(model).to_string()).collect();
    out["warnings"] = model.warnings.iter().chain(&request.warnings).cloned().collect();
    out["initial_assembly"] = report::section_json(model, &initial.design, &initial.report);
    out["result"] = report::section_json(model, &result.design, &result.report);
    for (section, design) in [("initial_assembly", &initial.design), ("result", &result.design)] {
        out[section]["mobility"] = report::mobility_json(model, &mut ws.kinematics, design, opts.rank_tolerance);
    }
    if let Some(k) = args.mode {
        out["result"]["mode"] = serde_json::json!(k);
    }
    if let Some(answer) = &solved.answer {
        if let Some(changed) = answer.mode_changed {
            out["result"]["mode_changed"] = serde_json::json!(changed);
            if let Some(note) = &answer.mode_note {
                out["result"]["mode_note"] = serde_json::json!(note);
            }
        }
        if !result.report.converged {
            // What to change so that it assembles: the smallest move of the parameters the
            // request did not set, checked by solving the request with it.
            out["result"]["nearest_feasible"] = report::suggestion_json(model, answer.nearest_feasible.as_ref());
        }
    }
    if !sensitivities.is_empty() {
        let mut map = serde_json::Map::new();
        for (name, p) in sensitivities {
            let (rows, m) = reassembly::analysis::sensitivity(
                model,
                &mut ws.kinematics,
                &result.design,
                &request.free,
                *p,
                opts.rank_tolerance,
            );
            map.insert(name.clone(), report::sensitivity_json(&rows, &m));
        }
        out["result"]["sensitivity"] = serde_json::Value::Object(map);
    }
    if let Some(n) = args.repeat {
        // The allocation-free solve the benchmarks time, from the same start every time.
        let q_group = reassembly::params::group(model, "q").unwrap_or_default();
        let (start, changes, free) = if request.changes.is_empty() {
            (&model.nominal, &[][..], &q_group)
        } else {
            (&initial.design, &request.changes[..], &request.free)
        };
        let mut d = start.clone();
        out["timing"] = timing(n, || {
            d.clone_from(start);
            let _ = solver::solve_in_place(model, ws, &mut d, changes, free, opts);
        })?;
    }
    Ok(out)
}

#[cfg(feature = "ros")]
fn node(args: NodeArgs, ros_args: &[String]) -> Result<u8, Stop> {
    let ros = reassembly::ros::args::RosArgs::parse("reassembly", ros_args)?;
    let (model, source) = load_with_source(&args.model)?;
    reassembly::ros::node::run(model, source, ros, args.state_file)?;
    Ok(0)
}

fn export(args: ExportArgs) -> Result<u8, Stop> {
    use reassembly::import::{self, Format};
    let (model, source) = load_with_source(&args.change.model)?;
    let format = match &args.format {
        None => source.format(),
        Some(f) => Format::parse(f).ok_or_else(|| format!("--format {f}: sdf, urdf or yaml"))?,
    };
    let request = args.change.request(&model)?;
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&model);
    let initial = assembled(&model, &mut ws, &opts)?;
    let result = solver::solve(&model, &mut ws, &initial.design, &request.changes, &request.free, &opts);
    if !result.report.converged {
        eprintln!("error: not exported: {}", result.report.message);
        return Ok(1);
    }
    let out = import::export::export(&model, &source, &result.design, format, import::export::Placement::Solved)
        .map_err(|e| e.to_string())?;
    let write = |p: &std::path::Path, text: &str| {
        std::fs::write(p, text).map_err(|e| format!("cannot write {}: {e}", p.display()))
    };
    match &args.output {
        Some(p) => {
            write(p, &out.text)?;
            if let Some(loops) = &out.loops {
                let mut name = p.as_os_str().to_owned();
                name.push(".loops.yaml");
                write(std::path::Path::new(&name), loops)?;
            }
        }
        None => {
            out!("{}", out.text);
            if out.loops.is_some() {
                log::warn!("the loop-closure joints are written only with -o FILE (as FILE.loops.yaml)");
            }
        }
    }
    Ok(0)
}

fn render(args: RenderArgs) -> Result<u8, Stop> {
    use reassembly::render;
    let model = load(&args.change.model)?;
    let request = args.change.request(&model)?;
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&model);
    if args.modes {
        let mode_opts = reassembly::modes::ModeOptions::default();
        let found = search_modes(&model, &request, &mode_opts)?;
        if found.count == 0.0 {
            return Err(Stop::Error(no_mode(&model, &found, mode_opts.starts)));
        }
        let rows: Vec<[render::Layer; 1]> = found
            .modes
            .iter()
            .enumerate()
            .map(|(k, m)| {
                let label = format!("mode {}: distance {:.4}, ||Phi|| = {:.2e}", k + 1, m.distance, m.residual_norm);
                [render::layer(&model, &mut ws.kinematics, &m.design, &label)]
            })
            .collect();
        let rows: Vec<&[render::Layer]> = rows.iter().map(|r| &r[..]).collect();
        let title = format!("{}: {} assembly mode(s)", model.name, found.count);
        write_svg(&args.output, &render::svg_rows(&title, &rows))?;
        return Ok(0);
    }
    let initial = assembled(&model, &mut ws, &opts)?;
    let mut layers =
        vec![render::layer(&model, &mut ws.kinematics, &initial.design, &format!("{} as assembled", model.name))];
    let mut converged = true;
    if !request.changes.is_empty() {
        let o = solver::solve(&model, &mut ws, &initial.design, &request.changes, &request.free, &opts);
        converged = o.report.converged;
        let what = args.change.set.join(" ");
        let label = if converged {
            format!("after {what}")
        } else {
            format!("after {what}: NOT assembled, closest configuration (||Phi|| = {:.3e})", o.report.residual_norm)
        };
        if !converged {
            log::warn!("{}", o.report.message);
        }
        layers.push(render::layer(&model, &mut ws.kinematics, &o.design, &label));
    }
    write_svg(&args.output, &render::svg(&model.name, &layers))?;
    Ok(if converged { 0 } else { 1 })
}

/// The initial assembly of the file's design, or the error that it does not assemble.
fn assembled(model: &Mechanism, ws: &mut SolverWorkspace, opts: &SolveOptions) -> Result<solver::Outcome, Stop> {
    let initial = reassembly::reassemble::initial_assembly(model, ws, &model.nominal, opts);
    if !initial.report.converged {
        return Err(Stop::Error(format!("initial assembly failed: {}", initial.report.message)));
    }
    Ok(initial)
}

fn write_svg(output: &Option<std::path::PathBuf>, svg: &str) -> Result<(), Stop> {
    match output {
        Some(p) => std::fs::write(p, svg).map_err(|e| Stop::Error(format!("cannot write {}: {e}", p.display()))),
        None => emit(format_args!("{svg}")),
    }
}

fn sweep(args: SweepArgs) -> Result<u8, Stop> {
    let model = load(&args.model)?;
    let j = model.joint_index(&args.drive).ok_or_else(|| format!("--drive: unknown joint '{}'", args.drive))?;
    if model.joints[j].nq() != 1 {
        return Err(Stop::Error(format!(
            "--drive: joint {} has {} coordinates; drive a joint with one",
            args.drive,
            model.joints[j].nq()
        )));
    }
    if !(args.from.is_finite() && args.to.is_finite()) || args.steps == 0 || args.steps > 1_000_000 {
        return Err("--from and --to must be finite and --steps from 1 to 1000000".into());
    }
    let opts = SolveOptions::default();
    let mut ws = SolverWorkspace::new(&model);
    let initial = assembled(&model, &mut ws, &opts)?;
    // The free list with the driven joint held (checked once: the same at every step).
    let held = Request::parse(&model, &[(format!("{}.q", args.drive), vec![args.from])], &free_list(&args.free))
        .map_err(|e| e.to_string())?;
    let names: Vec<&str> =
        model.joints.iter().filter(|j| !j.cut).flat_map(|j| j.coordinate_names.iter().map(String::as_str)).collect();
    outln!("step,drive:{},converged,iterations,residual_norm,{}", args.drive, names.join(","));
    let mut design = initial.design;
    let mut all = true;
    for i in 0..=args.steps {
        let v = args.from + (args.to - args.from) * i as f64 / args.steps as f64;
        let changes = reassembly::reassemble::hold_coordinates(&model, &design, [(j, 0, v)]);
        let o = solver::solve(&model, &mut ws, &design, &changes, &held.free, &opts);
        all &= o.report.converged;
        let q: Vec<String> = o.design.q.iter().map(|x| format!("{x:.17e}")).collect();
        outln!(
            "{i},{v:.17e},{},{},{:.3e},{}",
            o.report.converged,
            o.report.iterations,
            o.report.residual_norm,
            q.join(",")
        );
        if o.report.converged {
            design = o.design;
        }
    }
    Ok(if all { 0 } else { 1 })
}

/// Median and spread of `n` runs of `f`, in nanoseconds.
fn timing(n: usize, mut f: impl FnMut()) -> Result<serde_json::Value, String> {
    if n == 0 || n > 10_000_000 {
        return Err("--repeat must be from 1 to 10000000".into());
    }
    let mut ns: Vec<u128> = (0..n)
        .map(|_| {
            let t = std::time::Instant::now();
            f();
            t.elapsed().as_nanos()
        })
        .collect();
    ns.sort_unstable();
    let at = |p: f64| ns[((n - 1) as f64 * p).round() as usize];
    Ok(serde_json::json!({"repeat": n, "median_ns": at(0.5), "p10_ns": at(0.1), "p90_ns": at(0.9)}))
}

fn generate(args: GenerateArgs) -> Result<u8, Stop> {
    if args.loops == 0 || args.loops > 100_000 {
        return Err("--loops must be from 1 to 100000".into());
    }
    let kind =
        if args.kind == "chain" { reassembly::generate::Kind::Chain } else { reassembly::generate::Kind::Independent };
    let file = reassembly::generate::fourbars(args.loops, kind);
    let yaml = reassembly::model::file::to_yaml(&file).map_err(|e| e.to_string())?;
    let header = format!(
        "# {} spatial four-bars ({}). The benchmarks apply S23_k.s_parent = [0, -10, 0] to every loop, free q.\n",
        args.loops, args.kind
    );
    // What `solve --config` takes, and nothing else: the file within the size cap, the model
    // within the model's limits.
    let limit = reassembly::model::file::MAX_FILE_BYTES;
    if header.len() + yaml.len() > limit {
        return Err(Stop::Error(format!(
            "--loops {}: the file would be {} bytes, over the {limit} bytes a mechanism file may have",
            args.loops,
            header.len() + yaml.len()
        )));
    }
    Mechanism::from_file(file).map_err(|e| format!("--loops {}: {e}", args.loops))?;
    out!("{header}");
    out!("{yaml}");
    Ok(0)
}

/// The modes of the file's design after `request`'s changes, measured from the assembled file
/// (else its estimates).
fn search_modes(
    model: &Mechanism,
    request: &Request,
    opts: &reassembly::modes::ModeOptions,
) -> Result<reassembly::modes::Modes, String> {
    let mut ws = SolverWorkspace::new(model);
    let initial = reassembly::reassemble::initial_assembly(model, &mut ws, &model.nominal, &SolveOptions::default());
    let mut design = if initial.report.converged { initial.design } else { model.nominal.clone() };
    for c in &request.changes {
        reassembly::params::set(model, &mut design, c.param, &c.value);
    }
    reassembly::modes::modes(model, &mut ws.kinematics, &design, &request.free, opts).map_err(|e| e.to_string())
}

/// The one line for a design none of whose modes closes.
fn no_mode(model: &Mechanism, found: &reassembly::modes::Modes, starts: usize) -> String {
    let none: Vec<String> =
        found.loops.iter().filter(|l| l.modes.is_empty()).flat_map(|l| model.cut_names(&l.cuts)).collect();
    format!("no assembly: the loop(s) closed by {} closed from none of {starts} starts", none.join(", "))
}

fn modes(args: ModesArgs) -> Result<u8, Stop> {
    use reassembly::modes::ModeOptions;
    let model = load(&args.change.model)?;
    let request = args.change.request(&model)?;
    if !(1..=100_000).contains(&args.starts) {
        return Err(Stop::Error(format!("--starts must be from 1 to 100000, not {}", args.starts)));
    }
    let opts = ModeOptions { starts: args.starts, limit: args.limit, ..ModeOptions::default() };
    let found = search_modes(&model, &request, &opts)?;
    if args.json {
        outln!("{}", report::modes_json(&model, &found));
    } else {
        out!("{}", report::modes_table(&model, &found));
    }
    if found.count == 0.0 {
        eprintln!("{}", no_mode(&model, &found, args.starts));
        return Ok(1);
    }
    Ok(0)
}
