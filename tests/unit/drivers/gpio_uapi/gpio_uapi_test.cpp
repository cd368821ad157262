/*
 * The real libgpiod 1.6 and gpiod_chip.cpp, unchanged, over a fake of the GPIO character
 * device's uAPI (fake_gpio_uapi.h): chip lookup, line requests and their errors, step timing
 * with the real clock under injected stalls, homing on a bouncing switch, stop from another
 * thread, a bouncing button, and what the stepping thread allocates and locks.
 */
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <dlfcn.h>
#include <fstream>
#include <link.h>
#include <numbers>
#include <string>
#include <sys/mman.h>
#include <thread>

#include <gtest/gtest.h>

#include "fake_gpio_uapi.h"
#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/factory.h"
#include "relicscan/drivers/gpiod/gpio_button.h"
#include "relicscan/drivers/gpiod/gpio_turntable.h"
#include "relicscan/drivers/gpiod/gpiod_chip.h"

using namespace relicscan::drivers;
using relicscan::drivers::test::FakeGpioUapi;

extern "C" int relicscanFakeGpioCountsAllocs(void);

namespace {

constexpr double kPi = std::numbers::pi;
constexpr unsigned kStep = 17, kDir = 27, kEnable = 22, kHome = 23, kButton = 5;

class GpioUapi : public ::testing::Test
{
protected:
	void SetUp() override
	{
		fake().reset();
		chip = fake().addChip("gpiochip0", "pinctrl-bcm2711", 58);
	}
	void TearDown() override
	{
		fake().watchAllocations(0);
		fake().reset();
	}
	static FakeGpioUapi &fake() { return FakeGpioUapi::instance(); }
	/* The button on kButton, active low, pulled up and released; null (a failure added) when
	 * the chip or the line cannot be had. */
	std::unique_ptr<GpioButton> releasedButton()
	{
		ButtonConfig bc;
		bc.line = {int(kButton), true, GpioBias::PullUp};
		fake().driveInput(chip, kButton, 1, monotonicNowNs()); // released: pulled up
		auto c = openGpiodChip("gpiochip0");
		if (!c.ok()) {
			ADD_FAILURE() << c.message();
			return nullptr;
		}
		auto made = GpioButton::create(bc, std::move(c.value()), std::make_unique<MonotonicClock>());
		if (!made.ok()) {
			ADD_FAILURE() << made.message();
			return nullptr;
		}
		return std::move(made.value());
	}

	int chip = 0;
};

/* 3200 microsteps a turn; 270 deg/s = 2400 steps/s (417 us apart), 1800 deg/s^2 = 16000 steps/s^2. */
TurntableConfig tableConfig()
{
	TurntableConfig c;
	c.device = "gpiod:/dev/gpiochip0";
	c.stepper.fullStepsPerRev = 200;
	c.stepper.microsteps = 16;
	c.stepper.gearRatio = 1.0;
	c.stepper.maxSpeedDegS = 270.0;
	c.stepper.accelDegS2 = 1800.0;
	c.stepper.homeSpeedDegS = 90.0;
	c.stepper.homeTimeoutS = 10.0;
	c.step = {int(kStep)};
	c.dir = {int(kDir)};
	c.enable = {int(kEnable), true};
	c.home = {int(kHome), true, GpioBias::PullUp};
	c.stepLateLimitNs = 0; // the shared test machine's own stalls must not fail the move
	return c;
}

std::unique_ptr<GpioTurntable> makeTable(const TurntableConfig &c, std::string *why = nullptr, int *err = nullptr)
{
	auto chip = openGpiodChip("/dev/gpiochip0");
	if (!chip) {
		if (why)
			*why = chip.message();
		if (err)
			*err = chip.error();
		return nullptr;
	}
	auto t = GpioTurntable::create(c, std::move(chip.value()), std::make_unique<MonotonicClock>());
	if (!t) {
		if (why)
			*why = t.message();
		if (err)
			*err = t.error();
		return nullptr;
	}
	return std::move(t.value());
}

/* The table's mechanics: STEP rising edges move it by DIR; an active-low switch (pulled up,
 * pressed = low) closes over a window of positions and bounces on each change. */
struct TableWorld {
	int chip = 0;
	std::atomic<int64_t> position{0};
	int64_t homeFrom = 1000, homeTo = 1100; // microsteps where the switch is pressed
	int bounces = 0;                        // extra edges on each change, 20 us apart

