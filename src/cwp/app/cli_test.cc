// Runs the cwp program itself on tiny data and checks its output files and exit
// codes (as MuJoCo tests its sample programs).
#include <fcntl.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <thread>

#include "cwp/core/dataset.h"
#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/image_resize.h"
#include "cwp/core/sha256.h"
#include "cwp/core/test_paths.h"
#include "cwp/core/test_temp.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/flightdata/flight_journal.h"
#include "cwp/pipeline/stage_journal.h"
#include "cwp/render/image_io.h"
#include "cwp/report/exit_codes.h"
#include "cwp/systems/system.h"
#include "cwp/version.h"
#include "cwp/vision/encoder.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;
using json = nlohmann::json;
using ::testing::ContainsRegex;
using ::testing::HasSubstr;
using ::testing::Not;

const std::string kCwp = std::string(cwp::testing_util::BinaryDir()) + "/cwp";

struct RunResult {
  int exit_code;
  std::string out, err;
};

// Runs `cwp ARGS` with optional stdin text; captures stdout and stderr.
RunResult RunCwp(const std::string& args, const std::string& stdin_text = "") {
  static int counter = 0;
  const fs::path dir = fs::temp_directory_path() / ("cwp_cli_io_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path in = dir / ("in" + std::to_string(counter)),
                 out = dir / ("out" + std::to_string(counter)),
                 err = dir / ("err" + std::to_string(counter));
  ++counter;
  { std::ofstream(in) << stdin_text; }
  const std::string cmd =
      kCwp + " " + args + " <" + in.string() + " >" + out.string() + " 2>" + err.string();
  const int status = std::system(cmd.c_str());
  RunResult r{WIFEXITED(status) ? WEXITSTATUS(status) : -1, ReadFile(out), ReadFile(err)};
  return r;
}

// Opens REPORT in Debian's chromium through tools/browser-test/check-report.mjs
// (playwright-core, installed by scripts/install-deps.sh): loads offline, every
// figure shown, no horizontal overflow, contents and a collapsed configuration.
void ExpectReportLaysOutInABrowser(const fs::path& report) {
  const fs::path tool = fs::path(cwp::testing_util::SourceDir()) / "tools" / "browser-test";
  ASSERT_TRUE(fs::exists(tool / "node_modules" / "playwright-core"))
      << "playwright-core is not installed in " << tool << ": run scripts/install-deps.sh";
  const fs::path log = cwp::testing_util::TestTempPath("cli_browser.log");
  const std::string cmd = "node " + (tool / "check-report.mjs").string() + " " + report.string() +
                          " >" + log.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << ReadFile(log);
  EXPECT_THAT(ReadFile(log), HasSubstr(" 0 problem(s)"));
  fs::remove(log);
}

fs::path Fresh(const std::string& name) {
  const fs::path p = cwp::testing_util::TestTempPath("cli_" + name);
  fs::remove_all(p);
  return p;
}

// Trajectories of the multicopter under PBVS with exploration noise, as CSV: the
// kind of log a user brings.
fs::path WriteCopterCsv(const std::string& name, double noise) {
  MulticopterPositionSystem copter;
  RolloutOptions o;
  o.sample_period = 0.1;
  o.horizon = 6.0;
  o.exploration_noise = noise;
  o.record_xdot = false;
  const Controller c0 = [&](const Eigen::VectorXd& x) { return copter.NominalControl(x); };
  Dataset d = RolloutMany(copter, c0, copter.GridStarts(8), o, 4);
  d.has_xdot = false;
  for (auto& tr : d.trajectories) tr.xdot.resize(0, 0);
  const fs::path p = Fresh(name + ".csv");
  WriteCsv(p, d);
  return p;
}

bool TempLeft(const fs::path& target) { return cwp::testing_util::TemporaryLeftBeside(target); }

json ReadJson(const fs::path& p) { return json::parse(ReadFile(p)); }

TEST(Cli, LyapunovCertifiesStableDataAndWritesJson) {
  const fs::path data = WriteCopterCsv("stable", 0.0);
  const fs::path out = Fresh("lyap_out");
  const RunResult r = RunCwp("lyapunov --data " + data.string() + " --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, "");  // stdout stays clean
  EXPECT_THAT(r.err, HasSubstr("certified"));
  const json j = ReadJson(out / "lyapunov.json");
  for (const char* key :
       {"P", "eta", "a", "certified", "satisfied_fraction", "solver_status", "alpha", "lambda"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_TRUE(j["certified"].get<bool>());
  EXPECT_EQ(j["P"].size(), 3u);
  EXPECT_EQ(j["P"][0].size(), 3u);
  EXPECT_GT(j["eta"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(j["satisfied_fraction"].get<double>(), 1.0);
  EXPECT_TRUE(fs::exists(out / "margins.csv"));
  // SDPA solves the same program: the same certificate.
  const fs::path out2 = Fresh("lyap_out_sdpa");
  const RunResult r2 =
      RunCwp("lyapunov --quiet --solver sdpa --data " + data.string() + " --out " + out2.string());
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  EXPECT_EQ(r2.out, "");  // SDPA's own printing is silenced
  const json j2 = ReadJson(out2 / "lyapunov.json");
  EXPECT_TRUE(j2["certified"].get<bool>());
  EXPECT_NEAR(j2["eta"].get<double>(), j["eta"].get<double>(),
              2e-2 * j["eta"].get<double>());  // same optimum up to solver tolerance and a possibly
                                               // flat optimal face
}

TEST(Cli, LyapunovDoesNotCertifyUnstableDataAndExitsThree) {
  // x' = +0.5 x: growing trajectories.
  std::string csv = "traj,t,x1,x2,u1\n";
  for (int k = 0; k < 4; ++k)
    for (int i = 0; i < 20; ++i) {
      const double t = 0.1 * i, g = std::exp(0.5 * t);
      csv.append("r").append(std::to_string(k)).append(",").append(std::to_string(t));
      csv.append(",")
          .append(std::to_string(g * std::cos(k)))
          .append(",")
          .append(std::to_string(g * std::sin(k)));
      csv.append(",0\n");
    }
  const fs::path data = Fresh("unstable.csv");
  WriteFileAtomic(data, csv);
  const fs::path out = Fresh("unstable_out");
  const RunResult r = RunCwp("lyapunov --quiet --data " + data.string() + " --out " + out.string());
  ASSERT_EQ(r.exit_code, kExitNotCertified) << r.err;  // and its outputs are written
  const json j = ReadJson(out / "lyapunov.json");
  EXPECT_FALSE(j["certified"].get<bool>());
  EXPECT_LE(j["eta"].get<double>(), 0.0);
}

// Growing trajectories on which the action has no effect (xdot = 0.3 x): no
// policy can be certified. learn still runs, exits 0, and says where V grows.
TEST(Cli, LearnOnUncontrollableGrowingDataSaysNotCertifiedAndWhere) {
  std::string csv = "traj,t,x1,u1\n";
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, 0.05);
  for (int k = 0; k < 6; ++k)
    for (int i = 0; i < 20; ++i) {
      csv.append("r")
          .append(std::to_string(k))
          .append(",")
          .append(std::to_string(0.1 * i))
          .append(",");
      csv.append(std::to_string((k + 1) * std::exp(0.3 * 0.1 * i) * (k % 2 ? -1 : 1))).append(",");
      csv.append(std::to_string(0.1 * (k + 1) + noise(rng))).append("\n");
    }
  const fs::path data = Fresh("growing.csv");
  WriteFileAtomic(data, csv);
  const fs::path out = Fresh("growing_out");
  const RunResult r = RunCwp("learn --data " + data.string() + " --out " + out.string() +
                             " --iterations 2 --policy-steps 50 --hidden 16");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("NOT certified"));
  const json j = ReadJson(out / "lyapunov.json");
  EXPECT_FALSE(j["certified"].get<bool>());
  EXPECT_LE(j["eta"].get<double>(), 0.0);
  EXPECT_GT(j["num_violations"].get<int>(), 0);
  ASSERT_FALSE(j["worst"].empty());
  EXPECT_LE(j["worst"][0]["rate"].get<double>(), 0.0);
  const json rep = ReadJson(out / "report.json");
  EXPECT_FALSE(rep["data_certificate"]["certified"].get<bool>());
}

// The issue's cases through the command line: a log of c_0 plus held Gaussian
// exploration (`cwp log`), `cwp learn` on it, and `cwp compare` flying the learned
// policy beside c_0, its clone and the LQR optimum from held-out starts inside
// and outside the training box.
TEST(Cli, LogLearnCompareBeatsC0OnThePendulumAndTheNonNormalLinearSystem) {
  struct Case {
    std::string system, log_flags;
  };
  for (const Case& c :
       {Case{"pendulum", "--exploration held --noise 0.1 --hold 0.25"},
        Case{"linear", "--exploration held --noise 0.05 --hold 0.2 --grid 27 --horizon 5"}}) {
    SCOPED_TRACE(c.system);
    const fs::path log_dir = Fresh(c.system + "_log"), log = log_dir / "log.csv",
                   dir = Fresh(c.system + "_learned"), cmp = Fresh(c.system + "_compare");
    const RunResult l =
        RunCwp("log " + c.system + " --quiet " + c.log_flags + " --out " + log_dir.string());
    ASSERT_EQ(l.exit_code, 0) << l.err;
    EXPECT_EQ(ReadJson(log_dir / "log.json")["exploration"], "held");
    const RunResult r = RunCwp("learn --quiet --data " + log.string() + " --out " + dir.string() +
                               " --iterations 8 --threads 2");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const RunResult k = RunCwp("compare " + c.system + " --quiet --policy " + dir.string() +
                               " --out " + cmp.string());
    ASSERT_EQ(k.exit_code, 0) << k.err;
    const json j = ReadJson(cmp / "compare.json");
    const json& rows = j["controllers"];
    for (const char* name : {"c0", "clone", "learned", "lqr"})
      EXPECT_TRUE(rows.contains(name)) << name;
    const double c0 = rows["c0"]["held_out"]["median_settling_time"].get<double>();
    const double learned = rows["learned"]["held_out"]["median_settling_time"].get<double>();
    EXPECT_GE(rows["learned"]["held_out"]["converged_fraction"].get<double>(), 0.95);
    EXPECT_LT(learned, 0.8 * c0) << "c0 " << c0 << " s, learned " << learned << " s";
    EXPECT_GE(rows["learned"]["extrapolation"]["converged_fraction"].get<double>(),
              rows["c0"]["extrapolation"]["converged_fraction"].get<double>() - 0.05);
    // The LQR optimum of |x|^2 + |u|^2 has the least cost (D-learning optimizes the decrease, not
    // this cost).
    EXPECT_LE(rows["lqr"]["held_out"]["median_cost"].get<double>(),
              rows["c0"]["held_out"]["median_cost"].get<double>());
    EXPECT_LT(j["d_check"]["d_relative_rms"].get<double>(), 0.02);
    EXPECT_LT(j["d_check"]["grad_u_relative_rms"].get<double>(), 0.02);
    const json rep = ReadJson(dir / "report.json");
    EXPECT_EQ(j["learn"]["seed"], rep["seed"]);  // the comparison names the learned policy's seed
    EXPECT_EQ(j["learn"]["options"], rep["options"]);
    EXPECT_TRUE(rep["evaluation"]["certified"].get<bool>());
    EXPECT_GT(rep["trust_region"].get<double>(), 0.0);
    EXPECT_EQ(rep["clone"]["method"], "instrumental variables (linear)");
  }
}

TEST(Cli, BadInputGivesOneLineErrorNonZeroExitAndNoOutput) {
  const fs::path data = Fresh("bad.csv");
  WriteFileAtomic(data, "traj,t,x1,u1\na,0,1,0\na,0.1,oops,0\n");
  const fs::path out = Fresh("bad_out");
  for (const std::string cmd : {"lyapunov", "learn"}) {
    const RunResult r = RunCwp(cmd + " --data " + data.string() + " --out " + out.string());
    EXPECT_EQ(r.exit_code, 1);
    EXPECT_THAT(r.err, HasSubstr(data.string() + ":3:3"));
    EXPECT_THAT(r.err, HasSubstr("'oops' is not a number"));
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(out)) << "output written despite the error";
  }
  const RunResult missing = RunCwp("lyapunov --data /nonexistent.csv --out " + out.string());
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_THAT(missing.err, HasSubstr("/nonexistent.csv: no such file"));
  EXPECT_EQ(RunCwp("lyapunov --data").exit_code, kExitUsage);
  EXPECT_NE(RunCwp("example nosuchsystem --out " + out.string()).exit_code, 0);
}

// The documented exit codes for every command: 0 for --help, 2 for an unknown
// option and for a missing value (not CLI11's own 105-109); no command at all is
// a usage error too, --version is 0. The commands run side by side in one shell.
TEST(Cli, UsageErrorsExitTwoAndHelpExitsZeroForEveryCommand) {
  const std::vector<std::string> commands = {"lyapunov",
                                             "learn",
                                             "train-rl",
                                             "act",
                                             "example",
                                             "log",
                                             "tables",
                                             "compare",
                                             "collect",
                                             "export-csv",
                                             "contact-sheet",
                                             "evaluate",
                                             "train-encoder",
                                             "run",
                                             "fly",
                                             "collect-real",
                                             "tello-emulator",
                                             "replay",
                                             "recover-flight",
                                             "render",
                                             "encode-dataset",
                                             "config-reference"};
  const fs::path dir = Fresh("exit_codes");
  fs::create_directories(dir);
  std::string script;
  for (const std::string& c : commands)
    for (const std::string& how : {std::string("help"), std::string("bad")}) {
      const std::string args = how == "help" ? " --help" : " --no-such-option";
      script += "( " + kCwp + " " + c + args + " >/dev/null 2>&1; echo $? > " +
                (dir / (c + "." + how)).string() + " ) &\n";
    }
  script += "wait\n";
  WriteFileAtomic(dir / "run.sh", script);
  ASSERT_EQ(std::system(("bash " + (dir / "run.sh").string()).c_str()), 0);
  for (const std::string& c : commands) {
    EXPECT_EQ(ReadFile(dir / (c + ".help")), "0\n") << c << " --help";
    EXPECT_EQ(ReadFile(dir / (c + ".bad")), std::to_string(kExitUsage) + "\n")
        << c << " --no-such-option";
  }
  EXPECT_EQ(RunCwp("").exit_code, kExitUsage);
  EXPECT_EQ(RunCwp("no-such-command").exit_code, kExitUsage);
  const RunResult v = RunCwp("--version");
  EXPECT_EQ(v.exit_code, kExitOk);
  EXPECT_EQ(v.out, std::string(kProgram) + "\n");
}

// The program runs --version, --help, usage errors, lyapunov and tables without
// the command module (command_table.h); the other commands load it, and without
// it fail with one line naming the places looked in.
TEST(Cli, TheProgramStartsWithoutTheCommandModuleAndNamesItWhenNeeded) {
  const fs::path dir = Fresh("lone_program");
  fs::create_directories(dir);
  fs::copy_file(kCwp, dir / "cwp");
  const std::string lone = (dir / "cwp").string();
  auto run = [&](const std::string& args) {
    const fs::path err = dir / "err";
    const int status = std::system((lone + " " + args + " >/dev/null 2>" + err.string()).c_str());
    return std::make_pair(WIFEXITED(status) ? WEXITSTATUS(status) : -1, ReadFile(err));
  };
  EXPECT_EQ(run("--version").first, kExitOk);
  EXPECT_EQ(run("learn --help").first, kExitOk);
  EXPECT_EQ(run("learn --no-such-option").first, kExitUsage);
  const fs::path data = WriteCopterCsv("lone", 0.0);
  EXPECT_EQ(
      run("lyapunov --quiet --data " + data.string() + " --out " + (dir / "v").string()).first,
      kExitOk);
  EXPECT_TRUE(fs::exists(dir / "v" / "lyapunov.json"));
  const auto [code, err] = run("act --policy " + (dir / "none").string());
  EXPECT_EQ(code, kExitBadInput);
  EXPECT_THAT(err, HasSubstr("cwp: error: cannot load the command module libcwp_commands.so: "
                             "tried " +
                             (dir / "libcwp_commands.so").string() + " (missing)"));
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  // Beside the module (the build tree) the same command reaches the command itself.
  const RunResult act = RunCwp("act --policy " + (dir / "none").string());
  EXPECT_EQ(act.exit_code, kExitBadInput);
  EXPECT_THAT(act.err, HasSubstr("policy.json"));
  fs::remove_all(dir);
}

// nlohmann's parser throws out_of_range, not parse_error, for a number such as
// 1e400: still "invalid JSON", naming the file.
TEST(Cli, ConfigWithANumberOutOfRangeIsInvalidJsonNamingTheFile) {
  const fs::path config = Fresh("overflow.json");
  WriteFileAtomic(config, R"({"collect": {"seed": 1e400}})");
  const fs::path out = Fresh("overflow.h5");
  const RunResult r = RunCwp("collect --config " + config.string() + " --out " + out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr(config.string() + ": invalid JSON:"));
  EXPECT_THAT(r.err, HasSubstr("number overflow parsing '1e400'"));
  EXPECT_FALSE(fs::exists(out));
}

TEST(Cli, LearnThenActClosesTheLoopThroughAPipe) {
  const fs::path data = WriteCopterCsv("learn", 0.3);
  const fs::path out = Fresh("learn_out");
  const RunResult r = RunCwp("learn --data " + data.string() + " --out " + out.string() +
                             " --iterations 2 --hidden 32 --policy-steps 150 --seed 2");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("iteration 1/2"));  // progress on stderr
  for (const char* f : {"lyapunov.json", "report.json", "policy.pt", "policy.json",
                        "dfunction.json", "initial_policy/policy.pt"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  const json rep = ReadJson(out / "report.json");
  EXPECT_EQ(rep["seed"].get<int>(), 2);
  ASSERT_GE(rep["iterations"].size(), 1u);
  for (const char* key :
       {"eta", "a", "b", "b_rms", "policy_loss", "eta_policy", "trust_region", "policy_accepted"})
    EXPECT_TRUE(rep["iterations"][0].contains(key)) << key;

  // act: header then one action row per state row.
  const RunResult act =
      RunCwp("act --policy " + out.string(), "x1,x2,x3\n0.5,0,0\n-0.5,0.2,0.1\n0,0,0\n");
  ASSERT_EQ(act.exit_code, 0) << act.err;
  std::istringstream lines(act.out);
  std::string line;
  std::getline(lines, line);
  EXPECT_EQ(line, "u1,u2,u3");
  std::vector<std::vector<double>> rows;
  while (std::getline(lines, line)) {
    std::vector<double> v;
    std::stringstream cells(line);
    std::string c;
    while (std::getline(cells, c, ',')) v.push_back(std::stod(c));
    rows.push_back(v);
  }
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_LT(rows[0][0], 0.0);  // pushes x1 = +0.5 back toward the target
  EXPECT_GT(rows[1][0], 0.0);
  for (double u : rows[2]) EXPECT_NEAR(u, 0.0, 1e-12);  // c(0) = 0

  const RunResult bad = RunCwp("act --policy " + out.string(), "x1,x2\n1,2\n");
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_THAT(bad.err, HasSubstr("does not match"));
  const RunResult bad_row = RunCwp("act --policy " + out.string(), "x1,x2,x3\n1,2\n");
  EXPECT_EQ(bad_row.exit_code, 1);
  EXPECT_THAT(bad_row.err, HasSubstr("stdin:2"));

  // A model file changed after it was written is refused with one line naming
  // it (a flipped weight would otherwise give other actions and exit 0).
  const std::string weights = ReadFile(out / "policy.pt");
  std::string flipped = weights;
  flipped[flipped.size() / 2] ^= 0x01;
  WriteFileAtomic(out / "policy.pt", flipped);
  const RunResult tampered = RunCwp("act --policy " + out.string(), "x1,x2,x3\n0.5,0,0\n");
  EXPECT_EQ(tampered.exit_code, 1);
  EXPECT_THAT(tampered.err, HasSubstr("policy.pt: SHA-256 does not match policy.json (file "
                                      "modified or truncated)"));
  EXPECT_EQ(std::count(tampered.err.begin(), tampered.err.end(), '\n'), 1) << tampered.err;
  WriteFileAtomic(out / "policy.pt", weights.substr(0, weights.size() - 10));  // truncated
  EXPECT_THAT(RunCwp("act --policy " + out.string(), "x1,x2,x3\n0.5,0,0\n").err,
              HasSubstr("policy.pt: SHA-256 does not match policy.json"));
  WriteFileAtomic(out / "policy.pt", weights);
  EXPECT_EQ(RunCwp("act --policy " + out.string(), "x1,x2,x3\n0.5,0,0\n").exit_code, 0);
  // The metadata's numbers (scales, the linear part L; the D-function's
  // matrices) are sealed by their own SHA-256.
  for (const char* meta : {"policy.json", "dfunction.json"}) {
    const std::string text = ReadFile(out / meta);
    json j = json::parse(text);
    j["state_dim"] = 3;  // same value: the seal holds
    const std::string key = std::string(meta) == "policy.json" ? "x_scale" : "Q";
    if (key == "x_scale") {
      j[key][0] = j[key][0].get<double>() * 1.001;
    } else {
      j[key][0][0] = j[key][0][0].get<double>() * 1.001;
    }
    WriteFileAtomic(out / meta, j.dump(2));
    const RunResult r2 = RunCwp("act --policy " + out.string(), "x1,x2,x3\n0.5,0,0\n");
    if (key == "x_scale") {
      EXPECT_EQ(r2.exit_code, 1);
      EXPECT_THAT(r2.err, HasSubstr("policy.json: SHA-256 of the content does not match"));
    } else {
      try {
        DFunction::Load(out);
        ADD_FAILURE() << "a changed dfunction.json loaded";
      } catch (const Error& e) {
        EXPECT_THAT(e.what(), HasSubstr("dfunction.json: SHA-256 of the content does not match"));
      }
    }
    WriteFileAtomic(out / meta, text);
  }
  EXPECT_NO_THROW(DFunction::Load(out));
  const RunResult no_policy = RunCwp("act --policy /nonexistent", "x1\n");
  EXPECT_EQ(no_policy.exit_code, 1);
  EXPECT_THAT(no_policy.err, HasSubstr("policy.json"));
}

TEST(Cli, ExampleLinearWritesReport) {
  const fs::path out = Fresh("example_linear");
  const RunResult r = RunCwp("example linear --out " + out.string() +
                             " --iterations 2 --grid 8 --eval-starts 10 --hidden 32 "
                             "--policy-steps 150 --seed 4");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rep = ReadJson(out / "report.json");
  EXPECT_EQ(rep["system"], "linear");
  EXPECT_TRUE(rep["closed_loop"].contains("c0"));
  EXPECT_TRUE(rep["closed_loop"].contains("learned"));
  EXPECT_EQ(rep["closed_loop"]["learned"]["count"].get<int>(), 10);
  for (const char* f :
       {"lyapunov.json", "policy.pt", "data.csv", "closed_loop.csv", "closed_loop.svg"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  // data.csv is in the documented format and reads back.
  const Dataset d = ReadCsv(out / "data.csv");
  EXPECT_EQ(d.n, 3);
  EXPECT_EQ(d.m, 1);
}

// The simulator commands end to end on a tiny scenario: collect (with frames),
// contact-sheet, export-csv, evaluate, and the refusals.
TEST(Cli, CollectContactSheetExportAndEvaluate) {
  const fs::path config = Fresh("collect.json");
  WriteFileAtomic(config, R"({
    "collect": {"scenario": {"preset": "real", "grid_points": [1, 3, 2], "num_starts": 5},
                "vehicle": "quadrotor", "seed": 3},
    "camera": {"preset": "tello", "width": 32, "height": 24}
  })");
  const fs::path collected = Fresh("collect"), h5 = collected / "data.h5";
  const RunResult r =
      RunCwp("collect --quiet --config " + config.string() + " --out " + collected.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(fs::exists(h5));
  EXPECT_FALSE(TempLeft(h5));

  // Every --out is a directory, holding the command's files under fixed names.
  const fs::path sheet = Fresh("sheet");
  ASSERT_EQ(
      RunCwp("contact-sheet --data " + h5.string() + " --out " + sheet.string() + " --frames 6")
          .exit_code,
      0);
  EXPECT_GT(fs::file_size(sheet / "contact_sheet.png"), 100u);

  const fs::path exported = Fresh("collect_csv"), csv = exported / "data.csv";
  ASSERT_EQ(RunCwp("export-csv --data " + h5.string() + " --out " + exported.string()).exit_code,
            0);
  const Dataset d = ReadCsv(csv);
  EXPECT_EQ(d.trajectories.size(), 5u);
  EXPECT_EQ(d.n, 3);
  EXPECT_EQ(d.m, 3);
  // PBVS flights end at r*: x = r - r* is small at the last sample.
  for (const auto& tr : d.trajectories) EXPECT_LT(tr.x.row(tr.size() - 1).norm(), 0.05);
  // And the foundation's commands accept the exported data.
  const fs::path lyap = Fresh("collect_lyap");
  EXPECT_EQ(RunCwp("lyapunov --quiet --data " + csv.string() + " --out " + lyap.string()).exit_code,
            0);

  const fs::path eval = Fresh("eval_out");
  const RunResult e =
      RunCwp("evaluate --vehicle kinematic --random-starts 3 --out " + eval.string());
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const json ej = ReadJson(eval / "evaluation.json");
  EXPECT_TRUE(ej.dump().find("\"convergence_rate\"") != std::string::npos);
  EXPECT_TRUE(fs::exists(eval / "evaluation.csv"));

  // Refusals: unknown config key, a truncated dataset, an unreadable scene.
  const fs::path bad = Fresh("bad_collect.json");
  WriteFileAtomic(bad, R"({"collect": {}, "camra": {}})");
  const RunResult rb = RunCwp("collect --config " + bad.string() + " --out " + Fresh("x").string());
  EXPECT_EQ(rb.exit_code, 1);
  EXPECT_THAT(rb.err, HasSubstr("unknown key 'camra'"));
  const fs::path cut = Fresh("cut.h5");
  fs::copy_file(h5, cut);
  fs::resize_file(cut, fs::file_size(cut) / 2);
  const RunResult rc =
      RunCwp("export-csv --data " + cut.string() + " --out " + Fresh("cut").string());
  EXPECT_EQ(rc.exit_code, 1);
  EXPECT_THAT(rc.err, HasSubstr(cut.string()));
  EXPECT_FALSE(fs::exists(cwp::testing_util::TestTempPath("cli_cut")));
  const RunResult rs = RunCwp("collect --config " + config.string() +
                              " --scene /nonexistent.png --out " + Fresh("y").string());
  EXPECT_EQ(rs.exit_code, 1);
  EXPECT_THAT(rs.err, HasSubstr("/nonexistent.png"));
  EXPECT_FALSE(fs::exists(cwp::testing_util::TestTempPath("cli_y")));
  // An --out that is a file is refused before any work.
  const RunResult rf = RunCwp("export-csv --data " + h5.string() + " --out " + h5.string());
  EXPECT_EQ(rf.exit_code, 1);
  EXPECT_THAT(rf.err, HasSubstr(h5.string() + ": exists and is not a directory"));
}

TEST(Cli, CollectFullResolutionThroughTheCameraStream) {
  const fs::path config = Fresh("collect_full.json");
  WriteFileAtomic(config, R"({
    "collect": {"scenario": {"preset": "real", "grid_points": [1, 3, 1], "num_starts": 2},
                "vehicle": "quadrotor", "max_duration_s": 1.0, "seed": 5},
    "camera": {"preset": "tello", "width": 32, "height": 24, "store_full_resolution": true,
               "stream": {"latency_s": 0.1, "brightness": 20}}
  })");
  const fs::path out = Fresh("collect_full");
  const RunResult r =
      RunCwp("collect --quiet --config " + config.string() + " --out " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const FlightDataset d = ReadFlightDataset(out / "data.h5", FrameImages::kAll);
  ASSERT_EQ(d.trajectories.size(), 2u);
  const json meta = json::parse(d.config_json);
  EXPECT_EQ(meta["render"]["stream"]["latency_s"], 0.1);
  EXPECT_EQ(meta["render"]["store_full_resolution"], true);
  for (const auto& tr : d.trajectories) {
    ASSERT_EQ(tr.images_full.size(), tr.images.size());
    ASSERT_GE(tr.images.size(), 10u);
    EXPECT_EQ(tr.images_full[0].width, 960);
    EXPECT_EQ(tr.images_full[0].height, 720);
    for (size_t i = 0; i < tr.images.size();
         ++i)  // the learning frame is the resized delivered frame
      EXPECT_EQ(tr.images[i].pixels, ResizeArea(tr.images_full[i], 32, 24).pixels) << i;
    // 0.1 s latency at 30 Hz: frames 0..3 all deliver the first capture, frame 4 the second.
    EXPECT_EQ(tr.images_full[3].pixels, tr.images_full[0].pixels);
    EXPECT_NE(tr.images_full[6].pixels, tr.images_full[0].pixels);
  }
}

TEST(Cli, EvaluateWithAPerturbedCameraAndItsRefusals) {
  const fs::path config = Fresh("eval_stream.json");
  WriteFileAtomic(config, R"({"camera": {"stream": {"preset": "tello", "num_patches": 1}}})");
  const fs::path out = Fresh("eval_stream_out");
  // Photometric servoing from 3 random starts only (the grid of 97 takes ~30 s).
  const RunResult e = RunCwp(
      "evaluate --controller photometric --vehicle kinematic --no-grid --random-starts 3 "
      "--config " +
      config.string() + " --out " + out.string());
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const json j = ReadJson(out / "evaluation.json");
  EXPECT_EQ(j["camera"]["stream"]["latency_s"], 0.15);
  EXPECT_EQ(j["camera"]["stream"]["num_patches"], 1);

  const fs::path bad = Fresh("eval_bad.json");
  WriteFileAtomic(bad, R"({"camera": {"stream": {"frame_drop_probability": 1.5}}})");
  const fs::path bad_out = Fresh("eval_bad_out");
  const RunResult b = RunCwp("evaluate --controller photometric --config " + bad.string() +
                             " --out " + bad_out.string());
  EXPECT_EQ(b.exit_code, 1);
  EXPECT_THAT(b.err, HasSubstr("frame_drop_probability"));
  EXPECT_THAT(b.err, HasSubstr(bad.string()));
  EXPECT_FALSE(fs::exists(bad_out));
  WriteFileAtomic(bad, R"({"camera": {"stream": {"latency": 0.1}}})");
  const RunResult k = RunCwp("evaluate --config " + bad.string() + " --out " + bad_out.string());
  EXPECT_EQ(k.exit_code, 1);
  EXPECT_THAT(k.err, HasSubstr("unknown key 'camera.stream.latency'"));
  const RunResult p = RunCwp("evaluate --controller pbvs --config " + config.string() + " --out " +
                             bad_out.string());
  EXPECT_EQ(p.exit_code, 1);
  EXPECT_THAT(p.err, HasSubstr("no images"));
  EXPECT_FALSE(fs::exists(bad_out));
}

// The encoder tests' data: 12 kinematic flights with 32x24 frames and a 2-epoch
// config of a tiny encoder; {PREFIX_data/data.h5, PREFIX_train.json}.
std::pair<fs::path, fs::path> TinyEncoderData(const std::string& prefix) {
  const fs::path config = Fresh(prefix + "_collect.json");
  WriteFileAtomic(config, R"({
    "collect": {"scenario": {"preset": "real", "grid_points": [2, 3, 3], "num_starts": 12},
                "vehicle": "kinematic", "max_duration_s": 4.0, "seed": 2},
    "camera": {"preset": "tello", "width": 32, "height": 24}
  })");
  const fs::path collected = Fresh(prefix + "_data");
  EXPECT_EQ(RunCwp("collect --quiet --config " + config.string() + " --out " + collected.string())
                .exit_code,
            0);
  const fs::path tconf = Fresh(prefix + "_train.json");
  WriteFileAtomic(tconf,
                  R"({"encoder": {"input_width": 32, "input_height": 24, "width_multiplier": 0.25},
                      "training": {"epochs": 2, "batch_size": 32, "frame_stride": 2,
                                   "validation_fraction": 0.25, "seed": 4}})");
  return {collected / "data.h5", tconf};
}

// `cwp ARGS --world-size W --rank R --master 127.0.0.1:PORT` for every rank at
// once (rank R's arguments followed by extra[R] when given); each rank's exit
// code and stderr.
std::vector<RunResult> RunRanks(const std::string& args, int world,
                                const std::vector<std::string>& extra = {}) {
  const int port = cwp::testing_util::FreeTcpPort();
  const fs::path dir = cwp::testing_util::TestTempPath("ranks_" + std::to_string(port));
  fs::create_directories(dir);
  std::string cmd;
  for (int r = world - 1; r >= 0; --r) {
    const std::string rs = std::to_string(r);
    cmd += "( " + kCwp + " " + args + (extra.empty() ? "" : " " + extra[r]) + " --world-size " +
           std::to_string(world) + " --rank " + rs + " --master 127.0.0.1:" + std::to_string(port) +
           " 2>" + (dir / ("err" + rs)).string() + "; echo $? >" + (dir / ("rc" + rs)).string() +
           " ) " + (r > 0 ? "& " : "; ");
  }
  cmd += "wait";
  EXPECT_EQ(std::system(cmd.c_str()), 0);
  std::vector<RunResult> out;
  for (int r = 0; r < world; ++r) {
    const std::string rc = ReadFile(dir / ("rc" + std::to_string(r)));
    out.push_back(
        {rc.empty() ? -1 : std::stoi(rc), "", ReadFile(dir / ("err" + std::to_string(r)))});
  }
  return out;
}

// Data-parallel encoder training with 2 and 4 processes against one process on
// the same data and options. The first step's gradient is the one-process
// gradient to float rounding (DataParallelEncoder.ShardedStepEqualsTheOneProcessStep);
// over an epoch the rounding differences grow through Adam, so the epoch's mean
// training loss is compared to 1% (measured: 0.06% with 2 processes, 0.19% with 4).
TEST(Cli, TrainEncoderDataParallelWithTwoAndFourProcessesEndToEnd) {
  const auto [h5, tconf] = TinyEncoderData("dp");
  const std::string common =
      "train-encoder --quiet --threads 1 --data " + h5.string() + " --config " + tconf.string();
  const fs::path one = Fresh("dp_one");
  ASSERT_EQ(RunCwp(common + " --out " + one.string()).exit_code, 0);
  const json ref = ReadJson(one / "encoder_report.json");
  for (int world : {2, 4}) {
    SCOPED_TRACE(testing::Message() << world << " processes");
    const fs::path out = Fresh("dp_" + std::to_string(world));
    const std::vector<RunResult> ranks = RunRanks(common + " --out " + out.string(), world);
    for (int r = 0; r < world; ++r)
      EXPECT_EQ(ranks[r].exit_code, 0) << "rank " << r << ": " << ranks[r].err;
    const json rep = ReadJson(out / "encoder_report.json");
    EXPECT_EQ(rep["data_parallel_processes"], world);
    EXPECT_EQ(ReadJson(out / "encoder.json")["extra"]["data_parallel_processes"], world);
    EXPECT_EQ(rep["data_parallel_batchnorm"], "whole batch");
    ASSERT_EQ(rep["history"].size(), ref["history"].size());
    const double want = ref["history"][0]["train_loss"].get<double>();
    EXPECT_NEAR(rep["history"][0]["train_loss"].get<double>(), want, 0.01 * want);
    EXPECT_GT(rep["quality_held_out"]["spearman_latent_vs_position_distance"].get<double>(), 0.5);
  }
  // Refused in one line before any training: a rank outside the world, a world
  // without a master, --resume across processes.
  const fs::path bad = Fresh("dp_bad");
  const RunResult r1 = RunCwp(common + " --out " + bad.string() + " --world-size 2 --rank 2");
  EXPECT_EQ(r1.exit_code, 1);
  EXPECT_THAT(r1.err, HasSubstr("rank must be in [0, 2), got 2"));
  const RunResult r2 = RunCwp(common + " --out " + bad.string() + " --world-size 2 --rank 1");
  EXPECT_EQ(r2.exit_code, 1);
  EXPECT_THAT(r2.err, HasSubstr("needs the master's ADDR:PORT"));
  const RunResult r3 = RunCwp(common + " --resume --out " + one.string() +
                              " --world-size 2 --rank 0 --master 127.0.0.1:1");
  EXPECT_EQ(r3.exit_code, 1);
  EXPECT_THAT(r3.err, HasSubstr("--resume is for one process"));
  EXPECT_FALSE(fs::exists(bad));
}

// The MLVS evaluation on `encoder` split across 2 and 3 processes: every run is
// seeded by its index alone, so rank 0's files equal one process's byte for
// byte (the latent features of every trajectory sample included).
void ExpectEvaluationSplitsAcrossProcesses(const fs::path& encoder) {
  const std::string common =
      "evaluate --quiet --controller mlvs --encoder " + encoder.string() +
      " --vehicle kinematic --no-grid --random-starts 4 --extrapolation-starts 1";
  const fs::path one = Fresh("enc_mlvs_one");
  ASSERT_EQ(RunCwp(common + " --out " + one.string()).exit_code, 0);
  for (int world : {2, 3}) {
    SCOPED_TRACE(testing::Message() << world << " processes");
    const fs::path out = Fresh("enc_mlvs_" + std::to_string(world));
    const std::vector<RunResult> ranks = RunRanks(common + " --out " + out.string(), world);
    for (int r = 0; r < world; ++r)
      EXPECT_EQ(ranks[r].exit_code, 0) << "rank " << r << ": " << ranks[r].err;
    EXPECT_EQ(ReadFile(out / "evaluation.json"), ReadFile(one / "evaluation.json"));
    EXPECT_EQ(ReadFile(out / "evaluation.csv"), ReadFile(one / "evaluation.csv"));
  }
  EXPECT_GT(ReadJson(one / "evaluation.json")["runs"][0]["trajectory"]["feature"].size(), 0u);
  // A process with other options stops the job on every process before any
  // run flies: rank 0 names the rank, nothing is written.
  const fs::path mixed = Fresh("enc_mlvs_mixed");
  const std::vector<RunResult> ranks =
      RunRanks(common + " --out " + mixed.string(), 2, {"", "--seed 2"});
  EXPECT_EQ(ranks[0].exit_code, 1);
  EXPECT_EQ(ranks[1].exit_code, 1);
  EXPECT_THAT(ranks[0].err,
              HasSubstr("rank 1's evaluation (controller, options, camera, networks) differs"));
  EXPECT_FALSE(fs::exists(mixed));
}

TEST(Cli, TrainEncoderThenMlvsThroughTheHarness) {
  const auto [h5, tconf] = TinyEncoderData("enc");
  const fs::path dir = Fresh("enc_out");
  // --resume without a checkpoint: refused, nothing written.
  const RunResult nr = RunCwp("train-encoder --resume --data " + h5.string() + " --config " +
                              tconf.string() + " --out " + dir.string());
  EXPECT_EQ(nr.exit_code, 1);
  EXPECT_THAT(nr.err, HasSubstr("no checkpoint to resume from"));
  const RunResult r = RunCwp("train-encoder --data " + h5.string() + " --config " + tconf.string() +
                             " --out " + dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("ETA"));  // the progress bar
  const json report = ReadJson(dir / "encoder_report.json");
  EXPECT_EQ(report["seed"], 4);
  EXPECT_EQ(report["history"].size(), 2u);
  EXPECT_GT(report["quality_held_out"]["spearman_latent_vs_position_distance"].get<double>(), 0.5);
  for (const char* f :
       {"encoder.pt", "encoder.json", "checkpoint.json", "latent_pca.png", "training_loss.png"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  // Unknown config key: refused.
  const fs::path bad = Fresh("enc_bad.json");
  WriteFileAtomic(bad, R"({"training": {"epoch": 2}})");
  const RunResult b = RunCwp("train-encoder --data " + h5.string() + " --config " + bad.string() +
                             " --out " + Fresh("enc_bad_out").string());
  EXPECT_EQ(b.exit_code, 1);
  EXPECT_THAT(b.err, HasSubstr("unknown key 'training.epoch'"));
  // MLVS on the trained encoder, camera and scene taken from its report.
  const fs::path eval = Fresh("enc_mlvs");
  const RunResult e =
      RunCwp("evaluate --controller mlvs --encoder " + dir.string() +
             " --vehicle kinematic --no-grid --random-starts 2 --out " + eval.string());
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const json ej = ReadJson(eval / "evaluation.json");
  EXPECT_EQ(ej["camera"]["width"], 32);
  EXPECT_EQ(ej["runs"].size(), 2u);
  const RunResult m = RunCwp("evaluate --controller mlvs --out " + Fresh("enc_mlvs2").string());
  EXPECT_EQ(m.exit_code, 1);
  EXPECT_THAT(m.err, HasSubstr("--encoder"));

  ExpectEvaluationSplitsAcrossProcesses(dir);
}

// D-learning's image controller closes the loop on the held-out starts of the run
// in `dir`: no run diverges and every run ends nearer r* than it started. Whether
// it also beats c_0, the clone it starts from, is the main job's claim over
// seeds (the README's generated tables), not a 6-start tiny run's: there the
// comparison flips with libtorch's summation order (one thread per test or two).
// Seen on this machine: on the Starry Night D-learning converged from as many
// starts as c_0 with a median final error of 0.083 m against 0.059 m, on the
// photograph from 0 of 6 against 1 of 6 with 0.145 m against 0.155 m.
void ExpectClosesTheLoop(const fs::path& dir) {
  const json e = ReadJson(dir / "eval" / "dlearning" / "evaluation.json");
  int runs = 0;
  for (const json& r : e["runs"]) {
    if (r["start_set"] != "random") continue;
    ++runs;
    EXPECT_FALSE(r["diverged"].get<bool>()) << r.dump();
    EXPECT_LT(r["final_error_m"].get<double>(), r["straight_line_m"].get<double>())
        << "run " << r["index"] << " ended farther from r* than it started";
  }
  EXPECT_GT(runs, 0);
}

// A tiny configuration of the main job (kinematic vehicle, 26 starts, a
// 3-dimensional latent space), with the default's exploration and derived
// latent sampling.
std::string TinyRunConfig(bool ablation) {
  return std::string(R"({
    "collect": {"collect": {"scenario": {"preset": "real", "grid_points": [3, 3, 3], "num_starts": 26},
                            "vehicle": "kinematic", "max_duration_s": 8.0, "seed": 3,
                            "exploration_noise": 0.3, "exploration": "held", "exploration_hold_s": 0.5,
                            "exploration_relative": true},
                "camera": {"preset": "tello", "width": 64, "height": 48}},
    "encoder": {"encoder": {"width_multiplier": 0.25, "latent_dim": 3},
                "training": {"epochs": 10, "batch_size": 32, "frame_stride": 3, "validation_fraction": 0.15,
                             "seed": 2}},
    "latent": {"stride": "auto", "min_state_norm": "auto"},
    "seeds": [1, 2],
    "dlearning": {"max_iterations": 2, "policy_steps": 200, "ablation": )") +
         (ablation ? "true" : "false") + R"(},
    "baselines": {"algorithms": ["bc", "ddpg", "ddpg_online", "td3bc"], "steps": 300, "hidden": 32,
                  "ddpg_online": {"rounds": 2, "flights_per_round": 2}},
    "evaluate": {"vehicle": "kinematic", "random_starts": 6, "no_grid": true, "seed": 5, "threads": 2,
                 "horizon_s": 10, "extrapolation_starts": 2, "perturbed_starts": 3,
                 "controllers": ["dlearning", "clone", "bc", "ddpg", "ddpg_online", "td3bc", "pbvs"],
                 "perturbed": {"brightness": 10, "noise_sigma": 2},
                 "perturbed_outside": {"brightness": 40, "contrast": 0.6, "blur_sigma": 1.0}}
  })";
}

// The SHA-256 of every file under `dir`, keyed by the path relative to it.
std::map<std::string, std::string> TreeHashes(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file())
      out[fs::relative(e.path(), dir).generic_string()] = Sha256File(e.path());
  return out;
}

// How a resumed run's file is compared with the uninterrupted run's. Every
// file is compared byte for byte except:
//  - JSON files that record wall-clock time (seconds, wall_s, wall_time_s,
//    solve_seconds, the encoder's latency) or whether it resumed
//    (resumed_from_epoch): compared with those keys removed (and their
//    content_sha256, which covers them);
//  - the stage stamps: each holds its stage's duration and the SHA-256 of the
//    stage's files, which are compared themselves;
//  - encoder/checkpoint-*.pt, and checkpoint.json's sha256 of it: libtorch
//    writes the Adam state keyed by tensor addresses, so equal states differ
//    in bytes (the encoder.pt trained from them is compared byte for byte);
//  - report.html: it prints the encoder's latency.
enum class Compare { kBytes, kJsonWithoutTimes, kSkip };
Compare HowToCompare(const std::string& rel) {
  auto ends_with = [&](const std::string& end) {
    return rel.size() >= end.size() && rel.compare(rel.size() - end.size(), end.size(), end) == 0;
  };
  if (rel.rfind("stages/", 0) == 0 || rel == "report.html") return Compare::kSkip;
  if (rel.rfind("encoder/checkpoint-", 0) == 0) return Compare::kSkip;
  const bool timed = rel == "metrics.json" || ends_with("lyapunov.json") ||
                     rel.rfind("encoder/", 0) == 0 || ends_with("report.json");
  return timed && ends_with(".json") ? Compare::kJsonWithoutTimes : Compare::kBytes;
}
json WithoutTimes(json j) {
  if (j.is_object()) {
    for (const char* k :
         {"seconds", "wall_s", "wall_time_s", "solve_seconds", "improvement_seconds",
          "encode_latency_ms_median", "resumed_from_epoch", "content_sha256"})
      j.erase(k);
    if (j.value("format", "") == "cwp-encoder-checkpoint") j.erase("sha256");
    for (auto& [k, v] : j.items()) v = WithoutTimes(v);
  } else if (j.is_array()) {
    for (auto& v : j) v = WithoutTimes(v);
  }
  return j;
}

// `cwp run` as a job of 2 processes sharing --out: rank 0 runs the stages and
// writes, rank 1 joins the encoder's training, learns the D-learning ablation,
// trains every other baseline and flies its share of the evaluation's runs.
// The D-learning, baselines and evaluation outputs then equal one process's on
// the same inputs (the same directory copied and rerun from D-learning by one
// process): byte for byte, JSON files with wall-clock times without them; the
// encoder's data-parallel training is compared with one process's in
// Cli.TrainEncoderDataParallelWithTwoAndFourProcessesEndToEnd. Processes that
// disagree on the run stop before anything is written.
TEST(Cli, RunPipelineEndToEndAsAJobOfTwoProcesses) {
  json cfg = json::parse(TinyRunConfig(/*ablation=*/true));
  cfg["encoder"]["training"]["epochs"] = 1;
  cfg["seeds"] = {1};
  cfg["baselines"] = {
      {"algorithms", {"bc", "td3bc"}}, {"steps", 300}, {"hidden", 32}, {"workers", 1}};
  cfg["evaluate"]["controllers"] = {"dlearning", "clone", "bc", "pbvs"};
  cfg["evaluate"]["threads"] = 1;
  cfg["evaluate"].erase("perturbed_outside");
  const fs::path config = Fresh("run_job.json");
  WriteFileAtomic(config, cfg.dump());
  const fs::path two = Fresh("run_job_two");
  const std::string run = "run --config " + config.string();
  const std::vector<RunResult> ranks = RunRanks(run + " --out " + two.string(), 2);
  for (int r = 0; r < 2; ++r)
    ASSERT_EQ(ranks[r].exit_code, 0) << "rank " << r << ": " << ranks[r].err;
  EXPECT_THAT(ranks[1].err, HasSubstr("dlearning ablation: no trust region"));
  EXPECT_THAT(ranks[1].err, HasSubstr("2 jobs (2 algorithms x 1 seeds, D-learning for 0 more "
                                      "seeds), 1 in this process"));
  EXPECT_EQ(ReadJson(two / "encoder" / "encoder_report.json")["data_parallel_processes"], 2);
  EXPECT_TRUE(fs::exists(two / "report.html"));
  EXPECT_TRUE(fs::exists(two / "baselines" / "td3bc" / "seed1" / "policy.pt"));
  EXPECT_FALSE(fs::exists(two / "stages" / "job_token"));

  const fs::path one = Fresh("run_job_one");
  fs::copy(two, one, fs::copy_options::recursive);
  ASSERT_EQ(RunCwp(run + " --quiet --out " + one.string() + " --from dlearning").exit_code, 0);
  const auto job_files = TreeHashes(two);
  // The files of `dir` for which `compare(rel)` holds equal the job's: byte for
  // byte, JSON without wall-clock times and with the job's directory in the
  // paths they record read as `dir` (on both sides: a kept unit was copied from
  // the job). Counts them and the evaluations.
  auto expect_as_the_job = [&](const fs::path& dir, auto compare, int& compared, int& evaluations) {
    auto same_path = [&](std::string text) {
      for (size_t at; (at = text.find(two.string())) != std::string::npos;)
        text.replace(at, two.string().size(), dir.string());
      return text;
    };
    for (const auto& [rel, sha] : TreeHashes(dir)) {
      if (!compare(rel)) continue;
      ASSERT_TRUE(job_files.count(rel)) << rel << ": not written by the job";
      if (HowToCompare(rel) == Compare::kSkip) continue;
      if (fs::path(rel).extension() == ".json")
        EXPECT_EQ(same_path(WithoutTimes(ReadJson(dir / rel)).dump(1)),
                  same_path(WithoutTimes(ReadJson(two / rel)).dump(1)))
            << rel;
      else
        EXPECT_EQ(job_files.at(rel), sha) << rel;
      ++compared;
      evaluations += rel.rfind("eval/", 0) == 0 && fs::path(rel).filename() == "evaluation.json";
    }
  };
  int compared = 0, evaluations = 0;
  expect_as_the_job(
      one,
      [](const std::string& rel) {
        return rel.rfind("policy", 0) == 0 || rel.rfind("baselines/", 0) == 0 ||
               (rel.rfind("eval/", 0) == 0 && fs::path(rel).filename() == "evaluation.json");
      },
      compared, evaluations);
  EXPECT_GE(compared, 30);
  EXPECT_GE(evaluations, 6);  // 4 controllers clean, the image ones perturbed, the ablation

  // The job interrupted in its baselines (rank 1 had finished bc), then in its
  // evaluation (all but pbvs done), as the stages' journals would record it:
  // rerun as a job each time, it keeps those units, runs the rest and ends as
  // the uninterrupted job did.
  const fs::path resumed = Fresh("run_job_resumed");
  fs::copy(two, resumed, fs::copy_options::recursive);
  const auto rerun_and_compare = [&](const char* stage_kept, int kept) {
    const std::vector<RunResult> again = RunRanks(run + " --out " + resumed.string(), 2);
    for (int r = 0; r < 2; ++r)
      EXPECT_EQ(again[r].exit_code, 0) << "rank " << r << ": " << again[r].err;
    EXPECT_THAT(again[0].err, HasSubstr(std::string("[run] ") + stage_kept + std::to_string(kept) +
                                        " unit(s) finished by an earlier run kept"));
    // Only that stage kept units: a stage after one that ran starts over.
    size_t times = 0;
    for (size_t at = 0;
         (at = again[0].err.find("finished by an earlier run kept", at)) != std::string::npos; ++at)
      ++times;
    EXPECT_EQ(times, 1u) << again[0].err;
    EXPECT_FALSE(fs::exists(resumed / "eval.part"));
    EXPECT_TRUE(FinishedUnits(resumed / "baselines", "any").empty());
    int resumed_compared = 0, resumed_evaluations = 0;
    expect_as_the_job(
        resumed,
        [](const std::string& rel) {
          return rel.rfind("baselines/", 0) == 0 || rel.rfind("eval/", 0) == 0;
        },
        resumed_compared, resumed_evaluations);
    EXPECT_GE(resumed_compared, 20);
    EXPECT_EQ(resumed_evaluations, evaluations);
    EXPECT_EQ(TreeHashes(resumed).size(), job_files.size());
    return again;
  };
  const auto stamp_key = [&](const char* stage) -> std::string {
    return ReadJson(resumed / "stages" / (std::string(stage) + ".json"))["key"];
  };
  const std::string baselines_key = stamp_key("baselines");
  for (const char* st : {"baselines", "evaluate", "report"})
    fs::remove(resumed / "stages" / (std::string(st) + ".json"));
  fs::remove_all(resumed / "baselines" / "td3bc");
  fs::remove(resumed / "baselines" / "summary.json");
  StageJournal(resumed / "baselines", 1, baselines_key)
      .Finish("bc seed 1", resumed / "baselines" / "bc" / "seed1");
  const auto after_baselines = rerun_and_compare("baselines ", 1);
  ASSERT_EQ(after_baselines.size(), 2u);
  EXPECT_THAT(after_baselines[1].err, HasSubstr("2 jobs (2 algorithms x 1 seeds, D-learning for 0 "
                                                "more seeds), 1 to run, 0 in this process"));

  const std::string evaluate_key = stamp_key("evaluate");
  for (const char* st : {"evaluate", "report"})
    fs::remove(resumed / "stages" / (std::string(st) + ".json"));
  fs::rename(resumed / "eval", resumed / "eval.part");
  fs::remove_all(resumed / "eval.part" / "pbvs");
  StageJournal evaluations_done(resumed / "eval.part", 0, evaluate_key);
  int kept = 0;
  for (const auto& e : fs::recursive_directory_iterator(resumed / "eval.part"))
    if (e.path().filename() == "evaluation.json") {
      const fs::path unit = e.path().parent_path();
      evaluations_done.Finish(unit.lexically_relative(resumed / "eval.part").generic_string(),
                              unit);
      ++kept;
    }
  rerun_and_compare("evaluate  ", kept);

  const fs::path mixed = Fresh("run_job_mixed");
  const std::vector<RunResult> bad =
      RunRanks(run + " --out " + mixed.string(), 2, {"", "--from report"});
  EXPECT_EQ(bad[0].exit_code, 1);
  EXPECT_EQ(bad[1].exit_code, 1);
  EXPECT_THAT(bad[0].err,
              HasSubstr("rank 1's run (config, --scene, --from, --until, --out) differs"));
  EXPECT_FALSE(fs::exists(mixed));

  // A job stopped early by --until: rank 0's early "done" ends rank 1 too.
  const fs::path part = Fresh("run_job_until");
  const std::vector<RunResult> until =
      RunRanks(run + " --out " + part.string() + " --until collect", 2);
  for (int r = 0; r < 2; ++r)
    EXPECT_EQ(until[r].exit_code, 0) << "rank " << r << ": " << until[r].err;
  EXPECT_TRUE(fs::exists(part / "stages" / "collect.json"));
  EXPECT_FALSE(fs::exists(part / "stages" / "encoder.json"));
}

// The whole pipeline on another painting, van Gogh's "The Starry Night"
// (assets/starry_night.jpg), with caching, resume, --from, and a flight of the
// emulated Tello.
TEST(Cli, RunPipelineEndToEndOnAnotherSceneWithCachingResumeAndFrom) {
  const fs::path config = Fresh("run_tiny.json");
  WriteFileAtomic(config, TinyRunConfig(false));
  const fs::path scene = fs::path(cwp::testing_util::SourceDir()) / "assets" / "starry_night.jpg";
  const fs::path dir = Fresh("run_tiny_out");
  const std::string args =
      "run --config " + config.string() + " --out " + dir.string() + " --scene " + scene.string();
  // --check validates and plans without running anything.
  const RunResult plan = RunCwp(args + " --check");
  ASSERT_EQ(plan.exit_code, 0) << plan.err;
  EXPECT_THAT(plan.out, HasSubstr("collect   would run"));
  EXPECT_FALSE(fs::exists(dir / "data.h5"));
  // --from after --until is refused before anything runs; --check with --until
  // names the stages it leaves.
  const RunResult crossed = RunCwp(args + " --from dlearning --until encoder");
  EXPECT_EQ(crossed.exit_code, 1);
  EXPECT_THAT(crossed.err, HasSubstr("--from dlearning comes after --until encoder"));
  EXPECT_FALSE(fs::exists(dir));
  EXPECT_THAT(RunCwp(args + " --until latent --check").out,
              HasSubstr("dlearning not asked (--until latent)"));

  // Stopped after the latent stage, then continued by a plain run.
  const RunResult part = RunCwp(args + " --until latent");
  ASSERT_EQ(part.exit_code, 0) << part.err;
  EXPECT_THAT(part.err, HasSubstr("stopped after latent (--until)"));
  EXPECT_TRUE(fs::exists(dir / "stages" / "latent.json"));
  EXPECT_FALSE(fs::exists(dir / "stages" / "dlearning.json"));
  EXPECT_FALSE(fs::exists(dir / "policy"));
  const RunResult r = RunCwp(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("latent    up to date (skipped)"));
  for (const char* f : {"data.h5",
                        "encoder/encoder.pt",
                        "latent.csv",
                        "policy/policy.pt",
                        "baselines/ddpg/seed1/policy.pt",
                        "baselines/ddpg/seed1/critic.pt",
                        "baselines/ddpg/seed1/report.json",
                        "baselines/td3bc/seed2/critic2.pt",
                        "baselines/ddpg/seed1/q_slices.png",
                        "baselines/summary.json",
                        "seeds/dlearning/seed2/policy.json",
                        "eval/seeds/2/dlearning/evaluation.json",
                        "eval/seeds/2/clone/evaluation.json",
                        "eval/perturbed/seeds/2/td3bc/evaluation.json",
                        "eval/dlearning/evaluation.json",
                        "eval/ddpg/evaluation.json",
                        "eval/pbvs/evaluation.json",
                        "eval/perturbed/dlearning/evaluation.json",
                        "metrics.json",
                        "report.html",
                        "figures/servo_error.png",
                        "figures/lyapunov_along_runs.png",
                        "figures/v_pca.png",
                        "figures/one_flight.png"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  EXPECT_FALSE(fs::exists(dir / "eval" / "perturbed" / "pbvs")) << "PBVS reads no images";
  // The whole pipeline ran on the other painting.
  const json enc = ReadJson(dir / "encoder" / "encoder_report.json");
  EXPECT_THAT(enc.dump(), HasSubstr("starry_night.jpg"));
  const json m = ReadJson(dir / "metrics.json");
  EXPECT_EQ(m["controllers"]["pbvs"]["random"]["converged"], 6);
  // The evidence is reported, whatever it says, with the derived sampling and c_0.
  EXPECT_TRUE(m["evaluation"]["certified"].is_boolean());
  EXPECT_TRUE(m["initial_evaluation"]["certified"].is_boolean());
  EXPECT_GE(m["latent_sampling"]["stride"].get<int>(), 1);
  EXPECT_GT(m["latent_sampling"]["jitter_sigma"].get<double>(), 0.0);
  EXPECT_EQ(m["latent_sampling"]["stride_source"], "derived");
  EXPECT_TRUE(m["controllers"].contains("clone"));
  // The learned image controller servos toward r* from every held-out start (the
  // full-size runs on this scene, against c_0 over seeds, are in the README).
  ExpectClosesTheLoop(dir);
  EXPECT_TRUE(m["controllers"].contains("ddpg"));
  EXPECT_TRUE(m["perturbed"].contains("dlearning"));
  // V(e(t)) along the D-learning flights: measured on every held-out run, and
  // decreasing on most pairs.
  const json& v = m["closed_loop_lyapunov"]["dlearning"]["random"];
  EXPECT_EQ(v["runs"], 6) << v.dump();
  EXPECT_GT(v["pairs"].get<int>(), 6) << v.dump();
  EXPECT_GT(v["decreasing_fraction"].get<double>(), 0.5) << v.dump();
  EXPECT_TRUE(m["closed_loop_lyapunov"]["ddpg"]["random"]["pairs"].is_number());
  // Every learned controller over both seeds, with its spread and Welch's test
  // against D-learning; the paper's claims measured.
  for (const char* k : {"dlearning", "clone", "bc", "ddpg", "ddpg_online", "td3bc"}) {
    const json& b = m["seeds"]["controllers"][k];
    ASSERT_EQ(b["per_seed"].size(), 2u) << k;
    EXPECT_EQ(b["per_seed"][1]["seed"], 2) << k;
    EXPECT_EQ(b["per_seed"][1]["random"]["runs"], 6) << k;
    EXPECT_EQ(b["per_seed"][1]["extrapolation"]["runs"], 2) << k;
    EXPECT_EQ(b["per_seed"][1]["perturbed_random"]["runs"], 3) << k;
    EXPECT_EQ(b["per_seed"][1]["perturbed_outside_random"]["runs"], 3) << k;
    EXPECT_EQ(b["statistics"]["convergence_rate"]["n"], 2) << k;
    if (std::string(k) != "dlearning") {
      EXPECT_TRUE(b["statistics"]["median_final_error_m"].contains("welch_vs_dlearning")) << k;
    }
  }
  ASSERT_EQ(m["paper_claims"].size(), 2u);
  EXPECT_TRUE(m["paper_claims"][0]["holds"].is_boolean());
  // Online DDPG flew its rounds and grew its buffer beyond the logged data.
  const json online_rl = ReadJson(dir / "baselines" / "ddpg_online" / "seed1" / "report.json");
  ASSERT_EQ(online_rl["online"]["rounds"].size(), 1u);
  EXPECT_EQ(online_rl["online"]["rounds"][0]["flights"], 2);
  EXPECT_GT(
      online_rl["num_transitions"].get<int>(),
      ReadJson(dir / "baselines" / "ddpg" / "seed1" / "report.json")["num_transitions"].get<int>());
  // Every run was judged at the same horizon.
  EXPECT_EQ(m["evaluation_rules"]["horizon_s"], 10.0);
  EXPECT_EQ(ReadJson(dir / "eval" / "ddpg" / "evaluation.json")["options"]["stop_on_converge"],
            false);
  // The tables print the seeds, the generalization rows and the claims.
  const RunResult seed_tables = RunCwp("tables " + (dir / "metrics.json").string());
  ASSERT_EQ(seed_tables.exit_code, 0) << seed_tables.err;
  EXPECT_THAT(seed_tables.out, HasSubstr("across seeds 1, 2, held-out starts"));
  EXPECT_THAT(seed_tables.out, HasSubstr("perturbed outside them"));
  EXPECT_THAT(seed_tables.out, HasSubstr("the paper's claim"));
  const std::string html = ReadFile(dir / "report.html");
  EXPECT_THAT(html, HasSubstr("data:image/png;base64,"));
  EXPECT_THAT(html, HasSubstr("D-learning (images)"));
  EXPECT_THAT(html, HasSubstr("DDPG (images)"));
  EXPECT_THAT(html, HasSubstr("perturbed images"));
  EXPECT_THAT(html, HasSubstr("<h2 id=\"tables\">Tables (cwp tables metrics.json)</h2>"));
  // The report as a reader sees it, in a real browser (tools/browser-test).
  ExpectReportLaysOutInABrowser(dir / "report.html");
  // A rerun skips every stage.
  const RunResult again = RunCwp(args);
  ASSERT_EQ(again.exit_code, 0) << again.err;
  int skipped = 0;
  for (size_t pos = 0; (pos = again.err.find("up to date", pos)) != std::string::npos; ++pos)
    ++skipped;
  EXPECT_EQ(skipped, 7) << again.err;
  // The tables of the README come from the metrics by a command.
  const RunResult tables = RunCwp("tables " + (dir / "metrics.json").string());
  ASSERT_EQ(tables.exit_code, 0) << tables.err;
  EXPECT_THAT(tables.out, HasSubstr("c_0: behaviour clone of the data"));
  EXPECT_THAT(tables.out, HasSubstr("| evaluation of c_k |"));  // eta, b, decrease per iteration
  // --from reruns from a stage on.
  const RunResult from = RunCwp(args + " --from report");
  ASSERT_EQ(from.exit_code, 0) << from.err;
  EXPECT_THAT(from.err, HasSubstr("evaluate  up to date"));
  EXPECT_THAT(from.err, HasSubstr("report    done"));
  // An encoder stage interrupted after its last checkpoint resumes from it
  // (no retraining: the same latent codes), the next stage reruns on its
  // output, and the stages after it are due.
  const std::string latent_before = ReadFile(dir / "latent.csv");
  fs::remove(dir / "stages" / "encoder.json");
  fs::remove(dir / "encoder" / "encoder.json");
  const RunResult resumed = RunCwp(args + " --until latent");
  ASSERT_EQ(resumed.exit_code, 0) << resumed.err;
  EXPECT_THAT(resumed.err, HasSubstr("collect   up to date"));
  EXPECT_THAT(resumed.err, HasSubstr("latent    done"));
  EXPECT_EQ(ReadJson(dir / "encoder" / "encoder_report.json")["resumed_from_epoch"], 10);
  EXPECT_TRUE(ReadFile(dir / "latent.csv") == latent_before) << "the resumed encoder retrained";
  EXPECT_THAT(RunCwp(args + " --check").out, HasSubstr("dlearning would run"));
  // The learned image controller flies the emulated Tello (SDK 2.0 over
  // loopback, 960x720 H.264 video of the same scene): takeoff, servo, land.
  {
    const int base = 20000 + static_cast<int>(::getpid() % 9000) * 4;
    const fs::path target_dir = dir / "target", target = target_dir / "render.png",
                   flight_dir = Fresh("tiny_flight"), flight = flight_dir / "flight.h5",
                   pid = Fresh("emulator.pid"), tello_cfg = Fresh("tello_test.json"),
                   emu_log = Fresh("emulator.log");
    ASSERT_EQ(
        RunCwp("render --encoder " + (dir / "encoder").string() + " --out " + target_dir.string())
            .exit_code,
        0);
    WriteFileAtomic(
        tello_cfg, "{\"tello\": {\"link\": {\"drone_ip\": \"127.0.0.1\", \"drone_command_port\": " +
                       std::to_string(base) + ", \"local_ip\": \"127.0.0.1\", \"state_port\": " +
                       std::to_string(base + 1) + ", \"video_port\": " + std::to_string(base + 2) +
                       "}}}");
    const std::string emu = kCwp + " tello-emulator --encoder " + (dir / "encoder").string() +
                            " --command-port " + std::to_string(base) + " --state-port " +
                            std::to_string(base + 1) + " --video-port " + std::to_string(base + 2) +
                            " --ground 1.7 0.2 0.85 --duration 120";
    ASSERT_EQ(std::system(("sh -c '" + emu + " >" + emu_log.string() + " 2>&1 & echo $! >" +
                           pid.string() + "'")
                              .c_str()),
              0);
    std::this_thread::sleep_for(std::chrono::seconds(2));
    const RunResult fly = RunCwp(
        "fly --policy " + (dir / "policy").string() + " --encoder " + (dir / "encoder").string() +
        " --target " + target.string() + " --latent " + (dir / "latent.csv").string() +
        " --config " + tello_cfg.string() + " --time-limit 30 --out " + flight_dir.string());
    const pid_t emu_pid = static_cast<pid_t>(std::stol(ReadFile(pid)));
    ::kill(emu_pid, SIGTERM);
    EXPECT_EQ(fly.exit_code, 0) << fly.err << "\nemulator: " << ReadFile(emu_log);
    EXPECT_THAT(fly.err, HasSubstr("[flight] "));
    const FlightDataset d = ReadFlightDataset(flight);
    ASSERT_EQ(d.trajectories.size(), 1u);
    const FlightTrajectory& tr = d.trajectories[0];
    EXPECT_GT(tr.size(), 60);
    EXPECT_EQ(tr.images[0].width, 64);
    const json events = json::parse(d.events_json);
    EXPECT_TRUE(events["landed"].get<bool>()) << events.dump();
    EXPECT_FALSE(events["emergency"].get<bool>());
    EXPECT_LE(events["max_abs_rc"].get<int>(), 50);
    // The controller servoed toward r* (positions of the EDU's mission pad): the
    // error at landing is below the one at takeoff. How close it gets depends on
    // the tiny encoder (3 latent dimensions, 10 epochs), whose weights differ from
    // one CPU to another (libtorch's kernels): 0.19 m from 0.32 m on an AMD EPYC,
    // under 0.15 m on the machine this test was first written on.
    const Eigen::Vector3d r_star(1.5, 0, 1.5);
    const Eigen::Vector3d start = tr.p_WB.topRows<1>().transpose();
    const Eigen::Vector3d end = tr.p_WB.bottomRows<1>().transpose();
    EXPECT_LT((end - r_star).norm(), (start - r_star).norm())
        << start.transpose() << " -> " << end.transpose() << "\n"
        << fly.err;
    EXPECT_TRUE(fs::exists(fs::path(flight).replace_extension(".png")));
    // Replayed offline, the recorded frames give the commands the controller gave in flight.
    const RunResult replay =
        RunCwp("replay --data " + flight.string() + " --policy " + (dir / "policy").string() +
               " --encoder " + (dir / "encoder").string() + " --target " + target.string() +
               " --out " + Fresh("tiny_replay").string());
    ASSERT_EQ(replay.exit_code, 0) << replay.err;
    EXPECT_TRUE(fs::exists(cwp::testing_util::TestTempPath("cli_tiny_replay") / "replay.csv"));
    const size_t at = replay.err.find("largest difference ");
    ASSERT_NE(at, std::string::npos) << replay.err;
    EXPECT_LT(std::stod(replay.err.substr(at + 19)), 1e-4) << replay.err;
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    EXPECT_THAT(ReadFile(emu_log), HasSubstr("1 takeoffs, 1 landings, 0 emergencies"));
  }
  // Online mode on the same data: collect, encoder and latent stay cached; every
  // iteration flies its candidate from the 26 training starts, from images.
  std::string online_cfg = ReadFile(config);
  online_cfg.replace(online_cfg.find("\"max_iterations\": 2"), 19,
                     "\"mode\": \"online\", \"max_iterations\": 2");
  // Online flights are budgeted for one seed.
  const std::string two_seeds = "\"seeds\": [1, 2]";
  online_cfg.replace(online_cfg.find(two_seeds), two_seeds.size(), "\"seeds\": [1]");
  const fs::path config_online = Fresh("run_tiny_online.json");
  WriteFileAtomic(config_online, online_cfg);
  const RunResult online = RunCwp("run --config " + config_online.string() + " --out " +
                                  dir.string() + " --scene " + scene.string());
  ASSERT_EQ(online.exit_code, 0) << online.err;
  EXPECT_THAT(online.err, HasSubstr("encoder   up to date"));
  EXPECT_THAT(online.err, HasSubstr("[online] flew c_2 from 26 grid starts"));
  const json rep = ReadJson(dir / "policy" / "report.json");
  EXPECT_EQ(rep["mode"], "online");
  ASSERT_EQ(rep["iterations"].size(), 2u);
  EXPECT_EQ(rep["online"]["flights"].size(), 3u);  // c_0's clone, then two candidates
  EXPECT_TRUE(fs::exists(dir / "policy" / "online" / "flights_0.csv"));
  EXPECT_TRUE(fs::exists(dir / "policy" / "online" / "flights_2.csv"));
  // The D data grew by every flight (up to 3 x 26 on top of c_0's 26; a flight
  // with fewer than 2 recorded samples adds nothing).
  EXPECT_GT(rep["num_trajectories"].get<int>(), 26 * 3) << rep.dump().substr(0, 400);
  EXPECT_LE(rep["num_trajectories"].get<int>(), 26 * 4);
  EXPECT_TRUE(ReadJson(dir / "metrics.json")["controllers"].contains("dlearning"));

  // An unknown stage or controller, or a bad section: refused before any work.
  EXPECT_EQ(RunCwp(args + " --from nothing").exit_code, 1);
  const fs::path bad = Fresh("run_bad.json");
  WriteFileAtomic(bad, R"({"baselines": {"gamma": 1.5}})");
  const RunResult refused =
      RunCwp("run --config " + bad.string() + " --out " + Fresh("run_bad_out").string());
  EXPECT_EQ(refused.exit_code, 1);
  EXPECT_THAT(refused.err, HasSubstr("gamma"));
  EXPECT_FALSE(fs::exists(Fresh("run_bad_out") / "stages"));
}

// A benchmark's table (format cwp-bench-table, bench/peers/): caption, header and
// rows, integers as they are and other numbers to 3 digits.
TEST(Cli, TablesPrintABenchmarkTable) {
  const fs::path f = Fresh("bench_table.json");
  WriteFileAtomic(f, R"({"format": "cwp-bench-table", "schema_version": 1, "title": "T",
                         "machine": "M", "command": "C", "header": ["n", "time [s]", "note"],
                         "rows": [[4, 0.123456, "ok"], [32, 2.0, "fine"]]})");
  const RunResult r = RunCwp("tables " + f.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out,
            "**T** (M; `C`)\n\n| n | time [s] | note |\n|---|---|---|\n| 4 | 0.123 | ok |\n"
            "| 32 | 2 | fine |\n");
}

// The flight commands check everything before contacting a drone: bad input
// gets one line naming what is wrong, exit 1, and no output file.
TEST(Cli, FlightCommandsRefuseBadInputBeforeContactingTheDrone) {
  const fs::path out = Fresh("never.h5");
  RunResult r = RunCwp(
      "fly --policy /nonexistent/policy --encoder /nonexistent/enc --target /nonexistent.png "
      "--out " +
      out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("cwp: error: "));
  EXPECT_THAT(r.err, HasSubstr("/nonexistent/policy"));
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  const fs::path cfg = Fresh("tello_bad.json");
  WriteFileAtomic(cfg, R"({"tello": {"safety": {"max_speed_m_s": 9}}})");
  r = RunCwp("collect-real --config " + cfg.string() + " --out " + out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("safety.max_speed_m_s must be in (0, 5], got 9"));
  WriteFileAtomic(cfg, R"({"tello": {"pose": {"source": "none"}}})");
  r = RunCwp("collect-real --config " + cfg.string() + " --out " + out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("PBVS needs positions"));
  WriteFileAtomic(cfg, R"({"tello": {"link": {"drone_ip": "tello.local"}}})");
  r = RunCwp("collect-real --config " + cfg.string() + " --out " + out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("'tello.local' is not an IPv4 address"));
  WriteFileAtomic(cfg, R"({"tello": {"lnk": {}}})");
  r = RunCwp("collect-real --config " + cfg.string() + " --out " + out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("lnk"));
  WriteFileAtomic(cfg, R"({"emulator": {"faults": {"video_loss": 2}}})");
  r = RunCwp("tello-emulator --config " + cfg.string() + " --duration 1");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("faults.video_loss must be in [0, 1], got 2"));
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(TempLeft(out));
}

// Untrusted input (docs/inputs.md): every bad value gets exit 1, one line on
// stderr naming the file and key, and no output file.
TEST(Cli, StrictJsonAndSizeCapsRefuseBadConfigs) {
  const fs::path out = Fresh("strict_never.h5");
  const fs::path cfg = Fresh("strict_bad.json");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"tello": {"safety": {"max_speed_m_s": 1e308}}})",
       ": tello.safety.max_speed_m_s must be in (0, 5], got 1e+308"},
      {R"({"tello": {"safety": {"max_speed_m_s": 0.5, "max_speed_m_s": 4}}})",
       ": duplicate key 'tello.safety.max_speed_m_s'"},
      {R"({"tello": {"link": {"video_port": 64.7}}})",
       ": tello.link.video_port must be an integer, got 64.7"},
      {R"({"tello": {"link": {"state_port": 4294967297}}})",
       ": tello.link.state_port must be in [0, 65535], got 4294967297"},
      {R"({"tello": {"pose": {"source": "mission_pad"}}, "collect": {"scenario":
          {"grid_points": [65537, 65536, 1], "num_starts": 10}}})",
       "scenario grid_points: 65537 x 65536 x 1 = 4295032832 exceeds the limit of 1000000"},
  };
  for (const auto& [text, expected] : cases) {
    WriteFileAtomic(cfg, text);
    const RunResult r = RunCwp("collect-real --config " + cfg.string() + " --out " + out.string());
    EXPECT_EQ(r.exit_code, 1) << text;
    EXPECT_THAT(r.err, HasSubstr("cwp: error: ")) << text;
    EXPECT_THAT(r.err, HasSubstr(expected)) << text;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(out)) << text;
    EXPECT_FALSE(fs::exists(out.string() + ".part")) << text;
  }
  // The pipeline's config: checked before any stage runs.
  WriteFileAtomic(cfg, R"({"dlearning": {"max_iterations": 64.7}})");
  const fs::path run_out = Fresh("strict_run_out");
  const RunResult rr = RunCwp("run --config " + cfg.string() + " --out " + run_out.string());
  EXPECT_EQ(rr.exit_code, 1);
  EXPECT_THAT(rr.err,
              HasSubstr(cfg.string() + ": dlearning.max_iterations must be an integer, got 64.7"));
  EXPECT_EQ(std::count(rr.err.begin(), rr.err.end(), '\n'), 1) << rr.err;
  EXPECT_FALSE(fs::exists(run_out / "stages"));
  // The run's sections are tables too: a renamed key, a word that is not the
  // section's, an unknown controller, each one line naming the key.
  for (const auto& [text, expected] : std::vector<std::pair<std::string, std::string>>{
           {R"({"dlearning": {"iterations": 5}})", "dlearning.iterations is named max_iterations"},
           {R"({"latent": {"stride": "derived"}})",
            "latent.stride must be a number in [1, 1e+06] or \"auto\""},
           {R"({"dlearning": {"evaluation": {"ridge": "none"}}})",
            "dlearning.evaluation.ridge must be a number in [0, inf) or \"cross-validated\""},
           {R"({"evaluate": {"controllers": ["dlearning", "lqr"]}})",
            "evaluate.controllers[1]: 'lqr' is not one of"},
           {R"({"evaluate": {"vehicle": "plane"}})", "evaluate.vehicle"}}) {
    WriteFileAtomic(cfg, text);
    const RunResult bad = RunCwp("run --config " + cfg.string() + " --out " + run_out.string());
    EXPECT_EQ(bad.exit_code, 1) << text;
    EXPECT_THAT(bad.err, HasSubstr(cfg.string() + ": " + expected)) << bad.err;
    EXPECT_EQ(std::count(bad.err.begin(), bad.err.end(), '\n'), 1) << bad.err;
    EXPECT_FALSE(fs::exists(run_out / "stages")) << text;
  }
  // The simulator's collection: a grid too large, before any frame is rendered.
  WriteFileAtomic(cfg, R"({"collect": {"scenario": {"grid_points": [65537, 65536, 1]}}})");
  const RunResult r = RunCwp("collect --config " + cfg.string() + " --out " + out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.err, HasSubstr("exceeds the limit of 1000000"));
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

