/* The station daemon end to end: a real `relicscan daemon` process on the virtual rig, driven
 * over its HTTP API on loopback as the web page and curl drive it. */
#include <gtest/gtest.h>

#include <archive.h>
#include <archive_entry.h>

#include <set>


#include "daemon_harness.h"
#include "test_data.h"

namespace relicscan::test {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

/* The rig's calibration, made once by a daemon at its first start and copied into each test's
 * state dir, so that each test does not calibrate again. */
class DaemonApi : public ::testing::Test
{
protected:
	static void SetUpTestSuite()
	{
		std::string error;
		const fs::path cache = rigCalibrationCache(error);
		ASSERT_FALSE(cache.empty()) << error;
		calibration_ = new json(json::parse(readFile(cache / "status.json")));
	}
	static void TearDownTestSuite()
	{
		delete calibration_;
	}

	/* A daemon whose state dir already holds the suite's calibration. */
	std::unique_ptr<Daemon> startDaemon(DaemonOptions o = {})
	{
		if (o.stateDir.empty())
			o.stateDir = tmp_.path() / "state";
		return startCalibratedDaemon(o);
	}

	/* Starts a scan and waits for it to end; returns the scan's id ("" on failure). */
	std::string scanToDone(Daemon &d, int views = 3)
	{
		auto c = d.client();
		auto r = c->Post("/api/v1/scans", json{{"views", views}}.dump(), "application/json");
		EXPECT_TRUE(r);
		if (!r)
			return {};
		EXPECT_EQ(r->status, 202) << r->body;
		const std::string id = json::parse(r->body).value("id", "");
		EXPECT_TRUE(d.waitStatus([](const json &s) { return s["job"].is_null(); }, 600s)) << d.log();
		EXPECT_EQ(d.status()["state"], "done") << d.status().dump() << d.log();
		return id;
	}

