/* The axis of a fragment (issue 19): the line complex of the normals, the refinement with the
 * profile and the bootstrap's standard deviations, on synthetic sherds with exact truth. */
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/unfold/sherd_axis.h"
#include "relicscan/unfold/sherd_faces.h"
#include "relicscan/unfold/unfold.h"
#include "sherd_cases.h"
#include "sherd_truth.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace
{

using relicscan::test::AxisError;
using relicscan::test::axisError;
using relicscan::test::centroidOf;

/* The issue's jar sherd (sherd_cases.h), its outer face alone. */
cloud::SherdSpec jarSherd(unsigned seed)
{
	cloud::SherdSpec spec = relicscan::test::jarWallSherd(seed);
	spec.thicknessMm = 0.0;
	return spec;
}

/* A 60 deg x 30 mm rim sherd of a bowl 160 mm across (its rim at z = 60, the profile vertical
 * there), both faces 5 mm apart, in jarSherd's pose. */
cloud::SherdSpec bowlRimSherd(unsigned seed)
{
	cloud::SherdSpec spec = jarSherd(seed);
	spec.radius = [](double z) { return 50.0 + 30.0 * std::sin(z / 60.0 * M_PI / 2.0); };
	spec.z0Mm = 30;
	spec.z1Mm = 60;
	spec.arcDeg = 60;
	spec.thicknessMm = 5;
	return spec;
}

} // namespace

TEST(SherdAxis, TheLineComplexOfExactNormalsIsTheAxis)
{
	cloud::SherdSpec spec = jarSherd(1);
	spec.noiseMm = 0.0;
	spec.points = 5000;
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	std::vector<Eigen::Vector3d> p, n;
	for (size_t i = 0; i < s.cloud.size(); i++) {
		p.push_back(s.cloud.points[i].cast<double>());
		n.push_back(s.cloud.normals[i].cast<double>());
	}
	const LineComplexAxis lc = fitLineComplexAxis(p, n);
	ASSERT_TRUE(lc.ok);
	const AxisError e = axisError(lc.point, lc.direction, s, centroidOf(s.cloud));
	EXPECT_LT(e.deg, 0.05);
	EXPECT_LT(e.mm, 0.05);
	EXPECT_NEAR(lc.pitchMm, 0.0, 0.05);
	/* A plane's normals are parallel: no axis. */
	std::vector<Eigen::Vector3d> flat, up;
	for (int i = 0; i < 400; i++) {
		flat.emplace_back(i % 20, i / 20, 0.0);
		up.emplace_back(0.0, 0.0, 1.0);
	}
	EXPECT_FALSE(fitLineComplexAxis(flat, up).ok);
}

TEST(SherdAxis, TheIssuesSherdsGetTheirAxisFromTheirShape)
{
	/* The issue's cases, no normals given: 80 deg x 60 mm of a jar's wall, outer face only,
	 * tilted 35 deg (auto took an axis 87 deg off); the same with its inner face 6 mm in and
	 * its break faces, tilted 70 deg; a 60 deg x 30 mm rim sherd of a bowl 160 mm across, both
	 * faces, its lower break rough (1.5 mm): all within 0.5 deg and 0.5 mm. The bowl's profile
	 * alone leaves the axis in a valley (a bowl's rim is near a sphere's piece: it was refused
	 * with an sd of 4.2 deg, 5 deg off); its level lip holds the direction. */
	cloud::SherdSpec outer = jarSherd(2);
	cloud::SherdSpec both = jarSherd(3);
	both.thicknessMm = 6;
	both.tiltDeg = 70;
	cloud::SherdSpec rim = bowlRimSherd(4);
	rim.bottomRoughnessMm = 1.5;
	int k = 0;
	for (const auto &spec : {outer, both, rim}) {
		const cloud::SyntheticSherd s = cloud::makeSherd(spec);
		const SherdAxisResult r = estimateSherdAxis(s.cloud.points, {});
		ASSERT_TRUE(r.status.ok()) << r.status.message();
		const AxisError e = axisError(r.point, r.direction, s, centroidOf(s.cloud));
		std::printf("sherd %.0f deg x %.0f mm, thickness %.0f: axis %.3f deg, %.3f mm off "
			    "(sd %.3f deg, %.3f mm), "
			    "arc %.0f deg, line complex %.2f deg from the refined axis, %d level end(s)\n",
		    spec.arcDeg, spec.z1Mm - spec.z0Mm, spec.thicknessMm, e.deg, e.mm, r.sdDeg,
		    r.sdMm, r.arcDeg, r.initialErrorDeg, r.levelEnds);
		EXPECT_LT(e.deg, 0.5);
		EXPECT_LT(e.mm, 0.5);
		EXPECT_LE(e.deg, 2.0 * r.sdDeg);
		EXPECT_LE(e.mm, 2.0 * r.sdMm);
		EXPECT_NEAR(r.arcDeg, spec.arcDeg, 4.0);
		EXPECT_GT(r.direction.dot(s.axisDirection),
		    0.0); // +Z of the input and of the vessel agree here
		/* The lip held the bowl's direction, and only its: the rough break is not level. */
		EXPECT_EQ(r.levelEnds, k++ == 2 ? 1 : 0);
		/* Smooth profiles: their 6 spans predict each face across the arc as well as more
		 * do (cross-validated), and are kept. */
		EXPECT_EQ(r.profileSpans[0], 6);
		EXPECT_EQ(r.profileSpans[1], 6);
	}
}

