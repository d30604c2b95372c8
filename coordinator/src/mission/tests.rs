//! The mission driven by hand: no bus, no process, no thread.

use super::*;
use protocol::msg::{Coverage, FreeGround, Plan, PlanningRecord, Region, StepDone};

/// Two UAVs over a 24 m x 12 m field with a post in the middle; a short EGA.
const FIELD: &str = r#"
name = "mission_unit"
seed = 3
time_factor = 1.0

[field]
width_m = 24.0
height_m = 12.0
cell_size_m = 1.0

[[obstacles]]
name = "post"
shape = "rect"
min = [11.0, 5.0]
max = [13.0, 7.0]

[fleet]
count = 2
starts = [[1.5, 1.5], [22.5, 1.5]]
cruise_speed_mps = 4.0
max_turn_deg = 90.0
sensor_radius_m = 6.0
swath_width_m = 4.0
safety_margin_m = 1.0

[mission]
kind = "coverage"
max_sim_s = 60.0

[planner.ega]
population = 12
max_generations = 8
"#;

const STEP_S: f64 = 0.5;

fn mission() -> Mission {
    let scenario = scenarios::Scenario::parse(FIELD, "mission_unit.toml").expect("scenario");
    Mission::new(scenario, STEP_S, 1.0).expect("mission")
}

fn hello(uav: UavId) -> Input {
    Input::Hello(AgentHello {
        uav,
        pid: 1,
        host: "test".into(),
        software_version: "0".into(),
        position: None,
        nonce: 1,
    })
}

/// A mission with both UAVs joined and started; returns what it published.
fn started() -> (Mission, Vec<(f64, Body)>) {
    let mut m = mission();
    m.handle(hello(0));
    m.handle(hello(1));
    let mut out = Vec::new();
    m.start(&mut out, &Inline).expect("start");
    (m, out)
}

/// Telemetry of `uav` closing `tick` at `position`, having covered `cells`.
fn telemetry(
    uav: UavId,
    tick: u64,
    position: Point,
    state: FlightState,
    cells: &[Cell],
    last_report_seq: Option<u64>,
) -> Input {
    Input::Telemetry(Telemetry {
        uav,
        position: [position.x, position.y],
        altitude_m: 5.0,
        velocity: [0.0, 0.0],
        heading_rad: 0.0,
        battery: 1.0,
        plan_version: 1,
        progress_m: 0.0,
        covered: Region::from_cells(cells.iter().map(|c| [c.x, c.y])),
        state,
        min_clearance_m: 3.0,
        distance_m: tick as f64,
        energy_j: 10.0 * tick as f64,
        step: Some(StepDone {
            tick,
            last_report_seq,
            messages_published: 2 * tick,
            collisions: 0,
            max_turn_rad: 0.1,
            replans: 0,
            obstacle_reports: 0,
            stop_turns: 0,
            last: false,
            dropped: Default::default(),
        }),
    })
}

fn report(reporter: UavId, seq: u64, added: &[Cell], motion: ObstacleMotion) -> Input {
    Input::ObstacleReport {
        msg: MessageRef {
            sender: format!("uav-{reporter}"),
            seq,
        },
        report: ObstacleReport {
            reporter,
            added: Region::from_cells(added.iter().map(|c| [c.x, c.y])),
            cleared: Region::default(),
            sensed_sim_s: 0.0,
            motion,
        },
    }
}

fn start_of(m: &Mission, uav: UavId) -> Point {
    m.scenario.fleet().starts[uav as usize]
}

/// Flies one tick in which every live UAV stays at its start and covers nothing.
fn idle_tick(m: &mut Mission, out: &mut Vec<(f64, Body)>) {
    let (_, clock) = m.begin_tick().expect("stage").expect("a live agent");
    let tick = clock.step.expect("lock-step").tick;
    for u in m.stragglers() {
        let p = start_of(m, u);
        m.handle(telemetry(u, tick, p, FlightState::Flying, &[], None));
    }
    assert!(m.tick_complete());
    m.end_tick(out, &Inline).expect("end_tick");
}

