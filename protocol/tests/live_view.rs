//! The live view against a real WebSocket client: channels advertised with
//! Foxglove's schemas, a late subscriber given the current state first, then every
//! new message, byte for byte what was logged.
#![cfg(feature = "live")]

use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use protocol::log::foxglove::{self, FoxgloveMessage};
use protocol::log::{FoxgloveSink, LiveView};
use serde_json::{Value, json};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

type Socket = WebSocket<MaybeTlsStream<TcpStream>>;

fn connect(addr: SocketAddr) -> Socket {
    let mut request = format!("ws://{addr}")
        .into_client_request()
        .expect("a valid URL");
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.sdk.v1".parse().expect("a header value"),
    );
    let (socket, response) = tungstenite::connect(request).expect("the live view accepts");
    assert_eq!(
        response
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok()),
        Some("foxglove.sdk.v1")
    );
    if let MaybeTlsStream::Plain(s) = socket.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(10)))
            .expect("a timeout");
    }
    socket
}

/// Reads text messages until one with `op`.
fn until_op(socket: &mut Socket, op: &str) -> Value {
    loop {
        match socket.read().expect("the server keeps talking") {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).expect("JSON");
                if v["op"] == op {
                    return v;
                }
            }
            _ => continue,
        }
    }
}

/// The next message-data frame: (subscription id, log time, payload).
fn next_data(socket: &mut Socket) -> (u32, u64, Vec<u8>) {
    loop {
        if let Message::Binary(b) = socket.read().expect("a message") {
            assert!(b.len() >= 13 && b[0] == 0x01, "opcode {}", b[0]);
            let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
            let time = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
            return (sub, time, b[13..].to_vec());
        }
    }
}

fn message(topic: &'static str, schema: foxglove::FoxgloveSchema, json: Value) -> FoxgloveMessage {
    FoxgloveMessage {
        topic,
        schema,
        json,
    }
}

#[test]
fn a_late_client_gets_the_current_state_then_every_new_message() {
    let live = LiveView::start("127.0.0.1:0".parse().expect("an address")).expect("it starts");
    // Before anyone connects: two grids (only the latest is state) and two routes
    // of different UAVs (both are).
    let grid = |v: u64| json!({ "frame_id": foxglove::FRAME, "version": v });
    live.log(&message(foxglove::TOPIC_FIELD, foxglove::GRID, grid(1)), 10);
    live.log(&message(foxglove::TOPIC_FIELD, foxglove::GRID, grid(2)), 20);
    let route = |id: &str| json!({ "deletions": [], "entities": [{ "id": id }] });
    live.log(
        &message(
            foxglove::TOPIC_ROUTES,
            foxglove::SCENE_UPDATE,
            route("route/0"),
        ),
        30,
    );
    live.log(
        &message(
            foxglove::TOPIC_ROUTES,
            foxglove::SCENE_UPDATE,
            route("route/1"),
        ),
        40,
    );

    let mut socket = connect(live.addr());
    let info = until_op(&mut socket, "serverInfo");
    assert_eq!(info["name"], "agrifleet");
    let advertised = until_op(&mut socket, "advertise");
    let channels = advertised["channels"].as_array().expect("channels");
    let topics: Vec<&str> = channels
        .iter()
        .filter_map(|c| c["topic"].as_str())
        .collect();
    for (topic, schema) in foxglove::CHANNELS {
        let c = channels
            .iter()
            .find(|c| c["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic} not advertised: {topics:?}"));
        assert_eq!(c["encoding"], "json");
        assert_eq!(c["schemaName"], schema.name);
        assert_eq!(c["schemaEncoding"], "jsonschema");
        assert_eq!(
            c["schema"], schema.text,
            "{topic} advertises the embedded schema"
        );
    }
    let id = |topic: &str| {
        channels
            .iter()
            .find(|c| c["topic"] == topic)
            .and_then(|c| c["id"].as_u64())
            .expect("an id")
    };
    socket
        .send(Message::text(
            json!({ "op": "subscribe", "subscriptions": [
                { "id": 7, "channelId": id(foxglove::TOPIC_FIELD) },
                { "id": 8, "channelId": id(foxglove::TOPIC_ROUTES) },
            ]})
            .to_string(),
        ))
        .expect("subscribe");

    // The state: the latest grid, both routes, at their log times.
    let mut state = Vec::new();
    for _ in 0..3 {
        let (sub, time, payload) = next_data(&mut socket);
        let v: Value = serde_json::from_slice(&payload).expect("JSON");
        state.push((sub, time, v));
    }
    state.sort_by_key(|s| s.1);
    assert_eq!(state[0], (7, 20, grid(2)));
    assert_eq!(state[1], (8, 30, route("route/0")));
    assert_eq!(state[2], (8, 40, route("route/1")));

    // Then what is logged from now on, byte for byte.
    let update = grid(3);
    live.log(
        &message(foxglove::TOPIC_FIELD, foxglove::GRID, update.clone()),
        50,
    );
    let (sub, time, payload) = next_data(&mut socket);
    assert_eq!((sub, time), (7, 50));
    assert_eq!(payload, serde_json::to_vec(&update).expect("JSON"));
}

#[test]
fn a_taken_port_is_a_clear_error() {
    let first = LiveView::start("127.0.0.1:0".parse().expect("an address")).expect("it starts");
    let err = LiveView::start(first.addr()).expect_err("the port is taken");
    let text = err.to_string();
    assert!(
        text.starts_with(&format!("live view on {}", first.addr())),
        "{text}"
    );
}
