// Eigen matrices as JSON arrays of rows, the form of every matrix in ironcal's JSON files.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

namespace ironcal::app {

template <typename Derived> nlohmann::json matrix_json(const Eigen::MatrixBase<Derived>& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < m.rows(); ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (int c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    rows.push_back(row);
  }
  return rows;
}

}  // namespace ironcal::app
