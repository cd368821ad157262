#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <memory>
#include <thread>

#include <gtest/gtest.h>

#include "fake_v4l2_device.h"
#include "jpeg_test_util.h"
#include "relicscan/drivers/v4l2/mjpeg_decoder.h"
#include "relicscan/drivers/v4l2/pixel_convert.h"
#include "relicscan/drivers/v4l2/v4l2_camera.h"
#include "relicscan/drivers/v4l2/v4l2_format.h"
#include "relicscan/drivers/v4l2/v4l2_probe.h"
#include "relicscan/drivers/projector_latency.h"

using namespace relicscan::drivers;
using namespace relicscan::drivers::test;

namespace {

constexpr int64_t ms = kNsPerMs;

class SharedIo : public V4l2Io
{
public:
	explicit SharedIo(std::shared_ptr<FakeV4l2Device> d) : d_(std::move(d)) {}
	int open(const std::string &p) override { return d_->open(p); }
	void close(int fd) override { d_->close(fd); }
	int ioctl(int fd, unsigned long r, void *a) override { return d_->ioctl(fd, r, a); }
	int mmap(int fd, size_t l, int64_t o, void *&a) override { return d_->mmap(fd, l, o, a); }
	void munmap(void *a, size_t l) override { d_->munmap(a, l); }
	int poll(int fd, short e, int t, short &r) override { return d_->poll(fd, e, t, r); }
	int64_t nowNs() override { return d_->nowNs(); }
	std::vector<std::string> listDevices() override { return d_->listDevices(); }

private:
	std::shared_ptr<FakeV4l2Device> d_;
};

std::shared_ptr<FakeV4l2Device> webcam()
{
	auto d = std::make_shared<FakeV4l2Device>();
	d->formats = {{V4L2_PIX_FMT_MJPEG, {{1280, 960}, {640, 480}}, {30, 15}},
		      {V4L2_PIX_FMT_YUYV, {{1280, 960}, {640, 480}}, {15, 7.5}}};
	d->addControl(V4L2_CID_EXPOSURE_AUTO, "Auto Exposure", 0, 3, 1, 3, V4L2_CTRL_TYPE_MENU);
	d->addControl(V4L2_CID_EXPOSURE_ABSOLUTE, "Exposure Time, Absolute", 3, 2047, 1, 250);
	d->addControl(V4L2_CID_GAIN, "Gain", 0, 255, 1, 32);
	d->addControl(V4L2_CID_AUTO_WHITE_BALANCE, "White Balance, Auto", 0, 1, 1, 1,
		      V4L2_CTRL_TYPE_BOOLEAN);
	d->addControl(V4L2_CID_WHITE_BALANCE_TEMPERATURE, "White Balance Temperature", 2800, 6500, 10, 4600);
	return d;
}

/* A YUYV image whose Y is x + y (mod 256) and U = V = 128 (grey). */
std::vector<uint8_t> yuyvRamp(uint32_t w, uint32_t h, uint32_t bpl, uint8_t mark)
{
	std::vector<uint8_t> d(size_t(bpl) * h, 0);
	for (uint32_t y = 0; y < h; ++y)
		for (uint32_t x = 0; x < w; ++x) {
			d[y * bpl + 2 * x] = uint8_t(x + y);
			d[y * bpl + 2 * x + 1] = 128;
		}
	d[0] = mark;
	return d;
}

struct Cam {
	std::shared_ptr<FakeV4l2Device> dev;
	std::unique_ptr<V4l2Camera> cam;

	explicit Cam(std::shared_ptr<FakeV4l2Device> d, unsigned buffers = 4) : dev(std::move(d))
	{
		cam = std::make_unique<V4l2Camera>("/dev/video0", buffers, std::make_unique<SharedIo>(dev));
	}
	/* V4L2 timestamps have microseconds: times on the microsecond keep the arithmetic exact. */
	int64_t now() const { return dev->nowNs() / kNsPerUs * kNsPerUs; }
	void frame(int64_t ts, uint32_t seq)
	{
		FakeFrame f;
		f.timestampNs = ts;
		f.sequence = seq;
		f.data = yuyvRamp(dev->setFormat.width, dev->setFormat.height, dev->setFormat.bytesperline,
				  uint8_t(seq));
		dev->frames.push_back(std::move(f));
	}
};

/* The live camera at 64 x 48 grey, 100 fps, 3 ms of exposure, streaming. */
::testing::AssertionResult startLive(Cam &c)
{
	if (int e = c.cam->open({64, 48, PixelFormat::Grey8, 100}); e != 0)
		return ::testing::AssertionFailure() << "open: " << e;
	CameraControls ctl;
	ctl.exposureUs = 3000;
	if (int e = c.cam->setControls(ctl); e != 0)
		return ::testing::AssertionFailure() << "setControls: " << e;
	if (int e = c.cam->start(); e != 0)
		return ::testing::AssertionFailure() << "start: " << e;
	return ::testing::AssertionSuccess();
}

} // namespace

TEST(V4l2Format, PrefersTheSizeThenUncompressed)
{
	std::vector<V4l2SizeOption> o = {{V4L2_PIX_FMT_MJPEG, 1280, 960, {30, 15}},
					 {V4L2_PIX_FMT_YUYV, 1280, 960, {15, 7.5}},
					 {V4L2_PIX_FMT_GREY, 640, 480, {60}}};
	auto c = chooseV4l2Format(o, {1280, 960, PixelFormat::Grey8, 15});
	ASSERT_TRUE(c.ok());
	EXPECT_EQ(c->fourcc, uint32_t(V4L2_PIX_FMT_YUYV)); // not GREY at the wrong size
	EXPECT_EQ(c->width, 1280u);
	EXPECT_DOUBLE_EQ(c->fps, 15.0);

	/* too fast for YUYV here: the fastest it has */
	c = chooseV4l2Format(o, {1280, 960, PixelFormat::Rgb8, 25});
	ASSERT_TRUE(c.ok());
	EXPECT_EQ(c->fourcc, uint32_t(V4L2_PIX_FMT_YUYV));
	EXPECT_DOUBLE_EQ(c->fps, 15.0);

	/* colour cannot come from GREY: 640x480 is not even considered */
	c = chooseV4l2Format(o, {640, 480, PixelFormat::Rgb8, 30});
	ASSERT_TRUE(c.ok());
	EXPECT_EQ(c->width, 1280u);
	EXPECT_EQ(c->fourcc, uint32_t(V4L2_PIX_FMT_YUYV));
	c = chooseV4l2Format(o, {640, 480, PixelFormat::Grey8, 30});
	EXPECT_EQ(c->fourcc, uint32_t(V4L2_PIX_FMT_GREY));
	EXPECT_DOUBLE_EQ(c->fps, 60.0);
}

