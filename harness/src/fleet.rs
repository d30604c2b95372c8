//! A whole fleet in one thread: one [`Mission`] and one [`AgentNode`] per UAV, their
//! messages carried as encoded bytes in a fixed order, no bus, no process, no clock.
//! Outcomes of the real fleet do not depend on scheduling (docs/RUNTIME.md), so this
//! flies the same mission as `agrifleet up` does over zenoh or iceoryx2; the system
//! tests compare the reports.
//!
//! The order: the coordinator's messages reach every agent before they fly a tick;
//! each agent flies it in UAV order; what they published reaches the coordinator and
//! every peer (which applies peers' reports early, as a waiting agent does) in UAV
//! order once all have flown.

use coordinator::mission::{Inline, Input, Mission, MissionError, MissionReport, RunFigures};
use drone_agent::node::{AgentNode, Failsafe, NodeError};
use drone_agent::run::AgentRunConfig;
use protocol::msg::{Body, Envelope, Stamper, Welcome};
use protocol::topic::{FleetId, sender};

/// The harness mission's epoch: any but 0 (a real coordinator draws one).
const EPOCH: u64 = 1;

/// A message as the bus carries it: its topic and its bytes.
fn wire(env: &Envelope) -> Result<(String, Vec<u8>), protocol::Error> {
    Ok((
        env.topic()?.as_str().to_owned(),
        protocol::codec::encode(env)?,
    ))
}

