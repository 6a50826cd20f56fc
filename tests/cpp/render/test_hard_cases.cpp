// Hard cases of the kernel (docs/numerics.md, "Hard cases"), each with a bound a plausible bug
// would break: the camera inside the volume and on a brick face, rays grazing brick corners,
// degenerate volumes (1x1x1, 1xNx1, empty, fully opaque), data at the window's ends and of a
// huge float range, and odd image sizes. Where an exact answer exists the reference solver
// (kernel/verify/reference.h) or the one-brick render gives it.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>

#include "kernel/render/renderer.h"
#include "kernel/verify/reference.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;
using test::volume_of;

namespace {

void require_finite(const FloatImage& image) {
  for (const RgbT& p : image.pixels()) {
    REQUIRE(std::isfinite(p.r));
    REQUIRE(std::isfinite(p.g));
    REQUIRE(std::isfinite(p.b));
    REQUIRE(p.t >= 0.0f);
    REQUIRE(p.t <= 1.0f);
    // Premultiplied: a colour can exceed alpha only by the shading gain (at most 1.1 here).
    REQUIRE(p.r <= 1.1f * (1 - p.t) + 1e-5f);
  }
}

// Summed opacity: a comparison against an empty reference would prove nothing.
double coverage(const FloatImage& image) {
  double s = 0;
  for (const RgbT& p : image.pixels()) s += 1 - p.t;
  return s;
}

double rms(const FloatImage& a, const FloatImage& b) {
  double s = 0;
  for (size_t i = 0; i < a.pixels().size(); ++i) {
    const RgbT &p = a.pixels()[i], &q = b.pixels()[i];
    s += (p.r - q.r) * (p.r - q.r) + (p.t - q.t) * (p.t - q.t);
  }
  return std::sqrt(s / double(2 * a.pixels().size()));
}

// Renders with bricks of `brick` and with one brick; both must agree to float rounding.
void check_seamless(const Volume& vol, const TransferFunction& tf, const Camera& cam, int brick,
                    double step = 0.5) {
  const Renderer bricked(vol, tf, test::reference_options(step, brick));
  const Renderer whole(vol, tf, test::reference_options(step, 4096));
  const FloatImage a = bricked.render(cam, 2), b = whole.render(cam, 1);
  require_finite(a);
  CHECK(max_abs_difference(a, b) <= 1e-5);
}

}  // namespace

TEST_CASE("hard case: the camera inside the volume", "[hard]") {
  const auto vol = test::smooth_volume({40, 36, 32}, {1.0, 1.0, 1.0});
  const Camera cam = Camera::look_at(Projection::Perspective, {20.3, 17.1, 15.7}, {40, 30, 20},
                                     {0, 0, 1}, 60, 0, 48, 36);
  check_seamless(*vol, test::shells_tf(), cam, 8);
  // What lies behind the eye is not drawn: the reference (which starts at the eye) agrees.
  ReferenceOptions o;
  o.threads = 2;
  const FloatImage ref = render_reference(*vol, test::shells_tf(), cam, o);
  const Renderer r(*vol, test::shells_tf(), test::reference_options(0.25, 8));
  CHECK(coverage(ref) > 0.1 * double(ref.pixels().size()));
  CHECK(rms(r.render(cam, 2), ref) < 0.01);
}

TEST_CASE("hard case: the eye exactly on a brick face plane and rays grazing brick corners",
          "[hard][seams]") {
  const auto vol = test::smooth_volume({33, 33, 33}, {1.0, 1.0, 1.0});
  // Inside the volume, on the plane x = 16 between two bricks of 16, looking along it.
  check_seamless(*vol, test::shells_tf(),
                 Camera::look_at(Projection::Perspective, {16, 8, 16}, {16, 30, 16}, {0, 0, 1},
                                 50, 0, 40, 30),
                 16);
  // Orthographic rays along the diagonal through the corners where eight bricks meet.
  check_seamless(*vol, test::shells_tf(),
                 Camera::look_at(Projection::Orthographic, {-20, -20, -20}, {16, 16, 16},
                                 {0, 0, 1}, 0, 24, 41, 41),
                 8);
}

