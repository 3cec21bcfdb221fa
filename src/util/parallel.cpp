#include "util/parallel.hpp"

#include <exception>
#include <system_error>
#include <thread>

namespace ironcal::app {

void run_in_parallel(const std::function<void()>& here, const std::function<void()>& there) {
  if (!there) return here();
  std::exception_ptr failed;
  std::thread second;
  if (std::thread::hardware_concurrency() >= 2) {
    try {
      second = std::thread([&] {
        try {
          there();
        } catch (...) {
          failed = std::current_exception();
        }
      });
    } catch (const std::system_error&) {  // no thread to be had: run it here
    }
  }
  std::exception_ptr failed_here;
  try {
    here();
  } catch (...) {
    failed_here = std::current_exception();
  }
  if (second.joinable()) {
    second.join();
  } else {
    try {
      there();
    } catch (...) {
      failed = std::current_exception();
    }
  }
  if (failed_here) std::rethrow_exception(failed_here);
  if (failed) std::rethrow_exception(failed);
}

}  // namespace ironcal::app
