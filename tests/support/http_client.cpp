#include "tests/support/http_client.hpp"

#include <gtest/gtest.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <memory>
#include <optional>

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
  explicit Impl(int p) : port(p), plain(std::make_unique<beast::tcp_stream>(ioc)) {
    plain->connect(Local(port));
  }
  Impl(int p, const std::string& ca_file) : port(p), ctx(net::ssl::context::tls_client) {
    ctx->load_verify_file(ca_file);  // trust exactly this certificate
    ctx->set_verify_mode(net::ssl::verify_peer);
    tls = std::make_unique<beast::ssl_stream<beast::tcp_stream>>(ioc, *ctx);
    beast::get_lowest_layer(*tls).connect(Local(port));
    tls->handshake(net::ssl::stream_base::client);
  }
  beast::tcp_stream& tcp() { return tls ? beast::get_lowest_layer(*tls) : *plain; }
  // `f` applied to the stream the requests go over: plain TCP or TLS.
  template <class F>
  auto With(F&& f) {
    return tls ? f(*tls) : f(*plain);
  }
  // Runs the asynchronous operation that `start` begins (it is given the completion handler)
  // until it completes, or `wait` passes (then it fails with beast::error::timeout and the
  // stream is closed).
  template <class Start>
  beast::error_code Run(std::chrono::milliseconds wait, Start&& start, std::size_t* n = nullptr) {
    beast::error_code result = net::error::would_block;
    tcp().expires_after(wait);
    start([&](beast::error_code ec, std::size_t bytes) {
      result = ec;
      if (n) *n = bytes;
    });
    ioc.restart();
    ioc.run();
    tcp().expires_never();
    return result;
  }
  int port;
  net::io_context ioc;
  std::optional<net::ssl::context> ctx;
  std::unique_ptr<beast::tcp_stream> plain;
  std::unique_ptr<beast::ssl_stream<beast::tcp_stream>> tls;
  beast::flat_buffer buffer;
};

Connection::Connection(int port) : impl_(std::make_unique<Impl>(port)) {}
Connection::Connection(int port, const std::string& ca_file)
    : impl_(std::make_unique<Impl>(port, ca_file)) {}
Connection::~Connection() = default;

Reply Connection::Send(const RequestSpec& spec) {
  auto req = MakeRequest(spec, impl_->port);
  impl_->tcp().expires_never();
  bhttp::response_parser<bhttp::string_body> parser;
  parser.body_limit(kBodyLimit);
  impl_->With([&](auto& stream) {
    bhttp::write(stream, req);
    bhttp::read(stream, impl_->buffer, parser);
    return 0;
  });
  return FromBeast(parser.get());
}

bool Connection::WriteRaw(std::string_view bytes, std::string* error,
                          std::chrono::milliseconds wait) {
  const beast::error_code ec = impl_->Run(wait, [&](auto handler) {
    impl_->With([&](auto& stream) {
      net::async_write(stream, net::buffer(bytes.data(), bytes.size()), handler);
      return 0;
    });
  });
  if (ec && error) *error = ec == net::error::connection_reset ? "reset" : ec.message();
  return !ec;
}

void Connection::ShutdownSend() {
  beast::error_code ec;
  impl_->tcp().socket().shutdown(net::ip::tcp::socket::shutdown_send, ec);
}

std::optional<Reply> Connection::ReadReply(std::chrono::milliseconds wait, std::string* error) {
  bhttp::response_parser<bhttp::string_body> parser;
  parser.body_limit(kBodyLimit);
  const beast::error_code ec = impl_->Run(wait, [&](auto handler) {
    impl_->With([&](auto& stream) {
      bhttp::async_read(stream, impl_->buffer, parser, handler);
      return 0;
    });
  });
  if (ec) {
    if (error) *error = ec == net::error::connection_reset ? "reset" : ec.message();
    return std::nullopt;
  }
  return FromBeast(parser.get());
}

bool Connection::AwaitReadable(std::chrono::milliseconds wait) {
  if (impl_->buffer.size() > 0) return true;
  net::steady_timer timer(impl_->ioc, wait);
  bool ready = false;
  auto& socket = impl_->tcp().socket();
  socket.async_wait(net::socket_base::wait_read, [&](beast::error_code ec) {
    ready = !ec;
    timer.cancel();
  });
  timer.async_wait([&](beast::error_code ec) {
    if (!ec) socket.cancel();
  });
  impl_->ioc.restart();
  impl_->ioc.run();
  return ready;
}

std::string Connection::AwaitClose(std::chrono::milliseconds wait) {
  if (impl_->buffer.size() > 0) return "data";  // already read, past the last response
  char byte;
  std::size_t n = 0;
  const beast::error_code ec = impl_->Run(
      wait,
      [&](auto handler) {
        impl_->With([&](auto& stream) {
          stream.async_read_some(net::buffer(&byte, 1), handler);
          return 0;
        });
      },
      &n);
  if (!ec) return n > 0 ? "data" : "eof";
  if (ec == net::error::eof) return "eof";  // over TLS: after the server's close_notify
  if (ec == net::error::connection_reset) return "reset";
  if (ec == beast::error::timeout) return "timeout";
  if (ec == net::ssl::error::stream_truncated) return "truncated";  // TLS: no close_notify
  return ec.message();
}

bool Connection::ClosedByServer(std::chrono::milliseconds wait) {
  const std::string end = AwaitClose(wait);
  return end == "eof" || end == "reset" || end == "truncated";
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