fn plans(out: &[(f64, Body)]) -> Vec<&Plan> {
    out.iter()
        .filter_map(|(_, b)| match b {
            Body::Plan(p) => Some(p),
            _ => None,
        })
        .collect()
}

fn records(out: &[(f64, Body)]) -> Vec<&PlanningRecord> {
    out.iter()
        .filter_map(|(_, b)| match b {
            Body::PlanningRecord(r) => Some(r),
            _ => None,
        })
        .collect()
}

fn field_updates(out: &[(f64, Body)]) -> Vec<&FieldUpdate> {
    out.iter()
        .filter_map(|(_, b)| match b {
            Body::FieldUpdate(f) => Some(f),
            _ => None,
        })
        .collect()
}

fn region_cells(m: &Mission, uav: UavId) -> Vec<Cell> {
    m.plan()
        .partition
        .region_cells(uav as usize)
        .into_iter()
        .filter(|c| m.refinement.grid().is_free(*c))
        .collect()
}

/// Ends a mission that is over and returns its report.
fn finish(m: &mut Mission) -> MissionReport {
    let mut out = Vec::new();
    m.finish(&mut out, 10, 0.0, Default::default())
        .expect("finish");
    let status = out.iter().find_map(|(_, b)| match b {
        Body::MissionStatus(s) => Some(s),
        _ => None,
    });
    assert_eq!(
        status
            .and_then(|s| s.summary.as_ref())
            .map(|s| s.messages_published),
        Some(12),
        "the summary counts the final coverage and status"
    );
    m.report(&RunFigures::default()).expect("report")
}

#[test]
fn admits_the_expected_uavs_once_each() {
    let mut m = mission();
    assert_eq!(m.expected(), &[0, 1]);
    m.handle(hello(1));
    m.handle(hello(7));
    m.handle(hello(1));
    assert_eq!(m.missing(), vec![0]);
    assert!(!m.all_joined());
    m.handle(hello(0));
    assert!(m.all_joined());
    // Hellos once the mission runs change nothing.
    let mut out = Vec::new();
    m.start(&mut out, &Inline).expect("start");
    m.handle(hello(0));
    assert_eq!(m.stage(), Stage::Between);
}

#[test]
fn start_publishes_the_field_the_plans_and_running() {
    let (m, out) = started();
    assert!(matches!(&out[0].1, Body::FieldMap(f) if f.field_version == 0));
    let recs = records(&out);
    assert_eq!(recs.len(), 1);
    assert_eq!(recs[0].planner, EGA_FLEET_PLANNER);
    assert_eq!(recs[0].call_id, 0);
    let plans = plans(&out);
    assert_eq!(plans.iter().map(|p| p.uav).collect::<Vec<_>>(), vec![0, 1]);
    assert!(
        plans
            .iter()
            .all(|p| p.plan_version == 1 && !p.route.is_empty())
    );
    assert!(matches!(
        out.last(),
        Some((
            _,
            Body::MissionStatus(MissionStatus {
                phase: MissionPhase::Running,
                ..
            })
        ))
    ));
    assert!(m.plan().cells_to_cover > 0);
}

#[test]
fn a_tick_closes_once_telemetry_and_every_report_it_names_are_in() {
    let (mut m, _) = started();
    let (t0, clock) = m.begin_tick().expect("stage").expect("live");
    assert_eq!(t0, 0.0);
    let step = clock.step.expect("lock-step");
    assert_eq!((step.tick, step.step_s), (1, STEP_S));
    assert_eq!(step.barrier.agents, vec![0, 1]);
    assert_eq!(step.barrier.plans, vec![(0, 1), (1, 1)]);
    // Telemetry of another tick does not close this one.
    m.handle(telemetry(
        0,
        2,
        start_of(&m, 0),
        FlightState::Flying,
        &[],
        None,
    ));
    assert_eq!(m.stragglers(), vec![0, 1]);
    m.handle(telemetry(
        0,
        1,
        start_of(&m, 0),
        FlightState::Flying,
        &[],
        Some(4),
    ));
    m.handle(telemetry(
        1,
        1,
        start_of(&m, 1),
        FlightState::Flying,
        &[],
        None,
    ));
    assert_eq!(
        m.stragglers(),
        vec![0],
        "uav-0 names a report not yet received"
    );
    assert!(!m.tick_complete());
    m.handle(report(0, 4, &[], ObstacleMotion::Static));
    assert!(m.tick_complete());
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    // The next clock waits for that report and relays where the UAVs ended.
    let (_, clock) = m.begin_tick().expect("stage").expect("live");
    let step = clock.step.expect("lock-step");
    assert_eq!(step.barrier.reports, vec![(0, 4)]);
    assert_eq!(
        step.peers.iter().map(|p| p.uav).collect::<Vec<_>>(),
        vec![0, 1]
    );
}

