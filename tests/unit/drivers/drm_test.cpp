#include <cerrno>
#include <deque>

#include <gtest/gtest.h>

#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/drm/drm_projector.h"

using namespace relicscan::drivers;

namespace {

/* A scripted card: connectors, buffers in memory, flips answered by events it makes up. */
struct FakeCard {
	std::vector<DrmConnectorInfo> connectors;
	bool monotonic = true;
	int openError = 0;
	int flipError = 0;
	bool answerFlips = true;  // queue an event for each flip
	int64_t vblankNs = 16'666'667;
	int64_t now = 5'000'000'000;
	std::deque<DrmFlipEvent> events;
	uint32_t vblank = 100;

	/* What happened. */
	std::vector<std::string> log;
	std::vector<std::vector<uint8_t>> memory;
	uint32_t setCrtcFb = 0;
	DrmMode setMode;
	uint32_t lastFlipFb = 0;
	int flips = 0;
	int restored = 0;
	int destroyed = 0;
	bool closed = false;
};

class FakeDrm : public DrmBackend
{
public:
	explicit FakeDrm(std::shared_ptr<FakeCard> c) : c_(std::move(c)) {}

	int open(const std::string &path) override
	{
		c_->log.push_back("open " + path);
		return c_->openError ? -c_->openError : 0;
	}
	void close() override
	{
		c_->log.push_back("close");
		c_->closed = true;
	}
	bool monotonicTimestamps() override { return c_->monotonic; }
	int connectors(std::vector<DrmConnectorInfo> &out) override
	{
		out = c_->connectors;
		return 0;
	}
	int saveCrtc(uint32_t crtc) override
	{
		c_->log.push_back("save " + std::to_string(crtc));
		return 0;
	}
	int restoreCrtc(uint32_t crtc, uint32_t conn) override
	{
		c_->log.push_back("restore " + std::to_string(crtc) + " " + std::to_string(conn));
		++c_->restored;
		return 0;
	}
	int createBuffer(uint32_t w, uint32_t h, DrmBuffer &b) override
	{
		c_->memory.emplace_back(size_t(w * 4 + 64) * h, 0xee);
		b.width = w;
		b.height = h;
		b.pitch = w * 4 + 64;
		b.size = c_->memory.back().size();
		b.handle = uint32_t(c_->memory.size());
		b.fbId = 40 + b.handle;
		b.map = c_->memory.back().data();
		return 0;
	}
	void destroyBuffer(DrmBuffer &b) override
	{
		++c_->destroyed;
		b = {};
	}
	int setCrtc(uint32_t crtc, uint32_t fb, uint32_t conn, const DrmMode &mode) override
	{
		c_->log.push_back("setcrtc " + std::to_string(crtc) + " fb " + std::to_string(fb) + " conn " +
				  std::to_string(conn) + " " + mode.name);
		c_->setCrtcFb = fb;
		c_->setMode = mode;
		return 0;
	}
	int pageFlip(uint32_t, uint32_t fb, uint64_t userData) override
	{
		if (c_->flipError)
			return -c_->flipError;
		++c_->flips;
		c_->lastFlipFb = fb;
		if (c_->answerFlips) {
			/* the flip lands on the next vblank */
			const int64_t next = (c_->now / c_->vblankNs + 1) * c_->vblankNs;
			c_->events.push_back({userData, ++c_->vblank, next});
		}
		return 0;
	}
	int waitFlip(int timeoutMs, DrmFlipEvent &ev) override
	{
		if (c_->events.empty()) {
			c_->now += int64_t(timeoutMs) * kNsPerMs;
			return -ETIMEDOUT;
		}
		ev = c_->events.front();
		c_->events.pop_front();
		c_->now = std::max(c_->now, ev.timestampNs);
		return 0;
	}
	int64_t nowNs() override { return c_->now; }

private:
	std::shared_ptr<FakeCard> c_;
};

DrmMode mode(uint32_t w, uint32_t h, double hz, bool preferred, int index)
{
	return {w, h, hz, preferred, std::to_string(w) + "x" + std::to_string(h), index};
}

std::shared_ptr<FakeCard> card()
{
	auto c = std::make_shared<FakeCard>();
	DrmConnectorInfo dsi{31, "DSI-1", false, {mode(800, 480, 60, true, 0)}, {90}};
	DrmConnectorInfo hdmi{32, "HDMI-A-1", true,
			      {mode(1920, 1080, 60, false, 0), mode(1280, 720, 60, true, 1),
			       mode(1280, 720, 50, false, 2), mode(64, 32, 60, false, 3)},
			      {91, 92}};
	c->connectors = {dsi, hdmi};
	return c;
}

uint32_t pixel(const FakeCard &c, size_t buffer, uint32_t pitch, uint32_t x, uint32_t y)
{
	return reinterpret_cast<const uint32_t *>(c.memory[buffer].data() + size_t(y) * pitch)[x];
}

} // namespace

