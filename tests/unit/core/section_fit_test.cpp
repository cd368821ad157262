#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "relicscan/unfold/section_fit.h"

using namespace relicscan::unfold;

namespace
{

/* A section's radius as the fit models it: a0 + sum (a_k cos ka + b_k sin ka) + g1 off + g2 off^2.
 */
struct Truth {
	double a0 = 50.0;
	std::vector<double> a, b; // a[k - 1], b[k - 1]: harmonic k
	double g1 = 0.02, g2 = 0.001;
	double at(double angle, double off) const
	{
		double r = a0 + g1 * off + g2 * off * off;
		for (size_t k = 1; k <= a.size(); k++)
			r += a[k - 1] * std::cos(k * angle) + b[k - 1] * std::sin(k * angle);
		return r;
	}
};

/* n samples at random angles in [0, span) and offsets in [-3, 3] mm, with Gaussian noise. */
std::vector<SectionSample> sample(
    const Truth &t, size_t n, double noiseMm, double span = 2 * M_PI, unsigned seed = 7)
{
	std::mt19937 rng(seed);
	std::uniform_real_distribution<double> angle(0.0, span), off(-3.0, 3.0);
	std::normal_distribution<double> noise(0.0, noiseMm);
	std::vector<SectionSample> s(n);
	for (auto &p : s) {
		const double a = angle(rng), o = off(rng);
		p = {static_cast<float>(a), static_cast<float>(o),
		    static_cast<float>(t.at(a, o) + noise(rng))};
	}
	return s;
}

/* The largest |fit - truth| over the circle at a few offsets. */
double worstError(const SectionFitResult &fit, const Truth &t)
{
	double worst = 0.0;
	for (double off : {-2.5, 0.0, 2.5})
		for (int k = 0; k < 360; k++) {
			const double a = 2 * M_PI * k / 360.0;
			worst = std::max(worst, std::abs(fit.radiusAt(a, off) - t.at(a, off)));
		}
	return worst;
}

Truth oval()
{
	Truth t;
	t.a = {1.2, 0.0, -0.3, 0.5};
	t.b = {-0.4, -0.8, 0.0, 0.2};
	return t;
}

} // namespace

TEST(SectionFit, RecoversAFourthOrderSectionsCoefficients)
{
	/* 2,000 samples with 0.02 mm noise of a section up to its 4th harmonic: each coefficient
	 * within 3 mm / sqrt(n) of the truth, the radius everywhere within 0.01 mm. */
	const Truth t = oval();
	const SectionFitResult fit = fitSection(sample(t, 2000, 0.02));
	ASSERT_TRUE(fit.ok);
	ASSERT_EQ(fit.order, 4);
	ASSERT_EQ(fit.coefficients.size(), 11);
	EXPECT_NEAR(fit.coefficients(0), t.a0, 3e-3);
	for (int k = 1; k <= 4; k++) {
		EXPECT_NEAR(fit.coefficients(2 * k - 1), t.a[k - 1], 3e-3) << "a" << k;
		EXPECT_NEAR(fit.coefficients(2 * k), t.b[k - 1], 3e-3) << "b" << k;
	}
	EXPECT_NEAR(fit.coefficients(9), t.g1, 2e-3);
	EXPECT_NEAR(fit.coefficients(10), t.g2, 1e-3);
	EXPECT_LT(worstError(fit, t), 0.01);
	/* The scatter is the noise's sigma (within 15 %). */
	EXPECT_NEAR(fit.scatterMm, 0.02, 0.003);
	/* The circle: the mean radius and the slope. */
	EXPECT_NEAR(
	    fit.circleRadius, t.a0 + t.g2 * 3.0, 0.05); // the mean of off^2 over [-3, 3] is 3
	EXPECT_NEAR(fit.circleSlope, t.g1, 0.01);
}

