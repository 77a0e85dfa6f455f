//! Projection checks against Karney's published transverse Mercator test
//! set and round trips.

use proptest::prelude::*;
use seafuse_core::geodesy::*;

/// Lines of `TMcoords.dat` (C. F. F. Karney, "Test data for the transverse
/// Mercator projection", 2009, doi:10.5281/zenodo.32470): latitude,
/// longitude from the central meridian (degrees, exact), easting, northing
/// (k0 = 0.9996, no false origin; accurate to 0.1 pm), convergence
/// (degrees) and scale. Chosen within 3900 km of the central meridian,
/// where the sixth-order series is good to nanometres.
const TM_COORDS: &str = "
27.203894742072 7.440229319956 738062.0477794809553 3031007.0741158638797 3.416801681625375868 1.00633168074600267019
42.701376407719 7.572738186139 620365.9050898417601 4755542.0265620241836 5.152021939103753522 1.00433819291969569998
40.552052236608 3.10605643618 263004.7709889716198 4493669.7624508701848 2.020523080004668331 1.00045152537558245158
3.501241735308 27.806507229666 3217221.7394620754606 437776.1191609587993 1.848169127986085672 1.13055811977484279446
58.582623413754 16.755557927357 967777.1585538550834 6615684.2665918122107 14.410044184805568143 1.01110049967174710461
11.99878827065 17.597873384909 1943965.1346867432457 1389972.228689978338 3.774868749144232083 1.04672441163442516954
33.776224430873 16.280993301103 1515136.7582917435602 3858996.0875369629012 9.225127467948732285 1.02802878359903348214
79.932747307768 25.363621893141 479854.3734451901139 8980501.3898956884036 25.021222386954738067 1.00241454728029893439
48.979056611144 16.474541916245 1202993.4591584864223 5557316.0535990491813 12.579061086594141623 1.01742642054231242781
3.28727188791 22.917603895056 2616733.138544322417 394644.4638147892681 1.390425099091137669 1.08559457351075303955
.527262488978 11.684209132768 1309272.2164321123566 59520.0288993871333 .109069182167531056 1.02089660980397436268
20.166741997072 3.143947731274 328652.2771294843991 2233043.9588736710395 1.084863297347176706 1.00093521803437134364
68.071020468737 19.392822879186 796987.2811043724991 7677446.3576754183788 18.084471771162892811 1.00738114483985271123
84.986930137199 2.067177857261 20163.0752214330146 9438635.9888499043815 2.059277291707588222 .99960496589466017622
6.42070482504 20.416028355525 2306021.5565059955892 757191.5928659006169 2.385685550799879322 1.06615932703313059382
19.376879758731 .344604702538 36187.3424147238117 2142565.3248023055831 .114334366652574163 .99961618629427946552
78.691869858364 27.591736411927 582511.6088260822781 8876047.2170705300021 27.133299634302376408 1.00374884070881342847
40.893022388204 10.668803645636 899441.3504769787009 4582046.4305161929187 7.031211200325183102 1.00957251523499968837
33.028801664026 .765842683855 71519.4504575306802 3654740.4448518867014 .417448360256695198 .9996630662116279997
43.977935890852 5.672541129169 454986.2188972515956 4885087.8878842827264 3.945648021963556589 1.00214702964307690511
9.916090592983 2.895277339837 317518.4555464869534 1097517.5837454216348 .499003720919636014 1.00084775964536943313
31.826530823362 13.731050162682 1304934.9018412828799 3604655.155715481906 7.343988561535999759 1.02067230331888663326
38.617487254111 4.099838486616 356983.618539634654 4282309.0489941972154 2.561484750887838159 1.00116967656345686077
57.367533447896 8.260865981663 496148.2537306291007 6388503.3650426645438 6.970955082495557851 1.00261965657610768433
19.427290417638 7.268247299591 764616.6650506681717 2164299.3379453227242 2.429300399613599967 1.00683508317252458097
35.434073450488 1.762794707137 160012.1869587518858 3922609.2532306700222 1.022225124144958262 .99991553289064298164
7.03552544447 11.253707285756 1250765.991085162047 792869.242718733336 1.396497323452689659 1.01902556917615578856
55.753535712331 3.471798114123 217855.5460780085389 6184108.1225681774287 2.870992737838008847 1.00018219161553870971
58.542492989325 .162592684741 9464.9343875445955 6489121.6249442771542 .138696123095078659 .9996010981636145684
21.00025216114 12.697444145976 1327758.7047952488776 2375509.2416830163028 4.617571985370999766 1.02146477826651065683
12.721775625713 14.19000340868 1554980.0995591305952 1449423.9195855762854 3.188328226050696487 1.02966384266140977388
3.58204121273 1.137286307295 126314.1916179008865 396006.6879211498981 .071064512019013209 .99979750106848045799
";

fn tm_coords() -> Vec<[f64; 6]> {
    TM_COORDS
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3], v[4], v[5]]
        })
        .collect()
}

