//! The correction timeline: which accepted update corrects a ping, and
//! how it is carried to the ping's time. One rule for `/mbes/fused` on
//! board ([`super::lag::FixedLag`], [`LookAhead::new`]) and for a finished
//! log ([`CorrectionTrack`], for `seafuse export`, `report` and the demo's
//! score): [`smoothed`].
//!
//! Pure: the updates in, the corrections out, by data time only.

use super::update::{TrackState, Update};
use crate::transform::Mat4;

/// Seconds a correction made `since_update_ns` ago is carried forward: never
/// backwards, never beyond `max_s` (the tracker's rule, and the log readers').
pub fn extrapolation_s(since_update_ns: i64, max_s: f64) -> f64 {
    (since_update_ns as f64 * 1e-9).clamp(0.0, max_s)
}

/// A correction carried `dt` seconds forward at `drift_mps`: the rule that
/// turns an accepted update into the correction of a later sounding.
pub fn carried_forward(correction: &Mat4, drift_mps: &[f64; 3], dt: f64) -> Mat4 {
    let mut m = *correction;
    for (row, v) in m.iter_mut().zip(drift_mps) {
        row[3] += v * dt;
    }
    m
}

/// How far ahead of a ping its correction may look for a later update,
/// data time: `/mbes/fused`'s fixed lag on board, and what a finished log
/// assumes (the service's defaults, [`LookAhead::service_default`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LookAhead {
    lag_ns: i64,
    /// The look-ahead of a ping whose latest accepted update is older than the lag.
    return_ns: i64,
    /// How far the fallback across a gap may look (`/mbes/fused`: its wait; a
    /// finished log: any distance).
    reach: Reach,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reach {
    Wait,
    Unbounded,
}

impl LookAhead {
    /// `lag_s` ahead of each ping (0: none, the causal carry-forward), or
    /// `return_wait_s` (never less than `lag_s`) for a ping whose latest
    /// accepted update is older than `lag_s`: back over the model after a
    /// turn or a loss. `lag_s` 0 is the causal rule whatever `return_wait_s`.
    pub fn new(lag_s: f64, return_wait_s: f64) -> Self {
        let seconds = |x: f64| if x.is_finite() { x.max(0.0) } else { 0.0 };
        let lag_s = seconds(lag_s);
        let return_s = if lag_s > 0.0 { seconds(return_wait_s).max(lag_s) } else { 0.0 };
        LookAhead {
            lag_ns: (lag_s * 1e9).round() as i64,
            return_ns: (return_s * 1e9).round() as i64,
            reach: Reach::Wait,
        }
    }

    /// The service's `fused_lag_s` and `fused_return_wait_s` defaults, for
    /// a finished log (which, having no lag, also falls back across a gap
    /// of any length: [`CorrectionTrack::smoothed_at`]).
    pub fn service_default() -> Self {
        let d = seafuse_config::OnboardConfig::default();
        LookAhead { reach: Reach::Unbounded, ..Self::new(d.fused_lag_s, d.fused_return_wait_s) }
    }

    /// The longest look-ahead, seconds.
    pub fn longest_s(&self) -> f64 {
        self.return_ns as f64 * 1e-9
    }

    /// How far a ping at `t` looks ahead, given the latest accepted update
    /// at or before it: the lag, or the return wait when that update is
    /// older than the lag.
    pub fn wait_ns(&self, earlier_ns: Option<i64>, t: i64) -> i64 {
        match earlier_ns {
            Some(a) if t.saturating_sub(a) > self.lag_ns => self.return_ns,
            _ => self.lag_ns,
        }
    }
}

/// An accepted update, as much of it as a correction needs: what
/// `/mbes/fused` holds on board and a finished log reads back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    pub time_utc_ns: i64,
    /// Row-major 4×4, raw → corrected, at `time_utc_ns`.
    pub transform: Mat4,
    pub drift_mps: [f64; 3],
    pub max_extrapolation_s: f64,
    /// The tracker was lost between the accepted update before and this one.
    pub after_loss: bool,
}

impl Held {
    pub fn carried(&self) -> Carried<'_> {
        Carried {
            time_utc_ns: self.time_utc_ns,
            transform: &self.transform,
            drift_mps: &self.drift_mps,
            max_extrapolation_s: self.max_extrapolation_s,
        }
    }
}

