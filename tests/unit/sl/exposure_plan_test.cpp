/* Exposure per relic and HDR bracketing, the pure parts (sl/exposure_plan.h), against a linear
 * sensor the test states. */
#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "relicscan/sl/exposure_plan.h"
#include "relicscan/sl/pattern_set.h"

using namespace relicscan;

namespace
{

/* A linear sensor over a relic whose pixel i reflects radiance[i] (DN per microsecond at gain 1).
 */
struct LinearSensor {
	std::vector<double> radiance;
	int width = 100, height = 100;
	sl::Image frame(const sl::ExposureSetting &e, double ambient = 0.0) const
	{
		sl::Image img(width, height, 1);
		for (size_t i = 0; i < radiance.size(); ++i)
			img.data[i] = static_cast<uint8_t>(
			    std::min(255.0, std::round((radiance[i] + ambient) * e.scale())));
		return img;
	}
};

LinearSensor rampRelic(double lo, double hi)
{
	LinearSensor s;
	s.radiance.resize(static_cast<size_t>(s.width) * s.height);
	for (size_t i = 0; i < s.radiance.size(); ++i)
		s.radiance[i] = lo
		    + (hi - lo) * static_cast<double>(i)
			/ static_cast<double>(s.radiance.size() - 1);
	return s;
}

} // namespace

TEST(ExposurePlan, MeasuresTheMaskOnly)
{
	sl::Image white(10, 10, 1, 255), black(10, 10, 1, 0);
	std::vector<uint8_t> mask(100, 0);
	for (int i = 0; i < 50; ++i) { // inside: white 100..149, black 90 (modulation 10..59)
		mask[static_cast<size_t>(i)] = 1;
		white.data[static_cast<size_t>(i)] = static_cast<uint8_t>(100 + i);
		black.data[static_cast<size_t>(i)] = 90;
	}
	const sl::MaskLevels m = sl::measureMask(white, black, mask, 250, 40);
	EXPECT_EQ(m.pixels, 50u);
	EXPECT_EQ(m.whiteP99, 148.0); // rank floor(0.99 * 49) = 48 of 100..149
	EXPECT_EQ(m.saturatedFraction, 0.0); // the 255s are outside
	EXPECT_DOUBLE_EQ(m.lowModulationFraction, 30.0 / 50.0); // modulation 10..39
	EXPECT_EQ(m.modulationP05, 12.0);
}

TEST(ExposurePlan, MeteringPutsTheWhitesP99JustUnderSaturation)
{
	const sl::ExposureLimits lim;
	const LinearSensor relic = rampRelic(0.001, 0.02); // DN/us: p99 at 10 ms is 198
	for (double start : {200.0, 10000.0, 60000.0}) { // dark, about right, saturated
		sl::ExposureSetting e {start, 1.0};
		int steps = 0;
		for (; steps < 6; ++steps) {
			const sl::MaskLevels m = sl::measureMask(
			    relic.frame(e), sl::Image(100, 100, 1, 0), {}, 250, 40);
			const sl::MeterStep s = sl::meterStep(e, m, lim);
			if (s.done)
				break;
			e = s.next;
		}
		EXPECT_LT(steps, 6) << start;
		const double p99
		    = sl::measureMask(relic.frame(e), sl::Image(100, 100, 1, 0), {}, 250, 40)
			  .whiteP99;
		EXPECT_GE(p99, 0.92 * lim.targetLevel) << start;
		EXPECT_LT(p99, lim.saturatedLevel) << start;
		EXPECT_EQ(e.gain, 1.0);
	}
}

