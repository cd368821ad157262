/* relicscan unfold as a user runs it: the process, its exit code, its stderr, its files. */
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sys/wait.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "relicscan/cloud/cloud_io.h"
#include "cli_run.h"
#include "synthetic_relic.h"
#include "cli_run.h"
#include "test_data.h"

using namespace relicscan;
namespace fs = std::filesystem;

namespace {

using test::CliRun;
using test::runCli;

void writeText(const fs::path &p, const std::string &s)
{
	std::ofstream(p, std::ios::binary) << s;
}

size_t lines(const std::string &s)
{
	return static_cast<size_t>(std::count(s.begin(), s.end(), '\n'));
}

double vase(double z)
{
	return 40.0 + 8.0 * std::sin(M_PI * z / 120.0);
}

/* Reads a PNG chunk's payload by type. */
std::string pngChunk(const fs::path &png, const char *type)
{
	std::ifstream f(png, std::ios::binary);
	std::string d((std::istreambuf_iterator<char>(f)), {});
	size_t pos = 8;
	while (pos + 8 <= d.size()) {
		const uint32_t len = (uint8_t(d[pos]) << 24) | (uint8_t(d[pos + 1]) << 16) |
				     (uint8_t(d[pos + 2]) << 8) | uint8_t(d[pos + 3]);
		if (d.compare(pos + 4, 4, type) == 0)
			return d.substr(pos + 8, len);
		pos += 12 + len;
	}
	return {};
}

} // namespace

TEST(CliUnfold, BadInputGivesOneLineAndNoOutput)
{
	test::TempDir dir;
	const fs::path d = dir.path();
	std::string truncated = "ply\nformat binary_little_endian 1.0\nelement vertex 1000\n"
				"property float x\nproperty float y\nproperty float z\nend_header\n";
	truncated += std::string(600, '\1');
	writeText(d / "empty.ply", "");
	writeText(d / "header.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
				    "property float y\nproperty float z\nend_header\n");
	writeText(d / "trunc.ply", truncated);
	writeText(d / "cloud.abc", "1 2 3\n");
	writeText(d / "faces.ply", "ply\nformat ascii 1.0\nelement face 0\nend_header\n");
	writeText(d / "nan.xyz", "nan 1 2\n1 inf 2\n");
	writeText(d / "few.xyz", "1 2 3\n4 5 6\n7 8 9\n");
	{
		/* A box is not a relic of revolution. */
		std::ofstream box(d / "box.xyz");
		for (int k = 0; k < 4000; k++) {
			const double s = (k % 97) / 96.0 * 60.0 - 30.0, z = (k / 97) * 2.5;
			const int f = k % 4;
			box << (f == 0 ? 30.0 : f == 1 ? -30.0 : s) << " " << (f == 2 ? 30.0 : f == 3 ? -30.0 : s)
			    << " " << z << "\n";
		}
	}
	auto good = test::makeRelic({.radius = vase, .heightMm = 120.0, .points = 20000});
	ASSERT_TRUE(cloud::writePly(d / "good.ply", good.cloud).ok());
	writeText(d / "file", "x");

	struct Case {
		std::string args, expect;
		int exitCode;
	};
	const std::string out = (d / "out").string();
	const std::vector<Case> cases = {
		{"unfold " + (d / "empty.ply").string() + " -o " + out, "empty", 3},
		{"unfold " + (d / "header.ply").string() + " -o " + out, "no vertices", 3},
		{"unfold " + (d / "trunc.ply").string() + " -o " + out, "truncated", 3},
		{"unfold " + (d / "cloud.abc").string() + " -o " + out, "unknown format", 3},
		{"unfold " + (d / "faces.ply").string() + " -o " + out, "no vertex", 3},
		{"unfold " + (d / "nan.xyz").string() + " -o " + out, "NaN", 3},
		{"unfold " + (d / "few.xyz").string() + " -o " + out, "too few points", 3},
		{"unfold " + (d / "box.xyz").string() + " -o " + out, "not a relic of revolution", 3},
		{"unfold " + (d / "missing.ply").string() + " -o " + out, "does not exist", 4},
		{"unfold " + (d / "good.ply").string() + " -o " + out + " --rows 0", "rows", 2},
		{"unfold " + (d / "good.ply").string() + " -o " + out + " --rows 1001", "rows", 2},
		{"unfold " + (d / "good.ply").string() + " -o " + out + " --cols 2", "cols", 2},
		{"unfold " + (d / "good.ply").string() + " -o " + out + " --cols 3601", "cols", 2},
		{"unfold " + (d / "good.ply").string() + " -o " + out + " --filter 0.8:0.2", "filter", 2},
		{"unfold " + (d / "good.ply").string() + " -o " + out + " --filter 0:1.5", "filter", 2},
		{"unfold " + (d / "good.ply").string() + " -o " + out + " --filter abc", "filter", 2},
		{"unfold " + (d / "good.ply").string() + " -o " + out + " --axis 1,2,3", "axis", 2},
		{"unfold " + (d / "good.ply").string() + " -o " + (d / "file" / "out").string(), "cannot", 4},
	};
	for (const Case &c : cases) {
		CliRun r = runCli(c.args);
		EXPECT_EQ(r.exitCode, c.exitCode) << c.args << "\n" << r.err;
		EXPECT_EQ(lines(r.err), 1u) << c.args << "\n" << r.err;
		EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.args << "\n" << r.err;
		EXPECT_FALSE(fs::exists(out)) << c.args;
	}
	/* Nothing half-written is left next to the output either. */
	for (const auto &e : fs::directory_iterator(d))
		EXPECT_EQ(e.path().filename().string().find(".staging"), std::string::npos) << e.path();
}

