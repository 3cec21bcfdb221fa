# ironcal — top-level commands. `make run` and `make test` work on a fresh Debian machine.
BUILD ?= build
JOBS  ?= 2
DEB_PACKAGES := cmake g++ make libeigen3-dev libcli11-dev nlohmann-json3-dev libgtest-dev \
                libbenchmark-dev libfast-float-dev python3-matplotlib python3-numpy
.PHONY: setup build run test bench reproduce figures fuzz test-sanitize clean

# Installs only the Debian packages that are missing (needs root or sudo).
setup:
	@missing=""; for p in $(DEB_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

build: setup
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release >/dev/null
	cmake --build $(BUILD) -j $(JOBS)

# Simulates the paper's procedure, calibrates it with the default method, prints the heading test.
run: build
	@mkdir -p out
	$(BUILD)/ironcal simulate --seed 1 --heading0 37 -o out/sim.csv --truth out/truth.json
	$(BUILD)/ironcal calibrate out/sim.csv -o out/cal.json
	$(BUILD)/ironcal evaluate out/cal.json --truth out/truth.json

test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

bench: build
	$(BUILD)/ironcal-bench

reproduce: build
	$(BUILD)/ironcal reproduce --seeds 20 --json out/reproduce.json --out out/reproduce

figures: reproduce
	/usr/bin/python3 scripts/figures.py out/reproduce docs/figures

clean:
	rm -rf $(BUILD) build-* out
