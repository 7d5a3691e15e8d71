#include "cwp/report/tables.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <vector>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/json_strict.h"
#include "cwp/report/controllers.h"

namespace cwp {
using json = nlohmann::json;

namespace {

std::string Fmt(const json& v, const char* fmt) {
  if (!v.is_number()) return "—";
  char buf[64];
  std::snprintf(buf, sizeof(buf), fmt, v.get<double>());
  return buf;
}
std::string Frac(const json& s) {
  if (!s.is_object() || !s.contains("runs") || s["runs"].get<int>() == 0) return "—";
  return std::to_string(s["converged"].get<int>()) + "/" + std::to_string(s["runs"].get<int>());
}
std::string Cm(const json& v) {
  return v.is_number() ? Fmt(json(100 * v.get<double>()), "%.1f cm") : "—";
}

// The tables' label of each controller, in the registry's order (controllers.h).
const std::vector<std::pair<std::string, std::string>> kRunLabels = [] {
  std::vector<std::pair<std::string, std::string>> labels;
  for (const auto& c : Controllers()) labels.emplace_back(c.name, c.table_label);
  return labels;
}();

// A baseline's help beyond the published method (clipped targets, a warm start),
// from the run's baselines configuration, for its label.
std::string Help(const json& m, const std::string& k) {
  const json b = m.at("config").value("baselines", json::object());
  const json own = b.value(k, json::object());
  auto get = [&](const char* key) { return own.contains(key) ? own[key] : b.value(key, json()); };
  std::string h;
  if (get("clip_targets").is_boolean() && get("clip_targets").get<bool>())
    h += "; clipped TD targets";
  if (get("behaviour_clone_steps").is_number_integer() &&
      get("behaviour_clone_steps").get<int>() > 0)
    h += "; BC warm start " + std::to_string(get("behaviour_clone_steps").get<int>()) + " steps";
  if (get("cql_samples").is_number_integer())
    h += "; " + std::to_string(get("cql_samples").get<int>()) + " sampled actions";
  return h;
}

std::string MeanSdCell(const json& st, const char* key, double scale, const char* fmt) {
  if (!st.contains(key) || !st[key]["mean"].is_number() || st[key].value("n", 0) == 0) return "—";
  char buf[96];
  std::snprintf(buf, sizeof(buf), fmt, scale * st[key]["mean"].get<double>(),
                scale * st[key]["sd"].get<double>());
  return buf;
}

// Across seeds: mean +- sd of the held-out results and Welch's p against D-learning;
// then the paper's claims as measured.
std::string SeedTables(const json& m) {
  const json& sb = m["seeds"];
  std::string seeds;
  for (const auto& s : sb["seeds"]) seeds += (seeds.empty() ? "" : ", ") + s.dump();
  const std::string horizon =
      m.contains("evaluation_rules") && m["evaluation_rules"]["horizon_s"].is_number()
          ? Fmt(m["evaluation_rules"]["horizon_s"], "%.0f s")
          : std::string("the end of the run");
  std::string o =
      "\n| across seeds " + seeds + ", held-out starts (mean ± sd) | converged (5 cm for 2 s) | " +
      "converged (error at " + horizon + " <= 10% of the start's or 1 cm) | final error at " +
      horizon +
      " (median) | p vs D-learning (error) | time to converge (median) | p vs D-learning (time) |\n"
      "|---|---|---|---|---|---|---|\n";
  auto welch = [](const json& st, const char* key) {
    const json w = st.contains(key) ? st[key].value("welch_vs_dlearning", json()) : json();
    return w.is_object() ? Fmt(w["p"], "%.2g") : std::string("—");
  };
  for (const auto& [k, label] : kRunLabels) {
    if (!sb["controllers"].contains(k)) continue;
    const json& st = sb["controllers"][k]["statistics"];
    o += "| " + label + Help(m, k) + " | " +
         MeanSdCell(st, "convergence_rate", 100, "%.0f ± %.0f%%") + " | " +
         MeanSdCell(st, "relative_convergence_rate", 100, "%.0f ± %.0f%%") + " | " +
         MeanSdCell(st, "median_final_error_m", 100, "%.1f ± %.1f cm") + " | " +
         welch(st, "median_final_error_m") + " | " +
         MeanSdCell(st, "median_time_to_converge_s", 1, "%.2f ± %.2f s") + " | " +
         welch(st, "median_time_to_converge_s") + " |\n";
  }
  o += "\n| generalization, across seeds " + seeds +
       " | starts outside the box: converged | ... final error | perturbed within the "
       "augmentations: "
       "converged | ... final error | perturbed outside them: converged | ... final error |\n"
       "|---|---|---|---|---|---|---|\n";
  for (const auto& [k, label] : kRunLabels) {
    if (!sb["controllers"].contains(k)) continue;
    const json& st = sb["controllers"][k]["statistics"];
    o += "| " + label + " | " +
         MeanSdCell(st, "extrapolation_convergence_rate", 100, "%.0f ± %.0f%%") + " | " +
         MeanSdCell(st, "extrapolation_median_final_error_m", 100, "%.1f ± %.1f cm") + " | " +
         MeanSdCell(st, "perturbed_convergence_rate", 100, "%.0f ± %.0f%%") + " | " +
         MeanSdCell(st, "perturbed_median_final_error_m", 100, "%.1f ± %.1f cm") + " | " +
         MeanSdCell(st, "outside_convergence_rate", 100, "%.0f ± %.0f%%") + " | " +
         MeanSdCell(st, "outside_median_final_error_m", 100, "%.1f ± %.1f cm") + " |\n";
  }
  if (m.contains("paper_claims") && !m["paper_claims"].empty()) {
    o += "\n| the paper's claim | measured | holds | seeds |\n|---|---|---|---|\n";
    for (const json& c : m["paper_claims"]) {
      std::string s;
      for (const auto& v : c["seeds"]) s += (s.empty() ? "" : ", ") + v.dump();
      std::string measured = c.value("measured", "");
      if (!c.value("note", "").empty()) measured += " (" + c.value("note", "") + ")";
      o += "| " + c.value("claim", "") + " | " + measured + " | " +
           (c.value("holds", false) ? "yes" : "no") + " | " + s + " |\n";
    }
  }
  return o;
}

// Whether the ablation without the trust region accepted no candidate: its policy is then c_0.
bool AblationIsC0(const json& m) {
  return m.contains("ablation_no_trust_region") &&
         m["ablation_no_trust_region"].value("accepted_candidates", -1) == 0;
}

// The closed-loop table: every controller, D-learning after each iteration, the
// ablation, and the perturbed condition.
std::string ClosedLoopTable(const json& m) {
  std::string o;
  // The medians are over the held-out starts, which every row has (the grid is flown
  // only by the final controllers), so that the rows compare.
  o += "| controller | grid converged | held-out converged | held-out: median final error | median "
       "time to converge | "
       "median path ratio |\n|---|---|---|---|---|---|\n";
  auto row = [&](const std::string& label, const json& s) {
    const json& h = s.contains("random") ? s["random"] : s.at("overall");
    o += "| " + label + " | " + Frac(s.value("grid", json())) + " | " +
         Frac(s.value("random", json())) + " | " + Cm(h["median_final_error_m"]) + " | " +
         Fmt(h["median_time_to_converge_s"], "%.2f s") + " | " +
         Fmt(h["median_path_ratio"], "%.2f") + " |\n";
  };
  const json& c = m.at("controllers");
  for (const auto& [k, label] : kRunLabels)
    if (c.contains(k)) row(label, c[k]);
  if (m.contains("iterations_closed_loop"))
    for (const auto& [k, s] : m["iterations_closed_loop"].items())
      row("D-learning after iteration " + k, s);
  if (m.contains("dlearning") && m["dlearning"].contains("iterations"))
    o += "| *(the last iteration's policy is the D-learning row; rejected candidates keep the "
         "previous policy)* "
         "| | | | | |\n";
  // Without the trust region every candidate may be rejected: the ablation is then c_0.
  const bool ablation_is_c0 = AblationIsC0(m);
  const std::string ablation_label = std::string("D-learning without trust region (ablation") +
                                     (ablation_is_c0 ? "; no candidate accepted: c_0)" : ")");
  if (m.contains("ablation_no_trust_region")) row(ablation_label, m["ablation_no_trust_region"]);
  if (m.contains("perturbed")) {
    o += "| *perturbed images, held-out starts:* | | | | | |\n";
    for (const auto& [k, label] : kRunLabels)
      if (m["perturbed"].contains(k)) row(label, m["perturbed"][k]);
  }
  return o;
}

// The Lyapunov evidence table: the final policy, c_0, the ablation, the data.
std::string EvidenceTable(const json& m) {
  std::string o;
  const bool ablation_is_c0 = AblationIsC0(m);
  o += "\n| evidence | certified | eta [1/s] | states decreasing | held-out states | D fit rms / "
       "dV/dt rms | "
       "guaranteed 2% time |\n|---|---|---|---|---|---|---|\n";
  auto ev = [&](const std::string& label, const json& e) {
    o += "| " + label + " | " + (e.at("certified").get<bool>() ? "yes" : "no") + " | " +
         Fmt(e["eta_per_s"], "%.3g") + " | " + Fmt(e["states_decreasing_fraction"], "%.3f") +
         " | " + Fmt(e["heldout_states_decreasing_fraction"], "%.3f") + " | " +
         Fmt(e["d_fit_rms_per_s"], "%.3g") + " / " + Fmt(e["vdot_rms_per_s"], "%.3g") + " | " +
         Fmt(e["settling_bound_s"], "%.1f s") + " |\n";
  };
  if (m.contains("evaluation")) ev("D-learning policy, its D on the latent data", m["evaluation"]);
  if (m.contains("initial_evaluation"))
    ev("c_0 (clone), evaluated on the same data", m["initial_evaluation"]);
  if (m.contains("ablation_no_trust_region") &&
      m["ablation_no_trust_region"].contains("evaluation"))
    ev(ablation_is_c0 ? "without trust region (ablation; c_0)" : "without trust region (ablation)",
       m["ablation_no_trust_region"]["evaluation"]);
  if (m.contains("data_certificate")) {
    const json& d = m["data_certificate"];
    o += "| the logged flights (strict program, V decreasing on every pair) | " +
         std::string(d.at("certified").get<bool>() ? "yes" : "no") + " | " +
         Fmt(d["eta_per_s"], "%.3g") + " | " + Fmt(d["pairs_decreasing_fraction"], "%.3f") +
         " (pairs) | — | — | — |\n";
  }
  return o;
}

// The policy evaluation of each c_k (the joint program on the data so far): eta,
// the fit's residual b and the decrease on training and held-out states.
std::string IterationTable(const json& m) {
  std::string o;
  if (m.contains("dlearning") && m["dlearning"].contains("iterations") &&
      !m["dlearning"]["iterations"].empty() &&
      m["dlearning"]["iterations"][0].contains("b_max_per_s")) {
    o += "\n| evaluation of c_k | eta [1/s] | certified | b max / rms / held-out rms [1/s] | "
         "states decreasing / held-out | candidate c_k+1: eta [1/s] | accepted |\n"
         "|---|---|---|---|---|---|---|\n";
    for (const json& it : m["dlearning"]["iterations"]) {
      const json& h = it["b_rms_heldout_per_s"];
      const json& hs = it["heldout_states_decreasing_fraction"];
      o += "| c_" + std::to_string(it.at("k").get<int>()) + " | " + Fmt(it["eta_per_s"], "%.3g") +
           " | " + (it.at("certified").get<bool>() ? "yes" : "no") + " | " +
           Fmt(it["b_max_per_s"], "%.3g") + " / " + Fmt(it["b_rms_per_s"], "%.3g") + " / " +
           (h.is_number() && h.get<double>() >= 0 ? Fmt(h, "%.3g") : "—") + " | " +
           Fmt(it["states_decreasing_fraction"], "%.3f") + " / " +
           (hs.is_number() && hs.get<double>() >= 0 ? Fmt(hs, "%.3f") : "—") + " | " +
           Fmt(it["candidate_eta_per_s"], "%.3g") + " | " +
           (it.at("accepted").get<bool>() ? "yes" : "no") + " |\n";
    }
  }
  return o;
}

// The latent sampling line and the table of V along the held-out flights.
std::string LatentTables(const json& m) {
  std::string o;
  if (m.contains("latent_sampling")) {
    const json& s = m["latent_sampling"];
    o += "\nLatent sampling (derived from the data): jitter " + Fmt(s["jitter_sigma"], "%.3g") +
         " per component, noise floor " + Fmt(s["floor"], "%.3g") + ", stride " +
         std::to_string(s["stride"].get<int>()) + " frames (" +
         Fmt(json(s["stride"].get<int>() * s["frame_period_s"].get<double>()), "%.2f s") +
         "), signal-to-jitter " + Fmt(s["snr"], "%.0f") + "; " +
         std::to_string(m["evaluation"]["pairs_excluded"].get<int>()) +
         " pairs below the floor left out.\n";
  }
  if (m.contains("closed_loop_lyapunov")) {
    o += "\n| V(e(t)) along the held-out flights | pairs with V decreasing | ... at the certified "
         "rate | runs "
         "with V decreasing at every pair | median V(end) / V(start) |\n|---|---|---|---|---|\n";
    for (const auto& [k, label] : kRunLabels) {
      if (!m["closed_loop_lyapunov"].contains(k)) continue;
      const json& r = m["closed_loop_lyapunov"][k]["random"];
      o += "| " + label + " | " + Fmt(r["decreasing_fraction"], "%.3f") + " (" +
           std::to_string(r["pairs"].get<int>()) + ") | " +
           Fmt(r["decreasing_at_certified_rate_fraction"], "%.3f") + " | " +
           Fmt(r["monotone_runs_fraction"], "%.2f") + " | " +
           Fmt(r["median_final_over_initial_V"], "%.3g") + " |\n";
    }
  }
  return o;
}

std::string RunTables(const json& m) {
  std::string o = ClosedLoopTable(m) + EvidenceTable(m) + IterationTable(m) + LatentTables(m);
  if (m.contains("seeds")) o += SeedTables(m);
  return o;
}

std::string Spread(std::vector<double> v, const char* fmt) {
  std::vector<double> finite;
  for (double x : v)
    if (std::isfinite(x)) finite.push_back(x);
  if (finite.empty()) return "—";
  std::sort(finite.begin(), finite.end());
  const double med = finite.size() % 2
                         ? finite[finite.size() / 2]
                         : 0.5 * (finite[finite.size() / 2 - 1] + finite[finite.size() / 2]);
  std::string o = Fmt(json(med), fmt);
  if (v.size() > 1)
    o += " [" + Fmt(json(finite.front()), fmt) + ", " + Fmt(json(finite.back()), fmt) + "]";
  if (finite.size() < v.size()) o += " (" + std::to_string(v.size() - finite.size()) + " inf)";
  return o;
}

// One compare.json, or several of one system (seeds of the learning): each
// controller's figures, as median [min, max] over the files when there are several.
std::string CompareSeedsTable(const std::vector<json>& all) {
  const json& first = all.front();
  std::string o =
      "| " + first.at("system").get<std::string>() +
      (all.size() > 1 ? ", " + std::to_string(all.size()) + " seeds: median [min, max]" : "") +
      " | held-out converged | median 2% settling [s] | median cost [s] | "
      "outside the box: converged | settling [s] |\n|---|---|---|---|---|---|\n";
  const std::vector<std::pair<std::string, std::string>> labels = {
      {"c0", "c_0 (the logging controller)"},
      {"clone", "behaviour clone of the log"},
      {"learned", "**D-learning**"},
      {"lqr", "LQR optimum of \\|x\\|^2 + \\|u\\|^2"}};  // pipes escaped: inside a markdown table
  for (const auto& [k, label] : labels) {
    std::vector<double> conv, settle, cost, conv_out, settle_out;
    for (const json& j : all) {
      if (!j["controllers"].contains(k)) continue;
      const json& in = j["controllers"][k]["held_out"];
      const json& out = j["controllers"][k]["extrapolation"];
      auto num = [](const json& v) { return v.is_number() ? v.get<double>() : INFINITY; };
      conv.push_back(num(in["converged_fraction"]));
      settle.push_back(num(in["median_settling_time"]));
      cost.push_back(num(in["median_cost"]));
      conv_out.push_back(num(out["converged_fraction"]));
      settle_out.push_back(num(out["median_settling_time"]));
    }
    if (conv.empty()) continue;
    o += "| " + label + " | " + Spread(conv, "%.2f") + " | " + Spread(settle, "%.2f") + " | " +
         Spread(cost, "%.3g") + " | " + Spread(conv_out, "%.2f") + " | " +
         Spread(settle_out, "%.2f") + " |\n";
  }
  std::vector<double> d, g;
  for (const json& j : all)
    if (j.contains("d_check")) {
      d.push_back(j["d_check"]["d_relative_rms"].get<double>());
      g.push_back(j["d_check"]["grad_u_relative_rms"].get<double>());
    }
  if (!d.empty())
    o += "\nLearned D against the truth 2x'P f(x, u) on held-out (x, u): relative rms " +
         Spread(d, "%.2g") + ", of dD/du " + Spread(g, "%.2g") + ".\n";
  return o;
}

// A benchmark's table (format cwp-bench-table, written by the scripts of
// bench/peers/): its title and machine, then the rows, numbers to 3 digits.
std::string BenchTable(const json& j) {
  // Appends, not "literal" + std::string: GCC 12 reports a false -Wrestrict on those.
  std::string o = "**";
  o += j.at("title").get<std::string>();
  o += "** (";
  o += j.at("machine").get<std::string>();
  o += "; `";
  o += j.at("command").get<std::string>();
  o += "`)\n\n|";
  std::string rule = "|";
  for (const auto& h : j.at("header")) {
    o += ' ';
    o += h.get<std::string>();
    o += " |";
    rule += "---|";
  }
  o += '\n';
  o += rule;
  o += '\n';
  for (const auto& row : j.at("rows")) {
    o += '|';
    for (const auto& v : row) {
      o += ' ';
      o += v.is_string() ? v.get<std::string>() : v.is_number_integer() ? v.dump() : Fmt(v, "%.3g");
      o += " |";
    }
    o += '\n';
  }
  return o;
}

}  // namespace

std::string ResultTables(const json& j, const std::string& name) {
  try {
    if (j.contains("controllers") && j.contains("system")) return CompareSeedsTable({j});
    if (j.value("format", "") == "cwp-run-metrics") return RunTables(j);
    if (j.value("format", "") == "cwp-bench-table") return BenchTable(j);
  } catch (const json::exception& e) {
    throw Error(name + ": not a complete metrics or compare file (" + e.what() + ")");
  }
  throw Error(name + ": neither a run's metrics.json, a compare.json nor a benchmark table");
}

int RunTablesCommand(const std::vector<std::filesystem::path>& files, std::ostream& out) {
  std::vector<std::string> parts;
  std::vector<json> docs;
  for (const auto& f : files) {
    json j = ReadJsonFile(f);
    parts.push_back(
        ResultTables(j, f.string()));  // also checks the file, naming it, before any output
    docs.push_back(std::move(j));
  }
  // Several compare files of one system: one table over the seeds.
  bool seeds = docs.size() > 1;
  for (const json& j : docs)
    seeds = seeds && j.contains("system") && j.contains("controllers") &&
            j["system"] == docs.front()["system"];
  if (seeds) {
    out << CompareSeedsTable(docs);
    return 0;
  }
  // Several files: each block under its file's name, so that the tables say whose they are.
  for (size_t k = 0; k < parts.size(); ++k) {
    if (k) out << "\n";
    if (parts.size() > 1) out << "`" << files[k].generic_string() << "`:\n\n";
    out << parts[k];
  }
  return 0;
}

}  // namespace cwp
