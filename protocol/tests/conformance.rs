//! Transport conformance suite, written once against the `Transport` trait and run
//! on every backend: real zenoh sessions over loopback TCP, real iceoryx2 services in
//! shared memory, and the in-process hub.
//!
//! Each test uses its own fleet id and iceoryx2 prefix, so tests run in parallel.
//! Every wait has a timeout; no test asserts how long something took. Killed-process
//! tests re-execute this test binary with `AGRIFLEET_CONFORMANCE_CHILD` set (see
//! `child_process_entry`).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::topic::{self, FleetId, Pattern, Topic};
use protocol::transport::iceoryx2::{IceoryxOptions, IceoryxTransport};
use protocol::transport::inproc::InProcessHub;
use protocol::transport::zenoh::{ZenohOptions, ZenohTransport, free_loopback_endpoint};
use protocol::transport::{LivelinessEvent, Subscription, Transport};

const CHILD_ENV: &str = "AGRIFLEET_CONFORMANCE_CHILD";
const WAIT: Duration = Duration::from_secs(20);
/// Lease of the zenoh sessions of the liveliness tests.
const ZENOH_LEASE_MS: u64 = 1000;

/// Creates connected transports of one backend for one test.
enum Fixture {
    InProcess(InProcessHub),
    Zenoh {
        /// The router every other session connects to.
        hub: Arc<ZenohTransport>,
        endpoint: String,
    },
    Iceoryx {
        prefix: String,
    },
}

impl Fixture {
    fn new(backend: &str, test: &str) -> Fixture {
        match backend {
            "inproc" => Fixture::InProcess(InProcessHub::new()),
            "zenoh" => {
                // A port can be taken between finding and binding it: retry.
                let mut last = None;
                for _ in 0..5 {
                    let endpoint = free_loopback_endpoint().expect("free port");
                    match ZenohTransport::open(
                        &ZenohOptions::router()
                            .listen(endpoint.clone())
                            .lease_ms(ZENOH_LEASE_MS),
                    ) {
                        Ok(hub) => {
                            return Fixture::Zenoh {
                                hub: Arc::new(hub),
                                endpoint,
                            };
                        }
                        Err(e) => last = Some(e),
                    }
                }
                panic!("cannot open a zenoh router: {last:?}");
            }
            "iceoryx2" => Fixture::Iceoryx {
                prefix: format!("agft_{}_{test}_", std::process::id()),
            },
            other => panic!("unknown backend {other}"),
        }
    }

    /// A new transport endpoint connected to the others.
    fn endpoint(&self) -> Arc<dyn Transport> {
        match self {
            Fixture::InProcess(hub) => Arc::new(hub.transport()),
            Fixture::Zenoh { endpoint, .. } => Arc::new(
                ZenohTransport::open(
                    &ZenohOptions::peer()
                        .connect(endpoint.clone())
                        .lease_ms(ZENOH_LEASE_MS),
                )
                .expect("zenoh peer opens"),
            ),
            Fixture::Iceoryx { prefix } => Arc::new(
                IceoryxTransport::open(&IceoryxOptions::with_prefix(prefix.clone()))
                    .expect("iceoryx2 transport opens"),
            ),
        }
    }

    /// The hub itself, where there is one (zenoh), else a new endpoint.
    fn hub_or_endpoint(&self) -> Arc<dyn Transport> {
        match self {
            Fixture::Zenoh { hub, .. } => hub.clone(),
            _ => self.endpoint(),
        }
    }

    /// The child-process spec, for backends that cross processes.
    fn child_spec(&self) -> Option<String> {
        match self {
            Fixture::InProcess(_) => None,
            Fixture::Zenoh { endpoint, .. } => Some(format!("zenoh|{endpoint}")),
            Fixture::Iceoryx { prefix } => Some(format!("iceoryx2|{prefix}")),
        }
    }
}

fn fleet(backend: &str, test: &str) -> FleetId {
    let short = match backend {
        "inproc" => "ip",
        "zenoh" => "zn",
        _ => "ix",
    };
    FleetId::new(&format!("c{}-{short}-{test}", std::process::id() % 100_000)).expect("valid")
}