TEST(V4l2Format, SizeFallbacks)
{
	std::vector<V4l2SizeOption> o = {{V4L2_PIX_FMT_YUYV, 640, 480, {}},
					 {V4L2_PIX_FMT_YUYV, 1920, 1080, {}},
					 {V4L2_PIX_FMT_YUYV, 1600, 1200, {}}};
	/* the smallest that covers 1280x960 */
	auto c = chooseV4l2Format(o, {1280, 960, PixelFormat::Grey8, 15});
	EXPECT_EQ(c->width, 1600u);
	EXPECT_EQ(c->fps, 0.0); // no rates listed: leave the device's
	/* none covers: the largest */
	c = chooseV4l2Format(o, {4000, 3000, PixelFormat::Grey8, 15});
	EXPECT_EQ(c->width, 1920u);

	std::vector<V4l2SizeOption> odd = {{v4l2_fourcc('H', '2', '6', '4'), 1280, 720, {30}},
					   {V4L2_PIX_FMT_GREY, 640, 480, {30}}};
	auto none = chooseV4l2Format(odd, {1280, 720, PixelFormat::Rgb8, 30});
	ASSERT_FALSE(none.ok());
	EXPECT_EQ(none.error(), -ENOTSUP);
	EXPECT_NE(none.message().find("H264 GREY"), std::string::npos) << none.message();
}

TEST(V4l2Camera, NegotiatesFormatRateAndBuffers)
{
	Cam c(webcam());
	ASSERT_EQ(c.cam->open({1280, 960, PixelFormat::Grey8, 10}), 0) << c.cam->lastError();
	EXPECT_EQ(c.dev->setFormat.pixelformat, uint32_t(V4L2_PIX_FMT_YUYV));
	EXPECT_EQ(c.dev->setFormat.width, 1280u);
	EXPECT_EQ(c.dev->setInterval.numerator, 1000u);
	EXPECT_EQ(c.dev->setInterval.denominator, 15000u); // 15 fps: the slowest at least 10
	EXPECT_EQ(c.cam->format().width, 1280u);
	EXPECT_EQ(c.cam->format().format, PixelFormat::Grey8);
	EXPECT_NEAR(c.cam->format().fps, 15.0, 1e-9);
	EXPECT_EQ(c.cam->bufferCount(), 4u);
	EXPECT_EQ(c.dev->maps, 4);
	EXPECT_EQ(c.cam->cardName(), "Fake Cam");
	c.cam->close();
	EXPECT_EQ(c.dev->unmaps, 4);
	EXPECT_EQ(c.dev->bufferCount(), 0u); // REQBUFS 0
	EXPECT_EQ(c.dev->closes, 1);
}

TEST(V4l2Camera, DriverAdjustedSizeIsGranted)
{
	auto d = webcam();
	d->formats = {{V4L2_PIX_FMT_GREY, {{752, 480}}, {60}}};
	Cam c(d);
	ASSERT_EQ(c.cam->open({1280, 960, PixelFormat::Grey8, 30}), 0);
	EXPECT_EQ(c.cam->format().width, 752u);
	EXPECT_EQ(c.cam->format().height, 480u);
	EXPECT_NEAR(c.cam->format().fps, 60.0, 1e-9);
}

TEST(V4l2Camera, BuffersCycleAndAreRequeued)
{
	Cam c(webcam());
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	CameraControls ctl;
	ctl.exposureUs = 10'000;
	ASSERT_EQ(c.cam->setControls(ctl), 0);
	ASSERT_EQ(c.cam->start(), 0);
	EXPECT_EQ(c.dev->queuedCount(), 4u);
	const int64_t t0 = c.now();
	for (uint32_t i = 0; i < 10; ++i)
		c.frame(t0 + i * 66 * ms, i);
	for (uint32_t i = 0; i < 10; ++i) {
		Frame f;
		ASSERT_EQ(c.cam->grab(t0 - 10 * ms, kNsPerS, f), 0) << c.cam->lastError();
		EXPECT_EQ(f.sequence, i);
		EXPECT_EQ(f.data[0], uint8_t(i)); // the frame's own pixels, from its own buffer
		EXPECT_EQ(f.data[1], 1);          // Y of (1, 0)
		EXPECT_EQ(f.data[640 * 3 + 5], 8); // Y of (5, 3)
		EXPECT_EQ(f.timestampNs, t0 + int64_t(i) * 66 * ms - 10 * ms); // SOE less the exposure
		EXPECT_EQ(c.dev->queuedCount(), 4u); // given back before grab returns
	}
	std::vector<uint32_t> expected = {0, 1, 2, 3, 0, 1, 2, 3, 0, 1};
	EXPECT_EQ(c.dev->dequeued, expected);
	EXPECT_EQ(c.dev->qbufCount, 14);
	ASSERT_EQ(c.cam->stop(), 0);
	EXPECT_EQ(c.dev->streamOffs, 1);
}

TEST(V4l2Camera, StaleFramesDroppedByStartOfExposure)
{
	Cam c(webcam());
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	CameraControls ctl;
	ctl.exposureUs = 10'000;
	ASSERT_EQ(c.cam->setControls(ctl), 0);
	ASSERT_EQ(c.cam->start(), 0);
	const int64_t shown = c.now(); // the projector's flip
	/* SOE stamps: the end of the first row's exposure */
	c.frame(shown - 30 * ms + 10 * ms, 1);
	c.frame(shown - 1 + 10 * ms, 2);
	c.frame(shown + 5 * ms + 10 * ms, 3);
	Frame f;
	ASSERT_EQ(c.cam->grab(shown, kNsPerS, f), 0);
	EXPECT_EQ(f.sequence, 3u);
	EXPECT_EQ(c.cam->staleDropped(), 2u);
	EXPECT_EQ(c.dev->queuedCount(), 4u); // the stale ones went back too
}

