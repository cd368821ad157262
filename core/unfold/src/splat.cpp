#include "splat.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "counting_sort.h"
#include "pixel_simd.h"
#include "relicscan/common/parallel.h"
#include "robust.h"

namespace relicscan::unfold
{

namespace
{

using Clock = std::chrono::steady_clock;

/* o[c] = in[c] + in[c + 1] + ... + in[c + 2R], added in that order, in one pass (a pass per term
 * stored and reloaded o each time: the same sums, twice the memory traffic); R known at compile
 * time for the usual footprints so that the terms unroll and the columns vectorise. */
template<int kR> void boxAlongRowFixed(const float *__restrict in, float *__restrict o, int w)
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

/* The kept points' extent in the developed plane (xmax < xmin: none kept). */
struct Extent {
	double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
};

/* Per chunk on all cores, branch-free so that it vectorises. */
Extent keptExtent(const UnfoldResult &u)
{
	const size_t n = u.x.size();
	std::vector<std::array<float, 4>> extent(
	    chunkCount(n, kPointChunk)); // -xmin, xmax, -ymin, ymax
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
	Extent out;
	for (const auto &e : extent) {
		if (!(e[1] > -HUGE_VALF))
			continue; // no kept point in the chunk
		out.xmin = std::min<double>(out.xmin, -e[0]);
		out.xmax = std::max<double>(out.xmax, e[1]);
		out.ymin = std::min<double>(out.ymin, -e[2]);
		out.ymax = std::max<double>(out.ymax, e[3]);
	}
	return out;
}

/* The pixel size, mm: as asked, from the DPI, or the target width over the extent. */
double pixelSizeMm(const SplatOptions &options, const Extent &e)
{
	double S = options.mmPerPx;
	if (!(S > 0) && options.dpi > 0)
		S = 25.4 / options.dpi;
	if (!(S > 0))
		S = std::max(e.xmax - e.xmin, e.ymax - e.ymin) > 0
		    ? (e.xmax - e.xmin) / options.targetWidthPx
		    : 0.1;
	if (!(S > 0))
		S = 0.1;
	return S;
}

/* The kept points' relief: its median and robust sigma, from about 20,000 of them. */
struct ReliefSpread {
	double median = 0.0, scale = 0.0;
};

ReliefSpread reliefSpread(
    const std::vector<float> &relief, const std::vector<uint8_t> &kept, size_t n)
{
	std::vector<double> dSample;
	for (size_t k = 0; k < n; k += std::max<size_t>(1, n / 20000))
		if (kept[k])
			dSample.push_back(relief[k]);
	auto middle = [](std::vector<double> &v) {
		selectInPlace(v.data(), v.size(), v.size() / 2);
		return v[v.size() / 2];
	};
	ReliefSpread out;
	out.median = dSample.empty() ? 0.0 : middle(dSample);
	std::vector<double> dev;
	for (double v : dSample)
		dev.push_back(std::abs(v - out.median));
	out.scale = dev.empty() ? 0.0 : 1.4826 * middle(dev);
	return out;
}

/* The image's size and place in the developed plane, and its tiles of rows. */
struct Raster {
	int w = 0, h = 0;
	double xmin = 0.0, ymax = 0.0;
	float invS = 0.0f;
	int tileRows = 0, tiles = 0;
};

/* What a point brings to its pixel, copied in the sort so that each tile reads its points in one
 * sequential run. */
struct Hit {
	uint16_t row, col;
	float d;
	int32_t cell;
	uint8_t r, g, b, pad;
};
static_assert(sizeof(Hit) == 16);

/* The kept points sorted into the tiles by a counting sort that keeps their order. */
struct TileHits {
	std::unique_ptr<Hit[]> hits;
	std::vector<uint32_t> tileStart; // each tile's first hit, then the count
};

/* The arrays are raw pointers and the scalars values, all captured by value: with everything by
 * reference, each store of a count or of a Hit's bytes (which may alias anything) made the
 * compiler reload the chain closure -> vector -> data for every array at every point. */
TileHits sortIntoTiles(const UnfoldResult &u, const float *const ud,
    const std::array<uint8_t, 3> *const ucolour, const Raster raster)
{
	const size_t n = u.x.size();
	const float *const ux = u.x.data(), *const uy = u.y.data();
	const int32_t *const ucell = u.cell.data();
	const uint8_t *const ukept = u.kept.data();
	const double xmin = raster.xmin, ymax = raster.ymax;
	const float invS = raster.invS;
	const int hLast = raster.h - 1, wLast = raster.w - 1;
	auto rowOf
	    = [=](size_t k) { return std::min(hLast, static_cast<int>((ymax - uy[k]) * invS)); };
	auto colOf
	    = [=](size_t k) { return std::min(wLast, static_cast<int>((ux[k] - xmin) * invS)); };
	TileHits out;
	/* Not cleared first (10 MiB for the bench jar): the sort writes every entry. */
	out.hits.reset(
	    new Hit[static_cast<size_t>(std::count(u.kept.begin(), u.kept.end(), uint8_t(1)))]);
	/* Each row's tile from a table (a division per point otherwise, twice). */
	std::vector<int> tileOfRow(raster.h);
	for (int r = 0; r < raster.h; r++)
		tileOfRow[r] = r / raster.tileRows;
	const int *const tileRow = tileOfRow.data();
	Hit *const hitOut = out.hits.get();
	out.tileStart = countingSort(
	    n, raster.tiles, [=](size_t k) { return ukept[k] ? tileRow[rowOf(k)] : -1; },
	    [=](size_t k, uint32_t at) {
		    Hit hit = {static_cast<uint16_t>(rowOf(k)), static_cast<uint16_t>(colOf(k)),
			ud[k], ucell[k], 0, 0, 0, 0};
		    if (ucolour) {
			    hit.r = ucolour[k][0];
			    hit.g = ucolour[k][1];
			    hit.b = ucolour[k][2];
		    }
		    hitOut[at] = hit;
	    });
	return out;
}

/* What the tiles read and where they write, all views, passed by value. */
struct TileJob {
	const Hit *hits;
	const uint32_t *tileStart;
	Raster raster;
	int footprint, boxR, planes, sumW;
	float med, soft;
	bool colour;
	float *d;
	uint8_t *mask, *rgb, *candidate;
	int32_t *cells;
};

/* Where one row of pixels is written (pointers to the row's first pixel). */
struct PixelRow {
	float *d;
	uint8_t *mask, *rgb, *candidate;
};

/* One pixel from its own sums and the box sums about it (planes 0 weight, 1 weight x D, 2-4 the
 * colour's). kBlend (a footprint): its own sum blended with 0.15 of the box sum, drawn where the
 * blend has weight. Otherwise its own sum where it holds a point, else the box sum (a hole
 * candidate). Where the value has no weight, D is 0 and the colour is left as it is. */
template<bool kColour, bool kBlend>
inline void emitPixel(const float *const *own, const float *const *box, int c, const PixelRow &row)
{
	constexpr int kPlanes = kColour ? 5 : 2;
	float v[kPlanes];
	bool drawn;
	if constexpr (kBlend) {
		for (int k = 0; k < kPlanes; k++)
			v[k] = own[k][c] + 0.15f * (box[k][c] - own[k][c]);
		drawn = v[0] > 1e-6f;
	} else {
		drawn = own[0][c] > 1e-6f;
		for (int k = 0; k < kPlanes; k++)
			v[k] = drawn ? own[k][c] : box[k][c];
	}
	row.mask[c] = drawn ? 255 : 0;
	if (!(v[0] > 1e-6f)) {
		row.d[c] = 0.0f;
		return;
	}
	if (!kBlend && !drawn)
		row.candidate[c] = 1;
	const float inv = 1.0f / v[0];
	row.d[c] = v[1] * inv;
	if constexpr (kColour)
		for (int k = 0; k < 3; k++)
			row.rgb[3 * c + k] = cv::saturate_cast<uint8_t>(v[2 + k] * inv);
}

/* emitPixel over a row of w pixels, 16 at a time in OpenCV's universal intrinsics (SSE2 or NEON):
 * the same operations in the same order, so the same floats and bytes (the colour rounded to
 * nearest as cvRound does; NEON without 64-bit floats, armhf, rounds halves away from zero);
 * scalar in this form it was 60 instructions a pixel, a fifth of the splat's work. */
template<bool kColour, bool kBlend>
void emitRow(const float *const *own, const float *const *box, int w, const PixelRow &row)
{
	int c = 0;
#if CV_SIMD128
	constexpr int kPlanes = kColour ? 5 : 2;
	const cv::v_float32x4 tiny = cv::v_setall_f32(1e-6f), share = cv::v_setall_f32(0.15f),
			      one = cv::v_setall_f32(1.0f), zero = cv::v_setzero_f32();
	for (; c + 16 <= w; c += 16) {
		cv::v_int32x4 drawn4[4], has4[4], colour4[3][4];
		for (int j = 0; j < 4; j++) {
			const int at = c + 4 * j;
			cv::v_float32x4 v[kPlanes], drawn;
			if constexpr (kBlend) {
				for (int k = 0; k < kPlanes; k++) {
					const cv::v_float32x4 o = cv::v_load(own[k] + at);
					v[k] = o + share * (cv::v_load(box[k] + at) - o);
				}
				drawn = v[0] > tiny;
			} else {
				drawn = cv::v_load(own[0] + at) > tiny;
				for (int k = 0; k < kPlanes; k++)
					v[k] = cv::v_select(drawn, cv::v_load(own[k] + at),
					    cv::v_load(box[k] + at));
			}
			const cv::v_float32x4 has = v[0] > tiny, inv = one / v[0];
			cv::v_store(row.d + at, cv::v_select(has, v[1] * inv, zero));
			if constexpr (kColour)
				for (int k = 0; k < 3; k++)
					colour4[k][j] = cv::v_round(v[2 + k] * inv);
			drawn4[j] = cv::v_reinterpret_as_s32(drawn);
			has4[j] = cv::v_reinterpret_as_s32(has);
		}
		/* The lane masks (-1 or 0) and the colours packed to bytes with saturation. */
		const cv::v_uint8x16 drawn = simd::packMasks(drawn4), has = simd::packMasks(has4);
		cv::v_store(row.mask + c, drawn);
		if constexpr (!kBlend) {
			const cv::v_uint8x16 hole = has & ~drawn;
			cv::v_store(row.candidate + c,
			    cv::v_select(hole, cv::v_setall_u8(1), cv::v_load(row.candidate + c)));
		}
		if constexpr (kColour) {
			cv::v_uint8x16 ch[3], old[3];
			for (int k = 0; k < 3; k++)
				ch[k] = simd::packBytes(colour4[k]);
			cv::v_load_deinterleave(row.rgb + 3 * c, old[0], old[1], old[2]);
			cv::v_store_interleave(row.rgb + 3 * c, cv::v_select(has, ch[0], old[0]),
			    cv::v_select(has, ch[1], old[1]), cv::v_select(has, ch[2], old[2]));
		}
	}
#endif
	for (; c < w; c++)
		emitPixel<kColour, kBlend>(own, box, c, row);
}

/* Tiles [tBegin, tEnd): per tile its sums (with R rows above and below), then one pass over them
 * gives each pixel its value: with a footprint (rad > 0) its own sum blended with 0.15 of the box
 * sum of radius R about it, drawn where the blend has weight; without one its own sum where it
 * holds a point, else the box sum (a hole candidate). The box is separable: sums along the rows,
 * then down the columns. Out: D per pixel, the colour straight into unfolded.png, the drawn mask,
 * and each pixel's cell (the last point's in input order, when the sections or distortion are
 * drawn). */
void drawTiles(const TileJob job, int tBegin, int tEnd)
{
	/* Locals (see sortIntoTiles): the stores of sums otherwise reloaded each field of the job
	 * through its reference. */
	const Hit *const hitIn = job.hits;
	const uint32_t *const tileFrom = job.tileStart;
	const float med = job.med, soft = job.soft;
	const bool col = job.colour;
	const int W = job.raster.w, h = job.raster.h, footprint = job.footprint;
	const int tileRows = job.raster.tileRows, tiles = job.raster.tiles, planes = job.planes;
	int32_t *const cellOut = job.cells;
	uint8_t *const maskOut = job.mask, *const rgbOut = job.rgb, *const candOut = job.candidate;
	float *const dst = job.d;
	const int boxR = job.boxR, sumW = job.sumW;
	/* The row's pixel pass, by what it blends and whether it draws the colour. */
	auto emitRowOf = [=](int r, const float *const *own, const float *const *b, bool blend) {
		const size_t p = static_cast<size_t>(r) * W;
		const PixelRow row = {dst + p, maskOut + p, col ? rgbOut + 3 * p : nullptr,
		    blend ? nullptr : candOut + p};
		if (col)
			blend ? emitRow<true, true>(own, b, W, row)
			      : emitRow<true, false>(own, b, W, row);
		else
			blend ? emitRow<false, true>(own, b, W, row)
			      : emitRow<false, false>(own, b, W, row);
	};
	const int maxRows = tileRows + 2 * boxR;
	const size_t sumPlane = static_cast<size_t>(maxRows) * sumW,
		     rowPlane = static_cast<size_t>(maxRows) * W;
	/* Not cleared here (3 MiB a call on the bench jar): each tile clears the rows of sums it
	 * uses, and the row and box sums are written before they are read. */
	std::unique_ptr<float[]> sums(new float[planes * sumPlane]);
	std::unique_ptr<float[]> rowSums(new float[boxR > 0 ? planes * rowPlane : 0]);
	std::unique_ptr<float[]> box(new float[boxR > 0 ? static_cast<size_t>(planes) * W : 0]);
	for (int t = tBegin; t < tEnd; t++) {
		const int r0 = t * tileRows, r1 = std::min(h, r0 + tileRows);
		const int a0 = std::max(0, r0 - boxR),
			  a1 = std::min(h, r1 + boxR); // rows of sums needed
		for (int k = 0; k < planes; k++)
			std::fill_n(
			    sums.get() + k * sumPlane, static_cast<size_t>(a1 - a0) * sumW, 0.0f);
		if (cellOut)
			std::fill(cellOut + static_cast<size_t>(r0) * W,
			    cellOut + static_cast<size_t>(r1) * W, -1);
		/* Plane k, row q (a0 <= q < a1), column 0. */
		auto sumRow = [&](int k, int q) {
			return &sums[k * sumPlane + static_cast<size_t>(q - a0) * sumW + boxR];
		};
		const int sLast = std::min(tiles - 1, (a1 - 1) / tileRows);
		for (int s = std::max(0, a0 / tileRows); s <= sLast; s++)
			for (uint32_t e = tileFrom[s]; e < tileFrom[s + 1]; e++) {
				const Hit &hit = hitIn[e];
				const int r = hit.row;
				if (r < a0 || r >= a1)
					continue;
				const float dd = (hit.d - med) / soft;
				const float wd = 1.0f / (1.0f + dd * dd);
				const size_t at
				    = static_cast<size_t>(r - a0) * sumW + boxR + hit.col;
				sums[at] += wd;
				sums[sumPlane + at] += wd * hit.d;
				if (col) {
					sums[2 * sumPlane + at] += wd * hit.r;
					sums[3 * sumPlane + at] += wd * hit.g;
					sums[4 * sumPlane + at] += wd * hit.b;
				}
				if (cellOut && r >= r0 && r < r1)
					cellOut[static_cast<size_t>(r) * W + hit.col] = hit.cell;
			}
		if (boxR == 0) {
			/* Its own sum where it holds a point; no box: nothing else is drawn. */
			for (int r = r0; r < r1; r++) {
				const float *own[5];
				for (int k = 0; k < planes; k++)
					own[k] = sumRow(k, r);
				emitRowOf(r, own, own, false);
			}
			continue;
		}
		/* Along the rows: each sum over the 2R + 1 columns about it (the zero columns stand
		 * for the image's edges). */
		for (int k = 0; k < planes; k++)
			for (int q = a0; q < a1; q++)
				boxAlongRow(sumRow(k, q) - boxR,
				    &rowSums[k * rowPlane + static_cast<size_t>(q - a0) * W], W,
				    boxR);
		for (int r = r0; r < r1; r++) {
			/* Down the columns: the 2R + 1 rows about r (those in the image). */
			const int q0 = std::max(a0, r - boxR), q1 = std::min(a1 - 1, r + boxR);
			const float *b[5], *own[5];
			for (int k = 0; k < planes; k++) {
				float *__restrict o = &box[static_cast<size_t>(k) * W];
				boxDownColumns(
				    &rowSums[k * rowPlane + static_cast<size_t>(q0 - a0) * W], W,
				    q1 - q0 + 1, o, W);
				b[k] = o;
				own[k] = sumRow(k, r);
			}
			emitRowOf(r, own, b, footprint > 0);
		}
	}
}

/* Holes up to holeFillPx: a closing of the drawn mask into filled; a filled pixel keeps the box
 * sum's value the tiles found, or (closed but with no point within R: a hole wider than the box)
 * the mean of the drawn pixels within reach, which the closing's reach guarantees exist; pixels
 * left out are cleared. */
void closeHoles(const cv::Mat &mask, cv::Mat &filled, int holeFillPx, int R, int rad,
    const uint8_t *const candidate, float *const dOut, uint8_t *const rgb, bool colour)
{
	const int h = mask.rows, w = mask.cols;
	if (holeFillPx > 0) {
		const int k = 2 * holeFillPx + 1;
		cv::morphologyEx(mask, filled, cv::MORPH_CLOSE,
		    cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
	} else {
		mask.copyTo(filled);
	}
	uint8_t *fw = filled.ptr<uint8_t>();
	const uint8_t *maskp = mask.ptr<uint8_t>();
	const int reach = 2 * std::max(holeFillPx, 0) + R;
	/* Pixel p of row r: left out (cleared), drawn or a candidate with its box sum (kept), or a
	 * closed hole: the mean of the drawn pixels within reach, or left out when there is none.
	 */
	auto closePixel = [&](int r, int c) {
		const size_t p = static_cast<size_t>(r) * w + c;
		if (!fw[p]) {
			dOut[p] = 0.0f;
			if (colour)
				rgb[3 * p] = rgb[3 * p + 1] = rgb[3 * p + 2] = 255;
			return;
		}
		if (maskp[p] || (rad == 0 && candidate[p]))
			return;
		double sd = 0, sr = 0, sg = 0, sb = 0;
		int cnt = 0;
		const int qLast = std::min(h - 1, r + reach);
		for (int q = std::max(0, r - reach); q <= qLast; q++)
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
			return;
		}
		dOut[p] = static_cast<float>(sd / cnt);
		if (colour) {
			rgb[3 * p] = static_cast<uint8_t>(std::lround(sr / cnt));
			rgb[3 * p + 1] = static_cast<uint8_t>(std::lround(sg / cnt));
			rgb[3 * p + 2] = static_cast<uint8_t>(std::lround(sb / cnt));
		}
	};
	/* Rows in parallel: only undrawn pixels are written, only drawn ones read around them (a
	 * drawn pixel is filled), so the pixels may be taken in any order. Sixteen at a time in
	 * OpenCV's universal intrinsics, the pixels left out cleared together; the holes, a few in
	 * a thousand, one by one. */
	cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &rows) {
		for (int r = rows.start; r < rows.end; r++) {
			int c = 0;
#if CV_SIMD128
			const cv::v_uint8x16 none = cv::v_setzero_u8(),
					     white = cv::v_setall_u8(255);
			const cv::v_float32x4 zero = cv::v_setzero_f32();
			for (; c + 16 <= w; c += 16) {
				const size_t p = static_cast<size_t>(r) * w + c;
				const cv::v_uint8x16 out = cv::v_load(fw + p) == none;
				if (cv::v_check_any(out)) {
					for (int j = 0; j < 4; j++) {
						float *const d = dOut + p + 4 * j;
						cv::v_store(d,
						    cv::v_select(cv::v_reinterpret_as_f32(
								     simd::quarterMask(out, j)),
							zero, cv::v_load(d)));
					}
					if (colour) {
						cv::v_uint8x16 cr, cg, cb;
						cv::v_load_deinterleave(rgb + 3 * p, cr, cg, cb);
						cv::v_store_interleave(rgb + 3 * p,
						    cv::v_select(out, white, cr),
						    cv::v_select(out, white, cg),
						    cv::v_select(out, white, cb));
					}
				}
				cv::v_uint8x16 keep = cv::v_load(maskp + p) != none;
				if (rad == 0)
					keep = keep | (cv::v_load(candidate + p) != none);
				const cv::v_uint8x16 hole = ~(out | keep);
				if (cv::v_check_any(hole)) {
					uint8_t lanes[16];
					cv::v_store(lanes, hole);
					for (int k = 0; k < 16; k++)
						if (lanes[k])
							closePixel(r, c + k);
				}
			}
#endif
			for (; c < w; c++)
				closePixel(r, c);
		}
	});
}

