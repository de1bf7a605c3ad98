#pragma once
// Runner-like benchmark clouds: capsule bodies (head, trunk, arms, legs) swept over one 50 ms
// frame at sprint speed, so each cloud carries motion blur. Above one runner's worth of points,
// more runners stand side by side, keeping the surface density constant.
#include <cmath>
#include <random>
#include <vector>

namespace bench {

struct Capsule {
  double a[3], b[3], radius;
};

inline std::vector<Capsule> runner_pose(double x0, double y0, double phase) {
  const double leg = 0.75 * std::sin(phase), arm = 0.8 * std::sin(phase);
  std::vector<Capsule> parts;
  auto add = [&](double ax, double ay, double az, double bx, double by, double bz, double r) {
    parts.push_back({{x0 + ax, y0 + ay, az}, {x0 + bx, y0 + by, bz}, r});
  };
  add(0.05, 0, 1.55, 0.07, 0, 1.72, 0.095);  // head
  add(0.0, 0, 0.97, 0.04, 0, 1.42, 0.15);    // trunk
  for (int s = -1; s <= 1; s += 2) {
    const double l = s * leg, a = -s * arm;
    const double kx = 0.45 * std::sin(l), kz = 0.92 - 0.45 * std::cos(l);
    const double shin = l - 0.6 * (1 + std::sin(l + 0.5));
    add(0, s * 0.09, 0.92, kx, s * 0.09, kz, 0.075);
    add(kx, s * 0.09, kz, kx + 0.45 * std::sin(shin), s * 0.09, kz - 0.45 * std::cos(shin), 0.05);
    const double ex = 0.04 + 0.3 * std::sin(a), ez = 1.40 - 0.3 * std::cos(a);
    add(0.04, s * 0.19, 1.40, ex, s * 0.19, ez, 0.045);
    add(ex, s * 0.19, ez, ex + 0.28 * std::sin(a + 1.2), s * 0.19, ez - 0.28 * std::cos(a + 1.2), 0.038);
  }
  return parts;
}

// n points, row-major x, y, z.
inline std::vector<double> runner_cloud(std::size_t n, unsigned seed, double speed = 8.0,
                                        std::size_t points_per_runner = 2000) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.01);
  const std::size_t runners = std::max<std::size_t>(1, (n + points_per_runner / 2) / points_per_runner);
  std::vector<double> out;
  out.reserve(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    const double t = 0.05 * static_cast<double>(i) / static_cast<double>(n);
    const std::size_t r = i % runners;
    const double y0 = 1.2 * (static_cast<double>(r) - (runners - 1) / 2.0);
    const auto parts = runner_pose(20.0 + speed * t, y0, 3.14159265 * 4.5 * t);
    const Capsule& c = parts[static_cast<std::size_t>(u(rng) * parts.size()) % parts.size()];
    const double v = u(rng), psi = 2 * 3.14159265 * u(rng);
    double axis[3], len = 0;
    for (int k = 0; k < 3; ++k) {
      axis[k] = c.b[k] - c.a[k];
      len += axis[k] * axis[k];
    }
    len = std::sqrt(len);
    for (double& a : axis) a /= len;
    // Orthonormal frame around the capsule axis.
    double e1[3] = {axis[1] * 0 - axis[2] * 1, axis[2] * 0 - axis[0] * 0, axis[0] * 1 - axis[1] * 0};
    double n1 = std::sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]);
    if (n1 < 1e-6) {
      e1[0] = 1;
      e1[1] = e1[2] = 0;
      n1 = 1;
    }
    for (double& e : e1) e /= n1;
    const double e2[3] = {axis[1] * e1[2] - axis[2] * e1[1], axis[2] * e1[0] - axis[0] * e1[2],
                          axis[0] * e1[1] - axis[1] * e1[0]};
    double nx = std::cos(psi) * e1[0] + std::sin(psi) * e2[0];
    double sign = nx > 0 ? -1.0 : 1.0;  // the side a sensor behind the runner sees
    for (int k = 0; k < 3; ++k) {
      const double normal = sign * (std::cos(psi) * e1[k] + std::sin(psi) * e2[k]);
      out.push_back(c.a[k] + v * (c.b[k] - c.a[k]) + c.radius * normal + noise(rng));
    }
  }
  return out;
}

}  // namespace bench
