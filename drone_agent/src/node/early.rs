//! Ordering at the tick barrier: what an agent has received and not applied yet, what
//! a barrier still lacks, and peers' obstacle reports applied early, before the
//! barrier, in the barrier's order or rolled back to it.

use super::convert::{Emitted, emit, report_input};
use super::{NodeError, Out, handle};
use crate::agent::{Agent, AgentInput, AgentOutput};
use protocol::msg::{
    Body, Envelope, FieldUpdate, MessageRef, MissionPhase, Plan, ReportApplied, Step, Telemetry,
    UavId,
};
use std::collections::{BTreeMap, BTreeSet};

/// The longest tick a clock may ask an agent to fly, simulated seconds: a tick is
/// flown in sub-steps, so a clock from the bus with a huge step would hold the agent
/// for as long (the coordinator's ticks are 0.25 to 5 s).
pub(super) const MAX_STEP_S: f64 = 60.0;

/// What the agent has received and not yet applied, kept apart so a tick applies it
/// in a fixed order whatever order it arrived in.
#[derive(Default)]
pub(super) struct Inbox {
    pub(super) plan: Option<Plan>,
    plan_version_applied: u64,
    field_updates: BTreeMap<u64, FieldUpdate>,
    field_version_applied: u64,
    /// Per reporter: received reports by header sequence number.
    reports: BTreeMap<UavId, BTreeMap<u64, Envelope>>,
    /// Per reporter: the highest sequence number received.
    report_seen: BTreeMap<UavId, u64>,
    pub(super) clocks: BTreeMap<u64, (f64, Step)>,
    /// Per peer: the last tick it finished and the last report it said it sent.
    ends: BTreeMap<UavId, (u64, Option<u64>)>,
    pub(super) phase: Option<MissionPhase>,
    /// The pace of the last clock: simulated seconds per wall second (may be infinite)
    /// and its tick's length, seconds.
    pub(super) pace: Option<(f64, f64)>,
    /// Per peer: its latest telemetry and the simulated time it was stamped with, for
    /// a flight without the coordinator's clock (which otherwise carries peers).
    pub(super) peer_fixes: BTreeMap<UavId, (f64, Telemetry)>,
    /// UAVs in the fleet: telemetry of higher ids is no peer's.
    pub(super) fleet_size: u32,
}

impl Inbox {
    /// Files one message the guard passed.
    pub(super) fn accept(&mut self, me: UavId, env: Envelope) {
        match &env.body {
            Body::Plan(p)
                if p.uav == me
                    && self
                        .plan
                        .as_ref()
                        .is_none_or(|q| q.plan_version < p.plan_version) =>
            {
                self.plan = Some(p.clone());
            }
            // One applied already (sent again for a straggler) is not kept.
            Body::FieldUpdate(u) if u.field_version > self.field_version_applied => {
                self.field_updates.insert(u.field_version, u.clone());
            }
            Body::ObstacleReport(r) if r.reporter != me => {
                let seq = env.header.seq;
                let seen = self.report_seen.entry(r.reporter).or_insert(seq);
                *seen = (*seen).max(seq);
                self.reports
                    .entry(r.reporter)
                    .or_default()
                    .insert(seq, env.clone());
            }
            Body::Telemetry(t) if t.uav != me => {
                let newer = self
                    .peer_fixes
                    .get(&t.uav)
                    .is_none_or(|(s, _)| *s <= env.header.sim_time_s);
                if newer && t.uav < self.fleet_size && env.header.sim_time_s.is_finite() {
                    self.peer_fixes
                        .insert(t.uav, (env.header.sim_time_s, t.clone()));
                }
                if let Some(s) = &t.step {
                    let end = self
                        .ends
                        .entry(t.uav)
                        .or_insert((s.tick, s.last_report_seq));
                    if s.tick >= end.0 {
                        *end = (s.tick, s.last_report_seq);
                    }
                }
            }
            Body::Clock(c) => {
                if let Some(step) = &c.step {
                    if !(c.sim_time_s.is_finite()
                        && c.sim_time_s >= 0.0
                        && step.step_s > 0.0
                        && step.step_s <= MAX_STEP_S)
                    {
                        tracing::warn!(
                            tick = step.tick,
                            sim_s = c.sim_time_s,
                            step_s = step.step_s,
                            "dropped a clock outside 0 < step <= {MAX_STEP_S} s"
                        );
                        return;
                    }
                    self.clocks.insert(step.tick, (c.sim_time_s, step.clone()));
                    if c.time_factor > 0.0 {
                        self.pace = Some((c.time_factor, step.step_s));
                    }
                }
            }
            Body::MissionStatus(s) => self.phase = Some(s.phase.clone()),
            _ => {}
        }
    }

