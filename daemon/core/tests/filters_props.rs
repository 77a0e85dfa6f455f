//! Whatever the swaths hold, the chain only sets flag bits: it never drops,
//! reorders or alters a sounding, and never panics.

use proptest::prelude::*;
use seafuse_config::FiltersConfig;
use seafuse_core::filters::FilterChain;
use seafuse_core::sounding::{Flags, Sounding, Swath, VehiclePose};

fn sounding() -> impl Strategy<Value = Sounding> {
    let float = prop_oneof![
        4 => -20.0f32..20.0,
        1 => proptest::num::f32::ANY,
    ];
    let depth = prop_oneof![4 => 40.0f64..70.0, 1 => proptest::num::f64::ANY];
    (0u16..80, depth, float.clone(), float.clone(), float.clone(), float, 0u32..4, any::<bool>())
        .prop_map(|(beam, depth, angle, range, across, below_sonar, quality, preflagged)| {
            Sounding {
                ping: 0,
                beam,
                easting: 500_000.0,
                northing: 4_000_000.0,
                depth,
                angle: angle / 20.0,
                range,
                across,
                along: 0.0,
                below_sonar,
                quality,
                uncertainty: 0.02,
                flags: if preflagged { Flags::SPIKE } else { Flags::default() },
            }
        })
}

fn swaths() -> impl Strategy<Value = Vec<Swath>> {
    prop::collection::vec((any::<u32>(), prop::collection::vec(sounding(), 0..60)), 0..8).prop_map(
        |pings| {
            pings
                .into_iter()
                .enumerate()
                .map(|(k, (jump, soundings))| Swath {
                    // Mostly consecutive pings, sometimes a jump.
                    ping: if jump % 4 == 0 { jump } else { k as u32 },
                    time_utc_ns: k as i64,
                    pose: VehiclePose::default(),
                    utm_zone: 33,
                    soundings,
                })
                .collect()
        },
    )
}

/// Everything but the flags, bitwise (NaN-safe).
fn body(s: &Sounding) -> [u64; 11] {
    [
        u64::from(s.ping),
        u64::from(s.beam),
        s.easting.to_bits(),
        s.northing.to_bits(),
        s.depth.to_bits(),
        u64::from(s.angle.to_bits()),
        u64::from(s.range.to_bits()),
        u64::from(s.across.to_bits()),
        u64::from(s.below_sonar.to_bits()),
        u64::from(s.quality),
        u64::from(s.uncertainty.to_bits()),
    ]
}

proptest! {
    #[test]
    fn the_chain_only_adds_flags(input in swaths()) {
        let mut chain = FilterChain::from_config(&FiltersConfig::default()).unwrap();
        let mut out = Vec::new();
        for swath in input.clone() {
            out.extend(chain.push(swath));
        }
        out.extend(chain.flush());
        prop_assert_eq!(out.len(), input.len());
        for (a, b) in input.iter().zip(&out) {
            prop_assert_eq!(a.ping, b.ping);
            prop_assert_eq!(a.soundings.len(), b.soundings.len());
            for (x, y) in a.soundings.iter().zip(&b.soundings) {
                prop_assert_eq!(body(x), body(y));
                // Flags already set stay set.
                prop_assert!(y.flags.contains(x.flags));
            }
        }
        let c = chain.counts();
        prop_assert_eq!(c.soundings, input.iter().map(|s| s.soundings.len() as u64).sum::<u64>());
    }
}
