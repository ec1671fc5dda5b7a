"""fastcal serve as a program, with Python's urllib as the client (loopback only).

Checks: a non-loopback address without a token is refused at start; with a token every
request needs it (401); the strokes equal `fastcal query --format json` exactly; SIGHUP
reloads a database renamed over the served name; SIGTERM lets requests in flight
finish and exits 0; after kill -9 a restart on the same port serves again.
Usage: cli_serve_test.py FASTCAL MAKE_DB
"""
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

FASTCAL, MAKE_DB = sys.argv[1], sys.argv[2]
TOKEN = "cli-test-token-0123456789abcdef"
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    if not cond:
        failures.append(what)


def start(args, tmp):
    log = open(os.path.join(tmp, "serve.log"), "ab")
    p = subprocess.Popen([FASTCAL, "serve"] + args, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.time() + 30
    while time.time() < deadline:
        text = open(os.path.join(tmp, "serve.log")).read()
        ports = re.findall(r"listening on http://127\.0\.0\.1:(\d+)", text)
        if p.poll() is not None:
            raise RuntimeError("fastcal serve exited: " + text[-2000:])
        if len(ports) > start.count:
            start.count = len(ports)
            return p, int(ports[-1])
        time.sleep(0.05)
    p.kill()
    raise RuntimeError("fastcal serve did not start")


start.count = 0


def request(port, path, body=None, token=TOKEN, accept=None, timeout=10):
    headers = {}
    if token:
        headers["Authorization"] = "Bearer " + token
    if accept:
        headers["Accept"] = accept
    data = None
    if body is not None:
        data = json.dumps(body).encode()
        headers["Content-Type"] = "application/json"
    req = urllib.request.Request("http://127.0.0.1:%d%s" % (port, path), data=data, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as e:
        return e.code, e.read(), dict(e.headers)


def main():
    tmp = tempfile.mkdtemp(prefix="fastcal_cli_serve_")
    db = os.path.join(tmp, "fast.h5")
    subprocess.check_call([MAKE_DB, db, "0", "2024-01-01T00:00:00Z"])
    token_file = os.path.join(tmp, "token")
    with open(token_file, "w") as f:
        f.write(TOKEN + "\n")

    # Address rule: 0.0.0.0 without a token is refused before anything listens.
    r = subprocess.run([FASTCAL, "serve", "--db", db, "--listen", "0.0.0.0", "--port", "0"], capture_output=True, text=True,
                       timeout=60)
    check(r.returncode != 0 and "token_file" in r.stderr, "non-loopback address without a token refused: " + r.stderr.strip()[-160:])

    p, port = start(["--db", db, "--db-dir", tmp, "--port", "0", "--token-file", token_file, "--threads", "8"], tmp)
    st, body, _ = request(port, "/v1/info", token=None)
    check(st == 401, "no token: 401 (got %d)" % st)
    st, body, _ = request(port, "/v1/info", token="wrong-token-0123456789abcdef")
    check(st == 401, "wrong token: 401 (got %d)" % st)
    st, body, _ = request(port, "/v1/info")
    info = json.loads(body)
    check(st == 200 and info["database"]["generation"] == 0, "token: /v1/info 200, generation 0")
    ids = info["actuator_ids"]

    # The strokes equal the command line's query exactly.
    q = subprocess.run([FASTCAL, "query", "--db", db, "--azimuth-deg", "30.5", "--zenith-deg", "15.5", "--temperature-c", "12.25",
                        "--format", "json"], capture_output=True, text=True, timeout=60, check=True)
    cli = json.loads(q.stdout)["strokes_m"]
    st, body, _ = request(port, "/v1/query", {"azimuth_deg": 30.5, "zenith_deg": 15.5, "temperature_c": 12.25})
    served = json.loads(body)["strokes_m"]
    check(st == 200 and len(served) == len(ids) and all(served[i] == cli[ids[i]] for i in range(len(ids))),
          "served strokes == fastcal query's, all %d exactly" % len(ids))
    first = served

    # SIGHUP: a regenerated database renamed over the served name.
    subprocess.check_call([MAKE_DB, db, "0.002", "2024-01-02T00:00:00Z"])
    p.send_signal(signal.SIGHUP)
    deadline, gen = time.time() + 30, 0
    while time.time() < deadline and gen != 1:
        time.sleep(0.1)
        gen = json.loads(request(port, "/v1/info")[1])["database"]["generation"]
    st, body, _ = request(port, "/v1/query", {"azimuth_deg": 30.5, "zenith_deg": 15.5, "temperature_c": 12.25})
    a = json.loads(body)
    check(gen == 1 and a["database"]["created_utc"] == "2024-01-02T00:00:00Z" and
          max(abs(x - y - 0.002) for x, y in zip(a["strokes_m"], first)) < 1e-12,
          "SIGHUP reloaded the renamed database (generation %d, strokes +2 mm)" % gen)

    # SIGTERM with requests in flight: every one is answered, the process exits 0.
    batch = {"queries": [{"azimuth_deg": 28.0 + 0.01 * k, "zenith_deg": 15.0, "temperature_c": 10.0} for k in range(256)]}
    results = []

    def client():
        try:
            results.append(request(port, "/v1/query/batch", batch, timeout=30)[0])
        except Exception as e:  # noqa: BLE001 - reported as a failure below
            results.append(repr(e))

    threads = [threading.Thread(target=client) for _ in range(6)]
    for t in threads:
        t.start()
    time.sleep(0.05)
    t0 = time.time()
    p.send_signal(signal.SIGTERM)
    for t in threads:
        t.join()
    rc = p.wait(timeout=30)
    check(rc == 0, "SIGTERM: exit status 0 after %.2f s" % (time.time() - t0))
    check(all(r == 200 for r in results) and len(results) == 6, "requests in flight at SIGTERM all answered 200: %s" % results)

    # kill -9, then a restart on the same port serves again.
    p, port2 = start(["--db", db, "--db-dir", tmp, "--port", str(port), "--token-file", token_file], tmp)
    check(port2 == port, "restart on port %d" % port)
    p.kill()
    p.wait()
    p, port3 = start(["--db", db, "--db-dir", tmp, "--port", str(port), "--token-file", token_file], tmp)
    st, body, _ = request(port3, "/readyz")
    check(st == 200 and json.loads(body)["status"] == "ready", "after kill -9, restarted on the same port and ready")
    st, body, hdr = request(port3, "/v1/query", {"azimuth_deg": 30.5, "zenith_deg": 15.5, "temperature_c": 12.25},
                            accept="application/octet-stream")
    check(st == 200 and len(body) == 8 * len(ids) and hdr.get("X-Fastcal-Status") == "ok", "binary answer after the restart")
    p.send_signal(signal.SIGTERM)
    check(p.wait(timeout=30) == 0, "second SIGTERM: exit 0")
    if failures:
        print(open(os.path.join(tmp, "serve.log")).read()[-3000:])
        print("%d check(s) failed" % len(failures))
        return 1
    subprocess.run(["rm", "-rf", tmp])
    print("all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
