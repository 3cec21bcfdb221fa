// What `ironcal live` shows of a LiveStatus (docs/live.md lists the fields).
#include "pipeline/live.hpp"

#include "ironcal/conventions.hpp"

#include <cstdio>

namespace ironcal::app {

namespace {

std::string predicted_text(const LiveStatus& st, const LiveOptions& opt) {
  char b[96];
  if (!st.predicted_error) return st.refinements == 0 ? "-" : "none (refused)";
  std::snprintf(b, sizeof b, "%.2f° (target %.3g°)%s", rad2deg(*st.predicted_error), rad2deg(opt.target),
                st.accepted ? "" : ", refused");
  return b;
}

}  // namespace

std::string format_live_line(const LiveStatus& st, const LiveOptions& opt) {
  char b[256];
  std::snprintf(b, sizeof b, "t %6.1f s  %-11s  turn level %3.0f° tilted %3.0f° (tilt %2.0f°)  coverage %3.0f%%  predicted ",
                st.t, to_string(st.phase), rad2deg(st.level_turn), rad2deg(st.tilted_turn), rad2deg(st.tilt),
                100 * st.coverage());
  return b + predicted_text(st, opt) + "  next: " + st.advice + "\n";
}

std::string format_live_block(const LiveStatus& st, const LiveOptions& opt) {
  char b[512];
  std::snprintf(b, sizeof b,
                "ironcal live    t %.1f s, %ld magnetometer samples, %d refinements\n"
                "phase           %s%s\n"
                "turn done       level %.0f°, tilted %.0f° (tilt now %.0f°)\n"
                "coverage        %.0f%% (level %d/%d, tilted %d/%d headings of 10°)\n",
                st.t, st.mag_samples, st.refinements, to_string(st.phase),
                st.aligned || st.rest_s <= 0 ? "" : (" " + std::to_string(static_cast<int>(st.rest_s)) + " s").c_str(),
                rad2deg(st.level_turn), rad2deg(st.tilted_turn), rad2deg(st.tilt), 100 * st.coverage(), st.level_bins,
                kCoverageBins, st.tilted_bins, kCoverageBins);
  std::string out = b;
  out += "heading error   " + predicted_text(st, opt) + "\n";
  if (!st.refusal.empty()) out += "refinement      " + st.refusal + "\n";
  out += "next            " + st.advice + "\n";
  return out;
}

}  // namespace ironcal::app
