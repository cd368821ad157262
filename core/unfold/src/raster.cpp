#include "relicscan/unfold/raster.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <zlib.h>

#include "relicscan/common/atomic_dir.h"

namespace relicscan::unfold {

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0)
{
	return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

Image fromMat(const cv::Mat &m)
{
	Image img;
	img.width = m.cols;
	img.height = m.rows;
	img.channels = m.channels();
	img.bits = m.depth() == CV_16U ? 16 : 8;
	const size_t rowBytes = static_cast<size_t>(m.cols) * m.elemSize();
	img.data.resize(rowBytes * m.rows);
	for (int y = 0; y < m.rows; y++)
		std::memcpy(img.data.data() + y * rowBytes, m.ptr(y), rowBytes);
	return img;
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

/* A legend strip under an image: a colour bar and a scale bar. */
cv::Mat withLegend(const cv::Mat &rgb, double mmPerPx, const std::function<cv::Vec3f(float)> &ramp,
		   const std::string &lo, const std::string &mid, const std::string &hi)
{
	const int strip = 64;
	cv::Mat out(rgb.rows + strip, std::max(rgb.cols, 360), CV_8UC3, cv::Scalar(255, 255, 255));
	rgb.copyTo(out(cv::Rect(0, 0, rgb.cols, rgb.rows)));
	const int barW = std::min(256, out.cols / 3), barX = 12, barY = rgb.rows + 14;
	for (int x = 0; x < barW; x++) {
		const cv::Vec3f c = ramp(static_cast<float>(x) / (barW - 1));
		cv::line(out, {barX + x, barY}, {barX + x, barY + 14}, cv::Scalar(c[0], c[1], c[2]));
	}
	cv::rectangle(out, {barX - 1, barY - 1}, {barX + barW, barY + 15}, cv::Scalar(60, 60, 60));
	putLabel(out, lo, {barX, barY + 32});
	putLabel(out, mid, {barX + barW / 2 - 8, barY + 32});
	putLabel(out, hi, {barX + barW - 50, barY + 32});
	/* Scale bar. */
	const double widthMm = out.cols * mmPerPx;
	const double len = niceLength(0.25 * widthMm);
	const int lenPx = static_cast<int>(std::round(len / mmPerPx));
	const int sx = out.cols - lenPx - 16, sy = barY + 7;
	if (sx > barX + barW + 60) {
		cv::rectangle(out, {sx, sy - 3}, {sx + lenPx, sy + 3}, cv::Scalar(20, 20, 20), cv::FILLED);
		putLabel(out, fmt(len >= 1 ? "%.0f mm" : "%.1f mm", len), {sx, sy + 25});
	}
	return out;
}

} // namespace

std::vector<uint8_t> encodePng(const Image &image, double dpi)
{
	const int type = CV_MAKETYPE(image.bits == 16 ? CV_16U : CV_8U, image.channels);
	cv::Mat m(image.height, image.width, type, const_cast<uint8_t *>(image.data.data()));
	cv::Mat bgr;
	if (image.channels == 3)
		cv::cvtColor(m, bgr, cv::COLOR_RGB2BGR);
	else
		bgr = m;
	std::vector<uint8_t> png;
	cv::imencode(".png", bgr, png, {cv::IMWRITE_PNG_COMPRESSION, 2, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_FILTERED});
	/* pHYs after IHDR (8 byte signature + 25 byte IHDR chunk). */
	if (dpi > 0 && png.size() > 33) {
		const uint32_t ppm = static_cast<uint32_t>(std::lround(dpi / 0.0254));
		uint8_t chunk[21];
		auto be32 = [](uint8_t *p, uint32_t v) {
			p[0] = v >> 24;
			p[1] = v >> 16;
			p[2] = v >> 8;
			p[3] = v;
		};
		be32(chunk, 9);
		std::memcpy(chunk + 4, "pHYs", 4);
		be32(chunk + 8, ppm);
		be32(chunk + 12, ppm);
		chunk[16] = 1; // unit: metre
		be32(chunk + 17, static_cast<uint32_t>(crc32(0, chunk + 4, 13)));
		png.insert(png.begin() + 33, chunk, chunk + 21);
	}
	return png;
}

Status writePng(const std::filesystem::path &path, const Image &image, double dpi)
{
	if (image.empty())
		return {StatusCode::Internal, "no image to write to " + path.string()};
	const std::vector<uint8_t> png = encodePng(image, dpi);
	return writeFileAtomic(path, std::string_view(reinterpret_cast<const char *>(png.data()), png.size()));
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
	res.y0 = ymax + S * (H - (ymax - ymin) / S) * 0.0; // top edge at the highest point
	res.y0 = ymax;

	/* Splat. */
	const bool colour = cloud.hasColors() && cloud.size() == n;
	cv::Mat count(h, w, CV_32F, cv::Scalar(0)), sumD(h, w, CV_32F, cv::Scalar(0));
	cv::Mat sumRgb(h, w, CV_32FC3, cv::Scalar(0, 0, 0));
	cv::Mat cellId(h, w, CV_32S, cv::Scalar(-1));
	const float invS = static_cast<float>(1.0 / S);
	/* A robust scale of D: points far off the surface (lids, an inner wall, outliers) weigh
	 * little where they overlap the surface. */
	std::vector<double> dSample;
	for (size_t k = 0; k < n; k += std::max<size_t>(1, n / 20000))
		if (u.kept[k])
			dSample.push_back(u.d[k]);
	std::sort(dSample.begin(), dSample.end());
	double dMedian = dSample.empty() ? 0.0 : dSample[dSample.size() / 2];
	std::vector<double> dev;
	for (double v : dSample)
		dev.push_back(std::abs(v - dMedian));
	std::sort(dev.begin(), dev.end());
	const double dScale = dev.empty() ? 0.0 : 1.4826 * dev[dev.size() / 2];
	const float softD = static_cast<float>(3.0 * dScale + 0.05);
	/* Each point covers a disc about its spacing wide; its own pixel weighs most. */
	const double footprint = std::clamp(0.9 * u.pointSpacingMm / S, 0.0, 4.0);
	const int rad = static_cast<int>(std::floor(footprint));
	for (size_t k = 0; k < n; k++) {
		if (!u.kept[k])
			continue;
		const int c = std::min(w - 1, static_cast<int>((u.x[k] - xmin) * invS));
		const int r = std::min(h - 1, static_cast<int>((ymax - u.y[k]) * invS));
		const float dd = (u.d[k] - static_cast<float>(dMedian)) / softD;
		const float wd = 1.0f / (1.0f + dd * dd);
		cv::Vec3f rgb(0, 0, 0);
		if (colour)
			rgb = cv::Vec3f(cloud.colors[k][0], cloud.colors[k][1], cloud.colors[k][2]);
		for (int dy = -rad; dy <= rad; dy++) {
			const int rr = r + dy;
			if (rr < 0 || rr >= h)
				continue;
			for (int dx = -rad; dx <= rad; dx++) {
				const int cc = c + dx;
				if (cc < 0 || cc >= w || dx * dx + dy * dy > footprint * footprint)
					continue;
				const float wgt = wd * ((dx == 0 && dy == 0) ? 1.0f : 0.15f);
				count.ptr<float>(rr)[cc] += wgt;
				sumD.ptr<float>(rr)[cc] += wgt * u.d[k];
				if (colour)
					sumRgb.ptr<cv::Vec3f>(rr)[cc] += wgt * rgb;
				if (dx == 0 && dy == 0)
					cellId.ptr<int>(rr)[cc] = u.cell[k];
				else if (cellId.ptr<int>(rr)[cc] < 0)
					cellId.ptr<int>(rr)[cc] = u.cell[k];
			}
		}
	}
	res.timingsMs["splat_points"] = msSince(t0);
	cv::Mat mask = count > 0;
	/* Holes up to holeFillPx: a closing of the mask; values by normalised convolution. */
	cv::Mat filled = mask.clone();
	cv::Mat dImg, rgbImg;
	{
		cv::Mat safeCount;
		cv::max(count, 1e-12f, safeCount);
		cv::divide(sumD, safeCount, dImg);
		std::vector<cv::Mat> ch(3);
		cv::split(sumRgb, ch);
		for (auto &c : ch)
			cv::divide(c, safeCount, c);
		cv::merge(ch, rgbImg);
	}
	res.timingsMs["splat_divide"] = msSince(t0);
	if (options.holeFillPx > 0) {
		const int k = 2 * options.holeFillPx + 1;
		cv::morphologyEx(mask, filled, cv::MORPH_CLOSE,
				 cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
		cv::Mat holes = filled & ~mask;
		if (cv::countNonZero(holes) > 0) {
			cv::Mat m32;
			mask.convertTo(m32, CV_32F, 1.0 / 255.0);
			cv::Mat den, numD, numRgb;
			const cv::Size ks(k, k);
			cv::boxFilter(m32, den, -1, ks, {-1, -1}, false);
			cv::boxFilter(dImg.mul(m32), numD, -1, ks, {-1, -1}, false);
			cv::Mat m3;
			cv::merge(std::vector<cv::Mat>{m32, m32, m32}, m3);
			cv::boxFilter(rgbImg.mul(m3), numRgb, -1, ks, {-1, -1}, false);
			cv::Mat cellNear, cellF;
			cellId.convertTo(cellF, CV_32F); // ids < 2^24 are exact
			cv::dilate(cellF, cellNear, cv::getStructuringElement(cv::MORPH_RECT, ks));
			for (int r = 0; r < h; r++) {
				const uint8_t *hp = holes.ptr<uint8_t>(r);
				for (int c = 0; c < w; c++) {
					if (!hp[c])
						continue;
					const float dd = den.at<float>(r, c);
					if (dd <= 0)
						continue;
					dImg.at<float>(r, c) = numD.at<float>(r, c) / dd;
					rgbImg.at<cv::Vec3f>(r, c) = numRgb.at<cv::Vec3f>(r, c) / dd;
					cellId.at<int>(r, c) = static_cast<int>(cellNear.at<float>(r, c));
				}
			}
		}
	}
	res.timingsMs["splat"] = msSince(t0);
	t0 = Clock::now();

	/* Hill shading of D (light from the upper left). */
	cv::Mat gx, gy;
	cv::Sobel(dImg, gx, CV_32F, 1, 0, 3, 1.0 / (8.0 * S));
	cv::Sobel(dImg, gy, CV_32F, 0, 1, 3, 1.0 / (8.0 * S));
	cv::Mat shade(h, w, CV_32F);
	{
		const float zf = 3.0f;
		const cv::Vec3f L = cv::normalize(cv::Vec3f(-1.0f, -1.0f, 1.4142f));
		for (int r = 0; r < h; r++) {
			const float *px = gx.ptr<float>(r), *py = gy.ptr<float>(r);
			float *ps = shade.ptr<float>(r);
			for (int c = 0; c < w; c++) {
				/* Surface z = D, image rows grow downwards: the up-slope is -gy. */
				const float nx = -zf * px[c], ny = -zf * py[c];
				const float inv = 1.0f / std::sqrt(nx * nx + ny * ny + 1.0f);
				ps[c] = std::max(0.0f, (nx * L[0] + ny * L[1] + L[2]) * inv);
			}
		}
	}

	/* unfolded.png */
	{
		cv::Mat out(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
		for (int r = 0; r < h; r++) {
			const uint8_t *fp = filled.ptr<uint8_t>(r);
			for (int c = 0; c < w; c++) {
				if (!fp[c])
					continue;
				if (colour) {
					const cv::Vec3f v = rgbImg.at<cv::Vec3f>(r, c);
					out.at<cv::Vec3b>(r, c) = cv::Vec3b(cv::saturate_cast<uint8_t>(v[0]),
									    cv::saturate_cast<uint8_t>(v[1]),
									    cv::saturate_cast<uint8_t>(v[2]));
				} else {
					const uint8_t g = cv::saturate_cast<uint8_t>(40 + 215 * shade.at<float>(r, c));
					out.at<cv::Vec3b>(r, c) = cv::Vec3b(g, g, g);
				}
			}
		}
		res.unfolded = fromMat(out);
	}

	/* The relief's scale: the 99th percentile of |D| over drawn pixels. */
	std::vector<float> absD;
	absD.reserve(static_cast<size_t>(cv::countNonZero(filled)));
	for (int r = 0; r < h; r++) {
		const uint8_t *fp = filled.ptr<uint8_t>(r);
		const float *dp = dImg.ptr<float>(r);
		for (int c = 0; c < w; c++)
			if (fp[c])
				absD.push_back(std::abs(dp[c]));
	}
	double scale = 0.0;
	if (!absD.empty()) {
		const size_t q = std::min(absD.size() - 1, static_cast<size_t>(0.99 * absD.size()));
		std::nth_element(absD.begin(), absD.begin() + q, absD.end());
		scale = absD[q];
	}
	/* Decoration stands out of a surface mostly at D ~ 0: cap the scale at a few robust sigmas
	 * so that lids or an inner wall do not wash it out. */
	scale = std::min(scale, std::max(6.0 * dScale, 0.05));
	if (!(scale > 0))
		scale = std::max(u.maxAbsD, 1e-3);
	res.reliefScaleMm = scale;

	if (options.relief) {
		cv::Mat out(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
		for (int r = 0; r < h; r++) {
			const uint8_t *fp = filled.ptr<uint8_t>(r);
			for (int c = 0; c < w; c++) {
				if (!fp[c])
					continue;
				const cv::Vec3f col = diverging(static_cast<float>(dImg.at<float>(r, c) / scale));
				const float s = 0.45f + 0.55f * shade.at<float>(r, c);
				out.at<cv::Vec3b>(r, c) = cv::Vec3b(cv::saturate_cast<uint8_t>(col[0] * s),
								    cv::saturate_cast<uint8_t>(col[1] * s),
								    cv::saturate_cast<uint8_t>(col[2] * s));
			}
		}
		res.relief = fromMat(withLegend(out, S, [](float t) { return diverging(2 * t - 1); },
						fmt("-%.2f mm", scale), "0", fmt("+%.2f mm", scale)));
	}

	if (options.relief16) {
		const double maxAbs = std::max(u.maxAbsD, 1e-6);
		res.relief16MmPerUnit = maxAbs / 32000.0;
		cv::Mat out(h, w, CV_16U, cv::Scalar(0));
		for (int r = 0; r < h; r++) {
			const uint8_t *fp = filled.ptr<uint8_t>(r);
			for (int c = 0; c < w; c++)
				if (fp[c])
					out.at<uint16_t>(r, c) = static_cast<uint16_t>(std::clamp<long>(
						std::lround(res.relief16Zero + dImg.at<float>(r, c) / res.relief16MmPerUnit),
						1, 65535));
		}
		res.relief16 = fromMat(out);
	}

	auto toPx = [&](const Eigen::Vector2d &p) {
		return cv::Point(static_cast<int>(std::lround((p.x() - xmin) / S)),
				 static_cast<int>(std::lround((ymax - p.y()) / S)));
	};
	const int rows = u.rows, cols = u.cols, stride = cols + 1;
	if (options.sections) {
		static const cv::Vec3f palette[] = {{230, 159, 0},  {86, 180, 233}, {0, 158, 115},
						    {240, 228, 66}, {0, 114, 178},  {213, 94, 0},
						    {204, 121, 167}, {150, 150, 150}};
		cv::Mat out(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
		for (int r = 0; r < h; r++) {
			const uint8_t *fp = filled.ptr<uint8_t>(r);
			const int *cp = cellId.ptr<int>(r);
			for (int c = 0; c < w; c++) {
				if (!fp[c] || cp[c] < 0)
					continue;
				const int i = cp[c] / cols, j = cp[c] % cols;
				cv::Vec3f col = palette[(j + 3 * i) % 8];
				if (i % 2)
					col = 0.75f * col;
				const float s = 0.7f + 0.3f * shade.at<float>(r, c);
				out.at<cv::Vec3b>(r, c) = cv::Vec3b(cv::saturate_cast<uint8_t>(col[0] * s),
								    cv::saturate_cast<uint8_t>(col[1] * s),
								    cv::saturate_cast<uint8_t>(col[2] * s));
			}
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
		res.sections = fromMat(out);
	}

	if (options.distortion && !u.distortion.empty()) {
		/* Two panels at half size: stretch along rows | along the meridian. */
		const int pw = std::max(1, w / 2), ph = std::max(1, h / 2);
		cv::Mat small;
		cv::resize(cellId, small, {pw, ph}, 0, 0, cv::INTER_NEAREST);
		cv::Mat smallMask;
		cv::resize(filled, smallMask, {pw, ph}, 0, 0, cv::INTER_NEAREST);
		const float full = 0.05f; // 5 % stretch at the end of the colour bar
		cv::Mat out(ph + 22, 2 * pw + 8, CV_8UC3, cv::Scalar(255, 255, 255));
		for (int panel = 0; panel < 2; panel++) {
			const int ox = panel * (pw + 8);
			for (int r = 0; r < ph; r++)
				for (int c = 0; c < pw; c++) {
					const int id = small.at<int>(r, c);
					if (!smallMask.at<uint8_t>(r, c) || id < 0 ||
					    id >= static_cast<int>(u.distortion.size()))
						continue;
					const CellDistortion &cd = u.distortion[id];
					const float s = panel == 0 ? cd.rowStretch : cd.meridianStretch;
					const cv::Vec3f col = sequential(std::abs(s - 1.0f) / full);
					out.at<cv::Vec3b>(r + 22, c + ox) = cv::Vec3b(col[0], col[1], col[2]);
				}
			const auto &ds = u.distortionSummary;
			putLabel(out, panel == 0 ? fmt("along rows: max %.3f", ds.rowMax)
						 : fmt("along the meridian: max %.3f", ds.meridianMax),
				 {ox + 4, 15});
		}
		res.distortion = fromMat(withLegend(out, 2 * S, sequential, "0 %", "2.5 %", "5 % stretch"));
	}
	res.timingsMs["render"] = msSince(t0);
	return res;
}

} // namespace relicscan::unfold
