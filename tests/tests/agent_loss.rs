//! An agent killed mid-mission: the coordinator sees its liveliness token vanish,
//! hands its uncovered cells to the others, and the mission still completes; the agent
//! restarted says it cannot join the mission in flight.

use agrifleet_tests::{agrifleet_bin, read_report, scratch, wait_status};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

#[test]
fn killed_agent_is_replaced_and_coverage_completes() {
    let dir = scratch("agent-loss");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let fleet = format!("loss-{}", std::process::id());
    let log = |name: &str| {
        std::fs::File::create(dir.path().join(format!("{name}.log"))).expect("log file")
    };
    // Slow enough (time factor 15) that the kill lands mid-mission.
    let mut coordinator = Command::new(agrifleet_bin())
        .args([
            "coordinator",
            "--scenario",
            "02_small_orchard",
            "--fleet",
            &fleet,
            "--transport",
            "zenoh",
            "--mode",
            "router",
            "--listen",
            &endpoint,
            "--lease-ms",
            "1000",
            "--time-factor",
            "15",
            "--report",
            "report.json",
            "--log",
            "fleet.mcap",
        ])
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(log("coordinator"))
        .spawn()
        .expect("coordinator starts");
    let mut agents: Vec<_> = (0..3)
        .map(|id| {
            Command::new(agrifleet_bin())
                .args([
                    "agent",
                    "--id",
                    &id.to_string(),
                    "--scenario",
                    "02_small_orchard",
                    "--fleet",
                    &fleet,
                    "--transport",
                    "zenoh",
                    "--mode",
                    "client",
                    "--connect",
                    &endpoint,
                    "--lease-ms",
                    "1000",
                ])
                .current_dir(dir.path())
                .stdout(Stdio::null())
                .stderr(log(&format!("uav-{id}")))
                .spawn()
                .expect("agent starts")
        })
        .collect();
    // Wait until the fleet is flying (the coordinator logs its first tick's plans),
    // then fly a few seconds more and kill uav-1 without warning.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let text = std::fs::read_to_string(dir.path().join("coordinator.log")).unwrap_or_default();
        if text.matches("agent joined").count() >= 3 {
            break;
        }
        assert!(Instant::now() < deadline, "agents never joined:\n{text}");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(4));
    agents[1].kill().expect("SIGKILL uav-1");
    let _ = agents[1].wait();
    // Restarted, it finds the mission under way without it and says so (it cannot
    // join a mission in flight yet) instead of waiting for a first tick forever.
    let restarted = Command::new(agrifleet_bin())
        .args([
            "agent",
            "--id",
            "1",
            "--scenario",
            "02_small_orchard",
            "--fleet",
            &fleet,
            "--transport",
            "zenoh",
            "--mode",
            "client",
            "--connect",
            &endpoint,
            "--lease-ms",
            "1000",
        ])
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("agent restarts");
    let out = agrifleet_tests::wait_output(restarted, Duration::from_secs(60), "restarted uav-1");
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{said}");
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
}