/// Publishes probes on `topic` until `sub` receives one of them: the subscription
/// is then connected to this publisher on this topic. Probes are
/// `probe:<topic>:<call>`, unique per call, which tests skip: a probe left over
/// from another publisher's sync on the same topic must not end this one, or a
/// burst could start before iceoryx2 has attached this publisher's receiver (it
/// drops what overflows a queue nobody has attached to yet).
fn sync(publisher: &dyn Transport, sub: &Subscription, topic: &Topic) {
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let probe = format!("probe:{topic}:{call}").into_bytes();
    let deadline = Instant::now() + WAIT;
    while Instant::now() < deadline {
        publisher.publish(topic, &probe).expect("probe publishes");
        let until = Instant::now() + Duration::from_millis(50);
        while let Some(d) = sub
            .recv_timeout(until.saturating_duration_since(Instant::now()))
            .expect("subscription open")
        {
            if d.payload == probe {
                return;
            }
        }
    }
    panic!(
        "subscription to {} never received a probe on {topic}",
        sub.pattern()
    );
}

fn is_probe(payload: &[u8]) -> bool {
    payload.starts_with(b"probe:")
}

/// Receives `n` non-probe payloads (or panics after WAIT).
fn receive(sub: &Subscription, n: usize) -> Vec<(String, Vec<u8>)> {
    let deadline = Instant::now() + WAIT;
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "received {} of {n} messages on {} before the timeout: {:?}",
            out.len(),
            sub.pattern(),
            out.iter()
                .map(|(t, p): &(String, Vec<u8>)| format!("{t}#{}", index_of(p)))
                .collect::<Vec<_>>()
        );
        if let Some(d) = sub
            .recv_timeout(left.min(Duration::from_millis(200)))
            .expect("open")
            && !is_probe(&d.payload)
        {
            out.push((d.topic, d.payload));
        }
    }
    out
}

/// Waits for a liveliness event on `key` satisfying `want`.
fn wait_liveliness(
    watch: &protocol::transport::LivelinessWatch,
    key: &str,
    appeared: bool,
    timeout: Duration,
) {
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "no liveliness {} of {key} within {timeout:?}",
            if appeared {
                "appearance"
            } else {
                "disappearance"
            }
        );
        match watch.recv_timeout(left).expect("watch open") {
            Some(LivelinessEvent::Appeared(k)) if appeared && k == key => return,
            Some(LivelinessEvent::Vanished(k)) if !appeared && k == key => return,
            _ => {}
        }
    }
}

fn numbered(i: u32, len: usize) -> Vec<u8> {
    let mut v = i.to_le_bytes().to_vec();
    v.resize(len.max(4), (i % 251) as u8);
    v
}

fn index_of(payload: &[u8]) -> u32 {
    u32::from_le_bytes([payload[0], payload[1], payload[2], payload[3]])
}

/// The indices of the payloads received on `t`, in arrival order.
fn indices_on(got: &[(String, Vec<u8>)], t: &Topic) -> Vec<u32> {
    got.iter()
        .filter(|(topic, _)| topic == t.as_str())
        .map(|(_, p)| index_of(p))
        .collect()
}

// ---------------------------------------------------------------------------
// The suite.

fn per_publisher_order(backend: &str) {
    let fx = Fixture::new(backend, "order");
    let fl = fleet(backend, "order");
    let sub_side = fx.hub_or_endpoint();
    let pub_side = fx.endpoint();
    let t = topic::telemetry(&fl, 1);
    let sub = sub_side.subscribe(&t.as_pattern()).expect("subscribes");
    sync(pub_side.as_ref(), &sub, &t);
    const N: u32 = 2000;
    for i in 0..N {
        pub_side.publish(&t, &numbered(i, 64)).expect("publishes");
    }
    let got = receive(&sub, N as usize);
    for (i, (topic, payload)) in got.iter().enumerate() {
        assert_eq!(topic, t.as_str());
        assert_eq!(index_of(payload), i as u32, "message {i} out of order");
        assert_eq!(payload, &numbered(i as u32, 64));
    }
}

/// A batched subscription (the recorder's) receives every message, in order per
/// publisher, on topics made after it too, through bursts longer than its queue.
fn batched_subscription(backend: &str) {
    let fx = Fixture::new(backend, "batched");
    let fl = fleet(backend, "batched");
    let sub_side = fx.hub_or_endpoint();
    let pub_side = fx.endpoint();
    let sub = sub_side
        .subscribe_batched(&topic::all(&fl), Duration::from_millis(2))
        .expect("subscribes");
    let (a, b) = (topic::telemetry(&fl, 1), topic::plan(&fl, 2));
    sync(pub_side.as_ref(), &sub, &a);
    sync(pub_side.as_ref(), &sub, &b);
    const N: u32 = 500;
    for i in 0..N {
        pub_side.publish(&a, &numbered(i, 32)).expect("publishes");
        if i % 5 == 0 {
            pub_side
                .publish(&b, &numbered(N + i, 32))
                .expect("publishes");
        }
    }
    let got = receive(&sub, (N + N / 5) as usize);
    let on = |t: &Topic| indices_on(&got, t);
    assert_eq!(on(&a), (0..N).collect::<Vec<_>>());
    assert_eq!(on(&b), (0..N).step_by(5).map(|i| N + i).collect::<Vec<_>>());
}

