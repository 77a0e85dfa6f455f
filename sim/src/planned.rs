//! Coverage as the survey was planned: where the swaths of the planned
//! track reach, from its geometry alone (lines, the turns between them,
//! altitude, swath angle and maximum range), with no ray casting and no
//! simulated beams. A check on coverage that does not share the
//! simulator's beam model.
//!
//! Model: every 5 cm of the planned track the sonar pings a swath
//! perpendicular to the course. The vehicle flies `altitude_m` above the
//! ground beneath it (the caller's `ground`, e.g. the photogrammetry
//! model's top surface). A target `v` metres below the sonar is reached
//! out to `min(v · tan(swath / 2), sqrt(range² − v²))` across track. Not
//! modelled: shadows behind the wreck, roll in the turns, the depth lag,
//! navigation drift, missing beams.

use crate::Scenario;

/// The planned swaths, ready to be asked about many points.
#[derive(Debug, Clone)]
pub struct PlannedSwaths {
    /// Track segments: start, unit direction, length, sonar height (z up).
    segments: Vec<([f64; 2], [f64; 2], f64, f64)>,
    tan_half: f64,
    range: f64,
}

impl PlannedSwaths {
    /// `ground(x, y)`: height (z up, mission frame) of what the vehicle
    /// follows at a point of the track.
    pub fn new(s: &Scenario, ground: impl Fn(f64, f64) -> f64) -> Self {
        let track = crate::mission::planned_track(s);
        let altitude = s.mission.altitude_m;
        let segments = track
            .windows(2)
            .filter_map(|w| {
                let (a, b) = (w[0], w[1]);
                let d = [b[0] - a[0], b[1] - a[1]];
                let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
                (len > 1e-9)
                    .then(|| (a, [d[0] / len, d[1] / len], len, ground(a[0], a[1]) + altitude))
            })
            .collect();
        PlannedSwaths {
            segments,
            tan_half: (0.5 * s.sonar.swath_deg).to_radians().tan(),
            range: s.sonar.max_range_m,
        }
    }

    /// How far across track a target `below` metres beneath the sonar is reached.
    pub fn reach(&self, below: f64) -> f64 {
        if !(below > 0.0 && below < self.range) {
            return 0.0;
        }
        (below * self.tan_half).min((self.range * self.range - below * below).sqrt())
    }

    /// Whether a swath of the planned track passes over the point (x, y)
    /// at height z (mission frame, z up), with the swath widened by
    /// `margin` metres each side (negative: narrowed). The margin is how a
    /// caller allows for what the plan does not know at the swath's edge
    /// (seabed slope, ripples, the depth lag): a few decimetres.
    pub fn reaches(&self, x: f64, y: f64, z: f64, margin: f64) -> bool {
        self.segments.iter().any(|&(a, u, len, sonar)| {
            let w = [x - a[0], y - a[1]];
            let along = w[0] * u[0] + w[1] * u[1];
            (0.0..len).contains(&along)
                && (w[0] * u[1] - w[1] * u[0]).abs() <= self.reach(sonar - z) + margin
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skipped_line_leaves_the_strip_between_its_neighbours() {
        let mut s = Scenario::default();
        s.mission.crosshatch = false;
        s.mission.lines_per_direction = 3;
        s.mission.line_spacing_m = 20.0;
        s.mission.line_heading_deg = 0.0;
        s.mission.altitude_m = 6.0;
        s.sonar.swath_deg = 120.0;
        s.sonar.max_range_m = 10.0;
        let flat = PlannedSwaths::new(&s, |_, _| 0.0);
        // Range-limited at 6 m: sqrt(10² − 6²) = 8 m either side.
        assert!((flat.reach(6.0) - 8.0).abs() < 1e-12);
        // Angle-limited 2 m below: 2 tan 60°.
        assert!((flat.reach(2.0) - 2.0 * 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(flat.reach(-1.0), 0.0);
        let (cx, cy) = (s.wreck.east_m, s.wreck.north_m);
        assert!(flat.reaches(cx + 7.9, cy, 0.0, 0.0) && !flat.reaches(cx + 8.1, cy, 0.0, 0.0));
        assert!(flat.reaches(cx + 8.1, cy, 0.0, 0.2) && !flat.reaches(cx + 7.9, cy, 0.0, -0.2));
        let half = s.mission.line_length_m / 2.0;
        let on_line = |p: &PlannedSwaths, x: f64| {
            (0..=20)
                .filter(|k| p.reaches(x, cy - half + f64::from(*k) * half / 10.0, 0.0, 0.0))
                .count()
        };
        assert_eq!(on_line(&flat, cx), 21);
        s.mission.skip_lines = vec![1];
        let skipped = PlannedSwaths::new(&s, |_, _| 0.0);
        // The neighbours stay covered. The turn from line 0 to line 2 runs
        // diagonally across the skipped line's strip (through its middle),
        // so most of it is swept too: only its ends stay bare.
        assert_eq!(on_line(&skipped, cx - 20.0), 21);
        assert_eq!(on_line(&skipped, cx + 20.0), 21);
        let middle = on_line(&skipped, cx);
        assert!(middle < 21, "{middle} of 21 points on the skipped line reached");
        assert!(
            !skipped.reaches(cx, cy - half, 0.0, 0.0) || !skipped.reaches(cx, cy + half, 0.0, 0.0)
        );
        assert!(skipped.reaches(cx, cy, 0.0, 0.0), "the turn crosses the middle");
        // A taller target is reached less far out (angle-limited).
        assert!(skipped.reaches(cx + 20.0 - 7.9, cy, 0.0, 0.0));
        assert!(!skipped.reaches(cx + 20.0 - 7.9, cy, 3.0, 0.0));
    }
}