// The committed configs parse and plan (the paper-scale one is too big to run here).
TEST(Cli, CommittedRunConfigsValidate) {
  for (const char* name : {"run_default.json", "run_paper.json"}) {
    const fs::path cfg = fs::path(cwp::testing_util::SourceDir()) / "configs" / name;
    const RunResult r = RunCwp("run --config " + cfg.string() + " --out " +
                               Fresh(std::string("plan_") + name).string() + " --check");
    EXPECT_EQ(r.exit_code, 0) << name << ": " << r.err;
    EXPECT_THAT(r.out, HasSubstr("dlearning would run")) << name;
  }
}

// A photograph instead of a painting (assets/rocket.jpg, 640 px wide, much of it
// sky and smoke): the run completes and the learned image controller servos
// toward r* from every held-out start.
TEST(Cli, RunPipelineEndToEndOnAPhotograph) {
  const fs::path config = Fresh("run_rocket.json");
  WriteFileAtomic(config, TinyRunConfig(true));
  const fs::path dir = Fresh("run_rocket_out");
  const RunResult r =
      RunCwp("run --config " + config.string() + " --quiet --out " + dir.string() + " --scene " +
             (fs::path(cwp::testing_util::SourceDir()) / "assets" / "rocket.jpg").string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json m = ReadJson(dir / "metrics.json");
  ExpectClosesTheLoop(dir);
  // The trust-region ablation and the per-iteration policies are flown and tabled.
  EXPECT_TRUE(m.contains("ablation_no_trust_region"));
  EXPECT_TRUE(fs::exists(dir / "eval" / "no_trust_region" / "evaluation.json"));
  EXPECT_TRUE(fs::exists(dir / "policy_no_trust_region" / "report.json"));
  const RunResult tables = RunCwp("tables " + (dir / "metrics.json").string());
  ASSERT_EQ(tables.exit_code, 0) << tables.err;
  EXPECT_THAT(tables.out, HasSubstr("without trust region (ablation"));
  EXPECT_TRUE(fs::exists(dir / "report.html"));
}

// Starts `cwp ARGS...` with stderr to `err_file` (stdin and stdout /dev/null);
// returns its pid.
pid_t SpawnCwp(const std::vector<std::string>& args, const fs::path& err_file) {
  { std::ofstream truncate(err_file, std::ios::trunc); }  // exists before the child runs
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int err = ::open(err_file.c_str(), O_WRONLY | O_APPEND);
    const int null = ::open("/dev/null", O_RDWR);
    ::dup2(null, 0);
    ::dup2(null, 1);
    ::dup2(err, 2);
    std::vector<char*> argv{const_cast<char*>(kCwp.c_str())};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(kCwp.c_str(), argv.data());
    ::_exit(127);
  }
  return pid;
}

