#include "commands.hpp"
#include "io/files.hpp"
#include "sim/experiments.hpp"

#include <iostream>

namespace ironcal::cli {

void add_reproduce(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("reproduce", "the paper's section V in simulation: Table I, estimates, figure data");
  struct Args {
    int seeds = 50;
    std::string json, out;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--seeds", a->seeds, "number of seeds (distortion and noise)")->capture_default_str();
  cmd->add_option("--json", a->json, "write the results as JSON here ('-' for stdout)");
  cmd->add_option("--out", a->out, "directory for the per-seed-1 CSVs that scripts/figures.py plots");
  cmd->callback([&run, a] {
    run = [a] {
      std::string table;
      const std::string j = app::run_reproduce(a->seeds, a->out, &table);
      if (!a->json.empty()) app::write_file_atomic(a->json, j);
      if (a->json != "-") std::cout << table;
    };
  });
}

}  // namespace ironcal::cli