TEST(CliUnfold, WritesAllOutputs)
{
	test::TempDir dir;
	auto relic = test::makeRelic({.radius = vase, .heightMm = 120.0, .points = 60000, .colour = true});
	/* Some NaN points in the file: dropped, and the index still refers to the file. */
	cloud::PointCloud withNan = relic.cloud;
	withNan.points.insert(withNan.points.begin() + 10, Eigen::Vector3f(NAN, 0, 0));
	withNan.colors.insert(withNan.colors.begin() + 10, cloud::Rgb{0, 0, 0});
	const fs::path in = dir.path() / "vase.ply", out = dir.path() / "out";
	ASSERT_TRUE(cloud::writePly(in, withNan).ok());
	CliRun r = runCli("unfold " + in.string() + " -o " + out.string() + " --axis z --mm-per-px 0.25 --json");
	ASSERT_EQ(r.exitCode, 0) << r.err;
	for (const char *f : {"unfolded.png", "relief.png", "relief16.png", "sections.png", "distortion.png",
			      "developed.ply", "metadata.json"})
		EXPECT_TRUE(fs::exists(out / f)) << f;

	auto summary = nlohmann::json::parse(r.out);
	EXPECT_EQ(summary["points_in"], relic.cloud.size() + 1);
	std::ifstream mf(out / "metadata.json");
	auto meta = nlohmann::json::parse(mf);
	for (const char *key : {"input", "points_in", "points_kept", "rows", "cols", "guide", "split", "method",
				"rotate_deg", "filter", "eps", "axis", "mm_per_px", "dpi", "image", "relief16",
				"control_points", "developed_control_points", "distortion", "timings_ms"})
		EXPECT_TRUE(meta.contains(key)) << key;
	EXPECT_EQ(meta["control_points"].size(), 21u);
	EXPECT_EQ(meta["control_points"][0].size(), 37u);
	EXPECT_DOUBLE_EQ(meta["mm_per_px"].get<double>(), 0.25);
	EXPECT_NEAR(meta["dpi"].get<double>(), 101.6, 1e-6);

	/* pHYs: 0.25 mm per pixel = 4000 pixels per metre. */
	const std::string phys = pngChunk(out / "unfolded.png", "pHYs");
	ASSERT_EQ(phys.size(), 9u);
	const uint32_t ppm = (uint8_t(phys[0]) << 24) | (uint8_t(phys[1]) << 16) | (uint8_t(phys[2]) << 8) |
			     uint8_t(phys[3]);
	EXPECT_EQ(ppm, 4000u);
	EXPECT_EQ(phys[8], 1);

	/* developed.ply: one vertex per kept point, the index into the input file. */
	auto dev = cloud::readCloud(out / "developed.ply");
	ASSERT_TRUE(dev.status.ok()) << dev.status.message();
	EXPECT_EQ(dev.cloud.size(), meta["points_kept"].get<size_t>());
	EXPECT_TRUE(dev.cloud.hasColors());
	std::ifstream pf(out / "developed.ply", std::ios::binary);
	std::string header;
	for (std::string line; std::getline(pf, line) && line != "end_header";)
		header += line + "\n";
	EXPECT_NE(header.find("property float gamma"), std::string::npos);
	EXPECT_NE(header.find("property float relief"), std::string::npos);
	EXPECT_NE(header.find("property uint index"), std::string::npos);
	/* Check one developed point against the exact development, through its index. */
	pf.seekg(static_cast<std::streamoff>(header.size() + std::string("end_header\n").size()));
	double worst = 0;
	for (int k = 0; k < 200; k++) {
		float v[5]; // x y z gamma relief
		uint32_t index;
		uint8_t rgb[3];
		pf.read(reinterpret_cast<char *>(v), 20);
		pf.read(reinterpret_cast<char *>(&index), 4);
		pf.read(reinterpret_cast<char *>(rgb), 3);
		ASSERT_NE(index, 10u); // the NaN point is not there
		const size_t src = index > 10 ? index - 1 : index;
		if (std::abs(relic.theta[src]) > 3.0)
			continue;
		worst = std::max({worst, std::abs(v[0] - relic.radiusAt[src] * relic.theta[src]),
				  std::abs(v[1] - relic.s[src])});
		EXPECT_EQ(rgb[0], relic.cloud.colors[src][0]);
	}
	EXPECT_LT(worst, 0.5);

	/* relief16.png maps D linearly as the metadata says: mean D matches the relief (0 here, the
	 * chords' sag aside) and no-data pixels are 0. */
	cv::Mat r16 = cv::imread((out / "relief16.png").string(), cv::IMREAD_UNCHANGED);
	ASSERT_EQ(r16.type(), CV_16U);
	EXPECT_EQ(r16.cols, meta["image"]["width"].get<int>());
	const double zero = meta["relief16"]["zero_value"], mmPerUnit = meta["relief16"]["mm_per_unit"];
	double sum = 0;
	int count = 0;
	for (int y = 0; y < r16.rows; y++)
		for (int x = 0; x < r16.cols; x++)
			if (uint16_t v = r16.at<uint16_t>(y, x)) {
				sum += (v - zero) * mmPerUnit;
				count++;
			}
	ASSERT_GT(count, r16.total() / 2);
	EXPECT_NEAR(sum / count, 0.0, 0.15);
	/* The image's width matches the relic's widest row. */
	EXPECT_NEAR(r16.cols * 0.25, 2 * M_PI * 48.0, 2.0);
}

