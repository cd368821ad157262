/* The crash-safe scan store against the file system: what is visible when, what the manifest's
 * sums are (recomputed here with OpenSSL independently of the store), what is refused. */
#include <array>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <archive.h>
#include <archive_entry.h>
#include <gtest/gtest.h>
#include <openssl/evp.h>

#include "scan_store.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::station;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string readAll(const fs::path &p)
{
	std::ifstream f(p, std::ios::binary);
	return {std::istreambuf_iterator<char>(f), {}};
}

void writeBytes(const fs::path &p, const std::string &data)
{
	std::ofstream f(p, std::ios::binary | std::ios::trunc);
	f << data;
}

/* The test's own SHA-256 of bytes (one EVP_Digest call, not the store's streaming code). */
std::string sha256Of(const std::string &data)
{
	unsigned char md[EVP_MAX_MD_SIZE];
	unsigned len = 0;
	EXPECT_EQ(EVP_Digest(data.data(), data.size(), md, &len, EVP_sha256(), nullptr), 1);
	char hex[2 * EVP_MAX_MD_SIZE + 1];
	for (unsigned i = 0; i < len; ++i)
		std::snprintf(hex + 2 * i, 3, "%02x", md[i]);
	return std::string(hex, 2 * len);
}

/* Pseudo-random bytes of a given length (a file's content the test knows). */
std::string bytes(size_t n, unsigned seed)
{
	std::string s(n, '\0');
	uint32_t x = seed * 2654435761u + 1;
	for (auto &c : s) {
		x ^= x << 13;
		x ^= x >> 17;
		x ^= x << 5;
		c = char(x & 0xff);
	}
	return s;
}

/* coreutils' sha256sum of a file: a second implementation, outside this process. */
std::string sha256sumOf(const fs::path &p)
{
	FILE *f = ::popen(("sha256sum '" + p.string() + "'").c_str(), "r");
	if (!f)
		return {};
	char buf[256] = {};
	const size_t n = std::fread(buf, 1, sizeof buf - 1, f);
	::pclose(f);
	return std::string(buf, n).substr(0, 64);
}

size_t entries(const fs::path &dir)
{
	std::error_code ec;
	return size_t(std::distance(fs::directory_iterator(dir, ec), fs::directory_iterator()));
}

