#include "cwp/core/dataset.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string_view>
#include <system_error>
#include <unordered_map>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/input_limits.h"

namespace cwp {
namespace {

// Splits one CSV line on commas (no quoting: the format has none). Strips a
// trailing '\r' so files written on Windows read the same.
std::vector<std::string_view> SplitCells(std::string_view line) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  std::vector<std::string_view> cells;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    if (comma == std::string_view::npos) {
      cells.push_back(line.substr(start));
      break;
    }
    cells.push_back(line.substr(start, comma - start));
    start = comma + 1;
  }
  return cells;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// Returns true and sets k when `cell` is `prefix` followed by a positive integer.
bool ParseIndexedName(std::string_view cell, std::string_view prefix, int* k) {
  if (cell.size() <= prefix.size() || cell.substr(0, prefix.size()) != prefix) return false;
  const std::string_view digits = cell.substr(prefix.size());
  if (digits.front() == '0') return false;
  int value = 0;
  const auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
  if (ec != std::errc() || ptr != digits.data() + digits.size() || value < 1) return false;
  *k = value;
  return true;
}

struct Location {
  const std::string& name;
  int line;
  std::string Where(int column) const {
    return internal::Concat(name, ":", line, ":", column, ": ");
  }
};

double ParseNumber(std::string_view cell, const Location& loc, int column,
                   std::string_view column_name) {
  const std::string_view s = Trim(cell);
  CWP_THROW_IF(s.empty(), loc.Where(column), "empty cell in column ", column_name);
  const std::string copy(s);
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(copy.c_str(), &end);
  CWP_THROW_IF(end != copy.c_str() + copy.size(), loc.Where(column), "column ", column_name, ": '",
               copy, "' is not a number");
  CWP_THROW_IF(!std::isfinite(value), loc.Where(column), "column ", column_name, ": '", copy,
               "' is not finite");
  return value;
}

}  // namespace

int Dataset::num_samples() const {
  int total = 0;
  for (const auto& tr : trajectories) total += tr.size();
  return total;
}

int Dataset::num_pairs() const {
  int total = 0;
  for (const auto& tr : trajectories) total += std::max(0, tr.size() - 1);
  return total;
}

void Dataset::Validate(const std::string& what) const {
  CWP_THROW_IF(n < 1, what, ": state dimension n must be >= 1, got ", n);
  CWP_THROW_IF(m < 0, what, ": action dimension m must be >= 0, got ", m);
  CWP_THROW_IF(trajectories.empty(), what, ": no trajectories");
  for (const auto& tr : trajectories) {
    const int N = tr.size();
    const std::string where = internal::Concat(what, ": trajectory '", tr.label, "'");
    CWP_THROW_IF(N < 2, where, " has ", N, " sample(s), needs at least 2");
    CWP_THROW_IF(tr.x.rows() != N || tr.x.cols() != n, where, ": x is ", tr.x.rows(), "x",
                 tr.x.cols(), ", expected ", N, "x", n);
    CWP_THROW_IF(tr.u.rows() != N || tr.u.cols() != m, where, ": u is ", tr.u.rows(), "x",
                 tr.u.cols(), ", expected ", N, "x", m);
    if (has_xdot) {
      CWP_THROW_IF(tr.xdot.rows() != N || tr.xdot.cols() != n, where, ": xdot is ", tr.xdot.rows(),
                   "x", tr.xdot.cols(), ", expected ", N, "x", n);
    }
    CWP_THROW_IF(!tr.t.allFinite() || !tr.x.allFinite() || !tr.u.allFinite() ||
                     (has_xdot && !tr.xdot.allFinite()),
                 where, ": contains a non-finite value");
    for (int i = 1; i < N; ++i) {
      CWP_THROW_IF(!(tr.t(i) > tr.t(i - 1)), where, ": time not strictly increasing at sample ", i,
                   " (t=", tr.t(i), " after t=", tr.t(i - 1), ")");
    }
  }
}

void Dataset::Append(const Dataset& other) {
  if (trajectories.empty() && n == 0) {
    *this = other;
    return;
  }
  CWP_THROW_IF(other.n != n || other.m != m, "cannot append a dataset with n=", other.n,
               ", m=", other.m, " to one with n=", n, ", m=", m);
  has_xdot = has_xdot && other.has_xdot;
  for (const auto& tr : other.trajectories) trajectories.push_back(tr);
  if (!has_xdot)
    for (auto& tr : trajectories) tr.xdot.resize(0, 0);
}