    /// What a barrier still lacks, in words for a timeout message; `None` when complete.
    pub(super) fn missing(&self, me: UavId, step: &Step) -> Option<String> {
        let b = &step.barrier;
        if let Some((_, v)) = b.plans.iter().find(|(u, _)| *u == me)
            && self
                .plan
                .as_ref()
                .map_or(self.plan_version_applied, |p| p.plan_version)
                < *v
        {
            return Some(format!("plan version {v}"));
        }
        let have_field = self
            .field_updates
            .keys()
            .next_back()
            .copied()
            .unwrap_or(0)
            .max(self.field_version_applied);
        if have_field < b.field_version {
            return Some(format!("field version {}", b.field_version));
        }
        for (reporter, seq) in &b.reports {
            if *reporter != me && self.report_seen.get(reporter).is_none_or(|s| s < seq) {
                return Some(format!("obstacle report {seq} of uav-{reporter}"));
            }
        }
        None
    }

    /// Re-admitted at `tick` on a field of `field_version` that holds each peer's
    /// reports up to the sequence number `reports` gives: what came before is not
    /// waited for, applied or kept.
    pub(super) fn rejoin(&mut self, tick: u64, field_version: u64, reports: &[(UavId, u64)]) {
        self.clocks.retain(|k, _| *k >= tick);
        self.field_version_applied = field_version;
        self.field_updates.retain(|v, _| *v > field_version);
        for &(u, seq) in reports {
            let seen = self.report_seen.entry(u).or_insert(seq);
            *seen = (*seen).max(seq);
            if let Some(m) = self.reports.get_mut(&u) {
                m.retain(|k, _| *k > seq);
            }
        }
    }

    /// No clock has come yet.
    pub(super) fn has_no_clock(&self) -> bool {
        self.clocks.is_empty()
    }

    /// Whether peers' reports wait to be applied.
    pub(super) fn reports_waiting(&self) -> bool {
        self.reports.values().any(|m| !m.is_empty())
    }

    /// The field updates up to `version` not applied yet, in version order; they count
    /// as applied from now on.
    pub(super) fn take_field_updates(&mut self, version: u64) -> Vec<FieldUpdate> {
        let from = self.field_version_applied;
        let due: Vec<u64> = self
            .field_updates
            .keys()
            .copied()
            .filter(|v| *v > from && *v <= version)
            .collect();
        let mut updates = Vec::new();
        for v in due {
            if let Some(u) = self.field_updates.remove(&v) {
                updates.push(u);
                self.field_version_applied = v;
            }
        }
        updates
    }

    /// The newest plan received, if it is newer than the one applied; it counts as
    /// applied from now on.
    pub(super) fn take_plan(&mut self) -> Option<Plan> {
        let p = self.plan.take()?;
        (p.plan_version > self.plan_version_applied).then(|| {
            self.plan_version_applied = p.plan_version;
            p
        })
    }
}

/// The reports a barrier names that are not applied yet, in barrier order.
fn barrier_reports(
    me: UavId,
    inbox: &mut Inbox,
    step: &Step,
    applied: &BTreeMap<UavId, u64>,
) -> Vec<Envelope> {
    let mut due = Vec::new();
    for (reporter, upto) in &step.barrier.reports {
        if *reporter == me {
            continue;
        }
        let Some(from) = applied.get(reporter).map_or(Some(0), |s| s.checked_add(1)) else {
            continue;
        };
        if from > *upto {
            continue;
        }
        if let Some(m) = inbox.reports.get_mut(reporter) {
            let keys: Vec<u64> = m.range(from..=*upto).map(|(k, _)| *k).collect();
            due.extend(keys.into_iter().filter_map(|k| m.remove(&k)));
        }
    }
    due
}

