/* A sherd's stored scan over the HTTP API (the Station and HttpApi in this process, on its store
 * alone: no devices): preview and unfold take face=exterior|interior; the interior's image is
 * the interior's development, refused for a whole vessel's scan. */
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <thread>

#include "http_api.h"
#include "relicscan/cloud/cloud_io.h"
#include "relicscan/cloud/synthetic_sherd.h"
#include "scan_store.h"
#include "station.h"
#include "station_config.h"
#include "test_data.h"
/* Last: httplib.h brings <resolv.h>, whose _res macro breaks Eigen's headers after it. */
#include "daemon_harness.h"

namespace relicscan::test
{
namespace
{

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr double kRadius = 60.0, kThickness = 6.0, kArcDeg = 80.0, kZ0 = 10.0, kZ1 = 60.0;

/* A stored scan of cloud, as the scan job stores one (cloud.ply in the turntable frame). */
std::string storeScan(station::ScanStore &store, const cloud::PointCloud &cloud)
{
	const std::string id = store.newScanId();
	std::unique_ptr<station::StagedScan> staged;
	EXPECT_TRUE(store.beginScan(id, staged).ok());
	EXPECT_TRUE(cloud::writePly(staged->file("cloud.ply"), cloud).ok());
	EXPECT_TRUE(
	    staged->commit(
		      {{"id", id}, {"status", "complete"}, {"started", "2026-12-24T05:00:00Z"}})
		.ok());
	return id;
}

/* A sherd of a cylinder of radius 60 mm (80 deg of arc, 50 mm high, 6 mm thick) about the
 * turntable's axis, with raised bands on its exterior only (the interior is smooth). */
cloud::SyntheticSherd sherd()
{
	cloud::SherdSpec spec;
	spec.radius = [](double) { return kRadius; };
	spec.z0Mm = kZ0;
	spec.z1Mm = kZ1;
	spec.arcDeg = kArcDeg;
	spec.thetaMidDeg = 30;
	spec.thicknessMm = kThickness;
	spec.relief = [](double, double z) { return std::fmod(z, 10.0) < 3.0 ? 0.8 : 0.0; };
	spec.points = 120000;
	spec.noiseMm = 0.02;
	spec.seed = 7;
	return cloud::makeSherd(spec);
}

/* A whole cylinder about Z: a whole vessel's scan. */
cloud::PointCloud wholeVessel()
{
	cloud::PointCloud c;
	for (int i = 0; i < 360; ++i)
		for (int k = 0; k <= 100; ++k) {
			const double t = i * M_PI / 180.0;
			c.points.push_back({float(kRadius * std::cos(t)),
			    float(kRadius * std::sin(t)), float(k * 0.5)});
		}
	return c;
}

class SherdApi : public ::testing::Test
{
    protected:
	void SetUp() override
	{
		std::ostringstream t;
		t << "[storage]\nstate_dir = \"" << (tmp_.path() / "state").string()
		  << "\"\nmin_free_mb = 0\n"
		  << "[http]\nbind = \"127.0.0.1\"\nport = " << freeLoopbackPort() << "\n";
		station::StationConfigResult r = station::parseStationConfig(t.str(), "test.toml");
		ASSERT_TRUE(r.status.ok()) << r.status.message();
		config_ = r.config;
		station_ = std::make_unique<station::Station>(config_);
		ASSERT_TRUE(station_->store().open(config_.storage.stateDir).ok());
		api_ = std::make_unique<station::HttpApi>(*station_, config_, token_);
		ASSERT_TRUE(api_->bind().ok());
		server_ = std::thread([this] { api_->serve(); });
	}
	void TearDown() override
	{
		if (api_)
			api_->stop();
		if (server_.joinable())
			server_.join();
	}
	std::unique_ptr<httplib::Client> client()
	{
		auto c = std::make_unique<httplib::Client>("127.0.0.1", api_->port());
		c->set_default_headers({{"Authorization", "Bearer " + token_}});
		c->set_read_timeout(120, 0);
		return c;
	}

