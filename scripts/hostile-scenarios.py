#!/usr/bin/env python3
"""Hostile single-value edits of the shipped scenarios: does `check` bound the work?

usage: scripts/hostile-scenarios.py [--bin BIN] [--limit S] [--jobs N] [--only TEXT]
                                    [--list] [FILE...]

For every scenario FILE (default: scenarios/files/*.toml), every number in it and every
hostile value below, writes a copy of the file with that one number replaced, runs
`BIN check` on it and, when check accepts it, `BIN plan --quiet` with a limit of S
seconds (default 30). Arrays of pairs or points (starts, routes, polygons,
schedules) are also grown to 10^4 and 10^5 entries by repeating their own entries.

Hostile values: 0, -1, 1e-12, 1e-300, 1e12, 1e300, nan, inf, -inf, and the integers
10^12, 2^32 - 1 and 2^63 - 1 (TOML integers, for keys that take only integers).

Prints how many edits were made, how many check accepted, and every accepted edit
whose plan ran past the limit, or whose check did (file, key, value, time), then
the accepted edits whose plan crashed (a panic or a signal). Exit status 1 when
any edit ran past the limit or crashed. Checks run on N workers (default: the
number of cores); plans run one at a time, so their times are not shared.

--only TEXT keeps the edits whose key contains TEXT; --list prints the edits and
runs nothing. BIN defaults to target/release/agrifleet.
"""
import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor

HOSTILE = ["0", "-1", "1e-12", "1e-300", "1e12", "1e300", "nan", "inf", "-inf",
           "1000000000000", "4294967295", "9223372036854775807"]
LIST_LENGTHS = [10_000, 100_000]

BARE = re.compile(r"[A-Za-z0-9_+\-.:]+")
NUMBER = re.compile(r"[+-]?(\d[\d_]*(\.\d[\d_]*)?([eE][+-]?\d+)?|inf|nan)$")


class Lexer:
    """Just enough TOML to find every number with its dotted key, as the loader
    names keys (`obstacles[0].array.count[1]`), and every array of arrays."""

    def __init__(self, text):
        self.t = text
        self.i = 0
        self.numbers = []  # (start, end, key, literal)
        self.lists = []    # (start, end, key, [element texts])
        self.table = []
        self.array_tables = {}

    def skip(self, newlines=True):
        while self.i < len(self.t):
            c = self.t[self.i]
            if c in " \t\r" or (newlines and c == "\n"):
                self.i += 1
            elif c == "#":
                while self.i < len(self.t) and self.t[self.i] != "\n":
                    self.i += 1
            else:
                break

    def key(self):
        parts = []
        while True:
            self.skip(False)
            c = self.t[self.i]
            if c in "\"'":
                parts.append(self.string()[1:-1])
            else:
                m = BARE.match(self.t, self.i)
                parts.append(m.group(0))
                self.i = m.end()
            self.skip(False)
            if self.t[self.i] != ".":
                return parts
            self.i += 1

    def string(self):
        q = self.t[self.i]
        triple = self.t.startswith(q * 3, self.i)
        start = self.i
        self.i += 3 if triple else 1
        while True:
            if q == '"' and self.t[self.i] == "\\":
                self.i += 2
                continue
            if triple and self.t.startswith(q * 3, self.i):
                self.i += 3
                return self.t[start:self.i]
            if not triple and self.t[self.i] == q:
                self.i += 1
                return self.t[start:self.i]
            self.i += 1

    def value(self, path):
        self.skip()
        c = self.t[self.i]
        if c in "\"'":
            self.string()
        elif c == "[":
            start = self.i
            self.i += 1
            elements, k = [], 0
            while True:
                self.skip()
                if self.t[self.i] == "]":
                    self.i += 1
                    break
                e0 = self.i
                nested = self.t[self.i] in "[{"
                self.value(f"{path}[{k}]")
                elements.append((self.t[e0:self.i], nested))
                k += 1
                self.skip()
                if self.t[self.i] == ",":
                    self.i += 1
            if elements and all(n for _, n in elements):
                self.lists.append((start, self.i, path, [e for e, _ in elements]))
        elif c == "{":
            self.i += 1
            while True:
                self.skip()
                if self.t[self.i] == "}":
                    self.i += 1
                    break
                k = self.key()
                self.skip(False)
                assert self.t[self.i] == "="
                self.i += 1
                self.value(".".join([path] + k))
                self.skip()
                if self.t[self.i] == ",":
                    self.i += 1
        else:
            m = BARE.match(self.t, self.i)
            lit = m.group(0)
            if NUMBER.match(lit):
                self.numbers.append((self.i, m.end(), path, lit))
            self.i = m.end()

    def run(self):
        while True:
            self.skip()
            if self.i >= len(self.t):
                return self
            if self.t.startswith("[[", self.i):
                self.i += 2
                name = ".".join(self.key())
                self.i += 2
                n = self.array_tables.get(name, -1) + 1
                self.array_tables[name] = n
                self.table = [f"{name}[{n}]"]
            elif self.t[self.i] == "[":
                self.i += 1
                self.table = [".".join(self.key())]
                self.i += 1
            else:
                k = self.key()
                self.skip(False)
                assert self.t[self.i] == "=", (self.i, self.t[self.i:self.i + 20])
                self.i += 1
                self.value(".".join(self.table + k))


