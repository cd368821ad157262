/*
 * The real libcamera 0.0.3 (its UVC pipeline handler), libcamera_session.cpp (loaded as the
 * librelicscan_libcamera.so module, as the program loads it) and libcamera_camera.cpp, unchanged,
 * over a fake USB camera at the process's boundary (fake_uvc_uapi.h): udev's enumerator, the
 * media controller, the V4L2 node through libcamera's raw syscalls, sysfs. Real time: frames at
 * 30 fps.
 */
#include <cerrno>
#include <optional>
#include <string>

#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include "fake_uvc_uapi.h"
#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/factory.h"
#include "relicscan/drivers/libcamera/libcamera_camera.h"
#include "relicscan/drivers/libcamera/libcamera_session.h"

using namespace relicscan::drivers;
using relicscan::drivers::test::FakeUvcUapi;

namespace {

constexpr uint32_t kYuyv = 0x56595559; // 'YUYV', libcamera's formats::YUYV (a DRM fourcc)

class LibcameraUvc : public ::testing::Test
{
protected:
	void SetUp() override { fake().reset(); }
	void TearDown() override
	{
		EXPECT_EQ(fake().unknownIoctls(), std::vector<std::string>{});
		fake().reset();
	}
	static FakeUvcUapi &fake() { return FakeUvcUapi::instance(); }

	std::unique_ptr<Camera> openCamera(const CameraFormat &format)
	{
		CameraConfig c;
		c.device = "libcamera:0";
		c.format = format;
		auto made = createCamera(c);
		EXPECT_TRUE(made) << made.message();
		if (!made)
			return nullptr;
		auto camera = std::move(made.value());
		EXPECT_EQ(camera->open(format), 0) << camera->lastError();
		return camera;
	}
};

CameraFormat vga()
{
	return {640, 480, PixelFormat::Grey8, 30.0};
}

/* The fake's frame k, as grey: YUYV's luma. */
size_t wrongPixels(const Frame &f, uint64_t k)
{
	size_t wrong = 0;
	for (uint32_t y = 0; y < f.height; ++y)
		for (uint32_t x = 0; x < f.width; ++x)
			wrong += f.data[size_t(y) * f.width + x] != uint8_t((x + y + k) & 0xff);
	return wrong;
}

/* The fake's frame a grabbed frame is: the one whose readout began exposureNs after the frame's
 * exposure start (V4L2 timestamps are in microseconds). */
std::optional<FakeUvcUapi::Frame> fakeFrame(const Frame &f, int64_t exposureNs)
{
	for (const auto &x : FakeUvcUapi::instance().frames())
		if (x.timestampNs / 1000 * 1000 - exposureNs == f.timestampNs)
			return x;
	return std::nullopt;
}

} // namespace

TEST_F(LibcameraUvc, ListsTheCameraWithItsIdAndFormats)
{
	auto cameras = listLibcameraCameras();
	ASSERT_TRUE(cameras) << cameras.message();
	ASSERT_EQ(cameras->size(), 1u);
	const auto &c = cameras->front();
	/* The UVC pipeline's id: the controller's firmware node, the USB port path, vendor:product. */
	EXPECT_EQ(c.info.id, "\\_SB_.PCI0.XHC_-2:1.0-046d:082d");
	EXPECT_EQ(c.info.model, "HD Pro Webcam C920");
	EXPECT_EQ(c.error, "");
	ASSERT_EQ(c.stillFormats.size(), 1u);
	EXPECT_EQ(c.stillFormats[0].fourcc, kYuyv);
	auto sizes = c.stillFormats[0].sizes;
	std::sort(sizes.begin(), sizes.end());
	EXPECT_EQ(sizes, (std::vector<std::pair<uint32_t, uint32_t>>{{320, 240}, {640, 480}}));
}