/// The barrier's order of a report: reporter id, then its sequence number.
fn report_key(env: &Envelope) -> (UavId, u64) {
    match &env.body {
        Body::ObstacleReport(r) => (r.reporter, env.header.seq),
        _ => (UavId::MAX, env.header.seq),
    }
}

/// Peers' obstacle reports of the tick just flown, applied while the agent waits for
/// the next tick rather than at its barrier: a report reaches this agent's map and
/// plan within the bus latency, not a tick later, and the outcome does not change.
///
/// The outcome stays a function of the inputs because reports are applied in the
/// barrier's order (reporter id, then sequence). A report that a not yet received one
/// could still precede (a lower-id peer has not finished the tick) is applied after a
/// snapshot of the agent, with its outputs held back; if a report that sorts earlier
/// then turns up, the barrier restores the snapshot and applies everything in order.
#[derive(Default)]
pub(super) struct EarlyReports {
    /// The scenario's equipment names (reports carry an index).
    names: Vec<String>,
    /// Grid width and height, cells.
    grid: (u32, u32),
    /// Per reporter, the highest sequence number applied.
    applied: BTreeMap<UavId, u64>,
    /// The UAVs of the last barrier.
    agents: Vec<UavId>,
    /// The tick flown last (0 before the first).
    tick: u64,
    /// Its start and end, simulated seconds.
    span: (f64, f64),
    /// Its flight sub-step, seconds.
    dt: f64,
    /// The agent and its applied sequence numbers before the first application that
    /// may have to be undone.
    snapshot: Option<(Box<Agent>, BTreeMap<UavId, u64>)>,
    /// Reports applied since the snapshot.
    since_snapshot: Vec<Envelope>,
    /// Outputs held back since the snapshot.
    held: Vec<AgentOutput>,
    /// The greatest report key applied early this tick.
    last_key: Option<(UavId, u64)>,
    /// A report was applied after one that sorts later.
    out_of_order: bool,
    /// Reports acknowledged with `ReportApplied` this tick.
    acked: BTreeSet<(UavId, u64)>,
}

impl EarlyReports {
    /// The scenario's equipment names.
    pub(super) fn names(&self) -> &[String] {
        &self.names
    }

    /// Grid width and height, cells.
    pub(super) fn grid(&self) -> (u32, u32) {
        self.grid
    }

    /// Nothing applied yet, on a `grid` (width, height) with equipment `names`.
    pub(super) fn new(names: Vec<String>, grid: (u32, u32)) -> Self {
        Self {
            names,
            grid,
            ..Self::default()
        }
    }

    /// Re-admitted on a field that holds each peer's reports up to the sequence
    /// number `reports` gives: they count as applied.
    pub(super) fn rejoin(&mut self, reports: &[(UavId, u64)]) {
        for &(u, seq) in reports {
            let a = self.applied.entry(u).or_insert(seq);
            *a = (*a).max(seq);
        }
    }

    /// The agent has flown `tick`, from `t0` to `t1` in sub-steps of `dt`.
    pub(super) fn flown(&mut self, tick: u64, t0: f64, t1: f64, dt: f64) {
        self.tick = tick;
        self.span = (t0, t1);
        self.dt = dt;
    }

    /// Whether a report of `reporter` could still be preceded in barrier order by one
    /// this agent has not received: some lower-id peer has not finished the tick, or
    /// not every report its telemetry names has arrived. Without this a report is
    /// applied on a snapshot whenever a lower-id peer flies, and on a large field the
    /// snapshot and the planner copy it forces are costly.
    fn may_be_preceded(&self, me: UavId, reporter: UavId, inbox: &Inbox) -> bool {
        self.agents.iter().any(|&u| {
            if u >= reporter || u == me {
                return false;
            }
            let Some(&(tick, named)) = inbox.ends.get(&u) else {
                return true;
            };
            tick < self.tick
                || named.is_some_and(|n| inbox.report_seen.get(&u).is_none_or(|s| *s < n))
        })
    }

