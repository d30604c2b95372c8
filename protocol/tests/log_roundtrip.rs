//! MCAP round trips: what a recorder logs over each real backend reads back
//! message by message identical to what was published; replay re-publishes the
//! same bytes; truncated files recover to a prefix of the messages; the Foxglove
//! channels hold JSON of the declared schemas.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::codec;
use protocol::log::{
    self, LogOptions, LogReader, LogWriter, Recorder, RecorderOptions, ReplayOptions, ReplaySpeed,
    foxglove,
};
use protocol::msg::*;
use protocol::topic::{self, FleetId, sender};
use protocol::transport::Transport;
use protocol::transport::iceoryx2::{IceoryxOptions, IceoryxTransport};
use protocol::transport::inproc::InProcessHub;
use protocol::transport::zenoh::{ZenohOptions, ZenohTransport, free_loopback_endpoint};

const WAIT: Duration = Duration::from_secs(20);

/// A small mission's worth of messages from three senders, every message type.
fn mission(fleet: &FleetId) -> Vec<Envelope> {
    let mut coord = Stamper::new(fleet, sender::COORDINATOR).expect("valid");
    let mut uavs: Vec<Stamper> = (1..=2)
        .map(|i| Stamper::new(fleet, &sender::uav(i)).expect("valid"))
        .collect();
    let mut out = Vec::new();
    let (w, h) = (40u32, 20u32);
    let mut cells = vec![FieldMap::FREE; (w * h) as usize];
    cells[5 * w as usize + 7] = FieldMap::OBSTACLE;
    for (i, s) in uavs.iter_mut().enumerate() {
        out.push(s.stamp(
            0.0,
            AgentHello {
                uav: i as u32 + 1,
                pid: 1000 + i as u32,
                host: "testhost".into(),
                software_version: "0.1.0".into(),
                position: Some([1.0, 1.0 + i as f64]),
                nonce: 77 + i as u64,
            },
        ));
    }
    out.push(coord.stamp(
        0.0,
        FieldMap {
            width: w,
            height: h,
            cell_size_m: 0.5,
            field_version: 0,
            cells,
        },
    ));
    out.push(coord.stamp(
        0.0,
        MissionStatus {
            phase: MissionPhase::Planning,
            summary: None,
        },
    ));
    for uav in 1..=2u32 {
        out.push(coord.stamp(
            0.1,
            PlanningRecord {
                planner: "ega.coverage".into(),
                call_id: u64::from(uav),
                uav: Some(uav),
                inputs: codec::encode_value(&(uav, "seed", 42u64)).expect("encodes"),
                outputs: codec::encode_value(&vec![1.0f64, 2.0]).expect("encodes"),
                duration_s: 0.01,
            },
        ));
        out.push(
            coord.stamp(
                0.1,
                Plan {
                    plan_version: 1,
                    uav,
                    field_version: 0,
                    reason: PlanReason::Initial,
                    route: (0..30)
                        .map(|k| [k as f64 * 0.5, f64::from(uav) * 3.0])
                        .collect(),
                    critical_nodes: vec![0, 29],
                    region: Region::from_cells((0..30).map(|x| [x, uav * 6])),
                    length_m: 14.5,
                    energy_j: 300.0,
                },
            ),
        );
    }
    for k in 0..60u32 {
        let t = 0.2 + f64::from(k) * 0.1;
        if k % 10 == 0 {
            out.push(coord.stamp(
                t,
                Clock {
                    sim_time_s: t,
                    time_factor: 10.0,
                    paused: false,
                    step: None,
                },
            ));
        }
        for (i, s) in uavs.iter_mut().enumerate() {
            let uav = i as u32 + 1;
            out.push(s.stamp(
                t,
                Telemetry {
                    uav,
                    position: [f64::from(k) * 0.25, f64::from(uav) * 3.0],
                    altitude_m: 3.0,
                    velocity: [2.5, 0.0],
                    heading_rad: 0.0,
                    battery: 1.0 - f64::from(k) * 0.005,
                    plan_version: 1,
                    progress_m: f64::from(k) * 0.25,
                    covered: Region::from_cells([[k / 2, uav * 6]]),
                    state: FlightState::Flying,
                    min_clearance_m: 2.0,
                    distance_m: f64::from(k) * 0.25,
                    energy_j: f64::from(k) * 10.0,
                    step: None,
                },
            ));
        }
        if k == 30 {
            let report = uavs[0].stamp(
                t,
                ObstacleReport {
                    reporter: 1,
                    added: Region::from_cells([[20, 3], [21, 3], [20, 4]]),
                    cleared: Region::new(),
                    sensed_sim_s: t - 0.05,
                    motion: ObstacleMotion::Moving {
                        velocity: [0.5, 0.0],
                        position: [20.5, 3.5],
                        track: 0,
                        height_m: Some(3.5),
                    },
                },
            );
            let report_ref = MessageRef::to(&report.header);
            out.push(report);
            out.push(coord.stamp(
                t,
                FieldUpdate {
                    field_version: 1,
                    added: Region::from_cells([[20, 3], [21, 3], [20, 4]]),
                    cleared: Region::new(),
                    merged: vec![report_ref.clone()],
                },
            ));
            out.push(uavs[1].stamp(
                t,
                ReportApplied {
                    uav: 2,
                    report: report_ref,
                    via_field_version: Some(1),
                    replanned: true,
                },
            ));
        }
    }
    out.push(coord.stamp(
        6.5,
        Coverage {
            covered_cells: 60,
            total_cells: 60,
            free_ground: FreeGround {
                free_cells: 72,
                covered_cells: 66,
            },
            per_uav: vec![],
        },
    ));
    out.push(coord.stamp(
        6.5,
        MissionStatus {
            phase: MissionPhase::Completed,
            summary: None,
        },
    ));
    out
}

