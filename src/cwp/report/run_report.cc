#include "cwp/report/run_report.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/json_strict.h"
#include "cwp/core/statistics.h"
#include "cwp/plot/figure.h"
#include "cwp/report/controllers.h"
#include "cwp/report/run_evidence.h"
#include "cwp/report/tables.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

std::string Base64(const std::string& in) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v = (static_cast<unsigned char>(in[i]) << 16) |
                       (static_cast<unsigned char>(in[i + 1]) << 8) |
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
    const unsigned v =
        (static_cast<unsigned char>(in[i]) << 16) | (static_cast<unsigned char>(in[i + 1]) << 8);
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
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else
      o += c;
  }
  return o;
}

// Every table of the report sits in a box of its own that scrolls when the table
// is wider than the page.
constexpr const char* kTableOpen = "<div class=\"scroll\"><table>";
constexpr const char* kTableClose = "</table></div>";

// Markdown pipe tables -> HTML tables; other lines become paragraphs. Cells are
// escaped; the separator row (|---|) is dropped; ** marks bold.
std::string MarkdownTablesToHtml(const std::string& md) {
  std::ostringstream o;
  std::istringstream in(md);
  std::string line;
  bool open = false, header = false;
  while (std::getline(in, line)) {
    if (line.rfind("|", 0) == 0) {
      if (line.rfind("|---", 0) == 0) continue;
      if (!open) o << kTableOpen, open = header = true;
      o << "<tr>";
      std::vector<std::string> cells(1);
      for (size_t k = 1; k < line.size(); ++k) {
        if (line[k] == '\\' && k + 1 < line.size() && line[k + 1] == '|') {
          cells.back() += '|';  // an escaped pipe inside a cell
          ++k;
        } else if (line[k] == '|') {
          cells.emplace_back();
        } else {
          cells.back() += line[k];
        }
      }
      cells.pop_back();  // after the closing pipe
      for (std::string cell : cells) {
        while (!cell.empty() && cell.front() == ' ') cell.erase(0, 1);
        while (!cell.empty() && cell.back() == ' ') cell.pop_back();
        const bool bold = cell.size() > 4 && cell.rfind("**", 0) == 0 &&
                          cell.compare(cell.size() - 2, 2, "**") == 0;
        if (bold) cell = cell.substr(2, cell.size() - 4);
        const std::string esc = Html(cell);
        o << (header ? "<th>" : "<td>") << (bold ? "<b>" + esc + "</b>" : esc)
          << (header ? "</th>" : "</td>");
      }
      o << "</tr>\n";
      header = false;
    } else {
      if (open) o << kTableClose << "\n", open = false;
      if (!line.empty()) o << "<p>" << Html(line) << "</p>\n";
    }
  }
  if (open) o << kTableClose << "\n";
  return o.str();
}

std::string Num(const json& v, const char* fmt = "%.3f") {
  if (!v.is_number()) return "&ndash;";
  char buf[64];
  std::snprintf(buf, sizeof(buf), fmt, v.get<double>());
  return buf;
}

// The report's label of each controller, from the registry (controllers.h).
const std::map<std::string, std::string> kLabels = [] {
  std::map<std::string, std::string> labels;
  for (const auto& c : Controllers()) labels[c.name] = c.report_label;
  return labels;
}();

Eigen::MatrixXd MatrixFromJson(const json& j) {
  const int n = static_cast<int>(j.size());
  Eigen::MatrixXd m(n, n);
  for (int i = 0; i < n; ++i) {
    CWP_THROW_IF(static_cast<int>(j[i].size()) != n, "policy report: P is not square");
    for (int c = 0; c < n; ++c) m(i, c) = j[i][c].get<double>();
  }
  return m;
}

// The median over series (x ascending) on a grid of step dt; a series that
// ended holds its last value.
PlotLine MedianSeries(const std::vector<std::pair<std::vector<double>, std::vector<double>>>& all,
                      double dt) {
  PlotLine out;
  double t_end = 0;
  for (const auto& [ts, ys] : all)
    if (!ts.empty()) t_end = std::max(t_end, ts.back());
  for (double t = 0; t <= t_end + 1e-9 && !all.empty(); t += dt) {
    std::vector<double> vals;
    for (const auto& [ts, ys] : all) {
      if (ts.empty()) continue;
      const auto it = std::upper_bound(ts.begin(), ts.end(), t + 1e-9);
      vals.push_back(ys[it == ts.begin() ? 0 : static_cast<size_t>(it - ts.begin() - 1)]);
    }
    std::sort(vals.begin(), vals.end());
    out.x.push_back(t);
    out.y.push_back(vals.empty() ? NAN : vals[vals.size() / 2]);
  }
  return out;
}