// The epoch of DIR/encoder/checkpoint.json, or 0 while there is none.
int CheckpointEpoch(const fs::path& dir) {
  try {
    return ReadJson(dir / "encoder" / "checkpoint.json")["epoch"].get<int>();
  } catch (const std::exception&) {
    return 0;
  }
}

// Waits for `pid` to checkpoint epoch `epoch` of the encoder (true), or to end
// first or take over 5 minutes (false, killed then; its status in `status`).
bool WaitForCheckpoint(pid_t pid, const fs::path& dir, int epoch, int& status) {
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::minutes(5);
  while (CheckpointEpoch(dir) < epoch) {
    if (::waitpid(pid, &status, WNOHANG) == pid) return false;
    if (std::chrono::steady_clock::now() > give_up) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return true;
}

// Ctrl-C (SIGINT) in a resumed encoder stage ends `cwp run` with the
// checkpoint kept: only a checkpoint that cannot be resumed (other options,
// data, damage) makes the stage start over.
TEST(Cli, RunInterruptedInAResumedEncoderKeepsItsCheckpoint) {
  json cfg = json::parse(TinyRunConfig(false));
  cfg["encoder"]["training"]["epochs"] = 40;  // far more than the test waits for
  const fs::path config = Fresh("sigint_run.json");
  WriteFileAtomic(config, cfg.dump());
  const fs::path dir = Fresh("sigint_run_out"), log = Fresh("sigint_run.log");
  const std::vector<std::string> args = {"run",        "--config", config.string(), "--out",
                                         dir.string(), "--until",  "encoder"};
  int status = 0;
  pid_t pid = SpawnCwp(args, log);
  ASSERT_TRUE(WaitForCheckpoint(pid, dir, 1, status)) << ReadFile(log);
  ::kill(pid, SIGKILL);
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  // The rerun resumes; interrupted two epochs later, it fails and keeps them.
  const int resumed_from = CheckpointEpoch(dir);
  pid = SpawnCwp(args, log);
  ASSERT_TRUE(WaitForCheckpoint(pid, dir, resumed_from + 2, status)) << ReadFile(log);
  ::kill(pid, SIGINT);
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  const std::string err = ReadFile(log);
  ASSERT_TRUE(WIFEXITED(status)) << err;
  EXPECT_EQ(WEXITSTATUS(status), 1) << err;
  EXPECT_THAT(err, HasSubstr("training interrupted"));
  EXPECT_THAT(err, HasSubstr("rerun cwp run to continue from there"));
  EXPECT_THAT(err, Not(HasSubstr("training from scratch")));
  EXPECT_GE(CheckpointEpoch(dir), resumed_from + 2);
  EXPECT_FALSE(fs::exists(dir / "stages" / "encoder.json"));
}

// The smallest pipeline that runs every stage (7 starts of 2 s, 2 encoder
// epochs, one D-learning iteration, two baselines, three controllers on 2 starts).
// The baselines train one at a time: with two concurrent jobs the DDPG
// critic's first losses once differed between two runs of the same stage (a
// cross-thread dependence of the baselines stage, not of resuming; see
// docs/artefacts.md for the mechanism found since).
std::string KillTestConfig() {
  return R"({
    "collect": {"collect": {"scenario": {"preset": "real", "grid_points": [2, 2, 2], "num_starts": 7},
                            "vehicle": "kinematic", "max_duration_s": 2.0, "seed": 3,
                            "exploration_noise": 0.3, "exploration": "held", "exploration_hold_s": 0.5,
                            "exploration_relative": true},
                "camera": {"preset": "tello", "width": 64, "height": 48}},
    "encoder": {"encoder": {"width_multiplier": 0.25, "latent_dim": 3},
                "training": {"epochs": 2, "batch_size": 16, "frame_stride": 6, "validation_fraction": 0.15,
                             "seed": 2}},
    "latent": {"stride": "auto", "min_state_norm": "auto"},
    "seeds": [1],
    "dlearning": {"max_iterations": 1, "policy_steps": 50, "hidden": 16, "ablation": false},
    "baselines": {"algorithms": ["bc", "ddpg"], "steps": 50, "hidden": 16, "workers": 1},
    "evaluate": {"vehicle": "kinematic", "random_starts": 2, "no_grid": true, "seed": 5, "threads": 1,
                 "horizon_s": 3, "extrapolation_starts": 0,
                 "controllers": ["dlearning", "ddpg", "pbvs"]}
  })";
}