TEST(V4l2Camera, EndOfFrameTimestampsCountBackTheFrame)
{
	auto d = webcam();
	d->tsSource = V4L2_BUF_FLAG_TSTAMP_SRC_EOF;
	Cam c(d);
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	CameraControls ctl;
	ctl.exposureUs = 10'000;
	ASSERT_EQ(c.cam->setControls(ctl), 0);
	ASSERT_EQ(c.cam->start(), 0);
	const int64_t interval = kNsPerS / 15;
	const int64_t shown = c.now();
	/* ended 50 ms after the flip: its exposure began before it */
	c.frame(shown + 50 * ms, 1);
	c.frame(shown + 50 * ms + interval + 10 * ms, 2);
	Frame f;
	ASSERT_EQ(c.cam->grab(shown, kNsPerS, f), 0);
	EXPECT_EQ(f.sequence, 2u);
	EXPECT_EQ(c.cam->staleDropped(), 1u);
	EXPECT_NEAR(double(f.timestampNs), double(shown + 50 * ms + 10 * ms - 10 * ms), 1000.0);
}

TEST(V4l2Camera, CorruptFramesDropped)
{
	Cam c(webcam());
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	ASSERT_EQ(c.cam->start(), 0);
	const int64_t t0 = c.now();
	c.frame(t0 + 1000, 1);
	c.dev->frames.back().error = true;
	c.frame(t0 + 2000, 2);
	c.dev->frames.back().bytesused = 1000; // short
	c.frame(t0 + 3000, 3);
	Frame f;
	ASSERT_EQ(c.cam->grab(0, kNsPerS, f), 0);
	EXPECT_EQ(f.sequence, 3u);
	EXPECT_EQ(c.cam->corruptDropped(), 2u);
}

TEST(V4l2Camera, DeviceGoneMidStream)
{
	Cam c(webcam());
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	ASSERT_EQ(c.cam->start(), 0);
	const int64_t t0 = c.now();
	c.frame(t0 + 1000, 1);
	FakeFrame gone;
	gone.dequeueErrno = ENODEV;
	c.dev->frames.push_back(gone);
	Frame f;
	ASSERT_EQ(c.cam->grab(0, kNsPerS, f), 0);
	EXPECT_EQ(c.cam->grab(0, kNsPerS, f), -ENODEV);
	EXPECT_NE(c.cam->lastError().find("device gone"), std::string::npos) << c.cam->lastError();
	EXPECT_EQ(c.cam->grab(0, kNsPerS, f), -ENODEV); // and stays so
	c.cam->close();
}

TEST(V4l2Camera, TimeoutWithoutFreshFrames)
{
	Cam c(webcam());
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	ASSERT_EQ(c.cam->start(), 0);
	const int64_t t0 = c.now();
	c.frame(t0 - 100 * ms, 1);
	Frame f;
	EXPECT_EQ(c.cam->grab(t0, 500 * ms, f), -ETIMEDOUT);
	EXPECT_EQ(c.cam->staleDropped(), 1u);
	EXPECT_NE(c.cam->lastError().find("1 stale"), std::string::npos) << c.cam->lastError();
}

TEST(V4l2Camera, Controls)
{
	Cam c(webcam());
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	CameraControls ctl;
	ctl.exposureUs = 8000;
	ctl.analogueGain = 2.0;
	ctl.whiteBalanceK = 9000; // beyond 6500: clamped
	ASSERT_EQ(c.cam->setControls(ctl), 0) << c.cam->lastError();
	EXPECT_EQ(c.dev->controls[V4L2_CID_EXPOSURE_AUTO].value, V4L2_EXPOSURE_MANUAL);
	EXPECT_EQ(c.dev->controls[V4L2_CID_EXPOSURE_ABSOLUTE].value, 80); // 100 us units
	EXPECT_EQ(c.dev->controls[V4L2_CID_GAIN].value, 64);               // twice the default
	EXPECT_EQ(c.dev->controls[V4L2_CID_AUTO_WHITE_BALANCE].value, 0);
	EXPECT_EQ(c.dev->controls[V4L2_CID_WHITE_BALANCE_TEMPERATURE].value, 6500);

	CameraControls ae;
	ae.autoExposure = true;
	ASSERT_EQ(c.cam->setControls(ae), 0);
	EXPECT_EQ(c.dev->controls[V4L2_CID_EXPOSURE_AUTO].value, V4L2_EXPOSURE_APERTURE_PRIORITY);

	c.dev->controls.erase(V4L2_CID_WHITE_BALANCE_TEMPERATURE);
	CameraControls wb;
	wb.whiteBalanceK = 5000;
	EXPECT_EQ(c.cam->setControls(wb), -ENOTSUP);
	EXPECT_NE(c.cam->lastError().find("white balance temperature"), std::string::npos);
}

