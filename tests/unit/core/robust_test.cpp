/* The robust statistics' selection (selectInPlace) against std::nth_element: the same k-th value
 * and the same partition contract, on random, sorted, reversed and many-equal data; the median,
 * the robust scale and a robust line fit against known values. */
#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "robust.h"

using namespace relicscan::unfold;

namespace {

void expectSelects(std::vector<double> v, size_t k, const char *what)
{
	std::vector<double> expected = v;
	std::nth_element(expected.begin(), expected.begin() + k, expected.end());
	selectInPlace(v.data(), v.size(), k);
	ASSERT_EQ(v[k], expected[k]) << what << ", n " << v.size() << ", k " << k;
	for (size_t i = 0; i < k; i++)
		ASSERT_LE(v[i], v[k]) << what << ": before k at " << i;
	for (size_t i = k + 1; i < v.size(); i++)
		ASSERT_GE(v[i], v[k]) << what << ": after k at " << i;
	std::sort(v.begin(), v.end());
	std::sort(expected.begin(), expected.end());
	EXPECT_EQ(v, expected) << what << ": not a permutation";
}

} // namespace

TEST(RobustSelect, MatchesNthElementOnRandomSortedAndEqualData)
{
	std::mt19937 rng(7);
	std::normal_distribution<double> normal;
	for (const size_t n : {size_t(1), size_t(2), size_t(3), size_t(24), size_t(25), size_t(100), size_t(601),
			       size_t(20000)}) {
		std::vector<double> random(n), sorted(n), reversed(n), fewValues(n), equal(n, 1.25), sawtooth(n);
		for (size_t i = 0; i < n; i++) {
			random[i] = normal(rng);
			sorted[i] = static_cast<double>(i);
			reversed[i] = static_cast<double>(n - i);
			fewValues[i] = static_cast<double>(rng() % 3);
			sawtooth[i] = static_cast<double>(i % 17);
		}
		for (const size_t k : {size_t(0), n / 4, n / 2, n - 1}) {
			expectSelects(random, k, "random");
			expectSelects(sorted, k, "sorted");
			expectSelects(reversed, k, "reversed");
			expectSelects(fewValues, k, "three values");
			expectSelects(equal, k, "all equal");
			expectSelects(sawtooth, k, "sawtooth");
		}
	}
}

TEST(RobustSelect, MedianScaleAndLineFitAgainstKnownValues)
{
	std::vector<double> odd = {5, 1, 4, 2, 3};
	EXPECT_EQ(medianInPlace(odd), 3.0);
	std::vector<double> even = {6, 1, 5, 2, 4, 3};
	EXPECT_EQ(medianInPlace(even), 3.5);
	EXPECT_EQ(median({}), 0.0);

	/* Gaussian samples: 1.4826 MAD estimates sigma (2 % at 20,000 samples, 4 sigma of its spread). */
	std::mt19937 rng(11);
	std::normal_distribution<double> normal(3.0, 0.5);
	std::vector<double> g(20000);
	for (double &x : g)
		x = normal(rng);
	EXPECT_NEAR(robustScale(g), 0.5, 0.01);
	EXPECT_NEAR(median(g), 3.0, 0.02);

	/* y = 2 + 0.5 x with noise 0.01 and a fifth of the samples 10 off: the fit ignores them. */
	std::vector<std::array<double, 2>> X;
	std::vector<double> y;
	std::normal_distribution<double> noise(0.0, 0.01);
	for (int i = 0; i < 500; i++) {
		const double x = 0.1 * i;
		X.push_back({1.0, x});
		y.push_back(2.0 + 0.5 * x + noise(rng) + (i % 5 == 0 ? 10.0 : 0.0));
	}
	std::vector<double> res;
	double sigma = 0.0;
	const Eigen::Vector2d coef = robustLinearFit<2>(X, y, 1e-4, res, sigma);
	EXPECT_NEAR(coef(0), 2.0, 0.005);
	EXPECT_NEAR(coef(1), 0.5, 2e-4);
	/* sigma is the scale of all residuals: the outliers' fifth lifts it to 1.32 of the noise's
	 * (the MAD is then the 62.5th percentile of the inliers' |residual|); the inliers' own is
	 * the noise's. */
	EXPECT_NEAR(sigma, 0.0132, 0.0015);
	std::vector<double> inliers;
	for (size_t i = 0; i < res.size(); i++)
		if (i % 5 != 0)
			inliers.push_back(res[i]);
	EXPECT_NEAR(robustScale(inliers), 0.01, 0.0015);
}

TEST(RobustNormalEquations, MatchTheDenseProductAndTheResidualsTheirDefinition)
{
	/* 500 rows of 4 terms (the first the constant), random weights: A = X^T diag(w) X + 1e-9 I
	 * and b = X^T diag(w) y as Eigen's dense products give them, to 1e-12 relative; A
	 * symmetric; the residuals y - X c exactly as their definition sums them. */
	constexpr int M = 4;
	std::mt19937 rng(5);
	std::uniform_real_distribution<double> u(-2.0, 2.0), wt(0.0, 1.0);
	const size_t n = 500;
	std::vector<std::array<double, M>> X(n);
	std::vector<double> y(n), w(n);
	Eigen::MatrixXd Xd(n, M);
	Eigen::VectorXd yd(n), wd(n);
	for (size_t i = 0; i < n; i++) {
		X[i] = {1.0, u(rng), u(rng), u(rng)};
		y[i] = u(rng);
		w[i] = wt(rng);
		for (int t = 0; t < M; t++)
			Xd(i, t) = X[i][t];
		yd(i) = y[i];
		wd(i) = w[i];
	}
	Eigen::Matrix<double, M, M> A;
	Eigen::Matrix<double, M, 1> b;
	weightedNormalEquations<M>(X, y, w, A, b);
	const Eigen::MatrixXd Aref = Xd.transpose() * wd.asDiagonal() * Xd + 1e-9 * Eigen::MatrixXd::Identity(M, M);
	const Eigen::VectorXd bref = Xd.transpose() * (wd.array() * yd.array()).matrix();
	EXPECT_LT((A - Aref).norm(), 1e-12 * Aref.norm());
	EXPECT_LT((b - bref).norm(), 1e-12 * bref.norm());
	EXPECT_EQ(A, A.transpose());
	const Eigen::Matrix<double, M, 1> c(0.5, -1.0, 2.0, 0.25);
	std::vector<double> res(n);
	linearResiduals<M>(X, y, c, res);
	for (size_t i = 0; i < n; i++)
		EXPECT_EQ(res[i], y[i] - (((X[i][0] * c(0) + X[i][1] * c(1)) + X[i][2] * c(2)) + X[i][3] * c(3)));
}
