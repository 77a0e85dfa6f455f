//! The fixed-lag `/mbes/fused`: each swath waits, at most `fused_lag_s` of
//! data time (or `fused_return_wait_s` after a gap, below), for the next
//! accepted update at or after its ping, and then takes the blend of the
//! updates on either side
//! ([`crate::fusion::blend`], the finished log's rule), or, with a loss
//! between them, the nearer one carried to the ping
//! ([`crate::fusion::across_loss`]). A swath no update
//! reaches within the lag takes the causal rule: the latest accepted
//! update at or before its ping, carried forward at its drift rate
//! ([`super::Tracker::correction_at`]).
//!
//! Why wait: the drift rate fitted with an update is off by a millimetre
//! or two a second, so a carried-forward correction grows wrong until the
//! next update, most on the first pings after a gap; the update after the
//! ping measures the navigation there instead of predicting it. At 2 Hz
//! updates a lag of one second costs `/mbes/fused` alone a second (up to
//! six after a gap, below); the ping path, the processed topics and the
//! health answer never wait.
//!
//! Back over the model after a turn or a loss, the update in force is
//! seconds old and the next one comes only once enough of the new pass is
//! in the map (seconds more at the model's edge): a swath whose latest
//! accepted update is older than the lag waits up to `fused_return_wait_s`
//! instead, so the first pings of a pass take the update measured with them
//! rather than the old one carried across the gap at a rate the current
//! has since changed. Off the model, `/mbes/fused` runs that much late.
//!
//! Pure and driven by data time only (the newest swath's time decides when
//! the lag has run out), so a replay releases the same swaths with the same
//! corrections as the live run, bit for bit. Feed it as the worker does:
//! the update a swath triggers (its time is the swath's) before the swath.

use super::tracker::{self, Mat4, TrackState, Update};
use crate::sounding::Swath;
use std::collections::VecDeque;
use std::sync::Arc;

/// Pings per second the pending queue is sized for: above the MB2250's 30,
/// so only data whose clock stands still (the lag then never runs out) is
/// released early, carried forward, instead of piling up.
pub const MAX_PING_RATE_HZ: f64 = 50.0;

/// The correction a released swath gets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaggedCorrection {
    /// Row-major 4×4, raw → corrected, at the ping.
    pub correction: Mat4,
    /// The latest accepted update at or before the ping.
    pub earlier_utc_ns: i64,
    /// The accepted update after the ping, within the lag, blended with the
    /// earlier one (or, across a loss, carried back to the ping when it is
    /// the nearer: [`crate::fusion::across_loss`]); `None`: the earlier one
    /// carried forward.
    pub later_utc_ns: Option<i64>,
}

impl LaggedCorrection {
    /// The update the correction leans on most recently: the later one when
    /// blended, else the one carried forward.
    pub fn latest_utc_ns(&self) -> i64 {
        self.later_utc_ns.unwrap_or(self.earlier_utc_ns)
    }
}

/// A swath whose wait is over; `correction` is `None` before the first
/// accepted update.
#[derive(Debug, Clone)]
pub struct Released {
    pub swath: Arc<Swath>,
    pub correction: Option<LaggedCorrection>,
}

/// An accepted update, as much of it as a correction needs.
#[derive(Debug, Clone, Copy)]
struct Held {
    time_ns: i64,
    transform: Mat4,
    drift_mps: [f64; 3],
    max_extrapolation_s: f64,
    /// The tracker was lost between the accepted update before and this one.
    after_loss: bool,
}

impl Held {
    fn carried(&self) -> crate::fusion::Carried<'_> {
        crate::fusion::Carried {
            time_utc_ns: self.time_ns,
            transform: &self.transform,
            drift_mps: &self.drift_mps,
            max_extrapolation_s: self.max_extrapolation_s,
        }
    }
}

#[derive(Debug, Clone)]
pub struct FixedLag {
    lag_ns: i64,
    /// The wait of a swath whose latest accepted update is older than the lag.
    return_ns: i64,
    max_pending: usize,
    pending: VecDeque<Arc<Swath>>,
    /// By time; two at one time keep arrival order (the later wins, as in
    /// `CorrectionTrack`).
    accepted: VecDeque<Held>,
    newest_ns: Option<i64>,
    /// An update since the last accepted one said the tracker was lost.
    lost: bool,
}

impl FixedLag {
    /// `lag_s`: how long a swath may wait, seconds of data time (0: the
    /// causal carry-forward, each swath released as it comes).
    pub fn new(lag_s: f64) -> Self {
        Self::with_return_wait(lag_s, 0.0)
    }

