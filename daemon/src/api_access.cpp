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

bool same_secret(std::string_view a, std::string_view b) noexcept {
    unsigned char diff = a.size() == b.size() ? 0 : 1;
    const std::size_t n = std::max(a.size(), b.size());
    for (std::size_t i = 0; i < n; ++i) {
        const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
        const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
        diff = static_cast<unsigned char>(diff | (x ^ y));
    }
    return diff == 0;
}

std::string read_secret_file(const std::string& what, const std::string& path,
                             std::size_t min_chars) {
    std::string text;
    try {
        text = config::read_regular_file(path, 4096);
    } catch (const config::FileError& e) {
        throw std::runtime_error(what + " " + e.what());
    }
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) throw std::runtime_error(what + " " + path + ": cannot stat it");
    // A secret that every local user can read (0644, 0666) protects nothing.
    if ((st.st_mode & (S_IROTH | S_IWOTH)) != 0)
        throw std::runtime_error(
            fmt::format("{} {} has mode {:04o}: others may read or write it; "
                        "chmod 0600 (or 0640 for the service's group)",
                        what, path, st.st_mode & 07777U));
    std::string secret = text.substr(0, text.find('\n'));
    while (!secret.empty() && (secret.back() == '\r' || secret.back() == ' ')) secret.pop_back();
    if (secret.size() < min_chars)
        throw std::runtime_error(fmt::format("{} {}: its first line is shorter than {} characters",
                                             what, path, std::max<std::size_t>(min_chars, 1)));
    return secret;
}

std::string read_operator_token(const std::string& path) {
    return read_secret_file("api: operator token file", path, 16);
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
