/* measureSettleTime() over a mock table and camera looking at a plate that rings after a move
 * (ringing_plate.h): the settle time found against the ring time the fake is built with. */
#include <cerrno>
#include <cstdio>

#include <gtest/gtest.h>

#include "relicscan/drivers/mock/mock_camera.h"
#include "relicscan/drivers/mock/mock_turntable.h"
#include "relicscan/drivers/mock/ringing_plate.h"
#include "relicscan/drivers/settle_measure.h"

using namespace relicscan::drivers;

namespace
{

struct Rig {
	MockTurntable table;
	MockCamera camera;
	RingingPlate plate;

	explicit Rig(const RingingPlate &p)
	    : plate(p)
	{
		camera.setGenerator([this](Frame &f) { plate.render(table, f); });
		EXPECT_EQ(table.enable(true), 0);
		EXPECT_EQ(camera.open({64, 48, PixelFormat::Grey8, 30.0}), 0);
		EXPECT_EQ(camera.start(), 0);
	}
};

} // namespace

/* The texture moves 20 grey levels (mean absolute difference) per pixel of shift at small shifts,
 * so the default threshold of 1 grey level is the plate within 0.05 px of still: its ring time is
 * decay * ln(amplitude / 0.05). The measurement's frame is the first after the envelope fell
 * under that, or earlier by up to half a ring cycle (the swing passes zero), never later than a
 * frame period (33 ms at 30 fps) after it. */
TEST(SettleTime, FoundFromFrameDifferencesOfARingingPlate)
{
	for (const int64_t decay : {int64_t(80'000'000), int64_t(30'000'000)}) {
		RingingPlate p;
		p.decayNs = decay;
		Rig rig(p);
		const SettleResult r = measureSettleTime(rig.table, rig.camera);
		ASSERT_EQ(r.status, 0) << r.message;
		const int64_t truth = p.ringNs(0.05);
		const int64_t period = 1'000'000'000 / 30;
		std::printf("[ figures ] plate ringing %.0f ms decay (within 0.05 px after %.0f "
			    "ms): settle measured %.0f ms "
			    "(differences peak %.1f, floor %.2f, %zu frames)\n",
		    decay / 1e6, truth / 1e6, r.settleNs / 1e6, r.peakDiff, r.floorDiff,
		    r.diffs.size());
		EXPECT_LE(r.settleNs, truth + period);
		EXPECT_GE(r.settleNs, truth - int64_t(1e9 / p.frequencyHz / 2) - period);
		EXPECT_GT(r.peakDiff, 50.0); // the first frames swing by pixels
		EXPECT_LT(r.floorDiff, 1.0);
	}
}

TEST(SettleTime, APlateStillRingingAtTheWindowsEndIsRefused)
{
	RingingPlate p;
	p.decayNs = 2'000'000'000; // rings for seconds
	Rig rig(p);
	SettleOptions o;
	o.windowNs = 500'000'000;
	const SettleResult r = measureSettleTime(rig.table, rig.camera, o);
	EXPECT_EQ(r.status, -EAGAIN) << r.message;
	EXPECT_NE(r.message.find("did not settle"), std::string::npos) << r.message;

	MockCamera idle;
	MockTurntable off;
	EXPECT_EQ(measureSettleTime(off, idle).status, -EPERM);
}
