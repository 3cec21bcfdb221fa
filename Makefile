# ironcal — top-level commands. `make run` and `make test` work on a fresh Debian machine.
BUILD ?= build
JOBS  ?= 2
# What `make run` and `make test` need; `make figures` adds python3-matplotlib.
DEB_PACKAGES := cmake g++ make libeigen3-dev libcli11-dev nlohmann-json3-dev libgtest-dev \
                libbenchmark-dev libfast-float-dev python3-numpy \
                pybind11-dev python3-dev python3-pytest chromium-headless-shell clang-14
# The compiler of build/: clang 14 compiles the project in about half of g++ 12's CPU time and
# gives the same outputs (docs/performance.md, "Build time"). `make COMPILER=g++ test` uses g++.
COMPILER ?= clang++-14
CONFIGURE = cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_COMPILER=$(COMPILER)
.PHONY: setup build python run test check-shared bench reproduce figures report-figure fuzz fuzz-corpus test-sanitize clean

# Installs only the Debian packages of $(1) that are missing (needs root or sudo), without the
# packages they only recommend (a fifth as many; docs/performance.md, "Build time").
define install_missing
@missing=""; for p in $(1); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	fi
endef

setup:
	$(call install_missing,$(DEB_PACKAGES))

build: setup
	$(CONFIGURE) >/dev/null
	cmake --build $(BUILD) -j $(JOBS)

# The Python module build/ironcal*.so (docs/python.md): PYTHONPATH=$(BUILD) python3 -c "import ironcal".
python: setup
	$(CONFIGURE) -DIRONCAL_PYTHON=ON >/dev/null
	cmake --build $(BUILD) -j $(JOBS) --target ironcal_python ironcal

# Simulates the paper's procedure, calibrates it with the default method, prints the heading test.
# Builds only the CLI it runs.
run: setup
	$(CONFIGURE) >/dev/null
	cmake --build $(BUILD) -j $(JOBS) --target ironcal
	@mkdir -p out
	$(BUILD)/ironcal simulate --seed 1 --heading0 37 -o out/sim.csv --truth out/truth.json
	$(BUILD)/ironcal calibrate out/sim.csv -o out/cal.json
	$(BUILD)/ironcal evaluate out/cal.json --truth out/truth.json

# Every test on the data the project ships (tests/data); not the `shared` label (check-shared).
test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS) -LE shared

# The tests that need ../shared/data's logs that may not be shipped (tests/shared/, tests/data/README.md).
check-shared: build
	@test -d ../shared/data || { echo "check-shared: ../shared/data not found"; exit 1; }
	cmake --build $(BUILD) -j $(JOBS) --target ironcal_shared_tests
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS) -L shared

bench: build
	cmake --build $(BUILD) -j $(JOBS) --target ironcal-bench
	$(BUILD)/ironcal-bench

reproduce: build
	$(BUILD)/ironcal reproduce --seeds 20 --json out/reproduce.json --out out/reproduce

figures: reproduce
	$(call install_missing,python3-matplotlib)
	/usr/bin/python3 scripts/figures.py out/reproduce docs/figures

# The README's screenshot of the report (docs/report.md): the browser test of the real log writes
# it into the build directory; this copies it into docs/figures/.
report-figure: build
	cd $(BUILD) && ctest -R 'ReportBrowser.real' --output-on-failure
	cp $(BUILD)/report.png docs/figures/report.png

