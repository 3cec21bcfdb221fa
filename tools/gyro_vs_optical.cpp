// The gyro against the optical truth of a BROAD trial (docs/accuracy.md, "What the gyro bias
// absorbs"): each rest's mean gyro rate (the bias), and a fit of the rate correction
// ω = R·(I + E)·(ω_gyro − b) that makes the gyro's integrated increments over windows of W
// samples match the optical ones (R: the optical body frame's rotation from the IMU's).
// Standalone, Eigen only:
//   clang++ -O2 -std=c++17 -I/usr/include/eigen3 tools/gyro_vs_optical.cpp -o /tmp/gyro_vs_optical
//   /tmp/gyro_vs_optical TRIAL.csv LAG_S W MODEL    (MODEL: bias | scale | symmetric)
// LAG_S: the optical attitude read at the gyro's stamp + LAG_S (−0.006 fits best on 01, 02, 08).
#include <Eigen/Dense>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

using namespace Eigen;

namespace {
struct Row {
  double t;
  Vector3d g;
  Quaterniond q;
  int moving;
  bool has_q;
};
Quaterniond exp_q(const Vector3d& v) {
  const double a = v.norm();
  return a < 1e-12 ? Quaterniond(1, v(0) / 2, v(1) / 2, v(2) / 2) : Quaterniond(AngleAxisd(a, v / a));
}
Vector3d log_q(Quaterniond q) {
  if (q.w() < 0) q.coeffs() *= -1;
  const AngleAxisd aa(q);
  return aa.axis() * aa.angle();
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s TRIAL.csv LAG_S W bias|scale|symmetric\n", argv[0]);
    return 2;
  }
  std::ifstream f(argv[1]);
  const double lag = std::atof(argv[2]);
  const int W = std::atoi(argv[3]);
  const std::string model = argv[4];
  std::string line;
  std::getline(f, line);
  std::vector<Row> rows;
  while (std::getline(f, line)) {  // t,gx,gy,gz,ax,ay,az,mx,my,mz,gt_qw,gt_qx,gt_qy,gt_qz,moving
    std::vector<std::string> c;
    std::stringstream ss(line);
    std::string x;
    while (std::getline(ss, x, ',')) c.push_back(x);
    c.resize(15);
    Row r;
    r.t = std::stod(c[0]);
    for (int i = 0; i < 3; i++) r.g(i) = std::stod(c[1 + i]);
    r.has_q = !c[10].empty();
    r.q = r.has_q ? Quaterniond(std::stod(c[10]), std::stod(c[11]), std::stod(c[12]), std::stod(c[13])).normalized()
                  : Quaterniond::Identity();
    r.moving = std::atoi(c[14].c_str());
    rows.push_back(r);
  }
  const int n = static_cast<int>(rows.size());
  for (int s = 0; s < n;) {  // the rests (moving == 0), 100 samples trimmed at each end
    int e = s;
    while (e < n && rows[e].moving == rows[s].moving) e++;
    if (rows[s].moving == 0 && e - s > 300) {
      Vector3d mean = Vector3d::Zero();
      for (int i = s + 100; i < e - 100; i++) mean += rows[i].g;
      mean /= e - s - 200;
      std::printf("rest %7.2f–%7.2f s: mean gyro % .5f % .5f % .5f rad/s\n", rows[s].t, rows[e - 1].t, mean(0), mean(1), mean(2));
    }
    s = e;
  }
  const double dt = (rows[n - 1].t - rows[0].t) / (n - 1);
  auto optical_at = [&](double t, bool& ok) {
    const double fi = (t - rows[0].t) / dt;
    const int j = static_cast<int>(fi);
    ok = j >= 0 && j + 1 < n && rows[j].has_q && rows[j + 1].has_q;
    return ok ? rows[j].q.slerp(fi - j, rows[j + 1].q) : Quaterniond::Identity();
  };
  struct Window {
    int from, to;
    Quaterniond optical;
  };
  std::vector<Window> win;
  for (int i = 0; i + W < n; i += W) {
    bool a, b;
    const Quaterniond qa = optical_at(rows[i].t + lag, a), qb = optical_at(rows[i + W].t + lag, b);
    if (a && b) win.push_back({i, i + W, qa.conjugate() * qb});
  }
  // p = [E (9, row-major), b (3), R (3, rotation vector)]; the model picks the free ones.
  std::vector<int> active = {9, 10, 11, 12, 13, 14};
  if (model == "scale") active.push_back(0);
  if (model == "symmetric") active.insert(active.end(), {0, 1, 2, 4, 5, 8});
  auto unpack = [&](const VectorXd& p, Matrix3d& E, Vector3d& b, Matrix3d& R) {
    E << p(0), p(1), p(2), p(1), p(4), p(5), p(2), p(5), p(8);
    if (model == "scale") E = p(0) * Matrix3d::Identity();
    b = p.segment<3>(9);
    R = exp_q(p.segment<3>(12)).toRotationMatrix();
  };
  auto residual = [&](const VectorXd& p) {
    Matrix3d E, R;
    Vector3d b;
    unpack(p, E, b, R);
    VectorXd r(3 * win.size());
    for (size_t k = 0; k < win.size(); k++) {
      Quaterniond q = Quaterniond::Identity();
      for (int j = win[k].from; j < win[k].to; j++)
        q = q * exp_q(R * ((Matrix3d::Identity() + E) * (rows[j].g - b)) * (rows[j + 1].t - rows[j].t));
      r.segment<3>(3 * k) = log_q(win[k].optical.conjugate() * q);
    }
    return r;
  };
  VectorXd p = VectorXd::Zero(15);
  MatrixXd J(3 * win.size(), active.size());
  for (int it = 0; it < 8; it++) {  // Gauss–Newton, numeric Jacobian
    const VectorXd r = residual(p);
    for (size_t a = 0; a < active.size(); a++) {
      VectorXd pp = p;
      pp(active[a]) += 1e-6;
      J.col(a) = (residual(pp) - r) / 1e-6;
    }
    const VectorXd d = (J.transpose() * J).ldlt().solve(-J.transpose() * r);
    for (size_t a = 0; a < active.size(); a++) p(active[a]) += d(a);
    if (d.norm() < 1e-10) break;
  }
  const VectorXd r = residual(p);
  const MatrixXd C = (J.transpose() * J).inverse() * (r.squaredNorm() / (r.size() - active.size()));
  Matrix3d E, R;
  Vector3d b;
  unpack(p, E, b, R);
  std::printf("%s, windows of %d samples (%zu): residual RMS %.2e rad, optical frame %.2f° from the IMU's\n", model.c_str(), W,
              win.size(), std::sqrt(r.squaredNorm() / r.size()), p.segment<3>(12).norm() * 57.29578);
  std::printf("  bias % .5f % .5f % .5f rad/s (1σ %.5f %.5f %.5f)\n", b(0), b(1), b(2), std::sqrt(C(0, 0)), std::sqrt(C(1, 1)),
              std::sqrt(C(2, 2)));
  std::printf("  E ×1e3: [% .2f % .2f % .2f; % .2f % .2f % .2f; % .2f % .2f % .2f]\n", 1e3 * E(0, 0), 1e3 * E(0, 1), 1e3 * E(0, 2),
              1e3 * E(1, 0), 1e3 * E(1, 1), 1e3 * E(1, 2), 1e3 * E(2, 0), 1e3 * E(2, 1), 1e3 * E(2, 2));
}