/* A typical scan's files, as the daemon writes them into the staged folder. */
std::map<std::string, std::string> sampleFiles()
{
	return {{"cloud.ply", bytes(300'000, 1)},
		{"unfolded.png", bytes(70'001, 2)},
		{"relief16.png", bytes(12'345, 3)},
		{"metadata.json", "{\"rows\": 20}\n"},
		{"calibration.yml", "%YAML:1.0\nrms: 0.1\n"},
		{"empty.txt", ""}};
}

std::string commitScan(ScanStore &store, const std::map<std::string, std::string> &files, json *written = nullptr)
{
	const std::string id = store.newScanId();
	std::unique_ptr<StagedScan> staged;
	EXPECT_TRUE(store.beginScan(id, staged).ok());
	if (!staged)
		return {};
	for (const auto &[name, data] : files) {
		fs::create_directories(staged->file(name).parent_path());
		writeBytes(staged->file(name), data);
	}
	json manifest = {{"id", id}, {"status", "complete"}, {"started", "2026-12-16T14:15:02Z"},
			 {"points", {{"final", 651912}}}};
	const Status s = staged->commit(manifest, written);
	EXPECT_TRUE(s.ok()) << s.message();
	return id;
}

} // namespace

TEST(ScanStoreIds, ScanIdPatterns)
{
	for (const char *ok : {"20261216-141502-00", "20261216-235959-99", "20240229-000000-07", "20000229-120000-00",
			       "19700101-000000-00", "20261231-235959-42"})
		EXPECT_TRUE(isValidScanId(ok)) << ok;
	for (const char *bad : {"", "20261301-000000-00", "20261200-000000-00", "20261232-000000-00", "20261131-000000-00",
				"20260229-000000-00", "21000229-000000-00", "20261216-240000-00", "20261216-236000-00",
				"20261216-235960-00", "20261216-141502-0", "20261216-141502-000", "20261216_141502-00",
				"20261216-141502_00", "2026121a-141502-00", "../x", "..", "%2e%2e", "20261216-141502-0a",
				" 20261216-141502-00", "20261216-141502-00 ", "20261216-141502-00/", "/20261216-141502-00",
				"19691231-235959-00", "r-20261216-141502-00", "2026-12-16-14150200"})
		EXPECT_FALSE(isValidScanId(bad)) << bad;
	EXPECT_FALSE(isValidScanId(std::string_view("20261216-141502-00\0", 19)));
	EXPECT_FALSE(isValidScanId(std::string_view("20261216-1415\002-00", 18)));

	EXPECT_TRUE(isValidRenderId("r-20261216-141502-00"));
	for (const char *bad : {"20261216-141502-00", "R-20261216-141502-00", "r-20261301-141502-00", "r-", "r-../x",
				"rr20261216-141502-00", "r-20261216-141502-00x"})
		EXPECT_FALSE(isValidRenderId(bad)) << bad;
}

TEST(ScanStoreIds, FileNamePatterns)
{
	for (const char *ok : {"manifest.json", "cloud.ply", "relief16.png", "a.b.c", "developed_mesh.ply", "x1.tar.gz",
			       "calibration.yml"})
		EXPECT_TRUE(isValidFileName(ok)) << ok;
	for (const char *bad : {"", "cloud", ".ply", "cloud.", "cloud..ply", "Cloud.ply", "cloud.PLY", "../cloud.ply",
				"..", "a/b.png", "/etc/passwd", "%2e%2e", "cloud-1.ply", "cloud ply.x", "cloud.p_y",
				"a.png\\", "\xc3\xa9.png"})
		EXPECT_FALSE(isValidFileName(bad)) << bad;
	EXPECT_FALSE(isValidFileName(std::string_view("a.png\0.x", 8)));
	EXPECT_TRUE(isValidFileName(std::string(60, 'a') + ".png"));  // 64
	EXPECT_FALSE(isValidFileName(std::string(61, 'a') + ".png")); // 65

	EXPECT_STREQ(contentTypeFor("unfolded.png"), "image/png");
	EXPECT_STREQ(contentTypeFor("manifest.json"), "application/json");
	EXPECT_STREQ(contentTypeFor("calibration.yml"), "application/x-yaml");
	EXPECT_STREQ(contentTypeFor("cloud.ply"), "application/octet-stream");
}

TEST(ScanStoreIds, NewIdsAreUniqueAndCountUpWithinASecond)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	/* Start right after a second begins, so that 100 calls fit into it. */
	const time_t t0 = ::time(nullptr);
	while (::time(nullptr) == t0)
		::usleep(1000);
	std::vector<std::string> ids;
	for (int i = 0; i < 100; ++i)
		ids.push_back(store.newScanId());
	const std::set<std::string> unique(ids.begin(), ids.end());
	EXPECT_EQ(unique.size(), 100u);
	for (size_t i = 0; i < ids.size(); ++i) {
		ASSERT_TRUE(isValidScanId(ids[i])) << ids[i];
		if (i > 0 && ids[i].substr(0, 15) == ids[i - 1].substr(0, 15)) {
			EXPECT_EQ(std::stoi(ids[i].substr(16)), std::stoi(ids[i - 1].substr(16)) + 1) << ids[i];
		}
	}
	/* The clock's second, UTC. */
	char utc[32];
	struct tm tm;
	const time_t t1 = t0 + 1;
	gmtime_r(&t1, &tm);
	std::strftime(utc, sizeof utc, "%Y%m%d-%H%M%S", &tm);
	EXPECT_EQ(ids[0], std::string(utc) + "-00");
	if (ids.back().substr(0, 15) == ids.front().substr(0, 15)) {
		EXPECT_EQ(ids.back().substr(16), "99");
		EXPECT_EQ(store.newScanId(), ""); // all 100 of that second taken (unless it ticked)
	}
}

TEST(ScanStoreIds, IdsOnDiskAreSkipped)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	const time_t t0 = ::time(nullptr);
	while (::time(nullptr) == t0)
		::usleep(1000);
	char base[32];
	struct tm tm;
	const time_t t1 = t0 + 1;
	gmtime_r(&t1, &tm);
	std::strftime(base, sizeof base, "%Y%m%d-%H%M%S", &tm);
	fs::create_directory(dir.path() / "scans" / (std::string(base) + "-00"));
	fs::create_directory(dir.path() / ".incoming" / (std::string(base) + "-01"));
	const std::string id = store.newScanId();
	if (::time(nullptr) == t1) {
		EXPECT_EQ(id, std::string(base) + "-02");
	}
}

TEST(ScanStore, CommitWritesAManifestWhoseSumsMatch)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path() / "state").ok());
	auto files = sampleFiles();
	files["views/view_00.ply"] = bytes(999, 9);

	const std::string id = store.newScanId();
	std::unique_ptr<StagedScan> staged;
	ASSERT_TRUE(store.beginScan(id, staged).ok());
	EXPECT_EQ(staged->id(), id);
	EXPECT_EQ(staged->path(), dir.path() / "state" / ".incoming" / id);
	for (const auto &[name, data] : files) {
		fs::create_directories(staged->file(name).parent_path());
		writeBytes(staged->file(name), data);
	}
	/* Nothing visible in scans/ before the commit. */
	EXPECT_EQ(entries(dir.path() / "state" / "scans"), 0u);
	EXPECT_FALSE(store.exists(id));
	EXPECT_TRUE(store.list().empty());

	json written;
	const Status s = staged->commit({{"id", id}, {"status", "complete"}, {"points", {{"final", 7}}}}, &written);
	ASSERT_TRUE(s.ok()) << s.message();
	EXPECT_FALSE(fs::exists(dir.path() / "state" / ".incoming" / id));
	EXPECT_EQ(entries(dir.path() / "state" / ".incoming"), 0u);
	ASSERT_TRUE(store.exists(id));

	json m;
	ASSERT_TRUE(store.readManifest(id, m).ok());
	EXPECT_EQ(m, written);
	EXPECT_EQ(m["id"], id);
	EXPECT_EQ(m["points"]["final"], 7);
	ASSERT_EQ(m["files"].size(), files.size());
	EXPECT_FALSE(m["files"].contains("manifest.json"));
	for (const auto &[name, data] : files) {
		SCOPED_TRACE(name);
		ASSERT_TRUE(m["files"].contains(name));
		EXPECT_EQ(m["files"][name]["size"], data.size());
		EXPECT_EQ(m["files"][name]["sha256"], sha256Of(data));
		EXPECT_EQ(m["files"][name]["sha256"], sha256sumOf(store.scanDir(id) / name));
		EXPECT_EQ(readAll(store.scanDir(id) / name), data);
	}
	/* The well-known value for the empty file. */
	EXPECT_EQ(m["files"]["empty.txt"]["sha256"], "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
	Status hs;
	EXPECT_EQ(sha256File(store.scanDir(id) / "cloud.ply", hs), sha256Of(files["cloud.ply"]));
	EXPECT_TRUE(hs.ok());
	EXPECT_EQ(sha256File(dir.path() / "absent", hs), "");
	EXPECT_EQ(hs.code(), StatusCode::IoError);

	EXPECT_TRUE(store.verify(id).ok());
	/* A second commit, or a second scan of the same id, is refused. */
	EXPECT_FALSE(staged->commit({}).ok());
	std::unique_ptr<StagedScan> again;
	EXPECT_EQ(store.beginScan(id, again).code(), StatusCode::Internal);
	EXPECT_FALSE(again);
	EXPECT_EQ(store.beginScan("../x", again).code(), StatusCode::InvalidArgument);

	/* A folder that appeared in scans/ meanwhile is never replaced (RENAME_NOREPLACE). */
	const std::string other = store.newScanId();
	std::unique_ptr<StagedScan> late;
	ASSERT_TRUE(store.beginScan(other, late).ok());
	writeBytes(late->file("cloud.ply"), "new");
	fs::create_directory(store.scanDir(other));
	writeBytes(store.scanDir(other) / "cloud.ply", "old");
	EXPECT_FALSE(late->commit({}).ok());
	late.reset();
	EXPECT_EQ(readAll(store.scanDir(other) / "cloud.ply"), "old");
	EXPECT_EQ(entries(dir.path() / "state" / ".incoming"), 0u);

	const auto summaries = store.list();
	ASSERT_EQ(summaries.size(), 1u);
	EXPECT_EQ(summaries[0].id, id);
	EXPECT_EQ(summaries[0].status, "complete");
	EXPECT_EQ(summaries[0].points, 7u);
	EXPECT_TRUE(summaries[0].hasUnfolded);
}

TEST(ScanStore, BadNamesInTheStagedFolderAreRefused)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	for (const char *name : {"Cloud.ply", "no_extension", "views-1/a.ply"}) {
		std::unique_ptr<StagedScan> staged;
		ASSERT_TRUE(store.beginScan(store.newScanId(), staged).ok());
		fs::create_directories(staged->file(name).parent_path());
		writeBytes(staged->file(name), "x");
		const Status s = staged->commit({});
		EXPECT_EQ(s.code(), StatusCode::InvalidArgument) << name;
		EXPECT_EQ(entries(dir.path() / "scans"), 0u);
	}
	std::unique_ptr<StagedScan> staged;
	ASSERT_TRUE(store.beginScan(store.newScanId(), staged).ok());
	fs::create_symlink("/etc/passwd", staged->file("passwd.txt"));
	EXPECT_FALSE(staged->commit({}).ok());
	EXPECT_EQ(entries(dir.path() / "scans"), 0u);
}

