// The cost model: pricing is the linear form the header promises, the XML form round-trips and
// rejects bad files with file:line, the NNLS solver recovers known coefficients (and respects
// x >= 0 where plain least squares would not), and a tiny calibration runs end to end. No test
// asserts on a measured time: timing on a shared machine decides nothing here.
#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "kernel/data/dataset.h"
#include "kernel/util/error.h"
#include "kernel/render/node_renderer.h"
#include "kernel/render/raycaster.h"
#include "kernel/render/renderer.h"
#include "kernel/scene/scene.h"
#include "tests/cpp/test_support.h"
#include "sim/calibration.h"
#include "sim/cost_model.h"
#include "sim/nnls.h"
#include "sim_test_support.h"

using namespace sortlast;
using namespace sortlast::sim;
using sortlast::sim::test::TempFile;
using Catch::Matchers::Contains;
using Catch::Matchers::StartsWith;
using Catch::Matchers::WithinRel;

namespace {

// Every coefficient different, so that a mixed-up field shows.
CostModel distinct_model() {
  CostModel m;
  m.per_brick = 1500.25;
  m.per_marched_brick = 6200.5;
  m.per_footprint_pixel = 3.5;
  m.per_ray = 21.75;
  m.per_segment = 4.125;
  m.per_empty_segment = 0.625;
  m.per_empty_leap = 7.25;
  m.per_lit_segment = 14.5;
  m.per_swept_cell = 0.3125;
  m.per_shaded_swept_cell = 1.125;
  m.per_shaded_segment = 9.0;
  m.per_visible_segment = 2.5;
  m.per_nearest_segment = 1.75;
  m.per_nearest_shaded_segment = 3.25;
  m.per_post_segment = 5.5;
  m.per_post_visible_segment = 0.875;
  m.per_pixel_blended = 1.375;
  m.per_composited_pixel = 1.1;
  m.per_quantized_pixel = 0.7;
  m.per_encoded_byte = 0.0625;
  m.per_lzo_compressed_byte = 1.9;
  m.per_lzo_decompressed_byte = 0.45;
  m.per_scanned_pixel = 0.3;
  m.per_span_pixel_applied = 0.85;
  m.per_brick_in_frame = 812.75;
  m.per_poll = 4321.125;
  m.source = "test model: <made up> & \"quoted\"";
  return m;
}

// A valid file, one coefficient per line from line 3 on (line 1: declaration, line 2: root).
std::string coefficient_line(const std::string& name, const std::string& value,
                             const std::string& per, const std::string& unit = "ns") {
  return "  <coefficient name=\"" + name + "\" value=\"" + value + "\" unit=\"" + unit +
         "\" per=\"" + per + "\"/>";
}

std::vector<std::string> valid_lines() {
  return {
      "<?xml version=\"1.0\"?>",
      "<cost_model source=\"hand-written\">",
      coefficient_line("per_brick", "1000", "brick"),
      coefficient_line("per_footprint_pixel", "3", "footprint pixel"),
      coefficient_line("per_ray", "20", "ray marched"),
      coefficient_line("per_segment", "4", "classified segment"),
      coefficient_line("per_empty_segment", "0.5", "empty segment"),
      coefficient_line("per_empty_leap", "6", "empty leap"),
      coefficient_line("per_shaded_segment", "9", "shaded segment"),
      coefficient_line("per_visible_segment", "2.5", "visible segment"),
      coefficient_line("per_lit_segment", "11", "lit segment"),
      coefficient_line("per_pixel_blended", "1.5", "blended pixel"),
      coefficient_line("per_composited_pixel", "1", "composited pixel"),
      coefficient_line("per_quantized_pixel", "0.7", "quantized pixel"),
      coefficient_line("per_encoded_byte", "0.06", "raw byte"),
      coefficient_line("per_lzo_compressed_byte", "1.9", "LZO input byte"),
      coefficient_line("per_lzo_decompressed_byte", "0.4", "LZO output byte"),
      coefficient_line("per_scanned_pixel", "0.3", "scanned pixel"),
      coefficient_line("per_span_pixel_applied", "0.8", "span pixel"),
      coefficient_line("per_marched_brick", "5000", "brick marched"),
      coefficient_line("per_brick_in_frame", "700", "brick rendered in a frame"),
      coefficient_line("per_poll", "3000", "wake-up"),
      "</cost_model>",
  };
}

std::string join(const std::vector<std::string>& lines) {
  std::string out;
  for (const std::string& l : lines) out += l + "\n";
  return out;
}

// Loads `lines` from a file; returns the UserError's message with the file's path replaced by
// "FILE" (fails if it loads).
std::string load_error(const std::vector<std::string>& lines) {
  TempFile file("cost.xml", join(lines));
  const std::string path = file.path().string();
  try {
    CostModel::load(path);
  } catch (const UserError& e) {
    std::string msg = e.what();
    if (msg.rfind(path, 0) == 0) msg = "FILE" + msg.substr(path.size());
    return msg;
  }
  FAIL("the file loaded");
  return {};
}

// A small procedural scene (a 48^3 supernova, 16-voxel bricks, 64x48 pixels) named `name`.
std::string tiny_scene_xml(const std::string& name) {
  return R"(<?xml version="1.0"?>
<scene name=")" + name + R"(">
  <dataset generator="supernova" size="48" seed="1"/>
  <transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" half_width="0.06"
                     opacity="0.15" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="64" height="48"/>
  <render step="0.5" brick_size="16" threads="1"/>
</scene>
)";
}

}  // namespace

