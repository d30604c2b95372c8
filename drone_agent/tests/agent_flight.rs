//! The agent flown through simulated worlds: the shipped orchard's hidden obstacle
//! (sensed, replanned around, reported), an obstacle reported by another UAV (replanned
//! long before it could be sensed), a corridor narrower than the margin (UNSAFE, not
//! flown), two UAVs crossing (separation kept), two UAVs meeting head-on in an alley
//! too narrow to pass (separation kept, both finish), and a route beside a grown crop
//! (flown once the crop is known, blocked while it is novel). Every replanning call is
//! re-run from its recorded inputs and must give the same outputs, bit for bit.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use drone_agent::agent::{ObstacleReport, PeerState, RoutePlan};
use drone_agent::idstar::{DetourQuery, IdStar, Rejoin, ReplanOutcome, ReplanRecord, UnsafeReason};
use drone_agent::sim::sensor::TrueWorld;
use drone_agent::{Agent, AgentConfig, AgentInput, AgentOutput, AgentState};
use field_model::dynamic::DynamicField;
use field_model::geometry::Point;
use field_model::{Cell, Grid};

#[derive(Default)]
struct Log {
    outputs: Vec<(f64, AgentOutput)>,
    min_true_clearance_m: f64,
    worst_at: (f64, Point),
    end_s: f64,
}

impl Log {
    fn records(&self) -> Vec<&ReplanRecord> {
        self.outputs
            .iter()
            .filter_map(|(_, o)| match o {
                AgentOutput::Replanned(r) => Some(&**r),
                _ => None,
            })
            .collect()
    }
}

/// Ticks `agent` every `dt` until it is done or `until` seconds, checking its true
/// clearance against every obstacle of the world (moving ones included) each tick.
fn fly(agent: &mut Agent, world: &TrueWorld, from_s: f64, until: f64, dt: f64) -> Log {
    let mut log = Log {
        min_true_clearance_m: f64::INFINITY,
        ..Log::default()
    };
    let mut t = from_s;
    while t < until {
        t += dt;
        for o in agent.tick(dt, world, t) {
            log.outputs.push((t, o));
        }
        let p = agent.uav().position;
        let c = world.at(t).clearance_m(p, 20.0);
        if c < log.min_true_clearance_m {
            log.min_true_clearance_m = c;
            log.worst_at = (t, p);
        }
        if agent.state() == AgentState::Done {
            break;
        }
    }
    log.end_s = t;
    log
}

fn assert_replays(log: &Log) {
    for r in log.records() {
        let again = r.request.rerun().expect("the recorded request is valid");
        assert_eq!(
            again, r.outcome,
            "call {} does not re-run bit for bit",
            r.request.call
        );
        // And through serialisation, as the runtime records it.
        let text = serde_json::to_string(&r.request).expect("serialisable");
        let back: drone_agent::idstar::ReplanRequest =
            serde_json::from_str(&text).expect("deserialisable");
        assert_eq!(back, r.request);
        assert_eq!(back.rerun().expect("valid"), r.outcome);
    }
}

fn orchard() -> scenarios::Scenario {
    scenarios::find_shipped("02_small_orchard")
        .expect("the orchard is shipped")
        .load()
        .expect("the orchard loads")
}

#[test]
fn orchard_hidden_obstacle_is_sensed_replanned_around_and_reported() {
    let sc = orchard();
    let margin = sc.fleet().safety_margin_m;
    let known = sc.known_field().occupancy_at(0.0);
    let world = TrueWorld::new(sc.true_field());
    let config = AgentConfig::from_scenario(&sc, 2);
    let start = sc.fleet().starts[1];
    let mut agent = Agent::new(config, known, start, 0.0).unwrap();
    // A route through the alley between rows 3 and 4, where the branch lies.
    let route = vec![
        start,
        Point::new(5.5, 4.5),
        Point::new(5.5, 40.5),
        Point::new(115.5, 40.5),
        Point::new(115.5, 50.5),
    ];
    let out = agent.handle(AgentInput::Plan(RoutePlan {
        plan_version: 1,
        route,
        critical_nodes: vec![],
    }));
    assert!(
        out.iter().all(|o| !matches!(o, AgentOutput::Replanned(_))),
        "the known map is clear"
    );
    assert_eq!(agent.state(), AgentState::Flying);
    let log = fly(&mut agent, &world, 0.0, 400.0, 0.05);
    assert_eq!(
        agent.state(),
        AgentState::Done,
        "not done at {} s",
        log.end_s
    );
    assert!((agent.uav().position - Point::new(115.5, 50.5)).norm() < 1e-6);
    // Sensed and reported: the branch covers cells x 70..73, y 38..40.
    let branch = |c: &Cell| (70..=73).contains(&c.x) && (38..=40).contains(&c.y);
    let reported = log
        .outputs
        .iter()
        .any(|(_, o)| matches!(o, AgentOutput::Report(r) if r.added.iter().any(branch)));
    assert!(reported, "the branch was not reported");
    // Replanned around it, safely.
    let records = log.records();
    assert!(
        records
            .iter()
            .any(|r| matches!(r.outcome, ReplanOutcome::Planned(_))),
        "no detour was planned"
    );
    assert!(
        log.min_true_clearance_m >= margin - 1e-6,
        "came within {:.3} m of an obstacle (margin {margin}) at {:?}",
        log.min_true_clearance_m,
        log.worst_at
    );
    assert_replays(&log);
}

