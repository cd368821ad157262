/* detectCloudFormat on each format's bytes, on its extensions and on garbage; writePlyColumns
 * byte for byte against the columns it was given (strides, types, the keep mask);
 * addColourColumns' columns read the colours they point at. */
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>

#include <gtest/gtest.h>

#include "relicscan/cloud/cloud_io.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::cloud;

namespace
{

std::filesystem::path put(const std::filesystem::path &p, const std::string &bytes)
{
	std::ofstream(p, std::ios::binary) << bytes;
	return p;
}

std::string slurp(const std::filesystem::path &p)
{
	std::ifstream in(p, std::ios::binary);
	return std::string((std::istreambuf_iterator<char>(in)), {});
}

} // namespace

TEST(CloudIoDirect, DetectCloudFormatByExtensionThenByBytes)
{
	relicscan::test::TempDir dir;
	const auto &d = dir.path();
	/* By the first bytes, under a name that says nothing. */
	EXPECT_EQ(detectCloudFormat(
		      put(d / "a", "ply\nformat ascii 1.0\nelement vertex 0\nend_header\n")),
	    CloudFormat::Ply);
	EXPECT_EQ(detectCloudFormat(put(
		      d / "b.scan", "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n")),
	    CloudFormat::Pcd);
	EXPECT_EQ(
	    detectCloudFormat(put(d / "c.dat", "VERSION 0.7\nFIELDS x y z\n")), CloudFormat::Pcd);
	/* XYZ and OBJ text has no signature: unknown without the extension. */
	EXPECT_EQ(detectCloudFormat(put(d / "d", "1.0 2.0 3.0\n4 5 6\n")), CloudFormat::Unknown);
	EXPECT_EQ(
	    detectCloudFormat(put(d / "e", "v 1 2 3\nv 4 5 6\nf 1 2 3\n")), CloudFormat::Unknown);
	/* Garbage, an empty file, a missing file, "ply" not at the start. */
	EXPECT_EQ(detectCloudFormat(put(d / "f", std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16))),
	    CloudFormat::Unknown);
	EXPECT_EQ(detectCloudFormat(put(d / "g", "")), CloudFormat::Unknown);
	EXPECT_EQ(detectCloudFormat(d / "missing"), CloudFormat::Unknown);
	EXPECT_EQ(detectCloudFormat(put(d / "h", " ply\n")), CloudFormat::Unknown);
	/* By extension, in any case, whatever the bytes. */
	EXPECT_EQ(detectCloudFormat(put(d / "i.PLY", "garbage")), CloudFormat::Ply);
	EXPECT_EQ(detectCloudFormat(put(d / "j.pcd", "garbage")), CloudFormat::Pcd);
	for (const char *ext : {".xyz", ".txt", ".TXT", ".asc", ".pts"})
		EXPECT_EQ(
		    detectCloudFormat(put(d / (std::string("k") + ext), "ply\n")), CloudFormat::Xyz)
		    << ext;
	EXPECT_EQ(detectCloudFormat(put(d / "l.Obj", "ply\n")), CloudFormat::Obj);
}

/* Columns of every type, strided inside structs, with a keep mask: the header lists them in order
 * with the kept count, the body is each kept vertex's bytes in column order, little-endian. */
