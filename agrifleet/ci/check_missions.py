#!/usr/bin/env python3
"""Reads agrifleet's mission files back with outside tools and checks them against the plan.

    check_missions.py PLAN_JSON --qgc DIR --waypoints DIR [--schema FILE] [--tolerance-m 0.1]

- every `uav-<id>.plan` in the QGC folder validates against the JSON schema of
  QGroundControl's plan format (agrifleet/ci/qgc_plan.schema.json);
- every `uav-<id>.waypoints` loads with pymavlink's `mavwp.MAVWPLoader`;
- in both, the mission is: take off at the route's first critical node, one waypoint per
  later critical node in order, land at the last; coordinates converted back to the field
  frame (geographiclib's geodesics, the plan file's geo reference) are within the
  tolerance of the route's critical nodes in plan.json, at the plan's altitude.
"""

import argparse
import json
import math
import pathlib
import sys

import jsonschema
from geographiclib.geodesic import Geodesic
from pymavlink import mavwp

NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 16, 21, 22, 178


def to_field(geo, lat, lon):
    """WGS84 -> field metres: azimuthal equidistant about the geo reference's centre."""
    g = Geodesic.WGS84.Inverse(geo["origin_lat_deg"], geo["origin_lon_deg"], lat, lon)
    d, az = g["s12"], math.radians(g["azi1"])
    return d * math.sin(az) - geo["east_m"], d * math.cos(az) - geo["north_m"]


def check_items(name, items, nodes, geo, altitude, tol):
    """items: (command, lat, lon, alt) in mission order (home excluded)."""
    commands = [c for c, *_ in items]
    expected = [NAV_TAKEOFF, DO_CHANGE_SPEED] + [NAV_WAYPOINT] * (len(nodes) - 1) + [NAV_LAND]
    if commands != expected:
        sys.exit(f"{name}: commands {commands[:8]}... do not follow the route's {len(nodes)} critical nodes")
    positioned = [it for it in items if it[0] != DO_CHANGE_SPEED]
    targets = [nodes[0]] + nodes[1:] + [nodes[-1]]
    worst = 0.0
    for i, ((_, lat, lon, alt), want) in enumerate(zip(positioned, targets)):
        x, y = to_field(geo, lat, lon)
        err = math.hypot(x - want[0], y - want[1])
        worst = max(worst, err)
        if err > tol:
            sys.exit(f"{name}: item {i} at ({x:.3f}, {y:.3f}) m is {err:.3f} m from node {want}")
        if abs(alt - altitude) > 1e-3:
            sys.exit(f"{name}: item {i} altitude {alt} m, the fleet flies at {altitude} m")
    return worst


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("plan")
    ap.add_argument("--qgc", required=True)
    ap.add_argument("--waypoints", required=True)
    ap.add_argument("--schema", default=str(pathlib.Path(__file__).with_name("qgc_plan.schema.json")))
    ap.add_argument("--tolerance-m", type=float, default=0.1)
    a = ap.parse_args()

    plan = json.load(open(a.plan))
    geo = plan["geo"]
    if geo is None:
        sys.exit(f"{a.plan}: no geo reference")
    schema = json.load(open(a.schema))
    validator = jsonschema.Draft202012Validator(schema)
    worst = 0.0
    for uav in plan["uavs"]:
        nodes = uav["critical_nodes"]
        qgc = pathlib.Path(a.qgc) / f"uav-{uav['uav']}.plan"
        doc = json.load(open(qgc))
        errors = sorted(validator.iter_errors(doc), key=lambda e: list(e.path))
        if errors:
            e = errors[0]
            sys.exit(f"{qgc}: not a QGC plan: {'/'.join(map(str, e.path))}: {e.message}")
        items = [(it["command"], it["params"][4], it["params"][5], it["params"][6])
                 for it in doc["mission"]["items"]]
        worst = max(worst, check_items(str(qgc), items, nodes, geo, plan["altitude_m"], a.tolerance_m))

        wpl = pathlib.Path(a.waypoints) / f"uav-{uav['uav']}.waypoints"
        loader = mavwp.MAVWPLoader()
        n = loader.load(str(wpl))
        if n != len(items) + 1:
            sys.exit(f"{wpl}: pymavlink loaded {n} items, the .plan has {len(items)} + home")
        home = loader.wp(0)
        hx, hy = to_field(geo, home.x, home.y)
        if math.hypot(hx - nodes[0][0], hy - nodes[0][1]) > a.tolerance_m:
            sys.exit(f"{wpl}: home ({hx:.3f}, {hy:.3f}) m is not the start {nodes[0]}")
        w_items = [(loader.wp(i).command, loader.wp(i).x, loader.wp(i).y, loader.wp(i).z)
                   for i in range(1, n)]
        worst = max(worst, check_items(str(wpl), w_items, nodes, geo, plan["altitude_m"], a.tolerance_m))
        print(f"uav-{uav['uav']}: {len(nodes)} critical nodes; .plan valid, {n} waypoint-file items")
    print(f"missions match the routes: worst {worst * 1000:.2f} mm (tolerance {a.tolerance_m} m)")


if __name__ == "__main__":
    main()