#[test]
fn obstacle_reported_by_another_uav_is_avoided_before_it_could_be_sensed() {
    let (w, h) = (200u32, 60u32);
    let known = Grid::new(w, h, 1.0).unwrap();
    let mut truth = known.clone();
    let blocked: Vec<Cell> = (120..124)
        .flat_map(|x| (28..33).map(move |y| Cell::new(x, y)))
        .collect();
    for c in &blocked {
        truth.set_obstacle(*c, true);
    }
    let world = TrueWorld::new(DynamicField::new(truth, 1.0));
    let mut config = AgentConfig::new(1, 1.0, std::f64::consts::PI / 6.0, 1.5);
    config.sensor.range_m = 10.0;
    let sensor_range = config.sensor.range_m;
    let mut agent = Agent::new(config, known, Point::new(5.5, 30.5), 0.0).unwrap();
    agent.handle(AgentInput::Plan(RoutePlan {
        plan_version: 1,
        route: vec![Point::new(5.5, 30.5), Point::new(195.5, 30.5)],
        critical_nodes: vec![],
    }));
    let mut log = fly(&mut agent, &world, 0.0, 2.0, 0.05);
    // Another UAV reports the obstacle.
    let out = agent.handle(AgentInput::Report(ObstacleReport {
        reporter: 7,
        sensed_s: 1.9,
        added: blocked.clone(),
        cleared: vec![],
        moving: vec![],
    }));
    let here = agent.uav().position;
    let distance = blocked
        .iter()
        .map(|c| (Point::new(c.x as f64 + 0.5, c.y as f64 + 0.5) - here).norm())
        .fold(f64::INFINITY, f64::min);
    assert!(
        distance > 5.0 * sensor_range,
        "the test must start far away"
    );
    let planned = out
        .iter()
        .any(|o| matches!(o, AgentOutput::Replanned(r) if matches!(r.outcome, ReplanOutcome::Planned(_))));
    assert!(planned, "no replan on the report: {out:?}");
    for o in out {
        log.outputs.push((2.0, o));
    }
    // The new trajectory keeps T' from the reported cells all along.
    let traj = agent.trajectory().unwrap().clone();
    let t_prime = agent.planner().map().threshold_m();
    for smp in traj.samples(0.0, traj.length(), 0.25) {
        for c in &blocked {
            let d = field_model::geometry::segment_box_distance(
                smp.point,
                smp.point,
                Point::new(c.x as f64, c.y as f64),
                Point::new(c.x as f64 + 1.0, c.y as f64 + 1.0),
            );
            assert!(
                d >= t_prime - 0.75,
                "sample {smp:?} is {d} m from reported cell {c:?}"
            );
        }
    }
    let rest = fly(&mut agent, &world, 2.0, 200.0, 0.05);
    assert_eq!(agent.state(), AgentState::Done);
    assert!(
        rest.min_true_clearance_m >= 1.5 - 1e-6,
        "{}",
        rest.min_true_clearance_m
    );
    // The agent never needed its own sensor to find it: no report of these cells.
    let sensed_again = rest.outputs.iter().any(
        |(_, o)| matches!(o, AgentOutput::Report(r) if r.added.iter().any(|c| blocked.contains(c))),
    );
    assert!(!sensed_again, "the map already had the reported cells");
    log.outputs.extend(rest.outputs);
    assert_replays(&log);
}

