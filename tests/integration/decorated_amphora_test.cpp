/* The light amphora keeps its figures with the default capture (issue 21's last target): the
 * held-out decorated amphora of decorated_amphora.h, scanned with the station's default capture
 * (exposure metered per relic, HDR auto) and measured against the rig's truth. The bounds are the
 * figures of main before the capture work (fd8c425, the commit) on the same scene, less a
 * stated tolerance (docs/performance.md). The 24-view scan is CaptureLong's. */
#include "decorated_amphora.h"

using namespace relicscan;
using namespace relicscan::test;

/* Main before the capture work (fd8c425: the nominal exposure fixed, no HDR), the same scene and
 * the rig's true calibration, 8 views (`relicscan scan --sim --scene amphora.toml --calibration
 * true.yml`, measured as here): 0.0127 mm RMS, p99 0.042 mm, 100.00 % coverage, relief correlation
 * 0.393 (D) and 0.707 (smooth). Main's default capture: 0.0118 mm, 0.040 mm, 100.00 %, 0.393 and
 * 0.722. The bounds: the old figures with 10 % on the distances, half a point of coverage and 0.02
 * of correlation. The camera's own auto exposure (its controls not set, `--exposure camera --hdr
 * off`) fails every one: 0.0512 mm, p99 0.229 mm, 96.03 %, 0.329 and 0.538. The correlations
 * depend on the unfolding as well (the same with fd8c425's and main's). */
TEST(SimCapture, DecoratedLightAmphoraKeepsItsFigures)
{
	const DecoratedScan now = scanDecoratedAmphora(kViews, "decorated");
	ASSERT_TRUE(now.ok);
	EXPECT_TRUE(now.exposure.value("locked", false));
	EXPECT_GE(now.figures.accuracy.coverage, 0.995);
	EXPECT_LE(now.figures.accuracy.rms, 0.014);
	EXPECT_LE(now.figures.accuracy.p99, 0.046);
	EXPECT_GE(now.figures.patchCorrelation, 0.37);
	EXPECT_GE(now.figures.smoothCorrelation, 0.69);
}
