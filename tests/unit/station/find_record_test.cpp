/* The find's record against the file system and the store (find_record.h): checks of the fields,
 * the edit log and the manifest's checksum of it, an edit cut by a crash at each step, the last
 * used fields, the label's text, and its QR code through OpenCV's encoder, our SVG sheet and
 * OpenCV's detector. */
#include <fstream>
#include <cstdio>
#include <sstream>

#include <gtest/gtest.h>

#include "bagit.h"
#include "find_record.h"
#include "relicscan/sl/image.h"
#include "scan_store.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::station;
namespace fs = std::filesystem;
using nlohmann::json;

namespace
{

std::string readAll(const fs::path &p)
{
	std::ifstream f(p, std::ios::binary);
	return {std::istreambuf_iterator<char>(f), {}};
}

const FindRecord kRecord
    = {{"site", "KH-2026"}, {"trench", "B"}, {"context", "1043"}, {"find", "1043-17"},
	{"material", "pottery"}, {"operator", "A. Okafor"}, {"notes", "rim sherd\nburnished"}};

/* A stored scan with its record, as the station stores one. */
std::string storeScan(ScanStore &store, const FindRecord &record)
{
	const std::string id = store.newScanId();
	std::unique_ptr<StagedScan> staged;
	EXPECT_TRUE(store.beginScan(id, staged).ok());
	std::ofstream(staged->file("cloud.ply"), std::ios::binary) << "ply bytes";
	EXPECT_TRUE(writeNewRecord(staged->path(), record, "2026-12-24T01:00:00Z").ok());
	EXPECT_TRUE(staged->commit({{"id", id}, {"status", "complete"}}).ok());
	return id;
}

/* A QR matrix as a grey image: `px` pixels a module, 4 modules of white around. */
sl::Image qrImage(const QrMatrix &q, int px)
{
	const int n = (q.size + 8) * px;
	sl::Image img(n, n, 1, 255);
	for (int y = 0; y < q.size; ++y)
		for (int x = 0; x < q.size; ++x)
			if (q.at(x, y))
				for (int dy = 0; dy < px; ++dy)
					for (int dx = 0; dx < px; ++dx)
						img.row((y + 4) * px + dy)[(x + 4) * px + dx] = 0;
	return img;
}

} // namespace

TEST(FindRecord, BadFieldsAreRefusedWithOneLine)
{
	auto refused = [](const json &j) {
		FindRecord r;
		const Status s = recordFieldsFromJson(j, r);
		return s.ok() ? std::string() : s.message();
	};
	EXPECT_EQ(
	    refused({{"context", std::string(121, 'x')}}), "context is longer than 120 characters");
	EXPECT_EQ(refused({{"context", std::string(120, 'x')}}), "");
	/* Characters, not bytes: 120 two-byte letters fit. */
	std::string greek;
	for (int i = 0; i < 120; ++i)
		greek += "\xCE\xB1";
	EXPECT_EQ(refused({{"site", greek}}), "");
	EXPECT_EQ(
	    refused({{"notes", std::string(2001, 'n')}}), "notes is longer than 2000 characters");
	EXPECT_EQ(refused({{"find", 17}}), "find must be a string");
	EXPECT_EQ(refused({{"site", "a\nb"}}), "site holds a control character");
	EXPECT_EQ(refused({{"notes", "a\nb\tc"}}), "");
}

