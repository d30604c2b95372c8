//! The fleet-level entry point: partition, then one EGA plan per UAV.
//!
//! [`plan_fleet`] is what `agrifleet plan SCENARIO --out plan.json` calls, on
//! [`FleetPlanInput::from_scenario`] (see [`crate::from_scenario`]). Its input
//! ([`FleetPlanInput`]) and output ([`FleetPlan`]) are serde values, so a planning call
//! can be recorded and re-run by `replay --verify` and compared bit for bit. UAVs are
//! planned on `threads` threads (`std::thread::scope`); each UAV's seed is derived from
//! the input seed and its index, so the result does not depend on the thread count.

use crate::coverage::{CoverageChromosome, CoverageParams, CoverageSetup, plan_coverage};
use crate::ega::fitness::FuzzyFitness;
use crate::ega::{EgaParams, GenerationStats};
use crate::error::PlanError;
use crate::partition::{Partition, PartitionParams, partition};
use crate::point_to_point::{
    PointToPointParams, PointToPointSetup, Waypoints, plan_point_to_point,
};
use crate::region::RegionMask;
use crate::swath::Swath;
use crate::turn::TurnLimit;
use field_model::energy::EnergyModel;
use field_model::morphology::{RefineParams, Refinement, refine};
use field_model::{Cell, Grid, Point};
use protocol::msg::FreeGround;
use serde::{Deserialize, Serialize};

/// What the fleet is asked to do.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MissionKind {
    /// Cover every reachable free cell of G'.
    Coverage,
    /// Every UAV flies from its start to `goal` (the paper's experiment with one UAV).
    PointToPoint {
        /// D, metres.
        goal: Point,
    },
}

/// Everything one fleet planning call depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FleetPlanInput {
    /// The known field G.
    pub grid: Grid,
    /// How G' is made from G.
    pub refine: RefineParams,
    /// Start of each UAV, metres (field frame).
    pub starts: Vec<Point>,
    /// Energy model of the UAVs.
    pub energy: EnergyModel,
    /// Largest heading change per cell length, radians.
    pub max_turn_rad: f64,
    /// Coverage parameters (swath width...).
    pub coverage: CoverageParams,
    /// Point-to-point parameters (safety margin...).
    pub point_to_point: PointToPointParams,
    /// EGA parameters.
    pub ega: EgaParams,
    /// Partition parameters.
    pub partition: PartitionParams,
    /// Fitness weights.
    pub fitness: FuzzyFitness,
    /// The mission.
    pub mission: MissionKind,
    /// Seed of every random draw.
    pub seed: u64,
    /// Per-cell uncertainty in `[0, 1]` (e.g. near reported moving equipment), for
    /// eq. 3.6; `None` = none known.
    pub uncertainty: Option<Vec<f32>>,
    /// Threads to plan UAVs on (results do not depend on it).
    pub threads: usize,
}

impl FleetPlanInput {
    /// A coverage input with default parameters.
    pub fn coverage(grid: Grid, starts: Vec<Point>, swath_width_m: f64, seed: u64) -> Self {
        Self {
            grid,
            refine: RefineParams::default(),
            starts,
            energy: EnergyModel::default(),
            max_turn_rad: std::f64::consts::FRAC_PI_6,
            coverage: CoverageParams {
                swath_width_m,
                ..Default::default()
            },
            point_to_point: PointToPointParams::default(),
            ega: EgaParams::default(),
            partition: PartitionParams::default(),
            fitness: FuzzyFitness::default(),
            mission: MissionKind::Coverage,
            seed,
            uncertainty: None,
            threads: 2,
        }
    }

    /// The coverage problem of one UAV of this input: `region` of G' `gp`, from
    /// `start`, with this input's energy model, turn limit, fitness and uncertainty.
    pub fn coverage_setup<'a>(
        &'a self,
        gp: &'a Grid,
        region: &'a RegionMask,
        start: Point,
    ) -> CoverageSetup<'a> {
        CoverageSetup {
            gp,
            region,
            start,
            energy: &self.energy,
            turn: self.turn_limit(),
            fitness: &self.fitness,
            uncertainty: self.uncertainty.as_deref(),
        }
    }

    /// The turn limit on this input's grid.
    pub fn turn_limit(&self) -> TurnLimit {
        TurnLimit {
            max_turn_rad: self.max_turn_rad,
            cell_size_m: self.grid.cell_size(),
        }
    }

    /// G' of this input.
    pub fn refined(&self) -> Result<Grid, PlanError> {
        Ok(refine(&self.grid, &self.refine)?)
    }

    /// G' of this input with the stages that made it, for callers that keep G' up to
    /// date as `grid` changes ([`Refinement::update`]: the same G' as
    /// [`FleetPlanInput::refined`], recomputed only where a change reaches).
    pub fn refinement(&self) -> Result<Refinement, PlanError> {
        Ok(Refinement::new(&self.grid, &self.refine)?)
    }

    /// Start cells on `gp`, or [`PlanError::StartBlocked`] for a start outside the grid.
    pub fn start_cells(&self, gp: &Grid) -> Result<Vec<Cell>, PlanError> {
        self.starts
            .iter()
            .enumerate()
            .map(|(uav, p)| {
                gp.cell_at(*p).ok_or(PlanError::StartBlocked {
                    uav,
                    x: (p.x / gp.cell_size()).floor() as i64,
                    y: (p.y / gp.cell_size()).floor() as i64,
                    why: "outside the grid",
                })
            })
            .collect()
    }
}