TEST(CliUnfold, RealTomatoSoupCan)
{
	RELICSCAN_REQUIRE_DATA(path, "ycb/005_tomato_soup_can.ply");
	test::TempDir tmp;
	const fs::path out = tmp.path() / "can";
	CliRun r = runCli("unfold " + path.string() + " -o " + out.string() + " --axis auto --quiet");
	ASSERT_EQ(r.exitCode, 0) << r.err;
	std::ifstream mf(out / "metadata.json");
	auto meta = nlohmann::json::parse(mf);
	/* The scan's axis is not through the origin; the estimate points up like the input. */
	const Eigen::Vector3d o(meta["axis"]["origin"][0], meta["axis"]["origin"][1], meta["axis"]["origin"][2]);
	const Eigen::Vector3d dir(meta["axis"]["direction"][0], meta["axis"]["direction"][1],
				  meta["axis"]["direction"][2]);
	EXPECT_GT(std::hypot(o.x(), o.y()), 5.0);
	EXPECT_GT(dir.z(), 0.9);

	/* Developed width = the can's circumference (YCB: 66 mm across). */
	auto input = cloud::readCloud(path);
	auto dev = cloud::readCloud(out / "developed.ply");
	ASSERT_TRUE(dev.status.ok());
	std::vector<float> xs;
	for (const auto &p : dev.cloud.points)
		xs.push_back(p.x());
	std::sort(xs.begin(), xs.end());
	const double width = xs[xs.size() * 999 / 1000] - xs[xs.size() / 1000];
	EXPECT_NEAR(width, M_PI * 66.0, 0.03 * M_PI * 66.0);

	/* Not mirrored: x grows with the angle counter-clockwise seen from the input's +Z. */
	std::ifstream pf(out / "developed.ply", std::ios::binary);
	std::string line;
	const Eigen::Vector3d ex = (Eigen::Vector3d::UnitX() - dir.dot(Eigen::Vector3d::UnitX()) * dir).normalized();
	const Eigen::Vector3d ey = dir.cross(ex);
	double sxy = 0, sxx = 0, syy = 0;
	int n = 0;
	/* developed.ply's index refers to the input; take the angle from the input point. */
	while (std::getline(pf, line) && line != "end_header") {
	}
	for (size_t k = 0; k < dev.cloud.size(); k++) {
		float v[5]; // x y z gamma relief
		uint32_t index;
		uint8_t rgb[3];
		pf.read(reinterpret_cast<char *>(v), 20);
		pf.read(reinterpret_cast<char *>(&index), 4);
		pf.read(reinterpret_cast<char *>(rgb), 3);
		if (k % 20 || std::abs(v[0]) > 80.0f)
			continue;
		const Eigen::Vector3d q = input.cloud.points[index].cast<double>() - o;
		const double theta = std::atan2(q.dot(ey), q.dot(ex));
		sxy += v[0] * theta;
		sxx += double(v[0]) * v[0];
		syy += theta * theta;
		n++;
	}
	ASSERT_GT(n, 1000);
	EXPECT_GT(sxy / std::sqrt(sxx * syy), 0.99);

	/* Upright: the red band is in the upper half and its lower edge is level. */
	cv::Mat img = cv::imread((out / "unfolded.png").string(), cv::IMREAD_COLOR);
	ASSERT_FALSE(img.empty());
	auto red = [&](int y, int x) {
		const cv::Vec3b p = img.at<cv::Vec3b>(y, x); // BGR
		return p[2] > 110 && p[1] < 70 && p[0] < 70;
	};
	std::vector<double> edges;
	for (int x = 0; x < img.cols; x += 4) {
		int redUpper = 0;
		for (int y = 0; y < img.rows / 2; y++)
			redUpper += red(y, x);
		if (redUpper < img.rows * 3 / 10)
			continue; // not the front of the label, where the red band is tall
		/* Lowest red row above 60 % of the height, in a run of red. */
		int edge = -1;
		for (int y = static_cast<int>(0.6 * img.rows); y > 2; y--)
			if (red(y, x) && red(y - 1, x) && red(y - 2, x)) {
				edge = y;
				break;
			}
		if (edge > 0)
			edges.push_back(edge);
	}
	ASSERT_GT(edges.size(), 50u);
	std::sort(edges.begin(), edges.end());
	const double med = edges[edges.size() / 2];
	EXPECT_LT(med, 0.55 * img.rows);
	EXPECT_GT(med, 0.2 * img.rows);
	/* Level: the middle half of the columns agree within 2 % of the height (the medallion and
	 * the letters cut into the band elsewhere). */
	const double spread = edges[edges.size() * 3 / 4] - edges[edges.size() / 4];
	EXPECT_LT(spread, 0.02 * img.rows);
}