	void attach(FakeGpioUapi &f)
	{
		f.driveInput(chip, kHome, pressed() ? 0 : 1, monotonicNowNs());
		f.onOutput = [this, &f](int c, unsigned offset, int physical, int64_t t) {
			if (c != chip || offset != kStep || physical != 1)
				return;
			position += f.level(chip, kDir) ? 1 : -1;
			const int want = pressed() ? 0 : 1;
			if (want == f.level(chip, kHome))
				return;
			for (int b = 0; b < bounces; ++b)
				f.driveInput(chip, kHome, (b % 2 == 0) ? want : 1 - want, t + b * 20'000);
			f.driveInput(chip, kHome, want, t + bounces * 20'000);
		};
	}
	bool pressed() const { return position >= homeFrom && position <= homeTo; }
};

struct Timing {
	double minRatio = 1e9; // shortest interval / the plan's interval for that step
	int64_t minIntervalNs = 0;
	size_t worstStep = 0;
};

/* Intervals between rising edges against the plan's, edge k being step k of the move. */
Timing compare(const std::vector<int64_t> &edges, size_t first, const StepSchedule &plan)
{
	Timing t;
	for (size_t k = first + 1; k < edges.size(); ++k) {
		const int64_t i = int64_t(k - first) + 1; // step index of edge k
		if (i > plan.steps)
			break;
		const double planned = double(plan.stepTimeNs(i) - plan.stepTimeNs(i - 1));
		const double ratio = double(edges[k] - edges[k - 1]) / planned;
		if (ratio < t.minRatio) {
			t.minRatio = ratio;
			t.minIntervalNs = edges[k] - edges[k - 1];
			t.worstStep = size_t(i);
		}
	}
	return t;
}

} // namespace

TEST_F(GpioUapi, ChipsByPathNumberNameAndLabel)
{
	fake().addChip("gpiochip4", "pinctrl-rp1", 54);
	for (const char *target : {"/dev/gpiochip4", "4", "gpiochip4", "pinctrl-rp1"}) {
		auto c = openGpiodChip(target);
		ASSERT_TRUE(c.ok()) << target << ": " << c.message();
		EXPECT_EQ(c.value()->path(), "/dev/gpiochip4") << target;
		EXPECT_EQ(c.value()->lineCount(), 54u) << target;
	}
	auto none = openGpiodChip("pinctrl-rp2");
	EXPECT_EQ(none.error(), -ENOENT);
	EXPECT_NE(none.message().find("gpiochip0 [pinctrl-bcm2711], gpiochip4 [pinctrl-rp1]"), std::string::npos)
		<< none.message();
	EXPECT_EQ(openGpiodChip("7").error(), -ENOENT);

	/* the factory hands the label through (it used to make /dev/pinctrl-rp1 of it) */
	TurntableConfig c = tableConfig();
	c.device = "gpiod:pinctrl-rp1";
	auto t = createTurntable(c);
	ASSERT_TRUE(t.ok()) << t.message();
	EXPECT_NE(t.value()->description().find("/dev/gpiochip4"), std::string::npos) << t.value()->description();

	/* and the listing shows who holds what */
	auto list = listGpiodChips();
	ASSERT_TRUE(list.ok()) << list.message();
	ASSERT_EQ(list->size(), 2u);
	EXPECT_EQ(list.value()[1].label, "pinctrl-rp1");
	EXPECT_TRUE(list.value()[1].lines[kStep].used);
	EXPECT_EQ(list.value()[1].lines[kStep].consumer, "relicscan");
	EXPECT_TRUE(list.value()[1].lines[kStep].output);
	EXPECT_FALSE(list.value()[1].lines[kHome].output);
	EXPECT_TRUE(list.value()[1].lines[kHome].activeLow);
}

TEST_F(GpioUapi, BusyLinesSayWhich)
{
	fake().holdLine(chip, kHome, "spi0 CS1");
	std::string why;
	int err = 0;
	EXPECT_EQ(makeTable(tableConfig(), &why, &err), nullptr);
	EXPECT_EQ(err, -EBUSY);
	EXPECT_NE(why.find("home line 23"), std::string::npos) << why;
	EXPECT_NE(why.find("used by another program"), std::string::npos) << why;

	/* one table holds the lines: a second one cannot have them, and they are free again after */
	fake().reset();
	chip = fake().addChip("gpiochip0", "pinctrl-bcm2711", 58);
	auto first = makeTable(tableConfig());
	ASSERT_NE(first, nullptr);
	EXPECT_EQ(makeTable(tableConfig(), &why, &err), nullptr);
	EXPECT_EQ(err, -EBUSY);
	EXPECT_NE(why.find("step line 17"), std::string::npos) << why;
	first.reset();
	EXPECT_NE(makeTable(tableConfig()), nullptr);
	EXPECT_EQ(fake().openFds(), 0); // every line fd and the chip fd closed
}

/* Every 400th STEP edge stalls 3 ms (a stepping thread preempted in its ioctl): 7 intervals of
 * the plan's go missing at 2400 steps/s. No interval may come under half the plan's. */
TEST_F(GpioUapi, StepTimingUnderInjectedStalls)
{
	TableWorld world;
	world.chip = chip;
	world.homeFrom = world.homeTo = -1'000'000;
	world.attach(fake());
	std::atomic<int> rises{0};
	std::atomic<int> stalls{0};
	fake().delayBeforeSet = [&](int, unsigned offset, int physical) -> int64_t {
		if (offset != kStep || physical != 1)
			return 0;
		if (++rises % 400 != 0)
			return 0;
		++stalls;
		return 3'000'000;
	};
	auto table = makeTable(tableConfig());
	ASSERT_NE(table, nullptr);
	ASSERT_EQ(table->enable(true), 0);
	ASSERT_EQ(table->rotateBy(2 * kPi), 0) << table->lastError();
	const auto edges = fake().risingEdges(chip, kStep);
	ASSERT_EQ(edges.size(), 3200u);
	EXPECT_EQ(world.position.load(), 3200);
	EXPECT_EQ(table->positionMicrosteps(), 3200);
	const StepSchedule plan = planMove(3200, stepperLimits(tableConfig().stepper));
	const Timing t = compare(edges, 0, plan);
	const ExecutionStats s = table->lastMoveStats();
	std::printf("[ figures ] %d stalls of 3 ms: shortest interval %.1f us = %.2f of the plan's (step %zu), "
		    "%lld re-plans, worst lateness %.1f us, move %.3f s (plan %.3f s)\n",
		    stalls.load(), double(t.minIntervalNs) / 1e3, t.minRatio, t.worstStep, (long long)s.replans,
		    double(s.maxLateNs) / 1e3, double(edges.back() - edges.front()) / 1e9, double(plan.durationNs) / 1e9);
	EXPECT_EQ(stalls.load(), 8);
	EXPECT_GE(t.minRatio, 0.5) << "step " << t.worstStep;
	EXPECT_GE(s.replans, 7);
}

TEST_F(GpioUapi, HomesOnABouncingSwitch)
{
	TableWorld world;
	world.chip = chip;
	world.bounces = 4;
	world.attach(fake());
	TurntableConfig c = tableConfig();
	c.stepper.homeOffsetDeg = 45.0;
	auto table = makeTable(c);
	ASSERT_NE(table, nullptr);
	ASSERT_EQ(table->enable(true), 0);
	ASSERT_EQ(table->home(), 0) << table->lastError();
	EXPECT_EQ(world.position.load(), 1000); // the step the switch closed on
	EXPECT_EQ(table->positionMicrosteps(), 400); // 45 degrees
	/* start on the switch: back off until it opens, then seek it again from below */
	world.position = 1050;
	fake().driveInput(chip, kHome, 0, monotonicNowNs());
	ASSERT_EQ(table->home(), 0) << table->lastError();
	EXPECT_EQ(world.position.load(), 1000);
}

TEST_F(GpioUapi, StopFromAnotherThreadBrakes)
{
	TableWorld world;
	world.chip = chip;
	world.homeFrom = world.homeTo = -1'000'000;
	world.attach(fake());
	auto table = makeTable(tableConfig());
	ASSERT_NE(table, nullptr);
	ASSERT_EQ(table->enable(true), 0);
	std::thread stopper([&] {
		while (world.position.load() < 1500)
			std::this_thread::sleep_for(std::chrono::microseconds(200));
		(void)table->stop();
	});
	EXPECT_EQ(table->rotateBy(4 * kPi), -ECANCELED);
	stopper.join();
	const auto edges = fake().risingEdges(chip, kStep);
	EXPECT_EQ(table->positionMicrosteps(), int64_t(edges.size()));
	EXPECT_EQ(world.position.load(), int64_t(edges.size()));
	/* braking from at most 2400 steps/s at 16000 steps/s^2 takes at most 180 steps (fewer when
	 * a late step had slowed the table; more steps go out while the stopping thread is late on
	 * this shared machine): far fewer than the 6400 of the move */
	EXPECT_GT(edges.size(), 1500u);
	EXPECT_LT(edges.size(), 1500u + 180u + 400u);
	const Timing t = compare(edges, 0, planMove(6400, stepperLimits(tableConfig().stepper)));
	EXPECT_GE(t.minRatio, 0.5);
	/* it came to rest, it did not halt at speed: the last interval is far longer than the
	 * cruise's 417 us (a ramp's last step from rest at 16000 steps/s^2 takes 11 ms) */
	const size_t n = edges.size();
	EXPECT_GT(edges[n - 1] - edges[n - 2], 3 * 416'667);
	EXPECT_FALSE(table->stopPending());
}

TEST_F(GpioUapi, BouncingButtonGivesOnePress)
{
	const std::unique_ptr<GpioButton> made = releasedButton();
	ASSERT_TRUE(made);
	auto &button = *made;
	std::atomic<int64_t> lastPressEdge{0};
	/* Each bounce is a burst of edges with the kernel's timestamps 0.5 ms apart (the debouncer
	 * goes by them), so a busy machine delaying this thread changes nothing. */
	std::thread finger([&] {
		std::this_thread::sleep_for(std::chrono::milliseconds(50));
		const int64_t t = monotonicNowNs();
		for (int b = 0; b < 7; ++b) // contact bounce for 3 ms, ending pressed
			fake().driveInput(chip, kButton, b % 2 == 0 ? 0 : 1, t + b * 500'000);
		lastPressEdge = t + 3'500'000;
		fake().driveInput(chip, kButton, 1, lastPressEdge); // one more bounce up
		fake().driveInput(chip, kButton, 0, lastPressEdge + 1000);
		std::this_thread::sleep_for(std::chrono::milliseconds(200));
		const int64_t r = monotonicNowNs();
		for (int b = 0; b < 5; ++b) // release, bouncing
			fake().driveInput(chip, kButton, b % 2 == 0 ? 1 : 0, r + b * 400'000);
	});
	ButtonEvent e;
	ASSERT_EQ(button.waitEvent(3 * kNsPerS, e), 0) << button.lastError();
	EXPECT_EQ(e.type, ButtonEventType::Press);
	EXPECT_EQ(e.timestampNs, lastPressEdge.load() + 1000); // the edge that stayed
	finger.join();
	EXPECT_EQ(button.waitEvent(300 * kNsPerMs, e), -ETIMEDOUT); // no second press from the bounces
}

/* A press held 200 ms, then a release that bounces 17 times while the button is not read: the
 * kernel keeps 16 events, the last (the release) is dropped, and the edges read say "pressed".
 * The line's level says released: a press, not a long press that would cancel a scan. */
TEST_F(GpioUapi, ReleaseLostPastTheEventQueueIsStillARelease)
{
	const std::unique_ptr<GpioButton> made = releasedButton();
	ASSERT_TRUE(made);
	auto &button = *made;
	ButtonEvent e;
	const int64_t pressed = monotonicNowNs();
	fake().driveInput(chip, kButton, 0, pressed);
	ASSERT_EQ(button.waitEvent(0, e), -ETIMEDOUT); // the press edge read, not yet debounced
	std::this_thread::sleep_for(std::chrono::milliseconds(200));
	const int64_t r = monotonicNowNs();
	for (int b = 0; b < 17; ++b) // release, press, ..., release: 17 edges 0.3 ms apart
		fake().driveInput(chip, kButton, b % 2 == 0 ? 1 : 0, r + b * 300'000);
	ASSERT_EQ(fake().eventsDropped(chip, kButton), 1u); // the final release
	ASSERT_EQ(fake().level(chip, kButton), 1);          // released
	ASSERT_EQ(button.waitEvent(3 * kNsPerS, e), 0) << button.lastError();
	EXPECT_EQ(e.type, ButtonEventType::Press);
	EXPECT_EQ(e.timestampNs, pressed);
	EXPECT_EQ(button.waitEvent(int64_t(ButtonConfig{}.longPressMs * kNsPerMs) + 300 * kNsPerMs, e), -ETIMEDOUT)
		<< "a long press came after the release";
}

TEST_F(GpioUapi, SteppingThreadAllocatesNothingAndStays)
{
	TableWorld world;
	world.chip = chip;
	world.homeFrom = 100;
	world.homeTo = 200;
	world.attach(fake());
	if (!relicscanFakeGpioCountsAllocs())
		GTEST_SKIP() << "allocations are not counted under the sanitizers";
	auto table = makeTable(tableConfig());
	ASSERT_NE(table, nullptr);
	ASSERT_EQ(table->enable(true), 0);
	const pid_t tid = table->steppingThreadId();
	ASSERT_NE(tid, 0);
	fake().watchAllocations(tid);
	ASSERT_EQ(table->home(), 0) << table->lastError();
	ASSERT_EQ(table->rotateBy(kPi / 2), 0);
	ASSERT_EQ(table->rotateBy(-kPi / 2), 0);
	const uint64_t allocations = fake().allocations();
	fake().watchAllocations(0);
	EXPECT_EQ(allocations, 0u) << "allocations on the stepping thread over 1800 steps";
	EXPECT_EQ(table->steppingThreadId(), tid); // one thread for every move
}

namespace {

size_t vmLockedKiB()
{
	std::ifstream f("/proc/self/status");
	std::string line;
	while (std::getline(f, line))
		if (line.rfind("VmLck:", 0) == 0)
			return size_t(std::stoul(line.substr(6)));
	return 0;
}

} // namespace

TEST_F(GpioUapi, LocksOnlyWhatTheSteppingThreadTouches)
{
	TableWorld world;
	world.chip = chip;
	world.attach(fake());
	TurntableConfig c = tableConfig();
	c.lockMemory = true;
	auto table = makeTable(c);
	ASSERT_NE(table, nullptr);
	const size_t before = vmLockedKiB();
	ASSERT_EQ(table->enable(true), 0);
	const size_t locked = table->lockedBytes();
	if (locked == 0)
		GTEST_SKIP() << "mlock refused here (RLIMIT_MEMLOCK): nothing to measure";
	std::printf("[ figures ] locked for the stepping thread: %zu KiB (VmLck %zu -> %zu KiB)\n", locked / 1024,
		    before, vmLockedKiB());
	EXPECT_GE(locked, 128u * 1024);  // the stack at least
	EXPECT_LT(locked, 1024u * 1024); // not the process
	EXPECT_LE(vmLockedKiB() - before, locked / 1024 + 4);
	/* memory mapped later (a camera's buffers, an image) is not locked */
	const size_t big = 32u << 20;
	void *p = mmap(nullptr, big, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
	ASSERT_NE(p, MAP_FAILED);
	std::memset(p, 1, big);
	EXPECT_LE(vmLockedKiB() - before, locked / 1024 + 4);
	munmap(p, big);
	ASSERT_EQ(table->rotateBy(kPi / 4), 0);
}

namespace {

/* The executable segment of the shared object holding address. */
std::pair<uintptr_t, size_t> textOf(const void *address)
{
	std::pair<uintptr_t, uintptr_t> s{uintptr_t(address), 0};
	std::pair<uintptr_t, size_t> found{0, 0};
	struct Ctx {
		uintptr_t address;
		std::pair<uintptr_t, size_t> *found;
	} ctx{s.first, &found};
	dl_iterate_phdr(
		[](dl_phdr_info *info, size_t, void *data) {
			auto *c = static_cast<Ctx *>(data);
			for (int i = 0; i < info->dlpi_phnum; ++i) {
				const ElfW(Phdr) &ph = info->dlpi_phdr[i];
				const uintptr_t b = info->dlpi_addr + ph.p_vaddr;
				if (ph.p_type == PT_LOAD && (ph.p_flags & PF_X) && c->address >= b && c->address < b + ph.p_memsz) {
					*c->found = {b, size_t(ph.p_memsz)};
					return 1;
				}
			}
			return 0;
		},
		&ctx);
	return found;
}

bool covered(const std::vector<std::pair<uintptr_t, size_t>> &regions, uintptr_t begin, size_t length)
{
	for (const auto &[b, n] : regions)
		if (begin >= b && begin + length <= b + n)
			return true;
	return false;
}

} // namespace

/* What the stepping thread touches is inside what enable() locks, checked through the lock call
 * (a test's: no mlock, so no CAP_IPC_LOCK or RLIMIT_MEMLOCK needed): every block libgpiod
 * allocated for the table's lines (the line structs and the line_fd_handle each request keeps
 * its fd in), libgpiod's code, and the move's schedule, options and stats (in the table object,
 * not on the caller's stack). */
TEST_F(GpioUapi, LockedRegionsHoldWhatTheSteppingThreadTouches)
{
	if (!relicscanFakeGpioCountsAllocs())
		GTEST_SKIP() << "allocations are not seen under the sanitizers";
	TableWorld world;
	world.chip = chip;
	world.attach(fake());
	void *setValue = dlsym(RTLD_DEFAULT, "gpiod_line_set_value");
	ASSERT_NE(setValue, nullptr);
	const auto gpiodText = textOf(setValue);
	ASSERT_GT(gpiodText.second, 0u);
	auto opened = openGpiodChip("/dev/gpiochip0");
	ASSERT_TRUE(opened.ok()) << opened.message();
	TurntableConfig c = tableConfig();
	c.lockMemory = true;
	fake().recordAllocationsFrom(reinterpret_cast<const void *>(gpiodText.first), gpiodText.second);
	auto made = GpioTurntable::create(c, std::move(opened.value()), std::make_unique<MonotonicClock>());
	fake().recordAllocationsFrom(nullptr, 0);
	ASSERT_TRUE(made.ok()) << made.message();
	auto &table = *made.value();
	const auto blocks = fake().recordedAllocations();
	std::vector<std::pair<uintptr_t, size_t>> asked;
	table.setMemoryLock([&](const void *address, size_t length, bool lock) {
		if (lock)
			asked.push_back({uintptr_t(address), length});
		return 0;
	});
	ASSERT_EQ(table.enable(true), 0);
	size_t total = 0;
	for (const auto &r : asked)
		total += r.second;
	std::printf("[ figures ] %zu blocks libgpiod allocated for 4 lines (%zu bytes); %zu regions locked, %zu KiB\n",
		    blocks.size(),
		    [&] {
			    size_t n = 0;
			    for (const auto &b : blocks)
				    n += b.second;
			    return n;
		    }(),
		    asked.size(), total / 1024);
	EXPECT_GE(blocks.size(), 8u); // a line and an fd handle per request: step, dir, enable, home
	for (const auto &[b, n] : blocks)
		EXPECT_TRUE(covered(asked, b, n)) << "libgpiod's block of " << n << " bytes at " << std::hex << b;
	EXPECT_TRUE(covered(asked, gpiodText.first, gpiodText.second)) << "libgpiod's code";
	for (const auto &[p, n] : table.jobMemory())
		EXPECT_TRUE(covered(asked, uintptr_t(p), n)) << "the job";
	EXPECT_EQ(table.lockedRegions().size(), asked.size());
	EXPECT_EQ(table.lockedBytes(), total);
	EXPECT_LT(total, 1024u * 1024); // not the process
	ASSERT_EQ(table.rotateBy(kPi / 8), 0) << table.lastError();
	EXPECT_GT(table.lastMoveStats().steps, 0);
}
