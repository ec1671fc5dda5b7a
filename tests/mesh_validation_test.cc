// ValidateLayout catches corrupted tables and names what is wrong.
#include <algorithm>
#include <string>

#include <gtest/gtest.h>

#include "geometry/spherical_geometry.h"
#include "mesh/layout_generator.h"
#include "mesh/layout_validation.h"

namespace fastcal::mesh {
namespace {

// A coarse full-cap layout (fast to validate).
Layout Coarse() {
  CapLayoutOptions o;
  o.num_vertices = 0;
  o.num_rim_vertices = 0;
  o.edge_length_m = 40.0;
  return GenerateCapLayout(o);
}

// An interior triangle (no vertex on the rim, not touching point 0).
int InteriorTriangle(const Layout& l) {
  for (std::size_t t = 0; t < l.triangles.size(); ++t) {
    bool ok = true;
    for (int k = 0; k < 3; ++k) ok = ok && l.triangles[t][k] != 0 && l.points[l.triangles[t][k]].zenith_deg < 30.0;
    if (ok) return static_cast<int>(t);
  }
  return -1;
}

bool Mentions(const LayoutValidationSummary& v, const std::string& what) {
  return std::any_of(v.messages.begin(), v.messages.end(), [&](const std::string& m) { return m.find(what) != std::string::npos; });
}

TEST(MeshValidation, CoarseLayoutIsValid) {
  const LayoutValidationSummary v = ValidateLayout(Coarse());
  EXPECT_TRUE(v.ok) << v.BriefReport();
  EXPECT_EQ(v.BriefReport(), "valid layout");
}

TEST(MeshValidation, MissingIdIsNamed) {
  Layout l = Coarse();
  const int bad = static_cast<int>(l.points.size());
  l.triangles[7][4] = bad;
  const LayoutValidationSummary v = ValidateLayout(l);
  EXPECT_FALSE(v.ok);
  EXPECT_TRUE(Mentions(v, "triangle 7: node 5 refers to point id " + std::to_string(bad))) << v.BriefReport();
  // Dropping the last point of the coordinate table is the same error.
  Layout l2 = Coarse();
  l2.points.pop_back();
  EXPECT_TRUE(Mentions(ValidateLayout(l2), "refers to point id"));
}

TEST(MeshValidation, SwappedMidpointIsNamed) {
  Layout l = Coarse();
  std::swap(l.triangles[3][3], l.triangles[3][4]);
  const LayoutValidationSummary v = ValidateLayout(l);
  EXPECT_FALSE(v.ok);
  EXPECT_TRUE(Mentions(v, "triangle 3: node 4")) << v.BriefReport();
  EXPECT_TRUE(Mentions(v, "is not the arc midpoint of edge 1-2")) << v.BriefReport();
}

TEST(MeshValidation, OverlappingTriangleIsCaught) {
  Layout l = Coarse();
  l.triangles.push_back(l.triangles[InteriorTriangle(l)]);  // stacked twice
  const LayoutValidationSummary v = ValidateLayout(l);
  EXPECT_FALSE(v.ok);
  EXPECT_TRUE(Mentions(v, "used by 3 triangles")) << v.BriefReport();
  EXPECT_TRUE(Mentions(v, "overlaps")) << v.BriefReport();
}

TEST(MeshValidation, FoldedVertexIsCaught) {
  Layout l = Coarse();
  const int t = InteriorTriangle(l);
  const PointId p = l.triangles[t][0];
  // Push the vertex far across its neighbours: its triangles fold over.
  const geometry::AzZen a = geometry::AzZenFromDirection(l.points[p].direction);
  l.points[p] = Layout::PointFromAzZen(a.azimuth_deg, a.zenith_deg + 12.0);
  const LayoutValidationSummary v = ValidateLayout(l);
  EXPECT_FALSE(v.ok);
  EXPECT_TRUE(Mentions(v, "clockwise seen from outside")) << v.BriefReport();
}

TEST(MeshValidation, HoleIsCaught) {
  Layout l = Coarse();
  const int t = InteriorTriangle(l);
  l.triangles.erase(l.triangles.begin() + t);
  const LayoutValidationSummary v = ValidateLayout(l);
  EXPECT_FALSE(v.ok);
  EXPECT_TRUE(Mentions(v, "Euler characteristic")) << v.BriefReport();
  EXPECT_TRUE(Mentions(v, "2 closed loops")) << v.BriefReport();
  EXPECT_TRUE(Mentions(v, "holes")) << v.BriefReport();
}

TEST(MeshValidation, MismatchedSharedMidpointIsNamed) {
  Layout l = Coarse();
  // Give edge 1-2 of an interior triangle its own (duplicate) midpoint.
  const int t = InteriorTriangle(l);
  l.points.push_back(l.points[l.triangles[t][3]]);
  l.triangles[t][3] = static_cast<PointId>(l.points.size() - 1);
  const LayoutValidationSummary v = ValidateLayout(l);
  EXPECT_FALSE(v.ok);
  EXPECT_TRUE(Mentions(v, "are duplicates")) << v.BriefReport();
  EXPECT_TRUE(Mentions(v, "in triangle " + std::to_string(t))) << v.BriefReport();
}

TEST(MeshValidation, RimVertexOffTheRimIsNamed) {
  Layout l = Coarse();
  // The last vertex before the midpoints is a rim vertex.
  PointId rim = -1;
  for (PointId i = 0; i < static_cast<PointId>(l.points.size()); ++i)
    if (std::abs(l.points[i].zenith_deg - 40.0) < 1e-12) rim = i;
  ASSERT_GE(rim, 0);
  l.points[rim].zenith_deg = 40.5;  // table says 40.5, direction says 40
  const LayoutValidationSummary v = ValidateLayout(l);
  EXPECT_FALSE(v.ok);
  EXPECT_TRUE(Mentions(v, "point " + std::to_string(rim) + ": direction disagrees")) << v.BriefReport();
}

TEST(MeshValidation, PartialLayoutFailsCoverageOnlyWhenRequired) {
  const Layout small = SmallLayout(0.0, 20.0, 12.0, 2);
  EXPECT_FALSE(ValidateLayout(small).ok);
  EXPECT_TRUE(Mentions(ValidateLayout(small), "is not on the rim"));
  LayoutValidationOptions o;
  o.require_cap_coverage = false;
  EXPECT_TRUE(ValidateLayout(small, o).ok);
}

}  // namespace
}  // namespace fastcal::mesh
