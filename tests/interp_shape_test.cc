// Six-node shape functions on the layout: nodal exactness, quadratic
// reproduction, partition of unity, continuity across shared edges.
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <stdexcept>

#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include "interp/shape_functions.h"
#include "mesh/layout_generator.h"

namespace fastcal::interp {
namespace {

const mesh::Layout& Default() {
  static const mesh::Layout l = mesh::GenerateCapLayout();
  return l;
}

double Interpolate(const Weights6& w, const std::vector<double>& y) {
  double s = 0.0;
  for (int k = 0; k < 6; ++k) s += w.weights[k] * y[w.ids[k]];
  return s;
}

TEST(InterpShapeFunctions, KroneckerAtSixNodesOfEveryTriangle) {
  const mesh::Layout& l = Default();
  double worst = 0.0;
  for (int t = 0; t < static_cast<int>(l.triangles.size()); ++t) {
    for (int node = 0; node < 6; ++node) {
      const Weights6 w = ShapeWeights(l, t, l.NodeDirection(t, node));
      for (int k = 0; k < 6; ++k) {
        EXPECT_EQ(w.ids[k], l.triangles[t][k]);
        worst = std::max(worst, std::abs(w.weights[k] - (k == node ? 1.0 : 0.0)));
      }
    }
  }
  std::printf("worst nodal deviation (gnomonic): %.3g\n", worst);
  EXPECT_LT(worst, 1e-12);
}

TEST(InterpShapeFunctions, PaperSphericalSchemeIsNotExactAtMidpoints) {
  // Documented trade-off: with L = A_i/A_0 the midpoint weight is < 1.
  const mesh::Layout& l = Default();
  double worst = 0.0;
  for (int t = 0; t < static_cast<int>(l.triangles.size()); ++t) {
    for (int node = 3; node < 6; ++node) {
      const Weights6 w = ShapeWeights(l, t, l.NodeDirection(t, node), AreaCoordinateScheme::kSphericalArea);
      worst = std::max(worst, std::abs(w.weights[node] - 1.0));
    }
  }
  std::printf("worst midpoint deviation (spherical area coords): %.3g\n", worst);
  EXPECT_GT(worst, 1e-9);
  EXPECT_LT(worst, 1e-3);
}

TEST(InterpShapeFunctions, PartitionOfUnity) {
  const mesh::Layout& l = Default();
  std::mt19937_64 rng(6);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int t = 0; t < static_cast<int>(l.triangles.size()); t += 5) {
    const Eigen::Vector3d p =
        (u(rng) * l.NodeDirection(t, 0) + u(rng) * l.NodeDirection(t, 1) + u(rng) * l.NodeDirection(t, 2)).normalized();
    const Weights6 w = ShapeWeights(l, t, p);
    double sum = 0.0;
    for (double x : w.weights) sum += x;
    EXPECT_NEAR(sum, 1.0, 1e-14);
  }
}

TEST(InterpShapeFunctions, ReproducesQuadraticsOfTheAreaCoordinates) {
  // f = quadratic polynomial in (λ1, λ2) with λ computed independently (3×3
  // solve of the central projection). Nodal data f(node) interpolated at
  // random interior points must equal f there.
  const mesh::Layout& l = Default();
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0), c(-2.0, 2.0);
  for (int t = 0; t < static_cast<int>(l.triangles.size()); t += 11) {
    Eigen::Matrix3d V;
    for (int k = 0; k < 3; ++k) V.col(k) = l.NodeDirection(t, k);
    const Eigen::PartialPivLU<Eigen::Matrix3d> lu(V);
    const double k0 = c(rng), k1 = c(rng), k2 = c(rng), k11 = c(rng), k12 = c(rng), k22 = c(rng);
    auto f = [&](const Eigen::Vector3d& p) {
      const Eigen::Vector3d mu = lu.solve(p);
      const double a = mu[0] / mu.sum(), b = mu[1] / mu.sum();
      return k0 + k1 * a + k2 * b + k11 * a * a + k12 * a * b + k22 * b * b;
    };
    std::vector<double> y(l.points.size(), 0.0);
    for (int node = 0; node < 6; ++node) y[l.triangles[t][node]] = f(l.NodeDirection(t, node));
    for (int i = 0; i < 10; ++i) {
      const Eigen::Vector3d p = (u(rng) * V.col(0) + u(rng) * V.col(1) + u(rng) * V.col(2)).normalized();
      EXPECT_NEAR(Interpolate(ShapeWeights(l, t, p), y), f(p), 1e-12);
    }
  }
}

TEST(InterpShapeFunctions, ContinuousAcrossSharedEdges) {
  const mesh::Layout& l = Default();
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(0.0, 1.0), val(-1.0, 1.0);
  std::vector<double> y(l.points.size());
  for (double& v : y) v = val(rng);                              // arbitrary nodal field (e.g. one stroke)
  std::map<std::pair<int, int>, std::pair<int, int>> first_use;  // edge -> (t, k)
  int shared = 0;
  double worst = 0.0, worst_paper = 0.0;
  for (int t = 0; t < static_cast<int>(l.triangles.size()); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int a = l.triangles[t][k], b = l.triangles[t][(k + 1) % 3];
      auto it = first_use.find({std::min(a, b), std::max(a, b)});
      if (it == first_use.end()) {
        first_use[{std::min(a, b), std::max(a, b)}] = {t, k};
        continue;
      }
      ++shared;
      const int t2 = it->second.first;
      for (int s = 0; s < 3; ++s) {
        const double x = u(rng);
        const Eigen::Vector3d p = (x * l.points[a].direction + (1 - x) * l.points[b].direction).normalized();
        worst = std::max(worst, std::abs(Interpolate(ShapeWeights(l, t, p), y) - Interpolate(ShapeWeights(l, t2, p), y)));
        constexpr auto kPaper = AreaCoordinateScheme::kSphericalArea;
        worst_paper =
            std::max(worst_paper, std::abs(Interpolate(ShapeWeights(l, t, p, kPaper), y) - Interpolate(ShapeWeights(l, t2, p, kPaper), y)));
      }
    }
  }
  std::printf("%d shared edges, worst jump %.3g (paper's spherical-area scheme: %.3g)\n", shared, worst, worst_paper);
  EXPECT_EQ(shared, 3052 - 92);
  EXPECT_LT(worst, 1e-12);
}

TEST(InterpShapeFunctions, BadTriangleIdThrows) {
  EXPECT_THROW(ShapeWeights(Default(), -1, Eigen::Vector3d(0, 0, -1)), std::invalid_argument);
  EXPECT_THROW(ShapeWeights(Default(), 2004, Eigen::Vector3d(0, 0, -1)), std::invalid_argument);
}

}  // namespace
}  // namespace fastcal::interp
