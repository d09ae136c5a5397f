//! ferret — a headless simulator and evaluation harness for zero-shot object-goal navigation.
//!
//! This crate is the application: the command line, suites, episode preparation, the batch
//! runner, results and benchmarks. The static world is [`ferret_scenes`], the ECS data
//! [`ferret_components`], the behaviour [`ferret_systems`].

pub mod batch_env;
pub mod bench;
pub mod charts;
pub mod cli;
pub mod episodes;
pub mod fidelity;
pub mod habitat;
pub mod overrides;
pub mod peanut;
pub mod progress;
pub mod render_check;
pub mod replay;
pub mod report;
pub mod results;
pub mod run_folder;
pub mod run_meta;
pub mod runner;
pub mod scenes_cmd;
pub mod shard;
pub mod slurm;
pub mod suite;
pub mod sweep;
pub mod train;

pub use ferret_components as components;
pub use ferret_scenes as scenes;
pub use ferret_systems as systems;
