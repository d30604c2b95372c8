//! The mission's end: the final coverage and status, the agents' last counts, and the
//! report (DESIGN.md section 5).

use super::{AgentView, Mission, MissionError, Outputs, Stage};
use protocol::guard::Drops;
use protocol::msg::{
    Body, FlightState, MissionPhase, MissionStatus, MissionSummary, StepDone, UavId, UavSummary,
};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// One UAV's line of the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UavReport {
    /// UAV id.
    pub uav: UavId,
    /// Distance flown, metres.
    pub distance_m: f64,
    /// Energy used, joules.
    pub energy_j: f64,
    /// Local (ID*) replanning calls.
    pub replans: u64,
    /// Obstacle reports it sent.
    pub obstacle_reports: u64,
    /// Cells it covered (of the cells to cover).
    pub covered_cells: u64,
    /// Smallest true clearance, metres (none when nothing was in measuring range).
    pub min_clearance_m: Option<f64>,
    /// Largest heading change per cell length flown, radians.
    pub max_turn_rad: f64,
    /// Stop-and-turn corners flown.
    pub stop_turns: u64,
    /// Contacts with obstacles.
    pub collisions: u64,
    /// Final state.
    pub final_state: String,
    /// Whether it vanished during the mission.
    pub lost: bool,
    /// Messages it published.
    pub messages_published: u64,
    /// Messages from the bus it dropped, by reason, as its last telemetry said.
    pub dropped: Drops,
}

/// The mission report (DESIGN.md section 5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MissionReport {
    /// Scenario name.
    pub scenario: String,
    /// Transport it flew over.
    pub transport: String,
    /// "completed" or "failed".
    pub outcome: String,
    /// Why it failed, if it did.
    pub failure: Option<String>,
    /// Mission kind.
    pub mission: String,
    /// Covered / reachable free cells of the known G' at the end (CONVENTIONS.md).
    pub coverage_fraction: f64,
    /// Cells to cover at the end.
    pub cells_to_cover: u64,
    /// Of those, covered.
    pub cells_covered: u64,
    /// Covered share of the field's free ground: free cells of G at the start, the
    /// margin band included (CONVENTIONS.md).
    pub coverage_fraction_of_free: f64,
    /// The field's free ground: free cells of G at the start.
    pub free_cells: u64,
    /// Of those, covered by some UAV's swath.
    pub free_cells_covered: u64,
    /// Contacts with obstacles (true world) plus UAV pairs closer than the collision
    /// distance.
    pub collisions: u64,
    /// Smallest true clearance to an obstacle over the mission, metres (none when no
    /// obstacle was ever within the agents' measuring range).
    pub min_clearance_m: Option<f64>,
    /// The safety margin, metres.
    pub margin_m: f64,
    /// Largest heading change per cell length flown, radians.
    pub max_turn_rad: f64,
    /// The turn limit, radians.
    pub max_turn_limit_rad: f64,
    /// Stop-and-turn corners flown (where no curve within the limit existed).
    pub stop_turns: u64,
    /// Smallest distance between two UAVs, metres (none with a single UAV).
    pub min_separation_m: Option<f64>,
    /// The separation radius the agents keep from each other, metres: a smaller
    /// `min_separation_m` is not a collision but a planning lapse worth a look.
    pub separation_radius_m: f64,
    /// Per UAV.
    pub per_uav: Vec<UavReport>,
    /// Replans: local (ID*) plus global (EGA remainder).
    pub replans: u64,
    /// Global EGA replans.
    pub global_replans: u64,
    /// Obstacle reports sent by agents.
    pub obstacle_reports: u64,
    /// Messages published by every process.
    pub messages_published: u64,
    /// Wire messages in the log.
    pub messages_logged: u64,
    /// Simulated duration, seconds.
    pub sim_duration_s: f64,
    /// Wall duration from the first hello to the end, seconds.
    pub wall_s: f64,
    /// Wall time of the initial plan, seconds.
    pub planning_s: f64,
    /// Lock-step ticks.
    pub ticks: u64,
    /// The log file.
    pub log: Option<PathBuf>,
    /// Messages from the bus the coordinator dropped, by reason (per UAV:
    /// [`UavReport::dropped`]).
    pub dropped: Drops,
    /// Messages dropped by every process: the coordinator and the agents.
    pub messages_dropped: u64,
}

/// What the process around a mission measured, for its report.
#[derive(Clone, Debug, Default)]
pub struct RunFigures {
    /// Transport name ("zenoh", "iceoryx2", ...).
    pub transport: String,
    /// Messages published by every process (coordinator and agents).
    pub messages_published: u64,
    /// Wire messages in the log.
    pub messages_logged: u64,
    /// Wall seconds from the first hello to the end.
    pub wall_s: f64,
    /// The log file.
    pub log: Option<PathBuf>,
    /// Messages from the bus the coordinator dropped, by reason.
    pub dropped: Drops,
}

