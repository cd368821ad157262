/* fsyncPath: a file and a folder are synced, a missing path or one that cannot be opened is an
 * I/O error that names the path. */
#include <fstream>

#include <gtest/gtest.h>

#include "relicscan/common/atomic_dir.h"
#include "test_data.h"

using namespace relicscan;

TEST(FsyncPathDirect, FilesAndFoldersSyncMissingPathsFail)
{
	relicscan::test::TempDir dir;
	const auto file = dir.path() / "a.txt";
	std::ofstream(file) << "data";
	EXPECT_TRUE(fsyncPath(file).ok());
	EXPECT_TRUE(fsyncPath(dir.path()).ok());
	const auto missing = dir.path() / "missing.txt";
	const Status s = fsyncPath(missing);
	EXPECT_EQ(s.code(), StatusCode::IoError);
	EXPECT_NE(s.message().find(missing.string()), std::string::npos) << s.message();
	EXPECT_NE(s.message().find("No such file"), std::string::npos) << s.message();
	/* Below a file, and an empty path. */
	EXPECT_EQ(fsyncPath(file / "below").code(), StatusCode::IoError);
	EXPECT_EQ(fsyncPath("").code(), StatusCode::IoError);
	/* Syncing does not touch the file. */
	std::ifstream in(file);
	std::string text;
	in >> text;
	EXPECT_EQ(text, "data");
}