/// Which updates a smoothed correction came from (indices into the slice).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoothed {
    pub correction: Mat4,
    /// The latest accepted update at or before the ping.
    pub earlier: usize,
    /// The later update carried back to the ping, when it was.
    pub later: Option<usize>,
}

/// The correction of a ping at `t` from accepted updates sorted by time
/// (two at one time: the later in the slice wins), none before the first:
///
/// 1. The latest accepted update within the look-ahead after the ping, and
///    before any later loss of the model, carried back to the ping at its
///    drift rate. An update's transform is its fit at its own (newest) ping,
///    where the map ends and the fitted drift rate extrapolates; carried
///    back seconds, the ping sits inside that fit's map, with the pass's
///    soundings on both sides of it, where the fit is best determined
///    (better than a blend of the updates either side).
/// 2. When the tracker was lost between the update before the ping and the
///    one after, nobody measured the drift in between: the nearer of the
///    two sides (a loss is declared seconds after the model was left), the
///    update before carried forward, or step 1 from the updates after.
/// 3. With no update within the look-ahead: in a finished log, the nearer
///    of the updates either side of the gap, carried to the ping
///    ([`across_loss`]); on board (which cannot see that far), the update
///    before carried forward, the causal rule.
pub fn smoothed(accepted: &[Held], t: i64, look: LookAhead) -> Option<Smoothed> {
    let n = accepted.partition_point(|h| h.time_utc_ns <= t);
    let earlier = n.checked_sub(1)?;
    let a = accepted.get(earlier)?.carried();
    let wait = look.wait_ns(Some(a.time_utc_ns), t);
    let after = accepted.get(n..).unwrap_or_default();
    let within = |h: &Held| h.time_utc_ns.saturating_sub(t) <= wait;
    // Within the wait and on one side of any loss: the first update after
    // the ping may follow one, those after it may not.
    let chain =
        after.iter().enumerate().take_while(|(k, h)| within(h) && (*k == 0 || !h.after_loss));
    let later = chain.count().checked_sub(1).map(|k| n + k);
    let forward = Smoothed { correction: a.forward_to(t), earlier, later: None };
    let Some(first) = after.first() else { return Some(forward) };
    if let Some(k) = later
        && let Some(h) = accepted.get(k)
    {
        if first.after_loss && !later_is_nearer(a.time_utc_ns, first.time_utc_ns, t) {
            return Some(forward);
        }
        return Some(Smoothed { correction: h.carried().back_to(t), earlier, later });
    }
    if look.reach == Reach::Unbounded {
        let (later, correction) = across_loss(a, first.carried(), t);
        return Some(Smoothed { correction, earlier, later: later.then_some(n) });
    }
    Some(forward)
}

/// Accepted corrections by time. [`Self::at`]: a sounding with ping time t
/// takes the latest accepted update with time ≤ t carried forward to t at
/// its drift rate (the causal rule, [`carried_forward`]:
/// `/mbes/fused` on board with `fused_lag_s = 0`), none before the first.
/// [`Self::smoothed_at`]: what a finished log gives it.
#[derive(Debug, Clone)]
pub struct CorrectionTrack {
    accepted: Vec<Held>,
    look: LookAhead,
}

impl Default for CorrectionTrack {
    fn default() -> Self {
        CorrectionTrack::new([])
    }
}