/* The station's commands live in librelicscan_station.so: the executable lists them, hands them
 * the whole command line, and their own parser answers (options, --help, errors). */
TEST(CliStationModule, CommandsAreForwardedToTheModule)
{
	const CliRun help = runCli("--help");
	EXPECT_EQ(help.exitCode, 0);
	for (const char *cmd : {"unfold", "demo", "hw-check", "calibrate", "scan"})
		EXPECT_NE(help.out.find(cmd), std::string::npos) << cmd << " missing from --help:\n" << help.out;

	const CliRun scanHelp = runCli("scan --help");
	EXPECT_EQ(scanHelp.exitCode, 0) << scanHelp.err;
	EXPECT_NE(scanHelp.out.find("--sim"), std::string::npos) << scanHelp.out; // the module's option

	const CliRun bad = runCli("calibrate -o " + (fs::temp_directory_path() / "relicscan-never.yml").string() + " --no-such-option");
	EXPECT_EQ(bad.exitCode, 2);
	EXPECT_EQ(lines(bad.err), 1u) << bad.err;
	EXPECT_NE(bad.err.find("--no-such-option"), std::string::npos) << bad.err;

	const CliRun verbose = runCli("-v scan --out " + (fs::temp_directory_path() / "relicscan-no-such-dir/x").string());
	EXPECT_NE(verbose.exitCode, 0);
	EXPECT_NE(verbose.err.find("librelicscan_station.so"), std::string::npos)
		<< "-v should log the module being loaded:\n" << verbose.err;
}

/* The calibration's sizes are AxB: anything else, a number too large for an int included, gets
 * one line naming the option, and nothing is written. */
