//! zenoh backend: one zenoh session per transport.
//!
//! Defaults (when no config file is given): peer mode, multicast scouting off, no
//! listening socket, so nothing leaves the machine and nothing is found by accident;
//! say where to listen and whom to connect to with [`ZenohOptions::listen`] and
//! [`ZenohOptions::connect`]. A zenoh JSON5 config file
//! ([`ZenohOptions::config_file`], for TLS, access control, ...) is loaded untouched
//! and the explicit options are applied on top of it.
//!
//! Topology note: zenoh peers do not forward for each other. When several
//! processes connect to one listening process, make that one a router
//! ([`ZenohMode::Router`]; `agrifleet up` does so with the coordinator) so that
//! agent-to-agent traffic (telemetry, obstacle reports) is routed; a plain peer
//! hub only carries traffic to and from itself.
//!
//! Publishers use `CongestionControl::Block` (a full queue blocks the publisher, it
//! never drops) and express mode (no batching: lowest latency). Liveliness uses
//! zenoh tokens: a process killed with SIGKILL is seen gone as soon as its TCP link
//! closes, a frozen one or a cut link after about 3/4 of the lease
//! ([`ZenohOptions::lease_ms`]).

use std::collections::HashMap;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::sync::mpsc::channel;
use std::sync::{Arc, Mutex};

use ::zenoh::Wait;
use ::zenoh::qos::CongestionControl;
use ::zenoh::sample::SampleKind;

use super::{
    Backend, Delivery, LivelinessEvent, LivelinessToken, LivelinessWatch, Subscription, Transport,
};
use crate::error::{Error, Result};
use crate::topic::{Pattern, Topic};

const BACKEND: &str = "zenoh";

/// The role of the zenoh session.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ZenohMode {
    /// Talks directly to the peers it is connected to.
    Peer,
    /// Talks through one router (`connect` must name it).
    Client,
    /// Routes between everything connected to it; also a full participant.
    Router,
}

impl ZenohMode {
    fn json(self) -> &'static str {
        match self {
            ZenohMode::Peer => "\"peer\"",
            ZenohMode::Client => "\"client\"",
            ZenohMode::Router => "\"router\"",
        }
    }
}

impl std::str::FromStr for ZenohMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "peer" => Ok(ZenohMode::Peer),
            "client" => Ok(ZenohMode::Client),
            "router" => Ok(ZenohMode::Router),
            other => Err(Error::InvalidOption {
                option: "zenoh mode",
                reason: format!("{other:?} is not one of peer, client, router"),
            }),
        }
    }
}