    /// Applies, in barrier order, every report received from the tick just flown.
    /// `wall` (seconds) only times the debug lines.
    pub(super) fn apply(
        &mut self,
        agent: &mut Agent,
        inbox: &mut Inbox,
        out: &mut Out<'_>,
        wall: &dyn Fn() -> f64,
    ) -> Result<(), NodeError> {
        if self.tick == 0 {
            return Ok(());
        }
        let me = agent.config().uav;
        let eps = 0.25 * self.dt;
        let (t0, t1) = self.span;
        let mut candidates: Vec<(UavId, u64)> = Vec::new();
        for (r, m) in &inbox.reports {
            let Some(from) = self.applied.get(r).map_or(Some(0), |s| s.checked_add(1)) else {
                continue;
            };
            for (seq, env) in m.range(from..) {
                if let Body::ObstacleReport(rep) = &env.body
                    && rep.sensed_sim_s > t0 + eps
                    && rep.sensed_sim_s <= t1 + eps
                {
                    candidates.push((*r, *seq));
                }
            }
        }
        for key in candidates {
            let (r, seq) = key;
            let Some(env) = inbox.reports.get_mut(&r).and_then(|m| m.remove(&seq)) else {
                continue;
            };
            let Some(report) = report_input(&env, &self.names, self.grid) else {
                continue;
            };
            if self.last_key.is_some_and(|k| key < k) {
                self.out_of_order = true;
                if self.snapshot.is_none() {
                    tracing::warn!(
                        uav = me,
                        ?key,
                        "obstacle report applied out of barrier order"
                    );
                }
            }
            if self.snapshot.is_none() && !self.out_of_order && self.may_be_preceded(me, r, inbox) {
                let began = wall();
                self.snapshot = Some((Box::new(agent.clone()), self.applied.clone()));
                tracing::debug!(
                    uav = me,
                    snapshot_ms = (wall() - began) * 1e3,
                    "snapshot before an early application"
                );
            }
            let began = wall();
            let outs = agent.handle(AgentInput::Report(report));
            let replanned = outs.iter().any(|o| matches!(o, AgentOutput::Replanned(_)));
            tracing::debug!(
                uav = me,
                reporter = r,
                seq,
                replanned,
                apply_ms = (wall() - began) * 1e3,
                "applied a report while waiting"
            );
            if self.snapshot.is_some() {
                self.held.extend(outs);
                self.since_snapshot.push(env.clone());
            } else {
                emit(out, agent, &outs, t1, &mut Emitted::default(), &self.names)?;
            }
            out.send(
                t1,
                ReportApplied {
                    uav: me,
                    report: MessageRef::to(&env.header),
                    via_field_version: None,
                    replanned,
                },
            )?;
            self.acked.insert(key);
            self.applied.insert(r, seq);
            self.last_key = Some(self.last_key.map_or(key, |k| k.max(key)));
        }
        Ok(())
    }

    /// At the barrier of `step`: keeps what was applied early when it was in barrier
    /// order (or restores the snapshot and re-applies it all in order), then applies
    /// the barrier's reports not applied yet. Starts the next tick afresh.
    pub(super) fn commit(
        &mut self,
        agent: &mut Agent,
        inbox: &mut Inbox,
        step: &Step,
        out: &mut Out<'_>,
        t0: f64,
    ) -> Result<(), NodeError> {
        let me = agent.config().uav;
        let mut due = barrier_reports(me, inbox, step, &self.applied);
        let late = |e: &Envelope| self.last_key.is_some_and(|k| report_key(e) < k);
        let rollback = self.out_of_order || due.iter().any(late);
        match self.snapshot.take() {
            Some((saved, saved_applied)) if rollback => {
                tracing::debug!(
                    uav = me,
                    t = t0,
                    "reports arrived out of order; re-applied in order"
                );
                *agent = *saved;
                self.applied = saved_applied;
                self.held.clear();
                due.append(&mut self.since_snapshot);
            }
            _ => {
                if rollback {
                    tracing::warn!(
                        uav = me,
                        t = t0,
                        "obstacle reports applied out of barrier order"
                    );
                }
                let held = std::mem::take(&mut self.held);
                emit(out, agent, &held, t0, &mut Emitted::default(), &self.names)?;
            }
        }
        self.apply_in_order(agent, out, due, t0)?;
        *self = Self {
            names: std::mem::take(&mut self.names),
            grid: self.grid,
            applied: std::mem::take(&mut self.applied),
            agents: step.barrier.agents.clone(),
            tick: self.tick,
            span: self.span,
            dt: self.dt,
            ..Self::default()
        };
        Ok(())
    }

