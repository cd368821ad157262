#pragma once
/* Scans on the virtual rig measured against its truth: the accuracy of a merged cloud, and the
 * amphora of the capture tests (exposure per relic, HDR). */
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/sim/relic_surface.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibration.h"
#include "scan_job.h"
#include "test_data.h"

namespace relicscan::test
{

constexpr int kViews = 8;

struct Accuracy {
	double rms = 0.0;
	size_t points = 0;
	double coverage = 0.0;
	double p99 = 0.0; // of |distance| to the true surface, side-wall points within 1 mm of it
};

/* RMS distance of the side-wall points to the true surface, and the fraction of the visible side
 * surface (cells of 1 deg x 1 mm seen lit by the camera in some view, of an albedo luminance over
 * minGrey) that has a point within 1 mm. */
inline Accuracy measure(
    const cloud::PointCloud &c, const sim::VirtualRig &rig, float minGrey = 0.15f)
{
	const sim::RelicSurface &relic = rig.relic();
	const int nt = 360, nz = static_cast<int>(relic.zMax());
	auto cell = [&](const Eigen::Vector3f &p) {
		double th = std::atan2(p.y(), p.x()) * 180.0 / M_PI;
		if (th < 0)
			th += 360.0;
		const int a = std::min(nt - 1, static_cast<int>(th)),
			  b = std::clamp(static_cast<int>(p.z()), 0, nz - 1);
		return static_cast<size_t>(b) * nt + a;
	};
	std::vector<char> visible(static_cast<size_t>(nt) * nz, 0), covered(visible.size(), 0);
	const sim::SceneConfig &s = rig.scene();
	for (int k = 0; k < s.views; ++k) {
		const sim::ViewGeometry v = rig.computeView(2.0 * M_PI * k / s.views);
		for (size_t i = 0; i < v.point.size(); ++i)
			if (v.hit[i] == sim::HitKind::RelicSide && v.direct[i] > 0.05f
			    && v.grey[i] > minGrey)
				visible[cell(v.point[i])] = 1;
	}
	Accuracy a;
	double ss = 0.0;
	std::vector<double> dists;
	for (const auto &p : c.points) {
		if (p.z() < 1.0 || p.z() > relic.zMax() - 1.0)
			continue; /* the foot and the lid's rim */
		const double d = relic.sideDistance(p.cast<double>());
		if (std::fabs(d) > 1.0)
			continue; /* not on the side wall (the lid) */
		ss += d * d;
		dists.push_back(std::fabs(d));
		++a.points;
		covered[cell(p)] = 1;
	}
	a.rms = std::sqrt(ss / std::max<size_t>(a.points, 1));
	if (!dists.empty()) {
		const size_t k = dists.size() * 99 / 100;
		std::nth_element(dists.begin(), dists.begin() + static_cast<long>(k), dists.end());
		a.p99 = dists[k];
	}
	size_t vis = 0, cov = 0;
	for (size_t i = 0; i < visible.size(); ++i) {
		const int z = static_cast<int>(i / nt);
		if (!visible[i] || z < 2 || z > nz - 3)
			continue;
		++vis;
		cov += covered[i];
	}
	a.coverage = vis ? double(cov) / vis : 0.0;
	return a;
}

/* An amphora the capture code was not tuned on (the tests above scan the built-in jar): a
 * narrow foot, a wide belly at 40 mm, a shoulder and a neck, plain (no relief), on the small rig.
 */
inline const char *kAmphora
    = "[relic]\nprofile = [[0, 14], [6, 20], [22, 36], [40, 44], [62, 38], [78, 24], [88, 16], "
      "[100, 17]]\n";

struct CaptureCase {
	Accuracy accuracy;
	nlohmann::json exposure;
	double captureMs = 0.0, totalMs = 0.0;
	int framesGrabbed = 0; // per view
};

/* Scans the amphora with extra [relic] lines, with the rig's true calibration. */
enum class Exposure { Nominal, CamerasAuto, Metered };

inline CaptureCase scanAmphora(
    const std::string &relicLines, int views, Exposure exposure, sl::HdrMode hdr, const char *id)
{
	const bool meter = exposure == Exposure::Metered;
	CaptureCase out;
	test::TempDir tmp;
	const auto scenePath = tmp.path() / "amphora.toml";
	std::ofstream(scenePath) << kAmphora << relicLines
				 << "[rig]\npreset = \"small\"\n[scan]\nviews = " << views << "\n";
	const sim::SceneResult sr = sim::loadScene(scenePath);
	EXPECT_TRUE(sr.status.ok()) << sr.status.message();
	const sim::VirtualRig rig(sr.scene);
	const auto calibPath = tmp.path() / "true.yml";
	EXPECT_TRUE(sl::writeCalibration(calibPath, rig.trueCalibration()).ok());
	station::SimScanOptions o;
	o.scene = scenePath;
	o.calibration = calibPath;
	o.outDir = tmp.path() / "scans";
	o.scanId = id;
	o.unfold = false;
	o.meterExposure = meter;
	o.hdr = hdr;
	/* Main before exposure per relic: the rig's nominal exposure, fixed. */
	o.cameraExposureUs = exposure == Exposure::Nominal ? sr.scene.rig.nominalExposureUs : 0.0;
	const auto r = station::runSimScan(o);
	EXPECT_TRUE(r.status.ok()) << r.status.message();
	if (!r.status.ok())
		return out;
	const auto cloud = cloud::readCloud(r.scanDir / "cloud.ply");
	EXPECT_TRUE(cloud.status.ok());
	out.accuracy
	    = measure(cloud.cloud, rig, 0.0f); // visible: lit by the projector, whatever the albedo
	out.exposure = r.manifest["capture"].value("exposure", nlohmann::json());
	out.captureMs = r.manifest["timings_ms"]["capture"].get<double>();
	out.framesGrabbed = r.manifest["capture"]["frames_grabbed_per_view"].get<int>();
	out.totalMs = r.manifest["timings_ms"]["total"].get<double>();
	std::printf("%s timings: %s\n", id, r.manifest["timings_ms"].dump().c_str());
	std::printf("%s (%s, hdr %s): %zu side points, rms %.4f mm, p99 %.3f mm, coverage %.2f %%, "
		    "capture %.0f ms, "
		    "total %.0f ms, exposure %s\n",
	    id,
	    meter				? "metered"
		: exposure == Exposure::Nominal ? "nominal exposure"
						: "camera's auto exposure",
	    sl::hdrModeName(hdr), out.accuracy.points, out.accuracy.rms, out.accuracy.p99,
	    100 * out.accuracy.coverage, out.captureMs, out.totalMs, out.exposure.dump().c_str());
	return out;
}

} // namespace relicscan::test
