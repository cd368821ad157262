/* The development of a fragment (issue 19, items 2-3): the exterior face alone in today's outputs,
 * the interior face in interior_*, thickness.png, the prime meridian through the fragment's
 * middle, on synthetic sherds with exact truth, given their true axis. */
#include <cmath>
#include <fstream>
#include <iterator>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "png_read.h"
#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/unfold/raster.h"
#include "relicscan/unfold/sherd_faces.h"
#include "relicscan/unfold/unfold.h"
#include "relicscan/unfold/unfold_outputs.h"
#include "sherd_cases.h"
#include "sherd_truth.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace
{

using relicscan::test::bowlRadius;
using relicscan::test::Development;
using relicscan::test::developmentError;
using relicscan::test::jarRadius;
using relicscan::test::pearson;
using relicscan::test::scoreSherd;
using relicscan::test::SherdScores;

/* The exterior's relief: a band round the sherd and a row of bosses. */
double jarRelief(double th, double z)
{
	double v = 0.4 * std::exp(-std::pow((z - 75.0) / 1.5, 2));
	for (int k = -2; k <= 2; k++) {
		const double dth = th - k * 12.0 * M_PI / 180.0;
		v += 0.6
		    * std::exp(-(std::pow(dth * 80.0 / 3.0, 2) + std::pow((z - 100.0) / 3.0, 2)));
	}
	return v;
}
/* The interior's relief (along its outward normal, into the vessel): throwing ridges. */
double innerRelief(double th, double z)
{
	/* Two grooves 1.5 mm wide (narrower than the smooth profile's knots, as relief is), and a
	 * dimple at the middle. */
	return -0.3
	    * (std::exp(-std::pow((z - 72.0) / 1.5, 2)) + std::exp(-std::pow((z - 104.0) / 1.5, 2)))
	    + 0.5
	    * std::exp(-(std::pow((th - 0.44) * 80.0 / 3.0, 2) + std::pow((z - 90.0) / 3.0, 2)));
}

/* The jar sherd (sherd_cases.h), its middle at 25 deg, decorated, 120,000 points. */
cloud::SherdSpec jarSherd(double thickness, unsigned seed)
{
	cloud::SherdSpec spec = relicscan::test::jarWallSherd(seed);
	spec.thetaMidDeg = 25;
	spec.thicknessMm = thickness;
	spec.relief = jarRelief;
	spec.points = 120000;
	return spec;
}

/* Moves the interior points along their (exact, out of the material) normals by innerRelief. */
std::vector<double> addInnerRelief(cloud::SyntheticSherd &s)
{
	std::vector<double> rel(s.face.size(), 0.0);
	for (size_t i = 0; i < s.face.size(); i++)
		if (s.face[i] == 1) {
			rel[i] = innerRelief(s.theta[i], s.z[i]);
			s.cloud.points[i] += static_cast<float>(rel[i]) * s.cloud.normals[i];
		}
	return rel;
}

UnfoldOptions givenAxis(const cloud::SyntheticSherd &s)
{
	UnfoldOptions o;
	o.axis.mode = AxisMode::Given;
	o.axis.point = s.axisPoint;
	o.axis.direction = s.axisDirection;
	return o;
}

std::vector<uint8_t> readFile(const std::filesystem::path &p)
{
	std::ifstream f(p, std::ios::binary);
	return {std::istreambuf_iterator<char>(f), {}};
}

/* t in [0, 1] of thickness.png's colour (the nearest on its ramp). */
double rampValue(const uint8_t *px)
{
	double best = 1e30, bt = 0.0;
	for (int k = 0; k <= 1000; k++) {
		const auto c = thicknessColour(k / 1000.0);
		const double e = std::pow(c[0] - px[0], 2) + std::pow(c[1] - px[1], 2)
		    + std::pow(c[2] - px[2], 2);
		if (e < best) {
			best = e;
			bt = k / 1000.0;
		}
	}
	return bt;
}

} // namespace

