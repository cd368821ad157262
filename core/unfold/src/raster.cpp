#include "relicscan/unfold/raster.h"

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <memory>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/parallel.h"
#include "counting_sort.h"
#include "robust.h"

namespace relicscan::unfold {


namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0)
{
	return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/* A cv::Mat over an Image's pixels (no copy). */
cv::Mat wrap(Image &img)
{
	return cv::Mat(img.height, img.width, CV_MAKETYPE(img.bits == 16 ? CV_16U : CV_8U, img.channels),
		       img.data.data());
}

/* Diverging blue - white - red for t in [-1, 1], as RGB. */
cv::Vec3f diverging(float t)
{
	t = std::clamp(t, -1.0f, 1.0f);
	const cv::Vec3f white(247, 247, 247), blue(33, 102, 172), red(178, 24, 43);
	return t < 0 ? white + (-t) * (blue - white) : white + t * (red - white);
}

/* Sequential ramp (dark blue - yellow) for t in [0, 1], as RGB. */
cv::Vec3f sequential(float t)
{
	t = std::clamp(t, 0.0f, 1.0f);
	static const cv::Vec3f stops[] = {{255, 255, 255}, {254, 224, 139}, {244, 109, 67},
					  {165, 0, 38}, {60, 0, 30}};
	const float f = t * 4.0f;
	const int k = std::min(3, static_cast<int>(f));
	return stops[k] + (f - k) * (stops[k + 1] - stops[k]);
}

double niceLength(double maxMm)
{
	double p = std::pow(10.0, std::floor(std::log10(std::max(maxMm, 1e-6))));
	for (double m : {5.0, 2.0, 1.0})
		if (m * p <= maxMm)
			return m * p;
	return p;
}

void putLabel(cv::Mat &img, const std::string &text, cv::Point at, double scale = 0.45)
{
	cv::putText(img, text, at, cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(30, 30, 30), 1, cv::LINE_AA);
}

std::string fmt(const char *f, double v)
{
	char buf[64];
	std::snprintf(buf, sizeof(buf), f, v);
	return buf;
}

constexpr int kLegendStrip = 64;

/* fn(row) for every row in [0, h), on all cores. */
template<typename Fn>
void forRows(int h, const Fn &fn)
{
	cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &rows) {
		for (int r = rows.start; r < rows.end; r++)
			fn(r);
	});
}

/* Round to nearest for values >= 0 (no libm call per pixel). */
inline long roundPositive(double v)
{
	return static_cast<long>(v + 0.5);
}

/* o[c] = in[c] + in[c + 1] + ... + in[c + 2R], added in that order, in one pass (a pass per term
 * stored and reloaded o each time: the same sums, twice the memory traffic); R known at compile
 * time for the usual footprints so that the terms unroll and the columns vectorise. */
template<int kR>
void boxAlongRowFixed(const float *__restrict in, float *__restrict o, int w)
{
	for (int c = 0; c < w; c++) {
		float acc = in[c];
#pragma GCC unroll 16
		for (int e = 1; e <= 2 * kR; e++)
			acc += in[c + e];
		o[c] = acc;
	}
}

void boxAlongRow(const float *in, float *o, int w, int R)
{
	switch (R) {
	case 1:
		return boxAlongRowFixed<1>(in, o, w);
	case 2:
		return boxAlongRowFixed<2>(in, o, w);
	case 3:
		return boxAlongRowFixed<3>(in, o, w);
	case 4:
		return boxAlongRowFixed<4>(in, o, w);
	default:
		for (int c = 0; c < w; c++) {
			float acc = in[c];
			for (int e = 1; e <= 2 * R; e++)
				acc += in[c + e];
			o[c] = acc;
		}
	}
}

/* o[c] = the sum of count rows (stride apart from first) at column c, added from the first row
 * down, in one pass (as boxAlongRow). */
template<int kCount>
void boxDownColumnsFixed(const float *__restrict first, size_t stride, float *__restrict o, int w)
{
	for (int c = 0; c < w; c++) {
		float acc = first[c];
#pragma GCC unroll 16
		for (int t = 1; t < kCount; t++)
			acc += first[t * stride + c];
		o[c] = acc;
	}
}

void boxDownColumns(const float *first, size_t stride, int count, float *o, int w)
{
	switch (count) {
	case 3:
		return boxDownColumnsFixed<3>(first, stride, o, w);
	case 5:
		return boxDownColumnsFixed<5>(first, stride, o, w);
	case 7:
		return boxDownColumnsFixed<7>(first, stride, o, w);
	case 9:
		return boxDownColumnsFixed<9>(first, stride, o, w);
	default:
		for (int c = 0; c < w; c++) {
			float acc = first[c];
			for (int t = 1; t < count; t++)
				acc += first[t * stride + c];
			o[c] = acc;
		}
	}
}

/* An image with room for a legend strip below. */
Image makeLegendImage(int width, int height)
{
	return makeImage(std::max(width, 360), height + kLegendStrip, 3, 8, 255);
}

