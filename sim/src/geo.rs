//! The geodesy the simulator needs: WGS84 latitude and longitude to and
//! from UTM in the scenario's zone, the mission frame's linear map onto the
//! grid, and UTC text to Unix time.
//!
//! The projection itself is the daemon's (`seafuse_core::geodesy`), so there is
//! one Krüger series in the workspace. Truth still has a check of its own:
//! the published UTM example below, and the daemon's geodesy tests against
//! Karney's published test set.

use seafuse_core::geodesy::{Utm, UtmZone, WGS84_A as A, WGS84_F as F};

/// The standard UTM zone of a longitude (no Norway/Svalbard exceptions:
/// a scenario names its zone, or takes this one).
pub fn standard_zone(lon_deg: f64) -> u8 {
    let z = ((lon_deg + 180.0) / 6.0).floor() as i64 + 1;
    z.clamp(1, 60) as u8
}

/// WGS84 latitude/longitude (degrees) to UTM easting/northing in `zone`
/// (northern hemisphere when `lat_deg >= 0`). NaN for a zone outside
/// 1..=60 or a latitude off the globe, which a validated scenario never
/// gives.
pub fn to_utm(lat_deg: f64, lon_deg: f64, zone: u8) -> (f64, f64) {
    UtmZone::new(zone, lat_deg >= 0.0)
        .and_then(|z| Utm::new(z).forward(lat_deg, lon_deg))
        .map_or((f64::NAN, f64::NAN), |p| (p.easting, p.northing))
}

/// UTM easting/northing in `zone` back to WGS84 latitude/longitude
/// (degrees); NaN as for [`to_utm`].
pub fn from_utm(easting: f64, northing: f64, zone: u8, north: bool) -> (f64, f64) {
    UtmZone::new(zone, north)
        .and_then(|z| Utm::new(z).reverse(easting, northing))
        .unwrap_or((f64::NAN, f64::NAN))
}

/// `YYYY-MM-DDTHH:MM:SSZ` (optionally with fractional seconds) to Unix
/// nanoseconds.
pub fn parse_utc(text: &str) -> Option<i64> {
    let t = text.strip_suffix('Z')?;
    let (date, time) = t.split_once('T')?;
    let mut d = date.split('-');
    let year: i64 = d.next()?.parse().ok()?;
    let month: i64 = d.next()?.parse().ok()?;
    let day: i64 = d.next()?.parse().ok()?;
    if d.next().is_some() || !(1..=12).contains(&month) || !(1..=31).contains(&day) {
        return None;
    }
    let mut h = time.split(':');
    let hour: i64 = h.next()?.parse().ok()?;
    let minute: i64 = h.next()?.parse().ok()?;
    let sec: f64 = h.next()?.parse().ok()?;
    if h.next().is_some() || !(0..24).contains(&hour) || !(0..60).contains(&minute) {
        return None;
    }
    if !(0.0..61.0).contains(&sec) {
        return None;
    }
    let days = days_from_civil(year, month, day);
    let whole = ((days * 24 + hour) * 60 + minute) * 60;
    Some(whole * 1_000_000_000 + (sec * 1e9).round() as i64)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (Howard Hinnant).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The mission frame (true east-north-up metres at the origin) mapped onto
/// the UTM grid: origin plus the projection's local Jacobian, which carries
/// the grid convergence (grid north is not true north off the central
/// meridian) and the point scale factor (~0.9996). Within ±50 m of the
/// origin the linear map is within a millimetre of the projection; truth
/// and every sensor output go through the same map, so they agree exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridMap {
    pub origin_utm: [f64; 2],
    /// d(easting, northing) / d(east, north).
    pub jacobian: [[f64; 2]; 2],
    inverse: [[f64; 2]; 2],
}