TEST(V4l2Camera, RefusesWhatItCannotUse)
{
	auto meta = webcam();
	meta->capabilities = V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING;
	Cam m(meta);
	EXPECT_EQ(m.cam->open({}), -ENOTSUP);
	EXPECT_NE(m.cam->lastError().find("other /dev/video"), std::string::npos);
	EXPECT_EQ(meta->closes, 1);

	auto few = webcam();
	few->maxBuffers = 2;
	Cam f(few);
	EXPECT_EQ(f.cam->open({}), -ENOMEM);
	EXPECT_EQ(few->unmaps, 0);

	auto denied = webcam();
	denied->openErrno = EACCES;
	Cam d(denied);
	EXPECT_EQ(d.cam->open({}), -EACCES);
	EXPECT_NE(d.cam->lastError().find("video group"), std::string::npos);

	auto noParm = webcam();
	noParm->supportsParm = false;
	Cam n(noParm);
	ASSERT_EQ(n.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	EXPECT_NEAR(n.cam->format().fps, 5.0, 1e-9); // unknown rate: the safe assumption
}

TEST(V4l2Camera, MjpegOnlyCameraDecodes)
{
	auto d = webcam();
	d->formats = {{V4L2_PIX_FMT_MJPEG, {{64, 48}}, {30}}};
	Cam c(d);
	ASSERT_EQ(c.cam->open({64, 48, PixelFormat::Rgb8, 30}), 0);
	ASSERT_EQ(c.cam->start(), 0);
	const auto rgb = testImageRgb(64, 48);
	FakeFrame fr;
	fr.timestampNs = d->nowNs() + 1;
	fr.data = encodeJpeg(rgb.data(), 64, 48, 3, 95);
	d->frames.push_back(fr);
	FakeFrame bad = fr;
	bad.data.resize(bad.data.size() / 3); // truncated: decodes with a warning or fails
	bad.data[2] = 0x00;                   // and a broken marker: fails
	d->frames.push_front(bad);
	Frame f;
	ASSERT_EQ(c.cam->grab(0, kNsPerS, f), 0) << c.cam->lastError();
	EXPECT_EQ(c.cam->corruptDropped(), 1u);
	ASSERT_EQ(f.data.size(), rgb.size());
	EXPECT_LT(meanAbsDiff(f.data, rgb), 3.0);
}

TEST(PixelConvert, YuvAndRgb)
{
	/* two pixels of YUYV: Y0=81 U=90 Y1=81 V=240 is BT.601 red (255, 0, 0) */
	const uint8_t red[4] = {81, 90, 81, 240};
	Frame f;
	f.allocate(2, 1, PixelFormat::Rgb8);
	ASSERT_EQ(convertV4l2Image(V4L2_PIX_FMT_YUYV, red, 4, 4, f), 0);
	EXPECT_NEAR(f.data[0], 255, 2);
	EXPECT_NEAR(f.data[1], 0, 2);
	EXPECT_NEAR(f.data[2], 0, 2);
	const uint8_t uyvy[4] = {90, 81, 240, 81};
	Frame u;
	u.allocate(2, 1, PixelFormat::Rgb8);
	ASSERT_EQ(convertV4l2Image(V4L2_PIX_FMT_UYVY, uyvy, 4, 4, u), 0);
	EXPECT_EQ(u.data, f.data);

	/* NV12 4x2: Y plane then interleaved UV at half resolution */
	const uint8_t nv12[12] = {16, 235, 16, 235, 16, 235, 16, 235, 128, 128, 128, 128};
	Frame g;
	g.allocate(4, 2, PixelFormat::Grey8);
	ASSERT_EQ(convertV4l2Image(V4L2_PIX_FMT_NV12, nv12, 12, 4, g), 0);
	EXPECT_EQ(g.data, std::vector<uint8_t>({16, 235, 16, 235, 16, 235, 16, 235}));
	Frame c;
	c.allocate(4, 2, PixelFormat::Rgb8);
	ASSERT_EQ(convertV4l2Image(V4L2_PIX_FMT_NV12, nv12, 12, 4, c), 0);
	EXPECT_EQ(c.data[0], 0);
	EXPECT_EQ(c.data[3], 255); // limited-range white

	/* Y16 little-endian to grey8 (high byte) and grey16 (as is) */
	const uint8_t y16[4] = {0x34, 0x12, 0xff, 0xff};
	Frame a, b;
	a.allocate(2, 1, PixelFormat::Grey8);
	b.allocate(2, 1, PixelFormat::Grey16);
	ASSERT_EQ(convertV4l2Image(V4L2_PIX_FMT_Y16, y16, 4, 4, a), 0);
	ASSERT_EQ(convertV4l2Image(V4L2_PIX_FMT_Y16, y16, 4, 4, b), 0);
	EXPECT_EQ(a.data, std::vector<uint8_t>({0x12, 0xff}));
	EXPECT_EQ(reinterpret_cast<const uint16_t *>(b.data.data())[0], 0x1234);

	/* BGR24 to grey: the luma of pure green is 255 * 150/256 = 149.4 */
	const uint8_t bgr[3] = {0, 255, 0};
	Frame l;
	l.allocate(1, 1, PixelFormat::Grey8);
	ASSERT_EQ(convertV4l2Image(V4L2_PIX_FMT_BGR24, bgr, 3, 3, l), 0);
	EXPECT_EQ(l.data[0], 149);

	/* short buffers and padded lines */
	EXPECT_EQ(convertV4l2Image(V4L2_PIX_FMT_YUYV, red, 3, 4, f), -EINVAL);
	EXPECT_EQ(convertV4l2Image(v4l2_fourcc('H', '2', '6', '4'), red, 4, 4, f), -ENOTSUP);
	const uint8_t padded[10] = {1, 2, 9, 9, 9, 3, 4, 9, 9, 9};
	Frame p;
	p.allocate(2, 2, PixelFormat::Grey8);
	ASSERT_EQ(convertV4l2Image(V4L2_PIX_FMT_GREY, padded, 10, 5, p), 0);
	EXPECT_EQ(p.data, std::vector<uint8_t>({1, 2, 3, 4}));
}

TEST(MjpegDecoder, GreyAndColourRoundTrip)
{
	const auto rgb = testImageRgb(80, 60);
	const auto jpeg = encodeJpeg(rgb.data(), 80, 60, 3, 95);
	Frame c;
	c.allocate(80, 60, PixelFormat::Rgb8);
	ASSERT_EQ(decodeJpeg(jpeg.data(), jpeg.size(), c), 0);
	EXPECT_LT(meanAbsDiff(c.data, rgb), 3.0);

	Frame g;
	g.allocate(80, 60, PixelFormat::Grey8);
	ASSERT_EQ(decodeJpeg(jpeg.data(), jpeg.size(), g), 0);
	std::vector<uint8_t> lum;
	for (size_t i = 0; i < rgb.size(); i += 3)
		lum.push_back(uint8_t((77 * rgb[i] + 150 * rgb[i + 1] + 29 * rgb[i + 2] + 128) >> 8));
	EXPECT_LT(meanAbsDiff(g.data, lum), 3.0);

	Frame wrong;
	wrong.allocate(40, 30, PixelFormat::Rgb8);
	std::string why;
	EXPECT_EQ(decodeJpeg(jpeg.data(), jpeg.size(), wrong, &why), -EBADMSG);
	EXPECT_NE(why.find("80x60"), std::string::npos) << why;
	const uint8_t junk[] = {0xff, 0xd8, 0x00, 0x01, 0x02, 0x03};
	EXPECT_EQ(decodeJpeg(junk, sizeof(junk), c, &why), -EBADMSG);
	EXPECT_FALSE(why.empty());
	EXPECT_EQ(decodeJpeg(jpeg.data() + 2, jpeg.size() - 2, c), -EBADMSG);
}

TEST(V4l2Probe, ListsFormatsAndControls)
{
	auto d = webcam();
	d->devices = {"/dev/video0", "/dev/video1"};
	SharedIo io(d);
	auto infos = probeV4l2Devices(io);
	ASSERT_EQ(infos.size(), 2u);
	EXPECT_TRUE(infos[0].capture);
	EXPECT_EQ(infos[0].card, "Fake Cam");
	EXPECT_EQ(infos[0].bus, "usb-fake-1");
	ASSERT_EQ(infos[0].formats.size(), 4u);
	EXPECT_EQ(infos[0].formats[0].fourcc, uint32_t(V4L2_PIX_FMT_MJPEG));
	EXPECT_EQ(infos[0].formats[0].fps, std::vector<double>({30, 15}));
	ASSERT_EQ(infos[0].controls.size(), 5u);
	EXPECT_EQ(infos[0].controls[0].name, "White Balance, Auto"); // lowest id first
	EXPECT_EQ(d->closes, 2);
}

TEST(V4l2Camera, FailedStreamOnGivesTheBuffersBack)
{
	Cam c(webcam());
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	c.dev->streamOnErrno = ENOSPC; // uvcvideo: not enough USB bandwidth for this format and rate
	c.dev->streamOnFailures = 1;
	EXPECT_EQ(c.cam->start(), -ENOSPC);
	EXPECT_NE(c.cam->lastError().find("USB bandwidth"), std::string::npos) << c.cam->lastError();
	EXPECT_EQ(c.dev->queuedCount(), 0u); // STREAMOFF took them back
	EXPECT_FALSE(c.cam->isStreaming());
	/* and a retry (after the other camera on the bus stopped) works */
	ASSERT_EQ(c.cam->start(), 0) << c.cam->lastError();
	EXPECT_EQ(c.dev->queuedCount(), 4u);
	const int64_t t0 = c.now();
	c.frame(t0 + 100 * ms, 1);
	Frame f;
	EXPECT_EQ(c.cam->grab(t0, kNsPerS, f), 0);
}

TEST(V4l2Camera, TruncatedMjpegFrameDropped)
{
	auto d = webcam();
	d->formats = {{V4L2_PIX_FMT_MJPEG, {{64, 48}}, {30}}};
	Cam c(d);
	ASSERT_EQ(c.cam->open({64, 48, PixelFormat::Grey8, 30}), 0);
	ASSERT_EQ(c.cam->start(), 0);
	const auto rgb = testImageRgb(64, 48);
	FakeFrame good;
	good.timestampNs = d->nowNs() + 1;
	good.sequence = 2;
	good.data = encodeJpeg(rgb.data(), 64, 48, 3, 95);
	FakeFrame cut = good; // the USB transfer ended early: libjpeg decodes it with a warning
	cut.sequence = 1;
	cut.data.resize(cut.data.size() * 6 / 10);
	d->frames = {cut, good};
	Frame f;
	ASSERT_EQ(c.cam->grab(0, kNsPerS, f), 0) << c.cam->lastError();
	EXPECT_EQ(f.sequence, 2u);
	EXPECT_EQ(c.cam->corruptDropped(), 1u);

	Frame direct;
	direct.allocate(64, 48, PixelFormat::Rgb8);
	std::string why;
	EXPECT_EQ(decodeJpeg(cut.data.data(), cut.data.size(), direct, &why), -EBADMSG);
	EXPECT_NE(why.find("corrupt JPEG"), std::string::npos) << why;
}

/* A camera that puts stray bytes before a marker of every frame (the Logitech C270 does):
 * libjpeg warns "extraneous bytes before marker" and decodes the image whole, so the frames are
 * kept; a truncated frame among them is still dropped. */
TEST(V4l2Camera, MjpegExtraneousBytesKeepTheFrame)
{
	const auto rgb = testImageRgb(64, 48);
	const auto clean = encodeJpeg(rgb.data(), 64, 48, 3, 95);
	Frame want;
	want.allocate(64, 48, PixelFormat::Rgb8);
	ASSERT_EQ(decodeJpeg(clean.data(), clean.size(), want), 0);
	for (const uint8_t marker : {uint8_t(0xc0), uint8_t(0xc4), uint8_t(0xda), uint8_t(0xd9)}) {
		const auto stray = withExtraneousBytes(clean, marker, 3);
		ASSERT_EQ(stray.size(), clean.size() + 3) << std::hex << int(marker);
		Frame f;
		f.allocate(64, 48, PixelFormat::Rgb8);
		std::string why;
		ASSERT_EQ(decodeJpeg(stray.data(), stray.size(), f, &why), 0) << why;
		if (marker != 0xd9) { // before EOI the entropy decoder may take them as fill bits, silently
			EXPECT_NE(why.find("extraneous bytes before marker"), std::string::npos) << why;
		}
		EXPECT_EQ(f.data, want.data) << "the pixels are the clean JPEG's, marker " << std::hex << int(marker);
	}

	auto d = webcam();
	d->formats = {{V4L2_PIX_FMT_MJPEG, {{64, 48}}, {30}}};
	Cam c(d);
	ASSERT_EQ(c.cam->open({64, 48, PixelFormat::Rgb8, 30}), 0);
	ASSERT_EQ(c.cam->start(), 0);
	FakeFrame a;
	a.timestampNs = d->nowNs() + 1;
	a.sequence = 1;
	a.data = withExtraneousBytes(clean, 0xc0, 2);
	FakeFrame cut = a; // and a truncated one, which must still go
	cut.sequence = 2;
	cut.data.resize(cut.data.size() * 6 / 10);
	FakeFrame b = a;
	b.sequence = 3;
	b.data = withExtraneousBytes(clean, 0xda, 1);
	d->frames = {a, cut, b};
	Frame f;
	ASSERT_EQ(c.cam->grab(0, kNsPerS, f), 0) << c.cam->lastError();
	EXPECT_EQ(f.sequence, 1u);
	EXPECT_EQ(f.data, want.data);
	ASSERT_EQ(c.cam->grab(0, kNsPerS, f), 0) << c.cam->lastError();
	EXPECT_EQ(f.sequence, 3u);
	EXPECT_EQ(f.data, want.data);
	EXPECT_EQ(c.cam->corruptDropped(), 1u); // the truncated one only
}

TEST(V4l2Camera, NoFrameSizeEnumerationFallsBackToTryFmt)
{
	auto d = webcam();
	d->formats = {{V4L2_PIX_FMT_YUYV, {{640, 480}, {320, 240}}, {30}}};
	d->enumFrameSizes = false;
	Cam c(d);
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 30}), 0) << c.cam->lastError();
	EXPECT_EQ(c.dev->setFormat.width, 640u);
	EXPECT_EQ(c.cam->format().height, 480u);
}