TEST(ExposurePlan, GainOnlyPastTheLongestExposure)
{
	sl::ExposureLimits lim;
	lim.maxUs = 20000;
	const sl::ExposureSetting a = sl::settingForScale(15000, lim);
	EXPECT_EQ(a.exposureUs, 15000);
	EXPECT_EQ(a.gain, 1.0);
	const sl::ExposureSetting b = sl::settingForScale(50000, lim);
	EXPECT_EQ(b.exposureUs, 20000);
	EXPECT_DOUBLE_EQ(b.gain, 2.5);
	const sl::ExposureSetting c = sl::settingForScale(1e9, lim);
	EXPECT_EQ(c.gain, lim.maxGain);
	/* Metering stops at the limits (a relic too dark for them) and says it is done. */
	const LinearSensor dark = rampRelic(1e-6, 2e-5);
	sl::ExposureSetting e {20000, lim.maxGain};
	const sl::MeterStep s = sl::meterStep(
	    e, sl::measureMask(dark.frame(e), sl::Image(100, 100, 1, 0), {}, 250, 40), lim);
	EXPECT_TRUE(s.done);
}

TEST(ExposurePlan, BracketsWhereTheLevelsNeedThem)
{
	const sl::ExposureLimits lim;
	const sl::ExposureSetting base {5000, 1.0};
	sl::MaskLevels fine;
	fine.pixels = 1000;
	fine.whiteP99 = 230;
	fine.modulationP05 = 60;
	sl::HdrOptions o;
	o.mode = sl::HdrMode::Auto;
	EXPECT_EQ(sl::planBrackets(base, fine, o, lim).exposures.size(), 1u);
	sl::MaskLevels dark = fine;
	dark.lowModulationFraction = 0.2;
	dark.modulationP05 = 10; // lift 2 * 40 / 10 = 8
	sl::BracketPlan p = sl::planBrackets(base, dark, o, lim);
	ASSERT_EQ(p.exposures.size(), 2u);
	EXPECT_EQ(p.base, 1u);
	EXPECT_DOUBLE_EQ(p.exposures[0].exposureUs, 40000);
	sl::MaskLevels bright = fine;
	bright.saturatedFraction = 0.02;
	p = sl::planBrackets(base, bright, o, lim);
	ASSERT_EQ(p.exposures.size(), 2u);
	EXPECT_EQ(p.base, 0u);
	EXPECT_LT(p.exposures[1].scale(), base.scale() / 3.9);
	o.mode = sl::HdrMode::Three;
	p = sl::planBrackets(base, fine, o, lim);
	ASSERT_EQ(p.exposures.size(), 3u);
	EXPECT_EQ(p.base, 1u);
	EXPECT_GT(p.exposures[0].scale(), base.scale());
	EXPECT_LT(p.exposures[2].scale(), base.scale());
	o.mode = sl::HdrMode::Off;
	EXPECT_EQ(sl::planBrackets(base, dark, o, lim).exposures.size(), 1u);
}

TEST(ExposurePlan, FusionTakesTheLongestUnclippedExposurePerPixel)
{
	sl::PatternSetOptions po;
	po.projectorWidth = 64;
	po.projectorHeight = 32;
	const auto ps = sl::makePatternSet(po);
	ASSERT_TRUE(ps.status.ok());
	const sl::PatternSet &set = ps.set;
	const int white = set.indexOf(sl::FrameKind::White);
	const std::vector<int> bracketed = sl::bracketFrames(set);
	EXPECT_EQ(bracketed.size(), 6u); // white, black, 4 phase steps
	for (int i : bracketed) {
		const sl::FrameKind k = set.frame(i).kind;
		EXPECT_TRUE(k == sl::FrameKind::White || k == sl::FrameKind::Black
		    || k == sl::FrameKind::ColumnPhase);
	}
	/* Long exposure (x8) and base; pixel value = frame index + 10 * exposure, white saturated
	 * in the long exposure at x = 10 (and so within 2 px of it). */
	const int w = 20, h = 5, nf = set.frameCount();
	std::vector<std::vector<sl::Image>> brackets(
	    2, std::vector<sl::Image>(static_cast<size_t>(nf)));
	for (int b = 0; b < 2; ++b)
		for (int f = 0; f < nf; ++f)
			if (b == 1
			    || std::find(bracketed.begin(), bracketed.end(), f) != bracketed.end())
				brackets[static_cast<size_t>(b)][static_cast<size_t>(f)]
				    = sl::Image(w, h, 1, static_cast<uint8_t>(f + 100 * (1 - b)));
	brackets[0][static_cast<size_t>(white)].data[2 * w + 10] = 255;
	std::vector<sl::Image> fused;
	std::vector<uint8_t> choice;
	sl::fuseBrackets(brackets, 1, white, 250, fused, choice, 2);
	ASSERT_EQ(fused.size(), static_cast<size_t>(nf));
	for (int y = 0; y < h; ++y)
		for (int x = 0; x < w; ++x) {
			const bool near = std::abs(x - 10) <= 2 && std::abs(y - 2) <= 2;
			EXPECT_EQ(choice[static_cast<size_t>(y * w + x)], near ? 1 : 0)
			    << x << "," << y;
		}
	const int gray = set.indexOf(sl::FrameKind::ColumnBit, 0);
	const int phase = set.indexOf(sl::FrameKind::ColumnPhase, 0);
	EXPECT_EQ(fused[static_cast<size_t>(phase)].at(0, 0), phase + 100); // the long exposure's
	EXPECT_EQ(
	    fused[static_cast<size_t>(phase)].at(10, 2), phase); // the base's by the highlight
	EXPECT_EQ(fused[static_cast<size_t>(gray)].at(0, 0), gray); // Gray bits: always the base's
	/* Colour scaled to the base: the long exposure's value / 8. */
	sl::Image longC(w, h, 3, 160), baseC(w, h, 3, 30);
	const sl::Image c = sl::fuseColour({&longC, &baseC}, choice, {1.0 / 8.0, 1.0});
	EXPECT_EQ(c.at(0, 0, 1), 20);
	EXPECT_EQ(c.at(10, 2, 1), 30);
}