/// A polled subscription (read only on request, no thread, no notifications on
/// iceoryx2) receives every message, in order per publisher, on topics made after it.
fn polled_subscription(backend: &str) {
    let fx = Fixture::new(backend, "polled");
    let fl = fleet(backend, "polled");
    let sub_side = fx.hub_or_endpoint();
    let pub_side = fx.endpoint();
    let sub = sub_side
        .subscribe_polled(&topic::all_telemetry(&fl))
        .expect("subscribes");
    let (a, b) = (topic::telemetry(&fl, 1), topic::telemetry(&fl, 2));
    sync(pub_side.as_ref(), &sub, &a);
    sync(pub_side.as_ref(), &sub, &b);
    const N: u32 = 200;
    let mut got = Vec::new();
    // In rounds shorter than a subscriber queue: a polled queue is read on request.
    for round in 0..N / 10 {
        for i in round * 10..(round + 1) * 10 {
            pub_side.publish(&a, &numbered(i, 16)).expect("publishes");
            pub_side
                .publish(&b, &numbered(N + i, 16))
                .expect("publishes");
        }
        got.extend(receive(&sub, 20));
    }
    let on = |t: &Topic| indices_on(&got, t);
    assert_eq!(on(&a), (0..N).collect::<Vec<_>>());
    assert_eq!(on(&b), (N..2 * N).collect::<Vec<_>>());
    assert!(
        sub.try_recv()
            .expect("open")
            .is_none_or(|d| is_probe(&d.payload))
    );
}

fn pattern_subscription(backend: &str) {
    let fx = Fixture::new(backend, "pattern");
    let fl = fleet(backend, "pattern");
    let sub_side = fx.hub_or_endpoint();
    let pub_side = fx.endpoint();
    let telemetry = sub_side
        .subscribe(&topic::all_telemetry(&fl))
        .expect("subscribes");
    let everything = sub_side.subscribe(&topic::all(&fl)).expect("subscribes");
    let other_fleet = sub_side
        .subscribe(&topic::all(
            &FleetId::new(&format!("{fl}x")).expect("valid"),
        ))
        .expect("subscribes");
    // Topics created after the subscriptions must be discovered.
    let t1 = topic::telemetry(&fl, 1);
    let t2 = topic::telemetry(&fl, 2);
    let plan = topic::plan(&fl, 1);
    sync(pub_side.as_ref(), &telemetry, &t1);
    sync(pub_side.as_ref(), &telemetry, &t2);
    sync(pub_side.as_ref(), &everything, &plan);
    for i in 0..10 {
        pub_side.publish(&t1, &numbered(i, 8)).expect("publishes");
        pub_side
            .publish(&t2, &numbered(100 + i, 8))
            .expect("publishes");
        pub_side
            .publish(&plan, &numbered(200 + i, 8))
            .expect("publishes");
    }
    let got = receive(&telemetry, 20);
    assert!(
        got.iter()
            .all(|(t, _)| t == t1.as_str() || t == t2.as_str())
    );
    for t in [&t1, &t2] {
        let ids: Vec<u32> = got
            .iter()
            .filter(|(topic, _)| topic == t.as_str())
            .map(|(_, p)| index_of(p))
            .collect();
        assert_eq!(ids.len(), 10, "{t}");
        assert!(
            ids.windows(2).all(|w| w[0] < w[1]),
            "{t} out of order: {ids:?}"
        );
    }
    // Nothing else arrives on the telemetry pattern (plans are not telemetry).
    std::thread::sleep(Duration::from_millis(200));
    while let Some(d) = telemetry.try_recv().expect("open") {
        assert_ne!(
            d.topic,
            plan.as_str(),
            "a plan leaked into the telemetry pattern"
        );
    }
    let all = receive(&everything, 30);
    assert_eq!(all.iter().filter(|(t, _)| t == plan.as_str()).count(), 10);
    if let Some(d) = other_fleet.try_recv().expect("open") {
        panic!("another fleet's subscription received {}", d.topic);
    }
}

