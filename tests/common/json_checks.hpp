// Checks on JSON documents shared by efeplan's tests and fuzz harnesses.
#pragma once

#include <cmath>
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace efeplan::test {

// Whether every number in the document is finite (iterative walk, so a deep
// document cannot exhaust the stack); `where` receives the pointer of the
// first one that is not.
inline bool all_numbers_finite(const nlohmann::json& root, std::string& where) {
  std::vector<std::pair<const nlohmann::json*, std::string>> pending{{&root, ""}};
  while (!pending.empty()) {
    auto [j, path] = pending.back();
    pending.pop_back();
    if (j->is_number_float() && !std::isfinite(j->get<double>())) {
      where = path;
      return false;
    }
    if (j->is_array()) {
      for (std::size_t i = 0; i < j->size(); ++i) {
        pending.emplace_back(&(*j)[i], path + "/" + std::to_string(i));
      }
    } else if (j->is_object()) {
      for (auto it = j->begin(); it != j->end(); ++it) {
        pending.emplace_back(&it.value(), path + "/" + it.key());
      }
    }
  }
  return true;
}

}  // namespace efeplan::test
