/* Issue 19's targets measured on sherds the code has not been tuned on: profiles no other test
 * uses (a carinated bowl, a necked jar, a dish, storage jars 600 and 800 mm across), new seeds,
 * poses, offsets, noise levels, arcs of 30 to 150 deg, heights of 20 to 80 mm, walls 4 to 12 mm,
 * with and without normals. Every figure against the exact truth of cloud/synthetic_sherd.h, with
 * the comparisons the other sherd tests use (tests/support/sherd_truth.h). */
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/unfold/sherd_axis.h"
#include "relicscan/unfold/sherd_record.h"
#include "relicscan/unfold/unfold.h"
#include "relicscan/unfold/unfold_outputs.h"
#include "sherd_cases.h"
#include "sherd_truth.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace
{

using relicscan::test::AxisError;
using relicscan::test::axisError;
using relicscan::test::centroidOf;
using relicscan::test::cutSherd;
using relicscan::test::distanceToPolyline;
using relicscan::test::scoreSherd;
using relicscan::test::SherdScores;
using relicscan::test::svgPath;
using relicscan::test::trueAxis;
using relicscan::test::TrueSection;
using relicscan::test::trueSection;
using relicscan::test::Vessel;

double softplus(double x)
{
	return x > 30.0 ? x : std::log1p(std::exp(x));
}

/* A carinated bowl: a conical lower body flaring at 45 deg up to the carination at z = 40 (a bend
 * a few mm round), then a wall nearly upright (5.7 deg out) to the rim at z = 60, 144 mm
 * across. */
double carinatedBowlRadius(double z)
{
	return 30.0 + z - 1.8 * softplus((z - 40.0) / 2.0);
}

/* A necked jar: a globular body 180 mm across at z = 60, the shoulder narrowing to a neck of
 * about 102 mm at z = 150 and a rim flaring out to 110 mm across at z = 175. */
double neckedJarRadius(double z)
{
	const double flare = std::max(0.0, z - 140.0);
	return 50.0 + 40.0 * std::exp(-std::pow((z - 60.0) / 45.0, 2)) + 0.004 * flare * flare;
}

/* A dish: its floor rising into a wall that leans out, 251 mm across at its rim (z = 24). */
double dishRadius(double z)
{
	return 40.0 + 90.0 * (1.0 - std::exp(-z / 8.0));
}

/* Storage jars 800 and 600 mm across, their walls barely curved. */
double storageJar800Radius(double z)
{
	return 400.0 - 0.0005 * (z - 300.0) * (z - 300.0);
}
double storageJar600Radius(double z)
{
	return 300.0 - 0.001 * (z - 200.0) * (z - 200.0);
}

/* Decoration no other test has: two incised lines, a cordon above them and a row of stamped rings
 * (3 mm across) at zStamps, every 10 deg. */
double incisedAndStamped(double th, double z, double zLine, double zStamps, double radius)
{
	double v = -0.5 * std::exp(-std::pow((z - zLine) / 1.0, 2))
	    - 0.5 * std::exp(-std::pow((z - zLine - 5.0) / 1.0, 2))
	    + 0.6 * std::exp(-std::pow((z - zLine + 9.0) / 1.5, 2));
	for (int k = -7; k <= 7; k++) {
		const double dx = (th - k * 10.0 * M_PI / 180.0) * radius, dz = z - zStamps;
		const double rho = std::hypot(dx, dz);
		v += 0.5 * std::exp(-std::pow((rho - 3.0) / 0.8, 2));
	}
	return v;
}

/* A broader decoration: a wavy cordon (4 mm wide) and a row of finger-tip impressions (5 mm across)
 * every 12 deg. */
double cordonAndFingertips(double th, double z, double zCordon, double zTips, double radius)
{
	double v = 0.6 * std::exp(-std::pow((z - zCordon - 3.0 * std::sin(6.0 * th)) / 2.0, 2));
	for (int k = -7; k <= 7; k++) {
		const double dx = (th - k * 12.0 * M_PI / 180.0) * radius, dz = z - zTips;
		v -= 0.5 * std::exp(-(dx * dx + dz * dz) / (2.5 * 2.5));
	}
	return v;
}

/* The spec of a held-out sherd: the shared sherd's fields, the profile's and a pose of its own. */
struct Pose {
	double tiltDeg, yawDeg;
	Eigen::Vector3d offsetMm;
	double noiseMm;
};

cloud::SherdSpec heldoutSpec(std::function<double(double)> radius, double z0, double z1,
    double arcDeg, double thicknessMm, unsigned seed, const Pose &pose)
{
	cloud::SherdSpec spec = relicscan::test::jarWallSherd(seed);
	spec.radius = std::move(radius);
	spec.z0Mm = z0;
	spec.z1Mm = z1;
	spec.arcDeg = arcDeg;
	spec.thicknessMm = thicknessMm;
	spec.tiltDeg = pose.tiltDeg;
	spec.yawDeg = pose.yawDeg;
	spec.offsetMm = pose.offsetMm;
	spec.noiseMm = pose.noiseMm;
	return spec;
}

/* The pose of seed k of a sweep: tilts 5 to 85 deg, every yaw, offsets up to 60 mm, noise 0.01 to
 * 0.05 mm. */
Pose sweepPose(unsigned k)
{
	return {5.0 + 8.7 * k, 47.0 + 71.0 * k,
	    Eigen::Vector3d(-30.0 + 7.0 * k, 25.0 - 11.0 * (k % 4), 60.0 - 13.0 * k),
	    0.01 + 0.01 * (k % 5)};
}

/* The arc (deg) that spans widthMm at radius r. */
double arcFor(double widthMm, double radiusMm)
{
	return widthMm / radiusMm * 180.0 / M_PI;
}

UnfoldOptions givenAxis(const cloud::SyntheticSherd &s)
{
	UnfoldOptions o;
	o.axis.mode = AxisMode::Given;
	o.axis.point = s.axisPoint;
	o.axis.direction = s.axisDirection;
	return o;
}

/* A rim sherd: its lower edge broken along a line wandering 5 to 11 mm above z0. */
void breakBelow(cloud::SyntheticSherd &s, double z0, unsigned seed)
{
	cutSherd(s, [&](double th, double z) {
		return z < z0 + 8.0 + 2.0 * std::sin(7.0 * th + seed) + 1.0 * std::cos(23.0 * th);
	});
}

/* Ten seeds of 60 x 60 mm sherds of a profile, each in its own pose, thickness (4 to 12 mm; one of
 * them the outer face alone), noise, with or without normals: the axis from the shape against the
 * truth. */
struct SweepResult {
	int within = 0, covered = 0, refused = 0;
};

SweepResult axisSweep(const char *name, const std::function<double(double)> &radius, double z0,
    double z1, double rMid, unsigned seed0)
{
	SweepResult out;
	for (unsigned k = 0; k < 10; k++) {
		cloud::SherdSpec spec = heldoutSpec(radius, z0, z1, arcFor(60.0, rMid),
		    4.0 + 8.0 * k / 9.0, seed0 + 17 * k, sweepPose(k));
		spec.points = 50000;
		spec.normals = k % 2 == 0;
		if (k == 3)
			spec.thicknessMm = 0.0;
		const cloud::SyntheticSherd s = cloud::makeSherd(spec);
		const SherdAxisResult r = estimateSherdAxis(s.cloud.points,
		    spec.normals ? s.cloud.normals : std::vector<Eigen::Vector3f> {});
		if (!r.status.ok()) {
			std::printf(
			    "%s seed %u: refused: %s\n", name, k, r.status.message().c_str());
			out.refused++;
			continue;
		}
		const AxisError e = axisError(r.point, r.direction, s, centroidOf(s.cloud));
		std::printf(
		    "%s seed %u (tilt %.0f, %.1f mm thick, noise %.2f, normals %d): %.3f deg "
		    "(sd %.3f), %.3f mm (sd %.3f), profile spans %d, %d\n",
		    name, k, spec.tiltDeg, spec.thicknessMm, spec.noiseMm, spec.normals, e.deg,
		    r.sdDeg, e.mm, r.sdMm, r.profileSpans[0], r.profileSpans[1]);
		out.within += e.deg <= 0.5 && e.mm <= 0.5;
		out.covered += e.deg <= 2.0 * r.sdDeg && e.mm <= 2.0 * r.sdMm;
	}
	std::printf("%s: %d of 10 within 0.5 deg and 0.5 mm, %d of 10 within two sds, %d refused\n",
	    name, out.within, out.covered, out.refused);
	return out;
}

} // namespace

