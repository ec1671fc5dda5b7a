// SparseCholesky: solves to round-off for every ordering / factor kind, a factor
// modified by low-rank updates and downdates solves the modified matrix, and the
// single-precision copy (RoundedFactor) follows the factor and its own modifications.
#include "linalg/rounded_factor.h"
#include "linalg/sparse_cholesky.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include <algorithm>
#include <random>
#include <thread>
#include <vector>

namespace fastcal::fem {
namespace {

// A 3-DOF-per-node grid "structure": every edge couples the 6 DOFs of its two nodes
// with a random SPD 6x6 block, plus a small diagonal. Lower-triangular CSC.
struct Problem {
  int n = 0;
  std::vector<int> col_ptr, row_idx;
  std::vector<double> values;
  std::vector<std::array<int, 6>> edges;
  Eigen::SparseMatrix<double> full;
};

Problem GridProblem(int nx, int ny, unsigned seed) {
  Problem p;
  const int nodes = nx * ny;
  p.n = 3 * nodes;
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  std::vector<Eigen::Triplet<double>> t;
  for (int d = 0; d < p.n; ++d) t.emplace_back(d, d, 1.0);
  auto edge = [&](int a, int b) {
    std::array<int, 6> dofs{3 * a, 3 * a + 1, 3 * a + 2, 3 * b, 3 * b + 1, 3 * b + 2};
    p.edges.push_back(dofs);
    Eigen::Matrix<double, 6, 6> m;
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j) m(i, j) = g(rng);
    const Eigen::Matrix<double, 6, 6> k = 1e3 * (m * m.transpose() + Eigen::Matrix<double, 6, 6>::Identity());
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j) t.emplace_back(dofs[i], dofs[j], k(i, j));
  };
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j) {
      if (i + 1 < nx) edge(i * ny + j, (i + 1) * ny + j);
      if (j + 1 < ny) edge(i * ny + j, i * ny + j + 1);
    }
  p.full.resize(p.n, p.n);
  p.full.setFromTriplets(t.begin(), t.end());
  const Eigen::SparseMatrix<double> lower = p.full.triangularView<Eigen::Lower>();
  p.col_ptr.assign(lower.outerIndexPtr(), lower.outerIndexPtr() + p.n + 1);
  p.row_idx.assign(lower.innerIndexPtr(), lower.innerIndexPtr() + lower.nonZeros());
  p.values.assign(lower.valuePtr(), lower.valuePtr() + lower.nonZeros());
  return p;
}

double RelativeResidual(const Eigen::SparseMatrix<double>& a, const Eigen::VectorXd& x, const Eigen::VectorXd& b) {
  return (a * x - b).norm() / b.norm();
}

// C C^T as a sparse matrix.
Eigen::SparseMatrix<double> Outer(int n, const std::vector<linalg::SparseColumn>& cols) {
  std::vector<Eigen::Triplet<double>> t;
  for (const linalg::SparseColumn& c : cols)
    for (size_t i = 0; i < c.rows.size(); ++i)
      for (size_t j = 0; j < c.rows.size(); ++j) t.emplace_back(c.rows[i], c.rows[j], c.values[i] * c.values[j]);
  Eigen::SparseMatrix<double> m(n, n);
  m.setFromTriplets(t.begin(), t.end());
  return m;
}

std::vector<linalg::SparseCholeskyOptions> AllOptions() {
  std::vector<linalg::SparseCholeskyOptions> out;
  using O = linalg::SparseCholeskyOptions::Ordering;
  for (const O o : {O::kAuto, O::kAmd, O::kMetis, O::kNesdis})
    for (const bool super : {true, false})
      for (const bool serial : {true, false}) {
        linalg::SparseCholeskyOptions opt;
        opt.ordering = o;
        opt.supernodal = super;
        opt.serial = serial;
        out.push_back(opt);
      }
  return out;
}

