// trimlab simulate: writes a simulated capture (CSV) and its ground truth (JSON).
#include <algorithm>
#include <cmath>
#include <string>

#include <gflags/gflags.h>

#include "command.h"
#include "common_flags.h"
#include "input.h"
#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/datasets/sim/simulator.h"

DEFINE_string(scenario, "", "scenario name (see the list below)");
DEFINE_string(truth, "", "also write the ground truth (parameters, true trim) as JSON to this path");
DEFINE_double(duration, 0.0,
              "capture length in seconds (not given: the scenario's default; not for the pose scenarios, "
              "whose length follows from their poses)");
DEFINE_double(rate, 0.0, "sample rate in Hz (0: the scenario's default; noise densities are kept)");

namespace trimlab::tools {
namespace {

std::string ScenarioList() {
  std::string list;
  for (const auto& name : sim::ScenarioNames()) list += (list.empty() ? "" : ", ") + name;
  return list;
}

int RunSimulate(const std::vector<std::string>& positional) {
  if (const Status a = NoPositionalArgs(positional); !a.ok()) return Report("simulate", a);
  if (FLAGS_scenario.empty()) {
    return Report("simulate", Status::InvalidInput("missing required option --scenario (one of: " +
                                                   ScenarioList() + ")"));
  }
  Status s = RequireFlag(FLAGS_output, "output");
  if (!s.ok()) return Report("simulate", s);
  sim::SimConfig config;
  s = sim::ScenarioConfig(FLAGS_scenario, FLAGS_seed, &config);
  if (!s.ok()) return Report("simulate", s);
  if (FLAGS_duration != 0.0 || !gflags::GetCommandLineFlagInfoOrDie("duration").is_default) {
    if (!(FLAGS_duration > 0.0) || !std::isfinite(FLAGS_duration)) {
      return Report("simulate", Status::InvalidInput("--duration must be a positive number of seconds"));
    }
    if (config.motion.kind == sim::MotionKind::kPoses) {
      return Report("simulate", Status::InvalidInput(
                                    "--duration does not apply to scenario '" + FLAGS_scenario +
                                    "': its length follows from its rest period and poses"));
    }
    config.motion.duration_s = FLAGS_duration;
    config.motion.initial_rest_s = std::min(config.motion.initial_rest_s, FLAGS_duration);
  }
  if (FLAGS_rate != 0.0) {
    if (!(FLAGS_rate > 0.0) || !std::isfinite(FLAGS_rate) || FLAGS_rate > 100000.0) {
      return Report("simulate", Status::InvalidInput("--rate must be in (0, 100000] Hz"));
    }
    config.motion.rate_hz = FLAGS_rate;
  }
  s = CheckOutput(FLAGS_output);
  if (s.ok() && !FLAGS_truth.empty()) s = CheckWritable(FLAGS_truth);
  if (!s.ok()) return Report("simulate", s);

  Capture capture;
  sim::SimTruth truth;
  s = sim::Simulate(config, &capture, &truth);
  if (!s.ok()) return Report("simulate", s);
  // Both files land together or neither does (with --output -, the truth file first).
  std::vector<OutputFile> files;
  if (FLAGS_output != "-") files.push_back({FLAGS_output, FormatCaptureCsv(capture)});
  if (!FLAGS_truth.empty()) files.push_back({FLAGS_truth, truth.ToJson().dump(2) + "\n"});
  if (!files.empty()) s = WriteFilesAtomically(files);
  if (s.ok() && FLAGS_output == "-") s = WriteOutput("-", FormatCaptureCsv(capture));
  if (!s.ok()) return Report("simulate", s);
  Info(capture.Summary());
  return kExitOk;
}

}  // namespace

TRIMLAB_REGISTER_COMMAND(
    simulate, "simulate", "write a simulated capture and its ground truth",
    "Usage: trimlab simulate --scenario NAME --seed N --output CAP.csv [--truth TRUTH.json]\n"
    "                        [--duration S] [--rate HZ]\n"
    "Simulates a device from known parameters (drawn from the seed) and writes the raw capture\n"
    "and, with --truth, the true parameters and trim (docs/simulator.md). The same scenario and\n"
    "seed always give the same files.\n"
    "Scenarios: " + ScenarioList(),
    "cmd_simulate.cc", {"output", "seed"}, &RunSimulate);

}  // namespace trimlab::tools
