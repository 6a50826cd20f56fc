#include "kernel/render/brick.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <tuple>
#include <utility>

#include "kernel/util/error.h"
#include "kernel/util/memory.h"

namespace sortlast {

BrickLayout::BrickLayout(const Index3& dims, int brick_size, int ghost)
    : dims_(dims), brick_size_(brick_size), ghost_(ghost) {
  if (brick_size < 1)
    throw UserError(SourceLocation{"", 0, "render@brick_size"},
                    "brick size must be >= 1, got " + std::to_string(brick_size));
  if (ghost < 1)
    throw UserError(SourceLocation{"", 0, "render@ghost"},
                    "ghost layer must be >= 1 voxel, got " + std::to_string(ghost));
  for (int a = 0; a < 3; ++a) {
    SL_CHECK_GE(dims[a], 1);
    const int64_t cells = dims[a] - 1;  // the domain [0, n-1] has n-1 cells
    counts_[a] = std::max<int64_t>(1, (cells + brick_size - 1) / brick_size);
  }
}

Index3 BrickLayout::coords_of(int64_t id) const {
  SL_CHECK(id >= 0 && id < brick_count());
  return {id % counts_[0], (id / counts_[0]) % counts_[1], id / (counts_[0] * counts_[1])};
}

void BrickLayout::domain(int64_t id, std::array<double, 3>& lo, std::array<double, 3>& hi) const {
  const Index3 c = coords_of(id);
  for (int a = 0; a < 3; ++a) {
    lo[a] = double(c[a] * brick_size_);
    hi[a] = double(std::min<int64_t>((c[a] + 1) * brick_size_, dims_[a] - 1));
  }
}

Box3i BrickLayout::stored_box(int64_t id) const {
  const Index3 c = coords_of(id);
  Box3i b;
  for (int a = 0; a < 3; ++a) {
    const int64_t lo = c[a] * brick_size_;
    const int64_t hi = std::min<int64_t>((c[a] + 1) * brick_size_, dims_[a] - 1);
    b.lo[a] = std::max<int64_t>(0, lo - ghost_);
    b.hi[a] = std::min<int64_t>(dims_[a], hi + ghost_ + 1);
  }
  return b;
}

namespace {

Index3 storage_dims_of(const Box3i& stored) {
  return {std::max<int64_t>(2, stored.extent(0)), std::max<int64_t>(2, stored.extent(1)),
          std::max<int64_t>(2, stored.extent(2))};
}

}  // namespace

std::string to_string(BrickStorage s) {
  return s == BrickStorage::Resident ? "resident" : "streamed";
}

BrickStorage parse_brick_storage(const std::string& name, const SourceLocation& where) {
  if (name == "resident") return BrickStorage::Resident;
  if (name == "streamed") return BrickStorage::Streamed;
  throw UserError(where, "expected resident or streamed, got '" + name + "'");
}

std::string to_string(GradientEncoding e) {
  switch (e) {
    case GradientEncoding::Float32: return "float32";
    case GradientEncoding::Int16: return "int16";
    case GradientEncoding::Octahedral16: return "octahedral16";
  }
  return "?";
}

GradientEncoding parse_gradient_encoding(const std::string& name, const SourceLocation& where) {
  for (GradientEncoding e :
       {GradientEncoding::Float32, GradientEncoding::Int16, GradientEncoding::Octahedral16})
    if (name == to_string(e)) return e;
  throw UserError(where, "expected float32, int16 or octahedral16, got '" + name + "'");
}

int gradient_bytes_per_voxel(GradientEncoding e) {
  switch (e) {
    case GradientEncoding::Float32: return 3 * int(sizeof(float));
    case GradientEncoding::Int16: return 3 * int(sizeof(int16_t));
    case GradientEncoding::Octahedral16: return 2 * int(sizeof(int16_t));
  }
  return 0;
}

int brick_bytes_per_voxel(GradientEncoding e) {
  return int(sizeof(float)) + gradient_bytes_per_voxel(e) + 1;
}

namespace {

constexpr float kCodeMax = 32767.0f;

// In double: the quotient's rounding stays far below the half step the bound allows.
int16_t round_code(double x) {
  return int16_t(std::lround(std::clamp(x, -32767.0, 32767.0)));
}

float sign_of(float x) { return x >= 0.0f ? 1.0f : -1.0f; }

}  // namespace

void encode_int16(const float g[3], float scale, int16_t q[3]) {
  for (int a = 0; a < 3; ++a)
    q[a] = scale > 0.0f ? round_code(double(g[a]) / double(scale)) : int16_t(0);
}

void encode_octahedral16(const float g[3], int16_t q[2]) {
  const float g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
  if (!(g2 > 1e-20f)) {
    q[0] = q[1] = kOctahedralZero;
    return;
  }
  // Project onto the octahedron |x| + |y| + |z| = 1 (in double: the rounding below is the only
  // error budgeted), fold the lower half over the diagonals.
  const double l1 = std::abs(double(g[0])) + std::abs(double(g[1])) + std::abs(double(g[2]));
  double u = double(g[0]) / l1, v = double(g[1]) / l1;
  if (g[2] < 0.0f) {
    const double fu = (1.0 - std::abs(v)) * (u >= 0 ? 1.0 : -1.0);
    v = (1.0 - std::abs(u)) * (v >= 0 ? 1.0 : -1.0);
    u = fu;
  }
  q[0] = round_code(u * 32767.0);
  q[1] = round_code(v * 32767.0);
}

void decode_octahedral16(const int16_t q[2], float n[3]) {
  if (q[0] == kOctahedralZero) {
    n[0] = n[1] = n[2] = 0.0f;
    return;
  }
  float u = float(q[0]) / kCodeMax, v = float(q[1]) / kCodeMax;
  const float z = 1.0f - std::abs(u) - std::abs(v);
  if (z < 0.0f) {
    const float fu = (1.0f - std::abs(v)) * sign_of(u);
    v = (1.0f - std::abs(u)) * sign_of(v);
    u = fu;
  }
  const float inv = 1.0f / std::sqrt(u * u + v * v + z * z);
  n[0] = u * inv;
  n[1] = v * inv;
  n[2] = z * inv;
}

namespace {

// Why a brick's data may not be allocated: `total` bytes held with it, over `limit`.
UserError brick_memory_refusal(uint64_t total, uint64_t limit, const VolumeInfo& info,
                               const BrickLayout& layout, BrickStorage storage) {
  const BrickMemoryEstimate all =
      estimate_brick_memory(info.dims, layout.brick_size(), layout.ghost());
  const bool resident = storage == BrickStorage::Resident;
  return UserError(SourceLocation{info.name, 0, "bricks"},
                   std::string(resident ? "the bricks kept so far need "
                                        : "the bricks held at once (render@bricks=streamed) "
                                          "need ") +
                       format_bytes(double(total)) + ", more than this machine's " +
                       format_bytes(double(limit)) + " (all " + std::to_string(all.bricks) +
                       " bricks would need " + format_bytes(all.bytes) + "); use " +
                       (resident ? "a sparser transfer function, a smaller volume, "
                                   "render@bricks=streamed"
                                 : "smaller bricks, fewer cores rendering at once") +
                       " or a larger machine");
}

}  // namespace

// The memory brick data may take (the machine's, read once per volume), what is held and the
// most held at once.
struct BrickedVolume::Budget {
  uint64_t limit = machine_memory_bytes();  // 0: unknown, no limit
  std::atomic<uint64_t> held{0}, peak{0};

