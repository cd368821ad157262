/* The stable counting sort that buckets points by height and by image tile, against std's stable
 * sort; forChunks visits every index once, in numbered chunks. */
#include <algorithm>
#include <atomic>
#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include "counting_sort.h"
#include "relicscan/common/parallel.h"

using namespace relicscan;

TEST(CountingSort, MatchesAStableSortByBucketAndLeavesOutTheExcluded)
{
	for (const size_t n : {size_t(0), size_t(1), size_t(1000), size_t(300000)}) { // 300,000: several chunks
		std::mt19937 rng(static_cast<unsigned>(n));
		constexpr int kBuckets = 37;
		std::vector<int> key(n);
		for (auto &k : key)
			k = static_cast<int>(rng() % (kBuckets + 1)) - 1; // -1: left out
		std::vector<uint32_t> placed(n, UINT32_MAX);
		const size_t kept = static_cast<size_t>(std::count_if(key.begin(), key.end(), [](int k) { return k >= 0; }));
		std::vector<uint32_t> order(kept, UINT32_MAX);
		const std::vector<uint32_t> start = unfold::countingSort(
			n, kBuckets, [&](size_t i) { return key[i]; }, [&](size_t i, uint32_t at) { order.at(at) = static_cast<uint32_t>(i); });

		std::vector<uint32_t> expected;
		for (uint32_t i = 0; i < n; i++)
			if (key[i] >= 0)
				expected.push_back(i);
		std::stable_sort(expected.begin(), expected.end(), [&](uint32_t a, uint32_t b) { return key[a] < key[b]; });
		EXPECT_EQ(order, expected) << n << " items";
		ASSERT_EQ(start.size(), static_cast<size_t>(kBuckets) + 1);
		EXPECT_EQ(start[kBuckets], kept);
		for (int b = 0; b < kBuckets; b++)
			for (uint32_t at = start[b]; at < start[b + 1]; at++)
				ASSERT_EQ(key[order[at]], b) << "item at " << at << " is outside bucket " << b;
	}
}

TEST(ForChunks, VisitsEveryIndexOnceInNumberedChunks)
{
	const size_t n = 200001, chunk = 4096;
	std::vector<std::atomic<int>> seen(n);
	std::vector<std::atomic<int>> chunkSeen(chunkCount(n, chunk));
	forChunks(n, chunk, [&](size_t begin, size_t end, size_t ch) {
		EXPECT_EQ(begin, ch * chunk);
		EXPECT_EQ(end, std::min(n, begin + chunk));
		chunkSeen[ch]++;
		for (size_t i = begin; i < end; i++)
			seen[i]++;
	});
	EXPECT_EQ(chunkCount(n, chunk), 49u);
	for (size_t i = 0; i < n; i++)
		ASSERT_EQ(seen[i].load(), 1) << i;
	for (const auto &c : chunkSeen)
		EXPECT_EQ(c.load(), 1);
}
