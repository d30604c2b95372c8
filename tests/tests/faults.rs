//! Faults with real processes over zenoh, one fleet at a time (they time leases).
//!
//! The coordinator lost for good, killed (SIGKILL) or frozen (SIGSTOP) mid-mission:
//! every agent holds, flies home on its own clock after `--failsafe-s`, lands at its
//! start and exits with status 3 within the failsafe, the lease, its flight home (at
//! the coordinator's pace) and 2 s of the signal; its own log shows each step, read
//! back from the MCAP file and through `agrifleet inspect`.
//!
//! The coordinator or an agent frozen past the lease and continued before the
//! failsafe: the fleet waits for it, repeats what it missed, and flies the very
//! mission it would have flown without the fault (the report equals the harness's).
//! An agent frozen past the coordinator's rejoin grace is given up, and re-admitted
//! when continued.
//!
//! The coordinator killed and started again with `--resume` its log: it rebuilds the
//! mission from the log, the holding agents send again what the log lacks, and the
//! fleet flies the very mission it would have flown without the fault.

use agrifleet_tests::{
    OrchardFleet, all_finish, assert_only_lost_by, assert_same_mission_as_harness, free_port,
    read_report, reports_not_applied, run, scratch, wait_status,
};
use protocol::log::LogReader;
use protocol::msg::{Body, FlightState, Telemetry};
use std::path::Path;
use std::process::{Child, Command};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The lease every process of [`OrchardFleet`] takes.
const LEASE_MS: u64 = 1000;
const FAILSAFE_S: u64 = 2;
const UAVS: u32 = 3;
const TIME_FACTOR: f64 = 20.0;

/// One fleet at a time: fleets in parallel on a small machine would stretch the
/// timings the tests check.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The shipped orchard's coordinator (a zenoh router, time factor 20, with a report)
/// and its three agents (clients, each with its own log), started in `dir`; returns
/// once they fly.
fn start_fleet(dir: &Path, fleet: &str) -> (Child, Vec<Child>) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let f = OrchardFleet {
        dir,
        fleet,
        endpoint: &endpoint,
    };
    let time_factor = TIME_FACTOR.to_string();
    let mut coordinator = f.coordinator(&[
        "--time-factor",
        &time_factor,
        "--log",
        "fleet.mcap",
        "--report",
        "report.json",
    ]);
    let failsafe = FAILSAFE_S.to_string();
    let agents = (0..UAVS)
        .map(|id| {
            let log = format!("uav-{id}.mcap");
            f.agent(
                id,
                &format!("uav-{id}"),
                &["--failsafe-s", &failsafe, "--log", &log],
            )
        })
        .collect();
    // Flying: every agent joined, then a few seconds (about 60 simulated) more.
    f.wait_joined(&mut coordinator, UAVS as usize);
    std::thread::sleep(Duration::from_secs(3));
    (coordinator, agents)
}

/// The report in `dir` is of a completed mission with full coverage and no collision,
/// and it is the mission flown without the fault (the harness's).
fn assert_completed_undisturbed(dir: &Path) {
    let report = read_report(&dir.join("report.json"));
    assert_eq!(report.outcome, "completed", "{:?}", report.failure);
    assert!((report.coverage_fraction - 1.0).abs() < 1e-12);
    assert_eq!(report.collisions, 0);
    let scenario = scenarios::find_shipped("02_small_orchard")
        .expect("shipped")
        .load()
        .expect("loads");
    assert_same_mission_as_harness(&dir.join("report.json"), &scenario);
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill runs")
        .success();
    assert!(ok, "kill {sig} {}", child.id());
}

/// The agent's telemetry from its own log, in order, with its simulated times.
fn telemetry(path: &Path) -> Vec<(f64, Telemetry)> {
    let reader = LogReader::open(path).expect("the agent's log opens");
    assert!(reader.is_complete(), "{} is complete", path.display());
    reader
        .messages()
        .expect("messages")
        .filter_map(|m| {
            let env = m.expect("a message").envelope;
            match env.body {
                Body::Telemetry(t) => Some((env.header.sim_time_s, t)),
                _ => None,
            }
        })
        .collect()
}