TEST_CASE("work counters: bricks_marched counts the bricks with a ray marched, once each",
          "[cost][counters]") {
  TempFile file("tiny.xml", tiny_scene_xml("tiny"));
  const SceneSpec scene = load_scene(file.path().string());
  const std::unique_ptr<VolumeSource> source = open_dataset(scene.dataset);
  RendererOptions ro = scene.renderer;
  ro.params.step_mm = resolve_step_mm(scene, source->info());
  ro.params.skip_opaque = true;
  const Renderer renderer(*source, scene.transfer_function, ro);
  const Camera camera = make_camera(scene.camera, source->info(), scene.width, scene.height);
  const FrameContext ctx = renderer.context(camera);
  const FloatImage empty(scene.width, scene.height);
  FloatImage opaque(scene.width, scene.height);
  for (RgbT& p : opaque.pixels()) p = RgbT{0, 0, 0, 0};

  uint64_t with_rays = 0;
  for (const int64_t id : renderer.visible_order(camera)) {
    const Brick& brick = renderer.volume().brick(id);
    WorkCounters seen, hidden;
    render_brick(ctx, brick, &empty, seen);
    render_brick(ctx, brick, &opaque, hidden);
    INFO("brick " << id << ": " << seen.to_string());
    CHECK(seen.bricks_rendered == 1);
    CHECK(seen.bricks_marched == (seen.rays_cast > 0 ? 1u : 0u));
    with_rays += seen.bricks_marched;
    // Behind a fully opaque buffer every ray is skipped: rendered, never marched.
    CHECK(hidden.bricks_rendered == 1);
    CHECK(hidden.rays_cast == 0);
    CHECK(hidden.bricks_marched == 0);
    CHECK(hidden.rays_skipped_occluded == seen.rays_cast);

    // In bands of rows: counted by one band only, also when the top rows are occluded.
    FloatImage top_opaque = empty;
    const Rect r = brick_footprint(ctx, brick);
    for (int y = r.y0; y < std::min(r.y1, r.y0 + 5); ++y)
      for (int x = r.x0; x < r.x1; ++x) top_opaque.at(x, y) = RgbT{0, 0, 0, 0};
    for (const FloatImage* shared : {&empty, static_cast<const FloatImage*>(&top_opaque)}) {
      WorkCounters whole, banded;
      render_brick(ctx, brick, shared, whole);
      TileImage image = begin_brick(ctx, brick, banded);
      uint64_t bands = 0;
      for (int y = r.y0; y < r.y1; y += 3, ++bands)
        render_brick_rows(ctx, brick, shared, y, y + 3, image, banded);
      CHECK(sortlast::test::same_work_in_bands(banded, whole, bands));
    }
  }
  CHECK(with_rays > 2);
  // A frame's sum: its bricks with a ray marched (one thread, so the same rays as above).
  FloatImage shared = empty;
  const WorkCounters frame = render_node(ctx, renderer.visible_order(camera), shared, 1);
  CHECK(frame.bricks_marched == with_rays);
  CHECK(frame.bricks_marched <= frame.bricks_rendered);
}

TEST_CASE("cost model: render_ops is linear in the counters and matches a hand computation",
          "[cost]") {
  const CostModel m = distinct_model();
  WorkCounters a;
  a.bricks_rendered = 2;
  a.footprint_pixels = 1000;
  a.rays_cast = 600;
  a.rays_skipped_occluded = 300;  // priced within the footprint pixels: no coefficient
  a.segments = 20000;
  a.empty_segments = 50000;
  a.empty_leaps = 8000;
  a.visible_segments = 3000;
  a.lit_segments = 2500;
  a.cells_swept = 1200;
  a.shaded_cells_swept = 400;
  a.shaded_segments = 7000;
  a.early_terminations = 40;  // no coefficient either
  a.pixels_blended = 900;
  a.bricks_marched = 1;
  // Of the segments and shaded segments, nearest ones: priced by their own coefficients only.
  a.nearest_segments = 8000;
  a.nearest_shaded_segments = 2000;
  // Of the segments and visible segments, post-classified ones: likewise.
  a.post_segments = 4000;
  a.post_visible_segments = 1000;
  const double isolated = 2 * 1500.25 + 6200.5 + 1000 * 3.5 + 600 * 21.75 +
                          (20000 - 8000 - 4000) * 4.125 + 8000 * 1.75 + 4000 * 5.5 +
                          50000 * 0.625 + 8000 * 7.25 + (7000 - 2000) * 9.0 + 2000 * 3.25 +
                          (3000 - 1000) * 2.5 + 1000 * 0.875 + 2500 * 14.5 + 1200 * 0.3125 +
                          400 * 1.125 + 900 * 1.375;
  // A brick rendered on its own (a calibration row) has no in-frame cost.
  CHECK(isolated_ops(m, a) == isolated);  // exactly representable terms: no rounding
  // Every brick the simulator renders is inside a frame: 812.75 more per brick. per_poll is no
  // render cost.
  CHECK(m.render_ops(a) == isolated + 2 * 812.75);

  WorkCounters b;
  b.bricks_rendered = 1;
  b.rays_cast = 10;
  b.shaded_segments = 3;
  WorkCounters sum = a;
  sum += b;
  CHECK_THAT(m.render_ops(sum), WithinRel(m.render_ops(a) + m.render_ops(b), 1e-15));
  CHECK(m.render_ops(WorkCounters{}) == 0);

  // Each counter is priced by its own coefficient and nothing else.
  WorkCounters only_skipped;
  only_skipped.rays_skipped_occluded = 1000;
  only_skipped.early_terminations = 1000;
  CHECK(m.render_ops(only_skipped) == 0);
  WorkCounters one_segment;
  one_segment.segments = 1;
  CHECK(m.render_ops(one_segment) == m.per_segment);
  // A nearest segment costs per_nearest_segment, not per_segment; so does a shaded one.
  WorkCounters one_nearest = one_segment;
  one_nearest.nearest_segments = 1;
  CHECK(m.render_ops(one_nearest) == m.per_nearest_segment);
  WorkCounters one_shaded;
  one_shaded.shaded_segments = 1;
  CHECK(m.render_ops(one_shaded) == m.per_shaded_segment);
  one_shaded.nearest_shaded_segments = 1;
  CHECK(m.render_ops(one_shaded) == m.per_nearest_shaded_segment);
  // A post-classified segment costs per_post_segment, a visible one per_post_visible_segment.
  WorkCounters one_post = one_segment;
  one_post.post_segments = 1;
  CHECK(m.render_ops(one_post) == m.per_post_segment);
  WorkCounters one_visible;
  one_visible.visible_segments = 1;
  CHECK(m.render_ops(one_visible) == m.per_visible_segment);
  one_visible.post_visible_segments = 1;
  CHECK(m.render_ops(one_visible) == m.per_post_visible_segment);
  // Nearest and post-classified: both savings, each segment still priced once (a file without
  // either kind's coefficients gives per_segment back).
  WorkCounters one_nearest_post = one_nearest;
  one_nearest_post.post_segments = 1;
  CHECK(m.render_ops(one_nearest_post) ==
        m.per_nearest_segment + m.per_post_segment - m.per_segment);
  WorkCounters one_leap;
  one_leap.empty_leaps = 1;
  CHECK(m.render_ops(one_leap) == m.per_empty_leap);
  WorkCounters one_brick;
  one_brick.bricks_rendered = 1;
  CHECK(m.render_ops(one_brick) == m.per_brick + m.per_brick_in_frame);
  CHECK(isolated_ops(m, one_brick) == m.per_brick);
  one_brick.bricks_marched = 1;
  CHECK(isolated_ops(m, one_brick) == m.per_brick + m.per_marched_brick);
  CHECK(m.render_ops(one_brick) == m.per_brick + m.per_marched_brick + m.per_brick_in_frame);
  // A blend (a render actor charges it on its own) has no brick: no in-frame term.
  WorkCounters blend;
  blend.pixels_blended = 64;
  CHECK(m.render_ops(blend) == 64 * m.per_pixel_blended);
}

