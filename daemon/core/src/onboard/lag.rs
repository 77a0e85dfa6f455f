//! The fixed-lag `/mbes/fused`, a fixed-lag smoother: each swath waits
//! `fused_lag_s` of data time (or `fused_return_wait_s` after a gap,
//! below) and then takes the latest accepted update within that wait,
//! carried back to its ping at the update's drift rate
//! ([`super::timeline::smoothed`], the finished log's rule too). With a loss
//! of the model between the update before the ping and the one after, the
//! nearer side decides: the update before carried forward, or the latest
//! after the loss within the wait carried back. With no update within the
//! wait, the causal rule: the latest accepted update at or before the ping,
//! carried forward at its drift rate ([`super::Tracker::correction_at`]).
//!
//! Why wait and carry back: an update's transform is the fit of its map at
//! the newest ping, where the map ends and the fitted drift rate (off by a
//! millimetre or two a second) extrapolates. An update seconds after the
//! ping fits a map with the pass's soundings on both sides of it, so there
//! it measures the navigation instead of predicting it. A lag of 3 s costs
//! `/mbes/fused` alone 3 s (up to six after a gap, below); the ping path,
//! the processed topics and the health answer never wait.
//!
//! Back over the model after a turn or a loss, the update in force is
//! seconds old and the next one comes only once enough of the new pass is
//! in the map (seconds more at the model's edge): a swath whose latest
//! accepted update is older than the lag waits up to `fused_return_wait_s`
//! instead, so the first pings of a pass take an update measured with them
//! rather than the old one carried across the gap at a rate the current
//! has since changed. Off the model, `/mbes/fused` runs that much late.
//!
//! Pure and driven by data time only (the newest swath's time decides when
//! the lag has run out), so a replay releases the same swaths with the same
//! corrections as the live run, bit for bit. Feed it as the worker does:
//! the update a swath triggers (its time is the swath's) before the swath.

use super::timeline::{self, Held, LookAhead};
use super::update::{TrackState, Update};
use crate::sounding::Swath;
use crate::transform::Mat4;
use std::collections::VecDeque;
use std::sync::Arc;

/// Pings per second the pending queue is sized for: above the MB2250's 30,
/// so only data whose clock stands still (the lag then never runs out) is
/// released early, instead of piling up.
pub const MAX_PING_RATE_HZ: f64 = 50.0;

/// The correction a released swath gets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaggedCorrection {
    /// Row-major 4×4, raw → corrected, at the ping.
    pub correction: Mat4,
    /// The latest accepted update at or before the ping.
    pub earlier_utc_ns: i64,
    /// The accepted update after the ping carried back to it: the latest
    /// within the wait, and after a loss only when that side is the nearer;
    /// `None`: the earlier one carried forward.
    pub later_utc_ns: Option<i64>,
}

impl LaggedCorrection {
    /// The update the correction comes from: the later one when carried
    /// back, else the one carried forward.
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

#[derive(Debug, Clone)]
pub struct FixedLag {
    look: LookAhead,
    max_pending: usize,
    pending: VecDeque<Arc<Swath>>,
    /// By time; two at one time keep arrival order (the later wins, as in
    /// `CorrectionTrack`). A few seconds' worth (pruned as swaths leave).
    accepted: Vec<Held>,
    newest_ns: Option<i64>,
    /// An update since the last accepted one said the tracker was lost.
    lost: bool,
}

impl FixedLag {
    /// `lag_s`: how long a swath waits, seconds of data time (0: the
    /// causal carry-forward, each swath released as it comes).
    pub fn new(lag_s: f64) -> Self {
        Self::with_return_wait(lag_s, 0.0)
    }

