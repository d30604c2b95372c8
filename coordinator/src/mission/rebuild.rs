//! A mission rebuilt from its coordinator's own log, as a database recovers from its
//! journal: the [`Mission`] is sans-io and deterministic, so feeding it the inputs the
//! log holds (the agents' hellos, telemetry and obstacle reports, tick by tick) gives
//! back its state, and every output it makes on the way is compared with the one the
//! log holds. The first difference stops the rebuild and is named.
//!
//! The log is cut at each tick's first clock: what the agents sent between the clock
//! of tick k and that of tick k+1 closed tick k. An agent the coordinator gave up
//! (its liveliness vanished, which the log does not hold) is the one the next clock's
//! barrier leaves out. What the coordinator process sends and the mission does not
//! (the scenario text, welcomes, the first `Planning` status) and what it sent again
//! for stragglers (the tick's clock, a plan sent before) are not compared.

use super::{Inline, Input, Mission, MissionError};
use protocol::msg::{Body, Envelope, UavId};
use protocol::topic::sender;

/// A mission rebuilt from a log.
pub struct Rebuilt {
    /// The mission, at the end of the last tick the log closes (or before its first
    /// tick, or over).
    pub mission: Mission,
    /// Ticks rebuilt and closed.
    pub ticks: u64,
    /// Outputs compared with the log's, all equal unless `divergence` says otherwise.
    pub outputs_compared: u64,
    /// The first output that differs from the logged one: where and how.
    pub divergence: Option<String>,
    /// Outputs of the last tick the log closes that it does not hold (it ends inside
    /// them): a resumed coordinator publishes them, receivers that have them ignore
    /// them.
    pub unlogged: Vec<(f64, Body)>,
}

/// One logged message the coordinator's guard admitted, in log order.
pub type Logged = Envelope;

/// Rebuilds the mission of `scenario` from `log`: the messages of its coordinator's
/// log that pass the coordinator's checks, in log order (see the module doc).
pub fn rebuild(scenario: scenarios::Scenario, log: &[Logged]) -> Result<Rebuilt, MissionError> {
    let is_clock = |e: &Envelope| {
        e.header.sender == sender::COORDINATOR
            && matches!(&e.body, Body::Clock(c) if c.step.is_some())
    };
    let tick_of = |e: &Envelope| match &e.body {
        Body::Clock(c) => c.step.as_ref().map(|s| s.tick),
        _ => None,
    };
    // Segment k (k >= 1) starts at the first clock of tick k; segment 0 is the start.
    let mut starts: Vec<usize> = vec![0];
    let mut next_tick = 1;
    for (i, e) in log.iter().enumerate() {
        if is_clock(e) && tick_of(e) == Some(next_tick) {
            starts.push(i);
            next_tick += 1;
        }
    }
    let segment = |k: usize| -> &[Logged] {
        let a = starts[k];
        let b = starts.get(k + 1).copied().unwrap_or(log.len());
        &log[a..b]
    };
    let inputs = agent_inputs(log, &starts);
    let (step_s, time_factor) = log
        .iter()
        .find_map(|e| match &e.body {
            Body::Clock(c) if e.header.sender == sender::COORDINATOR => {
                c.step.as_ref().map(|s| (s.step_s, c.time_factor))
            }
            _ => None,
        })
        .unwrap_or((crate::run::default_step_s(&scenario), f64::INFINITY));
    let mut mission = Mission::new(scenario, step_s, time_factor)?;
    let mut check = Checker::default();

    // The start: hellos that name the epoch admit their UAVs.
    for e in segment(0) {
        if e.header.epoch != 0
            && let Some(input @ Input::Hello(_)) = Input::from_envelope(e.clone())
        {
            mission.handle(input);
        }
    }
    if !mission.all_joined() || starts.len() < 2 {
        return Ok(check.done(mission, 0));
    }
    let mut out = Vec::new();
    mission.start(&mut out, &Inline)?;
    if let Err(d) = check.outputs("the start", &out, segment(0), false, starts.len() == 1) {
        return Ok(check.diverged(mission, 0, d));
    }

    let mut ticks = 0;
    for (k, tick_inputs) in inputs.iter().enumerate().skip(1) {
        let seg = segment(k);
        let Some((t0, clock)) = mission.begin_tick()? else {
            break;
        };
        let Some(logged_clock) = seg.first() else {
            break;
        };
        if Body::Clock(clock.clone()) != logged_clock.body || t0 != logged_clock.header.sim_time_s {
            let d = format!("tick {k}: the clock differs from the logged one");
            return Ok(check.diverged(mission, ticks, d));
        }
        check.compared += 1;
        for e in tick_inputs {
            if let Some(input) = Input::from_envelope((*e).clone()) {
                mission.handle(input);
            }
        }
        if !mission.tick_complete() {
            // Given up: the next clock's barrier leaves it out. A log that ends here
            // ends with the tick open.
            let Some(next) = starts.get(k + 1).map(|&i| &log[i]) else {
                return Ok(check.done(mission, ticks));
            };
            let kept: Vec<UavId> = match &next.body {
                Body::Clock(c) => c.step.as_ref().map(|s| s.barrier.agents.clone()),
                _ => None,
            }
            .unwrap_or_default();
            for u in mission.stragglers() {
                if !kept.contains(&u) {
                    mission.handle(Input::Vanished(u));
                }
            }
            if !mission.tick_complete() {
                let d = format!(
                    "tick {k}: the log does not close it for {:?}, yet the next tick waits for them",
                    mission.stragglers()
                );
                return Ok(check.diverged(mission, ticks, d));
            }
        }
        let mut out = Vec::new();
        mission.end_tick(&mut out, &Inline)?;
        ticks += 1;
        let last = k + 1 == starts.len();
        if let Err(d) = check.outputs(
            &format!("tick {k}"),
            &out,
            &seg[1..],
            mission.is_over(),
            last,
        ) {
            return Ok(check.diverged(mission, ticks, d));
        }
        if mission.is_over() {
            break;
        }
    }
    Ok(check.done(mission, ticks))
}

