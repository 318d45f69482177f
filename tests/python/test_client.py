"""The Python client (clients/python) against the real efeplan-server."""

import http.client
import json
import math
import socket
import time
import unittest

import efeplan
from efeplan import Client

import requests_data as data
from server_process import start_for_module

SERVER = None


def setUpModule():
    global SERVER
    SERVER = start_for_module()


def close(a, b, tol=1e-9):
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


class ServiceTest(unittest.TestCase):
    def setUp(self):
        self.api = Client(SERVER.url)
        self.addCleanup(self.api.close)

    def test_health_version_openapi(self):
        self.assertEqual(self.api.health(), {"status": "ok"})
        v = self.api.version()
        self.assertIn("version", v)
        doc = self.api.openapi()
        self.assertEqual(doc["openapi"], "3.0.3")
        self.assertIn("/v1/runs/{id}/trajectories", doc["paths"])
        self.assertIn("efeplan_uptime_seconds", self.api.metrics())

    def test_one_connection_is_kept_alive(self):
        for _ in range(5):
            self.api.health()
        self.assertEqual(self.api.connections_opened, 1)

        # The server counts this client's single connection (once those of
        # earlier tests, closed, have been noticed: bounded polling).
        def open_connections():
            text = self.api.metrics()
            gauge = [line for line in text.splitlines()
                     if line.startswith("efeplan_http_open_connections ")]
            self.assertEqual(len(gauge), 1, text)
            return float(gauge[0].split()[1])

        deadline = time.monotonic() + 10
        while open_connections() != 1.0 and time.monotonic() < deadline:
            time.sleep(0.05)
        self.assertEqual(open_connections(), 1.0)
        self.assertEqual(self.api.connections_opened, 1)

    def test_transport_error_when_nothing_listens(self):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        with Client("http://127.0.0.1:%d" % port, timeout=5) as c:
            with self.assertRaises(efeplan.TransportError):
                c.health()

    def test_bad_base_url(self):
        with self.assertRaises(ValueError):
            Client("ftp://example")


