pub mod common;
// The modules under `cfg(feature = "cli")` run the `reassembly` binary too, which has its
// command line only with the `cli` feature (a default one); the others test the library alone.
mod allocation;
#[cfg(feature = "cli")]
mod analysis;
#[cfg(feature = "cli")]
mod cli;
mod directions;
mod errors;
#[cfg(feature = "cli")]
mod import;
mod interfaces;
mod jacobian;
mod mechanisms;
mod modes;
mod node_core;
mod paper;
mod properties;
#[cfg(feature = "cli")]
mod render;
mod repository;
#[cfg(feature = "cli")]
mod robots;
#[cfg(feature = "cli")]
mod state;
mod topology;