/// A figure that is only defined when something was measured (JSON has no infinity).
fn finite(v: f64) -> Option<f64> {
    (v.is_finite() && v < f64::MAX).then_some(v)
}

/// What the UAV's processes counted, as of their last telemetry: a restarted one's
/// figures added to what the ones before it counted.
fn step_of(a: &AgentView) -> Option<StepDone> {
    let now = a.last.as_ref().and_then(|t| t.step.as_ref());
    if a.earlier.is_none() && now.is_none() {
        return None;
    }
    Some(super::merge_counts(a.earlier.as_ref(), now))
}

/// The smallest clearance the UAV's processes saw, metres.
fn min_clearance_of(a: &AgentView) -> Option<f64> {
    let now = a.last.as_ref().map(|t| t.min_clearance_m);
    match (now, a.earlier.is_some()) {
        (Some(c), _) => Some(c.min(a.earlier_min_clearance_m)),
        (None, true) => Some(a.earlier_min_clearance_m),
        (None, false) => None,
    }
}

/// Messages the UAV's earlier processes published, as far as their last telemetry
/// counted them.
fn earlier_published(a: &AgentView) -> u64 {
    a.earlier.as_ref().map_or(0, |e| e.messages_published)
}

impl Mission {
    /// Publishes the final coverage and the mission status with its summary.
    /// `published` is the number of messages the coordinator published before this
    /// call (the summary counts these two), `wall_s` the wall seconds since the first
    /// hello.
    pub fn finish(
        &mut self,
        out: &mut impl Outputs,
        published: u64,
        wall_s: f64,
        dropped: Drops,
    ) -> Result<(), MissionError> {
        self.expect(Stage::Over, "finish")?;
        out.send(self.sim_s, Body::Coverage(self.coverage_message()))?;
        let fraction = self.coverage_fraction();
        let collisions = self.uav_collisions.saturating_add(total(
            self.agents
                .values()
                .filter_map(step_of)
                .map(|s| s.collisions),
        ));
        if self.failure.is_none() && collisions > 0 {
            self.failure = Some(format!(
                "{collisions} collisions (contact with an obstacle, or two UAVs closer than {:.2} m)",
                self.collision_distance_m
            ));
        }
        let phase = match &self.failure {
            None => MissionPhase::Completed,
            Some(r) => MissionPhase::Failed { reason: r.clone() },
        };
        let steps = || self.agents.values().filter_map(step_of);
        let summary = MissionSummary {
            coverage_fraction: fraction,
            coverage_fraction_of_free: self.free_ground().fraction(),
            collisions,
            min_clearance_m: self
                .agents
                .values()
                .filter_map(min_clearance_of)
                .fold(f64::INFINITY, f64::min),
            max_turn_rad: steps().map(|s| s.max_turn_rad).fold(0.0, f64::max),
            per_uav: self.agents.values().map(|a| self.uav_summary(a)).collect(),
            replans: self
                .global_replans
                .saturating_add(total(steps().map(|s| s.replans))),
            obstacle_reports: total(steps().map(|s| s.obstacle_reports)),
            messages_published: published.saturating_add(2),
            sim_duration_s: self.sim_s,
            wall_s,
            dropped,
        };
        out.send(
            self.sim_s,
            Body::MissionStatus(MissionStatus {
                phase: phase.clone(),
                summary: Some(summary.clone()),
            }),
        )?;
        tracing::info!(
            ?phase,
            min_separation_m = self.closest.map(|c| c.distance_m),
            min_separation_at = ?self.closest.map(|c| (c.sim_s, c.pair.0, c.pair.1, c.midpoint)),
            "mission over; waiting for the agents' last messages"
        );
        self.summary = Some(summary);
        self.stage = Stage::Ended;
        Ok(())
    }

    /// Covered share of the cells to cover; for point-to-point 1 when the UAV
    /// arrived, else 0.
    fn coverage_fraction(&self) -> f64 {
        let (to_cover, done_cells) = self.coverage_counts();
        if self.point_to_point() {
            if self.failure.is_none() { 1.0 } else { 0.0 }
        } else if to_cover == 0 {
            1.0
        } else {
            done_cells as f64 / to_cover as f64
        }
    }

    fn uav_summary(&self, a: &AgentView) -> UavSummary {
        let t = a.last.as_ref();
        UavSummary {
            uav: a.uav,
            distance_m: t.map_or(0.0, |t| t.distance_m),
            energy_j: t.map_or(0.0, |t| t.energy_j),
            replans: step_of(a).map_or(0, |s| s.replans),
            covered_cells: self.covered_by.get(&a.uav).copied().unwrap_or(0),
            final_state: t.map_or(FlightState::Idle, |t| t.state),
        }
    }

