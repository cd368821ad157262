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

namespace {

/* A surface of revolution about Z from a profile (r, z): rings of `around` vertices, each quad
 * split in two, wound so that a face's normal lies to the right of the profile's direction
 * (e_phi x t): outwards for a profile running out along the base, up the outside, in over the
 * rim and down the inside. flip reverses every face. */
Mesh revolvedMesh(const std::vector<Eigen::Vector2d> &profile, int around, bool flip = false)
{
	Mesh m;
	for (const auto &rz : profile)
		for (int b = 0; b < around; b++) {
			const double th = 2 * M_PI * b / around;
			m.vertices.emplace_back(rz.x() * std::cos(th), rz.x() * std::sin(th), rz.y());
		}
	for (size_t a = 0; a + 1 < profile.size(); a++)
		for (int b = 0; b < around; b++) {
			const uint32_t p = a * around + b, q = a * around + (b + 1) % around;
			const uint32_t r = p + around, s = q + around;
			m.triangles.push_back(flip ? std::array<uint32_t, 3> {p, r, q} : std::array<uint32_t, 3> {p, q, r});
			m.triangles.push_back(flip ? std::array<uint32_t, 3> {q, r, s} : std::array<uint32_t, 3> {q, s, r});
		}
	return m;
}

/* A cup 80 mm tall, 40 mm in radius outside, a 4 mm wall and a 4 mm floor: profile from the
 * base's centre out, up the outside, over the rim, down the inside, in along the floor (1 mm
 * steps). */
std::vector<Eigen::Vector2d> cupProfile()
{
	std::vector<Eigen::Vector2d> p;
	auto segment = [&](Eigen::Vector2d a, Eigen::Vector2d b) {
		const int steps = std::max(1, static_cast<int>(std::lround((b - a).norm())));
		for (int k = p.empty() ? 0 : 1; k <= steps; k++)
			p.push_back(a + (b - a) * (double(k) / steps));
	};
	segment({0, 0}, {40, 0});
	segment({40, 0}, {40, 80});
	segment({40, 80}, {36, 80});
	segment({36, 80}, {36, 4});
	segment({36, 4}, {0, 4});
	return p;
}

/* A sphere's zone between latitudes -80 and 80 degrees, radius r. */
std::vector<Eigen::Vector2d> sphereProfile(double r, int steps)
{
	std::vector<Eigen::Vector2d> p;
	for (int k = 0; k <= steps; k++) {
		const double lat = (-80.0 + 160.0 * k / steps) * M_PI / 180.0;
		p.emplace_back(r * std::cos(lat), r * std::sin(lat));
	}
	return p;
}

double angleDeg(const Eigen::Vector3f &a, const Eigen::Vector3d &b)
{
	const double c = a.cast<double>().normalized().dot(b.normalized());
	return std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / M_PI;
}

void writeBinaryPlyMesh(const std::filesystem::path &path, const Mesh &m)
{
	const bool normals = m.normals.size() == m.vertices.size();
	std::ofstream f(path, std::ios::binary);
	f << "ply\nformat binary_little_endian 1.0\nelement vertex " << m.vertices.size()
	  << "\nproperty float x\nproperty float y\nproperty float z\n"
	  << (normals ? "property float nx\nproperty float ny\nproperty float nz\n" : "") << "element face "
	  << m.triangles.size() << "\nproperty list uchar uint vertex_indices\nend_header\n";
	for (size_t k = 0; k < m.vertices.size(); k++) {
		f.write(reinterpret_cast<const char *>(m.vertices[k].data()), 12);
		if (normals)
			f.write(reinterpret_cast<const char *>(m.normals[k].data()), 12);
	}
	for (const auto &t : m.triangles) {
		const uint8_t three = 3;
		f.write(reinterpret_cast<const char *>(&three), 1);
		f.write(reinterpret_cast<const char *>(t.data()), 12);
	}
}

} // namespace

