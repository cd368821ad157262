/* The unfolding's outputs against truth, read back from the files: a cylinder with a raised band
 * (+0.5 mm) and an incised groove (-0.3 mm) of known places, unfolded by unfoldToFolder.
 * relief16.png mapped back through the scale metadata.json states gives the relief in mm with
 * its sign; relief.png read through its own colour bar shows the band red and the groove blue,
 * the plain wall white; sections.png has one colour per cell, neighbours differ, the grid lines
 * at the cylinder's columns and rows, the meridian red; developed.ply holds every kept point at
 * its exact development. A cone by writeUnfoldOutputs: distortion.png read through its colour bar
 * gives the paper map's meridian stretch sqrt(1 + (r'(s) theta)^2) (white on the prime
 * meridian), and no stretch along the rows; the files are the images it hands back. unfoldMetadata
 * says what it was given. */
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "png_read.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/unfold/unfold_outputs.h"
#include "synthetic_relic.h"
#include "test_data.h"

using namespace relicscan;
using namespace relicscan::unfold;
using unfold::test::DecodedPng;
using unfold::test::readPng;

namespace
{

constexpr double kRadius = 40.0, kHeight = 100.0;
constexpr double kBandMm = 0.5, kGrooveMm = -0.3;
/* The band: theta in [40, 52] degrees (8.4 mm), z in [30, 42]; the groove: theta in [-52, -40], z
 * in [60, 64]. */
constexpr double kBandTh0 = 40.0, kBandTh1 = 52.0, kBandZ0 = 30.0, kBandZ1 = 42.0;
constexpr double kGrooveTh0 = -52.0, kGrooveTh1 = -40.0, kGrooveZ0 = 60.0, kGrooveZ1 = 64.0;

/* How far (mm, on the surface) a point is inside a box of angles and heights (negative outside). */
double inside(double thDeg, double z, double th0, double th1, double z0, double z1)
{
	const double dx = std::min(thDeg - th0, th1 - thDeg) * M_PI / 180.0 * kRadius;
	return std::min(dx, std::min(z - z0, z1 - z));
}

/* The features with 0.5 mm flanks (a smooth step), so that the relief is defined everywhere. */
double step(double d)
{
	const double t = std::clamp(d / 0.5 + 0.5, 0.0, 1.0);
	return t * t * (3.0 - 2.0 * t);
}

double bandRelief(double th, double z)
{
	const double deg = th * 180.0 / M_PI;
	return kBandMm * step(inside(deg, z, kBandTh0, kBandTh1, kBandZ0, kBandZ1))
	    + kGrooveMm * step(inside(deg, z, kGrooveTh0, kGrooveTh1, kGrooveZ0, kGrooveZ1));
}

const cloud::SyntheticRelic &bandedCylinder()
{
	static const cloud::SyntheticRelic relic
	    = relicscan::test::makeRelic({.radius = [](double) { return kRadius; },
		.heightMm = kHeight,
		.points = 300000,
		.relief = bandRelief});
	return relic;
}

/* What a region of the wall is, for a developed (x, y) (cylinder: theta = x / R, z = y), with
 * margin mm kept from every edge: 1 the band, -1 the groove, 0 plain, 2 undecided. */
int region(double x, double y, double margin)
{
	const double deg = x / kRadius * 180.0 / M_PI;
	if (std::abs(deg) > 170.0 || y < 5.0 || y > kHeight - 5.0)
		return 2;
	const double b = inside(deg, y, kBandTh0, kBandTh1, kBandZ0, kBandZ1);
	const double g = inside(deg, y, kGrooveTh0, kGrooveTh1, kGrooveZ0, kGrooveZ1);
	if (b >= margin)
		return 1;
	if (g >= margin)
		return -1;
	if (b <= -margin && g <= -margin)
		return 0;
	return 2;
}

struct Folder {
	relicscan::test::TempDir dir;
	std::filesystem::path path;
	nlohmann::json summary, file;
	Status status;
};

/* The banded cylinder unfolded into a committed StagedDir (axis Z, the default grid). */
const Folder &bandedFolder()
{
	static Folder *f = [] {
		auto *out = new Folder;
		out->path = out->dir.path() / "out";
		StagedDir staged;
		EXPECT_TRUE(staged.open(out->path).ok());
		UnfoldOptions o;
		o.axis.mode = AxisMode::GivenZ;
		RasterOptions ro;
		ro.targetWidthPx = 1024; // 0.25 mm pixels: 0.75 points each, no holes
		out->status = unfoldToFolder(
		    bandedCylinder().cloud, {}, o, staged.path(), &out->summary, ro, "banded.ply");
		EXPECT_TRUE(staged.commit().ok());
		std::ifstream in(out->path / "metadata.json");
		out->file = nlohmann::json::parse(in, nullptr, false);
		return out;
	}();
	return *f;
}

/* The developed (x, y) of a pixel's centre. */
struct PixelFrame {
	double x0, y0, S;
	double x(int c) const { return x0 + (c + 0.5) * S; }
	double y(int r) const { return y0 - (r + 0.5) * S; }
	int col(double xx) const { return static_cast<int>(std::floor((xx - x0) / S)); }
	int row(double yy) const { return static_cast<int>(std::floor((y0 - yy) / S)); }
};

PixelFrame frameOf(const nlohmann::json &meta)
{
	return {meta["image"]["x0"].get<double>(), meta["image"]["y0"].get<double>(),
	    meta["mm_per_px"].get<double>()};
}

/* A legend's colour bar (drawLegend: 12 px in, 14 px under the image rows, inside a grey frame):
 * its colours, left to right. */
std::vector<std::array<double, 3>> colourBar(const DecodedPng &img, int imageRows)
{
	const int x0 = 12, y = imageRows + 14 + 7;
	std::vector<std::array<double, 3>> bar;
	EXPECT_EQ(img.pixel(x0 - 1, imageRows + 13)[0], 60)
	    << "the bar's frame is not where drawLegend puts it";
	for (int x = x0; x < img.width; x++) {
		const uint8_t *p = img.pixel(x, y);
		if (p[0] == 60 && p[1] == 60 && p[2] == 60)
			break; // the frame's right side
		bar.push_back({double(p[0]), double(p[1]), double(p[2])});
	}
	return bar;
}

/* Where along a bar (0 .. 1) a colour is: the bar colour nearest it, after scaling by the
 * shading factor that fits best (shade: relief.png and sections.png darken by slope). */
double alongBar(const std::vector<std::array<double, 3>> &bar, const uint8_t *p, bool shaded)
{
	double best = 1e18;
	size_t at = 0;
	for (size_t k = 0; k < bar.size(); k++) {
		const auto &b = bar[k];
		double s = 1.0;
		if (shaded) {
			const double bb = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
			s = (p[0] * b[0] + p[1] * b[1] + p[2] * b[2]) / bb;
		}
		double e = 0.0;
		for (int c = 0; c < 3; c++)
			e += (p[c] - s * b[c]) * (p[c] - s * b[c]);
		if (e < best) {
			best = e;
			at = k;
		}
	}
	return static_cast<double>(at) / (bar.size() - 1);
}

} // namespace

