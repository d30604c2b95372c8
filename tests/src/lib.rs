//! Helpers for agrifleet's system tests: find the real binary, run it with a timeout,
//! read its report and its MCAP log.
//!
//! Every test gets its own directory (and so its own fleet id, log and report), and
//! every wait has a timeout; no test asserts a run time.
//!
//! [`harness`] flies a whole fleet in one thread, without a bus.

pub use agrifleet_harness as harness;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

/// The `agrifleet` binary built next to this test binary (`target/<profile>/agrifleet`),
/// or `$AGRIFLEET_BIN`. `cargo test --workspace` builds it, since the agrifleet package
/// has integration tests of its own.
pub fn agrifleet_bin() -> PathBuf {
    if let Ok(p) = std::env::var("AGRIFLEET_BIN") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("the test binary knows its path");
    // target/<profile>/deps/<test> -> target/<profile>/agrifleet
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("the test binary lives in target/<profile>/deps");
    let bin = dir.join("agrifleet");
    assert!(
        bin.exists(),
        "{} does not exist: build it first (cargo build --release -p agrifleet) or set AGRIFLEET_BIN",
        bin.display()
    );
    bin
}

/// Runs `agrifleet ARGS` in `dir` and waits at most `timeout`; kills it past that.
pub fn run(dir: &Path, args: &[&str], timeout: Duration) -> Output {
    let child = Command::new(agrifleet_bin())
        .args(args)
        .current_dir(dir)
        .env("AGRIFLEET_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("agrifleet starts");
    wait_output(child, timeout, &format!("agrifleet {}", args.join(" ")))
}

/// Waits for a child with a timeout; on timeout kills it and panics with its output.
pub fn wait_output(mut child: Child, timeout: Duration, what: &str) -> Output {
    let deadline = Instant::now() + timeout;
    loop {
        match child.try_wait().expect("try_wait") {
            Some(_) => return child.wait_with_output().expect("output"),
            None if Instant::now() > deadline => {
                let _ = child.kill();
                let out = child.wait_with_output().expect("output");
                panic!(
                    "{what} did not finish within {timeout:?}\nstdout:\n{}\nstderr:\n{}",
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            None => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// Waits for a child to exit, killing it past `timeout`.
pub fn wait_status(child: &mut Child, timeout: Duration) -> Option<ExitStatus> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The mission report (the fields the tests check; DESIGN.md section 5).
#[derive(Debug, serde::Deserialize)]
pub struct Report {
    /// "completed" or "failed".
    pub outcome: String,
    /// Why it failed.
    pub failure: Option<String>,
    /// Covered / reachable free cells.
    pub coverage_fraction: f64,
    /// Contacts with obstacles and UAV pairs too close.
    pub collisions: u64,
    /// Smallest true clearance, metres.
    pub min_clearance_m: Option<f64>,
    /// The safety margin, metres.
    pub margin_m: f64,
    /// Smallest distance between two UAVs, metres.
    pub min_separation_m: Option<f64>,
    /// The separation radius the agents keep from each other, metres.
    pub separation_radius_m: f64,
    /// Largest heading change per cell flown, radians.
    pub max_turn_rad: f64,
    /// The limit, radians.
    pub max_turn_limit_rad: f64,
    /// Replans.
    pub replans: u64,
    /// Obstacle reports.
    pub obstacle_reports: u64,
    /// Every process's published messages.
    pub messages_published: u64,
    /// Wire messages in the log.
    pub messages_logged: u64,
    /// Per UAV.
    pub per_uav: Vec<UavLine>,
}

impl Report {
    /// The UAVs the report says were lost, in id order.
    pub fn lost(&self) -> Vec<u32> {
        self.per_uav
            .iter()
            .filter(|u| u.lost)
            .map(|u| u.uav)
            .collect()
    }
}

/// One UAV of the report.
#[derive(Debug, serde::Deserialize)]
pub struct UavLine {
    /// UAV id.
    pub uav: u32,
    /// Distance flown, metres.
    pub distance_m: f64,
    /// Whether it vanished.
    pub lost: bool,
    /// Its state in its last telemetry ("Done", "Flying", ...).
    pub final_state: String,
}

/// Reads a report, panicking with the file's text when it does not parse.
pub fn read_report(path: &Path) -> Report {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("no report at {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("report does not parse ({e}):\n{text}"))
}

/// Checks the targets every completed coverage mission must meet, with messages that
/// name what failed.
pub fn assert_mission_targets(r: &Report) {
    assert_eq!(r.outcome, "completed", "mission failed: {:?}", r.failure);
    assert!(
        (r.coverage_fraction - 1.0).abs() < 1e-12,
        "coverage {} < 1",
        r.coverage_fraction
    );
    assert_eq!(r.collisions, 0, "collisions");
    if let Some(c) = r.min_clearance_m {
        assert!(
            c >= r.margin_m - 1e-6,
            "min clearance {c} m < margin {} m",
            r.margin_m
        );
    }
    assert!(
        r.max_turn_rad <= r.max_turn_limit_rad + 1e-9,
        "max turn {} rad per cell > limit {}",
        r.max_turn_rad,
        r.max_turn_limit_rad
    );
    assert_eq!(
        r.messages_published, r.messages_logged,
        "the log misses messages"
    );
}

/// A scratch directory for one test.
pub fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("agrifleet-{name}-"))
        .tempdir()
        .expect("a temp dir")
}

/// Fields that depend on wall time, on how often hellos were repeated, or on what
/// else reached the bus (messages the processes dropped: repeats after a fault, a
/// rogue's forgeries).
const TIMING: [&str; 8] = [
    "wall_s",
    "planning_s",
    "messages_published",
    "messages_logged",
    "transport",
    "log",
    "dropped",
    "messages_dropped",
];

/// The report as JSON without the fields that depend on timing.
pub fn outcome(mut report: serde_json::Value) -> serde_json::Value {
    if let Some(m) = report.as_object_mut() {
        for k in TIMING {
            m.remove(k);
        }
    }
    if let Some(per_uav) = report.get_mut("per_uav").and_then(|v| v.as_array_mut()) {
        for u in per_uav {
            if let Some(m) = u.as_object_mut() {
                m.remove("messages_published");
                m.remove("dropped");
            }
        }
    }
    report
}

/// The shipped orchard's text with `count` UAVs and the starts left to the
/// coordinator.
pub fn orchard_with(count: usize) -> String {
    let text: String = scenarios::find_shipped("02_small_orchard")
        .expect("shipped")
        .text
        .lines()
        .filter(|l| !l.starts_with("starts = "))
        .map(|l| {
            if l == "count = 3" {
                format!("count = {count}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(
        text.contains(&format!("count = {count}")),
        "the orchard's fleet line moved"
    );
    text
}

/// Asserts that the report at `path` (JSON, from a fleet of real processes) is the
/// one the single-process harness flies for `scenario`, timing fields aside: the
/// same mission as without whatever the processes went through.
pub fn assert_same_mission_as_harness(path: &Path, scenario: &scenarios::Scenario) {
    let harness = harness::Harness::new(scenario)
        .and_then(harness::Harness::fly)
        .expect("the harness flies");
    let text = std::fs::read_to_string(path).expect("the report is written");
    let bus: serde_json::Value = serde_json::from_str(&text).expect("the report parses");
    assert_eq!(
        outcome(bus),
        outcome(serde_json::to_value(&harness).expect("serialises"))
    );
}

/// What `agrifleet inspect --json` says of the reports of the log `log` (in `dir`)
/// that a tick barrier named: how many, and the peers of that tick that did not
/// acknowledge one, as (report, uav, why).
pub fn reports_not_applied(dir: &Path, log: &str) -> (u64, Vec<(String, u64, String)>) {
    let out = run(dir, &["inspect", log, "--json"], Duration::from_secs(120));
    assert!(out.status.success(), "inspect {log} failed");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("inspect prints JSON");
    let l = &v["latency"];
    let named = l["named_by_a_barrier"].as_u64().expect("a count");
    let missing = l["not_applied"]
        .as_array()
        .expect("a list")
        .iter()
        .map(|n| {
            (
                n["report"].as_str().unwrap_or_default().to_string(),
                n["uav"].as_u64().unwrap_or(u64::MAX),
                n["why"].as_str().unwrap_or_default().to_string(),
            )
        })
        .collect();
    (named, missing)
}

/// Waits for the coordinator (at most `timeout`), then for each agent (30 s), and
/// checks that every one exited with status 0; returns the coordinator's process log
/// (`coordinator.log` in `dir`; agent `i` logs to `uav-<i>.log`).
pub fn all_finish(
    dir: &Path,
    coordinator: &mut Child,
    agents: &mut [Child],
    timeout: Duration,
) -> String {
    let read = |n: &str| std::fs::read_to_string(dir.join(n)).unwrap_or_default();
    let status = wait_status(coordinator, timeout);
    for (i, a) in agents.iter_mut().enumerate() {
        let s = wait_status(a, Duration::from_secs(30));
        assert!(
            s.is_some_and(|s| s.success()),
            "uav-{i}: {s:?}\n{}",
            read(&format!("uav-{i}.log"))
        );
    }
    let coord_log = read("coordinator.log");
    assert!(status.is_some_and(|s| s.success()), "{coord_log}");
    coord_log
}

/// Every report a tick barrier of the log `log` (in `dir`) named was applied by every
/// peer of that tick, but by `uav` those it never got because it never closed the
/// tick (it was cut off, frozen or killed then).
pub fn assert_only_lost_by(dir: &Path, log: &str, uav: u64) {
    let (_, missing) = reports_not_applied(dir, log);
    assert!(
        missing
            .iter()
            .all(|(_, u, why)| *u == uav && why.contains("lost")),
        "{missing:?}"
    );
}

/// A free TCP port on loopback.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The shipped orchard's processes over zenoh on one machine: a coordinator routing
/// on `endpoint` and agents connecting to it as clients, in `dir`, each writing its
/// process log to `<name>.log` there, every lease 1 s.
pub struct OrchardFleet<'a> {
    /// The test's directory.
    pub dir: &'a Path,
    /// Fleet id.
    pub fleet: &'a str,
    /// zenoh endpoint of the coordinator, e.g. `tcp/127.0.0.1:7447`.
    pub endpoint: &'a str,
}

impl OrchardFleet<'_> {
    /// Starts `agrifleet args` in the fleet's folder, its stderr to `name.log`.
    pub fn spawn(&self, name: &str, args: &[&str]) -> Child {
        let log = std::fs::File::create(self.dir.join(format!("{name}.log"))).expect("log file");
        Command::new(agrifleet_bin())
            .args(args)
            .current_dir(self.dir)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("{name} starts: {e}"))
    }

    /// Starts the coordinator with `extra` arguments.
    pub fn coordinator(&self, extra: &[&str]) -> Child {
        let mut args = vec![
            "coordinator",
            "--scenario",
            "02_small_orchard",
            "--fleet",
            self.fleet,
            "--transport",
            "zenoh",
            "--mode",
            "router",
            "--listen",
            self.endpoint,
            "--lease-ms",
            "1000",
        ];
        args.extend_from_slice(extra);
        self.spawn("coordinator", &args)
    }

    /// Starts the agent of `uav`, logging to `log_name.log`, with `extra` arguments.
    pub fn agent(&self, uav: u32, log_name: &str, extra: &[&str]) -> Child {
        let id = uav.to_string();
        let mut args = vec![
            "agent",
            "--id",
            &id,
            "--scenario",
            "02_small_orchard",
            "--fleet",
            self.fleet,
            "--transport",
            "zenoh",
            "--mode",
            "client",
            "--connect",
            self.endpoint,
            "--lease-ms",
            "1000",
        ];
        args.extend_from_slice(extra);
        self.spawn(log_name, &args)
    }

    /// Starts `agrifleet replay log` onto this fleet's endpoint as a client, with
    /// `extra` arguments; it prints to `replay.out` and logs to `replay.log`.
    pub fn replay(&self, log: &str, extra: &[&str]) -> Child {
        let mut args = vec![
            "replay",
            log,
            "--fleet",
            self.fleet,
            "--mode",
            "client",
            "--connect",
            self.endpoint,
        ];
        args.extend_from_slice(extra);
        let file = |n: &str| std::fs::File::create(self.dir.join(n)).expect("a log file");
        Command::new(agrifleet_bin())
            .args(&args)
            .current_dir(self.dir)
            .stdout(file("replay.out"))
            .stderr(file("replay.log"))
            .spawn()
            .unwrap_or_else(|e| panic!("replay starts: {e}"))
    }

    /// The text of `name` in the fleet's folder (a process log), empty if none.
    pub fn read(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name)).unwrap_or_default()
    }

    /// Flies the orchard to its end, as fast as it computes, recording `log` (an
    /// earlier mission whose log a test replays onto a later one); `extra` goes to
    /// every process. Agents log to `earlier-<id>.log`.
    pub fn fly_earlier(&self, log: &str, extra: &[&str]) {
        let mut args = vec!["--time-factor", "inf", "--log", log];
        args.extend_from_slice(extra);
        let mut c = self.coordinator(&args);
        let mut agents: Vec<Child> = (0..3)
            .map(|u| self.agent(u, &format!("earlier-{u}"), extra))
            .collect();
        assert!(
            wait_status(&mut c, Duration::from_secs(300)).is_some_and(|s| s.success()),
            "the earlier mission failed"
        );
        for a in &mut agents {
            let _ = wait_status(a, Duration::from_secs(30));
        }
    }

    /// Waits (at most 60 s) until `n` agents joined the coordinator, failing at once,
    /// with its log, if it exits first.
    pub fn wait_joined(&self, coordinator: &mut Child, n: usize) {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let text =
                std::fs::read_to_string(self.dir.join("coordinator.log")).unwrap_or_default();
            if text.matches("agent joined").count() >= n {
                return;
            }
            if let Ok(Some(s)) = coordinator.try_wait() {
                panic!("the coordinator exited ({s}) before the fleet flew:\n{text}");
            }
            assert!(Instant::now() < deadline, "agents never joined:\n{text}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}
