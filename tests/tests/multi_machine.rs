//! Coordinator and agents on separate hosts: each in a network namespace of its own,
//! joined by veth links, connected only by their zenoh endpoints. The agents get the
//! scenario from the coordinator over the bus. Links are cut (the ground station's end
//! of a drone's veth set down) and healed. The tests need root and iproute2 (as
//! `.ci/run` has): where namespaces cannot be made they fail, saying why.

use agrifleet_tests::{
    agrifleet_bin, all_finish, assert_only_lost_by, assert_same_mission_as_harness, read_report,
    reports_not_applied, scratch, wait_status,
};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One fleet at a time: the link tests time leases.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Network namespaces that are deleted when dropped, also when the test fails.
struct Hosts {
    names: Vec<String>,
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "delete", n]).status();
        }
    }
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// A ground-station namespace and one namespace per drone, each drone linked to the
/// ground station by its own veth pair on 10.77.<i>.0/24.
fn make_hosts(tag: &str, drones: usize) -> Result<Hosts, String> {
    let ground = format!("af{tag}g");
    let mut hosts = Hosts {
        names: vec![ground.clone()],
    };
    ip(&["netns", "add", &ground])?;
    ip(&["-n", &ground, "link", "set", "lo", "up"])?;
    for i in 1..=drones {
        let ns = format!("af{tag}d{i}");
        ip(&["netns", "add", &ns])?;
        hosts.names.push(ns.clone());
        let (g, d) = (format!("af{tag}g{i}"), format!("af{tag}d{i}"));
        ip(&["link", "add", &g, "type", "veth", "peer", "name", &d])?;
        ip(&["link", "set", &g, "netns", &ground])?;
        ip(&["link", "set", &d, "netns", &ns])?;
        ip(&[
            "-n",
            &ground,
            "addr",
            "add",
            &format!("10.77.{i}.1/24"),
            "dev",
            &g,
        ])?;
        ip(&[
            "-n",
            &ns,
            "addr",
            "add",
            &format!("10.77.{i}.2/24"),
            "dev",
            &d,
        ])?;
        ip(&["-n", &ground, "link", "set", &g, "up"])?;
        ip(&["-n", &ns, "link", "set", &d, "up"])?;
        ip(&["-n", &ns, "link", "set", "lo", "up"])?;
    }
    Ok(hosts)
}

/// A fleet on separate hosts: the ground station's coordinator and one agent per
/// drone namespace.
struct Fleet {
    hosts: Hosts,
    tag: String,
    coordinator: Child,
    agents: Vec<Child>,
}

impl Fleet {
    /// The shipped orchard: coordinator at `time_factor` (a router with a report and a
    /// log) and three agents (clients) started with `agent_args`; the drones know only
    /// the ground station's address and the fleet, no scenario file. `secure`: fleet
    /// keys made for the ground station's three addresses, every link QUIC with
    /// mutual TLS.
    fn start(test: u32, dir: &Path, time_factor: &str, agent_args: &[&str], secure: bool) -> Fleet {
        let tag = format!("{}{test}", std::process::id() % 10_000);
        let hosts = make_hosts(&tag, 3).unwrap_or_else(|e| {
            panic!("cannot make network namespaces ({e}): these tests need root and iproute2")
        });
        let fleet = format!("netns-{tag}");
        let (scheme, keys): (&str, Vec<&str>) = if secure {
            // The addresses the drones dial: the certificates must name them.
            let args = [
                "keys",
                "init",
                "--fleet",
                &fleet,
                "--uavs",
                "3",
                "--out",
                "keys",
                "--host",
                "10.77.1.1",
                "--host",
                "10.77.2.1",
                "--host",
                "10.77.3.1",
            ];
            let o = agrifleet_tests::run(dir, &args, Duration::from_secs(60));
            assert!(
                o.status.success(),
                "keys init: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            ("quic", vec!["--keys", "keys"])
        } else {
            ("tcp", Vec::new())
        };
        let listen = format!("{scheme}/0.0.0.0:7447");
        let log =
            |name: &str| std::fs::File::create(dir.join(format!("{name}.log"))).expect("log file");
        let bin = agrifleet_bin();
        let bin = bin.to_str().expect("utf-8 path");
        let coordinator = Command::new("ip")
            .args([
                "netns",
                "exec",
                &hosts.names[0],
                bin,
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
                &listen,
                "--lease-ms",
                "1000",
                "--time-factor",
                time_factor,
                "--report",
                "report.json",
                "--log",
                "fleet.mcap",
            ])
            .args(&keys)
            .current_dir(dir)
            .stdout(Stdio::null())
            .stderr(log("coordinator"))
            .spawn()
            .expect("coordinator starts");
        let agents = (1..=3)
            .map(|i| {
                Command::new("ip")
                    .args([
                        "netns",
                        "exec",
                        &hosts.names[i],
                        bin,
                        "agent",
                        "--id",
                        &(i - 1).to_string(),
                        "--fleet",
                        &fleet,
                        "--connect",
                        &format!("{scheme}/10.77.{i}.1:7447"),
                        "--mode",
                        "client",
                        "--lease-ms",
                        "1000",
                    ])
                    .args(agent_args)
                    .args(&keys)
                    .current_dir(dir)
                    .stdout(Stdio::null())
                    .stderr(log(&format!("uav-{}", i - 1)))
                    .spawn()
                    .expect("agent starts")
            })
            .collect();
        Fleet {
            hosts,
            tag,
            coordinator,
            agents,
        }
    }

    /// Waits until every agent has joined, then `more` (the fleet flies).
    fn flying(&mut self, dir: &Path, more: Duration) {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let text = std::fs::read_to_string(dir.join("coordinator.log")).unwrap_or_default();
            if text.matches("agent joined").count() >= 3 {
                break;
            }
            if let Ok(Some(s)) = self.coordinator.try_wait() {
                panic!("the coordinator exited ({s}) before the fleet flew:\n{text}");
            }
            assert!(Instant::now() < deadline, "agents never joined:\n{text}");
            std::thread::sleep(Duration::from_millis(100));
        }
        std::thread::sleep(more);
    }