fn lost_for_good(sig: &str, name: &str) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = scratch(name);
    let fleet = format!("{name}-{}", std::process::id());
    let (mut coordinator, mut agents) = start_fleet(dir.path(), &fleet);
    let lost = Instant::now();
    signal(&coordinator, sig);
    // Detection, the hold, the flight home at the coordinator's pace, and 2 s.
    let bound = |home_s: f64| {
        Duration::from_secs(FAILSAFE_S)
            + Duration::from_millis(LEASE_MS)
            + Duration::from_secs_f64(home_s / TIME_FACTOR)
            + Duration::from_secs(2)
    };
    let mut exits = Vec::new();
    for a in &mut agents {
        let status = wait_status(a, Duration::from_secs(60));
        exits.push((status, lost.elapsed()));
    }
    let _ = coordinator.kill();
    let _ = coordinator.wait();
    let scenario = scenarios::find_shipped("02_small_orchard")
        .expect("shipped")
        .load()
        .expect("loads");
    for (id, (status, after)) in exits.into_iter().enumerate() {
        let text =
            std::fs::read_to_string(dir.path().join(format!("uav-{id}.log"))).unwrap_or_default();
        let status = status.unwrap_or_else(|| panic!("uav-{id} did not exit by itself:\n{text}"));
        assert_eq!(status.code(), Some(3), "uav-{id}: {status}\n{text}");
        assert!(text.contains("coordinator lost: holding"), "{text}");
        let log = dir.path().join(format!("uav-{id}.mcap"));
        let ts = telemetry(&log);
        let states: Vec<FlightState> = ts.iter().map(|(_, t)| t.state).collect();
        let holding = states.iter().position(|s| *s == FlightState::Holding);
        let returning = states.iter().position(|s| *s == FlightState::Returning);
        let (Some(holding), Some(returning)) = (holding, returning) else {
            panic!("uav-{id} holds, then returns: {states:?}");
        };
        assert!(holding < returning, "uav-{id}: {states:?}");
        let (landed_s, last) = ts.last().expect("a last telemetry");
        let home_s = landed_s - ts[returning].0;
        eprintln!("uav-{id}: exited {after:?} after the {sig}; flew home {home_s:.2} s simulated");
        assert!(
            after <= bound(home_s),
            "uav-{id} exited {after:?} after the {sig}, more than {:?}",
            bound(home_s)
        );
        assert_eq!(last.state, FlightState::Landed, "uav-{id}");
        let step = last
            .step
            .as_ref()
            .expect("the last telemetry closes the flight");
        assert!(step.last && step.collisions == 0, "uav-{id}: {step:?}");
        let start = scenario.fleet().starts[id];
        let off = (last.position[0] - start.x).hypot(last.position[1] - start.y);
        assert!(
            off <= scenario.field().cell_size_m,
            "uav-{id} landed {off:.2} m from its start"
        );
        // What a user reads.
        let out = run(
            dir.path(),
            &["inspect", &format!("uav-{id}.mcap")],
            Duration::from_secs(60),
        );
        let shown = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "inspect: {shown}");
        assert!(
            shown.contains("failsafe (the coordinator was lost)"),
            "{shown}"
        );
        for step in ["Holding", "Returning", "Landed"] {
            assert!(
                shown.lines().any(|l| l.contains(&format!("uav-{id}"))
                    && l.contains(step)
                    && l.contains("from its start")),
                "inspect shows uav-{id} {step}:\n{shown}"
            );
        }
    }
    // The coordinator's own log, cut by the signal, made whole.
    let out = run(
        dir.path(),
        &["recover", "fleet.mcap", "--out", "whole.mcap"],
        Duration::from_secs(60),
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "recover: {said}");
    let whole = LogReader::open(dir.path().join("whole.mcap")).expect("the recovered log opens");
    assert!(whole.is_complete(), "{said}");
    let clocks = whole
        .messages()
        .expect("messages")
        .filter(|m| {
            m.as_ref()
                .is_ok_and(|m| matches!(m.envelope.body, Body::Clock(_)))
        })
        .count();
    assert!(
        clocks > 0,
        "the recovered log holds the ticks flown: {said}"
    );
}

#[test]
fn agents_fail_safe_when_the_coordinator_is_killed() {
    lost_for_good("-KILL", "coordinator-killed");
}

#[test]
fn agents_fail_safe_when_the_coordinator_freezes() {
    lost_for_good("-STOP", "coordinator-frozen");
}

/// Freezes the coordinator (`None`) or one agent for 1.5 s (past the 1 s lease, well
/// within the 2 s failsafe and rejoin grace), continues it and checks the mission.
fn frozen_and_continued(agent: Option<usize>, name: &str) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = scratch(name);
    let fleet = format!("{name}-{}", std::process::id());
    let (mut coordinator, mut agents) = start_fleet(dir.path(), &fleet);
    let frozen = match agent {
        Some(i) => &agents[i],
        None => &coordinator,
    };
    signal(frozen, "-STOP");
    std::thread::sleep(Duration::from_millis(1500));
    signal(frozen, "-CONT");
    let coord_log = all_finish(
        dir.path(),
        &mut coordinator,
        &mut agents,
        Duration::from_secs(300),
    );
    let read = |n: &str| std::fs::read_to_string(dir.path().join(n)).unwrap_or_default();
    assert!(coord_log.contains("agent back"), "{coord_log}");
    assert!(
        !coord_log.contains("agent vanished"),
        "no agent was given up:\n{coord_log}"
    );
    assert!(
        (0..UAVS).any(|i| read(&format!("uav-{i}.log")).contains("coordinator back: resuming")),
        "some agent held and resumed"
    );
    assert_completed_undisturbed(dir.path());
    let (named, missing) = reports_not_applied(dir.path(), "fleet.mcap");
    assert!(named > 0, "the orchard's reports reach the barriers");
    assert!(
        missing.is_empty(),
        "every report applied by every peer: {missing:?}"
    );
}