impl GridMap {
    pub fn new(lat_deg: f64, lon_deg: f64, zone: u8) -> Self {
        let e2 = F * (2.0 - F);
        let phi = lat_deg.to_radians();
        let w = (1.0 - e2 * phi.sin().powi(2)).sqrt();
        // Meridional and prime-vertical radii of curvature.
        let m = A * (1.0 - e2) / (w * w * w);
        let n = A / w;
        let h = 50.0;
        let dlat = (h / m).to_degrees();
        let dlon = (h / (n * phi.cos())).to_degrees();
        let p = |la: f64, lo: f64| to_utm(la, lo, zone);
        let (ee, ne) = p(lat_deg, lon_deg + dlon);
        let (ew, nw) = p(lat_deg, lon_deg - dlon);
        let (en, nn) = p(lat_deg + dlat, lon_deg);
        let (es, ns) = p(lat_deg - dlat, lon_deg);
        let j = [
            [(ee - ew) / (2.0 * h), (en - es) / (2.0 * h)],
            [(ne - nw) / (2.0 * h), (nn - ns) / (2.0 * h)],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        let inverse = [[j[1][1] / det, -j[0][1] / det], [-j[1][0] / det, j[0][0] / det]];
        let (e0, n0) = p(lat_deg, lon_deg);
        Self { origin_utm: [e0, n0], jacobian: j, inverse }
    }

    /// Mission (east, north) metres to UTM (easting, northing).
    pub fn to_utm(&self, x: f64, y: f64) -> [f64; 2] {
        let j = &self.jacobian;
        [
            self.origin_utm[0] + j[0][0] * x + j[0][1] * y,
            self.origin_utm[1] + j[1][0] * x + j[1][1] * y,
        ]
    }

    /// UTM (easting, northing) to mission (east, north) metres.
    pub fn from_utm(&self, e: f64, n: f64) -> [f64; 2] {
        let (de, dn) = (e - self.origin_utm[0], n - self.origin_utm[1]);
        let i = &self.inverse;
        [i[0][0] * de + i[0][1] * dn, i[1][0] * de + i[1][1] * dn]
    }

    /// Meridian convergence: the bearing of grid north clockwise from true
    /// north, radians (Karney's γ; grid bearing = true bearing − γ).
    pub fn convergence(&self) -> f64 {
        // The Jacobian maps true north onto the grid at bearing −γ.
        -self.jacobian[0][1].atan2(self.jacobian[1][1])
    }

    /// Point scale factor.
    pub fn scale(&self) -> f64 {
        (self.jacobian[0][0] * self.jacobian[1][1] - self.jacobian[0][1] * self.jacobian[1][0])
            .sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn central_meridian_on_the_equator() {
        let (e, n) = to_utm(0.0, 15.0, 33);
        assert!((e - 500_000.0).abs() < 1e-6 && n.abs() < 1e-6, "{e} {n}");
    }

    #[test]
    fn published_example() {
        // The CN Tower example of the UTM literature: 43°38′33.24″N
        // 79°23′13.7″W is 17T 630084 m E 4833438 m N (rounded to a metre).
        let lat = 43.0 + 38.0 / 60.0 + 33.24 / 3600.0;
        let lon = -(79.0 + 23.0 / 60.0 + 13.7 / 3600.0);
        let (e, n) = to_utm(lat, lon, standard_zone(lon));
        assert_eq!(standard_zone(lon), 17);
        assert!((e - 630_084.0).abs() < 1.0, "{e}");
        assert!((n - 4_833_438.0).abs() < 1.0, "{n}");
    }

    #[test]
    fn round_trip_is_sub_millimetre() {
        for &(lat, lon) in &[(35.82, 14.57), (-33.9, 18.4), (60.1, 10.9), (0.5, 12.1)] {
            let zone = standard_zone(lon);
            let (e, n) = to_utm(lat, lon, zone);
            let (lat2, lon2) = from_utm(e, n, zone, lat >= 0.0);
            let (e2, n2) = to_utm(lat2, lon2, zone);
            assert!((e - e2).abs() < 1e-4 && (n - n2).abs() < 1e-4, "{lat} {lon}");
            assert!((lat - lat2).abs() < 1e-9 && (lon - lon2).abs() < 1e-9);
        }
    }

    #[test]
    fn grid_map_matches_the_projection_over_a_site() {
        let g = GridMap::new(35.821, 14.575, 33);
        // West of the central meridian in the northern hemisphere, grid
        // north lies west of true north: negative convergence.
        assert!(g.convergence() < 0.0 && g.convergence() > -0.01, "{}", g.convergence());
        assert!((g.scale() - 0.9996).abs() < 2e-4, "{}", g.scale());
        // 50 m east and north (a wreck site): the linear map stays within a
        // millimetre of the projection (the convergence changes by ~1e-7
        // rad per metre, so the map is meant for sites, not whole zones).
        let e2 = F * (2.0 - F);
        let phi = 35.821f64.to_radians();
        let w = (1.0 - e2 * phi.sin().powi(2)).sqrt();
        let dlat = (50.0 * w * w * w / (A * (1.0 - e2))).to_degrees();
        let dlon = (50.0 * w / (A * phi.cos())).to_degrees();
        let (e, n) = to_utm(35.821 + dlat, 14.575 + dlon, 33);
        let [e2_, n2_] = g.to_utm(50.0, 50.0);
        assert!((e - e2_).abs() < 1e-3 && (n - n2_).abs() < 1e-3, "{} {}", e - e2_, n - n2_);
        let [x, y] = g.from_utm(e2_, n2_);
        assert!((x - 50.0).abs() < 1e-9 && (y - 50.0).abs() < 1e-9);
    }

    #[test]
    fn utc_text() {
        assert_eq!(parse_utc("1970-01-01T00:00:00Z"), Some(0));
        assert_eq!(parse_utc("2024-06-12T09:00:00Z"), Some(1_718_182_800_000_000_000));
        assert_eq!(parse_utc("2024-06-12T09:00:00"), None);
        assert_eq!(parse_utc("2024-13-12T09:00:00Z"), None);
    }
}
