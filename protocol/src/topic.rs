//! Topic names: zenoh key expressions under `agrifleet/<fleet>/...`, built by the
//! functions of this module and nowhere else.
//!
//! | topic                                   | message            | publisher       |
//! |-----------------------------------------|--------------------|-----------------|
//! | `agrifleet/<fleet>/hello/uav-<n>`       | [`AgentHello`]     | agent           |
//! | `agrifleet/<fleet>/plan/uav-<n>`        | [`Plan`]           | coordinator     |
//! | `agrifleet/<fleet>/telemetry/uav-<n>`   | [`Telemetry`]      | agent           |
//! | `agrifleet/<fleet>/obstacle/uav-<n>`    | [`ObstacleReport`] | agent (reporter)|
//! | `agrifleet/<fleet>/applied/uav-<n>`     | [`ReportApplied`]  | agent           |
//! | `agrifleet/<fleet>/field/update`        | [`FieldUpdate`]    | coordinator     |
//! | `agrifleet/<fleet>/field/map`           | [`FieldMap`]       | coordinator     |
//! | `agrifleet/<fleet>/clock`               | [`Clock`]          | coordinator     |
//! | `agrifleet/<fleet>/coverage`            | [`Coverage`]       | coordinator     |
//! | `agrifleet/<fleet>/status`              | [`MissionStatus`]  | coordinator     |
//! | `agrifleet/<fleet>/planning/<sender>`   | [`PlanningRecord`] | any planner     |
//! | `agrifleet/<fleet>/scenario`            | [`ScenarioText`]   | coordinator     |
//! | `agrifleet/<fleet>/welcome/uav-<n>`     | [`Welcome`]        | coordinator     |
//! | `agrifleet/<fleet>/alive/<sender>`      | liveliness token   | every process   |
//!
//! The same strings are the iceoryx2 service names, so a topic means the same thing
//! on every backend. Patterns ([`Pattern`]) use zenoh's wildcards: `*` is exactly one
//! chunk, `**` any number of chunks (including none).
//!
//! [`AgentHello`]: crate::msg::AgentHello
//! [`Plan`]: crate::msg::Plan
//! [`Telemetry`]: crate::msg::Telemetry
//! [`ObstacleReport`]: crate::msg::ObstacleReport
//! [`ReportApplied`]: crate::msg::ReportApplied
//! [`FieldUpdate`]: crate::msg::FieldUpdate
//! [`FieldMap`]: crate::msg::FieldMap
//! [`Clock`]: crate::msg::Clock
//! [`Coverage`]: crate::msg::Coverage
//! [`MissionStatus`]: crate::msg::MissionStatus
//! [`PlanningRecord`]: crate::msg::PlanningRecord
//! [`ScenarioText`]: crate::msg::ScenarioText
//! [`Welcome`]: crate::msg::Welcome

use std::fmt;

use crate::error::{Error, Result};
use crate::msg::{MessageKind, UavId};

/// First chunk of every topic.
pub const ROOT: &str = "agrifleet";

/// Longest fleet id.
pub const MAX_FLEET_ID_LEN: usize = 32;

/// Longest sender name or topic chunk.
pub const MAX_NAME_LEN: usize = 48;

/// Sender names used by the agrifleet processes.
pub mod sender {
    use crate::msg::UavId;

    /// The coordinator process.
    pub const COORDINATOR: &str = "coordinator";
    /// An MCAP recorder.
    pub const RECORDER: &str = "recorder";
    /// A replay of a recorded log.
    pub const REPLAY: &str = "replay";

    /// The agent flying UAV `uav`: "uav-3".
    pub fn uav(uav: UavId) -> String {
        format!("uav-{uav}")
    }

    /// The UAV number of an agent sender name ("uav-3" -> 3).
    pub fn parse_uav(name: &str) -> Option<UavId> {
        let n = name.strip_prefix("uav-")?;
        if n.is_empty() || (n.len() > 1 && n.starts_with('0')) {
            return None;
        }
        n.parse().ok()
    }
}

/// Checks a sender name or topic chunk: 1 to [`MAX_NAME_LEN`] characters of
/// `a-z 0-9 - _ .`, starting with a letter or digit. `what` names the value in the
/// error ("sender", "topic chunk").
pub fn validate_name(what: &'static str, name: &str) -> Result<()> {
    let bad = |reason: String| Error::InvalidName {
        what,
        value: name.to_owned(),
        reason,
    };
    if name.is_empty() {
        return Err(bad("it is empty".into()));
    }
    if name.len() > MAX_NAME_LEN {
        return Err(bad(format!(
            "it has {} characters, at most {MAX_NAME_LEN} are allowed",
            name.len()
        )));
    }
    check_chars(name).map_err(bad)
}

