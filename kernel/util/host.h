// Facts about this process on the host, for reports: peak resident memory and CPU time.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace sortlast {

// VmHWM of this process in bytes (0 if unknown). Not getrusage's ru_maxrss: on Linux that can
// report the parent's peak when the process was started by fork and exec from a big parent.
size_t peak_resident_bytes();

// CPU time of all threads of this process, seconds: on a shared machine it says what the work
// cost when wall time includes waiting for a core.
double process_cpu_seconds();

// Makes the C allocator keep the blocks a frame frees for the next frame, instead of handing
// them back to the kernel and faulting their pages in again: blocks up to 32 MiB (glibc's
// largest dynamic threshold; a frame's buffers, fragments and messages) come from the heap, and
// the heap is not trimmed. Measured on this project's machine (2 MPI ranks,
// experiments/gige-direct-send.xml, 1024x768): a frame 302 -> 195 ms, its fragments' encoding
// 30-38 -> 6-9 ms; one-process renders of the head 8-10 % less CPU. Larger blocks (volumes) are
// still mapped and unmapped. Called by the sortlast executable before anything else; glibc only
// (elsewhere it does nothing). Returns whether the allocator took it.
bool reuse_freed_memory();

// Makes the C allocator map blocks of `bytes` and more with a mapping of their own (glibc's
// M_MMAP_THRESHOLD, fixed): they come zeroed from the kernel, so calloc writes none of them, and
// go back to it when freed. For a process that allocates many large blocks once, as a
// simulation's actor stacks (8 MiB each, SimGrid's default); glibc only (elsewhere it does
// nothing). Returns whether the allocator took it.
bool map_blocks_from(size_t bytes);

// The whole machine's core time so far, seconds summed over its cores, from /proc/stat's "cpu"
// line: busy_s (user, nice, system, irq, softirq, steal) and total_s (busy plus idle and
// iowait). Both are -1 where /proc/stat cannot be read.
struct MachineCpu {
  double busy_s = -1;
  double total_s = -1;
  bool known() const { return busy_s >= 0 && total_s > 0; }
};
MachineCpu machine_cpu();
// The same from the text of /proc/stat (`ticks_per_s`: its unit, sysconf(_SC_CLK_TCK));
// unknown (-1, -1) when it has no "cpu" line of at least seven counts.
MachineCpu parse_proc_stat(const std::string& text, double ticks_per_s);

// The share (0..1) of the machine's core time between two readings that processes other than
// ours used, where `own_cpu_s` is our CPU time over the same interval: the work that competed
// with a timing for cores, caches and memory. -1 when a reading is unknown or no time passed.
double others_cpu_share(const MachineCpu& before, const MachineCpu& after, double own_cpu_s);

// The memory's latency now, nanoseconds per load of a chain of dependent loads: `loads` of them
// through `bytes` of memory linked in one random cycle (a fixed shuffle), after one pass to
// bring the chain into the caches. Over the default 8 MiB the chain lives in a server's shared
// last-level cache, so the figure shows how hard other tenants of a virtual machine are using
// that cache and the memory behind it, which /proc/stat does not show: on this project's
// 2-vCPU host it is about 20 ns in quiet spells and 60-160 ns in contended ones (frame times
// move with it). Costs `bytes` of memory and about `loads` times the latency (0.04-0.3 s at the
// defaults). UserError for fewer than 2 slots (bytes / 8) or loads < 1.
double memory_latency_ns(size_t bytes = size_t(8) << 20, int64_t loads = 2'000'000);
// The probe's chain: next[i] is the slot after slot i, one cycle through all `slots` (>= 2), so
// that the chase cannot settle in a short loop that fits a small cache.
std::vector<uint64_t> memory_probe_cycle(size_t slots);

}  // namespace sortlast
