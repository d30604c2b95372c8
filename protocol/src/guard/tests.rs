use super::*;
use crate::auth::KEY_BYTES;
use crate::codec;
use crate::msg::{
    AgentHello, Coverage, FreeGround, MissionPhase, MissionStatus, MissionSummary, Plan,
    PlanReason, RowSpan, Stamper, Telemetry, Welcome,
};

const EPOCH: u64 = 0x5eed_f00d;

/// The nonce of the agent process under test.
const NONCE: u64 = 0x0dd_ba11;

fn fleet() -> FleetId {
    FleetId::new("g").expect("valid")
}

fn bounds() -> Bounds {
    Bounds {
        width: 100,
        height: 50,
        cell_size_m: 1.0,
        uavs: 3,
    }
}

fn plan(uav: UavId, version: u64) -> Plan {
    Plan {
        plan_version: version,
        uav,
        field_version: 1,
        reason: PlanReason::Initial,
        route: vec![[1.0, 1.0], [20.0, 1.0]],
        critical_nodes: vec![0, 1],
        region: Region::from_cells([[1, 1], [2, 1]]),
        length_m: 19.0,
        energy_j: 100.0,
    }
}

fn telemetry(uav: UavId) -> Telemetry {
    Telemetry {
        uav,
        covered: Region::new(),
        ..crate::msg::tests::telemetry()
    }
}

fn wire(env: &Envelope, key: Option<&FleetKey>) -> (String, Vec<u8>) {
    let mut bytes = codec::encode(env).expect("encodes");
    if let Some(k) = key {
        k.seal(&mut bytes);
    }
    (env.topic().expect("topic").as_str().to_owned(), bytes)
}

fn coordinator() -> Stamper {
    Stamper::new(&fleet(), sender::COORDINATOR)
        .expect("valid")
        .with_epoch(EPOCH)
}

fn uav(u: UavId) -> Stamper {
    Stamper::new(&fleet(), &sender::uav(u))
        .expect("valid")
        .with_epoch(EPOCH)
}

/// The welcome of coordinator `c` to agent `uav`'s hello of [`NONCE`].
fn welcome(c: &mut Stamper, uav: UavId) -> Envelope {
    c.stamp(0.0, Welcome::to(uav, NONCE))
}

/// The guard of agent `me` before its welcome.
fn unwelcomed_guard(me: UavId) -> Guard {
    Guard::new(
        &fleet(),
        &sender::uav(me),
        Some(bounds()),
        None,
        EpochRule::FromWelcome { nonce: NONCE },
    )
}

/// The guard of agent `me`, welcomed by the coordinator `c` (whose sequence number
/// moved on by one).
fn agent_guard(me: UavId, c: &mut Stamper) -> Guard {
    let mut g = unwelcomed_guard(me);
    let w = welcome(c, me);
    assert_eq!(verdict(&mut g, &w), Ok(Some(w.clone())));
    g
}

fn verdict(g: &mut Guard, env: &Envelope) -> Result<Option<Envelope>, DropReason> {
    let (topic, bytes) = wire(env, None);
    g.check(&topic, &bytes).map_err(|(r, _)| r)
}

/// A coordinator of another mission (a replayed log).
fn old_coordinator() -> Stamper {
    Stamper::new(&fleet(), sender::COORDINATOR)
        .expect("valid")
        .with_epoch(EPOCH + 1)
}

