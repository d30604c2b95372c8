//! An agent killed mid-mission, over zenoh with real processes.
//!
//! Not restarted: the coordinator sees its liveliness token vanish, hands its
//! uncovered cells to the others, and the mission still completes; the coordinator's
//! log rebuilds the mission, loss and all.
//!
//! Restarted with the same id, after the loss or at once (within the coordinator's
//! rejoin grace): the new process says hello, the coordinator re-admits the UAV at
//! the end of a tick from where its last telemetry left it, with the field and the
//! reports of that tick, and the UAV takes back what of its first region is still
//! uncovered (the late one started without the scenario file, which it asks the
//! coordinator for). The mission completes with every report applied, and its log rebuilds
//! it, re-admission included.

use agrifleet_tests::{
    OrchardFleet, Report, free_port, read_report, reports_not_applied, scratch, wait_status,
};
use protocol::log::LogReader;
use protocol::msg::{Body, Telemetry};
use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

/// The orchard's coordinator (time factor 15, slow enough that a kill lands
/// mid-mission) and its three agents; uav-1 SIGKILLed 4 s after they all joined.
fn uav_1_killed_in_flight(f: &OrchardFleet) -> (Child, Vec<Child>) {
    let mut coordinator = f.coordinator(&[
        "--time-factor",
        "15",
        "--report",
        "report.json",
        "--log",
        "fleet.mcap",
    ]);
    let mut agents: Vec<_> = (0..3)
        .map(|id| f.agent(id, &format!("uav-{id}"), &[]))
        .collect();
    f.wait_joined(&mut coordinator, 3);
    std::thread::sleep(Duration::from_secs(4));
    agents[1].kill().expect("SIGKILL uav-1");
    let _ = agents[1].wait();
    (coordinator, agents)
}