// Every file of the run in `dir` equals the uninterrupted run's in `ref`
// (HowToCompare), and no temporary is left; counts the files compared byte for
// byte and as JSON without their times.
void ExpectSameRunOutputs(const fs::path& ref, const fs::path& dir, int& bytes, int& json_files) {
  const auto a = TreeHashes(ref), b = TreeHashes(dir);
  for (const auto& [rel, sha] : b) {
    EXPECT_FALSE(IsAtomicTemp(rel)) << rel << ": a temporary left behind";
    EXPECT_TRUE(a.count(rel)) << rel << ": not in the uninterrupted run";
  }
  for (const auto& [rel, sha] : a) {
    ASSERT_TRUE(b.count(rel)) << rel << ": missing after the kills";
    switch (HowToCompare(rel)) {
      case Compare::kBytes:
        EXPECT_EQ(b.at(rel), sha) << rel << " differs from the uninterrupted run";
        ++bytes;
        break;
      case Compare::kJsonWithoutTimes:
        EXPECT_EQ(WithoutTimes(ReadJson(dir / rel)).dump(1),
                  WithoutTimes(ReadJson(ref / rel)).dump(1))
            << rel;
        ++json_files;
        break;
      case Compare::kSkip:
        break;
    }
  }
}

// The paths of a kill test and its uninterrupted run: `config` (KillTestConfig),
// `dir` run to the end (the killed runs use the same path: outputs record the
// paths of their inputs), `ref` for a copy of it, `log` for a killed run's
// stderr. libtorch's OpenMP threads spin while they wait; on a machine shared
// with other jobs that makes the encoder 20x slower, not different.
struct KillTestRun {
  fs::path config, dir, ref, log;
  RunResult first;
};
KillTestRun RunKillTestConfig(const std::string& name) {
  ::setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
  KillTestRun k{
      Fresh(name + ".json"), Fresh(name + "_out"), Fresh(name + "_ref"), Fresh(name + ".log"), {}};
  WriteFileAtomic(k.config, KillTestConfig());
  k.first = RunCwp("run --config " + k.config.string() + " --out " + k.dir.string());
  return k;
}

