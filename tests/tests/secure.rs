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

/// The report in `dir` is the harness's mission for `scenario`, and every message
/// published was logged: the keys changed nothing and lost nothing.
fn assert_unchanged_and_whole(dir: &Path, scenario: &scenarios::Scenario) {
    assert_same_mission_as_harness(&dir.join("report.json"), scenario);
    let r = read_report(&dir.join("report.json"));
    assert_eq!(
        r.messages_published, r.messages_logged,
        "every message crossed"
    );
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
    assert_unchanged_and_whole(dir.path(), &scenario);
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
        "--log",
        "fleet.mcap",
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
    assert_unchanged_and_whole(dir.path(), &scenario);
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

/// A session with one identity of the keys in `dir`, a client of `endpoint`.
fn session(
    dir: &Path,
    identity: &str,
    endpoint: &str,
) -> std::sync::Arc<dyn protocol::transport::Transport> {
    use protocol::transport::zenoh::{ZenohOptions, ZenohTls};
    let keys = dir.join("keys").canonicalize().expect("the keys folder");
    let mut o = ZenohOptions::client().connect(endpoint);
    o.tls = Some(ZenohTls {
        root_ca: keys.join("ca.crt"),
        certificate: keys.join(format!("{identity}.crt")),
        private_key: keys.join(format!("{identity}.key")),
    });
    o.connect_timeout_ms = Some(10_000);
    protocol::transport::open(&protocol::transport::TransportConfig::Zenoh(o))
        .unwrap_or_else(|e| panic!("{identity} connects: {e}"))
}

/// The coordinator's router enforces the fleet's access control by certificate:
/// uav-1 may publish its own telemetry but not uav-0's, nor a plan; an observer
/// sees only what was allowed, and the coordinator's log names each denial.
#[test]
fn a_uav_identity_cannot_publish_another_uavs_topics() {
    use protocol::topic::{self, FleetId};
    let dir = scratch("secure-acl");
    let fleet_name = "secure-acl";
    keys_init(dir.path(), fleet_name, "keys");
    let endpoint = format!("quic/127.0.0.1:{}", free_port());
    let f = OrchardFleet {
        dir: dir.path(),
        fleet: fleet_name,
        endpoint: &endpoint,
    };
    // No agents: the coordinator routes and waits for hellos meanwhile.
    let mut coordinator = f.coordinator(&["--keys", "keys", "--wait", "60"]);
    let fleet = FleetId::new(fleet_name).expect("fleet id");
    let observer = session(dir.path(), "observer", &endpoint);
    let seen = observer
        .subscribe(&topic::all(&fleet))
        .expect("the observer may read");
    let rogue = session(dir.path(), "uav-1", &endpoint);
    std::thread::sleep(Duration::from_millis(500));
    let own = topic::telemetry(&fleet, 1);
    let forged = [topic::telemetry(&fleet, 0), topic::plan(&fleet, 1)];
    // Until the allowed one arrives (declarations take a moment to propagate),
    // then once more; everything forged is sent each round too.
    let mut got = Vec::new();
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while got.iter().filter(|t: &&String| **t == own.as_str()).count() < 2 {
        assert!(
            std::time::Instant::now() < deadline,
            "nothing arrived: {got:?}"
        );
        for t in &forged {
            rogue.publish(t, b"forged").expect("the rogue publishes");
        }
        rogue.publish(&own, b"own").expect("uav-1 publishes");
        while let Some(d) = seen
            .recv_timeout(Duration::from_millis(200))
            .expect("subscription open")
        {
            got.push(d.topic.clone());
        }
    }
    let _ = coordinator.kill();
    let _ = coordinator.wait();
    for t in &forged {
        assert!(
            !got.iter().any(|g| g == t.as_str()),
            "{t} got through: {got:?}"
        );
    }
    // The router said so, naming who tried what where; the allowed topic is no denial.
    let log = std::fs::read_to_string(dir.path().join("coordinator.log")).expect("its log");
    for t in &forged {
        assert!(
            log.contains(&format!("denied uav-1: Put (ingress) on {t} ")),
            "no denial of {t} in the coordinator's log:\n{log}"
        );
    }
    assert!(
        !log.contains(&format!("Put (ingress) on {own} ")),
        "the allowed topic was denied:\n{log}"
    );
}

/// A keyed fleet under attack by holders of its own keys: the operator's `replay`
/// identity replays an earlier mission's log onto the live fleet, and a captured
/// drone's certificate (uav-1's, while uav-1 flies) publishes uav-0's telemetry and a
/// plan. uav-2 starts while the replay runs, so the first coordinator it hears is the
/// replayed one. The live mission is the harness's all the same; the coordinator
/// counts the replayed messages as another epoch's and the router's refusals as
/// `access_denied`.
#[test]
fn a_replayed_log_and_a_captured_identity_change_nothing_in_a_keyed_fleet() {
    use protocol::topic::{self, FleetId};
    let dir = scratch("secure-replay");
    let fleet_name = "secure-replay";
    keys_init(dir.path(), fleet_name, "keys");
    let fleet = FleetId::new(fleet_name).expect("fleet id");
    let keyed = ["--keys", "keys"];

    let endpoint = format!("quic/127.0.0.1:{}", free_port());
    let f = OrchardFleet {
        dir: dir.path(),
        fleet: fleet_name,
        endpoint: &endpoint,
    };
    f.fly_earlier("earlier.mcap", &keyed);

    // The live mission, at the scenario's pace so the replay overlaps it.
    let endpoint = format!("quic/127.0.0.1:{}", free_port());
    let f = OrchardFleet {
        dir: dir.path(),
        fleet: fleet_name,
        endpoint: &endpoint,
    };
    let mut coordinator = f.coordinator(&[
        "--keys",
        "keys",
        "--report",
        "report.json",
        "--log",
        "live.mcap",
    ]);
    let mut agents: Vec<_> = (0..2)
        .map(|u| f.agent(u, &format!("uav-{u}"), &keyed))
        .collect();
    f.wait_joined(&mut coordinator, 2);
    let mut replay = f.replay("earlier.mcap", &["--keys", "keys", "--delay", "0.2"]);
    std::thread::sleep(Duration::from_secs(1));
    assert!(
        matches!(replay.try_wait(), Ok(None)),
        "the replay ended before uav-2 started:\n{}",
        f.read("replay.log")
    );
    agents.push(f.agent(2, "uav-2", &keyed));
    let captured = session(dir.path(), "uav-1", &endpoint);
    let forged = [topic::telemetry(&fleet, 0), topic::plan(&fleet, 1)];
    let deadline = std::time::Instant::now() + Duration::from_secs(300);
    let status = loop {
        if let Ok(Some(s)) = coordinator.try_wait() {
            break s;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the mission did not end"
        );
        for t in &forged {
            let _ = captured.publish(t, b"forged");
        }
        std::thread::sleep(Duration::from_millis(150));
    };
    let _ = replay.kill();
    let _ = replay.wait();
    for a in &mut agents {
        let _ = wait_status(a, Duration::from_secs(30));
    }
    let read = |n: &str| f.read(n);
    assert!(
        status.success(),
        "the live mission failed:\n{}",
        read("coordinator.log")
    );
    let (said, replayed) = (read("replay.out"), read("replay.log"));
    assert!(
        said.contains("replaying") && !replayed.contains("error"),
        "the replay did not run:\n{said}\n{replayed}"
    );
    let scenario = scenarios::find_shipped("02_small_orchard")
        .expect("shipped")
        .load()
        .expect("loads");
    assert_same_mission_as_harness(&dir.path().join("report.json"), &scenario);
    let text = read("report.json");
    let r: serde_json::Value = serde_json::from_str(&text).expect("parses");
    for reason in ["foreign_epoch", "access_denied"] {
        assert!(
            r["dropped"][reason].as_u64().unwrap_or(0) > 0,
            "the coordinator counted no {reason}: {}",
            r["dropped"]
        );
    }
    assert!(
        read("coordinator.log").contains("access control denied uav-1: Put (ingress) on"),
        "the router did not say so"
    );
    let late = &r["per_uav"][2]["dropped"];
    assert!(
        late["foreign_epoch"].as_u64().unwrap_or(0) > 0,
        "uav-2 heard no replayed message: {late}"
    );
}
