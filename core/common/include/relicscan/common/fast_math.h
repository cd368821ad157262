#pragma once

#include <cmath>

namespace relicscan {

/* atan2 to about 1e-5 rad (a minimax polynomial for atan on [0, 1] and the octant folded back),
 * several times cheaper than libm's: for seeds and bins, not for results. atan2(0, 0) = 0. */
inline double fastAtan2(double y, double x)
{
	const double ax = std::fabs(x), ay = std::fabs(y);
	const double hi = ax > ay ? ax : ay, lo = ax > ay ? ay : ax;
	if (hi == 0.0)
		return 0.0;
	const double a = lo / hi, s = a * a;
	double r = a * (0.99997726 +
			s * (-0.33262347 + s * (0.19354346 + s * (-0.11643287 + s * (0.05265332 + s * -0.01172120)))));
	if (ay > ax)
		r = 1.5707963267948966 - r;
	if (x < 0.0)
		r = 3.141592653589793 - r;
	return y < 0.0 ? -r : r;
}

} // namespace relicscan
