// Compact gradients (render@gradient = int16 | octahedral16, brick.h): the codes' round-trip
// bounds (docs/numerics.md, "Compact gradients"), the bricks' bytes per voxel, images within the
// derived bound of float32 gradients with the same work counters and transmittance, streamed
// equal to resident, the scalar marcher chosen on purpose, and a bad value a located error.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <string>

#include "kernel/data/dataset.h"
#include "kernel/render/renderer.h"
#include "kernel/scene/scene.h"
#include "kernel/scene/scene_overrides.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;

namespace {


// Angle (radians) between two non-zero vectors, accurate for small angles.
double angle_between(const float a[3], const float b[3]) {
  const double ax = a[0], ay = a[1], az = a[2], bx = b[0], by = b[1], bz = b[2];
  const double cx = ay * bz - az * by, cy = az * bx - ax * bz, cz = ax * by - ay * bx;
  return std::atan2(std::sqrt(cx * cx + cy * cy + cz * cz), ax * bx + ay * by + az * bz);
}

// Directions that reach every face of the octahedron and its folds: random ones of every
// magnitude, the axes, the diagonals and points just off the fold lines.
std::vector<std::array<float, 3>> test_directions() {
  std::vector<std::array<float, 3>> out;
  std::mt19937 rng(7);
  std::normal_distribution<float> normal;
  std::uniform_real_distribution<float> log_scale(-6.0f, 3.0f);
  for (int i = 0; i < 40000; ++i) {
    const float s = std::pow(10.0f, log_scale(rng));
    out.push_back({s * normal(rng), s * normal(rng), s * normal(rng)});
  }
  for (float x : {-1.0f, 0.0f, 1.0f})
    for (float y : {-1.0f, 0.0f, 1.0f})
      for (float z : {-1.0f, -1e-7f, 0.0f, 1e-7f, 1.0f})
        if (x != 0.0f || y != 0.0f || z != 0.0f) out.push_back({x, y, z});
  return out;
}

}  // namespace

TEST_CASE("octahedral16 codes keep the direction within the derived angle", "[render][gradient]") {
  double worst = 0;
  for (const auto& g : test_directions()) {
    int16_t q[2];
    float n[3];
    encode_octahedral16(g.data(), q);
    REQUIRE(q[0] != kOctahedralZero);
    decode_octahedral16(q, n);
    INFO("g = " << g[0] << " " << g[1] << " " << g[2]);
    REQUIRE(std::abs(double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2] - 1.0) <
            1e-6);
    worst = std::max(worst, angle_between(g.data(), n));
  }
  // Float decoding adds a few 1e-8 rad to the quantisation bound.
  CHECK(worst <= kOctahedralMaxAngle + 1e-7);
  CHECK(worst > 0.3 * kOctahedralMaxAngle);  // the bound is not vacuous
  // A vanishing gradient (as shading tests it) is its own code and decodes to zero.
  for (float s : {0.0f, 1e-12f}) {
    const float g[3] = {s, -s, s};
    int16_t q[2];
    float n[3] = {1, 1, 1};
    encode_octahedral16(g, q);
    CHECK(q[0] == kOctahedralZero);
    decode_octahedral16(q, n);
    CHECK((n[0] == 0.0f && n[1] == 0.0f && n[2] == 0.0f));
  }
}

TEST_CASE("int16 codes keep every component within half a scale step", "[render][gradient]") {
  const auto dirs = test_directions();
  float largest = 0;
  for (const auto& g : dirs)
    for (float c : g) largest = std::max(largest, std::abs(c));
  const float scale = largest / 32767.0f;
  bool reached_max = false;
  for (const auto& g : dirs) {
    int16_t q[3];
    encode_int16(g.data(), scale, q);
    for (int a = 0; a < 3; ++a) {
      INFO("component " << g[a]);
      REQUIRE(std::abs(double(q[a]) * scale - g[a]) <= 0.5 * double(scale) * (1 + 1e-5));
      reached_max = reached_max || std::abs(q[a]) == 32767;
    }
  }
  CHECK(reached_max);
  int16_t q[3] = {1, 1, 1};
  const float g[3] = {1, -2, 3};
  encode_int16(g, 0.0f, q);  // a brick whose gradient vanishes everywhere
  CHECK((q[0] == 0 && q[1] == 0 && q[2] == 0));
}

namespace {

// experiments/scenes/supernova.xml's transfer function and view on a 32^3 field, 64x64 pixels.
struct GradientScene {
  SceneSpec scene = load_scene(std::string(SORTLAST_SOURCE_DIR) +
                               "/experiments/scenes/supernova.xml");
  std::unique_ptr<VolumeSource> source =
      open_dataset(dataset_from_options("supernova", {"size=32", "seed=5"}));
  Camera camera = make_camera(scene.camera, source->info(), 64, 64);