/// How to open a zenoh session. Build with [`ZenohOptions::peer`],
/// [`ZenohOptions::client`] or [`ZenohOptions::router`] and the builder methods.
#[derive(Clone, Debug, PartialEq)]
pub struct ZenohOptions {
    /// Session mode; `None` keeps the config file's (peer without a file).
    pub mode: Option<ZenohMode>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`; empty keeps the config
    /// file's (none without a file).
    pub listen: Vec<String>,
    /// Endpoints to connect to; empty keeps the config file's.
    pub connect: Vec<String>,
    /// Multicast scouting; `None` keeps the config file's (off without a file).
    pub multicast_scouting: Option<bool>,
    /// Link lease in milliseconds (`transport/link/tx/lease`): a silent peer is
    /// declared gone after about 3/4 of it. zenoh's default is 10 000.
    pub lease_ms: Option<u64>,
    /// A zenoh JSON5 config file, loaded as is before the options above.
    pub config_file: Option<PathBuf>,
    /// Publish in express mode (no batching). On by default.
    pub express: bool,
    /// How long opening keeps retrying the connect endpoints, milliseconds
    /// (`connect/timeout_ms`; -1 = forever), so a drone's agent started before the
    /// ground station waits for it instead of failing. `None` keeps zenoh's default
    /// (a client gives up at once).
    pub connect_timeout_ms: Option<i64>,
    /// Mutual TLS: every link is QUIC (`quic/...`, TLS 1.3), this process proves
    /// itself with its certificate and accepts only peers whose certificate the fleet
    /// CA signed. `None`: links as the endpoints and the config file say.
    ///
    /// QUIC rather than zenoh's `tls/` links: zenoh-link-tls 1.10 reads and writes
    /// one rustls stream from two tasks at once (zenoh issue #2557), which corrupted
    /// an agent's memory within seconds of a fleet flight here.
    pub tls: Option<ZenohTls>,
}

/// Largest message a zenoh link reassembles: the codec's limit and 64 KiB for
/// zenoh's own headers.
pub const MAX_LINK_MESSAGE_BYTES: usize = crate::codec::MAX_MESSAGE_BYTES + (64 << 10);

/// The files of one process's fleet identity (PEM), for mutual TLS.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ZenohTls {
    /// The fleet CA's certificate: peers must present a certificate it signed.
    pub root_ca: PathBuf,
    /// This process's certificate, signed by the fleet CA.
    pub certificate: PathBuf,
    /// Its private key.
    pub private_key: PathBuf,
}

impl Default for ZenohOptions {
    fn default() -> Self {
        ZenohOptions {
            mode: None,
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: None,
            lease_ms: None,
            config_file: None,
            express: true,
            connect_timeout_ms: None,
            tls: None,
        }
    }
}

impl ZenohOptions {
    /// A peer session.
    pub fn peer() -> Self {
        ZenohOptions {
            mode: Some(ZenohMode::Peer),
            ..Self::default()
        }
    }

    /// A client session; name the router with [`ZenohOptions::connect`].
    pub fn client() -> Self {
        ZenohOptions {
            mode: Some(ZenohMode::Client),
            ..Self::default()
        }
    }

    /// A router session; say where it listens with [`ZenohOptions::listen`].
    pub fn router() -> Self {
        ZenohOptions {
            mode: Some(ZenohMode::Router),
            ..Self::default()
        }
    }

    /// Adds a listen endpoint, e.g. `tcp/0.0.0.0:7447`.
    pub fn listen(mut self, endpoint: impl Into<String>) -> Self {
        self.listen.push(endpoint.into());
        self
    }

    /// Adds a connect endpoint, e.g. `tcp/192.168.1.10:7447`.
    pub fn connect(mut self, endpoint: impl Into<String>) -> Self {
        self.connect.push(endpoint.into());
        self
    }

    /// Sets the link lease in milliseconds.
    pub fn lease_ms(mut self, ms: u64) -> Self {
        self.lease_ms = Some(ms);
        self
    }

    /// Loads this zenoh JSON5 config file first.
    pub fn config_file(mut self, path: impl Into<PathBuf>) -> Self {
        self.config_file = Some(path.into());
        self
    }

    /// Turns multicast scouting on or off.
    pub fn multicast_scouting(mut self, on: bool) -> Self {
        self.multicast_scouting = Some(on);
        self
    }

    /// The zenoh config these options make: the file (if any), then the options.
    pub fn to_config(&self) -> Result<::zenoh::Config> {
        let from_file = self.config_file.is_some();
        let mut config = match &self.config_file {
            Some(path) => ::zenoh::Config::from_file(path).map_err(|e| Error::InvalidOption {
                option: "zenoh config file",
                reason: format!("{}: {e}", path.display()),
            })?,
            None => ::zenoh::Config::default(),
        };
        let mut set = |option: &'static str, key: &str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|e| Error::InvalidOption {
                    option,
                    reason: format!("{key} = {value}: {e}"),
                })
        };
        match (self.mode, from_file) {
            (Some(mode), _) => set("zenoh mode", "mode", mode.json().into())?,
            (None, false) => set("zenoh mode", "mode", ZenohMode::Peer.json().into())?,
            (None, true) => {}
        }
        match (self.multicast_scouting, from_file) {
            (Some(on), _) => set(
                "multicast scouting",
                "scouting/multicast/enabled",
                on.to_string(),
            )?,
            (None, false) => set(
                "multicast scouting",
                "scouting/multicast/enabled",
                "false".into(),
            )?,
            (None, true) => {}
        }
        // QUIC in one ordered stream: zenoh's default opens a stream per priority,
        // and control messages (liveliness, declarations) then overtake or fall
        // behind the data they belong with; the fleet relies on TCP's single order.
        let ordered = |endpoints: &[String]| -> Vec<String> {
            endpoints
                .iter()
                .map(|e| {
                    if !e.starts_with("quic/") || e.contains("multistream=") {
                        return e.clone();
                    }
                    // Metadata (`?k=v;k=v`) comes before the config (`#...`).
                    let (head, config) = e.split_at(e.find('#').unwrap_or(e.len()));
                    let sep = if head.contains('?') { ';' } else { '?' };
                    format!("{head}{sep}multistream=0{config}")
                })
                .collect()
        };
        if !self.listen.is_empty() || !from_file {
            set(
                "listen",
                "listen/endpoints",
                json_list(&ordered(&self.listen)),
            )?;
        }
        if !self.connect.is_empty() {
            set(
                "connect",
                "connect/endpoints",
                json_list(&ordered(&self.connect)),
            )?;
        }
        // A message the codec would refuse is refused by the link before it is
        // reassembled (zenoh's own default accepts 1 GiB into its buffers); the
        // margin is for zenoh's headers around a payload at the codec's limit.
        set(
            "max message size",
            "transport/link/rx/max_message_size",
            MAX_LINK_MESSAGE_BYTES.to_string(),
        )?;
        if let Some(ms) = self.connect_timeout_ms {
            set("connect timeout", "connect/timeout_ms", ms.to_string())?;
        }
        if let Some(ms) = self.lease_ms {
            if ms == 0 {
                return Err(Error::InvalidOption {
                    option: "lease",
                    reason: "a lease of 0 ms would declare every peer dead at once".into(),
                });
            }
            set("lease", "transport/link/tx/lease", ms.to_string())?;
        }
        if let Some(tls) = &self.tls {
            if let Some(plain) = self
                .listen
                .iter()
                .chain(&self.connect)
                .find(|e| !e.starts_with("quic/"))
            {
                return Err(Error::InvalidOption {
                    option: "endpoint",
                    reason: format!(
                        "with fleet keys every link is QUIC with mutual TLS: write quic/HOST:PORT, not {plain}"
                    ),
                });
            }
            let path =
                |p: &Path| serde_json::to_string(&p.display().to_string()).unwrap_or_default();
            let tls_keys = [
                ("root_ca_certificate", path(&tls.root_ca)),
                ("listen_certificate", path(&tls.certificate)),
                ("listen_private_key", path(&tls.private_key)),
                ("connect_certificate", path(&tls.certificate)),
                ("connect_private_key", path(&tls.private_key)),
                ("enable_mtls", "true".into()),
                ("verify_name_on_connect", "true".into()),
                ("close_link_on_expiration", "true".into()),
            ];
            for (key, value) in tls_keys {
                set("tls", &format!("transport/link/tls/{key}"), value)?;
            }
            // No plain link at all, whatever a config file says.
            set("tls", "transport/link/protocols", r#"["quic"]"#.into())?;
        }
        if self.mode == Some(ZenohMode::Client) && self.connect.is_empty() && !from_file {
            return Err(Error::InvalidOption {
                option: "connect",
                reason:
                    "a zenoh client needs a router to connect to (e.g. --connect tcp/HOST:7447)"
                        .into(),
            });
        }
        Ok(config)
    }
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

