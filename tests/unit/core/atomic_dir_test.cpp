#include <fstream>

#include <gtest/gtest.h>

#include "relicscan/common/atomic_dir.h"
#include "test_data.h"

using namespace relicscan;
namespace fs = std::filesystem;

TEST(StagedDir, NothingVisibleUntilCommit)
{
	test::TempDir dir;
	fs::path target = dir.path() / "out";
	{
		StagedDir staged;
		ASSERT_TRUE(staged.open(target).ok());
		std::ofstream(staged.file("a.txt")) << "a";
		EXPECT_FALSE(fs::exists(target));
		/* No commit: the staging folder goes away and target never appears. */
	}
	EXPECT_FALSE(fs::exists(target));
	EXPECT_TRUE(fs::is_empty(dir.path()));

	StagedDir staged;
	ASSERT_TRUE(staged.open(target).ok());
	std::ofstream(staged.file("a.txt")) << "a";
	ASSERT_TRUE(staged.commit().ok());
	EXPECT_TRUE(fs::exists(target / "a.txt"));
}

TEST(StagedDir, ReplacesOwnFilesKeepsOthers)
{
	test::TempDir dir;
	fs::path target = dir.path() / "out";
	fs::create_directory(target);
	std::ofstream(target / "mine.txt") << "user";
	std::ofstream(target / "a.txt") << "old";
	StagedDir staged;
	ASSERT_TRUE(staged.open(target).ok());
	std::ofstream(staged.file("a.txt")) << "new";
	ASSERT_TRUE(staged.commit().ok());
	std::ifstream a(target / "a.txt");
	std::string s;
	a >> s;
	EXPECT_EQ(s, "new");
	EXPECT_TRUE(fs::exists(target / "mine.txt"));
	EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
}

TEST(StagedDir, UnwritableParentFails)
{
	/* A parent that is a file cannot hold the output (permissions would not stop root). */
	test::TempDir dir;
	std::ofstream(dir.path() / "file") << "x";
	StagedDir staged;
	Status s = staged.open(dir.path() / "file" / "out");
	EXPECT_EQ(s.code(), StatusCode::IoError);
	EXPECT_NE(s.message().find("cannot"), std::string::npos) << s.message();
	EXPECT_FALSE(fs::exists(dir.path() / "file" / "out"));
}

TEST(WriteFileAtomic, WritesWholeFile)
{
	test::TempDir dir;
	ASSERT_TRUE(writeFileAtomic(dir.path() / "f", "hello").ok());
	std::ifstream f(dir.path() / "f");
	std::string s;
	f >> s;
	EXPECT_EQ(s, "hello");
	EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
	EXPECT_EQ(writeFileAtomic(dir.path() / "missing" / "f", "x").code(), StatusCode::IoError);
}
