/* The pottery record (issue 19, items 4 and 5): the profile lines, the rim, its diameter and
 * EVE, profile.svg and profile.png, and the orientation, against the truth of synthetic sherds
 * (cloud/synthetic_sherd.h) with the true axis. */
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <regex>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "png_read.h"
#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/unfold/png_writer.h"
#include "relicscan/unfold/profile_drawing.h"
#include "relicscan/unfold/sherd_axis.h"
#include "relicscan/unfold/sherd_record.h"
#include "relicscan/unfold/unfold_outputs.h"
#include "sherd_cases.h"
#include "sherd_truth.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::unfold;

namespace
{

/* A bowl 160 mm across at its rim (z = 80), a jar with a neck (90 mm) and a flaring rim (104 mm),
 * a plate 240 mm across. */
using relicscan::test::bowlRadius;
double jarRadius(double z)
{
	return 45.0 + 0.0175 * (z - 120.0) * (z - 120.0);
}
double plateRadius(double z)
{
	return 20.0 + 100.0 * std::sqrt(std::max(0.0, z) / 25.0);
}

using relicscan::test::cutSherd;
using relicscan::test::distanceToPolyline;
using relicscan::test::svgPath;
using relicscan::test::trueAxis;
using relicscan::test::TrueSection;
using relicscan::test::trueSection;
using relicscan::test::Vessel;

/* The jar sherd's points, pose and noise (sherd_cases.h) on the vessel's profile. */
cloud::SherdSpec specOf(const Vessel &v, unsigned seed)
{
	cloud::SherdSpec spec = relicscan::test::jarWallSherd(seed);
	spec.radius = v.radius;
	spec.z0Mm = v.z0;
	spec.z1Mm = v.z1;
	spec.arcDeg = v.arcDeg;
	spec.thicknessMm = v.thicknessMm;
	return spec;
}

/* A rim sherd: its lower edge broken along a wandering line 4 to 12 mm above z0. */
cloud::SyntheticSherd rimSherd(const Vessel &v, unsigned seed)
{
	cloud::SyntheticSherd s = cloud::makeSherd(specOf(v, seed));
	cutSherd(s, [&](double th, double z) {
		return z < v.z0 + 8.0 + 3.0 * std::sin(9.0 * th + seed) + 1.0 * std::sin(31.0 * th);
	});
	return s;
}

const Vessel kBowl {"bowl", bowlRadius, 50.0, 80.0, 60.0, 6.0};
const Vessel kJar {"jar", jarRadius, 100.0, 140.0, 90.0, 5.0};
const Vessel kPlate {"plate", plateRadius, 10.0, 25.0, 150.0, 12.0};
const Vessel kSmallBowl {"small arc bowl", bowlRadius, 40.0, 80.0, 30.0, 4.0};

} // namespace

TEST(SherdRecord, ARimSherdsDiameterIsWithinOnePercentWithEstimatedNormals)
{
	/* The rim sherd: 60 degrees x 30 mm of a bowl 160 mm across, both faces, normals by
	 * PCL's estimation. */
	cloud::SyntheticSherd s = rimSherd(kBowl, 7);
	s.cloud.normals.clear();
	const SherdRecord rec = recordSherd(s.cloud, trueAxis(s));
	ASSERT_TRUE(rec.status.ok()) << rec.status.message();
	EXPECT_TRUE(rec.fragment);
	EXPECT_NEAR(rec.arcDeg, 60.0, 1.0);
	ASSERT_TRUE(rec.rim);
	EXPECT_LT(std::abs(rec.rimDiameterMm - 160.0) / 160.0, 0.01) << rec.rimDiameterMm;
	std::printf("estimated normals: rim diameter %.2f mm (truth 160), EVE %.4f (truth %.4f), "
		    "arc %.2f deg\n",
	    rec.rimDiameterMm, rec.rimEve, 60.0 / 360.0, rec.arcDeg);
	EXPECT_NEAR(rec.rimEve, 60.0 / 360.0, 0.005);
	EXPECT_TRUE(rec.twoFaces);
	EXPECT_NEAR(rec.thicknessMedianMm, 6.0, 0.3);
	EXPECT_EQ(rec.faceCounts[0] + rec.faceCounts[1] + rec.faceCounts[2], s.cloud.size());
	/* The true axis has no sd: the diameter's is the lip's own, small. */
	EXPECT_LT(rec.rimDiameterSdMm, 0.2);
}

