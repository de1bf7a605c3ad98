// The limbs' residual velocity against a brute-force evaluation of the same definition.
#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <map>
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

bool brute_mean(const Cloud& c, const double q[3], double r, double m[3], const std::vector<double>* times = nullptr,
                double* t_mean = nullptr) {
  double s[3] = {0, 0, 0}, st = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < c.size() / 3; ++i) {
    double d2 = 0;
    for (int a = 0; a < 3; ++a) d2 += (c[3 * i + a] - q[a]) * (c[3 * i + a] - q[a]);
    if (d2 <= r * r) {
      for (int a = 0; a < 3; ++a) s[a] += c[3 * i + a];
      if (times) st += (*times)[i];
      ++n;
    }
  }
  if (n == 0) return false;
  for (int a = 0; a < 3; ++a) m[a] = s[a] / n;
  if (times) *t_mean = st / n;
  return true;
}

// The definition in deskew.hpp at one query point q of frame k, written out over all points.
void brute_at(const std::vector<Cloud>& frames, const std::vector<double>& t, const Cloud& body,
              const ResidualFlowParams& p, const std::vector<std::vector<double>>* times, long k, const double* q,
              double u[3]) {
  const long nf = static_cast<long>(frames.size());
  double m[3] = {q[0], q[1], q[2]}, tk = t[k];
  brute_mean(frames[k], q, p.radius, m, times ? &(*times)[k] : nullptr, &tk);
  double num[3] = {0, 0, 0}, den = 0;
  for (long j = k - p.neighbours; j <= k + p.neighbours; ++j) {
    if (j == k || j < 0 || j >= nf) continue;
    double f[3] = {0, 0, 0}, tj = t[j];
    bool found = false;
    for (int it = 0; it < p.iterations; ++it) {
      double c[3], mj[3];
      for (int a = 0; a < 3; ++a) c[a] = q[a] + f[a] - (body[3 * k + a] - body[3 * j + a]);
      if (!brute_mean(frames[j], c, p.radius, mj, times ? &(*times)[j] : nullptr, &tj)) break;
      found = true;
      for (int a = 0; a < 3; ++a) f[a] = mj[a] + body[3 * k + a] - body[3 * j + a] - m[a];
    }
    if (!found) continue;
    const double dt = times ? tj - tk : t[j] - t[k];
    for (int a = 0; a < 3; ++a) num[a] += f[a] * dt;
    den += dt * dt;
  }
  for (int a = 0; a < 3; ++a) u[a] = den > 0 ? num[a] / den : 0.0;
}

std::vector<Cloud> brute(const std::vector<Cloud>& frames, const std::vector<double>& t, const Cloud& body,
                         const ResidualFlowParams& p, const std::vector<std::vector<double>>* times = nullptr) {
  std::vector<Cloud> out;
  for (long k = 0; k < static_cast<long>(frames.size()); ++k) {
    const std::size_t n = frames[k].size() / 3;
    Cloud u(frames[k].size(), 0.0);
    if (p.cell == 0.0) {
      for (std::size_t i = 0; i < n; ++i) brute_at(frames, t, body, p, times, k, &frames[k][3 * i], &u[3 * i]);
    } else {
      // Cells by a map: mean point and count, velocity at the mean point, then pooled over 3x3x3.
      using Key = std::array<long long, 3>;
      auto key_of = [&](std::size_t i) {
        Key key;
        for (int a = 0; a < 3; ++a) key[a] = static_cast<long long>(std::floor(frames[k][3 * i + a] / p.cell));
        return key;
      };
      std::map<Key, std::array<double, 4>> sum;
      for (std::size_t i = 0; i < n; ++i) {
        auto& e = sum[key_of(i)];
        for (int a = 0; a < 3; ++a) e[a] += frames[k][3 * i + a];
        e[3] += 1;
      }
      std::map<Key, std::array<double, 4>> vel;  // u and count
      for (auto& [key, e] : sum) {
        double c[3] = {e[0] / e[3], e[1] / e[3], e[2] / e[3]}, uc[3];
        brute_at(frames, t, body, p, times, k, c, uc);
        vel[key] = {uc[0], uc[1], uc[2], e[3]};
      }
      for (std::size_t i = 0; i < n; ++i) {
        const Key own = key_of(i);
        double s[3] = {0, 0, 0}, w = 0;
        for (int dx = -1; dx <= 1; ++dx)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dz = -1; dz <= 1; ++dz) {
              auto it = vel.find({own[0] + dx, own[1] + dy, own[2] + dz});
              if (it == vel.end()) continue;
              for (int a = 0; a < 3; ++a) s[a] += it->second[3] * it->second[a];
              w += it->second[3];
            }
        for (int a = 0; a < 3; ++a) u[3 * i + a] = s[a] / w;
      }
    }
    out.push_back(u);
  }
  return out;
}

