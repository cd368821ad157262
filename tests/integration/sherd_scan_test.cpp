/* The virtual rig scans a sherd (issue 19 item 6): the scan job reconstructs both faces, finds
 * that it is a sherd and unfolds it about its own axis, against the scene's exact geometry. */
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/sim/sherd_surface.h"
#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/calibration.h"
#include "relicscan/unfold/axis_estimation.h"
#include "relicscan/unfold/sherd_axis.h"
#include "scan_job.h"
#include "sherd_truth.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::test;

namespace
{

namespace fs = std::filesystem;

fs::path writeScene(const fs::path &dir, int views)
{
	const fs::path p = dir / "sherd.toml";
	std::ofstream(p) << jarRimSherdToml()
			 << "[rig]\npreset = \"small\"\n[scan]\nviews = " << views << "\n";
	return p;
}

} // namespace

/* The scene's sherd is the solid it says: samples of its outer and inner faces lie on it, and the
 * fragment's axis from those exact samples is the scene's axis (the truth the scans below are
 * measured against). */
TEST(SherdScan, TheScenesSherdIsItsStatedSolid)
{
	test::TempDir tmp;
	const sim::SceneResult sr = sim::loadScene(writeScene(tmp.path(), 12));
	ASSERT_TRUE(sr.status.ok()) << sr.status.message();
	const sim::VirtualRig rig(sr.scene);
	ASSERT_NE(rig.sherd(), nullptr);
	const sim::SherdSurface &s = *rig.sherd();
	std::vector<Eigen::Vector3f> pts;
	for (auto f : {sim::SherdSurface::Face::Outer, sim::SherdSurface::Face::Inner})
		for (const auto &p : s.sampleFace(f, 0.4))
			pts.push_back(p.cast<float>());
	double worst = 0.0;
	for (const auto &p : pts)
		worst = std::max(worst, s.distance(p.cast<double>()));
	EXPECT_LT(worst, 1e-3);
	/* Standing in its holder: its lowest point 12 mm up, its axis leant 10 deg back and rolled
	 * 5 deg (cos 10 cos 5 = 0.981). */
	double zMin = 1e9;
	for (auto f : {sim::SherdSurface::Face::Outer, sim::SherdSurface::Face::Inner,
		 sim::SherdSurface::Face::BreakLow, sim::SherdSurface::Face::BreakStart,
		 sim::SherdSurface::Face::BreakEnd})
		for (const auto &p : s.sampleFace(f, 0.5))
			zMin = std::min(zMin, p.z());
	EXPECT_NEAR(zMin, 12.0, 0.05);
	EXPECT_NEAR(
	    s.axisDirection().z(), std::cos(10 * M_PI / 180) * std::cos(5 * M_PI / 180), 1e-9);
	const unfold::SherdAxisResult a = unfold::estimateSherdAxis(pts, {});
	ASSERT_TRUE(a.status.ok()) << a.status.message();
	const AxisError e = axisError(a.point, a.direction, s);
	std::printf("the scene's sherd from %zu exact samples: axis %.3f deg, %.3f mm off (sd %.3f "
		    "deg, %.3f mm)\n",
	    pts.size(), e.deg, e.mm, a.sdDeg, a.sdMm);
	EXPECT_LT(e.deg, 0.1);
	EXPECT_LT(e.mm, 0.1);
	/* Its rays: a ray down the turntable's axis from above meets the sherd's outer or inner
	 * face or the holder, never nothing (the sherd stands over the plate's centre). */
	sim::SurfaceHit h;
	bool holder = false;
	EXPECT_TRUE(s.intersect({0, 0, 300}, {0, 0, -1}, 0, 1e9, h, holder));
}

/* The scan of the sherd (small rig, the rig's true calibration), measured: how much of the true
 * outer and inner faces its points cover, and what the scan job made of it. */
struct SherdScanCase {
	SherdFigures figures;
	nlohmann::json manifest, metadata;
	AxisError axis;
	double sdDeg = 0.0, sdMm = 0.0;
	fs::path dir;
};

