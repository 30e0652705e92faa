#include "tests/support/http_client.hpp"

#include <gtest/gtest.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>

namespace epsqc::testing {
namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace bhttp = beast::http;

// Responses of up to 256 MiB: a test may ask for a large page or export.
constexpr std::uint64_t kBodyLimit = 256u * 1024 * 1024;

bhttp::request<bhttp::string_body> MakeRequest(const RequestSpec& spec, int port) {
  bhttp::request<bhttp::string_body> req;
  req.method_string(spec.method);
  req.target(spec.target);
  req.version(11);
  req.set(bhttp::field::host, "127.0.0.1:" + std::to_string(port));
  if (!spec.token.empty()) req.set(bhttp::field::authorization, "Bearer " + spec.token);
  if (!spec.body.empty() || spec.method == "POST") {
    req.set(bhttp::field::content_type, spec.content_type);
  }
  for (const auto& [k, v] : spec.headers) req.set(k, v);
  req.body() = spec.body;
  req.prepare_payload();
  return req;
}

Reply FromBeast(const bhttp::response<bhttp::string_body>& res) {
  Reply r;
  r.status = static_cast<int>(res.result_int());
  r.body = res.body();
  r.keep_alive = res.keep_alive();
  for (const auto& f : res) r.headers[std::string(f.name_string())] = std::string(f.value());
  return r;
}

net::ip::tcp::endpoint Local(int port) {
  return {net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)};
}

}  // namespace

nlohmann::json Reply::Json() const {
  try {
    return nlohmann::json::parse(body);
  } catch (const std::exception&) {
    ADD_FAILURE() << "not JSON: " << body.substr(0, 300);
    return nullptr;
  }
}

std::string Reply::Header(const std::string& name) const {
  // Header names are case-insensitive (RFC 9110); haproxy, for one, sends them in lower case.
  for (const auto& [key, value] : headers) {
    if (beast::iequals(key, name)) return value;
  }
  return "";
}

std::string Reply::ErrorCode() const {
  const auto j = nlohmann::json::parse(body, nullptr, false);
  return j.is_object() && j.contains("error") ? j["error"].value("code", "") : "";
}

struct Connection::Impl {
  explicit Impl(int p) : port(p), stream(ioc) { stream.connect(Local(port)); }
  int port;
  net::io_context ioc;
  beast::tcp_stream stream;
  beast::flat_buffer buffer;
};

Connection::Connection(int port) : impl_(std::make_unique<Impl>(port)) {}
Connection::~Connection() = default;

Reply Connection::Send(const RequestSpec& spec) {
  auto req = MakeRequest(spec, impl_->port);
  impl_->stream.expires_never();
  bhttp::write(impl_->stream, req);
  bhttp::response_parser<bhttp::string_body> parser;
  parser.body_limit(kBodyLimit);
  bhttp::read(impl_->stream, impl_->buffer, parser);
  return FromBeast(parser.get());
}

bool Connection::WriteRaw(std::string_view bytes) {
  beast::error_code ec;
  net::write(impl_->stream.socket(), net::buffer(bytes.data(), bytes.size()), ec);
  return !ec;
}

void Connection::ShutdownSend() {
  beast::error_code ec;
  impl_->stream.socket().shutdown(net::ip::tcp::socket::shutdown_send, ec);
}

std::optional<Reply> Connection::ReadReply(std::chrono::milliseconds wait) {
  impl_->stream.expires_after(wait);
  bhttp::response_parser<bhttp::string_body> parser;
  parser.body_limit(kBodyLimit);
  beast::error_code ec;
  bhttp::read(impl_->stream, impl_->buffer, parser, ec);
  if (ec) return std::nullopt;
  return FromBeast(parser.get());
}

bool Connection::ClosedByServer(std::chrono::milliseconds wait) {
  impl_->stream.expires_after(wait);
  char byte;
  beast::error_code ec;
  impl_->stream.socket().wait(net::socket_base::wait_read, ec);
  if (ec) return false;
  const auto n = impl_->stream.socket().read_some(net::buffer(&byte, 1), ec);
  return n == 0 && (ec == net::error::eof || ec == net::error::connection_reset);
}

Reply Send(int port, const RequestSpec& spec) {
  Connection c(port);
  return c.Send(spec);
}

Reply Get(int port, const std::string& target, const std::string& token) {
  RequestSpec spec;
  spec.target = target;
  spec.token = token;
  return Send(port, spec);
}

Reply Post(int port, const std::string& target, const std::string& body, const std::string& token,
           const std::string& type) {
  return Send(port, {"POST", target, body, type, token, {}});
}

Reply SendTls(int port, const std::string& ca_file, const RequestSpec& spec) {
  net::io_context ioc;
  net::ssl::context ctx(net::ssl::context::tls_client);
  ctx.load_verify_file(ca_file);  // trust exactly this certificate
  ctx.set_verify_mode(net::ssl::verify_peer);
  beast::ssl_stream<beast::tcp_stream> stream(ioc, ctx);
  beast::get_lowest_layer(stream).connect(Local(port));
  stream.handshake(net::ssl::stream_base::client);
  auto req = MakeRequest(spec, port);
  bhttp::write(stream, req);
  beast::flat_buffer buffer;
  bhttp::response<bhttp::string_body> res;
  bhttp::read(stream, buffer, res);
  return FromBeast(res);
}

}  // namespace epsqc::testing