#[test]
fn forward_matches_karney_test_set_to_a_micrometre() {
    let tm = TransverseMercator::default();
    for [lat, lon, x, y, gamma, k] in tm_coords() {
        let p = tm.forward(lat, lon);
        assert!((p.x - x).abs() < 1e-6, "x at {lat} {lon}: {} vs {x}", p.x);
        assert!((p.y - y).abs() < 1e-6, "y at {lat} {lon}: {} vs {y}", p.y);
        assert!(
            (p.convergence.to_degrees() - gamma).abs() < 1e-9,
            "γ at {lat} {lon}: {} vs {gamma}",
            p.convergence.to_degrees()
        );
        assert!((p.scale - k).abs() < 1e-11, "k at {lat} {lon}: {} vs {k}", p.scale);
        // Odd in longitude and latitude.
        let m = tm.forward(-lat, -lon);
        assert!((m.x + x).abs() < 1e-6 && (m.y + y).abs() < 1e-6);
    }
}

#[test]
fn reverse_matches_karney_test_set() {
    let tm = TransverseMercator::default();
    for [lat, lon, x, y, _, _] in tm_coords() {
        let (la, lo) = tm.reverse(x, y);
        // 1e-11 degrees is about a micrometre on the ground.
        assert!((la - lat).abs() < 1e-11, "lat at {lat} {lon}: {la}");
        assert!((lo - lon).abs() < 1e-11, "lon at {lat} {lon}: {lo}");
    }
}

#[test]
fn utm_adds_false_origin_and_handles_the_southern_hemisphere() {
    // First test-set line, placed in zone 33 (central meridian 15°E).
    let utm_n = Utm::new(UtmZone::new(33, true).unwrap());
    let p = utm_n.forward(27.203894742072, 15.0 + 7.440229319956).unwrap();
    assert!((p.easting - (500_000.0 + 738_062.047_779_481)).abs() < 1e-6);
    assert!((p.northing - 3_031_007.074_115_864).abs() < 1e-6);
    let utm_s = Utm::new(UtmZone::new(33, false).unwrap());
    let s = utm_s.forward(-27.203894742072, 15.0 - 7.440229319956).unwrap();
    assert!((s.easting - (500_000.0 - 738_062.047_779_481)).abs() < 1e-6);
    assert!((s.northing - (10_000_000.0 - 3_031_007.074_115_864)).abs() < 1e-6);
    let (lat, lon) = utm_s.reverse(s.easting, s.northing).unwrap();
    assert!((lat + 27.203894742072).abs() < 1e-11 && (lon - (15.0 - 7.440229319956)).abs() < 1e-11);
    assert_eq!(UtmZone::from_lat_lon(-27.2, 22.4).unwrap().signed(), -34);
    assert_eq!(UtmZone::from_signed(-34).unwrap().epsg(), 32734);
    assert_eq!(UtmZone::from_signed(33).unwrap().epsg(), 32633);
}

#[test]
fn zones_follow_the_grid_and_its_exceptions() {
    let z = |lat, lon| UtmZone::from_lat_lon(lat, lon).unwrap().number();
    assert_eq!(z(35.9, 14.5), 33); // Malta
    assert_eq!(z(0.0, -180.0), 1);
    assert_eq!(z(0.0, 179.999), 60);
    assert_eq!(z(0.0, 180.0), 1); // wraps to -180
    assert_eq!(z(0.0, 6.0), 32);
    assert_eq!(z(0.0, 5.999_999), 31);
    assert_eq!(z(-33.9, 18.4), 34); // Cape Town
    // Norway: 32V widened west to 3°E.
    assert_eq!(z(60.0, 4.0), 32);
    assert_eq!(z(55.99, 4.0), 31);
    assert_eq!(z(64.0, 4.0), 31);
    assert_eq!(z(60.0, 2.99), 31);
    // Svalbard: 31X, 33X, 35X, 37X; 32X, 34X, 36X do not exist.
    assert_eq!(z(78.0, 8.9), 31);
    assert_eq!(z(78.0, 9.0), 33);
    assert_eq!(z(78.0, 20.9), 33);
    assert_eq!(z(78.0, 21.0), 35);
    assert_eq!(z(78.0, 33.0), 37);
    assert_eq!(z(78.0, 42.0), 38);
    assert_eq!(z(71.99, 10.0), 32);
    assert!(UtmZone::from_lat_lon(91.0, 0.0).is_err());
    assert!(UtmZone::from_lat_lon(f64::NAN, 0.0).is_err());
    assert!(UtmZone::new(0, true).is_err());
    assert!(UtmZone::new(61, true).is_err());
}

#[test]
fn a_fixed_zone_works_outside_its_six_degrees() {
    // A point in zone 34 projected into zone 33 (as a mission straddling a
    // boundary would): still inverts to the same position.
    let utm = Utm::new(UtmZone::new(33, true).unwrap());
    let p = utm.forward(36.0, 22.5).unwrap();
    let (lat, lon) = utm.reverse(p.easting, p.northing).unwrap();
    assert!((lat - 36.0).abs() < 1e-11 && (lon - 22.5).abs() < 1e-11);
}