/* 60 x 60 mm sherds of the necked jar's shoulder (its curvature changing sign across it): the axis
 * within 0.5 deg and 0.5 mm in all ten seeds, its error within two of its reported sd in at least
 * nine. */
TEST(HeldoutSherd, NeckedJarSixtyMillimetreSherdsAxisWithinHalfADegreeAndTwoSds)
{
	const SweepResult r = axisSweep(
	    "necked jar shoulder", neckedJarRadius, 80.0, 140.0, neckedJarRadius(110.0), 900);
	EXPECT_EQ(r.within, 10);
	EXPECT_GE(r.covered, 9);
}

/* The same on the carinated bowl, 60 x 60 mm from near its foot across the carination to its rim.
 * Its bend is sharper than the profile's 6 spans follow (on main all 10 seeds were refused, sd 4.0
 * to 9.5 deg: the misfit along the bend, 0.13 to 0.25 mm against 0.01 to 0.05 mm of noise, pulled
 * the axis off); cross-validated across the arc, the exterior's profile takes 21 to 72 spans and
 * the interior's (its bend sharper, a thickness in) 32 to 72: all 10 within 0.5 deg and 0.5 mm
 * (0.002 to 0.282 deg, 0.002 to 0.153 mm; sd 0.021 to 0.536 deg), all 10 within two sds. */
