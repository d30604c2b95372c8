//! The agents' failsafe when the coordinator is lost for good, flown by the
//! single-process harness (no processes, no clock): every UAV holds, then flies home
//! on its own clock and lands at its start, covering nothing on the way, without a
//! collision, keeping its margin from obstacles and its separation from the others.

use agrifleet_tests::harness::Harness;
use agrifleet_tests::orchard_with;
use protocol::msg::{Body, Envelope, FlightState, Telemetry};
use std::collections::BTreeMap;

/// Each UAV's telemetry, in the order published.
fn telemetry(sent: &[Envelope]) -> BTreeMap<u32, Vec<(f64, Telemetry)>> {
    let mut by_uav: BTreeMap<u32, Vec<(f64, Telemetry)>> = BTreeMap::new();
    for env in sent {
        if let Body::Telemetry(t) = &env.body {
            by_uav
                .entry(t.uav)
                .or_default()
                .push((env.header.sim_time_s, t.clone()));
        }
    }
    by_uav
}

/// Flies `scenario` for `ticks` ticks, loses the coordinator and checks the failsafe
/// of every UAV: it holds first and lands last, at its start when it flew home (a UAV
/// already landed at the end of its route stays where it is), with no collision, its
/// clearance at least the margin and nothing covered on the way. Returns the smallest
/// distance between two UAVs in the air at one instant of their way home.
fn lose_coordinator_after(scenario: &scenarios::Scenario, ticks: u64) -> f64 {
    let sent = Harness::new(scenario)
        .expect("harness")
        .fly_then_lose_coordinator(ticks, 20_000)
        .expect("failsafe flight");
    let fleet = scenario.fleet();
    let cell = scenario.field().cell_size_m;
    let by_uav = telemetry(&sent);
    assert_eq!(by_uav.len(), fleet.starts.len(), "every UAV reported");
    for (&uav, ts) in &by_uav {
        let (_, first) = ts.first().expect("telemetry of every UAV");
        assert_eq!(first.state, FlightState::Holding, "uav-{uav} holds first");
        let (_, last) = ts.last().expect("a last telemetry");
        assert_eq!(last.state, FlightState::Landed, "uav-{uav} lands");
        assert!(
            last.step
                .as_ref()
                .is_some_and(|s| s.last && s.collisions == 0),
            "uav-{uav}: a last telemetry without collisions: {:?}",
            last.step
        );
        let flew_home = ts.iter().any(|(_, t)| t.state == FlightState::Returning);
        let start = fleet.starts[uav as usize];
        let off = (last.position[0] - start.x).hypot(last.position[1] - start.y);
        if flew_home {
            assert!(off <= cell, "uav-{uav} landed {off:.2} m from its start");
        } else {
            assert_eq!(
                last.position, first.position,
                "uav-{uav} stays where it landed"
            );
        }
        assert!(
            last.min_clearance_m >= fleet.safety_margin_m - 1e-6,
            "uav-{uav}: clearance {:.2} m below the margin",
            last.min_clearance_m
        );
        for (_, t) in ts
            .iter()
            .filter(|(_, t)| t.state == FlightState::Returning && t.step.is_some())
        {
            assert!(
                t.covered.is_empty(),
                "uav-{uav} covers nothing on the way home"
            );
        }
    }
    let mut at: BTreeMap<u64, Vec<[f64; 2]>> = BTreeMap::new();
    for ts in by_uav.values() {
        for (sim_s, t) in ts {
            if t.state == FlightState::Returning && t.step.is_some() {
                at.entry((sim_s * 1000.0).round() as u64)
                    .or_default()
                    .push(t.position);
            }
        }
    }
    let mut closest = f64::INFINITY;
    for ps in at.values() {
        for (i, a) in ps.iter().enumerate() {
            for b in &ps[i + 1..] {
                closest = closest.min((a[0] - b[0]).hypot(a[1] - b[1]));
            }
        }
    }
    closest
}

fn orchard() -> scenarios::Scenario {
    scenarios::find_shipped("02_small_orchard")
        .expect("shipped scenario")
        .load()
        .expect("it loads")
}

/// The shipped orchard, lost at 19 instants from its first tick to its last (it flies
/// 937): the three UAVs also keep their separation radius on the way.
#[test]
fn with_the_coordinator_lost_every_uav_of_the_orchard_flies_home_and_lands() {
    let scenario = orchard();
    let radius = scenario.planner().idstar.separation_radius_m;
    for ticks in (1..=937).step_by(52) {
        let closest = lose_coordinator_after(&scenario, ticks);
        eprintln!("lost after tick {ticks}: closest UAVs in the air {closest:.2} m");
        assert!(
            closest >= radius,
            "lost after tick {ticks}: UAVs came {closest:.2} m close (radius {radius} m)"
        );
    }
}

/// Eight UAVs in the orchard's one-UAV alleys, all flying home at once. Their
/// separation is the fleet's right of way and escapes, as on the mission (issue 20:
/// it can fall below the radius there too); it is printed, not asserted.
#[test]
fn with_the_coordinator_lost_eight_uavs_in_the_orchard_fly_home_and_land() {
    let text = orchard_with(8);
    let scenario = scenarios::Scenario::parse(&text, "orchard8").expect("it loads");
    for ticks in [1, 40, 120, 250] {
        let closest = lose_coordinator_after(&scenario, ticks);
        eprintln!("orchard8 lost after tick {ticks}: closest UAVs in the air {closest:.2} m");
    }
}
