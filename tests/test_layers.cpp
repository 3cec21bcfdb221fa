// The layers of DESIGN.md, checked on the sources: the core (include/ironcal/) includes only
// itself and allocation-free standard headers; in src/, util ← io ← pipeline ← sim ← report, and
// no file includes a higher layer than its own or sits outside a layer's folder.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

const fs::path kRoot = IRONCAL_SOURCE_DIR;

/// Rank of a path relative to src/ or include/ ("io/log.hpp" → 2); -1 when it names no layer.
int layer_of(const std::string& relative) {
  static const std::vector<std::string> order = {"ironcal/", "util/", "io/", "pipeline/", "sim/", "report/"};
  for (size_t i = 0; i < order.size(); ++i)
    if (relative.rfind(order[i], 0) == 0) return static_cast<int>(i);
  return -1;
}

struct Include {
  std::string name;
  bool quoted;
  int line;
};

std::vector<Include> includes_of(const fs::path& file) {
  static const std::regex directive(R"(^\s*#\s*include\s*([<"])([^>"]+)[>"])");
  std::vector<Include> found;
  std::ifstream in(file);
  std::string text;
  for (int line = 1; std::getline(in, text); ++line) {
    std::smatch m;
    if (std::regex_search(text, m, directive)) found.push_back({m[2].str(), m[1].str() == "\"", line});
  }
  return found;
}

std::vector<fs::path> sources_under(const fs::path& dir) {
  std::vector<fs::path> files;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file() && (e.path().extension() == ".hpp" || e.path().extension() == ".cpp"))
      files.push_back(e.path());
  return files;
}

}  // namespace

TEST(Layers, NoSourceIncludesAHigherLayer) {
  const auto files = sources_under(kRoot / "src");
  ASSERT_GT(files.size(), 40u);
  for (const auto& file : files) {
    const std::string relative = fs::relative(file, kRoot / "src").generic_string();
    const int own = layer_of(relative);
    EXPECT_GE(own, 1) << "src/" << relative << " is in no layer's folder (util, io, pipeline, sim, report)";
    for (const auto& inc : includes_of(file)) {
      if (!inc.quoted) continue;
      const bool same_folder = inc.name.find('/') == std::string::npos;  // a generated .inc beside it
      const int theirs = same_folder ? own : layer_of(inc.name);
      EXPECT_NE(theirs, -1) << "src/" << relative << ":" << inc.line << " includes \"" << inc.name
                            << "\", which names no layer";
      EXPECT_LE(theirs, own) << "src/" << relative << ":" << inc.line << " includes the higher layer \"" << inc.name
                             << "\"";
    }
  }
}

TEST(Layers, CoreIncludesOnlyItselfEigenAndAllocationFreeStandardHeaders) {
  const std::set<std::string> allowed = {"algorithm", "array", "cmath", "cstddef", "cstdint", "limits", "type_traits",
                                         "utility"};
  const auto files = sources_under(kRoot / "include/ironcal");
  ASSERT_GT(files.size(), 5u);
  for (const auto& file : files) {
    const std::string name = file.filename().string();
    for (const auto& inc : includes_of(file)) {
      if (inc.quoted) {
        EXPECT_EQ(layer_of(inc.name), 0) << name << ":" << inc.line << " includes \"" << inc.name << "\"";
      } else {
        EXPECT_TRUE(inc.name.rfind("Eigen/", 0) == 0 || allowed.count(inc.name))
            << name << ":" << inc.line << " includes <" << inc.name << "> (I/O, heap or threads in the core?)";
      }
    }
  }
}