#[test]
fn a_straggler_is_dropped_and_its_cells_go_to_the_others() {
    let (mut m, _) = started();
    let lost_cells = region_cells(&m, 1);
    m.begin_tick().expect("stage").expect("live");
    m.handle(telemetry(
        0,
        1,
        start_of(&m, 0),
        FlightState::Flying,
        &[],
        None,
    ));
    assert!(!m.tick_complete());
    m.drop_stragglers();
    assert!(m.tick_complete());
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    let plans = plans(&out);
    assert_eq!(plans.len(), 1, "uav-0 replans with uav-1's cells");
    assert_eq!((plans[0].uav, plans[0].plan_version), (0, 2));
    assert_eq!(plans[0].reason, PlanReason::FieldChanged);
    let region: BTreeSet<[u32; 2]> = plans[0].region.cells().collect();
    assert!(lost_cells.iter().all(|c| region.contains(&[c.x, c.y])));
    assert_eq!(records(&out)[0].planner, EGA_REMAINDER_PLANNER);
    assert_eq!(records(&out)[0].call_id, 1);
    // Only uav-0 is released from now on.
    let (_, clock) = m.begin_tick().expect("stage").expect("live");
    assert_eq!(clock.step.expect("lock-step").barrier.agents, vec![0]);
}

#[test]
fn coverage_is_credited_in_uav_order_once_per_cell() {
    let (mut m, _) = started();
    let shared = Cell::new(5, 1);
    m.begin_tick().expect("stage").expect("live");
    // uav-1's telemetry arrives first; the shared cell still goes to uav-0.
    let (p0, p1) = (start_of(&m, 0), start_of(&m, 1));
    m.handle(telemetry(
        1,
        1,
        p1,
        FlightState::Flying,
        &[shared, Cell::new(20, 1)],
        None,
    ));
    m.handle(telemetry(
        0,
        1,
        p0,
        FlightState::Flying,
        &[Cell::new(1, 1), shared],
        None,
    ));
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    assert_eq!(m.covered_by.get(&0), Some(&2));
    assert_eq!(m.covered_by.get(&1), Some(&1));
    assert_eq!(m.progress().covered, 3);
    // Coverage goes out every fourth tick.
    for _ in 0..3 {
        idle_tick(&mut m, &mut out);
    }
    let coverage: Vec<&Coverage> = out
        .iter()
        .filter_map(|(_, b)| match b {
            Body::Coverage(c) => Some(c),
            _ => None,
        })
        .collect();
    assert_eq!(coverage.len(), 1);
    assert_eq!(coverage[0].covered_cells, 3);
    assert_eq!(coverage[0].per_uav.len(), 2);
}

