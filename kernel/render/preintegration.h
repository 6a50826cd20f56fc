// Classification tables for a fixed segment length (the ray step Delta, mm).
//
// PreintegrationTable: for a segment of length step_mm along which the normalised scalar goes
// linearly from u_f to u_b, the premultiplied colour C and opacity alpha of the emission-
// absorption integral (docs/numerics.md), on an N x N grid of (u_f, u_b) with u = i / (N - 1),
// integrated in double precision with the segment split at every transfer-function knot.
// Lookup is bilinear between grid entries. Invariants: 0 <= alpha <= 1, 0 <= C_i <= alpha,
// alpha(u_f, u_b) == alpha(u_b, u_f), no NaN.
//
// PostClassificationTable: a 1D table for classifying single samples (no pre-integration):
// alpha = 1 - (1 - alpha_tf(u))^(step/L0), C = c(u) * alpha, linear lookup.
//
// Both own their storage; the raycaster reads the raw arrays directly.
#pragma once

#include <cstdint>
#include <array>
#include <string>
#include <vector>

#include "kernel/render/transfer_function.h"

namespace sortlast {

struct Rgba {
  float r = 0, g = 0, b = 0, a = 0;
};

class PreintegrationTable {
 public:
  // tf must be bound to the volume's window. 2 <= N <= 4096; step_mm finite and > 0; otherwise
  // UserError (fields render@table_size, render@step). Rows are built on all hardware threads.
  PreintegrationTable(const TransferFunction& tf, double step_mm, int resolution);

  int resolution() const { return n_; }
  double step_mm() const { return step_mm_; }
  // Entry (front i, back j) lives at index i * N + j.
  const float* alpha_plane() const { return alpha_.data(); }
  const Rgba* entries() const { return rgba_.data(); }
  Rgba entry(int i, int j) const { return rgba_[size_t(i) * n_ + j]; }
  // Cell (i, j), i, j in [0, N-2], at index i * (N-1) + j: 1 unless its four entries all have
  // zero opacity. A zero cell makes any bilinear lookup inside it exactly transparent: the ray
  // caster's cheap test before interpolating.
  const uint8_t* nonzero_cells() const { return nonzero_cells_.data(); }
  // The same cells as bits (cell c is bit c % 32 of word c / 32): (N-1)^2 bits fit in L1, so a
  // vector gather of the test stays cheap.
  const uint32_t* nonzero_cell_bits() const { return nonzero_cell_bits_.data(); }
  // The same cells as value intervals, when N <= 256 and they are exactly that (the usual case: a
  // segment is visible iff the value range it spans meets some opacity): cell (i, j) is non-zero
  // iff max(i, j) >= reach[min(i, j)] (255: never). Empty otherwise. Lets the ray caster test a
  // cell with a register lookup instead of a memory gather.
  const std::vector<uint8_t>& nonzero_cell_reach() const { return nonzero_cell_reach_; }

  // Bilinear lookup at normalised (u_f, u_b) in [0, 1] (clamped; NaN counts as 0). In float:
  // x = u * float(N - 1), i0 = min(int(x), N - 2), weight x - i0 on i0 + 1.
  Rgba lookup(float u_front, float u_back) const;
  // True if every lookup with both values in [u_lo, u_hi] returns zero opacity (O(1): a
  // summed-area table of non-zero entries). Used to cull bricks exactly. Precisely: every entry
  // (i, j) with i, j in [floor(u_lo * (N-1)), ceil(u_hi * (N-1))] (float, clamped) has alpha 0.
  // Reversed bounds are swapped; NaN gives false.
  bool transparent(float u_lo, float u_hi) const;
  // What transparent() answers from, as bytes: N and which entries have non-zero opacity. Two
  // tables with equal keys give equal answers to every transparent() query.
  std::string transparency_key() const;

 private:
  void build_nonzero_cell_reach();
  int n_;
  double step_mm_;
  std::vector<float> alpha_;  // N*N opacity, duplicated from rgba_ for a cheap zero test
  std::vector<Rgba> rgba_;    // N*N premultiplied colour + opacity
  std::vector<uint8_t> nonzero_cells_;  // (N-1)^2: 1 if any corner of bilinear cell (i, j) is non-zero
  std::vector<uint32_t> nonzero_cell_bits_;  // nonzero_cells_ packed, ceil((N-1)^2 / 32) words
  std::vector<uint8_t> nonzero_cell_reach_;  // 256 entries, or empty
  std::vector<int32_t> nonzero_sat_;  // (N+1)^2 summed-area table of (alpha > 0)
};

class PostClassificationTable {
 public:
  // As PreintegrationTable, but 2 <= N <= 65536.
  PostClassificationTable(const TransferFunction& tf, double step_mm, int resolution = 4096);

  int resolution() const { return n_; }
  const Rgba* entries() const { return rgba_.data(); }
  Rgba lookup(float u) const;
  bool transparent(float u_lo, float u_hi) const;  // as PreintegrationTable::transparent
  std::string transparency_key() const;             // as PreintegrationTable's
  // True if entries lo .. hi (0 <= lo <= hi < N) all have zero opacity (O(1)): then a lookup
  // between two of them is exactly transparent.
  bool entries_transparent(int lo, int hi) const {
    return nonzero_prefix_[size_t(hi) + 1] == nonzero_prefix_[size_t(lo)];
  }
  // The entries in at most 512 blocks, for the AVX-512 marcher's test of a chunk's front samples
  // in registers: bit j (word j / 64, bit j % 64) of visible_blocks() is set unless every entry
  // a front sample in block j reads (i and i + 1 for i >> block_shift() == j, i <= N - 2) has
  // zero opacity; block_shift() is the smallest that fits N - 1 entries in 512 blocks (3 for the
  // default 4096). A lerp of two zero opacities is exactly zero, so a clear bit is a transparent
  // segment. Built with the table, once.
  const std::array<uint64_t, 8>& visible_blocks() const { return visible_blocks_; }
  int block_shift() const { return block_shift_; }

 private:
  void build_visible_blocks();
  int n_;
  std::vector<Rgba> rgba_;
  std::vector<int32_t> nonzero_prefix_;  // N+1 prefix counts of (alpha > 0)
  int block_shift_ = 0;
  std::array<uint64_t, 8> visible_blocks_{};
};

// Exact integral of one linear segment (double precision, knot-split adaptive quadrature):
// the value a table entry approximates. Exposed for tests and the reference solver.
struct SegmentIntegral {
  double r, g, b, alpha;
};
SegmentIntegral integrate_segment(const TransferFunction& tf, double u_front, double u_back,
                                  double length_mm);

}  // namespace sortlast
