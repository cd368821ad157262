#include <cmath>
#include <cstring>
#include <fstream>

#include <gtest/gtest.h>

#include "relicscan/cloud/cloud_io.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::cloud;
using relicscan::test::TempDir;

namespace {

void writeText(const std::filesystem::path &p, const std::string &s)
{
	std::ofstream(p, std::ios::binary) << s;
}

template<typename T>
void putBe(std::string &s, T v)
{
	char b[sizeof(T)];
	std::memcpy(b, &v, sizeof(T));
	for (int i = sizeof(T) - 1; i >= 0; i--)
		s.push_back(b[i]);
}

PointCloud sample()
{
	PointCloud c;
	for (int i = 0; i < 5; i++) {
		c.points.emplace_back(i * 1.5f, -i * 0.25f, 10.0f + i);
		c.colors.push_back({uint8_t(10 * i), uint8_t(20 * i), uint8_t(250 - i)});
	}
	return c;
}

} // namespace

TEST(CloudIo, PlyBinaryRoundTrip)
{
	TempDir dir;
	PointCloud c = sample();
	std::vector<float> g = {0.1f, 0.2f, 0.3f, 0.4f, 0.5f};
	std::vector<uint32_t> idx = {4, 3, 2, 1, 0};
	ASSERT_TRUE(writePly(dir.path() / "a.ply", c, {{"gamma", &g}}, &idx).ok());
	auto r = readCloud(dir.path() / "a.ply");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.format, "ply-binary-le");
	ASSERT_EQ(r.cloud.size(), 5u);
	ASSERT_TRUE(r.cloud.hasColors());
	for (size_t i = 0; i < 5; i++) {
		EXPECT_FLOAT_EQ(r.cloud.points[i].x(), c.points[i].x());
		EXPECT_FLOAT_EQ(r.cloud.points[i].z(), c.points[i].z());
		EXPECT_EQ(r.cloud.colors[i], c.colors[i]);
	}
}

TEST(CloudIo, PlyAsciiWithFacesAndNormals)
{
	TempDir dir;
	writeText(dir.path() / "m.ply", "ply\nformat ascii 1.0\ncomment a mesh\nelement vertex 3\n"
					"property float x\nproperty float y\nproperty float z\n"
					"property float nx\nproperty float ny\nproperty float nz\n"
					"property uchar red\nproperty uchar green\nproperty uchar blue\n"
					"element face 1\nproperty list uchar int vertex_indices\n"
					"end_header\n"
					"1 2 3 0 0 1 255 0 0\n-4.5 5e1 6 0 1 0 0 255 0\n7 8 9 1 0 0 0 0 255\n"
					"3 0 1 2\n");
	auto r = readCloud(dir.path() / "m.ply");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	ASSERT_EQ(r.cloud.size(), 3u);
	EXPECT_FLOAT_EQ(r.cloud.points[1].x(), -4.5f);
	EXPECT_FLOAT_EQ(r.cloud.points[1].y(), 50.0f);
	ASSERT_TRUE(r.cloud.hasNormals());
	EXPECT_FLOAT_EQ(r.cloud.normals[1].y(), 1.0f);
	EXPECT_EQ(r.cloud.colors[2], (Rgb{0, 0, 255}));
}

TEST(CloudIo, PlyBigEndianDoubles)
{
	TempDir dir;
	std::string s = "ply\nformat binary_big_endian 1.0\nelement vertex 2\n"
			"property double x\nproperty double y\nproperty double z\nproperty int extra\n"
			"end_header\n";
	putBe<double>(s, 1.25);
	putBe<double>(s, -2.5);
	putBe<double>(s, 3.0);
	putBe<int32_t>(s, 7);
	putBe<double>(s, 100.0);
	putBe<double>(s, 200.0);
	putBe<double>(s, 300.0);
	putBe<int32_t>(s, 8);
	writeText(dir.path() / "be.ply", s);
	auto r = readCloud(dir.path() / "be.ply");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.format, "ply-binary-be");
	ASSERT_EQ(r.cloud.size(), 2u);
	EXPECT_FLOAT_EQ(r.cloud.points[0].y(), -2.5f);
	EXPECT_FLOAT_EQ(r.cloud.points[1].z(), 300.0f);
	EXPECT_FALSE(r.cloud.hasColors());
}