TEST(LinalgSparseCholesky, SolvesToRoundOffForEveryOrderingAndFactorKind) {
  const Problem p = GridProblem(12, 9, 1);
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(p.n, -1.0, 2.0);
  for (const linalg::SparseCholeskyOptions& opt : AllOptions()) {
    linalg::SparseCholesky ch(opt);
    ch.Analyze(p.n, p.col_ptr, p.row_idx);
    ASSERT_TRUE(ch.Factorize(p.values));
    Eigen::VectorXd x(p.n);
    ch.Solve(b.data(), x.data());
    EXPECT_LT(RelativeResidual(p.full, x, b), 1e-12) << static_cast<int>(opt.ordering) << " " << opt.supernodal;
    EXPECT_GT(ch.factor_nonzeros(), p.n);
    EXPECT_GT(ch.factor_flops(), 0);
  }
}

TEST(LinalgSparseCholesky, ModifiedFactorSolvesTheModifiedMatrix) {
  const Problem p = GridProblem(14, 10, 2);
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0, 1);
  // 21 rank-1 terms on the DOFs of random edges (more than CHOLMOD's 8 per pass),
  // scaled so that A - C C^T stays positive definite.
  std::vector<linalg::SparseColumn> cols;
  for (int k = 0; k < 21; ++k) {
    const auto& dofs = p.edges[(37 * k + 5) % p.edges.size()];
    linalg::SparseColumn c;
    for (int i = 0; i < (k % 2 ? 6 : 3); ++i) c.rows.push_back(dofs[i]), c.values.push_back(3.0 * g(rng));
    cols.push_back(c);
  }
  const Eigen::SparseMatrix<double> cct = Outer(p.n, cols);
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(p.n, 1.0, -3.0);
  for (const linalg::SparseCholeskyOptions& opt : AllOptions()) {
    linalg::SparseCholesky ch(opt);
    ch.Analyze(p.n, p.col_ptr, p.row_idx);
    ASSERT_TRUE(ch.Factorize(p.values));
    Eigen::VectorXd x(p.n);
    // Downdate: A - C C^T.
    ASSERT_TRUE(ch.Modify(false, cols));
    ch.Solve(b.data(), x.data());
    const Eigen::SparseMatrix<double> down = p.full - cct;
    EXPECT_LT(RelativeResidual(down, x, b), 1e-10);
    // Update twice: A + C C^T.
    ASSERT_TRUE(ch.Modify(true, cols));
    ASSERT_TRUE(ch.Modify(true, cols));
    ch.Solve(b.data(), x.data());
    const Eigen::SparseMatrix<double> up = p.full + cct;
    EXPECT_LT(RelativeResidual(up, x, b), 1e-10);
    EXPECT_EQ(ch.num_modified_columns(), 63);
    // A new factorisation (back to the analysed kind) forgets the modifications.
    ASSERT_TRUE(ch.Factorize(p.values));
    ch.Solve(b.data(), x.data());
    EXPECT_LT(RelativeResidual(p.full, x, b), 1e-12);
    // Converted ahead of the modifications: the same factor, still modifiable.
    ch.MakeModifiable();
    ch.Solve(b.data(), x.data());
    EXPECT_LT(RelativeResidual(p.full, x, b), 1e-12);
    ASSERT_TRUE(ch.Modify(false, cols));
    ch.Solve(b.data(), x.data());
    EXPECT_LT(RelativeResidual(down, x, b), 1e-10);
  }
}

