// ironcal — command-line tool. A thin shell over the application library (src/).
// Exit status: 0 success, 2 bad usage or bad input, 3 data that cannot support a calibration.
#include "commands.hpp"
#include "util/errors.hpp"

#include <iostream>

int main(int argc, char** argv) {
  CLI::App app{"ironcal: soft- and hard-iron magnetometer calibration from an AHRS's strapdown attitude"};
  app.require_subcommand(1);
  ironcal::cli::Runner run;
  ironcal::cli::add_simulate(app, run);
  ironcal::cli::add_calibrate(app, run);
  ironcal::cli::add_apply(app, run);
  ironcal::cli::add_evaluate(app, run);
  ironcal::cli::add_compare(app, run);
  ironcal::cli::add_reproduce(app, run);
  ironcal::cli::add_info(app, run);
  ironcal::cli::add_convert(app, run);
  ironcal::cli::add_export(app, run);
  ironcal::cli::add_field(app, run);
  ironcal::cli::add_report(app, run);
  ironcal::cli::add_live(app, run);
  ironcal::cli::add_crosstrial(app, run);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "ironcal: " << e.what() << " (see --help)\n";
    return 2;
  }
  try {
    run();
  } catch (const ironcal::app::InputError& e) {
    std::cerr << "ironcal: " << e.what() << "\n";
    return 2;
  } catch (const ironcal::app::DegenerateData& e) {
    // export refuses parameters it will not hand a vehicle; the others, data that cannot be calibrated
    const bool exporting = !app.get_subcommands().empty() && app.get_subcommands().front()->get_name() == "export";
    std::cerr << "ironcal: " << (exporting ? "not exported: " : "cannot calibrate: ") << e.what() << "\n";
    return 3;
  } catch (const std::exception& e) {
    std::cerr << "ironcal: internal error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