/// One queue for an exact topic, a wildcard and a pattern overlapping it: every
/// message once per pattern it matches, each pattern's order kept.
fn many_patterns_one_queue(backend: &str) {
    let fx = Fixture::new(backend, "mpat");
    let fl = fleet(backend, "mpat");
    let sub_side = fx.hub_or_endpoint();
    let pub_side = fx.endpoint();
    let clock = topic::clock(&fl);
    let t1 = topic::telemetry(&fl, 1);
    let t2 = topic::telemetry(&fl, 2);
    let sub = sub_side
        .subscribe_many(&[
            clock.as_pattern(),
            topic::all_telemetry(&fl),
            t2.as_pattern(),
        ])
        .expect("subscribes");
    assert!(
        sub_side.subscribe_many(&[]).is_err(),
        "no pattern, no queue"
    );
    for t in [&clock, &t1, &t2] {
        sync(pub_side.as_ref(), &sub, t);
    }
    for i in 0..10 {
        for (k, t) in [&clock, &t1, &t2].into_iter().enumerate() {
            pub_side
                .publish(t, &numbered(k as u32 * 100 + i, 8))
                .expect("publishes");
        }
    }
    // t2 matches two patterns: 10 + 10 + 2 x 10.
    let got = receive(&sub, 40);
    for (t, copies) in [(&clock, 1), (&t1, 1), (&t2, 2)] {
        let ids: Vec<u32> = got
            .iter()
            .filter(|(topic, _)| topic == t.as_str())
            .map(|(_, p)| index_of(p) % 100)
            .collect();
        assert_eq!(ids.len(), 10 * copies, "{t}: {ids:?}");
        let mut each = ids.clone();
        each.sort_unstable();
        each.dedup();
        assert_eq!(each, (0..10).collect::<Vec<_>>(), "{t}");
        // Within one pattern's copies the order is kept: the first occurrence of
        // each index comes in order.
        let mut firsts: Vec<u32> = Vec::new();
        for i in &ids {
            if !firsts.contains(i) {
                firsts.push(*i);
            }
        }
        assert_eq!(firsts, (0..10).collect::<Vec<_>>(), "{t} out of order");
    }
}

fn large_payload(backend: &str) {
    let fx = Fixture::new(backend, "large");
    let fl = fleet(backend, "large");
    let sub_side = fx.hub_or_endpoint();
    let pub_side = fx.endpoint();
    let t = topic::field_map(&fl);
    let sub = sub_side.subscribe(&t.as_pattern()).expect("subscribes");
    sync(pub_side.as_ref(), &sub, &t);
    let mut big = vec![0u8; 1 << 20];
    let mut s: u32 = 12345;
    for b in big.iter_mut() {
        s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
        *b = (s >> 16) as u8;
    }
    for i in 0..3u8 {
        big[0] = i;
        pub_side.publish(&t, &big).expect("1 MiB publishes");
    }
    let got = receive(&sub, 3);
    for (i, (_, p)) in got.iter().enumerate() {
        assert_eq!(p.len(), 1 << 20);
        assert_eq!(p[0], i as u8);
        assert_eq!(&p[1..], &big[1..], "1 MiB payload {i} differs");
    }
}

fn empty_and_odd_sized_payloads(backend: &str) {
    let fx = Fixture::new(backend, "sizes");
    let fl = fleet(backend, "sizes");
    let sub_side = fx.hub_or_endpoint();
    let pub_side = fx.endpoint();
    let t = topic::coverage(&fl);
    let sub = sub_side.subscribe(&t.as_pattern()).expect("subscribes");
    sync(pub_side.as_ref(), &sub, &t);
    // Sizes around the iceoryx2 initial slice (4096) and its power-of-two growth.
    let sizes = [0usize, 1, 7, 4095, 4096, 4097, 8193, 100_000, 3, 0];
    for (i, &n) in sizes.iter().enumerate() {
        let payload: Vec<u8> = (0..n).map(|k| (k * 7 + i) as u8).collect();
        pub_side.publish(&t, &payload).expect("publishes");
    }
    let deadline = Instant::now() + WAIT;
    let mut got = Vec::new();
    while got.len() < sizes.len() {
        assert!(
            Instant::now() < deadline,
            "received {} of {} payloads",
            got.len(),
            sizes.len()
        );
        if let Some(d) = sub.recv_timeout(Duration::from_millis(200)).expect("open")
            && !is_probe(&d.payload)
        {
            got.push(d.payload);
        }
    }
    for (i, (&n, p)) in sizes.iter().zip(&got).enumerate() {
        let expected: Vec<u8> = (0..n).map(|k| (k * 7 + i) as u8).collect();
        assert_eq!(p, &expected, "payload {i} of {n} bytes");
    }
}