TEST(CloudIo, NonFiniteDroppedAndCounted)
{
	TempDir dir;
	writeText(dir.path() / "n.xyz", "# x y z\n1 2 3\nnan 1 1\n4 5 6\n1 inf 2\n");
	auto r = readCloud(dir.path() / "n.xyz");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.pointsInFile, 4u);
	EXPECT_EQ(r.droppedNonFinite, 2u);
	ASSERT_EQ(r.cloud.size(), 2u);
	EXPECT_EQ(r.sourceIndex, (std::vector<uint32_t>{0, 2}));

	writeText(dir.path() / "all.xyz", "nan 1 1\n1 nan 2\n");
	auto bad = readCloud(dir.path() / "all.xyz");
	EXPECT_EQ(bad.status.code(), StatusCode::BadInput);
	EXPECT_NE(bad.status.message().find("NaN"), std::string::npos);
}

TEST(CloudIo, XyzWithColour)
{
	TempDir dir;
	writeText(dir.path() / "c.txt", "1,2,3,255,128,0\n4 5 6 1 2 3\n");
	auto r = readCloud(dir.path() / "c.txt");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	ASSERT_TRUE(r.cloud.hasColors());
	EXPECT_EQ(r.cloud.colors[0], (Rgb{255, 128, 0}));
	EXPECT_FLOAT_EQ(r.cloud.points[1].z(), 6.0f);
}

TEST(CloudIo, PcdAscii)
{
	TempDir dir;
	writeText(dir.path() / "a.pcd", "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
					"COUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n"
					"DATA ascii\n1 2 3\n4 5 6\n7 8 9.5\n");
	auto r = readCloud(dir.path() / "a.pcd");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	ASSERT_EQ(r.cloud.size(), 3u);
	EXPECT_FLOAT_EQ(r.cloud.points[2].z(), 9.5f);
}

struct BadCase {
	const char *name;
	std::string content;
	const char *expect; // a word the message must contain
};

TEST(CloudIo, BadInputsGiveOneClearMessage)
{
	TempDir dir;
	std::string truncated = "ply\nformat binary_little_endian 1.0\nelement vertex 10\n"
				"property float x\nproperty float y\nproperty float z\nend_header\n";
	truncated += std::string(12 * 4 + 5, '\0');
	const std::vector<BadCase> cases = {
		{"empty.ply", "", "empty"},
		{"header.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
			       "property float y\nproperty float z\nend_header\n",
		 "no vertices"},
		{"noend.ply", "ply\nformat ascii 1.0\nelement vertex 3\n", "end_header"},
		{"trunc.ply", truncated, "truncated"},
		{"asciitrunc.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
				   "property float y\nproperty float z\nend_header\n1 2 3\n4 5\n",
		 "truncated"},
		{"noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float a\nend_header\n1\n",
		 "x, y, z"},
		{"noverts.ply", "ply\nformat ascii 1.0\nelement face 0\nend_header\n", "no vertex"},
		{"cloud.foo", "hello world\n", "unknown format"},
		{"words.xyz", "a b c\n", "not a number"},
		{"short.xyz", "1 2\n", "fewer than 3"},
		{"blank.xyz", "# only a comment\n\n", "no points"},
	};
	for (const auto &c : cases) {
		writeText(dir.path() / c.name, c.content);
		auto r = readCloud(dir.path() / c.name);
		EXPECT_FALSE(r.status.ok()) << c.name;
		EXPECT_NE(r.status.message().find(c.expect), std::string::npos)
			<< c.name << ": " << r.status.message();
		EXPECT_EQ(r.status.message().find('\n'), std::string::npos) << c.name;
	}
	auto missing = readCloud(dir.path() / "missing.ply");
	EXPECT_EQ(missing.status.code(), StatusCode::NotFound);
}

TEST(CloudIo, RealYcbScan)
{
	RELICSCAN_REQUIRE_DATA(path, "ycb/005_tomato_soup_can.ply");
	auto r = readCloud(path);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.pointsInFile, 400000u);
	EXPECT_TRUE(r.cloud.hasColors());
}
