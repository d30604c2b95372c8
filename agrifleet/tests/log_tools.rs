//! The log and bench tools on the real binary: `inspect`, `replay`, `replay --verify`
//! and `bench` run on a log that a real `agrifleet up` flight wrote. Every test flies
//! (or writes) in its own temporary folder, and every wait has a timeout.

use protocol::log::{LogOptions, LogReader, LogWriter};
use protocol::msg::Body;
use protocol::topic::FleetId;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

mod common;
use common::run;

/// Flies scenario 01 with `agrifleet up --time-factor inf` in `dir`; returns the log.
fn fly(dir: &Path) -> PathBuf {
    fly_scenario(dir, "01_single_uav_open_field", true).0
}

/// Flies a shipped scenario with `agrifleet up --time-factor inf` in `dir`, writing
/// `fleet.mcap` and `report.json`; returns the log and what `up` printed.
fn fly_scenario(dir: &Path, scenario: &str, quiet: bool) -> (PathBuf, common::Output) {
    let mut args = vec![
        "up",
        "--time-factor",
        "inf",
        scenario,
        "--log",
        "fleet.mcap",
        "--report",
        "report.json",
        "--logs-dir",
        "logs",
    ];
    if quiet {
        args.push("-q");
    }
    let out = run(dir, &args, Duration::from_secs(300));
    assert!(
        out.success(),
        "the flight failed\nstdout:\n{}\nstderr:\n{}",
        out.stdout,
        out.stderr
    );
    let log = dir.join("fleet.mcap");
    assert!(log.exists(), "no log written");
    (log, out)
}

fn tempdir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("agrifleet-logtools-")
        .tempdir()
        .expect("a temporary folder")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

/// Rewrites `input` into `output` through protocol's writer, passing every wire
/// message through `change` (which may alter its bytes).
fn rewrite(input: &Path, output: &Path, mut change: impl FnMut(&str, Vec<u8>) -> Vec<u8>) {
    let reader = LogReader::open(input).expect("the log reads");
    let fleet = reader
        .metadata()
        .get("fleet")
        .cloned()
        .expect("the log names its fleet");
    let fleet = FleetId::new(&fleet).expect("a valid fleet id");
    // The coordinator's epoch, so the rewritten log is still its mission's.
    let options = LogOptions {
        epoch: reader
            .metadata()
            .get(protocol::log::EPOCH_KEY)
            .and_then(|e| u64::from_str_radix(e.trim_start_matches("0x"), 16).ok()),
        ..LogOptions::default()
    };
    let mut writer = LogWriter::create(output, &fleet, &options).expect("writer");
    for m in reader.messages().expect("messages") {
        let m = m.expect("a readable message");
        let bytes = change(&m.topic, m.payload);
        assert!(
            writer.write_wire(&m.topic, &bytes).expect("written"),
            "the changed message still decodes"
        );
    }
    writer.finish().expect("the log closes");
}

