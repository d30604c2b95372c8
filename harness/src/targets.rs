//! The safety targets a fleet is judged on: the mission completed with every cell
//! covered, no collision, every UAV at least the safety margin from every obstacle
//! and at least the separation radius from every other UAV.

use coordinator::mission::MissionReport;

/// Slack on the clearance and separation targets, metres: the report's figures are
/// sampled distances, equal to the target within rounding when a UAV flies the
/// margin exactly.
const DISTANCE_SLACK_M: f64 = 1e-6;

/// A target a mission missed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Breach {
    /// The outcome is not "completed".
    Failed,
    /// Covered less than every reachable cell.
    Coverage,
    /// A contact with an obstacle, or two UAVs closer than the collision distance.
    Collision,
    /// The smallest clearance to an obstacle is below the safety margin.
    Clearance,
    /// The closest two UAVs came nearer than the separation radius.
    Separation,
}

impl Breach {
    /// Every breach, in the order lines and summaries list them.
    pub const ALL: [Breach; 5] = [
        Breach::Failed,
        Breach::Coverage,
        Breach::Collision,
        Breach::Clearance,
        Breach::Separation,
    ];

    /// Its name in sweep lines and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Breach::Failed => "failed",
            Breach::Coverage => "coverage",
            Breach::Collision => "collision",
            Breach::Clearance => "clearance",
            Breach::Separation => "separation",
        }
    }
}

/// The targets `report` missed, in [`Breach::ALL`] order; empty for a safe, complete
/// mission. A clearance or separation the report does not have (no obstacle ever in
/// range, a single UAV) misses nothing.
pub fn breaches(report: &MissionReport) -> Vec<Breach> {
    let below = |v: Option<f64>, target: f64| v.is_some_and(|v| v < target - DISTANCE_SLACK_M);
    let missed = |b: &Breach| match b {
        Breach::Failed => report.outcome != "completed",
        Breach::Coverage => (report.coverage_fraction - 1.0).abs() >= 1e-12,
        Breach::Collision => report.collisions > 0,
        Breach::Clearance => below(report.min_clearance_m, report.margin_m),
        Breach::Separation => below(report.min_separation_m, report.separation_radius_m),
    };
    Breach::ALL.into_iter().filter(missed).collect()
}