// |r - r*| against time for every run of one controller, and the median at each time.
void ErrorSeries(const json& eval, std::vector<double>& t_med, std::vector<double>& e_med,
                 std::vector<PlotLine>& runs, const Rgb& color, int max_runs) {
  const std::vector<double> r_star = eval.at("r_star").get<std::vector<double>>();
  std::vector<std::pair<std::vector<double>, std::vector<double>>> all;
  for (const auto& r : eval.at("runs")) {
    const auto& tr = r.at("trajectory");
    std::vector<double> t = tr.at("t").get<std::vector<double>>(), e;
    for (const auto& p : tr.at("p")) {
      const double dx = p[0].get<double>() - r_star[0], dy = p[1].get<double>() - r_star[1],
                   dz = p[2].get<double>() - r_star[2];
      e.push_back(std::sqrt(dx * dx + dy * dy + dz * dz));
    }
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
  const PlotLine med = MedianSeries(all, 0.2);
  t_med = med.x;
  e_med = med.y;
}

// The page around the report's body: styles that keep everything within the
// page width (tables scroll in their own box, long lines wrap), the title, a
// table of contents, the body, and the configuration in a collapsed block.
std::string ReportPage(const std::string& body,
                       const std::vector<std::pair<std::string, std::string>>& contents,
                       const json& config) {
  std::ostringstream page;
  page << "<!DOCTYPE html><html><head><meta charset=\"utf-8\">"
          "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
          "<title>cwp run report</title><style>"
          "body{font-family:sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;color:#222;"
          "overflow-wrap:anywhere}"
          ".scroll{overflow-x:auto;max-width:100%}"
          "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px 8px;"
          "text-align:right;overflow-wrap:normal}"
          "th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}"
          "figure{margin:1em 0}img{max-width:100%;height:auto}"
          "pre{white-space:pre-wrap;word-break:break-all;background:#f8f8f8;padding:.5em}"
          "nav ol{columns:2}summary{cursor:pointer;font-weight:bold}"
          "</style></head><body>";
  page << "<h1 id=\"top\">Control with Patterns: visual servoing from images</h1>";
  page << "<nav><strong>Contents</strong><ol>";
  for (const auto& [id, title] : contents)
    page << "<li><a href=\"#" << id << "\">" << Html(title) << "</a></li>";
  page << "</ol></nav>";
  page << body;
  page << "<h2 id=\"configuration\">Configuration</h2><details id=\"configuration-block\">"
          "<summary>The run's configuration (JSON)</summary><pre>"
       << Html(config.dump(2)) << "</pre></details></body></html>\n";
  return page.str();
}

std::uint64_t SeedOf(const json& config) {
  return config.value("dlearning", json::object()).value("seed", 1ULL);
}

// Everything a run's report reads, loaded once: the evaluation.json of every
// controller (clean, perturbed within the encoder's augmentations and outside
// them), D-learning's report.json, the encoder's report and the latent sampling
// ({} when absent).
struct RunResults {
  fs::path dir;
  std::vector<std::string> controllers;
  json config;
  std::map<std::string, json> evals, perturbed, outside;
  json policy, encoder, sampling;
};

RunResults LoadRunResults(const fs::path& dir, const std::vector<std::string>& controllers,
                          const json& config) {
  RunResults r{dir, controllers, config, {}, {}, {}, {}, {}, {}};
  auto& [_dir, _controllers, _config, evals, perturbed, outside, policy, encoder, sampling] = r;
  for (const auto& k : controllers) {
    const fs::path p = dir / "eval" / k / "evaluation.json";
    CWP_THROW_IF(!fs::exists(p), p.string(), ": missing (run the evaluate stage)");
    evals[k] = ReadJsonFile(p);
  }
  for (const auto& k : controllers) {
    const fs::path p = dir / "eval" / "perturbed" / k / "evaluation.json";
    if (fs::exists(p)) perturbed[k] = ReadJsonFile(p);
    const fs::path q = dir / "eval" / "perturbed_outside" / k / "evaluation.json";
    if (fs::exists(q)) outside[k] = ReadJsonFile(q);
  }
  policy = ReadJsonFile(dir / "policy" / "report.json");
  encoder = ReadJsonFile(dir / "encoder" / "encoder_report.json");

  const fs::path sampling_path = dir / "latent_sampling.json";
  sampling = fs::exists(sampling_path) ? ReadJsonFile(sampling_path) : json::object();
  return r;
}

// The evidence of one policy evaluation (policy/report.json) for metrics.json.
json EvaluationMetrics(const json& e) {
  return json{{"certified", e.at("certified")},
              {"form", e.at("form")},
              {"eta_per_s", e.at("eta")},
              {"eta_norm_per_s", e.at("eta_norm")},
              {"eta_rate_per_s", e.at("eta_rate")},
              {"alpha", e.at("alpha")},
              {"lambda_per_s", e.at("lambda")},
              {"settling_bound_s", e.at("settling_bound_s")},
              {"k1", e.at("k1")},
              {"states_decreasing_fraction", e.at("satisfied_fraction")},
              {"violations", e.at("num_violations")},
              {"region_fraction", e.at("region").at("fraction")},
              {"heldout_states_decreasing_fraction", e.at("heldout_satisfied_fraction")},
              {"d_fit_rms_per_s", e.at("b_rms")},
              {"d_fit_rms_heldout_per_s", e.at("b_rms_heldout")},
              {"vdot_rms_per_s", e.at("vdot_rms")},
              {"d_fit_max_per_s", e.at("b")},
              {"pairs", e.at("num_pairs")},
              {"heldout_pairs", e.at("num_heldout_pairs")},
              {"pairs_excluded", e.at("num_excluded")},
              {"noise_floor", e.at("state_norm_floor")},
              {"ridge", e.at("ridge")},
              {"action_excitation", e.at("action_excitation")}};
}

// metrics.json's results of every controller in every condition, and the rules
// the evaluation judged them by.
json ControllerMetrics(const RunResults& r) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  json metrics = {{"format", "cwp-run-metrics"},
                  {"schema_version", 1},
                  {"config", config},
                  {"controllers", json::object()}};
  for (const auto& k : controllers) {
    const json& s = evals.at(k).at("summary");
    metrics["controllers"][k] = {{"grid", s.at("grid")},
                                 {"random", s.at("random")},
                                 {"overall", s.at("overall")},
                                 {"seed", evals.at(k).at("seed")},
                                 {"vehicle", evals.at(k).at("vehicle_name")}};
    if (s.contains("extrapolation") && s["extrapolation"].value("runs", 0) > 0)
      metrics["controllers"][k]["extrapolation"] = s["extrapolation"];
  }
  for (const auto& [k, e] : perturbed) {
    const json& s = e.at("summary");
    metrics["perturbed"][k] = {{"grid", s.at("grid")},
                               {"random", s.at("random")},
                               {"overall", s.at("overall")},
                               {"camera", e.at("camera")}};
  }
  for (const auto& [k, e] : outside) {
    const json& s = e.at("summary");
    metrics["perturbed_outside"][k] = {
        {"random", s.at("random")}, {"overall", s.at("overall")}, {"camera", e.at("camera")}};
  }
  if (!evals.empty()) {
    const json& o = evals.begin()->second.at("options");
    metrics["evaluation_rules"] = {
        {"horizon_s", o.value("stop_on_converge", true) ? json(nullptr) : o.at("time_limit_s")},
        {"stop_on_converge", o.value("stop_on_converge", true)},
        {"converged", "within converge_radius_m of r* for converge_hold_s, before the horizon"},
        {"converge_radius_m", o.at("converge_radius_m")},
        {"converge_hold_s", o.at("converge_hold_s")},
        {"converged_relative",
         "final error at the horizon <= max(relative_fraction |start - r*|, relative_floor_m)"},
        {"relative_fraction", o.value("relative_fraction", 0.1)},
        {"relative_floor_m", o.value("relative_floor_m", 0.01)},
        {"extrapolation_starts", o.value("extrapolation_starts", 0)},
        {"extrapolation_scale", o.value("extrapolation_scale", 1.5)}};
  }
  return metrics;
}