// `cwp run` killed with SIGKILL in the baselines stage and in the evaluation,
// each time once the stage's journal records a finished unit: the rerun keeps
// those units (it says so) and ends with the outputs of an uninterrupted run.
TEST(Cli, RunResumesTheBaselinesAndTheEvaluationUnitByUnit) {
  const auto [config, dir, ref, log, r] = RunKillTestConfig("unit_resume");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  fs::copy(dir, ref, fs::copy_options::recursive);
  // The earlier stages stay as they are; the baselines stage and the later ones rerun.
  for (const char* s : {"baselines", "evaluate", "report"})
    fs::remove(dir / "stages" / (std::string(s) + ".json"));
  // Runs `cwp run` until `journal` appears, then kills it; returns the units
  // the journal holds then and the launch's log.
  const auto kill_when_journaled = [&](const fs::path& journal) {
    const pid_t pid = SpawnCwp({"run", "--config", config.string(), "--out", dir.string()}, log);
    EXPECT_GT(pid, 0);
    int status = 0;
    bool exited = false;
    while (!fs::exists(journal) && !exited) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      exited = ::waitpid(pid, &status, WNOHANG) == pid;
    }
    EXPECT_FALSE(exited) << journal << " never written; log:\n" << ReadFile(log);
    if (!exited) {
      ::kill(pid, SIGKILL);
      EXPECT_EQ(::waitpid(pid, &status, 0), pid);
      EXPECT_TRUE(WIFSIGNALED(status)) << "the run ended before the kill:\n" << ReadFile(log);
    }
    std::vector<std::string> units;
    if (fs::exists(journal)) {
      const json recorded = ReadJson(journal);
      for (const auto& [name, unit] : recorded["units"].items()) units.push_back(name);
    }
    return std::make_pair(units, ReadFile(log));
  };
  const auto [in_baselines, first] = kill_when_journaled(dir / "baselines" / "journal-0.json");
  ASSERT_EQ(in_baselines.size(), 1u) << "the two 50-step jobs ended within a millisecond";
  const auto [in_evaluation, second] = kill_when_journaled(dir / "eval.part" / "journal-0.json");
  ASSERT_GE(in_evaluation.size(), 1u);
  // The launch after the kill in the baselines kept the job that had finished
  // and ran the other one only.
  EXPECT_THAT(second, HasSubstr("[run] baselines 1 unit(s) finished by an earlier run kept"));
  EXPECT_THAT(second, HasSubstr("2 jobs (2 algorithms x 1 seeds, D-learning for 0 more seeds), "
                                "1 to run on 1 workers"));
  // The evaluations finished before the second kill are kept as they are: the
  // final run leaves their files alone (the same inodes after eval.part's rename).
  std::map<std::string, ino_t> inodes;
  for (const auto& u : in_evaluation) {
    struct stat st {};
    ASSERT_EQ(::stat((dir / "eval.part" / u / "evaluation.json").c_str(), &st), 0) << u;
    inodes[u] = st.st_ino;
  }
  const RunResult done = RunCwp("run --config " + config.string() + " --out " + dir.string());
  ASSERT_EQ(done.exit_code, 0) << done.err;
  EXPECT_THAT(done.err, HasSubstr("[run] baselines up to date"));
  EXPECT_THAT(done.err, HasSubstr("[run] evaluate  " + std::to_string(in_evaluation.size()) +
                                  " unit(s) finished by an earlier run kept"));
  for (const auto& [u, ino] : inodes) {
    struct stat st {};
    ASSERT_EQ(::stat((dir / "eval" / u / "evaluation.json").c_str(), &st), 0) << u;
    EXPECT_EQ(st.st_ino, ino) << u << " was evaluated again";
  }
  EXPECT_FALSE(fs::exists(dir / "eval.part"));
  EXPECT_FALSE(fs::exists(dir / "baselines" / "journal-0.json"));
  int bytes = 0, json_files = 0;
  ExpectSameRunOutputs(ref, dir, bytes, json_files);
  EXPECT_GT(bytes, 20);
}