  // Adds a brick's bytes before it is allocated; UserError once the total held would exceed
  // the limit, with the numbers (the bytes are then not counted).
  void take(uint64_t brick_bytes, const VolumeInfo& info, const BrickLayout& layout,
            BrickStorage storage) {
    const uint64_t total = held.fetch_add(brick_bytes) + brick_bytes;
    if (limit != 0 && total > limit) {
      held.fetch_sub(brick_bytes);
      throw brick_memory_refusal(total, limit, info, layout, storage);
    }
    uint64_t p = peak.load();
    while (p < total && !peak.compare_exchange_weak(p, total)) continue;  // p reloaded
  }
  void give(uint64_t brick_bytes) { held.fetch_sub(brick_bytes); }
};

// Streamed: what builds a brick's data again, and per brick the data held while referenced.
struct BrickedVolume::Store {
  struct Slot {
    std::mutex mutex;  // held while the brick is looked up or built
    std::weak_ptr<const Brick> held;
  };
  const VolumeSource* source = nullptr;
  TransparencyTest transparent;
  std::unique_ptr<Slot[]> slots;
};

namespace {

// Runs fn(i, scratch) for i in [0, count) on `threads` threads (the caller's among them), each
// with its own scratch buffer; the first exception stops the others after their current item
// and is rethrown here.
void run_parallel(int threads, int64_t count,
                  const std::function<void(int64_t, std::vector<float>&)>& fn) {
  std::atomic<int64_t> next{0};
  std::mutex failure_mutex;
  std::exception_ptr failure;
  auto worker = [&] {
    std::vector<float> scratch;  // bounded per thread: one item's region
    try {
      for (int64_t i; (i = next.fetch_add(1)) < count;) fn(i, scratch);
    } catch (...) {
      next = count;
      const std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
    }
  };
  const int n = int(std::min<int64_t>(threads, count));
  std::vector<std::thread> pool;
  for (int i = 1; i < n; ++i) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

// The normalised voxels of whole planes z0 .. z1-1 of a source, read once for every brick of
// a layer that reads them: neighbouring bricks' reads overlap by their ghost and gradient
// margins (a brick of 32 with the default ghost of 1 reads 37 voxels per axis, 1.55 times its
// own voxels), and a procedural source computes every voxel it is asked for. Planes the next
// layer shares with this one are kept, not read again, so each voxel is read once. The values
// are the source's own read_normalised floats, so bricks built from the slab equal bricks built
// from the source.
class PlaneSlab final : public VolumeSource {
 public:
  explicit PlaneSlab(const VolumeSource& source) : source_(source) {}

  const VolumeInfo& info() const override { return source_.info(); }

  // Holds planes [z0, z1) afterwards, reading the new ones on `threads` threads.
  void hold(int64_t z0, int64_t z1, int threads) {
    SL_CHECK(z0 >= z0_ && z1 >= z1_ && z0 < z1);
    const int64_t plane = info().dims[0] * info().dims[1];
    const int64_t keep = std::max<int64_t>(0, z1_ - z0);  // planes of the old range kept
    if (keep > 0)
      std::memmove(values_.data(), values_.data() + (z0 - z0_) * plane,
                   size_t(keep * plane) * sizeof(float));
    values_.resize(size_t((z1 - z0) * plane));
    const int64_t first_new = z0 + keep;
    run_parallel(threads, z1 - first_new, [&](int64_t k, std::vector<float>&) {
      const int64_t z = first_new + k;
      const Box3i box{{0, 0, z}, {info().dims[0], info().dims[1], z + 1}};
      source_.read_normalised(box, values_.data() + (z - z0) * plane);
    });
    z0_ = z0;
    z1_ = z1;
  }

  void read_normalised(const Box3i& region, float* out) const override {
    SL_CHECK(region.lo[2] >= z0_ && region.hi[2] <= z1_);
    const int64_t nx = info().dims[0], ny = info().dims[1], rx = region.extent(0);
    for (int64_t z = region.lo[2]; z < region.hi[2]; ++z)
      for (int64_t y = region.lo[1]; y < region.hi[1]; ++y) {
        std::memcpy(out, values_.data() + ((z - z0_) * ny + y) * nx + region.lo[0],
                    size_t(rx) * sizeof(float));
        out += rx;
      }
  }

 private:
  const VolumeSource& source_;
  std::vector<float> values_;  // planes z0_ .. z1_-1, x fastest
  int64_t z0_ = 0, z1_ = 0;
};

Box3i gradient_region(const Box3i& stored, const Index3& dims);

}  // namespace

// Resident bricks layer by layer (bricks of one z coordinate): the planes the layer reads
// once into a slab (about 110 MB for the 864^3 supernova with bricks of 32), then its bricks
// from the slab.
void BrickedVolume::build_by_layers(const VolumeSource& source,
                                    const TransparencyTest& transparent, int threads) {
  PlaneSlab slab(source);
  const Index3& counts = layout_.counts();
  const int64_t per_layer = counts[0] * counts[1];
  for (int64_t layer = 0; layer < counts[2]; ++layer) {
    const int64_t first = layer * per_layer;
    // Every brick of the layer reads the same planes: those of its first brick.
    const Box3i read = gradient_region(layout_.stored_box(first), info_.dims);
    slab.hold(read.lo[2], read.hi[2], threads);
    run_parallel(threads, per_layer, [&](int64_t k, std::vector<float>& scratch) {
      build_metadata(slab, transparent, bricks_[size_t(first + k)], scratch);
    });
  }
}

BrickedVolume::BrickedVolume(const VolumeSource& source, const BrickLayout& layout,
                             const TransparencyTest& transparent, int threads,
                             BrickStorage storage, GradientEncoding gradient)
    : layout_(layout), info_(source.info()), storage_(storage), gradient_(gradient),
      budget_(std::make_unique<Budget>()) {
  SL_CHECK(layout.dims() == info_.dims);
  SL_CHECK_GE(threads, 1);
  bricks_.resize(size_t(layout.brick_count()));
  for (int64_t id = 0; id < layout.brick_count(); ++id) bricks_[size_t(id)].id = id;
  if (storage_ == BrickStorage::Resident) {
    build_by_layers(source, transparent, threads);
  } else {
    // Streamed: one brick's region at a time, nothing volume-wide (the volume may not fit).
    run_parallel(threads, layout_.brick_count(), [&](int64_t id, std::vector<float>& scratch) {
      build_metadata(source, transparent, bricks_[size_t(id)], scratch);
    });
    store_ = std::make_unique<Store>();
    store_->source = &source;
    store_->transparent = transparent;
    store_->slots = std::make_unique<Store::Slot[]>(bricks_.size());
  }
}

BrickedVolume::~BrickedVolume() = default;

namespace {

// What brick b reads: its stored voxels and one more on every side (clamped to the volume) for
// central differences.
Box3i gradient_region(const Box3i& stored, const Index3& dims) {
  Box3i read;
  for (int a = 0; a < 3; ++a) {
    read.lo[a] = std::max<int64_t>(0, stored.lo[a] - 1);
    read.hi[a] = std::min<int64_t>(dims[a], stored.hi[a] + 1);
  }
  return read;
}

// The voxels of `region` (normalised), read into scratch.
void read_region(const VolumeSource& source, const Box3i& region, std::vector<float>& scratch) {
  scratch.resize(size_t(region.count()));
  source.read_normalised(region, scratch.data());
}

// Smallest and largest of the voxels of `stored`, read into scratch as the box `read`, and
// their histogram (Brick::histogram) into `histogram`.
std::pair<float, float> value_stats(const std::vector<float>& scratch, const Box3i& read,
                                    const Box3i& stored,
                                    std::array<uint32_t, kBrickHistogramBins>& histogram) {
  const int64_t rx = read.extent(0), ry = read.extent(1);
  float mn = 1.0f, mx = 0.0f;
  histogram.fill(0);
  for (int64_t z = stored.lo[2]; z < stored.hi[2]; ++z)
    for (int64_t y = stored.lo[1]; y < stored.hi[1]; ++y) {
      const float* row = scratch.data() + ((z - read.lo[2]) * ry + (y - read.lo[1])) * rx;
      for (int64_t x = stored.lo[0]; x < stored.hi[0]; ++x) {
        const float u = row[x - read.lo[0]];
        mn = std::min(mn, u);
        mx = std::max(mx, u);
        // NaN counts as 0, as the classification tables do.
        const float c = u > 0.0f ? std::min(u, 1.0f) : 0.0f;
        ++histogram[size_t(std::min(int(c * float(kBrickHistogramBins)), kBrickHistogramBins - 1))];
      }
    }
  return {mn, mx};
}

// A brick's metadata without its data.
std::unique_ptr<Brick> metadata_of(const Brick& b) {
  auto copy = std::make_unique<Brick>();
  copy->id = b.id;
  copy->coords = b.coords;
  copy->domain_lo = b.domain_lo;
  copy->domain_hi = b.domain_hi;
  copy->stored = b.stored;
  copy->storage_dims = b.storage_dims;
  copy->value_min = b.value_min;
  copy->value_max = b.value_max;
  copy->histogram = b.histogram;
  copy->culled = b.culled;
  copy->gradient_encoding = b.gradient_encoding;
  return copy;
}

}  // namespace

void BrickedVolume::build_metadata(const VolumeSource& source,
                                   const TransparencyTest& transparent, Brick& b,
                                   std::vector<float>& scratch) const {
  b.coords = layout_.coords_of(b.id);
  layout_.domain(b.id, b.domain_lo, b.domain_hi);
  b.stored = layout_.stored_box(b.id);
  b.storage_dims = storage_dims_of(b.stored);
  b.gradient_encoding = gradient_;
  // Resident reads the gradient's margin now, for the data; Streamed only the stored voxels.
  const bool resident = storage_ == BrickStorage::Resident;
  const Box3i read = resident ? gradient_region(b.stored, info_.dims) : b.stored;
  read_region(source, read, scratch);
  std::tie(b.value_min, b.value_max) = value_stats(scratch, read, b.stored, b.histogram);
  b.culled = transparent && transparent(b.value_min, b.value_max);
  if (b.culled || !resident) return;
  budget_->take(brick_bytes(b), info_, layout_, storage_);
  build_data(transparent, b, scratch, read);
}

BrickRef BrickedVolume::acquire(int64_t id) const {
  const Brick& meta = brick(id);
  SL_CHECK(!meta.culled);
  // Resident: an alias of the brick that owns nothing (the volume holds the data).
  if (storage_ == BrickStorage::Resident) return BrickRef(BrickRef(), &meta);
  Store::Slot& slot = store_->slots[size_t(id)];
  const std::lock_guard lock(slot.mutex);
  if (BrickRef held = slot.held.lock()) return held;
  BrickRef built = build_streamed(id);
  slot.held = built;
  return built;
}

BrickRef BrickedVolume::build_streamed(int64_t id) const {
  const Brick& meta = brick(id);
  const uint64_t bytes = brick_bytes(meta);
  budget_->take(bytes, info_, layout_, storage_);
  Budget* budget = budget_.get();
  std::unique_ptr<Brick> b;
  try {
    b = metadata_of(meta);
    std::vector<float> scratch;
    const Box3i read = gradient_region(b->stored, info_.dims);
    read_region(*store_->source, read, scratch);
    build_data(store_->transparent, *b, scratch, read);
  } catch (...) {
    budget->give(bytes);
    throw;
  }
  return BrickRef(b.release(), [budget, bytes](const Brick* p) {
    delete p;
    budget->give(bytes);
  });
}

namespace {

// The scalar plane and the float gradient (xyz interleaved, normalised units per mm) of brick b
// from `scratch`, the normalised voxels of the box `read`.
void central_differences(const std::vector<float>& scratch, const Box3i& read, const Brick& b,
                         const VolumeInfo& info, float* scalar, float* grad) {
  const int64_t rx = read.extent(0), ry = read.extent(1);
  auto value = [&](int64_t x, int64_t y, int64_t z) {  // global voxel index, inside `read`
    return scratch[size_t(((z - read.lo[2]) * ry + (y - read.lo[1])) * rx + (x - read.lo[0]))];
  };
  const int64_t sx = b.storage_dims[0], sy = b.storage_dims[1], sz = b.storage_dims[2];
  const Index3& dims = info.dims;
  const auto& h = info.spacing;
  for (int64_t k = 0; k < sz; ++k)
    for (int64_t j = 0; j < sy; ++j)
      for (int64_t i = 0; i < sx; ++i) {
        // A padded storage axis (volume one voxel thick) repeats the last stored voxel.
        const int64_t x = std::min(b.stored.lo[0] + i, b.stored.hi[0] - 1);
        const int64_t y = std::min(b.stored.lo[1] + j, b.stored.hi[1] - 1);
        const int64_t z = std::min(b.stored.lo[2] + k, b.stored.hi[2] - 1);
        const int64_t s = (k * sy + j) * sx + i;
        scalar[s] = value(x, y, z);
        const Index3 p{x, y, z};
        for (int a = 0; a < 3; ++a) {
          Index3 lo = p, hi = p;
          if (p[a] > 0) lo[a] -= 1;
          if (p[a] < dims[a] - 1) hi[a] += 1;
          const int64_t span = hi[a] - lo[a];
          grad[3 * s + a] = span == 0 ? 0.0f
                                      : float((double(value(hi[0], hi[1], hi[2])) -
                                               double(value(lo[0], lo[1], lo[2]))) /
                                              (double(span) * h[a]));
        }
      }
}

// b's compact gradient codes from the float gradient of its n storage voxels.
void encode_gradients(Brick& b, const float* grad, int64_t n) {
  if (b.gradient_encoding == GradientEncoding::Int16) {
    float largest = 0.0f;
    for (int64_t i = 0; i < 3 * n; ++i) largest = std::max(largest, std::abs(grad[i]));
    b.gradient_scale = largest / kCodeMax;
    b.gradient_codes = std::make_unique<int16_t[]>(Brick::code_count(n, b.gradient_encoding));
    for (int64_t i = 0; i < n; ++i)
      encode_int16(grad + 3 * i, b.gradient_scale, b.gradient_codes.get() + 3 * i);
  } else {
    b.gradient_codes = std::make_unique<int16_t[]>(Brick::code_count(n, b.gradient_encoding));
    for (int64_t i = 0; i < n; ++i)
      encode_octahedral16(grad + 3 * i, b.gradient_codes.get() + 2 * i);
  }
}

}  // namespace

void BrickedVolume::build_data(const TransparencyTest& transparent, Brick& b,
                               const std::vector<float>& scratch, const Box3i& read) const {
  const int64_t n = b.storage_voxels();
  const bool exact = gradient_ == GradientEncoding::Float32;
  b.gradient_encoding = gradient_;
  b.data = std::make_unique<float[]>(Brick::data_floats(n, gradient_));
  // Compact encodings compute the float gradient in a temporary first (Int16's scale is the
  // brick's largest component).
  std::vector<float> float_gradient(exact ? 0 : size_t(n) * 3);
  float* grad = exact ? b.data.get() + n : float_gradient.data();
  central_differences(scratch, read, b, info_, b.data.get(), grad);
  if (!exact) encode_gradients(b, grad, n);
  build_empty_distance(transparent, b);
}

namespace {

// Running min and max over the window [i - below, i + above] (clamped) along one axis of a
// 3D array of (min, max) pairs, x fastest.
void window_min_max(std::vector<float>& mn, std::vector<float>& mx, const Index3& dims, int axis,
                    int below, int above) {
  const int64_t nx = dims[0], n = dims[axis];
  if (axis == 0) {
    std::vector<float> line_mn(static_cast<size_t>(n)), line_mx(static_cast<size_t>(n));
    for (int64_t row = 0; row < dims[1] * dims[2]; ++row) {
      float* rmn = mn.data() + row * nx;
      float* rmx = mx.data() + row * nx;
      for (int64_t i = 0; i < n; ++i) {
        float a = 1.0f, b = 0.0f;
        for (int64_t j = std::max<int64_t>(0, i - below); j <= std::min(n - 1, i + above); ++j) {
          a = std::min(a, rmn[j]);
          b = std::max(b, rmx[j]);
        }
        line_mn[size_t(i)] = a;
        line_mx[size_t(i)] = b;
      }
      std::copy(line_mn.begin(), line_mn.end(), rmn);
      std::copy(line_mx.begin(), line_mx.end(), rmx);
    }
    return;
  }
  // Along y or z, whole rows of x at once (contiguous, so the compiler vectorizes them), from a
  // copy of the input: the same mins and maxes, accumulated in the same form.
  const std::vector<float> src_mn = mn, src_mx = mx;
  const int64_t stride = axis == 1 ? nx : nx * dims[1];
  const int64_t others = axis == 1 ? dims[2] : dims[1];
  const int64_t other_stride = axis == 1 ? nx * dims[1] : nx;
  for (int64_t o = 0; o < others; ++o)
    for (int64_t i = 0; i < n; ++i) {
      float* a = mn.data() + o * other_stride + i * stride;
      float* b = mx.data() + o * other_stride + i * stride;
      std::fill(a, a + nx, 1.0f);
      std::fill(b, b + nx, 0.0f);
      for (int64_t j = std::max<int64_t>(0, i - below); j <= std::min(n - 1, i + above); ++j) {
        const float* smn = src_mn.data() + o * other_stride + j * stride;
        const float* smx = src_mx.data() + o * other_stride + j * stride;
        for (int64_t x = 0; x < nx; ++x) {
          a[x] = std::min(a[x], smn[x]);
          b[x] = std::max(b[x], smx[x]);
        }
      }
    }
}

}  // namespace

// The exact chessboard (L-infinity) distance of every cell to the nearest 0 cell, at most 255,
// separably: along x by two sweeps, then along y and along z as the least over the line's
// cells q of max(|i - q|, distance so far at q), whole rows of x at once. It equals the
// two-pass raster transform over the 26-neighbourhood, which is exact for this metric, and
// costs O(n) byte operations per cell in vector lanes instead of 26 scalar looks.
void chessboard_distance(std::vector<uint8_t>& d, const Index3& dims) {
  const int64_t nx = dims[0], ny = dims[1], nz = dims[2];
  SL_CHECK_EQ(int64_t(d.size()), nx * ny * nz);
  for (int64_t row = 0; row < ny * nz; ++row) {
    uint8_t* r = d.data() + row * nx;
    int run = 255;
    for (int64_t x = 0; x < nx; ++x) r[x] = uint8_t(run = r[x] == 0 ? 0 : std::min(255, run + 1));
    run = 255;
    for (int64_t x = nx - 1; x >= 0; --x) {
      run = r[x] == 0 ? 0 : std::min(255, run + 1);
      r[x] = uint8_t(std::min<int>(r[x], run));
    }
  }
  // out row i = min over q of max(|i - q|, in row q), rows `stride` apart from `base`.
  std::vector<uint8_t> in;
  auto along = [&](int64_t n, int64_t stride, int64_t others, int64_t other_stride) {
    for (int64_t o = 0; o < others; ++o) {
      uint8_t* base = d.data() + o * other_stride;
      in.resize(size_t(n * nx));
      for (int64_t q = 0; q < n; ++q)
        std::memcpy(&in[size_t(q * nx)], base + q * stride, size_t(nx));
      for (int64_t i = 0; i < n; ++i) {
        uint8_t* out = base + i * stride;
        for (int64_t q = 0; q < n; ++q) {
          const uint8_t gap = uint8_t(std::min<int64_t>(255, i > q ? i - q : q - i));
          const uint8_t* from = &in[size_t(q * nx)];
          for (int64_t x = 0; x < nx; ++x) out[x] = std::min(out[x], std::max(gap, from[x]));
        }
      }
    }
  };
  along(ny, nx, nz, nx * ny);
  along(nz, nx * ny, ny, nx);
}

namespace {

// The bounding box (half-open, cell indices) of the zero entries of `d` (dims, x fastest);
// an empty box at the origin if there are none.
Box3i occupied_cells(const std::vector<uint8_t>& d, const Index3& dims) {
  Box3i box{{dims[0], dims[1], dims[2]}, {0, 0, 0}};
  size_t i = 0;
  for (int64_t z = 0; z < dims[2]; ++z)
    for (int64_t y = 0; y < dims[1]; ++y)
      for (int64_t x = 0; x < dims[0]; ++x, ++i) {
        if (d[i] != 0) continue;
        const int64_t c[3] = {x, y, z};
        for (int a = 0; a < 3; ++a) {
          box.lo[a] = std::min(box.lo[a], c[a]);
          box.hi[a] = std::max(box.hi[a], c[a] + 1);
        }
      }
  return box.lo[0] < box.hi[0] ? box : Box3i{};
}

}  // namespace

void BrickedVolume::build_empty_distance(const TransparencyTest& transparent, Brick& b) const {
  const int64_t n = b.storage_voxels();
  b.empty_distance.assign(size_t(n), 0);
  b.occupied = Box3i{{0, 0, 0}, b.storage_dims};
  if (!transparent) return;
  // A front sample in cell i (voxels i, i+1) has its back sample within `ghost` voxels, so the
  // segment reads voxels [i - ghost, i + ghost + 1] per axis.
  const int g = layout_.ghost();
  std::vector<float> mn(b.scalar(), b.scalar() + n), mx(b.scalar(), b.scalar() + n);
  for (int a = 0; a < 3; ++a) window_min_max(mn, mx, b.storage_dims, a, g, g + 1);
  for (int64_t i = 0; i < n; ++i)
    b.empty_distance[size_t(i)] = transparent(mn[size_t(i)], mx[size_t(i)]) ? 255 : 0;
  b.occupied = occupied_cells(b.empty_distance, b.storage_dims);
  // Cells outside the storage hold no samples of this brick: they never stop a skip, so the
  // distance is measured to non-transparent cells only.
  chessboard_distance(b.empty_distance, b.storage_dims);
}

void prefetch_brick(const Brick& b) {
  constexpr size_t kLine = 64;
  auto sweep = [](const void* start, size_t bytes) {
    const char* c = static_cast<const char*>(start);
    for (size_t i = 0; i < bytes; i += kLine) __builtin_prefetch(c + i, 0, 2);  // read, to L2
  };
  if (b.bytes() > kPrefetchBrickMaxBytes) return;
  // In the order a ray first reads them: the empty distances (its first empty-space scan), the
  // values, then the gradients.
  sweep(b.empty_distance.data(), b.empty_distance.size());
  const size_t n = size_t(b.storage_voxels());
  if (b.data) sweep(b.data.get(), Brick::data_floats(int64_t(n), b.gradient_encoding) * 4);
  if (b.gradient_codes)
    sweep(b.gradient_codes.get(),
          Brick::code_count(int64_t(n), b.gradient_encoding) * sizeof(int16_t));
}

BrickStats BrickedVolume::stats() const {
  BrickStats s;
  s.bricks = int64_t(bricks_.size());
  for (const Brick& b : bricks_) {
    if (b.culled) {
      ++s.culled;
      continue;
    }
    ++s.kept;
    s.bytes += size_t(brick_bytes(b));
    int64_t owned = 1;
    for (int a = 0; a < 3; ++a) owned *= std::max<int64_t>(1, int64_t(b.domain_hi[a] - b.domain_lo[a]));
    s.owned_voxels += owned;
  }
  s.peak_bytes = size_t(budget_->peak.load());
  s.held_bytes = size_t(budget_->held.load());
  return s;
}

BrickMemoryEstimate estimate_brick_memory(const Index3& dims, int brick_size, int ghost,
                                          GradientEncoding gradient) {
  if (brick_size < 1)
    throw UserError(SourceLocation{"", 0, "brick size"},
                    "brick size must be >= 1, got " + std::to_string(brick_size));
  BrickMemoryEstimate e;
  // The storage of all bricks is a product over axes of the per-axis sums of stored extents.
  double stored = 1.0;
  for (int a = 0; a < 3; ++a) {
    const int64_t n = dims[a], b = brick_size;
    e.counts[a] = n > 1 ? (n - 1 + b - 1) / b : 1;
    int64_t sum = 0;
    for (int64_t c = 0; c < e.counts[a]; ++c) {
      const int64_t lo = std::max<int64_t>(0, c * b - ghost);
      const int64_t hi = std::min<int64_t>(n, std::min((c + 1) * b, n - 1) + 1 + ghost);
      sum += std::max<int64_t>(2, hi - lo);
    }
    stored *= double(sum);
  }
  e.bricks = e.counts[0] * e.counts[1] * e.counts[2];
  e.stored_voxels = int64_t(stored);
  e.bytes_per_stored_voxel = brick_bytes_per_voxel(gradient);
  e.bytes = stored * e.bytes_per_stored_voxel;
  const double voxels = double(dims[0]) * double(dims[1]) * double(dims[2]);
  e.bytes_per_voxel = voxels > 0 ? e.bytes / voxels : 0.0;
  return e;
}

}  // namespace sortlast
