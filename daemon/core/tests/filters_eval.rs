//! The default filter chain against crafted swaths with injected outliers.
//!
//! Targets: recall ≥ 0.98 of injected outliers, ≤ 2 % of good soundings
//! flagged, on the wreck too. Print the figures with
//! `cargo test -p seafuse-core --release --test filters_eval -- --nocapture`.

mod filters_crafted;

use filters_crafted::{SwathTruth, survey_line};
use seafuse_config::FiltersConfig;
use seafuse_core::filters::{FilterChain, Score, Truth};
use seafuse_core::sounding::{Flags, Swath};

const SEEDS: [u64; 3] = [1, 2, 3];
const PINGS: usize = 600;

struct Eval {
    all: Score,
    wreck: Score,
    /// Good soundings flagged by each bit (a sounding may count under several).
    good_by_flag: Vec<(&'static str, u64)>,
    out: Vec<Swath>,
}

const BITS: [(&str, Flags); 9] = [
    ("no_detection", Flags::NO_DETECTION),
    ("box", Flags::BOX),
    ("height", Flags::HEIGHT),
    ("nadir", Flags::NADIR),
    ("outer", Flags::OUTER),
    ("density", Flags::DENSITY),
    ("spike", Flags::SPIKE),
    ("quality", Flags::QUALITY),
    ("slope", Flags::SLOPE),
];

fn evaluate(config: &FiltersConfig, seed: u64) -> Eval {
    let started = std::time::Instant::now();
    let line = survey_line(seed, PINGS);
    let generated = started.elapsed();
    let truths: Vec<SwathTruth> = line
        .iter()
        .map(|(_, t)| SwathTruth { truth: t.truth.clone(), on_wreck: t.on_wreck.clone() })
        .collect();
    let mut chain = FilterChain::from_config(config).unwrap();
    let mut out = Vec::new();
    for (swath, _) in line {
        out.extend(chain.push(swath));
    }
    out.extend(chain.flush());
    println!(
        "seed {seed}: generated in {generated:?}, filtered in {:?}",
        started.elapsed() - generated
    );
    assert_eq!(out.len(), truths.len());

    let mut all = Score::default();
    let mut wreck = Score::default();
    let mut good_by_flag: Vec<(&str, u64)> = BITS.iter().map(|(n, _)| (*n, 0)).collect();
    for (swath, t) in out.iter().zip(&truths) {
        assert_eq!(swath.ping as usize, truths.iter().position(|x| std::ptr::eq(x, t)).unwrap());
        for ((s, truth), on_wreck) in swath.soundings.iter().zip(&t.truth).zip(&t.on_wreck) {
            all.add(s.flags, *truth);
            if *on_wreck {
                wreck.add(s.flags, *truth);
            }
            if *truth == Truth::Good {
                for (k, (_, bit)) in BITS.iter().enumerate() {
                    if s.flags.contains(*bit) {
                        good_by_flag[k].1 += 1;
                    }
                }
            }
        }
    }
    Eval { all, wreck, good_by_flag, out }
}

#[test]
fn default_chain_catches_outliers_and_keeps_the_wreck() {
    let config = FiltersConfig::default();
    let mut all = Score::default();
    let mut wreck = Score::default();
    let mut by_flag: Vec<(&str, u64)> = BITS.iter().map(|(n, _)| (*n, 0)).collect();
    for seed in SEEDS {
        let e = evaluate(&config, seed);
        println!("seed {seed}:\n{}\n", e.all);
        all.merge(&e.all);
        wreck.merge(&e.wreck);
        for (acc, (_, n)) in by_flag.iter_mut().zip(&e.good_by_flag) {
            acc.1 += n;
        }
    }
    println!("all seeds ({} pings each, {} seeds):\n{all}\n", PINGS, SEEDS.len());
    println!(
        "on the wreck: good {} flagged {} ({:.3} %)",
        wreck.good.total,
        wreck.good.flagged,
        100.0 * wreck.good_flagged()
    );
    println!("good soundings flagged, by filter: {by_flag:?}");

    assert!(all.good.total > 500_000, "the line must hold enough soundings");
    assert!(wreck.good.total > 20_000, "the wreck must be well covered");
    assert!(all.recall() >= 0.98, "recall {:.4}", all.recall());
    assert!(all.good_flagged() <= 0.02, "good flagged {:.4}", all.good_flagged());
    assert!(wreck.good_flagged() <= 0.02, "wreck flagged {:.4}", wreck.good_flagged());
    for (name, t) in
        [("spike", all.spike), ("water column", all.water_column), ("nadir", all.nadir)]
    {
        assert!(t.total > 100, "{name}: too few injected ({})", t.total);
        assert!(t.fraction() >= 0.95, "{name}: recall {:.4}", t.fraction());
    }
    // No-detection beams are always flagged.
    assert_eq!(all.no_detection.flagged, all.no_detection.total);
}

#[test]
fn the_same_swaths_give_the_same_flags() {
    let config = FiltersConfig::default();
    // Bitwise: no-detection beams carry NaN depths, which `==` would refuse.
    let key = |out: &[Swath]| -> Vec<(u32, u16, u16, u64)> {
        out.iter()
            .flat_map(|w| {
                w.soundings.iter().map(|s| (s.ping, s.beam, s.flags.0, s.depth.to_bits()))
            })
            .collect()
    };
    let a = evaluate(&config, 7).out;
    let b = evaluate(&config, 7).out;
    assert_eq!(key(&a), key(&b));
    assert!(a.iter().flat_map(|w| &w.soundings).any(|s| !s.flags.accepted()));
}

#[test]
fn with_every_filter_off_only_no_detection_is_flagged() {
    let mut config = FiltersConfig::default();
    config.order.clear();
    config.quality.enabled = false;
    config.static_box.enabled = false;
    config.cutoff.enabled = false;
    config.height.enabled = false;
    config.slope.enabled = false;
    config.spike.enabled = false;
    config.density.enabled = false;
    let e = evaluate(&config, 1);
    assert_eq!(e.all.outliers().flagged, 0);
    assert_eq!(e.all.good.flagged, 0);
    assert_eq!(e.all.no_detection.flagged, e.all.no_detection.total);
}
