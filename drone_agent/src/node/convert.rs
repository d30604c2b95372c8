//! The agent's side of protocol <-> domain: bus arrays to field-model points, regions
//! to cells, obstacle reports both ways, telemetry.

use super::Out;
use crate::agent::{Agent, AgentOutput, AgentState, MovingSighting, ObstacleReport};
use crate::sim::track::TrackMetrics;
use field_model::{Cell, Point, Vector};
use protocol::msg::{
    Body, Envelope, FlightState, ObstacleMotion, PlanningRecord, Region, StepDone, Telemetry,
};

/// Planner name of ID* detour records in the log.
pub const IDSTAR_PLANNER: &str = "idstar.detour";

/// A bus point as a field-model point.
pub(super) fn pt(p: [f64; 2]) -> Point {
    Point::new(p[0], p[1])
}

fn arr(p: Point) -> [f64; 2] {
    [p.x, p.y]
}

fn region_of(cells: &[Cell]) -> Region {
    Region::from_cells(cells.iter().map(|c| [c.x, c.y]))
}

/// The cells of `region` inside a `grid_w x grid_h` grid.
pub(super) fn cells_of(region: &Region, grid_w: u32, grid_h: u32) -> Vec<Cell> {
    region
        .cells_within(grid_w, grid_h)
        .map(|[x, y]| Cell::new(x, y))
        .collect()
}

fn flight_state(s: AgentState) -> FlightState {
    match s {
        AgentState::Idle => FlightState::Idle,
        AgentState::Flying => FlightState::Flying,
        AgentState::Replanning => FlightState::Replanning,
        AgentState::Done => FlightState::Done,
        AgentState::Unsafe => FlightState::Unsafe,
    }
}

/// A report from the bus as the agent's input (cells outside the grid dropped).
pub(super) fn report_input(
    env: &Envelope,
    names: &[String],
    (gw, gh): (u32, u32),
) -> Option<ObstacleReport> {
    let Body::ObstacleReport(r) = &env.body else {
        return None;
    };
    Some(ObstacleReport {
        reporter: r.reporter,
        sensed_s: r.sensed_sim_s,
        added: if matches!(r.motion, ObstacleMotion::Static) {
            cells_of(&r.added, gw, gh)
        } else {
            Vec::new()
        },
        cleared: cells_of(&r.cleared, gw, gh),
        moving: match r.motion {
            ObstacleMotion::Static => Vec::new(),
            ObstacleMotion::Moving {
                velocity,
                position,
                track,
                height_m,
            } => vec![MovingSighting {
                name: equipment_name(names, track),
                position: pt(position),
                velocity: Vector::new(velocity[0], velocity[1]),
                cells: cells_of(&r.added, gw, gh),
                height_m,
            }],
        },
    })
}

/// What a batch of agent outputs led to.
#[derive(Default)]
pub(super) struct Emitted {
    pub(super) replanned: bool,
    pub(super) covered: Vec<Cell>,
    pub(super) reports: u64,
    pub(super) last_report_seq: Option<u64>,
}

/// Publishes what the agent produced: obstacle reports and planning records; keeps
/// covered cells for the tick's telemetry.
pub(super) fn emit(
    out: &mut Out<'_>,
    agent: &Agent,
    outs: &[AgentOutput],
    sim_s: f64,
    e: &mut Emitted,
    names: &[String],
) -> Result<(), protocol::Error> {
    let me = agent.config().uav;
    for o in outs {
        match o {
            AgentOutput::Report(r) => {
                if !r.added.is_empty() || !r.cleared.is_empty() {
                    let env = out.send(
                        sim_s,
                        protocol::msg::ObstacleReport {
                            reporter: me,
                            added: region_of(&r.added),
                            cleared: region_of(&r.cleared),
                            sensed_sim_s: r.sensed_s,
                            motion: ObstacleMotion::Static,
                        },
                    )?;
                    e.reports += 1;
                    e.last_report_seq = Some(env.header.seq);
                }
                for m in &r.moving {
                    let env = out.send(
                        sim_s,
                        protocol::msg::ObstacleReport {
                            reporter: me,
                            added: region_of(&m.cells),
                            cleared: Region::new(),
                            sensed_sim_s: r.sensed_s,
                            motion: ObstacleMotion::Moving {
                                velocity: [m.velocity.x, m.velocity.y],
                                position: arr(m.position),
                                track: equipment_track(names, &m.name),
                                height_m: m.height_m,
                            },
                        },
                    )?;
                    e.reports += 1;
                    e.last_report_seq = Some(env.header.seq);
                }
            }
            AgentOutput::Covered(c) => e.covered.extend_from_slice(&c.cells),
            AgentOutput::Replanned(rec) => {
                e.replanned = true;
                let inputs = protocol::codec::encode_value(&rec.request)?;
                let outputs = protocol::codec::encode_value(&rec.outcome)?;
                out.send(
                    sim_s,
                    PlanningRecord {
                        planner: IDSTAR_PLANNER.to_string(),
                        call_id: rec.request.call,
                        uav: Some(me),
                        inputs,
                        outputs,
                        duration_s: 0.0,
                    },
                )?;
            }
            AgentOutput::State(s) => {
                tracing::info!(uav = me, t = s.time_s, from = ?s.from, to = ?s.to, "{}", s.reason);
            }
            AgentOutput::Telemetry(_) => {}
        }
    }
    Ok(())
}

/// Equipment travels on the bus as its index in the scenario, so every agent tracks
/// one machine per index whatever the names.
fn equipment_track(names: &[String], name: &str) -> u32 {
    names
        .iter()
        .position(|n| n == name)
        .map_or(u32::MAX, |i| i as u32)
}

/// The scenario's name of a tracked machine (a made-up one for an unknown index).
fn equipment_name(names: &[String], track: u32) -> String {
    names
        .get(track as usize)
        .cloned()
        .unwrap_or_else(|| format!("unknown machine {track}"))
}

/// The agent's telemetry closing a tick (or its last one, after the end; or outside a
/// tick, `step` none), its state `state` when the failsafe overrides the agent's.
pub(super) fn telemetry(
    agent: &Agent,
    metrics: &TrackMetrics,
    covered: Vec<Cell>,
    state: Option<FlightState>,
    step: Option<StepDone>,
) -> Telemetry {
    let t = agent.telemetry();
    let u = agent.uav();
    Telemetry {
        uav: t.uav,
        position: arr(t.position),
        altitude_m: u.altitude_m,
        velocity: [t.velocity.x, t.velocity.y],
        heading_rad: t.heading_rad,
        battery: t.battery_fraction.clamp(0.0, 1.0),
        plan_version: t.plan_version,
        progress_m: u.progress_m,
        covered: region_of(&covered),
        state: state.unwrap_or(flight_state(t.state)),
        min_clearance_m: if metrics.min_clearance_m.is_finite() {
            metrics.min_clearance_m
        } else {
            f64::MAX
        },
        distance_m: t.distance_m,
        energy_j: t.energy_j,
        step,
    }
}
