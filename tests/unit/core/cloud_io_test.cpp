#include <cmath>
#include <cstring>
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/cloud/mesh_sampling.h"
#include "relicscan/cloud/units.h"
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

TEST(CloudUnits, ParsedAndNamed)
{
	LengthUnit u = LengthUnit::Millimetre;
	EXPECT_TRUE(parseLengthUnit("m", u));
	EXPECT_EQ(u, LengthUnit::Metre);
	EXPECT_DOUBLE_EQ(millimetresPer(u), 1000.0);
	EXPECT_TRUE(parseLengthUnit("cm", u));
	EXPECT_DOUBLE_EQ(millimetresPer(u), 10.0);
	EXPECT_STREQ(lengthUnitName(u), "cm");
	EXPECT_TRUE(parseLengthUnit("mm", u));
	EXPECT_DOUBLE_EQ(millimetresPer(u), 1.0);
	EXPECT_FALSE(parseLengthUnit("km", u));
	EXPECT_FALSE(parseLengthUnit("M", u));
	EXPECT_EQ(u, LengthUnit::Millimetre); // left as it was
}

TEST(CloudUnits, ScaleCloudScalesThePointsOnly)
{
	/* Points times the factor (float rounding of the exact product), colours and normals as they
	 * were; a factor of 1 leaves the cloud as it is. */
	PointCloud c = sample();
	for (size_t i = 0; i < c.size(); i++)
		c.normals.emplace_back(0.0f, 0.6f, 0.8f);
	const PointCloud before = c;
	scaleCloud(c, 1000.0);
	ASSERT_EQ(c.size(), before.size());
	for (size_t i = 0; i < c.size(); i++) {
		for (int a = 0; a < 3; a++)
			EXPECT_EQ(c.points[i][a], static_cast<float>(double(before.points[i][a]) * 1000.0)) << i;
		EXPECT_EQ(c.colors[i], before.colors[i]);
		EXPECT_EQ(c.normals[i], before.normals[i]);
	}
	scaleCloud(c, 1.0);
	for (size_t i = 0; i < c.size(); i++)
		EXPECT_EQ(c.points[i], static_cast<float>(1000.0) * before.points[i]);
}

TEST(CloudUnits, ReadCloudScalesAsItReadsBeforeAMeshIsSampled)
{
	/* An XYZ file in centimetres read with 10 mm per unit: ten times its numbers. A mesh in metres
	 * (a 10 x 20 cm rectangle, 0.02 m^2) read with 1000 mm per unit: 20,000 mm^2 and the default
	 * 300,000 samples; read as millimetres (0.02 mm^2) it gave the 0.05 mm spacing's 8 samples. */
	TempDir dir;
	writeText(dir.path() / "a.xyz", "1 2 3\n-4.5 0.25 7\n");
	ReadCloudOptions o;
	o.millimetresPerUnit = 10.0;
	const ReadCloudResult x = readCloud(dir.path() / "a.xyz", o);
	ASSERT_TRUE(x.status.ok()) << x.status.message();
	ASSERT_EQ(x.cloud.size(), 2u);
	EXPECT_EQ(x.cloud.points[1], Eigen::Vector3f(-45.0f, 2.5f, 70.0f));
	writeText(dir.path() / "plate.ply", "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
					    "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
					    "end_header\n0 0 0\n0.1 0 0\n0.1 0.2 0\n0 0.2 0\n3 0 1 2\n3 0 2 3\n");
	o.sampleMeshes = true;
	o.millimetresPerUnit = 1000.0;
	const ReadCloudResult m = readCloud(dir.path() / "plate.ply", o);
	ASSERT_TRUE(m.status.ok()) << m.status.message();
	EXPECT_NEAR(m.meshAreaMm2, 20000.0, 1e-2);
	EXPECT_NEAR(m.meshAcrossMm, 200.0, 1e-3); // its vertices'
	EXPECT_NEAR(static_cast<double>(m.cloud.size()), 300000.0, 4.0);
	float maxX = 0, maxY = 0;
	for (const auto &p : m.cloud.points) {
		maxX = std::max(maxX, p.x());
		maxY = std::max(maxY, p.y());
	}
	EXPECT_NEAR(maxX, 100.0f, 0.5f);
	EXPECT_NEAR(maxY, 200.0f, 0.5f);
	o.millimetresPerUnit = 1.0;
	EXPECT_LT(readCloud(dir.path() / "plate.ply", o).cloud.size(), 20u);
}