// metrics.json's evidence of D-learning: the final policy's and c_0's
// evaluations, the data's own certificate, the iterations and the sampling.
void PolicyMetrics(const RunResults& r, json& metrics) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  const json& ly = policy.at("evaluation");
  metrics["evaluation"] = EvaluationMetrics(ly);
  metrics["evaluation"]["what"] =
      "the final policy: D fitted to every pair, decrease at its own actions";
  metrics["initial_evaluation"] = EvaluationMetrics(policy.at("initial_evaluation"));
  metrics["initial_evaluation"]["what"] = "c_0, the behaviour clone, on the same data";
  if (policy.contains("data_certificate")) {
    const json& dc = policy["data_certificate"];
    metrics["data_certificate"] = {
        {"certified", dc.at("certified")},
        {"eta_per_s", dc.at("eta")},
        {"pairs_decreasing_fraction", dc.at("satisfied_fraction")},
        {"violations", dc.at("num_violations")},
        {"pairs_excluded", dc.at("num_excluded")},
        {"what", "the strict program: V decreasing along every logged pair"}};
  }
  metrics["dlearning"] = {{"mode", policy.value("mode", std::string("offline"))},
                          {"trust_region", policy.value("trust_region", 0.0)},
                          {"support", policy.value("support", 0.0)},
                          {"clone", policy.value("clone", json::object())},
                          {"stop_reason", policy.value("stop_reason", std::string())},
                          {"iterations", json::array()}};
  for (const auto& it : policy.at("iterations"))
    metrics["dlearning"]["iterations"].push_back(
        {{"k", it.at("k")},
         {"eta_per_s", it.at("eta")},
         {"certified", it.at("certified")},
         {"b_max_per_s", it.at("b")},
         {"b_rms_per_s", it.at("b_rms")},
         {"b_rms_heldout_per_s", it.at("b_rms_heldout")},
         {"states_decreasing_fraction", it.at("satisfied_fraction")},
         {"heldout_states_decreasing_fraction", it.at("heldout_satisfied_fraction")},
         {"num_trajectories", it.at("num_trajectories")},
         {"candidate_eta_per_s", it.at("candidate_eta")},
         {"accepted", it.at("policy_accepted")}});
  if (!sampling.empty()) metrics["latent_sampling"] = sampling;
}

// One learned controller's held-out results for one seed: clean, perturbed
// within and outside the encoder's augmentations, and outside the training box
// (null where not flown).
struct SeedResults {
  json clean, perturbed, outside, extrapolation;
};
SeedResults ReadSeedResults(const RunResults& r, const std::string& k,
                            const std::vector<std::uint64_t>& seeds, size_t i) {
  SeedResults s;
  if (i == 0) {
    s.clean = r.evals.at(k).at("summary").at("random");
    s.extrapolation = r.evals.at(k).at("summary").value("extrapolation", json());
    if (r.perturbed.count(k)) s.perturbed = r.perturbed.at(k).at("summary").at("random");
    if (r.outside.count(k)) s.outside = r.outside.at(k).at("summary").at("random");
  } else {
    const fs::path sd = fs::path("seeds") / std::to_string(seeds[i]) / k / "evaluation.json";
    const fs::path pc = r.dir / "eval" / sd, pp = r.dir / "eval" / "perturbed" / sd,
                   po = r.dir / "eval" / "perturbed_outside" / sd;
    CWP_THROW_IF(!fs::exists(pc), pc.string(), ": missing (run the evaluate stage)");
    const json cs = ReadJsonFile(pc).at("summary");
    s.clean = cs.at("random");
    s.extrapolation = cs.value("extrapolation", json());
    if (fs::exists(pp)) s.perturbed = ReadJsonFile(pp).at("summary").at("random");
    if (fs::exists(po)) s.outside = ReadJsonFile(po).at("summary").at("random");
  }
  if (s.extrapolation.is_object() && s.extrapolation.value("runs", 0) == 0)
    s.extrapolation = json();
  return s;
}

double NumberOr(const json& j, const char* key, double fallback) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? j[key].get<double>() : fallback;
}

// controller -> metric -> value per seed
using SeedValues = std::map<std::string, std::map<std::string, std::vector<double>>>;

