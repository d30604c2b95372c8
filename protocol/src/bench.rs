//! Bus benchmarks as library code, for `agrifleet bench bus [--json]`.
//!
//! - **round-trip latency**: ping-pong between two transports (two zenoh sessions
//!   over loopback TCP, two iceoryx2 nodes, two in-process endpoints) on two
//!   threads; each sample is one publish-to-echo round trip;
//! - **throughput**: one publisher sends as fast as it can, one subscriber counts,
//!   nothing is dropped (blocking publishers), timed from the first publish to the
//!   last receive;
//! - **recorder throughput**: [`crate::log::LogWriter`] logging encoded telemetry,
//!   with and without the Foxglove channels.
//!
//! [`run_bus_bench`] runs them all and returns a [`BenchReport`], which prints as a
//! table ([`BenchReport::to_table`]) or JSON ([`BenchReport::to_json`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::auth::FleetKey;
use crate::codec;
use crate::error::{Error, Result};
use crate::log::{LogOptions, LogWriter};
use crate::msg::{FlightState, Region, Stamper, Telemetry};
use crate::topic::{self, FleetId, Topic};
use crate::transport::{Subscription, Transport};

/// A backend to benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum BenchBackend {
    /// In-process hub.
    #[cfg(feature = "inproc")]
    InProcess,
    /// Two zenoh sessions on loopback TCP: a router and a peer connected to it,
    /// express publishers (the transport's default: lowest latency).
    #[cfg(feature = "zenoh")]
    Zenoh,
    /// The same with batching publishers (`ZenohOptions::express = false`): higher
    /// throughput of small messages, more latency.
    #[cfg(feature = "zenoh")]
    ZenohBatched,
    /// [`BenchBackend::Zenoh`] over QUIC with mutual TLS (what `--keys` flies), each
    /// session with its identity from [`BusBenchConfig::identities`].
    #[cfg(feature = "zenoh")]
    ZenohQuicMtls,
    /// Two iceoryx2 nodes in shared memory.
    #[cfg(feature = "iceoryx2")]
    Iceoryx2,
    /// [`BenchBackend::Iceoryx2`] with every message sealed by its sender and opened
    /// by its receiver under a fleet key ([`crate::auth`]: what `--keys` adds on a
    /// link without TLS).
    #[cfg(feature = "iceoryx2")]
    Iceoryx2Sealed,
}

impl BenchBackend {
    /// Every backend compiled in.
    pub fn all() -> Vec<BenchBackend> {
        vec![
            #[cfg(feature = "zenoh")]
            BenchBackend::Zenoh,
            #[cfg(feature = "zenoh")]
            BenchBackend::ZenohBatched,
            #[cfg(feature = "iceoryx2")]
            BenchBackend::Iceoryx2,
            #[cfg(feature = "iceoryx2")]
            BenchBackend::Iceoryx2Sealed,
            #[cfg(feature = "inproc")]
            BenchBackend::InProcess,
        ]
    }

