// Facts about this process on the host, for reports: peak resident memory and CPU time.
#pragma once

#include <cstddef>

namespace sortlast {

// VmHWM of this process in bytes (0 if unknown). Not getrusage's ru_maxrss: on Linux that can
// report the parent's peak when the process was started by fork and exec from a big parent.
size_t peak_resident_bytes();

// CPU time of all threads of this process, seconds: on a shared machine it says what the work
// cost when wall time includes waiting for a core.
double process_cpu_seconds();

}  // namespace sortlast