TEST_CASE("cost model: save and load round-trip every coefficient exactly", "[cost]") {
  const CostModel m = distinct_model();
  TempFile dir("placeholder", "");
  const std::string path = (dir.path().parent_path() / "sub" / "model.xml").string();
  m.save(path);  // creates the missing directory
  const CostModel back = CostModel::load(path);
  for (const std::string& name : coefficient_names()) {
    INFO(name);
    CHECK(*coefficient_field(back, name) == *coefficient_field(m, name));
  }
  // The loaded source names the file and keeps the saved text (escaped on the way out).
  CHECK_THAT(back.source, StartsWith(path + ": "));
  CHECK_THAT(back.source, Contains(m.source));
  // No temporary file left behind.
  size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.path().parent_path() / "sub")) {
    (void)entry;
    ++files;
  }
  CHECK(files == 1);

  // Saving over an existing file replaces it.
  CostModel other = m;
  other.per_ray = 0.1;
  other.save(path);
  CHECK(CostModel::load(path).per_ray == 0.1);

  // A hand-written file with clean numbers reads as written.
  TempFile hand("hand.xml", join(valid_lines()));
  const CostModel h = CostModel::load(hand.path().string());
  CHECK(h.per_segment == 4);
  CHECK(h.per_encoded_byte == 0.06);
  CHECK(h.per_marched_brick == 5000);
  CHECK(h.per_brick_in_frame == 700);
  CHECK(h.per_poll == 3000);
  CHECK_THAT(h.source, Contains("hand-written"));
  // A file older than the nearest coefficients prices nearest segments as trilinear ones.
  CHECK(h.per_nearest_segment == h.per_segment);
  CHECK(h.per_nearest_shaded_segment == h.per_shaded_segment);
  // And one older than the post coefficients prices post-classified ones as pre-integrated.
  CHECK(h.per_post_segment == h.per_segment);
  CHECK(h.per_post_visible_segment == h.per_visible_segment);
  // So that such a file prices a post-classified brick exactly as it did before the counters.
  WorkCounters post;
  post.bricks_rendered = post.bricks_marched = 1;
  post.rays_cast = 64;
  post.segments = post.post_segments = 1000;
  post.visible_segments = post.post_visible_segments = 300;
  post.shaded_segments = post.lit_segments = 300;
  WorkCounters as_before = post;
  as_before.post_segments = as_before.post_visible_segments = 0;
  CHECK(h.render_ops(post) == h.render_ops(as_before));
  // A file older than the cell counters has their terms at 0: it prices a brick as it did
  // before them.
  CHECK(h.per_swept_cell == 0);
  CHECK(h.per_shaded_swept_cell == 0);
  WorkCounters with_cells = as_before;
  with_cells.cells_swept = 700;
  with_cells.shaded_cells_swept = 250;
  CHECK(h.render_ops(with_cells) == h.render_ops(as_before));
  {
    std::vector<std::string> cell_lines = valid_lines();
    cell_lines.insert(cell_lines.end() - 1,
                      coefficient_line("per_swept_cell", "0.75", "brick cell swept"));
    cell_lines.insert(cell_lines.end() - 1,
                      coefficient_line("per_shaded_swept_cell", "2", "brick cell swept by shaded segments"));
    TempFile cells("with-cells.xml", join(cell_lines));
    const CostModel c = CostModel::load(cells.path().string());
    CHECK(c.per_swept_cell == 0.75);
    CHECK(c.per_shaded_swept_cell == 2);
    CHECK(c.render_ops(with_cells) == h.render_ops(as_before) + 700 * 0.75 + 250 * 2.0);
  }
  // One that gives them is read as written.
  std::vector<std::string> lines = valid_lines();
  lines.insert(lines.end() - 1,
               coefficient_line("per_nearest_segment", "1.5", "classified nearest segment"));
  lines.insert(lines.end() - 1,
               coefficient_line("per_nearest_shaded_segment", "2.5", "shaded nearest segment"));
  TempFile with("with-nearest.xml", join(lines));
  const CostModel n = CostModel::load(with.path().string());
  CHECK(n.per_nearest_segment == 1.5);
  CHECK(n.per_nearest_shaded_segment == 2.5);
  CHECK(n.per_segment == 4);
  CHECK(n.per_post_segment == 4);  // still the fallback
  lines.insert(lines.end() - 1, coefficient_line("per_post_segment", "0.5",
                                                 "classified post-classified segment"));
  lines.insert(lines.end() - 1, coefficient_line("per_post_visible_segment", "0.25",
                                                 "visible post-classified segment"));
  TempFile with_post("with-post.xml", join(lines));
  const CostModel p = CostModel::load(with_post.path().string());
  CHECK(p.per_post_segment == 0.5);
  CHECK(p.per_post_visible_segment == 0.25);
  CHECK(p.per_nearest_segment == 1.5);
  CHECK(p.per_visible_segment == h.per_visible_segment);
  // as_base_kinds is the model such an older file gives: the kinds' coefficients at their
  // fallbacks', the others as they were.
  const CostModel base = p.as_base_kinds();
  for (const std::string& name : coefficient_names()) {
    INFO(name);
    CHECK(*coefficient_field(base, name) == *coefficient_field(h, name));
  }
}

