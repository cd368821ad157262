/* The scan's capture loop over the drivers' interfaces, on mock devices: what it asks of them, in
 * what order, and what it does when a device fails (a clear Status, no scan folder left). */
#include <algorithm>
#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>

#include "relicscan/drivers/mock/mock_camera.h"
#include "relicscan/drivers/mock/mock_projector.h"
#include "relicscan/drivers/mock/mock_turntable.h"
#include "relicscan/drivers/mock/ringing_plate.h"
#include "relicscan/sl/pattern_set.h"
#include "scan_job.h"
#include "scan_session.h"
#include "test_data.h"

using namespace relicscan;
namespace fs = std::filesystem;

namespace {

constexpr int kCamW = 64, kCamH = 48, kProjW = 64, kProjH = 36;

sl::Calibration smallCalibration()
{
	sl::Calibration c;
	c.camera = {kCamW, kCamH, 80.0, 80.0, 31.5, 23.5, {}};
	c.projector = {kProjW, kProjH, 70.0, 70.0, 31.5, 17.5, {}};
	c.projectorFromCamera.t = Eigen::Vector3d(-100.0, 0.0, 0.0);
	c.hasAxis = true;
	c.axisPoint = Eigen::Vector3d(0.0, 30.0, 350.0);
	c.axisDirection = Eigen::Vector3d(0.0, -1.0, 0.0);
	return c;
}

sl::PatternSet smallPatterns()
{
	return sl::makePatternSet({.projectorWidth = kProjW, .projectorHeight = kProjH}).set;
}

struct Mocks {
	drivers::MockTurntable table;
	drivers::MockProjector projector{{kProjW, kProjH, 60.0, "64x36"}};
	drivers::MockCamera camera;

	station::ScanDevices devices() { return {table, projector, camera}; }
};

station::ScanSessionOptions sessionOptions(int views)
{
	station::ScanSessionOptions o;
	o.views = views;
	o.cameraFormat = {kCamW, kCamH, drivers::PixelFormat::Grey8, 30.0};
	return o;
}

size_t countOf(const std::vector<std::string> &calls, const std::string &prefix)
{
	return static_cast<size_t>(std::count_if(calls.begin(), calls.end(),
						 [&](const std::string &c) { return c.rfind(prefix, 0) == 0; }));
}

bool emptyOrMissing(const fs::path &dir)
{
	return !fs::exists(dir) || fs::is_empty(dir);
}

} // namespace

TEST(ScanSession, TurnsShowsAndGrabsEachFrameAfterItsPatternOnMockDevices)
{
	Mocks m;
	const sl::PatternSet set = smallPatterns();
	const int views = 4;
	const auto r = station::runScanSession(m.devices(), set, smallCalibration(), sessionOptions(views));
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	ASSERT_EQ(r.views.size(), static_cast<size_t>(views));
	EXPECT_EQ(r.framesPerView, set.frameCount());
	EXPECT_LE(r.peakViewsHeld, 2);
	EXPECT_GE(r.peakViewsHeld, 1);

	/* The table: on, home, one move per view but the first (already there), off at the end. */
	const auto tableCalls = m.table.recorder().callNames();
	ASSERT_GE(tableCalls.size(), 2u);
	EXPECT_EQ(tableCalls.front(), "enable 1");
	EXPECT_EQ(tableCalls[1], "home");
	EXPECT_EQ(tableCalls.back(), "enable 0");
	EXPECT_EQ(countOf(tableCalls, "move "), static_cast<size_t>(views - 1));
	const int64_t quarter = m.table.microstepsPerRevolution() / views;
	EXPECT_EQ(countOf(tableCalls, "move " + std::to_string(quarter)), static_cast<size_t>(views - 1));
	for (int k = 0; k < views; ++k)
		EXPECT_NEAR(r.views[k].turntableRad, 2.0 * M_PI * k / views, 1e-9) << k;

	/* Every pattern shown (plus the blank at the end), every frame grabbed after its pattern was
	 * on screen and before the next one was. */
	const auto shows = m.projector.recorder().calls();
	const auto grabs = m.camera.recorder().calls();
	std::vector<drivers::MockCall> shown, grabbed;
	for (const auto &c : shows)
		if (c.what.rfind("show ", 0) == 0)
			shown.push_back(c);
	for (const auto &c : grabs)
		if (c.what == "grab")
			grabbed.push_back(c);
	const size_t frames = static_cast<size_t>(views) * set.frameCount();
	ASSERT_EQ(grabbed.size(), frames);
	ASSERT_EQ(shown.size(), frames + 1);
	EXPECT_EQ(shown.front().what, "show 64x36 grey8");
	for (size_t i = 0; i < frames; ++i) {
		EXPECT_LE(shown[i].timestampNs, grabbed[i].timestampNs) << i;
		EXPECT_LE(grabbed[i].timestampNs, shown[i + 1].timestampNs) << i;
	}
	EXPECT_EQ(m.projector.lastImage().data.front(), 0); // blank at the end
	EXPECT_FALSE(m.camera.isOpen());
	EXPECT_FALSE(m.projector.isOpen());
	EXPECT_FALSE(m.table.enabled());
}

