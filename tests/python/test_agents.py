"""Agents from Python against the real efeplan-server: the client's agent
methods (create, step, list, get, history, delete; retries and conflicts),
and examples/robot_loop.py driving an agent for 30 steps."""

import json
import math
import os
import subprocess
import sys
import unittest

import efeplan
from efeplan import Client

from server_process import start_for_module

SERVER = None
EXAMPLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples",
                       "robot_loop.py")


def setUpModule():
    global SERVER
    SERVER = start_for_module("--max-agent-steps", "50")


def linear_agent():
    return {
        "name": "py",
        "model": {"dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
                  "sensor": {"type": "position", "R": [[0.01, 0], [0, 0.01]]}},
        "belief": {"mean": [0, -1, 0, 0],
                   "cov": [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]},
        "goal": {"mean": [0, 1], "cov": [[0.5, 0], [0, 0.5]]},
        "objective": {"agent": "EFE2"},
        "horizon": 5,
        "solver": {"strategy": "single", "time_limit_ms": 0},
    }


class AgentClientTest(unittest.TestCase):
    def setUp(self):
        self.api = Client(SERVER.url)
        self.addCleanup(self.api.close)

    def test_create_step_history_delete(self):
        a = self.api.create_agent(linear_agent())
        self.assertEqual(a["index"], 0)
        self.assertEqual(a["control"], a["plan"]["controls"][0])
        s1 = self.api.step_agent(a["id"], [0.05, -0.9], index=1)
        self.assertEqual(s1["index"], 1)
        self.assertEqual(sorted(s1), ["belief", "control", "index"])
        # A retry of the same step answers the same numbers.
        self.assertEqual(self.api.step_agent(a["id"], [0.05, -0.9], index=1), s1)
        # A different step with the same index is a conflict.
        with self.assertRaises(efeplan.Conflict) as cm:
            self.api.step_agent(a["id"], [0.07, -0.9], index=1)
        self.assertEqual(cm.exception.code, "index_conflict")
        # A predict-only step: the mean moves to A m + B u (A, B from the
        # agent's normalised config), computed here.
        m, u = s1["belief"]["mean"], s1["control"]
        s2 = self.api.step_agent(a["id"], None, index=2, response="full")
        self.assertIsNone(s2["innovation"])
        got = self.api.get_agent(a["id"])
        self.assertEqual(got["index"], 2)
        dyn = got["config"]["model"]["dynamics"]
        A, B = dyn["A"], dyn["B"]
        exact = [sum(A[i][j] * m[j] for j in range(4)) + sum(B[i][j] * u[j] for j in range(2))
                 for i in range(4)]
        for x, g in zip(exact, s2["belief"]["mean"]):
            self.assertAlmostEqual(x, g, places=12)
        pages = list(self.api.iter_agent_history(a["id"], page_size=2))
        self.assertEqual([p["index"] for p in pages], [0, 1, 2])
        self.assertIn(a["id"], [x["id"] for x in self.api.list_agents(limit=100)["agents"]])
        with self.assertRaises(efeplan.ValidationError) as bad:
            self.api.step_agent(a["id"], [1, 2, 3])
        self.assertEqual(bad.exception.path, "/observation")
        self.api.delete_agent(a["id"])
        with self.assertRaises(efeplan.NotFound):
            self.api.step_agent(a["id"], [0, 0])


class RobotLoopTest(unittest.TestCase):
    def test_robot_loop_drives_an_agent_for_30_steps(self):
        r = subprocess.run([sys.executable, EXAMPLE, "--url", SERVER.url, "--steps", "30",
                            "--seed", "4", "--drop-every", "7", "--json", "--keep"],
                           capture_output=True, text=True, timeout=300)
        self.assertEqual(r.returncode, 0, r.stderr)
        out = json.loads(r.stdout)
        self.assertEqual(out["steps"], 30)
        self.assertEqual(len(out["path"]), 30)
        self.assertEqual([p["observed"] for p in out["path"]].count(False), 4)
        # The server holds the same 30 steps: the client's true path and the
        # agent's beliefs, in order.
        api = Client(SERVER.url)
        self.addCleanup(api.close)
        hist = list(api.iter_agent_history(out["agent"]))
        self.assertEqual([h["index"] for h in hist], list(range(31)))
        for p, h in zip(out["path"], hist[1:]):
            self.assertEqual(h["true_state"][:2], p["true"])
            self.assertEqual(h["belief"]["mean"][:2], p["belief"])
            self.assertEqual(h["observation"] is None, not p["observed"])
        # The robot ends up nearer the goal (0, 1) than it started (distance 2).
        self.assertLess(out["final_distance"], 1.0)
        # The human-readable form, and the agent deleted at the end.
        r = subprocess.run([sys.executable, EXAMPLE, "--url", SERVER.url, "--steps", "3"],
                           capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual([l.split()[0] for l in r.stdout.splitlines()].count("step"), 3)
        self.assertIn("final distance", r.stdout)


if __name__ == "__main__":
    unittest.main()