TEST(SherdRecord, RimDiametersWithTheAxisFromTheSherdsShape)
{
	/* The rims of bowls, jars and plates with the axis their shape gives (no normals, no
	 * truth): the rim diameter within 1 % on the 60 deg and wider rim sherds (the issue's
	 * target). Before the lip's plane held the direction, the 60 deg bowl sherd's axis was
	 * refused (sd 4.2 deg). */
	unsigned seed = 31;
	for (const Vessel &v : {kBowl, kJar, kPlate, kSmallBowl}) {
		SCOPED_TRACE(v.name);
		cloud::SyntheticSherd s = rimSherd(v, seed++);
		s.cloud.normals.clear();
		const SherdAxisResult found = estimateSherdAxis(s.cloud.points, {});
		if (!found.status.ok()) {
			std::printf("%s: refused: %s\n", v.name, found.status.message().c_str());
			EXPECT_LT(v.arcDeg, 60.0) << "a rim sherd of 60 deg or more is refused";
			continue;
		}
		AxisResult a;
		a.origin = found.point;
		a.direction = found.direction;
		a.fragment = true;
		a.arcDeg = found.arcDeg;
		a.sdDeg = found.sdDeg;
		a.sdMm = found.sdMm;
		const SherdRecord rec = recordSherd(s.cloud, a);
		ASSERT_TRUE(rec.status.ok()) << rec.status.message();
		ASSERT_TRUE(rec.rim);
		const double truth = 2.0 * v.radius(v.z1),
			     err = std::abs(rec.rimDiameterMm - truth);
		/* The axis' error: its angle, and its distance from the true axis at the rim. */
		const Eigen::Vector3d td = s.axisDirection.normalized();
		const Eigen::Vector3d rimCentre = s.axisPoint + v.z1 * td;
		auto inPlane = [&](const Eigen::Vector3d &o, const Eigen::Vector3d &d) {
			return Eigen::Vector3d(o + ((rimCentre - o).dot(td) / d.dot(td)) * d);
		};
		const double offMm
		    = (inPlane(found.point, found.direction.normalized()) - rimCentre).norm();
		const double offDeg
		    = std::acos(std::min(1.0, std::abs(found.direction.normalized().dot(td))))
		    * 180.0 / M_PI;
		std::printf(
		    "%s, axis from its shape: rim diameter %.2f +- %.2f mm (truth %.2f, %.2f %% "
		    "off), axis %.3f deg (sd %.3f), %.3f mm off at the rim (sd %.3f at the "
		    "middle), %d level end(s)\n",
		    v.name, rec.rimDiameterMm, rec.rimDiameterSdMm, truth, 100.0 * err / truth,
		    offDeg, found.sdDeg, offMm, found.sdMm, found.levelEnds);
		if (v.arcDeg >= 60.0) {
			EXPECT_LT(err / truth, 0.01);
		}
		EXPECT_NEAR(rec.rimEve, v.arcDeg / 360.0, 0.01);
	}
}

TEST(SherdRecord, RimsOfBowlsJarsAndPlates)
{
	unsigned seed = 11;
	for (const Vessel &v : {kBowl, kJar, kPlate, kSmallBowl}) {
		SCOPED_TRACE(v.name);
		const cloud::SyntheticSherd s = rimSherd(v, seed++);
		const SherdRecord rec = recordSherd(s.cloud, trueAxis(s));
		ASSERT_TRUE(rec.status.ok()) << rec.status.message();
		ASSERT_TRUE(rec.rim);
		const double truth = 2.0 * v.radius(v.z1);
		std::printf("%s: rim diameter %.2f mm (truth %.2f), EVE %.4f (truth %.4f), "
			    "thickness %.2f mm (truth %.1f)\n",
		    v.name, rec.rimDiameterMm, truth, rec.rimEve, v.arcDeg / 360.0,
		    rec.thicknessMedianMm, v.thicknessMm);
		EXPECT_LT(std::abs(rec.rimDiameterMm - truth) / truth, 0.01)
		    << rec.rimDiameterMm << " vs " << truth;
		EXPECT_NEAR(rec.rimEve, v.arcDeg / 360.0, 0.005);
		EXPECT_NEAR(rec.thicknessMedianMm, v.thicknessMm, 0.1 * v.thicknessMm);
		const TrueSection t = trueSection(v);
		EXPECT_NEAR(rec.zMaxMm, std::max(v.z1, t.interior.back().y()), 0.5);
	}
}

