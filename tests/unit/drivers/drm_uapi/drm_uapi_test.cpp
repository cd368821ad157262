/*
 * The real libdrm 2.4.114, drm_device.cpp and drm_projector.cpp, unchanged, over a fake of a
 * DRM/KMS card's kernel interface (fake_drm_uapi.h): the connector, CRTC and mode chosen, the
 * pattern's pixels as the CRTC scans them out, the flip event's vblank as the shown time, and
 * the kernel's failures: a busy flip, a disconnected connector, DRM master taken by another
 * program, a flip event that never comes, a render-only card. Real time: flips land on the
 * mode's own vblanks (16.7 ms at 60 Hz).
 */
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include <drm_fourcc.h>
#include <gtest/gtest.h>

#include "drm_uapi/fake_drm_uapi.h"
#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/drm/drm_device.h"
#include "relicscan/drivers/drm/drm_projector.h"
#include "relicscan/drivers/factory.h"
#include "relicscan/drivers/inventory.h"

using namespace relicscan::drivers;
using relicscan::drivers::test::FakeDrmUapi;
using relicscan::drivers::test::makeMode;

namespace {

/* HDMI-A-2's modes (CEA-861 timings): refresh = clock / (htotal vtotal). */
std::vector<drm_mode_modeinfo> hdmiModes()
{
	return {makeMode(1920, 1080, 148500, 2200, 1125, true), // 60.000 Hz, preferred
		makeMode(1920, 1080, 148352, 2200, 1125),       // 59.940 Hz
		makeMode(1280, 720, 74250, 1650, 750),          // 60.000 Hz
		makeMode(1366, 768, 85500, 1792, 798),          // 59.790 Hz
		makeMode(1920, 1080, 74250, 2200, 1125, false,
			 DRM_MODE_FLAG_INTERLACE | DRM_MODE_FLAG_PHSYNC | DRM_MODE_FLAG_PVSYNC)}; // 1080i60
}

/* A Pi's vc4: two CRTCs, HDMI-A-1 unplugged, HDMI-A-2 connected and driven by CRTC 1. */
FakeDrmUapi::CardSpec vc4Card(const std::string &name = "card1")
{
	FakeDrmUapi::CardSpec s;
	s.name = name;
	s.driver = "vc4";
	FakeDrmUapi::ConnectorSpec a;
	a.typeId = 1;
	a.connection = test::kDisconnected;
	a.modes = {makeMode(1280, 720, 74250, 1650, 750)};
	FakeDrmUapi::ConnectorSpec b;
	b.typeId = 2;
	b.modes = hdmiModes();
	b.currentCrtc = 1;
	s.connectors = {a, b};
	return s;
}

double seconds(int64_t ns)
{
	return double(ns) * 1e-9;
}

class DrmUapi : public ::testing::Test
{
protected:
	void SetUp() override
	{
		fake().reset();
		card = fake().addCard(vc4Card());
		hdmi2 = fake().connectorId(card, 1);
		crtc1 = fake().crtcId(card, 1);
	}
	void TearDown() override
	{
		EXPECT_EQ(fake().unknownIoctls(), std::vector<std::string>{}) << "ioctls the fake does not model";
		fake().reset();
	}
	static FakeDrmUapi &fake() { return FakeDrmUapi::instance(); }

	std::unique_ptr<DrmProjector> projector(const ProjectorConfig &config = {}, const std::string &path = "/dev/dri/card1")
	{
		return std::make_unique<DrmProjector>(path, config, makeLibdrmBackend());
	}
	/* Nothing of the projector left in the kernel: fds, dumb buffers, framebuffers, mappings. */
	void expectNothingLeft()
	{
		EXPECT_EQ(fake().openFiles(), 0);
		EXPECT_EQ(fake().liveDumbBuffers(), 0);
		EXPECT_EQ(fake().liveClientFbs(), 0);
		EXPECT_EQ(fake().liveMappings(), 0);
		EXPECT_EQ(fake().leftAtClose(), 0) << "framebuffers or handles the kernel freed at close";
	}
	/* The console as it was: its framebuffer in HDMI-A-2's preferred mode. */
	void expectConsoleShown()
	{
		const auto s = fake().crtc(card, crtc1);
		EXPECT_EQ(s.fbId, fake().consoleFb(card));
		EXPECT_TRUE(s.modeValid);
		const auto want = hdmiModes()[0];
		EXPECT_EQ(std::memcmp(&s.mode, &want, sizeof(want)), 0);
		EXPECT_EQ(s.connectors, std::vector<uint32_t>{hdmi2});
	}
	int count(const std::string &ioctl)
	{
		const auto calls = fake().calls(card);
		return int(std::count(calls.begin(), calls.end(), ioctl));
	}

