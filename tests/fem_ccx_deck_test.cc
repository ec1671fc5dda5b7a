// The CalculiX deck writer and results reader on small cases: number format, reader
// errors, and the closed-form two-link cable (docs/conventions.md §12) solved by ccx.
#include "fem/ccx/ccx_deck.h"
#include "fem/ccx/ccx_results.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

namespace fastcal::fem {
namespace {

namespace fs = std::filesystem;

std::string CcxPath() {
  const std::string p = FASTCAL_CCX;
  return (p.empty() || p.find("NOTFOUND") != std::string::npos) ? std::string() : p;
}

std::string MakeTempDir() {
  std::string templ = (fs::temp_directory_path() / "fastcal_ccx_deck_XXXXXX").string();
  if (!mkdtemp(templ.data())) throw std::runtime_error("mkdtemp failed");
  return templ;
}

TEST(FemCcxDeck, RealsFitTwentyCharactersWithADecimalPoint) {
  for (double v : {0.0, 1.0, -300.4, 1e-5, -0.008052708999999325, 124181818.1859038, -1.2345678901234567e-123, 6.02214076e23, 2.0 / 3.0,
                   -1.0 / 3.0 * 1e-7}) {
    const std::string s = ccx::CcxReal(v);
    EXPECT_LE(s.size(), 20u) << s;
    EXPECT_NE(s.find('.'), std::string::npos) << s;
    EXPECT_NEAR(std::stod(s), v, 5e-13 * std::abs(v)) << s;  // >= 13 significant digits
  }
  EXPECT_EQ(ccx::CcxReal(-300.4), "-300.4");
  EXPECT_EQ(ccx::CcxReal(0.0), "0.");
  EXPECT_EQ(ccx::CcxReal(1e-5), "1.e-05");
}

TEST(FemCcxDeck, ReaderNamesTheProblem) {
  const std::string dir = MakeTempDir();
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return dir + "/" + name;
  };
  auto message = [](const std::string& path, int nodes) {
    try {
      ccx::ReadCcxDisplacements(path, nodes);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(dir + "/absent.dat", 0).find("cannot open"), std::string::npos);
  EXPECT_NE(message(write("empty.dat", "\n"), 0).find("no displacement table"), std::string::npos);
  const std::string head = "\n displacements (vx,vy,vz) for set NALL and time  0.1000000E+01\n\n";
  EXPECT_NE(message(write("garbled.dat", head + "         1  0.1E+00  x  0.0E+00\n"), 0).find("garbled.dat:4"), std::string::npos);
  EXPECT_NE(message(write("short.dat", head + "         1  1.0E+00  2.0E+00  3.0E+00\n"), 2).find("lacks node 2"), std::string::npos);
  // Two tables: the last one counts.
  const std::string two = head + "  1  1.0E+00  2.0E+00  3.0E+00\n" + head + "  1  4.0E+00  5.0E+00  6.5E-01\n";
  const ccx::CcxDisplacements d = ccx::ReadCcxDisplacements(write("two.dat", two), 1);
  EXPECT_EQ(d.num_tables, 2);
  EXPECT_EQ(d.u_m[0], Vec3(4.0, 5.0, 0.65));
  EXPECT_DOUBLE_EQ(d.time, 1.0);
  fs::remove_all(dir);
}

TEST(FemCcxDeck, CcxSolvesTheTwoLinkCableAtTwoTemperatures) {
  ASSERT_FALSE(CcxPath().empty()) << "CalculiX ccx not found (install calculix-ccx and re-run cmake)";
  const double l = 11, ea = 1.365e8, t0 = 1.0e5, p = 5.0e3, alpha = 1.2e-5;
  Structure s;
  s.nodes.resize(3);
  s.nodes[0].position_m = Vec3(-l, 0, 0);
  s.nodes[2].position_m = Vec3(l, 0, 0);
  for (int k = 0; k < 3; ++k) s.nodes[0].fixed[k] = s.nodes[2].fixed[k] = true;
  s.nodes[1].fixed[1] = true;
  const double l0 = l / (1 + t0 / ea);
  s.cables.push_back({0, 1, ea, l0, alpha, CableKind::kMain});
  s.cables.push_back({1, 2, ea, l0, alpha, CableKind::kMain});
  s.loads_n.assign(3, Vec3::Zero());
  s.loads_n[1] = Vec3(0, 0, -p);
  s.Finalize();
  for (double temperature_c : {20.0, -10.0}) {
    LoadCase lc;
    lc.temperature_c = temperature_c;
    const std::string dir = MakeTempDir();
    {
      std::ofstream deck(dir + "/deck.inp");
      ccx::WriteCcxDeck(s, lc, ccx::CcxDeckOptions{}, deck);
    }
    ccx::CcxRunOptions o;
    o.ccx_path = CcxPath();
    o.directory = dir;
    o.threads = 1;
    const ccx::CcxRunSummary run = ccx::RunCcx(o);
    ASSERT_TRUE(run.ok) << run.BriefReport();
    const ccx::CcxDisplacements d = ccx::ReadCcxDisplacements(run.dat_path, 3);
    const double w = -d.u_m[1].z();
    // Exact: P = 2 EA (sqrt(L^2 + w^2) - L0') / L0' * w / sqrt(L^2 + w^2).
    const double l0t = UnstressedLengthAt(s.cables[0], temperature_c, s.reference_temperature_c);
    const double len = std::hypot(l, w);
    const double p_of_w = 2 * ea * (len - l0t) / l0t * w / len;
    EXPECT_NEAR(p_of_w, p, 1e-5 * p) << "T = " << temperature_c << " C, w = " << w;
    EXPECT_NEAR(d.u_m[1].x(), 0.0, 1e-12);
    if (temperature_c == 20.0) {
      EXPECT_NEAR(w, 0.217212, 1e-6);
    }
    fs::remove_all(dir);
  }
}

}  // namespace
}  // namespace fastcal::fem
