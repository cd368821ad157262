#include <gtest/gtest.h>

#include "relicscan/unfold/bspline.h"

using namespace relicscan::unfold;

TEST(BSpline, ChordLengthParametersEquation3)
{
	/* Chords 5, 1, 5, 1 (total 12): t = 0, 5/12, 6/12, 11/12, 1. */
	Eigen::MatrixXd q(5, 2);
	q << 0, 0, 3, 4, 3, 5, 6, 9, 6, 10;
	const auto t = chordLengthParameters(q);
	ASSERT_EQ(t.size(), 5u);
	EXPECT_DOUBLE_EQ(t[0], 0.0);
	EXPECT_DOUBLE_EQ(t[1], 5.0 / 12.0);
	EXPECT_DOUBLE_EQ(t[2], 6.0 / 12.0);
	EXPECT_DOUBLE_EQ(t[3], 11.0 / 12.0);
	EXPECT_DOUBLE_EQ(t[4], 1.0);
}

TEST(BSpline, AveragedKnotsEquation4)
{
	const std::vector<double> t = {0.0, 5.0 / 12.0, 0.5, 11.0 / 12.0, 1.0};
	/* Degree 3, n = 4: one interior knot (t1 + t2 + t3) / 3 = 22 / 36. */
	const auto u3 = averagedKnots(t, 3);
	const std::vector<double> e3 = {0, 0, 0, 0, 22.0 / 36.0, 1, 1, 1, 1};
	ASSERT_EQ(u3.size(), e3.size());
	for (size_t k = 0; k < e3.size(); k++)
		EXPECT_NEAR(u3[k], e3[k], 1e-15) << k;
	/* Degree 2: interior knots (t1 + t2) / 2 and (t2 + t3) / 2. */
	const auto u2 = averagedKnots(t, 2);
	const std::vector<double> e2 = {0, 0, 0, (5.0 / 12 + 0.5) / 2, (0.5 + 11.0 / 12) / 2, 1, 1, 1};
	ASSERT_EQ(u2.size(), e2.size());
	for (size_t k = 0; k < e2.size(); k++)
		EXPECT_NEAR(u2[k], e2[k], 1e-15) << k;
	/* Least-squares knots with as many control points as data are the same. */
	EXPECT_EQ(leastSquaresKnots(t, 3, 5), u3);
}

TEST(BSpline, InterpolationPassesThroughTheData)
{
	Eigen::MatrixXd q(5, 2);
	q << 0, 0, 3, 4, 3, 5, 6, 9, 6, 10;
	auto fit = fitBSpline(q, 3, 5);
	ASSERT_TRUE(fit.status.ok());
	for (int k = 0; k < 5; k++) {
		const Eigen::VectorXd p = fit.curve.evaluate(fit.parameters[k]);
		EXPECT_NEAR(p(0), q(k, 0), 1e-9);
		EXPECT_NEAR(p(1), q(k, 1), 1e-9);
	}
}

TEST(BSpline, BasisIsAPartitionOfUnity)
{
	const std::vector<double> knots = {0, 0, 0, 0, 0.3, 0.6, 1, 1, 1, 1};
	for (double u : {0.0, 0.1, 0.3, 0.45, 0.99, 1.0}) {
		const int span = findKnotSpan(knots, 3, 6, u);
		double n[4];
		basisFunctions(knots, span, 3, u, n);
		EXPECT_NEAR(n[0] + n[1] + n[2] + n[3], 1.0, 1e-14) << u;
	}
}

TEST(BSpline, LeastSquaresReproducesACubicAndItsDerivative)
{
	/* Points on the cubic (s, s^3 - s) are in the spline space of any cubic B-spline. */
	const int m = 60;
	Eigen::MatrixXd q(m, 2);
	for (int k = 0; k < m; k++) {
		const double s = -1.0 + 2.0 * k / (m - 1);
		q(k, 0) = s;
		q(k, 1) = s * s * s - s;
	}
	auto fit = fitBSpline(q, 3, 8);
	ASSERT_TRUE(fit.status.ok());
	EXPECT_LT(fit.rmsResidual, 0.02);
	/* The derivative matches a finite difference. */
	const double u = 0.37, h = 1e-6;
	const Eigen::VectorXd fd = (fit.curve.evaluate(u + h) - fit.curve.evaluate(u - h)) / (2 * h);
	const Eigen::VectorXd d = fit.curve.derivative(u);
	EXPECT_NEAR(d(0), fd(0), 1e-5);
	EXPECT_NEAR(d(1), fd(1), 1e-5);
}

TEST(BSpline, TooFewPointsIsAnError)
{
	Eigen::MatrixXd q(3, 2);
	q << 0, 0, 1, 1, 2, 0;
	EXPECT_FALSE(fitBSpline(q, 3, 3).status.ok());
}
