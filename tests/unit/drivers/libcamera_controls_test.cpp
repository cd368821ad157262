/*
 * The session's libcamera-typed logic on the real libcamera 0.0.3 (no camera needed): the
 * controls a request carries, read back from libcamera's own ControlList, for a camera with
 * every control (the Raspberry Pi pipeline) and one with UVC's six; completion status; the
 * plane layout a buffer must have to be mapped once.
 */
#include <cerrno>

#include <gtest/gtest.h>
#include <libcamera/control_ids.h>

#include "libcamera_controls.h"

using namespace relicscan::drivers;
namespace lc = libcamera;

namespace {

LcControls manualControls()
{
	LcControls c;
	c.exposureUs = 20000;
	c.aeEnable = false;
	c.analogueGain = 2.0f;
	c.awbEnable = false;
	c.colourTempK = 5600;
	c.colourGains = std::pair<float, float>(1.625f, 2.125f);
	c.frameDurationUs = 100000;
	return c;
}

/* The ControlInfoMap the UVC pipeline handler of 0.0.3 builds: only these six, from V4L2's. */
lc::ControlInfoMap uvcControls()
{
	return lc::ControlInfoMap({{&lc::controls::Brightness, lc::ControlInfo(-1.0f, 1.0f, 0.0f)},
				   {&lc::controls::Contrast, lc::ControlInfo(0.5f, 4.0f, 1.0f)},
				   {&lc::controls::Saturation, lc::ControlInfo(0.0f, 2.0f, 1.0f)},
				   {&lc::controls::AeEnable, lc::ControlInfo(false, true, true)},
				   {&lc::controls::ExposureTime, lc::ControlInfo(300, 2047500, 15600)},
				   {&lc::controls::AnalogueGain, lc::ControlInfo(0.5f, 4.0f, 1.0f)}},
				  lc::controls::controls);
}

} // namespace

TEST(LibcameraControls, EveryControlOnACameraThatHasThem)
{
	lc::ControlList list(lc::controls::controls);
	const auto missing = applyLcControls(list, manualControls(), nullptr);
	EXPECT_TRUE(missing.empty());
	EXPECT_EQ(list.size(), 6u);
	EXPECT_EQ(list.get(lc::controls::ExposureTime).value_or(-1), 20000);
	EXPECT_EQ(list.get(lc::controls::AeEnable).value_or(true), false);
	EXPECT_FLOAT_EQ(list.get(lc::controls::AnalogueGain).value_or(0.0f), 2.0f);
	EXPECT_EQ(list.get(lc::controls::AwbEnable).value_or(true), false);
	const auto gains = list.get(lc::controls::ColourGains);
	ASSERT_TRUE(gains);
	EXPECT_FLOAT_EQ((*gains)[0], 1.625f); // red
	EXPECT_FLOAT_EQ((*gains)[1], 2.125f); // blue
	const auto limits = list.get(lc::controls::FrameDurationLimits);
	ASSERT_TRUE(limits);
	EXPECT_EQ((*limits)[0], 100000); // min = max: the rate pinned
	EXPECT_EQ((*limits)[1], 100000);
	/* Metadata only in 0.0.3: never sent. */
	EXPECT_FALSE(list.contains(lc::controls::ColourTemperature.id()));

	/* Nothing set that was not asked for. */
	lc::ControlList none(lc::controls::controls);
	EXPECT_TRUE(applyLcControls(none, {}, nullptr).empty());
	EXPECT_TRUE(none.empty());
}

TEST(LibcameraControls, AUvcCameraGetsOnlyWhatItHas)
{
	const lc::ControlInfoMap uvc = uvcControls();
	lc::ControlList list(uvc);
	const auto missing = applyLcControls(list, manualControls(), &uvc);
	EXPECT_EQ(missing, (std::vector<std::string>{"AwbEnable", "ColourGains", "FrameDurationLimits"}));
	EXPECT_EQ(list.size(), 3u);
	EXPECT_EQ(list.get(lc::controls::ExposureTime).value_or(-1), 20000);
	EXPECT_EQ(list.get(lc::controls::AeEnable).value_or(true), false);
	EXPECT_FLOAT_EQ(list.get(lc::controls::AnalogueGain).value_or(0.0f), 2.0f);
	EXPECT_FALSE(list.contains(lc::controls::FrameDurationLimits.id()));
}

TEST(LibcameraControls, CompletionStatus)
{
	using R = lc::Request;
	using F = lc::FrameMetadata;
	auto o = lcOutcome(R::RequestComplete, F::FrameSuccess);
	EXPECT_FALSE(o.cancelled);
	EXPECT_FALSE(o.error);
	o = lcOutcome(R::RequestComplete, F::FrameError); // a corrupt frame in a complete request
	EXPECT_TRUE(o.cancelled);
	EXPECT_TRUE(o.error);
	o = lcOutcome(R::RequestComplete, F::FrameCancelled);
	EXPECT_TRUE(o.cancelled);
	EXPECT_FALSE(o.error);
	o = lcOutcome(R::RequestCancelled, F::FrameCancelled); // stop() with requests queued
	EXPECT_TRUE(o.cancelled);
	EXPECT_FALSE(o.error);
	o = lcOutcome(R::RequestCancelled, std::nullopt);
	EXPECT_TRUE(o.cancelled);
	o = lcOutcome(R::RequestComplete, std::nullopt);
	EXPECT_FALSE(o.cancelled);
}

TEST(LibcameraControls, PlanesMappedOnce)
{
	/* NV12 1920x1080: Y then CbCr in one dmabuf. */
	auto m = lcMapping({{7, 0, 1920 * 1080}, {7, 1920 * 1080, 1920 * 540}});
	ASSERT_TRUE(m) << m.message();
	EXPECT_EQ(m->length, size_t(1920 * 1620));
	EXPECT_EQ(m->dataOffset, 0u);
	/* A buffer 4096 bytes into its dmabuf: mapped from 0, read from 4096. */
	m = lcMapping({{7, 4096, 640 * 480}});
	ASSERT_TRUE(m);
	EXPECT_EQ(m->length, size_t(4096 + 640 * 480));
	EXPECT_EQ(m->dataOffset, 4096u);
	/* What the converters cannot read. */
	EXPECT_EQ(lcMapping({{7, 0, 1000}, {8, 0, 500}}).error(), -ENOTSUP);   // two dmabufs
	EXPECT_EQ(lcMapping({{7, 0, 1000}, {7, 1024, 500}}).error(), -ENOTSUP); // padded between
	EXPECT_NE(lcMapping({{7, 0, 1000}, {7, 1024, 500}}).message().find("does not follow plane 0"), std::string::npos);
	EXPECT_EQ(lcMapping({}).error(), -EINVAL);
	EXPECT_EQ(lcMapping({{7, 0, 0}}).error(), -EINVAL);
}