#[test]
fn static_reports_merge_in_reporter_order_and_moving_ones_do_not() {
    let (mut m, _) = started();
    m.begin_tick().expect("stage").expect("live");
    let (a, b, c) = (Cell::new(3, 9), Cell::new(4, 9), Cell::new(18, 9));
    m.handle(report(1, 7, &[c], ObstacleMotion::Static));
    m.handle(report(0, 9, &[b], ObstacleMotion::Static));
    m.handle(report(0, 3, &[a], ObstacleMotion::Static));
    m.handle(report(
        0,
        10,
        &[Cell::new(6, 9)],
        ObstacleMotion::Moving {
            velocity: [1.0, 0.0],
            position: [6.5, 9.5],
            track: 1,
            height_m: None,
        },
    ));
    // An obstacle of the base field cannot be cleared by a report.
    m.handle(Input::ObstacleReport {
        msg: MessageRef {
            sender: "uav-1".into(),
            seq: 8,
        },
        report: ObstacleReport {
            reporter: 1,
            added: Region::default(),
            cleared: Region::from_cells([[11, 5]]),
            sensed_sim_s: 0.0,
            motion: ObstacleMotion::Static,
        },
    });
    for u in [0, 1] {
        let p = start_of(&m, u);
        m.handle(telemetry(u, 1, p, FlightState::Flying, &[], None));
    }
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    let updates = field_updates(&out);
    assert_eq!(updates.len(), 1);
    assert_eq!(updates[0].field_version, 1);
    let merged: Vec<(String, u64)> = updates[0]
        .merged
        .iter()
        .map(|r| (r.sender.clone(), r.seq))
        .collect();
    assert_eq!(
        merged,
        vec![
            ("uav-0".to_string(), 3),
            ("uav-0".to_string(), 9),
            ("uav-1".to_string(), 7),
            ("uav-1".to_string(), 8),
        ]
    );
    let added: Vec<[u32; 2]> = updates[0].added.cells().collect();
    assert_eq!(added, vec![[3, 9], [4, 9], [18, 9]]);
    assert_eq!(updates[0].cleared.cells().count(), 0);
    assert!(!m.known_field().is_free(a) && m.known_field().is_free(Cell::new(6, 9)));
    assert!(!m.known_field().is_free(Cell::new(11, 5)));
}

#[test]
fn a_change_on_a_route_replans_it_at_most_once_per_interval() {
    let (mut m, _) = started();
    // A wall across the middle of uav-0's region, on its route.
    let route_cell = |m: &Mission| {
        let p = m.plan().uavs[0].route[m.plan().uavs[0].route.len() / 2];
        m.known_field().cell_at(p).expect("route inside the field")
    };
    let mut out = Vec::new();
    let mut replans_at = Vec::new();
    for tick in 1..=14u64 {
        m.begin_tick().expect("stage").expect("live");
        if tick <= 12 {
            let c = route_cell(&m);
            m.handle(report(0, tick, &[c], ObstacleMotion::Static));
        }
        for u in [0, 1] {
            let p = start_of(&m, u);
            let seq = (u == 0 && tick <= 12).then_some(tick);
            m.handle(telemetry(u, tick, p, FlightState::Flying, &[], seq));
        }
        out.clear();
        m.end_tick(&mut out, &Inline).expect("end_tick");
        if let Some(p) = plans(&out).into_iter().find(|p| p.uav == 0) {
            assert_eq!(p.plan_version, replans_at.len() as u64 + 2);
            assert!(
                records(&out)
                    .iter()
                    .any(|r| r.planner == EGA_REMAINDER_PLANNER && r.uav == Some(0)),
                "a replan is recorded"
            );
            replans_at.push(m.sim_s);
        }
    }
    assert_eq!(
        replans_at.first(),
        Some(&STEP_S),
        "the first change replans at once"
    );
    assert!(replans_at.len() >= 2, "replans at {replans_at:?}");
    assert!(
        replans_at
            .windows(2)
            .all(|w| w[1] - w[0] >= GLOBAL_REPLAN_INTERVAL_S),
        "replans at {replans_at:?}"
    );
}

