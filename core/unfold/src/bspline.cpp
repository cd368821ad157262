#include "relicscan/unfold/bspline.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

namespace relicscan::unfold {

std::vector<double> chordLengthParameters(const Eigen::MatrixXd &q)
{
	const Eigen::Index n = q.rows();
	std::vector<double> t(static_cast<size_t>(n), 0.0);
	if (n == 0)
		return t;
	double total = 0.0;
	std::vector<double> cumulative(static_cast<size_t>(n), 0.0);
	for (Eigen::Index k = 1; k < n; k++) {
		total += (q.row(k) - q.row(k - 1)).norm();
		cumulative[k] = total;
	}
	if (n == 1)
		return t;
	if (total <= 0.0) {
		for (Eigen::Index k = 0; k < n; k++)
			t[k] = static_cast<double>(k) / static_cast<double>(n - 1);
		return t;
	}
	for (Eigen::Index k = 1; k < n - 1; k++)
		t[k] = cumulative[k] / total;
	t[n - 1] = 1.0;
	return t;
}

std::vector<double> averagedKnots(const std::vector<double> &t, int degree)
{
	const int n = static_cast<int>(t.size()) - 1; // n+1 parameters, n+1 control points
	std::vector<double> u(static_cast<size_t>(n + degree + 2), 0.0);
	for (int m = n + 1; m <= n + degree + 1; m++)
		u[m] = 1.0;
	for (int j = 1; j <= n - degree; j++) {
		double sum = 0.0;
		for (int i = j; i <= j + degree - 1; i++)
			sum += t[i];
		u[j + degree] = sum / degree;
	}
	return u;
}

std::vector<double> leastSquaresKnots(const std::vector<double> &t, int degree, int controlPoints)
{
	const int m = static_cast<int>(t.size()) - 1; // m+1 data points
	const int n = controlPoints - 1;              // n+1 control points
	if (n == m)
		return averagedKnots(t, degree);
	std::vector<double> u(static_cast<size_t>(n + degree + 2), 0.0);
	for (int k = n + 1; k <= n + degree + 1; k++)
		u[k] = 1.0;
	const double d = static_cast<double>(m + 1) / static_cast<double>(n - degree + 1);
	for (int j = 1; j <= n - degree; j++) {
		const int i = static_cast<int>(j * d);
		const double alpha = j * d - i;
		u[degree + j] = (1.0 - alpha) * t[i - 1] + alpha * t[i];
	}
	return u;
}

int findKnotSpan(const std::vector<double> &knots, int degree, int controlPoints, double u)
{
	const int n = controlPoints - 1;
	if (u >= knots[n + 1])
		return n;
	if (u <= knots[degree])
		return degree;
	int low = degree, high = n + 1;
	int mid = (low + high) / 2;
	while (u < knots[mid] || u >= knots[mid + 1]) {
		if (u < knots[mid])
			high = mid;
		else
			low = mid;
		mid = (low + high) / 2;
	}
	return mid;
}

void basisFunctions(const std::vector<double> &knots, int span, int degree, double u, double *out)
{
	double left[16], right[16];
	out[0] = 1.0;
	for (int j = 1; j <= degree; j++) {
		left[j] = u - knots[span + 1 - j];
		right[j] = knots[span + j] - u;
		double saved = 0.0;
		for (int r = 0; r < j; r++) {
			const double denom = right[r + 1] + left[j - r];
			const double temp = denom != 0.0 ? out[r] / denom : 0.0;
			out[r] = saved + right[r + 1] * temp;
			saved = left[j - r] * temp;
		}
		out[j] = saved;
	}
}

Eigen::VectorXd BSplineCurve::evaluate(double u) const
{
	u = std::clamp(u, 0.0, 1.0);
	const int n = static_cast<int>(controlPoints.rows());
	const int span = findKnotSpan(knots, degree, n, u);
	double basis[16];
	basisFunctions(knots, span, degree, u, basis);
	Eigen::VectorXd p = Eigen::VectorXd::Zero(controlPoints.cols());
	for (int i = 0; i <= degree; i++)
		p += basis[i] * controlPoints.row(span - degree + i).transpose();
	return p;
}

Eigen::VectorXd BSplineCurve::derivative(double u) const
{
	/* The derivative is a B-spline of degree-1 over the control point differences. */
	u = std::clamp(u, 0.0, 1.0);
	const int n = static_cast<int>(controlPoints.rows());
	if (degree == 0 || n < 2)
		return Eigen::VectorXd::Zero(controlPoints.cols());
	const int span = findKnotSpan(knots, degree, n, u);
	std::vector<double> k2(knots.begin() + 1, knots.end() - 1);
	double basis[16];
	const int spanD = span - 1;
	basisFunctions(k2, spanD, degree - 1, u, basis);
	Eigen::VectorXd d = Eigen::VectorXd::Zero(controlPoints.cols());
	for (int i = 0; i <= degree - 1; i++) {
		const int idx = spanD - (degree - 1) + i; // index into Q_i = p (P_{i+1} - P_i) / (u_{i+p+1} - u_{i+1})
		const double denom = knots[idx + degree + 1] - knots[idx + 1];
		if (denom <= 0.0)
			continue;
		d += basis[i] * degree / denom *
		     (controlPoints.row(idx + 1) - controlPoints.row(idx)).transpose();
	}
	return d;
}

BSplineFitResult fitBSpline(const Eigen::MatrixXd &q, int degree, int controlPoints)
{
	BSplineFitResult result;
	const int rows = static_cast<int>(q.rows());
	if (degree < 1 || degree > 10) {
		result.status = {StatusCode::InvalidArgument, "B-spline degree must be 1..10"};
		return result;
	}
	if (rows < degree + 1 || controlPoints < degree + 1 || controlPoints > rows) {
		result.status = {StatusCode::TooFewPoints,
				 "a B-spline of degree " + std::to_string(degree) + " needs at least " +
					 std::to_string(degree + 1) + " profile points, got " +
					 std::to_string(rows)};
		return result;
	}
	const int m = rows - 1, n = controlPoints - 1;
	result.parameters = chordLengthParameters(q);
	const std::vector<double> &t = result.parameters;
	BSplineCurve &curve = result.curve;
	curve.degree = degree;
	curve.knots = leastSquaresKnots(t, degree, controlPoints);
	curve.controlPoints.resize(controlPoints, q.cols());

	/* Basis matrix N (m+1 x n+1). */
	Eigen::MatrixXd N = Eigen::MatrixXd::Zero(rows, controlPoints);
	double basis[16];
	for (int k = 0; k <= m; k++) {
		const int span = findKnotSpan(curve.knots, degree, controlPoints, t[k]);
		basisFunctions(curve.knots, span, degree, t[k], basis);
		for (int i = 0; i <= degree; i++)
			N(k, span - degree + i) = basis[i];
	}

	if (n == m) {
		curve.controlPoints = N.fullPivLu().solve(q);
	} else {
		/* P_0 = Q_0, P_n = Q_m; interior control points by least squares (P&T eq. 9.63-9.67). */
		curve.controlPoints.row(0) = q.row(0);
		curve.controlPoints.row(n) = q.row(m);
		if (n >= 2) {
			Eigen::MatrixXd R(m - 1, q.cols());
			for (int k = 1; k < m; k++)
				R.row(k - 1) = q.row(k) - N(k, 0) * q.row(0) - N(k, n) * q.row(m);
			Eigen::MatrixXd Ni = N.block(1, 1, m - 1, n - 1);
			Eigen::MatrixXd A = Ni.transpose() * Ni;
			Eigen::MatrixXd b = Ni.transpose() * R;
			curve.controlPoints.block(1, 0, n - 1, q.cols()) = A.ldlt().solve(b);
		}
	}
	double sq = 0.0;
	for (int k = 0; k <= m; k++)
		sq += (curve.evaluate(t[k]) - q.row(k).transpose()).squaredNorm();
	result.rmsResidual = std::sqrt(sq / rows);
	if (!curve.controlPoints.allFinite())
		result.status = {StatusCode::Internal, "B-spline fit is singular"};
	return result;
}

} // namespace relicscan::unfold
