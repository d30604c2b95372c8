//! The values of `scripts/hostile-scenarios.py` that once made `agrifleet plan` run
//! without a bound are refused at load time, naming the file and the key.

use scenarios::{Scenario, find_shipped};

/// The harness's hostile numbers, as written into the file.
const HOSTILE: [&str; 12] = [
    "0",
    "-1",
    "1e-12",
    "1e-300",
    "1e12",
    "1e300",
    "nan",
    "inf",
    "-inf",
    "1000000000000",
    "4294967295",
    "9223372036854775807",
];

/// `text` with the value of the first line starting `key = ` replaced by `value`.
fn with_value(text: &str, key: &str, value: &str) -> String {
    let prefix = format!("{key} = ");
    let mut done = false;
    let lines: Vec<String> = text
        .lines()
        .map(|l| match l.strip_prefix(&prefix) {
            Some(_) if !done => {
                done = true;
                format!("{prefix}{value}")
            }
            _ => l.to_string(),
        })
        .collect();
    assert!(done, "no line `{prefix}...`");
    lines.join("\n")
}

fn assert_refused(shipped: &str, table_key: &str, line_key: &str, value: &str) {
    let s = find_shipped(shipped).expect("a shipped scenario");
    let text = with_value(s.text, line_key, value);
    let err = match Scenario::parse(&text, s.file_name) {
        Ok(_) => panic!("{}: {table_key} = {value} loaded", s.file_name),
        Err(e) => e,
    };
    let msg = err.to_string();
    assert_eq!(err.key(), Some(table_key), "{table_key} = {value}: {msg}");
    assert_eq!(err.file(), s.file_name, "{msg}");
    assert!(
        msg.starts_with(&format!("{}:", s.file_name)) && msg.contains(&format!("key {table_key}:")),
        "{msg}"
    );
    assert!(err.line().is_some(), "{msg}");
}

#[test]
fn every_hostile_swath_width_is_refused() {
    for file in ["02_small_orchard", "05_large_farm_16_uavs"] {
        for v in HOSTILE {
            assert_refused(file, "fleet.swath_width_m", "swath_width_m", v);
        }
    }
}

#[test]
fn every_hostile_turn_limit_is_refused() {
    for file in ["02_small_orchard", "04_paper_experiment"] {
        for v in HOSTILE {
            assert_refused(file, "fleet.max_turn_deg", "max_turn_deg", v);
        }
    }
}

#[test]
fn the_smallest_allowed_values_still_load() {
    let s = find_shipped("02_small_orchard").expect("shipped");
    let text = with_value(s.text, "max_turn_deg", &scenarios::MIN_TURN_DEG.to_string());
    let text = with_value(&text, "swath_width_m", "0.5");
    let sc = Scenario::parse(&text, s.file_name).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(sc.fleet().max_turn_deg, scenarios::MIN_TURN_DEG);
    assert_eq!(
        sc.fleet().swath_width_m,
        scenarios::MIN_SWATH_CELLS * sc.field().cell_size_m
    );
}

#[test]
fn a_route_of_too_many_points_or_too_long_to_sweep_is_refused() {
    let s = find_shipped("05_large_farm_16_uavs").expect("shipped");
    let old = "route = [[1050.0, 1450.0], [1950.0, 1450.0]]";
    let footprint = "footprint = { shape = \"circle\", radius = 6.0 }";
    assert!(
        s.text.contains(old) && s.text.contains(footprint),
        "the sprayer"
    );
    let there_and_back = |n: usize| {
        let points: Vec<&str> = (0..n)
            .map(|k| ["[1050.0, 1450.0]", "[1950.0, 1450.0]"][k % 2])
            .collect();
        format!("route = [{}]", points.join(", "))
    };
    let too_many = s.text.replace(old, &there_and_back(100_000));
    // A 100 m footprint swept 100 times across the field.
    let too_long = s.text.replace(old, &there_and_back(100)).replace(
        footprint,
        "footprint = { shape = \"circle\", radius = 100.0 }",
    );
    for (text, says) in [(too_many, "2 to 2000 points"), (too_long, "sweeps")] {
        let err = Scenario::parse(&text, s.file_name).expect_err("refused");
        let msg = err.to_string();
        assert_eq!(err.key(), Some("equipment[2].route"), "{msg}");
        assert!(
            msg.starts_with(s.file_name) && err.line().is_some(),
            "{msg}"
        );
        assert!(msg.contains(says), "{msg}");
    }
}

