#include "kernel/cluster/direct_send.h"

#include <algorithm>
#include <cstring>

#include "kernel/render/compositing.h"
#include "kernel/render/visibility.h"
#include "kernel/util/error.h"

namespace sortlast {

std::vector<Rect> screen_tiles(int width, int height, int nodes) {
  SL_CHECK_GE(nodes, 1);
  std::vector<Rect> tiles(static_cast<size_t>(nodes));
  for (int i = 0; i < nodes; ++i) {
    const int y0 = int(int64_t(i) * height / nodes);
    const int y1 = int(int64_t(i + 1) * height / nodes);
    tiles[size_t(i)] = Rect{0, y0, width, y1};
  }
  return tiles;
}

Rect node_bounding_rect(const Decomposition& decomposition, int node, const Camera& camera,
                        const std::array<double, 3>& spacing) {
  std::array<double, 3> lo, hi;
  decomposition.region_domain_mm(node, spacing, lo, hi);
  return camera.footprint(lo, hi).intersect(Rect{0, 0, camera.width(), camera.height()});
}

std::vector<Rect> bounding_behind(const DirectSendPlan& plan, int node) {
  const Rect& own = plan.bounding[size_t(node)];
  std::vector<Rect> behind;
  for (size_t r = size_t(plan.rank[size_t(node)]) + 1; r < plan.order.size(); ++r) {
    const Rect& b = plan.bounding[size_t(plan.order[r])];
    if (b.overlaps(own)) behind.push_back(b);
  }
  return behind;
}

DirectSendPlan make_direct_send_plan(const Decomposition& decomposition, const Camera& camera,
                                     const std::array<double, 3>& spacing, float opaque_t) {
  DirectSendPlan plan;
  const int n = decomposition.node_count();
  plan.width = camera.width();
  plan.height = camera.height();
  plan.tiles = screen_tiles(plan.width, plan.height, n);
  plan.bounding.resize(size_t(n));
  for (int node = 0; node < n; ++node)
    plan.bounding[size_t(node)] = node_bounding_rect(decomposition, node, camera, spacing);
  const ViewSide view = ViewSide::of(camera, spacing);
  plan.order = decomposition.node_visibility_order(view);
  plan.rank.assign(size_t(n), -1);
  for (int i = 0; i < n; ++i) plan.rank[size_t(plan.order[size_t(i)])] = i;
  plan.opaque_t = opaque_t;
  return plan;
}

std::vector<FragmentTarget> fragment_targets(const Rect& bounding, const std::vector<Rect>& tiles) {
  std::vector<FragmentTarget> out;
  for (size_t owner = 0; owner < tiles.size(); ++owner) {
    const Rect r = bounding.intersect(tiles[owner]);
    if (!r.empty()) out.push_back({int(owner), r});
  }
  return out;
}

Fragment extract_fragment(const TileImage& shared, int sender, int rank, const Rect& rect) {
  SL_CHECK(shared.rect().intersect(rect) == rect);
  Fragment f;
  f.sender = sender;
  f.rank = rank;
  f.image = TileImage(rect);
  if (rect.empty()) return f;
  for (int y = rect.y0; y < rect.y1; ++y)
    std::memcpy(f.image.row(y), &shared.at(rect.x0, y), size_t(rect.width()) * sizeof(RgbT));
  return f;
}

std::vector<OutgoingFragment> fragments_for_node(const DirectSendPlan& plan, int node,
                                                 const TileImage& shared) {
  // The whole frame, or any tile holding the node's bounding rectangle.
  SL_CHECK(shared.rect().intersect(plan.bounding[size_t(node)]) == plan.bounding[size_t(node)]);
  std::vector<OutgoingFragment> out;
  for (const FragmentTarget& t : fragment_targets(plan.bounding[size_t(node)], plan.tiles))
    out.push_back({t.owner, extract_fragment(shared, node, plan.rank[size_t(node)], t.rect)});
  return out;
}

TileCompositor::TileCompositor(const DirectSendPlan& plan, int owner)
    : owner_(owner),
      opaque_t_(plan.opaque_t),
      image_(plan.tiles[size_t(owner)]),
      node_count_(plan.node_count()) {
  // TileImage starts as RgbT{}: colour 0, T = 1, the empty tile.
  for (int node : plan.order) {
    const Rect r = plan.bounding[size_t(node)].intersect(image_.rect());
    if (r.empty()) continue;
    position_of_sender_.emplace_back(node, int(senders_.size()));
    senders_.push_back(node);
    expected_rects_.push_back(r);
    sender_ranks_.push_back(plan.rank[size_t(node)]);
  }
  std::sort(position_of_sender_.begin(), position_of_sender_.end());
  pending_.resize(senders_.size());
}

TileCompositor::Pending& TileCompositor::arrive(int sender, int rank, const Rect& rect) {
  SL_CHECK(sender >= 0 && sender < node_count_);
  const auto at = std::lower_bound(position_of_sender_.begin(), position_of_sender_.end(),
                                   std::pair{sender, -1});
  // Otherwise this node's bounding rect misses the tile.
  SL_CHECK(at != position_of_sender_.end() && at->first == sender);
  const int position = at->second;
  SL_CHECK_EQ(rank, sender_ranks_[size_t(position)]);
  SL_CHECK(rect == expected_rects_[size_t(position)]);
  Pending& p = pending_[size_t(position)];
  SL_CHECK(size_t(position) >= next_ && !p.arrived);  // duplicate
  p.arrived = true;
  p.rect = rect;
  ++received_;
  return p;
}

int64_t TileCompositor::blend_ready() {
  int64_t pixels = 0;
  while (next_ < pending_.size() && pending_[next_].arrived) {
    Pending& p = pending_[next_];
    pixels += p.bytes.empty()
                  ? composite_under(image_, p.image, opaque_t_)
                  : composite_under(image_, p.rect, p.bytes.data() + kFragmentHeaderBytes,
                                    opaque_t_);
    p.image = TileImage();
    p.bytes = {};
    ++next_;
  }
  pixels_composited_ += pixels;
  return pixels;
}

int64_t TileCompositor::add(Fragment fragment) {
  Pending& p = arrive(fragment.sender, fragment.rank, fragment.image.rect());
  p.image = std::move(fragment.image);
  return blend_ready();
}

int64_t TileCompositor::add_encoded(std::vector<std::byte> bytes) {
  const FragmentHeader h = read_fragment_header(bytes);
  if (!h.raw_float() || h.rect.empty()) return add(decode_fragment(bytes));
  Pending& p = arrive(h.sender, h.rank, h.rect);
  p.bytes = std::move(bytes);
  return blend_ready();
}

RgbTile TileCompositor::quantized() const {
  SL_CHECK(complete());
  return quantize_tile(owner_, image_);
}

FrameAssembler::FrameAssembler(const DirectSendPlan& plan)
    : tiles_(plan.tiles), have_(plan.tiles.size(), 0) {
  for (const Rect& t : tiles_) expected_ += t.empty() ? 0 : 1;
  image_.width = plan.width;
  image_.height = plan.height;
  image_.channels = 3;
  image_.data.assign(size_t(plan.width) * size_t(plan.height) * 3, 0);
}

void FrameAssembler::add(const RgbTile& tile) {
  add(RgbTileView{tile.owner, tile.rect, tile.rgb});
}

void FrameAssembler::add(const RgbTileView& tile) {
  SL_CHECK(tile.owner >= 0 && tile.owner < int(tiles_.size()));
  SL_CHECK(tile.rect == tiles_[size_t(tile.owner)] && !tile.rect.empty());
  SL_CHECK(!have_[size_t(tile.owner)]);
  SL_CHECK_EQ(tile.rgb.size(), size_t(tile.rect.area()) * 3);
  have_[size_t(tile.owner)] = 1;
  ++received_;
  const size_t row_bytes = size_t(tile.rect.width()) * 3;
  for (int y = tile.rect.y0; y < tile.rect.y1; ++y)
    std::memcpy(&image_.data[(size_t(y) * size_t(image_.width) + size_t(tile.rect.x0)) * 3],
                &tile.rgb[size_t(y - tile.rect.y0) * row_bytes], row_bytes);
}

const Image8& FrameAssembler::image() const {
  SL_CHECK(complete());
  return image_;
}

DirectSendCounters& DirectSendCounters::operator+=(const DirectSendCounters& o) {
  fragments_sent += o.fragments_sent;
  fragment_pixels_sent += o.fragment_pixels_sent;
  fragment_raw_bytes_sent += o.fragment_raw_bytes_sent;
  fragment_bytes_sent += o.fragment_bytes_sent;
  fragments_received += o.fragments_received;
  fragment_bytes_received += o.fragment_bytes_received;
  pixels_composited += o.pixels_composited;
  tiles_sent += o.tiles_sent;
  tile_bytes_sent += o.tile_bytes_sent;
  tiles_received += o.tiles_received;
  tile_bytes_received += o.tile_bytes_received;
  return *this;
}

std::string DirectSendCounters::to_string() const {
  std::string out;
  auto add = [&](const char* name, uint64_t v) {
    if (!out.empty()) out.append(" ");
    out.append(name).append("=").append(std::to_string(v));
  };
  add("fragments_sent", fragments_sent);
  add("fragment_pixels_sent", fragment_pixels_sent);
  add("fragment_raw_bytes_sent", fragment_raw_bytes_sent);
  add("fragment_bytes_sent", fragment_bytes_sent);
  add("fragments_received", fragments_received);
  add("fragment_bytes_received", fragment_bytes_received);
  add("pixels_composited", pixels_composited);
  add("tiles_sent", tiles_sent);
  add("tile_bytes_sent", tile_bytes_sent);
  add("tiles_received", tiles_received);
  add("tile_bytes_received", tile_bytes_received);
  return out;
}

}  // namespace sortlast
