#include "relicscan/common/xml_escape.h"

namespace relicscan
{

std::string xmlEscape(std::string_view s)
{
	std::string out;
	out.reserve(s.size());
	for (char c : s) {
		switch (c) {
		case '&':
			out += "&amp;";
			break;
		case '<':
			out += "&lt;";
			break;
		case '>':
			out += "&gt;";
			break;
		case '"':
			out += "&quot;";
			break;
		case '\'':
			out += "&apos;";
			break;
		default:
			out += (static_cast<unsigned char>(c) < 0x20) ? ' ' : c;
		}
	}
	return out;
}

} // namespace relicscan