// The paper's claims (section 4), measured.
json PaperClaims(SeedValues& values, const json& metrics, const std::vector<std::uint64_t>& seeds) {
  json claims = json::array();
  if (values.count("dlearning") && values.count("ddpg")) {
    const MeanSd d = ComputeMeanSd(values["dlearning"]["median_final_error_m"]);
    const MeanSd r = ComputeMeanSd(values["ddpg"]["median_final_error_m"]);
    const MeanSd dc = ComputeMeanSd(values["dlearning"]["convergence_rate"]);
    const MeanSd rc = ComputeMeanSd(values["ddpg"]["convergence_rate"]);
    const WelchTest w = ComputeWelchTest(values["dlearning"]["median_final_error_m"],
                                         values["ddpg"]["median_final_error_m"]);
    char buf[320];
    std::snprintf(buf, sizeof(buf),
                  "held-out median final error %.1f +- %.1f cm (D-learning) vs %.1f +- %.1f cm "
                  "(DDPG); converged %.0f%% vs %.0f%%; Welch p = %.2g",
                  100 * d.mean, 100 * d.sd, 100 * r.mean, 100 * r.sd, 100 * dc.mean, 100 * rc.mean,
                  w.p);
    const bool holds = d.mean < r.mean && dc.mean >= rc.mean && !(w.p >= 0.05);
    claims.push_back(
        {{"claim", "D-learning converges, with a smaller error than DDPG"},
         {"paper", "DDPG converged with a larger error (section 4, figure cwpvsrl)"},
         {"measured", buf},
         {"holds", holds},
         {"note", rc.mean > 0 ? "" : "our DDPG does not converge at all, unlike the paper's"},
         {"seeds", seeds}});
  }
  const json cl = metrics.value("closed_loop_lyapunov", json::object());
  if (cl.contains("dlearning") && cl.contains("ddpg")) {
    const json& a = cl["dlearning"]["random"];
    const json& b = cl["ddpg"]["random"];
    const double fa = NumberOr(a, "decreasing_fraction", NAN),
                 fb = NumberOr(b, "decreasing_fraction", NAN);
    const double ra = NumberOr(a, "median_final_over_initial_V", NAN),
                 rb = NumberOr(b, "median_final_over_initial_V", NAN);
    char buf[320];
    std::snprintf(buf, sizeof(buf),
                  "pairs with V decreasing along the held-out flights %.3f (D-learning) vs %.3f "
                  "(DDPG); median V(end)/V(start) %.3g vs %.3g",
                  fa, fb, ra, rb);
    claims.push_back(
        {{"claim", "V keeps decreasing under D-learning and not under DDPG"},
         {"paper", "figure cwpvsrl c: V decreases along the D-learning flights, not along DDPG's"},
         {"measured", buf},
         {"holds", ra < 1.0 && !(rb < 1.0) && fa > fb},
         {"seeds", json::array({seeds.front()})}});
  }
  return claims;
}

// Per seed, for every learned controller: its held-out results (clean and
// perturbed), their mean and standard deviation across seeds, Welch's test of
// D-learning against each other controller (metrics.json "seeds"), and the
// paper's claims ("paper_claims"). Returns the seeds.
std::vector<std::uint64_t> SeedsMetrics(const RunResults& r, json& metrics) {
  std::vector<std::uint64_t> seeds;
  if (r.config.contains("seeds"))
    seeds = r.config["seeds"].get<std::vector<std::uint64_t>>();
  else
    seeds.push_back(SeedOf(r.config));
  json block = {
      {"seeds", seeds}, {"set", "random (held-out starts)"}, {"controllers", json::object()}};
  SeedValues values;
  for (const auto& k : r.controllers) {
    if (!IsController(k) || !ControllerNamed(k).learned) continue;
    json per_seed = json::array();
    for (size_t i = 0; i < seeds.size(); ++i) {
      const SeedResults s = ReadSeedResults(r, k, seeds, i);
      json row = {{"seed", seeds[i]}, {"random", s.clean}};
      if (!s.perturbed.is_null()) row["perturbed_random"] = s.perturbed;
      if (!s.outside.is_null()) row["perturbed_outside_random"] = s.outside;
      if (!s.extrapolation.is_null()) row["extrapolation"] = s.extrapolation;
      per_seed.push_back(row);
      const std::pair<const char*, const json*> sets[] = {{"", &s.clean},
                                                          {"extrapolation_", &s.extrapolation},
                                                          {"outside_", &s.outside},
                                                          {"perturbed_", &s.perturbed}};
      for (const auto& [prefix, set] : sets)
        for (const char* m : {"convergence_rate", "median_final_error_m"})
          values[k][prefix + std::string(m)].push_back(NumberOr(*set, m, NAN));
      for (const char* m : {"median_time_to_converge_s", "relative_convergence_rate"})
        values[k][m].push_back(NumberOr(s.clean, m, NAN));
    }
    json stats = json::object();
    for (const auto& [metric, v] : values[k]) {
      const MeanSd ms = ComputeMeanSd(v);
      stats[metric] = {{"mean", ms.mean}, {"sd", ms.sd}, {"n", ms.n}, {"values", v}};
      if (k != "dlearning" && values.count("dlearning")) {
        const WelchTest w = ComputeWelchTest(values["dlearning"][metric], v);
        stats[metric]["welch_vs_dlearning"] = {{"t", w.t}, {"dof", w.dof}, {"p", w.p}};
      }
    }
    block["controllers"][k] = {{"per_seed", per_seed}, {"statistics", stats}};
  }
  block["test"] =
      "Welch's two-sided t-test across seeds, D-learning against the controller (p < 0.05: "
      "differs)";
  metrics["seeds"] = block;
  metrics["paper_claims"] = PaperClaims(values, metrics, seeds);
  return seeds;
}

// What the report derives from the results besides metrics.json: V's matrix,
// the latent closed-loop runs, the extra rows of the closed-loop table (D-learning
// after each iteration, the ablation) and the seeds.
struct Derived {
  Eigen::MatrixXd P;
  std::map<std::string, std::vector<LatentRun>> latent_runs;
  std::vector<std::pair<std::string, json>> extra_rows;
  std::vector<std::uint64_t> seeds;
};