/// A free TCP endpoint on loopback, `tcp/127.0.0.1:<port>`, for tests and benches
/// that need a listener. The port is free when returned; another process could
/// take it before zenoh binds it, which is unlikely but possible.
pub fn free_loopback_endpoint() -> Result<String> {
    let listener = TcpListener::bind("127.0.0.1:0")
        .map_err(|e| Error::transport(BACKEND, "find a free loopback port", e))?;
    let port = listener
        .local_addr()
        .map_err(|e| Error::transport(BACKEND, "find a free loopback port", e))?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

type Publisher = ::zenoh::pubsub::Publisher<'static>;

/// A transport over one zenoh session.
pub struct ZenohTransport {
    session: ::zenoh::Session,
    publishers: Mutex<HashMap<String, Arc<Publisher>>>,
    express: bool,
}

impl std::fmt::Debug for ZenohTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohTransport")
            .field("zid", &self.session.zid().to_string())
            .finish_non_exhaustive()
    }
}

impl ZenohTransport {
    /// Opens a session with these options.
    pub fn open(options: &ZenohOptions) -> Result<Self> {
        let config = options.to_config()?;
        let session = ::zenoh::open(config).wait().map_err(|e| {
            Error::transport(
                BACKEND,
                format!(
                    "open a session (listen {:?}, connect {:?})",
                    options.listen, options.connect
                ),
                e,
            )
        })?;
        Ok(ZenohTransport {
            session,
            publishers: Mutex::new(HashMap::new()),
            express: options.express,
        })
    }