    /// Its name as printed.
    pub fn name(self) -> &'static str {
        match self {
            #[cfg(feature = "inproc")]
            BenchBackend::InProcess => "in-process",
            #[cfg(feature = "zenoh")]
            BenchBackend::Zenoh => "zenoh",
            #[cfg(feature = "zenoh")]
            BenchBackend::ZenohBatched => "zenoh-batch",
            #[cfg(feature = "zenoh")]
            BenchBackend::ZenohQuicMtls => "zenoh-quic-mtls",
            #[cfg(feature = "iceoryx2")]
            BenchBackend::Iceoryx2 => "iceoryx2",
            #[cfg(feature = "iceoryx2")]
            BenchBackend::Iceoryx2Sealed => "iceoryx2-sealed",
        }
    }

    /// The key its messages are sealed with, if it seals (a fixed one: the cost of an
    /// HMAC does not depend on the key).
    pub fn key(self) -> Option<FleetKey> {
        match self {
            #[cfg(feature = "iceoryx2")]
            BenchBackend::Iceoryx2Sealed => Some(FleetKey::from_bytes([0x5A; 32])),
            _ => None,
        }
    }

    /// Two connected transports of this backend (`tag` isolates iceoryx2 files;
    /// `identities` are the two sessions' TLS files, needed by
    /// [`BenchBackend::ZenohQuicMtls`]).
    pub fn pair(
        self,
        tag: &str,
        identities: Option<&BenchIdentities>,
    ) -> Result<(Arc<dyn Transport>, Arc<dyn Transport>)> {
        match self {
            #[cfg(feature = "inproc")]
            BenchBackend::InProcess => {
                let hub = crate::transport::inproc::InProcessHub::new();
                Ok((Arc::new(hub.transport()), Arc::new(hub.transport())))
            }
            #[cfg(feature = "zenoh")]
            BenchBackend::Zenoh | BenchBackend::ZenohBatched => {
                use crate::transport::zenoh::{
                    ZenohOptions, ZenohTransport, free_loopback_endpoint,
                };
                let express = self == BenchBackend::Zenoh;
                let endpoint = free_loopback_endpoint()?;
                let mut router = ZenohOptions::router().listen(endpoint.clone());
                router.express = express;
                let mut peer = ZenohOptions::peer().connect(endpoint);
                peer.express = express;
                let a = ZenohTransport::open(&router)?;
                let b = ZenohTransport::open(&peer)?;
                Ok((Arc::new(a), Arc::new(b)))
            }
            #[cfg(feature = "zenoh")]
            BenchBackend::ZenohQuicMtls => {
                use crate::transport::zenoh::{
                    ZenohOptions, ZenohTransport, free_loopback_endpoint,
                };
                let ids = identities.ok_or_else(|| crate::error::Error::Bench {
                    name: "bus".into(),
                    detail: "zenoh-quic-mtls needs two TLS identities".into(),
                })?;
                let endpoint = free_loopback_endpoint()?.replacen("tcp/", "quic/", 1);
                let mut router = ZenohOptions::router().listen(endpoint.clone());
                router.tls = Some(ids.router.clone());
                let mut peer = ZenohOptions::peer().connect(endpoint);
                peer.tls = Some(ids.peer.clone());
                let a = ZenohTransport::open(&router)?;
                let b = ZenohTransport::open(&peer)?;
                Ok((Arc::new(a), Arc::new(b)))
            }
            #[cfg(feature = "iceoryx2")]
            BenchBackend::Iceoryx2 | BenchBackend::Iceoryx2Sealed => {
                use crate::transport::iceoryx2::{IceoryxOptions, IceoryxTransport};
                let options = IceoryxOptions::with_prefix(format!(
                    "agrifleet_bench_{}_{tag}_",
                    std::process::id()
                ));
                let a = IceoryxTransport::open(&options)?;
                let b = IceoryxTransport::open(&options)?;
                Ok((Arc::new(a), Arc::new(b)))
            }
        }
    }
}

/// Round-trip latency figures, microseconds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LatencyStats {
    /// Backend name.
    pub backend: String,
    /// Payload size, bytes.
    pub payload_bytes: usize,
    /// Round trips measured (after warm-up).
    pub samples: usize,
    /// Median round trip, us.
    pub median_us: f64,
    /// 99th percentile, us.
    pub p99_us: f64,
    /// Fastest, us.
    pub min_us: f64,
    /// Slowest, us.
    pub max_us: f64,
}

/// Throughput figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ThroughputStats {
    /// What was measured ("zenoh", "recorder+foxglove", ...).
    pub subject: String,
    /// Payload size, bytes.
    pub payload_bytes: usize,
    /// Messages moved.
    pub messages: u64,
    /// Seconds taken.
    pub seconds: f64,
    /// Messages per second.
    pub msgs_per_s: f64,
    /// Payload MiB per second.
    pub mib_per_s: f64,
}

impl ThroughputStats {
    fn new(
        subject: impl Into<String>,
        payload_bytes: usize,
        messages: u64,
        elapsed: Duration,
    ) -> Self {
        let seconds = elapsed.as_secs_f64().max(1e-9);
        ThroughputStats {
            subject: subject.into(),
            payload_bytes,
            messages,
            seconds,
            msgs_per_s: messages as f64 / seconds,
            mib_per_s: messages as f64 * payload_bytes as f64 / seconds / (1024.0 * 1024.0),
        }
    }
}

