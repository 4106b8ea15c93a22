#!/usr/bin/python3
"""Response times of the web status page's /api/ endpoints under concurrent clients.

Starts `shearstudy serve --db DB --port 0`, then CLIENTS threads (default 100) each open one keep-alive
connection and request every endpoint ROUNDS times in turn; prints each endpoint's median and 99th percentile
wall time per request, as the client sees it (connection set-up excluded, queueing in the server included).
  /usr/bin/python3 bench/web-load.py --binary build/shearstudy --db results.sqlite [--clients 100] [--rounds 10]
DB is any results database: the issue's figure is of the paper's transition study (studies/paper-transition.json).
The client threads share the machine with the server: on a small machine the times include their own CPU use.
"""
import argparse
import http.client
import json
import re
import signal
import statistics
import subprocess
import sys
import threading
import time


def endpoints(port):
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    connection.request("GET", "/api/runs")
    runs = json.loads(connection.getresponse().read())["runs"]
    run_id = next((r["id"] for r in runs if r["status"] in ("done", "not_converged")), runs[0]["id"])
    return ["/api/study", "/api/runs?study=1", f"/api/run?id={run_id}", "/api/transition?study=1&quantity=P",
            "/api/sensitivity?study=1", "/api/quantities", "/api/provenance?study=1", "/api/runs?study=1&quantities=all"]


def client(port, paths, rounds, times, errors, start):
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
    connection.connect()
    start.wait()
    for _ in range(rounds):
        for path in paths:
            t0 = time.perf_counter()
            try:
                connection.request("GET", path)
                response = connection.getresponse()
                response.read()
                ok = response.status == 200
                if response.getheader("Connection", "").lower() == "close":
                    connection.close()
                    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
            except (OSError, http.client.HTTPException):
                ok = False
                connection.close()
                connection = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
            elapsed = time.perf_counter() - t0
            if ok:
                times[path].append(elapsed)
            else:
                errors.append(path)


def percentile(values, p):
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(p / 100 * (len(ordered) - 1))))]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--binary", required=True)
    parser.add_argument("--db", required=True)
    parser.add_argument("--clients", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=10)
    args = parser.parse_args()
    server = subprocess.Popen([args.binary, "serve", "--db", args.db, "--port", "0"], stdout=subprocess.PIPE, text=True)
    try:
        port = int(re.search(r"http://127\.0\.0\.1:(\d+)/", server.stdout.readline()).group(1))
        paths = endpoints(port)
        times = {p: [] for p in paths}
        errors = []
        start = threading.Event()
        threads = [threading.Thread(target=client, args=(port, paths, args.rounds, times, errors, start))
                   for _ in range(args.clients)]
        for t in threads:
            t.start()
        t0 = time.perf_counter()
        start.set()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t0
        total = sum(len(v) for v in times.values())
        print(f"{args.clients} clients x {args.rounds} rounds x {len(paths)} endpoints on {args.db}: "
              f"{total} answered, {len(errors)} failed, {total / wall:.0f} requests/s over {wall:.1f} s")
        for path in paths:
            v = times[path]
            print(f"  {path:40s} median {1000 * statistics.median(v):7.1f} ms   p99 {1000 * percentile(v, 99):7.1f} ms")
        return 0 if not errors and server.poll() is None else 1
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=30)


if __name__ == "__main__":
    sys.exit(main())