namespace {

// The columns of a trajectory CSV: n states, nd state derivatives (0 or n), m actions.
struct CsvColumns {
  int n = 0, nd = 0, m = 0;
  std::vector<std::string> names;  ///< traj, t, x1.., dx1.., u1..
  size_t width() const { return 2 + n + nd + m; }
};

// The header line (line 1 of `name`): traj,t,x1..xn[,dx1..dxn][,u1..um].
CsvColumns ParseCsvHeader(const std::string& line, const std::string& name) {
  const Location header_loc{name, 1};
  // The header's own length bounds the columns, and every row must match it, so
  // nothing is allocated from a number the file merely claims.
  CWP_THROW_IF(std::count(line.begin(), line.end(), ',') >= kMaxCsvColumns, header_loc.Where(1),
               "header has more than ", kMaxCsvColumns, " columns");
  const auto header = SplitCells(line);
  CWP_THROW_IF(header.size() < 3 || Trim(header[0]) != "traj", header_loc.Where(1),
               "header must start with traj,t,x1 (format traj,t,x1,...,xn,u1,...,um), got '",
               line.substr(0, 80), "'");
  CWP_THROW_IF(Trim(header[1]) != "t", header_loc.Where(2),
               "second header column must be 't', got '", Trim(header[1]), "'");
  CsvColumns cols;
  int &n = cols.n, &nd = cols.nd, &m = cols.m;
  for (size_t c = 2; c < header.size(); ++c) {
    const std::string_view cell = Trim(header[c]);
    int k = 0;
    const int column = static_cast<int>(c) + 1;
    if (ParseIndexedName(cell, "x", &k)) {
      CWP_THROW_IF(nd > 0 || m > 0 || k != n + 1, header_loc.Where(column), "header column '", cell,
                   "' out of order, expected ",
                   (nd > 0 || m > 0) ? "no more x columns" : "x" + std::to_string(n + 1));
      n = k;
    } else if (ParseIndexedName(cell, "dx", &k)) {
      CWP_THROW_IF(n == 0 || m > 0 || k != nd + 1, header_loc.Where(column), "header column '",
                   cell, "' out of order, expected dx columns right after x1..xn, in order");
      nd = k;
    } else if (ParseIndexedName(cell, "u", &k)) {
      CWP_THROW_IF(n == 0 || k != m + 1, header_loc.Where(column), "header column '", cell,
                   "' out of order, expected ", n == 0 ? "x1" : "u" + std::to_string(m + 1));
      m = k;
    } else {
      throw Error(header_loc.Where(column) + "unknown header column '" + std::string(cell) +
                  "', expected x<k>, dx<k> or u<k>");
    }
  }
  CWP_THROW_IF(n == 0, header_loc.Where(3), "header has no state columns x1,...,xn");
  CWP_THROW_IF(nd != 0 && nd != n, header_loc.Where(3 + n), "header has ", nd,
               " dx columns, expected 0 or n=", n);

  cols.names = {"traj", "t"};
  for (int k = 1; k <= n; ++k) cols.names.push_back(std::string("x").append(std::to_string(k)));
  for (int k = 1; k <= nd; ++k) cols.names.push_back(std::string("dx").append(std::to_string(k)));
  for (int k = 1; k <= m; ++k) cols.names.push_back(std::string("u").append(std::to_string(k)));
  return cols;
}

// The rows of one trajectory, collected before they are copied into Eigen matrices.
struct CsvRows {
  std::vector<double> t, x, u, xdot;
  int first_line = 0;
  std::string label;
};

// Every data row after the header, per trajectory (contiguous, times increasing).
std::vector<CsvRows> ParseCsvRows(std::istream& in, const std::string& name,
                                  const CsvColumns& cols) {
  const int n = cols.n, nd = cols.nd, m = cols.m;
  const size_t width = cols.width();
  const auto& column_names = cols.names;
  std::vector<CsvRows> rows;
  std::unordered_map<std::string, int> first_line_of;
  std::string line;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    const Location loc{name, line_no};
    if (Trim(line).empty() || Trim(line) == "\r") continue;  // blank lines are ignored
    const auto cells = SplitCells(line);
    CWP_THROW_IF(cells.size() != width,
                 loc.Where(static_cast<int>(std::min(cells.size(), width)) + 1), "row has ",
                 cells.size(), " cells, header has ", width);
    const std::string label(Trim(cells[0]));
    CWP_THROW_IF(label.empty(), loc.Where(1), "empty trajectory label in column traj");
    if (rows.empty() || rows.back().label != label) {
      const auto seen = first_line_of.find(label);
      CWP_THROW_IF(seen != first_line_of.end(), loc.Where(1), "trajectory '", label,
                   "' resumes after other rows (first seen on line ", seen->second,
                   "): rows of one trajectory must be contiguous");
      first_line_of.emplace(label, line_no);
      rows.emplace_back();
      rows.back().first_line = line_no;
      rows.back().label = label;
    }
    CsvRows& r = rows.back();
    const double t = ParseNumber(cells[1], loc, 2, "t");
    CWP_THROW_IF(!r.t.empty() && !(t > r.t.back()), loc.Where(2), "time ", cells[1],
                 " does not increase within trajectory '", label, "' (previous ", r.t.back(), ")");
    r.t.push_back(t);
    size_t c = 2;
    for (int k = 0; k < n; ++k, ++c)
      r.x.push_back(ParseNumber(cells[c], loc, static_cast<int>(c) + 1, column_names[c]));
    for (int k = 0; k < nd; ++k, ++c)
      r.xdot.push_back(ParseNumber(cells[c], loc, static_cast<int>(c) + 1, column_names[c]));
    for (int k = 0; k < m; ++k, ++c)
      r.u.push_back(ParseNumber(cells[c], loc, static_cast<int>(c) + 1, column_names[c]));
  }
  return rows;
}

}  // namespace

