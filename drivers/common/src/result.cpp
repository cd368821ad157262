#include "relicscan/drivers/result.h"

#include <cstring>
#include <string>

namespace relicscan::drivers {

std::string errorName(int error)
{
	if (error == 0)
		return "ok";
	int e = error < 0 ? -error : error;
	const char *name = strerrorname_np(e);
	std::string text = name ? name : ("errno " + std::to_string(e));
	text += " (";
	text += std::strerror(e);
	text += ")";
	return text;
}

} // namespace relicscan::drivers
