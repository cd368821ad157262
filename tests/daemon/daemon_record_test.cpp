/* The find's record through the daemon's HTTP API: set when a scan starts, remembered across a
 * restart, edited with its log, filtered on, carried by the BagIt bag; bad input refused with one
 * line. A real `relicscan daemon` on the virtual rig over loopback. */
#include <gtest/gtest.h>

#include <archive.h>
#include <archive_entry.h>

#include "daemon_harness.h"
#include "test_data.h"

namespace relicscan::test
{
namespace
{

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

class DaemonRecord : public ::testing::Test
{
    protected:
	void SetUp() override
	{
		std::string error;
		ASSERT_FALSE(rigCalibrationCache(error).empty()) << error;
	}

	std::unique_ptr<Daemon> start()
	{
		DaemonOptions o;
		o.stateDir = tmp_.path() / "state";
		o.views = 2;
		return startCalibratedDaemon(o);
	}

	/* POST /scans with body, waits for it to end; the id ("" on failure). */
	std::string scan(Daemon &d, json body)
	{
		auto c = d.client();
		body["views"] = 1;
		auto r = c->Post("/api/v1/scans", body.dump(), "application/json");
		EXPECT_TRUE(r);
		if (!r)
			return {};
		EXPECT_EQ(r->status, 202) << r->body;
		EXPECT_TRUE(d.waitStatus([](const json &s) { return s["job"].is_null(); }, 600s))
		    << d.log();
		EXPECT_EQ(d.status()["state"], "done") << d.status().dump();
		return json::parse(r->body).value("id", "");
	}

	static json get(Daemon &d, const std::string &path, int want = 200)
	{
		auto r = d.client()->Get(path.c_str());
		EXPECT_TRUE(r) << path;
		if (!r)
			return {};
		EXPECT_EQ(r->status, want) << path << ": " << r->body;
		return json::parse(r->body, nullptr, false);
	}

	static std::vector<std::string> ids(const json &list)
	{
		std::vector<std::string> out;
		for (const json &s : list["scans"])
			out.push_back(s["id"]);
		return out;
	}