// V(e) = e'Pe along the latent controllers' closed-loop runs (metrics.json
// "closed_loop_lyapunov").
void ClosedLoopLyapunovMetrics(const RunResults& r, json& metrics, Derived& d) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  const json& ly = policy.at("evaluation");
  // V(e(t)) along the closed-loop runs of the latent controllers.
  d.P = MatrixFromJson(ly.at("P"));
  const Eigen::MatrixXd& P = d.P;
  // The along-the-flight check is D's condition in the norm form, (V(e_{k+1}) -
  // V(e_k)) / dt <= -eta |e_k|^2, at the norm-form rate of the certified V.
  const double eta = ly.at("eta_norm").is_number() ? ly.at("eta_norm").get<double>() : 0.0;
  const double floor = ly.at("state_norm_floor").get<double>();
  const double spacing_s =
      sampling.contains("stride")
          ? sampling["stride"].get<int>() * sampling["frame_period_s"].get<double>()
          : config.value("latent", json::object()).value("stride", 15) / 30.0;
  auto& latent_runs = d.latent_runs;
  for (const auto& k : controllers) {
    std::vector<LatentRun> runs = LatentRuns(evals.at(k));
    if (runs.empty()) continue;
    json j = {{"pair_spacing_s", spacing_s}, {"noise_floor", floor}, {"eta_per_s", eta}};
    for (const char* set : {"grid", "random"})
      j[set] = MeasureDecrease(runs, P, eta, floor, spacing_s, set).ToJson();
    if (perturbed.count(k)) {
      const auto pr = LatentRuns(perturbed.at(k));
      j["perturbed_random"] = MeasureDecrease(pr, P, eta, floor, spacing_s, "random").ToJson();
    }
    metrics["closed_loop_lyapunov"][k] = j;
    latent_runs[k] = std::move(runs);
  }
}

// D-learning after each iteration and without the trust region, on the held-out starts.
void ExtraRows(const RunResults& r, json& metrics, Derived& d) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  auto& extra_rows = d.extra_rows;
  for (const auto& it : policy.at("iterations")) {
    const int k = it.at("k").get<int>();
    const fs::path p = dir / "eval" / "iterations" / std::to_string(k + 1) / "evaluation.json";
    if (!fs::exists(p)) continue;
    const json e = ReadJsonFile(p);
    extra_rows.emplace_back(
        "D-learning after iteration " + std::to_string(k + 1) +
            (it.at("policy_accepted").get<bool>() ? "" : " (candidate rejected: c_k kept)"),
        e);
    metrics["iterations_closed_loop"][std::to_string(k + 1)] = e.at("summary");
  }
  if (fs::exists(dir / "eval" / "no_trust_region" / "evaluation.json")) {
    const json e = ReadJsonFile(dir / "eval" / "no_trust_region" / "evaluation.json");
    extra_rows.emplace_back("D-learning without trust region or support (ablation)", e);
    metrics["ablation_no_trust_region"] = e.at("summary");
    const fs::path rp = dir / "policy_no_trust_region" / "report.json";
    if (fs::exists(rp)) {
      const json ablation = ReadJsonFile(rp);
      json& a = metrics["ablation_no_trust_region"];
      a["evaluation"] = EvaluationMetrics(ablation.at("evaluation"));
      int accepted = 0;
      for (const json& it : ablation.at("iterations"))
        accepted += it.at("policy_accepted").get<bool>() ? 1 : 0;
      a["accepted_candidates"] = accepted;  // 0: the ablation's policy is c_0
      a["stop_reason"] = ablation.value("stop_reason", "");
    }
  }
}

// figures/servo_error.png: |r - r*| of every run and the median, per controller.
void ServoErrorFigure(const RunResults& r) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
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
    ErrorSeries(evals.at(k), tm, em, runs, color, 30);
    for (auto& l : runs) err.lines.push_back(l);
    PlotLine med;
    med.x = tm;
    med.y = em;
    med.color = color;
    med.width_px = 2.6;
    med.label = kLabels.at(k);
    err.lines.push_back(med);
  }
  WriteFigurePng(dir / "figures" / "servo_error.png", {err},
                 {.title = "", .columns = 1, .panel_width_px = 900, .panel_height_px = 500});
}

void TrajectoriesFigure(const RunResults& r) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  // Trajectories of the held-out random starts: y-z (facing the painting) and x-y (from above).
  std::vector<PlotPanel> views(2);
  views[0].title = "held-out flights, seen from the painting";
  views[0].xlabel = "y [m]";
  views[0].ylabel = "z [m]";
  views[1].title = "from above";
  views[1].xlabel = "y [m]";
  views[1].ylabel = "x [m] (distance to the wall)";
  views[0].equal_aspect = views[1].equal_aspect = true;
  int ci = 0;
  for (const auto& k : controllers) {
    const Rgb color = PaletteColor(ci++);
    if (k != "dlearning" && k != "pbvs") continue;
    bool first = true;
    for (const auto& r : evals.at(k).at("runs")) {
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
    WriteFigurePng(dir / "figures" / "trajectories.png", views,
                   {.title = "", .columns = 2, .panel_width_px = 560, .panel_height_px = 480});
}

// Six level sets {z'Qz = v_max 0.3^l} of V restricted to a plane (Q's
// eigendecomposition `es`), dashed, drawn into `panel` when Q is positive definite.
void AddLevelSets(const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>& es, double v_max,
                  PlotPanel& panel) {
  if (es.eigenvalues().minCoeff() <= 0 || v_max <= 0) return;
  for (int level = 0; level < 6; ++level) {
    const double c = v_max * std::pow(0.3, level);
    PlotLine l;
    for (int a = 0; a <= 120; ++a) {
      const double th = 2 * M_PI * a / 120;
      const Eigen::Vector2d u(std::cos(th) * std::sqrt(c / es.eigenvalues()(0)),
                              std::sin(th) * std::sqrt(c / es.eigenvalues()(1)));
      const Eigen::Vector2d z = es.eigenvectors() * u;
      l.x.push_back(z(0));
      l.y.push_back(z(1));
    }
    l.color = Rgb{0.55, 0.55, 0.55};
    l.dashed = true;
    l.width_px = 1.0;
    if (level == 0) l.label = "level sets of V (factor 0.3)";
    panel.lines.push_back(l);
  }
}

void LyapunovAlongRunsFigure(const RunResults& r, const Derived& d) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  const Eigen::MatrixXd& P = d.P;
  const auto& latent_runs = d.latent_runs;
  // V(e(t)) / V(e(0)) along the held-out runs: D-learning against DDPG (and MLVS).
  {
    PlotPanel panel;
    panel.title = "V(e(t)) / V(e(0)) along the held-out flights (thin) and median (thick)";
    panel.xlabel = "t [s]";
    panel.ylabel = "V(e(t)) / V(e(0))";
    panel.log_y = true;
    int ci = 0;
    for (const auto& k : controllers) {
      const Rgb color = PaletteColor(ci++);
      if (!latent_runs.count(k) || k == "mlvs") continue;
      std::vector<std::pair<std::vector<double>, std::vector<double>>> series;
      for (const auto& r : latent_runs.at(k)) {
        if (r.set != "random") continue;
        PlotLine l;
        const double v0 = QuadraticV(P, r.e.front());
        for (size_t i = 0; i < r.t.size(); ++i) {
          l.x.push_back(r.t[i]);
          l.y.push_back(QuadraticV(P, r.e[i]) / v0);
        }
        l.color = color;
        l.alpha = 0.25;
        l.width_px = 0.8;
        series.push_back({l.x, l.y});
        panel.lines.push_back(l);
      }
      PlotLine med = MedianSeries(series, 0.2);
      med.color = color;
      med.width_px = 2.6;
      med.label = kLabels.at(k);
      panel.lines.push_back(med);
    }
    if (!panel.lines.empty())
      WriteFigurePng(dir / "figures" / "lyapunov_along_runs.png", {panel},
                     {.title = "", .columns = 1, .panel_width_px = 900, .panel_height_px = 500});
  }
}

