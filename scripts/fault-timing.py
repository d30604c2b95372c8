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
RESTART, RESTART_LATE: uav-1 gets SIGKILL and a new agent process with its id is
started at once (within the coordinator's 2 s rejoin grace), or once the coordinator
has handed its cells to the others. Per trial: detection (signal -> "liveliness
vanished" in the coordinator's log), re-admission (the new process's start ->
"re-admitted" in the coordinator's log), every agent's status (the new process's
for uav-1), the mission's outcome and coverage.
AGENT_FREEZE, AGENT_FREEZE_LONG: uav-1 gets SIGSTOP and SIGCONT 1.5 s later (past the
lease, within the grace: the fleet waits for it) or 4.5 s later (past the grace: it
is given up and re-admitted once continued). Per trial: detection (signal ->
"liveliness vanished" in the coordinator's log), recovery (SIGCONT -> "agent back",
or -> "re-admitted"), the mission's outcome and coverage.
Prints one line per trial and a median / max summary.
"""
import os
import re
import signal
import subprocess
import sys
import tempfile
import time

from timing_log import ANSI, READMITTED, first_after, free_port, outcome, spread

BIN = os.path.abspath(sys.argv[1])
TRIALS = int(sys.argv[2]) if len(sys.argv) > 2 else 10
SIGNALS = sys.argv[3:] or ["KILL", "STOP", "FREEZE"]
UAVS = 3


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
    if sig.startswith("AGENT_FREEZE"):
        return agent_freeze(sig, coord, agents, logs, sent,
                            os.path.join(dirname, f"report-{sig}-{n}.json"))
    if sig.startswith("RESTART"):
        return restart(sig, coord, agents, logs, sent, dirname, common, ep, log,
                       os.path.join(dirname, f"report-{sig}-{n}.json"))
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
        ret = [l for l in text if "returning to the start" in l]
        landed = [l for l in text if "failsafe: landed" in l]
        sim = lambda l: float(re.search(r"sim_s\S*?=\S*?([0-9.]+)", ANSI.sub("", l)).group(1))
        home_s = sim(landed[0]) - sim(ret[0]) if ret and landed else float("nan")
        rows.append((code, first_after(text, "coordinator lost", sent), exit_s, home_s))
    return rows


def agent_freeze(sig, coord, agents, logs, sent, report):
    agents[1].send_signal(signal.SIGSTOP)
    time.sleep(4.5 if sig == "AGENT_FREEZE_LONG" else 1.5)
    cont = time.time()
    agents[1].send_signal(signal.SIGCONT)
    codes = [a.wait(timeout=300) for a in agents]
    coord.wait(timeout=60)
    text = open(logs["coordinator"]).read().splitlines()
    back = READMITTED if sig == "AGENT_FREEZE_LONG" else "agent back"
    return (first_after(text, "liveliness vanished", sent), first_after(text, back, cont),
            0 if all(c == 0 for c in codes) else 1, outcome(report))


def restart(sig, coord, agents, logs, sent, dirname, common, ep, log, report):
    agents[1].send_signal(signal.SIGKILL)
    agents[1].wait()
    wanted = "reassigned the uncovered cells" if sig == "RESTART_LATE" else "liveliness vanished"
    deadline = time.time() + 60
    while wanted not in open(logs["coordinator"]).read():
        if time.time() > deadline:
            raise SystemExit("the coordinator never saw uav-1 gone")
        time.sleep(0.005)
    started = time.time()
    agents[1] = subprocess.Popen([BIN, "agent", "--id", "1", *common, "--mode", "client",
                                  "--connect", ep, "--failsafe-s", "2"],
                                 stdout=subprocess.DEVNULL, stderr=log("uav-1-restarted"),
                                 cwd=dirname)
    codes = [a.wait(timeout=300) for a in agents]
    coord.wait(timeout=60)
    text = open(logs["coordinator"]).read().splitlines()
    return (first_after(text, "liveliness vanished", sent), first_after(text, READMITTED, started),
            0 if all(c == 0 for c in codes) else 1, outcome(report))


def freeze(coord, agents, logs, sent, report):
    coord.send_signal(signal.SIGSTOP)
    time.sleep(1.5)
    cont = time.time()
    coord.send_signal(signal.SIGCONT)
    codes = [a.wait(timeout=300) for a in agents]
    coord.wait(timeout=60)
    done = " ".join(outcome(report).split()[:2])
    rows = []
    for i, code in enumerate(codes):
        text = open(logs[f"uav-{i}"]).read().splitlines()
        rows.append((code, first_after(text, "coordinator lost", sent),
                     first_after(text, "coordinator back", cont), done))
    return rows


def main():
    with tempfile.TemporaryDirectory() as d:
        for sig in SIGNALS:
            det, ex, codes = [], [], []
            if sig.startswith("RESTART") or sig.startswith("AGENT_FREEZE"):
                det, back, outcomes = [], [], []
                after = "its restart" if sig.startswith("RESTART") else "SIGCONT"
                for n in range(TRIALS):
                    gone_s, back_s, code, outcome = trial(sig, n, d)
                    det.append(gone_s)
                    back.append(back_s)
                    outcomes.append((code, outcome))
                    print(f"{sig} trial {n}: uav-1 seen gone +{gone_s:.3f} s, back (agent back "
                          f"or re-admitted) +{back_s:.3f} s after {after}, status {code}; "
                          f"{outcome}", flush=True)
                ok = sum(1 for c, o in outcomes if c == 0 and o == "completed 1.000 collisions 0")
                print(f"{sig}: {TRIALS} trials; completed with coverage 1 and no collision, "
                      f"every agent's status 0: {ok}/{TRIALS}; seen gone {spread(det)}; back "
                      f"{spread(back)} after {after}")
                continue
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
                      f"complete: {ok}/{len(outcomes)}; detection {spread(det)}; resumed "
                      f"{spread(back)} after SIGCONT")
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
                  f"{codes.count(3)}/{len(codes)}; detection {spread(det)}; exit minus flight "
                  f"home {spread(ex)}")


main()
