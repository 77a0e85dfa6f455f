//! WGS84, UTM and local east-north-up frames.
//!
//! * [`TransverseMercator`]: the Gauss-Krüger projection with Krüger's
//!   series carried to sixth order in the third flattening `n` (Karney 2011,
//!   "Transverse Mercator with an accuracy of a few nanometres", J. Geodesy
//!   85:475). Within 3900 km of the central meridian its error is a few
//!   nanometres, so it is exact for survey purposes anywhere in a UTM zone
//!   and far beyond it (a zone fixed in the config may be used well outside
//!   its nominal 6°).
//! * [`Utm`] / [`UtmZone`]: zone numbering with the Norway and Svalbard
//!   exceptions, false easting 500 km and false northing 10 000 km in the
//!   southern hemisphere.
//! * [`LocalFrame`]: exact east-north-up about a mission origin through
//!   ECEF, and [`TangentPlane`], a cheap linearisation for hot paths over a
//!   few kilometres.
//!
//! Angles in this module are degrees at the API (what NMEA and config
//! files carry) and radians inside.

use std::f64::consts::PI;

/// WGS84 semi-major axis, metres.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// UTM central scale factor.
pub const UTM_K0: f64 = 0.9996;
/// UTM false easting, metres.
pub const UTM_FALSE_EASTING: f64 = 500_000.0;
/// UTM false northing in the southern hemisphere, metres.
pub const UTM_FALSE_NORTHING_SOUTH: f64 = 10_000_000.0;

const E2: f64 = WGS84_F * (2.0 - WGS84_F);

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeodesyError {
    #[error("latitude {0}° is not a finite value within -90..90")]
    Latitude(f64),
    #[error("longitude {0}° is not finite")]
    Longitude(f64),
    #[error("UTM zone {0} is not within 1..=60")]
    Zone(i32),
    #[error("easting {easting} / northing {northing} is not a finite UTM coordinate")]
    Grid { easting: f64, northing: f64 },
}

fn check_lat_lon(lat_deg: f64, lon_deg: f64) -> Result<(), GeodesyError> {
    if !(lat_deg.is_finite() && (-90.0..=90.0).contains(&lat_deg)) {
        return Err(GeodesyError::Latitude(lat_deg));
    }
    if !lon_deg.is_finite() {
        return Err(GeodesyError::Longitude(lon_deg));
    }
    Ok(())
}

/// Reduces a longitude to `[-180, 180)`.
pub fn normalize_lon_deg(lon_deg: f64) -> f64 {
    let l = (lon_deg + 180.0).rem_euclid(360.0) - 180.0;
    // rem_euclid can round up to exactly 360 for tiny negative inputs.
    if l >= 180.0 { l - 360.0 } else { l }
}

/// A point projected by [`TransverseMercator::forward`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projected {
    /// Metres east of the central meridian (no false easting).
    pub x: f64,
    /// Metres north of the equator (no false northing).
    pub y: f64,
    /// Meridian convergence, radians: the bearing of grid north measured
    /// clockwise from true north (positive east of the central meridian in
    /// the northern hemisphere). A true bearing `b` has grid bearing `b - γ`.
    pub convergence: f64,
    /// Point scale factor (grid distance / ellipsoid distance).
    pub scale: f64,
}

/// Transverse Mercator on WGS84 with Krüger's series to sixth order.
#[derive(Debug, Clone, PartialEq)]
pub struct TransverseMercator {
    k0: f64,
    /// Rectifying radius `A` times `k0`.
    a1k0: f64,
    e: f64,
    alpha: [f64; 6],
    beta: [f64; 6],
}

impl Default for TransverseMercator {
    fn default() -> Self {
        Self::new(UTM_K0)
    }
}