/// The coordinator echoes a merged report back as a known-map change: the agent takes
/// the cells into its known map (they now need the margin, not T') and applies nothing
/// to its planner twice, so the echo neither replans nor changes the route.
#[test]
fn the_coordinators_echo_of_an_applied_report_changes_only_the_known_map() {
    let known = Grid::new(200, 60, 1.0).unwrap();
    let world = TrueWorld::new(DynamicField::new(known.clone(), 1.0));
    let config = AgentConfig::new(1, 1.0, std::f64::consts::PI / 6.0, 1.5);
    let mut agent = Agent::new(config, known, Point::new(5.5, 30.5), 0.0).unwrap();
    agent.handle(AgentInput::Plan(RoutePlan {
        plan_version: 1,
        route: vec![Point::new(5.5, 30.5), Point::new(195.5, 30.5)],
        critical_nodes: vec![],
    }));
    fly(&mut agent, &world, 0.0, 1.0, 0.05);
    let blocked: Vec<Cell> = (120..124)
        .flat_map(|x| (28..33).map(move |y| Cell::new(x, y)))
        .collect();
    let out = agent.handle(AgentInput::Report(ObstacleReport {
        reporter: 7,
        sensed_s: 0.9,
        added: blocked.clone(),
        cleared: vec![],
        moving: vec![],
    }));
    assert!(out.iter().any(|o| matches!(o, AgentOutput::Replanned(_))));
    let (calls, route) = (agent.replans(), format!("{:?}", agent.trajectory()));
    // A snapshot shares the planner until one of them changes it.
    let snapshot = agent.clone();
    let echo = agent.handle(AgentInput::KnownMap(
        blocked.iter().map(|&c| (c, true)).collect(),
    ));
    assert!(echo.is_empty(), "the echo caused {echo:?}");
    assert_eq!(agent.replans(), calls);
    assert_eq!(format!("{:?}", agent.trajectory()), route);
    assert!(
        std::ptr::eq(snapshot.planner(), agent.planner()),
        "the echo touched the planner (copying it away from the snapshot)"
    );
    let rest = fly(&mut agent, &world, 1.0, 200.0, 0.05);
    assert_eq!(agent.state(), AgentState::Done);
    assert!(rest.min_true_clearance_m >= 1.5 - 1e-6);
}

fn corridor_field(gap: u32) -> Grid {
    // A wall across the field at x = 30 with a gap of `gap` cells around y = 20.
    let mut g = Grid::new(60, 40, 1.0).unwrap();
    let lo = 20 - gap / 2;
    for y in 0..40 {
        if y < lo || y >= lo + gap {
            g.set_obstacle(Cell::new(30, y), true);
            g.set_obstacle(Cell::new(31, y), true);
        }
    }
    g
}

#[test]
fn corridor_narrower_than_the_margin_is_unsafe_for_idstar() {
    let config = AgentConfig::new(1, 1.0, std::f64::consts::PI / 6.0, 1.5);
    let query = DetourQuery {
        position: Point::new(5.5, 20.0),
        heading: 0.0,
        lead: Point::new(10.5, 20.0),
        candidates: vec![Rejoin {
            point: Point::new(50.5, 20.0),
            exit: Point::new(55.5, 20.0),
            route_s: 50.0,
        }],
    };
    let energy = config.flight.energy.clone();
    // 2 m gap with a 1.5 m margin: no path.
    let mut narrow = IdStar::new(corridor_field(2), config.idstar.clone(), energy.clone()).unwrap();
    let (outcome, _) = narrow.plan(&query);
    assert!(
        matches!(outcome, ReplanOutcome::Unsafe(UnsafeReason::NoPath { .. })),
        "{outcome:?}"
    );
    // 12 m gap: flown through.
    let mut wide = IdStar::new(corridor_field(12), config.idstar, energy).unwrap();
    let (outcome, _) = wide.plan(&query);
    assert!(matches!(outcome, ReplanOutcome::Planned(_)), "{outcome:?}");
}