TEST(ScanStore, AStagedScanDestroyedWithoutCommitLeavesNothing)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	const std::string id = store.newScanId();
	{
		std::unique_ptr<StagedScan> staged;
		ASSERT_TRUE(store.beginScan(id, staged).ok());
		writeBytes(staged->file("cloud.ply"), bytes(1000, 4));
		fs::create_directory(staged->file("views"));
		writeBytes(staged->file("views/a.ply"), "a");
		EXPECT_TRUE(fs::exists(staged->path()));
	}
	EXPECT_EQ(entries(dir.path() / ".incoming"), 0u);
	EXPECT_EQ(entries(dir.path() / "scans"), 0u);
	EXPECT_FALSE(store.exists(id));
}

TEST(ScanStore, OpenRemovesLeftoversAndReportsThem)
{
	test::TempDir dir;
	{
		ScanStore store;
		ASSERT_TRUE(store.open(dir.path()).ok());
		EXPECT_TRUE(store.removedLeftovers().empty());
		commitScan(store, sampleFiles());
	}
	/* What a crash leaves: a half-written scan, a half-written render, a half-done deletion. */
	fs::create_directories(dir.path() / ".incoming" / "20261216-141502-00" / "views");
	writeBytes(dir.path() / ".incoming" / "20261216-141502-00" / "cloud.ply", "half");
	fs::create_directories(dir.path() / ".incoming" / "20261216-141502-01-r-20261216-141600-00");
	fs::create_directories(dir.path() / ".trash" / "20261216-120000-00");
	writeBytes(dir.path() / ".trash" / "20261216-120000-00" / "cloud.ply", "old");
	fs::create_symlink("/etc", dir.path() / ".incoming" / "link");

	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	const std::vector<std::string> expected = {".incoming/20261216-141502-00",
						   ".incoming/20261216-141502-01-r-20261216-141600-00",
						   ".incoming/link", ".trash/20261216-120000-00"};
	EXPECT_EQ(store.removedLeftovers(), expected);
	EXPECT_EQ(entries(dir.path() / ".incoming"), 0u);
	EXPECT_EQ(entries(dir.path() / ".trash"), 0u);
	EXPECT_TRUE(fs::exists("/etc/passwd")); // the symlink went, not what it pointed to
	/* The complete scan is untouched. */
	const auto list = store.list();
	ASSERT_EQ(list.size(), 1u);
	EXPECT_TRUE(store.verify(list[0].id).ok());
}

