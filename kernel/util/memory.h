// The machine's memory, for checks made before a large allocation (volumes, bricks, frames):
// a request that cannot fit is refused with a message instead of running out mid-way.
// Sizes are bytes.
#pragma once

#include <cstdint>
#include <string>

#include "kernel/util/error.h"

namespace sortlast {

// Physical memory (MemTotal of /proc/meminfo), or less if the environment variable
// SORTLAST_MEMORY_LIMIT_MIB caps it (UserError if that is not a positive number); 0 if unknown.
uint64_t machine_memory_bytes();
// "512 B", "3.5 MiB", "64.0 GiB".
std::string format_bytes(double bytes);

// Throws UserError(where) "<what> needs 64.0 GiB, more than this machine's 23.4 GiB" when `bytes`
// exceeds the machine's memory. Call it before allocating.
void check_memory(double bytes, const std::string& what, const SourceLocation& where);

}  // namespace sortlast
