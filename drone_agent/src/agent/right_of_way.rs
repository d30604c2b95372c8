//! Right of way and escapes: the timed prediction of the UAV along its trajectory,
//! conflicts with moving obstacles and other UAVs, giving way, and escapes from a
//! moving obstacle that would reach a holding UAV.

use super::*;

impl Agent {
    /// Where the UAV will be along `reference`, flown from `state` as the flight model
    /// flies it: one [`TimedPoint`] every half separation step up to
    /// `horizon_s` seconds ahead. The timing is the flight model's along the path
    /// (accelerating to cruise, braking to stop at stop-and-turn corners and the end,
    /// yawing in place there at the cruise turn rate), which a constant cruise speed
    /// would miss; positions are the reference's, cross-track error left out.
    pub(super) fn fly_ahead(
        &self,
        reference: &Trajectory,
        state: &UavState,
        horizon_s: f64,
    ) -> Vec<TimedPoint> {
        let f = &self.config.flight;
        let (cruise, accel, rate) = (f.cruise_speed_mps, f.max_accel_mps2, f.max_turn_rate());
        // Half the prediction step: a UAV crossing a tractor's path at right angles is
        // within the radius for about a second, and the 0.5 s samples of the layer
        // can straddle that.
        let step = 0.5 * self.config.idstar.separation.step_s;
        let h = (0.1 * step).max(1e-3);
        let per_step = (step / h).round().max(1.0) as usize;
        let n = (horizon_s / step).ceil().max(0.0) as usize;
        let len = reference.length();
        let stops = reference.stops();
        let (mut s, mut next_stop) = state.progress();
        let mut v = state.speed_mps;
        let mut heading = state.heading_rad;
        let mut yaw_left_s = 0.0;
        let mut track = Vec::with_capacity(n + 1);
        track.push(TimedPoint {
            tau_s: 0.0,
            position: state.position,
            progress_m: s,
        });
        for k in 1..=n {
            for _ in 0..per_step {
                if yaw_left_s > 0.0 {
                    yaw_left_s -= h;
                    continue;
                }
                let stop_s = stops.get(next_stop).map_or(len, |st| st.0);
                let to_stop = (stop_s - s).max(0.0);
                if to_stop <= 1e-9 && v <= 1e-9 {
                    let Some(&(_, after)) = stops.get(next_stop) else {
                        break;
                    };
                    yaw_left_s = crate::trajectory::wrap_angle(after - heading).abs() / rate;
                    heading = after;
                    next_stop += 1;
                    continue;
                }
                v = cruise
                    .min(v + accel * h)
                    .min((2.0 * accel * to_stop).sqrt());
                if to_stop <= v * h + 1e-9 {
                    s = stop_s;
                    v = 0.0;
                    heading = reference.sample((s - 1e-6).max(0.0)).heading;
                } else {
                    s += v * h;
                }
            }
            track.push(TimedPoint {
                tau_s: k as f64 * step,
                position: reference.sample(s).point,
                progress_m: s,
            });
            if s >= len && v <= 1e-9 {
                break;
            }
        }
        track
    }

    /// The first point of `track` (from [`Agent::fly_ahead`]) where a threat is
    /// predicted within its radius. With
    /// `from_inside`, a threat already within its radius now counts only where the
    /// track comes closer to it than it is now: leaving a radius is allowed.
    pub(super) fn first_conflict(
        &self,
        track: &[TimedPoint],
        threats: &[TrackedObstacle],
        from_inside: bool,
    ) -> Option<Conflict> {
        let cell = self.known.cell_size();
        let p0 = track.first()?.position;
        threats.iter().find_map(|ob| {
            let d0 = escape::predicted_distance(ob, cell, p0, self.time_s);
            let limit = if from_inside {
                ob.radius_m.min(d0 - 1e-6)
            } else {
                ob.radius_m
            };
            track.iter().find_map(|tp| {
                let d = escape::predicted_distance(ob, cell, tp.position, self.time_s + tp.tau_s);
                (d < limit).then(|| Conflict {
                    tau_s: tp.tau_s,
                    distance_m: d,
                    threat: ob.source.clone(),
                })
            })
        })
    }