  Renderer renderer(GradientEncoding g, Interpolation i = Interpolation::Trilinear,
                    BrickStorage storage = BrickStorage::Resident,
                    MarcherChoice marcher = MarcherChoice::Auto) const {
    RendererOptions o;
    o.params.step_mm = 0.5 * source->info().min_spacing();
    o.params.interpolation = i;
    o.params.gradient = g;
    o.params.marcher = marcher;
    o.brick_size = 8;
    o.bricks = storage;
    return Renderer(*source, scene.transfer_function, o);
  }
};

struct Frame {
  FloatImage image;
  WorkCounters work;
};

Frame render(const Renderer& r, const Camera& camera) {
  Frame f;
  f.image = r.render(camera, 2, &f.work);
  return f;
}

using test::colour_error;
using test::same_transmittance;

}  // namespace

TEST_CASE("compact gradients: bytes per voxel, decoded bricks within the bounds",
          "[render][gradient]") {
  const GradientScene s;
  const Renderer exact = s.renderer(GradientEncoding::Float32);
  CHECK(estimate_brick_memory({32, 32, 32}, 8, 1, GradientEncoding::Int16)
            .bytes_per_stored_voxel == 11);
  CHECK(estimate_brick_memory({32, 32, 32}, 8, 1, GradientEncoding::Octahedral16)
            .bytes_per_stored_voxel == 9);
  for (GradientEncoding g : {GradientEncoding::Int16, GradientEncoding::Octahedral16}) {
    INFO(to_string(g));
    const Renderer r = s.renderer(g);
    const BrickStats st = r.volume().stats(), fs = exact.volume().stats();
    REQUIRE(st.kept == fs.kept);
    REQUIRE(st.kept > 10);
    CHECK(double(st.bytes) == double(fs.bytes) / 17.0 * brick_bytes_per_voxel(g));
    for (const Brick& b : r.volume().bricks()) {
      if (b.culled) continue;
      const Brick& f = exact.volume().brick(b.id);
      CHECK(b.bytes() == size_t(b.storage_voxels()) * size_t(brick_bytes_per_voxel(g)));
      REQUIRE(b.gradient() == nullptr);
      REQUIRE(std::memcmp(b.scalar(), f.scalar(), size_t(b.storage_voxels()) * 4) == 0);
      for (int64_t v = 0; v < b.storage_voxels(); ++v) {
        const float* want = f.gradient() + 3 * v;
        if (g == GradientEncoding::Int16) {
          for (int a = 0; a < 3; ++a)
            REQUIRE(std::abs(b.gradient_codes[size_t(3 * v + a)] * double(b.gradient_scale) -
                             want[a]) <= 0.5 * double(b.gradient_scale) * (1 + 1e-5));
        } else {
          float n[3];
          decode_octahedral16(b.gradient_codes.get() + 2 * v, n);
          if (n[0] == 0 && n[1] == 0 && n[2] == 0)
            REQUIRE(want[0] * want[0] + want[1] * want[1] + want[2] * want[2] <= 1e-20f);
          else
            REQUIRE(angle_between(want, n) <= kOctahedralMaxAngle + 1e-7);
        }
      }
    }
  }
}

// Shading changes colour only: C' = (ambient + diffuse c) C + specular c^p alpha with c = |n.l|,
// so a normal off by at most theta moves each composited channel by at most
// (diffuse + specular p) theta (the segments' weights T alpha sum to at most 1). Opacity, and so
// every work counter and the transmittance, cannot change.
TEST_CASE("compact gradients: images within the bound of float32, same work and transmittance",
          "[render][gradient]") {
  const GradientScene s;
  const ShadingParams sh;
  const double oct_bound = (sh.diffuse + sh.specular * sh.power) * kOctahedralMaxAngle + 1e-6;
  for (Interpolation i : {Interpolation::Nearest, Interpolation::Trilinear}) {
    // Every encoding by the scalar marcher: this compares the encodings, not the marchers
    // (whose images differ by float rounding: test_marchers.cpp).
    const Frame exact = render(
        s.renderer(GradientEncoding::Float32, i, BrickStorage::Resident, MarcherChoice::Scalar),
        s.camera);
    REQUIRE(exact.work.lit_segments > 1000);
    for (GradientEncoding g : {GradientEncoding::Int16, GradientEncoding::Octahedral16}) {
      INFO(to_string(i) << ", " << to_string(g));
      const Frame f =
          render(s.renderer(g, i, BrickStorage::Resident, MarcherChoice::Scalar), s.camera);
      CHECK(f.work == exact.work);
      CHECK(same_transmittance(f.image, exact.image));
      const double err = colour_error(f.image, exact.image);
      const int err8 = max_abs_difference(quantize_rgb(f.image), quantize_rgb(exact.image));
      UNSCOPED_INFO(to_string(i) << " " << to_string(g) << ": float " << err << ", 8-bit "
                                 << err8);
      CHECK(err > 0);  // the encoding is in use
      if (g == GradientEncoding::Octahedral16 && i == Interpolation::Nearest) {
        CHECK(err <= oct_bound);  // the derived bound: well below half an 8-bit step
        CHECK(err8 <= 1);
      } else if (g == GradientEncoding::Int16) {
        // No a-priori bound (a brick's weak gradients lose precision); measured 1.2e-4
        // (nearest) and 5.6e-6 (trilinear).
        CHECK(err <= 1e-3);
        CHECK(err8 <= 1);
      } else {
        // Trilinear octahedral weighs unit directions, not gradients: measured 0.061 (15/255)
        // here, so this only guards against worse.
        CHECK(err8 <= 16);
      }
    }
  }
}

