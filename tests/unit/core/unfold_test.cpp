#include <array>
#include <cmath>

#include <gtest/gtest.h>

#include "relicscan/unfold/prime_meridian.h"
#include "relicscan/unfold/raster.h"
#include "relicscan/unfold/unfold.h"
#include "synthetic_relic.h"

using namespace relicscan;
using namespace relicscan::unfold;
using relicscan::test::makeRelic;
using relicscan::test::RelicSpec;

namespace {

struct Errors {
	double xyRms = 0.0, dRms = 0.0;
	size_t count = 0;
};

/* Developed (x, y) against the exact development (rho(s) * theta, s) and D against the true
 * relief, over the outer-wall points whose angle from the meridian is below maxAngle (the seam
 * at +-180 degrees belongs to either side). */
Errors compare(const test::SyntheticRelic &relic, const UnfoldResult &r, double rotateRad = 0.0,
	       double maxAngle = M_PI - 0.05)
{
	Errors e;
	double sxy = 0, sd = 0;
	for (size_t k = 0; k < relic.theta.size(); k++) {
		if (relic.inner[k])
			continue;
		const double rel = std::remainder(relic.theta[k] - rotateRad, 2 * M_PI);
		if (std::abs(rel) > maxAngle)
			continue;
		const double tx = relic.radiusAt[k] * rel, ty = relic.s[k];
		sxy += (r.x[k] - tx) * (r.x[k] - tx) + (r.y[k] - ty) * (r.y[k] - ty);
		sd += (r.d[k] - relic.relief[k]) * (r.d[k] - relic.relief[k]);
		e.count++;
	}
	e.xyRms = std::sqrt(sxy / e.count);
	e.dRms = std::sqrt(sd / e.count);
	return e;
}

UnfoldOptions fine(AxisMode axis = AxisMode::GivenZ)
{
	UnfoldOptions o;
	o.rows = 40;
	o.cols = 120;
	o.axis.mode = axis;
	return o;
}

/* A tuna can: 86 mm across, 33 mm tall, its base and lid recessed 3 mm inside the wall. */
cloud::SyntheticRelic recessedCan()
{
	return makeRelic({.radius = [](double) { return 43.0; },
			  .heightMm = 33.0,
			  .points = 150000,
			  .baseRadiusMm = 43.0,
			  .lidRadiusMm = 43.0,
			  .endInsetMm = 3.0});
}

/* Round bumps of the given height (mm) and radius (mm) at the given angles, half-way up. */
std::function<double(double, double)> bumps(std::vector<double> anglesDeg, double height,
					    double radiusMm, double surfaceRadius, double zc)
{
	return [=](double th, double z) {
		double v = 0.0;
		for (double a : anglesDeg) {
			const double dx = std::remainder(th - a * M_PI / 180.0, 2 * M_PI) * surfaceRadius;
			const double dz = z - zc;
			const double q = (dx * dx + dz * dz) / (radiusMm * radiusMm);
			if (q < 1.0)
				v += height * 0.5 * (1.0 + std::cos(M_PI * std::sqrt(q)));
		}
		return v;
	};
}

double vaseRadius(double z)
{
	return 40.0 + 8.0 * std::sin(M_PI * z / 120.0);
}

} // namespace

TEST(Unfold, CylinderDevelopsExactly)
{
	auto relic = makeRelic({.radius = [](double) { return 50.0; }, .heightMm = 120.0});
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e.dRms, 0.05) << "mm";
	/* A cylinder develops without stretch along rows or meridians. */
	EXPECT_LT(r.distortionSummary.meridianMax, 1.001);
	EXPECT_NEAR(r.distortionSummary.rowMax, 1.0, 1e-3);
}

TEST(Unfold, ConeDevelopsExactly)
{
	auto relic = makeRelic({.radius = [](double z) { return 55.0 - 30.0 * z / 120.0; }, .heightMm = 120.0});
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e.dRms, 0.05) << "mm";
	/* The paper's map keeps rows, so meridians away from the prime one are sheared. */
	EXPECT_GT(r.distortionSummary.meridianMax, 1.05);
}

TEST(Unfold, VaseWithReliefRecoversRelief)
{
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 300000,
				.relief = bumps({70, 150, 230, 300}, 0.4, 8.0, 46.0, 60.0)});
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e.dRms, 0.05) << "mm";
	EXPECT_NEAR(r.maxAbsD, 0.4, 0.05);
}

TEST(Unfold, InnerWallIsIgnored)
{
	auto relic = makeRelic({.radius = vaseRadius, .heightMm = 120.0, .points = 300000, .innerWallMm = 4.0});
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e.dRms, 0.05) << "mm";
	/* Inner-wall points lie about a wall thickness inside. */
	double sum = 0;
	size_t n = 0;
	for (size_t k = 0; k < relic.inner.size(); k++)
		if (relic.inner[k]) {
			sum += r.d[k];
			n++;
		}
	EXPECT_NEAR(sum / n, -4.0, 0.1);
}

TEST(Unfold, RotationMovesFeatureToMeridian)
{
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 200000,
				.relief = bumps({60}, 0.5, 6.0, 48.0, 60.0)});
	UnfoldOptions o;
	o.axis.mode = AxisMode::GivenZ;
	auto featureX = [&](const UnfoldResult &r) {
		double sx = 0;
		size_t n = 0;
		for (size_t k = 0; k < relic.relief.size(); k++)
			if (relic.relief[k] > 0.35) {
				sx += r.x[k];
				n++;
			}
		return sx / n;
	};
	Unfolder unfolder;
	unfolder.setCloud(relic.cloud);
	auto r0 = unfolder.run(o);
	ASSERT_TRUE(r0.status.ok()) << r0.status.message();
	EXPECT_NEAR(featureX(r0), 48.0 * 60.0 * M_PI / 180.0, 0.5); // rho * theta
	o.rotateDeg = 60.0;
	auto r1 = unfolder.run(o);
	ASSERT_TRUE(r1.status.ok());
	EXPECT_NEAR(featureX(r1), 0.0, 0.3);
	/* The cached re-run equals a fresh unfolding. */
	auto fresh = unfoldCloud(relic.cloud, o);
	double maxDiff = 0;
	for (size_t k = 0; k < fresh.x.size(); k++)
		maxDiff = std::max({maxDiff, std::abs(double(fresh.x[k] - r1.x[k])),
				    std::abs(double(fresh.d[k] - r1.d[k]))});
	EXPECT_LT(maxDiff, 1e-4);
}

TEST(Unfold, FilterKeepsTheGammaRange)
{
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 200000,
				.relief = bumps({90, 200}, 0.5, 8.0, 47.0, 60.0)});
	UnfoldOptions o = fine(); // fine columns: the chords' sag stays far below the relief
	o.filterLo = 0.5;
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	/* Truth: the points whose relief is at least half the highest. Dmax leaves out the farthest
	 * 20 points (filter.h; 10 before, 1 in 20,000): 0.489 mm (0.493 before) on the bump's 0.5,
	 * 670 points kept against 634 (664 before). */
	size_t truth = 0;
	for (double v : relic.relief)
		truth += v >= 0.25;
	EXPECT_NEAR(static_cast<double>(r.pointsKept), static_cast<double>(truth), 0.06 * truth);
	size_t count = 0;
	for (size_t k = 0; k < r.kept.size(); k++) {
		count += r.kept[k];
		EXPECT_EQ(r.kept[k] != 0, r.gamma[k] >= 0.5f);
	}
	EXPECT_EQ(count, r.pointsKept);
}

