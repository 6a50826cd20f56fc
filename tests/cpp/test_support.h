// Shared helpers for the kernel tests: small analytic volumes and render set-ups.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <system_error>
#include <vector>

#include "kernel/render/camera.h"
#include "kernel/render/image.h"
#include "kernel/render/renderer.h"
#include "kernel/render/visibility.h"
#include "kernel/render/volume.h"

namespace sortlast::test {

// A fresh directory per test (process id and a counter in its name), removed afterwards, so tests
// never see each other's files, also when CTest runs them in parallel.
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "sortlast_test") {
    static std::atomic<int> counter{0};
    path_ = std::filesystem::temp_directory_path() /
            (prefix + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  std::string file(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// A volume of `dims` whose value at voxel (x, y, z) is f(x, y, z), window `w`.
template <typename F>
std::unique_ptr<Volume> volume_of(Index3 dims, std::array<double, 3> spacing, F f,
                                  ValueWindow w = {0.0, 1.0}) {
  std::vector<float> v;
  for (int64_t z = 0; z < dims[2]; ++z)
    for (int64_t y = 0; y < dims[1]; ++y)
      for (int64_t x = 0; x < dims[0]; ++x) v.push_back(float(f(x, y, z)));
  return Volume::from_floats(dims, spacing, std::move(v), &w);
}

// A smooth, non-trivial field in [0, 1]: sums of sines, with structure at several scales.
inline std::unique_ptr<Volume> smooth_volume(Index3 dims, std::array<double, 3> spacing) {
  std::vector<float> v(size_t(dims[0] * dims[1] * dims[2]));
  size_t i = 0;
  for (int64_t z = 0; z < dims[2]; ++z)
    for (int64_t y = 0; y < dims[1]; ++y)
      for (int64_t x = 0; x < dims[0]; ++x) {
        const double fx = double(x) / double(dims[0]), fy = double(y) / double(dims[1]),
                     fz = double(z) / double(dims[2]);
        const double r = std::sqrt((fx - 0.5) * (fx - 0.5) + (fy - 0.5) * (fy - 0.5) +
                                   (fz - 0.5) * (fz - 0.5));
        double s = 0.55 - 0.8 * r + 0.12 * std::sin(11 * fx + 3 * fz) * std::cos(9 * fy) +
                   0.05 * std::sin(31 * fz + 7 * fx);
        v[i++] = float(std::clamp(s, 0.0, 1.0));
      }
  const ValueWindow w{0.0, 1.0};
  return Volume::from_floats(dims, spacing, std::move(v), &w);
}

// Transparent below 0.30, rising to opacity 0.9 per mm at 0.45: a smooth volume's core goes
// opaque within a few samples, so pixels in front turn opaque and nodes behind can skip them.
inline TransferFunction dense_core_tf() {
  return TransferFunction({{0.30, 0.9f, 0.6f, 0.3f, 0.0f}, {0.45, 1.0f, 0.9f, 0.8f, 0.9f}}, 1.0);
}

// Two transparent shells and a denser core, over values in [0, 1].
inline TransferFunction shells_tf(float core_opacity = 0.6f) {
  return TransferFunction({{0.20, 0.2f, 0.4f, 1.0f, 0.0f},
                           {0.25, 0.2f, 0.4f, 1.0f, 0.10f},
                           {0.30, 0.2f, 0.4f, 1.0f, 0.0f},
                           {0.38, 0.9f, 0.5f, 0.2f, 0.0f},
                           {0.42, 0.9f, 0.5f, 0.2f, 0.25f},
                           {0.46, 0.9f, 0.5f, 0.2f, 0.0f},
                           {0.50, 1.0f, 1.0f, 0.9f, 0.0f},
                           {0.60, 1.0f, 1.0f, 0.9f, core_opacity}},
                          1.0);
}

// A camera orbiting the volume at an azimuth and elevation (degrees), for a width x height
// image.
inline Camera orbit_camera(const VolumeInfo& info, double azimuth_deg, double elevation_deg,
                           int width, int height) {
  CameraSpec spec;
  spec.azimuth_deg = azimuth_deg;
  spec.elevation_deg = elevation_deg;
  return make_camera(spec, info, width, height);
}

// The bricks of `layout` that a ray of `view` through `target` meets, one per sample (every
// 0.05 voxel for 400 voxels) inside the volume's domain [0, dims - 1), front to back: from the
// eye, or along the view direction from 200 voxels before `target` if orthographic.
inline std::vector<int64_t> bricks_along_ray(const BrickLayout& layout, const ViewSide& view,
                                             const glm::dvec3& target) {
  const glm::dvec3 origin = view.orthographic ? target - 200.0 * view.direction : view.eye;
  const glm::dvec3 dir = view.orthographic ? view.direction : glm::normalize(target - origin);
  const Index3& n = layout.dims();
  const int64_t b = layout.brick_size();
  std::vector<int64_t> ids;
  for (double t = 0; t < 400; t += 0.05) {
    const glm::dvec3 p = origin + t * dir;
    if (p.x < 0 || p.y < 0 || p.z < 0 || p.x >= double(n[0] - 1) || p.y >= double(n[1] - 1) ||
        p.z >= double(n[2] - 1))
      continue;
    ids.push_back(layout.id_of({int64_t(p.x) / b, int64_t(p.y) / b, int64_t(p.z) / b}));
  }
  return ids;
}

// Options at a step and brick size, with occlusion (the defaults: a ray stops once its pixel is
// opaque, and skips pixels already opaque) or without, where no ray stops early nor skips a
// pixel, so that bricked, per-node and composited images all equal the whole-volume render.
inline RendererOptions renderer_options(double step_mm, int brick_size, bool occlusion) {
  RendererOptions o;
  o.params.step_mm = step_mm;
  if (!occlusion) {
    o.params.termination = Termination::Off;
    o.params.skip_opaque = false;
  }
  o.brick_size = brick_size;
  return o;
}

// Without occlusion: the reference the kernel tests compare bricked and composited renders to.
inline RendererOptions reference_options(double step_mm, int brick_size) {
  return renderer_options(step_mm, brick_size, false);
}

// A smooth volume of `dims` (1 mm voxels) rendered under dense_core_tf, with occlusion or without
// (renderer_options): pixels in front go opaque, so that nodes behind can skip them.
struct DenseCoreRender {
  std::unique_ptr<Volume> volume;
  Renderer renderer;

  DenseCoreRender(Index3 dims, double step_mm, int brick_size, bool occlusion)
      : volume(smooth_volume(dims, {1, 1, 1})),
        renderer(*volume, dense_core_tf(), renderer_options(step_mm, brick_size, occlusion)) {}
};

// The work of a brick rendered in `bands` bands against the brick rendered whole: every counter
// equal, but the cells swept (WorkCounters::cells_swept), which each band rounds on its own
// (half a cell at most per band).
inline bool same_work_in_bands(WorkCounters banded, WorkCounters whole, uint64_t bands) {
  auto close = [&](uint64_t a, uint64_t b) { return (a > b ? a - b : b - a) <= (bands + 1) / 2; };
  const bool cells = close(banded.cells_swept, whole.cells_swept) &&
                     close(banded.shaded_cells_swept, whole.shaded_cells_swept);
  banded.cells_swept = whole.cells_swept = 0;
  banded.shaded_cells_swept = whole.shaded_cells_swept = 0;
  return cells && banded == whole;
}

// Largest difference of the colour channels of two images of one size (float, absolute).
inline double colour_error(const FloatImage& a, const FloatImage& b) {
  double worst = 0;
  for (size_t i = 0; i < a.pixels().size(); ++i) {
    const RgbT &p = a.pixels()[i], &q = b.pixels()[i];
    worst = std::max({worst, std::abs(double(p.r) - q.r), std::abs(double(p.g) - q.g),
                      std::abs(double(p.b) - q.b)});
  }
  return worst;
}

// Whether two images of one size have bit-identical transmittance in every pixel.
inline bool same_transmittance(const FloatImage& a, const FloatImage& b) {
  for (size_t i = 0; i < a.pixels().size(); ++i)
    if (std::memcmp(&a.pixels()[i].t, &b.pixels()[i].t, sizeof(float)) != 0) return false;
  return true;
}

}  // namespace sortlast::test
