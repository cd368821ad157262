#include <cerrno>
#include <deque>

#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/libcamera/libcamera_camera.h"

using namespace relicscan::drivers;

namespace {

constexpr uint32_t fourcc(char a, char b, char c, char d)
{
	return uint32_t(uint8_t(a)) | (uint32_t(uint8_t(b)) << 8) | (uint32_t(uint8_t(c)) << 16) |
	       (uint32_t(uint8_t(d)) << 24);
}

constexpr uint32_t kR8 = fourcc('R', '8', ' ', ' ');
constexpr uint32_t kYuv420 = fourcc('Y', 'U', '1', '2');
constexpr uint32_t kBgr888 = fourcc('B', 'G', '2', '4');
constexpr uint32_t kSrggb10 = fourcc('p', 'R', 'A', 'A');

struct Script {
	std::vector<LcCameraInfo> cameras = {{"/base/soc/i2c0mux/i2c@1/imx219@10", "imx219"},
					     {"\\_SB_.PCI0.XHC_.RHUB.HS01-1:1.0-0c45:6366", "USB Camera"}};
	std::vector<LcStreamOption> options = {{kSrggb10, {{3280, 2464}}},
					       {kYuv420, {{1640, 1232}}},
					       {kBgr888, {{1640, 1232}, {820, 616}}},
					       {kR8, {{1640, 1232}}}};
	int acquireError = 0;
	uint32_t adjustFourcc = 0; // the pipeline changes the format
	unsigned grantBuffers = 4;
	std::deque<LcCompletion> completions;
	bool disconnected = false;
	int64_t now = 50 * kNsPerS;

	std::string acquired;
	LcStreamConfig configured;
	std::vector<std::pair<unsigned, LcControls>> queued;
	LcControls started;
	int stops = 0;
	int releases = 0;
	std::vector<uint8_t> image;
};

class FakeLc : public LcBackend
{
public:
	explicit FakeLc(std::shared_ptr<Script> s) : s_(std::move(s)) {}
	int startManager() override { return 0; }
	std::vector<LcCameraInfo> cameras() override { return s_->cameras; }
	int acquire(const std::string &id) override
	{
		s_->acquired = id;
		return s_->acquireError ? -s_->acquireError : 0;
	}
	int streamOptions(std::vector<LcStreamOption> &o) override
	{
		o = s_->options;
		return 0;
	}
	int configure(LcStreamConfig &c) override
	{
		if (s_->adjustFourcc)
			c.fourcc = s_->adjustFourcc;
		c.stride = c.width * (c.fourcc == kBgr888 ? 3 : 1) + 32;
		c.frameSize = c.stride * c.height;
		c.bufferCount = s_->grantBuffers;
		s_->configured = c;
		return 0;
	}
	int start(const LcControls &c) override
	{
		s_->started = c;
		return 0;
	}
	int queue(unsigned b, const LcControls &c) override
	{
		if (s_->disconnected)
			return -ENODEV;
		s_->queued.push_back({b, c});
		return 0;
	}
	int waitCompletion(int timeoutMs, LcCompletion &c) override
	{
		if (s_->disconnected)
			return -ENODEV;
		if (s_->completions.empty()) {
			s_->now += int64_t(timeoutMs) * kNsPerMs;
			return -ETIMEDOUT;
		}
		c = s_->completions.front();
		s_->completions.pop_front();
		c.data = s_->image.data();
		c.bytesused = s_->image.size();
		s_->now += kNsPerMs;
		return 0;
	}
	int stop() override
	{
		++s_->stops;
		return 0;
	}
	void release() override { ++s_->releases; }
	int64_t nowNs() override { return s_->now; }

private:
	std::shared_ptr<Script> s_;
};

std::unique_ptr<LibcameraCamera> make(std::shared_ptr<Script> s, const std::string &target = "0")
{
	return std::make_unique<LibcameraCamera>(target, 4, std::make_unique<FakeLc>(s));
}

LcCompletion done(unsigned buffer, uint32_t seq, std::optional<int64_t> ts, std::optional<int32_t> exposure = {})
{
	LcCompletion c;
	c.buffer = buffer;
	c.sequence = seq;
	c.sensorTimestampNs = ts;
	c.exposureUs = exposure;
	return c;
}

} // namespace

