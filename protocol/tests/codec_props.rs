//! Codec properties: every message type round-trips, and decoding random or
//! mutated bytes returns an error instead of panicking or allocating wildly.

use proptest::prelude::*;

use protocol::Error;
use protocol::codec::{self, MAX_MESSAGE_BYTES};
use protocol::msg::*;

fn finite() -> impl Strategy<Value = f64> {
    -1.0e6..1.0e6f64
}

fn point() -> impl Strategy<Value = Point> {
    [finite(), finite()]
}

fn name() -> impl Strategy<Value = String> {
    "[a-z][a-z0-9-]{0,15}"
}

fn region() -> impl Strategy<Value = Region> {
    prop::collection::vec((0u32..200, 0u32..200), 0..60)
        .prop_map(|cells| Region::from_cells(cells.into_iter().map(|(x, y)| [x, y])))
}

fn message_ref() -> impl Strategy<Value = MessageRef> {
    (name(), any::<u64>()).prop_map(|(sender, seq)| MessageRef { sender, seq })
}

fn flight_state() -> impl Strategy<Value = FlightState> {
    prop_oneof![
        Just(FlightState::Idle),
        Just(FlightState::Flying),
        Just(FlightState::Replanning),
        Just(FlightState::Done),
        Just(FlightState::Unsafe),
        Just(FlightState::Failed),
        Just(FlightState::Holding),
        Just(FlightState::Returning),
        Just(FlightState::Landed),
    ]
}

fn step_done() -> impl Strategy<Value = StepDone> {
    (
        any::<u64>(),
        prop::option::of(any::<u64>()),
        any::<u64>(),
        any::<u64>(),
        finite(),
        any::<u64>(),
        any::<u64>(),
        any::<u64>(),
        any::<bool>(),
        prop::collection::btree_map(
            prop::sample::select(protocol::guard::DropReason::ALL.to_vec()),
            any::<u64>(),
            0..8,
        ),
    )
        .prop_map(
            |(
                tick,
                last_report_seq,
                messages_published,
                collisions,
                max_turn_rad,
                replans,
                obstacle_reports,
                stop_turns,
                last,
                dropped,
            )| StepDone {
                tick,
                last_report_seq,
                messages_published,
                collisions,
                max_turn_rad,
                replans,
                obstacle_reports,
                stop_turns,
                last,
                dropped,
            },
        )
}

fn step() -> impl Strategy<Value = Step> {
    (
        any::<u64>(),
        finite(),
        prop::collection::vec((any::<u32>(), any::<u64>()), 0..6),
        any::<u64>(),
        prop::collection::vec((any::<u32>(), any::<u64>()), 0..6),
        prop::collection::vec(any::<u32>(), 0..6),
        prop::collection::vec(peer_fix(), 0..6),
    )
        .prop_map(
            |(tick, step_s, plans, field_version, reports, agents, peers)| Step {
                tick,
                step_s,
                barrier: Barrier {
                    plans,
                    field_version,
                    reports,
                    agents,
                },
                peers,
            },
        )
}

fn peer_fix() -> impl Strategy<Value = PeerFix> {
    (any::<u32>(), point(), point(), flight_state()).prop_map(|(uav, position, velocity, state)| {
        PeerFix {
            uav,
            position,
            velocity,
            state,
        }
    })
}

fn bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>(), 0..max)
}

