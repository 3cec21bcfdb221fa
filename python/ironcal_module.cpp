// The Python module `ironcal` (docs/python.md): a thin layer over the library the CLI uses.
// Keywords fill the CLI's own flag structs (app/log_flags.hpp, app/calibrate_flags.hpp), so a
// keyword means what its flag means, with the same defaults and the same error messages.
#include "calibrate_flags.hpp"
#include "io/calibration_json.hpp"
#include "io/export_file.hpp"
#include "io/log_csv.hpp"
#include "ironcal/distortion.hpp"
#include "log_flags.hpp"
#include "pipeline/calibrate.hpp"
#include "report/report.hpp"
#include "util/errors.hpp"

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdio>
#include <optional>
#include <string>
#include <vector>

namespace py = pybind11;
using namespace ironcal;
using namespace ironcal::app;

namespace {

PyObject* g_error = nullptr;       // ironcal.Error, exit_code 1
PyObject* g_input = nullptr;       // ironcal.InputError, exit_code 2
PyObject* g_degenerate = nullptr;  // ironcal.DegenerateDataError, exit_code 3

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

// ---- keywords ---------------------------------------------------------------------------------

/// Takes the keywords it knows out of a copy of the caller's; rejects the rest.
class Keywords {
 public:
  explicit Keywords(const py::kwargs& kw) {
    for (auto item : kw) left_[py::cast<std::string>(item.first)] = py::reinterpret_borrow<py::object>(item.second);
  }
  template <class T> bool take(const char* name, T& out) {
    const auto it = left_.find(name);
    if (it == left_.end()) return false;
    const py::object v = it->second;
    left_.erase(it);
    if (v.is_none()) return false;
    out = py::cast<T>(v);
    return true;
  }
  py::object take_object(const char* name) {
    const auto it = left_.find(name);
    if (it == left_.end()) return py::none();
    py::object v = it->second;
    left_.erase(it);
    return v;
  }
  void finish(const char* function) const {
    if (left_.empty()) return;
    std::string names;
    for (const auto& [k, v] : left_) names += (names.empty() ? "" : ", ") + k;
    throw py::type_error(std::string(function) + "() got unexpected keyword argument(s): " + names);
  }