/// The agents' messages of `log` by the tick they belong to (0: the start), each
/// tick's in log order. The recorder hears the coordinator and the agents on
/// subscriptions of its own, so its order across senders is not the coordinator's:
/// telemetry belongs to the tick its step names, an obstacle report to the first
/// tick whose telemetry from its reporter counts it (the barrier waits for it
/// there), anything else to the tick whose clock it follows in the log.
fn agent_inputs<'a>(log: &'a [Logged], starts: &[usize]) -> Vec<Vec<&'a Envelope>> {
    let ticks = starts.len();
    let by_place = |i: usize| starts.partition_point(|&s| s <= i).saturating_sub(1);
    let in_range = |k: u64| (k >= 1 && k < ticks as u64).then_some(k as usize);
    // Per reporter: (tick, last report seq) of its telemetry, in tick order.
    let mut counted: std::collections::BTreeMap<UavId, Vec<(usize, u64)>> = Default::default();
    for e in log {
        if let Body::Telemetry(t) = &e.body
            && let Some(step) = &t.step
            && let (Some(k), Some(seq)) = (in_range(step.tick), step.last_report_seq)
        {
            counted.entry(t.uav).or_default().push((k, seq));
        }
    }
    for v in counted.values_mut() {
        v.sort_unstable();
    }
    // A hello under way asks for a re-admission, which the mission grants at the end
    // of the tick it took the hello in: the tick before the one its welcome back
    // names. One no welcome back answers came too late for the log.
    let welcomed_back: std::collections::BTreeMap<(UavId, u64), u64> = log
        .iter()
        .filter(|e| e.header.sender == sender::COORDINATOR)
        .filter_map(|e| match &e.body {
            Body::Welcome(w) => w.joining.as_ref().map(|j| ((w.uav, w.nonce), j.tick)),
            _ => None,
        })
        .collect();
    let mut out: Vec<Vec<&Envelope>> = vec![Vec::new(); ticks];
    for (i, e) in log.iter().enumerate() {
        if e.header.sender == sender::COORDINATOR {
            continue;
        }
        if let Body::AgentHello(h) = &e.body
            && by_place(i) >= 1
        {
            // One of no epoch is only welcomed (it may be replayed).
            if e.header.epoch != 0
                && let Some(k) = welcomed_back
                    .get(&(h.uav, h.nonce))
                    .and_then(|t| in_range(t.saturating_sub(1)))
            {
                out[k].push(e);
            }
            continue;
        }
        let k = match &e.body {
            Body::Telemetry(t) => t
                .step
                .as_ref()
                .and_then(|s| in_range(s.tick))
                .unwrap_or_else(|| by_place(i)),
            Body::ObstacleReport(r) => counted
                .get(&r.reporter)
                .and_then(|v| v.iter().find(|(_, seq)| *seq >= e.header.seq))
                .map_or_else(|| by_place(i), |(k, _)| *k),
            _ => by_place(i),
        };
        out[k].push(e);
    }
    out
}

