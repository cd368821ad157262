/* The archive ([archive]): stored scans copied as BagIt bags by rclone to real servers on loopback
 * that the test starts (rclone serve webdav / sftp over a local folder), through a server killed
 * mid-transfer and a daemon killed with -9 mid-transfer. The truth: the server's folder, where
 * every bag must validate by RFC 8493's rules and match the scan's own files, once. */
#include <gtest/gtest.h>

#include <csignal>
#include <fcntl.h>
#include <random>
#include <regex>
#include <set>
#include <sstream>
#include <sys/wait.h>
#include <unistd.h>

#include "archive_sync.h"
#include "bagit.h"
#include "daemon_harness.h"
#include "find_record.h"
#include "scan_store.h"
#include "station_config.h"
#include "test_data.h"

namespace relicscan::test
{
namespace
{

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;
using station::ArchiveSync;

#define REQUIRE_RCLONE()                                                                           \
	if (station::findExecutable("rclone").empty())                                             \
	GTEST_SKIP()                                                                               \
	    << "rclone is not installed (apt-get install rclone; scripts/setup-debian.sh does): "  \
	       "the archive's tests need it"

/* `rclone serve webdav|sftp ROOT` on a loopback port, as a child process of the test. */
class RcloneServer
{
    public:
	RcloneServer(std::string kind, fs::path root, fs::path work)
	    : kind_(std::move(kind))
	    , root_(std::move(root))
	    , work_(std::move(work))
	{
		fs::create_directories(root_);
		port_ = freeLoopbackPort();
	}
	~RcloneServer() { stop(); }

	bool start()
	{
		const std::string addr = "127.0.0.1:" + std::to_string(port_);
		std::vector<std::string> args {station::findExecutable("rclone"), "serve", kind_,
		    root_.string(), "--addr", addr, "--config", "/dev/null", "--cache-dir",
		    (work_ / "server-cache").string()};
		if (kind_ == "sftp")
			args.insert(args.end(), {"--user", "relic", "--pass", "scan"});
		pid_ = ::fork();
		if (pid_ == 0) {
			const int fd = ::open((work_ / (kind_ + "-server.log")).c_str(),
			    O_WRONLY | O_CREAT | O_APPEND, 0644);
			::dup2(fd, 1);
			::dup2(fd, 2);
			std::vector<char *> argv;
			for (auto &a : args)
				argv.push_back(a.data());
			argv.push_back(nullptr);
			::execv(argv[0], argv.data());
			::_exit(127);
		}
		/* Up when the port takes a connection. */
		for (int i = 0; i < 100; ++i) {
			const int fd = connectFrom("127.0.0.1", port_);
			if (fd >= 0) {
				::close(fd);
				return true;
			}
			std::this_thread::sleep_for(100ms);
		}
		return false;
	}
	void stop()
	{
		if (pid_ <= 0)
			return;
		::kill(pid_, SIGKILL);
		::waitpid(pid_, nullptr, 0);
		pid_ = -1;
	}

	/* rclone's config naming this server as the remote "site". */
	fs::path writeClientConfig()
	{
		const fs::path conf = work_ / (kind_ + "-rclone.conf");
		std::ofstream c(conf);
		if (kind_ == "webdav") {
			c << "[site]\ntype = webdav\nurl = http://127.0.0.1:" << port_
			  << "\nvendor = other\n";
		} else {
			/* The password as rclone's config holds it: rclone obscure. */
			std::string obscured;
			{
				const std::string cmd
				    = station::findExecutable("rclone") + " obscure scan";
				FILE *p = ::popen(cmd.c_str(), "r");
				char buf[256] = {};
				if (p && std::fgets(buf, sizeof buf, p))
					obscured = buf;
				if (p)
					::pclose(p);
				while (!obscured.empty() && obscured.back() == '\n')
					obscured.pop_back();
			}
			c << "[site]\ntype = sftp\nhost = 127.0.0.1\nport = " << port_
			  << "\nuser = relic\npass = " << obscured << "\nshell_type = none\n";
		}
		return conf;
	}
	const fs::path &root() const { return root_; }