# libFuzzer targets (fuzz/) for the log CSV, PX4 ULog, ArduPilot DataFlash and calibration JSON readers, built with clang++
# into build-fuzz/ and run for FUZZ_SECONDS each on a copy of the committed corpus (fuzz/corpus/
# stays untouched). Crash inputs go to build-fuzz/artifacts/; the target fails if there are any.
FUZZ_SECONDS ?= 60
FUZZ_FLAGS := -fsanitize=fuzzer,address,undefined -pthread -std=c++17 -O1 -g -Iinclude -Isrc -Ifuzz -I/usr/include/eigen3
# Every source of src/ goes into one archive, so each fuzzer links only what it reaches.
# (not the HTML report: it includes a header the CMake build generates)
FUZZ_APP_SOURCES := $(filter-out src/report/html_report.cpp,$(sort $(shell find src -name '*.cpp')))
FUZZ_TARGETS := fuzz_log_csv fuzz_calibration_json fuzz_ulog fuzz_dataflash
fuzz: setup
	$(call install_missing,clang libclang-rt-14-dev)
	@mkdir -p build-fuzz/obj
	@# One object per source, rebuilt when it or any header is newer than the start of its last
	@# compile (so an edit during a compile is caught next time); $(JOBS) compilers at a time.
	@for f in $(addprefix fuzz/,$(FUZZ_TARGETS)) $(basename $(FUZZ_APP_SOURCES)); do \
	  o=build-fuzz/obj/$$(basename $$f).o; \
	  if [ ! -f $$o ] || [ $$f.cpp -nt $$o ] || [ -n "$$(find src include fuzz -name '*.hpp' -newer $$o)" ]; then \
	    echo "touch $$o.start && clang++ $(FUZZ_FLAGS) -c $$f.cpp -o $$o && touch -r $$o.start $$o && rm $$o.start"; fi; \
	done | xargs -P $(JOBS) -I{} sh -c '{} || exit 255'
	rm -f build-fuzz/libironcal_app.a
	ar rcs build-fuzz/libironcal_app.a $(addprefix build-fuzz/obj/,$(notdir $(FUZZ_APP_SOURCES:.cpp=.o)))
	for t in $(FUZZ_TARGETS); do clang++ $(FUZZ_FLAGS) build-fuzz/obj/$$t.o build-fuzz/libironcal_app.a -o build-fuzz/$$t; done
	@status=0; for t in log:fuzz_log_csv ulog:fuzz_ulog dataflash:fuzz_dataflash cal:fuzz_calibration_json; do \
	  c=$${t%%:*}; bin=$${t#*:}; rm -rf build-fuzz/corpus/$$c build-fuzz/artifacts/$$c; \
	  mkdir -p build-fuzz/corpus/$$c build-fuzz/artifacts/$$c; cp fuzz/corpus/$$c/* build-fuzz/corpus/$$c/; \
	  echo "== $$bin: $(FUZZ_SECONDS) s on build-fuzz/corpus/$$c (log: build-fuzz/$$bin.log)"; \
	  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	    ./build-fuzz/$$bin -max_total_time=$(FUZZ_SECONDS) -timeout=10 -rss_limit_mb=2048 -max_len=16384 \
	    -fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1 -dict=fuzz/$$c.dict \
	    -artifact_prefix=build-fuzz/artifacts/$$c/ build-fuzz/corpus/$$c >build-fuzz/$$bin.log 2>&1 \
	    || { status=1; echo "$$bin stopped with an error (a bad dictionary entry, say):"; }; \
	  tail -n 3 build-fuzz/$$bin.log; \
	  n=$$(ls build-fuzz/artifacts/$$c | wc -l); \
	  if [ $$n -gt 0 ]; then status=1; echo "$$bin: $$n failing input(s) in build-fuzz/artifacts/$$c/:"; \
	    ls build-fuzz/artifacts/$$c | head -n 5; fi; \
	done; exit $$status

# Rewrites the ULog and DataFlash seeds of fuzz/corpus/ from the writers (fuzz/make_corpus.cpp).
fuzz-corpus: build
	@mkdir -p fuzz/corpus/ulog fuzz/corpus/dataflash
	$(CXX) -std=c++17 -O1 -Iinclude -Isrc -I/usr/include/eigen3 fuzz/make_corpus.cpp $(BUILD)/libironcal_app.a -pthread \
	  -o $(BUILD)/make_corpus
	$(BUILD)/make_corpus fuzz/corpus

# The test suite under AddressSanitizer + UndefinedBehaviorSanitizer in build-asan/ (leaks fatal,
# any UB fatal). Builds only what ctest runs (ironcal, ironcal_tests), not the benchmark.
# Compiled by clang 14, with line tables only (-g1, enough for the sanitizers' stack traces): about
# a third of g++'s CPU time for the same instrumented objects; -O2 compiles as fast as -O1 here and
# runs the tests 1.4x faster (docs/performance.md, "Build time").
SANITIZE_CXX := clang++-14
SANITIZE_FLAGS := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
test-sanitize: setup
	$(call install_missing,clang-14 libclang-rt-14-dev)
	@# No Python module here: an instrumented module cannot load into an uninstrumented python3.
	cmake -S . -B build-asan -DCMAKE_CXX_COMPILER=$(SANITIZE_CXX) -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -g1 -DNDEBUG" -DIRONCAL_PYTHON=OFF -DIRONCAL_NO_SHARED_TESTS=ON \
	  -DCMAKE_CXX_FLAGS="$(SANITIZE_FLAGS)" >/dev/null
	cmake --build build-asan -j $(JOBS) --target ironcal ironcal_tests
	cd build-asan && ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest --output-on-failure -j $(JOBS) -LE shared -E 'NoHeap|noheap|EmbeddedExample'  # own allocator / not built here

clean:
	rm -rf $(BUILD) build-* out
