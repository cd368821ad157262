/* Merging turntable views: ICP refinement corrects small pose errors and is rejected (the view
 * keeps its calibrated pose) when it would move a view beyond the limits. Synthetic views of a
 * vase with lobes and ridges (so that ICP has something to hold on to), sampled on the side each
 * view's camera faces, in the turntable frame. */
#include <cmath>
#include <cstdio>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/point_types.h>

#include "relicscan/sl/merge_views.h"

using namespace relicscan;

namespace {

constexpr int kViews = 8;

/* r(theta, z): three lobes, a ridge every 20 mm, a bulge. */
double vaseRadius(double theta, double z)
{
	return 40.0 + 2.5 * std::cos(3.0 * theta) + 1.2 * std::sin(2.0 * M_PI * z / 20.0) - 0.002 * (z - 40.0) * (z - 40.0);
}

Eigen::Vector3f vasePoint(double theta, double z)
{
	const double r = vaseRadius(theta, z);
	return Eigen::Vector3f(static_cast<float>(r * std::cos(theta)), static_cast<float>(r * std::sin(theta)),
			       static_cast<float>(z));
}

/* The part of the vase the camera (+X at turntable angle 0) sees at turntable angle a: object angles
 * within +-70 deg of -a, on a 0.5 mm grid, with 0.02 mm of noise. */
cloud::PointCloud vaseView(double turntableRad, uint32_t seed)
{
	std::mt19937 rng(seed);
	std::normal_distribution<float> noise(0.0f, 0.02f);
	cloud::PointCloud c;
	const double centre = -turntableRad, halfWidth = 70.0 * M_PI / 180.0, step = 0.5 / 42.0;
	for (double z = 2.0; z <= 80.0; z += 0.5)
		for (double th = centre - halfWidth; th <= centre + halfWidth; th += step)
			c.points.push_back(vasePoint(th, z) + Eigen::Vector3f(noise(rng), noise(rng), noise(rng)));
	return c;
}

sl::Pose rotZ(double deg, const Eigen::Vector3d &t)
{
	return {Eigen::AngleAxisd(deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix(), t};
}

cloud::PointCloud transformed(const cloud::PointCloud &c, const sl::Pose &p)
{
	cloud::PointCloud out;
	for (const auto &q : c.points)
		out.points.push_back(p.apply(q.cast<double>()).cast<float>());
	return out;
}

/* RMS and largest displacement over a view's points of what a pose does (its error at the surface). */
std::pair<double, double> poseErrorMm(const sl::Pose &p, const cloud::PointCloud &c)
{
	double ss = 0.0, mx = 0.0;
	for (const auto &q : c.points) {
		const double d = (p.apply(q.cast<double>()) - q.cast<double>()).norm();
		ss += d * d;
		mx = std::max(mx, d);
	}
	return {std::sqrt(ss / std::max<size_t>(c.size(), 1)), mx};
}

/* RMS radial distance of a cloud to the true vase. */
double surfaceRmsMm(const cloud::PointCloud &c)
{
	double ss = 0.0;
	for (const auto &p : c.points) {
		const double th = std::atan2(p.y(), p.x());
		const double d = std::hypot(p.x(), p.y()) - vaseRadius(th, p.z());
		ss += d * d;
	}
	return std::sqrt(ss / std::max<size_t>(c.size(), 1));
}

sl::MergeOptions icpOptions()
{
	sl::MergeOptions o;
	o.icp = true;
	o.voxelMm = 0.0;         // keep every point, in the order of the views ...
	o.outlierNeighbours = 0; // ... so that a view's points can be found in the output
	return o;
}

} // namespace

TEST(MergeViews, IcpCorrectsSmallPoseErrorsAboutTheAxis)
{
	/* Views 1..7 off by a known small rotation about the axis and a shift (as from a slightly wrong
	 * axis or a table that missed its step count); view 0 is the reference. */
	std::vector<cloud::PointCloud> truth, views;
	std::vector<sl::Pose> perturbation;
	for (int k = 0; k < kViews; ++k) {
		truth.push_back(vaseView(2.0 * M_PI * k / kViews, 100 + k));
		const double sign = (k % 2) ? 1.0 : -1.0;
		perturbation.push_back(k == 0 ? sl::Pose{} : rotZ(sign * 0.4, Eigen::Vector3d(0.15 * sign, -0.2, 0.1)));
		views.push_back(transformed(truth.back(), perturbation.back()));
	}
	sl::MergeOptions plain = icpOptions();
	plain.icp = false;
	const sl::MergeResult before = sl::mergeTurntableViews(views, plain);
	const sl::MergeResult r = sl::mergeTurntableViews(views, icpOptions());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	ASSERT_EQ(r.icp.size(), static_cast<size_t>(kViews));
	EXPECT_EQ(r.icp[0].state, sl::IcpOutcome::State::NotRun);
	EXPECT_EQ(r.icpAccepted, kViews - 1);
	EXPECT_EQ(r.icpRejected, 0);
	for (int k = 1; k < kViews; ++k) {
		/* The correction undoes the perturbation: C * P = identity, at the view's points. */
		const auto [before, beforeMax] = poseErrorMm(perturbation[k], truth[k]);
		const auto [rms, mx] = poseErrorMm(r.icp[k].correction * perturbation[k], truth[k]);
		std::printf("view %d: pose error %.3f mm rms (%.3f max) before ICP, %.4f mm rms (%.4f max) after\n", k,
			    before, beforeMax, rms, mx);
		EXPECT_EQ(r.icp[k].state, sl::IcpOutcome::State::Accepted);
		EXPECT_LT(rms, 0.03);
		EXPECT_LT(mx, 0.06);
	}
	const double rmsBefore = surfaceRmsMm(before.cloud), rmsAfter = surfaceRmsMm(r.cloud);
	std::printf("merged cloud to the true surface: %.4f mm rms without ICP, %.4f mm with\n", rmsBefore, rmsAfter);
	EXPECT_GT(rmsBefore, 0.1);
	EXPECT_LT(rmsAfter, 0.03);
}

TEST(MergeViews, IcpThatWouldMoveAViewTooFarIsRejectedAndTheViewKeepsItsPose)
{
	/* The last view starts 0.8 mm off along its own line of sight (a bad start), beyond a 0.5 mm
	 * limit: ICP finds the way back but the move is larger than allowed, so it is rejected,
	 * counted, and the view stays where the calibration put it. The others are exact and accepted
	 * (the last, so that no later view is aligned against it). */
	std::vector<cloud::PointCloud> views;
	const int bad = kViews - 1;
	for (int k = 0; k < kViews; ++k) {
		const double a = 2.0 * M_PI * k / kViews;
		cloud::PointCloud v = vaseView(a, 200 + k);
		if (k == bad)
			v = transformed(v, {Eigen::Matrix3d::Identity(), 0.8 * Eigen::Vector3d(std::cos(-a), std::sin(-a), 0.0)});
		views.push_back(std::move(v));
	}
	sl::MergeOptions o = icpOptions();
	o.icpMaxShiftMm = 0.5;
	const sl::MergeResult r = sl::mergeTurntableViews(views, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	ASSERT_EQ(r.icp.size(), static_cast<size_t>(kViews));
	std::printf("view %d: ICP would shift %.3f mm, rotate %.3f deg (converged %d)\n", bad, r.icp[bad].shiftMm,
		    r.icp[bad].rotationDeg, r.icp[bad].converged);
	EXPECT_EQ(r.icp[bad].state, sl::IcpOutcome::State::Rejected);
	EXPECT_GT(r.icp[bad].shiftMm, 0.5);
	EXPECT_EQ(r.icpRejected, 1);
	EXPECT_EQ(r.icpAccepted, kViews - 2);
	EXPECT_TRUE(r.icp[bad].correction.R.isIdentity(0.0));
	EXPECT_TRUE(r.icp[bad].correction.t.isZero(0.0));
	/* The output holds the views in order, untouched where rejected. */
	ASSERT_EQ(r.cloud.size(), [&] {
		size_t n = 0;
		for (const auto &v : views)
			n += v.size();
		return n;
	}());
	size_t offset = 0;
	for (int k = 0; k < bad; ++k)
		offset += views[k].size();
	double moved = 0.0;
	for (size_t i = 0; i < views[bad].size(); ++i)
		moved = std::max<double>(moved, (r.cloud.points[offset + i] - views[bad].points[i]).norm());
	EXPECT_EQ(moved, 0.0);
	/* The exact views barely move. */
	for (int k = 1; k < kViews; ++k)
		if (k != bad) {
			EXPECT_EQ(r.icp[k].state, sl::IcpOutcome::State::Accepted) << k;
			EXPECT_LT(poseErrorMm(r.icp[k].correction, views[k]).second, 0.05) << k;
		}
}

TEST(MergeViews, IcpOnASurfaceOfRevolutionNeverMovesAViewBeyondTheLimits)
{
	/* A plain surface of revolution (no lobes: nothing holds the rotation about the axis), as a
	 * relic of revolution with shallow relief is at ICP's 1 mm voxels. Whatever ICP does, a view is
	 * either moved within the limits or keeps its (here exact) pose. On the virtual rig's jar
	 * (0.5 mm relief) ICP turns views by 18 - 26 deg about the axis and is rejected. */
	std::vector<cloud::PointCloud> views;
	for (int k = 0; k < kViews; ++k) {
		std::mt19937 rng(300 + k);
		std::normal_distribution<float> noise(0.0f, 0.02f);
		cloud::PointCloud c;
		const double a = 2.0 * M_PI * k / kViews, step = 0.5 / 42.0, half = 70.0 * M_PI / 180.0;
		for (double z = 2.0; z <= 80.0; z += 0.5)
			for (double th = -a - half; th <= -a + half; th += step) {
				const double r = 42.0 - 0.002 * (z - 40.0) * (z - 40.0);
				c.points.emplace_back(static_cast<float>(r * std::cos(th)) + noise(rng),
						      static_cast<float>(r * std::sin(th)) + noise(rng), static_cast<float>(z) + noise(rng));
			}
		views.push_back(std::move(c));
	}
	const sl::MergeOptions o = icpOptions();
	const sl::MergeResult r = sl::mergeTurntableViews(views, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.icpAccepted + r.icpRejected, kViews - 1);
	EXPECT_GE(r.icpRejected, 1); // here views 1 - 4 slide 13 - 14 deg about the axis
	size_t offset = views[0].size();
	for (int k = 1; k < kViews; ++k) {
		const sl::IcpOutcome &out = r.icp[k];
		std::printf("view %d: %s, ICP shift %.3f mm, rotation %.3f deg\n", k,
			    out.state == sl::IcpOutcome::State::Accepted ? "accepted" : "rejected", out.shiftMm, out.rotationDeg);
		double moved = 0.0;
		for (size_t i = 0; i < views[k].size(); ++i)
			moved = std::max<double>(moved, (r.cloud.points[offset + i] - views[k].points[i]).norm());
		offset += views[k].size();
		if (out.state == sl::IcpOutcome::State::Accepted) {
			EXPECT_LE(out.shiftMm, o.icpMaxShiftMm) << k;
			EXPECT_LE(out.rotationDeg, o.icpMaxRotationDeg) << k;
			/* A turn of at most 1 deg at a radius of 42 mm, and the shift. */
			EXPECT_LE(moved, 42.0 * o.icpMaxRotationDeg * M_PI / 180.0 + o.icpMaxShiftMm + 1e-3) << k;
		} else {
			EXPECT_EQ(out.state, sl::IcpOutcome::State::Rejected) << k;
			EXPECT_EQ(moved, 0.0) << k;
		}
	}
}

/* Views folded one by one into the voxel grid give exactly the merge of all of them at the end:
 * the same points, colours and counts, bit for bit. */
TEST(VoxelMerger, FoldingViewsAsTheyArriveEqualsMergingThemAtTheEnd)
{
	std::vector<cloud::PointCloud> views;
	for (int k = 0; k < 6; ++k) {
		cloud::PointCloud v = vaseView(2.0 * M_PI * k / 6, 100 + k);
		v.colors.resize(v.points.size());
		for (size_t i = 0; i < v.size(); ++i)
			v.colors[i] = {static_cast<uint8_t>(i * 7), static_cast<uint8_t>(k * 40), static_cast<uint8_t>(i % 251)};
		/* A few points below the plate and beyond the background: cropped by both. */
		v.points.push_back({0.0f, 0.0f, -5.0f});
		v.colors.push_back({1, 2, 3});
		v.points.push_back({500.0f, 0.0f, 50.0f});
		v.colors.push_back({1, 2, 3});
		views.push_back(std::move(v));
	}
	sl::MergeOptions o;
	o.voxelMm = 0.5;
	sl::VoxelMerger merger(o.voxelMm);
	for (const auto &v : views)
		merger.add(v, o);
	const sl::MergeResult folded = sl::finishMerge(merger, o);
	const sl::MergeResult atEnd = sl::mergeTurntableViews(views, o);
	ASSERT_TRUE(folded.status.ok()) << folded.status.message();
	ASSERT_TRUE(atEnd.status.ok());
	EXPECT_EQ(folded.inputPoints, atEnd.inputPoints);
	EXPECT_EQ(folded.afterCrop, atEnd.afterCrop);
	EXPECT_EQ(folded.afterCrop + 12, folded.inputPoints); // the two planted points of each view
	EXPECT_EQ(folded.afterVoxel, atEnd.afterVoxel);
	EXPECT_LT(folded.afterVoxel, folded.afterCrop);     // voxels did average points
	ASSERT_EQ(folded.cloud.size(), atEnd.cloud.size());
	ASSERT_TRUE(folded.cloud.hasColors());
	for (size_t i = 0; i < folded.cloud.size(); ++i) {
		ASSERT_EQ(folded.cloud.points[i], atEnd.cloud.points[i]) << i;
		ASSERT_EQ(folded.cloud.colors[i], atEnd.cloud.colors[i]) << i;
	}
	/* The averages themselves: one voxel's mean, by hand. */
	sl::VoxelMerger two(1.0);
	cloud::PointCloud a;
	a.points = {{10.2f, 10.2f, 10.2f}, {10.8f, 10.4f, 10.6f}, {20.5f, 10.5f, 10.5f}};
	two.add(a, o);
	const cloud::PointCloud avg = two.averages();
	ASSERT_EQ(avg.size(), 2u);
	EXPECT_NEAR(avg.points[0].x(), 10.5f, 1e-5f);
	EXPECT_NEAR(avg.points[0].y(), 10.3f, 1e-5f);
	EXPECT_NEAR(avg.points[0].z(), 10.4f, 1e-5f);
	EXPECT_FLOAT_EQ(avg.points[1].x(), 20.5f);
}

/* removeOutliers spreads the neighbour searches over threads; what it keeps must be what PCL's
 * StatisticalOutlierRemoval keeps, point for point, and the planted outliers must be gone. */
TEST(RemoveOutliers, KeepsExactlyWhatPclsStatisticalOutlierRemovalKeeps)
{
	cloud::PointCloud c = vaseView(0.4, 7);
	ASSERT_GT(c.size(), 20000u);
	std::mt19937 rng(11);
	std::uniform_real_distribution<double> radius(55.0, 90.0), angle(-M_PI, M_PI), height(0.0, 80.0);
	const size_t surface = c.size();
	for (int i = 0; i < 300; ++i) { /* stray points in the air, 10 mm or more off the vase */
		const double r = radius(rng), a = angle(rng);
		c.points.emplace_back(static_cast<float>(r * std::cos(a)), static_cast<float>(r * std::sin(a)),
				      static_cast<float>(height(rng)));
	}
	for (size_t i = 0; i < c.size(); ++i)
		c.colors.push_back({static_cast<uint8_t>(i % 251), static_cast<uint8_t>(i % 7), 3});
	sl::MergeOptions o;
	o.outlierNeighbours = 16;
	o.outlierStddev = 2.0;

	auto in = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
	for (const auto &p : c.points)
		in->push_back({p.x(), p.y(), p.z()});
	pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor(true);
	sor.setInputCloud(in);
	sor.setMeanK(o.outlierNeighbours);
	sor.setStddevMulThresh(o.outlierStddev);
	pcl::Indices keep;
	sor.filter(keep);

	const cloud::PointCloud kept = sl::removeOutliers(c, o);
	ASSERT_EQ(kept.size(), keep.size());
	ASSERT_EQ(kept.colors.size(), keep.size());
	size_t strayKept = 0;
	for (size_t j = 0; j < keep.size(); ++j) {
		const size_t i = static_cast<size_t>(keep[j]);
		ASSERT_EQ(kept.points[j], c.points[i]) << "point " << j;
		ASSERT_EQ(kept.colors[j][0], c.colors[i][0]);
		strayKept += i >= surface;
	}
	EXPECT_EQ(strayKept, 0u) << "of 300 stray points";
	EXPECT_GT(kept.size(), surface * 95 / 100);
}