    /// As [`FixedLag::new`], and a swath whose latest accepted update is
    /// older than `lag_s` waits up to `return_wait_s` (never less than
    /// `lag_s`) for the next one. With a lag shorter than the update
    /// period, that is every swath between updates; `lag_s` 0 is the
    /// causal rule whatever `return_wait_s`.
    pub fn with_return_wait(lag_s: f64, return_wait_s: f64) -> Self {
        let seconds = |x: f64| if x.is_finite() { x.max(0.0) } else { 0.0 };
        let lag_s = seconds(lag_s);
        // No lag is the causal rule: nothing waits, after a gap or not.
        let return_s = if lag_s > 0.0 { seconds(return_wait_s).max(lag_s) } else { 0.0 };
        let max_pending = ((return_s * MAX_PING_RATE_HZ).ceil() as usize).saturating_add(1);
        FixedLag {
            lag_ns: (lag_s * 1e9).round() as i64,
            return_ns: (return_s * 1e9).round() as i64,
            max_pending,
            pending: VecDeque::with_capacity(max_pending.min(1024)),
            accepted: VecDeque::new(),
            newest_ns: None,
            lost: false,
        }
    }

    pub fn push_swath(&mut self, swath: Arc<Swath>) {
        let t = swath.time_utc_ns;
        self.newest_ns = Some(self.newest_ns.map_or(t, |n| n.max(t)));
        self.pending.push_back(swath);
    }

    /// Takes every update: only accepted ones are ever applied, the others
    /// tell where the tracker lost the model (never blended across).
    pub fn push_update(&mut self, u: &Update) {
        if !u.accepted {
            self.lost |= matches!(u.state, TrackState::Lost | TrackState::Searching);
            return;
        }
        let held = Held {
            time_ns: u.time_utc_ns,
            transform: tracker::rows(&u.transform),
            drift_mps: u.drift_mps,
            max_extrapolation_s: u.max_extrapolation_s,
            after_loss: std::mem::take(&mut self.lost),
        };
        let at = self.accepted.partition_point(|h| h.time_ns <= held.time_ns);
        self.accepted.insert(at, held);
    }

    /// Swaths waiting.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Accepted updates held for the waiting swaths.
    pub fn held_updates(&self) -> usize {
        self.accepted.len()
    }

    /// The swaths whose wait is over, in swath order, each with its correction.
    pub fn ready(&mut self) -> Vec<Released> {
        let mut out = Vec::new();
        while let Some(front) = self.pending.front() {
            let t = front.time_utc_ns;
            let wait = self.wait_ns(self.earlier(t), t);
            let lag_out = self.newest_ns.is_some_and(|n| n.saturating_sub(t) >= wait);
            let full = self.pending.len() > self.max_pending;
            if !(lag_out || full || self.later_within(t, wait).is_some()) {
                break;
            }
            if let Some(r) = self.release_front() {
                out.push(r);
            }
        }
        self.prune();
        out
    }

    /// Every waiting swath, with what is known now (end of stream).
    pub fn finish(&mut self) -> Vec<Released> {
        let mut out = Vec::with_capacity(self.pending.len());
        while let Some(r) = self.release_front() {
            out.push(r);
        }
        self.prune();
        out
    }

    fn release_front(&mut self) -> Option<Released> {
        let swath = self.pending.pop_front()?;
        let correction = self.correction_at(swath.time_utc_ns);
        Some(Released { swath, correction })
    }

    /// The latest accepted update at or before `t`.
    fn earlier(&self, t: i64) -> Option<&Held> {
        let n = self.accepted.partition_point(|h| h.time_ns <= t);
        self.accepted.get(n.checked_sub(1)?)
    }

    /// How long a swath at `t` may wait, given the latest accepted update
    /// at or before it: the lag, or the return wait when that update is
    /// older than the lag. Fed in time order (updates before the swaths
    /// they are due at, as the worker does), this never changes once the
    /// swath is in.
    fn wait_ns(&self, earlier: Option<&Held>, t: i64) -> i64 {
        match earlier {
            Some(a) if t.saturating_sub(a.time_ns) > self.lag_ns => self.return_ns,
            _ => self.lag_ns,
        }
    }

    /// The first accepted update after `t` and within `wait` of it.
    fn later_within(&self, t: i64, wait: i64) -> Option<&Held> {
        let n = self.accepted.partition_point(|h| h.time_ns < t);
        self.accepted.get(n).filter(|h| h.time_ns.saturating_sub(t) <= wait)
    }

