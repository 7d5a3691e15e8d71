#include "cwp/app/run_report.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/plot/figure.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

std::string Base64(const std::string& in) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v = (static_cast<unsigned char>(in[i]) << 16) | (static_cast<unsigned char>(in[i + 1]) << 8) |
                       static_cast<unsigned char>(in[i + 2]);
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += k[(v >> 6) & 63];
    out += k[v & 63];
  }
  if (i + 1 == in.size()) {
    const unsigned v = static_cast<unsigned char>(in[i]) << 16;
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += "==";
  } else if (i + 2 == in.size()) {
    const unsigned v = (static_cast<unsigned char>(in[i]) << 16) | (static_cast<unsigned char>(in[i + 1]) << 8);
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += k[(v >> 6) & 63];
    out += '=';
  }
  return out;
}

namespace {

std::string Html(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else o += c;
  }
  return o;
}

std::string Num(const json& v, const char* fmt = "%.3f") {
  if (!v.is_number()) return "&ndash;";
  char buf[64];
  std::snprintf(buf, sizeof(buf), fmt, v.get<double>());
  return buf;
}

const std::map<std::string, std::string> kLabels = {{"dlearning", "D-learning (images)"},
                                                    {"mlvs", "MLVS (images)"},
                                                    {"pbvs", "PBVS (true position)"},
                                                    {"photometric", "photometric VS (images)"}};

// |r - r*| against time for every run of one controller, and the median at each time.
void ErrorSeries(const json& eval, std::vector<double>& t_med, std::vector<double>& e_med,
                 std::vector<PlotLine>& runs, const Rgb& color, int max_runs) {
  const std::vector<double> r_star = eval.at("r_star").get<std::vector<double>>();
  std::map<long, std::vector<double>> by_time;  // t in ms -> errors (the held value after a run ends)
  double t_end = 0;
  std::vector<std::pair<std::vector<double>, std::vector<double>>> all;
  for (const auto& r : eval.at("runs")) {
    const auto& tr = r.at("trajectory");
    std::vector<double> t = tr.at("t").get<std::vector<double>>(), e;
    for (const auto& p : tr.at("p")) {
      const double dx = p[0].get<double>() - r_star[0], dy = p[1].get<double>() - r_star[1],
                   dz = p[2].get<double>() - r_star[2];
      e.push_back(std::sqrt(dx * dx + dy * dy + dz * dz));
    }
    if (!t.empty()) t_end = std::max(t_end, t.back());
    all.push_back({t, e});
  }
  for (size_t i = 0; i < all.size(); ++i) {
    if (static_cast<int>(i) % std::max<int>(1, static_cast<int>(all.size()) / max_runs) == 0) {
      PlotLine l;
      l.x = all[i].first;
      l.y = all[i].second;
      l.color = color;
      l.alpha = 0.18;
      l.width_px = 0.8;
      runs.push_back(l);
    }
  }
  for (double t = 0; t <= t_end + 1e-9; t += 0.2) {
    std::vector<double> vals;
    for (const auto& [ts, es] : all) {
      if (ts.empty()) continue;
      const auto it = std::upper_bound(ts.begin(), ts.end(), t + 1e-9);
      const size_t idx = it == ts.begin() ? 0 : static_cast<size_t>(it - ts.begin() - 1);
      vals.push_back(es[idx]);  // stopped runs hold their last error
    }
    std::sort(vals.begin(), vals.end());
    t_med.push_back(t);
    e_med.push_back(vals.empty() ? NAN : vals[vals.size() / 2]);
  }
}

}  // namespace

