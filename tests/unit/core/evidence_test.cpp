#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <gtest/gtest.h>

#include "relicscan/unfold/unfold.h"
#include "synthetic_relic.h"

/* What relicscan's images must not show: features that are not on the relic (issue 23). */

using namespace relicscan;
using namespace relicscan::unfold;
using relicscan::test::makeRelic;

namespace
{

double p99(std::vector<double> v)
{
	if (v.empty())
		return 0.0;
	const size_t k = std::min(v.size() - 1, static_cast<size_t>(0.99 * v.size()));
	std::nth_element(v.begin(), v.begin() + k, v.end());
	return v[k];
}

struct FootFigures {
	double footP99 = 0.0, wallP99 = 0.0; // |relief| of the developed wall points, mm
	size_t foot = 0, wall = 0;
};

/* |relief| (truth 0: a plain relic) of the wall's developed points within 6 mm of the foot and
 * over the whole wall. */
FootFigures footFigures(const cloud::SyntheticRelic &relic, const UnfoldResult &r)
{
	std::vector<double> foot, wall;
	for (size_t k = 0; k < relic.z.size(); k++) {
		if (relic.part[k] != static_cast<uint8_t>(cloud::RelicPart::Wall) || r.part[k] != 0)
			continue;
		const double a = std::abs(r.relief[k] - relic.relief[k]);
		wall.push_back(a);
		if (relic.z[k] < 6.0)
			foot.push_back(a);
	}
	if (getenv("EVIDENCE_DEBUG")) {
		std::vector<std::vector<double>> band(24);
		std::vector<std::vector<double>> sgn(24);
		for (size_t k = 0; k < relic.z.size(); k++) {
			if (relic.part[k] != static_cast<uint8_t>(cloud::RelicPart::Wall)
			    || r.part[k] != 0)
				continue;
			const int b = std::clamp(static_cast<int>(relic.z[k] / 5.0), 0, 23);
			band[b].push_back(std::abs(r.relief[k] - relic.relief[k]));
			sgn[b].push_back(r.relief[k]);
		}
		for (int b = 0; b < 24; b++)
			if (!band[b].empty()) {
				double m = 0;
				for (double v : sgn[b])
					m += v;
				std::printf("z %3d..%3d: p99 %.3f mean %.3f n %zu\n", b * 5,
				    b * 5 + 5, p99(band[b]), m / sgn[b].size(), band[b].size());
			}
	}
	return {p99(foot), p99(wall), foot.size(), wall.size()};
}

UnfoldResult unfoldDefault(const cloud::SyntheticRelic &relic)
{
	UnfoldOptions o;
	o.axis.mode = AxisMode::Auto;
	return unfoldCloud(relic.cloud, o);
}

} // namespace

TEST(Evidence, APlainBasedVesselHasNoBandAtItsFoot)
{
	/* Two plain vessels on flat bases (no decoration: the true relief is 0 everywhere), 0.02 mm
	 * of noise, the defaults: a beaker narrowing to its mouth and a round-bellied pot. Within
	 * 6 mm of the foot and over the whole wall, the p99 of |relief| is at most 0.1 mm (it was
	 * 1.07 mm at the foot of a jar: a false cordon). */
	const cloud::SyntheticRelic beaker
	    = makeRelic({.radius = [](double z) { return 45.0 - 0.12 * z; },
		.heightMm = 110.0,
		.points = 250000,
		.noiseMm = 0.02,
		.seed = 11,
		.baseRadiusMm = 45.0});
	const cloud::SyntheticRelic pot = makeRelic(
	    {.radius = [](double z) { return 38.0 + 14.0 * std::sin(z / 100.0 * M_PI * 0.9); },
		.heightMm = 100.0,
		.points = 250000,
		.noiseMm = 0.02,
		.seed = 12,
		.baseRadiusMm = 38.0});
	for (const auto *relic : {&beaker, &pot}) {
		const UnfoldResult r = unfoldDefault(*relic);
		ASSERT_TRUE(r.status.ok()) << r.status.message();
		const FootFigures f = footFigures(*relic, r);
		std::printf("foot p99 %.3f mm (%zu points), wall p99 %.3f mm (%zu points)\n",
		    f.footP99, f.foot, f.wallP99, f.wall);
		EXPECT_GT(f.foot, 5000u);
		EXPECT_LE(f.footP99, 0.1);
		EXPECT_LE(f.wallP99, 0.1);
	}
}