TEST(DrmModeChoice, PreferredSizedAndRated)
{
	std::vector<DrmMode> m = {mode(1920, 1080, 60, false, 0), mode(1920, 1080, 30, false, 1),
				  mode(1280, 720, 59.94, true, 2), mode(1280, 720, 50, false, 3)};
	EXPECT_EQ(chooseDrmMode(m, "")->index, 2);
	EXPECT_EQ(chooseDrmMode(m, "1920x1080")->index, 0);      // highest refresh of that size
	EXPECT_EQ(chooseDrmMode(m, "1280x720")->index, 2);       // the preferred one of that size
	EXPECT_EQ(chooseDrmMode(m, "1280x720@50")->index, 3);
	EXPECT_EQ(chooseDrmMode(m, "1280x720@60")->index, 2);    // 59.94 is within 0.5 Hz
	auto none = chooseDrmMode(m, "1024x768");
	EXPECT_EQ(none.error(), -EINVAL);
	EXPECT_NE(none.message().find("1280x720@59.94"), std::string::npos) << none.message();
	EXPECT_EQ(chooseDrmMode(m, "1280x720@75").error(), -EINVAL);
	EXPECT_EQ(chooseDrmMode(m, "big").error(), -EINVAL);
	EXPECT_EQ(chooseDrmMode({}, "").error(), -ENODEV);
	std::vector<DrmMode> noPref = {mode(1024, 768, 60, false, 0), mode(800, 600, 60, false, 1)};
	EXPECT_EQ(chooseDrmMode(noPref, "")->index, 0);
}

TEST(DrmBlit, CentredGreyAndCroppedColour)
{
	/* a 2x2 grey image on a 4x4 screen: at (1..2, 1..2) */
	const uint8_t grey[4] = {10, 20, 30, 40};
	std::vector<uint8_t> screen(4 * 20, 0x55);
	blitToXrgb({2, 2, PixelFormat::Grey8, 2, grey}, screen.data(), 4, 4, 20);
	auto px = [&](uint32_t x, uint32_t y) { return reinterpret_cast<uint32_t *>(screen.data() + y * 20)[x]; };
	EXPECT_EQ(px(0, 0), 0u);
	EXPECT_EQ(px(1, 1), 0xff0a0a0au);
	EXPECT_EQ(px(2, 1), 0xff141414u);
	EXPECT_EQ(px(1, 2), 0xff1e1e1eu);
	EXPECT_EQ(px(3, 3), 0u);
	EXPECT_EQ(screen[16], 0x55); // the pitch padding is not written

	/* a 4x1 RGB image on a 2x1 screen: its middle two pixels */
	const uint8_t rgb[12] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
	std::vector<uint8_t> small(8, 0);
	blitToXrgb({4, 1, PixelFormat::Rgb8, 12, rgb}, small.data(), 2, 1, 8);
	EXPECT_EQ(reinterpret_cast<uint32_t *>(small.data())[0], 0xff040506u);
	EXPECT_EQ(reinterpret_cast<uint32_t *>(small.data())[1], 0xff070809u);
}

TEST(DrmProjector, OpensTheConnectedDisplayAndRestoresOnClose)
{
	auto c = card();
	{
		DrmProjector p("/dev/dri/card0", {}, std::make_unique<FakeDrm>(c));
		ASSERT_EQ(p.open(), 0) << p.lastError();
		EXPECT_EQ(p.connectorName(), "HDMI-A-1"); // DSI-1 is disconnected
		EXPECT_EQ(p.mode().width, 1280u);          // its preferred mode
		EXPECT_EQ(p.crtcId(), 91u);
		EXPECT_EQ(c->setCrtcFb, 41u);
		ASSERT_EQ(c->memory.size(), 2u);
		EXPECT_EQ(pixel(*c, 0, 1280 * 4 + 64, 640, 360), 0u); // cleared to black
	}
	std::vector<std::string> expected = {"open /dev/dri/card0", "save 91", "setcrtc 91 fb 41 conn 32 1280x720",
					     "restore 91 32", "close"};
	EXPECT_EQ(c->log, expected);
	EXPECT_EQ(c->destroyed, 2);
}

