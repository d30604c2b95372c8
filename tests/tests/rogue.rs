//! A rogue on the fleet's bus, over real processes: it listens to learn the mission
//! epoch and the senders' sequence numbers, then forges what a process on the bus can
//! (plans, mission status, clocks, telemetry, obstacle reports), replays a recorded
//! log of the same fleet onto the live one, and re-sends what it overheard. The live
//! mission must fly exactly the mission it flies undisturbed (the single-process
//! harness's), and every rejection shows, counted under its reason, in the report.
//!
//! Over plain zenoh the checks that hold without keys are exercised (fleet, sender
//! and topic, epoch, bounds, sequence numbers); over iceoryx2 with fleet keys, the
//! seal stops what has no tag of the fleet's key before anything else.

use agrifleet_tests::{
    OrchardFleet, agrifleet_bin, assert_same_mission_as_harness, free_port, run, scratch,
    wait_status,
};
use protocol::guard::SEQ_MAX_JUMP;
use protocol::msg::{
    Body, Envelope, FlightState, MissionPhase, MissionStatus, ObstacleMotion, ObstacleReport, Plan,
    PlanReason, Region, RowSpan, Stamper, Telemetry,
};
use protocol::topic::{self, FleetId, sender};
use protocol::transport::{Subscription, Transport};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn orchard() -> scenarios::Scenario {
    scenarios::find_shipped("02_small_orchard")
        .expect("shipped")
        .load()
        .expect("loads")
}

/// What the rogue overheard: the mission's epoch, each sender's highest sequence
/// number, and the last clock's bytes as sent.
#[derive(Default)]
struct Overheard {
    epoch: Option<u64>,
    seq: BTreeMap<String, u64>,
    clock: Option<(String, Vec<u8>)>,
    telemetry: Option<(String, Vec<u8>)>,
}

impl Overheard {
    fn listen(&mut self, sub: &Subscription) {
        while let Ok(Some(d)) = sub.try_recv() {
            let Ok(env) = protocol::codec::decode(&d.payload) else {
                continue;
            };
            let h = &env.header;
            if h.sender == sender::COORDINATOR && h.epoch != 0 {
                self.epoch.get_or_insert(h.epoch);
            }
            let top = self.seq.entry(h.sender.clone()).or_default();
            *top = (*top).max(h.seq);
            match &env.body {
                Body::Clock(_) => self.clock = Some((d.topic, d.payload)),
                Body::Telemetry(t) if t.uav == 1 => self.telemetry = Some((d.topic, d.payload)),
                _ => {}
            }
        }
    }
}

fn status(phase: MissionPhase) -> MissionStatus {
    MissionStatus {
        phase,
        summary: None,
    }
}

fn plan_for(uav: u32, route: Vec<[f64; 2]>) -> Plan {
    Plan {
        plan_version: u64::MAX,
        uav,
        field_version: u64::MAX,
        reason: PlanReason::Requested,
        critical_nodes: (0..route.len() as u32).collect(),
        route,
        region: Region::new(),
        length_m: 1.0,
        energy_j: 1.0,
    }
}

fn telemetry_of(uav: u32) -> Telemetry {
    Telemetry {
        uav,
        position: [1.0, 1.0],
        altitude_m: 3.0,
        velocity: [0.0, 0.0],
        heading_rad: 0.0,
        battery: 1.0,
        plan_version: 1,
        progress_m: 0.0,
        covered: Region::from_cells([[0, 0], [1, 0], [2, 0]]),
        state: FlightState::Done,
        min_clearance_m: 9.0,
        distance_m: 0.0,
        energy_j: 0.0,
        step: None,
    }
}

/// Publishes `env` (its header as given) on `topic`, sealed with `key` if any.
fn send(bus: &dyn Transport, topic: &str, env: &Envelope, key: Option<&protocol::auth::FleetKey>) {
    let mut bytes = protocol::codec::encode(env).expect("encodes");
    if let Some(k) = key {
        k.seal(&mut bytes);
    }
    let topic = topic::Topic::parse(topic).expect("a topic");
    // A rogue does not care whether anyone listens.
    let _ = bus.publish(&topic, &bytes);
}

/// `env` with its sequence number set to `seq`.
fn at(mut env: Envelope, seq: u64) -> Envelope {
    env.header.seq = seq;
    env
}

