//! `agrifleet up` on the orchard, over zenoh and over iceoryx2: the report holds the
//! targets, the MCAP reads back, the hidden obstacle was reported by one agent and
//! applied by the others, and both buses fly the same mission to the bit.

use agrifleet_tests::{assert_mission_targets, read_report, run, scratch};
use protocol::log::LogReader;
use protocol::msg::{Body, MessageRef, ObstacleMotion};
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

/// Every UAV's telemetry per tick as bits: position, heading, distance flown.
type Tracks = BTreeMap<(u32, u64), [u64; 4]>;

/// Flies the orchard over `transport`, checks the run, returns the flown tracks.
fn fly_orchard(transport: &str) -> Tracks {
    let dir = scratch(&format!("up-{transport}"));
    let out = run(
        dir.path(),
        &[
            "up",
            "02_small_orchard",
            "--transport",
            transport,
            "--time-factor",
            "inf",
            "--quiet",
        ],
        Duration::from_secs(900),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "up failed ({}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("COMPLETED"), "{stdout}");
    let report = read_report(&dir.path().join("report.json"));
    assert_mission_targets(&report);
    // The orchard's alleys are one UAV wide at the separation radius: two UAVs meeting
    // head-on in one must not close in on each other (they did, to 2.23 m of 3 m,
    // while detours were checked against where peers would be but not when).
    let separation = report.min_separation_m.expect("three UAVs");
    assert!(
        separation >= report.separation_radius_m,
        "UAVs came within {separation:.2} m (separation radius {} m)",
        report.separation_radius_m
    );
    assert_eq!(report.per_uav.len(), 3);
    assert!(
        report
            .per_uav
            .iter()
            .all(|u| u.distance_m > 10.0 && !u.lost)
    );

    // The log reads back, message by message, as many as the report says.
    let log = LogReader::open(dir.path().join("fleet.mcap")).expect("the log opens");
    let messages: Vec<_> = log
        .messages()
        .expect("readable")
        .collect::<Result<_, _>>()
        .expect("every message decodes");
    assert_eq!(messages.len() as u64, report.messages_logged);

    // The hidden branch: reported by someone, applied by the others.
    let scenario = scenarios::find_shipped("02_small_orchard")
        .expect("shipped")
        .load()
        .expect("loads");
    let hidden: BTreeSet<[u32; 2]> = scenario.hidden_cells().iter().map(|c| [c.x, c.y]).collect();
    assert!(!hidden.is_empty());
    let mut hidden_reports: BTreeMap<MessageRef, u32> = BTreeMap::new();
    let mut applied: BTreeMap<MessageRef, BTreeSet<u32>> = BTreeMap::new();
    for m in &messages {
        match &m.envelope.body {
            Body::ObstacleReport(r)
                if matches!(r.motion, ObstacleMotion::Static)
                    && r.added.cells().any(|c| hidden.contains(&c)) =>
            {
                hidden_reports.insert(MessageRef::to(&m.envelope.header), r.reporter);
            }
            Body::ReportApplied(a) => {
                applied.entry(a.report.clone()).or_default().insert(a.uav);
            }
            _ => {}
        }
    }
    assert!(
        !hidden_reports.is_empty(),
        "nobody reported the hidden obstacle"
    );
    let (first, reporter) = hidden_reports.iter().next().expect("one");
    let by = applied.get(first).cloned().unwrap_or_default();
    let others: BTreeSet<u32> = (0..3).filter(|u| u != reporter).collect();
    assert_eq!(
        by, others,
        "the first report of the hidden obstacle ({first:?} by uav-{reporter}) was applied by {by:?}"
    );

    let mut tracks = Tracks::new();
    for m in &messages {
        if let Body::Telemetry(t) = &m.envelope.body
            && let Some(step) = &t.step
            && !step.last
        {
            tracks.insert(
                (t.uav, step.tick),
                [
                    t.position[0].to_bits(),
                    t.position[1].to_bits(),
                    t.heading_rad.to_bits(),
                    t.distance_m.to_bits(),
                ],
            );
        }
    }
    tracks
}

/// The lock-step clock makes the flight a function of the scenario alone: two buses
/// with different timing (and whatever else runs on the machine) fly it identically.
#[test]
fn orchard_over_zenoh_and_iceoryx2_flies_the_same_mission() {
    let zenoh = fly_orchard("zenoh");
    let iceoryx2 = fly_orchard("iceoryx2");
    assert!(zenoh.len() > 100, "{} telemetry samples", zenoh.len());
    let first_difference = zenoh
        .iter()
        .find(|(k, v)| iceoryx2.get(*k) != Some(*v))
        .map(|(k, _)| *k);
    assert_eq!(
        first_difference, None,
        "the flights differ from (uav, tick) {first_difference:?}"
    );
    assert_eq!(zenoh.len(), iceoryx2.len());
}
