//! Plans and detours: installing a route, and splicing ID* detours into the
//! trajectory around blocked arcs.

use super::*;
use crate::idstar::Detour;

/// Where a detour leaves the trajectory, and what ID* is asked.
struct DetourStart {
    /// The UAV's progress along the trajectory, metres.
    s_now: f64,
    /// Where the detour leaves it, metres (`s_now` when it starts at the UAV).
    s_a: f64,
    /// The UAV hovers (it yaws in place onto the detour).
    hovering: bool,
    query: DetourQuery,
}

/// What became of a planned detour.
enum Spliced {
    /// No trajectory to splice it into.
    NoPlan,
    /// Flown in time it would meet a moving obstacle: not flown.
    MeetsMovingObstacle,
    /// Flown from now on; a further blocked part of the route beyond it, if any.
    Flown { next_block: Option<(f64, f64)> },
}

impl SampleIndex {
    pub(super) fn new(t: &Trajectory, step: f64, bucket_m: f64) -> Self {
        let samples: Vec<(f64, Point)> = t
            .samples(0.0, t.length(), step)
            .into_iter()
            .map(|s| (s.s, s.point))
            .collect();
        let mut buckets: BTreeMap<(i64, i64), Vec<u32>> = BTreeMap::new();
        for (i, (_, p)) in samples.iter().enumerate() {
            let k = (
                (p.x / bucket_m).floor() as i64,
                (p.y / bucket_m).floor() as i64,
            );
            buckets.entry(k).or_default().push(i as u32);
        }
        Self {
            samples,
            bucket_m,
            buckets,
        }
    }

    /// Samples within `r` of the box `[lo, hi]` (candidates; callers test exactly).
    pub(super) fn near_box(&self, lo: Point, hi: Point, r: f64, mut f: impl FnMut(f64, Point)) {
        let b = self.bucket_m;
        let (x0, x1) = (
            ((lo.x - r) / b).floor() as i64,
            ((hi.x + r) / b).floor() as i64,
        );
        let (y0, y1) = (
            ((lo.y - r) / b).floor() as i64,
            ((hi.y + r) / b).floor() as i64,
        );
        for bx in x0..=x1 {
            for by in y0..=y1 {
                if let Some(v) = self.buckets.get(&(bx, by)) {
                    for &i in v {
                        let (s, p) = self.samples[i as usize];
                        f(s, p);
                    }
                }
            }
        }
    }
}

impl Agent {
    pub(super) fn set_plan(&mut self, plan: RoutePlan, out: &mut Vec<AgentOutput>) {
        self.sync_moving();
        let mut pts: Vec<Point> = if plan.critical_nodes.is_empty() {
            plan.route.clone()
        } else {
            let mut v: Vec<Point> = plan
                .critical_nodes
                .iter()
                .filter_map(|&i| plan.route.get(i as usize).copied())
                .collect();
            if let (Some(first), Some(last)) = (plan.route.first(), plan.route.last()) {
                if v.first() != Some(first) {
                    v.insert(0, *first);
                }
                if v.last() != Some(last) {
                    v.push(*last);
                }
            }
            v
        };
        if pts.is_empty() {
            self.plan = None;
            self.set_state(AgentState::Idle, "empty plan", out);
            return;
        }
        // Fly from where the UAV is.
        if (pts[0] - self.uav.position).norm() > 1e-6 {
            pts.insert(0, self.uav.position);
        }
        if pts.len() >= 2
            && matches!(
                self.state,
                AgentState::Idle | AgentState::Done | AgentState::Unsafe
            )
        {
            // A hovering multirotor yaws in place onto the first leg.
            let d = pts[1] - pts[0];
            self.uav.yaw_to(d.y.atan2(d.x));
        }
        self.lead_in(&mut pts);
        let planner = &self.planner;
        let mut leg = |a: Point, b: Point| planner.leg_is_clear(a, b);
        let smoothed = crate::idstar::smooth_keeping_clearance(
            planner.map(),
            &mut self.smoother,
            &pts,
            self.config.idstar.collision.margin_m,
            &mut leg,
        );
        let trajectory = smoothed.trajectory;
        self.install(plan.plan_version, trajectory, None);
        self.uav.restart_progress();
        self.set_state(AgentState::Flying, "new plan", out);
        // The whole route against what this UAV already knows.
        let block = self.scan_blocked(0.0);
        if let Some(b) = block {
            self.replan(b, "route blocked by known obstacles", out);
        }
    }