impl TransverseMercator {
    /// WGS84 with central scale factor `k0`.
    pub fn new(k0: f64) -> Self {
        let n = WGS84_F / (2.0 - WGS84_F);
        let n2 = n * n;
        let n3 = n2 * n;
        let n4 = n3 * n;
        let n5 = n4 * n;
        let n6 = n5 * n;
        let a1 = WGS84_A / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0 + n6 / 256.0);
        // Karney (2011) eqs. 35 and 36.
        let alpha = [
            n / 2.0 - 2.0 / 3.0 * n2 + 5.0 / 16.0 * n3 + 41.0 / 180.0 * n4 - 127.0 / 288.0 * n5
                + 7891.0 / 37800.0 * n6,
            13.0 / 48.0 * n2 - 3.0 / 5.0 * n3 + 557.0 / 1440.0 * n4 + 281.0 / 630.0 * n5
                - 1983433.0 / 1935360.0 * n6,
            61.0 / 240.0 * n3 - 103.0 / 140.0 * n4
                + 15061.0 / 26880.0 * n5
                + 167603.0 / 181440.0 * n6,
            49561.0 / 161280.0 * n4 - 179.0 / 168.0 * n5 + 6601661.0 / 7257600.0 * n6,
            34729.0 / 80640.0 * n5 - 3418889.0 / 1995840.0 * n6,
            212378941.0 / 319334400.0 * n6,
        ];
        let beta = [
            n / 2.0 - 2.0 / 3.0 * n2 + 37.0 / 96.0 * n3 - 1.0 / 360.0 * n4 - 81.0 / 512.0 * n5
                + 96199.0 / 604800.0 * n6,
            n2 / 48.0 + n3 / 15.0 - 437.0 / 1440.0 * n4 + 46.0 / 105.0 * n5
                - 1118711.0 / 3870720.0 * n6,
            17.0 / 480.0 * n3 - 37.0 / 840.0 * n4 - 209.0 / 4480.0 * n5 + 5569.0 / 90720.0 * n6,
            4397.0 / 161280.0 * n4 - 11.0 / 504.0 * n5 - 830251.0 / 7257600.0 * n6,
            4583.0 / 161280.0 * n5 - 108847.0 / 3991680.0 * n6,
            20648693.0 / 638668800.0 * n6,
        ];
        Self { k0, a1k0: a1 * k0, e: E2.sqrt(), alpha, beta }
    }

    /// Conformal latitude tangent τ' from geodetic τ = tan φ.
    fn taup(&self, tau: f64) -> f64 {
        let tau1 = tau.hypot(1.0);
        let sig = (self.e * (self.e * tau / tau1).atanh()).sinh();
        tau * sig.hypot(1.0) - sig * tau1
    }

    /// Inverse of [`Self::taup`] by Newton's method (Karney 2011, eq. 19-21).
    fn tau_from_taup(&self, taup: f64) -> f64 {
        let e2m = 1.0 - E2;
        let mut tau = taup / e2m;
        for _ in 0..6 {
            let taupa = self.taup(tau);
            let dtau = (taup - taupa) * (1.0 + e2m * tau * tau)
                / (e2m * tau.hypot(1.0) * taupa.hypot(1.0));
            tau += dtau;
            if dtau.abs() < 1e-15 * tau.abs().max(1.0) {
                break;
            }
        }
        tau
    }

    /// Projects geodetic latitude and longitude relative to the central
    /// meridian (both degrees). `dlon_deg` should lie within ±90°.
    pub fn forward(&self, lat_deg: f64, dlon_deg: f64) -> Projected {
        let phi = lat_deg.to_radians();
        let lam = dlon_deg.to_radians();
        let (slam, clam) = lam.sin_cos();
        // At the poles tan φ is infinite; τ' is then ±∞ too and the
        // formulas below take their limits through atan2 / hypot.
        let tau = if lat_deg.abs() >= 90.0 { phi.signum() * f64::MAX.sqrt() } else { phi.tan() };
        let taup = self.taup(tau);
        let xip = taup.atan2(clam);
        let etap = (slam / taup.hypot(clam)).asinh();

        let mut xi = xip;
        let mut eta = etap;
        // Derivative terms for convergence and scale (Karney eq. 11-12 / 22).
        let mut p = 1.0;
        let mut q = 0.0;
        for (j, a) in self.alpha.iter().enumerate() {
            let k = 2.0 * (j as f64 + 1.0);
            let (s, c) = (k * xip).sin_cos();
            let (sh, ch) = ((k * etap).sinh(), (k * etap).cosh());
            xi += a * s * ch;
            eta += a * c * sh;
            p += k * a * c * ch;
            q += k * a * s * sh;
        }
        let x = self.a1k0 * eta;
        let y = self.a1k0 * xi;

        let gamma_sph = (taup / taup.hypot(1.0) * slam).atan2(clam);
        let gamma = gamma_sph + q.atan2(p);
        let sphi = phi.sin();
        let k_sph = (1.0 - E2 * sphi * sphi).sqrt() * tau.hypot(1.0) / taup.hypot(clam);
        let scale = self.k0 * k_sph * (self.a1k0 / self.k0 / WGS84_A) * p.hypot(q);
        Projected { x, y, convergence: gamma, scale }
    }

    /// Inverse projection: `(x, y)` relative to the central meridian and
    /// equator, metres, to `(lat_deg, dlon_deg)`.
    pub fn reverse(&self, x: f64, y: f64) -> (f64, f64) {
        let xi = y / self.a1k0;
        let eta = x / self.a1k0;
        let mut xip = xi;
        let mut etap = eta;
        for (j, b) in self.beta.iter().enumerate() {
            let k = 2.0 * (j as f64 + 1.0);
            let (s, c) = (k * xi).sin_cos();
            xip -= b * s * (k * eta).cosh();
            etap -= b * c * (k * eta).sinh();
        }
        let (sxip, cxip) = xip.sin_cos();
        let shetap = etap.sinh();
        let taup = sxip / shetap.hypot(cxip);
        let lam = shetap.atan2(cxip);
        let tau = self.tau_from_taup(taup);
        (tau.atan().to_degrees(), lam.to_degrees())
    }
}

