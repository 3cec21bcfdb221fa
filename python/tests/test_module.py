"""The Python module against the CLI it wraps: same results bit for bit, same errors."""
import json
import warnings

import numpy as np
import pytest

import ironcal


def test_calibrate_log_equals_cli_bit_for_bit(sim):
    cal = ironcal.calibrate_log(sim["log"])
    S_cli = np.array(sim["cal_json"]["S"], dtype=float)
    assert cal.S.shape == (3, 4)
    assert np.array_equal(cal.S, S_cli)  # exact: the same library on the same log
    assert cal.to_json() == sim["cal_text"]  # the file `ironcal calibrate -o` wrote, byte for byte
    assert cal.method == "refined"
    assert isinstance(cal.warnings, list) and all(isinstance(w, str) for w in cal.warnings)


def test_calibrate_arrays_equals_calibrate_log(sim):
    log = ironcal.read_log(sim["log"])
    cal = ironcal.calibrate(log["t"], log["gyro"], log["accel"], log["mag"], mag_t=log["mag_t"],
                            field_units=log["field_units"])
    assert np.array_equal(cal.S, ironcal.calibrate_log(sim["log"]).S)


def test_flight_arrays_with_current_and_gnss_equal_calibrate_log(cli, tmp_path):
    log_path = str(tmp_path / "flight.bin")  # ArduPilot DataFlash: current varies, GNSS fixes, FRD axes
    status, _, err = cli("simulate", "--seed", "4", "--format", "bin", "--profile", "flight",
                         "--current-coupling", "0.002,0,-0.001", "-o", log_path)
    assert status == 0, err
    cal = ironcal.calibrate_log(log_path, forward="+x")
    assert cal.current_per_ampere is not None and cal.current_per_ampere.shape == (3,)
    log = ironcal.read_log(log_path)
    assert len(log["current_t"]) > 0 and log["position"].shape[1] == 5 and len(log["position"]) > 0
    same = ironcal.calibrate(log["t"], log["gyro"], log["accel"], log["mag"], mag_t=log["mag_t"],
                             current_t=log["current_t"], current_amps=log["current_amps"], position=log["position"],
                             field_units=log["field_units"], forward="+x")
    assert np.array_equal(same.S, cal.S)
    assert np.array_equal(same.current_per_ampere, cal.current_per_ampere)


def test_bad_arrays_are_input_errors():
    t = np.arange(100) * 0.01
    g, a, m = np.zeros((100, 3)), np.tile([0, 0, 9.81], (100, 1)), np.tile([0.2, 0, -0.4], (100, 1))
    with pytest.raises(ironcal.InputError, match="time goes backwards"):
        ironcal.calibrate(t[::-1].copy(), g, a, m)
    bad = m.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ironcal.InputError, match="arrays:6: mag: value is not finite"):
        ironcal.calibrate(t, g, a, bad)
    with pytest.raises(ironcal.InputError, match="only 5 distinct magnetometer samples"):
        ironcal.calibrate(t, g, a, m[:5], mag_t=t[:5])


def test_read_log_gives_arrays(sim):
    log = ironcal.read_log(sim["log"])
    n, m = len(log["t"]), len(log["mag_t"])
    assert n >= 10 and m >= 10
    assert log["gyro"].shape == (n, 3) and log["accel"].shape == (n, 3) and log["mag"].shape == (m, 3)
    assert log["truth_q"].shape == (len(log["truth_t"]), 4)
    assert np.all(np.diff(log["t"]) >= 0)
    assert log["field_units"] == "log" and log["source"] == "csv"  # the simulated CSV's header names no unit
    # The window and the column mapping of the log flags.
    part = ironcal.read_log(sim["log"], from_s=10.0, to_s=20.0)
    assert part["t"].min() >= 10.0 and part["t"].max() <= 20.0


def test_column_mapping_and_units(sim, tmp_path):
    with open(sim["log"]) as f:
        header, rest = f.read().split("\n", 1)
    cols = header.split(",")
    renamed = ["time_ms" if c == "t" else "G_" + c if c.startswith("g") and not c.startswith("gt") else c for c in cols]
    rows = [r.split(",") for r in rest.splitlines() if r]
    lines = [",".join(renamed)]
    for r in rows:  # time in ms, gyro in deg/s
        r = list(r)
        r[0] = repr(float(r[0]) * 1000)
        for i, c in enumerate(cols):
            if c in ("gx", "gy", "gz") and r[i]:
                r[i] = repr(float(r[i]) * 180 / np.pi)
        lines.append(",".join(r))
    path = tmp_path / "renamed.csv"
    path.write_text("\n".join(lines) + "\n")
    mapping = dict(columns={"t": "time_ms", "gx": "G_gx", "gy": "G_gy", "gz": "G_gz"}, time_units="ms",
                   gyro_units="deg/s")
    a, b = ironcal.read_log(str(path), **mapping), ironcal.read_log(sim["log"])
    np.testing.assert_allclose(a["t"], b["t"], rtol=1e-12)
    np.testing.assert_allclose(a["gyro"], b["gyro"], rtol=1e-12, atol=1e-15)
    # The same mapping as the CLI's --columns text.
    c = ironcal.read_log(str(path), columns="t=time_ms,gx=G_gx,gy=G_gy,gz=G_gz", time_units="ms", gyro_units="deg/s")
    assert np.array_equal(a["gyro"], c["gyro"])