fn check_chars(name: &str) -> std::result::Result<(), String> {
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_lowercase() || c.is_ascii_digit() || "-_.".contains(*c)))
    {
        return Err(format!(
            "character {c:?} is not allowed (use a-z, 0-9, '-', '_', '.')"
        ));
    }
    if !name
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_lowercase() || c.is_ascii_digit())
    {
        return Err("it must start with a letter or a digit".into());
    }
    Ok(())
}

/// A validated fleet id: 1 to [`MAX_FLEET_ID_LEN`] characters of `a-z 0-9 - _ .`,
/// starting with a letter or digit. It names the topic tree and the iceoryx2 file
/// prefix, so it must be safe as a key chunk and a file name.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FleetId(String);

impl FleetId {
    /// Validates `id`.
    pub fn new(id: &str) -> Result<Self> {
        let bad = |reason: String| Error::InvalidName {
            what: "fleet id",
            value: id.to_owned(),
            reason,
        };
        if id.is_empty() {
            return Err(bad("it is empty".into()));
        }
        if id.len() > MAX_FLEET_ID_LEN {
            return Err(bad(format!(
                "it has {} characters, at most {MAX_FLEET_ID_LEN} are allowed",
                id.len()
            )));
        }
        check_chars(id).map_err(bad)?;
        Ok(FleetId(id.to_owned()))
    }

    /// The id as a string.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for FleetId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for FleetId {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        FleetId::new(s)
    }
}

/// A concrete topic (no wildcards), e.g. `agrifleet/f1/telemetry/uav-3`.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Topic(String);

impl Topic {
    fn build(fleet: &FleetId, rest: &[&str]) -> Topic {
        let mut s = format!("{ROOT}/{}", fleet.as_str());
        for chunk in rest {
            s.push('/');
            s.push_str(chunk);
        }
        Topic(s)
    }

    /// Parses and validates a topic string (e.g. one read back from a log):
    /// `agrifleet/<valid fleet id>/<chunk>[/<chunk>...]`, every chunk a valid name.
    pub fn parse(s: &str) -> Result<Topic> {
        let bad = |reason: String| Error::InvalidName {
            what: "topic",
            value: s.to_owned(),
            reason,
        };
        let mut chunks = s.split('/');
        if chunks.next() != Some(ROOT) {
            return Err(bad(format!("it does not start with {ROOT:?}")));
        }
        let fleet = chunks
            .next()
            .ok_or_else(|| bad("it has no fleet id".into()))?;
        FleetId::new(fleet).map_err(|e| bad(e.to_string()))?;
        let mut n = 0;
        for chunk in chunks {
            validate_name("topic chunk", chunk).map_err(|e| bad(e.to_string()))?;
            n += 1;
        }
        if n == 0 {
            return Err(bad("it has nothing after the fleet id".into()));
        }
        Ok(Topic(s.to_owned()))
    }

    /// The topic string (also the iceoryx2 service name).
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The fleet id chunk.
    pub fn fleet(&self) -> &str {
        self.0.split('/').nth(1).unwrap_or_default()
    }

    /// The chunks after the fleet id, e.g. `["telemetry", "uav-3"]`.
    pub fn path(&self) -> impl Iterator<Item = &str> {
        self.0.split('/').skip(2)
    }

    /// The message type this topic carries, if it is one of [`crate::topic`]'s
    /// message topics (liveliness keys and foreign topics give `None`).
    pub fn kind(&self) -> Option<MessageKind> {
        let mut p = self.path();
        Some(match (p.next()?, p.next(), p.next()) {
            ("hello", Some(_), None) => MessageKind::AgentHello,
            ("plan", Some(_), None) => MessageKind::Plan,
            ("telemetry", Some(_), None) => MessageKind::Telemetry,
            ("obstacle", Some(_), None) => MessageKind::ObstacleReport,
            ("applied", Some(_), None) => MessageKind::ReportApplied,
            ("field", Some("update"), None) => MessageKind::FieldUpdate,
            ("field", Some("map"), None) => MessageKind::FieldMap,
            ("clock", None, None) => MessageKind::Clock,
            ("coverage", None, None) => MessageKind::Coverage,
            ("status", None, None) => MessageKind::MissionStatus,
            ("planning", Some(_), None) => MessageKind::PlanningRecord,
            ("scenario", None, None) => MessageKind::ScenarioText,
            ("welcome", Some(_), None) => MessageKind::Welcome,
            _ => return None,
        })
    }