#[test]
fn inspect_prints_topics_outcome_and_draws_the_flight() {
    let dir = tempdir();
    let log = fly(dir.path());
    let out = run(
        dir.path(),
        &[
            "inspect",
            s(&log),
            "--svg",
            "flight.svg",
            "--tracks",
            "tracks.csv",
        ],
        Duration::from_secs(60),
    );
    assert!(out.success(), "{}\n{}", out.stdout, out.stderr);
    for needle in [
        "complete",
        "mission      COMPLETED",
        "/telemetry/uav-0",
        "/plan/uav-0",
        "/planning/coordinator",
        "agrifleet.PlanningRecord",
        "/foxglove/",
        "ega.fleet 1",
        "sensed -> applied latency",
        "uav-0",
    ] {
        assert!(
            out.stdout.contains(needle),
            "{needle:?} missing from:\n{}",
            out.stdout
        );
    }
    let svg = std::fs::read_to_string(dir.path().join("flight.svg")).expect("the SVG is written");
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("uav-0 flown track") && svg.contains("uav-0 plan v1"));
    // One row per tick-closing telemetry, every UAV's ticks in order, the last one at
    // the mission's end.
    let csv = std::fs::read_to_string(dir.path().join("tracks.csv")).expect("tracks written");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    assert_eq!(header[..4], ["uav", "tick", "sim_s", "x_m"]);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()));
    let ticks: Vec<u64> = rows
        .iter()
        .filter(|r| r[0] == "0")
        .map(|r| r[1].parse().expect("a tick number"))
        .collect();
    assert!(ticks.len() > 10 && ticks.windows(2).all(|w| w[1] == w[0] + 1));
    assert_eq!(ticks[0], 1);
    // The last tick ends where the report's line for the UAV does.
    let last = rows.iter().rfind(|r| r[0] == "0").expect("uav-0 rows");
    let uav0 = &report_json(&dir)["per_uav"][0];
    assert_eq!(Some(last[8]), uav0["final_state"].as_str());
    let distance: f64 = last[11].parse().expect("a distance");
    let reported = uav0["distance_m"].as_f64().expect("a distance");
    assert!(
        (distance - reported).abs() < 1e-9,
        "{distance} != {reported}"
    );

    let out = run(
        dir.path(),
        &["inspect", s(&log), "--json"],
        Duration::from_secs(60),
    );
    assert!(out.success(), "{}", out.stderr);
    let v: serde_json::Value = serde_json::from_str(&out.stdout).expect("inspect --json is JSON");
    assert_eq!(v["mission"]["phase"], "completed");
    assert_eq!(v["complete"], true);
    assert!(v["topics"].as_array().is_some_and(|t| t.len() > 5));
    assert!(v["uavs"][0]["distance_m"].as_f64().is_some_and(|d| d > 0.0));
    assert!(
        v["coverage"]["fraction"]
            .as_f64()
            .is_some_and(|f| f >= 0.999)
    );
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("report.json")).expect("report"),
    )
    .expect("report JSON");
    assert_eq!(v["wire_messages"], report["messages_logged"]);
}

/// The orchard's swaths fly the middle of 8 m alleys: the gaps between trees (sealed
/// in G') and the margin band along the rows are free ground no route enters and a
/// 5 m swath only partly reaches. `up`, `inspect` and `plan` state that share beside
/// the reachable one, the same figures, and the free ground is the known field's.
#[test]
fn inspect_and_plan_state_the_share_of_free_ground_beside_the_reachable_share() {
    let dir = tempdir();
    let (_, out) = fly_scenario(dir.path(), "02_small_orchard", false);
    let report = report_json(&dir);
    let free = report["free_cells"].as_u64().expect("free cells");
    let seen = report["free_cells_covered"]
        .as_u64()
        .expect("covered free cells");
    let of_free = report["coverage_fraction_of_free"]
        .as_f64()
        .expect("a share");
    assert!(out.stdout.contains(&format!(
        "free ground {of_free:.4} of {free} free cells of G ({seen} covered)"
    )));

    // The free ground is the known field's free cells at the start.
    let scenario = scenarios::find_shipped("02_small_orchard")
        .expect("shipped")
        .load()
        .expect("loads");
    let g = scenario.known_field().occupancy_at(0.0);
    assert_eq!(free, g.free_count() as u64);
    // What of it the agents' telemetry says their swaths reached, read from the log.
    let log = LogReader::open(dir.path().join("fleet.mcap")).expect("the log opens");
    let mut reached = vec![false; g.len()];
    for m in log.messages().expect("readable") {
        if let Body::Telemetry(t) = m.expect("decodes").envelope.body {
            for [x, y] in t.covered.cells_within(g.width(), g.height()) {
                reached[g.index(field_model::Cell::new(x, y))] = true;
            }
        }
    }
    let reached_free = g.cells().filter(|c| reached[g.index(*c)] && g.is_free(*c));
    assert_eq!(reached_free.count() as u64, seen);
    assert_eq!(of_free, seen as f64 / free as f64);
    // All reachable cells, four in five of the free ground (0.81 at this writing).
    assert_eq!(report["coverage_fraction"], 1.0);
    assert!((0.75..0.9).contains(&of_free), "{of_free}");
    assert!(seen > report["cells_covered"].as_u64().expect("covered"));

    let out = run(
        dir.path(),
        &["inspect", "fleet.mcap", "--json"],
        Duration::from_secs(60),
    );
    assert!(out.success(), "{}", out.stderr);
    let v: serde_json::Value = serde_json::from_str(&out.stdout).expect("inspect --json is JSON");
    let c = &v["coverage"];
    assert_eq!(c["fraction"], 1.0);
    assert_eq!(c["free_cells"], free);
    assert_eq!(c["free_cells_covered"], seen);
    assert_eq!(c["fraction_of_free"], of_free);
    assert_eq!(
        v["mission"]["summary"]["coverage_fraction_of_free"],
        of_free
    );
    let out = run(
        dir.path(),
        &["inspect", "fleet.mcap"],
        Duration::from_secs(60),
    );
    let line = format!(
        "coverage     {} of {} reachable cells of G' (1.0000); free ground {seen} of {free} cells of G ({of_free:.4})",
        report["cells_covered"], report["cells_to_cover"]
    );
    assert!(
        out.stdout.contains(&line),
        "{line:?} missing from:\n{}",
        out.stdout
    );
    assert!(out.stdout.contains(&format!("(free ground {of_free:.4})")));

    // The planned routes, before smoothing, over the same free ground.
    let out = run(
        dir.path(),
        &["plan", "02_small_orchard", "--out", "plan.json", "-q"],
        Duration::from_secs(120),
    );
    assert!(out.success(), "{}\n{}", out.stdout, out.stderr);
    let plan: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("plan.json")).expect("plan.json"),
    )
    .expect("plan JSON");
    assert_eq!(plan["free_cells"], free);
    assert_eq!(plan["coverage_fraction"], 1.0);
    let planned = plan["coverage_fraction_of_free"].as_f64().expect("a share");
    assert!((0.75..0.9).contains(&planned), "{planned}");
    assert!(out.stdout.contains(&format!(
        "free ground {} of {free} cells of G ({planned:.4})",
        plan["free_cells_covered"]
    )));
}

