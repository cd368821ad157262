/* The merge's public steps against constructions with known answers: toTurntableFrame undoes a
 * known camera pose and turntable angle, cropToRelic cuts at its stated limits, voxelDownsample and
 * VoxelMerger::fold give each voxel's mean, and mergeViews of a known cloud seen at known
 * turntable angles gives the cloud back within the voxel size. */
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <tuple>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_types.h>

#include "relicscan/sl/merge_views.h"

using namespace relicscan;

namespace
{

/* A camera 400 mm from the axis, looking down on it at 25 degrees, the axis a little off the
 * optical axis. */
sl::Calibration rigCalibration()
{
	sl::Calibration c;
	c.hasAxis = true;
	c.axisPoint = Eigen::Vector3d(8.0, 95.0, 410.0);
	c.axisDirection
	    = Eigen::Vector3d(0.02, -std::cos(25.0 * M_PI / 180.0), -std::sin(25.0 * M_PI / 180.0))
		  .normalized();
	return c;
}

/* Turntable frame at angle a -> camera frame: the inverse of toTurntableFrame's documented map. */
Eigen::Vector3d toCamera(const sl::Calibration &c, double turntableRad, const Eigen::Vector3d &p)
{
	const Eigen::Matrix3d Rz
	    = Eigen::AngleAxisd(turntableRad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
	return c.turntableFromCamera().inverse().apply(Rz * p);
}

/* A relic with three lobes (so that a wrong turn shows): r(theta, z). */
double lobedRadius(double theta, double z)
{
	return 35.0 + 4.0 * std::cos(3.0 * theta) + 0.08 * z;
}

Eigen::Vector3d lobedPoint(double theta, double z)
{
	const double r = lobedRadius(theta, z);
	return {r * std::cos(theta), r * std::sin(theta), z};
}

} // namespace

/* A point placed in the turntable frame, moved into the camera at a known angle, comes back. */
TEST(MergeDirect, ToTurntableFrameUndoesTheCameraPoseAndTheTurn)
{
	const sl::Calibration c = rigCalibration();
	std::mt19937 rng(3);
	std::uniform_real_distribution<double> u(-60.0, 60.0);
	for (double deg : {0.0, 37.5, 90.0, 181.0, 300.0}) {
		const double a = deg * M_PI / 180.0;
		cloud::PointCloud cam;
		std::vector<Eigen::Vector3d> truth;
		for (int k = 0; k < 50; k++) {
			truth.emplace_back(u(rng), u(rng), u(rng) + 60.0);
			cam.points.push_back(toCamera(c, a, truth.back()).cast<float>());
			cam.colors.push_back(
			    {static_cast<uint8_t>(k), 7, static_cast<uint8_t>(deg)});
		}
		const cloud::PointCloud t = sl::toTurntableFrame(cam, c, a);
		ASSERT_EQ(t.size(), truth.size());
		for (size_t k = 0; k < truth.size(); k++) {
			EXPECT_LT((t.points[k].cast<double>() - truth[k]).norm(), 1e-4)
			    << deg << " deg, point " << k;
			EXPECT_EQ(t.colors[k], cam.colors[k]);
		}
		/* The axis point is the origin at every angle; 50 mm up the axis is (0, 0, 50). */
		cloud::PointCloud axis;
		axis.points = {c.axisPoint.cast<float>(),
		    (c.axisPoint + 50.0 * c.axisDirection).cast<float>()};
		const cloud::PointCloud ta = sl::toTurntableFrame(axis, c, a);
		EXPECT_LT(ta.points[0].norm(), 1e-4);
		EXPECT_LT((ta.points[1] - Eigen::Vector3f(0, 0, 50)).norm(), 1e-4);
	}
	/* The turn is counter-clockwise seen from above: a point on +X seen at 90 degrees is where
	 * the camera saw +Y at angle 0. */
	cloud::PointCloud onY;
	onY.points.push_back(toCamera(c, 0.0, {0.0, 30.0, 20.0}).cast<float>());
	const cloud::PointCloud back = sl::toTurntableFrame(onY, c, M_PI / 2);
	EXPECT_LT((back.points[0] - Eigen::Vector3f(30.0f, 0.0f, 20.0f)).norm(), 1e-4);
}

/* The crop's limits: below the plate margin, above the height, beyond the radius go; colours
 * follow their points. */
TEST(MergeDirect, CropToRelicCutsAtItsLimits)
{
	sl::MergeOptions o;
	o.plateMarginMm = 0.8;
	o.maxRadiusMm = 150.0;
	o.maxHeightMm = 400.0;
	struct Case {
		Eigen::Vector3f p;
		bool kept;
	};
	const std::vector<Case> cases = {
	    {{10.0f, 0.0f, 0.79f}, false},
	    {{10.0f, 0.0f, 0.81f}, true},
	    {{0.0f, 0.0f, -20.0f}, false},
	    {{0.0f, 0.0f, 399.9f}, true},
	    {{0.0f, 0.0f, 400.1f}, false},
	    {{105.0f, 105.0f, 50.0f}, true}, // r 148.5
	    {{107.0f, 107.0f, 50.0f}, false},
	    /* r 151.3 */ {{-149.9f, 0.0f, 50.0f}, true},
	    {{0.0f, -150.1f, 50.0f}, false},
	};
	cloud::PointCloud in;
	for (size_t k = 0; k < cases.size(); k++) {
		in.points.push_back(cases[k].p);
		in.colors.push_back({static_cast<uint8_t>(k), static_cast<uint8_t>(2 * k), 9});
	}
	const cloud::PointCloud out = sl::cropToRelic(in, o);
	size_t next = 0;
	for (size_t k = 0; k < cases.size(); k++) {
		if (!cases[k].kept)
			continue;
		ASSERT_LT(next, out.size()) << "case " << k << " was cropped";
		EXPECT_EQ(out.points[next], cases[k].p) << "case " << k;
		EXPECT_EQ(out.colors[next], in.colors[k]) << "case " << k;
		next++;
	}
	EXPECT_EQ(next, out.size()) << "a point beyond the limits was kept";
}

/* Four points in each voxel of a 6 x 6 x 6 block that straddles the origin (negative indices):
 * one output point per voxel, at the voxel's mean (and its colours' rounded mean). */
TEST(MergeDirect, VoxelDownsampleAveragesEachVoxel)
{
	const double voxel = 0.5;
	const Eigen::Vector3d offsets[4]
	    = {{0.05, 0.1, 0.2}, {0.45, 0.3, 0.1}, {0.2, 0.45, 0.4}, {0.3, 0.05, 0.35}};
	const Eigen::Vector3d meanOffset
	    = (offsets[0] + offsets[1] + offsets[2] + offsets[3]) / 4.0;
	cloud::PointCloud in;
	/* Points arrive interleaved across voxels (all first points, then all second, ...). */
	for (int o = 0; o < 4; o++)
		for (int i = -3; i < 3; i++)
			for (int j = -3; j < 3; j++)
				for (int k = -3; k < 3; k++) {
					in.points.push_back(
					    (Eigen::Vector3d(i, j, k) * voxel + offsets[o])
						.cast<float>());
					in.colors.push_back({static_cast<uint8_t>(10 * o),
					    static_cast<uint8_t>(100 + o),
					    static_cast<uint8_t>(200)});
				}
	const cloud::PointCloud out = sl::voxelDownsample(in, voxel);
	ASSERT_EQ(out.size(), 216u);
	ASSERT_TRUE(out.hasColors());
	std::map<std::tuple<int, int, int>, int> seen;
	for (size_t n = 0; n < out.size(); n++) {
		const Eigen::Vector3d p = out.points[n].cast<double>();
		const Eigen::Vector3i cell = (p / voxel).array().floor().cast<int>();
		seen[{cell.x(), cell.y(), cell.z()}]++;
		EXPECT_LT((p - (cell.cast<double>() * voxel + meanOffset)).norm(), 1e-5) << n;
		/* Colour means 15, 101.5 -> 102 (rounded half away from zero), 200. */
		EXPECT_EQ(out.colors[n], (cloud::Rgb {15, 102, 200})) << n;
	}
	EXPECT_EQ(seen.size(), 216u); // every voxel once
	/* Voxel 0: the cloud as it is. */
	const cloud::PointCloud same = sl::voxelDownsample(in, 0.0);
	ASSERT_EQ(same.size(), in.size());
	EXPECT_EQ(same.points, in.points);
}

/* fold(): points as they are (not cropped, not counted as input), sums accumulate across calls,
 * colours are kept only when every folded cloud has them. */
TEST(MergeDirect, VoxelMergerFoldAccumulatesVoxelMeans)
{
	sl::VoxelMerger m(1.0);
	cloud::PointCloud a, b;
	a.points = {{0.2f, 0.2f, -5.2f}, {0.6f, 0.4f, -5.6f},
	    {500.5f, 0.5f, 0.5f}}; // below the plate, far out: kept
	a.colors = {{10, 20, 30}, {30, 40, 50}, {1, 1, 1}};
	m.fold(a);
	EXPECT_EQ(m.inputPoints(), 0u);
	EXPECT_EQ(m.voxels(), 2u);
	b.points = {{0.7f, 0.9f, -5.3f}, {3.5f, 3.5f, 3.5f}};
	b.colors = {{50, 60, 70}, {9, 9, 9}};
	m.fold(b);
	EXPECT_EQ(m.voxels(), 3u);
	cloud::PointCloud avg = m.averages();
	ASSERT_EQ(avg.size(), 3u);
	ASSERT_TRUE(avg.hasColors());
	auto find = [&](const cloud::PointCloud &c, const Eigen::Vector3f &near) {
		for (size_t k = 0; k < c.size(); k++)
			if ((c.points[k] - near).norm() < 0.8f)
				return static_cast<int>(k);
		return -1;
	};
	/* The voxel (0, 0, -6): (0.2, 0.2, -5.2), (0.6, 0.4, -5.6), then (0.7, 0.9, -5.3). */
	const int v0 = find(avg, {0.5f, 0.5f, -5.4f});
	ASSERT_GE(v0, 0);
	EXPECT_LT((avg.points[v0] - Eigen::Vector3f(0.5f, 0.5f, -16.1f / 3.0f)).norm(), 1e-5f);
	EXPECT_EQ(avg.colors[v0], (cloud::Rgb {30, 40, 50}));
	const int far = find(avg, {500.5f, 0.5f, 0.5f});
	ASSERT_GE(far, 0);
	EXPECT_EQ(avg.points[far], Eigen::Vector3f(500.5f, 0.5f, 0.5f));
	/* A cloud without colours folded in: the averages have none. */
	cloud::PointCloud plain;
	plain.points = {{0.1f, 0.1f, -5.9f}};
	m.fold(plain);
	avg = m.averages();
	EXPECT_FALSE(avg.hasColors());
	const int v1 = find(avg, {0.5f, 0.5f, -5.4f});
	ASSERT_GE(v1, 0);
	EXPECT_LT((avg.points[v1] - Eigen::Vector3f(0.4f, 0.4f, -5.5f)).norm(), 1e-5f);
}

/* A lobed relic sampled densely in the turntable frame; each of 8 views sees the 150 degrees its
 * camera faces, moved into the camera frame at its angle. The merge gives the relic back: every
 * merged point within a voxel (0.5 mm) of the relic's samples and every sample within a voxel of
 * a merged point; without the axis the merge is refused. */
TEST(MergeDirect, MergeViewsGivesTheCloudBackWithinTheVoxelSize)
{
	const sl::Calibration c = rigCalibration();
	const double voxel = 0.5;
	std::vector<Eigen::Vector3d> truth;
	std::vector<double> truthTheta;
	for (double z = 5.0; z <= 45.0; z += 0.2)
		for (double th = -M_PI; th < M_PI; th += 0.2 / 40.0) {
			truth.push_back(lobedPoint(th, z));
			truthTheta.push_back(th);
		}
	std::vector<sl::ViewCloud> views;
	const int kViews = 8;
	for (int v = 0; v < kViews; v++) {
		sl::ViewCloud view;
		view.turntableRad = 2.0 * M_PI * v / kViews;
		/* The camera looks along -X of the turntable frame at angle 0; at angle a it sees
		 * the relic's side at object angle -a. */
		for (size_t k = 0; k < truth.size(); k++)
			if (std::abs(std::remainder(truthTheta[k] + view.turntableRad, 2 * M_PI))
			    < 75.0 * M_PI / 180.0)
				view.cloud.points.push_back(
				    toCamera(c, view.turntableRad, truth[k]).cast<float>());
		views.push_back(std::move(view));
	}
	sl::MergeOptions o;
	o.voxelMm = voxel;
	o.outlierNeighbours = 0;
	const sl::MergeResult r = sl::mergeViews(views, c, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.afterCrop, r.inputPoints);
	ASSERT_GT(r.cloud.size(), 10000u);

	pcl::PointCloud<pcl::PointXYZ>::Ptr truthPcl(new pcl::PointCloud<pcl::PointXYZ>);
	for (const auto &p : truth)
		truthPcl->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
	pcl::PointCloud<pcl::PointXYZ>::Ptr mergedPcl(new pcl::PointCloud<pcl::PointXYZ>);
	for (const auto &p : r.cloud.points)
		mergedPcl->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
	auto farthest = [](const pcl::PointCloud<pcl::PointXYZ>::Ptr &from,
			    const pcl::PointCloud<pcl::PointXYZ>::Ptr &to) {
		pcl::KdTreeFLANN<pcl::PointXYZ> tree;
		tree.setInputCloud(to);
		std::vector<int> idx(1);
		std::vector<float> d2(1);
		double worst = 0.0;
		for (const auto &q : *from) {
			tree.nearestKSearch(q, 1, idx, d2);
			worst = std::max(worst, std::sqrt(double(d2[0])));
		}
		return worst;
	};
	const double mergedToTruth = farthest(mergedPcl, truthPcl),
		     truthToMerged = farthest(truthPcl, mergedPcl);
	std::printf(
	    "merged %zu points of %zu; farthest merged-to-truth %.3f mm, truth-to-merged %.3f mm\n",
	    r.cloud.size(), r.inputPoints, mergedToTruth, truthToMerged);
	/* A voxel's mean and a sample in it are at most its diagonal apart. */
	EXPECT_LT(mergedToTruth, std::sqrt(3.0) * voxel);
	EXPECT_LT(truthToMerged, std::sqrt(3.0) * voxel);
	/* The means lie on the surface (a voxel's chord sags by about 0.001 mm at 35 mm). */
	double worstRadial = 0.0;
	for (const auto &p : r.cloud.points) {
		const double th = std::atan2(p.y(), p.x());
		worstRadial = std::max(
		    worstRadial, std::abs(std::hypot(p.x(), p.y()) - lobedRadius(th, p.z())));
	}
	std::printf("farthest merged point from the surface (radially): %.4f mm\n", worstRadial);
	EXPECT_LT(worstRadial, 0.02);

	sl::Calibration noAxis = c;
	noAxis.hasAxis = false;
	EXPECT_EQ(sl::mergeViews(views, noAxis, o).status.code(), StatusCode::InvalidArgument);
}