 private:
  std::map<std::string, py::object> left_;
};

/// The log flags (docs/logs.md) as keywords: gyro_units, accel_units, time_units, accel_sign,
/// columns (dict or the --columns text), gyro_axes, accel_axes, mag_axes, from_s, to_s,
/// allow_saturation, mag_instance.
LogOptions log_options(Keywords& kw) {
  cli::LogFlags f;
  kw.take("gyro_units", f.gyro_units);
  kw.take("accel_units", f.accel_units);
  kw.take("time_units", f.time_units);
  kw.take("accel_sign", f.accel_sign);
  std::optional<std::map<std::string, std::string>> columns;
  const py::object c = kw.take_object("columns");
  if (py::isinstance<py::str>(c)) f.columns = py::cast<std::string>(c);
  else if (!c.is_none()) columns = py::cast<std::map<std::string, std::string>>(c);
  kw.take("gyro_axes", f.gyro_axes);
  kw.take("accel_axes", f.accel_axes);
  kw.take("mag_axes", f.mag_axes);
  kw.take("from_s", f.from);
  kw.take("to_s", f.to);
  kw.take("allow_saturation", f.allow_saturation);
  int mag_instance = -1;
  if (kw.take("mag_instance", mag_instance)) {
    if (mag_instance < 0) throw InputError("--mag: the sensor_mag instance must be non-negative");
    f.mag = std::to_string(mag_instance);
  }
  kw.take("mag_units", f.mag_units);
  LogOptions o = f.options();
  if (columns) o.columns = *columns;
  return o;
}

/// The calibrate flags as keywords (docs/python.md): degrees where the CLI takes degrees (*_deg).
cli::CalibrateFlags calibrate_flags(Keywords& kw, const std::string& method) {
  cli::CalibrateFlags f;
  f.method = method;
  kw.take("forward", f.forward);
  kw.take("attitude", f.attitude);
  kw.take("inclination_deg", f.inclination);
  kw.take("heading0_deg", f.heading0);
  kw.take("inclination_sigma_deg", f.inclination_sigma);
  kw.take("heading0_sigma_deg", f.heading0_sigma);
  kw.take("horizontal_field", f.horizontal_field);
  bool on = true;
  if (kw.take("gyro_bias", on)) f.no_gyro_bias = !on;
  on = true;
  if (kw.take("time_offset", on)) f.no_time_offset = !on;
  on = false;
  if (kw.take("gyro_scale", on)) f.gyro_scale = on;
  if (kw.take("gyro_matrix", on)) f.gyro_matrix = on;
  if (kw.take("gyro_datasheet", on)) f.gyro_datasheet = on;
  on = true;
  if (kw.take("prior", on)) f.prior = on;
  on = true;
  if (kw.take("split", on)) f.no_split = !on;
  kw.take("gate", f.gate);
  kw.take("weight_by_time", f.weight_by_time);
  kw.take("accept_poor", f.accept_poor);
  kw.take("max_predicted_error_deg", f.max_predicted_error);
  const py::object loc = kw.take_object("location");
  if (py::isinstance<py::str>(loc)) {
    f.location = py::cast<std::string>(loc);
  } else if (!loc.is_none()) {  // (lat_deg, lon_deg[, alt_m]) as the --location text, exactly
    for (double v : py::cast<std::vector<double>>(loc)) {
      char b[40];
      std::snprintf(b, sizeof b, "%.17g", v);
      f.location += (f.location.empty() ? "" : ",") + std::string(b);
    }
  }
  kw.take("date", f.date);
  bool current = false;
  if (kw.take("current", current)) (current ? f.current : f.no_current) = true;
  return f;
}

std::vector<Eigen::Vector3d> rows3(const Array& a, const char* what) {
  if (a.ndim() != 2 || a.shape(1) != 3) throw InputError(std::string(what) + ": expected an array of shape (N, 3)");
  std::vector<Eigen::Vector3d> v(static_cast<size_t>(a.shape(0)));
  const double* p = a.data();
  for (size_t k = 0; k < v.size(); ++k) v[k] = Eigen::Vector3d(p[3 * k], p[3 * k + 1], p[3 * k + 2]);
  return v;
}

std::vector<double> column(const Array& a, const char* what) {
  if (a.ndim() != 1) throw InputError(std::string(what) + ": expected a one-dimensional array");
  return std::vector<double>(a.data(), a.data() + a.shape(0));
}

// ---- results ----------------------------------------------------------------------------------

/// A calibration: the full result of calibrate(), or what a calibration JSON holds (from_json).
struct Calibration {
  std::optional<CalibrationResult> result;
  CalibrationFile file;
  std::string json, name;