/// A UTM zone: number 1..=60 and hemisphere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct UtmZone {
    number: u8,
    north: bool,
}

impl UtmZone {
    pub fn new(number: u8, north: bool) -> Result<Self, GeodesyError> {
        if (1..=60).contains(&number) {
            Ok(Self { number, north })
        } else {
            Err(GeodesyError::Zone(i32::from(number)))
        }
    }

    /// The zone a position falls in, with the Norway (32V) and Svalbard
    /// (31X, 33X, 35X, 37X) exceptions; the hemisphere from the latitude's
    /// sign (the equator belongs to the north).
    pub fn from_lat_lon(lat_deg: f64, lon_deg: f64) -> Result<Self, GeodesyError> {
        check_lat_lon(lat_deg, lon_deg)?;
        let lon = normalize_lon_deg(lon_deg);
        let mut number = ((lon + 180.0) / 6.0).floor() as i32 + 1;
        if (56.0..64.0).contains(&lat_deg) && (3.0..12.0).contains(&lon) {
            number = 32;
        }
        if (72.0..84.0).contains(&lat_deg) && (0.0..42.0).contains(&lon) {
            number = if lon < 9.0 {
                31
            } else if lon < 21.0 {
                33
            } else if lon < 33.0 {
                35
            } else {
                37
            };
        }
        let number = number.clamp(1, 60) as u8;
        Ok(Self { number, north: lat_deg >= 0.0 })
    }

    /// Zone number and hemisphere in the `Swath::utm_zone` convention:
    /// negative in the southern hemisphere.
    pub fn from_signed(zone: i8) -> Result<Self, GeodesyError> {
        let number = zone.unsigned_abs();
        Self::new(number, zone > 0)
    }

    pub fn number(self) -> u8 {
        self.number
    }
    pub fn is_north(self) -> bool {
        self.north
    }
    /// `+zone` north, `-zone` south (the `Swath::utm_zone` convention).
    pub fn signed(self) -> i8 {
        // number is 1..=60, always representable.
        let n = self.number as i8;
        if self.north { n } else { -n }
    }
    /// Longitude of the zone's central meridian, degrees.
    pub fn central_meridian_deg(self) -> f64 {
        f64::from(self.number) * 6.0 - 183.0
    }
    /// EPSG code of "WGS 84 / UTM zone N{N|S}".
    pub fn epsg(self) -> u32 {
        u32::from(self.number) + if self.north { 32600 } else { 32700 }
    }
}

impl std::fmt::Display for UtmZone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}{}", self.number, if self.north { 'N' } else { 'S' })
    }
}

/// A position in UTM, with the grid convergence and point scale there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtmPoint {
    pub easting: f64,
    pub northing: f64,
    pub zone: UtmZone,
    /// Radians; see [`Projected::convergence`].
    pub convergence: f64,
    pub scale: f64,
}

/// WGS84 <-> UTM in one zone.
#[derive(Debug, Clone, PartialEq)]
pub struct Utm {
    tm: TransverseMercator,
    zone: UtmZone,
}

impl Utm {
    pub fn new(zone: UtmZone) -> Self {
        Self { tm: TransverseMercator::new(UTM_K0), zone }
    }