fn many_publishers(backend: &str) {
    let fx = Fixture::new(backend, "many");
    let fl = fleet(backend, "many");
    let sub_side = fx.hub_or_endpoint();
    let sub = sub_side
        .subscribe(&topic::all_obstacles(&fl))
        .expect("subscribes");
    const PUBLISHERS: u32 = 6;
    const EACH: u32 = 200;
    let publishers: Vec<Arc<dyn Transport>> = (0..PUBLISHERS).map(|_| fx.endpoint()).collect();
    // Two publishers per topic: order holds per publisher, not across them.
    let topic_of = |p: u32| topic::obstacles(&fl, p / 2);
    for (p, t) in publishers.iter().enumerate() {
        sync(t.as_ref(), &sub, &topic_of(p as u32));
    }
    std::thread::scope(|scope| {
        for (p, t) in publishers.iter().enumerate() {
            let topic = topic_of(p as u32);
            scope.spawn(move || {
                for i in 0..EACH {
                    t.publish(&topic, &numbered(p as u32 * 1_000_000 + i, 32))
                        .expect("publishes");
                }
            });
        }
    });
    let got = receive(&sub, (PUBLISHERS * EACH) as usize);
    for p in 0..PUBLISHERS {
        let ids: Vec<u32> = got
            .iter()
            .map(|(_, payload)| index_of(payload))
            .filter(|i| i / 1_000_000 == p)
            .map(|i| i % 1_000_000)
            .collect();
        assert_eq!(ids, (0..EACH).collect::<Vec<_>>(), "publisher {p}");
        assert!(
            got.iter()
                .filter(|(_, payload)| index_of(payload) / 1_000_000 == p)
                .all(|(t, _)| t == topic_of(p).as_str())
        );
    }
}

fn liveliness_of_dropped_token(backend: &str) {
    let fx = Fixture::new(backend, "tokdrop");
    let fl = fleet(backend, "tokdrop");
    let watcher = fx.hub_or_endpoint();
    let other = fx.endpoint();
    let key = topic::liveliness(&fl, "uav-4").expect("valid");
    let early = other.declare_token(&key).expect("declares");
    let watch = watcher
        .watch_liveliness(&topic::all_liveliness(&fl))
        .expect("watches");
    // Tokens declared before the watch are reported too.
    wait_liveliness(&watch, key.as_str(), true, WAIT);
    let late_key = topic::liveliness(&fl, "coordinator").expect("valid");
    let late = other.declare_token(&late_key).expect("declares");
    wait_liveliness(&watch, late_key.as_str(), true, WAIT);
    drop(early);
    wait_liveliness(&watch, key.as_str(), false, WAIT);
    drop(late);
    wait_liveliness(&watch, late_key.as_str(), false, WAIT);
    // Tokens of other fleets are not reported.
    let foreign = other
        .declare_token(
            &topic::liveliness(&FleetId::new("elsewhere").expect("valid"), "uav-1").expect("valid"),
        )
        .expect("declares");
    std::thread::sleep(Duration::from_millis(300));
    while let Some(e) = watch.try_recv().expect("open") {
        assert!(
            e.key().starts_with(&format!("agrifleet/{fl}/")),
            "foreign token {e:?}"
        );
    }
    drop(foreign);
}

/// A child process declares a token, subscribes without ever reading, and is
/// killed with SIGKILL: the watch sees the token vanish, and publishing on the
/// topic the dead process subscribed to still works (its stale state does not
/// block anyone).
fn liveliness_of_killed_process(backend: &str) {
    let fx = Fixture::new(backend, "killed");
    let Some(spec) = fx.child_spec() else {
        return; // no second process on the in-process bus
    };
    let fl = fleet(backend, "killed");
    let watcher = fx.hub_or_endpoint();
    let watch = watcher
        .watch_liveliness(&topic::all_liveliness(&fl))
        .expect("watches");
    let key = topic::liveliness(&fl, "uav-9").expect("valid");
    let clock = topic::clock(&fl);
    let mut child = ChildProcess::spawn(&format!("{spec}|{key}|{clock}"));
    child.wait_ready();
    wait_liveliness(&watch, key.as_str(), true, WAIT);
    // Fill the dead-to-be subscriber's queue.
    for i in 0..64 {
        watcher
            .publish(&clock, &numbered(i, 16))
            .expect("publishes");
    }
    child.kill();
    // Detection: zenoh sees the TCP link close at once (worst case about 3/4 of
    // the lease); iceoryx2 within its poll interval. The timeout is generous.
    wait_liveliness(
        &watch,
        key.as_str(),
        false,
        Duration::from_millis(5 * ZENOH_LEASE_MS),
    );
    // The dead process's subscription must not block publishers.
    let reader = fx.endpoint();
    let sub = reader.subscribe(&clock.as_pattern()).expect("subscribes");
    sync(watcher.as_ref(), &sub, &clock);
    for i in 0..64 {
        watcher
            .publish(&clock, &numbered(1000 + i, 16))
            .expect("publishes");
    }
    let got = receive(&sub, 64);
    let ids: Vec<u32> = got.iter().map(|(_, p)| index_of(p)).collect();
    assert_eq!(ids, (1000..1064).collect::<Vec<_>>());
}

