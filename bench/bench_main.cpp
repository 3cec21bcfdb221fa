// ironcal-bench: Google Benchmark suite, plus two modes outside it:
//   --count-updates NAME N   N filter updates, nothing else (for valgrind --tool=callgrind)
//   --verify                 checks the dense reference against the core filters
#include "bench_data.hpp"

#include <benchmark/benchmark.h>

#include <cstring>

int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], "--count-updates") == 0) return ironcal::bench::count_updates_main(argc, argv);
  if (argc > 1 && std::strcmp(argv[1], "--verify") == 0) return ironcal::bench::verify_dense_main();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
