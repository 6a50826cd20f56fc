// The subcommands of the `sortlast` executable. Each file registers one subcommand on the app;
// its callback does the work and throws UserError for bad input (main prints it, exits 2).
#pragma once

#include <CLI/CLI.hpp>

#include <chrono>
#include <string>

#include "kernel/util/error.h"

namespace sortlast::cli {

void add_render_command(CLI::App& app);
void add_info_command(CLI::App& app);
void add_calibrate_command(CLI::App& app);
void add_run_command(CLI::App& app);
void add_calibrate_target_command(CLI::App& app);
void add_calibrate_network_command(CLI::App& app);
void add_compare_command(CLI::App& app);
void add_platform_command(CLI::App& app);
void add_merge_command(CLI::App& app);
void add_probe_command(CLI::App& app);

// The location of a bad command-line option in a UserError, e.g. option_location("--step").
inline SourceLocation option_location(const std::string& name) {
  return SourceLocation{"<command line>", 0, name};
}

// Wall-clock seconds since t0 (the commands' timing output).
inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace sortlast::cli