#[test]
fn an_agent_takes_the_epoch_of_the_welcome_to_its_nonce_and_then_only_it() {
    let mut g = unwelcomed_guard(0);
    let mut c = coordinator();
    let mut old = old_coordinator();
    let status = MissionStatus {
        phase: MissionPhase::Completed,
        summary: None,
    };
    // Before the welcome: a replayed welcome to another process, its plan and status,
    // and the live coordinator's first plan are all kept, none taken.
    let replayed_welcome = old.stamp(0.0, Welcome::to(0, 7));
    let replayed_plan = old.stamp(0.0, plan(0, 9));
    let replayed_status = old.stamp(0.0, status.clone());
    let live_plan = c.stamp(0.0, plan(0, 1));
    for env in [
        &replayed_welcome,
        &replayed_plan,
        &replayed_status,
        &live_plan,
    ] {
        assert_eq!(verdict(&mut g, env), Ok(None));
    }
    assert_eq!(g.epoch(), None);
    assert!(g.take_pending().is_empty(), "kept until the epoch is known");
    // A replayed welcome that repeats this nonce but comes from no live coordinator
    // would need the live process's nonce, drawn at random; the live one names it.
    let w = welcome(&mut c, 0);
    assert_eq!(verdict(&mut g, &w), Ok(Some(w.clone())));
    assert_eq!(g.epoch(), Some(EPOCH));
    // What was kept is checked now, in arrival order: only the live plan passes.
    let kept = g.take_pending();
    assert_eq!(kept.len(), 4);
    let verdicts: Vec<_> = kept
        .iter()
        .map(|(t, b)| g.check(t, b).map_err(|(r, _)| r).map(|e| e.is_some()))
        .collect();
    assert_eq!(
        verdicts,
        [
            Err(DropReason::ForeignEpoch),
            Err(DropReason::ForeignEpoch),
            Err(DropReason::ForeignEpoch),
            Ok(true)
        ]
    );
    assert!(g.take_pending().is_empty());
    let replayed = old.stamp(0.0, status);
    assert_eq!(verdict(&mut g, &replayed), Err(DropReason::ForeignEpoch));
    let next = c.stamp(1.0, plan(0, 2));
    assert!(matches!(verdict(&mut g, &next), Ok(Some(_))));
}

#[test]
fn a_welcome_to_another_nonce_or_of_no_epoch_names_no_epoch() {
    let mut g = unwelcomed_guard(1);
    let mut c = coordinator();
    let other = c.stamp(0.0, Welcome::to(1, NONCE + 1));
    assert_eq!(verdict(&mut g, &other), Ok(None));
    let mut none = Stamper::new(&fleet(), sender::COORDINATOR).expect("valid");
    let unstamped = welcome(&mut none, 1);
    assert_eq!(verdict(&mut g, &unstamped), Err(DropReason::ForeignEpoch));
    // Another UAV's welcome on this UAV's topic is a wrong sender, whatever its nonce.
    let misplaced = welcome(&mut c, 2);
    let (_, bytes) = wire(&misplaced, None);
    assert_eq!(
        g.check("agrifleet/g/welcome/uav-1", &bytes)
            .map_err(|(r, _)| r),
        Err(DropReason::WrongSender)
    );
    assert_eq!(g.epoch(), None);
}

#[test]
fn a_flood_before_the_welcome_keeps_the_newest_and_counts_the_rest() {
    let mut g = unwelcomed_guard(0);
    let mut old = old_coordinator();
    let flood = PENDING_MAX + 10;
    for v in 0..flood {
        let (topic, bytes) = wire(&old.stamp(0.0, plan(0, v as u64 + 1)), None);
        let admitted = g.admit(&topic, &bytes);
        assert!(admitted.is_none());
    }
    let want: Drops = [(DropReason::Unverified, 10)].into();
    assert_eq!(g.drops(), &want);
    let mut c = coordinator();
    let live = c.stamp(0.0, plan(0, 1));
    let (topic, bytes) = wire(&live, None);
    assert!(g.admit(&topic, &bytes).is_none(), "the newest is kept");
    let (topic, bytes) = wire(&welcome(&mut c, 0), None);
    assert!(g.admit(&topic, &bytes).is_some());
    let kept = g.take_pending();
    assert_eq!(kept.len(), PENDING_MAX);
    let passed: Vec<Envelope> = kept.iter().filter_map(|(t, b)| g.admit(t, b)).collect();
    assert_eq!(passed, [live]);
    let want: Drops = [
        (DropReason::Unverified, 11),
        (DropReason::ForeignEpoch, PENDING_MAX as u64 - 1),
    ]
    .into();
    assert_eq!(g.drops(), &want);
}