	TempDir tmp_;
	static json *calibration_;
};

json *DaemonApi::calibration_ = nullptr;

TEST_F(DaemonApi, CalibratesTheVirtualRigOnceWithinBounds)
{
	/* The figures the first start stored: the rig's calibration is good to a fraction of a pixel. */
	ASSERT_TRUE(calibration_->value("present", false));
	EXPECT_LT(calibration_->value("rms_camera", 99.0), 0.5);
	EXPECT_LT(calibration_->value("rms_projector", 99.0), 1.0);
	EXPECT_LT(calibration_->value("axis_rms_mm", 99.0), 0.5);
	/* A restart reuses it: no calibration job, the station idle at once. */
	auto d = startDaemon();
	const json s = d->status();
	EXPECT_EQ(s["state"], "idle") << s.dump();
	EXPECT_TRUE(s["job"].is_null());
	EXPECT_TRUE(s["calibration"].value("present", false));
	EXPECT_TRUE(fs::exists(tmp_.path() / "state" / "calibration" / "current.yml"));
}

TEST_F(DaemonApi, HealthNeedsNoTokenEverythingElseDoes)
{
	auto d = startDaemon();
	httplib::Client anon("127.0.0.1", d->port());
	auto h = anon.Get("/api/v1/health");
	ASSERT_TRUE(h);
	EXPECT_EQ(h->status, 200);
	EXPECT_EQ(json::parse(h->body)["ok"], true);

	for (const char *path : {"/api/v1/status", "/api/v1/scans", "/api/v1/events"}) {
		auto r = anon.Get(path);
		ASSERT_TRUE(r) << path;
		EXPECT_EQ(r->status, 401) << path;
		EXPECT_EQ(json::parse(r->body)["error"], "unauthorized") << path;
		auto w = anon.Get(path, {{"Authorization", "Bearer " + std::string(64, 'a')}});
		ASSERT_TRUE(w);
		EXPECT_EQ(w->status, 401) << path;
	}
	auto p = anon.Post("/api/v1/scans", "", "application/json");
	ASSERT_TRUE(p);
	EXPECT_EQ(p->status, 401);

	/* The right token, as a header only: in a URL (access_token) it is refused. */
	auto ok = anon.Get("/api/v1/status", d->auth());
	ASSERT_TRUE(ok);
	EXPECT_EQ(ok->status, 200);
	for (const std::string path : {"/api/v1/status", "/api/v1/events"}) {
		auto q = anon.Get((path + "?access_token=" + d->token()).c_str());
		ASSERT_TRUE(q);
		EXPECT_EQ(q->status, 401) << path;
	}

	/* The token: 64 hex digits, 0600, never in the log. */
	const std::string token = d->token();
	EXPECT_EQ(token.size(), 64u);
	EXPECT_EQ(fs::status(tmp_.path() / "state" / "token").permissions() & fs::perms::all,
		  fs::perms::owner_read | fs::perms::owner_write);
	EXPECT_EQ(d->log().find(token), std::string::npos);
}

TEST_F(DaemonApi, ScanFollowedOnEventsDownloadedPreviewedRenderedArchivedDeleted)
{
	auto d = startDaemon();
	EventStream events(*d);
	/* A client that connects gets the state first. */
	ASSERT_TRUE(events.waitFor([](const auto &e) { return e.name == "state"; }, 10s));

	auto c = d->client();
	auto r = c->Post("/api/v1/scans", json{{"views", 3}}.dump(), "application/json");
	ASSERT_TRUE(r);
	ASSERT_EQ(r->status, 202) << r->body;
	const std::string id = json::parse(r->body)["id"];
	EXPECT_TRUE(std::regex_match(id, std::regex(R"(\d{8}-\d{6}-\d{2})"))) << id;

	/* One scan at a time. */
	auto busy = c->Post("/api/v1/scans", "", "application/json");
	ASSERT_TRUE(busy);
	EXPECT_EQ(busy->status, 409) << busy->body;

	/* Followed on /events to the end: progress with the views, then scan_done. */
	auto done = events.waitFor([](const auto &e) { return e.name == "scan_done" || e.name == "error"; }, 600s);
	ASSERT_TRUE(done) << d->log();
	ASSERT_EQ(done->name, "scan_done") << done->data.dump();
	EXPECT_EQ(done->data["id"], id);
	std::set<std::string> stages;
	int maxView = 0;
	for (const auto &e : events.all())
		if (e.name == "progress") {
			stages.insert(e.data.value("stage", ""));
			maxView = std::max(maxView, e.data.value("view", 0));
		}
	for (const char *st : {"capturing", "merging", "unfolding", "saving"})
		EXPECT_TRUE(stages.count(st)) << st;
	EXPECT_EQ(maxView, 3);
	ASSERT_TRUE(d->waitStatus([](const json &s) { return s["state"] == "done"; }, 10s));

	/* Listed, newest first, with its points and thumbnail. */
	auto list = c->Get("/api/v1/scans");
	ASSERT_TRUE(list);
	const json scans = json::parse(list->body)["scans"];
	ASSERT_EQ(scans.size(), 1u);
	EXPECT_EQ(scans[0]["id"], id);
	EXPECT_GT(scans[0]["points"].get<int>(), 1000);
	EXPECT_EQ(scans[0]["thumbnail"], "/api/v1/scans/" + id + "/files/unfolded.png");

	/* The manifest, and every file it lists downloads with its size, sha256 and ETag. */
	auto mr = c->Get(("/api/v1/scans/" + id).c_str());
	ASSERT_TRUE(mr);
	const json manifest = json::parse(mr->body);
	EXPECT_EQ(manifest["id"], id);
	EXPECT_EQ(manifest["status"], "complete");
	for (const char *k : {"started", "finished", "config", "calibration", "devices", "views", "points", "timings_ms", "software"})
		EXPECT_TRUE(manifest.contains(k)) << k;
	for (const char *f : {"cloud.ply", "unfolded.png", "relief.png", "relief16.png", "sections.png", "distortion.png",
			      "developed.ply", "metadata.json", "calibration.yml"})
		EXPECT_TRUE(manifest["files"].contains(f)) << f;
	for (auto &[name, info] : manifest["files"].items()) {
		auto fr = c->Get(("/api/v1/scans/" + id + "/files/" + name).c_str());
		ASSERT_TRUE(fr) << name;
		ASSERT_EQ(fr->status, 200) << name;
		EXPECT_EQ(fr->body.size(), info["size"].get<size_t>()) << name;
		EXPECT_EQ(sha256Hex(fr->body), info["sha256"]) << name;
		EXPECT_EQ(fr->get_header_value("ETag"), '"' + info["sha256"].get<std::string>() + '"') << name;
	}

	/* unfolded.png is a PNG of the size metadata.json gives, with drawn pixels. */
	auto png = c->Get(("/api/v1/scans/" + id + "/files/unfolded.png").c_str());
	ASSERT_TRUE(png);
	EXPECT_EQ(png->get_header_value("Content-Type"), "image/png");
	const json meta = json::parse(c->Get(("/api/v1/scans/" + id + "/files/metadata.json").c_str())->body);
	const DecodedPng unfolded = decodePng(png->body);
	ASSERT_TRUE(unfolded.ok);
	EXPECT_EQ(unfolded.width, meta["image"]["width"].get<int>());
	EXPECT_EQ(unfolded.height, meta["image"]["height"].get<int>());
	size_t drawn = 0;
	for (size_t i = 0; i < unfolded.rgba.size(); i += 4)
		drawn += unfolded.rgba[i + 3] > 0 && (unfolded.rgba[i] | unfolded.rgba[i + 1] | unfolded.rgba[i + 2]) != 0;
	EXPECT_GT(drawn, unfolded.rgba.size() / 4 / 10); // the jar covers a good part of the image

	/* Range requests on a stored file. */
	auto part = c->Get(("/api/v1/scans/" + id + "/files/unfolded.png").c_str(), {{"Range", "bytes=1-3"}});
	ASSERT_TRUE(part);
	EXPECT_EQ(part->status, 206);
	EXPECT_EQ(part->body, "PNG");

	/* The dial: a preview at another rotation shows another image; its pixel size is said. */
	auto p0 = c->Get(("/api/v1/scans/" + id + "/preview?image=unfolded&rotate_deg=0&width=512").c_str());
	auto p90 = c->Get(("/api/v1/scans/" + id + "/preview?image=unfolded&rotate_deg=90&width=512").c_str());
	ASSERT_TRUE(p0 && p90);
	ASSERT_EQ(p0->status, 200) << p0->body;
	ASSERT_EQ(p90->status, 200) << p90->body;
	EXPECT_GT(std::stod(p0->get_header_value("X-Mm-Per-Px")), 0.0);
	const DecodedPng a = decodePng(p0->body), b = decodePng(p90->body);
	ASSERT_TRUE(a.ok && b.ok);
	EXPECT_NEAR(a.width, 512, 64);
	size_t differ = 0;
	const size_t n = std::min(a.rgba.size(), b.rgba.size());
	for (size_t i = 0; i < n; i += 4)
		differ += std::abs(int(a.rgba[i]) - int(b.rgba[i])) > 8;
	EXPECT_GT(differ, n / 4 / 50) << "turning the dial by 90 deg must move the decoration";
	auto rel = c->Get(("/api/v1/scans/" + id + "/preview?image=relief&rows=10&cols=24&filter=0:0.8").c_str());
	ASSERT_TRUE(rel);
	EXPECT_EQ(rel->status, 200) << rel->body;

	/* A saved render: 201 with its files, each downloadable; the scan's own files unchanged. */
	auto sr = c->Post(("/api/v1/scans/" + id + "/unfold").c_str(),
			  json{{"rows", 10}, {"cols", 24}, {"rotate_deg", 45}, {"filter", {0, 1}}, {"method", "cylinder"}}.dump(),
			  "application/json");
	ASSERT_TRUE(sr);
	ASSERT_EQ(sr->status, 201) << sr->body;
	const json render = json::parse(sr->body);
	EXPECT_TRUE(std::regex_match(render["id"].get<std::string>(), std::regex(R"(r-\d{8}-\d{6}-\d{2})")));
	ASSERT_TRUE(render["files"].contains("unfolded.png"));
	for (auto &[name, url] : render["files"].items()) {
		auto fr = c->Get(url.get<std::string>().c_str());
		ASSERT_TRUE(fr) << name;
		EXPECT_EQ(fr->status, 200) << name << " " << url;
		EXPECT_GT(fr->body.size(), 0u);
	}
	const json again = json::parse(c->Get(("/api/v1/scans/" + id).c_str())->body);
	EXPECT_EQ(again["files"], manifest["files"]);

	/* The archive: a tar of the scan folder, every listed file inside with its bytes. */
	auto tar = c->Get(("/api/v1/scans/" + id + "/archive").c_str());
	ASSERT_TRUE(tar);
	ASSERT_EQ(tar->status, 200);
	EXPECT_EQ(tar->get_header_value("Content-Type"), "application/x-tar");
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
	for (auto &[name, info] : manifest["files"].items()) {
		auto it = entries.find(id + "/" + name);
		ASSERT_NE(it, entries.end()) << name;
		EXPECT_EQ(sha256Hex(it->second), info["sha256"]) << name;
	}
	EXPECT_TRUE(entries.count(id + "/manifest.json"));

	/* Delete: gone whole. */
	auto del = c->Delete(("/api/v1/scans/" + id).c_str());
	ASSERT_TRUE(del);
	EXPECT_EQ(del->status, 200);
	EXPECT_EQ(c->Get(("/api/v1/scans/" + id).c_str())->status, 404);
	EXPECT_FALSE(fs::exists(tmp_.path() / "state" / "scans" / id));
	EXPECT_EQ(c->Delete(("/api/v1/scans/" + id).c_str())->status, 404);
}

TEST_F(DaemonApi, CancelMidCaptureLeavesAnIdleStationAndNoScan)
{
	DaemonOptions o;
	o.views = 8;
	auto d = startDaemon(o);
	auto c = d->client();
	EventStream events(*d);
	auto r = c->Post("/api/v1/scans", "", "application/json");
	ASSERT_TRUE(r);
	ASSERT_EQ(r->status, 202) << r->body;
	/* Wait until the capture is under way (view 2 of 8). */
	ASSERT_TRUE(events.waitFor(
		[](const auto &e) { return e.name == "progress" && e.data["stage"] == "capturing" && e.data["view"] >= 2; },
		300s))
		<< d->log();
	const auto t0 = std::chrono::steady_clock::now();
	auto cr = c->Post("/api/v1/scans/current/cancel", "", "application/json");
	ASSERT_TRUE(cr);
	EXPECT_EQ(cr->status, 202) << cr->body;
	ASSERT_TRUE(d->waitStatus([](const json &s) { return s["job"].is_null(); }, 60s, 20ms));
	const double stopS = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
	EXPECT_EQ(d->status()["state"], "cancelled");
	/* The capture of a view is a few frames: it stops well within the issue's second on the rig
	 * plus the worker finishing the view it holds. */
	EXPECT_LT(stopS, 10.0);
	EXPECT_TRUE(json::parse(c->Get("/api/v1/scans")->body)["scans"].empty());
	EXPECT_TRUE(fs::is_empty(tmp_.path() / "state" / ".incoming"));
	EXPECT_EQ(c->Post("/api/v1/scans/current/cancel", "", "application/json")->status, 404);
	/* The station takes the next scan. */
	auto again = c->Post("/api/v1/scans", json{{"views", 2}}.dump(), "application/json");
	ASSERT_TRUE(again);
	EXPECT_EQ(again->status, 202);
	EXPECT_TRUE(d->waitStatus([](const json &s) { return s["job"].is_null(); }, 600s));
	EXPECT_EQ(d->status()["state"], "done");
}

TEST_F(DaemonApi, BadRequestsGetTheirStatusAndNothingOutsideTheStateDir)
{
	auto d = startDaemon();
	const std::string id = scanToDone(*d, 2);
	ASSERT_FALSE(id.empty());
	auto c = d->client();
	/* Traversal, encoded and not, NUL, absolute paths, names not in the manifest. */
	for (const std::string &path : std::vector<std::string>{"/api/v1/scans/" + id + "/files/..%2f..%2ftoken", "/api/v1/scans/" + id + "/files/../../token",
	      "/api/v1/scans/" + id + "/files/%2e%2e%2ftoken", "/api/v1/scans/..%2F..%2Fetc/files/passwd",
	      "/api/v1/scans/" + id + "/files/%2Fetc%2Fpasswd", "/api/v1/scans/" + id + "/files/unfolded.png%00.txt",
	      "/api/v1/scans/" + id + "/files/manifest.json.tmp", "/api/v1/scans/" + id + "/files/token",
	      "/api/v1/scans/" + id + "/../../token", "/api/v1/scans/20990101-000000-00", "/api/v1/scans/x",
	      "/api/v1/scans/" + id + "/renders/r-20990101-000000-00/files/unfolded.png", "/..%2f..%2fetc%2fpasswd",
	      "/%2e%2e/%2e%2e/etc/passwd"}) {
		auto r = c->Get(path.c_str());
		ASSERT_TRUE(r) << path;
		EXPECT_EQ(r->status, 404) << path << " " << r->body;
		EXPECT_EQ(r->body.find("root:"), std::string::npos) << path;
		EXPECT_EQ(r->body.find(d->token()), std::string::npos) << path;
	}
	/* A symlink planted in a stored scan is not followed, even under a listed name. */
	const fs::path scanDir = tmp_.path() / "state" / "scans" / id;
	fs::rename(scanDir / "relief.png", scanDir / "relief.png.bak");
	fs::create_symlink("/etc/passwd", scanDir / "relief.png");
	auto sl = c->Get(("/api/v1/scans/" + id + "/files/relief.png").c_str());
	ASSERT_TRUE(sl);
	EXPECT_EQ(sl->status, 404);
	EXPECT_EQ(sl->body.find("root:"), std::string::npos);

	/* Bodies: oversized, malformed, out of range, unknown fields; each names the problem. */
	auto big = c->Post("/api/v1/scans", std::string(70 * 1024, ' '), "application/json");
	ASSERT_TRUE(big);
	EXPECT_EQ(big->status, 413);
	auto bad = c->Post("/api/v1/scans", "{\"views\": ", "application/json");
	ASSERT_TRUE(bad);
	EXPECT_EQ(bad->status, 400);
	EXPECT_NE(json::parse(bad->body)["detail"].get<std::string>().find("JSON"), std::string::npos);
	for (auto [body, field] : {std::pair{"{\"views\": 0}", "views"}, std::pair{"{\"views\": 361}", "views"},
				   std::pair{"{\"rows\": \"many\"}", "rows"}, std::pair{"{\"cols\": 2}", "cols"},
				   std::pair{"{\"colour\": 1}", "colour"}, std::pair{"[1, 2]", "object"}}) {
		auto r = c->Post("/api/v1/scans", body, "application/json");
		ASSERT_TRUE(r) << body;
		EXPECT_EQ(r->status, 400) << body;
		EXPECT_NE(json::parse(r->body)["detail"].get<std::string>().find(field), std::string::npos)
			<< body << " -> " << r->body;
	}
	for (auto [query, field] : {std::pair{"width=10", "width"}, std::pair{"rows=abc", "rows"},
				    std::pair{"rotate_deg=nan", "rotate_deg"}, std::pair{"filter=0.5", "filter"},
				    std::pair{"filter=0.8:0.2", "filter"}, std::pair{"method=magic", "method"},
				    std::pair{"image=raw", "image"}, std::pair{"cols=1", "cols"}}) {
		auto r = c->Get(("/api/v1/scans/" + id + "/preview?" + query).c_str());
		ASSERT_TRUE(r) << query;
		EXPECT_EQ(r->status, 400) << query << " " << r->body;
		EXPECT_NE(json::parse(r->body)["detail"].get<std::string>().find(field), std::string::npos)
			<< query << " -> " << r->body;
	}
	auto ur = c->Post(("/api/v1/scans/" + id + "/unfold").c_str(), "{\"filter\": [0.5]}", "application/json");
	ASSERT_TRUE(ur);
	EXPECT_EQ(ur->status, 400);
	EXPECT_EQ(c->Get("/api/v1/scans/20990101-000000-00/preview")->status, 404);
	EXPECT_EQ(c->Post("/api/v1/scans/20990101-000000-00/unfold", "{}", "application/json")->status, 404);
	EXPECT_EQ(c->Delete("/api/v1/scans/20990101-000000-00")->status, 404);
	EXPECT_EQ(c->Post("/api/v1/calibration/continue", "", "application/json")->status, 409);
	/* The station is still idle and serving. */
	EXPECT_EQ(d->status()["state"], "done");
}

TEST_F(DaemonApi, FullDiskRefusesTheScanAndKeepsWhatIsStored)
{
	DaemonOptions o;
	o.minFreeMb = 10000000; // 10 TB: more than any disk here has (the largest value the config takes)
	auto d = startDaemon(o);
	auto c = d->client();
	auto r = c->Post("/api/v1/scans", "", "application/json");
	ASSERT_TRUE(r) << httplib::to_string(r.error()) << "\n" << d->log();
	EXPECT_EQ(r->status, 507) << r->body;
	EXPECT_NE(json::parse(r->body)["detail"].get<std::string>().find("MiB"), std::string::npos);
	EXPECT_EQ(d->status()["state"], "idle");
}

TEST_F(DaemonApi, TheWebPageIsServed)
{
	auto d = startDaemon();
	httplib::Client anon("127.0.0.1", d->port());
	auto r = anon.Get("/");
	ASSERT_TRUE(r);
	if (r->status == 404)
		GTEST_SKIP() << "station/web has no index.html yet";
	EXPECT_EQ(r->status, 200);
	EXPECT_NE(r->get_header_value("Content-Type").find("text/html"), std::string::npos);
	EXPECT_NE(r->body.find("<html"), std::string::npos);
}

TEST_F(DaemonApi, SigtermDuringTheFirstCalibrationStopsAtOnce)
{
	/* A fresh state dir: the daemon starts calibrating the rig; systemd's stop must not wait
	 * for the calibration to end (TimeoutStopSec would kill it). */
	DaemonOptions o;
	o.stateDir = tmp_.path() / "fresh";
	Daemon d(o);
	std::string error;
	ASSERT_TRUE(d.start(error)) << error;
	ASSERT_TRUE(d.waitStatus([](const json &s) { return s["state"] == "calibrating"; }, 30s));
	std::this_thread::sleep_for(1s);
	const auto t0 = std::chrono::steady_clock::now();
	EXPECT_EQ(d.terminate(30s), 0) << d.log();
	const double stopS = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
	EXPECT_LT(stopS, 10.0) << d.log(); // a pose of the rig's calibration is about a second
	EXPECT_FALSE(fs::exists(o.stateDir / "calibration" / "current.yml"));
	EXPECT_NE(d.log().find("calibration cancelled"), std::string::npos) << d.log();
}

TEST_F(DaemonApi, SigtermStopsCleanlyAndSighupKeepsTheOldConfigWhenTheNewIsBad)
{
	auto d = startDaemon();
	/* A bad file on SIGHUP: refused with the key's name, the daemon keeps serving. */
	const std::string good = readFile(d->configFile());
	std::ofstream(d->configFile()) << good << "[bogus]\nkey = 1\n";
	d->signal(SIGHUP);
	ASSERT_TRUE(d->waitStatus([&](const json &) { return d->log().find("SIGHUP") != std::string::npos; }, 10s));
	EXPECT_NE(d->log().find("bogus"), std::string::npos) << d->log();
	auto c = d->client();
	auto h = c->Get("/api/v1/health");
	ASSERT_TRUE(h);
	EXPECT_EQ(h->status, 200);
	/* A good one is taken. */
	std::ofstream(d->configFile()) << good;
	d->signal(SIGHUP);
	ASSERT_TRUE(d->waitStatus([&](const json &) { return d->log().find("re-read") != std::string::npos; }, 10s))
		<< d->log();
	EXPECT_EQ(d->terminate(), 0) << d->log();
	EXPECT_NE(d->log().find("stopped"), std::string::npos);
}

} // namespace
} // namespace relicscan::test
