#include "fsi/pressure_table.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/csv.hpp"
#include "core/error.hpp"

namespace arteria::fsi {

namespace {

// Linear interpolation weights of x in increasing `grid` (clamped): (lower index, weight of
// the upper one).
std::pair<std::size_t, double> bracket(const std::vector<double>& grid, double x) {
  if (grid.size() == 1 || x <= grid.front()) return {0, 0.0};
  if (x >= grid.back()) return {grid.size() - 2, 1.0};
  const std::size_t hi = std::upper_bound(grid.begin(), grid.end(), x) - grid.begin();
  const std::size_t lo = hi - 1;
  return {lo, (x - grid[lo]) / (grid[hi] - grid[lo])};
}

}  // namespace

std::string PressureTable::validate() const {
  if (probe_mm.empty()) return "no pressure probes";
  if (time_s.size() < 2) return "fewer than 2 time samples";
  for (std::size_t i = 1; i < time_s.size(); ++i)
    if (!(time_s[i] > time_s[i - 1])) return "times are not increasing at row " + std::to_string(i + 1);
  if (pressure_mmHg.rows() != static_cast<Eigen::Index>(time_s.size()) ||
      pressure_mmHg.cols() != static_cast<Eigen::Index>(probe_mm.size()))
    return "pressure table size does not match times × probes";
  if (!pressure_mmHg.allFinite()) return "non-finite pressure value";
  for (const auto& p : probe_mm)
    if (!p.allFinite()) return "non-finite probe position";
  return {};
}

PressureTable::AxialWeights PressureTable::axialWeights(double axial_mm, const Vec3& axis_point,
                                                       const Vec3& axis_direction) const {
  const std::size_t np = probe_mm.size();
  if (np == 1) return {0, 0, 0.0};
  std::vector<std::size_t> order(np);
  std::iota(order.begin(), order.end(), 0);
  std::vector<double> s(np);
  for (std::size_t i = 0; i < np; ++i) s[i] = (probe_mm[i] - axis_point).dot(axis_direction);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return s[a] < s[b]; });
  std::vector<double> sorted(np);
  for (std::size_t i = 0; i < np; ++i) sorted[i] = s[order[i]];
  const auto [si, sw] = bracket(sorted, axial_mm);
  return {order[si], order[si + 1], sw};
}

double PressureTable::at(double t, const AxialWeights& where) const {
  const auto [ti, tw] = bracket(time_s, t);
  auto p_at_probe = [&](std::size_t probe) {
    return (1 - tw) * pressure_mmHg(ti, probe) + tw * pressure_mmHg(ti + 1, probe);
  };
  return (1 - where.w) * p_at_probe(where.a) + where.w * p_at_probe(where.b);
}

namespace {

// The table's rows as numbers; IoError if there is none or a field is not a finite number.
std::vector<std::vector<double>> numericRows(const CsvTable& t) {
  if (t.rows.empty()) throw IoError(t.file, "no data rows");
  std::vector<std::vector<double>> rows(t.rows.size(), std::vector<double>(t.header.size()));
  for (std::size_t r = 0; r < t.rows.size(); ++r)
    for (std::size_t c = 0; c < t.header.size(); ++c) rows[r][c] = t.number(r, static_cast<int>(c));
  return rows;
}

}  // namespace

PressureTable readPressureCsv(const std::filesystem::path& pressure_csv,
                              const std::filesystem::path& probes_csv) {
  const CsvTable pressures = readCsv(pressure_csv), probes = readCsv(probes_csv);
  const std::vector<std::string>& header = pressures.header;
  const std::vector<std::string>& probe_header = probes.header;
  const auto rows = numericRows(pressures);
  if (header.size() < 2 || header[0] != "time_s")
    throw IoError(pressure_csv, "header must start with time_s and name at least one probe");
  const auto probe_rows = numericRows(probes);
  if (probe_header.size() < 4 || probe_header[0] != "x" || probe_header[1] != "y" ||
      probe_header[2] != "z" || probe_header[3] != "s_mm")
    throw IoError(probes_csv, "header must be x,y,z,s_mm");
  PressureTable table;
  for (std::size_t c = 1; c < header.size(); ++c) {
    const std::string& name = header[c];
    const std::string prefix = "p_mmHg@s=";
    if (name.rfind(prefix, 0) != 0 || name.size() < prefix.size() + 3 ||
        name.substr(name.size() - 2) != "mm")
      throw IoError(pressure_csv, "column '" + name + "' is not of the form p_mmHg@s=<s>mm");
    double s = 0;
    if (!parseCsvNumber(std::string_view(name).substr(prefix.size(), name.size() - prefix.size() - 2), s) ||
        !std::isfinite(s))
      throw IoError(pressure_csv, "column '" + name + "': the probe position is not a finite number");
    const auto match = std::find_if(probe_rows.begin(), probe_rows.end(), [&](const auto& r) {
      return std::abs(r[3] - s) < 5e-4;  // s is written with 3 decimals
    });
    if (match == probe_rows.end())
      throw IoError(probes_csv, "no probe at s = " + std::to_string(s) + " mm (column '" + name + "' of " +
                                    pressure_csv.string() + ")");
    table.probe_mm.emplace_back((*match)[0], (*match)[1], (*match)[2]);
  }
  table.pressure_mmHg.resize(static_cast<Eigen::Index>(rows.size()),
                             static_cast<Eigen::Index>(header.size() - 1));
  for (std::size_t r = 0; r < rows.size(); ++r) {
    table.time_s.push_back(rows[r][0]);
    for (std::size_t c = 1; c < header.size(); ++c)
      table.pressure_mmHg(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c - 1)) = rows[r][c];
  }
  if (auto why = table.validate(); !why.empty()) throw IoError(pressure_csv, why);
  return table;
}

}  // namespace arteria::fsi
