/* The whole scan on the virtual rig (small rig, few views), against the synthetic relic's truth. */
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/sim/relic_surface.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibration.h"
#include "scan_job.h"
#include "test_data.h"

using namespace relicscan;

namespace {

constexpr int kViews = 8;

sim::SceneConfig testScene()
{
	sim::SceneConfig s = sim::defaultScene();
	s.rig = sim::smallRig();
	s.views = kViews;
	return s;
}

std::filesystem::path writeSceneFile(const std::filesystem::path &dir)
{
	const auto p = dir / "scene.toml";
	std::ofstream(p) << "[rig]\npreset = \"small\"\n[scan]\nviews = " << kViews << "\n";
	return p;
}

struct Accuracy {
	double rms = 0.0;
	size_t points = 0;
	double coverage = 0.0;
	double p99 = 0.0; // of |distance| to the true surface, side-wall points within 1 mm of it
};

/* RMS distance of the side-wall points to the true surface, and the fraction of the visible side
 * surface (cells of 1 deg x 1 mm seen lit by the camera in some view, of an albedo luminance over
 * minGrey) that has a point within 1 mm. */
Accuracy measure(const cloud::PointCloud &c, const sim::VirtualRig &rig, float minGrey = 0.15f)
{
	const sim::RelicSurface &relic = rig.relic();
	const int nt = 360, nz = static_cast<int>(relic.zMax());
	auto cell = [&](const Eigen::Vector3f &p) {
		double th = std::atan2(p.y(), p.x()) * 180.0 / M_PI;
		if (th < 0)
			th += 360.0;
		const int a = std::min(nt - 1, static_cast<int>(th)), b = std::clamp(static_cast<int>(p.z()), 0, nz - 1);
		return static_cast<size_t>(b) * nt + a;
	};
	std::vector<char> visible(static_cast<size_t>(nt) * nz, 0), covered(visible.size(), 0);
	const sim::SceneConfig &s = rig.scene();
	for (int k = 0; k < s.views; ++k) {
		const sim::ViewGeometry v = rig.computeView(2.0 * M_PI * k / s.views);
		for (size_t i = 0; i < v.point.size(); ++i)
			if (v.hit[i] == sim::HitKind::RelicSide && v.direct[i] > 0.05f && v.grey[i] > minGrey)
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

/* developed.ply as the unfolding writes it: float x y z gamma relief, uint index, uchar rgb. */
struct Developed {
	std::vector<float> d;      // z: D, the distance to the patch
	std::vector<float> relief; // to the smooth surface
	std::vector<uint32_t> index;
};

Developed readDeveloped(const std::filesystem::path &path)
{
	Developed out;
	std::ifstream f(path, std::ios::binary);
	std::string line, props;
	size_t n = 0;
	while (std::getline(f, line) && line != "end_header") {
		if (line.rfind("element vertex ", 0) == 0)
			n = std::stoul(line.substr(15));
		else if (line.rfind("property ", 0) == 0)
			props += line.substr(9) + ";";
	}
	if (props != "float x;float y;float z;float gamma;float relief;uint index;uchar red;uchar green;uchar blue;")
		return out;
	std::vector<char> buf(27);
	for (size_t i = 0; i < n && f.read(buf.data(), 27); ++i) {
		float z, relief;
		uint32_t idx;
		std::memcpy(&z, buf.data() + 8, 4);
		std::memcpy(&relief, buf.data() + 16, 4);
		std::memcpy(&idx, buf.data() + 20, 4);
		out.d.push_back(z);
		out.relief.push_back(relief);
		out.index.push_back(idx);
	}
	return out;
}

} // namespace

TEST(SimScan, ReconstructsTheJarWithTheRigsTrueCalibration)
{
	test::TempDir tmp;
	const sim::VirtualRig rig(testScene());
	const auto calibPath = tmp.path() / "true.yml";
	ASSERT_TRUE(sl::writeCalibration(calibPath, rig.trueCalibration()).ok());
	station::SimScanOptions o;
	o.scene = writeSceneFile(tmp.path());
	o.calibration = calibPath;
	o.outDir = tmp.path() / "scans";
	o.scanId = "truth";
	o.unfold = false;
	const auto r = station::runSimScan(o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const auto cloud = cloud::readCloud(r.scanDir / "cloud.ply");
	ASSERT_TRUE(cloud.status.ok());
	const Accuracy a = measure(cloud.cloud, rig);
	std::printf("true calibration: %zu side points, rms %.4f mm, coverage %.2f %%\n", a.points, a.rms, 100 * a.coverage);
	EXPECT_LE(a.rms, 0.1);
	EXPECT_GE(a.coverage, 0.95);
}

TEST(SimScan, OneButtonScanCalibratesReconstructsAndUnfolds)
{
	test::TempDir tmp;
	const sim::VirtualRig rig(testScene());
	station::SimScanOptions o;
	o.scene = writeSceneFile(tmp.path());
	o.outDir = tmp.path() / "scans";
	o.scanId = "jar";
	const auto r = station::runSimScan(o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	for (const char *f : {"cloud.ply", "manifest.json", "calibration.yml", "unfolded.png", "relief.png",
			      "developed.ply", "metadata.json"})
		EXPECT_TRUE(std::filesystem::exists(r.scanDir / f)) << f;
	EXPECT_EQ(r.manifest["views"].size(), static_cast<size_t>(kViews));
	/* Captured through the drivers' interfaces (the "sim" devices), the next view's capture
	 * overlapping this one's reconstruction, never more than two views' frames in memory. */
	EXPECT_EQ(r.manifest["devices"]["camera"], "sim camera (virtual rig)");
	EXPECT_EQ(r.manifest["devices"]["turntable"], "sim turntable (virtual rig)");
	EXPECT_EQ(r.manifest["devices"]["projector"], "sim projector (virtual rig)");
	EXPECT_TRUE(r.manifest["capture"]["overlap"].get<bool>());
	EXPECT_LE(r.manifest["capture"]["views_in_memory_at_most"].get<int>(), 2);
	for (const char *k : {"calibration", "capture", "decode", "triangulate", "views", "capture_overlapping_reconstruction",
			      "merge", "unfold", "total"})
		EXPECT_TRUE(r.manifest["timings_ms"].contains(k)) << k;
	std::printf("timings (ms): %s\n", r.manifest["timings_ms"].dump().c_str());
	const auto cloud = cloud::readCloud(r.scanDir / "cloud.ply");
	ASSERT_TRUE(cloud.status.ok());
	EXPECT_TRUE(cloud.cloud.hasColors());
	const Accuracy a = measure(cloud.cloud, rig);
	std::printf("estimated calibration: %zu side points, rms %.4f mm, coverage %.2f %%\n", a.points, a.rms,
		    100 * a.coverage);
	EXPECT_LE(a.rms, 0.1); // the figure, as with the true calibration (reached: 0.026 mm)
	EXPECT_GE(a.coverage, 0.95);
	/* developed.ply's index refers to cloud.ply. */
	const Developed dev = readDeveloped(r.scanDir / "developed.ply");
	ASSERT_GT(dev.index.size(), cloud.cloud.size() / 2);
	/* The unfolded relief (developed z = D, the distance to the patch surface) correlates with
	 * the true relief at the points it came from. */
	double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
	size_t n = 0;
	for (size_t i = 0; i < dev.index.size(); ++i) {
		ASSERT_LT(dev.index[i], cloud.cloud.size());
		const Eigen::Vector3f &p = cloud.cloud.points[dev.index[i]];
		if (p.z() < 2.0 || p.z() > rig.relic().zMax() - 2.0)
			continue;
		const double truth = rig.relic().relief(std::atan2(p.y(), p.x()), p.z());
		const double d = dev.d[i];
		sx += truth;
		sy += d;
		sxx += truth * truth;
		syy += d * d;
		sxy += truth * d;
		++n;
	}
	const double cov = sxy / n - sx / n * sy / n;
	const double corr = cov / std::sqrt((sxx / n - sx / n * sx / n) * (syy / n - sy / n * sy / n));
	std::printf("unfolded relief vs true relief: correlation %.3f over %zu points\n", corr, n);
	EXPECT_GT(corr, 0.5);
}

namespace {

/* An amphora the capture code was not tuned on (the tests above scan the built-in jar): a
 * narrow foot, a wide belly at 40 mm, a shoulder and a neck, plain (no relief), on the small rig. */
const char *kAmphora = "[relic]\nprofile = [[0, 14], [6, 20], [22, 36], [40, 44], [62, 38], [78, 24], [88, 16], "
		       "[100, 17]]\n";

struct CaptureCase {
	Accuracy accuracy;
	nlohmann::json exposure;
	double captureMs = 0.0, totalMs = 0.0;
	int framesGrabbed = 0; // per view
};

/* Scans the amphora with extra [relic] lines, with the rig's true calibration. */
enum class Exposure { Nominal, CamerasAuto, Metered };

CaptureCase scanAmphora(const std::string &relicLines, int views, Exposure exposure, sl::HdrMode hdr, const char *id)
{
	const bool meter = exposure == Exposure::Metered;
	CaptureCase out;
	test::TempDir tmp;
	const auto scenePath = tmp.path() / "amphora.toml";
	std::ofstream(scenePath) << kAmphora << relicLines << "[rig]\npreset = \"small\"\n[scan]\nviews = " << views
				 << "\n";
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
	out.accuracy = measure(cloud.cloud, rig, 0.0f); // visible: lit by the projector, whatever the albedo
	out.exposure = r.manifest["capture"].value("exposure", nlohmann::json());
	out.captureMs = r.manifest["timings_ms"]["capture"].get<double>();
	out.framesGrabbed = r.manifest["capture"]["frames_grabbed_per_view"].get<int>();
	out.totalMs = r.manifest["timings_ms"]["total"].get<double>();
	std::printf("%s timings: %s\n", id, r.manifest["timings_ms"].dump().c_str());
	std::printf("%s (%s, hdr %s): %zu side points, rms %.4f mm, p99 %.3f mm, coverage %.2f %%, capture %.0f ms, "
		    "total %.0f ms, exposure %s\n",
		    id, meter ? "metered" : exposure == Exposure::Nominal ? "nominal exposure" : "camera's auto exposure",
		    sl::hdrModeName(hdr), out.accuracy.points,
		    out.accuracy.rms, out.accuracy.p99, 100 * out.accuracy.coverage, out.captureMs, out.totalMs,
		    out.exposure.dump().c_str());
	return out;
}

} // namespace

TEST(SimCapture, DarkAmphoraKeepsItsSurfaceWithExposurePerRelic)
{
	const CaptureCase old = scanAmphora("albedo_scale = 0.16\n", kViews, Exposure::Nominal, sl::HdrMode::Off, "dark-auto");
	const CaptureCase now = scanAmphora("albedo_scale = 0.16\n", kViews, Exposure::Metered, sl::HdrMode::Auto, "dark");
	EXPECT_GE(now.accuracy.coverage, 0.97);
	EXPECT_LE(now.accuracy.rms, 0.05);
	EXPECT_LT(old.accuracy.coverage, 0.97); // on the camera's own exposure (controls not applied)
	EXPECT_TRUE(now.exposure["locked"].get<bool>());
}

TEST(SimCapture, AlbedoFivePercent)
{
	const CaptureCase old = scanAmphora("uniform_albedo = [0.05, 0.05, 0.05]\n", kViews, Exposure::Nominal, sl::HdrMode::Off, "black-auto");
	const CaptureCase now = scanAmphora("uniform_albedo = [0.05, 0.05, 0.05]\n", kViews, Exposure::Metered, sl::HdrMode::Auto, "black");
	EXPECT_GE(now.accuracy.coverage, 0.95);
	EXPECT_LT(old.accuracy.coverage, 0.95);
}

/* Glazed black ware: a dark body under a glossy glaze. The highlights put the metered exposure low
 * (their 1 % in the mask), which leaves the body too dark to decode without HDR; the second
 * exposure lifts it. */
TEST(SimCapture, GlossyBlackWareNeedsHdr)
{
	const std::string glaze = "albedo_scale = 0.16\nspecular = 0.3\ngloss = 60\n";
	const CaptureCase old = scanAmphora(glaze, kViews, Exposure::Nominal, sl::HdrMode::Off, "glazed-nominal");
	const CaptureCase metered = scanAmphora(glaze, kViews, Exposure::Metered, sl::HdrMode::Off, "glazed-metered");
	const CaptureCase now = scanAmphora(glaze, kViews, Exposure::Metered, sl::HdrMode::Auto, "glazed");
	EXPECT_GE(now.accuracy.coverage, 0.95);
	EXPECT_LE(now.accuracy.rms, 0.06);
	EXPECT_LE(now.accuracy.p99, 0.2); // no highlight outliers
	EXPECT_LT(old.accuracy.coverage, 0.95);
	EXPECT_LT(metered.accuracy.coverage, 0.95);
	ASSERT_EQ(now.exposure["brackets"].size(), 2u);
	EXPECT_GT(now.exposure["saturated_fraction"].get<double>(), 0.003); // why: the highlights ...
	EXPECT_GT(now.exposure["dark_fraction"].get<double>(), 0.03);        // ... and the body
	/* A second exposure costs the white, black and 4 phase frames (32 frames a view, not 52). */
	EXPECT_EQ(now.framesGrabbed, metered.framesGrabbed + 6);
	EXPECT_LE(now.framesGrabbed, 1.5 * metered.framesGrabbed);
}

/* A light glazed jar, a narrow bright lobe: no highlight outliers. */
TEST(SimCapture, GlazedLightWareHasNoHighlightOutliers)
{
	const std::string glaze = "specular = 0.5\ngloss = 200\n";
	const CaptureCase now = scanAmphora(glaze, kViews, Exposure::Metered, sl::HdrMode::Auto, "glazed-light");
	EXPECT_GE(now.accuracy.coverage, 0.95);
	EXPECT_LE(now.accuracy.rms, 0.06);
	EXPECT_LE(now.accuracy.p99, 0.2);
	EXPECT_FALSE(now.exposure["read_back"]["auto_exposure"].get<bool>());
	/* The controls not applied: the camera's own auto exposure moves between the patterns. */
	const CaptureCase ae = scanAmphora(glaze, kViews, Exposure::CamerasAuto, sl::HdrMode::Off, "glazed-light-ae");
	EXPECT_GT(ae.accuracy.p99, 0.2);
}

TEST(SimCapture, LightAmphora)
{
	const CaptureCase now = scanAmphora("", kViews, Exposure::Metered, sl::HdrMode::Auto, "light");
	EXPECT_GE(now.accuracy.coverage, 0.97);
	EXPECT_LE(now.accuracy.rms, 0.05);
}
