//! ferret — a headless simulator and evaluation harness for zero-shot object-goal navigation.
//!
//! This crate is the application: the command line, scene batches and benchmarks. The static
//! world lives in [`ferret_scenes`].

pub mod bench;
pub mod cli;
pub mod scenes_cmd;

pub use ferret_scenes as scenes;