/// One round of forgeries a process on a plain bus can make, each caught by a
/// different check.
fn forge_plain(bus: &dyn Transport, fleet: &FleetId, heard: &Overheard) {
    let epoch = heard.epoch.expect("the epoch was overheard");
    let coord_top = heard.seq.get(sender::COORDINATOR).copied().unwrap_or(0);
    let uav1_top = heard.seq.get("uav-1").copied().unwrap_or(0);
    let stamp = |fleet: &FleetId, name: &str, body: Body| {
        Stamper::new(fleet, name)
            .expect("valid")
            .with_epoch(epoch)
            .stamp(1.0, body)
    };
    let plan0 = topic::plan(fleet, 0);
    let status_t = topic::status(fleet);
    let tel1 = topic::telemetry(fleet, 1);
    let tel2 = topic::telemetry(fleet, 2);
    // Another fleet's header on this fleet's topics.
    let other = FleetId::new("someone-else").expect("valid");
    for (t, body) in [
        (&plan0, Body::Plan(plan_for(0, vec![[1.0, 1.0]]))),
        (&tel1, Body::Telemetry(telemetry_of(1))),
    ] {
        send(
            bus,
            t.as_str(),
            &stamp(&other, sender::COORDINATOR, body),
            None,
        );
    }
    // Senders that may not send these, or not under this name.
    send(
        bus,
        plan0.as_str(),
        &stamp(fleet, "uav-1", Body::Plan(plan_for(0, vec![[1.0, 1.0]]))),
        None,
    );
    send(
        bus,
        status_t.as_str(),
        &stamp(
            fleet,
            "uav-1",
            Body::MissionStatus(status(MissionPhase::Completed)),
        ),
        None,
    );
    send(
        bus,
        tel2.as_str(),
        &stamp(fleet, "uav-1", Body::Telemetry(telemetry_of(2))),
        None,
    );
    // Bodies no mission of this field holds: a span to u32::MAX, a route far away.
    let huge = ObstacleReport {
        reporter: 1,
        added: Region::from_spans(vec![RowSpan {
            y: 2,
            x0: 0,
            x1: u32::MAX,
        }]),
        cleared: Region::new(),
        sensed_sim_s: 1.0,
        motion: ObstacleMotion::Static,
    };
    send(
        bus,
        topic::obstacles(fleet, 1).as_str(),
        &at(
            stamp(fleet, "uav-1", Body::ObstacleReport(huge)),
            uav1_top + 1,
        ),
        None,
    );
    send(
        bus,
        plan0.as_str(),
        &at(
            stamp(
                fleet,
                sender::COORDINATOR,
                Body::Plan(plan_for(0, vec![[1.0, 1.0], [1e12, 1.0]])),
            ),
            coord_top + 1,
        ),
        None,
    );
    // Sequence numbers that overflow or jump: a status that would end the mission,
    // a telemetry that would finish uav-1.
    // (A jump within SEQ_MAX_JUMP would be taken: without keys the bus trusts a
    // sender that knows the epoch.)
    for seq in [u64::MAX, coord_top.saturating_add(SEQ_MAX_JUMP << 8)] {
        send(
            bus,
            status_t.as_str(),
            &at(
                stamp(
                    fleet,
                    sender::COORDINATOR,
                    Body::MissionStatus(status(MissionPhase::Completed)),
                ),
                seq,
            ),
            None,
        );
    }
    send(
        bus,
        tel1.as_str(),
        &at(
            stamp(fleet, "uav-1", Body::Telemetry(telemetry_of(1))),
            u64::MAX,
        ),
        None,
    );
    // Bytes that are no message at all.
    for t in [&plan0, &tel1] {
        let _ = bus.publish(t, &vec![0xA5; 64 << 10]);
    }
    // What it overheard, sent again verbatim.
    for (t, bytes) in [&heard.clock, &heard.telemetry].into_iter().flatten() {
        let _ = bus.publish(&topic::Topic::parse(t).expect("a topic"), bytes);
    }
}

/// Listens on `sub` until the mission's first clock (so the epoch and the senders are
/// known), failing if `coordinator` exits first.
fn overhear_start(sub: &Subscription, coordinator: &mut Child, dir: &Path) -> Overheard {
    let mut heard = Overheard::default();
    let deadline = Instant::now() + Duration::from_secs(120);
    while heard.clock.is_none() || heard.telemetry.is_none() {
        heard.listen(sub);
        if let Ok(Some(s)) = coordinator.try_wait() {
            panic!(
                "the coordinator exited ({s}) before the rogue heard it:\n{}",
                std::fs::read_to_string(dir.join("coordinator.log")).unwrap_or_default()
            );
        }
        assert!(Instant::now() < deadline, "the rogue never heard the fleet");
        std::thread::sleep(Duration::from_millis(20));
    }
    heard
}