void WriteRunReport(const fs::path& dir, const std::vector<std::string>& controllers, const json& config) {
  std::map<std::string, json> evals;
  for (const auto& k : controllers) {
    const fs::path p = dir / "eval" / k / "evaluation.json";
    CWP_THROW_IF(!fs::exists(p), p.string(), ": missing (run the evaluate stage)");
    evals[k] = json::parse(ReadFile(p));
  }
  const json policy = json::parse(ReadFile(dir / "policy" / "report.json"));
  const json encoder = json::parse(ReadFile(dir / "encoder" / "encoder_report.json"));

  json metrics = {{"format", "cwp-run-metrics"}, {"config", config}, {"controllers", json::object()}};
  for (const auto& k : controllers) {
    const json& s = evals[k].at("summary");
    metrics["controllers"][k] = {{"grid", s.at("grid")}, {"random", s.at("random")}, {"overall", s.at("overall")},
                                 {"seed", evals[k].at("seed")}, {"vehicle", evals[k].at("vehicle_name")}};
  }
  const json& ly = policy.at("lyapunov");
  metrics["lyapunov"] = {{"certified", ly.at("certified")},
                         {"eta_per_s", ly.at("eta")},
                         {"alpha", ly.at("alpha")},
                         {"lambda_per_s", ly.at("lambda")},
                         {"training_samples_decreasing_fraction", ly.at("satisfied_fraction")},
                         {"samples_below_noise_floor", ly.at("num_excluded")},
                         {"noise_floor", ly.at("state_norm_floor")},
                         {"policy_eta_per_s", policy.at("eta_policy")},
                         {"policy_satisfied_fraction", policy.at("policy_satisfied_fraction")}};
  metrics["encoder"] = encoder.at("quality_held_out");
  metrics["encoder"]["encode_latency_ms_median"] = encoder.at("encode_latency_ms_median");

  // Figures.
  EnsureDirectory(dir / "figures");
  PlotPanel err;
  err.title = "servo error, every start (thin) and median (thick)";
  err.xlabel = "t [s]";
  err.ylabel = "|r - r*| [m]";
  int ci = 0;
  for (const auto& k : controllers) {
    std::vector<double> tm, em;
    std::vector<PlotLine> runs;
    const Rgb color = PaletteColor(ci++);
    ErrorSeries(evals[k], tm, em, runs, color, 30);
    for (auto& l : runs) err.lines.push_back(l);
    PlotLine med;
    med.x = tm;
    med.y = em;
    med.color = color;
    med.width_px = 2.6;
    med.label = kLabels.at(k);
    err.lines.push_back(med);
  }
  WriteFigurePng(dir / "figures" / "servo_error.png", {err}, {.title = "", .columns = 1, .panel_width_px = 900, .panel_height_px = 500});

  // Trajectories of the held-out random starts: y-z (facing the painting) and x-y (from above).
  std::vector<PlotPanel> views(2);
  views[0].title = "held-out flights, seen from the painting";
  views[0].xlabel = "y [m]";
  views[0].ylabel = "z [m]";
  views[1].title = "from above";
  views[1].xlabel = "y [m]";
  views[1].ylabel = "x [m] (distance to the wall)";
  views[0].equal_aspect = views[1].equal_aspect = true;
  ci = 0;
  for (const auto& k : controllers) {
    const Rgb color = PaletteColor(ci++);
    if (k != "dlearning" && k != "pbvs") continue;
    bool first = true;
    for (const auto& r : evals[k].at("runs")) {
      if (r.at("start_set") != "random") continue;
      PlotLine a, b;
      for (const auto& p : r.at("trajectory").at("p")) {
        a.x.push_back(p[1]);
        a.y.push_back(p[2]);
        b.x.push_back(p[1]);
        b.y.push_back(p[0]);
      }
      a.color = b.color = color;
      a.width_px = b.width_px = 1.2;
      if (first) a.label = b.label = kLabels.at(k);
      first = false;
      views[0].lines.push_back(a);
      views[1].lines.push_back(b);
    }
  }
  if (!views[0].lines.empty())
    WriteFigurePng(dir / "figures" / "trajectories.png", views, {.title = "", .columns = 2, .panel_width_px = 560, .panel_height_px = 480});

  WriteFileAtomic(dir / "metrics.json", metrics.dump(1) + "\n");

  // HTML.
  std::ostringstream h;
  h << "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>cwp run report</title><style>"
       "body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}"
       "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}"
       "th{background:#f3f3f3}td:first-child{text-align:left}img{max-width:100%}</style></head><body>";
  h << "<h1>Control with Patterns: visual servoing from images</h1>";
  h << "<p>Learned controller u = c(s(I) - s(I*)) from PBVS flights (offline D-learning in the "
    << encoder.at("options").at("latent_dim").get<int>() << "-dimensional latent space of the image encoder), "
    << "compared through the same closed-loop harness with the baselines. Vehicle: "
    << Html(evals.begin()->second.at("vehicle_name").get<std::string>()) << ".</p>";
  h << "<h2>Closed loop</h2><table><tr><th>controller</th><th>grid converged</th><th>held-out converged</th>"
       "<th>median final error [m]</th><th>mean final error [m]</th><th>median time to converge [s]</th>"
       "<th>median path ratio</th></tr>";
  for (const auto& k : controllers) {
    const json& s = evals[k].at("summary");
    h << "<tr><td>" << kLabels.at(k) << "</td><td>" << s["grid"]["converged"] << "/" << s["grid"]["runs"]
      << "</td><td>" << s["random"]["converged"] << "/" << s["random"]["runs"] << "</td><td>"
      << Num(s["overall"]["median_final_error_m"]) << "</td><td>" << Num(s["overall"]["mean_final_error_m"])
      << "</td><td>" << Num(s["overall"]["median_time_to_converge_s"], "%.2f") << "</td><td>"
      << Num(s["overall"]["median_path_ratio"], "%.2f") << "</td></tr>";
  }
  h << "</table><p>Converged: within " << Num(evals.begin()->second["options"]["converge_radius_m"], "%.2f")
    << " m of r* for " << Num(evals.begin()->second["options"]["converge_hold_s"], "%.1f") << " s.</p>";
  h << "<h2>Lyapunov evidence</h2><ul>";
  h << "<li>V(e) = e'Pe on the latent training data: " << (ly.at("certified").get<bool>() ? "certified" : "NOT certified")
    << ", eta = " << Num(ly["eta"], "%.4f") << " 1/s, |e(t)| &le; " << Num(ly["alpha"], "%.2f") << " |e(0)| exp(-"
    << Num(ly["lambda"], "%.4f") << " t); decreasing on " << Num(ly["satisfied_fraction"], "%.4f")
    << " of the sample pairs above the noise floor |e| &ge; " << Num(ly["state_norm_floor"], "%.3f") << " ("
    << ly["num_excluded"] << " samples below it).</li>";
  h << "<li>Learned policy: D(e, c(e)) &le; -eta |e|^2 with eta = " << Num(policy["eta_policy"], "%.4f")
    << " 1/s on " << Num(policy["policy_satisfied_fraction"], "%.4f") << " of the training samples.</li>";
  h << "</ul>";
  h << "<h2>Encoder</h2><p>Held-out flights: Pearson " << Num(metrics["encoder"]["pearson_latent_vs_position_distance"])
    << ", Spearman " << Num(metrics["encoder"]["spearman_latent_vs_position_distance"])
    << " (latent vs position distance); nearest-neighbour retrieval "
    << Num(metrics["encoder"]["nn_retrieval_error_median_cm"], "%.1f") << " cm median; encode "
    << Num(metrics["encoder"]["encode_latency_ms_median"], "%.2f") << " ms per frame.</p>";
  auto img = [&](const fs::path& p, const std::string& caption) {
    if (!fs::exists(p)) return;
    h << "<figure><img alt=\"" << Html(caption) << "\" src=\"data:image/png;base64," << Base64(ReadFile(p))
      << "\"><figcaption>" << Html(caption) << "</figcaption></figure>";
  };
  img(dir / "figures" / "servo_error.png", "Servo error |r - r*| against time (cf. the paper's figure cwpvsrl b).");
  img(dir / "figures" / "trajectories.png", "Held-out flights of PBVS and of the D-learning controller (cf. RealResult b).");
  img(dir / "encoder" / "latent_pca.png", "Latent trajectories of planar motions (cf. MetricLearning b).");
  img(dir / "encoder" / "training_loss.png", "Encoder training loss.");
  h << "<h2>Configuration</h2><pre>" << Html(config.dump(2)) << "</pre></body></html>\n";
  WriteFileAtomic(dir / "report.html", h.str());
}

}  // namespace cwp