def test_apply_reproduces_the_calibrated_field(sim, cli):
    out = sim["dir"] / "applied.csv"
    status, _, err = cli("apply", sim["cal"], sim["log"], "-o", out)
    assert status == 0, err
    table = np.genfromtxt(out, delimiter=",", names=True)
    cal = ironcal.Calibration.from_json(sim["cal_text"])
    raw = ironcal.read_log(sim["log"])["mag"]  # the CLI prints it rounded to 9 digits
    np.testing.assert_allclose(raw, np.column_stack([table["mx"], table["my"], table["mz"]]), rtol=1e-8)
    want = np.column_stack([table["mx_cal"], table["my_cal"], table["mz_cal"]])
    got = cal.apply(raw)
    assert got.shape == raw.shape
    np.testing.assert_allclose(got, want, rtol=2e-8, atol=1e-12)  # the CLI prints 9 digits
    np.testing.assert_allclose(cal.apply(raw[0]), got[0], rtol=0, atol=0)
    S = cal.S  # calibrated = S0 + S1..3 @ raw (DESIGN.md eq. 2)
    np.testing.assert_allclose(got, S[:, 0] + raw @ S[:, 1:].T, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("fmt", ["ardupilot", "px4", "qgc", "c-header"])
def test_export_equals_cli(sim, cli, fmt):
    # The simulated CSV does not say its unit (gauss): the export needs it declared.
    status, out, err = cli("export", sim["cal"], "--format", fmt, "--field-units", "gauss")
    assert status == 0, err
    cal = ironcal.Calibration.from_json(sim["cal_text"], sim["cal"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert ironcal.export(cal, fmt, field_units="gauss") == out
        # A fresh result exports the same once named as the file it would be written to.
        assert ironcal.export(ironcal.calibrate_log(sim["log"]), fmt, field_units="gauss", name=sim["cal"]) == out
    if fmt == "ardupilot":
        status, out, err = cli("export", sim["cal"], "--format", fmt, "--field-units", "gauss", "--no-custom-rotation",
                               "--instance", "1")
        assert status == 0, err
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert ironcal.export(cal, fmt, instance=1, field_units="gauss", custom_rotation=False) == out
        cli_warnings = [line[len("ironcal: warning: "):] for line in err.splitlines()]
        assert [str(w.message) for w in caught] == cli_warnings


def test_export_bad_format(sim, cli):
    status, _, err = cli("export", sim["cal"], "--format", "betaflight")
    cal = ironcal.Calibration.from_json(sim["cal_text"])
    with pytest.raises(ironcal.InputError) as e:
        ironcal.export(cal, "betaflight")
    assert e.value.exit_code == status == 2
    assert "ironcal: " + str(e.value) == err.strip().splitlines()[-1]


@pytest.mark.parametrize("bad", ["time_backwards.csv", "nan_cell.csv", "too_few_mag.csv", "no_header.csv", "missing.csv"])
def test_bad_file_raises_with_the_cli_status(cli, sim, bad):
    import os
    path = os.path.join(os.path.dirname(__file__), "..", "..", "tests", "data", "bad", bad)
    path = os.path.relpath(path)
    status, _, err = cli("calibrate", path, "-o", sim["dir"] / "never.json")
    assert status == 2
    with pytest.raises(ironcal.InputError) as e:
        ironcal.calibrate_log(path)
    assert e.value.exit_code == status
    assert isinstance(e.value, ironcal.Error)
    assert "ironcal: " + str(e.value) == err.strip().splitlines()[-1]  # the CLI's one line


def test_motion_that_cannot_calibrate_is_exit_3(cli, tmp_path):
    log = str(tmp_path / "flat.csv")
    assert cli("simulate", "--seed", "2", "--tilt", "0", "-o", log)[0] == 0
    status, _, err = cli("calibrate", log, "-o", tmp_path / "cal.json")
    assert status == 3
    with pytest.raises(ironcal.DegenerateDataError) as e:
        ironcal.calibrate_log(log)
    assert e.value.exit_code == 3 and isinstance(e.value, ironcal.Error)
    assert "ironcal: " + str(e.value) == err.strip().splitlines()[-1]
    assert "tilt about 30" in str(e.value)


def test_bad_option_is_input_error(sim):
    with pytest.raises(ironcal.InputError, match="--method"):
        ironcal.calibrate_log(sim["log"], method="magic")
    with pytest.raises(ironcal.InputError, match="--gyro-axes"):
        ironcal.read_log(sim["log"], gyro_axes="x,x,z")
    with pytest.raises(TypeError, match="inclination"):
        ironcal.calibrate_log(sim["log"], inclination=60)  # degrees are spelled inclination_deg
    with pytest.raises(ironcal.InputError, match="shape"):
        ironcal.calibrate(np.zeros(20), np.zeros((20, 2)), np.zeros((20, 3)), np.zeros((20, 3)))


def test_options_reach_the_library(sim, cli):
    status, _, err = cli("calibrate", sim["log"], "--method", "ellipsoid", "--from", "5", "--heading0-sigma", "2", "--accept-poor",
                         "-o", sim["dir"] / "e.json")
    assert status == 0, err
    with open(sim["dir"] / "e.json") as f:
        want = json.load(f)
    cal = ironcal.calibrate_log(sim["log"], method="ellipsoid", from_s=5, heading0_sigma_deg=2, accept_poor=True)
    assert cal.method == "ellipsoid"
    assert np.array_equal(cal.S, np.array(want["S"], dtype=float))
    assert want["diagnostics"]["quality"] == "poor"  # the ellipsoid cannot see the 3° misalignment, and says so


def test_json_round_trip(sim):
    cal = ironcal.calibrate_log(sim["log"])
    back = ironcal.Calibration.from_json(cal.to_json())
    assert np.array_equal(back.S, cal.S)
    assert back.method == cal.method and back.field_units == cal.field_units == "log"
    assert back.heading0 == cal.heading0 and back.inclination == cal.inclination
    assert back.horizontal_field == cal.horizontal_field
    assert back.to_json() == cal.to_json()
    with pytest.raises(ironcal.InputError) as e:
        ironcal.Calibration.from_json("{}", "x.json")
    assert e.value.exit_code == 2 and str(e.value).startswith("x.json")


def test_diagnostics(sim):
    cal = ironcal.calibrate_log(sim["log"])
    assert cal.k.shape == (3, 3) and cal.b.shape == (3,)
    assert cal.S_sigma.shape == (3, 4) and np.all(cal.S_sigma > 0)
    assert cal.heading0_sigma > 0 and cal.inclination_sigma > 0
    pred = cal.predicted_heading_error_deg
    assert sorted(pred) == [0, 30, 60] and 0 < pred[30] < 5
    listed = sim["cal_json"]["predicted_heading_error_deg"]
    assert {int(k): v for k, v in listed.items()} == pred
    assert cal.samples_used > 0 and cal.iterations > 0 and cal.summary.startswith("method: refined")


def test_export_out_of_range_is_exit_3(sim, cli, tmp_path):
    doc = json.loads(sim["cal_text"])
    doc["field_units"] = "gauss"  # the simulated CSV's unit, declared
    for row in doc["S"]:
        row[0] = 3.0  # a hard iron of about 3 gauss per axis, beyond ArduPilot's 1800 mGauss
    path = tmp_path / "far.json"
    path.write_text(json.dumps(doc))
    status, _, err = cli("export", path, "--format", "ardupilot")
    assert status == 3
    cal = ironcal.Calibration.from_json(path.read_text(), str(path))
    with pytest.raises(ironcal.DegenerateDataError) as e:
        ironcal.export(cal, "ardupilot")
    assert e.value.exit_code == 3
    assert "ironcal: " + str(e.value) == err.strip().splitlines()[-1]
    status, out, _ = cli("export", path, "--format", "ardupilot", "--force")
    assert status == 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert ironcal.export(cal, "ardupilot", force=True) == out
    assert caught


def test_threads_calibrate_in_parallel(sim):
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(2) as pool:  # the GIL is released: both run, and give the one result
        a, b = pool.map(lambda _: ironcal.calibrate_log(sim["log"]), range(2))
    assert np.array_equal(a.S, b.S)


def test_time_offset_estimated_and_read_back(cli, tmp_path):
    log = str(tmp_path / "late.csv")
    assert cli("simulate", "--seed", "3", "--mag-delay", "0.02", "-o", log)[0] == 0
    cal = ironcal.calibrate_log(log)
    assert abs(cal.magnetometer_time_offset_s - 0.02) < 0.001
    assert 0 < cal.magnetometer_time_offset_sigma_s < 0.002
    back = ironcal.Calibration.from_json(cal.to_json())
    assert back.magnetometer_time_offset_s == cal.magnetometer_time_offset_s
    off = ironcal.calibrate_log(log, time_offset=False)
    assert off.magnetometer_time_offset_s == 0 and off.magnetometer_time_offset_sigma_s is None
    assert "EKF2_MAG_DELAY" in ironcal.export(cal, "px4", field_units="gauss")
