#pragma once
// Writing numbers and matrices into JSON outputs. JSON has no inf or NaN: they
// are written as null (and read back as NaN by json_strict.h's readers).
#include <Eigen/Core>
#include <cmath>
#include <nlohmann/json.hpp>

namespace cwp {

/// `v`, or null when it is not finite.
inline nlohmann::json JsonFinite(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

/// A nested list, rows first; non-finite entries are null.
inline nlohmann::json MatrixToJson(const Eigen::MatrixXd& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index j = 0; j < m.cols(); ++j) row.push_back(JsonFinite(m(i, j)));
    rows.push_back(row);
  }
  return rows;
}

}  // namespace cwp