    /// The underlying session, for what the trait does not cover.
    pub fn session(&self) -> &::zenoh::Session {
        &self.session
    }

    fn publisher(&self, topic: &Topic) -> Result<Arc<Publisher>> {
        let mut map = self.publishers.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = map.get(topic.as_str()) {
            return Ok(p.clone());
        }
        let p = self
            .session
            .declare_publisher(topic.as_str().to_owned())
            .congestion_control(CongestionControl::Block)
            .express(self.express)
            .wait()
            .map_err(|e| Error::transport(BACKEND, format!("declare a publisher on {topic}"), e))?;
        let p = Arc::new(p);
        map.insert(topic.as_str().to_owned(), p.clone());
        Ok(p)
    }
}

impl Transport for ZenohTransport {
    fn backend(&self) -> Backend {
        Backend::Zenoh
    }

    fn publish(&self, topic: &Topic, payload: &[u8]) -> Result<()> {
        let publisher = self.publisher(topic)?;
        publisher
            .put(payload.to_vec())
            .wait()
            .map_err(|e| Error::transport(BACKEND, format!("publish on {topic}"), e))
    }

    fn subscribe(&self, pattern: &Pattern) -> Result<Subscription> {
        self.subscribe_many(std::slice::from_ref(pattern))
    }

    /// One zenoh subscriber per pattern, all calling back into one queue: no
    /// forwarding threads.
    fn subscribe_many(&self, patterns: &[Pattern]) -> Result<Subscription> {
        let first = super::first_pattern(patterns)?;
        let (tx, rx) = channel();
        let mut subscribers = Vec::with_capacity(patterns.len());
        for pattern in patterns {
            let tx = tx.clone();
            let subscriber = self
                .session
                .declare_subscriber(pattern.as_str().to_owned())
                .callback(move |sample| {
                    // A send fails only once the Subscription is dropped; nothing to do then.
                    let _ = tx.send(Delivery {
                        topic: sample.key_expr().as_str().to_owned(),
                        payload: sample.payload().to_bytes().into_owned(),
                    });
                })
                .wait()
                .map_err(|e| Error::transport(BACKEND, format!("subscribe to {pattern}"), e))?;
            subscribers.push(subscriber);
        }
        Ok(Subscription::new(first, rx, Box::new(subscribers)))
    }

    fn declare_token(&self, key: &Topic) -> Result<LivelinessToken> {
        let token = self
            .session
            .liveliness()
            .declare_token(key.as_str().to_owned())
            .wait()
            .map_err(|e| Error::transport(BACKEND, format!("declare liveliness token {key}"), e))?;
        Ok(LivelinessToken::new(key.clone(), Box::new(token)))
    }

