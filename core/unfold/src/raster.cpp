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

#include "pixel_simd.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/parallel.h"
#include "splat.h"

namespace relicscan::unfold
{

namespace
{

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0)
{
	return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/* A cv::Mat over an Image's pixels (no copy). */
cv::Mat wrap(Image &img)
{
	return cv::Mat(img.height, img.width,
	    CV_MAKETYPE(img.bits == 16 ? CV_16U : CV_8U, img.channels), img.data.data());
}

/* Diverging blue - white - red for t in [-1, 1], as RGB. */
const cv::Vec3f kDivergingWhite(247, 247, 247), kDivergingBlue(33, 102, 172),
    kDivergingRed(178, 24, 43);

inline cv::Vec3f diverging(float t)
{
	t = std::clamp(t, -1.0f, 1.0f);
	const cv::Vec3f &white = kDivergingWhite;
	return t < 0 ? white + (-t) * (kDivergingBlue - white)
		     : white + t * (kDivergingRed - white);
}

/* Sequential ramp (dark blue - yellow) for t in [0, 1], as RGB. */
cv::Vec3f sequential(float t)
{
	t = std::clamp(t, 0.0f, 1.0f);
	static const cv::Vec3f stops[]
	    = {{255, 255, 255}, {254, 224, 139}, {244, 109, 67}, {165, 0, 38}, {60, 0, 30}};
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
	cv::putText(
	    img, text, at, cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(30, 30, 30), 1, cv::LINE_AA);
}

std::string fmt(const char *f, double v)
{
	char buf[64];
	std::snprintf(buf, sizeof(buf), f, v);
	return buf;
}

constexpr int kLegendStrip = 64;

/* fn(row) for every row in [0, h), on all cores. The painters' row functions copy what they read
 * into locals first: a byte stored to an image may alias anything, so a variable captured by
 * reference was reloaded through its reference at every pixel. */
template<typename Fn> void forRows(int h, const Fn &fn)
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

/* The painters' pixel loops in OpenCV's universal intrinsics (SSE2 or NEON), 16 pixels at a time:
 * the same operations in the same order as the pixel function beside each, so the same bytes
 * (rounding to nearest as cvRound does; armhf's NEON, without 64-bit floats, rounds halves away
 * from zero). The pixel function draws what is left at a row's ends. */
using namespace simd;

/* The hill shading of pixel c of a row of D, light L, in 1/255 steps rounded half up. */
inline uint8_t shadePixel(const float *row, const float *up, const float *down, int c, int w,
    float z, const cv::Vec3f &light, float halfInvS)
{
	const float gx = (row[std::min(c + 1, w - 1)] - row[std::max(c - 1, 0)]) * halfInvS;
	const float gy = (down[c] - up[c]) * halfInvS;
	const float nx = -z * gx, ny = -z * gy;
	const float inv = 1.0f / std::sqrt(nx * nx + ny * ny + 1.0f);
	return static_cast<uint8_t>(roundPositive(std::min(
	    255.0f, 255.0f * std::max(0.0f, (nx * light[0] + ny * light[1] + light[2]) * inv))));
}

/* shadePixel over a row of w pixels. */
void shadeRow(const float *row, const float *up, const float *down, int w, float z,
    const cv::Vec3f &light, float halfInvS, uint8_t *out)
{
	int c = 0;
	if (w > 0)
		out[c++] = shadePixel(row, up, down, 0, w, z, light, halfInvS);
#if CV_SIMD128
	const cv::v_float32x4 step = cv::v_setall_f32(halfInvS), minusZ = cv::v_setall_f32(-z),
			      l0 = cv::v_setall_f32(light[0]), l1 = cv::v_setall_f32(light[1]),
			      l2 = cv::v_setall_f32(light[2]), one = cv::v_setall_f32(1.0f),
			      zero = cv::v_setzero_f32(), full = cv::v_setall_f32(255.0f),
			      half = cv::v_setall_f32(0.5f);
	/* Pixels c..c+15 read columns c-1..c+16: all inside the row. */
	for (; c + 17 <= w; c += 16) {
		cv::v_int32x4 level[4];
		for (int j = 0; j < 4; j++) {
			const int at = c + 4 * j;
			const cv::v_float32x4 gx
			    = (cv::v_load(row + at + 1) - cv::v_load(row + at - 1)) * step;
			const cv::v_float32x4 gy
			    = (cv::v_load(down + at) - cv::v_load(up + at)) * step;
			const cv::v_float32x4 nx = minusZ * gx, ny = minusZ * gy;
			const cv::v_float32x4 inv = one / cv::v_sqrt(nx * nx + ny * ny + one);
			/* max(x, 0) and min(x, 255) with x first: a NaN gives 0 and 255 as std::max
			 * and std::min with x second do. */
			const cv::v_float32x4 v = cv::v_min(
			    full * cv::v_max((nx * l0 + ny * l1 + l2) * inv, zero), full);
			/* Half up, exactly: the integer part, plus one where the fraction is >=
			 * 0.5. */
			const cv::v_int32x4 whole = cv::v_trunc(v);
			level[j]
			    = whole - cv::v_reinterpret_as_s32(v - cv::v_cvt_f32(whole) >= half);
		}
		cv::v_store(out + c, packBytes(level));
	}
#endif
	for (; c < w; c++)
		out[c] = shadePixel(row, up, down, c, w, z, light, halfInvS);
}

/* relief.png's colour of pixel c: the diverging scale at D / scale, shaded. Undrawn pixels are
 * left as they are. */
inline void reliefPixel(
    const float *d, const uint8_t *drawn, const uint8_t *shade, int c, float invScale, uint8_t *o)
{
	if (!drawn[c])
		return;
	const cv::Vec3f col = diverging(d[c] * invScale);
	const float s = 0.45f + 0.55f * (static_cast<float>(shade[c]) * (1.0f / 255.0f));
	o[3 * c] = cv::saturate_cast<uint8_t>(col[0] * s);
	o[3 * c + 1] = cv::saturate_cast<uint8_t>(col[1] * s);
	o[3 * c + 2] = cv::saturate_cast<uint8_t>(col[2] * s);
}

/* reliefPixel over a row of w pixels. */
void reliefRow(
    const float *d, const uint8_t *drawn, const uint8_t *shade, int w, float invScale, uint8_t *o)
{
	int c = 0;
#if CV_SIMD128
	/* diverging()'s ends and steps, as it computes them (cv::Vec3f arithmetic is per float). */
	const cv::Vec3f &white = kDivergingWhite;
	const cv::Vec3f toBlue = kDivergingBlue - white, toRed = kDivergingRed - white;
	const cv::v_float32x4 is = cv::v_setall_f32(invScale), lo = cv::v_setall_f32(-1.0f),
			      hi = cv::v_setall_f32(1.0f), zero = cv::v_setzero_f32(),
			      base = cv::v_setall_f32(0.45f), share = cv::v_setall_f32(0.55f),
			      perLevel = cv::v_setall_f32(1.0f / 255.0f);
	for (; c + 16 <= w; c += 16) {
		const cv::v_uint8x16 shade16 = cv::v_load(shade + c);
		cv::v_int32x4 channel[3][4];
		for (int j = 0; j < 4; j++) {
			const cv::v_float32x4 t
			    = clampLanes(cv::v_load(d + c + 4 * j) * is, lo, hi);
			const cv::v_float32x4 s
			    = base + share * (quarterAsFloat(shade16, j) * perLevel);
			const cv::v_float32x4 negative = t < zero, minusT = zero - t;
			for (int k = 0; k < 3; k++) {
				const cv::v_float32x4 w0 = cv::v_setall_f32(white[k]);
				const cv::v_float32x4 col = cv::v_select(negative,
				    w0 + minusT * cv::v_setall_f32(toBlue[k]),
				    w0 + t * cv::v_setall_f32(toRed[k]));
				channel[k][j] = cv::v_round(col * s);
			}
		}
		const cv::v_uint8x16 drawn16 = cv::v_load(drawn + c) != cv::v_setzero_u8();
		cv::v_uint8x16 old[3];
		cv::v_load_deinterleave(o + 3 * c, old[0], old[1], old[2]);
		cv::v_store_interleave(o + 3 * c,
		    cv::v_select(drawn16, packBytes(channel[0]), old[0]),
		    cv::v_select(drawn16, packBytes(channel[1]), old[1]),
		    cv::v_select(drawn16, packBytes(channel[2]), old[2]));
	}
#endif
	for (; c < w; c++)
		reliefPixel(d, drawn, shade, c, invScale, o);
}

/* relief16.png's value of pixel c: D in units about zero, rounded half up, in [1, 65535] (0: no
 * data, left as it is). */
inline void relief16Pixel(
    const float *d, const uint8_t *drawn, int c, double zero, double inv, uint16_t *o)
{
	if (drawn[c])
		o[c] = static_cast<uint16_t>(
		    std::clamp<long>(roundPositive(std::max(0.0, zero + d[c] * inv)), 1, 65535));
}

/* relief16Pixel over a row of w pixels, 8 at a time in doubles where the vector unit has them. */
void relief16Row(const float *d, const uint8_t *drawn, int w, double zero, double inv, uint16_t *o)
{
	int c = 0;
#if CV_SIMD128_64F
	const cv::v_float64x2 z
	    = cv::v_setall_f64(zero),
	    k = cv::v_setall_f64(inv), none = cv::v_setzero_f64(), half = cv::v_setall_f64(0.5),
	    /* Past 65535 all is 65535: the truncation to 32 bits never overflows. */
	    top = cv::v_setall_f64(65536.0);
	const cv::v_int32x4 lo = cv::v_setall_s32(1), hi = cv::v_setall_s32(65535);
	for (; c + 8 <= w; c += 8) {
		cv::v_int32x4 q[2];
		for (int j = 0; j < 2; j++) {
			const cv::v_float32x4 f = cv::v_load(d + c + 4 * j);
			/* max(x, 0) with x first: a NaN gives 0 as std::max(0.0, x) does. */
			auto units = [&](const cv::v_float64x2 &x) {
				return cv::v_trunc(
				    cv::v_min(cv::v_max(z + x * k, none) + half, top));
			};
			q[j] = cv::v_max(cv::v_min(cv::v_combine_low(units(cv::v_cvt_f64(f)),
						       units(cv::v_cvt_f64_high(f))),
					     hi),
			    lo);
		}
		const cv::v_uint16x8 value = cv::v_pack_u(q[0], q[1]);
		/* The byte mask widened with its sign: 0xff becomes 0xffff. */
		cv::v_int16x8 mask, unused;
		cv::v_expand(
		    cv::v_reinterpret_as_s8(cv::v_load_low(drawn + c) != cv::v_setzero_u8()), mask,
		    unused);
		cv::v_store(
		    o + c, cv::v_select(cv::v_reinterpret_as_u16(mask), value, cv::v_load(o + c)));
	}
#endif
	for (; c < w; c++)
		relief16Pixel(d, drawn, c, zero, inv, o);
}

/* An image with room for a legend strip below. */
Image makeLegendImage(int width, int height)
{
	return makeImage(std::max(width, 360), height + kLegendStrip, 3, 8, 255);
}

/* The legend strip under the first imageRows rows: a colour bar and a scale bar. */
void drawLegend(cv::Mat &out, int imageRows, double mmPerPx,
    const std::function<cv::Vec3f(float)> &ramp, const std::string &lo, const std::string &mid,
    const std::string &hi)
{
	const int barW = std::min(256, out.cols / 3), barX = 12, barY = imageRows + 14;
	for (int x = 0; x < barW; x++) {
		const cv::Vec3f c = ramp(static_cast<float>(x) / (barW - 1));
		cv::line(
		    out, {barX + x, barY}, {barX + x, barY + 14}, cv::Scalar(c[0], c[1], c[2]));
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
		cv::rectangle(
		    out, {sx, sy - 3}, {sx + lenPx, sy + 3}, cv::Scalar(20, 20, 20), cv::FILLED);
		putLabel(out, fmt(len >= 1 ? "%.0f mm" : "%.1f mm", len), {sx, sy + 25});
	}
}

} // namespace

const char *reliefSourceName(ReliefSource source)
{
	return source == ReliefSource::Smooth ? "smooth" : "patch";
}

namespace
{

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
	const int w = static_cast<int>(std::ceil((xmax - xmin) / S)) + 1,
		  h = static_cast<int>(std::ceil((ymax - ymin) / S)) + 1;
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
	cv::Mat mask(h, w, CV_8U), d(h, w, CV_32F, cv::Scalar(0)),
	    rgb(h, w, CV_8UC3, cv::Scalar::all(255));
	std::vector<cv::Vec3f> colourSum(
	    colour ? static_cast<size_t>(w) * h : 0, cv::Vec3f(0, 0, 0));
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
					const cv::Vec3f v
					    = colourSum[static_cast<size_t>(r) * w + c] / px[0];
					rgb.at<cv::Vec3b>(r, c)
					    = cv::Vec3b(cv::saturate_cast<uint8_t>(v[0]),
						cv::saturate_cast<uint8_t>(v[1]),
						cv::saturate_cast<uint8_t>(v[2]));
				}
			}
		}
	/* Holes up to 2 px, or up to 2 of the base's point spacings (its points over its disc)
	 * when the pixel is finer than that (each point is drawn to its own pixel only): the
	 * closing of the mask, filled with the mean of the drawn pixels near. */
	const double baseSpacing
	    = std::sqrt(0.25 * M_PI * (xmax - xmin) * (ymax - ymin) / std::max<size_t>(m, 1));
	const int hole = std::clamp(static_cast<int>(std::ceil(2.0 * baseSpacing / S)), 2, 8);
	cv::Mat filled;
	cv::morphologyEx(mask, filled, cv::MORPH_CLOSE,
	    cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * hole + 1, 2 * hole + 1}));
	for (int r = 0; r < h; r++)
		for (int c = 0; c < w; c++) {
			if (!filled.at<uint8_t>(r, c) || mask.at<uint8_t>(r, c))
				continue;
			double sd = 0;
			cv::Vec3d sc(0, 0, 0);
			int cnt = 0;
			for (int q = std::max(0, r - hole); q <= std::min(h - 1, r + hole); q++)
				for (int e = std::max(0, c - hole); e <= std::min(w - 1, c + hole);
				     e++)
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
				rgb.at<cv::Vec3b>(r, c)
				    = cv::Vec3b(cv::saturate_cast<uint8_t>(sc[0] / cnt),
					cv::saturate_cast<uint8_t>(sc[1] / cnt),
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
				const float gx = (d.at<float>(r, std::min(c + 1, w - 1))
						     - d.at<float>(r, std::max(c - 1, 0)))
				    / float(2 * S);
				const float gy = (d.at<float>(std::min(r + 1, h - 1), c)
						     - d.at<float>(std::max(r - 1, 0), c))
				    / float(2 * S);
				const float nx = -3.0f * gx, ny = -3.0f * gy,
					    inv = 1.0f / std::sqrt(nx * nx + ny * ny + 1.0f);
				const float sh
				    = std::max(0.0f, (nx * L[0] + ny * L[1] + L[2]) * inv);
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
	putLabel(out, "base, seen from below",
	    {std::min(sx + lenPx + 30, std::max(out.cols - 200, 0)), sy + 5});
}

/* The splat's planes as the painters read them. */
struct Canvas {
	int w = 0, h = 0;
	size_t npx = 0;
	double S = 0.0, xmin = 0.0, ymax = 0.0;
	const float *dp = nullptr; // the relief per pixel
	const uint8_t *fp = nullptr; // drawn (or a closed hole)
	const int32_t *cells = nullptr; // the cell per pixel (when asked)
	const uint8_t *shade = nullptr; // hill shading in 1/255 steps (when asked)
	float sp(size_t p) const { return static_cast<float>(shade[p]) * (1.0f / 255.0f); }
	cv::Point toPx(const Eigen::Vector2d &pt) const
	{
		return cv::Point(static_cast<int>(std::lround((pt.x() - xmin) / S)),
		    static_cast<int>(std::lround((ymax - pt.y()) / S)));
	}
};

/* The relief's scale: the 99th percentile of |D| over drawn pixels, capped at a few robust
 * sigmas so that lids or an inner wall do not wash the decoration out. */
double reliefScale(const Canvas &canvas, bool wanted, double dScale, double fallback)
{
	const size_t npx = canvas.npx;
	const float *dp = canvas.dp;
	const uint8_t *fp = canvas.fp;
	double scale = 0.0;
	if (wanted) {
		/* Over every third pixel that is drawn: a histogram of |D| on all cores finds the
		 * bin that holds the percentile's rank, and only that bin's values are ordered (the
		 * same value as ordering them all). */
		constexpr int kBins = 4096;
		const int bands = std::clamp(cv::getNumThreads(), 1, 16);
		std::vector<std::vector<uint32_t>> hist(bands, std::vector<uint32_t>(kBins + 1, 0));
		std::vector<float> bandMax(bands, 0.0f);
		const size_t samples = (npx + 2) / 3;
		auto sampleRange = [&](int b) {
			return std::pair<size_t, size_t> {
			    samples * b / bands * 3, samples * (b + 1) / bands * 3};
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
		/* The value of rank q among the sampled |D|: its bin from the histogram, then only
		 * that bin's values ordered. */
		auto valueAtRank = [&](size_t q) {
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
			return static_cast<double>(inBin[q - below]);
		};
		if (count > 0) {
			scale = valueAtRank(std::min(count - 1, static_cast<size_t>(0.99 * count)));
			scale = std::min(scale, std::max(6.0 * dScale, 0.05));
			/* Decoration on a small share of the wall (a band, a stamp) is above the
			 * noise but under the 99th percentile: the scale reaches the 90th
			 * percentile of the pixels beyond 4 sigmas (and 0.01 mm) when they are 50
			 * or more, so that it is drawn in its colours and not saturated; a plain
			 * wall keeps the scale above. */
			const double noise = std::max(4.0 * dScale, 0.01);
			const int noiseBin = binOf(static_cast<float>(noise));
			size_t quiet = 0;
			for (int b = 0; b < bands; b++)
				for (int k = 0; k <= noiseBin; k++)
					quiet += hist[b][k];
			const size_t loud = count - quiet;
			if (loud >= 50) {
				const double feature
				    = valueAtRank(quiet + static_cast<size_t>(0.9 * (loud - 1)));
				scale = std::max(scale, feature);
			}
		}
	}
	if (!(scale > 0))
		scale = std::max(fallback, 1e-3);
	return scale;
}

/* relief.png: the relief in a diverging colour scale to +-scale, shaded, with its bar. */
void drawRelief(const Canvas &canvas, double scale, const RasterOptions &options, RasterResult &res)
{
	const int w = canvas.w;
	const int h = canvas.h;
	const double S = canvas.S;
	res.relief = makeLegendImage(w, h);
	cv::Mat out = wrap(res.relief);
	const float invScale = static_cast<float>(1.0 / scale);
	forRows(h, [&](int r) {
		const size_t p = static_cast<size_t>(r) * w;
		reliefRow(canvas.dp + p, canvas.fp + p, canvas.shade + p, w, invScale,
		    out.ptr<uint8_t>(r));
	});
	drawLegend(
	    out, h, S, [](float t) { return diverging(2 * t - 1); }, fmt("-%.2f mm", scale), "0",
	    fmt("+%.2f mm", scale));
	if (options.onImage)
		options.onImage("relief.png", res.relief, res.dpi);
}

/* sections.png: the cells in colours over the shading, the grid, the appendages and the prime
 * meridian. */
void drawSections(
    const Canvas &canvas, const UnfoldResult &u, const RasterOptions &options, RasterResult &res)
{
	const int w = canvas.w;
	const int h = canvas.h;
	const int rows = u.rows;
	const int cols = u.cols;
	const int stride = u.cols + 1;
	const size_t n = u.x.size();
	static const cv::Vec3f palette[] = {{230, 159, 0}, {86, 180, 233}, {0, 158, 115},
	    {240, 228, 66}, {0, 114, 178}, {213, 94, 0}, {204, 121, 167}, {150, 150, 150}};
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
		/* Locals: see forRows. */
		const Canvas pixels = canvas;
		const size_t W = static_cast<size_t>(pixels.w);
		const cv::Vec3f *const colourOf = cellColour.data();
		uint8_t *const img = o;
		for (size_t p = static_cast<size_t>(row) * W; p < static_cast<size_t>(row + 1) * W;
		     p++) {
			if (!pixels.fp[p] || pixels.cells[p] < 0)
				continue;
			const cv::Vec3f &col = colourOf[pixels.cells[p]];
			const float s = 0.7f + 0.3f * pixels.sp(p);
			img[3 * p] = cv::saturate_cast<uint8_t>(col[0] * s);
			img[3 * p + 1] = cv::saturate_cast<uint8_t>(col[1] * s);
			img[3 * p + 2] = cv::saturate_cast<uint8_t>(col[2] * s);
		}
	});
	const int seam = u.seamColumn;
	const cv::Scalar grid(40, 40, 40);
	auto node = [&](int i, int j, bool leftSide) {
		return canvas.toPx(leftSide ? u.developedControlPointsLeft[i * stride + j]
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
	/* The appendages (part 2: handles, lugs, spouts) in their own colour where they stand on
	 * the wall, over the grid and under the meridian: each point at its developed (x, y), which
	 * it has though it is not developed. */
	if (u.part.size() == n)
		for (size_t k = 0; k < n; k++) {
			if (u.part[k] != 2)
				continue;
			const cv::Point q = canvas.toPx(Eigen::Vector2d(u.x[k], u.y[k]));
			if (q.x < 0 || q.y < 0 || q.x >= w || q.y >= h)
				continue;
			uint8_t *px = o + 3 * (static_cast<size_t>(q.y) * w + q.x);
			px[0] = kAppendageColour[0];
			px[1] = kAppendageColour[1];
			px[2] = kAppendageColour[2];
		}
	std::vector<cv::Point> meridian;
	for (int i = 0; i <= rows; i++)
		meridian.push_back(node(i, 0, false));
	cv::polylines(out, meridian, false, cv::Scalar(220, 20, 20), 2, cv::LINE_AA);
	if (options.onImage)
		options.onImage("sections.png", res.sections, res.dpi);
}

/* relief16.png: the relief in 16 bits about relief16Zero, 32000 units to the largest |relief|. */
void drawRelief16(const Canvas &canvas, const UnfoldResult &u, bool smooth,
    const RasterOptions &options, RasterResult &res)
{
	const int w = canvas.w;
	const int h = canvas.h;
	const float *dp = canvas.dp;
	const uint8_t *fp = canvas.fp;
	const double maxAbs = std::max(smooth ? u.maxAbsRelief : u.maxAbsD, 1e-6);
	res.relief16MmPerUnit = maxAbs / 32000.0;
	res.relief16 = makeImage(w, h, 1, 16, 0);
	auto *o = reinterpret_cast<uint16_t *>(res.relief16.data.data());
	const double inv = 1.0 / res.relief16MmPerUnit, zero = res.relief16Zero;
	forRows(h, [&](int r) {
		const size_t row = static_cast<size_t>(r) * w;
		relief16Row(dp + row, fp + row, w, zero, inv, o + row);
	});
	if (options.onImage)
		options.onImage("relief16.png", res.relief16, res.dpi);
}

/* distortion.png: each cell's stretch along the rows and along the meridian, two panels. */
void drawDistortion(
    const Canvas &canvas, const UnfoldResult &u, const RasterOptions &options, RasterResult &res)
{
	const int w = canvas.w;
	const int h = canvas.h;
	const double S = canvas.S;
	const uint8_t *fp = canvas.fp;
	const int32_t *cells = canvas.cells;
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
			/* Locals: see forRows. */
			const int W = w, H = h, panelW = pw, x0 = ox, nc = ncells, at = 3 * panel;
			const uint8_t *const f = fp;
			const int32_t *const cell = cells;
			const std::array<uint8_t, 6> *const colourOf = cellColour.data();
			uint8_t *o = out.ptr<uint8_t>(r + 22);
			for (int c = 0; c < panelW; c++) {
				const size_t p = static_cast<size_t>(std::min(2 * r, H - 1)) * W
				    + std::min(2 * c, W - 1);
				const int id = cell[p];
				if (!f[p] || id < 0 || id >= nc)
					continue;
				const uint8_t *col = &colourOf[id][at];
				o[3 * (c + x0)] = col[0];
				o[3 * (c + x0) + 1] = col[1];
				o[3 * (c + x0) + 2] = col[2];
			}
		});
		const auto &ds = u.distortionSummary;
		putLabel(out,
		    panel == 0 ? fmt("along rows: max %.3f", ds.rowMax)
			       : fmt("along the meridian: max %.3f", ds.meridianMax),
		    {ox + 4, 15});
	}
	drawLegend(out, ph + 22, 2 * S, sequential, "0 %", "2.5 %", "5 % stretch");
	if (options.onImage)
		options.onImage("distortion.png", res.distortion, res.dpi);
}

} // namespace

