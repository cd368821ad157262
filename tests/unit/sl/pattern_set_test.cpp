#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "relicscan/sl/pattern_set.h"

using namespace relicscan::sl;

TEST(PatternSet, RelicscanLayoutCountsFrames)
{
	auto r = makePatternSet({.projectorWidth = 1280, .projectorHeight = 720, .rows = true, .phaseSteps = 4});
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.set.columnBits(), 11);
	EXPECT_EQ(r.set.rowBits(), 10);
	EXPECT_EQ(r.set.phasePeriodPx(), 16);
	EXPECT_EQ(r.set.frameCount(), 2 + 22 + 20 + 4 + 4);
	EXPECT_EQ(r.set.indexOf(FrameKind::White), 0);
	EXPECT_EQ(r.set.indexOf(FrameKind::ColumnBit, 0, true), 3);
}

TEST(PatternSet, GrayBitsDecodeBackToTheColumn)
{
	auto r = makePatternSet({.projectorWidth = 100, .projectorHeight = 20, .phaseSteps = 0});
	ASSERT_TRUE(r.status.ok());
	const PatternSet &s = r.set;
	for (int x = 0; x < 100; ++x) {
		int bin = 0, code = 0;
		for (int k = 0; k < s.columnBits(); ++k) {
			const int g = s.render(s.indexOf(FrameKind::ColumnBit, k)).at(x, 5) > 0;
			const int gi = s.render(s.indexOf(FrameKind::ColumnBit, k, true)).at(x, 5) > 0;
			EXPECT_NE(g, gi);
			bin ^= g;
			code = code * 2 + bin;
		}
		EXPECT_EQ(code, x);
	}
}

TEST(PatternSet, OpenCvLayoutMatchesGrayCodePatternOrder)
{
	auto r = makePatternSet({.projectorWidth = 1024, .projectorHeight = 768, .layout = PatternLayout::OpenCvGrayCode});
	ASSERT_TRUE(r.status.ok());
	EXPECT_EQ(r.set.frameCount(), 42);
	EXPECT_EQ(r.set.indexOf(FrameKind::ColumnBit, 0, false), 0);
	EXPECT_EQ(r.set.indexOf(FrameKind::ColumnBit, 0, true), 1);
	EXPECT_EQ(r.set.indexOf(FrameKind::RowBit, 0, false), 20);
	EXPECT_EQ(r.set.indexOf(FrameKind::White), 40);
	EXPECT_EQ(r.set.indexOf(FrameKind::Black), 41);
	EXPECT_EQ(r.set.phaseSteps(), 0);
}

TEST(PatternSet, JsonRoundTrip)
{
	auto r = makePatternSet({.projectorWidth = 800, .projectorHeight = 600, .rows = true, .phaseSteps = 6,
				 .phasePeriodPx = 24, .projectorGamma = 2.0});
	ASSERT_TRUE(r.status.ok());
	auto back = patternSetFromJson(r.set.toJson());
	ASSERT_TRUE(back.status.ok());
	EXPECT_EQ(back.set.frameCount(), r.set.frameCount());
	EXPECT_EQ(back.set.phasePeriodPx(), 24);
	EXPECT_DOUBLE_EQ(back.set.options().projectorGamma, 2.0);
}

TEST(PatternSet, RejectsBadOptions)
{
	EXPECT_FALSE(makePatternSet({.projectorWidth = 2, .projectorHeight = 720}).status.ok());
	EXPECT_FALSE(makePatternSet({.projectorWidth = 640, .projectorHeight = 480, .phaseSteps = 2}).status.ok());
}