class ComputeTest(unittest.TestCase):
    def setUp(self):
        self.api = Client(SERVER.url)
        self.addCleanup(self.api.close)

    def test_filter_is_the_kalman_filter_for_a_linear_model(self):
        u, y = [0.4, -0.2], [0.5, -0.8]
        out = self.api.filter(model=data.LINEAR_MODEL, belief=data.LINEAR_BELIEF,
                              approximation="ET1", control=u, observation=y)
        (pm, pp), (m, p), innovation = data.kalman_step(data.LINEAR_BELIEF["mean"],
                                                        data.LINEAR_BELIEF["cov"], u, y)
        step = out["steps"][0]
        for i in range(4):
            self.assertTrue(close(step["predicted"]["mean"][i], pm[i]), (i, step, pm))
            self.assertTrue(close(out["posterior"]["mean"][i], m[i]), (i, out, m))
            for j in range(4):
                self.assertTrue(close(step["predicted"]["cov"][i][j], pp[i][j]))
                self.assertTrue(close(out["posterior"]["cov"][i][j], p[i][j]))
        for i in range(2):
            self.assertTrue(close(step["innovation"][i], innovation[i]))

    def test_plan_then_efe_of_its_controls(self):
        req = data.paper_plan()
        plan = self.api.plan(req, response={"steps": False, "gradient": False})
        self.assertNotIn("steps", plan)
        self.assertEqual(len(plan["controls"]), 5)
        efe_req = {k: req[k] for k in ("model", "belief", "goal", "objective")}
        efe = self.api.efe(efe_req, controls=plan["controls"])
        # The same controls through the other endpoint: the same EFE.
        self.assertTrue(close(efe["efe"]["total"], plan["efe"]["total"], 1e-12))
        parts = efe["efe"]
        self.assertTrue(close(parts["total"], parts["risk"] + parts["ambiguity"] +
                              parts["control"], 1e-9))
        self.assertEqual(len(efe["gradient"]), 5)

    def test_landscape_minimizer_is_the_least_grid_value(self):
        out = self.api.landscape(model=data.PAPER_MODEL, goal=data.PAPER_GOAL,
                                 cov=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
                                 x={"min": -1.5, "max": 1.5, "n": 15},
                                 y={"min": -0.8, "max": 2.2, "n": 13},
                                 objectives=["EFE2"])
        grid = out["values"]["EFE2"]
        best = min((v, i, j) for i, row in enumerate(grid) for j, v in enumerate(row)
                   if v is not None)
        m = out["minimizers"]["EFE2"]
        self.assertEqual(m["value"], best[0])
        self.assertEqual(m["x"], out["x"][best[1]])
        self.assertEqual(m["y"], out["y"][best[2]])

    def test_an_agents_name_is_an_objective_everywhere(self):
        as_object = self.api.plan(data.paper_plan(), objective={"agent": "EFE2"},
                                  response={"steps": False})
        as_name = self.api.plan(data.paper_plan(), objective="EFE2", response={"steps": False})
        self.assertEqual(as_name, as_object | {"solver": as_name["solver"]})
        self.assertEqual(as_name["controls"], as_object["controls"])
        efe_req = {k: data.paper_plan()[k] for k in ("model", "belief", "goal")}
        a = self.api.efe(efe_req, objective="EFER", controls=as_name["controls"])
        b = self.api.efe(efe_req, objective={"agent": "EFER"}, controls=as_name["controls"])
        self.assertEqual(a, b)
        with self.assertRaises(efeplan.ValidationError) as cm:
            self.api.plan(data.paper_plan(), objective=2)
        self.assertEqual((cm.exception.code, cm.exception.path), ("wrong_type", "/objective"))
        for form in ('"EFE2"', '{"agent"', '{"approximation"'):
            self.assertIn(form, cm.exception.message)
        with self.assertRaises(efeplan.ValidationError) as cm:
            self.api.plan(data.paper_plan(), objective="EFE9")
        self.assertEqual((cm.exception.code, cm.exception.path), ("unknown_value", "/objective"))

    @unittest.skipUnless(efeplan.HAVE_NUMPY, "numpy is not installed")
    def test_arrays(self):
        import numpy as np
        with Client(SERVER.url, arrays=True) as c:
            out = c.filter(model=data.LINEAR_MODEL, belief=data.LINEAR_BELIEF,
                           approximation="ET1", control=[0.4, -0.2], observation=[0.5, -0.8])
        plain = self.api.filter(model=data.LINEAR_MODEL, belief=data.LINEAR_BELIEF,
                                approximation="ET1", control=[0.4, -0.2],
                                observation=[0.5, -0.8])
        cov = out["posterior"]["cov"]
        self.assertIsInstance(cov, np.ndarray)
        self.assertEqual(cov.shape, (4, 4))
        np.testing.assert_array_equal(cov, np.array(plain["posterior"]["cov"]))
        self.assertIsInstance(out["steps"], list)  # a list of objects stays a list
        self.assertIsInstance(out["steps"][0]["neg_log_evidence"], float)

    def test_to_arrays_leaves_what_is_not_numeric(self):
        if not efeplan.HAVE_NUMPY:
            with self.assertRaises(ImportError):
                efeplan.to_arrays([1, 2])
            return
        v = efeplan.to_arrays({"a": [[1, 2], [3, 4]], "b": [1, None], "c": [[1], [2, 3]],
                               "d": [], "e": "x", "f": [True, False]})
        self.assertEqual(v["a"].shape, (2, 2))
        self.assertEqual(v["b"], [1, None])
        self.assertEqual([x.tolist() for x in v["c"]], [[1], [2, 3]])
        self.assertEqual(v["d"], [])
        self.assertEqual(v["e"], "x")
        self.assertEqual(v["f"], [True, False])