/// Transports per sender, as the runtime would have them.
struct Senders {
    by_sender: BTreeMap<String, Arc<dyn Transport>>,
}

fn run_recording(backend: &str) {
    let tag = format!("rt{}{}", &backend[..2], std::process::id() % 100_000);
    let fleet = FleetId::new(&tag).expect("valid");
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("fleet.mcap");

    // The recorder's transport, and one transport per sender.
    let (recorder_side, senders): (Arc<dyn Transport>, Senders) = match backend {
        "inproc" => {
            let hub = InProcessHub::new();
            let mut by_sender = BTreeMap::new();
            for s in ["coordinator", "uav-1", "uav-2"] {
                by_sender.insert(
                    s.to_owned(),
                    Arc::new(hub.transport()) as Arc<dyn Transport>,
                );
            }
            (Arc::new(hub.transport()), Senders { by_sender })
        }
        "zenoh" => {
            let endpoint = free_loopback_endpoint().expect("port");
            let hub: Arc<dyn Transport> = Arc::new(
                ZenohTransport::open(&ZenohOptions::router().listen(endpoint.clone()))
                    .expect("router"),
            );
            let mut by_sender = BTreeMap::new();
            for s in ["coordinator", "uav-1", "uav-2"] {
                by_sender.insert(
                    s.to_owned(),
                    Arc::new(
                        ZenohTransport::open(&ZenohOptions::peer().connect(endpoint.clone()))
                            .expect("peer"),
                    ) as Arc<dyn Transport>,
                );
            }
            (hub, Senders { by_sender })
        }
        "iceoryx2" => {
            let options = IceoryxOptions::with_prefix(format!("agft_{tag}_"));
            let mut by_sender = BTreeMap::new();
            for s in ["coordinator", "uav-1", "uav-2"] {
                by_sender.insert(
                    s.to_owned(),
                    Arc::new(IceoryxTransport::open(&options).expect("iceoryx2"))
                        as Arc<dyn Transport>,
                );
            }
            (
                Arc::new(IceoryxTransport::open(&options).expect("iceoryx2")),
                Senders { by_sender },
            )
        }
        other => panic!("unknown backend {other}"),
    };

    let recorder = Recorder::spawn(
        recorder_side.clone(),
        &fleet,
        &path,
        RecorderOptions {
            log: LogOptions {
                chunk_size: 8 * 1024,
                ..LogOptions::default()
            },
            ..RecorderOptions::default()
        },
    )
    .expect("recorder starts");

    let messages = mission(&fleet);
    // Connect every (sender, topic) path first: publish a probe message (a
    // `probe` sender's clock) on each topic until the recorder has logged it.
    let probe_fleet = fleet.clone();
    let mut probe = Stamper::new(&probe_fleet, "probe").expect("valid");
    let mut topics: Vec<(String, protocol::topic::Topic)> = messages
        .iter()
        .map(|m| (m.header.sender.clone(), m.topic().expect("valid topic")))
        .collect();
    topics.sort();
    topics.dedup();
    for (s, t) in &topics {
        let transport = &senders.by_sender[s];
        let deadline = Instant::now() + WAIT;
        let before = recorder.logged();
        loop {
            let bytes = codec::encode(&probe.stamp(
                0.0,
                Clock {
                    sim_time_s: 0.0,
                    time_factor: 1.0,
                    paused: true,
                    step: None,
                },
            ))
            .expect("encodes");
            transport.publish(t, &bytes).expect("publishes");
            if recorder.wait_logged(before + 1, Duration::from_millis(100)) {
                break;
            }
            assert!(Instant::now() < deadline, "recorder never saw {t} from {s}");
        }
    }

    let threshold = recorder.logged() + messages.len() as u64;
    let mut published: Vec<(String, Vec<u8>)> = Vec::new();
    for m in &messages {
        let bytes = codec::encode(m).expect("encodes");
        let t = m.topic().expect("valid");
        senders.by_sender[&m.header.sender]
            .publish(&t, &bytes)
            .expect("publishes");
        published.push((t.as_str().to_owned(), bytes));
    }
    // Wait until the real messages are in: at least as many more as were
    // published, and nothing new for a while (probes in flight arrive before the
    // real messages of their path).
    let deadline = Instant::now() + WAIT;
    let mut last = (recorder.logged(), Instant::now());
    loop {
        let n = recorder.logged();
        if n != last.0 {
            last = (n, Instant::now());
        }
        if n >= threshold && last.1.elapsed() > Duration::from_millis(300) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "recorder logged {n} messages only"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let stats = recorder.stop().expect("recorder finishes");
    assert_eq!(stats.rejected, 0);
    assert!(stats.foxglove_messages > 0);

    let reader = LogReader::open(&path).expect("opens");
    assert!(
        reader.is_complete(),
        "finished log has a summary and footer"
    );
    assert_eq!(
        reader.metadata().get("fleet").map(String::as_str),
        Some(tag.as_str())
    );
    let logged: Vec<log::LogMessage> = reader
        .messages()
        .expect("reads")
        .collect::<Result<_, _>>()
        .expect("every message decodes");
    let real: Vec<&log::LogMessage> = logged
        .iter()
        .filter(|m| m.envelope.header.sender != "probe")
        .collect();
    assert_eq!(
        real.len(),
        messages.len(),
        "{backend}: logged {} of {} messages",
        real.len(),
        messages.len()
    );
    // Message by message, per topic in publication order (topics interleave
    // differently on different backends), bytes identical.
    let mut by_topic_pub: BTreeMap<&str, Vec<&Vec<u8>>> = BTreeMap::new();
    for (t, b) in &published {
        by_topic_pub.entry(t).or_default().push(b);
    }
    let mut by_topic_log: BTreeMap<&str, Vec<&Vec<u8>>> = BTreeMap::new();
    for m in &real {
        by_topic_log.entry(&m.topic).or_default().push(&m.payload);
        assert_eq!(m.log_time_ns, m.envelope.header.wall_time_ns);
        assert_eq!(m.publish_time_ns, m.envelope.header.wall_time_ns);
        assert_eq!(codec::encode(&m.envelope).expect("encodes"), m.payload);
    }
    assert_eq!(
        by_topic_log, by_topic_pub,
        "{backend}: per-topic sequences differ"
    );

    // Schemas name the message types; Foxglove channels are there.
    let summary = reader.summary().expect("summary");
    assert_eq!(
        summary.topics[topic::plan(&fleet, 1).as_str()].schema_name,
        "agrifleet.Plan"
    );
    assert_eq!(
        summary.topics[foxglove::TOPIC_FIELD].schema_name,
        "foxglove.Grid"
    );
    assert_eq!(
        summary.topics[foxglove::TOPIC_UAV_POSES].schema_name,
        "foxglove.PosesInFrame"
    );
    for t in [
        foxglove::TOPIC_ROUTES,
        foxglove::TOPIC_FLOWN,
        foxglove::TOPIC_OBSTACLES,
    ] {
        assert_eq!(summary.topics[t].schema_name, "foxglove.SceneUpdate", "{t}");
    }
    // Two grids: the map, then the map with the update applied.
    assert_eq!(summary.topics[foxglove::TOPIC_FIELD].messages, 2);
}

#[test]
fn recorded_file_reads_back_identical_inproc() {
    run_recording("inproc");
}

#[test]
fn recorded_file_reads_back_identical_zenoh() {
    run_recording("zenoh");
}

#[test]
fn recorded_file_reads_back_identical_iceoryx2() {
    run_recording("iceoryx2");
}

/// Writes `mission` straight through a LogWriter into memory.
fn log_bytes(chunk_size: u64) -> (Vec<Envelope>, Vec<u8>) {
    let fleet = FleetId::new("mem").expect("valid");
    let messages = mission(&fleet);
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut w = LogWriter::new(
        &mut buf,
        "<memory>",
        &fleet,
        &LogOptions {
            chunk_size,
            ..LogOptions::default()
        },
    )
    .expect("writer");
    for m in &messages {
        let t = m.topic().expect("valid");
        assert!(
            w.write_wire(t.as_str(), &codec::encode(m).expect("encodes"))
                .expect("writes")
        );
    }
    // A payload that is not an agrifleet message is counted and skipped.
    assert!(
        !w.write_wire("agrifleet/mem/clock", b"not a message")
            .expect("no I/O error")
    );
    let stats = w.finish().expect("finishes");
    assert_eq!(stats.messages_logged, messages.len() as u64);
    assert_eq!(stats.rejected, 1);
    (messages, buf.into_inner())
}

#[test]
fn replay_publishes_the_recorded_bytes() {
    let (messages, bytes) = log_bytes(16 * 1024);
    let reader = LogReader::from_bytes(bytes);
    let hub = InProcessHub::new();
    let listener = hub.transport();
    let fleet = FleetId::new("mem").expect("valid");
    let sub = listener.subscribe(&topic::all(&fleet)).expect("subscribes");
    let stats = log::replay(
        &reader,
        &hub.transport(),
        &ReplayOptions {
            speed: ReplaySpeed::AsFastAsPossible,
            ..ReplayOptions::default()
        },
    )
    .expect("replays");
    assert_eq!(stats.published, messages.len() as u64);
    for m in &messages {
        let d = sub
            .recv_timeout(Duration::from_secs(1))
            .expect("open")
            .expect("replayed message");
        assert_eq!(d.topic, m.topic().expect("valid").as_str());
        assert_eq!(d.payload, codec::encode(m).expect("encodes"));
    }
    // Paced replay with a filter: only telemetry, and it completes.
    let paced = log::replay(
        &reader,
        &hub.transport(),
        &ReplayOptions {
            speed: ReplaySpeed::Factor(1000.0),
            filter: Some(topic::all_telemetry(&fleet)),
            stop: None,
        },
    )
    .expect("replays");
    assert_eq!(paced.published, 120);
    assert!(
        log::replay(
            &reader,
            &hub.transport(),
            &ReplayOptions {
                speed: ReplaySpeed::Factor(0.0),
                ..ReplayOptions::default()
            }
        )
        .is_err()
    );
}

#[test]
fn truncated_logs_read_and_recover_to_a_prefix() {
    let (messages, bytes) = log_bytes(2 * 1024);
    let full = LogReader::from_bytes(bytes.clone());
    let all: Vec<Vec<u8>> = full
        .messages()
        .expect("reads")
        .map(|m| m.expect("decodes").payload)
        .collect();
    assert_eq!(all.len(), messages.len());
    let dir = tempfile::tempdir().expect("tempdir");
    let mut last = 0;
    let cuts: Vec<usize> = (1..40).map(|i| bytes.len() * i / 40).collect();
    for cut in cuts {
        let truncated = &bytes[..cut];
        let reader = LogReader::from_bytes(truncated.to_vec());
        assert!(!reader.is_complete());
        let (read, _err) = reader.messages_lenient().expect("readable header");
        let read: Vec<Vec<u8>> = read.into_iter().map(|m| m.payload).collect();
        assert_eq!(&all[..read.len()], &read[..], "cut at {cut}: not a prefix");
        assert!(read.len() >= last, "a longer file yields fewer messages");
        last = read.len();
        let input = dir.path().join("cut.mcap");
        let output = dir.path().join("recovered.mcap");
        std::fs::write(&input, truncated).expect("write");
        let report = log::recover(&input, &output).expect("recovers");
        let recovered = LogReader::open(&output).expect("opens");
        assert!(recovered.is_complete(), "recovered file is complete");
        let again: Vec<Vec<u8>> = recovered
            .messages()
            .expect("reads")
            .map(|m| m.expect("decodes").payload)
            .collect();
        assert_eq!(
            again, read,
            "cut at {cut}: recovery differs from the readable prefix"
        );
        assert!(report.messages >= again.len() as u64);
        assert_eq!(
            recovered.metadata().get("fleet").map(String::as_str),
            Some("mem")
        );
    }
    assert!(
        last > messages.len() / 2,
        "most messages survive a late cut"
    );
}

#[test]
fn foxglove_messages_are_json_of_their_schema() {
    let (_, bytes) = log_bytes(64 * 1024);
    let reader = LogReader::from_bytes(bytes);
    let mut seen = BTreeMap::new();
    for m in reader.raw_messages().expect("reads") {
        let m = m.expect("reads");
        if m.message_encoding != foxglove::MESSAGE_ENCODING {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("valid JSON");
        let schema: serde_json::Value = match m.schema_name.as_str() {
            "foxglove.Grid" => serde_json::from_str(foxglove::GRID.text),
            "foxglove.SceneUpdate" => serde_json::from_str(foxglove::SCENE_UPDATE.text),
            "foxglove.PosesInFrame" => serde_json::from_str(foxglove::POSES_IN_FRAME.text),
            other => panic!("unexpected schema {other}"),
        }
        .expect("schema JSON");
        // Every required top-level field is present (full validation against the
        // published schemas is ci/check_foxglove.py's job).
        for field in schema["required"].as_array().expect("required list") {
            let field = field.as_str().expect("field name");
            assert!(v.get(field).is_some(), "{} lacks {field}", m.schema_name);
        }
        *seen.entry(m.topic).or_insert(0) += 1;
    }
    assert_eq!(seen.len(), 5, "{seen:?}");
}
