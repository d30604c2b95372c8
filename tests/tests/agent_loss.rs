//! An agent killed mid-mission: the coordinator sees its liveliness token vanish,
//! hands its uncovered cells to the others, and the mission still completes; the agent
//! restarted says it cannot join the mission in flight; the coordinator's log
//! rebuilds the mission, loss and all.

use agrifleet_tests::{OrchardFleet, free_port, read_report, scratch, wait_status};
use std::time::Duration;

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
    // Slow enough (time factor 15) that the kill lands mid-mission.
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
    // Wait until the fleet is flying, then fly a few seconds more and kill uav-1
    // without warning.
    f.wait_joined(&mut coordinator, 3);
    std::thread::sleep(Duration::from_secs(4));
    agents[1].kill().expect("SIGKILL uav-1");
    let _ = agents[1].wait();
    // Restarted, it finds the mission under way without it and says so (it cannot
    // join a mission in flight yet) instead of waiting for a first tick forever.
    let mut restarted = f.agent(1, "uav-1-restarted", &[]);
    let status = wait_status(&mut restarted, Duration::from_secs(60));
    let said = std::fs::read_to_string(dir.path().join("uav-1-restarted.log")).unwrap_or_default();
    assert!(status.is_some_and(|s| !s.success()), "{said}");
    assert!(said.contains("under way without uav-1"), "{said}");

    let status = wait_status(&mut coordinator, Duration::from_secs(600));
    for (i, a) in agents.iter_mut().enumerate() {
        if i != 1 {
            wait_status(a, Duration::from_secs(30));
        }
    }
    let coord_log = std::fs::read_to_string(dir.path().join("coordinator.log")).unwrap_or_default();
    let status = status.unwrap_or_else(|| panic!("coordinator did not finish:\n{coord_log}"));
    assert!(coord_log.contains("agent vanished"), "{coord_log}");
    assert!(coord_log.contains("reassigned"), "{coord_log}");
    let report = read_report(&dir.path().join("report.json"));
    assert!(
        status.success(),
        "coordinator failed: {:?}\n{coord_log}",
        report.failure
    );
    assert_eq!(report.outcome, "completed", "{:?}", report.failure);
    assert!((report.coverage_fraction - 1.0).abs() < 1e-12);
    let lost: Vec<u32> = report
        .per_uav
        .iter()
        .filter(|u| u.lost)
        .map(|u| u.uav)
        .collect();
    assert_eq!(lost, vec![1]);
    assert_eq!(report.collisions, 0);
    // The coordinator's log rebuilds its mission, the loss included (the log holds no
    // liveliness: the next clock's barrier says who was given up).
    let out = agrifleet_tests::run(
        dir.path(),
        &["replay", "--verify", "fleet.mcap"],
        Duration::from_secs(120),
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{said}");
    assert!(said.contains("every one equal to the logged one"), "{said}");
}