TEST(HeldoutSherd, CarinatedBowlSixtyMillimetreSherdsAxisWithinHalfADegreeAndTwoSds)
{
	const SweepResult r = axisSweep(
	    "carinated bowl", carinatedBowlRadius, 2.0, 60.0, carinatedBowlRadius(31.0), 900);
	EXPECT_EQ(r.within, 10);
	EXPECT_GE(r.covered, 9);
}

/* Flat fragments of storage jars: 60 x 60 mm of one 800 mm across and 120 x 80 mm of one 600 mm
 * across, walls 10 and 12 mm: refused (naming --axis) or accepted with an sd covering the error. */
TEST(HeldoutSherd, FlatFragmentsOfStorageJarsAreRefusedOrTheirSdCoversTheirError)
{
	int refused = 0, covered = 0, n = 0;
	for (unsigned k = 0; k < 6; k++) {
		const bool big = k < 3;
		cloud::SherdSpec spec = big
		    ? heldoutSpec(storageJar800Radius, 270.0, 330.0, arcFor(60.0, 400.0), 12.0,
			700 + k, sweepPose(k + 3))
		    : heldoutSpec(storageJar600Radius, 160.0, 240.0, arcFor(120.0, 300.0), 10.0,
			710 + k, sweepPose(k + 3));
		spec.points = 40000;
		spec.noiseMm = 0.03 + 0.01 * k;
		spec.normals = k % 2 == 1;
		const cloud::SyntheticSherd s = cloud::makeSherd(spec);
		const SherdAxisResult r = estimateSherdAxis(s.cloud.points,
		    spec.normals ? s.cloud.normals : std::vector<Eigen::Vector3f> {});
		n++;
		if (!r.status.ok()) {
			std::printf("storage jar %s seed %u: refused: %s\n", big ? "800" : "600", k,
			    r.status.message().c_str());
			EXPECT_EQ(r.status.code(), StatusCode::NotRotational);
			EXPECT_NE(r.status.message().find("--axis"), std::string::npos);
			refused++;
			continue;
		}
		const AxisError e = axisError(r.point, r.direction, s, centroidOf(s.cloud));
		std::printf("storage jar %s seed %u: %.2f deg (sd %.2f), %.2f mm (sd %.2f)\n",
		    big ? "800" : "600", k, e.deg, r.sdDeg, e.mm, r.sdMm);
		const bool ok = e.deg <= 2.0 * r.sdDeg && e.mm <= 2.0 * r.sdMm;
		EXPECT_TRUE(ok) << "storage jar seed " << k;
		covered += ok;
	}
	std::printf("storage jars: %d of %d refused, %d accepted with an sd covering the error\n",
	    refused, n, covered);
	EXPECT_EQ(refused + covered, n);

	/* Through the unfolding, the axis from the shape: refused with exit 3, one line naming
	 * --axis, nothing written; or accepted with an sd covering the error. */
	cloud::SherdSpec spec = heldoutSpec(
	    storageJar800Radius, 270.0, 330.0, arcFor(60.0, 400.0), 12.0, 733, sweepPose(2));
	spec.normals = false;
	spec.points = 40000;
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	UnfoldOptions o;
	o.axis.mode = AxisMode::Auto;
	const UnfoldResult r = unfoldCloud(s.cloud, o);
	if (r.status.ok()) {
		const AxisError e
		    = axisError(r.axis.origin, r.axis.direction, s, centroidOf(s.cloud));
		std::printf(
		    "storage jar through the unfolding: accepted, %.2f deg (sd %.2f), %.2f mm "
		    "(sd %.2f)\n",
		    e.deg, r.axis.sdDeg, e.mm, r.axis.sdMm);
		EXPECT_LE(e.deg, 2.0 * r.axis.sdDeg);
		EXPECT_LE(e.mm, 2.0 * r.axis.sdMm);
		return;
	}
	std::printf("storage jar through the unfolding: %s\n", r.status.message().c_str());
	EXPECT_EQ(r.status.exitCode(), 3);
	EXPECT_NE(r.status.message().find("--axis"), std::string::npos);
	EXPECT_EQ(r.status.message().find('\n'), std::string::npos);
	relicscan::test::TempDir tmp;
	EXPECT_FALSE(unfoldToFolder(s.cloud, {}, o, tmp.path() / "out").ok());
	EXPECT_FALSE(std::filesystem::exists(tmp.path() / "out"));
}