/// Compares the mission's outputs with the coordinator's logged ones.
#[derive(Default)]
struct Checker {
    compared: u64,
    /// Every plan sent so far: one logged again is a repeat for a straggler.
    plans: Vec<protocol::msg::Plan>,
    /// Every field update sent so far, the same.
    field_updates: Vec<protocol::msg::FieldUpdate>,
    /// See [`Rebuilt::unlogged`].
    unlogged: Vec<(f64, Body)>,
}

impl Checker {
    fn done(self, mission: Mission, ticks: u64) -> Rebuilt {
        Rebuilt {
            mission,
            ticks,
            outputs_compared: self.compared,
            divergence: None,
            unlogged: self.unlogged,
        }
    }

    fn diverged(self, mission: Mission, ticks: u64, d: String) -> Rebuilt {
        Rebuilt {
            mission,
            ticks,
            outputs_compared: self.compared,
            divergence: Some(d),
            unlogged: Vec::new(),
        }
    }

    /// `made` against the coordinator's messages of `logged` that the mission sends,
    /// in order. After the tick that ends the mission (`over`) the log also holds the
    /// end the process published with its own figures (wall time, message counts):
    /// the final coverage and status, not compared.
    fn outputs(
        &mut self,
        when: &str,
        made: &[(f64, Body)],
        logged: &[Logged],
        over: bool,
        last: bool,
    ) -> Result<(), String> {
        let mut theirs = Vec::new();
        for e in logged {
            if e.header.sender != sender::COORDINATOR {
                continue;
            }
            match &e.body {
                Body::ScenarioText(_) | Body::Clock(_) => continue,
                Body::Welcome(w) if w.joining.is_none() => continue,
                Body::MissionStatus(s) if s.phase == protocol::msg::MissionPhase::Planning => {
                    continue;
                }
                Body::Plan(p) if self.plans.contains(p) => continue,
                Body::FieldUpdate(u) if self.field_updates.contains(u) => continue,
                _ => {}
            }
            theirs.push((e.header.sim_time_s, &e.body));
        }
        if over && theirs.len() > made.len() {
            let end = &theirs[made.len()..];
            if end
                .iter()
                .all(|(_, b)| matches!(b, Body::Coverage(_) | Body::MissionStatus(_)))
            {
                theirs.truncate(made.len());
            }
        }
        let ours: Vec<(f64, &Body)> = made.iter().map(|(t, b)| (*t, b)).collect();
        for (i, (mine, logged)) in ours.iter().zip(&theirs).enumerate() {
            if !same(mine, logged) {
                let (k, l) = (mine.1.kind(), logged.1.kind());
                return Err(if k == l {
                    format!(
                        "{when}: output {i}, a {k} at {:.3} s, differs from the logged one",
                        mine.0
                    )
                } else {
                    format!(
                        "{when}: output {i} is a {k} at {:.3} s, the log holds a {l} at {:.3} s",
                        mine.0, logged.0
                    )
                });
            }
            self.compared += 1;
            match mine.1 {
                Body::Plan(p) => self.plans.push(p.clone()),
                Body::FieldUpdate(u) => self.field_updates.push(u.clone()),
                _ => {}
            }
        }
        // The log's end: its last tick's outputs cut short.
        if last && ours.len() > theirs.len() {
            self.unlogged = made[theirs.len()..].to_vec();
            return Ok(());
        }
        if ours.len() != theirs.len() {
            return Err(format!(
                "{when}: the mission made {} outputs, the log holds {} ({})",
                ours.len(),
                theirs.len(),
                theirs
                    .iter()
                    .map(|(_, b)| b.kind().name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        Ok(())
    }
}

/// Equal but for a planning record's wall-clock duration (informative, not part of
/// what must reproduce).
fn same(a: &(f64, &Body), b: &(f64, &Body)) -> bool {
    if a.0 != b.0 {
        return false;
    }
    match (a.1, b.1) {
        (Body::PlanningRecord(x), Body::PlanningRecord(y)) => {
            let mut y = y.clone();
            y.duration_s = x.duration_s;
            *x == y
        }
        (x, y) => x == y,
    }
}