    /// The UAV of a per-UAV topic (`.../uav-3` -> 3).
    pub fn uav(&self) -> Option<UavId> {
        self.0.rsplit('/').next().and_then(sender::parse_uav)
    }

    /// The pattern matching exactly this topic.
    pub fn as_pattern(&self) -> Pattern {
        Pattern(self.0.clone())
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl AsRef<str> for Topic {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

/// A key expression that may hold wildcards: `*` matches exactly one chunk, `**` any
/// number of chunks. Always in zenoh's canonical form (no `**/**`, no `**/*`).
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Pattern(String);

impl Pattern {
    fn build(fleet: &FleetId, rest: &[&str]) -> Pattern {
        Pattern(Topic::build(fleet, rest).0)
    }

    /// Parses a pattern string (e.g. from the CLI): chunks are valid names, `*` or
    /// `**`, and it is rewritten into canonical form. It must lie under
    /// `agrifleet/`.
    pub fn parse(s: &str) -> Result<Pattern> {
        let bad = |reason: String| Error::InvalidName {
            what: "topic pattern",
            value: s.to_owned(),
            reason,
        };
        let mut chunks: Vec<&str> = s.split('/').collect();
        if chunks.first() != Some(&ROOT) {
            return Err(bad(format!("it does not start with {ROOT:?}")));
        }
        if chunks.len() < 2 {
            return Err(bad("it has nothing after the root".into()));
        }
        for chunk in &chunks[1..] {
            if *chunk != "*" && *chunk != "**" {
                validate_name("topic chunk", chunk).map_err(|e| bad(e.to_string()))?;
            }
        }
        // Canonical form: "**/*" becomes "*/**", runs of "**" collapse.
        let mut changed = true;
        while changed {
            changed = false;
            for i in 1..chunks.len().saturating_sub(1) {
                if chunks[i] == "**" && chunks[i + 1] == "*" {
                    chunks.swap(i, i + 1);
                    changed = true;
                } else if chunks[i] == "**" && chunks[i + 1] == "**" {
                    chunks.remove(i + 1);
                    changed = true;
                    break;
                }
            }
        }
        Ok(Pattern(chunks.join("/")))
    }

    /// The pattern string.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Whether the pattern holds no wildcard (it names one topic).
    pub fn is_exact(&self) -> bool {
        !self.0.split('/').any(|c| c == "*" || c == "**")
    }

    /// The topic, when the pattern [`is_exact`](Self::is_exact).
    pub fn as_topic(&self) -> Option<Topic> {
        self.is_exact().then(|| Topic(self.0.clone()))
    }

    /// Whether `key` (a topic string) matches the pattern, with zenoh's semantics
    /// for `*` and `**`.
    pub fn matches(&self, key: &str) -> bool {
        let pat: Vec<&str> = self.0.split('/').collect();
        let key: Vec<&str> = key.split('/').collect();
        // reach[j]: pattern prefix consumed so far can match key[..j].
        let mut reach = vec![false; key.len() + 1];
        reach[0] = true;
        for p in pat {
            let mut next = vec![false; key.len() + 1];
            if p == "**" {
                let mut any = false;
                for j in 0..=key.len() {
                    any |= reach[j];
                    next[j] = any;
                }
            } else {
                for j in 0..key.len() {
                    if reach[j] && !key[j].is_empty() && (p == "*" || p == key[j]) {
                        next[j + 1] = true;
                    }
                }
            }
            reach = next;
        }
        reach[key.len()]
    }
}

impl fmt::Display for Pattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl From<Topic> for Pattern {
    fn from(t: Topic) -> Pattern {
        Pattern(t.0)
    }
}

impl From<&Topic> for Pattern {
    fn from(t: &Topic) -> Pattern {
        Pattern(t.0.clone())
    }
}

fn uav_chunk(uav: UavId) -> String {
    sender::uav(uav)
}

/// `agrifleet/<fleet>/hello/uav-<n>`: an agent's [`crate::msg::AgentHello`].
pub fn hello(fleet: &FleetId, uav: UavId) -> Topic {
    Topic::build(fleet, &["hello", &uav_chunk(uav)])
}

/// `agrifleet/<fleet>/welcome/uav-<n>`: the coordinator's [`crate::msg::Welcome`]
/// to the agent of one UAV.
pub fn welcome(fleet: &FleetId, uav: UavId) -> Topic {
    Topic::build(fleet, &["welcome", &uav_chunk(uav)])
}

/// `agrifleet/<fleet>/plan/uav-<n>`: the coordinator's plan for one UAV.
pub fn plan(fleet: &FleetId, uav: UavId) -> Topic {
    Topic::build(fleet, &["plan", &uav_chunk(uav)])
}

/// `agrifleet/<fleet>/telemetry/uav-<n>`: one UAV's telemetry.
pub fn telemetry(fleet: &FleetId, uav: UavId) -> Topic {
    Topic::build(fleet, &["telemetry", &uav_chunk(uav)])
}

/// `agrifleet/<fleet>/obstacle/uav-<n>`: obstacle reports sensed by one UAV.
pub fn obstacles(fleet: &FleetId, reporter: UavId) -> Topic {
    Topic::build(fleet, &["obstacle", &uav_chunk(reporter)])
}

/// `agrifleet/<fleet>/applied/uav-<n>`: one agent's [`crate::msg::ReportApplied`].
pub fn report_applied(fleet: &FleetId, uav: UavId) -> Topic {
    Topic::build(fleet, &["applied", &uav_chunk(uav)])
}

/// `agrifleet/<fleet>/field/update`: the coordinator's merged field changes.
pub fn field_update(fleet: &FleetId) -> Topic {
    Topic::build(fleet, &["field", "update"])
}

/// `agrifleet/<fleet>/field/map`: full field snapshots.
pub fn field_map(fleet: &FleetId) -> Topic {
    Topic::build(fleet, &["field", "map"])
}

/// `agrifleet/<fleet>/clock`: the simulated clock.
pub fn clock(fleet: &FleetId) -> Topic {
    Topic::build(fleet, &["clock"])
}

/// `agrifleet/<fleet>/coverage`: coverage progress.
pub fn coverage(fleet: &FleetId) -> Topic {
    Topic::build(fleet, &["coverage"])
}

/// `agrifleet/<fleet>/status`: mission status and summary.
pub fn status(fleet: &FleetId) -> Topic {
    Topic::build(fleet, &["status"])
}

/// `agrifleet/<fleet>/scenario`: the scenario text of the mission.
pub fn scenario(fleet: &FleetId) -> Topic {
    Topic::build(fleet, &["scenario"])
}

/// `agrifleet/<fleet>/planning/<sender>`: planning records of one process.
pub fn planning(fleet: &FleetId, sender: &str) -> Result<Topic> {
    validate_name("sender", sender)?;
    Ok(Topic::build(fleet, &["planning", sender]))
}

/// `agrifleet/<fleet>/alive/<sender>`: the liveliness token key of one process.
pub fn liveliness(fleet: &FleetId, sender: &str) -> Result<Topic> {
    validate_name("sender", sender)?;
    Ok(Topic::build(fleet, &["alive", sender]))
}

/// `agrifleet/<fleet>/**`: every topic of the fleet (what the recorder subscribes to).
pub fn all(fleet: &FleetId) -> Pattern {
    Pattern::build(fleet, &["**"])
}

/// `agrifleet/<fleet>/telemetry/*`: every UAV's telemetry.
pub fn all_telemetry(fleet: &FleetId) -> Pattern {
    Pattern::build(fleet, &["telemetry", "*"])
}

/// `agrifleet/<fleet>/plan/*`: every plan.
pub fn all_plans(fleet: &FleetId) -> Pattern {
    Pattern::build(fleet, &["plan", "*"])
}

/// `agrifleet/<fleet>/hello/*`: every agent hello.
pub fn all_hellos(fleet: &FleetId) -> Pattern {
    Pattern::build(fleet, &["hello", "*"])
}

/// `agrifleet/<fleet>/obstacle/*`: every obstacle report.
pub fn all_obstacles(fleet: &FleetId) -> Pattern {
    Pattern::build(fleet, &["obstacle", "*"])
}

/// `agrifleet/<fleet>/applied/*`: every report-applied acknowledgement.
pub fn all_report_applied(fleet: &FleetId) -> Pattern {
    Pattern::build(fleet, &["applied", "*"])
}

/// `agrifleet/<fleet>/field/*`: field updates and field maps.
pub fn all_field(fleet: &FleetId) -> Pattern {
    Pattern::build(fleet, &["field", "*"])
}

/// `agrifleet/<fleet>/planning/*`: every planning record.
pub fn all_planning(fleet: &FleetId) -> Pattern {
    Pattern::build(fleet, &["planning", "*"])
}

/// `agrifleet/<fleet>/alive/*`: every liveliness token of the fleet.
pub fn all_liveliness(fleet: &FleetId) -> Pattern {
    Pattern::build(fleet, &["alive", "*"])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(id: &str) -> FleetId {
        FleetId::new(id).expect("valid fleet id")
    }

    #[test]
    fn fleet_ids_are_validated() {
        for ok in ["f1", "farm-north", "a", "0", "x_y.z"] {
            assert!(FleetId::new(ok).is_ok(), "{ok}");
        }
        for bad in ["", "F1", "a/b", "a*", "-a", ".a", "a b", &"x".repeat(33)] {
            let e = FleetId::new(bad).expect_err(bad);
            assert!(e.to_string().contains("fleet id"), "{e}");
        }
    }

    #[test]
    fn topics_are_built_and_parsed() {
        let fl = f("f1");
        assert_eq!(telemetry(&fl, 3).as_str(), "agrifleet/f1/telemetry/uav-3");
        assert_eq!(field_update(&fl).as_str(), "agrifleet/f1/field/update");
        assert_eq!(all(&fl).as_str(), "agrifleet/f1/**");
        let t = Topic::parse("agrifleet/f1/plan/uav-12").expect("valid");
        assert_eq!(t, plan(&fl, 12));
        assert_eq!(t.kind(), Some(MessageKind::Plan));
        assert_eq!(t.uav(), Some(12));
        assert_eq!(t.fleet(), "f1");
        assert_eq!(liveliness(&fl, "coordinator").expect("valid").kind(), None);
        for bad in [
            "agrifleet",
            "agrifleet/f1",
            "other/f1/x",
            "agrifleet/F/x",
            "agrifleet/f1/*",
        ] {
            assert!(Topic::parse(bad).is_err(), "{bad}");
        }
        assert!(planning(&fl, "no spaces").is_err());
    }

    #[test]
    fn every_kind_has_a_topic_that_names_it() {
        let fl = f("k");
        let topics = [
            (hello(&fl, 1), MessageKind::AgentHello),
            (plan(&fl, 1), MessageKind::Plan),
            (telemetry(&fl, 1), MessageKind::Telemetry),
            (obstacles(&fl, 1), MessageKind::ObstacleReport),
            (report_applied(&fl, 1), MessageKind::ReportApplied),
            (field_update(&fl), MessageKind::FieldUpdate),
            (field_map(&fl), MessageKind::FieldMap),
            (clock(&fl), MessageKind::Clock),
            (coverage(&fl), MessageKind::Coverage),
            (status(&fl), MessageKind::MissionStatus),
            (
                planning(&fl, "coordinator").expect("valid"),
                MessageKind::PlanningRecord,
            ),
            (scenario(&fl), MessageKind::ScenarioText),
            (welcome(&fl, 2), MessageKind::Welcome),
        ];
        for (t, k) in topics {
            assert_eq!(t.kind(), Some(k), "{t}");
            assert!(all(&fl).matches(t.as_str()));
            assert!(!all(&f("other")).matches(t.as_str()));
        }
    }

    #[test]
    fn wildcards_follow_zenoh() {
        let p = |s: &str| Pattern::parse(s).expect("valid pattern");
        assert!(p("agrifleet/f/telemetry/*").matches("agrifleet/f/telemetry/uav-1"));
        assert!(!p("agrifleet/f/telemetry/*").matches("agrifleet/f/telemetry"));
        assert!(!p("agrifleet/f/telemetry/*").matches("agrifleet/f/telemetry/uav-1/x"));
        assert!(p("agrifleet/f/**").matches("agrifleet/f/a/b/c"));
        assert!(p("agrifleet/f/**").matches("agrifleet/f"));
        assert!(p("agrifleet/**/c").matches("agrifleet/f/a/b/c"));
        assert!(p("agrifleet/**/c").matches("agrifleet/c"));
        assert!(!p("agrifleet/**/c").matches("agrifleet/f/c/d"));
        assert!(p("agrifleet/*/field/*").matches("agrifleet/f/field/map"));
        assert_eq!(p("agrifleet/**/**/*").as_str(), "agrifleet/*/**");
        assert!(p("agrifleet/f/clock").is_exact());
        assert!(Pattern::parse("agrifleet/f/$*").is_err());
        assert!(Pattern::parse("zenoh/**").is_err());
    }

    #[test]
    fn uav_sender_names_round_trip() {
        assert_eq!(sender::uav(7), "uav-7");
        assert_eq!(sender::parse_uav("uav-7"), Some(7));
        assert_eq!(sender::parse_uav("uav-07"), None);
        assert_eq!(sender::parse_uav("uav-"), None);
        assert_eq!(sender::parse_uav("coordinator"), None);
    }
}
