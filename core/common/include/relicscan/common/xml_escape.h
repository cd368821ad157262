#pragma once

#include <string>
#include <string_view>

namespace relicscan
{

/* Text for XML content or a quoted attribute (SVG drawings, label sheets, Avahi's service file):
 * & < > " ' as entities, control characters as spaces (XML 1.0 allows few of them). */
std::string xmlEscape(std::string_view s);

} // namespace relicscan
