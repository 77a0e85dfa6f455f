//! The numbers of bathymetric SLAM, each with the reason for its value.

/// How the INS's navigation drifts: the covariance of the odometry between
/// consecutive submaps. A DVL-aided INS drifts at a nearly constant rate (a
/// current the DVL does not see) plus a random walk, and its depth comes from
/// a pressure sensor, which does not drift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriftModel {
    /// Horizontal position random walk, metres per √second.
    pub random_walk: f64,
    /// Vertical random walk of the navigated depth, metres per √second.
    pub depth_walk: f64,
    /// How far the drift rate wanders, (m/s) per √second: a turning current.
    pub rate_walk: f64,
    /// The drift rate before any closure has seen it, m/s (1 sigma): the
    /// strongest current the DVL can miss on a survey vehicle.
    pub rate_prior: f64,
    /// Where the first submap is, metres (1 sigma, horizontal): the
    /// navigation's own start. Absolute position is not observable without
    /// a model; the graph only needs an anchor.
    pub start: f64,
}

impl Default for DriftModel {
    fn default() -> Self {
        DriftModel {
            random_walk: 0.005,
            depth_walk: 0.003,
            rate_walk: 2e-4,
            rate_prior: 0.04,
            start: 0.5,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlamParams {
    /// Along-track distance per submap, metres. Short enough that the drift
    /// inside one stays small at the drift rates the tests run (millimetres
    /// a second: at the 4 cm/s the issue allows it would be about 13 cm
    /// across a 3.3 s submap registered as rigid, not yet tried), long
    /// enough that a submap crossing another at right angles shares a
    /// patch of seabed several metres across. The graph interpolates
    /// between submap centres, so the drift's rate is followed in between.
    pub submap_length_m: f64,
    /// A gap in the swaths longer than this ends the submap, seconds.
    pub max_gap_s: f64,
    /// Voxel of the thinned submap, metres: the MB2250's footprint at 6 m
    /// (0.1–0.2 m across the swath), and five samples a wavelength of the
    /// 0.9 m sand ripples, which are what constrains a bare seabed sideways.
    pub voxel_m: f64,
    /// Points kept per submap. A 5 m stretch of a 120° swath at 8 m
    /// altitude covers 140 m², 3,500 voxels; the cap bounds a wreck's extra
    /// relief: 4,000 points and their normals are 96 kB, so a 2-hour survey
    /// at 1.5 m/s (2,200 submaps) holds about 210 MB.
    pub max_points: usize,
    /// Cell of the coarse footprint used to find overlapping submaps, metres.
    pub footprint_cell_m: f64,
    /// Shared footprint cells before a pair is registered: 12 cells of 2 m
    /// are 48 m², a patch of seabed several ripples and swath-widths across.
    pub min_overlap_cells: usize,
    /// Older submaps registered per new one, best overlap first: bounds the
    /// work per submap on a payload computer.
    pub max_closures_per_submap: usize,
    /// Submaps this close in sequence are tied by odometry, not registered.
    pub min_separation: u32,
    /// A submap whose track turned more than this, degrees, is not
    /// registered (it stays in the graph, tied by odometry). Surveyors cut
    /// the turns from their lines: the swath fans out over seabed the
    /// straight passes cover at other angles, and there registrations that
    /// pass every gate on quality are wrong by decimetres.
    pub max_turn_deg: f64,
    /// Starting correspondence distance of a closure, metres: the drift two
    /// passes accumulate between them on a long line, beyond the graph's
    /// prediction.
    pub max_distance_m: f64,
    /// Gates on a closure's quality: matched share of the new submap's
    /// points, robust sigma of the residuals, and how far the answer may
    /// move from its warm start.
    pub min_matched_share: f64,
    pub max_sigma_m: f64,
    pub max_shift_m: f64,
    /// Factor on a closure's covariance: neighbouring residuals are not
    /// independent (the same ripple, the same ping's navigation noise), so
    /// the information of n correlated residuals is less than n times one's.
    pub inflation: f64,
    /// A direction of a closure whose standard deviation is above this is
    /// dropped (metres): on a flat seabed the horizontal ones, on sand
    /// ripples the one along the crests.
    pub max_direction_sigma_m: f64,
    /// The graph's error in its guess of two overlapping submaps' relative
    /// horizontal position, metres (1σ): what a closure that measures the
    /// depth alone on a seabed of slight slope adds to its variance (see
    /// [`super::information`]).
    /// Twice the nominal drift over the return leg of a line. Also how far
    /// off its answer a closure that constrains the horizontal is started
    /// again, to see that it comes back.
    pub guess_sigma_m: f64,
    /// Directions of closures closer than this, degrees, are taken as the
    /// one direction (see [`super::information::align`]).
    pub align_deg: f64,
    /// Where a closure on a slope holds the offset along the plane's
    /// normal, depth and position down the slope together, instead of the
    /// depth alone: on planes leaning at least this many degrees (`None`:
    /// nowhere, the depth alone everywhere). The depth alone there takes
    /// the error of the graph's horizontal guess for depth (its variance
    /// carries `guess_sigma_m` times the slope, which the guess exceeds
    /// where the drift along the contour goes unmeasured). Off: on drawn
    /// slopes it more than halves the median site's offsets at twice the
    /// nominal drift, but on some sites at the nominal drift it makes them
    /// worse than navigation alone, for a reason not yet found. When on,
    /// 2°: below it a centimetre of depth is more than 30 cm down the
    /// slope, the plane says little of the horizontal, and one such
    /// closure would set the drift's rate along the slope for the rest of
    /// the survey.
    pub slope_normal_deg: Option<f64>,
    /// Closures that constrain the horizontal in one direction only (sand
    /// ripples, a slope) enter the graph once this many new submaps have
    /// given them (nothing yet checks that they agree): on a
    /// bare site the first is the graph's only word on the drift along
    /// that direction, and with nothing to contradict it, its error sets
    /// the drift's rate for the rest of the survey.
    pub min_partial_closures: usize,
    pub drift: DriftModel,
    /// The solver's stopping rule: residual norm relative to the right-hand
    /// side, and an iteration cap (per update).
    pub solve_tolerance: f64,
    pub max_solve_iterations: usize,
}

impl Default for SlamParams {
    fn default() -> Self {
        SlamParams {
            submap_length_m: 5.0,
            max_gap_s: 2.0,
            voxel_m: 0.2,
            max_points: 4_000,
            footprint_cell_m: 2.0,
            min_overlap_cells: 12,
            max_closures_per_submap: 4,
            min_separation: 3,
            max_turn_deg: 5.0,
            max_distance_m: 1.0,
            min_matched_share: 0.15,
            max_sigma_m: 0.05,
            max_shift_m: 1.5,
            inflation: 9.0,
            max_direction_sigma_m: 0.03,
            guess_sigma_m: 0.2,
            slope_normal_deg: None,
            min_partial_closures: 3,
            align_deg: 3.0,
            drift: DriftModel::default(),
            solve_tolerance: 1e-10,
            max_solve_iterations: 4_000,
        }
    }
}