TEST(SherdRecord, TheAxisSdPropagatesToTheRimDiameter)
{
	const cloud::SyntheticSherd s = rimSherd(kBowl, 3);
	AxisResult a = trueAxis(s);
	const SherdRecord exact = recordSherd(s.cloud, a);
	a.sdMm = 0.5;
	a.sdDeg = 0.0;
	const SherdRecord withSd = recordSherd(s.cloud, a);
	ASSERT_TRUE(exact.rim && withSd.rim);
	/* 2 x the axis' 0.5 mm across it, added in quadrature to the lip's own. */
	EXPECT_NEAR(withSd.rimDiameterSdMm, std::hypot(1.0, exact.rimDiameterSdMm), 1e-9);
}

TEST(SherdRecord, ABodySherdHasNoRim)
{
	/* Broken above and below along wandering lines: neither edge is a horizontal circle. */
	const Vessel v {"jar body",
	    [](double z) { return 70.0 + 20.0 * std::sin(z / 200.0 * M_PI); }, 40.0, 110.0, 80.0,
	    6.0};
	cloud::SyntheticSherd s = cloud::makeSherd(specOf(v, 5));
	cutSherd(s, [](double th, double z) {
		return z < 50.0 + 5.0 * std::sin(7.0 * th)
		    || z > 100.0 + 4.0 * std::cos(5.0 * th + 1.0);
	});
	const SherdRecord rec = recordSherd(s.cloud, trueAxis(s));
	ASSERT_TRUE(rec.status.ok()) << rec.status.message();
	EXPECT_FALSE(rec.rim);
	EXPECT_FALSE(rec.rimAtBottom);
	EXPECT_EQ(rec.rimDiameterMm, 0.0);
	EXPECT_NEAR(rec.thicknessMedianMm, 6.0, 0.6);
	AxisResult a = trueAxis(s);
	EXPECT_EQ(orientAxis(s.cloud.points, a, false), Orientation::Input);
	EXPECT_LT((a.direction - s.axisDirection).norm(), 1e-12);
}

