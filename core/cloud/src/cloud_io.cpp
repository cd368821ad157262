#include "relicscan/cloud/cloud_io.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <numeric>

#include <tiny_obj_loader.h>

#include "ply_reader.h"
#include "relicscan/cloud/mesh_sampling.h"
#include "relicscan/cloud/units.h"
#include "relicscan/common/log.h"
#include "relicscan/common/plugin.h"

namespace relicscan::cloud {

namespace fs = std::filesystem;

namespace {

std::string lower(std::string s)
{
	std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
	return s;
}

/* A file's bytes, read in one go into a buffer that is not cleared first. */
struct FileBytes {
	std::unique_ptr<char[]> data;
	size_t size = 0;
	std::string_view view() const { return {data.get(), size}; }
};

Status readWholeFile(const fs::path &path, FileBytes &bytes)
{
	std::error_code ec;
	if (!fs::exists(path, ec))
		return {StatusCode::NotFound, "input " + path.string() + " does not exist"};
	if (fs::is_directory(path, ec))
		return {StatusCode::BadInput, "input " + path.string() + " is a folder, not a point cloud"};
	FILE *f = std::fopen(path.c_str(), "rb");
	if (!f)
		return {StatusCode::IoError, "cannot open " + path.string() + ": " + std::strerror(errno)};
	std::fseek(f, 0, SEEK_END);
	long size = std::ftell(f);
	std::fseek(f, 0, SEEK_SET);
	bytes.size = size > 0 ? static_cast<size_t>(size) : 0;
	bytes.data.reset(new char[std::max<size_t>(bytes.size, 1)]);
	size_t got = bytes.size == 0 ? 0 : std::fread(bytes.data.get(), 1, bytes.size, f);
	std::fclose(f);
	if (got != bytes.size)
		return {StatusCode::IoError, "cannot read " + path.string()};
	return {};
}

Status parseXyz(std::string_view data, PointCloud &cloud)
{
	const char *p = data.data();
	const char *end = p + data.size();
	size_t lineNo = 0;
	int columns = -1;
	while (p < end) {
		const char *nl = static_cast<const char *>(std::memchr(p, '\n', end - p));
		const char *le = nl ? nl : end;
		lineNo++;
		double v[9];
		int n = 0;
		const char *q = p;
		bool comment = false;
		while (q < le) {
			while (q < le && (*q == ' ' || *q == '\t' || *q == ',' || *q == ';' || *q == '\r'))
				q++;
			if (q >= le)
				break;
			if (n == 0 && (*q == '#' || *q == '/' || *q == '%')) {
				comment = true;
				break;
			}
			double x;
			auto [r, ec] = std::from_chars(q, le, x);
			if (ec != std::errc()) {
				char buf[40];
				size_t len = std::min<size_t>(le - q, sizeof(buf) - 1);
				std::memcpy(buf, q, len);
				buf[len] = 0;
				char *e2;
				x = std::strtod(buf, &e2);
				if (e2 == buf)
					return {StatusCode::BadInput, "XYZ line " + std::to_string(lineNo) +
									      " has a value that is not a number"};
				r = q + (e2 - buf);
			}
			if (n < 9)
				v[n] = x;
			n++;
			q = r;
		}
		p = nl ? nl + 1 : end;
		if (comment || n == 0)
			continue;
		if (n < 3)
			return {StatusCode::BadInput,
				"XYZ line " + std::to_string(lineNo) + " has fewer than 3 values"};
		int cols = n >= 9 ? 9 : (n >= 6 ? 6 : 3);
		if (columns < 0)
			columns = cols;
		cloud.points.emplace_back(float(v[0]), float(v[1]), float(v[2]));
		if (columns >= 6) {
			if (cols < 6)
				return {StatusCode::BadInput, "XYZ line " + std::to_string(lineNo) +
								      " has no colour where earlier lines have one"};
			auto c = [](double x) {
				return static_cast<uint8_t>(std::clamp(std::round(x), 0.0, 255.0));
			};
			cloud.colors.push_back({c(v[3]), c(v[4]), c(v[5])});
		}
		if (columns >= 9)
			cloud.normals.emplace_back(float(v[6]), float(v[7]), float(v[8]));
	}
	if (cloud.points.empty())
		return {StatusCode::BadInput, "XYZ file has no points"};
	return {};
}

/* PCD through PCL, in a module (PCL's I/O library loads VTK and much more at start-up). */
Status readPcd(const fs::path &path, PointCloud &cloud)
{
	using ReadPcd = int (*)(const char *, PointCloud *, std::string *);
	const PluginSymbol sym = pluginSymbol("pcd", "relicscanReadPcd");
	if (!sym.address)
		return {StatusCode::Internal, "cannot read PCD: " + sym.error};
	std::string error;
	const int code = reinterpret_cast<ReadPcd>(sym.address)(path.c_str(), &cloud, &error);
	if (code != 0)
		return {static_cast<StatusCode>(code), error};
	return {};
}

/* OBJ through tinyobjloader: the vertices (with their colours when every vertex has one), the
 * faces, triangulated, and the vertex normals when every vertex has one (a vertex's corners may
 * name different normals: their mean). */
Status readObj(const fs::path &path, Mesh &mesh)
{
	tinyobj::attrib_t attrib;
	std::vector<tinyobj::shape_t> shapes;
	std::vector<tinyobj::material_t> materials;
	std::string warn, err;
	const std::string base = path.parent_path().string() + "/";
	if (!tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, path.c_str(), base.c_str(), true, false)) {
		while (!err.empty() && (err.back() == '\n' || err.back() == '\r'))
			err.pop_back();
		return {StatusCode::BadInput, "cannot read OBJ: " + (err.empty() ? std::string("malformed") : err)};
	}
	const size_t nv = attrib.vertices.size() / 3;
	if (nv == 0)
		return {StatusCode::BadInput, "OBJ file has no vertices"};
	mesh.vertices.resize(nv);
	for (size_t v = 0; v < nv; v++)
		mesh.vertices[v] = Eigen::Vector3f(attrib.vertices[3 * v], attrib.vertices[3 * v + 1], attrib.vertices[3 * v + 2]);
	if (attrib.colors.size() == 3 * nv) {
		mesh.colors.resize(nv);
		for (size_t v = 0; v < nv; v++)
			for (int c = 0; c < 3; c++)
				mesh.colors[v][c] = static_cast<uint8_t>(std::clamp(std::lround(attrib.colors[3 * v + c] * 255.0), 0L, 255L));
	}
	const size_t nn = attrib.normals.size() / 3;
	std::vector<Eigen::Vector3f> normalSum(nn > 0 ? nv : 0, Eigen::Vector3f::Zero());
	for (const auto &shape : shapes) {
		const auto &ix = shape.mesh.indices;
		size_t at = 0;
		for (unsigned char corners : shape.mesh.num_face_vertices) {
			for (unsigned k = 2; k < corners; k++) {
				const int a = ix[at].vertex_index, b = ix[at + k - 1].vertex_index, c = ix[at + k].vertex_index;
				if (a < 0 || b < 0 || c < 0 || size_t(a) >= nv || size_t(b) >= nv || size_t(c) >= nv)
					return {StatusCode::BadInput, "OBJ face refers to a vertex that does not exist"};
				mesh.triangles.push_back({uint32_t(a), uint32_t(b), uint32_t(c)});
			}
			for (unsigned k = 0; k < corners && nn > 0; k++) {
				const int v = ix[at + k].vertex_index, n = ix[at + k].normal_index;
				if (v >= 0 && size_t(v) < nv && n >= 0 && size_t(n) < nn)
					normalSum[v] += Eigen::Vector3f(attrib.normals[3 * n], attrib.normals[3 * n + 1],
									attrib.normals[3 * n + 2])
								.normalized();
			}
			at += corners;
		}
	}
	const bool everyVertex = nn > 0 && std::all_of(normalSum.begin(), normalSum.end(), [](const Eigen::Vector3f &n) {
		return n.allFinite() && n.squaredNorm() > 0.0f;
	});
	if (everyVertex) {
		mesh.normals = std::move(normalSum);
		for (auto &n : mesh.normals)
			n.normalize();
	}
	return {};
}

} // namespace