#[test]
fn corridor_narrower_than_the_margin_is_reported_unsafe_and_not_flown() {
    let grid = corridor_field(2);
    let world = TrueWorld::new(DynamicField::new(grid.clone(), 1.0));
    let config = AgentConfig::new(1, 1.0, std::f64::consts::PI / 6.0, 1.5);
    let mut agent = Agent::new(config, grid, Point::new(5.5, 20.0), 0.0).unwrap();
    let out = agent.handle(AgentInput::Plan(RoutePlan {
        plan_version: 1,
        route: vec![Point::new(5.5, 20.0), Point::new(55.5, 20.0)],
        critical_nodes: vec![],
    }));
    assert_eq!(agent.state(), AgentState::Unsafe);
    let unsafe_call = out.iter().any(|o| {
        matches!(o, AgentOutput::Replanned(r) if matches!(r.outcome, ReplanOutcome::Unsafe(UnsafeReason::NoPath { .. })))
    });
    assert!(unsafe_call, "{out:?}");
    assert!(
        out.iter()
            .any(|o| matches!(o, AgentOutput::State(s) if s.to == AgentState::Unsafe))
    );
    let log = fly(&mut agent, &world, 0.0, 20.0, 0.05);
    assert_eq!(agent.state(), AgentState::Unsafe, "it keeps holding");
    assert!(agent.uav().distance_m < 1e-9, "it did not fly");
    assert!(log.min_true_clearance_m >= 1.5);
    let mut all = Log {
        outputs: out.into_iter().map(|o| (0.0, o)).collect(),
        ..Log::default()
    };
    all.outputs.extend(log.outputs);
    assert_replays(&all);
}

/// An agent on `grid` (1 m cells, pi/6 turn limit, 1.5 m margin, so a 3 m separation
/// radius) at `from`, facing `to`, with the straight route `from -> to`.
fn straight_flight(grid: &Grid, id: u32, from: Point, to: Point) -> Agent {
    let config = AgentConfig::new(id, 1.0, std::f64::consts::PI / 6.0, 1.5);
    let d = to - from;
    let mut a = Agent::new(config, grid.clone(), from, d.y.atan2(d.x)).unwrap();
    a.handle(AgentInput::Plan(RoutePlan {
        plan_version: 1,
        route: vec![from, to],
        critical_nodes: vec![],
    }));
    a
}

/// Flies two agents against each other, each told the other's position every tick;
/// returns the closest they came, when and where, and every output.
fn fly_pair(
    a: &mut Agent,
    b: &mut Agent,
    world: &TrueWorld,
    until: f64,
) -> (f64, f64, Vec<AgentOutput>) {
    let (dt, mut t) = (0.05, 0.0);
    let (mut closest, mut at) = (f64::INFINITY, 0.0);
    let mut outputs = Vec::new();
    while t < until && !(a.state() == AgentState::Done && b.state() == AgentState::Done) {
        t += dt;
        let peer = |x: &Agent| PeerState {
            uav: x.config().uav,
            time_s: t - dt,
            position: x.uav().position,
            velocity: x.uav().velocity(),
            landed: x.state() == AgentState::Done,
        };
        let (pa, pb) = (peer(a), peer(b));
        outputs.extend(a.handle(AgentInput::Peers(vec![pb])));
        outputs.extend(b.handle(AgentInput::Peers(vec![pa])));
        outputs.extend(a.tick(dt, world, t));
        outputs.extend(b.tick(dt, world, t));
        let d = (a.uav().position - b.uav().position).norm();
        if d < closest {
            (closest, at) = (d, t);
        }
    }
    (closest, at, outputs)
}

#[test]
fn two_uavs_crossing_keep_their_separation() {
    let grid = Grid::new(120, 120, 1.0).unwrap();
    let world = TrueWorld::new(DynamicField::new(grid.clone(), 1.0));
    // Head-on along y = 60.5.
    let mut a = straight_flight(&grid, 1, Point::new(10.5, 60.5), Point::new(110.5, 60.5));
    let mut b = straight_flight(&grid, 2, Point::new(110.5, 60.5), Point::new(10.5, 60.5));
    let sep = a.config().idstar.separation.separation_radius_m;
    let (closest, at, records) = fly_pair(&mut a, &mut b, &world, 60.0);
    assert_eq!(a.state(), AgentState::Done);
    assert_eq!(b.state(), AgentState::Done);
    assert!(
        closest >= sep,
        "came within {closest:.2} m at t = {at:.2} s (separation {sep} m)"
    );
    let replans = records
        .iter()
        .filter(|o| matches!(o, AgentOutput::Replanned(_)))
        .count();
    assert!(replans >= 1, "nobody gave way");
}

