// write_file_atomic on a path that is not a regular file: a FIFO (and so /dev/null) is written
// in place; renaming a temporary over it would replace the device for everyone.
#include "io/files.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

TEST(WriteFileAtomic, FifoIsWrittenInPlaceNotReplaced) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("ironcal_fifo_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string fifo = (dir / "out").string();
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::string got;
  std::thread reader([&] {
    std::ifstream in(fifo);
    std::stringstream ss;
    ss << in.rdbuf();
    got = ss.str();
  });
  ironcal::app::write_file_atomic(fifo, "{\"S\": 1}\n");
  reader.join();
  EXPECT_EQ(got, "{\"S\": 1}\n");
  EXPECT_TRUE(fs::is_fifo(fifo));  // still the FIFO, not a regular file renamed over it
  fs::remove_all(dir);
}
