#!/usr/bin/env python3
"""Detection and exit times of the agents' failsafe when the coordinator is lost.

usage: scripts/fault-timing.py BIN [TRIALS] [FAULT...]

For each fault (default KILL, STOP and FREEZE) and each trial: the shipped orchard's
coordinator (zenoh router, lease 1000 ms, time factor 20) and its three agents
(clients, --failsafe-s 2) on loopback; once every agent has joined and 3 s more,
the coordinator gets the fault.
KILL, STOP: SIGKILL or SIGSTOP for good. Per agent: detection (signal -> "coordinator
lost" in its log), exit (signal -> process exit, status 3 expected) and the simulated
length of its flight home.
FREEZE: SIGSTOP, SIGCONT 1.5 s later (past the lease, within the failsafe and the 2 s
rejoin grace). Per agent: detection, and resumption (SIGCONT -> "coordinator back" in
its log); the mission's outcome and coverage.
Prints one line per trial and a median / max summary.
"""
import datetime
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time

BIN = os.path.abspath(sys.argv[1])
TRIALS = int(sys.argv[2]) if len(sys.argv) > 2 else 10
SIGNALS = sys.argv[3:] or ["KILL", "STOP", "FREEZE"]
UAVS = 3
ANSI = re.compile(r"\x1b\[[0-9;]*m")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stamp(line):
    """The UTC timestamp that starts a log line, as Unix seconds."""
    t = ANSI.sub("", line).split()[0].rstrip("Z")
    whole, frac = t.split(".")
    dt = datetime.datetime.strptime(whole, "%Y-%m-%dT%H:%M:%S").replace(
        tzinfo=datetime.timezone.utc)
    return dt.timestamp() + float("0." + frac)


def trial(sig, n, dirname):
    ep = f"tcp/127.0.0.1:{free_port()}"
    fleet = f"ft-{os.getpid()}-{sig.lower()}-{n}"
    common = ["--scenario", "02_small_orchard", "--fleet", fleet, "--transport", "zenoh",
              "--lease-ms", "1000"]
    logs = {}

    def log(name):
        logs[name] = os.path.join(dirname, f"{name}-{sig}-{n}.log")
        return open(logs[name], "w")

    coord = subprocess.Popen([BIN, "coordinator", *common, "--mode", "router", "--listen", ep,
                              "--time-factor", "20", "--report", f"report-{sig}-{n}.json"],
                             stdout=subprocess.DEVNULL,
                             stderr=log("coordinator"), cwd=dirname)
    agents = [subprocess.Popen([BIN, "agent", "--id", str(i), *common, "--mode", "client",
                                "--connect", ep, "--failsafe-s", "2"],
                               stdout=subprocess.DEVNULL, stderr=log(f"uav-{i}"), cwd=dirname)
              for i in range(UAVS)]
    deadline = time.time() + 60
    while open(logs["coordinator"]).read().count("agent joined") < UAVS:
        if time.time() > deadline or coord.poll() is not None:
            raise SystemExit("the fleet never flew: " + open(logs["coordinator"]).read()[-500:])
        time.sleep(0.05)
    time.sleep(3)
    sent = time.time()
    if sig == "FREEZE":
        return freeze(coord, agents, logs, sent, os.path.join(dirname, f"report-{sig}-{n}.json"))
    coord.send_signal(getattr(signal, "SIG" + sig))
    exits = [None] * len(agents)
    deadline = time.time() + 60
    while None in exits and time.time() < deadline:
        for i, a in enumerate(agents):
            if exits[i] is None and a.poll() is not None:
                exits[i] = (a.returncode, time.time() - sent)
        time.sleep(0.005)
    for i, a in enumerate(agents):
        if exits[i] is None:
            a.kill()
            exits[i] = (a.wait(), float("nan"))
    coord.kill()
    coord.wait()
    rows = []
    for i, (code, exit_s) in enumerate(exits):
        text = open(logs[f"uav-{i}"]).read().splitlines()
        lost = [stamp(l) - sent for l in text if "coordinator lost" in l]
        ret = [l for l in text if "returning to the start" in l]
        landed = [l for l in text if "failsafe: landed" in l]
        sim = lambda l: float(re.search(r"sim_s\S*?=\S*?([0-9.]+)", ANSI.sub("", l)).group(1))
        home_s = sim(landed[0]) - sim(ret[0]) if ret and landed else float("nan")
        rows.append((code, lost[0] if lost else float("nan"), exit_s, home_s))
    return rows


def freeze(coord, agents, logs, sent, report):
    coord.send_signal(signal.SIGSTOP)
    time.sleep(1.5)
    cont = time.time()
    coord.send_signal(signal.SIGCONT)
    codes = [a.wait(timeout=300) for a in agents]
    coord.wait(timeout=60)
    import json
    r = json.load(open(report))
    rows = []
    for i, code in enumerate(codes):
        text = open(logs[f"uav-{i}"]).read().splitlines()
        lost = [stamp(l) - sent for l in text if "coordinator lost" in l]
        back = [stamp(l) - cont for l in text if "coordinator back" in l]
        rows.append((code, lost[0] if lost else float("nan"), back[0] if back else float("nan"),
                     f"{r['outcome']} {r['coverage_fraction']:.3f}"))
    return rows


def main():
    with tempfile.TemporaryDirectory() as d:
        for sig in SIGNALS:
            det, ex, codes = [], [], []
            if sig == "FREEZE":
                det, back, outcomes = [], [], []
                for n in range(TRIALS):
                    rows = trial(sig, n, d)
                    for code, lost_s, back_s, outcome in rows:
                        det.append(lost_s)
                        back.append(back_s)
                        outcomes.append((code, outcome))
                    print(f"FREEZE trial {n}: " + "  ".join(
                        f"uav-{i} status {c} lost +{l:.3f} s back +{b:.3f} s after SIGCONT; {o}"
                        for i, (c, l, b, o) in enumerate(rows)), flush=True)
                ok = sum(1 for c, o in outcomes if c == 0 and o == "completed 1.000")
                print(f"FREEZE: {len(det)} agents over {TRIALS} trials; status 0 and the mission "
                      f"complete: {ok}/{len(outcomes)}; detection median {statistics.median(det):.3f} s "
                      f"max {max(det):.3f} s; resumed median {statistics.median(back):.3f} s max "
                      f"{max(back):.3f} s after SIGCONT")
                continue
            for n in range(TRIALS):
                rows = trial(sig, n, d)
                for code, lost_s, exit_s, home_s in rows:
                    det.append(lost_s)
                    ex.append(exit_s - home_s / 20.0)
                    codes.append(code)
                print(f"SIG{sig} trial {n}: " + "  ".join(
                    f"uav-{i} status {c} lost +{l:.3f} s exit +{e:.3f} s home {h:.1f} s sim"
                    for i, (c, l, e, h) in enumerate(rows)), flush=True)
            print(f"SIG{sig}: {len(det)} agents over {TRIALS} trials; status 3: "
                  f"{codes.count(3)}/{len(codes)}; detection median {statistics.median(det):.3f} s "
                  f"max {max(det):.3f} s; exit minus flight home median "
                  f"{statistics.median(ex):.3f} s max {max(ex):.3f} s")


main()