	int card = 0;
	uint32_t hdmi2 = 0, crtc1 = 0;
};

/* A grey image that differs in every pixel of a row and from row to row. */
std::vector<uint8_t> greyPattern(uint32_t w, uint32_t h)
{
	std::vector<uint8_t> p(size_t(w) * h);
	for (uint32_t y = 0; y < h; ++y)
		for (uint32_t x = 0; x < w; ++x)
			p[size_t(y) * w + x] = uint8_t((x * 7 + y * 3) & 0xff);
	return p;
}

/* Bytes of an XRGB8888 pixel in memory (little endian): B, G, R, X. */
struct Rgb {
	uint8_t r, g, b;
	bool operator==(const Rgb &o) const { return r == o.r && g == o.g && b == o.b; }
};
Rgb rgbAt(const FakeDrmUapi::Scanout &s, uint32_t x, uint32_t y)
{
	const uint8_t *p = s.bytes.data() + size_t(y) * s.pitch + size_t(x) * 4;
	return {p[2], p[1], p[0]};
}

} // namespace

TEST_F(DrmUapi, ChoosesTheConnectedConnectorItsCrtcAndPreferredModeAndRestores)
{
	{
		auto p = projector();
		ASSERT_EQ(p->open(), 0) << p->lastError();
		EXPECT_EQ(p->connectorName(), "HDMI-A-2"); // HDMI-A-1 is unplugged
		EXPECT_EQ(p->crtcId(), crtc1);             // the CRTC driving it now
		EXPECT_EQ(p->mode().width, 1920u);
		EXPECT_EQ(p->mode().height, 1080u);
		EXPECT_NEAR(p->mode().refreshHz, 148500e3 / (2200.0 * 1125.0), 1e-9);

		/* What the kernel was told: the connector, the kernel's own mode struct, our buffer. */
		const auto s = fake().crtc(card, crtc1);
		const auto want = hdmiModes()[0];
		EXPECT_TRUE(s.modeValid);
		EXPECT_EQ(std::memcmp(&s.mode, &want, sizeof(want)), 0);
		EXPECT_EQ(s.connectors, std::vector<uint32_t>{hdmi2});
		EXPECT_NE(s.fbId, fake().consoleFb(card));
		EXPECT_EQ(fake().liveDumbBuffers(), 2);
		EXPECT_EQ(fake().liveClientFbs(), 2);

		/* The screen is black (the console's blue is gone) at every pixel. */
		const auto out = fake().scanout(card, crtc1);
		ASSERT_EQ(out.width, 1920u);
		ASSERT_EQ(out.format, uint32_t(DRM_FORMAT_XRGB8888));
		size_t lit = 0;
		for (uint32_t y = 0; y < out.height; ++y)
			for (uint32_t x = 0; x < out.width; ++x)
				lit += !(rgbAt(out, x, y) == Rgb{0, 0, 0});
		EXPECT_EQ(lit, 0u);
	}
	expectConsoleShown();
	expectNothingLeft();
}