/// Forges with `forge` every 150 ms until `coordinator` exits; returns its status.
fn harass(
    sub: &Subscription,
    coordinator: &mut Child,
    heard: &mut Overheard,
    mut forge: impl FnMut(&Overheard),
) -> std::process::ExitStatus {
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        if let Ok(Some(s)) = coordinator.try_wait() {
            return s;
        }
        assert!(Instant::now() < deadline, "the mission did not end");
        heard.listen(sub);
        forge(heard);
        std::thread::sleep(Duration::from_millis(150));
    }
}

fn report(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("report.json")).expect("the report");
    serde_json::from_str(&text).expect("parses")
}

/// The count of `reason` in a drops object of the report.
fn count(drops: &serde_json::Value, reason: &str) -> u64 {
    drops[reason].as_u64().unwrap_or(0)
}

fn assert_counted(who: &str, drops: &serde_json::Value, reasons: &[&str]) {
    for r in reasons {
        assert!(
            count(drops, r) > 0,
            "{who} counted no {r} drop; it counted {drops}"
        );
    }
}

/// What the plain-bus rogue's forgeries and the replay make every receiver drop.
const PLAIN_REASONS: &[&str] = &[
    "foreign_fleet",
    "wrong_sender",
    "foreign_epoch",
    "invalid",
    "out_of_window",
    "undecodable",
    "repeated",
];

/// Flies an earlier mission of `fleet` in `dir` on an endpoint of its own, recording
/// `earlier.mcap` (the log a test replays), and returns a fresh endpoint for the live
/// one.
fn after_an_earlier_mission(dir: &Path, fleet: &str) -> String {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    OrchardFleet {
        dir,
        fleet,
        endpoint: &endpoint,
    }
    .fly_earlier("earlier.mcap", &[]);
    format!("tcp/127.0.0.1:{}", free_port())
}

#[test]
fn forgeries_and_a_replayed_log_change_nothing_over_plain_zenoh() {
    let dir = scratch("rogue-zenoh");
    let fleet_name = "rogue-zenoh";
    let fleet = FleetId::new(fleet_name).expect("valid");
    let scenario = orchard();

    // The live mission, at the scenario's pace, with the rogue on its router.
    let endpoint = after_an_earlier_mission(dir.path(), fleet_name);
    let f = OrchardFleet {
        dir: dir.path(),
        fleet: fleet_name,
        endpoint: &endpoint,
    };
    let mut coordinator = f.coordinator(&["--report", "report.json", "--log", "live.mcap"]);
    let mut agents: Vec<Child> = (0..3)
        .map(|u| f.agent(u, &format!("uav-{u}"), &[]))
        .collect();
    let mut o = protocol::transport::zenoh::ZenohOptions::client().connect(endpoint.clone());
    o.connect_timeout_ms = Some(30_000);
    let rogue = protocol::transport::open(&protocol::transport::TransportConfig::Zenoh(o))
        .expect("the rogue connects: the plain bus lets anyone in");
    let sub = rogue.subscribe(&topic::all(&fleet)).expect("subscribes");
    let mut heard = overhear_start(&sub, &mut coordinator, dir.path());
    let replay = f.replay("earlier.mcap", &["--delay", "0.2"]);
    let status = harass(&sub, &mut coordinator, &mut heard, |h| {
        forge_plain(rogue.as_ref(), &fleet, h)
    });
    let mut replay = replay;
    let _ = replay.kill();
    let _ = replay.wait();
    for a in &mut agents {
        let _ = wait_status(a, Duration::from_secs(30));
    }
    let read = |n: &str| f.read(n);
    assert!(
        status.success(),
        "the live mission failed:\n{}\nuav-0:\n{}",
        read("coordinator.log"),
        read("uav-0.log")
    );
    let (said, replayed) = (f.read("replay.out"), f.read("replay.log"));
    assert!(
        said.contains("replaying") && !replayed.contains("error"),
        "the replay did not run:\n{said}\n{replayed}"
    );

    assert_same_mission_as_harness(&dir.path().join("report.json"), &scenario);
    let r = report(dir.path());
    assert_counted("the coordinator", &r["dropped"], PLAIN_REASONS);
    let uav0 = &r["per_uav"][0]["dropped"];
    assert_counted("uav-0", uav0, PLAIN_REASONS);
    // inspect shows the same counts and sets the foreign messages of the log aside.
    let out = run(
        dir.path(),
        &["inspect", "live.mcap"],
        Duration::from_secs(120),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "inspect failed");
    assert!(
        text.contains("logged messages set aside") && text.contains("foreign_epoch"),
        "{text}"
    );
    assert!(
        text.contains("dropped      ") && text.contains("uav-0: "),
        "{text}"
    );
}