// `cwp run` killed with SIGKILL at random moments of every stage (3 kills per
// stage, times drawn from a fixed seed within the stage's duration in an
// uninterrupted run), rerun after each kill, then run to the end: its outputs
// equal the uninterrupted run's (HowToCompare), and no temporary is left.
TEST(Cli, RunEndToEndResumesAfterKillNineAtRandomMoments) {
  const auto t_start = std::chrono::steady_clock::now();
  const auto [config, dir, ref, log, r] = RunKillTestConfig("kill_run");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  fs::rename(dir, ref);
  const char* const stages[] = {"collect",   "encoder",  "latent", "dlearning",
                                "baselines", "evaluate", "report"};
  std::map<std::string, double> seconds;
  for (const char* s : stages)
    seconds[s] = ReadJson(ref / "stages" / (std::string(s) + ".json"))["seconds"].get<double>();
  std::mt19937_64 rng(20261217);
  // Within the first 70% of the stage: a resumed stage (the encoder, from its
  // checkpoint) is shorter than in the uninterrupted run.
  std::uniform_real_distribution<double> uniform(0.0, 0.7);
  // Each launch is followed through its stages (the first it starts is the
  // first incomplete one); within a stage killed fewer than 4 times (and tried
  // fewer than 8) it is killed after a random fraction of the stage's duration
  // in the uninterrupted run, else it is left to finish the stage.
  const auto stage_now = [&](const std::string& err) {
    std::string in;
    for (const char* s : stages) {
      char m[64];
      std::snprintf(m, sizeof m, "[run] %-9s ...", s);
      if (err.find(m) != std::string::npos) in = s;
    }
    return in;
  };
  std::map<std::string, int> kills, attempts;
  int total = 0;
  bool finished = false;
  for (int launch = 0; launch < 40 && !finished; ++launch) {
    const pid_t pid = SpawnCwp({"run", "--config", config.string(), "--out", dir.string()}, log);
    ASSERT_GT(pid, 0);
    int status = 0;
    while (true) {
      if (::waitpid(pid, &status, WNOHANG) == pid) {
        finished = WIFEXITED(status) && WEXITSTATUS(status) == 0;
        ASSERT_TRUE(finished) << ReadFile(log);
        break;
      }
      const std::string cur = stage_now(ReadFile(log));
      // Up to 4 kills a stage (28 possible for the 20 asked): a resumed stage is
      // shorter than in the uninterrupted run, so a drawn moment can fall after
      // its end, and on a loaded machine (tests beside it) that happened to one
      // try of the collection and one of the encoder in the same run (19 kills).
      if (!cur.empty() && kills[cur] < 4 && attempts[cur] < 8) {
        ++attempts[cur];
        // Killed at the drawn moment unless the stage ends first (then this
        // launch goes on to the next stage).
        const auto at = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(uniform(rng) * seconds[cur]));
        bool moved_on = false;
        while (std::chrono::steady_clock::now() < at && !moved_on) {
          std::this_thread::sleep_for(std::chrono::milliseconds(2));
          moved_on = stage_now(ReadFile(log)) != cur;
        }
        if (moved_on) continue;
        ::kill(pid, SIGKILL);
        ASSERT_EQ(::waitpid(pid, &status, 0), pid);
        if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) {
          ++kills[stage_now(ReadFile(log))];
          ++total;
        } else {
          finished = WIFEXITED(status) && WEXITSTATUS(status) == 0;
        }
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }
  ASSERT_TRUE(finished) << "no run finished in 40 launches";
  const RunResult done = RunCwp("run --config " + config.string() + " --out " + dir.string());
  ASSERT_EQ(done.exit_code, 0) << done.err;
  std::string per_stage;
  for (const auto& [s, n] : kills)
    per_stage += " " + s + ":" + std::to_string(n) + "/" + std::to_string(attempts[s]);
  EXPECT_GE(total, 20) << per_stage;
  for (const char* s : stages) EXPECT_GE(kills[s], 1) << s << ";" << per_stage;
  int bytes = 0, json_files = 0;
  ExpectSameRunOutputs(ref, dir, bytes, json_files);
  EXPECT_GT(bytes, 20);
  std::fprintf(stderr,
               "[kill test] %d kills (%s), %d files equal byte for byte, %d JSON files equal "
               "without their times, %.1f s\n",
               total, per_stage.c_str(), bytes, json_files,
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count());
}