/// The chromosome behind a UAV's route, for warm starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum PlanChromosome {
    /// Coverage: swath order and directions.
    Coverage(CoverageChromosome),
    /// Point to point: waypoints.
    Waypoints(Waypoints),
}

/// One UAV's plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UavPlan {
    /// Index of the UAV.
    pub uav: usize,
    /// Route polyline, metres, field frame; starts at the UAV.
    pub route: Vec<Point>,
    /// Critical nodes (where the heading changes), first and last included.
    pub critical_nodes: Vec<Point>,
    /// Route length, metres.
    pub length_m: f64,
    /// Route energy, joules.
    pub energy_j: f64,
    /// Largest heading change at a vertex, radians.
    pub max_turn_rad: f64,
    /// Corners the turn limit forbids.
    pub sharp_corners: usize,
    /// Region cells covered (coverage), row-major.
    pub covered_cells: Vec<Cell>,
    /// Number of covered cells.
    pub covered_cell_count: usize,
    /// Cells of the UAV's region (coverage).
    pub region_cells: usize,
    /// Lower bound of the route length: area / swath width (coverage) or the
    /// any-angle shortest path (point to point, straight line if none), metres.
    pub lower_bound_m: f64,
    /// `length_m / lower_bound_m`.
    pub ratio: f64,
    /// Sweep angle (coverage), radians.
    pub sweep_angle_rad: f64,
    /// Swaths (coverage).
    pub swaths: Vec<Swath>,
    /// Best fitness per generation.
    pub fitness_history: Vec<f64>,
    /// Best route's distance to target per generation (point to point), metres.
    pub distance_to_target_history: Vec<f64>,
    /// The best chromosome.
    pub chromosome: PlanChromosome,
    /// Smallest clearance from G's obstacles (point to point), metres.
    pub min_clearance_m: Option<f64>,
}

impl UavPlan {
    /// Length of the route from the UAV's start to where it enters its first swath,
    /// metres: the approach a coverage route has and a coverage pattern planned
    /// without a start (as Fields2Cover plans) has not. `None` for a point-to-point
    /// plan, or where the entry is not a vertex of the route (turn repair moved it).
    pub fn approach_m(&self) -> Option<f64> {
        let PlanChromosome::Coverage(c) = &self.chromosome else {
            return None;
        };
        let g = c.flown().next()?;
        let entry = self.swaths.get(g.0 as usize)?.ends(g.1).0;
        let k = self.route.iter().position(|p| (p - entry).norm() < 1e-6)?;
        Some(
            self.route[..=k]
                .windows(2)
                .map(|w| (w[1] - w[0]).norm())
                .sum(),
        )
    }
}

/// Partition statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartitionStats {
    /// max / min work.
    pub imbalance: f64,
    /// Work per region.
    pub work: Vec<f64>,
    /// Cells per region.
    pub cell_counts: Vec<usize>,
    /// Free G' cells no start reaches.
    pub unreachable_cells: Vec<Cell>,
    /// Weight updates.
    pub iterations: usize,
    /// UAVs whose region does not hold their start (they ferry to it), by index.
    pub ferrying_uavs: Vec<usize>,
}

/// A fleet plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FleetPlan {
    /// One plan per UAV, by index. A UAV with nothing to do (empty region, no route)
    /// has no entry.
    pub uavs: Vec<UavPlan>,
    /// The partition (coverage; one region holding everything for point to point).
    pub partition: Partition,
    /// Its statistics.
    pub partition_stats: PartitionStats,
    /// Coverage lower bound of the whole mission: free reachable area / swath width,
    /// metres (point to point: sum of the per-UAV lower bounds).
    pub coverage_lower_bound_m: f64,
    /// Sum of the route lengths, metres.
    pub total_length_m: f64,
    /// `total_length_m / coverage_lower_bound_m`.
    pub coverage_ratio: f64,
    /// Cells to cover (reachable free cells of G').
    pub cells_to_cover: usize,
    /// Of those, covered by some route.
    pub cells_covered: usize,
    /// `cells_covered / cells_to_cover`.
    pub coverage_fraction: f64,
}