TEST(ProfileDrawing, TheSvgSectionFollowsTheTrueProfileWithinTwoTenthsOfAMillimetre)
{
	for (const Vessel &v : {kBowl, kJar, kPlate}) {
		SCOPED_TRACE(v.name);
		const cloud::SyntheticSherd s = rimSherd(v, 21);
		const SherdRecord rec = recordSherd(s.cloud, trueAxis(s));
		ASSERT_TRUE(rec.status.ok() && rec.rim) << rec.status.message();
		const ProfileDrawing d = drawProfile(rec);
		ASSERT_TRUE(d.status.ok()) << d.status.message();
		/* 1:1 in mm. */
		std::smatch size;
		ASSERT_TRUE(std::regex_search(d.svg, size,
		    std::regex("width=\"([0-9.]+)mm\" height=\"([0-9.]+)mm\" viewBox=\"0 0 "
			       "([0-9.]+) ([0-9.]+)\"")));
		EXPECT_NEAR(std::stod(size[1]), d.widthMm, 1e-3);
		EXPECT_NEAR(std::stod(size[3]), d.widthMm, 1e-3);
		EXPECT_NEAR(std::stod(size[2]), d.heightMm, 1e-3);
		EXPECT_NEAR(std::stod(size[4]), d.heightMm, 1e-3);
		const std::vector<Eigen::Vector2d> path = svgPath(d.svg, "section");
		ASSERT_GT(path.size(), 20u);
		/* Back to (r, z): the section is left of the axis. */
		std::vector<Eigen::Vector2d> rz;
		for (const auto &p : path)
			rz.emplace_back(d.axisXMm - p.x(), d.topYMm - p.y());
		const TrueSection t = trueSection(v);
		const std::vector<Eigen::Vector2d> topBreak
		    = {t.exterior.back(), t.interior.back()};
		auto toTruth = [&](const Eigen::Vector2d &p) {
			return std::min({distanceToPolyline(p, t.exterior),
			    distanceToPolyline(p, t.interior), distanceToPolyline(p, topBreak)});
		};
		/* Every vertex and every segment but the lower break (a wandering break, collapsed
		 * about the axis, has no line of its own) within 0.2 mm of the true boundary. */
		double worst = 0.0;
		size_t lowerBreak = 0;
		for (size_t i = 0; i < rz.size(); i++) {
			const Eigen::Vector2d a = rz[i], b = rz[(i + 1) % rz.size()];
			/* The path runs up the exterior and down the interior: its closing segment
			 * is the lower break. */
			const bool lower = i + 1 == rz.size();
			lowerBreak += lower;
			for (int k = 0; k <= (lower ? 0 : 10); k++)
				worst = std::max(worst, toTruth(a + (b - a) * (k / 10.0)));
		}
		EXPECT_LT(worst, 0.2);
		EXPECT_EQ(lowerBreak, 1u);
		std::printf("%s: section path to the truth at most %.3f mm\n", v.name, worst);
		/* And the other way: the true faces above the lower break within 0.2 mm of the
		 * path. */
		std::vector<Eigen::Vector2d> closed = rz;
		closed.push_back(rz.front());
		double missed = 0.0;
		for (const auto *face : {&t.exterior, &t.interior})
			for (size_t k = 0; k < face->size(); k++)
				if (t.param[k] > v.z0 + 13.0)
					missed = std::max(
					    missed, distanceToPolyline((*face)[k], closed));
		EXPECT_LT(missed, 0.2);
		std::printf("%s: the true faces to the path at most %.3f mm\n", v.name, missed);
		/* The outline of the exterior on the right, the axis dash-dot. */
		EXPECT_GT(svgPath(d.svg, "outline").size(), 20u);
		EXPECT_NE(d.svg.find("stroke-dasharray"), std::string::npos);
		EXPECT_NE(d.svg.find("rim diameter"), std::string::npos);
	}
}

TEST(ProfileDrawing, ThePngIsBlackWhereTheTrueSectionIsAndWhiteBesideIt)
{
	const cloud::SyntheticSherd s = rimSherd(kJar, 4);
	const SherdRecord rec = recordSherd(s.cloud, trueAxis(s));
	ASSERT_TRUE(rec.status.ok() && rec.rim);
	const ProfileDrawing d = drawProfile(rec);
	ASSERT_TRUE(d.status.ok());
	/* Through the PNG writer and back. */
	const relicscan::unfold::test::DecodedPng png
	    = relicscan::unfold::test::decodePng(encodePng(d.png, d.dpi));
	ASSERT_TRUE(png.ok);
	EXPECT_NEAR(png.ppm, 1000.0 / 0.1, 1.0);
	const double mmPerPx = 0.1;
	auto grey = [&](const Eigen::Vector2d &rz) {
		const int x = static_cast<int>((d.axisXMm - rz.x()) / mmPerPx),
			  y = static_cast<int>((d.topYMm - rz.y()) / mmPerPx);
		return int(png.pixel(x, y)[0]);
	};
	const TrueSection t = trueSection(kJar);
	size_t inside = 0, insideBlack = 0, beside = 0, besideWhite = 0;
	for (size_t k = 0; k < t.exterior.size(); k += 20) {
		const double z = t.exterior[k].y();
		if (z < kJar.z0 + 14.0 || z > kJar.z1 - 1.0)
			continue;
		const Eigen::Vector2d e = t.exterior[k], i = t.interior[k],
				      n = (e - i).normalized();
		/* Inside the wall, at least 0.4 mm from its faces. */
		for (double f = 0.1; f <= 0.9; f += 0.1) {
			const Eigen::Vector2d p = i + f * (e - i);
			if (std::min((p - e).norm(), (p - i).norm()) < 0.4)
				continue;
			inside++;
			insideBlack += grey(p) < 60;
		}
		/* Beside it, 0.5 to 3 mm off either face (below the rim's line). */
		if (z > kJar.z1 - 5.0)
			continue;
		for (double off : {0.5, 1.0, 2.0, 3.0}) {
			beside += 2;
			besideWhite += (grey(e + off * n) > 200) + (grey(i - off * n) > 200);
		}
	}
	ASSERT_GT(inside, 200u);
	std::printf("profile.png: %.4f of the section's samples black, %.4f beside it white\n",
	    double(insideBlack) / inside, double(besideWhite) / beside);
	EXPECT_GT(double(insideBlack) / inside, 0.995);
	EXPECT_GT(double(besideWhite) / beside, 0.99);
}