TEST_F(DrmUapi, ModesByRequestAndTheirRefreshFromTheTimings)
{
	ProjectorConfig c;
	c.mode = "1920x1080@59.94";
	auto p = projector(c);
	ASSERT_EQ(p->open(), 0) << p->lastError();
	EXPECT_NEAR(p->mode().refreshHz, 148352e3 / (2200.0 * 1125.0), 1e-9);
	auto s = fake().crtc(card, crtc1);
	auto want = hdmiModes()[1];
	EXPECT_EQ(std::memcmp(&s.mode, &want, sizeof(want)), 0);
	p->close();

	c.mode = "1366x768";
	auto q = projector(c);
	ASSERT_EQ(q->open(), 0) << q->lastError();
	s = fake().crtc(card, crtc1);
	want = hdmiModes()[3];
	EXPECT_EQ(std::memcmp(&s.mode, &want, sizeof(want)), 0);
	EXPECT_EQ(fake().scanout(card, crtc1).pitch, 5504u); // 1366 x 4 = 5464 rounded to vc4's 64
	q->close();

	c.mode = "800x600";
	auto r = projector(c);
	EXPECT_EQ(r->open(), -EINVAL);
	EXPECT_NE(r->lastError().find("1366x768@59.79"), std::string::npos) << r->lastError();
	expectConsoleShown();
	expectNothingLeft();
}

TEST_F(DrmUapi, PatternPixelsAreWhatTheCrtcScansOut)
{
	ProjectorConfig c;
	c.mode = "1366x768"; // a pitch (5504) wider than a row of pixels (5464)
	auto p = projector(c);
	ASSERT_EQ(p->open(), 0) << p->lastError();
	const uint32_t firstFb = fake().crtc(card, crtc1).fbId;

	/* A grey 1024x768 pattern: centred, columns 171..1194, black either side. */
	const auto grey = greyPattern(1024, 768);
	int64_t at = 0;
	ASSERT_EQ(p->show({1024, 768, PixelFormat::Grey8, 1024, grey.data()}, at), 0) << p->lastError();
	auto out = fake().scanout(card, crtc1);
	EXPECT_NE(out.fbId, firstFb); // the back buffer was flipped in
	ASSERT_EQ(out.width, 1366u);
	size_t wrong = 0;
	for (uint32_t y = 0; y < 768; ++y)
		for (uint32_t x = 0; x < 1366; ++x) {
			const bool inside = x >= 171 && x < 171 + 1024;
			const uint8_t g = inside ? grey[size_t(y) * 1024 + (x - 171)] : 0;
			wrong += !(rgbAt(out, x, y) == Rgb{g, g, g});
		}
	EXPECT_EQ(wrong, 0u);

	/* An RGB pattern larger than the screen: cropped about the centre (17 columns, 16 rows off
	 * each side), red, green and blue where XRGB8888 keeps them. */
	const uint32_t w = 1400, h = 800;
	std::vector<uint8_t> rgb(size_t(w) * h * 3);
	for (uint32_t y = 0; y < h; ++y)
		for (uint32_t x = 0; x < w; ++x) {
			uint8_t *px = &rgb[(size_t(y) * w + x) * 3];
			px[0] = uint8_t(x);
			px[1] = uint8_t(y);
			px[2] = uint8_t(x ^ y);
		}
	ASSERT_EQ(p->show({w, h, PixelFormat::Rgb8, w * 3, rgb.data()}, at), 0) << p->lastError();
	out = fake().scanout(card, crtc1);
	EXPECT_EQ(out.fbId, firstFb); // the buffers alternate
	wrong = 0;
	for (uint32_t y = 0; y < 768; ++y)
		for (uint32_t x = 0; x < 1366; ++x) {
			const uint8_t *px = &rgb[(size_t(y + 16) * w + x + 17) * 3];
			wrong += !(rgbAt(out, x, y) == Rgb{px[0], px[1], px[2]});
		}
	EXPECT_EQ(wrong, 0u);
	p->close();
	expectNothingLeft();
}