    /// The projection for the zone a position falls in.
    pub fn for_position(lat_deg: f64, lon_deg: f64) -> Result<Self, GeodesyError> {
        Ok(Self::new(UtmZone::from_lat_lon(lat_deg, lon_deg)?))
    }

    pub fn zone(&self) -> UtmZone {
        self.zone
    }

    /// Projects into this zone, whatever zone the point really falls in.
    pub fn forward(&self, lat_deg: f64, lon_deg: f64) -> Result<UtmPoint, GeodesyError> {
        check_lat_lon(lat_deg, lon_deg)?;
        let dlon = normalize_lon_deg(lon_deg - self.zone.central_meridian_deg());
        let p = self.tm.forward(lat_deg, dlon);
        let false_northing = if self.zone.north { 0.0 } else { UTM_FALSE_NORTHING_SOUTH };
        Ok(UtmPoint {
            easting: p.x + UTM_FALSE_EASTING,
            northing: p.y + false_northing,
            zone: self.zone,
            convergence: p.convergence,
            scale: p.scale,
        })
    }

    /// Grid to `(lat_deg, lon_deg)`, longitude in `[-180, 180)`.
    pub fn reverse(&self, easting: f64, northing: f64) -> Result<(f64, f64), GeodesyError> {
        if !(easting.is_finite() && northing.is_finite()) {
            return Err(GeodesyError::Grid { easting, northing });
        }
        let false_northing = if self.zone.north { 0.0 } else { UTM_FALSE_NORTHING_SOUTH };
        let (lat, dlon) = self.tm.reverse(easting - UTM_FALSE_EASTING, northing - false_northing);
        Ok((lat, normalize_lon_deg(dlon + self.zone.central_meridian_deg())))
    }

    /// Convergence and scale at a grid position (through the inverse).
    pub fn grid_factors(&self, easting: f64, northing: f64) -> Result<GridFactors, GeodesyError> {
        let (lat, lon) = self.reverse(easting, northing)?;
        let p = self.forward(lat, lon)?;
        Ok(GridFactors::new(p.convergence, p.scale))
    }
}

/// Turns a short east-north offset on the ellipsoid into a grid offset:
/// rotation by the meridian convergence and the point scale factor. Over
/// the 10 m of a swath the convergence alone matters at the centimetre level
/// (0.3° in Malta, UTM 33N), so the georeferencing applies it per ping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridFactors {
    /// `scale * cos(convergence)`.
    pub kc: f64,
    /// `scale * sin(convergence)`.
    pub ks: f64,
}

impl GridFactors {
    pub fn new(convergence: f64, scale: f64) -> Self {
        let (s, c) = convergence.sin_cos();
        Self { kc: scale * c, ks: scale * s }
    }
    /// No rotation, unit scale (a local metric frame).
    pub const IDENTITY: GridFactors = GridFactors { kc: 1.0, ks: 0.0 };

    /// `(east, north)` metres on the ground to `(Δeasting, Δnorthing)` on the grid.
    #[inline]
    pub fn apply(&self, east: f64, north: f64) -> (f64, f64) {
        // Grid bearing = true bearing - γ: a counter-clockwise turn by γ.
        (self.kc * east - self.ks * north, self.ks * east + self.kc * north)
    }
}

/// Earth-centred, Earth-fixed coordinates, metres.
pub fn geodetic_to_ecef(lat_deg: f64, lon_deg: f64, h: f64) -> [f64; 3] {
    let (sp, cp) = lat_deg.to_radians().sin_cos();
    let (sl, cl) = lon_deg.to_radians().sin_cos();
    let n = WGS84_A / (1.0 - E2 * sp * sp).sqrt();
    [(n + h) * cp * cl, (n + h) * cp * sl, (n * (1.0 - E2) + h) * sp]
}

/// ECEF to `(lat_deg, lon_deg, h)`, iterating to 1e-12 rad (well under a
/// micrometre), robust at the poles.
pub fn ecef_to_geodetic(p: [f64; 3]) -> (f64, f64, f64) {
    let [x, y, z] = p;
    let lon = y.atan2(x);
    let r = x.hypot(y);
    if r < 1e-9 {
        let b = WGS84_A * (1.0 - WGS84_F);
        let lat = if z >= 0.0 { 90.0 } else { -90.0 };
        return (lat, lon.to_degrees(), z.abs() - b);
    }
    let mut phi = z.atan2(r * (1.0 - E2));
    let mut h = 0.0;
    for _ in 0..10 {
        let (sp, cp) = phi.sin_cos();
        let n = WGS84_A / (1.0 - E2 * sp * sp).sqrt();
        // Height from whichever of r, z is better conditioned.
        h = if cp.abs() > 0.5 { r / cp - n } else { z / sp - n * (1.0 - E2) };
        let next = z.atan2(r * (1.0 - E2 * n / (n + h)));
        let done = (next - phi).abs() < 1e-13;
        phi = next;
        if done {
            break;
        }
    }
    (phi.to_degrees(), lon.to_degrees(), h)
}

