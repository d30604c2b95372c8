//! The zenoh router's access-control denials, counted and shown to the user.
//!
//! zenoh decides every message against the fleet's access control (docs/SECURITY.md)
//! in its ACL interceptor, and says so only in trace-level events of that module. This
//! layer listens to that one module at trace level, whatever the user's log filter,
//! and for each denial counts it ([`denials`], which the coordinator adds to its
//! report as `access_denied`) and logs a warning naming the identity, the message kind
//! and the key, at the 1st, 2nd, 4th, 8th, ... denial so a flood cannot fill the log.
//!
//! A denial is an event whose message says "... is unauthorized to <what> on <key>",
//! except right after "caching permissions for `<key>`" on the same thread: there
//! zenoh works out a new key's permissions for every kind of message, which refuses
//! nothing. zenoh writes one decision per subject it tries; an agrifleet connection
//! has one (its interface, certificate name and link), so one event is one refused
//! message. This reads zenoh's log text: `tests/tests/secure.rs` checks it against the
//! real router.

use std::collections::HashMap;
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{LazyLock, Mutex};
use tracing::field::{Field, Visit};
use tracing::{Event, Subscriber};
use tracing_subscriber::filter::{LevelFilter, Targets};
use tracing_subscriber::layer::{Context, Layer};

/// The module of zenoh whose events say what its access control decided.
const ACL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";

static DENIALS: LazyLock<Arc<AtomicU64>> = LazyLock::new(|| Arc::new(AtomicU64::new(0)));

/// Denials counted in this process so far (shared: it keeps counting).
pub fn denials() -> Arc<AtomicU64> {
    DENIALS.clone()
}

/// The layer and the filter it must be installed with.
pub fn layer<S>() -> impl Layer<S>
where
    S: Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
{
    AclDenials.with_filter(Targets::new().with_target(ACL_TARGET, LevelFilter::TRACE))
}

/// Counts and reports denials (see the module).
struct AclDenials;

impl<S: Subscriber> Layer<S> for AclDenials {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let mut message = Message(String::new());
        event.record(&mut message);
        let Some(decision) = Decision::parse(&message.0) else {
            return;
        };
        if let Decision::Action {
            zid,
            subject: Some(subject),
            ..
        } = &decision
        {
            remember(zid, subject);
        }
        let denial = CACHING.with_borrow_mut(|caching| match decision {
            Decision::Caching { key } => {
                *caching = Some(key.to_string());
                None
            }
            // zenoh works out a new key's permissions for every kind of message at
            // once, right after saying so on the same thread: no message is refused.
            Decision::Action {
                key, cached: false, ..
            } if caching.as_deref() == Some(key) => None,
            Decision::Action {
                denied,
                zid,
                subject,
                what,
                key,
                ..
            } => {
                *caching = None;
                denied.then(|| {
                    let subject = subject.map(str::to_string).or_else(|| subject_of(zid));
                    Denial {
                        subject: subject.as_deref(),
                        what,
                        key,
                    }
                    .to_string()
                })
            }
        });
        let Some(denial) = denial else {
            return;
        };
        let n = DENIALS.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_power_of_two() {
            tracing::warn!(
                target: "agrifleet::acl",
                "access control denied {denial} (denial {n} of this router)"
            );
        }
    }
}

/// The subject each zenoh id was last named with: cached decisions name only the id.
static SUBJECTS: LazyLock<Mutex<HashMap<String, String>>> = LazyLock::new(Default::default);

/// The most connections whose subjects are kept (a fleet has far fewer).
const MAX_SUBJECTS: usize = 4096;

fn remember(zid: &str, subject: &str) {
    let mut m = SUBJECTS.lock().unwrap_or_else(|e| e.into_inner());
    if m.get(zid).is_some_and(|s| s == subject) {
        return;
    }
    if m.len() >= MAX_SUBJECTS {
        m.clear();
    }
    m.insert(zid.to_string(), subject.to_string());
}

fn subject_of(zid: &str) -> Option<String> {
    let m = SUBJECTS.lock().unwrap_or_else(|e| e.into_inner());
    m.get(zid).cloned()
}

thread_local! {
    /// The key whose permissions zenoh is caching on this thread, if it is.
    static CACHING: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

/// An event's `message` field as text.
struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
}

/// What an event of zenoh's access control says.
#[derive(Debug, PartialEq, Eq)]
enum Decision<'a> {
    /// "ACL (ingress): caching permissions for `<key>` ...": the decisions that follow
    /// on this thread for `key` fill a cache, they refuse nothing.
    Caching {
        /// The key expression.
        key: &'a str,
    },
    /// "<zid> on <subject> is [un]authorized to <what> on <key>", or "Using cached
    /// result: <zid> is [un]authorized to <what> on <key>".
    Action {
        /// Refused.
        denied: bool,
        /// Taken from zenoh's cache of the key's permissions: a message's check.
        cached: bool,
        /// The zenoh id the decision is for.
        zid: &'a str,
        /// The connection's subject (interface, certificate name, link), when the
        /// event names it (zenoh's cached decisions do not).
        subject: Option<&'a str>,
        /// What ("Put (ingress)", ...).
        what: &'a str,
        /// On which key expression.
        key: &'a str,
    },
}