    /// Predicted conflicts with moving obstacles over the separation horizon, the
    /// trajectory timed by [`Agent::fly_ahead`]; replans (rate-limited) when one lies
    /// ahead.
    pub(super) fn check_moving(&mut self, out: &mut Vec<AgentOutput>) {
        if !matches!(self.state, AgentState::Flying | AgentState::Replanning)
            || self.tracked.is_empty()
            || self.escape.is_some()
            || self.climb.is_some()
        {
            return;
        }
        if self.time_s - self.timers.moving_replan_s < self.config.moving_replan_period_s {
            return;
        }
        let Some(plan) = self.plan.as_ref() else {
            return;
        };
        let sep = &self.config.idstar.separation;
        let v = self.config.flight.cruise_speed_mps;
        let s_now = self.uav.progress_m;
        let track = self.fly_ahead(&plan.trajectory, &self.uav, sep.horizon_s);
        let mut block: Option<(f64, f64)> = None;
        // Right of way (see `threats`): a lower id keeps its route and this UAV gives
        // way to it; a higher id gives way to this one, unless it hovers or is about
        // to come within the radius anyway.
        for ob in self.threats() {
            for &TimedPoint {
                tau_s: tau,
                position: p,
                progress_m: s_k,
            } in &track
            {
                let d =
                    escape::predicted_distance(&ob, self.known.cell_size(), p, self.time_s + tau);
                if d < ob.radius_m {
                    tracing::debug!(
                        uav = self.config.uav,
                        t = self.time_s,
                        obstacle = ?ob.source,
                        in_s = tau,
                        predicted_m = d,
                        "conflict predicted on the trajectory"
                    );
                    let r = ob.radius_m + v * sep.step_s;
                    let (a, b) = ((s_k - r).max(s_now), s_k + r);
                    block = Some(block.map_or((a, b), |(x, y)| (x.min(a), y.max(b))));
                }
            }
        }
        if let Some(b) = block {
            self.timers.moving_replan_s = self.time_s;
            self.replan(b, "moving obstacle ahead", out);
            // No detour: holding in the path of what has the right of way deadlocks
            // once it stops for this UAV in turn (two UAVs facing each other in an
            // alley). Get out of its way now, not when it is about to arrive.
            if self.state == AgentState::Unsafe && self.escape.is_none() {
                self.give_way(b, "giving way to a moving obstacle", out);
            }
        }
    }

    /// The moving obstacles this UAV must keep away from: equipment, and the UAVs it
    /// gives way to (lower ids, and any that hover) unless it has landed. A UAV that
    /// should give way to this one but is about to come within its radius anyway (it
    /// could not get out of the way in time, or creeps about in small escapes) is one
    /// too: right of way does not extend to a collision.
    pub(super) fn threats(&self) -> Vec<TrackedObstacle> {
        // A UAV done with its route has landed: others fly over it, equipment does not.
        let landed = self.state == AgentState::Done && self.escape.is_none();
        self.tracked
            .values()
            .filter(|t| match t.source {
                ObstacleSource::Uav(_) if landed => false,
                ObstacleSource::Uav(id) => {
                    id < self.config.uav || t.velocity.norm() <= 0.1 || self.closing_in(t)
                }
                ObstacleSource::Equipment(_) => true,
            })
            .cloned()
            .collect()
    }

    /// Whether `ob` and this UAV, both holding their velocities, come within `ob`'s
    /// radius over the next [`EMERGENCY_HORIZON_S`].
    pub(super) fn closing_in(&self, ob: &TrackedObstacle) -> bool {
        let cell = self.known.cell_size();
        let v = self.uav.velocity();
        let n = (EMERGENCY_HORIZON_S / EMERGENCY_STEP_S).ceil() as usize;
        (0..=n).any(|k| {
            let tau = k as f64 * EMERGENCY_STEP_S;
            let p = self.uav.position + v * tau;
            escape::predicted_distance(ob, cell, p, self.time_s + tau) < ob.radius_m
        })
    }