TEST_F(DrmUapi, TheFlipEventsVblankIsTheShownTime)
{
	auto p = projector();
	ASSERT_EQ(p->open(), 0) << p->lastError();
	const int64_t period = int64_t(2200) * 1125 * 1'000'000 / 148500; // 16.667 ms
	const auto grey = greyPattern(1920, 1080);
	std::vector<int64_t> shown;
	for (int i = 0; i < 4; ++i) {
		if (i == 3)
			p->setLatencyNs(23'000'000); // the projector's own lag, as measured on the rig
		const int64_t before = monotonicNowNs();
		int64_t at = 0;
		ASSERT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, grey.data()}, at), 0) << p->lastError();
		const auto f = fake().flips(card).back();
		ASSERT_GT(f.vblankNs, 0);
		/* The event carries the vblank in microseconds; the flip landed on the next vblank. */
		EXPECT_EQ(at, f.vblankNs / 1000 * 1000 + (i == 3 ? 23'000'000 : 0));
		EXPECT_GT(f.vblankNs, f.queuedNs);
		EXPECT_LE(f.vblankNs - f.queuedNs, period);
		EXPECT_GE(f.vblankNs, before);
		shown.push_back(f.vblankNs);
	}
	/* On the mode's vblank grid: whole refresh periods apart. */
	for (size_t i = 1; i < shown.size(); ++i) {
		const double periods = double(shown[i] - shown[i - 1]) / double(period);
		EXPECT_NEAR(periods, std::round(periods), 1e-3) << i;
		EXPECT_GE(std::round(periods), 1.0);
	}
	EXPECT_EQ(p->strayEvents(), 0u);
}

TEST_F(DrmUapi, WithoutMonotonicTimestampsTheEventsArrivalIsTheShownTime)
{
	fake().reset();
	auto spec = vc4Card();
	spec.monotonic = false; // a kernel before 4.15 booted with drm.timestamp_monotonic=0
	card = fake().addCard(spec);
	auto p = projector();
	ASSERT_EQ(p->open(), 0) << p->lastError();
	const auto grey = greyPattern(1920, 1080);
	int64_t at = 0;
	ASSERT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, grey.data()}, at), 0) << p->lastError();
	const int64_t after = monotonicNowNs();
	const auto f = fake().flips(card).back();
	EXPECT_GE(at, f.eventNs); // read after the fake wrote it, not the wall-clock stamp
	EXPECT_LE(at, after);
}

TEST_F(DrmUapi, BusyFlipsAreAskedAgainThenReported)
{
	auto p = projector();
	ASSERT_EQ(p->open(), 0) << p->lastError();
	const auto grey = greyPattern(1920, 1080);
	int64_t at = 0;

	/* Two EBUSY (the mode set's commit not finished yet): the third try flips. */
	fake().busyFlips = 2;
	ASSERT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, grey.data()}, at), 0) << p->lastError();
	EXPECT_EQ(count("PAGE_FLIP"), 3);
	ASSERT_EQ(fake().flips(card).size(), 1u);
	EXPECT_EQ(at, fake().flips(card).back().vblankNs / 1000 * 1000);
	EXPECT_EQ(rgbAt(fake().scanout(card, crtc1), 960, 540), (Rgb{uint8_t((960 * 7 + 540 * 3) & 0xff),
								     uint8_t((960 * 7 + 540 * 3) & 0xff),
								     uint8_t((960 * 7 + 540 * 3) & 0xff)}));

	/* Busy for good: one clear error after the flip timeout, not a hang. */
	fake().busyFlips = 1'000'000;
	const int64_t t0 = monotonicNowNs();
	EXPECT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, grey.data()}, at), -EBUSY);
	const double took = seconds(monotonicNowNs() - t0);
	EXPECT_GE(took, 0.99);
	EXPECT_LT(took, 3.0);
	EXPECT_NE(p->lastError().find("page flip: EBUSY"), std::string::npos) << p->lastError();
	EXPECT_NE(p->lastError().find("1000 ms"), std::string::npos) << p->lastError();

	/* And the projector goes on once the CRTC is free. */
	fake().busyFlips = 0;
	ASSERT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, grey.data()}, at), 0) << p->lastError();
	EXPECT_EQ(fake().flips(card).size(), 2u);
	p->close();
	expectConsoleShown();
	expectNothingLeft();
}