TEST(Unfold, SplitByMeridianGivesEqualSegments)
{
	auto relic = makeRelic({.radius = [](double z) { return 30.0 + 0.004 * z * z; }, .heightMm = 100.0});
	UnfoldOptions o = fine();
	o.rows = 10;
	o.split = SplitMode::Meridian;
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const int stride = r.cols + 1;
	std::vector<double> seg;
	for (int i = 0; i < r.rows; i++)
		seg.push_back((r.controlPointsAligned[(i + 1) * stride] - r.controlPointsAligned[i * stride]).norm());
	for (double s : seg)
		EXPECT_NEAR(s, seg[0], 0.02);
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.3);
}

TEST(Unfold, CylinderAndConeMethods)
{
	auto cone = makeRelic({.radius = [](double z) { return 55.0 - 30.0 * z / 120.0; }, .heightMm = 120.0, .points = 100000});
	UnfoldOptions o;
	o.axis.mode = AxisMode::GivenZ;
	o.method = Method::Cone;
	auto r = unfoldCloud(cone.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	/* A true cone development is an isometry: distances from the apex are kept, and the angle
	 * theta maps to theta * sin(half apex angle). */
	const double b = -30.0 / 120.0, L = std::sqrt(1 + b * b), zApex = 55.0 / 30.0 * 120.0;
	const double rhoLow = zApex * L; // slant distance of the base rim from the apex
	double err = 0;
	for (size_t k = 0; k < cone.theta.size(); k++) {
		if (std::abs(cone.theta[k]) > 3.0)
			continue;
		const double rho = (zApex - cone.z[k]) * L, psi = cone.theta[k] * std::abs(b) / L;
		err = std::max({err, std::abs(r.x[k] - rho * std::sin(psi)),
				std::abs(r.y[k] - (rhoLow - rho * std::cos(psi)))});
		ASSERT_LT(std::abs(r.d[k]), 0.01);
	}
	EXPECT_LT(err, 0.05);

	auto cyl = makeRelic({.radius = [](double) { return 40.0; }, .heightMm = 80.0, .points = 50000});
	o.method = Method::Cylinder;
	auto c = unfoldCloud(cyl.cloud, o);
	ASSERT_TRUE(c.status.ok());
	double maxErr = 0;
	for (size_t k = 0; k < cyl.theta.size(); k++)
		maxErr = std::max({maxErr, std::abs(c.x[k] - 40.0 * cyl.theta[k]), std::abs(c.y[k] - cyl.z[k])});
	EXPECT_LT(maxErr, 0.05);
}

TEST(Unfold, CenterlineGuideFollowsBentRelic)
{
	/* A tube bent in the XZ plane: its centre line x = c(z); sections perpendicular to it. */
	auto straight = makeRelic({.radius = [](double) { return 25.0; }, .heightMm = 120.0, .points = 150000});
	cloud::PointCloud bent = straight.cloud;
	const double k = 0.0015; // centre line x = k (z - 60)^2: a gentle bend
	for (auto &p : bent.points) {
		const double z = p.z();
		p.x() += static_cast<float>(k * (z - 60.0) * (z - 60.0));
	}
	UnfoldOptions o;
	o.axis.mode = AxisMode::GivenZ;
	o.rows = 30;
	o.cols = 72;
	o.guide = GuideMode::Centerline;
	auto r = unfoldCloud(bent, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	/* The sections follow the bend: each section's control points surround the centre line. */
	const int stride = r.cols + 1;
	double worst = 0;
	for (int i = 1; i < r.rows; i++) {
		Eigen::Vector3d c = Eigen::Vector3d::Zero();
		for (int j = 0; j < r.cols; j++)
			c += r.controlPointsAligned[i * stride + j];
		c /= r.cols;
		worst = std::max(worst, std::abs(c.x() - k * (c.z() - 60.0) * (c.z() - 60.0)));
	}
	EXPECT_LT(worst, 0.5);
	/* The relief stays near zero: the tube is developed, not its bend. */
	double sd = 0;
	for (float d : r.d)
		sd += double(d) * d;
	EXPECT_LT(std::sqrt(sd / r.d.size()), 0.3);
}

TEST(Unfold, OptionsOutOfRangeAreRejected)
{
	auto relic = makeRelic({.radius = [](double) { return 30.0; }, .heightMm = 50.0, .points = 5000});
	UnfoldOptions o;
	o.rows = 0;
	EXPECT_EQ(unfoldCloud(relic.cloud, o).status.code(), StatusCode::InvalidArgument);
	o.rows = 1001;
	EXPECT_NE(unfoldCloud(relic.cloud, o).status.message().find("rows"), std::string::npos);
	o = {};
	o.cols = 2;
	EXPECT_NE(unfoldCloud(relic.cloud, o).status.message().find("cols"), std::string::npos);
	o = {};
	o.filterLo = 0.8;
	o.filterHi = 0.2;
	EXPECT_NE(unfoldCloud(relic.cloud, o).status.message().find("filter"), std::string::npos);
	o = {};
	o.filterHi = 1.5;
	EXPECT_EQ(unfoldCloud(relic.cloud, o).status.code(), StatusCode::InvalidArgument);
	cloud::PointCloud tiny;
	tiny.points.assign(20, Eigen::Vector3f(1, 2, 3));
	EXPECT_EQ(unfoldCloud(tiny, UnfoldOptions{}).status.code(), StatusCode::TooFewPoints);
}


TEST(Unfold, NormalsSeparateAThinInnerWall)
{
	/* An inner wall only 1 mm inside (closer than the wall gap the geometry alone can tell),
	 * told apart by its normals, which face the axis. */
	auto relic = makeRelic({.radius = [](double) { return 40.0; }, .heightMm = 80.0, .points = 120000, .innerWallMm = 1.0});
	for (size_t k = 0; k < relic.cloud.size(); k++) {
		const double th = relic.theta[k];
		const float sign = relic.inner[k] ? -1.0f : 1.0f;
		relic.cloud.normals.emplace_back(sign * std::cos(th), sign * std::sin(th), 0.0f);
	}
	UnfoldOptions o = fine();
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const int stride = r.cols + 1;
	double worst = 0;
	for (int i = 0; i <= r.rows; i++)
		for (int j = 0; j < r.cols; j++) {
			const auto &p = r.controlPointsAligned[i * stride + j];
			worst = std::max(worst, std::abs(std::hypot(p.x(), p.y()) - 40.0));
		}
	EXPECT_LT(worst, 0.05); // on the outer wall (without the normals: 1.16 mm off, between the walls)
}

namespace {

/* The decorated jar of the issue: the demo's profile, incised bands and a zig-zag ridge, 0.5 mm. */
double jarRadius(double z)
{
	return 45.0 + 12.0 * std::sin(M_PI * z / 160.0) - 4.0 * std::exp(-std::pow((z - 150.0) / 8.0, 2));
}

double jarRelief(double th, double z)
{
	double v = 0.0;
	for (double zc : {40.0, 46.0, 120.0})
		v -= 0.4 * std::exp(-std::pow((z - zc) / 1.0, 2));
	const double phase = std::fmod(th / (2 * M_PI) * 18.0 + 18.0, 1.0);
	const double zz = 70.0 + 30.0 * (phase < 0.5 ? 2 * phase : 2 - 2 * phase);
	v += 0.5 * std::exp(-std::pow((z - zz) / 1.5, 2));
	return v;
}

/* The relief against the truth over the outer wall: Pearson correlation, and the RMS of the
 * difference once its median (a constant offset of the smooth surface) is taken out. */
struct ReliefFit {
	double correlation = 0.0, shapeRmsMm = 0.0;
};

ReliefFit reliefFit(const test::SyntheticRelic &relic, const std::vector<float> &relief, double zLo = 5.0,
		    double zHi = 1e9)
{
	std::vector<double> diff;
	double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
	size_t n = 0;
	for (size_t k = 0; k < relief.size() && k < relic.part.size(); k++) {
		if (relic.part[k] != static_cast<uint8_t>(cloud::RelicPart::Wall) || relic.z[k] < zLo || relic.z[k] > zHi)
			continue;
		const double a = relief[k], b = relic.relief[k];
		sa += a;
		sb += b;
		saa += a * a;
		sbb += b * b;
		sab += a * b;
		n++;
		diff.push_back(a - b);
	}
	ReliefFit f;
	const double cov = sab / n - sa / n * sb / n, va = saa / n - sa / n * sa / n, vb = sbb / n - sb / n * sb / n;
	f.correlation = cov / std::sqrt(va * vb);
	std::vector<double> sorted = diff;
	std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
	const double med = sorted[sorted.size() / 2];
	double ss = 0;
	for (double d : diff)
		ss += (d - med) * (d - med);
	f.shapeRmsMm = std::sqrt(ss / diff.size());
	return f;
}

} // namespace

TEST(Unfold, ReliefToTheSmoothSurfaceShowsNoGrid)
{
	/* D to the flat patches carries their chord sag R (1 - cos(pi / c)) (0.19 mm at R = 50 mm,
	 * c = 36); the relief to the smooth surface does not, at the default grid and a fine one. */
	auto relic = makeRelic({.radius = jarRadius, .heightMm = 160.0, .points = 400000, .relief = jarRelief});
	for (auto [rows, cols] : {std::pair{20, 36}, std::pair{40, 120}}) {
		UnfoldOptions o;
		o.axis.mode = AxisMode::GivenZ;
		o.rows = rows;
		o.cols = cols;
		auto r = unfoldCloud(relic.cloud, o);
		ASSERT_TRUE(r.status.ok()) << r.status.message();
		ASSERT_EQ(r.relief.size(), relic.cloud.size());
		const ReliefFit f = reliefFit(relic, r.relief);
		EXPECT_GT(f.correlation, 0.98) << rows << " x " << cols;
		EXPECT_LT(f.shapeRmsMm, 0.03) << rows << " x " << cols;
		/* The development near the meridian. */
		Errors e = compare(relic, r, 0.0, 30.0 * M_PI / 180.0);
		EXPECT_LT(e.xyRms, 0.1) << rows << " x " << cols;
		const ReliefFit patch = reliefFit(relic, r.d);
		RecordProperty("relief_corr_" + std::to_string(cols), std::to_string(f.correlation));
		std::printf("%d x %d: relief corr %.4f shape rms %.4f mm; D corr %.4f rms %.4f mm; xy(30deg) %.4f mm\n",
			    rows, cols, f.correlation, f.shapeRmsMm, patch.correlation, patch.shapeRmsMm, e.xyRms);
	}
}

TEST(Unfold, GammaIgnoresAStrayPointAndTheInnerWall)
{
	/* Paper eq. (6): gamma = |D| / Dmax. One stray point 30 mm out and an inner wall 4 mm in must
	 * not set Dmax: the filter 0.5:1 still keeps the upper half of the decoration. */
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 200000,
				.relief = bumps({90, 200}, 0.5, 8.0, 47.0, 60.0),
				.innerWallMm = 4.0});
	relic.cloud.points.emplace_back(vaseRadius(60.0) + 30.0, 0.0f, 60.0f);
	UnfoldOptions o = fine();
	o.filterLo = 0.5;
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_NEAR(r.gammaDmaxMm, 0.5, 0.05);
	size_t truth = 0;
	for (size_t k = 0; k < relic.relief.size(); k++)
		truth += !relic.inner[k] && relic.relief[k] >= 0.25;
	size_t keptWall = 0;
	for (size_t k = 0; k < relic.relief.size(); k++)
		keptWall += !relic.inner[k] && r.kept[k];
	/* D holds the patches' small sag (0.01 mm at 120 columns) besides the relief: 8 %. */
	EXPECT_NEAR(static_cast<double>(keptWall), static_cast<double>(truth), 0.08 * truth);
}

