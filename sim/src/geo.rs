//! The little geodesy the simulator needs on its own: WGS84 latitude and
//! longitude to and from UTM (Krüger series to sixth order, Karney 2011,
//! sub-millimetre within a zone), and UTC text to Unix time.
//!
//! Kept inside the simulator on purpose: truth must not depend on the
//! daemon's `geodesy` module it is used to test.

const A: f64 = 6_378_137.0;
const F: f64 = 1.0 / 298.257_223_563;
const K0: f64 = 0.9996;
const FALSE_EASTING: f64 = 500_000.0;
const FALSE_NORTHING_SOUTH: f64 = 10_000_000.0;

struct Series {
    e: f64,
    big_a: f64,
    alpha: [f64; 6],
    beta: [f64; 6],
}

fn series() -> Series {
    let n = F / (2.0 - F);
    let n2 = n * n;
    let n3 = n2 * n;
    let n4 = n3 * n;
    let n5 = n4 * n;
    let n6 = n5 * n;
    let big_a = A / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0 + n6 / 256.0);
    let alpha = [
        n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0 + 41.0 * n4 / 180.0 - 127.0 * n5 / 288.0
            + 7891.0 * n6 / 37800.0,
        13.0 * n2 / 48.0 - 3.0 * n3 / 5.0 + 557.0 * n4 / 1440.0 + 281.0 * n5 / 630.0
            - 1_983_433.0 * n6 / 1_935_360.0,
        61.0 * n3 / 240.0 - 103.0 * n4 / 140.0
            + 15061.0 * n5 / 26880.0
            + 167_603.0 * n6 / 181_440.0,
        49561.0 * n4 / 161_280.0 - 179.0 * n5 / 168.0 + 6_601_661.0 * n6 / 7_257_600.0,
        34729.0 * n5 / 80640.0 - 3_418_889.0 * n6 / 1_995_840.0,
        212_378_941.0 * n6 / 319_334_400.0,
    ];
    let beta = [
        n / 2.0 - 2.0 * n2 / 3.0 + 37.0 * n3 / 96.0 - n4 / 360.0 - 81.0 * n5 / 512.0
            + 96199.0 * n6 / 604_800.0,
        n2 / 48.0 + n3 / 15.0 - 437.0 * n4 / 1440.0 + 46.0 * n5 / 105.0
            - 1_118_711.0 * n6 / 3_870_720.0,
        17.0 * n3 / 480.0 - 37.0 * n4 / 840.0 - 209.0 * n5 / 4480.0 + 5569.0 * n6 / 90720.0,
        4397.0 * n4 / 161_280.0 - 11.0 * n5 / 504.0 - 830_251.0 * n6 / 7_257_600.0,
        4583.0 * n5 / 161_280.0 - 108_847.0 * n6 / 3_991_680.0,
        20_648_693.0 * n6 / 638_668_800.0,
    ];
    Series { e: (F * (2.0 - F)).sqrt(), big_a, alpha, beta }
}

/// The standard UTM zone of a longitude (no Norway/Svalbard exceptions).
pub fn standard_zone(lon_deg: f64) -> u8 {
    let z = ((lon_deg + 180.0) / 6.0).floor() as i64 + 1;
    z.clamp(1, 60) as u8
}

fn central_meridian(zone: u8) -> f64 {
    (f64::from(zone) * 6.0 - 183.0).to_radians()
}

/// WGS84 latitude/longitude (degrees) to UTM easting/northing in `zone`
/// (northern hemisphere when `lat_deg >= 0`).
pub fn to_utm(lat_deg: f64, lon_deg: f64, zone: u8) -> (f64, f64) {
    let s = series();
    let phi = lat_deg.to_radians();
    let lam = lon_deg.to_radians() - central_meridian(zone);
    let tau = phi.tan();
    let sigma = (s.e * (s.e * tau / (1.0 + tau * tau).sqrt()).atanh()).sinh();
    let tau_p = tau * (1.0 + sigma * sigma).sqrt() - sigma * (1.0 + tau * tau).sqrt();
    let xi_p = tau_p.atan2(lam.cos());
    let eta_p = (lam.sin() / (tau_p * tau_p + lam.cos().powi(2)).sqrt()).asinh();
    let mut xi = xi_p;
    let mut eta = eta_p;
    for (j, a) in s.alpha.iter().enumerate() {
        let k = 2.0 * (j as f64 + 1.0);
        xi += a * (k * xi_p).sin() * (k * eta_p).cosh();
        eta += a * (k * xi_p).cos() * (k * eta_p).sinh();
    }
    let easting = FALSE_EASTING + K0 * s.big_a * eta;
    let mut northing = K0 * s.big_a * xi;
    if lat_deg < 0.0 {
        northing += FALSE_NORTHING_SOUTH;
    }
    (easting, northing)
}

/// UTM easting/northing in `zone` back to WGS84 latitude/longitude (degrees).
pub fn from_utm(easting: f64, northing: f64, zone: u8, north: bool) -> (f64, f64) {
    let s = series();
    let y = if north { northing } else { northing - FALSE_NORTHING_SOUTH };
    let xi = y / (K0 * s.big_a);
    let eta = (easting - FALSE_EASTING) / (K0 * s.big_a);
    let mut xi_p = xi;
    let mut eta_p = eta;
    for (j, b) in s.beta.iter().enumerate() {
        let k = 2.0 * (j as f64 + 1.0);
        xi_p -= b * (k * xi).sin() * (k * eta).cosh();
        eta_p -= b * (k * xi).cos() * (k * eta).sinh();
    }
    let tau_p = xi_p.sin() / (eta_p.sinh().powi(2) + xi_p.cos().powi(2)).sqrt();
    // Newton on tau'(tau) = tau_p (Karney 2011, eq. 19-21).
    let e2 = s.e * s.e;
    let mut tau = tau_p;
    for _ in 0..8 {
        let sq = (1.0 + tau * tau).sqrt();
        let sigma = (s.e * (s.e * tau / sq).atanh()).sinh();
        let tp = tau * (1.0 + sigma * sigma).sqrt() - sigma * sq;
        let d = (tau_p - tp) / (1.0 + tp * tp).sqrt() * (1.0 + (1.0 - e2) * tau * tau)
            / ((1.0 - e2) * sq);
        tau += d;
        if d.abs() < 1e-14 {
            break;
        }
    }
    let lat = tau.atan().to_degrees();
    let lon = (central_meridian(zone) + eta_p.sinh().atan2(xi_p.cos())).to_degrees();
    (lat, lon)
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