TEST(FindRecord, EditsAreLoggedTheOriginalKeptTheManifestCoversThem)
{
	test::TempDir tmp;
	ScanStore store;
	ASSERT_TRUE(store.open(tmp.path()).ok());
	const std::string id = storeScan(store, kRecord);
	const fs::path dir = store.scanDir(id);
	ASSERT_TRUE(store.verify(id).ok());
	json m;
	ASSERT_TRUE(store.readManifest(id, m).ok());
	ASSERT_TRUE(m["files"].contains("find.json")) << m.dump();

	RecordFile out;
	ASSERT_TRUE(editRecord(dir, {{"context", "1044"}, {"find", "1044-3"}, {"site", "KH-2026"}},
	    "B. Lund", "2026-12-24T02:00:00Z", out)
			.ok());
	ASSERT_TRUE(editRecord(
	    dir, {{"context", "1045"}, {"material", ""}}, "C. Diaz", "2026-12-24T03:00:00Z", out)
			.ok());
	/* What is read back from disk: the record now, the original, and one log entry per change
	 * (the site, set to what it was, is none). */
	RecordFile back;
	ASSERT_TRUE(readRecord(dir, back).ok());
	EXPECT_EQ(back.record.at("context"), "1045");
	EXPECT_EQ(back.record.at("find"), "1044-3");
	EXPECT_EQ(back.record.count("material"), 0u);
	EXPECT_EQ(back.original, kRecord);
	ASSERT_EQ(back.log.size(), 4u) << back.log.dump();
	EXPECT_EQ(back.log[0],
	    json({{"at", "2026-12-24T02:00:00Z"}, {"by", "B. Lund"}, {"field", "context"},
		{"old", "1043"}, {"new", "1044"}}));
	EXPECT_EQ(back.log[2]["old"], "1044");
	EXPECT_EQ(back.log[2]["new"], "1045");
	EXPECT_EQ(back.log[3],
	    json({{"at", "2026-12-24T03:00:00Z"}, {"by", "C. Diaz"}, {"field", "material"},
		{"old", "pottery"}, {"new", ""}}));
	/* Replaying the log backwards from the record gives the original. */
	FindRecord replay = back.record;
	for (auto it = back.log.rbegin(); it != back.log.rend(); ++it) {
		const std::string old = (*it)["old"];
		if (old.empty())
			replay.erase((*it)["field"].get<std::string>());
		else
			replay[(*it)["field"]] = old;
	}
	EXPECT_EQ(replay, kRecord);
	/* The manifest's checksum is the edited file's: the store's own verify recomputes it. */
	const Status v = store.verify(id);
	EXPECT_TRUE(v.ok()) << v.message();
	/* An edit that changes nothing writes nothing. */
	const std::string before = readAll(dir / "find.json");
	ASSERT_TRUE(editRecord(dir, {{"context", "1045"}}, "x", "2026-12-24T04:00:00Z", out).ok());
	EXPECT_EQ(readAll(dir / "find.json"), before);
	/* The bag carries the record in bag-info.txt. */
	const BagInfo info = scanBagInfo(dir, "");
	auto has = [&](const std::string &k, const std::string &v) {
		for (const auto &[a, b] : info)
			if (a == k && b == v)
				return true;
		return false;
	};
	EXPECT_TRUE(has("Find-Number", "1044-3"));
	EXPECT_TRUE(has("Find-Context", "1045"));
	EXPECT_TRUE(has("Find-Site", "KH-2026"));
	EXPECT_TRUE(has("Scan-Operator", "A. Okafor"));
	EXPECT_TRUE(has("Find-Record-Edits", "4"));
}

TEST(FindRecord, AnEditCutByACrashIsFinishedOrUndoneAtTheNextStart)
{
	test::TempDir tmp;
	ScanStore store;
	ASSERT_TRUE(store.open(tmp.path()).ok());
	const std::string a = storeScan(store, kRecord), b = storeScan(store, kRecord);
	RecordFile out;
	/* The edit in full on a copy of each, to take its files from. */
	const fs::path da = store.scanDir(a), db = store.scanDir(b);
	const std::string oldRecord = readAll(da / "find.json"),
			  oldManifest = readAll(da / "manifest.json");
	ASSERT_TRUE(editRecord(da, {{"find", "1043-18"}}, "x", "2026-12-24T02:00:00Z", out).ok());
	const std::string newRecord = readAll(da / "find.json"),
			  newManifest = readAll(da / "manifest.json");
	/* a: cut after find.json.next was written, before the manifest (and a temporary left). */
	std::ofstream(da / "find.json", std::ios::binary) << oldRecord;
	std::ofstream(da / "manifest.json", std::ios::binary) << oldManifest;
	std::ofstream(da / "find.json.next", std::ios::binary) << newRecord;
	std::ofstream(da / "manifest.json.tmp-1-00ff", std::ios::binary) << "half";
	/* b: cut after the manifest was replaced, before the rename. */
	ASSERT_TRUE(editRecord(db, {{"find", "1043-19"}}, "x", "2026-12-24T02:00:00Z", out).ok());
	const std::string bRecord = readAll(db / "find.json");
	std::ofstream(db / "find.json", std::ios::binary) << oldRecord;
	std::ofstream(db / "find.json.next", std::ios::binary) << bRecord;
	EXPECT_FALSE(store.verify(b).ok()); // as a crash leaves it
	EXPECT_EQ(recoverRecordEdits(tmp.path() / "scans"), 2);
	EXPECT_EQ(readAll(da / "find.json"), oldRecord); // undone
	EXPECT_EQ(readAll(db / "find.json"), bRecord); // finished
	for (const fs::path &d : {da, db}) {
		EXPECT_FALSE(fs::exists(d / "find.json.next"));
		EXPECT_FALSE(fs::exists(d / "manifest.json.tmp-1-00ff"));
	}
	EXPECT_TRUE(store.verify(a).ok());
	EXPECT_TRUE(store.verify(b).ok());
	EXPECT_EQ(recoverRecordEdits(tmp.path() / "scans"), 0);
	(void)newManifest;
}

