//! The climb over machinery, the last resort: a UAV flying back out of a dead-end
//! alley meets a tractor driving in. The alley is one UAV wide and the tractor fills
//! it, so nothing on the level keeps the UAV clear: without leave to climb the
//! tractor drives into it; with it, the UAV climbs over the tractor's top, holds
//! until it has passed, comes back down and finishes its route.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use drone_agent::agent::RoutePlan;
use drone_agent::sim::sensor::TrueWorld;
use drone_agent::{Agent, AgentConfig, AgentInput, AgentState};
use field_model::dynamic::{DynamicField, Equipment, Repeat};
use field_model::geometry::Point;
use field_model::{Cell, Grid, Shape};

const MARGIN_M: f64 = 1.5;
const ALTITUDE_M: f64 = 4.0;
const TRACTOR_TOP_M: f64 = 4.0;

/// A corridor 5 m wide along x between two walls, closed at its east end.
fn dead_end_alley() -> Grid {
    let mut g = Grid::new(60, 11, 1.0).unwrap();
    for x in 0..60 {
        for y in (0..3).chain(8..11) {
            g.set_obstacle(Cell::new(x, y), true);
        }
    }
    for x in 56..60 {
        for y in 0..11 {
            g.set_obstacle(Cell::new(x, y), true);
        }
    }
    g
}

/// The alley with a 2 m wide tractor of `height_m` driving in from its open end at
/// 3 m/s from t = 6 s, to its end, and gone.
fn world(grid: &Grid, height_m: Option<f64>) -> TrueWorld {
    let mut f = DynamicField::new(grid.clone(), 2.5);
    f.equipment.push(Equipment {
        name: "tractor".into(),
        footprint: Shape::Rect {
            min: Point::new(-1.5, -1.0),
            max: Point::new(1.5, 1.0),
        },
        route: vec![Point::new(1.0, 5.5), Point::new(53.0, 5.5)],
        speed_mps: 3.0,
        start_s: 6.0,
        repeat: Repeat::Once,
        height_m,
    });
    TrueWorld::new(f)
}

struct Flight {
    /// Least true clearance at the UAV's altitude over the flight, metres.
    min_clearance_m: f64,
    /// Highest altitude flown, metres.
    max_altitude_m: f64,
    state: AgentState,
    altitude_m: f64,
    climbs: u64,
}

/// Flies east into the alley and back out west, with leave to climb up to
/// `max_altitude_m`.
fn fly(max_altitude_m: f64, top: Option<f64>) -> Flight {
    let grid = dead_end_alley();
    let world = world(&grid, top);
    let mut config = AgentConfig::new(0, 1.0, std::f64::consts::FRAC_PI_2, MARGIN_M);
    config.altitude_m = ALTITUDE_M;
    config.max_altitude_m = max_altitude_m;
    let mut agent = Agent::new(config, grid, Point::new(5.5, 5.5), 0.0).unwrap();
    agent.handle(AgentInput::Plan(RoutePlan {
        plan_version: 1,
        route: vec![
            Point::new(5.5, 5.5),
            Point::new(50.5, 5.5),
            Point::new(5.5, 5.5),
        ],
        critical_nodes: vec![],
    }));
    let mut f = Flight {
        min_clearance_m: f64::INFINITY,
        max_altitude_m: 0.0,
        state: AgentState::Idle,
        altitude_m: 0.0,
        climbs: 0,
    };
    let (mut t, dt) = (0.0, 0.05);
    while t < 120.0 && agent.state() != AgentState::Done {
        t += dt;
        agent.tick(dt, &world, t);
        let u = agent.uav();
        let c = world
            .at(t)
            .clearance_at(u.position, Some(u.altitude_m), 20.0);
        f.min_clearance_m = f.min_clearance_m.min(c);
        f.max_altitude_m = f.max_altitude_m.max(u.altitude_m);
    }
    f.state = agent.state();
    f.altitude_m = agent.uav().altitude_m;
    f.climbs = agent.climbs();
    f
}

#[test]
fn without_leave_to_climb_the_tractor_drives_into_the_uav() {
    let f = fly(ALTITUDE_M, Some(TRACTOR_TOP_M));
    assert_eq!(f.climbs, 0);
    assert_eq!(f.max_altitude_m, ALTITUDE_M);
    assert_eq!(
        f.min_clearance_m, 0.0,
        "the alley leaves no way out on the level"
    );
}

#[test]
fn a_uav_with_no_way_out_climbs_over_the_tractor_and_finishes_its_route() {
    let f = fly(15.0, Some(TRACTOR_TOP_M));
    assert!(f.climbs >= 1, "it climbed");
    assert!(
        f.min_clearance_m >= MARGIN_M,
        "clearance {} m below the margin",
        f.min_clearance_m
    );
    let target = TRACTOR_TOP_M + MARGIN_M + drone_agent::agent::CLIMB_HEADROOM_M;
    assert!(
        (f.max_altitude_m - target).abs() < 1e-9,
        "{}",
        f.max_altitude_m
    );
    assert_eq!(f.state, AgentState::Done, "the route is finished");
    assert_eq!(f.altitude_m, ALTITUDE_M, "back at the flight altitude");
}

#[test]
fn a_machine_of_unknown_height_or_above_the_ceiling_is_not_climbed_over() {
    for (ceiling, top) in [(15.0, None), (5.0, Some(TRACTOR_TOP_M))] {
        let f = fly(ceiling, top);
        assert_eq!((f.climbs, f.max_altitude_m), (0, ALTITUDE_M), "{top:?}");
        assert_eq!(f.min_clearance_m, 0.0);
    }
}