TEST(ScanSession, SequentialCaptureHoldsOneViewAtATime)
{
	Mocks m;
	auto o = sessionOptions(3);
	o.overlap = false;
	const auto r = station::runScanSession(m.devices(), smallPatterns(), smallCalibration(), o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.views.size(), 3u);
	EXPECT_EQ(r.peakViewsHeld, 1);
}

TEST(ScanSession, CameraFaultIsAClearStatusAndLeavesNoScanFolder)
{
	test::TempDir tmp;
	const sl::PatternSet set = smallPatterns();
	/* The camera dies in the middle of the second view. */
	const int failAfterGrabs = set.frameCount() + set.frameCount() / 2;
	Mocks m;
	drivers::MockFaults faults;
	faults.failAfter = 2 + failAfterGrabs; // "open", "start", then the grabs
	m.camera.recorder().setFaults(faults);
	station::DeviceScanOptions o;
	o.outDir = tmp.path() / "scans";
	o.scanId = "broken";
	o.session = sessionOptions(4);
	o.unfold = false;
	const auto r = station::runDeviceScan(m.devices(), set, smallCalibration(), o);
	ASSERT_FALSE(r.status.ok());
	EXPECT_EQ(r.status.code(), StatusCode::IoError);
	const std::string &msg = r.status.message();
	EXPECT_NE(msg.find("camera: grab view 1 pattern"), std::string::npos) << msg;
	EXPECT_NE(msg.find("EIO"), std::string::npos) << msg;
	EXPECT_NE(msg.find("injected fault"), std::string::npos) << msg;
	EXPECT_TRUE(r.scanDir.empty());
	EXPECT_TRUE(emptyOrMissing(o.outDir)) << "a scan folder or staging folder was left behind";
	/* The devices were put back. */
	EXPECT_FALSE(m.camera.isOpen());
	EXPECT_FALSE(m.projector.isOpen());
	EXPECT_FALSE(m.table.enabled());
}

TEST(ScanSession, UnpluggedCameraAndStalledTableAreClearStatuses)
{
	test::TempDir tmp;
	{
		Mocks m;
		drivers::MockFaults gone;
		gone.gone = true;
		m.camera.recorder().setFaults(gone);
		station::DeviceScanOptions o;
		o.outDir = tmp.path() / "scans";
		o.scanId = "gone";
		o.session = sessionOptions(2);
		const auto r = station::runDeviceScan(m.devices(), smallPatterns(), smallCalibration(), o);
		ASSERT_FALSE(r.status.ok());
		EXPECT_EQ(r.status.code(), StatusCode::NotFound);
		EXPECT_EQ(r.status.message().rfind("camera: open failed: ENODEV", 0), 0u) << r.status.message();
		EXPECT_TRUE(emptyOrMissing(o.outDir));
		EXPECT_FALSE(m.table.enabled());
		EXPECT_FALSE(m.projector.isOpen());
	}
	{
		Mocks m;
		drivers::MockFaults stall;
		stall.stall = true;
		m.table.recorder().setFaults(stall);
		const auto r = station::runScanSession(m.devices(), smallPatterns(), smallCalibration(), sessionOptions(2));
		ASSERT_FALSE(r.status.ok());
		EXPECT_EQ(r.status.message().rfind("turntable: home failed: ETIMEDOUT", 0), 0u) << r.status.message();
		EXPECT_TRUE(r.views.empty());
	}
}