TEST(ExposurePlan, FusionTestsTheBrightestChannelForSaturation)
{
	sl::PatternSetOptions po;
	po.projectorWidth = 64;
	po.projectorHeight = 32;
	const auto ps = sl::makePatternSet(po);
	ASSERT_TRUE(ps.status.ok());
	const sl::PatternSet &set = ps.set;
	const int white = set.indexOf(sl::FrameKind::White);
	const int w = 20, h = 5, nf = set.frameCount();
	/* Long exposure (x4) first, then the base: long white 240 (grey, unclipped), base 60. */
	std::vector<std::vector<sl::Image>> brackets(2, std::vector<sl::Image>(static_cast<size_t>(nf)));
	for (int b = 0; b < 2; ++b)
		for (int f = 0; f < nf; ++f)
			brackets[static_cast<size_t>(b)][static_cast<size_t>(f)] = sl::Image(w, h, 1, 100);
	brackets[0][static_cast<size_t>(white)] = sl::Image(w, h, 1, 240);
	brackets[1][static_cast<size_t>(white)] = sl::Image(w, h, 1, 60);
	/* The long white's brightest channel (a red relic's red) clips at (15, 3) where its grey does not. */
	sl::Image longBrightest(w, h, 1, 245), baseBrightest(w, h, 1, 70);
	longBrightest.data[3 * w + 15] = 255;
	std::vector<sl::Image> fused;
	std::vector<uint8_t> choice;
	/* The grey alone: the long exposure everywhere. */
	sl::fuseBrackets(brackets, 1, white, 250, fused, choice, 1);
	for (uint8_t c : choice)
		ASSERT_EQ(c, 0);
	sl::fuseBrackets(brackets, 1, white, 250, {&longBrightest, &baseBrightest}, fused, choice, 1);
	ASSERT_EQ(choice.size(), static_cast<size_t>(w * h));
	for (int y = 0; y < h; ++y)
		for (int x = 0; x < w; ++x) {
			const bool nearClip = std::abs(x - 15) <= 1 && std::abs(y - 3) <= 1;
			EXPECT_EQ(choice[static_cast<size_t>(y * w + x)], nearClip ? 1 : 0) << x << "," << y;
		}
	EXPECT_EQ(fused[static_cast<size_t>(white)].at(0, 0), 240);
	EXPECT_EQ(fused[static_cast<size_t>(white)].at(15, 3), 60);
	/* A wrong count of saturation images: no fusion. */
	sl::fuseBrackets(brackets, 1, white, 250, {&longBrightest}, fused, choice, 1);
	EXPECT_TRUE(fused.empty());
}
