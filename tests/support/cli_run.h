#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "test_data.h"

/* The relicscan executable run as a user runs it: its exit code, standard output and error. */
namespace relicscan::test
{

struct CliRun {
	int exitCode = -1;
	std::string out, err;
};

inline CliRun runCli(const std::string &args)
{
	TempDir tmp;
	const std::filesystem::path errFile = tmp.path() / "stderr";
	const std::string cmd
	    = std::string(RELICSCAN_BINARY) + " " + args + " 2>" + errFile.string();
	CliRun r;
	FILE *p = ::popen(cmd.c_str(), "r");
	std::array<char, 4096> buf;
	size_t n;
	while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0)
		r.out.append(buf.data(), n);
	const int status = ::pclose(p);
	r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
	std::ifstream e(errFile);
	r.err.assign(std::istreambuf_iterator<char>(e), {});
	return r;
}

} // namespace relicscan::test