TEST(CliStationModule, CalibrateRefusesASizeThatIsNotAxB)
{
	test::TempDir dir;
	const fs::path out = dir.path() / "calibration.yml";
	for (const std::string board : {"9y7", "9x", "x7", "-9x7", "9x7x", "99999999999x7", "9 x7"}) {
		const CliRun r = runCli("calibrate --procam " + dir.path().string() + " --square 20 --projector 1920x1080 -o " +
					out.string() + " --board '" + board + "'");
		EXPECT_NE(r.exitCode, 0) << board;
		EXPECT_NE(r.exitCode, -1) << board << ": the process died\n" << r.err;
		EXPECT_EQ(lines(r.err), 1u) << board << ":\n" << r.err;
		EXPECT_NE(r.err.find("--board expects AxB (e.g. 9x7), got '" + board + "'"), std::string::npos)
			<< board << ":\n" << r.err;
		EXPECT_FALSE(fs::exists(out)) << board;
	}
}

namespace {

/* The vase as a mesh of rings (72 around, 41 up), its coordinates times `scale`, ascii PLY. */
void writeVaseMesh(const fs::path &path, double scale)
{
	const int around = 72, up = 40;
	std::ofstream f(path);
	f << "ply\nformat ascii 1.0\nelement vertex " << around * (up + 1)
	  << "\nproperty float x\nproperty float y\nproperty float z\nelement face " << 2 * around * up
	  << "\nproperty list uchar int vertex_indices\nend_header\n";
	f.precision(9);
	for (int a = 0; a <= up; a++)
		for (int b = 0; b < around; b++) {
			const double z = 120.0 * a / up, th = 2 * M_PI * b / around;
			f << scale * vase(z) * std::cos(th) << ' ' << scale * vase(z) * std::sin(th) << ' ' << scale * z << '\n';
		}
	for (int a = 0; a < up; a++)
		for (int b = 0; b < around; b++) {
			const int p = a * around + b, q = a * around + (b + 1) % around;
			f << "3 " << p << ' ' << q << ' ' << p + around << "\n3 " << q << ' ' << q + around << ' ' << p + around
			  << '\n';
		}
}

nlohmann::json readMetadata(const fs::path &dir)
{
	std::ifstream f(dir / "metadata.json");
	return nlohmann::json::parse(f);
}

bool noStagingLeft(const fs::path &dir)
{
	for (const auto &e : fs::directory_iterator(dir))
		if (e.path().filename().string().find(".staging") != std::string::npos)
			return false;
	return true;
}

} // namespace

