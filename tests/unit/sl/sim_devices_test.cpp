/* The virtual rig behind the drivers' interfaces: created by the factory as "sim". */
#include <cmath>

#include <gtest/gtest.h>

#include "relicscan/drivers/factory.h"
#include "relicscan/sim/sim_devices.h"

using namespace relicscan;

TEST(SimDevices, FactoryCreatesARigThatSeesWhatIsProjected)
{
	sim::SceneConfig scene = sim::defaultScene();
	scene.rig = sim::smallRig();
	sim::setSimWorld(std::make_shared<sim::SimWorld>(scene));
	ASSERT_EQ(sim::registerSimBackends(), 0);
	ASSERT_EQ(sim::registerSimBackends(), 0); // idempotent

	drivers::TurntableConfig tc;
	tc.device = "sim";
	auto table = drivers::createTurntable(tc);
	ASSERT_TRUE(table) << table.message();
	drivers::CameraConfig cc;
	cc.device = "sim";
	auto camera = drivers::createCamera(cc);
	ASSERT_TRUE(camera) << camera.message();
	drivers::ProjectorConfig pc;
	pc.device = "sim";
	auto projector = drivers::createProjector(pc);
	ASSERT_TRUE(projector) << projector.message();

	ASSERT_EQ((*projector)->open(), 0);
	EXPECT_EQ((*projector)->mode().width, 640u);
	ASSERT_EQ((*camera)->open({}), 0);
	EXPECT_EQ((*camera)->format().width, 640u);
	ASSERT_EQ((*camera)->start(), 0);
	ASSERT_EQ((*table)->enable(true), 0);
	ASSERT_EQ((*table)->rotateBy(M_PI / 2), 0);
	EXPECT_NEAR(sim::simWorld()->turntableRad(), M_PI / 2, 1e-3);

	auto grabMean = [&](uint8_t level) {
		std::vector<uint8_t> img(640 * 360, level);
		int64_t shown = 0;
		EXPECT_EQ((*projector)->show({640, 360, drivers::PixelFormat::Grey8, 640, img.data()}, shown), 0);
		drivers::Frame f;
		EXPECT_EQ((*camera)->grab(shown, 1'000'000'000, f), 0);
		EXPECT_GE(f.timestampNs, shown);
		double sum = 0;
		for (uint8_t v : f.data)
			sum += v;
		return sum / f.data.size();
	};
	const double white = grabMean(255), black = grabMean(0);
	EXPECT_GT(white, black + 20.0);
	sim::setSimWorld(nullptr);
}