TEST(SherdAxis, ARoughBowlSherdWithoutItsRimIsRefusedOrItsSdCoversItsError)
{
	/* The bowl's sherd with both edges broken (rough by 1.5 mm): no level end holds it, and
	 * the profile's valley is as long as ever: refused, or an sd that covers the error. Four
	 * seeds. */
	int refused = 0;
	for (unsigned seed = 0; seed < 4; seed++) {
		cloud::SherdSpec spec = bowlRimSherd(40 + seed);
		spec.topRoughnessMm = 1.5;
		spec.bottomRoughnessMm = 1.5;
		spec.z1Mm = 58;
		const cloud::SyntheticSherd s = cloud::makeSherd(spec);
		const SherdAxisResult r = estimateSherdAxis(s.cloud.points, {});
		EXPECT_EQ(r.levelEnds, 0);
		if (!r.status.ok()) {
			std::printf("rough bowl sherd %u: %s\n", seed, r.status.message().c_str());
			EXPECT_EQ(r.status.code(), StatusCode::NotRotational);
			EXPECT_NE(r.status.message().find("--axis"), std::string::npos);
			refused++;
			continue;
		}
		const AxisError e = axisError(r.point, r.direction, s, centroidOf(s.cloud));
		std::printf("rough bowl sherd %u: %.3f deg (sd %.3f), %.3f mm (sd %.3f)\n", seed, e.deg,
		    r.sdDeg, e.mm, r.sdMm);
		EXPECT_LE(e.deg, 2.0 * r.sdDeg);
		EXPECT_LE(e.mm, 2.0 * r.sdMm);
	}
	std::printf("rough bowl sherds: %d of 4 refused\n", refused);
}

/* A 60 x 60 mm sherd of a jar 180 mm across, both faces 8 mm apart, in a pose and noise of its
 * seed (tilts 10 to 60 deg, noise 0.02 to 0.04 mm), with or without a decoration (0.3 mm). */
cloud::SyntheticSherd squareSherd(unsigned seed, bool decorated)
{
	cloud::SherdSpec spec = jarSherd(100 + seed);
	spec.arcDeg = 60.0 / (70.0 + 20.0 * std::sin(0.45 * M_PI)) * 180.0 / M_PI; // 60 mm of arc
	spec.thicknessMm = 8;
	spec.z0Mm = 60;
	spec.z1Mm = 120;
	spec.tiltDeg = 10.0 + 5.5 * seed;
	spec.yawDeg = 31.0 * seed;
	spec.noiseMm = 0.02 + 0.01 * (seed % 3);
	if (decorated)
		spec.relief = [](double th, double z) {
			return 0.3 * std::sin(th * 30.0) * std::cos(z / 5.0);
		};
	return cloud::makeSherd(spec);
}

TEST(SherdAxis, ASixtyMillimetreSherdWithinHalfADegreeAndItsErrorWithinTwoSds)
{
	/* The plain sherd in ten poses: within 1 deg and 0.5 mm in all, within the issue's 0.5 deg
	 * in at least eight; the sd covers the error (within two of it) in nine of ten seeds, plain
	 * or decorated (a decoration leaves the axis less certain: the sd grows with it, or the
	 * axis is refused). */
	int covered[2] = {0, 0}, withinTarget = 0;
	for (int decorated = 0; decorated < 2; decorated++)
		for (unsigned seed = 0; seed < 10; seed++) {
			const cloud::SyntheticSherd s = squareSherd(seed, decorated);
			const SherdAxisResult r = estimateSherdAxis(s.cloud.points, {});
			if (decorated && !r.status.ok()) {
				/* Refusing is an answer too ("not determined", naming --axis). */
				EXPECT_NE(r.status.message().find("--axis"), std::string::npos);
				std::printf(
				    "decorated seed %u: %s\n", seed, r.status.message().c_str());
				covered[1]++;
				continue;
			}
			ASSERT_TRUE(r.status.ok()) << r.status.message();
			const AxisError e = axisError(r.point, r.direction, s, centroidOf(s.cloud));
			std::printf("%s seed %u: %.3f deg (sd %.3f), %.3f mm (sd %.3f)\n",
			    decorated ? "decorated" : "plain", seed, e.deg, r.sdDeg, e.mm, r.sdMm);
			covered[decorated] += e.deg <= 2.0 * r.sdDeg && e.mm <= 2.0 * r.sdMm;
			if (!decorated) {
				withinTarget += e.deg <= 0.5 && e.mm <= 0.5;
				EXPECT_LT(e.deg, 1.0);
				EXPECT_LT(e.mm, 0.5);
			}
		}
	std::printf("plain: %d of 10 within the issue's 0.5 deg and 0.5 mm\n", withinTarget);
	EXPECT_GE(withinTarget, 8);
	EXPECT_GE(covered[0], 9);
	EXPECT_GE(covered[1], 9);
}

