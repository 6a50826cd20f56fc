// Direct-send compositing (docs/design.md, "Cluster semantics"), transport-independent: which
// pixels each node sends to which tile owner, how an owner blends them, how the master assembles
// the frame. Communicators (kernel/cluster/communicator.h, sim/) only move the bytes; the simulator
// calls these pieces one by one and charges time between them.
//
// Tiles: the screen is cut into N horizontal bands, one per node, tile i owned by node i: rows
// [floor(i*H/N), floor((i+1)*H/N)) over the full width. Bands of near-equal rows (sizes differ by
// at most one) keep each owner's pixels contiguous in memory and in the 8-bit frame; when N > H
// some tiles have no rows: their owners receive nothing and send no tile.
//
// A node's bounding rectangle is the footprint of its region's domain box (Camera::footprint,
// clipped to the screen). It contains every brick footprint of the region (a sub-box projects
// inside the box's conservative rectangle), so outside it the node's shared buffer is empty
// (T = 1, colour 0) and sending only the intersection of bounding rect and tile loses nothing.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/decomposition.h"
#include "kernel/cluster/fragment_codec.h"
#include "kernel/render/camera.h"
#include "kernel/render/image.h"

namespace sortlast {

// Tile of every node: result[i] is node i's band (possibly empty when nodes > height).
std::vector<Rect> screen_tiles(int width, int height, int nodes);

// Footprint of the node's region (spacing in mm per voxel), clipped to the screen.
Rect node_bounding_rect(const Decomposition& decomposition, int node, const Camera& camera,
                        const std::array<double, 3>& spacing);

// What the run's hardware charges for a message and for the protocol's work: the inputs of the
// compositing planner ("auto", kernel/cluster/strategies/planner.cpp). The simulator derives
// them from the platform and the cost model (sim/simulation.h, compositing_prices), the MPI
// backend from the same files; every rank of a frame gets the same values.
struct CompositingPrices {
  double latency_s = 0;      // a message node to node when nothing else moves, seconds
  double bandwidth_Bps = 0;  // a node's link, per direction, bytes/s (> 0)
  // Seconds a node's communication thread spends per unit of each ProtocolWork kind
  // (kernel/cluster/communicator.h; index = the kind's value).
  std::array<double, kProtocolWorkKinds> seconds_per_unit{};

  double seconds(ProtocolWork kind, double amount) const {
    return seconds_per_unit[size_t(kind)] * amount;
  }
  bool operator==(const CompositingPrices&) const = default;
};

// How a frame's pieces travel: the same on every rank of the frame.
struct DirectSendOptions {
  FragmentEncoding encoding = FragmentEncoding::Raw;
  int master = 0;  // communicator rank that assembles the frame
  PixelFormat pixels = PixelFormat::Float32;  // fragments' pixels (Rgba8: the 8-bit transport)
  // radix-k's factors as the experiment gives them (compositing@k): one value repeated, or a
  // list; empty: IceT's default k (kernel/cluster/strategies/algorithms.h, radix_k_factors).
  std::vector<int> radix_k = {};
  // The planner's prices; required by "auto" only (the others ignore them).
  std::optional<CompositingPrices> prices = {};
};

// Everything every participant must agree on for one frame. Cheap to build on every rank.
struct DirectSendPlan {
  int width = 0, height = 0;    // screen, pixels
  std::vector<Rect> tiles;      // tiles[node]: the tile the node owns
  std::vector<Rect> bounding;   // bounding[node]: the node's bounding rectangle
  std::vector<int> order;       // nodes front to back
  std::vector<int> rank;        // rank[node]: position in `order` (0 = front)
  float opaque_t = -1;          // compositing snaps T <= opaque_t to 0 (RenderParams)

  int node_count() const { return int(tiles.size()); }
};

DirectSendPlan make_direct_send_plan(const Decomposition& decomposition, const Camera& camera,
                                     const std::array<double, 3>& spacing, float opaque_t);

// The bounding rectangles of the nodes behind `node` (later in plan.order) that meet its own,
// for the occluder-first-behind schedule (kernel/render/brick_schedule.h).
std::vector<Rect> bounding_behind(const DirectSendPlan& plan, int node);

// A fragment a node sends: to `owner`, the pixels of `rect` (the node's bounding rect intersected
// with the owner's tile).
struct FragmentTarget {
  int owner = 0;
  Rect rect;
};

// Non-empty intersections of `bounding` with the tiles, by increasing owner.
std::vector<FragmentTarget> fragment_targets(const Rect& bounding, const std::vector<Rect>& tiles);
// Copies `rect` of a node's shared buffer (rect inside the buffer).
Fragment extract_fragment(const TileImage& shared, int sender, int rank, const Rect& rect);
struct OutgoingFragment {
  int owner = 0;  // destination: the tile owner's node id
  Fragment fragment;
};
// All fragments node `node` sends, by increasing owner (same order as fragment_targets).
std::vector<OutgoingFragment> fragments_for_node(const DirectSendPlan& plan, int node,
                                                 const TileImage& shared);

// The tile owner's side. Knows, from every node's bounding rect, which nodes will send it a
// fragment; accepts them in any arrival order and composites them front to back (composite_under
// in node visibility order, with opacity snapping) onto a tile that starts empty (T = 1,
// colour 0). A fragment is blended as soon as every fragment in front of it has been: memory
// stays low and the simulator can charge compositing as fragments arrive, while the result is
// bit-identical whatever the arrival order (the blending order never changes).
class TileCompositor {
 public:
  TileCompositor(const DirectSendPlan& plan, int owner);