#[test]
fn unsealed_and_wrongly_sealed_messages_never_reach_a_keyed_fleet_on_iceoryx2() {
    let dir = scratch("rogue-iceoryx");
    let fleet_name = "rogue-ice";
    let fleet = FleetId::new(fleet_name).expect("valid");
    let o = run(
        dir.path(),
        &[
            "keys",
            "init",
            "--fleet",
            fleet_name,
            "--uavs",
            "3",
            "--host",
            "127.0.0.1",
            "--out",
            "keys",
        ],
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "keys init");
    let keyed = |name: &str, head: &[&str], tail: &[&str]| {
        Command::new(agrifleet_bin())
            .args(head)
            .args([
                "--scenario",
                "02_small_orchard",
                "--fleet",
                fleet_name,
                "--transport",
                "iceoryx2",
                "--keys",
                "keys",
            ])
            .args(tail)
            .current_dir(dir.path())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.path().join(format!("{name}.log"))).expect("log"))
            .spawn()
            .unwrap_or_else(|e| panic!("{name} starts: {e}"))
    };
    let mut coordinator = keyed(
        "coordinator",
        &["coordinator"],
        &["--report", "report.json", "--log", "live.mcap"],
    );
    let mut agents: Vec<Child> = (0..3)
        .map(|u| keyed(&format!("uav-{u}"), &["agent", "--id", &u.to_string()], &[]))
        .collect();
    let mut o = protocol::transport::iceoryx2::IceoryxOptions::for_fleet(&fleet);
    // The fleet's service limits, as `agrifleet` opens them for 16 UAVs or fewer.
    o.max_publishers = o.max_publishers.max(20);
    o.max_subscribers = o.max_subscribers.max(40);
    o.max_nodes = o.max_nodes.max(160);
    let rogue: Arc<dyn Transport> =
        protocol::transport::open(&protocol::transport::TransportConfig::Iceoryx2(o))
            .expect("the rogue opens the fleet's services: shared memory lets anyone in");
    let sub = rogue.subscribe(&topic::all(&fleet)).expect("subscribes");
    let mut heard = overhear_start(&sub, &mut coordinator, dir.path());
    let wrong_key = protocol::auth::FleetKey::from_bytes([7; protocol::auth::KEY_BYTES]);
    let status = harass(&sub, &mut coordinator, &mut heard, |h| {
        let epoch = h.epoch.expect("overheard");
        let next = |name: &str| h.seq.get(name).copied().unwrap_or(0) + 1;
        let stamp = |name: &str, seq: u64, body: Body| {
            at(
                Stamper::new(&fleet, name)
                    .expect("valid")
                    .with_epoch(epoch)
                    .stamp(1.0, body),
                seq,
            )
        };
        // What would pass every other check: the right epoch, the next sequence
        // numbers, the right senders and topics; only the seal is missing or wrong.
        let end = stamp(
            sender::COORDINATOR,
            next(sender::COORDINATOR),
            Body::MissionStatus(status(MissionPhase::Completed)),
        );
        let steer = stamp(
            sender::COORDINATOR,
            next(sender::COORDINATOR) + 1,
            Body::Plan(plan_for(0, vec![[1.0, 1.0], [2.0, 1.0]])),
        );
        let done = stamp("uav-1", next("uav-1"), Body::Telemetry(telemetry_of(1)));
        for key in [None, Some(&wrong_key)] {
            send(rogue.as_ref(), topic::status(&fleet).as_str(), &end, key);
            send(rogue.as_ref(), topic::plan(&fleet, 0).as_str(), &steer, key);
            send(
                rogue.as_ref(),
                topic::telemetry(&fleet, 1).as_str(),
                &done,
                key,
            );
        }
        // A sealed message overheard, sent again: the seal holds, the sequence not.
        for (t, bytes) in [&h.clock, &h.telemetry].into_iter().flatten() {
            let _ = rogue.publish(&topic::Topic::parse(t).expect("a topic"), bytes);
        }
    });
    for a in &mut agents {
        let _ = wait_status(a, Duration::from_secs(30));
    }
    let log = std::fs::read_to_string(dir.path().join("coordinator.log")).unwrap_or_default();
    assert!(status.success(), "the keyed mission failed:\n{log}");
    assert_same_mission_as_harness(&dir.path().join("report.json"), &orchard());
    let r = report(dir.path());
    assert_counted("the coordinator", &r["dropped"], &["bad_tag", "repeated"]);
    for u in 0..3 {
        assert_counted(
            &format!("uav-{u}"),
            &r["per_uav"][u]["dropped"],
            &["bad_tag", "repeated"],
        );
    }
}