/// Waits for the coordinator and the agents to end; the coordinator's log and the
/// report of a completed mission with full coverage, no collision and every report
/// applied, whose log rebuilds it.
fn completed(dir: &Path, coordinator: &mut Child, agents: &mut [Child]) -> (String, Report) {
    let status = wait_status(coordinator, Duration::from_secs(600));
    for a in agents.iter_mut() {
        wait_status(a, Duration::from_secs(30));
    }
    let coord_log = std::fs::read_to_string(dir.join("coordinator.log")).unwrap_or_default();
    let status = status.unwrap_or_else(|| panic!("coordinator did not finish:\n{coord_log}"));
    let report = read_report(&dir.join("report.json"));
    assert!(
        status.success(),
        "coordinator failed: {:?}\n{coord_log}",
        report.failure
    );
    assert_eq!(report.outcome, "completed", "{:?}", report.failure);
    assert!((report.coverage_fraction - 1.0).abs() < 1e-12);
    assert_eq!(report.collisions, 0);
    let (named, missing) = reports_not_applied(dir, "fleet.mcap");
    assert!(named > 0, "the orchard's tractor is sensed and reported");
    assert!(missing.is_empty(), "reports not applied: {missing:?}");
    // The coordinator's log rebuilds its mission (the log holds no liveliness: the
    // next clock's barrier says who was given up, a welcome back who rejoined).
    let out = agrifleet_tests::run(
        dir,
        &["replay", "--verify", "fleet.mcap"],
        Duration::from_secs(120),
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{said}");
    assert!(said.contains("every one equal to the logged one"), "{said}");
    (coord_log, report)
}

#[test]
fn killed_agent_is_replaced_and_coverage_completes() {
    let dir = scratch("agent-loss");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let fleet = format!("loss-{}", std::process::id());
    let f = OrchardFleet {
        dir: dir.path(),
        fleet: &fleet,
        endpoint: &endpoint,
    };
    let (mut coordinator, mut agents) = uav_1_killed_in_flight(&f);
    let (coord_log, report) = completed(dir.path(), &mut coordinator, &mut agents);
    assert!(coord_log.contains("agent vanished"), "{coord_log}");
    assert!(coord_log.contains("reassigned"), "{coord_log}");
    assert_eq!(report.lost(), vec![1]);
}

/// Kills uav-1 4 s into the flight and starts it again once `restart_when` holds
/// for the coordinator's log so far (`fetch`: without the scenario file); checks it
/// is re-admitted and the mission completes with it.
fn killed_and_restarted(
    name: &str,
    restart_when: fn(&str) -> bool,
    fetch: bool,
) -> (String, Report) {
    let dir = scratch(name);
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let fleet = format!("{name}-{}", std::process::id());
    let f = OrchardFleet {
        dir: dir.path(),
        fleet: &fleet,
        endpoint: &endpoint,
    };
    let (mut coordinator, mut agents) = uav_1_killed_in_flight(&f);
    let since = Instant::now();
    let read = |n: &str| std::fs::read_to_string(dir.path().join(n)).unwrap_or_default();
    while !restart_when(&read("coordinator.log")) {
        assert!(
            since.elapsed() < Duration::from_secs(30),
            "{}",
            read("coordinator.log")
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    agents[1] = if fetch {
        // Without the scenario file: it asks the coordinator for it, under way.
        f.spawn(
            "uav-1-restarted",
            &[
                "agent",
                "--id",
                "1",
                "--fleet",
                f.fleet,
                "--transport",
                "zenoh",
                "--mode",
                "client",
                "--connect",
                f.endpoint,
                "--lease-ms",
                "1000",
                "--log",
                "uav-1-restarted.mcap",
            ],
        )
    } else {
        f.agent(1, "uav-1-restarted", &["--log", "uav-1-restarted.mcap"])
    };
    let (coord_log, report) = completed(dir.path(), &mut coordinator, &mut agents);
    let said = read("uav-1-restarted.log");
    assert!(coord_log.contains("an agent asks to rejoin"), "{coord_log}");
    assert!(coord_log.contains("re-admitted"), "{coord_log}");
    assert!(
        said.contains("re-admitted: going on from where the fleet knew this UAV"),
        "{said}"
    );
    assert!(said.contains("mission over"), "{said}");
    let uav1 = report.per_uav.iter().find(|u| u.uav == 1).expect("uav-1");
    assert!(!uav1.lost, "uav-1 flies to the end");
    // The new process flew ticks with the fleet from where the first one was, its
    // odometer going on from the first one's.
    let flown: Vec<Telemetry> = LogReader::open(dir.path().join("uav-1-restarted.mcap"))
        .expect("the restarted agent's log opens")
        .messages()
        .expect("messages")
        .filter_map(|m| match m.expect("a message").envelope.body {
            Body::Telemetry(t) if t.step.is_some() => Some(t),
            _ => None,
        })
        .collect();
    let (first, last) = (
        flown.first().expect("ticks flown"),
        flown.last().expect("ticks"),
    );
    assert!(
        first.distance_m > 0.0,
        "goes on from the first process's odometer"
    );
    assert!(
        last.distance_m > first.distance_m + 1.0,
        "it flew: {} m then {} m ({})",
        first.distance_m,
        last.distance_m,
        uav1.final_state
    );
    assert!((uav1.distance_m - last.distance_m).abs() < 1e-9);
    (coord_log, report)
}

#[test]
fn an_agent_restarted_after_its_loss_is_readmitted_and_takes_its_cells_back() {
    let (coord_log, _) = killed_and_restarted(
        "agent-restart-late",
        |log| log.contains("reassigned the uncovered cells"),
        true,
    );
    assert!(coord_log.contains("agent vanished"), "{coord_log}");
    assert!(
        coord_log.contains("a re-admitted UAV takes back its uncovered cells"),
        "{coord_log}"
    );
}

#[test]
fn an_agent_restarted_at_once_is_readmitted_within_the_grace() {
    let (coord_log, _) = killed_and_restarted(
        "agent-restart-now",
        |log| log.contains("waiting for it to come back"),
        false,
    );
    assert!(
        !coord_log.contains("reassigned the uncovered cells"),
        "back within the grace, uav-1 keeps its region:\n{coord_log}"
    );
}