/// What stops the harness.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// The mission failed to step.
    #[error("mission: {0}")]
    Mission(#[from] MissionError),
    /// An agent failed to step.
    #[error("agent: {0}")]
    Agent(#[from] NodeError),
    /// Encoding or decoding failed.
    #[error("protocol: {0}")]
    Protocol(#[from] protocol::Error),
    /// A tick did not close with every agent's telemetry and reports.
    #[error("tick {0} did not close: waiting for uav {1:?}")]
    Stuck(u64, Vec<u32>),
}

/// The fleet of `scenario`, ready to fly.
pub struct Harness {
    mission: Mission,
    agents: Vec<AgentNode>,
    coordinator: Stamper,
}

impl Harness {
    /// A mission of `scenario` at the coordinator's default tick and the agents'
    /// default sub-step.
    pub fn new(scenario: &scenarios::Scenario) -> Result<Self, HarnessError> {
        let fleet = FleetId::new("harness")?;
        let step_s = coordinator::run::default_step_s(scenario);
        let mission = Mission::new(scenario.clone(), step_s, f64::INFINITY)?;
        let agents = mission
            .expected()
            .iter()
            .map(|&u| {
                let sub_step_s = AgentRunConfig::new(scenario.clone(), u, fleet.clone()).sub_step_s;
                AgentNode::new(scenario, u, &fleet, sub_step_s)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Harness {
            mission,
            agents,
            coordinator: Stamper::new(&fleet, sender::COORDINATOR)?.with_epoch(EPOCH),
        })
    }

    /// Flies the mission to its end and returns the report (transport "harness", no
    /// log).
    pub fn fly(mut self) -> Result<MissionReport, HarnessError> {
        self.fly_ticks(u64::MAX)?;
        self.finish()
    }

    /// Flies `ticks` ticks (or to the end of the mission, if sooner), then loses the
    /// coordinator for good: every agent holds, then flies home on its own clock as
    /// its failsafe does, all of them one tick at a time in UAV order, each hearing
    /// the others' telemetry and reports as the bus carries them. Returns what every
    /// agent published, in order, once all have landed (or after `max_ticks` ticks of
    /// their own).
    pub fn fly_then_lose_coordinator(
        mut self,
        ticks: u64,
        max_ticks: u64,
    ) -> Result<Vec<Envelope>, HarnessError> {
        self.fly_ticks(ticks)?;
        let mut sent = Vec::new();
        for a in &mut self.agents {
            a.coordinator_lost(&mut sent)?;
        }
        for a in &mut self.agents {
            a.begin_return(&mut sent)?;
        }
        for _ in 0..max_ticks {
            if self
                .agents
                .iter()
                .all(|a| !matches!(a.failsafe(), Some(Failsafe::Returning)))
            {
                break;
            }
            let mut flown = Vec::new();
            for a in &mut self.agents {
                a.fly_alone(&mut flown)?;
            }
            for env in &flown {
                let (topic, bytes) = wire(env)?;
                for a in &mut self.agents {
                    if sender::uav(a.uav()) != env.header.sender {
                        a.accept(&topic, &bytes);
                    }
                }
            }
            sent.extend(flown);
        }
        for a in &mut self.agents {
            if matches!(a.failsafe(), Some(Failsafe::Landed { .. })) {
                a.farewell(&mut sent)?;
            }
        }
        Ok(sent)
    }

    /// Says hello, starts the mission and flies up to `ticks` ticks of it.
    fn fly_ticks(&mut self, ticks: u64) -> Result<(), HarnessError> {
        let mut hellos = Vec::new();
        for a in &mut self.agents {
            a.hello(&mut hellos, 0, "harness".into())?;
        }
        self.deliver_to_mission(&hellos)?;
        // The coordinator welcomes each hello on its UAV's own topic: the agent takes
        // the epoch from the welcome to its nonce.
        for a in &mut self.agents {
            let welcome = Welcome::to(a.uav(), a.nonce());
            let (topic, bytes) = wire(&self.coordinator.stamp(0.0, welcome))?;
            a.accept(&topic, &bytes);
        }
        let mut out = Vec::new();
        self.mission.start(&mut out, &Inline)?;
        self.deliver_to_agents(out)?;
        let mut flown_ticks = 0;
        while flown_ticks < ticks
            && let Some((t0, clock)) = self.mission.begin_tick()?
        {
            flown_ticks += 1;
            self.deliver_to_agents(vec![(t0, Body::Clock(clock))])?;
            let mut flown = Vec::new();
            for a in &mut self.agents {
                a.fly_tick(&mut flown)?;
            }
            self.deliver_to_peers(&flown)?;
            self.deliver_to_mission(&flown)?;
            if !self.mission.tick_complete() {
                let tick = self.mission.progress().tick;
                return Err(HarnessError::Stuck(tick, self.mission.stragglers()));
            }
            let mut out = Vec::new();
            self.mission.end_tick(&mut out, &Inline)?;
            self.deliver_to_agents(out)?;
            if self.mission.is_over() {
                break;
            }
        }
        Ok(())
    }

    /// Ends the mission and returns its report.
    fn finish(mut self) -> Result<MissionReport, HarnessError> {
        let mut out = Vec::new();
        let published = self.coordinator.next_seq();
        self.mission
            .finish(&mut out, published, 0.0, Default::default())?;
        self.deliver_to_agents(out)?;
        let mut last = Vec::new();
        for a in &mut self.agents {
            a.farewell(&mut last)?;
        }
        self.deliver_to_mission(&last)?;
        let messages_published = self.coordinator.next_seq() + self.mission.agents_published();
        Ok(self.mission.report(&RunFigures {
            transport: "harness".into(),
            messages_published,
            messages_logged: 0,
            wall_s: 0.0,
            log: None,
            dropped: Default::default(),
        })?)
    }

    /// Stamps the coordinator's messages and hands their bytes to every agent.
    fn deliver_to_agents(&mut self, out: Vec<(f64, Body)>) -> Result<(), HarnessError> {
        for (sim_s, body) in out {
            let (topic, bytes) = wire(&self.coordinator.stamp(sim_s, body))?;
            for a in &mut self.agents {
                a.accept(&topic, &bytes);
            }
        }
        Ok(())
    }

    /// Hands agents' messages to every other agent, which then applies the reports
    /// among them early. What that publishes (acknowledgements, replan records) no
    /// agent or mission acts on.
    fn deliver_to_peers(&mut self, sent: &[Envelope]) -> Result<(), HarnessError> {
        for env in sent {
            let (topic, bytes) = wire(env)?;
            for a in &mut self.agents {
                if sender::uav(a.uav()) != env.header.sender {
                    a.accept(&topic, &bytes);
                }
            }
        }
        let mut acks = Vec::new();
        for a in &mut self.agents {
            a.apply_early(&mut acks)?;
        }
        Ok(())
    }

    /// Hands agents' messages, decoded from their bytes, to the mission.
    fn deliver_to_mission(&mut self, sent: &[Envelope]) -> Result<(), HarnessError> {
        for env in sent {
            let env = protocol::codec::decode(&protocol::codec::encode(env)?)?;
            if let Some(input) = Input::from_envelope(env) {
                self.mission.handle(input);
            }
        }
        Ok(())
    }
}