std::vector<Cloud> run(const std::vector<Cloud>& frames, const std::vector<double>& t, const Cloud& body,
                       const ResidualFlowParams& p, int threads,
                       const std::vector<std::vector<double>>* times = nullptr) {
  std::vector<CloudView> views;
  std::vector<Cloud> out;
  for (const Cloud& c : frames) {
    views.push_back(CloudView{c.data(), c.size() / 3});
    out.emplace_back(c.size(), -1.0);
  }
  std::vector<double*> ptr;
  for (Cloud& o : out) ptr.push_back(o.data());
  std::vector<const double*> tp;
  if (times)
    for (const auto& ti : *times) tp.push_back(ti.data());
  residual_velocities(views, t.data(), body.data(), p, ptr, threads, tp);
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
  // Per-point times spread over each frame, so time-aware matching differs from t_ref.
  std::vector<std::vector<double>> times;
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> within(-0.025, 0.025);
  for (int k = 0; k < 5; ++k) {
    times.emplace_back(frames[k].size() / 3);
    for (double& ti : times.back()) ti = t[k] + within(rng);
  }
  for (double cell : {0.0, 0.06}) {
    for (bool timed : {false, true}) {
      for (int iterations : {1, 3}) {
        for (int neighbours : {1, 2}) {
          ResidualFlowParams p{0.12, iterations, neighbours, cell};
          const auto* tp = timed ? &times : nullptr;
          const auto ref = brute(frames, t, body, p, tp);
          const auto got = run(frames, t, body, p, 3, tp);
          for (std::size_t k = 0; k < frames.size(); ++k) {
            REQUIRE(got[k].size() == ref[k].size());
            for (std::size_t i = 0; i < ref[k].size(); ++i) REQUIRE(got[k][i] == Approx(ref[k][i]).margin(1e-9));
          }
          // Independent of the number of threads, bit for bit.
          REQUIRE(run(frames, t, body, p, 1, tp) == got);
        }
      }
    }
  }
  // Time-aware matching and cells change the answer (the options are not no-ops).
  const auto plain = run(frames, t, body, ResidualFlowParams{0.12, 1, 1}, 1);
  REQUIRE(run(frames, t, body, ResidualFlowParams{0.12, 1, 1}, 1, &times) != plain);
  REQUIRE(run(frames, t, body, ResidualFlowParams{0.12, 1, 1, 0.06}, 1) != plain);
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

TEST_CASE("time-aware matching follows a part measured at its own times", "[deskew]") {
  // The part moves continuously; each point is where the part was at its own time, and the
  // points of one frame are measured early or late in it. Matching by frame reference times
  // is then biased; by the balls' mean times it is exact, per point and per cell alike.
  const double w[3] = {2.5, 0.3, -0.8};
  const double dt = 0.05;
  std::vector<Cloud> frames;
  std::vector<std::vector<double>> times;
  std::vector<double> t;
  Cloud body;
  const Cloud part = blob(60, 0.0, 0.0, 0.0, 0.005, 8);
  std::mt19937 rng(4);
  for (int k = 0; k < 4; ++k) {
    // Frames 1 and 3 see the part late in the frame, 0 and 2 early.
    std::uniform_real_distribution<double> when(k % 2 ? 0.005 : -0.02, k % 2 ? 0.02 : -0.005);
    Cloud c = part;
    std::vector<double> ti(c.size() / 3);
    for (std::size_t i = 0; i < ti.size(); ++i) {
      ti[i] = dt * k + when(rng);
      for (int a = 0; a < 3; ++a) c[3 * i + a] += w[a] * ti[i] + (a == 0 ? 0.3 * k : 0.0);
    }
    frames.push_back(c);
    times.push_back(ti);
    t.push_back(dt * k);
    body.insert(body.end(), {0.3 * k, 0.0, 0.0});
  }
  for (double cell : {0.0, 0.004, 1.0}) {
    const auto u = run(frames, t, body, ResidualFlowParams{0.4, 1, 1, cell}, 2, &times);
    for (std::size_t k = 0; k < frames.size(); ++k)
      for (std::size_t i = 0; i < u[k].size() / 3; ++i)
        for (int a = 0; a < 3; ++a) REQUIRE(u[k][3 * i + a] == Approx(w[a]).margin(1e-9));
  }
  const auto biased = run(frames, t, body, ResidualFlowParams{0.4, 1, 1}, 1);
  REQUIRE(std::fabs(biased[0][0] - w[0]) > 0.5);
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
  REQUIRE_THROWS_AS(run(frames, t, body, ResidualFlowParams{0.1, 1, 1, -0.1}, 1), std::invalid_argument);
  REQUIRE_THROWS_AS(run(frames, t, body, ResidualFlowParams{0.1, 1, 1, NAN}, 1), std::invalid_argument);
  std::vector<std::vector<double>> bad_times = {std::vector<double>(20, 0.0), std::vector<double>(20, NAN)};
  REQUIRE_THROWS_AS(run(frames, t, body, ResidualFlowParams{0.1, 1, 1}, 1, &bad_times), std::invalid_argument);
  std::vector<double> back = {0.05, 0.05};
  REQUIRE_THROWS_AS(run(frames, back, body, ResidualFlowParams{0.1, 1, 1}, 1), std::invalid_argument);
  frames[1][4] = 2e7;
  REQUIRE_THROWS_AS(run(frames, t, body, ResidualFlowParams{0.1, 1, 1}, 1), std::invalid_argument);
}
