#include "relicscan/unfold/profile_drawing.h"
#include "relicscan/common/xml_escape.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace relicscan::unfold
{

namespace
{

std::string num(double v)
{
	char buf[32];
	std::snprintf(buf, sizeof(buf), "%.3f", v);
	return buf;
}

std::string fmt(const char *f, double v)
{
	char buf[96];
	std::snprintf(buf, sizeof(buf), f, v);
	return buf;
}

double niceLength(double maxMm)
{
	const double p = std::pow(10.0, std::floor(std::log10(std::max(maxMm, 1e-6))));
	for (double m : {5.0, 2.0, 1.0})
		if (m * p <= maxMm)
			return m * p;
	return p;
}


using Polyline = std::vector<Eigen::Vector2d>; // drawing mm (x right, y down)

std::string pathOf(const Polyline &p, bool closed)
{
	std::string d;
	for (size_t i = 0; i < p.size(); i++)
		d += (i == 0 ? "M " : " L ") + num(p[i].x()) + " " + num(p[i].y());
	if (closed)
		d += " Z";
	return d;
}

} // namespace

ProfileDrawing drawProfile(const SherdRecord &rec, const DrawingOptions &o)
{
	ProfileDrawing out;
	if (rec.exterior.size() < 2) {
		out.status = {StatusCode::InvalidArgument, "the record has no profile to draw"};
		return out;
	}
	if (!(o.mmPerPx > 0.0) || !(o.marginMm >= 0.0) || !(o.lineMm > 0.0)) {
		out.status = {StatusCode::InvalidArgument,
		    "drawProfile: mmPerPx, marginMm and lineMm must be positive"};
		return out;
	}
	const int side = o.side == SectionSide::Left ? -1 : 1;
	out.side = side;
	double rMax = 0.0, zMin = 1e300, zMax = -1e300;
	for (const auto *l : {&rec.exterior, &rec.interior})
		for (const auto &p : *l) {
			rMax = std::max(rMax, p.x());
			zMin = std::min(zMin, p.y());
			zMax = std::max(zMax, p.y());
		}
	const double textTop = 10.0, textBottom = 16.0;
	out.widthMm = 2.0 * (rMax + o.marginMm);
	out.heightMm = (zMax - zMin) + 2.0 * o.marginMm + textTop + textBottom;
	out.axisXMm = o.marginMm + rMax;
	out.topYMm = o.marginMm + textTop + zMax;
	auto at = [&](const Eigen::Vector2d &rz, int s) {
		return Eigen::Vector2d(out.axisXMm + s * rz.x(), out.topYMm - rz.y());
	};

	/* The geometry, once, in drawing mm. */
	Polyline section, outline;
	for (const auto &p : rec.exterior)
		section.push_back(at(p, side));
	if (rec.twoFaces)
		for (auto it = rec.interior.rbegin(); it != rec.interior.rend(); ++it)
			section.push_back(at(*it, side));
	for (const auto &p : rec.exterior)
		outline.push_back(at(p, -side));
	/* The outline's ends joined to the axis (its top and bottom edges). */
	const Eigen::Vector2d oTop = outline.back(), oBottom = outline.front();
	const Eigen::Vector2d aTop(out.axisXMm, oTop.y()), aBottom(out.axisXMm, oBottom.y());
	Polyline rimLine;
	if (rec.rim) {
		/* At the lip's top, from the section across the axis to the outline's side. */
		const Eigen::Vector2d top
		    = rec.twoFaces && rec.interior.back().y() > rec.exterior.back().y()
		    ? rec.interior.back()
		    : rec.exterior.back();
		const double y = out.topYMm - top.y();
		rimLine = {Eigen::Vector2d(out.axisXMm + side * top.x(), y),
		    Eigen::Vector2d(out.axisXMm - side * rec.rimRadiusMm, y)};
	}
	const double axisY0 = o.marginMm + textTop - 4.0, axisY1 = out.topYMm - zMin + 6.0;
	std::string title;
	if (rec.rim)
		title = fmt("rim diameter %.1f", rec.rimDiameterMm)
		    + fmt(" +- %.1f mm", rec.rimDiameterSdMm) + fmt(", EVE %.2f", rec.rimEve)
		    + fmt(" (%.0f deg of rim)", rec.rimArcDeg);
	else
		title = rec.fragment ? "no rim on this sherd" : "no rim found";
	std::string note = rec.fragment
	    ? fmt("sherd of %.0f deg: all its points about the axis; ", rec.arcDeg)
	    : std::string("the section at the prime meridian; ");
	if (!rec.twoFaces)
		note += "the exterior line alone (the cloud has one face); ";
	note += "1:1, mm";
	out.note = note;
	const double scaleLen = niceLength(std::min(50.0, 0.6 * out.widthMm - 10.0));
	const double scaleDiv = scaleLen >= 20.0 ? 10.0 : scaleLen / 5.0;
	const double sbX = 5.0, sbY = out.heightMm - 11.0, sbH = 1.5;

	/* profile.svg */
	std::string &svg = out.svg;
	svg += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
	svg += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + num(out.widthMm)
	    + "mm\" height=\"" + num(out.heightMm) + "mm\" viewBox=\"0 0 " + num(out.widthMm) + " "
	    + num(out.heightMm) + "\">\n";
	svg += "<desc>relicscan pottery drawing at 1:1 in mm: a point (r, z) of the profile is at "
	       "x = "
	    + num(out.axisXMm) + (side < 0 ? " - r" : " + r") + " (section), y = " + num(out.topYMm)
	    + " - z</desc>\n";
	svg += "<rect x=\"0\" y=\"0\" width=\"" + num(out.widthMm) + "\" height=\""
	    + num(out.heightMm) + "\" fill=\"#ffffff\"/>\n";
	if (o.fill == SectionFill::Hatched)
		svg += "<defs><pattern id=\"hatch\" width=\"1\" height=\"1\" "
		       "patternUnits=\"userSpaceOnUse\" "
		       "patternTransform=\"rotate(45)\"><line x1=\"0\" y1=\"0\" x2=\"0\" y2=\"1\" "
		       "stroke=\"#000\" "
		       "stroke-width=\"0.3\"/></pattern></defs>\n";
	svg += "<line id=\"axis\" x1=\"" + num(out.axisXMm) + "\" y1=\"" + num(axisY0) + "\" x2=\""
	    + num(out.axisXMm) + "\" y2=\"" + num(axisY1)
	    + "\" stroke=\"#000\" stroke-width=\"0.2\" stroke-dasharray=\"6 1.5 0.8 1.5\"/>\n";
	const std::string lw = num(o.lineMm);
	if (rec.twoFaces)
		svg += "<path id=\"section\" d=\"" + pathOf(section, true) + "\" fill=\""
		    + (o.fill == SectionFill::Solid ? "#000" : "url(#hatch)")
		    + "\" stroke=\"#000\" stroke-width=\"" + lw
		    + "\" stroke-linejoin=\"round\"/>\n";
	else
		svg += "<path id=\"exterior\" d=\"" + pathOf(section, false)
		    + "\" fill=\"none\" stroke=\"#000\" stroke-width=\"" + lw + "\"/>\n";
	svg += "<path id=\"outline\" d=\"" + pathOf(outline, false)
	    + "\" fill=\"none\" stroke=\"#000\" stroke-width=\"" + lw + "\"/>\n";
	svg += "<path id=\"outline-ends\" d=\"" + pathOf({aTop, oTop}, false) + " "
	    + pathOf({aBottom, oBottom}, false) + "\" fill=\"none\" stroke=\"#000\" stroke-width=\""
	    + num(0.5 * o.lineMm) + "\"/>\n";
	if (rec.rim)
		svg += "<path id=\"rim\" d=\"" + pathOf(rimLine, false)
		    + "\" fill=\"none\" stroke=\"#000\" stroke-width=\"" + lw + "\"/>\n";
	/* A line of text within the drawing's width (about 0.55 em a character). */
	auto fontFor = [&](const std::string &t, double size) {
		return num(std::min(
		    size, (out.widthMm - 10.0) / double(std::max<size_t>(1, t.size())) / 0.55));
	};
	svg += "<text x=\"" + num(0.5 * out.widthMm) + "\" y=\"" + num(o.marginMm + 2.0)
	    + "\" font-family=\"sans-serif\" font-size=\"" + fontFor(title, 3.5)
	    + "\" text-anchor=\"middle\">" + xmlEscape(title) + "</text>\n";
	svg += "<g id=\"scale\">";
	for (int k = 0; k * scaleDiv < scaleLen - 1e-9; k++)
		svg += "<rect x=\"" + num(sbX + k * scaleDiv) + "\" y=\"" + num(sbY) + "\" width=\""
		    + num(scaleDiv) + "\" height=\"" + num(sbH) + "\" fill=\""
		    + (k % 2 ? "#fff" : "#000") + "\" stroke=\"#000\" stroke-width=\"0.15\"/>";
	svg += "<text x=\"" + num(sbX) + "\" y=\"" + num(sbY + 5.0)
	    + "\" font-family=\"sans-serif\" font-size=\"2.8\">0</text><text x=\""
	    + num(sbX + scaleLen) + "\" y=\"" + num(sbY + 5.0)
	    + "\" font-family=\"sans-serif\" font-size=\"2.8\" text-anchor=\"middle\">"
	    + fmt("%.0f mm", scaleLen) + "</text></g>\n";
	svg += "<text id=\"note\" x=\"" + num(sbX) + "\" y=\"" + num(out.heightMm - 2.0)
	    + "\" font-family=\"sans-serif\" font-size=\"" + fontFor(note, 2.5) + "\">"
	    + xmlEscape(note) + "</text>\n";
	svg += "</svg>\n";

	/* profile.png: the same geometry. A very large vessel is drawn coarser (at most 12000 px
	 * across). */
	double mmPerPx = o.mmPerPx;
	while (std::max(out.widthMm, out.heightMm) / mmPerPx > 12000.0)
		mmPerPx *= 2.0;
	out.dpi = 25.4 / mmPerPx;
	const int W = static_cast<int>(std::ceil(out.widthMm / mmPerPx)),
		  H = static_cast<int>(std::ceil(out.heightMm / mmPerPx));
	/* Black on white: one grey channel (the same pixels as in colour, a third of the bytes to
	 * draw and deflate). */
	out.png = makeImage(W, H, 1, 8, 255);
	cv::Mat img(H, W, CV_8UC1, out.png.data.data());
	constexpr int kShift = 4;
	const double sub = (1 << kShift) / mmPerPx;
	auto px = [&](const Eigen::Vector2d &p) {
		/* The pixel's centre is its coordinate + 0.5. */
		return cv::Point(static_cast<int>(std::lround(p.x() * sub - 0.5 * (1 << kShift))),
		    static_cast<int>(std::lround(p.y() * sub - 0.5 * (1 << kShift))));
	};
	auto poly = [&](const Polyline &l) {
		std::vector<cv::Point> v;
		for (const auto &p : l)
			v.push_back(px(p));
		return v;
	};
	const cv::Scalar black(0);
	const int thick = std::max(1, static_cast<int>(std::lround(o.lineMm / mmPerPx)));
	auto drawLine = [&](const Polyline &l, bool closed, int t) {
		const std::vector<std::vector<cv::Point>> v = {poly(l)};
		cv::polylines(img, v, closed, black, t, cv::LINE_AA, kShift);
	};
	if (rec.twoFaces) {
		const std::vector<std::vector<cv::Point>> v = {poly(section)};
		if (o.fill == SectionFill::Solid)
			cv::fillPoly(img, v, black, cv::LINE_8, kShift);
		else {
			cv::Mat mask(H, W, CV_8U, cv::Scalar(0));
			cv::fillPoly(mask, v, cv::Scalar(255), cv::LINE_8, kShift);
			const int period
			    = std::max(3, static_cast<int>(std::lround(1.0 / mmPerPx)));
			for (int y = 0; y < H; y++)
				for (int x = 0; x < W; x++)
					if (mask.at<uint8_t>(y, x)
					    && (x + y) % period < std::max(1, period / 4))
						img.at<uint8_t>(y, x) = 0;
		}
		drawLine(section, true, thick);
	} else
		drawLine(section, false, thick);
	drawLine(outline, false, thick);
	drawLine({aTop, oTop}, false, std::max(1, thick / 2));
	drawLine({aBottom, oBottom}, false, std::max(1, thick / 2));
	if (rec.rim)
		drawLine(rimLine, false, thick);
	/* The centre line, dash-dot (6, 1.5, 0.8, 1.5 mm). */
	{
		const double pattern[4] = {6.0, 1.5, 0.8, 1.5};
		double y = axisY0;
		for (int k = 0; y < axisY1; k++) {
			const double len = pattern[k % 4];
			if (k % 2 == 0)
				drawLine(
				    {Eigen::Vector2d(out.axisXMm, y),
					Eigen::Vector2d(out.axisXMm, std::min(y + len, axisY1))},
				    false,
				    std::max(1, static_cast<int>(std::lround(0.2 / mmPerPx))));
			y += len;
		}
	}
	/* Texts: Hershey simplex, about 21 px high at scale 1. */
	auto text
	    = [&](const std::string &t, double xMm, double yMm, double heightMm, bool centred) {
		      double scale = heightMm / mmPerPx / 21.0;
		      /* Within the drawing's width. */
		      int fitBase = 0;
		      const int fitWidth
			  = cv::getTextSize(t, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &fitBase).width;
		      const int avail = centred ? W - 8 : W - static_cast<int>(xMm / mmPerPx) - 8;
		      if (fitWidth > avail && avail > 0)
			      scale *= double(avail) / fitWidth;
		      const int lt = std::max(1, static_cast<int>(std::lround(scale * 1.2)));
		      int base = 0;
		      const cv::Size size
			  = cv::getTextSize(t, cv::FONT_HERSHEY_SIMPLEX, scale, lt, &base);
		      int x = static_cast<int>(xMm / mmPerPx);
		      if (centred)
			      x -= size.width / 2;
		      cv::putText(img, t, {x, static_cast<int>(yMm / mmPerPx)},
			  cv::FONT_HERSHEY_SIMPLEX, scale, black, lt, cv::LINE_AA);
	      };
	text(title, 0.5 * out.widthMm, o.marginMm + 2.0, 3.0, true);
	for (int k = 0; k * scaleDiv < scaleLen - 1e-9; k++) {
		const cv::Point a = px({sbX + k * scaleDiv, sbY}),
				b = px({sbX + (k + 1) * scaleDiv, sbY + sbH});
		cv::rectangle(img, a, b, black, k % 2 ? 1 : cv::FILLED, cv::LINE_8, kShift);
	}
	text("0", sbX, sbY + 5.0, 2.5, false);
	text(fmt("%.0f mm", scaleLen), sbX + scaleLen, sbY + 5.0, 2.5, true);
	text(note, sbX, out.heightMm - 2.0, 2.2, false);
	return out;
}

} // namespace relicscan::unfold