namespace {

// A 24^3 volume of unit spacing whose voxel (x, y, z) holds f(x, y, z), windowed to [0, 1].
template <typename F>
std::unique_ptr<Volume> field_volume(const F& f) {
  const Index3 dims{24, 24, 24};
  std::vector<float> v;
  v.reserve(size_t(dims[0] * dims[1] * dims[2]));
  for (int64_t z = 0; z < dims[2]; ++z)
    for (int64_t y = 0; y < dims[1]; ++y)
      for (int64_t x = 0; x < dims[0]; ++x)
        v.push_back(float(f(double(x), double(y), double(z))));
  const ValueWindow window{0.0, 1.0};
  return Volume::from_floats(dims, {1, 1, 1}, std::move(v), &window);
}

}  // namespace

// A linear field has one gradient everywhere, so interpolating the corners' codes (int16) or
// directions (octahedral16) gives that gradient's code or direction: trilinear images are then
// within the derived bounds too, int16's angle being at most (sqrt(3)/2) / 32767 since no
// component exceeds |g|.
TEST_CASE("compact gradients on a linear field: both interpolations within the derived bounds",
          "[render][gradient]") {
  // Gradient (1, 0.6, -0.8) / 60 per mm.
  const auto volume = field_volume([](double x, double y, double z) {
    return 0.5 + (x + 0.6 * y - 0.8 * z - 9.0) / 60.0;
  });
  const Camera camera = test::orbit_camera(volume->info(), 35, 25, 48, 48);
  const ShadingParams sh;
  const double gain = sh.diffuse + sh.specular * sh.power;
  for (Interpolation i : {Interpolation::Nearest, Interpolation::Trilinear}) {
    auto frame = [&](GradientEncoding g) {
      RendererOptions o = test::renderer_options(0.5, 8, false);
      o.params.interpolation = i;
      o.params.gradient = g;
      o.params.marcher = MarcherChoice::Scalar;  // the encodings compared, not the marchers
      return render(Renderer(*volume, test::shells_tf(), o), camera);
    };
    const Frame exact = frame(GradientEncoding::Float32);
    REQUIRE(exact.work.lit_segments > 1000);
    for (auto [g, angle] : {std::pair{GradientEncoding::Int16, 0.8660254 / 32767.0},
                            std::pair{GradientEncoding::Octahedral16, kOctahedralMaxAngle}}) {
      INFO(to_string(i) << ", " << to_string(g));
      const Frame f = frame(g);
      CHECK(f.work == exact.work);
      CHECK(same_transmittance(f.image, exact.image));
      CHECK(colour_error(f.image, exact.image) <= gain * angle + 1e-6);
    }
  }
}