TEST(ScanStore, FileRefusesWhatIsNotAStoredFile)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	const auto files = sampleFiles();
	const std::string id = commitScan(store, files);

	StoredFile f = store.file(id, "unfolded.png");
	ASSERT_TRUE(f.status.ok()) << f.status.message();
	EXPECT_EQ(f.path, store.scanDir(id) / "unfolded.png");
	EXPECT_EQ(f.size, files.at("unfolded.png").size());
	EXPECT_EQ(f.sha256, sha256Of(files.at("unfolded.png")));
	EXPECT_STREQ(f.contentType, "image/png");
	EXPECT_EQ(store.file(id, "manifest.json").status.code(), StatusCode::NotFound); // not listed in itself

	/* A file on disk but not in the manifest. */
	writeBytes(store.scanDir(id) / "extra.png", "x");
	EXPECT_EQ(store.file(id, "extra.png").status.code(), StatusCode::NotFound);
	/* Invalid ids and names. */
	for (const char *bad : {"../x", "%2e%2e", "", "20261301-000000-00", "..", "/etc"}) {
		EXPECT_EQ(store.file(bad, "unfolded.png").status.code(), StatusCode::NotFound) << bad;
		EXPECT_TRUE(store.file(bad, "unfolded.png").path.empty());
		EXPECT_TRUE(store.scanDir(bad).empty()) << bad;
	}
	for (const char *bad : {"../manifest.json", "%2e%2e", "/etc/passwd", "Unfolded.png", "unfolded.png/", ""})
		EXPECT_EQ(store.file(id, bad).status.code(), StatusCode::NotFound) << bad;
	EXPECT_EQ(store.file(id, std::string_view("unfolded.png\0x", 14)).status.code(), StatusCode::NotFound);
	EXPECT_EQ(store.file("20991231-235959-00", "unfolded.png").status.code(), StatusCode::NotFound);

	/* A symlink planted in place of a listed file. */
	fs::remove(store.scanDir(id) / "metadata.json");
	fs::create_symlink("/etc/passwd", store.scanDir(id) / "metadata.json");
	f = store.file(id, "metadata.json");
	EXPECT_EQ(f.status.code(), StatusCode::NotFound);
	EXPECT_TRUE(f.path.empty());

	/* A scan folder that is a symlink to a folder with a manifest of its own. */
	const fs::path elsewhere = dir.path() / "elsewhere";
	fs::create_directory(elsewhere);
	writeBytes(elsewhere / "passwd.txt", "secret");
	writeBytes(elsewhere / "manifest.json",
		   json{{"files", {{"passwd.txt", {{"size", 6}, {"sha256", sha256Of("secret")}}}}}}.dump());
	fs::create_directory_symlink(elsewhere, dir.path() / "scans" / "20261216-000000-00");
	EXPECT_EQ(store.file("20261216-000000-00", "passwd.txt").status.code(), StatusCode::NotFound);
	EXPECT_FALSE(store.exists("20261216-000000-00"));
	/* A changed file is not served as the manifest describes it. */
	writeBytes(store.scanDir(id) / "relief16.png", "shorter");
	EXPECT_FALSE(store.file(id, "relief16.png").status.ok());
}

