// Bricks: the unit of rendering work and of memory.
//
// The domain [0, n-1] of each axis is cut into cells of brick_size voxels; brick c along an axis
// owns the domain interval [c*B, min((c+1)*B, n-1)] (its "domain box", voxel coordinates). A brick
// stores the voxels of its domain box plus `ghost` voxels on every side (clamped to the volume),
// so trilinear interpolation of the scalar and the gradient works at every sample the brick owns,
// including the back sample of its last segment (up to `ghost` voxels outside). Storage is one
// contiguous float allocation per brick: the window-normalised scalar plane, then (float32
// gradients) the gradient (x, y, z interleaved) in normalised units per mm, computed by central
// differences over the whole volume (one-sided at the volume border), so neighbouring bricks
// agree exactly. Compact gradients (GradientEncoding) hold the same gradient encoded in 16-bit
// codes in a second allocation instead.
// Each storage axis holds at least 2 voxels (a 1-voxel axis is duplicated) so that interpolation
// never needs a special case.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "kernel/render/geometry.h"
#include "kernel/render/volume.h"

namespace sortlast {

// The brick grid over a volume: pure geometry, no data.
class BrickLayout {
 public:
  BrickLayout() = default;
  // brick_size >= 1, ghost >= 1 (UserError otherwise).
  BrickLayout(const Index3& dims, int brick_size, int ghost);

  const Index3& dims() const { return dims_; }
  int brick_size() const { return brick_size_; }
  int ghost() const { return ghost_; }
  const Index3& counts() const { return counts_; }  // bricks per axis
  int64_t brick_count() const { return counts_[0] * counts_[1] * counts_[2]; }

  Index3 coords_of(int64_t id) const;
  int64_t id_of(const Index3& c) const { return (c[2] * counts_[1] + c[1]) * counts_[0] + c[0]; }
  // Domain box in voxel coordinates: lo[a] = c*B, hi[a] = min((c+1)*B, n-1).
  void domain(int64_t id, std::array<double, 3>& lo, std::array<double, 3>& hi) const;
  // Stored voxel index box (half-open), before the 2-voxel minimum padding.
  Box3i stored_box(int64_t id) const;

 private:
  Index3 dims_{1, 1, 1};
  int brick_size_ = 32;
  int ghost_ = 1;
  Index3 counts_{1, 1, 1};
};

// How a brick stores its gradient (the scene's render@gradient; docs/numerics.md, "Compact
// gradients", derives the error bounds):
//  Float32       three floats, exact (default; 12 B per stored voxel);
//  Int16         three int16 codes q with g = q * Brick::gradient_scale, the brick's scale being
//                its largest gradient component / 32767: every component within half a scale
//                step of the float gradient (6 B);
//  Octahedral16  the direction only, as two int16 snorm coordinates of its octahedral
//                projection, within kOctahedralMaxAngle radians of the float direction; a
//                vanishing gradient (|g|^2 <= 1e-20, as shading tests it) is the code
//                (-32768, -32768) and decodes to zero (4 B). Shading uses only the direction and
//                whether the gradient vanishes, but trilinear interpolation of unit directions
//                weighs the eight corners by their weights alone, not by their magnitudes.
enum class GradientEncoding { Float32, Int16, Octahedral16 };
std::string to_string(GradientEncoding e);
// Parses "float32", "int16", "octahedral16"; throws UserError(where) otherwise.
GradientEncoding parse_gradient_encoding(const std::string& name, const SourceLocation& where);
// Bytes of gradient per stored voxel: 12, 6, 4.
int gradient_bytes_per_voxel(GradientEncoding e);
// Bytes per stored voxel of a brick: float scalar, the gradient, one empty-distance byte.
int brick_bytes_per_voxel(GradientEncoding e);

// Octahedral16's worst-case angle between the encoded and the float direction: the quantisation
// step of each coordinate is 1/32767, so rounding moves the projected point p (|p|_1 = 1) by at
// most sqrt(6) * 0.5/32767 and its direction by at most sqrt(3) times that (|p|_2 >= 1/sqrt(3)).
inline constexpr double kOctahedralMaxAngle = 4.2426406871192848 * 0.5 / 32767.0;  // 6.5e-5 rad
inline constexpr int16_t kOctahedralZero = -32768;  // both coordinates: a vanishing gradient

// The codes of one gradient (normalised units per mm). Int16: q = round(g / scale), scale > 0;
// a zero scale (the brick's gradient vanishes) gives zero codes.
void encode_int16(const float g[3], float scale, int16_t q[3]);
void encode_octahedral16(const float g[3], int16_t q[2]);
// The unit direction of octahedral codes, or zero for kOctahedralZero.
void decode_octahedral16(const int16_t q[2], float n[3]);

// Bins of a brick's value histogram (Brick::histogram), uniform over the normalised values
// [0, 1] (the value window).
inline constexpr int kBrickHistogramBins = 64;

struct Brick {
  // Per stored voxel with float32 gradients: float scalar, float xyz gradient, one byte of
  // empty-space distance. brick_bytes_per_voxel gives it for every encoding.
  static constexpr int kBytesPerStoredVoxel = 4 * int(sizeof(float)) + 1;