    /// Agents alive whose last telemetry (with their final message count) has not
    /// come in since the end.
    pub fn awaiting_last(&self) -> Vec<UavId> {
        self.alive()
            .filter(|a| a.final_count.is_none())
            .map(|a| a.uav)
            .collect()
    }

    /// Messages the agents published: each one's final count, or for one that never
    /// sent it (it vanished) the count its last telemetry gave plus that telemetry.
    pub fn agents_published(&self) -> u64 {
        total(self.agents.values().map(|a| {
            let now = a.final_count.unwrap_or_else(|| {
                a.last
                    .as_ref()
                    .and_then(|t| t.step.as_ref())
                    .map_or(0, |s| s.messages_published.saturating_add(1))
            });
            now.saturating_add(earlier_published(a))
        }))
    }

    /// The report. Totals are the ones the final status gave; the per-UAV lines and
    /// stop turns take the agents' last telemetry into account.
    pub fn report(&self, figures: &RunFigures) -> Result<MissionReport, MissionError> {
        let Some(summary) = &self.summary else {
            return Err(MissionError::Stage {
                call: "report",
                stage: self.stage,
            });
        };
        let (to_cover, done_cells) = self.coverage_counts();
        let fleet = self.scenario.fleet();
        let free_ground = self.free_ground();
        Ok(MissionReport {
            scenario: self.scenario.name().to_string(),
            transport: figures.transport.clone(),
            outcome: if self.failure.is_none() {
                "completed"
            } else {
                "failed"
            }
            .into(),
            failure: self.failure.clone(),
            mission: if self.point_to_point() {
                "point_to_point"
            } else {
                "coverage"
            }
            .into(),
            coverage_fraction: summary.coverage_fraction,
            cells_to_cover: to_cover,
            cells_covered: done_cells,
            coverage_fraction_of_free: free_ground.fraction(),
            free_cells: free_ground.free_cells,
            free_cells_covered: free_ground.covered_cells,
            collisions: summary.collisions,
            min_clearance_m: finite(summary.min_clearance_m),
            margin_m: fleet.safety_margin_m,
            max_turn_rad: summary.max_turn_rad,
            max_turn_limit_rad: fleet.max_turn_rad(),
            stop_turns: total(
                self.agents
                    .values()
                    .filter_map(step_of)
                    .map(|s| s.stop_turns),
            ),
            min_separation_m: self.closest.map(|c| c.distance_m).and_then(finite),
            separation_radius_m: self.scenario.planner().idstar.separation_radius_m,
            per_uav: self.agents.values().map(|a| self.uav_report(a)).collect(),
            replans: summary.replans,
            global_replans: self.global_replans,
            obstacle_reports: summary.obstacle_reports,
            messages_published: figures.messages_published,
            messages_logged: figures.messages_logged,
            sim_duration_s: self.sim_s,
            wall_s: figures.wall_s,
            planning_s: self.planning_s,
            ticks: self.tick,
            log: figures.log.clone(),
            dropped: figures.dropped.clone(),
            messages_dropped: total(
                std::iter::once(protocol::guard::total(&figures.dropped)).chain(
                    self.agents
                        .values()
                        .filter_map(step_of)
                        .map(|s| protocol::guard::total(&s.dropped)),
                ),
            ),
        })
    }

    fn uav_report(&self, a: &AgentView) -> UavReport {
        let t = a.last.as_ref();
        let s = step_of(a);
        let s = s.as_ref();
        UavReport {
            uav: a.uav,
            distance_m: t.map_or(0.0, |t| t.distance_m),
            energy_j: t.map_or(0.0, |t| t.energy_j),
            replans: s.map_or(0, |s| s.replans),
            obstacle_reports: s.map_or(0, |s| s.obstacle_reports),
            covered_cells: self.covered_by.get(&a.uav).copied().unwrap_or(0),
            min_clearance_m: min_clearance_of(a).and_then(finite),
            max_turn_rad: s.map_or(0.0, |s| s.max_turn_rad),
            stop_turns: s.map_or(0, |s| s.stop_turns),
            collisions: s.map_or(0, |s| s.collisions),
            final_state: t.map_or("Idle".into(), |t| format!("{:?}", t.state)),
            lost: !a.alive && a.final_count.is_none(),
            messages_published: a
                .final_count
                .unwrap_or(0)
                .saturating_add(earlier_published(a)),
            dropped: s.map(|s| s.dropped.clone()).unwrap_or_default(),
        }
    }
}

/// The sum of counts that agents put in their telemetry: bytes from the bus, so it
/// saturates instead of wrapping (release) or panicking (debug) on absurd values.
fn total(counts: impl Iterator<Item = u64>) -> u64 {
    counts.fold(0, u64::saturating_add)
}