TEST_CASE("cost model: defaults are a complete calibration", "[cost]") {
  const CostModel d = CostModel::defaults();
  for (const std::string& name : coefficient_names()) {
    INFO(name);
    const double v = *coefficient_field(d, name);
    CHECK(std::isfinite(v));
    CHECK(v >= 0);
  }
  // The work that dominates a frame is never free.
  CHECK(d.per_segment > 0);
  CHECK(d.per_shaded_segment + d.per_segment > 0);
  CHECK(d.per_composited_pixel > 0);
  CHECK(d.per_lzo_compressed_byte > 0);
  CHECK(d.per_poll > 0);  // measured on this machine (a wake-up is never free)
  // That calibration did not tell nearest segments apart: priced as trilinear ones.
  CHECK(d.per_nearest_segment == d.per_segment);
  CHECK(d.per_nearest_shaded_segment == d.per_shaded_segment);
  // Nor post-classified ones: priced as pre-integrated ones.
  CHECK(d.per_post_segment == d.per_segment);
  CHECK(d.per_post_visible_segment == d.per_visible_segment);
  CHECK_THAT(d.source, StartsWith("defaults: "));
  // And they survive the file form.
  TempFile dir("placeholder", "");
  const std::string path = (dir.path().parent_path() / "defaults.xml").string();
  d.save(path);
  CHECK(CostModel::load(path).per_segment == d.per_segment);
}

TEST_CASE("cost model: bad files are UserErrors naming file:line and field", "[cost][errors]") {
  std::vector<std::string> lines = valid_lines();
  SECTION("a missing coefficient") {
    lines.erase(lines.begin() + 4);  // per_ray
    const std::string msg = load_error(lines);
    CHECK_THAT(msg, StartsWith("FILE:2: cost_model"));
    CHECK_THAT(msg, Contains("per_ray"));
  }
  SECTION("a negative coefficient") {
    lines[5] = coefficient_line("per_segment", "-4", "classified segment");
    const std::string msg = load_error(lines);
    CHECK_THAT(msg, StartsWith("FILE:6: coefficient@value"));
    CHECK_THAT(msg, Contains("per_segment") && Contains(">= 0"));
  }
  SECTION("a value that is not a finite number") {
    lines[5] = coefficient_line("per_segment", "inf", "classified segment");
    CHECK_THAT(load_error(lines), StartsWith("FILE:6: coefficient@value"));
  }
  SECTION("a wrong unit") {
    lines[4] = coefficient_line("per_ray", "0.02", "ray marched", "us");
    const std::string msg = load_error(lines);
    CHECK_THAT(msg, StartsWith("FILE:5: coefficient@unit"));
    CHECK_THAT(msg, Contains("\"ns\""));
  }
  SECTION("a missing unit") {
    lines[4] = "  <coefficient name=\"per_ray\" value=\"20\" per=\"ray marched\"/>";
    CHECK_THAT(load_error(lines), StartsWith("FILE:5: coefficient@unit"));
  }
  SECTION("a wrong denominator") {
    lines[4] = coefficient_line("per_ray", "20", "pixel");
    const std::string msg = load_error(lines);
    CHECK_THAT(msg, StartsWith("FILE:5: coefficient@per"));
    CHECK_THAT(msg, Contains("ray marched"));
  }
  SECTION("an unknown element") {
    lines.insert(lines.begin() + 7, "  <coeficient name=\"per_ray\" value=\"1\" unit=\"ns\"/>");
    const std::string msg = load_error(lines);
    CHECK_THAT(msg, StartsWith("FILE:8: coeficient"));
    CHECK_THAT(msg, Contains("unknown"));
  }
  SECTION("an unknown attribute") {
    lines[3] = "  <coefficient name=\"per_footprint_pixel\" value=\"3\" unit=\"ns\" "
               "per=\"footprint pixel\" note=\"x\"/>";
    CHECK_THAT(load_error(lines), StartsWith("FILE:4: coefficient@note"));
  }
  SECTION("an unknown coefficient") {
    lines.insert(lines.begin() + 3,
                 "  <coefficient name=\"per_voxel\" value=\"1\" unit=\"ns\" per=\"voxel\"/>");
    const std::string msg = load_error(lines);
    CHECK_THAT(msg, StartsWith("FILE:4: coefficient@name"));
    CHECK_THAT(msg, Contains("per_voxel") && Contains("per_brick"));
  }
  SECTION("a coefficient given twice") {
    lines.insert(lines.begin() + 10, lines[2]);
    const std::string msg = load_error(lines);
    CHECK_THAT(msg, StartsWith("FILE:11: coefficient@name"));
    CHECK_THAT(msg, Contains("twice") && Contains("line 3"));
  }
  SECTION("no source") {
    lines[1] = "<cost_model>";
    CHECK_THAT(load_error(lines), StartsWith("FILE:2: cost_model@source"));
  }
  SECTION("another root") {
    lines[1] = "<costs source=\"x\">";
    lines.back() = "</costs>";
    CHECK_THAT(load_error(lines), StartsWith("FILE:2: costs"));
  }
  SECTION("malformed XML") {
    lines[6] = "  <coefficient name=\"per_empty_segment\" value=\"0.5\"";
    CHECK_THAT(load_error(lines), StartsWith("FILE:"));
  }
  SECTION("a missing file") {
    TempFile dir("placeholder", "");
    const std::string missing = (dir.path().parent_path() / "nope.xml").string();
    CHECK_THROWS_WITH(CostModel::load(missing), StartsWith(missing));
  }
}

