/* The station daemon scans a sherd on the virtual rig (issue 19 item 6): a real `relicscan daemon`
 * with the rig's calibration, the scene's jar rim sherd standing in its holder, 24 views; against
 * the scene's exact geometry. */
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/sim/scene.h"
#include "relicscan/sim/sherd_surface.h"
#include "relicscan/sim/virtual_rig.h"
#include "sherd_truth.h"
#include "test_data.h"
/* Last: httplib.h brings <resolv.h>, whose _res macro breaks Eigen's headers after it. */
#include "daemon_harness.h"

namespace relicscan::test
{
namespace
{

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace std::chrono_literals;

/* The share of a decoded PNG's pixels that are drawn (opaque and not black). */
double drawnShare(const DecodedPng &p)
{
	size_t drawn = 0;
	for (size_t i = 0; i < p.rgba.size(); i += 4)
		drawn += p.rgba[i + 3] > 0 && (p.rgba[i] | p.rgba[i + 1] | p.rgba[i + 2]) != 0;
	return p.rgba.empty() ? 0.0 : double(drawn) / double(p.rgba.size() / 4);
}

TEST(DaemonSherdScan, TwentyFourViewsOfASherdInItsHolder)
{
	TempDir tmp;
	const int views = 24;
	DaemonOptions o;
	o.stateDir = tmp.path() / "state";
	o.views = views;
	o.scene = jarRimSherdToml();
	std::unique_ptr<Daemon> d = startCalibratedDaemon(o);
	ASSERT_TRUE(d);
	auto c = d->client();
	const auto t0 = std::chrono::steady_clock::now();
	auto r = c->Post("/api/v1/scans", json {{"views", views}}.dump(), "application/json");
	ASSERT_TRUE(r);
	ASSERT_EQ(r->status, 202) << r->body;
	const std::string id = json::parse(r->body).value("id", "");
	ASSERT_TRUE(d->waitStatus([](const json &s) { return s["job"].is_null(); }, 900s))
	    << d->log();
	ASSERT_EQ(d->status()["state"], "done") << d->status().dump() << d->log();
	const double seconds
	    = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

	/* The truth: the scene the daemon was given. */
	std::ofstream(tmp.path() / "truth.toml") << o.scene << "[rig]\npreset = \"small\"\n";
	const sim::SceneResult sr = sim::loadScene(tmp.path() / "truth.toml");
	ASSERT_TRUE(sr.status.ok()) << sr.status.message();
	const sim::VirtualRig rig(sr.scene);
	const sim::SherdSurface &s = *rig.sherd();

	/* Both faces reconstructed (with the calibration the daemon made of the rig). */
	const cloud::ReadCloudResult cr = cloud::readCloud(o.stateDir / "scans" / id / "cloud.ply");
	ASSERT_TRUE(cr.status.ok()) << cr.status.message();
	const SherdFigures f = measureSherd(cr.cloud, s, 0.3);

	/* The manifest: unfolded about the sherd's own axis, its record at a glance. */
	auto mr = c->Get(("/api/v1/scans/" + id).c_str());
	ASSERT_TRUE(mr);
	ASSERT_EQ(mr->status, 200);
	const json manifest = json::parse(mr->body);
	ASSERT_TRUE(manifest.contains("unfold")) << mr->body;
	const json &u = manifest["unfold"];
	EXPECT_EQ(u.value("axis", ""), "auto") << u.dump();
	ASSERT_TRUE(u.contains("sherd")) << u.dump();
	const json &sh = u["sherd"];
	const Eigen::Vector3d p(
	    sh["axis"]["origin"][0], sh["axis"]["origin"][1], sh["axis"]["origin"][2]),
	    dir(sh["axis"]["direction"][0], sh["axis"]["direction"][1], sh["axis"]["direction"][2]);
	const AxisError e = axisError(p, dir, s);
	const double sdDeg = sh["axis"].value("sd_deg", 0.0), sdMm = sh["axis"].value("sd_mm", 0.0);
	std::printf(
	    "daemon, %d views, %.0f s: %zu points, %zu on the sherd (rms %.3f, p99 %.3f mm), %zu "
	    "near "
	    "the holder; within 0.3 mm of a point: %.1f %% of the outer face, %.1f %% of the "
	    "inner; "
	    "axis %.3f deg, %.3f mm off (sd %.3f deg, %.3f mm; %.1f deg and %.1f mm off the "
	    "turntable's); rim %.2f +- %.2f mm (truth %.0f), EVE %.3f, arc %.1f deg (truth %.0f), "
	    "faces %s, wall %s\n",
	    views, seconds, f.points, f.onSherd, f.rmsMm, f.p99Mm, f.nearHolder,
	    100 * f.outerCoverage, 100 * f.innerCoverage, e.deg, e.mm, sdDeg, sdMm,
	    sh.value("axis_off_turntable_deg", 0.0), sh.value("axis_off_turntable_mm", 0.0),
	    sh.value("rim_diameter_mm", 0.0), sh.value("rim_diameter_sd_mm", 0.0),
	    kJarRimSherdRimDiameterMm, sh.value("rim_eve", 0.0), sh.value("arc_deg", 0.0),
	    kJarRimSherdArcDeg, sh.value("faces", json()).dump().c_str(),
	    sh.value("thickness_mm", json()).dump().c_str());
	EXPECT_GT(f.outerCoverage, 0.97);
	EXPECT_GT(f.innerCoverage, 0.97);
	EXPECT_LT(f.rmsMm, 0.08);
	EXPECT_GT(double(f.onSherd), 0.99 * double(f.points));
	EXPECT_GT(sdDeg, 0.0);
	EXPECT_LE(e.deg, 2.0 * sdDeg);
	EXPECT_LE(e.mm, 2.0 * sdMm);
	EXPECT_LT(e.deg, 1.0);
	EXPECT_LT(e.mm, 1.0);
	EXPECT_TRUE(sh.value("fragment", false));
	EXPECT_NEAR(sh.value("rim_diameter_mm", 0.0), kJarRimSherdRimDiameterMm,
	    0.01 * kJarRimSherdRimDiameterMm);
	EXPECT_GT(sh.value("rim_diameter_sd_mm", 0.0), 0.0);
	EXPECT_NEAR(sh.value("rim_eve", 0.0), kJarRimSherdArcDeg / 360.0, 0.01);
	EXPECT_NEAR(sh.value("arc_deg", 0.0), kJarRimSherdArcDeg, 2.0);
	EXPECT_NEAR(sh["thickness_mm"].value("median", 0.0), 6.0, 0.25);
	EXPECT_GT(sh["faces"].value("interior", 0), 0.8 * double(f.byFace[1]));

	/* The daemon stores the sherd's outputs, each a file of the scan (listed with its sha256).
	 */
	for (const char *name : {"cloud.ply", "unfolded.png", "relief.png", "interior_unfolded.png",
		 "interior_relief.png", "interior_relief16.png", "interior_developed.ply",
		 "thickness.png", "profile.svg", "profile.png", "metadata.json"}) {
		EXPECT_TRUE(manifest["files"].contains(name)) << name;
		auto fr = c->Get(("/api/v1/scans/" + id + "/files/" + name).c_str());
		ASSERT_TRUE(fr) << name;
		EXPECT_EQ(fr->status, 200) << name;
		if (std::string(name).find(".png") != std::string::npos) {
			const DecodedPng png = decodePng(fr->body);
			ASSERT_TRUE(png.ok) << name;
			EXPECT_GT(drawnShare(png), 0.05) << name;
		}
	}
	const json meta
	    = json::parse(c->Get(("/api/v1/scans/" + id + "/files/metadata.json").c_str())->body);
	EXPECT_TRUE(meta["sherd"].value("fragment", false));
	EXPECT_EQ(meta.value("orientation", ""), "rim");

	/* The list (GET /scans) shows the scan ... */
	auto list = c->Get("/api/v1/scans");
	ASSERT_TRUE(list);
	const json scans = json::parse(list->body)["scans"];
	ASSERT_EQ(scans.size(), 1u);
	EXPECT_EQ(scans[0]["id"], id);
	/* ... with the sherd's rim diameter +- sd, EVE and arc. */
	ASSERT_TRUE(scans[0].contains("sherd")) << scans[0].dump();
	const json &ls = scans[0]["sherd"];
	EXPECT_EQ(ls.value("rim_diameter_mm", 0.0), sh.value("rim_diameter_mm", -1.0));
	EXPECT_EQ(ls.value("rim_diameter_sd_mm", 0.0), sh.value("rim_diameter_sd_mm", -1.0));
	EXPECT_EQ(ls.value("rim_eve", 0.0), sh.value("rim_eve", -1.0));
	EXPECT_EQ(ls.value("arc_deg", 0.0), sh.value("arc_deg", -1.0));

	/* The API's previews of its faces: the exterior's and the interior's developments, each of
	 * its own width (the arc at the faces' radii: the interior narrower). */
	auto ext = c->Get(
	    ("/api/v1/scans/" + id + "/preview?image=unfolded&width=512&face=exterior").c_str());
	auto in = c->Get(
	    ("/api/v1/scans/" + id + "/preview?image=unfolded&width=512&face=interior").c_str());
	ASSERT_TRUE(ext && in);
	EXPECT_EQ(ext->status, 200) << ext->body;
	EXPECT_EQ(in->status, 200) << in->body;
	if (ext->status == 200 && in->status == 200) {
		const double we = std::stod(ext->get_header_value("X-Image-Width-Mm")),
			     wi = std::stod(in->get_header_value("X-Image-Width-Mm"));
		/* The widest row of each: the arc at the face's largest radius over the sherd's
		 * heights (the shoulder's, at z = 55). */
		double rOut = 0.0, rIn = 0.0;
		for (double z = s.z0(); z <= s.z1(); z += 0.1) {
			rOut = std::max(rOut, s.outerRadius(z));
			rIn = std::max(rIn, s.innerRadius(z));
		}
		const double arc = 2.0 * s.halfArcRad();
		std::printf(
		    "previews: exterior %.1f mm wide (truth %.1f), interior %.1f mm (truth %.1f)\n",
		    we, arc * rOut, wi, arc * rIn);
		EXPECT_NEAR(we, arc * rOut, 0.03 * arc * rOut);
		EXPECT_NEAR(wi, arc * rIn, 0.03 * arc * rIn);
	}
}

} // namespace
} // namespace relicscan::test
