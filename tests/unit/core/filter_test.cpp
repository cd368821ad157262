#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "filter.h"

using namespace relicscan::unfold;

namespace
{

/* A wall of n points with D uniform in [-a, a] (relief the same), plus extras appended. */
struct Points {
	std::vector<float> d, relief;
	std::vector<uint8_t> part, beyond;
	void add(float dk, float rk, uint8_t p = 0, uint8_t b = 0)
	{
		d.push_back(dk);
		relief.push_back(rk);
		part.push_back(p);
		beyond.push_back(b);
	}
	FilterInput input() const { return {d, relief, part, beyond}; }
};

} // namespace

TEST(Filter, DmaxIsTheWallsRankthLargestAndGammaItsRatio)
{
	/* 100,000 wall points with |D| = 0.5 k / n (k = 0..n-1): 20 left out (at least 20, 1 in
	 * 20,000 would be 5), so Dmax is the 21st largest, 0.5 (n - 21) / n; relief 2 |D|, its
	 * maximum past the farthest 1 in 20,000: the 6th largest, (n - 6) / n. gamma = min(1, |D| /
	 * Dmax) to float precision; with [0.2, 0.8] the points with gamma in it are kept, and no
	 * other. */
	Points p;
	const size_t n = 100000;
	for (size_t k = 0; k < n; k++) {
		const float v = 0.5f * static_cast<float>(k) / n;
		p.add(k % 2 ? v : -v, k % 2 ? 2 * v : -2 * v);
	}
	FilterOptions o;
	o.lo = 0.2;
	o.hi = 0.8;
	const FilterResult f = filterPoints(p.input(), o);
	const double dmax = 0.5 * static_cast<double>(n - 21) / n;
	EXPECT_NEAR(f.gammaDmaxMm, dmax, 1e-7);
	EXPECT_NEAR(f.maxAbsRelief, (n - 6.0) / n, 2e-7);
	EXPECT_NEAR(f.maxAbsD, 0.5 * (n - 1.0) / n, 1e-7);
	size_t kept = 0, wrong = 0;
	for (size_t k = 0; k < n; k++) {
		const double g = std::min(1.0, std::abs(p.d[k]) / dmax);
		EXPECT_NEAR(f.gamma[k], g, 1e-6) << k;
		const bool want = f.gamma[k] >= 0.2f && f.gamma[k] <= 0.8f;
		wrong += want != (f.kept[k] != 0);
		kept += want;
	}
	EXPECT_EQ(wrong, 0u);
	EXPECT_EQ(f.pointsKept, kept);
	EXPECT_NEAR(static_cast<double>(kept), 0.6 * n, 0.001 * n);
}

TEST(Filter, AnInnerWallStrayPointsAppendagesAndTheRowsEndsDoNotSetDmax)
{
	/* The wall's |D| up to 0.3 mm; an inner wall 5 mm inside (relief and D -5, beyond a wall
	 * gap of 2 mm), appendages 8 mm out (part 2), points past the last row 4 mm out and 3 stray
	 * points 20 mm out (fewer than the 20 left out): Dmax stays the wall's 0.3 mm. Appendages and the
	 * base are never kept; the inner wall and the stray points are (gamma 1), as the paper
	 * keeps every point its filter range takes. */
	Points p;
	std::mt19937 rng(3);
	std::uniform_real_distribution<float> uni(-0.3f, 0.3f);
	for (int k = 0; k < 60000; k++)
		p.add(uni(rng), 0.0f);
	p.add(0.3f, 0.3f);
	for (int k = 0; k < 5000; k++)
		p.add(-5.0f, -5.0f);
	for (int k = 0; k < 2000; k++)
		p.add(8.0f, 8.0f, 2);
	for (int k = 0; k < 1000; k++)
		p.add(0.1f, 0.1f, 1);
	for (int k = 0; k < 2000; k++)
		p.add(4.0f, 4.0f, 0, 1);
	for (int k = 0; k < 3; k++)
		p.add(20.0f, 20.0f);
	FilterOptions o;
	const FilterResult f = filterPoints(p.input(), o);
	EXPECT_NEAR(f.gammaDmaxMm, 0.3, 1e-3);
	EXPECT_NEAR(f.maxAbsD, 20.0, 1e-6);
	size_t keptParts = 0, innerKept = 0;
	for (size_t k = 0; k < p.d.size(); k++) {
		keptParts += p.part[k] != 0 && f.kept[k];
		innerKept += p.d[k] == -5.0f && f.kept[k] && f.gamma[k] == 1.0f;
	}
	EXPECT_EQ(keptParts, 0u);
	EXPECT_EQ(innerKept, 5000u);
}

TEST(Filter, KthLargestAbsOverTheUsedValues)
{
	/* |v| = 1..1000 over every other value used (the odd ones): the 10th largest used is 981.
	 */
	std::vector<float> v(1000);
	std::vector<uint8_t> use(1000);
	for (int k = 0; k < 1000; k++) {
		v[k] = (k % 3 ? 1.0f : -1.0f) * (k + 1);
		use[k] = (k + 1) % 2;
	}
	EXPECT_DOUBLE_EQ(kthLargestAbs(v, use, 10), 981.0);
	EXPECT_DOUBLE_EQ(kthLargestAbs(v, {}, 10), 991.0);
	EXPECT_DOUBLE_EQ(kthLargestAbs(v, std::vector<uint8_t>(1000, 0), 10), 0.0);
}

