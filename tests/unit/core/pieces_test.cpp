/* A cloud's separate pieces (issue 19 item 7): two sherds scanned together are two pieces and
 * are refused by the unfolding, saying so, with nothing written; one sherd is one piece, its
 * faces joined through its breaks or across its wall. */
#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>

#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/unfold/pieces.h"
#include "relicscan/unfold/unfold.h"
#include "relicscan/unfold/unfold_outputs.h"
#include "sherd_cases.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace
{

/* The jar sherd (sherd_cases.h), 40,000 points without normals, tilted 30 deg, in place. */
cloud::SherdSpec sherdSpec(unsigned seed)
{
	cloud::SherdSpec spec = relicscan::test::jarWallSherd(seed);
	spec.points = 40000;
	spec.normals = false;
	spec.tiltDeg = 30;
	spec.yawDeg = 0;
	spec.offsetMm = Eigen::Vector3d::Zero();
	return spec;
}

} // namespace

TEST(Pieces, CountsSeparateClustersByTheirShare)
{
	/* Three blobs 20 mm apart, the third with 2 % of the points: two pieces. */
	std::vector<Eigen::Vector3f> pts;
	for (int i = 0; i < 4900; i++)
		pts.emplace_back(0.01f * (i % 70), 0.01f * (i / 70), 0.0f);
	for (int i = 0; i < 4900; i++)
		pts.emplace_back(20.0f + 0.01f * (i % 70), 0.01f * (i / 70), 0.0f);
	for (int i = 0; i < 200; i++)
		pts.emplace_back(0.0f, 40.0f + 0.01f * i, 0.0f);
	const PiecesResult r = findPieces(pts);
	EXPECT_EQ(r.pieces, 2);
	ASSERT_EQ(r.sizes.size(), 2u);
	EXPECT_EQ(r.sizes[0], 4900u);
	EXPECT_EQ(r.sizes[1], 4900u);
	EXPECT_EQ(r.samplePoints, pts.size());
	/* Cells wider than the gap join them. */
	PiecesOptions wide;
	wide.cellMm = 25.0;
	EXPECT_EQ(findPieces(pts, wide).pieces, 1);
	EXPECT_EQ(findPieces({}).pieces, 0);
}

TEST(Pieces, ASherdIsOnePieceWithOrWithoutItsBreaks)
{
	cloud::SherdSpec spec = sherdSpec(3);
	EXPECT_EQ(findPieces(cloud::makeSherd(spec).cloud.points, {4.0}).pieces, 1);
	spec.breaks = false; // both faces 6 mm apart, nothing between them
	EXPECT_EQ(findPieces(cloud::makeSherd(spec).cloud.points, {4.0}).pieces, 1);
}

TEST(Pieces, TwoSherdsScannedTogetherAreRefusedAndNothingIsWritten)
{
	const cloud::SyntheticSherd a = cloud::makeSherd(sherdSpec(5));
	cloud::SherdSpec other = sherdSpec(6);
	other.offsetMm = {0.0, 0.0, 90.0}; // stacked 90 mm along Z: the same angles about the axis
	other.tiltDeg = 30;
	const cloud::SyntheticSherd b = cloud::makeSherd(other);
	cloud::PointCloud both = a.cloud;
	both.points.insert(both.points.end(), b.cloud.points.begin(), b.cloud.points.end());
	UnfoldOptions o;
	o.axis.mode = AxisMode::Given;
	o.axis.point = a.axisPoint;
	o.axis.direction = a.axisDirection;
	const UnfoldResult r = unfoldCloud(both, o);
	ASSERT_FALSE(r.status.ok());
	EXPECT_EQ(r.status.code(), StatusCode::BadInput);
	EXPECT_NE(r.status.message().find("2 separate pieces"), std::string::npos)
	    << r.status.message();
	EXPECT_EQ(r.status.exitCode(), 3);
	/* Through the files: nothing is written. */
	test::TempDir tmp;
	const auto out = tmp.path() / "out";
	const Status st = unfoldToFolder(both, {}, o, out);
	EXPECT_FALSE(st.ok());
	EXPECT_FALSE(std::filesystem::exists(out));
	/* Either sherd alone unfolds. */
	EXPECT_TRUE(unfoldCloud(a.cloud, o).status.ok())
	    << unfoldCloud(a.cloud, o).status.message();
}