class ErrorTest(unittest.TestCase):
    def setUp(self):
        self.api = Client(SERVER.url)
        self.addCleanup(self.api.close)

    def test_validation_error_carries_status_code_and_pointer(self):
        with self.assertRaises(efeplan.ValidationError) as cm:
            self.api.plan(horizon=0)
        e = cm.exception
        self.assertEqual((e.status, e.code, e.path), (422, "missing_field", "/model"))
        self.assertIn("model", e.message)
        self.assertEqual(e.details[0], efeplan.ErrorDetail("missing_field", e.message, "/model"))
        self.assertTrue(e.request_id)
        self.assertIsInstance(e, efeplan.ApiError)

    def test_wrong_type_deep_in_the_body(self):
        req = data.paper_plan()
        req["belief"]["cov"][1][1] = "x"
        with self.assertRaises(efeplan.ValidationError) as cm:
            self.api.plan(req)
        self.assertEqual(cm.exception.path, "/belief/cov/1/1")

    def test_every_independent_mistake_of_a_body_in_one_answer(self):
        req = data.paper_plan()
        req["colour"] = "red"                       # unknown field
        req["belief"]["cov"][1][1] = "x"            # wrong type deep in the belief
        req["objective"] = {"agent": "EFE9"}        # unknown agent
        req["horizon"] = 0                          # out of range
        req["response"] = {"steps": 1}              # wrong type
        with self.assertRaises(efeplan.ValidationError) as cm:
            self.api.plan(req)
        e = cm.exception
        self.assertEqual([d.path for d in e.details],
                         ["/colour", "/belief/cov/1/1", "/objective/agent", "/response/steps",
                          "/horizon"])
        self.assertEqual([d.code for d in e.details],
                         ["unknown_field", "wrong_type", "unknown_value", "wrong_type",
                          "out_of_range"])
        self.assertEqual((e.code, e.path), ("unknown_field", "/colour"))
        # Each mistake alone is answered with the same code and path.
        for d in e.details:
            one = data.paper_plan()
            if d.path == "/colour":
                one["colour"] = "red"
            elif d.path == "/belief/cov/1/1":
                one["belief"]["cov"][1][1] = "x"
            elif d.path == "/objective/agent":
                one["objective"] = {"agent": "EFE9"}
            elif d.path == "/horizon":
                one["horizon"] = 0
            else:
                one["response"] = {"steps": 1}
            with self.assertRaises(efeplan.ValidationError) as single:
                self.api.plan(one)
            self.assertEqual((single.exception.code, single.exception.path), (d.code, d.path))
            self.assertEqual(len(single.exception.details), 1)

    def test_fields_that_need_the_model_wait_for_a_valid_model(self):
        with self.assertRaises(efeplan.ValidationError) as cm:
            self.api.plan(model={"dynamics": {}}, horizon=0, colour=1, x=2)
        paths = [d.path for d in cm.exception.details]
        self.assertEqual(paths[:2], ["/colour", "/x"])
        self.assertIn("/belief", paths)  # looked for, not checked against the model
        self.assertIn("/goal", paths)
        self.assertIn("/objective", paths)
        self.assertTrue(any(p.startswith("/model/") for p in paths), paths)

    def test_details_are_capped(self):
        with self.assertRaises(efeplan.ValidationError) as cm:
            self.api.filter({"f%d" % i: i for i in range(30)})
        self.assertEqual(len(cm.exception.details), 20)

    def test_not_found(self):
        with self.assertRaises(efeplan.NotFound) as cm:
            self.api.get_run("0123456789abcdef")
        self.assertEqual((cm.exception.status, cm.exception.code), (404, "not_found"))

    def test_the_connection_survives_errors(self):
        for _ in range(3):
            with self.assertRaises(efeplan.ValidationError):
                self.api.plan(horizon=0)
        self.assertEqual(self.api.health(), {"status": "ok"})
        self.assertEqual(self.api.connections_opened, 1)

    def test_raw_request_does_not_raise(self):
        r = self.api.request("GET", "/v1/nothing-here")
        self.assertEqual(r.status, 404)
        self.assertEqual(r.json()["error"]["code"], "not_found")


