/* A power cut, as kill -9 of the daemon, at each stage of a scan: after a restart nothing partial
 * is listed or left in .incoming/, every earlier scan is whole (its files match the manifest's
 * sha256), and the station is idle and serving. */
#include <gtest/gtest.h>

#include <cstdio>
#include <set>

#include "daemon_harness.h"
#include "test_data.h"

namespace relicscan::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

/* Every stored scan's files against its manifest, read from the disk (not through the daemon). */
void expectStoredScansWhole(const fs::path &state, const std::set<std::string> &expected)
{
	std::set<std::string> found;
	for (const auto &e : fs::directory_iterator(state / "scans")) {
		const std::string id = e.path().filename();
		found.insert(id);
		const json m = json::parse(readFile(e.path() / "manifest.json"), nullptr, false);
		ASSERT_TRUE(m.is_object()) << id << ": manifest.json does not read";
		EXPECT_EQ(m["status"], "complete") << id;
		ASSERT_TRUE(m["files"].is_object()) << id;
		for (auto &[name, info] : m["files"].items()) {
			const std::string bytes = readFile(e.path() / name);
			EXPECT_EQ(bytes.size(), info["size"].get<size_t>()) << id << "/" << name;
			EXPECT_EQ(sha256Hex(bytes), info["sha256"]) << id << "/" << name;
		}
	}
	for (const std::string &id : expected)
		EXPECT_TRUE(found.count(id)) << "scan " << id << " was stored and is gone";
}

class DaemonCrash : public ::testing::TestWithParam<const char *>
{
};

TEST_P(DaemonCrash, Kill9DuringAStageLeavesNoTraceOrTheWholeScan)
{
	const std::string stage = GetParam();
	std::string error;
	ASSERT_FALSE(rigCalibrationCache(error).empty()) << error;
	TempDir tmp;
	DaemonOptions o;
	o.stateDir = tmp.path() / "state";
	o.views = 3;
	installRigCalibration(o.stateDir);

	std::set<std::string> stored;
	{
		Daemon d(o);
		ASSERT_TRUE(d.start(error)) << error;
		auto c = d.client();
		/* One scan stored before the crash. */
		auto r = c->Post("/api/v1/scans", "", "application/json");
		ASSERT_TRUE(r);
		ASSERT_EQ(r->status, 202) << r->body;
		ASSERT_TRUE(d.waitStatus([](const json &s) { return s["job"].is_null(); }, 600s));
		ASSERT_EQ(d.status()["state"], "done") << d.log();
		stored.insert(json::parse(r->body)["id"].get<std::string>());

		/* The next one, killed in the stage asked for. */
		r = c->Post("/api/v1/scans", "", "application/json");
		ASSERT_TRUE(r);
		ASSERT_EQ(r->status, 202) << r->body;
		const std::string victim = json::parse(r->body)["id"];
		std::string seen;
		const bool reached = d.waitStatus(
			[&](const json &s) {
				seen = s["state"].get<std::string>();
				return seen == stage || s["job"].is_null();
			},
			600s, 5ms);
		ASSERT_TRUE(reached);
		d.kill9();
		std::printf("killed in state %s (asked: %s)\n", seen.c_str(), stage.c_str());
		if (seen == "done")
			stored.insert(victim); // finished before the kill came: it must then be whole
	}
	/* Restart on the same state dir. */
	Daemon again(o);
	ASSERT_TRUE(again.start(error)) << error;
	const json s = again.status();
	EXPECT_EQ(s["state"], "idle") << s.dump();
	EXPECT_TRUE(s["job"].is_null());
	EXPECT_TRUE(fs::is_empty(o.stateDir / ".incoming"));
	auto list = again.client()->Get("/api/v1/scans");
	ASSERT_TRUE(list);
	ASSERT_EQ(list->status, 200) << list->body << "\n" << again.log();
	std::set<std::string> listed;
	const json body = json::parse(list->body);
	for (const json &sc : body["scans"])
		listed.insert(sc["id"].get<std::string>());
	EXPECT_EQ(listed, stored) << list->body << "\n" << again.log();
	expectStoredScansWhole(o.stateDir, stored);
	/* And it scans again. */
	auto r = again.client()->Post("/api/v1/scans", json{{"views", 2}}.dump(), "application/json");
	ASSERT_TRUE(r);
	EXPECT_EQ(r->status, 202) << r->body;
	EXPECT_TRUE(again.waitStatus([](const json &st) { return st["job"].is_null(); }, 600s));
	EXPECT_EQ(again.status()["state"], "done");
}

INSTANTIATE_TEST_SUITE_P(Stages, DaemonCrash, ::testing::Values("capturing", "merging", "unfolding", "saving"));

} // namespace
} // namespace relicscan::test
