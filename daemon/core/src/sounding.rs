//! Soundings and swaths: the values that flow from georeferencing through
//! the filters into the log and the registration.

use serde::{Deserialize, Serialize};

/// Which filters rejected a sounding. Zero means accepted; a flagged
/// sounding is never deleted, only marked.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Flags(pub u16);

impl Flags {
    /// The sonar reported no detection for this beam.
    pub const NO_DETECTION: Flags = Flags(1 << 0);
    /// Outside the static depth / across-track box.
    pub const BOX: Flags = Flags(1 << 1);
    /// Too far above or below the running seabed estimate.
    pub const HEIGHT: Flags = Flags(1 << 2);
    /// Inside the nadir cutoff region.
    pub const NADIR: Flags = Flags(1 << 3);
    /// Beyond the outer cutoff angles.
    pub const OUTER: Flags = Flags(1 << 4);
    /// In a sparsely populated cross-section bin.
    pub const DENSITY: Flags = Flags(1 << 5);
    /// Deviates from the median of its neighbours.
    pub const SPIKE: Flags = Flags(1 << 6);
    /// The sonar marked the detection poor.
    pub const QUALITY: Flags = Flags(1 << 7);
    /// Too steep to its neighbouring beam.
    pub const SLOPE: Flags = Flags(1 << 8);

    pub const fn accepted(self) -> bool {
        self.0 == 0
    }
    pub const fn contains(self, other: Flags) -> bool {
        self.0 & other.0 == other.0
    }
    pub fn insert(&mut self, other: Flags) {
        self.0 |= other.0;
    }
    pub const fn union(self, other: Flags) -> Flags {
        Flags(self.0 | other.0)
    }
}

/// One beam's detection, placed on the Earth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sounding {
    pub ping: u32,
    pub beam: u16,
    /// UTM easting, metres.
    pub easting: f64,
    /// UTM northing, metres.
    pub northing: f64,
    /// Depth below the surface, metres, positive down (`.xyz` exports write `-depth`).
    pub depth: f64,
    /// Beam angle in the sonar frame, radians, positive to starboard.
    pub angle: f32,
    /// Slant range from the sonar, metres.
    pub range: f32,
    /// Horizontal distance across track from the sonar, metres, positive to starboard.
    pub across: f32,
    /// Horizontal distance along track from the sonar, metres, positive forward.
    pub along: f32,
    /// Height of the sounding below the sonar, metres, positive down.
    pub below_sonar: f32,
    /// Quality as the sonar reported it (7027 quality field; 0 unknown).
    pub quality: u32,
    /// Total propagated uncertainty (1 sigma, vertical), metres.
    pub uncertainty: f32,
    pub flags: Flags,
}

/// A sounding at a position and nothing else, for tests that place seabed
/// points: the beam's geometry, quality and uncertainty are zero.
#[cfg(any(test, feature = "test-support"))]
impl Sounding {
    pub fn at(ping: u32, beam: u16, easting: f64, northing: f64, depth: f64) -> Self {
        Sounding {
            ping,
            beam,
            easting,
            northing,
            depth,
            angle: 0.0,
            range: 0.0,
            across: 0.0,
            along: 0.0,
            below_sonar: 0.0,
            quality: 0,
            uncertainty: 0.0,
            flags: Flags::default(),
        }
    }
}

#[cfg(any(test, feature = "test-support"))]
impl Swath {
    /// A swath of 200 beams 0.1 m apart across a track running north, at
    /// `t` seconds and `north` metres up it (UTM zone 33, easting 500 km),
    /// each beam at the depth `depth(east)` gives for its offset east.
    pub fn across_track(t: f64, north: f64, depth: impl Fn(f64) -> f64) -> Self {
        let soundings = (0..200)
            .map(|b| {
                let east = (f64::from(b) - 100.0) * 0.1;
                Sounding::at(0, b, 500_000.0 + east, 4_000_000.0 + north, depth(east))
            })
            .collect();
        Swath {
            ping: 0,
            time_utc_ns: (t * 1e9) as i64,
            pose: VehiclePose {
                easting: 500_000.0,
                northing: 4_000_000.0 + north,
                ..Default::default()
            },
            utm_zone: 33,
            soundings,
        }
    }
}

/// The vehicle's pose at a ping, in the projected frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct VehiclePose {
    pub easting: f64,
    pub northing: f64,
    /// Vehicle reference point depth, metres, positive down.
    pub depth: f64,
    /// DVL altitude above the seabed, metres (NaN when unknown).
    pub altitude: f64,
    /// Radians, right-handed about forward (starboard down positive).
    pub roll: f64,
    /// Radians, bow up positive.
    pub pitch: f64,
    /// Radians clockwise from true north, 0..2π.
    pub heading: f64,
}

/// All beams of one ping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Swath {
    pub ping: u32,
    /// UTC of the ping, nanoseconds since the Unix epoch.
    pub time_utc_ns: i64,
    pub pose: VehiclePose,
    /// UTM zone of the projected coordinates (negative: southern hemisphere).
    pub utm_zone: i8,
    pub soundings: Vec<Sounding>,
}

impl Swath {
    /// Soundings no filter rejected.
    pub fn accepted(&self) -> impl Iterator<Item = &Sounding> {
        self.soundings.iter().filter(|s| s.flags.accepted())
    }
}

/// Soundings of `swaths` as a point cloud for the surveyors' tools: x =
/// easting, y = northing, z = elevation (negative down, the `.xyz`
/// convention), with the per-sounding attributes `ping`, `beam`, `flags`
/// (0 = accepted) and `uncertainty`. `accepted_only` leaves flagged ones out.
pub fn soundings_cloud(swaths: &[Swath], accepted_only: bool) -> crate::cloud::PointCloud {
    use crate::cloud::{PointCloud, ScalarKind};
    let keep = |s: &&Sounding| !accepted_only || s.flags.accepted();
    let all = || swaths.iter().flat_map(|w| w.soundings.iter()).filter(keep);
    let mut cloud =
        PointCloud::from_positions(all().map(|s| [s.easting, s.northing, -s.depth]).collect());
    type Getter = fn(&Sounding) -> f64;
    let attrs: [(&str, ScalarKind, Getter); 4] = [
        ("ping", ScalarKind::U32, |s| f64::from(s.ping)),
        ("beam", ScalarKind::U16, |s| f64::from(s.beam)),
        ("flags", ScalarKind::U16, |s| f64::from(s.flags.0)),
        ("uncertainty", ScalarKind::F32, |s| f64::from(s.uncertainty)),
    ];
    for (name, kind, get) in attrs {
        let values = all().map(get).collect();
        // Lengths match by construction.
        let _ = cloud.set_attribute(name, kind, values);
    }
    cloud
}

/// EPSG code of WGS 84 / UTM zone `zone` (negative: southern hemisphere).
pub fn utm_epsg(zone: i8) -> Option<u32> {
    let n = u32::from(zone.unsigned_abs());
    (1..=60).contains(&n).then(|| if zone > 0 { 32600 + n } else { 32700 + n })
}
