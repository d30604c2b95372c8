//! The flight step: flying the trajectory with the flight model, and coverage.

use super::*;

impl Agent {
    pub(super) fn flush_coverage(&mut self, out: &mut Vec<AgentOutput>) {
        if !self.pending_covered.is_empty() {
            out.push(AgentOutput::Covered(CoverageReport {
                uav: self.config.uav,
                from_s: self.timers.coverage_since_s,
                to_s: self.time_s,
                cells: std::mem::take(&mut self.pending_covered),
            }));
        }
        self.timers.coverage_since_s = self.time_s;
    }

    pub(super) fn fly(&mut self, dt: f64, out: &mut Vec<AgentOutput>) {
        let flying = matches!(self.state, AgentState::Flying | AgentState::Replanning);
        let max_step = self.config.flight.max_step_s;
        let n = (dt / max_step).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        let mut arrived = false;
        for _ in 0..n {
            let from = self.uav.position;
            // Borrowed, not cloned: a route's trajectory holds a table per piece, too
            // much to copy every step.
            let reference = self
                .plan
                .as_ref()
                .map(|p| &p.trajectory)
                .filter(|_| flying && !arrived);
            let outcome = flight::step(&self.config.flight, reference, &mut self.uav, h);
            self.cover(from, self.uav.position);
            if outcome == StepOutcome::Arrived {
                arrived = true;
            }
        }
        if flying
            && let Some(p) = self.plan.as_mut()
            && let Some((a, b)) = p.detour
        {
            let s = self.uav.progress_m;
            if s >= b {
                p.detour = None;
                p.rejoin = None;
                self.set_state(AgentState::Flying, "rejoined the route", out);
            } else if s >= a {
                self.set_state(AgentState::Replanning, "on the detour", out);
            }
        }
        if arrived && flying {
            self.flush_coverage(out);
            if self.escape.is_some() {
                self.finish_escape(out);
            } else {
                self.set_state(AgentState::Done, "route complete", out);
            }
        }
    }

    /// Marks cells whose centre lies within half the swath of segment `a b`.
    pub(super) fn cover(&mut self, a: Point, b: Point) {
        if self.plan.is_none()
            || self.returning
            || !matches!(self.state, AgentState::Flying | AgentState::Replanning)
        {
            return;
        }
        field_model::geometry::for_each_swath_cell(
            &self.known,
            a,
            b,
            self.config.swath_width_m,
            &mut (&mut self.covered, &mut self.pending_covered),
            |(covered, _), i| covered[i / 64] >> (i % 64) & 1 == 0,
            |(covered, pending), c, i| {
                covered[i / 64] |= 1 << (i % 64);
                pending.push(c);
            },
        );
    }

    /// Whether cell `c` has been covered.
    pub fn is_covered(&self, c: Cell) -> bool {
        let i = self.known.index(c);
        self.covered[i / 64] >> (i % 64) & 1 == 1
    }
}