struct ChildProcess {
    child: Child,
    lines: std::sync::mpsc::Receiver<String>,
}

impl ChildProcess {
    fn spawn(spec: &str) -> ChildProcess {
        let exe = std::env::current_exe().expect("test binary path");
        let mut child = Command::new(exe)
            .args([
                "--exact",
                "child_process_entry",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD_ENV, spec)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("child starts");
        let stdout = BufReader::new(child.stdout.take().expect("piped stdout"));
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in stdout.lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        ChildProcess { child, lines }
    }

    fn wait_ready(&mut self) {
        let deadline = Instant::now() + WAIT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.trim_end().ends_with("READY") => return,
                Ok(_) => {}
                Err(e) => panic!("child not ready: {e}"),
            }
        }
    }

    fn kill(&mut self) {
        // std's kill() is SIGKILL on Unix.
        self.child.kill().expect("SIGKILL delivered");
        let _ = self.child.wait();
    }
}

impl Drop for ChildProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Entry point of the child process of the killed-process tests; a no-op in a
/// normal test run.
#[test]
fn child_process_entry() {
    let Ok(spec) = std::env::var(CHILD_ENV) else {
        return;
    };
    let parts: Vec<&str> = spec.split('|').collect();
    let [backend, where_, key, sub_topic] = parts[..] else {
        panic!("bad child spec {spec}");
    };
    let transport: Arc<dyn Transport> = match backend {
        "zenoh" => Arc::new(
            ZenohTransport::open(
                &ZenohOptions::peer()
                    .connect(where_)
                    .lease_ms(ZENOH_LEASE_MS),
            )
            .expect("child zenoh session"),
        ),
        "iceoryx2" => Arc::new(
            IceoryxTransport::open(&IceoryxOptions::with_prefix(where_)).expect("child iceoryx2"),
        ),
        other => panic!("unknown backend {other}"),
    };
    let _token = transport
        .declare_token(&Topic::parse(key).expect("valid key"))
        .expect("child token");
    let _sub = transport
        .subscribe(&Pattern::parse(sub_topic).expect("valid pattern"))
        .expect("child subscription");
    println!("READY");
    // Stay alive until killed; exit by itself if the parent never does.
    std::thread::sleep(Duration::from_secs(120));
}

macro_rules! suite {
    ($($backend:ident),*) => {
        $(mod $backend {
            #[test]
            fn per_publisher_order() {
                super::per_publisher_order(stringify!($backend));
            }
            #[test]
            fn polled_subscription() {
                super::polled_subscription(stringify!($backend));
            }
            #[test]
            fn batched_subscription() {
                super::batched_subscription(stringify!($backend));
            }
            #[test]
            fn pattern_subscription() {
                super::pattern_subscription(stringify!($backend));
            }
            #[test]
            fn large_payload() {
                super::large_payload(stringify!($backend));
            }
            #[test]
            fn empty_and_odd_sized_payloads() {
                super::empty_and_odd_sized_payloads(stringify!($backend));
            }
            #[test]
            fn many_patterns_one_queue() {
                super::many_patterns_one_queue(stringify!($backend));
            }
            #[test]
            fn many_publishers() {
                super::many_publishers(stringify!($backend));
            }
            #[test]
            fn liveliness_of_dropped_token() {
                super::liveliness_of_dropped_token(stringify!($backend));
            }
            #[test]
            fn liveliness_of_killed_process() {
                super::liveliness_of_killed_process(stringify!($backend));
            }
        })*
    };
}

suite!(inproc, zenoh, iceoryx2);
