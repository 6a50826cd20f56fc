// `sortlast calibrate-target PLATFORM.xml ... [--scene S.xml] [--cost-model F.xml] [--check]`:
// sets each platform's host speed from its paper_single_processor_ms (sim/target_calibration.h)
// and the reference operations of the paper's single-node scene; --check only verifies that the
// files already say so (exit 2 naming the stale file otherwise).
#include <cmath>
#include <cstdio>
#include <memory>
#include <pugixml.hpp>
#include <string>
#include <vector>

#include "sim/cli/commands.h"
#include "kernel/util/error.h"
#include "kernel/scene/scene.h"
#include "kernel/util/atomic_file.h"
#include "kernel/util/xml.h"
#include "sim/cost_model.h"
#include "sim/target_calibration.h"

namespace sortlast::cli {

namespace {

struct CalibrateTargetOptions {
  std::vector<std::string> platforms;
  std::string scene = "experiments/scenes/paper-single-node.xml";
  std::string cost_model;
  bool check = false;
};

// The speed the file now gives its first host (as SimGrid would read it, in ops per second).
double current_speed(const std::string& path) {
  pugi::xml_document doc;
  doc.load_file(path.c_str());
  const pugi::xpath_node n = doc.select_node("//*[self::host or self::cluster][@speed]");
  if (!n) return 0;
  const std::string s = n.node().attribute("speed").value();
  const double v = std::strtod(s.c_str(), nullptr);
  return s.find("Gf") != std::string::npos ? v * 1e9 : s.find("Mf") != std::string::npos ? v * 1e6 : v;
}

void run(const CalibrateTargetOptions& o) {
  // Validate every platform before the scene and its (long) render.
  std::vector<double> paper_ms;
  for (const std::string& p : o.platforms) paper_ms.push_back(sim::paper_single_processor_ms(p));
  const SceneSpec scene = load_scene(o.scene);
  const sim::CostModel cost =
      o.cost_model.empty() ? sim::CostModel::defaults() : sim::CostModel::load(o.cost_model);
  std::printf("scene        %s (%dx%d), cost model %s\n", o.scene.c_str(), scene.width,
              scene.height, cost.source.c_str());
  const sim::SingleProcessorWork w = sim::single_processor_work(scene, cost);
  std::printf("work         %s\n", w.work.to_string().c_str());
  std::printf("reference    %.6g ops (= %.1f ms on one core of the calibration host)\n", w.ops,
              w.ops * 1e-6);
  bool stale = false;
  for (size_t i = 0; i < o.platforms.size(); ++i) {
    const std::string& path = o.platforms[i];
    const double speed = w.ops / (paper_ms[i] * 1e-3);
    const std::string attribute = sim::speed_attribute(speed);
    std::printf("%-40s paper %.0f ms on one processor -> speed %s", path.c_str(), paper_ms[i],
                attribute.c_str());
    if (o.check) {
      const double have = current_speed(path);
      const bool ok = std::abs(have - speed) <= 1e-5 * speed;
      std::printf(ok ? " (the file agrees)\n" : " (the file says %.6gGf: stale)\n", have * 1e-9);
      stale = stale || !ok;
      continue;
    }
    write_text_atomically(path, sim::with_speed(read_xml_text(path), path, attribute, "paper"),
                          "platform file");
    std::printf(" (written)\n");
  }
  if (stale)
    throw UserError("platform speeds do not match the cost model and kernel: run `sortlast "
                    "calibrate-target` on them again (experiments/README.md, \"Calibration\")");
}

}  // namespace

void add_calibrate_target_command(CLI::App& app) {
  auto opts = std::make_shared<CalibrateTargetOptions>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate-target",
      "Set platform host speeds from the paper's single-processor time (paper_single_processor_ms)");
  cmd->add_option("platforms", opts->platforms, "Platform files to calibrate (rewritten in place)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--scene", opts->scene,
                  "The single-node scene the paper timed (default "
                  "experiments/scenes/paper-single-node.xml)");
  cmd->add_option("--cost-model", opts->cost_model,
                  "Cost model file (default: the built-in calibration of this machine)");
  cmd->add_flag("--check", opts->check, "Only check that the files' speeds are current");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace sortlast::cli