TEST(LibcameraSelect, IndexOrId)
{
	Script s;
	EXPECT_EQ(selectLibcameraCamera(s.cameras, "0")->model, "imx219");
	EXPECT_EQ(selectLibcameraCamera(s.cameras, "")->model, "imx219");
	EXPECT_EQ(selectLibcameraCamera(s.cameras, "1")->model, "USB Camera");
	EXPECT_EQ(selectLibcameraCamera(s.cameras, s.cameras[1].id)->model, "USB Camera");
	auto none = selectLibcameraCamera(s.cameras, "2");
	EXPECT_EQ(none.error(), -ENODEV);
	EXPECT_NE(none.message().find("1: \\_SB_"), std::string::npos) << none.message();
	EXPECT_EQ(selectLibcameraCamera(s.cameras, "imx477").error(), -ENODEV);
	EXPECT_EQ(selectLibcameraCamera({}, "0").error(), -ENODEV);
}

TEST(LibcameraFormat, FourccMapping)
{
	EXPECT_EQ(lcToV4l2Fourcc(kR8), uint32_t(V4L2_PIX_FMT_GREY));
	EXPECT_EQ(lcToV4l2Fourcc(kBgr888), uint32_t(V4L2_PIX_FMT_RGB24)); // R, G, B bytes
	EXPECT_EQ(lcToV4l2Fourcc(fourcc('R', 'G', '2', '4')), uint32_t(V4L2_PIX_FMT_BGR24));
	EXPECT_EQ(lcToV4l2Fourcc(kSrggb10), 0u);
}

TEST(LibcameraCamera, ConfiguresTheStillStream)
{
	auto s = std::make_shared<Script>();
	auto cam = make(s);
	ASSERT_EQ(cam->open({1640, 1232, PixelFormat::Grey8, 10}), 0) << cam->lastError();
	EXPECT_EQ(s->acquired, s->cameras[0].id);
	EXPECT_EQ(s->configured.fourcc, kR8); // grey from R8 rather than colour formats
	EXPECT_EQ(s->configured.width, 1640u);
	EXPECT_EQ(cam->stream().stride, 1640u + 32);

	auto s2 = std::make_shared<Script>();
	auto colour = make(s2, "1");
	ASSERT_EQ(colour->open({800, 600, PixelFormat::Rgb8, 10}), 0);
	EXPECT_EQ(s2->configured.fourcc, kBgr888);
	EXPECT_EQ(s2->configured.width, 820u); // the smallest that covers 800x600
	EXPECT_EQ(colour->format().height, 616u);
}

TEST(LibcameraCamera, OpenFailures)
{
	auto busy = std::make_shared<Script>();
	busy->acquireError = EBUSY;
	auto a = make(busy);
	EXPECT_EQ(a->open({}), -EBUSY);
	EXPECT_NE(a->lastError().find("another program"), std::string::npos);

	auto adjusted = std::make_shared<Script>();
	adjusted->adjustFourcc = kSrggb10;
	auto b = make(adjusted);
	EXPECT_EQ(b->open({1640, 1232, PixelFormat::Grey8, 10}), -ENOTSUP);
	EXPECT_EQ(adjusted->releases, 1);

	auto few = std::make_shared<Script>();
	few->grantBuffers = 2;
	auto c = make(few);
	EXPECT_EQ(c->open({1640, 1232, PixelFormat::Grey8, 10}), -ENOMEM);

	auto bayerOnly = std::make_shared<Script>();
	bayerOnly->options = {{kSrggb10, {{3280, 2464}}}};
	auto d = make(bayerOnly);
	EXPECT_EQ(d->open({}), -ENOTSUP);
}

TEST(LibcameraCamera, RequestLoopAndControls)
{
	auto s = std::make_shared<Script>();
	auto cam = make(s);
	ASSERT_EQ(cam->open({1640, 1232, PixelFormat::Grey8, 10}), 0);
	s->image.assign(size_t(1640 + 32) * 1232, 0);
	s->image[0] = 77;
	s->image[1640 + 32] = 88; // first pixel of row 1: the stride is honoured
	CameraControls ctl;
	ctl.exposureUs = 12000;
	ctl.analogueGain = 4.0;
	ASSERT_EQ(cam->setControls(ctl), 0);
	ASSERT_EQ(cam->start(), 0);
	EXPECT_EQ(s->started.exposureUs, std::optional<int32_t>(12000));
	EXPECT_EQ(s->started.aeEnable, std::optional<bool>(false));
	EXPECT_EQ(s->started.frameDurationUs, std::optional<int64_t>(100000));
	ASSERT_EQ(s->queued.size(), 4u);
	for (unsigned i = 0; i < 4; ++i)
		EXPECT_EQ(s->queued[i].first, i);

	s->completions.push_back(done(2, 40, s->now + 13 * kNsPerMs, 12000)); // exposed from now + 1 ms
	Frame f;
	ASSERT_EQ(cam->grab(s->now, kNsPerS, f), 0) << cam->lastError();
	EXPECT_EQ(f.sequence, 40u);
	EXPECT_EQ(f.data[0], 77);
	EXPECT_EQ(f.data[1640], 88);
	ASSERT_EQ(s->queued.size(), 5u);
	EXPECT_EQ(s->queued.back().first, 2u); // requeued
	EXPECT_EQ(s->queued.back().second.analogueGain, std::optional<float>(4.0f));
}

