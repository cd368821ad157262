#include <array>
#include <cstdio>
#include <string>
#include <sys/wait.h>

#include <gtest/gtest.h>

namespace {

struct CliRun {
	int exitCode = -1;
	std::string out;
};

/* Runs the relicscan binary with arguments, stdout and stderr together. */
CliRun run(const std::string &args)
{
	CliRun r;
	const std::string cmd = std::string(RELICSCAN_BINARY) + " " + args + " 2>&1";
	FILE *p = popen(cmd.c_str(), "r");
	if (!p)
		return r;
	std::array<char, 4096> buf;
	size_t n;
	while ((n = fread(buf.data(), 1, buf.size(), p)) > 0)
		r.out.append(buf.data(), n);
	const int status = pclose(p);
	r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
	return r;
}

} // namespace

/* Whatever hardware the machine has, a mock camera cannot see a mock projector: the exercise must
 * report that as a failure, exit non-zero, and end with its summary (it ran to the end). */
TEST(HwCheck, ExerciseWithMocksRunsToTheEndAndFails)
{
	const CliRun r = run("hw-check --exercise --camera mock --projector mock:timeout");
	EXPECT_EQ(r.exitCode, 4) << r.out;
	EXPECT_NE(r.out.find("projector: FAILED: show: no flip event"), std::string::npos) << r.out;
	EXPECT_NE(r.out.find("camera: mock camera: streaming 1280x960 grey8"), std::string::npos) << r.out;
	EXPECT_NE(r.out.find("camera: controls: as the camera has them"), std::string::npos) << r.out;
	EXPECT_NE(r.out.find("led: skipped (no --led line)"), std::string::npos) << r.out;
	EXPECT_NE(r.out.find("hw-check: "), std::string::npos) << r.out;
	EXPECT_EQ(r.out.find("Segmentation"), std::string::npos);

	const CliRun b = run("hw-check --exercise --camera mock --projector mock");
	EXPECT_NE(b.out.find("camera: FAILED: bright pattern 127.5 vs dark 127.5"), std::string::npos) << b.out;
	EXPECT_EQ(b.exitCode, 4);
}

TEST(HwCheck, BadArgumentsExitTwo)
{
	const CliRun r = run("hw-check --step seventeen");
	EXPECT_EQ(r.exitCode, 2) << r.out;
	const CliRun bad = run("hw-check --exercise --camera serial:/dev/ttyUSB0");
	EXPECT_NE(bad.out.find("camera: FAILED: camera 'serial:/dev/ttyUSB0': no backend 'serial'"),
		  std::string::npos)
		<< bad.out;
	EXPECT_EQ(bad.exitCode, 4);
}

/* --config: the turntable is driven as the daemon's config says (its steps, gear, speeds and
 * realtime setting), not with hw-check's own defaults; the lines of the command line then
 * contradict the file. */
TEST(HwCheck, TheTurntableExerciseTakesTheStationsConfig)
{
	const std::string path = ::testing::TempDir() + "hw_check_station.toml";
	{
		FILE *f = std::fopen(path.c_str(), "w");
		ASSERT_NE(f, nullptr);
		std::fputs("[drivers]\nturntable = \"mock\"\ncamera = \"mock\"\nprojector = \"mock\"\n\n"
			   "[turntable]\nfull_steps_per_rev = 400\nmicrosteps = 8\ngear_ratio = 3.0\n"
			   "max_speed_deg_s = 45.0\naccel_deg_s2 = 90.0\nhome_speed_deg_s = 10.0\nrealtime = true\n",
			   f);
		std::fclose(f);
	}
	const CliRun r = run("hw-check --exercise --config " + path + " --camera mock --projector mock");
	EXPECT_NE(r.out.find("turntable: the station's settings (" + path +
			     "): mock, max 45.0 deg/s, accel 90.0 deg/s^2, realtime, memory locked"),
		  std::string::npos)
		<< r.out;
	EXPECT_NE(r.out.find("memory locked, step pulse 2.0 us, late limit 20.0 ms, settle 0 ms"), std::string::npos)
		<< r.out;
	EXPECT_NE(r.out.find("turntable: settle time not measured (no real camera in " + path + ")"), std::string::npos)
		<< r.out;
	/* A quarter of 400 full steps x 8 microsteps x 3 motor turns per table turn. */
	EXPECT_NE(r.out.find("turntable: a quarter turn and back: 2400 microsteps each way"), std::string::npos) << r.out;

	const CliRun both = run("hw-check --exercise --config " + path + " --step 17 --dir 27");
	EXPECT_EQ(both.exitCode, 2) << both.out;
	EXPECT_NE(both.out.find("excludes"), std::string::npos) << both.out;

	{
		FILE *f = std::fopen(path.c_str(), "w");
		ASSERT_NE(f, nullptr);
		std::fputs("[turntable]\nmicrosteps = 12\n", f);
		std::fclose(f);
	}
	const CliRun bad = run("hw-check --exercise --config " + path);
	EXPECT_EQ(bad.exitCode, 2) << bad.out;
	EXPECT_NE(bad.out.find("microsteps"), std::string::npos) << bad.out;
	EXPECT_EQ(bad.out.find("turntable: a quarter turn"), std::string::npos) << bad.out;
	std::remove(path.c_str());
}