impl CorrectionTrack {
    /// Give it every logged update, not only the accepted ones: the
    /// rejected and not-attempted ones tell where the tracker lost the model.
    pub fn new<'a>(updates: impl IntoIterator<Item = &'a Update>) -> Self {
        let mut all: Vec<&Update> = updates.into_iter().collect();
        // Stable: two updates at one time keep log order, and the later wins.
        all.sort_by_key(|c| c.time_utc_ns);
        let mut accepted = Vec::new();
        let mut lost = false;
        for c in all {
            if c.accepted {
                accepted.push(Held {
                    time_utc_ns: c.time_utc_ns,
                    transform: c.transform,
                    drift_mps: c.drift_mps,
                    max_extrapolation_s: c.max_extrapolation_s,
                    after_loss: std::mem::take(&mut lost),
                });
            } else if matches!(c.state, TrackState::Lost | TrackState::Searching) {
                lost = true;
            }
        }
        CorrectionTrack { accepted, look: LookAhead::service_default() }
    }

    pub fn is_empty(&self) -> bool {
        self.accepted.is_empty()
    }

    pub fn len(&self) -> usize {
        self.accepted.len()
    }

    /// The correction for a ping at `time_utc_ns`, causal.
    pub fn at(&self, time_utc_ns: i64) -> Option<Mat4> {
        let n = self.accepted.partition_point(|c| c.time_utc_ns <= time_utc_ns);
        let c = n.checked_sub(1).and_then(|i| self.accepted.get(i))?;
        Some(c.carried().forward_to(time_utc_ns))
    }

    /// The correction for a ping of a finished log, for `seafuse export`,
    /// `report` and the demo's score: [`smoothed`] with the service's
    /// default look-ahead, so it is what `/mbes/fused` gave the ping on
    /// board wherever an update came within its lag (or return wait).
    /// Where none did, the log looks as far as it must: across a gap of
    /// any length, the nearer of the updates either side.
    ///
    /// Without the rejected and lost updates a log cannot tell a loss;
    /// give [`Self::new`] all of them.
    pub fn smoothed_at(&self, time_utc_ns: i64) -> Option<Mat4> {
        smoothed(&self.accepted, time_utc_ns, self.look).map(|s| s.correction)
    }
}

/// A ping at `t` between updates at `a` and `b` is nearer `b` (a tie: `a`).
/// Log times are external input: the differences saturate.
fn later_is_nearer(a: i64, b: i64, t: i64) -> bool {
    b.saturating_sub(t) < t.saturating_sub(a)
}

/// An accepted update as far as carrying it to another time needs.
#[derive(Debug, Clone, Copy)]
pub struct Carried<'a> {
    pub time_utc_ns: i64,
    pub transform: &'a Mat4,
    pub drift_mps: &'a [f64; 3],
    pub max_extrapolation_s: f64,
}

impl Carried<'_> {
    /// The tracker's causal rule ([`super::Tracker::correction_at`]):
    /// carried forward at its drift rate, never backwards, at most
    /// `max_extrapolation_s`. Log times are external input: the
    /// difference saturates rather than overflow.
    pub fn forward_to(&self, time_utc_ns: i64) -> Mat4 {
        let since = time_utc_ns.saturating_sub(self.time_utc_ns);
        let dt = extrapolation_s(since, self.max_extrapolation_s);
        carried_forward(self.transform, self.drift_mps, dt)
    }

    /// Carried back to an earlier ping at its drift rate (its rate was
    /// fitted over a map that reaches back before it), at most
    /// `max_extrapolation_s`, never forwards.
    pub fn back_to(&self, time_utc_ns: i64) -> Mat4 {
        let before = self.time_utc_ns.saturating_sub(time_utc_ns);
        let dt = -extrapolation_s(before, self.max_extrapolation_s);
        carried_forward(self.transform, self.drift_mps, dt)
    }
}