/* A pixel drawn by a footprint or a filled hole takes the largest cell id within R of it. The
 * max over the (2R + 1)^2 square is a dilation: OpenCV's (vectorised, separable) on the ids as
 * floats (exact: at most 3.6 million cells). */
void spreadCells(int32_t *const cells, const uint8_t *const fp, int w, int h, int R)
{
	cv::Mat near;
	cv::Mat(h, w, CV_32S, cells).convertTo(near, CV_32F);
	cv::dilate(near, near, cv::getStructuringElement(cv::MORPH_RECT, {2 * R + 1, 2 * R + 1}));
	/* Sixteen pixels at a time in OpenCV's universal intrinsics: stored under the condition,
	 * one at a time, it took 14 instructions a pixel. */
	cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &rows) {
		for (int r = rows.start; r < rows.end; r++) {
			const float *const nr = near.ptr<float>(r);
			const uint8_t *const fr = fp + static_cast<size_t>(r) * w;
			int32_t *const cr = cells + static_cast<size_t>(r) * w;
			int c = 0;
#if CV_SIMD128
			/* The drawn bytes loaded 16 at a time and widened (OpenCV's 4-byte load
			 * reads them as an int at any address, which UBSan refuses). */
			const cv::v_int32x4 none = cv::v_setall_s32(0);
			for (; c + 16 <= w; c += 16) {
				const cv::v_uint8x16 drawn
				    = cv::v_load(fr + c) != cv::v_setzero_u8();
				for (int j = 0; j < 4; j++) {
					int32_t *const at = cr + c + 4 * j;
					const cv::v_int32x4 own = cv::v_load(at);
					const cv::v_int32x4 take
					    = simd::quarterMask(drawn, j) & (own < none);
					cv::v_store(at,
					    cv::v_select(take,
						cv::v_trunc(cv::v_load(nr + c + 4 * j)), own));
				}
			}
#endif
			for (; c < w; c++)
				if (fr[c] && cr[c] < 0)
					cr[c] = static_cast<int32_t>(nr[c]);
		}
	});
}

} // namespace