/* The folder: the files there, the summary the same as metadata.json, the counts the cloud's. */
TEST(UnfoldToFolderDirect, WritesEveryFileAndTheMetadataItReturns)
{
	const Folder &f = bandedFolder();
	ASSERT_TRUE(f.status.ok()) << f.status.message();
	for (const char *name : {"unfolded.png", "relief.png", "relief16.png", "sections.png",
		 "distortion.png", "developed.ply", "metadata.json"})
		EXPECT_TRUE(std::filesystem::is_regular_file(f.path / name)) << name;
	EXPECT_FALSE(std::filesystem::exists(f.path / "base.png")); // no base
	ASSERT_FALSE(f.file.is_discarded());
	EXPECT_EQ(f.file, f.summary);
	EXPECT_EQ(f.file["input"], "banded.ply");
	EXPECT_EQ(f.file["points_in"], bandedCylinder().cloud.size());
	EXPECT_EQ(f.file["rows"], 20);
	EXPECT_EQ(f.file["cols"], 36);
	EXPECT_EQ(f.file["axis"]["mode"], "z");
	EXPECT_NEAR(f.file["mean_radius_mm"].get<double>(), kRadius, 0.3);
	/* The images' size is what the metadata says. */
	const DecodedPng r16 = readPng(f.path / "relief16.png");
	ASSERT_TRUE(r16.ok);
	EXPECT_EQ(r16.width, f.file["image"]["width"].get<int>());
	EXPECT_EQ(r16.height, f.file["image"]["height"].get<int>());
	EXPECT_NEAR(r16.ppm, f.file["dpi"].get<double>() / 0.0254, 0.5);
	EXPECT_NEAR(f.file["dpi"].get<double>() * f.file["mm_per_px"].get<double>(), 25.4, 1e-9);
	/* A cloud that cannot be unfolded: its status, and nothing written. */
	relicscan::test::TempDir dir;
	cloud::PointCloud tiny;
	tiny.points.assign(20, Eigen::Vector3f(1, 2, 3));
	EXPECT_EQ(unfoldToFolder(tiny, {}, {}, dir.path()).code(), StatusCode::TooFewPoints);
	EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

/* relief16.png back through metadata.json's zero_value and mm_per_unit: inside the band (1 mm from
 * its edges) +0.5 mm, inside the groove -0.3 mm, the plain wall 0, each pixel within 0.02 mm and
 * the means within 0.005 mm (measured: 0.0007 and 0.0004 mm); pixels off the relic are the no-data
 * value. */
TEST(UnfoldToFolderDirect, Relief16MapsBackToTheKnownReliefWithItsScaleAndSign)
{
	const Folder &f = bandedFolder();
	ASSERT_TRUE(f.status.ok()) << f.status.message();
	const DecodedPng img = readPng(f.path / "relief16.png");
	ASSERT_TRUE(img.ok);
	ASSERT_EQ(img.bits, 16);
	ASSERT_EQ(img.channels, 1);
	const double zero = f.file["relief16"]["zero_value"].get<double>();
	const double mmPerUnit = f.file["relief16"]["mm_per_unit"].get<double>();
	EXPECT_EQ(f.file["relief16"]["no_data_value"], 0);
	ASSERT_GT(mmPerUnit, 0.0);
	/* The scale: 32000 units to the largest |relief| (about the band's 0.5 mm). */
	EXPECT_NEAR(mmPerUnit * 32000.0, f.file["max_abs_relief_mm"].get<double>(), 1e-9);
	const PixelFrame px = frameOf(f.file);
	struct Acc {
		double sum = 0.0, worst = 0.0;
		size_t n = 0;
	};
	std::map<int, Acc> acc;
	size_t noData = 0, offRelic = 0;
	for (int r = 0; r < img.height; r++)
		for (int c = 0; c < img.width; c++) {
			const uint16_t v = img.sample16(c, r);
			const double x = px.x(c), y = px.y(r);
			if (y < -1.0 || y > kHeight + 1.0 || std::abs(x) > M_PI * kRadius + 1.0) {
				offRelic++;
				noData += v == 0;
				continue;
			}
			const int g = region(x, y, 1.0);
			if (g == 2 || v == 0)
				continue;
			const double mm = (v - zero) * mmPerUnit;
			const double truth = g == 1 ? kBandMm : g == -1 ? kGrooveMm : 0.0;
			Acc &a = acc[g];
			a.sum += mm - truth;
			a.worst = std::max(a.worst, std::abs(mm - truth));
			a.n++;
		}
	for (const auto &[g, a] : acc)
		std::printf("region %+d: %zu px, mean error %+.4f mm, worst %.4f mm\n", g, a.n,
		    a.sum / a.n, a.worst);
	ASSERT_EQ(acc.size(), 3u);
	/* Inside by 1 mm, the band is 6.4 x 10 mm, the groove 6.4 x 2 mm: 1000 and 200 pixels. */
	EXPECT_GT(acc[1].n, 800u);
	EXPECT_GT(acc[-1].n, 150u);
	for (const auto &[g, a] : acc) {
		EXPECT_LT(std::abs(a.sum / a.n), 0.005) << "region " << g;
		EXPECT_LT(a.worst, 0.02) << "region " << g;
	}
	EXPECT_EQ(noData, offRelic);
}

/* relief.png read through its own colour bar (-scale .. +scale, the scale metadata.json states):
 * the band's pixels at +0.5 mm, the groove's at -0.3 mm, the plain wall's at 0, each clamped to the
 * bar's ends, within a tenth of the scale (the median of each); every pixel the relief16.png pixel
 * shows, clamped, within a fifth of the scale (99 % of them); and row by row, the band's rows are
 * red, the plain rows less than half as red. */
TEST(UnfoldToFolderDirect, ReliefPngShowsTheBandRedTheGrooveBluePlainWhite)
{
	const Folder &f = bandedFolder();
	ASSERT_TRUE(f.status.ok()) << f.status.message();
	const DecodedPng img = readPng(f.path / "relief.png"),
			 r16 = readPng(f.path / "relief16.png");
	ASSERT_TRUE(img.ok);
	ASSERT_TRUE(r16.ok);
	const int rows = f.file["image"]["height"].get<int>(),
		  width = f.file["image"]["width"].get<int>();
	const double scale = f.file["relief_colour_scale_mm"].get<double>();
	const double zero = f.file["relief16"]["zero_value"].get<double>();
	const double mmPerUnit = f.file["relief16"]["mm_per_unit"].get<double>();
	ASSERT_GT(scale, 0.0);
	const auto bar = colourBar(img, rows);
	ASSERT_GT(bar.size(), 100u);
	const PixelFrame px = frameOf(f.file);
	std::map<int, std::vector<double>> mm;
	size_t compared = 0, disagree = 0;
	for (int r = 0; r < rows; r += 2)
		for (int c = 0; c < width; c += 2) {
			const uint16_t v = r16.sample16(c, r);
			const int g = region(px.x(c), px.y(r), 1.0);
			if (g == 2 || v == 0)
				continue;
			const double shown
			    = (2.0 * alongBar(bar, img.pixel(c, r), true) - 1.0) * scale;
			mm[g].push_back(shown);
			compared++;
			disagree
			    += std::abs(shown - std::clamp((v - zero) * mmPerUnit, -scale, scale))
			    > 0.2 * scale;
		}
	for (auto &[g, v] : mm) {
		std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
		/* The colour bar ends at +-scale: beyond it the colour is the bar's end. */
		const double truth = std::clamp(g == 1 ? kBandMm
			: g == -1		       ? kGrooveMm
						       : 0.0,
		    -scale, scale);
		std::printf(
		    "relief.png region %+d: median %+.4f mm (truth %+.4f, scale %.4f), %zu px\n", g,
		    v[v.size() / 2], truth, scale, v.size());
		EXPECT_NEAR(v[v.size() / 2], truth, 0.1 * scale) << "region " << g;
	}
	ASSERT_EQ(mm.size(), 3u);
	std::printf("relief.png against relief16.png: %zu of %zu pixels differ by more than a "
		    "fifth of the scale\n",
	    disagree, compared);
	EXPECT_LT(disagree, compared / 100);
	/* Row by row over the band's columns: the mean red - blue. */
	const int c0 = px.col(kRadius * (kBandTh0 + 1.5) * M_PI / 180.0),
		  c1 = px.col(kRadius * (kBandTh1 - 1.5) * M_PI / 180.0);
	double bandLeast = 1e9, plainMost = -1e9;
	int bandRows = 0, plainRows = 0;
	for (int r = 0; r < rows; r++) {
		const double y = px.y(r);
		const bool inBand = y > kBandZ0 + 1.0 && y < kBandZ1 - 1.0;
		const bool plain
		    = (y > 8.0 && y < kBandZ0 - 2.0) || (y > kBandZ1 + 2.0 && y < 92.0);
		if (!inBand && !plain)
			continue;
		double redMinusBlue = 0.0;
		for (int c = c0; c <= c1; c++)
			redMinusBlue += double(img.pixel(c, r)[0]) - img.pixel(c, r)[2];
		redMinusBlue /= (c1 - c0 + 1);
		if (inBand) {
			bandLeast = std::min(bandLeast, redMinusBlue);
			bandRows++;
		} else {
			plainMost = std::max(plainMost, std::abs(redMinusBlue));
			plainRows++;
		}
	}
	std::printf("relief.png rows: red - blue at least %.1f in the band's %d rows, at most %.1f "
		    "in %d plain rows\n",
	    bandLeast, bandRows, plainMost, plainRows);
	EXPECT_GT(bandRows, 30);
	EXPECT_GT(plainRows, 200);
	EXPECT_GT(bandLeast, 60.0);
	EXPECT_LT(plainMost, 0.5 * bandLeast);
}

/* relief.png's colour bar should reach the decoration: a 0.5 mm band and a 0.3 mm groove on
 * 0.5 % of the wall must not saturate at a scale hundreds of times smaller than they are. */
TEST(UnfoldToFolderDirect, ReliefPngScaleReachesTheDecoration)
{
	const Folder &f = bandedFolder();
	ASSERT_TRUE(f.status.ok()) << f.status.message();
	const double scale = f.file["relief_colour_scale_mm"].get<double>();
	EXPECT_GE(scale, 0.25 * kBandMm);
	EXPECT_LE(scale, 2.0 * kBandMm);
}

/* sections.png: the grid's lines at the cylinder's columns x_j = R 2 pi j / cols and rows
 * y_i = H i / rows (within 2 px), dark; inside each cell one colour; neighbouring cells differ;
 * the prime meridian (x = 0) red. */
TEST(UnfoldToFolderDirect, SectionsPngHasACellColourEachAndTheGridAtItsColumns)
{
	const Folder &f = bandedFolder();
	ASSERT_TRUE(f.status.ok()) << f.status.message();
	const DecodedPng img = readPng(f.path / "sections.png");
	ASSERT_TRUE(img.ok);
	const PixelFrame px = frameOf(f.file);
	const int rows = f.file["rows"], cols = f.file["cols"];
	const double colMm = 2.0 * M_PI * kRadius / cols, rowMm = kHeight / rows;
	auto dark = [&](int c, int r) {
		const uint8_t *p = img.pixel(c, r);
		/* The grid is (40, 40, 40); the darkest cell colour, the palette's grey on an odd
		 * row in shade, is 150 x 0.75 x 0.7 = 79. */
		return p[0] < 72 && p[1] < 72 && p[2] < 72 && std::abs(p[0] - p[1]) < 20
		    && std::abs(p[1] - p[2]) < 20;
	};
	auto red = [&](int c, int r) {
		const uint8_t *p = img.pixel(c, r);
		return p[0] > 150 && p[1] < 90 && p[2] < 90;
	};
	/* Cell colours at the cells' centres (truth: the analytic grid), and the lines between. */
	std::map<std::pair<int, int>, std::array<int, 3>> colour;
	for (int i = 1; i < rows - 1; i++)
		for (int j = -cols / 2 + 1; j < cols / 2 - 1; j++) {
			const double xc = (j + 0.5) * colMm, yc = (i + 0.5) * rowMm;
			const int c = px.col(xc), r = px.row(yc);
			const uint8_t *p = img.pixel(c, r);
			colour[{i, j}] = {p[0], p[1], p[2]};
			/* One colour inside the cell (away from its lines and the band's shading).
			 */
			if (region(xc, yc, 3.0) == 0) {
				for (int dr = -5; dr <= 5; dr += 5)
					for (int dc = -8; dc <= 8; dc += 4)
						for (int ch = 0; ch < 3; ch++)
							ASSERT_NEAR(
							    img.pixel(c + dc, r + dr)[ch], p[ch], 4)
							    << i << "," << j;
			}
			/* The line on the cell's left (x_j) and below it (y_i): a dark pixel within
			 * 2 px. */
			if (j == 0)
				continue; // the meridian, drawn red over the grid
			bool vertical = false, horizontal = false;
			for (int d = -2; d <= 2; d++) {
				vertical |= dark(px.col(j * colMm) + d, r);
				horizontal |= dark(c, px.row(i * rowMm) + d);
			}
			EXPECT_TRUE(vertical)
			    << "no grid line at column " << j << " (x " << j * colMm << " mm)";
			EXPECT_TRUE(horizontal)
			    << "no grid line at row " << i << " (y " << i * rowMm << " mm)";
		}
	for (const auto &[ij, col] : colour) {
		const auto right = colour.find({ij.first, ij.second + 1}),
			   above = colour.find({ij.first + 1, ij.second});
		for (const auto &n : {right, above}) {
			if (n == colour.end())
				continue;
			int diff = 0;
			for (int ch = 0; ch < 3; ch++)
				diff += std::abs(col[ch] - n->second[ch]);
			EXPECT_GT(diff, 30) << "cells " << ij.first << "," << ij.second
					    << " and a neighbour share a colour";
		}
	}
	/* The prime meridian: red at x = 0 from the first row to the last. */
	for (double y = 3.0; y < kHeight - 3.0; y += 7.0) {
		bool found = false;
		for (int d = -2; d <= 2; d++)
			found |= red(px.col(0.0) + d, px.row(y));
		EXPECT_TRUE(found) << "no meridian at y " << y;
	}
	/* Halfway between two columns there is no line. */
	for (int k = 0; k < 20; k++)
		EXPECT_FALSE(dark(px.col(2.5 * colMm), px.row((k + 0.5) * rowMm)));
}

/* developed.ply: every kept point, its index the cloud's, at the cylinder's development
 * (R theta, z) within 0.2 mm, its relief within 0.02 mm of the truth away from the features'
 * flanks. */
TEST(UnfoldToFolderDirect, DevelopedPlyHoldsTheKeptPointsAtTheirDevelopment)
{
	const Folder &f = bandedFolder();
	ASSERT_TRUE(f.status.ok()) << f.status.message();
	std::ifstream in(f.path / "developed.ply", std::ios::binary);
	std::string line;
	size_t count = 0;
	std::vector<std::string> names;
	while (std::getline(in, line) && line != "end_header") {
		std::istringstream ss(line);
		std::string a, b, c;
		ss >> a >> b >> c;
		if (a == "element")
			count = std::stoul(c);
		if (a == "property") {
			names.push_back(c);
			ASSERT_TRUE(b == "float" || b == "uint") << line; // the cloud has no colour
		}
	}
	const std::vector<std::string> expected = {"x", "y", "z", "gamma", "relief", "index"};
	ASSERT_EQ(names, expected);
	EXPECT_EQ(count, f.file["points_kept"].get<size_t>());
	EXPECT_EQ(count, bandedCylinder().cloud.size()); // the filter keeps everything by default
	const auto &relic = bandedCylinder();
	double worstXy = 0.0, worstRelief = 0.0;
	std::vector<bool> seen(relic.cloud.size(), false);
	for (size_t k = 0; k < count; k++) {
		float v[5];
		uint32_t index;
		in.read(reinterpret_cast<char *>(v), sizeof(v));
		in.read(reinterpret_cast<char *>(&index), 4);
		ASSERT_TRUE(in) << "short file at vertex " << k;
		ASSERT_LT(index, relic.cloud.size());
		EXPECT_FALSE(seen[index]);
		seen[index] = true;
		const double th = relic.theta[index];
		if (std::abs(th) < 170.0 * M_PI / 180.0)
			worstXy = std::max(
			    worstXy, std::hypot(v[0] - kRadius * th, v[1] - relic.z[index]));
		if (region(kRadius * th, relic.z[index], 0.6) != 2)
			worstRelief = std::max(worstRelief, std::abs(v[4] - relic.relief[index]));
	}
	std::printf("developed.ply: %zu points, worst xy %.3f mm, worst relief %.3f mm\n", count,
	    worstXy, worstRelief);
	EXPECT_LT(worstXy, 0.2);
	EXPECT_LT(worstRelief, 0.02);
}

namespace
{

/* A cone, 55 mm at the foot to 25 mm at 120 mm: r'(z) = -1/4, so along its meridian r'(s) =
 * -0.25 / sqrt(1.0625); the paper's map keeps the rows, a meridian at angle theta develops to
 * (r(s) theta, s) and is stretched by sqrt(1 + (r'(s) theta)^2). */
constexpr double kConeH = 120.0, kConeSlope = -0.25;

double coneRadius(double z)
{
	return 55.0 + kConeSlope * z;
}

const cloud::SyntheticRelic &cone()
{
	static const cloud::SyntheticRelic relic = relicscan::test::makeRelic(
	    {.radius = coneRadius, .heightMm = kConeH, .points = 150000});
	return relic;
}

struct Written {
	relicscan::test::TempDir dir;
	UnfoldOptions options;
	UnfoldResult result;
	RasterResult raster;
	nlohmann::json summary;
	std::vector<std::string> handed;
	std::vector<uint32_t> sourceIndex;
	Status status;
};

/* The cone by writeUnfoldOutputs, with a source index (k -> 1000 + 3 k) and a context. */
const Written &writtenCone()
{
	static Written *w = [] {
		auto *out = new Written;
		out->options.axis.mode = AxisMode::GivenZ;
		out->result = unfoldCloud(cone().cloud, out->options);
		EXPECT_TRUE(out->result.status.ok()) << out->result.status.message();
		for (size_t k = 0; k < cone().cloud.size(); k++)
			out->sourceIndex.push_back(static_cast<uint32_t>(1000 + 3 * k));
		OutputContext ctx;
		ctx.input = "cone.obj";
		ctx.pointsIn = cone().cloud.size() + 7;
		ctx.sourceIndex = &out->sourceIndex;
		ctx.timingsMs["read"] = 12.5;
		RasterOptions ro;
		ro.targetWidthPx = 1200;
		ro.onImage
		    = [out](const char *name, ImageView, double) { out->handed.push_back(name); };
		out->status = writeUnfoldOutputs(out->dir.path(), cone().cloud, out->options,
		    out->result, ro, ctx, &out->summary, &out->raster);
		return out;
	}();
	return *w;
}

} // namespace

/* Each PNG file is the image writeUnfoldOutputs hands back, pixel for pixel, and each was handed
 * to onImage once; developed.ply's index is the context's source index. */
TEST(WriteUnfoldOutputsDirect, TheFilesAreTheImagesAndTheIndexTheSources)
{
	const Written &w = writtenCone();
	ASSERT_TRUE(w.status.ok()) << w.status.message();
	const std::pair<const char *, const Image *> images[]
	    = {{"unfolded.png", &w.raster.unfolded}, {"relief.png", &w.raster.relief},
		{"relief16.png", &w.raster.relief16}, {"sections.png", &w.raster.sections},
		{"distortion.png", &w.raster.distortion}};
	for (const auto &[name, image] : images) {
		const DecodedPng d = readPng(w.dir.path() / name);
		ASSERT_TRUE(d.ok) << name;
		EXPECT_EQ(d.width, image->width) << name;
		EXPECT_EQ(d.height, image->height) << name;
		EXPECT_EQ(d.bits, image->bits) << name;
		EXPECT_TRUE(d.data == image->data)
		    << name << ": the file's pixels are not the image's";
		EXPECT_EQ(std::count(w.handed.begin(), w.handed.end(), std::string(name)), 1)
		    << name;
	}
	EXPECT_NEAR(w.raster.width, 1200, 2); // about targetWidthPx
	/* The metadata file is the summary. */
	std::ifstream in(w.dir.path() / "metadata.json");
	EXPECT_EQ(nlohmann::json::parse(in), w.summary);
	EXPECT_EQ(w.summary["input"], "cone.obj");
	EXPECT_EQ(w.summary["points_in"], cone().cloud.size() + 7);
	EXPECT_EQ(w.summary["timings_ms"]["read"], 12.5);
	EXPECT_TRUE(w.summary["timings_ms"].contains("write"));
	/* developed.ply: vertex k (all are kept) is point k's developed x, y, D, gamma, relief, and
	 * its index is 1000 + 3 k. */
	ASSERT_EQ(w.result.pointsKept, cone().cloud.size());
	std::ifstream ply(w.dir.path() / "developed.ply", std::ios::binary);
	std::string line;
	while (std::getline(ply, line) && line != "end_header") { }
	size_t wrong = 0;
	for (size_t k = 0; k < cone().cloud.size(); k++) {
		float v[5];
		uint32_t index;
		ply.read(reinterpret_cast<char *>(v), sizeof(v));
		ply.read(reinterpret_cast<char *>(&index), 4);
		ASSERT_TRUE(ply) << "short file at vertex " << k;
		wrong += index != 1000 + 3 * k || v[0] != w.result.x[k] || v[1] != w.result.y[k]
		    || v[2] != w.result.d[k] || v[3] != w.result.gamma[k]
		    || v[4] != w.result.relief[k];
	}
	EXPECT_EQ(wrong, 0u);
	ply.peek();
	EXPECT_TRUE(ply.eof()) << "bytes after the last vertex";
}

/* distortion.png read through its colour bar (0 .. 5 % stretch): in the meridian panel each cell
 * shows sqrt(1 + (r'(s) theta_mid)^2) - 1 within 0.2 % (white at the prime meridian), and the
 * row panel is white over the whole relic (the paper's map keeps the rows). */
TEST(WriteUnfoldOutputsDirect, DistortionPngShowsTheConesMeridianStretch)
{
	const Written &w = writtenCone();
	ASSERT_TRUE(w.status.ok()) << w.status.message();
	const DecodedPng img = readPng(w.dir.path() / "distortion.png");
	ASSERT_TRUE(img.ok);
	const int W = w.raster.width, H = w.raster.height, pw = std::max(1, W / 2),
		  ph = std::max(1, H / 2);
	ASSERT_EQ(img.width, std::max(2 * pw + 8, 360));
	const auto bar = colourBar(img, ph + 22);
	ASSERT_GT(bar.size(), 100u);
	const PixelFrame px {w.raster.x0, w.raster.y0, w.raster.mmPerPx};
	const double drds = kConeSlope / std::sqrt(1.0 + kConeSlope * kConeSlope);
	const int cols = w.result.cols;
	const double dTheta = 2.0 * M_PI / cols;
	size_t checked = 0, nearMeridian = 0, saturated = 0;
	double worst = 0.0;
	for (int r = 0; r < ph; r += 3)
		for (int c = 0; c < pw; c += 3) {
			/* The canvas pixel the panels show here, and where it lies on the cone. */
			const double x = px.x(std::min(2 * c, W - 1)),
				     s = px.y(std::min(2 * r, H - 1));
			const double z = s
			    / std::sqrt(
				1.0 + kConeSlope * kConeSlope); // s: the arc up the meridian
			if (z < 4.0 || z > kConeH - 4.0)
				continue;
			const double theta = x / coneRadius(z);
			const double f
			    = std::abs(theta) / dTheta; // the cell's column, from the meridian
			if (std::abs(theta) > M_PI - dTheta || f - std::floor(f) < 0.15
			    || f - std::floor(f) > 0.85)
				continue;
			const double mid = (std::floor(f) + 0.5) * dTheta;
			const double truth = std::min(
			    1.0, (std::sqrt(1.0 + drds * drds * mid * mid) - 1.0) / 0.05);
			const double shown = alongBar(bar, img.pixel(pw + 8 + c, r + 22), false);
			const double row = alongBar(bar, img.pixel(c, r + 22), false);
			EXPECT_LT(row, 0.02) << "row stretch at theta " << theta * 180 / M_PI;
			if (truth < 0.98) {
				worst = std::max(worst, std::abs(shown - truth));
				checked++;
			} else {
				EXPECT_GT(shown, 0.96) << "theta " << theta * 180 / M_PI;
				saturated++;
			}
			nearMeridian += std::abs(theta) < dTheta;
		}
	std::printf("distortion.png: %zu pixels checked (%zu by the meridian, %zu saturated), "
		    "worst %.4f of the bar (%.3f %%)\n",
	    checked, nearMeridian, saturated, worst, worst * 5.0);
	EXPECT_GT(checked, 500u);
	EXPECT_GT(nearMeridian, 100u);
	EXPECT_GT(saturated, 500u);
	EXPECT_LT(worst, 0.04); // 0.2 % stretch
}

/* unfoldMetadata says what it is given: the context's counts and mesh, the result's grid (the
 * developed control points right of the seam, left after it), the raster's frame and scales, the
 * timings of all three. */
TEST(UnfoldMetadataDirect, SaysWhatItIsGiven)
{
	const Written &w = writtenCone();
	ASSERT_TRUE(w.status.ok()) << w.status.message();
	OutputContext ctx;
	ctx.input = "mesh.ply";
	ctx.pointsIn = 4242;
	ctx.meshSampled = true;
	ctx.meshVertices = 1234;
	ctx.meshTriangles = 2400;
	ctx.meshAreaMm2 = 36000.5;
	ctx.meshDensityPerMm2 = 4.5;
	ctx.timingsMs["read"] = 3.0;
	UnfoldOptions o = w.options;
	o.rotateDeg = 12.5;
	o.filterLo = 0.1;
	o.filterHi = 0.9;
	const nlohmann::json m = unfoldMetadata(o, w.result, w.raster, ctx);
	const UnfoldResult &r = w.result;
	EXPECT_EQ(m["input"], "mesh.ply");
	EXPECT_EQ(m["points_in"], 4242);
	EXPECT_EQ(m["points_kept"], r.pointsKept);
	EXPECT_EQ(m["index_refers_to"], "mesh samples");
	EXPECT_EQ(m["mesh"]["vertices"], 1234);
	EXPECT_EQ(m["mesh"]["triangles"], 2400);
	EXPECT_EQ(m["mesh"]["area_mm2"], 36000.5);
	EXPECT_EQ(m["mesh"]["samples_per_mm2"], 4.5);
	EXPECT_EQ(m["rotate_deg"], 12.5);
	EXPECT_EQ(m["filter"], nlohmann::json::array({0.1, 0.9}));
	EXPECT_EQ(m["axis"]["mode"], "z");
	EXPECT_EQ(m["split"], splitModeName(r.split));
	EXPECT_EQ(m["split_asked"], "auto");
	EXPECT_EQ(m["method"], "paper");
	EXPECT_EQ(m["guide"], "axis");
	EXPECT_EQ(m["max_abs_relief_mm"], r.maxAbsRelief);
	EXPECT_EQ(m["gamma_dmax_mm"], r.gammaDmaxMm);
	EXPECT_EQ(m["mm_per_px"], w.raster.mmPerPx);
	EXPECT_EQ(m["image"]["width"], w.raster.width);
	EXPECT_EQ(m["image"]["x0"], w.raster.x0);
	EXPECT_EQ(m["relief16"]["mm_per_unit"], w.raster.relief16MmPerUnit);
	EXPECT_EQ(m["relief16"]["zero_value"], w.raster.relief16Zero);
	EXPECT_EQ(m["relief_colour_scale_mm"], w.raster.reliefScaleMm);
	EXPECT_FALSE(m.contains("base_image")); // the cone has no base
	EXPECT_EQ(m["distortion"]["meridian_max"], r.distortionSummary.meridianMax);
	/* The grid, node by node. */
	ASSERT_EQ(m["control_points"].size(), static_cast<size_t>(r.rows + 1));
	ASSERT_EQ(m["developed_control_points"].size(), static_cast<size_t>(r.rows + 1));
	const int stride = r.cols + 1;
	for (int i = 0; i <= r.rows; i++) {
		ASSERT_EQ(m["control_points"][i].size(), static_cast<size_t>(stride));
		for (int j = 0; j <= r.cols; j++) {
			const Eigen::Vector3d &p = r.controlPoints[i * stride + j];
			EXPECT_EQ(m["control_points"][i][j],
			    nlohmann::json::array({p.x(), p.y(), p.z()}));
			const Eigen::Vector2d &d = j <= r.seamColumn
			    ? r.developedControlPoints[i * stride + j]
			    : r.developedControlPointsLeft[i * stride + j];
			EXPECT_EQ(m["developed_control_points"][i][j],
			    nlohmann::json::array({d.x(), d.y()}));
		}
		const Eigen::Vector2d &l = r.developedControlPointsLeft[i * stride + r.seamColumn];
		EXPECT_EQ(m["developed_seam_left"][i], nlohmann::json::array({l.x(), l.y()}));
	}
	EXPECT_EQ(m["seam_column"], r.seamColumn);
	/* The timings of the context, the result and the raster. */
	EXPECT_EQ(m["timings_ms"]["read"], 3.0);
	for (const auto &[k, v] : r.timingsMs)
		EXPECT_EQ(m["timings_ms"][k], v) << k;
	for (const auto &[k, v] : w.raster.timingsMs)
		EXPECT_EQ(m["timings_ms"][k], v) << k;
	/* Not a mesh: no mesh block, the index numbers the input's points. */
	ctx.meshSampled = false;
	const nlohmann::json plain = unfoldMetadata(o, w.result, w.raster, ctx);
	EXPECT_FALSE(plain.contains("mesh"));
	EXPECT_EQ(plain["index_refers_to"], "input points");
}