#[test]
fn covering_every_cell_completes_the_mission() {
    let (mut m, _) = started();
    let mut out = Vec::new();
    m.begin_tick().expect("stage").expect("live");
    for u in [0, 1] {
        let cells = region_cells(&m, u);
        let p = start_of(&m, u);
        m.handle(telemetry(u, 1, p, FlightState::Flying, &cells, None));
    }
    m.end_tick(&mut out, &Inline).expect("end_tick");
    assert!(m.is_over());
    let r = finish(&mut m);
    assert_eq!(r.outcome, "completed");
    assert_eq!(r.coverage_fraction, 1.0);
    assert_eq!(r.cells_covered, r.cells_to_cover);
    assert_eq!(r.ticks, 1);
    assert_eq!(r.per_uav.len(), 2);
    assert!(r.per_uav.iter().all(|u| !u.lost && u.covered_cells > 0));
}

/// Flies one tick in which each UAV reports `cells(m, uav)` covered; the mission
/// must be over after it. Returns its report and its last coverage message.
fn covering_in_one_tick(cells: impl Fn(&Mission, UavId) -> Vec<Cell>) -> (MissionReport, Coverage) {
    let (mut m, _) = started();
    m.begin_tick().expect("stage").expect("live");
    for u in [0, 1] {
        let p = start_of(&m, u);
        m.handle(telemetry(u, 1, p, FlightState::Flying, &cells(&m, u), None));
    }
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    assert!(m.is_over());
    let mut end = Vec::new();
    m.finish(&mut end, 10, 0.0, Default::default())
        .expect("finish");
    let coverage = end.iter().find_map(|(_, b)| match b {
        Body::Coverage(c) => Some(c.clone()),
        _ => None,
    });
    let summary = end.iter().find_map(|(_, b)| match b {
        Body::MissionStatus(s) => s.summary.clone(),
        _ => None,
    });
    let report = m.report(&RunFigures::default()).expect("report");
    assert_eq!(
        summary.map(|s| s.coverage_fraction_of_free),
        Some(report.coverage_fraction_of_free)
    );
    (report, coverage.expect("the final coverage"))
}

#[test]
fn the_free_ground_counts_the_margin_band_and_no_obstacle_cell() {
    // 24 x 12 cells, the post 2 x 2 of them: 284 free cells of G. The 1 m margin
    // around the post is free ground no route may enter.
    let (m, _) = started();
    let g = &m.input.grid;
    let gp = m.refinement.grid();
    assert_eq!(g.free_count(), 284);
    let band: Vec<Cell> = g
        .cells()
        .filter(|c| g.is_free(*c) && !gp.is_free(*c))
        .collect();
    assert_eq!(band.len(), 12, "the band: {band:?}");
    let to_cover = region_cells(&m, 0).len() + region_cells(&m, 1).len();
    assert_eq!(to_cover, 284 - 12);

    // Covering the cells to cover completes the mission and leaves the band unseen.
    let (r, c) = covering_in_one_tick(region_cells);
    assert_eq!(r.coverage_fraction, 1.0);
    assert_eq!((r.free_cells, r.free_cells_covered), (284, 272));
    assert_eq!(r.coverage_fraction_of_free, 272.0 / 284.0);
    assert_eq!(
        c.free_ground,
        FreeGround {
            free_cells: 284,
            covered_cells: 272
        }
    );
    assert_eq!((c.covered_cells, c.total_cells), (272, 272));

    // Swaths over the whole field, the post and the band included: the band counts,
    // the post does not.
    let (r, c) = covering_in_one_tick(|m, u| {
        let mut cells = region_cells(m, u);
        if u == 0 {
            let gp = m.refinement.grid();
            cells.extend(m.input.grid.cells().filter(|c| !gp.is_free(*c)));
        }
        cells
    });
    assert_eq!((r.free_cells, r.free_cells_covered), (284, 284));
    assert_eq!(r.coverage_fraction_of_free, 1.0);
    assert_eq!(c.free_ground.fraction(), 1.0);
    assert_eq!(r.cells_covered, 272, "the band is not a cell to cover");
}

#[test]
fn the_time_limit_fails_the_mission_and_says_why() {
    let (mut m, _) = started();
    let mut out = Vec::new();
    while !m.is_over() {
        idle_tick(&mut m, &mut out);
    }
    assert_eq!(m.sim_s, 60.0);
    let r = finish(&mut m);
    assert_eq!(r.outcome, "failed");
    let failure = r.failure.unwrap_or_default();
    assert!(failure.contains("max_sim_s = 60"), "{failure}");
}

