#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/unfold/axis_estimation.h"
#include "relicscan/unfold/sherd_faces.h"
#include "relicscan/unfold/unfold.h"

/* The sherd tests' comparisons with the exact truth of a synthetic sherd (cloud/synthetic_sherd.h):
 * the axis, the faces, a face's development and relief, the true section in (r, z) and the paths
 * of profile.svg. Shared by the sherd tests (sherd_axis, sherd_faces, sherd_development,
 * profile_drawing, sherd_heldout). */
namespace relicscan::test
{

/* The angle (degrees) between the axes and the distance (mm) between them at the point c. */
struct AxisError {
	double deg, mm;
};
inline AxisError axisError(const Eigen::Vector3d &p, const Eigen::Vector3d &d,
    const cloud::SyntheticSherd &s, const Eigen::Vector3d &c)
{
	const Eigen::Vector3d td = s.axisDirection.normalized();
	AxisError e;
	e.deg = std::acos(std::min(1.0, std::abs(d.normalized().dot(td)))) * 180.0 / M_PI;
	/* Both axes' points in the plane through c across the true axis. */
	auto inPlane = [&](const Eigen::Vector3d &o, const Eigen::Vector3d &dd) {
		return Eigen::Vector3d(o + ((c - o).dot(td) / dd.dot(td)) * dd);
	};
	const Eigen::Vector3d a = inPlane(p, d.normalized()), b = inPlane(s.axisPoint, td);
	e.mm = (a - b).norm();
	return e;
}

inline Eigen::Vector3d centroidOf(const cloud::PointCloud &c)
{
	Eigen::Vector3d g = Eigen::Vector3d::Zero();
	for (const auto &p : c.points)
		g += p.cast<double>();
	return g / static_cast<double>(c.size());
}

/* The faces told against the truth. */
struct FaceScore {
	double exteriorRecall = 0, interiorRecall = 0, breakRecall = 0;
	double wrongSide = 0; // share of exterior/interior points put on the other face
};

inline FaceScore scoreFaces(const cloud::SyntheticSherd &s, const unfold::FaceResult &f)
{
	size_t hit[3] = {0, 0, 0}, wrong = 0, faces = 0;
	for (size_t i = 0; i < s.face.size(); i++) {
		hit[s.face[i]] += f.face[i] == s.face[i];
		if (s.face[i] != 2) {
			faces++;
			wrong += f.face[i] == 1 - s.face[i];
		}
	}
	FaceScore out;
	out.exteriorRecall = double(hit[0]) / std::max<size_t>(1, s.counts[0]);
	out.interiorRecall = double(hit[1]) / std::max<size_t>(1, s.counts[1]);
	out.breakRecall = double(hit[2]) / std::max<size_t>(1, s.counts[2]);
	out.wrongSide = double(wrong) / std::max<size_t>(1, faces);
	return out;
}

/* A face's profile: the exterior's r(z), or the interior's, moved the thickness in along the
 * normal, (r, height) at the exterior's height z. */
inline Eigen::Vector2d faceProfile(const cloud::SherdSpec &spec, double inset, double z)
{
	const double h = 1e-4, dr = (spec.radius(z + h) - spec.radius(z - h)) / (2 * h),
		     l = std::sqrt(1 + dr * dr);
	return {spec.radius(z) - inset / l, z + inset * dr / l};
}

/* The arc length of a face's profile from z0 to z. */
inline double profileArc(const cloud::SherdSpec &spec, double inset, double z)
{
	const int steps = 400;
	double s = 0.0;
	for (int k = 0; k < steps; k++) {
		const double a = spec.z0Mm + (z - spec.z0Mm) * k / steps,
			     b = spec.z0Mm + (z - spec.z0Mm) * (k + 1) / steps;
		s += (faceProfile(spec, inset, b) - faceProfile(spec, inset, a)).norm();
	}
	return s;
}

inline double pearson(const std::vector<double> &a, const std::vector<double> &b)
{
	double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
	const double n = static_cast<double>(a.size());
	for (size_t k = 0; k < a.size(); k++) {
		sa += a[k];
		sb += b[k];
		saa += a[k] * a[k];
		sbb += b[k] * b[k];
		sab += a[k] * b[k];
	}
	const double cov = sab / n - sa / n * sb / n;
	return cov / std::sqrt((saa / n - sa / n * sa / n) * (sbb / n - sb / n * sb / n));
}

/* A face's development against the truth: x = r(z) (theta - theta0) (sign: the way x grows),
 * y = the profile's arc + a constant; theta0 and the constant by least squares. */
struct Development {
	double rms = 0.0;
	size_t points = 0;
};
inline Development developmentError(const cloud::SyntheticSherd &s, const cloud::SherdSpec &spec,
    const unfold::UnfoldResult &r, uint8_t face, const std::vector<uint32_t> *index, double sign,
    double inset)
{
	std::vector<size_t> at; // index into r's arrays
	std::vector<size_t> src;
	const size_t m = r.x.size();
	for (size_t k = 0; k < m; k++) {
		const size_t i = index ? (*index)[k] : k;
		if (!r.kept[k] || s.face[i] != face)
			continue;
		at.push_back(k);
		src.push_back(i);
	}
	Development d;
	d.points = at.size();
	if (at.empty())
		return d;
	double st = 0, sy = 0;
	std::vector<double> rad(at.size()), arc(at.size());
	for (size_t q = 0; q < at.size(); q++) {
		const size_t i = src[q];
		rad[q] = faceProfile(spec, inset, s.z[i]).x();
		arc[q] = profileArc(spec, inset, s.z[i]);
		st += s.theta[i] - sign * r.x[at[q]] / rad[q];
		sy += r.y[at[q]] - arc[q];
	}
	const double th0 = st / at.size(), y0 = sy / at.size();
	double ss = 0;
	for (size_t q = 0; q < at.size(); q++) {
		const size_t i = src[q];
		const double ex = r.x[at[q]] - sign * rad[q] * (s.theta[i] - th0),
			     ey = r.y[at[q]] - arc[q] - y0;
		ss += ex * ex + ey * ey;
	}
	d.rms = std::sqrt(ss / at.size());
	return d;
}

/* The figures of the targets on one unfolding. */
struct SherdScores {
	double exteriorRms = 0.0, reliefCorr = 0.0, foreignShare = 0.0, innerShare = 0.0,
	       interiorRms = 0.0;
	double xCentre = 0.0; // (x min + x max) / 2 of the development
};

inline SherdScores scoreSherd(
    const cloud::SyntheticSherd &s, const cloud::SherdSpec &spec, const unfold::UnfoldResult &r)
{
	SherdScores out;
	out.exteriorRms = developmentError(s, spec, r, 0, nullptr, 1.0, 0.0).rms;
	size_t kept = 0, foreign = 0;
	double xMin = 1e30, xMax = -1e30;
	std::vector<double> got, truth;
	for (size_t i = 0; i < s.face.size(); i++) {
		if (!r.kept[i])
			continue;
		kept++;
		foreign += s.face[i] != 0;
		xMin = std::min<double>(xMin, r.x[i]);
		xMax = std::max<double>(xMax, r.x[i]);
		if (s.face[i] == 0) {
			got.push_back(r.relief[i]);
			truth.push_back(s.relief[i]);
		}
	}
	out.reliefCorr = got.empty() ? 0.0 : pearson(got, truth);
	out.foreignShare = static_cast<double>(foreign) / std::max<size_t>(kept, 1);
	out.xCentre = 0.5 * (xMin + xMax);
	if (r.interior) {
		size_t in = 0;
		for (size_t k = 0; k < r.interiorIndex.size(); k++)
			in += s.face[r.interiorIndex[k]] == 1 && r.interior->kept[k];
		out.innerShare = static_cast<double>(in) / std::max<size_t>(s.counts[1], 1);
		out.interiorRms = developmentError(
		    s, spec, *r.interior, 1, &r.interiorIndex, -1.0, spec.thicknessMm)
				      .rms;
	}
	return out;
}

/* A vessel's profile and the sherd's part of it, for the pottery record's tests. */
struct Vessel {
	const char *name;
	std::function<double(double)> radius;
	double z0, z1, arcDeg, thicknessMm;
};

/* A break wanders up and down along the arc: the points for which gone(theta, z) holds are taken
 * away, as a sherd broken off there has them not. */
inline void cutSherd(
    cloud::SyntheticSherd &s, const std::function<bool(double theta, double z)> &gone)
{
	cloud::SyntheticSherd out;
	out.axisPoint = s.axisPoint;
	out.axisDirection = s.axisDirection;
	out.rotation = s.rotation;
	out.translation = s.translation;
	for (size_t i = 0; i < s.cloud.size(); i++) {
		if (gone(s.theta[i], s.z[i]))
			continue;
		out.cloud.points.push_back(s.cloud.points[i]);
		if (s.cloud.hasNormals())
			out.cloud.normals.push_back(s.cloud.normals[i]);
		out.face.push_back(s.face[i]);
		out.theta.push_back(s.theta[i]);
		out.z.push_back(s.z[i]);
		out.relief.push_back(s.relief[i]);
		out.counts[s.face[i]]++;
	}
	s = std::move(out);
}

inline unfold::AxisResult trueAxis(const cloud::SyntheticSherd &s)
{
	unfold::AxisResult a;
	a.origin = s.axisPoint;
	a.direction = s.axisDirection;
	return a;
}

/* The true section's boundary in (r, z): the exterior, the interior (the exterior moved the
 * thickness in along its normal) and the top break between them. */
struct TrueSection {
	std::vector<Eigen::Vector2d> exterior, interior;
	std::vector<double> param; // the profile's height z of each
};

inline TrueSection trueSection(const Vessel &v)
{
	TrueSection t;
	for (int k = 0; k <= 4000; k++) {
		const double z = v.z0 + (v.z1 - v.z0) * k / 4000.0, h = 1e-4;
		const double dr
		    = (v.radius(std::min(v.z1, z + h)) - v.radius(std::max(v.z0, z - h)))
		    / (std::min(v.z1, z + h) - std::max(v.z0, z - h));
		const Eigen::Vector2d n = Eigen::Vector2d(1.0, -dr).normalized();
		t.exterior.emplace_back(v.radius(z), z);
		t.param.push_back(z);
		t.interior.push_back(Eigen::Vector2d(v.radius(z), z) - v.thicknessMm * n);
	}
	return t;
}

inline double distanceToPolyline(const Eigen::Vector2d &p, const std::vector<Eigen::Vector2d> &l)
{
	double best = 1e300;
	for (size_t i = 0; i + 1 < l.size(); i++) {
		const Eigen::Vector2d e = l[i + 1] - l[i];
		const double t
		    = std::clamp((p - l[i]).dot(e) / std::max(e.squaredNorm(), 1e-18), 0.0, 1.0);
		best = std::min(best, (p - (l[i] + t * e)).norm());
	}
	return best;
}

/* The numbers of an SVG path's d attribute ("M x y L x y ... Z"), as points. */
inline std::vector<Eigen::Vector2d> svgPath(const std::string &svg, const std::string &id)
{
	const std::regex re("<path id=\"" + id + "\" d=\"([^\"]*)\"");
	std::smatch m;
	std::vector<Eigen::Vector2d> out;
	if (!std::regex_search(svg, m, re))
		return out;
	std::stringstream ss(m[1].str());
	std::string tok;
	std::vector<double> v;
	while (ss >> tok)
		if (tok != "M" && tok != "L" && tok != "Z")
			v.push_back(std::stod(tok));
	for (size_t i = 0; i + 1 < v.size(); i += 2)
		out.emplace_back(v[i], v[i + 1]);
	return out;
}

/* One uint column (e.g. "index") of a binary little-endian PLY's vertices, as the unfolding writes
 * developed.ply and interior_developed.ply; empty when the file or the column is not there. */
inline std::vector<uint32_t> plyUintColumn(
    const std::filesystem::path &path, const std::string &name)
{
	std::ifstream f(path, std::ios::binary);
	std::string line;
	size_t n = 0, stride = 0, at = 0;
	bool found = false, binary = false, inVertex = false;
	auto sizeOf = [](const std::string &t) -> size_t {
		if (t == "char" || t == "uchar" || t == "int8" || t == "uint8")
			return 1;
		if (t == "short" || t == "ushort" || t == "int16" || t == "uint16")
			return 2;
		if (t == "double" || t == "float64")
			return 8;
		return 4;
	};
	while (std::getline(f, line) && line != "end_header") {
		std::istringstream ls(line);
		std::string word, type, prop;
		ls >> word;
		if (word == "format")
			binary = line.find("binary_little_endian") != std::string::npos;
		else if (word == "element") {
			std::string element;
			ls >> element >> n;
			inVertex = element == "vertex";
		} else if (word == "property" && inVertex) {
			ls >> type >> prop;
			if (prop == name && (type == "uint" || type == "uint32")) {
				found = true;
				at = stride;
			}
			stride += sizeOf(type);
		}
	}
	std::vector<uint32_t> out;
	if (!found || !binary)
		return out;
	std::vector<char> row(stride);
	for (size_t i = 0; i < n && f.read(row.data(), static_cast<std::streamsize>(stride)); i++) {
		uint32_t v;
		std::memcpy(&v, row.data() + at, 4);
		out.push_back(v);
	}
	return out;
}

} // namespace relicscan::test