class RunTest(unittest.TestCase):
    def setUp(self):
        self.api = Client(SERVER.url)
        self.addCleanup(self.api.close)

    def test_run_waited_for_with_progress_and_paged_trajectories(self):
        seen = []
        run = self.api.run(data.small_run(repetitions=3, steps=4), timeout=120,
                           progress=lambda r: seen.append(dict(r["progress"], status=r["status"])))
        self.assertEqual(run["status"], "done")
        self.assertEqual(run["progress"], {"completed": 6, "total": 6})
        self.assertEqual(set(run["summary"]), {"EFE1", "EFE2"})
        self.assertTrue(seen)
        self.assertEqual(seen[-1]["completed"], 6)
        done = [s["completed"] for s in seen]
        self.assertEqual(done, sorted(done))  # never backwards

        pages = self.api.trajectories(run["id"], limit=4)
        self.assertEqual((pages["total"], len(pages["trajectories"]), pages["next_offset"]),
                         (6, 4, 4))
        every = list(self.api.iter_trajectories(run["id"], page_size=4))
        self.assertEqual(sorted((t["agent"], t["rep"]) for t in every),
                         sorted((a, r) for a in ("EFE1", "EFE2") for r in range(3)))
        one_page = self.api.trajectories(run["id"], limit=200)["trajectories"]
        key = lambda t: (t["agent"], t["rep"])  # noqa: E731
        self.assertEqual(sorted(every, key=key), sorted(one_page, key=key))
        efe2 = list(self.api.iter_trajectories(run["id"], agent="EFE2", page_size=1))
        self.assertEqual([t["rep"] for t in efe2], [0, 1, 2])
        self.assertEqual({t["agent"] for t in efe2}, {"EFE2"})
        trial = efe2[0]
        self.assertEqual(len(trial["true_states"]), 5)  # steps + 1
        # The summary's mean final distance is the mean over the trials'
        # last true positions to the goal position (the preset's [0, 1]).
        finals = [math.hypot(t["true_states"][-1][0] - 0.0, t["true_states"][-1][1] - 1.0)
                  for t in efe2]
        self.assertTrue(close(run["summary"]["EFE2"]["final_distance_mean"],
                              sum(finals) / len(finals), 1e-9))

    def test_wait_timeout(self):
        created = self.api.create_run(data.small_run(repetitions=50, steps=30))
        self.addCleanup(lambda: self.api.delete_run(created["id"]))
        with self.assertRaises(efeplan.WaitTimeout) as cm:
            self.api.wait_run(created["id"], timeout=0.0)
        self.assertEqual(cm.exception.run["id"], created["id"])

    def test_list_iterate_and_delete(self):
        ids = [self.api.run(data.small_run(name="list-%d" % i, repetitions=1, steps=1),
                            timeout=60)["id"] for i in range(3)]
        listed = [r["id"] for r in self.api.iter_runs(page_size=2)]
        for i in ids:
            self.assertIn(i, listed)
        self.assertEqual(len(listed), len(set(listed)))
        self.assertEqual(len(listed), self.api.list_runs(limit=1)["total"])
        self.api.delete_run(ids[0])
        with self.assertRaises(efeplan.NotFound):
            self.api.get_run(ids[0])
        with self.assertRaises(efeplan.NotFound):
            self.api.delete_run(ids[0])