TEST(Unfold, PointsBeyondTheFirstAndLastRowsExtrapolate)
{
	/* A cylinder whose rim and foot are uneven: the prime meridian (angle 0) is the shortest, so
	 * the rows span z = 8 .. 96 and the points above and below them must extrapolate (y = z - 8),
	 * not be squashed onto the first and last rows. */
	auto full = makeRelic({.radius = [](double) { return 40.0; }, .heightMm = 104.0, .points = 200000});
	test::SyntheticRelic relic;
	for (size_t k = 0; k < full.cloud.size(); k++) {
		const double th = full.theta[k], z = full.z[k];
		if (z > 100.0 - 4.0 * std::cos(th) || z < 4.0 + 4.0 * std::cos(th))
			continue;
		relic.cloud.points.push_back(full.cloud.points[k]);
		relic.theta.push_back(th);
		relic.z.push_back(z);
	}
	UnfoldOptions o;
	o.axis.mode = AxisMode::GivenZ;
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const double z0 = r.controlPointsAligned[0].z();
	EXPECT_NEAR(z0, 8.0, 0.3);
	double worst = 0.0;
	size_t beyond = 0;
	for (size_t k = 0; k < relic.z.size(); k++) {
		const double zr = relic.z[k];
		if (zr > z0 && zr < r.controlPointsAligned[r.rows * (r.cols + 1)].z())
			continue;
		if (std::abs(relic.theta[k]) > 2.5)
			continue;
		beyond++;
		worst = std::max(worst, std::abs(r.y[k] - (zr - z0)));
	}
	EXPECT_GT(beyond, 1000u);
	EXPECT_LT(worst, 0.2) << "mm, over " << beyond << " points beyond the rows";
}