namespace
{

struct RimCase {
	Vessel v;
	unsigned seed;
	Pose pose;
	bool normals;
};

/* 60 deg rim sherds of the carinated bowl (30 mm high), the necked jar (45 mm, its flaring rim
 * and neck) and the dish (12 mm: its leaning wall), and a 30 deg x 20 mm one of the jar. */
/* The vessel's part of a rim sherd whose lower break (breakBelow) leaves it heightMm high (+- 3
 * mm). */
Vessel rimPart(const char *name, std::function<double(double)> radius, double zRim, double heightMm,
    double arcDeg, double thicknessMm)
{
	return {name, std::move(radius), zRim - heightMm - 8.0, zRim, arcDeg, thicknessMm};
}

/* 60 deg rim sherds of the carinated bowl (30 mm high, its carination in it), the necked jar
 * (45 mm: its flaring rim and neck) and the dish (16 mm: its wall leaning out), and a 30 deg x 20
 * mm one of the jar. */
std::vector<RimCase> rimCases()
{
	return {
	    {rimPart("carinated bowl rim", carinatedBowlRadius, 60.0, 30.0, 60.0, 5.0), 501,
		{62.0, -75.0, {14.0, -9.0, 31.0}, 0.02}, false},
	    {rimPart("necked jar rim", neckedJarRadius, 175.0, 45.0, 60.0, 7.0), 502,
		{18.0, 140.0, {-40.0, 12.0, -25.0}, 0.03}, true},
	    {rimPart("dish rim", dishRadius, 24.0, 16.0, 60.0, 8.0), 503,
		{48.0, 200.0, {3.0, 44.0, 10.0}, 0.02}, false},
	    {rimPart("small necked jar rim", neckedJarRadius, 175.0, 20.0, 30.0, 4.5), 504,
		{80.0, 15.0, {-7.0, -7.0, 7.0}, 0.01}, true},
	};
}

cloud::SyntheticSherd makeRimSherd(const RimCase &c)
{
	cloud::SherdSpec spec
	    = heldoutSpec(c.v.radius, c.v.z0, c.v.z1, c.v.arcDeg, c.v.thicknessMm, c.seed, c.pose);
	spec.normals = c.normals;
	spec.points = 60000;
	cloud::SyntheticSherd s = cloud::makeSherd(spec);
	breakBelow(s, c.v.z0, c.seed);
	return s;
}

} // namespace

/* The rim's diameter within 1 % and its EVE, the true axis given. */
TEST(HeldoutSherd, RimDiameterWithinOnePercentWithTheTrueAxis)
{
	for (const RimCase &c : rimCases()) {
		SCOPED_TRACE(c.v.name);
		const cloud::SyntheticSherd s = makeRimSherd(c);
		const SherdRecord rec = recordSherd(s.cloud, trueAxis(s));
		ASSERT_TRUE(rec.status.ok()) << rec.status.message();
		const double truth = 2.0 * c.v.radius(c.v.z1);
		std::printf(
		    "%s (true axis): rim %s, diameter %.2f mm (truth %.2f, %.2f %%), EVE %.4f "
		    "(truth %.4f), thickness %.2f (truth %.1f)\n",
		    c.v.name, rec.rim ? "found" : "NOT found", rec.rimDiameterMm, truth,
		    100.0 * (rec.rimDiameterMm - truth) / truth, rec.rimEve, c.v.arcDeg / 360.0,
		    rec.thicknessMedianMm, c.v.thicknessMm);
		ASSERT_TRUE(rec.rim);
		EXPECT_LT(std::abs(rec.rimDiameterMm - truth) / truth, 0.01);
		EXPECT_NEAR(rec.rimEve, c.v.arcDeg / 360.0, 0.005);
	}
}