/// What [`run_bus_bench`] measures.
#[derive(Clone, Debug, PartialEq)]
pub struct BusBenchConfig {
    /// Backends to measure.
    pub backends: Vec<BenchBackend>,
    /// Payload sizes of the latency runs, bytes.
    pub latency_sizes: Vec<usize>,
    /// Round trips per latency run (plus a tenth as warm-up).
    pub round_trips: usize,
    /// Payload sizes of the throughput runs, bytes.
    pub throughput_sizes: Vec<usize>,
    /// Payload bytes moved per throughput run (the message count follows).
    pub throughput_bytes: usize,
    /// Telemetry messages per recorder run.
    pub recorder_messages: usize,
    /// TLS identities for [`BenchBackend::ZenohQuicMtls`].
    pub identities: Option<BenchIdentities>,
}

/// The two sessions' fleet identities of a mutual-TLS bench.
#[cfg(feature = "zenoh")]
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BenchIdentities {
    /// The router's (listening) identity.
    pub router: crate::transport::zenoh::ZenohTls,
    /// The peer's (connecting) identity.
    pub peer: crate::transport::zenoh::ZenohTls,
}

/// Without zenoh there is no mutual-TLS bench.
#[cfg(not(feature = "zenoh"))]
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BenchIdentities;

impl Default for BusBenchConfig {
    fn default() -> Self {
        BusBenchConfig {
            backends: BenchBackend::all(),
            latency_sizes: vec![64, 64 * 1024],
            round_trips: 2000,
            throughput_sizes: vec![64, 64 * 1024],
            throughput_bytes: 64 << 20,
            recorder_messages: 50_000,
            identities: None,
        }
    }
}

impl BusBenchConfig {
    /// A small configuration that finishes in a few seconds (tests, smoke runs).
    pub fn quick() -> Self {
        BusBenchConfig {
            round_trips: 200,
            throughput_bytes: 4 << 20,
            recorder_messages: 2000,
            ..Self::default()
        }
    }
}

/// All results of one bench run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchReport {
    /// Round-trip latency per backend and size.
    pub latency: Vec<LatencyStats>,
    /// Bus throughput per backend and size.
    pub throughput: Vec<ThroughputStats>,
    /// Recorder throughput.
    pub recorder: Vec<ThroughputStats>,
    /// How it was measured, for the docs that quote it.
    pub notes: Vec<String>,
}

impl BenchReport {
    /// The report as JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// The report as plain-text tables.
    pub fn to_table(&self) -> String {
        let mut s = String::new();
        s.push_str("bus round-trip latency (ping-pong, two transports on two threads)\n");
        s.push_str(&format!(
            "{:<16} {:>10} {:>8} {:>11} {:>10} {:>10} {:>10}\n",
            "backend", "payload", "samples", "median_us", "p99_us", "min_us", "max_us"
        ));
        for l in &self.latency {
            s.push_str(&format!(
                "{:<16} {:>10} {:>8} {:>11.1} {:>10.1} {:>10.1} {:>10.1}\n",
                l.backend,
                human_bytes(l.payload_bytes),
                l.samples,
                l.median_us,
                l.p99_us,
                l.min_us,
                l.max_us
            ));
        }
        for (title, rows) in [
            (
                "bus throughput (one publisher, one subscriber, lossless)",
                &self.throughput,
            ),
            (
                "recorder throughput (LogWriter, zstd, encoded telemetry)",
                &self.recorder,
            ),
        ] {
            s.push('\n');
            s.push_str(title);
            s.push('\n');
            s.push_str(&format!(
                "{:<20} {:>10} {:>10} {:>12} {:>10}\n",
                "subject", "payload", "messages", "msg/s", "MiB/s"
            ));
            for t in rows.iter() {
                s.push_str(&format!(
                    "{:<20} {:>10} {:>10} {:>12.0} {:>10.1}\n",
                    t.subject,
                    human_bytes(t.payload_bytes),
                    t.messages,
                    t.msgs_per_s,
                    t.mib_per_s
                ));
            }
        }
        for n in &self.notes {
            s.push_str(&format!("\nnote: {n}"));
        }
        s.push('\n');
        s
    }
}

fn human_bytes(n: usize) -> String {
    if n >= 1 << 20 && n.is_multiple_of(1 << 20) {
        format!("{} MiB", n >> 20)
    } else if n >= 1024 && n.is_multiple_of(1024) {
        format!("{} KiB", n >> 10)
    } else {
        format!("{n} B")
    }
}