  static Calibration of(CalibrationResult r) {
    Calibration c;
    c.json = calibration_to_json(r, prediction_json(r));  // what `ironcal calibrate -o` writes
    c.name = r.log_path.empty() ? "calibration" : r.log_path;
    c.file = calibration_from_json(c.json, c.name);
    c.result = std::move(r);
    return c;
  }
  const CalibrationResult* r() const { return result ? &*result : nullptr; }
};

template <class T> py::object opt(const std::optional<T>& v) { return v ? py::cast(*v) : py::none(); }

Calibration run_calibrate(const Log& log, const CalibrateOptions& opt) {
  CalibrationResult r;
  {
    py::gil_scoped_release nogil;
    r = calibrate(log, opt);
  }
  return Calibration::of(std::move(r));
}

py::array_t<double> to_array(const std::vector<Eigen::Vector3d>& v) {
  py::array_t<double> a({static_cast<py::ssize_t>(v.size()), py::ssize_t(3)});
  double* p = a.mutable_data();
  for (size_t k = 0; k < v.size(); ++k)
    for (int i = 0; i < 3; ++i) p[3 * k + i] = v[k](i);
  return a;
}

py::dict log_dict(const Log& log) {
  py::dict d;
  const size_t n = log.imu.size(), m = log.mag.size();
  py::array_t<double> t(static_cast<py::ssize_t>(n)), mt(static_cast<py::ssize_t>(m));
  std::vector<Eigen::Vector3d> gyro(n), accel(n), mag(m);
  for (size_t k = 0; k < n; ++k) {
    t.mutable_data()[k] = log.imu[k].t;
    gyro[k] = log.imu[k].gyro;
    accel[k] = log.imu[k].accel;
  }
  for (size_t k = 0; k < m; ++k) {
    mt.mutable_data()[k] = log.mag[k].t;
    mag[k] = log.mag[k].mag;
  }
  d["t"] = t;
  d["gyro"] = to_array(gyro);
  d["accel"] = to_array(accel);
  d["mag_t"] = mt;
  d["mag"] = to_array(mag);
  const auto quats = [](const std::vector<TruthSample>& s, const char* tk, const char* qk, py::dict& out) {
    py::array_t<double> tt(static_cast<py::ssize_t>(s.size())), q({static_cast<py::ssize_t>(s.size()), py::ssize_t(4)});
    for (size_t k = 0; k < s.size(); ++k) {
      tt.mutable_data()[k] = s[k].t;
      const Eigen::Quaterniond& x = s[k].q_b2t;
      double* p = q.mutable_data() + 4 * k;
      p[0] = x.w(), p[1] = x.x(), p[2] = x.y(), p[3] = x.z();
    }
    out[tk] = tt;
    out[qk] = q;
  };
  quats(log.truth, "truth_t", "truth_q", d);
  py::array_t<bool> moving(static_cast<py::ssize_t>(log.truth.size()));
  for (size_t k = 0; k < log.truth.size(); ++k) moving.mutable_data()[k] = log.truth[k].moving;
  d["truth_moving"] = moving;
  quats(log.fc_attitude, "fc_attitude_t", "fc_attitude_q", d);
  py::array_t<double> ct(static_cast<py::ssize_t>(log.current.size())), ca(static_cast<py::ssize_t>(log.current.size()));
  for (size_t k = 0; k < log.current.size(); ++k) ct.mutable_data()[k] = log.current[k].t, ca.mutable_data()[k] = log.current[k].amps;
  d["current_t"] = ct;
  d["current_amps"] = ca;
  py::array_t<double> pos({static_cast<py::ssize_t>(log.position.size()), py::ssize_t(5)});
  for (size_t k = 0; k < log.position.size(); ++k) {
    const PositionFix& f = log.position[k];
    double* p = pos.mutable_data() + 5 * k;
    p[0] = f.t, p[1] = f.lat_rad, p[2] = f.lon_rad, p[3] = f.alt_m, p[4] = f.unix_s;
  }
  d["position"] = pos;  // columns t, lat_rad, lon_rad, alt_m, unix_s
  py::list sat;
  for (const TimeSpan& s : log.gyro_saturated) sat.append(py::make_tuple(s.from, s.to));
  d["gyro_saturated"] = sat;
  d["field_units"] = log.field_units;
  d["source"] = log.source;
  d["path"] = log.path;
  d["held_mag_rows"] = log.held_mag_rows;
  d["warnings"] = log.warnings;
  d["notes"] = log.notes;
  return d;
}

py::object exception(const char* name, const char* doc, PyObject* base, int exit_code, py::module_& m) {
  PyObject* e = PyErr_NewExceptionWithDoc((std::string("ironcal.") + name).c_str(), doc, base, nullptr);
  if (!e) throw py::error_already_set();
  py::object o = py::reinterpret_borrow<py::object>(e);  // one reference stays, for the translator
  o.attr("exit_code") = exit_code;
  m.attr(name) = o;
  return o;
}

}  // namespace

