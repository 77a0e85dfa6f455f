//! What health's `registration` answer says of the pose graph (`graph`).

use super::survey::SlamCounts;
use serde::{Deserialize, Serialize};

/// The graph as the on-board SLAM thread last left it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GraphHealth {
    /// The graph's thread is running (false once it ended, or if it failed).
    pub running: bool,
    /// It reached `[slam] max_mib` and takes no more swaths.
    pub full: bool,
    pub submaps: u64,
    pub closures_accepted: u64,
    pub closures_rejected: u64,
    /// Of the rejected: registered, but no direction was constrained
    /// (flat seabed).
    pub closures_degenerate: u64,
    /// Registered, constraining one horizontal direction only (ripples, a
    /// slope), and held out of the graph until enough new submaps agree.
    pub closures_held: u64,
    /// Submaps left out because the swaths' clock went back.
    pub submaps_out_of_order: u64,
    pub last_solve_iterations: u64,
    pub last_solve_converged: bool,
    /// The last solve's residual norm relative to its right-hand side's
    /// (null when not finite, which JSON cannot say).
    pub last_solve_relative_residual: Option<f64>,
    /// Host time the last submap took, registrations and solve together,
    /// milliseconds: what the payload computer spends per update.
    pub last_update_ms: f64,
    /// Memory the submaps and the graph hold.
    pub bytes: u64,
    /// Swaths the graph's thread never saw (its queue was full, live).
    pub dropped_swaths: u64,
}

impl GraphHealth {
    pub fn new(counts: &SlamCounts, bytes: usize, last_update_ms: f64) -> Self {
        let n = |v: usize| v as u64;
        GraphHealth {
            running: false,
            full: false,
            submaps: n(counts.submaps),
            closures_accepted: n(counts.closures_accepted),
            closures_rejected: n(counts.closures_rejected),
            closures_degenerate: n(counts.closures_degenerate),
            closures_held: n(counts.closures_held),
            submaps_out_of_order: n(counts.submaps_out_of_order),
            last_solve_iterations: n(counts.last_solve.iterations),
            last_solve_converged: counts.last_solve.converged,
            last_solve_relative_residual: Some(counts.last_solve.relative_residual)
                .filter(|r| r.is_finite()),
            last_update_ms,
            bytes: n(bytes),
            dropped_swaths: 0,
        }
    }
}