	TempDir tmp_;
};

TEST_F(DaemonRecord, SetRememberedEditedWithItsLogFilteredAndBagged)
{
	auto d = start();
	const json first
	    = {{"site", "KH-2026"}, {"trench", "B"}, {"context", "1043"}, {"find", "1043-1"},
		{"material", "pottery"}, {"operator", "A. Okafor"}, {"notes", "rim sherd"}};
	const std::string a = scan(*d, first);
	ASSERT_FALSE(a.empty());
	/* The next scan gives only its own context and find: site, trench and operator are the
	 * last. */
	const std::string b = scan(*d, {{"context", "1044"}, {"find", "1044-1"}});
	ASSERT_FALSE(b.empty());
	const json rb = get(*d, "/api/v1/scans/" + b + "/record");
	EXPECT_EQ(rb["record"]["site"], "KH-2026");
	EXPECT_EQ(rb["record"]["trench"], "B");
	EXPECT_EQ(rb["record"]["operator"], "A. Okafor");
	EXPECT_EQ(rb["record"]["material"], ""); // the find's own: not carried over
	EXPECT_EQ(rb["record"]["find"], "1044-1");
	EXPECT_EQ(get(*d, "/api/v1/scans/" + a + "/record")["record"], first);

	/* Filters: exact find number, exact context, both, none matching. */
	EXPECT_EQ(ids(get(*d, "/api/v1/scans")), (std::vector<std::string> {b, a}));
	EXPECT_EQ(ids(get(*d, "/api/v1/scans?find=1043-1")), std::vector<std::string> {a});
	EXPECT_EQ(ids(get(*d, "/api/v1/scans?context=1044")), std::vector<std::string> {b});
	EXPECT_EQ(
	    ids(get(*d, "/api/v1/scans?context=1044&find=1043-1")), std::vector<std::string> {});
	EXPECT_EQ(ids(get(*d, "/api/v1/scans?find=1043")), std::vector<std::string> {});
	EXPECT_EQ(get(*d, "/api/v1/scans")["scans"][1]["record"]["context"], "1043");

	/* An edit: logged with who, when, old and new; the original kept. */
	auto c = d->client();
	auto p = c->Patch(("/api/v1/scans/" + a).c_str(),
	    json {{"context", "1045"}, {"by", "B. Lund"}}.dump(), "application/json");
	ASSERT_TRUE(p);
	ASSERT_EQ(p->status, 200) << p->body;
	p = c->Patch(
	    ("/api/v1/scans/" + a).c_str(), json {{"notes", ""}}.dump(), "application/json");
	ASSERT_EQ(p->status, 200) << p->body;
	const json ra = get(*d, "/api/v1/scans/" + a + "/record");
	EXPECT_EQ(ra["record"]["context"], "1045");
	EXPECT_EQ(ra["record"]["notes"], "");
	EXPECT_EQ(ra["original"], first);
	ASSERT_EQ(ra["log"].size(), 2u) << ra.dump();
	EXPECT_EQ(ra["log"][0]["by"], "B. Lund");
	EXPECT_EQ(ra["log"][0]["field"], "context");
	EXPECT_EQ(ra["log"][0]["old"], "1043");
	EXPECT_EQ(ra["log"][0]["new"], "1045");
	EXPECT_EQ(ra["log"][1]["by"], "A. Okafor"); // no "by": the last operator
	EXPECT_EQ(ra["log"][1]["old"], "rim sherd");
	EXPECT_EQ(ids(get(*d, "/api/v1/scans?context=1045")), std::vector<std::string> {a});
	EXPECT_EQ(ids(get(*d, "/api/v1/scans?context=1043")), std::vector<std::string> {});

	/* The manifest's checksum is the edited record's, and the bag carries both. */
	const json manifest = get(*d, "/api/v1/scans/" + a);
	auto f = c->Get(("/api/v1/scans/" + a + "/files/find.json").c_str());
	ASSERT_EQ(f->status, 200);
	EXPECT_EQ(f->get_header_value("Cache-Control"), "no-cache");
	EXPECT_EQ(sha256Hex(f->body), manifest["files"]["find.json"]["sha256"]);
	EXPECT_EQ(json::parse(f->body)["log"].size(), 2u);
	auto tar = c->Get(("/api/v1/scans/" + a + "/archive?format=bagit").c_str());
	ASSERT_EQ(tar->status, 200);
	archive *ar = archive_read_new();
	archive_read_support_format_tar(ar);
	ASSERT_EQ(archive_read_open_memory(ar, tar->body.data(), tar->body.size()), ARCHIVE_OK);
	std::map<std::string, std::string> entries;
	archive_entry *entry = nullptr;
	while (archive_read_next_header(ar, &entry) == ARCHIVE_OK) {
		std::string data(static_cast<size_t>(archive_entry_size(entry)), '\0');
		if (!data.empty())
			archive_read_data(ar, data.data(), data.size());
		entries[archive_entry_pathname(entry)] = data;
	}
	archive_read_free(ar);
	std::string info, payload;
	for (const auto &[name, data] : entries) {
		if (name.size() >= 12 && name.compare(name.size() - 12, 12, "bag-info.txt") == 0)
			info = data;
		if (name.size() >= 19
		    && name.compare(name.size() - 19, 19, "manifest-sha256.txt") == 0
		    && name.find("tagmanifest") == std::string::npos)
			payload = data;
	}
	EXPECT_NE(info.find("Find-Context: 1045\n"), std::string::npos) << info;
	EXPECT_NE(info.find("Find-Number: 1043-1\n"), std::string::npos) << info;
	EXPECT_NE(info.find("Find-Site: KH-2026\n"), std::string::npos) << info;
	EXPECT_NE(info.find("Find-Record-Edits: 2\n"), std::string::npos) << info;
	EXPECT_NE(payload.find(sha256Hex(f->body) + "  data/find.json\n"), std::string::npos)
	    << payload;

	/* An older scan's edit leaves the last site, trench and operator the last scan's. */
	p = c->Patch(("/api/v1/scans/" + a).c_str(),
	    json {{"trench", "C"}, {"by", "B. Lund"}}.dump(), "application/json");
	ASSERT_EQ(p->status, 200) << p->body;

	/* Across a restart: the last site, trench and operator, and what a scan without them gets.
	 */
	EXPECT_EQ(d->terminate(), 0) << d->log();
	/* As a power cut in an edit before its manifest was written leaves it: undone at the start.
	 */
	const fs::path next = tmp_.path() / "state" / "scans" / a / "find.json.next";
	std::ofstream(next) << "{\"record\": {\"context\": \"half\"}}\n";
	d = start();
	EXPECT_FALSE(fs::exists(next));
	EXPECT_NE(d->log().find("the record's edit undone"), std::string::npos) << d->log();
	const json last = get(*d, "/api/v1/record/last")["record"];
	EXPECT_EQ(last["site"], "KH-2026");
	EXPECT_EQ(last["trench"], "B");
	EXPECT_EQ(last["operator"], "A. Okafor");
	EXPECT_EQ(last["context"], "");
	const std::string e = scan(*d, {{"find", "1046-2"}});
	const json re = get(*d, "/api/v1/scans/" + e + "/record");
	EXPECT_EQ(re["record"]["site"], "KH-2026");
	EXPECT_EQ(re["record"]["operator"], "A. Okafor");
	EXPECT_EQ(re["record"]["find"], "1046-2");
	const json ra2 = get(*d, "/api/v1/scans/" + a + "/record");
	EXPECT_EQ(ra2["log"].size(), 3u);
	EXPECT_EQ(ra2["record"]["trench"], "C");
	EXPECT_EQ(ra2["record"]["context"], "1045");
}

TEST_F(DaemonRecord, BadInputGets400WithOneClearLine)
{
	auto d = start();
	const std::string a = scan(*d, {{"find", "1"}});
	ASSERT_FALSE(a.empty());
	auto c = d->client();
	auto patch = [&](const std::string &body) {
		auto r = c->Patch(("/api/v1/scans/" + a).c_str(), body, "application/json");
		EXPECT_TRUE(r);
		return r ? std::pair<int, json>(r->status, json::parse(r->body, nullptr, false))
			 : std::pair<int, json>(0, {});
	};
	const std::pair<std::string, std::string> cases[] = {
	    {R"({"colour": "red"})", "unknown field \"colour\""},
	    {json {{"notes", std::string(2001, 'n')}}.dump(),
		"notes is longer than 2000 characters"},
	    {json {{"context", std::string(121, 'c')}}.dump(),
		"context is longer than 120 characters"},
	    {R"({"find": 17})", "find must be a string"},
	    {R"({"site": "a\u0007b"})", "site holds a control character"},
	    {R"({})",
		"nothing to change: give one of site, trench, context, find, material, operator, "
		"notes"},
	    {R"([1])", "the body must be a JSON object"},
	    {json {{"find", "2"}, {"by", std::string(121, 'b')}}.dump(),
		"by is longer than 120 characters"},
	};
	for (const auto &[body, says] : cases) {
		const auto [status, reply] = patch(body);
		EXPECT_EQ(status, 400) << body;
		EXPECT_EQ(reply.value("detail", ""), says) << body;
	}
	auto post = c->Post(
	    "/api/v1/scans", json {{"context", std::string(121, 'c')}}.dump(), "application/json");
	EXPECT_EQ(post->status, 400);
	EXPECT_EQ(json::parse(post->body)["detail"], "context is longer than 120 characters");
	EXPECT_EQ(json::parse(c->Get("/api/v1/scans?colour=red")->body)["detail"],
	    "unknown query parameter \"colour\" (find, context)");
	EXPECT_EQ(
	    c->Patch("/api/v1/scans/20990101-000000-00", R"({"find": "2"})", "application/json")
		->status,
	    404);
	/* Nothing of the refused edits was written. */
	const json r = get(*d, "/api/v1/scans/" + a + "/record");
	EXPECT_TRUE(r["log"].empty()) << r.dump();
	EXPECT_EQ(r["record"]["find"], "1");
}

} // namespace
} // namespace relicscan::test
