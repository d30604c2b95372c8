//! The line-up of Table 5.1 and the place where the planners of other crates plug in.
//!
//! The nine baselines of this crate are [`baseline_planners`]. The remaining three rows
//! (EGA alone, ID* alone, EGA+ID*) come from `coordinator` and `drone_agent`; the
//! integrator wraps them as [`Planner`]s (a closure is enough, see [`FnPlanner`]) and
//! passes them in [`ExternalPlanners`] to [`paper_lineup`], which returns all twelve in
//! the paper's row order:
//!
//! ```
//! use baselines::{FnPlanner, ExternalPlanners, PlanOutcome, paper_lineup};
//! let ega = FnPlanner::new("EGA", |_problem, _seed| PlanOutcome::default());
//! let lineup = paper_lineup(ExternalPlanners { ega: Some(Box::new(ega)), ..Default::default() });
//! let names: Vec<&str> = lineup.iter().map(|p| p.name()).collect();
//! assert_eq!(names, ["PSO", "ACO", "GA", "DWA", "D*", "A*", "EGA", "IACO", "Q Learning", "A*+DWA"]);
//! ```

use crate::aco::Aco;
use crate::astar::AStar;
use crate::astar_dwa::AStarDwa;
use crate::dstar::DStar;
use crate::dwa::Dwa;
use crate::ga::Ga;
use crate::iaco::Iaco;
use crate::planner::{PlanOutcome, Planner};
use crate::problem::Problem;
use crate::pso::Pso;

/// The rows of the paper's Table 5.1, in its order.
pub const PAPER_ROWS: [&str; 12] = [
    "PSO",
    "ACO",
    "GA",
    "DWA",
    "D*",
    "A*",
    "EGA",
    "ID*",
    "IACO",
    "Q Learning",
    "A*+DWA",
    "EGA+ID*",
];

/// Row name of the EGA as the paper describes it (Algorithm 1): random-walk initial
/// population, no any-angle seed, no quality bound, its normal generations.
pub const EGA_PAPER_ROW: &str = "EGA (paper: random walks)";
/// Row name of the EGA as the fleet plans with it: seeded with the any-angle shortest
/// path and stopped at a quality bound from that same path, so it measures the
/// any-angle search (paper row "EGA").
pub const EGA_SEEDED_ROW: &str = "EGA (seeded with any-angle path)";

/// The rows this project's table prints, in order: the paper's, with its one "EGA"
/// row as two ([`EGA_PAPER_ROW`], then [`EGA_SEEDED_ROW`]).
pub const TABLE_ROWS: [&str; 13] = [
    "PSO",
    "ACO",
    "GA",
    "DWA",
    "D*",
    "A*",
    EGA_PAPER_ROW,
    EGA_SEEDED_ROW,
    "ID*",
    "IACO",
    "Q Learning",
    "A*+DWA",
    "EGA+ID*",
];

/// A boxed planner, as the table runner takes them.
pub type BoxedPlanner = Box<dyn Planner>;

/// The nine baselines of this crate with default parameters, in the paper's order.
pub fn baseline_planners() -> Vec<BoxedPlanner> {
    vec![
        Box::new(Pso::default()),
        Box::new(Aco::default()),
        Box::new(Ga::default()),
        Box::new(Dwa::default()),
        Box::new(DStar),
        Box::new(AStar),
        Box::new(Iaco::default()),
        Box::new(crate::qlearning::QLearning::default()),
        Box::new(AStarDwa::default()),
    ]
}

/// The rows other crates provide; any left `None` is left out of the line-up.
#[derive(Default)]
pub struct ExternalPlanners {
    /// The EGA as the paper describes it (random walks only, no bound), placed just
    /// before `ega` (row [`EGA_PAPER_ROW`] in this project's table).
    pub ega_paper: Option<BoxedPlanner>,
    /// The EGA alone as the fleet plans (coordinator, point-to-point mode), in the
    /// paper's row "EGA" (row [`EGA_SEEDED_ROW`] in this project's table).
    pub ega: Option<BoxedPlanner>,
    /// ID* alone (drone_agent), row "ID*".
    pub idstar: Option<BoxedPlanner>,
    /// The EGA's route flown with ID*, row "EGA+ID*".
    pub ega_idstar: Option<BoxedPlanner>,
}

/// All rows of Table 5.1 that are available, in the paper's order: the nine baselines
/// and whichever of the external ones are given (`ega_paper` just before `ega`).
pub fn paper_lineup(external: ExternalPlanners) -> Vec<BoxedPlanner> {
    let mut base = baseline_planners().into_iter();
    let mut out: Vec<BoxedPlanner> = Vec::with_capacity(13);
    let mut ega_paper = external.ega_paper;
    let mut ext = [
        ("EGA", external.ega),
        ("ID*", external.idstar),
        ("EGA+ID*", external.ega_idstar),
    ];
    for row in PAPER_ROWS {
        if row == "EGA"
            && let Some(p) = ega_paper.take()
        {
            out.push(p);
        }
        if let Some(slot) = ext.iter_mut().find(|(n, _)| *n == row) {
            if let Some(p) = slot.1.take() {
                out.push(p);
            }
        } else if let Some(p) = base.next() {
            out.push(p);
        }
    }
    out
}

/// A planner made of a name and a closure, the adapter for planners that live in other
/// crates: `FnPlanner::new("EGA", |problem, seed| ...)`. The closure must be
/// deterministic in its arguments and must not read the clock (the runner times it).
pub struct FnPlanner<F> {
    name: String,
    f: F,
}

impl<F: Fn(&Problem, u64) -> PlanOutcome> FnPlanner<F> {
    /// A planner called `name` that runs `f`.
    pub fn new(name: impl Into<String>, f: F) -> Self {
        Self {
            name: name.into(),
            f,
        }
    }
}

impl<F: Fn(&Problem, u64) -> PlanOutcome> Planner for FnPlanner<F> {
    fn name(&self) -> &str {
        &self.name
    }

    fn plan(&self, problem: &Problem, seed: u64) -> PlanOutcome {
        (self.f)(problem, seed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_ega_rows_stand_where_the_papers_ega_row_does() {
        let named = |n: &'static str| -> Option<BoxedPlanner> {
            Some(Box::new(FnPlanner::new(n, |_: &Problem, _| {
                PlanOutcome::default()
            })))
        };
        let lineup = paper_lineup(ExternalPlanners {
            ega_paper: named(EGA_PAPER_ROW),
            ega: named(EGA_SEEDED_ROW),
            idstar: named("ID*"),
            ega_idstar: named("EGA+ID*"),
        });
        let names: Vec<&str> = lineup.iter().map(|p| p.name()).collect();
        assert_eq!(names, TABLE_ROWS);
        assert_eq!(
            crate::report::paper_row(EGA_PAPER_ROW).map(|r| r.name),
            Some("EGA")
        );
        assert_eq!(
            crate::report::paper_row(EGA_SEEDED_ROW).map(|r| r.name),
            Some("EGA")
        );
        // Without the paper EGA the line-up is the paper's twelve, as before.
        let twelve = paper_lineup(ExternalPlanners {
            ega_paper: None,
            ega: named("EGA"),
            idstar: named("ID*"),
            ega_idstar: named("EGA+ID*"),
        });
        let names: Vec<&str> = twelve.iter().map(|p| p.name()).collect();
        assert_eq!(names, PAPER_ROWS);
    }
}