    private:
	std::string kind_;
	fs::path root_, work_;
	int port_ = 0;
	pid_t pid_ = -1;
};

/* Stored scans, made with the store as the scan job makes them: a cloud of random bytes
 * (incompressible, so a bandwidth limit holds) and a small text. */
std::vector<std::string> makeScans(const fs::path &state, int count, size_t bytes)
{
	station::ScanStore store;
	EXPECT_TRUE(store.open(state).ok());
	std::mt19937_64 rng(42);
	std::vector<std::string> ids;
	for (int i = 0; i < count; ++i) {
		const std::string id = store.newScanId();
		std::unique_ptr<station::StagedScan> staged;
		EXPECT_TRUE(store.beginScan(id, staged).ok());
		std::string cloud(bytes, '\0');
		for (auto &c : cloud)
			c = static_cast<char>(rng());
		std::ofstream(staged->file("cloud.ply"), std::ios::binary) << cloud;
		std::ofstream(staged->file("notes.txt")) << "scan " << i << "\n";
		/* The find's record, as a scan started with one stores it (find_record.h). */
		EXPECT_TRUE(station::writeNewRecord(fs::path(staged->file(station::kRecordFileName)).parent_path(),
						    {{"site", "KH"}, {"context", std::to_string(1000 + i)}},
						    "2026-12-24T05:00:00Z")
				.ok());
		EXPECT_TRUE(
		    staged
			->commit({{"id", id}, {"status", "complete"},
			    {"started", "2026-12-24T05:00:0" + std::to_string(i) + "Z"}})
			.ok());
		ids.push_back(id);
	}
	return ids;
}

/* The bag of scan id on the server: valid by the RFC's rules, its payload the scan's files. */
void expectArchivedBag(const fs::path &remoteRoot, const fs::path &state, const std::string &id)
{
	const fs::path bag = remoteRoot / id;
	const Status st = station::validateBag(bag);
	EXPECT_TRUE(st.ok()) << id << ": " << st.message();
	const fs::path scan = state / "scans" / id;
	for (const char *name : {"cloud.ply", "notes.txt", "manifest.json"}) {
		if (!fs::exists(scan / name))
			continue; // freed
		EXPECT_EQ(
		    sha256Hex(readFile(bag / "data" / name)), sha256Hex(readFile(scan / name)))
		    << id << "/" << name;
	}
	const std::string info = readFile(bag / "bag-info.txt");
	EXPECT_NE(info.find("External-Identifier: " + id + "\n"), std::string::npos) << info;
	EXPECT_NE(info.find("Find-Context: 10"), std::string::npos) << info;
}

station::StationConfig archiveConfig(
    const fs::path &state, const fs::path &rcloneConf, const std::string &bwlimit)
{
	station::StationConfig c;
	c.storage.stateDir = state;
	c.host.name = "station-a";
	c.archive.enabled = true;
	c.archive.remote = "site:dig-2026/station-a";
	c.archive.rcloneConfig = rcloneConf;
	c.archive.bwlimit = bwlimit;
	c.archive.sourceOrganization = "Khirbet Survey";
	c.archive.retryMinS = 1;
	c.archive.retryMaxS = 2;
	return c;
}

bool waitFor(const std::function<bool()> &pred, std::chrono::seconds timeout)
{
	const auto until = std::chrono::steady_clock::now() + timeout;
	while (std::chrono::steady_clock::now() < until) {
		if (pred())
			return true;
		std::this_thread::sleep_for(100ms);
	}
	return pred();
}

TEST(Archive, EveryScanArrivesAsAValidBagAndOnlyAfterItsChecksumsMatch)
{
	REQUIRE_RCLONE();
	TempDir tmp;
	const fs::path state = tmp.path() / "state";
	const auto ids = makeScans(state, 3, 200'000);
	RcloneServer server("webdav", tmp.path() / "remote", tmp.path());
	ASSERT_TRUE(server.start());
	const fs::path remoteBase = server.root() / "dig-2026" / "station-a";
	/* A bag on the remote already, of the right size but the wrong bytes (a copy torn by an
	 * earlier life): WebDAV gives rclone no checksum, so copy --checksum takes it for whole by
	 * its size. Only the read-back catches it; the scan is sent again, every file. */
	fs::create_directories(remoteBase / ids[1] / "data");
	std::ofstream(remoteBase / ids[1] / "data" / "cloud.ply", std::ios::binary)
	    << std::string(200'000, 'x');

	station::ScanStore store;
	ASSERT_TRUE(store.open(state).ok());
	ArchiveSync sync(store, archiveConfig(state, server.writeClientConfig(), "off"));
	ASSERT_TRUE(sync.start().ok());
	bool sawFailure = false;
	ASSERT_TRUE(waitFor(
	    [&] {
		    int archived = 0;
		    for (const auto &id : ids) {
			    const json s = sync.stateOf(id);
			    if (s.is_object() && s["state"] == "failed") {
				    sawFailure = true;
				    EXPECT_EQ(id, ids[1]) << s.dump();
				    EXPECT_NE(s.value("reason", "")
						  .find("cloud.ply's SHA-256 on the remote"),
					std::string::npos)
					<< s.dump();
			    }
			    archived += s.is_object() && s["state"] == "archived";
		    }
		    return archived == 3;
	    },
	    60s))
	    << sync.status().dump();
	sync.stop();
	EXPECT_TRUE(sawFailure) << "the torn copy was taken for archived";
	for (const auto &id : ids)
		expectArchivedBag(remoteBase, state, id);
	const std::string info = readFile(remoteBase / ids[0] / "bag-info.txt");
	EXPECT_NE(info.find("Source-Organization: Khirbet Survey\n"), std::string::npos) << info;
	EXPECT_NE(
	    info.find("Internal-Sender-Identifier: station-a/" + ids[0] + "\n"), std::string::npos)
	    << info;
	/* The queue on disk says so, and nothing is left of the bags in the state dir. */
	std::map<std::string, station::ArchiveRecord> q;
	ASSERT_TRUE(station::loadArchiveQueue(state / "archive" / "queue.json", q).ok());
	ASSERT_EQ(q.size(), 3u);
	for (const auto &id : ids) {
		EXPECT_EQ(q[id].state, station::ArchiveState::Archived) << id;
		EXPECT_EQ(q[id].attempts, id == ids[1] ? 1 : 0) << id;
	}
	EXPECT_TRUE(fs::is_empty(state / "archive" / "bags"));
	/* Nothing deleted on the station. */
	for (const auto &id : ids)
		EXPECT_TRUE(store.verify(id).ok()) << id;
}

/* A queue file that does not read (a damaged disk: a crash never tears it) is kept aside and every
 * stored scan queued again, rather than the daemon refusing to start. */
TEST(Archive, AnUnreadableQueueIsKeptAsideAndTheScansQueuedAgain)
{
	TempDir tmp;
	const fs::path state = tmp.path() / "state";
	const auto ids = makeScans(state, 2, 1000);
	fs::create_directories(state / "archive");
	std::ofstream(state / "archive" / "queue.json") << "{\"version\": 1, \"sc";
	station::ScanStore store;
	ASSERT_TRUE(store.open(state).ok());
	/* A remote nobody answers: the scans stay queued or fail, they are not archived. */
	std::ofstream(tmp.path() / "rclone.conf") << "[site]\ntype = webdav\nurl = http://127.0.0.1:1\n";
	ArchiveSync sync(store, archiveConfig(state, tmp.path() / "rclone.conf", "off"));
	ASSERT_TRUE(sync.start().ok());
	EXPECT_EQ(readFile(state / "archive" / "queue.json.unreadable"), "{\"version\": 1, \"sc");
	EXPECT_TRUE(waitFor([&] { return sync.stateOf(ids[0]).is_object() && sync.stateOf(ids[1]).is_object(); }, 10s));
	sync.stop();
	std::map<std::string, station::ArchiveRecord> q;
	ASSERT_TRUE(station::loadArchiveQueue(state / "archive" / "queue.json", q).ok());
	EXPECT_EQ(q.size(), 2u);
	for (const auto &[id, r] : q)
		EXPECT_NE(r.state, station::ArchiveState::Archived) << id;
}

/* [storage] free_archived with a disk that never has min_free_mb free: every scan goes, but never
 * before it is archived. */
TEST(Archive, FreeArchivedRemovesOnlyArchivedScans)
{
	REQUIRE_RCLONE();
	TempDir tmp;
	const fs::path state = tmp.path() / "state";
	const auto ids = makeScans(state, 3, 200'000);
	RcloneServer server("webdav", tmp.path() / "remote", tmp.path());
	ASSERT_TRUE(server.start());
	station::ScanStore store;
	ASSERT_TRUE(store.open(state).ok());
	station::StationConfig c = archiveConfig(state, server.writeClientConfig(), "1M");
	c.storage.freeArchived = true;
	c.storage.minFreeMb = 10'000'000; // 10 TB
	ArchiveSync sync(store, c);
	ASSERT_TRUE(sync.start().ok());
	ASSERT_TRUE(waitFor(
	    [&] {
		    int gone = 0;
		    for (const auto &id : ids)
			    if (!store.exists(id)) {
				    EXPECT_EQ(sync.stateOf(id).value("state", ""), "archived")
					<< id << " removed unarchived";
				    ++gone;
			    }
		    return gone == 3;
	    },
	    60s))
	    << sync.status().dump();
	sync.stop();
	for (const auto &id : ids)
		expectArchivedBag(server.root() / "dig-2026" / "station-a", state, id);
	std::map<std::string, station::ArchiveRecord> q;
	ASSERT_TRUE(station::loadArchiveQueue(state / "archive" / "queue.json", q).ok());
	for (const auto &id : ids)
		EXPECT_TRUE(q[id].freed && q[id].state == station::ArchiveState::Archived) << id;
}

TEST(Archive, AServerKilledMidTransferIsRetriedUntilEveryBagIsWhole)
{
	REQUIRE_RCLONE();
	TempDir tmp;
	const fs::path state = tmp.path() / "state";
	const auto ids = makeScans(state, 2, 600'000);
	RcloneServer server("sftp", tmp.path() / "remote", tmp.path());
	ASSERT_TRUE(server.start());
	station::ScanStore store;
	ASSERT_TRUE(store.open(state).ok());
	/* 300 KiB/s: a scan takes two seconds, so the kill lands inside its transfer. */
	ArchiveSync sync(store, archiveConfig(state, server.writeClientConfig(), "300k"));
	ASSERT_TRUE(sync.start().ok());
	ASSERT_TRUE(waitFor(
	    [&] {
		    const json s = sync.stateOf(ids[0]);
		    return s.is_object() && s["state"] == "sending" && s.contains("progress")
			&& s["progress"].value("phase", "") == "payload"
			&& s["progress"].value("bytes", 0) > 100'000;
	    },
	    30s))
	    << sync.status().dump();
	server.stop();
	ASSERT_TRUE(
	    waitFor([&] { return sync.stateOf(ids[0]).value("state", "") == "failed"; }, 60s))
	    << sync.status().dump();
	const json failed = sync.stateOf(ids[0]);
	EXPECT_FALSE(failed.value("reason", "").empty()) << failed.dump();
	std::this_thread::sleep_for(1500ms); // an outage of more than one backoff
	ASSERT_TRUE(server.start());
	ASSERT_TRUE(waitFor(
	    [&] {
		    return sync.stateOf(ids[0]).value("state", "") == "archived"
			&& sync.stateOf(ids[1]).value("state", "") == "archived";
	    },
	    60s))
	    << sync.status().dump();
	sync.stop();
	const fs::path remoteBase = server.root() / "dig-2026" / "station-a";
	for (const auto &id : ids)
		expectArchivedBag(remoteBase, state, id);
	std::set<std::string> folders;
	for (const auto &e : fs::directory_iterator(remoteBase))
		folders.insert(e.path().filename());
	EXPECT_EQ(folders, std::set<std::string>(ids.begin(), ids.end()));
}

/* kill -9 of the daemon while a bag is on its way, and again after the restart: every scan
 * archived exactly once (one "archived" line per scan over all the daemon's lives, the queue
 * file), every bag whole on the server, the sending rclone gone with its daemon. */
TEST(DaemonArchive, Kill9MidTransferLosesNothingAndRepeatsNothing)
{
	REQUIRE_RCLONE();
	TempDir tmp;
	const fs::path state = tmp.path() / "state";
	const auto ids = makeScans(state, 3, 800'000);
	RcloneServer server("webdav", tmp.path() / "remote", tmp.path());
	ASSERT_TRUE(server.start());
	DaemonOptions o;
	o.stateDir = state;
	/* Mock devices: no scan is taken here, and the virtual rig would calibrate itself
	 * meanwhile. */
	o.drivers = "turntable = \"mock\"\ncamera = \"mock\"\nprojector = \"mock\"\n";
	o.extraConfig
	    = "[archive]\nenabled = true\nremote = \"site:dig-2026/station-a\"\nrclone_config = \""
	    + server.writeClientConfig().string()
	    + "\"\nbwlimit = \"400k\"\nretry_min_s = 1\nretry_max_s = 2\nsource_organization = "
	      "\"Khirbet Survey\"\n";
	auto scans = [](Daemon &d) {
		auto r = d.client()->Get("/api/v1/scans", d.auth());
		return r && r->status == 200 ? json::parse(r->body)["scans"] : json::array();
	};
	auto stateOf = [&](Daemon &d, const std::string &id) {
		for (const json &s : scans(d))
			if (s["id"] == id && s["archive"].is_object())
				return s["archive"];
		return json();
	};
	for (int life = 0; life < 2; ++life) {
		auto d = std::make_unique<Daemon>(o);
		std::string error;
		ASSERT_TRUE(d->start(error)) << error;
		/* The scan being sent (the oldest not archived), well into its payload. */
		const std::string target = ids[life];
		ASSERT_TRUE(waitFor(
		    [&] {
			    const json a = stateOf(*d, target);
			    return a.is_object() && a["state"] == "sending"
				&& a.contains("progress")
				&& a["progress"].value("bytes", 0) > 100'000;
		    },
		    60s))
		    << scans(*d).dump() << d->log();
		const json st = d->status();
		EXPECT_EQ(st["archive"]["current"], target) << st.dump();
		/* The rclone sending it runs at nice 19 (the scan's own work comes first). */
		int rclones = 0;
		for (const auto &e : fs::directory_iterator("/proc")) {
			const std::string cmdline = readFile(e.path() / "cmdline");
			if (cmdline.find("rclone") == std::string::npos ||
			    cmdline.find(state.string() + "/archive/cache") == std::string::npos)
				continue;
			std::istringstream stat(readFile(e.path() / "stat"));
			std::string field;
			for (int i = 0; i < 19 && stat >> field; ++i) {
			} // field 19: nice (the command's name holds no space here)
			EXPECT_EQ(field, "19") << e.path();
			++rclones;
		}
		EXPECT_EQ(rclones, 1);
		d->kill9();
		/* The rclone it ran went with it (PR_SET_PDEATHSIG). */
		std::this_thread::sleep_for(300ms);
		for (const auto &e : fs::directory_iterator("/proc")) {
			const std::string cmdline = readFile(e.path() / "cmdline");
			EXPECT_EQ(
			    cmdline.find(state.string() + "/scans/" + target), std::string::npos)
			    << "an rclone of the killed daemon still runs: " << e.path();
		}
	}
	auto d = std::make_unique<Daemon>(o);
	std::string error;
	ASSERT_TRUE(d->start(error)) << error;
	ASSERT_TRUE(waitFor(
	    [&] {
		    int archived = 0;
		    for (const json &s : scans(*d))
			    archived
				+= s["archive"].is_object() && s["archive"]["state"] == "archived";
		    return archived == 3;
	    },
	    90s))
	    << scans(*d).dump() << d->log();
	const std::string log = d->log(); // every life's, appended
	for (const auto &id : ids) {
		size_t n = 0;
		for (size_t at = 0; (at = log.find(id + " archived:", at)) != std::string::npos;
		     ++at)
			++n;
		EXPECT_EQ(n, 1u) << id << " archived " << n << " times:\n" << log;
		expectArchivedBag(server.root() / "dig-2026" / "station-a", state, id);
	}
	EXPECT_EQ(d->terminate(), 0);
}

/* The target: 20 scans over a link limited to 1 MB/s with two outages of the server (SFTP
 * killed while a scan is being sent, back 2 s later): all archived, none lost, none twice. */
TEST(DaemonArchive, TwentyScansAt1MBpsThroughTwoOutages)
{
	REQUIRE_RCLONE();
	TempDir tmp;
	const fs::path state = tmp.path() / "state";
	const auto ids = makeScans(state, 20, 300'000);
	RcloneServer server("sftp", tmp.path() / "remote", tmp.path());
	ASSERT_TRUE(server.start());
	DaemonOptions o;
	o.stateDir = state;
	o.drivers = "turntable = \"mock\"\ncamera = \"mock\"\nprojector = \"mock\"\n";
	o.extraConfig
	    = "[archive]\nenabled = true\nremote = \"site:dig-2026/station-a\"\nrclone_config = \""
	    + server.writeClientConfig().string()
	    + "\"\nbwlimit = \"1M\"\nretry_min_s = 1\nretry_max_s = 2\n";
	Daemon d(o);
	std::string error;
	ASSERT_TRUE(d.start(error)) << error;
	auto scans = [&] {
		auto r = d.client()->Get("/api/v1/scans", d.auth());
		return r && r->status == 200 ? json::parse(r->body)["scans"] : json::array();
	};
	auto count = [&](const char *state) {
		int n = 0;
		for (const json &s : scans())
			n += s["archive"].is_object() && s["archive"]["state"] == state;
		return n;
	};
	const auto t0 = std::chrono::steady_clock::now();
	for (int outage : {4, 12}) {
		/* While the scan after the first `outage` ones is on its way (in any of its phases:
		 * at 1 MB/s its payload takes 0.3 s, less than rclone's stats interval). */
		ASSERT_TRUE(waitFor(
		    [&] {
			    for (const json &s : scans())
				    if (s["id"] == ids[outage] && s["archive"].is_object()
					&& s["archive"]["state"] == "sending")
					    return true;
			    return false;
		    },
		    90s))
		    << scans().dump();
		server.stop();
		/* rclone gives up within its --timeout (30 s of no progress) and its retries. */
		ASSERT_TRUE(waitFor([&] { return count("failed") > 0; }, 90s)) << scans().dump();
		std::this_thread::sleep_for(2s);
		ASSERT_TRUE(server.start());
	}
	ASSERT_TRUE(waitFor([&] { return count("archived") == 20; }, 120s))
	    << scans().dump() << d.log();
	const double seconds
	    = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
	const std::string log = d.log();
	std::set<std::string> folders;
	for (const auto &e : fs::directory_iterator(server.root() / "dig-2026" / "station-a"))
		folders.insert(e.path().filename());
	EXPECT_EQ(folders, std::set<std::string>(ids.begin(), ids.end()))
	    << "lost or extra bags on the remote";
	for (const auto &id : ids) {
		size_t n = 0;
		for (size_t at = 0; (at = log.find(id + " archived:", at)) != std::string::npos;
		     ++at)
			++n;
		EXPECT_EQ(n, 1u) << id;
		expectArchivedBag(server.root() / "dig-2026" / "station-a", state, id);
	}
	size_t failures = 0;
	for (size_t at = 0; (at = log.find("not archived (attempt", at)) != std::string::npos; ++at)
		++failures;
	std::printf("20 scans of 300 kB at 1M with two outages: all archived in %.1f s, %zu failed "
		    "attempts\n",
	    seconds, failures);
	EXPECT_GE(failures, 2u);
	EXPECT_EQ(d.terminate(), 0);
}

} // namespace
} // namespace relicscan::test