TEST_CASE("cost model NNLS: recovers known coefficients from noisy synthetic data",
          "[cost][nnls]") {
  // Brick-like rows: counters of very different magnitudes, correlated as in real bricks.
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 1);
  const std::vector<double> truth = {1800, 3.2, 25, 4.5, 0.8, 11, 1.6};
  std::vector<std::vector<double>> rows;
  std::vector<double> b;
  for (int i = 0; i < 4000; ++i) {
    const bool blend = i % 5 == 0;
    std::vector<double> a(7, 0.0);
    if (blend) {
      a[6] = std::floor(100 + 5000 * u(rng));
    } else {
      a[0] = 1;
      a[1] = std::floor(5000 * u(rng));
      a[2] = std::floor(a[1] * (0.2 + 0.7 * u(rng)));
      const double per_ray = 5 + 60 * u(rng);
      a[3] = std::floor(a[2] * per_ray);
      a[4] = std::floor(a[2] * 100 * u(rng) * (u(rng) < 0.5 ? 0 : 1));
      a[5] = std::floor(a[3] * u(rng) * (u(rng) < 0.5 ? 0 : 1));
    }
    double t = 0;
    for (size_t j = 0; j < 7; ++j) t += truth[j] * a[j];
    t *= 1 + 0.003 * noise(rng);  // 0.3 % multiplicative noise
    t += 50 * noise(rng);        // and timer jitter
    rows.push_back(a);
    b.push_back(t);
  }
  const NnlsFit fit = solve_nnls(rows, b);
  REQUIRE(fit.x.size() == 7);
  for (size_t j = 0; j < 7; ++j) {
    INFO("coefficient " << j << ": " << fit.x[j] << " vs " << truth[j]);
    CHECK(fit.x[j] >= 0);
    CHECK_THAT(fit.x[j], WithinRel(truth[j], 0.05));
    CHECK_FALSE(fit.at_bound[j]);
  }
  // With every coefficient positive the constraint is inactive: NNLS is plain least squares.
  const std::vector<double> ls = solve_least_squares(rows, b);
  for (size_t j = 0; j < 7; ++j) CHECK_THAT(fit.x[j], WithinRel(ls[j], 1e-9));
  CHECK(std::isfinite(fit.residual_norm));

  // Noise-free data are fitted exactly.
  std::vector<double> exact(rows.size());
  for (size_t r = 0; r < rows.size(); ++r)
    for (size_t j = 0; j < 7; ++j) exact[r] += truth[j] * rows[r][j];
  const NnlsFit clean = solve_nnls(rows, exact);
  for (size_t j = 0; j < 7; ++j) CHECK_THAT(clean.x[j], WithinRel(truth[j], 1e-9));
}