PYBIND11_MODULE(ironcal, m) {
  m.doc() = "ironcal: soft- and hard-iron magnetometer calibration (docs/python.md)";
  g_error = exception("Error", "An error of ironcal; exit_code is the CLI's exit status for it.", PyExc_Exception, 1, m).ptr();
  g_input = exception("InputError", "Bad input or bad options (the CLI exits 2).", g_error, 2, m).ptr();
  g_degenerate = exception("DegenerateDataError", "The data cannot support a calibration (the CLI exits 3).", g_error, 3, m).ptr();
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const InputError& e) {  // the message the CLI prints after "ironcal: "
      PyErr_SetString(g_input, e.what());
    } catch (const DegenerateData& e) {
      PyErr_SetString(g_degenerate, (std::string("cannot calibrate: ") + e.what()).c_str());
    }
  });

  py::class_<Calibration>(m, "Calibration", "A calibration: calibrate()'s result, or a calibration JSON (from_json).")
      .def_property_readonly("method", [](const Calibration& c) { return c.file.method; })
      .def_property_readonly("S", [](const Calibration& c) -> Eigen::Matrix<double, 3, 4> { return c.r() ? c.r()->S : c.file.S; },
                             "3x4 [S0 | S1..3]: calibrated = S0 + S1..3 @ raw (DESIGN.md eq. 2)")
      .def_property_readonly("k", [](const Calibration& c) { return c.r() ? py::cast(Eigen::Matrix3d(c.r()->k)) : py::none(); })
      .def_property_readonly("b", [](const Calibration& c) { return c.r() ? py::cast(Eigen::Vector3d(c.r()->b)) : py::none(); })
      .def_property_readonly("S_sigma", [](const Calibration& c) { return c.r() ? opt(c.r()->S_sigma) : py::none(); })
      .def_property_readonly("S_covariance", [](const Calibration& c) { return c.r() ? opt(c.r()->S_covariance) : py::none(); })
      .def_property_readonly("heading0", [](const Calibration& c) { return opt(c.file.heading0); }, "rad")
      .def_property_readonly("inclination", [](const Calibration& c) { return opt(c.file.inclination); }, "rad")
      .def_property_readonly("heading0_sigma", [](const Calibration& c) { return c.r() ? opt(c.r()->heading0_sigma) : py::none(); })
      .def_property_readonly("inclination_sigma",
                             [](const Calibration& c) { return c.r() ? opt(c.r()->inclination_sigma) : py::none(); })
      .def_property_readonly("horizontal_field", [](const Calibration& c) { return opt(c.file.horizontal_field); })
      .def_property_readonly("field_units", [](const Calibration& c) { return c.file.field_units; })
      .def_property_readonly("current_per_ampere", [](const Calibration& c) { return opt(c.file.current_per_ampere); })
      .def_property_readonly("magnetometer_time_offset_s", [](const Calibration& c) { return c.file.magnetometer_time_offset_s; },
                             "s: the sample stamped t was measured at t - offset (0 when not estimated)")
      .def_property_readonly("magnetometer_time_offset_sigma_s",
                             [](const Calibration& c) { return c.r() ? opt(c.r()->magnetometer_time_offset_sigma_s) : py::none(); })
      .def_property_readonly("gyro_bias", [](const Calibration& c) { return c.r() ? opt(c.r()->gyro_bias) : py::none(); }, "rad/s")
      .def_property_readonly("gyro_scale_correction", [](const Calibration& c) { return c.r() ? opt(c.r()->gyro_scale_correction) : py::none(); },
                             "δs: the rate is (1 + δs)× the gyro's")
      .def_property_readonly("gyro_rate_correction", [](const Calibration& c) { return c.r() ? opt(c.r()->gyro_rate_correction) : py::none(); },
                             "E (gyro_matrix): the rate is (I + E)× the gyro's")
      .def_property_readonly("gyro_bias_sigma", [](const Calibration& c) { return c.r() ? opt(c.r()->gyro_bias_sigma) : py::none(); })
      .def_property_readonly("residual_rms", [](const Calibration& c) { return c.r() ? py::cast(c.r()->residual_rms) : py::none(); })
      .def_property_readonly("samples_used", [](const Calibration& c) { return c.r() ? py::cast(c.r()->samples_used) : py::none(); })
      .def_property_readonly("samples_rejected",
                             [](const Calibration& c) { return c.r() ? py::cast(c.r()->samples_rejected) : py::none(); })
      .def_property_readonly("iterations", [](const Calibration& c) { return c.r() ? py::cast(c.r()->iterations) : py::none(); })
      .def_property_readonly("static_period_s", [](const Calibration& c) { return c.r() ? py::cast(c.r()->static_period_s) : py::none(); })
      .def_property_readonly("noise_at_rest", [](const Calibration& c) { return c.r() ? py::cast(c.r()->noise_at_rest) : py::none(); })
      .def_property_readonly("limited_by", [](const Calibration& c) { return c.r() ? py::cast(c.r()->limited_by) : py::none(); })
      .def_property_readonly("weakest_parameters",
                             [](const Calibration& c) { return c.r() ? py::cast(c.r()->weakest_parameters) : py::none(); })
      .def_property_readonly("information_condition",
                             [](const Calibration& c) { return c.r() ? py::cast(c.r()->information_condition) : py::none(); })
      .def_property_readonly("poor", [](const Calibration& c) { return c.r() ? py::cast(c.r()->poor) : py::none(); })
      .def_property_readonly("marginal", [](const Calibration& c) { return c.r() ? py::cast(c.r()->marginal) : py::none(); })
      .def_property_readonly("source", [](const Calibration& c) { return c.r() ? py::cast(c.r()->source) : py::none(); })
      .def_property_readonly("segment_used", [](const Calibration& c) {
        if (!c.r() || !c.r()->segment_used) return py::object(py::none());
        return py::object(py::make_tuple(c.r()->segment_used->from, c.r()->segment_used->to));
      })
      .def_property_readonly("rejected_ranges", [](const Calibration& c) {
        py::list l;
        if (c.r())
          for (const TimeRange& t : c.r()->rejected_ranges) l.append(py::make_tuple(t.from, t.to, t.samples));
        return l;
      }, "(from_s, to_s, samples) of the samples the gate rejected")
      .def_property_readonly("predicted_heading_error_deg", [](const Calibration& c) -> py::object {
        if (!c.r()) return py::none();
        const HeadingPrediction& p = c.r()->prediction;
        if (!p.available) return py::none();
        py::dict d;
        for (int i = 0; i < 3; ++i) d[py::int_(static_cast<int>(p.tilt_deg[i]))] = p.rms_deg[i];
        return d;
      }, "{tilt_deg: predicted 1-sigma heading error, deg} at tilts 0, 30, 60 (None without a covariance)")
      .def_property_readonly("warnings", [](const Calibration& c) { return c.r() ? c.r()->warnings : std::vector<std::string>{}; })
      .def_property_readonly("notes", [](const Calibration& c) { return c.r() ? c.r()->notes : std::vector<std::string>{}; })
      .def_property_readonly("summary", [](const Calibration& c) { return c.r() ? py::cast(format_summary(*c.r())) : py::none(); },
                             "the summary `ironcal calibrate` prints")
      .def("apply", [](const Calibration& c, const Array& raw) {
        const Eigen::Matrix<double, 3, 4> S = c.r() ? c.r()->S : c.file.S;
        const bool one = raw.ndim() == 1;
        if (!(one ? raw.shape(0) == 3 : raw.ndim() == 2 && raw.shape(1) == 3))
          throw InputError("apply: expected a field of shape (3,) or (N, 3)");
        const py::ssize_t n = one ? 1 : raw.shape(0);
        py::array_t<double> out(std::vector<py::ssize_t>(raw.shape(), raw.shape() + raw.ndim()));
        const double* p = raw.data();
        double* q = out.mutable_data();
        for (py::ssize_t k = 0; k < n; ++k) {
          const Eigen::Vector3d v = compensate<double>(S, Eigen::Vector3d(p[3 * k], p[3 * k + 1], p[3 * k + 2]));
          for (int i = 0; i < 3; ++i) q[3 * k + i] = v(i);
        }
        return out;
      }, py::arg("mag"), "the calibrated field of raw readings (N, 3) or (3,), log units (as `ironcal apply`'s mx_cal..)")
      .def("to_json", [](const Calibration& c) { return c.json; },
           "the calibration JSON `ironcal calibrate -o` writes (from_json: the text it was given)")
      .def_static("from_json", [](const std::string& text, const std::string& name) {
        Calibration c;
        c.file = calibration_from_json(text, name);
        c.json = text;
        c.name = name;
        return c;
      }, py::arg("text"), py::arg("name") = "calibration", "reads a calibration JSON; InputError naming `name` if bad")
      .def("__repr__", [](const Calibration& c) {
        return "<ironcal.Calibration method=" + c.file.method + (c.r() ? "" : " (from JSON)") + ">";
      });

  m.def("read_log", [](const std::string& path, py::kwargs kwargs) {
    Keywords kw(kwargs);
    const LogOptions o = log_options(kw);
    kw.finish("read_log");
    Log log;
    {
      py::gil_scoped_release nogil;
      log = read_log(path, o);
    }
    return log_dict(log);
  }, py::arg("path"),
        "reads a log (CSV, PX4 ULog, ArduPilot DataFlash) into a dict of numpy arrays; keywords as the log flags");

  m.def("calibrate_log", [](const std::string& path, py::kwargs kwargs) {
    Keywords kw(kwargs);
    std::string method = "refined";
    kw.take("method", method);
    const cli::CalibrateFlags flags = calibrate_flags(kw, method);
    const LogOptions log_opt = log_options(kw);
    kw.finish("calibrate_log");
    const CalibrateOptions opt = flags.options();
    CalibrationResult r;
    {
      py::gil_scoped_release nogil;
      r = calibrate_log(path, log_opt, opt);
    }
    return Calibration::of(std::move(r));
  }, py::arg("path"), "`ironcal calibrate PATH` with the flags as keywords (docs/python.md)");

  m.def("calibrate", [](const Array& t, const Array& gyro, const Array& accel, const Array& mag, const std::string& method,
                        py::kwargs kwargs) {
    Keywords kw(kwargs);
    const cli::CalibrateFlags flags = calibrate_flags(kw, method);
    SampleArrays a;
    a.imu_t = column(t, "t");
    a.gyro = rows3(gyro, "gyro");
    a.accel = rows3(accel, "accel");
    a.mag = rows3(mag, "mag");
    std::optional<Array> mag_t, current_t, current_amps;
    kw.take("mag_t", mag_t);
    kw.take("current_t", current_t);
    kw.take("current_amps", current_amps);
    a.mag_t = mag_t ? column(*mag_t, "mag_t") : a.imu_t;
    if (current_t.has_value() != current_amps.has_value()) throw InputError("current_t and current_amps: give both");
    if (current_t) a.current_t = column(*current_t, "current_t"), a.current_amps = column(*current_amps, "current_amps");
    std::optional<Array> position;
    if (kw.take("position", position)) {  // read_log's columns: t, lat_rad, lon_rad, alt_m, unix_s (NaN: unknown)
      if (position->ndim() != 2 || position->shape(1) != 5)
        throw InputError("position: expected an array of shape (P, 5): t, lat_rad, lon_rad, alt_m, unix_s");
      const double* p = position->data();
      for (py::ssize_t k = 0; k < position->shape(0); ++k, p += 5) a.position.push_back({p[0], p[1], p[2], p[3], p[4]});
    }
    kw.take("field_units", a.field_units);
    std::string name = "arrays";
    kw.take("name", name);
    bool allow_saturation = false;
    kw.take("allow_saturation", allow_saturation);
    CalibrateOptions opt = flags.options();
    std::optional<double> from, to;
    kw.take("from_s", from);
    kw.take("to_s", to);
    opt.window = time_window(from, to);
    kw.finish("calibrate");
    const Log log = log_from_arrays(a, name, allow_saturation);
    return run_calibrate(log, opt);
  }, py::arg("t"), py::arg("gyro"), py::arg("accel"), py::arg("mag"), py::arg("method") = "refined",
        "calibrates samples given as arrays (SI units, body axes; mag_t= when the magnetometer has its own times; "
        "current_t=, current_amps=, position= as read_log gives them)");

  m.def("export", [](const Calibration& c, const std::string& format, int instance, const std::string& field_units,
                     bool force, bool custom_rotation, const std::optional<std::string>& name, bool forced_external) {
    ExportResult r;
    try {
      r = export_calibration_file(c.file, name.value_or(c.name), {format, field_units, instance, force, custom_rotation, forced_external});
    } catch (const DegenerateData& e) {  // the CLI's word for a refused export
      PyErr_SetString(g_degenerate, (std::string("not exported: ") + e.what()).c_str());
      throw py::error_already_set();
    }
    if (!r.out_of_range.empty() || !r.warnings.empty()) {
      py::module_ warnings = py::module_::import("warnings");
      for (const std::string& w : r.out_of_range) warnings.attr("warn")(w);
      for (const std::string& w : r.warnings) warnings.attr("warn")(w);
    }
    return r.text;
  }, py::arg("cal"), py::arg("format"), py::arg("instance") = -1, py::arg("field_units") = "", py::arg("force") = false,
        py::arg("custom_rotation") = true, py::arg("name") = py::none(), py::arg("forced_external") = false,
        "`ironcal export`: firmware parameters (ardupilot|px4|qgc|c-header) as text; custom_rotation=False is "
        "--no-custom-rotation, forced_external=True --forced-external, instance=-1 the calibration's own slot; `name` is the file named in its header (default: the log's path or from_json's name)");
  m.attr("__version__") = "0.1.0";
}