#[test]
fn the_coordinator_takes_hellos_before_the_epoch_and_nothing_else_without_it() {
    let mut g = Guard::new(
        &fleet(),
        sender::COORDINATOR,
        Some(bounds()),
        None,
        EpochRule::Own(EPOCH),
    );
    let mut fresh = Stamper::new(&fleet(), "uav-1").expect("valid");
    let hello = fresh.stamp(
        0.0,
        AgentHello {
            uav: 1,
            pid: 1,
            host: "h".into(),
            software_version: "v".into(),
            position: None,
            nonce: NONCE,
        },
    );
    assert!(matches!(verdict(&mut g, &hello), Ok(Some(_))));
    let t = fresh.stamp(0.0, telemetry(1));
    assert_eq!(verdict(&mut g, &t), Err(DropReason::ForeignEpoch));
    fresh.set_epoch(EPOCH);
    let t = fresh.stamp(0.0, telemetry(1));
    assert!(matches!(verdict(&mut g, &t), Ok(Some(_))));
}

/// Hellos of no epoch, recorded in another mission's log and replayed, take no
/// sequence number: the live agent's own, from 0 again, still pass.
#[test]
fn hellos_of_no_epoch_leave_the_senders_sequence_numbers_free() {
    let mut g = Guard::new(
        &fleet(),
        sender::COORDINATOR,
        Some(bounds()),
        None,
        EpochRule::Own(EPOCH),
    );
    let hello = AgentHello {
        uav: 1,
        pid: 1,
        host: "h".into(),
        software_version: "v".into(),
        position: None,
        nonce: NONCE,
    };
    let mut recorded = Stamper::new(&fleet(), "uav-1").expect("valid");
    for _ in 0..50 {
        let h = recorded.stamp(0.0, hello.clone());
        assert!(matches!(verdict(&mut g, &h), Ok(Some(_))));
    }
    let mut live = Stamper::new(&fleet(), "uav-1").expect("valid");
    live.set_epoch(EPOCH);
    let h = live.stamp(0.0, hello);
    assert!(matches!(verdict(&mut g, &h), Ok(Some(_))));
    let t = live.stamp(0.0, telemetry(1));
    assert!(matches!(verdict(&mut g, &t), Ok(Some(_))));
}

#[test]
fn header_fleet_sender_and_body_ids_must_match_the_topic() {
    let mut c = coordinator();
    let mut g = agent_guard(0, &mut c);
    verdict(&mut g, &c.stamp(0.0, plan(0, 1))).expect("first plan");

    // Another fleet's header on our fleet's topic.
    let mut foreign = Stamper::new(&FleetId::new("other").expect("valid"), sender::COORDINATOR)
        .expect("valid")
        .with_epoch(EPOCH);
    let env = foreign.stamp(0.0, plan(0, 5));
    let (_, bytes) = wire(&env, None);
    let ours = crate::topic::plan(&fleet(), 0);
    assert_eq!(
        g.check(ours.as_str(), &bytes).map_err(|(r, _)| r),
        Err(DropReason::ForeignFleet)
    );

    // A UAV may not send a plan, nor telemetry in another UAV's name.
    let mut u1 = uav(1);
    assert_eq!(
        verdict(&mut g, &u1.stamp(0.0, plan(0, 7))),
        Err(DropReason::WrongSender)
    );
    assert_eq!(
        verdict(&mut g, &u1.stamp(0.0, telemetry(2))),
        Err(DropReason::WrongSender)
    );
    // Nor a UAV outside the fleet.
    assert_eq!(
        verdict(&mut g, &uav(7).stamp(0.0, telemetry(7))),
        Err(DropReason::WrongSender)
    );
    // A right message on the wrong topic.
    let env = c.stamp(0.0, plan(1, 2));
    let (_, bytes) = wire(&env, None);
    assert_eq!(
        g.check(ours.as_str(), &bytes).map_err(|(r, _)| r),
        Err(DropReason::WrongSender)
    );
    // Its own messages come back uncounted.
    let mine = uav(0).stamp(0.0, telemetry(0));
    assert_eq!(verdict(&mut g, &mine), Ok(None));
    assert!(g.drops().is_empty(), "check() counts nothing");
}

