//! One clock: every sensor time base mapped onto UTC with PPS.
//!
//! A [`SensorClock`] is fed *PPS pairs*: the time of a PPS edge in the
//! sensor's own time base, paired with the UTC second that edge marks (the
//! label comes from the ZDA/RMC/GGA sentence or CAN time tag that follows
//! the edge, as gpsd and chrony pair them: the edge carries the precision,
//! the message only names the second). From a sliding window of pairs it
//! fits `utc - sensor = offset + drift × (sensor - t_ref)` robustly
//! (Theil-Sen slope, median intercept, MAD sigma) and maps any sensor time
//! onto UTC with an uncertainty.
//!
//! Everything is driven by the timestamps passed in; nothing reads the
//! system clock, so a replay gives bit-identical results.
//!
//! # States and thresholds (all from [`TimeConfig`](seafuse_config::TimeConfig))
//! * [`ClockState::Unlocked`]: no usable fit (fewer than two pairs), or
//!   holdover lasted longer than `max_holdover_s`, or the fit never locked
//!   before PPS was lost. Conversions fail; callers fall back on the host
//!   receive time ([`HostLatency`]) at lower quality.
//! * [`ClockState::Locking`]: a fit exists but has fewer than
//!   `lock_min_pairs` pairs or a residual sigma above `lock_max_sigma_s`.
//! * [`ClockState::Locked`]: enough pairs, residual sigma within
//!   `lock_max_sigma_s`, last PPS no older than `pps_timeout_s`.
//! * [`ClockState::Holdover`]: was locked, last PPS older than
//!   `pps_timeout_s` but no older than `max_holdover_s`. The last fit is
//!   extrapolated; the uncertainty grows by `holdover_drift_ppm` × elapsed
//!   plus the fitted drift's own sigma × elapsed.
//!
//! # Pairs that disagree with the fit
//! A pair whose residual exceeds `outlier_threshold_s` (widened by the
//! holdover uncertainty after a PPS gap) is kept out of the fit. If its
//! residual is within that threshold of a whole non-zero number of seconds
//! it is reported as a wrong second label, otherwise as an outlier. Such
//! pairs are held as step candidates: `step_confirm_pairs` consecutive ones
//! that agree with each other mean the sensor clock really stepped (a
//! reboot, a re-set clock, a persistent label shift) and the fit restarts
//! from them, so no fit ever straddles a step.

mod fallback;
mod fit;
mod host;
mod pps;
mod receive;
mod sensor;
mod state;

pub use fallback::Clock;
pub use host::HostLatency;
pub use pps::{LabelOrder, PpsPairer};
pub use receive::ReceiveClock;
pub use sensor::SensorClock;
pub use state::{ClockCounters, ClockError, ClockState, PpsOutcome, TimeQuality, UtcTime};
