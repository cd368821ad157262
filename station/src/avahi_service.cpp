#include "avahi_service.h"
#include "relicscan/common/xml_escape.h"

#include "relicscan/common/atomic_dir.h"

namespace relicscan::station
{

std::string avahiServiceXml(const std::string &name, int port, bool tls)
{
	return "<?xml version=\"1.0\" standalone='no'?>\n"
	       "<!DOCTYPE service-group SYSTEM \"avahi-service.dtd\">\n"
	       "<!-- Written by relicscan daemon at start ([station] in "
	       "/etc/relicscan/station.toml); removed when it stops. -->\n"
	       "<service-group>\n"
	       "  <name>"
	    + xmlEscape(name)
	    + "</name>\n"
	      "  <service>\n"
	      "    <type>"
	    + std::string(tls ? "_https._tcp" : "_http._tcp")
	    + "</type>\n"
	      "    <port>"
	    + std::to_string(port)
	    + "</port>\n"
	      "    <txt-record>path=/</txt-record>\n"
	      "  </service>\n"
	      "</service-group>\n";
}

Status writeAvahiService(
    const std::filesystem::path &file, const std::string &name, int port, bool tls)
{
	std::error_code ec;
	const std::filesystem::path folder = file.parent_path().empty() ? "." : file.parent_path();
	if (!std::filesystem::is_directory(folder, ec))
		return {StatusCode::NotFound,
		    folder.string() + " does not exist (Avahi is not installed)"};
	return writeFileAtomic(file, avahiServiceXml(name, port, tls));
}

} // namespace relicscan::station
