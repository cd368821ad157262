#include <cmath>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/cloud/mesh_sampling.h"
#include "relicscan/unfold/unfold.h"
#include "synthetic_relic.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::cloud;
using relicscan::test::TempDir;

namespace {

double vase(double z)
{
	return 40.0 + 8.0 * std::sin(M_PI * z / 120.0);
}

/* A vase as a photogrammetry export thinned to a few thousand vertices: rings of vertices
 * (around x up), quads split in two, colour from the angle. */
Mesh vaseMesh(int around, int up)
{
	Mesh m;
	for (int a = 0; a <= up; a++) {
		const double z = 120.0 * a / up;
		for (int b = 0; b < around; b++) {
			const double th = 2 * M_PI * b / around;
			m.vertices.emplace_back(vase(z) * std::cos(th), vase(z) * std::sin(th), z);
			m.colors.push_back({static_cast<uint8_t>(b * 255 / around), 100, static_cast<uint8_t>(a * 255 / up)});
		}
	}
	for (int a = 0; a < up; a++)
		for (int b = 0; b < around; b++) {
			const uint32_t p = a * around + b, q = a * around + (b + 1) % around;
			m.triangles.push_back({p, q, p + around});
			m.triangles.push_back({q, q + around, p + around});
		}
	return m;
}

void writePlyMesh(const std::filesystem::path &path, const Mesh &m)
{
	std::ofstream f(path, std::ios::binary);
	f << "ply\nformat ascii 1.0\nelement vertex " << m.vertices.size()
	  << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
	     "property uchar blue\nelement face "
	  << m.triangles.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
	for (size_t k = 0; k < m.vertices.size(); k++)
		f << m.vertices[k].x() << ' ' << m.vertices[k].y() << ' ' << m.vertices[k].z() << ' ' << int(m.colors[k][0])
		  << ' ' << int(m.colors[k][1]) << ' ' << int(m.colors[k][2]) << '\n';
	for (const auto &t : m.triangles)
		f << "3 " << t[0] << ' ' << t[1] << ' ' << t[2] << '\n';
}

} // namespace