TEST_CASE("cost model NNLS: keeps coefficients >= 0 where least squares goes negative",
          "[cost][nnls]") {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> noise(0, 1);
  // The data want a negative second coefficient.
  const std::vector<double> truth = {5, -2, 3, 0.5};
  std::vector<std::vector<double>> rows;
  std::vector<double> b;
  for (int i = 0; i < 500; ++i) {
    std::vector<double> a = {1 + 10 * u(rng), 100 * u(rng), 1000 * u(rng), 0};
    a[3] = 0.5 * a[2] + 200 * u(rng);  // correlated with column 2
    double t = 0;
    for (size_t j = 0; j < 4; ++j) t += truth[j] * a[j];
    rows.push_back(a);
    b.push_back(t + 5 * noise(rng));
  }
  const std::vector<double> ls = solve_least_squares(rows, b);
  REQUIRE(ls[1] < 0);  // the unconstrained fit does go negative
  const NnlsFit fit = solve_nnls(rows, b);
  for (double x : fit.x) CHECK(x >= 0);
  CHECK(fit.x[1] == 0);
  CHECK(fit.at_bound[1]);

  // The optimum over x >= 0: the best feasible least-squares fit over all subsets of free
  // columns (the rest held at 0) is what NNLS must find.
  double best = std::numeric_limits<double>::infinity();
  for (unsigned mask = 1; mask < 16; ++mask) {
    std::vector<std::vector<double>> sub;
    for (const auto& row : rows) {
      std::vector<double> s;
      for (size_t j = 0; j < 4; ++j)
        if (mask & (1u << j)) s.push_back(row[j]);
      sub.push_back(s);
    }
    const std::vector<double> z = solve_least_squares(sub, b);
    bool feasible = true;
    for (double v : z) feasible = feasible && v >= 0;
    if (!feasible) continue;
    std::vector<double> x(4, 0.0);
    for (size_t j = 0, k = 0; j < 4; ++j)
      if (mask & (1u << j)) x[j] = z[k++];
    double sq = 0;
    for (size_t r = 0; r < rows.size(); ++r) {
      double d = -b[r];
      for (size_t j = 0; j < 4; ++j) d += rows[r][j] * x[j];
      sq += d * d;
    }
    best = std::min(best, std::sqrt(sq));
  }
  CHECK_THAT(fit.residual_norm, WithinRel(best, 1e-9));

  // A column of zeros (a counter a scene never produces) gets 0, not NaN.
  for (auto& row : rows) row.push_back(0);
  const NnlsFit with_zero = solve_nnls(rows, b);
  CHECK(with_zero.x[4] == 0);
  CHECK(with_zero.at_bound[4]);
  CHECK(std::isnan(solve_least_squares(rows, b)[4]));
}