#[test]
fn bodies_outside_the_mission_are_invalid() {
    let mut c = coordinator();
    let mut g = agent_guard(0, &mut c);
    let mut huge = plan(0, 1);
    huge.region = Region::from_spans(vec![RowSpan {
        y: 3,
        x0: 0,
        x1: u32::MAX,
    }]);
    assert_eq!(
        verdict(&mut g, &c.stamp(0.0, huge)),
        Err(DropReason::Invalid)
    );
    let mut far = plan(0, 1);
    far.route.push([1e9, 0.0]);
    assert_eq!(
        verdict(&mut g, &c.stamp(0.0, far)),
        Err(DropReason::Invalid)
    );
    let mut long = plan(0, 1);
    long.route = vec![[1.0, 1.0]; 4 * 100 * 50 + 1025];
    long.critical_nodes = vec![0];
    assert_eq!(
        verdict(&mut g, &c.stamp(0.0, long)),
        Err(DropReason::Invalid)
    );
    let mut bad_node = plan(0, 1);
    bad_node.critical_nodes = vec![0, 9];
    assert_eq!(
        verdict(&mut g, &c.stamp(0.0, bad_node)),
        Err(DropReason::Invalid)
    );
    let mut nan = telemetry(1);
    nan.position = [f64::NAN, 0.0];
    assert_eq!(
        verdict(&mut g, &uav(1).stamp(0.0, nan)),
        Err(DropReason::Invalid)
    );
    assert_eq!(
        verdict(&mut g, &c.stamp(f64::INFINITY, plan(0, 1))),
        Err(DropReason::Invalid)
    );
    let mut fresh = unwelcomed_guard(0);
    let bad_welcome = c.stamp(f64::INFINITY, Welcome::to(0, NONCE));
    assert_eq!(verdict(&mut fresh, &bad_welcome), Err(DropReason::Invalid));
    assert!(fresh.epoch().is_none(), "an invalid welcome names no epoch");
}

/// A coverage message of the 100 x 50 grid of [`bounds`].
fn coverage(covered: u64, total: u64, free_covered: u64, free: u64) -> Coverage {
    Coverage {
        covered_cells: covered,
        total_cells: total,
        free_ground: FreeGround {
            free_cells: free,
            covered_cells: free_covered,
        },
        per_uav: Vec::new(),
    }
}

fn summary(coverage_fraction: f64, coverage_fraction_of_free: f64) -> MissionStatus {
    MissionStatus {
        phase: MissionPhase::Completed,
        summary: Some(MissionSummary {
            coverage_fraction,
            coverage_fraction_of_free,
            collisions: 0,
            min_clearance_m: 1.0,
            max_turn_rad: 0.2,
            per_uav: Vec::new(),
            replans: 0,
            obstacle_reports: 0,
            messages_published: 9,
            sim_duration_s: 10.0,
            wall_s: 1.0,
            dropped: Drops::new(),
        }),
    }
}

#[test]
fn coverage_counts_and_fractions_must_fit_the_field() {
    let mut c = coordinator();
    let mut g = agent_guard(0, &mut c);
    let mut verdict_of = |b: Body| verdict(&mut g, &c.stamp(1.0, b)).map(|e| e.is_some());
    // 4990 free cells of the 5000, 4200 of them seen; 4000 reachable, 3990 covered.
    assert_eq!(
        verdict_of(coverage(3990, 4000, 4200, 4990).into()),
        Ok(true)
    );
    assert_eq!(
        verdict_of(coverage(5000, 5000, 5000, 5000).into()),
        Ok(true)
    );
    for (what, bad) in [
        ("covered > total", coverage(4001, 4000, 4200, 4990)),
        (
            "free ground covered > free",
            coverage(3990, 4000, 4991, 4990),
        ),
        ("more free cells than the grid", coverage(0, 0, 0, 5001)),
        ("more cells to cover than the grid", coverage(0, 5001, 0, 0)),
    ] {
        assert_eq!(
            verdict_of(bad.into()),
            Err(DropReason::Invalid),
            "{what} is admitted"
        );
    }
    assert_eq!(verdict_of(summary(1.0, 0.97).into()), Ok(true));
    for (a, b) in [
        (1.0, f64::NAN),
        (1.0, 1.5),
        (-0.1, 0.9),
        (f64::INFINITY, 1.0),
    ] {
        assert_eq!(
            verdict_of(summary(a, b).into()),
            Err(DropReason::Invalid),
            "a summary of coverage {a} and {b} of the free ground is admitted"
        );
    }
}

