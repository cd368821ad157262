#pragma once

#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"

namespace relicscan::unfold {

/* A clamped B-spline curve of any dimension (Piegl & Tiller, "The NURBS Book", ch. 2 and 9), on
 * the parameter range [0, 1]. Control points are the rows of controlPoints. */
struct BSplineCurve {
	int degree = 3;
	std::vector<double> knots;   // size = number of control points + degree + 1
	Eigen::MatrixXd controlPoints; // n x dim

	bool valid() const { return controlPoints.rows() > degree && !knots.empty(); }
	int dimension() const { return static_cast<int>(controlPoints.cols()); }
	Eigen::VectorXd evaluate(double u) const;
	Eigen::VectorXd derivative(double u) const;
};

/* Paper eq. (3): chord-length parameters t_0 = 0 .. t_n = 1 of the data points (rows of q).
 * Coincident points share a parameter; all coincident gives uniform parameters. */
std::vector<double> chordLengthParameters(const Eigen::MatrixXd &q);

/* Paper eq. (4): knots by averaging the parameters (P&T eq. 9.8), for a curve of `degree` with as
 * many control points as parameters: degree+1 zeros, n-degree averages, degree+1 ones. */
std::vector<double> averagedKnots(const std::vector<double> &t, int degree);

/* The generalisation of eq. (4) for least squares with fewer control points than data points
 * (P&T eq. 9.68-9.69): each interior knot averages the parameters over its share of the data.
 * Equals averagedKnots() when controlPoints == t.size(). */
std::vector<double> leastSquaresKnots(const std::vector<double> &t, int degree, int controlPoints);

/* Index of the knot span holding u (P&T A2.1). */
int findKnotSpan(const std::vector<double> &knots, int degree, int controlPoints, double u);

/* The degree+1 non-zero basis functions N_{span-degree..span, degree}(u) (P&T A2.2). */
void basisFunctions(const std::vector<double> &knots, int span, int degree, double u, double *out);

struct BSplineFitResult {
	Status status;
	BSplineCurve curve;
	std::vector<double> parameters; // t_k of the data points
	double rmsResidual = 0.0;
};

/* Least-squares fit (P&T 9.4.1) of a curve with `controlPoints` control points to the data points
 * (rows of q) in their given order, chord-length parameters, averaged knots; the first and last
 * data points are interpolated. controlPoints == rows(q) gives global interpolation (eq. 2-4). */
BSplineFitResult fitBSpline(const Eigen::MatrixXd &q, int degree, int controlPoints);

} // namespace relicscan::unfold
