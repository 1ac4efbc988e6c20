//! The command line's flags and subcommands (clap), apart from what the subcommands do.

use clap::{Parser, Subcommand};

use reassembly::Mechanism;
use reassembly::params::Request;

#[derive(Parser)]
#[command(name = "reassembly", version, about = "Re-assembles closed-loop mechanisms after a design change")]
pub(super) struct Cli {
    #[command(subcommand)]
    pub(super) command: Command,
}

#[derive(Subcommand)]
pub(super) enum Command {
    /// Assemble the mechanism, apply design changes and re-assemble it.
    Solve(SolveArgs),
    /// Print the paper's Tables 2 and 3 beside this solver's values.
    Paper,
    /// Run the ROS 2 node (ROS arguments after --ros-args).
    #[cfg(feature = "ros")]
    Node(NodeArgs),
    /// Write the YAML of N spatial four-bars (the scale benchmarks' mechanisms).
    Generate(GenerateArgs),
    /// Drive one joint through a range and solve the passive joints at each step (CSV out).
    Sweep(SweepArgs),
    /// Draw the mechanism before and after a design change in three views (SVG).
    Render(RenderArgs),
    /// Write the re-assembled design back in the mechanism file's format (SDF, URDF) or YAML.
    Export(ExportArgs),
    /// Every assembly mode of the design (after the --set changes), loop by loop, nearest first.
    Modes(ModesArgs),
}

#[derive(clap::Args)]
pub(super) struct ModesArgs {
    /// The changes apply before the search; the free unknowns are the joint coordinates the
    /// modes differ in (the others held; a loop that still moves with them free has no isolated
    /// modes: hold more).
    #[command(flatten)]
    pub(super) change: ChangeArgs,
    /// Starts of the search per loop block (the design itself and pseudo-random ones).
    #[arg(long, default_value_t = 64)]
    pub(super) starts: usize,
    /// Most assemblies of the whole mechanism listed (the count is always complete).
    #[arg(long, default_value_t = 64)]
    pub(super) limit: usize,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    pub(super) json: bool,
}

/// The mechanism of a command: `--config` in any format, with a URDF's `--loops`.
#[derive(clap::Args)]
pub(super) struct ModelArgs {
    /// Mechanism file: SDFormat (.sdf), URDF (.urdf) or YAML; default: the paper's spatial
    /// four-bar.
    #[arg(long)]
    pub(super) config: Option<std::path::PathBuf>,
    /// A URDF's loop-closure file: joints in the YAML joint syntax between its links (and
    /// `initial:`, starting values of the tree joints).
    #[arg(long)]
    pub(super) loops: Option<std::path::PathBuf>,
    /// Where the initial assembly starts: JOINT.q=v1,... for a tree joint (radians, lengths),
    /// instead of the file's configuration.
    #[arg(long = "initial", value_name = "JOINT.q=V,..", allow_hyphen_values = true)]
    pub(super) initial: Vec<String>,
}

/// The mechanism, design changes and free unknowns of render, export and modes.
#[derive(clap::Args)]
pub(super) struct ChangeArgs {
    #[command(flatten)]
    pub(super) model: ModelArgs,
    /// A design change JOINT.FIELD=v1,v2,... as for solve (none: the file's design).
    #[arg(long = "set", value_name = "JOINT.FIELD=V,..", allow_hyphen_values = true)]
    pub(super) set: Vec<String>,
    /// Free unknowns (groups q, s, p and parameter names), as for solve.
    #[arg(long, default_value = "q")]
    pub(super) free: String,
}

impl ChangeArgs {
    /// The changes and the free list, checked against `model`.
    pub(super) fn request(&self, model: &Mechanism) -> Result<Request, String> {
        super::request(model, &self.set, &self.free)
    }
}

#[derive(clap::Args)]
pub(super) struct ExportArgs {
    #[command(flatten)]
    pub(super) change: ChangeArgs,
    /// sdf, urdf or yaml (default: the format of --config).
    #[arg(long)]
    pub(super) format: Option<String>,
    /// The file to write (default: standard output). A URDF's loop-closure file goes beside it,
    /// as FILE.loops.yaml.
    #[arg(long, short)]
    pub(super) output: Option<std::path::PathBuf>,
}