TEST(Mesh, SampledNormalsAreTheFacesOutwardsAndTellTheInnerWall)
{
	/* A cup as a mesh without normals, read from a PLY file and sampled: each sample's normal is
	 * its face's, outwards. On the walls it is horizontal and within half a facet (180 around:
	 * 1 degree) of the analytic normal at the sample (e_r outside, -e_r inside), so the
	 * unfolding's inner-wall test (n . e_r < -0.3) takes every inner-wall sample and no outer
	 * one. The same with every face turned over (normalsFlipped), and from OBJ. Before, the
	 * samples had no normals. */
	TempDir dir;
	const int around = 180;
	const double halfFacetDeg = 180.0 / around;
	for (bool flip : {false, true}) {
		const Mesh m = revolvedMesh(cupProfile(), around, flip);
		const std::string name = flip ? "cup-flipped" : "cup";
		writeBinaryPlyMesh(dir.path() / (name + ".ply"), m);
		{
			std::ofstream f(dir.path() / (name + ".obj"));
			for (const auto &v : m.vertices)
				f << "v " << v.x() << ' ' << v.y() << ' ' << v.z() << '\n';
			for (const auto &t : m.triangles)
				f << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
		}
		ReadCloudOptions o;
		o.sampleMeshes = true;
		o.meshDensityPerMm2 = 2.0;
		for (const std::string &file : {name + ".ply", name + ".obj"}) {
			const ReadCloudResult r = readCloud(dir.path() / file, o);
			ASSERT_TRUE(r.status.ok()) << file << ": " << r.status.message();
			ASSERT_TRUE(r.cloud.hasNormals()) << file;
			EXPECT_EQ(r.meshNormalsFlipped, flip) << file;
			EXPECT_FALSE(r.meshVertexNormals) << file;
			size_t outer = 0, inner = 0, outerInward = 0, innerInward = 0, base = 0, baseDown = 0;
			double worst = 0.0;
			for (size_t k = 0; k < r.cloud.size(); k++) {
				const Eigen::Vector3f &p = r.cloud.points[k], &n = r.cloud.normals[k];
				const double rad = std::hypot(p.x(), p.y());
				const Eigen::Vector3d er(p.x() / rad, p.y() / rad, 0.0);
				const bool inward = n.x() * er.x() + n.y() * er.y() < -0.3 * n.norm();
				EXPECT_NEAR(n.norm(), 1.0, 1e-5);
				if (p.z() > 0.5f && p.z() < 79.5f && rad > 39.5) {
					outer++;
					outerInward += inward;
					worst = std::max(worst, angleDeg(n, er));
				} else if (p.z() > 4.5f && p.z() < 79.5f && rad < 36.5 && rad > 35.5) {
					inner++;
					innerInward += inward;
					worst = std::max(worst, angleDeg(n, -er));
				} else if (p.z() < 1e-3f) {
					base++;
					baseDown += n.z() < -0.999f;
				}
			}
			EXPECT_GT(outer, 30000u) << file;
			EXPECT_GT(inner, 25000u) << file;
			EXPECT_LE(worst, halfFacetDeg + 0.01) << file;
			EXPECT_EQ(outerInward, 0u) << file;
			EXPECT_EQ(innerInward, inner) << file;
			EXPECT_EQ(baseDown, base) << file;
			std::printf("%s: %zu outer, %zu inner wall samples, worst normal %.3f deg (half a facet %.3f)\n",
				    file.c_str(), outer, inner, worst, halfFacetDeg);
		}
	}
}