#[test]
fn sequence_numbers_are_taken_once_within_the_window() {
    let mut c = coordinator();
    let mut g = agent_guard(0, &mut c);
    let first = c.stamp(0.0, plan(0, 1));
    verdict(&mut g, &first).expect("first");
    assert_eq!(verdict(&mut g, &first), Err(DropReason::Repeated));
    // Messages of other topics may overtake each other: 3 before 2 is fine.
    let m2 = c.stamp(0.0, plan(0, 2));
    let m3 = c.stamp(0.0, plan(0, 3));
    assert!(matches!(verdict(&mut g, &m3), Ok(Some(_))));
    assert!(matches!(verdict(&mut g, &m2), Ok(Some(_))));
    assert_eq!(verdict(&mut g, &m2), Err(DropReason::Repeated));
    let mut at = |seq: u64| {
        let mut e = c.stamp(0.0, plan(0, 4));
        e.header.seq = seq;
        verdict(&mut g, &e)
    };
    assert_eq!(at(u64::MAX), Err(DropReason::OutOfWindow));
    assert_eq!(at(3 + SEQ_MAX_JUMP + 1), Err(DropReason::OutOfWindow));
    assert!(matches!(at(3 + SEQ_WINDOW + 10), Ok(Some(_))));
    assert_eq!(at(3), Err(DropReason::OutOfWindow), "behind the window");
    assert!(
        matches!(at(3 + 20), Ok(Some(_))),
        "inside the window, not seen"
    );
    assert_eq!(at(3 + 20), Err(DropReason::Repeated));
}

#[test]
fn a_window_forgets_exactly_what_it_moves_past() {
    let mut w = SeqWindow::new(5);
    for s in [6, 8, 9] {
        w.check(s).expect("ahead");
        w.take(s);
    }
    assert_eq!(w.check(7), Ok(()));
    assert_eq!(w.check(8), Err(DropReason::Repeated));
    w.take(9 + SEQ_WINDOW - 1);
    assert_eq!(w.check(9), Err(DropReason::Repeated), "still inside");
    assert_eq!(w.check(10), Ok(()), "cleared when the window moved");
    assert_eq!(w.check(8), Err(DropReason::OutOfWindow));
}

#[test]
fn a_sealing_fleet_drops_what_its_key_did_not_seal_before_parsing_it() {
    let key = FleetKey::from_bytes([3; KEY_BYTES]);
    let other = FleetKey::from_bytes([4; KEY_BYTES]);
    let mut g = Guard::new(
        &fleet(),
        "uav-0",
        Some(bounds()),
        Some(key.clone()),
        EpochRule::FromWelcome { nonce: NONCE },
    );
    let mut c = coordinator();
    let (topic, bytes) = wire(&welcome(&mut c, 0), Some(&key));
    assert!(matches!(g.check(&topic, &bytes), Ok(Some(_))));
    let env = c.stamp(0.0, plan(0, 1));
    for bad in [None, Some(&other)] {
        let (topic, bytes) = wire(&env, bad);
        assert_eq!(
            g.check(&topic, &bytes).map_err(|(r, _)| r),
            Err(DropReason::BadTag)
        );
    }
    assert_eq!(
        g.check("agrifleet/g/plan/uav-0", &[0xff; 40])
            .map_err(|(r, _)| r),
        Err(DropReason::BadTag)
    );
    let (topic, bytes) = wire(&env, Some(&key));
    assert_eq!(g.check(&topic, &bytes).ok(), Some(Some(env.clone())));
    // A reader without the key still decodes a sealed message.
    assert_eq!(codec::decode(&bytes).ok(), Some(env));
}

#[test]
fn drops_are_counted_by_reason() {
    let mut c = coordinator();
    let mut g = agent_guard(0, &mut c);
    let env = c.stamp(0.0, plan(0, 1));
    let (topic, bytes) = wire(&env, None);
    assert!(g.admit(&topic, &bytes).is_some());
    assert!(g.admit(&topic, &bytes).is_none());
    assert!(g.admit(&topic, &bytes).is_none());
    assert!(g.admit(&topic, b"garbage").is_none());
    let want: Drops = [(DropReason::Undecodable, 1), (DropReason::Repeated, 2)].into();
    assert_eq!(g.drops(), &want);
    assert_eq!(total(g.drops()), 3);
    assert_eq!(describe(g.drops()), "undecodable 1, repeated 2");
    assert_eq!(
        serde_json::to_string(g.drops()).expect("json"),
        r#"{"undecodable":1,"repeated":2}"#
    );
}
