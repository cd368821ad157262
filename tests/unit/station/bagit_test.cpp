#include <fstream>
#include <functional>

#include <gtest/gtest.h>
#include <unistd.h>

#include "bagit.h"
#include "find_record.h"
#include "cli_run.h"
#include "test_data.h"

/* BagIt 1.0 (RFC 8493) packages of stored scans: the bag's files against the RFC's rules, and the
 * validator against bags broken each way the RFC names. */

using namespace relicscan;
using namespace relicscan::station;
namespace fs = std::filesystem;

namespace
{

void writeText(const fs::path &p, const std::string &s)
{
	fs::create_directories(p.parent_path());
	std::ofstream(p, std::ios::binary) << s;
}

std::string readText(const fs::path &p)
{
	std::ifstream in(p, std::ios::binary);
	return {std::istreambuf_iterator<char>(in), {}};
}

/* A stored scan as the station leaves one: its manifest and files, one in a render's folder. */
fs::path makeScan(const fs::path &root, const std::string &id)
{
	const fs::path scan = root / id;
	writeText(
	    scan / "manifest.json", R"({"status": "complete", "started": "2026-12-24T01:02:03Z"})");
	writeText(scan / "abc.txt", "abc");
	writeText(scan / "cloud.ply", std::string(1000, 'x'));
	writeText(scan / "renders" / "r1" / "relief.png", "png bytes");
	return scan;
}

} // namespace

TEST(BagIt, AScansBagFollowsTheRfc)
{
	/* The payload is the scan's 4 files under data/, the manifest's checksums their SHA-256
	 * ("abc": the FIPS 180-2 example), Payload-Oxum their octets and count, bagit.txt the RFC's
	 * two lines, bag-info.txt the scan's id, date and find's record, the tag manifest the tag
	 * files' checksums; the bag validates. */
	test::TempDir tmp;
	const fs::path scan = makeScan(tmp.path(), "20261224-010203-00");
	const BagPlan plan
	    = planBag(scan, {{"Source-Organization", "Khirbet Survey"}}, "2026-12-24");
	ASSERT_TRUE(plan.status.ok()) << plan.status.message();
	ASSERT_EQ(plan.payload.size(), 4u);
	const fs::path bag = tmp.path() / "bag";
	ASSERT_TRUE(writeBagFolder(plan, scan, bag).ok());
	EXPECT_EQ(readText(bag / "bagit.txt"),
	    "BagIt-Version: 1.0\nTag-File-Character-Encoding: UTF-8\n");
	const std::string manifest = readText(bag / "manifest-sha256.txt");
	EXPECT_NE(
	    manifest.find(
		"ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad  data/abc.txt\n"),
	    std::string::npos)
	    << manifest;
	EXPECT_NE(manifest.find("  data/renders/r1/relief.png\n"), std::string::npos);
	const size_t octets = 3 + 1000 + 9 + fs::file_size(scan / "manifest.json");
	const std::string info = readText(bag / "bag-info.txt");
	EXPECT_NE(info.find("Payload-Oxum: " + std::to_string(octets) + ".4\n"), std::string::npos)
	    << info;
	EXPECT_NE(info.find("Bagging-Date: 2026-12-24\n"), std::string::npos);
	EXPECT_NE(info.find("Source-Organization: Khirbet Survey\n"), std::string::npos);
	const std::string tags = readText(bag / "tagmanifest-sha256.txt");
	for (const char *t : {"bagit.txt", "bag-info.txt", "manifest-sha256.txt"})
		EXPECT_NE(tags.find(std::string("  ") + t + "\n"), std::string::npos) << t;
	EXPECT_EQ(readText(bag / "data" / "abc.txt"), "abc");
	const Status v = validateBag(bag);
	EXPECT_TRUE(v.ok()) << v.message();
}

