-- wrk script: POST /v1/plan with the paper's first planning step (Section 5,
-- the kouw2024 set-up): belief N([0, -1, 0, 0], 0.5 I), range-bearing station
-- at the origin with R = 1e-3 I, goal prior N(g([0, 1, 0, 0]), 0.5 I), EFE2
-- (ET2 with ambiguity, eta = 1e-8, bearings as plain numbers), horizon 5,
-- controls in [-1, 1], LD_LBFGS from zeros.
--
-- Usage: wrk -t2 -c16 -d10s --latency -s bench/wrk/plan.lua http://127.0.0.1:PORT/v1/plan
-- An API key, if the server has one: EFEPLAN_API_KEY in wrk's environment.

wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
local key = os.getenv("EFEPLAN_API_KEY")
if key ~= nil and key ~= "" then
  wrk.headers["Authorization"] = "Bearer " .. key
end
wrk.body = [=[
{"model": {"dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
           "sensor": {"type": "range_bearing", "station": [0, 0],
                      "R": [[0.001, 0], [0, 0.001]]}},
 "belief": {"mean": [0, -1, 0, 0],
            "cov": [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]},
 "goal": {"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]},
 "objective": {"approximation": "ET2", "ambiguity": true, "control_precision": 1e-8,
               "wrap_angles": false},
 "horizon": 5,
 "control_bounds": {"lower": [-1, -1], "upper": [1, 1]},
 "solver": {"algorithm": "LD_LBFGS", "max_evaluations": 1000, "relative_tolerance": 1e-8}}
]=]