/// The correction at `time_utc_ns` between two accepted updates `a` and
/// `b` with a loss of the model (or a gap nobody measured) between them:
/// the nearer of the two in time, carried to the ping at its drift rate,
/// `a` forwards (the tracker's rule) or `b` backwards, at most
/// `max_extrapolation_s` either way. Blending would assume the drift stayed
/// smooth through a stretch nobody measured. `true` with the correction
/// when it is `b`'s.
pub fn across_loss(a: Carried<'_>, b: Carried<'_>, time_utc_ns: i64) -> (bool, Mat4) {
    if later_is_nearer(a.time_utc_ns, b.time_utc_ns, time_utc_ns) {
        (true, b.back_to(time_utc_ns))
    } else {
        (false, a.forward_to(time_utc_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corrections_apply_from_their_time_on() {
        let mk = |t: i64, accepted: bool, dx: f64| {
            serde_json::json!({"time_utc_ns": t, "accepted": accepted, "state": "tracking",
                "transform": [1.0, 0.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]})
        };
        let cs: Vec<Update> = [mk(20, true, 2.0), mk(10, true, 1.0), mk(15, false, 9.0)]
            .iter()
            .map(|v| Update::from_json(v).unwrap())
            .collect();
        let track = CorrectionTrack::new(&cs);
        assert_eq!(track.len(), 2);
        assert!(track.at(9).is_none());
        assert_eq!(track.at(10).unwrap()[0][3], 1.0);
        assert_eq!(track.at(19).unwrap()[0][3], 1.0);
        assert_eq!(track.at(25).unwrap()[0][3], 2.0);
        let bad = serde_json::json!({"time_utc_ns": 1, "accepted": true, "transform": [1.0]});
        assert!(Update::from_json(&bad).unwrap_err().to_string().contains("transform"));
        let rejected = serde_json::json!({"time_utc_ns": 1, "accepted": false, "state": "lost",
            "transform": null});
        assert_eq!(Update::from_json(&rejected).unwrap().transform, crate::transform::IDENTITY);
        assert!(
            Update::from_json(&serde_json::json!({}))
                .unwrap_err()
                .to_string()
                .contains("time_utc_ns")
        );
    }

    #[test]
    fn corrections_are_carried_forward_at_their_drift_up_to_the_cap() {
        let mut v = serde_json::json!({"time_utc_ns": 1_000_000_000i64, "accepted": true,
            "state": "tracking", "transform": [1.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            "drift_mps": [0.01, -0.02, 0.0], "max_extrapolation_s": 10.0});
        let cs = [Update::from_json(&v).unwrap()];
        let track = CorrectionTrack::new(&cs);
        let at = |s: f64| track.at((s * 1e9) as i64).unwrap();
        assert_eq!(at(1.0)[0][3], 0.5);
        assert!((at(3.0)[0][3] - 0.52).abs() < 1e-12 && (at(3.0)[1][3] + 0.04).abs() < 1e-12);
        // Past the cap the correction stays where the cap left it.
        assert!((at(100.0)[0][3] - 0.6).abs() < 1e-12, "{:?}", at(100.0));
        v["drift_mps"] = serde_json::json!([0.1]);
        assert!(Update::from_json(&v).unwrap_err().to_string().contains("drift_mps"));
        v["drift_mps"] = serde_json::json!([0.1, 0.0, "x"]);
        assert!(Update::from_json(&v).unwrap_err().to_string().contains("drift_mps[2]"));
    }

    #[test]
    fn a_finished_log_carries_the_latest_update_within_the_look_ahead_back() {
        let mk = |t: i64, dx: f64| {
            serde_json::json!({"time_utc_ns": t, "accepted": true, "state": "tracking",
                "transform": [1.0, 0.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                "drift_mps": [0.1, 0.0, 0.0], "max_extrapolation_s": 10.0})
        };
        let s = 1_000_000_000i64;
        let look = LookAhead::service_default();
        assert_eq!(look.wait_ns(Some(0), s), 3 * s, "the service's fused_lag_s");
        assert_eq!(look.wait_ns(Some(0), 4 * s), 6 * s, "and fused_return_wait_s");
        // Every half second from 10 s, then a gap to 30 s.
        let mut cs: Vec<Update> = (0..=8)
            .map(|k| Update::from_json(&mk(10 * s + k * s / 2, 1.0 + 0.01 * k as f64)).unwrap())
            .collect();
        cs.push(Update::from_json(&mk(30 * s, 3.0)).unwrap());
        let track = CorrectionTrack::new(&cs);
        let east = |t: i64| track.smoothed_at(t).unwrap()[0][3];
        assert!(track.smoothed_at(10 * s - 1).is_none());
        // 10.25 s: the update at 13 s (the latest within 3 s after), 2.75 s back.
        assert!((east(10 * s + s / 4) - (1.06 - 0.275)).abs() < 1e-12, "{}", east(10 * s + s / 4));
        // An update at the ping is carried back from a later one too.
        assert!((east(13 * s + s / 2) - 1.03).abs() < 1e-12, "{}", east(13 * s + s / 2));
        // 14.5 s: nothing within 3 s, the update before 0.5 s old: the gap's
        // nearer side, the update at 14 s carried forward.
        assert!((east(14 * s + s / 2) - 1.13).abs() < 1e-12, "{}", east(14 * s + s / 2));
        // 25 s: the update before is old, so 6 s ahead: the one at 30 s, carried back.
        assert!((east(25 * s) - 2.5).abs() < 1e-12, "{}", east(25 * s));
        // 20 s: beyond any look-ahead, the nearer side of the gap, carried.
        assert!((east(20 * s) - 1.68).abs() < 1e-12, "{}", east(20 * s));
        assert!((east(23 * s) - 2.3).abs() < 1e-12, "{}", east(23 * s));
        // After the last, carried forward at its rate as on board.
        assert_eq!(track.smoothed_at(35 * s), track.at(35 * s));
        assert!((east(35 * s) - 3.5).abs() < 1e-12);
        // Two updates at one time: the later in the log.
        let twins: Vec<Update> = [mk(10 * s, 1.0), mk(11 * s, 2.0), mk(11 * s, 4.0)]
            .iter()
            .map(|v| Update::from_json(v).unwrap())
            .collect();
        let track = CorrectionTrack::new(&twins);
        assert!((track.smoothed_at(10 * s).unwrap()[0][3] - 3.9).abs() < 1e-12);
    }

    #[test]
    fn a_finished_log_never_carries_an_update_back_across_a_loss() {
        let mk = |t: i64, accepted: bool, state: &str, dx: f64| {
            serde_json::json!({"time_utc_ns": t, "accepted": accepted, "state": state,
                "transform": [1.0, 0.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                "drift_mps": [0.1, 0.0, 0.0], "max_extrapolation_s": 10.0})
        };
        let s = 1_000_000_000i64;
        // Tracking at 10 s, a rejection that keeps tracking, the model lost
        // at 11 s and found again at 12.5 s with a correction far from the
        // first (the navigation jumped); then lost for minutes, back at 200 s.
        let cs: Vec<Update> = [
            mk(10 * s, true, "tracking", 1.0),
            mk(10 * s + s / 2, false, "tracking", 9.0),
            mk(11 * s, false, "lost", 0.0),
            mk(12 * s + s / 2, true, "tracking", 9.0),
            mk(30 * s, false, "lost", 0.0),
            mk(200 * s, true, "tracking", 8.0),
            mk(201 * s, true, "tracking", 8.2),
        ]
        .iter()
        .map(|v| Update::from_json(v).unwrap())
        .collect();
        let track = CorrectionTrack::new(&cs);
        assert_eq!(track.len(), 4);
        let east = |t: i64| track.smoothed_at(t).unwrap()[0][3];
        // Nearer the update before the loss: it, carried forward (at most 10 s).
        assert!((east(11 * s) - 1.1).abs() < 1e-12, "{}", east(11 * s));
        assert!((east(100 * s) - 10.0).abs() < 1e-12, "{}", east(100 * s));
        // Nearer the side after: its latest update within the look-ahead,
        // carried back at its rate (at most 10 s).
        assert!((east(12 * s) - 8.95).abs() < 1e-12, "{}", east(12 * s));
        assert!((east(198 * s) - 7.9).abs() < 1e-12, "{}", east(198 * s));
        assert!((east(200 * s + s / 2) - 8.15).abs() < 1e-12);
        // Beyond the look-ahead: the nearer side's own update.
        assert!((east(150 * s) - 7.0).abs() < 1e-12, "{}", east(150 * s));
        // Without the rejected and lost updates the log cannot tell: 11 s
        // takes the update after the jump.
        let accepted: Vec<Update> = cs.iter().filter(|c| c.accepted).cloned().collect();
        let blind = CorrectionTrack::new(&accepted);
        assert!((blind.smoothed_at(11 * s).unwrap()[0][3] - 8.85).abs() < 1e-9);
    }

    #[test]
    fn log_times_at_the_ends_of_the_clock_carry_without_overflow() {
        let v = serde_json::json!({"time_utc_ns": i64::MIN + 1, "accepted": true,
            "state": "tracking",
            "transform": [1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            "drift_mps": [0.1, 0.0, 0.0], "max_extrapolation_s": 10.0});
        let track = CorrectionTrack::new(&[Update::from_json(&v).unwrap()]);
        // A garbage time far after the only update: carried the limit, no more.
        let east = track.smoothed_at(i64::MAX).unwrap()[0][3];
        assert!((east - 2.0).abs() < 1e-12, "{east}");
    }
}