impl FleetPlan {
    /// The field's free ground its routes see: the free cells of `g` (G, the field
    /// the plan was made on, not G') and of those the ones whose centre lies within
    /// `swath_width_m / 2` of some route. Unlike [`FleetPlan::cells_covered`] it
    /// counts the margin band around obstacles, which routes keep out of but swaths
    /// reach into (docs/CONVENTIONS.md, "What covered means").
    pub fn free_ground(&self, g: &Grid, swath_width_m: f64) -> FreeGround {
        let mut seen = vec![false; g.len()];
        for u in &self.uavs {
            field_model::geometry::mark_swath(g, &u.route, swath_width_m, &mut seen);
        }
        let mut ground = FreeGround::default();
        for (i, seen) in seen.into_iter().enumerate() {
            if g.is_free_index(i) {
                ground.free_cells += 1;
                ground.covered_cells += u64::from(seen);
            }
        }
        ground
    }
}

/// Progress of a planning call, for a progress bar.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// UAV being planned.
    pub uav: usize,
    /// Generation just finished.
    pub generation: usize,
    /// MaxGen.
    pub max_generations: usize,
}

/// Seed of UAV `uav` from the call's seed (SplitMix64 of both).
pub fn uav_seed(seed: u64, uav: usize) -> u64 {
    let mut z = seed
        ^ (uav as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Plans the whole fleet: partition (coverage), then one EGA run per UAV.
pub fn plan_fleet(
    input: &FleetPlanInput,
    progress: Option<&(dyn Fn(Progress) + Sync)>,
) -> Result<FleetPlan, PlanError> {
    if input.starts.is_empty() {
        return Err(PlanError::EmptyFleet);
    }
    if !(input.max_turn_rad.is_finite() && input.max_turn_rad > 0.0) {
        return Err(PlanError::InvalidParameter {
            name: "max_turn_rad",
            value: input.max_turn_rad,
            why: "must be positive",
        });
    }
    if !(input.coverage.swath_width_m.is_finite() && input.coverage.swath_width_m > 0.0) {
        return Err(PlanError::InvalidParameter {
            name: "swath_width_m",
            value: input.coverage.swath_width_m,
            why: "must be positive",
        });
    }
    let gp = input.refined()?;
    let starts = input.start_cells(&gp)?;
    match &input.mission {
        MissionKind::Coverage => plan_coverage_fleet(input, &gp, &starts, progress),
        MissionKind::PointToPoint { goal } => plan_p2p_fleet(input, &gp, &starts, *goal, progress),
    }
}

fn plan_coverage_fleet(
    input: &FleetPlanInput,
    gp: &Grid,
    starts: &[Cell],
    progress: Option<&(dyn Fn(Progress) + Sync)>,
) -> Result<FleetPlan, PlanError> {
    let part = partition(gp, starts, &input.partition)?;
    let max_gen = input.ega.max_generations;
    let plans: Vec<Option<UavPlan>> =
        crate::partition::parallel_map(starts.len(), input.threads, |uav| {
            let region = part.region_mask(uav);
            let setup = input.coverage_setup(gp, &region, input.starts[uav]);
            let cb = |s: &GenerationStats| {
                if let Some(p) = progress {
                    p(Progress {
                        uav,
                        generation: s.generation,
                        max_generations: max_gen,
                    });
                }
            };
            plan_coverage(
                setup,
                &input.coverage,
                &input.ega,
                uav_seed(input.seed, uav),
                None,
                cb,
            )
            .map(|c| UavPlan {
                uav,
                critical_nodes: c.route.critical_nodes.clone(),
                length_m: c.route.length_m,
                energy_j: c.route.energy_j,
                max_turn_rad: c.route.max_turn_rad,
                sharp_corners: c.route.sharp_corners,
                covered_cell_count: c.covered_cells.len(),
                covered_cells: c.covered_cells,
                region_cells: c.region_cells,
                lower_bound_m: c.lower_bound_m,
                ratio: c.route.length_m / c.lower_bound_m.max(1e-9),
                sweep_angle_rad: c.sweep_angle_rad,
                swaths: c.swaths,
                fitness_history: c.fitness_history,
                distance_to_target_history: Vec::new(),
                chromosome: PlanChromosome::Coverage(c.chromosome),
                min_clearance_m: None,
                route: c.route.points,
            })
        });
    Ok(assemble(
        input,
        gp,
        part,
        plans.into_iter().flatten().collect(),
    ))
}

fn assemble(input: &FleetPlanInput, gp: &Grid, part: Partition, uavs: Vec<UavPlan>) -> FleetPlan {
    let s2 = gp.cell_size() * gp.cell_size();
    let cells_to_cover = part.total_cells();
    let lb = match input.mission {
        MissionKind::Coverage => cells_to_cover as f64 * s2 / input.coverage.swath_width_m,
        MissionKind::PointToPoint { .. } => uavs.iter().map(|u| u.lower_bound_m).sum(),
    };
    let total: f64 = uavs.iter().map(|u| u.length_m).sum();
    let cells_covered = uavs.iter().map(|u| u.covered_cell_count).sum();
    FleetPlan {
        partition_stats: PartitionStats {
            imbalance: part.imbalance,
            work: part.work.clone(),
            cell_counts: part.cell_counts.clone(),
            unreachable_cells: part.unreachable.clone(),
            iterations: part.iterations,
            ferrying_uavs: (0..part.seeds.len())
                .filter(|_| input.mission == MissionKind::Coverage)
                .filter(|&u| {
                    input
                        .starts
                        .get(u)
                        .and_then(|p| gp.cell_at(*p))
                        .is_some_and(|c| part.labels[gp.index(c)] as usize != u)
                })
                .collect(),
        },
        partition: part,
        coverage_lower_bound_m: lb,
        total_length_m: total,
        coverage_ratio: total / lb.max(1e-9),
        cells_to_cover,
        cells_covered,
        coverage_fraction: if cells_to_cover > 0 {
            cells_covered as f64 / cells_to_cover as f64
        } else {
            1.0
        },
        uavs,
    }
}

fn plan_p2p_fleet(
    input: &FleetPlanInput,
    gp: &Grid,
    starts: &[Cell],
    goal: Point,
    progress: Option<&(dyn Fn(Progress) + Sync)>,
) -> Result<FleetPlan, PlanError> {
    if gp.cell_at(goal).is_none_or(|c| !gp.is_free(c)) {
        return Err(PlanError::EndpointBlocked {
            which: "destination",
            x_m: goal.x,
            y_m: goal.y,
        });
    }
    crate::partition::check_starts(gp, starts)?;
    let turn = input.turn_limit();
    let max_gen = input.ega.max_generations;
    let plans: Vec<Option<UavPlan>> =
        crate::partition::parallel_map(starts.len(), input.threads, |uav| {
            let setup = PointToPointSetup {
                g: &input.grid,
                gp,
                start: input.starts[uav],
                goal,
                energy: &input.energy,
                turn,
                fitness: &input.fitness,
                uncertainty: input.uncertainty.as_deref(),
            };
            let cb = |s: &GenerationStats| {
                if let Some(p) = progress {
                    p(Progress {
                        uav,
                        generation: s.generation,
                        max_generations: max_gen,
                    });
                }
            };
            plan_point_to_point(
                setup,
                &input.point_to_point,
                &input.ega,
                uav_seed(input.seed, uav),
                None,
                cb,
            )
            .map(|p| {
                let lb = p
                    .reference_length_m
                    .unwrap_or((goal - input.starts[uav]).norm());
                UavPlan {
                    uav,
                    critical_nodes: p.route.critical_nodes.clone(),
                    length_m: p.route.length_m,
                    energy_j: p.route.energy_j,
                    max_turn_rad: p.route.max_turn_rad,
                    sharp_corners: p.route.sharp_corners,
                    covered_cells: Vec::new(),
                    covered_cell_count: 0,
                    region_cells: 0,
                    lower_bound_m: lb,
                    ratio: p.route.length_m / lb.max(1e-9),
                    sweep_angle_rad: 0.0,
                    swaths: Vec::new(),
                    fitness_history: p.history.iter().map(|h| h.best_fitness).collect(),
                    distance_to_target_history: p
                        .history
                        .iter()
                        .map(|h| h.distance_to_target_m)
                        .collect(),
                    chromosome: PlanChromosome::Waypoints(p.chromosome),
                    min_clearance_m: Some(p.min_clearance_m),
                    route: p.route.points,
                }
            })
        });
    let n = gp.len();
    let part = Partition {
        width: gp.width(),
        height: gp.height(),
        labels: vec![crate::partition::NO_REGION; n],
        work: vec![0.0; starts.len()],
        cell_counts: vec![0; starts.len()],
        imbalance: 1.0,
        unreachable: Vec::new(),
        iterations: 0,
        repaired_cells: 0,
        seeds: starts.to_vec(),
        exchanged_cells: 0,
    };
    Ok(assemble(
        input,
        gp,
        part,
        plans.into_iter().flatten().collect(),
    ))
}