/* The driver rounds the exposure to steps of its own (4 x 100 us from 3 here, though it says 1): the
 * value S_CTRL gives back is the exposure; SOE timestamps (uvcvideo: the first USB packet, the
 * end of the first row's exposure) count it back. */
TEST(V4l2Camera, ControlValueReadBackAndSoeLessTheExposure)
{
	auto d = webcam();
	d->controls[V4L2_CID_EXPOSURE_ABSOLUTE].roundTo = 4;
	Cam c(d);
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0);
	CameraControls ctl;
	ctl.exposureUs = 8500; // 85, set as 3 + 21 * 4 = 87
	ASSERT_EQ(c.cam->setControls(ctl), 0);
	EXPECT_EQ(c.dev->controls[V4L2_CID_EXPOSURE_ABSOLUTE].value, 87);
	ASSERT_EQ(c.cam->start(), 0);
	const int64_t shown = c.now();
	c.frame(shown + 5 * ms, 1);  // began 3.7 ms before the flip
	c.frame(shown + 70 * ms, 2); // began 61.3 ms after it
	Frame f;
	ASSERT_EQ(c.cam->grab(shown, kNsPerS, f), 0);
	EXPECT_EQ(f.sequence, 2u);
	EXPECT_EQ(f.timestampNs, shown + 70 * ms - 8700 * kNsPerUs);
	EXPECT_EQ(c.cam->staleDropped(), 1u);
}

