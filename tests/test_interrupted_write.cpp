// A stop signal (SIGINT, SIGTERM) that ends `ironcal simulate` at any point of its run leaves
// neither write_file_atomic's temporary file nor a partial output (src/io/files.cpp): the outputs
// are absent or whole. simulate writes the truth JSON, then the log; the signal is sent while it
// simulates, while each file is being written (its temporary file exists) and between the two.
#include "cli_harness.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace fs = std::filesystem;

namespace {

// A log of ~15 MB (two turns of 300 s at 100 Hz): its write lasts long enough to be caught.
const std::vector<std::string> kSimulate = {"simulate", "--seed", "5", "--rate", "100", "--turn", "300"};

pid_t spawn_cli(const std::vector<std::string>& args) {
  std::vector<std::string> all = {IRONCAL_CLI};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t io;
  posix_spawn_file_actions_init(&io);
  posix_spawn_file_actions_addopen(&io, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&io, 2, "/dev/null", O_WRONLY, 0);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, IRONCAL_CLI, &io, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&io);
  return rc == 0 ? pid : -1;
}

/// Where in the run the signal goes.
enum class When { AtOnce, TruthBeingWritten, BetweenTheFiles, LogBeingWritten };

struct Outcome {
  int status = 0;
  bool condition_seen = false;  // the point was reached before the process ended
};

class InterruptedSimulate : public ironcal::test::CliTest {
 protected:
  std::vector<std::string> args(const std::string& tag) const {
    std::vector<std::string> a = kSimulate;
    for (const std::string& s : {std::string("--truth"), p(tag + ".truth.json"), std::string("-o"), p(tag + ".csv")})
      a.push_back(s);
    return a;
  }

  /// Starts simulate, waits (polling the directory) for `when`, sends `sig`, and reaps it.
  Outcome interrupt(const std::string& tag, When when, int sig) {
    const pid_t pid = spawn_cli(args(tag));
    EXPECT_GT(pid, 0);
    if (pid <= 0) return {};
    const std::string suffix = ".tmp." + std::to_string(pid);
    const fs::path truth_tmp = p(tag + ".truth.json") + suffix, log_tmp = p(tag + ".csv") + suffix;
    Outcome out;
    int raw = 0;
    for (;;) {
      const bool reached = when == When::AtOnce || (when == When::TruthBeingWritten && fs::exists(truth_tmp)) ||
                           (when == When::BetweenTheFiles && fs::exists(p(tag + ".truth.json"))) ||
                           (when == When::LogBeingWritten && fs::exists(log_tmp));
      if (reached) {
        out.condition_seen = true;
        ::kill(pid, sig);
        break;
      }
      if (::waitpid(pid, &raw, WNOHANG) == pid) {  // ended before the point came
        out.status = raw;
        return out;
      }
      std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
    ::waitpid(pid, &raw, 0);
    out.status = raw;
    return out;
  }

  std::vector<std::string> temporary_files() const {
    std::vector<std::string> found;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().filename().string().find(".tmp.") != std::string::npos) found.push_back(e.path().filename().string());
    return found;
  }
};

}  // namespace

TEST_F(InterruptedSimulate, LeavesNoTemporaryFileAndNoPartialOutput) {
  const pid_t ref = spawn_cli(args("whole"));
  ASSERT_GT(ref, 0);
  int raw = 0;
  ASSERT_EQ(::waitpid(ref, &raw, 0), ref);
  ASSERT_TRUE(WIFEXITED(raw) && WEXITSTATUS(raw) == 0);
  const std::string whole_log = ironcal::test::slurp(p("whole.csv")), whole_truth = ironcal::test::slurp(p("whole.truth.json"));
  ASSERT_GT(whole_log.size(), 10u << 20);

  const struct {
    When when;
    int sig;
    const char* tag;
  } points[] = {{When::AtOnce, SIGTERM, "at_once"},
                {When::TruthBeingWritten, SIGINT, "truth_writing"},
                {When::BetweenTheFiles, SIGTERM, "between"},
                {When::LogBeingWritten, SIGINT, "log_writing_int"},
                {When::LogBeingWritten, SIGTERM, "log_writing_term"}};
  for (const auto& pt : points) {
    // The truth JSON (1 kB) is written too fast for the poll to be sure to catch it; the other
    // points are reached in every run unless the machine stalls the poll: up to 3 runs.
    const bool must_catch = pt.when == When::BetweenTheFiles || pt.when == When::LogBeingWritten;
    bool caught = !must_catch;
    for (int attempt = 0; attempt < 3; ++attempt) {
      const std::string tag = std::string(pt.tag) + "_" + std::to_string(attempt);
      SCOPED_TRACE(tag);
      const Outcome o = interrupt(tag, pt.when, pt.sig);
      caught = caught || o.condition_seen;
      EXPECT_TRUE(temporary_files().empty()) << temporary_files().front();
      if (WIFSIGNALED(o.status)) {
        EXPECT_EQ(WTERMSIG(o.status), pt.sig);
      } else {
        EXPECT_TRUE(WIFEXITED(o.status) && WEXITSTATUS(o.status) == 0) << "status " << o.status;
      }
      // Each output absent or whole; the log only after the truth (simulate writes them in turn).
      const std::string truth = p(tag + ".truth.json"), log = p(tag + ".csv");
      if (fs::exists(truth)) {
        EXPECT_EQ(ironcal::test::slurp(truth), whole_truth);
      } else {
        EXPECT_FALSE(fs::exists(log));
        EXPECT_FALSE(o.condition_seen && must_catch) << "the point came, yet no truth JSON";
      }
      if (fs::exists(log)) {
        EXPECT_TRUE(ironcal::test::slurp(log) == whole_log) << "a partial log";
      }
      if (caught) break;
    }
    EXPECT_TRUE(caught) << pt.tag << ": the process ended before the point came, 3 times";
  }
}