/// Exact east-north-up about a mission origin, through ECEF.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalFrame {
    origin_ecef: [f64; 3],
    /// Rows: east, north, up unit vectors in ECEF.
    rot: [[f64; 3]; 3],
}

impl LocalFrame {
    pub fn new(lat_deg: f64, lon_deg: f64, h: f64) -> Result<Self, GeodesyError> {
        check_lat_lon(lat_deg, lon_deg)?;
        let (sp, cp) = lat_deg.to_radians().sin_cos();
        let (sl, cl) = lon_deg.to_radians().sin_cos();
        Ok(Self {
            origin_ecef: geodetic_to_ecef(lat_deg, lon_deg, h),
            rot: [[-sl, cl, 0.0], [-sp * cl, -sp * sl, cp], [cp * cl, cp * sl, sp]],
        })
    }

    /// Geodetic to `[east, north, up]` metres.
    pub fn to_enu(&self, lat_deg: f64, lon_deg: f64, h: f64) -> [f64; 3] {
        let p = geodetic_to_ecef(lat_deg, lon_deg, h);
        let d =
            [p[0] - self.origin_ecef[0], p[1] - self.origin_ecef[1], p[2] - self.origin_ecef[2]];
        let r = &self.rot;
        [
            r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2],
            r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2],
            r[2][0] * d[0] + r[2][1] * d[1] + r[2][2] * d[2],
        ]
    }

    /// `[east, north, up]` to `(lat_deg, lon_deg, h)`.
    pub fn to_geodetic(&self, enu: [f64; 3]) -> (f64, f64, f64) {
        let r = &self.rot;
        let o = &self.origin_ecef;
        let p = [
            o[0] + r[0][0] * enu[0] + r[1][0] * enu[1] + r[2][0] * enu[2],
            o[1] + r[0][1] * enu[0] + r[1][1] * enu[1] + r[2][1] * enu[2],
            o[2] + r[0][2] * enu[0] + r[1][2] * enu[1] + r[2][2] * enu[2],
        ];
        ecef_to_geodetic(p)
    }
}

/// Local tangent plane about an origin: east and north from latitude and
/// longitude differences scaled by the radii of curvature at the origin.
/// Two multiplications per point; the error grows with the square of the
/// distance (about 1 mm at 1 km, 0.1 m at 10 km at mid latitudes), fine
/// for the few hundred metres of a wreck site.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TangentPlane {
    lat0: f64,
    lon0: f64,
    m_per_deg_lat: f64,
    m_per_deg_lon: f64,
}

impl TangentPlane {
    pub fn new(lat_deg: f64, lon_deg: f64, h: f64) -> Result<Self, GeodesyError> {
        check_lat_lon(lat_deg, lon_deg)?;
        let (sp, cp) = lat_deg.to_radians().sin_cos();
        let w = (1.0 - E2 * sp * sp).sqrt();
        let n = WGS84_A / w;
        let m = WGS84_A * (1.0 - E2) / (w * w * w);
        Ok(Self {
            lat0: lat_deg,
            lon0: lon_deg,
            m_per_deg_lat: (m + h) * PI / 180.0,
            m_per_deg_lon: (n + h) * cp * PI / 180.0,
        })
    }

    /// `(east, north)` metres.
    #[inline]
    pub fn to_en(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let dlon = normalize_lon_deg(lon_deg - self.lon0);
        (dlon * self.m_per_deg_lon, (lat_deg - self.lat0) * self.m_per_deg_lat)
    }

    /// `(lat_deg, lon_deg)`.
    #[inline]
    pub fn to_lat_lon(&self, east: f64, north: f64) -> (f64, f64) {
        (
            self.lat0 + north / self.m_per_deg_lat,
            normalize_lon_deg(self.lon0 + east / self.m_per_deg_lon),
        )
    }
}
