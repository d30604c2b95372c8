//! Map updates: sensing, peers' reports, the known map, tracked moving obstacles,
//! and which arcs of the trajectory they block.

use super::*;

impl Agent {
    pub(super) fn apply_reading(&mut self, mut reading: SensorReading, out: &mut Vec<AgentOutput>) {
        if !self.anticipated.is_empty() {
            let a = &self.anticipated;
            reading.cleared.retain(|c| !a.contains(c));
        }
        let changes: Vec<(Cell, bool)> = reading
            .newly_blocked
            .iter()
            .map(|&c| (c, true))
            .chain(reading.cleared.iter().map(|&c| (c, false)))
            .filter(|(c, _)| self.known.contains(*c))
            .collect();
        let mut moving = Vec::new();
        for m in &reading.moving {
            self.track_equipment(
                &MovingSighting {
                    name: m.name.clone(),
                    position: m.position,
                    velocity: m.velocity,
                    cells: m.cells.clone(),
                    height_m: m.height_m,
                },
                reading.time_s,
            );
            let due =
                self.timers.moving_report_s.get(&m.name).is_none_or(|&t| {
                    reading.time_s - t >= self.config.moving_report_period_s - 1e-9
                });
            if due {
                self.timers
                    .moving_report_s
                    .insert(m.name.clone(), reading.time_s);
                moving.push(MovingSighting {
                    name: m.name.clone(),
                    position: m.position,
                    velocity: m.velocity,
                    cells: m.cells.clone(),
                    height_m: m.height_m,
                });
            }
        }
        if !reading.moving.is_empty() {
            self.refresh_moving();
        }
        if !changes.is_empty() || !moving.is_empty() {
            out.push(AgentOutput::Report(ObstacleReport {
                reporter: self.config.uav,
                sensed_s: reading.time_s,
                added: reading.newly_blocked.clone(),
                cleared: reading.cleared.clone(),
                moving,
            }));
        }
        self.apply_static(&changes, out);
    }

    pub(super) fn track_equipment(&mut self, m: &MovingSighting, observed_s: f64) {
        let key = ObstacleSource::Equipment(m.name.clone());
        if self
            .tracked
            .get(&key)
            .is_some_and(|t| t.observed_s > observed_s)
        {
            return;
        }
        self.tracked.insert(
            key.clone(),
            TrackedObstacle {
                source: key,
                observed_s,
                position: m.position,
                velocity: m.velocity,
                cells: m.cells.clone(),
                radius_m: self.config.idstar.moving_threshold_m(),
                height_m: m.height_m,
            },
        );
    }

    pub(super) fn prune_tracked(&mut self, now: f64) {
        let sep = &self.config.idstar.separation;
        self.tracked
            .retain(|_, t| now - t.observed_s <= sep.max_age_of(&t.source));
    }

    /// The tracked obstacles changed (or time moved their predictions): the planner's
    /// moving layer is due at this instant.
    pub(super) fn refresh_moving(&mut self) {
        self.moving_stale_since = Some(self.time_s);
    }

    /// Brings the planner's moving layer up to date, predicted from the instant it
    /// fell due. Only the planner's searches and leg checks read that layer, and
    /// rebuilding it at every peer update and sensing was most of an agent's CPU.
    /// The layer equals the one an eager rebuild would have left: every change of
    /// `tracked` calls [`Agent::refresh_moving`].
    pub(super) fn sync_moving(&mut self) {
        if let Some(t) = self.moving_stale_since.take() {
            let list: Vec<TrackedObstacle> = self.tracked.values().cloned().collect();
            std::sync::Arc::make_mut(&mut self.planner).set_moving(list, t);
        }
    }

    /// Static changes into the map, then a check of the trajectory near them.
    pub(super) fn apply_static(&mut self, changes: &[(Cell, bool)], out: &mut Vec<AgentOutput>) {
        if changes.is_empty() {
            return;
        }
        std::sync::Arc::make_mut(&mut self.planner).apply_static(changes);
        let added: Vec<Cell> = changes
            .iter()
            .filter(|(_, b)| *b)
            .map(|(c, _)| *c)
            .collect();
        if self.escape.is_some() {
            // The escape is re-checked against the map every sensing period.
            return;
        }
        if matches!(self.state, AgentState::Unsafe) {
            self.retry_unsafe(out);
            return;
        }
        if !matches!(self.state, AgentState::Flying | AgentState::Replanning) || added.is_empty() {
            return;
        }
        if let Some(b) = self.blocked_near(&added) {
            self.replan(b, "obstacle on the path ahead", out);
        }
    }

