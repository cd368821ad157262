#pragma once

#include <string>

#include "relicscan/common/status.h"
#include "relicscan/unfold/image.h"
#include "relicscan/unfold/sherd_record.h"

namespace relicscan::unfold
{

/* The pottery drawing of a record (sherd_record.h): profile.svg and profile.png, at 1:1.
 *
 * The conventions (Orton and Hughes, Pottery in Archaeology, 2nd ed. 2013, ch. 7; Collett,
 * Introduction to Drawing Archaeological Pottery, CIfA 2012): the vessel's axis vertical, drawn
 * as a dash-dot centre line, the rim at the top; on one side of it the section of the wall,
 * filled solid black (the usual fill for a pottery section; hatching is the option for a drawing
 * that is to be coloured or annotated inside the section), bounded by the exterior and interior
 * profile lines and the breaks joining them; on the other side the exterior's outline. "The
 * convention most widely followed is to show the interior view on the left and the exterior on
 * the right" (Orton and Hughes; reversed in some Eastern European and American publications):
 * the section is on the left by default, SectionSide::Right reverses it. With a rim, the rim line
 * runs across from the section to the outline and the rim diameter (+- its sd) and the EVE are
 * written above it. A scale bar (10 mm divisions) and a one-line note are at the bottom.
 *
 * Geometry: a point (r, z) of the record's profile is drawn at x = axisXMm + side * r (side -1:
 * the section on the left), y = topYMm - z, in mm, the SVG's user unit (its viewBox is in mm and
 * its width and height say "mm", so it prints at 1:1). profile.png rasterises the same geometry
 * at mmPerPx. */
enum class SectionSide { Left, Right };
enum class SectionFill { Solid, Hatched };

struct DrawingOptions {
	SectionSide side = SectionSide::Left;
	SectionFill fill = SectionFill::Solid;
	double mmPerPx = 0.1; // profile.png's pixel (254 dpi)
	double marginMm = 15.0;
	double lineMm = 0.3; // the profile lines' width
};

struct ProfileDrawing {
	Status status;
	std::string svg;
	Image png; // grey, 8 bits (black on white)
	double dpi = 0.0;
	double widthMm = 0.0, heightMm = 0.0;
	double axisXMm = 0.0, topYMm = 0.0; // the mapping above
	int side = -1; // -1: the section on the left of the axis, +1 on the right
	std::string note;
};

ProfileDrawing drawProfile(const SherdRecord &record, const DrawingOptions &options = {});

} // namespace relicscan::unfold