    fn correction_at(&self, t: i64) -> Option<LaggedCorrection> {
        let n = self.accepted.partition_point(|h| h.time_ns <= t);
        let a = self.accepted.get(n.checked_sub(1)?)?;
        let wait = self.wait_ns(Some(a), t);
        let b = self.accepted.get(n).filter(|b| b.time_ns.saturating_sub(t) <= wait);
        // An update at the ping itself is the correction there, whichever follows.
        match b {
            // Across a loss: the nearer of the two, carried to the ping.
            Some(b) if a.time_ns < t && b.after_loss => {
                let (later, correction) = crate::fusion::across_loss(a.carried(), b.carried(), t);
                Some(LaggedCorrection {
                    correction,
                    earlier_utc_ns: a.time_ns,
                    later_utc_ns: later.then_some(b.time_ns),
                })
            }
            Some(b) if a.time_ns < t => Some(LaggedCorrection {
                correction: crate::fusion::blend(
                    (a.time_ns, &a.transform),
                    (b.time_ns, &b.transform),
                    t,
                ),
                earlier_utc_ns: a.time_ns,
                later_utc_ns: Some(b.time_ns),
            }),
            _ => Some(LaggedCorrection {
                correction: a.carried().forward_to(t),
                earlier_utc_ns: a.time_ns,
                later_utc_ns: None,
            }),
        }
    }

