/* BM_Preview: what the web page's dial costs. A stored scan of the 651,912-point jar; each
 * iteration turns the dial to a new angle and fetches the 1024 px preview from the daemon's HTTP
 * server on loopback (the Station and its HttpApi in this process, on mock devices). */
#include <benchmark/benchmark.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/common/heap.h"
#include "relicscan/common/log.h"
#include "scan_store.h"
#include "station.h"
#include "station_config.h"
#include "synthetic_relic.h"
/* Last: httplib.h brings <resolv.h>, whose _res macro breaks Eigen's headers after it. */
#include "http_api.h"
#include <httplib.h>

using namespace relicscan;
namespace fs = std::filesystem;

namespace {

int freePort()
{
	const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
	sockaddr_in a{};
	a.sin_family = AF_INET;
	a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
	socklen_t len = sizeof a;
	int port = 0;
	if (::bind(fd, reinterpret_cast<sockaddr *>(&a), sizeof a) == 0 &&
	    ::getsockname(fd, reinterpret_cast<sockaddr *>(&a), &len) == 0)
		port = ntohs(a.sin_port);
	::close(fd);
	return port;
}

void BM_Preview(benchmark::State &state)
{
	const fs::path root = fs::temp_directory_path() / "relicscan-bench-station";
	fs::remove_all(root);
	const fs::path stateDir = root / "state";
	const int port = freePort();
	const std::string toml = "[http]\nbind = \"127.0.0.1\"\nport = " + std::to_string(port) + "\ntoken_file = \"" +
				 (root / "token").string() + "\"\n[storage]\nstate_dir = \"" + stateDir.string() +
				 "\"\nmin_free_mb = 0\n[drivers]\nturntable = \"mock\"\ncamera = \"mock\"\nprojector = \"mock\"\n";
	station::StationConfigResult cr = station::parseStationConfig(toml, "bench.toml");
	if (!cr.status.ok()) {
		state.SkipWithError(cr.status.message().c_str());
		return;
	}
	/* The stored scan: the bench jar as its cloud.ply. */
	const std::string id = "20261216-000000-00";
	{
		station::ScanStore store;
		(void)store.open(stateDir);
		std::unique_ptr<station::StagedScan> staged;
		(void)store.beginScan(id, staged);
		auto relic = test::makeRelic(
			{.radius = [](double z) { return 45.0 + 12.0 * std::sin(M_PI * z / 160.0) - 0.001 * z * z; },
			 .heightMm = 160.0,
			 .points = 651912,
			 .relief = [](double th, double z) { return 0.3 * std::max(0.0, std::sin(12 * th) * std::sin(z / 6.0)); },
			 .noiseMm = 0.03,
			 .colour = true,
			 .colourAt = {},
			 .handleAnglesDeg = {}});
		(void)cloud::writePly(staged->file("cloud.ply"), relic.cloud);
		if (Status st = staged->commit({{"id", id}, {"status", "complete"}, {"unfold", {{"rows", 20}, {"cols", 36}}}});
		    !st.ok()) {
			state.SkipWithError(st.message().c_str());
			return;
		}
	}
	station::TokenResult token = station::loadOrCreateToken(root / "token");
	station::Station st(cr.config);
	if (Status s = st.start(); !s.ok()) {
		state.SkipWithError(s.message().c_str());
		return;
	}
	station::HttpApi api(st, cr.config, token.token);
	if (Status s = api.bind(); !s.ok()) {
		state.SkipWithError(s.message().c_str());
		return;
	}
	std::thread server([&] { api.serve(); });
	httplib::Client client("127.0.0.1", port);
	client.set_read_timeout(60, 0);
	client.set_default_headers({{"Authorization", "Bearer " + token.token}});
	const std::string base = "/api/v1/scans/" + id + "/preview?image=unfolded&width=1024&rotate_deg=";
	/* The first request reads the cloud and fits the sections: not what the dial pays. */
	auto first = client.Get((base + "0").c_str());
	if (!first || first->status != 200) {
		state.SkipWithError("the first preview failed");
	} else {
		int k = 1;
		size_t bytes = 0;
		for (auto _ : state) {
			auto r = client.Get((base + std::to_string((k++ * 37) % 360)).c_str());
			if (!r || r->status != 200) {
				state.SkipWithError("a preview failed");
				break;
			}
			bytes += r->body.size();
		}
		state.counters["png_kb"] = benchmark::Counter(static_cast<double>(bytes) / 1024.0 / std::max<int64_t>(1, k - 1));
	}
	api.stop();
	server.join();
	st.shutdown();
	fs::remove_all(root);
}
BENCHMARK(BM_Preview)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(20);

} // namespace

/* The heap set up as the relicscan executable's main does for the daemon. */
int main(int argc, char **argv)
{
	relicscan::tuneHeapForLargeBuffers();
	benchmark::Initialize(&argc, argv);
	if (benchmark::ReportUnrecognizedArguments(argc, argv))
		return 1;
	benchmark::RunSpecifiedBenchmarks();
	benchmark::Shutdown();
	return 0;
}