fn body() -> impl Strategy<Value = Body> {
    prop_oneof![
        (
            any::<u32>(),
            any::<u32>(),
            name(),
            name(),
            prop::option::of(point()),
            any::<u64>()
        )
            .prop_map(|(uav, pid, host, software_version, position, nonce)| {
                Body::AgentHello(AgentHello {
                    uav,
                    pid,
                    host,
                    software_version,
                    position,
                    nonce,
                })
            }),
        (
            any::<u64>(),
            any::<u32>(),
            any::<u64>(),
            prop::collection::vec(point(), 0..40),
            prop::collection::vec(any::<u32>(), 0..10),
            region(),
            finite(),
            finite(),
            prop_oneof![
                Just(PlanReason::Initial),
                Just(PlanReason::FieldChanged),
                Just(PlanReason::Repartition),
                Just(PlanReason::Requested)
            ],
        )
            .prop_map(
                |(
                    plan_version,
                    uav,
                    field_version,
                    route,
                    critical_nodes,
                    region,
                    length_m,
                    energy_j,
                    reason,
                )| {
                    Body::Plan(Plan {
                        plan_version,
                        uav,
                        field_version,
                        reason,
                        route,
                        critical_nodes,
                        region,
                        length_m,
                        energy_j,
                    })
                }
            ),
        (
            (
                any::<u32>(),
                point(),
                finite(),
                point(),
                finite(),
                0.0..=1.0f64,
                any::<u64>()
            ),
            (
                finite(),
                region(),
                flight_state(),
                finite(),
                finite(),
                finite()
            ),
            prop::option::of(step_done()),
        )
            .prop_map(
                |(
                    (uav, position, altitude_m, velocity, heading_rad, battery, plan_version),
                    (progress_m, covered, state, min_clearance_m, distance_m, energy_j),
                    step,
                )| Body::Telemetry(Telemetry {
                    uav,
                    position,
                    altitude_m,
                    velocity,
                    heading_rad,
                    battery,
                    plan_version,
                    progress_m,
                    covered,
                    state,
                    min_clearance_m,
                    distance_m,
                    energy_j,
                    step,
                })
            ),
        (
            any::<u32>(),
            region(),
            region(),
            finite(),
            prop::option::of(point())
        )
            .prop_map(
                |(reporter, added, cleared, sensed_sim_s, v)| Body::ObstacleReport(
                    ObstacleReport {
                        reporter,
                        added,
                        cleared,
                        sensed_sim_s,
                        motion: match v {
                            None => ObstacleMotion::Static,
                            Some(velocity) => ObstacleMotion::Moving {
                                velocity,
                                position: velocity,
                                track: reporter,
                                height_m: Some(velocity[0].abs() + 1.0),
                            },
                        },
                    }
                )
            ),
        (
            any::<u32>(),
            message_ref(),
            prop::option::of(any::<u64>()),
            any::<bool>()
        )
            .prop_map(
                |(uav, report, via_field_version, replanned)| Body::ReportApplied(ReportApplied {
                    uav,
                    report,
                    via_field_version,
                    replanned
                })
            ),
        (
            any::<u64>(),
            region(),
            region(),
            prop::collection::vec(message_ref(), 0..5)
        )
            .prop_map(|(field_version, added, cleared, merged)| Body::FieldUpdate(
                FieldUpdate {
                    field_version,
                    added,
                    cleared,
                    merged
                }
            )),
        (1u32..40, 1u32..40, 0.1..5.0f64, any::<u64>()).prop_flat_map(|(w, h, cs, v)| {
            prop::collection::vec(0u8..=1, (w * h) as usize).prop_map(move |cells| {
                Body::FieldMap(FieldMap {
                    width: w,
                    height: h,
                    cell_size_m: cs,
                    field_version: v,
                    cells,
                })
            })
        }),
        (finite(), finite(), any::<bool>(), prop::option::of(step())).prop_map(
            |(sim_time_s, time_factor, paused, step)| {
                Body::Clock(Clock {
                    sim_time_s,
                    time_factor,
                    paused,
                    step,
                })
            }
        ),
        (
            any::<u64>(),
            any::<u64>(),
            (any::<u64>(), any::<u64>()),
            prop::collection::vec((any::<u32>(), any::<u64>(), any::<u64>()), 0..6)
        )
            .prop_map(
                |(covered_cells, total_cells, (free_cells, free_covered), per)| Body::Coverage(
                    Coverage {
                        covered_cells,
                        total_cells,
                        free_ground: FreeGround {
                            free_cells,
                            covered_cells: free_covered,
                        },
                        per_uav: per
                            .into_iter()
                            .map(|(uav, covered_cells, region_cells)| UavCoverage {
                                uav,
                                covered_cells,
                                region_cells
                            })
                            .collect(),
                    }
                )
            ),
        (
            prop_oneof![
                Just(MissionPhase::Planning),
                Just(MissionPhase::Running),
                Just(MissionPhase::Completed),
                name().prop_map(|reason| MissionPhase::Failed { reason }),
            ],
            prop::option::of((
                (
                    finite(),
                    finite(),
                    any::<u64>(),
                    finite(),
                    finite(),
                    any::<u64>()
                ),
                (any::<u64>(), any::<u64>(), finite(), finite()),
                prop::collection::vec(
                    (
                        any::<u32>(),
                        finite(),
                        finite(),
                        any::<u64>(),
                        any::<u64>(),
                        flight_state()
                    ),
                    0..4
                ),
            )),
        )
            .prop_map(|(phase, summary)| Body::MissionStatus(MissionStatus {
                phase,
                summary: summary.map(
                    |(
                        (
                            coverage_fraction,
                            coverage_fraction_of_free,
                            collisions,
                            min_clearance_m,
                            max_turn_rad,
                            replans,
                        ),
                        (obstacle_reports, messages_published, sim_duration_s, wall_s),
                        per,
                    )| MissionSummary {
                        coverage_fraction,
                        coverage_fraction_of_free,
                        collisions,
                        min_clearance_m,
                        max_turn_rad,
                        per_uav: per
                            .into_iter()
                            .map(
                                |(
                                    uav,
                                    distance_m,
                                    energy_j,
                                    replans,
                                    covered_cells,
                                    final_state,
                                )| {
                                    UavSummary {
                                        uav,
                                        distance_m,
                                        energy_j,
                                        replans,
                                        covered_cells,
                                        final_state,
                                    }
                                }
                            )
                            .collect(),
                        replans,
                        obstacle_reports,
                        messages_published,
                        sim_duration_s,
                        wall_s,
                        dropped: Default::default(),
                    }
                ),
            })),
        (
            name(),
            any::<u64>(),
            prop::option::of(any::<u32>()),
            bytes(300),
            bytes(300),
            finite()
        )
            .prop_map(|(planner, call_id, uav, inputs, outputs, duration_s)| {
                Body::PlanningRecord(PlanningRecord {
                    planner,
                    call_id,
                    uav,
                    inputs,
                    outputs,
                    duration_s,
                })
            }),
        (name(), ".{0,200}")
            .prop_map(|(origin, text)| Body::ScenarioText(ScenarioText { origin, text })),
        (any::<u32>(), any::<u64>(), any::<u64>()).prop_map(|(uav, nonce, next_seq)| {
            Body::Welcome(Welcome {
                next_seq,
                ..Welcome::to(uav, nonce)
            })
        }),
    ]
}

