//! Shared by the benchmarks that run the node binary: stopping it, percentiles.

use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// The `p` quantile (0 to 1) of sorted nanoseconds, in microseconds.
pub fn percentile(sorted: &[u64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i] as f64 / 1000.0
}

/// The node process, stopped with SIGINT (its orderly shutdown) when dropped, killed if it has
/// not ended within 5 s.
pub struct Stop(pub Child);

impl Drop for Stop {
    fn drop(&mut self) {
        let _ = Command::new("kill").arg("-INT").arg(self.0.id().to_string()).status();
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
