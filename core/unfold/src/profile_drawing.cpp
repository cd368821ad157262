#include "relicscan/unfold/profile_drawing.h"
#include "relicscan/common/xml_escape.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace relicscan::unfold
{

namespace
{

/* mm to 3 decimals, as printf's "%.3f" writes it, but in any locale and without printf's
 * formatting machinery (a thousand numbers a drawing). */
std::string num(double v)
{
	char buf[400]; // fixed notation of the largest double
	const auto r = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::fixed, 3);
	return std::string(buf, r.ptr);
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

/* The drawing laid out once in drawing mm; the SVG and the PNG both draw from it. */
struct ProfileLayout {
	int side = 1;
	Polyline section, outline;
	/* The outline's ends and their feet on the axis (its top and bottom edges). */
	Eigen::Vector2d oTop, oBottom, aTop, aBottom;
	Polyline rimLine; // empty without a rim
	double axisY0 = 0.0, axisY1 = 0.0;
	std::string title, note;
	double scaleLen = 0.0, scaleDiv = 0.0;
	double sbX = 0.0, sbY = 0.0, sbH = 0.0; // the scale bar's corner and height
};

/* Lays the record out; sets the page size, the mapping and the note of `out`. */
ProfileLayout layOutProfile(const SherdRecord &rec, const DrawingOptions &o, ProfileDrawing &out)
{
	ProfileLayout g;
	const int side = o.side == SectionSide::Left ? -1 : 1;
	g.side = side;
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
	for (const auto &p : rec.exterior)
		g.section.push_back(at(p, side));
	if (rec.twoFaces)
		for (auto it = rec.interior.rbegin(); it != rec.interior.rend(); ++it)
			g.section.push_back(at(*it, side));
	for (const auto &p : rec.exterior)
		g.outline.push_back(at(p, -side));
	/* The outline's ends joined to the axis (its top and bottom edges). */
	g.oTop = g.outline.back();
	g.oBottom = g.outline.front();
	g.aTop = Eigen::Vector2d(out.axisXMm, g.oTop.y());
	g.aBottom = Eigen::Vector2d(out.axisXMm, g.oBottom.y());
	if (rec.rim) {
		/* At the lip's top, from the section across the axis to the outline's side. */
		const Eigen::Vector2d top
		    = rec.twoFaces && rec.interior.back().y() > rec.exterior.back().y()
		    ? rec.interior.back()
		    : rec.exterior.back();
		const double y = out.topYMm - top.y();
		g.rimLine = {Eigen::Vector2d(out.axisXMm + side * top.x(), y),
		    Eigen::Vector2d(out.axisXMm - side * rec.rimRadiusMm, y)};
	}
	g.axisY0 = o.marginMm + textTop - 4.0;
	g.axisY1 = out.topYMm - zMin + 6.0;
	if (rec.rim)
		g.title = fmt("rim diameter %.1f", rec.rimDiameterMm)
		    + fmt(" +- %.1f mm", rec.rimDiameterSdMm) + fmt(", EVE %.2f", rec.rimEve)
		    + fmt(" (%.0f deg of rim)", rec.rimArcDeg);
	else
		g.title = rec.fragment ? "no rim on this sherd" : "no rim found";
	std::string note = rec.fragment
	    ? fmt("sherd of %.0f deg: all its points about the axis; ", rec.arcDeg)
	    : std::string("the section at the prime meridian; ");
	if (!rec.twoFaces)
		note += "the exterior line alone (the cloud has one face); ";
	note += "1:1, mm";
	g.note = note;
	out.note = note;
	g.scaleLen = niceLength(std::min(50.0, 0.6 * out.widthMm - 10.0));
	g.scaleDiv = g.scaleLen >= 20.0 ? 10.0 : g.scaleLen / 5.0;
	g.sbX = 5.0;
	g.sbY = out.heightMm - 11.0;
	g.sbH = 1.5;
	return g;
}

/* profile.svg */
std::string writeProfileSvg(const SherdRecord &rec, const DrawingOptions &o,
    const ProfileDrawing &out, const ProfileLayout &g)
{
	const int side = g.side;
	std::string svg;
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
	svg += "<line id=\"axis\" x1=\"" + num(out.axisXMm) + "\" y1=\"" + num(g.axisY0)
	    + "\" x2=\"" + num(out.axisXMm) + "\" y2=\"" + num(g.axisY1)
	    + "\" stroke=\"#000\" stroke-width=\"0.2\" stroke-dasharray=\"6 1.5 0.8 1.5\"/>\n";
	const std::string lw = num(o.lineMm);
	if (rec.twoFaces)
		svg += "<path id=\"section\" d=\"" + pathOf(g.section, true) + "\" fill=\""
		    + (o.fill == SectionFill::Solid ? "#000" : "url(#hatch)")
		    + "\" stroke=\"#000\" stroke-width=\"" + lw
		    + "\" stroke-linejoin=\"round\"/>\n";
	else
		svg += "<path id=\"exterior\" d=\"" + pathOf(g.section, false)
		    + "\" fill=\"none\" stroke=\"#000\" stroke-width=\"" + lw + "\"/>\n";
	svg += "<path id=\"outline\" d=\"" + pathOf(g.outline, false)
	    + "\" fill=\"none\" stroke=\"#000\" stroke-width=\"" + lw + "\"/>\n";
	svg += "<path id=\"outline-ends\" d=\"" + pathOf({g.aTop, g.oTop}, false) + " "
	    + pathOf({g.aBottom, g.oBottom}, false)
	    + "\" fill=\"none\" stroke=\"#000\" stroke-width=\"" + num(0.5 * o.lineMm) + "\"/>\n";
	if (rec.rim)
		svg += "<path id=\"rim\" d=\"" + pathOf(g.rimLine, false)
		    + "\" fill=\"none\" stroke=\"#000\" stroke-width=\"" + lw + "\"/>\n";
	/* A line of text within the drawing's width (about 0.55 em a character). */
	auto fontFor = [&](const std::string &t, double size) {
		return num(std::min(
		    size, (out.widthMm - 10.0) / double(std::max<size_t>(1, t.size())) / 0.55));
	};
	svg += "<text x=\"" + num(0.5 * out.widthMm) + "\" y=\"" + num(o.marginMm + 2.0)
	    + "\" font-family=\"sans-serif\" font-size=\"" + fontFor(g.title, 3.5)
	    + "\" text-anchor=\"middle\">" + xmlEscape(g.title) + "</text>\n";
	svg += "<g id=\"scale\">";
	for (int k = 0; k * g.scaleDiv < g.scaleLen - 1e-9; k++)
		svg += "<rect x=\"" + num(g.sbX + k * g.scaleDiv) + "\" y=\"" + num(g.sbY)
		    + "\" width=\"" + num(g.scaleDiv) + "\" height=\"" + num(g.sbH) + "\" fill=\""
		    + (k % 2 ? "#fff" : "#000") + "\" stroke=\"#000\" stroke-width=\"0.15\"/>";
	svg += "<text x=\"" + num(g.sbX) + "\" y=\"" + num(g.sbY + 5.0)
	    + "\" font-family=\"sans-serif\" font-size=\"2.8\">0</text><text x=\""
	    + num(g.sbX + g.scaleLen) + "\" y=\"" + num(g.sbY + 5.0)
	    + "\" font-family=\"sans-serif\" font-size=\"2.8\" text-anchor=\"middle\">"
	    + fmt("%.0f mm", g.scaleLen) + "</text></g>\n";
	svg += "<text id=\"note\" x=\"" + num(g.sbX) + "\" y=\"" + num(out.heightMm - 2.0)
	    + "\" font-family=\"sans-serif\" font-size=\"" + fontFor(g.note, 2.5) + "\">"
	    + xmlEscape(g.note) + "</text>\n";
	svg += "</svg>\n";
	return svg;
}

/* The PNG's canvas: drawing mm to sub-pixel points, polylines in black. */
class Raster
{
    public:
	static constexpr int kShift = 4;

	Raster(Image &png, double mmPerPx, int width, int height)
	    : img_(height, width, CV_8UC1, png.data.data())
	    , mmPerPx_(mmPerPx)
	    , sub_((1 << kShift) / mmPerPx)
	{
	}

	cv::Mat &img() { return img_; }
	double mmPerPx() const { return mmPerPx_; }

	cv::Point px(const Eigen::Vector2d &p) const
	{
		/* The pixel's centre is its coordinate + 0.5. */
		return cv::Point(static_cast<int>(std::lround(p.x() * sub_ - 0.5 * (1 << kShift))),
		    static_cast<int>(std::lround(p.y() * sub_ - 0.5 * (1 << kShift))));
	}

	std::vector<cv::Point> poly(const Polyline &l) const
	{
		std::vector<cv::Point> v;
		for (const auto &p : l)
			v.push_back(px(p));
		return v;
	}

	void line(const Polyline &l, bool closed, int t)
	{
		const std::vector<std::vector<cv::Point>> v = {poly(l)};
		cv::polylines(img_, v, closed, cv::Scalar(0), t, cv::LINE_AA, kShift);
	}

    private:
	cv::Mat img_;
	double mmPerPx_;
	double sub_;
};

/* The section, the outline, the rim and the centre line. */
void rasteriseGeometry(const SherdRecord &rec, const DrawingOptions &o, const ProfileDrawing &out,
    const ProfileLayout &g, Raster &r)
{
	cv::Mat &img = r.img();
	const double mmPerPx = r.mmPerPx();
	const int W = img.cols, H = img.rows;
	const cv::Scalar black(0);
	const int thick = std::max(1, static_cast<int>(std::lround(o.lineMm / mmPerPx)));
	if (rec.twoFaces) {
		const std::vector<std::vector<cv::Point>> v = {r.poly(g.section)};
		if (o.fill == SectionFill::Solid)
			cv::fillPoly(img, v, black, cv::LINE_8, Raster::kShift);
		else {
			cv::Mat mask(H, W, CV_8U, cv::Scalar(0));
			cv::fillPoly(mask, v, cv::Scalar(255), cv::LINE_8, Raster::kShift);
			const int period
			    = std::max(3, static_cast<int>(std::lround(1.0 / mmPerPx)));
			for (int y = 0; y < H; y++)
				for (int x = 0; x < W; x++)
					if (mask.at<uint8_t>(y, x)
					    && (x + y) % period < std::max(1, period / 4))
						img.at<uint8_t>(y, x) = 0;
		}
		r.line(g.section, true, thick);
	} else
		r.line(g.section, false, thick);
	r.line(g.outline, false, thick);
	r.line({g.aTop, g.oTop}, false, std::max(1, thick / 2));
	r.line({g.aBottom, g.oBottom}, false, std::max(1, thick / 2));
	if (rec.rim)
		r.line(g.rimLine, false, thick);
	/* The centre line, dash-dot (6, 1.5, 0.8, 1.5 mm). */
	const double pattern[4] = {6.0, 1.5, 0.8, 1.5};
	double y = g.axisY0;
	for (int k = 0; y < g.axisY1; k++) {
		const double len = pattern[k % 4];
		if (k % 2 == 0)
			r.line({Eigen::Vector2d(out.axisXMm, y),
				   Eigen::Vector2d(out.axisXMm, std::min(y + len, g.axisY1))},
			    false, std::max(1, static_cast<int>(std::lround(0.2 / mmPerPx))));
		y += len;
	}
}

/* The title, the scale bar and the note. */
void rasteriseTexts(
    const ProfileDrawing &out, const DrawingOptions &o, const ProfileLayout &g, Raster &r)
{
	cv::Mat &img = r.img();
	const double mmPerPx = r.mmPerPx();
	const int W = img.cols;
	const cv::Scalar black(0);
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
	text(g.title, 0.5 * out.widthMm, o.marginMm + 2.0, 3.0, true);
	for (int k = 0; k * g.scaleDiv < g.scaleLen - 1e-9; k++) {
		const cv::Point a = r.px({g.sbX + k * g.scaleDiv, g.sbY}),
				b = r.px({g.sbX + (k + 1) * g.scaleDiv, g.sbY + g.sbH});
		cv::rectangle(img, a, b, black, k % 2 ? 1 : cv::FILLED, cv::LINE_8, Raster::kShift);
	}
	text("0", g.sbX, g.sbY + 5.0, 2.5, false);
	text(fmt("%.0f mm", g.scaleLen), g.sbX + g.scaleLen, g.sbY + 5.0, 2.5, true);
	text(g.note, g.sbX, out.heightMm - 2.0, 2.2, false);
}

/* profile.png: the same geometry; sets the image and its dpi in `out`. */
void rasteriseProfile(
    const SherdRecord &rec, const DrawingOptions &o, const ProfileLayout &g, ProfileDrawing &out)
{
	/* A very large vessel is drawn coarser (at most 12000 px across). */
	double mmPerPx = o.mmPerPx;
	while (std::max(out.widthMm, out.heightMm) / mmPerPx > 12000.0)
		mmPerPx *= 2.0;
	out.dpi = 25.4 / mmPerPx;
	const int W = static_cast<int>(std::ceil(out.widthMm / mmPerPx)),
		  H = static_cast<int>(std::ceil(out.heightMm / mmPerPx));
	/* Black on white: one grey channel (the same pixels as in colour, a third of the bytes to
	 * draw and deflate). */
	out.png = makeImage(W, H, 1, 8, 255);
	Raster r(out.png, mmPerPx, W, H);
	rasteriseGeometry(rec, o, out, g, r);
	rasteriseTexts(out, o, g, r);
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
	const ProfileLayout layout = layOutProfile(rec, o, out);
	out.svg = writeProfileSvg(rec, o, out, layout);
	rasteriseProfile(rec, o, layout, out);
	return out;
}

} // namespace relicscan::unfold