fn envelope() -> impl Strategy<Value = Envelope> {
    (
        name(),
        name(),
        any::<u64>(),
        any::<u64>(),
        finite(),
        any::<u64>(),
        body(),
    )
        .prop_map(
            |(fleet, sender, epoch, seq, sim_time_s, wall_time_ns, body)| Envelope {
                header: Header {
                    protocol_version: PROTOCOL_VERSION,
                    fleet,
                    sender,
                    epoch,
                    seq,
                    sim_time_s,
                    wall_time_ns,
                },
                body,
            },
        )
}

/// A mutation of valid bytes: flip, overwrite, insert, delete, truncate.
#[derive(Clone, Debug)]
enum Mutation {
    Flip(usize, u8),
    Set(usize, u8),
    Insert(usize, Vec<u8>),
    Delete(usize, usize),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 1u8..=255).prop_map(|(i, m)| Mutation::Flip(i, m)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Set(i, b)),
        (any::<usize>(), bytes(12)).prop_map(|(i, b)| Mutation::Insert(i, b)),
        (any::<usize>(), 1usize..16).prop_map(|(i, n)| Mutation::Delete(i, n)),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let n = bytes.len().max(1);
    match m {
        Mutation::Flip(i, mask) => {
            if let Some(b) = bytes.get_mut(i % n) {
                *b ^= mask;
            }
        }
        Mutation::Set(i, v) => {
            if let Some(b) = bytes.get_mut(i % n) {
                *b = *v;
            }
        }
        Mutation::Insert(i, v) => {
            let at = i % (bytes.len() + 1);
            bytes.splice(at..at, v.iter().copied());
        }
        Mutation::Delete(i, len) => {
            let at = i % n;
            let end = (at + len).min(bytes.len());
            if at < end {
                bytes.drain(at..end);
            }
        }
        Mutation::Truncate(i) => bytes.truncate(i % n),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4096, ..ProptestConfig::default() })]

    #[test]
    fn every_message_round_trips(env in envelope()) {
        let bytes = codec::encode(&env).expect("encodes");
        prop_assert_eq!(codec::decode(&bytes).expect("decodes"), env.clone());
        prop_assert_eq!(codec::decode_header(&bytes).expect("header decodes"), env.header);
    }

    #[test]
    fn random_bytes_never_panic(bytes in bytes(512)) {
        let _ = codec::decode(&bytes);
        let _ = codec::decode_header(&bytes);
        // Past the magic and version too, where the real decoding starts.
        let mut prefixed = b"AF".to_vec();
        prefixed.push(PROTOCOL_VERSION as u8);
        prefixed.extend_from_slice(&bytes);
        let _ = codec::decode(&prefixed);
    }

    #[test]
    fn mutated_messages_never_panic(env in envelope(), mutations in prop::collection::vec(mutation(), 1..5)) {
        let mut bytes = codec::encode(&env).expect("encodes");
        for m in &mutations {
            apply(&mut bytes, m);
        }
        match codec::decode(&bytes) {
            // A mutation can land on a value and still make a valid message.
            Ok(decoded) => { let _ = codec::encode(&decoded).expect("re-encodes"); }
            Err(Error::BadMagic { .. } | Error::VersionMismatch { .. } | Error::Malformed { .. } | Error::TooLarge { .. }) => {}
            Err(other) => prop_assert!(false, "unexpected error kind: {other}"),
        }
    }
}