namespace
{

/* The quantile p of |D| for D ~ N(0, sigma): sigma sqrt(2) erfinv(p), by bisection on erf. */
double halfNormalQuantile(double p, double sigma)
{
	double lo = 0.0, hi = 40.0;
	for (int it = 0; it < 64; it++) {
		const double mid = 0.5 * (lo + hi);
		(std::erf(mid / std::sqrt(2.0)) < p ? lo : hi) = mid;
	}
	return sigma * 0.5 * (lo + hi);
}

/* n wall points whose |D| are the half-normal's quantiles (k + 0.5) / n (sigma 0.2 mm: the
 * largest 0.6-0.8 mm, as on the jars), signs alternating, relief = D. */
Points quantileWall(size_t n, double sigma)
{
	Points p;
	for (size_t k = 0; k < n; k++) {
		const float v = static_cast<float>(halfNormalQuantile((k + 0.5) / n, sigma));
		p.add(k % 2 ? v : -v, k % 2 ? v : -v);
	}
	return p;
}

size_t countKept(const Points &p, double lo, double hi)
{
	FilterOptions o;
	o.lo = lo;
	o.hi = hi;
	return filterPoints(p.input(), o).pointsKept;
}

} // namespace

TEST(Filter, DmaxIsAHighQuantileOfTheWallAtEverySize)
{
	/* |D| with known quantiles Q(p): Dmax leaves out the farthest 20 (1 in 25 of 100 points, 1 in
	 * 20,000 of a large cloud), so it lies between Q(1 - 21 / n) and Q(1 - 20 / n). Below 20,000
	 * points it was the largest, Q(1 - 0.5 / n). The relief's maximum (relief16's scale, which a
	 * stray point does not falsify) still leaves out 1 in 20,000 only: Q(1 - (n / 20000 + 0.5) /
	 * n). */
	const double sigma = 0.2;
	EXPECT_EQ(gammaLeftOut(100), 4u);
	EXPECT_EQ(gammaLeftOut(500), 20u);
	EXPECT_EQ(gammaLeftOut(399999), 20u);
	EXPECT_EQ(gammaLeftOut(400000), 20u); // from here on 1 in 20,000, as before
	EXPECT_EQ(gammaLeftOut(651912), 32u);
	for (size_t n : {size_t(500), size_t(5000), size_t(50000)}) {
		const Points p = quantileWall(n, sigma);
		const FilterResult f = filterPoints(p.input(), FilterOptions {});
		const double m = static_cast<double>(gammaLeftOut(n));
		EXPECT_GE(f.gammaDmaxMm, halfNormalQuantile(1.0 - (m + 1.0) / n, sigma) - 1e-6) << n;
		EXPECT_LE(f.gammaDmaxMm, halfNormalQuantile(1.0 - m / n, sigma) + 1e-6) << n;
		EXPECT_NEAR(f.maxAbsRelief, halfNormalQuantile(1.0 - (n / 20000 + 0.5) / n, sigma), 1e-6) << n;
		EXPECT_NEAR(f.maxAbsD, halfNormalQuantile(1.0 - 0.5 / n, sigma), 1e-6) << n;
	}
}

TEST(Filter, OneStrayPointChangesTheShareKeptByAtMostOnePercentAtEverySize)
{
	/* The case: a wall whose largest |D| is 0.6-0.8 mm and one stray point 8 mm out. The
	 * share of the cloud kept by LO:1 and by 0:HI (LO, HI = 0.05 .. 0.95) changes by at most 1 %
	 * of the points (the stray point itself is 1 in n), and Dmax by one step of the quantiles (it
	 * becomes the 20th largest instead of the 21st). Before, below 20,000 points Dmax became 8 mm
	 * and 0.3:1 kept the stray point alone; at 50,000 (the 3rd largest left the 2nd) 0.25:1
	 * changed by 1.4 %. */
	const double sigma = 0.2;
	for (size_t n : {size_t(500), size_t(5000), size_t(50000)}) {
		const Points clean = quantileWall(n, sigma);
		Points stray = clean;
		stray.add(8.0f, 8.0f);
		const FilterResult fc = filterPoints(clean.input(), FilterOptions {});
		const FilterResult fs = filterPoints(stray.input(), FilterOptions {});
		const double m = static_cast<double>(gammaLeftOut(n + 1));
		EXPECT_LE(fs.gammaDmaxMm, halfNormalQuantile(1.0 - (m - 1.0) / n, sigma) + 1e-6) << n;
		EXPECT_GE(fs.gammaDmaxMm, fc.gammaDmaxMm) << n;
		double worst = 0.0;
		for (int t = 1; t < 20; t++) {
			const double g = t / 20.0;
			const double hiShare = std::abs(double(countKept(stray, g, 1.0)) / (n + 1)
			    - double(countKept(clean, g, 1.0)) / n);
			const double loShare = std::abs(double(countKept(stray, 0.0, g)) / (n + 1)
			    - double(countKept(clean, 0.0, g)) / n);
			EXPECT_LE(hiShare, 0.01) << n << " points, filter " << g << ":1";
			EXPECT_LE(loShare, 0.01) << n << " points, filter 0:" << g;
			worst = std::max({worst, hiShare, loShare});
		}
		std::printf("%zu points: Dmax %.4f -> %.4f mm with the stray point, the share kept moves "
			    "by %.3f %% at most\n",
		    n, fc.gammaDmaxMm, fs.gammaDmaxMm, 100.0 * worst);
	}
}
