#include "sim/target_calibration.h"

#include <cmath>
#include <cstdio>
#include <optional>
#include <pugixml.hpp>
#include <regex>

#include "kernel/data/dataset.h"
#include "kernel/render/camera.h"
#include "kernel/render/renderer.h"
#include "kernel/util/error.h"

namespace sortlast::sim {

SingleProcessorWork single_processor_work(const SceneSpec& scene, const CostModel& cost) {
  const std::unique_ptr<VolumeSource> source = open_dataset(scene.dataset);
  RendererOptions options = scene.renderer;
  options.params.step_mm = resolve_step_mm(scene, source->info());
  options.build_threads = std::max(1, scene.threads);
  const Renderer renderer(*source, scene.transfer_function, options);
  const Camera camera = make_camera(scene.camera, source->info(), scene.width, scene.height);
  SingleProcessorWork out;
  renderer.render(camera, 1, &out.work);
  out.ops = cost.render_ops(out.work);
  return out;
}

double paper_single_processor_ms(const std::string& platform_path) {
  pugi::xml_document doc;
  const pugi::xml_parse_result parsed = doc.load_file(platform_path.c_str());
  const SourceLocation where{platform_path, 0, "paper_single_processor_ms"};
  if (!parsed) throw UserError(where, std::string("cannot read the platform: ") + parsed.description());
  std::optional<double> ms;
  for (const pugi::xpath_node& n : doc.select_nodes("//prop[@id='paper_single_processor_ms']")) {
    const double v = n.node().attribute("value").as_double(-1);
    if (!(v > 0) || !std::isfinite(v))
      throw UserError(where, std::string("must be a positive number of ms, got '") +
                                 n.node().attribute("value").value() + "'");
    if (ms && *ms != v)
      throw UserError(where, "differs between hosts (" + std::to_string(*ms) + " and " +
                                 std::to_string(v) + ")");
    ms = v;
  }
  if (!ms)
    throw UserError(where, "the platform has no such property: it names no paper measurement "
                           "to calibrate against");
  return *ms;
}

std::string speed_attribute(double ops_per_s) {
  SL_CHECK(ops_per_s > 0 && std::isfinite(ops_per_s));
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6gGf", ops_per_s * 1e-9);
  return buf;
}

std::string with_speed(const std::string& text, const std::string& path, const std::string& speed,
                       const std::string& calibration) {
  // Only inside <host ...> and <cluster ...> start tags outside comments.
  static const std::regex speed_re(R"((<(?:host|cluster)\b[^>]*?\bspeed=")[^"]*("))");
  static const std::regex calibration_re(R"((<prop\s+id="calibration"\s+value=")[^"]*("))");
  // Comments are copied as they are; the rest is rewritten.
  std::string out;
  bool found = false;
  for (size_t at = 0; at < text.size();) {
    const size_t open = text.find("<!--", at);
    const std::string part = text.substr(at, open == std::string::npos ? std::string::npos
                                                                        : open - at);
    found = found || std::regex_search(part, speed_re);
    out += std::regex_replace(std::regex_replace(part, speed_re, "$01" + speed + "$2"),
                              calibration_re, "$01" + calibration + "$2");
    if (open == std::string::npos) break;
    const size_t close = text.find("-->", open);
    const size_t end = close == std::string::npos ? text.size() : close + 3;
    out += text.substr(open, end - open);
    at = end;
  }
  if (!found) throw UserError(SourceLocation{path, 0, "speed"}, "no host or cluster speed to set");
  return out;
}

}  // namespace sortlast::sim