#[test]
fn every_agent_gone_fails_the_mission_and_counts_what_they_sent() {
    let (mut m, _) = started();
    let mut out = Vec::new();
    idle_tick(&mut m, &mut out);
    m.handle(Input::Vanished(0));
    m.handle(Input::Vanished(1));
    assert!(m.begin_tick().expect("stage").is_none());
    assert!(m.is_over());
    let r = finish(&mut m);
    assert_eq!(r.failure.as_deref(), Some("every agent vanished"));
    assert!(r.per_uav.iter().all(|u| u.lost));
    // Each sent 2 messages before its tick-1 telemetry, and that telemetry.
    assert_eq!(m.agents_published(), 6);
}

#[test]
fn agents_gone_mid_tick_leave_their_cells_uncovered() {
    let (mut m, _) = started();
    let mut out = Vec::new();
    m.begin_tick().expect("stage").expect("live");
    m.handle(Input::Vanished(0));
    m.handle(Input::Vanished(1));
    assert!(m.tick_complete());
    m.end_tick(&mut out, &Inline).expect("end_tick");
    assert!(m.is_over());
    let r = finish(&mut m);
    let failure = r.failure.unwrap_or_default();
    assert!(failure.contains("left uncovered"), "{failure}");
}

#[test]
fn the_last_telemetry_after_the_end_gives_the_final_counts() {
    let (mut m, _) = started();
    let mut out = Vec::new();
    m.begin_tick().expect("stage").expect("live");
    for u in [0, 1] {
        let cells = region_cells(&m, u);
        let p = start_of(&m, u);
        m.handle(telemetry(u, 1, p, FlightState::Done, &cells, None));
    }
    m.end_tick(&mut out, &Inline).expect("end_tick");
    m.finish(&mut out, 0, 0.0, Default::default())
        .expect("finish");
    assert_eq!(m.awaiting_last(), vec![0, 1]);
    let Input::Telemetry(mut last) = telemetry(0, 1, start_of(&m, 0), FlightState::Done, &[], None)
    else {
        unreachable!()
    };
    if let Some(s) = last.step.as_mut() {
        s.last = true;
        s.messages_published = 40;
    }
    m.handle(Input::Telemetry(last));
    assert_eq!(m.awaiting_last(), vec![1]);
    assert_eq!(m.agents_published(), 40 + 2 + 1);
    let r = m.report(&RunFigures::default()).expect("report");
    assert_eq!(r.per_uav[0].messages_published, 40);
    assert_eq!(r.per_uav[0].final_state, "Done");
}

#[test]
fn calls_out_of_order_are_errors() {
    let mut m = mission();
    assert!(matches!(
        m.begin_tick(),
        Err(MissionError::Stage {
            call: "begin_tick",
            stage: Stage::Joining
        })
    ));
    assert!(m.report(&RunFigures::default()).is_err());
}

#[test]
fn a_tick_waiting_for_a_straggler_repeats_its_clock_and_the_stragglers_plan() {
    let (mut m, start_out) = started();
    let (t0, clock) = m.begin_tick().expect("stage").expect("live agents");
    let tick = clock.step.as_ref().expect("lock-step").tick;
    m.handle(telemetry(
        0,
        tick,
        start_of(&m, 0),
        FlightState::Flying,
        &[],
        None,
    ));
    assert_eq!(m.stragglers(), vec![1]);
    let mut out = Vec::new();
    m.repeat_for_stragglers(&mut out).expect("in a tick");
    assert_eq!(out.len(), 2, "{out:?}");
    assert_eq!(out[0], (t0, Body::Clock(clock)));
    let plan_1 = plans(&start_out).into_iter().find(|p| p.uav == 1).cloned();
    assert_eq!(plans(&out), vec![&plan_1.expect("uav-1 had a plan")]);
    // Once nobody straggles nothing is repeated.
    m.handle(telemetry(
        1,
        tick,
        start_of(&m, 1),
        FlightState::Flying,
        &[],
        None,
    ));
    let mut again = Vec::new();
    m.repeat_for_stragglers(&mut again).expect("in a tick");
    assert!(again.is_empty());
}