namespace {

// Every measured row is finite, and the variants did what they are for.
void check_calibration_rows(const CalibrationResult& r) {
  CHECK(r.rows.size() > 16);
  bool skipped = false, blended = false, shaded_transparent = false, nearest = false,
       post = false;
  for (const CalibrationRow& row : r.rows) {
    // A nearest row is nearest throughout; and the nearest variants shade and do not.
    const WorkCounters& c = row.counters;
    if (c.nearest_segments > 0) {
      nearest = true;
      CHECK(c.nearest_segments == c.segments);
      CHECK(c.nearest_shaded_segments == c.shaded_segments);
    }
    // Likewise a post-classified row.
    if (c.post_segments > 0) {
      post = true;
      CHECK(c.nearest_segments == 0);  // no row of two kinds
      CHECK(c.post_segments == c.segments);
      CHECK(c.post_visible_segments == c.visible_segments);
    }
    shaded_transparent =
        shaded_transparent || row.counters.shaded_segments > row.counters.visible_segments;
    CHECK(std::isfinite(row.ns));
    CHECK(row.ns >= 0);
    skipped = skipped || row.counters.rays_skipped_occluded > 0;
    blended = blended || row.counters.pixels_blended > 0;
  }
  CHECK(skipped);  // the half-opaque buffer did skip rays
  CHECK(shaded_transparent);  // the shading-skip-off variants shade transparent segments too
  CHECK(blended);
  CHECK(nearest);
  CHECK(post);
  // The nearest and post stages of the fit had rows: least squares gave their coefficients
  // values.
  for (const char* name : {"per_nearest_segment", "per_nearest_shaded_segment",
                           "per_post_segment", "per_post_visible_segment"}) {
    INFO(name);
    CHECK(r.unconstrained[render_coefficient_index(name)] != 0);
  }
}

// Coefficients finite and non-negative; residuals computed from the fitted model, row by row.
void check_calibration_residuals(const CalibrationResult& r) {
  const CostModel& m = r.model;
  for (const std::string& name : coefficient_names()) {
    INFO(name);
    const double v = *coefficient_field(m, name);
    CHECK(std::isfinite(v));
    CHECK(v >= 0);
  }
  // The residuals are computed from the fitted model, row by row.
  CHECK(r.total.rows == r.rows.size());
  CHECK(r.total.measured_ns > 0);
  CHECK(std::isfinite(r.total.predicted_ns));
  CHECK(std::isfinite(r.total.relative_error()));
  CHECK(std::isfinite(r.brick_rms_ns));
  CHECK(r.brick_mean_ns > 0);
  double predicted = 0;
  for (const CalibrationRow& row : r.rows) predicted += isolated_ops(m, row.counters);
  CHECK_THAT(r.total.predicted_ns, WithinRel(predicted, 1e-12));
  size_t variant_rows = 0;
  for (const FitSummary& v : r.variants) variant_rows += v.rows;
  CHECK(variant_rows == r.rows.size());
  CHECK(r.scenes[0].rows == r.rows.size());
}

// The segment kind of a frame by its label ("", "nearest" or "post"), checked against its
// counters: every segment of the kind's frames is one of the kind, no other frame's.
std::string frame_kind(const FrameCheck& f) {
  const std::string kind = f.fit.label == "tiny-supernova (nearest)" ? "nearest"
                           : f.fit.label == "tiny-supernova (post)"  ? "post"
                                                                     : "";
  const WorkCounters& c = f.counters;
  CHECK(c.nearest_segments == (kind == "nearest" ? c.segments : 0));
  CHECK(c.nearest_shaded_segments == (kind == "nearest" ? c.shaded_segments : 0));
  CHECK(c.post_segments == (kind == "post" ? c.segments : 0));
  CHECK(c.post_visible_segments == (kind == "post" ? c.visible_segments : 0));
  return kind;
}

// The whole-frame check: the scene's frames at its own step on 1 and 2 threads, trilinear and
// pre-integrated, nearest, post-classified, priced by the fitted model (in-frame term included).
void check_whole_frame_check(const CalibrationResult& r) {
  const CostModel& m = r.model;
  REQUIRE(r.frames.size() == 6);
  for (const FrameCheck& frame : r.frames) {
    const size_t i = size_t(&frame - &r.frames[0]);
    CHECK(frame_kind(frame) == std::array<const char*, 3>{"", "nearest", "post"}[i / 2]);
    CHECK_THAT(frame.fit.label, StartsWith("tiny-supernova"));
    CHECK(frame.step == 0.5);
    CHECK(frame.fit.rows == 2);  // two repeats
    CHECK(frame.fit.measured_ns > 0);
    CHECK(frame.wall_ns > 0);
    CHECK(frame.counters.bricks_rendered > 0);
    CHECK(frame.counters.bricks_marched > 0);
    CHECK(frame.counters.pixels_blended > 0);
    CHECK_THAT(frame.fit.predicted_ns, WithinRel(m.render_ops(frame.counters), 1e-12));
    CHECK(std::isfinite(frame.fit.relative_error()));
  }
  CHECK(r.frames[0].threads == 1);
  CHECK(r.frames[1].threads == 2);
  CHECK(r.frames[2].threads == 1);
  CHECK(r.frames[3].threads == 2);
  CHECK(r.frames[4].threads == 1);
  CHECK(r.frames[5].threads == 2);
  // The post coefficients price the post frames, and only them: a model whose post-classified
  // segments cost a millisecond more prices the post frames higher, the others as before.
  CostModel dear = m;
  dear.per_post_segment += 1e6;
  dear.per_post_visible_segment += 1e6;
  for (const FrameCheck& frame : r.frames) {
    INFO(frame.fit.label << ", " << frame.threads << " threads");
    if (frame_kind(frame) == "post")
      CHECK(dear.render_ops(frame.counters) >
            m.render_ops(frame.counters) + 1e6 * double(frame.counters.segments));
    else
      CHECK(dear.render_ops(frame.counters) == m.render_ops(frame.counters));
  }
}

// The frame term, from the frames at the other step only.
void check_frame_term(const CalibrationResult& r) {
  const CostModel& m = r.model;
  // The frame term is fitted on the frames at the other step only, never the checked ones.
  REQUIRE(r.frame_rows.size() == 6);  // trilinear, nearest and post, 1 and 2 threads
  for (const FrameCheck& f : r.frame_rows) CHECK(f.step == 1.0);
  CHECK(r.frame_term.rows == 6);
  CHECK(r.frame_term.weight > 0);
  // per_brick_in_frame: the frames' time beyond the same bricks and blends timed alone (the
  // variant with the scene's own settings and an empty buffer), per brick, never negative.
  REQUIRE(r.frame_term.measured_rows == 2);
  double alone = 0, excess = 0, ab = 0, aa = 0;
  for (const CalibrationRow& row : r.rows)
    if (row.variant == 17) alone += row.ns;  // the second step's first variant
  CHECK_THAT(r.variants[17].label,
             StartsWith("tiny-supernova | step 1 |") && Contains("buffer empty") &&
                 !Contains("nearest") && !Contains("post"));
  for (const FrameCheck& f : r.frame_rows) {
    // The kinds' frames' bricks are not timed alone: they are in no frame term.
    if (!frame_kind(f).empty()) {
      CHECK(f.bricks_alone_ns == -1);
      continue;
    }
    CHECK_THAT(f.bricks_alone_ns, WithinRel(alone, 1e-12));
    const double e = f.fit.measured_ns - f.bricks_alone_ns;
    excess += e;
    ab += e * double(f.counters.bricks_rendered);
    aa += double(f.counters.bricks_rendered) * double(f.counters.bricks_rendered);
  }
  CHECK_THAT(r.frame_term.excess_ns, WithinRel(excess, 1e-9));
  CHECK_THAT(m.per_brick_in_frame, WithinRel(std::max(0.0, ab / aa), 1e-9));
}

// The held-out scene: its frames are checked, and nothing of it is in any fit.
void check_held_out(const CalibrationResult& r) {
  const CostModel& m = r.model;
  REQUIRE(r.held_out_frames.size() == 2);
  for (const FrameCheck& f : r.held_out_frames) {
    CHECK(f.fit.label == "tiny-held-out");
    CHECK(f.fit.measured_ns > 0);
    CHECK_THAT(f.fit.predicted_ns, WithinRel(m.render_ops(f.counters), 1e-12));
  }
  for (const FitSummary& v : r.variants) CHECK_THAT(v.label, !Contains("tiny-held-out"));
  for (const FrameCheck& f : r.frame_rows) CHECK_THAT(f.fit.label, StartsWith("tiny-supernova"));
  for (const FrameCheck& f : r.frames) CHECK_THAT(f.fit.label, StartsWith("tiny-supernova"));
}

// The communication thread's wake-ups and every coefficient's micro-benchmark ran on real work.
void check_micro_benchmarks(const CalibrationResult& r) {
  const CostModel& m = r.model;
  // The communication thread's wake-ups were timed.
  bool polled = false;
  for (const MicroBenchmark& mb : r.micro)
    if (mb.coefficient == "per_poll") {
      polled = true;
      CHECK(mb.units > 0);
      CHECK(m.per_poll == mb.ns_per_unit());
    }
  CHECK(polled);

  // Every coefficient micro-benchmark ran on real work.
  for (const char* name : {"per_composited_pixel", "per_quantized_pixel", "per_encoded_byte",
                           "per_lzo_compressed_byte", "per_lzo_decompressed_byte",
                           "per_scanned_pixel", "per_span_pixel_applied"}) {
    bool found = false;
    for (const MicroBenchmark& mb : r.micro)
      if (mb.coefficient == name) {
        found = true;
        CHECK(mb.units > 0);
        CHECK(std::isfinite(mb.ns_per_unit()));
      }
    INFO(name);
    CHECK(found);
  }
  CHECK(r.lzo_size_ratio > 0);
}

}  // namespace

