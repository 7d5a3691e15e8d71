// The command module (libcwp_commands.so): the table of command_table.h over the
// commands of this directory, each behind a guard that turns an exception into
// "cwp: error: ..." and kExitBadInput.
#include <exception>
#include <functional>
#include <stdexcept>

#include "cwp/app/command_table.h"
#include "cwp/app/config_reference.h"
#include "cwp/report/exit_codes.h"
#include "cwp/version.h"

namespace cwp {
namespace {

int Guard(const std::function<int()>& command) noexcept {
  try {
    return command();
  } catch (const std::exception& e) {
    return ReportError(e);
  } catch (...) {
    return ReportError(std::runtime_error("an unknown exception"));
  }
}

int TrainRlWithDefaults(const TrainRlCommand& command, const std::string& algorithm,
                        bool actor_lr_given) {
  TrainRlCommand c = command;
  const RlOptions& given = command.options;
  c.options = RlOptions::Defaults(ParseRlAlgorithm(algorithm));
  c.options.steps = given.steps;
  c.options.batch_size = given.batch_size;
  if (actor_lr_given) c.options.actor_learning_rate = given.actor_learning_rate;
  c.options.critic_learning_rate = given.critic_learning_rate;
  c.options.tau = given.tau;
  c.options.gamma = given.gamma;
  c.options.action_weight = given.action_weight;
  c.options.behaviour_clone_steps = given.behaviour_clone_steps;
  c.options.clip_targets = given.clip_targets;
  c.options.hidden = given.hidden;
  c.options.seed = given.seed;
  c.options.num_threads = given.num_threads;
  return RunTrainRlCommand(c);
}

CommandTable MakeTable() {
  CommandTable t;
  t.abi = kCommandTableAbi;
  t.version = kVersion;
  t.learn = [](const LearnCommand& c) { return Guard([&] { return RunLearnCommand(c); }); };
  t.train_rl = [](const TrainRlCommand& c, const std::string& algorithm, bool actor_lr_given) {
    return Guard([&] { return TrainRlWithDefaults(c, algorithm, actor_lr_given); });
  };
  t.act = [](const std::filesystem::path& dir, std::istream& in, std::ostream& out) {
    return Guard([&] { return RunActCommand(dir, in, out); });
  };
  t.example = [](const ExampleCommand& c) { return Guard([&] { return RunExampleCommand(c); }); };
  t.log = [](const LogCommand& c) { return Guard([&] { return RunLogCommand(c); }); };
  t.compare = [](const CompareCommand& c) { return Guard([&] { return RunCompareCommand(c); }); };
  t.config_reference = [](std::ostream& out) {
    return Guard([&] { return RunConfigReferenceCommand(out); });
  };
  t.collect = [](const CollectCommand& c) { return Guard([&] { return RunCollectCommand(c); }); };
  t.export_csv = [](const std::filesystem::path& data, const std::filesystem::path& out) {
    return Guard([&] { return RunExportCsvCommand(data, out); });
  };
  t.contact_sheet = [](const std::filesystem::path& data, const std::filesystem::path& out,
                       int trajectory, int frames) {
    return Guard([&] { return RunContactSheetCommand(data, out, trajectory, frames); });
  };
  t.evaluate = [](const EvaluateCommand& c) {
    return Guard([&] { return RunEvaluateCommand(c); });
  };
  t.train_encoder = [](const TrainEncoderCommand& c) {
    return Guard([&] { return RunTrainEncoderCommand(c); });
  };
  t.run = [](const RunCommand& c) { return Guard([&] { return RunPipelineCommand(c); }); };
  t.fly = [](const FlyCommand& c) { return Guard([&] { return RunFlyCommand(c); }); };
  t.collect_real = [](const CollectRealCommand& c) {
    return Guard([&] { return RunCollectRealCommand(c); });
  };
  t.emulator = [](const TelloEmulatorCommand& c) {
    return Guard([&] { return RunTelloEmulatorCommand(c); });
  };
  t.replay = [](const ReplayCommand& c) { return Guard([&] { return RunReplayCommand(c); }); };
  t.recover_flight = [](const RecoverFlightCommand& c) {
    return Guard([&] { return RunRecoverFlightCommand(c); });
  };
  t.render = [](const RenderCommand& c) { return Guard([&] { return RunRenderCommand(c); }); };
  t.encode_dataset = [](const std::filesystem::path& data, const std::filesystem::path& encoder,
                        const std::filesystem::path& out, int stride, bool quiet) {
    return Guard([&] { return RunEncodeDatasetCommand(data, encoder, out, stride, quiet); });
  };
  return t;
}

}  // namespace
}  // namespace cwp

extern "C" __attribute__((visibility("default"))) const cwp::CommandTable* cwp_command_table_v1() {
  static const cwp::CommandTable table = cwp::MakeTable();
  return &table;
}
