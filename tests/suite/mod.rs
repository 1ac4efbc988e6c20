pub mod common;
mod cli;
mod interfaces;
mod node_core;
mod jacobian;
mod mechanisms;
mod paper;
mod properties;
mod topology;