#[test]
fn every_kind_is_covered_by_the_strategy() {
    // The strategy must produce every Body variant; sample until all are seen.
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strategy = body();
    let mut seen = std::collections::BTreeSet::new();
    for _ in 0..2000 {
        let b = strategy.new_tree(&mut runner).expect("tree").current();
        seen.insert(b.kind());
        if seen.len() == MessageKind::ALL.len() {
            return;
        }
    }
    panic!("strategy produced only {seen:?}");
}

#[test]
fn oversized_claims_are_refused_within_the_limit() {
    // A FieldMap whose cell vector claims the maximum length: the limit refuses it
    // before allocating.
    let env = Envelope {
        header: Header {
            protocol_version: PROTOCOL_VERSION,
            fleet: "f".into(),
            sender: "s".into(),
            epoch: 0,
            seq: 0,
            sim_time_s: 0.0,
            wall_time_ns: 0,
        },
        body: Body::FieldMap(FieldMap {
            width: 1,
            height: 1,
            cell_size_m: 1.0,
            field_version: 0,
            cells: vec![1],
        }),
    };
    let mut bytes = codec::encode(&env).expect("encodes");
    // The cell vector's length is the byte before the last (one cell): replace it
    // with a varint u64 of 2^62.
    let len_at = bytes.len() - 2;
    bytes.truncate(len_at);
    bytes.push(253);
    bytes.extend_from_slice(&(1u64 << 62).to_le_bytes());
    bytes.push(1);
    assert!(codec::decode(&bytes).is_err());
    assert!(bytes.len() < MAX_MESSAGE_BYTES);
}
