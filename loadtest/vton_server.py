"""Starts a vton-server process and reads the addresses it prints, for the tools and
tests written in Python (loadtest/soak.py, tests/loadtest, tests/deploy)."""
import re
import subprocess
import urllib.request

_PATTERNS = {"grpc": r"listening on (127\.0\.0\.1:\d+)", "http": r"metrics on (http://127\.0\.0\.1:\d+)",
             "web": r"try-on page on https?://(127\.0\.0\.1:\d+)"}


def start(binary, args, log=None):
    """Runs `binary args...` (which should listen on 127.0.0.1:0) and waits for its
    "stop with" line. Returns (process, addresses): addresses has "grpc" (host:port),
    "http" (the metrics URL) and "web" (host:port) for those it printed. Every line read
    is also written to `log` when given."""
    proc = subprocess.Popen([binary] + list(args), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    addresses = {}
    for line in proc.stdout:
        if log:
            log.write(line)
        for name, pattern in _PATTERNS.items():
            if m := re.search(pattern, line):
                addresses[name] = m.group(1)
        if "stop with" in line:
            break
    return proc, addresses


def metric(http, name):
    """The value of a metric without labels (`name value` in /metrics at `http`), or None."""
    text = urllib.request.urlopen(http + "/metrics", timeout=5).read().decode()
    m = re.search(rf"^{re.escape(name)} ([0-9.e+]+)$", text, re.M)
    return float(m.group(1)) if m else None