TEST(CloudUnits, TheExtentNamesTheSizeAndTheUnitToUse)
{
	/* A box 160 x 80 x 55 mm (a bowl's size) of 20,000 points: 160 mm across, within 0.5 mm. */
	std::mt19937 rng(5);
	std::uniform_real_distribution<float> ux(-80.0f, 80.0f), uy(-40.0f, 40.0f), uz(0.0f, 55.0f);
	PointCloud box;
	for (int k = 0; k < 20000; k++)
		box.points.emplace_back(ux(rng), uy(rng), uz(rng));
	EXPECT_NEAR(cloudAcrossMm(box), 160.0, 0.5);
	EXPECT_TRUE(checkCloudExtent(box, LengthUnit::Millimetre).ok());
	/* One stray point 10 m away does not make it 10 m across. */
	PointCloud stray = box;
	stray.points.emplace_back(10000.0f, 0.0f, 0.0f);
	EXPECT_NEAR(cloudAcrossMm(stray), 160.0, 0.5);
	EXPECT_TRUE(checkCloudExtent(stray, LengthUnit::Millimetre).ok());

	/* The same numbers in metres read as millimetres: 0.16 mm; metres would make it 160 mm. */
	PointCloud metres = box;
	scaleCloud(metres, 0.001);
	const Status small = checkCloudExtent(metres, LengthUnit::Millimetre);
	EXPECT_EQ(small.code(), StatusCode::BadInput);
	EXPECT_EQ(small.message(), "the cloud is 0.16 mm across: is it in metres? use --units m");
	/* In centimetres (16 mm read as mm is a relic's size; 1.6 mm as well: both pass). */
	PointCloud cm = box;
	scaleCloud(cm, 0.01);
	EXPECT_TRUE(checkCloudExtent(cm, LengthUnit::Millimetre).ok());
	/* Millimetres read as metres: 160 m; millimetres make it 160 mm, centimetres 1.6 m. */
	PointCloud huge = box;
	scaleCloud(huge, 1000.0);
	const Status big = checkCloudExtent(huge, LengthUnit::Metre);
	EXPECT_EQ(big.message(), "the cloud is 160 m across: is it in millimetres? use --units mm");
	/* Too large in millimetres already: no unit helps. */
	const Status none = checkCloudExtent(huge, LengthUnit::Millimetre);
	EXPECT_EQ(none.code(), StatusCode::BadInput);
	EXPECT_EQ(none.message(), "the cloud is 160 m across, more than 5 m, read in millimetres: check its units "
				  "(--units mm|cm|m) and its stray points");
	/* The bounds: 1 mm and 5 m across pass, just outside does not. */
	PointCloud pair;
	pair.points = {{0, 0, 0}, {1.0f, 0, 0}};
	EXPECT_TRUE(checkCloudExtent(pair, LengthUnit::Millimetre).ok());
	pair.points[1].x() = 0.99f;
	EXPECT_FALSE(checkCloudExtent(pair, LengthUnit::Millimetre).ok());
	pair.points[1].x() = 5000.0f;
	EXPECT_TRUE(checkCloudExtent(pair, LengthUnit::Millimetre).ok());
	pair.points[1].x() = 5001.0f;
	EXPECT_FALSE(checkCloudExtent(pair, LengthUnit::Millimetre).ok());
}
