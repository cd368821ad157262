#include <fstream>
#include <iterator>

#include <unistd.h>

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

TEST(AtomicFile, PiecesOfAllSizesArriveInOrderOnlyAtCommit)
{
	/* The same whether the commit waits for the disk or leaves that to a StagedDir. */
	for (FileSync sync : {FileSync::Now, FileSync::Staged}) {
		test::TempDir dir;
		const fs::path path = dir.path() / "f.bin";
		std::string expect;
		{
			AtomicFile f;
			ASSERT_TRUE(f.open(path).ok());
			/* Small pieces (buffered), one larger than the buffer (written through), small again. */
			for (size_t size : {size_t(1), size_t(1000), size_t(700000), size_t(3) << 20, size_t(5), size_t(900000)}) {
				std::string piece(size, '\0');
				for (size_t i = 0; i < size; i++)
					piece[i] = static_cast<char>((expect.size() + i) * 7 % 251);
				ASSERT_TRUE(f.write(piece.data(), piece.size()).ok());
				expect += piece;
			}
			EXPECT_FALSE(fs::exists(path)) << "visible before commit";
			ASSERT_TRUE(f.commit(sync).ok());
		}
		std::ifstream in(path, std::ios::binary);
		const std::string got((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
		EXPECT_EQ(got.size(), expect.size());
		EXPECT_TRUE(got == expect);
		EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
	}
}

TEST(AtomicFile, WithoutCommitNothingIsLeft)
{
	test::TempDir dir;
	{
		AtomicFile f;
		ASSERT_TRUE(f.open(dir.path() / "f").ok());
		ASSERT_TRUE(f.write("abc", 3).ok());
	}
	EXPECT_TRUE(fs::is_empty(dir.path()));
	AtomicFile g;
	EXPECT_EQ(g.open(dir.path() / "missing" / "f").code(), StatusCode::IoError);
	EXPECT_EQ(g.write("x", 1).code(), StatusCode::IoError) << "the first error sticks";
	EXPECT_FALSE(g.commit().ok());
	EXPECT_TRUE(fs::is_empty(dir.path()));
}

/* Issue 20 row 13: a temporary is created by its writer alone, under a name nobody can plant a
 * symlink at beforehand; two writers of one path do not share one. */
TEST(AtomicFile, TemporaryIsExclusiveUnpredictableAndNotFollowed)
{
	test::TempDir dir;
	const fs::path target = dir.path() / "current.yml", victim = dir.path() / "victim";
	{
		std::ofstream(victim) << "keep";
	}
	/* The names a writer of this process could have guessed to use. */
	fs::create_symlink(victim, fs::path(target.string() + ".tmp-" + std::to_string(::getpid())));
	AtomicFile a, b;
	ASSERT_TRUE(a.open(target).ok());
	ASSERT_TRUE(b.open(target).ok());
	ASSERT_TRUE(a.write("first", 5).ok());
	ASSERT_TRUE(b.write("second", 6).ok());
	ASSERT_TRUE(a.commit().ok());
	ASSERT_TRUE(b.commit().ok()) << "the second writer's temporary was the first's";
	std::ifstream v(victim), t(target);
	EXPECT_EQ(std::string(std::istreambuf_iterator<char>(v), {}), "keep") << "written through a planted symlink";
	EXPECT_FALSE(fs::is_symlink(target));
	EXPECT_EQ(std::string(std::istreambuf_iterator<char>(t), {}), "second");
}