// A distance field (one shell of a sphere) has gradients of nearly one magnitude whose direction
// turns across every cell: interpolating unit directions is then nearly interpolating gradients,
// so a corner decoded from the wrong voxel shows, while the right ones stay near the bound.
TEST_CASE("compact gradients on a sphere: trilinear directions from the right corners",
          "[render][gradient]") {
  const auto volume = field_volume([](double x, double y, double z) {
    const double dx = x - 11.3, dy = y - 11.6, dz = z - 11.4;
    return 0.5 + (std::sqrt(dx * dx + dy * dy + dz * dz) - 7.0) / 40.0;
  });
  const Camera camera = test::orbit_camera(volume->info(), 35, 25, 48, 48);
  const TransferFunction shell({{0.45, 0.9f, 0.6f, 0.3f, 0.0f}, {0.5, 0.9f, 0.6f, 0.3f, 0.4f},
                                {0.55, 0.9f, 0.6f, 0.3f, 0.0f}},
                               1.0);
  auto frame = [&](GradientEncoding g) {
    RendererOptions o = test::renderer_options(0.5, 8, false);
    o.params.gradient = g;
    return render(Renderer(*volume, shell, o), camera);
  };
  const Frame exact = frame(GradientEncoding::Float32);
  REQUIRE(exact.work.lit_segments > 1000);
  const ShadingParams sh;
  const double gain = sh.diffuse + sh.specular * sh.power;
  for (auto [g, angle] : {std::pair{GradientEncoding::Int16, 0.8660254 / 32767.0},
                          std::pair{GradientEncoding::Octahedral16, kOctahedralMaxAngle}}) {
    INFO(to_string(g));
    // Measured 3.0e-6 (int16) and 1.8e-5 (octahedral16); the z corners swapped in the
    // octahedral decoding give 9.3e-3.
    CHECK(colour_error(frame(g).image, exact.image) <= gain * angle);
  }
}

TEST_CASE("compact gradients: streamed bricks render the resident image", "[render][gradient]") {
  const GradientScene s;
  for (GradientEncoding g : {GradientEncoding::Int16, GradientEncoding::Octahedral16}) {
    INFO(to_string(g));
    const Frame a = render(s.renderer(g), s.camera);
    const Frame b = render(s.renderer(g, Interpolation::Trilinear, BrickStorage::Streamed),
                           s.camera);
    CHECK(a.work == b.work);
    CHECK(std::memcmp(a.image.pixels().data(), b.image.pixels().data(),
                      a.image.pixels().size() * sizeof(RgbT)) == 0);
  }
}

TEST_CASE("render@gradient: parsed, a bad value a located error, the vector marcher refused",
          "[render][gradient][errors]") {
  const std::string head = "<scene><dataset generator=\"supernova\" size=\"8\"/>"
                           "<transfer_function preset=\"head-tents\"/>";
  auto parse = [&](const std::string& render) {
    const XmlDocument doc = XmlDocument::parse(head + render + "</scene>", "g.xml");
    return parse_scene_elements(doc.root("scene")).renderer.params.gradient;
  };
  CHECK(parse("") == GradientEncoding::Float32);
  CHECK(parse("<render gradient=\"int16\"/>") == GradientEncoding::Int16);
  CHECK(parse("<render gradient=\"octahedral16\"/>") == GradientEncoding::Octahedral16);
  CHECK_THROWS_WITH(parse("<render gradient=\"int8\"/>"),
                    Catch::Matchers::Contains("g.xml:1") &&
                        Catch::Matchers::Contains("render@gradient") &&
                        Catch::Matchers::Contains("'int8'"));
  // Both marchers read every encoding: the vector one is refused only for want of AVX-512.
  for (const char* g : {"int16", "octahedral16"}) {
    INFO(g);
    const std::string xml = std::string("<render gradient=\"") + g + "\" marcher=\"vector\"/>";
    if (vector_marcher_available())
      CHECK(to_string(parse(xml)) == g);
    else
      CHECK_THROWS_WITH(parse(xml), Catch::Matchers::Contains("render@marcher") &&
                                        Catch::Matchers::Contains("AVX-512"));
  }
  SceneSpec scene;
  SceneOverrides o;
  o.gradient = "octahedral";
  CHECK_THROWS_WITH(apply_scene_overrides(o, scene),
                    Catch::Matchers::Contains("--gradient") &&
                        Catch::Matchers::Contains("'octahedral'"));
  o.gradient = "octahedral16";
  apply_scene_overrides(o, scene);
  CHECK(scene.renderer.params.gradient == GradientEncoding::Octahedral16);
  // Auto marches compact gradients with the vector marcher where there is one: the same bits
  // as asking for that marcher.
  const GradientScene s;
  for (const GradientEncoding g : {GradientEncoding::Octahedral16, GradientEncoding::Int16}) {
    INFO(to_string(g));
    const bool vector = vector_marcher_available();
    const Frame chosen = render(
        s.renderer(g, Interpolation::Trilinear, BrickStorage::Resident,
                   vector ? MarcherChoice::Vector : MarcherChoice::Scalar),
        s.camera);
    const Frame automatic = render(s.renderer(g), s.camera);
    CHECK(chosen.work == automatic.work);
    CHECK(std::memcmp(chosen.image.pixels().data(), automatic.image.pixels().data(),
                      chosen.image.pixels().size() * sizeof(RgbT)) == 0);
  }
}