/// The live coordinator of the replay tests: as fast as the fleet flies, with a
/// report, waiting long enough for agents started after a replay.
fn live_coordinator(f: &OrchardFleet) -> Child {
    f.coordinator(&[
        "--time-factor",
        "inf",
        "--report",
        "report.json",
        "--wait",
        "120",
    ])
}

/// Waits for the live mission's end (stopping `replay`, if one still runs, then) and
/// checks it is the undisturbed one.
fn finish_live(
    f: &OrchardFleet,
    coordinator: &mut Child,
    agents: &mut [Child],
    replay: Option<&mut Child>,
) {
    let status = wait_status(coordinator, Duration::from_secs(300)).expect("the mission ends");
    if let Some(r) = replay {
        let _ = r.kill();
        let _ = r.wait();
    }
    for a in agents.iter_mut() {
        let _ = wait_status(a, Duration::from_secs(30));
    }
    assert!(
        status.success(),
        "the live mission failed:\n{}\n{}",
        f.read("coordinator.log"),
        f.read("uav-0.log")
    );
    assert_same_mission_as_harness(&f.dir.join("report.json"), &orchard());
}

/// A log of an earlier mission replayed onto a fleet whose coordinator still waits for
/// its agents: the recorded hellos (sent before their agents heard that coordinator,
/// so of no epoch, or of the earlier one) admit no UAV. Only the live agents' hellos,
/// which name the live epoch, do, and the mission is the undisturbed one.
#[test]
fn a_log_replayed_before_the_start_admits_no_absent_uav() {
    let dir = scratch("rogue-hellos");
    let fleet_name = "rogue-hellos";
    let endpoint = after_an_earlier_mission(dir.path(), fleet_name);
    let f = OrchardFleet {
        dir: dir.path(),
        fleet: fleet_name,
        endpoint: &endpoint,
    };
    let mut coordinator = live_coordinator(&f);
    let mut replay = f.replay("earlier.mcap", &["--fast"]);
    let read = |n: &str| f.read(n);
    let status = wait_status(&mut replay, Duration::from_secs(120)).expect("the replay ends");
    assert!(
        status.success(),
        "the replay failed:\n{}",
        read("replay.log")
    );
    let coord = read("coordinator.log");
    assert!(
        !coord.contains("agent joined"),
        "a replayed hello admitted a UAV:\n{coord}"
    );
    let mut agents: Vec<Child> = (0..3)
        .map(|u| f.agent(u, &format!("uav-{u}"), &[]))
        .collect();
    finish_live(&f, &mut coordinator, &mut agents, None);
}

/// Agents that start while a log of an earlier mission of their fleet is replayed onto
/// the bus hear the replayed coordinator (its scenario, welcomes, plans and clocks)
/// before the live one answers: each takes the epoch of the live coordinator's
/// welcome to its own hello's nonce, drops the replay as another mission's, and the
/// mission is the undisturbed one. uav-2 starts without the scenario file and asks
/// the coordinator for it the same way.
#[test]
fn agents_started_during_a_replay_join_the_live_mission() {
    let dir = scratch("rogue-late-replay");
    let fleet_name = "rogue-late-replay";
    let endpoint = after_an_earlier_mission(dir.path(), fleet_name);
    let f = OrchardFleet {
        dir: dir.path(),
        fleet: fleet_name,
        endpoint: &endpoint,
    };
    let mut coordinator = live_coordinator(&f);
    // At the recorded pace the replay lasts as long as the earlier flight did; the
    // agents start two seconds into it.
    let mut replay = f.replay("earlier.mcap", &[]);
    std::thread::sleep(Duration::from_secs(2));
    assert!(
        matches!(replay.try_wait(), Ok(None)),
        "the replay ended before the agents started:\n{}",
        f.read("replay.log")
    );
    let mut agents: Vec<Child> = (0..2)
        .map(|u| f.agent(u, &format!("uav-{u}"), &[]))
        .collect();
    agents.push(f.spawn(
        "uav-2",
        &[
            "agent",
            "--id",
            "2",
            "--fleet",
            fleet_name,
            "--transport",
            "zenoh",
            "--mode",
            "client",
            "--connect",
            &endpoint,
            "--lease-ms",
            "1000",
        ],
    ));
    finish_live(&f, &mut coordinator, &mut agents, Some(&mut replay));
    assert!(
        f.read("replay.out").contains("replaying"),
        "the replay did not run:\n{}",
        f.read("replay.log")
    );
    let r = report(dir.path());
    for u in 0..3 {
        assert_counted(
            &format!("uav-{u}"),
            &r["per_uav"][u]["dropped"],
            &["foreign_epoch"],
        );
    }
}
