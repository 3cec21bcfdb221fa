// `ironcal info LOG` (what the log holds, what calibrate will use) and `ironcal convert LOG -o CSV`
// (the log CSV of the contract, from any log the reader takes).
#include "calibrate_flags.hpp"
#include "commands.hpp"
#include "io/files.hpp"
#include "io/log_csv.hpp"
#include "log_flags.hpp"
#include "pipeline/compass_agreement.hpp"
#include "pipeline/log_info.hpp"

#include <iostream>

namespace ironcal::cli {

using namespace ironcal::app;

void add_info(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("info", "what a log holds: streams, rates, gaps, saturation, rests, and what calibrate will use");
  struct Args {
    std::string log;
    bool json = false;
    LogFlags flags;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("log", a->log, "log")->required();
  cmd->add_flag("--json", a->json, "print JSON instead of text");
  a->flags.add_to(cmd);
  cmd->callback([&run, a] {
    run = [a] {
      LogOptions opt = a->flags.options();
      opt.keep_degenerate = true;  // describe what calibrate would refuse, exit 0
      const Log log = read_log(a->log, opt);
      AttitudeOptions att;
      att.forward_body = parse_forward(log.reading.forward);
      LogInfo info = describe_log(log, att);
      info.compasses = compasses_as_logged(log, other_magnetometer_logs(a->log, opt, log), att.forward_body);
      std::cout << (a->json ? log_info_json(info) : format_log_info(info, a->flags.verbose));
    };
  });
}

void add_convert(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("convert", "write the log CSV of the contract (SI units, specific force, body axes)");
  struct Args {
    std::string log, out;
    LogFlags flags;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("log", a->log, "log")->required();
  cmd->add_option("-o,--output", a->out, "log CSV to write ('-' for stdout)")->required();
  a->flags.add_to(cmd);
  cmd->callback([&run, a] {
    run = [a] {
      const Log log = read_log(a->log, a->flags.options());
      write_file_atomic(a->out, format_log_csv(log), {a->log});
      std::vector<std::string> warnings = log.warnings;
      if (log.reading.forward != LogReading{}.forward)  // a CSV is read with the paper's forward axis
        warnings.push_back(a->out + ": the CSV keeps the log's body axes, whose forward axis is " + log.reading.forward +
                           ": give calibrate and apply --forward " + log.reading.forward);
      a->flags.print(warnings, log.notes);
    };
  });
}

}  // namespace ironcal::cli
