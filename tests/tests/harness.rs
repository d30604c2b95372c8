//! The single-process harness flies the same mission as the real fleet: for random
//! seeds and fleet sizes on a field with a hidden obstacle, the report through the
//! harness equals the reports of `agrifleet up` over zenoh and over iceoryx2, field for
//! field (wall times, message counts and the transport's name aside: agents say hello
//! until the first clock, so counts follow timing).

use agrifleet_tests::harness::Harness;
use agrifleet_tests::{assert_mission_targets, orchard_with, outcome, read_report, run, scratch};
use proptest::prelude::*;
use std::path::Path;
use std::time::Duration;

/// A 48 m x 32 m field with a shed and a hidden rock; `count` UAVs whose starts the
/// coordinator picks.
fn field(seed: u64, count: usize) -> String {
    format!(
        r#"
name = "harness_s{seed}_n{count}"
seed = {seed}
time_factor = 20.0

[field]
width_m = 48.0
height_m = 32.0
cell_size_m = 1.0

[[obstacles]]
name = "shed"
shape = "rect"
min = [14.0, 10.0]
max = [20.0, 16.0]

[[hidden]]
name = "rock"
shape = "circle"
center = [34.0, 20.0]
radius = 1.5

[fleet]
count = {count}
cruise_speed_mps = 5.0
max_turn_deg = 90.0
sensor_radius_m = 8.0
swath_width_m = 4.0
safety_margin_m = 1.0

[mission]
kind = "coverage"
max_sim_s = 600.0

[planner.ega]
population = 20
max_generations = 30
"#
    )
}

fn fly_up(dir: &Path, file: &Path, transport: &str) -> serde_json::Value {
    let out = run(
        dir,
        &[
            "up",
            &file.to_string_lossy(),
            "--transport",
            transport,
            "--time-factor",
            "inf",
            "--report",
            &format!("{transport}.json"),
            "--quiet",
        ],
        Duration::from_secs(600),
    );
    let path = dir.join(format!("{transport}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "no report over {transport} ({e}; {}):\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    });
    serde_json::from_str(&text).expect("the report parses")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4, ..ProptestConfig::default() })]

    #[test]
    fn harness_zenoh_and_iceoryx2_report_the_same_mission(seed in 1u64..10_000, count in 1usize..=3) {
        let dir = scratch("harness");
        let text = field(seed, count);
        let file = dir.path().join("field.toml");
        std::fs::write(&file, &text).expect("writes the scenario");
        let scenario = scenarios::Scenario::load(&file).expect("the scenario loads");
        let harness = Harness::new(&scenario)
            .and_then(Harness::fly)
            .expect("the harness flies");
        prop_assert!(harness.ticks > 10, "{} ticks", harness.ticks);
        let harness = outcome(serde_json::to_value(&harness).expect("serialises"));
        for transport in ["zenoh", "iceoryx2"] {
            let bus = outcome(fly_up(dir.path(), &file, transport));
            prop_assert_eq!(&bus, &harness, "over {} (seed {}, {} UAVs)", transport, seed, count);
        }
    }
}

/// The shipped orchard with eight UAVs (starts left to the coordinator), the largest
/// fleet an automated test flies: alleys one UAV wide, the hidden branch, the tractor.
#[test]
fn eight_uavs_on_the_orchard_fly_the_same_mission_through_the_harness_and_iceoryx2() {
    let dir = scratch("harness-orchard8");
    let text = orchard_with(8);
    let file = dir.path().join("orchard8.toml");
    std::fs::write(&file, &text).expect("writes the scenario");
    let scenario = scenarios::Scenario::load(&file).expect("the scenario loads");
    let harness = Harness::new(&scenario)
        .and_then(Harness::fly)
        .expect("the harness flies");
    assert_eq!(harness.per_uav.len(), 8);
    let bus = fly_up(dir.path(), &file, "iceoryx2");
    assert_mission_targets(&read_report(&dir.path().join("iceoryx2.json")));
    assert_eq!(
        outcome(bus),
        outcome(serde_json::to_value(&harness).expect("serialises"))
    );
}