TEST(ScanStore, RendersLiveUnderTheirScan)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	const std::string id = commitScan(store, sampleFiles());
	std::unique_ptr<StagedScan> r1, r2;
	ASSERT_TRUE(store.beginRender(id, r1).ok());
	ASSERT_TRUE(store.beginRender(id, r2).ok());
	EXPECT_TRUE(isValidRenderId(r1->id())) << r1->id();
	EXPECT_NE(r1->id(), r2->id());
	EXPECT_EQ(r1->path(), dir.path() / ".incoming" / (id + "-" + r1->id()));
	const std::string png = bytes(5000, 7);
	writeBytes(r1->file("unfolded.png"), png);
	writeBytes(r1->file("metadata.json"), "{}");
	EXPECT_FALSE(fs::exists(store.scanDir(id) / "renders"));
	ASSERT_TRUE(r1->commit({{"rotate_deg", 30}}).ok());
	r2.reset(); // abandoned

	EXPECT_EQ(entries(dir.path() / ".incoming"), 0u);
	json rm;
	ASSERT_TRUE(store.readRenderManifest(id, r1->id(), rm).ok());
	EXPECT_EQ(rm["rotate_deg"], 30);
	EXPECT_EQ(rm["files"]["unfolded.png"]["sha256"], sha256Of(png));
	const StoredFile f = store.renderFile(id, r1->id(), "unfolded.png");
	ASSERT_TRUE(f.status.ok()) << f.status.message();
	EXPECT_EQ(f.path, store.scanDir(id) / "renders" / r1->id() / "unfolded.png");
	EXPECT_EQ(f.size, png.size());
	EXPECT_EQ(store.renderFile(id, "r-../x", "unfolded.png").status.code(), StatusCode::NotFound);
	EXPECT_EQ(store.renderFile(id, "r-20261216-000000-00", "unfolded.png").status.code(), StatusCode::NotFound);
	/* The scan's own manifest is unchanged and the scan still verifies, renders included. */
	json m;
	ASSERT_TRUE(store.readManifest(id, m).ok());
	EXPECT_FALSE(m["files"].contains("renders/" + r1->id() + "/unfolded.png"));
	EXPECT_TRUE(store.verify(id).ok());
	std::unique_ptr<StagedScan> none;
	EXPECT_EQ(store.beginRender("20991231-235959-00", none).code(), StatusCode::NotFound);
}

