"""Every request the Python client sends validates against the OpenAPI
document the server serves.

Each client method is called against the real server, with every optional
argument, and each request is recorded as sent (``Client(on_request=...)``:
method, path, query parameters, body). The recorded requests then go
through tests/api/openapi/validate_requests.js (Ajv, the same schema mapping
as the document's own check): the operation must exist, its query
parameters be declared and valid, its body valid against the request
schema. The test also checks that every operation of the document (but the
dashboard's page) was exercised, and that the validator rejects requests
the document does not allow, so that it can fail.
"""

import json
import os
import subprocess
import tempfile
import unittest

from efeplan import ApiError, Client

import requests_data as data
from server_process import start_for_module

NODE = os.environ.get("EFEPLAN_NODE", "node")
OPENAPI_DIR = os.environ.get("EFEPLAN_OPENAPI_DIR", os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "api", "openapi"))
SERVER = None


def setUpModule():
    global SERVER
    if not os.path.isdir(os.path.join(OPENAPI_DIR, "node_modules", "ajv")):
        raise unittest.SkipTest("run scripts/bootstrap.sh --test (npm ci in tests/api/openapi)")
    SERVER = start_for_module()


def validate(document, requests):
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump({"document": document, "requests": requests}, f)
    try:
        return subprocess.run([NODE, os.path.join(OPENAPI_DIR, "validate_requests.js"), f.name],
                              capture_output=True, text=True, timeout=120)
    finally:
        os.unlink(f.name)


