// Layout generation: the default cap layout (paper: 4101 points, 2004
// triangles), the edge-length mode and the small test layout.
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "geometry/spherical_geometry.h"
#include "mesh/layout_generator.h"
#include "mesh/layout_validation.h"

namespace fastcal::mesh {
namespace {

const Layout& DefaultLayout(CapLayoutSummary* summary = nullptr) {
  static CapLayoutSummary s;
  static const Layout layout = GenerateCapLayout(CapLayoutOptions(), &s);
  if (summary) *summary = s;
  return layout;
}

TEST(MeshCapLayout, DefaultReproducesPaperCounts) {
  CapLayoutSummary s;
  const Layout& layout = DefaultLayout(&s);
  std::printf("%s", s.BriefReport().c_str());
  const LayoutStats& st = s.stats;
  // Within ±5 % of the paper (this generator hits them exactly).
  EXPECT_NEAR(st.num_points, 4101, 0.05 * 4101);
  EXPECT_NEAR(st.num_triangles, 2004, 0.05 * 2004);
  EXPECT_EQ(st.num_points, 4101);
  EXPECT_EQ(st.num_triangles, 2004);
  EXPECT_TRUE(s.validation.ok);
  // Identities of a triangulated disc.
  EXPECT_EQ(st.num_points, st.num_vertices + st.num_midpoints);
  EXPECT_EQ(st.num_midpoints, st.num_edges);
  EXPECT_EQ(st.euler_characteristic, 1);
  EXPECT_EQ(st.num_triangles, 2 * st.num_vertices - 2 - st.num_boundary_edges);
  EXPECT_EQ(3 * st.num_triangles, 2 * st.num_edges - st.num_boundary_edges);
  EXPECT_EQ(static_cast<int>(layout.points.size()), st.num_points);
  // Nearly equal edges: mean ≈ 12.4 m (what 2004 triangles on R = 300.4 m
  // allow), spread bounded.
  EXPECT_GT(st.edge_mean_m, 11.5);
  EXPECT_LT(st.edge_mean_m, 13.5);
  // Measured: 9.95 / 12.44 / 15.91 m, std/mean 6.5 %, angles 41–92°.
  EXPECT_GT(st.edge_min_m, 0.75 * st.edge_mean_m);
  EXPECT_LT(st.edge_max_m, 1.35 * st.edge_mean_m);
  EXPECT_LT(st.edge_rms_spread, 0.08);
  EXPECT_GT(st.min_corner_angle_deg, 35.0);
  EXPECT_LT(st.max_corner_angle_deg, 100.0);
}

TEST(MeshCapLayout, DefaultIsValidAndCoversTheCap) {
  const Layout& layout = DefaultLayout();
  const LayoutValidationSummary v = ValidateLayout(layout);
  EXPECT_TRUE(v.ok) << v.BriefReport();
  EXPECT_NEAR((v.area_sr + v.rim_sliver_area_sr) / geometry::CapArea(40.0), 1.0, 1e-9);
  // The slivers are small: ≈ 5e-4 of the cap.
  EXPECT_GT(v.rim_sliver_area_sr, 0.0);
  EXPECT_LT(v.rim_sliver_area_sr / v.cap_area_sr, 1e-3);
}

TEST(MeshCapLayout, ApexAndRimArePlacedExactly) {
  const Layout& layout = DefaultLayout();
  EXPECT_EQ(layout.points[0].zenith_deg, 0.0);
  EXPECT_NEAR((layout.points[0].direction - Eigen::Vector3d(0, 0, -1)).norm(), 0, 0);
  int on_rim = 0;
  for (const ApexPoint& p : layout.points) {
    EXPECT_LE(p.zenith_deg, 40.0 + 1e-12);
    if (std::abs(geometry::ZenithDeg(p.direction) - 40.0) < 1e-12) ++on_rim;
  }
  EXPECT_EQ(on_rim, 92);  // rim vertices only (midpoints of rim chords are inside)
}

TEST(MeshCapLayout, TrianglesAreCounterclockwiseFromOutside) {
  const Layout& layout = DefaultLayout();
  for (std::size_t t = 0; t < layout.triangles.size(); ++t) {
    const auto& tr = layout.triangles[t];
    const Eigen::Vector3d& a = layout.points[tr[0]].direction;
    const Eigen::Vector3d& b = layout.points[tr[1]].direction;
    const Eigen::Vector3d& c = layout.points[tr[2]].direction;
    ASSERT_GT(a.dot(b.cross(c)), 0.0) << "triangle " << t;
    // Midpoint k is the arc midpoint of edge k.
    ASSERT_LT(geometry::CentralAngle(layout.points[tr[3]].direction, geometry::ArcMidpoint(a, b)), 1e-15);
    ASSERT_LT(geometry::CentralAngle(layout.points[tr[4]].direction, geometry::ArcMidpoint(b, c)), 1e-15);
    ASSERT_LT(geometry::CentralAngle(layout.points[tr[5]].direction, geometry::ArcMidpoint(c, a)), 1e-15);
  }
}

TEST(MeshCapLayout, EdgeLengthModeScales) {
  CapLayoutOptions o;
  o.num_vertices = 0;
  o.num_rim_vertices = 0;
  for (double edge : {11.0, 25.0}) {
    o.edge_length_m = edge;
    CapLayoutSummary s;
    const Layout layout = GenerateCapLayout(o, &s);
    std::printf("edge %.1f m target:\n%s", edge, s.stats.Report().c_str());
    EXPECT_NEAR(s.stats.edge_mean_m, edge, 0.08 * edge);
    const LayoutValidationSummary v = ValidateLayout(layout);
    EXPECT_TRUE(v.ok) << v.BriefReport();
  }
}

TEST(MeshCapLayout, BadOptionsAreRefusedWithTheValue) {
  CapLayoutOptions o;
  o.cap_zenith_deg = 95;
  std::string why;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("cap_zenith_deg"), std::string::npos);
  o = CapLayoutOptions();
  o.num_rim_vertices = 92;
  o.num_vertices = 50;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("num_vertices (50)"), std::string::npos);
  EXPECT_THROW(GenerateCapLayout(o), std::invalid_argument);
  o = CapLayoutOptions();
  o.num_vertices = 20;  // passes Check, but cannot be meshed validly
  o.num_rim_vertices = 6;
  EXPECT_TRUE(o.Check(&why)) << why;
  EXPECT_THROW(GenerateCapLayout(o), std::runtime_error);
  o = CapLayoutOptions();
  o.num_vertices = 0;
  o.edge_length_m = -1;
  EXPECT_FALSE(o.Check(&why));
  EXPECT_NE(why.find("edge_length_m"), std::string::npos);
}

