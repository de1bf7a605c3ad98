// The limbs' residual velocity against a brute-force evaluation of the same definition.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include "sprintblur/deskew.hpp"

using namespace sprintblur;

namespace {

using Cloud = std::vector<double>;

Cloud blob(std::size_t n, double cx, double cy, double cz, double spread, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, spread);
  Cloud c(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    c[3 * i] = cx + g(rng);
    c[3 * i + 1] = cy + g(rng);
    c[3 * i + 2] = cz + g(rng);
  }
  return c;
}

bool brute_mean(const Cloud& c, const double q[3], double r, double m[3]) {
  double s[3] = {0, 0, 0};
  std::size_t n = 0;
  for (std::size_t i = 0; i < c.size() / 3; ++i) {
    double d2 = 0;
    for (int a = 0; a < 3; ++a) d2 += (c[3 * i + a] - q[a]) * (c[3 * i + a] - q[a]);
    if (d2 <= r * r) {
      for (int a = 0; a < 3; ++a) s[a] += c[3 * i + a];
      ++n;
    }
  }
  if (n == 0) return false;
  for (int a = 0; a < 3; ++a) m[a] = s[a] / n;
  return true;
}

// The definition in deskew.hpp, written out over all pairs.
std::vector<Cloud> brute(const std::vector<Cloud>& frames, const std::vector<double>& t, const Cloud& body,
                         const ResidualFlowParams& p) {
  std::vector<Cloud> out;
  const long nf = static_cast<long>(frames.size());
  for (long k = 0; k < nf; ++k) {
    Cloud u(frames[k].size(), 0.0);
    for (std::size_t i = 0; i < frames[k].size() / 3; ++i) {
      double m[3];
      brute_mean(frames[k], &frames[k][3 * i], p.radius, m);
      double num[3] = {0, 0, 0}, den = 0;
      for (long j = k - p.neighbours; j <= k + p.neighbours; ++j) {
        if (j == k || j < 0 || j >= nf) continue;
        double f[3] = {0, 0, 0};
        bool found = false;
        for (int it = 0; it < p.iterations; ++it) {
          double c[3], mj[3];
          for (int a = 0; a < 3; ++a) c[a] = frames[k][3 * i + a] + f[a] - (body[3 * k + a] - body[3 * j + a]);
          if (!brute_mean(frames[j], c, p.radius, mj)) break;
          found = true;
          for (int a = 0; a < 3; ++a) f[a] = mj[a] + body[3 * k + a] - body[3 * j + a] - m[a];
        }
        if (!found) continue;
        for (int a = 0; a < 3; ++a) num[a] += f[a] * (t[j] - t[k]);
        den += (t[j] - t[k]) * (t[j] - t[k]);
      }
      for (int a = 0; a < 3; ++a) u[3 * i + a] = den > 0 ? num[a] / den : 0.0;
    }
    out.push_back(u);
  }
  return out;
}

std::vector<Cloud> run(const std::vector<Cloud>& frames, const std::vector<double>& t, const Cloud& body,
                       const ResidualFlowParams& p, int threads) {
  std::vector<CloudView> views;
  std::vector<Cloud> out;
  for (const Cloud& c : frames) {
    views.push_back(CloudView{c.data(), c.size() / 3});
    out.emplace_back(c.size(), -1.0);
  }
  std::vector<double*> ptr;
  for (Cloud& o : out) ptr.push_back(o.data());
  residual_velocities(views, t.data(), body.data(), p, ptr, threads);
  return out;
}

}  // namespace

TEST_CASE("residual velocity equals the brute-force definition", "[deskew]") {
  std::vector<Cloud> frames;
  std::vector<double> t;
  Cloud body;
  for (int k = 0; k < 5; ++k) {
    // A body blob that the body track follows, plus a limb blob moving relative to it.
    Cloud c = blob(300, 0.5 * k, 0.0, 1.0, 0.15, 10 + k);
    Cloud limb = blob(80, 0.5 * k + 0.04 * k, 0.3, 0.4, 0.05, 30 + k);
    c.insert(c.end(), limb.begin(), limb.end());
    frames.push_back(c);
    t.push_back(0.05 * k + 0.025);
    body.insert(body.end(), {0.5 * k, 0.0, 0.0});
  }
  frames[2].clear();  // an empty frame in the middle
  for (int iterations : {1, 3}) {
    for (int neighbours : {1, 2}) {
      ResidualFlowParams p{0.12, iterations, neighbours};
      const auto ref = brute(frames, t, body, p);
      const auto got = run(frames, t, body, p, 3);
      for (std::size_t k = 0; k < frames.size(); ++k) {
        REQUIRE(got[k].size() == ref[k].size());
        for (std::size_t i = 0; i < ref[k].size(); ++i) REQUIRE(got[k][i] == Approx(ref[k][i]).margin(1e-9));
      }
      // Independent of the number of threads, bit for bit.
      REQUIRE(run(frames, t, body, p, 1) == got);
    }
  }
}

TEST_CASE("a tight part translated between frames gives its exact velocity", "[deskew]") {
  // Every point of the part lies within the radius of every other, so each ball holds the whole
  // part and the match is exact: u = translation / frame interval.
  const double w[3] = {1.6, -0.4, 0.2};  // m/s relative to the body
  const double dt = 0.05;
  std::vector<Cloud> frames;
  std::vector<double> t;
  Cloud body;
  const Cloud part = blob(40, 0.0, 0.0, 0.0, 0.005, 7);
  for (int k = 0; k < 3; ++k) {
    Cloud c = part;
    for (std::size_t i = 0; i < c.size() / 3; ++i)
      for (int a = 0; a < 3; ++a) c[3 * i + a] += w[a] * dt * k + (a == 0 ? 0.3 * k : 0.0);
    frames.push_back(c);
    t.push_back(dt * k);
    body.insert(body.end(), {0.3 * k, 0.0, 0.0});
  }
  const auto u = run(frames, t, body, ResidualFlowParams{0.2, 1, 1}, 1);
  for (std::size_t k = 0; k < 3; ++k)
    for (std::size_t i = 0; i < u[k].size() / 3; ++i)
      for (int a = 0; a < 3; ++a) REQUIRE(u[k][3 * i + a] == Approx(w[a]).margin(1e-9));
}

TEST_CASE("residual velocity refuses bad parameters and times", "[deskew]") {
  Cloud c = blob(20, 0, 0, 0, 0.1, 1);
  std::vector<Cloud> frames = {c, c};
  Cloud body(6, 0.0);
  std::vector<double> t = {0.0, 0.05};
  REQUIRE_THROWS_AS(run(frames, t, body, ResidualFlowParams{0.0, 1, 1}, 1), std::invalid_argument);
  REQUIRE_THROWS_AS(run(frames, t, body, ResidualFlowParams{INFINITY, 1, 1}, 1), std::invalid_argument);
  REQUIRE_THROWS_AS(run(frames, t, body, ResidualFlowParams{0.1, 0, 1}, 1), std::invalid_argument);
  REQUIRE_THROWS_AS(run(frames, t, body, ResidualFlowParams{0.1, 1, 0}, 1), std::invalid_argument);
  std::vector<double> back = {0.05, 0.05};
  REQUIRE_THROWS_AS(run(frames, back, body, ResidualFlowParams{0.1, 1, 1}, 1), std::invalid_argument);
  frames[1][4] = 2e7;
  REQUIRE_THROWS_AS(run(frames, t, body, ResidualFlowParams{0.1, 1, 1}, 1), std::invalid_argument);
}