impl<'a> Decision<'a> {
    fn parse(text: &'a str) -> Option<Decision<'a>> {
        if let Some(rest) = text.split_once("caching permissions for `").map(|(_, r)| r) {
            return rest
                .split_once('`')
                .map(|(key, _)| Decision::Caching { key });
        }
        let (who, denied, rest) = match text.split_once(" is unauthorized to ") {
            Some((who, rest)) => (who, true, rest),
            None => {
                let (who, rest) = text.split_once(" is authorized to ")?;
                (who, false, rest)
            }
        };
        let (what, key) = rest.rsplit_once(" on ")?;
        let (zid, subject) = match who.strip_prefix("Using cached result: ") {
            Some(zid) => (zid, None),
            None => match who.split_once(" on ") {
                Some((zid, s)) => (zid, Some(s)),
                None => (who, None),
            },
        };
        Some(Decision::Action {
            denied,
            cached: subject.is_none() && who.starts_with("Using cached result: "),
            zid,
            subject,
            what,
            key,
        })
    }
}

/// A refused message, as the warning names it.
struct Denial<'a> {
    subject: Option<&'a str>,
    what: &'a str,
    key: &'a str,
}

impl fmt::Display for Denial<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // zenoh's subject is "Interface(lo)+CertCommonName(uav-1)+Transport(Quic)+<zid>":
        // the certificate's name says who.
        let who = self.subject.map(|s| {
            s.split_once("CertCommonName(")
                .and_then(|(_, r)| r.split_once(')'))
                .map_or(s, |(name, _)| name)
        });
        match who {
            Some(w) => write!(f, "{w}: {} on {}", self.what, self.key),
            None => write!(f, "{} on {}", self.what, self.key),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decisions_are_read_from_each_form_of_zenohs_events() {
        assert_eq!(
            Decision::parse(
                "a1 on Interface(lo)+CertCommonName(uav-1)+Transport(Quic)+a1 is unauthorized \
                 to Put (ingress) on agrifleet/f/telemetry/uav-0"
            ),
            Some(Decision::Action {
                denied: true,
                cached: false,
                zid: "a1",
                subject: Some("Interface(lo)+CertCommonName(uav-1)+Transport(Quic)+a1"),
                what: "Put (ingress)",
                key: "agrifleet/f/telemetry/uav-0"
            })
        );
        assert_eq!(
            Decision::parse(
                "Using cached result: a1 is unauthorized to Put (ingress) on agrifleet/f/plan/uav-1"
            ),
            Some(Decision::Action {
                denied: true,
                cached: true,
                zid: "a1",
                subject: None,
                what: "Put (ingress)",
                key: "agrifleet/f/plan/uav-1"
            })
        );
        assert_eq!(
            Decision::parse("a1 on S is authorized to Put (ingress) on agrifleet/f/x"),
            Some(Decision::Action {
                denied: false,
                cached: false,
                zid: "a1",
                subject: Some("S"),
                what: "Put (ingress)",
                key: "agrifleet/f/x"
            })
        );
        assert_eq!(
            Decision::parse("ACL (ingress): caching permissions for `agrifleet/f/x` ..."),
            Some(Decision::Caching {
                key: "agrifleet/f/x"
            })
        );
        assert_eq!(Decision::parse("Access control is enabled"), None);
        let d = Denial {
            subject: Some("Interface(lo)+CertCommonName(uav-1)+Transport(Quic)+a1"),
            what: "Put (ingress)",
            key: "agrifleet/f/plan/uav-1",
        };
        assert_eq!(
            d.to_string(),
            "uav-1: Put (ingress) on agrifleet/f/plan/uav-1"
        );
    }

    /// Through a real subscriber: a refused message of the ACL module counts once; an
    /// allowed one, the decisions of a permission cache and an event of another
    /// module not at all.
    #[test]
    fn the_layer_counts_refused_messages_of_the_acl_module_only() {
        use tracing_subscriber::layer::SubscriberExt;
        const ACL: &str = "zenoh::net::routing::interceptor::access_control";
        let subscriber = tracing_subscriber::registry().with(layer());
        let before = denials().load(Ordering::Relaxed);
        tracing::subscriber::with_default(subscriber, || {
            tracing::trace!(target: ACL, "ACL (ingress): caching permissions for `{}` ...", "k/a");
            for what in ["Query (ingress)", "Put (ingress)"] {
                tracing::trace!(target: ACL, "{} on {} is unauthorized to {} on {}", "z", "S", what, "k/a");
            }
            tracing::trace!(target: ACL, "Using cached result: z is unauthorized to Put (ingress) on k/a");
            tracing::trace!(target: ACL, "z on S is authorized to Put (ingress) on k/b");
            tracing::trace!(target: ACL, "z on S is unauthorized to Put (ingress) on k/c");
            tracing::trace!(target: "zenoh::net::routing", "z on S is unauthorized to Put (ingress) on k/d");
        });
        assert_eq!(denials().load(Ordering::Relaxed) - before, 2);
    }
}