namespace
{

/* A rim sherd unfolded as a new user does, the axis from its shape: the rim's diameter in
 * metadata.json within 1 %. */
void rimWithTheAxisFromTheShape(const RimCase &c)
{
	SCOPED_TRACE(c.v.name);
	const cloud::SyntheticSherd s = makeRimSherd(c);
	UnfoldOptions o;
	o.axis.mode = AxisMode::Auto;
	relicscan::test::TempDir tmp;
	StagedDir staged;
	ASSERT_TRUE(staged.open(tmp.path() / "out").ok());
	nlohmann::json meta;
	const Status st = unfoldToFolder(s.cloud, {}, o, staged.path(), &meta);
	if (!st.ok()) {
		std::printf(
		    "%s (axis from the shape): refused: %s\n", c.v.name, st.message().c_str());
		ADD_FAILURE() << st.message();
		return;
	}
	const double truth = 2.0 * c.v.radius(c.v.z1);
	ASSERT_TRUE(meta.contains("sherd") && meta["sherd"].contains("rim_diameter_mm"))
	    << meta.dump();
	const double d = meta["sherd"]["rim_diameter_mm"], sd = meta["sherd"]["rim_diameter_sd_mm"],
		     eve = meta["sherd"]["rim_eve"];
	std::printf("%s (axis from the shape): rim diameter %.2f mm +- %.2f (truth %.2f, %.2f %%), "
		    "EVE %.4f (truth %.4f), axis sd %.3f deg %.3f mm\n",
	    c.v.name, d, sd, truth, 100.0 * (d - truth) / truth, eve, c.v.arcDeg / 360.0,
	    meta["axis"].value("sd_deg", 0.0), meta["axis"].value("sd_mm", 0.0));
	EXPECT_LT(std::abs(d - truth) / truth, 0.01);
	EXPECT_NEAR(eve, c.v.arcDeg / 360.0, 0.005);
}

} // namespace

/* The carinated bowl's and the necked jar's 60 deg rim sherds, and the necked jar's 30 deg x 20
 * mm one (its unfolding failed at the prime meridian, 5 profile samples, before the outline's
 * bins spanned the fragment's own angles). */
TEST(HeldoutSherd, RimDiameterWithinOnePercentWithTheAxisFromTheShape)
{
	const std::vector<RimCase> cases = rimCases();
	rimWithTheAxisFromTheShape(cases[0]);
	rimWithTheAxisFromTheShape(cases[1]);
	rimWithTheAxisFromTheShape(cases[3]);
}

/* The dish's 60 deg rim sherd. Not the profile's flexibility: its cross-validated loss is the
 * same for 6 to 72 spans (0.078 mm^2 about the pick, 0.0018 about the true axis). None of the line
 * complex's 6 candidates lies in the true axis' valley (their radii 30 to 250 mm, the truth's
 * about 110); a start from its lip's arc (the plane and circle through the largest coplanar group
 * of points off the faces: 7.5 deg off) reaches that valley (scatter 0.060 mm), but there, as
 * from the true axis itself, the fit settles where the rim is 4.8 % too small (238.9 mm, sd 3.8
 * mm; axis sd 0.52 deg, 1.9 mm) with a scatter 3 times the 0.02 mm noise: something besides the
 * profile's shape is misfit (the faces near the nearly level foot of the sherd?). */
TEST(HeldoutSherd, DishRimIsRefusedFromItsShapeNamingTheAxisOptionAndWithinOnePercentWithIt)
{
	/* Its shape leaves the axis undetermined (sd 14 deg, 16.5 mm): the rule for such a
	 * fragment is one line that names the axis and --axis, never a silent wrong one. Given the
	 * axis, as that line asks, the rim is within 1 % (RimDiameterWithinOnePercentWithTheTrueAxis
	 * checks the record; here through the whole unfolding and metadata.json). */
	const RimCase c = rimCases()[2];
	const cloud::SyntheticSherd s = makeRimSherd(c);
	UnfoldOptions o;
	o.axis.mode = AxisMode::Auto;
	const UnfoldResult r = unfoldCloud(s.cloud, o);
	if (r.status.ok()) {
		/* Accepted: then the rim must be right. */
		std::printf("dish rim (axis from the shape): accepted\n");
		rimWithTheAxisFromTheShape(c);
	} else {
		std::printf("dish rim (axis from the shape): refused: %s\n", r.status.message().c_str());
		EXPECT_NE(r.status.message().find("axis is not determined"), std::string::npos);
		EXPECT_NE(r.status.message().find("--axis"), std::string::npos);
	}
	UnfoldOptions given = givenAxis(s);
	relicscan::test::TempDir tmp;
	StagedDir staged;
	ASSERT_TRUE(staged.open(tmp.path() / "out").ok());
	nlohmann::json meta;
	const Status st = unfoldToFolder(s.cloud, {}, given, staged.path(), &meta);
	ASSERT_TRUE(st.ok()) << st.message();
	ASSERT_TRUE(meta.contains("sherd") && meta["sherd"].contains("rim_diameter_mm")) << meta.dump();
	const double truth = 2.0 * c.v.radius(c.v.z1), d = meta["sherd"]["rim_diameter_mm"];
	std::printf("dish rim (axis given): rim diameter %.2f mm (truth %.2f, %.2f %%), EVE %.4f\n", d,
	    truth, 100.0 * (d - truth) / truth, meta["sherd"]["rim_eve"].get<double>());
	EXPECT_LT(std::abs(d - truth) / truth, 0.01);
	EXPECT_NEAR(meta["sherd"]["rim_eve"].get<double>(), c.v.arcDeg / 360.0, 0.005);
}

