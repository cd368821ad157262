#include <cerrno>

#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include "relicscan/drivers/inventory.h"

using namespace relicscan::drivers;

namespace {

bool has(const std::vector<std::string> &lines, const std::string &text)
{
	for (const auto &l : lines)
		if (l.find(text) != std::string::npos)
			return true;
	return false;
}

} // namespace

TEST(Inventory, GpioLinesAndMissing)
{
	GpioChipInfo chip{"/dev/gpiochip0", "gpiochip0", "pinctrl-bcm2711", {}};
	chip.lines.push_back({17, "GPIO17", "", false, false, false});
	chip.lines.push_back({18, "GPIO18", "relicscan", true, true, true});
	chip.lines.push_back({19, "", "", false, false, true});
	auto s = formatGpioInventory(std::vector<GpioChipInfo>{chip});
	EXPECT_TRUE(s.missing.empty());
	ASSERT_EQ(s.lines.size(), 4u);
	EXPECT_EQ(s.lines[0], "/dev/gpiochip0 [pinctrl-bcm2711] 3 lines");
	EXPECT_EQ(s.lines[1], "  17 GPIO17 input");
	EXPECT_EQ(s.lines[2], "  18 GPIO18 output active-low used by relicscan");
	EXPECT_EQ(s.lines[3], "  19 - input used by kernel");

	auto none = formatGpioInventory(Result<std::vector<GpioChipInfo>>::failure(-ENOENT, "no /dev/gpiochip*"));
	ASSERT_EQ(none.missing.size(), 1u);
	EXPECT_EQ(none.missing[0], "no /dev/gpiochip*");
}

TEST(Inventory, VideoNodesFormatsControls)
{
	V4l2DeviceInfo cam;
	cam.path = "/dev/video0";
	cam.driver = "uvcvideo";
	cam.card = "HD USB Camera";
	cam.bus = "usb-0000:01:00.0-1.3";
	cam.capture = true;
	cam.formats = {{V4L2_PIX_FMT_MJPEG, 1920, 1080, {30, 15}}, {V4L2_PIX_FMT_YUYV, 640, 480, {}}};
	V4l2ControlInfo c;
	c.name = "Gain";
	c.maximum = 255;
	c.defaultValue = 32;
	c.value = 40;
	cam.controls = {c};
	V4l2DeviceInfo meta;
	meta.path = "/dev/video1";
	meta.driver = "uvcvideo";
	meta.card = "HD USB Camera";
	auto s = formatV4l2Inventory({cam, meta});
	EXPECT_TRUE(s.missing.empty());
	EXPECT_TRUE(has(s.lines, "/dev/video0 uvcvideo \"HD USB Camera\" usb-0000:01:00.0-1.3: capture"));
	EXPECT_TRUE(has(s.lines, "  MJPG 1920x1080 30 15 fps"));
	EXPECT_TRUE(has(s.lines, "  YUYV 640x480 rate not listed"));
	EXPECT_TRUE(has(s.lines, "  control \"Gain\" 0..255 default 32 now 40"));
	EXPECT_TRUE(has(s.lines, "/dev/video1 uvcvideo \"HD USB Camera\" : not a capture node"));

	auto onlyMeta = formatV4l2Inventory({meta});
	ASSERT_EQ(onlyMeta.missing.size(), 1u);
	EXPECT_NE(onlyMeta.missing[0].find("no video capture node"), std::string::npos);
	EXPECT_EQ(formatV4l2Inventory({}).missing.size(), 1u);
}

TEST(Inventory, CamerasAndDisplays)
{
	LcCameraListing l;
	l.info = {"/base/soc/i2c0mux/i2c@1/imx219@10", "imx219"};
	l.stillFormats = {{0x20203852, {{3280, 2464}, {1640, 1232}}}};
	auto cams = formatLibcameraInventory(std::vector<LcCameraListing>{l});
	EXPECT_TRUE(cams.missing.empty());
	EXPECT_EQ(cams.lines[0], "0: imx219 /base/soc/i2c0mux/i2c@1/imx219@10");
	EXPECT_EQ(cams.lines[1], "  R8   3280x2464 1640x1232");
	EXPECT_EQ(formatLibcameraInventory(std::vector<LcCameraListing>{}).missing.size(), 1u);

	DrmCardInfo card;
	card.path = "/dev/dri/card1";
	card.driver = "vc4";
	DrmConnectorInfo hdmi{32, "HDMI-A-1", true, {{1920, 1080, 60, true, "1920x1080", 0}, {1280, 720, 50, false, "1280x720", 1}}, {91}};
	DrmConnectorInfo hdmi2{33, "HDMI-A-2", false, {}, {}};
	card.connectors = {hdmi, hdmi2};
	auto d = formatDrmInventory(std::vector<DrmCardInfo>{card});
	EXPECT_TRUE(d.missing.empty());
	EXPECT_EQ(d.lines[0], "/dev/dri/card1 (vc4)");
	EXPECT_EQ(d.lines[1], "  HDMI-A-1 connected 1920x1080@60.00* 1280x720@50.00");
	EXPECT_EQ(d.lines[2], "  HDMI-A-2 disconnected");
	card.connectors = {hdmi2};
	auto off = formatDrmInventory(std::vector<DrmCardInfo>{card});
	ASSERT_EQ(off.missing.size(), 1u);
	EXPECT_NE(off.missing[0].find("no display connected"), std::string::npos);
}

/* A Raspberry Pi: card0 is v3d (render only, no connector), card1 vc4 with the HDMI ports. */
TEST(Inventory, DisplayCardIsOneWithAConnectedDisplay)
{
	DrmCardInfo v3d{"/dev/dri/card0", "v3d", {}, ""};
	DrmCardInfo vc4{"/dev/dri/card1", "vc4", {}, ""};
	vc4.connectors.push_back({32, "HDMI-A-1", false, {}, {}});
	vc4.connectors.push_back({33, "HDMI-A-2", true, {{1920, 1080, 60, true, "1920x1080", 0}}, {91}});
	auto s = formatDrmInventory(std::vector<DrmCardInfo>{v3d, vc4});
	EXPECT_TRUE(s.missing.empty());
	EXPECT_EQ(s.preferred, "drm:/dev/dri/card1");
	vc4.connectors[1].connected = false;
	auto none = formatDrmInventory(std::vector<DrmCardInfo>{v3d, vc4});
	EXPECT_EQ(none.preferred, "");
	EXPECT_FALSE(none.missing.empty());
}