TEST(FindRecord, TheLastSiteTrenchAndOperatorAreRemembered)
{
	test::TempDir tmp;
	EXPECT_TRUE(loadLastUsed(tmp.path()).empty());
	ASSERT_TRUE(saveLastUsed(tmp.path(), kRecord).ok());
	const FindRecord want = {{"site", "KH-2026"}, {"trench", "B"}, {"operator", "A. Okafor"}};
	EXPECT_EQ(loadLastUsed(tmp.path()), want); // context, find, notes are the find's own
	ASSERT_TRUE(saveLastUsed(tmp.path(), {{"trench", "C"}, {"site", ""}}).ok());
	EXPECT_EQ(loadLastUsed(tmp.path()).at("trench"), "C");
	EXPECT_EQ(loadLastUsed(tmp.path()).at("site"), "KH-2026"); // an empty one does not erase
}

TEST(FindRecord, TheLabelTextRoundTripsAndRefusesWhatIsNotOne)
{
	const FindRecord fields
	    = {{"site", "Tell; el=Far%"}, {"trench", "B"}, {"context", "1043"}, {"find", "17"}};
	const std::string text = formatLabel(fields);
	EXPECT_EQ(text, "RSFIND1;site=Tell%3B el%3DFar%25;trench=B;context=1043;find=17");
	FindRecord back;
	ASSERT_TRUE(parseLabel(text, back).ok());
	EXPECT_EQ(back, fields);
	auto why = [](const std::string &t) {
		FindRecord r;
		const Status s = parseLabel(t, r);
		return s.ok() ? std::string() : s.message();
	};
	EXPECT_EQ(
	    why("https://example.org/x"), "not a find label (it does not start with RSFIND1;)");
	EXPECT_EQ(why("RSFIND1;site=A;colour=red;find=1"), "label: unknown field \"colour\"");
	EXPECT_EQ(why("RSFIND1;site=A;context=1"), "label: no find number");
	EXPECT_EQ(why("RSFIND1;find=1;find=2"), "label: find given twice");
	EXPECT_EQ(why("RSFIND1;find=1%4"), "label: find has a bad %XX escape");
	EXPECT_EQ(why("RSFIND1;find=" + std::string(121, '7')),
	    "label: find is longer than 120 characters");
}

TEST(FindRecord, AQrCodeOfTheLabelIsReadBack)
{
	const FindRecord fields = {{"site", "KH-2026"}, {"trench", "B"}, {"context", "1043"},
	    {"find", "1043-17"}, {"material", "pottery"}};
	const QrMatrix q = encodeQr(formatLabel(fields));
	ASSERT_TRUE(q.status.ok()) << q.status.message();
	EXPECT_EQ((q.size - 17) % 4, 0) << q.size; // 21, 25, ... modules: a QR version's
	const LabelRead r = readLabelFromImage(qrImage(q, 4));
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.fields, fields);
	/* A frame without a code, and a code that is not a find label. */
	EXPECT_EQ(
	    readLabelFromImage(sl::Image(200, 200, 1, 200)).status.code(), StatusCode::NotFound);
	const LabelRead other = readLabelFromImage(qrImage(encodeQr("hello"), 6));
	EXPECT_EQ(other.status.code(), StatusCode::BadInput) << other.status.message();
	EXPECT_EQ(other.text, "hello");
}