TEST(Mesh, VertexNormalsAreInterpolated)
{
	/* A sphere's zone (radius 50 mm, 72 x 32 facets) with its analytic vertex normals, in a PLY
	 * file (nx ny nz) and an OBJ file (vn): the samples' normals, interpolated and normalised,
	 * are the sphere's at the sample (its radial direction: the normals are linear in the
	 * position) within 0.01 degree, where the faces' normals alone are up to 3.5 degrees off
	 * (a facet's angular circumradius). */
	TempDir dir;
	Mesh m = revolvedMesh(sphereProfile(50.0, 32), 72);
	for (const auto &v : m.vertices)
		m.normals.push_back(v.normalized());
	writeBinaryPlyMesh(dir.path() / "sphere.ply", m);
	{
		std::ofstream f(dir.path() / "sphere.obj");
		for (size_t k = 0; k < m.vertices.size(); k++)
			f << "v " << m.vertices[k].x() << ' ' << m.vertices[k].y() << ' ' << m.vertices[k].z() << "\nvn "
			  << m.normals[k].x() << ' ' << m.normals[k].y() << ' ' << m.normals[k].z() << '\n';
		for (const auto &t : m.triangles)
			f << "f " << t[0] + 1 << "//" << t[0] + 1 << ' ' << t[1] + 1 << "//" << t[1] + 1 << ' ' << t[2] + 1
			  << "//" << t[2] + 1 << '\n';
	}
	ReadCloudOptions o;
	o.sampleMeshes = true;
	o.meshDensityPerMm2 = 2.0;
	for (const char *file : {"sphere.ply", "sphere.obj"}) {
		const ReadCloudResult r = readCloud(dir.path() / file, o);
		ASSERT_TRUE(r.status.ok()) << file << ": " << r.status.message();
		ASSERT_TRUE(r.cloud.hasNormals()) << file;
		EXPECT_TRUE(r.meshVertexNormals) << file;
		EXPECT_FALSE(r.meshNormalsFlipped) << file;
		double worst = 0.0;
		for (size_t k = 0; k < r.cloud.size(); k++)
			worst = std::max(worst, angleDeg(r.cloud.normals[k], r.cloud.points[k].cast<double>()));
		EXPECT_LT(worst, 0.01) << file;
	}
	/* Without them: the faces' normals, within the facets' circumradius (72 around, 5 degrees
	 * up: at most 3.54 degrees at the equator), and more than 1 degree off somewhere. */
	m.normals.clear();
	const MeshSampleResult faces = sampleMeshSurface(m, {.densityPerMm2 = 2.0});
	ASSERT_TRUE(faces.status.ok());
	double worst = 0.0;
	for (size_t k = 0; k < faces.cloud.size(); k++)
		worst = std::max(worst, angleDeg(faces.cloud.normals[k], faces.cloud.points[k].cast<double>()));
	EXPECT_LT(worst, 3.54);
	EXPECT_GT(worst, 1.0);
}

TEST(Mesh, DefaultSamplingIsBoundedByTheAreaAndASpacing)
{
	/* As many samples as vertices, at least 300,000, at most 2,000,000, never closer than 0.05 mm
	 * (400 per mm^2). Before: at least 20 per vertex, so a 1 M-vertex export of 30,000 mm^2 took
	 * 400 per mm^2, 12 M samples. */
	EXPECT_DOUBLE_EQ(defaultMeshDensity(30000.0, 2952), 300000.0 / 30000.0);
	EXPECT_NEAR(defaultMeshDensity(30000.0, 1000000), 1e6 / 30000.0, 1e-9);
	EXPECT_NEAR(defaultMeshDensity(30000.0, 20000000), 2e6 / 30000.0, 1e-9);
	EXPECT_NEAR(defaultMeshDensity(10.0, 1000), 400.0, 1e-9);
	/* A fine cylinder (radius 40 mm, 120 mm tall) of 400 x 1000 vertices: about 400,000 samples,
	 * within 4 sigma of the triangles' chance extra sample of area x density. */
	std::vector<Eigen::Vector2d> profile;
	for (int k = 0; k < 1000; k++)
		profile.emplace_back(40.0, 120.0 * k / 999);
	const Mesh m = revolvedMesh(profile, 400);
	ASSERT_EQ(m.vertices.size(), 400000u);
	const MeshSampleResult r = sampleMeshSurface(m);
	ASSERT_TRUE(r.status.ok());
	const double spacing = std::sqrt(r.areaMm2 / 400000.0);
	EXPECT_NEAR(r.densityPerMm2, 1.0 / (spacing * spacing), 1e-9);
	EXPECT_NEAR(static_cast<double>(r.cloud.size()), r.areaMm2 / (spacing * spacing),
		    4.0 * std::sqrt(m.triangles.size() / 4.0));
	EXPECT_EQ(r.cloud.normals.size(), r.cloud.size());
}
