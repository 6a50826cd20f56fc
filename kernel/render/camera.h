// Camera: perspective or orthographic, world coordinates in mm.
//
// Pixel (x, y) is sampled through its centre (x + 0.5, y + 0.5); row 0 is the top of the image.
// A ray's parameter t is the distance in mm from its origin along the unit direction: the eye for
// perspective, the image plane through the eye (perpendicular to the view) for orthographic. The
// sample lattice t_k = k * step is laid from that origin, so every brick and node samples the
// same points.
#pragma once

#include <array>
#include <string>

#include <glm/glm.hpp>

#include <optional>

#include "kernel/render/geometry.h"
#include "kernel/render/volume.h"
#include "kernel/util/error.h"

namespace sortlast {

enum class Projection { Perspective, Orthographic };

struct Ray {
  glm::dvec3 origin;     // mm
  glm::dvec3 direction;  // unit length
};

class Camera {
 public:
  // Look-at camera. fov_y_deg: full vertical view angle (perspective, (0, 180)); ortho_height_mm:
  // height of the view (orthographic, > 0). width, height >= 1.
  static Camera look_at(Projection projection, const glm::dvec3& eye, const glm::dvec3& center,
                        const glm::dvec3& up, double fov_y_deg, double ortho_height_mm, int width,
                        int height);
  // Orbit about `center`: azimuth 0 and elevation 0 put the eye on +y of the centre looking at it
  // with +z up; azimuth turns about +z (degrees, counter-clockwise seen from above), elevation
  // lifts towards +z (degrees, |elevation| < 90). distance in mm.
  static Camera orbit(Projection projection, const glm::dvec3& center, double azimuth_deg,
                      double elevation_deg, double distance_mm, double fov_y_deg,
                      double ortho_height_mm, int width, int height);

  Projection projection() const { return projection_; }
  int width() const { return width_; }
  int height() const { return height_; }
  const glm::dvec3& eye() const { return eye_; }
  const glm::dvec3& forward() const { return forward_; }

  Ray ray(int x, int y) const;
  // Projects a world point to continuous pixel coordinates (x right, y down). Returns false if the
  // point is not strictly in front of the eye plane (perspective only; orthographic always true).
  bool project(const glm::dvec3& world, double& px, double& py) const;
  // Pixels whose centre rays may meet the axis-aligned box [lo, hi] (mm), clipped to the image;
  // conservative (may include pixels whose rays miss). The whole image if the box reaches behind
  // the eye.
  Rect footprint(const std::array<double, 3>& lo, const std::array<double, 3>& hi) const;
  std::string to_string() const;

 private:
  Projection projection_ = Projection::Perspective;
  glm::dvec3 eye_{0}, forward_{0, 0, -1}, right_{1, 0, 0}, up_{0, 1, 0};
  double half_h_ = 1, half_w_ = 1;  // perspective: tangents of the half angles; ortho: mm
  int width_ = 1, height_ = 1;
};

// A camera before the volume is known (the orbit centre defaults to the volume's centre).
struct CameraSpec {
  Projection projection = Projection::Perspective;
  double fov_deg = 30.0;
  std::optional<double> ortho_height_mm;  // default: fits the volume
  // Look-at form, or orbit form (azimuth/elevation/distance about `center`).
  std::optional<std::array<double, 3>> eye;
  std::optional<std::array<double, 3>> center;  // default: volume centre
  std::array<double, 3> up{0, 0, 1};
  double azimuth_deg = 0.0, elevation_deg = 0.0;
  std::optional<double> distance_mm;  // default: the volume's bounding sphere fills the view
  SourceLocation where;
};

// Resolves a camera spec for a volume (defaults: orbit about the volume's centre at a distance
// where its bounding sphere fits the view).
Camera make_camera(const CameraSpec& spec, const VolumeInfo& info, int width, int height);

}  // namespace sortlast