    /// Once the fleet flies (3 s after every agent joined), cuts uav-1's link for
    /// `cut`, heals it, and waits for every process to exit with status 0; returns
    /// the coordinator's process log.
    fn cut_and_heal(&mut self, dir: &Path, cut: Duration) -> String {
        self.flying(dir, Duration::from_secs(3));
        self.link(2, false);
        std::thread::sleep(cut);
        self.link(2, true);
        all_finish(
            dir,
            &mut self.coordinator,
            &mut self.agents,
            Duration::from_secs(300),
        )
    }

    /// Sets the ground station's end of drone `i`'s link (1-based) down or up.
    fn link(&self, i: usize, up: bool) {
        let dev = format!("af{}g{i}", self.tag);
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.hosts.names[0], "link", "set", &dev, state]).expect("link set");
    }
}

#[test]
fn coordinator_and_agents_on_separate_hosts() {
    fly_across_hosts(0, false);
}

/// The same across hosts with fleet keys: QUIC links with mutual TLS, the drones'
/// certificates checked by the ground station and the ground station's by them.
#[test]
fn a_keyed_fleet_flies_across_hosts() {
    fly_across_hosts(3, true);
}

fn fly_across_hosts(test: u32, secure: bool) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = scratch("netns");
    let mut fleet = Fleet::start(test, dir.path(), "inf", &[], secure);
    let status = wait_status(&mut fleet.coordinator, Duration::from_secs(600));
    for a in &mut fleet.agents {
        wait_status(a, Duration::from_secs(30));
    }
    let coord_log = std::fs::read_to_string(dir.path().join("coordinator.log")).unwrap_or_default();
    let status = status.unwrap_or_else(|| panic!("coordinator did not finish:\n{coord_log}"));
    let report = read_report(&dir.path().join("report.json"));
    assert!(status.success(), "{:?}\n{coord_log}", report.failure);
    assert_eq!(report.outcome, "completed");
    assert!((report.coverage_fraction - 1.0).abs() < 1e-12);
    assert_eq!(report.messages_published, report.messages_logged);
    assert_eq!(report.per_uav.len(), 3);
}

/// uav-1's link cut for 1.5 s (past the 1 s lease, within the 2 s rejoin grace and
/// the failsafe) and healed: the fleet waits for it and flies the very mission it
/// would have flown without the cut.
#[test]
fn a_link_cut_and_healed_in_time_changes_nothing() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = scratch("netns-heal");
    let mut fleet = Fleet::start(1, dir.path(), "20", &[], false);
    let coord_log = fleet.cut_and_heal(dir.path(), Duration::from_millis(1500));
    let read = |n: &str| std::fs::read_to_string(dir.path().join(n)).unwrap_or_default();
    assert!(
        read("uav-1.log").contains("coordinator lost: holding"),
        "{}",
        read("uav-1.log")
    );
    assert!(coord_log.contains("agent back"), "{coord_log}");
    assert!(!coord_log.contains("agent vanished"), "{coord_log}");
    let scenario = scenarios::find_shipped("02_small_orchard")
        .expect("shipped")
        .load()
        .expect("loads");
    assert_same_mission_as_harness(&dir.path().join("report.json"), &scenario);
    let (named, missing) = reports_not_applied(dir.path(), "fleet.mcap");
    assert!(named > 0, "the orchard's reports reach the barriers");
    assert!(
        missing.is_empty(),
        "every report applied by every peer: {missing:?}"
    );
}