namespace
{

struct DevelopmentCase {
	const char *name;
	cloud::SherdSpec spec;
	bool autoAxis;
};

/* 100 deg x 50 mm of the necked jar's shoulder, 9 mm thick, no normals. */
cloud::SherdSpec neckedJarShoulder(std::function<double(double, double)> relief)
{
	cloud::SherdSpec s = heldoutSpec(neckedJarRadius, 85.0, 135.0, 100.0, 9.0, 601,
	    {57.0, -120.0, {22.0, -31.0, 14.0}, 0.03});
	s.thetaMidDeg = 140.0;
	s.relief = [relief](double th, double z) { return relief(th - 140.0 * M_PI / 180.0, z); };
	s.points = 100000;
	s.normals = false;
	return s;
}

/* 150 deg x 40 mm of the carinated bowl across its carination, 5 mm thick, normals given. */
cloud::SherdSpec carinatedBowlBand(std::function<double(double, double)> relief)
{
	cloud::SherdSpec s = heldoutSpec(carinatedBowlRadius, 18.0, 58.0, 150.0, 5.0, 602,
	    {8.0, 33.0, {-5.0, 50.0, -12.0}, 0.02});
	s.thetaMidDeg = -60.0;
	s.relief = [relief](double th, double z) { return relief(th + 60.0 * M_PI / 180.0, z); };
	s.points = 100000;
	return s;
}

/* The exterior's development within 0.1 mm RMS and its relief correlating at least 0.95 with the
 * truth, at most 2 % interior or break points in it, at least 90 % of the inner face in
 * interior_developed.ply. */
void developBothFaces(const DevelopmentCase &c)
{
	SCOPED_TRACE(c.name);
	const cloud::SyntheticSherd s = cloud::makeSherd(c.spec);
	UnfoldOptions o = givenAxis(s);
	if (c.autoAxis)
		o.axis.mode = AxisMode::Auto;
	const UnfoldResult r = unfoldCloud(s.cloud, o);
	if (!r.status.ok()) {
		std::printf("%s: refused: %s\n", c.name, r.status.message().c_str());
		ADD_FAILURE() << r.status.message();
		return;
	}
	const SherdScores sc = scoreSherd(s, c.spec, r);
	/* The noise caps the relief's correlation at sd / hypot(sd, noise): the cases keep it above
	 * 0.97, so that the figure is the unfolding's. */
	double sum = 0.0, sum2 = 0.0;
	for (size_t i = 0; i < s.face.size(); i++)
		if (s.face[i] == 0) {
			sum += s.relief[i];
			sum2 += s.relief[i] * s.relief[i];
		}
	const double mean = sum / s.counts[0],
		     sdRelief = std::sqrt(sum2 / s.counts[0] - mean * mean),
		     ceiling = sdRelief / std::hypot(sdRelief, c.spec.noiseMm);
	EXPECT_GT(ceiling, 0.97);
	/* interior_developed.ply: its vertices' indices into the cloud, the inner face's. */
	relicscan::test::TempDir tmp;
	ASSERT_TRUE(writeUnfoldOutputs(tmp.path(), s.cloud, o, r, {}, {}, nullptr).ok());
	const std::vector<uint32_t> index
	    = relicscan::test::plyUintColumn(tmp.path() / "interior_developed.ply", "index");
	size_t inner = 0, other = 0;
	for (uint32_t i : index)
		(i < s.face.size() && s.face[i] == 1 ? inner : other)++;
	const double innerShare = double(inner) / std::max<size_t>(1, s.counts[1]);
	std::printf(
	    "%s: exterior xy rms %.4f mm, relief corr %.4f (relief sd %.3f mm, the noise's "
	    "ceiling %.4f), foreign %.2f %%, interior_developed.ply %.1f %% of the inner "
	    "face (+%zu other points), interior xy rms %.4f mm, faces %zu %zu %zu (truth %zu "
	    "%zu %zu)\n",
	    c.name, sc.exteriorRms, sc.reliefCorr, sdRelief, ceiling, 100 * sc.foreignShare,
	    100 * innerShare, other, sc.interiorRms, r.exteriorPoints, r.interiorPoints,
	    r.breakPoints, s.counts[0], s.counts[1], s.counts[2]);
	EXPECT_LT(sc.exteriorRms, 0.1);
	EXPECT_GT(sc.reliefCorr, 0.95);
	EXPECT_LT(sc.foreignShare, 0.02);
	EXPECT_GT(innerShare, 0.9);
}

} // namespace

