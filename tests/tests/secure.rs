//! Fleet keys over real processes: `up --secure` flies the same mission as the plain
//! bus, and a coordinator started with `--keys` lets in only processes holding the
//! fleet's certificates: an agent with another CA's identity, or with none, never
//! joins, while the fleet's own agents fly the mission to completion.

use agrifleet_tests::{
    OrchardFleet, assert_same_mission_as_harness, free_port, read_report, run, scratch, wait_status,
};
use std::path::Path;
use std::time::Duration;

fn keys_init(dir: &Path, fleet: &str, out: &str) {
    let o = run(
        dir,
        &[
            "keys", "init", "--fleet", fleet, "--uavs", "3", "--out", out,
        ],
        Duration::from_secs(60),
    );
    assert!(
        o.status.success(),
        "keys init: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    for f in [
        "ca.crt",
        "coordinator.crt",
        "uav-2.key",
        "zenoh/uav-0.json5",
        "fleet.toml",
    ] {
        assert!(dir.join(out).join(f).is_file(), "{out}/{f}");
    }
}

#[test]
fn up_secure_flies_the_same_mission_as_the_plain_bus() {
    let dir = scratch("secure-up");
    let o = run(
        dir.path(),
        &[
            "up",
            "--secure",
            "--time-factor",
            "inf",
            "--quiet",
            "--logs-dir",
            "logs",
        ],
        Duration::from_secs(300),
    );
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(dir.path().join("logs/keys/ca.crt").is_file());
    let scenario = scenarios::default_scenario().expect("the default scenario");
    assert_same_mission_as_harness(&dir.path().join("report.json"), &scenario);
    let r = read_report(&dir.path().join("report.json"));
    assert_eq!(
        r.messages_published, r.messages_logged,
        "every message crossed"
    );
}

#[test]
fn only_the_fleets_certificates_connect() {
    let dir = scratch("secure-keys");
    let fleet = "secure-keys";
    keys_init(dir.path(), fleet, "keys");
    // Another CA, the same fleet id and identity names: what an outsider could make.
    keys_init(dir.path(), fleet, "rogue");
    let endpoint = format!("quic/127.0.0.1:{}", free_port());
    let f = OrchardFleet {
        dir: dir.path(),
        fleet,
        endpoint: &endpoint,
    };
    let mut coordinator = f.coordinator(&[
        "--keys",
        "keys",
        "--time-factor",
        "inf",
        "--report",
        "report.json",
        "--wait",
        "120",
    ]);

    for (name, extra) in [
        ("rogue-ca", vec!["--keys", "rogue", "--wait", "3"]),
        ("no-keys", vec!["--wait", "3"]),
    ] {
        let mut agent = f.agent(0, name, &extra);
        let status = wait_status(&mut agent, Duration::from_secs(60))
            .unwrap_or_else(|| panic!("the {name} agent did not give up"));
        let log =
            std::fs::read_to_string(dir.path().join(format!("{name}.log"))).unwrap_or_default();
        assert!(!status.success(), "the {name} agent got in:\n{log}");
        let coord = std::fs::read_to_string(dir.path().join("coordinator.log")).unwrap_or_default();
        assert!(
            !coord.contains("agent joined"),
            "the coordinator took the {name} agent:\n{coord}"
        );
    }

    let mut agents: Vec<_> = (0..3)
        .map(|uav| f.agent(uav, &format!("uav-{uav}"), &["--keys", "keys"]))
        .collect();
    f.wait_joined(&mut coordinator, 3);
    let status = wait_status(&mut coordinator, Duration::from_secs(300)).expect("the mission ends");
    for a in &mut agents {
        let _ = wait_status(a, Duration::from_secs(30));
    }
    let coord = std::fs::read_to_string(dir.path().join("coordinator.log")).unwrap_or_default();
    assert!(status.success(), "the keyed mission failed:\n{coord}");
    let scenario = scenarios::find_shipped("02_small_orchard")
        .expect("shipped")
        .load()
        .expect("loads");
    assert_same_mission_as_harness(&dir.path().join("report.json"), &scenario);
    let r = read_report(&dir.path().join("report.json"));
    assert_eq!(
        r.messages_published, r.messages_logged,
        "every message crossed"
    );
}

#[test]
fn keys_refuse_a_plain_endpoint_and_another_fleet() {
    let dir = scratch("secure-refuse");
    keys_init(dir.path(), "fleet-a", "keys");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let o = run(
        dir.path(),
        &[
            "coordinator",
            "--scenario",
            "02_small_orchard",
            "--fleet",
            "fleet-a",
            "--listen",
            &endpoint,
            "--keys",
            "keys",
        ],
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("write quic/HOST:PORT"), "{err}");

    let o = run(
        dir.path(),
        &[
            "coordinator",
            "--scenario",
            "02_small_orchard",
            "--fleet",
            "fleet-b",
            "--listen",
            &endpoint.replace("tcp/", "quic/"),
            "--keys",
            "keys",
        ],
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("are for fleet \"fleet-a\""), "{err}");
}