TEST(Unfold, SplitByMeridianDevelopsAFlatBaseInOrder)
{
	/* A cup: a wall of radius 40 mm, 60 mm tall, on a flat base with a raised mark (0.4 mm,
	 * outward is down there). Split along the meridian, rows run across the base from its centre
	 * (y = r) and up the wall (y = 40 + z); D and the relief of the mark are positive. */
	auto cup = makeRelic({.radius = [](double) { return 40.0; }, .heightMm = 60.0, .points = 150000,
			      .baseRadiusMm = 40.0});
	auto mark = [](double x, double y) {
		const double q = (std::pow(x - 15.0, 2) + y * y) / 36.0;
		return q < 1.0 ? 0.4 * 0.5 * (1.0 + std::cos(M_PI * std::sqrt(q))) : 0.0;
	};
	for (size_t k = 0; k < cup.cloud.size(); k++)
		if (cup.part[k] == static_cast<uint8_t>(cloud::RelicPart::Base)) {
			auto &p = cup.cloud.points[k];
			const double h = mark(p.x(), p.y());
			p.z() -= static_cast<float>(h);
			cup.relief[k] = h;
		}
	UnfoldOptions o = fine();
	o.rows = 30;
	o.cols = 72;
	o.split = SplitMode::Meridian;
	auto r = unfoldCloud(cup.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	double sd = 0, srel = 0, sxy = 0;
	size_t nm = 0, nxy = 0;
	for (size_t k = 0; k < cup.cloud.size(); k++) {
		const bool base = cup.part[k] == static_cast<uint8_t>(cloud::RelicPart::Base);
		if (base && cup.relief[k] > 0.3) {
			sd += r.d[k] - cup.relief[k];
			srel += r.relief[k] - cup.relief[k];
			nm++;
		}
		if (std::abs(cup.theta[k]) > 30.0 * M_PI / 180.0)
			continue;
		const double rr = std::hypot(cup.cloud.points[k].x(), cup.cloud.points[k].y());
		const double tx = (base ? rr : 40.0) * cup.theta[k], ty = base ? rr : 40.0 + cup.z[k];
		if (base && rr < 5.0)
			continue; // the centre: rows of a few mm around it
		sxy += std::pow(r.x[k] - tx, 2) + std::pow(r.y[k] - ty, 2);
		nxy++;
	}
	ASSERT_GT(nm, 100u);
	EXPECT_NEAR(sd / nm, 0.0, 0.05) << "D of the mark (mean error, mm)";
	EXPECT_NEAR(srel / nm, 0.0, 0.05) << "relief of the mark (mean error, mm)";
	EXPECT_LT(std::sqrt(sxy / nxy), 0.3) << "developed (x, y) RMS within 30 degrees, mm";
	/* In order: each row's P_i0 further out across the base or further up the wall (a row on
	 * the corner), the first on the axis. */
	const int stride = r.cols + 1;
	auto rOf = [&](int i) { return std::hypot(r.controlPointsAligned[i * stride].x(), r.controlPointsAligned[i * stride].y()); };
	EXPECT_LT(rOf(0), 0.01);
	for (int i = 0; i < r.rows; i++) {
		const double dr = rOf(i + 1) - rOf(i);
		const double dz = r.controlPointsAligned[(i + 1) * stride].z() - r.controlPointsAligned[i * stride].z();
		EXPECT_GT(std::max(dr, dz), 1.0) << "row " << i;
		EXPECT_GT(std::min(dr, dz), -0.5) << "row " << i; // the spline's ripple on the wall: 0.24 mm
	}
	std::printf("cup split by meridian: mark D error %.4f mm, relief error %.4f mm, xy rms (30 deg) %.3f mm\n", sd / nm,
		    srel / nm, std::sqrt(sxy / nxy));
}

TEST(Unfold, APlateIsSplitAlongItsMeridianByDefault)
{
	/* A plate: a flat base of radius 40 mm and a rim flaring out to 120 mm while rising 15 mm
	 * (10.6 degrees from flat). Without --split the rows follow the meridian (the whole rim runs
	 * flat: equal steps of height would stretch each row over 5 mm of rim per mm of height), in
	 * order from the axis; within 30 degrees of the meridian the development is the truth (x = r
	 * theta, y = r across the base, 40 + s up the rim). A bowl whose wall stands steeper keeps
	 * the guide's split (Unfold.SquatBowlWithBaseOffsetAndTilted). */
	const double slope = 80.0 / 15.0;
	auto plate = makeRelic({.radius = [slope](double z) { return 40.0 + slope * z; },
				.heightMm = 15.0,
				.points = 200000,
				.baseRadiusMm = 40.0});
	UnfoldOptions o = fine();
	auto r = unfoldCloud(plate.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.split, SplitMode::Meridian);
	const int stride = r.cols + 1;
	auto rOf = [&](int i) { return std::hypot(r.controlPointsAligned[i * stride].x(), r.controlPointsAligned[i * stride].y()); };
	EXPECT_LT(rOf(0), 0.01);
	for (int i = 0; i < r.rows; i++)
		EXPECT_GT(rOf(i + 1) - rOf(i), 1.0) << "row " << i;
	double sxy = 0;
	size_t nxy = 0;
	for (size_t k = 0; k < plate.cloud.size(); k++) {
		if (std::abs(plate.theta[k]) > 30.0 * M_PI / 180.0)
			continue;
		const bool base = plate.part[k] == static_cast<uint8_t>(cloud::RelicPart::Base);
		const double rr = std::hypot(plate.cloud.points[k].x(), plate.cloud.points[k].y());
		if (base && rr < 5.0)
			continue; // the centre: rows of a few mm around it
		const double tx = rr * plate.theta[k], ty = base ? rr : 40.0 + plate.s[k];
		sxy += std::pow(r.x[k] - tx, 2) + std::pow(r.y[k] - ty, 2);
		nxy++;
	}
	EXPECT_LT(std::sqrt(sxy / nxy), 0.3) << "developed (x, y) RMS within 30 degrees, mm";
	std::printf("plate: split %s, xy rms (30 deg) %.3f mm over %zu points\n", splitModeName(r.split), std::sqrt(sxy / nxy),
		    nxy);
}

TEST(Unfold, HandlesAreLeftOutAndTheMeridianMissesThem)
{
	/* A vase with two loop handles at 0 and 180 degrees: the default prime meridian runs
	 * through one. The wall develops as if they were not there, they are not drawn on it, and
	 * the relief of the decoration between them is found. */
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 300000,
				.relief = bumps({60, 120, 240, 300}, 0.5, 8.0, 46.0, 60.0),
				.handleAnglesDeg = {0.0, 180.0},
				.handleSpanMm = 60.0,
				.handleThicknessMm = 12.0});
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	size_t handle = 0, drawn = 0;
	std::vector<float> wallD;
	for (size_t k = 0; k < relic.part.size(); k++)
		if (relic.part[k] == static_cast<uint8_t>(cloud::RelicPart::Handle)) {
			handle++;
			drawn += r.kept[k];
		}
	ASSERT_GT(handle, 1000u);
	EXPECT_LT(static_cast<double>(drawn), 0.1 * handle) << drawn << " of " << handle << " handle points drawn";
	EXPECT_GT(r.appendagePoints, handle / 2);
	/* The wall's development, over the wall points. */
	test::SyntheticRelic wall;
	double sxy = 0, sxy30 = 0;
	size_t nxy = 0, nxy30 = 0;
	for (size_t k = 0; k < relic.part.size(); k++) {
		if (relic.part[k] != static_cast<uint8_t>(cloud::RelicPart::Wall) || std::abs(relic.theta[k]) > M_PI - 0.05)
			continue;
		const double e2 = std::pow(r.x[k] - relic.radiusAt[k] * relic.theta[k], 2) + std::pow(r.y[k] - relic.s[k], 2);
		sxy += e2;
		nxy++;
		if (std::abs(relic.theta[k]) < 30.0 * M_PI / 180.0) {
			sxy30 += e2;
			nxy30++;
		}
	}
	EXPECT_LT(std::sqrt(sxy / nxy), 0.3) << "mm RMS over the wall";
	EXPECT_LT(std::sqrt(sxy30 / nxy30), 0.1) << "mm RMS within 30 degrees of the meridian";
	const ReliefFit f = reliefFit(relic, r.relief);
	EXPECT_GT(f.correlation, 0.95);
	/* sections.png draws the handles in their own colour where they stand on the wall: the one
	 * on the meridian within 10 mm of x = 0 (its tube is 12 mm thick), the other at the seam
	 * (x = +-pi r, at least 125 mm out), none between them. */
	RasterOptions ro;
	ro.mmPerPx = 0.5;
	ro.relief = ro.relief16 = ro.distortion = false;
	const RasterResult img = renderImages(relic.cloud, r, ro);
	ASSERT_TRUE(img.status.ok()) << img.status.message();
	size_t onMeridian = 0, atSeam = 0, between = 0;
	for (int row = 0; row < img.sections.height; row++)
		for (int col = 0; col < img.sections.width; col++) {
			const uint8_t *px = img.sections.data.data() + 3 * (static_cast<size_t>(row) * img.sections.width + col);
			if (px[0] != kAppendageColour[0] || px[1] != kAppendageColour[1] || px[2] != kAppendageColour[2])
				continue;
			const double x = std::abs(img.x0 + (col + 0.5) * img.mmPerPx);
			(x < 10.0 ? onMeridian : x > 115.0 ? atSeam : between)++;
		}
	/* The meridian's handle stands on about 12 x 60 mm of wall: at least half of it coloured. */
	EXPECT_GT(static_cast<double>(onMeridian), 0.5 * 12.0 * 60.0 / (ro.mmPerPx * ro.mmPerPx));
	EXPECT_GT(atSeam, 0u);
	EXPECT_EQ(between, 0u);
	std::printf("handles: wall xy rms %.3f mm, within 30 deg %.3f mm, %zu of %zu handle points drawn, relief corr %.4f; "
		    "sections.png handle pixels %zu on the meridian, %zu at the seam, %zu between\n",
		    std::sqrt(sxy / nxy), std::sqrt(sxy30 / nxy30), drawn, handle, f.correlation, onMeridian, atSeam, between);
}

