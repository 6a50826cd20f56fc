// The AVX-512 marcher: 16 lattice points at a time along a ray, for trilinear or nearest
// interpolation and pre-integrated or post-classified segments (all four combinations).
//
// Semantics are those of the scalar marcher in raycaster.cpp (same lattice, same segments owned,
// same counters: a segment is empty exactly when its front cell is transparent, however the ray
// gets past it; only empty_leaps counts this marcher's own unit, a window of 64 lattice points
// scanned). What changes is the order of the work:
//  - a row's rays are set up eight at a time (slab test, lattice range, the range clipped to the
//    brick's occupied box: clip_lanes) and each gets its first empty-space scan before any is
//    marched, so these independent latencies overlap;
//  - empty space is scanned 64 lattice points at a time (cells and empty flags gathered in
//    groups of 16) instead of leapt over one dependent step at a time;
//  - at a point that is not transparent, a chunk of 16 lattice points is resolved at once
//    (positions, cells, values, the classification's test of which segments may be visible)
//    with no branch per sample, and the next chunk is resolved before the current one is shaded;
//  - only a chunk's candidate segments (non-empty, possibly visible) get the table lookup and
//    the gradient, then the Blinn-Phong factors of all of them in one vector pass, then
//    compositing in ray order.
// Per kind, as the scalar marcher's templates (value_at, gradient_at, classify):
//  - trilinear: eight corners per value (gathered in x-pairs) and per gradient;
//  - nearest: the voxel nearest the position (per axis, up where the weight is >= 0.5:
//    nearest_index), one gather per chunk for the values, and that voxel's gradient, the front
//    sample's. The scalar marcher's segment memo is not kept: it reuses the same floats, so
//    computing every segment gives the same image;
//  - pre-integrated: the 2D table's non-zero cells (bits or value reach) test the chunk's
//    segments, then a bilinear lookup of each candidate;
//  - post-classified: the 1D table by the front sample alone, tested for all lanes by blocks of
//    entries with any opacity (PostClassificationTable::visible_blocks, in registers), then a
//    linear lookup of each candidate.
// Empty-space skipping reads the brick's empty distances whatever the kind (for post, the
// renderer built them with the post table's transparency).
//
// A sample's position is always fma(k * step, d, base), whatever the chunk or scan that reaches
// it, so values do not depend on how the ray was split: empty-space skipping on or off, shading
// skip on or off and any brick size see bit-identical samples. Sums keep the scalar marcher's
// order and contraction, so images agree with it to a few float ulps: at most 4 (kMarcherUlps)
// in every channel of every pixel, with equal work counters (empty_leaps aside). That holds in a
// build whose scalar marcher is contracted into FMAs too (-march=native on an FMA CPU,
// SORTLAST_NATIVE); a portable build rounds the scalar marcher's products apart, and the two
// then differ by up to a few hundred ulps (4.2e-7 absolute, measured), which test_marchers.cpp
// holds to a hundredth of the 8-bit step instead. Both bounds are those of the exact cosine
// (shading@normalisation = exact); by default the shading's cosine is approximate where
// ShadingParams::approximate_cosine allows, and moves a pixel by at most
// ShadingParams::cosine_error_bound more (docs/numerics.md, "The shading's cosine";
// tests/cpp/render/test_shading_cosine.cpp).
// tests/cpp/render/test_marchers.cpp checks both on the head CT and a supernova in every kind,
// on nearest samples at exact halves of a voxel and on post-classified samples at the edge of
// a block of entries (render@marcher chooses the marcher). Measured speeds:
// kernel/render/README.md, "The AVX-512 marcher's nearest and post-classified segments".
//
// Compiled for AVX-512 (F, BW, VL, DQ, VBMI) and FMA with a target pragma and used only when the
// CPU has them, so a build without -march=native still runs everywhere (and uses it).
#include "kernel/render/march.h"

#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define SORTLAST_HAVE_AVX512_MARCH 1
// GCC 12 sees the intrinsics' deliberately undefined registers (_mm512_undefined_*) as
// maybe-uninitialised once inlined.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>
#endif