TEST(ProfileDrawing, AWholeVesselWithOneFaceIsDrawnAsItsExteriorLine)
{
	/* The outer wall of a whole vessel scanned from outside: no section to fill. */
	cloud::SherdSpec spec;
	spec.radius = jarRadius;
	spec.z0Mm = 90;
	spec.z1Mm = 140;
	spec.arcDeg = 360;
	spec.thicknessMm = 0;
	spec.points = 80000;
	spec.noiseMm = 0.02;
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	const SherdRecord rec = recordSherd(s.cloud, trueAxis(s));
	ASSERT_TRUE(rec.status.ok()) << rec.status.message();
	EXPECT_FALSE(rec.fragment);
	EXPECT_FALSE(rec.twoFaces);
	ASSERT_TRUE(rec.rim);
	EXPECT_NEAR(rec.rimEve, 1.0, 1e-9);
	EXPECT_LT(std::abs(rec.rimDiameterMm - 104.0) / 104.0, 0.01);
	const ProfileDrawing d = drawProfile(rec);
	EXPECT_TRUE(svgPath(d.svg, "section").empty());
	const std::vector<Eigen::Vector2d> line = svgPath(d.svg, "exterior");
	ASSERT_GT(line.size(), 20u);
	double worst = 0.0;
	std::vector<Eigen::Vector2d> truth;
	for (int k = 0; k <= 2000; k++) {
		const double z = 90.0 + 50.0 * k / 2000.0;
		truth.emplace_back(jarRadius(z), z);
	}
	for (const auto &p : line)
		worst = std::max(
		    worst, distanceToPolyline({d.axisXMm - p.x(), d.topYMm - p.y()}, truth));
	EXPECT_LT(worst, 0.2);
	EXPECT_NE(d.note.find("exterior line alone"), std::string::npos);
	EXPECT_NE(d.svg.find("exterior line alone"), std::string::npos);
}

TEST(SherdRecord, OrientationRimUpInputOrFlipped)
{
	const cloud::SyntheticSherd s = rimSherd(kBowl, 9);
	/* Rim at the top of the given axis: kept, "rim". */
	AxisResult up = trueAxis(s);
	EXPECT_EQ(orientAxis(s.cloud.points, up, false), Orientation::Rim);
	EXPECT_LT((up.direction - s.axisDirection).norm(), 1e-12);
	/* Given upside down: turned rim up. */
	AxisResult down = trueAxis(s);
	down.direction = -down.direction;
	EXPECT_EQ(orientAxis(s.cloud.points, down, false), Orientation::Rim);
	EXPECT_LT((down.direction - s.axisDirection).norm(), 1e-12);
	/* The origin on the same line, level with the lowest point along the new direction. */
	double lowest = 1e300;
	for (const auto &p : s.cloud.points)
		lowest = std::min(lowest, (p.cast<double>() - down.origin).dot(down.direction));
	EXPECT_NEAR(lowest, 0.0, 1e-6);
	const Eigen::Vector3d off = down.origin - s.axisPoint;
	EXPECT_LT((off - off.dot(s.axisDirection) * s.axisDirection).norm(), 1e-6);
	/* --flip turns it over. */
	AxisResult flipped = trueAxis(s);
	EXPECT_EQ(orientAxis(s.cloud.points, flipped, true), Orientation::Flipped);
	EXPECT_LT((flipped.direction + s.axisDirection).norm(), 1e-12);
	/* A whole vessel keeps the input's +Z even with its rim at the bottom. */
	cloud::SherdSpec spec = specOf(kJar, 2);
	spec.arcDeg = 360;
	const cloud::SyntheticSherd whole = cloud::makeSherd(spec);
	AxisResult w = trueAxis(whole);
	w.direction = -w.direction;
	EXPECT_EQ(orientAxis(whole.cloud.points, w, false), Orientation::Input);
	EXPECT_LT((w.direction + whole.axisDirection).norm(), 1e-12);
}

