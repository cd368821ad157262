#include "relicscan/common/plugin.h"

#include <cstdlib>
#include <dlfcn.h>
#include <filesystem>
#include <map>
#include <mutex>
#include <vector>

#include "relicscan/common/log.h"

namespace relicscan {

namespace fs = std::filesystem;

namespace {

std::vector<fs::path> searchDirs()
{
	std::vector<fs::path> dirs;
	if (const char *env = std::getenv("RELICSCAN_PLUGIN_DIR"); env && *env)
		dirs.emplace_back(env);
	std::error_code ec;
	const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
	if (!ec)
		dirs.push_back(exe.parent_path().parent_path() / "lib" / "relicscan");
#ifdef RELICSCAN_BUILD_PLUGIN_DIR
	dirs.emplace_back(RELICSCAN_BUILD_PLUGIN_DIR);
#endif
	return dirs;
}

struct Loaded {
	void *handle = nullptr;
	std::string error;
};

} // namespace

std::string pluginSearchPath()
{
	std::string s;
	for (const auto &d : searchDirs()) {
		if (!s.empty())
			s += ':';
		s += d.string();
	}
	return s;
}

PluginSymbol pluginSymbol(const std::string &name, const char *symbol)
{
	static std::mutex mutex;
	static std::map<std::string, Loaded> modules;
	std::lock_guard lock(mutex);
	auto it = modules.find(name);
	if (it == modules.end()) {
		Loaded l;
		const std::string file = "librelicscan_" + name + ".so";
		std::string tried;
		for (const auto &dir : searchDirs()) {
			const fs::path path = dir / file;
			std::error_code ec;
			if (!fs::exists(path, ec)) {
				tried += (tried.empty() ? "" : ", ") + dir.string();
				continue;
			}
			l.handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
			if (l.handle) {
				log::category("plugin")->debug("loaded {}", path.string());
			} else {
				const char *e = ::dlerror();
				l.error = "cannot load " + path.string() + ": " + (e ? e : "unknown error");
			}
			break;
		}
		if (!l.handle && l.error.empty())
			l.error = file + " is not installed (looked in " + tried + "; set RELICSCAN_PLUGIN_DIR)";
		it = modules.emplace(name, std::move(l)).first;
	}
	PluginSymbol s;
	if (!it->second.handle) {
		s.error = it->second.error;
		return s;
	}
	::dlerror();
	s.address = ::dlsym(it->second.handle, symbol);
	if (!s.address) {
		const char *e = ::dlerror();
		s.error = "librelicscan_" + name + ".so has no " + symbol + (e ? std::string(": ") + e : "");
	}
	return s;
}

} // namespace relicscan
