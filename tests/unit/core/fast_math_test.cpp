#include <cmath>

#include <gtest/gtest.h>

#include "relicscan/common/fast_math.h"

using namespace relicscan;

TEST(FastMath, Atan2WithinTenMicroradiansEverywhere)
{
	double worst = 0.0;
	for (int k = 0; k < 100000; k++) {
		const double t = -M_PI + 2.0 * M_PI * (k + 0.37) / 100000;
		for (double r : {1e-6, 0.3, 45.0, 1e4}) {
			const double y = r * std::sin(t), x = r * std::cos(t);
			worst = std::max(worst, std::abs(fastAtan2(y, x) - std::atan2(y, x)));
		}
	}
	std::printf("largest error %.2e rad\n", worst);
	EXPECT_LT(worst, 1e-5);
	/* The axes and the quadrants' signs. */
	EXPECT_DOUBLE_EQ(fastAtan2(0.0, 1.0), 0.0);
	EXPECT_NEAR(fastAtan2(1.0, 0.0), M_PI / 2, 1e-12);
	EXPECT_NEAR(fastAtan2(0.0, -1.0), M_PI, 1e-12);
	EXPECT_NEAR(fastAtan2(-1.0, 0.0), -M_PI / 2, 1e-12);
	EXPECT_EQ(fastAtan2(0.0, 0.0), 0.0);
}
