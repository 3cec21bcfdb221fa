// `ironcal field --location LAT,LON[,ALT_M] [--date YYYY-MM-DD] [--json]`: the Earth's main field
// from the World Magnetic Model 2025 (docs/wmm.md).
#include "commands.hpp"
#include "pipeline/field_report.hpp"

#include <ctime>
#include <iostream>

namespace ironcal::cli {

using namespace ironcal::app;

void add_field(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand("field", "the Earth's main field at a place and date (World Magnetic Model 2025)");
  struct Args {
    std::string location, date;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--location", a->location, "LAT,LON[,ALT_M]: degrees, metres above the WGS-84 ellipsoid (default 0)")->required();
  cmd->add_option("--date", a->date, "YYYY-MM-DD, UTC (default: now, from the system clock)");
  cmd->add_flag("--json", a->json, "print JSON instead of text");
  cmd->callback([&run, a] {
    run = [a] {
      const GeodeticPosition where = parse_location(a->location);
      const double now_s = static_cast<double>(std::time(nullptr));
      const CalendarDate date = a->date.empty() ? calendar_date_from_unix_seconds(now_s) : parse_calendar_date(a->date);
      const double year = a->date.empty() ? decimal_year_from_unix_seconds(now_s) : decimal_year_from_date(date);
      const FieldReport r = field_report(wmm2025(), where, date, year);
      std::cout << (a->json ? field_report_json(r) : format_field_report(r));
      for (const std::string& w : r.warnings) std::cerr << "ironcal: warning: " << w << "\n";
    };
  });
}

}  // namespace ironcal::cli
