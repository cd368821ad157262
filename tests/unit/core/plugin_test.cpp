#include <gtest/gtest.h>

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
