// Every error code the server answers with, its HTTP status and what it
// means (api.hpp, error_codes()). The OpenAPI document's Error schema, its
// description and its x-error-codes list are made from this table, and a
// test holds the code that throws errors to it (tests/api/error_codes_test).
#include "efeplan/api/api.hpp"

namespace efeplan::api {

const std::vector<ErrorCode>& error_codes() {
  static const std::vector<ErrorCode> table = {
      // 400: the request cannot be read.
      {"invalid_json", 400, "the body is not valid JSON"},
      {"not_an_object", 400, "the body is JSON but not an object"},
      {"nesting_too_deep", 400, "the body nests deeper than the server's limit"},
      {"invalid_body", 400, "the body could not be read (cut off, bad chunked framing)"},
      {"bad_request", 400, "the HTTP request is malformed"},
      {"invalid_header", 400, "a header is malformed, repeated where it must not be, or has a "
                              "control character"},
      // 401, 403, 404, 405, 421.
      {"unauthorized", 401, "the server has an API key and the request lacks it (WWW-Authenticate)"},
      {"forbidden_origin", 403, "a cross-site request: its Origin is neither the server's own nor "
                                "in --allowed-origins"},
      {"unknown_host", 421, "the Host header names a host the server does not serve (a DNS "
                            "rebinding guard; --allowed-hosts adds names)"},
      {"not_found", 404, "no such route, run or file"},
      {"run_finished", 409, "the run has finished already (done, failed or cancelled): there is "
                            "nothing to cancel"},
      {"index_conflict", 409, "an agent step whose index is not the agent's index + 1, or "
                              "repeats the last index with another body; the message gives the "
                              "current index"},
      {"too_many_agents", 409, "the store holds --max-agents agents; delete one first"},
      {"index_exhausted", 409, "the agent has taken 4294967295 steps, the most the stores "
                               "number; create a new agent from its belief"},
      {"method_not_allowed", 405, "the route exists without this method (Allow lists them)"},
      // The front door's limits on a request.
      {"request_timeout", 408, "the request's head or body did not arrive in time"},
      {"body_too_large", 413, "the body is over --max-body"},
      {"uri_too_long", 414, "the request target is too long"},
      {"unsupported_encoding", 415, "the body is compressed (Content-Encoding); send plain JSON"},
      {"unsupported_media_type", 415, "a body whose Content-Type is not application/json"},
      {"header_too_large", 431, "the request's head is too large"},
      {"unsupported_transfer_encoding", 501, "a Transfer-Encoding other than chunked"},
      // 422: JSON that breaks the contract; `path` points at the field.
      {"missing_field", 422, "a required field is absent"},
      {"unknown_field", 422, "a field (or query parameter) the contract does not have"},
      {"duplicate_field", 422, "a key (or query parameter) given twice"},
      {"conflicting_fields", 422, "fields that exclude each other are both given"},
      {"wrong_type", 422, "a value of the wrong JSON type (null included)"},
      {"not_finite", 422, "a number that is NaN or infinite"},
      {"number_out_of_range", 422, "a number beyond the range of a double"},
      {"not_an_integer", 422, "an integer field with a fraction"},
      {"out_of_range", 422, "a number outside its documented range"},
      {"wrong_dimension", 422, "a vector or matrix of the wrong size"},
      {"not_symmetric", 422, "a covariance that is not symmetric"},
      {"not_positive_definite", 422, "a covariance that is not positive definite"},
      {"not_positive_semidefinite", 422, "a cost matrix that is not positive semi-definite"},
      {"unknown_value", 422, "a name that is not one of the allowed values"},
      {"duplicate_value", 422, "a name given twice where names must differ"},
      {"limit_exceeded", 422, "past a configured limit or quota; the message names the flag "
                              "that raises it (--max-horizon, --max-run-cost, ...)"},
      {"invalid_bounds", 422, "control bounds with lower > upper"},
      {"invalid_value", 422, "a value the computation cannot use"},
      {"singular_sensor", 422, "the sensor's Jacobian is singular on the way"},
      {"numerical_failure", 422, "the result is beyond the range of a double"},
      {"plan_failed", 422, "the solver found no usable plan"},
      // 5xx.
      {"internal_error", 500, "a bug; the detail is in the server log under the request id"},
      {"overloaded", 503, "compute requests are waiting too long; not started (Retry-After)"},
      {"queue_full", 503, "the run queue, or its total cost (--max-queued-cost), is full "
                      "(Retry-After)"},
      {"too_many_connections", 503, "the server has --max-connections open (Retry-After)"},
      {"shutting_down", 503, "the server is stopping (Retry-After)"},
      {"cancelled", 503, "the computation was cancelled before it finished (the server is "
                         "stopping)"},
      {"database_busy", 503, "the database is locked by another writer (Retry-After)"},
      {"unavailable", 503, "the database does not answer (/healthz)"},
      {"insufficient_storage", 507, "the database's disk is full; nothing was stored"},
      {"range_not_satisfiable", 416, "a Range header that the file cannot satisfy"},
  };
  return table;
}

}  // namespace efeplan::api