TEST(ScanStore, RemoveLeavesNothing)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	const std::string keep = commitScan(store, sampleFiles());
	const std::string id = commitScan(store, sampleFiles());
	std::unique_ptr<StagedScan> render;
	ASSERT_TRUE(store.beginRender(id, render).ok());
	writeBytes(render->file("unfolded.png"), "png");
	ASSERT_TRUE(render->commit({}).ok());

	ASSERT_TRUE(store.remove(id).ok());
	EXPECT_FALSE(fs::exists(store.scanDir(id)));
	EXPECT_FALSE(store.exists(id));
	EXPECT_EQ(entries(dir.path() / ".trash"), 0u);
	EXPECT_EQ(entries(dir.path() / "scans"), 1u);
	EXPECT_TRUE(store.verify(keep).ok());
	EXPECT_EQ(store.remove(id).code(), StatusCode::NotFound);
	EXPECT_EQ(store.remove("../scans").code(), StatusCode::NotFound);
	ASSERT_EQ(store.list().size(), 1u);
	EXPECT_EQ(store.list()[0].id, keep);
}

TEST(ScanStore, ListIsNewestFirstAndSkipsWhatDoesNotRead)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	std::vector<std::string> ids;
	for (int i = 0; i < 3; ++i)
		ids.push_back(commitScan(store, {{"cloud.ply", "ply"}}));
	fs::create_directory(dir.path() / "scans" / "20261216-000000-00"); // no manifest
	fs::create_directory(dir.path() / "scans" / "junk");
	const auto list = store.list();
	ASSERT_EQ(list.size(), 3u);
	EXPECT_EQ(list[0].id, ids[2]);
	EXPECT_EQ(list[1].id, ids[1]);
	EXPECT_EQ(list[2].id, ids[0]);
	EXPECT_FALSE(list[0].hasUnfolded);
	EXPECT_EQ(list[0].started, "2026-12-16T14:15:02Z");
	EXPECT_EQ(list[0].points, 651912u);
}

TEST(ScanStore, ArchiveReadsBackAsTheSameNamesAndBytes)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	auto files = sampleFiles();
	files["views/view_00.ply"] = bytes(20'000, 11);
	const std::string id = commitScan(store, files);
	std::unique_ptr<StagedScan> render;
	ASSERT_TRUE(store.beginRender(id, render).ok());
	writeBytes(render->file("unfolded.png"), bytes(3000, 12));
	ASSERT_TRUE(render->commit({}).ok());
	const std::string rid = render->id();

	std::map<std::string, std::string> expected;
	for (const auto &[name, data] : files)
		expected[id + "/" + name] = data;
	expected[id + "/manifest.json"] = readAll(store.scanDir(id) / "manifest.json");
	expected[id + "/renders/" + rid + "/unfolded.png"] = readAll(store.scanDir(id) / "renders" / rid / "unfolded.png");
	expected[id + "/renders/" + rid + "/manifest.json"] = readAll(store.scanDir(id) / "renders" / rid / "manifest.json");

	std::string tar;
	size_t pieces = 0, largest = 0;
	const Status s = store.writeArchive(id, [&](const char *p, size_t n) {
		tar.append(p, n);
		++pieces;
		largest = std::max(largest, n);
		return true;
	});
	ASSERT_TRUE(s.ok()) << s.message();
	EXPECT_GT(pieces, 10u);             // streamed in pieces ...
	EXPECT_LE(largest, size_t(1) << 16); // ... none the size of the whole
	EXPECT_EQ(tar.size() % 512, 0u);

	struct archive *a = archive_read_new();
	archive_read_support_format_tar(a);
	ASSERT_EQ(archive_read_open_memory(a, tar.data(), tar.size()), ARCHIVE_OK);
	std::map<std::string, std::string> got;
	std::set<std::string> folders;
	std::vector<std::string> order;
	archive_entry *e;
	while (archive_read_next_header(a, &e) == ARCHIVE_OK) {
		const std::string name = archive_entry_pathname(e);
		if (archive_entry_filetype(e) == AE_IFDIR) {
			folders.insert(name);
			continue;
		}
		EXPECT_EQ(archive_entry_filetype(e), AE_IFREG) << name;
		std::string data(size_t(archive_entry_size(e)), '\0');
		EXPECT_EQ(archive_read_data(a, data.data(), data.size()), la_ssize_t(data.size()));
		got[name] = data;
		order.push_back(name);
	}
	archive_read_free(a);
	EXPECT_EQ(got.size(), expected.size());
	for (const auto &[name, data] : expected) {
		ASSERT_TRUE(got.count(name)) << name;
		EXPECT_TRUE(got[name] == data) << name;
	}
	ASSERT_FALSE(order.empty());
	EXPECT_EQ(order.front(), id + "/manifest.json");
	EXPECT_TRUE(folders.count(id) || folders.count(id + "/")) << "the scan folder entry";

	/* A receiver that goes away stops the writing with an error. */
	size_t calls = 0;
	const Status stopped = store.writeArchive(id, [&](const char *, size_t) { return ++calls < 3; });
	EXPECT_EQ(stopped.code(), StatusCode::IoError);
	EXPECT_EQ(calls, 3u);
	EXPECT_EQ(store.writeArchive("../x", [](const char *, size_t) { return true; }).code(), StatusCode::NotFound);
}

