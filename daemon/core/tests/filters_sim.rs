//! The default filter chain against the simulator's injected outliers
//! (spikes, water-column returns, nadir artefacts, sonar quality marks), on
//! the nominal scenario's aircraft wreck. Soundings are placed from the
//! simulator's truth geometry at the range the sonar reported, so this
//! scores the filters alone, not navigation or georeferencing.
//! Print the figures with
//! `cargo test -p seafuse-core --release --test filters_sim -- --nocapture`.

use seafuse_config::FiltersConfig;
use seafuse_core::filters::{FilterChain, Score, Truth};
use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};
use seafuse_sim::world::Surface;
use seafuse_sim::{Outlier, PingTruth, Scenario, Simulation, SonarPing};

/// Pings scored: the first passes of the nominal crosshatch, over the wreck.
const PINGS: usize = 2400;

fn swath(ping: &SonarPing, truth: &PingTruth) -> (Swath, Vec<Truth>, Vec<bool>) {
    let [se, sn, sd] = truth.sonar_utm;
    let mut soundings = Vec::with_capacity(ping.beams.len());
    let mut labels = Vec::with_capacity(ping.beams.len());
    let mut on_wreck = Vec::with_capacity(ping.beams.len());
    for (beam, t) in ping.beams.iter().zip(&truth.beams) {
        let detected = t.measured_range.is_finite() && t.true_range.is_finite();
        let (easting, northing, depth, range) = if detected {
            let k = t.measured_range / t.true_range;
            let [pe, pn, pd] = t.point_utm;
            (se + k * (pe - se), sn + k * (pn - sn), sd + k * (pd - sd), t.measured_range)
        } else {
            (se, sn, f64::NAN, 0.0)
        };
        let horizontal = (easting - se).hypot(northing - sn);
        soundings.push(Sounding {
            ping: ping.ping,
            beam: beam.beam,
            easting,
            northing,
            depth,
            angle: beam.rx_angle,
            range: range as f32,
            across: (horizontal * f64::from(beam.rx_angle.signum())) as f32,
            along: 0.0,
            below_sonar: (depth - sd) as f32,
            quality: beam.quality,
            uncertainty: beam.uncertainty,
            flags: Flags::default(),
        });
        labels.push(match (detected, t.outlier) {
            (false, _) => Truth::NoDetection,
            (true, Outlier::None) => Truth::Good,
            (true, Outlier::Spike) => Truth::Spike,
            (true, Outlier::WaterColumn) => Truth::WaterColumn,
            (true, Outlier::Nadir) => Truth::Nadir,
        });
        on_wreck.push(
            detected && t.outlier == Outlier::None && matches!(t.surface, Some(Surface::Wreck(_))),
        );
    }
    let swath = Swath {
        ping: ping.ping,
        time_utc_ns: truth.utc_ns,
        pose: VehiclePose {
            easting: se,
            northing: sn,
            depth: sd,
            altitude: f64::NAN,
            ..VehiclePose::default()
        },
        utm_zone: 33,
        soundings,
    };
    (swath, labels, on_wreck)
}

#[test]
fn default_chain_on_the_simulated_wreck() {
    let path = seafuse_fixtures::repo_root().join("sim/scenarios/nominal.toml");
    let sim = Simulation::new(Scenario::from_file(&path).unwrap()).unwrap();
    let mut chain = FilterChain::from_config(&FiltersConfig::default()).unwrap();
    let mut labels = std::collections::BTreeMap::new();
    let (mut all, mut wreck) = (Score::default(), Score::default());
    let mut score =
        |out: Swath, labels: &mut std::collections::BTreeMap<u32, (Vec<Truth>, Vec<bool>)>| {
            let (truth, on_wreck) = labels.remove(&out.ping).unwrap();
            for ((s, t), w) in out.soundings.iter().zip(&truth).zip(&on_wreck) {
                all.add(s.flags, *t);
                if *w {
                    wreck.add(s.flags, *t);
                }
            }
        };
    for i in 0..PINGS.min(sim.ping_count()) {
        let Some((ping, truth)) = sim.ping(i) else { continue };
        let (swath, truth, on_wreck) = swath(&ping, &truth);
        labels.insert(swath.ping, (truth, on_wreck));
        if let Some(out) = chain.push(swath) {
            score(out, &mut labels);
        }
    }
    for out in chain.flush() {
        score(out, &mut labels);
    }
    println!("simulator, nominal scenario, {PINGS} pings:\n{all}");
    println!(
        "on the wreck: good {} flagged {} ({:.3} %)",
        wreck.good.total,
        wreck.good.flagged,
        100.0 * wreck.good_flagged()
    );
    println!("{:?}", chain.counts());
    assert!(wreck.good.total > 10_000, "the wreck must be covered: {}", wreck.good.total);
    assert!(all.recall() >= 0.98, "recall {:.4}", all.recall());
    assert!(all.good_flagged() <= 0.02, "good flagged {:.4}", all.good_flagged());
    assert!(wreck.good_flagged() <= 0.02, "wreck flagged {:.4}", wreck.good_flagged());
}