TEST(CliUnfold, UnitsScaleTheInputToMillimetres)
{
	/* The vase (120 mm tall, 96 mm wide) as a cloud in millimetres and the same numbers divided by 1000
	 * (metres): read as millimetres the metre cloud is refused with one line
	 * naming its size and the option, nothing written; with --units m it unfolds as the
	 * millimetre cloud does (the same developed width within 0.01 mm, the same image). */
	test::TempDir dir;
	const fs::path d = dir.path();
	auto relic = test::makeRelic({.radius = vase, .heightMm = 120.0, .points = 20000});
	ASSERT_TRUE(cloud::writePly(d / "mm.ply", relic.cloud).ok());
	cloud::PointCloud metres = relic.cloud;
	for (auto &p : metres.points)
		p *= 0.001f;
	ASSERT_TRUE(cloud::writePly(d / "m.ply", metres).ok());

	const CliRun refused = runCli("unfold " + (d / "m.ply").string() + " -o " + (d / "out-refused").string());
	EXPECT_EQ(refused.exitCode, 3) << refused.err;
	EXPECT_EQ(lines(refused.err), 1u) << refused.err;
	EXPECT_NE(refused.err.find("the cloud is 0.12 mm across: is it in metres? use --units m"), std::string::npos)
		<< refused.err;
	EXPECT_FALSE(fs::exists(d / "out-refused"));
	EXPECT_TRUE(noStagingLeft(d));

	const CliRun inMm = runCli("unfold " + (d / "mm.ply").string() + " -o " + (d / "out-mm").string() + " --quiet");
	ASSERT_EQ(inMm.exitCode, 0) << inMm.err;
	const CliRun inM =
		runCli("unfold " + (d / "m.ply").string() + " -o " + (d / "out-m").string() + " --quiet --units m");
	ASSERT_EQ(inM.exitCode, 0) << inM.err;
	const auto a = readMetadata(d / "out-mm"), b = readMetadata(d / "out-m");
	EXPECT_EQ(a["image"]["width"], b["image"]["width"]);
	EXPECT_EQ(a["image"]["height"], b["image"]["height"]);
	EXPECT_NEAR(a["point_spacing_mm"].get<double>(), b["point_spacing_mm"].get<double>(), 1e-4);
	auto width = [](const fs::path &ply) {
		auto dev = cloud::readCloud(ply);
		float lo = 1e30f, hi = -1e30f;
		for (const auto &p : dev.cloud.points) {
			lo = std::min(lo, p.x());
			hi = std::max(hi, p.x());
		}
		return static_cast<double>(hi - lo);
	};
	const double wMm = width(d / "out-mm" / "developed.ply");
	EXPECT_NEAR(wMm, 2 * M_PI * 48.0, 3.0);
	EXPECT_NEAR(width(d / "out-m" / "developed.ply"), wMm, 0.01);

	/* In centimetres: scaled by 10. A unit that is not one: an option error. */
	cloud::PointCloud cm = relic.cloud;
	for (auto &p : cm.points)
		p *= 0.1f;
	ASSERT_TRUE(cloud::writePly(d / "cm.ply", cm).ok());
	const CliRun inCm =
		runCli("unfold " + (d / "cm.ply").string() + " -o " + (d / "out-cm").string() + " --quiet --units cm");
	ASSERT_EQ(inCm.exitCode, 0) << inCm.err;
	EXPECT_NEAR(width(d / "out-cm" / "developed.ply"), wMm, 0.01);
	const CliRun bad = runCli("unfold " + (d / "cm.ply").string() + " -o " + (d / "out-bad").string() + " --units km");
	EXPECT_EQ(bad.exitCode, 2);
	EXPECT_EQ(lines(bad.err), 1u) << bad.err;
	EXPECT_NE(bad.err.find("--units"), std::string::npos) << bad.err;
	EXPECT_FALSE(fs::exists(d / "out-bad"));
}

TEST(CliUnfold, AMeshInMetresIsScaledBeforeItIsSampled)
{
	/* The case on a synthetic vase mesh exported in metres (0.12 across): read as
	 * millimetres it was sampled at the 0.05 mm spacing into a few dozen points and refused with
	 * "too few points to unfold"; now it is refused by its size, and with --units m it is sampled
	 * in millimetres (300,000 samples) and unfolds, the developed mid row the vase's
	 * circumference (the facets' chords) within 1 %. */
	test::TempDir dir;
	const fs::path d = dir.path();
	writeVaseMesh(d / "vase-m.ply", 0.001);
	const CliRun refused = runCli("unfold " + (d / "vase-m.ply").string() + " -o " + (d / "refused").string());
	EXPECT_EQ(refused.exitCode, 3) << refused.err;
	EXPECT_EQ(lines(refused.err), 1u) << refused.err;
	EXPECT_NE(refused.err.find("the cloud is 0.12 mm across: is it in metres? use --units m"), std::string::npos)
		<< refused.err;
	EXPECT_FALSE(fs::exists(d / "refused"));
	EXPECT_TRUE(noStagingLeft(d));

	const CliRun r = runCli("unfold " + (d / "vase-m.ply").string() + " -o " + (d / "out").string() +
				" --quiet --units m --axis z");
	ASSERT_EQ(r.exitCode, 0) << r.err;
	const auto meta = readMetadata(d / "out");
	EXPECT_NEAR(meta["mesh"]["samples"].get<double>(), 300000.0, 3000.0);
	EXPECT_NEAR(meta["mesh"]["area_mm2"].get<double>(), 2 * M_PI * 45.0 * 120.0, 0.1 * 2 * M_PI * 45.0 * 120.0);
	const auto &cp = meta["developed_control_points"];
	const int rows = meta["rows"];
	ASSERT_EQ(cp.size(), static_cast<size_t>(rows + 1));
	/* The developed width of the mid row from its control points (seam to seam). */
	const auto &left = meta["developed_seam_left"];
	const int mid = rows / 2, seam = meta["seam_column"];
	const double width = cp[mid][seam][0].get<double>() - left[mid][0].get<double>();
	const double z = meta["control_points"][mid][0][2].get<double>();
	EXPECT_NEAR(width, 2 * M_PI * vase(z), 0.01 * 2 * M_PI * vase(z)) << "z " << z;
}