TEST_CASE("hard case: 1x1x1 and 1xNx1 volumes render without NaN", "[hard][degenerate]") {
  for (const Index3 dims : {Index3{1, 1, 1}, Index3{1, 17, 1}, Index3{1, 5, 9}}) {
    INFO(dims[0] << "x" << dims[1] << "x" << dims[2]);
    const auto vol = volume_of(dims, {1.0, 1.0, 1.0}, [](auto, int64_t y, auto) {
      return 0.3 + 0.02 * double(y);
    });
    const TransferFunction tf({{0.0, 1.0f, 0.5f, 0.2f, 0.5f}, {1.0, 1.0f, 0.5f, 0.2f, 0.5f}}, 1);
    for (const double azimuth : {0.0, 37.0, 90.0}) {
      CameraSpec spec;
      spec.azimuth_deg = azimuth;
      const Camera cam = make_camera(spec, vol->info(), 24, 18);
      const Renderer r(*vol, tf, test::reference_options(0.5, 8));
      const FloatImage image = r.render(cam, 1);
      require_finite(image);
      // A slab of zero thickness along x absorbs along its extent only: with the domain
      // [0, n-1] per axis a 1-voxel axis has no extent, so only its edges can be met.
      ReferenceOptions o;
      CHECK(max_abs_difference(image, render_reference(*vol, tf, cam, o)) < 0.05);
    }
  }
}

TEST_CASE("hard case: an empty volume costs nothing and draws nothing", "[hard][degenerate]") {
  const auto vol = volume_of({30, 30, 30}, {1.0, 1.0, 1.0}, [](auto...) { return 0.0; });
  const TransferFunction tf({{0.0, 1.0f, 1.0f, 1.0f, 0.0f}, {0.5, 1.0f, 1.0f, 1.0f, 0.0f},
                             {0.6, 1.0f, 1.0f, 1.0f, 0.8f}},
                            1);
  const Renderer r(*vol, tf, test::reference_options(0.5, 8));
  CHECK(r.volume().stats().kept == 0);  // every brick culled before any work
  WorkCounters w;
  const FloatImage image = r.render(make_camera(CameraSpec{}, vol->info(), 32, 24), 2, &w);
  CHECK(w.segments == 0);
  CHECK(w.rays_cast == 0);
  for (const RgbT& p : image.pixels()) {
    REQUIRE(p.t == 1.0f);
    REQUIRE(p.r == 0.0f);
  }
}

TEST_CASE("hard case: a fully opaque volume is opaque wherever a ray enters it",
          "[hard][degenerate]") {
  const auto vol = volume_of({20, 20, 20}, {1.0, 1.0, 1.0}, [](auto...) { return 0.7; });
  const TransferFunction tf({{0.0, 0.2f, 0.9f, 0.4f, 1.0f}, {1.0, 0.2f, 0.9f, 0.4f, 1.0f}}, 1);
  const Camera cam = test::orbit_camera(vol->info(), 20, 10, 40, 30);
  RendererOptions o = test::reference_options(0.5, 8);
  o.params.termination = Termination::Private;
  o.params.skip_opaque = true;
  const Renderer r(*vol, tf, o);
  WorkCounters w;
  const FloatImage image = r.render(cam, 2, &w);
  require_finite(image);
  const FloatImage ref = render_reference(*vol, tf, cam, ReferenceOptions{});
  int opaque = 0;
  for (size_t i = 0; i < image.pixels().size(); ++i)
    if (ref.pixels()[i].t < 1e-3f) {
      ++opaque;
      CHECK(image.pixels()[i].t == 0.0f);  // snapped to exactly opaque
    }
  CHECK(opaque > 100);
  CHECK(w.early_terminations > 0);
  // Terminated rays stop after a step or two: far fewer segments than the volume is deep.
  CHECK(double(w.segments) < 4.0 * double(w.rays_cast));
}