namespace sortlast::detail {

#if SORTLAST_HAVE_AVX512_MARCH

#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512vl,avx512dq,avx512vbmi,fma,bmi,bmi2,popcnt,lzcnt")

namespace {

constexpr int kLanes = 16;
// Segments per chunk: 16 samples give 15 segments (each needs its back sample).
constexpr int kChunkSegments = kLanes - 1;

// Brick and table constants, broadcast once per brick.
struct VectorBrick {
  const float* scalar;
  const float* gradient;       // Float32 gradients, else null
  const int16_t* codes;        // Int16 gradient codes, else null
  __m128 code_scale;           // Int16: Brick::gradient_scale
  const uint8_t* empty;      // null: no empty-space skipping
  const uint32_t* cell_bits;
  bool by_reach;        // table cells tested by value interval (reach), else by cell_bits
  __m512i reach[4];     // Classifier::cell_reach, 64 bytes each
  // Post-classification: bit j (of 512) is clear when a front sample at entries i with
  // i >> post_shift == j is exactly transparent (PostClassificationTable::visible_blocks).
  __m512i post_any;
  __m128i post_shift;
  const Rgba* rgba;
  int sx, sy, sz, sxy, n;
  __m512 lo[3], hi[3];
  __m512i max_cell[3];  // storage dims - 2
  __m512i vsx, vsxy;
  __m512 scale;
  __m512i max_entry, vn, vn1;  // n - 2, n, n - 1
  // With empty-space skipping: Brick::occupied in the volume's voxel coordinates, widened by
  // kOccupiedMargin; `none_occupied` when the brick has no cell that is not transparent.
  double occupied_lo[3], occupied_hi[3];
  bool none_occupied;
};

// Voxels by which a ray is clipped short of the occupied box: lattice points outside the
// widened box lie at least this far outside the box in double arithmetic, far beyond the float
// rounding of their positions (about 1e-5 voxel in a brick), so their cells are outside it.
constexpr double kOccupiedMargin = 1e-3;

// One ray inside the brick: brick-local voxel coordinates base + t * d, t in mm.
struct RayFrame {
  double base[3], d[3];
  double step;
  // Empty-space scan stride (1 or 4): a probed point whose cell is at empty distance >= 2 is
  // followed by stride - 1 points that are transparent too (see scan_transparent).
  int probe_stride;
};

// 4 when a point at empty distance d >= 2 guarantees the 3 points after it transparent (distance
// d lets the ray travel d - 1 voxels through transparent cells, `reach` voxels per lattice step
// along its dominant axis; the margin keeps float rounding of positions on the safe side), else 1.
// (Stride 2 at half-voxel steps was measured slower: the points it leaves unresolved start more
// chunks than the probe saves.)
inline int probe_stride(double reach) {
  const double margin = 1e-3;  // voxels
  return 3.0 * reach + margin <= 1.0 ? 4 : 1;
}

// Frame r at lattice step `step` (mm), its probe stride with it.
inline void set_step(RayFrame& r, double step) {
  r.step = step;
  r.probe_stride = probe_stride(
      std::max({std::abs(step * r.d[0]), std::abs(step * r.d[1]), std::abs(step * r.d[2])}));
}

// The lattice data of one chunk, by lane (lane j = lattice point k + j).
struct alignas(64) ChunkLanes {
  float value[kLanes];
  // Trilinear: the cell and the weights (the gradient's); nearest: the nearest voxel (its
  // gradient is the sample's).
  float wx[kLanes], wy[kLanes], wz[kLanes];
  int32_t cell[kLanes];
  int32_t voxel[kLanes];
  // Pre-integrated: table index i * n + j of the segment starting at this lane and the weights
  // on i + 1 and j + 1; post-classified: entry i of its front sample and the weight on i + 1.
  int32_t entry[kLanes];
  float wa[kLanes], wb[kLanes];
  // Filled for the lanes being shaded: premultiplied colour and opacity, then the shading
  // factors C' = gain * C + specular_gain * alpha.
  float rgba[4 * kLanes];
  float gain[kLanes], specular_gain[kLanes];
};

// Positions along one axis for lattice points k .. k + 15, clamped to the volume's domain.
[[gnu::always_inline]] inline __m512 lane_coordinates(const RayFrame& r, int a, __m512d t_lo,
                                                     __m512d t_hi, const VectorBrick& b) {
  const __m512d d = _mm512_set1_pd(r.d[a]), o = _mm512_set1_pd(r.base[a]);
  const __m256 lo = _mm512_cvtpd_ps(_mm512_fmadd_pd(t_lo, d, o));
  const __m256 hi = _mm512_cvtpd_ps(_mm512_fmadd_pd(t_hi, d, o));
  const __m512 q = _mm512_insertf32x8(_mm512_castps256_ps512(lo), hi, 1);
  return _mm512_min_ps(_mm512_max_ps(q, b.lo[a]), b.hi[a]);
}

[[gnu::always_inline]] inline __m512 lerp(__m512 w, __m512 a, __m512 b) {
  return _mm512_fmadd_ps(w, _mm512_sub_ps(b, a), a);
}
[[gnu::always_inline]] inline __m128 lerp(__m128 w, __m128 a, __m128 b) {
  return _mm_fmadd_ps(w, _mm_sub_ps(b, a), a);
}

// Lattice points k .. k + 15 located in the brick: cells and trilinear weights by lane.
struct LaneCells {
  __m512i cell;
  __m512 w[3];
};

// Lane j holds lattice point k + j * Stride.
template <int Stride = 1>
[[gnu::always_inline]] inline LaneCells locate_lanes(const VectorBrick& b, const RayFrame& r,
                                                     int64_t k) {
  constexpr double s = Stride;
  const __m512d kd = _mm512_set1_pd(double(k)), step = _mm512_set1_pd(r.step);
  const __m512d t_lo = _mm512_mul_pd(
      _mm512_add_pd(kd, _mm512_setr_pd(0, s, 2 * s, 3 * s, 4 * s, 5 * s, 6 * s, 7 * s)), step);
  const __m512d t_hi = _mm512_mul_pd(
      _mm512_add_pd(kd,
                    _mm512_setr_pd(8 * s, 9 * s, 10 * s, 11 * s, 12 * s, 13 * s, 14 * s, 15 * s)),
      step);
  LaneCells c;
  __m512i i[3];
  for (int a = 0; a < 3; ++a) {
    const __m512 q = lane_coordinates(r, a, t_lo, t_hi, b);
    i[a] = _mm512_min_epi32(_mm512_cvttps_epi32(q), b.max_cell[a]);
    c.w[a] = _mm512_sub_ps(q, _mm512_cvtepi32_ps(i[a]));
  }
  c.cell = _mm512_add_epi32(
      _mm512_add_epi32(_mm512_mullo_epi32(i[2], b.vsxy), _mm512_mullo_epi32(i[1], b.vsx)), i[0]);
  return c;
}

// Empty-space distances of the lanes' cells (0: not transparent).
[[gnu::always_inline]] inline __m512i lane_distances(const VectorBrick& b, const LaneCells& c) {
  return _mm512_and_si512(_mm512_i32gather_epi32(c.cell, b.empty, 1), _mm512_set1_epi32(0xFF));
}

// Transparency of the lattice points k .. k + points - 1, points <= 64 (bit j set: point k + j's
// front cell is exactly transparent; clear: it is not, or might not be). Positions depend on the
// lattice index only, so the groups are independent of each other and of the ray's progress: the
// scan runs at load throughput, where a chain of leaps, each waiting for the distance it reads,
// would run at load latency. With stride S > 1 only every S-th point is probed; the S - 1 points
// after a probed point at empty distance >= 2 are transparent too, the others are left clear
// (the chunk that then starts there tests its points exactly, so nothing is miscounted).
constexpr int kScanPoints = 64;

template <int Stride>
[[gnu::always_inline]] inline uint64_t scan_strided(const VectorBrick& b, const RayFrame& r,
                                                    int64_t k, int points) {
  constexpr int span = Stride * kLanes;
  // Bit j of every Stride-th position, from bit 0.
  static_assert(Stride == 1 || Stride == 4);
  constexpr uint64_t lanes_mask = Stride == 1 ? ~0ull : 0x1111111111111111ull;
  uint64_t transparent = 0;
  for (int g = 0; g * span < points; ++g) {
    const __m512i distance = lane_distances(b, locate_lanes<Stride>(b, r, k + g * span));
    const uint32_t probed = _mm512_test_epi32_mask(distance, distance);
    uint64_t bits = _pdep_u64(probed, lanes_mask);
    if constexpr (Stride > 1) {
      const uint32_t far = _mm512_cmpgt_epi32_mask(distance, _mm512_set1_epi32(1));
      const uint64_t followers = _pdep_u64(far, lanes_mask);
      for (int j = 1; j < Stride; ++j) bits |= followers << j;
    }
    transparent |= bits << (g * span);
  }
  return transparent;
}

[[gnu::always_inline]] inline uint64_t scan_transparent(const VectorBrick& b, const RayFrame& r,
                                                        int64_t k, int points) {
  return r.probe_stride == 4 ? scan_strided<4>(b, r, k, points) : scan_strided<1>(b, r, k, points);
}

// The pre-integration table's non-zero test of cells (ia, ib), from the bit array (a gather) ...
[[gnu::always_inline]] inline uint32_t nonzero_by_bits(const VectorBrick& b, __m512i ia,
                                                       __m512i ib) {
  const __m512i cell = _mm512_add_epi32(_mm512_mullo_epi32(ia, b.vn1), ib);
  const __m512i words = _mm512_i32gather_epi32(_mm512_srli_epi32(cell, 5), b.cell_bits, 4);
  const __m512i bits = _mm512_srlv_epi32(words, _mm512_and_si512(cell, _mm512_set1_epi32(31)));
  return _mm512_test_epi32_mask(bits, _mm512_set1_epi32(1));
}

// ... or from the value-interval reach (a byte permute in registers: no memory on the path).
[[gnu::always_inline]] inline uint32_t nonzero_by_reach(const VectorBrick& b, __m512i ia,
                                                        __m512i ib) {
  const __m512i lo = _mm512_min_epi32(ia, ib), hi = _mm512_max_epi32(ia, ib);
  // lo < 256, so each lane's low byte indexes the 256-byte table (bit 7 picks the half); the
  // other bytes index entry 0 and are masked off.
  const __m512i low_half = _mm512_permutex2var_epi8(b.reach[0], lo, b.reach[1]);
  const __m512i high_half = _mm512_permutex2var_epi8(b.reach[2], lo, b.reach[3]);
  const __mmask64 upper = _mm512_test_epi8_mask(lo, _mm512_set1_epi8(char(0x80)));
  const __m512i reach =
      _mm512_and_si512(_mm512_mask_blend_epi8(upper, low_half, high_half), _mm512_set1_epi32(0xFF));
  return _mm512_cmpge_epi32_mask(hi, reach);
}

// The values of the located lanes, kept in `lanes` with what their gradients need. Trilinear:
// the cell's eight corners. Nearest: the voxel nearest each position, rounding half up on every
// axis on the same weights as nearest_index in raycaster.cpp, one gather for all lanes.
template <Interpolation I>
[[gnu::always_inline]] inline __m512 sample_values(const VectorBrick& b, const LaneCells& c,
                                                   ChunkLanes& lanes) {
  const __m512* w = c.w;
  if constexpr (I == Interpolation::Nearest) {
    const __m512 half = _mm512_set1_ps(0.5f);
    __m512i voxel = c.cell;
    voxel = _mm512_mask_add_epi32(voxel, _mm512_cmp_ps_mask(w[0], half, _CMP_GE_OQ), voxel,
                                  _mm512_set1_epi32(1));
    voxel = _mm512_mask_add_epi32(voxel, _mm512_cmp_ps_mask(w[1], half, _CMP_GE_OQ), voxel,
                                  b.vsx);
    voxel = _mm512_mask_add_epi32(voxel, _mm512_cmp_ps_mask(w[2], half, _CMP_GE_OQ), voxel,
                                  b.vsxy);
    _mm512_store_si512(lanes.voxel, voxel);
    return _mm512_i32gather_ps(voxel, b.scalar, 4);
  } else {
    const float* s = b.scalar;
    const int sx = b.sx, sxy = b.sxy;
    // Each x-pair of corners is one 8-byte gather element: half the loads of gathering floats.
    const __m256i cell_lo = _mm512_castsi512_si256(c.cell);
    const __m256i cell_hi = _mm512_extracti64x4_epi64(c.cell, 1);
    const __m512i even =
        _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    const __m512i odd =
        _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    auto x_lerp = [&](int offset) {
      const __m512 lo = _mm512_castpd_ps(_mm512_i32gather_pd(cell_lo, s + offset, 4));
      const __m512 hi = _mm512_castpd_ps(_mm512_i32gather_pd(cell_hi, s + offset, 4));
      return lerp(w[0], _mm512_permutex2var_ps(lo, even, hi), _mm512_permutex2var_ps(lo, odd, hi));
    };
    const __m512 c00 = x_lerp(0);
    const __m512 c10 = x_lerp(sx);
    const __m512 c01 = x_lerp(sxy);
    const __m512 c11 = x_lerp(sxy + sx);
    _mm512_store_ps(lanes.wx, w[0]);
    _mm512_store_ps(lanes.wy, w[1]);
    _mm512_store_ps(lanes.wz, w[2]);
    _mm512_store_si512(lanes.cell, c.cell);
    return lerp(w[2], lerp(w[1], c00, c10), lerp(w[1], c01, c11));
  }
}

// The located lanes' values and the classification's test of segments k .. k + 14 (segment j
// runs from lane j to lane j + 1): the mask of segments that may be visible (a superset;
// table_lookup's opacity decides). Pre-integrated: the table's non-zero cells. Post-classified:
// the front sample's block of entries (PostClassificationTable::visible_blocks), a byte
// permute in registers: lerping its two entries' opacities for every lane took two gathers per
// chunk (measured: 423 against 364 CPU ms per head CT frame, kernel/render/README.md).
template <Interpolation I, Classification K>
[[gnu::always_inline]] inline uint32_t sample_lanes(const VectorBrick& b, const LaneCells& c,
                                                    ChunkLanes& lanes) {
  const __m512 value = sample_values<I>(b, c, lanes);
  const __m512 fa = _mm512_mul_ps(value, b.scale);
  const __m512i ia = _mm512_min_epi32(_mm512_cvttps_epi32(fa), b.max_entry);
  const __m512 wa = _mm512_sub_ps(fa, _mm512_cvtepi32_ps(ia));
  _mm512_store_ps(lanes.value, value);
  _mm512_store_ps(lanes.wa, wa);
  if constexpr (K == Classification::PostClassification) {
    _mm512_store_si512(lanes.entry, ia);
    // Block j < 512 is bit j % 8 of byte j / 8; each lane's low byte indexes the 64 bytes (the
    // others index byte 0 and are masked off).
    const __m512i block = _mm512_srl_epi32(ia, b.post_shift);
    const __m512i bytes = _mm512_and_si512(
        _mm512_permutexvar_epi8(_mm512_srli_epi32(block, 3), b.post_any), _mm512_set1_epi32(0xFF));
    const __m512i bits =
        _mm512_srlv_epi32(bytes, _mm512_and_si512(block, _mm512_set1_epi32(7)));
    return _mm512_test_epi32_mask(bits, _mm512_set1_epi32(1));
  } else {
    const __m512i next =
        _mm512_setr_epi32(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 15);
    const __m512 fb = _mm512_mul_ps(_mm512_permutexvar_ps(next, value), b.scale);
    const __m512i ib = _mm512_min_epi32(_mm512_cvttps_epi32(fb), b.max_entry);
    const uint32_t nonzero =
        b.by_reach ? nonzero_by_reach(b, ia, ib) : nonzero_by_bits(b, ia, ib);
    _mm512_store_si512(lanes.entry, _mm512_add_epi32(_mm512_mullo_epi32(ia, b.vn), ib));
    _mm512_store_ps(lanes.wb, _mm512_sub_ps(fb, _mm512_cvtepi32_ps(ib)));
    return nonzero;
  }
}

// Table lookup of the segment starting at lane j: premultiplied colour and opacity.
// Pre-integrated: bilinear in the 2D table; post-classified: linear between the front sample's
// two entries (classify<PostClassification>).
template <Classification K>
[[gnu::always_inline]] inline __m128 table_lookup(const VectorBrick& b, const ChunkLanes& lanes,
                                                  int j) {
  const float* e = &b.rgba[lanes.entry[j]].r;
  if constexpr (K == Classification::PostClassification)
    return lerp(_mm_set1_ps(lanes.wa[j]), _mm_loadu_ps(e), _mm_loadu_ps(e + 4));
  const int row = 4 * b.n;
  const __m128 wb = _mm_set1_ps(lanes.wb[j]);
  const __m128 x0 = lerp(wb, _mm_loadu_ps(e), _mm_loadu_ps(e + 4));
  const __m128 x1 = lerp(wb, _mm_loadu_ps(e + row), _mm_loadu_ps(e + row + 4));
  return lerp(_mm_set1_ps(lanes.wa[j]), x0, x1);
}

// Unit directions of eight octahedral16 gradients, by component.
struct Directions {
  __m256 x, y, z;
};

// Octahedral16 codes (q[0] in the low and q[1] in the high 16 bits of each 32-bit lane) decoded
// as decode_octahedral16 (brick.cpp) decodes one, with its arithmetic: the same divisions, fold
// and square root, and its sum of squares as GCC contracts it, fma(z, z, fma(u, u, v * v)), so
// that the floats are the same. The zero code gives a zero vector.
[[gnu::always_inline]] inline Directions decode_octahedral(__m256i q) {
  const __m256 one = _mm256_set1_ps(1.0f), code_max = _mm256_set1_ps(32767.0f);
  const __m256 sign = _mm256_set1_ps(-0.0f), zero = _mm256_setzero_ps();
  const __m256i qu = _mm256_srai_epi32(_mm256_slli_epi32(q, 16), 16);
  const __m256i qv = _mm256_srai_epi32(q, 16);
  __m256 u = _mm256_div_ps(_mm256_cvtepi32_ps(qu), code_max);
  __m256 v = _mm256_div_ps(_mm256_cvtepi32_ps(qv), code_max);
  const __m256 au = _mm256_andnot_ps(sign, u), av = _mm256_andnot_ps(sign, v);
  const __m256 z = _mm256_sub_ps(_mm256_sub_ps(one, au), av);
  // The lower half folded over the diagonals: (1 - |v|) sign(u), (1 - |u|) sign(v), where
  // sign(x) is -1 for x < 0 and 1 otherwise (so a sign flip, exact).
  const __mmask8 fold = _mm256_cmp_ps_mask(z, zero, _CMP_LT_OQ);
  const __m256 fu = _mm256_mask_xor_ps(_mm256_sub_ps(one, av),
                                       _mm256_cmp_ps_mask(u, zero, _CMP_LT_OQ),
                                       _mm256_sub_ps(one, av), sign);
  const __m256 fv = _mm256_mask_xor_ps(_mm256_sub_ps(one, au),
                                       _mm256_cmp_ps_mask(v, zero, _CMP_LT_OQ),
                                       _mm256_sub_ps(one, au), sign);
  u = _mm256_mask_blend_ps(fold, u, fu);
  v = _mm256_mask_blend_ps(fold, v, fv);
  const __m256 inv =
      _mm256_div_ps(one, _mm256_sqrt_ps(_mm256_fmadd_ps(z, z, _mm256_fmadd_ps(u, u,
                                                                               _mm256_mul_ps(v, v)))));
  const __mmask8 direction =
      __mmask8(~_mm256_cmpeq_epi32_mask(qu, _mm256_set1_epi32(kOctahedralZero)));
  return {_mm256_maskz_mul_ps(direction, u, inv), _mm256_maskz_mul_ps(direction, v, inv),
          _mm256_maskz_mul_ps(direction, z, inv)};
}

// Lane 0 of `d` as (x, y, z) in the low three floats.
[[gnu::always_inline]] inline __m128 lane0_direction(const Directions& d) {
  const __m128 xy = _mm_unpacklo_ps(_mm256_castps256_ps128(d.x), _mm256_castps256_ps128(d.y));
  return _mm_movelh_ps(xy, _mm256_castps256_ps128(d.z));
}

// The gradient at lane j (x, y, z in the low three floats): trilinear, or the nearest voxel's
// (never the back sample's: a segment is shaded at its front), from the brick's encoding G:
// float32, or Int16 codes interpolated as numbers and scaled once, in the scalar marcher's order
// (gradient_at in raycaster.cpp), so the floats are the same.
//
// Whole 16-byte loads, the floats or codes past x, y, z ignored (lane-wise arithmetic keeps them
// out of x, y and z): the next voxel's, or the brick's padding after its last voxel
// (Brick::kDataPadding, Brick::kCodePadding). Loads masked to three floats took 8 % more of a
// head CT frame on AMD Zen 5 (kernel/render/README.md). One load of codes holds a corner and
// its +x neighbour (6 bytes each).
template <Interpolation I, GradientEncoding G>
[[gnu::always_inline]] inline __m128 gradient_at(const VectorBrick& b, const ChunkLanes& lanes,
                                                 int j) {
  constexpr bool kNearest = I == Interpolation::Nearest;
  const int64_t at = kNearest ? lanes.voxel[j] : lanes.cell[j];
  const int64_t sx = b.sx, sxy = b.sxy;
  if constexpr (G == GradientEncoding::Octahedral16) {
    const int16_t* c = b.codes + 2 * at;
    if constexpr (kNearest) {
      int32_t code;
      std::memcpy(&code, c, sizeof code);
      return lane0_direction(decode_octahedral(_mm256_set1_epi32(code)));
    } else {
      // The eight corners' codes, an x-pair in each 8-byte load: lanes c000, c100, c010, c110,
      // c001, c101, c011, c111.
      auto pair = [&](int64_t offset) {
        return _mm_loadl_epi64(reinterpret_cast<const __m128i*>(c + 2 * offset));
      };
      const __m128i near = _mm_unpacklo_epi64(pair(0), pair(sx));
      const __m128i far = _mm_unpacklo_epi64(pair(sxy), pair(sxy + sx));
      const Directions d = decode_octahedral(_mm256_set_m128i(far, near));
      // Per component the x-lerps c00, c10, c01, c11 (the Float32 branch's, below), then
      // transposed into one (x, y, z) register each for its y- and z-lerps.
      const __m256i pairs = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
      const __m128 wx = _mm_set1_ps(lanes.wx[j]), wy = _mm_set1_ps(lanes.wy[j]);
      auto x_lerps = [&](__m256 v) {
        const __m256 split = _mm256_permutevar8x32_ps(v, pairs);
        return lerp(wx, _mm256_castps256_ps128(split), _mm256_extractf128_ps(split, 1));
      };
      __m128 c00 = x_lerps(d.x), c10 = x_lerps(d.y), c01 = x_lerps(d.z), c11 = _mm_setzero_ps();
      _MM_TRANSPOSE4_PS(c00, c10, c01, c11);
      return lerp(_mm_set1_ps(lanes.wz[j]), lerp(wy, c00, c10), lerp(wy, c01, c11));
    }
  } else if constexpr (G == GradientEncoding::Int16) {
    const int16_t* c = b.codes + 3 * at;
    auto pair = [&](int64_t offset, __m128& lo, __m128& hi) {
      const __m128i q = _mm_loadu_si128(reinterpret_cast<const __m128i*>(c + 3 * offset));
      lo = _mm_cvtepi32_ps(_mm_cvtepi16_epi32(q));
      hi = _mm_cvtepi32_ps(_mm_cvtepi16_epi32(_mm_srli_si128(q, 6)));
    };
    __m128 g;
    if constexpr (kNearest) {
      __m128 unused;
      pair(0, g, unused);
    } else {
      const __m128 wx = _mm_set1_ps(lanes.wx[j]), wy = _mm_set1_ps(lanes.wy[j]);
      __m128 lo, hi;
      pair(0, lo, hi);
      const __m128 c00 = lerp(wx, lo, hi);
      pair(sx, lo, hi);
      const __m128 c10 = lerp(wx, lo, hi);
      pair(sxy, lo, hi);
      const __m128 c01 = lerp(wx, lo, hi);
      pair(sxy + sx, lo, hi);
      const __m128 c11 = lerp(wx, lo, hi);
      g = lerp(_mm_set1_ps(lanes.wz[j]), lerp(wy, c00, c10), lerp(wy, c01, c11));
    }
    return _mm_mul_ps(g, b.code_scale);
  } else {
    const float* c = b.gradient + 3 * at;
    if constexpr (kNearest) return _mm_loadu_ps(c);
    auto at3 = [&](int64_t offset) { return _mm_loadu_ps(c + 3 * offset); };
    const __m128 wx = _mm_set1_ps(lanes.wx[j]), wy = _mm_set1_ps(lanes.wy[j]);
    const __m128 c00 = lerp(wx, at3(0), at3(1));
    const __m128 c10 = lerp(wx, at3(sx), at3(sx + 1));
    const __m128 c01 = lerp(wx, at3(sxy), at3(sxy + 1));
    const __m128 c11 = lerp(wx, at3(sxy + sx), at3(sxy + sx + 1));
    return lerp(_mm_set1_ps(lanes.wz[j]), lerp(wy, c00, c10), lerp(wy, c01, c11));
  }
}

// Per-ray compositing state and counts.
struct RayState {
  float cr = 0, cg = 0, cb = 0, T = 1.0f;
  float stop_t;
  float l[3];  // towards the light (the headlight: -direction)
  uint64_t segments = 0, empty = 0, leaps = 0, shaded = 0, visible = 0;
  bool terminated = false;
  int64_t k_stop = 0;  // when terminated: the lattice point after the last segment composited
};

// |dot| / sqrt(g2) on the lanes `lit` (0 elsewhere) within ShadingParams's
// kApproximateCosineError of the exact quotient, clamped to 1: rsqrt14 (relative error below
// 2^-14) and one Newton step y (1.5 - 0.5 g2 y^2), which squares it. A square root and a
// division cost several times these five operations on every core this marcher runs on.
[[gnu::always_inline]] inline __m512 approximate_cosine(__mmask16 lit, __m512 g2, __m512 dot) {
  const __m512 y = _mm512_maskz_rsqrt14_ps(lit, g2);
  const __m512 half_g2 = _mm512_mul_ps(_mm512_set1_ps(0.5f), g2);
  const __m512 refined =
      _mm512_mul_ps(y, _mm512_fnmadd_ps(half_g2, _mm512_mul_ps(y, y), _mm512_set1_ps(1.5f)));
  return _mm512_min_ps(_mm512_set1_ps(1.0f), _mm512_mul_ps(_mm512_abs_ps(dot), refined));
}

// Shading factors of the lanes in `todo`, all at once: Blinn-Phong with the headlight,
// C' = (ambient + diffuse * c) * C + specular * c^power * alpha with c = |n.l|; gain 1 and no
// specular term where the gradient vanishes (so C' == C exactly).
[[gnu::always_inline]] inline void shading_factors(const Marcher& m, const RayState& ray,
                                                   uint32_t todo, __m512 gx, __m512 gy, __m512 gz,
                                                   ChunkLanes& lanes) {
  const ShadingParams& sh = m.ctx.params.shading;
  const __mmask16 active = __mmask16(todo);
  // The scalar marcher's sums as GCC contracts them (x*x + y*y + z*z -> fma(z, z, fma(x, x, y*y))).
  const __m512 g2 = _mm512_fmadd_ps(gz, gz, _mm512_fmadd_ps(gx, gx, _mm512_mul_ps(gy, gy)));
  const __m512 dot = _mm512_fmadd_ps(
      gz, _mm512_set1_ps(ray.l[2]),
      _mm512_fmadd_ps(gx, _mm512_set1_ps(ray.l[0]), _mm512_mul_ps(gy, _mm512_set1_ps(ray.l[1]))));
  const __mmask16 lit = _mm512_mask_cmp_ps_mask(active, g2, _mm512_set1_ps(1e-20f), _CMP_GT_OQ);
  const __m512 cosine = m.approximate_cosine ? approximate_cosine(lit, g2, dot)
                                             : _mm512_maskz_div_ps(lit, _mm512_abs_ps(dot),
                                                                   _mm512_maskz_sqrt_ps(lit, g2));
  __m512 power;
  if (m.power_int >= 0) {
    __m512 result = _mm512_set1_ps(1.0f), base = cosine;
    for (int e = m.power_int; e; e >>= 1) {
      if (e & 1) result = _mm512_mul_ps(result, base);
      base = _mm512_mul_ps(base, base);
    }
    power = result;
  } else {
    alignas(64) float c[kLanes];
    _mm512_store_ps(c, cosine);
    for (int j = 0; j < kLanes; ++j) c[j] = std::pow(c[j], sh.power);
    power = _mm512_load_ps(c);
  }
  const __m512 gain = _mm512_mask_blend_ps(
      lit, _mm512_set1_ps(1.0f),
      _mm512_fmadd_ps(_mm512_set1_ps(sh.diffuse), cosine, _mm512_set1_ps(sh.ambient)));
  const __m512 specular = _mm512_maskz_mul_ps(lit, _mm512_set1_ps(sh.specular), power);
  _mm512_store_ps(lanes.gain, gain);
  _mm512_store_ps(lanes.specular_gain, specular);
}

// Shades, in ray order, the chunk's lanes in `todo` (segments that need the table's bilinear
// lookup or, without shading skip, a gradient) and composites the visible ones. Returns the lane
// the ray terminated at, or -1.
template <Interpolation I, Classification K, bool Shade, Termination Term, GradientEncoding G>
[[gnu::always_inline]] inline int shade_chunk(const VectorBrick& b, const Marcher& m,
                                              ChunkLanes& lanes, uint32_t todo, uint32_t nonzero,
                                              RayState& ray) {
  const bool skip = m.ctx.params.shading_skip;
  // The table lookups and gradients first, independent of each other (the gradients gathered
  // into registers by lane: a round trip through memory would stall on store forwarding) ...
  __m512 gx = _mm512_setzero_ps(), gy = gx, gz = gx;
  for (uint32_t left = todo; left;) {
    const int j = std::countr_zero(left);
    left &= left - 1;
    const __m128 c = nonzero >> j & 1u ? table_lookup<K>(b, lanes, j) : _mm_setzero_ps();
    _mm_store_ps(&lanes.rgba[4 * j], c);
    if (Shade) {
      const __m128 g = gradient_at<I, G>(b, lanes, j);
      const __mmask16 lane = __mmask16(1u << j);
      gx = _mm512_mask_broadcastss_ps(gx, lane, g);
      gy = _mm512_mask_broadcastss_ps(gy, lane, _mm_movehdup_ps(g));
      gz = _mm512_mask_broadcastss_ps(gz, lane, _mm_movehl_ps(g, g));
    }
  }
  // ... then the shading of all of them at once ...
  if (Shade) shading_factors(m, ray, todo, gx, gy, gz, lanes);
  // ... then compositing in ray order.
  while (todo) {
    const int j = std::countr_zero(todo);
    todo &= todo - 1;
    const float* c = &lanes.rgba[4 * j];
    const float a = c[3];
    const bool visible = a > 0.0f;
    if (Shade && (visible || !skip)) ++ray.shaded;
    if (visible) {
      ++ray.visible;
      float r = c[0], g = c[1], bl = c[2];
      if (Shade) {
        const float gain = lanes.gain[j], spec = lanes.specular_gain[j] * a;
        r = gain * r + spec;
        g = gain * g + spec;
        bl = gain * bl + spec;
      }
      ray.cr += ray.T * r;
      ray.cg += ray.T * g;
      ray.cb += ray.T * bl;
      ray.T *= 1.0f - a;
      if constexpr (Term != Termination::Off) {
        if (ray.T <= ray.stop_t) {
          if (ray.T <= m.opaque_t) ray.T = 0.0f;
          return j;
        }
      } else if (ray.T <= ray.stop_t) {
        return j;  // no stop: only the level of detail's switch (stop_t -1 without it)
      }
    }
  }
  return -1;
}

// The transparency bits of the window of lattice points starting at k (up to 64, before k_end).
[[gnu::always_inline]] inline uint64_t scan_window(const VectorBrick& b, const RayFrame& r,
                                                   int64_t k, int64_t k_end) {
  return b.empty ? scan_transparent(b, r, k, int(std::min<int64_t>(kScanPoints, k_end - k))) : 0;
}

// Finds, from lattice point k on, the next point whose front cell is not transparent (k_end if
// none), counting the transparent points passed in `passed` and the windows it scans in
// `windows` (this marcher's empty leaps, WorkCounters::empty_leaps).
class EmptySkipper {
 public:
  EmptySkipper(const VectorBrick& b, const RayFrame& r, int64_t k_end, uint64_t& windows)
      : b_(b), r_(r), k_end_(k_end), windows_(windows) {}