def edits(text):
    """(key, shown value, edited text) for every hostile edit of `text`."""
    lex = Lexer(text).run()
    for start, end, key, lit in lex.numbers:
        for v in HOSTILE:
            if v != lit:
                yield key, v, text[:start] + v + text[end:]
    for start, end, key, elements in lex.lists:
        for n in LIST_LENGTHS:
            grown = ", ".join(elements[k % len(elements)] for k in range(n))
            yield key, f"{n} entries", text[:start] + "[" + grown + "]" + text[end:]


def timed(cmd, limit, cwd):
    """(seconds, exit status or None when past the limit), in a process group of its
    own that is killed at the limit."""
    started = time.monotonic()
    p = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        rc = p.wait(timeout=limit)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        rc = None
    return time.monotonic() - started, rc


def crashed(rc):
    # 101: a Rust panic; negative: killed by a signal.
    return rc is not None and (rc == 101 or rc < 0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*")
    ap.add_argument("--bin", default="target/release/agrifleet")
    ap.add_argument("--limit", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--only", default="")
    ap.add_argument("--list", action="store_true")
    a = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    files = a.files or sorted(
        os.path.join(root, "scenarios/files", f)
        for f in os.listdir(os.path.join(root, "scenarios/files")) if f.endswith(".toml"))
    binary = os.path.abspath(a.bin)
    work = tempfile.mkdtemp(prefix="hostile-scenarios.")
    try:
        cases = []
        for path in files:
            text = open(path).read()
            name = os.path.basename(path)
            for key, value, edited in edits(text):
                if a.only in key:
                    tomllib.loads(edited)  # every edit is still valid TOML
                    cases.append((name, key, value, edited, os.path.dirname(path)))
        if a.list:
            for name, key, value, _, _ in cases:
                print(f"{name}  {key} = {value}")
            print(f"{len(cases)} edits")
            return 0

        def check(n):
            name, key, value, edited, folder = cases[n]
            d = os.path.join(work, str(n))
            os.mkdir(d)
            f = os.path.join(d, name)
            with open(f, "w") as out:
                out.write(edited)
            # Relative paths in a scenario (occupancy_png, geojson) resolve against
            # its folder: give the copy the same neighbours.
            for entry in os.listdir(folder):
                if not entry.endswith(".toml"):
                    os.symlink(os.path.join(folder, entry), os.path.join(d, entry))
            secs, rc = timed([binary, "check", f], a.limit, d)
            return n, f, secs, rc

        with ThreadPoolExecutor(max_workers=max(1, a.jobs)) as pool:
            checked = list(pool.map(check, range(len(cases))))
        accepted, slow, crashes = [], [], []
        for n, f, secs, rc in checked:
            name, key, value = cases[n][:3]
            if rc is None:
                slow.append(("check", name, key, value, secs))
            elif crashed(rc):
                crashes.append(("check", name, key, value, rc))
            elif rc == 0:
                accepted.append((n, f))
        for k, (n, f) in enumerate(accepted, 1):
            name, key, value = cases[n][:3]
            out = os.path.join(os.path.dirname(f), "plan.json")
            secs, rc = timed([binary, "plan", f, "--out", out, "--quiet"], a.limit,
                             os.path.dirname(f))
            if rc is None:
                slow.append(("plan", name, key, value, secs))
                print(f"\rpast the limit: {name}  {key} = {value}", file=sys.stderr)
            elif crashed(rc):
                crashes.append(("plan", name, key, value, rc))
                print(f"\rcrashed: {name}  {key} = {value}", file=sys.stderr)
            print(f"\rplanned {k}/{len(accepted)}", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
        print(f"{len(cases)} edits of {len(files)} files, {len(accepted)} accepted by check")
        print(f"{len(slow)} ran past {a.limit:g} s:")
        for step, name, key, value, secs in slow:
            print(f"  {step:5} {name}  {key} = {value}  ({secs:.1f} s, stopped)")
        print(f"{len(crashes)} crashed:")
        for step, name, key, value, rc in crashes:
            print(f"  {step:5} {name}  {key} = {value}  (exit status {rc})")
        return 1 if slow or crashes else 0
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