void VPcaFigure(const RunResults& r, const Derived& d) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  const Eigen::MatrixXd& P = d.P;
  const auto& latent_runs = d.latent_runs;
  // The learned V on the PCA plane of the closed-loop latent errors, with the
  // held-out flights of D-learning and DDPG (cf. cwpvsrl c).
  if (latent_runs.count("dlearning")) {
    // The plane and the view are those of the D-learning flights; a DDPG flight
    // that leaves them is clipped at the frame.
    std::vector<Eigen::VectorXd> pts;
    for (const auto& r : latent_runs.at("dlearning"))
      if (r.set == "random") pts.insert(pts.end(), r.e.begin(), r.e.end());
    if (pts.size() >= 3) {
      Eigen::MatrixXd A(static_cast<Eigen::Index>(pts.size()), P.rows());
      for (size_t i = 0; i < pts.size(); ++i)
        A.row(static_cast<Eigen::Index>(i)) = pts[i].transpose();
      // Axes through e = 0 (the equilibrium), so no centring.
      Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeThinV);
      const Eigen::MatrixXd W = svd.matrixV().leftCols(2);
      const Eigen::Matrix2d Q = W.transpose() * P * W;  // V restricted to the plane
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(Q);
      PlotPanel panel;
      panel.title = "V(e) = e'Pe on the PCA plane of the flights (level sets) and held-out flights";
      panel.xlabel = "PC 1 of e";
      panel.ylabel = "PC 2 of e";
      panel.equal_aspect = true;
      double v_max = 0, extent = 0;
      for (const auto& e : pts) {
        const Eigen::Vector2d z = W.transpose() * e;
        v_max = std::max(v_max, z.dot(Q * z));
        extent = std::max(extent, z.cwiseAbs().maxCoeff());
      }
      if (extent > 0) {
        panel.xlim = std::make_pair(-1.3 * extent, 1.3 * extent);
        panel.ylim = std::make_pair(-1.3 * extent, 1.3 * extent);
      }
      AddLevelSets(es, v_max, panel);
      int ci = 0;
      for (const auto& k : controllers) {
        const Rgb color = PaletteColor(ci++);
        if (k != "dlearning" && k != "ddpg") continue;
        if (!latent_runs.count(k)) continue;
        bool first = true;
        for (const auto& r : latent_runs.at(k)) {
          if (r.set != "random") continue;
          PlotLine l;
          for (const auto& e : r.e) {
            const Eigen::Vector2d z = W.transpose() * e;
            l.x.push_back(z(0));
            l.y.push_back(z(1));
          }
          l.color = color;
          l.width_px = 1.1;
          if (first) l.label = kLabels.at(k);
          first = false;
          panel.lines.push_back(l);
        }
      }
      WriteFigurePng(dir / "figures" / "v_pca.png", {panel},
                     {.title = "", .columns = 1, .panel_width_px = 760, .panel_height_px = 620});
    }
  }
}

void OneFlightFigure(const RunResults& r, const Derived& d) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  const Eigen::MatrixXd& P = d.P;
  const auto& latent_runs = d.latent_runs;
  // One flight of the D-learning controller (cf. RealResult a): position error,
  // latent error and commanded velocity against time.
  if (latent_runs.count("dlearning")) {
    const LatentRun* run = nullptr;
    for (const auto& r : latent_runs.at("dlearning"))
      if (r.set == "random") {
        run = &r;
        break;
      }
    if (run) {
      const std::vector<double> r_star =
          evals.at("dlearning").at("r_star").get<std::vector<double>>();
      std::vector<PlotPanel> panels(3);
      panels[0].title = "position error r - r*";
      panels[0].ylabel = "[m]";
      panels[1].title = "latent error";
      panels[1].ylabel = "|e| and sqrt(V(e))";
      panels[2].title = "commanded velocity";
      panels[2].ylabel = "[m/s]";
      const char* axis[] = {"x", "y", "z"};
      for (int a = 0; a < 3; ++a) {
        PlotLine pe, ve;
        for (size_t i = 0; i < run->t.size(); ++i) {
          pe.x.push_back(run->t[i]);
          pe.y.push_back(run->p[i](a) - r_star[a]);
          ve.x.push_back(run->t[i]);
          ve.y.push_back(run->v[i](a));
        }
        pe.color = ve.color = PaletteColor(a);
        pe.label = ve.label = axis[a];
        panels[0].lines.push_back(pe);
        panels[2].lines.push_back(ve);
      }
      PlotLine en, vn;
      for (size_t i = 0; i < run->t.size(); ++i) {
        en.x.push_back(run->t[i]);
        en.y.push_back(run->e[i].norm());
        vn.x.push_back(run->t[i]);
        vn.y.push_back(std::sqrt(std::max(0.0, QuadraticV(P, run->e[i]))));
      }
      en.color = PaletteColor(3);
      en.label = "|e|";
      vn.color = PaletteColor(4);
      vn.label = "sqrt(V(e))";
      panels[1].lines = {en, vn};
      for (auto& pn : panels) pn.xlabel = "t [s]";
      char title[160];
      std::snprintf(title, sizeof(title),
                    "one held-out flight of the D-learning controller from (%.2f, %.2f, %.2f) m",
                    run->p.front()(0), run->p.front()(1), run->p.front()(2));
      WriteFigurePng(dir / "figures" / "one_flight.png", panels,
                     {.title = title, .columns = 3, .panel_width_px = 420, .panel_height_px = 340});
    }
  }
}

