#!/usr/bin/env python3
"""Detection and recovery times of a drone's link cut between network namespaces.

usage: scripts/link-cut-timing.py BIN [TRIALS] [FAULT...]      (as root, with iproute2)

Each trial builds a ground-station namespace and three drone namespaces joined by veth
pairs on 10.77.<i>.0/24 (as tests/tests/multi_machine.rs does): the shipped orchard's
coordinator in the ground station (zenoh router, lease 1000 ms, time factor 20) and
one agent per drone (client, default 10 s failsafe). Once every agent has joined and
3 s more, the ground station's end of uav-1's link goes down, and up again after
CUT: 1.5 s (past the lease, within the coordinator's 2 s rejoin grace: the fleet
waits for it) or CUT_LONG: 4 s (past the grace: uav-1 is given up and re-admitted
once it is back). Per trial: detection (cut -> "liveliness vanished" in the
coordinator's log), recovery (heal -> "agent back", or -> "re-admitted"), every
process's status, the mission's outcome and coverage.
Prints one line per trial and a median / max summary. Deletes its namespaces.
"""
import os
import subprocess
import sys
import tempfile
import time

from timing_log import READMITTED, first_after, outcome, spread

BIN = os.path.abspath(sys.argv[1])
TRIALS = int(sys.argv[2]) if len(sys.argv) > 2 else 10
FAULTS = sys.argv[3:] or ["CUT", "CUT_LONG"]
DRONES = 3


def ip(*args):
    subprocess.run(["ip", *args], check=True, capture_output=True)


def make_hosts(tag):
    ground = f"lc{tag}g"
    names = [ground]
    ip("netns", "add", ground)
    ip("-n", ground, "link", "set", "lo", "up")
    for i in range(1, DRONES + 1):
        ns = f"lc{tag}d{i}"
        ip("netns", "add", ns)
        names.append(ns)
        g, d = f"lc{tag}g{i}", f"lc{tag}d{i}"
        ip("link", "add", g, "type", "veth", "peer", "name", d)
        ip("link", "set", g, "netns", ground)
        ip("link", "set", d, "netns", ns)
        ip("-n", ground, "addr", "add", f"10.77.{i}.1/24", "dev", g)
        ip("-n", ns, "addr", "add", f"10.77.{i}.2/24", "dev", d)
        ip("-n", ground, "link", "set", g, "up")
        ip("-n", ns, "link", "set", d, "up")
        ip("-n", ns, "link", "set", "lo", "up")
    return names


def trial(fault, n, dirname):
    tag = f"{os.getpid() % 1000}{n}"
    names = make_hosts(tag)
    procs = []
    try:
        fleet = f"lc-{tag}"
        logs = {}

        def log(name):
            logs[name] = os.path.join(dirname, f"{name}-{fault}-{n}.log")
            return open(logs[name], "w")

        report = os.path.join(dirname, f"report-{fault}-{n}.json")
        common = ["--fleet", fleet, "--transport", "zenoh", "--lease-ms", "1000"]
        coord = subprocess.Popen(
            ["ip", "netns", "exec", names[0], BIN, "coordinator", "--scenario",
             "02_small_orchard", *common, "--mode", "router", "--listen", "tcp/0.0.0.0:7447",
             "--time-factor", "20", "--report", report],
            stdout=subprocess.DEVNULL, stderr=log("coordinator"), cwd=dirname)
        procs.append(coord)
        agents = [subprocess.Popen(
            ["ip", "netns", "exec", names[i], BIN, "agent", "--id", str(i - 1), *common,
             "--mode", "client", "--connect", f"tcp/10.77.{i}.1:7447"],
            stdout=subprocess.DEVNULL, stderr=log(f"uav-{i - 1}"), cwd=dirname)
            for i in range(1, DRONES + 1)]
        procs.extend(agents)
        deadline = time.time() + 60
        while open(logs["coordinator"]).read().count("agent joined") < DRONES:
            if time.time() > deadline or coord.poll() is not None:
                raise SystemExit("the fleet never flew: " + open(logs["coordinator"]).read()[-500:])
            time.sleep(0.05)
        time.sleep(3)
        dev = f"lc{tag}g2"
        cut = time.time()
        ip("-n", names[0], "link", "set", dev, "down")
        time.sleep(4.0 if fault == "CUT_LONG" else 1.5)
        healed = time.time()
        ip("-n", names[0], "link", "set", dev, "up")
        codes = [a.wait(timeout=300) for a in agents]
        coord.wait(timeout=60)
        text = open(logs["coordinator"]).read().splitlines()
        back = READMITTED if fault == "CUT_LONG" else "agent back"
        ok = all(c == 0 for c in codes) and coord.returncode == 0
        return (first_after(text, "liveliness vanished", cut), first_after(text, back, healed),
                ok, outcome(report))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        for ns in names:
            subprocess.run(["ip", "netns", "delete", ns], capture_output=True)


def main():
    with tempfile.TemporaryDirectory() as d:
        for fault in FAULTS:
            det, back, oks = [], [], 0
            for n in range(TRIALS):
                gone_s, back_s, ok, outcome = trial(fault, n, d)
                det.append(gone_s)
                back.append(back_s)
                oks += ok and outcome == "completed 1.000 collisions 0"
                print(f"{fault} trial {n}: uav-1 seen gone +{gone_s:.3f} s after the cut, back "
                      f"+{back_s:.3f} s after the heal, every process status 0: {ok}; {outcome}",
                      flush=True)
            print(f"{fault}: {TRIALS} trials; completed with coverage 1, no collision and every "
                  f"process exiting 0: {oks}/{TRIALS}; seen gone {spread(det)}; back "
                  f"{spread(back)} after the heal")


main()