TEST_F(DrmUapi, ADisconnectedConnectorIsRefusedAndNothingChanged)
{
	ProjectorConfig c;
	c.connector = "HDMI-A-1";
	auto p = projector(c);
	EXPECT_EQ(p->open(), -ENODEV);
	EXPECT_NE(p->lastError().find("connector HDMI-A-1 not connected (HDMI-A-1 disconnected, HDMI-A-2 connected)"),
		  std::string::npos)
		<< p->lastError();
	EXPECT_EQ(count("SETCRTC"), 0);
	EXPECT_EQ(count("CREATE_DUMB"), 0);
	expectConsoleShown();
	expectNothingLeft();

	fake().reset();
	auto spec = vc4Card();
	spec.connectors[1].connection = test::kDisconnected; // the projector's cable pulled
	spec.connectors[1].currentCrtc = -1;
	card = fake().addCard(spec);
	auto q = projector();
	EXPECT_EQ(q->open(), -ENODEV);
	EXPECT_NE(q->lastError().find("no connected display (HDMI-A-1 disconnected, HDMI-A-2 disconnected)"),
		  std::string::npos)
		<< q->lastError();
	expectNothingLeft();
}

TEST_F(DrmUapi, AnotherDrmMasterAtOpen)
{
	fake().giveMasterAway(card); // a desktop holds the display
	auto p = projector();
	EXPECT_EQ(p->open(), -EBUSY); // not SET_MASTER's EACCES, nor drmIsMaster's
	EXPECT_NE(p->lastError().find("another program is DRM master"), std::string::npos) << p->lastError();
	EXPECT_EQ(count("GETRESOURCES"), 0);
	expectConsoleShown();
	expectNothingLeft();

	fake().setPermissionDenied(card, true); // not in the video group
	auto q = projector();
	EXPECT_EQ(q->open(), -EACCES);
	EXPECT_NE(q->lastError().find("video group"), std::string::npos) << q->lastError();
}

TEST_F(DrmUapi, MasterLostBeforeTheModeSetFailsTheOpenCleanly)
{
	fake().beforeIoctl = [this](const std::string &name) {
		if (name == "SETCRTC")
			fake().giveMasterAway(card); // logind hands the display to another session
	};
	auto p = projector();
	EXPECT_EQ(p->open(), -EACCES);
	EXPECT_NE(p->lastError().find("setting HDMI-A-2 to 1920x1080: EACCES"), std::string::npos) << p->lastError();
	EXPECT_NE(p->lastError().find("no longer DRM master"), std::string::npos) << p->lastError();
	fake().beforeIoctl = nullptr;
	expectConsoleShown(); // nothing was set
	expectNothingLeft();  // both buffers, framebuffers and mappings freed
}

TEST_F(DrmUapi, MasterLostBetweenShows)
{
	auto p = projector();
	ASSERT_EQ(p->open(), 0) << p->lastError();
	const auto grey = greyPattern(1920, 1080);
	int64_t at = 0;
	ASSERT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, grey.data()}, at), 0);
	fake().giveMasterAway(card);
	EXPECT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, grey.data()}, at), -EACCES);
	EXPECT_NE(p->lastError().find("page flip: EACCES"), std::string::npos) << p->lastError();
	EXPECT_NE(p->lastError().find("no longer DRM master"), std::string::npos) << p->lastError();
	p->close(); // the restore is refused (EACCES) but the buffers are freed all the same
	expectNothingLeft();
}

TEST_F(DrmUapi, AFlipEventThatNeverComesTimesOutAndTheNextShowRecovers)
{
	auto p = projector();
	ASSERT_EQ(p->open(), 0) << p->lastError();
	const auto grey = greyPattern(1920, 1080);
	std::vector<uint8_t> white(size_t(1920) * 1080, 255);
	int64_t at = 0;

	fake().setVblanks(card, false); // the display stops answering
	const int64_t t0 = monotonicNowNs();
	EXPECT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, grey.data()}, at), -ETIMEDOUT);
	const double took = seconds(monotonicNowNs() - t0);
	EXPECT_GE(took, 0.99);
	EXPECT_LT(took, 3.0);
	EXPECT_NE(p->lastError().find("no page-flip event within 1000 ms"), std::string::npos) << p->lastError();

	/* It answers again: the stuck flip lands first, then the white one goes to the other buffer. */
	fake().setVblanks(card, true);
	ASSERT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, white.data()}, at), 0) << p->lastError();
	const auto flips = fake().flips(card);
	ASSERT_EQ(flips.size(), 2u);
	EXPECT_NE(flips[0].fbId, flips[1].fbId);
	EXPECT_EQ(at, flips[1].vblankNs / 1000 * 1000);
	EXPECT_EQ(rgbAt(fake().scanout(card, crtc1), 100, 100), (Rgb{255, 255, 255}));

	/* Stuck again at close: close waits at most the flip timeout, then frees everything. */
	fake().setVblanks(card, false);
	EXPECT_EQ(p->show({1920, 1080, PixelFormat::Grey8, 1920, grey.data()}, at), -ETIMEDOUT);
	const int64_t t1 = monotonicNowNs();
	p->close();
	EXPECT_LT(seconds(monotonicNowNs() - t1), 3.0);
	expectNothingLeft();
}