    /// Gives way to a moving obstacle this UAV cannot detour around in time: escapes
    /// out of its predicted path (a timed search, see [`escape`]) or, when there is no
    /// escape or the UAV is already out of the way, holds and retries `block` later.
    pub(super) fn give_way(&mut self, block: (f64, f64), why: &str, out: &mut Vec<AgentOutput>) {
        let threats = self.threats();
        self.start_escape(&threats, why, out);
        if self.escape.is_some() {
            return;
        }
        if let Some(p) = self.plan.as_mut() {
            p.pending_block = Some(block);
        }
        self.timers.unsafe_try_s = self.time_s;
        self.set_state(AgentState::Unsafe, why, out);
    }

    /// Where a candidate trajectory (starting at the UAV) first comes within a
    /// threat's radius, timed by [`Agent::fly_ahead`] over the escape horizon;
    /// `yaw_first` when the UAV hovers and will yaw onto it in place.
    pub(super) fn detour_conflict(
        &self,
        trajectory: &Trajectory,
        yaw_first: bool,
    ) -> Option<Conflict> {
        let threats = self.threats();
        if threats.is_empty() {
            return None;
        }
        let mut state = self.uav.clone();
        state.restart_progress();
        if yaw_first {
            let cell = self.known.cell_size();
            state.yaw_to(
                trajectory
                    .sample((0.5 * cell).min(trajectory.length()))
                    .heading,
            );
        }
        let track = self.fly_ahead(trajectory, &state, self.config.escape_horizon_s);
        self.first_conflict(&track, &threats, true)
    }

    /// Starts an escape when a moving obstacle would reach the UAV where it holds
    /// (unsafe, done or idle); while escaping, re-plans the escape when its trajectory
    /// ahead no longer keeps clear of the predictions or of the static map.
    pub(super) fn check_escape(&mut self, out: &mut Vec<AgentOutput>) {
        if self.climb.is_some() {
            return;
        }
        let threats = self.threats();
        let cell = self.known.cell_size();
        let span = self.config.escape_horizon_s;
        let step = self.config.idstar.separation.step_s;
        match &self.escape {
            Some(e) => {
                if self.time_s - e.planned_s < self.config.moving_replan_period_s
                    || self.escape_holds(&threats)
                {
                    return;
                }
                self.start_escape(&threats, "escape no longer clear", out);
            }
            None => {
                if !matches!(
                    self.state,
                    AgentState::Unsafe | AgentState::Done | AgentState::Idle
                ) {
                    return;
                }
                // Caught inside a part of the map about to block (a crop growing).
                let margin = self.config.idstar.collision.margin_m;
                if !self.anticipated.is_empty()
                    && self.planner.map().clearance_m(self.uav.position) < margin
                {
                    self.start_escape(&threats, "leaving a field about to block", out);
                    return;
                }
                if threats.is_empty()
                    || !escape::threatened(
                        &threats,
                        cell,
                        self.uav.position,
                        self.time_s,
                        span,
                        step,
                        0.0,
                    )
                {
                    return;
                }
                self.start_escape(&threats, "evading a moving obstacle", out);
            }
        }
    }

    /// Whether the rest of the escape trajectory, flown from here, keeps clear of every
    /// threat's prediction over the escape horizon and of the static map.
    pub(super) fn escape_holds(&self, threats: &[TrackedObstacle]) -> bool {
        let Some(plan) = self.plan.as_ref() else {
            return true;
        };
        let t = &plan.trajectory;
        let cell = self.known.cell_size();
        let map = self.planner.map();
        let margin = self.config.idstar.collision.margin_m;
        let s_now = self.uav.progress_m;
        let step = self.config.idstar.collision.sample_step_m;
        if t.samples(s_now, t.length(), step)
            .iter()
            .any(|smp| map.clearance_m(smp.point) < margin)
        {
            return false;
        }
        let f = &self.config.flight;
        let (v, a, v0) = (f.cruise_speed_mps, f.max_accel_mps2, self.uav.speed_mps);
        let sep_step = self.config.idstar.separation.step_s;
        let n = (self.config.escape_horizon_s / sep_step).ceil() as usize;
        (0..=n).all(|k| {
            let tau = k as f64 * sep_step;
            // Distance flown in tau, accelerating from the current speed to cruise.
            let t_acc = ((v - v0) / a).clamp(0.0, tau);
            let d = v0 * t_acc + 0.5 * a * t_acc * t_acc + v * (tau - t_acc);
            let p = t.sample((s_now + d).min(t.length())).point;
            threats
                .iter()
                .all(|ob| escape::predicted_distance(ob, cell, p, self.time_s + tau) >= ob.radius_m)
        })
    }