fn bench_err(name: &str, detail: impl std::fmt::Display) -> Error {
    Error::Bench {
        name: name.to_owned(),
        detail: detail.to_string(),
    }
}

fn bench_fleet(tag: &str) -> Result<FleetId> {
    FleetId::new(&format!("bench-{}-{tag}", std::process::id() % 1_000_000))
}

/// Publishes `probe` on `topic` until `sub` sees it (the path is connected).
fn connect(publisher: &dyn Transport, sub: &Subscription, topic: &Topic, name: &str) -> Result<()> {
    let probe = format!("probe:{topic}").into_bytes();
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        publisher.publish(topic, &probe)?;
        let until = Instant::now() + Duration::from_millis(50);
        while let Some(d) = sub.recv_timeout(until.saturating_duration_since(Instant::now()))? {
            if d.payload == probe {
                return Ok(());
            }
        }
    }
    Err(bench_err(name, format!("no path to {topic} within 20 s")))
}

/// Drains `sub` until it has been quiet for `quiet`.
fn drain(sub: &Subscription, quiet: Duration) -> Result<()> {
    while sub.recv_timeout(quiet)?.is_some() {}
    Ok(())
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let idx = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

/// Round-trip latency between two transports: `b` echoes what `a` sends.
pub fn latency(
    backend: &str,
    a: Arc<dyn Transport>,
    b: Arc<dyn Transport>,
    payload_bytes: usize,
    round_trips: usize,
    key: Option<&FleetKey>,
) -> Result<LatencyStats> {
    let name = format!("latency {backend} {payload_bytes} B");
    let fleet = bench_fleet(&format!("lat{payload_bytes}"))?;
    let ping = topic::planning(&fleet, "ping")?;
    let pong = topic::planning(&fleet, "pong")?;
    let pongs = a.subscribe(&pong.as_pattern())?;
    let pings = b.subscribe(&ping.as_pattern())?;
    let stop = Arc::new(AtomicBool::new(false));
    let echo_stop = stop.clone();
    let echo_b = b.clone();
    let echo_pong = pong.clone();
    let echo_key = key.cloned();
    let echo = std::thread::Builder::new()
        .name("bench-echo".into())
        .spawn(move || -> Result<()> {
            while !echo_stop.load(Ordering::SeqCst) {
                if let Some(d) = pings.recv_timeout(Duration::from_millis(50))? {
                    match &echo_key {
                        // The path probes of `connect` come back as they are.
                        Some(_) if d.payload.starts_with(b"probe:") => {
                            echo_b.publish(&echo_pong, &d.payload)?;
                        }
                        Some(k) => {
                            if let Some(m) = k.open(&d.payload) {
                                echo_b.publish(&echo_pong, &sealed(k, m))?;
                            }
                        }
                        None => echo_b.publish(&echo_pong, &d.payload)?,
                    }
                }
            }
            Ok(())
        })
        .map_err(|e| bench_err(&name, e))?;
    let result = (|| {
        connect(a.as_ref(), &pongs, &ping, &name)?;
        drain(&pongs, Duration::from_millis(100))?;
        let warmup = (round_trips / 10).max(10);
        let mut payload = vec![0xA5u8; payload_bytes.max(8)];
        let mut samples = Vec::with_capacity(round_trips);
        for i in 0..(warmup + round_trips) {
            payload[..8].copy_from_slice(&(i as u64).to_le_bytes());
            let t = Instant::now();
            match key {
                Some(k) => a.publish(&ping, &sealed(k, &payload))?,
                None => a.publish(&ping, &payload)?,
            }
            loop {
                let got = pongs.recv_timeout(Duration::from_secs(10))?;
                let body = got.as_ref().map(|d| match key {
                    Some(k) => k.open(&d.payload).unwrap_or_default(),
                    None => &d.payload[..],
                });
                match body {
                    Some(b) if b.get(..8) == payload.get(..8) => break,
                    Some(_) => continue,
                    None => return Err(bench_err(&name, format!("round trip {i} timed out"))),
                }
            }
            if i >= warmup {
                samples.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
        samples.sort_by(f64::total_cmp);
        Ok(LatencyStats {
            backend: backend.to_owned(),
            payload_bytes,
            samples: samples.len(),
            median_us: percentile(&samples, 0.5),
            p99_us: percentile(&samples, 0.99),
            min_us: samples.first().copied().unwrap_or(f64::NAN),
            max_us: samples.last().copied().unwrap_or(f64::NAN),
        })
    })();
    stop.store(true, Ordering::SeqCst);
    match echo.join() {
        Ok(Ok(())) => {}
        Ok(Err(e)) if result.is_ok() => return Err(e),
        Ok(Err(_)) => {}
        Err(_) => return Err(bench_err(&name, "echo thread panicked")),
    }
    result
}

/// Throughput from `a` to `b`: `messages` payloads of `payload_bytes`.
pub fn throughput(
    backend: &str,
    a: Arc<dyn Transport>,
    b: Arc<dyn Transport>,
    payload_bytes: usize,
    messages: u64,
    key: Option<&FleetKey>,
) -> Result<ThroughputStats> {
    let name = format!("throughput {backend} {payload_bytes} B");
    let fleet = bench_fleet(&format!("thr{payload_bytes}"))?;
    let t = topic::planning(&fleet, "blast")?;
    let sub = b.subscribe(&t.as_pattern())?;
    connect(a.as_ref(), &sub, &t, &name)?;
    drain(&sub, Duration::from_millis(100))?;
    let payload = vec![0x5Au8; payload_bytes.max(1)];
    let start = Instant::now();
    let count_key = key.cloned();
    let counter = std::thread::Builder::new()
        .name("bench-count".into())
        .spawn(move || -> Result<Duration> {
            let mut n = 0u64;
            while n < messages {
                match sub.recv_timeout(Duration::from_secs(20))? {
                    Some(d) if d.payload.starts_with(b"probe:") => {}
                    Some(d) => match &count_key {
                        Some(k) if k.open(&d.payload).is_none() => {}
                        _ => n += 1,
                    },
                    None => {
                        return Err(bench_err(
                            "throughput",
                            format!("stalled after {n} messages"),
                        ));
                    }
                }
            }
            Ok(start.elapsed())
        })
        .map_err(|e| bench_err(&name, e))?;
    for _ in 0..messages {
        match key {
            // A fresh buffer per message, as a sealing sender makes one.
            Some(k) => a.publish(&t, &sealed(k, &payload))?,
            None => a.publish(&t, &payload)?,
        }
    }
    let elapsed = counter
        .join()
        .map_err(|_| bench_err(&name, "counting thread panicked"))??;
    Ok(ThroughputStats::new(
        backend,
        payload_bytes,
        messages,
        elapsed,
    ))
}

/// `message` with its seal under `key` appended.
fn sealed(key: &FleetKey, message: &[u8]) -> Vec<u8> {
    let mut v = message.to_vec();
    key.seal(&mut v);
    v
}

/// A realistic telemetry message.
fn sample_telemetry(i: u32) -> Telemetry {
    let x = f64::from(i % 500) * 0.5;
    Telemetry {
        uav: i % 8,
        position: [x, 12.0 + f64::from(i % 7)],
        altitude_m: 3.0,
        velocity: [2.0, 0.0],
        heading_rad: 0.0,
        battery: 0.8,
        plan_version: 1,
        progress_m: x,
        covered: Region::from_cells([[i % 500, 3], [i % 500 + 1, 3]]),
        state: FlightState::Flying,
        min_clearance_m: 1.5,
        distance_m: x,
        energy_j: 10.0 * x,
        step: None,
    }
}

/// Recorder throughput: `messages` encoded telemetry messages through a
/// [`LogWriter`] into a temporary file.
pub fn recorder_throughput(messages: usize, foxglove: bool) -> Result<ThroughputStats> {
    let fleet = bench_fleet("rec")?;
    let mut stamper = Stamper::new(&fleet, "uav-0")?;
    let encoded: Vec<(Topic, Vec<u8>)> = (0..messages as u32)
        .map(|i| {
            let env = stamper.stamp(f64::from(i) * 0.1, sample_telemetry(i));
            let topic = env.topic()?;
            Ok((topic, codec::encode(&env)?))
        })
        .collect::<Result<_>>()?;
    let payload_bytes = encoded.iter().map(|(_, b)| b.len()).sum::<usize>() / messages.max(1);
    let path = std::env::temp_dir().join(format!(
        "agrifleet-bench-{}-{}.mcap",
        std::process::id(),
        if foxglove { "fox" } else { "wire" }
    ));
    let options = LogOptions {
        foxglove,
        ..LogOptions::default()
    };
    let start = Instant::now();
    let mut writer = LogWriter::create(&path, &fleet, &options)?;
    for (topic, bytes) in &encoded {
        writer.write_wire(topic.as_str(), bytes)?;
    }
    let stats = writer.finish()?;
    let elapsed = start.elapsed();
    let _ = std::fs::remove_file(&path);
    let subject = if foxglove {
        "recorder+foxglove"
    } else {
        "recorder"
    };
    Ok(ThroughputStats::new(
        subject,
        payload_bytes,
        stats.messages_logged,
        elapsed,
    ))
}

/// Runs every benchmark of `config`.
pub fn run_bus_bench(config: &BusBenchConfig) -> Result<BenchReport> {
    let mut report = BenchReport {
        latency: Vec::new(),
        throughput: Vec::new(),
        recorder: Vec::new(),
        notes: vec![
            format!(
                "{} build, {} logical CPUs; latency is the full round trip (publish, echo, receive)",
                if cfg!(debug_assertions) { "debug" } else { "release" },
                std::thread::available_parallelism().map_or(0, |n| n.get())
            ),
            "zenoh: router + peer over tcp/127.0.0.1 (zenoh-quic-mtls: quic/127.0.0.1, mutual TLS, one stream), express, CongestionControl::Block; \
             iceoryx2: two nodes, ipc_threadsafe, event-driven wake-up through the subscription thread"
                .into(),
        ],
    };
    for (i, &backend) in config.backends.iter().enumerate() {
        for &size in &config.latency_sizes {
            let (a, b) = backend.pair(&format!("l{i}{size}"), config.identities.as_ref())?;
            report.latency.push(latency(
                backend.name(),
                a,
                b,
                size,
                config.round_trips,
                backend.key().as_ref(),
            )?);
        }
        for &size in &config.throughput_sizes {
            let (a, b) = backend.pair(&format!("t{i}{size}"), config.identities.as_ref())?;
            let messages = (config.throughput_bytes / size.max(1)).clamp(1000, 1_000_000) as u64;
            report.throughput.push(throughput(
                backend.name(),
                a,
                b,
                size,
                messages,
                backend.key().as_ref(),
            )?);
        }
    }
    for foxglove in [false, true] {
        report
            .recorder
            .push(recorder_throughput(config.recorder_messages, foxglove)?);
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_formatting() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 51.0);
        assert_eq!(percentile(&v, 0.99), 99.0);
        assert_eq!(human_bytes(64), "64 B");
        assert_eq!(human_bytes(65536), "64 KiB");
        assert_eq!(human_bytes(1 << 20), "1 MiB");
    }

    #[cfg(feature = "inproc")]
    #[test]
    fn in_process_bench_runs() {
        let config = BusBenchConfig {
            backends: vec![BenchBackend::InProcess],
            latency_sizes: vec![64],
            round_trips: 50,
            throughput_sizes: vec![64],
            throughput_bytes: 64 * 1000,
            recorder_messages: 200,
            identities: None,
        };
        let report = run_bus_bench(&config).expect("bench runs");
        assert_eq!(report.latency.len(), 1);
        assert_eq!(report.latency[0].samples, 50);
        assert_eq!(report.throughput[0].messages, 1000);
        assert_eq!(report.recorder.len(), 2);
        assert!(report.to_table().contains("in-process"));
        let json: serde_json::Value = serde_json::from_str(&report.to_json()).expect("json");
        assert_eq!(json["latency"][0]["payload_bytes"], 64);
    }

    /// With a key every message is sealed and opened on the way: the round trips and
    /// the counted messages are those that opened.
    #[cfg(feature = "inproc")]
    #[test]
    fn sealed_rows_seal_and_open_every_message() {
        let key = FleetKey::from_bytes([7; 32]);
        let (a, b) = BenchBackend::InProcess.pair("s", None).expect("a pair");
        let l = latency("in-process-sealed", a, b, 64, 20, Some(&key)).expect("round trips");
        assert_eq!(l.samples, 20);
        let (a, b) = BenchBackend::InProcess.pair("t", None).expect("a pair");
        let t = throughput("in-process-sealed", a, b, 64, 1000, Some(&key)).expect("moves");
        assert_eq!(t.messages, 1000);
    }
}
