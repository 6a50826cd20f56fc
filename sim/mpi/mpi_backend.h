// `sortlast run EXPERIMENT.xml --backend mpi`: the sort-last pipeline on real processes, one MPI
// rank per node, measured (README, "Real runs with MPI").
//
// Each rank is a node: its render threads (cluster@cores_per_node of them, the kernel's node
// renderer) render its region's bricks while its communication thread (the rank's main thread,
// the only one calling MPI) exchanges occlusion spans; then the same direct send, compositing,
// quantization and gather on rank 0 as the simulator, through the same shared protocol
// (kernel/cluster/communicator.h) over MpiCommunicator. Configurations need cluster@nodes equal to
// the number of ranks. Each configuration runs `warmup` unmeasured and `repeats` measured times;
// its row holds the median repetition (by frame time) and the frame time's min and max.
//
// Times are measured from a barrier at the start of every frame, each rank on its own clock
// (so clocks of different hosts need not agree): render_s is the slowest rank's end of
// rendering, compositing_s until the last tile is composited, gather_s until rank 0 holds the
// frame, frame_time_s rank 0's whole frame. Bytes are the messages' payloads (an empty control
// message counts 8 bytes, as in the simulator).
//
// Errors: bad input found before the first frame (experiment, dataset, output directory, node
// count) ends every rank with the message (printed once) and exit status 2; an error during a
// frame prints the rank and message and MPI_Aborts every rank (no rank is left waiting).
// Test hook: SORTLAST_MPI_FAIL_RANK=R makes rank R fail inside its first frame.
#pragma once

#include <string>
#include <vector>

namespace sortlast::sim {

struct MpiRunSettings {
  std::string out_dir;  // results directory (rank 0 writes results.csv/json/md, images)
  bool images = false;  // final frame of each configuration: out_dir/images (EXR + PNG)
  bool force = false;   // overwrite results already in out_dir
  int repeats = 5;      // measured repetitions per configuration, >= 1
  int warmup = 1;       // unmeasured repetitions before them, >= 0
  // Measured phase intervals of the median repetition's frames, out_dir/timelines/
  // config-<index>.csv (sim/timeline.h MeasuredRecorder: render, then the communication
  // thread's waits and the work between them).
  bool timeline = false;
};

// True when this executable was built with MPI.
bool mpi_backend_available();

// Initialises MPI, runs the experiment on MPI_COMM_WORLD, finalises MPI and returns the exit
// status for every rank (0, 2 bad input, 3 internal error). UserError if built without MPI.
int run_experiment_mpi(const std::string& experiment_path, const std::vector<std::string>& sets,
                       const MpiRunSettings& settings);

// `sortlast calibrate-network`: ping-pong between rank 0 and every other rank over message
// sizes from 1 byte to `max_bytes`, fits one-way latency and bandwidth by least squares, prints
// the table and writes a SimGrid platform of the measured machine(s) to `platform_out` (rank 0).
// With k >= 2 ranks on other machines than rank 0's it also measures incasts: 2 .. k of them
// sending one message each to rank 0 at once (1 KiB .. max_bytes), fitted as latency + total
// bytes / shared bandwidth. `samples_out` (optional) receives every measured time as CSV.
// `reference_platform` gives the hosts' speed and cores (platforms/this-machine.xml when all
// ranks share one machine). Returns the exit status as run_experiment_mpi does.
struct NetworkCalibrationSettings {
  std::string platform_out;
  std::string reference_platform;
  std::string samples_out;  // CSV of the measured times; empty: none
  size_t max_bytes = size_t(4) << 20;
  int repetitions = 50;  // round trips per size (the median is kept)
  bool force = false;
};
int calibrate_network_mpi(const NetworkCalibrationSettings& settings);

}  // namespace sortlast::sim
