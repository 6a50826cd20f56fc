// sortlast: command-line entry. Exit status: 0 success, 2 bad input (message names the file,
// line or field), 3 internal error (a bug: the message prints the values involved).
#include <cstdio>
#include <exception>

#include "kernel/util/error.h"
#include "kernel/util/host.h"
#include "sim/cli/commands.h"

int main(int argc, char** argv) {
  // Frames free and allocate the same buffers again: keep them (kernel/util/host.h).
  sortlast::reuse_freed_memory();
  CLI::App app{"sortlast: sort-last parallel volume rendering, measured and simulated"};
  app.require_subcommand(1);
  sortlast::cli::add_render_command(app);
  sortlast::cli::add_info_command(app);
  sortlast::cli::add_calibrate_command(app);
  sortlast::cli::add_run_command(app);
  sortlast::cli::add_calibrate_target_command(app);
  sortlast::cli::add_calibrate_network_command(app);
  sortlast::cli::add_compare_command(app);
  sortlast::cli::add_platform_command(app);
  sortlast::cli::add_merge_command(app);
  sortlast::cli::add_probe_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  } catch (const sortlast::UserError& e) {
    std::fprintf(stderr, "sortlast: error: %s\n", e.what());
    return 2;
  } catch (const sortlast::InternalError& e) {
    std::fprintf(stderr, "sortlast: %s\n", e.what());
    return 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sortlast: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