    /// As [`FixedLag::new`], and a swath whose latest accepted update is
    /// older than `lag_s` waits `return_wait_s` (never less than `lag_s`)
    /// instead ([`LookAhead::new`]); `lag_s` 0 is the causal rule whatever
    /// `return_wait_s`.
    pub fn with_return_wait(lag_s: f64, return_wait_s: f64) -> Self {
        let look = LookAhead::new(lag_s, return_wait_s);
        let max_pending = ((look.longest_s() * MAX_PING_RATE_HZ).ceil() as usize).saturating_add(1);
        FixedLag {
            look,
            max_pending,
            pending: VecDeque::with_capacity(max_pending.min(1024)),
            accepted: Vec::new(),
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
    /// tell where the tracker lost the model (never carried back across).
    pub fn push_update(&mut self, u: &Update) {
        if !u.accepted {
            self.lost |= matches!(u.state, TrackState::Lost | TrackState::Searching);
            return;
        }
        let held = Held {
            time_utc_ns: u.time_utc_ns,
            transform: u.transform,
            drift_mps: u.drift_mps,
            max_extrapolation_s: u.max_extrapolation_s,
            after_loss: std::mem::take(&mut self.lost),
        };
        let at = self.accepted.partition_point(|h| h.time_utc_ns <= held.time_utc_ns);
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
            let earlier = self.earlier_ns(t);
            let wait = self.look.wait_ns(earlier, t);
            // Fed in time order, no update still to come is within the
            // wait once the newest swath is past it.
            let lag_out = self.newest_ns.is_some_and(|n| n.saturating_sub(t) >= wait);
            let full = self.pending.len() > self.max_pending;
            if !(lag_out || full) {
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

    /// The time of the latest accepted update at or before `t`.
    fn earlier_ns(&self, t: i64) -> Option<i64> {
        let n = self.accepted.partition_point(|h| h.time_utc_ns <= t);
        self.accepted.get(n.checked_sub(1)?).map(|h| h.time_utc_ns)
    }

    fn correction_at(&self, t: i64) -> Option<LaggedCorrection> {
        let s = timeline::smoothed(&self.accepted, t, self.look)?;
        let time = |k: usize| self.accepted.get(k).map(|h| h.time_utc_ns);
        Some(LaggedCorrection {
            correction: s.correction,
            earlier_utc_ns: time(s.earlier)?,
            later_utc_ns: s.later.and_then(time),
        })
    }

    /// Keeps the updates a waiting or a coming swath can still use: the
    /// latest at or before the oldest of them, and everything after.
    fn prune(&mut self) {
        let Some(oldest) = self.pending.front().map(|s| s.time_utc_ns).or(self.newest_ns) else {
            return;
        };
        let n = self.accepted.partition_point(|h| h.time_utc_ns <= oldest);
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
        let mut transform = crate::transform::IDENTITY;
        transform[0][3] = east;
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
            kind: crate::onboard::UpdateKind::Refine,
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
    /// linear drift of 0.1 m/s at 0, 1, 2 and 3 s, whose fitted rate is off
    /// (0.3).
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

    /// The update at `t_u` on [`drive`]'s drift (0.1 m/s, fitted rate 0.3),
    /// carried to `t`.
    fn carried(t_u: f64, t: f64) -> f64 {
        0.1 * t_u + 0.3 * (t - t_u)
    }

    #[test]
    fn each_swath_takes_the_latest_update_within_the_lag_carried_back() {
        let mut lag = FixedLag::new(1.0);
        let mut out = drive(&mut lag, 3 * S);
        out.extend(lag.finish());
        let pings: Vec<u32> = out.iter().map(|r| r.swath.ping).collect();
        assert_eq!(pings, (0..=30).collect::<Vec<_>>());
        for r in &out {
            let t = r.swath.time_utc_ns as f64 * 1e-9;
            // Updates every second: the latest within (t, t + 1] is the
            // next whole second, or the one at 3 s, the last.
            let t_u = (t.floor() + 1.0).min(3.0);
            assert!((east(r) - carried(t_u, t)).abs() < 1e-12, "{t}: {}", east(r));
        }
        // Named by the update before it and the one carried back, even an
        // update at the ping itself (its fit extrapolates there).
        let c = out[10].correction.unwrap();
        assert_eq!((c.earlier_utc_ns, c.later_utc_ns), (S, Some(2 * S)));
        assert_eq!(c.latest_utc_ns(), 2 * S);
        // Nothing after the last: carried forward.
        assert_eq!(out[30].correction.unwrap().later_utc_ns, None);
        // With the rate right, exact on a linear drift.
        let mut lag = FixedLag::new(1.5);
        for k in 0..=30 {
            let t = k * S / 10;
            if k % 5 == 0 {
                lag.push_update(&update(t, 0.1 * (t as f64 * 1e-9), 0.1, true));
            }
            lag.push_swath(swath(k as u32, t));
            for r in lag.ready() {
                let truth = 0.1 * (r.swath.time_utc_ns as f64 * 1e-9);
                assert!((east(&r) - truth).abs() < 1e-12, "ping {}: {}", r.swath.ping, east(&r));
            }
        }
    }

    #[test]
    fn swaths_wait_the_lag_and_no_longer() {
        let mut lag = FixedLag::new(1.0);
        let out = drive(&mut lag, 15 * S / 10);
        // Pings up to 0.5 s have waited their second; 0.6-1.5 s still wait.
        assert_eq!(out.len(), 6);
        assert_eq!(lag.pending(), 10);
        lag.push_swath(swath(40, 26 * S / 10));
        let out = lag.ready();
        assert_eq!(
            out.iter().map(|r| r.swath.ping).collect::<Vec<_>>(),
            (6..=15).collect::<Vec<_>>()
        );
        // 0.6 s: the update at 1 s, carried back.
        assert_eq!(out[0].correction.unwrap().later_utc_ns, Some(S));
        assert!((east(&out[0]) - carried(1.0, 0.6)).abs() < 1e-12, "{}", east(&out[0]));
        // 1.1 s, no update within the lag: carried forward at the fitted (wrong) rate.
        let r = &out[5];
        assert_eq!(r.correction.unwrap().later_utc_ns, None);
        assert!((east(r) - carried(1.0, 1.1)).abs() < 1e-12, "{}", east(r));
        assert_eq!(lag.held_updates(), 1);
    }

    #[test]
    fn across_a_loss_the_nearer_side() {
        let mut lag = FixedLag::new(1.0);
        lag.push_update(&update(0, 0.0, 0.01, true));
        lag.push_swath(swath(0, 0));
        lag.push_swath(swath(1, 6 * S / 10));
        // The model lost (no accepted update for long), then found again at
        // 1.5 s, and the next update half a second on.
        let lost = Update { state: TrackState::Lost, ..update(S, 5.0, 0.0, false) };
        lag.push_update(&lost);
        lag.push_swath(swath(2, S));
        lag.push_update(&update(15 * S / 10, 2.0, 0.2, true));
        lag.push_swath(swath(3, 15 * S / 10));
        lag.push_update(&update(2 * S, 2.1, 0.2, true));
        lag.push_swath(swath(4, 2 * S));
        let out: Vec<Released> = [lag.ready(), lag.finish()].concat();
        assert_eq!(out.len(), 5);
        // 0.6 s: nearer the update before the loss, carried forward.
        assert_eq!(out[1].correction.unwrap().later_utc_ns, None);
        assert!((east(&out[1]) - 0.006).abs() < 1e-12, "{}", east(&out[1]));
        // 1 s: nearer the side after it, whose latest update within the
        // lag is carried back, not the mean of the two sides.
        let c = out[2].correction.unwrap();
        assert_eq!(c.later_utc_ns, Some(2 * S));
        assert!((east(&out[2]) - 1.9).abs() < 1e-12, "{}", east(&out[2]));
    }

    /// The updates carried back stop at the next loss: one before it, then
    /// the model lost and found again within the wait.
    #[test]
    fn no_update_is_carried_back_across_a_loss() {
        let mut lag = FixedLag::new(2.0);
        lag.push_update(&update(0, 0.0, 0.0, true));
        lag.push_swath(swath(0, 0));
        lag.push_swath(swath(1, S / 10));
        lag.push_update(&update(S / 2, 0.5, 0.1, true));
        lag.push_swath(swath(2, S / 2));
        lag.push_update(&Update { state: TrackState::Lost, ..update(S, 0.0, 0.0, false) });
        lag.push_swath(swath(3, S));
        lag.push_update(&update(3 * S / 2, 9.0, 0.0, true));
        lag.push_swath(swath(4, 3 * S / 2));
        let out: Vec<Released> = [lag.ready(), lag.finish()].concat();
        // 0.1 s: the update at 0.5 s carried back, not the one after the loss.
        let c = out[1].correction.unwrap();
        assert_eq!(c.later_utc_ns, Some(S / 2));
        assert!((east(&out[1]) - 0.46).abs() < 1e-12, "{}", east(&out[1]));
    }

    /// `/mbes/fused` gives a swath what a finished log of the same updates
    /// gives its ping wherever an update came within the wait: losses,
    /// stale pings, two updates at one time.
    #[test]
    fn the_fused_correction_is_the_finished_logs() {
        let d = seafuse_config::OnboardConfig::default();
        let mut lag = FixedLag::with_return_wait(d.fused_lag_s, d.fused_return_wait_s);
        let mut logged = Vec::new();
        let mut out = Vec::new();
        let mut state = 12_345u64;
        for k in 0..600i64 {
            let t = k * S / 20;
            // A deterministic mix: updates on most half seconds, a few
            // rejected, lost stretches, a gap, and pairs at one time.
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            let r = (state >> 33) % 100;
            let off_model = (200..320).contains(&k);
            let mut updates = Vec::new();
            if k % 10 == 0 && !off_model {
                let e = 0.01 * k as f64 + 0.001 * r as f64;
                updates.push(update(t, e, 0.02 * (r as f64 / 100.0 - 0.5), r >= 10));
                if r >= 90 {
                    updates.push(update(t, e + 0.5, 0.0, true));
                }
            }
            if k % 10 == 5 && (r < 8 || k == 250) {
                updates.push(Update { state: TrackState::Lost, ..update(t, 0.0, 0.0, false) });
            }
            for u in &updates {
                lag.push_update(u);
                logged.push(Update::from_json(&serde_json::to_value(u).unwrap()).unwrap());
            }
            lag.push_swath(swath(k as u32, t));
            out.extend(lag.ready());
        }
        out.extend(lag.finish());
        assert_eq!(out.len(), 600);
        let track = timeline::CorrectionTrack::new(&logged);
        let mut compared = 0;
        for r in &out {
            let Some(c) = r.correction else { continue };
            if c.later_utc_ns.is_some() {
                compared += 1;
                assert_eq!(
                    Some(c.correction),
                    track.smoothed_at(r.swath.time_utc_ns),
                    "ping {}",
                    r.swath.ping
                );
            }
        }
        assert!(compared > 400, "{compared}");
    }

    #[test]
    fn a_later_update_beyond_the_lag_is_not_used() {
        let mut lag = FixedLag::new(0.5);
        lag.push_update(&update(0, 0.0, 0.2, true));
        lag.push_swath(swath(0, 0));
        lag.push_swath(swath(1, S / 10));
        assert!(lag.ready().is_empty());
        // A rejected update is never applied.
        lag.push_update(&update(S / 5, 9.0, 0.0, false));
        lag.push_swath(swath(2, S / 5));
        assert!(lag.ready().is_empty());
        lag.push_update(&update(7 * S / 10, 1.0, 0.0, true));
        lag.push_swath(swath(3, 7 * S / 10));
        let out = lag.ready();
        assert_eq!(out.len(), 3);
        assert_eq!(east(&out[0]), 0.0);
        // 0.6 s to the update: past the lag, carried forward.
        assert!((east(&out[1]) - 0.02).abs() < 1e-12);
        // 0.5 s to it: within the lag, carried back (at its rate, 0).
        assert_eq!(east(&out[2]), 1.0);
    }

    #[test]
    fn finish_releases_everything_and_none_before_the_first_update() {
        let mut lag = FixedLag::new(2.0);
        lag.push_swath(swath(0, 0));
        lag.push_update(&update(S / 2, 0.5, 0.0, true));
        lag.push_swath(swath(1, S / 2));
        lag.push_swath(swath(2, S));
        assert!(lag.ready().is_empty());
        assert_eq!(lag.pending(), 3);
        let out = lag.finish();
        assert_eq!(out.iter().map(|r| r.swath.ping).collect::<Vec<_>>(), vec![0, 1, 2]);
        assert!(out[0].correction.is_none());
        assert_eq!(east(&out[2]), 0.5);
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
            let dt = timeline::extrapolation_s(t - u.time_utc_ns, u.max_extrapolation_s);
            let want = timeline::carried_forward(&u.transform, &u.drift_mps, dt);
            assert_eq!(c.correction, want);
            assert_eq!((c.earlier_utc_ns, c.later_utc_ns), (u.time_utc_ns, None));
        }
        assert!(lag.held_updates() <= 1);
    }

    /// Updates at 0 and 10 s: the swaths of the gap within the return wait
    /// of the one at 10 s take it carried back at its rate, not the one at
    /// 0 s carried forward at its; past the return wait, they are carried
    /// forward.
    #[test]
    fn after_a_gap_swaths_wait_for_the_update_of_the_new_pass() {
        let mut lag = FixedLag::with_return_wait(1.0, 6.0);
        lag.push_update(&update(0, 0.0, 0.3, true));
        let mut out = Vec::new();
        for k in 0..=100 {
            let t = k * S / 10;
            if k == 100 {
                lag.push_update(&update(t, 1.0, 0.2, true));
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
                assert_eq!(c.later_utc_ns, (t < 10.0).then_some(10 * S), "{t}");
                assert!((east(r) - (1.0 + 0.2 * (t - 10.0))).abs() < 1e-9, "{t}: {}", east(r));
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
