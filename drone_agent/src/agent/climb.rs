//! The last resort against ground machinery: climbing over it.
//!
//! A UAV flies the mission at `altitude_m`. When a machine of known height is about
//! to reach it and nothing on the level keeps it clear (no escape, or a conflict
//! closer than the escape could avoid), it stops and climbs to the machine's top plus
//! the margin (and [`CLIMB_HEADROOM_M`]), within `max_altitude_m`; it holds there
//! until no machine is predicted within its radius of the UAV over the escape
//! horizon, comes back down, and takes up its route again. A machine of unknown
//! height, or one too tall to clear, is never climbed over.

use super::*;

/// Room above a machine's top beyond the margin, metres: the climb target is the
/// highest top among the machines climbed over plus the margin plus this.
pub const CLIMB_HEADROOM_M: f64 = 0.5;

/// A climb over machinery in progress.
#[derive(Clone, Debug)]
pub(super) struct Climb {
    /// A plan that arrived while climbed, installed once the UAV is back down.
    pub(super) pending_plan: Option<RoutePlan>,
}

impl Agent {
    /// Whether the fleet's altitude limits leave room to climb at all.
    fn may_climb(&self) -> bool {
        self.config.max_altitude_m > self.config.altitude_m
    }

    /// The altitude that clears every machine in `machines`: the highest top plus the
    /// margin and [`CLIMB_HEADROOM_M`], at least the flight altitude; `None` when one
    /// has no known height or its top plus the margin is above `max_altitude_m`.
    fn clearing_altitude<'a>(
        &self,
        machines: impl IntoIterator<Item = &'a TrackedObstacle>,
    ) -> Option<f64> {
        let margin = self.config.idstar.collision.margin_m;
        let mut target = self.config.altitude_m;
        for m in machines {
            let top = m.height_m?;
            if top + margin > self.config.max_altitude_m {
                return None;
            }
            target = target.max(top + margin + CLIMB_HEADROOM_M);
        }
        Some(target.min(self.config.max_altitude_m))
    }

    /// The tracked machines predicted within their radius of the UAV, holding where
    /// it is, over the next `span_s` seconds.
    fn machines_reaching(&self, span_s: f64) -> Vec<&TrackedObstacle> {
        let cell = self.known.cell_size();
        let step = self.config.idstar.separation.step_s;
        self.tracked
            .values()
            .filter(|t| matches!(t.source, ObstacleSource::Equipment(_)))
            .filter(|t| {
                escape::threatened(
                    std::slice::from_ref(*t),
                    cell,
                    self.uav.position,
                    self.time_s,
                    span_s,
                    step,
                    0.0,
                )
            })
            .collect()
    }

    /// Climbs over the machines among `threats` that would reach the UAV where it
    /// holds over the escape horizon, when their heights allow it: holds position,
    /// abandons an escape in progress and leaves its route until it is back down.
    /// False, and nothing changes, when no machine reaches it or one cannot be
    /// climbed over.
    pub(super) fn try_climb(
        &mut self,
        threats: &[TrackedObstacle],
        why: &str,
        out: &mut Vec<AgentOutput>,
    ) -> bool {
        if self.climb.is_some() || !self.may_climb() {
            return false;
        }
        let reaching: Vec<ObstacleSource> = self
            .machines_reaching(self.config.escape_horizon_s)
            .into_iter()
            .filter(|m| threats.iter().any(|t| t.source == m.source))
            .map(|m| m.source.clone())
            .collect();
        if reaching.is_empty() {
            return false;
        }
        let Some(target) =
            self.clearing_altitude(reaching.iter().filter_map(|s| self.tracked.get(s)))
        else {
            return false;
        };
        self.begin_climb(target, &reaching, why, out);
        true
    }

    /// Climbs when a machine is predicted within its radius of the UAV, along what it
    /// flies (or where it holds), sooner than twice the climb to clear it plus the
    /// reaction time: nothing on the level can then avoid it. Twice, because the
    /// radius is reached before the footprint, and a UAV only half way up when the
    /// machine arrives keeps less than the margin from its top (docs/BENCHMARKS.md
    /// has the sweeps at once and twice).
    fn check_imminent(&mut self, out: &mut Vec<AgentOutput>) {
        if !self.may_climb() {
            return;
        }
        let machines: Vec<TrackedObstacle> = self
            .tracked
            .values()
            .filter(|t| matches!(t.source, ObstacleSource::Equipment(_)) && t.height_m.is_some())
            .cloned()
            .collect();
        if machines.is_empty() {
            return;
        }
        let Some(top) = self.clearing_altitude(&machines) else {
            return;
        };
        let rate = self.config.flight.climb_rate_mps;
        let horizon =
            2.0 * (top - self.uav.altitude_m).max(0.0) / rate + self.config.reaction_time_s;
        let flying = matches!(self.state, AgentState::Flying | AgentState::Replanning);
        let track = match self.plan.as_ref() {
            Some(p) if flying => self.fly_ahead(&p.trajectory, &self.uav, horizon),
            _ => vec![TimedPoint {
                tau_s: 0.0,
                position: self.uav.position,
                progress_m: self.uav.progress_m,
            }],
        };
        // Every sample up to the horizon; a UAV holding (or arrived) stays where it is.
        let step = 0.5 * self.config.idstar.separation.step_s;
        let n = (horizon / step).ceil() as usize;
        let timed: Vec<TimedPoint> = (0..=n)
            .map(|k| {
                let tp = track.get(k).or(track.last());
                TimedPoint {
                    tau_s: (k as f64 * step).min(horizon),
                    position: tp.map_or(self.uav.position, |tp| tp.position),
                    progress_m: tp.map_or(self.uav.progress_m, |tp| tp.progress_m),
                }
            })
            .collect();
        let conflict: Vec<ObstacleSource> = machines
            .iter()
            .filter(|m| {
                self.first_conflict(&timed, std::slice::from_ref(*m), true)
                    .is_some()
            })
            .map(|m| m.source.clone())
            .collect();
        if conflict.is_empty() {
            return;
        }
        let Some(target) =
            self.clearing_altitude(conflict.iter().filter_map(|s| self.tracked.get(s)))
        else {
            return;
        };
        self.begin_climb(
            target,
            &conflict,
            "climbing over a moving obstacle about to reach the UAV",
            out,
        );
    }

    fn begin_climb(
        &mut self,
        target_m: f64,
        over: &[ObstacleSource],
        why: &str,
        out: &mut Vec<AgentOutput>,
    ) {
        // Hold where the UAV is: an escape in progress ends here, the route waits.
        if self.escape.is_some() {
            self.finish_escape(out);
        }
        if matches!(
            self.state,
            AgentState::Flying | AgentState::Replanning | AgentState::Unsafe
        ) {
            // Back down, the route is retried from where the UAV held.
            let s = self.uav.progress_m;
            if let Some(p) = self.plan.as_mut() {
                p.pending_block.get_or_insert((s, s));
            }
            self.set_state(AgentState::Unsafe, why, out);
        }
        self.uav.speed_mps = 0.0;
        self.uav.target_altitude_m = target_m;
        self.climb = Some(Climb { pending_plan: None });
        self.climbs += 1;
        tracing::info!(
            uav = self.config.uav,
            t = self.time_s,
            at = ?self.uav.position,
            from_m = self.uav.altitude_m,
            to_m = target_m,
            over = ?over,
            "{why}"
        );
    }

    /// While climbed: keeps the altitude that clears every machine predicted within
    /// its radius of the UAV over the escape horizon; with none, comes back down to
    /// the flight altitude and, once there, takes up its route (a plan that came
    /// meanwhile, or a retry of the one it held on).
    pub(super) fn check_climb(&mut self, out: &mut Vec<AgentOutput>) {
        if self.climb.is_none() {
            self.check_imminent(out);
            return;
        }
        let reaching = self.machines_reaching(self.config.escape_horizon_s);
        if !reaching.is_empty() {
            // A machine of unknown height that came meanwhile cannot be cleared: stay
            // as high as the climb went.
            if let Some(target) = self.clearing_altitude(reaching) {
                self.uav.target_altitude_m = self.uav.target_altitude_m.max(target);
            }
            return;
        }
        let cruise = self.config.altitude_m;
        self.uav.target_altitude_m = cruise;
        if self.uav.altitude_m > cruise {
            return;
        }
        let pending = self.climb.take().and_then(|c| c.pending_plan);
        tracing::info!(
            uav = self.config.uav,
            t = self.time_s,
            at = ?self.uav.position,
            "back at flight altitude; the machinery has passed"
        );
        self.timers.unsafe_try_s = f64::NEG_INFINITY;
        if let Some(plan) = pending {
            self.set_plan(plan, out);
        }
    }
}