TEST(ScanSession, AScanWithoutPointsFailsWithoutAFolder)
{
	/* The mock camera's ramp frames decode to nothing (no contrast between white and black): the
	 * capture succeeds, the merge has no points, and nothing is written. */
	test::TempDir tmp;
	Mocks m;
	station::DeviceScanOptions o;
	o.outDir = tmp.path() / "scans";
	o.scanId = "empty";
	o.session = sessionOptions(2);
	const auto r = station::runDeviceScan(m.devices(), smallPatterns(), smallCalibration(), o);
	ASSERT_FALSE(r.status.ok());
	EXPECT_EQ(r.status.code(), StatusCode::TooFewPoints) << r.status.message();
	EXPECT_TRUE(emptyOrMissing(o.outDir));
}

/* A plate that rings after each move (4 px, decaying over 80 ms): without a settle time the first
 * frame of a view is exposed while it still swings, and its image is shifted; with settle_ms the
 * ring time, no frame of the scan is exposed before the plate is still. */
TEST(ScanSession, FirstFrameAfterAMoveWaitsForTheRingingPlate)
{
	const drivers::RingingPlate plate;
	const double stillPx = 0.1;
	for (const int64_t settle : {int64_t(0), plate.ringNs(stillPx)}) {
		Mocks m;
		m.table.setSettleNs(settle);
		struct Seen {
			int64_t moveEnd;
			double displacementPx;
			double diffFromStill;
		};
		std::vector<Seen> seen;
		drivers::Frame still;
		m.camera.setGenerator([&](drivers::Frame &f) {
			plate.render(m.table, f);
			if (still.data.size() != f.data.size()) {
				still = f;
				still.timestampNs = 0;
				/* the still plate: the same texture with no shift */
				for (uint32_t y = 0; y < still.height; ++y)
					for (uint32_t x = 0; x < still.width; ++x) {
						const double shade = 0.6 + 0.4 * double(y) / double(still.height);
						still.row(y)[x] = uint8_t(std::lround(
							128.0 + 100.0 * shade * std::sin(2.0 * M_PI * double(x) / 16.0)));
					}
			}
			double diff = 0;
			for (size_t i = 0; i < f.data.size(); ++i)
				diff += std::abs(int(f.data[i]) - int(still.data[i]));
			const int64_t end = m.table.lastMoveEndNs();
			seen.push_back({end, plate.displacementPx(f.timestampNs - end), diff / double(f.data.size())});
		});
		const auto r = station::runScanSession(m.devices(), smallPatterns(), smallCalibration(), sessionOptions(4));
		ASSERT_TRUE(r.status.ok()) << r.status.message();
		double worstFirstPx = 0, worstFirstDiff = 0, worstPx = 0;
		int views = 0;
		for (size_t i = 0; i < seen.size(); ++i) {
			worstPx = std::max(worstPx, std::abs(seen[i].displacementPx));
			if (i == 0 || seen[i].moveEnd != seen[i - 1].moveEnd) {
				++views;
				worstFirstPx = std::max(worstFirstPx, std::abs(seen[i].displacementPx));
				worstFirstDiff = std::max(worstFirstDiff, seen[i].diffFromStill);
			}
		}
		std::printf("[ figures ] settle %.0f ms: first frames of %d views shifted up to %.2f px (%.1f grey levels "
			    "from the still plate), any frame %.2f px\n",
			    settle / 1e6, views, worstFirstPx, worstFirstDiff, worstPx);
		EXPECT_EQ(views, 4); // the home and three moves
		if (settle == 0) {
			EXPECT_GT(worstFirstPx, 3.0); // the fake can fail: the first frame swings
			EXPECT_GT(worstFirstDiff, 20.0);
		} else {
			EXPECT_LE(worstPx, stillPx);
			EXPECT_LT(worstFirstDiff, 3.0); // grey levels, against 70 without
		}
	}
}

