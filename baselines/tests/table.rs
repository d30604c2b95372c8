//! The table runner and its writers on a small map: a row per planner, JSON that
//! parses back, Markdown and SVG that name every planner.

mod common;

use baselines::report::from_json;
use baselines::{
    ExternalPlanners, FnPlanner, PAPER_ROWS, PlanOutcome, TableMap, paper_lineup, run_table,
    to_json, to_markdown, to_svg,
};

#[test]
fn table_has_a_row_per_planner_and_round_trips_through_json() {
    let open = common::open_map();
    let wall = common::wall_map();
    // Stand-ins for the rows other crates provide: one straight-line "EGA" (fails
    // on the wall map) and one that returns nothing.
    let ega = FnPlanner::new("EGA", |p: &baselines::Problem, _| {
        PlanOutcome::success(vec![p.start(), p.goal()], 1, None)
    });
    let idstar = FnPlanner::new("ID*", |_: &baselines::Problem, _| PlanOutcome::default());
    let planners = paper_lineup(ExternalPlanners {
        ega_paper: None,
        ega: Some(Box::new(ega)),
        idstar: Some(Box::new(idstar)),
        ega_idstar: None,
    });
    assert_eq!(planners.len(), 11);
    let maps = [
        TableMap::new("open", open.clone()),
        TableMap::new("wall", wall),
    ];
    let table = run_table(&planners, &maps, &[0, 1]);

    assert_eq!(table.rows.len(), planners.len());
    assert_eq!(table.runs.len(), planners.len() * 2 * 2);
    assert_eq!(table.rows_by_map.len(), 2);
    let names: Vec<&str> = table.rows.iter().map(|r| r.planner.as_str()).collect();
    let expected: Vec<&str> = PAPER_ROWS
        .iter()
        .copied()
        .filter(|n| *n != "EGA+ID*")
        .collect();
    assert_eq!(names, expected);
    for m in &table.maps {
        assert!(m.reference_length_m.is_some(), "{}", m.name);
    }
    let row = |n: &str| table.rows.iter().find(|r| r.planner == n).expect("row");
    assert_eq!(row("A*").feasible_rate, 1.0);
    assert_eq!(row("A*+DWA").success_rate, 1.0);
    assert_eq!(
        row("EGA").feasible_rate,
        0.5,
        "the straight line fails on the wall map"
    );
    assert_eq!(row("ID*").feasible_rate, 0.0);
    assert!(row("A*").length_ratio.as_ref().expect("ratio").min >= 1.0 - 1e-9);
    assert!(row("GA").curve.is_some() && row("A*").curve.is_none());
    assert!(row("A*").time_s.as_ref().expect("time").n == 4);

    let json = to_json(&table).expect("json");
    let value: serde_json::Value = serde_json::from_str(&json).expect("valid JSON");
    assert_eq!(
        value["rows"].as_array().map(|a| a.len()),
        Some(planners.len())
    );
    assert_eq!(from_json(&json).expect("parses back"), table);

    let md = to_markdown(&table);
    for n in &names {
        assert!(
            md.contains(&format!("| {n} |")),
            "{n} missing from the Markdown"
        );
    }
    let svg = to_svg(&table, 0, &open);
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.matches("<polyline").count() >= planners.len() - 1);
}