TEST_CASE("hard case: data at the window's ends and floats of a huge range", "[hard][range]") {
  // Half the voxels at the window's low end, half at its high end; the knots sit exactly there.
  const ValueWindow window{-1e30, 1e30};
  const auto vol = volume_of({24, 24, 24}, {1.0, 0.5, 2.0}, [](int64_t x, int64_t y, int64_t z) {
    return (x + y + z) % 2 ? 1e30 : -1e30;
  }, window);
  const TransferFunction tf({{-1e30, 1.0f, 0.0f, 0.0f, 0.2f}, {1e30, 0.0f, 0.0f, 1.0f, 0.4f}}, 1);
  CameraSpec spec;
  spec.azimuth_deg = 30;
  const Camera cam = make_camera(spec, vol->info(), 32, 24);
  const Renderer r(*vol, tf, test::reference_options(0.25, 8));
  const FloatImage image = r.render(cam, 2);
  require_finite(image);
  ReferenceOptions o;
  o.threads = 2;
  const FloatImage ref = render_reference(*vol, tf, cam, o);
  CHECK(coverage(ref) > 0.1 * double(ref.pixels().size()));
  CHECK(rms(image, ref) < 0.01);
}

TEST_CASE("hard case: images of 1x1 and 1023x767 pixels", "[hard][image]") {
  const auto vol = test::smooth_volume({24, 20, 18}, {1.0, 1.0, 1.0});
  CameraSpec spec;
  spec.azimuth_deg = 15;
  const Renderer r(*vol, test::shells_tf(), test::reference_options(0.5, 8));
  const Camera one = make_camera(spec, vol->info(), 1, 1);
  const FloatImage a = r.render(one, 2);
  require_finite(a);
  const ReferencePixel p = ReferenceSolver(*vol, test::shells_tf(), {}).pixel(one, 0, 0);
  CHECK(std::abs(double(a.pixels()[0].t) - p.t) < 0.02);
  const Camera odd = make_camera(spec, vol->info(), 1023, 767);
  const FloatImage b = r.render(odd, 3), c = r.render(odd, 1);
  require_finite(b);
  CHECK(max_abs_difference(b, c) == 0);  // thread counts: bit-identical at an odd size too
}

TEST_CASE("hard case: 16-bit data over its whole range", "[hard][range]") {
  // uint16 from 0 to 65535 in a radial ramp, window the full type range, and a tent 400 units
  // wide (0.6 % of the range): a thin shell that pre-integration must not miss.
  const Index3 dims{28, 24, 20};
  std::vector<std::byte> bytes;
  VolumeInfo info;
  info.dims = dims;
  info.spacing = {0.8, 0.8, 1.6};
  info.type = ScalarType::UInt16;
  info.value_min = 0;
  info.value_max = 65535;
  info.name = "u16";
  for (int64_t z = 0; z < dims[2]; ++z)
    for (int64_t y = 0; y < dims[1]; ++y)
      for (int64_t x = 0; x < dims[0]; ++x) {
        const double r = std::hypot(double(x) - 14, double(y) - 12, double(z) - 10) / 14;
        const auto v = uint16_t(std::clamp(65535.0 * (1 - r), 0.0, 65535.0));
        bytes.push_back(std::byte(v & 0xff));
        bytes.push_back(std::byte(v >> 8));
      }
  const ValueWindow window{0, 65535};
  const Volume vol(info, std::move(bytes), &window);
  const TransferFunction tf({{0, 0.2f, 0.2f, 0.9f, 0.0f}, {30000, 0.9f, 0.8f, 0.2f, 0.0f},
                             {30200, 0.9f, 0.8f, 0.2f, 0.6f}, {30400, 0.9f, 0.8f, 0.2f, 0.0f},
                             {65535, 0.9f, 0.8f, 0.2f, 0.0f}},
                            1);
  const Camera cam = test::orbit_camera(vol.info(), 40, 25, 40, 30);
  const Renderer r(vol, tf, test::reference_options(0.25, 8));
  const FloatImage image = r.render(cam, 2);
  require_finite(image);
  ReferenceOptions o;
  o.threads = 2;
  const FloatImage ref = render_reference(vol, tf, cam, o);
  CHECK(coverage(ref) > 5);  // the thin shell is seen
  // Well within what missing the shell altogether would cost (a shell 0.6 % of the range wide
  // at step 0.25: the kernel is off by about 12 % of that).
  FloatImage empty(cam.width(), cam.height());
  CHECK(rms(image, ref) < 0.2 * rms(empty, ref));
  check_seamless(vol, tf, cam, 8, 0.25);
}
