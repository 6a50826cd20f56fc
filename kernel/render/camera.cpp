#include "kernel/render/camera.h"

#include <cmath>
#include <sstream>

#include "kernel/util/error.h"

namespace sortlast {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

Camera Camera::look_at(Projection projection, const glm::dvec3& eye, const glm::dvec3& center,
                       const glm::dvec3& up, double fov_y_deg, double ortho_height_mm, int width,
                       int height) {
  if (width < 1 || height < 1)
    throw UserError(SourceLocation{"", 0, "image"},
                    "image size must be at least 1x1, got " + std::to_string(width) + "x" +
                        std::to_string(height));
  const glm::dvec3 view = center - eye;
  if (!(glm::length(view) > 0) || !std::isfinite(glm::length(view)))
    throw UserError(SourceLocation{"", 0, "camera"}, "eye and centre must differ and be finite");
  Camera c;
  c.projection_ = projection;
  c.width_ = width;
  c.height_ = height;
  c.eye_ = eye;
  c.forward_ = glm::normalize(view);
  glm::dvec3 right = glm::cross(c.forward_, up);
  if (!(glm::length(right) > 1e-12))
    throw UserError(SourceLocation{"", 0, "camera@up"}, "view-up is parallel to the view direction");
  c.right_ = glm::normalize(right);
  c.up_ = glm::cross(c.right_, c.forward_);
  const double aspect = double(width) / double(height);
  if (projection == Projection::Perspective) {
    if (!(fov_y_deg > 0 && fov_y_deg < 180))
      throw UserError(SourceLocation{"", 0, "camera@fov"},
                      "view angle must lie in (0, 180) degrees, got " + std::to_string(fov_y_deg));
    c.half_h_ = std::tan(fov_y_deg * kPi / 360.0);
  } else {
    if (!(ortho_height_mm > 0 && std::isfinite(ortho_height_mm)))
      throw UserError(SourceLocation{"", 0, "camera@height"},
                      "orthographic view height must be > 0 mm");
    c.half_h_ = ortho_height_mm / 2;
  }
  c.half_w_ = c.half_h_ * aspect;
  return c;
}

Camera Camera::orbit(Projection projection, const glm::dvec3& center, double azimuth_deg,
                     double elevation_deg, double distance_mm, double fov_y_deg,
                     double ortho_height_mm, int width, int height) {
  if (!(distance_mm > 0 && std::isfinite(distance_mm)))
    throw UserError(SourceLocation{"", 0, "camera@distance"}, "distance must be > 0 mm");
  if (!(std::abs(elevation_deg) < 90))
    throw UserError(SourceLocation{"", 0, "camera@elevation"},
                    "elevation must lie in (-90, 90) degrees");
  const double az = azimuth_deg * kPi / 180, el = elevation_deg * kPi / 180;
  const glm::dvec3 offset{-std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), std::sin(el)};
  return look_at(projection, center + distance_mm * offset, center, {0, 0, 1}, fov_y_deg,
                 ortho_height_mm, width, height);
}

Ray Camera::ray(int x, int y) const {
  // Continuous image-plane coordinates in [-1, 1], +v up.
  const double u = (2.0 * (x + 0.5) / width_ - 1.0) * half_w_;
  const double v = (1.0 - 2.0 * (y + 0.5) / height_) * half_h_;
  if (projection_ == Projection::Perspective)
    return {eye_, glm::normalize(forward_ + u * right_ + v * up_)};
  return {eye_ + u * right_ + v * up_, forward_};
}

bool Camera::project(const glm::dvec3& world, double& px, double& py) const {
  const glm::dvec3 d = world - eye_;
  const double z = glm::dot(d, forward_);
  double u = glm::dot(d, right_), v = glm::dot(d, up_);
  if (projection_ == Projection::Perspective) {
    if (!(z > 1e-9)) return false;
    u /= z;
    v /= z;
  }
  px = (u / half_w_ + 1.0) * 0.5 * width_;
  py = (1.0 - v / half_h_) * 0.5 * height_;
  return true;
}

Rect Camera::footprint(const std::array<double, 3>& lo, const std::array<double, 3>& hi) const {
  const Rect screen{0, 0, width_, height_};
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (int corner = 0; corner < 8; ++corner) {
    const glm::dvec3 p{corner & 1 ? hi[0] : lo[0], corner & 2 ? hi[1] : lo[1],
                       corner & 4 ? hi[2] : lo[2]};
    double px, py;
    if (!project(p, px, py)) return screen;
    x0 = std::min(x0, px);
    x1 = std::max(x1, px);
    y0 = std::min(y0, py);
    y1 = std::max(y1, py);
  }
  // Pixel x has its centre at x + 0.5; keep one pixel of margin for rounding.
  auto clampi = [](double v, int lo_, int hi_) {
    return int(std::max<double>(lo_, std::min<double>(hi_, v)));
  };
  Rect r{clampi(std::floor(x0 - 0.5), 0, width_), clampi(std::floor(y0 - 0.5), 0, height_),
         clampi(std::floor(x1 - 0.5) + 2, 0, width_), clampi(std::floor(y1 - 0.5) + 2, 0, height_)};
  return r.intersect(screen);
}

std::string Camera::to_string() const {
  std::ostringstream out;
  out << (projection_ == Projection::Perspective ? "perspective" : "orthographic") << " eye ("
      << eye_.x << ", " << eye_.y << ", " << eye_.z << ") forward (" << forward_.x << ", "
      << forward_.y << ", " << forward_.z << ") " << width_ << "x" << height_;
  return out.str();
}

Camera make_camera(const CameraSpec& spec, const VolumeInfo& info, int width, int height) {
  const std::array<double, 3> ext = info.extent_mm();
  const glm::dvec3 centre = spec.center ? glm::dvec3{(*spec.center)[0], (*spec.center)[1],
                                                     (*spec.center)[2]}
                                        : glm::dvec3{ext[0] / 2, ext[1] / 2, ext[2] / 2};
  const double radius =
      std::max(1e-6, 0.5 * std::sqrt(ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]));
  const double half_fov = spec.fov_deg * kPi / 360.0;
  const double ortho_h = spec.ortho_height_mm.value_or(2.2 * radius);
  if (spec.eye) {
    const auto& e = *spec.eye;
    return Camera::look_at(spec.projection, {e[0], e[1], e[2]}, centre,
                           {spec.up[0], spec.up[1], spec.up[2]}, spec.fov_deg, ortho_h, width,
                           height);
  }
  const double distance = spec.distance_mm.value_or(1.1 * radius / std::sin(half_fov));
  return Camera::orbit(spec.projection, centre, spec.azimuth_deg, spec.elevation_deg, distance,
                       spec.fov_deg, ortho_h, width, height);
}

}  // namespace sortlast
