#!/usr/bin/env python3
"""A robot in the loop: drives an efeplan agent for 30 steps.

Standard library only. The robot is the paper's (Kouw 2024, Section 5): a
double integrator in the plane (dt 0.5, process noise sigma 0.1) that
senses range and bearing to a station at the origin (R = 1e-6 I), starts at
(0, -1) and should reach (0, 1). The true system lives here, with its noise
drawn locally from a seeded generator; the server holds the agent (its
belief, goal and plan) and answers each step's control. Every step sends the
control that was applied, the observation (or none: with --drop-every N
every N-th measurement is dropped and the step is predict-only) and the
step's index, so a retried request after a lost answer is safe: the server
answers the stored step again.

    python3 examples/robot_loop.py --url http://127.0.0.1:8080 [--steps 30]
        [--seed 1] [--drop-every 0] [--api-key KEY] [--keep]

Prints one line a step: the true position, the believed position and the
control, and at the end the final distance to the goal. The agent is
deleted at the end unless --keep is given (the dashboard's Agents view shows
kept agents).
"""

import argparse
import http.client
import json
import math
import random
import sys
import time
import urllib.parse

GOAL = (0.0, 1.0)


class Server:
    """One kept-alive connection; a request that fails on the connection is
    sent once more on a new one (safe: every step carries its index)."""

    def __init__(self, url, api_key=None):
        u = urllib.parse.urlsplit(url)
        self.host, self.port = u.hostname or "127.0.0.1", u.port or 80
        self.headers = {"Content-Type": "application/json"}
        if api_key:
            self.headers["Authorization"] = "Bearer " + api_key
        self.conn = None

    def call(self, method, path, body=None):
        data = None if body is None else json.dumps(body).encode()
        for attempt in range(2):
            try:
                if self.conn is None:
                    self.conn = http.client.HTTPConnection(self.host, self.port, timeout=30)
                self.conn.request(method, path, body=data, headers=self.headers)
                r = self.conn.getresponse()
                text = r.read()
                if r.getheader("Connection", "").lower() == "close":
                    self.conn.close()
                    self.conn = None
                break
            except (http.client.HTTPException, OSError):
                if self.conn is not None:
                    self.conn.close()
                self.conn = None
                if attempt == 1:
                    raise
        value = json.loads(text) if text else None
        if r.status >= 400:
            raise RuntimeError("%s %s: %d %s" % (method, path, r.status, text.decode()))
        return value


def cholesky(m):
    n = len(m)
    L = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = m[i][j] - sum(L[i][k] * L[j][k] for k in range(j))
            if i == j:
                L[i][j] = math.sqrt(max(s, 0.0))
            else:
                L[i][j] = s / L[j][j] if L[j][j] > 0 else 0.0
    return L


def matvec(m, v):
    return [sum(a * b for a, b in zip(row, v)) for row in m]


def agent_request():
    return {
        "name": "robot_loop.py",
        "model": {"dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
                  "sensor": {"type": "range_bearing", "station": [0, 0],
                             "R": [[1e-6, 0], [0, 1e-6]]}},
        "belief": {"mean": [0, -1, 0, 0],
                   "cov": [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]},
        "goal": {"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]},
        "objective": {"agent": "EFE2", "wrap_angles": False},
        "horizon": 5,
        "control_bounds": {"lower": [-1, -1], "upper": [1, 1]},
        "solver": {"strategy": "single", "algorithm": "LD_LBFGS", "time_limit_ms": 50},
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--url", default="http://127.0.0.1:8080")
    p.add_argument("--api-key", default=None)
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--drop-every", type=int, default=0,
                   help="drop every N-th measurement (a predict-only step); 0: none")
    p.add_argument("--keep", action="store_true", help="do not delete the agent at the end")
    p.add_argument("--json", action="store_true", help="print the path as one JSON object")
    args = p.parse_args(argv)

    server = Server(args.url, args.api_key)
    rng = random.Random(args.seed)
    created = server.call("POST", "/v1/agents", agent_request())
    agent_id = created["id"]
    # The robot's true dynamics are the agent's model (read back from it).
    model = server.call("GET", "/v1/agents/" + agent_id)["config"]["model"]
    A, B, Q = model["dynamics"]["A"], model["dynamics"]["B"], model["dynamics"]["Q"]
    station = model["sensor"]["station"]
    r_std = [math.sqrt(model["sensor"]["R"][i][i]) for i in range(2)]
    Lq = cholesky(Q)

    x = [0.0, -1.0, 0.0, 0.0]
    control = created["control"]
    path = []
    step_ms = []
    for k in range(1, args.steps + 1):
        # The true system moves under the control and is measured.
        e = matvec(Lq, [rng.gauss(0, 1) for _ in range(4)])
        x = [a + b + n for a, b, n in zip(matvec(A, x), matvec(B, control), e)]
        dx, dy = x[0] - station[0], x[1] - station[1]
        y = [math.hypot(dx, dy) + r_std[0] * rng.gauss(0, 1),
             math.atan2(dy, dx) + r_std[1] * rng.gauss(0, 1)]
        dropped = args.drop_every > 0 and k % args.drop_every == 0
        body = {"index": k, "control": control, "observation": None if dropped else y,
                "true_state": x}
        t0 = time.perf_counter()
        answer = server.call("POST", "/v1/agents/%s/steps" % agent_id, body)
        step_ms.append((time.perf_counter() - t0) * 1000.0)
        if answer["index"] != k:
            raise RuntimeError("the agent answered index %d for step %d" % (answer["index"], k))
        belief = answer["belief"]["mean"]
        path.append({"step": k, "true": x[:2], "belief": belief[:2], "control": control,
                     "observed": not dropped})
        if not args.json:
            print("step %2d  true (%7.4f, %7.4f)  belief (%7.4f, %7.4f)  control (%6.3f, %6.3f)%s"
                  % (k, x[0], x[1], belief[0], belief[1], control[0], control[1],
                     "  (no measurement)" if dropped else ""))
        control = answer["control"]
    final = math.hypot(x[0] - GOAL[0], x[1] - GOAL[1])
    step_ms.sort()
    summary = {"agent": agent_id, "steps": args.steps, "final_distance": final,
               "median_step_ms": step_ms[len(step_ms) // 2], "path": path}
    if args.json:
        print(json.dumps(summary))
    else:
        print("final distance to the goal %.4f; median round trip of a step %.2f ms"
              % (final, summary["median_step_ms"]))
    if not args.keep:
        server.call("DELETE", "/v1/agents/" + agent_id)
    return 0


if __name__ == "__main__":
    sys.exit(main())