#[test]
fn telemetry_and_reports_sent_again_are_taken_once() {
    let (mut m, _) = started();
    let (_, clock) = m.begin_tick().expect("stage").expect("live agents");
    let tick = clock.step.expect("lock-step").tick;
    let cells = [Cell::new(1, 1), Cell::new(2, 1)];
    let p0 = start_of(&m, 0);
    for _ in 0..2 {
        m.handle(report(0, 4, &[Cell::new(5, 9)], ObstacleMotion::Static));
        m.handle(telemetry(0, tick, p0, FlightState::Done, &cells, Some(4)));
    }
    m.handle(telemetry(
        1,
        tick,
        start_of(&m, 1),
        FlightState::Flying,
        &[],
        None,
    ));
    assert_eq!(
        m.pending_reports.len(),
        1,
        "the report sent again is dropped"
    );
    assert_eq!(
        m.agents[&0].done_ticks, 1,
        "the telemetry sent again is dropped"
    );
    assert!(m.tick_complete());
}

fn hello_from(uav: UavId, nonce: u64) -> Input {
    match hello(uav) {
        Input::Hello(h) => Input::Hello(AgentHello { nonce, ..h }),
        _ => unreachable!("hello() makes a hello"),
    }
}

fn welcomes_back(out: &[(f64, Body)]) -> Vec<(UavId, u64, Joining)> {
    out.iter()
        .filter_map(|(_, b)| match b {
            Body::Welcome(w) => w.joining.as_ref().map(|j| (w.uav, w.nonce, (**j).clone())),
            _ => None,
        })
        .collect()
}

/// Tick 1 flown by both UAVs, each at its start; uav-1 covers `cell`.
fn both_fly_tick_one(m: &mut Mission, cell: Cell) {
    m.begin_tick().expect("stage").expect("live");
    let (p0, p1) = (start_of(m, 0), start_of(m, 1));
    m.handle(telemetry(0, 1, p0, FlightState::Flying, &[], None));
    m.handle(telemetry(1, 1, p1, FlightState::Flying, &[cell], None));
    assert!(m.tick_complete());
    m.end_tick(&mut Vec::new(), &Inline).expect("end_tick");
}

#[test]
fn a_uav_given_up_that_says_hello_again_is_readmitted_and_takes_its_cells_back() {
    let (mut m, _) = started();
    let first_region = region_cells(&m, 1);
    let covered = first_region[0];
    both_fly_tick_one(&mut m, covered);
    // Tick 2: uav-1's link is cut past the rejoin grace; its cells go to uav-0.
    m.begin_tick().expect("stage").expect("live");
    m.handle(telemetry(
        0,
        2,
        start_of(&m, 0),
        FlightState::Flying,
        &[],
        None,
    ));
    m.handle(Input::Vanished(1));
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    assert_eq!(region_cells(&m, 1), vec![covered], "uav-0 has the others");
    // Tick 3: back, the same process says hello again.
    let (_, clock) = m.begin_tick().expect("stage").expect("live");
    assert_eq!(clock.step.expect("lock-step").barrier.agents, vec![0]);
    m.handle(telemetry(
        0,
        3,
        start_of(&m, 0),
        FlightState::Flying,
        &[],
        None,
    ));
    m.handle(hello_from(1, 1));
    assert!(m.tick_complete(), "it waits for no one given up");
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    // It takes back its first region's uncovered cells, and both replan.
    let mut back = region_cells(&m, 1);
    back.sort();
    let mut expected = first_region;
    expected.sort();
    assert_eq!(back, expected, "the cell it covered stayed its own");
    let plans = plans(&out);
    assert_eq!(
        plans.iter().map(|p| (p.uav, p.reason)).collect::<Vec<_>>(),
        vec![(0, PlanReason::Repartition), (1, PlanReason::Repartition)]
    );
    let welcomed = welcomes_back(&out);
    assert_eq!(welcomed.len(), 1);
    let (uav, nonce, j) = &welcomed[0];
    assert_eq!((*uav, *nonce, j.tick), (1, 1, 4));
    let p1 = start_of(&m, 1);
    assert_eq!(j.position, [p1.x, p1.y], "where its last telemetry left it");
    assert_eq!(j.distance_m, 1.0);
    assert_eq!(j.field.field_version, m.field_version);
    // Tick 4 flies both, uav-1 on its new plan, its last fix relayed to uav-0.
    let (_, clock) = m.begin_tick().expect("stage").expect("live");
    let step = clock.step.expect("lock-step");
    assert_eq!(step.barrier.agents, vec![0, 1]);
    let v1 = plans
        .iter()
        .find(|p| p.uav == 1)
        .expect("uav-1's plan")
        .plan_version;
    assert!(step.barrier.plans.contains(&(1, v1)));
    assert!(step.peers.iter().any(|p| p.uav == 1));
}