TEST(Mesh, SamplesUniformlyByArea)
{
	/* A 10 x 10 mm square as two triangles of unequal shape, and a 10 x 20 mm one beside it:
	 * samples per mm^2 as asked, spread evenly. */
	Mesh m;
	m.vertices = {{0, 0, 0}, {10, 0, 0}, {10, 10, 0}, {0, 10, 0}, {20, 0, 0}, {20, 20, 0}, {10, 20, 0}};
	m.triangles = {{0, 1, 2}, {0, 2, 3}, {1, 4, 5}, {1, 5, 6}};
	MeshSampleOptions o;
	o.densityPerMm2 = 50.0;
	MeshSampleResult r = sampleMeshSurface(m, o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_NEAR(r.areaMm2, 300.0, 1e-9);
	EXPECT_NEAR(static_cast<double>(r.cloud.size()), 15000.0, 3.0 * 4); // at most one extra per triangle
	/* Evenly: the share in each 5 x 5 mm cell of the first square is a quarter of its 5000. */
	int cells[4] = {0, 0, 0, 0};
	size_t inFirst = 0;
	for (const auto &p : r.cloud.points)
		if (p.x() < 10.0f && p.y() < 10.0f) {
			cells[(p.x() >= 5.0f) + 2 * (p.y() >= 5.0f)]++;
			inFirst++;
		}
	EXPECT_NEAR(static_cast<double>(inFirst), 5000.0, 2.0);
	for (int c : cells)
		EXPECT_NEAR(c, 1250, 4 * std::sqrt(1250.0)); // 4 sigma of a binomial count
	m.triangles.push_back({0, 1, 9});
	EXPECT_EQ(sampleMeshSurface(m, o).status.code(), StatusCode::BadInput);
}

TEST(Mesh, PlyAndObjMeshesAreSampledOnTheirFaces)
{
	TempDir dir;
	const Mesh m = vaseMesh(72, 40); // 2952 vertices
	writePlyMesh(dir.path() / "vase.ply", m);
	{
		std::ofstream f(dir.path() / "vase.obj");
		for (size_t k = 0; k < m.vertices.size(); k++)
			f << "v " << m.vertices[k].x() << ' ' << m.vertices[k].y() << ' ' << m.vertices[k].z() << ' '
			  << m.colors[k][0] / 255.0 << ' ' << m.colors[k][1] / 255.0 << ' ' << m.colors[k][2] / 255.0 << '\n';
		for (const auto &t : m.triangles)
			f << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
	}
	ReadCloudOptions o;
	o.sampleMeshes = true;
	o.meshDensityPerMm2 = 4.0;
	for (const char *name : {"vase.ply", "vase.obj"}) {
		ReadCloudResult r = readCloud(dir.path() / name, o);
		ASSERT_TRUE(r.status.ok()) << name << ": " << r.status.message();
		EXPECT_TRUE(r.meshSampled) << name;
		EXPECT_EQ(r.meshVertices, m.vertices.size()) << name;
		EXPECT_EQ(r.meshTriangles, m.triangles.size()) << name;
		EXPECT_NEAR(static_cast<double>(r.cloud.size()), 4.0 * r.meshAreaMm2, 0.01 * 4.0 * r.meshAreaMm2) << name;
		ASSERT_TRUE(r.cloud.hasColors()) << name;
		/* Every sample lies on the faceted vase: within the chord sag of the ring it is on. */
		double worst = 0.0;
		for (const auto &p : r.cloud.points)
			worst = std::max(worst, std::abs(std::hypot(p.x(), p.y()) - vase(p.z())));
		EXPECT_LT(worst, 40.0 * (1.0 - std::cos(M_PI / 72)) + 0.1) << name;
		EXPECT_EQ(r.sourceIndex.size(), r.cloud.size());
	}
	/* Read as before without the option: its vertices. */
	EXPECT_EQ(readCloud(dir.path() / "vase.ply").cloud.size(), m.vertices.size());
	EXPECT_EQ(readCloud(dir.path() / "vase.obj").cloud.size(), m.vertices.size());
	writePlyMesh(dir.path() / "bad.ply", Mesh{m.vertices, m.colors, {{0, 1, 99999}}});
	ReadCloudResult bad = readCloud(dir.path() / "bad.ply", o);
	EXPECT_EQ(bad.status.code(), StatusCode::BadInput);
	EXPECT_NE(bad.status.message().find("vertex that does not exist"), std::string::npos) << bad.status.message();
}

TEST(Mesh, UnfoldsAsDenselyAsTheSurfaceSampledAsACloud)
{
	/* A mesh of a few thousand vertices, sampled by default, against the same surface sampled as
	 * a cloud of as many points: the unfolding's point spacing and development agree. */
	TempDir dir;
	const Mesh m = vaseMesh(90, 40);
	writePlyMesh(dir.path() / "vase.ply", m);
	ReadCloudOptions o;
	o.sampleMeshes = true;
	ReadCloudResult mesh = readCloud(dir.path() / "vase.ply", o);
	ASSERT_TRUE(mesh.status.ok()) << mesh.status.message();
	EXPECT_GT(mesh.cloud.size(), 250000u); // the default: about 300,000 samples
	auto relic = test::makeRelic({.radius = vase, .heightMm = 120.0, .points = mesh.cloud.size()});
	unfold::UnfoldOptions uo;
	uo.axis.mode = unfold::AxisMode::GivenZ;
	uo.rows = 40;
	uo.cols = 120;
	auto fromMesh = unfold::unfoldCloud(mesh.cloud, uo);
	auto fromCloud = unfold::unfoldCloud(relic.cloud, uo);
	ASSERT_TRUE(fromMesh.status.ok()) << fromMesh.status.message();
	ASSERT_TRUE(fromCloud.status.ok());
	EXPECT_NEAR(fromMesh.pointSpacingMm, fromCloud.pointSpacingMm, 0.05 * fromCloud.pointSpacingMm);
	EXPECT_NEAR(static_cast<double>(fromMesh.pointsKept), static_cast<double>(fromCloud.pointsKept),
		    0.05 * fromCloud.pointsKept);
	/* The developed width of the mid row: the vase's circumference there (the facets' chords). */
	const int stride = fromMesh.cols + 1, mid = fromMesh.rows / 2;
	const double width = fromMesh.developedControlPoints[mid * stride + fromMesh.seamColumn].x() -
			     fromMesh.developedControlPointsLeft[mid * stride + fromMesh.seamColumn].x();
	const double z = fromMesh.controlPointsAligned[mid * stride].z();
	EXPECT_NEAR(width, 2 * M_PI * vase(z), 0.01 * 2 * M_PI * vase(z));
}
