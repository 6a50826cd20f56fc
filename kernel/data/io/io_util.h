// Shared pieces of the volume readers and writers: the in-memory result of a read, memory checks
// made before any volume-sized allocation, byte swapping, exact reads that report truncation, and
// the non-finite scan of float data.
//
// Conventions: voxels are x fastest, then y, then z; bytes are in the host's byte order once read;
// sizes are bytes; every error is a UserError naming the file (and field, where one applies).
#pragma once

#include <cstddef>
#include <cstdint>
#include <istream>
#include <optional>
#include <string>
#include <vector>

#include "kernel/render/geometry.h"
#include "kernel/render/volume.h"
#include "kernel/util/error.h"
#include "kernel/util/memory.h"

namespace sortlast {

// Voxels read from a file, before they become a Volume (so the dataset layer can still override
// spacing, check finiteness or resample without another copy). info.value_min/max are not set.
struct VolumeData {
  VolumeInfo info;                              // dims, spacing (mm), type, name
  std::vector<std::byte> bytes;                 // voxel_count * scalar_size, host byte order
  std::optional<ValueWindow> suggested_window;  // a range the file itself declares, if any
};

// "256x256x108".
std::string dims_string(const Index3& dims);

// Validates dims/spacing (validate_volume_shape) and that the voxels fit in memory; returns their
// size in bytes. Memory is checked before the 2^40-voxel shape limit, so that absurd dims are
// reported with the memory they would need. Allocates nothing.
size_t checked_volume_bytes(const Index3& dims, const std::array<double, 3>& spacing,
                            ScalarType type, const SourceLocation& where);
// checked_volume_bytes, then zeroed storage of that size.
std::vector<std::byte> allocate_voxels(const Index3& dims, const std::array<double, 3>& spacing,
                                       ScalarType type, const SourceLocation& where);

// Reverses the byte order of `count` elements of `element_size` bytes each, in place.
void swap_bytes(std::byte* data, size_t count, size_t element_size);
// True when the host is little-endian (data of the other order must be swapped).
bool host_is_little_endian();

// Reads exactly n bytes; on a short read throws "<what> ends after K of N bytes".
void read_exact(std::istream& in, std::byte* out, size_t n, const std::string& what,
                const SourceLocation& where);

// Float data: finds NaN/Inf voxels. With allow == false the first one is an error naming its
// index (x, y, z); with allow == true each NaN becomes the smallest finite value present and each
// ±Inf the largest/smallest finite value, so downstream arithmetic stays finite. Returns the
// number of non-finite voxels found. Non-float types: returns 0.
int64_t check_finite(VolumeData& data, bool allow, const SourceLocation& where);
// check_finite's refusal: `bad` non-finite voxels, the first at index `first` holding `value`.
UserError nonfinite_error(int64_t bad, int64_t first, float value, const Index3& dims,
                          const SourceLocation& where);
// check_finite's replacement: NaN and -Inf become lo, +Inf hi.
void replace_nonfinite(float* v, int64_t n, float lo, float hi);

// Expected size of a volume's voxel bytes with a readable explanation, for size mismatch errors:
// "256x256x108 voxels x 2 B (int16) = 14155776 bytes".
std::string expected_size_text(const Index3& dims, ScalarType type);

}  // namespace sortlast
