//! Command-line interface (clap): `ferret scenes …`, `ferret bench …`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};

/// ferret: headless ObjectNav simulation and evaluation.
#[derive(Parser, Debug)]
#[command(name = "ferret", version, about)]
pub struct Cli {
    /// More log output (-v info, -vv debug).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Top-level commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Generate, check and draw scenes.
    #[command(subcommand)]
    Scenes(ScenesCommand),
    /// Throughput benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
}

/// `ferret scenes …`
#[derive(Subcommand, Debug)]
pub enum ScenesCommand {
    /// Generate procedural houses, one RON file each.
    Generate(GenerateArgs),
    /// Draw a top-down picture of a scene.
    Render(RenderArgs),
    /// Load a scene file and report what validation finds.
    Validate {
        /// Scene RON file.
        scene: PathBuf,
    },
}

/// Arguments of `ferret scenes generate`.
#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Number of houses.
    #[arg(long, default_value_t = 10)]
    pub count: u64,
    /// Batch seed: the same seed writes byte-identical files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// House generator settings (RON, `HouseConfig`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also write a top-down PNG beside each house.
    #[arg(long)]
    pub render: bool,
}

/// Arguments of `ferret scenes render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Scene RON file, or the name of a hand-made scene.
    pub scene: String,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// Pixels per metre.
    #[arg(long, default_value_t = 40.0)]
    pub scale: f32,
}

/// `ferret bench …`
#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Houses generated per second and ray casts per second.
    Scenes {
        /// Houses to generate.
        #[arg(long, default_value_t = 200)]
        houses: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
}

/// Installs the log subscriber: warnings by default, `RUST_LOG` overrides.
pub fn init_logging(verbose: u8) {
    let level = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Scenes(ScenesCommand::Generate(args)) => crate::scenes_cmd::generate(&args),
        Command::Scenes(ScenesCommand::Render(args)) => crate::scenes_cmd::render(&args),
        Command::Scenes(ScenesCommand::Validate { scene }) => crate::scenes_cmd::validate(&scene),
        Command::Bench(BenchCommand::Scenes { houses, threads }) => {
            crate::bench::scenes(houses, threads)
        }
    }
}