#[derive(clap::Args)]
pub(super) struct RenderArgs {
    #[command(flatten)]
    pub(super) change: ChangeArgs,
    /// The SVG file to write (default: standard output).
    #[arg(long, short)]
    pub(super) output: Option<std::path::PathBuf>,
    /// Draw every assembly mode of the design after the changes side by side, a row of views
    /// each, nearest first (as `reassembly modes` lists them, at most 64), instead of the design
    /// before and after.
    #[arg(long)]
    pub(super) modes: bool,
}

#[derive(clap::Args)]
pub(super) struct GenerateArgs {
    /// Number of loops.
    #[arg(long)]
    pub(super) loops: usize,
    /// chain: each loop hangs from the previous loop's rocker; independent: all on the ground.
    #[arg(long, value_parser = ["chain", "independent"], default_value = "chain")]
    pub(super) kind: String,
}

#[derive(clap::Args)]
pub(super) struct SweepArgs {
    #[command(flatten)]
    pub(super) model: ModelArgs,
    /// The driven joint (one coordinate).
    #[arg(long)]
    pub(super) drive: String,
    /// First value (radians or length).
    #[arg(long, allow_hyphen_values = true)]
    pub(super) from: f64,
    /// Last value (radians or length).
    #[arg(long, allow_hyphen_values = true)]
    pub(super) to: f64,
    /// Number of steps (values: steps + 1).
    #[arg(long, default_value_t = 10)]
    pub(super) steps: usize,
    /// Free unknowns besides the driven one (default q).
    #[arg(long, default_value = "q")]
    pub(super) free: String,
}

#[cfg(feature = "ros")]
#[derive(clap::Args)]
pub(super) struct NodeArgs {
    #[command(flatten)]
    pub(super) model: ModelArgs,
    /// Resume from this design file and write every accepted design to it (atomically).
    #[arg(long)]
    pub(super) state_file: Option<std::path::PathBuf>,
}

#[derive(clap::Args)]
pub(super) struct SolveArgs {
    #[command(flatten)]
    pub(super) model: ModelArgs,
    /// A design change JOINT.FIELD=v1,v2,... (FIELD: q, s_parent, s_child, frame_parent,
    /// frame_child; q in radians, frames as 4 Euler parameters or 9 row-major entries).
    #[arg(long = "set", value_name = "JOINT.FIELD=V,..")]
    pub(super) set: Vec<String>,
    /// Free unknowns: comma-separated groups (q, s, p) and parameter names (default q).
    #[arg(long, default_value = "q")]
    pub(super) free: String,
    /// epsilon_e: residual norm counted as assembled.
    #[arg(long)]
    pub(super) tolerance: Option<f64>,
    /// epsilon_s: largest last step counted as converged.
    #[arg(long)]
    pub(super) step_tolerance: Option<f64>,
    /// Newton steps allowed in all.
    #[arg(long)]
    pub(super) max_iterations: Option<usize>,
    /// Only the plain Newton iteration, no continuation.
    #[arg(long)]
    pub(super) no_continuation: bool,
    /// One JSON object on stdout.
    #[arg(long)]
    pub(super) json: bool,
    /// Re-run the final solve N times from the same start and add its timing to the JSON.
    #[arg(long)]
    pub(super) repeat: Option<usize>,
    /// Sensitivities to report at the result: comma-separated parameters (JOINT.FIELD).
    #[arg(long)]
    pub(super) sensitivity: Option<String>,
    /// Start from the design in this file if it exists (instead of assembling the mechanism
    /// file's estimates), and write the result to it when it converged (the node's format).
    #[arg(long)]
    pub(super) state_file: Option<std::path::PathBuf>,
    /// Start from assembly mode K of the assembled design (1: the nearest, as `modes` lists
    /// them) and keep the solve in it: no other mode is tried.
    #[arg(long, value_name = "K")]
    pub(super) mode: Option<usize>,
}
