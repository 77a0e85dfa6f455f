//! `[slam]`: pass-to-pass registration and the pose graph on board
//! (bathymetric SLAM), on its own thread beside the ping path. Off unless
//! asked for: its accuracy on bare seabed is still being established, and
//! its graph is reported on health's `registration` answer, not yet
//! applied to the fused soundings.

use crate::Validator;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlamConfig {
    /// Build submaps, register overlapping ones and solve the graph.
    pub enabled: bool,
    /// Filtered swaths waiting for the graph's thread; live, one more is
    /// dropped (and counted), a replay waits instead.
    pub queue_swaths: usize,
    /// Scheduling niceness of the graph's thread (0 to 19).
    pub worker_nice: i32,
    /// Memory the graph may hold, MiB: it keeps every submap, so past
    /// this it takes no more swaths (and says so) rather than grow until
    /// the vehicle's memory runs out and the log goes with it.
    pub max_mib: usize,
}

impl Default for SlamConfig {
    fn default() -> Self {
        Self { enabled: false, queue_swaths: 200, worker_nice: 10, max_mib: 512 }
    }
}

impl SlamConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        v.int_range("slam.queue_swaths", self.queue_swaths, 1, 100_000);
        v.int_range("slam.worker_nice", self.worker_nice, 0, 19);
        v.int_range("slam.max_mib", self.max_mib, 16, 65_536);
    }
}

#[cfg(test)]
mod tests {
    use crate::validate::problems;

    #[test]
    fn off_by_default() {
        assert!(!crate::Config::default().slam.enabled);
    }

    #[test]
    fn bad_values_are_named() {
        let p =
            problems("[slam]\nenabled = true\nqueue_swaths = 0\nworker_nice = 30\nmax_mib = 1\n");
        assert!(p.contains("slam.queue_swaths = 0"), "{p}");
        assert!(p.contains("slam.worker_nice = 30"), "{p}");
        assert!(p.contains("slam.max_mib = 1"), "{p}");
        assert_eq!(problems("[slam]\nenabled = true\n"), "");
    }
}