// The report's body, its sections registered for the table of contents.
struct HtmlBody {
  std::ostringstream h;
  std::vector<std::pair<std::string, std::string>> contents;  // (id, title)
  std::string Section(const std::string& id, const std::string& title) {
    contents.emplace_back(id, title);
    return "<h2 id=\"" + id + "\">" + Html(title) + "</h2>";
  }
};

// The opening paragraph and the closed-loop table.
void ClosedLoopHtml(const RunResults& r, const Derived& d, HtmlBody& b) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  std::ostringstream& h = b.h;
  const auto section = [&b](const std::string& id, const std::string& title) {
    return b.Section(id, title);
  };
  const auto& extra_rows = d.extra_rows;
  h << "<p>Learned controller u = c(s(I) - s(I*)) from PBVS flights ("
    << Html(policy.value("mode", std::string("offline"))) << " D-learning in the "
    << encoder.at("options").at("latent_dim").get<int>()
    << "-dimensional latent space of the image encoder), "
    << "compared through the same closed-loop harness with the baselines. Vehicle: "
    << Html(evals.begin()->second.at("vehicle_name").get<std::string>()) << ".</p>";
  h << section("closed-loop", "Closed loop") << kTableOpen
    << "<tr><th>controller</th><th>grid converged</th><th>held-out "
       "converged</th>"
       "<th>median final error [m]</th><th>mean final error [m]</th><th>median time to converge "
       "[s]</th>"
       "<th>median path ratio</th></tr>";
  auto row = [&](const std::string& label, const json& s) {
    h << "<tr><td>" << label << "</td><td>";
    if (s["grid"]["runs"].get<int>() > 0)
      h << s["grid"]["converged"] << "/" << s["grid"]["runs"];
    else
      h << "&ndash;";
    h << "</td><td>" << s["random"]["converged"] << "/" << s["random"]["runs"] << "</td><td>"
      << Num(s["overall"]["median_final_error_m"]) << "</td><td>"
      << Num(s["overall"]["mean_final_error_m"]) << "</td><td>"
      << Num(s["overall"]["median_time_to_converge_s"], "%.2f") << "</td><td>"
      << Num(s["overall"]["median_path_ratio"], "%.2f") << "</td></tr>";
  };
  for (const auto& k : controllers) row(kLabels.at(k), evals.at(k).at("summary"));
  for (const auto& [label, e] : extra_rows) row(label, e.at("summary"));
  for (const auto& k : controllers)
    if (perturbed.count(k))
      row(kLabels.at(k) + ", perturbed images", perturbed.at(k).at("summary"));
  h << kTableClose;
  if (!perturbed.empty())
    h << "<p>Perturbed images: the camera stream "
      << Html(perturbed.begin()->second.at("camera").dump()) << " (seeded per run).</p>";
  h << "<p>Converged: within " << Num(evals.begin()->second["options"]["converge_radius_m"], "%.2f")
    << " m of r* for " << Num(evals.begin()->second["options"]["converge_hold_s"], "%.1f")
    << " s.</p>";
}

void LyapunovHtml(const RunResults& r, const json& metrics, HtmlBody& b) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  std::ostringstream& h = b.h;
  const auto section = [&b](const std::string& id, const std::string& title) {
    return b.Section(id, title);
  };
  const json& ly = policy.at("evaluation");
  h << section("lyapunov", "Lyapunov evidence") << "<ul>";
  auto cert = [&](const json& e) {
    std::ostringstream o;
    o << (e.at("certified").get<bool>() ? "certified" : "NOT certified")
      << ", eta = " << Num(e["eta"], "%.4f") << " 1/s (" << Html(e.at("form").get<std::string>())
      << " form), decreasing on " << Num(e["satisfied_fraction"], "%.4f") << " of "
      << e["num_states"]
      << " states (held-out trajectories: " << Num(e["heldout_satisfied_fraction"], "%.4f")
      << "), certified sublevel set " << Num(e["region"]["fraction"], "%.3f")
      << " of the states; D fit rms " << Num(e["b_rms"], "%.3g") << " 1/s on fitted pairs, "
      << Num(e["b_rms_heldout"], "%.3g") << " on held-out ones (dV/dt rms "
      << Num(e["vdot_rms"], "%.3g") << ")";
    return o.str();
  };
  h << "<li>Final policy, by its D-function on the latent data: " << cert(ly) << "; |e(t)| &le; "
    << Num(ly["alpha"], "%.3g") << " |e(0)| exp(-" << Num(ly["lambda"], "%.4f") << " t).</li>";
  h << "<li>c_0 (the behaviour clone) on the same data: " << cert(policy["initial_evaluation"])
    << ".</li>";
  if (policy.contains("data_certificate"))
    h << "<li>The logged PBVS flights themselves (strict program, V decreasing along every pair): "
      << (policy["data_certificate"]["certified"].get<bool>() ? "certified" : "NOT certified")
      << ", " << policy["data_certificate"]["num_violations"] << " violating pairs.</li>";
  h << "<li>Pairs left out of the fit: " << ly["num_excluded"] << " (|e| below the noise floor "
    << Num(ly["state_norm_floor"], "%.3g") << ", or the tail of a flight that was lost).</li>";
  if (!sampling.empty())
    h << "<li>Latent sampling derived from the data: jitter "
      << Num(sampling["jitter_sigma"], "%.3g") << " per component, noise floor "
      << Num(sampling["floor"], "%.3g") << ", stride " << sampling["stride"] << " frames ("
      << Num(json(sampling["stride"].get<int>() * sampling["frame_period_s"].get<double>()), "%.2f")
      << " s) at signal-to-jitter " << Num(sampling["snr"], "%.1f") << ".</li>";
  h << "<li>Trust region (step per iteration, fraction of the action bound) "
    << Num(policy["trust_region"], "%.3g") << ", support band around c_0 "
    << Num(policy["support"], "%.3g") << ", both from the data's spread of actions.</li>";
  const json closed_loop = metrics.value("closed_loop_lyapunov", json::object());
  for (const auto& [k, j] : closed_loop.items()) {
    h << "<li>" << kLabels.at(k) << " in closed loop (held-out starts, pairs "
      << Num(j["pair_spacing_s"], "%.2f") << " s apart): V decreasing on "
      << Num(j["random"]["decreasing_fraction"], "%.3f") << " of " << j["random"]["pairs"]
      << " pairs, at the certified rate on "
      << Num(j["random"]["decreasing_at_certified_rate_fraction"], "%.3f")
      << "; V decreasing at every pair in " << Num(j["random"]["monotone_runs_fraction"], "%.2f")
      << " of the runs; median V(end)/V(start) "
      << Num(j["random"]["median_final_over_initial_V"], "%.3g");
    if (j.contains("perturbed_random"))
      h << "; with perturbed images: decreasing on "
        << Num(j["perturbed_random"]["decreasing_fraction"], "%.3f");
    h << ".</li>";
  }
  h << "</ul>";
}