    fn watch_liveliness(&self, pattern: &Pattern) -> Result<LivelinessWatch> {
        let (tx, rx) = channel();
        let subscriber = self
            .session
            .liveliness()
            .declare_subscriber(pattern.as_str().to_owned())
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_owned();
                let _ = tx.send(match sample.kind() {
                    SampleKind::Put => LivelinessEvent::Appeared(key),
                    SampleKind::Delete => LivelinessEvent::Vanished(key),
                });
            })
            .wait()
            .map_err(|e| Error::transport(BACKEND, format!("watch liveliness of {pattern}"), e))?;
        Ok(LivelinessWatch::new(
            pattern.clone(),
            rx,
            Box::new(subscriber),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_make_the_documented_config() {
        let c = ZenohOptions::peer()
            .listen("tcp/127.0.0.1:7447")
            .lease_ms(1500)
            .to_config()
            .expect("valid");
        assert_eq!(c.get_json("mode").expect("mode"), "\"peer\"");
        assert_eq!(
            c.get_json("scouting/multicast/enabled").expect("scouting"),
            "false"
        );
        assert!(
            c.get_json("listen/endpoints")
                .expect("listen")
                .contains("127.0.0.1:7447")
        );
        assert_eq!(
            c.get_json("transport/link/tx/lease").expect("lease"),
            "1500"
        );
        assert!(ZenohOptions::client().to_config().is_err());
        assert!(ZenohOptions::peer().lease_ms(0).to_config().is_err());
    }

    #[test]
    fn config_file_is_loaded_and_options_override_it() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("zenoh.json5");
        std::fs::write(
            &path,
            r#"{ mode: "client", connect: { endpoints: ["tcp/10.0.0.1:7447"] },
                 scouting: { multicast: { enabled: false } } }"#,
        )
        .expect("write");
        let c = ZenohOptions::default()
            .config_file(&path)
            .to_config()
            .expect("valid file");
        assert_eq!(c.get_json("mode").expect("mode"), "\"client\"");
        assert!(
            c.get_json("connect/endpoints")
                .expect("connect")
                .contains("10.0.0.1")
        );
        let c = ZenohOptions::peer()
            .config_file(&path)
            .connect("tcp/127.0.0.1:9")
            .to_config()
            .expect("valid file");
        assert_eq!(c.get_json("mode").expect("mode"), "\"peer\"");
        assert!(
            c.get_json("connect/endpoints")
                .expect("connect")
                .contains("127.0.0.1:9")
        );
        let e = ZenohOptions::default()
            .config_file(dir.path().join("missing.json5"))
            .to_config()
            .expect_err("missing file");
        assert!(e.to_string().contains("missing.json5"), "{e}");
    }

    #[test]
    fn fleet_keys_make_every_link_quic_with_mutual_tls_in_one_stream() {
        let tls = ZenohTls {
            root_ca: "/k/ca.crt".into(),
            certificate: "/k/uav-1.crt".into(),
            private_key: "/k/uav-1.key".into(),
        };
        let mut o = ZenohOptions::peer();
        o.listen = vec!["quic/0.0.0.0:7447".into()];
        o.connect = vec!["quic/10.0.0.1:7447?iface=eth0#rx_buffer_size=65535".into()];
        o.tls = Some(tls.clone());
        let c = o.to_config().expect("valid");
        assert_eq!(
            c.get_json("listen/endpoints").expect("listen"),
            r#"["quic/0.0.0.0:7447?multistream=0"]"#
        );
        assert_eq!(
            c.get_json("connect/endpoints").expect("connect"),
            r#"["quic/10.0.0.1:7447?iface=eth0;multistream=0#rx_buffer_size=65535"]"#
        );
        assert_eq!(
            c.get_json("transport/link/tls/enable_mtls").expect("mtls"),
            "true"
        );
        assert_eq!(
            c.get_json("transport/link/tls/connect_certificate")
                .expect("cert"),
            "\"/k/uav-1.crt\""
        );
        assert_eq!(
            c.get_json("transport/link/protocols").expect("protocols"),
            r#"["quic"]"#
        );
        assert_eq!(
            c.get_json("transport/link/rx/max_message_size")
                .expect("max message size"),
            MAX_LINK_MESSAGE_BYTES.to_string()
        );

        let mut plain = ZenohOptions::peer();
        plain.connect = vec!["tcp/10.0.0.1:7447".into()];
        plain.tls = Some(tls);
        let e = plain.to_config().expect_err("a plain link with keys");
        assert!(e.to_string().contains("write quic/HOST:PORT"), "{e}");
    }
}