TEST(SherdRecord, TheAxisStageTurnsARimSherdRimUpOrOverWithFlip)
{
	/* The unfolding's axis stage (Unfolder::run): a rim sherd given upside down with the true
	 * axis is turned rim up; flip turns it over; a body sherd keeps the input's +Z. (The
	 * sherd's development itself is issue 19 item 3: only the axis stage's decision is checked
	 * here.) */
	const cloud::SyntheticSherd s = rimSherd(kBowl, 13);
	UnfoldOptions options;
	options.axis.mode = AxisMode::Given;
	options.axis.point = s.axisPoint;
	options.axis.direction = -s.axisDirection;
	const UnfoldResult up = unfoldCloud(s.cloud, options);
	EXPECT_EQ(up.orientation, Orientation::Rim);
	EXPECT_GT(up.axis.direction.dot(s.axisDirection), 0.999999);
	options.flip = true;
	const UnfoldResult over = unfoldCloud(s.cloud, options);
	EXPECT_EQ(over.orientation, Orientation::Flipped);
	EXPECT_LT(over.axis.direction.dot(s.axisDirection), -0.999999);
	cloud::SyntheticSherd body = cloud::makeSherd(specOf(kBowl, 8));
	cutSherd(body, [](double th, double z) {
		return z < 55.0 + 3.0 * std::sin(11.0 * th) || z > 74.0 + 3.0 * std::cos(8.0 * th);
	});
	UnfoldOptions bo;
	bo.axis.mode = AxisMode::Given;
	bo.axis.point = body.axisPoint;
	bo.axis.direction = body.axisDirection;
	const UnfoldResult b = unfoldCloud(body.cloud, bo);
	EXPECT_EQ(b.orientation, Orientation::Input);
	EXPECT_GT(b.axis.direction.dot(body.axisDirection), 0.999999);
}

TEST(SherdRecord, TheMetadataHasTheRimFieldsOnlyWithARim)
{
	/* unfoldMetadata's "sherd" for a rim sherd and a body sherd (a minimal unfolding result:
	 * one control point). */
	UnfoldResult r;
	r.controlPoints = {Eigen::Vector3d::Zero()};
	r.developedControlPoints = {Eigen::Vector2d::Zero()};
	r.developedControlPointsLeft = {Eigen::Vector2d::Zero()};
	r.orientation = Orientation::Rim;
	const cloud::SyntheticSherd s = rimSherd(kBowl, 17);
	ProfileOutput rim;
	rim.record = recordSherd(s.cloud, trueAxis(s));
	ASSERT_TRUE(rim.record.rim);
	const nlohmann::json m = unfoldMetadata({}, r, {}, {}, &rim);
	EXPECT_EQ(m["orientation"], "rim");
	const nlohmann::json &sh = m["sherd"];
	EXPECT_NEAR(sh["arc_deg"].get<double>(), 60.0, 1.0);
	EXPECT_LT(std::abs(sh["rim_diameter_mm"].get<double>() - 160.0), 1.6);
	EXPECT_NEAR(sh["rim_eve"].get<double>(), 1.0 / 6.0, 0.005);
	EXPECT_TRUE(sh.contains("rim_diameter_sd_mm"));
	EXPECT_NEAR(sh["thickness_mm"]["median"].get<double>(), 6.0, 0.3);
	EXPECT_LE(
	    sh["thickness_mm"]["min"].get<double>(), sh["thickness_mm"]["median"].get<double>());
	EXPECT_GE(
	    sh["thickness_mm"]["max"].get<double>(), sh["thickness_mm"]["median"].get<double>());
	/* The lower break wanders 4 to 12 mm above z0; the interior's lip is level with the rim. */
	EXPECT_GT(sh["height_mm"].get<double>(), 30.0 - 12.5);
	EXPECT_LT(sh["height_mm"].get<double>(), 30.0 - 3.5);
	const auto &f = sh["faces"];
	EXPECT_EQ(
	    f["exterior"].get<size_t>() + f["interior"].get<size_t>() + f["break"].get<size_t>(),
	    s.cloud.size());
	EXPECT_GT(f["interior"].get<size_t>(), s.counts[1] * 95 / 100);

	cloud::SyntheticSherd body = cloud::makeSherd(specOf(kBowl, 8));
	cutSherd(body, [](double th, double z) {
		return z < 55.0 + 3.0 * std::sin(11.0 * th) || z > 74.0 + 3.0 * std::cos(8.0 * th);
	});
	ProfileOutput none;
	none.record = recordSherd(body.cloud, trueAxis(body));
	ASSERT_TRUE(none.record.status.ok());
	r.orientation = Orientation::Input;
	const nlohmann::json mb = unfoldMetadata({}, r, {}, {}, &none);
	EXPECT_EQ(mb["orientation"], "input");
	ASSERT_TRUE(mb.contains("sherd"));
	EXPECT_TRUE(mb["sherd"].contains("arc_deg"));
	for (const char *key : {"rim_diameter_mm", "rim_diameter_sd_mm", "rim_eve"})
		EXPECT_FALSE(mb["sherd"].contains(key)) << key;
}