TEST(DrmProjector, ConfiguredConnectorAndMode)
{
	auto c = card();
	ProjectorConfig config;
	config.connector = "HDMI-A-1";
	config.mode = "1280x720@50";
	DrmProjector p("/dev/dri/card0", config, std::make_unique<FakeDrm>(c));
	ASSERT_EQ(p.open(), 0);
	EXPECT_EQ(c->setMode.index, 2);
	EXPECT_DOUBLE_EQ(p.mode().refreshHz, 50.0);

	auto c2 = card();
	config.connector = "DSI-1";
	DrmProjector q("/dev/dri/card0", config, std::make_unique<FakeDrm>(c2));
	EXPECT_EQ(q.open(), -ENODEV);
	EXPECT_NE(q.lastError().find("DSI-1 not connected"), std::string::npos) << q.lastError();
	EXPECT_TRUE(c2->closed);
	EXPECT_EQ(c2->restored, 0); // nothing was changed

	auto c3 = card();
	for (auto &conn : c3->connectors)
		conn.connected = false;
	DrmProjector r("/dev/dri/card0", {}, std::make_unique<FakeDrm>(c3));
	EXPECT_EQ(r.open(), -ENODEV);
	EXPECT_NE(r.lastError().find("HDMI-A-1 disconnected"), std::string::npos) << r.lastError();

	auto c4 = card();
	c4->openError = EBUSY;
	DrmProjector s("/dev/dri/card0", {}, std::make_unique<FakeDrm>(c4));
	EXPECT_EQ(s.open(), -EBUSY);
	EXPECT_NE(s.lastError().find("DRM master"), std::string::npos);
}

TEST(DrmProjector, FlipsAlternateAndReportTheVblank)
{
	auto c = card();
	ProjectorConfig config;
	config.mode = "64x32";
	DrmProjector p("/dev/dri/card0", config, std::make_unique<FakeDrm>(c));
	ASSERT_EQ(p.open(), 0);
	std::vector<uint8_t> white(64 * 32, 255);
	int64_t at = 0;
	const int64_t before = c->now;
	ASSERT_EQ(p.show({64, 32, PixelFormat::Grey8, 64, white.data()}, at), 0);
	EXPECT_EQ(c->lastFlipFb, 42u); // the back buffer
	EXPECT_EQ(at, (before / c->vblankNs + 1) * c->vblankNs);
	EXPECT_EQ(pixel(*c, 1, 64 * 4 + 64, 10, 10), 0xffffffffu);
	EXPECT_EQ(pixel(*c, 0, 64 * 4 + 64, 10, 10), 0u); // the front one untouched
	int64_t at2 = 0;
	ASSERT_EQ(p.blank(at2), 0);
	EXPECT_EQ(c->lastFlipFb, 41u);
	EXPECT_GT(at2, at);
	EXPECT_EQ(pixel(*c, 0, 64 * 4 + 64, 10, 10), 0xff000000u);
	ASSERT_EQ(p.show({64, 32, PixelFormat::Grey8, 64, white.data()}, at), 0);
	EXPECT_EQ(c->lastFlipFb, 42u);
	EXPECT_EQ(c->flips, 3);
}

TEST(DrmProjector, StrayEventsSkippedAndMissingOnesTimeOut)
{
	auto c = card();
	ProjectorConfig config;
	config.mode = "64x32";
	DrmProjector p("/dev/dri/card0", config, std::make_unique<FakeDrm>(c));
	ASSERT_EQ(p.open(), 0);
	std::vector<uint8_t> img(64 * 32, 7);
	int64_t at = 0;
	c->events.push_back({999, 1, c->now - 1000}); // an old, unrelated event
	ASSERT_EQ(p.show({64, 32, PixelFormat::Grey8, 64, img.data()}, at), 0);
	EXPECT_EQ(p.strayEvents(), 1u);

	c->answerFlips = false;
	const int64_t t0 = c->now;
	EXPECT_EQ(p.show({64, 32, PixelFormat::Grey8, 64, img.data()}, at), -ETIMEDOUT);
	EXPECT_EQ(c->now - t0, int64_t(DrmProjector::kFlipTimeoutMs) * kNsPerMs);
	EXPECT_NE(p.lastError().find("no page-flip event"), std::string::npos);

	/* the late event arrives: the next show waits for it first, then flips the other buffer */
	c->answerFlips = true;
	c->events.push_back({2, 7, c->now + 1}); // for the second flip
	const uint32_t stuckFb = c->lastFlipFb;
	ASSERT_EQ(p.show({64, 32, PixelFormat::Grey8, 64, img.data()}, at), 0);
	EXPECT_NE(c->lastFlipFb, stuckFb);

	c->flipError = ENODEV;
	EXPECT_EQ(p.show({64, 32, PixelFormat::Grey8, 64, img.data()}, at), -ENODEV);
	EXPECT_NE(p.lastError().find("display gone"), std::string::npos);
	p.close();
	EXPECT_EQ(c->restored, 1);
}

TEST(DrmProjector, NonMonotonicTimestampsUseArrival)
{
	auto c = card();
	c->monotonic = false;
	ProjectorConfig config;
	config.mode = "64x32";
	DrmProjector p("/dev/dri/card0", config, std::make_unique<FakeDrm>(c));
	ASSERT_EQ(p.open(), 0);
	std::vector<uint8_t> img(64 * 32, 7);
	c->events.push_back({1, 1, 123}); // a realtime-clock stamp, not comparable
	c->answerFlips = false;
	int64_t at = 0;
	ASSERT_EQ(p.show({64, 32, PixelFormat::Grey8, 64, img.data()}, at), 0);
	EXPECT_EQ(at, c->now);
}
