pub mod common;
mod cli;
mod jacobian;
mod mechanisms;
mod paper;
mod properties;
mod topology;