    /// Plans and installs an escape from the UAV's position; keeps holding (and says
    /// so) when none exists.
    pub(super) fn start_escape(
        &mut self,
        threats: &[TrackedObstacle],
        why: &str,
        out: &mut Vec<AgentOutput>,
    ) {
        let f = &self.config.flight;
        // A UAV that holds (unsafe, done, idle) hovers: the flight model stops it at
        // once, so a first escape starts from rest and yaws in place.
        let hovering = self.escape.is_none() || self.uav.speed_mps < 0.1 * f.cruise_speed_mps;
        // A moving UAV's escape leads in along its heading before it turns, and that
        // lead-in is not part of the timed search: when it meets a threat, stop and
        // turn in place instead.
        if !self.try_escape(threats, why, out, hovering) {
            self.try_escape(threats, why, out, true);
        }
    }

    /// One escape attempt of [`Agent::start_escape`], from rest (`hovering`) or at
    /// speed; false only when the attempt at speed would meet a threat in time.
    pub(super) fn try_escape(
        &mut self,
        threats: &[TrackedObstacle],
        why: &str,
        out: &mut Vec<AgentOutput>,
        hovering: bool,
    ) -> bool {
        let f = &self.config.flight;
        let query = escape::EscapeQuery {
            position: self.uav.position,
            now_s: self.time_s,
            speed_mps: f.cruise_speed_mps,
            // The UAV yaws onto the escape at once (below), then accelerates to
            // cruise: past the distance that takes, a start from rest arrives v / 2a
            // later than at cruise all along. A later start would be no margin: the
            // search would place the UAV behind where it is, which toward an
            // oncoming threat is closer to it.
            start_delay_s: if hovering {
                0.5 * f.cruise_speed_mps / f.max_accel_mps2
            } else {
                0.0
            },
            hold_s: self.config.escape_hold_s.max(self.config.escape_horizon_s),
            step_s: self.config.idstar.separation.step_s,
            // Half a cell inside the margin: room for tracking and for the detour back.
            static_clearance_m: self.config.idstar.collision.margin_m
                + 0.5 * self.known.cell_size(),
            max_length_m: 60.0 * f.cruise_speed_mps,
        };
        let map = self.planner.map();
        let anticipated = &self.anticipated;
        let goal_clearance = query.static_clearance_m;
        let found = escape::escape_path(
            map.grid(),
            map.distance(),
            threats,
            &query,
            // Cells blocked ahead of time, and free cells whose nearest obstacle is one
            // of them: the way out of a field about to block.
            &|c| {
                anticipated.contains(&c)
                    || (map.grid().is_free(c)
                        && map
                            .distance()
                            .nearest_obstacle(c)
                            .is_some_and(|o| anticipated.contains(&o)))
            },
            &|p| map.clearance_m(p) >= goal_clearance,
        );
        let Some(path) = found else {
            if self.try_climb(threats, "climbing over a moving obstacle: no escape", out) {
                return true;
            }
            if let Some(e) = self.escape.as_mut() {
                e.planned_s = self.time_s;
            }
            if self.time_s - self.timers.no_escape_warn_s >= 5.0 {
                self.timers.no_escape_warn_s = self.time_s;
                tracing::warn!(uav = self.config.uav, t = self.time_s, at = ?self.uav.position, "no escape from a moving obstacle");
            }
            return true;
        };
        if path.len() < 2 {
            // Already where it may hold.
            if self.escape.is_some() {
                self.finish_escape(out);
            }
            return true;
        }
        let margin = self.config.idstar.collision.margin_m;
        let mut leg = |a: Point, b: Point| map.distance().segment_clear(map.grid(), a, b, margin);
        let mut nodes = crate::idstar::smoothing::critical_nodes(&path, &mut leg);
        if !hovering {
            self.lead_in(&mut nodes);
        }
        let map = self.planner.map();
        let mut leg = |a: Point, b: Point| map.distance().segment_clear(map.grid(), a, b, margin);
        let smoothed = self.smoother.smooth(&nodes, &[], &mut leg);
        let step = self.config.idstar.collision.sample_step_m;
        let t = &smoothed.trajectory;
        let trajectory = if t
            .samples(0.0, t.length(), step)
            .iter()
            .all(|smp| map.clearance_m(smp.point) >= margin)
        {
            smoothed.trajectory
        } else {
            // Corners the smoother cut too close: turn on the spot at each node.
            let tight = vec![crate::idstar::smoothing::CornerLimit::ArcMinimum; nodes.len()];
            self.smoother.smooth(&nodes, &tight, &mut leg).trajectory
        };
        if !hovering {
            let mut state = self.uav.clone();
            state.restart_progress();
            let track = self.fly_ahead(&trajectory, &state, self.config.escape_horizon_s);
            if let Some(Conflict {
                tau_s: tau,
                distance_m: d,
                threat: source,
            }) = self.first_conflict(&track, threats, true)
            {
                tracing::debug!(uav = self.config.uav, t = self.time_s, obstacle = ?source, in_s = tau, predicted_m = d, "escape at speed meets a moving obstacle");
                return false;
            }
        }
        if self.escape.is_none() {
            self.escape = Some(Escape {
                saved: self.plan.take(),
                saved_progress: self.uav.progress(),
                saved_state: self.state,
                pending_plan: None,
                planned_s: self.time_s,
            });
        }
        if let Some(e) = self.escape.as_mut() {
            e.planned_s = self.time_s;
        }
        if hovering && nodes.len() >= 2 {
            let d = nodes[1] - nodes[0];
            self.uav.speed_mps = 0.0;
            self.uav.yaw_to(d.y.atan2(d.x));
        }
        let version = self.plan.as_ref().map_or(0, |p| p.version);
        let version = self
            .escape
            .as_ref()
            .and_then(|e| e.saved.as_ref().map(|p| p.version))
            .unwrap_or(version);
        tracing::info!(
            uav = self.config.uav,
            t = self.time_s,
            from = ?self.uav.position,
            to = ?nodes.last(),
            length_m = trajectory.length(),
            threats = threats.len(),
            "escape planned"
        );
        self.install(version, trajectory, None);
        self.uav.restart_progress();
        self.set_state(AgentState::Replanning, why, out);
        true
    }