TEST(MeshSmallLayout, HexagonalPatchAroundApex) {
  for (int rings : {1, 2, 3}) {
    const Layout l = SmallLayout(269.29, 26.41, 11.0, rings);
    const LayoutStats st = ComputeLayoutStats(l);
    EXPECT_EQ(st.num_vertices, 1 + 3 * rings * (rings + 1));
    EXPECT_EQ(st.num_triangles, 6 * rings * rings);
    EXPECT_EQ(st.num_points, st.num_vertices + st.num_edges);
    EXPECT_NEAR(st.edge_mean_m, 11.0, 0.02 * 11.0);
    EXPECT_NEAR(l.points[0].azimuth_deg, 269.29, 1e-9);
    EXPECT_NEAR(l.points[0].zenith_deg, 26.41, 1e-9);
    LayoutValidationOptions vo;
    vo.require_cap_coverage = false;
    const LayoutValidationSummary v = ValidateLayout(l, vo);
    EXPECT_TRUE(v.ok) << v.BriefReport();
  }
  EXPECT_THROW(SmallLayout(0, 10, 11.0, 0), std::invalid_argument);
  EXPECT_THROW(SmallLayout(0, 10, -1.0, 1), std::invalid_argument);
}

TEST(MeshSubLayout, OneTriangleOfASmallLayoutIsAValidSixPointLayout) {
  const Layout l = SmallLayout(30.0, 15.0, 12.4, 1);
  const Layout one = SubLayout(l, {4});
  ASSERT_EQ(one.points.size(), 6u);
  ASSERT_EQ(one.triangles.size(), 1u);
  for (int k = 0; k < 6; ++k) {
    EXPECT_EQ(one.triangles[0][k], k);  // renumbered in order of use
    EXPECT_EQ((one.NodeDirection(0, k) - l.NodeDirection(4, k)).norm(), 0.0);
  }
  EXPECT_EQ(one.trajectory_radius_m, l.trajectory_radius_m);
  LayoutValidationOptions vo;
  vo.require_cap_coverage = false;
  const LayoutValidationSummary v = ValidateLayout(one, vo);
  EXPECT_TRUE(v.ok) << v.BriefReport();
  // Two neighbours share an edge: its two vertices and midpoint appear once.
  const Layout two = SubLayout(l, {0, 1});
  EXPECT_EQ(ComputeLayoutStats(two).num_triangles, 2);
  EXPECT_EQ(ComputeLayoutStats(two).num_points, ComputeLayoutStats(two).num_vertices + ComputeLayoutStats(two).num_edges);
  EXPECT_TRUE(ValidateLayout(two, vo).ok);
  EXPECT_THROW(SubLayout(l, {6}), std::out_of_range);
  EXPECT_THROW(SubLayout(l, {}), std::invalid_argument);
  EXPECT_THROW(SubLayout(l, {1, 1}), std::invalid_argument);
}

}  // namespace
}  // namespace fastcal::mesh
