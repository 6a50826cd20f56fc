// The MPI backend's entry points in a build without MPI (CMake option SORTLAST_MPI): the
// commands exist and say what is missing.
#include "kernel/util/error.h"
#include "sim/mpi/mpi_backend.h"

namespace sortlast::sim {

namespace {

[[noreturn]] void no_mpi(const char* what) {
  throw UserError(SourceLocation{"", 0, what},
                  "this sortlast was built without MPI: install libopenmpi-dev openmpi-bin and "
                  "rebuild (bash bootstrap.sh build)");
}

}  // namespace

bool mpi_backend_available() { return false; }

int run_experiment_mpi(const std::string&, const std::vector<std::string>&,
                       const MpiRunSettings&) {
  no_mpi("--backend mpi");
}

int calibrate_network_mpi(const NetworkCalibrationSettings&) { no_mpi("calibrate-network"); }

}  // namespace sortlast::sim