RasterResult renderImages(
    const cloud::PointCloud &cloud, const UnfoldResult &u, const RasterOptions &options)
{
	RasterResult res;
	/* The kept points splatted into the developed plane (splat.h). */
	SplatOptions so;
	so.mmPerPx = options.mmPerPx;
	so.dpi = options.dpi;
	so.targetWidthPx = options.targetWidthPx;
	so.holeFillPx = options.holeFillPx;
	so.maxSidePx = options.maxSidePx;
	so.cells = options.sections || options.distortion;
	so.reliefSource = options.reliefSource;
	Splat splat = splatPoints(cloud, u, so);
	if (!splat.status.ok()) {
		res.status = splat.status;
		return res;
	}
	const bool smooth = splat.reliefSource == ReliefSource::Smooth;
	res.reliefSource = splat.reliefSource;
	const int w = splat.width, h = splat.height;
	const double S = splat.mmPerPx, xmin = splat.x0, ymax = splat.y0,
		     dScale = splat.reliefScaleMm;
	const size_t npx = static_cast<size_t>(w) * h;
	const bool colour = splat.colour;
	res.mmPerPx = S;
	res.dpi = 25.4 / S;
	res.width = w;
	res.height = h;
	res.x0 = xmin;
	res.y0 = ymax;
	res.unfolded = std::move(splat.colourImage);
	uint8_t *rgb = res.unfolded.data.data();
	float *dOut = splat.relief.get();
	const cv::Mat dImg(h, w, CV_32F, dOut);
	const uint8_t *fp = splat.drawn.get();
	const int32_t *cells = splat.cells.get();
	res.timingsMs["splat"] = splat.ms;
	auto t0 = Clock::now();
	const bool needShade = !colour || options.relief || options.sections;

	/* Hill shading of D (light from the upper left), central differences, in 1/255 steps; not
	 * needed when only the colour image of a coloured cloud is asked for (the dial's
	 * re-render). */
	std::unique_ptr<uint8_t[]> shade(
	    needShade ? new uint8_t[npx] : nullptr); // every pixel written below
	if (needShade) {
		const float zf = 3.0f;
		const cv::Vec3f L = cv::normalize(cv::Vec3f(-1.0f, -1.0f, 1.4142f));
		const float inv2S = static_cast<float>(0.5 / S);
		forRows(h, [&](int r) {
			shadeRow(dImg.ptr<float>(r), dImg.ptr<float>(std::max(r - 1, 0)),
			    dImg.ptr<float>(std::min(r + 1, h - 1)), w, zf, L, inv2S,
			    shade.get() + static_cast<size_t>(r) * w);
		});
	}
	const float *dp = dOut;
	const uint8_t *sh = shade.get();
	auto sp = [sh](size_t p) { return static_cast<float>(sh[p]) * (1.0f / 255.0f); };

	/* unfolded.png: the colour is in place; a cloud without colour shows its shaded relief. */
	if (!colour)
		forRows(h, [&](int r) {
			for (size_t p = static_cast<size_t>(r) * w;
			     p < static_cast<size_t>(r + 1) * w; p++)
				if (fp[p])
					rgb[3 * p] = rgb[3 * p + 1] = rgb[3 * p + 2]
					    = cv::saturate_cast<uint8_t>(40 + 215 * sp(p));
		});

	if (options.onImage)
		options.onImage("unfolded.png", res.unfolded, res.dpi);
	/* The images that take longest to encode are drawn first (relief, then sections), so that
	 * their encoding overlaps the drawing of the others. */
	Canvas canvas;
	canvas.w = w;
	canvas.h = h;
	canvas.npx = npx;
	canvas.S = S;
	canvas.xmin = xmin;
	canvas.ymax = ymax;
	canvas.dp = dp;
	canvas.fp = fp;
	canvas.cells = cells;
	canvas.shade = sh;
	/* The relief's scale (reliefScale), then the images. */
	const double scale
	    = reliefScale(canvas, options.relief, dScale, smooth ? u.maxAbsRelief : u.maxAbsD);
	res.reliefScaleMm = scale;

	if (options.relief)
		drawRelief(canvas, scale, options, res);

	if (options.sections)
		drawSections(canvas, u, options, res);

	if (options.relief16)
		drawRelief16(canvas, u, smooth, options, res);

	if (options.distortion && !u.distortion.empty())
		drawDistortion(canvas, u, options, res);
	if (options.base && !u.baseIndex.empty()) {
		drawBase(cloud, u, S, res);
		if (options.onImage && !res.base.empty())
			options.onImage("base.png", res.base, res.dpi);
	}
	res.timingsMs["render"] = msSince(t0);
	return res;
}