// `cwp fly` against the emulator killed with SIGKILL mid-flight: the journal
// holds every frame up to the kill (its last write is within a control tick
// or two of the kill), `cwp recover-flight` turns it into the HDF5 record,
// and the next flight refuses to overwrite it before that.
TEST(Cli, FlyEndToEndRecordSurvivesKillNine) {
  // An untrained encoder and a policy learned on position data: what the drone
  // does does not matter here, only that frames are recorded until the kill.
  const fs::path enc = Fresh("kill_fly_encoder"), pol = Fresh("kill_fly_policy");
  EncoderOptions eo;
  eo.width_multiplier = 0.25;
  eo.latent_dim = 3;
  ImageEncoder(eo, 7).Save(enc);
  const RunResult learn =
      RunCwp("learn --data " + WriteCopterCsv("kill_fly", 0.3).string() + " --out " + pol.string() +
             " --iterations 1 --hidden 16 --policy-steps 50 --seed 2");
  ASSERT_EQ(learn.exit_code, 0) << learn.err;
  const fs::path target = Fresh("kill_fly_target.png");
  GrayImage im(64, 48);
  for (int v = 0; v < 48; ++v)
    for (int u = 0; u < 64; ++u) im.at(u, v) = static_cast<std::uint8_t>((u * 7 + v * 13) % 256);
  WritePngAtomic(target, im);
  const int base = 30000 + static_cast<int>(::getpid() % 9000) * 3;
  const fs::path tello_cfg = Fresh("kill_fly_tello.json"), emu_log = Fresh("kill_fly_emu.log"),
                 fly_log = Fresh("kill_fly.log"), flight_dir = Fresh("kill_fly"),
                 flight = flight_dir / "flight.h5";
  const fs::path journal = FlightJournalPath(flight);
  WriteFileAtomic(tello_cfg,
                  "{\"tello\": {\"link\": {\"drone_ip\": \"127.0.0.1\", "
                  "\"drone_command_port\": " +
                      std::to_string(base) +
                      ", \"local_ip\": \"127.0.0.1\", \"state_port\": " + std::to_string(base + 1) +
                      ", \"video_port\": " + std::to_string(base + 2) + "}}}");
  const pid_t emu = SpawnCwp({"tello-emulator", "--encoder", enc.string(), "--command-port",
                              std::to_string(base), "--state-port", std::to_string(base + 1),
                              "--video-port", std::to_string(base + 2), "--duration", "90"},
                             emu_log);
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const pid_t fly = SpawnCwp(
      {"fly", "--policy", pol.string(), "--encoder", enc.string(), "--target", target.string(),
       "--config", tello_cfg.string(), "--time-limit", "60", "--out", flight_dir.string()},
      fly_log);
  // Once frames are being journaled (about 30 frames of 64x48), kill at a
  // random moment of the next 1.5 s.
  int status = 0;
  bool flying = false;
  for (int waited = 0; waited < 60000 && !flying; waited += 10) {
    std::error_code ec;
    flying = fs::file_size(journal, ec) > 100000 && !ec;
    if (!flying && ::waitpid(fly, &status, WNOHANG) == fly) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::mt19937_64 rng(31);
  std::this_thread::sleep_for(
      std::chrono::duration<double>(std::uniform_real_distribution<double>(0.2, 1.5)(rng)));
  timespec killed_at{};
  ::clock_gettime(CLOCK_REALTIME, &killed_at);
  ::kill(fly, SIGKILL);
  ::waitpid(fly, &status, 0);
  ::kill(emu, SIGTERM);
  ::waitpid(emu, nullptr, 0);
  ASSERT_TRUE(flying) << ReadFile(fly_log) << "\nemulator: " << ReadFile(emu_log);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
      << "the flight ended before the kill: " << ReadFile(fly_log);
  EXPECT_FALSE(fs::exists(flight));
  // The journal was written up to the kill: nothing was held back in memory.
  struct stat st {};
  ASSERT_EQ(::stat(journal.c_str(), &st), 0);
  const double lag =
      (killed_at.tv_sec - st.st_mtim.tv_sec) + 1e-9 * (killed_at.tv_nsec - st.st_mtim.tv_nsec);
  EXPECT_LT(lag, 0.5) << "last journal write " << lag << " s before the kill";
  const FlightJournalContents c = ReadFlightJournal(journal);
  ASSERT_EQ(c.data.trajectories.size(), 1u);
  const long frames = c.data.num_frames();
  EXPECT_GT(frames, 20);
  EXPECT_FALSE(c.ended);
  // The next flight does not truncate the only copy of this one.
  const RunResult again =
      RunCwp("fly --policy " + pol.string() + " --encoder " + enc.string() + " --target " +
             target.string() + " --config " + tello_cfg.string() + " --out " + flight_dir.string());
  EXPECT_EQ(again.exit_code, 1);
  EXPECT_THAT(again.err, HasSubstr("the journal of an interrupted recording"));
  const RunResult rec = RunCwp("recover-flight " + flight.string());
  ASSERT_EQ(rec.exit_code, 0) << rec.err;
  EXPECT_FALSE(fs::exists(journal));
  const FlightDataset d = ReadFlightDataset(flight);
  ASSERT_EQ(d.trajectories.size(), 1u);
  const FlightTrajectory& tr = d.trajectories[0];
  EXPECT_EQ(tr.size(), frames);
  EXPECT_EQ(static_cast<long>(tr.images.size()), frames);
  const json events = json::parse(d.events_json);
  EXPECT_TRUE(events["recovered_from_journal"].get<bool>());
  // Every tick from the first frame to the kill: no gap in time, and the camera
  // frames in order (a tick may reuse the last frame).
  const auto col = std::find(d.extra_columns.begin(), d.extra_columns.end(), "frame_index");
  ASSERT_NE(col, d.extra_columns.end());
  const long fi = col - d.extra_columns.begin();
  double max_gap = 0;
  for (int i = 1; i < tr.size(); ++i) {
    max_gap = std::max(max_gap, tr.t(i) - tr.t(i - 1));
    EXPECT_GE(tr.extra(i, fi), tr.extra(i - 1, fi)) << "frame " << i;
  }
  EXPECT_LT(max_gap, 0.5);
  EXPECT_EQ(RunCwp("recover-flight " + flight.string()).exit_code, 1);  // exists: not replaced
  std::fprintf(stderr,
               "[fly kill test] %ld frames over %.2f s recovered; last journal write %.3f s before "
               "the kill; largest gap %.3f s\n",
               frames, tr.t(tr.size() - 1), lag, max_gap);
}

}  // namespace
}  // namespace cwp
