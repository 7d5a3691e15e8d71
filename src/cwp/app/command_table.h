#pragma once
// The commands that need libtorch, ViSP, HDF5 or libavcodec, as a table of functions
// exported by the command module (libcwp_commands.so, a CMake MODULE library).
//
// The program `cwp` links none of those libraries: it parses the arguments, runs
// the commands that need neither (lyapunov, tables) itself, and loads the module
// only for the others. Debian's libtorch and ViSP pull in about 300 shared
// libraries (OpenCV, Qt, VTK, GDAL, GStreamer, ...) whose loading costs about
// 1 s, so `cwp --version`, `--help`, a usage error, `lyapunov` and `tables` start
// without it (docs/architecture.md, "Startup").
//
// The table's functions never throw: the module catches every exception, prints
// "cwp: error: ..." and returns kExitBadInput, so no exception crosses the
// boundary between the program and the module.
#include <filesystem>
#include <iosfwd>
#include <string>

#include "cwp/app/lyapunov_command.h"
#include "cwp/flight/tello_commands.h"
#include "cwp/pipeline/commands.h"
#include "cwp/pipeline/encoder_commands.h"
#include "cwp/pipeline/run_command.h"
#include "cwp/pipeline/sim_commands.h"
#include "cwp/pipeline/system_commands.h"

namespace cwp {

/// Changes whenever CommandTable or a command struct changes shape; the program
/// refuses a module built with another value.
inline constexpr int kCommandTableAbi = 1;

struct CommandTable {
  int abi = 0;               ///< kCommandTableAbi of the module's build
  const char* version = "";  ///< kVersion of the module's build
  int (*learn)(const LearnCommand&) = nullptr;
  /// train-rl: the algorithm's published defaults, then the options given on the
  /// command line (actor_lr_given: --actor-lr was given, else the algorithm's).
  int (*train_rl)(const TrainRlCommand&, const std::string& algorithm,
                  bool actor_lr_given) = nullptr;
  int (*act)(const std::filesystem::path& policy_dir, std::istream& in,
             std::ostream& out) = nullptr;
  int (*example)(const ExampleCommand&) = nullptr;
  int (*log)(const LogCommand&) = nullptr;
  int (*compare)(const CompareCommand&) = nullptr;
  int (*config_reference)(std::ostream& out) = nullptr;
  int (*collect)(const CollectCommand&) = nullptr;
  int (*export_csv)(const std::filesystem::path& data, const std::filesystem::path& out) = nullptr;
  int (*contact_sheet)(const std::filesystem::path& data, const std::filesystem::path& out,
                       int trajectory, int frames) = nullptr;
  int (*evaluate)(const EvaluateCommand&) = nullptr;
  int (*train_encoder)(const TrainEncoderCommand&) = nullptr;
  int (*run)(const RunCommand&) = nullptr;
  int (*fly)(const FlyCommand&) = nullptr;
  int (*collect_real)(const CollectRealCommand&) = nullptr;
  int (*emulator)(const TelloEmulatorCommand&) = nullptr;
  int (*replay)(const ReplayCommand&) = nullptr;
  int (*recover_flight)(const RecoverFlightCommand&) = nullptr;
  int (*render)(const RenderCommand&) = nullptr;
  int (*encode_dataset)(const std::filesystem::path& data, const std::filesystem::path& encoder,
                        const std::filesystem::path& out, int stride, bool quiet) = nullptr;
};

/// The module's table: loads libcwp_commands.so on the first call, from the
/// program's directory (the build tree) or from LIBDIR/cwp beside it (an
/// installation). Throws cwp::Error naming the files tried and the loader's
/// message when neither loads, or when the module is of another build.
const CommandTable& Commands();

}  // namespace cwp

/// The one symbol the module exports (C linkage, so dlsym finds it by name).
extern "C" const cwp::CommandTable* cwp_command_table_v1();
