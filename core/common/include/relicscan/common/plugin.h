#pragma once

#include <string>

namespace relicscan {

/* Parts that need heavy libraries (PCL's file I/O with VTK, libcamera with its tracing, the
 * station's commands with the drivers, OpenCV's calibration and PCL) are modules loaded on first
 * use, so that unfold starts in about 20 ms and a station without a camera module still unfolds. A module is librelicscan_<name>.so, looked for
 * in $RELICSCAN_PLUGIN_DIR, then <the executable's folder>/../lib/relicscan (installed), then
 * the build tree's lib/relicscan. */
struct PluginSymbol {
	void *address = nullptr; // null: error says why (not found where, or the loader's message)
	std::string error;
};

/* The address of symbol in module name; each module is loaded once per process and stays. */
PluginSymbol pluginSymbol(const std::string &name, const char *symbol);

/* Where the modules are looked for, in order (for messages and hw-check). */
std::string pluginSearchPath();

} // namespace relicscan

/* What a module marks its entry points with. */
#define RELICSCAN_PLUGIN_EXPORT extern "C" __attribute__((visibility("default")))