TEST(LibcameraCamera, StaleByTimestampAndByOldExposure)
{
	auto s = std::make_shared<Script>();
	auto cam = make(s);
	ASSERT_EQ(cam->open({1640, 1232, PixelFormat::Grey8, 10}), 0);
	s->image.assign(size_t(1640 + 32) * 1232, 5);
	ASSERT_EQ(cam->start(), 0);
	CameraControls ctl;
	ctl.exposureUs = 20000;
	ASSERT_EQ(cam->setControls(ctl), 0); // the queued requests still carry auto exposure
	const int64_t shown = s->now;
	s->completions.push_back(done(0, 1, shown - 5 * kNsPerMs, 20000)); // exposed before the flip
	s->completions.push_back(done(1, 2, shown + 5 * kNsPerMs, 8000));  // after, but old settings
	s->completions.push_back(done(2, 3, shown + 25 * kNsPerMs, 19800)); // within 5 %
	Frame f;
	ASSERT_EQ(cam->grab(shown, kNsPerS, f), 0);
	EXPECT_EQ(f.sequence, 3u);
	EXPECT_EQ(f.timestampNs, shown + 25 * kNsPerMs - 19800 * kNsPerUs); // start of frame less the exposure
	EXPECT_EQ(cam->staleDropped(), 2u);
	/* stale ones went back with the new exposure */
	EXPECT_EQ(s->queued[4].first, 0u);
	EXPECT_EQ(s->queued[4].second.exposureUs, std::optional<int32_t>(20000));
}

TEST(LibcameraCamera, ImplausibleTimestampFallsBackEarly)
{
	auto s = std::make_shared<Script>();
	auto cam = make(s);
	ASSERT_EQ(cam->open({1640, 1232, PixelFormat::Grey8, 10}), 0);
	s->image.assign(size_t(1640 + 32) * 1232, 5);
	ASSERT_EQ(cam->start(), 0);
	const int64_t shown = s->now;
	/* CLOCK_BOOTTIME after a suspend: an hour off; and one without a timestamp at all */
	s->completions.push_back(done(0, 1, shown + 3600 * kNsPerS));
	s->completions.push_back(done(1, 2, std::nullopt));
	Frame f;
	/* both count back a 100 ms frame from their arrival: arrival = shown + 1 ms, so stale */
	EXPECT_EQ(cam->grab(shown, 500 * kNsPerMs, f), -ETIMEDOUT);
	EXPECT_EQ(cam->staleDropped(), 2u);
	/* with the flip long enough ago, the estimate passes */
	s->completions.push_back(done(2, 3, std::nullopt));
	ASSERT_EQ(cam->grab(s->now - 200 * kNsPerMs, kNsPerS, f), 0);
	EXPECT_EQ(f.sequence, 3u);
}

TEST(LibcameraCamera, DisconnectIsAClearError)
{
	auto s = std::make_shared<Script>();
	auto cam = make(s);
	ASSERT_EQ(cam->open({1640, 1232, PixelFormat::Grey8, 10}), 0);
	ASSERT_EQ(cam->start(), 0);
	s->disconnected = true;
	Frame f;
	EXPECT_EQ(cam->grab(0, kNsPerS, f), -ENODEV);
	EXPECT_NE(cam->lastError().find("disconnected"), std::string::npos);
	cam->close();
	EXPECT_EQ(s->stops, 1);
	EXPECT_EQ(s->releases, 1);
}

/* SensorTimestamp is the start of frame: the end of the first row's exposure. A frame stamped
 * 10 ms after the flip with 20 ms of exposure began 10 ms before it: stale. */
