/* [station] and [archive] in the config, and the Avahi service file the daemon writes. */
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "archive_sync.h"
#include "avahi_service.h"
#include "station_config.h"
#include "test_data.h"

namespace relicscan::station
{
namespace
{

namespace fs = std::filesystem;

std::string parseError(const std::string &toml)
{
	return parseStationConfig(toml, "station.toml").status.message();
}

TEST(ArchiveConfig, KeysAreReadAndCheckedWithTheirNames)
{
	test::TempDir tmp;
	const fs::path conf = tmp.path() / "rclone.conf";
	std::ofstream(conf) << "[site]\ntype = local\n";
	const auto r = parseStationConfig(
	    "[station]\nname = \"station-b\"\navahi_service = \"\"\n"
	    "[storage]\nfree_archived = true\n"
	    "[archive]\nenabled = true\nremote = \"site:dig-2026/station-b\"\nrclone_config = \""
		+ conf.string()
		+ "\"\nbwlimit = \"1M:off\"\nsource_organization = \"Khirbet Survey\"\n"
		  "retry_min_s = 5\nretry_max_s = 300\n",
	    "station.toml");
	ASSERT_TRUE(r.status.ok()) << r.status.message();
	EXPECT_EQ(r.config.host.name, "station-b");
	EXPECT_TRUE(r.config.host.avahiService.empty());
	EXPECT_TRUE(r.config.storage.freeArchived);
	EXPECT_TRUE(r.config.archive.enabled);
	EXPECT_EQ(r.config.archive.remote, "site:dig-2026/station-b");
	EXPECT_EQ(r.config.archive.bwlimit, "1M:off");
	EXPECT_EQ(r.config.archive.sourceOrganization, "Khirbet Survey");
	EXPECT_EQ(r.config.archive.retryMinS, 5);
	EXPECT_EQ(r.config.archive.retryMaxS, 300);

	EXPECT_EQ(parseError("[archive]\nremote = \"nocolon\"\n"),
	    "station.toml: [archive] remote: 'nocolon' is not rclone's name:path (a remote of "
	    "rclone_config, a "
	    "colon, a path)");
	EXPECT_EQ(parseError("[archive]\nremote = \"-x:y\"\n"),
	    "station.toml: [archive] remote: '-x' is not a remote's name (letters, digits, _ - . "
	    "and space)");
	EXPECT_EQ(parseError("[archive]\nremote = \"s:a/../b\"\n"),
	    "station.toml: [archive] remote: the path 'a/../b' holds '..'");
	EXPECT_EQ(parseError("[archive]\nbwlimit = \"fast\"\n"),
	    "station.toml: [archive] bwlimit: 'fast' is not rclone's --bwlimit (off, 512k, 1M, "
	    "10M:off, ...)");
	EXPECT_EQ(parseError("[archive]\nenabled = true\nrclone_config = \"/x\"\n"),
	    "station.toml: [archive] remote: must be set when enabled = true");
	EXPECT_EQ(parseError("[archive]\nenabled = true\nremote = \"s:x\"\nrclone_config = "
			     "\"/nonexistent/rclone.conf\"\n"),
	    "station.toml: [archive] rclone_config: /nonexistent/rclone.conf: no such file");
	EXPECT_EQ(parseError("[archive]\nretry_min_s = 60\nretry_max_s = 30\n"),
	    "station.toml: [archive] retry_max_s: 30 is below retry_min_s (60)");
	EXPECT_EQ(parseError("[station]\nname = \"Station A\"\n"),
	    "station.toml: [station] name: 'Station A' is not a host name (a-z, 0-9 and '-', 1..63 "
	    "characters)");
	EXPECT_EQ(parseError("[archive]\nurl = \"x\"\n")
		      .rfind("station.toml: [archive] url: unknown key", 0),
	    0u);
	/* No name: the host's. */
	const auto d = parseStationConfig("", "station.toml");
	ASSERT_TRUE(d.status.ok());
	EXPECT_FALSE(d.config.host.name.empty());
	EXPECT_FALSE(d.config.archive.enabled);
}

TEST(ArchiveConfig, RemoteFoldersJoinAsRcloneReadsThem)
{
	EXPECT_EQ(remoteJoin("site:", "20261224-001242-00"), "site:20261224-001242-00");
	EXPECT_EQ(remoteJoin("site:dig", "20261224-001242-00"), "site:dig/20261224-001242-00");
	EXPECT_EQ(remoteJoin("site:dig/", "x"), "site:dig/x");
}

TEST(AvahiService, TheFileAnnouncesTheStationsNameAndPort)
{
	test::TempDir tmp;
	const fs::path file = tmp.path() / "services" / "relicscan.service";
	/* No services folder (Avahi not installed): nothing written. */
	EXPECT_EQ(writeAvahiService(file, "station-a", 8080, false).code(), StatusCode::NotFound);
	EXPECT_FALSE(fs::exists(file));
	fs::create_directories(file.parent_path());
	ASSERT_TRUE(writeAvahiService(file, "station-a", 8081, false).ok());
	std::ifstream in(file);
	std::stringstream s;
	s << in.rdbuf();
	const std::string xml = s.str();
	/* avahi.service(5): a service-group with the name and one service of a type and a port. */
	EXPECT_EQ(xml.rfind("<?xml version=\"1.0\" standalone='no'?>\n<!DOCTYPE service-group "
			    "SYSTEM \"avahi-service.dtd\">\n",
		      0),
	    0u);
	const auto at = [&](const std::string &t) { return xml.find(t); };
	ASSERT_NE(at("<service-group>"), std::string::npos);
	EXPECT_LT(at("<service-group>"), at("<name>station-a</name>"));
	EXPECT_LT(at("<name>station-a</name>"), at("<service>"));
	EXPECT_LT(at("<service>"), at("<type>_http._tcp</type>"));
	EXPECT_LT(at("<type>_http._tcp</type>"), at("<port>8081</port>"));
	EXPECT_LT(at("<port>8081</port>"), at("</service>"));
	EXPECT_LT(at("</service>"), at("</service-group>"));
	/* Only the file itself in the folder (the temporary renamed over it). */
	int files = 0;
	for (const auto &e : fs::directory_iterator(file.parent_path()))
		files += e.is_regular_file();
	EXPECT_EQ(files, 1);
	EXPECT_NE(
	    avahiServiceXml("s", 443, true).find("<type>_https._tcp</type>"), std::string::npos);
}

} // namespace
} // namespace relicscan::station