TEST(Unfold, OvalJarDevelopsToItsPerimeter)
{
	/* Hand-made pottery is rarely round: sections 15 % out of round (r = r(z) (1 + 0.075 cos 2 theta)).
	 * The developed width of the mid-height row is the section's perimeter. */
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 300000,
				.relief = bumps({45, 135, 225, 315}, 0.5, 8.0, 46.0, 60.0),
				.ovality = 0.075});
	UnfoldOptions o = fine();
	o.axis.mode = AxisMode::Auto;
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const int stride = r.cols + 1, mid = r.rows / 2;
	const double width = r.developedControlPoints[mid * stride + r.seamColumn].x() -
			     r.developedControlPointsLeft[mid * stride + r.seamColumn].x();
	const double zMid = r.controlPointsAligned[mid * stride].z();
	const double perimeter = vaseRadius(zMid) * (relic.sectionArc(M_PI) - relic.sectionArc(-M_PI));
	EXPECT_NEAR(width, perimeter, 0.02 * perimeter);
	const ReliefFit f = reliefFit(relic, r.relief);
	EXPECT_GT(f.correlation, 0.9);
	std::printf("oval: width %.2f mm, perimeter %.2f mm, relief corr %.4f\n", width, perimeter, f.correlation);
}

TEST(Unfold, SquatBowlWithBaseOffsetAndTilted)
{
	/* A bowl (rim 160 mm across, 45 mm tall) on a flat base of radius 40 mm, 5 mm off the origin
	 * and tilted 3 degrees, its axis estimated: the wall develops from where it leaves the base,
	 * no base point is in the development, and the base is drawn as its own image. */
	auto bowl = makeRelic({.radius = [](double z) {
				       const double f = 1.0 - z / 45.0;
				       return 40.0 + 40.0 * (1.0 - f * f);
			       },
			       .heightMm = 45.0,
			       .points = 250000,
			       .baseRadiusMm = 40.0});
	const Eigen::Matrix3d R =
		Eigen::AngleAxisd(3.0 * M_PI / 180.0, Eigen::Vector3d(2, -1, 0).normalized()).toRotationMatrix();
	const Eigen::Vector3d t(3.0, 4.0, 0.0);
	test::transformCloud(bowl.cloud, R, t);
	UnfoldOptions o = fine(AxisMode::Auto);
	auto r = unfoldCloud(bowl.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const Eigen::Vector3d trueDir = R * Eigen::Vector3d::UnitZ();
	const double axisDeg = std::acos(std::min(1.0, r.axis.direction.dot(trueDir))) * 180.0 / M_PI;
	EXPECT_LT(axisDeg, 0.1);
	const Eigen::Vector3d v = t - r.axis.origin;
	const double axisMm = (v - v.dot(r.axis.direction) * r.axis.direction).norm();
	EXPECT_LT(axisMm, 0.1);
	/* The prime meridian's angle in the bowl's own frame. */
	const Eigen::Vector3d p00 = R.transpose() * (r.controlPoints[0] - t);
	const double thetaM = std::atan2(p00.y(), p00.x());
	double sxy = 0, sxy30 = 0;
	size_t nxy = 0, nxy30 = 0, baseDrawn = 0, base = 0;
	for (size_t k = 0; k < bowl.part.size(); k++) {
		if (bowl.part[k] == static_cast<uint8_t>(cloud::RelicPart::Base)) {
			base++;
			baseDrawn += r.kept[k];
			continue;
		}
		const double rel = std::remainder(bowl.theta[k] - thetaM, 2 * M_PI);
		if (std::abs(rel) > M_PI - 0.05 || bowl.z[k] < 0.5)
			continue;
		const double e2 = std::pow(r.x[k] - bowl.radiusAt[k] * rel, 2) + std::pow(r.y[k] - bowl.s[k], 2);
		sxy += e2;
		nxy++;
		if (std::abs(rel) < 30.0 * M_PI / 180.0) {
			sxy30 += e2;
			nxy30++;
		}
	}
	EXPECT_LT(std::sqrt(sxy / nxy), 0.3) << "mm RMS over the wall";
	EXPECT_LT(std::sqrt(sxy30 / nxy30), 0.1) << "mm RMS within 30 degrees of the meridian";
	EXPECT_EQ(r.split, SplitMode::Guide) << "the wall stands steeper than 20 degrees from flat";
	EXPECT_EQ(baseDrawn, 0u) << "of " << base << " base points";
	EXPECT_NEAR(static_cast<double>(r.basePoints), static_cast<double>(base), 0.05 * base);
	/* base.png: the base's 80 mm across at the development's pixel size. */
	RasterOptions ro;
	ro.mmPerPx = 0.25;
	RasterResult img = renderImages(bowl.cloud, r, ro);
	ASSERT_TRUE(img.status.ok()) << img.status.message();
	ASSERT_FALSE(img.base.empty());
	EXPECT_NEAR(img.base.height - 64, 80.0 / 0.25, 6); // 64: the scale bar's strip
	std::printf("bowl: wall xy rms %.3f mm, within 30 deg %.3f mm, axis %.4f deg %.4f mm, base %zu of %zu points\n",
		    std::sqrt(sxy / nxy), std::sqrt(sxy30 / nxy30), axisDeg, axisMm, r.basePoints, base);
}

TEST(Unfold, BaseImageIsSeenFromBelowWithTheMeridianToTheRight)
{
	/* Two marks coloured on a bowl's base: green on the prime meridian (the dial at 0, the
	 * meridian along +X) 30 mm out, red 90 degrees counter-clockwise from it (seen from above:
	 * +Y) 20 mm out. Seen from below with the meridian to the right and +y down, green lies
	 * 30 mm right of the axis and red 20 mm below it (above it, were the image mirrored; left or
	 * right of it, were it turned), each within 1 mm. */
	cloud::RelicSpec spec;
	spec.radius = [](double z) {
		const double f = 1.0 - z / 45.0;
		return 40.0 + 40.0 * (1.0 - f * f);
	};
	spec.heightMm = 45.0;
	spec.points = 250000;
	spec.colour = true;
	spec.baseRadiusMm = 40.0;
	auto bowl = makeRelic(spec);
	const cloud::Rgb red{220, 20, 20}, green{20, 200, 20};
	for (size_t k = 0; k < bowl.part.size(); k++) {
		if (bowl.part[k] != static_cast<uint8_t>(cloud::RelicPart::Base))
			continue;
		const Eigen::Vector2f p = bowl.cloud.points[k].head<2>();
		if ((p - Eigen::Vector2f(0.0f, 20.0f)).norm() < 4.0f)
			bowl.cloud.colors[k] = red;
		if ((p - Eigen::Vector2f(30.0f, 0.0f)).norm() < 4.0f)
			bowl.cloud.colors[k] = green;
	}
	auto r = unfoldCloud(bowl.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	ASSERT_NEAR(std::atan2(r.controlPoints[0].y(), r.controlPoints[0].x()), 0.0, 1e-6) << "the meridian along +X";
	RasterOptions ro;
	ro.mmPerPx = 0.25;
	const RasterResult img = renderImages(bowl.cloud, r, ro);
	ASSERT_TRUE(img.status.ok()) << img.status.message();
	ASSERT_FALSE(img.base.empty());
	ASSERT_EQ(img.base.channels, 3);
	const double cx = -img.baseX0 / 0.25, cy = -img.baseY0 / 0.25; // the axis' pixel
	auto centroid = [&](const cloud::Rgb &c, size_t &count) {
		Eigen::Vector2d sum = Eigen::Vector2d::Zero();
		count = 0;
		for (int y = 0; y < img.base.height; y++)
			for (int x = 0; x < img.base.width; x++) {
				const uint8_t *px = img.base.pixel(x, y);
				if (std::abs(px[0] - c[0]) < 40 && std::abs(px[1] - c[1]) < 40 && std::abs(px[2] - c[2]) < 40) {
					sum += Eigen::Vector2d(x + 0.5 - cx, y + 0.5 - cy);
					count++;
				}
			}
		return count ? Eigen::Vector2d(sum * 0.25 / static_cast<double>(count)) : sum;
	};
	size_t nRed = 0, nGreen = 0;
	const Eigen::Vector2d atRed = centroid(red, nRed), atGreen = centroid(green, nGreen);
	/* A mark 8 mm across is about 800 px at 0.25 mm. */
	EXPECT_GT(nRed, 500u);
	EXPECT_GT(nGreen, 500u);
	EXPECT_NEAR(atGreen.x(), 30.0, 1.0);
	EXPECT_NEAR(atGreen.y(), 0.0, 1.0);
	EXPECT_NEAR(atRed.x(), 0.0, 1.0);
	EXPECT_NEAR(atRed.y(), 20.0, 1.0);
}

TEST(Unfold, SquatCanWithRecessedEndsTiltedAndOffset)
{
	/* A tuna can (86 mm across, 33 mm tall) with its base and lid recessed 3 mm inside the wall,
	 * tilted 20 degrees and 12 mm off the origin, its axis estimated (the symmetry axis is its
	 * smallest principal axis): the wall develops to the truth, no point of the ends is drawn on
	 * it, the base is drawn as its own image and the lid is counted as an end. */
	auto can = recessedCan();
	const Eigen::Matrix3d R =
		Eigen::AngleAxisd(20.0 * M_PI / 180.0, Eigen::Vector3d(2, -1, 0).normalized()).toRotationMatrix();
	const Eigen::Vector3d t(12.0, -7.0, 3.0);
	test::transformCloud(can.cloud, R, t);
	UnfoldOptions o = fine(AxisMode::Auto);
	auto r = unfoldCloud(can.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const Eigen::Vector3d trueDir = R * Eigen::Vector3d::UnitZ();
	EXPECT_LT(std::acos(std::min(1.0, std::abs(r.axis.direction.dot(trueDir)))) * 180.0 / M_PI, 0.1);
	const Eigen::Vector3d v = t - r.axis.origin;
	EXPECT_LT((v - v.dot(r.axis.direction) * r.axis.direction).norm(), 0.1);
	/* Whichever way up the axis came out: the wall's y runs from the end it starts at. */
	const bool upright = r.axis.direction.dot(trueDir) > 0.0;
	const Eigen::Vector3d p00 = R.transpose() * (r.controlPoints[0] - t);
	const double thetaM = std::atan2(p00.y(), p00.x());
	double sxy = 0, sxy30 = 0, y0 = 0;
	size_t nxy = 0, nxy30 = 0, endsDrawn = 0, ends = 0;
	/* The development's y origin: the mean offset (y minus the truth's height along the wall). */
	std::vector<size_t> wall;
	for (size_t k = 0; k < can.part.size(); k++) {
		const auto part = static_cast<cloud::RelicPart>(can.part[k]);
		if (part == cloud::RelicPart::Base || part == cloud::RelicPart::Lid) {
			ends++;
			endsDrawn += r.kept[k];
			continue;
		}
		if (part == cloud::RelicPart::Wall && r.kept[k] && can.z[k] > 0.5 && can.z[k] < 32.5)
			wall.push_back(k);
	}
	ASSERT_GT(wall.size(), 10000u);
	for (size_t k : wall)
		y0 += r.y[k] - (upright ? can.z[k] : 33.0 - can.z[k]);
	y0 /= static_cast<double>(wall.size());
	for (size_t k : wall) {
		double rel = std::remainder(can.theta[k] - thetaM, 2 * M_PI);
		if (!upright)
			rel = -rel;
		if (std::abs(rel) > M_PI - 0.05)
			continue;
		const double e2 = std::pow(r.x[k] - 43.0 * rel, 2) + std::pow(r.y[k] - y0 - (upright ? can.z[k] : 33.0 - can.z[k]), 2);
		sxy += e2;
		nxy++;
		if (std::abs(rel) < 30.0 * M_PI / 180.0) {
			sxy30 += e2;
			nxy30++;
		}
	}
	EXPECT_LT(std::sqrt(sxy / nxy), 0.3) << "mm RMS over the wall";
	EXPECT_LT(std::sqrt(sxy30 / nxy30), 0.1) << "mm RMS within 30 degrees of the meridian";
	EXPECT_LT(std::abs(y0), 0.5) << "mm: the wall's first row where the wall starts";
	/* The wall has no relief, up to its ends too (a lid left in the profile's fit pulled the
	 * smooth surface 5 mm in at the ends' heights). */
	double srel = 0.0;
	for (size_t k : wall)
		srel += r.relief[k] * r.relief[k];
	EXPECT_LT(std::sqrt(srel / wall.size()), 0.03) << "mm RMS relief on the wall";
	EXPECT_EQ(endsDrawn, 0u) << "of " << ends << " points on the ends";
	/* Whichever end the axis starts at is the base; the other is the lid, at 3 mm inside the
	 * wall's far end. */
	size_t base = 0, lid = 0;
	for (uint8_t p : can.part) {
		base += p == static_cast<uint8_t>(upright ? cloud::RelicPart::Base : cloud::RelicPart::Lid);
		lid += p == static_cast<uint8_t>(upright ? cloud::RelicPart::Lid : cloud::RelicPart::Base);
	}
	EXPECT_NEAR(static_cast<double>(r.basePoints), static_cast<double>(base), 0.01 * base);
	EXPECT_NEAR(static_cast<double>(r.endPoints), static_cast<double>(lid), 0.01 * lid);
	ASSERT_EQ(r.endLevelsMm.size(), 1u);
	RasterOptions ro;
	ro.mmPerPx = 0.25;
	RasterResult img = renderImages(can.cloud, r, ro);
	ASSERT_TRUE(img.status.ok()) << img.status.message();
	ASSERT_FALSE(img.base.empty()) << "base.png";
	/* Drawn at 0.1 mm, finer than the point spacing (0.24 mm): the base's disc (86 mm across)
	 * without holes, every pixel within 42 mm of its centre drawn (white is no data). */
	ro.mmPerPx = 0.1;
	const RasterResult fine = renderImages(can.cloud, r, ro);
	ASSERT_FALSE(fine.base.empty());
	const double cx = -fine.baseX0 / 0.1, cy = -fine.baseY0 / 0.1; // the axis' pixel
	size_t inDisc = 0, holes = 0;
	for (int row = 0; row < fine.base.height - 64; row++)
		for (int col = 0; col < fine.base.width; col++) {
			if (std::hypot(col + 0.5 - cx, row + 0.5 - cy) * 0.1 > 42.0)
				continue;
			const uint8_t *px = fine.base.data.data() + 3 * (static_cast<size_t>(row) * fine.base.width + col);
			inDisc++;
			holes += px[0] == 255 && px[1] == 255 && px[2] == 255;
		}
	EXPECT_GT(inDisc, 500000u);
	EXPECT_LT(static_cast<double>(holes), 1e-3 * inDisc) << holes << " of " << inDisc << " pixels";
	std::printf("can: wall xy rms %.3f mm, within 30 deg %.3f mm, y0 %.3f mm, %zu of %zu end points drawn, "
		    "base points %zu, end points %zu, wall relief %.4f mm RMS; base.png at 0.1 mm: %zu of %zu px in the disc "
		    "empty\n",
		    std::sqrt(sxy / nxy), std::sqrt(sxy30 / nxy30), y0, endsDrawn, ends, r.basePoints, r.endPoints,
		    std::sqrt(srel / wall.size()), holes, inDisc);
}

TEST(Unfold, MeridianGuideCutsSectionsOrthogonalToTheMeridian)
{
	/* The paper's Fig. 18: the guide is the meridian's B-spline; on a cone each cross-section is
	 * the plane through P_i0 orthogonal to the slant (normal (b, 1) / |(b, 1)| in (r, z), b =
	 * dr/dz), so every control point of a row lies in it; on a cylinder the sections are level
	 * and the development is the exact one. */
	auto cone = makeRelic({.radius = [](double z) { return 55.0 - 0.25 * z; }, .heightMm = 120.0, .points = 150000});
	UnfoldOptions o = fine();
	o.guide = GuideMode::Meridian;
	auto r = unfoldCloud(cone.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const Eigen::Vector3d t = Eigen::Vector3d(-0.25, 0.0, 1.0).normalized();
	const int stride = r.cols + 1;
	double worst = 0.0;
	for (int i = 1; i < r.rows; i++)
		for (int j = 0; j < r.cols; j++)
			worst = std::max(worst, std::abs((r.controlPointsAligned[i * stride + j] - r.controlPointsAligned[i * stride]).dot(t)));
	EXPECT_LT(worst, 0.05) << "mm off the section's plane";
	auto cyl = makeRelic({.radius = [](double) { return 50.0; }, .heightMm = 120.0, .points = 150000});
	auto c = unfoldCloud(cyl.cloud, o);
	ASSERT_TRUE(c.status.ok()) << c.status.message();
	EXPECT_LT(compare(cyl, c).xyRms, 0.2);
}

namespace {

/* A round bump 0.5 mm high, 10 mm in radius at 60 degrees on the vase, unfolded with the dial at
 * 0 (the bump between the meridian and the seam) and at 60 (the bump on the prime meridian, whose
 * 5 mm-knot spline follows it): the mean relief and D over the points above 0.3 mm of true relief,
 * and the truth's mean there. */
struct BumpFigures {
	double relief = 0.0, d = 0.0, truth = 0.0;
};

std::array<BumpFigures, 2> bumpOnAndOffTheMeridian()
{
	auto relic = makeRelic({.radius = vaseRadius,
				.heightMm = 120.0,
				.points = 300000,
				.relief = bumps({60}, 0.5, 10.0, 48.0, 60.0)});
	UnfoldOptions o = fine();
	Unfolder unfolder;
	unfolder.setCloud(relic.cloud);
	std::array<BumpFigures, 2> out;
	for (int k = 0; k < 2; k++) {
		o.rotateDeg = k == 0 ? 0.0 : 60.0;
		const auto r = unfolder.run(o);
		EXPECT_TRUE(r.status.ok()) << r.status.message();
		size_t nb = 0;
		for (size_t q = 0; q < relic.relief.size() && q < r.relief.size(); q++)
			if (relic.relief[q] > 0.3) {
				out[k].relief += r.relief[q];
				out[k].d += r.d[q];
				out[k].truth += relic.relief[q];
				nb++;
			}
		EXPECT_GT(nb, 300u);
		out[k].relief /= std::max<size_t>(nb, 1);
		out[k].d /= std::max<size_t>(nb, 1);
		out[k].truth /= std::max<size_t>(nb, 1);
		std::printf("dial %.0f: bump relief %.4f D %.4f truth %.4f mm\n", o.rotateDeg, out[k].relief, out[k].d,
			    out[k].truth);
	}
	return out;
}

} // namespace

TEST(Unfold, DecorationTurnedOntoTheMeridianKeepsItsRelief)
{
	/* The relief is to the smooth surface (the profile r0 fitted over all angles, the rows' shape
	 * about it), not to the meridian's spline: the bump keeps its height on the meridian. */
	const auto f = bumpOnAndOffTheMeridian();
	for (const auto &b : f)
		EXPECT_NEAR(b.relief, b.truth, 0.03);
	EXPECT_NEAR(f[1].relief, f[0].relief, 0.005) << "the dial moves the relief";
}

TEST(Unfold, DecorationTurnedOntoTheMeridianKeepsItsD)
{
	/* D (developed.ply's z, gamma's filter) is to the patches: P_i0 takes the section fit's radius
	 * like its neighbours, not the meridian's spline (5 mm knots), which follows the bump (its D
	 * was 0.25 mm on the meridian for 0.40 true, 0.40 off it). */
	const auto f = bumpOnAndOffTheMeridian();
	for (const auto &b : f)
		EXPECT_NEAR(b.d, b.truth, 0.03);
}

namespace {

/* A vase with a narrow neck (15.5 mm at z = 100) under a lip flaring to 32 mm at the top (130):
 * seen from the axis half-way up, the lip's polar angle (69 degrees at z = 115 down to 64 at the
 * top) folds back over the neck's (64 to 69). */
double neckVaseRadius(double z)
{
	return 14.0 + 28.0 * std::exp(-std::pow((z - 45.0) / 32.0, 2)) + (z > 100.0 ? 0.02 * (z - 100.0) * (z - 100.0) : 0.0);
}

/* A cloud already in the axis-aligned frame as the meridian's input, with the given spacing. */
CylindricalCloud cylindricalCloud(const cloud::PointCloud &cloud, double spacingMm)
{
	CylindricalCloud c;
	c.spacingMm = spacingMm;
	c.zMin = 1e9;
	c.zMax = -1e9;
	for (const auto &p : cloud.points) {
		c.x.push_back(p.x());
		c.y.push_back(p.y());
		c.z.push_back(p.z());
		c.r.push_back(std::hypot(p.x(), p.y()));
		c.theta.push_back(std::atan2(p.y(), p.x()));
		c.zMin = std::min<double>(c.zMin, p.z());
		c.zMax = std::max<double>(c.zMax, p.z());
		c.maxRadius = std::max<double>(c.maxRadius, c.r.back());
	}
	return c;
}

} // namespace

/* The meridian's bins by the polar angle about the axis half-way up fold on the lip, whose points
 * then hide the neck's (on main the outline jumped 36 mm from the neck's foot at z = 96 to the
 * lip's top and back, and split along the meridian the development was 2.4 mm RMS off): the
 * outline is walked there instead. */
TEST(Unfold, MeridianOrdersANarrowNeckUnderAFlaringLip)
{
	auto relic = makeRelic({.radius = neckVaseRadius, .heightMm = 130.0, .points = 250000});
	double area = 0.0;
	for (int k = 0; k < 1300; k++) {
		const double z0 = 0.1 * k, z1 = z0 + 0.1;
		area += M_PI * (neckVaseRadius(z0) + neckVaseRadius(z1)) * std::hypot(0.1, neckVaseRadius(z1) - neckVaseRadius(z0));
	}
	const CylindricalCloud c = cylindricalCloud(relic.cloud, std::sqrt(area / relic.cloud.size()));
	const MeridianResult m = extractPrimeMeridian(c);
	ASSERT_TRUE(m.status.ok()) << m.status.message();
	/* The profile is r(z): its samples in order rise, and lie on it. */
	size_t back = 0;
	double worstOff = 0.0, longestStep = 0.0;
	for (size_t k = 0; k < m.profile.size(); k++) {
		if (k > 0)
			longestStep = std::max(longestStep, (m.profile[k] - m.profile[k - 1]).norm());
		if (k > 0 && m.profile[k].y() < m.profile[k - 1].y() - 0.05)
			back++;
		const double z = std::clamp(m.profile[k].y(), 0.0, 130.0);
		if (z > 2.0 && z < 128.0)
			worstOff = std::max(worstOff, std::abs(m.profile[k].x() - neckVaseRadius(z)) /
							     std::sqrt(1.0 + std::pow((neckVaseRadius(z + 0.01) - neckVaseRadius(z - 0.01)) / 0.02, 2)));
	}
	EXPECT_EQ(back, 0u) << "of " << m.profile.size() << " samples step back along the profile";
	EXPECT_LT(worstOff, 0.3) << "mm off the profile";
	EXPECT_LT(longestStep, 3.0) << "mm between samples (the whole neck is sampled)";
	/* The development. */
	auto r = unfoldCloud(relic.cloud, fine());
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const Errors e = compare(relic, r), e30 = compare(relic, r, 0.0, 30.0 * M_PI / 180.0);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e30.xyRms, 0.1) << "mm within 30 degrees";
	EXPECT_LT(e.dRms, 0.05) << "mm";
	/* Split along the meridian, the rows follow its spline. */
	UnfoldOptions o = fine();
	o.split = SplitMode::Meridian;
	auto rs = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(rs.status.ok()) << rs.status.message();
	const Errors es = compare(relic, rs), es30 = compare(relic, rs, 0.0, 30.0 * M_PI / 180.0);
	EXPECT_LT(es.xyRms, 0.3) << "mm, split along the meridian";
	EXPECT_LT(es30.xyRms, 0.1) << "mm within 30 degrees, split along the meridian";
	std::printf("neck vase: %zu samples, %zu step back, longest step %.2f mm, worst %.3f mm off; xy rms %.3f mm, within 30 deg %.3f mm, D rms %.3f mm; "
		    "split by meridian %.3f / %.3f mm\n",
		    m.profile.size(), back, longestStep, worstOff, e.xyRms, e30.xyRms, e.dRms, es.xyRms, es30.xyRms);
}

TEST(Unfold, MeridianOfACanWithRecessedEndsIsItsWall)
{
	/* A can whose base and lid sit 3 mm inside the wall: about the mid-height point the bins
	 * beyond the wall's ends hold only the ends, so the outline runs across the base, jumps to the
	 * wall's foot, climbs the wall and runs across the lid. The walk that mends a jump must not
	 * take over here (from the axis it ends at the base's rim, and the profile was the base
	 * alone): the profile is the wall, r = 43 mm from z = 0 to 33. */
	auto relic = recessedCan();
	const CylindricalCloud c =
		cylindricalCloud(relic.cloud, std::sqrt((2.0 * M_PI * 43.0 * 33.0 + 2.0 * M_PI * 43.0 * 43.0) / relic.cloud.size()));
	const MeridianResult m = extractPrimeMeridian(c);
	ASSERT_TRUE(m.status.ok()) << m.status.message();
	ASSERT_GT(m.profile.size(), 10u);
	double zLo = 1e9, zHi = -1e9, worst = 0.0;
	size_t off = 0;
	for (const auto &q : m.profile) {
		zLo = std::min(zLo, q.y());
		zHi = std::max(zHi, q.y());
		worst = std::max(worst, std::abs(q.x() - 43.0));
		off += std::abs(q.x() - 43.0) > 0.1;
	}
	EXPECT_LT(zLo, 1.0) << "mm: the profile starts at the wall's foot";
	EXPECT_GT(zHi, 32.0) << "mm: and ends at its top";
	/* Two samples of the lid's rim (z = 30, r 41.3 and 42.8 mm) are not yet told from the wall
	 * (no wall sample at their height farther out by a wall gap); all others are the wall's. */
	EXPECT_LE(off, 2u) << "samples more than 0.1 mm off the wall (r = 43 mm), of " << m.profile.size();
	std::printf("can meridian: %zu samples, z %.2f to %.2f mm, %zu off the wall, worst %.3f mm\n", m.profile.size(),
		    zLo, zHi, off, worst);
}