/* The necked jar's shoulder and the carinated bowl's band with a wavy cordon and finger-tip
 * impressions, 80 x 80 mm of the 600 mm storage jar (its axis given, as its refusal asks), and
 * 60 x 60 mm of the necked jar, incised and stamped, with the axis from its shape. */
TEST(HeldoutSherd, BothFacesDevelopWithinTheTargets)
{
	std::vector<DevelopmentCase> cases;
	cases.push_back({"necked jar shoulder, cordon", neckedJarShoulder([](double th, double z) {
				 return cordonAndFingertips(
				     th, z, 100.0, 120.0, neckedJarRadius(120.0));
			 }),
	    false});
	cases.push_back({"carinated bowl, cordon", carinatedBowlBand([](double th, double z) {
				 return cordonAndFingertips(
				     th, z, 48.0, 28.0, carinatedBowlRadius(28.0));
			 }),
	    false});
	{
		cloud::SherdSpec s = heldoutSpec(storageJar600Radius, 160.0, 240.0,
		    arcFor(80.0, 300.0), 12.0, 603, {75.0, 10.0, {0.0, 0.0, 0.0}, 0.02});
		s.relief = [](double th, double z) {
			return cordonAndFingertips(th, z, 180.0, 200.0, 300.0)
			    + cordonAndFingertips(th + 0.1, z, 220.0, 0.0, 300.0);
		};
		s.points = 100000;
		s.normals = false;
		cases.push_back({"storage jar 600 mm", s, false});
	}
	{
		cloud::SherdSpec s = heldoutSpec(neckedJarRadius, 80.0, 140.0,
		    arcFor(60.0, neckedJarRadius(110.0)), 7.0, 604,
		    {41.0, 77.0, {9.0, 9.0, -40.0}, 0.02});
		s.relief = [](double th, double z) {
			return incisedAndStamped(th, z, 100.0, 125.0, neckedJarRadius(125.0));
		};
		s.points = 80000;
		s.normals = false;
		cases.push_back({"necked jar 60 x 60 mm, incised, axis from the shape", s, true});
	}
	for (const DevelopmentCase &c : cases)
		developBothFaces(c);
}

/* The necked jar's shoulder and the carinated bowl's band incised (two lines 0.5 mm deep, 2.4 mm
 * wide) and stamped (rings 6 mm across), their axis given. The exterior's development 0.0703 mm
 * RMS, relief correlation 0.969 (the noise's ceiling 0.989) on the jar's shoulder, 0.0854 mm and
 * 0.984 on the bowl (on main 880826d 0.1415 mm and 0.921, 0.161 mm and 0.953: the rows' section
 * fits followed the incised lines and the cordon, and the smooth profile's Tukey scale, taken
 * from residuals holding the decoration, left it bent into them; docs/ARCHITECTURE.md). */
TEST(HeldoutSherd, IncisedAndStampedSherdsDevelopWithinTheTargets)
{
	developBothFaces(
	    {"necked jar shoulder, incised", neckedJarShoulder([](double th, double z) {
		     return incisedAndStamped(th, z, 100.0, 118.0, neckedJarRadius(118.0));
	     }),
		false});
	developBothFaces({"carinated bowl, incised", carinatedBowlBand([](double th, double z) {
				  return incisedAndStamped(
				      th, z, 48.0, 28.0, carinatedBowlRadius(28.0));
			  }),
	    false});
}

/* profile.svg's section, from the files the unfolding writes with the true axis given, against
 * the true section within 0.2 mm (both ways, above the wandering lower break), on the four rim
 * sherds. */
