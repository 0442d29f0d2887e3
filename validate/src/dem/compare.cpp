// Reference CSV reader, interpolation and Heckel fit for validate.compare.
#include "mpdem/validate/compare.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include "mpdem/engine/error.h"

namespace mpdem::validate {

const std::vector<double>& ReferenceTable::Column(const std::string& name) const {
  for (std::size_t c = 0; c < columns.size(); ++c)
    if (columns[c] == name) return values[c];
  throw UserError(file + ": no column '" + name + "' (columns of the header line are needed)");
}

ReferenceTable ReadReferenceCsv(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw UserError(file + ": cannot open the reference CSV");
  ReferenceTable table;
  table.file = file;
  std::string line;
  int line_no = 0;
  auto split = [](const std::string& s) {
    std::vector<std::string> cells;
    std::stringstream ss(s);
    std::string cell;
    while (std::getline(ss, cell, ',')) {
      const auto b = cell.find_first_not_of(" \t\r"), e = cell.find_last_not_of(" \t\r");
      cells.push_back(b == std::string::npos ? "" : cell.substr(b, e - b + 1));
    }
    return cells;
  };
  while (std::getline(in, line)) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    if (line[0] == '#') {
      table.comments.push_back(line);
      continue;
    }
    const auto cells = split(line);
    if (table.columns.empty()) {
      table.columns = cells;
      table.values.assign(cells.size(), {});
      continue;
    }
    if (cells.size() != table.columns.size())
      throw UserError(file + ":" + std::to_string(line_no) + ": " + std::to_string(cells.size()) +
                      " values, the header has " + std::to_string(table.columns.size()));
    for (std::size_t c = 0; c < cells.size(); ++c) {
      std::size_t used = 0;
      double v = 0.0;
      try {
        v = std::stod(cells[c], &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != cells[c].size() || !std::isfinite(v))
        throw UserError(file + ":" + std::to_string(line_no) + ": column '" + table.columns[c] +
                        "': '" + cells[c] + "' is not a finite number");
      table.values[c].push_back(v);
    }
  }
  if (table.columns.empty() || table.values.front().empty())
    throw UserError(file + ": no header or no data rows");
  return table;
}

std::optional<double> InterpolateFirstCrossing(const std::vector<double>& x, const std::vector<double>& y,
                                               double x_query) {
  for (std::size_t k = 0; k + 1 < x.size(); ++k) {
    const double x0 = x[k], x1 = x[k + 1];
    if ((x0 <= x_query && x_query <= x1) || (x1 <= x_query && x_query <= x0)) {
      if (x1 == x0) return y[k];
      const double t = (x_query - x0) / (x1 - x0);
      return y[k] + t * (y[k + 1] - y[k]);
    }
  }
  return std::nullopt;
}

std::optional<HeckelFit> FitHeckel(const std::vector<double>& axial_stress_Pa,
                                   const std::vector<double>& relative_density, double lo_Pa, double hi_Pa) {
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (std::size_t k = 0; k < axial_stress_Pa.size(); ++k) {
    const double s = axial_stress_Pa[k], rho = relative_density[k];
    if (!(s >= lo_Pa && s <= hi_Pa) || !(rho < 1.0)) continue;
    const double h = std::log(1.0 / (1.0 - rho));
    n += 1;
    sx += s;
    sy += h;
    sxx += s * s;
    sxy += s * h;
  }
  if (n < 3) return std::nullopt;
  const double denominator = n * sxx - sx * sx;
  if (!(denominator > 0)) return std::nullopt;
  HeckelFit fit;
  fit.slope_per_Pa = (n * sxy - sx * sy) / denominator;
  fit.intercept = (sy - fit.slope_per_Pa * sx) / n;
  fit.points = static_cast<int>(n);
  if (!(fit.slope_per_Pa > 0)) return std::nullopt;
  fit.yield_pressure_Pa = 1.0 / fit.slope_per_Pa;
  return fit;
}

}  // namespace mpdem::validate