/* A camera frame as the decoder's grey and the points' colour: RGB by its luminance (rounded
 * 0.299 R + 0.587 G + 0.114 B), rows read at the frame's stride; grey copied; any other format
 * and a frame shorter than it says refused, naming the problem. */
TEST(FrameToImages, RgbByItsLuminanceGreyAsItIsOtherFormatsRefused)
{
	drivers::Frame rgb;
	rgb.width = 5;
	rgb.height = 2;
	rgb.format = drivers::PixelFormat::Rgb8;
	rgb.stride = 5 * 3 + 4; // padded rows
	rgb.data.assign(static_cast<size_t>(rgb.stride) * rgb.height, 0xEE);
	const uint8_t px[5][3] = {{255, 255, 255}, {0, 0, 0}, {255, 0, 0}, {0, 255, 0}, {0, 0, 255}};
	const uint8_t luminance[5] = {255, 0, 76, 150, 29}; // 0.299 x 255 = 76.2, 0.587 x 255 = 149.7, 0.114 x 255 = 29.1
	for (uint32_t y = 0; y < rgb.height; y++)
		for (int x = 0; x < 5; x++)
			for (int c = 0; c < 3; c++)
				rgb.row(y)[3 * x + c] = px[(x + y) % 5][c];
	sl::Image grey, colour;
	ASSERT_TRUE(station::frameToImages(rgb, grey, &colour).ok());
	ASSERT_EQ(grey.width, 5);
	ASSERT_EQ(grey.height, 2);
	ASSERT_EQ(grey.channels, 1);
	ASSERT_EQ(colour.channels, 3);
	for (int y = 0; y < 2; y++)
		for (int x = 0; x < 5; x++) {
			EXPECT_EQ(grey.row(y)[x], luminance[(x + y) % 5]) << x << "," << y;
			for (int c = 0; c < 3; c++)
				EXPECT_EQ(colour.row(y)[3 * x + c], px[(x + y) % 5][c]);
		}

	drivers::Frame g;
	g.width = 3;
	g.height = 2;
	g.format = drivers::PixelFormat::Grey8;
	g.stride = 8;
	g.data = {10, 20, 30, 0, 0, 0, 0, 0, 40, 50, 60, 0, 0, 0, 0, 0};
	ASSERT_TRUE(station::frameToImages(g, grey, &colour).ok());
	ASSERT_EQ(colour.channels, 1);
	for (int y = 0; y < 2; y++)
		for (int x = 0; x < 3; x++) {
			EXPECT_EQ(grey.row(y)[x], 10 * (1 + x + 3 * y));
			EXPECT_EQ(colour.row(y)[x], grey.row(y)[x]);
		}

	drivers::Frame deep = g;
	deep.format = drivers::PixelFormat::Grey16;
	const Status s16 = station::frameToImages(deep, grey, nullptr);
	EXPECT_EQ(s16.code(), StatusCode::InvalidArgument);
	EXPECT_NE(s16.message().find(drivers::pixelFormatName(drivers::PixelFormat::Grey16)), std::string::npos)
	    << s16.message();

	drivers::Frame shortFrame = rgb;
	shortFrame.data.resize(shortFrame.data.size() - 1);
	EXPECT_EQ(station::frameToImages(shortFrame, grey, nullptr).code(), StatusCode::Internal);
}
