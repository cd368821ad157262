#include <cmath>

#include <gtest/gtest.h>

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

/* Developed (x, y) against the exact development (rho(s) * theta, s), D against the relief;
 * only points with |theta - rotation| < maxAngle (the cells near the seam are ambiguous) and on
 * the outer wall. */
Errors compare(const test::SyntheticRelic &relic, const UnfoldResult &r, double rotateRad = 0.0,
	       double maxAngle = M_PI - 0.1)
{
	Errors e;
	double sxy = 0, sd = 0;
	for (size_t k = 0; k < relic.theta.size(); k++) {
		if (relic.inner[k])
			continue;
		double rel = std::remainder(relic.theta[k] - rotateRad, 2 * M_PI);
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

} // namespace

TEST(Unfold, CylinderDevelopsExactly)
{
	auto relic = makeRelic({.radius = [](double) { return 50.0; }, .heightMm = 120.0});
	UnfoldOptions o;
	o.rows = 40;
	o.cols = 120;
	o.axis.mode = AxisMode::GivenZ;
	auto r = unfoldCloud(relic.cloud, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	Errors e = compare(relic, r);
	EXPECT_LT(e.xyRms, 0.2) << "mm";
	EXPECT_LT(e.dRms, 0.05) << "mm";
}