TEST(BagIt, TheValidatorFindsEachBrokenRule)
{
	test::TempDir tmp;
	const fs::path scan = makeScan(tmp.path(), "s1");
	const BagPlan plan = planBag(scan, {}, "2026-12-24");
	int k = 0;
	/* Each case breaks a fresh copy of the bag one way; the line names what is wrong. */
	auto broken
	    = [&](const std::function<void(const fs::path &)> &breakIt, const std::string &says) {
		      const fs::path bag = tmp.path() / ("bag" + std::to_string(k++));
		      ASSERT_TRUE(writeBagFolder(plan, scan, bag).ok());
		      breakIt(bag);
		      const Status v = validateBag(bag);
		      EXPECT_FALSE(v.ok()) << says;
		      EXPECT_NE(v.message().find(says), std::string::npos) << v.message();
	      };
	broken([](const fs::path &b) { writeText(b / "data" / "abc.txt", "abd"); },
	    "data/abc.txt: its SHA-256");
	broken([](const fs::path &b) { writeText(b / "data" / "extra.txt", "x"); },
	    "data/extra.txt is in the payload but not");
	broken([](const fs::path &b) { fs::remove(b / "data" / "cloud.ply"); },
	    "data/cloud.ply is in manifest-sha256.txt but not");
	broken([](const fs::path &b) { writeText(b / "bag-info.txt", "Payload-Oxum: 1.1\n"); },
	    "bag-info.txt: its SHA-256 differs from the tag manifest's");
	broken(
	    [](const fs::path &b) {
		    writeText(b / "bag-info.txt", "Payload-Oxum: 1.1\n");
		    fs::remove(b / "tagmanifest-sha256.txt");
	    },
	    "Payload-Oxum says 1.1");
	broken([](const fs::path &b) { writeText(b / "bagit.txt", "BagIt-Version: 0.97\n"); },
	    "bagit.txt does not declare");
	broken([](const fs::path &b) { writeText(b / "manifest-sha256.txt", "nonsense\n"); },
	    "line 1 is not");
}

TEST(BagIt, ALinkedFileIsRefused)
{
	/* A bag takes regular files of one link (a hard link could change beneath it). */
	test::TempDir tmp;
	const fs::path scan = makeScan(tmp.path(), "s1");
	ASSERT_EQ(::link((scan / "abc.txt").c_str(), (tmp.path() / "other").c_str()), 0);
	const BagPlan plan = planBag(scan, {}, "2026-12-24");
	EXPECT_EQ(plan.status.code(), StatusCode::BadInput);
	EXPECT_NE(plan.status.message().find("abc.txt"), std::string::npos)
	    << plan.status.message();
}

TEST(BagIt, ExportWritesABagPerScanOfAFolder)
{
	/* relicscan export --bagit over a folder of two scans: two bags that validate, named by the
	 * scans' ids, the find's record in bag-info.txt; again into the same folder: refused, one
	 * line; without a format: exit 2. */
	test::TempDir tmp;
	for (const char *id : {"a1", "b2"})
		ASSERT_TRUE(writeNewRecord(makeScan(tmp.path() / "scans", id),
		    {{"site", "KH-2026"}, {"context", "1042"}, {"find", "17"}}, "2026-12-24T01:02:03Z")
			.ok());
	const fs::path out = tmp.path() / "bags";
	const std::string args = "export --bagit " + (tmp.path() / "scans").string() + " -o "
	    + out.string() + " --organization 'Khirbet Survey'";
	test::CliRun r = test::runCli(args);
	ASSERT_EQ(r.exitCode, 0) << r.err;
	for (const char *id : {"a1", "b2"}) {
		const Status v = validateBag(out / id);
		EXPECT_TRUE(v.ok()) << id << ": " << v.message();
		const std::string info = readText(out / id / "bag-info.txt");
		EXPECT_NE(
		    info.find("External-Identifier: " + std::string(id) + "\n"), std::string::npos)
		    << info;
		EXPECT_NE(info.find("Find-Context: 1042\n"), std::string::npos) << info;
		EXPECT_NE(info.find("Find-Number: 17\n"), std::string::npos) << info;
		EXPECT_NE(info.find("Find-Record-Edits: 0\n"), std::string::npos) << info;
	}
	r = test::runCli(args);
	EXPECT_EQ(r.exitCode, 2) << r.err;
	EXPECT_NE(r.err.find("exists already"), std::string::npos) << r.err;
	r = test::runCli("export " + (tmp.path() / "scans").string() + " -o " + out.string());
	EXPECT_EQ(r.exitCode, 2);
	EXPECT_NE(r.err.find("--bagit"), std::string::npos) << r.err;
}
