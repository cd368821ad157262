#pragma once

#include <filesystem>
#include <memory>
#include <string>

#include "relicscan/common/status.h"
#include "station_config.h"

namespace relicscan::station {

class Station;

/* Where the web page's files are: [http] web_root, else share/relicscan/web beside the
 * executable's prefix, /usr/share/relicscan/web, the source tree's station/web (a build tree).
 * Empty when none holds an index.html. */
std::filesystem::path findWebRoot(const StationConfig &config);

/*
 * The station's HTTP API (docs/api.md) and web page over cpp-httplib: plain HTTP, or HTTPS when
 * the config names a certificate and key. Bearer token on everything but /api/v1/health; bodies
 * over 64 KiB refused; read/write timeouts; at most a few requests in flight per client address.
 */
class HttpApi
{
public:
	HttpApi(Station &station, const StationConfig &config, std::string token);
	~HttpApi();
	HttpApi(const HttpApi &) = delete;
	HttpApi &operator=(const HttpApi &) = delete;

	/* Binds the port (before READY=1). */
	Status bind();
	int port() const;
	/* Serves until stop() (blocks the calling thread). */
	void serve();
	/* Ends serve() and every event stream; may be called from any thread or a signal's loop. */
	void stop();

private:
	struct Impl;
	std::unique_ptr<Impl> impl_;
};

} // namespace relicscan::station