TEST(SectionFit, HigherOrdersAgreeWithTheFourthOnTheSameData)
{
	/* The orders up to 4 and the higher ones are fitted by different code (fixed-size sums, the
	 * general product): on a section without harmonics above the 4th, order 6 finds the same
	 * coefficients and next to nothing above. Order 6 with a 6th harmonic in the truth finds
	 * it. */
	const Truth t = oval();
	const auto samples = sample(t, 2000, 0.0);
	SectionFitOptions o4, o6;
	o4.fourierOrder = 4;
	o6.fourierOrder = 6;
	const SectionFitResult f4 = fitSection(samples, o4), f6 = fitSection(samples, o6);
	ASSERT_TRUE(f4.ok && f6.ok);
	ASSERT_EQ(f6.order, 6);
	for (int c = 0; c <= 8; c++)
		EXPECT_NEAR(f4.coefficients(c), f6.coefficients(c), 1e-5) << c;
	for (int c = 9; c <= 12; c++)
		EXPECT_NEAR(f6.coefficients(c), 0.0, 1e-5) << c;
	EXPECT_NEAR(f4.coefficients(9), f6.coefficients(13), 1e-5);
	EXPECT_NEAR(f4.coefficients(10), f6.coefficients(14), 1e-5);
	EXPECT_LT(worstError(f4, t), 1e-4);

	Truth t6 = t;
	t6.a.resize(6, 0.0);
	t6.b.resize(6, 0.0);
	t6.a[5] = 0.25;
	const SectionFitResult g6 = fitSection(sample(t6, 2000, 0.0), o6);
	ASSERT_TRUE(g6.ok);
	EXPECT_NEAR(g6.coefficients(11), 0.25, 1e-5);
	EXPECT_LT(worstError(g6, t6), 1e-4);
	/* Each lower order on a section that is only up to it. */
	for (int order = 0; order <= 3; order++) {
		Truth tk = t;
		tk.a.resize(order);
		tk.b.resize(order);
		SectionFitOptions ok;
		ok.fourierOrder = order;
		const SectionFitResult fk
		    = fitSection(sample(tk, 1500, 0.0, 2 * M_PI, 11 + order), ok);
		ASSERT_TRUE(fk.ok) << order;
		EXPECT_EQ(fk.order, order);
		EXPECT_LT(worstError(fk, tk), 1e-4) << order;
	}
}

TEST(SectionFit, AnInnerWallAndStrayPointsDoNotMoveTheWall)
{
	/* 15 % of the samples 3 mm inside all round (an inner wall, beyond the 2 mm wall gap) and
	 * 2 % single points 5 mm out at random angles: the outer wall's radius within 0.01 mm
	 * everywhere (handles are the appendages' stage's, taken out before the sections). */
	const Truth t = oval();
	auto s = sample(t, 2000, 0.02);
	std::mt19937 rng(3);
	std::uniform_real_distribution<double> all(0.0, 2 * M_PI), off(-3.0, 3.0);
	for (int k = 0; k < 300; k++) {
		const double a = all(rng), o = off(rng);
		s.push_back({static_cast<float>(a), static_cast<float>(o),
		    static_cast<float>(t.at(a, o) - 3.0)});
	}
	for (int k = 0; k < 40; k++) {
		const double a = all(rng), o = off(rng);
		s.push_back({static_cast<float>(a), static_cast<float>(o),
		    static_cast<float>(t.at(a, o) + 5.0)});
	}
	const SectionFitResult fit = fitSection(s);
	ASSERT_TRUE(fit.ok);
	EXPECT_LT(worstError(fit, t), 0.01);
	/* Without the inner wall left out the mean radius would be 0.45 mm lower. */
	EXPECT_NEAR(fit.coefficients(0), t.a0, 0.005);
}

TEST(SectionFit, PartialCoverageLowersTheOrderAndTooFewSamplesFail)
{
	const Truth t = oval();
	/* Half the circle: coverage < 0.75, so at most the first harmonic; a sixth: the circle. */
	const SectionFitResult half = fitSection(sample(t, 1000, 0.02, M_PI));
	ASSERT_TRUE(half.ok);
	EXPECT_EQ(half.order, 1);
	const SectionFitResult sixth = fitSection(sample(t, 1000, 0.02, M_PI / 3));
	ASSERT_TRUE(sixth.ok);
	EXPECT_EQ(sixth.order, 0);
	/* Outside the covered bins the radius is the circle's. */
	EXPECT_DOUBLE_EQ(half.radiusAt(1.5 * M_PI, 0.0), half.circleRadius);
	EXPECT_FALSE(fitSection(sample(t, 9, 0.02)).ok);
}