void scanSherd(int views, const fs::path &tmp, SherdScanCase &out)
{
	const fs::path scene = writeScene(tmp, views);
	const sim::SceneResult sr = sim::loadScene(scene);
	ASSERT_TRUE(sr.status.ok()) << sr.status.message();
	const sim::VirtualRig rig(sr.scene);
	const sim::SherdSurface &s = *rig.sherd();
	const fs::path calib = tmp / "true.yml";
	ASSERT_TRUE(sl::writeCalibration(calib, rig.trueCalibration()).ok());
	station::SimScanOptions o;
	o.scene = scene;
	o.calibration = calib;
	o.outDir = tmp / "scans";
	o.scanId = "sherd";
	const station::SimScanResult r = station::runSimScan(o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	out.dir = tmp / "scans" / "sherd";
	const cloud::ReadCloudResult cr = cloud::readCloud(out.dir / "cloud.ply");
	ASSERT_TRUE(cr.status.ok()) << cr.status.message();
	out.figures = measureSherd(cr.cloud, s, 0.3);
	const SherdFigures &f = out.figures;
	out.manifest = nlohmann::json::parse(std::ifstream(out.dir / "manifest.json"));
	out.metadata = nlohmann::json::parse(std::ifstream(out.dir / "metadata.json"));
	const nlohmann::json &ax = out.metadata["axis"];
	ASSERT_TRUE(ax.contains("origin") && ax.contains("direction")) << ax.dump();
	const Eigen::Vector3d p(ax["origin"][0], ax["origin"][1], ax["origin"][2]),
	    d(ax["direction"][0], ax["direction"][1], ax["direction"][2]);
	out.axis = axisError(p, d, s);
	out.sdDeg = ax.value("sd_deg", 0.0);
	out.sdMm = ax.value("sd_mm", 0.0);
	std::printf(
	    "%d views: %zu points, %zu on the sherd (rms %.3f, p99 %.3f mm; nearest face: outer "
	    "%zu, inner %zu, "
	    "breaks %zu %zu %zu %zu), %zu near the holder; within 0.3 mm of a point: %.1f %% of "
	    "the outer face, "
	    "%.1f %% of the inner face; axis %.3f deg, %.3f mm off (sd %.3f deg, %.3f mm); %s\n",
	    views, f.points, f.onSherd, f.rmsMm, f.p99Mm, f.byFace[0], f.byFace[1], f.byFace[2],
	    f.byFace[3], f.byFace[4], f.byFace[5], f.nearHolder, 100 * f.outerCoverage,
	    100 * f.innerCoverage, out.axis.deg, out.axis.mm, out.sdDeg, out.sdMm,
	    out.manifest["unfold"].dump().c_str());
	if (const char *dump = std::getenv("RELICSCAN_TEST_DUMP"))
		fs::copy_file(out.dir / "cloud.ply",
		    fs::path(dump) / ("sherd_scan_" + std::to_string(views) + ".ply"),
		    fs::copy_options::overwrite_existing);
}

/* What every sherd scan must show: both faces reconstructed, the scan job's unfolding about the
 * sherd's own axis (within 2 of its sd), the sherd's outputs, its arc and its rim. */
void expectSherdScan(const SherdScanCase &c)
{
	const SherdFigures &f = c.figures;
	EXPECT_GT(f.outerCoverage, 0.97);
	EXPECT_GT(f.innerCoverage, 0.97);
	EXPECT_LT(f.rmsMm, 0.05);
	EXPECT_GT(double(f.onSherd), 0.99 * double(f.points))
	    << "points off the sherd (the holder, strays)";
	/* The scan job took it for a sherd and unfolded it about its own axis. */
	ASSERT_TRUE(c.manifest.contains("unfold")) << c.manifest.dump();
	EXPECT_EQ(c.manifest["unfold"]["axis"], "auto");
	EXPECT_EQ(c.metadata["axis"]["mode"], "auto");
	EXPECT_GT(c.sdDeg, 0.0);
	EXPECT_LE(c.axis.deg, 2.0 * c.sdDeg);
	EXPECT_LE(c.axis.mm, 2.0 * std::max(c.sdMm, 0.0));
	EXPECT_LT(c.axis.deg, 1.0);
	EXPECT_LT(c.axis.mm, 1.0);
	for (const char *file : {"unfolded.png", "relief.png", "interior_unfolded.png",
		 "interior_relief.png", "interior_relief16.png", "interior_developed.ply",
		 "thickness.png", "profile.svg", "profile.png", "metadata.json"})
		EXPECT_TRUE(fs::exists(c.dir / file)) << file;
	const nlohmann::json &sh = c.metadata["sherd"];
	EXPECT_TRUE(sh.value("fragment", false)) << sh.dump();
	EXPECT_NEAR(sh.value("arc_deg", 0.0), kJarRimSherdArcDeg, 2.0);
	ASSERT_TRUE(sh.contains("rim_diameter_mm")) << sh.dump();
	EXPECT_NEAR(sh["rim_diameter_mm"].get<double>(), kJarRimSherdRimDiameterMm,
	    0.01 * kJarRimSherdRimDiameterMm);
	EXPECT_NEAR(sh.value("rim_eve", 0.0), kJarRimSherdArcDeg / 360.0, 0.01);
	EXPECT_EQ(c.metadata.value("orientation", ""), "rim");
	/* The wall: 6 mm along the normal. */
	EXPECT_NEAR(c.metadata["thickness"].value("median_mm", 0.0), 6.0, 0.2);
	/* The faces apart: the interior's development has most of the inner face's points. */
	EXPECT_GT(c.metadata["faces"].value("interior", 0), 0.8 * double(f.byFace[1]));
	EXPECT_GT(c.metadata["faces"].value("exterior", 0), 0.8 * double(f.byFace[0]));
	/* The manifest's record at a glance. */
	const nlohmann::json &ms = c.manifest["unfold"]["sherd"];
	EXPECT_EQ(ms.value("rim_diameter_mm", 0.0), sh.value("rim_diameter_mm", -1.0));
	EXPECT_GT(ms.value("axis_off_turntable_deg", 0.0), 5.0);
}

TEST(SherdScan, TwelveViewsReconstructBothFacesAndUnfoldAboutTheSherdsAxis)
{
	test::TempDir tmp;
	SherdScanCase c;
	scanSherd(12, tmp.path(), c);
	if (HasFatalFailure())
		return;
	expectSherdScan(c);
}

/* A body sherd (no rim on it: its top edge is a break) of another profile, stood otherwise: leant
 * forward, turned and moved off the plate's centre, 8 views. Its axis within 2 of its sd, both
 * faces, no rim figures. */
TEST(SherdScan, ABodySherdLeantForwardOffCentre)
{
	test::TempDir tmp;
	const fs::path scene = tmp.path() / "body.toml";
	std::string prof = "[sherd]\nprofile = [";
	for (int z = 0; z <= 120; z += 3) {
		const double r = 70.0 + 20.0 * std::sin(z / 200.0 * M_PI)
		    - 12.0 * std::sin(z / 60.0 * M_PI) * 0.5;
		prof += (z ? ", [" : "[") + std::to_string(z) + ", " + std::to_string(r) + "]";
	}
	std::ofstream(scene) << prof
			     << "]\narc_deg = 60\nz_mm = [20, 80]\nthickness_mm = 8\nbreak_low_deg "
				"= -8\nbreak_high_deg = 12\ntilt_deg = -12\nroll_deg = "
				"-4\nyaw_deg = 30\noffset_mm = [10, -8]\nlift_mm = "
				"8\n[rig]\npreset = \"small\"\n[scan]\nviews = 8\n";
	const sim::SceneResult sr = sim::loadScene(scene);
	ASSERT_TRUE(sr.status.ok()) << sr.status.message();
	const sim::VirtualRig rig(sr.scene);
	const sim::SherdSurface &s = *rig.sherd();
	const fs::path calib = tmp.path() / "true.yml";
	ASSERT_TRUE(sl::writeCalibration(calib, rig.trueCalibration()).ok());
	station::SimScanOptions o;
	o.scene = scene;
	o.calibration = calib;
	o.outDir = tmp.path() / "scans";
	o.scanId = "body";
	const station::SimScanResult r = station::runSimScan(o);
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	const fs::path dir = tmp.path() / "scans" / "body";
	const cloud::ReadCloudResult cr = cloud::readCloud(dir / "cloud.ply");
	ASSERT_TRUE(cr.status.ok());
	const SherdFigures f = measureSherd(cr.cloud, s, 0.3);
	const nlohmann::json manifest = nlohmann::json::parse(std::ifstream(dir / "manifest.json"));
	const nlohmann::json meta = nlohmann::json::parse(std::ifstream(dir / "metadata.json"));
	const nlohmann::json &ax = meta["axis"];
	const Eigen::Vector3d o0(ax["origin"][0], ax["origin"][1], ax["origin"][2]),
	    d0(ax["direction"][0], ax["direction"][1], ax["direction"][2]);
	const AxisError e = axisError(o0, d0, s);
	std::printf("body sherd, 8 views: %zu points, %zu on the sherd (rms %.3f mm), %zu near the "
		    "holder; outer %.1f %%, "
		    "inner %.1f %% within 0.3 mm; axis %.3f deg, %.3f mm off (sd %.3f deg, %.3f "
		    "mm); sherd %s\n",
	    f.points, f.onSherd, f.rmsMm, f.nearHolder, 100 * f.outerCoverage,
	    100 * f.innerCoverage, e.deg, e.mm, ax.value("sd_deg", 0.0), ax.value("sd_mm", 0.0),
	    meta["sherd"].dump().c_str());
	EXPECT_GT(f.outerCoverage, 0.9);
	EXPECT_GT(f.innerCoverage, 0.9);
	EXPECT_LT(f.rmsMm, 0.05);
	EXPECT_EQ(manifest["unfold"]["axis"], "auto");
	EXPECT_LE(e.deg, 2.0 * ax.value("sd_deg", 0.0));
	EXPECT_LE(e.mm, 2.0 * ax.value("sd_mm", 0.0));
	EXPECT_TRUE(meta["sherd"].value("fragment", false));
	EXPECT_NEAR(meta["sherd"].value("arc_deg", 0.0), 60.0, 2.0);
	EXPECT_FALSE(meta["sherd"].contains("rim_diameter_mm")) << "no rim on a body sherd";
	EXPECT_NEAR(meta["thickness"].value("median_mm", 0.0), 8.0, 0.3);
}

/* The scene's [sherd] keys: what is refused, naming the key. */
TEST(SherdScan, TheSherdKeysAreChecked)
{
	test::TempDir tmp;
	auto load = [&](const std::string &lines) {
		const fs::path p = tmp.path() / "s.toml";
		std::ofstream(p) << "[sherd]\nprofile = [[0, 40], [50, 50], [100, 45]]\n" << lines;
		return sim::loadScene(p);
	};
	EXPECT_TRUE(load("").status.ok());
	EXPECT_TRUE(load("").scene.sherd.enabled);
	EXPECT_FALSE(sim::defaultScene().sherd.enabled);
	for (const auto &[lines, says] : {std::pair {"colour = 1\n", "unknown key 'sherd.colour'"},
		 std::pair {"arc_deg = 400\n", "sherd.arc_deg"},
		 std::pair {"z_mm = [50, 120]\n", "sherd.z_mm"},
		 std::pair {"z_mm = [50]\n", "sherd.z_mm"},
		 std::pair {"thickness_mm = 45\n", "sherd.thickness_mm"},
		 std::pair {"tilt_deg = 90\n", "sherd.tilt_deg"},
		 std::pair {"lift_mm = -1\n", "sherd.lift_mm"},
		 std::pair {"holder_size_mm = [0, 5]\n", "sherd.holder_size_mm"},
		 std::pair {"inner_albedo = [1, 2, 0]\n", "sherd.inner_albedo"}}) {
		const sim::SceneResult r = load(lines);
		EXPECT_FALSE(r.status.ok()) << lines;
		EXPECT_NE(r.status.message().find(says), std::string::npos) << r.status.message();
	}
	/* A wall thicker than the profile's bend folds the inner face. */
	const fs::path p = tmp.path() / "fold.toml";
	std::ofstream(p) << "[sherd]\nprofile = [[0, 40], [10, 60], [20, 40]]\nthickness_mm = 20\n";
	const sim::SceneResult fold = sim::loadScene(p);
	EXPECT_FALSE(fold.status.ok());
	EXPECT_NE(fold.status.message().find("folds"), std::string::npos) << fold.status.message();
}