// RoundedFactor, the single-precision copy: within the rounding of the factor's
// entries (relative 6e-8, amplified at most by the condition number here, ~1e3) of
// CHOLMOD's double solve, after Assign, after its own low-rank downdates and updates
// (against CHOLMOD's modified factor), and after a new factorisation of new values.
TEST(LinalgRoundedFactor, FollowsTheFactorAndItsModificationsToSinglePrecision) {
  const Problem p = GridProblem(14, 10, 4);
  std::vector<linalg::SparseColumn> cols;
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 1);
  for (int k = 0; k < 13; ++k) {
    const auto& dofs = p.edges[(29 * k + 3) % p.edges.size()];
    linalg::SparseColumn c;
    for (int i = 0; i < (k % 3 ? 6 : 3); ++i) c.rows.push_back(dofs[i]), c.values.push_back(3.0 * g(rng));
    cols.push_back(c);
  }
  const Eigen::SparseMatrix<double> down = p.full - Outer(p.n, cols);
  const Eigen::SparseMatrix<double> up = p.full + Outer(p.n, cols);
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(p.n, -2.0, 1.0);
  std::vector<double> doubled(p.values);
  for (double& v : doubled) v *= 2;
  using O = linalg::SparseCholeskyOptions::Ordering;
  for (const O o : {O::kAuto, O::kAmd, O::kMetis, O::kNesdis}) {
    SCOPED_TRACE(testing::Message() << "ordering " << static_cast<int>(o));
    linalg::SparseCholeskyOptions opt;
    opt.ordering = o;
    linalg::SparseCholesky ch(opt), reference(opt);  // reference: modified by CHOLMOD
    ch.Analyze(p.n, p.col_ptr, p.row_idx);
    reference.Analyze(p.n, p.col_ptr, p.row_idx);
    ASSERT_TRUE(ch.Factorize(p.values));
    ASSERT_TRUE(reference.Factorize(p.values));
    linalg::RoundedFactor rf;
    ASSERT_TRUE(rf.Assign(ch));
    Eigen::VectorXd exact(p.n), rounded(p.n);
    auto compare = [&](const linalg::SparseCholesky& with, const Eigen::SparseMatrix<double>& a) {
      with.Solve(b.data(), exact.data());
      EXPECT_LT(RelativeResidual(a, exact, b), 1e-10);
      rf.Solve(b.data(), rounded.data());
      const double diff = (rounded - exact).norm() / exact.norm();
      EXPECT_LT(diff, 1e-5);
      EXPECT_GT(diff, 0.0);  // it is the rounded copy
      EXPECT_LT(RelativeResidual(a, rounded, b), 1e-5);
    };
    compare(ch, p.full);
    ASSERT_TRUE(rf.Modify(false, cols));
    ASSERT_TRUE(reference.Modify(false, cols));
    compare(reference, down);
    // In place (b and x alias).
    Eigen::VectorXd inplace = b;
    rf.Solve(inplace.data(), inplace.data());
    EXPECT_EQ((inplace - rounded).norm(), 0.0);
    // Back up and beyond: A + C C^T.
    ASSERT_TRUE(rf.Modify(true, cols));
    ASSERT_TRUE(rf.Modify(true, cols));
    ASSERT_TRUE(reference.Modify(true, cols));
    ASSERT_TRUE(reference.Modify(true, cols));
    compare(reference, up);
    EXPECT_EQ(rf.num_modified_columns(), 39);
    // The CHOLMOD factor it was copied from is untouched; a new factorisation of new
    // values and a new copy follow them.
    ch.Solve(b.data(), exact.data());
    EXPECT_LT(RelativeResidual(p.full, exact, b), 1e-12);
    ASSERT_TRUE(ch.Factorize(doubled));
    ASSERT_TRUE(rf.Assign(ch));
    compare(ch, 2.0 * p.full);
  }
}

TEST(LinalgRoundedFactor, NeedsASupernodalFactorAndReportsAnIndefiniteDowndate) {
  const Problem p = GridProblem(6, 5, 3);
  linalg::SparseCholeskyOptions simplicial;
  simplicial.supernodal = false;
  linalg::SparseCholesky s(simplicial);
  s.Analyze(p.n, p.col_ptr, p.row_idx);
  ASSERT_TRUE(s.Factorize(p.values));
  linalg::RoundedFactor rf;
  EXPECT_FALSE(rf.Assign(s));
  EXPECT_FALSE(rf.valid());
  linalg::SparseCholesky ch;
  ch.Analyze(p.n, p.col_ptr, p.row_idx);
  ASSERT_TRUE(ch.Factorize(p.values));
  ASSERT_TRUE(rf.Assign(ch));
  // Remove more than the whole diagonal entry of DOF 4: A - c c^T is indefinite.
  linalg::SparseColumn c;
  c.rows = {4};
  c.values = {std::sqrt(2.0 * p.full.coeff(4, 4))};
  EXPECT_FALSE(rf.Modify(false, {c}));
  EXPECT_FALSE(rf.valid());
  // A new copy is usable again.
  ASSERT_TRUE(rf.Assign(ch));
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(p.n);
  Eigen::VectorXd x(p.n);
  rf.Solve(b.data(), x.data());
  EXPECT_LT(RelativeResidual(p.full, x, b), 1e-5);
  // A CHOLMOD-modified (simplicial LDL') factor is no longer supernodal.
  ASSERT_TRUE(ch.Modify(true, {c}));
  EXPECT_FALSE(ch.supernodal_factor().valid());
  EXPECT_FALSE(rf.Assign(ch));
}