TEST_F(LibcameraUvc, GrabsAFreshFrameWithItsPixelsAndExposureStart)
{
	auto camera = openCamera(vga());
	ASSERT_TRUE(camera);
	ASSERT_EQ(camera->start(), 0) << camera->lastError();
	EXPECT_TRUE(fake().streaming());
	const int64_t notBefore = monotonicNowNs() + 50'000'000;
	Frame f;
	ASSERT_EQ(camera->grab(notBefore, 2 * kNsPerS, f), 0) << camera->lastError();
	EXPECT_EQ(f.width, 640u);
	EXPECT_EQ(f.height, 480u);
	/* UVC gives no ExposureTime metadata: with auto exposure the exposure began at most a frame
	 * (33,333 us at 30 fps) before the readout's first packet (the V4L2 timestamp, in us). */
	const auto truth = fakeFrame(f, 33'333'000);
	ASSERT_TRUE(truth) << "no fake frame read out 33.333 ms after " << f.timestampNs;
	EXPECT_EQ(f.sequence, truth->sequence);
	EXPECT_EQ(wrongPixels(f, truth->k), 0u);
	EXPECT_GE(f.timestampNs, notBefore);
	EXPECT_GT(dynamic_cast<LibcameraCamera &>(*camera).staleDropped(), 0u); // exposed before notBefore
	EXPECT_EQ(camera->stop(), 0);
	EXPECT_FALSE(fake().streaming());
	camera->close();
	camera.reset(); // the last user: the camera manager stops, libcamera closes the nodes
	EXPECT_EQ(fake().openFds(), 0);
}

TEST_F(LibcameraUvc, AManualExposureReachesTheV4l2Controls)
{
	auto camera = openCamera(vga());
	ASSERT_TRUE(camera);
	CameraControls controls;
	controls.exposureUs = 20000;
	controls.analogueGain = 2.0;
	ASSERT_EQ(camera->setControls(controls), 0) << camera->lastError();
	ASSERT_EQ(camera->start(), 0) << camera->lastError();
	Frame f;
	ASSERT_EQ(camera->grab(monotonicNowNs(), 2 * kNsPerS, f), 0) << camera->lastError();
	const auto v = fake().controlValues();
	EXPECT_EQ(v.at(V4L2_CID_EXPOSURE_AUTO), V4L2_EXPOSURE_MANUAL);
	EXPECT_EQ(v.at(V4L2_CID_EXPOSURE_ABSOLUTE), 200); // uvcvideo's 100 us units
	/* libcamera's UVC gain scale: 1.0 at the control's default (0), 4.0 at its maximum (255). */
	EXPECT_EQ(v.at(V4L2_CID_GAIN), 85);
	const auto truth = fakeFrame(f, 20'000'000); // the exposure began 20 ms before the readout
	ASSERT_TRUE(truth) << "no fake frame read out 20 ms after " << f.timestampNs;
	EXPECT_EQ(wrongPixels(f, truth->k), 0u);
	camera->close();
}

TEST_F(LibcameraUvc, FramesWithErrorsAreQueuedAgain)
{
	fake().errorFrames = 3;
	auto camera = openCamera(vga());
	ASSERT_TRUE(camera);
	ASSERT_EQ(camera->start(), 0) << camera->lastError();
	Frame f;
	ASSERT_EQ(camera->grab(monotonicNowNs(), 2 * kNsPerS, f), 0) << camera->lastError();
	auto *lc = dynamic_cast<LibcameraCamera *>(camera.get());
	ASSERT_NE(lc, nullptr);
	EXPECT_EQ(lc->failedRequeued(), 3u);
	const auto truth = fakeFrame(f, 33'333'000);
	ASSERT_TRUE(truth);
	size_t errors = 0;
	for (const auto &x : fake().frames())
		errors += x.error && x.k < truth->k;
	EXPECT_EQ(errors, 3u); // the three before it, each requeued
	EXPECT_EQ(wrongPixels(f, truth->k), 0u);
	/* Four buffers keep cycling: ten more frames come. */
	for (int i = 0; i < 10; ++i)
		ASSERT_EQ(camera->grab(monotonicNowNs(), 2 * kNsPerS, f), 0) << i << ": " << camera->lastError();
	camera->close();
	camera.reset(); // the last user: the camera manager stops, libcamera closes the nodes
	EXPECT_EQ(fake().openFds(), 0);
}