TEST(CloudIoDirect, WritePlyColumnsWritesTheColumnsByteForByte)
{
	struct Vertex {
		float x, y, z;
		uint32_t id;
		uint8_t flag;
		double unused;
	};
	std::vector<Vertex> v;
	for (uint32_t k = 0; k < 200000; k++) /* 2.8 MB kept: 256 KiB blocks, and writes of 1 MiB and a last one */
		v.push_back({k * 0.5f, -1.25f * k, 3.0f + k, 0xA0000000u + k,
		    static_cast<uint8_t>(k * 13), 0.0});
	std::vector<float> extra(v.size());
	for (size_t k = 0; k < v.size(); k++)
		extra[k] = 1.0f / (k + 1);
	std::vector<uint8_t> keep(v.size());
	for (size_t k = 0; k < v.size(); k++)
		keep[k] = (k % 3) != 1;
	using T = PlyColumn::Type;
	const std::vector<PlyColumn> columns = {
	    {"x", T::Float, &v[0].x, sizeof(Vertex)},
	    {"y", T::Float, &v[0].y, sizeof(Vertex)},
	    {"z", T::Float, &v[0].z, sizeof(Vertex)},
	    {"quality", T::Float, extra.data(), sizeof(float)},
	    {"index", T::UInt, &v[0].id, sizeof(Vertex)},
	    {"flag", T::UChar, &v[0].flag, sizeof(Vertex)},
	};
	relicscan::test::TempDir dir;
	const auto path = dir.path() / "out.ply";
	ASSERT_TRUE(writePlyColumns(path, v.size(), columns, keep.data()).ok());
	size_t kept = 0;
	for (uint8_t k : keep)
		kept += k;
	const std::string header
	    = "ply\nformat binary_little_endian 1.0\ncomment relicscan, units mm\nelement vertex "
	    + std::to_string(kept)
	    + "\nproperty float x\nproperty float y\nproperty float z\nproperty float quality\n"
	      "property uint index\nproperty uchar flag\nend_header\n";
	std::string body;
	for (size_t k = 0; k < v.size(); k++) {
		if (!keep[k])
			continue;
		const float f[4] = {v[k].x, v[k].y, v[k].z, extra[k]};
		body.append(reinterpret_cast<const char *>(f), 16);
		const uint8_t le[4]
		    = {static_cast<uint8_t>(v[k].id), static_cast<uint8_t>(v[k].id >> 8),
			static_cast<uint8_t>(v[k].id >> 16), static_cast<uint8_t>(v[k].id >> 24)};
		body.append(reinterpret_cast<const char *>(le), 4);
		body.push_back(static_cast<char>(v[k].flag));
	}
	const std::string file = slurp(path);
	ASSERT_EQ(file.size(), header.size() + kept * 21);
	EXPECT_EQ(file.substr(0, header.size()), header);
	EXPECT_TRUE(file.substr(header.size()) == body) << "the body differs";
	/* The reader takes it back: the kept points in order. */
	const ReadCloudResult back = readCloud(path);
	ASSERT_TRUE(back.status.ok()) << back.status.message();
	ASSERT_EQ(back.cloud.size(), kept);
	EXPECT_EQ(back.cloud.points[1], Eigen::Vector3f(v[2].x, v[2].y, v[2].z));
	/* No mask: every vertex; a folder that does not exist: an error, no file. */
	ASSERT_TRUE(writePlyColumns(dir.path() / "all.ply", 5, columns).ok());
	EXPECT_EQ(slurp(dir.path() / "all.ply").size(),
	    header.size() - std::to_string(kept).size() + 1 + 5 * 21);
	EXPECT_FALSE(writePlyColumns(dir.path() / "no" / "such.ply", 5, columns).ok());
	EXPECT_FALSE(std::filesystem::exists(dir.path() / "no"));
}

TEST(CloudIoDirect, AddColourColumnsPointsAtEachChannel)
{
	const std::vector<Rgb> colours = {{1, 2, 3}, {40, 50, 60}, {255, 0, 128}};
	std::vector<PlyColumn> columns = {{"x", PlyColumn::Type::Float, nullptr, 4}};
	addColourColumns(columns, colours);
	ASSERT_EQ(columns.size(), 4u);
	const char *names[3] = {"red", "green", "blue"};
	for (int c = 0; c < 3; c++) {
		const PlyColumn &col = columns[1 + c];
		EXPECT_EQ(col.name, names[c]);
		EXPECT_EQ(col.type, PlyColumn::Type::UChar);
		for (size_t k = 0; k < colours.size(); k++)
			EXPECT_EQ(*(static_cast<const uint8_t *>(col.data) + k * col.stride),
			    colours[k][c])
			    << names[c] << k;
	}
	/* Written, the colours come back through the reader. */
	std::vector<Eigen::Vector3f> pts = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
	std::vector<PlyColumn> all = {{"x", PlyColumn::Type::Float, &pts[0].x(), sizeof(pts[0])},
	    {"y", PlyColumn::Type::Float, &pts[0].y(), sizeof(pts[0])},
	    {"z", PlyColumn::Type::Float, &pts[0].z(), sizeof(pts[0])}};
	addColourColumns(all, colours);
	relicscan::test::TempDir dir;
	ASSERT_TRUE(writePlyColumns(dir.path() / "c.ply", 3, all).ok());
	const ReadCloudResult back = readCloud(dir.path() / "c.ply");
	ASSERT_TRUE(back.status.ok()) << back.status.message();
	ASSERT_TRUE(back.cloud.hasColors());
	EXPECT_EQ(back.cloud.colors, colours);
}