TEST_F(DrmUapi, RenderOnlyCardsAreListedAsSuchAndTheDisplayCardIsChosen)
{
	fake().reset();
	FakeDrmUapi::CardSpec v3d;
	v3d.name = "card0";
	v3d.driver = "v3d";
	v3d.modeset = false;
	fake().addCard(v3d);
	card = fake().addCard(vc4Card("card1"));

	auto cards = listDrmCards();
	ASSERT_TRUE(cards) << cards.message();
	ASSERT_EQ(cards->size(), 2u);
	const auto &c0 = (*cards)[0];
	EXPECT_EQ(c0.path, "/dev/dri/card0");
	EXPECT_EQ(c0.driver, "v3d");
	EXPECT_NE(c0.error.find("no KMS (EOPNOTSUPP"), std::string::npos) << c0.error;
	const auto &c1 = (*cards)[1];
	EXPECT_EQ(c1.driver, "vc4");
	EXPECT_EQ(c1.error, "");
	ASSERT_EQ(c1.connectors.size(), 2u);
	EXPECT_EQ(c1.connectors[0].name, "HDMI-A-1");
	EXPECT_FALSE(c1.connectors[0].connected);
	EXPECT_TRUE(c1.connectors[0].modes.empty());
	const auto &hdmi = c1.connectors[1];
	EXPECT_EQ(hdmi.name, "HDMI-A-2");
	EXPECT_TRUE(hdmi.connected);
	ASSERT_EQ(hdmi.modes.size(), 5u);
	EXPECT_TRUE(hdmi.modes[0].preferred);
	EXPECT_FALSE(hdmi.modes[1].preferred);
	EXPECT_NEAR(hdmi.modes[3].refreshHz, 85500e3 / (1792.0 * 798.0), 1e-9);
	EXPECT_NEAR(hdmi.modes[4].refreshHz, 2 * 74250e3 / (2200.0 * 1125.0), 1e-9); // interlaced: fields
	EXPECT_EQ(hdmi.crtcs.front(), crtc1); // the one driving it now first
	EXPECT_EQ(hdmi.crtcs.size(), 2u);

	const auto section = formatDrmInventory(cards);
	EXPECT_EQ(section.preferred, "drm:/dev/dri/card1"); // not the v3d render node
	EXPECT_TRUE(section.missing.empty());

	auto p = projector({}, "/dev/dri/card0");
	EXPECT_EQ(p->open(), -ENOTSUP);
	EXPECT_NE(p->lastError().find("render-only"), std::string::npos) << p->lastError();
	expectNothingLeft();
}

TEST_F(DrmUapi, TheFactorysDrmProjectorDrivesTheCard)
{
	ProjectorConfig c;
	c.device = "drm:card1";
	c.mode = "1280x720";
	auto made = createProjector(c);
	ASSERT_TRUE(made) << made.message();
	auto &p = *made.value();
	ASSERT_EQ(p.open(), 0) << p.lastError();
	EXPECT_EQ(p.mode().width, 1280u);
	int64_t at = 0;
	ASSERT_EQ(p.blank(at), 0) << p.lastError();
	EXPECT_EQ(at, fake().flips(card).back().vblankNs / 1000 * 1000);
	p.close();
	expectConsoleShown();
	expectNothingLeft();
}