  int64_t id = 0;
  Index3 coords{0, 0, 0};
  std::array<double, 3> domain_lo{}, domain_hi{};  // voxel coordinates
  Box3i stored;                 // voxel indices held (half-open)
  Index3 storage_dims{0, 0, 0};  // per axis max(2, stored extent)
  float value_min = 0, value_max = 0;  // normalised, over every stored voxel
  // Stored voxels per value bin (bin floor(u * kBrickHistogramBins), u clamped to [0, 1]):
  // counted in the pass that takes value_min/value_max (one increment per stored voxel, when
  // the bricks are built, not per frame; 256 B per brick). Feeds the occluder-first schedule's
  // opacity estimate (kernel/render/brick_schedule.h).
  std::array<uint32_t, kBrickHistogramBins> histogram{};
  bool culled = false;          // transparent under the transfer function: no data held
  GradientEncoding gradient_encoding = GradientEncoding::Float32;
  // Float32: storage voxels * 4 floats (scalar plane, xyz gradient); compact: the scalar plane
  // only; then kDataPadding zero floats, so that a 16-byte load of the last voxel's gradient
  // (x, y, z and one float more, as the AVX-512 marcher reads them) stays inside the
  // allocation. Null if culled.
  std::unique_ptr<float[]> data;
  static constexpr int kDataPadding = 1;
  // Floats of `data` for `voxels` storage voxels with encoding `e`, the padding included.
  static size_t data_floats(int64_t voxels, GradientEncoding e) {
    return size_t(voxels) * (e == GradientEncoding::Float32 ? 4 : 1) + kDataPadding;
  }
  // Compact gradients: 3 (Int16) or 2 (Octahedral16) codes per storage voxel, interleaved, then
  // kCodePadding zero codes, so that a 16-byte load of the last voxel's codes (its three and
  // five more, as the AVX-512 marcher reads Int16 codes) stays inside the allocation.
  std::unique_ptr<int16_t[]> gradient_codes;
  static constexpr int kCodePadding = 5;
  // Codes of `gradient_codes` for `voxels` storage voxels with compact encoding `e`, the
  // padding included.
  static size_t code_count(int64_t voxels, GradientEncoding e) {
    return size_t(voxels) * (e == GradientEncoding::Int16 ? 3 : 2) + kCodePadding;
  }
  float gradient_scale = 0;     // Int16: normalised units per mm of one code step
  // Empty-space skipping inside the brick, per voxel cell (indexed by the storage index of the
  // cell's lower corner). A cell is transparent when every segment whose front sample lies in it
  // reads only values (voxels within the ghost width) that classify as exactly transparent.
  // empty_distance is 0 for a cell that is not transparent, else the chessboard distance (in
  // cells, capped at 255) to the nearest cell that is not: a ray may move up to distance - 1
  // voxels along every axis without meeting a segment that could be visible.
  std::vector<uint8_t> empty_distance;
  // The cells of empty_distance that are not transparent, bounded: a half-open box of cell
  // (storage) indices, empty when every cell is transparent. Every cell outside it is
  // transparent, so a ray's lattice points outside it are empty segments without a look (the
  // AVX-512 marcher clips its rays to it).
  Box3i occupied;