  // Takes the scan of the window starting at k (scan_window's result) as already done.
  void seed(int64_t k, uint64_t transparent) {
    window_ = k;
    window_end_ = std::min(k_end_, k + kScanPoints);
    transparent_ = transparent;
  }

  // The exact transparency of points k .. k + count - 1 when the current window holds it.
  bool known(int64_t k, int count, uint32_t& transparent) const {
    if (!b_.empty || r_.probe_stride != 1 || k < window_ || k + count > window_end_) return false;
    transparent = uint32_t(transparent_ >> (k - window_));
    return true;
  }

  int64_t next_occupied(int64_t k, uint64_t& passed) {
    passed = 0;
    if (!b_.empty) return k;
    while (k < k_end_) {
      if (k >= window_end_) {
        window_ = k;
        seed(k, scan_window(b_, r_, k, k_end_));
        ++windows_;
      }
      const int offset = int(k - window_), length = int(window_end_ - window_);
      const uint64_t in_window = length == 64 ? ~0ull : (1ull << length) - 1ull;
      const uint64_t occupied = in_window & ~((1ull << offset) - 1ull) & ~transparent_;
      if (occupied) {
        const int64_t next = window_ + std::countr_zero(occupied);
        passed += uint64_t(next - k);
        return next;
      }
      passed += uint64_t(window_end_ - k);
      k = window_end_;
    }
    return k_end_;
  }