    /// A UAV in flight cannot leave along a leg that points elsewhere: the first node
    /// after its position becomes a lead point straight ahead (one reaction time of
    /// flight, at least a cell), when that leg keeps the margin, so the smoother turns
    /// from the heading it has instead of the flight model cutting across.
    pub(super) fn lead_in(&self, pts: &mut Vec<Point>) {
        let f = &self.config.flight;
        if pts.len() < 2 || self.uav.speed_mps < 0.1 * f.cruise_speed_mps {
            return;
        }
        let h = self.uav.heading_rad;
        let dir = Vector::new(h.cos(), h.sin());
        let first = pts[1] - pts[0];
        if first.norm() < 1e-9 || angle_between(dir, first) < 1e-3 {
            return;
        }
        let len = (f.cruise_speed_mps * self.config.reaction_time_s).max(self.known.cell_size());
        let lead = pts[0] + dir * len;
        let map = self.planner.map();
        let margin = self.config.idstar.collision.margin_m;
        let need = margin.min(map.clearance_m(pts[0]) * (1.0 - 1e-9));
        if map.grid().cell_at(lead).is_some()
            && map.distance().segment_clear(map.grid(), pts[0], lead, need)
        {
            pts.insert(1, lead);
        }
    }

    pub(super) fn install(
        &mut self,
        version: u64,
        trajectory: Trajectory,
        detour: Option<((f64, f64), Rejoin)>,
    ) {
        let step = self.config.idstar.collision.sample_step_m;
        let bucket = 8.0 * self.known.cell_size();
        let index = SampleIndex::new(&trajectory, step, bucket);
        self.plan = Some(FlightPlan {
            version,
            trajectory,
            detour: detour.map(|d| d.0),
            rejoin: detour.map(|d| d.1),
            index,
            pending_block: None,
        });
    }

    /// Rejoin points on straight legs of the trajectory beyond `s_clear`; the current
    /// detour's rejoin point first when it lies beyond, so D* Lite keeps its goal and
    /// repairs instead of searching afresh.
    pub(super) fn rejoin_candidates(&self, s_clear: f64) -> Vec<Rejoin> {
        let Some(plan) = self.plan.as_ref() else {
            return Vec::new();
        };
        let t = &plan.trajectory;
        // The way home is a straight line to the start: a detour rejoins it only there
        // (points along it lie across whatever it crosses, tree rows say).
        if self.returning && self.escape.is_none() {
            let end = t.end();
            return vec![Rejoin {
                point: end,
                exit: end,
                route_s: t.length(),
            }];
        }
        let r = self.config.idstar.smoothing.design_radius_m();
        let exit_gap = 3.0 * r;
        let spacing = (10.0 * self.known.cell_size()).max(2.0 * exit_gap);
        let mut out: Vec<Rejoin> = Vec::new();
        if let Some(rj) = plan.rejoin
            && rj.route_s - exit_gap >= s_clear - 1e-9
            && let Some(c) = self.planner.map().grid().cell_at(rj.point)
            && self.planner.map().is_open(c)
        {
            out.push(rj);
        }
        let mut next_s = s_clear;
        for i in t.piece_index_at(s_clear)..t.piece_count() {
            let Some((piece, s0, s1)) = t.piece(i) else {
                break;
            };
            if !matches!(piece, crate::trajectory::Piece::Line { .. }) {
                continue;
            }
            let mut s_r = s0.max(next_s);
            while s_r + exit_gap <= s1 && out.len() < self.config.rejoin_candidates {
                let point = t.sample(s_r).point;
                let exit = t.sample(s_r + exit_gap).point;
                if self
                    .planner
                    .map()
                    .grid()
                    .cell_at(point)
                    .is_some_and(|c| self.planner.map().is_open(c))
                {
                    out.push(Rejoin {
                        point,
                        exit,
                        route_s: s_r + exit_gap,
                    });
                    next_s = s_r + spacing;
                    s_r = next_s;
                } else {
                    s_r += self.known.cell_size();
                }
            }
            if out.len() >= self.config.rejoin_candidates {
                break;
            }
        }
        if out.len() < self.config.rejoin_candidates && t.length() >= s_clear {
            let end = t.end();
            if out.iter().all(|c| (c.point - end).norm() > 1e-9) {
                out.push(Rejoin {
                    point: end,
                    exit: end,
                    route_s: t.length(),
                });
            }
        }
        out
    }