/* The legend strip under the first imageRows rows: a colour bar and a scale bar. */
void drawLegend(cv::Mat &out, int imageRows, double mmPerPx, const std::function<cv::Vec3f(float)> &ramp,
		const std::string &lo, const std::string &mid, const std::string &hi)
{
	const int barW = std::min(256, out.cols / 3), barX = 12, barY = imageRows + 14;
	for (int x = 0; x < barW; x++) {
		const cv::Vec3f c = ramp(static_cast<float>(x) / (barW - 1));
		cv::line(out, {barX + x, barY}, {barX + x, barY + 14}, cv::Scalar(c[0], c[1], c[2]));
	}
	cv::rectangle(out, {barX - 1, barY - 1}, {barX + barW, barY + 15}, cv::Scalar(60, 60, 60));
	putLabel(out, lo, {barX, barY + 32});
	putLabel(out, mid, {barX + barW / 2 - 8, barY + 32});
	putLabel(out, hi, {barX + barW - 50, barY + 32});
	const double widthMm = out.cols * mmPerPx;
	const double len = niceLength(0.25 * widthMm);
	const int lenPx = static_cast<int>(std::round(len / mmPerPx));
	const int sx = out.cols - lenPx - 16, sy = barY + 7;
	if (sx > barX + barW + 60) {
		cv::rectangle(out, {sx, sy - 3}, {sx + lenPx, sy + 3}, cv::Scalar(20, 20, 20), cv::FILLED);
		putLabel(out, fmt(len >= 1 ? "%.0f mm" : "%.1f mm", len), {sx, sy + 25});
	}
}

} // namespace

const char *reliefSourceName(ReliefSource source)
{
	return source == ReliefSource::Smooth ? "smooth" : "patch";
}

namespace {

/* base.png: the base's points splatted looking along the axis from below (each point to its
 * pixel, the mean of its colour or relief), holes up to 2 px closed, hill-shaded relief where
 * the cloud has no colour, and a scale bar in the strip below. */
void drawBase(const cloud::PointCloud &cloud, const UnfoldResult &u, double S, RasterResult &res)
{
	const size_t m = u.baseIndex.size();
	float xmin = HUGE_VALF, xmax = -HUGE_VALF, ymin = HUGE_VALF, ymax = -HUGE_VALF;
	for (size_t k = 0; k < m; k++) {
		xmin = std::min(xmin, u.baseX[k]);
		xmax = std::max(xmax, u.baseX[k]);
		ymin = std::min(ymin, u.baseY[k]);
		ymax = std::max(ymax, u.baseY[k]);
	}
	const int w = static_cast<int>(std::ceil((xmax - xmin) / S)) + 1, h = static_cast<int>(std::ceil((ymax - ymin) / S)) + 1;
	if (w <= 0 || h <= 0 || w > 20000 || h > 20000)
		return;
	res.baseX0 = xmin;
	res.baseY0 = ymin;
	const bool colour = cloud.hasColors() && cloud.size() == u.x.size();
	cv::Mat sums(h, w, CV_32FC2, cv::Scalar::all(0));
	for (size_t k = 0; k < m; k++) {
		const int c = std::min(w - 1, static_cast<int>((u.baseX[k] - xmin) / S));
		const int r = std::min(h - 1, static_cast<int>((u.baseY[k] - ymin) / S));
		const uint32_t i = u.baseIndex[k];
		cv::Vec2f &px = sums.at<cv::Vec2f>(r, c);
		px[0] += 1.0f;
		px[1] += u.relief[i];
	}
	cv::Mat mask(h, w, CV_8U), d(h, w, CV_32F, cv::Scalar(0)), rgb(h, w, CV_8UC3, cv::Scalar::all(255));
	std::vector<cv::Vec3f> colourSum(colour ? static_cast<size_t>(w) * h : 0, cv::Vec3f(0, 0, 0));
	if (colour)
		for (size_t k = 0; k < m; k++) {
			const int c = std::min(w - 1, static_cast<int>((u.baseX[k] - xmin) / S));
			const int r = std::min(h - 1, static_cast<int>((u.baseY[k] - ymin) / S));
			const auto &cc = cloud.colors[u.baseIndex[k]];
			colourSum[static_cast<size_t>(r) * w + c] += cv::Vec3f(cc[0], cc[1], cc[2]);
		}
	for (int r = 0; r < h; r++)
		for (int c = 0; c < w; c++) {
			const cv::Vec2f &px = sums.at<cv::Vec2f>(r, c);
			mask.at<uint8_t>(r, c) = px[0] > 0 ? 255 : 0;
			if (px[0] > 0) {
				d.at<float>(r, c) = px[1] / px[0];
				if (colour) {
					const cv::Vec3f v = colourSum[static_cast<size_t>(r) * w + c] / px[0];
					rgb.at<cv::Vec3b>(r, c) = cv::Vec3b(cv::saturate_cast<uint8_t>(v[0]), cv::saturate_cast<uint8_t>(v[1]),
									    cv::saturate_cast<uint8_t>(v[2]));
				}
			}
		}
	/* Holes up to 2 px: the closing of the mask, filled with the mean of the drawn pixels near. */
	cv::Mat filled;
	cv::morphologyEx(mask, filled, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5}));
	for (int r = 0; r < h; r++)
		for (int c = 0; c < w; c++) {
			if (!filled.at<uint8_t>(r, c) || mask.at<uint8_t>(r, c))
				continue;
			double sd = 0;
			cv::Vec3d sc(0, 0, 0);
			int cnt = 0;
			for (int q = std::max(0, r - 2); q <= std::min(h - 1, r + 2); q++)
				for (int e = std::max(0, c - 2); e <= std::min(w - 1, c + 2); e++)
					if (mask.at<uint8_t>(q, e)) {
						sd += d.at<float>(q, e);
						const cv::Vec3b &v = rgb.at<cv::Vec3b>(q, e);
						sc += cv::Vec3d(v[0], v[1], v[2]);
						cnt++;
					}
			if (cnt == 0) {
				filled.at<uint8_t>(r, c) = 0;
				continue;
			}
			d.at<float>(r, c) = static_cast<float>(sd / cnt);
			if (colour)
				rgb.at<cv::Vec3b>(r, c) = cv::Vec3b(cv::saturate_cast<uint8_t>(sc[0] / cnt), cv::saturate_cast<uint8_t>(sc[1] / cnt),
								    cv::saturate_cast<uint8_t>(sc[2] / cnt));
		}
	res.base = makeLegendImage(w, h);
	cv::Mat out = wrap(res.base);
	const cv::Vec3f L = cv::normalize(cv::Vec3f(-1.0f, -1.0f, 1.4142f));
	for (int r = 0; r < h; r++)
		for (int c = 0; c < w; c++) {
			if (!filled.at<uint8_t>(r, c))
				continue;
			cv::Vec3b v;
			if (colour) {
				v = rgb.at<cv::Vec3b>(r, c);
			} else {
				const float gx = (d.at<float>(r, std::min(c + 1, w - 1)) - d.at<float>(r, std::max(c - 1, 0))) / float(2 * S);
				const float gy = (d.at<float>(std::min(r + 1, h - 1), c) - d.at<float>(std::max(r - 1, 0), c)) / float(2 * S);
				const float nx = -3.0f * gx, ny = -3.0f * gy, inv = 1.0f / std::sqrt(nx * nx + ny * ny + 1.0f);
				const float sh = std::max(0.0f, (nx * L[0] + ny * L[1] + L[2]) * inv);
				const uint8_t g = cv::saturate_cast<uint8_t>(40 + 215 * sh);
				v = cv::Vec3b(g, g, g);
			}
			out.at<cv::Vec3b>(r, c) = v;
		}
	const double len = niceLength(0.25 * out.cols * S);
	const int lenPx = static_cast<int>(std::round(len / S));
	const int sx = 16, sy = h + 20;
	cv::rectangle(out, {sx, sy - 3}, {sx + lenPx, sy + 3}, cv::Scalar(20, 20, 20), cv::FILLED);
	putLabel(out, fmt(len >= 1 ? "%.0f mm" : "%.1f mm", len), {sx, sy + 25});
	putLabel(out, "base, seen from below", {std::min(sx + lenPx + 30, std::max(out.cols - 200, 0)), sy + 5});
}

} // namespace