TEST_F(LibcameraUvc, StopCancelsTheQueuedRequestsAndAStartAgainStreams)
{
	auto camera = openCamera(vga());
	ASSERT_TRUE(camera);
	Frame f;
	for (int round = 0; round < 3; ++round) {
		ASSERT_EQ(camera->start(), 0) << round << ": " << camera->lastError();
		const int64_t notBefore = monotonicNowNs();
		ASSERT_EQ(camera->grab(notBefore, 2 * kNsPerS, f), 0) << round << ": " << camera->lastError();
		EXPECT_GE(f.timestampNs, notBefore);
		const auto truth = fakeFrame(f, 33'333'000);
		ASSERT_TRUE(truth) << round;
		EXPECT_EQ(wrongPixels(f, truth->k), 0u) << round; // this round's frame, not an old buffer's
		EXPECT_EQ(f.sequence, truth->sequence) << round;
		ASSERT_EQ(camera->stop(), 0) << camera->lastError(); // four requests queued, cancelled
		EXPECT_FALSE(fake().streaming());
	}
	camera->close();
	camera.reset();
	EXPECT_EQ(fake().openFds(), 0);
}

TEST_F(LibcameraUvc, ControlsTheCameraLacksAreRefused)
{
	auto camera = openCamera(vga());
	ASSERT_TRUE(camera);
	CameraControls wb;
	wb.whiteBalanceK = 5000;
	EXPECT_EQ(camera->setControls(wb), -ENOTSUP);
	EXPECT_NE(camera->lastError().find("no ColourGains control: no manual white balance"), std::string::npos)
		<< camera->lastError();
	EXPECT_NE(camera->lastError().find("v4l2:/dev/videoN"), std::string::npos) << camera->lastError();

	/* The rate is not pinned on UVC (no FrameDurationLimits): an exposure longer than a frame
	 * at 30 fps is the camera's business, and its frames come. */
	CameraControls longer;
	longer.exposureUs = 50000;
	ASSERT_EQ(camera->setControls(longer), 0) << camera->lastError();
	ASSERT_EQ(camera->start(), 0) << camera->lastError();
	Frame f;
	ASSERT_EQ(camera->grab(monotonicNowNs(), 2 * kNsPerS, f), 0) << camera->lastError();
	EXPECT_TRUE(fakeFrame(f, 50'000'000)); // its exposure began 50 ms before the readout
	EXPECT_EQ(fake().controlValues().at(V4L2_CID_EXPOSURE_ABSOLUTE), 500);
	camera->close();
}

/* The config's [camera] controls reach the camera through the factory with no setControls() call
 * (before, the backends were built from bufferCount alone and every scan ran on auto exposure):
 * open() applies them, the fake's V4L2 node has them, and readControls() says so. A control the
 * camera lacks (white balance on UVC through libcamera) fails open() with one line naming it. */
TEST_F(LibcameraUvc, TheConfigsControlsReachTheCameraAtOpen)
{
	CameraConfig c;
	c.device = "libcamera:0";
	c.format = vga();
	c.controls.exposureUs = 20000;
	c.controls.analogueGain = 2.0;
	auto made = createCamera(c);
	ASSERT_TRUE(made) << made.message();
	auto &camera = *made.value();
	ASSERT_EQ(camera.open(vga()), 0) << camera.lastError();
	ASSERT_EQ(camera.start(), 0) << camera.lastError();
	Frame f;
	ASSERT_EQ(camera.grab(monotonicNowNs(), 2 * kNsPerS, f), 0) << camera.lastError();
	const auto v = fake().controlValues();
	EXPECT_EQ(v.at(V4L2_CID_EXPOSURE_AUTO), V4L2_EXPOSURE_MANUAL);
	EXPECT_EQ(v.at(V4L2_CID_EXPOSURE_ABSOLUTE), 200);
	EXPECT_EQ(v.at(V4L2_CID_GAIN), 85);
	EXPECT_TRUE(fakeFrame(f, 20'000'000)); // exposed 20 ms before its readout: the manual exposure
	const CameraControls back = camera.readControls();
	EXPECT_EQ(back.exposureUs.value_or(0), 20000.0);
	EXPECT_EQ(back.analogueGain.value_or(0), 2.0);
	EXPECT_EQ(describeControls(back), "exposure 20000 us, gain 2.00");
	camera.close();

	c.controls.whiteBalanceK = 5000;
	auto lacking = createCamera(c);
	ASSERT_TRUE(lacking) << lacking.message();
	EXPECT_EQ(lacking.value()->open(vga()), -ENOTSUP);
	const std::string why = lacking.value()->lastError();
	EXPECT_NE(why.find("no ColourGains control"), std::string::npos) << why;
	EXPECT_NE(why.find("[camera] controls of the config"), std::string::npos) << why;
	EXPECT_EQ(why.find('\n'), std::string::npos) << why;
	EXPECT_FALSE(lacking.value()->isOpen());
}