/// uav-1's link cut for good: it holds, flies home after its 2 s failsafe, lands and
/// exits with status 3; the coordinator gives it up after the rejoin grace, hands its
/// cells to the others and the mission completes.
#[test]
fn a_drone_cut_off_past_its_failsafe_lands_and_the_others_cover_its_cells() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = scratch("netns-cut");
    let mut fleet = Fleet::start(2, dir.path(), "20", &["--failsafe-s", "2"], false);
    fleet.flying(dir.path(), Duration::from_secs(3));
    fleet.link(2, false);
    let read = |n: &str| std::fs::read_to_string(dir.path().join(n)).unwrap_or_default();
    let cut_off = wait_status(&mut fleet.agents[1], Duration::from_secs(60));
    assert_eq!(
        cut_off.and_then(|s| s.code()),
        Some(3),
        "uav-1 fails safe:\n{}",
        read("uav-1.log")
    );
    assert!(
        read("uav-1.log").contains("failsafe: landed"),
        "{}",
        read("uav-1.log")
    );
    let status = wait_status(&mut fleet.coordinator, Duration::from_secs(300));
    let coord_log = read("coordinator.log");
    assert!(status.is_some_and(|s| s.success()), "{coord_log}");
    for i in [0, 2] {
        let s = wait_status(&mut fleet.agents[i], Duration::from_secs(30));
        assert!(s.is_some_and(|s| s.success()), "uav-{i}: {s:?}");
    }
    assert!(coord_log.contains("agent vanished"), "{coord_log}");
    let report = read_report(&dir.path().join("report.json"));
    assert_eq!(report.outcome, "completed", "{:?}", report.failure);
    assert!((report.coverage_fraction - 1.0).abs() < 1e-12);
    assert_eq!(report.collisions, 0);
    assert_eq!(report.lost(), vec![1]);
    // Every report a barrier named was applied by every peer but the one cut off.
    assert_only_lost_by(dir.path(), "fleet.mcap", 1);
}

/// uav-1's link cut for 4 s (past the coordinator's 2 s rejoin grace, within the
/// agent's 10 s failsafe) and healed: the coordinator gives it up and hands its cells
/// to the others; back, the agent finds the fleet flying on without it, holds and
/// asks to rejoin; the coordinator re-admits it from where it hovered, it takes back
/// its uncovered cells and the mission completes with all three.
#[test]
fn a_drone_cut_off_past_the_grace_and_healed_is_readmitted() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = scratch("netns-readmit");
    let mut fleet = Fleet::start(4, dir.path(), "20", &[], false);
    let coord_log = fleet.cut_and_heal(dir.path(), Duration::from_secs(4));
    let read = |n: &str| std::fs::read_to_string(dir.path().join(n)).unwrap_or_default();
    for said in [
        "agent vanished",
        "reassigned the uncovered cells",
        "an agent asks to rejoin",
        "a re-admitted UAV takes back its uncovered cells",
    ] {
        assert!(coord_log.contains(said), "{said}:\n{coord_log}");
    }
    let uav1 = read("uav-1.log");
    for said in [
        "coordinator lost: holding",
        "asking to be re-admitted",
        "re-admitted: going on from where the fleet knew this UAV",
    ] {
        assert!(uav1.contains(said), "{said}:\n{uav1}");
    }
    let report = read_report(&dir.path().join("report.json"));
    assert_eq!(report.outcome, "completed", "{:?}", report.failure);
    assert!((report.coverage_fraction - 1.0).abs() < 1e-12);
    assert_eq!(report.collisions, 0);
    assert!(
        report.per_uav.iter().all(|u| !u.lost),
        "{:?}",
        report.per_uav
    );
    // What uav-1 published while cut off never reached the recorder.
    assert!(report.messages_published >= report.messages_logged);
    // Reports named while uav-1 was cut off but not yet given up never reached it
    // (lost with the link); every other report was applied by every peer.
    assert_only_lost_by(dir.path(), "fleet.mcap", 1);
}
