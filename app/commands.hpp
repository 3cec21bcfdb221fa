// The CLI's subcommands: each registers its flags and runs over the application library.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

namespace ironcal::cli {

/// Registers a subcommand; the callback it sets runs the command.
using Runner = std::function<void()>;
void add_simulate(CLI::App& app, Runner& run);
void add_calibrate(CLI::App& app, Runner& run);
void add_apply(CLI::App& app, Runner& run);
void add_evaluate(CLI::App& app, Runner& run);
void add_compare(CLI::App& app, Runner& run);
void add_reproduce(CLI::App& app, Runner& run);
void add_info(CLI::App& app, Runner& run);
void add_convert(CLI::App& app, Runner& run);
void add_export(CLI::App& app, Runner& run);
void add_field(CLI::App& app, Runner& run);
void add_report(CLI::App& app, Runner& run);
void add_live(CLI::App& app, Runner& run);
void add_crosstrial(CLI::App& app, Runner& run);

}  // namespace ironcal::cli