std::array<uint8_t, 3> thicknessColour(double t)
{
	/* The ramp from its pale yellow on: its white start is the background's. */
	const cv::Vec3f c
	    = sequential(0.15f + 0.85f * std::clamp(static_cast<float>(t), 0.0f, 1.0f));
	return {cv::saturate_cast<uint8_t>(c[0]), cv::saturate_cast<uint8_t>(c[1]),
	    cv::saturate_cast<uint8_t>(c[2])};
}

ThicknessImage renderThickness(const UnfoldResult &u, const RasterResult &grid)
{
	ThicknessImage out;
	const int w = grid.width, h = grid.height;
	const double S = grid.mmPerPx;
	const size_t n = u.x.size();
	if (w <= 0 || h <= 0 || !(S > 0.0) || u.thickness.size() != n || u.kept.size() != n)
		return out;
	/* Per pixel: the count and sum of the exterior's kept points' thickness. */
	cv::Mat sums(h, w, CV_32FC2, cv::Scalar::all(0));
	for (size_t k = 0; k < n; k++) {
		if (!u.kept[k] || !std::isfinite(u.thickness[k]))
			continue;
		const int c = static_cast<int>(std::floor((u.x[k] - grid.x0) / S)),
			  r = static_cast<int>(std::floor((grid.y0 - u.y[k]) / S));
		if (c < 0 || c >= w || r < 0 || r >= h)
			continue;
		cv::Vec2f &px = sums.at<cv::Vec2f>(r, c);
		px[0] += 1.0f;
		px[1] += u.thickness[k];
	}
	const int R = std::clamp(static_cast<int>(std::lround(1.5 * u.pointSpacingMm / S)), 1, 64);
	cv::boxFilter(sums, sums, -1, cv::Size(2 * R + 1, 2 * R + 1), cv::Point(-1, -1), false,
	    cv::BORDER_CONSTANT);
	cv::Mat t(h, w, CV_32F, cv::Scalar(0));
	cv::Mat mask(h, w, CV_8U, cv::Scalar(0));
	std::vector<float> values;
	for (int r = 0; r < h; r++)
		for (int c = 0; c < w; c++) {
			const cv::Vec2f &px = sums.at<cv::Vec2f>(r, c);
			if (px[0] < 0.5f)
				continue;
			const float th = px[1] / px[0];
			t.at<float>(r, c) = th;
			mask.at<uint8_t>(r, c) = 255;
			values.push_back(th);
		}
	if (values.empty())
		return out;
	out.pixels = values.size();
	auto quantile = [&](double q) {
		std::vector<float> tmp = values;
		auto at = tmp.begin() + static_cast<ptrdiff_t>(q * (tmp.size() - 1));
		std::nth_element(tmp.begin(), at, tmp.end());
		return static_cast<double>(*at);
	};
	out.minMm = *std::min_element(values.begin(), values.end());
	out.maxMm = *std::max_element(values.begin(), values.end());
	out.medianMm = quantile(0.5);
	out.loMm = quantile(0.01);
	out.hiMm = quantile(0.99);
	if (!(out.hiMm - out.loMm > 0.05)) {
		out.loMm -= 0.05;
		out.hiMm += 0.05;
	}
	out.image = makeLegendImage(w, h);
	cv::Mat img = wrap(out.image);
	const double lo = out.loMm, span = out.hiMm - out.loMm;
	forRows(h, [&](int r) {
		const float *tr = t.ptr<float>(r);
		const uint8_t *mr = mask.ptr<uint8_t>(r);
		cv::Vec3b *o = img.ptr<cv::Vec3b>(r);
		for (int c = 0; c < w; c++)
			if (mr[c]) {
				const std::array<uint8_t, 3> col
				    = thicknessColour((tr[c] - lo) / span);
				o[c] = cv::Vec3b(col[0], col[1], col[2]);
			}
	});
	drawLegend(
	    img, h, S, [](float x) { return sequential(0.15f + 0.85f * x); },
	    fmt("%.1f mm", out.loMm), fmt("%.1f", 0.5 * (out.loMm + out.hiMm)),
	    fmt("%.1f mm", out.hiMm));
	return out;
}

} // namespace relicscan::unfold
