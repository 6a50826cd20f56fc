// `mpirun -np N sortlast calibrate-network --out PLATFORM.xml [--reference-platform P.xml]`:
// measures MPI point-to-point latency and bandwidth between the ranks and writes a SimGrid
// platform of the measured machine or cluster (sim/mpi/mpi_backend.h).
#include <cstdlib>
#include <memory>
#include <string>

#include "sim/cli/commands.h"
#include "sim/mpi/mpi_backend.h"

namespace sortlast::cli {

void add_calibrate_network_command(CLI::App& app) {
  auto opts = std::make_shared<sim::NetworkCalibrationSettings>();
  opts->reference_platform = "platforms/this-machine.xml";
  CLI::App* cmd = app.add_subcommand(
      "calibrate-network",
      "Under mpirun: ping-pong between ranks, fit latency and bandwidth, write a SimGrid "
      "platform of the measured machine(s)");
  cmd->add_option("--out", opts->platform_out, "Platform file to write")->required();
  cmd->add_option("--reference-platform", opts->reference_platform,
                  "Platform whose node-0 and master give the hosts' speed and cores (default "
                  "platforms/this-machine.xml)");
  cmd->add_option("--max-bytes", opts->max_bytes,
                  "Largest message, bytes (default 4 MiB; sizes go up by 4x from 1 byte)");
  cmd->add_option("--repetitions", opts->repetitions,
                  "Round trips per size and peer; the median is kept (default 50)");
  cmd->add_option("--samples", opts->samples_out,
                  "Also write every measured time (ping-pong and incast) to this CSV file");
  cmd->add_flag("--force", opts->force, "Overwrite --out (and --samples) if they exist");
  cmd->callback([opts] {
    const int status = sim::calibrate_network_mpi(*opts);
    if (status != 0) std::exit(status);
  });
}

}  // namespace sortlast::cli