    /// The clearance the trajectory must keep from obstacle cell `c`: T' for an
    /// obstacle the coordinator did not know, the margin for one it did.
    pub(super) fn required_clearance(&self, c: Cell) -> f64 {
        if self.known.is_free(c) {
            self.planner.map().threshold_m()
        } else {
            self.config.idstar.collision.margin_m
        }
    }

    /// The first blocked interval of the trajectory ahead caused by newly blocked
    /// `cells` (samples closer than the required clearance, grouped where they lie
    /// within a detour's length of each other).
    pub(super) fn blocked_near(&self, cells: &[Cell]) -> Option<(f64, f64)> {
        let plan = self.plan.as_ref()?;
        let s_now = self.uav.progress_m;
        let grid = self.planner.map().grid();
        let s = grid.cell_size();
        let mut hits: Vec<f64> = Vec::new();
        for &c in cells {
            if grid.is_free(c) {
                continue;
            }
            let need = self.required_clearance(c);
            let bl = Point::new(c.x as f64 * s, c.y as f64 * s);
            let tr = Point::new(bl.x + s, bl.y + s);
            plan.index.near_box(bl, tr, need, |smp_s, p| {
                if smp_s < s_now {
                    return;
                }
                let dx = (bl.x - p.x).max(0.0).max(p.x - tr.x);
                let dy = (bl.y - p.y).max(0.0).max(p.y - tr.y);
                if dx.hypot(dy) < need {
                    hits.push(smp_s);
                }
            });
        }
        hits.sort_by(f64::total_cmp);
        let join = 2.0
            * (self.planner.map().vertex_threshold_m()
                + 2.0 * self.config.idstar.smoothing.design_radius_m());
        let first = *hits.first()?;
        let mut last = first;
        for &h in &hits[1..] {
            if h - last > join {
                break;
            }
            last = h;
        }
        Some((first, last))
    }

    /// Scans the whole trajectory from `s_from`: the first blocked interval, if any.
    pub(super) fn scan_blocked(&self, s_from: f64) -> Option<(f64, f64)> {
        let plan = self.plan.as_ref()?;
        let map = self.planner.map();
        let grid = map.grid();
        let s = grid.cell_size();
        let t_static = map.threshold_m();
        let margin = self.config.idstar.collision.margin_m;
        let mut first: Option<(f64, f64)> = None;
        for &(smp_s, p) in &plan.index.samples {
            if smp_s < s_from {
                continue;
            }
            let d = map.clearance_m(p);
            let blocked = if d < margin {
                true
            } else if d >= t_static {
                false
            } else {
                // A novel obstacle within T'?
                let r = t_static;
                let x0 = (((p.x - r) / s).floor() as i64).max(0);
                let y0 = (((p.y - r) / s).floor() as i64).max(0);
                let x1 = (((p.x + r) / s).floor() as i64).min(grid.width() as i64 - 1);
                let y1 = (((p.y + r) / s).floor() as i64).min(grid.height() as i64 - 1);
                let mut hit = false;
                'scan: for y in y0..=y1 {
                    for x in x0..=x1 {
                        let c = Cell::new(x as u32, y as u32);
                        if grid.is_free(c) || !self.known.is_free(c) {
                            continue;
                        }
                        let (lx, ly) = (x as f64 * s, y as f64 * s);
                        let dx = (lx - p.x).max(0.0).max(p.x - lx - s);
                        let dy = (ly - p.y).max(0.0).max(p.y - ly - s);
                        if dx.hypot(dy) < r {
                            hit = true;
                            break 'scan;
                        }
                    }
                }
                hit
            };
            match (&mut first, blocked) {
                (None, true) => first = Some((smp_s, smp_s)),
                (Some(b), true) => b.1 = smp_s,
                (Some(_), false) => break,
                (None, false) => {}
            }
        }
        first
    }
}
