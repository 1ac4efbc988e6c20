//! The ROS 2 side: message mirrors, the pure request handler, command-line arguments, and the
//! node (the only module that uses ros2-client; feature `ros`).

pub mod args;
pub mod core;
pub mod msg;
#[cfg(feature = "ros")]
pub mod node;

pub use self::core::{NodeCore, Outputs, ParamValue, Settings};