TEST(HeldoutSherd, ProfileSvgWithinTwoTenthsOfAMillimetreOfTheTrueProfile)
{
	for (const RimCase &c : rimCases()) {
		SCOPED_TRACE(c.v.name);
		const cloud::SyntheticSherd s = makeRimSherd(c);
		const UnfoldOptions o = givenAxis(s);
		const UnfoldResult r = unfoldCloud(s.cloud, o);
		if (!r.status.ok()) {
			std::printf(
			    "%s (true axis): refused: %s\n", c.v.name, r.status.message().c_str());
			ADD_FAILURE() << r.status.message();
			continue;
		}
		relicscan::test::TempDir tmp;
		ASSERT_TRUE(writeUnfoldOutputs(tmp.path(), s.cloud, o, r, {}, {}, nullptr).ok());
		std::ifstream in(tmp.path() / "profile.svg");
		const std::string svg((std::istreambuf_iterator<char>(in)), {});
		/* The drawing's mapping, as its <desc> states it: x = axisX - r (the section on the
		 * left), y = topY - z, (r, z) in the unfolding's axis frame. */
		const size_t desc = svg.find("<desc>");
		ASSERT_NE(desc, std::string::npos);
		const size_t xAt = svg.find("x = ", desc), yAt = svg.find("y = ", desc);
		ASSERT_TRUE(xAt != std::string::npos && yAt != std::string::npos);
		const double axisX = std::stod(svg.substr(xAt + 4)),
			     topY = std::stod(svg.substr(yAt + 4));
		EXPECT_NE(svg.find(" - r (section)", xAt), std::string::npos);
		/* The unfolding's heights against the vessel's: its origin on the true axis. */
		const double dz = (r.axis.origin - s.axisPoint).dot(s.axisDirection);
		EXPECT_GT(r.axis.direction.dot(s.axisDirection), 0.999999);
		const std::vector<Eigen::Vector2d> path = svgPath(svg, "section");
		if (path.size() < 20u) {
			ADD_FAILURE() << "no section in profile.svg";
			continue;
		}
		std::vector<Eigen::Vector2d> rz;
		for (const auto &p : path)
			rz.emplace_back(axisX - p.x(), topY - p.y() + dz);
		const TrueSection t = trueSection(c.v);
		const std::vector<Eigen::Vector2d> topBreak
		    = {t.exterior.back(), t.interior.back()};
		auto toTruth = [&](const Eigen::Vector2d &p) {
			return std::min({distanceToPolyline(p, t.exterior),
			    distanceToPolyline(p, t.interior), distanceToPolyline(p, topBreak)});
		};
		/* Every vertex and every segment but the closing one (the lower break: the path
		 * runs up the exterior and down the interior). */
		double worst = 0.0;
		for (size_t i = 0; i < rz.size(); i++) {
			const Eigen::Vector2d a = rz[i], b = rz[(i + 1) % rz.size()];
			const bool lower = i + 1 == rz.size();
			for (int k = 0; k <= (lower ? 0 : 10); k++)
				worst = std::max(worst, toTruth(a + (b - a) * (k / 10.0)));
		}
		/* The true faces above the lower break (at most 11 mm above z0) to the path. */
		std::vector<Eigen::Vector2d> closed = rz;
		closed.push_back(rz.front());
		double missed = 0.0;
		for (const auto *face : {&t.exterior, &t.interior})
			for (size_t k = 0; k < face->size(); k++)
				if (t.param[k] > c.v.z0 + 11.0)
					missed = std::max(
					    missed, distanceToPolyline((*face)[k], closed));
		std::printf(
		    "%s: profile.svg's section to the truth at most %.3f mm, the true faces "
		    "to it at most %.3f mm\n",
		    c.v.name, worst, missed);
		EXPECT_LT(worst, 0.2);
		EXPECT_LT(missed, 0.2);
	}
}

/* A hand-made sherd: the carinated bowl's band (150 deg) with its radius wandering 0.3 mm along
 * the arc (an oval, cos 2 theta) and nothing else. The truth's development is the circle's, which
 * an oval's is not (about 0.21 mm RMS from it, as on main 880826d); at the points' scatter the
 * smooth profile followed the angles holding most points and the development went 0.50 mm off.
 * Within 0.3 mm: measured 0.21. */
TEST(HeldoutSherd, AnOvalBandDevelopsWithinThreeTenthsOfTheCircles)
{
	const cloud::SherdSpec spec = carinatedBowlBand(
	    [](double th, double) { return 0.3 * std::cos(2.0 * th + 0.7); });
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	const UnfoldResult r = unfoldCloud(s.cloud, givenAxis(s));
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const SherdScores sc = scoreSherd(s, spec, r);
	std::printf("carinated bowl, oval 0.3 mm: exterior xy rms %.4f mm\n", sc.exteriorRms);
	EXPECT_LT(sc.exteriorRms, 0.3);
}