#[test]
fn a_new_process_of_a_live_uav_closes_its_tick_and_is_readmitted() {
    let (mut m, _) = started();
    both_fly_tick_one(&mut m, Cell::new(20, 1));
    // Tick 2: uav-1 was killed and restarted at once; the new process says hello.
    m.begin_tick().expect("stage").expect("live");
    m.handle(telemetry(
        0,
        2,
        start_of(&m, 0),
        FlightState::Flying,
        &[],
        None,
    ));
    assert!(!m.tick_complete());
    m.handle(hello_from(1, 2));
    assert!(m.tick_complete(), "the process before is gone");
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    let plans = plans(&out);
    assert_eq!(
        plans.iter().map(|p| (p.uav, p.reason)).collect::<Vec<_>>(),
        vec![(1, PlanReason::Repartition)],
        "its region is its own still: only it replans"
    );
    assert_eq!(welcomes_back(&out)[0].2.tick, 3);
    // What the first process counted stays in the report.
    assert_eq!(m.agents_published(), (2 * 2 + 1) + (2 + 1));
    // Its hellos from now on change nothing.
    m.begin_tick().expect("stage").expect("live");
    m.handle(hello_from(1, 2));
    m.handle(telemetry(
        0,
        3,
        start_of(&m, 0),
        FlightState::Flying,
        &[],
        None,
    ));
    m.handle(telemetry(
        1,
        3,
        start_of(&m, 1),
        FlightState::Flying,
        &[],
        None,
    ));
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    assert!(welcomes_back(&out).is_empty());
    assert_eq!(m.agents_published(), (2 * 3 + 1) + (2 * 3 + 1) + (2 + 1));
}

#[test]
fn a_straggler_gets_again_the_field_updates_since_the_last_tick_it_closed() {
    let (mut m, _) = started();
    let mut out = Vec::new();
    idle_tick(&mut m, &mut out);
    // Tick 2: uav-0 reports a static obstacle; the update closes the tick.
    m.begin_tick().expect("stage").expect("live");
    m.handle(report(0, 5, &[Cell::new(4, 9)], ObstacleMotion::Static));
    for u in [0, 1] {
        let seq = (u == 0).then_some(5);
        m.handle(telemetry(
            u,
            2,
            start_of(&m, u),
            FlightState::Flying,
            &[],
            seq,
        ));
    }
    let mut out = Vec::new();
    m.end_tick(&mut out, &Inline).expect("end_tick");
    let update = field_updates(&out)[0].clone();
    // Tick 3 waits for uav-1, whose link dropped that update.
    m.begin_tick().expect("stage").expect("live");
    m.handle(telemetry(
        0,
        3,
        start_of(&m, 0),
        FlightState::Flying,
        &[],
        Some(5),
    ));
    let mut again = Vec::new();
    m.repeat_for_stragglers(&mut again).expect("in a tick");
    assert_eq!(field_updates(&again), vec![&update]);
}