namespace {

/* Light on the scene over time: level 0 (black) or 1 (white) from each time on. */
struct Scene {
	std::vector<std::pair<int64_t, double>> changes{{0, 0.0}};

	double litFraction(int64_t from, int64_t to) const
	{
		double lit = 0.0;
		for (size_t i = 0; i < changes.size(); ++i) {
			const int64_t a = std::max(from, changes[i].first);
			const int64_t b = std::min(to, i + 1 < changes.size() ? changes[i + 1].first : INT64_MAX);
			if (b > a)
				lit += changes[i].second * double(b - a);
		}
		return lit / double(to - from);
	}
	/* Rows of a rolling shutter, each the mean light over its own exposure. */
	void render(const FakeRollingShutter &t, std::vector<uint8_t> &data, uint32_t width) const
	{
		for (uint32_t r = 0; r < t.rows; ++r) {
			const int64_t s = t.row0StartNs + int64_t(r) * t.lineNs;
			const auto v = uint8_t(std::lround(20.0 + 200.0 * litFraction(s, s + t.exposureNs)));
			std::fill(data.begin() + r * width, data.begin() + (r + 1) * width, v);
		}
	}
};

/* A projector whose light comes latency after the flip it reports (scan-out and input lag). */
class LaggyProjector : public Projector
{
public:
	LaggyProjector(std::shared_ptr<FakeV4l2Device> d, Scene &scene, int64_t latency)
		: d_(std::move(d)), scene_(scene), latency_(latency)
	{
	}
	std::string description() const override { return "laggy projector"; }

protected:
	int doOpen(DisplayMode &mode) override
	{
		mode = {64, 48, 60.0, "64x48"};
		return 0;
	}
	int doShow(const ImageView &image, int64_t &shownAtNs) override
	{
		shownAtNs = d_->nowNs(); // the vblank
		scene_.changes.push_back({shownAtNs + latency_, image.data[0] > 127 ? 1.0 : 0.0});
		return 0;
	}
	void doClose() override {}

private:
	std::shared_ptr<FakeV4l2Device> d_;
	Scene &scene_;
	int64_t latency_;
};

/* A projector whose clock is not the camera's, so its flips fall at any phase of the camera's
 * frames, and whose light comes a jittering latency after each flip (its input lag is not always
 * the same). Show n flips at the first time at or after now that lies shows[n].phaseNs into one of
 * the camera's frame periods (from its first frame's start), and its light comes shows[n].latencyNs
 * later: the phases and latencies are the test's, so the bounds a trial gets are known. */
class JitteryProjector : public Projector
{
public:
	struct Show {
		int64_t phaseNs;
		int64_t latencyNs;
	};
	JitteryProjector(std::shared_ptr<FakeV4l2Device> d, Scene &scene, std::vector<Show> shows)
		: d_(std::move(d)), scene_(scene), shows_(std::move(shows))
	{
	}
	std::string description() const override { return "jittery projector"; }
	int64_t lastLatency() const { return last_; }

protected:
	int doOpen(DisplayMode &mode) override
	{
		mode = {64, 48, 60.0, "64x48"};
		return 0;
	}
	int doShow(const ImageView &image, int64_t &shownAtNs) override
	{
		const Show &s = shows_[count_++ % shows_.size()];
		const auto period = int64_t(1e9 / d_->liveFps);
		const int64_t now = d_->nowNs();
		const int64_t k = (now - d_->liveStartNs - s.phaseNs + period - 1) / period;
		shownAtNs = d_->liveStartNs + k * period + s.phaseNs;
		std::this_thread::sleep_for(std::chrono::nanoseconds(std::max<int64_t>(0, shownAtNs - d_->nowNs())));
		last_ = s.latencyNs;
		scene_.changes.push_back({shownAtNs + s.latencyNs, image.data[0] > 127 ? 1.0 : 0.0});
		return 0;
	}
	void doClose() override {}

private:
	std::shared_ptr<FakeV4l2Device> d_;
	Scene &scene_;
	std::vector<Show> shows_;
	size_t count_ = 0;
	int64_t last_ = 0;
};

std::shared_ptr<FakeV4l2Device> liveGreyCamera(Scene &scene)
{
	auto d = webcam();
	d->formats = {{V4L2_PIX_FMT_GREY, {{64, 48}}, {100}}};
	d->live = true;
	d->liveFps = 100.0;
	d->lineNs = 100'000; // 48 rows read out over 4.8 ms
	d->render = [&scene](const FakeRollingShutter &t, std::vector<uint8_t> &data) { scene.render(t, data, 64); };
	return d;
}

} // namespace

/* Live frames at 100 fps, a rolling shutter over 4.8 ms, 3 ms of exposure, SOE stamps: the frame
 * grab() takes after a flip has no row exposed before it. */