TEST(SherdDevelopment, JarWallWithBothFacesDevelopsEachFaceApart)
{
	cloud::SherdSpec spec = jarSherd(6.0, 11);
	cloud::SyntheticSherd s = cloud::makeSherd(spec);
	const std::vector<double> inner = addInnerRelief(s);
	const UnfoldOptions o = givenAxis(s);
	const UnfoldResult r = unfoldCloud(s.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_TRUE(r.axis.fragment);
	EXPECT_NEAR(r.axis.arcDeg, spec.arcDeg, 2.0);
	ASSERT_EQ(r.face.size(), s.cloud.size());
	EXPECT_EQ(r.exteriorPoints + r.interiorPoints + r.breakPoints, s.cloud.size());

	/* The exterior's development and relief against the truth; the other faces out of it. */
	const Development ext = developmentError(s, spec, r, 0, nullptr, 1.0, 0.0);
	size_t kept = 0, foreign = 0, exteriorKept = 0;
	std::vector<double> got, truth;
	for (size_t i = 0; i < s.face.size(); i++) {
		if (!r.kept[i])
			continue;
		kept++;
		foreign += s.face[i] != 0;
		if (s.face[i] == 0) {
			exteriorKept++;
			got.push_back(r.relief[i]);
			truth.push_back(s.relief[i]);
		}
	}
	const double corr = pearson(got, truth);
	std::printf("jar sherd: exterior xy rms %.4f mm over %zu points, relief corr %.4f, foreign "
		    "%.2f %% of %zu kept, "
		    "exterior kept %.1f %%; faces %zu %zu %zu (truth %zu %zu %zu)\n",
	    ext.rms, ext.points, corr, 100.0 * foreign / kept, kept,
	    100.0 * exteriorKept / s.counts[0], r.exteriorPoints, r.interiorPoints, r.breakPoints,
	    s.counts[0], s.counts[1], s.counts[2]);
	EXPECT_LT(ext.rms, 0.1) << "mm RMS of the exterior's development";
	EXPECT_GT(corr, 0.95) << "exterior relief against the truth";
	EXPECT_LT(static_cast<double>(foreign), 0.02 * kept)
	    << "interior or break points in the exterior's development";
	EXPECT_GT(static_cast<double>(exteriorKept), 0.95 * s.counts[0]);

	/* The prime meridian through the fragment's middle: the development is centred on x = 0. */
	double xMin = 1e30, xMax = -1e30;
	for (size_t i = 0; i < s.face.size(); i++)
		if (r.kept[i]) {
			xMin = std::min<double>(xMin, r.x[i]);
			xMax = std::max<double>(xMax, r.x[i]);
		}
	EXPECT_NEAR(xMin + xMax, 0.0, 2.0) << xMin << " .. " << xMax;

	/* The interior: developed apart, seen from inside (x mirrored), its relief along its own
	 * outward normal. */
	ASSERT_TRUE(r.interior);
	ASSERT_EQ(r.interiorIndex.size(), r.interior->x.size());
	size_t innerIn = 0;
	std::vector<double> ig, it;
	for (size_t k = 0; k < r.interiorIndex.size(); k++) {
		const uint32_t i = r.interiorIndex[k];
		if (s.face[i] == 1 && r.interior->kept[k]) {
			innerIn++;
			ig.push_back(r.interior->relief[k]);
			it.push_back(inner[i]);
		}
	}
	const double innerCorr = pearson(ig, it);
	const Development in
	    = developmentError(s, spec, *r.interior, 1, &r.interiorIndex, -1.0, spec.thicknessMm);
	std::printf("jar sherd interior: %zu of %zu inner points developed (%.1f %%), relief corr "
		    "%.4f, xy rms %.3f mm\n",
	    innerIn, s.counts[1], 100.0 * innerIn / s.counts[1], innerCorr, in.rms);
	EXPECT_GT(static_cast<double>(innerIn), 0.9 * s.counts[1])
	    << "of the inner face in the interior's development";
	EXPECT_GT(innerCorr, 0.9) << "interior relief against the inner face's truth";
	EXPECT_LT(in.rms, 0.1) << "mm RMS of the interior's development";

	/* The files, checked by their pixels. */
	relicscan::test::TempDir tmp;
	nlohmann::json meta;
	ASSERT_TRUE(writeUnfoldOutputs(tmp.path(), s.cloud, o, r, {}, {}, &meta).ok());
	for (const char *f : {"unfolded.png", "relief.png", "relief16.png", "sections.png",
		 "distortion.png", "developed.ply", "interior_unfolded.png", "interior_relief.png",
		 "interior_relief16.png", "interior_developed.ply", "thickness.png"})
		EXPECT_TRUE(std::filesystem::exists(tmp.path() / f)) << f;
	ASSERT_TRUE(meta.contains("faces"));
	EXPECT_EQ(meta["faces"]["interior"].get<size_t>(), r.interiorPoints);
	EXPECT_EQ(meta["faces"]["break"].get<size_t>(), r.breakPoints);

	/* interior_relief16.png at each inner point's pixel against its truth. */
	const auto rel16
	    = relicscan::unfold::test::decodePng(readFile(tmp.path() / "interior_relief16.png"));
	ASSERT_TRUE(rel16.ok);
	const double zero = meta["interior"]["relief16"]["zero_value"],
		     unit = meta["interior"]["relief16"]["mm_per_unit"];
	const double ix0 = meta["interior"]["image"]["x0"], iy0 = meta["interior"]["image"]["y0"],
		     iS = meta["interior"]["mm_per_px"];
	std::vector<double> pg, pt;
	for (size_t k = 0; k < r.interiorIndex.size(); k += 3) {
		const uint32_t i = r.interiorIndex[k];
		if (s.face[i] != 1 || !r.interior->kept[k])
			continue;
		const int c = static_cast<int>((r.interior->x[k] - ix0) / iS),
			  row = static_cast<int>((iy0 - r.interior->y[k]) / iS);
		if (c < 0 || c >= rel16.width || row < 0 || row >= rel16.height)
			continue;
		const uint16_t v = rel16.sample16(c, row);
		if (v == 0)
			continue;
		pg.push_back((v - zero) * unit);
		pt.push_back(inner[i]);
	}
	ASSERT_GT(pg.size(), 1000u);
	const double pixCorr = pearson(pg, pt);
	EXPECT_GT(pixCorr, 0.9) << "interior_relief16.png's pixels against the inner face's relief";

	/* thickness.png at each exterior point's pixel against the true thickness along the
	 * normal: the wall's, the exterior's relief and the interior's. */
	const auto th = relicscan::unfold::test::decodePng(readFile(tmp.path() / "thickness.png"));
	ASSERT_TRUE(th.ok);
	const double lo = meta["thickness"]["colour_lo_mm"], hi = meta["thickness"]["colour_hi_mm"];
	const double x0 = meta["image"]["x0"], y0 = meta["image"]["y0"], S = meta["mm_per_px"];
	std::vector<double> err;
	for (size_t i = 0; i < s.face.size(); i += 7) {
		if (s.face[i] != 0 || !r.kept[i])
			continue;
		/* Away from the breaks (the box averages over 1.5 spacings). */
		if (std::abs(s.theta[i] - spec.thetaMidDeg * M_PI / 180)
			> (0.5 * spec.arcDeg - 3.0) * M_PI / 180
		    || s.z[i] < spec.z0Mm + 3 || s.z[i] > spec.z1Mm - 3)
			continue;
		const int c = static_cast<int>((r.x[i] - x0) / S),
			  row = static_cast<int>((y0 - r.y[i]) / S);
		if (c < 0 || c >= th.width || row < 0 || row >= th.height)
			continue;
		const uint8_t *px = th.pixel(c, row);
		if (px[0] == 255 && px[1] == 255 && px[2] == 255)
			continue;
		/* The truth: the interior's relief at the same place (its nearest sample is the
		 * function itself). */
		const double truthT
		    = spec.thicknessMm + s.relief[i] + innerRelief(s.theta[i], s.z[i]);
		err.push_back(lo + rampValue(px) * (hi - lo) - truthT);
	}
	ASSERT_GT(err.size(), 1000u);
	std::vector<double> absErr;
	for (double e : err)
		absErr.push_back(std::abs(e));
	std::nth_element(absErr.begin(), absErr.begin() + absErr.size() / 2, absErr.end());
	const double medErr = absErr[absErr.size() / 2];
	std::nth_element(absErr.begin(), absErr.begin() + absErr.size() * 9 / 10, absErr.end());
	const double p90 = absErr[absErr.size() * 9 / 10];
	std::printf("jar sherd files: interior relief16 pixels corr %.4f over %zu; thickness.png "
		    "|error| median %.3f, "
		    "90 %% %.3f mm over %zu pixels (colour %.2f..%.2f mm)\n",
	    pixCorr, pg.size(), medErr, p90, err.size(), lo, hi);
	EXPECT_LT(medErr, 0.15) << "mm, thickness.png against the true thickness";
	EXPECT_LT(p90, 0.4) << "mm";
}

TEST(SherdDevelopment, OuterFaceAloneTiltedHasItsReliefTrue)
{
	/* The first sherd: 80 x 60 mm of a jar's wall, its outer face only, tilted 35
	 * degrees: the section fits and the profile span no missing arc, the relief is true. */
	cloud::SherdSpec spec = jarSherd(0.0, 5);
	spec.thetaMidDeg = -130; // far from the aligned frame's +X: the meridian must find it
	spec.relief = [](double th, double z) { return jarRelief(th + 130.0 * M_PI / 180.0, z); };
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	const UnfoldResult r = unfoldCloud(s.cloud, givenAxis(s));
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const SherdScores sc = scoreSherd(s, spec, r);
	std::printf("outer face alone: xy rms %.4f mm, relief corr %.4f, x centre %.2f mm, faces "
		    "%zu %zu %zu\n",
	    sc.exteriorRms, sc.reliefCorr, sc.xCentre, r.exteriorPoints, r.interiorPoints,
	    r.breakPoints);
	EXPECT_TRUE(r.axis.fragment);
	EXPECT_LT(sc.exteriorRms, 0.1);
	EXPECT_GT(sc.reliefCorr, 0.95);
	EXPECT_NEAR(sc.xCentre, 0.0, 2.0);
	EXPECT_FALSE(r.interior);
	EXPECT_GT(r.pointsKept, static_cast<size_t>(0.98 * s.cloud.size()));
}

/* Incised lines 0.5 mm deep (2.4 mm wide) on the rows' heights (20 rows over 60 mm: 3 mm apart)
 * and a cordon 0.6 mm high between them: a row's section fit (a slab of half a row) follows the
 * line it lies in, and the grid carried it into the development (on main 778af5c the rows'
 * radii up to 0.451 mm off the profile, xy 0.136 mm RMS). The rows' radii (the meridian's column
 * of the control grid) lie on the true profile and the relief's mean over the lines and the
 * cordon is the true one, each within 0.1 mm (the development's target); the development within
 * 0.1 mm RMS. Measured: 0.053, +0.020 and -0.050 mm; 0.060 mm RMS, relief correlation 0.988. */
TEST(SherdDevelopment, AnIncisedSherdsRowsAndReliefIgnoreItsLines)
{
	cloud::SherdSpec spec = jarSherd(6.0, 8);
	spec.relief = [](double, double z) {
		double v = 0.6 * std::exp(-std::pow((z - 85.5) / 1.5, 2));
		for (double zl : {72.0, 78.0, 93.0, 99.0})
			v -= 0.5 * std::exp(-std::pow((z - zl) / 1.0, 2));
		return v;
	};
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	const UnfoldResult r = unfoldCloud(s.cloud, givenAxis(s));
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	/* The aligned frame's heights against the vessel's: its origin on the true axis. */
	const double dz = (r.axis.origin - s.axisPoint).dot(s.axisDirection);
	double worstRow = 0.0;
	for (int i = 0; i <= r.rows; i++) {
		const Eigen::Vector3d &p = r.controlPointsAligned[static_cast<size_t>(i) * (r.cols + 1)];
		const double z = p.z() + dz;
		if (z < spec.z0Mm + 1.0 || z > spec.z1Mm - 1.0)
			continue;
		worstRow = std::max(worstRow, std::abs(std::hypot(p.x(), p.y()) - jarRadius(z)));
	}
	/* The relief's mean error over the lines' and the cordon's cores (true relief beyond 0.3
	 * mm either way). */
	double lines = 0.0, cordon = 0.0;
	size_t nLines = 0, nCordon = 0;
	for (size_t i = 0; i < s.face.size(); i++) {
		if (s.face[i] != 0 || !r.kept[i])
			continue;
		if (s.relief[i] < -0.3) {
			lines += r.relief[i] - s.relief[i];
			nLines++;
		} else if (s.relief[i] > 0.3) {
			cordon += r.relief[i] - s.relief[i];
			nCordon++;
		}
	}
	ASSERT_GT(nLines, 1000u);
	ASSERT_GT(nCordon, 500u);
	lines /= nLines;
	cordon /= nCordon;
	const SherdScores sc = scoreSherd(s, spec, r);
	std::printf("incised jar sherd: rows' radii within %.3f mm of the profile, the relief's mean "
		    "error on the lines %+.3f mm and on the cordon %+.3f mm; xy rms %.4f mm, relief "
		    "corr %.4f\n",
	    worstRow, lines, cordon, sc.exteriorRms, sc.reliefCorr);
	EXPECT_LT(worstRow, 0.1);
	EXPECT_LT(std::abs(lines), 0.1);
	EXPECT_LT(std::abs(cordon), 0.1);
	EXPECT_LT(sc.exteriorRms, 0.1);
	EXPECT_GT(sc.reliefCorr, 0.95);
}

TEST(SherdDevelopment, TheDialTurnsTheMeridianFromTheFragmentsMiddle)
{
	cloud::SherdSpec spec = jarSherd(0.0, 6);
	spec.relief = nullptr;
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	UnfoldOptions o = givenAxis(s);
	const UnfoldResult r0 = unfoldCloud(s.cloud, o);
	o.rotateDeg = 15.0;
	const UnfoldResult r1 = unfoldCloud(s.cloud, o);
	ASSERT_TRUE(r0.status.ok() && r1.status.ok());
	EXPECT_NEAR(r1.meridianDeg - r0.meridianDeg, 15.0, 1e-9);
	EXPECT_NEAR(r0.meridianDeg, r0.fragmentMiddleDeg, 1e-9);
	/* The meridian 15 degrees on: the development's middle 15 degrees of arc back. */
	const double xc0 = scoreSherd(s, spec, r0).xCentre, xc1 = scoreSherd(s, spec, r1).xCentre;
	const double R = jarRadius(90.0);
	EXPECT_NEAR(xc1 - xc0, -R * 15.0 * M_PI / 180.0, 2.5) << xc0 << " " << xc1;
}

TEST(SherdDevelopment, BowlRimSherdAndThickWalls)
{
	/* A 60 deg x 30 mm rim sherd of a bowl 160 mm across, tilted 70 degrees, and jar walls 4
	 * and 12 mm thick. */
	struct Case {
		const char *name;
		cloud::SherdSpec spec;
	};
	std::vector<Case> cases;
	{
		cloud::SherdSpec b;
		b.radius = bowlRadius;
		b.z0Mm = 50;
		b.z1Mm = 80;
		b.arcDeg = 60;
		b.thetaMidDeg = 70;
		b.thicknessMm = 5;
		b.relief = [](double th, double z) {
			return 0.5
			    * std::exp(-(std::pow((th - 70 * M_PI / 180) * 78 / 3.0, 2)
				+ std::pow((z - 65) / 3.0, 2)))
			    + 0.3 * std::exp(-std::pow((z - 58) / 1.2, 2));
		};
		b.points = 80000;
		b.noiseMm = 0.02;
		b.seed = 21;
		b.tiltDeg = 70;
		b.yawDeg = -40;
		b.offsetMm = {-12, 3, 20};
		cases.push_back({"bowl rim", b});
	}
	for (double t : {4.0, 12.0}) {
		cloud::SherdSpec j = jarSherd(t, 30 + static_cast<unsigned>(t));
		j.points = 100000;
		cases.push_back({t < 5 ? "jar 4 mm" : "jar 12 mm", j});
	}
	for (const Case &c : cases) {
		const cloud::SyntheticSherd s = cloud::makeSherd(c.spec);
		const UnfoldResult r = unfoldCloud(s.cloud, givenAxis(s));
		ASSERT_TRUE(r.status.ok()) << c.name << ": " << r.status.message();
		const SherdScores sc = scoreSherd(s, c.spec, r);
		std::printf("%s: exterior xy rms %.4f mm, relief corr %.4f, foreign %.2f %%, inner "
			    "face developed %.1f %% "
			    "(xy rms %.4f mm), faces %zu %zu %zu (truth %zu %zu %zu)\n",
		    c.name, sc.exteriorRms, sc.reliefCorr, 100 * sc.foreignShare,
		    100 * sc.innerShare, sc.interiorRms, r.exteriorPoints, r.interiorPoints,
		    r.breakPoints, s.counts[0], s.counts[1], s.counts[2]);
		EXPECT_LT(sc.exteriorRms, 0.1) << c.name;
		EXPECT_GT(sc.reliefCorr, 0.95) << c.name;
		EXPECT_LT(sc.foreignShare, 0.02) << c.name;
		EXPECT_GT(sc.innerShare, 0.9) << c.name;
		EXPECT_LT(sc.interiorRms, 0.1) << c.name;
		EXPECT_NEAR(sc.xCentre, 0.0, 2.0) << c.name;
	}
}

TEST(SherdDevelopment, AWholeVesselHasNoFaces)
{
	/* A whole circle (a sherd of 360 degrees is a vessel's band): no faces, no interior. */
	cloud::SherdSpec spec = jarSherd(0.0, 7);
	spec.arcDeg = 360;
	spec.thetaMidDeg = 0;
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	const UnfoldResult r = unfoldCloud(s.cloud, givenAxis(s));
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_FALSE(r.axis.fragment);
	EXPECT_TRUE(r.face.empty());
	EXPECT_FALSE(r.interior);
	EXPECT_EQ(r.meridianDeg, 0.0);
}

TEST(SherdDevelopment, WithoutNormalsTheFacesComeFromTheirEstimation)
{
	/* A cloud without normals (a plain XYZ export): PCL's unoriented normals and the geometry
	 * tell the faces apart. */
	cloud::SherdSpec spec = jarSherd(8.0, 41);
	spec.points = 100000;
	spec.normals = false;
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	ASSERT_FALSE(s.cloud.hasNormals());
	const UnfoldResult r = unfoldCloud(s.cloud, givenAxis(s));
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const SherdScores sc = scoreSherd(s, spec, r);
	std::printf("without normals: exterior xy rms %.4f mm, relief corr %.4f, foreign %.2f %%, "
		    "inner face developed "
		    "%.1f %%, faces %zu %zu %zu (truth %zu %zu %zu)\n",
	    sc.exteriorRms, sc.reliefCorr, 100 * sc.foreignShare, 100 * sc.innerShare,
	    r.exteriorPoints, r.interiorPoints, r.breakPoints, s.counts[0], s.counts[1],
	    s.counts[2]);
	EXPECT_LT(sc.exteriorRms, 0.1);
	EXPECT_GT(sc.reliefCorr, 0.95);
	EXPECT_LT(sc.foreignShare, 0.02);
	EXPECT_GT(sc.innerShare, 0.9);
}

TEST(SherdDevelopment, NormalsTurnedAwayFromTheAxisAsTheStationsDoNotMoveTheFaces)
{
	/* The station's merged views orient every normal away from the turntable's axis (so the
	 * inner face's too): their sign must not decide the faces. */
	cloud::SherdSpec spec = jarSherd(6.0, 43);
	spec.points = 80000;
	cloud::SyntheticSherd s = cloud::makeSherd(spec);
	for (size_t i = 0; i < s.cloud.size(); i++) {
		const Eigen::Vector3f p = s.cloud.points[i] - s.axisPoint.cast<float>();
		const Eigen::Vector3f a = s.axisDirection.cast<float>(), radial = p - p.dot(a) * a;
		if (s.cloud.normals[i].dot(radial) < 0)
			s.cloud.normals[i] = -s.cloud.normals[i];
	}
	const UnfoldResult r = unfoldCloud(s.cloud, givenAxis(s));
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const SherdScores sc = scoreSherd(s, spec, r);
	std::printf("normals away from the axis: foreign %.2f %%, inner face developed %.1f %%, "
		    "relief corr %.4f\n",
	    100 * sc.foreignShare, 100 * sc.innerShare, sc.reliefCorr);
	EXPECT_LT(sc.foreignShare, 0.02);
	EXPECT_GT(sc.innerShare, 0.9);
	EXPECT_GT(sc.reliefCorr, 0.95);
}