  int64_t storage_voxels() const { return storage_dims[0] * storage_dims[1] * storage_dims[2]; }
  const float* scalar() const { return data.get(); }
  // Float32 gradients only (null otherwise).
  const float* gradient() const {
    return gradient_encoding == GradientEncoding::Float32 ? data.get() + storage_voxels()
                                                          : nullptr;
  }
  // Memory held: scalar, gradient and the empty-space distance bytes (the padding aside).
  size_t bytes() const {
    return data ? size_t(storage_voxels()) * size_t(brick_bytes_per_voxel(gradient_encoding))
                : 0;
  }
};

// How a BrickedVolume holds its bricks' data (the scene's render@bricks).
//  Resident  every kept brick's data is built before the first frame and held until the
//            volume is destroyed (default; the runner's forked simulations share it).
//  Streamed  one pass reads every brick's region for its metadata (value range, culled) and
//            discards it; a brick's data is built when a render acquires it and freed when the
//            last reference to it is dropped. Images and work counters are the same.
enum class BrickStorage { Resident, Streamed };
std::string to_string(BrickStorage s);
// Parses "resident", "streamed"; throws UserError(where) otherwise.
BrickStorage parse_brick_storage(const std::string& name, const SourceLocation& where);

// A kept brick with its data, held while it is referenced (BrickedVolume::acquire). Must not
// outlive the BrickedVolume.
using BrickRef = std::shared_ptr<const Brick>;

struct BrickStats {
  int64_t bricks = 0, kept = 0, culled = 0;
  size_t bytes = 0;              // data of every kept brick (what Resident holds)
  size_t peak_bytes = 0;         // most brick data held at once so far (Resident: bytes)
  size_t held_bytes = 0;         // brick data held now
  int64_t owned_voxels = 0;      // voxels of the volume inside kept bricks' domains
  double bytes_per_voxel() const { return owned_voxels ? double(bytes) / double(owned_voxels) : 0; }
};

// True when every segment whose values lie in [u_lo, u_hi] classifies as fully transparent
// (exactly zero opacity after table lookup): such a brick contributes nothing and is culled.
using TransparencyTest = std::function<bool(float u_lo, float u_hi)>;

// The bricks a scene needs. Built in one pass per brick: read the stored region (plus one voxel
// for the gradient), take min/max, and, unless `transparent(min, max)`, compute the gradient and
// keep the data (Resident), or only the metadata (Streamed: the data is built again from the
// same region, so exactly the same, when a render acquires the brick).
//
// Streamed data is reference counted, not cached under a byte budget: a brick is held exactly
// while a render reads it, so what is held is the bricks in flight (render threads, or the
// simulator's render actors of every node at one simulated moment), whatever the volume's size,
// and no eviction order decides what is rebuilt. The price: a brick is rebuilt every frame
// that renders it. acquire() is thread-safe; concurrent acquires of one brick build it once.
class BrickedVolume {
 public:
  // An empty `transparent` culls nothing. threads >= 1. Before each brick's data is allocated,
  // the data held (Resident: every brick kept so far; Streamed: the bricks held at once) is
  // checked against the machine's memory: UserError (naming the volume, the bytes held and the
  // estimate for all bricks) instead of running out. Streamed keeps `source` and `transparent`:
  // both must outlive the volume.
  BrickedVolume(const VolumeSource& source, const BrickLayout& layout,
                const TransparencyTest& transparent, int threads = 1,
                BrickStorage storage = BrickStorage::Resident,
                GradientEncoding gradient = GradientEncoding::Float32);
  ~BrickedVolume();
  BrickedVolume(const BrickedVolume&) = delete;
  BrickedVolume& operator=(const BrickedVolume&) = delete;

  const BrickLayout& layout() const { return layout_; }
  const VolumeInfo& info() const { return info_; }
  BrickStorage storage() const { return storage_; }
  GradientEncoding gradient_encoding() const { return gradient_; }
  // The brick's metadata (geometry, value range, culled); its data only when Resident.
  const Brick& brick(int64_t id) const { return bricks_[size_t(id)]; }
  const std::vector<Brick>& bricks() const { return bricks_; }
  // A kept brick with its data: Resident, brick(id) itself; Streamed, built now unless held.
  BrickRef acquire(int64_t id) const;
  BrickStats stats() const;