TEST(V4l2Camera, LiveRollingShutterFramesAreWhollyAfterTheFlip)
{
	Scene scene;
	auto d = liveGreyCamera(scene);
	Cam c(d);
	ASSERT_TRUE(startLive(c));
	for (int i = 0; i < 5; ++i) {
		Frame f;
		ASSERT_EQ(c.cam->grab(0, kNsPerS, f), 0);
		const int64_t shown = d->nowNs() + 3'700'000 * i; // at any phase of the frames
		scene.changes.push_back({shown, i % 2 ? 0.0 : 1.0});
		ASSERT_EQ(c.cam->grab(shown, kNsPerS, f), 0) << c.cam->lastError();
		const uint8_t want = i % 2 ? 20 : 220;
		for (uint32_t y = 0; y < 48; ++y)
			ASSERT_EQ(f.row(y)[0], want) << "trial " << i << " row " << y;
		EXPECT_GE(f.timestampNs, shown);
		EXPECT_LT(f.timestampNs, shown + 10'000'000 + 1000); // the first such frame
	}
}

TEST(ProjectorLatency, MeasuredOnARollingShutter)
{
	Scene scene;
	auto d = liveGreyCamera(scene);
	Cam c(d);
	ASSERT_TRUE(startLive(c));
	const int64_t trueLatency = 23'000'000; // scan-out of a 60 Hz frame and 6 ms of input lag
	LaggyProjector projector(d, scene, trueLatency);
	ASSERT_EQ(projector.open(), 0);
	projector.setLatencyNs(5'000'000); // restored afterwards
	ProjectorLatencyOptions o;
	o.settleNs = 60'000'000;
	const auto r = measureProjectorLatency(projector, *c.cam, o);
	ASSERT_EQ(r.status, 0) << r.message;
	std::printf("[ figures ] projector latency %.2f ms (true 23 ms; light after %.2f ms; %zu trials%s)\n",
		    r.latencyNs / 1e6, r.lowerNs / 1e6, r.upperNs.size(), r.consistent ? "" : ", inconsistent");
	EXPECT_EQ(projector.latencyNs(), 5'000'000);
	/* never early (the safe side), but for the 2 % of a 3 ms exposure "fully lit" allows */
	EXPECT_GE(r.latencyNs, trueLatency - 100'000);
	EXPECT_LE(r.latencyNs, trueLatency + 10'000'000 + o.marginNs); // within a frame (and the margin)
	EXPECT_LE(r.lowerNs, trueLatency);
	EXPECT_NEAR(r.blackLevel, 20.0, 1.0);
	EXPECT_NEAR(r.whiteLevel, 220.0, 1.0);

	/* with it set, the frame after a flip is all of the new pattern */
	projector.setLatencyNs(r.latencyNs);
	int64_t shown = 0;
	const std::vector<uint8_t> black(64 * 48, 0);
	ASSERT_EQ(projector.show({64, 48, PixelFormat::Grey8, 64, black.data()}, shown), 0);
	Frame f;
	ASSERT_EQ(c.cam->grab(shown, kNsPerS, f), 0);
	for (uint32_t y = 0; y < 48; ++y)
		ASSERT_NEAR(f.row(y)[0], 20, 5) << "row " << y; // within 2 % of the exposure of white
}

/* The latency jitters by 5.5 ms (21 to 26.5 ms), less than the camera's 10 ms period: the six
 * trials' bounds (lower, upper] all overlap, (13, 23], (18, 28], (15, 25], (16, 26], (14, 24],
 * (19, 29] ms by the flips' phases, so the least upper bound (the former rule, 23 ms) is early
 * for the trials whose light came later. The latency kept must hold for every one: a frame
 * grabbed after any show, whatever its latency and phase, is all of the new pattern. */
TEST(ProjectorLatency, JitteringProjectorGetsABoundForEveryTrial)
{
	Scene scene;
	auto d = liveGreyCamera(scene);
	Cam c(d);
	ASSERT_TRUE(startLive(c));
	const auto msNs = [](double v) { return int64_t(v * 1e6); };
	const JitteryProjector::Show black{0, msNs(22)};
	/* the trials' white shows: phase, latency (first fully lit frame at 30 ms from the phase's frame) */
	const std::vector<JitteryProjector::Show> trials = {{msNs(7), msNs(21)},   {msNs(2), msNs(26.5)},
							    {msNs(5), msNs(23.5)}, {msNs(4), msNs(25)},
							    {msNs(6), msNs(22)},   {msNs(1), msNs(26.5)}};
	/* then shows to check the latency kept on: the longest latency at every phase */
	const std::vector<int64_t> checkPhases = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9};
	std::vector<JitteryProjector::Show> shows;
	for (const auto &t : trials) {
		shows.push_back(black);
		shows.push_back(t);
	}
	for (int64_t p : checkPhases) {
		shows.push_back({msNs(double(p) + 0.5), msNs(26.5)}); // black, its light gone this late
		shows.push_back({msNs(double(p)), msNs(26.5)});
	}
	JitteryProjector projector(d, scene, shows);
	ASSERT_EQ(projector.open(), 0);
	ProjectorLatencyOptions o;
	o.settleNs = 60'000'000;
	o.trials = int(trials.size());
	const auto r = measureProjectorLatency(projector, *c.cam, o);
	ASSERT_EQ(r.status, 0) << r.message;
	std::string bounds;
	char buf[64];
	for (size_t i = 0; i < r.upperNs.size(); ++i) {
		std::snprintf(buf, sizeof buf, " (%.2f, %.2f]", r.trialLowerNs[i] / 1e6, r.upperNs[i] / 1e6);
		bounds += buf;
	}
	std::printf("[ figures ] jittering projector (21-26.5 ms): kept %.2f ms, lower %.2f ms, jitter >= %.2f ms; "
		    "trials%s\n",
		    r.latencyNs / 1e6, r.lowerNs / 1e6, r.jitterNs / 1e6, bounds.c_str());
	ASSERT_EQ(r.upperNs.size(), trials.size());
	ASSERT_EQ(r.trialLowerNs.size(), trials.size());
	for (size_t i = 0; i < trials.size(); ++i) {
		/* each trial's bounds hold its own latency (but for the 2 % of a 3 ms exposure "fully
		 * lit" allows) */
		EXPECT_GE(r.upperNs[i], trials[i].latencyNs - 60'000) << "trial " << i;
		EXPECT_LT(r.trialLowerNs[i], trials[i].latencyNs) << "trial " << i;
	}
	/* the bound kept holds for the longest latency, within a camera period and the margin */
	const int64_t most = msNs(26.5), least = msNs(21);
	EXPECT_GE(r.latencyNs, most);
	EXPECT_LE(r.latencyNs, most + 10'000'000 + o.marginNs);
	EXPECT_LE(r.lowerNs, least);
	EXPECT_LE(r.jitterNs, most - least);
	EXPECT_TRUE(r.consistent); // one latency (26.5 ms) fits every trial's bounds

	/* with it set, the first frame after every show is all of the new pattern */
	projector.setLatencyNs(r.latencyNs);
	const std::vector<uint8_t> blackImage(64 * 48, 0), whiteImage(64 * 48, 255);
	for (size_t i = 0; i < 2 * checkPhases.size(); ++i) {
		int64_t shown = 0;
		const bool lit = i % 2 == 1;
		ASSERT_EQ(projector.show({64, 48, PixelFormat::Grey8, 64, (lit ? whiteImage : blackImage).data()}, shown),
			  0);
		Frame f;
		ASSERT_EQ(c.cam->grab(shown, kNsPerS, f), 0) << c.cam->lastError();
		for (uint32_t y = 0; y < 48; ++y)
			ASSERT_NEAR(f.row(y)[0], lit ? 220 : 20, 5) << "show " << i << " row " << y;
	}
}

/* Frames in flight when a shorter exposure is set keep the longer one they were exposed with (the
 * sensor latched it at their start): 25 ms, then 2 ms set 5 ms into a frame's exposure. Dated by
 * the exposure set now, that frame would start 23 ms after its true start, after the change, and
 * pass as fresh; dated by the one in force, it is stale, and the next frame (the first exposed
 * wholly after the change) is the one grabbed, dated to its true start. */
TEST(V4l2Camera, ExposureChangeWhileFramesAreInFlight)
{
	Scene scene;
	auto d = liveGreyCamera(scene);
	d->formats = {{V4L2_PIX_FMT_GREY, {{64, 48}}, {30}}};
	d->liveFps = 30.0;
	Cam c(d);
	ASSERT_EQ(c.cam->open({64, 48, PixelFormat::Grey8, 30}), 0);
	CameraControls longer;
	longer.exposureUs = 25'000;
	ASSERT_EQ(c.cam->setControls(longer), 0);
	ASSERT_EQ(c.cam->start(), 0);
	const double period = 1e9 / 30.0;
	auto trueStart = [&](uint32_t seq) { return d->liveStartNs + int64_t(double(seq) * period); };
	for (int round = 0; round < 3; ++round) {
		Frame f;
		ASSERT_EQ(c.cam->grab(0, kNsPerS, f), 0) << c.cam->lastError();
		/* dated right while the exposure holds (to the microstep of V4L2 timestamps) */
		EXPECT_NEAR(double(f.timestampNs), double(trueStart(f.sequence)), 1000.0);
		/* 5 ms into the exposure of the next frame, set the shorter one */
		const uint32_t inFlight = f.sequence + 1;
		const int64_t at = trueStart(inFlight) + 5 * ms;
		std::this_thread::sleep_for(std::chrono::nanoseconds(std::max<int64_t>(0, at - d->nowNs())));
		CameraControls shorter;
		shorter.exposureUs = round % 2 == 0 ? 2'000 : 25'000;
		const int64_t changed = d->nowNs();
		ASSERT_EQ(c.cam->setControls(shorter), 0);
		if (round % 2 == 1)
			continue; // back to 25 ms (a longer one: no frame looks fresher)
		ASSERT_LT(changed, trueStart(inFlight) + 20 * ms) << "the test thread was held off: no frame in flight";
		ASSERT_EQ(c.cam->grab(changed, kNsPerS, f), 0) << c.cam->lastError();
		EXPECT_GE(trueStart(f.sequence), changed) << "frame " << f.sequence << " began exposing before the change";
		EXPECT_EQ(f.sequence, inFlight + 1);
		EXPECT_NEAR(double(f.timestampNs), double(trueStart(f.sequence)), 1000.0);
		EXPECT_GE(c.cam->staleDropped(), 1u);
	}
}

/* The config's controls (what the factory sets) are applied by open() and read back from the
 * driver with G_CTRL, in setControls()' units; a control the camera lacks fails open(), the
 * device closed, with one line naming it. */
TEST(V4l2Camera, ConfiguredControlsAppliedAtOpenAndReadBack)
{
	auto d = webcam();
	Cam c(d);
	CameraControls wanted;
	wanted.exposureUs = 8000;
	wanted.analogueGain = 2.0;
	wanted.whiteBalanceK = 5000;
	c.cam->setConfiguredControls(wanted);
	ASSERT_EQ(c.cam->open({640, 480, PixelFormat::Grey8, 15}), 0) << c.cam->lastError();
	EXPECT_EQ(d->controls.at(V4L2_CID_EXPOSURE_AUTO).value, V4L2_EXPOSURE_MANUAL);
	EXPECT_EQ(d->controls.at(V4L2_CID_EXPOSURE_ABSOLUTE).value, 80);
	EXPECT_EQ(d->controls.at(V4L2_CID_GAIN).value, 64); // twice the default, taken as unity
	EXPECT_EQ(d->controls.at(V4L2_CID_AUTO_WHITE_BALANCE).value, 0);
	EXPECT_EQ(d->controls.at(V4L2_CID_WHITE_BALANCE_TEMPERATURE).value, 5000);
	/* what the driver has, not what was asked: it rounds the temperature to its own steps */
	d->controls.at(V4L2_CID_WHITE_BALANCE_TEMPERATURE).value = 4990;
	const CameraControls back = c.cam->readControls();
	EXPECT_EQ(back.exposureUs.value_or(0), 8000.0);
	EXPECT_EQ(back.analogueGain.value_or(0), 2.0);
	EXPECT_EQ(back.whiteBalanceK.value_or(0), 4990.0);
	EXPECT_FALSE(back.autoExposure.value_or(true));
	EXPECT_EQ(describeControls(back), "exposure 8000 us, gain 2.00, white balance 4990 K");
	c.cam->close();

	auto bare = webcam();
	bare->controls.erase(V4L2_CID_WHITE_BALANCE_TEMPERATURE);
	Cam b(bare);
	b.cam->setConfiguredControls(wanted);
	EXPECT_EQ(b.cam->open({640, 480, PixelFormat::Grey8, 15}), -ENOTSUP);
	const std::string why = b.cam->lastError();
	EXPECT_NE(why.find("no white balance temperature control"), std::string::npos) << why;
	EXPECT_NE(why.find("[camera] controls of the config"), std::string::npos) << why;
	EXPECT_EQ(why.find('\n'), std::string::npos) << why;
	EXPECT_FALSE(b.cam->isOpen());
	EXPECT_EQ(bare->closes, 1); // the node closed again
}