Splat splatPoints(
    const cloud::PointCloud &cloud, const UnfoldResult &u, const SplatOptions &options)
{
	Splat out;
	const auto t0 = Clock::now();
	const size_t n = u.x.size();
	/* The relief drawn: to the smooth surface, or the paper's D to the patches. */
	const bool smooth = options.reliefSource == ReliefSource::Smooth && u.relief.size() == n;
	const std::vector<float> &relief = smooth ? u.relief : u.d;
	out.reliefSource = smooth ? ReliefSource::Smooth : ReliefSource::Patch;
	const Extent extent = keptExtent(u);
	if (!(extent.xmax >= extent.xmin)) {
		out.status
		    = {StatusCode::TooFewPoints, "no point passes the filter: nothing to draw"};
		return out;
	}
	const double S = pixelSizeMm(options, extent);
	const double W = std::ceil((extent.xmax - extent.xmin) / S) + 1,
		     H = std::ceil((extent.ymax - extent.ymin) / S) + 1;
	const double maxSide = std::min(options.maxSidePx, 65535); // rows and columns fit 16 bits
	if (W > maxSide || H > maxSide) {
		char buf[128];
		std::snprintf(buf, sizeof buf,
		    "the image would be %.0f x %.0f px; choose a larger pixel size", W, H);
		out.status = {StatusCode::InvalidArgument, buf};
		return out;
	}
	const int w = static_cast<int>(W), h = static_cast<int>(H);
	out.mmPerPx = S;
	out.width = w;
	out.height = h;
	out.x0 = extent.xmin;
	out.y0 = extent.ymax; // the top edge at the highest point

	/* Splat: each kept point adds to its own pixel; a point also covers a disc about its
	 * spacing wide, weighing 0.15 there (a separable box of the sums). Points far off the
	 * surface (lids, an inner wall, outliers) weigh little where they overlap it. */
	const bool colour = cloud.hasColors() && cloud.size() == n;
	const ReliefSpread spread = reliefSpread(relief, u.kept, n);
	const float softD = static_cast<float>(3.0 * spread.scale + 0.05);
	const int rad
	    = static_cast<int>(std::floor(std::clamp(0.9 * u.pointSpacingMm / S, 0.0, 4.0)));
	const size_t npx = static_cast<size_t>(w) * h;
	const bool needCells = options.cells;
	const int R = std::max(rad, std::max(options.holeFillPx, 0));
	/* The image is drawn in tiles of rows, each on one core with its own sums (a few MiB that
	 * stay in cache, rather than 20 bytes per pixel of fresh memory hit at random). */
	Raster raster;
	raster.w = w;
	raster.h = h;
	raster.xmin = extent.xmin;
	raster.ymax = extent.ymax;
	raster.invS = static_cast<float>(1.0 / S);
	raster.tileRows = std::max(32, R);
	raster.tiles = (h + raster.tileRows - 1) / raster.tileRows;
	TileHits sorted
	    = sortIntoTiles(u, relief.data(), colour ? cloud.colors.data() : nullptr, raster);

	out.relief.reset(new float[npx]);
	cv::Mat mask(h, w, CV_8U), dImg(h, w, CV_32F, out.relief.get());
	out.colourImage = makeImage(w, h, 3, 8, 255);
	out.cells.reset(needCells ? new int32_t[npx] : nullptr);
	/* Undrawn pixels that have a box sum all the same (no footprint: hole candidates). */
	std::vector<uint8_t> candidate(rad > 0 ? 0 : npx, 0);
	/* The sums in planes (weight, weight x D, and the colour's), float: the box sums are
	 * straight sums of (2R + 1) values along the row then (2R + 1) rows, so nothing drifts and
	 * no pixel without a point in reach gets a weight; the loops vectorise. */
	TileJob job;
	job.hits = sorted.hits.get();
	job.tileStart = sorted.tileStart.data();
	job.raster = raster;
	job.footprint = rad;
	job.boxR = R;
	job.planes = colour ? 5 : 2;
	job.sumW = w + 2 * R; // a row of sums with R zero columns each side
	job.med = static_cast<float>(spread.median);
	job.soft = softD;
	job.colour = colour;
	job.d = dImg.ptr<float>();
	job.mask = mask.ptr<uint8_t>();
	job.rgb = out.colourImage.data.data();
	job.candidate = candidate.data();
	job.cells = out.cells.get();
	cv::parallel_for_(cv::Range(0, raster.tiles),
	    [job](const cv::Range &tr) { drawTiles(job, tr.start, tr.end); });
	sorted.hits.reset();

	/* Its own pixels (the splat's drawn mask): the fill tells drawn from closed pixels. */
	out.drawn.reset(new uint8_t[npx]);
	cv::Mat filled(h, w, CV_8U, out.drawn.get());
	closeHoles(
	    mask, filled, options.holeFillPx, R, rad, candidate.data(), job.d, job.rgb, colour);
	/* Only the sections and distortion images need cells. */
	if (needCells && R > 0)
		spreadCells(out.cells.get(), filled.ptr<uint8_t>(), w, h, R);
	out.colour = colour;
	out.reliefScaleMm = spread.scale;
	out.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
	return out;
}

} // namespace relicscan::unfold