/// A crop block north of a route that keeps the margin from it but not T'.
fn crop_next_to_the_route() -> (Grid, Vec<Cell>, AgentConfig, f64) {
    let grid = Grid::new(60, 40, 1.0).unwrap();
    let block: Vec<Cell> = (20..40)
        .flat_map(|x| (24..40).map(move |y| Cell::new(x, y)))
        .collect();
    let config = AgentConfig::new(1, 1.0, std::f64::consts::PI / 6.0, 1.5);
    let probe = Agent::new(config.clone(), grid.clone(), Point::new(5.5, 20.0), 0.0).unwrap();
    let t_prime = probe.planner().map().threshold_m();
    let margin = config.idstar.collision.margin_m;
    assert!(t_prime > margin + 0.5, "T' {t_prime} vs margin {margin}");
    // Halfway between the margin and T' south of the block's edge at y = 24.
    let y = 24.0 - 0.5 * (margin + t_prime);
    (grid, block, config, y)
}

fn plan_along(y: f64) -> AgentInput {
    AgentInput::Plan(RoutePlan {
        plan_version: 2,
        route: vec![Point::new(5.5, y), Point::new(55.5, y)],
        critical_nodes: vec![],
    })
}

#[test]
fn a_route_made_on_a_grown_crop_is_flown_once_the_crop_is_known() {
    let (grid, block, config, y) = crop_next_to_the_route();
    let grown: Vec<(Cell, bool)> = block.iter().map(|&c| (c, true)).collect();
    // The crop was anticipated (blocked ahead of its growth, not yet known), then the
    // coordinator's field update made it known, then came the route planned on it.
    let mut agent = Agent::new(config.clone(), grid.clone(), Point::new(5.5, y), 0.0).unwrap();
    agent.handle(AgentInput::Anticipated(block.clone()));
    agent.handle(AgentInput::KnownMap(grown));
    let out = agent.handle(plan_along(y));
    assert!(
        !out.iter().any(|o| matches!(o, AgentOutput::Replanned(_))),
        "a known obstacle at the margin does not block: {out:?}"
    );
    assert_eq!(agent.state(), AgentState::Flying);
    // The same route before the update: the crop is novel and needs T'.
    let mut early = Agent::new(config, grid, Point::new(5.5, y), 0.0).unwrap();
    early.handle(AgentInput::Anticipated(block));
    let out = early.handle(plan_along(y));
    assert!(
        out.iter().any(|o| matches!(o, AgentOutput::Replanned(_))),
        "a novel obstacle inside T' blocks the route"
    );
}

#[test]
fn two_uavs_head_on_in_an_alley_too_narrow_to_pass_keep_their_separation() {
    // Two tree rows leave an alley 5 m wide from x = 20 to x = 100: room for one UAV
    // at the 1.5 m margin, not for two 3 m apart. Open field around.
    let mut grid = Grid::new(120, 40, 1.0).unwrap();
    for x in 20..100 {
        for y in (13..17).chain(22..26) {
            grid.set_obstacle(Cell::new(x, y), true);
        }
    }
    let world = TrueWorld::new(DynamicField::new(grid.clone(), 1.0));
    // uav-1 has the right of way and flies east down the alley; uav-2, coming west
    // down the same alley, must give way and cannot pass it inside.
    let mut a = straight_flight(&grid, 1, Point::new(5.5, 19.5), Point::new(115.5, 19.5));
    let mut b = straight_flight(&grid, 2, Point::new(115.5, 19.5), Point::new(5.5, 19.5));
    let sep = a.config().idstar.separation.separation_radius_m;
    let (closest, at, outputs) = fly_pair(&mut a, &mut b, &world, 120.0);
    assert_eq!(a.state(), AgentState::Done);
    assert_eq!(b.state(), AgentState::Done, "uav-2 finished its route too");
    assert!(
        closest >= sep,
        "came within {closest:.2} m at t = {at:.2} s (separation {sep} m)"
    );
    assert!(
        (b.uav().position - Point::new(5.5, 19.5)).norm() < 1.0,
        "uav-2 ended where its route ends"
    );
    let replans = outputs
        .iter()
        .filter(|o| matches!(o, AgentOutput::Replanned(_)))
        .count();
    assert!(replans >= 1, "nobody gave way");
}
