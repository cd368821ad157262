#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>

namespace relicscan::test {

/* The shared real data: $RELICSCAN_TEST_DATA, else ../shared/data beside the repository. */
inline std::filesystem::path testDataDir()
{
	if (const char *env = std::getenv("RELICSCAN_TEST_DATA"); env && *env)
		return env;
	return RELICSCAN_DEFAULT_TEST_DATA;
}

/* Path of one data file, or empty when it is absent. */
inline std::filesystem::path testDataFile(const std::string &relative)
{
	std::filesystem::path p = testDataDir() / relative;
	return std::filesystem::exists(p) ? p : std::filesystem::path();
}

/* A fresh temporary folder, removed by the destructor. */
class TempDir
{
public:
	TempDir()
	{
		std::string tmpl = (std::filesystem::temp_directory_path() / "relicscan-test-XXXXXX").string();
		path_ = ::mkdtemp(tmpl.data());
	}
	~TempDir()
	{
		std::error_code ec;
		std::filesystem::remove_all(path_, ec);
	}
	const std::filesystem::path &path() const { return path_; }

private:
	std::filesystem::path path_;
};

} // namespace relicscan::test

/* Skips the current test, saying which data file is missing. */
#define RELICSCAN_REQUIRE_DATA(var, relative)                                                   \
	const std::filesystem::path var = relicscan::test::testDataFile(relative);              \
	if (var.empty())                                                                        \
	GTEST_SKIP() << "test data " << (relicscan::test::testDataDir() / relative).string()    \
		     << " is absent (set RELICSCAN_TEST_DATA)"
