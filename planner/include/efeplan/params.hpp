// Parameters of a plug-in (a sensor type, an approximation) described as
// data: their names, kinds, ranges, defaults and one-line descriptions.
//
// A plug-in declares its parameters once, in its own file. The api layer
// reads the declaration to parse and validate a request's fields (with a
// JSON pointer for each mistake), to write the canonical JSON form back, to
// build the OpenAPI schema and GET /v1/capabilities; the plug-in receives
// the validated values as a ParamMap. The core knows nothing of JSON.
#pragma once

#include <limits>
#include <map>
#include <string>
#include <vector>

namespace efeplan {

struct ParamSpec {
  enum class Kind {
    kNumber,    // a finite real in [min, max] (min exclusive when min_exclusive)
    kInteger,   // an integer in [min, max]
    kBool,
    kChoice,    // one of `choices` (stored as its index)
    kPoint,     // a vector of `dim` finite numbers
    kPoints,    // a list of min_count..max_count points of `dim` numbers
    kIndices,   // a list of `dim` distinct state indices (0-based)
  };
  std::string name;
  Kind kind = Kind::kNumber;
  std::string description;
  bool required = false;
  double min = -std::numeric_limits<double>::infinity();
  double max = std::numeric_limits<double>::infinity();
  bool min_exclusive = false;
  int dim = 0;
  int min_count = 1, max_count = 1;
  std::vector<std::string> choices;
  // The default when the field is absent (not required): a number, a choice
  // index, a bool (0/1), or a point's coordinates.
  std::vector<double> default_value;
  // A valid value for documentation and for the tests that exercise every
  // registered plug-in (points row after row); required parameters have one.
  std::vector<double> example;
};

// One parameter's validated value: `count` rows of `dim` numbers (a number
// or a bool or a choice index is 1 x 1, a point 1 x dim).
struct ParamValue {
  std::vector<double> values;
  int count = 1;
  int dim = 1;
  [[nodiscard]] double number() const { return values.empty() ? 0.0 : values.front(); }
  [[nodiscard]] const double* row(int i) const { return values.data() + static_cast<size_t>(i) * static_cast<size_t>(dim); }
};

using ParamMap = std::map<std::string, ParamValue, std::less<>>;

// The value of `name`, or its default from `specs` when absent.
const ParamValue* find_param(const ParamMap& values, std::string_view name);
double param_number(const ParamMap& values, std::string_view name, double fallback);

}  // namespace efeplan