TEST(ScanStore, VerifyFindsAFlippedByte)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	const std::string id = commitScan(store, sampleFiles());
	ASSERT_TRUE(store.verify(id).ok());
	const fs::path p = store.scanDir(id) / "cloud.ply";
	std::string data = readAll(p);
	data[123'456] = char(data[123'456] ^ 0x01);
	writeBytes(p, data);
	const Status s = store.verify(id);
	EXPECT_EQ(s.code(), StatusCode::IoError);
	EXPECT_NE(s.message().find("cloud.ply"), std::string::npos) << s.message();
	EXPECT_EQ(s.message().find("unfolded.png"), std::string::npos) << s.message();
	/* A missing file too. */
	data[123'456] = char(data[123'456] ^ 0x01);
	writeBytes(p, data);
	EXPECT_TRUE(store.verify(id).ok());
	fs::remove(store.scanDir(id) / "metadata.json");
	EXPECT_NE(store.verify(id).message().find("metadata.json"), std::string::npos);
	EXPECT_EQ(store.verify("20991231-235959-00").code(), StatusCode::NotFound);
}

TEST(ScanStore, InstallCalibrationKeepsThePreviousOne)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	EXPECT_TRUE(store.currentCalibration().empty());
	json info;
	EXPECT_EQ(store.readCalibrationInfo(info).code(), StatusCode::NotFound);

	const fs::path a = dir.path() / "a.yml", b = dir.path() / "b.yml";
	writeBytes(a, "%YAML:1.0\nrms_camera: 0.11\n");
	writeBytes(b, "%YAML:1.0\nrms_camera: 0.22\n");
	ASSERT_TRUE(store.installCalibration(a, {{"rms_camera", 0.11}}).ok());
	EXPECT_EQ(store.currentCalibration(), dir.path() / "calibration" / "current.yml");
	EXPECT_EQ(readAll(store.currentCalibration()), readAll(a));
	ASSERT_TRUE(store.readCalibrationInfo(info).ok());
	EXPECT_EQ(info["rms_camera"], 0.11);

	ASSERT_TRUE(store.installCalibration(b, {{"rms_camera", 0.22}}).ok());
	EXPECT_EQ(readAll(store.currentCalibration()), readAll(b));
	ASSERT_TRUE(store.readCalibrationInfo(info).ok());
	EXPECT_EQ(info["rms_camera"], 0.22);

	/* The earlier pair under YYYYMMDD-HHMMSS (its creation time, which is within this test). */
	const std::regex dated(R"((\d{8}-\d{6})\.(yml|json))");
	std::map<std::string, std::string> kept;
	for (const auto &e : fs::directory_iterator(dir.path() / "calibration")) {
		const std::string n = e.path().filename().string();
		std::smatch m;
		if (std::regex_match(n, m, dated))
			kept[m[2]] = readAll(e.path());
		else
			EXPECT_TRUE(n == "current.yml" || n == "current.json") << n;
	}
	ASSERT_EQ(kept.size(), 2u);
	EXPECT_EQ(kept["yml"], readAll(a));
	EXPECT_EQ(json::parse(kept["json"])["rms_camera"], 0.11);

	/* A third install keeps the second too (the same second: a -NN suffix). */
	ASSERT_TRUE(store.installCalibration(a, {{"rms_camera", 0.33}}).ok());
	EXPECT_EQ(entries(dir.path() / "calibration"), 6u);
	EXPECT_EQ(store.installCalibration(dir.path() / "absent.yml", {}).code(), StatusCode::NotFound);
	EXPECT_EQ(entries(dir.path() / "calibration"), 6u);
}

