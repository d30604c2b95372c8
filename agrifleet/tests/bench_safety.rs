//! `agrifleet bench safety` on the real binary: fleets in the order asked for whatever
//! thread finished first, the exit status of `--require-safe` and the files of
//! `--write-failing` agreeing with the lines, and every file written loading as a
//! scenario. No test here depends on which fleets are safe.

use std::time::Duration;

mod common;
use common::run;

#[test]
fn the_sweep_reports_each_fleet_in_order_and_writes_the_failing_ones() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = run(
        dir.path(),
        &[
            "bench",
            "safety",
            "--seeds",
            "5,3",
            "--jobs",
            "2",
            "--json",
            "--require-safe",
            "--write-failing",
            "failing",
        ],
        Duration::from_secs(600),
    );
    let v: serde_json::Value = serde_json::from_str(&out.stdout)
        .unwrap_or_else(|e| panic!("JSON ({e}):\n{}\n{}", out.stdout, out.stderr));
    let fleets = v["fleets"].as_array().expect("a list of fleets");
    let labels: Vec<&str> = fleets.iter().filter_map(|f| f["label"].as_str()).collect();
    assert_eq!(labels, ["seed 5", "seed 3"]);
    let mut unsafe_names = Vec::new();
    for f in fleets {
        let missed = f["missed"].as_array().expect("missed targets");
        assert_eq!(f["safe"].as_bool(), Some(missed.is_empty()), "{f}");
        assert!(f["outcome"].is_string() || f["error"].is_string(), "{f}");
        if !missed.is_empty() {
            unsafe_names.push(format!("{}.toml", f["name"].as_str().expect("a name")));
        }
    }
    let safe = v["summary"]["safe"].as_u64().expect("a count");
    assert_eq!(safe as usize, fleets.len() - unsafe_names.len());
    assert_eq!(
        out.code,
        Some(if unsafe_names.is_empty() { 0 } else { 1 }),
        "--require-safe: {}",
        out.stderr
    );
    let mut written: Vec<String> = std::fs::read_dir(dir.path().join("failing"))
        .expect("the folder is made")
        .map(|e| {
            e.expect("an entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    written.sort();
    unsafe_names.sort();
    assert_eq!(written, unsafe_names);
    for name in &written {
        scenarios::Scenario::load(dir.path().join("failing").join(name))
            .unwrap_or_else(|e| panic!("{name} does not load: {e}"));
    }
}