 private:
  const VectorBrick& b_;
  const RayFrame& r_;
  int64_t k_end_;
  uint64_t& windows_;
  // The scanned window of lattice points [window_, window_end_) and their transparency bits.
  int64_t window_ = 0, window_end_ = 0;
  uint64_t transparent_ = 0;
};

// One chunk of up to 15 segments from lattice point k, resolved and waiting to be shaded.
struct Chunk {
  int64_t k;
  int count;
  uint32_t valid, nonempty, nonzero;
};

template <Interpolation I, Classification K>
[[gnu::always_inline]] inline Chunk resolve_chunk(const VectorBrick& b, const RayFrame& r,
                                                  int64_t k, int64_t k_end,
                                                  const EmptySkipper& skipper, ChunkLanes& lanes) {
  Chunk c;
  c.k = k;
  c.count = int(std::min<int64_t>(kChunkSegments, k_end - k));
  c.valid = (1u << c.count) - 1u;
  const LaneCells cells = locate_lanes(b, r, k);
  c.nonempty = c.valid;
  uint32_t transparent;
  if (skipper.known(k, c.count, transparent)) {
    c.nonempty = c.valid & ~transparent;
  } else if (b.empty) {
    const __m512i distance = lane_distances(b, cells);
    c.nonempty = c.valid & ~uint32_t(_mm512_test_epi32_mask(distance, distance));
  }
  c.nonzero = sample_lanes<I, K>(b, cells, lanes);
  return c;
}

// Marches the lattice points [k, k_end) of one ray through the brick. Software-pipelined: the
// next chunk is resolved (its gathers issued) before the current one is shaded, so the shading's
// data-dependent branches do not hold up the loads of what follows.
template <Interpolation I, Classification K, bool Shade, Termination Term, GradientEncoding G>
[[gnu::always_inline]] inline void march_ray(const VectorBrick& b, const Marcher& m,
                                             const RayFrame& r, int64_t k, int64_t k_end,
                                             uint64_t first_window, RayState& ray) {
  const bool no_skip = Shade && !m.ctx.params.shading_skip;
  ChunkLanes lanes[2];
  int current = 0;
  EmptySkipper skipper(b, r, k_end, ray.leaps);
  skipper.seed(k, first_window);
  uint64_t passed;
  k = skipper.next_occupied(k, passed);
  ray.empty += passed;
  if (k >= k_end) return;
  Chunk c = resolve_chunk<I, K>(b, r, k, k_end, skipper, lanes[current]);
  for (;;) {
    const int64_t k_next = skipper.next_occupied(c.k + c.count, passed);
    const bool more = k_next < k_end;
    Chunk next{};
    if (more) next = resolve_chunk<I, K>(b, r, k_next, k_end, skipper, lanes[current ^ 1]);
    const uint32_t todo = no_skip ? c.nonempty : c.nonempty & c.nonzero;
    const int stop = shade_chunk<I, K, Shade, Term, G>(b, m, lanes[current], todo, c.nonzero, ray);
    if (stop >= 0) {
      const uint32_t done = (2u << stop) - 1u;
      ray.segments += uint64_t(std::popcount(c.nonempty & done));
      ray.empty += uint64_t(std::popcount(c.valid & ~c.nonempty & done));
      ray.terminated = true;
      ray.k_stop = c.k + stop + 1;
      return;
    }
    ray.segments += uint64_t(std::popcount(c.nonempty));
    ray.empty += uint64_t(std::popcount(c.valid & ~c.nonempty)) + passed;
    if (!more) return;
    c = next;
    current ^= 1;
  }
}

VectorBrick vector_brick(const Marcher& m) {
  const BrickView& v = m.view;
  VectorBrick b;
  b.scalar = v.scalar;
  b.gradient = v.gradient;
  b.codes = m.brick.gradient_encoding != GradientEncoding::Float32 ? v.gradient_codes : nullptr;
  b.code_scale = _mm_set1_ps(v.gradient_scale);
  b.empty = v.empty;
  b.cell_bits = m.cls.cell_bits;
  b.by_reach = m.cls.cell_reach != nullptr;
  for (int q = 0; q < 4; ++q)
    b.reach[q] =
        b.by_reach ? _mm512_loadu_si512(m.cls.cell_reach + 64 * q) : _mm512_setzero_si512();
  b.rgba = m.cls.rgba;
  b.post_any = _mm512_setzero_si512();
  b.post_shift = _mm_setzero_si128();
  if (m.cls.post) {
    b.post_any = _mm512_loadu_si512(m.cls.post->visible_blocks().data());
    b.post_shift = _mm_cvtsi32_si128(m.cls.post->block_shift());
  }
  b.sx = v.sx;
  b.sy = v.sy;
  b.sz = v.sz;
  b.sxy = int(v.sxy);
  b.n = m.cls.n;
  const int dims[3] = {v.sx, v.sy, v.sz};
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = _mm512_set1_ps(v.lo[a]);
    b.hi[a] = _mm512_set1_ps(v.hi[a]);
    b.max_cell[a] = _mm512_set1_epi32(dims[a] - 2);
  }
  const Box3i& occupied = m.brick.occupied;
  b.none_occupied = occupied.empty();
  for (int a = 0; a < 3; ++a) {
    const double shift = double(m.brick.stored.lo[a]);
    b.occupied_lo[a] = shift + double(occupied.lo[a]) - kOccupiedMargin;
    b.occupied_hi[a] = shift + double(occupied.hi[a]) + kOccupiedMargin;
  }
  b.vsx = _mm512_set1_epi32(v.sx);
  b.vsxy = _mm512_set1_epi32(int(v.sxy));
  b.scale = _mm512_set1_ps(m.cls.scale);
  b.max_entry = _mm512_set1_epi32(m.cls.n - 2);
  b.vn = _mm512_set1_epi32(m.cls.n);
  b.vn1 = _mm512_set1_epi32(m.cls.n - 1);
  return b;
}

// Eight pixels' rays against the brick at once: the slab test and the lattice range, with the
// scalar code's exact arithmetic (same divisions, same ceil and corrections).
struct alignas(64) LaneRays {
  double o[3][8], d[3][8];  // voxel coordinates
  double dir[3][8];          // unit direction, mm
  int64_t k0[8], k_end[8];
  // The part of [k0, k_end) inside the brick's occupied box (clip_lanes): [first, stop).
  int64_t first[8], stop[8];
  double t_out[8];  // where the ray leaves the brick (the coarse lattice's end)
};

// First lattice index k >= 0 with k * step >= t, by lane (first_index_at_or_after), for the
// active lanes (others: garbage; a ray that misses may have a t too large to count to).
[[gnu::always_inline]] inline __m512d first_lattice_index(__mmask8 active, __m512d t, double step,
                                                          double inv_step) {
  const __m512d vstep = _mm512_set1_pd(step), one = _mm512_set1_pd(1.0);
  const __mmask8 positive = _mm512_mask_cmp_pd_mask(active, t, _mm512_setzero_pd(), _CMP_GT_OQ);
  __m512d k = _mm512_maskz_roundscale_pd(positive, _mm512_mul_pd(t, _mm512_set1_pd(inv_step)),
                                         _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC);
  for (;;) {
    const __mmask8 down = _mm512_mask_cmp_pd_mask(
        _mm512_mask_cmp_pd_mask(positive, k, _mm512_setzero_pd(), _CMP_GT_OQ),
        _mm512_mul_pd(_mm512_sub_pd(k, one), vstep), t, _CMP_GE_OQ);
    if (!down) break;
    k = _mm512_mask_sub_pd(k, down, k, one);
  }
  for (;;) {
    const __mmask8 up = _mm512_mask_cmp_pd_mask(positive, _mm512_mul_pd(k, vstep), t, _CMP_LT_OQ);
    if (!up) break;
    k = _mm512_mask_add_pd(k, up, k, one);
  }
  return k;
}

// The lanes of `lanes` whose rays cross the box [lo, hi) (voxel coordinates), and where: t in
// [t_in, t_out), by the scalar slab_interval's arithmetic.
[[gnu::always_inline]] inline __mmask8 slab_lanes(const LaneRays& lr, __mmask8 lanes,
                                                  const double lo[3], const double hi[3],
                                                  __m512d& t_in, __m512d& t_out) {
  t_in = _mm512_set1_pd(-1e300);
  t_out = _mm512_set1_pd(1e300);
  __mmask8 hit = lanes;
  for (int a = 0; a < 3; ++a) {
    const __m512d o = _mm512_load_pd(lr.o[a]), d = _mm512_load_pd(lr.d[a]);
    const __m512d vlo = _mm512_set1_pd(lo[a]), vhi = _mm512_set1_pd(hi[a]);
    const __mmask8 parallel = _mm512_cmp_pd_mask(d, _mm512_setzero_pd(), _CMP_EQ_OQ);
    // A ray parallel to the slab must start inside it; that axis then bounds nothing.
    const __mmask8 inside = _mm512_cmp_pd_mask(o, vlo, _CMP_GE_OQ) &
                            _mm512_cmp_pd_mask(o, vhi, _CMP_LT_OQ);
    hit &= __mmask8(~parallel | inside);
    const __mmask8 crossing = __mmask8(~parallel);
    const __m512d t0 = _mm512_maskz_div_pd(crossing, _mm512_sub_pd(vlo, o), d);
    const __m512d t1 = _mm512_maskz_div_pd(crossing, _mm512_sub_pd(vhi, o), d);
    const __mmask8 swap = _mm512_cmp_pd_mask(t0, t1, _CMP_GT_OQ);
    t_in = _mm512_mask_max_pd(t_in, crossing, t_in, _mm512_mask_blend_pd(swap, t0, t1));
    t_out = _mm512_mask_min_pd(t_out, crossing, t_out, _mm512_mask_blend_pd(swap, t1, t0));
  }
  return hit & _mm512_cmp_pd_mask(t_in, t_out, _CMP_LT_OQ);
}

// Returns the lanes (of the first n) whose rays own lattice points in the brick.
[[gnu::always_inline]] inline uint32_t intersect_lanes(const Marcher& m, LaneRays& lr, int n) {
  __m512d t_in, t_out;
  __mmask8 hit = slab_lanes(lr, __mmask8((1u << n) - 1u), m.brick.domain_lo.data(),
                            m.brick.domain_hi.data(), t_in, t_out);
  if (!hit) return 0;
  const double step = m.ctx.params.step_mm, inv_step = 1.0 / step;
  const __m512i k0 = _mm512_cvtpd_epi64(first_lattice_index(hit, t_in, step, inv_step));
  const __m512i k_end = _mm512_cvtpd_epi64(first_lattice_index(hit, t_out, step, inv_step));
  hit &= _mm512_cmpgt_epi64_mask(k_end, k0);
  _mm512_store_si512(lr.k0, k0);
  _mm512_store_si512(lr.k_end, k_end);
  _mm512_store_pd(lr.t_out, t_out);
  return hit;
}

// Narrows the lattice ranges of the lanes `hit` to the points inside the brick's occupied box
// (widened by kOccupiedMargin), into lr.first and lr.stop; a ray that misses it gets
// first = stop = k_end. The points left out lie in transparent cells, so they are empty
// segments: first - k0 in front of the box, k_end - stop behind it (which a ray that
// terminates in the box does not reach, and the scalar marcher then does not count). Without
// empty-space skipping every point is marched: first = k0, stop = k_end.
[[gnu::always_inline]] inline void clip_lanes(const Marcher& m, const VectorBrick& b,
                                              LaneRays& lr, uint32_t hit) {
  const __m512i k0 = _mm512_load_si512(lr.k0), k_end = _mm512_load_si512(lr.k_end);
  if (!b.empty) {
    _mm512_store_si512(lr.first, k0);
    _mm512_store_si512(lr.stop, k_end);
    return;
  }
  __m512d t_in, t_out;
  const __mmask8 inside =
      b.none_occupied ? 0 : slab_lanes(lr, __mmask8(hit), b.occupied_lo, b.occupied_hi, t_in,
                                       t_out);
  const double step = m.ctx.params.step_mm, inv_step = 1.0 / step;
  __m512i first = k_end, stop = k_end;
  if (inside) {
    const __m512i k_in = _mm512_cvtpd_epi64(first_lattice_index(inside, t_in, step, inv_step));
    const __m512i k_out = _mm512_cvtpd_epi64(first_lattice_index(inside, t_out, step, inv_step));
    const __m512i f = _mm512_min_epi64(k_end, _mm512_max_epi64(k0, k_in));
    first = _mm512_mask_mov_epi64(first, inside, f);
    stop = _mm512_mask_mov_epi64(stop, inside, _mm512_max_epi64(f, _mm512_min_epi64(k_end, k_out)));
  }
  _mm512_store_si512(lr.first, first);
  _mm512_store_si512(lr.stop, stop);
}

template <Interpolation I, Classification K, bool Shade, Termination Term, GradientEncoding G>
void march_brick_vector(const Marcher& m, const TileImage* shared, TileImage& out,
                        WorkCounters& wc) {
  const Camera& cam = *m.ctx.camera;
  const RenderParams& p = m.ctx.params;
  const double step = p.step_mm;
  const Rect& rect = out.rect();
  const VectorBrick b = vector_brick(m);
  MarchTotals totals;
  // Level of detail. The scalar marcher (lod_march in raycaster.cpp) marches a ray at the fine
  // step until its transmittance is at or below its switch, then on to the next coarse lattice
  // point, and from there at the coarse step; this marcher makes the same decisions. It leaves
  // a ray where it gets within a margin over its rounding of the switch (at the stop's check;
  // without termination at a check of its own), which is there or before the scalar marcher's
  // switch, and marches on at the fine step to the coarse lattice point after it. A ray that
  // stops by then, or leaves the brick before that point, would not have gone coarse in the
  // scalar marcher either. One that reaches it clearly below the switch had its scalar switch in
  // the same coarse interval, and goes on coarse here (march_coarse); so do rays dark at their
  // start, from their first coarse point. Only rays within the margin at their start or at the
  // coarse point, undecided, the scalar marcher marches whole (lod_ray).
  const detail::LodRayFn lod_ray = m.coarse ? detail::pick_lod_ray(m) : nullptr;
  const float lod_t = lod_ray ? p.lod_transmittance() : -1.0f;
  constexpr float kSwitchMargin = 1.0f + 1e-4f;  // relative, against ~1e-6 of rounding
  const VectorBrick coarse_b = lod_ray ? vector_brick(*m.coarse) : b;
  const double coarse_step = p.lod_step_mm(), inv_coarse_step = 1.0 / coarse_step;
  // Marches a ray on from lattice point k to k_end of frame r, brick bb (of marcher mm), its
  // empty-space window scanned first as the rows' first pass scans it.
  auto march_on = [&](const VectorBrick& bb, const Marcher& mm, const RayFrame& r, int64_t k,
                      int64_t k_end, RayState& ray) {
    const uint64_t window = bb.empty ? scan_window(bb, r, k, k_end) : 0;
    if (bb.empty) ++ray.leaps;
    march_ray<I, K, Shade, Term, G>(bb, mm, r, k, k_end, window, ray);
  };
  // The coarse remainder of a ray (frame r, leaving the brick at t_out) from fine lattice point
  // `from` (a multiple of the factor), as the scalar marcher's second pass marches it: on the
  // coarse lattice from from / factor to where the ray leaves the brick, with the coarse
  // tables, every point (no occupied box).
  auto march_coarse = [&](RayFrame r, double t_out, int64_t from, RayState& ray) {
    set_step(r, coarse_step);
    const int64_t k0 = from / p.lod_factor;
    const int64_t k_end = first_index_at_or_after(t_out, coarse_step, inv_coarse_step);
    ++totals.coarse;
    if (k0 < k_end) march_on(coarse_b, *m.coarse, r, k0, k_end, ray);
  };
  // A row in two passes: first every ray's setup and first empty-space scan (independent of
  // each other, so their latencies overlap), then the marches.
  struct PendingRay {
    RayFrame r;
    int64_t k0, k_end;
    uint64_t first_window;
    int64_t before, after;  // lattice points left out by clip_lanes
    float stop_t;      // where this marcher leaves the ray: the stop, or the switch with margin
    float real_stop;   // the stop alone
    int64_t full_end;  // k_end before clip_lanes
    double t_out;      // where the ray leaves the brick
    float switch_t;    // level of detail: the scalar marcher's switch
    float shared_t;    // read before the ray
    bool scalar;       // level of detail: marched by lod_ray from its start
    bool start_coarse; // level of detail: coarse from its first coarse point (switch >= 1)
    int64_t full_k0;   // k0 before clip_lanes
    float l[3];
    int x;
  };
  std::vector<PendingRay> pending(size_t(std::max(0, rect.width())));
  for (int y = rect.y0; y < rect.y1; ++y) {
    RgbT* out_row = out.row(y);
    // Indexed by frame x: the shared tile may start left of the frame's column 0.
    const RgbT* shared_row = shared ? shared->row(y) - shared->rect().x0 : nullptr;
    size_t count = 0;
    for (int x0 = rect.x0; x0 < rect.x1; x0 += 8) {
      const int n = std::min(8, rect.x1 - x0);
      LaneRays lr;
      for (int j = 0; j < 8; ++j) {
        const Ray cam_ray = cam.ray(x0 + std::min(j, n - 1), y);
        const double origin[3] = {cam_ray.origin.x, cam_ray.origin.y, cam_ray.origin.z};
        const double dir[3] = {cam_ray.direction.x, cam_ray.direction.y, cam_ray.direction.z};
        for (int a = 0; a < 3; ++a) {
          lr.o[a][j] = origin[a] * m.inv_spacing[a];
          lr.d[a][j] = dir[a] * m.inv_spacing[a];
          lr.dir[a][j] = dir[a];
        }
      }
      const uint32_t lanes_hit = intersect_lanes(m, lr, n);
      if (lanes_hit) clip_lanes(m, b, lr, lanes_hit);
      for (uint32_t hits = lanes_hit; hits; hits &= hits - 1) {
        const int j = std::countr_zero(hits), x = x0 + j;
        float shared_t = 1.0f;
        if (shared_row) {
          // Relaxed: another thread may be blending this pixel; either value gives the same image.
          shared_t = std::atomic_ref<float>(const_cast<float&>(shared_row[x].t))
                         .load(std::memory_order_relaxed);
          if (shared_t == 0.0f && p.skip_opaque) {
            ++totals.skipped;
            continue;
          }
        }
        PendingRay& pr = pending[count++];
        RayFrame& r = pr.r;
        for (int a = 0; a < 3; ++a) {
          r.d[a] = lr.d[a][j];
          r.base[a] = lr.o[a][j] - m.origin_shift[a];
          pr.l[a] = float(-lr.dir[a][j]);
        }
        set_step(r, step);
        pr.k0 = lr.first[j];
        pr.k_end = lr.stop[j];
        pr.before = lr.first[j] - lr.k0[j];
        pr.after = lr.k_end[j] - lr.stop[j];
        pr.full_end = lr.k_end[j];
        pr.full_k0 = lr.k0[j];
        pr.t_out = lr.t_out[j];
        pr.stop_t = Term == Termination::Off        ? -1.0f
                    : Term == Termination::Combined ? m.opaque_t / shared_t
                                                    : m.opaque_t;
        pr.real_stop = pr.stop_t;
        pr.shared_t = shared_t;
        pr.scalar = pr.start_coarse = false;
        if (lod_ray) {
          // The scalar marcher's switch (lod_march): at the ray's start where a node in front
          // found the pixel dark or it is at or above 1; undecided within the margin below 1.
          pr.switch_t = lod_t / shared_t;
          const float leave = pr.switch_t * kSwitchMargin;
          pr.start_coarse = pr.switch_t >= 1.0f || (m.dark && m.dark->test(x, y));
          pr.scalar = !pr.start_coarse && leave >= 1.0f;
          pr.stop_t = std::max(pr.stop_t, leave);
        }
        pr.x = x;
        pr.first_window = 0;
        if (b.empty && pr.k_end > pr.k0 && !pr.scalar && !pr.start_coarse) {
          pr.first_window = scan_window(b, r, pr.k0, pr.k_end);
          ++totals.leaps;  // that first window
        }
      }
    }
    for (size_t i = 0; i < count; ++i) {
      const PendingRay& pr = pending[i];
      RgbT& pixel = out_row[pr.x - rect.x0];
      if (pr.scalar) {
        lod_ray(m, pr.x, y, pr.shared_t, pixel, totals);
        continue;
      }
      RayState ray;
      ray.stop_t = pr.stop_t;
      ray.l[0] = pr.l[0];
      ray.l[1] = pr.l[1];
      ray.l[2] = pr.l[2];
      if (pr.start_coarse) {
        // Fine to the first coarse point, then coarse (lod_march with the switch at the start).
        // The fine points outside the occupied box are empty: those before it always, those
        // after it unless the ray stopped.
        ray.stop_t = pr.real_stop;
        const int64_t coarse_point = round_up(pr.full_k0, p.lod_factor);
        const int64_t fine_end = std::min(coarse_point, pr.full_end);
        const int64_t marched_end = std::min(pr.k_end, fine_end);
        ray.empty += uint64_t(std::max<int64_t>(0, std::min(pr.k0, fine_end) - pr.full_k0));
        if (pr.k0 < marched_end) march_on(b, m, pr.r, pr.k0, marched_end, ray);
        if (!ray.terminated) {
          ray.empty += uint64_t(std::max<int64_t>(0, fine_end - std::max(pr.k0, marched_end)));
          if (coarse_point < pr.full_end) march_coarse(pr.r, pr.t_out, coarse_point, ray);
        }
        totals.add_ray(ray);
        pixel = {ray.cr, ray.cg, ray.cb, ray.T};
        continue;
      }
      if (pr.k_end > pr.k0)
        march_ray<I, K, Shade, Term, G>(b, m, pr.r, pr.k0, pr.k_end, pr.first_window, ray);
      if (ray.terminated && ray.T > pr.real_stop) {
        // Near the switch: on at the fine step to the coarse lattice point after it.
        const int64_t coarse_point = round_up(ray.k_stop, p.lod_factor);
        const int64_t limit = std::min(pr.k_end, coarse_point);
        ray.terminated = false;
        ray.stop_t = pr.real_stop;
        if (ray.k_stop < limit) march_on(b, m, pr.r, ray.k_stop, limit, ray);
        if (!ray.terminated && coarse_point < pr.full_end) {
          // It reaches a coarse point inside the brick. Clearly below the switch there, the
          // scalar marcher switched in the same coarse interval (not before this marcher's
          // first check within the margin, not after the point) and goes coarse from it too:
          // this marcher marches the coarse remainder. Otherwise the scalar marcher marches it.
          if (!(ray.T <= pr.switch_t / kSwitchMargin)) {
            lod_ray(m, pr.x, y, pr.shared_t, pixel, totals);
            continue;
          }
          // The fine points before the occupied box and between it and the coarse point.
          ray.empty += uint64_t(pr.before + std::max<int64_t>(0, coarse_point - pr.k_end));
          march_coarse(pr.r, pr.t_out, coarse_point, ray);
          totals.add_ray(ray);
          pixel = {ray.cr, ray.cg, ray.cb, ray.T};
          continue;
        }
      }
      ray.empty += uint64_t(pr.before + (ray.terminated ? 0 : pr.after));
      totals.add_ray(ray);
      pixel = {ray.cr, ray.cg, ray.cb, ray.T};
    }
  }
  totals.add_to(wc, Shade, I == Interpolation::Nearest, K == Classification::PostClassification);
}

template <Interpolation I, Classification K, bool Shade, GradientEncoding G>
MarchFn pick_termination(Termination t) {
  switch (t) {
    case Termination::Off: return &march_brick_vector<I, K, Shade, Termination::Off, G>;
    case Termination::Private: return &march_brick_vector<I, K, Shade, Termination::Private, G>;
    case Termination::Combined:
      return &march_brick_vector<I, K, Shade, Termination::Combined, G>;
  }
  return nullptr;
}

// Without shading no gradient is read: one instantiation serves every encoding.
template <Interpolation I, Classification K>
MarchFn pick_shading(const RenderParams& p, GradientEncoding g) {
  if (!p.shading.enabled)
    return pick_termination<I, K, false, GradientEncoding::Float32>(p.termination);
  switch (g) {
    case GradientEncoding::Float32:
      return pick_termination<I, K, true, GradientEncoding::Float32>(p.termination);
    case GradientEncoding::Int16:
      return pick_termination<I, K, true, GradientEncoding::Int16>(p.termination);
    case GradientEncoding::Octahedral16:
      return pick_termination<I, K, true, GradientEncoding::Octahedral16>(p.termination);
  }
  return nullptr;
}

template <Interpolation I>
MarchFn pick_classification(const RenderParams& p, GradientEncoding g) {
  return p.classification == Classification::Preintegrated
             ? pick_shading<I, Classification::Preintegrated>(p, g)
             : pick_shading<I, Classification::PostClassification>(p, g);
}

}  // namespace