TEST(SherdAxis, AFlatFragmentOfALargeJarIsRefusedOrItsSdCoversItsError)
{
	/* 40 x 40 mm of a storage jar 700 mm across, nearly straight-walled: little curvature to go
	 * by. */
	int refused = 0, covered = 0;
	for (unsigned seed = 0; seed < 4; seed++) {
		cloud::SherdSpec spec = jarSherd(200 + seed);
		spec.radius = [](double z) { return 350.0 + 0.05 * z; };
		spec.z0Mm = 100;
		spec.z1Mm = 140;
		spec.arcDeg = 40.0 / 350.0 * 180.0 / M_PI;
		spec.thicknessMm = 10;
		spec.points = 30000;
		spec.noiseMm = 0.05;
		const cloud::SyntheticSherd s = cloud::makeSherd(spec);
		const SherdAxisResult r = estimateSherdAxis(s.cloud.points, {});
		if (!r.status.ok()) {
			std::printf("flat seed %u: %s\n", seed, r.status.message().c_str());
			EXPECT_NE(r.status.message().find("--axis"), std::string::npos)
			    << r.status.message();
			EXPECT_EQ(r.status.code(), StatusCode::NotRotational);
			refused++;
			continue;
		}
		const AxisError e = axisError(r.point, r.direction, s, centroidOf(s.cloud));
		std::printf("flat seed %u: %.2f deg (sd %.2f), %.2f mm (sd %.2f)\n", seed, e.deg,
		    r.sdDeg, e.mm, r.sdMm);
		covered += e.deg <= 2.0 * r.sdDeg && e.mm <= 2.0 * r.sdMm;
	}
	std::printf("flat fragments: %d of 4 refused, %d accepted with an sd covering the error\n",
	    refused, covered);
	EXPECT_EQ(refused + covered, 4);
}

TEST(SherdAxis, BadInputIsReported)
{
	std::vector<Eigen::Vector3f> pts(50, Eigen::Vector3f::Zero());
	EXPECT_EQ(estimateSherdAxis(pts, std::vector<Eigen::Vector3f>(3)).status.code(),
	    StatusCode::InvalidArgument);
	EXPECT_EQ(estimateSherdAxis(pts, {}).status.code(), StatusCode::TooFewPoints);
	/* A flat disc: refused, naming the option that gives an axis. */
	std::vector<Eigen::Vector3f> disc, up;
	for (int i = 0; i < 2000; i++) {
		const double a = i * 2.39996, r = 30.0 * std::sqrt((i + 0.5) / 2000.0);
		disc.emplace_back(r * std::cos(a), r * std::sin(a), 0.0f);
		up.emplace_back(0.0f, 0.0f, 1.0f);
	}
	const SherdAxisResult r = estimateSherdAxis(disc, up);
	EXPECT_EQ(r.status.code(), StatusCode::NotRotational);
	EXPECT_NE(r.status.message().find("--axis"), std::string::npos);
}

/* An axis found before (the station's scan finds a sherd's to tell it from a whole vessel) is
 * taken as it is by estimateAxis and by the unfolding: not searched for again. The found axis is
 * moved (0.4 deg, 0.3 mm) and given its own sds, so that a second search would show. */
TEST(SherdAxis, AnAxisFoundBeforeIsTakenAsItIsByTheUnfolding)
{
	cloud::SherdSpec spec = jarSherd(5);
	spec.points = 20000;
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	AxisOptions ao;
	const AxisResult found = estimateAxis(s.cloud.points, ao, s.cloud.normals);
	ASSERT_TRUE(found.status.ok()) << found.status.message();
	ASSERT_TRUE(found.fragment);
	AxisResult moved = found;
	const Eigen::Vector3d side = found.direction.unitOrthogonal();
	moved.direction = Eigen::AngleAxisd(0.4 * M_PI / 180.0, side) * found.direction;
	moved.origin = found.origin + 0.3 * side;
	moved.sdDeg = 0.777;
	moved.sdMm = 0.555;
	ao.found = moved;
	const AxisResult again = estimateAxis(s.cloud.points, ao, s.cloud.normals);
	ASSERT_TRUE(again.status.ok());
	EXPECT_EQ(again.direction, moved.direction);
	EXPECT_EQ(again.origin, moved.origin);
	EXPECT_EQ(again.sdDeg, 0.777);
	UnfoldOptions o;
	o.axis = ao;
	const UnfoldResult r = unfoldCloud(s.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	/* Turned over or not (which way up is the unfolding's), the same line. */
	const double along = std::abs(r.axis.direction.normalized().dot(moved.direction.normalized()));
	EXPECT_NEAR(along, 1.0, 1e-12);
	const Eigen::Vector3d w = r.axis.origin - moved.origin;
	EXPECT_LT((w - w.dot(moved.direction) * moved.direction).norm(), 1e-9);
	EXPECT_EQ(r.axis.sdDeg, 0.777);
	EXPECT_EQ(r.axis.sdMm, 0.555);
}
