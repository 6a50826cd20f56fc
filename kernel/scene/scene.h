// Scene descriptions: the elements shared by `sortlast render` scene files and the simulator's
// experiment files (documented in experiments/README.md): <dataset>, <transfer_function>,
// <camera>, <image>, <render>, <shading>. Every value keeps its file:line for errors.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "kernel/data/dataset.h"
#include "kernel/render/camera.h"
#include "kernel/render/renderer.h"
#include "kernel/render/transfer_function.h"
#include "kernel/util/xml.h"

namespace sortlast {

enum class StepUnit { Voxel, Millimetre };

struct SceneSpec {
  DatasetSpec dataset;
  TransferFunction transfer_function;
  SourceLocation transfer_function_where;
  CameraSpec camera;
  int width = 1024, height = 768;
  RendererOptions renderer;
  double step = 0.5;  // in step_unit; resolved into renderer.params.step_mm by resolve_step()
  StepUnit step_unit = StepUnit::Voxel;
  int threads = 1;
  std::string name;
};

// Parse the scene elements that are children of `parent` (a <scene> or an experiment root).
// Required: <dataset>, <transfer_function>. Others have defaults.
SceneSpec parse_scene_elements(const XmlElement& parent);
// Loads a file whose root is <scene>; unknown elements/attributes are errors.
SceneSpec load_scene(const std::string& path);

TransferFunction parse_transfer_function(const XmlElement& e);
// Loads a file whose root is <transfer_function>.
TransferFunction load_transfer_function(const std::string& path);
// Built-in transfer functions by name ("head-tents": the peer-comparison tents over HU), or
// nullopt.
std::optional<TransferFunction> transfer_function_preset(const std::string& name);

// Refuses (UserError at `where`) an image whose float frame and node buffer (32 bytes per pixel
// in all) would not fit in the machine's memory.
void check_image_memory(int width, int height, const SourceLocation& where);

// Step in mm for the volume (a "voxel" is its smallest spacing).
double resolve_step_mm(const SceneSpec& scene, const VolumeInfo& info);

}  // namespace sortlast
