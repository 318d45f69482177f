// GET /v1/openapi.json: an OpenAPI 3.0.3 description of every endpoint of
// the v1 contract, with the limits this server was started with. The request
// examples are the paper's first planning step (Section 5) and its Figure 2;
// the response examples are what this build's endpoint functions answer to
// them, computed once per process, so the examples cannot drift from the code.
#include <string>

#include "efeplan/api/api.hpp"
#include "field.hpp"

namespace efeplan::api {

namespace {

// The document without limits and examples. Schemas of request bodies reject
// unknown fields (additionalProperties: false), as the server does; response
// schemas allow additive fields.
constexpr const char* kDocument = R"json(
{
  "openapi": "3.0.3",
  "info": {
    "title": "efeplan",
    "version": "1",
    "description": "Plans robot trajectories by minimising expected free energy (EFE) under non-linear sensors (Kouw 2024, 'Planning to avoid ambiguous states through Gaussian approximations to non-linear sensors in active inference agents').\n\nAll bodies are JSON. Vectors are arrays of numbers, matrices are arrays of rows. Every number must be finite and within the range of a double. Integer fields accept integral numbers (3 or 3.0) and reject 3.7. Unknown fields are rejected with 422 `unknown_field`; a field present with the wrong type (including null) is rejected, never defaulted; a repeated key is rejected with 422 `duplicate_field`.\n\nErrors are `{\"error\": {\"code\", \"message\", \"path\"}}` where `path` is a JSON pointer (RFC 6901) to the offending field when there is one. Codes: 400 `invalid_json`, `not_an_object`, `nesting_too_deep`, `invalid_body`, `bad_request`; 401 `unauthorized`; 404 `not_found`; 405 `method_not_allowed`; 413 `body_too_large`; 414 `uri_too_long`; 422 `missing_field`, `unknown_field`, `duplicate_field`, `conflicting_fields`, `wrong_type`, `not_finite`, `number_out_of_range`, `not_an_integer`, `out_of_range`, `wrong_dimension`, `not_symmetric`, `not_positive_definite`, `not_positive_semidefinite`, `unknown_value`, `duplicate_value`, `limit_exceeded`, `invalid_bounds`, `invalid_value`, `singular_sensor`, `numerical_failure`, `plan_failed`; 429 or 503 (`queue_full`, `unavailable`, `database_busy`, with Retry-After) when the server is saturated or stopping, the request not started; 500 `internal_error` (a bug: the detail is in the server log under the request id).\n\nCovariances must be symmetric to a relative 1e-9 (|S - S^T| <= 1e-9 max(1, max|S|) entrywise) and positive definite (Q and MPC cost matrices: positive semi-definite). Dimensions: 2 <= D_x <= 12, 1 <= D_u <= 6, D_y <= 16 (up to 8 beacons).",
    "license": {"name": "see the repository"}
  },
  "servers": [{"url": "/"}],
  "tags": [
    {"name": "service", "description": "Health, version, this document, metrics"},
    {"name": "planning", "description": "Filtering, expected free energy, planning, landscapes"},
    {"name": "runs", "description": "Closed-loop Monte Carlo experiments stored in SQLite"}
  ],
  "paths": {
    "/healthz": {
      "get": {
        "tags": ["service"], "operationId": "health", "summary": "Liveness and database check",
        "description": "Never needs the API key.",
        "security": [],
        "responses": {
          "200": {"description": "The server can serve and its database answers",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Health"},
                                                    "example": {"status": "ok"}}}},
          "503": {"$ref": "#/components/responses/Unavailable"}
        }
      }
    },
    "/v1/version": {
      "get": {
        "tags": ["service"], "operationId": "version", "summary": "Name, version, build type, library versions",
        "responses": {
          "200": {"description": "Version information",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/VersionInfo"}}}},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      }
    },
    "/v1/openapi.json": {
      "get": {
        "tags": ["service"], "operationId": "openapi", "summary": "This document",
        "responses": {
          "200": {"description": "The OpenAPI 3.0.3 document of every endpoint",
                  "content": {"application/json": {"schema": {"type": "object"}}}},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      }
    },
    "/v1/filter": {
      "post": {
        "tags": ["planning"], "operationId": "filter", "summary": "One or more predict + correct steps",
        "description": "Predicts with the linear dynamics and corrects with the chosen Gaussian approximation of the sensor. Give one step (`control`, `observation`) or a list of `steps`. Angular innovations are wrapped into (-pi, pi].",
        "requestBody": {"required": true, "content": {"application/json": {"schema": {"$ref": "#/components/schemas/FilterRequest"}}}},
        "responses": {
          "200": {"description": "Per step: predicted and posterior beliefs, innovation, negative log evidence",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/FilterResponse"}}}},
          "400": {"$ref": "#/components/responses/BadRequest"},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "413": {"$ref": "#/components/responses/PayloadTooLarge"},
          "422": {"$ref": "#/components/responses/Unprocessable"},
          "429": {"$ref": "#/components/responses/TooManyRequests"},
          "503": {"$ref": "#/components/responses/Unavailable"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      }
    },
    "/v1/efe": {
      "post": {
        "tags": ["planning"], "operationId": "efe", "summary": "Expected free energy of given controls, per step, with its gradient",
        "description": "Evaluates the EFE of the control sequence (T rows of D_u) from the belief: per step t the predicted state N(m_t, S_t), the observation moments of the approximation, the risk (KL to the goal prior), the ambiguity (Lemma 1, computed from its definition; for UT it varies with the state) and the control prior term. `gradient` is d total / d controls, the shape of `controls`.",
        "requestBody": {"required": true, "content": {"application/json": {"schema": {"$ref": "#/components/schemas/EfeRequest"}}}},
        "responses": {
          "200": {"description": "Totals, gradient and per-step terms",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/EfeResponse"}}}},
          "400": {"$ref": "#/components/responses/BadRequest"},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "413": {"$ref": "#/components/responses/PayloadTooLarge"},
          "422": {"$ref": "#/components/responses/Unprocessable"},
          "429": {"$ref": "#/components/responses/TooManyRequests"},
          "503": {"$ref": "#/components/responses/Unavailable"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      }
    },
    "/v1/plan": {
      "post": {
        "tags": ["planning"], "operationId": "plan", "summary": "The MAP control sequence of Eq. (MAP)",
        "description": "Minimises the EFE (or the MPC cost) over the control box with gradient-based NLopt algorithms on the exact gradient; by default from several deterministic starts with a saddle-point escape (see SolverOptions). The response is the /v1/efe response for the returned plan plus `controls` and a solver report whose `status` is `converged` only when the box-constrained first-order conditions hold at the returned controls. The best plan found is returned when the search stops for another reason (the budget, the time limit, a stall, roundoff; `converged` false); 422 `plan_failed` when no usable point was found.",
        "requestBody": {"required": true, "content": {"application/json": {"schema": {"$ref": "#/components/schemas/PlanRequest"}}}},
        "responses": {
          "200": {"description": "The plan, its EFE breakdown and gradient, and the solver report",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/PlanResponse"}}}},
          "400": {"$ref": "#/components/responses/BadRequest"},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "413": {"$ref": "#/components/responses/PayloadTooLarge"},
          "422": {"$ref": "#/components/responses/Unprocessable"},
          "429": {"$ref": "#/components/responses/TooManyRequests"},
          "503": {"$ref": "#/components/responses/Unavailable"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      }
    },
    "/v1/landscape": {
      "post": {
        "tags": ["planning"], "operationId": "landscape", "summary": "EFE over a grid of positions (Figure 2)",
        "description": "The value at a grid point is the risk (+ the ambiguity where the objective has it) of the Gaussian approximation at mean = `base_state` with its first two components replaced by the point, covariance = `cov`. `values[name][i][j]` is the value at (x_i, y_j); points where it is not defined (at a sensor station) are null and counted in `undefined_points`.",
        "requestBody": {"required": true, "content": {"application/json": {"schema": {"$ref": "#/components/schemas/LandscapeRequest"}}}},
        "responses": {
          "200": {"description": "Grid axes, values per objective and their minimisers",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/LandscapeResponse"}}}},
          "400": {"$ref": "#/components/responses/BadRequest"},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "413": {"$ref": "#/components/responses/PayloadTooLarge"},
          "422": {"$ref": "#/components/responses/Unprocessable"},
          "429": {"$ref": "#/components/responses/TooManyRequests"},
          "503": {"$ref": "#/components/responses/Unavailable"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      }
    },
    "/v1/runs": {
      "post": {
        "tags": ["runs"], "operationId": "createRun", "summary": "Start a closed-loop Monte Carlo experiment",
        "description": "Validates the request, stores the run with its normalised config (preset expanded, every default filled) and that config's SHA-256, and answers 202 at once; a worker then simulates every agent and repetition. Repetition r of every agent uses the same noise draws (derive_seed(seed, r)), so the same request and seed give the same numbers. `preset` fills the scenario; fields given in `scenario` replace the preset's (a `model` object replaces the preset model's `dynamics` and/or `sensor`). An agent is a shorthand name (under preset kouw2024: the paper's agents, angles in the risk as plain numbers) or an object.",
        "requestBody": {"required": true, "content": {"application/json": {"schema": {"$ref": "#/components/schemas/RunRequest"}}}},
        "responses": {
          "202": {"description": "Accepted and queued",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/RunCreated"}}}},
          "400": {"$ref": "#/components/responses/BadRequest"},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "413": {"$ref": "#/components/responses/PayloadTooLarge"},
          "422": {"$ref": "#/components/responses/Unprocessable"},
          "429": {"$ref": "#/components/responses/TooManyRequests"},
          "503": {"$ref": "#/components/responses/Unavailable"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      },
      "get": {
        "tags": ["runs"], "operationId": "listRuns", "summary": "Stored runs, newest first, paged",
        "parameters": [
          {"name": "limit", "in": "query", "required": false, "description": "Page size",
           "schema": {"type": "integer", "minimum": 1, "maximum": 100, "default": 20}},
          {"name": "offset", "in": "query", "required": false, "description": "Runs to skip",
           "schema": {"type": "integer", "minimum": 0, "default": 0}}
        ],
        "responses": {
          "200": {"description": "One page of runs (without their configs)",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/RunList"}}}},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "422": {"$ref": "#/components/responses/Unprocessable"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      }
    },
    "/v1/runs/{id}": {
      "parameters": [{"$ref": "#/components/parameters/RunId"}],
      "get": {
        "tags": ["runs"], "operationId": "getRun", "summary": "One run: status, progress, config, summary",
        "responses": {
          "200": {"description": "The run",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Run"}}}},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "404": {"$ref": "#/components/responses/NotFound"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      },
      "delete": {
        "tags": ["runs"], "operationId": "deleteRun", "summary": "Remove a run (cancels it if still running)",
        "description": "A queued or running run is cancelled within about 100 ms of its current planning step, then removed with its trajectories.",
        "responses": {
          "204": {"description": "Removed"},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "404": {"$ref": "#/components/responses/NotFound"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      }
    },
    "/v1/runs/{id}/trajectories": {
      "parameters": [{"$ref": "#/components/parameters/RunId"}],
      "get": {
        "tags": ["runs"], "operationId": "getTrajectories", "summary": "A run's trajectories",
        "parameters": [
          {"name": "agent", "in": "query", "required": false, "description": "Only this agent", "schema": {"type": "string"}},
          {"name": "rep", "in": "query", "required": false, "description": "Only this repetition (0-based)", "schema": {"type": "integer", "minimum": 0}}
        ],
        "responses": {
          "200": {"description": "The stored trajectories, per agent and repetition",
                  "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Trajectories"}}}},
          "401": {"$ref": "#/components/responses/Unauthorized"},
          "404": {"$ref": "#/components/responses/NotFound"},
          "422": {"$ref": "#/components/responses/Unprocessable"},
          "500": {"$ref": "#/components/responses/InternalError"}
        }
      }
    },
    "/metrics": {
      "get": {
        "tags": ["service"], "operationId": "metrics", "summary": "Prometheus metrics",
        "description": "Prometheus text exposition format 0.0.4: requests by route and status, a latency histogram, runs by status, queue depth.",
        "security": [],
        "responses": {
          "200": {"description": "Metrics", "content": {"text/plain": {"schema": {"type": "string"}}}}
        }
      }
    },
    "/": {
      "get": {
        "tags": ["service"], "operationId": "dashboard", "summary": "The dashboard",
        "description": "The dashboard's static files are served from the web root and never need the API key.",
        "security": [],
        "responses": {
          "200": {"description": "The dashboard page", "content": {"text/html": {"schema": {"type": "string"}}}},
          "404": {"$ref": "#/components/responses/NotFound"}
        }
      }
    }
  },
  "security": [{"bearerAuth": []}],
  "components": {
    "securitySchemes": {
      "bearerAuth": {"type": "http", "scheme": "bearer",
                     "description": "Only when the server is started with --api-key (EFEPLAN_API_KEY): every /v1/ request then needs `Authorization: Bearer <key>`."}
    },
    "parameters": {
      "RunId": {"name": "id", "in": "path", "required": true, "description": "The run's id", "schema": {"type": "string"}}
    },
    "responses": {
      "BadRequest": {"description": "The body is not JSON, not an object, or nests too deeply",
                     "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"},
                       "example": {"error": {"code": "invalid_json", "message": "the body is not valid JSON (byte 1): syntax error while parsing object key - unexpected end of input; expected string literal"}}}}},
      "Unauthorized": {"description": "An API key is configured and the request lacks it",
                       "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}},
      "NotFound": {"description": "No such route or run",
                   "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}},
      "PayloadTooLarge": {"description": "The body is over the configured limit",
                          "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}},
      "Unprocessable": {"description": "JSON that breaks the contract; `path` points at the offending field",
                        "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"},
                          "example": {"error": {"code": "not_positive_definite", "message": "the covariance must be positive definite (its Cholesky factorisation fails)", "path": "/model/sensor/R"}}}}},
      "TooManyRequests": {"description": "The server is saturated; the request was not started",
                          "headers": {"Retry-After": {"description": "Seconds to wait", "schema": {"type": "integer"}}},
                          "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}},
      "Unavailable": {"description": "Saturated or shutting down (or, for /healthz, the database does not answer); the request was not started",
                      "headers": {"Retry-After": {"description": "Seconds to wait", "schema": {"type": "integer"}}},
                      "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}},
      "InternalError": {"description": "A bug: a generic message; the detail is in the server log under the request id",
                        "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}}
    },
    "schemas": {
      "Error": {
        "type": "object", "required": ["error"],
        "properties": {
          "error": {
            "type": "object", "required": ["code", "message"],
            "properties": {
              "code": {"type": "string", "description": "A stable machine-readable code (see the document's description)"},
              "message": {"type": "string"},
              "path": {"type": "string", "description": "JSON pointer (RFC 6901) to the offending field, when there is one"},
              "request_id": {"type": "string", "description": "The request id, as logged (500)"}
            }
          }
        }
      },
      "Health": {"type": "object", "required": ["status"], "properties": {"status": {"type": "string", "enum": ["ok"]}}},
      "VersionInfo": {
        "type": "object", "required": ["name", "version", "build_type", "libraries"],
        "properties": {
          "name": {"type": "string"},
          "version": {"type": "string"},
          "api_version": {"type": "string"},
          "build_type": {"type": "string"},
          "compiler": {"type": "string", "nullable": true},
          "libraries": {"type": "object", "description": "Library versions, null where not known",
                        "additionalProperties": {"type": "string", "nullable": true}}
        }
      },
      "Vector": {"type": "array", "items": {"type": "number"}},
      "Matrix": {"type": "array", "description": "Rows", "items": {"$ref": "#/components/schemas/Vector"}},
      "Point": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
      "Gaussian": {
        "type": "object", "required": ["mean", "cov"], "additionalProperties": false,
        "description": "N(mean, cov); cov symmetric positive definite",
        "properties": {"mean": {"$ref": "#/components/schemas/Vector"}, "cov": {"$ref": "#/components/schemas/Matrix"}}
      },
      "DynamicsMatrices": {
        "type": "object", "required": ["A", "B", "Q"], "additionalProperties": false,
        "description": "x_k = A x_{k-1} + B u_k + e_k, e_k ~ N(0, Q); A is D_x x D_x, B is D_x x D_u, Q symmetric positive semi-definite",
        "properties": {"A": {"$ref": "#/components/schemas/Matrix"}, "B": {"$ref": "#/components/schemas/Matrix"}, "Q": {"$ref": "#/components/schemas/Matrix"}}
      },
      "DynamicsPreset": {
        "type": "object", "required": ["preset"], "additionalProperties": false,
        "description": "The paper's double integrator, Eq. (3): state [x1, x2, v1, v2], control [u1, u2]; Q is built with sigma_i^2",
        "properties": {
          "preset": {"type": "string", "enum": ["double_integrator_2d"]},
          "dt": {"type": "number", "minimum": 0, "exclusiveMinimum": true, "default": 0.5},
          "sigma": {"type": "array", "items": {"type": "number", "minimum": 0}, "minItems": 2, "maxItems": 2, "default": [0.1, 0.1]}
        }
      },
      "Dynamics": {"oneOf": [{"$ref": "#/components/schemas/DynamicsMatrices"}, {"$ref": "#/components/schemas/DynamicsPreset"}]},
      "StationSensor": {
        "type": "object", "required": ["type", "station", "R"], "additionalProperties": false,
        "description": "range_bearing: y = [range, bearing] to the station, bearing = atan2(x2 - s2, x1 - s1) (an angle); range: y = [range]; bearing: y = [bearing]",
        "properties": {
          "type": {"type": "string", "enum": ["range_bearing", "range", "bearing"]},
          "station": {"$ref": "#/components/schemas/Point"},
          "R": {"$ref": "#/components/schemas/Matrix"},
          "min_range": {"type": "number", "minimum": 0, "exclusiveMinimum": true, "default": 1e-9,
                        "description": "Below this distance to a station the sensor's derivatives are not defined (422 singular_sensor)"}
        }
      },
      "BeaconsSensor": {
        "type": "object", "required": ["type", "stations", "R"], "additionalProperties": false,
        "description": "y stacks [range, bearing] for every station in order",
        "properties": {
          "type": {"type": "string", "enum": ["beacons"]},
          "stations": {"type": "array", "items": {"$ref": "#/components/schemas/Point"}, "minItems": 1, "maxItems": 8},
          "R": {"$ref": "#/components/schemas/Matrix"},
          "min_range": {"type": "number", "minimum": 0, "exclusiveMinimum": true, "default": 1e-9}
        }
      },
      "PositionSensor": {
        "type": "object", "required": ["type", "R"], "additionalProperties": false,
        "description": "Linear: y = [x1, x2]",
        "properties": {"type": {"type": "string", "enum": ["position"]}, "R": {"$ref": "#/components/schemas/Matrix"}}
      },
      "Sensor": {
        "description": "Every sensor reads the first two state components as the planar position. R is the D_y x D_y measurement noise covariance (symmetric positive definite).",
        "oneOf": [{"$ref": "#/components/schemas/StationSensor"}, {"$ref": "#/components/schemas/BeaconsSensor"}, {"$ref": "#/components/schemas/PositionSensor"}],
        "discriminator": {"propertyName": "type", "mapping": {
          "range_bearing": "#/components/schemas/StationSensor", "range": "#/components/schemas/StationSensor",
          "bearing": "#/components/schemas/StationSensor", "beacons": "#/components/schemas/BeaconsSensor",
          "position": "#/components/schemas/PositionSensor"}}
      },
      "Model": {
        "type": "object", "required": ["dynamics", "sensor"], "additionalProperties": false,
        "properties": {"dynamics": {"$ref": "#/components/schemas/Dynamics"}, "sensor": {"$ref": "#/components/schemas/Sensor"}}
      },
      "GoalObservation": {
        "type": "object", "required": ["mean", "cov"], "additionalProperties": false,
        "description": "The goal prior p(y | y*) = N(mean, cov) in observation space (D_y, D_y x D_y)",
        "properties": {"mean": {"$ref": "#/components/schemas/Vector"}, "cov": {"$ref": "#/components/schemas/Matrix"}}
      },
      "GoalState": {
        "type": "object", "required": ["state", "cov"], "additionalProperties": false,
        "description": "The goal prior with mean g(state); cov is observation-space (D_y x D_y). The state is also the MPC shorthand's default goal_state.",
        "properties": {"state": {"$ref": "#/components/schemas/Vector"}, "cov": {"$ref": "#/components/schemas/Matrix"}}
      },
      "Goal": {"oneOf": [{"$ref": "#/components/schemas/GoalObservation"}, {"$ref": "#/components/schemas/GoalState"}]},
      "Approximation": {"type": "string", "enum": ["ET1", "ET2", "UT"],
                        "description": "ET1 first-order Taylor, ET2 second-order Taylor, UT unscented transform"},
      "UtParams": {
        "type": "object", "additionalProperties": false,
        "description": "Unscented transform parameters; the sigma-point scale alpha^2 (D_x + kappa) must be positive",
        "properties": {
          "alpha": {"type": "number", "minimum": 0, "exclusiveMinimum": true, "default": 0.001},
          "beta": {"type": "number", "default": 2.0},
          "kappa": {"type": "number", "default": 0.0},
          "sqrt": {"type": "string", "enum": ["symmetric", "cholesky"], "default": "symmetric",
                   "description": "The square root of S for the sigma points: the symmetric root (the paper's Eq. ut_spoints) or the lower Cholesky factor"}
        }
      },
      "ObjectiveExplicit": {
        "type": "object", "required": ["approximation"], "additionalProperties": false,
        "properties": {
          "approximation": {"$ref": "#/components/schemas/Approximation"},
          "ambiguity": {"type": "boolean", "default": true, "description": "false drops the ambiguity term (the paper's EFER)"},
          "control_precision": {"type": "number", "minimum": 0, "exclusiveMinimum": true, "default": 1e-8,
                                "description": "eta of the control prior N(u | 0, eta^-1 I)"},
          "wrap_angles": {"type": "boolean", "default": true,
                          "description": "Goal differences on angle outputs wrapped into (-pi, pi] in the risk; false treats them as plain numbers, as the paper does"},
          "ut": {"$ref": "#/components/schemas/UtParams"}
        }
      },
      "ObjectiveAgent": {
        "type": "object", "required": ["agent"], "additionalProperties": false,
        "description": "Shorthand: EFE1 (ET1 + ambiguity), EFE2 (ET2 + ambiguity), EFER (ET2, risk only), EFEU (UT + ambiguity), MPC (the quadratic cost of Section 2 on the predicted mean: (m_t - goal_state)^T C (m_t - goal_state) + eta |u_t|^2). `ut` applies to EFEU only; `cost_matrix` and `goal_state` to MPC only, whose goal_state defaults to the goal's state when the goal is given as {state, cov}.",
        "properties": {
          "agent": {"type": "string", "enum": ["EFE1", "EFE2", "EFER", "EFEU", "MPC"]},
          "control_precision": {"type": "number", "minimum": 0, "exclusiveMinimum": true, "default": 1e-8},
          "wrap_angles": {"type": "boolean", "default": true},
          "ut": {"$ref": "#/components/schemas/UtParams"},
          "cost_matrix": {"allOf": [{"$ref": "#/components/schemas/Matrix"}], "description": "D_x x D_x symmetric positive semi-definite; default diag(1, 1, 0, ...)"},
          "goal_state": {"allOf": [{"$ref": "#/components/schemas/Vector"}], "description": "D_x"}
        }
      },
      "Objective": {"oneOf": [{"$ref": "#/components/schemas/ObjectiveExplicit"}, {"$ref": "#/components/schemas/ObjectiveAgent"}]},
      "ControlBounds": {
        "type": "object", "required": ["lower", "upper"], "additionalProperties": false,
        "description": "Box bounds per control component (D_u each), the same for every step; lower <= upper",
        "properties": {"lower": {"$ref": "#/components/schemas/Vector"}, "upper": {"$ref": "#/components/schemas/Vector"}},
        "default": {"lower": [-1, -1], "upper": [1, 1]}
      },
      "SolverOptions": {
        "type": "object", "additionalProperties": false,
        "description": "How the plan is searched for. The default strategy `auto` runs the local algorithm from several deterministic starts (the caller's initial_controls or zeros, the origin projected into the box, `starts` pseudo-random points of the box from a fixed seed), restarts it and falls back to other algorithms when it stops short of the first-order conditions, and checks the best plan's curvature (Lanczos on Hessian-vector products from differences of the exact gradient) to escape saddle points along directions of negative curvature. The same request gives the same plan, bit for bit, unless time_limit_ms cuts it short. `single` is one run of `algorithm` from the start, with NLopt's own stopping rules.",
        "properties": {
          "strategy": {"type": "string", "enum": ["auto", "single"], "default": "auto"},
          "algorithm": {"type": "string", "enum": ["LD_SLSQP", "LD_LBFGS", "LD_MMA", "LD_CCSAQ", "LD_TNEWTON", "LD_VAR2"], "default": "LD_LBFGS", "description": "The local NLopt algorithm (with `auto`: the first one tried from every start)"},
          "max_evaluations": {"type": "integer", "minimum": 1, "maximum": 100000, "default": 2000, "description": "Objective evaluations for the whole strategy, a hard limit"},
          "relative_tolerance": {"type": "number", "minimum": 0, "default": 1e-8, "description": "On the objective (ftol_rel) of each local run"},
          "absolute_tolerance": {"type": "number", "minimum": 0, "default": 0, "description": "On the objective (ftol_abs); 0 = off"},
          "x_tolerance": {"type": "number", "minimum": 0, "default": 0, "description": "Relative, on the controls (xtol_rel); 0 = off"},
          "gradient_tolerance": {"type": "number", "minimum": 1e-14, "maximum": 1, "default": 1e-6, "description": "The first-order test behind `converged`: the projected gradient's largest component <= gradient_tolerance * max(1, |EFE|)"},
          "time_limit_ms": {"type": "number", "minimum": 0, "maximum": 60000, "default": 1000, "description": "Wall clock for the whole strategy; 0 = none"},
          "starts": {"type": "integer", "minimum": 0, "maximum": 64, "default": 6, "description": "`auto` only: pseudo-random starts beyond the caller's start and the origin"},
          "max_escapes": {"type": "integer", "minimum": 0, "maximum": 16, "default": 4, "description": "`auto` only: negative-curvature escapes from the best plan"}
        }
      },
      "SolverReport": {
        "type": "object", "required": ["strategy", "algorithm", "status", "converged", "projected_gradient_norm", "gradient_tolerance", "curvature", "evaluations", "starts", "local_solves", "escapes", "time_ms"],
        "properties": {
          "strategy": {"type": "string", "enum": ["auto", "single"]},
          "algorithm": {"type": "string", "description": "The local algorithm that found the returned plan"},
          "status": {"$ref": "#/components/schemas/SolverStatus"},
          "converged": {"type": "boolean", "description": "status == converged"},
          "projected_gradient_norm": {"type": "number", "minimum": 0, "description": "The projected gradient's largest component at the returned controls u: max |g_i| over the components of the exact EFE gradient g, leaving out those whose control sits on a bound (within 1e-9 of the box's width) with -g_i pointing out of the box. Zero exactly at a first-order (KKT) point of the box-constrained problem"},
          "gradient_tolerance": {"type": "number", "minimum": 0, "description": "The absolute tolerance the projected gradient was held to: gradient_tolerance * max(1, |EFE|)"},
          "curvature": {"type": "string", "enum": ["not_checked", "minimum", "negative"], "description": "The second-order check over the controls not at a bound: `minimum` (no negative curvature), `negative` (negative curvature, and no step along it lowered the EFE), `not_checked` (the `single` strategy, no free control, or the budget)"},
          "min_curvature": {"type": "number", "description": "The smallest Ritz value of the Hessian over the free controls, when checked"},
          "evaluations": {"type": "integer", "minimum": 0},
          "starts": {"type": "integer", "minimum": 0},
          "local_solves": {"type": "integer", "minimum": 0, "description": "NLopt runs, restarts and fallbacks included"},
          "escapes": {"type": "integer", "minimum": 0, "description": "Negative-curvature escapes that lowered the EFE"},
          "time_ms": {"type": "number", "minimum": 0},
          "message": {"type": "string"}
        }
      },
      "FilterStepInput": {
        "type": "object", "required": ["control", "observation"], "additionalProperties": false,
        "properties": {"control": {"$ref": "#/components/schemas/Vector"}, "observation": {"$ref": "#/components/schemas/Vector"}}
      },
      "FilterRequest": {
        "type": "object", "required": ["model", "belief", "approximation"], "additionalProperties": false,
        "description": "Either `control` and `observation` (one step) or `steps`",
        "properties": {
          "model": {"$ref": "#/components/schemas/Model"},
          "belief": {"$ref": "#/components/schemas/Gaussian"},
          "approximation": {"$ref": "#/components/schemas/Approximation"},
          "ut": {"$ref": "#/components/schemas/UtParams"},
          "control": {"$ref": "#/components/schemas/Vector"},
          "observation": {"$ref": "#/components/schemas/Vector"},
          "steps": {"type": "array", "items": {"$ref": "#/components/schemas/FilterStepInput"}, "minItems": 1}
        }
      },
      "FilterStep": {
        "type": "object", "required": ["predicted", "posterior", "innovation", "neg_log_evidence"],
        "properties": {
          "predicted": {"$ref": "#/components/schemas/Gaussian"},
          "posterior": {"$ref": "#/components/schemas/Gaussian"},
          "innovation": {"allOf": [{"$ref": "#/components/schemas/Vector"}], "description": "y - mu, angle outputs wrapped into (-pi, pi]"},
          "neg_log_evidence": {"type": "number", "description": "-ln N(y | mu, Sigma)"},
          "observation": {"allOf": [{"$ref": "#/components/schemas/Gaussian"}], "description": "The approximation's predicted observation N(mu, Sigma)"}
        }
      },
      "FilterResponse": {
        "type": "object", "required": ["steps", "posterior"],
        "properties": {"steps": {"type": "array", "items": {"$ref": "#/components/schemas/FilterStep"}}, "posterior": {"$ref": "#/components/schemas/Gaussian"}}
      },
      "EfeRequest": {
        "type": "object", "required": ["model", "belief", "goal", "objective", "controls"], "additionalProperties": false,
        "properties": {
          "model": {"$ref": "#/components/schemas/Model"},
          "belief": {"$ref": "#/components/schemas/Gaussian"},
          "goal": {"$ref": "#/components/schemas/Goal"},
          "objective": {"$ref": "#/components/schemas/Objective"},
          "controls": {"type": "array", "items": {"$ref": "#/components/schemas/Vector"}, "minItems": 1, "description": "T rows of D_u"}
        }
      },
      "EfeTotals": {
        "type": "object", "required": ["total", "risk", "ambiguity", "control"],
        "properties": {"total": {"type": "number"}, "risk": {"type": "number"}, "ambiguity": {"type": "number"}, "control": {"type": "number"}}
      },
      "EfeStep": {
        "type": "object", "required": ["state", "observation", "risk", "ambiguity", "control"],
        "properties": {
          "state": {"allOf": [{"$ref": "#/components/schemas/Gaussian"}], "description": "The predicted N(m_t, S_t)"},
          "observation": {"allOf": [{"$ref": "#/components/schemas/Gaussian"}], "description": "N(mu_t, Sigma_t) of the approximation"},
          "risk": {"type": "number"}, "ambiguity": {"type": "number"}, "control": {"type": "number"}
        }
      },
      "EfeResponse": {
        "type": "object", "required": ["efe", "gradient", "steps"],
        "properties": {
          "efe": {"$ref": "#/components/schemas/EfeTotals"},
          "gradient": {"allOf": [{"$ref": "#/components/schemas/Matrix"}], "description": "d total / d controls, the shape of the controls"},
          "steps": {"type": "array", "items": {"$ref": "#/components/schemas/EfeStep"}}
        }
      },
      "PlanRequest": {
        "type": "object", "required": ["model", "belief", "goal", "objective", "horizon"], "additionalProperties": false,
        "properties": {
          "model": {"$ref": "#/components/schemas/Model"},
          "belief": {"$ref": "#/components/schemas/Gaussian"},
          "goal": {"$ref": "#/components/schemas/Goal"},
          "objective": {"$ref": "#/components/schemas/Objective"},
          "horizon": {"type": "integer", "minimum": 1},
          "control_bounds": {"$ref": "#/components/schemas/ControlBounds"},
          "solver": {"$ref": "#/components/schemas/SolverOptions"},
          "initial_controls": {"type": "array", "items": {"$ref": "#/components/schemas/Vector"}, "description": "horizon rows of D_u (clamped into the bounds); zeros when absent"}
        }
      },
      "PlanResponse": {
        "allOf": [
          {"$ref": "#/components/schemas/EfeResponse"},
          {"type": "object", "required": ["controls", "solver"],
           "properties": {"controls": {"$ref": "#/components/schemas/Matrix"}, "solver": {"$ref": "#/components/schemas/SolverReport"}}}
        ]
      },
      "GridAxis": {
        "type": "object", "required": ["min", "max", "n"], "additionalProperties": false,
        "description": "n points from min to max (min alone when n = 1); max >= min",
        "properties": {"min": {"type": "number"}, "max": {"type": "number"}, "n": {"type": "integer", "minimum": 1}}
      },
      "LandscapeObjective": {
        "oneOf": [
          {"type": "string", "enum": ["EFE1", "EFE2", "EFER", "EFEU"]},
          {"type": "object", "additionalProperties": false,
           "description": "An objective (as in Objective, MPC excepted) with the name its values are keyed by; `name` may be left out when `agent` is given",
           "properties": {
             "name": {"type": "string", "maxLength": 100},
             "agent": {"type": "string", "enum": ["EFE1", "EFE2", "EFER", "EFEU"]},
             "approximation": {"$ref": "#/components/schemas/Approximation"},
             "ambiguity": {"type": "boolean", "default": true},
             "control_precision": {"type": "number", "minimum": 0, "exclusiveMinimum": true},
             "wrap_angles": {"type": "boolean", "default": true},
             "ut": {"$ref": "#/components/schemas/UtParams"}
           }}
        ]
      },
      "LandscapeRequest": {
        "type": "object", "required": ["model", "goal", "cov", "x", "y"], "additionalProperties": false,
        "properties": {
          "model": {"$ref": "#/components/schemas/Model"},
          "goal": {"$ref": "#/components/schemas/Goal"},
          "cov": {"allOf": [{"$ref": "#/components/schemas/Matrix"}], "description": "The state covariance S_t at every point (D_x x D_x, SPD)"},
          "base_state": {"allOf": [{"$ref": "#/components/schemas/Vector"}], "description": "D_x; default zeros; the grid replaces its first two components"},
          "x": {"$ref": "#/components/schemas/GridAxis"},
          "y": {"$ref": "#/components/schemas/GridAxis"},
          "objectives": {"type": "array", "items": {"$ref": "#/components/schemas/LandscapeObjective"}, "minItems": 1, "maxItems": 16,
                         "default": ["EFE1", "EFER", "EFE2", "EFEU"]},
          "components": {"type": "boolean", "default": false, "description": "Also return the risk and ambiguity grids"}
        }
      },
      "Grid": {"type": "array", "description": "[[v(x_i, y_j) for j] for i]; null where undefined",
               "items": {"type": "array", "items": {"type": "number", "nullable": true}}},
      "Minimizer": {
        "type": "object", "required": ["x", "y", "value"], "nullable": true,
        "description": "The grid point of the least value (null when no point is defined)",
        "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "value": {"type": "number"}}
      },
      "LandscapeResponse": {
        "type": "object", "required": ["x", "y", "values", "minimizers", "undefined_points"],
        "properties": {
          "x": {"$ref": "#/components/schemas/Vector"},
          "y": {"$ref": "#/components/schemas/Vector"},
          "values": {"type": "object", "additionalProperties": {"$ref": "#/components/schemas/Grid"}},
          "minimizers": {"type": "object", "additionalProperties": {"$ref": "#/components/schemas/Minimizer"}},
          "undefined_points": {"type": "object", "additionalProperties": {"type": "integer", "minimum": 0}},
          "risk": {"type": "object", "additionalProperties": {"$ref": "#/components/schemas/Grid"}},
          "ambiguity": {"type": "object", "additionalProperties": {"$ref": "#/components/schemas/Grid"}}
        }
      },
      "ModelOverride": {
        "type": "object", "additionalProperties": false,
        "description": "A model; with a preset either part may be left out to keep the preset's",
        "properties": {"dynamics": {"$ref": "#/components/schemas/Dynamics"}, "sensor": {"$ref": "#/components/schemas/Sensor"}}
      },
      "RunScenario": {
        "type": "object", "additionalProperties": false,
        "description": "Without a preset: model, initial_state, initial_belief, goal and horizon are required",
        "properties": {
          "model": {"$ref": "#/components/schemas/ModelOverride"},
          "true_model": {"allOf": [{"$ref": "#/components/schemas/Model"}], "description": "The simulated system when it differs from the agents' model (same dimensions)"},
          "initial_state": {"allOf": [{"$ref": "#/components/schemas/Vector"}], "description": "x_0 of the true system"},
          "initial_belief": {"$ref": "#/components/schemas/Gaussian"},
          "goal": {"$ref": "#/components/schemas/Goal"},
          "goal_position": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2,
                            "description": "Where final distances are measured from; default: the goal's state (goal as {state, cov}) or the position whose observation is the goal mean (range_bearing, beacons, position)"},
          "steps": {"type": "integer", "minimum": 1, "default": 30},
          "horizon": {"type": "integer", "minimum": 1},
          "control_bounds": {"$ref": "#/components/schemas/ControlBounds"},
          "solver": {"$ref": "#/components/schemas/SolverOptions"},
          "warm_start": {"type": "string", "enum": ["zeros", "shift"], "default": "zeros",
                         "description": "zeros: every step starts from zero controls (the paper's code); shift: the previous plan shifted by one step"}
        }
      },
      "AgentSpec": {
        "oneOf": [
          {"type": "string", "enum": ["EFE1", "EFE2", "EFER", "EFEU", "MPC"]},
          {"type": "object", "required": ["name"], "additionalProperties": false,
           "properties": {
             "name": {"type": "string", "minLength": 1, "maxLength": 100},
             "objective": {"allOf": [{"$ref": "#/components/schemas/Objective"}], "description": "Required unless name is a shorthand"},
             "filter": {"allOf": [{"$ref": "#/components/schemas/Approximation"}], "default": "ET2", "description": "The approximation the agent filters with"},
             "filter_ut": {"$ref": "#/components/schemas/UtParams"}
           }}
        ]
      },
      "RunRequest": {
        "type": "object", "additionalProperties": false,
        "properties": {
          "name": {"type": "string", "maxLength": 200, "description": "Default: the preset's name, or \"run\""},
          "preset": {"type": "string", "enum": ["kouw2024", "mpc_example"],
                     "description": "kouw2024: the paper's experiment (Section 5; default agents EFE1, EFE2, EFER); mpc_example: Section 2's MPC example (10 steps; default agent MPC with an extended Kalman filter)"},
          "scenario": {"$ref": "#/components/schemas/RunScenario"},
          "agents": {"type": "array", "items": {"$ref": "#/components/schemas/AgentSpec"}, "minItems": 1, "maxItems": 16},
          "repetitions": {"type": "integer", "minimum": 1, "default": 100},
          "seed": {"type": "integer", "minimum": 0, "maximum": 18446744073709551615, "default": 1, "description": "Any unsigned 64-bit integer"},
          "lost_threshold": {"type": "number", "minimum": 0, "exclusiveMinimum": true, "default": 0.5,
                             "description": "Estimation error that counts a repetition as lost track"}
        }
      },
      "RunStatus": {"type": "string", "enum": ["queued", "running", "done", "failed", "cancelled"]},
      "RunCreated": {
        "type": "object", "required": ["id", "status"],
        "properties": {"id": {"type": "string"}, "status": {"type": "string", "enum": ["queued"]}}
      },
      "Progress": {
        "type": "object", "required": ["completed", "total"],
        "properties": {"completed": {"type": "integer", "minimum": 0}, "total": {"type": "integer", "minimum": 0}}
      },
      "Trajectory": {
        "type": "object", "description": "Per step mean and standard error over repetitions of the position (Figure 3): steps + 1 rows of [x1, x2]",
        "properties": {
          "true_mean": {"$ref": "#/components/schemas/NullableMatrix"}, "true_se": {"$ref": "#/components/schemas/NullableMatrix"},
          "estimate_mean": {"$ref": "#/components/schemas/NullableMatrix"}, "estimate_se": {"$ref": "#/components/schemas/NullableMatrix"}
        }
      },
      "NullableMatrix": {"type": "array", "items": {"type": "array", "items": {"type": "number", "nullable": true}}},
      "NullableNumber": {"type": "number", "nullable": true},
      "AgentSummary": {
        "type": "object",
        "required": ["name", "final_distance_mean", "min_station_distance_mean", "estimation_error_mean", "lost_fraction", "plan_ms_median"],
        "description": "Means over repetitions unless named otherwise; _se fields are standard errors (null when not defined)",
        "properties": {
          "name": {"type": "string"},
          "repetitions": {"type": "integer"},
          "failed_trials": {"type": "integer", "description": "Repetitions that stopped early (not counted as lost)"},
          "final_distance_mean": {"allOf": [{"$ref": "#/components/schemas/NullableNumber"}], "description": "True position at the last step to the goal position"},
          "final_distance_se": {"$ref": "#/components/schemas/NullableNumber"},
          "min_station_distance_mean": {"allOf": [{"$ref": "#/components/schemas/NullableNumber"}], "description": "The closest the true position came to the nearest station"},
          "min_station_distance_se": {"$ref": "#/components/schemas/NullableNumber"},
          "estimation_error_mean": {"allOf": [{"$ref": "#/components/schemas/NullableNumber"}], "description": "Distance between true and estimated position, over steps too"},
          "estimation_error_se": {"$ref": "#/components/schemas/NullableNumber"},
          "lost_fraction": {"allOf": [{"$ref": "#/components/schemas/NullableNumber"}], "description": "Share of repetitions whose estimation error ever exceeds lost_threshold"},
          "plan_ms_median": {"allOf": [{"$ref": "#/components/schemas/NullableNumber"}], "description": "Over all planning steps"},
          "plan_ms_p90": {"$ref": "#/components/schemas/NullableNumber"},
          "plan_ms_max": {"$ref": "#/components/schemas/NullableNumber"},
          "evaluations_mean": {"$ref": "#/components/schemas/NullableNumber"},
          "unusable_plans": {"type": "integer"},
          "trajectory": {"$ref": "#/components/schemas/Trajectory"}
        }
      },
      "Run": {
        "type": "object", "required": ["id", "name", "status", "progress"],
        "properties": {
          "id": {"type": "string"},
          "name": {"type": "string"},
          "status": {"$ref": "#/components/schemas/RunStatus"},
          "created_at": {"type": "string", "format": "date-time"},
          "updated_at": {"type": "string", "format": "date-time"},
          "progress": {"$ref": "#/components/schemas/Progress"},
          "agents": {"type": "array", "items": {"type": "string"}, "description": "In GET /v1/runs: the agents' names (the config's agents)"},
          "repetitions": {"type": "integer", "description": "In GET /v1/runs: the config's repetitions"},
          "config_hash": {"type": "string", "description": "Hex SHA-256 of the normalised config's compact JSON"},
          "config": {"type": "object", "description": "The normalised request: preset expanded, every default filled; POSTing it again replays the same numbers"},
          "summary": {"type": "object", "nullable": true, "description": "When done: per agent name",
                      "additionalProperties": {"$ref": "#/components/schemas/AgentSummary"}},
          "error": {"type": "string", "nullable": true, "description": "Why the run failed (e.g. interrupted)"}
        }
      },
      "RunList": {
        "type": "object", "required": ["runs"],
        "properties": {
          "runs": {"type": "array", "items": {"$ref": "#/components/schemas/Run"}},
          "limit": {"type": "integer"}, "offset": {"type": "integer"}, "total": {"type": "integer"}
        }
      },
      "SolverStatus": {"type": "string", "enum": ["converged", "max_evaluations", "time_limit", "roundoff_limited", "objective_failed", "cancelled", "invalid_argument", "out_of_memory", "failure", "stalled"],
        "description": "converged: the box-constrained first-order conditions hold at the returned controls (projected_gradient_norm <= gradient_tolerance). max_evaluations: the evaluation budget ran out first; the best plan found is returned. time_limit: the wall-clock limit ran out first; the best plan found is returned. stalled: every local solver stopped (its tolerances, a failed line search) before the first-order conditions held; the best plan found is returned. roundoff_limited: NLopt could make no progress for roundoff; the best plan found is returned. objective_failed: an evaluation failed; the best plan before it is returned. failure: an unexpected error inside NLopt; the best plan found is returned. cancelled, invalid_argument, out_of_memory: no plan (never in a 200)."},
      "Trial": {
        "type": "object", "required": ["agent", "rep", "true_states", "observations", "controls", "estimates", "planned"],
        "properties": {
          "agent": {"type": "string"},
          "rep": {"type": "integer", "minimum": 0},
          "true_states": {"allOf": [{"$ref": "#/components/schemas/NullableMatrix"}], "description": "steps + 1 states, x_0 first"},
          "observations": {"$ref": "#/components/schemas/NullableMatrix"},
          "controls": {"allOf": [{"$ref": "#/components/schemas/NullableMatrix"}], "description": "The applied (first planned) control of every step"},
          "estimates": {"type": "array", "description": "steps + 1 beliefs, the prior first",
                        "items": {"type": "object", "properties": {"mean": {"type": "array", "items": {"type": "number", "nullable": true}}, "cov": {"$ref": "#/components/schemas/NullableMatrix"}}}},
          "planned": {"type": "array", "description": "Per step, the planned state means (horizon rows of D_x)", "items": {"$ref": "#/components/schemas/NullableMatrix"}},
          "solver_status": {"type": "array", "items": {"$ref": "#/components/schemas/SolverStatus"}},
          "plan_ms": {"type": "array", "items": {"type": "number", "nullable": true}},
          "evaluations": {"type": "array", "items": {"type": "integer"}},
          "completed_steps": {"type": "integer"},
          "status": {"type": "object", "properties": {"ok": {"type": "boolean"}, "code": {"type": "string"}, "message": {"type": "string"}}}
        }
      },
      "Trajectories": {
        "type": "object", "required": ["id", "trajectories"],
        "properties": {"id": {"type": "string"}, "trajectories": {"type": "array", "items": {"$ref": "#/components/schemas/Trial"}}}
      }
    }
  }
}
)json";

// Requests of the paper's first step (Section 5): the double integrator, the
// range-bearing station at the origin with rho = 1e-3, m0 = [0, -1, 0, 0],
// S0 = 0.5 I, goal prior N(g([0, 1, 0, 0]), 0.5 I), eta = 1e-8, horizon 5,
// controls in [-1, 1].
json paper_model() {
  return json::parse(R"({
    "dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
    "sensor": {"type": "range_bearing", "station": [0, 0], "R": [[1e-6, 0], [0, 1e-6]]}})");
}

json paper_belief() {
  return json::parse(R"({"mean": [0, -1, 0, 0],
    "cov": [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]})");
}

json paper_goal() { return json::parse(R"({"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]})"); }

json example_plan_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = paper_belief();
  r["goal"] = paper_goal();
  r["objective"] =
      json::parse(R"({"agent": "EFE2", "control_precision": 1e-8, "wrap_angles": false})");
  r["horizon"] = 5;
  r["control_bounds"] = json::parse(R"({"lower": [-1, -1], "upper": [1, 1]})");
  r["solver"] = json::parse(
      R"({"algorithm": "LD_LBFGS", "max_evaluations": 2000, "relative_tolerance": 1e-8, "time_limit_ms": 1000})");
  return r;
}

json example_efe_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = paper_belief();
  r["goal"] = paper_goal();
  r["objective"] =
      json::parse(R"({"approximation": "ET2", "ambiguity": true, "wrap_angles": false})");
  r["controls"] = json::parse("[[0.5, 0.5], [0, 0], [0, 0], [0, 0], [-0.5, -0.5]]");
  return r;
}

json example_filter_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["belief"] = paper_belief();
  r["approximation"] = "ET2";
  r["control"] = json::array({0.5, 0.5});
  r["observation"] = json::array({0.95, -1.45});
  return r;
}

// Figure 2 on a coarse grid: S_t = I, R = 1e-6 I, S* = 0.5 I.
json example_landscape_request() {
  json r = json::object();
  r["model"] = paper_model();
  r["goal"] = paper_goal();
  r["cov"] = json::parse("[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]");
  r["x"] = json::parse(R"({"min": -1.5, "max": 1.5, "n": 4})");
  r["y"] = json::parse(R"({"min": -0.8, "max": 2.2, "n": 3})");
  r["objectives"] = json::array({"EFE1", "EFE2"});
  return r;
}

json example_run_request() {
  return json::parse(R"({"name": "paper experiment", "preset": "kouw2024",
    "agents": ["EFE1", "EFE2", "EFER"], "repetitions": 100, "seed": 1})");
}

struct Examples {
  json filter_request, filter_response, efe_request, efe_response, plan_request, plan_response,
      landscape_request, landscape_response, run_request;
};

// Computed with default limits (the examples fit any sensible ones).
const Examples& examples() {
  static const Examples ex = [] {
    const Limits limits;
    Examples e;
    e.filter_request = example_filter_request();
    e.filter_response = filter(e.filter_request, limits);
    e.efe_request = example_efe_request();
    e.efe_response = efe(e.efe_request, limits);
    e.plan_request = example_plan_request();
    e.plan_response = plan(e.plan_request, limits);
    e.landscape_request = example_landscape_request();
    e.landscape_response = landscape(e.landscape_request, limits);
    e.run_request = example_run_request();
    return e;
  }();
  return ex;
}

void set_example(json& doc, const std::string& path, const std::string& status, const json& request,
                 const json* response) {
  json& op = doc["paths"][path]["post"];
  op["requestBody"]["content"]["application/json"]["example"] = request;
  if (response != nullptr) {
    op["responses"][status]["content"]["application/json"]["example"] = *response;
  }
}

}  // namespace

json openapi_document(const Limits& limits) {
  json doc = json::parse(kDocument);
  json& s = doc["components"]["schemas"];
  s["PlanRequest"]["properties"]["horizon"]["maximum"] = limits.max_horizon;
  s["EfeRequest"]["properties"]["controls"]["maxItems"] = limits.max_horizon;
  s["PlanRequest"]["properties"]["initial_controls"]["maxItems"] = limits.max_horizon;
  s["RunScenario"]["properties"]["horizon"]["maximum"] = limits.max_horizon;
  s["RunScenario"]["properties"]["steps"]["maximum"] = limits.max_steps;
  s["FilterRequest"]["properties"]["steps"]["maxItems"] = limits.max_steps;
  s["GridAxis"]["properties"]["n"]["maximum"] = limits.max_grid;
  s["RunRequest"]["properties"]["repetitions"]["maximum"] = limits.max_repetitions;
  if (limits.max_repetitions < 100) {
    s["RunRequest"]["properties"]["repetitions"]["default"] = limits.max_repetitions;
  }
  auto& desc = doc["info"]["description"].get_ref<std::string&>();
  const detail::BodyBounds bounds = detail::body_bounds(limits);
  desc += "\n\nThis server's limits: horizon <= " + std::to_string(limits.max_horizon) +
          " (--max-horizon), repetitions <= " + std::to_string(limits.max_repetitions) +
          " (--max-repetitions), grid <= " + std::to_string(limits.max_grid) + " x " +
          std::to_string(limits.max_grid) +
          " (--max-grid), steps <= " + std::to_string(limits.max_steps) +
          " (--max-steps), body <= " + std::to_string(limits.max_body) +
          " bytes (--max-body, 413 beyond), nesting <= " + std::to_string(limits.max_depth) +
          " levels (400 beyond), arrays and objects <= " + std::to_string(bounds.entries) +
          " entries, values in a body <= " + std::to_string(bounds.values) +
          ", strings <= " + std::to_string(bounds.string_bytes) +
          " bytes. Going past a limit is 422 "
          "`limit_exceeded`.";

  const Examples& ex = examples();
  set_example(doc, "/v1/filter", "200", ex.filter_request, &ex.filter_response);
  set_example(doc, "/v1/efe", "200", ex.efe_request, &ex.efe_response);
  set_example(doc, "/v1/plan", "200", ex.plan_request, &ex.plan_response);
  set_example(doc, "/v1/landscape", "200", ex.landscape_request, &ex.landscape_response);
  set_example(doc, "/v1/runs", "202", ex.run_request, nullptr);
  doc["paths"]["/v1/runs"]["post"]["responses"]["202"]["content"]["application/json"]["example"] =
      json::parse(R"({"id": "1", "status": "queued"})");
  doc["paths"]["/v1/version"]["get"]["responses"]["200"]["content"]["application/json"]["example"] =
      version_info();
  return doc;
}

}  // namespace efeplan::api