/* --config also gives the button, the LED, the camera and the projector: the file's devices are
 * exercised without flags (here a mock projector whose flips never come, and an LED on a chip that
 * does not exist, which must fail naming the chip), a device the file leaves "none" is skipped
 * naming the file, and the LED's and button's lines on the command line contradict the file. */
TEST(HwCheck, TheStationsConfigGivesTheButtonLedCameraAndProjector)
{
	const std::string path = ::testing::TempDir() + "hw_check_devices.toml";
	{
		FILE *f = std::fopen(path.c_str(), "w");
		ASSERT_NE(f, nullptr);
		std::fputs("[drivers]\nturntable = \"mock\"\ncamera = \"mock\"\nprojector = \"mock:timeout\"\n"
			   "led = \"gpiod:/dev/gpiochip-absent:5\"\n[camera]\nexposure_us = 8000\ngain = 2\n",
			   f);
		std::fclose(f);
	}
	const CliRun r = run("hw-check --exercise --config " + path);
	EXPECT_EQ(r.exitCode, 4) << r.out;
	EXPECT_NE(r.out.find("led: the station's led: gpiod:/dev/gpiochip-absent:5"), std::string::npos) << r.out;
	EXPECT_NE(r.out.find("led: FAILED: status-led 'gpiod:/dev/gpiochip-absent': /dev/gpiochip-absent: ENOENT"),
		  std::string::npos)
		<< r.out;
	EXPECT_NE(r.out.find("button: skipped (" + path + " has button = \"none\")"), std::string::npos) << r.out;
	EXPECT_NE(r.out.find("projector: FAILED: show: no flip event"), std::string::npos) << r.out;
	EXPECT_NE(r.out.find("camera: mock camera: streaming 1280x960 grey8"), std::string::npos) << r.out;
	/* the file's controls applied at open and printed as the camera has them */
	EXPECT_NE(r.out.find("camera: controls: exposure 8000 us, gain 2.00 (asked: exposure 8000 us, gain 2.00)"),
		  std::string::npos)
		<< r.out;
	EXPECT_NE(r.out.find("hw-check: "), std::string::npos) << r.out;

	/* The command line still chooses the camera and projector: a working mock projector. */
	const CliRun given = run("hw-check --exercise --config " + path + " --projector mock");
	EXPECT_EQ(given.out.find("no flip event"), std::string::npos) << given.out;
	EXPECT_NE(given.out.find("camera: FAILED: bright pattern 127.5 vs dark 127.5"), std::string::npos) << given.out;

	for (const char *flag : {"--led 5", "--button 6"}) {
		const CliRun both = run("hw-check --exercise --config " + path + " " + flag);
		EXPECT_EQ(both.exitCode, 2) << flag << ": " << both.out;
		EXPECT_NE(both.out.find("excludes"), std::string::npos) << flag << ": " << both.out;
	}
	std::remove(path.c_str());
}