	TempDir tmp_;
	std::string token_ = std::string(64, 'b');
	station::StationConfig config_;
	std::unique_ptr<station::Station> station_;
	std::unique_ptr<station::HttpApi> api_;
	std::thread server_;
};

/* The mean of the red channel over the drawn (opaque) pixels of each of the first rows (the
 * development's, above the colour bar): the bands' profile. */
std::vector<double> rowMeans(const DecodedPng &p, int rows)
{
	std::vector<double> out(std::min(rows, p.height), 0.0);
	for (int y = 0; y < int(out.size()); ++y) {
		double sum = 0;
		int n = 0;
		for (int x = 0; x < p.width; ++x) {
			const uint8_t *px = &p.rgba[(size_t(y) * p.width + x) * 4];
			if (px[3] > 0) {
				sum += px[0];
				n++;
			}
		}
		out[y] = n ? sum / n : 0.0;
	}
	return out;
}

double spread(const std::vector<double> &v)
{
	double m = 0;
	for (double x : v)
		m += x;
	m /= std::max<size_t>(v.size(), 1);
	double s = 0;
	for (double x : v)
		s += (x - m) * (x - m);
	return std::sqrt(s / std::max<size_t>(v.size(), 1));
}

TEST_F(SherdApi, PreviewAndUnfoldTakeTheFaceTheInteriorIsItsOwnDevelopment)
{
	const cloud::SyntheticSherd s = sherd();
	const std::string id = storeScan(station_->store(), s.cloud);
	auto c = client();

	auto ext = c->Get(
	    ("/api/v1/scans/" + id + "/preview?image=relief&width=512&face=exterior").c_str());
	auto in = c->Get(
	    ("/api/v1/scans/" + id + "/preview?image=relief&width=512&face=interior").c_str());
	auto dflt = c->Get(("/api/v1/scans/" + id + "/preview?image=relief&width=512").c_str());
	ASSERT_TRUE(ext && in && dflt);
	ASSERT_EQ(ext->status, 200) << ext->body;
	ASSERT_EQ(in->status, 200) << in->body;
	ASSERT_EQ(dflt->status, 200) << dflt->body;
	EXPECT_EQ(dflt->body, ext->body) << "the exterior is the default face";

	/* Each face's image is its own development: the exterior's arc at 60 mm, the interior's at
	 * 54 mm (80 deg: 83.8 and 75.4 mm), both 50 mm high; the PNG's pixels times its pixel size.
	 */
	const double extW = kRadius * kArcDeg * M_PI / 180.0,
		     inW = (kRadius - kThickness) * kArcDeg * M_PI / 180.0;
	const DecodedPng pe = decodePng(ext->body), pi = decodePng(in->body);
	ASSERT_TRUE(pe.ok && pi.ok);
	const double mmE = std::stod(ext->get_header_value("X-Mm-Per-Px")),
		     mmI = std::stod(in->get_header_value("X-Mm-Per-Px"));
	const double weE = std::stod(ext->get_header_value("X-Image-Width-Mm")),
		     weI = std::stod(in->get_header_value("X-Image-Width-Mm"));
	const double heI = std::stod(in->get_header_value("X-Image-Height-Mm")),
		     heE = std::stod(ext->get_header_value("X-Image-Height-Mm"));
	EXPECT_NEAR(pi.width * mmI, weI, mmI);
	EXPECT_NEAR(pe.width * mmE, weE, mmE);
	EXPECT_NEAR(weE, extW, 0.03 * extW) << "exterior " << weE << " mm wide";
	EXPECT_NEAR(weI, inW, 0.03 * inW) << "interior " << weI << " mm wide";
	EXPECT_NEAR(heI, kZ1 - kZ0, 0.05 * (kZ1 - kZ0));
	/* The pixels differ: the exterior's relief shows its bands row by row, the smooth
	 * interior's does not. */
	if (const char *dump = std::getenv("RELICSCAN_TEST_DUMP")) {
		std::ofstream(fs::path(dump) / "sherd_ext.png", std::ios::binary) << ext->body;
		std::ofstream(fs::path(dump) / "sherd_int.png", std::ios::binary) << in->body;
	}
	const double bandsE = spread(rowMeans(pe, int(heE / mmE))),
		     bandsI = spread(rowMeans(pi, int(heI / mmI)));
	std::printf("exterior %.1f x %.1f mm (truth %.1f x %.1f), interior %.1f x %.1f mm (truth "
		    "%.1f x %.1f); row "
		    "spread of the relief: exterior %.1f, interior %.1f\n",
	    weE, heE, extW, kZ1 - kZ0, weI, heI, inW, kZ1 - kZ0, bandsE, bandsI);
	EXPECT_GT(bandsE, 3.0 * bandsI)
	    << "exterior rows spread " << bandsE << ", interior " << bandsI;

	/* The interior has unfolded and relief only; an unknown face is refused with one line. */
	auto sec
	    = c->Get(("/api/v1/scans/" + id + "/preview?image=sections&face=interior").c_str());
	ASSERT_TRUE(sec);
	EXPECT_EQ(sec->status, 400);
	auto bad = c->Get(("/api/v1/scans/" + id + "/preview?face=inside").c_str());
	ASSERT_TRUE(bad);
	EXPECT_EQ(bad->status, 400);
	EXPECT_EQ(json::parse(bad->body)["detail"], "face must be exterior or interior")
	    << bad->body;

	/* A saved render of the interior: its image is interior_unfolded.png, the face in its
	 * options. */
	auto sr = c->Post(("/api/v1/scans/" + id + "/unfold").c_str(),
	    json {{"face", "interior"}}.dump(), "application/json");
	ASSERT_TRUE(sr);
	ASSERT_EQ(sr->status, 201) << sr->body;
	const json render = json::parse(sr->body);
	EXPECT_EQ(render["face"], "interior");
	ASSERT_TRUE(render["image"].is_string()) << render.dump();
	EXPECT_NE(
	    render["image"].get<std::string>().find("/interior_unfolded.png"), std::string::npos);
	auto img = c->Get(render["image"].get<std::string>().c_str());
	ASSERT_TRUE(img);
	EXPECT_EQ(img->status, 200);
	const DecodedPng pr = decodePng(img->body);
	ASSERT_TRUE(pr.ok);
	auto badPost = c->Post(("/api/v1/scans/" + id + "/unfold").c_str(),
	    json {{"face", 3}}.dump(), "application/json");
	ASSERT_TRUE(badPost);
	EXPECT_EQ(badPost->status, 400);
}

TEST_F(SherdApi, TheInteriorOfAWholeVesselIsRefused)
{
	const std::string id = storeScan(station_->store(), wholeVessel());
	auto c = client();
	auto ok = c->Get(("/api/v1/scans/" + id + "/preview?width=256").c_str());
	ASSERT_TRUE(ok);
	EXPECT_EQ(ok->status, 200) << ok->body;
	auto r = c->Get(("/api/v1/scans/" + id + "/preview?width=256&face=interior").c_str());
	ASSERT_TRUE(r);
	EXPECT_EQ(r->status, 400);
	const json e = json::parse(r->body);
	EXPECT_EQ(
	    e["detail"], "face=interior is for a sherd's scan: scan " + id + " is a whole vessel's")
	    << r->body;
	auto p = c->Post(("/api/v1/scans/" + id + "/unfold").c_str(),
	    json {{"face", "interior"}}.dump(), "application/json");
	ASSERT_TRUE(p);
	EXPECT_EQ(p->status, 400) << p->body;
	EXPECT_TRUE(station_->store().renders().empty())
	    << "nothing is written for a refused render";
}

} // namespace
} // namespace relicscan::test