#[test]
fn grid_factors_turn_ground_offsets_into_grid_offsets() {
    // Offsets of 10 m east and north measured on the ground (exact ENU),
    // compared with the grid difference of the projected end points.
    let utm = Utm::new(UtmZone::new(33, true).unwrap());
    for &(lat, lon) in &[(35.9, 14.3), (35.9, 17.5), (-40.0, 12.0), (70.0, 11.0)] {
        let frame = LocalFrame::new(lat, lon, 0.0).unwrap();
        let p0 = utm.forward(lat, lon).unwrap();
        let f = GridFactors::new(p0.convergence, p0.scale);
        for &(e, n) in &[(10.0, 0.0), (0.0, 10.0), (-7.0, 7.0)] {
            let (la, lo, _) = frame.to_geodetic([e, n, 0.0]);
            let p1 = utm.forward(la, lo).unwrap();
            let (de, dn) = f.apply(e, n);
            // Second-order terms over 10 m are well under 0.1 mm.
            assert!((p1.easting - p0.easting - de).abs() < 1e-4, "{lat} {lon} {e} {n}");
            assert!((p1.northing - p0.northing - dn).abs() < 1e-4, "{lat} {lon} {e} {n}");
        }
        let g = utm.grid_factors(p0.easting, p0.northing).unwrap();
        assert!((g.kc - f.kc).abs() < 1e-12 && (g.ks - f.ks).abs() < 1e-12);
    }
}

#[test]
fn ecef_round_trip_and_known_values() {
    let p = geodetic_to_ecef(0.0, 0.0, 0.0);
    assert!((p[0] - WGS84_A).abs() < 1e-9 && p[1].abs() < 1e-9 && p[2].abs() < 1e-9);
    let pole = geodetic_to_ecef(90.0, 0.0, 0.0);
    assert!((pole[2] - WGS84_A * (1.0 - WGS84_F)).abs() < 1e-6);
    let (lat, _, h) = ecef_to_geodetic(pole);
    assert!((lat - 90.0).abs() < 1e-12 && h.abs() < 1e-6);
    for &(lat, lon, h) in &[(35.9, 14.5, -106.0), (-80.0, -170.0, 1000.0), (89.9999, 45.0, 5.0)] {
        let (la, lo, hh) = ecef_to_geodetic(geodetic_to_ecef(lat, lon, h));
        assert!((la - lat).abs() < 1e-11 && (lo - lon).abs() < 1e-11 && (hh - h).abs() < 1e-6);
    }
}

#[test]
fn local_frames_agree_near_the_origin() {
    let frame = LocalFrame::new(35.9, 14.5, 0.0).unwrap();
    let plane = TangentPlane::new(35.9, 14.5, 0.0).unwrap();
    // North 100 m along the meridian: both frames agree to well under a mm.
    let (la, lo, _) = frame.to_geodetic([30.0, 100.0, 0.0]);
    let (e, n) = plane.to_en(la, lo);
    assert!((e - 30.0).abs() < 1e-3 && (n - 100.0).abs() < 1e-3, "{e} {n}");
    let enu = frame.to_enu(la, lo, 0.0);
    // Up is the drop of the curved surface below the tangent plane.
    assert!((enu[0] - 30.0).abs() < 1e-6 && (enu[1] - 100.0).abs() < 1e-6);
    assert!(enu[2] < 0.0 && enu[2] > -0.001);
    let (la2, lo2) = plane.to_lat_lon(e, n);
    assert!((la2 - la).abs() < 1e-12 && (lo2 - lo).abs() < 1e-12);
}

proptest! {
    #[test]
    fn utm_round_trip_is_sub_millimetre(lat in -80.0f64..84.0, lon in -180.0f64..180.0) {
        let utm = Utm::for_position(lat, lon).unwrap();
        let p = utm.forward(lat, lon).unwrap();
        let (la, lo) = utm.reverse(p.easting, p.northing).unwrap();
        let q = utm.forward(la, lo).unwrap();
        prop_assert!((q.easting - p.easting).abs() < 1e-6);
        prop_assert!((q.northing - p.northing).abs() < 1e-6);
        prop_assert!((la - lat).abs() < 1e-10);
        prop_assert!((normalize_lon_deg(lo - lon)).abs() < 1e-10);
    }

    #[test]
    fn enu_round_trip(de in -5000.0f64..5000.0, dn in -5000.0f64..5000.0, du in -500.0f64..10.0,
                      lat in -85.0f64..85.0, lon in -180.0f64..180.0) {
        let frame = LocalFrame::new(lat, lon, 0.0).unwrap();
        let (la, lo, h) = frame.to_geodetic([de, dn, du]);
        let back = frame.to_enu(la, lo, h);
        // The geodetic inverse is good to ~1e-11 degrees (~1 µm); a round
        // trip over kilometres can add a few µm, so 10 µm is the honest bound.
        prop_assert!((back[0] - de).abs() < 1e-5 && (back[1] - dn).abs() < 1e-5 && (back[2] - du).abs() < 1e-5);
    }
}
