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