    /// Back from an escape: a plan that came meanwhile, or the saved one, from here.
    pub(super) fn finish_escape(&mut self, out: &mut Vec<AgentOutput>) {
        let Some(e) = self.escape.take() else {
            return;
        };
        if let Some(plan) = e.pending_plan {
            self.state = AgentState::Unsafe;
            self.set_plan(plan, out);
            return;
        }
        self.plan = e.saved;
        self.uav.restore_progress(e.saved_progress);
        match (e.saved_state, self.plan.as_mut()) {
            (AgentState::Flying | AgentState::Replanning | AgentState::Unsafe, Some(p)) => {
                let s = e.saved_progress.0;
                p.pending_block.get_or_insert((s, s));
                // Rejoin the route (retried at once, then as the map changes).
                self.timers.unsafe_try_s = f64::NEG_INFINITY;
                self.set_state(AgentState::Unsafe, "escaped; rejoining the route", out);
            }
            (state, _) => self.set_state(state, "escaped", out),
        }
    }

    pub(super) fn retry_unsafe(&mut self, out: &mut Vec<AgentOutput>) {
        if self.climb.is_some() {
            return;
        }
        self.timers.unsafe_try_s = self.time_s;
        let Some(b) = self.plan.as_ref().and_then(|p| p.pending_block) else {
            return;
        };
        self.replan(b, "retry", out);
    }
}