Dataset ParseCsv(const std::string& text, const std::string& name) {
  CWP_THROW_IF(text.find_first_not_of(" \t\r\n") == std::string::npos, name,
               ":1:1: empty file, expected a header traj,t,x1,...,xn,u1,...,um");
  std::istringstream in(text);
  std::string line;
  std::getline(in, line);
  const CsvColumns cols = ParseCsvHeader(line, name);
  const int n = cols.n, m = cols.m;
  Dataset data;
  data.n = n;
  data.m = m;
  data.has_xdot = cols.nd == n;
  const std::vector<CsvRows> rows = ParseCsvRows(in, name, cols);
  CWP_THROW_IF(rows.empty(), name, ":2:1: no data rows after the header");
  for (size_t j = 0; j < rows.size(); ++j) {
    const CsvRows& r = rows[j];
    const int N = static_cast<int>(r.t.size());
    CWP_THROW_IF(N < 2, name, ":", r.first_line, ":1: trajectory '", r.label,
                 "' has only one sample, needs at least 2");
    Trajectory tr;
    tr.label = r.label;
    tr.t = Eigen::Map<const Eigen::VectorXd>(r.t.data(), N);
    using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    tr.x = Eigen::Map<const RowMajor>(r.x.data(), N, n);
    tr.u = m > 0 ? Eigen::MatrixXd(Eigen::Map<const RowMajor>(r.u.data(), N, m))
                 : Eigen::MatrixXd(N, 0);
    if (data.has_xdot) tr.xdot = Eigen::Map<const RowMajor>(r.xdot.data(), N, n);
    data.trajectories.push_back(std::move(tr));
  }
  return data;
}

Dataset ReadCsv(const std::filesystem::path& path) {
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  CWP_THROW_IF(!ec && size > kMaxCsvFileBytes, path.string(), ": ", size,
               " bytes is larger than the ", kMaxCsvFileBytes, "-byte limit of a CSV file");
  return ParseCsv(ReadFile(path), path.string());
}

std::string FormatCsv(const Dataset& data) {
  std::string out = "traj,t";
  for (int k = 1; k <= data.n; ++k) out += ",x" + std::to_string(k);
  if (data.has_xdot)
    for (int k = 1; k <= data.n; ++k) out += ",dx" + std::to_string(k);
  for (int k = 1; k <= data.m; ++k) out += ",u" + std::to_string(k);
  out += '\n';
  char buf[40];
  auto put = [&](double v) {
    std::snprintf(buf, sizeof(buf), ",%.17g", v);
    out += buf;
  };
  for (const auto& tr : data.trajectories) {
    for (int i = 0; i < tr.size(); ++i) {
      out += tr.label;
      put(tr.t(i));
      for (int k = 0; k < data.n; ++k) put(tr.x(i, k));
      if (data.has_xdot)
        for (int k = 0; k < data.n; ++k) put(tr.xdot(i, k));
      for (int k = 0; k < data.m; ++k) put(tr.u(i, k));
      out += '\n';
    }
  }
  return out;
}

void WriteCsv(const std::filesystem::path& path, const Dataset& data) {
  data.Validate(path.string());
  WriteFileAtomic(path, FormatCsv(data));
}

}  // namespace cwp
