#!/usr/bin/env python3
"""A Foxglove WebSocket client for agrifleet's live view (`agrifleet up --live ADDR`).

Usage:
    python3 protocol/ci/check_live.py ws://127.0.0.1:8765 --schemas SCHEMA_DIR
        [--connect-timeout S] [--seconds S] [--min-poses N]

Needs: pip install websockets jsonschema; SCHEMA_DIR written by
protocol/ci/export_foxglove_schemas.js from npm @foxglove/schemas.

Connects with Foxglove's WebSocket subprotocol (`foxglove.sdk.v1`) (retrying until the server is
up or the connect timeout passes), reads serverInfo and the advertised channels,
subscribes to the UAV poses and the field grid (and the routes), then for the given
time validates every received message against Foxglove's published schema of its
channel. Passes when it received a field grid and at least N pose messages, all
valid, and the advertised schemas equal the published ones. Exits 1 otherwise.
"""

import argparse
import asyncio
import base64
import json
import os
import struct
import sys
import time

try:
    import jsonschema
    import websockets
except ImportError:  # pragma: no cover - environment problem, say what to install
    sys.exit("check_live.py needs: pip install websockets jsonschema")

# The foxglove crate's server speaks `foxglove.sdk.v1` (inline schemas), the
# successor of `foxglove.websocket.v1`; the Foxglove app speaks both.
# Same folder: Foxglove's published schemas, read as check_foxglove.py reads them.
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from check_foxglove import load_schemas  # noqa: E402

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
WANTED = {"/foxglove/uav_poses", "/foxglove/field", "/foxglove/routes"}
MESSAGE_DATA = 0x01


async def connect(url, timeout):
    deadline = time.monotonic() + timeout
    while True:
        try:
            return await websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None)
        except (OSError, websockets.exceptions.InvalidHandshake) as e:
            if time.monotonic() > deadline:
                sys.exit(f"no live view at {url} within {timeout} s: {e}")
            await asyncio.sleep(0.2)


async def run(args):
    published = load_schemas(args.schemas)
    validators = {}
    for name, schema in published.items():
        cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
        validators[name] = cls(schema)

    ws = await connect(args.url, args.connect_timeout)
    if ws.subprotocol not in SUBPROTOCOLS:
        sys.exit(f"server chose subprotocol {ws.subprotocol!r}, not one of {SUBPROTOCOLS}")
    failures = []
    channels = {}  # channel id -> (topic, schema name)
    subs = {}  # subscription id -> channel id
    counts = {}
    server_name = None
    deadline = None
    next_sub = 1
    try:
        while deadline is None or time.monotonic() < deadline:
            timeout = 30 if deadline is None else max(0.01, deadline - time.monotonic())
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout)
            except asyncio.TimeoutError:
                if deadline is None:
                    sys.exit("nothing advertised within 30 s")
                break
            except websockets.exceptions.ConnectionClosed:
                break  # the flight ended and the server closed
            if isinstance(frame, str):
                msg = json.loads(frame)
                op = msg.get("op")
                if op == "serverInfo":
                    server_name = msg.get("name")
                elif op == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = (ch["topic"], ch["schemaName"])
                        if ch.get("schemaEncoding") != "jsonschema" or ch.get("encoding") != "json":
                            failures.append(f"{ch['topic']}: encoding {ch.get('encoding')}/{ch.get('schemaEncoding')}")
                        if ch["schemaName"] not in published:
                            failures.append(f"{ch['topic']}: schema {ch['schemaName']} is not a Foxglove schema")
                        elif json.loads(ch["schema"]) != published[ch["schemaName"]]:
                            failures.append(f"{ch['topic']}: advertised {ch['schemaName']} differs from the published one")
                        if ch["topic"] in WANTED:
                            subs[next_sub] = ch["id"]
                            new.append({"id": next_sub, "channelId": ch["id"]})
                            next_sub += 1
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                        if deadline is None:
                            deadline = time.monotonic() + args.seconds
                elif op == "status" and msg.get("level", 0) >= 2:
                    failures.append(f"server error status: {msg.get('message')}")
                continue
            if not frame or frame[0] != MESSAGE_DATA:
                continue
            sub_id, _log_time = struct.unpack_from("<IQ", frame, 1)
            payload = frame[13:]
            if sub_id not in subs:
                failures.append(f"message for unknown subscription {sub_id}")
                continue
            topic, schema_name = channels[subs[sub_id]]
            counts[topic] = counts.get(topic, 0) + 1
            try:
                value = json.loads(payload)
            except ValueError as e:
                failures.append(f"{topic}: not JSON: {e}")
                continue
            errors = sorted(validators[schema_name].iter_errors(value), key=lambda e: list(e.path))
            for e in errors[:3]:
                failures.append(f"{topic}: {'/'.join(map(str, e.path))}: {e.message}")
            if schema_name == "foxglove.Grid" and not errors:
                data = base64.b64decode(value["data"], validate=True)
                if len(data) % value["row_stride"] != 0:
                    failures.append(f"{topic}: {len(data)} bytes do not fill rows of {value['row_stride']}")
    finally:
        await ws.close()

    if counts.get("/foxglove/field", 0) == 0:
        failures.append("no field grid received")
    if counts.get("/foxglove/uav_poses", 0) < args.min_poses:
        failures.append(f"{counts.get('/foxglove/uav_poses', 0)} pose messages, fewer than {args.min_poses}")
    print(f"live view {args.url} ({server_name}, {ws.subprotocol}): advertised "
          + ", ".join(sorted(t for t, _ in channels.values())))
    print("received and validated: " + ", ".join(f"{t} {n}" for t, n in sorted(counts.items())))
    for f in failures[:30]:
        print(f"FAIL: {f}")
    print("OK" if not failures else f"{len(failures)} check(s) failed")
    return 1 if failures else 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("url")
    ap.add_argument("--schemas", required=True)
    ap.add_argument("--connect-timeout", type=float, default=60)
    ap.add_argument("--seconds", type=float, default=5)
    ap.add_argument("--min-poses", type=int, default=10)
    sys.exit(asyncio.run(run(ap.parse_args())))


if __name__ == "__main__":
    main()
