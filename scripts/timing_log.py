"""What scripts/fault-timing.py and scripts/link-cut-timing.py share: reading times
and outcomes from the processes' logs and reports, and summing trials up."""
import datetime
import json
import re
import socket
import statistics

ANSI = re.compile(r"\x1b\[[0-9;]*m")
# The coordinator's line when it re-admits a UAV (not "a re-admitted UAV takes back").
READMITTED = re.compile(r"\sre-admitted\s+uav=")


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


def first_after(lines, marker, t0):
    """Seconds from `t0` to the first line holding `marker` (a string, or a compiled
    pattern searched for in the line without colours); NaN when none does."""
    for line in lines:
        hit = marker.search(ANSI.sub("", line)) if isinstance(marker, re.Pattern) else marker in line
        if hit:
            return stamp(line) - t0
    return float("nan")


def outcome(report_path):
    """The report's outcome, coverage and collisions, as one string."""
    r = json.load(open(report_path))
    return f"{r['outcome']} {r['coverage_fraction']:.3f} collisions {r['collisions']}"


def spread(values):
    """Median and max of `values`, seconds."""
    return f"median {statistics.median(values):.3f} s max {max(values):.3f} s"