class QueryTest(unittest.TestCase):
    """Query parameters are validated like body fields, and the list
    routes filter for real."""

    def setUp(self):
        self.api = Client(SERVER.url)
        self.addCleanup(self.api.close)

    def test_runs_filtered_by_status_and_name(self):
        done = [self.api.run(data.small_run(name="filter-me", repetitions=1, steps=1),
                             timeout=60)["id"] for _ in range(2)]
        other = self.api.run(data.small_run(name="filter-other", repetitions=1, steps=1),
                             timeout=60)["id"]
        mine = [r["id"] for r in self.api.iter_runs(name="filter-me", page_size=1)]
        self.assertEqual(mine, done[::-1])  # newest first
        page = self.api.list_runs(name="filter-me", limit=1)
        self.assertEqual((page["total"], page["next_offset"]), (2, 1))
        self.assertIsNone(self.api.list_runs(name="filter-me", limit=1, offset=1)["next_offset"])
        # By status: exactly the runs of the unfiltered listing that have it.
        all_runs = list(self.api.iter_runs(page_size=3))
        for status in ("done", "cancelled", "queued"):
            listed = list(self.api.iter_runs(status=status, page_size=2))
            self.assertEqual({r["status"] for r in listed} - {status}, set())
            self.assertEqual(sorted(r["id"] for r in listed),
                             sorted(r["id"] for r in all_runs if r["status"] == status))
        both = self.api.list_runs(status="done", name="filter-other")
        self.assertEqual([r["id"] for r in both["runs"]], [other])
        self.assertEqual(self.api.list_runs(status="failed", name="filter-other")["runs"], [])

    def test_unknown_parameter_is_refused_with_its_name(self):
        for path in ("/v1/runs", "/v1/version", "/v1/runs/abc"):
            r = self.api.request("GET", path, query={"colour": "red"})
            self.assertEqual(r.status, 422, path)
            err = r.json()["error"]
            self.assertEqual((err["code"], err["path"]), ("unknown_field", "?colour"), path)
        with self.assertRaises(efeplan.ValidationError) as cm:
            self.api._call("POST", "/v1/plan", query={"probe": 1}, body=data.paper_plan())
        self.assertEqual(cm.exception.path, "?probe")

    def test_every_mistake_of_a_query_in_one_answer(self):
        r = self.api.request("GET", "/v1/runs", query={"status": "finished", "limit": "0",
                                                       "offset": "x", "colour": "red"})
        self.assertEqual(r.status, 422)
        err = r.json()["error"]
        got = sorted((d["path"], d["code"]) for d in err["details"])
        self.assertEqual(got, [("?colour", "unknown_field"), ("?limit", "out_of_range"),
                               ("?offset", "not_an_integer"), ("?status", "unknown_value")])
        self.assertEqual((err["code"], err["path"]),
                         (err["details"][0]["code"], err["details"][0]["path"]))
        self.assertIn("queued, running, done, failed, cancelled",
                      [d for d in err["details"] if d["path"] == "?status"][0]["message"])
        with self.assertRaises(efeplan.ValidationError) as cm:
            self.api.trajectories("abc", rep=-1, limit=201)
        self.assertEqual(sorted(d.path for d in cm.exception.details), ["?limit", "?rep"])

    def test_repeated_parameter(self):
        conn = http.client.HTTPConnection("127.0.0.1", SERVER.port, timeout=10)
        self.addCleanup(conn.close)
        conn.request("GET", "/v1/runs?limit=1&limit=2")
        r = conn.getresponse()
        self.assertEqual(r.status, 422)
        err = json.loads(r.read())["error"]
        self.assertEqual((err["code"], err["path"]), ("duplicate_field", "?limit"))


class ReconnectTest(unittest.TestCase):
    """A server that closes a connection after two requests: the client
    opens a new one and no request is lost."""

    @classmethod
    def setUpClass(cls):
        from server_process import ServerProcess
        cls.server = ServerProcess("--keep-alive-max", "2")
        cls.addClassCleanup(cls.server.stop)
        cls.server.start()

    def test_reconnects(self):
        with Client(self.server.url) as c:
            for _ in range(5):
                self.assertEqual(c.health(), {"status": "ok"})
            self.assertEqual(c.connections_opened, 3)


class ApiKeyTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        from server_process import ServerProcess
        cls.server = ServerProcess("--api-key", "s3cret")
        cls.addClassCleanup(cls.server.stop)
        cls.server.start()

    def test_key(self):
        with Client(self.server.url) as anonymous:
            self.assertEqual(anonymous.health(), {"status": "ok"})  # open route
            with self.assertRaises(efeplan.Unauthorized) as cm:
                anonymous.version()
            self.assertEqual((cm.exception.status, cm.exception.code), (401, "unauthorized"))
        with Client(self.server.url, api_key="wrong") as wrong:
            with self.assertRaises(efeplan.Unauthorized):
                wrong.list_runs()
        with Client(self.server.url, api_key="s3cret") as ok:
            self.assertIn("version", ok.version())
            self.assertEqual(ok.list_runs()["runs"], [])


if __name__ == "__main__":
    unittest.main()
