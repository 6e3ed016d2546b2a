#!/usr/bin/env python3
"""Load test of `pprnet serve` (Python standard library only, loopback only).

Starts the server (or uses one already running with --url), then for each
concurrency level C in --levels sends --requests requests from C client
threads and reports throughput and p50/p99 latency, /health latency during
the burst, and the server's resident memory (VmRSS) before and after.

  scripts/serve_loadtest.py --bin build/pprnet --model models/washer/model.ckpt \\
      --dataset /path/to/dataset            # depth requests of its first scene
  scripts/serve_loadtest.py --url http://127.0.0.1:8080 --pid 1234 ...

Without --dataset the requests are point clouds (a synthetic bump on a plane).
Bounded: at most --requests per level (default 1000 / 3 levels), 60 s per
request; refuses anything but a loopback address.
"""
import argparse
import base64
import http.client
import json
import os
import statistics
import subprocess
import sys
import threading
import time
import urllib.parse


def rss_mb(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def request(host, port, method, path, body=None, headers=None, timeout=60):
    c = http.client.HTTPConnection(host, port, timeout=timeout)
    try:
        t0 = time.perf_counter()
        c.request(method, path, body=body, headers=headers or {})
        r = c.getresponse()
        data = r.read()
        return r.status, time.perf_counter() - t0, data
    finally:
        c.close()


def empty_bin_of(dataset):
    """The empty-bin capture of the dataset's first depth image's cycle, or None."""
    names = sorted(os.listdir(os.path.join(dataset, "depth")))
    cycle = os.path.splitext(names[0])[0].rsplit("_", 1)[0]
    for cand in (cycle + ".PNG", cycle + ".png"):
        p = os.path.join(dataset, "empty", cand)
        if os.path.exists(p):
            return p
    return None


def depth_body(dataset, with_empty_bin=True):
    names = sorted(os.listdir(os.path.join(dataset, "depth")))
    depth = open(os.path.join(dataset, "depth", names[0]), "rb").read()
    cam = open(os.path.join(dataset, "camera_params.txt")).read()
    body = {"depth_png_base64": base64.b64encode(depth).decode(), "camera_params": cam}
    p = empty_bin_of(dataset) if with_empty_bin else None
    if p:
        body["empty_bin_png_base64"] = base64.b64encode(open(p, "rb").read()).decode()
    return json.dumps(body).encode()


def points_body(n=20000):
    pts = []
    for i in range(n):
        x = (i % 200) / 200.0 * 0.3 - 0.15
        y = (i // 200) / (n / 200.0) * 0.2 - 0.1
        z = 1.0 - (0.02 if x * x + y * y < 0.003 else 0.0)
        pts.append([round(x, 5), round(y, 5), z])
    return json.dumps({"points": pts}).encode()


def percentile(xs, q):
    if not xs:
        return float("nan")
    xs = sorted(xs)
    k = min(len(xs) - 1, max(0, int(round(q / 100.0 * (len(xs) - 1)))))
    return xs[k]


def run_level(host, port, body, headers, clients, total):
    lat, statuses, lock = [], {}, threading.Lock()
    counter = iter(range(total))
    health = []
    stop = threading.Event()

    def worker():
        while True:
            with lock:
                if next(counter, None) is None:
                    return
            try:
                st, dt, _ = request(host, port, "POST", "/predict", body, headers)
            except OSError as e:
                st, dt = "error:" + type(e).__name__, float("nan")
            with lock:
                statuses[st] = statuses.get(st, 0) + 1
                if st == 200:
                    lat.append(dt)

    def prober():
        while not stop.is_set():
            try:
                st, dt, _ = request(host, port, "GET", "/health", timeout=30)
                health.append(dt)
            except OSError:
                health.append(float("inf"))
            stop.wait(0.05)

    t0 = time.perf_counter()
    ts = [threading.Thread(target=worker) for _ in range(clients)]
    p = threading.Thread(target=prober)
    p.start()
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    wall = time.perf_counter() - t0
    stop.set()
    p.join()
    return {
        "clients": clients,
        "requests": total,
        "statuses": statuses,
        "throughput_rps": len(lat) / wall if wall > 0 else 0.0,
        "p50_ms": percentile(lat, 50) * 1000,
        "p99_ms": percentile(lat, 99) * 1000,
        "health_p50_ms": percentile(health, 50) * 1000,
        "health_max_ms": max(health) * 1000 if health else float("nan"),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default="build/pprnet")
    ap.add_argument("--model", default="models/washer/model.ckpt")
    ap.add_argument("--dataset", help="use the first depth image of this dataset")
    ap.add_argument("--url", help="a running server (loopback); else one is started")
    ap.add_argument("--pid", type=int, help="its process id (for the memory figures)")
    ap.add_argument("--levels", default="1,4,16")
    ap.add_argument("--requests", type=int, default=1000, help="requests per level (<= 5000)")
    ap.add_argument("--points", type=int, default=20000, help="points of a synthetic request")
    ap.add_argument("--server-args", default="", help="extra arguments of pprnet serve")
    ap.add_argument("--empty-bin-at-start", action="store_true",
                    help="with --dataset: give the empty-bin capture to the server at start-up "
                         "(--empty-bin, a robot cell's set-up) instead of in every request")
    ap.add_argument("--token-file")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args()
    if not 1 <= a.requests <= 5000:
        sys.exit("serve_loadtest: --requests must be in 1..5000")
    levels = [int(x) for x in a.levels.split(",")]
    if any(not 1 <= c <= 64 for c in levels):
        sys.exit("serve_loadtest: concurrency levels must be in 1..64")

    proc = None
    if a.url:
        u = urllib.parse.urlparse(a.url)
        host, port, pid = u.hostname, u.port or 80, a.pid
    else:
        cmd = [a.bin, "serve", "--model", a.model, "--port", "0"] + a.server_args.split()
        if a.dataset and a.empty_bin_at_start and empty_bin_of(a.dataset):
            cmd += ["--empty-bin", empty_bin_of(a.dataset)]
        if a.token_file:
            cmd += ["--token-file", a.token_file]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        line = proc.stdout.readline()
        if "http://" not in line:
            proc.kill()
            sys.exit("serve_loadtest: the server did not start: " + line)
        u = urllib.parse.urlparse("http://" + line.split("http://", 1)[1].split()[0])
        host, port, pid = u.hostname, u.port, proc.pid
    if host not in ("127.0.0.1", "localhost", "::1"):
        sys.exit("serve_loadtest: loopback addresses only")
    headers = {"Content-Type": "application/json"}
    if a.token_file:
        headers["Authorization"] = "Bearer " + open(a.token_file).readline().strip()
    body = depth_body(a.dataset, not a.empty_bin_at_start) if a.dataset else points_body(a.points)
    try:
        for _ in range(50):
            try:
                if request(host, port, "GET", "/health", timeout=5)[0] == 200:
                    break
            except OSError:
                time.sleep(0.1)
        st, _, data = request(host, port, "POST", "/predict", body, headers)  # warm-up
        if st != 200:
            sys.exit(f"serve_loadtest: warm-up request got {st}: {data[:300]!r}")
        rss_before = rss_mb(pid) if pid else float("nan")
        rows = []
        for c in levels:
            rows.append(run_level(host, port, body, headers, c, a.requests))
            rows[-1]["rss_mb"] = rss_mb(pid) if pid else float("nan")
        time.sleep(4)  # the server trims freed memory after 2 s without requests
        rss_idle = rss_mb(pid) if pid else float("nan")
        result = {"request_bytes": len(body), "rss_before_mb": rss_before, "levels": rows,
                  "rss_idle_after_mb": rss_idle}
        if a.json:
            print(json.dumps(result, indent=1))
        else:
            print(f"request body {len(body)} bytes; server RSS after warm-up {rss_before:.0f} MB")
            print("| clients | requests | throughput (req/s) | p50 (ms) | p99 (ms) | /health p50 / max (ms) | RSS after (MB) | statuses |")
            print("|---|---|---|---|---|---|---|---|")
            for r in rows:
                print(f"| {r['clients']} | {r['requests']} | {r['throughput_rps']:.1f} | {r['p50_ms']:.0f} | "
                      f"{r['p99_ms']:.0f} | {r['health_p50_ms']:.1f} / {r['health_max_ms']:.0f} | "
                      f"{r['rss_mb']:.0f} | {r['statuses']} |")
            print(f"server RSS {rss_idle:.0f} MB after 4 s idle")
    finally:
        if proc:
            proc.terminate()
            try:
                rc = proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait()
            if not a.json:
                print(f"server exit status after SIGTERM: {rc}")


if __name__ == "__main__":
    main()