    pub(super) fn replan(&mut self, block: (f64, f64), why: &str, out: &mut Vec<AgentOutput>) {
        self.replan_depth(block, why, out, 0);
    }

    /// Plans a detour around `block` (an arc-length interval of the trajectory): it
    /// leaves the trajectory shortly before the blocked part (or right here when that
    /// is already close), so the route up to there is still flown, and rejoins beyond.
    /// Further blocked parts beyond the detour get their own detours.
    pub(super) fn replan_depth(
        &mut self,
        block: (f64, f64),
        why: &str,
        out: &mut Vec<AgentOutput>,
        depth: usize,
    ) {
        self.sync_moving();
        let Some(start) = self.detour_start(block) else {
            return;
        };
        self.calls += 1;
        let request = ReplanRequest {
            uav: self.config.uav,
            call: self.calls,
            time_s: self.time_s,
            params: self.planner.params().clone(),
            energy: self.planner.energy().clone(),
            map: self.planner.snapshot(),
            query: start.query.clone(),
        };
        let (outcome, stats) = std::sync::Arc::make_mut(&mut self.planner).plan(&request.query);
        let next_block = match &outcome {
            ReplanOutcome::Planned(detour) => match self.splice(detour, &start, why, out) {
                Spliced::NoPlan => return,
                Spliced::MeetsMovingObstacle => {
                    out.push(AgentOutput::Replanned(Box::new(ReplanRecord {
                        request,
                        outcome,
                        stats,
                    })));
                    self.give_way(block, "detour meets a moving obstacle", out);
                    return;
                }
                Spliced::Flown { next_block } => next_block,
            },
            ReplanOutcome::Unsafe(reason) => {
                tracing::debug!(uav = self.config.uav, t = self.time_s, at = ?self.uav.position, ?reason, "no safe detour");
                if let Some(p) = self.plan.as_mut() {
                    p.pending_block = Some(block);
                }
                self.timers.unsafe_try_s = self.time_s;
                self.set_state(AgentState::Unsafe, why, out);
                None
            }
        };
        out.push(AgentOutput::Replanned(Box::new(ReplanRecord {
            request,
            outcome,
            stats,
        })));
        if let Some(b) = next_block
            && depth < 8
        {
            self.replan_depth(b, "further obstacle on the route", out, depth + 1);
        }
    }