TEST(CliUnfold, RealYcbBowlMeshInMetres)
{
	/* The YCB bowl as published: a mesh in metres, 0.16 across. Read as millimetres it is refused
	 * with its size and the option; with --units m it unfolds. */
	const std::vector<std::string> candidates = {"ycb/024_bowl.ply", "ycb/024_bowl.obj",
						     "ycb/024_bowl/google_16k/nontextured.ply",
						     "ycb/024_bowl/google_16k/textured.obj"};
	fs::path path;
	for (const auto &c : candidates)
		if (path.empty())
			path = test::testDataFile(c);
	if (path.empty())
		GTEST_SKIP() << "test data " << (test::testDataDir() / candidates[0]).string()
			     << " (or .obj, or 024_bowl/google_16k/nontextured.ply) is absent (set RELICSCAN_TEST_DATA)";
	test::TempDir tmp;
	const CliRun refused = runCli("unfold " + path.string() + " -o " + (tmp.path() / "refused").string());
	EXPECT_EQ(refused.exitCode, 3) << refused.err;
	EXPECT_EQ(lines(refused.err), 1u) << refused.err;
	EXPECT_NE(refused.err.find("mm across: is it in metres? use --units m"), std::string::npos) << refused.err;
	EXPECT_FALSE(fs::exists(tmp.path() / "refused"));
	const CliRun r =
		runCli("unfold " + path.string() + " -o " + (tmp.path() / "bowl").string() + " --quiet --units m");
	ASSERT_EQ(r.exitCode, 0) << r.err;
	const auto meta = readMetadata(tmp.path() / "bowl");
	/* In millimetres: a bowl 160 mm across has a surface of tens of thousands of mm^2. */
	EXPECT_GT(meta["mesh"]["area_mm2"].get<double>(), 20000.0);
	EXPECT_LT(meta["mesh"]["area_mm2"].get<double>(), 200000.0);
}

TEST(CliUnfold, OneStrayPointChangesTheShareAFilterKeepsByAtMostOnePercent)
{
	/* The case: a decorated vase of 5,000 points (a band of 0.5 mm, 0.02 mm noise) and
	 * the same with one point 8 mm out from its wall. `--filter 0.3:1` and `--filter 0:0.5`
	 * keep shares of the cloud that differ by at most 1 % of its points, and Dmax moves by less
	 * than 10 %. Before, Dmax became the stray point's 8 mm (from 0.6) and 0.3:1 kept the stray
	 * point alone. */
	test::TempDir dir;
	const fs::path d = dir.path();
	auto relic = test::makeRelic({.radius = vase,
				      .heightMm = 120.0,
				      .points = 5000,
				      .relief = [](double, double z) { return std::abs(z - 60.0) < 8.0 ? 0.5 : 0.0; },
				      .noiseMm = 0.02});
	ASSERT_TRUE(cloud::writePly(d / "clean.ply", relic.cloud).ok());
	cloud::PointCloud stray = relic.cloud;
	const Eigen::Vector3f p = relic.cloud.points[relic.cloud.size() / 2];
	const float r = std::hypot(p.x(), p.y());
	stray.points.emplace_back(p.x() * (r + 8.0f) / r, p.y() * (r + 8.0f) / r, p.z());
	ASSERT_TRUE(cloud::writePly(d / "stray.ply", stray).ok());
	for (const char *filter : {"0.3:1", "0:0.5"}) {
		double share[2], dmax[2];
		for (int k = 0; k < 2; k++) {
			const fs::path out = d / (std::string(k ? "stray-" : "clean-") + filter);
			const CliRun run = runCli("unfold " + (d / (k ? "stray.ply" : "clean.ply")).string() + " -o " +
						  out.string() + " --quiet --filter " + filter);
			ASSERT_EQ(run.exitCode, 0) << run.err;
			const auto meta = readMetadata(out);
			share[k] = meta["points_kept"].get<double>() / meta["points_in"].get<double>();
			dmax[k] = meta["gamma_dmax_mm"].get<double>();
		}
		std::printf("--filter %s: kept %.2f %% -> %.2f %% of the points with the stray point, Dmax %.3f -> "
			    "%.3f mm\n",
			    filter, 100 * share[0], 100 * share[1], dmax[0], dmax[1]);
		EXPECT_LT(std::abs(share[1] - share[0]), 0.01) << filter;
		EXPECT_LT(std::abs(dmax[1] - dmax[0]), 0.1 * dmax[0]) << filter;
	}
}