class OpenApiRequestsTest(unittest.TestCase):
    def test_every_request_the_client_sends(self):
        sent = []
        api = Client(SERVER.url, on_request=lambda m, p, q, b: sent.append(
            {"method": m, "path": p, "query": q, "body": b}))
        self.addCleanup(api.close)
        document = api.openapi()
        api.health()
        api.version()
        api.metrics()
        u, y = [0.4, -0.2], [0.5, -0.8]
        api.filter(model=data.LINEAR_MODEL, belief=data.LINEAR_BELIEF, approximation="ET1",
                   control=u, observation=y)
        api.filter(model=data.LINEAR_MODEL, belief=data.LINEAR_BELIEF, approximation="UT",
                   ut={"alpha": 0.5}, steps=[{"control": u, "observation": y}])
        plan = api.plan(data.paper_plan(), initial_controls=[[0, 0]] * 5,
                        response={"steps": True, "gradient": True})
        api.plan(data.paper_plan(), objective="EFE1", response={"steps": False})
        efe_req = {k: data.paper_plan()[k] for k in ("model", "belief", "goal", "objective")}
        api.efe(efe_req, controls=plan["controls"], response={"steps": False})
        api.landscape(model=data.PAPER_MODEL, goal=data.PAPER_GOAL,
                      cov=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
                      base_state=[0, 0, 0, 0], x={"min": -1, "max": 1, "n": 3},
                      y={"min": -1, "max": 1, "n": 3}, objectives=["EFE2", "EFER"],
                      components=True)
        api.capabilities()
        api.moments(model=data.PAPER_MODEL, belief=data.PAPER_BELIEF,
                    approximations=["ET1", "UT"], ut={"alpha": 0.5},
                    reference={"samples": 1000, "seed": 2})
        run = api.run(data.small_run(repetitions=2, steps=2), timeout=120)
        # A run's belief under its one name (scenario.belief), and under the
        # deprecated one the document still takes (initial_belief).
        api.run(data.small_run(name="belief", repetitions=1, steps=1),
                scenario={"steps": 1, "belief": data.PAPER_BELIEF}, timeout=120)
        api.run(data.small_run(name="initial_belief", repetitions=1, steps=1),
                scenario={"steps": 1, "initial_belief": data.PAPER_BELIEF}, timeout=120)
        # Cancelled while queued or running, or (on a fast machine) already
        # done: 409. Either way the request was sent.
        long_run = api.create_run(data.small_run(name="to cancel", repetitions=50, steps=30))
        try:
            api.cancel_run(long_run["id"])
        except ApiError as e:
            self.assertEqual(e.status, 409, e)
        sweep = api.create_sweep(name="steps", base=data.small_run(repetitions=1, steps=1),
                                 grid=[{"path": "/scenario/steps", "values": [1, 2]}])
        api.get_sweep(sweep["id"])
        api.list_sweeps(limit=1, offset=0)
        list(api.iter_sweeps(page_size=1))
        api.delete_sweep(sweep["id"])
        api.delete_run(long_run["id"])
        api.run(name="explicit agent", preset="kouw2024", repetitions=1, seed=3,
                lost_threshold=0.4, scenario={"steps": 2, "warm_start": "shift"},
                agents=[{"name": "mine", "objective": {"agent": "EFE2"}, "filter": "ET2"},
                        {"name": "named", "objective": "EFER"}, "EFE1"],
                timeout=120)
        api.list_runs(limit=5, offset=0)
        api.list_runs(status="done", name="explicit agent", limit=1, offset=1)
        list(api.iter_runs(status="done", page_size=1))
        api.trajectories(run["id"], agent="EFE1", rep=1, limit=1, offset=0)
        list(api.iter_trajectories(run["id"], agent="EFE2", page_size=1))
        api.delete_run(run["id"])
        # An agent: created with every field, stepped with and without an
        # observation, read, listed, its history paged, deleted.
        agent = api.create_agent(data.paper_plan(), name="robot", filter="ET2",
                                 constraints={"keep_out": [{"center": [0, 0], "radius": 0.3}],
                                              "max_probability": 0.05},
                                 initial_controls=[[0, 0]] * 5)
        api.step_agent(agent["id"], [0.5, -0.8], control=agent["control"], index=1,
                       true_state=[0.1, 0.2, 0, 0], time_budget_ms=50, response="full")
        api.step_agent(agent["id"], None, response={"plan": True, "filter": True, "time_ms": True})
        api.get_agent(agent["id"])
        api.list_agents(limit=1, offset=0)
        list(api.iter_agents(page_size=1))
        api.agent_history(agent["id"], limit=1, offset=1)
        list(api.iter_agent_history(agent["id"], page_size=1))
        api.delete_agent(agent["id"])

        result = validate(document, sent)
        self.assertEqual(result.returncode, 0, result.stdout + result.stderr)
        self.assertRegex(result.stdout, r"\n%d passed, 0 failed\n" % len(sent))

        # Every operation of the document was sent (the dashboard's page is
        # not the client's).
        def template(path):
            for t in document["paths"]:
                ts, ps = t.split("/"), path.split("/")
                if len(ts) == len(ps) and all(a == b or a.startswith("{")
                                              for a, b in zip(ts, ps)):
                    if t == path or "{" in t:
                        return t
            return None

        exercised = {(r["method"].lower(), template(r["path"])) for r in sent}
        for path, item in document["paths"].items():
            for method in item:
                if method == "parameters" or (method, path) == ("get", "/"):
                    continue
                self.assertIn((method, path), exercised)

    def test_the_validator_rejects_what_the_document_does_not_allow(self):
        with Client(SERVER.url) as api:
            document = api.openapi()
        wrong = [
            {"method": "GET", "path": "/v1/runs", "query": {"colour": "red"}, "body": None},
            {"method": "GET", "path": "/v1/runs", "query": {"limit": "0"}, "body": None},
            {"method": "POST", "path": "/v1/plan", "query": {}, "body": {"horizon": 5}},
            {"method": "POST", "path": "/v1/nothing", "query": {}, "body": {}},
            {"method": "GET", "path": "/v1/version", "query": {}, "body": {"a": 1}},
        ]
        result = validate(document, wrong)
        self.assertNotEqual(result.returncode, 0)
        self.assertIn("0 passed, %d failed" % len(wrong), result.stdout)


if __name__ == "__main__":
    unittest.main()