TEST(FindRecord, TheLabelSheetsCodesReadBackAsTheirLabels)
{
	/* 21 labels; each label's QR path, drawn at 12 px a millimetre from the SVG's own numbers,
	 * decodes to its fields; its find number is printed beside it. */
	std::vector<FindRecord> labels;
	for (int k = 0; k < kLabelsPerSheet; ++k)
		labels.push_back({{"site", "KH-2026"}, {"trench", "B"}, {"context", "1043"},
		    {"find", "1043-" + std::to_string(k + 1)}});
	const LabelSheet sheet = labelSheetSvg(labels);
	ASSERT_TRUE(sheet.status.ok()) << sheet.status.message();
	EXPECT_NE(sheet.svg.find("width=\"210.000mm\" height=\"297.000mm\""), std::string::npos);
	/* The paths and their squares read by hand: std::regex recurses once a character, and a
	 * label's path overflows the stack under ASan. */
	int n = 0;
	const std::string pathTag = "<path fill=\"#000\"";
	for (size_t at = sheet.svg.find(pathTag); at != std::string::npos; at = sheet.svg.find(pathTag, at + 1), ++n) {
		const size_t tagEnd = sheet.svg.find('>', at);
		const size_t dAt = sheet.svg.find(" d=\"", at);
		ASSERT_TRUE(dAt != std::string::npos && dAt < tagEnd) << "a path without d";
		const size_t dEnd = sheet.svg.find('"', dAt + 4);
		const std::string d = sheet.svg.substr(dAt + 4, dEnd - dAt - 4);
		constexpr double kPx = 12.0;
		double minX = 1e9, minY = 1e9;
		std::vector<std::array<double, 3>> rects;
		/* Each module: "M<x> <y>h<w>v<w>h-<w>z". */
		for (size_t m = d.find('M'); m != std::string::npos; m = d.find('M', m + 1)) {
			double x = 0, y = 0, w = 0;
			if (std::sscanf(d.c_str() + m, "M%lf %lfh%lf", &x, &y, &w) != 3)
				continue;
			rects.push_back({x, y, w});
			minX = std::min(minX, x);
			minY = std::min(minY, y);
		}
		ASSERT_FALSE(rects.empty());
		const double module = rects[0][2];
		/* The label's 27 mm square with its quiet zone, around the modules. */
		const int size = static_cast<int>(27 * kPx);
		sl::Image img(size, size, 1, 255);
		for (const auto &[x, y, w] : rects) {
			const int x0 = static_cast<int>((x - minX + 4 * module) * kPx + 0.5),
				  y0 = static_cast<int>((y - minY + 4 * module) * kPx + 0.5);
			const int x1 = static_cast<int>((x - minX + 4 * module + w) * kPx + 0.5),
				  y1 = static_cast<int>((y - minY + 4 * module + w) * kPx + 0.5);
			for (int yy = y0; yy < std::min(y1, size); ++yy)
				for (int xx = x0; xx < std::min(x1, size); ++xx)
					img.row(yy)[xx] = 0;
		}
		const LabelRead r = readLabelFromImage(img);
		ASSERT_TRUE(r.status.ok()) << "label " << n + 1 << ": " << r.status.message();
		EXPECT_EQ(r.fields, labels[static_cast<size_t>(n)]);
		EXPECT_NE(sheet.svg.find(">1043-" + std::to_string(n + 1) + "</text>"),
		    std::string::npos);
	}
	EXPECT_EQ(n, kLabelsPerSheet);
	EXPECT_FALSE(labelSheetSvg(std::vector<FindRecord>(22, labels[0])).status.ok());
	EXPECT_EQ(labelSheetSvg({{{"site", "A"}}}).status.message(), "label 1 has no find number");
}