#pragma GCC pop_options

namespace {

bool cpu_has_avx512() {
  static const bool has =
      __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
      __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512dq") &&
      __builtin_cpu_supports("avx512vbmi") && __builtin_cpu_supports("fma") &&
      __builtin_cpu_supports("bmi2");
  return has;
}

}  // namespace

bool vector_march_supported() { return cpu_has_avx512(); }

const char* vector_march_refusal(const Marcher& m) {
  const RenderParams& p = m.ctx.params;
  // Any interpolation and classification; pre-integrated cells are tested by bits or reach
  // (nonzero_by_bits, nonzero_by_reach).
  if (p.classification == Classification::Preintegrated && !m.cls.cell_bits)
    return "it tests pre-integration cells by their bits, which this table lacks";
  // Lane cell indices are 32-bit.
  const int64_t voxels = int64_t(m.view.sx) * m.view.sy * m.view.sz;
  if (voxels >= std::numeric_limits<int32_t>::max() / 4)
    return "its 32-bit cell indices do not reach every voxel of a brick this large";
  if (!cpu_has_avx512()) return kNoAvx512;
  return nullptr;
}

MarchFn pick_vector_march(const Marcher& m) {
  if (vector_march_refusal(m)) return nullptr;
  const RenderParams& p = m.ctx.params;
  const GradientEncoding g = m.brick.gradient_encoding;
  return p.interpolation == Interpolation::Trilinear
             ? pick_classification<Interpolation::Trilinear>(p, g)
             : pick_classification<Interpolation::Nearest>(p, g);
}

#pragma GCC diagnostic pop

#else

bool vector_march_supported() { return false; }
const char* vector_march_refusal(const Marcher&) { return kNoAvx512; }
MarchFn pick_vector_march(const Marcher&) { return nullptr; }

#endif

}  // namespace sortlast::detail