#[test]
fn a_frozen_coordinator_continued_in_time_finishes_the_same_mission() {
    frozen_and_continued(None, "coord-frozen-cont");
}

#[test]
fn a_frozen_agent_continued_in_time_finishes_the_same_mission() {
    frozen_and_continued(Some(1), "agent-frozen-cont");
}

/// uav-1 frozen for 4.5 s: past the lease and the coordinator's 2 s rejoin grace, so
/// it is given up and its cells go to the others. Continued, it finds the fleet
/// flying on without it, holds and asks to rejoin; re-admitted, it takes back its
/// uncovered cells and the mission completes with all three.
#[test]
fn an_agent_frozen_past_the_grace_is_readmitted_when_continued() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let name = "agent-frozen-readmit";
    let dir = scratch(name);
    let fleet = format!("{name}-{}", std::process::id());
    let (mut coordinator, mut agents) = start_fleet(dir.path(), &fleet);
    signal(&agents[1], "-STOP");
    std::thread::sleep(Duration::from_millis(4500));
    signal(&agents[1], "-CONT");
    let coord_log = all_finish(
        dir.path(),
        &mut coordinator,
        &mut agents,
        Duration::from_secs(300),
    );
    let read = |n: &str| std::fs::read_to_string(dir.path().join(n)).unwrap_or_default();
    for said in [
        "agent vanished",
        "an agent asks to rejoin",
        "a re-admitted UAV takes back its uncovered cells",
    ] {
        assert!(coord_log.contains(said), "{said}:\n{coord_log}");
    }
    let uav1 = read("uav-1.log");
    assert!(
        uav1.contains("re-admitted: going on from where the fleet knew this UAV"),
        "{uav1}"
    );
    let report = read_report(&dir.path().join("report.json"));
    assert_eq!(report.outcome, "completed", "{:?}", report.failure);
    assert!((report.coverage_fraction - 1.0).abs() < 1e-12);
    assert_eq!(report.collisions, 0);
    assert!(
        report.per_uav.iter().all(|u| !u.lost),
        "{:?}",
        report.per_uav
    );
    // What the tick uav-1 was frozen in named never reached it; nothing else is lost.
    assert_only_lost_by(dir.path(), "fleet.mcap", 1);
}

/// Kills the coordinator `after` flying began, starts a new one with `--resume` its
/// log on the same endpoint, and checks the fleet flies the undisturbed mission.
fn killed_and_resumed(after: Duration, name: &str) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = scratch(name);
    let fleet = format!("{name}-{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let f = OrchardFleet {
        dir: dir.path(),
        fleet: &fleet,
        endpoint: &endpoint,
    };
    let time_factor = TIME_FACTOR.to_string();
    let mut first = f.coordinator(&["--time-factor", &time_factor, "--log", "fleet.mcap"]);
    // Long enough to restart the coordinator by hand.
    let mut agents: Vec<Child> = (0..UAVS)
        .map(|id| f.agent(id, &format!("uav-{id}"), &["--failsafe-s", "30"]))
        .collect();
    f.wait_joined(&mut first, UAVS as usize);
    std::thread::sleep(after);
    signal(&first, "-KILL");
    let _ = first.wait();
    let read = |n: &str| std::fs::read_to_string(dir.path().join(n)).unwrap_or_default();
    let first_log = read("coordinator.log");
    std::fs::write(dir.path().join("first-coordinator.log"), &first_log).expect("kept");
    assert!(
        !first_log.contains("mission over"),
        "the kill came after the end:\n{first_log}"
    );
    let mut resumed = f.coordinator(&[
        "--time-factor",
        &time_factor,
        "--resume",
        "fleet.mcap",
        "--log",
        "resumed.mcap",
        "--report",
        "report.json",
    ]);
    let status = wait_status(&mut resumed, Duration::from_secs(300));
    let coord_log = read("coordinator.log");
    let status =
        status.unwrap_or_else(|| panic!("the resumed coordinator did not finish:\n{coord_log}"));
    for (i, a) in agents.iter_mut().enumerate() {
        let s = wait_status(a, Duration::from_secs(30));
        assert!(
            s.is_some_and(|s| s.success()),
            "uav-{i}: {s:?}\n{}",
            read(&format!("uav-{i}.log"))
        );
    }
    assert!(status.success(), "{coord_log}");
    assert!(
        coord_log.contains("mission rebuilt from the log; resuming"),
        "{coord_log}"
    );
    for i in 0..UAVS {
        let said = read(&format!("uav-{i}.log"));
        assert!(
            said.contains("coordinator back: resuming"),
            "uav-{i}:\n{said}"
        );
    }
    assert_completed_undisturbed(dir.path());
}

#[test]
fn a_killed_coordinator_resumed_from_its_log_finishes_the_same_mission() {
    killed_and_resumed(Duration::from_millis(500), "coord-resume-early");
    killed_and_resumed(Duration::from_secs(4), "coord-resume-late");
}