    /// Where a detour around `block` leaves the trajectory (a lead-in before the
    /// block, or where the UAV is), and the query for ID*; `None` without a plan.
    fn detour_start(&self, block: (f64, f64)) -> Option<DetourStart> {
        let plan = self.plan.as_ref()?;
        let traj_len = plan.trajectory.length();
        let s_now = self.uav.progress_m.min(traj_len);
        let cfg = &self.config;
        let r_design = cfg.idstar.smoothing.design_radius_m();
        let cell = self.known.cell_size();
        let v = cfg.flight.cruise_speed_mps;
        let vt = self.planner.map().vertex_threshold_m();
        let lead_default = (2.5 * r_design).max(v * cfg.reaction_time_s);
        let approach = lead_default + 2.0 * r_design + vt;
        let on_detour = plan.detour.is_some_and(|(a, b)| s_now >= a && s_now < b);
        // Back from an escape (or pushed aside), the UAV is off its trajectory: the
        // detour must start where it is, or the flight model would cut straight
        // across to the trajectory, through whatever lies between.
        let off_track = (plan.trajectory.sample(s_now).point - self.uav.position).norm() > cell;
        let s_a = if !on_detour && !off_track && block.0 - approach > s_now + cell {
            block.0 - approach
        } else {
            s_now
        };
        let (position, heading) = if s_a > s_now {
            let smp = plan.trajectory.sample(s_a);
            (smp.point, smp.heading)
        } else {
            (self.uav.position, self.uav.heading_rad)
        };
        // A hovering multirotor yaws in place onto the detour: no lead ahead of it.
        let hovering = self.uav.speed_mps < 0.1 * v;
        let mut lead_m = if hovering && s_a <= s_now {
            0.0
        } else if block.0 > s_a {
            lead_default.min((0.8 * (block.0 - s_a)).max(cell))
        } else {
            lead_default.min(cell)
        };
        let dir = Vector::new(heading.cos(), heading.sin());
        let (w, h) = self.known.extent_m();
        let mut lead = position + dir * lead_m;
        while !(lead.x > 0.0 && lead.y > 0.0 && lead.x < w && lead.y < h) && lead_m > 1e-3 {
            lead_m *= 0.5;
            lead = position + dir * lead_m;
        }
        // Rejoin beyond the blocked part, leaving room to turn back onto the route.
        let candidates = self.rejoin_candidates((block.1 + vt + r_design).min(traj_len));
        Some(DetourStart {
            s_now,
            s_a,
            hovering,
            query: DetourQuery {
                position,
                heading,
                lead,
                candidates,
            },
        })
    }

    /// Splices `detour` into the trajectory in place of the arc from `start.s_a` to its
    /// rejoin point and flies on, unless flown in time it meets a moving obstacle.
    fn splice(
        &mut self,
        detour: &Detour,
        start: &DetourStart,
        why: &str,
        out: &mut Vec<AgentOutput>,
    ) -> Spliced {
        let Some(plan) = self.plan.as_ref() else {
            return Spliced::NoPlan;
        };
        let cell = self.known.cell_size();
        let cand = start.query.candidates[detour.candidate];
        let head = plan.trajectory.slice(start.s_now, start.s_a);
        let rest = plan.trajectory.suffix(cand.route_s);
        let d0 = head.length();
        let d1 = d0 + detour.smoothed.trajectory.length();
        let traj = head.concat(&detour.smoothed.trajectory).concat(&rest);
        let version = plan.version;
        let rejoin = Rejoin {
            route_s: d1,
            ..cand
        };
        // The planner keeps the detour clear of where moving obstacles will be over
        // the horizon, not of when: flown in time, a detour that turns back in an
        // alley can still meet the peer coming down it. Such a detour is not flown:
        // the UAV escapes (a timed search) or holds.
        if let Some(Conflict {
            tau_s: tau,
            distance_m: d,
            threat: source,
        }) = self.detour_conflict(&traj, start.hovering && d0 <= 1e-9)
        {
            tracing::info!(uav = self.config.uav, t = self.time_s, obstacle = ?source, in_s = tau, predicted_m = d, "detour meets a moving obstacle");
            return Spliced::MeetsMovingObstacle;
        }
        self.install(version, traj, Some(((d0, d1), rejoin)));
        self.uav.restart_progress();
        if start.hovering
            && d0 <= 1e-9
            && let Some(p) = self.plan.as_ref()
        {
            let t = &p.trajectory;
            self.uav
                .yaw_to(t.sample((0.5 * cell).min(t.length())).heading);
        }
        if d0 <= 1e-9 {
            self.set_state(AgentState::Replanning, why, out);
        } else {
            self.set_state(AgentState::Flying, why, out);
        }
        Spliced::Flown {
            next_block: self.scan_blocked(d1),
        }
    }
}
