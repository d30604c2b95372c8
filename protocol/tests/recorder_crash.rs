//! Crash safety: a recorder process killed with SIGKILL mid-write leaves a file
//! that reads back up to its last complete chunk, and `recover` rewrites it as a
//! complete log holding the same messages.
//!
//! The child is this test binary re-executed with `AGRIFLEET_RECORDER_CHILD` set:
//! it records a deterministic stream it publishes itself, reports once the first
//! 500 messages are flushed, and keeps writing until it is killed.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::codec;
use protocol::log::{self, LogOptions, LogReader, Recorder, RecorderOptions};
use protocol::msg::*;
use protocol::topic::{self, FleetId};
use protocol::transport::Transport;
use protocol::transport::inproc::InProcessHub;

const CHILD_ENV: &str = "AGRIFLEET_RECORDER_CHILD";
const FLUSHED: u64 = 500;

fn fleet() -> FleetId {
    FleetId::new("crash").expect("valid")
}

/// Message `i` of the stream, the same in parent and child.
fn message(i: u64) -> Envelope {
    let x = (i % 1000) as f64 * 0.5;
    Envelope {
        header: Header {
            protocol_version: PROTOCOL_VERSION,
            fleet: "crash".into(),
            sender: "uav-1".into(),
            epoch: 7,
            seq: i,
            sim_time_s: i as f64 * 0.01,
            wall_time_ns: 1_700_000_000_000_000_000 + i * 10_000_000,
        },
        body: Body::Telemetry(Telemetry {
            uav: 1,
            position: [x, 2.0],
            altitude_m: 3.0,
            velocity: [1.0, 0.0],
            heading_rad: 0.0,
            battery: 0.9,
            plan_version: 1,
            progress_m: x,
            covered: Region::from_cells([[(i % 1000) as u32, 2]]),
            state: FlightState::Flying,
            min_clearance_m: 1.0,
            distance_m: x,
            energy_j: x * 10.0,
            step: None,
        }),
    }
}

#[test]
fn child_recorder_entry() {
    let Ok(path) = std::env::var(CHILD_ENV) else {
        return;
    };
    let hub = InProcessHub::new();
    let recorder = Recorder::spawn(
        Arc::new(hub.transport()),
        &fleet(),
        &path,
        RecorderOptions {
            log: LogOptions {
                chunk_size: 4 * 1024,
                ..LogOptions::default()
            },
            flush_interval: Duration::from_millis(20),
            token_name: None,
        },
    )
    .expect("recorder starts");
    let publisher = hub.transport();
    let t = topic::telemetry(&fleet(), 1);
    for i in 0..10_000_000u64 {
        publisher
            .publish(&t, &codec::encode(&message(i)).expect("encodes"))
            .expect("publishes");
        if i + 1 == FLUSHED {
            assert!(recorder.wait_logged(FLUSHED, Duration::from_secs(20)));
            recorder.flush(Duration::from_secs(20)).expect("flushes");
            println!("\nFLUSHED");
        }
        if i >= FLUSHED {
            // Keep writing, at a pace that fills chunks without filling the disk.
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

#[test]
fn killed_recorder_leaves_a_readable_recoverable_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("killed.mcap");
    let exe = std::env::current_exe().expect("test binary");
    let mut child = Command::new(exe)
        .args([
            "--exact",
            "child_recorder_entry",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("child starts");
    let stdout = BufReader::new(child.stdout.take().expect("piped"));
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in stdout.lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line) if line.trim() == "FLUSHED" => break,
            Ok(_) => {}
            Err(e) => {
                let _ = child.kill();
                panic!("child recorder never reported its flush: {e}");
            }
        }
    }
    // Let it write more chunks, then kill it in the middle of its work.
    std::thread::sleep(Duration::from_millis(300));
    child.kill().expect("SIGKILL");
    let status = child.wait().expect("reaped");
    assert!(!status.success(), "the child was killed, not finished");

    let reader = LogReader::open(&path).expect("file exists");
    assert!(
        !reader.is_complete(),
        "a killed recorder cannot have written the footer"
    );
    let (messages, stopped_by) = reader.messages_lenient().expect("header readable");
    assert!(
        messages.len() as u64 >= FLUSHED,
        "only {} messages readable, {FLUSHED} were flushed before the kill",
        messages.len()
    );
    for (i, m) in messages.iter().enumerate() {
        let expected = codec::encode(&message(i as u64)).expect("encodes");
        assert_eq!(m.payload, expected, "message {i} differs");
        assert_eq!(m.topic, "agrifleet/crash/telemetry/uav-1");
    }
    eprintln!(
        "read {} messages from the killed recorder's file ({} bytes); stopped by {:?}",
        messages.len(),
        std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0),
        stopped_by.map(|e| e.to_string())
    );

    let recovered_path = dir.path().join("recovered.mcap");
    let report = log::recover(&path, &recovered_path).expect("recovers");
    assert!(!report.input_was_complete);
    let recovered = LogReader::open(&recovered_path).expect("opens");
    assert!(recovered.is_complete());
    let again: Vec<Vec<u8>> = recovered
        .messages()
        .expect("reads")
        .map(|m| m.expect("complete file decodes").payload)
        .collect();
    assert_eq!(again.len(), messages.len());
    assert!(again.iter().zip(&messages).all(|(a, b)| *a == b.payload));
    assert_eq!(
        recovered.metadata().get("fleet").map(String::as_str),
        Some("crash")
    );
}