TEST(LinalgSparseCholesky, DowndateToAnIndefiniteMatrixIsReported) {
  const Problem p = GridProblem(6, 5, 3);
  linalg::SparseCholesky ch;
  ch.Analyze(p.n, p.col_ptr, p.row_idx);
  ASSERT_TRUE(ch.Factorize(p.values));
  // Remove more than the whole diagonal entry of DOF 4: A - c c^T is indefinite.
  linalg::SparseColumn c;
  c.rows = {4};
  c.values = {std::sqrt(2.0 * p.full.coeff(4, 4))};
  EXPECT_FALSE(ch.Modify(false, {c}));
  // Refactorising makes the object usable again.
  ASSERT_TRUE(ch.Factorize(p.values));
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(p.n);
  Eigen::VectorXd x(p.n);
  ch.Solve(b.data(), x.data());
  EXPECT_LT(RelativeResidual(p.full, x, b), 1e-12);
}

// Analyses in two threads at once (as two calibration threads construct their
// solvers) give the same ordering and factor as one alone, for every ordering
// (METIS, behind METIS and NESDIS, is not safe to run concurrently).
TEST(LinalgSparseCholesky, ConcurrentAnalysesGiveTheSerialResult) {
  const Problem p = GridProblem(16, 12, 5);
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(p.n, -1.0, 1.0);
  using O = linalg::SparseCholeskyOptions::Ordering;
  for (const O o : {O::kAuto, O::kMetis, O::kNesdis}) {
    linalg::SparseCholeskyOptions opt;
    opt.ordering = o;
    linalg::SparseCholesky serial(opt);
    serial.Analyze(p.n, p.col_ptr, p.row_idx);
    ASSERT_TRUE(serial.Factorize(p.values));
    const linalg::SupernodalFactorView ref = serial.supernodal_factor();
    ASSERT_TRUE(ref.valid());
    const std::vector<int> ref_perm(ref.perm, ref.perm + p.n);
    Eigen::VectorXd ref_x(p.n);
    serial.Solve(b.data(), ref_x.data());
    std::vector<int> same(8, 0);
    std::vector<std::thread> threads;
    for (int t = 0; t < 8; ++t)
      threads.emplace_back([&, t] {
        for (int rep = 0; rep < 3; ++rep) {
          linalg::SparseCholesky ch(opt);
          ch.Analyze(p.n, p.col_ptr, p.row_idx);
          if (!ch.Factorize(p.values)) return;
          const linalg::SupernodalFactorView f = ch.supernodal_factor();
          if (!f.valid() || !std::equal(ref_perm.begin(), ref_perm.end(), f.perm)) return;
          Eigen::VectorXd x(p.n);
          ch.Solve(b.data(), x.data());
          if ((x - ref_x).norm() > 1e-12 * ref_x.norm()) return;
        }
        same[t] = 1;
      });
    for (auto& th : threads) th.join();
    for (int t = 0; t < 8; ++t) EXPECT_EQ(same[t], 1) << "ordering " << static_cast<int>(o) << ", thread " << t;
  }
}

TEST(LinalgSparseCholesky, OptionsCheckNamesTheViolation) {
  linalg::SparseCholeskyOptions o;
  std::string why;
  EXPECT_TRUE(o.Check(&why));
  o.ordering = static_cast<linalg::SparseCholeskyOptions::Ordering>(9);
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("ordering"), std::string::npos);
}

}  // namespace
}  // namespace fastcal::fem