 private:
  struct Budget;
  struct Store;
  // Geometry, value range and culled flag of b (b.id set); Resident also its data.
  void build_metadata(const VolumeSource& source, const TransparencyTest& transparent, Brick& b,
                      std::vector<float>& scratch) const;
  // Every brick, resident, read layer by layer through a slab of planes (brick.cpp).
  void build_by_layers(const VolumeSource& source, const TransparencyTest& transparent,
                       int threads);
  // b's data from `scratch`, the normalised voxels of the box `read` (its stored voxels and
  // the gradient's margin).
  void build_data(const TransparencyTest& transparent, Brick& b,
                  const std::vector<float>& scratch, const Box3i& read) const;
  void build_empty_distance(const TransparencyTest& transparent, Brick& b) const;
  uint64_t brick_bytes(const Brick& b) const {
    return uint64_t(b.storage_voxels()) * uint64_t(brick_bytes_per_voxel(gradient_));
  }
  BrickRef build_streamed(int64_t id) const;

  BrickLayout layout_;
  VolumeInfo info_;
  BrickStorage storage_ = BrickStorage::Resident;
  GradientEncoding gradient_ = GradientEncoding::Float32;
  std::vector<Brick> bricks_;
  std::unique_ptr<Budget> budget_;
  std::unique_ptr<Store> store_;  // Streamed only
};

// Asks the memory system for every cache line of the brick's data (scalar plane, gradient or
// its codes, empty distances) into the core's second-level cache, without waiting for them. A
// marcher's rays read a brick's lines in an order no hardware prefetcher follows (eight
// corners on four rows and two planes per sample, ray after ray), so each first read of a line
// used to wait for memory; asked for in one sequential sweep just before the march, the lines
// stream in at memory bandwidth. Bricks over kPrefetchBrickMaxBytes are left alone: what the
// sweep brings in first is evicted before it is read. Measured (kernel/render/README.md,
// "Reading a brick"): head CT frames 1.13x as fast at 1024x768 and 1.55x at 256x192
// (32^3 bricks, 0.67 MB), 1.3x with 64^3 bricks (4.9 MB), 1.08x with 96^3 (16 MB), and 2 %
// slower with 128^3 (37 MB).
void prefetch_brick(const Brick& b);
inline constexpr size_t kPrefetchBrickMaxBytes = size_t(16) << 20;

// Replaces every cell of `d` (dims[0] x dims[1] x dims[2], x fastest) that is not 0 by its
// chessboard (L-infinity) distance in cells to the nearest 0 cell, at most its own value's
// cap of 255: the distances of empty-space skipping (BrickedVolume::build_empty_distance).
void chessboard_distance(std::vector<uint8_t>& d, const Index3& dims);

// Memory a render needs for the bricks of a volume: each brick stores a float scalar, the
// gradient and an empty-distance byte per stored voxel (brick_bytes_per_voxel: 17 B with float32
// gradients, 11 B int16, 9 B octahedral16); a brick stores its domain (brick_size + 1 voxels
// per axis, fewer at the far border) plus `ghost` voxels on each side, clamped to the volume and
// at least 2 per axis (as BrickLayout above): at most (B + 3)^3 voxels for ghost 1.
struct BrickMemoryEstimate {
  Index3 counts{0, 0, 0};     // bricks per axis
  int64_t bricks = 0;
  int64_t stored_voxels = 0;  // over all bricks, ghosts included
  int bytes_per_stored_voxel = 0;  // brick_bytes_per_voxel(encoding)
  double bytes = 0;           // stored_voxels * bytes_per_stored_voxel
  double bytes_per_voxel = 0;  // bytes / volume voxels
};
inline constexpr int kBrickBytesPerVoxel = Brick::kBytesPerStoredVoxel;  // float32 gradients
BrickMemoryEstimate estimate_brick_memory(const Index3& dims, int brick_size, int ghost = 1,
                                          GradientEncoding gradient = GradientEncoding::Float32);

}  // namespace sortlast