RasterResult renderImages(const cloud::PointCloud &cloud, const UnfoldResult &u, const RasterOptions &options)
{
	RasterResult res;
	auto t0 = Clock::now();
	const size_t n = u.x.size();
	/* The relief drawn: to the smooth surface, or the paper's D to the patches. */
	const bool smooth = options.reliefSource == ReliefSource::Smooth && u.relief.size() == n;
	const std::vector<float> &relief = smooth ? u.relief : u.d;
	res.reliefSource = smooth ? ReliefSource::Smooth : ReliefSource::Patch;
	/* The kept points' extent: per chunk on all cores, branch-free so that it vectorises. */
	std::vector<std::array<float, 4>> extent(chunkCount(n, kPointChunk)); // -xmin, xmax, -ymin, ymax
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		float nx = -HUGE_VALF, px = -HUGE_VALF, ny = -HUGE_VALF, py = -HUGE_VALF;
		for (size_t k = begin; k < end; k++) {
			const float keep = u.kept[k] ? 0.0f : -HUGE_VALF;
			nx = std::max(nx, keep - u.x[k]);
			px = std::max(px, keep + u.x[k]);
			ny = std::max(ny, keep - u.y[k]);
			py = std::max(py, keep + u.y[k]);
		}
		extent[ch] = {nx, px, ny, py};
	});
	double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
	for (const auto &e : extent) {
		if (!(e[1] > -HUGE_VALF))
			continue; // no kept point in the chunk
		xmin = std::min<double>(xmin, -e[0]);
		xmax = std::max<double>(xmax, e[1]);
		ymin = std::min<double>(ymin, -e[2]);
		ymax = std::max<double>(ymax, e[3]);
	}
	if (!(xmax >= xmin)) {
		res.status = {StatusCode::TooFewPoints, "no point passes the filter: nothing to draw"};
		return res;
	}
	double S = options.mmPerPx;
	if (!(S > 0) && options.dpi > 0)
		S = 25.4 / options.dpi;
	if (!(S > 0))
		S = std::max(xmax - xmin, ymax - ymin) > 0 ? (xmax - xmin) / options.targetWidthPx : 0.1;
	if (!(S > 0))
		S = 0.1;
	const double W = std::ceil((xmax - xmin) / S) + 1, H = std::ceil((ymax - ymin) / S) + 1;
	const double maxSide = std::min(options.maxSidePx, 65535); // rows and columns fit 16 bits
	if (W > maxSide || H > maxSide) {
		res.status = {StatusCode::InvalidArgument,
			      fmt("the image would be %.0f", W) + fmt(" x %.0f px; choose a larger pixel size", H)};
		return res;
	}
	const int w = static_cast<int>(W), h = static_cast<int>(H);
	res.mmPerPx = S;
	res.dpi = 25.4 / S;
	res.width = w;
	res.height = h;
	res.x0 = xmin;
	res.y0 = ymax; // the top edge at the highest point

	/* Splat: each kept point adds to its own pixel; a point also covers a disc about its
	 * spacing wide, weighing 0.15 there (a separable box of the sums). Points far off the
	 * surface (lids, an inner wall, outliers) weigh little where they overlap it. */
	const bool colour = cloud.hasColors() && cloud.size() == n;
	std::vector<double> dSample;
	for (size_t k = 0; k < n; k += std::max<size_t>(1, n / 20000))
		if (u.kept[k])
			dSample.push_back(relief[k]);
	auto middle = [](std::vector<double> &v) {
		selectInPlace(v.data(), v.size(), v.size() / 2);
		return v[v.size() / 2];
	};
	const double dMedian = dSample.empty() ? 0.0 : middle(dSample);
	std::vector<double> dev;
	for (double v : dSample)
		dev.push_back(std::abs(v - dMedian));
	const double dScale = dev.empty() ? 0.0 : 1.4826 * middle(dev);
	const float softD = static_cast<float>(3.0 * dScale + 0.05);
	const int rad = static_cast<int>(std::floor(std::clamp(0.9 * u.pointSpacingMm / S, 0.0, 4.0)));

	const size_t npx = static_cast<size_t>(w) * h;
	const bool needCells = options.sections || options.distortion;
	const int R = std::max(rad, std::max(options.holeFillPx, 0));
	/* The image is drawn in tiles of rows, each on one core with its own sums (a few MiB that
	 * stay in cache, rather than 20 bytes per pixel of fresh memory hit at random): the kept
	 * points are first sorted into the tiles by a counting sort that keeps their order. */
	const int tileRows = std::max(32, R);
	const int tiles = (h + tileRows - 1) / tileRows;
	const float invS = static_cast<float>(1.0 / S);
	const float fmed = static_cast<float>(dMedian);
	/* What a point brings to its pixel, copied in the sort so that each tile reads its points in
	 * one sequential run. */
	struct Hit {
		uint16_t row, col;
		float d;
		int32_t cell;
		uint8_t r, g, b, pad;
	};
	static_assert(sizeof(Hit) == 16);
	auto rowOf = [&](size_t k) { return std::min(h - 1, static_cast<int>((ymax - u.y[k]) * invS)); };
	auto colOf = [&](size_t k) { return std::min(w - 1, static_cast<int>((u.x[k] - xmin) * invS)); };
	/* Not cleared first (10 MiB for the bench jar): the sort writes every entry. */
	std::unique_ptr<Hit[]> hits(new Hit[static_cast<size_t>(std::count(u.kept.begin(), u.kept.end(), uint8_t(1)))]);
	/* Each row's tile from a table (a division per point otherwise, twice). */
	std::vector<int> tileOfRow(h);
	for (int r = 0; r < h; r++)
		tileOfRow[r] = r / tileRows;
	const std::vector<uint32_t> tileStart = countingSort(
		n, tiles, [&](size_t k) { return u.kept[k] ? tileOfRow[rowOf(k)] : -1; },
		[&](size_t k, uint32_t at) {
			const int r = rowOf(k), c = colOf(k);
			Hit &hit = hits[at];
			hit = {static_cast<uint16_t>(r), static_cast<uint16_t>(c), relief[k], u.cell[k], 0, 0, 0, 0};
			if (colour) {
				hit.r = cloud.colors[k][0];
				hit.g = cloud.colors[k][1];
				hit.b = cloud.colors[k][2];
			}
		});

	/* Per tile: its sums (with R rows above and below), then one pass over them gives each
	 * pixel its value: with a footprint (rad > 0) its own sum blended with 0.15 of the box sum
	 * of radius R about it, drawn where the blend has weight; without one its own sum where it
	 * holds a point, else the box sum (a hole candidate). The box is separable: sums along the
	 * rows, then down the columns (see the planes below). Out: D per pixel, the
	 * colour straight into unfolded.png, the drawn mask, and each pixel's cell (the last point's
	 * in input order, when the sections or distortion are drawn). */
	cv::Mat mask(h, w, CV_8U), dImg(h, w, CV_32F);
	res.unfolded = makeImage(w, h, 3, 8, 255);
	uint8_t *rgb = res.unfolded.data.data();
	uint8_t *maskp = mask.ptr<uint8_t>();
	float *dOut = dImg.ptr<float>();
	std::unique_ptr<int32_t[]> cellBuf(needCells ? new int32_t[npx] : nullptr);
	int32_t *cells = cellBuf.get();
	/* Undrawn pixels that have a box sum all the same (no footprint: hole candidates). */
	std::vector<uint8_t> candidate(rad > 0 ? 0 : npx, 0);
	auto emit = [&](size_t p, float vw, float vd, float vr, float vg, float vb, bool drawn) {
		maskp[p] = drawn ? 255 : 0;
		if (vw > 1e-6f) {
			if (!drawn && rad == 0)
				candidate[p] = 1;
			const float inv = 1.0f / vw;
			dOut[p] = vd * inv;
			if (colour) {
				rgb[3 * p] = cv::saturate_cast<uint8_t>(vr * inv);
				rgb[3 * p + 1] = cv::saturate_cast<uint8_t>(vg * inv);
				rgb[3 * p + 2] = cv::saturate_cast<uint8_t>(vb * inv);
			}
		} else {
			dOut[p] = 0.0f;
		}
	};
	/* The sums in planes (weight, weight x D, and the colour's), float: the box sums are
	 * straight sums of (2R + 1) values along the row then (2R + 1) rows, so nothing drifts and
	 * no pixel without a point in reach gets a weight; the loops vectorise. */
	const int planes = colour ? 5 : 2;
	const int pw = w + 2 * R; // a row of sums with R zero columns each side
	cv::parallel_for_(cv::Range(0, tiles), [&](const cv::Range &tr) {
		const int maxRows = tileRows + 2 * R;
		const size_t sumPlane = static_cast<size_t>(maxRows) * pw, rowPlane = static_cast<size_t>(maxRows) * w;
		/* Not cleared here (3 MiB a call on the bench jar): each tile clears the rows of sums it
		 * uses, and the row and box sums are written before they are read. */
		std::unique_ptr<float[]> sums(new float[planes * sumPlane]);
		std::unique_ptr<float[]> rowSums(new float[R > 0 ? planes * rowPlane : 0]);
		std::unique_ptr<float[]> box(new float[R > 0 ? static_cast<size_t>(planes) * w : 0]);
		for (int t = tr.start; t < tr.end; t++) {
			const int r0 = t * tileRows, r1 = std::min(h, r0 + tileRows);
			const int a0 = std::max(0, r0 - R), a1 = std::min(h, r1 + R); // rows of sums needed
			for (int k = 0; k < planes; k++)
				std::fill_n(sums.get() + k * sumPlane, static_cast<size_t>(a1 - a0) * pw, 0.0f);
			if (cells)
				std::fill(cells + static_cast<size_t>(r0) * w, cells + static_cast<size_t>(r1) * w, -1);
			/* Plane k, row q (a0 <= q < a1), column 0. */
			auto sumRow = [&](int k, int q) { return &sums[k * sumPlane + static_cast<size_t>(q - a0) * pw + R]; };
			for (int s = std::max(0, a0 / tileRows); s <= std::min(tiles - 1, (a1 - 1) / tileRows); s++)
				for (uint32_t e = tileStart[s]; e < tileStart[s + 1]; e++) {
					const Hit &hit = hits[e];
					const int r = hit.row;
					if (r < a0 || r >= a1)
						continue;
					const float dd = (hit.d - fmed) / softD;
					const float wd = 1.0f / (1.0f + dd * dd);
					const size_t at = static_cast<size_t>(r - a0) * pw + R + hit.col;
					sums[at] += wd;
					sums[sumPlane + at] += wd * hit.d;
					if (colour) {
						sums[2 * sumPlane + at] += wd * hit.r;
						sums[3 * sumPlane + at] += wd * hit.g;
						sums[4 * sumPlane + at] += wd * hit.b;
					}
					if (cells && r >= r0 && r < r1)
						cells[static_cast<size_t>(r) * w + hit.col] = hit.cell;
				}
			auto value = [&](const float *const *v, int c, int k) { return colour || k < 2 ? v[k][c] : 0.0f; };
			if (R == 0) {
				for (int r = r0; r < r1; r++) {
					const float *own[5];
					for (int k = 0; k < planes; k++)
						own[k] = sumRow(k, r);
					for (int c = 0; c < w; c++)
						emit(static_cast<size_t>(r) * w + c, own[0][c], own[1][c], value(own, c, 2),
						     value(own, c, 3), value(own, c, 4), own[0][c] > 1e-6f);
				}
				continue;
			}
			/* Along the rows: each sum over the 2R + 1 columns about it (the zero columns
			 * stand for the image's edges). */
			for (int k = 0; k < planes; k++)
				for (int q = a0; q < a1; q++)
					boxAlongRow(sumRow(k, q) - R, &rowSums[k * rowPlane + static_cast<size_t>(q - a0) * w], w, R);
			for (int r = r0; r < r1; r++) {
				/* Down the columns: the 2R + 1 rows about r (those in the image). */
				const int q0 = std::max(a0, r - R), q1 = std::min(a1 - 1, r + R);
				const float *b[5], *own[5];
				for (int k = 0; k < planes; k++) {
					float *__restrict o = &box[static_cast<size_t>(k) * w];
					boxDownColumns(&rowSums[k * rowPlane + static_cast<size_t>(q0 - a0) * w], w, q1 - q0 + 1, o, w);
					b[k] = o;
					own[k] = sumRow(k, r);
				}
				for (int c = 0; c < w; c++) {
					const size_t p = static_cast<size_t>(r) * w + c;
					const float aw = own[0][c];
					if (rad > 0) {
						/* Drawn where the blend has weight (a point far off the
						 * surface alone weighs next to nothing: not drawn). */
						auto blend = [&](int k) { return value(own, c, k) + 0.15f * (value(b, c, k) - value(own, c, k)); };
						const float vw = blend(0);
						if (vw > 1e-6f)
							emit(p, vw, blend(1), blend(2), blend(3), blend(4), true);
						else
							emit(p, 0, 0, 0, 0, 0, false);
					} else if (aw > 1e-6f) {
						emit(p, aw, own[1][c], value(own, c, 2), value(own, c, 3), value(own, c, 4), true);
					} else {
						emit(p, b[0][c], b[1][c], value(b, c, 2), value(b, c, 3), value(b, c, 4), false);
					}
				}
			}
		}
	});
	hits.reset();

	/* Holes up to holeFillPx: a closing of the drawn mask; a filled pixel keeps the box sum's
	 * value found above, pixels left out are cleared. */
	cv::Mat filled; // its own pixels: the fill below tells drawn from closed pixels
	if (options.holeFillPx > 0) {
		const int k = 2 * options.holeFillPx + 1;
		cv::morphologyEx(mask, filled, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
	} else {
		filled = mask;
	}
	uint8_t *fw = filled.ptr<uint8_t>();
	const int reach = 2 * std::max(options.holeFillPx, 0) + R;
	/* Rows in parallel: only undrawn pixels are written, only drawn ones read around them. */
	cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &rows) {
	for (int r = rows.start; r < rows.end; r++) {
		for (int c = 0; c < w; c++) {
			const size_t p = static_cast<size_t>(r) * w + c;
			if (!fw[p]) {
				dOut[p] = 0.0f;
				if (colour)
					rgb[3 * p] = rgb[3 * p + 1] = rgb[3 * p + 2] = 255;
				continue;
			}
			if (maskp[p] || (rad == 0 && candidate[p]))
				continue;
			/* Closed by the closing but with no point within R (a hole wider than the
			 * box): the mean of the drawn pixels around it, which the closing's reach
			 * guarantees exist. */
			double sd = 0, sr = 0, sg = 0, sb = 0;
			int cnt = 0;
			for (int q = std::max(0, r - reach); q <= std::min(h - 1, r + reach); q++)
				for (int e = std::max(0, c - reach); e <= std::min(w - 1, c + reach); e++) {
					const size_t o = static_cast<size_t>(q) * w + e;
					if (!maskp[o])
						continue;
					sd += dOut[o];
					sr += rgb[3 * o];
					sg += rgb[3 * o + 1];
					sb += rgb[3 * o + 2];
					cnt++;
				}
			if (cnt == 0) {
				fw[p] = 0;
				continue;
			}
			dOut[p] = static_cast<float>(sd / cnt);
			if (colour) {
				rgb[3 * p] = static_cast<uint8_t>(std::lround(sr / cnt));
				rgb[3 * p + 1] = static_cast<uint8_t>(std::lround(sg / cnt));
				rgb[3 * p + 2] = static_cast<uint8_t>(std::lround(sb / cnt));
			}
		}
	}
	});
	const uint8_t *fp = fw;
	/* A pixel drawn by a footprint or a filled hole takes the largest cell id within R of it
	 * (only the sections and distortion images need cells). */
	if ((options.sections || options.distortion) && R > 0) {
		/* The max over the (2R + 1)^2 square is a dilation: OpenCV's (vectorised, separable)
		 * on the ids as floats (exact: at most 3.6 million cells). */
		cv::Mat near;
		cv::Mat(h, w, CV_32S, cells).convertTo(near, CV_32F);
		cv::dilate(near, near, cv::getStructuringElement(cv::MORPH_RECT, {2 * R + 1, 2 * R + 1}));
		forRows(h, [&](int r) {
			const float *nr = near.ptr<float>(r);
			for (int c = 0; c < w; c++) {
				const size_t p = static_cast<size_t>(r) * w + c;
				if (fp[p] && cells[p] < 0)
					cells[p] = static_cast<int32_t>(nr[c]);
			}
		});
	}
	const bool needShade = !colour || options.relief || options.sections;
	res.timingsMs["splat"] = msSince(t0);
	t0 = Clock::now();

	/* Hill shading of D (light from the upper left), central differences, in 1/255 steps; not
	 * needed when only the colour image of a coloured cloud is asked for (the dial's
	 * re-render). */
	std::unique_ptr<uint8_t[]> shade(needShade ? new uint8_t[npx] : nullptr); // every pixel written below
	if (needShade) {
		const float zf = 3.0f;
		const cv::Vec3f L = cv::normalize(cv::Vec3f(-1.0f, -1.0f, 1.4142f));
		const float inv2S = static_cast<float>(0.5 / S);
		cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &rr) {
			for (int r = rr.start; r < rr.end; r++) {
				const float *row = dImg.ptr<float>(r);
				const float *up = dImg.ptr<float>(std::max(r - 1, 0));
				const float *down = dImg.ptr<float>(std::min(r + 1, h - 1));
				uint8_t *ps = &shade[static_cast<size_t>(r) * w];
				for (int c = 0; c < w; c++) {
					const float gx = (row[std::min(c + 1, w - 1)] - row[std::max(c - 1, 0)]) * inv2S;
					const float gy = (down[c] - up[c]) * inv2S;
					const float nx = -zf * gx, ny = -zf * gy;
					const float inv = 1.0f / std::sqrt(nx * nx + ny * ny + 1.0f);
					ps[c] = static_cast<uint8_t>(roundPositive(
						std::min(255.0f, 255.0f * std::max(0.0f, (nx * L[0] + ny * L[1] + L[2]) * inv))));
				}
			}
		});
	}
	const float *dp = dOut;
	const uint8_t *sh = shade.get();
	auto sp = [sh](size_t p) { return static_cast<float>(sh[p]) * (1.0f / 255.0f); };

	/* unfolded.png: the colour is in place; a cloud without colour shows its shaded relief. */
	if (!colour)
		forRows(h, [&](int r) {
			for (size_t p = static_cast<size_t>(r) * w; p < static_cast<size_t>(r + 1) * w; p++)
				if (fp[p])
					rgb[3 * p] = rgb[3 * p + 1] = rgb[3 * p + 2] =
						cv::saturate_cast<uint8_t>(40 + 215 * sp(p));
		});

	if (options.onImage)
		options.onImage("unfolded.png", res.unfolded, res.dpi);
	/* The images that take longest to encode are drawn first (relief, then sections), so that
	 * their encoding overlaps the drawing of the others. */
	auto toPx = [&](const Eigen::Vector2d &pt) {
		return cv::Point(static_cast<int>(std::lround((pt.x() - xmin) / S)),
				 static_cast<int>(std::lround((ymax - pt.y()) / S)));
	};
	const int rows = u.rows, cols = u.cols, stride = cols + 1;
	/* The relief's scale: the 99th percentile of |D| over drawn pixels, capped at a few robust
	 * sigmas so that lids or an inner wall do not wash the decoration out. */
	double scale = 0.0;
	if (options.relief) {
		/* Over every third pixel that is drawn: a histogram of |D| on all cores finds the bin
		 * that holds the percentile's rank, and only that bin's values are ordered (the same
		 * value as ordering them all). */
		constexpr int kBins = 4096;
		const int bands = std::clamp(cv::getNumThreads(), 1, 16);
		std::vector<std::vector<uint32_t>> hist(bands, std::vector<uint32_t>(kBins + 1, 0));
		std::vector<float> bandMax(bands, 0.0f);
		const size_t samples = (npx + 2) / 3;
		auto sampleRange = [&](int b) {
			return std::pair<size_t, size_t>{samples * b / bands * 3, samples * (b + 1) / bands * 3};
		};
		cv::parallel_for_(cv::Range(0, bands), [&](const cv::Range &br) {
			for (int b = br.start; b < br.end; b++) {
				const auto [p0, p1] = sampleRange(b);
				for (size_t p = p0; p < p1; p += 3)
					if (fp[p])
						bandMax[b] = std::max(bandMax[b], std::abs(dp[p]));
			}
		});
		const float top = *std::max_element(bandMax.begin(), bandMax.end());
		const float toBin = top > 0 ? kBins / top : 0.0f;
		auto binOf = [&](float a) { return std::min(kBins, static_cast<int>(a * toBin)); };
		cv::parallel_for_(cv::Range(0, bands), [&](const cv::Range &br) {
			for (int b = br.start; b < br.end; b++) {
				const auto [p0, p1] = sampleRange(b);
				for (size_t p = p0; p < p1; p += 3)
					if (fp[p])
						hist[b][binOf(std::abs(dp[p]))]++;
			}
		});
		size_t count = 0;
		for (int b = 0; b < bands; b++)
			for (int k = 0; k <= kBins; k++)
				count += hist[b][k];
		if (count > 0) {
			const size_t q = std::min(count - 1, static_cast<size_t>(0.99 * count));
			size_t below = 0;
			int bin = 0;
			for (; bin <= kBins; bin++) {
				size_t inBin = 0;
				for (int b = 0; b < bands; b++)
					inBin += hist[b][bin];
				if (below + inBin > q)
					break;
				below += inBin;
			}
			std::vector<float> inBin;
			for (size_t p = 0; p < npx; p += 3)
				if (fp[p] && binOf(std::abs(dp[p])) == bin)
					inBin.push_back(std::abs(dp[p]));
			std::nth_element(inBin.begin(), inBin.begin() + (q - below), inBin.end());
			scale = inBin[q - below];
		}
	}
	scale = std::min(scale, std::max(6.0 * dScale, 0.05));
	if (!(scale > 0))
		scale = std::max(smooth ? u.maxAbsRelief : u.maxAbsD, 1e-3);
	res.reliefScaleMm = scale;

	if (options.relief) {
		res.relief = makeLegendImage(w, h);
		cv::Mat out = wrap(res.relief);
		const float invScale = static_cast<float>(1.0 / scale);
		forRows(h, [&](int r) {
			uint8_t *o = out.ptr<uint8_t>(r);
			for (int c = 0; c < w; c++) {
				const size_t p = static_cast<size_t>(r) * w + c;
				if (!fp[p])
					continue;
				const cv::Vec3f col = diverging(dp[p] * invScale);
				const float s = 0.45f + 0.55f * sp(p);
				o[3 * c] = cv::saturate_cast<uint8_t>(col[0] * s);
				o[3 * c + 1] = cv::saturate_cast<uint8_t>(col[1] * s);
				o[3 * c + 2] = cv::saturate_cast<uint8_t>(col[2] * s);
			}
		});
		drawLegend(out, h, S, [](float t) { return diverging(2 * t - 1); }, fmt("-%.2f mm", scale), "0",
			   fmt("+%.2f mm", scale));
		if (options.onImage)
			options.onImage("relief.png", res.relief, res.dpi);
	}

	if (options.sections) {
		static const cv::Vec3f palette[] = {{230, 159, 0},  {86, 180, 233}, {0, 158, 115},
						    {240, 228, 66}, {0, 114, 178},  {213, 94, 0},
						    {204, 121, 167}, {150, 150, 150}};
		res.sections = makeImage(w, h, 3, 8, 255);
		cv::Mat out = wrap(res.sections);
		uint8_t *o = res.sections.data.data();
		/* Each cell's colour once (not two divisions per pixel). */
		std::vector<cv::Vec3f> cellColour(static_cast<size_t>(rows) * cols);
		for (int i = 0; i < rows; i++)
			for (int j = 0; j < cols; j++) {
				cv::Vec3f col = palette[(j + 3 * i) % 8];
				if (i % 2)
					col = 0.75f * col;
				cellColour[static_cast<size_t>(i) * cols + j] = col;
			}
		forRows(h, [&](int row) {
		for (size_t p = static_cast<size_t>(row) * w; p < static_cast<size_t>(row + 1) * w; p++) {
			if (!fp[p] || cells[p] < 0)
				continue;
			const cv::Vec3f &col = cellColour[cells[p]];
			const float s = 0.7f + 0.3f * sp(p);
			o[3 * p] = cv::saturate_cast<uint8_t>(col[0] * s);
			o[3 * p + 1] = cv::saturate_cast<uint8_t>(col[1] * s);
			o[3 * p + 2] = cv::saturate_cast<uint8_t>(col[2] * s);
		}
		});
		const int seam = u.seamColumn;
		const cv::Scalar grid(40, 40, 40);
		auto node = [&](int i, int j, bool leftSide) {
			return toPx(leftSide ? u.developedControlPointsLeft[i * stride + j]
					     : u.developedControlPoints[i * stride + j]);
		};
		for (int i = 0; i <= rows; i++) {
			std::vector<cv::Point> a, b;
			for (int j = 0; j <= seam; j++)
				a.push_back(node(i, j, false));
			for (int j = seam; j <= cols; j++)
				b.push_back(node(i, j, true));
			cv::polylines(out, a, false, grid, 1, cv::LINE_AA);
			cv::polylines(out, b, false, grid, 1, cv::LINE_AA);
		}
		for (int j = 0; j <= cols; j++) {
			for (bool leftSide : {false, true}) {
				if ((!leftSide && j > seam) || (leftSide && j < seam))
					continue;
				std::vector<cv::Point> a;
				for (int i = 0; i <= rows; i++)
					a.push_back(node(i, j, leftSide));
				cv::polylines(out, a, false, grid, 1, cv::LINE_AA);
			}
		}
		std::vector<cv::Point> meridian;
		for (int i = 0; i <= rows; i++)
			meridian.push_back(node(i, 0, false));
		cv::polylines(out, meridian, false, cv::Scalar(220, 20, 20), 2, cv::LINE_AA);
		if (options.onImage)
			options.onImage("sections.png", res.sections, res.dpi);
	}

	if (options.relief16) {
		const double maxAbs = std::max(smooth ? u.maxAbsRelief : u.maxAbsD, 1e-6);
		res.relief16MmPerUnit = maxAbs / 32000.0;
		res.relief16 = makeImage(w, h, 1, 16, 0);
		auto *o = reinterpret_cast<uint16_t *>(res.relief16.data.data());
		const double inv = 1.0 / res.relief16MmPerUnit;
		forRows(h, [&](int r) {
			for (size_t p = static_cast<size_t>(r) * w; p < static_cast<size_t>(r + 1) * w; p++)
				if (fp[p])
					o[p] = static_cast<uint16_t>(std::clamp<long>(
						roundPositive(std::max(0.0, res.relief16Zero + dp[p] * inv)), 1, 65535));
		});
		if (options.onImage)
			options.onImage("relief16.png", res.relief16, res.dpi);
	}

	if (options.distortion && !u.distortion.empty()) {
		/* Two panels at half size: stretch along rows | along the meridian. */
		const int pw = std::max(1, w / 2), ph = std::max(1, h / 2);
		const float full = 0.05f; // 5 % stretch at the end of the colour bar
		res.distortion = makeLegendImage(2 * pw + 8, ph + 22);
		cv::Mat out = wrap(res.distortion);
		/* Each cell's two colours, then a look-up per pixel. */
		const int ncells = static_cast<int>(u.distortion.size());
		std::vector<std::array<uint8_t, 6>> cellColour(ncells);
		for (int id = 0; id < ncells; id++)
			for (int panel = 0; panel < 2; panel++) {
				const CellDistortion &cd = u.distortion[id];
				const float st = panel == 0 ? cd.rowStretch : cd.meridianStretch;
				const cv::Vec3f col = sequential(std::abs(st - 1.0f) / full);
				for (int ch = 0; ch < 3; ch++)
					cellColour[id][3 * panel + ch] = static_cast<uint8_t>(col[ch]);
			}
		for (int panel = 0; panel < 2; panel++) {
			const int ox = panel * (pw + 8);
			forRows(ph, [&](int r) {
				uint8_t *o = out.ptr<uint8_t>(r + 22);
				for (int c = 0; c < pw; c++) {
					const size_t p = static_cast<size_t>(std::min(2 * r, h - 1)) * w + std::min(2 * c, w - 1);
					const int id = cells[p];
					if (!fp[p] || id < 0 || id >= ncells)
						continue;
					const uint8_t *col = &cellColour[id][3 * panel];
					o[3 * (c + ox)] = col[0];
					o[3 * (c + ox) + 1] = col[1];
					o[3 * (c + ox) + 2] = col[2];
				}
			});
			const auto &ds = u.distortionSummary;
			putLabel(out, panel == 0 ? fmt("along rows: max %.3f", ds.rowMax)
						 : fmt("along the meridian: max %.3f", ds.meridianMax),
				 {ox + 4, 15});
		}
		drawLegend(out, ph + 22, 2 * S, sequential, "0 %", "2.5 %", "5 % stretch");
		if (options.onImage)
			options.onImage("distortion.png", res.distortion, res.dpi);
	}
	if (options.base && !u.baseIndex.empty()) {
		drawBase(cloud, u, S, res);
		if (options.onImage && !res.base.empty())
			options.onImage("base.png", res.base, res.dpi);
	}
	res.timingsMs["render"] = msSince(t0);
	return res;
}

} // namespace relicscan::unfold
