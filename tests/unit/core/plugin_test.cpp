#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "relicscan/common/plugin.h"

using namespace relicscan;

TEST(Plugin, BuiltModuleIsFoundAndItsEntryPointResolved)
{
	const PluginSymbol s = pluginSymbol("pcd", "relicscanReadPcd");
	EXPECT_NE(s.address, nullptr) << s.error;
	EXPECT_TRUE(s.error.empty());
}

TEST(Plugin, MissingModuleOrSymbolSaysWhat)
{
	const PluginSymbol m = pluginSymbol("no_such_module", "f");
	EXPECT_EQ(m.address, nullptr);
	EXPECT_NE(m.error.find("librelicscan_no_such_module.so is not installed"), std::string::npos) << m.error;
	EXPECT_NE(m.error.find("RELICSCAN_PLUGIN_DIR"), std::string::npos) << m.error;
	const PluginSymbol s = pluginSymbol("pcd", "noSuchEntryPoint");
	EXPECT_EQ(s.address, nullptr);
	EXPECT_NE(s.error.find("has no noSuchEntryPoint"), std::string::npos) << s.error;
}

TEST(Plugin, SearchPathListsTheEnvironmentsFolderFirstThenTheInstalledOne)
{
	/* $RELICSCAN_PLUGIN_DIR first, then <executable's folder>/../lib/relicscan, ':' between,
	 * none empty. */
	const char *old = std::getenv("RELICSCAN_PLUGIN_DIR");
	const std::string saved = old ? old : "";
	setenv("RELICSCAN_PLUGIN_DIR", "/opt/relicscan-modules", 1);
	const std::string path = pluginSearchPath();
	if (old)
		setenv("RELICSCAN_PLUGIN_DIR", saved.c_str(), 1);
	else
		unsetenv("RELICSCAN_PLUGIN_DIR");
	std::vector<std::string> dirs;
	for (size_t at = 0; at <= path.size();) {
		const size_t colon = std::min(path.find(':', at), path.size());
		dirs.push_back(path.substr(at, colon - at));
		at = colon + 1;
	}
	ASSERT_GE(dirs.size(), 2u) << path;
	EXPECT_EQ(dirs[0], "/opt/relicscan-modules");
	const std::string exe = std::filesystem::read_symlink("/proc/self/exe").string();
	EXPECT_EQ(dirs[1], (std::filesystem::path(exe).parent_path().parent_path() / "lib" / "relicscan").string());
	for (const auto &d : dirs)
		EXPECT_FALSE(d.empty()) << path;
	/* Without the variable its folder is not listed. */
	unsetenv("RELICSCAN_PLUGIN_DIR");
	EXPECT_EQ(pluginSearchPath().find("/opt/relicscan-modules"), std::string::npos);
	if (old)
		setenv("RELICSCAN_PLUGIN_DIR", saved.c_str(), 1);
}