CloudFormat detectCloudFormat(const fs::path &path)
{
	std::string ext = lower(path.extension().string());
	if (ext == ".ply")
		return CloudFormat::Ply;
	if (ext == ".pcd")
		return CloudFormat::Pcd;
	if (ext == ".xyz" || ext == ".txt" || ext == ".asc" || ext == ".pts")
		return CloudFormat::Xyz;
	if (ext == ".obj")
		return CloudFormat::Obj;
	std::ifstream in(path, std::ios::binary);
	char head[16] = {};
	in.read(head, sizeof(head) - 1);
	std::string_view h(head);
	if (h.substr(0, 3) == "ply")
		return CloudFormat::Ply;
	if (h.find(".PCD") != std::string_view::npos || h.substr(0, 7) == "VERSION")
		return CloudFormat::Pcd;
	return CloudFormat::Unknown;
}

ReadCloudResult readCloud(const fs::path &path)
{
	return readCloud(path, ReadCloudOptions{});
}

ReadCloudResult readCloud(const fs::path &path, const ReadCloudOptions &options)
{
	ReadCloudResult result;
	std::error_code ec;
	if (!fs::exists(path, ec)) {
		result.status = {StatusCode::NotFound, "input " + path.string() + " does not exist"};
		return result;
	}
	if (fs::is_regular_file(path, ec) && fs::file_size(path, ec) == 0) {
		result.status = {StatusCode::BadInput, "input " + path.string() + " is empty"};
		return result;
	}
	CloudFormat format = detectCloudFormat(path);
	PointCloud raw;
	Status status;
	Mesh mesh; // a file's faces, when it has them
	auto takeMesh = [&](PointCloud &vertices) {
		scaleCloud(vertices, options.millimetresPerUnit);
		result.meshVertices = vertices.size();
		result.meshTriangles = mesh.triangles.size();
		if (!options.sampleMeshes || mesh.triangles.empty())
			return Status{};
		result.meshAcrossMm = cloudAcrossMm(vertices);
		mesh.vertices = std::move(vertices.points);
		if (vertices.colors.size() == mesh.vertices.size())
			mesh.colors = std::move(vertices.colors);
		if (vertices.normals.size() == mesh.vertices.size())
			mesh.normals = std::move(vertices.normals);
		MeshSampleOptions mo;
		mo.densityPerMm2 = options.meshDensityPerMm2;
		MeshSampleResult sampled = sampleMeshSurface(mesh, mo);
		if (!sampled.status.ok())
			return sampled.status;
		vertices = std::move(sampled.cloud);
		result.meshSampled = true;
		result.meshAreaMm2 = sampled.areaMm2;
		result.meshDensityPerMm2 = sampled.densityPerMm2;
		result.meshVertexNormals = !mesh.normals.empty();
		result.meshNormalsFlipped = sampled.normalsFlipped;
		return Status{};
	};
	switch (format) {
	case CloudFormat::Ply: {
		FileBytes bytes;
		status = readWholeFile(path, bytes);
		if (!status.ok())
			break;
		const std::string_view data = bytes.view();
		PlyContents ply;
		status = readPly(data, ply);
		if (!status.ok())
			break;
		raw.points = std::move(ply.points);
		raw.colors = std::move(ply.colors);
		raw.normals = std::move(ply.normals);
		mesh.triangles = std::move(ply.triangles);
		status = takeMesh(raw);
		size_t nl = data.find("format ");
		std::string f = nl == std::string::npos ? "" : std::string(data.substr(nl + 7, 20));
		result.format = f.rfind("ascii", 0) == 0      ? "ply-ascii"
				: f.rfind("binary_big", 0) == 0 ? "ply-binary-be"
								: "ply-binary-le";
		break;
	}
	case CloudFormat::Pcd:
		status = readPcd(path, raw);
		scaleCloud(raw, options.millimetresPerUnit);
		result.format = "pcd";
		break;
	case CloudFormat::Xyz: {
		FileBytes bytes;
		status = readWholeFile(path, bytes);
		if (status.ok())
			status = parseXyz(bytes.view(), raw);
		scaleCloud(raw, options.millimetresPerUnit);
		result.format = "xyz";
		break;
	}
	case CloudFormat::Obj:
		status = readObj(path, mesh);
		result.format = "obj";
		if (status.ok()) {
			raw.points = std::move(mesh.vertices);
			raw.colors = std::move(mesh.colors);
			raw.normals = std::move(mesh.normals);
			mesh.vertices.clear();
			mesh.colors.clear();
			mesh.normals.clear();
			status = takeMesh(raw);
		}
		break;
	case CloudFormat::Unknown:
		status = {StatusCode::BadInput, "input " + path.string() +
							" has an unknown format (expected .ply, .pcd, .xyz, .txt or .obj)"};
		break;
	}
	if (!status.ok()) {
		if (status.message().find(path.filename().string()) == std::string::npos)
			status = {status.code(), path.filename().string() + ": " + status.message()};
		result.status = status;
		return result;
	}

	result.pointsInFile = raw.points.size();
	const bool color = raw.hasColors(), normal = raw.hasNormals();
	const bool allFinite = std::all_of(raw.points.begin(), raw.points.end(),
					   [](const Eigen::Vector3f &p) { return p.allFinite(); });
	if (allFinite && !raw.empty()) {
		/* The usual case: the cloud is the file's, no copy. */
		result.sourceIndex.resize(raw.size());
		std::iota(result.sourceIndex.begin(), result.sourceIndex.end(), 0u);
		result.cloud = std::move(raw);
		return result;
	}
	result.cloud.points.reserve(raw.size());
	result.sourceIndex.reserve(raw.size());
	if (color)
		result.cloud.colors.reserve(raw.size());
	if (normal)
		result.cloud.normals.reserve(raw.size());
	for (size_t i = 0; i < raw.size(); i++) {
		if (!raw.points[i].allFinite()) {
			result.droppedNonFinite++;
			continue;
		}
		result.cloud.points.push_back(raw.points[i]);
		result.sourceIndex.push_back(static_cast<uint32_t>(i));
		if (color)
			result.cloud.colors.push_back(raw.colors[i]);
		if (normal)
			result.cloud.normals.push_back(raw.normals[i]);
	}
	if (result.cloud.empty()) {
		result.status = {StatusCode::BadInput,
				 path.filename().string() + ": all " + std::to_string(result.pointsInFile) +
					 " points have NaN or infinite coordinates"};
		return result;
	}
	if (result.droppedNonFinite > 0)
		log::category("cloud")->warn("{}: dropped {} of {} points with NaN/Inf coordinates",
					     path.filename().string(), result.droppedNonFinite,
					     result.pointsInFile);
	return result;
}

} // namespace relicscan::cloud
