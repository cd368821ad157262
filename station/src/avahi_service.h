#pragma once

#include <filesystem>
#include <string>

#include "relicscan/common/status.h"

namespace relicscan::station
{

/*
 * The station on the site network: an Avahi static service file ([station] avahi_service,
 * /etc/avahi/services/relicscan.service by default) written by the daemon at start, once the port
 * is bound, and removed when it stops. avahi-daemon watches that folder and announces the page as
 * a _http._tcp (or _https._tcp with TLS) service named by [station] name on the config's port; the
 * page is at http://<host name>.local:<port>/ (the host name is the machine's: give the station
 * the same name, hostnamectl set-hostname <name>). Generated rather than shipped because the name,
 * the port and TLS come from the config.
 */

/* The service file's text (avahi.service(5)). */
std::string avahiServiceXml(const std::string &name, int port, bool tls);

/* Writes it atomically (temporary, fsync, rename). NotFound when the folder is absent (Avahi is
 * not installed): nothing is written. */
Status writeAvahiService(
    const std::filesystem::path &file, const std::string &name, int port, bool tls);

} // namespace relicscan::station