void EncoderAndFiguresHtml(const RunResults& r, const json& metrics, const Derived& d,
                           HtmlBody& b) {
  const auto& [dir, controllers, config, evals, perturbed, outside, policy, encoder, sampling] = r;
  std::ostringstream& h = b.h;
  const auto section = [&b](const std::string& id, const std::string& title) {
    return b.Section(id, title);
  };
  const auto& seed_list = d.seeds;
  h << section("encoder", "Encoder") << "<p>Held-out flights: Pearson "
    << Num(metrics["encoder"]["pearson_latent_vs_position_distance"]) << ", Spearman "
    << Num(metrics["encoder"]["spearman_latent_vs_position_distance"])
    << " (latent vs position distance); nearest-neighbour retrieval "
    << Num(metrics["encoder"]["nn_retrieval_error_median_cm"], "%.1f") << " cm median; encode "
    << Num(metrics["encoder"]["encode_latency_ms_median"], "%.2f") << " ms per frame.</p>";
  auto img = [&](const fs::path& p, const std::string& caption) {
    if (!fs::exists(p)) return;
    h << "<figure><img alt=\"" << Html(caption) << "\" src=\"data:image/png;base64,"
      << Base64(ReadFile(p)) << "\"><figcaption>" << Html(caption) << "</figcaption></figure>";
  };
  h << section("figures", "Figures");
  img(dir / "figures" / "servo_error.png",
      "Servo error |r - r*| against time (cf. the paper's figure cwpvsrl b).");
  img(dir / "figures" / "lyapunov_along_runs.png",
      "V(e(t)) / V(e(0)) along the held-out flights, D-learning against DDPG.");
  img(dir / "figures" / "v_pca.png",
      "The learned V on the PCA plane of the latent errors, with the held-out flights of both "
      "learned controllers (cf. cwpvsrl c).");
  img(dir / "figures" / "one_flight.png",
      "One held-out flight: position error, latent error, commanded velocity (cf. RealResult a).");
  img(dir / "figures" / "trajectories.png",
      "Held-out flights of PBVS and of the D-learning controller (cf. RealResult b).");
  for (const auto& k : controllers) {
    const fs::path b = dir / "baselines" / k / ("seed" + std::to_string(seed_list.front()));
    if (!fs::exists(b / "report.json")) continue;
    img(b / "training.png",
        k + " training (seed " + std::to_string(seed_list.front()) + ", on the same latent data).");
    if (fs::exists(b / "q_slices.png"))
      img(b / "q_slices.png",
          k + ": the critic along each action component at four states of the data; the "
              "data's action (dot) and the actor's (black). A critic that rises away from "
              "the data's actions is what an actor trained on it follows.");
  }
  img(dir / "encoder" / "latent_pca.png",
      "Latent trajectories of planar motions (cf. MetricLearning b).");
  img(dir / "encoder" / "training_loss.png", "Encoder training loss.");
}

}  // namespace

void WriteRunReport(const fs::path& dir, const std::vector<std::string>& controllers,
                    const json& config) {
  const RunResults r = LoadRunResults(dir, controllers, config);
  json metrics = ControllerMetrics(r);
  PolicyMetrics(r, metrics);
  Derived d;
  ClosedLoopLyapunovMetrics(r, metrics, d);
  ExtraRows(r, metrics, d);
  metrics["encoder"] = r.encoder.at("quality_held_out");
  metrics["encoder"]["encode_latency_ms_median"] = r.encoder.at("encode_latency_ms_median");
  d.seeds = SeedsMetrics(r, metrics);

  EnsureDirectory(dir / "figures");
  ServoErrorFigure(r);
  TrajectoriesFigure(r);
  LyapunovAlongRunsFigure(r, d);
  VPcaFigure(r, d);
  OneFlightFigure(r, d);
  WriteFileAtomic(dir / "metrics.json", metrics.dump(1) + "\n");

  HtmlBody b;
  ClosedLoopHtml(r, d, b);
  LyapunovHtml(r, metrics, b);
  EncoderAndFiguresHtml(r, metrics, d, b);
  // The tables of `cwp tables metrics.json` (the README's), so that the report and
  // the README show the same numbers from the same code.
  b.h << b.Section("tables", "Tables (cwp tables metrics.json)")
      << MarkdownTablesToHtml(ResultTables(metrics, ""));
  b.contents.emplace_back("configuration", "Configuration");
  WriteFileAtomic(dir / "report.html", ReportPage(b.h.str(), b.contents, config));
}

}  // namespace cwp