    /// Keeps the updates a waiting or a coming swath can still use: the
    /// latest at or before the oldest of them, and everything after.
    fn prune(&mut self) {
        let Some(oldest) = self.pending.front().map(|s| s.time_utc_ns).or(self.newest_ns) else {
            return;
        };
        let n = self.accepted.partition_point(|h| h.time_ns <= oldest);
        let drop = n.saturating_sub(1);
        self.accepted.drain(..drop);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::onboard::TrackState;

    const S: i64 = 1_000_000_000;

    fn swath(ping: u32, time_utc_ns: i64) -> Arc<Swath> {
        let pose = crate::sounding::VehiclePose::default();
        Arc::new(Swath { ping, time_utc_ns, pose, utm_zone: 33, soundings: Vec::new() })
    }

    /// An update shifting easting by `east` m, with a drift rate.
    fn update(time_utc_ns: i64, east: f64, drift: f64, accepted: bool) -> Update {
        let mut transform = [0.0; 16];
        for k in 0..4 {
            transform[k * 5] = 1.0;
        }
        transform[3] = east;
        Update {
            time_utc_ns,
            state: TrackState::Tracking,
            accepted,
            reason: None,
            transform,
            covariance: vec![0.0; 36],
            fitness: 1.0,
            inlier_rmse: 0.0,
            correspondences: 0,
            degenerate: Vec::new(),
            soundings_in_map: 0,
            overlap: 0,
            seconds: 0.0,
            kind: "refine",
            jump_sigma: None,
            centre_utm: [0.0; 3],
            drift_mps: [drift, 0.0, 0.0],
            max_extrapolation_s: 60.0,
        }
    }

    fn east(r: &Released) -> f64 {
        r.correction.unwrap().correction[0][3]
    }

    /// Pings at 10 Hz from 0 to 3 s; updates (each before its swath) on a
    /// linear drift of 0.1 m/s at 0, 1, 2 s, whose fitted rate is off (0.3).
    fn drive(lag: &mut FixedLag, until_ns: i64) -> Vec<Released> {
        let mut out = Vec::new();
        for k in 0..=30 {
            let t = k * S / 10;
            if t > until_ns {
                break;
            }
            if k % 10 == 0 {
                lag.push_update(&update(t, 0.1 * (t as f64 * 1e-9), 0.3, true));
            }
            lag.push_swath(swath(k as u32, t));
            out.extend(lag.ready());
        }
        out
    }

    #[test]
    fn releases_in_swath_order_and_interpolation_is_exact_on_a_linear_drift() {
        let mut lag = FixedLag::new(1.0);
        let mut out = drive(&mut lag, 3 * S);
        out.extend(lag.finish());
        let pings: Vec<u32> = out.iter().map(|r| r.swath.ping).collect();
        assert_eq!(pings, (0..=30).collect::<Vec<_>>());
        for r in &out {
            let truth = 0.1 * (r.swath.time_utc_ns as f64 * 1e-9);
            assert!((east(r) - truth).abs() < 1e-12, "ping {}: {}", r.swath.ping, east(r));
        }
        // Blended between the updates either side, named by the later one.
        let c = out[15].correction.unwrap();
        assert_eq!((c.earlier_utc_ns, c.later_utc_ns), (S, Some(2 * S)));
        assert_eq!(c.latest_utc_ns(), 2 * S);
        // An update at the ping itself is taken as it is.
        assert_eq!(out[10].correction.unwrap().later_utc_ns, None);
        assert_eq!(east(&out[10]), 0.1 * (S as f64 * 1e-9));
    }

    #[test]
    fn swaths_wait_for_the_next_update_and_no_longer_than_the_lag() {
        let mut lag = FixedLag::new(1.0);
        let out = drive(&mut lag, 15 * S / 10);
        // Ping 0 has its update; 1-9 wait for the one at 1 s; 11-15 still wait.
        assert_eq!(out.len(), 11);
        assert_eq!(lag.pending(), 5);
        // Past the lag with no update: carried forward at the fitted (wrong) rate.
        lag.push_swath(swath(40, 21 * S / 10 + S / 20));
        let out = lag.ready();
        assert_eq!(out.iter().map(|r| r.swath.ping).collect::<Vec<_>>(), vec![11]);
        let r = &out[0];
        assert_eq!(r.correction.unwrap().later_utc_ns, None);
        assert!((east(r) - (0.1 + 0.3 * 0.1)).abs() < 1e-12, "{}", east(r));
        assert!(lag.held_updates() <= 2);
    }

    #[test]
    fn no_blend_across_a_loss() {
        let mut lag = FixedLag::new(1.0);
        lag.push_update(&update(0, 0.0, 0.01, true));
        lag.push_swath(swath(0, 0));
        // The model lost (no accepted update for long), then found again at
        // 20 s: the swath just before takes the new update carried back.
        let lost = Update { state: TrackState::Lost, ..update(12 * S, 5.0, 0.0, false) };
        lag.push_update(&lost);
        lag.push_swath(swath(1, 12 * S));
        lag.push_swath(swath(2, 19 * S + S / 2));
        lag.push_update(&update(20 * S, 2.0, 0.2, true));
        lag.push_swath(swath(3, 20 * S));
        let out: Vec<Released> = [lag.ready(), lag.finish()].concat();
        assert_eq!(out.len(), 4);
        // Nothing after within the lag: carried forward.
        assert!((east(&out[1]) - 0.12).abs() < 1e-12, "{}", east(&out[1]));
        let c = out[2].correction.unwrap();
        assert_eq!(c.later_utc_ns, Some(20 * S));
        // Not the blend of the two (1.95), which assumes a smooth drift through the loss.
        assert!((east(&out[2]) - 1.9).abs() < 1e-12, "{}", east(&out[2]));
    }

    #[test]
    fn a_later_update_beyond_the_lag_is_not_blended() {
        let mut lag = FixedLag::new(0.5);
        lag.push_update(&update(0, 0.0, 0.2, true));
        lag.push_swath(swath(0, 0));
        lag.push_swath(swath(1, S / 10));
        assert_eq!(lag.ready().len(), 1);
        // A rejected update is never applied.
        lag.push_update(&update(S / 5, 9.0, 0.0, false));
        lag.push_swath(swath(2, S / 5));
        assert!(lag.ready().is_empty());
        lag.push_update(&update(7 * S / 10, 1.0, 0.0, true));
        lag.push_swath(swath(3, 7 * S / 10));
        let out = lag.ready();
        assert_eq!(out.len(), 3);
        // 0.6 s to the update: past the lag, carried forward.
        assert!((east(&out[0]) - 0.02).abs() < 1e-12);
        // 0.5 s to it: within the lag, blended.
        assert!((east(&out[1]) - 2.0 / 7.0).abs() < 1e-12, "{}", east(&out[1]));
        assert_eq!(east(&out[2]), 1.0);
    }

    #[test]
    fn finish_releases_everything_and_none_before_the_first_update() {
        let mut lag = FixedLag::new(2.0);
        lag.push_swath(swath(0, 0));
        lag.push_update(&update(S / 2, 0.5, 0.0, true));
        lag.push_swath(swath(1, S / 2));
        lag.push_swath(swath(2, S));
        let out = lag.ready();
        assert_eq!(out.len(), 2);
        assert!(out[0].correction.is_none());
        assert_eq!(lag.pending(), 1);
        let out = lag.finish();
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].swath.ping, 2);
        assert_eq!(lag.pending(), 0);
        assert!(lag.finish().is_empty());
    }

    #[test]
    fn no_lag_is_the_causal_carry_forward() {
        let mut lag = FixedLag::new(0.0);
        let updates: Vec<Update> =
            (0..4).map(|k| update(k * S, 0.1 * k as f64, 0.05 * k as f64, k != 2)).collect();
        let mut causal: Option<&Update> = None;
        for k in 0..40 {
            let t = k * S / 10;
            if k % 10 == 0 {
                let u = &updates[(k / 10) as usize];
                lag.push_update(u);
                if u.accepted {
                    causal = Some(u);
                }
            }
            lag.push_swath(swath(k as u32, t));
            let out = lag.ready();
            assert_eq!(out.len(), 1, "released at once");
            let c = out[0].correction.unwrap();
            let u = causal.unwrap();
            let dt = tracker::extrapolation_s(t - u.time_utc_ns, u.max_extrapolation_s);
            let want = tracker::carried_forward(&tracker::rows(&u.transform), &u.drift_mps, dt);
            assert_eq!(c.correction, want);
            assert_eq!((c.earlier_utc_ns, c.later_utc_ns), (u.time_utc_ns, None));
        }
        assert!(lag.held_updates() <= 1);
    }

    /// Updates at 0 and 10 s on a linear drift: the swaths of the gap wait
    /// for the one at 10 s and are blended (exact), not carried forward at
    /// the fitted (wrong) rate; past the return wait, they are carried.
    #[test]
    fn after_a_gap_swaths_wait_for_the_update_of_the_new_pass() {
        let mut lag = FixedLag::with_return_wait(1.0, 6.0);
        lag.push_update(&update(0, 0.0, 0.3, true));
        let mut out = Vec::new();
        for k in 0..=100 {
            let t = k * S / 10;
            if k == 100 {
                lag.push_update(&update(t, 1.0, 0.1, true));
            }
            lag.push_swath(swath(k as u32, t));
            out.extend(lag.ready());
        }
        out.extend(lag.finish());
        assert_eq!(out.len(), 101);
        for r in &out {
            let t = r.swath.time_utc_ns as f64 * 1e-9;
            let c = r.correction.unwrap();
            if t <= 1.0 {
                // Fresh: the lag as before (no update within it: carried forward).
                assert_eq!(c.later_utc_ns, None, "{t}");
                assert!((east(r) - 0.3 * t).abs() < 1e-12, "{t}: {}", east(r));
            } else if t < 4.0 {
                // Stale, but the update at 10 s is beyond the return wait.
                assert_eq!(c.later_utc_ns, None, "{t}");
                assert!((east(r) - 0.3 * t).abs() < 1e-12, "{t}: {}", east(r));
            } else {
                assert!((east(r) - 0.1 * t).abs() < 1e-9, "{t}: {}", east(r));
            }
        }
        // A stale swath waits the full 6 s, and no longer.
        let mut lag = FixedLag::with_return_wait(1.0, 6.0);
        lag.push_update(&update(0, 0.0, 0.0, true));
        lag.push_swath(swath(0, 2 * S));
        lag.push_swath(swath(1, 7 * S));
        assert!(lag.ready().is_empty());
        lag.push_swath(swath(2, 8 * S));
        assert_eq!(lag.ready().len(), 1);
    }

    #[test]
    fn no_lag_is_causal_whatever_the_return_wait() {
        let mut lag = FixedLag::with_return_wait(0.0, 6.0);
        lag.push_update(&update(0, 0.0, 0.1, true));
        for k in 0..40 {
            if k == 30 {
                lag.push_update(&update(3 * S, 1.0, 0.0, true));
            }
            lag.push_swath(swath(k as u32, k * S / 10));
            let out = lag.ready();
            assert_eq!(out.len(), 1, "released at once");
            let want = if k < 30 { 0.1 * k as f64 / 10.0 } else { 1.0 };
            assert!((east(&out[0]) - want).abs() < 1e-12, "{k}: {}", east(&out[0]));
        }
    }

    #[test]
    fn a_return_wait_shorter_than_the_lag_is_the_lag() {
        let mut a = FixedLag::with_return_wait(1.0, 0.2);
        let mut b = FixedLag::new(1.0);
        for lag in [&mut a, &mut b] {
            lag.push_update(&update(0, 0.0, 0.1, true));
        }
        for k in 0..40 {
            let t = k * S / 10;
            let ra: Vec<_> = {
                a.push_swath(swath(k as u32, t));
                a.ready().into_iter().map(|r| (r.swath.ping, r.correction)).collect()
            };
            b.push_swath(swath(k as u32, t));
            let rb: Vec<_> = b.ready().into_iter().map(|r| (r.swath.ping, r.correction)).collect();
            assert_eq!(ra, rb);
        }
    }

    #[test]
    fn a_stalled_clock_cannot_pile_swaths_up() {
        let mut lag = FixedLag::new(1.0);
        lag.push_update(&update(0, 0.0, 0.0, true));
        for k in 0..1000 {
            lag.push_swath(swath(k, 5));
            lag.ready();
            assert!(lag.pending() <= 51);
        }
    }
}
