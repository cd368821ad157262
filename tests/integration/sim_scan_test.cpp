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
#include "capture_scan.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::test;

namespace {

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

TEST(SimCapture, DarkAmphoraKeepsItsSurfaceWithExposurePerRelic)
{
	/* 8 views here; the 24 are CaptureLong.DarkAmphora24Views (ctest -L long). */
	const CaptureCase old = scanAmphora("albedo_scale = 0.16\n", kViews, Exposure::Nominal, sl::HdrMode::Off, "dark-nominal");
	const CaptureCase now = scanAmphora("albedo_scale = 0.16\n", kViews, Exposure::Metered, sl::HdrMode::Auto, "dark");
	EXPECT_GE(now.accuracy.coverage, 0.97);
	EXPECT_LE(now.accuracy.rms, 0.05);
	EXPECT_LT(old.accuracy.coverage, 0.97); // on the camera's own exposure (controls not applied)
	EXPECT_TRUE(now.exposure["locked"].get<bool>());
}

TEST(SimCapture, AlbedoFivePercent)
{
	const CaptureCase old = scanAmphora("uniform_albedo = [0.05, 0.05, 0.05]\n", kViews, Exposure::Nominal, sl::HdrMode::Off, "black-nominal");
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
