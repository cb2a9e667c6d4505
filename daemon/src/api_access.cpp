// What the API server checks outside itself before it serves (see api_server.hpp): the
// operator token file, and whether another instance already answers on the Unix socket.
#include <fmt/format.h>
#include <sys/stat.h>

#include <boost/asio/io_context.hpp>
#include <boost/asio/local/stream_protocol.hpp>
#include <lidar/config/text_file.hpp>
#include <stdexcept>
#include <string>

#include "api_server.hpp"

namespace lidar::daemon {

namespace asio = boost::asio;
using local_stream = asio::local::stream_protocol;

std::string read_operator_token(const std::string& path) {
    std::string text;
    try {
        text = config::read_regular_file(path, 4096);
    } catch (const config::FileError& e) {
        throw std::runtime_error(std::string("api: operator token file ") + e.what());
    }
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0)
        throw std::runtime_error("api: operator token file " + path + ": cannot stat it");
    // A secret that every local user can read (0644, 0666) protects nothing.
    if ((st.st_mode & (S_IROTH | S_IWOTH)) != 0)
        throw std::runtime_error(
            fmt::format("api: operator token file {} has mode {:04o}: others may read or write it; "
                        "chmod 0600 (or 0640 for the service's group)",
                        path, st.st_mode & 07777U));
    std::string token = text.substr(0, text.find('\n'));
    while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
    if (token.size() < 16)
        throw std::runtime_error("api: the operator token in " + path +
                                 " is shorter than 16 characters");
    return token;
}

void ApiServer::check_socket_free(const std::string& path) {
    struct stat st {};
    if (::lstat(path.c_str(), &st) != 0 || !S_ISSOCK(st.st_mode)) return;
    asio::io_context io;
    local_stream::socket probe(io);
    boost::system::error_code ec;
    probe.connect(local_stream::endpoint(path), ec);
    if (!ec)
        throw std::runtime_error("api: another lidar-focusd answers on " + path +
                                 ": stop it first, or give this one another socket");
}

}  // namespace lidar::daemon