  int owner() const { return owner_; }
  const Rect& tile() const { return image_.rect(); }
  int expected() const { return int(senders_.size()); }
  int received() const { return received_; }
  bool complete() const { return received_ == expected(); }
  // Senders of the expected fragments, front to back, and the rect each one's fragment covers.
  const std::vector<int>& senders() const { return senders_; }
  const std::vector<Rect>& expected_rects() const { return expected_rects_; }

  // Takes one fragment (InternalError if unexpected, duplicated, of the wrong rect or rank).
  // Returns the pixels composited by this call (0 while a fragment in front is still missing).
  int64_t add(Fragment fragment);
  // The same for an encoded fragment (fragment_codec.h) as add(decode_fragment(bytes)) would
  // take it, bit for bit; a Raw float32 one is not decoded: its pixels are composited from
  // `bytes`, kept meanwhile if a fragment in front is missing. Saves the tile owner a copy and
  // a heap block per fragment, thousands per frame at 1024 nodes.
  int64_t add_encoded(std::vector<std::byte> bytes);

  // The float tile (premultiplied colour, T); final once complete().
  const TileImage& image() const { return image_; }
  int64_t pixels_composited() const { return pixels_composited_; }
  // The final tile quantized to 8-bit RGB for the master; requires complete().
  RgbTile quantized() const;

 private:
  int owner_;
  float opaque_t_;
  TileImage image_;
  int node_count_;
  std::vector<int> senders_;                   // front to back
  std::vector<Rect> expected_rects_;           // per position in senders_
  std::vector<int> sender_ranks_;              // visibility rank per position, to check fragments
  // (sender node, position in senders_), by node: O(senders) per owner, not O(nodes), which at
  // 4096 nodes would be 64 MiB over all owners for each per-node table.
  std::vector<std::pair<int, int>> position_of_sender_;
  // An arrived fragment, not yet blended: decoded, or the Raw float32 message holding it.
  struct Pending {
    bool arrived = false;
    TileImage image;
    Rect rect;                     // the message's
    std::vector<std::byte> bytes;  // the message (empty when decoded)
  };
  // Checks a fragment from `sender` at `rank` over `rect` and returns where it goes.
  Pending& arrive(int sender, int rank, const Rect& rect);
  int64_t blend_ready();  // blends every fragment whose predecessors have been blended
  std::vector<Pending> pending_;
  size_t next_ = 0;                            // next position to blend
  int received_ = 0;
  int64_t pixels_composited_ = 0;
};

// The master's side: collects the 8-bit tiles (any order) into the frame.
class FrameAssembler {
 public:
  explicit FrameAssembler(const DirectSendPlan& plan);

  int expected() const { return expected_; }  // non-empty tiles
  int received() const { return received_; }
  bool complete() const { return received_ == expected_; }
  // InternalError if the tile is not the owner's rect or arrives twice.
  void add(const RgbTile& tile);
  void add(const RgbTileView& tile);  // the same, from the message's bytes
  // The frame, 3 channels; requires complete().
  const Image8& image() const;

 private:
  std::vector<Rect> tiles_;
  std::vector<uint8_t> have_;
  int expected_ = 0, received_ = 0;
  Image8 image_;
};

// Work and traffic of the direct-send stage, per rank (sum over ranks for totals).
struct DirectSendCounters {
  uint64_t fragments_sent = 0;
  uint64_t fragment_pixels_sent = 0;
  uint64_t fragment_raw_bytes_sent = 0;  // what Raw encoding would have sent, headers included
  uint64_t fragment_bytes_sent = 0;      // what was sent
  uint64_t fragments_received = 0;
  uint64_t fragment_bytes_received = 0;
  uint64_t pixels_composited = 0;
  uint64_t tiles_sent = 0, tile_bytes_sent = 0;
  uint64_t tiles_received = 0, tile_bytes_received = 0;

  DirectSendCounters& operator+=(const DirectSendCounters& o);
  bool operator==(const DirectSendCounters&) const = default;
  std::string to_string() const;
};

}  // namespace sortlast