TEST(ScanStore, FreeMbIsStatvfsForAUser)
{
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	struct statvfs v;
	ASSERT_EQ(::statvfs(dir.path().c_str(), &v), 0);
	const double expected = double(v.f_bavail) * double(v.f_frsize) / (1024.0 * 1024.0);
	EXPECT_NEAR(double(store.freeMb()), expected, 64.0); // others write to the disk meanwhile
	EXPECT_GE(store.freeMb(), 0);
	ScanStore closed;
	EXPECT_EQ(closed.freeMb(), -1);
}

TEST(ScanStore, FoldersAreMadePrivateToTheGroup)
{
	test::TempDir dir;
	const mode_t old = ::umask(022);
	ScanStore store;
	const Status s = store.open(dir.path() / "new" / "state");
	::umask(old);
	ASSERT_TRUE(s.ok()) << s.message();
	for (const char *sub : {"", "scans", ".incoming", ".trash", "calibration"}) {
		struct stat st;
		ASSERT_EQ(::stat((dir.path() / "new" / "state" / sub).c_str(), &st), 0) << sub;
		EXPECT_EQ(st.st_mode & 07777, 0750u) << sub;
	}
	/* A state dir that is a file. */
	writeBytes(dir.path() / "file", "x");
	ScanStore bad;
	EXPECT_FALSE(bad.open(dir.path() / "file").ok());
}

TEST(ScanStore, ArchiveAsABagExtractsToABagThatValidates)
{
	/* format=bagit: the tar holds <id>/bagit.txt, the manifests and the scan's files under
	 * <id>/data/ (a render's too); extracted, it is a bag that validates by RFC 8493's rules. */
	test::TempDir dir;
	ScanStore store;
	ASSERT_TRUE(store.open(dir.path()).ok());
	const std::string id = commitScan(store, sampleFiles());
	std::unique_ptr<StagedScan> render;
	ASSERT_TRUE(store.beginRender(id, render).ok());
	writeBytes(render->file("unfolded.png"), bytes(3000, 12));
	ASSERT_TRUE(render->commit({}).ok());
	const BagPlan plan = planBag(store.scanDir(id), scanBagInfo(store.scanDir(id), "Survey"), "2026-12-24");
	ASSERT_TRUE(plan.status.ok()) << plan.status.message();
	std::string tar;
	const Status s = store.writeArchive(id, [&](const char *p, size_t n) {
		tar.append(p, n);
		return true;
	}, &plan);
	ASSERT_TRUE(s.ok()) << s.message();
	struct archive *a = archive_read_new();
	archive_read_support_format_tar(a);
	ASSERT_EQ(archive_read_open_memory(a, tar.data(), tar.size()), ARCHIVE_OK);
	const fs::path out = dir.path() / "extracted";
	archive_entry *e;
	size_t payload = 0;
	while (archive_read_next_header(a, &e) == ARCHIVE_OK) {
		const fs::path to = out / archive_entry_pathname(e);
		if (archive_entry_filetype(e) == AE_IFDIR) {
			fs::create_directories(to);
			continue;
		}
		std::string data(size_t(archive_entry_size(e)), '\0');
		ASSERT_EQ(archive_read_data(a, data.data(), data.size()), la_ssize_t(data.size()));
		fs::create_directories(to.parent_path());
		std::ofstream(to, std::ios::binary) << data;
		payload += std::string(archive_entry_pathname(e)).rfind(id + "/data/", 0) == 0;
	}
	archive_read_free(a);
	EXPECT_EQ(payload, plan.payload.size());
	const Status v = validateBag(out / id);
	EXPECT_TRUE(v.ok()) << v.message();
	/* A scan that changed after it was planned is not sent as that bag. */
	writeBytes(store.scanDir(id) / "late.txt", bytes(10, 1));
	EXPECT_EQ(store.writeArchive(id, [](const char *, size_t) { return true; }, &plan).code(), StatusCode::IoError);
}