/// uav-0's distance flown, as the report says.
fn report_json(dir: &tempfile::TempDir) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).expect("report"))
        .expect("report JSON")
}

#[test]
fn inspect_reads_a_truncated_log_and_says_so() {
    let dir = tempdir();
    let log = fly(dir.path());
    let bytes = std::fs::read(&log).expect("the log reads");
    let cut = dir.path().join("crashed.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).expect("the copy is written");
    let out = run(dir.path(), &["inspect", s(&cut)], Duration::from_secs(60));
    assert!(out.success(), "{}\n{}", out.stdout, out.stderr);
    assert!(out.stdout.contains("INCOMPLETE"), "{}", out.stdout);
    assert!(out.stdout.contains("/telemetry/uav-0"), "{}", out.stdout);
    let out = run(
        dir.path(),
        &["inspect", s(&cut), "--json"],
        Duration::from_secs(60),
    );
    let v: serde_json::Value = serde_json::from_str(&out.stdout).expect("JSON");
    assert_eq!(v["complete"], false);
    assert!(v["wire_messages"].as_u64().is_some_and(|n| n > 0));
}

#[test]
fn replay_verify_reproduces_every_call() {
    let dir = tempdir();
    let log = fly(dir.path());
    let out = run(
        dir.path(),
        &["replay", "--verify", s(&log)],
        Duration::from_secs(120),
    );
    assert!(
        out.success(),
        "verify failed:\n{}\n{}",
        out.stdout,
        out.stderr
    );
    assert!(out.stdout.contains("ega.fleet"), "{}", out.stdout);
    assert!(
        out.stdout.contains(
            "OK: every recorded planning call reproduced bit for bit, and so did the mission"
        ),
        "{}",
        out.stdout
    );
    assert!(
        out.stdout.contains("every one equal to the logged one"),
        "{}",
        out.stdout
    );
    assert!(!out.stdout.contains("DIFFERS"), "{}", out.stdout);
}

#[test]
fn replay_verify_names_the_call_whose_inputs_changed() {
    let dir = tempdir();
    let log = fly(dir.path());
    // The fleet plan's inputs with UAV 0 starting half a metre further east.
    let changed = dir.path().join("changed.mcap");
    let mut edits = 0;
    rewrite(&log, &changed, |_topic, bytes| {
        let mut env = protocol::codec::decode(&bytes).expect("decodes");
        if let Body::PlanningRecord(p) = &mut env.body
            && p.planner == coordinator::run::EGA_FLEET_PLANNER
        {
            let mut input: coordinator::FleetPlanInput =
                protocol::codec::decode_value(&p.inputs).expect("fleet plan input");
            input.starts[0].x += 0.5;
            p.inputs = protocol::codec::encode_value(&input).expect("encodes");
            edits += 1;
            return protocol::codec::encode(&env).expect("encodes");
        }
        bytes
    });
    assert_eq!(edits, 1, "one fleet planning record");
    let out = run(
        dir.path(),
        &["replay", "--verify", s(&changed)],
        Duration::from_secs(120),
    );
    assert!(!out.success(), "a changed input must fail:\n{}", out.stdout);
    let differs: Vec<&str> = out
        .stdout
        .lines()
        .filter(|l| l.starts_with("DIFFERS") || l.starts_with("BROKEN") || l.starts_with("FAILED "))
        .collect();
    assert_eq!(differs.len(), 1, "exactly one call:\n{}", out.stdout);
    assert!(
        differs[0].starts_with("DIFFERS  ega.fleet call 0 from coordinator"),
        "{}",
        out.stdout
    );
    assert!(
        out.stdout.contains("outputs."),
        "names what differed:\n{}",
        out.stdout
    );
    // The mission rebuilt from the log makes the record the log should hold.
    assert!(
        out.stdout
            .contains("a PlanningRecord at 0.000 s, differs from the logged one"),
        "{}",
        out.stdout
    );

    let out = run(
        dir.path(),
        &["replay", "--verify", "--json", s(&changed)],
        Duration::from_secs(120),
    );
    assert!(!out.success());
    let v: serde_json::Value = serde_json::from_str(&out.stdout).expect("JSON");
    assert_eq!(v["ok"], false);
    let failures = v["failures"].as_array().expect("failures");
    assert_eq!(failures.len(), 1);
    assert_eq!(failures[0]["planner"], "ega.fleet");
    assert_eq!(failures[0]["call_id"], 0);
    assert_eq!(failures[0]["verdict"], "mismatch");

    // The inputs cut short by one byte: the record no longer decodes, which fails
    // the verification and names the call too.
    let cut = dir.path().join("cut.mcap");
    rewrite(&log, &cut, |_topic, bytes| {
        let mut env = protocol::codec::decode(&bytes).expect("decodes");
        if let Body::PlanningRecord(p) = &mut env.body
            && p.planner == coordinator::run::EGA_FLEET_PLANNER
        {
            p.inputs.pop();
            return protocol::codec::encode(&env).expect("encodes");
        }
        bytes
    });
    let out = run(
        dir.path(),
        &["replay", "--verify", s(&cut)],
        Duration::from_secs(120),
    );
    assert!(!out.success(), "{}", out.stdout);
    assert!(
        out.stdout
            .contains("BROKEN   ega.fleet call 0 from coordinator (uav -, sim 0.00 s): record does not decode: inputs"),
        "{}",
        out.stdout
    );
}

#[test]
fn replay_publishes_every_wire_message() {
    replay_onto(Some(&format!("replay-test-{}", std::process::id())));
}

/// Without `--fleet` a replay publishes under a fleet id of its own, never the
/// recorded one a live fleet may still fly under.
#[test]
fn replay_takes_a_fleet_id_of_its_own_by_default() {
    replay_onto(None);
}

/// Replays a fresh flight's log onto a zenoh router, `--fleet fleet` or none, and
/// checks every wire message arrives under the fleet id it should.
fn replay_onto(fleet: Option<&str>) {
    use protocol::transport::zenoh::{ZenohOptions, free_loopback_endpoint};
    use protocol::transport::{TransportConfig, open};
    let dir = tempdir();
    let log = fly(dir.path());
    let reader = LogReader::open(&log).expect("log");
    let wire = reader.summary().expect("summary").wire_messages;
    let recorded = reader
        .metadata()
        .get("fleet")
        .cloned()
        .expect("a recorded fleet");
    // Without --fleet the id is the replay's to choose: listen to every fleet.
    let pattern = match fleet {
        Some(f) => protocol::topic::all(&FleetId::new(f).expect("fleet id")),
        None => protocol::topic::Pattern::parse("agrifleet/**").expect("a pattern"),
    };
    let fleet_of = |topic: &str| topic.split('/').nth(1).unwrap_or_default().to_string();
    let endpoint = free_loopback_endpoint().expect("a free port");
    let bus = open(&TransportConfig::Zenoh(
        ZenohOptions::router().listen(endpoint.clone()),
    ))
    .expect("a zenoh router");
    let sub = bus.subscribe(&pattern).expect("subscribed");
    let child_dir = dir.path().to_path_buf();
    let mut args: Vec<String> = [
        "replay",
        "--fast",
        "--mode",
        "client",
        "--connect",
        &endpoint,
        "--delay",
        "1.5",
        s(&log),
    ]
    .iter()
    .map(|a| a.to_string())
    .collect();
    if let Some(f) = fleet {
        args.extend(["--fleet".to_string(), f.to_string()]);
    }
    let replay = std::thread::spawn(move || {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        run(&child_dir, &a, Duration::from_secs(120))
    });
    let mut got = 0u64;
    let deadline = Instant::now() + Duration::from_secs(60);
    while got < wire && Instant::now() < deadline {
        if let Some(d) = sub
            .recv_timeout(Duration::from_millis(200))
            .expect("subscription open")
        {
            let published = fleet_of(&d.topic);
            match fleet {
                Some(f) => assert_eq!(published, f, "{}", d.topic),
                None => assert!(
                    published != recorded && published.ends_with("-replay"),
                    "{} (recorded as {recorded})",
                    d.topic
                ),
            }
            protocol::codec::decode(&d.payload).expect("recorded bytes decode");
            got += 1;
        }
    }
    let out = replay.join().expect("the replay thread");
    assert!(out.success(), "{}\n{}", out.stdout, out.stderr);
    assert!(
        out.stdout.contains(&format!("published {wire} messages")),
        "{}",
        out.stdout
    );
    assert_eq!(got, wire, "every wire message of the log arrives");
}

#[test]
fn bench_latency_reads_the_log() {
    let dir = tempdir();
    let log = fly(dir.path());
    let out = run(
        dir.path(),
        &[
            "bench",
            "latency",
            s(&log),
            "--json",
            "--out",
            "latency.json",
        ],
        Duration::from_secs(60),
    );
    assert!(out.success(), "{}", out.stderr);
    let v: serde_json::Value = serde_json::from_str(&out.stdout).expect("JSON");
    assert!(
        v["command"]
            .as_str()
            .is_some_and(|c| c.starts_with("agrifleet bench latency"))
    );
    assert!(v["reports"].is_u64() && v["applications"].is_u64());
    assert!(dir.path().join("latency.json").exists());
}

#[test]
fn bench_table51_writes_the_table_with_every_row() {
    let dir = tempdir();
    let out = run(
        dir.path(),
        &[
            "bench", "table51", "--seeds", "1", "--random", "0", "--out", "t51", "-q",
        ],
        Duration::from_secs(600),
    );
    assert!(out.success(), "{}\n{}", out.stdout, out.stderr);
    assert!(
        out.stdout
            .contains("$ agrifleet bench table51 --seeds 1 --random 0 --out t51 -q"),
        "{}",
        out.stdout
    );
    let t51 = dir.path().join("t51");
    for f in ["table51.md", "table51.json", "table51_paper.svg"] {
        assert!(t51.join(f).exists(), "{f} is written");
    }
    let v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(t51.join("table51.json")).expect("table51.json reads"),
    )
    .expect("table51.json parses");
    let rows: Vec<&str> = v["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .map(|r| r["planner"].as_str().expect("a planner name"))
        .collect();
    assert_eq!(
        rows,
        baselines::TABLE_ROWS,
        "a row per planner, in the paper's order, its EGA row as two"
    );
    let md = std::fs::read_to_string(t51.join("table51.md")).expect("md");
    for row in baselines::TABLE_ROWS {
        assert!(md.contains(&format!("| {row} |")), "{row} in the Markdown");
    }
}

#[test]
fn bench_replan_quick_compares_repair_with_astar() {
    let dir = tempdir();
    let out = run(
        dir.path(),
        &["bench", "replan", "--quick", "--json"],
        Duration::from_secs(300),
    );
    assert!(out.success(), "{}\n{}", out.stdout, out.stderr);
    let v: serde_json::Value = serde_json::from_str(&out.stdout).expect("JSON");
    assert_eq!(v["same_cost"], true);
    for key in ["median_repair_ms", "median_astar_ms", "speedup"] {
        assert!(v[key].is_number(), "{key}: {}", out.stdout);
    }
    assert!(v["near_goal"]["events"].as_u64().is_some_and(|n| n > 0));
    assert_eq!(v["command"], "agrifleet bench replan --quick --json");
    let out = run(
        dir.path(),
        &["bench", "replan", "--quick"],
        Duration::from_secs(300),
    );
    assert!(out.success());
    assert!(out.stdout.starts_with("$ agrifleet bench replan --quick"));
    assert!(
        out.stdout
            .contains("| obstacle sensed near the goal (bad case) |")
    );
}
