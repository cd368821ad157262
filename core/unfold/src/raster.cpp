#include "relicscan/unfold/raster.h"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <png.h>
#include <zlib.h>

#include "relicscan/common/atomic_dir.h"

namespace relicscan::unfold {

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0)
{
	return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

Image makeImage(int width, int height, int channels, int bits, uint8_t fill)
{
	Image img;
	img.width = width;
	img.height = height;
	img.channels = channels;
	img.bits = bits;
	img.data.assign(static_cast<size_t>(width) * height * channels * (bits / 8), fill);
	return img;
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

namespace {

/* libpng directly: it writes pHYs, and OpenCV's imgcodecs would pull in GDAL and a hundred more
 * libraries at start-up. sink(data, size) takes the encoded bytes as they come; false when
 * libpng failed. */
template<typename Sink>
bool encodePngTo(const ImageView &image, double dpi, Sink &sink)
{
	png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
	if (!png)
		return false;
	png_infop info = png_create_info_struct(png);
	if (!info || setjmp(png_jmpbuf(png))) {
		png_destroy_write_struct(&png, info ? &info : nullptr);
		return false;
	}
	png_set_write_fn(
		png, &sink,
		[](png_structp p, png_bytep data, png_size_t len) { (*static_cast<Sink *>(png_get_io_ptr(p)))(data, len); },
		nullptr);
	const int colorType = image.channels == 3 ? PNG_COLOR_TYPE_RGB
			      : image.channels == 4 ? PNG_COLOR_TYPE_RGBA
						    : PNG_COLOR_TYPE_GRAY;
	png_set_IHDR(png, info, image.width, image.height, image.bits, colorType, PNG_INTERLACE_NONE,
		     PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
	if (dpi > 0) {
		const auto ppm = static_cast<png_uint_32>(std::lround(dpi / 0.0254));
		png_set_pHYs(png, info, ppm, ppm, PNG_RESOLUTION_METER);
	}
	png_set_compression_level(png, 1);
	png_set_compression_strategy(png, Z_RLE); // fast, and good on filtered image rows
	png_set_compression_buffer_size(png, 256 * 1024);
	png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
	png_write_info(png, info);
	if (image.bits == 16 && std::endian::native == std::endian::little)
		png_set_swap(png);
	const size_t rowBytes = static_cast<size_t>(image.width) * image.channels * (image.bits / 8);
	for (int y = 0; y < image.height; y++)
		png_write_row(png, const_cast<png_bytep>(image.data + y * rowBytes));
	png_write_end(png, nullptr);
	png_destroy_write_struct(&png, &info);
	return true;
}

} // namespace

std::vector<uint8_t> encodePng(ImageView image, double dpi)
{
	std::vector<uint8_t> out;
	out.reserve(static_cast<size_t>(image.width) * image.height * image.channels * image.bits / 16);
	auto sink = [&out](const uint8_t *data, size_t len) { out.insert(out.end(), data, data + len); };
	if (!encodePngTo(image, dpi, sink))
		out.clear();
	return out;
}

Status writePng(const std::filesystem::path &path, ImageView image, double dpi)
{
	if (image.empty())
		return {StatusCode::Internal, "no image to write to " + path.string()};
	AtomicFile file;
	if (Status s = file.open(path); !s.ok())
		return s;
	/* Straight into the file: no copy of the encoded image in memory. */
	auto sink = [&file](const uint8_t *data, size_t len) { (void)file.write(data, len); };
	if (!encodePngTo(image, dpi, sink))
		return {StatusCode::Internal, "cannot encode " + path.string() + " (libpng)"};
	return file.commit();
}

RasterResult renderImages(const cloud::PointCloud &cloud, const UnfoldResult &u, const RasterOptions &options)
{
	RasterResult res;
	auto t0 = Clock::now();
	const size_t n = u.x.size();
	double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
	for (size_t k = 0; k < n; k++) {
		if (!u.kept[k])
			continue;
		xmin = std::min<double>(xmin, u.x[k]);
		xmax = std::max<double>(xmax, u.x[k]);
		ymin = std::min<double>(ymin, u.y[k]);
		ymax = std::max<double>(ymax, u.y[k]);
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
	if (W > options.maxSidePx || H > options.maxSidePx) {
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
			dSample.push_back(u.d[k]);
	std::sort(dSample.begin(), dSample.end());
	const double dMedian = dSample.empty() ? 0.0 : dSample[dSample.size() / 2];
	std::vector<double> dev;
	for (double v : dSample)
		dev.push_back(std::abs(v - dMedian));
	std::sort(dev.begin(), dev.end());
	const double dScale = dev.empty() ? 0.0 : 1.4826 * dev[dev.size() / 2];
	const float softD = static_cast<float>(3.0 * dScale + 0.05);
	const int rad = static_cast<int>(std::floor(std::clamp(0.9 * u.pointSpacingMm / S, 0.0, 4.0)));

	struct Acc {
		float w, d, r, g, b;
	};
	const size_t npx = static_cast<size_t>(w) * h;
	std::vector<Acc> acc(npx, Acc{0, 0, 0, 0, 0});
	cv::Mat cellId(h, w, CV_32S, cv::Scalar(-1));
	int *cells = cellId.ptr<int>();
	const float invS = static_cast<float>(1.0 / S);
	const float fmed = static_cast<float>(dMedian);
	for (size_t k = 0; k < n; k++) {
		if (!u.kept[k])
			continue;
		const int c = std::min(w - 1, static_cast<int>((u.x[k] - xmin) * invS));
		const int r = std::min(h - 1, static_cast<int>((ymax - u.y[k]) * invS));
		const float dd = (u.d[k] - fmed) / softD;
		const float wd = 1.0f / (1.0f + dd * dd);
		Acc &a = acc[static_cast<size_t>(r) * w + c];
		a.w += wd;
		a.d += wd * u.d[k];
		if (colour) {
			a.r += wd * cloud.colors[k][0];
			a.g += wd * cloud.colors[k][1];
			a.b += wd * cloud.colors[k][2];
		}
		cells[static_cast<size_t>(r) * w + c] = u.cell[k];
	}
	/* Box sums of radius R = max(rad, holeFillPx), separable, into one extra buffer: the
	 * horizontal pass row by row, the vertical pass in place with a ring of rows. */
	const int R = std::max(rad, std::max(options.holeFillPx, 0));
	std::vector<Acc> around;
	if (R > 0) {
		around.resize(npx);
		auto add = [](Acc &x, const Acc &y, float s) {
			x.w += s * y.w;
			x.d += s * y.d;
			x.r += s * y.r;
			x.g += s * y.g;
			x.b += s * y.b;
		};
		cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &rr) {
			for (int r = rr.start; r < rr.end; r++) {
				const Acc *row = &acc[static_cast<size_t>(r) * w];
				Acc *o = &around[static_cast<size_t>(r) * w];
				Acc run{0, 0, 0, 0, 0};
				for (int c = 0; c < std::min(R, w); c++)
					add(run, row[c], 1);
				for (int c = 0; c < w; c++) {
					if (c + R < w)
						add(run, row[c + R], 1);
					if (c - R - 1 >= 0)
						add(run, row[c - R - 1], -1);
					o[c] = run;
				}
			}
		});
		cv::parallel_for_(cv::Range(0, w), [&](const cv::Range &cr) {
			const int c0 = cr.start, nc = cr.end - cr.start;
			const int ringRows = 2 * R + 2;
			std::vector<Acc> ring(static_cast<size_t>(ringRows) * nc), run(nc, Acc{0, 0, 0, 0, 0});
			auto src = [&](int r) { return &around[static_cast<size_t>(r) * w + c0]; };
			for (int r = 0; r < std::min(R, h); r++) {
				std::copy(src(r), src(r) + nc, &ring[static_cast<size_t>(r % ringRows) * nc]);
				for (int c = 0; c < nc; c++)
					add(run[c], src(r)[c], 1);
			}
			for (int r = 0; r < h; r++) {
				if (r + R < h) {
					Acc *keep = &ring[static_cast<size_t>((r + R) % ringRows) * nc];
					std::copy(src(r + R), src(r + R) + nc, keep);
					for (int c = 0; c < nc; c++)
						add(run[c], keep[c], 1);
				}
				if (r - R - 1 >= 0) {
					const Acc *gone = &ring[static_cast<size_t>((r - R - 1) % ringRows) * nc];
					for (int c = 0; c < nc; c++)
						add(run[c], gone[c], -1);
				}
				std::copy(run.begin(), run.end(), src(r));
			}
		}, 2.0);
	}
	/* Drawn: pixels holding a point, or with a splat footprint over them. */
	cv::Mat mask(h, w, CV_8U);
	for (size_t p = 0; p < npx; p++)
		mask.ptr<uint8_t>()[p] = (acc[p].w > 1e-6f || (rad > 0 && around[p].w > 1e-6f)) ? 255 : 0;
	/* Holes up to holeFillPx: a closing of the mask, values from the box sums. */
	cv::Mat filled = mask;
	if (options.holeFillPx > 0) {
		const int k = 2 * options.holeFillPx + 1;
		cv::morphologyEx(mask, filled, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
	}
	{
		const uint8_t *fp = filled.ptr<uint8_t>(), *mp = mask.ptr<uint8_t>();
		for (size_t p = 0; p < npx; p++) {
			if (rad > 0 && mp[p]) {
				const Acc &a = around[p];
				Acc &c = acc[p];
				c = Acc{c.w + 0.15f * (a.w - c.w), c.d + 0.15f * (a.d - c.d), c.r + 0.15f * (a.r - c.r),
					c.g + 0.15f * (a.g - c.g), c.b + 0.15f * (a.b - c.b)};
			} else if (fp[p] && !mp[p] && R > 0 && around[p].w > 0) {
				acc[p] = around[p];
			}
		}
	}
	/* A pixel drawn by a footprint or a filled hole takes the cell of a point near it (only
	 * the sections and distortion images need cells). */
	if ((options.sections || options.distortion) && R > 0) {
		cv::Mat cellF, cellNear;
		cellId.convertTo(cellF, CV_32F); // ids < 2^24 are exact; -1 where no point
		cv::dilate(cellF, cellNear, cv::getStructuringElement(cv::MORPH_RECT, {2 * R + 1, 2 * R + 1}));
		const uint8_t *fp = filled.ptr<uint8_t>();
		const float *near = cellNear.ptr<float>();
		for (size_t p = 0; p < npx; p++)
			if (fp[p] && cells[p] < 0)
				cells[p] = static_cast<int>(near[p]);
	}
	std::vector<Acc>().swap(around);
	/* D per pixel: for the shading, relief and relief16 (not for the dial's colour image). */
	const bool needShade = !colour || options.relief || options.sections;
	cv::Mat dImg(h, w, CV_32F, cv::Scalar(0));
	if (needShade || options.relief16)
		for (size_t p = 0; p < npx; p++)
			dImg.ptr<float>()[p] = acc[p].w > 0 ? acc[p].d / acc[p].w : 0.0f;
	res.timingsMs["splat"] = msSince(t0);
	t0 = Clock::now();

	/* Hill shading of D (light from the upper left), central differences; not needed when only
	 * the colour image of a coloured cloud is asked for (the dial's re-render). */
	cv::Mat shade(h, w, CV_32F, cv::Scalar(0));
	if (needShade) {
		const float zf = 3.0f;
		const cv::Vec3f L = cv::normalize(cv::Vec3f(-1.0f, -1.0f, 1.4142f));
		const float inv2S = static_cast<float>(0.5 / S);
		cv::parallel_for_(cv::Range(0, h), [&](const cv::Range &rr) {
			for (int r = rr.start; r < rr.end; r++) {
				const float *row = dImg.ptr<float>(r);
				const float *up = dImg.ptr<float>(std::max(r - 1, 0));
				const float *down = dImg.ptr<float>(std::min(r + 1, h - 1));
				float *ps = shade.ptr<float>(r);
				for (int c = 0; c < w; c++) {
					const float gx = (row[std::min(c + 1, w - 1)] - row[std::max(c - 1, 0)]) * inv2S;
					const float gy = (down[c] - up[c]) * inv2S;
					const float nx = -zf * gx, ny = -zf * gy;
					const float inv = 1.0f / std::sqrt(nx * nx + ny * ny + 1.0f);
					ps[c] = std::max(0.0f, (nx * L[0] + ny * L[1] + L[2]) * inv);
				}
			}
		});
	}
	const uint8_t *fp = filled.ptr<uint8_t>();
	const float *dp = dImg.ptr<float>(), *sp = shade.ptr<float>();

	/* unfolded.png */
	res.unfolded = makeImage(w, h, 3, 8, 255);
	{
		uint8_t *o = res.unfolded.data.data();
		for (size_t p = 0; p < npx; p++, o += 3) {
			if (!fp[p])
				continue;
			if (colour) {
				const float inv = 1.0f / acc[p].w;
				o[0] = cv::saturate_cast<uint8_t>(acc[p].r * inv);
				o[1] = cv::saturate_cast<uint8_t>(acc[p].g * inv);
				o[2] = cv::saturate_cast<uint8_t>(acc[p].b * inv);
			} else {
				o[0] = o[1] = o[2] = cv::saturate_cast<uint8_t>(40 + 215 * sp[p]);
			}
		}
	}
	std::vector<Acc>().swap(acc);

	if (options.onImage)
		options.onImage("unfolded.png", res.unfolded, res.dpi);
	/* The relief's scale: the 99th percentile of |D| over drawn pixels, capped at a few robust
	 * sigmas so that lids or an inner wall do not wash the decoration out. */
	std::vector<float> absD;
	for (size_t p = 0; options.relief && p < npx; p += 3)
		if (fp[p])
			absD.push_back(std::abs(dp[p]));
	double scale = 0.0;
	if (!absD.empty()) {
		const size_t q = std::min(absD.size() - 1, static_cast<size_t>(0.99 * absD.size()));
		std::nth_element(absD.begin(), absD.begin() + q, absD.end());
		scale = absD[q];
	}
	scale = std::min(scale, std::max(6.0 * dScale, 0.05));
	if (!(scale > 0))
		scale = std::max(u.maxAbsD, 1e-3);
	res.reliefScaleMm = scale;

	if (options.relief) {
		res.relief = makeLegendImage(w, h);
		cv::Mat out = wrap(res.relief);
		const float invScale = static_cast<float>(1.0 / scale);
		for (int r = 0; r < h; r++) {
			uint8_t *o = out.ptr<uint8_t>(r);
			for (int c = 0; c < w; c++) {
				const size_t p = static_cast<size_t>(r) * w + c;
				if (!fp[p])
					continue;
				const cv::Vec3f col = diverging(dp[p] * invScale);
				const float s = 0.45f + 0.55f * sp[p];
				o[3 * c] = cv::saturate_cast<uint8_t>(col[0] * s);
				o[3 * c + 1] = cv::saturate_cast<uint8_t>(col[1] * s);
				o[3 * c + 2] = cv::saturate_cast<uint8_t>(col[2] * s);
			}
		}
		drawLegend(out, h, S, [](float t) { return diverging(2 * t - 1); }, fmt("-%.2f mm", scale), "0",
			   fmt("+%.2f mm", scale));
		if (options.onImage)
			options.onImage("relief.png", res.relief, res.dpi);
	}

	if (options.relief16) {
		const double maxAbs = std::max(u.maxAbsD, 1e-6);
		res.relief16MmPerUnit = maxAbs / 32000.0;
		res.relief16 = makeImage(w, h, 1, 16, 0);
		auto *o = reinterpret_cast<uint16_t *>(res.relief16.data.data());
		const double inv = 1.0 / res.relief16MmPerUnit;
		for (size_t p = 0; p < npx; p++)
			if (fp[p])
				o[p] = static_cast<uint16_t>(
					std::clamp<long>(std::lround(res.relief16Zero + dp[p] * inv), 1, 65535));
		if (options.onImage)
			options.onImage("relief16.png", res.relief16, res.dpi);
	}

	auto toPx = [&](const Eigen::Vector2d &pt) {
		return cv::Point(static_cast<int>(std::lround((pt.x() - xmin) / S)),
				 static_cast<int>(std::lround((ymax - pt.y()) / S)));
	};
	const int rows = u.rows, cols = u.cols, stride = cols + 1;
	if (options.sections) {
		static const cv::Vec3f palette[] = {{230, 159, 0},  {86, 180, 233}, {0, 158, 115},
						    {240, 228, 66}, {0, 114, 178},  {213, 94, 0},
						    {204, 121, 167}, {150, 150, 150}};
		res.sections = makeImage(w, h, 3, 8, 255);
		cv::Mat out = wrap(res.sections);
		uint8_t *o = res.sections.data.data();
		for (size_t p = 0; p < npx; p++) {
			if (!fp[p] || cells[p] < 0)
				continue;
			const int i = cells[p] / cols, j = cells[p] % cols;
			cv::Vec3f col = palette[(j + 3 * i) % 8];
			if (i % 2)
				col = 0.75f * col;
			const float s = 0.7f + 0.3f * sp[p];
			o[3 * p] = cv::saturate_cast<uint8_t>(col[0] * s);
			o[3 * p + 1] = cv::saturate_cast<uint8_t>(col[1] * s);
			o[3 * p + 2] = cv::saturate_cast<uint8_t>(col[2] * s);
		}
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

	if (options.distortion && !u.distortion.empty()) {
		/* Two panels at half size: stretch along rows | along the meridian. */
		const int pw = std::max(1, w / 2), ph = std::max(1, h / 2);
		const float full = 0.05f; // 5 % stretch at the end of the colour bar
		res.distortion = makeLegendImage(2 * pw + 8, ph + 22);
		cv::Mat out = wrap(res.distortion);
		for (int panel = 0; panel < 2; panel++) {
			const int ox = panel * (pw + 8);
			for (int r = 0; r < ph; r++) {
				uint8_t *o = out.ptr<uint8_t>(r + 22);
				for (int c = 0; c < pw; c++) {
					const size_t p = static_cast<size_t>(std::min(2 * r, h - 1)) * w + std::min(2 * c, w - 1);
					const int id = cells[p];
					if (!fp[p] || id < 0 || id >= static_cast<int>(u.distortion.size()))
						continue;
					const CellDistortion &cd = u.distortion[id];
					const float st = panel == 0 ? cd.rowStretch : cd.meridianStretch;
					const cv::Vec3f col = sequential(std::abs(st - 1.0f) / full);
					o[3 * (c + ox)] = static_cast<uint8_t>(col[0]);
					o[3 * (c + ox) + 1] = static_cast<uint8_t>(col[1]);
					o[3 * (c + ox) + 2] = static_cast<uint8_t>(col[2]);
				}
			}
			const auto &ds = u.distortionSummary;
			putLabel(out, panel == 0 ? fmt("along rows: max %.3f", ds.rowMax)
						 : fmt("along the meridian: max %.3f", ds.meridianMax),
				 {ox + 4, 15});
		}
		drawLegend(out, ph + 22, 2 * S, sequential, "0 %", "2.5 %", "5 % stretch");
		if (options.onImage)
			options.onImage("distortion.png", res.distortion, res.dpi);
	}
	res.timingsMs["render"] = msSince(t0);
	return res;
}

} // namespace relicscan::unfold