TEST(LibcameraCamera, SensorTimestampLessTheExposure)
{
	auto s = std::make_shared<Script>();
	auto cam = make(s);
	ASSERT_EQ(cam->open({1640, 1232, PixelFormat::Grey8, 10}), 0);
	s->image.assign(size_t(1640 + 32) * 1232, 5);
	CameraControls ctl;
	ctl.exposureUs = 20000;
	ASSERT_EQ(cam->setControls(ctl), 0);
	ASSERT_EQ(cam->start(), 0);
	const int64_t shown = s->now;
	s->completions.push_back(done(0, 1, shown + 10 * kNsPerMs, 20000));
	s->completions.push_back(done(1, 2, shown + 110 * kNsPerMs, 20000));
	Frame f;
	ASSERT_EQ(cam->grab(shown, kNsPerS, f), 0);
	EXPECT_EQ(f.sequence, 2u);
	EXPECT_EQ(f.timestampNs, shown + 90 * kNsPerMs);
	EXPECT_EQ(cam->staleDropped(), 1u);
}

TEST(LibcameraCamera, FailedAndCancelledRequestsAreQueuedAgain)
{
	auto s = std::make_shared<Script>();
	auto cam = make(s);
	ASSERT_EQ(cam->open({1640, 1232, PixelFormat::Grey8, 10}), 0);
	s->image.assign(size_t(1640 + 32) * 1232, 5);
	ASSERT_EQ(cam->start(), 0);
	ASSERT_EQ(s->queued.size(), 4u);
	const int64_t t = s->now;
	for (unsigned b = 0; b < 4; ++b) { // every request fails once: a bad cable, a dropped frame
		LcCompletion c = done(b, b, t + 50 * kNsPerMs);
		c.cancelled = true;
		c.error = b % 2 == 0;
		s->completions.push_back(c);
	}
	s->completions.push_back(done(0, 9, t + 150 * kNsPerMs));
	Frame f;
	ASSERT_EQ(cam->grab(t, kNsPerS, f), 0) << cam->lastError();
	EXPECT_EQ(f.sequence, 9u);
	EXPECT_EQ(cam->failedRequeued(), 4u);
	/* each failed buffer went back to the camera (4 at start + 4 requeued + the frame's) */
	ASSERT_EQ(s->queued.size(), 9u);
	for (unsigned b = 0; b < 4; ++b)
		EXPECT_EQ(s->queued[4 + b].first, b);
}

TEST(LibcameraCamera, ManualWhiteBalanceIsColourGains)
{
	const auto d65 = colourGainsForKelvin(6500);
	EXPECT_NEAR(d65.first, 1.0, 0.03); // daylight is near sRGB's white
	EXPECT_NEAR(d65.second, 1.0, 0.03);
	const auto tungsten = colourGainsForKelvin(3000);
	EXPECT_LT(tungsten.first, 0.8); // warm light: less red gain, more blue
	EXPECT_GT(tungsten.second, 1.4);

	auto s = std::make_shared<Script>();
	auto cam = make(s);
	ASSERT_EQ(cam->open({1640, 1232, PixelFormat::Rgb8, 10}), 0);
	CameraControls ctl;
	ctl.whiteBalanceK = 3000;
	ASSERT_EQ(cam->setControls(ctl), 0);
	ASSERT_EQ(cam->start(), 0);
	EXPECT_EQ(s->started.awbEnable, std::optional<bool>(false));
	ASSERT_TRUE(s->started.colourGains.has_value());
	EXPECT_NEAR(s->started.colourGains->first, tungsten.first, 1e-6);
	EXPECT_NEAR(s->started.colourGains->second, tungsten.second, 1e-6);
	CameraControls gains;
	gains.colourGains = std::make_pair(1.5, 2.25);
	ASSERT_EQ(cam->setControls(gains), 0);
	s->completions.push_back(done(1, 1, s->now + 200 * kNsPerMs));
	s->image.assign(size_t(1640 * 3 + 32) * 1232, 5);
	Frame f;
	ASSERT_EQ(cam->grab(0, kNsPerS, f), 0) << cam->lastError();
	ASSERT_TRUE(s->queued.back().second.colourGains.has_value());
	EXPECT_FLOAT_EQ(s->queued.back().second.colourGains->second, 2.25f);
}

TEST(LibcameraCamera, RefusesAnExposureLongerThanTheFrame)
{
	auto s = std::make_shared<Script>();
	auto cam = make(s);
	ASSERT_EQ(cam->open({1640, 1232, PixelFormat::Grey8, 10}), 0); // FrameDurationLimits {100 ms, 100 ms}
	CameraControls ctl;
	ctl.exposureUs = 150000;
	EXPECT_EQ(cam->setControls(ctl), -EINVAL);
	EXPECT_NE(cam->lastError().find("longer than the frame duration"), std::string::npos) << cam->lastError();
	ctl.exposureUs = 90000;
	EXPECT_EQ(cam->setControls(ctl), 0);
}
