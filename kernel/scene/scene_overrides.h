// Changes to a loaded scene, named like the options of `sortlast render` (the CLI and the Python
// bindings both fill a SceneOverrides, so both accept the same values and report the same
// errors), and the step from a scene to a Renderer.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "kernel/render/renderer.h"
#include "kernel/scene/scene.h"

namespace sortlast {

// Every member is optional: empty strings and nullopt keep the scene's value. Units as in
// experiments/README.md (degrees, mm, voxels).
struct SceneOverrides {
  std::string origin = "<command line>";  // file part of error locations
  std::string dataset;                     // name, generator or file (dataset_from_options)
  std::vector<std::string> dataset_options;  // "key=value", needs `dataset`
  std::string transfer_function;           // preset name or transfer-function XML file
  std::string projection;                  // perspective, orthographic
  std::optional<double> azimuth, elevation, distance, fov;  // degrees, degrees, mm, degrees
  std::string size;                        // "WIDTHxHEIGHT", pixels
  std::optional<double> step;              // in step_unit, > 0
  std::string step_unit;                   // voxel, mm
  std::optional<int> brick_size, threads, table_size;
  std::string interpolation;               // trilinear, nearest
  std::string classification;              // preintegrated, post
  std::string termination;                 // off, private, combined
  std::string marcher;                     // auto, scalar, vector
  std::string bricks;                      // resident, streamed (render@bricks)
  std::string gradient;                    // float32, int16, octahedral16 (render@gradient)
  std::string lod;                         // off, transmittance (render@lod)
  std::optional<int> lod_factor, lod_levels;  // render@lod_factor, render@lod_levels
  std::string shading_skip, skip_opaque, shading, empty_skip;  // on, off
  std::string normalisation;               // auto, exact (shading@normalisation)
};

// Applies `o` to `scene`. A bad value is a UserError at origin with the option's name as field
// ("--step", "--size", ...). A new azimuth, elevation or distance turns a look-at camera into an
// orbit.
void apply_scene_overrides(const SceneOverrides& o, SceneSpec& scene);

// The renderer options of `scene` for a volume: the step resolved into mm, bricks built on
// scene.threads threads or every hardware thread, whichever is more.
RendererOptions scene_renderer_options(const SceneSpec& scene, const VolumeInfo& info);

}  // namespace sortlast
