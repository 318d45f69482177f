// The one JSON mapping for Eigen vectors and matrices: a vector is an array
// of numbers, a matrix an array of rows. Reading checks the shape (an array,
// rectangular, within the type's fixed or maximum size) and that every entry
// is a finite number; a violation is thrown as ShapeError with a JSON pointer
// relative to the value read, which the validation layer (field.hpp) prefixes
// with the value's own pointer.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

namespace efeplan::api::detail {

class ShapeError : public std::runtime_error {
 public:
  ShapeError(std::string code, const std::string& message, std::string relative_path)
      : std::runtime_error(message), code_(std::move(code)), path_(std::move(relative_path)) {}
  [[nodiscard]] const std::string& code() const { return code_; }
  [[nodiscard]] const std::string& relative_path() const { return path_; }

 private:
  std::string code_;
  std::string path_;
};

inline const char* json_type_name(const nlohmann::json& j) {
  if (j.is_number()) return "number";
  return j.type_name();
}

// A finite double from a JSON number; `where` is the relative pointer.
inline double finite_number(const nlohmann::json& j, const std::string& where) {
  if (!j.is_number()) {
    throw ShapeError("wrong_type", std::string("expected a number, got ") + json_type_name(j),
                     where);
  }
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw ShapeError("not_finite", "numbers must be finite", where);
  return v;
}

// Checks a length against a compile-time fixed or maximum size.
inline void check_extent(std::size_t n, int fixed, int max, const char* what,
                         const std::string& where) {
  if (fixed != Eigen::Dynamic && n != static_cast<std::size_t>(fixed)) {
    throw ShapeError(
        "wrong_dimension",
        "expected " + std::to_string(fixed) + " " + what + ", got " + std::to_string(n), where);
  }
  if (max != Eigen::Dynamic && n > static_cast<std::size_t>(max)) {
    throw ShapeError(
        "wrong_dimension",
        "at most " + std::to_string(max) + " " + what + " are supported, got " + std::to_string(n),
        where);
  }
}

}  // namespace efeplan::api::detail

namespace nlohmann {

template <typename Scalar, int Rows, int Cols, int Options, int MaxRows, int MaxCols>
struct adl_serializer<Eigen::Matrix<Scalar, Rows, Cols, Options, MaxRows, MaxCols>> {
  using Matrix = Eigen::Matrix<Scalar, Rows, Cols, Options, MaxRows, MaxCols>;
  static constexpr bool kVector = (Cols == 1);

  static void to_json(json& j, const Matrix& m) {
    j = json::array();
    auto& rows = j.get_ref<json::array_t&>();
    rows.reserve(static_cast<std::size_t>(m.rows()));
    if constexpr (kVector) {
      for (Eigen::Index i = 0; i < m.rows(); ++i) rows.emplace_back(static_cast<double>(m(i)));
    } else {
      for (Eigen::Index i = 0; i < m.rows(); ++i) {
        json row = json::array();
        auto& r = row.get_ref<json::array_t&>();
        r.reserve(static_cast<std::size_t>(m.cols()));
        for (Eigen::Index k = 0; k < m.cols(); ++k) r.emplace_back(static_cast<double>(m(i, k)));
        rows.push_back(std::move(row));
      }
    }
  }

  static void from_json(const json& j, Matrix& m) {
    using efeplan::api::detail::check_extent;
    using efeplan::api::detail::finite_number;
    using efeplan::api::detail::json_type_name;
    using efeplan::api::detail::ShapeError;
    if (!j.is_array()) {
      throw ShapeError("wrong_type",
                       std::string(kVector ? "expected an array of numbers, got "
                                           : "expected an array of rows, got ") +
                           json_type_name(j),
                       "");
    }
    const auto& rows = j.get_ref<const json::array_t&>();
    if constexpr (kVector) {
      check_extent(rows.size(), Rows, MaxRows, "entries", "");
      m.resize(static_cast<Eigen::Index>(rows.size()));
      for (std::size_t i = 0; i < rows.size(); ++i) {
        m(static_cast<Eigen::Index>(i)) = finite_number(rows[i], "/" + std::to_string(i));
      }
    } else {
      check_extent(rows.size(), Rows, MaxRows, "rows", "");
      std::size_t cols = Cols == Eigen::Dynamic ? 0 : static_cast<std::size_t>(Cols);
      for (std::size_t i = 0; i < rows.size(); ++i) {
        const std::string where = "/" + std::to_string(i);
        if (!rows[i].is_array()) {
          throw ShapeError(
              "wrong_type",
              std::string("expected a row (an array of numbers), got ") + json_type_name(rows[i]),
              where);
        }
        const std::size_t n = rows[i].size();
        if (i == 0) {
          check_extent(n, Cols, MaxCols, "columns", where);
          cols = n;
        } else if (n != cols) {
          throw ShapeError("wrong_dimension",
                           "rows differ in length: row 0 has " + std::to_string(cols) +
                               " entries, row " + std::to_string(i) + " has " + std::to_string(n),
                           where);
        }
      }
      m.resize(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(cols));
      for (std::size_t i = 0; i < rows.size(); ++i) {
        const auto& row = rows[i].get_ref<const json::array_t&>();
        for (std::size_t k = 0; k < cols; ++k) {
          m(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(k)) =
              finite_number(row[k], "/" + std::to_string(i) + "/" + std::to_string(k));
        }
      }
    }
  }
};

}  // namespace nlohmann
