// The subcommands of the `sortlast` executable. Each file registers one subcommand on the app;
// its callback does the work and throws UserError for bad input (main prints it, exits 2).
#pragma once

#include <CLI/CLI.hpp>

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

}  // namespace sortlast::cli