TEST_CASE("cost model calibration: a tiny run gives finite non-negative coefficients and reports "
          "its residuals",
          "[cost][calibration]") {
  TempFile scene_file("tiny.xml", tiny_scene_xml("tiny-supernova"));
  TempFile held_file("held.xml", tiny_scene_xml("tiny-held-out"));
  CalibrationOptions options;
  options.scenes.push_back(load_scene(scene_file.path().string()));
  options.held_out.push_back(load_scene(held_file.path().string()));
  options.width = 64;
  options.height = 48;
  options.steps = {0.5, 1.0};
  options.repeats = 2;
  std::vector<std::string> progress;
  options.progress = [&](const std::string& line) { progress.push_back(line); };
  const CalibrationResult r = calibrate(options);
  // Every pass goes over every step before the next pass: both passes are reported before the
  // first step's rows (timed step by step, a step's passes all fell in the same few seconds).
  REQUIRE(progress.size() >= 4);
  CHECK_THAT(progress[0], StartsWith("pass 1 of 2 over every scene and step"));
  CHECK_THAT(progress[1], StartsWith("pass 2 of 2 over every scene and step"));
  CHECK_THAT(progress[2], StartsWith("tiny-supernova: step 0.5 ("));
  for (size_t i = 2; i < progress.size(); ++i) CHECK_THAT(progress[i], !StartsWith("pass "));
  // The second step renders on the first one's bricks (which cells are transparent does not
  // depend on the step).
  size_t shared = 0;
  for (const std::string& line : progress)
    shared += line.starts_with("tiny-supernova: step 1 (") &&
              line.ends_with(", on the bricks of step 0.5");
  CHECK(shared == 1);

  // 2 steps x (shading on/off x empty skip on/off x empty/half-opaque buffer, + shading every
  // segment for each empty skip setting, + fully opaque, + 3 nearest, + 3 post).
  CHECK(r.variants.size() == 34);
  size_t nearest_variants = 0, post_variants = 0;
  for (const FitSummary& v : r.variants) {
    nearest_variants += v.label.ends_with(" | nearest");
    post_variants += v.label.ends_with(" | post");
  }
  CHECK(nearest_variants == 6);
  CHECK(post_variants == 6);
  // The post variants part visible from classified segments: one skips empty space and one
  // does not (the scene's own settings skip it).
  size_t post_skipping = 0;
  for (const FitSummary& v : r.variants)
    post_skipping += v.label.ends_with(" | post") && Contains("empty skip on").match(v.label);
  CHECK(post_skipping == 4);  // own settings and shading off, per step
  REQUIRE(r.scenes.size() == 1);
  CHECK(r.scenes[0].label == "tiny-supernova");
  CHECK_FALSE(progress.empty());
  check_calibration_rows(r);
  check_calibration_residuals(r);
  check_whole_frame_check(r);
  check_frame_term(r);
  check_held_out(r);
  check_micro_benchmarks(r);
}

TEST_CASE("cost model calibration: a segment kind it does not time is priced as the base kind",
          "[cost][calibration]") {
  TempFile scene_file("tiny.xml", tiny_scene_xml("tiny-supernova"));
  CalibrationOptions options;
  options.scenes.push_back(load_scene(scene_file.path().string()));
  options.width = 64;
  options.height = 48;
  options.steps = {0.5, 1.0};
  options.repeats = 1;
  options.vary_interpolation = options.vary_classification = false;
  const CalibrationResult r = calibrate(options);
  for (const FitSummary& v : r.variants) {
    CHECK_THAT(v.label, !Contains("nearest") && !Contains("post"));
  }
  // As a file without their coefficients: at 0 their segments would be free.
  const CostModel& m = r.model;
  CHECK(m.per_nearest_segment == m.per_segment);
  CHECK(m.per_nearest_shaded_segment == m.per_shaded_segment);
  CHECK(m.per_post_segment == m.per_segment);
  CHECK(m.per_post_visible_segment == m.per_visible_segment);
  // These checks tell the fallback from coefficients left at 0 only where the base ones are not
  // 0: this tiny fit usually gives per_segment > 0 (so the two per-segment checks fail without
  // the fallback) and per_shaded_segment and per_visible_segment 0. Not a CHECK: the fit's
  // values are timings. as_base_kinds, which the fallback is, is checked exactly above.
  if (m.per_segment == 0) WARN("per_segment fitted at 0: the per-segment checks could not fail");
}

TEST_CASE("cost model calibration: a held-out scene may not also be a calibration scene",
          "[cost][calibration][errors]") {
  TempFile scene_file("tiny.xml", tiny_scene_xml("tiny-supernova"));
  CalibrationOptions options;
  options.scenes.push_back(load_scene(scene_file.path().string()));
  options.held_out.push_back(options.scenes.front());
  options.repeats = 1;
  CHECK_THROWS_WITH(calibrate(options),
                    Contains("tiny-supernova") && Contains("calibration scene and a held-out"));
}
