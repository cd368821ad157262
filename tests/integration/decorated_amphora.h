#pragma once
/* A held-out decorated amphora for the capture tests (issue 21's light-amphora target): the Colour
 * test's profile as a monotone cubic, a terracotta albedo and a 0.5 mm relief the code was not
 * tuned on, and the measure of a scan folder against the rig's truth (side-wall RMS, p99 and
 * coverage; the developed D's and relief's correlation with the true relief). */
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "capture_scan.h"
#include "relicscan/cloud/cloud_io.h"
#include "relicscan/sim/relic_surface.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/unfold/png_writer.h"
#include "scan_job.h"
#include "test_data.h"

namespace relicscan::test
{

constexpr double kDecoratedZMax = 112.0;
/* The Colour test's amphora (foot, egg-shaped body, shoulder, neck, lip), its knots joined by a
 * monotone cubic (Fritsch-Carlson) sampled every 2 mm: the rig's profile is a polyline, and the
 * smooth surface the unfolding fits cannot follow a polyline's corners (the Colour test's kinks
 * read as up to ~0.5 mm of "relief", more than the decoration's). */
inline const double kDecoratedKnots[][2] = {{0.0, 16.0}, {5.0, 21.0}, {34.0, 43.0}, {58.0, 46.0},
    {80.0, 37.0}, {96.0, 23.0}, {104.0, 18.0}, {112.0, 20.0}};

inline std::string decoratedAmphoraProfile()
{
	const int n = sizeof(kDecoratedKnots) / sizeof(kDecoratedKnots[0]);
	std::vector<double> delta(n - 1), m(n);
	for (int i = 0; i + 1 < n; ++i)
		delta[i] = (kDecoratedKnots[i + 1][1] - kDecoratedKnots[i][1])
		    / (kDecoratedKnots[i + 1][0] - kDecoratedKnots[i][0]);
	m[0] = delta[0];
	m[n - 1] = delta[n - 2];
	for (int i = 1; i + 1 < n; ++i)
		m[i] = delta[i - 1] * delta[i] <= 0 ? 0.0 : (delta[i - 1] + delta[i]) / 2;
	for (int i = 0; i + 1 < n; ++i) {
		if (delta[i] == 0)
			continue;
		const double a = m[i] / delta[i], b = m[i + 1] / delta[i], t = a * a + b * b;
		if (t > 9) {
			m[i] = 3 * a / std::sqrt(t) * delta[i];
			m[i + 1] = 3 * b / std::sqrt(t) * delta[i];
		}
	}
	std::string out = "[";
	int seg = 0;
	for (double z = 0.0; z <= kDecoratedZMax + 1e-9; z += 2.0) {
		while (seg + 2 < n && z > kDecoratedKnots[seg + 1][0])
			++seg;
		const double h = kDecoratedKnots[seg + 1][0] - kDecoratedKnots[seg][0],
			     t = (z - kDecoratedKnots[seg][0]) / h;
		const double r = (2 * t * t * t - 3 * t * t + 1) * kDecoratedKnots[seg][1]
		    + (t * t * t - 2 * t * t + t) * h * m[seg]
		    + (-2 * t * t * t + 3 * t * t) * kDecoratedKnots[seg + 1][1]
		    + (t * t * t - t * t) * h * m[seg + 1];
		char buf[48];
		std::snprintf(buf, sizeof buf, "%s[%.1f, %.4f]", z > 0 ? ", " : "", z, r);
		out += buf;
	}
	return out + "]";
}

inline double decoratedSmoothstep(double e0, double e1, double x)
{
	const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
	return t * t * (3 - 2 * t);
}

/* Relief levels in 0..1 on a base of 0.4 (relief_depth_mm 0.5): 24 flutes on the lower body, a row
 * of 18 stamped rings on the belly, three raised cordons below the shoulder and an incised wave on
 * it. Rows from the top (z = kDecoratedZMax) down, columns around from theta = 0. */
inline double decoratedReliefLevel(double theta, double z)
{
	double v = 0.4;
	/* Flutes between z = 8 and 24: a raised cosine in theta, fading in and out. */
	if (z > 8 && z < 24)
		v += 0.35 * std::pow(std::cos(12.0 * theta), 2) * decoratedSmoothstep(8, 11, z)
		    * (1 - decoratedSmoothstep(21, 24, z));
	/* Stamped rings on the belly at z = 40: 18 of them, 5 mm across, a 1 mm wide incised ring.
	 */
	{
		const double rBelly = 44.0;
		const double step = 2.0 * M_PI / 18.0;
		const double k = std::round(theta / step);
		const double du = (theta - k * step) * rBelly, dz = z - 40.0;
		const double d = std::hypot(du, dz);
		v -= 0.35 * (1.0 - decoratedSmoothstep(0.3, 0.6, std::fabs(d - 2.5)));
	}
	/* Three cordons at z = 60, 64 and 68 (0.8 mm wide). */
	for (double zc : {60.0, 64.0, 68.0})
		v += 0.5 * (1.0 - decoratedSmoothstep(0.3, 0.8, std::fabs(z - zc)));
	/* An incised wave on the shoulder: z = 84 + 3 sin(6 theta), 1 mm wide. */
	v -= 0.4
	    * (1.0
		- decoratedSmoothstep(
		    0.3, 0.6, std::fabs(z - (84.0 + 3.0 * std::sin(6.0 * theta)))));
	return std::clamp(v, 0.0, 1.0);
}

/* Writes the scene (amphora.toml, its 16-bit relief and its albedo) into dir. */
inline std::filesystem::path writeDecoratedAmphora(const std::filesystem::path &dir, int views)
{
	const int w = 1440, h = 448;
	unfold::Image relief = unfold::makeImage(w, h, 1, 16);
	for (int r = 0; r < h; ++r) {
		const double z = kDecoratedZMax * (1.0 - double(r) / (h - 1));
		for (int c = 0; c < w; ++c) {
			const auto v = static_cast<uint16_t>(
			    std::lround(65535 * decoratedReliefLevel(2.0 * M_PI * c / w, z)));
			std::memcpy(
			    relief.data.data() + (static_cast<size_t>(r) * w + c) * 2, &v, 2);
		}
	}
	EXPECT_TRUE(unfold::writePng(dir / "amphora_relief.png", relief, 72.0).ok());
	/* A uniform terracotta (the Colour test's), as an image: the rig before the capture work
	 * read no uniform_albedo key. */
	unfold::Image albedo = unfold::makeImage(8, 8, 3, 8);
	for (size_t i = 0; i < albedo.data.size(); i += 3) {
		albedo.data[i] = 179;
		albedo.data[i + 1] = 128;
		albedo.data[i + 2] = 92;
	}
	EXPECT_TRUE(unfold::writePng(dir / "amphora_albedo.png", albedo, 72.0).ok());
	const auto p = dir / "amphora.toml";
	std::ofstream(p) << "[relic]\nprofile = " << decoratedAmphoraProfile()
			 << "\nrelief = \"amphora_relief.png\"\nrelief_depth_mm = 0.5\nalbedo = "
			    "\"amphora_albedo.png\"\n"
			 << "[rig]\npreset = \"small\"\n[scan]\nviews = " << views << "\n";
	return p;
}

struct Correlation {
	double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
	size_t n = 0;
	void add(double x, double y)
	{
		sx += x;
		sy += y;
		sxx += x * x;
		syy += y * y;
		sxy += x * y;
		++n;
	}
	double value() const
	{
		if (n == 0)
			return 0.0;
		const double cov = sxy / n - sx / n * sy / n;
		return cov / std::sqrt((sxx / n - sx / n * sx / n) * (syy / n - sy / n * sy / n));
	}
};

struct ScanFigures {
	Accuracy accuracy;
	/* Of developed.ply's D (the distance to the patch, the paper's relief) and of its relief
	 * (the distance to the smooth surface, what relief.png shows). */
	double patchCorrelation = 0.0, smoothCorrelation = 0.0;
	size_t reliefPoints = 0;
};

/* cloud.ply and developed.ply of a scan folder against the rig's truth: the side wall's RMS and
 * coverage (measure(), lit whatever the albedo), and the correlation of the developed D (the
 * distance to the patch) with the true relief at the points it came from (as SimScan's test). */
inline ScanFigures measureScanDir(const std::filesystem::path &scanDir, const sim::VirtualRig &rig)
{
	ScanFigures out;
	const auto cloud = cloud::readCloud(scanDir / "cloud.ply");
	EXPECT_TRUE(cloud.status.ok()) << cloud.status.message();
	if (!cloud.status.ok())
		return out;
	out.accuracy = measure(cloud.cloud, rig, 0.0f);
	std::ifstream f(scanDir / "developed.ply", std::ios::binary);
	std::string line, props;
	size_t n = 0;
	while (std::getline(f, line) && line != "end_header") {
		if (line.rfind("element vertex ", 0) == 0)
			n = std::stoul(line.substr(15));
		else if (line.rfind("property ", 0) == 0)
			props += line.substr(9) + ";";
	}
	EXPECT_EQ(props,
	    "float x;float y;float z;float gamma;float relief;uint index;uchar red;uchar "
	    "green;uchar blue;");
	Correlation patch, smooth;
	char buf[27];
	for (size_t i = 0; i < n && f.read(buf, 27); ++i) {
		float d, relief;
		uint32_t idx;
		std::memcpy(&d, buf + 8, 4);
		std::memcpy(&relief, buf + 16, 4);
		std::memcpy(&idx, buf + 20, 4);
		if (idx >= cloud.cloud.size())
			continue;
		const Eigen::Vector3f &p = cloud.cloud.points[idx];
		if (p.z() < 2.0 || p.z() > rig.relic().zMax() - 2.0)
			continue;
		const double t = rig.relic().relief(std::atan2(p.y(), p.x()), p.z());
		patch.add(t, d);
		smooth.add(t, relief);
	}
	out.patchCorrelation = patch.value();
	out.smoothCorrelation = smooth.value();
	out.reliefPoints = patch.n;
	return out;
}

/* Scans the decorated amphora on the small rig with the rig's true calibration and the default
 * capture (metered, HDR auto), unfolded, and measures it. */
struct DecoratedScan {
	ScanFigures figures;
	nlohmann::json exposure;
	bool ok = false;
};

inline DecoratedScan scanDecoratedAmphora(int views, const char *id)
{
	DecoratedScan out;
	test::TempDir tmp;
	const auto scenePath = writeDecoratedAmphora(tmp.path(), views);
	const sim::SceneResult sr = sim::loadScene(scenePath);
	EXPECT_TRUE(sr.status.ok()) << sr.status.message();
	if (!sr.status.ok())
		return out;
	const sim::VirtualRig rig(sr.scene);
	const auto calibPath = tmp.path() / "true.yml";
	EXPECT_TRUE(sl::writeCalibration(calibPath, rig.trueCalibration()).ok());
	station::SimScanOptions o;
	o.scene = scenePath;
	o.calibration = calibPath;
	o.outDir = tmp.path() / "scans";
	o.scanId = id;
	const auto r = station::runSimScan(o); // the default capture: metered, HDR auto
	EXPECT_TRUE(r.status.ok()) << r.status.message();
	if (!r.status.ok())
		return out;
	out.figures = measureScanDir(r.scanDir, rig);
	out.exposure = r.manifest["capture"].value("exposure", nlohmann::json::object());
	out.ok = true;
	const ScanFigures &f = out.figures;
	std::printf("%s, %d views (metered, HDR auto): %zu side points, rms %.4f mm, p99 %.3f mm, "
		    "coverage %.2f %%, relief correlation %.3f (D) %.3f (smooth) over %zu points, "
		    "exposure %s\n",
	    id, views, f.accuracy.points, f.accuracy.rms, f.accuracy.p99, 100 * f.accuracy.coverage,
	    f.patchCorrelation, f.smoothCorrelation, f.reliefPoints, out.exposure.dump().c_str());
	return out;
}

} // namespace relicscan::test