    /// Without a coordinator there is no barrier to order reports against: keeps what
    /// was applied early (held outputs published, the snapshot dropped) and applies
    /// every other report received, by reporter and sequence, at `sim_s`.
    pub(super) fn apply_without_barrier(
        &mut self,
        agent: &mut Agent,
        inbox: &mut Inbox,
        out: &mut Out<'_>,
        sim_s: f64,
    ) -> Result<(), NodeError> {
        if self.snapshot.take().is_some() {
            self.since_snapshot.clear();
            let held = std::mem::take(&mut self.held);
            emit(
                out,
                agent,
                &held,
                sim_s,
                &mut Emitted::default(),
                &self.names,
            )?;
        }
        let mut due: Vec<Envelope> = Vec::new();
        for (r, m) in inbox.reports.iter_mut() {
            let from = self.applied.get(r).map_or(Some(0), |s| s.checked_add(1));
            let stale: Vec<u64> = m
                .keys()
                .copied()
                .filter(|k| from.is_none_or(|f| *k < f))
                .collect();
            for k in stale {
                m.remove(&k);
            }
            due.extend(std::mem::take(m).into_values());
        }
        self.apply_in_order(agent, out, due, sim_s)
    }

    /// Applies `due` in barrier order at `sim_s`, acknowledging each report not
    /// acknowledged yet, and counts them applied.
    fn apply_in_order(
        &mut self,
        agent: &mut Agent,
        out: &mut Out<'_>,
        mut due: Vec<Envelope>,
        sim_s: f64,
    ) -> Result<(), NodeError> {
        let me = agent.config().uav;
        due.sort_by_key(report_key);
        for env in due {
            let key = report_key(&env);
            let Some(report) = report_input(&env, &self.names, self.grid) else {
                continue;
            };
            let e = handle(out, agent, AgentInput::Report(report), sim_s, &self.names)?;
            if !self.acked.contains(&key) {
                out.send(
                    sim_s,
                    ReportApplied {
                        uav: me,
                        report: MessageRef::to(&env.header),
                        via_field_version: None,
                        replanned: e.replanned,
                    },
                )?;
            }
            let seq = self.applied.entry(key.0).or_insert(key.1);
            *seq = (*seq).max(key.1);
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::agent::{AgentConfig, AgentState, RoutePlan};
    use field_model::{Grid, Point};
    use protocol::msg::{ObstacleMotion, Region, Stamper};
    use protocol::topic::{FleetId, sender};

    /// An agent flying east along y = 30.5 over an open 200 x 60 field.
    fn flying_agent() -> Agent {
        let config = AgentConfig::new(0, 1.0, std::f64::consts::FRAC_PI_6, 1.5);
        let grid = Grid::new(200, 60, 1.0).unwrap();
        let mut agent = Agent::new(config, grid, Point::new(5.5, 30.5), 0.0).unwrap();
        agent.handle(AgentInput::Plan(RoutePlan {
            plan_version: 1,
            route: vec![Point::new(5.5, 30.5), Point::new(195.5, 30.5)],
            critical_nodes: vec![],
        }));
        assert_eq!(agent.state(), AgentState::Flying);
        agent
    }

    /// A static report by `reporter` of a block across the route at `x0`.
    fn report(fleet: &FleetId, reporter: UavId, x0: u32) -> Envelope {
        let mut stamper = protocol::msg::Stamper::new(fleet, &sender::uav(reporter)).unwrap();
        let cells = (x0..x0 + 4).flat_map(|x| (28..33).map(move |y| [x, y]));
        stamper.stamp_at(
            0.25,
            1,
            protocol::msg::ObstacleReport {
                reporter,
                added: Region::from_cells(cells),
                cleared: Region::new(),
                sensed_sim_s: 0.25,
                motion: ObstacleMotion::Static,
            },
        )
    }

    fn receive(inbox: &mut Inbox, env: &Envelope) {
        inbox.accept(0, env.clone());
    }

    struct Run {
        agent: Agent,
        acks: usize,
        records: usize,
    }

    /// An agent that has flown tick 1 receives `arrivals` one by one while it waits
    /// (applying them as they come when `early`), then the barrier of tick 2 naming
    /// them. Returns the agent after the barrier and what it sent.
    fn wait_and_commit(arrivals: &[&Envelope], early_too: bool) -> Run {
        let fleet = FleetId::new("early").unwrap();
        let mut stamper = Stamper::new(&fleet, "uav-0").unwrap();
        let mut sent: Vec<Envelope> = Vec::new();
        let mut out = Out {
            stamper: &mut stamper,
            wire: &mut sent,
        };
        let mut agent = flying_agent();
        let mut inbox = Inbox::default();
        let mut early = EarlyReports {
            agents: vec![0, 1, 2],
            ..EarlyReports::new(Vec::new(), (200, 60))
        };
        early.flown(1, 0.0, 0.25, 0.05);
        for env in arrivals {
            receive(&mut inbox, env);
            if !early_too {
                continue;
            }
            early
                .apply(&mut agent, &mut inbox, &mut out, &|| 0.0)
                .unwrap();
        }
        let step = Step {
            tick: 2,
            step_s: 0.25,
            barrier: protocol::msg::Barrier {
                agents: vec![0, 1, 2],
                plans: vec![],
                field_version: 0,
                reports: arrivals
                    .iter()
                    .map(|e| (report_key(e).0, e.header.seq))
                    .collect(),
            },
            peers: vec![],
        };
        early
            .commit(&mut agent, &mut inbox, &step, &mut out, 0.25)
            .unwrap();
        let (mut acks, mut records) = (0, 0);
        for env in &sent {
            match env.body {
                Body::ReportApplied(_) => acks += 1,
                Body::PlanningRecord(_) => records += 1,
                _ => {}
            }
        }
        Run {
            agent,
            acks,
            records,
        }
    }

    fn clock(tick: u64, sim_s: f64, step_s: f64) -> Envelope {
        let fleet = FleetId::new("early").unwrap();
        let mut stamper = Stamper::new(&fleet, sender::COORDINATOR).unwrap();
        stamper.stamp(
            sim_s,
            protocol::msg::Clock {
                sim_time_s: sim_s,
                time_factor: 1.0,
                paused: false,
                step: Some(Step {
                    tick,
                    step_s,
                    barrier: protocol::msg::Barrier {
                        agents: vec![0],
                        plans: vec![],
                        field_version: 0,
                        reports: vec![],
                    },
                    peers: vec![],
                }),
            },
        )
    }

    #[test]
    fn a_clock_asking_for_an_endless_tick_is_dropped() {
        let mut inbox = Inbox::default();
        for (tick, sim_s, step_s) in [
            (1, 0.0, 1e12),
            (2, 0.0, f64::NAN),
            (3, 0.0, -0.25),
            (4, f64::INFINITY, 0.25),
            (5, 1.0, 0.25),
        ] {
            receive(&mut inbox, &clock(tick, sim_s, step_s));
        }
        assert_eq!(inbox.clocks.keys().copied().collect::<Vec<_>>(), vec![5]);
    }

    #[test]
    fn reports_applied_early_in_any_order_leave_the_agent_as_the_barrier_would() {
        let fleet = FleetId::new("early").unwrap();
        let (a, b) = (report(&fleet, 1, 120), report(&fleet, 2, 150));
        let at_barrier = wait_and_commit(&[&b, &a], false);
        let reference = format!("{:?}", at_barrier.agent);
        // In order: uav-2's report could still be preceded (uav-1 has not finished
        // its tick), so it is applied on a snapshot that is kept.
        let in_order = wait_and_commit(&[&a, &b], true);
        assert_eq!(format!("{:?}", in_order.agent), reference);
        // Out of order: the snapshot is restored and both re-applied in order.
        let reversed = wait_and_commit(&[&b, &a], true);
        assert_eq!(format!("{:?}", reversed.agent), reference);
        // Each report acknowledged exactly once, and the replans published once.
        for run in [&at_barrier, &in_order, &reversed] {
            assert_eq!(run.acks, 2);
            assert!(
                run.records >= 1,
                "the block across the route makes it replan"
            );
        }
        assert_eq!(in_order.records, at_barrier.records);
        assert_eq!(reversed.records, at_barrier.records);
    }
}
