// The real head CT from Debian (invesalius-examples) through the whole kernel: loads with the
// documented geometry and renders a picture that is neither empty nor saturated.
#include <catch2/catch.hpp>

#include "kernel/data/dataset.h"
#include "kernel/render/renderer.h"
#include "kernel/scene/scene.h"

using namespace sortlast;

TEST_CASE("the Debian head CT renders: neither empty nor saturated", "[datasets][head-ct]") {
  const std::unique_ptr<VolumeSource> head = open_dataset(dataset_from_options("head-ct", {}));
  const VolumeInfo& info = head->info();
  REQUIRE(info.dims == Index3{256, 256, 108});
  RendererOptions o;
  o.params.step_mm = 0.5 * info.min_spacing();
  const Renderer r(*head, *transfer_function_preset("head-tents"), o);
  CameraSpec front;  // default orbit: eye on +y, the face side
  const Camera cam = make_camera(front, info, 128, 96);
  WorkCounters wc;
  const FloatImage image = r.render(cam, 2, &wc);
  const Image8 rgb = quantize_rgb(image);
  int64_t lit = 0, saturated = 0;
  for (size_t i = 0; i < rgb.data.size(); i += 3) {
    const int m = std::max({rgb.data[i], rgb.data[i + 1], rgb.data[i + 2]});
    lit += m > 8;
    saturated += m == 255;
  }
  const int64_t pixels = int64_t(rgb.width) * rgb.height;
  INFO("lit " << lit << ", saturated " << saturated << " of " << pixels);
  // The head covers about a quarter of this view; skin, soft tissue and bone are translucent.
  CHECK(lit > pixels / 10);
  CHECK(lit < pixels * 3 / 4);
  CHECK(saturated < pixels / 100);
  CHECK(wc.shaded_segments > 0);
  // The culled bricks are the air around the head: some, not all.
  const BrickStats s = r.volume().stats();
  CHECK(s.culled > 0);
  CHECK(s.kept > s.bricks / 4);
}