TEST(SherdRecord, AWholeVesselsUnfoldingWritesItsProfileDrawing)
{
	/* The outer wall of a whole vessel (a jar's neck and rim) unfolded about Z: profile.svg and
	 * profile.png beside the development, the rim all around (EVE 1), the input's +Z. */
	cloud::SherdSpec spec;
	spec.radius = jarRadius;
	spec.z0Mm = 90;
	spec.z1Mm = 140;
	spec.arcDeg = 360;
	spec.thicknessMm = 0;
	spec.points = 80000;
	spec.noiseMm = 0.02;
	spec.normals = false;
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	UnfoldOptions options;
	options.axis.mode = AxisMode::GivenZ;
	relicscan::test::TempDir dir;
	for (bool flip : {false, true}) {
		SCOPED_TRACE(flip);
		options.flip = flip;
		const std::filesystem::path out = dir.path() / (flip ? "flipped" : "upright");
		StagedDir staged;
		ASSERT_TRUE(staged.open(out).ok());
		nlohmann::json meta;
		const Status st = unfoldToFolder(s.cloud, {}, options, staged.path(), &meta);
		ASSERT_TRUE(st.ok()) << st.message();
		ASSERT_TRUE(staged.commit().ok());
		EXPECT_EQ(meta["orientation"], flip ? "flipped" : "input");
		ASSERT_TRUE(meta.contains("sherd")) << meta["profile"].dump();
		EXPECT_FALSE(meta["sherd"]["fragment"].get<bool>());
		EXPECT_NEAR(meta["sherd"]["arc_deg"].get<double>(), 360.0, 0.5);
		/* Both of this open neck's edges are level circles: upside down, its lower edge
		 * (121.5 mm across) is the rim at the top. */
		const double diameter = flip ? 2.0 * jarRadius(90.0) : 2.0 * jarRadius(140.0);
		EXPECT_NEAR(meta["sherd"]["rim_eve"].get<double>(), 1.0, 1e-9);
		EXPECT_LT(std::abs(meta["sherd"]["rim_diameter_mm"].get<double>() - diameter),
		    0.01 * diameter);
		const relicscan::unfold::test::DecodedPng png
		    = relicscan::unfold::test::readPng(out / "profile.png");
		ASSERT_TRUE(png.ok);
		EXPECT_NEAR(png.ppm, 10000.0, 1.0);
		std::ifstream in(out / "profile.svg");
		const std::string svg((std::istreambuf_iterator<char>(in)), {});
		EXPECT_NE(svg.find("exterior line alone"), std::string::npos);
		EXPECT_GT(svgPath(svg, "exterior").size(), 20u);
	}
}
