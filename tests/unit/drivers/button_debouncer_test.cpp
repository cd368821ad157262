#include <gtest/gtest.h>

#include "relicscan/drivers/button_debouncer.h"
#include "relicscan/drivers/clock.h"

using namespace relicscan::drivers;

namespace {

constexpr int64_t ms = kNsPerMs;

} // namespace

TEST(ButtonDebouncer, BouncyPressGivesOnePress)
{
	ButtonDebouncer d(20 * ms, 1500 * ms);
	/* contact bounce for 4 ms, held 200 ms, bounce on release */
	d.edge(true, 100 * ms);
	d.edge(false, 101 * ms);
	d.edge(true, 102 * ms);
	d.edge(false, 103 * ms);
	d.edge(true, 104 * ms);
	EXPECT_FALSE(d.poll(120 * ms)); // 16 ms stable: not yet
	EXPECT_FALSE(d.poll(124 * ms));
	EXPECT_TRUE(d.pressed());
	d.edge(false, 304 * ms);
	d.edge(true, 305 * ms);
	d.edge(false, 306 * ms);
	EXPECT_FALSE(d.poll(325 * ms));
	auto e = d.poll(326 * ms);
	ASSERT_TRUE(e);
	EXPECT_EQ(e->type, ButtonEventType::Press);
	EXPECT_EQ(e->timestampNs, 104 * ms); // the edge that began the stable press
	EXPECT_FALSE(d.poll(2000 * ms));
}

TEST(ButtonDebouncer, GlitchShorterThanDebounceIsIgnored)
{
	ButtonDebouncer d(20 * ms, 1500 * ms);
	d.edge(true, 10 * ms);
	d.edge(false, 29 * ms); // 19 ms: a glitch
	EXPECT_FALSE(d.poll(1000 * ms));
	EXPECT_FALSE(d.pressed());
}

TEST(ButtonDebouncer, LongPressWhileHeldThenNothingOnRelease)
{
	ButtonDebouncer d(20 * ms, 1500 * ms);
	d.edge(true, 0);
	EXPECT_EQ(d.nextDueNs(), 20 * ms);
	EXPECT_FALSE(d.poll(1499 * ms));
	EXPECT_EQ(d.nextDueNs(), 1500 * ms);
	auto e = d.poll(1500 * ms);
	ASSERT_TRUE(e);
	EXPECT_EQ(e->type, ButtonEventType::LongPress);
	EXPECT_EQ(e->timestampNs, 0);
	d.edge(false, 3000 * ms);
	EXPECT_FALSE(d.poll(4000 * ms));
	EXPECT_EQ(d.nextDueNs(), ButtonDebouncer::kNever);
}

TEST(ButtonDebouncer, ReleaseJustBeforeTheThresholdIsAPress)
{
	ButtonDebouncer d(20 * ms, 1500 * ms);
	d.edge(true, 0);
	d.edge(false, 1490 * ms); // settles at 1510, past the threshold, but was released before it
	auto e = d.poll(1600 * ms);
	ASSERT_TRUE(e);
	EXPECT_EQ(e->type, ButtonEventType::Press);
	EXPECT_FALSE(d.poll(1700 * ms));

	/* released after the threshold with nobody polling in between: LongPress, then nothing */
	d.edge(true, 2000 * ms);
	d.edge(false, 3600 * ms);
	auto l = d.poll(4000 * ms);
	ASSERT_TRUE(l);
	EXPECT_EQ(l->type, ButtonEventType::LongPress);
	EXPECT_FALSE(d.poll(5000 * ms));
}

TEST(ButtonDebouncer, HeldAtStartSendsNothing)
{
	ButtonDebouncer d(20 * ms, 1500 * ms);
	d.reset(true, 0);
	EXPECT_FALSE(d.poll(5000 * ms));
	d.edge(false, 6000 * ms);
	EXPECT_FALSE(d.poll(7000 * ms));
	d.edge(true, 8000 * ms);
	d.edge(false, 8100 * ms);
	auto e = d.poll(8200 * ms);
	ASSERT_TRUE(e);
	EXPECT_EQ(e->type, ButtonEventType::Press);
}

TEST(ButtonDebouncer, TwoQuickPressesAreTwoEvents)
{
	ButtonDebouncer d(10 * ms, 1000 * ms);
	d.edge(true, 0);
	d.edge(false, 50 * ms);
	d.edge(true, 100 * ms);
	d.edge(false, 150 * ms);
	auto a = d.poll(200 * ms);
	auto b = d.poll(200 * ms);
	ASSERT_TRUE(a && b);
	EXPECT_EQ(a->timestampNs, 0);
	EXPECT_EQ(b->timestampNs, 100 * ms);
	EXPECT_FALSE(d.poll(300 * ms));
}
