#include <cerrno>

#include <gtest/gtest.h>

#include "relicscan/drivers/factory.h"
#include "relicscan/drivers/mock/mock_camera.h"
#include "relicscan/drivers/mock/mock_turntable.h"

using namespace relicscan::drivers;

TEST(DeviceUri, SchemeAndTarget)
{
	auto uri = parseDeviceUri("gpiod:/dev/gpiochip0");
	ASSERT_TRUE(uri.ok()) << uri.message();
	EXPECT_EQ(uri->scheme, "gpiod");
	EXPECT_EQ(uri->target, "/dev/gpiochip0");

	auto lc = parseDeviceUri("libcamera:/base/soc/i2c0mux/i2c@1/imx219@10");
	ASSERT_TRUE(lc.ok());
	EXPECT_EQ(lc->scheme, "libcamera");
	EXPECT_EQ(lc->target, "/base/soc/i2c0mux/i2c@1/imx219@10"); // only the first ':' splits

	auto sim = parseDeviceUri("sim");
	ASSERT_TRUE(sim.ok());
	EXPECT_EQ(sim->scheme, "sim");
	EXPECT_TRUE(sim->target.empty());
}

TEST(DeviceUri, Errors)
{
	for (const char *bad : {"", "gpiod:", "GPIOD:/dev/gpiochip0", ":x", "v4l2 :/dev/video0",
				"mock:gone\n", "dr*m:card0"}) {
		auto uri = parseDeviceUri(bad);
		EXPECT_FALSE(uri.ok()) << "'" << bad << "'";
		EXPECT_EQ(uri.error(), -EINVAL) << "'" << bad << "'";
		EXPECT_FALSE(uri.message().empty());
	}
}

TEST(Factory, UnknownSchemeListsTheBuiltOnes)
{
	TurntableConfig config;
	config.device = "serial:/dev/ttyUSB0";
	auto t = createTurntable(config);
	ASSERT_FALSE(t.ok());
	EXPECT_EQ(t.error(), -ENOENT);
	EXPECT_NE(t.message().find("no backend 'serial'"), std::string::npos) << t.message();
	EXPECT_NE(t.message().find("mock"), std::string::npos) << t.message();
}

TEST(Factory, MockFaultsFromTheString)
{
	CameraConfig config;
	config.device = "mock:fail-after=2";
	auto cam = createCamera(config);
	ASSERT_TRUE(cam.ok()) << cam.message();
	auto *mock = dynamic_cast<MockCamera *>(cam->get());
	ASSERT_NE(mock, nullptr);
	EXPECT_EQ(mock->recorder().faults().failAfter, 2);

	config.device = "mock:gone,stall";
	auto gone = createCamera(config);
	ASSERT_TRUE(gone.ok());
	EXPECT_EQ((*gone)->open({}), -ENODEV);

	for (const char *bad : {"mock:fail-after=", "mock:fail-after=-1", "mock:fail-after=2x",
				"mock:explode", "mock:gone,,timeout"}) {
		config.device = bad;
		auto c = createCamera(config);
		EXPECT_FALSE(c.ok()) << bad;
		EXPECT_EQ(c.error(), -EINVAL) << bad;
	}
}

TEST(Factory, BadStepperConfigIsRefused)
{
	TurntableConfig config;
	config.stepper.gearRatio = 1.0 / 3.0; // 3200/3 microsteps per revolution: would drift
	auto t = createTurntable(config);
	ASSERT_FALSE(t.ok());
	EXPECT_EQ(t.error(), -EINVAL);
	EXPECT_NE(t.message().find("whole number"), std::string::npos) << t.message();
}

TEST(Factory, RegisterBackend)
{
	int made = 0;
	Creator creator = [&](const DeviceUri &uri, const DeviceConfig &config) {
		++made;
		EXPECT_EQ(uri.target, "left");
		EXPECT_NE(std::get_if<TurntableConfig>(&config), nullptr);
		const auto &stepper = std::get<TurntableConfig>(config).stepper;
		return Result<std::unique_ptr<Device>>(std::make_unique<MockTurntable>(stepper));
	};
	ASSERT_EQ(registerBackend(DeviceKind::Turntable, "testrig", creator), 0);
	EXPECT_EQ(registerBackend(DeviceKind::Turntable, "testrig", creator), -EEXIST);
	EXPECT_EQ(registerBackend(DeviceKind::Turntable, "Bad Name", creator), -EINVAL);
	EXPECT_EQ(registerBackend(DeviceKind::Turntable, "empty", Creator{}), -EINVAL);

	auto schemes = registeredSchemes(DeviceKind::Turntable);
	EXPECT_NE(std::find(schemes.begin(), schemes.end(), "testrig"), schemes.end());
	auto cameraSchemes = registeredSchemes(DeviceKind::Camera);
	EXPECT_EQ(std::find(cameraSchemes.begin(), cameraSchemes.end(), "testrig"), cameraSchemes.end());

	TurntableConfig config;
	config.device = "testrig:left";
	auto t = createTurntable(config);
	ASSERT_TRUE(t.ok()) << t.message();
	EXPECT_EQ(made, 1);

	EXPECT_TRUE(unregisterBackend(DeviceKind::Turntable, "testrig"));
	EXPECT_FALSE(unregisterBackend(DeviceKind::Turntable, "testrig"));
	EXPECT_EQ(createTurntable(config).error(), -ENOENT);
}

TEST(Factory, CreatorOfTheWrongKindIsCaught)
{
	ASSERT_EQ(registerBackend(DeviceKind::Button, "confused",
				  [](const DeviceUri &, const DeviceConfig &) {
					  return Result<std::unique_ptr<Device>>(
						  std::make_unique<MockCamera>());
				  }),
		  0);
	ButtonConfig config;
	config.device = "confused";
	auto b = createButton(config);
	EXPECT_FALSE(b.ok());
	EXPECT_EQ(b.error(), -EINVAL);
	unregisterBackend(DeviceKind::Button, "confused");
}

TEST(Factory, CreatorFailureCarriesItsReason)
{
	ASSERT_EQ(registerBackend(DeviceKind::Projector, "broken",
				  [](const DeviceUri &, const DeviceConfig &) {
					  return Result<std::unique_ptr<Device>>::failure(-ENODEV,
											   "no display");
				  }),
		  0);
	ProjectorConfig config;
	config.device = "broken";
	auto p = createProjector(config);
	EXPECT_EQ(p.error(), -ENODEV);
	EXPECT_NE(p.message().find("no display"), std::string::npos);
	unregisterBackend(DeviceKind::Projector, "broken");
}

TEST(DisplayModeString, ParsesAndRefuses)
{
	auto m = parseDisplayMode("1920x1080@60");
	ASSERT_TRUE(m.ok());
	EXPECT_EQ(m->width, 1920u);
	EXPECT_EQ(m->height, 1080u);
	EXPECT_DOUBLE_EQ(m->refreshHz, 60.0);
	auto m2 = parseDisplayMode("1280x720");
	ASSERT_TRUE(m2.ok());
	EXPECT_EQ(m2->refreshHz, 0.0);
	for (const char *bad : {"", "1920", "1920x", "0x1080", "1920x1080@", "1920x1080@60Hz", "axb"})
		EXPECT_FALSE(parseDisplayMode(bad).ok()) << bad;
}

TEST(ErrorName, SaysTheErrno)
{
	EXPECT_EQ(errorName(0), "ok");
	EXPECT_NE(errorName(-ENODEV).find("ENODEV"), std::string::npos);
}