#[test]
fn a_route_may_start_outside_only_while_the_footprint_touches_the_field() {
    // The orchard's tractor is 4 m long (x from -2 to 2 about its reference point):
    // at x = -2 its front touches the west edge, it drives in from the lane beside the
    // field; at x = -2.5 it is wholly outside, and the point is refused.
    let s = find_shipped("02_small_orchard").expect("shipped");
    let old = "route = [[2.0, 30.0], [118.0, 30.0]]";
    assert!(s.text.contains(old), "the tractor");
    let touching = s.text.replace(old, "route = [[-2.0, 30.0], [118.0, 30.0]]");
    let sc = Scenario::parse(&touching, s.file_name).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(sc.equipment()[0].event.route[0].x, -2.0);
    let beyond = s.text.replace(old, "route = [[-2.5, 30.0], [118.0, 30.0]]");
    let err = Scenario::parse(&beyond, s.file_name).expect_err("refused");
    let msg = err.to_string();
    assert_eq!(err.key(), Some("equipment[0].route[0]"), "{msg}");
    assert!(
        err.line().is_some() && msg.contains("does not reach it"),
        "{msg}"
    );
}

#[test]
fn local_search_passes_and_the_interest_weight_are_bounded() {
    // 02's `[planner.ega]` sets `max_generations`; the new keys go on the next line.
    let s = find_shipped("02_small_orchard").expect("a shipped scenario");
    for (line, key) in [
        ("local_search = 1001", "planner.ega.local_search"),
        (
            "weights = { interest = -1.0 }",
            "planner.ega.weights.interest",
        ),
    ] {
        let text = s.text.replace(
            "max_generations = 150",
            &format!("max_generations = 150\n{line}"),
        );
        let err = Scenario::parse(&text, s.file_name).expect_err(line);
        assert_eq!(err.key(), Some(key), "{err}");
        assert!(err.line().is_some(), "{err}");
    }
    let text = s.text.replace(
        "max_generations = 150",
        "max_generations = 150\nlocal_search = 20",
    );
    let loaded = Scenario::parse(&text, s.file_name).expect("20 passes load");
    assert_eq!(loaded.planner().ega.local_search, 20);
}

#[test]
fn the_climb_keys_are_bounded_and_named() {
    // 02's tractor and fleet end with the lines the edits below replace.
    let s = find_shipped("02_small_orchard").expect("a shipped scenario");
    for (from, to, key) in [
        (
            "max_altitude_m = 15.0",
            "max_altitude_m = 3.0",
            "fleet.max_altitude_m",
        ),
        (
            "max_altitude_m = 15.0",
            "max_altitude_m = 121.0",
            "fleet.max_altitude_m",
        ),
        (
            "max_altitude_m = 15.0",
            "max_altitude_m = 15.0\nclimb_rate_mps = 0.0",
            "fleet.climb_rate_mps",
        ),
        (
            "height_m = 4.0\n",
            "height_m = -1.0\n",
            "equipment[0].height_m",
        ),
    ] {
        assert!(s.text.contains(from), "02 has `{from}`");
        let text = s.text.replacen(from, to, 1);
        let err = Scenario::parse(&text, s.file_name).expect_err(to);
        assert_eq!(err.key(), Some(key), "{err}");
        assert!(err.line().is_some(), "{err}");
    }
    let loaded = Scenario::parse(s.text, s.file_name).expect("02 loads");
    let fleet = loaded.fleet();
    assert_eq!((fleet.altitude_m, fleet.max_altitude_m), (4.0, 15.0));
    assert_eq!(fleet.climb_rate_mps, 3.0, "the default rate");
    assert_eq!(loaded.equipment()[0].event.height_m, Some(4.0));
    // Without the key a fleet never climbs.
    let text = s.text.replacen("max_altitude_m = 15.0", "", 1);
    let loaded = Scenario::parse(&text, s.file_name).expect("loads");
    assert_eq!(loaded.fleet().max_altitude_m, 4.0);
}
