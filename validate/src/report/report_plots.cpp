// The figures of the report, items 1-5 of docs/design.md §6.10, drawn with gnuplot. Every
// title that comes from data (stage labels, case names, file names) is `noenhanced` so that
// '_' and '^' print as written.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "report_analysis.h"
#include "report_build.h"

namespace mpdem::validate::report {

namespace fs = std::filesystem;

namespace {

std::string Num(double v) { return std::isfinite(v) ? Fmt(v, 10) : "NaN"; }

std::string Q(const std::string& s) { return GnuplotQuote(s); }

std::string ReadBinary(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Renders and collects <stem>.png and <stem>.svg.
void Render(const Gnuplot& gp, const std::string& stem, const std::string& body, PlotSize size,
            std::vector<ReportFile>* files) {
  const auto paths = gp.Render(stem, body, size);
  files->push_back({stem + ".png", "image/png", ReadBinary(paths[0]), true});
  files->push_back({stem + ".svg", "image/svg+xml", ReadBinary(paths[1]), false});
}

std::string JoinPlates(const std::vector<int>& plates) {
  std::string s;
  for (std::size_t i = 0; i < plates.size(); ++i) {
    if (i) s += ',';
    s += std::to_string(plates[i]);
  }
  return s;
}

// A readable name for a group of plates with equal histories (docs/design.md §3.4 indices).
std::string GroupName(const std::vector<int>& plates) {
  if (plates.size() == 12) return "all 12 plates";
  const bool axial = std::find(plates.begin(), plates.end(), 0) != plates.end();
  if (axial && plates.size() <= 2) return "plates " + JoinPlates(plates);
  if (!axial && plates.size() == 10) return "10 lateral plates";
  return "plates " + JoinPlates(plates);
}

// Keys inside narrow panels: symbol first, left-aligned text, a smaller font.
constexpr const char* kPanelKey =
    "set key top left Left reverse samplen 2 spacing 1.1 font ',10'\n";

// Panel layout of a multiplot: up to 3 columns.
PlotSize Layout(std::size_t panels, int* rows, int* cols) {
  *cols = static_cast<int>(std::min<std::size_t>(3, std::max<std::size_t>(1, panels)));
  *rows = static_cast<int>((panels + *cols - 1) / *cols);
  return {std::max(700, 470 * *cols), 120 + 400 * std::max(1, *rows)};
}

// Item 1 and 5 from a fit artifact: one panel per loading case.
void FitPlots(const FitInput& fit, std::size_t index, bool several, const Gnuplot& gp,
              DrawnPlots* drawn, std::vector<ReportFile>* files) {
  const std::string suffix = several ? "_" + std::to_string(index + 1) : "";
  const std::string who = fit.origin.label;
  int rows = 1, cols = 1;
  const PlotSize size = Layout(fit.cases.size(), &rows, &cols);
  std::ostringstream force, residual;
  const std::string common =
      "set grid\nset xlabel \"plate strain ε = (R − d)/R of the fastest plate (1)\"\n";
  force << "set multiplot layout " << rows << "," << cols << " title "
        << Q("Contact force vs plate position: PD (points) and fitted law (lines) [" + who + "]")
        << " noenhanced font ',13'\n"
        << common << "set ylabel \"plate force F (N)\"\n"
        << kPanelKey;
  residual << "set multiplot layout " << rows << "," << cols << " title "
           << Q("Fit residuals per loading case: law minus PD force [" + who + "]")
           << " noenhanced font ',13'\n"
           << common << "set ylabel \"residual F_{law} − F_{PD} (N)\"\n"
           << kPanelKey;
  for (std::size_t k = 0; k < fit.cases.size(); ++k) {
    const FitCase& c = fit.cases[k];
    std::ostringstream data;
    data << "# loading_strain, then per plate group: F_PD used, F_PD unused, F_law loading, residual "
            "used, residual unused, F_law unloading\n";
    bool any_unused = false, any_unloading = false;
    for (std::size_t r = 0; r < c.rows; ++r) {
      data << Num(c.loading_strain[r]);
      // The unloading line starts at the last loading row (the peak), so the two lines meet.
      const bool unloading = c.unloading[r];
      const bool peak = !unloading && r + 1 < c.rows && c.unloading[r + 1];
      any_unloading = any_unloading || unloading;
      for (std::size_t g = 0; g < c.groups; ++g) {
        const double fd = c.force_data_N[r * c.groups + g], fm = c.force_model_N[r * c.groups + g];
        const bool used = c.used[r];
        any_unused = any_unused || !used;
        data << ' ' << (used ? Num(fd) : "NaN") << ' ' << (used ? "NaN" : Num(fd)) << ' '
             << (unloading ? "NaN" : Num(fm)) << ' ' << (used ? Num(fm - fd) : "NaN") << ' '
             << (used ? "NaN" : Num(fm - fd)) << ' ' << (unloading || peak ? Num(fm) : "NaN");
      }
      data << '\n';
    }
    const fs::path file =
        gp.WriteData("fit" + suffix + "_case" + std::to_string(k) + ".dat", data.str());
    const std::string f = Q(file.string());
    // A case the fit gave weight 0 is held out: its line is the law's prediction.
    const engine::Json& fit_case = fit.summary.contains("cases") && fit.summary["cases"].contains(c.name)
                                       ? fit.summary["cases"][c.name]
                                       : engine::Json::object();
    const bool held_out = fit_case.is_object() && fit_case.value("weight", 1.0) == 0.0;
    force << "set title " << Q(held_out ? c.name + " (held out)" : c.name) << " noenhanced\nplot ";
    residual << "set title " << Q(c.name)
             << " noenhanced\nplot 0 with lines lc rgb 'gray50' notitle";
    for (std::size_t g = 0; g < c.groups; ++g) {
      const std::string name = GroupName(c.group_plates[g]);
      const std::size_t col = 2 + 6 * g;
      const int lc = static_cast<int>(g) + 1;
      force << (g ? ", " : "") << f << " using 1:" << col + 2 << " with lines lw 2 lc " << lc
            << " title " << Q(name + ": law") << " noenhanced, " << f << " using 1:" << col
            << " with points pt 7 ps 0.8 lc " << lc << " title " << Q(name + ": PD")
            << " noenhanced";
      if (any_unloading)
        force << ", " << f << " using 1:" << col + 5 << " with lines lw 2 dt 2 lc " << lc << " title "
              << Q(name + ": law, unloading") << " noenhanced";
      residual << ", " << f << " using 1:" << col + 3 << " with points pt 7 ps 0.8 lc " << lc
               << " title " << Q(name) << " noenhanced";
      if (any_unused) {
        force << ", " << f << " using 1:" << col + 1 << " with points pt 6 ps 0.8 lc " << lc
              << " notitle";
        residual << ", " << f << " using 1:" << col + 4 << " with points pt 6 ps 0.8 lc " << lc
                 << " notitle";
      }
    }
    // One key entry for the open symbol of every group.
    if (any_unused) {
      force
          << ", keyentry with points pt 6 ps 0.8 lc rgb 'black' title 'PD, outside the fit window'";
      residual
          << ", keyentry with points pt 6 ps 0.8 lc rgb 'black' title 'outside the fit window'";
    }
    force << "\n";
    residual << "\n";
  }
  force << "unset multiplot\n";
  residual << "unset multiplot\n";
  Render(gp, "contact_force" + suffix, force.str(), size, files);
  drawn->plots.push_back(
      {1, "contact_force" + suffix, "Contact force vs plate position [" + who + "]",
       "Force on each plate group vs the strain of the fastest plate, for every loading case: "
       "PD plate forces (points; open points lie outside the fit's strain window) and the "
       "fitted multipoint law (lines; dashed: its unloading branch, for a law fitted to unloading "
       "steps); cases the fit held out (weight 0) say so in their title, "
       "their line is a prediction. Plates with equal histories are averaged, as in the fit."});
  Render(gp, "fit_residuals" + suffix, residual.str(), size, files);
  drawn->plots.push_back(
      {5, "fit_residuals" + suffix, "Fit residuals per case [" + who + "]",
       "Model minus PD force of each plate group at every valid step, per loading case."});
}

// Item 1 without a fit: the PD (or imported) curves alone.
void CurvePlot(const std::vector<CurveInput>& curves, const Gnuplot& gp, DrawnPlots* drawn,
               std::vector<ReportFile>* files) {
  int rows = 1, cols = 1;
  const PlotSize size = Layout(curves.size(), &rows, &cols);
  std::ostringstream s;
  s << "set multiplot layout " << rows << "," << cols
    << " title \"Contact force vs plate position (plate curves; no fit given)\" font ',13'\n"
    << "set grid\nset xlabel \"plate strain ε = (R − d)/R of the fastest plate (1)\"\n"
    << "set ylabel \"plate force F (N)\"\n"
    << kPanelKey;
  for (std::size_t k = 0; k < curves.size(); ++k) {
    const calibrate::PlateCurves& c = curves[k].curves;
    // Plates with identical distance histories form one group (their mean is plotted).
    std::vector<std::vector<int>> groups;
    for (int a = 0; a < calibrate::kPlates; ++a) {
      if (!c.present[a]) continue;
      bool placed = false;
      for (auto& g : groups) {
        bool same = true;
        for (int st = 0; st < c.steps() && same; ++st)
          same = c.distance(st, a) == c.distance(st, g.front());
        if (same) {
          g.push_back(a);
          placed = true;
          break;
        }
      }
      if (!placed) groups.push_back({a});
    }
    std::ostringstream data;
    for (int st = 0; st < c.steps(); ++st) {
      if (!c.step_valid[st]) continue;
      double loading = -INFINITY;
      for (const auto& g : groups)
        for (int a : g) loading = std::max(loading, c.strain(st, a));
      data << Num(loading);
      for (const auto& g : groups) {
        double sum = 0;
        for (int a : g) sum += c.force(st, a);
        data << ' ' << Num(sum / static_cast<double>(g.size()));
      }
      data << '\n';
    }
    const std::string f =
        Q(gp.WriteData("curves_" + std::to_string(k) + ".dat", data.str()).string());
    s << "set title " << Q(c.case_name + " (" + curves[k].origin.label + ")")
      << " noenhanced\nplot ";
    for (std::size_t g = 0; g < groups.size(); ++g)
      s << (g ? ", " : "") << f << " using 1:" << g + 2 << " with linespoints pt 7 ps 0.8 lc "
        << g + 1 << " title "
        << Q(GroupName(groups[g]) + ": " + (c.source.empty() ? "curve" : c.source))
        << " noenhanced";
    s << "\n";
  }
  s << "unset multiplot\n";
  Render(gp, "contact_force", s.str(), size, files);
  drawn->plots.push_back(
      {1, "contact_force", "Contact force vs plate position (plate curves)",
       "Force on each plate group vs the strain of the fastest plate, for every loading case "
       "given. No fit was given to this report, so no law curves are drawn."});
}

struct CompactionFiles {
  std::string loading, unloading, heckel_line;
  bool has_unloading = false;
  std::optional<HeckelFit> heckel;
};

// The Heckel line drawn over the part of the window that the data cover.
std::string HeckelLineData(const HeckelFit& h, const std::vector<double>& stress_Pa,
                           const ReportOptions& o) {
  double lo = INFINITY, hi = -INFINITY;
  for (double s : stress_Pa)
    if (s >= o.heckel_lo_Pa && s <= o.heckel_hi_Pa) lo = std::min(lo, s), hi = std::max(hi, s);
  std::ostringstream line;
  for (double s : {lo, hi}) line << Num(s) << ' ' << Num(h.slope_per_Pa * s + h.intercept) << '\n';
  return line.str();
}

std::string ReferenceTitle(const ReferenceCurve& ref) {
  return "MCC reference, " + ref.label + " (" + ref.file.filename().string() + ")";
}

// Items 2, 3, 4 from the die-compaction time series.
void CompactionPlots(const ReportInputs& in, const ReportOptions& options, const Gnuplot& gp,
                     DrawnPlots* drawn, std::vector<ReportFile>* files) {
  std::vector<CompactionFiles> cf;
  double max_stress = 0;
  for (std::size_t i = 0; i < in.compactions.size(); ++i) {
    const CompactionInput& c = in.compactions[i];
    CompactionFiles f;
    std::ostringstream load, unload;
    load << "# axial_stress_Pa relative_density lateral_to_axial ln(1/(1-rho)) ratio_shown\n";
    unload << load.str();
    double peak = 0;
    for (double s : c.axial_stress_Pa) peak = std::max(peak, s);
    max_stress = std::max(max_stress, peak);
    std::size_t last_loading = 0;
    auto row = [&](std::ostream& o, std::size_t k) {
      const double s = c.axial_stress_Pa[k], rho = c.relative_density[k];
      const double ratio = s > 0 ? c.lateral_stress_Pa[k] / s : NAN;
      // The ratio of two small, noisy stresses says nothing: shown above 2% of the peak.
      o << Num(s) << ' ' << Num(rho) << ' ' << Num(ratio) << ' '
        << Num(rho < 1 ? std::log(1 / (1 - rho)) : NAN) << ' ' << Num(s > 0.02 * peak ? ratio : NAN)
        << '\n';
    };
    for (std::size_t k = 0; k < c.axial_stress_Pa.size(); ++k)
      if (!c.unloading[k]) row(load, k), last_loading = k;
    bool first = true;
    for (std::size_t k = 0; k < c.axial_stress_Pa.size(); ++k)
      if (c.unloading[k]) {
        if (first) row(unload, last_loading);  // the unloading line starts at the peak
        first = false;
        row(unload, k);
        f.has_unloading = true;
      }
    const std::string stem = "compaction_" + std::to_string(i);
    f.loading = Q(gp.WriteData(stem + "_loading.dat", load.str()).string());
    f.unloading = Q(gp.WriteData(stem + "_unloading.dat", unload.str()).string());
    f.heckel = HeckelOf(c, options.heckel_lo_Pa, options.heckel_hi_Pa);
    if (f.heckel)
      f.heckel_line = Q(gp.WriteData(stem + "_heckel.dat",
                                     HeckelLineData(*f.heckel, LoadingBranch(c).stress_Pa, options))
                            .string());
    cf.push_back(std::move(f));
  }
  std::string ref_file, ref_line;
  std::optional<HeckelFit> ref_heckel;
  if (in.reference) {
    const ReferenceCurve& r = *in.reference;
    std::ostringstream d;
    d << "# axial_stress_Pa relative_density radial_to_axial ln(1/(1-rho))\n";
    for (std::size_t k = 0; k < r.axial_stress_Pa.size(); ++k) {
      const double rho = r.relative_density[k];
      d << Num(r.axial_stress_Pa[k]) << ' ' << Num(rho) << ' ' << Num(r.radial_to_axial_ratio[k])
        << ' ' << Num(rho < 1 ? std::log(1 / (1 - rho)) : NAN) << '\n';
      max_stress = std::max(max_stress, r.axial_stress_Pa[k]);
    }
    ref_file = Q(gp.WriteData("reference.dat", d.str()).string());
    ref_heckel = HeckelOf(r, options.heckel_lo_Pa, options.heckel_hi_Pa);
    if (ref_heckel)
      ref_line = Q(gp.WriteData("reference_heckel.dat",
                                HeckelLineData(*ref_heckel, r.axial_stress_Pa, options))
                       .string());
  }
  const std::string xrange = "set xrange [0:" + Num(1.05 * max_stress * 1e-6) + "]\n";
  const std::string xlabel = "set xlabel \"axial stress σ_a (MPa)\"\nset grid\n" + xrange;
  auto sim = [&](std::size_t i) {
    return in.compactions.size() == 1 ? "DEM (" + in.compactions[i].origin.label + ")"
                                      : "DEM " + in.compactions[i].origin.label;
  };
  const PlotSize size{1000, 700};

  // Item 2: relative density vs axial stress.
  {
    std::ostringstream s;
    s << "set title \"Relative density vs axial stress: die compaction\"\n"
      << xlabel
      << "set ylabel \"relative density ρ (1)\"\nset key bottom right Left reverse box "
         "opaque\nplot ";
    bool comma = false;
    for (std::size_t i = 0; i < cf.size(); ++i) {
      s << (comma ? ", " : "") << cf[i].loading << " using ($1/1e6):2 with lines lw 2 dt 1 lc "
        << i + 1 << " title " << Q(sim(i) + ", loading") << " noenhanced";
      comma = true;
      if (cf[i].has_unloading)
        s << ", " << cf[i].unloading << " using ($1/1e6):2 with lines lw 2 dt 2 lc " << i + 1
          << " title " << Q(sim(i) + ", unloading") << " noenhanced";
    }
    if (!ref_file.empty())
      s << (comma ? ", " : "") << ref_file
        << " using ($1/1e6):2 with points pt 5 ps 1.1 lc rgb 'black' title "
        << Q(ReferenceTitle(*in.reference)) << " noenhanced";
    s << "\n";
    Render(gp, "density_stress", s.str(), size, files);
    drawn->plots.push_back(
        {2, "density_stress", "Relative density vs axial stress",
         "Simulated die compaction (solid: loading, dashed: unloading) against the MCC reference "
         "(points, labelled with its provenance)."});
  }
  // Item 3: Heckel plot.
  {
    std::ostringstream s;
    s << "set title \"Heckel plot (lines: fits to the linear part, "
      << Fmt(options.heckel_lo_Pa * 1e-6, 4) << "–" << Fmt(options.heckel_hi_Pa * 1e-6, 4)
      << " MPa)\"\n"
      << xlabel
      << "set ylabel \"ln(1/(1 − ρ)) (1)\"\nset key top left Left reverse box opaque\nplot ";
    bool comma = false;
    for (std::size_t i = 0; i < cf.size(); ++i) {
      s << (comma ? ", " : "") << cf[i].loading << " using ($1/1e6):4 with lines lw 2 lc " << i + 1
        << " title " << Q(sim(i) + ", loading") << " noenhanced";
      comma = true;
      if (cf[i].heckel)
        s << ", " << cf[i].heckel_line << " using ($1/1e6):2 with lines lw 2 dt 3 lc " << i + 1
          << " title "
          << Q(sim(i) + ": Heckel line, yield pressure " +
               Fmt(cf[i].heckel->yield_pressure_Pa * 1e-6, 4) + " MPa")
          << " noenhanced";
    }
    if (!ref_file.empty()) {
      s << (comma ? ", " : "") << ref_file
        << " using ($1/1e6):4 with points pt 5 ps 1.1 lc rgb 'black' title "
        << Q(ReferenceTitle(*in.reference)) << " noenhanced";
      if (ref_heckel)
        s << ", " << ref_line << " using ($1/1e6):2 with lines lw 2 dt 3 lc rgb 'black' title "
          << Q("reference: Heckel line, yield pressure " +
               Fmt(ref_heckel->yield_pressure_Pa * 1e-6, 4) + " MPa")
          << " noenhanced";
    }
    s << "\n";
    Render(gp, "heckel", s.str(), size, files);
    drawn->plots.push_back(
        {3, "heckel", "Heckel plot",
         "ln(1/(1 − ρ)) vs axial stress on loading; dotted lines are least-squares lines on the "
         "linear part, whose inverse slope is the yield pressure P_y (Heckel 1961)."});
  }
  // Item 4: lateral/axial stress ratio.
  {
    std::ostringstream s;
    s << "set title \"Lateral/axial stress ratio vs axial stress\"\n"
      << xlabel
      << "set ylabel \"stress ratio σ_l/σ_a (1)\"\nset yrange [0:*]\nset key below Left "
         "reverse\nplot ";
    bool comma = false;
    for (std::size_t i = 0; i < cf.size(); ++i) {
      s << (comma ? ", " : "") << cf[i].loading << " using ($1/1e6):5 with lines lw 2 dt 1 lc "
        << i + 1 << " title " << Q(sim(i) + ", loading") << " noenhanced";
      comma = true;
      if (cf[i].has_unloading)
        s << ", " << cf[i].unloading << " using ($1/1e6):5 with lines lw 2 dt 2 lc " << i + 1
          << " title " << Q(sim(i) + ", unloading") << " noenhanced";
    }
    if (!ref_file.empty())
      s << (comma ? ", " : "") << ref_file
        << " using ($1/1e6):3 with points pt 5 ps 1.1 lc rgb 'black' title "
        << Q(ReferenceTitle(*in.reference) + ", radial/axial") << " noenhanced";
    s << "\n";
    Render(gp, "stress_ratio", s.str(), size, files);
    drawn->plots.push_back({4, "stress_ratio", "Lateral/axial stress ratio vs axial stress",
                            "Die-wall (lateral) over ram (axial) stress, simulated (solid: "
                            "loading, dashed: unloading; "
                            "shown above 2% of the peak stress) against the reference."});
  }
}

}  // namespace

DrawnPlots DrawPlots(const ReportInputs& in, const ReportOptions& options, const Gnuplot& gnuplot,
                     std::vector<ReportFile>* files) {
  DrawnPlots drawn;
  if (!in.fits.empty()) {
    for (std::size_t i = 0; i < in.fits.size(); ++i)
      FitPlots(in.fits[i], i, in.fits.size() > 1, gnuplot, &drawn, files);
  } else if (!in.curves.empty()) {
    CurvePlot(in.curves, gnuplot, &drawn, files);
    drawn.not_drawn.push_back("item 5 (fit residuals): no `fit` input");
  } else {
    drawn.not_drawn.push_back(
        "item 1 (contact force vs plate position): no `curves` or `fit` input");
    drawn.not_drawn.push_back("item 5 (fit residuals): no `fit` input");
  }
  if (!in.compactions.empty()) {
    CompactionPlots(in, options, gnuplot, &drawn, files);
  } else {
    for (const char* item : {"item 2 (relative density vs axial stress)", "item 3 (Heckel plot)",
                             "item 4 (lateral/axial stress ratio)"})
      drawn.not_drawn.push_back(std::string(item) + ": no `compaction` input");
  }
  std::stable_sort(drawn.plots.begin(), drawn.plots.end(),
                   [](const PlotInfo& a, const PlotInfo& b) { return a.item < b.item; });
  return drawn;
}

}  // namespace mpdem::validate::report
